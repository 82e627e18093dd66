#!/bin/sh
# clients/python/shellmesh_client.py against a real shelld: the module (submit, events as
# parsed SSE, wait, download, cancel, exceptions carrying the problem document) and the
# command (output byte for byte the local CLI's; the CLI's exit status on every failure;
# 503 retried after Retry-After; Ctrl-C cancels the remote job; unreachable server fails
# fast; bearer token from a file).
. "$(dirname "$0")/lib/common.sh"
CLI="$ROOT/$BUILD/shellmesh"
PC="$ROOT/clients/python/shellmesh_client.py"
D="$TMP/in"
$PY "$ROOT/tests/api/lib/bad_inputs.py" "$D" || fail "cannot generate the inputs"
cp "$ROOT/tests/data/box.obj" "$TMP/box.obj"
$PY "$ROOT/tests/api/lib/convert_mesh.py" "$TMP/box.obj" "$TMP/box.ply" --binary || fail "convert"
printf 'v 0 0 0\nv 1 0 x\nf 1 2 3\n' >"$TMP/bad_coord.obj"
start_shelld --workers 1 --queue 1 --heartbeat 1

# ---- the module
cat >"$TMP/module.py" <<'PYEOF'
import os, sys
sys.path.insert(0, os.environ["PCDIR"])
import shellmesh_client as sc
url, tmp = sys.argv[1], sys.argv[2]
job = sc.submit(url, tmp + "/box.ply", {"resolution": 32, "layers": 2})
assert job["status"] in ("queued", "running") and len(job["id"]) == 32, job
evs = list(sc.events(url, job["id"]))
names = [e.event for e in evs]
assert names[0] == "queued" and names[1] == "started" and names[-1] == "succeeded", names
assert names[-2] == "diagnostics" and "progress" in names, names
assert [e.id for e in evs] == list(range(1, len(evs) + 1)), [e.id for e in evs]
assert all(isinstance(e.data, dict) for e in evs)
assert evs[-2].data["tets"] > 0 and evs[-2].data["params"]["layers"] == 2
prog = [e.data for e in evs if e.event == "progress"]
assert all("stage" in p and 0 <= p["fraction"] <= 1 for p in prog)
# resumed after an id: only the later events
later = list(sc.events(url, job["id"], last_event_id=len(evs) - 2))
assert [e.id for e in later] == [len(evs) - 1, len(evs)], [e.id for e in later]
final = sc.wait(url, job["id"])
assert final["status"] == "succeeded" and final["diagnostics"]["tets"] == evs[-2].data["tets"]
sc.download(url, job["id"], tmp + "/mod.vtu")
sc.download(url, job["id"], tmp + "/mod.node")
assert os.path.getsize(tmp + "/mod.ele") > 0 and os.path.getsize(tmp + "/mod.node") > 0
# bytes with a media type, failures as exceptions carrying the problem document
job2 = sc.submit(url, open(tmp + "/bad_coord.obj", "rb").read(), media_type="model/obj")
try:
    sc.wait(url, job2["id"])
    raise SystemExit("wait on a malformed OBJ did not raise")
except sc.JobFailed as e:
    assert e.slug == "invalid-mesh" and e.problem["status"] == 422, e.problem
    assert "OBJ line 2: bad vertex coordinate 'x'" in e.problem["detail"], e.problem
    assert e.exit_code == 3 and e.job["status"] == "failed"
try:
    sc.submit(url, b"v 0 0 0", media_type="text/plain")
    raise SystemExit("text/plain accepted")
except sc.ProblemError as e:
    assert e.status == 415 and e.slug == "unsupported-media-type", e.problem
try:
    sc.submit(url, tmp + "/box.obj", {"layers": 65})
    raise SystemExit("layers 65 accepted")
except sc.ProblemError as e:
    assert e.status == 422 and "parameter 'layers'" in e.problem["detail"] and e.exit_code == 2
try:
    sc.job(url, "0" * 32)
    raise SystemExit("unknown job found")
except sc.ProblemError as e:
    assert e.status == 404 and e.slug == "not-found"
