/* shellmesh: signed distance field of a triangle mesh on a cubic grid (report section 2).
 * Exact point-triangle distances in a band around every triangle, closest-triangle ids spread
 * by axis-wise fast sweeps, then refined to a fixpoint (26 neighbours + descent over the mesh
 * to a local minimum of the distance); the sign comes from sdf_sign.c. */
#include "sdf.h"
#include "vec3.h"
#include "alloc.h"
#include "sdf_internal.h"
#include <float.h>
#include <math.h>
#include <omp.h>
#include <stdatomic.h>
#include <string.h>

#define SDF_BAND 2.0     /* exact distances at nodes within this many cells of a tri's bbox */
#define SDF_SLAB 4       /* z-slab thickness (nodes) of the parallel band pass */
#define SDF_ROUNDS 2     /* rounds of x, y, z sweeps */
#define SDF_MAX_REFINE 16 /* refinement passes; a fixpoint is usually reached in 3-6 */

/* tri[] entries: triangle id in the low 28 bits, closest feature (FEAT_*) in bits 28..30;
 * -1 = no triangle yet. */
#define SDF_MAX_TRIS 0x0FFFFFFF
#define TRI_ID(x) ((int32_t)((uint32_t)(x) & 0x0FFFFFFFu))
#define TRI_FEAT(x) ((int)(((uint32_t)(x) >> 28) & 7u))
#define TRI_PACK(id, f) ((int32_t)((uint32_t)(id) | ((uint32_t)(f) << 28)))

/* Triangle prepared for repeated distance queries: a, edges ab, ac, their dot products and
 * the unit normal; degenerate (collinear) triangles fall back to their three edges. */
typedef struct sdf_tri {
    double a[3], ab[3], ac[3], n[3];
    double abab, abac, acac;
    int degenerate;
} sdf_tri;

void sm_sdf_opts_default(sm_sdf_opts *o)
{
    o->resolution = 128;
    o->padding = 3;
    o->sign = SM_SIGN_AUTO;
    o->threads = 0;
    o->outside = -1.0;
}

static void tri_prepare(sdf_tri *t, const double a[3], const double b[3], const double c[3])
{
    double nn;
    int k;
    for (k = 0; k < 3; k++) {
        t->a[k] = a[k];
        t->ab[k] = b[k] - a[k];
        t->ac[k] = c[k] - a[k];
    }
    t->n[0] = t->ab[1] * t->ac[2] - t->ab[2] * t->ac[1];
    t->n[1] = t->ab[2] * t->ac[0] - t->ab[0] * t->ac[2];
    t->n[2] = t->ab[0] * t->ac[1] - t->ab[1] * t->ac[0];
    t->abab = sm_dot3(t->ab, t->ab);
    t->abac = sm_dot3(t->ab, t->ac);
    t->acac = sm_dot3(t->ac, t->ac);
    nn = sm_dot3(t->n, t->n);
    /* sin^2 of the angle at a below 1e-18: the region tests below would divide by ~0 */
    t->degenerate = !(nn > 1e-18 * t->abab * t->acac) || t->abab == 0.0 || t->acac == 0.0;
    if (!t->degenerate) {
        double s = 1.0 / sqrt(nn);
        for (k = 0; k < 3; k++)
            t->n[k] *= s;
    }
}

/* Squared distance from p to segment p0 + s * e, s in [0, 1]. */
static double seg_dist2(const double p[3], const double p0[3], const double e[3])
{
    double w[3] = {p[0] - p0[0], p[1] - p0[1], p[2] - p0[2]};
    double ee = sm_dot3(e, e), s = 0.0, d[3];
    if (ee > 0.0) {
        s = sm_dot3(w, e) / ee;
        s = s < 0.0 ? 0.0 : s > 1.0 ? 1.0 : s;
    }
    d[0] = w[0] - s * e[0];
    d[1] = w[1] - s * e[1];
    d[2] = w[2] - s * e[2];
    return sm_dot3(d, d);
}

static double tri_dist2_degenerate(const sdf_tri *t, const double p[3])
{
    double b[3], bc[3], d, best;
    int k;
    for (k = 0; k < 3; k++) {
        b[k] = t->a[k] + t->ab[k];
        bc[k] = t->ac[k] - t->ab[k];
    }
    best = seg_dist2(p, t->a, t->ab);
    d = seg_dist2(p, t->a, t->ac);
    if (d < best)
        best = d;
    d = seg_dist2(p, b, bc);
    return d < best ? d : best;
}

/* Closest-feature regions by the signs of the projections of p onto the edges (Voronoi
 * regions of vertices, edges and face); only the two dot products d1, d2 depend on p. */
enum { FEAT_FACE, FEAT_A, FEAT_B, FEAT_C, FEAT_AB, FEAT_AC, FEAT_BC, FEAT_ANY };

