/* shellmesh: force-following in a curvature-flow-smoothed signed distance field (report
 * section 5; see force.h). phi < 0 inside, grad phi points outward, traces follow -grad phi. */
#include "force.h"
#include "vec3.h"
#include <math.h>
#include <omp.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include "alloc.h"
#include "aof.h"
#include "aof_internal.h"

#define FORCE_DT 0.15          /* curvature-flow time step in cell units (h = 1) */
#define FORCE_MIN_STEP 64.0    /* bisection stops at step / 64 */
#define FORCE_NEAR 1.0         /* junctions closer than this many cells to the start are
                                  ignored: neighbouring traces start there */

void sm_force_opts_default(sm_force_opts *o)
{
    memset(o, 0, sizeof *o);
    o->smooth = 50;
    o->stop_grad = 1e-3;
    o->stop_at_junction = 1;
    o->merge_tol = 0.5;
    o->step = 0.0;
    o->max_length = 1e300;
    o->unfold = 1;
}

/* ---- curvature flow ---------------------------------------------------------------- */

sm_status sm_force_smooth(const sm_grid *g, int iters, int threads, const sm_progress *p,
                          sm_grid **out)
{
    const int nx = g->nx, ny = g->ny, nz = g->nz;
    const size_t n = (size_t)nx * (size_t)ny * (size_t)nz;
    const size_t sy = (size_t)nx, sz = (size_t)nx * (size_t)ny;
    sm_grid *s;
    float *tmp;
    *out = NULL;
    s = sm_calloc_array(1, sizeof *s);
    if (!s)
        return SM_ENOMEM;
    *s = *g;
    s->phi = sm_malloc_array(n, sizeof(float));
    tmp = sm_malloc_array(n, sizeof(float));
    if (!s->phi || !tmp) {
        sm_free(tmp);
        sm_grid_destroy(s);
        return SM_ENOMEM;
    }
    memcpy(s->phi, g->phi, n * sizeof(float));
    memcpy(tmp, g->phi, n * sizeof(float));
    if (threads <= 0)
        threads = omp_get_max_threads();
    if (nx < 3 || ny < 3 || nz < 3)
        iters = 0;
    {
        /* Only cells below the band move, and a cell at or above it never moves again (its
         * value is final): the cells to visit are those below it at the start, listed once
         * as runs along x (contiguous, so the update vectorises; its arithmetic per cell is
         * the same). Two buffers take turns (a visited cell that stays writes its value
         * through). */
        const float band = (float)g->h;
        const double thr = 1e-12 * (double)band * (double)band;
        uint32_t *act = NULL; /* run start cell, run length, ... */
        size_t na = 0;
        float *a = s->phi, *b = tmp;
        if (iters > 0) {
            if (n > UINT32_MAX) {
                sm_free(tmp);
                sm_grid_destroy(s);
                return SM_ELIMIT;
            }
            for (int pass = 0; pass < 2; pass++) {
                na = 0;
                for (int k = 1; k < nz - 1; k++)
                    for (int j = 1; j < ny - 1; j++)
                        for (int i = 1; i < nx - 1; i++) {
                            size_t c = (size_t)i + sy * (size_t)j + sz * (size_t)k;
                            int i0 = i;
                            if (!(g->phi[c] < band))
                                continue;
                            while (i + 1 < nx - 1 && g->phi[c + (size_t)(i + 1 - i0)] < band)
                                i++;
                            if (pass) {
                                act[2 * na] = (uint32_t)c;
                                act[2 * na + 1] = (uint32_t)(i - i0 + 1);
                            }
                            na++;
                        }
                if (!pass) {
                    act = sm_malloc_array(na ? 2 * na : 1, sizeof(uint32_t));
                    if (!act) {
                        sm_free(tmp);
                        sm_grid_destroy(s);
                        return SM_ENOMEM;
                    }
                }
            }
        }
        for (int it = 0; it < iters; it++) {
#pragma omp parallel for schedule(dynamic, 64) num_threads(threads)
            for (size_t q = 0; q < na; q++) {
                const size_t c0 = act[2 * q], len = act[2 * q + 1];
                const float *restrict ra = a;
                float *restrict rb = b;
#pragma omp simd
                for (size_t x = 0; x < len; x++) {
                    const size_t c = c0 + x;
                    double fx, fy, fz, fxx, fyy, fzz, fxy, fxz, fyz, g2, num, nv;
                    /* cell units: differences of phi / h */
                    fx = 0.5 * (ra[c + 1] - ra[c - 1]);
                    fy = 0.5 * (ra[c + sy] - ra[c - sy]);
                    fz = 0.5 * (ra[c + sz] - ra[c - sz]);
                    fxx = ra[c + 1] - 2.0 * ra[c] + ra[c - 1];
                    fyy = ra[c + sy] - 2.0 * ra[c] + ra[c - sy];
                    fzz = ra[c + sz] - 2.0 * ra[c] + ra[c - sz];
                    fxy = 0.25 * (ra[c + 1 + sy] - ra[c + 1 - sy] - ra[c - 1 + sy] + ra[c - 1 - sy]);
                    fxz = 0.25 * (ra[c + 1 + sz] - ra[c + 1 - sz] - ra[c - 1 + sz] + ra[c - 1 - sz]);
                    fyz = 0.25 * (ra[c + sy + sz] - ra[c + sy - sz] - ra[c - sy + sz] +
                                  ra[c - sy - sz]);
                    g2 = fx * fx + fy * fy + fz * fz;
                    /* |grad| div(grad / |grad|) = (delta_ij - n_i n_j) phi_ij */
                    num = fxx * (fy * fy + fz * fz) + fyy * (fx * fx + fz * fz) +
                          fzz * (fx * fx + fy * fy) -
                          2.0 * (fx * fy * fxy + fx * fz * fxz + fy * fz * fyz);
                    /* the differences are h times the cell-unit derivatives, so num / g2 is
                       h times the cell-unit speed: phi (mesh units) moves by dt num / g2 in a
                       time step dt of cell units. A cell at or above the band, or without a
                       gradient, keeps its value */
                    nv = ra[c] + FORCE_DT * num / (g2 > thr ? g2 : 1.0);
                    rb[c] = (ra[c] >= band || !(g2 > thr)) ? ra[c] : (float)nv;
                }
            }
            {
                float *x = a;
                a = b;
                b = x;
            }
            sm_progress_update(p, "smooth", (double)(it + 1) / (double)iters);
            if (sm_progress_canceled(p)) {
                sm_free(act);
                sm_free(tmp);
                sm_grid_destroy(s);
                return SM_ECANCELED;
            }
        }
        sm_free(act);
        /* the result is in a: keep it as the grid's values, free the other buffer */
        if (a != s->phi) {
            sm_free(s->phi);
            s->phi = a;
        } else {
            sm_free(tmp);
        }
        *out = s;
        return SM_OK;
    }
}

