#!/bin/sh
# openapi.yaml: lint it (npx @redocly/cli, when npm is reachable), then drive every route of
# the real shelld and check each observed (method, route, status, content type) against the
# document.
. "$(dirname "$0")/lib/common.sh"
SPEC="$ROOT/openapi.yaml"
if command -v npx >/dev/null 2>&1; then
    if timeout 300 npx -y @redocly/cli@2.77.0 lint "$SPEC" >"$TMP/lint.out" 2>&1; then
        note "redocly lint: $(grep -E 'valid|Validation' "$TMP/lint.out" | tail -n 1)"
    elif grep -q "E404\|ENOTFOUND\|EAI_AGAIN\|ECONNREFUSED\|network" "$TMP/lint.out"; then
        echo "note: npm registry unreachable, lint skipped"
    else
        cat "$TMP/lint.out"
        fail "openapi.yaml does not lint"
    fi
else
    echo "note: npx not installed, lint skipped"
fi

bunny_drc
start_shelld --workers 1 --queue 1 --max-upload 100K --max-streams 2
OBS="$TMP/observed"
: >"$OBS"
# obs METHOD TEMPLATE curl-args...: records "METHOD TEMPLATE STATUS CONTENT-TYPE"
obs() {
    m=$1; tpl=$2; shift 2
    r=$(curl -s -m 30 -o "$TMP/obs.body" -w '%{http_code} %{content_type}' -X "$m" "$@")
    echo "$m $tpl $r" >>"$OBS"
}
J=/jobs/{id}
obs GET / "$URL/"
obs GET /healthz "$URL/healthz"
obs GET /readyz "$URL/readyz"
obs GET /metrics "$URL/metrics"
obs POST /shell -F "mesh=@$DRC" -F 'params={"resolution":32}' "$URL/shell"
ID=$(jq -r .id "$TMP/obs.body")
wait_state "$ID" succeeded 60
obs GET $J "$URL/jobs/$ID"
obs GET $J/events "$URL/jobs/$ID/events"
for f in msh msh-ascii vtu vtk mesh node ele; do
    obs GET $J/result "$URL/jobs/$ID/result?format=$f"
done
obs GET $J/result "$URL/jobs/$ID/result?format=stl"
obs GET $J/preview.png "$URL/jobs/$ID/preview.png?cut=xyz:0.4&size=200"
obs GET $J/preview.png "$URL/jobs/$ID/preview.png?size=9999"
obs GET $J/preview.png "$URL/jobs/0123456789abcdef0123456789abcdef/preview.png"
obs POST /shell -F "mesh=@$DRC" -F 'params={"resolution":32,"format":"vtu"}' "$URL/shell?wait=true"
obs POST /shell -H 'Content-Type: application/x-draco' --data-binary "@$DRC" "$URL/shell?wait=true&resolution=32&format=mesh"
obs POST /shell -H 'Content-Type: application/x-draco' --data-binary "@$DRC" "$URL/shell?wait=true&resolution=32&allow_open=true"
head -c 5000 /dev/urandom >"$TMP/rand.drc"
obs POST /shell -H 'Content-Type: application/x-draco' --data-binary "@$TMP/rand.drc" "$URL/shell"
head -c 3000 "$DRC" >"$TMP/trunc.drc"
obs POST /shell -H 'Content-Type: application/x-draco' --data-binary "@$TMP/trunc.drc" "$URL/shell?wait=true"
obs POST /shell -F "mesh=@$DRC" -F 'params={"layers":0}' "$URL/shell"
obs POST /shell -F "mesh=@$DRC" -F 'params={' "$URL/shell"
obs POST /shell -H 'Content-Type: text/plain' --data-binary "@$DRC" "$URL/shell"
obs POST /shell -H 'Content-Type: model/obj' --data-binary "@$ROOT/tests/data/box.obj" "$URL/shell?wait=true&resolution=24&format=vtu"
obs POST /shell -H 'Content-Type: model/x-ply' --data-binary "@$ROOT/tests/data/box.obj" "$URL/shell"
head -c 200000 /dev/urandom >"$TMP/big.drc"
obs POST /shell -H 'Content-Type: application/x-draco' --data-binary "@$TMP/big.drc" "$URL/shell"
obs POST /shell -H 'Content-Type: application/x-draco' -H 'Transfer-Encoding: chunked' --data-binary "@$DRC" "$URL/shell"
obs PUT /shell "$URL/shell"
obs DELETE /healthz "$URL/healthz"
obs GET $J "$URL/jobs/0123456789abcdef0123456789abcdef"
obs GET /nothing "$URL/nothing"
# a long job on the only worker, one queued behind it, then a full queue
obs POST /shell -F "mesh=@$DRC" -F 'params={"resolution":512,"layers":3}' "$URL/shell"
LONG=$(jq -r .id "$TMP/obs.body")
wait_state "$LONG" running 20
obs POST /shell -F "mesh=@$DRC" -F 'params={"resolution":32}' "$URL/shell"
Q=$(jq -r .id "$TMP/obs.body")
obs POST /shell -F "mesh=@$DRC" -F 'params={"resolution":32}' "$URL/shell"
obs GET $J/result "$URL/jobs/$LONG/result"
obs GET $J/preview.png "$URL/jobs/$LONG/preview.png"
obs DELETE $J "$URL/jobs/$Q"
obs DELETE $J "$URL/jobs/$LONG"
wait_state "$LONG" canceled 20
obs DELETE $J "$URL/jobs/$ID"
# event streams beyond --max-streams 2 (two held open on a queued-then-long job)
obs POST /shell -F "mesh=@$DRC" -F 'params={"resolution":512,"layers":3}' "$URL/shell"
L2=$(jq -r .id "$TMP/obs.body")
curl -s -N -m 5 "$URL/jobs/$L2/events" >/dev/null &
s1=$!
curl -s -N -m 5 "$URL/jobs/$L2/events" >/dev/null &
s2=$!
sleep 1
obs GET $J/events "$URL/jobs/$L2/events"
wait "$s1"
wait "$s2"
curl -s -m 5 -X DELETE "$URL/jobs/$L2" >/dev/null
stop_shelld
[ "$RC" = 0 ] || fail "exit status $RC"