static inline double tri_dist2_feat(const sdf_tri *t, const double p[3], int *feat)
{
    double ap[3], d1, d2, d3, d4, d5, d6, va, vb, vc, s, q[3];
    if (t->degenerate) {
        *feat = FEAT_ANY;
        return tri_dist2_degenerate(t, p);
    }
    ap[0] = p[0] - t->a[0];
    ap[1] = p[1] - t->a[1];
    ap[2] = p[2] - t->a[2];
    d1 = sm_dot3(t->ab, ap);
    d2 = sm_dot3(t->ac, ap);
    if (d1 <= 0.0 && d2 <= 0.0) {                    /* vertex a */
        *feat = FEAT_A;
        return sm_dot3(ap, ap);
    }
    d3 = d1 - t->abab;                               /* ab . (p - b) */
    d4 = d2 - t->abac;                               /* ac . (p - b) */
    if (d3 >= 0.0 && d4 <= d3) {                     /* vertex b */
        *feat = FEAT_B;
        q[0] = ap[0] - t->ab[0];
        q[1] = ap[1] - t->ab[1];
        q[2] = ap[2] - t->ab[2];
        return sm_dot3(q, q);
    }
    vc = d1 * d4 - d3 * d2;
    if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) {       /* edge ab */
        *feat = FEAT_AB;
        s = d1 / (d1 - d3);
        q[0] = ap[0] - s * t->ab[0];
        q[1] = ap[1] - s * t->ab[1];
        q[2] = ap[2] - s * t->ab[2];
        return sm_dot3(q, q);
    }
    d5 = d1 - t->abac;                               /* ab . (p - c) */
    d6 = d2 - t->acac;                               /* ac . (p - c) */
    if (d6 >= 0.0 && d5 <= d6) {                     /* vertex c */
        *feat = FEAT_C;
        q[0] = ap[0] - t->ac[0];
        q[1] = ap[1] - t->ac[1];
        q[2] = ap[2] - t->ac[2];
        return sm_dot3(q, q);
    }
    vb = d5 * d2 - d1 * d6;
    if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) {       /* edge ac */
        *feat = FEAT_AC;
        s = d2 / (d2 - d6);
        q[0] = ap[0] - s * t->ac[0];
        q[1] = ap[1] - s * t->ac[1];
        q[2] = ap[2] - s * t->ac[2];
        return sm_dot3(q, q);
    }
    va = d3 * d6 - d5 * d4;
    if (va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0) { /* edge bc */
        *feat = FEAT_BC;
        s = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        q[0] = ap[0] - t->ab[0] - s * (t->ac[0] - t->ab[0]);
        q[1] = ap[1] - t->ab[1] - s * (t->ac[1] - t->ab[1]);
        q[2] = ap[2] - t->ab[2] - s * (t->ac[2] - t->ab[2]);
        return sm_dot3(q, q);
    }
    *feat = FEAT_FACE;
    s = sm_dot3(t->n, ap);                              /* face */
    return s * s;
}

static inline double tri_dist2(const sdf_tri *t, const double p[3])
{
    int feat;
    return tri_dist2_feat(t, p, &feat);
}

double sm__point_tri_dist2(const double p[3], const double a[3], const double b[3],
                           const double c[3])
{
    sdf_tri t;
    tri_prepare(&t, a, b, c);
    return tri_dist2(&t, p);
}

static sm_status validate_opts(const sm_sdf_opts *o, sm_report *r)
{
    if (o->resolution < 8 || o->resolution > 512) {
        sm_report_error(r, "sdf: resolution %d out of range 8..512", o->resolution);
        return SM_EINVAL;
    }
    if (o->padding < 0 || o->resolution - 2 * o->padding < 2) {
        sm_report_error(r, "sdf: padding %d out of range 0..%d for resolution %d (at least "
                        "2 cells must span the mesh)", o->padding, (o->resolution - 2) / 2,
                        o->resolution);
        return SM_EINVAL;
    }
    if (o->sign != SM_SIGN_AUTO && o->sign != SM_SIGN_PARITY && o->sign != SM_SIGN_WINDING) {
        sm_report_error(r, "sdf: sign mode %d unknown (0 = auto, 1 = parity, 2 = winding)",
                        (int)o->sign);
        return SM_EINVAL;
    }
    if (o->threads < 0 || o->threads > 1024) {
        sm_report_error(r, "sdf: threads %d out of range 0..1024 (0 = default)", o->threads);
        return SM_EINVAL;
    }
    return SM_OK;
}

static sm_status validate_mesh(const sm_mesh *m, sm_report *r)
{
    size_t i;
    if (m->nt == 0 || m->nv == 0) {
        sm_report_error(r, "sdf: mesh has no triangles");
        return SM_EEMPTY;
    }
    if (m->nt > (size_t)SDF_MAX_TRIS) {
        sm_report_error(r, "sdf: %zu triangles exceed the limit of %d", m->nt, SDF_MAX_TRIS);
        return SM_ELIMIT;
    }
    for (i = 0; i < 3 * m->nv; i++)
        if (!isfinite(m->v[i])) {
            sm_report_error(r, "sdf: vertex %zu has a non-finite coordinate", i / 3);
            return SM_ENONFINITE;
        }
    for (i = 0; i < 3 * m->nt; i++)
        if (m->t[i] >= m->nv) {
            sm_report_error(r, "sdf: triangle %zu references vertex %u of %zu", i / 3,
                            (unsigned)m->t[i], m->nv);
            return SM_EINDEX;
        }
    return SM_OK;
}

/* Grid placement: cubic cells of size h = longest extent / (N - 2 padding); the mesh is
 * centred on every axis. Fails if the mesh has no extent at all. */
static sm_status grid_place(const sm_mesh *m, const sm_sdf_opts *o, sm_grid *g, sm_report *r)
{
    double lo[3], hi[3], ext[3], L = 0.0;
    int a, longest = 0, n[3];
    sm_mesh_bbox(m, lo, hi);
    for (a = 0; a < 3; a++) {
        ext[a] = hi[a] - lo[a];
        if (ext[a] > L) {
            L = ext[a];
            longest = a;
        }
    }
    if (!(L > 0.0) || !isfinite(L)) {
        sm_report_error(r, "sdf: mesh bounding box has %s extent", L > 0.0 ? "infinite" : "zero");
        return SM_EDEGENERATE;
    }
    g->h = L / (double)(o->resolution - 2 * o->padding);
    for (a = 0; a < 3; a++) {
        int cells;
        if (a == longest) {
            cells = o->resolution;
        } else {
            cells = (int)ceil(ext[a] / g->h - 1e-9) + 2 * o->padding;
            if (cells < 1)
                cells = 1;
            if (cells > o->resolution)
                cells = o->resolution;
        }
        n[a] = cells + 1;
        g->origin[a] = 0.5 * (lo[a] + hi[a]) - 0.5 * cells * g->h;
    }
    g->nx = n[0];
    g->ny = n[1];
    g->nz = n[2];
    return SM_OK;
}

