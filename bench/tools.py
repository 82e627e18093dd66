#!/usr/bin/python3
"""shellmesh benchmark helpers for bench/run.sh: mesh conversion (OBJ -> STL/OFF), linear
midpoint subdivision, medians of raw result lines, and the Markdown tables.
Usage: tools.py subdivide IN.obj OUT.obj LEVELS | convert IN.obj OUT.{stl,off} |
       tetvol FILE.msh | report RAW.jsonl [OUT.md]"""
import json
import os
import statistics
import sys


def read_obj(path):
    verts, tris = [], []
    with open(path) as f:
        for line in f:
            s = line.split()
            if not s:
                continue
            if s[0] == 'v':
                verts.append(tuple(float(x) for x in s[1:4]))
            elif s[0] == 'f':
                idx = []
                for tok in s[1:]:
                    i = int(tok.split('/')[0])
                    idx.append(i - 1 if i > 0 else len(verts) + i)
                for k in range(1, len(idx) - 1):
                    tris.append((idx[0], idx[k], idx[k + 1]))
    return verts, tris


def write_obj(path, verts, tris):
    with open(path, 'w') as f:
        f.write('# shellmesh bench: %d vertices, %d triangles\n' % (len(verts), len(tris)))
        for v in verts:
            f.write('v %.17g %.17g %.17g\n' % v)
        for t in tris:
            f.write('f %d %d %d\n' % (t[0] + 1, t[1] + 1, t[2] + 1))


def volume(verts, tris):
    s = 0.0
    for a, b, c in tris:
        (ax, ay, az), (bx, by, bz), (cx, cy, cz) = verts[a], verts[b], verts[c]
        s += ax * (by * cz - bz * cy) - ay * (bx * cz - bz * cx) + az * (bx * cy - by * cx)
    return s / 6.0


def subdivide(verts, tris):
    """One level of linear midpoint subdivision: each triangle into 4, edge midpoints shared
    between the two triangles of an edge, so the mesh stays closed and keeps its shape."""
    verts = list(verts)
    mid = {}

    def m(i, j):
        key = (i, j) if i < j else (j, i)
        if key not in mid:
            p, q = verts[i], verts[j]
            mid[key] = len(verts)
            verts.append(((p[0] + q[0]) / 2, (p[1] + q[1]) / 2, (p[2] + q[2]) / 2))
        return mid[key]

    out = []
    for a, b, c in tris:
        ab, bc, ca = m(a, b), m(b, c), m(c, a)
        out += [(a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca)]
    return verts, out


def cmd_subdivide(src, dst, levels):
    verts, tris = read_obj(src)
    v0 = volume(verts, tris)
    for _ in range(int(levels)):
        verts, tris = subdivide(verts, tris)
    v1 = volume(verts, tris)
    if abs(v1 - v0) > 1e-9 * max(1.0, abs(v0)):
        sys.exit('subdivide: volume changed %.12g -> %.12g' % (v0, v1))
    write_obj(dst, verts, tris)
    print('%d %d %.6f' % (len(verts), len(tris), v1))


def cmd_convert(src, dst):
    verts, tris = read_obj(src)
    with open(dst, 'w') as f:
        if dst.endswith('.stl'):
            f.write('solid s\n')
            for t in tris:
                f.write('facet normal 0 0 0\n outer loop\n')
                for i in t:
                    f.write('  vertex %.17g %.17g %.17g\n' % verts[i])
                f.write(' endloop\nendfacet\n')
            f.write('endsolid s\n')
        elif dst.endswith('.off'):
            f.write('OFF\n%d %d 0\n' % (len(verts), len(tris)))
            for v in verts:
                f.write('%.17g %.17g %.17g\n' % v)
            for t in tris:
                f.write('3 %d %d %d\n' % t)
        else:
            sys.exit('convert: unknown output type ' + dst)


