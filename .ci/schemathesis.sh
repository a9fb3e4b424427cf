#!/usr/bin/env bash
# API fuzzing: schemathesis (pinned) runs every check, all four phases (examples,
# coverage, fuzzing, stateful), against a live `stagecal serve` started here in a temp
# directory: with the default configuration (no auth_token), with an auth_token, and
# with users (an admin made by `stagecal users add`); with a token, schemathesis sends
# it and the description's security is read as required, so `ignored_auth` probes
# every POST without and with a wrong token. Any failure or error fails the script.
# The daemons are stopped on exit.
#
# Usage: .ci/schemathesis.sh            (STAGECAL_BIN overrides target/debug/stagecal;
#        ST_EXAMPLES, ST_EXAMPLES_USERS, ST_SEED override the budgets and the seed)
# CI's budget, 300 examples per operation, keeps the run to a few minutes; the coverage
# phase's boundary cases do not depend on it. A deeper run (a weekly job, or before a
# release): ST_EXAMPLES=1000 .ci/schemathesis.sh, about 8 minutes on an idle 2-core
# machine, or another ST_SEED for other cases.
# The configured checks and why are listed in README.md, "API fuzzing".
set -euo pipefail
cd "$(dirname "$0")/.."

ST_VERSION=4.32.5
ST_SEED=${ST_SEED:-20261216}
ST_EXAMPLES=${ST_EXAMPLES:-300}
bin=${STAGECAL_BIN:-target/debug/stagecal}

if [ "$(python3 -m schemathesis.cli --version 2>/dev/null | grep -o '[0-9][0-9.]*' | head -1)" != "$ST_VERSION" ]; then
    python3 -m pip install --quiet --disable-pip-version-check "schemathesis==$ST_VERSION"
fi
[ -x "$bin" ] || cargo build --locked --quiet

work=$(mktemp -d)
pid=
. tests/lib/daemon.sh
trap daemon_cleanup EXIT
trap 'exit 130' INT TERM