/* Mesh adjacency for the descent: triangles around each vertex (CSR) and the triangle across
 * each edge k = (v_k, v_k+1): -1 on a boundary edge, -2 on a non-manifold edge. */
typedef struct sdf_adj {
    size_t *voff;    /* nv + 1 */
    int32_t *vtri;   /* 3 nt */
    int32_t *eadj;   /* 3 nt */
} sdf_adj;

static void adj_free(sdf_adj *A)
{
    sm_free(A->voff);
    sm_free(A->vtri);
    sm_free(A->eadj);
    A->voff = NULL;
    A->vtri = NULL;
    A->eadj = NULL;
}

static int tri_has(const uint32_t *tv, uint32_t v)
{
    return tv[0] == v || tv[1] == v || tv[2] == v;
}

static sm_status adj_build(const sm_mesh *m, sdf_adj *A)
{
    size_t *fill = NULL, i;
    sm_status st = SM_ENOMEM;
    A->voff = sm_calloc_array(m->nv + 1, sizeof *A->voff);
    A->vtri = sm_malloc_array(m->nt, 3 * sizeof *A->vtri);
    A->eadj = sm_malloc_array(m->nt, 3 * sizeof *A->eadj);
    fill = sm_malloc_array(m->nv + 1, sizeof *fill);
    if (!A->voff || !A->vtri || !A->eadj || !fill)
        goto done;
    for (i = 0; i < 3 * m->nt; i++)
        A->voff[m->t[i] + 1]++;
    for (i = 0; i < m->nv; i++)
        A->voff[i + 1] += A->voff[i];
    memcpy(fill, A->voff, (m->nv + 1) * sizeof *fill);
    for (i = 0; i < 3 * m->nt; i++)
        A->vtri[fill[m->t[i]]++] = (int32_t)(i / 3);
    for (i = 0; i < 3 * m->nt; i++) {
        size_t t = i / 3, e;
        uint32_t a = m->t[i], b = m->t[3 * t + (i % 3 + 1) % 3];
        int32_t found = -1;
        for (e = A->voff[a]; e < A->voff[a + 1]; e++) {
            int32_t u = A->vtri[e];
            if ((size_t)u == t || !tri_has(m->t + 3 * (size_t)u, b))
                continue;
            found = found == -1 ? u : -2;
        }
        A->eadj[i] = found;
    }
    st = SM_OK;
done:
    sm_free(fill);
    if (st != SM_OK)
        adj_free(A);
    return st;
}

/* Packed tri[] entry with a canonical triangle for vertex and edge features: every triangle
 * around v (or on edge e) is equally near when v (a point of e) is the closest point, and one
 * id for them keeps neighbouring nodes agreeing (fewer re-evaluations). The stored distance
 * stays that to v (e); the descent re-checks all triangles around the feature. */
static inline int32_t tri_canon(const sm_mesh *m, const sdf_adj *A, int32_t t, int f)
{
    if (f >= FEAT_A && f <= FEAT_C) {
        uint32_t v = m->t[3 * (size_t)t + (size_t)(f - FEAT_A)];
        int32_t u = A->vtri[A->voff[v]];
        const uint32_t *uv = m->t + 3 * (size_t)u;
        return TRI_PACK(u, FEAT_A + (uv[0] == v ? 0 : uv[1] == v ? 1 : 2));
    }
    if (f >= FEAT_AB && f <= FEAT_BC) {
        static const int edge_of[3] = {0, 2, 1};            /* FEAT_AB, AC, BC -> edge k */
        static const int feat_of[3] = {FEAT_AB, FEAT_BC, FEAT_AC};
        int k = edge_of[f - FEAT_AB], kk;
        int32_t u = A->eadj[3 * (size_t)t + (size_t)k];
        if (u >= 0 && u < t) {
            const uint32_t *tv = m->t + 3 * (size_t)t, *uv = m->t + 3 * (size_t)u;
            uint32_t a = tv[k], b = tv[(k + 1) % 3];
            for (kk = 0; kk < 3; kk++) {
                uint32_t x = uv[kk], y = uv[(kk + 1) % 3];
                if ((x == a && y == b) || (x == b && y == a))
                    return TRI_PACK(u, feat_of[kk]);
            }
        }
    }
    return TRI_PACK(t, f);
}

static inline size_t node_index(const sm__sdf_ctx *c, int i, int j, int k)
{
    return (size_t)i + (size_t)c->nx * ((size_t)j + (size_t)c->ny * (size_t)k);
}

static void tri_node_range(const sm__sdf_ctx *c, size_t t, int lo[3], int hi[3])
{
    const uint32_t *ti = c->m->t + 3 * t;
    int a, n[3] = {c->nx, c->ny, c->nz};
    for (a = 0; a < 3; a++) {
        double x0 = c->v[3 * ti[0] + (size_t)a], x1 = c->v[3 * ti[1] + (size_t)a];
        double x2 = c->v[3 * ti[2] + (size_t)a];
        double mn = fmin(x0, fmin(x1, x2)) - SDF_BAND, mx = fmax(x0, fmax(x1, x2)) + SDF_BAND;
        lo[a] = mn <= 0.0 ? 0 : (int)ceil(mn);
        hi[a] = mx >= (double)(n[a] - 1) ? n[a] - 1 : (int)floor(mx);
    }
}

