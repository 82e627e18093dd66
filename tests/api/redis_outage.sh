#!/bin/sh
# Shared queue, Redis away: a node started before Redis serves /healthz, answers 503
# queue-unavailable (with Retry-After) on /readyz, POST /shell and job routes, and recovers
# by itself once Redis is up; Redis killed mid-job and restarted empty (no persistence):
# the same 503s meanwhile, no crash, the lost job is 404 afterwards, new jobs run (the
# consumer group is recreated); a bad --queue-url is refused at start-up.
. "$(dirname "$0")/lib/common.sh"
. "$(dirname "$0")/lib/redis.sh"
bunny_drc

code=0
"$SHELLD" --port 0 --queue redis://127.0.0.1:notaport >"$TMP/bad.out" 2>&1 || code=$?
[ "$code" = 2 ] && grep -q "port must be in 1..65535" "$TMP/bad.out" ||
    failn "bad URL: exit $code $(cat "$TMP/bad.out")"
"$SHELLD" --port 0 --queue-url http://x >"$TMP/bad.out" 2>&1 && failn "http:// URL accepted"
note "bad --queue URLs refused at start-up (exit 2)"

REDIS_PORT=$(free_port)
QURL="redis://127.0.0.1:$REDIS_PORT/0"
start_node A --workers 1 --job-timeout 60

# expect_down PREFIX CODE: 503 queue-unavailable with Retry-After
expect_down() {
    expect_problem "$1" 503 "$2"
    jq -e '.type == "urn:shellmesh:problem:queue-unavailable"' "$1.body" >/dev/null ||
        failn "not queue-unavailable: $(cat "$1.body")"
    [ "$(header Retry-After "$1.headers")" -gt 0 ] 2>/dev/null || failn "503 without Retry-After"
}
check_down() {
    [ "$(curl -s -m 5 -o /dev/null -w '%{http_code}' "$A_URL/healthz")" = 200 ] || failn "healthz"
    code=$(req "$TMP/rz" "$A_URL/readyz")
    expect_down "$TMP/rz" "$code"
    code=$(req "$TMP/p" -F "mesh=@$DRC" -F 'params={"resolution":32}' "$A_URL/shell")
    expect_down "$TMP/p" "$code"
    code=$(req "$TMP/g" "$A_URL/jobs/0123456789abcdef0123456789abcdef")
    expect_down "$TMP/g" "$code"
    code=$(req "$TMP/e" "$A_URL/jobs/0123456789abcdef0123456789abcdef/events")
    expect_down "$TMP/e" "$code"
    code=$(req "$TMP/d" -X DELETE "$A_URL/jobs/0123456789abcdef0123456789abcdef")
    expect_down "$TMP/d" "$code"
}
# wait_ready SECONDS: until /readyz is 200
wait_ready() {
    i=0
    while [ $i -lt $(($1 * 5)) ]; do
        [ "$(curl -s -m 5 -o /dev/null -w '%{http_code}' "$A_URL/readyz")" = 200 ] && return 0
        sleep 0.2
        i=$((i + 1))
    done
    failn "readyz not 200 within $1 s after Redis came back"
}

check_down
note "Redis not started: healthz 200; readyz, submit, status, events, delete 503 queue-unavailable"
start_redis
wait_ready 15
code=$(req "$TMP/w" -m 120 -F "mesh=@$DRC" -F 'params={"resolution":32}' "$A_URL/shell?wait=true")
[ "$code" = 200 ] || failn "job after Redis came up: $code $(cat "$TMP/w.body")"
grep -q "reachable again" "$A_LOG" || failn "no recovery logged"
note "Redis started: ready again, a wait=true job succeeds"

# Redis dies mid-job and comes back empty
[ "$(req "$TMP/s" -F "mesh=@$DRC" -F 'params={"resolution":128,"layers":2}' "$A_URL/shell")" = 202 ] ||
    failn "submit long job"
ID=$(jq -r .id "$TMP/s.body")
wait_job "$A_URL" "$ID" running 30
curl -s -N -m 60 "$A_URL/jobs/$ID/events" >"$TMP/s.sse" &
SSE=$!
sleep 0.5
kill_redis
check_down
wait "$SSE"
grep -q '^event: started$' "$TMP/s.sse" || failn "event stream before the outage"
note "Redis killed mid-job: 503 queue-unavailable everywhere, the event stream ended, node alive"
sleep 1
start_redis
wait_ready 15
code=$(req "$TMP/g" "$A_URL/jobs/$ID")
expect_problem "$TMP/g" 404 "$code"
code=$(req "$TMP/w2" -m 120 -F "mesh=@$DRC" -F 'params={"resolution":32}' "$A_URL/shell?wait=true")
[ "$code" = 200 ] || failn "job after Redis restart: $code $(cat "$TMP/w2.body")"
note "Redis restarted empty: the lost job is 404, new jobs succeed"

# wait=true while Redis goes away: 503, not a hung request
[ "$(req "$TMP/s4" -F "mesh=@$DRC" -F 'params={"resolution":128,"layers":2}' "$A_URL/shell")" = 202 ] ||
    failn "submit long job 2"
J4=$(jq -r .id "$TMP/s4.body")
wait_job "$A_URL" "$J4" running 30
(req "$TMP/w3" -m 60 -F "mesh=@$DRC" -F 'params={"resolution":32}' "$A_URL/shell?wait=true" >"$TMP/w3.code") &
WP=$!
sleep 1
kill_redis
wait "$WP"
expect_down "$TMP/w3" "$(cat "$TMP/w3.code")"
note "wait=true held while Redis died: 503 queue-unavailable"
start_redis
wait_ready 15
stop_node A 30
[ "$RC" = 0 ] || failn "exit status $RC"

