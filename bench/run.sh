#!/bin/sh
# shellmesh benchmarks (issue 8): per stage and method, peers (TetGen, Gmsh, OpenVDB) in the
# same run, scaling with triangles and resolution, Embree ray throughput. Prints Markdown
# tables and writes them to docs/BENCHMARKS.md. Run by `make bench`; BUILD = build folder.
# Knobs (environment): BENCH_RUNS (3) runs per case, BENCH_SLOW (2.5) seconds after which a
# case is not repeated, BENCH_TIMEOUT (60) seconds after which a CLI run is stopped,
# BENCH_RES ("64 128 256"), BENCH_METHODS (all the CLI accepts), BENCH_PEER_METHOD (force:
# the method compared whole-process with TetGen and Gmsh), BENCH_MESHES
# (tests/data/*.obj), BENCH_SCALING (1; 0 skips part 3), BENCH_OUT (docs/BENCHMARKS.md).
set -eu
BUILD=${BUILD:-build}
cd "$(dirname "$0")/.."
ROOT=$(pwd)
CLI="$ROOT/$BUILD/shellmesh"
RUNS=${BENCH_RUNS:-3}
SLOW=${BENCH_SLOW:-2.5}
LIMIT=${BENCH_TIMEOUT:-60}
RES=${BENCH_RES:-64 128 256}
# the closed meshes (bunny_holes is open: the potential method's test, not a peer case)
MESHES=${BENCH_MESHES:-$(ls tests/data/*.obj | grep -v '_holes\.obj$')}
OUT=${BENCH_OUT:-docs/BENCHMARKS.md}
PY=/usr/bin/python3
TOOLS="$ROOT/bench/tools.py"
TIME=/usr/bin/time

./scripts/install-deps.sh --bench
[ -x "$CLI" ] || { echo "bench: $CLI is missing: run make first" >&2; exit 1; }
[ -x "$TIME" ] || { echo "bench: $TIME is missing (Debian package time)" >&2; exit 1; }

TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT INT TERM
RAW="$ROOT/$BUILD/bench/raw.jsonl"
mkdir -p "$ROOT/$BUILD/bench"
: >"$RAW"
started=$(date +%s)

say() { echo "bench: $*" >&2; }
emit() { echo "$1" >>"$RAW"; }
note() { emit "$(jq -cn --arg t "$1" '{kind: "note", text: $t}')"; }

. "$ROOT/bench/lib.sh"

slow() { awk -v w="$1" -v s="$SLOW" 'BEGIN { exit !(w > s) }'; }

# ---- the machine and the tools, for the header of the tables
cpumodel=$(lscpu | sed -n 's/^Model name: *//p' | head -n 1)
mem=$(free -g | awk '/^Mem:/ { print $2 }')
load0=$(cut -d ' ' -f 1-3 /proc/loadavg)
ver() { dpkg-query -W -f='${Version}' "$1" 2>/dev/null || echo '?'; }
commit=$(git describe --always --dirty 2>/dev/null || echo '?')

# ---- build the OpenVDB peer (C++, so not by the Makefile's bench/*.c rule)
VDB="$ROOT/$BUILD/bench/vdb_sdf"
if [ ! -x "$VDB" ] || [ -n "$(find bench/vdb_sdf.cpp -newer "$VDB")" ]; then
    say "compiling bench/vdb_sdf.cpp"
    g++ -std=c++17 -O2 -DNDEBUG -Wall -Wextra -o "$VDB" bench/vdb_sdf.cpp \
        -lopenvdb -ltbb -lImath-3_1 -lpthread
fi

# ---- methods the CLI accepts: the names in --help, each tried on the box
methods=${BENCH_METHODS:-}
if [ -z "$methods" ]; then
    cands=$("$CLI" --help | sed -n 's/.*extrusion method: *\([^(]*\).*/\1/p' | tr ',|/' '   ')
    for m in $cands aof junctions force potential; do
        case " $methods " in *" $m "*) continue ;; esac
        if "$CLI" tests/data/box.obj -o "$TMP/probe.msh" -m "$m" -r 16 -q >/dev/null 2>&1; then
            methods="$methods $m"
        fi
    done
fi
methods=$(echo $methods)
[ -n "$methods" ] || { echo "bench: the CLI accepts none of the methods" >&2; exit 1; }
first=${methods%% *}
# the method of the whole-process comparison with the peers: the CLI's default (force)
# when measured, else the first
PEER=${BENCH_PEER_METHOD:-force}
case " $methods " in *" $PEER "*) ;; *) PEER=$first ;; esac
# the resolution the whole-process peer comparison uses: 128 when measured, else the first
REF=$(echo " $RES " | grep -q ' 128 ' && echo 128 || echo "${RES%% *}")
say "methods: $methods"

