#!/usr/bin/env bash
# Mutation testing of the code that makes the numbers: src/align, src/analysis, src/stage.
# What it measures, how long it takes and how to read it: tests/mutants/README.md.
#
#   bash tests/mutants/run.sh align|analysis|stage [more cargo-mutants arguments]
#
# e.g. `bash tests/mutants/run.sh align --in-place` in a clean checkout of its own (a git
# worktree: --in-place edits the source while it runs), or `... --iterate` to test only
# the mutants that earlier runs in the same output directory did not catch. The results go
# to target/mutants/ROOM/mutants.out (or $MUTANTS_OUT/mutants.out).
set -euo pipefail
cd "$(dirname "$0")/../.."
room=${1:?usage: bash tests/mutants/run.sh align|analysis|stage [cargo-mutants arguments]}
shift
# The tests that exercise each room: its unit tests (--lib) and the integration test
# binaries that reach it: `pipeline` (tests/pipeline.rs) holds analysis::align_*,
# truth_reference, replay_truth, coverage, verdicts, dynamics_truth, stage_model and
# format::recordings; `cli` capture_flags and bounds. Fewer test binaries make each
# mutant's build shorter; a test left out here can only make a mutant look missed, never
# caught.
case $room in
align) tests=(pipeline cli) ;;
analysis) tests=(pipeline) ;;
stage) tests=(pipeline) ;;
*) echo "run.sh: unknown room '$room' (align, analysis or stage)" >&2; exit 2 ;;
esac
if ! command -v cargo-mutants >/dev/null; then
    echo "run.sh: cargo-mutants is not installed: cargo install --locked cargo-mutants" >&2
    exit 2
fi
# Each mutant is one incremental build and a test run, and the build is most of it: no
# debug info (nothing here needs a backtrace) and the mold linker when it is installed
# (`apt-get install mold`) take it from about 9 s to 5 s on the 2-core machine. Neither
# changes what the code computes.
export CARGO_PROFILE_TEST_DEBUG=${CARGO_PROFILE_TEST_DEBUG:-0}
export CARGO_PROFILE_DEV_DEBUG=${CARGO_PROFILE_DEV_DEBUG:-0}
if command -v mold >/dev/null && [[ -z ${RUSTFLAGS:-} ]]; then
    export RUSTFLAGS="-C link-arg=-fuse-ld=mold"
fi
# MUTANTS_QUICK=1: the unit tests only (one compile per mutant instead of two, about 4 s
# a mutant instead of 11 on an idle 2-core machine). A mutant they catch is caught; run
# again without it and with --iterate to test the rest against the integration tests too.
args=(-C --lib)
if [[ -z ${MUTANTS_QUICK:-} ]]; then
    for t in "${tests[@]}"; do args+=(-C "--test=$t"); done
fi
exec cargo mutants -f "src/$room/**" --timeout-multiplier 4 --minimum-test-timeout 60 \
    -o "${MUTANTS_OUT:-target/mutants/$room}" "${args[@]}" "$@"
