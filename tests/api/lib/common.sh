# shellmesh API tests: shared helpers, sourced by tests/api/*.sh (POSIX sh).
# start_shelld [flags...] starts build/shelld on a free loopback port (--port 0, the bound
# port is read from its "listening on" log line) and sets URL; the EXIT trap always kills it.
# SM_STORE chooses the job store of every start_shelld: local (in-process, the default) or
# redis (a redis-server on a free loopback port in the test's temp dir, started on the first
# start_shelld; each start_shelld gets a fresh key prefix, so a restarted daemon starts
# empty, as the in-process store does). store_only STORE REASON skips the rest of a script
# (exit 0, a SKIP line) on the other store.
set -u
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
BUILD=${BUILD:-build}
SHELLD="$ROOT/$BUILD/shelld"
PY=/usr/bin/python3
TMP=$(mktemp -d)
PID=""
URL=""
LOG="$TMP/shelld.log"
SM_STORE=${SM_STORE:-local}
STORE_REDIS_PID=""
STORE_REDIS_PORT=""
STORE_STARTS=0
case "$SM_STORE" in
    local|redis) ;;
    *) echo "FAIL: SM_STORE must be local or redis (got '$SM_STORE')"; exit 1 ;;
esac

cleanup() {
    if [ -n "$PID" ]; then
        kill -9 "$PID" 2>/dev/null
        wait "$PID" 2>/dev/null
    fi
    if [ -n "$STORE_REDIS_PID" ]; then
        kill -9 "$STORE_REDIS_PID" 2>/dev/null
        wait "$STORE_REDIS_PID" 2>/dev/null
    fi
    rm -rf "$TMP"
}
trap cleanup EXIT
trap 'exit 1' INT TERM

fail() {
    echo "FAIL: $*"
    if [ -f "$LOG" ]; then
        echo "--- shelld log (last 25 lines)"
        tail -n 25 "$LOG"
    fi
    exit 1
}

note() {
    echo "ok: $*"
}

store_only() {
    if [ "$SM_STORE" != "$1" ]; then
        echo "SKIP: $2 (SM_STORE=$SM_STORE)"
        exit 0
    fi
}

# redis_launch PORT DIR LOG: a redis-server on 127.0.0.1:PORT without persistence (data in
# DIR, output appended to LOG), in the background; sets LAUNCHED_PID. Returns once it answers
# PING: 0, or 1 if it exited, 2 if it did not answer within 10 s.
redis_launch() {
    mkdir -p "$2"
    redis-server --port "$1" --bind 127.0.0.1 --save '' --appendonly no \
        --dir "$2" --daemonize no >>"$3" 2>&1 &
    LAUNCHED_PID=$!
    i=0
    while [ $i -lt 100 ]; do
        redis-cli -p "$1" ping 2>/dev/null | grep -q PONG && return 0
        kill -0 "$LAUNCHED_PID" 2>/dev/null || return 1
        sleep 0.1
        i=$((i + 1))
    done
    return 2
}

# Starts the redis-server of SM_STORE=redis once; sets STORE_REDIS_PORT.
store_redis_up() {
    [ -n "$STORE_REDIS_PID" ] && return 0
    command -v redis-server >/dev/null 2>&1 ||
        fail "SM_STORE=redis: redis-server is not installed (scripts/install-deps.sh)"
    STORE_REDIS_PORT=$($PY -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
    rc=0
    redis_launch "$STORE_REDIS_PORT" "$TMP/store-redis" "$TMP/store-redis.log" || rc=$?
    STORE_REDIS_PID=$LAUNCHED_PID
    case $rc in
        0) return 0 ;;
        1) fail "redis-server exited at start-up" ;;
        *) fail "redis-server did not answer within 10 s" ;;
    esac
}

