#!/bin/sh
# shellmesh: writes every tet format (test_write's export test, SM_WRITE_DIR) and reads each
# file back with meshio, gmsh (.msh binary/ASCII, .vtk, .mesh) and tetgen (.node/.ele),
# comparing points, tets and cell data with the reference; exits nonzero on any mismatch.
set -eu
BUILD=${BUILD:-build}
PY=/usr/bin/python3
dir=$(mktemp -d /tmp/sm_readback.XXXXXX)
trap 'rm -rf "$dir"' EXIT

if ! SM_WRITE_DIR="$dir" "$BUILD/tests/test_write" test_export >"$dir/export.log" 2>&1 ||
    ! grep -q '^PASS write.test_export' "$dir/export.log"; then
    echo "readback: export failed"; cat "$dir/export.log"; exit 1
fi
for tool in gmsh tetgen "$PY"; do
    command -v "$tool" >/dev/null 2>&1 || { echo "readback: $tool not found"; exit 1; }
done

exec "$PY" - "$dir" <<'EOF'
import contextlib, io, os, re, shutil, subprocess, sys
import numpy as np
import meshio

d = sys.argv[1]
results = []          # (reader, file, ok, note)


def record(reader, f, problems):
    results.append((reader, os.path.basename(f), not problems, "; ".join(problems)))


def quiet_read(f):
    """meshio.read without the blank lines meshio 5 prints to stdout; meshio calls
    sys.exit(1) when no reader accepts a file, turned into an exception here."""
    with contextlib.redirect_stdout(io.StringIO()):
        try:
            return meshio.read(f)
        except SystemExit as e:
            raise RuntimeError(f"meshio rejected {os.path.basename(f)}") from e


def load_ref(name):
    with open(os.path.join(d, name + ".ref")) as fh:
        np_, nt, nl = (int(x) for x in fh.readline().split())
        pts = np.array([[float(x) for x in fh.readline().split()] for _ in range(np_)])
        rows = np.array([[int(x) for x in fh.readline().split()] for _ in range(nt)])
    return pts, rows[:, :4], rows[:, 4], rows[:, 5], nl


def concat(m, key):
    return np.concatenate([np.asarray(a).reshape(-1) for a in m.cell_data[key]])


def tets_of(m, problems):
    types = {c.type for c in m.cells}
    if types != {"tetra"}:
        problems.append(f"cell types {sorted(types)}")
    return np.concatenate([c.data for c in m.cells]) if m.cells else np.zeros((0, 4), int)


def det(P, T):
    a, b, c, e = (P[T[:, k]] for k in range(4))
    return np.einsum("ij,ij->i", np.cross(b - a, c - a), e - a)


def geo_key(P, T, attr=None):
    """Tets as rounded corner coordinates (node numbering may change in a re-save)."""
    q = np.round(P[T], 12)
    keys = [tuple(map(tuple, t)) for t in q]
    if attr is not None:
        keys = [k + (int(a),) for k, a in zip(keys, attr)]
    return sorted(keys)


def check_meshio(name, suffix, P, T, L, TR, nl):
    f = os.path.join(d, name + suffix)
    problems = []
    try:
        m = quiet_read(f)
    except Exception as e:          # noqa: BLE001
        record("meshio", f, [f"read failed: {e!r}"])
        return
    if m.points.shape != P.shape or not np.array_equal(m.points, P):
        problems.append("points differ")
    cells = tets_of(m, problems)
    is_msh = suffix.endswith(".msh")
    order = np.argsort(L, kind="stable") if is_msh else np.arange(len(L))
    if cells.shape != T.shape or not np.array_equal(cells, T[order]):
        problems.append("tets differ")
    def same(key, want):
        if key not in m.cell_data:
            problems.append(f"no cell data {key}")
        elif not np.array_equal(concat(m, key), want):
            problems.append(f"cell data {key} differs")
    if is_msh:
        same("gmsh:physical", L[order] + 1)
        same("gmsh:geometrical", L[order] + 1)
        same("triangle", TR[order])
        for k in range(nl):
            fd = m.field_data.get(f"layer_{k + 1}")
            if fd is None or list(fd) != [k + 1, 3]:
                problems.append(f"physical name layer_{k + 1}: {fd}")
    elif suffix in (".vtu", ".vtk"):
        same("layer", L)
        same("triangle", TR)
    elif suffix == ".mesh":
        same("medit:ref", L + 1)
    elif suffix == ".node":
        same("tetgen:ref", L)
    record("meshio", f, problems)


def run(cmd, cwd=None):
    p = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=120)
    return p.returncode, p.stdout + p.stderr