# run_case NAME TOKEN [EXAMPLES]: one daemon, one schemathesis run. TOKEN empty: no
# auth_token; TOKEN `user`: no auth_token, an admin user made by `stagecal users add`
# whose token schemathesis sends.
run_case() {
    local name=$1 token=$2 examples=${3:-$ST_EXAMPLES}
    local dir="$work/$name"
    mkdir -p "$dir"
    {
        echo "[daemon]"
        echo "recordings_dir = \"$dir/recordings\""
        echo "data_dir = \"$dir/var\""
        echo "max_sessions = 2"
        echo "shutdown_timeout_s = 10.0"
        [ -n "$token" ] && [ "$token" != user ] && echo "auth_token = \"$token\""
        echo "[nightly]"
        echo "out_dir = \"$dir/reports\""
    } >"$dir/stagecal.toml"
    if [ "$token" = user ]; then
        token=$("$bin" users add "fuzzer-$(od -An -N4 -tx1 /dev/urandom | tr -d ' \n')" --role admin --config "$dir/stagecal.toml" 2>/dev/null)
        [ -n "$token" ] || { echo "$name: stagecal users add printed no token"; exit 1; }
    fi

    # The listening line is on stdout, the log on stderr: both into daemon.log.
    "$bin" serve --config "$dir/stagecal.toml" --bind 127.0.0.1:0 >"$dir/daemon.log" 2>&1 &
    pid=$!
    local url=
    for _ in $(seq 1 300); do
        url=$(sed -n 's/^stagecal serve: listening on \(http:[^ ]*\).*/\1/p' "$dir/daemon.log")
        [ -n "$url" ] && break
        kill -0 "$pid" 2>/dev/null || { cat "$dir/daemon.log"; echo "the daemon died at start"; exit 1; }
        sleep 0.1
    done
    [ -n "$url" ] || { cat "$dir/daemon.log"; echo "the daemon did not start"; exit 1; }

    # The description as this configuration makes it true: without a token it is used
    # as is (security optional); with a token, the no-token alternative `{}` is dropped
    # from every operation's `security`, so the bearer token is required.
    local spec="$dir/openapi.json"
    python3 - "$spec" "$token" <<'EOF'
import json, sys
out, token = sys.argv[1], sys.argv[2]
doc = json.load(open("deploy/openapi.json"))
if token:
    for item in doc["paths"].values():
        for op in item.values():
            if isinstance(op, dict) and "security" in op:
                op["security"] = [s for s in op["security"] if s]
json.dump(doc, open(out, "w"))
EOF

    local conf="$dir/schemathesis.toml"
    {
        cat .ci/schemathesis.toml
        if [ -n "$token" ]; then
            echo
            echo "[auth.openapi.bearerAuth]"
            echo "bearer = \"$token\""
        fi
    } >"$conf"

    echo "== schemathesis $ST_VERSION, $name: $url (seed $ST_SEED, $examples examples per operation)"
    local start=$SECONDS rc=0
    # Without a token, the first user the fuzzer adds (`createUser` needs no token on
    # an open daemon) would close the daemon to the rest of the run: the users routes
    # are fuzzed in the token and users configurations only.
    local only_open=()
    [ -z "$token" ] && only_open=(--exclude-operation-id createUser --exclude-operation-id deleteUser)
    # Bounded, so that a daemon that stops answering fails CI rather than stalls it:
    # at 1000 examples a run took 5 to 8 minutes on an idle 2-core machine with the
    # three side by side, and over 10 on a loaded one.
    timeout 900 python3 -m schemathesis.cli --config-file "$conf" run "$spec" \
        --url "$url" \
        --checks all \
        --phases examples,coverage,fuzzing,stateful \
        --seed "$ST_SEED" \
        --max-examples "$examples" \
        --generation-database none \
        --workers 1 \
        --no-color \
        --request-timeout 20 \
        --report junit --report-dir "$dir/report" "${only_open[@]}" || rc=$?
    echo "== $name: schemathesis exit $rc after $((SECONDS - start)) s"

    # The daemon must still answer, and stop cleanly.
    if ! curl -fsS --max-time 10 "$url/healthz" >/dev/null; then
        echo "$name: the daemon does not answer /healthz after the run"
        rc=1
    fi
    daemon_stop "$dir/daemon.log" "$name" || rc=1
    return "$rc"
}

# Both configurations run at once, each with its own daemon (a subshell keeps its own
# `pid`, stopped by its own EXIT trap if it fails half-way), whatever the other finds:
# schemathesis and a daemon take one core each, so two runs side by side take about as
# long as one. Their outputs are printed one after the other; any finding fails the
# script.
case_in_background() {
    local name=$1 token=$2 examples=${3:-$ST_EXAMPLES}
    (
        trap '[ -n "${pid:-}" ] && kill -TERM "$pid" 2>/dev/null; wait' EXIT
        trap 'exit 143' TERM
        run_case "$name" "$token" "$examples"
    ) >"$work/$name.out" 2>&1 &
    cases+=("$name:$!")
}
cases=()
trap 'for c in "${cases[@]}"; do kill -TERM "${c#*:}" 2>/dev/null; done; daemon_cleanup' EXIT
case_in_background no-token ""
case_in_background token "ci-$(od -An -N8 -tx1 /dev/urandom | tr -d ' \n')"
# The users' configuration: every route as an admin user, with a fifth of the budget
# (the routes and their bodies are the token case's; what differs is who is asking).
case_in_background users user "${ST_EXAMPLES_USERS:-$((ST_EXAMPLES / 5))}"
status=0
for c in "${cases[@]}"; do
    wait "${c#*:}" || status=1
    cat "$work/${c%%:*}.out"
done
cases=()
if [ "$status" != 0 ]; then
    echo "== schemathesis: findings above (failures, errors, or the daemon's health)"
    exit 1
fi
echo "== schemathesis: no failures, no errors, in all three configurations"