/* Stage 1: exact distances at every node of each triangle's grown bbox. Triangles are bucketed
 * into z-slabs; each thread owns whole slabs, so no two threads write the same node. */
static sm_status band_stage(sm__sdf_ctx *c, const sdf_tri *T, const sdf_adj *A)
{
    size_t nslab = ((size_t)c->nz + SDF_SLAB - 1) / SDF_SLAB, t, total = 0, s;
    size_t *start = NULL, *fill = NULL;
    int32_t *list = NULL;
    atomic_int stop = 0;
    sm_status st = SM_OK;
    int lo[3], hi[3];
    long ls;

    start = sm_calloc_array(nslab + 1, sizeof *start);
    fill = sm_calloc_array(nslab + 1, sizeof *fill);
    if (!start || !fill) {
        st = SM_ENOMEM;
        goto done;
    }
    for (t = 0; t < c->m->nt; t++) {
        tri_node_range(c, t, lo, hi);
        if (lo[0] > hi[0] || lo[1] > hi[1] || lo[2] > hi[2])
            continue;
        for (s = (size_t)lo[2] / SDF_SLAB; s <= (size_t)hi[2] / SDF_SLAB; s++)
            start[s + 1]++;
    }
    for (s = 0; s < nslab; s++)
        start[s + 1] += start[s];
    total = start[nslab];
    list = sm_malloc_array(total, sizeof *list);
    if (!list) {
        st = SM_ENOMEM;
        goto done;
    }
    memcpy(fill, start, (nslab + 1) * sizeof *fill);
    for (t = 0; t < c->m->nt; t++) {
        tri_node_range(c, t, lo, hi);
        if (lo[0] > hi[0] || lo[1] > hi[1] || lo[2] > hi[2])
            continue;
        for (s = (size_t)lo[2] / SDF_SLAB; s <= (size_t)hi[2] / SDF_SLAB; s++)
            list[fill[s]++] = (int32_t)t;
    }

#pragma omp parallel for schedule(dynamic, 1) num_threads(c->threads)
    for (ls = 0; ls < (long)nslab; ls++) {
        int k0 = (int)ls * SDF_SLAB, k1 = k0 + SDF_SLAB - 1;
        size_t e;
        if (atomic_load(&stop) || sm_progress_canceled(c->p)) {
            atomic_store(&stop, 1);
            continue;
        }
        if (k1 > c->nz - 1)
            k1 = c->nz - 1;
        for (e = start[ls]; e < start[ls + 1]; e++) {
            int32_t tt = list[e];
            const sdf_tri *tr = T + tt;
            int blo[3], bhi[3], i, j, k;
            tri_node_range(c, (size_t)tt, blo, bhi);
            if (blo[2] < k0)
                blo[2] = k0;
            if (bhi[2] > k1)
                bhi[2] = k1;
            for (k = blo[2]; k <= bhi[2]; k++)
                for (j = blo[1]; j <= bhi[1]; j++) {
                    size_t row = node_index(c, 0, j, k);
                    double p[3];
                    p[1] = j;
                    p[2] = k;
                    for (i = blo[0]; i <= bhi[0]; i++) {
                        float fd;
                        int f;
                        p[0] = i;
                        fd = (float)tri_dist2_feat(tr, p, &f);
                        if (fd < c->d2[row + (size_t)i]) {
                            c->d2[row + (size_t)i] = fd;
                            c->tri[row + (size_t)i] = tri_canon(c->m, A, tt, f);
                        }
                    }
                }
        }
    }
    if (atomic_load(&stop))
        st = SM_ECANCELED;
done:
    sm_free(start);
    sm_free(fill);
    sm_free(list);
    return st;
}

/* Node q takes neighbour nb's closest triangle if it is nearer to q than q's own. Band nodes
 * are exact already. Distances are compared as stored (float), so ties cannot flip. */
static inline void relax(const sm__sdf_ctx *c, const sdf_tri *T, const sdf_adj *A, size_t q,
                         size_t nb, const double p[3])
{
    int32_t t = c->tri[nb];
    float d, dq = c->d2[q], dn = c->d2[nb];
    int f;
    if (t < 0 || t == c->tri[q] || dq <= (float)(SDF_BAND * SDF_BAND))
        return;     /* nothing new (same triangle and feature), or q is final */
    if (dn > dq) {
        /* nb's triangle is at least d(nb) - 1 from q (nb is one cell away): when that is
         * beyond q's own distance (with a margin for the float storage), it cannot win */
        float s = sqrtf(dq) + 1.0f;
        if (dn > s * s * 1.0001f + 1e-6f)
            return;
    }
    t = TRI_ID(t);
    d = (float)tri_dist2_feat(T + t, p, &f);
    if (d < c->d2[q]) {
        c->d2[q] = d;
        c->tri[q] = tri_canon(c->m, A, t, f);
    }
}

/* One axis-wise sweep pass (forward then backward along axis). Rows along x are independent;
 * the y pass works on whole z-planes and the z pass on whole y-planes, so every thread owns
 * the nodes it writes and memory is walked x-fastest. */
