#!/bin/sh
# shellmesh against TetGen -pYq, side by side in one run: for every closed test mesh and the
# bunny subdivided x4, x16 and x64, the whole default run (`shellmesh IN -o OUT.vtu`, every
# stage, 2 threads) and TetGen's whole process on the same surface, medians of RUNS runs each,
# their ratio, our per-stage seconds (medians) and both peak memories; then a second table of
# the shell stage's phases (medians of the diagnostics' validation.seconds: repair, relocation,
# side diagonals, sliver collapse, smoothing; the repair's checks). Prints Markdown tables (to
# BENCH_TETGEN_OUT too when set). Run by `make bench` after bench/run.sh, or alone:
#   BUILD=build bench/vs_tetgen.sh
# Knobs: BENCH_RUNS (3), BENCH_TETGEN_MESHES (tests/data/*.obj without the open ones),
# BENCH_TETGEN_SCALE ("4 16 64": bunny subdivisions; "" for none).
set -eu
BUILD=${BUILD:-build}
cd "$(dirname "$0")/.."
ROOT=$(pwd)
CLI="$ROOT/$BUILD/shellmesh"
RUNS=${BENCH_RUNS:-3}
PY=/usr/bin/python3
TOOLS="$ROOT/bench/tools.py"
TIME=/usr/bin/time
MESHES=${BENCH_TETGEN_MESHES:-$(ls tests/data/*.obj | grep -v -e '_holes\.obj$' -e 'teapot\.obj$')}
SCALE=${BENCH_TETGEN_SCALE-4 16 64}
[ -x "$CLI" ] || { echo "vs_tetgen: $CLI is missing: run make first" >&2; exit 1; }
command -v tetgen >/dev/null || { echo "vs_tetgen: tetgen is missing (scripts/install-deps.sh --bench)" >&2; exit 1; }
[ -x "$TIME" ] || { echo "vs_tetgen: $TIME is missing (Debian package time)" >&2; exit 1; }
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT INT TERM

. "$ROOT/bench/lib.sh"

cases=""
for f in $MESHES; do cases="$cases $f"; done
if [ -n "$SCALE" ] && [ -f tests/data/bunny.obj ]; then
    for s in $SCALE; do
        lv=$(awk -v s="$s" 'BEGIN { n = 0; while (s > 1) { s /= 4; n++ } print n }')
        "$PY" "$TOOLS" subdivide tests/data/bunny.obj "$TMP/bunny-x$s.obj" "$lv" >/dev/null
        cases="$cases $TMP/bunny-x$s.obj"
    done
fi

: >"$TMP/phases"
{
echo "| surface | triangles | us: default run (s) | TetGen -pYq (s) | ratio | sdf | extrude | shell | diagnostics | our tets | TetGen tets | peak MB us / TetGen |"
echo "|---|---|---|---|---|---|---|---|---|---|---|---|"
for f in $cases; do
    name=$(basename "$f" .obj)
    "$PY" "$TOOLS" convert "$f" "$TMP/tg.off"
    : >"$TMP/ours"; : >"$TMP/tg"; : >"$TMP/st"; : >"$TMP/ph"
    ok=1
    i=0
    while [ "$i" -lt "$RUNS" ]; do
        i=$((i + 1))
        timed "$TMP/out" "$TMP/err" "$CLI" "$f" -o "$TMP/o.vtu" --diagnostics "$TMP/d.json"
        if [ "$RC" -ne 0 ]; then ok=0; echo "vs_tetgen: $name: exit $RC: $(tail -c 300 "$TMP/err")" >&2; break; fi
        echo "$WALL $RSS" >>"$TMP/ours"
        jq -r '[.seconds.sdf // 0, .seconds.extrude // 0, .seconds.shell // 0, .seconds.diagnostics // 0] | @tsv' "$TMP/d.json" >>"$TMP/st"
        jq -r '.validation | [.seconds.repair // 0, .seconds.relocate // 0, .seconds.diagonals // 0, .seconds.collapse // 0, .seconds.smooth // 0, .rounds // 0, .shrink_rounds // 0, .growth_steps // 0] | @tsv' "$TMP/d.json" >>"$TMP/ph"
        ntri=$(jq '.surface_triangles' "$TMP/d.json")
        ntet=$(jq '.tets' "$TMP/d.json")
        rm -f "$TMP"/tg.1.*
        timed "$TMP/out" "$TMP/err" tetgen -pYqQ "$TMP/tg.off"
        tgt=0
        [ -s "$TMP/tg.1.ele" ] && tgt=$(head -n 1 "$TMP/tg.1.ele" | awk '{ print $1 }')
        [ "$RC" -eq 0 ] && echo "$WALL $RSS" >>"$TMP/tg"
    done
    [ "$ok" -eq 1 ] || { echo "| $name | | failed | | | | | | | | | |"; continue; }
    us=$(awk '{ print $1 }' "$TMP/ours" | median)
    usm=$(awk '{ print $2 }' "$TMP/ours" | sort -g | tail -n 1)
    if [ -s "$TMP/tg" ]; then
        tg=$(awk '{ print $1 }' "$TMP/tg" | median)
        tgm=$(awk '{ print $2 }' "$TMP/tg" | sort -g | tail -n 1)
        ratio=$(awk -v a="$us" -v b="$tg" 'BEGIN { printf "%.1fx", a / b }')
    else
        tg=failed; tgm=0; ratio=""
    fi
    stages=""
    for c in 1 2 3 4; do stages="$stages | $(cut -f "$c" "$TMP/st" | median | awk '{ printf "%.2f", $1 }')"; done
    phases=""
    for c in 1 2 3 4 5; do phases="$phases | $(cut -f "$c" "$TMP/ph" | median | awk '{ printf "%.2f", $1 }')"; done
    echo "| $name | $(cut -f 3 "$TMP/st" | median | awk '{ printf "%.2f", $1 }')$phases | $(head -n 1 "$TMP/ph" | awk -F '\t' '{ printf "%d (%d shrink, %d growth)", $6, $7, $8 }') |" >>"$TMP/phases"
    printf '| %s | %s | %.2f | %s | %s%s | %s | %s | %.0f / %.0f |\n' "$name" "$ntri" "$us" \
        "$(awk -v t="$tg" 'BEGIN { if (t == "failed") print t; else printf "%.2f", t }')" "$ratio" \
        "$stages" "$ntet" "$tgt" "$(awk -v k="$usm" 'BEGIN { print k / 1024 }')" \
        "$(awk -v k="$tgm" 'BEGIN { print k / 1024 }')"
done
echo
echo "The shell stage's phases (medians, seconds; checks: the repair's validation rounds of the first run):"
echo
echo "| surface | shell | repair | relocate | diagonals | collapse | smooth | checks |"
echo "|---|---|---|---|---|---|---|---|"
cat "$TMP/phases"
} | tee "${BENCH_TETGEN_OUT:-/dev/null}"