def cmd_tetvol(path):
    """Tets, total signed volume and non-positive tets of a Gmsh file (read by meshio)."""
    import meshio
    import numpy as np
    m = meshio.read(path)
    cells = [c.data for c in m.cells if c.type == 'tetra']
    if not cells:
        print(json.dumps({'tets': 0, 'volume': 0.0, 'inverted': 0}))
        return
    t = np.concatenate(cells)
    p = m.points
    a, b, c, d = (p[t[:, i]] for i in range(4))
    v = np.einsum('ij,ij->i', np.cross(b - a, c - a), d - a) / 6.0
    print(json.dumps({'tets': int(len(t)), 'volume': float(v.sum()),
                      'inverted': int((v <= 0).sum())}))


# ---------------------------------------------------------------- report

STAGE_ORDER = ['read', 'repair', 'sdf', 'extrude', 'shell', 'weld', 'validate',
               'diagnostics', 'write']


def med(xs):
    xs = [x for x in xs if x is not None]
    return statistics.median(xs) if xs else None


def fmt(x, nd=3):
    if x is None:
        return '-'
    if isinstance(x, int):
        return '{:,}'.format(x)
    if x >= 100:
        return '%.0f' % x
    return ('%.' + str(nd) + 'f') % x


def ratio(a, b):
    if a is None or b is None or b <= 0:
        return '-'
    return '%.2f' % (a / b)


def table(header, rows, align=None):
    out = ['| ' + ' | '.join(header) + ' |']
    align = align or ['l'] + ['r'] * (len(header) - 1)
    out.append('|' + '|'.join(':--' if a == 'l' else '--:' for a in align) + '|')
    for r in rows:
        out.append('| ' + ' | '.join(str(c) for c in r) + ' |')
    return '\n'.join(out)


def group(recs, kind):
    """Groups raw lines of one kind by their key, keeping the insertion order."""
    g = {}
    for r in recs:
        if r.get('kind') == kind:
            g.setdefault(tuple(r['key']), []).append(r)
    return g


def failure(runs):
    """Why no run of a case succeeded: a timeout or the exit status."""
    bad = next((r for r in runs if r.get('rc') != 0), {})
    if bad.get('rc') == 124:
        return 'stopped after %s s' % bad.get('limit', '?')
    if bad.get('rc') == -1:
        return 'not run (stopped at a lower N)'
    return 'failed (exit %s)' % bad.get('rc', '?')


def ours_summary(runs):
    """Median per stage over the successful runs of one (method, mesh, N)."""
    ok = [r for r in runs if r.get('rc') == 0]
    if not ok:
        return None
    stages = {}
    for r in ok:
        for k, v in r['seconds'].items():
            stages.setdefault(k, []).append(v)
    return {'runs': len(ok), 'stages': {k: med(v) for k, v in stages.items()},
            'wall': med([r['wall'] for r in ok]), 'rss': max(r['rss_kb'] for r in ok) / 1024.0,
            'cpu': med([r.get('cpu') for r in ok]),
            'tets': ok[0].get('tets'), 'fill': ok[0].get('fill'),
            'overlap': ok[0].get('overlap'), 'vertices': ok[0].get('vertices'),
            'triangles': ok[0].get('triangles'), 'mean_extrusion': ok[0].get('mean_extrusion'),
            'crossings': ok[0].get('crossings'),
            'extra': ok[0].get('extra', {})}


def stage_columns(summaries):
    seen = []
    for s in summaries:
        if s:
            for k in s['stages']:
                if k != 'total' and k not in seen:
                    seen.append(k)
    known = [k for k in STAGE_ORDER if k in seen]
    return known + [k for k in seen if k not in known]


def peer_method(meta, summ):
    """The method compared whole-process with the peers (run.sh's PEER, else sdf)."""
    m = meta.get('peer_method')
    if m and any(k[0] == m for k in summ):
        return m
    return 'sdf' if any(k[0] == 'sdf' for k in summ) else (next(iter(summ))[0] if summ
                                                           else None)


