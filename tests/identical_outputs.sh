#!/usr/bin/env bash
# identical_outputs.sh: the byte-identical output check of a refactor.
#
# Runs a built `stagecal` binary over the shipped recordings and writes every output to a
# directory, so that two builds (before and after a change that must not change
# behaviour) can be compared with `diff -r`.
#
# What it runs (each output is one file under OUTDIR):
#   replay/<rec>.<fmt>         `replay REC --format FMT --threads 1` for every shipped
#                              recording (recordings/*.mcap) and every format (text,
#                              markdown, json, csv), on standard output
#   replay/all.<fmt>           `replay` of all the recordings together (workspace, Table 3)
#   replay/all-csv/            `replay --format csv --out FILE` (points and -tables files)
#   replay/all-threads.<fmt>   `replay` of all of them with the default thread count
#   info/<rec>.<fmt>           `info REC --format text|json`
#   model/*                    `model`, `model --format json`, `model hinge`,
#                              `model hinge --format json` (every subcommand, defaults)
#   simulate/*                 `simulate --preset paper-x --seed 4` (the recording's
#                              `info --format json`, and the file's sha256) and `--truth`
#   report/                    `report --date 2026-01-15 --recordings R --data D --out O`
#                              on a copy of the recordings whose mtimes are set to noon of
#                              that day, with a fresh data directory, every format; plus
#                              the command's standard output
#   <each>.status              the exit status of each command
#
# Normalised (wall-clock values and scratch paths, which differ between any two runs):
#   - the scratch directory's path is replaced by `SCRATCH` in every output;
#   - `elapsed_s` (report's summary) and any `"generated..."`/`elapsed` wall-clock
#     fields are replaced by `ELAPSED` / `GENERATED` (sed rules below, `normalise`);
#   - the report's standard output line `... in N.NNs` is replaced by `in ELAPSED`;
#   - the report's summary line `...; N.NN s` (wall time) ends in `ELAPSED`;
#   - `Generated[:] <RFC 3339 time>` in the report's index.html and report.md becomes
#     `Generated GENERATED`;
#   - the compensation table's `# written: <RFC 3339 time>` line becomes
#     `# written: GENERATED`;
#   - simulate's line `in N.NN s: R M samples/s, Kx real time` becomes `in ELAPSED`.
# Nothing else is touched: a changed digit anywhere else is a difference.
#
# Usage:
#   tests/identical_outputs.sh run OUTDIR [BIN]     outputs of BIN (default: builds and
#                                                   uses target/debug/stagecal)
#   tests/identical_outputs.sh compare BASE_REV     builds BASE_REV in a temporary git
#                                                   worktree (sharing this target/ dir, so
#                                                   only the stagecal crate recompiles), runs
#                                                   both, and `diff -r`s them; exit 1 on any
#                                                   difference
# The binary is built by `cargo test --no-run --test fuzz_reader` (a small test binary, and
# one of that name on older commits too, for `compare`), which gives
# target/debug/stagecal with the features `cargo test` resolves (dev-dependencies
# included), so it reuses a test build's compiled dependencies; `cargo build` alone would
# compile tokio and its dependants again with other features. The two-run procedure by hand: `run /tmp/before` on the base commit, `run /tmp/after`
# on the change, `diff -r /tmp/before /tmp/after`.
set -euo pipefail

repo=$(cd "$(dirname "$0")/.." && pwd)

normalise() {
    # $1: file to normalise in place; $2: the scratch dir.
    local f=$1 scratch=$2
    sed -i \
        -e "s#${scratch}#SCRATCH#g" \
        -e 's#"elapsed_s": *[0-9.eE+-]*#"elapsed_s": ELAPSED#g' \
        -e 's#elapsed_s=[0-9.eE+-]*#elapsed_s=ELAPSED#g' \
        -e 's#"generated_at[a-z_]*": *"[^"]*"#"generated_at": GENERATED#g' \
        -e 's# in [0-9]*\.[0-9]*s\b# in ELAPSED#g' \
        -e 's# in [0-9.]* s: [0-9.]* M samples/s, [0-9.]*x real time# in ELAPSED#' \
        -e 's#not usable; [0-9.]* s$#not usable; ELAPSED#' \
        -e 's#Generated:\{0,1\} [0-9]\{4\}-[0-9-]*T[0-9:.]*\(Z\|[+-][0-9:]*\)#Generated GENERATED#' \
        -e 's%^# written: [0-9]\{4\}-[0-9-]*T[0-9:.]*\(Z\|[+-][0-9:]*\)$%# written: GENERATED%' \
        "$f"
}

