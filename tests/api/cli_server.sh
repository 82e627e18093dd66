#!/bin/sh
# shellmesh --server against a real shelld: a batch of the test meshes with --jobs 4 gives
# byte for byte the local runs' meshes (and the same failures); one run with diagnostics,
# preview, TetGen and Draco input; the local exit status on every failure; 503 retried
# after Retry-After; Ctrl-C cancels the remote job (DELETE); an unreachable server fails
# at once; a bearer token from a file.
. "$(dirname "$0")/lib/common.sh"
CLI="$ROOT/$BUILD/shellmesh"
DATA="$ROOT/tests/data"
D="$TMP/in"
$PY "$ROOT/tests/api/lib/bad_inputs.py" "$D" || fail "cannot generate the inputs"
printf 'v 0 0 0\nv 1 0 x\nf 1 2 3\n' >"$TMP/bad_coord.obj"
start_shelld --workers 2 --heartbeat 1

# ---- the batch: local runs one by one, then every mesh through the server, 4 in flight
MESHES="box bunny cheburashka cylinder pointy rocker-arm sphere spot teapot torus tube bunny_holes"
mkdir -p "$TMP/local"
inputs=""
for m in $MESHES; do
    "$CLI" -q "$DATA/$m.obj" -o "$TMP/local/$m.msh" -r 48 2>/dev/null
    echo $? >"$TMP/local/$m.rc"
    inputs="$inputs $DATA/$m.obj"
done
t0=$(date +%s)
# shellcheck disable=SC2086
"$CLI" --server "$URL" $inputs -o "$TMP/remote/" -r 48 --jobs 4 -d "$TMP/remote/" 2>"$TMP/batch.err"
rc=$?
t1=$(date +%s)
[ "$rc" = "$(cat "$TMP/local/teapot.rc")" ] || fail "batch exit $rc (the first failure, teapot, exits $(cat "$TMP/local/teapot.rc") locally): $(tail -n 5 "$TMP/batch.err")"
same=0
for m in $MESHES; do
    if [ "$(cat "$TMP/local/$m.rc")" = 0 ]; then
        cmp -s "$TMP/local/$m.msh" "$TMP/remote/$m.msh" || fail "$m: --server mesh differs from the local one"
        jq -e '.tets > 0 and .inverted_tets == 0' "$TMP/remote/$m.json" >/dev/null || fail "$m diagnostics"
        same=$((same + 1))
    else
        [ ! -e "$TMP/remote/$m.msh" ] || fail "$m failed locally but --server wrote a mesh"
        grep -q "$m.obj: the mesh was refused" "$TMP/batch.err" || fail "$m: no refusal message"
    fi
done
[ "$(grep -c '^shellmesh: \[[0-9]*/12\]' "$TMP/batch.err")" = 12 ] || fail "batch progress lines"
# 4 in flight: jobs accepted and not yet deleted (the client deletes each when done); the
# stores word their log lines apart ("accepted: ..." or "accepted into the shared queue")
inflight=$(awk '/ accepted(:| into)/{n++; if (n > m) m = n} / deleted( \(|$)/{n--} END{print m + 0}' "$LOG")
[ "$(grep -cE ' accepted(:| into)' "$LOG")" = 12 ] || fail "not 12 jobs reached the daemon"
[ "$inflight" = 4 ] || fail "at most $inflight jobs in flight, expected 4"
note "batch of 12 meshes, --jobs 4 (4 in flight), $((t1 - t0)) s: $same byte-identical to the local runs, teapot and bunny_holes refused alike"

# ---- one run: diagnostics, preview, TetGen, Draco input
"$CLI" -q "$DATA/bunny.drc" -o "$TMP/l.node" -r 40 -l 2 -d "$TMP/l.json" --preview "$TMP/l.png" --cut y:0.4 --preview-size 320 ||
    fail "local bunny.drc"
"$CLI" --server "$URL" "$DATA/bunny.drc" -o "$TMP/r.node" -r 40 -l 2 -d "$TMP/r.json" --preview "$TMP/r.png" --cut y:0.4 --preview-size 320 2>"$TMP/one.err" ||
    fail "--server bunny.drc: $(tail -n 3 "$TMP/one.err")"
cmp -s "$TMP/l.node" "$TMP/r.node" && cmp -s "$TMP/l.ele" "$TMP/r.ele" || fail ".node/.ele differ"
cmp -s "$TMP/l.png" "$TMP/r.png" || fail "preview differs"
jq -e --slurpfile l "$TMP/l.json" '.tets == $l[0].tets and .fill == $l[0].fill and .params == $l[0].params' \
    "$TMP/r.json" >/dev/null || fail "diagnostics differ from the local ones"
grep -q '^progress: extrude' "$TMP/one.err" || fail "no progress lines: $(head -n 3 "$TMP/one.err")"
grep -q 'tets, .* points, fill' "$TMP/one.err" || fail "no summary line"
note "Draco in, TetGen .node + .ele, preview PNG and diagnostics as the local run"