static sm_status sweep_pass(sm__sdf_ctx *c, const sdf_tri *T, const sdf_adj *A, int axis)
{
    atomic_int stop = 0;
    long outer = axis == 0 ? (long)c->ny * c->nz : axis == 1 ? c->nz : c->ny;
    long o;
#pragma omp parallel for schedule(dynamic, 1) num_threads(c->threads)
    for (o = 0; o < outer; o++) {
        double p[3];
        int i, j, k;
        if (atomic_load(&stop) || sm_progress_canceled(c->p)) {
            atomic_store(&stop, 1);
            continue;
        }
        if (axis == 0) {
            size_t row;
            j = (int)(o % c->ny);
            k = (int)(o / c->ny);
            row = node_index(c, 0, j, k);
            p[1] = j;
            p[2] = k;
            for (i = 1; i < c->nx; i++) {
                p[0] = i;
                relax(c, T, A, row + (size_t)i, row + (size_t)i - 1, p);
            }
            for (i = c->nx - 2; i >= 0; i--) {
                p[0] = i;
                relax(c, T, A, row + (size_t)i, row + (size_t)i + 1, p);
            }
        } else if (axis == 1) {
            size_t stride = (size_t)c->nx;
            k = (int)o;
            p[2] = k;
            for (j = 1; j < c->ny; j++) {
                size_t row = node_index(c, 0, j, k);
                p[1] = j;
                for (i = 0; i < c->nx; i++) {
                    p[0] = i;
                    relax(c, T, A, row + (size_t)i, row + (size_t)i - stride, p);
                }
            }
            for (j = c->ny - 2; j >= 0; j--) {
                size_t row = node_index(c, 0, j, k);
                p[1] = j;
                for (i = 0; i < c->nx; i++) {
                    p[0] = i;
                    relax(c, T, A, row + (size_t)i, row + (size_t)i + stride, p);
                }
            }
        } else {
            size_t stride = (size_t)c->nx * (size_t)c->ny;
            j = (int)o;
            p[1] = j;
            for (k = 1; k < c->nz; k++) {
                size_t row = node_index(c, 0, j, k);
                p[2] = k;
                for (i = 0; i < c->nx; i++) {
                    p[0] = i;
                    relax(c, T, A, row + (size_t)i, row + (size_t)i - stride, p);
                }
            }
            for (k = c->nz - 2; k >= 0; k--) {
                size_t row = node_index(c, 0, j, k);
                p[2] = k;
                for (i = 0; i < c->nx; i++) {
                    p[0] = i;
                    relax(c, T, A, row + (size_t)i, row + (size_t)i + stride, p);
                }
            }
        }
    }
    return atomic_load(&stop) ? SM_ECANCELED : SM_OK;
}

/* 1 if vertex v of triangle u is u's closest point to p (p in v's vertex region of u). */
static int vertex_closest(const sdf_tri *u, const uint32_t *uv, uint32_t v, const double p[3])
{
    double w[3], e1[3], e2[3];
    int k;
    if (u->degenerate)
        return 0;
    for (k = 0; k < 3; k++) {
        if (v == uv[0]) {
            e1[k] = u->ab[k];
            e2[k] = u->ac[k];
            w[k] = p[k] - u->a[k];
        } else if (v == uv[1]) {
            e1[k] = -u->ab[k];
            e2[k] = u->ac[k] - u->ab[k];
            w[k] = p[k] - u->a[k] - u->ab[k];
        } else {
            e1[k] = -u->ac[k];
            e2[k] = u->ab[k] - u->ac[k];
            w[k] = p[k] - u->a[k] - u->ac[k];
        }
    }
    return sm_dot3(w, e1) <= 0.0 && sm_dot3(w, e2) <= 0.0;
}

typedef struct descent {
    const sm__sdf_ctx *c;
    const sdf_tri *T;
    const double *p;
    double best;
    int32_t bt;
    int bfeat;
    int wide;
} descent;

static void try_tri(descent *D, int32_t u)
{
    const sdf_tri *tu = D->T + u;
    double d;
    int f;
    if (!tu->degenerate) {
        double s = tu->n[0] * (D->p[0] - tu->a[0]) + tu->n[1] * (D->p[1] - tu->a[1]) +
                   tu->n[2] * (D->p[2] - tu->a[2]);
        if (s * s >= D->best)
            return;     /* its plane is already farther */
    }
    d = tri_dist2_feat(tu, D->p, &f);
    if (d < D->best) {
        D->best = d;
        D->bt = u;
        D->bfeat = f;
    }
}

/* Triangles sharing edge k of t, the slow way (non-manifold edge). */
static void try_edge_scan(descent *D, const sdf_adj *A, int32_t t, int k)
{
    const uint32_t *tv = D->c->m->t + 3 * (size_t)t;
    uint32_t a = tv[k], b = tv[(k + 1) % 3];
    size_t e;
    for (e = A->voff[a]; e < A->voff[a + 1]; e++) {
        int32_t u = A->vtri[e];
        if (u != t && tri_has(D->c->m->t + 3 * (size_t)u, b))
            try_tri(D, u);
    }
}

/* Greedy descent to a local minimum of the distance from p to the surface, moving over the
 * triangles around the closest feature of the current triangle: across its edges for a face
 * point (a neighbour bent towards p may be nearer: p inside a convex part), across the edge
 * for an edge point, around the vertex for a vertex point (skipping triangles whose own
 * closest point is that vertex). Returns the final triangle; *best is its squared distance. */
