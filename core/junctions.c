/* shellmesh: the junctions method (report section 4): junction points of the medial surface
 * from sign changes of the gradient components inside a cell, refined to sub-cell accuracy,
 * and the medial vertices' end points taken from the closest reachable point of E u J. */
#include "aof_internal.h"
#include "alloc.h"
#include <math.h>
#include <omp.h>
#include <stdlib.h>
#include <string.h>

#define JN_NEWTON_ITERS 12
#define JN_NEWTON_TOL 1e-3   /* |trilinear gradient| accepted as zero */

static float node(const sm_grid *g, int i, int j, int k)
{
    return g->phi[(size_t)i + (size_t)g->nx * ((size_t)j + (size_t)g->ny * (size_t)k)];
}

/* Central-difference gradient at node (i, j, k) (one-sided on the border). */
static void node_grad(const sm_grid *g, int i, int j, int k, double out[3])
{
    const int n[3] = {g->nx, g->ny, g->nz}, c[3] = {i, j, k};
    for (int a = 0; a < 3; a++) {
        int lo[3] = {i, j, k}, hi[3] = {i, j, k};
        if (c[a] > 0)
            lo[a]--;
        if (c[a] < n[a] - 1)
            hi[a]++;
        out[a] = hi[a] > lo[a] ? ((double)node(g, hi[0], hi[1], hi[2]) -
                                  (double)node(g, lo[0], lo[1], lo[2])) /
                                     ((double)(hi[a] - lo[a]) * g->h)
                               : 0.0;
    }
}

/* Trilinear interpolation of the 8 corner vectors gc[8][3] (corner bit 0 = +x, 1 = +y,
 * 2 = +z) at local (u, v, w), and its Jacobian jac[a][d] = d G_a / d u_d. */
static void trilinear(const double gc[8][3], const double u[3], double G[3], double jac[3][3])
{
    for (int a = 0; a < 3; a++) {
        G[a] = 0.0;
        jac[a][0] = jac[a][1] = jac[a][2] = 0.0;
    }
    for (int c = 0; c < 8; c++) {
        const int bx = c & 1, by = c >> 1 & 1, bz = c >> 2 & 1;
        const double wx = bx ? u[0] : 1 - u[0], wy = by ? u[1] : 1 - u[1],
                     wz = bz ? u[2] : 1 - u[2];
        const double dx = bx ? 1 : -1, dy = by ? 1 : -1, dz = bz ? 1 : -1;
        for (int a = 0; a < 3; a++) {
            G[a] += wx * wy * wz * gc[c][a];
            jac[a][0] += dx * wy * wz * gc[c][a];
            jac[a][1] += wx * dy * wz * gc[c][a];
            jac[a][2] += wx * wy * dz * gc[c][a];
        }
    }
}

static double det3x3(double m[3][3])
{
    return m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) -
           m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
           m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
}

/* Newton on the trilinear gradient from the cell centre; 1 with u inside the cell when it
 * converges there. */
static int newton_zero(const double gc[8][3], double u[3])
{
    u[0] = u[1] = u[2] = 0.5;
    for (int it = 0; it < JN_NEWTON_ITERS; it++) {
        double G[3], J[3][3], d, step[3];
        trilinear(gc, u, G, J);
        if (sqrt(G[0] * G[0] + G[1] * G[1] + G[2] * G[2]) < JN_NEWTON_TOL)
            return u[0] >= -0.01 && u[0] <= 1.01 && u[1] >= -0.01 && u[1] <= 1.01 &&
                   u[2] >= -0.01 && u[2] <= 1.01;
        d = det3x3(J);
        if (!(fabs(d) > 1e-12))
            return 0;
        /* Cramer: J step = -G */
        for (int c = 0; c < 3; c++) {
            double M[3][3];
            for (int a = 0; a < 3; a++)
                for (int b = 0; b < 3; b++)
                    M[a][b] = b == c ? -G[a] : J[a][b];
            step[c] = det3x3(M) / d;
        }
        for (int c = 0; c < 3; c++) {
            u[c] += step[c];
            if (u[c] < -0.5 || u[c] > 1.5)
                return 0;
        }
    }
    return 0;
}

