#!/usr/bin/python3
"""Independent check of a shellmesh result (reads files only, shares no code with the tool).

usage: check_shell.py SURFACE.obj TETS.(vtu|msh|...) DIAG.json LAYERS [VOLUME]

Checks: every tet positively oriented; every surface triangle is a boundary face of the tet
mesh (used by exactly one tet) and the surface points are unchanged; at most 3 tets per
triangle per layer; the tet volume sum matches diagnostics; the diagnostics' fill and overlap
agree within 2 percentage points with a Monte Carlo estimate made here (inside by crossing
parity, or by the generalized winding number >= 0.5 when the surface has boundary edges); the
surface volume matches VOLUME when given."""
import json
import sys

import meshio
import numpy as np

TOL_PP = 0.02


def load_obj(path):
    v, f = [], []
    with open(path) as fh:
        for line in fh:
            p = line.split()
            if not p:
                continue
            if p[0] == "v":
                v.append([float(x) for x in p[1:4]])
            elif p[0] == "f":
                idx = [int(x.split("/")[0]) for x in p[1:]]
                idx = [i - 1 if i > 0 else len(v) + i for i in idx]
                for k in range(1, len(idx) - 1):
                    f.append([idx[0], idx[k], idx[k + 1]])
    return np.array(v, float), np.array(f, int)


def winding(points, v, f):
    """Generalized winding number >= 0.5 (solid angles, Van Oosterom and Strackee)."""
    res = np.zeros(len(points), bool)
    for i0 in range(0, len(points), 256):
        p = points[i0:i0 + 256]
        a = v[f[:, 0]][None] - p[:, None]
        b = v[f[:, 1]][None] - p[:, None]
        c = v[f[:, 2]][None] - p[:, None]
        la, lb, lc = (np.linalg.norm(x, axis=2) for x in (a, b, c))
        det = np.einsum("ptk,ptk->pt", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("ptk,ptk->pt", a, b) * lc +
               np.einsum("ptk,ptk->pt", a, c) * lb + np.einsum("ptk,ptk->pt", b, c) * la)
        res[i0:i0 + 256] = (2 * np.arctan2(det, den)).sum(axis=1) / (4 * np.pi) >= 0.5
    return res


def is_open(f):
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    return bool((counts == 1).any())


def inside(points, v, f):
    """Crossing parity of a +x ray from each point (random direction tilt avoids edges)."""
    rng = np.random.default_rng(7)
    d = np.array([1.0, 1e-4 * rng.random(), 1e-4 * rng.random()])
    d /= np.linalg.norm(d)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    e1, e2 = b - a, c - a
    res = np.zeros(len(points), bool)
    for i0 in range(0, len(points), 256):
        p = points[i0:i0 + 256]
        h = np.cross(d, e2)                       # (T,3)
        det = np.einsum("ij,ij->i", e1, h)        # (T,)
        ok = np.abs(det) > 1e-300
        inv = np.where(ok, 1.0 / np.where(ok, det, 1), 0)
        s = p[:, None, :] - a[None, :, :]         # (P,T,3)
        u = np.einsum("ptk,tk->pt", s, h) * inv
        q = np.cross(s, e1[None, :, :])
        w = np.einsum("k,ptk->pt", d, q) * inv
        t = np.einsum("tk,ptk->pt", e2, q) * inv
        hit = ok & (u >= 0) & (w >= 0) & (u + w <= 1) & (t > 0)
        res[i0:i0 + 256] = (hit.sum(axis=1) % 2) == 1
    return res