static int32_t descend(const sm__sdf_ctx *c, const sdf_tri *T, const sdf_adj *A,
                       const double p[3], int32_t t, int feat0, double *best, int *feat_out,
                       int wide)
{
    descent D;
    D.wide = wide;
    static const int edge_of[7] = {-1, -1, -1, -1, 0, 2, 1}; /* FEAT_AB, AC, BC -> edge k */
    D.c = c;
    D.T = T;
    D.p = p;
    D.bt = t;
    D.best = *best;
    D.bfeat = feat0;
    for (;;) {
        const uint32_t *tv = c->m->t + 3 * (size_t)t;
        int feat = D.bfeat, k;
        if (feat == FEAT_FACE) {
            for (k = 0; k < 3; k++) {
                int32_t u = A->eadj[3 * (size_t)t + (size_t)k];
                if (u >= 0)
                    try_tri(&D, u);
                else if (u == -2)
                    try_edge_scan(&D, A, t, k);
            }
        } else if (feat >= FEAT_AB && feat <= FEAT_BC) {
            int32_t u;
            k = edge_of[feat];
            u = A->eadj[3 * (size_t)t + (size_t)k];
            try_tri(&D, t);     /* the stored distance may be that of the edge only */
            if (u >= 0)
                try_tri(&D, u);
            else if (u == -2)
                try_edge_scan(&D, A, t, k);
        } else {
            int a0 = feat == FEAT_ANY ? 0 : feat - FEAT_A, a1 = feat == FEAT_ANY ? 2 : a0, a;
            for (a = a0; a <= a1; a++) {
                uint32_t v = tv[a];
                size_t e;
                for (e = A->voff[v]; e < A->voff[v + 1]; e++) {
                    int32_t u = A->vtri[e];
                    if (feat == FEAT_ANY ? u == t
                                         : vertex_closest(T + u, c->m->t + 3 * (size_t)u, v, p))
                        continue;
                    try_tri(&D, u);
                }
            }
        }
        if (D.bt == t && D.bfeat == feat && D.wide) {
            /* a local minimum: in a medial zone, look once over the whole 1-ring of t too
             * (two local minima around one vertex can be within a fraction of a cell) */
            int a;
            for (a = 0; a < 3; a++) {
                uint32_t v = tv[a];
                size_t e;
                for (e = A->voff[v]; e < A->voff[v + 1]; e++) {
                    int32_t u = A->vtri[e];
                    const uint32_t *uv = c->m->t + 3 * (size_t)u;
                    if (u == t || (a > 0 && tri_has(uv, tv[0])) || (a > 1 && tri_has(uv, tv[1])) ||
                        vertex_closest(T + u, uv, v, p))
                        continue;
                    try_tri(&D, u);
                }
            }
        }
        if (D.bt == t && D.bfeat == feat)
            break;     /* no nearer triangle around the feature: a local minimum */
        t = D.bt;
    }
    *best = D.best;
    *feat_out = D.bfeat;
    return t;
}

/* One refinement step at node (i, j, k): try the distinct closest triangles of the 26
 * neighbours, descend from the best (always on the first pass, else only after a change).
 * Returns 1 if the node's triangle changed, after marking its neighbours dirty. */
static int refine_node(sm__sdf_ctx *c, const sdf_tri *T, const sdf_adj *A, uint8_t *dirty,
                       int i, int j, int k, int first)
{
    const float band2 = (float)(SDF_BAND * SDF_BAND);
    size_t q = node_index(c, i, j, k);
    int32_t t0 = c->tri[q], bt = TRI_ID(t0), cand[26];
    int interior = i > 0 && j > 0 && k > 0 && i < c->nx - 1 && j < c->ny - 1 && k < c->nz - 1;
    int nc = 0, x, bf = TRI_FEAT(t0), di, dj, dk;
    double p[3], best = c->d2[q];

    if (interior && first) {
        const ptrdiff_t sy = c->nx, sz = (ptrdiff_t)c->nx * c->ny;
        const int32_t *tq = c->tri + q;
        if (tq[-1] == t0 && tq[1] == t0 && tq[-sy] == t0 && tq[sy] == t0 && tq[-sz] == t0 &&
            tq[sz] == t0)
            interior = 2;   /* all 6 axis neighbours agree: see the descent below */
    }
    if (interior == 1) {
        /* distinct neighbour triangles other than ours, in one pass over the 26 (runs of
         * equal values are common: compare with the last one seen first) */
        const ptrdiff_t sy = c->nx, sz = (ptrdiff_t)c->nx * c->ny;
        const int32_t *tq = c->tri + q - 1;
        int32_t nb[27], diff[27], last = t0;
        int nd = 0;
        /* the 3 x 3 rows of the neighbourhood (the centre is t0 itself), then the values
         * that differ from ours, without branches */
        for (dk = -1; dk <= 1; dk++)
            for (dj = -1; dj <= 1; dj++)
                memcpy(nb + 3 * (3 * (dk + 1) + dj + 1), tq + dj * sy + dk * sz, 3 * sizeof *nb);
        for (x = 0; x < 27; x++) {
            diff[nd] = nb[x];
            nd += nb[x] != t0;
        }
        for (x = 0; x < nd; x++) {
            int32_t u = diff[x];
            int y;
            if (u == last)
                continue;
            last = u;
            u = TRI_ID(u);
            for (y = 0; y < nc && cand[y] != u; y++)
                ;
            if (y == nc)
                cand[nc++] = u;
        }
    } else if (interior == 0) {
        for (dk = k > 0 ? -1 : 0; dk <= (k < c->nz - 1 ? 1 : 0); dk++)
            for (dj = j > 0 ? -1 : 0; dj <= (j < c->ny - 1 ? 1 : 0); dj++)
                for (di = i > 0 ? -1 : 0; di <= (i < c->nx - 1 ? 1 : 0); di++) {
                    int32_t u = c->tri[node_index(c, i + di, j + dj, k + dk)];
                    int y;
                    if (u < 0 || u == t0)
                        continue;
                    u = TRI_ID(u);
                    for (y = 0; y < nc && cand[y] != u; y++)
                        ;
                    if (y == nc)
                        cand[nc++] = u;
                }
    }
    p[0] = i;
    p[1] = j;
    p[2] = k;
    for (x = 0; x < nc; x++) {
        int f;
        double d = tri_dist2_feat(T + cand[x], p, &f);
        if (d < best) {
            best = d;
            bt = cand[x];
            bf = f;
        }
    }
    {
        /* a neighbour's triangle sharing no vertex with ours marks a medial zone, where
         * distinct surface parts compete and the wider descent is worth its cost */
        const uint32_t *bv = c->m->t + 3 * (size_t)bt;
        int wide = 0, go;
        for (x = 0; x < nc && !wide; x++) {
            const uint32_t *uv = c->m->t + 3 * (size_t)cand[x];
            wide = !tri_has(uv, bv[0]) && !tri_has(uv, bv[1]) && !tri_has(uv, bv[2]);
        }
        /* first pass: descend except where all 6 axis neighbours share our triangle (there
         * the sweeps' answer stands: it is wrong at well under 0.1 % of such nodes, and then
         * by far less than the tolerance) or where the closest point is inside our face and
         * no neighbour's triangle is nearer or far away on the surface; later passes: only
         * after an improvement */
        go = best < (double)c->d2[q] || (first && interior != 2 && (wide || bf != FEAT_FACE));
        if (go)
            bt = descend(c, T, A, p, bt, bf, &best, &bf, wide);
    }
    /* compare as stored: ties between triangles sharing the closest vertex must not flip
     * back and forth through rounding */
    if (!((float)best < c->d2[q]))
        return 0;
    c->tri[q] = tri_canon(c->m, A, bt, bf);
    c->d2[q] = (float)best;
    for (dk = k > 0 ? -1 : 0; dk <= (k < c->nz - 1 ? 1 : 0); dk++)
        for (dj = j > 0 ? -1 : 0; dj <= (j < c->ny - 1 ? 1 : 0); dj++)
            for (di = i > 0 ? -1 : 0; di <= (i < c->nx - 1 ? 1 : 0); di++) {
                size_t nb = node_index(c, i + di, j + dj, k + dk);
                if ((di || dj || dk) && c->d2[nb] > band2 &&
                    (c->outside2 < 0 || (dirty[nb] & 2) || c->d2[nb] <= c->outside2))
                    dirty[nb] |= 1;
            }
    return 1;
}

