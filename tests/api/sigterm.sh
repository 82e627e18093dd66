#!/bin/sh
# shelld shutdown: SIGTERM while a job runs -> /readyz and POST /shell answer 503, the
# queued job is canceled, the running one finishes and its stream ends, exit status 0.
# With a short --drain-timeout the running job is canceled instead and a held
# POST ?wait=true gets a 503 problem; still exit status 0.
. "$(dirname "$0")/lib/common.sh"
bunny_drc
start_shelld --workers 1 --queue 4 --drain-timeout 120

[ "$(req "$TMP/a" -F "mesh=@$DRC" -F 'params={"resolution":256}' "$URL/shell")" = 202 ] || fail "job A"
A=$(jq -r .id "$TMP/a.body")
[ "$(req "$TMP/b" -F "mesh=@$DRC" -F 'params={"resolution":32}' "$URL/shell")" = 202 ] || fail "job B"
B=$(jq -r .id "$TMP/b.body")
wait_state "$A" running 20
curl -s -N -m 60 "$URL/jobs/$A/events" >"$TMP/a.sse" &
SSE=$!
sleep 0.3
kill -TERM "$PID"
sleep 0.5
code=$(req "$TMP/ready" "$URL/readyz")
expect_problem "$TMP/ready" 503 "$code"
code=$(req "$TMP/c" -F "mesh=@$DRC" "$URL/shell")
expect_problem "$TMP/c" 503 "$code"
st=$(curl -s -m 5 "$URL/jobs/$B" | jq -r .status)
# the Redis store leaves a queued job in the shared queue for another node
want=canceled
[ "$SM_STORE" = redis ] && want=queued
[ "$st" = $want ] || fail "queued job is $st during drain, expected $want"
note "draining: /readyz 503, POST 503, queued job canceled"
stop_shelld 90
[ "$RC" = 0 ] || fail "exit status $RC after SIGTERM"
wait "$SSE"
grep '^event:' "$TMP/a.sse" | tail -n 1 | grep -q succeeded || fail "running job did not finish: $(grep '^event:' "$TMP/a.sse" | tail -n 2)"
grep -q "job=$A succeeded" "$LOG" || fail "log: A did not succeed"
note "running job finished during the drain, stream closed, exit 0"

start_shelld --workers 1 --drain-timeout 1
(req "$TMP/w" -F "mesh=@$DRC" -F 'params={"resolution":512,"layers":3}' "$URL/shell?wait=true" >"$TMP/w.code") &
HOLD=$!
i=0
until grep -q "started on worker" "$LOG" || [ $i -ge 100 ]; do sleep 0.1; i=$((i + 1)); done
t0=$(date +%s)
kill -TERM "$PID"
stop_shelld 30
[ "$RC" = 0 ] || fail "exit status $RC after SIGTERM with drain timeout"
wait "$HOLD"
expect_problem "$TMP/w" 503 "$(cat "$TMP/w.code")"
lim=10
case "$BUILD" in *sanitize*|*tsan*) lim=40;; esac
[ $(( $(date +%s) - t0 )) -le $lim ] || fail "shutdown took $(( $(date +%s) - t0 )) s"
grep -q "drain timeout" "$LOG" || fail "no drain timeout in the log"
note "drain timeout: job canceled, held wait=true got 503, exit 0 in $(( $(date +%s) - t0 )) s"
echo PASS