/* ---- tracing ----------------------------------------------------------------------- */

enum { END_LIMIT = 0, END_REVERSED, END_STALLED };

typedef struct ftrace {
    float *pts;        /* polyline from the vertex, 3 floats per point, relative to the grid's
                          origin: absolute coordinates far from 0 (a part placed at 1e6) would
                          keep a float's 24 bits of them (0.06 at 1e6) and lose the trace */
    size_t n, cap;
    double dir[3];     /* initial inward direction */
    int outcome;
    size_t steps;
} ftrace;

static int push(ftrace *t, const double q[3], const double org[3])
{
    if (t->n == t->cap) {
        size_t nc = t->cap ? 2 * t->cap : 32;
        float *np = sm_realloc_array(t->pts, nc, 3 * sizeof(float));
        if (!np)
            return 0;
        t->pts = np;
        t->cap = nc;
    }
    for (int k = 0; k < 3; k++)
        t->pts[3 * t->n + (size_t)k] = (float)(q[k] - org[k]);
    t->n++;
    return 1;
}

/* Inside the solid by the original field; within two cells of the start phi may still be
 * positive at convex corners (trilinear phi overestimates there). */
static int solid(const sm_grid *g, const double x[3], double t)
{
    if (!sm_grid_contains(g, x))
        return 0;
    return sm_grid_value(g, x) < 0.0 || t < 2.0 * g->h;
}

