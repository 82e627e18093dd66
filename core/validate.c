/* shellmesh: shell validation: boundary faces by sorting, candidate face pairs by a uniform
 * grid over their bounding boxes, exact crossing tests (predicates.c). */
#include "validate.h"
#include "alloc.h"
#include "predicates.h"
#include <math.h>
#include <stdlib.h>
#include <string.h>

typedef struct sm__vface {
    uint32_t s[3];   /* sorted point ids (key) */
    uint32_t v[3];   /* oriented as seen from its tet (outward) */
    uint32_t tet;
} sm__vface;

static int sm__cmp_vface(const void *a, const void *b)
{
    const sm__vface *x = a, *y = b;
    for (int k = 0; k < 3; k++)
        if (x->s[k] != y->s[k])
            return x->s[k] < y->s[k] ? -1 : 1;
    return 0;
}

typedef struct sm__cellref {
    uint64_t cell;
    uint32_t face;
} sm__cellref;

static int sm__cmp_cellref(const void *a, const void *b)
{
    const sm__cellref *x = a, *y = b;
    if (x->cell != y->cell)
        return x->cell < y->cell ? -1 : 1;
    return (x->face > y->face) - (x->face < y->face);
}

static void sm__sort3u(uint32_t v[3])
{
    uint32_t t;
    if (v[0] > v[1]) { t = v[0]; v[0] = v[1]; v[1] = t; }
    if (v[1] > v[2]) { t = v[1]; v[1] = v[2]; v[2] = t; }
    if (v[0] > v[1]) { t = v[0]; v[0] = v[1]; v[1] = t; }
}

/* 2D orientation in the coordinate plane (i, j). */
static double sm__o2(const double *p, const double *q, const double *r, int i, int j)
{
    return (q[i] - p[i]) * (r[j] - p[j]) - (q[j] - p[j]) * (r[i] - p[i]);
}

/* Exactly coplanar triangles: do their interiors overlap? Projected onto the coordinate
 * plane where the normal is largest: a proper edge-edge crossing, or a vertex of one
 * strictly inside the other (a vertex shared by both counts only through the others). */
static int sm__coplanar_overlap(const double *a[3], const double *b[3])
{
    double u[3], w[3], n[3];
    int i = 0, j = 1;
    for (int k = 0; k < 3; k++) {
        u[k] = a[1][k] - a[0][k];
        w[k] = a[2][k] - a[0][k];
    }
    n[0] = fabs(u[1] * w[2] - u[2] * w[1]);
    n[1] = fabs(u[2] * w[0] - u[0] * w[2]);
    n[2] = fabs(u[0] * w[1] - u[1] * w[0]);
    if (n[0] >= n[1] && n[0] >= n[2]) { i = 1; j = 2; }
    else if (n[1] >= n[2]) { i = 2; j = 0; }
    for (int e = 0; e < 3; e++)
        for (int f2 = 0; f2 < 3; f2++) {
            const double *p = a[e], *q = a[(e + 1) % 3], *r = b[f2], *s = b[(f2 + 1) % 3];
            double d1 = sm__o2(p, q, r, i, j), d2 = sm__o2(p, q, s, i, j);
            double d3 = sm__o2(r, s, p, i, j), d4 = sm__o2(r, s, q, i, j);
            if (((d1 > 0 && d2 < 0) || (d1 < 0 && d2 > 0)) && ((d3 > 0 && d4 < 0) || (d3 < 0 && d4 > 0)))
                return 1;
        }
    for (int pass = 0; pass < 2; pass++) {
        const double **x = pass ? b : a, **y = pass ? a : b;
        double area = sm__o2(y[0], y[1], y[2], i, j);
        for (int k = 0; k < 3; k++) {
            double s0 = sm__o2(y[0], y[1], x[k], i, j), s1 = sm__o2(y[1], y[2], x[k], i, j),
                   s2 = sm__o2(y[2], y[0], x[k], i, j);
            if (area > 0 ? (s0 > 0 && s1 > 0 && s2 > 0) : (s0 < 0 && s1 < 0 && s2 < 0))
                return 1;
        }
    }
    return 0;
}

/* Do boundary faces A and B cross? Faces sharing an edge cross only when they fold onto
 * each other (coplanar, on the same side of the edge). */
