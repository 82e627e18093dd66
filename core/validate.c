/* shellmesh: shell validation: boundary faces by sorting, candidate face pairs by a uniform
 * grid over their bounding boxes, exact crossing tests (predicates.c). */
#include "validate.h"
#include "uf.h"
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

/* Do faces a and b, which share no point, meet at all (closed: touching at an edge or a
 * corner counts)? Boundary faces without a common point may not touch: a contact through
 * an edge or a corner of one of them is a piercing that the open tests miss (it happens
 * exactly on symmetric input, e.g. mirrored sheets, where crossings fall on edges). Two
 * faces in different planes meet iff an edge of one meets the other. */
static int sm__faces_touch(const double *a[3], const double *b[3])
{
    for (int pass = 0; pass < 2; pass++) {
        const double **x = pass ? b : a, **y = pass ? a : b;
        int pos = 0, neg = 0;
        for (int k = 0; k < 3; k++) {
            int sg = sm_orient3d(x[0], x[1], x[2], y[k]);
            pos += sg > 0;
            neg += sg < 0;
        }
        if (pos == 3 || neg == 3)
            return 0; /* y strictly on one side of x's plane */
        if (pos == 0 && neg == 0)
            return pass == 0 ? sm__coplanar_overlap(a, b) : 0;
    }
    for (int k = 0; k < 3; k++)
        if (sm_segment_meets_triangle(a[k], a[(k + 1) % 3], b[0], b[1], b[2]) ||
            sm_segment_meets_triangle(b[k], b[(k + 1) % 3], a[0], a[1], a[2]))
            return 1;
    return 0;
}

