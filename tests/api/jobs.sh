#!/bin/sh
# shelld jobs: a full queue answers 503 + Retry-After, a queued job is canceled at once, a
# running job is canceled promptly (its SSE stream ends with "canceled"; a quiet stream gets
# heartbeats) and the worker is free again; several jobs at once all succeed; the per-job
# time limit and the result store's byte cap.
. "$(dirname "$0")/lib/common.sh"
bunny_drc
start_shelld --workers 1 --queue 1 --heartbeat 1

submit() {   # prefix params -> status
    req "$TMP/$1" -F "mesh=@$DRC" -F "params=$2" "$URL/shell"
}
[ "$(submit a '{"resolution":512,"layers":3}')" = 202 ] || fail "job A"
A=$(jq -r .id "$TMP/a.body")
wait_state "$A" running 20
curl -s -N -m 40 "$URL/jobs/$A/events" >"$TMP/a.sse" &
SSE=$!
[ "$(submit b '{"resolution":32}')" = 202 ] || fail "job B"
B=$(jq -r .id "$TMP/b.body")
code=$(submit c '{"resolution":32}')
expect_problem "$TMP/c" 503 "$code"
[ "$(header Retry-After "$TMP/c.headers")" -gt 0 ] 2>/dev/null || fail "503 without Retry-After"
jq -e '.type == "urn:shellmesh:problem:queue-full"' "$TMP/c.body" >/dev/null || fail "503 type"
note "queue full -> 503 with Retry-After $(header Retry-After "$TMP/c.headers")"

# B waits behind A: its stream is quiet, so heartbeat comments keep it alive (--heartbeat 1).
curl -s -N -m 3 "$URL/jobs/$B/events" >"$TMP/b.sse"
hb=$(grep -c '^: heartbeat$' "$TMP/b.sse")
[ "$hb" -ge 1 ] || fail "no heartbeat comment in 3 s on a quiet stream: $(cat "$TMP/b.sse")"
note "quiet stream: $hb heartbeat comments in 3 s"
code=$(req "$TMP/db" -X DELETE "$URL/jobs/$B")
[ "$code" = 200 ] && jq -e '.status == "canceled"' "$TMP/db.body" >/dev/null ||
    fail "DELETE queued job: $code $(cat "$TMP/db.body")"
curl -s -m 5 "$URL/jobs/$B/events" | grep '^event:' | tr '\n' ' ' | grep -q 'event: queued event: canceled' ||
    fail "queued job's events"
note "DELETE of a queued job -> 200 canceled"

t0=$(date +%s.%N)
code=$(req "$TMP/da" -X DELETE "$URL/jobs/$A")
[ "$code" = 202 ] && jq -e '.cancel_requested == true' "$TMP/da.body" >/dev/null ||
    fail "DELETE running job: $code $(cat "$TMP/da.body")"
wait_state "$A" canceled 10
t1=$(date +%s.%N)
dt=$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.3f", b - a }')
lim=2   # the core checks the flag inside every stage; sanitizer builds run ~10x slower
case "$BUILD" in *sanitize*|*tsan*) lim=15;; esac
awk -v d="$dt" -v l="$lim" 'BEGIN { exit !(d < l) }' || fail "cancel took $dt s (limit $lim s)"
wait "$SSE"
grep '^event:' "$TMP/a.sse" | tail -n 1 | grep -q canceled || fail "A's stream did not end with canceled"
note "running job canceled in $dt s; its stream ended with canceled"

code=$(req "$TMP/d" -F "mesh=@$DRC" -F 'params={"resolution":32}' "$URL/shell?wait=true")
[ "$code" = 200 ] || fail "job after cancel: $code"
D=$(header X-Job-Id "$TMP/d.headers")
jq -e '.queued_seconds < 1' "$(req "$TMP/ds" "$URL/jobs/$D" >/dev/null; echo "$TMP/ds.body")" >/dev/null ||
    fail "the worker was not free after the cancel: $(cat "$TMP/ds.body")"
note "worker free again: next job started at once"
req "$TMP/met" "$URL/metrics" >/dev/null
grep -q '^shelld_rejects_total{reason="queue-full",status="503"} 1$' "$TMP/met.body" || fail "metrics: queue-full reject"
grep -q '^shelld_jobs_finished_total{outcome="canceled"} 2$' "$TMP/met.body" || fail "metrics: canceled"
stop_shelld
[ "$RC" = 0 ] || fail "exit status $RC"

# Several jobs at once on two workers, submitted concurrently.
start_shelld --workers 2 --queue 8
pids=""
for k in 1 2 3 4 5; do
    (req "$TMP/p$k" -F "mesh=@$DRC" -F "params={\"resolution\":$((40 + 8 * k)),\"layers\":$((1 + k % 2))}" "$URL/shell" >"$TMP/p$k.code") &
    pids="$pids $!"
done
for p in $pids; do wait "$p"; done   # (a bare wait would also wait for shelld)
for k in 1 2 3 4 5; do
    [ "$(cat "$TMP/p$k.code")" = 202 ] || fail "concurrent submit $k: $(cat "$TMP/p$k.code")"
    echo "$(jq -r .id "$TMP/p$k.body")" >>"$TMP/ids"
