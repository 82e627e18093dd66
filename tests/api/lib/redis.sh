# shellmesh API tests on the shared queue: a real redis-server on a free loopback port in
# the test's temp dir, and several shelld nodes on it. Sourced after lib/common.sh.
#   start_redis            starts (or restarts, same port) redis-server; sets REDIS_PORT, QURL
#   kill_redis             SIGKILL (an outage: nothing is saved)
#   start_node NAME flags  starts build/shelld --queue $QURL on a free port; sets NAME_URL,
#                          NAME_PID and NAME_LOG
#   kill_node NAME         SIGKILL
#   stop_node NAME [S]     SIGTERM, waits at most S seconds (30); sets RC
# The EXIT trap kills every node and Redis.
command -v redis-server >/dev/null 2>&1 || fail "redis-server is not installed (scripts/install-deps.sh)"
REDIS_PID=""
REDIS_PORT=""
NODES=""
QURL=""

free_port() {
    $PY -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
}

cleanup_redis() {
    for n in $NODES; do
        eval "p=\${${n}_PID:-}"
        if [ -n "$p" ]; then
            kill -9 "$p" 2>/dev/null
            wait "$p" 2>/dev/null
        fi
    done
    if [ -n "$REDIS_PID" ]; then
        kill -9 "$REDIS_PID" 2>/dev/null
        wait "$REDIS_PID" 2>/dev/null
    fi
    cleanup
}
trap cleanup_redis EXIT

# fail, with the logs of every node
failn() {
    echo "FAIL: $*"
    for n in $NODES; do
        eval "l=\${${n}_LOG:-}"
        [ -f "$l" ] && { echo "--- node $n (last 20 lines)"; tail -n 20 "$l"; }
    done
    [ -f "$TMP/redis.log" ] && { echo "--- redis"; tail -n 5 "$TMP/redis.log"; }
    exit 1
}

start_redis() {
    [ -n "$REDIS_PORT" ] || REDIS_PORT=$(free_port)
    QURL="redis://127.0.0.1:$REDIS_PORT/0"
    rc=0
    redis_launch "$REDIS_PORT" "$TMP/redis" "$TMP/redis.log" || rc=$?
    REDIS_PID=$LAUNCHED_PID
    case $rc in
        0) return 0 ;;
        1) failn "redis-server exited at start-up" ;;
        *) failn "redis-server did not answer within 10 s" ;;
    esac
}

kill_redis() {
    kill -9 "$REDIS_PID" 2>/dev/null
    wait "$REDIS_PID" 2>/dev/null
    REDIS_PID=""
}

start_node() {
    name=$1
    shift
    [ -x "$SHELLD" ] || fail "$SHELLD is not built"
    log="$TMP/node-$name.log"
    : >"$log"
    "$SHELLD" --host 127.0.0.1 --port 0 --queue "$QURL" "$@" 2>>"$log" &
    pid=$!
    eval "${name}_PID=$pid ${name}_LOG=$log"
    case " $NODES " in *" $name "*) ;; *) NODES="$NODES $name";; esac
    i=0
    while [ $i -lt 100 ]; do
        port=$(sed -n 's/.*listening on http:\/\/127\.0\.0\.1:\([0-9]*\).*/\1/p' "$log" | head -n 1)
        if [ -n "$port" ]; then
            eval "${name}_URL=http://127.0.0.1:$port"
            return 0
        fi
        kill -0 "$pid" 2>/dev/null || failn "node $name exited at start-up"
        sleep 0.1
        i=$((i + 1))
    done
    failn "node $name did not report its port within 10 s"
}

kill_node() {
    eval "p=\$${1}_PID"
    kill -9 "$p" 2>/dev/null
    wait "$p" 2>/dev/null
    eval "${1}_PID="
}

stop_node() {
    eval "p=\$${1}_PID"
    lim=${2:-30}
    kill -TERM "$p" 2>/dev/null
    i=0
    while kill -0 "$p" 2>/dev/null && [ $i -lt $((lim * 10)) ]; do
        sleep 0.1
        i=$((i + 1))
    done
    kill -0 "$p" 2>/dev/null && failn "node $1 still running $lim s after SIGTERM"
    wait "$p"
    RC=$?
    eval "${1}_PID="
}

# jstate URL ID: the job's status ("" when the request fails)
jstate() {
    curl -s -m 5 "$1/jobs/$2" | jq -r '.status // empty' 2>/dev/null
}

# wait_job URL ID STATE [SECONDS]: polls one node until the job has that status.
wait_job() {
    lim=${4:-60}
    i=0
    while [ $i -lt $((lim * 5)) ]; do
        st=$(jstate "$1" "$2")
        [ "$st" = "$3" ] && return 0
        case "$st" in succeeded|failed|canceled)
            failn "job $2 ended $st, expected $3: $(curl -s -m 5 "$1/jobs/$2")";;
        esac
        sleep 0.2
        i=$((i + 1))
    done
    failn "job $2 not $3 after $lim s (last: $st)"
}

# pid_of_node NODEID: the pid inside a node id (host-PID-random)
pid_of_node() {
    echo "$1" | sed 's/.*-\([0-9]*\)-[0-9a-f]*$/\1/'
}
