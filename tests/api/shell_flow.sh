#!/bin/sh
# shelld end to end: the bunny (Draco) in as multipart, 202 + Location, status polling, the
# SSE history in order (also for a late client and with Last-Event-ID), the .msh out read by
# meshio and gmsh, every other format and the preview (SM_STORE=redis: the same bytes as the
# in-process store's for the same job), raw application/x-draco with ?wait=true,
# index/health/metrics.
. "$(dirname "$0")/lib/common.sh"
bunny_drc
start_shelld --workers 2 --heartbeat 1

code=$(req "$TMP/post" -F "mesh=@$DRC" -F 'params={"method":"sdf","resolution":96};type=application/json' "$URL/shell")
[ "$code" = 202 ] || fail "POST /shell: $code $(cat "$TMP/post.body")"
[ "$(header Content-Type "$TMP/post.headers")" = application/json ] || fail "POST content type"
ID=$(jq -r .id "$TMP/post.body")
echo "$ID" | grep -Eq '^[0-9a-f]{32}$' || fail "job id '$ID' is not 128-bit hex"
[ "$(header Location "$TMP/post.headers")" = "/jobs/$ID" ] || fail "Location header"
jq -e '.links.events == "/jobs/'"$ID"'/events" and .links.result == "/jobs/'"$ID"'/result"
    and (.status == "queued" or .status == "running") and .params.resolution == 96' \
    "$TMP/post.body" >/dev/null || fail "job JSON: $(cat "$TMP/post.body")"
note "POST /shell multipart -> 202 $ID"

# SSE while it runs: the stream must end by itself after the final event.
curl -s -N -m $((${REQ_TIMEOUT:-30} * 2)) "$URL/jobs/$ID/events" >"$TMP/live.sse" || fail "SSE stream did not end cleanly"
wait_state "$ID" succeeded 60
grep '^event: ' "$TMP/live.sse" | sed 's/event: //' | uniq >"$TMP/order"
first=$(head -n 1 "$TMP/order"); second=$(sed -n 2p "$TMP/order")
last=$(tail -n 1 "$TMP/order"); before=$(tail -n 2 "$TMP/order" | head -n 1)
[ "$first" = queued ] && [ "$second" = started ] && [ "$before" = diagnostics ] &&
    [ "$last" = succeeded ] || fail "SSE order: $(tr '\n' ' ' <"$TMP/order")"
grep -v -E '^(queued|started|progress|diagnostics|succeeded)$' "$TMP/order" &&
    fail "unexpected SSE events"
grep -c '^event: progress' "$TMP/live.sse" | grep -qv '^0$' || fail "no progress events"
# ids are 1..n in order
grep '^id: ' "$TMP/live.sse" | sed 's/id: //' >"$TMP/ids"
n=$(wc -l <"$TMP/ids")
seq 1 "$n" | cmp -s - "$TMP/ids" || fail "SSE ids not 1..$n"
grep '^data: ' "$TMP/live.sse" | sed 's/^data: //' | while read -r line; do
    echo "$line" | jq -e . >/dev/null 2>&1 || { echo "bad data line: $line"; exit 1; }
done || fail "SSE data is not JSON"
note "SSE live: $n events in order"

# A late client gets the whole history; Last-Event-ID resumes after that id.
curl -s -N -m 10 "$URL/jobs/$ID/events" >"$TMP/late.sse"
# heartbeat comments (": heartbeat" + blank line) are not history
grep -v -e '^:' -e '^$' "$TMP/live.sse" >"$TMP/live.events"
grep -v -e '^:' -e '^$' "$TMP/late.sse" >"$TMP/late.events"
cmp -s "$TMP/live.events" "$TMP/late.events" || fail "late SSE history differs"
grep -q '^:' "$TMP/late.sse" && fail "heartbeat in a finished job's history"
curl -s -N -m 10 -H "Last-Event-ID: $((n - 2))" "$URL/jobs/$ID/events" >"$TMP/resume.sse"
[ "$(grep '^id: ' "$TMP/resume.sse" | sed 's/id: //' | tr '\n' ' ')" = "$((n - 1)) $n " ] ||
    fail "Last-Event-ID resume: $(grep '^id: ' "$TMP/resume.sse" | tr '\n' ' ')"
