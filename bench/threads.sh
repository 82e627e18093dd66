#!/bin/sh
# shellmesh per-stage parallel efficiency: the default run (force, N = 128, one layer) with
# --threads 1 and --threads 2 on the larger test meshes and the bunny subdivided x16; each
# stage's seconds from the diagnostics (medians of RUNS runs), the speedup t1 / t2 and the
# efficiency t1 / (2 t2) per stage and for the whole run. Prints a Markdown table (to
# BENCH_THREADS_OUT too when set). Run by `make bench`, or alone:
#   BUILD=build bench/threads.sh
# Knobs: BENCH_RUNS (3), BENCH_THREADS_MESHES (bunny, cheburashka, rocker-arm),
# BENCH_THREADS_SCALE ("16": bunny subdivisions; "" for none).
set -eu
BUILD=${BUILD:-build}
cd "$(dirname "$0")/.."
ROOT=$(pwd)
CLI="$ROOT/$BUILD/shellmesh"
RUNS=${BENCH_RUNS:-3}
PY=/usr/bin/python3
TOOLS="$ROOT/bench/tools.py"
MESHES=${BENCH_THREADS_MESHES:-tests/data/bunny.obj tests/data/cheburashka.obj tests/data/rocker-arm.obj}
SCALE=${BENCH_THREADS_SCALE-16}
[ -x "$CLI" ] || { echo "threads: $CLI is missing: run make first" >&2; exit 1; }
command -v jq >/dev/null || { echo "threads: jq is missing" >&2; exit 1; }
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
stages="sdf extrude shell diagnostics total"

# stage_median FILE COLUMN: median of one column (1-based) of a tab-separated file
stage_median() { cut -f "$2" "$1" | median; }

{
echo "| surface | triangles | threads | sdf | extrude | shell | diagnostics | whole run |"
echo "|---|---|---|---|---|---|---|---|"
for f in $cases; do
    name=$(basename "$f" .obj)
    for t in 1 2; do
        : >"$TMP/st$t"
        i=0
        while [ "$i" -lt "$RUNS" ]; do
            i=$((i + 1))
            if ! "$CLI" "$f" -o "$TMP/o.vtu" --threads "$t" --diagnostics "$TMP/d.json" -q \
                    >/dev/null 2>"$TMP/err"; then
                echo "threads: $name: $(tail -c 300 "$TMP/err")" >&2
                exit 1
            fi
            jq -r '[.seconds.sdf, .seconds.extrude, .seconds.shell, .seconds.diagnostics,
                    .seconds.total] | @tsv' "$TMP/d.json" >>"$TMP/st$t"
        done
    done
    ntri=$(jq '.surface_triangles' "$TMP/d.json")
    row1="| $name | $ntri | 1 |"
    row2="| | | 2 |"
    row3="| | | speedup (efficiency) |"
    c=1
    for s in $stages; do
        a=$(stage_median "$TMP/st1" "$c")
        b=$(stage_median "$TMP/st2" "$c")
        row1="$row1 $(awk -v x="$a" 'BEGIN { printf "%.3f", x }') |"
        row2="$row2 $(awk -v x="$b" 'BEGIN { printf "%.3f", x }') |"
        row3="$row3 $(awk -v x="$a" -v y="$b" 'BEGIN { if (y > 0) printf "%.2fx (%.0f %%)", x / y, 50 * x / y; else print "-" }') |"
        c=$((c + 1))
    done
    echo "$row1"
    echo "$row2"
    echo "$row3"
done
} | tee "${BENCH_THREADS_OUT:-/dev/null}"