static int sm__faces_cross(const sm_tetmesh *m, const uint32_t *A, const uint32_t *B)
{
    const double *a[3], *b[3];
    int shared = 0;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            shared += A[i] == B[j];
    for (int k = 0; k < 3; k++) {
        a[k] = m->p + 3 * (size_t)A[k];
        b[k] = m->p + 3 * (size_t)B[k];
    }
    if (shared >= 3)
        return 0;
    if (shared == 2) {
        uint32_t x = 0, y = 0, u = 0, w = 0;
        int nu = 0;
        for (int i = 0; i < 3; i++) {
            int in = A[i] == B[0] || A[i] == B[1] || A[i] == B[2];
            if (!in)
                x = A[i];
            else if (nu++ == 0)
                u = A[i];
            else
                w = A[i];
            if (!(B[i] == A[0] || B[i] == A[1] || B[i] == A[2]))
                y = B[i];
        }
        {
            const double *pu = m->p + 3 * (size_t)u, *pw = m->p + 3 * (size_t)w,
                         *px = m->p + 3 * (size_t)x, *py = m->p + 3 * (size_t)y;
            double e[3], cx[3], cy[3], ex[3], ey[3];
            if (sm_orient3d(pu, pw, px, py) != 0)
                return 0;
            for (int k = 0; k < 3; k++) {
                e[k] = pw[k] - pu[k];
                ex[k] = px[k] - pu[k];
                ey[k] = py[k] - pu[k];
            }
            cx[0] = e[1] * ex[2] - e[2] * ex[1];
            cx[1] = e[2] * ex[0] - e[0] * ex[2];
            cx[2] = e[0] * ex[1] - e[1] * ex[0];
            cy[0] = e[1] * ey[2] - e[2] * ey[1];
            cy[1] = e[2] * ey[0] - e[0] * ey[2];
            cy[2] = e[0] * ey[1] - e[1] * ey[0];
            return cx[0] * cy[0] + cx[1] * cy[1] + cx[2] * cy[2] > 0;
        }
    }
    for (int k = 0; k < 3; k++) {
        if (sm_segment_crosses_triangle(a[k], a[(k + 1) % 3], b[0], b[1], b[2]))
            return 1;
        if (sm_segment_crosses_triangle(b[k], b[(k + 1) % 3], a[0], a[1], a[2]))
            return 1;
    }
    if (sm_orient3d(a[0], a[1], a[2], b[0]) == 0 && sm_orient3d(a[0], a[1], a[2], b[1]) == 0 &&
        sm_orient3d(a[0], a[1], a[2], b[2]) == 0)
        return sm__coplanar_overlap(a, b);
    return 0;
}

/* Union-find root with path halving. */
static uint32_t sm__find(uint32_t *parent, uint32_t x)
{
    while (parent[x] != x) {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    return x;
}

typedef struct sm__edgeref {
    uint32_t a, b, face;
} sm__edgeref;

static int sm__cmp_edgeref(const void *x, const void *y)
{
    const sm__edgeref *p = x, *q = y;
    if (p->a != q->a)
        return p->a < q->a ? -1 : 1;
    if (p->b != q->b)
        return p->b < q->b ? -1 : 1;
    return 0;
}

/* Signed solid angle of triangle (a, b, c) seen from q (Van Oosterom and Strackee). */
static double sm__solid_angle(const double *q, const double *a, const double *b, const double *c)
{
    double x[3], y[3], z[3], lx, ly, lz, det, den;
    for (int k = 0; k < 3; k++) {
        x[k] = a[k] - q[k];
        y[k] = b[k] - q[k];
        z[k] = c[k] - q[k];
    }
    lx = sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
    ly = sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2]);
    lz = sqrt(z[0] * z[0] + z[1] * z[1] + z[2] * z[2]);
    det = x[0] * (y[1] * z[2] - y[2] * z[1]) - x[1] * (y[0] * z[2] - y[2] * z[0]) +
          x[2] * (y[0] * z[1] - y[1] * z[0]);
    den = lx * ly * lz + (x[0] * y[0] + x[1] * y[1] + x[2] * y[2]) * lz +
          (y[0] * z[0] + y[1] * z[1] + y[2] * z[2]) * lx +
          (z[0] * x[0] + z[1] * x[1] + z[2] * x[2]) * ly;
    return 2.0 * atan2(det, den);
}