/* Do boundary faces A and B cross? Faces without a common point may not touch at all
 * (sm__faces_touch); faces sharing a point must not cross elsewhere; faces sharing an edge
 * cross only when they fold onto each other (coplanar, on the same side of the edge). */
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
    /* a face that repeats a point has no interior */
    if (shared >= 3 || A[0] == A[1] || A[1] == A[2] || A[0] == A[2] || B[0] == B[1] ||
        B[1] == B[2] || B[0] == B[2])
        return 0;
    if (shared == 0) {
        /* faces that meet at a point both have (distinct indices at one position: inner
         * points that several traces ended at and no weld merged) are pinched there, not
         * crossing: the open tests below decide, as for a shared point */
        int coincide = 0;
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++)
                coincide |= a[i][0] == b[j][0] && a[i][1] == b[j][1] && a[i][2] == b[j][2];
        if (!coincide)
            return sm__faces_touch(a, b);
    }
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
    {
        /* Each face against the other's plane first: a face in one closed half-space of the
         * other's plane, not in the plane itself, meets that plane in at most an edge, where
         * no edge crosses it properly (its ends are not strictly on opposite sides) and no
         * interior point lies; so such pairs do not cross. Most pairs of the broad phase
         * end here, after 3 to 6 orientations instead of 12 or more. (All zero: coplanar,
         * or A without area; the full tests below decide, as before.) */
        int pos = 0, neg = 0;
        for (int k = 0; k < 3; k++) {
            int sg = sm_orient3d(a[0], a[1], a[2], b[k]);
            pos |= sg > 0;
            neg |= sg < 0;
        }
        if ((pos || neg) && !(pos && neg))
            return 0;
        if (pos) {   /* B straddles A's plane: now A against B's */
            pos = neg = 0;
            for (int k = 0; k < 3; k++) {
                int sg = sm_orient3d(b[0], b[1], b[2], a[k]);
                pos |= sg > 0;
                neg |= sg < 0;
            }
            if ((pos || neg) && !(pos && neg))
                return 0;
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
 * surface turned inside out, covering the core twice). Checks one point per component.
 * The points of a wrapped component that no local check flagged get flag 2, not 1: where
 * faces also cross or fold, the winding number jumps inside the component, so one point no
 * longer speaks for all of it, and a caller may rather fix the local failures first than
 * shorten every point of the component (on a 53k-triangle surface a whole inner surface,
 * 16k points, for a fold at a few). */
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
        double n[3], u[3], w[3], q[3], wind = 0;
        if (done_comp[root])
            continue;
        done_comp[root] = 1;
        res->boundary_components++;
        /* the winding number just outside the face: at its centroid, the face itself left
         * out of the sum and counted as the -1/2 it has on its outer side (a point off the
         * face would land inside another sheet of the shell closer than the offset) */
        for (int k = 0; k < 3; k++) {
            const double *p0 = m->p + 3 * (size_t)x->v[0], *p1 = m->p + 3 * (size_t)x->v[1],
                         *p2 = m->p + 3 * (size_t)x->v[2];
            q[k] = (p0[k] + p1[k] + p2[k]) / 3.0;
            u[k] = p1[k] - p0[k];
            w[k] = p2[k] - p0[k];
        }
        n[0] = u[1] * w[2] - u[2] * w[1];
        n[1] = u[2] * w[0] - u[0] * w[2];
        n[2] = u[0] * w[1] - u[1] * w[0];
        if (!(n[0] * n[0] + n[1] * n[1] + n[2] * n[2] > 0))
            continue;
        for (size_t j = 0; j < nb; j++) {
            const sm__vface *y = &f[bf[j]];
            if (j == i)
                continue;
            wind += sm__solid_angle(q, m->p + 3 * (size_t)y->v[0], m->p + 3 * (size_t)y->v[1],
                                    m->p + 3 * (size_t)y->v[2]);
        }
        wind = wind / (4.0 * M_PI) - 0.5;
        if (fabs(wind) < 0.5)
            continue;
        res->wrapped_components++;
        if (bad_point)
            for (size_t j = 0; j < nb; j++)
                if (sm__find(parent, (uint32_t)j) == root)
                    for (int k = 0; k < 3; k++)
                        if (f[bf[j]].v[k] >= m->nsurf && !bad_point[f[bf[j]].v[k]])
                            bad_point[f[bf[j]].v[k]] = 2;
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
    const sm__wedge *a = x, *b = y;
    if (a->start != b->start)
        return (a->start > b->start) - (a->start < b->start);
    /* ties by width: the result must not depend on the order the tets came in */
    return (a->width > b->width) - (a->width < b->width);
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

#define SM__SELF_TESTS 200000000u /* pair tests of sm_mesh_self_crossings, at most */

static int sm__cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

sm_status sm_mesh_self_crossings(const sm_mesh *s, size_t max_pairs, size_t *pairs,
                                 double first[3])
{
    sm_tetmesh view;
    sm__cellref *refs = NULL;
    size_t nref = 0, cap = 0, found = 0, tests = 0;
    double *ext = NULL, cell;
    *pairs = 0;
    memset(&view, 0, sizeof view);
    view.p = s->v;
    view.np = s->nv;
    if (s->nt < 2)
        return SM_OK;
    /* cell: twice the median box extent (a few huge triangles must not put all the small
     * ones into one cell); the pair tests are bounded (SM__SELF_TESTS) */
    ext = sm_malloc_array(s->nt, sizeof(double));
    if (!ext)
        return SM_ENOMEM;
    for (size_t t = 0; t < s->nt; t++) {
        double e = 0;
        for (int k = 0; k < 3; k++) {
            double lo = 1e300, hi = -1e300;
            for (int c = 0; c < 3; c++) {
                double v = s->v[3 * (size_t)s->t[3 * t + (size_t)c] + (size_t)k];
                lo = fmin(lo, v);
                hi = fmax(hi, v);
            }
            e = fmax(e, hi - lo);
        }
        ext[t] = e;
    }
    qsort(ext, s->nt, sizeof(double), sm__cmp_double);
    cell = 2.0 * ext[s->nt / 2];
    sm_free(ext);
    if (!(cell > 0))
        cell = 1.0;
    for (int pass = 0; pass < 2; pass++) {
        nref = 0;
        for (size_t t = 0; t < s->nt; t++) {
            long long lo[3], hi[3];
            for (int k = 0; k < 3; k++) {
                double a = 1e300, b = -1e300;
                for (int c = 0; c < 3; c++) {
                    double v = s->v[3 * (size_t)s->t[3 * t + (size_t)c] + (size_t)k];
                    a = fmin(a, v);
                    b = fmax(b, v);
                }
                lo[k] = (long long)floor(a / cell);
                hi[k] = (long long)floor(b / cell);
                if (hi[k] - lo[k] > 16)
                    hi[k] = lo[k] + 16; /* a huge triangle: its first cells only */
            }
            for (long long z = lo[2]; z <= hi[2]; z++)
                for (long long y = lo[1]; y <= hi[1]; y++)
                    for (long long x = lo[0]; x <= hi[0]; x++) {
                        if (pass == 1) {
                            refs[nref].cell = ((uint64_t)(x & 0x1fffff) << 42) |
                                              ((uint64_t)(y & 0x1fffff) << 21) |
                                              (uint64_t)(z & 0x1fffff);
                            refs[nref].face = (uint32_t)t;
                        }
                        nref++;
                    }
        }
        if (pass == 0) {
            cap = nref;
            refs = sm_malloc_array(cap ? cap : 1, sizeof *refs);
            if (!refs)
                return SM_ENOMEM;
        }
    }
    qsort(refs, nref, sizeof *refs, sm__cmp_cellref);
    for (size_t i = 0; i < nref && found < max_pairs && tests < SM__SELF_TESTS;) {
        size_t j = i + 1;
        while (j < nref && refs[j].cell == refs[i].cell)
            j++;
        for (size_t a = i; a < j && found < max_pairs; a++)
            for (size_t b = a + 1; b < j && found < max_pairs; b++) {
                const uint32_t *A = s->t + 3 * (size_t)refs[a].face, *B = s->t + 3 * (size_t)refs[b].face;
                long long cc[3];
                uint64_t c0;
                for (int k = 0; k < 3; k++) {
                    double la = 1e300, lb = 1e300;
                    for (int c = 0; c < 3; c++) {
                        la = fmin(la, s->v[3 * (size_t)A[c] + (size_t)k]);
                        lb = fmin(lb, s->v[3 * (size_t)B[c] + (size_t)k]);
                    }
                    cc[k] = (long long)floor(fmax(la, lb) / cell);
                }
                c0 = ((uint64_t)(cc[0] & 0x1fffff) << 42) | ((uint64_t)(cc[1] & 0x1fffff) << 21) |
                     (uint64_t)(cc[2] & 0x1fffff);
                if (c0 != refs[i].cell)
                    continue;
                tests++;
                if (!sm__faces_cross(&view, A, B))
                    continue;
                if (found == 0)
                    for (int k = 0; k < 3; k++)
                        first[k] = 0.5 * (s->v[3 * (size_t)A[0] + (size_t)k] +
                                          s->v[3 * (size_t)B[0] + (size_t)k]);
                found++;
            }
        i = j;
    }
    sm_free(refs);
    *pairs = found;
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
    st = sm__check_links(m, bad_point, res);
    if (st == SM_OK) /* after the local checks: wrapped points not flagged by them get 2 */
        st = sm__check_winding(m, f, bf, nb, bad_point, res);
done:
    sm_free(f);
    sm_free(bf);
    sm_free(refs);
    sm_free(gstart);
    return st;
}

/* ---- incremental validation (sm_validator) ----
 * State kept between checks, all indexed by the caller's stable point and tet indices:
 * previous coordinates and tets, the tets around every point (from which face counts and
 * edge fans are read on demand), one record per boundary face (oriented points, bounding
 * box, grid cells, crossing partners), the folded edges and points, and per-face solid angle
 * contributions for the winding numbers. A check diffs the new mesh against the previous
 * one and redoes only what the changed tets touch. */

typedef struct sm__vec {
    uint32_t *a;
    uint32_t n, cap;
} sm__vec;

static int sm__vec_push(sm__vec *v, uint32_t x)
{
    if (v->n == v->cap) {
        uint32_t nc = v->cap ? 2 * v->cap : 4;
        uint32_t *a = sm_realloc_array(v->a, nc, sizeof *a);
        if (!a)
            return -1;
        v->a = a;
        v->cap = nc;
    }
    v->a[v->n++] = x;
    return 0;
}

static void sm__vec_remove(sm__vec *v, uint32_t x)
{
    for (uint32_t i = 0; i < v->n; i++)
        if (v->a[i] == x) {
            v->a[i] = v->a[--v->n];
            return;
        }
}

/* open addressing, linear probing, backward-shift deletion; 128-bit keys */
typedef struct sm__hkey {
    uint64_t a, b;
} sm__hkey;

typedef struct sm__hmap {
    sm__hkey *k;
    uint32_t *v;
    unsigned char *used;
    size_t cap, n;
} sm__hmap;

static size_t sm__hhash(sm__hkey k)
{
    uint64_t x = k.a * 0x9e3779b97f4a7c15ULL ^ (k.b + 0x632be59bd9b4e019ULL) * 0xc2b2ae3d27d4eb4fULL;
    x ^= x >> 31;
    x *= 0xbf58476d1ce4e5b9ULL;
    x ^= x >> 29;
    return (size_t)x;
}

static size_t sm__hfind(const sm__hmap *h, sm__hkey k)
{
    size_t i = sm__hhash(k) & (h->cap - 1);
    while (h->used[i] && (h->k[i].a != k.a || h->k[i].b != k.b))
        i = (i + 1) & (h->cap - 1);
    return i;
}

static uint32_t *sm__hget(const sm__hmap *h, sm__hkey k)
{
    size_t i;
    if (!h->cap)
        return NULL;
    i = sm__hfind(h, k);
    return h->used[i] ? &h->v[i] : NULL;
}

static int sm__hput(sm__hmap *h, sm__hkey k, uint32_t v)
{
    size_t i;
    if (2 * (h->n + 1) > h->cap) {
        sm__hmap g;
        g.cap = h->cap ? 2 * h->cap : 64;
        g.n = 0;
        g.k = sm_malloc_array(g.cap, sizeof *g.k);
        g.v = sm_malloc_array(g.cap, sizeof *g.v);
        g.used = sm_calloc_array(g.cap, 1);
        if (!g.k || !g.v || !g.used) {
            sm_free(g.k);
            sm_free(g.v);
            sm_free(g.used);
            return -1;
        }
        for (size_t j = 0; j < h->cap; j++)
            if (h->used[j]) {
                size_t t = sm__hfind(&g, h->k[j]);
                g.used[t] = 1;
                g.k[t] = h->k[j];
                g.v[t] = h->v[j];
                g.n++;
            }
        sm_free(h->k);
        sm_free(h->v);
        sm_free(h->used);
        *h = g;
    }
    i = sm__hfind(h, k);
    if (!h->used[i]) {
        h->used[i] = 1;
        h->k[i] = k;
        h->n++;
    }
    h->v[i] = v;
    return 0;
}

static void sm__hdel(sm__hmap *h, sm__hkey k)
{
    size_t i, j, mask = h->cap - 1;
    if (!h->cap)
        return;
    i = sm__hfind(h, k);
    if (!h->used[i])
        return;
    h->used[i] = 0;
    h->n--;
    for (j = i;;) {
        size_t home;
        j = (j + 1) & mask;
        if (!h->used[j])
            break;
        home = sm__hhash(h->k[j]) & mask;
        /* the entry at j may move to the hole at i unless its home lies in (i, j] */
        if (i <= j ? (home > i && home <= j) : (home > i || home <= j))
            continue;
        h->k[i] = h->k[j];
        h->v[i] = h->v[j];
        h->used[i] = 1;
        h->used[j] = 0;
        i = j;
    }
}

static void sm__hfree(sm__hmap *h)
{
    sm_free(h->k);
    sm_free(h->v);
    sm_free(h->used);
    memset(h, 0, sizeof *h);
}

static sm__hkey sm__key3(const uint32_t s[3])
{
    sm__hkey k = {((uint64_t)s[0] << 32) | s[1], s[2]};
    return k;
}

static sm__hkey sm__key2(uint32_t a, uint32_t b)
{
    sm__hkey k = {a < b ? a : b, a < b ? b : a};
    return k;
}

#define SM__LEVELS 64        /* grid levels; cell size doubles per level */
#define SM__CLAMP 1073741824LL /* cell coordinates are clamped to +-2^30 */
#define SM__WIND_CACHE 4     /* components whose per-face solid angles are kept */

typedef struct sm__frec {
    uint32_t s[3], v[3];     /* sorted key; oriented as seen from its tet */
    uint32_t tet;            /* owning tet */
    uint32_t alive, stamp, ver;
    int level;
    long long clo[3], chi[3];/* registered cell range at its level */
    double lo[3], hi[3];
    sm__vec part;            /* crossing partners */
} sm__frec;

/* a face in a grid cell: its bounding box rounded outward to float (a filter only), bit k
 * of flags set when this is the face's first cell along axis k, bit 3 for an input face */
typedef struct sm__centry {
    uint32_t face, flags;
    float lo[3], hi[3];
} sm__centry;

typedef struct sm__cellrec {
    long long c[3];
    int level;
    uint32_t at;             /* position in its level's list of cells */
    sm__centry *e;
    uint32_t n, cap;
} sm__cellrec;

typedef struct sm__windslot {
    uint32_t seed, seedver;  /* 0 ver: unused */
    double *contrib;
    uint32_t *cver;
    unsigned char *in;       /* contrib[r] is in sum */
    size_t cap;
    double sum;              /* the solid angles of every live face but the seed's */
    uint32_t sumround;       /* the check that left sum as it is (0: none) */
} sm__windslot;

struct sm_validator {
    int init;
    uint32_t round, verc;
    size_t np, ntet, nsurf, cap_np, cap_tet;
    double *p;               /* previous coordinates */
    uint32_t *tet;           /* previous tets */
    unsigned char *inv, *flat, *pfold;
    double *dih;             /* 6 dihedral angles per tet */
    sm__vec *ptets;          /* tets around each point (a tet once per occurrence) */
    uint32_t *pstamp;
    size_t ninv, nflat, nfoldp;
    /* boundary faces */
    sm__frec *f;
    size_t nf, capf, nalive;
    sm__vec freelist;
    sm__hmap fmap;           /* sorted key -> record */
    sm__hmap nonman;         /* keys of faces used by more than two tets */
    sm__hmap folded;         /* edges whose fans fold */
    sm__hmap emap;           /* edge -> index into elist: boundary faces along it */
    sm__vec *elist;
    size_t nel, capel;
    /* grid */
    double cell[SM__LEVELS];
    size_t lvl_faces[SM__LEVELS], lvl_dirty[SM__LEVELS];
    sm__hmap gmap;           /* (level, cell) -> index into cells */
    sm__cellrec *cells;
    size_t ncell, capcell;
    sm__vec cellfree;        /* cell records no grid cell uses */
    sm__vec lvl_cells[SM__LEVELS];
    size_t pairs;
    /* components */
    int topo_changed;
    uint32_t *parent;
    size_t capparent;
    sm__vec comps;           /* seed record of every component */
    sm__windslot wind[SM__WIND_CACHE];
};

sm_status sm_validator_create(sm_validator **out)
{
    *out = sm_calloc_array(1, sizeof **out);
    return *out ? SM_OK : SM_ENOMEM;
}

/* frees everything V owns and zeroes it: the next check is a full one */
static void sm__validator_clear(sm_validator *V)
{
    for (size_t i = 0; i < V->cap_np && V->ptets; i++)
        sm_free(V->ptets[i].a);
    for (size_t i = 0; i < V->nf; i++)
        sm_free(V->f[i].part.a);
    for (size_t i = 0; i < V->nel; i++)
        sm_free(V->elist[i].a);
    for (size_t i = 0; i < V->ncell; i++)
        sm_free(V->cells[i].e);
    for (int l = 0; l < SM__LEVELS; l++)
        sm_free(V->lvl_cells[l].a);
    sm_free(V->cellfree.a);
    for (int w = 0; w < SM__WIND_CACHE; w++) {
        sm_free(V->wind[w].contrib);
        sm_free(V->wind[w].cver);
        sm_free(V->wind[w].in);
    }
    sm_free(V->p);
    sm_free(V->tet);
    sm_free(V->inv);
    sm_free(V->flat);
    sm_free(V->pfold);
    sm_free(V->dih);
    sm_free(V->ptets);
    sm_free(V->pstamp);
    sm_free(V->f);
    sm_free(V->freelist.a);
    sm_free(V->elist);
    sm_free(V->cells);
    sm_free(V->parent);
    sm_free(V->comps.a);
    sm__hfree(&V->fmap);
    sm__hfree(&V->nonman);
    sm__hfree(&V->folded);
    sm__hfree(&V->emap);
    sm__hfree(&V->gmap);
    memset(V, 0, sizeof *V);
}

void sm_validator_destroy(sm_validator *V)
{
    if (!V)
        return;
    sm__validator_clear(V);
    sm_free(V);
}

static const int sm__fv[4][3] = {{1, 2, 3}, {0, 3, 2}, {0, 1, 3}, {0, 2, 1}};
static const int sm__ed[6][4] = {{0, 1, 2, 3}, {0, 2, 3, 1}, {0, 3, 1, 2},
                                 {1, 2, 0, 3}, {1, 3, 2, 0}, {2, 3, 0, 1}};

static int sm__grow(void **a, size_t *cap, size_t need, size_t size, int zero)
{
    size_t nc = *cap ? *cap : 16;
    void *x;
    if (need <= *cap)
        return 0;
    while (nc < need)
        nc *= 2;
    x = sm_realloc_array(*a, nc, size);
    if (!x)
        return -1;
    if (zero)
        memset((char *)x + *cap * size, 0, (nc - *cap) * size);
    *a = x;
    *cap = nc;
    return 0;
}

/* per-point and per-tet arrays for np points and ntet tets */
static int sm__v_reserve(sm_validator *V, size_t np, size_t ntet)
{
    if (np > V->cap_np) {
        size_t c = V->cap_np, c2 = c, c3 = c, c4 = c;
        if (sm__grow((void **)&V->p, &c, np, 3 * sizeof(double), 1) ||
            sm__grow((void **)&V->ptets, &c2, np, sizeof(sm__vec), 1) ||
            sm__grow((void **)&V->pstamp, &c3, np, sizeof(uint32_t), 1) ||
            sm__grow((void **)&V->pfold, &c4, np, 1, 1))
            return -1;
        V->cap_np = c;
        /* keep the four capacities equal */
        if (c2 != c || c3 != c || c4 != c)
            return -1;
    }
    if (ntet > V->cap_tet) {
        size_t c = V->cap_tet, c2 = c, c3 = c, c4 = c;
        if (sm__grow((void **)&V->tet, &c, ntet, 4 * sizeof(uint32_t), 0) ||
            sm__grow((void **)&V->inv, &c2, ntet, 1, 1) ||
            sm__grow((void **)&V->flat, &c3, ntet, 1, 1) ||
            sm__grow((void **)&V->dih, &c4, ntet, 6 * sizeof(double), 1))
            return -1;
        for (size_t k = V->cap_tet; k < c; k++)
            V->tet[4 * k] = SM_NO_TET;
        V->cap_tet = c;
        if (c2 != c || c3 != c || c4 != c)
            return -1;
    }
    return 0;
}

static long long sm__cc(double x, double cell)
{
    double u = floor(x / cell);
    if (!(u > -(double)SM__CLAMP))
        return -SM__CLAMP; /* also NaN */
    if (u > (double)SM__CLAMP)
        return SM__CLAMP;
    return (long long)u;
}

static sm__hkey sm__cellkey(int level, long long x, long long y, long long z)
{
    sm__hkey k = {((uint64_t)(x + SM__CLAMP) << 8) | (uint64_t)level,
                  ((uint64_t)(y + SM__CLAMP) << 32) | (uint64_t)(z + SM__CLAMP)};
    return k;
}

static int sm__grid_add(sm_validator *V, uint32_t r)
{
    sm__frec *F = &V->f[r];
    double ext = 0;
    int l = 0;
    for (int k = 0; k < 3; k++)
        ext = fmax(ext, F->hi[k] - F->lo[k]);
    while (l < SM__LEVELS - 1 && !(ext <= V->cell[l]))
        l++;
    F->level = l;
    for (int k = 0; k < 3; k++) {
        F->clo[k] = sm__cc(F->lo[k], V->cell[l]);
        F->chi[k] = sm__cc(F->hi[k], V->cell[l]);
    }
    V->lvl_faces[l]++;
    for (long long z = F->clo[2]; z <= F->chi[2]; z++)
        for (long long y = F->clo[1]; y <= F->chi[1]; y++)
            for (long long x = F->clo[0]; x <= F->chi[0]; x++) {
                sm__hkey key = sm__cellkey(l, x, y, z);
                uint32_t *ci = sm__hget(&V->gmap, key), c;
                if (ci) {
                    c = *ci;
                } else {
                    if (V->cellfree.n) {
                        c = V->cellfree.a[--V->cellfree.n];
                    } else {
                        if (sm__grow((void **)&V->cells, &V->capcell, V->ncell + 1,
                                     sizeof *V->cells, 0))
                            return -1;
                        c = (uint32_t)V->ncell++;
                        V->cells[c].e = NULL;
                        V->cells[c].cap = 0;
                    }
                    V->cells[c].c[0] = x;
                    V->cells[c].c[1] = y;
                    V->cells[c].c[2] = z;
                    V->cells[c].level = l;
                    V->cells[c].n = 0;
                    V->cells[c].at = V->lvl_cells[l].n;
                    if (sm__hput(&V->gmap, key, c) || sm__vec_push(&V->lvl_cells[l], c))
                        return -1;
                }
                {
                    sm__cellrec *C = &V->cells[c];
                    sm__centry *E;
                    if (C->n == C->cap) {
                        uint32_t nc = C->cap ? 2 * C->cap : 4;
                        sm__centry *a = sm_realloc_array(C->e, nc, sizeof *a);
                        if (!a)
                            return -1;
                        C->e = a;
                        C->cap = nc;
                    }
                    E = &C->e[C->n++];
                    E->face = r;
                    E->flags = (uint32_t)(x == F->clo[0]) | (uint32_t)(y == F->clo[1]) << 1 |
                               (uint32_t)(z == F->clo[2]) << 2 |
                               (uint32_t)(F->v[0] < V->nsurf && F->v[1] < V->nsurf &&
                                          F->v[2] < V->nsurf) << 3;
                    for (int k = 0; k < 3; k++) {
                        E->lo[k] = (float)F->lo[k];
                        if ((double)E->lo[k] > F->lo[k])
                            E->lo[k] = nextafterf(E->lo[k], -INFINITY);
                        E->hi[k] = (float)F->hi[k];
                        if ((double)E->hi[k] < F->hi[k])
                            E->hi[k] = nextafterf(E->hi[k], INFINITY);
                    }
                }
            }
    return 0;
}

static void sm__grid_remove(sm_validator *V, uint32_t r)
{
    sm__frec *F = &V->f[r];
    V->lvl_faces[F->level]--;
    for (long long z = F->clo[2]; z <= F->chi[2]; z++)
        for (long long y = F->clo[1]; y <= F->chi[1]; y++)
            for (long long x = F->clo[0]; x <= F->chi[0]; x++) {
                sm__hkey key = sm__cellkey(F->level, x, y, z);
                uint32_t *ci = sm__hget(&V->gmap, key);
                if (ci) {
                    uint32_t c = *ci;
                    sm__cellrec *C = &V->cells[c];
                    for (uint32_t i = 0; i < C->n; i++)
                        if (C->e[i].face == r) {
                            C->e[i] = C->e[--C->n];
                            break;
                        }
                    if (C->n == 0 && sm__vec_push(&V->cellfree, c) == 0) {
                        /* an empty cell goes (faces move through space round by round) */
                        sm__vec *L = &V->lvl_cells[C->level];
                        uint32_t last = L->a[--L->n];
                        L->a[C->at] = last;
                        V->cells[last].at = C->at;
                        sm__hdel(&V->gmap, key);
                    }
                }
            }
}

static int sm__edges_add(sm_validator *V, uint32_t r)
{
    for (int k = 0; k < 3; k++) {
        sm__hkey key = sm__key2(V->f[r].v[k], V->f[r].v[(k + 1) % 3]);
        uint32_t *ei = sm__hget(&V->emap, key), e;
        if (ei) {
            e = *ei;
        } else {
            if (sm__grow((void **)&V->elist, &V->capel, V->nel + 1, sizeof *V->elist, 0))
                return -1;
            e = (uint32_t)V->nel++;
            memset(&V->elist[e], 0, sizeof V->elist[e]);
            if (sm__hput(&V->emap, key, e))
                return -1;
        }
        if (sm__vec_push(&V->elist[e], r))
            return -1;
    }
    return 0;
}

static void sm__edges_remove(sm_validator *V, uint32_t r)
{
    for (int k = 0; k < 3; k++) {
        uint32_t *ei = sm__hget(&V->emap, sm__key2(V->f[r].v[k], V->f[r].v[(k + 1) % 3]));
        if (ei)
            sm__vec_remove(&V->elist[*ei], r);
    }
}

typedef struct sm__k3 {
    uint32_t s[3];
} sm__k3;

/* removes repeated entries of w 32-bit words each (w = 2 or 3) from keys[0..n), keeping
 * first occurrences in order; returns the new count, SIZE_MAX when out of memory */
static size_t sm__dedupe(uint32_t *keys, size_t n, int w)
{
    size_t cap = 16, u = 0;
    uint64_t *ta, *tb;
    while (cap < 2 * n)
        cap *= 2;
    ta = sm_malloc_array(cap, sizeof *ta);
    tb = w == 3 ? sm_malloc_array(cap, sizeof *tb) : NULL; /* w = 2: the key is one word */
    if (!ta || (w == 3 && !tb)) {
        sm_free(ta);
        sm_free(tb);
        return SIZE_MAX;
    }
    memset(ta, 0xff, cap * sizeof *ta); /* empty: no valid key has an all-ones first word */
    for (size_t i = 0; i < n; i++) {
        const uint32_t *x = keys + (size_t)w * i;
        uint64_t a = ((uint64_t)x[0] << 32) | x[1], b = w == 3 ? x[2] : 0;
        sm__hkey hk = {a, b};
        size_t j = sm__hhash(hk) & (cap - 1);
        while (ta[j] != UINT64_MAX && (ta[j] != a || (tb && tb[j] != b)))
            j = (j + 1) & (cap - 1);
        if (ta[j] != UINT64_MAX)
            continue;
        ta[j] = a;
        if (tb)
            tb[j] = b;
        memmove(keys + (size_t)w * u, x, (size_t)w * sizeof(uint32_t));
        u++;
    }
    sm_free(ta);
    sm_free(tb);
    return u;
}

static int sm__cmp_k2(const void *x, const void *y)
{
    const uint32_t *a = x, *b = y;
    if (a[0] != b[0])
        return a[0] < b[0] ? -1 : 1;
    return (a[1] > b[1]) - (a[1] < b[1]);
}

/* 1 if tet k repeats a point (then it is listed more than once around that point) */
static int sm__tet_repeats(const uint32_t *tv)
{
    return tv[0] == tv[1] || tv[0] == tv[2] || tv[0] == tv[3] || tv[1] == tv[2] ||
           tv[1] == tv[3] || tv[2] == tv[3];
}

/* 1 if entry i of point v's tet list is the first occurrence of its tet */
static int sm__first_occurrence(const sm_validator *V, const sm__vec *l, uint32_t i)
{
    uint32_t k = l->a[i];
    if (!sm__tet_repeats(V->tet + 4 * (size_t)k))
        return 1;
    for (uint32_t j = 0; j < i; j++)
        if (l->a[j] == k)
            return 0;
    return 1;
}

static int sm__less3(const uint32_t *a, const uint32_t *b)
{
    for (int k = 0; k < 3; k++)
        if (a[k] != b[k])
            return a[k] < b[k];
    return 0;
}

/* tests dirty face d against the faces of one grid cell (coordinates c at level lv) */
static size_t sm__pairs_cell(const sm_validator *V, const sm_tetmesh *m, uint32_t d,
                             const sm__cellrec *C, const long long qlo[3], uint32_t **out,
                             size_t *nout, size_t *capout, int *oom)
{
    const sm__frec *D = &V->f[d];
    int surfD = D->v[0] < m->nsurf && D->v[1] < m->nsurf && D->v[2] < m->nsurf;
    size_t found = 0;
    for (uint32_t i = 0; i < C->n; i++) {
        const sm__centry *E = &C->e[i];
        uint32_t c = E->face;
        const sm__frec *X;
        if (D->hi[0] < E->lo[0] || E->hi[0] < D->lo[0] || D->hi[1] < E->lo[1] ||
            E->hi[1] < D->lo[1] || D->hi[2] < E->lo[2] || E->hi[2] < D->lo[2] || c == d)
            continue;
        /* once per pair: in the lowest cell of this level both ranges share */
        if (!((E->flags & 1) || C->c[0] == qlo[0]) || !((E->flags & 2) || C->c[1] == qlo[1]) ||
            !((E->flags & 4) || C->c[2] == qlo[2]))
            continue;
        if (surfD && (E->flags & 8))
            continue;
        X = &V->f[c];
        if (X->stamp == V->round) {
            /* both changed: tested once, from the lower (level, index) */
            if (X->level < D->level || (X->level == D->level && c < d))
                continue;
        }
        if (D->hi[0] < X->lo[0] || X->hi[0] < D->lo[0] || D->hi[1] < X->lo[1] ||
            X->hi[1] < D->lo[1] || D->hi[2] < X->lo[2] || X->hi[2] < D->lo[2])
            continue;
        /* in key order, as the full check calls it (the test is not symmetric for faces
         * that repeat a point) */
        if (!(sm__less3(D->s, X->s) ? sm__faces_cross(m, D->v, X->v)
                                    : sm__faces_cross(m, X->v, D->v)))
            continue;
        if (sm__grow((void **)out, capout, *nout + 2, sizeof(uint32_t), 0)) {
            *oom = 1;
            return found;
        }
        (*out)[(*nout)++] = d;
        (*out)[(*nout)++] = c;
        found++;
    }
    return found;
}

/* all crossing partners of dirty face d, appended to out as (d, c) pairs */
static void sm__pairs_of(const sm_validator *V, const sm_tetmesh *m, uint32_t d, uint32_t **out,
                         size_t *nout, size_t *capout, int *oom)
{
    const sm__frec *D = &V->f[d];
    for (int l = 0; l < SM__LEVELS && !*oom; l++) {
        long long qlo[3], qhi[3];
        double vol = 1;
        if (V->lvl_faces[l] == 0)
            continue;
        /* faces at lower levels find this one themselves unless they are unchanged */
        if (l < D->level && V->lvl_faces[l] == V->lvl_dirty[l])
            continue;
        for (int k = 0; k < 3; k++) {
            qlo[k] = sm__cc(D->lo[k], V->cell[l]);
            qhi[k] = sm__cc(D->hi[k], V->cell[l]);
            vol *= (double)(qhi[k] - qlo[k] + 1);
        }
        if (vol <= (double)V->lvl_cells[l].n) {
            for (long long z = qlo[2]; z <= qhi[2]; z++)
                for (long long y = qlo[1]; y <= qhi[1]; y++)
                    for (long long x = qlo[0]; x <= qhi[0]; x++) {
                        uint32_t *ci = sm__hget(&V->gmap, sm__cellkey(l, x, y, z));
                        if (ci)
                            sm__pairs_cell(V, m, d, &V->cells[*ci], qlo, out, nout, capout, oom);
                    }
        } else {
            for (uint32_t i = 0; i < V->lvl_cells[l].n; i++) {
                const sm__cellrec *C = &V->cells[V->lvl_cells[l].a[i]];
                int in = 1;
                for (int k = 0; k < 3 && in; k++)
                    in = C->c[k] >= qlo[k] && C->c[k] <= qhi[k];
                if (in)
                    sm__pairs_cell(V, m, d, C, qlo, out, nout, capout, oom);
            }
        }
    }
}

/* The point where boundary face r's component's winding number is taken (as in
 * sm__check_winding): the face's centroid, the face itself left out of the sum and counted
 * as the -1/2 it has just outside. A point off the face by some distance would land inside
 * another part of the shell wherever two sheets are closer than that distance, and call the
 * component wrapped. 0 if the face has no area. */
static int sm__wind_point(const sm_tetmesh *m, const sm__frec *x, double q[3])
{
    double n[3], u[3], w[3];
    for (int k = 0; k < 3; k++) {
        const double *p0 = m->p + 3 * (size_t)x->v[0], *p1 = m->p + 3 * (size_t)x->v[1],
                     *p2 = m->p + 3 * (size_t)x->v[2];
        q[k] = (p0[k] + p1[k] + p2[k]) / 3.0;
        u[k] = p1[k] - p0[k];
        w[k] = p2[k] - p0[k];
    }
    n[0] = u[1] * w[2] - u[2] * w[1];
    n[1] = u[2] * w[0] - u[0] * w[2];
    n[2] = u[0] * w[1] - u[1] * w[0];
    return n[0] * n[0] + n[1] * n[1] + n[2] * n[2] > 0;
}

/* How many tets of V have sorted face s (out[0]), and the last of them (out[1]) with the
 * face's position in it (out[2], as in sm__fv). */
static void sm__face_tets(const sm_validator *V, const uint32_t s[3], uint32_t out[3])
{
    uint32_t owner = 0, count = 0;
    int lf = 0;
    const sm__vec *l0 = &V->ptets[s[0]];
    for (uint32_t j = 0; j < l0->n; j++) {
        const uint32_t *tv = V->tet + 4 * (size_t)l0->a[j];
        if (s[0] < s[1] && s[1] < s[2] && !sm__tet_repeats(tv)) {
            /* four distinct points, s[0] among them: the face is the tet's if s[1] and
             * s[2] are too, opposite the fourth point */
            int h1 = -1, h2 = -1, c0 = -1;
            for (int c = 0; c < 4; c++) {
                if (tv[c] == s[1])
                    h1 = c;
                else if (tv[c] == s[2])
                    h2 = c;
                else if (tv[c] != s[0])
                    c0 = c;
            }
            if (h1 >= 0 && h2 >= 0 && c0 >= 0) {
                count++;
                owner = l0->a[j];
                lf = c0;
            }
            continue;
        }
        if (!sm__first_occurrence(V, l0, j))
            continue;
        for (int f2 = 0; f2 < 4; f2++) {
            uint32_t x[3];
            for (int c = 0; c < 3; c++)
                x[c] = tv[sm__fv[f2][c]];
            sm__sort3u(x);
            if (x[0] == s[0] && x[1] == s[1] && x[2] == s[2]) {
                count++;
                owner = l0->a[j];
                lf = f2;
            }
        }
    }
    out[0] = count;
    out[1] = owner;
    out[2] = (uint32_t)lf;
}

sm_status sm_validator_check(sm_validator *V, const sm_tetmesh *m, unsigned char *bad_point,
                             sm_validate_result *res, size_t *pairs_out, size_t max_pairs)
{
    sm_status st = SM_ENOMEM;
    uint32_t *changed = NULL, *dpts = NULL, *found = NULL, *dedges = NULL;
    unsigned char *moved = NULL; /* points that are new or moved since the last check */
    sm__k3 *dfaces = NULL;
    uint32_t *drec = NULL, *rrec = NULL, *fcount = NULL;
    size_t capfc = 0;
    size_t nch = 0, capch = 0, ndp = 0, capdp = 0, nfound = 0, capfound = 0;
    size_t nde = 0, capde = 0, ndf = 0, capdf = 0, ndr = 0, capdr = 0, nrr = 0, caprr = 0;
    unsigned char *efold = NULL;
    size_t oldnp, oldntet;
    long long dfold;
    int oom = 0;

    memset(res, 0, sizeof *res);
    for (size_t t = 0; t < m->ntet; t++)
        if (m->tet[4 * t] != SM_NO_TET)
            for (int k = 0; k < 4; k++)
                if (m->tet[4 * t + (size_t)k] >= m->np)
                    return SM_EINVAL;
    if (m->np >= UINT32_MAX || m->ntet >= UINT32_MAX)
        return SM_ELIMIT;
    if (V->init && m->nsurf != V->nsurf)
        sm__validator_clear(V); /* another kind of mesh: start over */
    if (!V->init) {
        V->cell[0] = 0; /* set from the boundary faces below */
        V->nsurf = m->nsurf;
        V->init = 1;
        V->topo_changed = 1;
    }
    V->round++;
    if (V->round == 0)
        V->round = 1;
    oldnp = V->np;
    oldntet = V->ntet;
    if (sm__v_reserve(V, m->np, m->ntet))
        goto done;

    /* 1. changed tets: other points, presence, or a moved point (the points first, then
     * the tets, both in parallel; the list in tet order) */
    {
        size_t n = oldntet > m->ntet ? oldntet : m->ntet;
        unsigned char *ch = sm_malloc_array(n ? n : 1, 1);
        moved = sm_malloc_array(m->np ? m->np : 1, 1);
        if (!moved || !ch) {
            sm_free(ch);
            goto done;
        }
#pragma omp parallel for schedule(static)
        for (size_t q = 0; q < m->np; q++)
            moved[q] = (unsigned char)(q >= oldnp || memcmp(V->p + 3 * q, m->p + 3 * q,
                                                             3 * sizeof(double)) != 0);
#pragma omp parallel for schedule(static)
        for (size_t k = 0; k < n; k++) {
            const uint32_t *o = V->tet + 4 * k;
            const uint32_t *t = k < m->ntet ? m->tet + 4 * k : NULL;
            int op = k < oldntet && o[0] != SM_NO_TET, np2 = t && t[0] != SM_NO_TET, c = 0;
            if (op != np2)
                c = 1;
            else if (op)
                for (int i = 0; i < 4 && !c; i++)
                    c = o[i] != t[i] || moved[t[i]];
            ch[k] = (unsigned char)c;
        }
        for (size_t k = 0; k < n; k++)
            nch += ch[k];
        if (nch && sm__grow((void **)&changed, &capch, nch, sizeof(uint32_t), 0)) {
            sm_free(ch);
            nch = 0;
            goto done;
        }
        nch = 0;
        for (size_t k = 0; k < n; k++)
            if (ch[k])
                changed[nch++] = (uint32_t)k;
        sm_free(ch);
    }
    /* 2. remove the old versions */
    for (size_t i = 0; i < nch; i++) {
        uint32_t k = changed[i], *o = V->tet + 4 * (size_t)k;
        if (k >= oldntet || o[0] == SM_NO_TET)
            continue;
        V->ninv -= V->inv[k];
        V->nflat -= V->flat[k];
        V->inv[k] = V->flat[k] = 0;
        for (int j = 0; j < 4; j++) {
            sm__vec_remove(&V->ptets[o[j]], k);
            if (V->pstamp[o[j]] != V->round) {
                V->pstamp[o[j]] = V->round;
                if (sm__grow((void **)&dpts, &capdp, ndp + 1, sizeof(uint32_t), 0))
                    goto done;
                dpts[ndp++] = o[j];
            }
        }
        if (sm__grow((void **)&dfaces, &capdf, ndf + 4, sizeof *dfaces, 0) ||
            sm__grow((void **)&dedges, &capde, 2 * (nde + 6), sizeof(uint32_t), 0))
            goto done;
        for (int f2 = 0; f2 < 4; f2++) {
            for (int c = 0; c < 3; c++)
                dfaces[ndf].s[c] = o[sm__fv[f2][c]];
            sm__sort3u(dfaces[ndf++].s);
        }
        for (int e = 0; e < 6; e++) {
            uint32_t a = o[sm__ed[e][0]], b = o[sm__ed[e][1]];
            dedges[2 * nde] = a < b ? a : b;
            dedges[2 * nde + 1] = a < b ? b : a;
            nde++;
        }
        o[0] = SM_NO_TET;
    }
    /* 3. the new mesh's points and tets */
    if (m->np)
        memcpy(V->p, m->p, 3 * m->np * sizeof(double));
    V->np = m->np;
    V->ntet = m->ntet;
    for (size_t i = 0; i < nch; i++) {
        uint32_t k = changed[i];
        const uint32_t *t = k < m->ntet ? m->tet + 4 * (size_t)k : NULL;
        if (!t || t[0] == SM_NO_TET) {
            V->tet[4 * (size_t)k] = SM_NO_TET;
            continue;
        }
        memcpy(V->tet + 4 * (size_t)k, t, 4 * sizeof(uint32_t));
        for (int j = 0; j < 4; j++) {
            if (sm__vec_push(&V->ptets[t[j]], k))
                goto done;
            if (V->pstamp[t[j]] != V->round) {
                V->pstamp[t[j]] = V->round;
                if (sm__grow((void **)&dpts, &capdp, ndp + 1, sizeof(uint32_t), 0))
                    goto done;
                dpts[ndp++] = t[j];
            }
        }
        if (sm__grow((void **)&dfaces, &capdf, ndf + 4, sizeof *dfaces, 0) ||
            sm__grow((void **)&dedges, &capde, 2 * (nde + 6), sizeof(uint32_t), 0))
            goto done;
        for (int f2 = 0; f2 < 4; f2++) {
            for (int c = 0; c < 3; c++)
                dfaces[ndf].s[c] = t[sm__fv[f2][c]];
            sm__sort3u(dfaces[ndf++].s);
        }
        for (int e = 0; e < 6; e++) {
            uint32_t a = t[sm__ed[e][0]], b = t[sm__ed[e][1]];
            dedges[2 * nde] = a < b ? a : b;
            dedges[2 * nde + 1] = a < b ? b : a;
            nde++;
        }
    }
    /* orientation and dihedral angles of the new tets (independent: in parallel) */
#pragma omp parallel for schedule(dynamic, 256)
    for (size_t i = 0; i < nch; i++) {
        uint32_t k = changed[i];
        const uint32_t *tv = V->tet + 4 * (size_t)k;
        const double *q0, *q1, *q2, *q3;
        if (k >= m->ntet || tv[0] == SM_NO_TET)
            continue;
        q0 = m->p + 3 * (size_t)tv[0];
        q1 = m->p + 3 * (size_t)tv[1];
        q2 = m->p + 3 * (size_t)tv[2];
        q3 = m->p + 3 * (size_t)tv[3];
        V->inv[k] = (unsigned char)(sm_orient3d(q0, q1, q2, q3) <= 0);
        V->flat[k] = (unsigned char)(!V->inv[k] && sm_tet_flat_or_inverted(q0, q1, q2, q3));
        for (int e = 0; e < 6; e++)
            V->dih[6 * (size_t)k + (size_t)e] =
                sm__dihedral(m->p + 3 * (size_t)tv[sm__ed[e][0]], m->p + 3 * (size_t)tv[sm__ed[e][1]],
                             m->p + 3 * (size_t)tv[sm__ed[e][2]], m->p + 3 * (size_t)tv[sm__ed[e][3]]);
    }
    for (size_t i = 0; i < nch; i++) {
        uint32_t k = changed[i];
        V->ninv += V->inv[k];
        V->nflat += V->flat[k];
    }

    /* 4. faces of changed tets: count their tets, update the boundary records */
    ndf = sm__dedupe(dfaces ? dfaces->s : NULL, ndf, 3);
    if (ndf == SIZE_MAX)
        goto done;
    /* the tets of every changed face (read-only: in parallel), then the records (serial) */
    if (ndf && sm__grow((void **)&fcount, &capfc, 3 * ndf, sizeof(uint32_t), 0))
        goto done;
#pragma omp parallel for schedule(dynamic, 256)
    for (size_t i = 0; i < ndf; i++)
        sm__face_tets(V, dfaces[i].s, fcount + 3 * i);
    for (size_t i = 0; i < ndf; i++) {
        const uint32_t *s = dfaces[i].s;
        sm__hkey key;
        uint32_t *ri, owner = fcount[3 * i + 1], count = fcount[3 * i];
        int lf = (int)fcount[3 * i + 2];
        key = sm__key3(s);
        if (count > 2) {
            if (sm__hput(&V->nonman, key, 1))
                goto done;
        } else {
            sm__hdel(&V->nonman, key);
        }
        ri = sm__hget(&V->fmap, key);
        if (count == 1) {
            uint32_t r;
            sm__frec *F;
            if (ri) {
                const sm__frec *F0 = &V->f[*ri];
                int same = F0->tet == owner;
                for (int c = 0; c < 3 && same; c++)
                    same = F0->v[c] == V->tet[4 * (size_t)owner + (size_t)sm__fv[lf][c]];
                for (int c = 0; c < 3 && same; c++)
                    same = !moved[F0->v[c]]; /* (the owner's points: below m->np) */
                if (same)
                    continue; /* the same face of the same tet, its points where they were:
                                 the record, its grid cells and its crossings stand (a face
                                 that moved is tested against it from its own side) */
                r = *ri;
                sm__grid_remove(V, r);
            } else {
                if (V->freelist.n) {
                    r = V->freelist.a[--V->freelist.n];
                } else {
                    if (sm__grow((void **)&V->f, &V->capf, V->nf + 1, sizeof *V->f, 0))
                        goto done;
                    r = (uint32_t)V->nf++;
                    memset(&V->f[r], 0, sizeof V->f[r]);
                }
                if (sm__hput(&V->fmap, key, r))
                    goto done;
                V->f[r].alive = 1;
                V->nalive++;
                V->topo_changed = 1;
            }
            F = &V->f[r];
            memcpy(F->s, s, sizeof F->s);
            for (int c = 0; c < 3; c++)
                F->v[c] = V->tet[4 * (size_t)owner + (size_t)sm__fv[lf][c]];
            F->tet = owner;
            for (int k = 0; k < 3; k++) {
                F->lo[k] = 1e300;
                F->hi[k] = -1e300;
                for (int c = 0; c < 3; c++) {
                    double x = m->p[3 * (size_t)F->v[c] + (size_t)k];
                    F->lo[k] = fmin(F->lo[k], x);
                    F->hi[k] = fmax(F->hi[k], x);
                }
            }
            F->ver = ++V->verc;
            if (!ri && sm__edges_add(V, r))
                goto done;
            if (V->cell[0] > 0 && sm__grid_add(V, r))
                goto done;
            F->stamp = V->round;
            if (sm__grow((void **)&drec, &capdr, ndr + 1, sizeof(uint32_t), 0))
                goto done;
            drec[ndr++] = r;
        } else if (ri) {
            if (sm__grow((void **)&rrec, &caprr, nrr + 1, sizeof(uint32_t), 0))
                goto done;
            rrec[nrr++] = *ri;
            V->f[*ri].stamp = V->round;
        }
    }
    if (!(V->cell[0] > 0)) {
        /* first check: level-0 cell = the median of the faces' largest bounding-box
         * extents (larger faces go to the levels above, each twice the one below) */
        double *ext = sm_malloc_array(ndr ? ndr : 1, sizeof(double));
        if (!ext)
            goto done;
        for (size_t i = 0; i < ndr; i++) {
            ext[i] = 0;
            for (int k = 0; k < 3; k++)
                ext[i] = fmax(ext[i], V->f[drec[i]].hi[k] - V->f[drec[i]].lo[k]);
        }
        qsort(ext, ndr, sizeof(double), sm__cmp_double);
        V->cell[0] = ndr ? ext[ndr / 2] : 1.0;
        sm_free(ext);
        if (!(V->cell[0] > 0) || !isfinite(V->cell[0]))
            V->cell[0] = 1.0;
        for (int l = 1; l < SM__LEVELS; l++)
            V->cell[l] = V->cell[l - 1] * 2.0;
        V->cell[SM__LEVELS - 1] = INFINITY;
        for (size_t i = 0; i < ndr; i++)
            if (sm__grid_add(V, drec[i]))
                goto done;
    }
    /* 5. crossing pairs: drop those of changed and removed faces, then test changed faces */
    for (int pass = 0; pass < 2; pass++) {
        const uint32_t *list = pass ? rrec : drec;
        size_t n = pass ? nrr : ndr;
        for (size_t i = 0; i < n; i++) {
            sm__frec *F = &V->f[list[i]];
            for (uint32_t j = 0; j < F->part.n; j++) {
                sm__vec_remove(&V->f[F->part.a[j]].part, list[i]);
                V->pairs--;
            }
            F->part.n = 0;
        }
    }
    for (size_t i = 0; i < nrr; i++) {
        uint32_t r = rrec[i];
        sm__grid_remove(V, r);
        sm__edges_remove(V, r);
        sm__hdel(&V->fmap, sm__key3(V->f[r].s));
        V->f[r].alive = 0;
        V->f[r].ver = ++V->verc;
        V->nalive--;
        V->topo_changed = 1;
        if (sm__vec_push(&V->freelist, r))
            goto done;
    }
    memset(V->lvl_dirty, 0, sizeof V->lvl_dirty);
    for (size_t i = 0; i < ndr; i++)
        V->lvl_dirty[V->f[drec[i]].level]++;
#pragma omp parallel
    {
        uint32_t *mine = NULL;
        size_t nmine = 0, capmine = 0;
        int myoom = 0;
#pragma omp for schedule(dynamic, 64) nowait
        for (size_t i = 0; i < ndr; i++)
            sm__pairs_of(V, m, drec[i], &mine, &nmine, &capmine, &myoom);
#pragma omp critical
        {
            if (myoom || sm__grow((void **)&found, &capfound, nfound + nmine + 1,
                                  sizeof(uint32_t), 0))
                oom = 1;
            else if (nmine) {
                memcpy(found + nfound, mine, nmine * sizeof(uint32_t));
                nfound += nmine;
            }
        }
        sm_free(mine);
    }
    if (oom)
        goto done;
    /* a deterministic order of the partner lists, whatever the threads did */
    if (nfound)
        qsort(found, nfound / 2, 2 * sizeof(uint32_t), sm__cmp_k2);
    for (size_t i = 0; i < nfound; i += 2) {
        if (sm__vec_push(&V->f[found[i]].part, found[i + 1]) ||
            sm__vec_push(&V->f[found[i + 1]].part, found[i]))
            goto done;
        V->pairs++;
    }

    /* 6. edge fans and point stars around changed tets */
    nde = sm__dedupe(dedges, nde, 2);
    if (nde == SIZE_MAX)
        goto done;
    efold = sm_calloc_array(nde ? nde : 1, 1);
    if (!efold)
        goto done;
#pragma omp parallel
    {
        sm__tedge *fan = NULL;
        size_t capfan = 0;
        int myoom = 0;
#pragma omp for schedule(dynamic, 64)
        for (size_t i = 0; i < nde; i++) {
            uint32_t a = dedges[2 * i], b = dedges[2 * i + 1];
            const sm__vec *la = &V->ptets[a];
            size_t k = 0;
            double sum = 0;
            if (myoom)
                continue;
            for (uint32_t j = 0; j < la->n && !myoom; j++) {
                const uint32_t *tv = V->tet + 4 * (size_t)la->a[j];
                if (tv[0] != b && tv[1] != b && tv[2] != b && tv[3] != b)
                    continue; /* not on edge (a, b) */
                if (!sm__first_occurrence(V, la, j))
                    continue;
                for (int e = 0; e < 6; e++) {
                    uint32_t x = tv[sm__ed[e][0]], y = tv[sm__ed[e][1]];
                    if (!((x == a && y == b) || (x == b && y == a)))
                        continue;
                    if (sm__grow((void **)&fan, &capfan, k + 1, sizeof *fan, 0)) {
                        myoom = 1;
                        break;
                    }
                    fan[k].a = a;
                    fan[k].b = b;
                    fan[k].c = tv[sm__ed[e][2]];
                    fan[k].d = tv[sm__ed[e][3]];
                    fan[k].angle = V->dih[6 * (size_t)la->a[j] + (size_t)e];
                    sum += fan[k].angle;
                    k++;
                }
            }
            if (!myoom && k >= 2 && sm__edge_wedges_overlap(m, fan, k, sum))
                efold[i] = 1;
        }
        sm_free(fan);
        if (myoom) {
#pragma omp atomic write
            oom = 1;
        }
    }
    if (oom)
        goto done;
    for (size_t i = 0; i < nde; i++) {
        sm__hkey key = sm__key2(dedges[2 * i], dedges[2 * i + 1]);
        if (efold[i]) {
            if (sm__hput(&V->folded, key, 1))
                goto done;
        } else {
            sm__hdel(&V->folded, key);
        }
    }
    dfold = 0; /* the change of the folded-point count */
#pragma omp parallel for schedule(dynamic, 256) reduction(+ : dfold)
    for (size_t i = 0; i < ndp; i++) {
        uint32_t v = dpts[i];
        double solid = 0;
        const sm__vec *lv = &V->ptets[v];
        unsigned char fold;
        for (uint32_t j = 0; j < lv->n; j++) {
            const uint32_t *tv = V->tet + 4 * (size_t)lv->a[j];
            const double *dh = V->dih + 6 * (size_t)lv->a[j];
            if (!sm__first_occurrence(V, lv, j))
                continue;
            for (int c = 0; c < 4; c++) {
                double sum = 0;
                if (tv[c] != v)
                    continue;
                for (int e = 0; e < 6; e++)
                    if (sm__ed[e][0] == c || sm__ed[e][1] == c)
                        sum += dh[e];
                solid += sum - M_PI;
            }
        }
        fold = (unsigned char)(solid > 4 * M_PI * (1 + 1e-7));
        dfold += (long long)fold - (long long)V->pfold[v];
        V->pfold[v] = fold;
    }
    V->nfoldp = (size_t)((long long)V->nfoldp + dfold);

    /* 7. components of the boundary (when it changed) and their winding numbers */
    if (V->topo_changed) {
        if (sm__grow((void **)&V->parent, &V->capparent, V->nf ? V->nf : 1, sizeof(uint32_t), 0))
            goto done;
        for (size_t r = 0; r < V->nf; r++)
            V->parent[r] = (uint32_t)r;
        for (size_t e = 0; e < V->nel; e++) {
            const sm__vec *l = &V->elist[e];
            for (uint32_t j = 1; j < l->n; j++) {
                uint32_t x = sm_uf_find(V->parent, l->a[j]), y = sm_uf_find(V->parent, l->a[0]);
                if (x != y)
                    V->parent[x] = y;
            }
        }
        /* seed: the face with the smallest sorted key, as the full check takes them */
        V->comps.n = 0;
        for (size_t r = 0; r < V->nf; r++) {
            uint32_t root;
            if (!V->f[r].alive)
                continue;
            root = sm_uf_find(V->parent, (uint32_t)r);
            if (root == r) {
                if (sm__vec_push(&V->comps, (uint32_t)r))
                    goto done;
            }
        }
        /* seeds[root] computed below through a pass over the records */
        V->topo_changed = 0;
    }
    res->boundary_components = V->comps.n;
    {
        /* seed per component: min key among its records */
        uint32_t *seed = NULL;
        size_t nc = V->comps.n;
        if (nc) {
            seed = sm_malloc_array(V->nf, sizeof(uint32_t));
            if (!seed)
                goto done;
            for (size_t c = 0; c < nc; c++)
                seed[V->comps.a[c]] = V->comps.a[c];
            for (size_t r = 0; r < V->nf; r++) {
                uint32_t root;
                if (!V->f[r].alive)
                    continue;
                root = sm_uf_find(V->parent, (uint32_t)r);
                if (sm__less3(V->f[r].s, V->f[seed[root]].s))
                    seed[root] = (uint32_t)r;
            }
        }
        for (size_t c = 0; c < nc; c++) {
            uint32_t root = V->comps.a[c], sd = seed[root];
            const sm__frec *S = &V->f[sd];
            double q[3], wind = 0;
            sm__windslot *W = NULL;
            if (!sm__wind_point(m, S, q))
                continue;
            /* the first components keep their faces' solid angles while their seed stays */
            if (c < SM__WIND_CACHE) {
                W = &V->wind[c];
                if (W->seed != sd || W->seedver != S->ver) {
                    W->seed = sd;
                    W->seedver = S->ver;
                    W->sumround = 0;
                    if (W->cap)
                        memset(W->cver, 0, W->cap * sizeof(uint32_t));
                }
            }
            if (W && W->cap < V->nf) {
                size_t c1 = W->cap, c2 = W->cap, c3 = W->cap;
                if (sm__grow((void **)&W->contrib, &c1, V->nf, sizeof(double), 1) ||
                    sm__grow((void **)&W->cver, &c2, V->nf, sizeof(uint32_t), 1) ||
                    sm__grow((void **)&W->in, &c3, V->nf, 1, 1)) {
                    sm_free(seed);
                    goto done;
                }
                W->cap = c1;
            }
            if (W && W->sumround && W->sumround + 1 == V->round) {
                /* the seed as in the check before, which left the sum: only the records
                 * this check changed or removed (their versions are new) are summed anew */
                for (int pass = 0; pass < 2; pass++) {
                    const uint32_t *list = pass ? rrec : drec;
                    size_t n = pass ? nrr : ndr;
                    for (size_t i = 0; i < n; i++) {
                        uint32_t r = list[i];
                        const sm__frec *F = &V->f[r];
                        if (W->in[r]) {
                            W->sum -= W->contrib[r];
                            W->in[r] = 0;
                        }
                        if (!F->alive || r == sd)
                            continue;
                        if (W->cver[r] != F->ver) {
                            W->contrib[r] = sm__solid_angle(q, m->p + 3 * (size_t)F->v[0],
                                                            m->p + 3 * (size_t)F->v[1],
                                                            m->p + 3 * (size_t)F->v[2]);
                            W->cver[r] = F->ver;
                        }
                        W->sum += W->contrib[r];
                        W->in[r] = 1;
                    }
                }
                wind = W->sum;
            } else {
                for (size_t r = 0; r < V->nf; r++) {
                    const sm__frec *F = &V->f[r];
                    if (W)
                        W->in[r] = 0;
                    if (!F->alive || r == sd)
                        continue;
                    if (W) {
                        if (W->cver[r] != F->ver) {
                            W->contrib[r] = sm__solid_angle(q, m->p + 3 * (size_t)F->v[0],
                                                            m->p + 3 * (size_t)F->v[1],
                                                            m->p + 3 * (size_t)F->v[2]);
                            W->cver[r] = F->ver;
                        }
                        wind += W->contrib[r];
                        W->in[r] = 1;
                    } else {
                        wind += sm__solid_angle(q, m->p + 3 * (size_t)F->v[0],
                                                m->p + 3 * (size_t)F->v[1],
                                                m->p + 3 * (size_t)F->v[2]);
                    }
                }
            }
            if (W) {
                W->sum = wind;
                W->sumround = V->round;
            }
            wind = wind / (4.0 * M_PI) - 0.5;
            if (fabs(wind) < 0.5)
                continue;
            res->wrapped_components++;
            /* flag 2 where no local check flagged (see sm__check_winding) */
            if (bad_point)
                for (size_t r = 0; r < V->nf; r++)
                    if (V->f[r].alive && sm_uf_find(V->parent, (uint32_t)r) == root)
                        for (int k = 0; k < 3; k++)
                            if (V->f[r].v[k] >= m->nsurf && !bad_point[V->f[r].v[k]])
                                bad_point[V->f[r].v[k]] = 2;
        }
        sm_free(seed);
    }

    /* 8. the result */
    res->boundary_faces = V->nalive;
    res->inverted_tets = V->ninv;
    res->flat_tets = V->nflat;
    res->crossing_pairs = V->pairs;
    res->nonmanifold_faces = V->nonman.n;
    res->folded_edges = V->folded.n;
    res->folded_points = V->nfoldp;
    {
        size_t out = 0;
        int first = 1;
        if (V->pairs)
            for (size_t r = 0; r < V->nf; r++) {
                const sm__frec *F = &V->f[r];
                if (!F->alive || !F->part.n)
                    continue;
                for (uint32_t j = 0; j < F->part.n; j++) {
                    const sm__frec *G = &V->f[F->part.a[j]];
                    if (F->part.a[j] < r)
                        continue;
                    if (first) {
                        for (int k = 0; k < 3; k++)
                            res->first_crossing[k] = (m->p[3 * (size_t)F->v[0] + (size_t)k] +
                                                      m->p[3 * (size_t)G->v[0] + (size_t)k]) * 0.5;
                        first = 0;
                    }
                    if (pairs_out && out < max_pairs) {
                        pairs_out[2 * out] = F->tet;
                        pairs_out[2 * out + 1] = G->tet;
                        out++;
                    }
                }
                if (bad_point)
                    for (int c = 0; c < 3; c++)
                        if (F->v[c] >= m->nsurf)
                            bad_point[F->v[c]] = 1;
            }
    }
    if (bad_point) {
        if (V->ninv + V->nflat)
            for (size_t k = 0; k < m->ntet; k++)
                if (V->inv[k] || V->flat[k])
                    for (int j = 0; j < 4; j++)
                        if (V->tet[4 * k + (size_t)j] >= m->nsurf)
                            bad_point[V->tet[4 * k + (size_t)j]] = 1;
        if (V->folded.n)
            for (size_t i = 0; i < V->folded.cap; i++)
                if (V->folded.used[i]) {
                    uint32_t a = (uint32_t)V->folded.k[i].a, b = (uint32_t)V->folded.k[i].b;
                    if (a >= m->nsurf) bad_point[a] = 1;
                    if (b >= m->nsurf) bad_point[b] = 1;
                }
        if (V->nfoldp)
            for (size_t v = m->nsurf; v < m->np; v++)
                if (V->pfold[v])
                    bad_point[v] = 1;
    }
    st = SM_OK;
done:
    sm_free(changed);
    sm_free(moved);
    sm_free(dpts);
    sm_free(found);
    sm_free(dedges);
    sm_free(dfaces);
    sm_free(fcount);
    sm_free(drec);
    sm_free(rrec);
    sm_free(efold);
    if (st != SM_OK)
        sm__validator_clear(V); /* the state may be half updated: the next check starts over */
    return st;
}