typedef struct jcand {
    double x[3];
    double f;
} jcand;

/* F descending, then position: a total order, so the merge does not depend on threads */
static int cmp_desc_f(const void *pa, const void *pb)
{
    const jcand *a = pa, *b = pb;
    if (a->f != b->f)
        return (a->f < b->f) - (a->f > b->f);
    for (int k = 0; k < 3; k++)
        if (a->x[k] != b->x[k])
            return (a->x[k] > b->x[k]) - (a->x[k] < b->x[k]);
    return 0;
}

sm_status sm_aof_junctions(const sm_grid *g, const sm_grid *f, double min_aof, int threads,
                           double **pts, size_t *n, sm_report *r)
{
    sm_status st = SM_OK;
    jcand *cand = NULL, *keep = NULL;
    size_t ncand = 0, cap = 0, nkeep = 0;
    volatile int oom = 0;
    int nt = threads > 0 ? threads : omp_get_max_threads();

    *pts = NULL;
    *n = 0;
    if (!f || f->nx != g->nx || f->ny != g->ny || f->nz != g->nz) {
        sm_report_error(r, "junctions: the flux field does not match the distance field");
        return SM_EINVAL;
    }
#pragma omp parallel for schedule(dynamic, 1) num_threads(nt < 1 ? 1 : nt)
    for (int k = 0; k < g->nz - 1; k++) {
        for (int j = 0; j < g->ny - 1; j++)
            for (int i = 0; i < g->nx - 1; i++) {
                double gc[8][3], lo[3] = {HUGE_VAL, HUGE_VAL, HUGE_VAL},
                                 hi[3] = {-HUGE_VAL, -HUGE_VAL, -HUGE_VAL}, fmaxc = -HUGE_VAL;
                double u[3], x[3], fx;
                int inside = 1;
                for (int c = 0; c < 8 && inside; c++) {
                    const int ci = i + (c & 1), cj = j + (c >> 1 & 1), ck = k + (c >> 2 & 1);
                    inside = node(g, ci, cj, ck) < 0.0f;
                    fmaxc = fmax(fmaxc, (double)node(f, ci, cj, ck));
                }
                if (!inside || fmaxc < min_aof)
                    continue;
                for (int c = 0; c < 8; c++) {
                    node_grad(g, i + (c & 1), j + (c >> 1 & 1), k + (c >> 2 & 1), gc[c]);
                    for (int a = 0; a < 3; a++) {
                        lo[a] = fmin(lo[a], gc[c][a]);
                        hi[a] = fmax(hi[a], gc[c][a]);
                    }
                }
                /* the critical-point heuristic: every component changes sign in the cell (a
                 * zero at a corner counts: symmetric fields put critical points on nodes; a
                 * component that is the same everywhere in the cell, e.g. 0 on a plateau of
                 * minima, does not) */
                if (!(lo[0] <= 0 && hi[0] >= 0 && hi[0] > lo[0] && lo[1] <= 0 && hi[1] >= 0 &&
                      hi[1] > lo[1] && lo[2] <= 0 && hi[2] >= 0 && hi[2] > lo[2]))
                    continue;
                if (!newton_zero(gc, u)) {
                    /* no zero of the trilinear gradient: the cell's F maximum on 5^3 samples */
                    double best = -HUGE_VAL;
                    for (int s = 0; s < 125; s++) {
                        double v[3] = {0.25 * (s % 5), 0.25 * (s / 5 % 5), 0.25 * (s / 25)}, y[3];
                        for (int a = 0; a < 3; a++)
                            y[a] = g->origin[a] + g->h * ((a == 0 ? i : a == 1 ? j : k) + v[a]);
                        fx = sm_grid_value(f, y);
                        if (fx > best) {
                            best = fx;
                            memcpy(u, v, sizeof u);
                        }
                    }
                }
                for (int a = 0; a < 3; a++) {
                    double uc = u[a] < 0 ? 0 : u[a] > 1 ? 1 : u[a];
                    x[a] = g->origin[a] + g->h * ((a == 0 ? i : a == 1 ? j : k) + uc);
                }
                fx = sm_grid_value(f, x);
                /* junctions lie inside: at least a cell deep (convex corners of the surface
                 * are critical points of the sampled field too) */
                if (fx < min_aof || sm_grid_value(g, x) >= -g->h)
                    continue;
#pragma omp critical(sm_junction_append)
                {
                    if (ncand == cap && !oom) {
                        size_t nc = cap ? 2 * cap : 256;
                        jcand *p = sm_realloc_array(cand, nc, sizeof *cand);
                        if (p) {
                            cand = p;
                            cap = nc;
                        } else {
                            oom = 1;
                        }
                    }
                    if (ncand < cap) {
                        memcpy(cand[ncand].x, x, sizeof x);
                        cand[ncand].f = fx;
                        ncand++;
                    }
                }
            }
    }
    if (oom) {
        st = SM_ENOMEM;
        goto done;
    }
    /* merge candidates closer than a cell: strongest first (deterministic order) */
    if (ncand)
        qsort(cand, ncand, sizeof *cand, cmp_desc_f);
    keep = sm_malloc_array(ncand, sizeof *keep);
    if (!keep) {
        st = SM_ENOMEM;
        goto done;
    }
    {
        /* clusters: each candidate joins the first (strongest) seed within 1.5 cells; a
         * cluster's point is the F-weighted centroid of its members (a junction between two
         * node layers is found in the cells on both sides) */
        double *acc = sm_calloc_array(ncand ? ncand : 1, 4 * sizeof(double));
        if (!acc) {
            st = SM_ENOMEM;
            goto done;
        }
        for (size_t c = 0; c < ncand; c++) {
            size_t q = 0;
            for (; q < nkeep; q++) {
                double d2 = 0;
                for (int a = 0; a < 3; a++)
                    d2 += (cand[c].x[a] - keep[q].x[a]) * (cand[c].x[a] - keep[q].x[a]);
                if (d2 < 2.25 * g->h * g->h)   /* 1.5 cells */
                    break;
            }
            if (q == nkeep)
                keep[nkeep++] = cand[c];
            for (int a = 0; a < 3; a++)
                acc[4 * q + (size_t)a] += cand[c].f * cand[c].x[a];
            acc[4 * q + 3] += cand[c].f;
        }
        for (size_t q = 0; q < nkeep; q++)
            for (int a = 0; a < 3; a++)
                keep[q].x[a] = acc[4 * q + (size_t)a] / acc[4 * q + 3];
        sm_free(acc);
    }
    *pts = sm_malloc_array(nkeep, 3 * sizeof(double));
    if (!*pts) {
        st = SM_ENOMEM;
        goto done;
    }
    for (size_t q = 0; q < nkeep; q++)
        memcpy(*pts + 3 * q, keep[q].x, 3 * sizeof(double));
    *n = nkeep;
done:
    if (st == SM_ENOMEM)
        sm_report_error(r, "junctions: out of memory");
    sm_free(cand);
    sm_free(keep);
    return st;
}