def check_gmsh(name, suffix, P, T, L, TR):
    f = os.path.join(d, name + suffix)
    out = os.path.join(d, "gmsh_" + name + suffix.replace(".", "_") + ".msh")
    problems = []
    rc, log = run(["gmsh", f, "-save", "-format", "msh41", "-o", out])
    bad = [l for l in log.splitlines() if l.startswith(("Error", "Warning"))]
    if rc != 0 or bad or not os.path.exists(out):
        record("gmsh", f, [f"gmsh rc {rc}: {' | '.join(bad)[:300]}"])
        return
    m = quiet_read(out)
    cells = tets_of(m, problems)
    if len(m.points) != len(P) or len(cells) != len(T):
        problems.append(f"counts {len(m.points)}/{len(cells)}")
    else:
        if suffix.endswith(".msh"):
            attr, want = concat(m, "gmsh:physical"), L + 1      # layer survives as group
        elif suffix == ".mesh":
            attr, want = concat(m, "gmsh:geometrical"), L + 1   # MEDIT refs -> entities
        else:
            attr, want = None, None
        if geo_key(m.points, cells, attr) != geo_key(P, T, want):
            problems.append("tets (by coordinates and layer) differ")
        if np.any(det(m.points, cells) <= 0):
            problems.append("inverted tets after gmsh read")
    if suffix.endswith(".msh"):
        geo = os.path.join(d, "view_" + name + ".geo")
        with open(geo, "w") as fh:
            fh.write(f'Merge "{f}";\n'
                     'Printf("SMCHK %g %g %g %g %g", Mesh.NbNodes, Mesh.NbTetrahedra, '
                     'PostProcessing.NbViews, View[0].Min, View[0].Max);\n')
        rc, log = run(["gmsh", geo, "-parse_and_exit"])
        mo = re.search(r"SMCHK (\S+) (\S+) (\S+) (\S+) (\S+)", log)
        want = [len(P), len(T), 1, TR.min(), TR.max()]
        if rc != 0 or not mo or [float(x) for x in mo.groups()] != [float(x) for x in want]:
            problems.append(f"gmsh view check: {mo.groups() if mo else log[-300:]}")
    record("gmsh", f, problems)


def check_tetgen(name, P, T, L):
    sub = os.path.join(d, "tetgen_" + name)
    os.makedirs(sub)
    for ext in (".node", ".ele"):
        shutil.copy(os.path.join(d, name + ext), sub)
    problems = []
    rc, log = run(["tetgen", "-rCV", name], cwd=sub)
    if rc != 0 or "the mesh appears to be consistent" not in log:
        problems.append(f"tetgen rc {rc}: {log[-300:]}")
    for what, n in (("points", len(P)), ("tetrahedra", len(T))):
        if not re.search(rf"Input {what}: {n}\n", log):
            problems.append(f"input {what} != {n}")
        if not re.search(rf"Mesh {what}: {n}\n", log):
            problems.append(f"mesh {what} != {n}")
    try:
        m = quiet_read(os.path.join(sub, name + ".1.node"))
        cells = tets_of(m, problems)
        if not np.allclose(m.points, P, rtol=0, atol=1e-12) or len(cells) != len(T):
            problems.append("tetgen output points/tets differ")
        elif geo_key(m.points, cells, concat(m, "tetgen:ref")) != geo_key(P, T, L):
            problems.append("tetgen output tets or region attributes differ")
        elif np.any(det(m.points, cells) <= 0):
            problems.append("tetgen output has inverted tets")
    except Exception as e:          # noqa: BLE001
        problems.append(f"reading tetgen output: {e!r}")
    record("tetgen -rC", name + ".node+.ele", problems)


for name in ("cubes", "grid"):
    P, T, L, TR, nl = load_ref(name)
    for suffix in (".msh", "_ascii.msh", ".vtu", ".vtk", ".mesh", ".node"):
        check_meshio(name, suffix, P, T, L, TR, nl)
    for suffix in (".msh", "_ascii.msh", ".vtk", ".mesh"):
        check_gmsh(name, suffix, P, T, L, TR)
    check_tetgen(name, P, T, L)

print(f"meshio {meshio.__version__}; {run(['gmsh', '--version'])[1].strip()}")
for reader, f, ok, note in results:
    print(f"{'ok  ' if ok else 'FAIL'} {reader:10s} {f:20s} {note}")
failed = sum(not r[2] for r in results)
print(f"readback: {len(results) - failed} accepted, {failed} failed")
sys.exit(1 if failed else 0)
EOF