/* Stage 3: label-correcting refinement to a fixpoint. Sweeps leave nodes whose closest
 * triangle lies in a Voronoi cell thinner than a cell (inside convex parts) or is reachable
 * only diagonally; refine_node() fixes those and re-queues the neighbours of changed nodes.
 * z-planes are processed in 3 colours (k mod 3), so a thread reads and marks only planes
 * that no other thread writes in the same phase. Band nodes are exact and never dirty.
 * *passes is the number of passes, -1 if SDF_MAX_REFINE passes did not reach the fixpoint. */
static sm_status refine_stage(sm__sdf_ctx *c, const sdf_tri *T, const sdf_adj *A,
                              uint8_t *dirty, int *passes)
{
    const float band2 = (float)(SDF_BAND * SDF_BAND);
    atomic_int stop = 0;
    int pass;
    long li;
    /* dirty: bit 0; bit 1 (set by the caller when outside2 >= 0): the node is inside */
#pragma omp parallel for schedule(static) num_threads(c->threads)
    for (li = 0; li < (long)c->nnodes; li++)
        dirty[li] = (uint8_t)((dirty[li] & 2) |
                              (c->d2[li] > band2 &&
                               (c->outside2 < 0 || (dirty[li] & 2) || c->d2[li] <= c->outside2)));
    for (pass = 0; pass < SDF_MAX_REFINE; pass++) {
        long changed = 0;
        int color;
        for (color = 0; color < 3; color++) {
            long k;
#pragma omp parallel for schedule(dynamic, 1) num_threads(c->threads) reduction(+ : changed)
            for (k = color; k < c->nz; k += 3) {
                int i, j;
                if (atomic_load(&stop) || sm_progress_canceled(c->p)) {
                    atomic_store(&stop, 1);
                    continue;
                }
                for (j = 0; j < c->ny; j++) {
                    const uint8_t *drow = dirty + node_index(c, 0, j, (int)k);
                    for (i = 0; i < c->nx; i++) {
                        if (!(drow[i] & 1))
                            continue;
                        dirty[node_index(c, i, j, (int)k)] &= 2;
                        changed += refine_node(c, T, A, dirty, i, j, (int)k, pass == 0);
                    }
                }
            }
        }
        if (atomic_load(&stop))
            return SM_ECANCELED;
        if (changed == 0)
            break;
    }
    *passes = pass < SDF_MAX_REFINE ? pass + 1 : -1;
    return SM_OK;
}