/* Uniform bucket grid over a point set, for closest-point queries. */
typedef struct pgrid {
    double lo[3], cs;
    int n[3];
    size_t *start;   /* n0 n1 n2 + 1 */
    size_t *idx;
    const double *p;
    size_t np;
} pgrid;

static size_t cell_of(const pgrid *G, const double x[3], int c[3])
{
    for (int a = 0; a < 3; a++) {
        double u = floor((x[a] - G->lo[a]) / G->cs);
        c[a] = u < 0 ? 0 : u >= G->n[a] ? G->n[a] - 1 : (int)u;
    }
    return (size_t)c[0] + (size_t)G->n[0] * ((size_t)c[1] + (size_t)G->n[1] * (size_t)c[2]);
}

static sm_status pgrid_build(pgrid *G, const double *p, size_t np, double cs)
{
    double hi[3];
    size_t ncell;
    int c[3];
    memset(G, 0, sizeof *G);
    G->p = p;
    G->np = np;
    for (int a = 0; a < 3; a++) {
        G->lo[a] = np ? p[a] : 0;
        hi[a] = G->lo[a];
    }
    for (size_t i = 0; i < np; i++)
        for (int a = 0; a < 3; a++) {
            G->lo[a] = fmin(G->lo[a], p[3 * i + (size_t)a]);
            hi[a] = fmax(hi[a], p[3 * i + (size_t)a]);
        }
    /* at most 128 cells per axis */
    G->cs = cs;
    for (int a = 0; a < 3; a++)
        G->cs = fmax(G->cs, (hi[a] - G->lo[a]) / 127.0);
    for (int a = 0; a < 3; a++)
        G->n[a] = (int)((hi[a] - G->lo[a]) / G->cs) + 1;
    ncell = (size_t)G->n[0] * (size_t)G->n[1] * (size_t)G->n[2];
    G->start = sm_calloc_array(ncell + 1, sizeof(size_t));
    G->idx = sm_malloc_array(np, sizeof(size_t));
    if (!G->start || !G->idx)
        return SM_ENOMEM;
    for (size_t i = 0; i < np; i++)
        G->start[cell_of(G, p + 3 * i, c) + 1]++;
    for (size_t k = 0; k < ncell; k++)
        G->start[k + 1] += G->start[k];
    {
        size_t *fill = sm_malloc_array(ncell, sizeof(size_t));
        if (!fill)
            return SM_ENOMEM;
        memcpy(fill, G->start, ncell * sizeof(size_t));
        for (size_t i = 0; i < np; i++)
            G->idx[fill[cell_of(G, p + 3 * i, c)]++] = i;
        sm_free(fill);
    }
    return SM_OK;
}

