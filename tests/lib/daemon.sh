# Helpers for the shell checks that start a `stagecal serve` (sourced, not run):
# tests/bridge.sh, tests/foxglove.sh and .ci/schemathesis.sh.
#
# They keep the daemon's PID in `pid` (empty when none runs) and their scratch
# directory in `work`.

# The EXIT trap: stops the daemon if one still runs (a check that failed half-way) and
# removes the scratch directory.
daemon_cleanup() {
    if [ -n "${pid:-}" ]; then
        kill -TERM "$pid" 2>/dev/null || true
        wait "$pid" 2>/dev/null || true
        pid=
    fi
    rm -rf "${work:?}"
}

# daemon_stop LOG LABEL: stops the daemon with SIGTERM as an operator would, then fails
# (status 1, with the log's tail or the panic) when it exited non-zero or panicked.
daemon_stop() {
    local log=$1 label=$2 rc=0 drc=0
    kill -TERM "$pid"
    wait "$pid" || drc=$?
    pid=
    if [ "$drc" != 0 ]; then
        tail -20 "$log"
        echo "$label: the daemon exited $drc on SIGTERM"
        rc=1
    fi
    if grep -q "panicked" "$log"; then
        grep -B2 -A5 "panicked" "$log" | head -40
        echo "$label: the daemon panicked"
        rc=1
    fi
    return "$rc"
}