/* Positive tets cover a point as often as the boundary winds around it. With boundary faces
 * that do not cross, the winding number just outside every face of one boundary component
 * is the same; it must be 0, or that component is wrapped inside the shell (e.g. an inner
 * surface turned inside out, covering the core twice). Checks one point per component. */
static sm_status sm__check_winding(const sm_tetmesh *m, const sm__vface *f, const uint32_t *bf,
                                   size_t nb, unsigned char *bad_point, sm_validate_result *res)
{
    uint32_t *parent = sm_malloc_array(nb, sizeof(uint32_t));
    sm__edgeref *e = sm_malloc_array(3 * nb, sizeof *e);
    unsigned char *done_comp = sm_calloc_array(nb, 1);
    sm_status st = SM_OK;
    if (!parent || !e || !done_comp) {
        st = SM_ENOMEM;
        goto out;
    }
    for (size_t i = 0; i < nb; i++) {
        parent[i] = (uint32_t)i;
        for (int k = 0; k < 3; k++) {
            uint32_t a = f[bf[i]].v[k], b = f[bf[i]].v[(k + 1) % 3];
            e[3 * i + (size_t)k].a = a < b ? a : b;
            e[3 * i + (size_t)k].b = a < b ? b : a;
            e[3 * i + (size_t)k].face = (uint32_t)i;
        }
    }
    qsort(e, 3 * nb, sizeof *e, sm__cmp_edgeref);
    for (size_t i = 1; i < 3 * nb; i++)
        if (e[i].a == e[i - 1].a && e[i].b == e[i - 1].b) {
            uint32_t x = sm__find(parent, e[i].face), y = sm__find(parent, e[i - 1].face);
            if (x != y)
                parent[x] = y;
        }
    for (size_t i = 0; i < nb; i++) {
        uint32_t root = sm__find(parent, (uint32_t)i);
        const sm__vface *x = &f[bf[i]];
        double c[3], n[3], u[3], w[3], q[3], len, size, wind = 0;
        if (done_comp[root])
            continue;
        done_comp[root] = 1;
        res->boundary_components++;
        /* a point just outside the face, off its centroid along the outward normal */
        for (int k = 0; k < 3; k++) {
            const double *p0 = m->p + 3 * (size_t)x->v[0], *p1 = m->p + 3 * (size_t)x->v[1],
                         *p2 = m->p + 3 * (size_t)x->v[2];
            c[k] = (p0[k] + p1[k] + p2[k]) / 3.0;
            u[k] = p1[k] - p0[k];
            w[k] = p2[k] - p0[k];
        }
        n[0] = u[1] * w[2] - u[2] * w[1];
        n[1] = u[2] * w[0] - u[0] * w[2];
        n[2] = u[0] * w[1] - u[1] * w[0];
        len = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
        size = sqrt(len);
        if (!(len > 0))
            continue;
        for (int k = 0; k < 3; k++)
            q[k] = c[k] + 1e-3 * size * n[k] / len;
        for (size_t j = 0; j < nb; j++) {
            const sm__vface *y = &f[bf[j]];
            wind += sm__solid_angle(q, m->p + 3 * (size_t)y->v[0], m->p + 3 * (size_t)y->v[1],
                                    m->p + 3 * (size_t)y->v[2]);
        }
        wind /= 4.0 * M_PI;
        if (fabs(wind) < 0.5)
            continue;
        res->wrapped_components++;
        if (bad_point)
            for (size_t j = 0; j < nb; j++)
                if (sm__find(parent, (uint32_t)j) == root)
                    for (int k = 0; k < 3; k++)
                        if (f[bf[j]].v[k] >= m->nsurf)
                            bad_point[f[bf[j]].v[k]] = 1;
    }
out:
    sm_free(parent);
    sm_free(e);
    sm_free(done_comp);
    return st;
}

typedef struct sm__tedge {
    uint32_t a, b;   /* a < b */
    uint32_t c, d;   /* the tet's two other points */
    double angle;    /* dihedral angle of the tet at this edge */
} sm__tedge;

typedef struct sm__wedge {
    double start, width;
} sm__wedge;

