#!/bin/sh
# README, section "From a pipeline": every example block (marked <!-- pipeline: NAME -->) is
# run as it stands against a real shelld (only http://127.0.0.1:8080 is replaced by the test
# daemon's URL), from a directory that looks like the repository root, and its outputs are
# checked.
. "$(dirname "$0")/lib/common.sh"
W="$TMP/work"
mkdir -p "$W" "$TMP/bin"
ln -s "$ROOT/tests" "$W/tests"
ln -s "$ROOT/clients" "$W/clients"
ln -s "$ROOT/$BUILD" "$W/build"
ln -s "$PY" "$TMP/bin/python3"
# extract NAME: the fenced block after the marker, with the test daemon's URL
extract() {
    awk -v name="$1" '
        $0 == "<!-- pipeline: " name " -->" { want = 1; next }
        want && /^```/ { if (inblock) exit; inblock = 1; next }
        inblock { print }' "$ROOT/README.md" | sed "s|http://127.0.0.1:8080|$URL|g"
}
start_shelld --workers 2
n=0
for name in curl cli python python-command; do
    extract "$name" >"$TMP/$name.block"
    [ -s "$TMP/$name.block" ] || fail "README has no example '$name'"
    case "$name" in
    python) (cd "$W" && PATH="$TMP/bin:$PATH" timeout 300 "$PY" "$TMP/$name.block") >"$TMP/$name.out" 2>&1 ;;
    *) (cd "$W" && PATH="$TMP/bin:$PATH" timeout 300 sh -e "$TMP/$name.block") >"$TMP/$name.out" 2>&1 ;;
    esac || fail "example '$name' failed: $(tail -n 5 "$TMP/$name.out")"
    n=$((n + 1))
    note "example '$name' ran: $(tail -n 1 "$TMP/$name.out" | cut -c1-100)"
done
[ "$n" = 4 ] || fail "ran $n examples"
# curl: a mesh from ?wait=true, the event names in order, the .vtu
head -c 11 "$W/bunny.msh" | grep -q '^\$MeshFormat' || fail "curl: bunny.msh is not a Gmsh mesh"
[ "$(head -n 1 "$TMP/curl.out")" = queued ] && [ "$(sed -n 2p "$TMP/curl.out")" = started ] &&
    [ "$(tail -n 1 "$TMP/curl.out")" = succeeded ] || fail "curl: events $(tr '\n' ' ' <"$TMP/curl.out")"
grep -q '<VTKFile' "$W/spot.vtu" || fail "curl: spot.vtu"
# cli: the single run and the batch, the batch's box as a local run gives it
grep -q '<VTKFile' "$W/bunny.vtu" && jq -e '.tets > 0' "$W/bunny.json" >/dev/null || fail "cli: bunny"
for m in torus spot cylinder box; do
    [ -s "$W/shells/$m.msh" ] && jq -e '.tets > 0' "$W/shells/$m.json" >/dev/null || fail "cli: shells/$m"
done
grep -q '^exit status 0$' "$TMP/cli.out" || fail "cli: $(tail -n 2 "$TMP/cli.out")"
"$ROOT/$BUILD/shellmesh" -q "$ROOT/tests/data/box.obj" -o "$TMP/box.msh" -r 64 || fail "local box"
cmp -s "$TMP/box.msh" "$W/shells/box.msh" || fail "cli: shells/box.msh differs from a local run"
# python: progress lines, the tets, the .vtu; the command's .msh
grep -q '^extrude .* 100 %$' "$TMP/python.out" && grep -q '^[0-9]* tets$' "$TMP/python.out" ||
    fail "python: $(tail -n 3 "$TMP/python.out")"
grep -q '<VTKFile' "$W/bunny.vtu" || fail "python: bunny.vtu"
head -c 11 "$W/torus.msh" | grep -q '^\$MeshFormat' || fail "python-command: torus.msh"
grep -q "==$PID==" "$LOG" && fail "sanitizer report from the daemon"
stop_shelld
[ "$RC" = 0 ] || fail "exit status $RC"
echo "PASS ($n examples)"