start_shelld --workers 1 --token t0k3n --drain-timeout 3
obs GET /readyz "$URL/readyz"
obs GET /metrics -H 'Authorization: Bearer nope' "$URL/metrics"
obs POST /shell -F "mesh=@$DRC" "$URL/shell"
obs GET /healthz "$URL/healthz"
# a running job keeps the draining server up for --drain-timeout
curl -s -m 30 -o /dev/null -H 'Authorization: Bearer t0k3n' -F "mesh=@$DRC" \
    -F 'params={"resolution":512,"layers":3}' "$URL/shell"
i=0
until grep -q "started on worker" "$LOG" || [ $i -ge 100 ]; do sleep 0.1; i=$((i + 1)); done
kill -TERM "$PID"
sleep 0.3
obs GET /readyz -H 'Authorization: Bearer t0k3n' "$URL/readyz"
obs POST /shell -H 'Authorization: Bearer t0k3n' -F "mesh=@$DRC" "$URL/shell"
stop_shelld
[ "$RC" = 0 ] || fail "exit status $RC"

$PY - "$SPEC" "$OBS" <<'PYEOF' || fail "responses not in openapi.yaml"
import sys, yaml
spec = yaml.safe_load(open(sys.argv[1]))
comp = spec["components"]["responses"]
bad, seen = [], set()
for line in open(sys.argv[2]):
    method, path, status, *ct = line.split()
    ct = ct[0].split(";")[0] if ct else ""
    item = spec["paths"].get(path)
    key = (method, path, status, ct)
    seen.add(key)
    if item is None:
        if status != "404":
            bad.append(f"{key}: path not in the document")
        continue
    op = item.get(method.lower())
    if op is None:
        if status != "405":
            bad.append(f"{key}: method not in the document and not 405")
        continue
    resp = op["responses"].get(status)
    if resp is None:
        bad.append(f"{key}: status not documented")
        continue
    if "$ref" in resp:
        resp = comp[resp["$ref"].split("/")[-1]]
    types = list(resp.get("content", {}))
    if (ct or types) and ct not in types:
        bad.append(f"{key}: content type not in {types}")
for b in bad:
    print("MISMATCH", b)
statuses = sorted({k[2] for k in seen})
print("observed statuses:", " ".join(statuses))
need = {"200", "202", "204", "400", "401", "404", "405", "409", "411", "413", "415", "422",
        "429", "503"}
missing = need - set(statuses)
if missing:
    print("not provoked:", sorted(missing))
sys.exit(1 if bad or missing else 0)
PYEOF
note "$(wc -l <"$OBS") responses match openapi.yaml"
echo PASS
