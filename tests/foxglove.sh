#!/usr/bin/env bash
# The Foxglove live view seen by a Foxglove WebSocket client: starts `stagecal serve` in a
# temp directory with its HTTP API and its Foxglove server both on 127.0.0.1:0 (the ports
# it got are read from its stdout lines), runs tests/foxglove/live_view.py against it (a
# session at speed 20 watched by a fast and a slow subscriber, every message decoded with
# the advertised schemas, the points compared with the stored report and every message
# with the recording), then checks `/metrics` and that the daemon stops cleanly.
#
# Usage: tests/foxglove.sh     (STAGECAL_BIN overrides target/debug/stagecal)
# Needs python3 with websockets, protobuf, jsonschema, mcap, zstandard (.ci/run installs
# them); a missing one fails the script.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${STAGECAL_BIN:-target/debug/stagecal}
[ -x "$bin" ] || cargo build --locked --quiet

python3 -c 'import websockets, google.protobuf, jsonschema, mcap, zstandard' || {
    echo "tests/foxglove.sh: a Python module is missing (pip install websockets protobuf jsonschema mcap zstandard)" >&2
    exit 1
}

work=$(mktemp -d)
pid=
. tests/lib/daemon.sh
trap daemon_cleanup EXIT
trap 'exit 130' INT TERM

{
    echo "[daemon]"
    echo "recordings_dir = \"$work/recordings\""
    echo "data_dir = \"$work/var\""
    echo "[nightly]"
    echo "out_dir = \"$work/reports\""
    echo "[foxglove]"
    echo "bind = \"127.0.0.1:0\""
} >"$work/stagecal.toml"

# The listening lines are on stdout, the log on stderr: both into daemon.log.
"$bin" serve --config "$work/stagecal.toml" --bind 127.0.0.1:0 >"$work/daemon.log" 2>&1 &
pid=$!
url= ws=
for _ in $(seq 1 300); do
    url=$(sed -n 's/^stagecal serve: listening on \(http:[^ ]*\).*/\1/p' "$work/daemon.log")
    ws=$(sed -n 's/^stagecal serve: foxglove live view on \(ws:[^ ]*\).*/\1/p' "$work/daemon.log")
    [ -n "$url" ] && [ -n "$ws" ] && break
    kill -0 "$pid" 2>/dev/null || { cat "$work/daemon.log"; echo "the daemon died at start"; exit 1; }
    sleep 0.1
done
[ -n "$url" ] && [ -n "$ws" ] || { cat "$work/daemon.log"; echo "the daemon did not print both addresses"; exit 1; }
echo "== foxglove: daemon at $url, live view at $ws"

rc=0
timeout 300 python3 tests/foxglove/live_view.py "$url" "$ws" "$work/recordings" || { rc=$?; echo "live_view.py exited $rc"; }

metrics=$(curl -fsS --max-time 10 "$url/metrics")
for line in stagecal_foxglove_clients stagecal_foxglove_messages_published_total \
    stagecal_foxglove_messages_dropped_total stagecal_foxglove_session_messages_dropped_total; do
    grep -q "^$line" <<<"$metrics" || { echo "/metrics has no $line"; rc=1; }
done
grep '^stagecal_foxglove_\|^stagecal_samples_dropped_total' <<<"$metrics"

daemon_stop "$work/daemon.log" foxglove || rc=1
[ "$rc" = 0 ] || { tail -30 "$work/daemon.log"; echo "== foxglove: FAILED"; exit 1; }
echo "== foxglove: a Foxglove client saw the live session"