static void pgrid_free(pgrid *G)
{
    sm_free(G->start);
    sm_free(G->idx);
}

typedef struct pcand {
    double d;
    size_t i;
} pcand;

static int cmp_pcand(const void *pa, const void *pb)
{
    const pcand *a = pa, *b = pb;
    if (a->d != b->d)
        return (a->d > b->d) - (a->d < b->d);
    return (a->i > b->i) - (a->i < b->i);
}

#define JN_MAX_CHECKS 64   /* segment checks per vertex before giving up */

/* The closest point of G that vertex v can reach (sm__aof_segment_ok); SIZE_MAX if none
 * within the ctx's max length or JN_MAX_CHECKS candidates. buf: scratch of G->np. */
static size_t closest_reachable(const sm__aof_ctx *c, const pgrid *G, size_t v, pcand *buf)
{
    const double *x = c->m->v + 3 * v;
    int c0[3];
    size_t ncand = 0, next = 0, checks = 0;
    cell_of(G, x, c0);
    for (int r = 0;; r++) {
        double settled = (double)r * G->cs;
        int any_cell = 0;
        for (int dk = -r; dk <= r; dk++)
            for (int dj = -r; dj <= r; dj++)
                for (int di = -r; di <= r; di++) {
                    int ci = c0[0] + di, cj = c0[1] + dj, ck = c0[2] + dk;
                    size_t cell;
                    if (abs(di) != r && abs(dj) != r && abs(dk) != r)
                        continue;
                    if (ci < 0 || cj < 0 || ck < 0 || ci >= G->n[0] || cj >= G->n[1] ||
                        ck >= G->n[2])
                        continue;
                    any_cell = 1;
                    cell = (size_t)ci + (size_t)G->n[0] * ((size_t)cj + (size_t)G->n[1] * (size_t)ck);
                    for (size_t q = G->start[cell]; q < G->start[cell + 1]; q++) {
                        const double *y = G->p + 3 * G->idx[q];
                        double d2 = 0;
                        for (int a = 0; a < 3; a++)
                            d2 += (y[a] - x[a]) * (y[a] - x[a]);
                        buf[ncand].d = sqrt(d2);
                        buf[ncand].i = G->idx[q];
                        ncand++;
                    }
                }
        qsort(buf + next, ncand - next, sizeof *buf, cmp_pcand);
        while (next < ncand && (buf[next].d <= settled || !any_cell)) {
            if (buf[next].d > c->max_len)
                return SIZE_MAX;
            if (sm__aof_segment_ok(c, v, G->p + 3 * buf[next].i))
                return buf[next].i;
            next++;
            if (++checks >= JN_MAX_CHECKS)
                return SIZE_MAX;
        }
        if (!any_cell && next >= ncand)
            return SIZE_MAX;
        if (settled > c->max_len)
            return SIZE_MAX;
    }
}