try:
    sc.submit("http://127.0.0.1:1", tmp + "/box.obj")
    raise SystemExit("port 1 reached")
except sc.Unreachable as e:
    assert "Connection refused" in str(e), str(e)
# cancel a running job: its events end with "canceled", wait raises JobFailed
job3 = sc.submit(url, tmp + "/box.obj", {"resolution": 400, "layers": 3})
for e in sc.events(url, job3["id"]):
    if e.event == "progress":
        assert sc.cancel(url, job3["id"]) in (200, 202)
        break
try:
    sc.wait(url, job3["id"], timeout=60)
    raise SystemExit("canceled job succeeded")
except sc.JobFailed as e:
    assert e.job["status"] == "canceled" and e.exit_code == 130, e.job
print("module ok:", len(evs), "events")
PYEOF
PCDIR="$ROOT/clients/python" $PY "$TMP/module.py" "$URL" "$TMP" || fail "module test"
curl -s -o "$TMP/curl.vtu" "$URL/jobs/$(grep -o 'job=[0-9a-f]* accepted' "$LOG" | head -n 1 | sed 's/job=//; s/ accepted//')/result?format=vtu"
cmp -s "$TMP/curl.vtu" "$TMP/mod.vtu" || fail "download() differs from curl's result"
note "module: submit, events, wait, download (.vtu, .node + .ele), exceptions, cancel"

# ---- the command: the same mesh as the CLI, byte for byte
"$CLI" -q "$TMP/box.obj" -o "$TMP/local.vtu" -r 32 -l 2 || fail "local CLI"
$PY "$PC" --server "$URL" "$TMP/box.obj" -o "$TMP/remote.vtu" --param resolution=32 --param layers=2 \
    -d "$TMP/remote.json" 2>"$TMP/pc.err" || fail "client: $(cat "$TMP/pc.err")"
cmp -s "$TMP/local.vtu" "$TMP/remote.vtu" || fail "client result differs from the local run"
jq -e '.tets > 0 and .params.layers == 2' "$TMP/remote.json" >/dev/null || fail "client diagnostics"
grep -q '^progress: ' "$TMP/pc.err" || fail "no progress lines: $(cat "$TMP/pc.err")"
note "command: result byte for byte the local CLI's, diagnostics, progress lines"