# ---- the local exit status on every failure
for case in "self_intersecting.obj -r 16" "open.obj" "nonmanifold.obj" "nan.obj" \
            "degenerate.obj" "single_triangle.obj" "bad_coord.obj" "good_octa.obj -l 65" \
            "good_octa.obj --rho 2" "good_octa.obj --method magic" "missing.obj"; do
    file=${case%% *}
    extra=""
    [ "$file" != "$case" ] && extra=${case#* }
    src="$D/$file"
    [ -f "$src" ] || src="$TMP/$file"
    # shellcheck disable=SC2086
    "$CLI" -q "$src" -o "$TMP/x.msh" $extra 2>/dev/null
    want=$?
    # shellcheck disable=SC2086
    "$CLI" -q --server "$URL" "$src" -o "$TMP/x.msh" $extra 2>"$TMP/e.err"
    got=$?
    [ "$got" = "$want" ] && [ "$want" != 0 ] || fail "$case: --server exit $got, local $want: $(cat "$TMP/e.err")"
    note "$case: exit $got like the local run: $(cut -c1-110 "$TMP/e.err")"
done
"$CLI" -q --server "$URL" "$DATA/box.obj" -o "$TMP/x.msh" --inner "$TMP/i.obj" 2>/dev/null
[ $? = 2 ] || fail "--inner with --server must be refused"
"$CLI" -q --server "$URL" "$DATA/box.obj" "$DATA/sphere.obj" -o "$TMP/x.msh" 2>/dev/null
[ $? = 2 ] || fail "several inputs need -o DIR/"
stop_shelld
[ "$RC" = 0 ] || fail "exit status $RC"

# ---- 503 retried after Retry-After; Ctrl-C cancels the job
start_shelld --workers 1 --queue 1 --heartbeat 1
code=$(req "$TMP/l1" -H 'Content-Type: model/obj' --data-binary "@$DATA/box.obj" "$URL/shell?resolution=400&layers=3")
[ "$code" = 202 ] || fail "long job 1: $code"
L1=$(jq -r .id "$TMP/l1.body")
wait_state "$L1" running 30
code=$(req "$TMP/l2" -H 'Content-Type: model/obj' --data-binary "@$DATA/box.obj" "$URL/shell?resolution=400&layers=3")
[ "$code" = 202 ] || fail "long job 2: $code"
L2=$(jq -r .id "$TMP/l2.body")
"$CLI" --server "$URL" "$DATA/box.obj" -o "$TMP/retry.msh" -r 32 2>"$TMP/retry.err" &
CPID=$!
sleep 1
curl -s -m 5 -X DELETE "$URL/jobs/$L2" >/dev/null
curl -s -m 5 -X DELETE "$URL/jobs/$L1" >/dev/null
wait "$CPID" || fail "--server after a 503: $(cat "$TMP/retry.err")"
grep -q "the server is busy (HTTP 503); retrying every 5 s" "$TMP/retry.err" || fail "no 503 notice: $(cat "$TMP/retry.err")"
[ -s "$TMP/retry.msh" ] || fail "no result after the retry"
note "503 queue-full: retried after Retry-After (5 s), then meshed"

: >"$TMP/int.err"
"$CLI" --server "$URL" "$DATA/box.obj" -o "$TMP/int.msh" -r 400 -l 3 2>"$TMP/int.err" &
CPID=$!
i=0
# the first stage after the repair: the job has seconds left (the default method spends
# them smoothing after sdf), and the Redis store's node hears of a cancel within a heartbeat
while ! grep -q '^progress: sdf' "$TMP/int.err" && [ $i -lt 300 ]; do sleep 0.1; i=$((i + 1)); done
JID=$(grep -o 'job=[0-9a-f]* accepted' "$LOG" | tail -n 1 | sed 's/job=//; s/ accepted//')
kill -INT "$CPID"
wait "$CPID"
rc=$?
[ "$rc" = 130 ] || fail "interrupted --server run: exit $rc: $(tail -n 3 "$TMP/int.err")"
wait_state "$JID" canceled 30
[ ! -e "$TMP/int.msh" ] && [ ! -e "$TMP/int.msh.part" ] || fail "an interrupted run left output"
grep -q "interrupted (job $JID canceled)" "$TMP/int.err" || fail "interrupt message: $(tail -n 2 "$TMP/int.err")"
note "Ctrl-C: exit 130, job $JID canceled on the server, nothing written"
grep -q "==$PID==" "$LOG" && fail "sanitizer report from the daemon"
stop_shelld
[ "$RC" = 0 ] || fail "exit status $RC"

# ---- unreachable: at once, clear message, exit 6
t0=$(date +%s)
"$CLI" --server http://127.0.0.1:1 "$DATA/box.obj" -o "$TMP/u.msh" 2>"$TMP/u.err"
rc=$?
[ "$rc" = 6 ] || fail "unreachable: exit $rc"
[ $(($(date +%s) - t0)) -le 5 ] || fail "unreachable: not at once"
grep -q "cannot reach the server http://127.0.0.1:1" "$TMP/u.err" || fail "unreachable message: $(cat "$TMP/u.err")"
"$CLI" --server ftp://127.0.0.1 "$DATA/box.obj" -o "$TMP/u.msh" 2>/dev/null
[ $? = 2 ] || fail "a non-HTTP --server must be refused"
note "unreachable server: exit 6 at once: $(cat "$TMP/u.err")"

# ---- token
printf 'cli-s3cret\n' >"$TMP/token"
start_shelld --workers 1 --token-file "$TMP/token"
"$CLI" -q --server "$URL" --token-file "$TMP/token" "$DATA/box.obj" -o "$TMP/tok.msh" -r 32 || fail "--token-file"
"$CLI" -q --server "$URL" --token cli-s3cret "$DATA/box.obj" -o "$TMP/tok.msh" -r 32 || fail "--token"
"$CLI" -q --server "$URL" "$DATA/box.obj" -o "$TMP/tok2.msh" 2>"$TMP/tok.err"
rc=$?
[ "$rc" = 2 ] && grep -q "Bearer" "$TMP/tok.err" || fail "no token: exit $rc: $(cat "$TMP/tok.err")"
note "--token, --token-file; none: exit 2"
grep -q "==$PID==" "$LOG" && fail "sanitizer report from the daemon"
stop_shelld
[ "$RC" = 0 ] || fail "exit status $RC"
echo "PASS"