/* Returns 0 when out of memory. */
static int trace_vertex(const sm__aof_ctx *c, const sm_grid *s, const sm_force_opts *o,
                        double step, size_t i, ftrace *t)
{
    const sm_grid *g = c->g;
    const double *p = c->m->v + 3 * i;
    const size_t max_steps = (size_t)ceil(4.0 * c->max_len / step) + 16;
    const double min_step = step / FORCE_MIN_STEP;
    double q[3], d[3], gq[3], gl, g0, sl = step;
    memcpy(q, p, sizeof q);
    sm_grid_gradient(s, p, gq);
    g0 = sm_norm3(gq);
    for (int k = 0; k < 3; k++)
        d[k] = g0 > 1e-12 ? -gq[k] / g0 : 0.0;
    if (!(g0 > 1e-12) || sm__aof_cone_margin(c, i, d) <= 0.05) {
        double dv[3] = {-c->vn[3 * i], -c->vn[3 * i + 1], -c->vn[3 * i + 2]};
        if (sm__aof_cone_margin(c, i, dv) > sm__aof_cone_margin(c, i, d))
            memcpy(d, dv, sizeof d);
    }
    memcpy(t->dir, d, sizeof d);
    t->outcome = END_LIMIT;
    if (!push(t, p, g->origin))
        return 0;
    if (!(g0 > 1e-12))
        g0 = 1.0;
    while (t->steps < max_steps) {
        double x[3], dx[3], dist;
        for (int k = 0; k < 3; k++)
            x[k] = q[k] + sl * d[k];
        dist = sqrt((x[0] - p[0]) * (x[0] - p[0]) + (x[1] - p[1]) * (x[1] - p[1]) +
                    (x[2] - p[2]) * (x[2] - p[2]));
        if (dist > c->max_len)
            break;
        t->steps++;
        if (!solid(g, x, dist)) {
            sl *= 0.5;
            if (sl < min_step)
                break;
            continue;
        }
        sm_grid_gradient(s, x, gq);
        gl = sm_norm3(gq);
        if (gl < o->stop_grad * g0) {
            /* the field flattens out: a critical point of phi */
            memcpy(q, x, sizeof q);
            if (!push(t, q, g->origin))
                return 0;
            t->outcome = END_STALLED;
            break;
        }
        for (int k = 0; k < 3; k++)
            dx[k] = -gq[k] / gl;
        if (sm_dot3(dx, d) < 0.0) {
            /* passed a critical point or crossed a sheet: retry shorter */
            sl *= 0.5;
            if (sl < min_step) {
                t->outcome = END_REVERSED;
                break;
            }
            continue;
        }
        memcpy(q, x, sizeof q);
        memcpy(d, dx, sizeof d);
        if (!push(t, q, g->origin))
            return 0;
        sl = sl * 2.0 < step ? sl * 2.0 : step;
    }
    return 1;
}

/* 1 if vertex i may be extruded straight to e: the chord stays in the solid (samples every
 * step) and inside the inward cone of the vertex's triangles, and is no longer than
 * max_length. Unlike the AOF methods phi need not decrease along the chord: a trace that
 * crawled along a sheet ends beside, not below, its start's deepest point. */
static int chord_ok(const sm__aof_ctx *c, size_t i, const double e[3])
{
    const double *p = c->m->v + 3 * i;
    double v[3] = {e[0] - p[0], e[1] - p[1], e[2] - p[2]}, len = sm_norm3(v), d[3];
    size_t n;
    if (!(len > 1e-12) || len > c->max_len)
        return 0;
    for (int k = 0; k < 3; k++)
        d[k] = v[k] / len;
    if (sm__aof_cone_margin(c, i, d) <= 0.05)
        return 0;
    n = (size_t)ceil(len / c->step);
    for (size_t s = 1; s <= n; s++) {
        double x[3], t = len * (double)s / (double)n;
        for (int k = 0; k < 3; k++)
            x[k] = p[k] + t * d[k];
        if (!solid(c->g, x, t))
            return 0;
    }
    return 1;
}

/* ---- merges ------------------------------------------------------------------------ */

static uint64_t key_of(int64_t a, int64_t b, int64_t cc)
{
    return ((uint64_t)a & 0x1fffff) | (((uint64_t)b & 0x1fffff) << 21) |
           (((uint64_t)cc & 0x1fffff) << 42);
}