note "SSE history for late clients and Last-Event-ID"

# Status with diagnostics.
code=$(req "$TMP/st" "$URL/jobs/$ID")
[ "$code" = 200 ] || fail "GET /jobs: $code"
jq -e '.status == "succeeded" and .progress == 1 and .diagnostics.tets > 0
    and .diagnostics.inverted_tets == 0 and (.diagnostics.tets_per_layer | length) == 1
    and .diagnostics.fill > 0.3 and .diagnostics.params.resolution == 96
    and (.diagnostics.seconds | has("decode")) and .finished_at != null' "$TMP/st.body" >/dev/null ||
    fail "status JSON: $(cut -c1-400 "$TMP/st.body")"
TETS=$(jq .diagnostics.tets "$TMP/st.body")
note "GET /jobs/{id}: succeeded, $TETS tets"

# The result: chunked, .msh, read back by meshio and gmsh.
code=$(req "$TMP/res" "$URL/jobs/$ID/result")
[ "$code" = 200 ] || fail "GET result: $code"
header Transfer-Encoding "$TMP/res.headers" | grep -qi chunked || fail "result not chunked"
mv "$TMP/res.body" "$TMP/bunny.msh"
$PY - "$TMP/bunny.msh" "$TETS" <<'PYEOF' || fail "meshio could not read the .msh"
import sys, meshio, numpy as np
m = meshio.read(sys.argv[1])
tets = np.concatenate([c.data for c in m.cells if c.type == "tetra"])
assert len(tets) == int(sys.argv[2]), (len(tets), sys.argv[2])
p = m.points
a, b, c = (p[tets[:, k]] - p[tets[:, 0]] for k in (1, 2, 3))
assert (np.einsum("ij,ij->i", a, np.cross(b, c)) > 0).all()
PYEOF
gmsh -check "$TMP/bunny.msh" >"$TMP/gmsh.out" 2>&1 || fail "gmsh -check failed: $(tail -5 "$TMP/gmsh.out")"
grep -q "Error" "$TMP/gmsh.out" && fail "gmsh reported an error: $(grep Error "$TMP/gmsh.out")"
note "result .msh ($(wc -c <"$TMP/bunny.msh") bytes) read by meshio and gmsh"

cp "$TMP/bunny.msh" "$TMP/dl.msh"
for f in vtu vtk msh-ascii mesh node ele; do
    code=$(req "$TMP/f" "$URL/jobs/$ID/result?format=$f")
    [ "$code" = 200 ] || fail "result?format=$f: $code $(head -c 300 "$TMP/f.body")"
    cp "$TMP/f.body" "$TMP/dl.$f"
    case $f in node|ele) continue ;; esac
    ext=$f; [ "$f" = msh-ascii ] && ext=msh
    mv "$TMP/f.body" "$TMP/out.$ext"
    $PY -c "import meshio,sys; m=meshio.read(sys.argv[1]); assert sum(len(c.data) for c in m.cells if c.type=='tetra')==$TETS" "$TMP/out.$ext" ||
        fail "meshio could not read format $f"
done
[ "$(grep -v '^#' "$TMP/dl.ele" | head -n 1 | awk '{print $1}')" = "$TETS" ] ||
    fail "format ele: $(head -n 2 "$TMP/dl.ele")"
code=$(req "$TMP/pv" "$URL/jobs/$ID/preview.png?cut=xyz:0.4&size=400")
[ "$code" = 200 ] && [ "$(header Content-Type "$TMP/pv.headers")" = image/png ] ||
    fail "preview: $code $(head -c 300 "$TMP/pv.body")"
mv "$TMP/pv.body" "$TMP/dl.png"
note "vtu, vtk, msh-ascii, mesh read by meshio; node, ele and the preview served ($SM_STORE store)"

# Raw application/x-draco with query parameters, one request, one answer.
code=$(req "$TMP/raw" -H 'Content-Type: application/x-draco' --data-binary "@$DRC" "$URL/shell?wait=true&resolution=64&layers=2&format=vtu")
[ "$code" = 200 ] || fail "raw wait=true: $code $(cat "$TMP/raw.body")"
RID=$(header X-Job-Id "$TMP/raw.headers")
mv "$TMP/raw.body" "$TMP/raw.vtu"
$PY -c "import meshio,sys; m=meshio.read(sys.argv[1]); print(sum(len(c.data) for c in m.cells))" "$TMP/raw.vtu" >"$TMP/n" ||
    fail "meshio could not read the wait=true answer"