# ours METHOD MESHFILE NAME N KIND [VARIANT]: runs the CLI up to RUNS times (each stopped
# after LIMIT s), one raw line per run. VARIANT no-repair adds --no-repair (and runs once).
ours() {
    _m=$1 _f=$2 _name=$3 _n=$4 _kind=$5 _var=${6:-default}
    _extra="" _max=$RUNS
    [ "$_var" = no-repair ] && _extra="--no-repair --allow-invalid" _max=1
    _i=0
    while [ "$_i" -lt "$_max" ]; do
        _i=$((_i + 1))
        rm -f "$TMP/d.json"
        # shellcheck disable=SC2086
        timed "$TMP/cli.out" "$TMP/cli.err" timeout "$LIMIT" "$CLI" "$_f" -o "$TMP/out.msh" \
            -m "$_m" -r "$_n" -d "$TMP/d.json" -q $_extra
        if [ "$RC" -ne 0 ] || [ ! -s "$TMP/d.json" ]; then
            if [ "$RC" -eq 124 ]; then
                STOPPED=1
                say "$_m $_name N=$_n $_var stopped after $LIMIT s"
            else
                say "$_m $_name N=$_n $_var failed (exit $RC): $(head -c 300 "$TMP/cli.err")"
            fi
            emit "$(jq -cn --arg m "$_m" --arg mesh "$_name" --argjson n "$_n" --arg v "$_var" \
                --argjson rc "$RC" --arg k "$_kind" --argjson lim "$LIMIT" '
                {kind: $k, rc: $rc, limit: $lim,
                 key: (if $k == "scale" then [$mesh, $n, $v] else [$m, $mesh, $n] end)}')"
            return 0
        fi
        emit "$(jq -c --arg m "$_m" --arg mesh "$_name" --argjson n "$_n" --arg k "$_kind" \
            --arg v "$_var" --argjson wall "$WALL" --argjson rss "$RSS" --argjson cpu "$CPU" '
            def nums: with_entries(select(.value | type == "number"));
            {kind: $k, key: (if $k == "scale" then [$mesh, $n, $v] else [$m, $mesh, $n] end),
             rc: 0, seconds: .seconds, wall: $wall, cpu: $cpu, rss_kb: $rss, tets: .tets,
             fill: .fill,
             overlap: .overlap, vertices: .surface_vertices, triangles: .surface_triangles,
             surface_volume: .surface_volume, mean_extrusion: .extrusion.mean,
             crossings: .validation.crossings_initial,
             extra: ((.[$m] // .method_stats // .stats // {}) | if type == "object" then nums
                     else {} end)}' "$TMP/d.json")"
        cp "$TMP/d.json" "$TMP/last-$_m-$_name-$_n-$_var.json"
        slow "$WALL" && break
    done
    return 0
}

# vdb MESHFILE NAME N MODE: OpenVDB mesh-to-volume, one raw line
vdb() {
    _n=$3
    _runs=$RUNS
    [ "$_n" -ge 256 ] && [ "$4" = dense ] && _runs=1
    timed "$TMP/vdb.out" "$TMP/vdb.err" "$VDB" -n "$_runs" -c 1000 -t 2 "$1" "$_n" "$4"
    if [ "$RC" -ne 0 ]; then
        say "vdb $2 N=$_n $4 failed: $(head -c 300 "$TMP/vdb.err")"
        return 0
    fi
    emit "$(jq -c --arg mesh "$2" --argjson n "$_n" --arg mode "$4" --argjson rss "$RSS" \
        '. + {kind: "vdb", key: [$mesh, $n, $mode], rss_kb: $rss}' "$TMP/vdb.out")"
}

# tetgen MESHFILE NAME KIND: tetgen -pYq on the surface as .off, up to RUNS runs
tetgen_run() {
    "$PY" "$TOOLS" convert "$1" "$TMP/tg.off"
    _i=0
    while [ "$_i" -lt "$RUNS" ]; do
        _i=$((_i + 1))
        rm -f "$TMP"/tg.1.*
        timed "$TMP/tg.log" "$TMP/tg.err" tetgen -pYqQ "$TMP/tg.off"
        _tets=0
        [ -s "$TMP/tg.1.ele" ] && _tets=$(head -n 1 "$TMP/tg.1.ele" | awk '{ print $1 }')
        emit "$(jq -cn --arg mesh "$2" --arg k "$3" --argjson rc "$RC" --argjson wall "$WALL" \
            --argjson rss "$RSS" --argjson tets "$_tets" --argjson cpu "$CPU" \
            '{kind: $k, key: [$mesh], rc: $rc, wall: $wall, cpu: $cpu, rss_kb: $rss,
              tets: $tets}')"
        [ "$RC" -eq 0 ] || { say "tetgen $2 failed: $(tail -c 300 "$TMP/tg.log")"; break; }
        slow "$WALL" && break
    done
    return 0
}

