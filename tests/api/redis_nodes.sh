#!/bin/sh
# Three shelld nodes on one Redis (--queue redis://...): a job submitted to one node is
# visible from every node, its events stream from another node (whole history, live, resumed
# with Last-Event-ID), its result downloads from a third, byte-identical everywhere;
# ?wait=true; heartbeats on a quiet stream; DELETE from any node cancels a queued job at once
# and a running job on the node that runs it; every format and the preview from any node.
. "$(dirname "$0")/lib/common.sh"
. "$(dirname "$0")/lib/redis.sh"
bunny_drc
start_redis
start_node A --workers 1
start_node B --workers 1 --heartbeat 1
start_node C --workers 1

code=$(req "$TMP/s" -F "mesh=@$DRC" -F 'params={"resolution":32}' "$A_URL/shell")
[ "$code" = 202 ] || failn "submit to A: $code $(cat "$TMP/s.body")"
ID=$(jq -r .id "$TMP/s.body")
[ "$(header Location "$TMP/s.headers")" = "/jobs/$ID" ] || failn "Location"
# the whole stream from B, live, until the end
curl -s -N -m 60 "$B_URL/jobs/$ID/events" >"$TMP/b.sse" || failn "event stream from B"
types=$(grep '^event:' "$TMP/b.sse" | sed 's/event: //' | uniq | tr '\n' ' ')
echo "$types" | grep -q '^queued started progress diagnostics succeeded $' ||
    failn "events from B: $types"
ids=$(grep '^id:' "$TMP/b.sse" | sed 's/id: //' | tr '\n' ' ')
n=$(grep -c '^id:' "$TMP/b.sse")
[ "$ids" = "$(seq 1 "$n" | tr '\n' ' ')" ] || failn "event ids not 1..$n: $ids"
note "submitted to A, $n events streamed from B: queued started progress.. diagnostics succeeded"

[ "$(req "$TMP/j" "$C_URL/jobs/$ID")" = 200 ] || failn "status from C"
jq -e --argjson n "$n" '.status == "succeeded" and .progress == 1 and .events == $n and
    .attempts == 1 and (.node | length > 0) and .diagnostics.tets > 0 and
    .params.resolution == 32 and .format == "msh"' "$TMP/j.body" >/dev/null ||
    failn "status from C: $(cat "$TMP/j.body")"
TETS=$(jq .diagnostics.tets "$TMP/j.body")
for node in A B C; do
    eval "u=\$${node}_URL"
    [ "$(req "$TMP/r$node" "$u/jobs/$ID/result")" = 200 ] || failn "result from $node"
done
cmp -s "$TMP/rA.body" "$TMP/rB.body" && cmp -s "$TMP/rB.body" "$TMP/rC.body" ||
    failn "results differ between nodes"
$PY -c "import meshio,sys; m=meshio.read(sys.argv[1], file_format='gmsh'); assert sum(len(c.data) for c in m.cells)==$TETS" "$TMP/rC.body" ||
    failn "result from C unreadable or not $TETS tets"
[ "$(header X-Job-Id "$TMP/rC.headers")" = "$ID" ] || failn "X-Job-Id"
note "status and result from C ($TETS tets, $(wc -c <"$TMP/rC.body") bytes, the same bytes from A, B and C)"

# a late client resumes with Last-Event-ID from a third node: exactly the frames after it
# (B's live stream may hold heartbeat comments, --heartbeat 1, when the job is slow: the
# sanitizer build; they are not frames)
curl -s -m 10 -H 'Last-Event-ID: 3' "$C_URL/jobs/$ID/events" >"$TMP/c.sse"
sed -n '/^id: 4$/,$p' "$TMP/b.sse" |
    awk '/^: heartbeat$/ { skip = 1; next } skip && /^$/ { skip = 0; next } { skip = 0; print }' |
    cmp -s - "$TMP/c.sse" ||
    failn "Last-Event-ID resume from C differs"
note "Last-Event-ID: 3 on C gives frames 4..$n exactly"

# ?wait=true on B, the status from A; a stored vtu result
code=$(req "$TMP/w" -m 120 -H 'Content-Type: application/x-draco' --data-binary "@$DRC" \
    "$B_URL/shell?wait=true&resolution=32&format=vtu")