jq -e ".diagnostics.tets == $(cat "$TMP/n") and (.diagnostics.tets_per_layer | length) == 2" \
    "$(req "$TMP/rs" "$URL/jobs/$RID" >/dev/null; echo "$TMP/rs.body")" >/dev/null ||
    fail "wait=true job status does not match its mesh"
note "raw x-draco ?wait=true -> 200 VTU with $(cat "$TMP/n") tets, job $RID"

# Index, health, readiness, metrics.
[ "$(req "$TMP/i" "$URL/")" = 200 ] && jq -e '.routes.submit' "$TMP/i.body" >/dev/null || fail "GET /"
[ "$(req "$TMP/h" "$URL/healthz")" = 200 ] || fail healthz
[ "$(req "$TMP/r" "$URL/readyz")" = 200 ] && jq -e '.status == "ready"' "$TMP/r.body" >/dev/null || fail readyz
[ "$(req "$TMP/m" "$URL/metrics")" = 200 ] || fail metrics
header Content-Type "$TMP/m.headers" | grep -q '^text/plain; version=0.0.4' || fail "metrics content type"
grep -q '^shelld_jobs_finished_total{outcome="succeeded"} 2$' "$TMP/m.body" || fail "metrics: succeeded count"
grep -q '^shelld_job_duration_seconds_count 2$' "$TMP/m.body" || fail "metrics: histogram count"
grep -q '^shelld_jobs{state="succeeded"} 2$' "$TMP/m.body" || fail "metrics: jobs by state"
grep -q '^shelld_queue_depth 0$' "$TMP/m.body" || fail "metrics: queue depth"
awk '/^shelld_received_bytes_total/ {exit !($2 > 0)}' "$TMP/m.body" || fail "metrics: bytes in"
note "/, /healthz, /readyz, /metrics"

# Delete a finished job: 204, then 404.
[ "$(req "$TMP/d" -X DELETE "$URL/jobs/$RID")" = 204 ] || fail "DELETE finished job"
code=$(req "$TMP/d2" "$URL/jobs/$RID")
expect_problem "$TMP/d2" 404 "$code"
note "DELETE of a finished job -> 204, then 404"

stop_shelld
[ "$RC" = 0 ] || fail "shelld exit status $RC"
grep -q "job=$ID succeeded" "$LOG" || fail "log has no line for the job"

# The same job on the in-process store: the Redis store serves its bytes, every format and
# the preview (they are written from the same shell by the same code).
if [ "$SM_STORE" = redis ]; then
    SM_STORE=local
    start_shelld --workers 2
    code=$(req "$TMP/lp" -F "mesh=@$DRC" -F 'params={"method":"sdf","resolution":96};type=application/json' "$URL/shell")
    [ "$code" = 202 ] || fail "POST /shell (in-process): $code"
    LID=$(jq -r .id "$TMP/lp.body")
    wait_state "$LID" succeeded 60
    for f in msh vtu vtk msh-ascii mesh node ele; do
        [ "$(req "$TMP/l" "$URL/jobs/$LID/result?format=$f")" = 200 ] || fail "in-process result $f"
        cmp -s "$TMP/l.body" "$TMP/dl.$f" ||
            fail "format $f: the Redis store's $(wc -c <"$TMP/dl.$f") bytes differ from the in-process store's $(wc -c <"$TMP/l.body")"
    done
    [ "$(req "$TMP/l" "$URL/jobs/$LID/preview.png?cut=xyz:0.4&size=400")" = 200 ] || fail "in-process preview"
    cmp -s "$TMP/l.body" "$TMP/dl.png" || fail "the Redis store's preview differs from the in-process store's"
    stop_shelld
    [ "$RC" = 0 ] || fail "shelld (in-process) exit status $RC"
    note "7 formats and the preview from the Redis store byte for byte the in-process store's"
fi
echo "PASS"