static int sm__cmp_wedge(const void *x, const void *y)
{
    double p = ((const sm__wedge *)x)->start, q = ((const sm__wedge *)y)->start;
    return (p > q) - (p < q);
}

/* The tets around edge (a, b) each fill an angular wedge in the plane across the edge; in a
 * mesh without folds the wedges are disjoint. Sorted by start angle, any overlap shows up
 * between neighbours (each wedge is narrower than pi). */
static int sm__edge_wedges_overlap(const sm_tetmesh *m, const sm__tedge *e, size_t k, double sum)
{
    const double tol = 1e-9;
    const double *pa = m->p + 3 * (size_t)e[0].a, *pb = m->p + 3 * (size_t)e[0].b;
    double ax[3], u[3], v[3], len, best = 0;
    sm__wedge w[64];
    int ok = 1;
    if (sum > 2 * M_PI * (1 + 1e-7))
        return 1;
    if (k > 64)
        return 0; /* a fan this large is not produced by prisms; angle sum checked above */
    for (int c = 0; c < 3; c++)
        ax[c] = pb[c] - pa[c];
    len = sqrt(ax[0] * ax[0] + ax[1] * ax[1] + ax[2] * ax[2]);
    if (!(len > 0))
        return 0;
    for (int c = 0; c < 3; c++)
        ax[c] /= len;
    /* u: the coordinate axis least aligned with the edge, made orthogonal */
    {
        int mi = 0;
        for (int c = 1; c < 3; c++)
            if (fabs(ax[c]) < fabs(ax[mi]))
                mi = c;
        u[0] = u[1] = u[2] = 0;
        u[mi] = 1;
        best = ax[mi];
        for (int c = 0; c < 3; c++)
            u[c] -= best * ax[c];
        len = sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
        for (int c = 0; c < 3; c++)
            u[c] /= len;
        v[0] = ax[1] * u[2] - ax[2] * u[1];
        v[1] = ax[2] * u[0] - ax[0] * u[2];
        v[2] = ax[0] * u[1] - ax[1] * u[0];
    }
    for (size_t i = 0; i < k; i++) {
        const double *pc = m->p + 3 * (size_t)e[i].c, *pd = m->p + 3 * (size_t)e[i].d;
        double tc = atan2((pc[0] - pa[0]) * v[0] + (pc[1] - pa[1]) * v[1] + (pc[2] - pa[2]) * v[2],
                          (pc[0] - pa[0]) * u[0] + (pc[1] - pa[1]) * u[1] + (pc[2] - pa[2]) * u[2]);
        double td = atan2((pd[0] - pa[0]) * v[0] + (pd[1] - pa[1]) * v[1] + (pd[2] - pa[2]) * v[2],
                          (pd[0] - pa[0]) * u[0] + (pd[1] - pa[1]) * u[1] + (pd[2] - pa[2]) * u[2]);
        double ccw = td - tc;
        while (ccw < 0)
            ccw += 2 * M_PI;
        while (ccw >= 2 * M_PI)
            ccw -= 2 * M_PI;
        if (ccw <= M_PI) {
            w[i].start = tc;
            w[i].width = ccw;
        } else {
            w[i].start = td;
            w[i].width = 2 * M_PI - ccw;
        }
    }
    qsort(w, k, sizeof w[0], sm__cmp_wedge);
    for (size_t i = 0; i < k && ok; i++) {
        double next = i + 1 < k ? w[i + 1].start : w[0].start + 2 * M_PI;
        if (w[i].start + w[i].width > next + tol)
            ok = 0;
    }
    return !ok;
}

static int sm__cmp_tedge(const void *x, const void *y)
{
    const sm__tedge *p = x, *q = y;
    if (p->a != q->a)
        return p->a < q->a ? -1 : 1;
    return (p->b > q->b) - (p->b < q->b);
}