[ "$code" = 200 ] || failn "wait=true on B: $code $(cat "$TMP/w.body")"
W=$(header X-Job-Id "$TMP/w.headers")
[ "$(jstate "$A_URL" "$W")" = succeeded ] || failn "wait job not succeeded on A"
$PY -c "import meshio,sys; meshio.read(sys.argv[1], file_format='vtu')" "$TMP/w.body" ||
    failn "wait=true answer is not a VTU"
[ "$(req "$TMP/wr" "$C_URL/jobs/$W/result")" = 200 ] && cmp -s "$TMP/w.body" "$TMP/wr.body" ||
    failn "vtu result from C differs from the wait=true answer"
note "wait=true on B answered with the VTU; the same bytes from C"

# a surface that crosses itself has no valid shell: the job fails with invalid-shell on the
# shared store too (one status -> problem mapping for both stores), unless allow_invalid
$PY "$ROOT/tests/api/lib/bad_inputs.py" "$TMP/in" >/dev/null || failn "inputs"
code=$(req "$TMP/x" -F "mesh=@$TMP/in/self_intersecting.drc" "$A_URL/shell?wait=true&resolution=16")
expect_problem "$TMP/x" 422 "$code"
jq -e '.type == "urn:shellmesh:problem:invalid-shell" and (.detail | test("no valid shell"))' \
    "$TMP/x.body" >/dev/null || failn "self-intersecting on redis: $(cat "$TMP/x.body")"
X=$(header X-Job-Id "$TMP/x.headers")
[ -z "$X" ] || [ "$(jstate "$C_URL" "$X")" = failed ] || failn "invalid-shell job not failed on C"
code=$(req "$TMP/xk" -F "mesh=@$TMP/in/self_intersecting.drc" \
    "$B_URL/shell?wait=true&resolution=16&allow_invalid=true")
[ "$code" = 200 ] || failn "allow_invalid on redis: $code $(cat "$TMP/xk.body")"
note "self-intersecting input: 422 invalid-shell through the shared store; 200 with allow_invalid"

# another format and the preview, from any node: decoded from the one stored shell, the
# same bytes everywhere; unknown jobs
for node in A C; do
    eval "u=\$${node}_URL"
    [ "$(req "$TMP/f$node" "$u/jobs/$ID/result?format=vtu")" = 200 ] || failn "vtu from $node: $(cat "$TMP/f$node.body")"
    [ "$(req "$TMP/p$node" "$u/jobs/$ID/preview.png?cut=y:0.4&size=256")" = 200 ] ||
        failn "preview from $node: $(cat "$TMP/p$node.body")"
done
cmp -s "$TMP/fA.body" "$TMP/fC.body" && cmp -s "$TMP/pA.body" "$TMP/pC.body" ||
    failn "vtu or preview differ between nodes"
$PY -c "import meshio,sys; m=meshio.read(sys.argv[1], file_format='vtu'); assert sum(len(c.data) for c in m.cells)==$TETS" "$TMP/fC.body" ||
    failn "vtu from C unreadable or not $TETS tets"
[ "$(head -c 8 "$TMP/pA.body" | od -An -tx1 | tr -d ' \n')" = 89504e470d0a1a0a ] || failn "preview is not a PNG"
code=$(req "$TMP/ps" "$B_URL/jobs/$ID/preview.png?size=9999")
expect_problem "$TMP/ps" 422 "$code"
code=$(req "$TMP/fs" "$B_URL/jobs/$ID/result?format=stl")
expect_problem "$TMP/fs" 422 "$code"
for u in "$A_URL" "$C_URL"; do
    code=$(req "$TMP/nf" "$u/jobs/0123456789abcdef0123456789abcdef")
    expect_problem "$TMP/nf" 404 "$code"
    code=$(req "$TMP/nf" "$u/jobs/0123456789abcdef0123456789abcdef/events")
    expect_problem "$TMP/nf" 404 "$code"
done
note "vtu and preview from A and C: 200, the same bytes; bad query 422; unknown job 404 on every node"