static uint64_t cell_key(const float x[3], double inv)
{
    return key_of((int64_t)floor((double)x[0] * inv), (int64_t)floor((double)x[1] * inv),
                  (int64_t)floor((double)x[2] * inv));
}

static uint64_t mix(uint64_t k)
{
    k ^= k >> 33;
    k *= 0xff51afd7ed558ccdULL;
    k ^= k >> 33;
    k *= 0xc4ceb9fe1a85ec53ULL;
    k ^= k >> 33;
    return k;
}

typedef struct phash {
    size_t mask;
    size_t *start;     /* mask + 2 */
    uint32_t *owner;   /* per entry: trace */
    const float **pt;  /* per entry: point */
    double inv;
} phash;

static int cmp_u64(const void *pa, const void *pb)
{
    uint64_t a = *(const uint64_t *)pa, b = *(const uint64_t *)pb;
    return a < b ? -1 : a > b;
}

/* First junction along trace i: index into its points (0 = none) and the point. */
static size_t first_junction(const phash *H, const ftrace *tr, const sm_mesh *m, size_t i,
                             const double org[3], double tol, double near, double J[3])
{
    const ftrace *t = tr + i;
    const double *pi = m->v + 3 * i;
    const double tol2 = tol * tol;
    for (size_t k = 1; k < t->n; k++) {
        const float *x = t->pts + 3 * k;
        double dx = (x[0] + org[0]) - pi[0], dy = (x[1] + org[1]) - pi[1],
               dz = (x[2] + org[2]) - pi[2];
        int64_t c0, c1, c2;
        if (dx * dx + dy * dy + dz * dz < near * near)
            continue;
        c0 = (int64_t)floor((double)x[0] * H->inv);
        c1 = (int64_t)floor((double)x[1] * H->inv);
        c2 = (int64_t)floor((double)x[2] * H->inv);
        for (int a = -1; a <= 1; a++)
            for (int b = -1; b <= 1; b++)
                for (int cc = -1; cc <= 1; cc++) {
                    size_t bk = (size_t)mix(key_of(c0 + a, c1 + b, c2 + cc)) & H->mask;
                    for (size_t e = H->start[bk]; e < H->start[bk + 1]; e++) {
                        uint32_t j = H->owner[e];
                        const float *y = H->pt[e];
                        const double *pj = m->v + 3 * (size_t)j;
                        double d2, s2;
                        if (j == i)
                            continue;
                        d2 = ((double)x[0] - y[0]) * ((double)x[0] - y[0]) +
                             ((double)x[1] - y[1]) * ((double)x[1] - y[1]) +
                             ((double)x[2] - y[2]) * ((double)x[2] - y[2]);
                        if (d2 >= tol2)
                            continue;
                        s2 = (pi[0] - pj[0]) * (pi[0] - pj[0]) + (pi[1] - pj[1]) * (pi[1] - pj[1]) +
                             (pi[2] - pj[2]) * (pi[2] - pj[2]);
                        if (d2 >= 0.25 * s2)
                            continue; /* side by side since the start: not a merge */
                        for (int q = 0; q < 3; q++)
                            J[q] = 0.5 * ((double)x[q] + (double)y[q]) + org[q];
                        return k;
                    }
                }
    }
    return 0;
}