sm_status sm_extrude_junctions(const sm_mesh *m, const sm_grid *g, const sm_grid *f,
                               const sm_aof_opts *o, const sm_progress *p,
                               sm_extrusion **out, sm_method_stats *stats, sm_report *r)
{
    sm_status st;
    sm__aof_ctx c;
    sm_aof_opts to = *o;
    sm__aof_trace *tr = NULL;
    sm_extrusion *e = NULL;
    sm_method_stats ms;
    double *J = NULL, *P = NULL;
    size_t nj = 0, np = 0, snapped = 0;
    pgrid G;
    volatile int oom = 0;

    *out = NULL;
    memset(&ms, 0, sizeof ms);
    memset(&c, 0, sizeof c);
    memset(&G, 0, sizeof G);
    if (!f || f->nx != g->nx || f->ny != g->ny || f->nz != g->nz) {
        sm_report_error(r, "junctions: the flux field does not match the distance field");
        return SM_EINVAL;
    }
    /* medial vertices are traced (their fallback) and then moved to a point of E u J */
    to.medial = SM_MEDIAL_TRACE;
    st = sm__aof_ctx_init(&c, m, g, f, &to);
    if (st != SM_OK)
        goto done;
    st = sm_extrusion_create(m->nv, &e);
    if (st != SM_OK)
        goto done;
    tr = sm_calloc_array(m->nv, sizeof *tr);
    if (!tr) {
        st = SM_ENOMEM;
        goto done;
    }
    sm_progress_update(p, "extrude", 0.0);
    st = sm__aof_run(&c, p, tr, e, &ms);
    if (st != SM_OK)
        goto done;
    st = sm_aof_junctions(g, f, SM_AOF_JUNCTION_MIN, 0, &J, &nj, r);
    if (st != SM_OK)
        goto done;
    P = sm_malloc_array(m->nv + nj, 3 * sizeof(double));
    if (!P) {
        st = SM_ENOMEM;
        goto done;
    }
    for (size_t i = 0; i < m->nv; i++)
        if (!tr[i].medial && e->len[i] > 0)
            memcpy(P + 3 * np++, tr[i].end, 3 * sizeof(double));
    if (nj)
        memcpy(P + 3 * np, J, nj * 3 * sizeof(double));
    np += nj;
    st = pgrid_build(&G, P, np, 4.0 * g->h);
    if (st != SM_OK)
        goto done;
    sm_progress_update(p, "extrude", 0.7);
#pragma omp parallel reduction(+ : snapped)
    {
        pcand *buf = sm_malloc_array(np ? np : 1, sizeof *buf);
        if (!buf)
            oom = 1;
#pragma omp for schedule(dynamic, 16)
        for (size_t i = 0; i < m->nv; i++) {
            size_t q;
            if (!buf || !tr[i].medial)
                continue;
            q = closest_reachable(&c, &G, i, buf);
            if (q == SIZE_MAX)
                continue;
            sm__aof_set_end(m, e, i, P + 3 * q);
            sm__aof_trace_replace(&c, tr + i, i, P + 3 * q);
            snapped++;
        }
        sm_free(buf);
    }
    if (oom) {
        st = SM_ENOMEM;
        goto done;
    }
    ms.junctions = nj;
    ms.snapped = snapped;
    if (o->unfold) {
        size_t nu = sm__aof_unfold(&c, tr, e);
        if (nu == (size_t)-1) {
            st = SM_ENOMEM;
            goto done;
        }
        ms.unfolded = nu;
    }
    st = sm__aof_collect_traces(&c, tr, e);
    if (st != SM_OK)
        goto done;
    sm_progress_update(p, "extrude", 1.0);
    if (stats)
        *stats = ms;
    *out = e;
    e = NULL;
done:
    if (st == SM_ENOMEM)
        sm_report_error(r, "junctions: out of memory");
    pgrid_free(&G);
    sm_free(J);
    sm_free(P);
    sm__aof_traces_free(tr, m->nv);
    sm_extrusion_destroy(e);
    sm__aof_ctx_free(&c);
    return st;
}