# the CLI's exit status on every failure
for case in "self_intersecting.obj -r 16|resolution=16" "open.obj|" "nonmanifold.obj|" \
            "nan.obj|" "degenerate.obj|" "single_triangle.obj|" "bad_coord.obj|" \
            "good_octa.obj -l 65|layers=65" "good_octa.obj --rho 2|rho=2"; do
    args=${case%%|*}
    file=${args%% *}
    largs=""
    [ "$file" != "$args" ] && largs=${args#* }
    param=${case#*|}
    src="$D/$file"
    [ -f "$src" ] || src="$TMP/$file"
    # shellcheck disable=SC2086
    "$CLI" -q "$src" -o "$TMP/x.msh" $largs 2>/dev/null
    want=$?
    if [ -n "$param" ]; then
        $PY "$PC" -q --server "$URL" "$src" -o "$TMP/x.msh" --param "$param" 2>"$TMP/e.err"
    else
        $PY "$PC" -q --server "$URL" "$src" -o "$TMP/x.msh" 2>"$TMP/e.err"
    fi
    got=$?
    [ "$got" = "$want" ] || fail "$file: client exit $got, local CLI $want: $(cat "$TMP/e.err")"
    [ "$want" != 0 ] || fail "$file: expected a failure"
    note "$file: exit $got like the local CLI: $(cut -c1-100 "$TMP/e.err")"
done

# 503 (queue full) is retried after Retry-After: one long job running, one queued
code=$(req "$TMP/l1" -H 'Content-Type: model/obj' --data-binary "@$TMP/box.obj" "$URL/shell?resolution=400&layers=3")
[ "$code" = 202 ] || fail "long job 1: $code"
L1=$(jq -r .id "$TMP/l1.body")
wait_state "$L1" running 30
code=$(req "$TMP/l2" -H 'Content-Type: model/obj' --data-binary "@$TMP/box.obj" "$URL/shell?resolution=400&layers=3")
[ "$code" = 202 ] || fail "long job 2: $code"
L2=$(jq -r .id "$TMP/l2.body")
code=$(req "$TMP/full" -H 'Content-Type: model/obj' --data-binary "@$TMP/box.obj" "$URL/shell")
[ "$code" = 503 ] || fail "third job: $code, expected 503"
$PY "$PC" -q --server "$URL" "$TMP/box.obj" -o "$TMP/retry.msh" --param resolution=32 2>"$TMP/retry.err" &
CPID=$!
sleep 1
curl -s -m 5 -X DELETE "$URL/jobs/$L2" >/dev/null
curl -s -m 5 -X DELETE "$URL/jobs/$L1" >/dev/null
wait "$CPID" || fail "client after 503: $(cat "$TMP/retry.err")"
grep -q "503 /shell" "$LOG" || fail "the client's first submission was not refused"
[ -s "$TMP/retry.msh" ] || fail "no result after the retry"
note "503 queue-full retried after Retry-After"

# Ctrl-C cancels the remote job (DELETE), exit 130
: >"$TMP/int.err"
$PY "$PC" --server "$URL" "$TMP/box.obj" -o "$TMP/int.msh" --param resolution=400 --param layers=3 \
    2>"$TMP/int.err" &
CPID=$!
i=0
# the first stage after the repair: the job has seconds left (the default method spends
# them smoothing after sdf), and the Redis store's node hears of a cancel within a heartbeat
while ! grep -q '^progress: sdf' "$TMP/int.err" && [ $i -lt 300 ]; do sleep 0.1; i=$((i + 1)); done
JID=$(grep -o 'job=[0-9a-f]* accepted' "$LOG" | tail -n 1 | sed 's/job=//; s/ accepted//')
kill -INT "$CPID"
wait "$CPID"
rc=$?
[ "$rc" = 130 ] || fail "interrupted client exit $rc: $(tail -n 3 "$TMP/int.err")"
wait_state "$JID" canceled 30
[ ! -e "$TMP/int.msh" ] || fail "an interrupted run wrote its output"
note "Ctrl-C: exit 130, job $JID canceled on the server"

# unreachable: fails fast with a clear message
t0=$(date +%s)
$PY "$PC" --server http://127.0.0.1:1 "$TMP/box.obj" -o "$TMP/u.msh" 2>"$TMP/u.err"
rc=$?
[ "$rc" = 6 ] || fail "unreachable: exit $rc"
[ $(($(date +%s) - t0)) -le 5 ] || fail "unreachable: not fast"
grep -q "cannot reach http://127.0.0.1:1" "$TMP/u.err" || fail "unreachable message: $(cat "$TMP/u.err")"
note "unreachable server: exit 6 at once: $(cat "$TMP/u.err")"
stop_shelld
[ "$RC" = 0 ] || fail "exit status $RC"

# a bearer token from a file; without it, exit 2 (unauthorized)
printf 'py-s3cret\n' >"$TMP/token"
start_shelld --workers 1 --token-file "$TMP/token"
$PY "$PC" -q --server "$URL" --token-file "$TMP/token" "$TMP/box.obj" -o "$TMP/tok.msh" --param resolution=32 ||
    fail "client with --token-file"
$PY "$PC" -q --server "$URL" "$TMP/box.obj" -o "$TMP/tok2.msh" 2>"$TMP/tok.err"
rc=$?
[ "$rc" = 2 ] || fail "no token: exit $rc"
grep -q "Bearer" "$TMP/tok.err" || fail "no-token message: $(cat "$TMP/tok.err")"
note "token file; 401 -> exit 2"
grep -q "==$PID==" "$LOG" && fail "sanitizer report from the daemon"
stop_shelld
[ "$RC" = 0 ] || fail "exit status $RC"
echo "PASS"