start_shelld() {
    [ -x "$SHELLD" ] || fail "$SHELLD is not built"
    : >"$LOG"
    if [ "$SM_STORE" = redis ]; then
        store_redis_up
        STORE_STARTS=$((STORE_STARTS + 1))
        set -- --queue-url "redis://127.0.0.1:$STORE_REDIS_PORT/0" \
            --queue-prefix "t$STORE_STARTS:" "$@"
    fi
    "$SHELLD" --host 127.0.0.1 --port 0 "$@" 2>>"$LOG" &
    PID=$!
    i=0
    while [ $i -lt 100 ]; do
        port=$(sed -n 's/.*listening on https\{0,1\}:\/\/127\.0\.0\.1:\([0-9]*\).*/\1/p' "$LOG" | head -n 1)
        if [ -n "$port" ]; then
            scheme=$(sed -n 's/.*listening on \(https\{0,1\}\):.*/\1/p' "$LOG" | head -n 1)
            URL="$scheme://127.0.0.1:$port"
            return 0
        fi
        kill -0 "$PID" 2>/dev/null || fail "shelld exited at start-up"
        sleep 0.1
        i=$((i + 1))
    done
    fail "shelld did not report its port within 10 s"
}

# Sends SIGTERM and waits (at most $1 seconds, default 60) for exit; sets RC.
stop_shelld() {
    lim=${1:-60}
    kill -TERM "$PID" 2>/dev/null
    i=0
    while kill -0 "$PID" 2>/dev/null && [ $i -lt $((lim * 10)) ]; do
        sleep 0.1
        i=$((i + 1))
    done
    if kill -0 "$PID" 2>/dev/null; then
        fail "shelld still running $lim s after SIGTERM"
    fi
    wait "$PID"
    RC=$?
    PID=""
}

# Sets DRC to the bunny as Draco: tests/data/bunny.drc if present, else encoded (-qp 14).
bunny_drc() {
    DRC="$TMP/bunny.drc"
    if [ -f "$ROOT/tests/data/bunny.drc" ]; then
        cp "$ROOT/tests/data/bunny.drc" "$DRC"
    else
        draco_encoder -i "$ROOT/tests/data/bunny.obj" -o "$DRC" -qp 14 >/dev/null ||
            fail "draco_encoder failed"
    fi
}

# req OUT_PREFIX curl-args...: runs curl (REQ_TIMEOUT s limit, 30); writes OUT_PREFIX.body, .headers;
# prints the status code.
req() {
    out=$1
    shift
    curl -s -m "${REQ_TIMEOUT:-30}" -o "$out.body" -D "$out.headers" -w '%{http_code}' "$@"
}

# header NAME FILE: value of a response header (case-insensitive), CR stripped.
header() {
    grep -i "^$1:" "$2" | head -n 1 | sed 's/^[^:]*: *//' | tr -d '\r'
}

# expect_problem PREFIX STATUS GOT: the answer is problem+json with that status.
expect_problem() {
    [ "$3" = "$2" ] || fail "$1: status $3, expected $2: $(cat "$1.body" 2>/dev/null)"
    ct=$(header Content-Type "$1.headers")
    [ "$ct" = "application/problem+json" ] || fail "$1: Content-Type '$ct' for status $2"
    jq -e --argjson s "$2" '.status == $s and (.type | startswith("urn:shellmesh:problem:"))
        and (.title | length > 0) and (.detail | length > 0)' "$1.body" >/dev/null ||
        fail "$1: not a problem document: $(cat "$1.body")"
}

# wait_state ID STATE [SECONDS]: polls GET /jobs/ID until its status is STATE.
wait_state() {
    lim=${3:-60}
    i=0
    while [ $i -lt $((lim * 5)) ]; do
        st=$(curl -s -m 5 "$URL/jobs/$1" | jq -r .status)
        [ "$st" = "$2" ] && return 0
        case "$st" in succeeded|failed|canceled) [ "$st" != "$2" ] &&
            fail "job $1 ended $st, expected $2: $(curl -s -m 5 "$URL/jobs/$1")";;
        esac
        sleep 0.2
        i=$((i + 1))
    done
    fail "job $1 not $2 after $lim s (last: $st)"
}

healthy() {
    [ "$(curl -s -m 5 -o /dev/null -w '%{http_code}' "$URL/healthz")" = 200 ] ||
        fail "daemon not healthy"
}
