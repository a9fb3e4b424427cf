#!/usr/bin/env bash
# The operator console in a real browser: Debian's chromium driven by Playwright for
# Python (its `executable_path` is Debian's chromium; no browser is downloaded), against
# live daemons on 127.0.0.1:0, each in its own temp directory (tests/console/harness.py
# starts them as .ci/schemathesis.sh does: `serve --bind 127.0.0.1:0`, the URL read from
# the `listening on` line). The tests are tests/console/test_console.py; then
# tests/console/screenshots.py writes a PNG of each page to OUT_DIR.
#
#   tests/console.sh [OUT_DIR]      (default target/console; STAGECAL_BIN overrides
#                                    target/debug/stagecal)
#
# A missing tool (chromium, Playwright) fails the script (exit 1): a test that cannot
# run is not a pass. Every daemon it started is stopped on exit.
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-target/console}"
bin=${STAGECAL_BIN:-target/debug/stagecal}
[ -x "$bin" ] || cargo build --locked --quiet

if ! command -v chromium >/dev/null 2>&1 && [ -z "${CONSOLE_BROWSER:-}" ]; then
    echo "console: FAILED: chromium is not installed (Debian: apt-get install chromium)" >&2
    exit 1
fi
if ! python3 -c "import playwright.sync_api" 2>/dev/null; then
    echo "console: FAILED: Playwright for Python is not installed (pip install playwright; no 'playwright install': the tests use Debian's chromium)" >&2
    exit 1
fi

work=$(mktemp -d)
export CONSOLE_PIDFILE="$work/pids"
: >"$CONSOLE_PIDFILE"
cleanup() {
    # The daemons this run started, by their pids (a test that failed may leave one).
    while read -r p; do
        kill -TERM "$p" 2>/dev/null || true
    done <"$CONSOLE_PIDFILE"
    rm -rf "$work"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

mkdir -p "$out"
status=0
timeout 900 python3 tests/console/test_console.py "$bin" "$work/tests" || status=$?
timeout 600 python3 tests/console/screenshots.py "$bin" "$work/shots" "$out" || status=$?
if [ "$status" != 0 ]; then
    echo "console: FAILED (above)" >&2
    exit 1
fi
echo "console: browser tests passed; screenshots in $out"