# gmsh_run MESHFILE NAME DEPTH SOLIDVOL: one inward layer along the normals, 3 tets per prism
gmsh_run() {
    "$PY" "$TOOLS" convert "$1" "$TMP/gm.stl"
    cat >"$TMP/gm.geo" <<EOF
// shellmesh bench: gmsh boundary-layer extrusion of the discrete surface, one layer inward
Merge "$TMP/gm.stl";
out[] = Extrude { Surface{1}; Layers{1, -$3}; };
EOF
    _i=0
    while [ "$_i" -lt "$RUNS" ]; do
        _i=$((_i + 1))
        rm -f "$TMP/gm.msh"
        timed "$TMP/gm.log" "$TMP/gm.err" gmsh "$TMP/gm.geo" -3 -v 1 -o "$TMP/gm.msh"
        if [ "$RC" -ne 0 ] || [ ! -s "$TMP/gm.msh" ]; then
            say "gmsh $2 failed: $(tail -c 300 "$TMP/gm.log") $(tail -c 300 "$TMP/gm.err")"
            emit "$(jq -cn --arg mesh "$2" '{kind: "gmsh", key: [$mesh], rc: 1}')"
            return 0
        fi
        _vol='{}'
        [ "$_i" -eq 1 ] && _vol=$("$PY" "$TOOLS" tetvol "$TMP/gm.msh")
        emit "$(echo "$_vol" | jq -c --arg mesh "$2" --argjson wall "$WALL" --argjson rss "$RSS" \
            --argjson depth "$3" --argjson sv "$4" --argjson cpu "$CPU" \
            '. + {kind: "gmsh", key: [$mesh], rc: 0, wall: $wall, cpu: $cpu, rss_kb: $rss,
                  depth: $depth, solid_volume: $sv}')"
        slow "$WALL" && break
    done
    return 0
}