run_outputs() {
    local out=$1 bin=$2
    rm -rf "$out"
    mkdir -p "$out"/{replay,info,model,simulate,report}
    local scratch
    scratch=$(mktemp -d /tmp/identical-outputs.XXXXXX)
    # One command: stdout to FILE, exit status to FILE.status (stderr is logs, dropped).
    cmd() {
        local dst=$1
        shift
        local st=0
        "$@" >"$dst" 2>/dev/null || st=$?
        echo "$st" >"$dst.status"
        normalise "$dst" "$scratch"
    }
    local recs=("$repo"/recordings/*.mcap)
    local fmt rec name
    for rec in "${recs[@]}"; do
        name=$(basename "$rec" .mcap)
        for fmt in text markdown json csv; do
            cmd "$out/replay/$name.$fmt" "$bin" replay "$rec" --format "$fmt" --threads 1
        done
        for fmt in text json; do
            cmd "$out/info/$name.$fmt" "$bin" info "$rec" --format "$fmt"
        done
    done
    for fmt in text markdown json csv; do
        cmd "$out/replay/all.$fmt" "$bin" replay "${recs[@]}" --format "$fmt" --threads 1
        cmd "$out/replay/all-threads.$fmt" "$bin" replay "${recs[@]}" --format "$fmt"
    done
    mkdir -p "$scratch/csv"
    cmd "$out/replay/all-csv.stdout" "$bin" replay "${recs[@]}" --format csv --out "$scratch/csv/points.csv"
    cp -r "$scratch/csv" "$out/replay/all-csv"

    cmd "$out/model/model.text" "$bin" model
    cmd "$out/model/model.json" "$bin" model --format json
    cmd "$out/model/hinge.text" "$bin" model hinge
    cmd "$out/model/hinge.json" "$bin" model hinge --format json

    # The twin's clock starts now unless --start fixes it; a build without the flag
    # starts at this very time by itself, so both builds make the same bytes.
    local start=()
    if "$bin" simulate --help | grep -q -- '--start'; then
        start=(--start 2026-12-13T01:00:00Z)
    fi
    cmd "$out/simulate/paper-x.stdout" "$bin" simulate --preset paper-x --seed 4 \
        "${start[@]}" --out "$scratch/sim.mcap" --truth "$scratch/truth.json"
    cmd "$out/simulate/paper-x.info.json" "$bin" info "$scratch/sim.mcap" --format json
    (cd "$scratch" && sha256sum sim.mcap) >"$out/simulate/paper-x.sha256"
    cp "$scratch/truth.json" "$out/simulate/paper-x.truth.json"

    mkdir -p "$scratch/rec" "$scratch/data" "$scratch/reports"
    cp "${recs[@]}" "$scratch/rec/"
    touch -d '2026-01-15 12:00:00' "$scratch"/rec/*.mcap
    cmd "$out/report/report.stdout" "$bin" report --date 2026-01-15 \
        --recordings "$scratch/rec" --data "$scratch/data" --out "$scratch/reports"
    cp -r "$scratch/reports/." "$out/report/"
    local f
    while IFS= read -r -d '' f; do
        normalise "$f" "$scratch"
    done < <(find "$out/report" -type f -print0)
    rm -rf "$scratch"
}

case "${1:-}" in
run)
    out=${2:?usage: $0 run OUTDIR [BIN]}
    bin=${3:-}
    if [ -z "$bin" ]; then
        (cd "$repo" && cargo test --quiet --no-run --test fuzz_reader)
        bin=$repo/target/debug/stagecal
    fi
    run_outputs "$out" "$bin"
    echo "outputs written to $out"
    ;;
compare)
    base=${2:?usage: $0 compare BASE_REV}
    tmp=$(mktemp -d /tmp/identical-compare.XXXXXX)
    git -C "$repo" worktree add --detach "$tmp/base" "$base" >/dev/null
    trap 'git -C "$repo" worktree remove --force "$tmp/base"; rm -rf "$tmp"' EXIT
    (cd "$tmp/base" && CARGO_TARGET_DIR="$repo/target" cargo test --quiet --no-run --test fuzz_reader)
    cp "$repo/target/debug/stagecal" "$tmp/stagecal-base"
    (cd "$repo" && cargo test --quiet --no-run --test fuzz_reader)
    run_outputs "$tmp/before" "$tmp/stagecal-base"
    run_outputs "$tmp/after" "$repo/target/debug/stagecal"
    if diff -r "$tmp/before" "$tmp/after"; then
        echo "identical: $base and the working tree give the same outputs"
    else
        echo "DIFFERENT: see the diff above" >&2
        exit 1
    fi
    ;;
*)
    sed -n '2,45p' "$0"
    exit 2
    ;;
esac