sm_status sm_sdf_build(const sm_mesh *m, const sm_sdf_opts *o, const sm_progress *p,
                       sm_grid **out, sm_report *r)
{
    sm_sdf_opts def;
    sm__sdf_ctx c;
    sm_grid *g = NULL;
    sdf_tri *T = NULL;
    sdf_adj A = {NULL, NULL, NULL};
    uint8_t *dirty = NULL;
    sm_status st;
    size_t i, n;
    int round, axis, passes = 0;
    long li;

    memset(&c, 0, sizeof c);
    if (out)
        *out = NULL;
    if (!m || !out) {
        sm_report_error(r, "sdf: NULL %s", !m ? "mesh" : "output pointer");
        return SM_EINVAL;
    }
    if (!o) {
        sm_sdf_opts_default(&def);
        o = &def;
    }
    if ((st = validate_opts(o, r)) != SM_OK || (st = validate_mesh(m, r)) != SM_OK)
        return st;
    sm_progress_update(p, "sdf", 0.0);
    if (sm_progress_canceled(p)) {
        st = SM_ECANCELED;
        goto done;
    }

    g = sm_calloc_array(1, sizeof *g);
    if (!g) {
        st = SM_ENOMEM;
        goto done;
    }
    if ((st = grid_place(m, o, g, r)) != SM_OK)
        goto done;
    n = (size_t)g->nx * (size_t)g->ny * (size_t)g->nz;
    c.m = m;
    c.nx = g->nx;
    c.ny = g->ny;
    c.nz = g->nz;
    c.nnodes = n;
    c.threads = o->threads > 0 ? o->threads : omp_get_max_threads();
    if (c.threads < 1)
        c.threads = 1;
    c.p = p;
    c.r = r;
    c.v = sm_malloc_array(m->nv, 3 * sizeof *c.v);
    T = sm_malloc_array(m->nt, sizeof *T);
    g->phi = c.d2 = sm_malloc_array(n, sizeof *c.d2);
    c.tri = sm_malloc_array(n, sizeof *c.tri);
    if (!c.v || !T || !c.d2 || !c.tri) {
        sm_report_error(r, "sdf: out of memory for a %d x %d x %d grid (%zu MB)", g->nx,
                        g->ny, g->nz, n * 9 / (1024 * 1024));
        st = SM_ENOMEM;
        goto done;
    }
    for (i = 0; i < m->nv; i++)
        for (axis = 0; axis < 3; axis++)
            c.v[3 * i + (size_t)axis] = (m->v[3 * i + (size_t)axis] - g->origin[axis]) / g->h;
#pragma omp parallel for schedule(static) num_threads(c.threads)
    for (li = 0; li < (long)m->nt; li++) {
        const uint32_t *ti = m->t + 3 * (size_t)li;
        tri_prepare(&T[li], c.v + 3 * (size_t)ti[0], c.v + 3 * (size_t)ti[1],
                    c.v + 3 * (size_t)ti[2]);
    }
    /* in slabs of 4 M nodes with a cancel check between them: at N = 512 the first touch of
     * the arrays alone takes seconds */
    for (size_t s0 = 0; s0 < n; s0 += (size_t)1 << 22) {
        long s1 = (long)(s0 + ((size_t)1 << 22) < n ? s0 + ((size_t)1 << 22) : n);
        if (sm_progress_canceled(p)) {
            st = SM_ECANCELED;
            goto done;
        }
#pragma omp parallel for schedule(static) num_threads(c.threads)
        for (li = (long)s0; li < s1; li++) {
            c.d2[li] = FLT_MAX;
            c.tri[li] = -1;
        }
    }
    sm_progress_update(p, "sdf", 0.05);

    if ((st = adj_build(m, &A)) != SM_OK)
        goto done;
    if ((st = band_stage(&c, T, &A)) != SM_OK)
        goto done;
    sm_progress_update(p, "sdf", 0.3);
    for (round = 0; round < SDF_ROUNDS; round++)
        for (axis = 0; axis < 3; axis++) {
            if ((st = sweep_pass(&c, T, &A, axis)) != SM_OK)
                goto done;
            sm_progress_update(p, "sdf", 0.3 + 0.3 * (3 * round + axis + 1) / (3.0 * SDF_ROUNDS));
        }
    dirty = sm_malloc_array(n, 1);
    if (!dirty) {
        st = SM_ENOMEM;
        goto done;
    }
    c.outside2 = o->outside < 0 ? -1.0f : (float)(o->outside * o->outside);
    c.sign_at = c.outside2 >= 0 ? 0.6 : 0.8;
    if (c.outside2 >= 0) {
        /* the sign first (it needs only the mesh): the refinement then skips the nodes out
         * there beyond o->outside cells. Inside nodes see only inside and band nodes (an
         * outside neighbour of an inside node is within a cell of the surface), so their
         * distances are those of the full refinement */
        st = sm__sdf_sign(&c, o->sign, dirty);
        if (st != SM_OK)
            goto done;
#pragma omp parallel for schedule(static) num_threads(c.threads)
        for (li = 0; li < (long)n; li++)
            dirty[li] = (uint8_t)(dirty[li] ? 2 : 0);
    } else {
        memset(dirty, 0, n);
    }
    if ((st = refine_stage(&c, T, &A, dirty, &passes)) != SM_OK)
        goto done;
    if (passes < 0)
        sm_report_warn(r, "sdf_refine_limit", 1, -1, "sdf: distance refinement stopped after "
                       "%d passes before reaching its fixpoint", SDF_MAX_REFINE);
    sm_progress_update(p, "sdf", 0.8);

    /* closest-triangle ids are dead from here: their storage holds the inside flags */
    if (c.outside2 >= 0) {
        uint8_t *in = (uint8_t *)c.tri;
#pragma omp parallel for schedule(static) num_threads(c.threads)
        for (li = 0; li < (long)n; li++)
            in[li] = (uint8_t)((dirty[li] >> 1) & 1);
    } else {
        st = sm__sdf_sign(&c, o->sign, (uint8_t *)c.tri);
    }
    sm_free(dirty);
    dirty = NULL;
    if (st != SM_OK)
        goto done;
    {
        const uint8_t *inside = (const uint8_t *)c.tri;
        double h = g->h;
#pragma omp parallel for schedule(static) num_threads(c.threads)
        for (li = 0; li < (long)n; li++) {
            double d = sqrt((double)c.d2[li]) * h;
            c.d2[li] = (float)(inside[li] ? -d : d);
        }
    }
    sm_progress_update(p, "sdf", 1.0);

done:
    adj_free(&A);
    sm_free(dirty);
    sm_free(c.tri);
    sm_free(c.v);
    sm_free(T);
    if (st == SM_OK) {
        *out = g;
    } else {
        if (st == SM_ECANCELED)
            sm_report_error(r, "sdf: canceled");
        else if (st == SM_ENOMEM)
            sm_report_error(r, "sdf: out of memory");
        sm_grid_destroy(g);
    }
    return st;
}
