#!/usr/bin/python3
"""Element quality of a tet mesh, measured independently of shellmesh (numpy, meshio).

usage: tet_quality.py MESH (.vtu .msh .node/.ele ... any format meshio reads; TetGen's
       .node with its .ele beside it)

Prints one JSON object: tets, the shares of tets whose smallest dihedral angle is below 1, 5
and 10 degrees, the median of that smallest angle, its minimum, and the share of tets that
are not positively oriented (det(p1-p0, p2-p0, p3-p0) <= 0, both orientations counted for
meshes, like TetGen's, whose convention differs: the sign is reported, not judged)."""
import json
import sys

import meshio
import numpy as np


def load(path):
    if path.endswith(".node"):
        base = path[:-5]
        with open(path) as f:
            rows = [l.split() for l in f if l.strip() and not l.startswith("#")]
        n = int(rows[0][0])
        pts = np.array([[float(x) for x in r[1:4]] for r in rows[1:1 + n]])
        first = int(rows[1][0])
        with open(base + ".ele") as f:
            rows = [l.split() for l in f if l.strip() and not l.startswith("#")]
        m = int(rows[0][0])
        tets = np.array([[int(x) - first for x in r[1:5]] for r in rows[1:1 + m]])
        return pts, tets
    m = meshio.read(path)
    return m.points, m.cells_dict["tetra"]


def min_dihedral(p, t):
    """Smallest of the 6 dihedral angles of every tet, degrees (0 for a flat one)."""
    q = p[t]                                      # (n, 4, 3)
    faces = [(1, 2, 3), (0, 3, 2), (0, 1, 3), (0, 2, 1)]
    n = []
    for a, b, c in faces:
        x = np.cross(q[:, b] - q[:, a], q[:, c] - q[:, a])
        n.append(x)
    n = np.stack(n, 1)                            # (n, 4, 3)
    ln = np.linalg.norm(n, axis=2)
    best = np.full(len(t), 180.0)
    flat = (ln <= 0).any(1)
    ln[ln <= 0] = 1
    for i in range(4):
        for j in range(i + 1, 4):
            cs = -(n[:, i] * n[:, j]).sum(1) / (ln[:, i] * ln[:, j])
            best = np.minimum(best, np.degrees(np.arccos(np.clip(cs, -1, 1))))
    best[flat] = 0
    return best


def main():
    p, t = load(sys.argv[1])
    md = min_dihedral(p, t)
    q = p[t]
    det = np.einsum("ij,ij->i", np.cross(q[:, 1] - q[:, 0], q[:, 2] - q[:, 0]), q[:, 3] - q[:, 0])
    out = {
        "tets": int(len(t)),
        "below_1_deg": float((md < 1).mean()) if len(t) else 0.0,
        "below_5_deg": float((md < 5).mean()) if len(t) else 0.0,
        "below_10_deg": float((md < 10).mean()) if len(t) else 0.0,
        "median_min_dihedral_deg": float(np.median(md)) if len(t) else 0.0,
        "min_dihedral_deg": float(md.min()) if len(t) else 0.0,
        "nonpositive_share": float((det <= 0).mean()) if len(t) else 0.0,
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