# The shared result store's limits: --max-results-bytes evicts the oldest result (404 on
# every node), a result larger than the store fails with 422 result-limit; deleting gives
# the bytes back; --job-timeout fails a long job with 422 time-limit; --result-ttl expires
# finished jobs. The store holds shell binaries (proto/shellbin.h): the bunny at resolution
# 32 is 320 KB with 1 layer, 568 KB with 2, so 450K holds one of the first and none of the
# second.
start_node B --workers 1 --max-results-bytes 450K --queue 1
A_URL=$B_URL
wait_ready 15
[ "$(req "$TMP/q1" -F "mesh=@$DRC" -F 'params={"resolution":512,"layers":3}' "$B_URL/shell")" = 202 ] ||
    failn "q1"
Q1=$(jq -r .id "$TMP/q1.body")
wait_job "$B_URL" "$Q1" running 30
[ "$(req "$TMP/q2" -F "mesh=@$DRC" -F 'params={"resolution":32}' "$B_URL/shell")" = 202 ] || failn "q2"
Q2=$(jq -r .id "$TMP/q2.body")
code=$(req "$TMP/q3" -F "mesh=@$DRC" -F 'params={"resolution":32}' "$B_URL/shell")
expect_problem "$TMP/q3" 503 "$code"
jq -e '.type == "urn:shellmesh:problem:queue-full"' "$TMP/q3.body" >/dev/null || failn "queue-full"
[ "$(header Retry-After "$TMP/q3.headers")" -gt 0 ] 2>/dev/null || failn "queue-full without Retry-After"
[ "$(req "$TMP/q2d" -X DELETE "$B_URL/jobs/$Q2")" = 200 ] || failn "delete q2"
[ "$(req "$TMP/q1d" -X DELETE "$B_URL/jobs/$Q1")" = 202 ] || failn "delete q1"
wait_job "$B_URL" "$Q1" canceled 20
note "--queue 1: a second waiting job is refused with 503 queue-full"
[ "$(req "$TMP/e1" -F "mesh=@$DRC" -F 'params={"resolution":32}' "$B_URL/shell?wait=true")" = 200 ] ||
    failn "e1: $(cat "$TMP/e1.body")"
E1=$(header X-Job-Id "$TMP/e1.headers")
[ "$(req "$TMP/e2" -F "mesh=@$DRC" -F 'params={"resolution":32}' "$B_URL/shell?wait=true")" = 200 ] ||
    failn "e2: $(cat "$TMP/e2.body")"
E2=$(header X-Job-Id "$TMP/e2.headers")
code=$(req "$TMP/e1g" "$B_URL/jobs/$E1/result")
expect_problem "$TMP/e1g" 404 "$code"
grep -q "job=$E1 evicted" "$B_LOG" || failn "no eviction logged"
[ "$(req "$TMP/e2g" "$B_URL/jobs/$E2/result")" = 200 ] || failn "newest result evicted"
code=$(req "$TMP/big" -F "mesh=@$DRC" -F 'params={"resolution":32,"layers":2}' "$B_URL/shell?wait=true")
expect_problem "$TMP/big" 422 "$code"
jq -e '.type == "urn:shellmesh:problem:result-limit"' "$TMP/big.body" >/dev/null ||
    failn "result-limit: $(cat "$TMP/big.body")"
# the binary's size from the job's counts: header 64, 24 per point, 24 per tet (4 indices,
# layer, triangle), 12 per surface triangle (its vertices are the first points), CRC 4
req "$TMP/e2j" "$B_URL/jobs/$E2" >/dev/null
want=$(jq '.diagnostics | 64 + 24 * .points + 24 * .tets + 12 * .surface_triangles + 4' "$TMP/e2j.body")
[ "$(redis-cli -p "$REDIS_PORT" get shellmesh:rbytes)" = "$want" ] ||
    failn "result bytes: $(redis-cli -p "$REDIS_PORT" get shellmesh:rbytes), the shell binary has $want"
[ "$(req "$TMP/e2d" -X DELETE "$B_URL/jobs/$E2")" = 204 ] || failn "delete e2"
[ "$(redis-cli -p "$REDIS_PORT" get shellmesh:rbytes)" = 0 ] ||
    failn "result bytes not given back: $(redis-cli -p "$REDIS_PORT" get shellmesh:rbytes)"
stop_node B 30
[ "$RC" = 0 ] || failn "exit status $RC"
start_node C --workers 1 --result-ttl 1 --job-timeout 1
A_URL=$C_URL
wait_ready 15
code=$(req "$TMP/t" -F "mesh=@$DRC" -F 'params={"resolution":512,"layers":3}' "$C_URL/shell?wait=true")
expect_problem "$TMP/t" 422 "$code"
jq -e '.type == "urn:shellmesh:problem:time-limit" and (.detail | test("--job-timeout"))' \
    "$TMP/t.body" >/dev/null || failn "time limit: $(cat "$TMP/t.body")"
T=$(jq -r .job "$TMP/t.body")
sleep 3
code=$(req "$TMP/tx" "$C_URL/jobs/$T")
expect_problem "$TMP/tx" 404 "$code"
note "store limits: oldest result evicted, 422 result-limit, bytes accounted, 422 time-limit, expiry"
stop_node C 30
[ "$RC" = 0 ] || failn "exit status $RC"
echo PASS