/* Interior dihedral angle of tet (p0 p1 p2 p3) at edge (p0, p1). */
static double sm__dihedral(const double *p0, const double *p1, const double *p2, const double *p3)
{
    double e[3], u[3], w[3], n1[3], n2[3], l1, l2, c;
    for (int k = 0; k < 3; k++) {
        e[k] = p1[k] - p0[k];
        u[k] = p2[k] - p0[k];
        w[k] = p3[k] - p0[k];
    }
    n1[0] = e[1] * u[2] - e[2] * u[1]; n1[1] = e[2] * u[0] - e[0] * u[2]; n1[2] = e[0] * u[1] - e[1] * u[0];
    n2[0] = e[1] * w[2] - e[2] * w[1]; n2[1] = e[2] * w[0] - e[0] * w[2]; n2[2] = e[0] * w[1] - e[1] * w[0];
    l1 = sqrt(n1[0] * n1[0] + n1[1] * n1[1] + n1[2] * n1[2]);
    l2 = sqrt(n2[0] * n2[0] + n2[1] * n2[1] + n2[2] * n2[2]);
    if (!(l1 > 0 && l2 > 0))
        return 0;
    c = (n1[0] * n2[0] + n1[1] * n2[1] + n1[2] * n2[2]) / (l1 * l2);
    return acos(c < -1 ? -1 : c > 1 ? 1 : c);
}

/* Local injectivity: the tets around an edge may fill at most a full turn (2 pi), the tets
 * around a point at most a full sphere (4 pi). More means the mesh folds over itself there
 * even though no boundary faces cross (faces meeting at the edge or point itself). */
static sm_status sm__check_links(const sm_tetmesh *m, unsigned char *bad_point,
                                 sm_validate_result *res)
{
    static const int ed[6][4] = {{0, 1, 2, 3}, {0, 2, 3, 1}, {0, 3, 1, 2},
                                 {1, 2, 0, 3}, {1, 3, 2, 0}, {2, 3, 0, 1}};
    size_t ne = 6 * m->ntet;
    sm__tedge *e = sm_malloc_array(ne ? ne : 1, sizeof *e);
    double *solid = sm_calloc_array(m->np, sizeof(double));
    if (!e || !solid) {
        sm_free(e);
        sm_free(solid);
        return SM_ENOMEM;
    }
    for (size_t t = 0; t < m->ntet; t++) {
        const uint32_t *tv = m->tet + 4 * t;
        double dih[6];
        for (int k = 0; k < 6; k++) {
            uint32_t a = tv[ed[k][0]], b = tv[ed[k][1]];
            dih[k] = sm__dihedral(m->p + 3 * (size_t)a, m->p + 3 * (size_t)b,
                                  m->p + 3 * (size_t)tv[ed[k][2]], m->p + 3 * (size_t)tv[ed[k][3]]);
            e[6 * t + (size_t)k].a = a < b ? a : b;
            e[6 * t + (size_t)k].b = a < b ? b : a;
            e[6 * t + (size_t)k].c = tv[ed[k][2]];
            e[6 * t + (size_t)k].d = tv[ed[k][3]];
            e[6 * t + (size_t)k].angle = dih[k];
        }
        /* solid angle at each vertex = sum of its 3 dihedral angles - pi */
        for (int v = 0; v < 4; v++) {
            double sum = 0;
            for (int k = 0; k < 6; k++)
                if (ed[k][0] == v || ed[k][1] == v)
                    sum += dih[k];
            solid[tv[v]] += sum - M_PI;
        }
    }
    qsort(e, ne, sizeof *e, sm__cmp_tedge);
    for (size_t i = 0; i < ne;) {
        size_t j = i;
        double sum = 0;
        while (j < ne && e[j].a == e[i].a && e[j].b == e[i].b)
            sum += e[j++].angle;
        if (j - i >= 2 && sm__edge_wedges_overlap(m, e + i, j - i, sum)) {
            res->folded_edges++;
            if (bad_point) {
                if (e[i].a >= m->nsurf) bad_point[e[i].a] = 1;
                if (e[i].b >= m->nsurf) bad_point[e[i].b] = 1;
            }
        }
        i = j;
    }
    for (size_t v = 0; v < m->np; v++)
        if (solid[v] > 4 * M_PI * (1 + 1e-7)) {
            res->folded_points++;
            if (bad_point && v >= m->nsurf)
                bad_point[v] = 1;
        }
    sm_free(e);
    sm_free(solid);
    return SM_OK;
}

