# shellmesh benchmarks: what bench/run.sh, bench/vs_tetgen.sh and bench/threads.sh share
# (sourced; timed needs TIME = GNU time and TMP = a scratch directory).

# median of the numbers on stdin
median() { sort -g | awk '{ a[NR] = $1 } END { if (NR == 0) print "nan"; else if (NR % 2) print a[(NR + 1) / 2]; else print (a[NR / 2] + a[NR / 2 + 1]) / 2 }'; }

# timed OUT ERR CMD...: runs CMD under GNU time; sets RC, WALL (s, ns clock), RSS (KB peak),
# CPU (user + system s of the process and its children: less distorted than WALL when other
# jobs share the cores).
timed() {
    _out=$1 _err=$2
    shift 2
    _t0=$(date +%s.%N)
    set +e
    "$TIME" -f '%M %U %S' -o "$TMP/time" "$@" >"$_out" 2>"$_err"
    RC=$?
    set -e
    _t1=$(date +%s.%N)
    WALL=$(awk -v a="$_t0" -v b="$_t1" 'BEGIN { printf "%.6f", b - a }')
    RSS=$(tail -n 1 "$TMP/time" | awk 'NF == 3 { print $1 }')
    CPU=$(tail -n 1 "$TMP/time" | awk 'NF == 3 { printf "%.2f", $2 + $3 }')
    [ -n "$RSS" ] || RSS=0
    [ -n "$CPU" ] || CPU=0
}