def key_ratios(recs, summ, meta):
    """The headline numbers of the run, computed from the same records as the tables."""
    out = ['## Key ratios (ours / peer; below 1 means we are faster)\n']
    ref = meta.get('ref_n', 128)
    method = peer_method(meta, summ)
    tg = group(recs, 'tetgen')
    gm = group(recs, 'gmsh')
    r_tg, r_gm, c_tg, c_gm = [], [], [], []
    for (mesh,), runs in tg.items():
        o = summ.get((method, mesh, ref))
        ok = [r for r in runs if r.get('rc') == 0]
        gok = [r for r in gm.get((mesh,), []) if r.get('rc') == 0]
        tw, tc = med([r['wall'] for r in ok]), med([r.get('cpu') for r in ok])
        gw, gc = med([r['wall'] for r in gok]), med([r.get('cpu') for r in gok])
        if o and tw:
            ow = o['wall'] - (o['stages'].get('diagnostics') or 0.0)
            r_tg.append((mesh, ow / tw))
            if tc and o.get('cpu'):
                c_tg.append(o['cpu'] / tc)
            if gw:
                r_gm.append((mesh, ow / gw))
            if gc and o.get('cpu'):
                c_gm.append(o['cpu'] / gc)
    if r_tg:
        out.append('- Whole process at N = %s, wall time without our diagnostics stage: ours / '
                   'TetGen `-pYq` %s (median %.2f; cpu ratio median %.2f); ours / Gmsh '
                   'one-layer extrusion %s (median %.2f; cpu ratio median %.2f).'
                   % (ref, ', '.join('%s %.2f' % x for x in r_tg),
                      statistics.median(x[1] for x in r_tg),
                      statistics.median(c_tg) if c_tg else float('nan'),
                      ', '.join('%s %.2f' % x for x in r_gm),
                      statistics.median(x[1] for x in r_gm) if r_gm else float('nan'),
                      statistics.median(c_gm) if c_gm else float('nan')))
    vdb = group(recs, 'vdb')
    osdf = group(recs, 'ours_sdf')
    for n in sorted({k[1] for k in osdf}):
        rs = []
        for (mesh, nn), runs in osdf.items():
            d = next(iter(vdb.get((mesh, nn, 'dense'), [])), None)
            if nn == n and d and runs[0]['seconds']:
                oc, dc = runs[0].get('cpu_seconds'), d.get('cpu_seconds')
                rs.append((mesh, runs[0]['seconds'] / d['seconds'],
                           runs[0]['nodes'] / runs[0]['seconds'] / 1e6,
                           d['voxels'] / d['seconds'] / 1e6,
                           oc / dc if oc and dc else None))
        if rs:
            cr = [x[4] for x in rs if x[4] is not None]
            out.append('- Distance field at N = %d, ours / OpenVDB dense (wall): %s (median '
                       '%.2f; cpu ratio median %s); rates %.1f-%.1f M nodes/s ours, %.1f-%.1f '
                       'M voxels/s OpenVDB.'
                       % (n, ', '.join('%s %.2f' % (x[0], x[1]) for x in rs),
                          statistics.median(x[1] for x in rs),
                          '%.2f' % statistics.median(cr) if cr else '-', min(x[2] for x in rs),
                          max(x[2] for x in rs), min(x[3] for x in rs), max(x[3] for x in rs)))
    b = osdf.get(('bunny', 256))
    if b:
        stc = b[0].get('stage_cpu')
        out.append('- Bunny at N = 256: our field %.2f s wall (%s s cpu) for %s nodes = %.1f M '
                   'nodes/s, %.1f M/s counted as 256^3 nodes (issue 8 target: 10 M/s of '
                   '256^3, about 1.7 s on 2 threads)%s; peak memory %.0f MB (%s).'
                   % (b[0]['seconds'], fmt(b[0].get('cpu_seconds')),
                      '{:,}'.format(b[0]['nodes']),
                      b[0]['nodes'] / b[0]['seconds'] / 1e6, 256 ** 3 / b[0]['seconds'] / 1e6,
                      '; cpu per stage: band %.2f, sweeps %.2f, refinement %.2f, sign %.2f s'
                      % tuple(stc) if stc and len(stc) == 4 else '',
                      b[0].get('rss_mb') or 0,
                      meta.get('ours_sdf_source', '?').split(';')[0].split(' (')[0]))
    nmax = max((k[2] for k in summ), default=None)
    mem = [(k[0], k[1], sm['rss']) for k, sm in summ.items() if sm and k[2] == nmax]
    for m in sorted({x[0] for x in mem}):
        mm = max((x for x in mem if x[0] == m), key=lambda x: x[2])
        nodes = next(iter(osdf.get((mm[1], nmax), [])), {}).get('nodes')
        field = m != 'potential'   # rays on the surface, no grid
        out.append('- Peak memory at N = %s, method %s: at most %.0f MB (%s)%s.'
                   % (nmax, m, mm[2], mm[1], '; its float32 field alone is %.0f MB (%s nodes '
                      'x 4 bytes)' % (nodes * 4 / 1048576.0, '{:,}'.format(nodes))
                      if nodes and field else '; no distance field (rays)' if not field
                      else ''))
    by = {}
    for (m, mesh, n), sm in summ.items():
        if sm and m == method:
            for k, v in sm['stages'].items():
                if k != 'total':
                    by[k] = by.get(k, 0.0) + v
    tot = sum(by.values())
    if tot > 0:
        top = sorted(by.items(), key=lambda kv: -kv[1])[:3]
        out.append('- Where our time goes (method %s, all meshes and N): %s.'
                   % (method, ', '.join('%s %.0f %%' % (k, 100 * v / tot) for k, v in top)))
    sc = group(recs, 'scale')
    s1 = ours_summary(sc.get(('bunny', ref, 'default'), []))
    s16 = ours_summary(sc.get(('bunny-x16', ref, 'default'), []))
    if s1 and s16:
        out.append('- Scaling at N = %s, bunny x16 / bunny: %.1fx the triangles, total %.1fx, '
                   'shell stage %.1fx, field %.1fx.'
                   % (ref, s16['triangles'] / s1['triangles'],
                      s16['stages']['total'] / s1['stages']['total'],
                      s16['stages'].get('shell', 0) / max(s1['stages'].get('shell', 0), 1e-9),
                      s16['stages'].get('sdf', 0) / max(s1['stages'].get('sdf', 0), 1e-9)))
    elif s1 and sc.get(('bunny-x16', ref, 'default')):
        out.append('- Scaling at N = %s: the bunny x16 (%s) did not finish the default '
                   'pipeline in time; see section 3.'
                   % (ref, failure(sc[('bunny-x16', ref, 'default')])))
    rays = [r for r in recs if r.get('kind') == 'rays']
    if rays:
        best = max(rays, key=lambda r: r['mrays_s'])
        out.append('- Embree: %.1f M rays/s at best (%s, %d thread%s, %s) = %.0f potential-'
                   'field evaluations/s of 642 rays.'
                   % (best['mrays_s'], best['mode'], best['threads'],
                      '' if best['threads'] == 1 else 's', best.get('mesh', '?'),
                      best['mrays_s'] * 1e6 / best['dirs']))
    out.append('')
    return out


