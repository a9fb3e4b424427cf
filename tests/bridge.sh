#!/usr/bin/env bash
# The Python bridge end to end: `deploy/bridges/nidaqmx_bridge.py --fake` (its own code
# path, a generator in place of the NI device) drives a stream session to `finished`
# on a `stagecal serve` started here on 127.0.0.1:0, with an auth_token; then the
# report the daemon stored for the session must equal `stagecal replay --format json`
# of the session's recording, number for number.
#
# Usage: tests/bridge.sh   (STAGECAL_BIN overrides target/debug/stagecal)
# Needs the Python packages mcap and protobuf (not nidaqmx: --fake never imports it).
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${STAGECAL_BIN:-target/debug/stagecal}
[ -x "$bin" ] || cargo build --locked --quiet
python3 -c "import mcap, google.protobuf" || { echo "tests/bridge.sh: the Python packages mcap and protobuf are needed" >&2; exit 1; }

work=$(mktemp -d)
pid=
. tests/lib/daemon.sh
trap daemon_cleanup EXIT
trap 'exit 130' INT TERM

token=bridge-test-token
{
    echo "[daemon]"
    echo "recordings_dir = \"$work/recordings\""
    echo "data_dir = \"$work/var\""
    echo "auth_token = \"$token\""
    echo "[nightly]"
    echo "out_dir = \"$work/reports\""
} >"$work/stagecal.toml"
"$bin" serve --config "$work/stagecal.toml" --bind 127.0.0.1:0 >"$work/daemon.log" 2>&1 &
pid=$!
url=
for _ in $(seq 1 300); do
    url=$(sed -n 's/^stagecal serve: listening on \(http:[^ ]*\).*/\1/p' "$work/daemon.log")
    [ -n "$url" ] && break
    kill -0 "$pid" 2>/dev/null || { cat "$work/daemon.log"; echo "the daemon died at start"; exit 1; }
    sleep 0.1
done
[ -n "$url" ] || { cat "$work/daemon.log"; echo "the daemon did not start"; exit 1; }

# Without the token: refused before any session is made.
if python3 deploy/bridges/nidaqmx_bridge.py --fake --speed 50 --to "$url" 2>"$work/noauth.err"; then
    echo "FAIL: the bridge streamed without the daemon's token" >&2; exit 1
fi
grep -q "401" "$work/noauth.err" || { cat "$work/noauth.err"; echo "FAIL: no 401 without the token" >&2; exit 1; }

out=$(python3 deploy/bridges/nidaqmx_bridge.py --fake --speed 50 --seed 7 --to "$url" --token "$token")
echo "$out"
case "$out" in finished\ *) ;; *) echo "FAIL: the bridge's session did not finish" >&2; exit 1 ;; esac
id=$(echo "$out" | awk '{print $2}' | tr -d ':')

# The stored report (the store's row, once the finisher persisted it) against replay.
python3 - "$bin" "$url" "$id" "$work/recordings" <<'PY'
import json, subprocess, sys, time, urllib.request
bin, url, sid, recordings = sys.argv[1:]
for _ in range(200):
    view = json.load(urllib.request.urlopen(f"{url}/api/v1/sessions/{sid}"))
    if view["state"] != "running":
        break
    time.sleep(0.1)
assert view["state"] == "finished", view
stored = view["report"]["runs"][0]
path = f"{recordings}/{view['recording']}"
replay = json.loads(subprocess.run([bin, "replay", "--format", "json", path], check=False, capture_output=True, text=True).stdout)
run = replay["runs"][0]
assert len(stored["points"]) == 11, f"{len(stored['points'])} points: {stored['warnings']}"
for key in sorted(set(stored) | set(run)):
    if stored.get(key) != run.get(key):
        sys.exit(f"FAIL: stored report and replay differ in {key!r}:\n{json.dumps(stored.get(key))[:400]}\n{json.dumps(run.get(key))[:400]}")
print(f"bridge: session {sid} finished with {len(stored['points'])} points; its stored report equals replay of {view['recording']}")
PY