sm_status sm_validate_shell(const sm_tetmesh *m, unsigned char *bad_point,
                            sm_validate_result *res, size_t *pairs_out, size_t max_pairs)
{
    static const int fv[4][3] = {{1, 2, 3}, {0, 3, 2}, {0, 1, 3}, {0, 2, 1}};
    sm_status st = SM_OK;
    size_t nf = 4 * m->ntet, nb = 0, nref = 0, pairs = 0;
    sm__vface *f = NULL;
    uint32_t *bf = NULL; /* boundary face indices into f */
    sm__cellref *refs = NULL;
    double cell, extent = 0;
    size_t *gstart = NULL, ngroups = 0, found = 0;

    memset(res, 0, sizeof *res);
    f = sm_malloc_array(nf ? nf : 1, sizeof *f);
    if (!f)
        return SM_ENOMEM;
    for (size_t t = 0; t < m->ntet; t++) {
        const uint32_t *tv = m->tet + 4 * t;
        const double *q0 = m->p + 3 * (size_t)tv[0], *q1 = m->p + 3 * (size_t)tv[1],
                     *q2 = m->p + 3 * (size_t)tv[2], *q3 = m->p + 3 * (size_t)tv[3];
        int inv = sm_orient3d(q0, q1, q2, q3) <= 0;
        int flat = !inv && sm_tet_flat_or_inverted(q0, q1, q2, q3);
        res->inverted_tets += (size_t)inv;
        res->flat_tets += (size_t)flat;
        if (inv || flat) {
            if (bad_point)
                for (int k = 0; k < 4; k++)
                    if (tv[k] >= m->nsurf)
                        bad_point[tv[k]] = 1;
        }
        for (int k = 0; k < 4; k++) {
            sm__vface *x = &f[4 * t + (size_t)k];
            for (int c = 0; c < 3; c++)
                x->v[c] = x->s[c] = tv[fv[k][c]];
            sm__sort3u(x->s);
            x->tet = (uint32_t)t;
        }
    }
    qsort(f, nf, sizeof *f, sm__cmp_vface);
    bf = sm_malloc_array(nf ? nf : 1, sizeof *bf);
    if (!bf) {
        st = SM_ENOMEM;
        goto done;
    }
    for (size_t i = 0; i < nf;) {
        size_t j = i + 1;
        while (j < nf && sm__cmp_vface(&f[i], &f[j]) == 0)
            j++;
        if (j - i == 1)
            bf[nb++] = (uint32_t)i;
        else if (j - i > 2)
            res->nonmanifold_faces++;
        i = j;
    }
    res->boundary_faces = nb;
    if (nb < 2)
        goto done;
    /* grid cell: twice the mean bounding-box extent of a boundary face */
    for (size_t i = 0; i < nb; i++) {
        const sm__vface *x = &f[bf[i]];
        for (int k = 0; k < 3; k++) {
            double lo = 1e300, hi = -1e300;
            for (int c = 0; c < 3; c++) {
                double v = m->p[3 * (size_t)x->v[c] + (size_t)k];
                lo = fmin(lo, v);
                hi = fmax(hi, v);
            }
            extent += hi - lo;
        }
    }
    cell = 2.0 * extent / (3.0 * (double)nb);
    if (!(cell > 0))
        cell = 1.0;
    /* count, then fill cell references (capped to keep hostile inputs bounded) */
    for (int pass = 0; pass < 2; pass++) {
        nref = 0;
        for (size_t i = 0; i < nb; i++) {
            const sm__vface *x = &f[bf[i]];
            long long lo[3], hi[3];
            for (int k = 0; k < 3; k++) {
                double a = 1e300, b = -1e300;
                for (int c = 0; c < 3; c++) {
                    double v = m->p[3 * (size_t)x->v[c] + (size_t)k];
                    a = fmin(a, v);
                    b = fmax(b, v);
                }
                lo[k] = (long long)floor(a / cell);
                hi[k] = (long long)floor(b / cell);
                if (hi[k] - lo[k] > 64)
                    hi[k] = lo[k] + 64;
            }
            for (long long z = lo[2]; z <= hi[2]; z++)
                for (long long y = lo[1]; y <= hi[1]; y++)
                    for (long long xx = lo[0]; xx <= hi[0]; xx++) {
                        if (pass == 1) {
                            refs[nref].cell = ((uint64_t)(xx & 0x1fffff) << 42) |
                                              ((uint64_t)(y & 0x1fffff) << 21) |
                                              (uint64_t)(z & 0x1fffff);
                            refs[nref].face = (uint32_t)i;
                        }
                        nref++;
                    }
        }
        if (pass == 0) {
            refs = sm_malloc_array(nref ? nref : 1, sizeof *refs);
            if (!refs) {
                st = SM_ENOMEM;
                goto done;
            }
        }
    }
    qsort(refs, nref, sizeof *refs, sm__cmp_cellref);
    /* cell groups: starts of runs of equal cells */
    ngroups = 0;
    for (size_t i = 0; i < nref; i++)
        if (i == 0 || refs[i].cell != refs[i - 1].cell)
            ngroups++;
    gstart = sm_malloc_array(ngroups + 1, sizeof(size_t));
    if (!gstart) {
        st = SM_ENOMEM;
        goto done;
    }
    ngroups = 0;
    for (size_t i = 0; i < nref; i++)
        if (i == 0 || refs[i].cell != refs[i - 1].cell)
            gstart[ngroups++] = i;
    gstart[ngroups] = nref;
#pragma omp parallel for schedule(dynamic, 64) reduction(+ : pairs)
    for (size_t g = 0; g < ngroups; g++) {
        size_t i = gstart[g], j = gstart[g + 1];
        for (size_t a = i; a < j; a++)
            for (size_t b = a + 1; b < j; b++) {
                const sm__vface *A = &f[bf[refs[a].face]], *B = &f[bf[refs[b].face]];
                int surfA = A->v[0] < m->nsurf && A->v[1] < m->nsurf && A->v[2] < m->nsurf;
                int surfB = B->v[0] < m->nsurf && B->v[1] < m->nsurf && B->v[2] < m->nsurf;
                /* test each pair once: in the lowest cell both bounding boxes share */
                double la[3], lb[3];
                uint64_t c0;
                long long cc[3];
                size_t slot;
                /* two input faces: the input is taken as given (and coplanar neighbours
                 * there would all need the exact fallback) */
                if (surfA && surfB)
                    continue;
                for (int k = 0; k < 3; k++) {
                    la[k] = fmin(fmin(m->p[3 * (size_t)A->v[0] + (size_t)k], m->p[3 * (size_t)A->v[1] + (size_t)k]),
                                 m->p[3 * (size_t)A->v[2] + (size_t)k]);
                    lb[k] = fmin(fmin(m->p[3 * (size_t)B->v[0] + (size_t)k], m->p[3 * (size_t)B->v[1] + (size_t)k]),
                                 m->p[3 * (size_t)B->v[2] + (size_t)k]);
                    cc[k] = (long long)floor(fmax(la[k], lb[k]) / cell);
                }
                c0 = ((uint64_t)(cc[0] & 0x1fffff) << 42) | ((uint64_t)(cc[1] & 0x1fffff) << 21) |
                     (uint64_t)(cc[2] & 0x1fffff);
                if (c0 != refs[i].cell)
                    continue;
                if (!sm__faces_cross(m, A->v, B->v))
                    continue;
#pragma omp atomic capture
                slot = found++;
                if (slot == 0)
                    for (int k = 0; k < 3; k++)
                        res->first_crossing[k] = (m->p[3 * (size_t)A->v[0] + (size_t)k] +
                                                  m->p[3 * (size_t)B->v[0] + (size_t)k]) * 0.5;
                if (pairs_out && slot < max_pairs) {
                    pairs_out[2 * slot] = A->tet;
                    pairs_out[2 * slot + 1] = B->tet;
                }
                pairs++;
                if (bad_point)
                    for (int c = 0; c < 3; c++) {
                        /* benign race: every writer stores 1 */
                        if (A->v[c] >= m->nsurf) bad_point[A->v[c]] = 1;
                        if (B->v[c] >= m->nsurf) bad_point[B->v[c]] = 1;
                    }
            }
    }
    res->crossing_pairs = pairs;
    st = sm__check_winding(m, f, bf, nb, bad_point, res);
    if (st == SM_OK)
        st = sm__check_links(m, bad_point, res);
done:
    sm_free(f);
    sm_free(bf);
    sm_free(refs);
    sm_free(gstart);
    return st;
}
