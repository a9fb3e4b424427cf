#!/usr/bin/env bash
# Builds the nightly report page for the shipped recordings, opens it in headless
# chromium (Debian package `chromium`), fails on console errors, writes a screenshot,
# and checks on the DOM chromium rendered that every table and figure a reader looks
# for is there and not empty (tests/nightly_page_check.py). Without chromium it fails
# (exit 1): a check that cannot run is not a pass.
#
#   tests/nightly_page.sh [OUT_DIR]      (default target/nightly-page)
#
# The recordings are copied to OUT_DIR/recordings and touched, so they fall in
# `--since 24h`; the store and the reports go to OUT_DIR/var and OUT_DIR/reports.
# The page is made by `stagecal report`. NIGHTLY_PAGE_BROWSER overrides the browser
# looked for (default: chromium, then chromium-browser). What it writes stays in
# OUT_DIR (the screenshot, the rendered DOM, chromium's log): CI keeps them under
# target/ci-artifacts/, so the paths it prints exist after it ends.
set -euo pipefail

cd "$(dirname "$0")/.."
out="${1:-target/nightly-page}"
# Only what this script makes is removed (OUT_DIR may hold other things).
rm -rf "$out/recordings" "$out/var" "$out/reports" "$out/nightly-page.png" "$out/nightly-page.dom.html" "$out/chromium.log"
mkdir -p "$out/recordings"
cp recordings/*.mcap "$out/recordings/"
touch "$out/recordings/"*.mcap

# STAGECAL_BIN: an already built stagecal (CI passes the one `cargo test` built).
read -r -a stagecal <<< "${STAGECAL_BIN:-cargo run --quiet --}"
status=0
"${stagecal[@]}" report --since 24h --recordings "$out/recordings" \
    --data "$out/var" --out "$out/reports" || status=$?
# 3: the report was written, with warnings.
if [ "$status" -ne 0 ] && [ "$status" -ne 3 ]; then
    echo "nightly_page: stagecal report failed (exit $status)" >&2
    exit "$status"
fi

page="$(ls "$out"/reports/*/index.html 2>/dev/null | head -n 1 || true)"
if [ -z "$page" ]; then
    echo "nightly_page: no index.html was written under $out/reports" >&2
    exit 1
fi
page="$(cd "$(dirname "$page")" && pwd)/index.html"
echo "nightly_page: page $page"

# NIGHTLY_PAGE_BROWSER names another browser binary (a missing name makes the
# script fail, as a missing chromium does).
browser=""
for b in ${NIGHTLY_PAGE_BROWSER:-chromium chromium-browser}; do
    if command -v "$b" >/dev/null 2>&1; then
        browser="$b"
        break
    fi
done
if [ -z "$browser" ]; then
    echo "nightly_page: FAILED: chromium is not installed (Debian: apt-get install chromium), so the page was not checked" >&2
    exit 1
fi

profile="$(mktemp -d)"
trap 'rm -rf "$profile"' EXIT
shot="$out/nightly-page.png"
log="$out/chromium.log"
status=0
timeout 180 "$browser" --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
    --disable-background-networking --disable-component-update --disable-sync \
    --user-data-dir="$profile" --enable-logging=stderr --v=0 \
    --screenshot="$shot" --window-size=1200,3000 "file://$page" 2>"$log" || status=$?
if [ "$status" -ne 0 ]; then
    echo "nightly_page: $browser failed (exit $status):" >&2
    cat "$log" >&2
    exit 1
fi
if grep -E "Uncaught|ERROR:CONSOLE" "$log" >&2; then
    echo "nightly_page: the page logged console errors (above; full log in $log)" >&2
    exit 1
fi
if [ ! -s "$shot" ]; then
    echo "nightly_page: $browser wrote no screenshot (log in $log)" >&2
    exit 1
fi
echo "nightly_page: screenshot $(cd "$(dirname "$shot")" && pwd)/$(basename "$shot")"

# What a reader checks: each table and figure present and non-empty, in the DOM as
# chromium rendered it.
dom="$out/nightly-page.dom.html"
status=0
timeout 180 "$browser" --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
    --disable-background-networking --disable-component-update --disable-sync \
    --user-data-dir="$profile" --dump-dom "file://$page" >"$dom" 2>>"$log" || status=$?
if [ "$status" -ne 0 ] || [ ! -s "$dom" ]; then
    echo "nightly_page: $browser --dump-dom failed (exit $status; log in $log)" >&2
    exit 1
fi
names=()
for f in "$out"/recordings/*.mcap; do
    names+=("$(basename "$f")")
done
python3 tests/nightly_page_check.py "$dom" "${names[@]}"

# A night of 9 runs (the 3 shipped recordings and 6 of the twin, named so that their
# names' order is not the order they were made), read on screen and printed to A4 by
# Chromium through Playwright (tests/nightly_page_print.py): the overview comes
# first, the runs in time order after it, at most one printed page per run, at most
# 16 pages in all (tests/nightly_page_print.py).
night="$out/night9"
rm -rf "$night"
mkdir -p "$night/recordings"
cp recordings/*.mcap "$night/recordings/"
# name preset seed start (UTC, on the shipped recordings' day; they start 01:00-01:02)
while read -r name preset seed start; do
    printf '[session]\nstarted_ns = %s\n' "$(date -u -d "2026-12-13T$start" +%s)000000000" \
        > "$night/$name.toml"
    "${stagecal[@]}" simulate --preset "$preset" --seed "$seed" --sample-rate 2048 \
        --config "$night/$name.toml" --out "$night/recordings/$name.mcap"
done <<'RUNS'
a-evening-y paper-y 11 06:30:00Z
b-early-x paper-x 12 00:10:00Z
c-iso-x iso230-x 13 04:00:00Z
d-iso-y iso230-y 14 00:40:00Z
e-bidir-x bidirectional-x 15 05:15:00Z
f-second-x paper-x 16 02:30:00Z
RUNS
touch "$night/recordings/"*.mcap
status=0
"${stagecal[@]}" report --since 24h --recordings "$night/recordings" \
    --data "$night/var" --out "$night/reports" || status=$?
if [ "$status" -ne 0 ] && [ "$status" -ne 3 ]; then
    echo "nightly_page: stagecal report of the 9-run night failed (exit $status)" >&2
    exit "$status"
fi
page9="$(ls "$night"/reports/*/index.html | head -n 1)"
python3 tests/nightly_page_print.py "$page9" 9 "$night/night9.pdf"