# DELETE from any node: two long jobs occupy two nodes' workers... all three: then a queued
# one is canceled at once from another node, a running one on the node that runs it.
for k in 1 2 3; do
    [ "$(req "$TMP/l$k" -F "mesh=@$DRC" -F 'params={"resolution":512,"layers":3}' "$A_URL/shell")" = 202 ] ||
        failn "long job $k"
done
L1=$(jq -r .id "$TMP/l1.body")
L2=$(jq -r .id "$TMP/l2.body")
L3=$(jq -r .id "$TMP/l3.body")
wait_job "$B_URL" "$L1" running 30
wait_job "$B_URL" "$L2" running 30
wait_job "$B_URL" "$L3" running 30
[ "$(req "$TMP/q" -F "mesh=@$DRC" -F 'params={"resolution":32}' "$A_URL/shell")" = 202 ] ||
    failn "queued job"
Q=$(jq -r .id "$TMP/q.body")
sleep 0.5
[ "$(jstate "$C_URL" "$Q")" = queued ] || failn "job Q should wait: $(jstate "$C_URL" "$Q")"
# Q waits: its stream from B is quiet, so heartbeat comments keep it alive (--heartbeat 1)
curl -s -N -m 3 "$B_URL/jobs/$Q/events" >"$TMP/q.sse"
[ "$(grep -c '^: heartbeat$' "$TMP/q.sse")" -ge 1 ] ||
    failn "no heartbeat on a quiet stream from B: $(cat "$TMP/q.sse")"
code=$(req "$TMP/dq" -X DELETE "$C_URL/jobs/$Q")
[ "$code" = 200 ] && jq -e '.status == "canceled"' "$TMP/dq.body" >/dev/null ||
    failn "DELETE queued on C: $code $(cat "$TMP/dq.body")"
curl -s -m 5 "$B_URL/jobs/$Q/events" | grep '^event:' | tr '\n' ' ' |
    grep -q 'event: queued event: canceled' || failn "queued job's events"
curl -s -N -m 60 "$A_URL/jobs/$L2/events" >"$TMP/l2.sse" &
SSE=$!
sleep 0.3
for L in "$L1" "$L2" "$L3"; do
    code=$(req "$TMP/dl" -X DELETE "$C_URL/jobs/$L")
    [ "$code" = 202 ] && jq -e '.cancel_requested == true' "$TMP/dl.body" >/dev/null ||
        failn "DELETE running on C: $code $(cat "$TMP/dl.body")"
done
for L in "$L1" "$L2" "$L3"; do wait_job "$A_URL" "$L" canceled 20; done
wait "$SSE"
grep '^event:' "$TMP/l2.sse" | tail -n 1 | grep -q canceled || failn "L2's stream did not end with canceled"
code=$(req "$TMP/lr" "$B_URL/jobs/$L2/result")
expect_problem "$TMP/lr" 409 "$code"
# the workers are free again: the first job after the cancels starts at once
[ "$(req "$TMP/n" -F "mesh=@$DRC" -F 'params={"resolution":32}' "$C_URL/shell?wait=true")" = 200 ] ||
    failn "job after cancels"
note "DELETE on C: queued job canceled at once (200), 3 running jobs canceled on their nodes (202)"

# finished job deleted from another node: gone everywhere
code=$(req "$TMP/dd" -X DELETE "$B_URL/jobs/$ID")
[ "$code" = 204 ] || failn "DELETE finished: $code"
code=$(req "$TMP/g" "$C_URL/jobs/$ID/result")
expect_problem "$TMP/g" 404 "$code"
req "$TMP/rz" "$A_URL/readyz" >/dev/null
jq -e '.status == "ready" and .queue == "redis"' "$TMP/rz.body" >/dev/null || failn "readyz"
[ "$(req "$TMP/m" "$A_URL/metrics")" = 200 ] || failn "metrics"
grep -q '^shelld_jobs_submitted_total ' "$TMP/m.body" || failn "metrics text: $(head -5 "$TMP/m.body")"
note "DELETE of a finished job on B: 404 on C; readyz and metrics"

for node in A B C; do
    stop_node $node
    [ "$RC" = 0 ] || failn "node $node exit status $RC"
done
echo PASS