# ---- 1. shellmesh per stage and method; 2. peers on the same meshes
for f in $MESHES; do
    name=$(basename "$f" .obj)
    for m in $methods; do
        for n in $RES; do
            say "$m $name N=$n"
            ours "$m" "$f" "$name" "$n" ours
        done
    done
    say "peers $name"
    tetgen_run "$f" "$name" tetgen
    d="$TMP/last-$PEER-$name-$REF-default.json"
    if [ -s "$d" ]; then
        depth=$(jq '.extrusion.mean' "$d")
        sv=$(jq '.surface_volume' "$d")
    else
        depth=$("$PY" -c "import sys; sys.path.insert(0, '$ROOT/bench'); import tools as t
v, f = t.read_obj('$f'); import math
lo = [min(p[i] for p in v) for i in range(3)]; hi = [max(p[i] for p in v) for i in range(3)]
print(0.005 * math.dist(lo, hi))")
        sv=$("$PY" -c "import sys; sys.path.insert(0, '$ROOT/bench'); import tools as t
print(t.volume(*t.read_obj('$f')))")
    fi
    gmsh_run "$f" "$name" "$depth" "$sv"
    for n in $RES; do
        vdb "$f" "$name" "$n" dense
        vdb "$f" "$name" "$n" narrow
    done
done

# our distance field alone: bench_sdf when it exists, else the CLI's seconds.sdf
SDFB="$ROOT/$BUILD/bench/bench_sdf"
sdf_source="the CLI's seconds.sdf (median of the part-1 runs, method $first); memory = the whole CLI"
[ -x "$SDFB" ] && sdf_source="bench/bench_sdf on 2 threads, its own process (peak memory of the SDF alone)"
for f in $MESHES; do
    name=$(basename "$f" .obj)
    for n in $RES; do
        nodes=$(jq -s --arg mesh "$name" --argjson n "$n" \
            'map(select(.kind == "vdb" and .key == [$mesh, $n, "dense"]))[0].our_nodes // 0' "$RAW")
        if [ -x "$SDFB" ]; then
            timed "$TMP/sdf.out" "$TMP/sdf.err" "$SDFB" -t 2 "$f" "$n"
            if [ "$RC" -eq 0 ]; then
                line=$("$PY" -c "
import re, sys
for l in open('$TMP/sdf.out'):
    m = re.search(r'(\d+)\s*x\s*(\d+)\s*x\s*(\d+)\s+([0-9.]+)(\s+[0-9.]+)?', l)
    if m and not l.startswith('mesh'):
        a, b, c, s, u = m.groups()
        st = re.search(r'\|\s*([0-9.]+)\s+([0-9.]+)\s+([0-9.]+)\s+([0-9.]+)\s*\|', l)
        print(int(a) * int(b) * int(c), s, (u or 'null').strip(),
              '[%s]' % ','.join(st.groups()) if st else 'null'); break")
                set -- $line
                emit "$(jq -cn --arg mesh "$name" --argjson n "$n" --argjson nodes "$1" \
                    --argjson s "$2" --argjson u "$3" --argjson st "$4" --argjson rss "$RSS" \
                    '{kind: "ours_sdf", key: [$mesh, $n], nodes: $nodes, seconds: $s,
                      cpu_seconds: $u, stage_cpu: $st, rss_mb: ($rss / 1024)}')"
                continue
            fi
            say "bench_sdf $name N=$n failed: $(head -c 300 "$TMP/sdf.err")"
        fi
        emit "$(jq -cs --arg mesh "$name" --argjson n "$n" --arg m "$first" --argjson nodes "$nodes" '
            map(select(.kind == "ours" and .key == [$m, $mesh, $n] and .rc == 0)) as $r |
            ($r | map(.seconds.sdf) | sort) as $s |
            if ($s | length) == 0 then empty else
            {kind: "ours_sdf", key: [$mesh, $n], nodes: $nodes,
             seconds: (if ($s | length) % 2 == 1 then $s[($s | length) / 2 | floor]
                       else ($s[($s | length) / 2 - 1] + $s[($s | length) / 2]) / 2 end),
             rss_mb: ($r | map(.rss_kb) | max / 1024)} end' "$RAW")"
    done
done

# ---- 3. scaling: the bunny subdivided 4x and 16x
if [ "${BENCH_SCALING:-1}" != 0 ] && [ -f tests/data/bunny.obj ]; then
    cp tests/data/bunny.obj "$TMP/bunny.obj"
    "$PY" "$TOOLS" subdivide tests/data/bunny.obj "$TMP/bunny-x4.obj" 1 >/dev/null
    "$PY" "$TOOLS" subdivide tests/data/bunny.obj "$TMP/bunny-x16.obj" 2 >/dev/null
    # bunny x1 TetGen from part 2, under the scaling kind too
    jq -c 'select(.kind == "tetgen" and .key == ["bunny"]) | .kind = "tetgen_scale"' "$RAW" \
        >"$TMP/tgb.jsonl"
    if [ -s "$TMP/tgb.jsonl" ]; then
        cat "$TMP/tgb.jsonl" >>"$RAW"
    else
        tetgen_run "$TMP/bunny.obj" bunny tetgen_scale
    fi
    for name in bunny bunny-x4 bunny-x16; do
        STOPPED=0
        for n in $RES; do
            say "scaling $name N=$n"
            # a default run stopped at one N: the budget is spent, skip the higher ones
            # the bunny's default runs of part 1 are the same command: reuse them
            jq -c --arg m "$first" --argjson n "$n" 'select(.kind == "ours" and
                .key == [$m, "bunny", $n]) | .kind = "scale" | .key = ["bunny", $n, "default"]' \
                "$RAW" >"$TMP/reuse.jsonl"
            if [ "$name" = bunny ] && [ -s "$TMP/reuse.jsonl" ]; then
                cat "$TMP/reuse.jsonl" >>"$RAW"
            elif [ "$STOPPED" -eq 0 ]; then
                ours "$first" "$TMP/$name.obj" "$name" "$n" scale
            else
                emit "$(jq -cn --arg mesh "$name" --argjson n "$n" \
                    '{kind: "scale", key: [$mesh, $n, "default"], rc: -1}')"
            fi
            ours "$first" "$TMP/$name.obj" "$name" "$n" scale no-repair
            [ "$name" = bunny ] || vdb "$TMP/$name.obj" "$name" "$n" dense
        done
        [ "$name" = bunny ] || tetgen_run "$TMP/$name.obj" "$name" tetgen_scale
    done
fi

# ---- 4. Embree ray throughput (the potential method's engine)
RAYS="$ROOT/$BUILD/bench/bench_rays"
if [ -x "$RAYS" ]; then
    for name in bunny bunny-x16; do
        f="$TMP/$name.obj"
        [ -f "$f" ] || f=tests/data/$name.obj
        [ -f "$f" ] || continue
        say "rays $name"
        "$RAYS" -j -n 3 -p 2000 "$f" >"$TMP/rays.out" 2>"$TMP/rays.err" || {
            say "bench_rays failed: $(head -c 300 "$TMP/rays.err")"; continue; }
        jq -c --arg mesh "$name" '. + {kind: "rays", mesh: $mesh}' "$TMP/rays.out" >>"$RAW"
    done
fi

# ---- the tables
load1=$(cut -d ' ' -f 1-3 /proc/loadavg)
elapsed=$(($(date +%s) - started))
emit "$(jq -cn --arg cmd "${BENCH_CMD:-make bench}" --arg date "$(date -u '+%Y-%m-%d %H:%M UTC')" \
    --arg machine "$cpumodel, $(nproc) cores, $mem GB RAM, $(uname -sr); load average $load0 at the start, $load1 at the end (the machine is shared)" \
    --arg build "$BUILD (gcc $(gcc -dumpversion), -O2)" --arg commit "$commit" \
    --arg openvdb "$(ver libopenvdb-dev)" --arg sdfsrc "$sdf_source" --argjson ref "$REF" --arg peer "$PEER" --arg scalem "$first" \
    --arg note "Peers: TetGen $(ver tetgen), Gmsh $(gmsh --version 2>&1 | tail -n 1), OpenVDB $(ver libopenvdb-dev), Embree $(ver libembree-dev). Runs per case: $RUNS, fewer when a run took over $SLOW s (OpenVDB dense at N >= 256: 1 run); the whole benchmark took $elapsed s." \
    '{kind: "meta", command: $cmd, date: $date, machine: $machine, build: $build,
      commit: $commit, openvdb: $openvdb, ours_sdf_source: $sdfsrc, note: $note,
      ref_n: $ref, peer_method: $peer, scale_method: $scalem}')"
mkdir -p "$(dirname "$OUT")"
"$PY" "$TOOLS" report "$RAW" "$OUT"
say "wrote $OUT (raw results: $RAW) in $elapsed s"