def coverage(points, pts, tets):
    """Number of tets containing each point (bucketed by tet bounding boxes on a grid)."""
    P = pts[tets]                                  # (N,4,3)
    lo, hi = P.min(axis=1), P.max(axis=1)
    cnt = np.zeros(len(points), int)
    # bucket points in a coarse grid
    g = 24
    blo, bhi = points.min(axis=0), points.max(axis=0)
    cell = (bhi - blo) / g + 1e-12
    key = np.minimum(((points - blo) / cell).astype(int), g - 1)
    buckets = {}
    for i, k in enumerate(map(tuple, key)):
        buckets.setdefault(k, []).append(i)
    T = P[:, 1:, :] - P[:, :1, :]                  # (N,3,3)
    Minv = np.linalg.inv(np.transpose(T, (0, 2, 1)))
    klo = np.clip(((lo - blo) / cell).astype(int), 0, g - 1)
    khi = np.clip(((hi - blo) / cell).astype(int), 0, g - 1)
    for t in range(len(tets)):
        idx = []
        for x in range(klo[t, 0], khi[t, 0] + 1):
            for y in range(klo[t, 1], khi[t, 1] + 1):
                for z in range(klo[t, 2], khi[t, 2] + 1):
                    idx.extend(buckets.get((x, y, z), ()))
        if not idx:
            continue
        idx = np.array(idx)
        q = points[idx]
        m = np.all((q >= lo[t]) & (q <= hi[t]), axis=1)
        idx, q = idx[m], q[m]
        if len(idx) == 0:
            continue
        lam = (q - P[t, 0]) @ Minv[t].T
        inside_t = (lam >= 0).all(axis=1) & (lam.sum(axis=1) <= 1)
        cnt[idx[inside_t]] += 1
    return cnt


def main():
    surf_path, tet_path, diag_path, layers = sys.argv[1:5]
    layers = int(layers)
    volume = float(sys.argv[5]) if len(sys.argv) > 5 else None
    v, f = load_obj(surf_path)
    m = meshio.read(tet_path)
    pts = np.asarray(m.points, float)
    tets = np.concatenate([c.data for c in m.cells if c.type == "tetra"]).astype(int)
    diag = json.load(open(diag_path))
    errors = []

    a = pts[tets[:, 1]] - pts[tets[:, 0]]
    b = pts[tets[:, 2]] - pts[tets[:, 0]]
    c = pts[tets[:, 3]] - pts[tets[:, 0]]
    det = np.einsum("ij,ij->i", a, np.cross(b, c))
    if (det <= 0).any():
        errors.append(f"{int((det <= 0).sum())} tets with det <= 0")
    vol = det.sum() / 6
    if abs(vol - diag["tet_volume"]) > 1e-6 * abs(vol) + 1e-12:
        errors.append(f"tet volume {vol} != diagnostics {diag['tet_volume']}")
    if len(tets) != diag["tets"]:
        errors.append(f"{len(tets)} tets in file, diagnostics say {diag['tets']}")
    if len(tets) > 3 * layers * len(f):
        errors.append(f"{len(tets)} tets > 3 * {layers} * {len(f)} triangles")

    # the surface: repaired input keeps the vertices; compare as a set of positions
    if len(pts) < len(v) or not np.array_equal(pts[:len(v)], v):
        errors.append("the first surface points differ from the input vertices")
    faces = np.sort(np.concatenate([tets[:, [1, 2, 3]], tets[:, [0, 2, 3]],
                                    tets[:, [0, 1, 3]], tets[:, [0, 1, 2]]]), axis=1)
    uf, counts = np.unique(faces, axis=0, return_counts=True)
    boundary = {tuple(x) for x in uf[counts == 1]}
    missing = sum(1 for t in np.sort(f, axis=1) if tuple(t) not in boundary)
    if missing:
        errors.append(f"{missing} surface triangles are not boundary faces")

    # Monte Carlo fill / overlap
    rng = np.random.default_rng(1)
    lo, hi = v.min(axis=0), v.max(axis=0)
    cand = lo + (hi - lo) * rng.random((24000, 3))
    ins = winding(cand, v, f) if is_open(f) else inside(cand, v, f)
    q = cand[ins][:8000]
    cov = coverage(q, pts, tets)
    fill = float((cov >= 1).mean())
    over = float((cov >= 2).mean())
    if abs(fill - diag["fill"]) > TOL_PP:
        errors.append(f"fill: diagnostics {diag['fill']:.4f}, independent {fill:.4f}")
    if abs(over - diag["overlap"]) > TOL_PP:
        errors.append(f"overlap: diagnostics {diag['overlap']:.4f}, independent {over:.4f}")
    if volume is not None and abs(diag["surface_volume"] - volume) > 2e-3 * volume:
        errors.append(f"surface volume {diag['surface_volume']} != {volume}")
    print(f"{surf_path}: tets {len(tets)} fill {diag['fill']:.4f} (indep. {fill:.4f}) "
          f"overlap {diag['overlap']:.4f} (indep. {over:.4f}) samples {len(q)}")
    for e in errors:
        print("ERROR:", e)
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
