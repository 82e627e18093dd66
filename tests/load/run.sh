#!/bin/sh
# shellmesh: bounded load test of shelld on 127.0.0.1 (make load).
#   LOAD_SECONDS (30)  LOAD_CONNS (16)  LOAD_SSE (200)  LOAD_WORKERS (3)  LOAD_QUEUE (64)
# Starts the daemon, warms it up with one job and records its memory (VmRSS), then starts
# one long job (the bunny at resolution 384, one thread per job, so it keeps one of the
# workers busy for the whole run) that LOAD_SSE idle subscribers watch over SSE, and runs
# tests/load/shload.c: LOAD_CONNS keep-alive connections submitting small jobs (an
# octahedron, resolution 16, 16 diagnostic samples) and polling each, for LOAD_SECONDS. Then: every accepted job
# must have succeeded (none lost; each is then deleted), every subscriber must still be
# open, the long job is canceled, the store is empty again, the daemon is healthy and ready,
# and its memory is printed against the start. Exit status 0 when all of that holds.
set -u
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
. "$ROOT/tests/api/lib/common.sh"
SECONDS_=${LOAD_SECONDS:-30}
CONNS=${LOAD_CONNS:-16}
NSSE=${LOAD_SSE:-200}
WORKERS=${LOAD_WORKERS:-3}
QUEUE=${LOAD_QUEUE:-64}
LOAD="$ROOT/$BUILD/load/shload"
[ -x "$LOAD" ] || fail "$LOAD is not built"
$PY "$ROOT/tests/api/lib/bad_inputs.py" "$TMP/in" >/dev/null || fail "inputs"
rss() { awk '/^VmRSS/ {print $2}' "/proc/$PID/status"; }
echo "load: $(nproc) cores, $(uptime | sed 's/.*load average/load average/')"
# every client is 127.0.0.1: its connection limit must hold the subscribers and the load
start_shelld --workers "$WORKERS" --queue "$QUEUE" --max-streams $((NSSE + 64)) \
    --threads 1 --heartbeat 5 --max-conns-per-ip $((NSSE + 128)) \
    --max-conns $((NSSE + 256))
port=${URL##*:}
code=$(req "$TMP/warm" -H 'Content-Type: application/x-draco' \
    --data-binary "@$TMP/in/good_octa.drc" "$URL/shell?wait=true&resolution=16")
[ "$code" = 200 ] || fail "warm-up job: $code"
[ "$(req "$TMP/wd" -X DELETE "$URL/jobs/$(header X-Job-Id "$TMP/warm.headers")")" = 204 ] ||
    fail "delete the warm-up job"
rss0=$(rss)
bunny_drc
code=$(req "$TMP/long" -F "mesh=@$DRC" -F 'params={"resolution":384}' "$URL/shell")
[ "$code" = 202 ] || fail "long job: $code"
LONG=$(jq -r .id "$TMP/long.body")
echo "shelld pid $PID on port $port: workers $WORKERS, queue $QUEUE; VmRSS after warm-up ${rss0} kB"
echo "command: $LOAD --port $port --conns $CONNS --seconds $SECONDS_ --mesh good_octa.drc" \
    "--query resolution=16&diag_samples=16 --sse $NSSE --sse-job LONG --delete 1 --max-jobs 9000"
"$LOAD" --port "$port" --conns "$CONNS" --seconds "$SECONDS_" --mesh "$TMP/in/good_octa.drc" \
    --query "resolution=16&diag_samples=16" --sse "$NSSE" --sse-job "$LONG" --delete 1 \
    --max-jobs 9000 >"$TMP/load.out" 2>"$TMP/load.err"
rc=$?
cat "$TMP/load.out"
head -n 5 "$TMP/load.err"
rss1=$(rss)
echo "VmRSS right after the load: ${rss1} kB"
[ "$rc" = 0 ] || fail "load client: jobs lost or subscribers dropped (exit $rc)"
code=$(req "$TMP/del" -X DELETE "$URL/jobs/$LONG")
[ "$code" = 202 ] || [ "$code" = 204 ] || fail "cancel the long job: $code"
wait_state "$LONG" canceled 60
[ "$(req "$TMP/del2" -X DELETE "$URL/jobs/$LONG")" = 204 ] || fail "delete the long job"
healthy
code=$(req "$TMP/ready" "$URL/readyz")
[ "$code" = 200 ] || fail "not ready after the load: $code"
# every job was deleted: the store must be empty (at once; the loop only allows for a
# slow machine)
i=0
while [ $i -lt 300 ]; do
    left=$(curl -s -m 5 "$URL/metrics" | awk '/^shelld_jobs\{/ {n += $2} END {print n + 0}')
    [ "$left" = 0 ] && break
    sleep 0.2
    i=$((i + 1))
done
[ "$left" = 0 ] || fail "$left jobs still stored after deleting them all"
rss2=$(rss)
curl -s -m 5 "$URL/metrics" | grep -E '^shelld_(rejects_total|jobs_finished_total|http_requests_total)' \
    >"$TMP/metrics.txt"
echo "store empty: VmRSS ${rss2} kB (start ${rss0} kB, +$(( (rss2 - rss0) / 1024 )) MiB)"
sed 's/^/  /' "$TMP/metrics.txt"
stop_shelld
[ "$RC" = 0 ] || fail "exit status $RC"
echo "PASS"
