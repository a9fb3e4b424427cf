#!/usr/bin/env bash
# CPU cost of a stream session against a simulated one of the same preset: one
# `stagecal serve` on 127.0.0.1:0; first a simulated session of PRESET (the twin runs
# in the daemon), then a stream session of the same preset and seed fed by
# `stagecal acquire --to` (the twin runs in the producer; the daemon decodes and
# validates the stream). The daemon's user+sys CPU seconds over each session come from
# /proc/PID/stat; the producer's from its rusage (getrusage of the child).
#
# Usage: deploy/bridges/measure_cpu.sh [PRESET] [SPEED]
#        (default: throughput, 102.4 kS/s x 5 channels; speed 1, real time)
#        STAGECAL_BIN overrides target/release/stagecal.
set -euo pipefail
cd "$(dirname "$0")/../.."
preset=${1:-throughput}
speed=${2:-1}
bin=${STAGECAL_BIN:-target/release/stagecal}
[ -x "$bin" ] || { echo "$bin: build it first (cargo build --release)" >&2; exit 1; }
work=$(mktemp -d)
pid=
cleanup() {
    [ -n "$pid" ] && { kill -TERM "$pid" 2>/dev/null || true; wait "$pid" 2>/dev/null || true; }
    rm -rf "$work"
}
trap cleanup EXIT
printf '[daemon]\nrecordings_dir = "%s/recordings"\ndata_dir = "%s/var"\n[nightly]\nout_dir = "%s/reports"\n' \
    "$work" "$work" "$work" >"$work/stagecal.toml"
"$bin" serve --config "$work/stagecal.toml" --bind 127.0.0.1:0 >"$work/daemon.log" 2>&1 &
pid=$!
url=
for _ in $(seq 1 300); do
    url=$(sed -n 's/^stagecal serve: listening on \(http:[^ ]*\).*/\1/p' "$work/daemon.log")
    [ -n "$url" ] && break
    sleep 0.1
done
[ -n "$url" ] || { cat "$work/daemon.log"; exit 1; }
tck=$(getconf CLK_TCK)
cpu() { awk -v t="$tck" '{printf "%.2f", ($14 + $15) / t}' "/proc/$pid/stat"; }
wait_ended() {
    while :; do
        state=$(curl -sf "$url/api/v1/sessions/$1" | python3 -c 'import json,sys; v=json.load(sys.stdin); print(v["state"], v["progress"]["samples"], v["progress"]["dropped_samples"], v["progress"]["elapsed_s"])')
        case "$state" in running*) sleep 0.5 ;; *) echo "$state"; return ;; esac
    done
}

c0=$(cpu)
id=$(curl -sf -X POST -H 'Content-Type: application/json' \
    -d "{\"source\":{\"kind\":\"sim\",\"preset\":\"$preset\",\"seed\":1,\"speed\":$speed}}" \
    "$url/api/v1/sessions" | python3 -c 'import json,sys; print(json.load(sys.stdin)["id"])')
sim=$(wait_ended "$id")
c1=$(cpu)

producer=$(python3 - "$work/acquire.out" "$bin" acquire --preset "$preset" --seed 1 --speed "$speed" --to "$url" <<'PY'
import resource, subprocess, sys
with open(sys.argv[1], "w") as out:
    subprocess.run(sys.argv[2:], check=True, stdout=out)
r = resource.getrusage(resource.RUSAGE_CHILDREN)
print(f"{r.ru_utime + r.ru_stime:.2f}")
PY
)
id=$(awk '{print $2}' "$work/acquire.out" | tr -d ':')
stream=$(wait_ended "$id")
c2=$(cpu)

python3 - "$preset" "$speed" "$c0" "$c1" "$c2" "$producer" "$sim" "$stream" <<'PY'
import sys
preset, speed, c0, c1, c2, prod = sys.argv[1], sys.argv[2], *map(float, sys.argv[3:7])
sim, stream = sys.argv[7].split(), sys.argv[8].split()
d_sim, d_stream = c1 - c0, c2 - c1
print(f"preset {preset}, speed {speed}")
print(f"simulated session: {sim[0]}, {sim[1]} samples ({sim[2]} dropped), {sim[3]} s of data: daemon CPU {d_sim:.2f} s (user+sys)")
print(f"stream session:    {stream[0]}, {stream[1]} samples ({stream[2]} dropped), {stream[3]} s of data: daemon CPU {d_stream:.2f} s; the producer (acquire --to) {prod:.2f} s")
print(f"daemon CPU, stream / simulated: {d_stream / d_sim:.2f}; stream daemon + producer / simulated: {(d_stream + prod) / d_sim:.2f}")
PY
