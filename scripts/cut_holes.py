#!/usr/bin/env python3
"""Cuts holes into a closed OBJ mesh: removes the triangle fans (1-rings) around the vertices
of largest x, largest y and smallest z, and, with --rings 2, their neighbours' fans too.
Used to make tests/data/bunny_holes.obj (open input for --method potential).
usage: scripts/cut_holes.py IN.obj OUT.obj [--rings N]"""
import sys


def main():
    args = sys.argv[1:]
    rings = 1
    if "--rings" in args:
        i = args.index("--rings")
        rings = int(args[i + 1])
        del args[i:i + 2]
    src, dst = args
    verts, faces = [], []
    for line in open(src):
        w = line.split()
        if not w:
            continue
        if w[0] == "v":
            verts.append(tuple(float(x) for x in w[1:4]))
        elif w[0] == "f":
            faces.append(tuple(int(x.split("/")[0]) - 1 for x in w[1:4]))
    seeds = {max(range(len(verts)), key=lambda i: verts[i][0]),
             max(range(len(verts)), key=lambda i: verts[i][1]),
             min(range(len(verts)), key=lambda i: verts[i][2])}
    centre = set(seeds)
    for _ in range(rings - 1):
        centre |= {v for f in faces if centre & set(f) for v in f}
    kept = [f for f in faces if not centre & set(f)]
    used = sorted({v for f in kept for v in f})
    new = {v: i + 1 for i, v in enumerate(used)}
    with open(dst, "w") as out:
        out.write("# %s with %d triangles around %d vertices removed (scripts/cut_holes.py)\n"
                  % (src.split("/")[-1], len(faces) - len(kept), len(centre)))
        for v in used:
            out.write("v %.9g %.9g %.9g\n" % verts[v])
        for f in kept:
            out.write("f %d %d %d\n" % tuple(new[v] for v in f))


if __name__ == "__main__":
    main()