sm_status sm_extrude_force(const sm_mesh *m, const sm_grid *g, const sm_force_opts *o,
                           const sm_progress *p, sm_extrusion **out, sm_method_stats *stats,
                           sm_report *r)
{
    sm_status st = SM_OK;
    sm__aof_ctx c;
    sm_aof_opts ao;
    sm_grid *s = NULL;
    ftrace *tr = NULL;
    sm__aof_trace *at = NULL;
    sm_extrusion *e = NULL;
    phash H;
    double *J = NULL;
    size_t *jk = NULL, total = 0, merged = 0, reversed = 0, stalled = 0, steps = 0;
    uint64_t *jkeys = NULL;
    const double step = o->step > 0 ? o->step : 0.5 * g->h;
    const double tol = o->merge_tol * step;
    const int nt = o->threads > 0 ? o->threads : omp_get_max_threads();
    volatile int failed = 0, canceled = 0;
    sm_method_stats ms;

    *out = NULL;
    memset(&c, 0, sizeof c);
    memset(&H, 0, sizeof H);
    memset(&ms, 0, sizeof ms);
    sm_aof_opts_default(&ao);
    ao.step = step;
    ao.max_length = o->max_length;
    ao.keep_traces = o->keep_traces;
    ao.unfold = o->unfold;
    st = sm__aof_ctx_init(&c, m, g, NULL, &ao);
    if (st != SM_OK)
        goto done;
    st = sm_extrusion_create(m->nv, &e);
    if (st != SM_OK)
        goto done;
    st = sm_force_smooth(g, o->smooth, o->threads, p, &s);
    if (st != SM_OK)
        goto done;

    sm_progress_update(p, "extrude", 0.0);
    tr = sm_calloc_array(m->nv, sizeof *tr);
    J = sm_malloc_array(m->nv, 3 * sizeof(double));
    jk = sm_calloc_array(m->nv, sizeof(size_t));
    if (!tr || !J || !jk) {
        st = SM_ENOMEM;
        goto done;
    }
#pragma omp parallel for schedule(dynamic, 64) num_threads(nt) reduction(+ : reversed, stalled, steps)
    for (size_t i = 0; i < m->nv; i++) {
        if (failed || canceled)
            continue;
        if (!trace_vertex(&c, s, o, step, i, tr + i))
            failed = 1;
        reversed += tr[i].outcome == END_REVERSED;
        stalled += tr[i].outcome == END_STALLED;
        steps += tr[i].steps;
        if ((i & 255) == 0) {
            if (sm_progress_canceled(p))
                canceled = 1;
        }
    }
    if (failed || canceled) {
        st = failed ? SM_ENOMEM : SM_ECANCELED;
        goto done;
    }
    sm_progress_update(p, "extrude", 0.5);

    /* spatial hash of every trace point, cells of size tol */
    for (size_t i = 0; i < m->nv; i++)
        total += tr[i].n;
    {
        size_t tsize = 64, *cnt;
        uint64_t *bk;
        while (tsize < 2 * total)
            tsize *= 2;
        H.mask = tsize - 1;
        H.inv = 1.0 / tol;
        H.start = sm_calloc_array(tsize + 2, sizeof(size_t));
        H.owner = sm_malloc_array(total ? total : 1, sizeof(uint32_t));
        H.pt = sm_malloc_array(total ? total : 1, sizeof(float *));
        bk = sm_malloc_array(total ? total : 1, sizeof(uint64_t));
        cnt = sm_calloc_array(tsize + 1, sizeof(size_t));
        if (!H.start || !H.owner || !H.pt || !bk || !cnt) {
            sm_free(bk);
            sm_free(cnt);
            st = SM_ENOMEM;
            goto done;
        }
        {
            size_t q = 0;
            for (size_t i = 0; i < m->nv; i++)
                for (size_t k = 0; k < tr[i].n; k++) {
                    bk[q] = mix(cell_key(tr[i].pts + 3 * k, H.inv)) & H.mask;
                    H.start[bk[q] + 1]++;
                    q++;
                }
        }
        for (size_t b = 0; b < tsize; b++)
            H.start[b + 1] += H.start[b];
        H.start[tsize + 1] = H.start[tsize];
        {
            size_t q = 0;
            for (size_t i = 0; i < m->nv; i++)
                for (size_t k = 0; k < tr[i].n; k++) {
                    size_t pos = H.start[bk[q]] + cnt[bk[q]]++;
                    H.owner[pos] = (uint32_t)i;
                    H.pt[pos] = tr[i].pts + 3 * k;
                    q++;
                }
        }
        sm_free(bk);
        sm_free(cnt);
    }

#pragma omp parallel for schedule(dynamic, 64) num_threads(nt) reduction(+ : merged)
    for (size_t i = 0; i < m->nv; i++) {
        jk[i] = first_junction(&H, tr, m, i, g->origin, tol, FORCE_NEAR * g->h, J + 3 * i);
        merged += jk[i] != 0;
    }

    /* distinct junction points, clustered on cells of size tol */
    jkeys = sm_malloc_array(merged ? merged : 1, sizeof(uint64_t));
    if (!jkeys) {
        st = SM_ENOMEM;
        goto done;
    }
    {
        size_t q = 0, distinct = 0;
        for (size_t i = 0; i < m->nv; i++)
            if (jk[i]) {
                float f[3] = {(float)(J[3 * i] - g->origin[0]), (float)(J[3 * i + 1] - g->origin[1]),
                              (float)(J[3 * i + 2] - g->origin[2])};
                jkeys[q++] = cell_key(f, H.inv);
            }
        qsort(jkeys, q, sizeof *jkeys, cmp_u64);
        for (size_t k = 0; k < q; k++)
            distinct += k == 0 || jkeys[k] != jkeys[k - 1];
        ms.junctions = distinct;
    }

    /* end points: first junction (or the trace end), backed off along the trace until the
     * straight segment is acceptable */
    at = sm_calloc_array(m->nv, sizeof *at);
    if (!at) {
        st = SM_ENOMEM;
        goto done;
    }
#pragma omp parallel for schedule(dynamic, 64) num_threads(nt)
    for (size_t i = 0; i < m->nv; i++) {
        ftrace *t = tr + i;
        size_t end = t->n ? t->n - 1 : 0;
        double E[3];
        int found = 0;
        memcpy(e->dir + 3 * i, t->dir, 3 * sizeof(double));
        e->len[i] = 0.0;
        if (o->stop_at_junction && jk[i]) {
            end = jk[i];
            memcpy(E, J + 3 * i, sizeof E);
            found = chord_ok(&c, i, E);
        }
        if (!found) {
            /* candidates: the end index, then 7/8, 3/4, 1/2, 1/4, 1/8 of it, then 1 */
            static const double frac[] = {1.0, 0.875, 0.75, 0.5, 0.25, 0.125, 0.0};
            for (size_t f = 0; f < sizeof frac / sizeof frac[0] && !found; f++) {
                size_t k = (size_t)floor(frac[f] * (double)end);
                if (k < 1)
                    k = 1;
                if (k >= t->n)
                    break;
                for (int a = 0; a < 3; a++)
                    E[a] = (double)t->pts[3 * k + (size_t)a] + g->origin[a];
                found = chord_ok(&c, i, E);
                end = k;
            }
        }
        if (found)
            sm__aof_set_end(m, e, i, E);
        if (o->keep_traces) {
            /* the kept polyline: the trace up to its end point, in absolute coordinates */
            sm__aof_trace *a = at + i;
            a->pts = t->pts;
            a->npts = found ? end + 1 : 1;
            a->cap = t->cap;
            t->pts = NULL;
            for (size_t k = 0; k < a->npts && k < t->n; k++)
                for (int q = 0; q < 3; q++)
                    a->pts[3 * k + (size_t)q] =
                        (float)((double)a->pts[3 * k + (size_t)q] + g->origin[q]);
            if (found && a->npts >= 1)
                for (int q = 0; q < 3; q++)
                    a->pts[3 * (a->npts - 1) + (size_t)q] = (float)E[q];
            memcpy(a->end, found ? E : m->v + 3 * i, sizeof a->end);
        }
    }
    ms.merged = merged;
    ms.reversed = reversed;
    ms.stalled = stalled;
    e->steps = steps;
    if (o->unfold) {
        size_t nmoved = sm__aof_unfold(&c, at, e);
        if (nmoved == (size_t)-1) {
            st = SM_ENOMEM;
            goto done;
        }
        ms.unfolded = nmoved;
    }
    st = sm__aof_collect_traces(&c, at, e);
    if (st != SM_OK)
        goto done;
    sm_progress_update(p, "extrude", 1.0);
    if (stats)
        *stats = ms;
    *out = e;
    e = NULL;
done:
    if (st == SM_ENOMEM)
        sm_report_error(r, "force: out of memory");
    if (tr) {
        for (size_t i = 0; i < m->nv; i++)
            sm_free(tr[i].pts);
        sm_free(tr);
    }
    sm__aof_traces_free(at, m->nv);
    sm_free(H.start);
    sm_free(H.owner);
    sm_free(H.pt);
    sm_free(J);
    sm_free(jk);
    sm_free(jkeys);
    sm_grid_destroy(s);
    sm_extrusion_destroy(e);
    sm__aof_ctx_free(&c);
    return st;
}