done
[ "$(sort -u "$TMP/ids" | wc -l)" = 5 ] || fail "job ids not distinct"
# two results fetched while others may still run; all via wait=true too
(req "$TMP/w1" -m 180 -F "mesh=@$DRC" -F 'params={"resolution":40}' "$URL/shell?wait=true" >"$TMP/w1.code") &
p1=$!
(req "$TMP/w2" -m 180 -H 'Content-Type: application/x-draco' --data-binary "@$DRC" "$URL/shell?wait=true&resolution=40&format=vtk" >"$TMP/w2.code") &
p2=$!
wait "$p1"
wait "$p2"
[ "$(cat "$TMP/w1.code")" = 200 ] && [ "$(cat "$TMP/w2.code")" = 200 ] ||
    fail "concurrent wait=true: $(cat "$TMP/w1.code") $(cat "$TMP/w2.code")"
while read -r id; do
    wait_state "$id" succeeded 60
    [ "$(req "$TMP/r" "$URL/jobs/$id/result")" = 200 ] || fail "result $id"
    n=$(jq .diagnostics.tets "$(req "$TMP/s" "$URL/jobs/$id" >/dev/null; echo "$TMP/s.body")")
    $PY -c "import meshio,sys; m=meshio.read(sys.argv[1], file_format='gmsh'); assert sum(len(c.data) for c in m.cells)==$n" "$TMP/r.body" ||
        fail "result of $id unreadable"
done <"$TMP/ids"
$PY -c "import meshio,sys; meshio.read(sys.argv[1], file_format='vtk')" "$TMP/w2.body" || fail "vtk answer unreadable"
grep -q "started on worker 0" "$LOG" && grep -q "started on worker 1" "$LOG" || fail "both workers did not run jobs"
note "5 async + 2 wait=true jobs at once on 2 workers: all succeeded and read back"
stop_shelld
[ "$RC" = 0 ] || fail "exit status $RC"

# Time limit and result store cap: a job over --job-timeout fails with 422 time-limit; with
# room for about one small result, the older result is evicted (404) by the newer one.
start_shelld --workers 1 --job-timeout 1
code=$(req "$TMP/t" -F "mesh=@$DRC" -F 'params={"resolution":512,"layers":3}' "$URL/shell?wait=true")
expect_problem "$TMP/t" 422 "$code"
jq -e '.type == "urn:shellmesh:problem:time-limit" and (.detail | test("--job-timeout"))' \
    "$TMP/t.body" >/dev/null || fail "time limit problem: $(cat "$TMP/t.body")"
stop_shelld
[ "$RC" = 0 ] || fail "exit status $RC"
# the cap: one and a half stored results, measured (the stored size depends on the store and
# on the shell: a fixed cap held two results once the shell had fewer tets)
start_shelld --workers 1
[ "$(req "$TMP/e0" -F "mesh=@$DRC" -F 'params={"resolution":32}' "$URL/shell?wait=true")" = 200 ] || fail "e0: $(cat "$TMP/e0.body")"
req "$TMP/met" "$URL/metrics" >/dev/null
ONE=$(awk '/^shelld_result_bytes / {print $2}' "$TMP/met.body")
[ -n "$ONE" ] && [ "$ONE" -gt 0 ] || fail "no stored result bytes: $(grep '^shelld_result_bytes ' "$TMP/met.body")"
CAP=$((ONE * 3 / 2))
stop_shelld
[ "$RC" = 0 ] || fail "exit status $RC"
start_shelld --workers 1 --max-results-bytes "$CAP"
[ "$(req "$TMP/e1" -F "mesh=@$DRC" -F 'params={"resolution":32}' "$URL/shell?wait=true")" = 200 ] || fail "e1: $(cat "$TMP/e1.body")"
E1=$(header X-Job-Id "$TMP/e1.headers")
[ "$(req "$TMP/e1s" "$URL/jobs/$E1")" = 200 ] || fail "first result should still be stored"
[ "$(req "$TMP/e2" -F "mesh=@$DRC" -F 'params={"resolution":32}' "$URL/shell?wait=true")" = 200 ] || fail "e2: $(cat "$TMP/e2.body")"
code=$(req "$TMP/e1g" "$URL/jobs/$E1/result")
expect_problem "$TMP/e1g" 404 "$code"
req "$TMP/met" "$URL/metrics" >/dev/null
awk -v cap="$CAP" '/^shelld_result_bytes / {exit !($2 > 0 && $2 <= cap)}' "$TMP/met.body" ||
    fail "result bytes over the cap: $(grep '^shelld_result_bytes ' "$TMP/met.body")"
grep -q "job=$E1 evicted" "$LOG" || fail "no eviction logged"
note "--job-timeout: 422 time-limit; --max-results-bytes: oldest result evicted"
stop_shelld
[ "$RC" = 0 ] || fail "exit status $RC"
echo PASS