def cmd_report(raw, out_path=None):
    recs = [json.loads(line) for line in open(raw) if line.strip()]
    meta = next((r for r in recs if r.get('kind') == 'meta'), {})
    md = []
    md.append('# Benchmarks\n')
    md.append('Generated by `%s` on %s.\n' % (meta.get('command', 'make bench'),
                                               meta.get('date', '?')))
    md.append('Machine: %s.\n' % meta.get('machine', '?'))
    md.append('Build: %s; shellmesh %s. Times are wall-clock seconds, medians of the runs '
              'shown; peak memory is the maximum resident set size of the process '
              '(`/usr/bin/time -f %%M`), in MB. %s\n' % (meta.get('build', '?'),
                                                          meta.get('commit', '?'),
                                                          meta.get('note', '')))

    ours = group(recs, 'ours')
    summ = {k: ours_summary(v) for k, v in ours.items()}
    cols = stage_columns(summ.values())
    header_end = len(md)

    # 1. per stage and method
    md.append('## 1. shellmesh per stage\n')
    md.append('Stage times from the CLI\'s diagnostics JSON (`seconds`), `total` is the '
              'pipeline\'s own total, `wall` the whole process (read, pipeline, write, exit).\n')
    rows = []
    for (method, mesh, n), s in summ.items():
        if s is None:
            rows.append([method, mesh, n, failure(ours[(method, mesh, n)])] +
                        [''] * (len(cols) + 5))
            continue
        st = s['stages']
        rows.append([method, mesh, n, s['runs']] + [fmt(st.get(c)) for c in cols] +
                    [fmt(st.get('total')), fmt(s['wall']), fmt(s['rss'], 1),
                     fmt(s['tets']), fmt(100 * s['fill'], 1) if s['fill'] is not None else '-'])
    md.append(table(['method', 'mesh', 'N', 'runs'] + cols +
                    ['total', 'wall', 'peak MB', 'tets', 'fill %'], rows,
                    ['l', 'l'] + ['r'] * (len(cols) + 7)))
    md.append('')

    # where the time goes
    md.append('\nShare of the pipeline total per stage, summed over all meshes and '
              'resolutions of a method:\n')
    rows = []
    by_method = {}
    for (method, mesh, n), s in summ.items():
        if s:
            by_method.setdefault(method, []).append(s)
    for method, ss in by_method.items():
        tot = sum(s['stages'].get('total', 0.0) for s in ss)
        rows.append([method] + ['%.0f %%' % (100 * sum(s['stages'].get(c, 0.0) for s in ss) /
                                              tot) if tot > 0 else '-' for c in cols])
    md.append(table(['method'] + cols, rows))
    md.append('')

    # method-specific counters (rays, steps, ...) if the diagnostics have any
    extra_rows = []
    for (method, mesh, n), s in summ.items():
        if s and s['extra']:
            ex = s['extra']
            extra_rows.append([method, mesh, n, ', '.join('%s %s' % (k, fmt(v) if
                               isinstance(v, (int, float)) else v) for k, v in ex.items())])
    if extra_rows:
        md.append('\nMethod counters from the diagnostics (rays per second = rays / the '
                  'method\'s extrusion stage time):\n')
        md.append(table(['method', 'mesh', 'N', 'counters'], extra_rows, ['l', 'l', 'r', 'l']))
        md.append('')

    # 2. peers
    sdf_method = peer_method(meta, summ)
    md.append('\n## 2. Peers in the same run\n')
    tg = group(recs, 'tetgen')
    gm = group(recs, 'gmsh')
    ref = meta.get('ref_n', 128)
    md.append('### Whole process: shellmesh (method %s, N = %s) vs TetGen and Gmsh\n'
              % (sdf_method, ref))
    md.append('TetGen `-pYq` meshes the whole solid (quality tets, surface kept); Gmsh '
              'extrudes the surface along its normals, one layer, inward, split into 3 tets '
              'per prism, by a `.geo` script `Extrude { Surface{1}; Layers{1, -h}; }` '
              '(gmsh 4.8.4\'s boundary-layer extrusion of a discrete surface; h = our '
              'mean extrusion length at the same N on that mesh). Gmsh checks nothing: its '
              'vol % is the summed tet volume over the solid\'s volume, overlaps counted '
              'twice. All three are timed as whole processes (read, mesh, write). '
              '`wall -diag` is our wall time minus our diagnostics stage (the sampled fill '
              'and quality report, which the peers do not compute); the wall ratios use it. '
              '`cpu` is user + system seconds of the process (ours on 2 threads, the peers '
              'on 1), less distorted than wall time when other jobs share the cores; our '
              'cpu includes the diagnostics, so the cpu ratios are upper bounds. '
              'Ratios are ours / peer (below 1: we are faster).\n')
    rows_t, rows_g = [], []
    for (mesh,), runs in tg.items():
        s = summ.get((sdf_method, mesh, ref))
        ok = [r for r in runs if r.get('rc') == 0]
        gok = [r for r in gm.get((mesh,), []) if r.get('rc') == 0]
        g = gok[0] if gok else None
        tw, tc = med([r['wall'] for r in ok]), med([r.get('cpu') for r in ok])
        gw, gc = med([r['wall'] for r in gok]), med([r.get('cpu') for r in gok])
        ow = s['wall'] if s else None
        ow_nd = ow - (s['stages'].get('diagnostics') or 0.0) if s else None
        oc = s['cpu'] if s else None
        ours_cols = [fmt(ow), fmt(ow_nd), fmt(oc), fmt(s['tets']) if s else '-',
                     fmt(s['rss'], 1) if s else '-']
        rows_t.append([mesh] + ours_cols +
                      [fmt(tw), fmt(tc), fmt(ok[0].get('tets')) if ok else '-',
                       fmt(max(r['rss_kb'] for r in ok) / 1024.0, 1) if ok else '-',
                       ratio(ow_nd, tw), ratio(oc, tc)])
        rows_g.append([mesh] + ours_cols +
                      [fmt(gw), fmt(gc), fmt(g.get('tets')) if g else '-',
                       fmt(max(r['rss_kb'] for r in gok) / 1024.0, 1) if gok else '-',
                       fmt(100 * g['volume'] / g['solid_volume'], 1) if g and
                       g.get('volume') is not None else '-',
                       fmt(g.get('inverted')) if g else '-', ratio(ow_nd, gw), ratio(oc, gc)])
    ours_head = ['mesh', 'ours wall', 'ours wall -diag', 'ours cpu', 'ours tets', 'ours MB']
    md.append(table(ours_head + ['TetGen wall', 'TetGen cpu', 'TetGen tets', 'TetGen MB',
                                 'ours/TetGen wall', 'ours/TetGen cpu'], rows_t))
    md.append('')
    md.append(table(ours_head + ['Gmsh wall', 'Gmsh cpu', 'Gmsh tets', 'Gmsh MB', 'Gmsh vol %',
                                 'Gmsh inverted', 'ours/Gmsh wall', 'ours/Gmsh cpu'], rows_g))
    md.append('')

    # distance field vs OpenVDB
    vdb = group(recs, 'vdb')
    osdf = group(recs, 'ours_sdf')
    md.append('\n### Distance field: ours vs OpenVDB mesh-to-volume\n')
    md.append('OpenVDB %s `tools::meshToSignedDistanceField` (float grid, 2 TBB threads) at '
              'our voxel size (h = longest bbox side / (N - 6), our padded grid), timing only '
              'the conversion, median of the runs: **dense** = the whole interior '
              '(interior band = FLT_MAX) plus 3 voxels outside (our padding): everything an '
              'inward shell needs, but not the far exterior corners of our box, so it has '
              'fewer voxels than our grid has nodes; **narrow** = OpenVDB\'s usual 3-voxel '
              'band on both sides. Rates are grid nodes (ours: all nx ny nz nodes of the box; '
              'VDB: its active voxels) per second of wall time; cpu = CPU seconds of all '
              'threads. Max error: in cells, at 1000 random active voxels against brute force '
              '(closest point over all triangles). Our SDF: %s.\n'
              % (meta.get('openvdb', '?'), meta.get('ours_sdf_source', '?')))
    rows = []
    for (mesh, n), runs in osdf.items():
        o = runs[0]
        d = next(iter(vdb.get((mesh, n, 'dense'), [])), None)
        nb = next(iter(vdb.get((mesh, n, 'narrow'), [])), None)
        rows.append([mesh, n, fmt(o['nodes']), fmt(o['seconds']), fmt(o.get('cpu_seconds')),
                     fmt(o['nodes'] / o['seconds'] / 1e6, 1) if o['seconds'] else '-',
                     fmt(o.get('rss_mb'), 1),
                     fmt(d['voxels']) if d else '-', fmt(d['seconds']) if d else '-',
                     fmt(d.get('cpu_seconds')) if d else '-',
                     fmt(d['voxels'] / d['seconds'] / 1e6, 1) if d else '-',
                     fmt(d['rss_kb'] / 1024.0, 1) if d else '-',
                     fmt(d.get('maxerr_cells')) if d else '-',
                     ratio(o['seconds'], d['seconds'] if d else None),
                     ratio(o.get('cpu_seconds'), d.get('cpu_seconds') if d else None),
                     fmt(nb['voxels']) if nb else '-', fmt(nb['seconds']) if nb else '-',
                     ratio(o['seconds'], nb['seconds'] if nb else None)])
    md.append(table(['mesh', 'N', 'our nodes', 'ours s', 'ours cpu', 'ours M/s', 'ours MB',
                     'VDB dense voxels', 'VDB dense s', 'VDB cpu', 'VDB M/s', 'VDB MB',
                     'VDB max err', 'ours/VDB dense', 'cpu ratio', 'VDB narrow voxels',
                     'VDB narrow s', 'ours/VDB narrow'], rows, ['l'] + ['r'] * 17))
    md.append('')
    md.append('\nPeak memory of the VDB process includes about 40 MB of OpenVDB/TBB/Boost '
              'libraries and the mesh; `grid_mb` in the raw results is the grid alone.\n')
    srows = [[mesh, n, fmt(runs[0]['seconds']), fmt(runs[0].get('cpu_seconds'))] +
             [fmt(x) for x in runs[0]['stage_cpu']] for (mesh, n), runs in osdf.items()
             if runs[0].get('stage_cpu') and len(runs[0]['stage_cpu']) == 4]
    if srows:
        md.append('Where our field\'s time goes (bench_sdf, CPU seconds of all threads per '
                  'stage: exact distances in the band, the axis sweeps of closest-triangle ids, '
                  'the refinement to a fixpoint, the sign by ray parity):\n')
        md.append(table(['mesh', 'N', 'wall s', 'cpu s', 'band', 'sweeps', 'refinement',
                         'sign'], srows, ['l'] + ['r'] * 7))
        md.append('')

    # 3. scaling
    sc = group(recs, 'scale')
    if sc:
        md.append('\n## 3. Scaling with triangles and resolution (bunny, method %s)\n'
                  % meta.get('scale_method', sdf_method))
        md.append('The bunny and its linear midpoint subdivisions (each level splits every '
                  'triangle in 4; the surface and its volume are unchanged). '
                  '`extrude us/(V N)` is the extrusion stage time per vertex per grid cell '
                  'along the longest side, in microseconds: constant if the line-stepping '
                  'after the field is O(V N). Variant `no-repair` is one run with '
                  '`--no-repair` (no overlap repair: the raw extrusion is validated once), '
                  'which separates the repair loop from the rest of the `shell` stage; '
                  '`crossings` = crossing face pairs found in the raw extrusion. OpenVDB '
                  'dense at the same N for the field.\n')
        ssum = {k: ours_summary(v) for k, v in sc.items()}
        scols = stage_columns(ssum.values())
        rows = []
        for (mesh, n, var), s in ssum.items():
            if s is None:
                rows.append([mesh, '', '', n, var, failure(sc[(mesh, n, var)])] +
                            [''] * (len(scols) + 6))
                continue
            st = s['stages']
            d = next(iter(vdb.get((mesh, n, 'dense'), [])), None)
            ex = st.get('extrude')
            rows.append([mesh, fmt(s['vertices']), fmt(s['triangles']), n, var, s['runs']] +
                        [fmt(st.get(c)) for c in scols] +
                        [fmt(st.get('total')), fmt(s['rss'], 1), fmt(s['crossings']),
                         '%.3f' % (1e6 * ex / (s['vertices'] * n)) if ex and s['vertices']
                         else '-',
                         fmt(d['seconds']) if d and var == 'default' else '',
                         ratio(st.get('sdf'), d['seconds']) if d and var == 'default'
                         else ''])
        md.append(table(['mesh', 'V', 'T', 'N', 'variant', 'runs'] + scols +
                        ['total', 'peak MB', 'crossings', 'extrude us/(V N)', 'VDB dense s',
                         'sdf/VDB'], rows, ['l', 'r', 'r', 'r', 'l'] + ['r'] * (len(scols) + 7)))
        md.append('')
        tgs = group(recs, 'tetgen_scale')
        if tgs:
            rows = []
            for (mesh,), runs in tgs.items():
                ok = [r for r in runs if r.get('rc') == 0]
                rows.append([mesh, fmt(med([r['wall'] for r in ok])) if ok else 'failed',
                             fmt(ok[0].get('tets')) if ok else '-',
                             fmt(max(r['rss_kb'] for r in ok) / 1024.0, 1) if ok else '-'])
            md.append('\nTetGen `-pYq` on the same surfaces:\n')
            md.append(table(['mesh', 'TetGen s', 'tets', 'peak MB'], rows))
            md.append('')

    # 4. rays
    rays = [r for r in recs if r.get('kind') == 'rays']
    if rays:
        md.append('\n## 4. The ray side: Embree throughput for the potential method\n')
        md.append('`bench_rays`: the mesh in an Embree scene (robust flag), rays from up to '
                  '%s points just inside the surface (vertices moved inward by 0.5 %% of the '
                  'bbox diagonal, where traces start) in the %s directions of an icosphere (k = 3, the '
                  'potential method\'s 642 rays per evaluation), first hit only. '
                  'Single rays (`rtcIntersect1`), packets (`rtcIntersect4/8/16`, the rays of '
                  'one point share its origin) and streams (`rtcIntersect1M`, all rays of one '
                  'point). M rays/s; evaluations/s = rays/s / %s.\n'
                  % (rays[0].get('points', '?'), rays[0].get('dirs', '?'),
                     rays[0].get('dirs', '?')))
        rows = [[r.get('mesh', '?'), fmt(r['triangles']), fmt(r['points']), r['mode'],
                 r['threads'], fmt(r['rays']), fmt(r['seconds']), fmt(r['mrays_s'], 2),
                 fmt(r['mrays_s'] * 1e6 / r['dirs'], 0), fmt(r['misses'])] for r in rays]
        md.append(table(['mesh', 'triangles', 'points', 'mode', 'threads', 'rays', 'seconds',
                         'M rays/s', 'evaluations/s', 'misses'], rows,
                        ['l', 'r', 'r', 'l'] + ['r'] * 6))
        md.append('')

    notes = [r for r in recs if r.get('kind') == 'note']
    if notes:
        md.append('\n## Notes from this run\n')
        for r in notes:
            md.append('- ' + r['text'])
        md.append('')

    md[header_end:header_end] = key_ratios(recs, summ, meta)
    # the hand-written reading of the numbers (profiles, before/after), kept with the bench
    an = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'analysis.md')
    if os.path.exists(an):
        md.append('\n' + open(an).read().rstrip('\n'))
    text = '\n'.join(md) + '\n'
    sys.stdout.write(text)
    if out_path:
        with open(out_path, 'w') as f:
            f.write(text)


def main():
    a = sys.argv[1:]
    if len(a) == 4 and a[0] == 'subdivide':
        cmd_subdivide(a[1], a[2], a[3])
    elif len(a) == 3 and a[0] == 'convert':
        cmd_convert(a[1], a[2])
    elif len(a) == 2 and a[0] == 'tetvol':
        cmd_tetvol(a[1])
    elif len(a) in (2, 3) and a[0] == 'report':
        cmd_report(a[1], a[2] if len(a) == 3 else None)
    else:
        sys.exit(__doc__)


if __name__ == '__main__':
    main()
