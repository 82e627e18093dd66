#!/bin/sh
# Shared-queue throughput (docs/DEPLOY.md): 1, 2, 3 shelld nodes on one redis-server, all on
# this machine, against one in-process node as the baseline. JOBS small jobs (the sphere at
# resolution 32) are sent CONC at a time as POST /shell?wait=true, spread round-robin over
# the nodes; every answer must be a 200 mesh. Prints a Markdown table: jobs per second, the
# mean time a client waited for its mesh, and the CPU time the nodes and Redis spent per job
# (from /proc, so it does not depend on what else runs on the machine).
#   BUILD=build sh bench/redis_nodes.sh
# Knobs (environment): JOBS (60), CONC (8), NODES_LIST ("1 2 3"), WORKERS (1 per node),
# THREADS (1 OpenMP thread per job), RES (32), MESH (tests/data/sphere.obj).
set -eu
BUILD=${BUILD:-build}
cd "$(dirname "$0")/.."
ROOT=$(pwd)
SHELLD="$ROOT/$BUILD/shelld"
JOBS=${JOBS:-60}
CONC=${CONC:-8}
NODES_LIST=${NODES_LIST:-1 2 3}
WORKERS=${WORKERS:-1}
THREADS=${THREADS:-1}
RES=${RES:-32}
MESH=${MESH:-tests/data/sphere.obj}
PY=/usr/bin/python3
[ -x "$SHELLD" ] || { echo "bench: $SHELLD is missing: run make first" >&2; exit 1; }
TMP=$(mktemp -d)
cleanup() {
    for p in $(cat "$TMP/pids" "$TMP/pids.redis" 2>/dev/null); do kill -9 "$p" 2>/dev/null || true; done
    rm -rf "$TMP"
}
trap cleanup EXIT
trap 'exit 1' INT TERM
draco_encoder -i "$MESH" -o "$TMP/mesh.drc" -qp 14 >/dev/null
free_port() {
    $PY -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
}
# node LOG flags...: starts shelld (pid into $TMP/pids), sets U to its URL
node() {
    log=$1
    shift
    "$SHELLD" --host 127.0.0.1 --port 0 --workers "$WORKERS" --threads "$THREADS" \
        --queue 1000 "$@" >/dev/null 2>"$log" &
    echo $! >>"$TMP/pids"
    i=0
    while [ $i -lt 100 ]; do
        p=$(sed -n 's/.*listening on http:\/\/127\.0\.0\.1:\([0-9]*\).*/\1/p' "$log" | head -n 1)
        [ -n "$p" ] && { U="http://127.0.0.1:$p"; return 0; }
        sleep 0.1
        i=$((i + 1))
    done
    echo "bench: shelld did not start: $(cat "$log")" >&2
    exit 1
}
stop_all() {
    for p in $(cat "$TMP/pids" 2>/dev/null); do
        kill -TERM "$p" 2>/dev/null || true
        while kill -0 "$p" 2>/dev/null; do sleep 0.1; done
    done
    : >"$TMP/pids"
}
# cpu PIDFILE: CPU seconds (user + system) used so far by the processes listed in PIDFILE
cpu() {
    t=0
    for p in $(cat "$1" 2>/dev/null); do
        t=$(awk -v t="$t" -v hz="$HZ" '{ print t + ($14 + $15) / hz }' "/proc/$p/stat")
    done
    echo "$t"
}
HZ=$(getconf CLK_TCK)
# run LABEL URL...: JOBS jobs over the URLs; prints one table row
run() {
    label=$1
    shift
    : >"$TMP/urls"
    for u in "$@"; do echo "$u" >>"$TMP/urls"; done
    n=$#
    for u in "$@"; do   # warm-up: one job per node
        curl -s -o /dev/null -H 'Content-Type: application/x-draco' --data-binary "@$TMP/mesh.drc" \
            "$u/shell?wait=true&resolution=$RES"
    done
    k=0
    : >"$TMP/jobs"
    while [ $k -lt "$JOBS" ]; do
        sed -n "$((k % n + 1))p" "$TMP/urls" >>"$TMP/jobs"
        k=$((k + 1))
    done
    c0=$(cpu "$TMP/pids")
    r0=$(cpu "$TMP/rpid")
    t0=$(date +%s.%N)
    xargs -P "$CONC" -I{} curl -s -o /dev/null -m 600 -w '%{http_code} %{time_total}\n' \
        -H 'Content-Type: application/x-draco' --data-binary "@$TMP/mesh.drc" \
        "{}/shell?wait=true&resolution=$RES" <"$TMP/jobs" >"$TMP/out"
    t1=$(date +%s.%N)
    c1=$(cpu "$TMP/pids")
    r1=$(cpu "$TMP/rpid")
    ok=$(grep -c '^200 ' "$TMP/out" || true)
    [ "$ok" = "$JOBS" ] || { echo "bench: only $ok of $JOBS jobs answered 200" >&2; exit 1; }
    awk -v a="$t0" -v b="$t1" -v j="$JOBS" -v l="$label" -v w="$WORKERS" -v c="$c1" \
        -v cc="$c0" -v r="$r1" -v rr="$r0" -v u="$(cat /proc/loadavg | cut -d' ' -f1)" '
        { s += $2 } END { printf "| %s | %d | %.1f | %.2f | %.2f | %.2f | %.1f | %s |\n", l, w,
            b - a, j / (b - a), s / NR, (c - cc) / j, 1000 * (r - rr) / j, u }' "$TMP/out"
}

echo "Load before: $(uptime | sed 's/.*load average/load average/')"
echo
echo "| nodes | workers per node | seconds for $JOBS jobs | jobs / s | mean wait per job (s) | shelld CPU s per job | Redis CPU ms per job | load (1 min) after |"
echo "|---|---|---|---|---|---|---|---|"
node "$TMP/inproc.log"
run "1, in-process (no Redis)" "$U"
stop_all
for nn in $NODES_LIST; do
    RP=$(free_port)
    redis-server --port "$RP" --bind 127.0.0.1 --save '' --appendonly no --dir "$TMP" \
        >"$TMP/redis.log" 2>&1 &
    RPID=$!
    echo "$RPID" >>"$TMP/pids.redis"
    echo "$RPID" >"$TMP/rpid"
    i=0
    until redis-cli -p "$RP" ping 2>/dev/null | grep -q PONG; do
        sleep 0.1; i=$((i + 1)); [ $i -lt 100 ] || { echo "bench: no redis" >&2; exit 1; }
    done
    urls=""
    k=1
    while [ $k -le "$nn" ]; do
        node "$TMP/n$k.log" --queue-url "redis://127.0.0.1:$RP/0"
        urls="$urls $U"
        k=$((k + 1))
    done
    # shellcheck disable=SC2086
    run "$nn, Redis" $urls
    stop_all
    kill -9 "$RPID" 2>/dev/null || true
    wait "$RPID" 2>/dev/null || true
    : >"$TMP/rpid"
done
echo
echo "Load after: $(uptime | sed 's/.*load average/load average/'); $(nproc) cores."
