/* shellmesh: AOF line-stepping (report section 3, Fig. 5 and 11): non-medial vertices step to
 * the AOF maximum, medial vertices follow the medial surface with the slip-off correction of
 * section 3.1, are ignored (3.2) or are filled from their neighbours (see aof.h). */
#include "aof_internal.h"
#include "vec3.h"
#include "alloc.h"
#include <math.h>
#include <string.h>

/* phi must drop by at least this fraction of the step between accepted positions */
#define AOF_DEC 0.01
/* golden-section and bisection iterations of the sub-voxel searches (0.618^30 ~ 1e-6) */
#define AOF_SEARCH_ITERS 30
/* samples of the linear slip-off search (Fig. 8) */
#define AOF_LINEAR_SAMPLES 16
/* a slip-off correction may turn the direction by at most 60 degrees */
#define AOF_MAX_TURN_COS 0.5

void sm_aof_opts_default(sm_aof_opts *o)
{
    o->delta = 0.1;
    o->jump = 1.0;
    o->medial = SM_MEDIAL_FILL;
    o->correction = SM_CORRECTION_BINARY;
    o->step = 0.0;
    o->max_length = HUGE_VAL;
    o->gap = 0.0;
    o->unfold = 1;
    o->keep_traces = 0;
}

static void axpy(const double p[3], double t, const double d[3], double out[3])
{
    for (int k = 0; k < 3; k++)
        out[k] = p[k] + t * d[k];
}

static double dist3(const double a[3], const double b[3])
{
    double v[3] = {a[0] - b[0], a[1] - b[1], a[2] - b[2]};
    return sm_norm3(v);
}

sm_status sm__aof_ctx_init(sm__aof_ctx *c, const sm_mesh *m, const sm_grid *g,
                           const sm_grid *f, const sm_aof_opts *o)
{
    memset(c, 0, sizeof *c);
    c->m = m;
    c->g = g;
    c->f = f;
    c->o = o;
    c->step = o->step > 0 ? o->step : 0.5 * g->h;
    c->max_len = o->max_length;
    c->vn = sm_malloc_array(m->nv, 3 * sizeof(double));
    c->fn = sm_malloc_array(m->nt, 3 * sizeof(double));
    c->vt_off = sm_calloc_array(m->nv + 1, sizeof(size_t));
    c->vt = sm_malloc_array(m->nt, 3 * sizeof(uint32_t));
    if (!c->vn || !c->fn || !c->vt_off || !c->vt) {
        sm__aof_ctx_free(c);
        return SM_ENOMEM;
    }
    sm_mesh_vertex_normals(m, c->vn);
    sm_mesh_face_normals(m, c->fn);
    sm_mesh_vertex_triangles(m, c->vt_off, c->vt);
    return SM_OK;
}

void sm__aof_ctx_free(sm__aof_ctx *c)
{
    sm_free(c->vn);
    sm_free(c->fn);
    sm_free(c->vt_off);
    sm_free(c->vt);
    c->vn = c->fn = NULL;
    c->vt_off = NULL;
    c->vt = NULL;
}

double sm__aof_cone_margin(const sm__aof_ctx *c, size_t i, const double d[3])
{
    double worst = 1.0;
    for (size_t k = c->vt_off[i]; k < c->vt_off[i + 1]; k++) {
        double v = -sm_dot3(d, c->fn + 3 * (size_t)c->vt[k]);
        if (v < worst)
            worst = v;
    }
    return worst;
}

static double flux(const sm__aof_ctx *c, const double x[3]) { return sm_grid_value(c->f, x); }

/* 1 if x is inside the grid and the solid; *phi = phi(x). Within two cells of the start
 * (distance t) phi may still be positive: trilinear phi overestimates the distance at convex
 * corners and edges (+0.2 h at a box corner), which would stop their traces at length 0. */
static int solid(const sm__aof_ctx *c, const double x[3], double t, double *phi)
{
    if (!sm_grid_contains(c->g, x))
        return 0;
    *phi = sm_grid_value(c->g, x);
    return *phi < 0.0 || t < 2.0 * c->g->h;
}

static void push(const sm__aof_ctx *c, sm__aof_trace *t, const double q[3])
{
    if (!c->o->keep_traces)
        return;
    if (t->npts == t->cap) {
        size_t nc = t->cap ? 2 * t->cap : 16;
        float *np = sm_realloc_array(t->pts, nc, 3 * sizeof(float));
        if (!np)
            return; /* the polyline is for looking at only: keep what fits */
        t->pts = np;
        t->cap = nc;
    }
    for (int k = 0; k < 3; k++)
        t->pts[3 * t->npts + (size_t)k] = (float)q[k];
    t->npts++;
}

/* Golden-section search for the F maximum on p + t d, t in [a, b]; returns the best t found
 * (including the caller's best sample tb with value fb). */
static double golden_max(const sm__aof_ctx *c, const double p[3], const double d[3], double a,
                         double b, double tb, double fb)
{
    const double r = 0.61803398874989485;
    double x1 = b - r * (b - a), x2 = a + r * (b - a), q[3], f1, f2;
    axpy(p, x1, d, q);
    f1 = flux(c, q);
    axpy(p, x2, d, q);
    f2 = flux(c, q);
    for (int it = 0; it < AOF_SEARCH_ITERS; it++) {
        if (f1 >= f2) {
            b = x2;
            x2 = x1;
            f2 = f1;
            x1 = b - r * (b - a);
            axpy(p, x1, d, q);
            f1 = flux(c, q);
        } else {
            a = x1;
            x1 = x2;
            f1 = f2;
            x2 = a + r * (b - a);
            axpy(p, x2, d, q);
            f2 = flux(c, q);
        }
    }
    if (f1 > fb) {
        tb = x1;
        fb = f1;
    }
    if (f2 > fb)
        tb = x2;
    return tb;
}

/* Slip-off search (report 3.1): the F maximum on the segment qa .. qb. */
static void segment_max(const sm__aof_ctx *c, const double qa[3], const double qb[3],
                        double out[3])
{
    double v[3] = {qb[0] - qa[0], qb[1] - qa[1], qb[2] - qa[2]}, best = -HUGE_VAL, x[3];
    if (c->o->correction == SM_CORRECTION_LINEAR) {
        /* Fig. 8: evenly spaced samples, qa and qb included */
        for (int s = 0; s <= AOF_LINEAR_SAMPLES; s++) {
            double fx;
            axpy(qa, (double)s / AOF_LINEAR_SAMPLES, v, x);
            fx = flux(c, x);
            if (fx > best) {
                best = fx;
                memcpy(out, x, sizeof x);
            }
        }
        return;
    }
    /* Fig. 9: bisection on the sign of dF/ds (s in [0, 1]); then the best of the bracket
     * and the two end points */
    {
        double lo = 0.0, hi = 1.0, eps = 1e-3, fx;
        for (int it = 0; it < AOF_SEARCH_ITERS && hi - lo > 2 * eps; it++) {
            double mid = 0.5 * (lo + hi), xa[3], xb[3];
            axpy(qa, mid - eps, v, xa);
            axpy(qa, mid + eps, v, xb);
            if (flux(c, xb) > flux(c, xa))
                lo = mid;
            else
                hi = mid;
        }
        const double cand[3] = {0.5 * (lo + hi), 0.0, 1.0};
        for (int k = 0; k < 3; k++) {
            axpy(qa, cand[k], v, x);
            fx = flux(c, x);
            if (fx > best) {
                best = fx;
                memcpy(out, x, sizeof x);
            }
        }
    }
}

/* Sub-cell position of the medial surface near t0 on p + t d. Trilinear F (and phi) are flat
 * over the cell that holds a sheet (a sheet half-way between node layers gives equal F at
 * both), so the F maximum is only cell-accurate. phi along the line is two straight branches
 * away from that cell (phi = phi(p) - t on the approach along the normal, the other side's
 * distance beyond the sheet), exact at the nodes: intersect the lines through samples 2 and
 * 3 cells before and after t0. Keeps t0 when a sample leaves the solid, the slopes do not
 * form a kink, or the intersection is more than 1.5 cells away. */
static double kink(const sm__aof_ctx *c, const double p[3], const double d[3], double t0)
{
    const double h = c->g->h, ts[4] = {t0 - 3 * h, t0 - 2 * h, t0 + 2 * h, t0 + 3 * h};
    double ph[4], a1, b1, a0, b0, t;
    for (int k = 0; k < 4; k++) {
        double x[3];
        if (ts[k] < 0.0)
            return t0;
        axpy(p, ts[k], d, x);
        if (!sm_grid_contains(c->g, x))
            return t0;
        ph[k] = sm_grid_value(c->g, x);
        if (ph[k] >= 0.0)
            return t0;
    }
    a1 = (ph[1] - ph[0]) / h;
    b1 = (ph[3] - ph[2]) / h;
    if (!(b1 - a1 > 0.2))
        return t0;
    a0 = ph[1] - a1 * ts[1];
    b0 = ph[2] - b1 * ts[2];
    t = (b0 - a0) / (a1 - b1);
    return fabs(t - t0) <= 1.5 * h ? t : t0;
}

/* Non-medial vertex: step until F >= delta, climb while F rises, take the maximum. */
static void trace_plain(const sm__aof_ctx *c, const double p[3], sm__aof_trace *t)
{
    const double *d = t->dir, step = c->step;
    double q[3], phq = sm_grid_value(c->g, p), tq = 0.0;
    memcpy(q, p, sizeof q);
    t->outcome = SM__AOF_LIMIT;
    for (size_t s = 1;; s++) {
        double ts = (double)s * step, qf[3], phf, ff;
        if (ts > c->max_len)
            break;
        axpy(p, ts, d, qf);
        if (!solid(c, qf, ts, &phf))
            break;
        if (phf >= phq - AOF_DEC * step) {
            t->outcome = SM__AOF_CROSSED;
            break;
        }
        ff = flux(c, qf);
        t->steps++;
        if (ff >= c->o->delta) {
            /* bracket the maximum: [ta, tc] around the best sample tb */
            double ta = tq, tb = ts, fb = ff, phb = phf, tc = ts, best;
            for (;;) {
                double tn = tb + step, xn[3], phn, fn;
                axpy(p, tn, d, xn);
                if (tn > c->max_len || !solid(c, xn, tn, &phn) || phn >= phb - AOF_DEC * step) {
                    tc = tb;
                    break;
                }
                fn = flux(c, xn);
                t->steps++;
                if (fn <= fb) {
                    tc = tn;
                    break;
                }
                ta = tb;
                tb = tn;
                fb = fn;
                phb = phn;
            }
            best = golden_max(c, p, d, ta, tc, tb, fb);
            best = kink(c, p, d, best);
            best = fmax(0.0, best - c->o->gap);
            axpy(p, best, d, q);
            push(c, t, q);
            t->outcome = SM__AOF_HIT;
            break;
        }
        memcpy(q, qf, sizeof q);
        phq = phf;
        tq = ts;
        push(c, t, q);
    }
    memcpy(t->end, q, sizeof q);
}

/* Medial vertex: step along the medial surface with the slip-off correction (3.1). */
static void trace_medial(const sm__aof_ctx *c, const double p[3], sm__aof_trace *t)
{
    const double step = c->step, fp = flux(c, p);
    const size_t max_steps = (size_t)(4.0 * fmin(c->max_len, 1e9 * step) / step) + 16;
    double d[3], q[3], phq = sm_grid_value(c->g, p);
    memcpy(d, t->dir, sizeof d);
    memcpy(q, p, sizeof q);
    t->outcome = SM__AOF_LIMIT;
    for (size_t s = 0; s < max_steps; s++) {
        double qf[3], phf, ff;
        axpy(q, step, d, qf);
        if (dist3(qf, p) > c->max_len || !solid(c, qf, dist3(qf, p), &phf))
            break;
        ff = flux(c, qf);
        t->steps++;
        if (ff < c->o->delta) {
            double gt[3], gl, qb[3], qs[3], dn[3], ln;
            if (c->o->correction == SM_CORRECTION_NONE) {
                t->outcome = SM__AOF_SLIPPED;
                break;
            }
            /* eq. 15-17: search toward the medial surface, against grad phi */
            sm_grid_gradient(c->g, qf, gt);
            gl = sm_norm3(gt);
            if (gl < 1e-9) {
                t->outcome = SM__AOF_SLIPPED;
                break;
            }
            axpy(qf, -2.0 * step / gl, gt, qb);
            segment_max(c, qf, qb, qs);
            /* eq. 18-19: back-projection onto the step sphere around q */
            for (int k = 0; k < 3; k++)
                dn[k] = qs[k] - q[k];
            ln = sm_norm3(dn);
            if (ln < 1e-12 * step) {
                t->outcome = SM__AOF_SLIPPED;
                break;
            }
            for (int k = 0; k < 3; k++)
                dn[k] /= ln;
            if (sm_dot3(dn, d) < AOF_MAX_TURN_COS) {
                t->outcome = SM__AOF_SLIPPED;
                break;
            }
            axpy(q, step, dn, qf);
            if (dist3(qf, p) > c->max_len || !solid(c, qf, dist3(qf, p), &phf))
                break;
            ff = flux(c, qf);
            if (ff < c->o->delta) {
                t->outcome = SM__AOF_SLIPPED;
                break;
            }
            memcpy(d, dn, sizeof d);
            t->corrected++;
        }
        if (fabs(ff - fp) > c->o->jump * fp) {
            t->outcome = SM__AOF_JUMP;
            break;
        }
        if (phf >= phq - AOF_DEC * step) {
            t->outcome = SM__AOF_CROSSED;
            break;
        }
        memcpy(q, qf, sizeof q);
        phq = phf;
        push(c, t, q);
    }
    memcpy(t->end, q, sizeof q);
}

void sm__aof_trace_vertex(const sm__aof_ctx *c, size_t i, sm__aof_trace *t)
{
    const double *p = c->m->v + 3 * i;
    double n[3], gl, *d = t->dir;
    float *keep = t->pts;
    size_t cap = t->cap;
    memset(t, 0, sizeof *t);
    t->pts = keep;
    t->cap = cap;
    /* eq. 1: the inward direction -grad phi(p); the vertex normal where the field's gradient
     * is too weak or leaves the inward cone of the vertex's triangles */
    sm_grid_gradient(c->g, p, n);
    gl = sm_norm3(n);
    for (int k = 0; k < 3; k++)
        d[k] = gl > 1e-9 ? -n[k] / gl : 0.0;
    if (gl <= 1e-9 || sm__aof_cone_margin(c, i, d) <= 0.05) {
        double dv[3] = {-c->vn[3 * i], -c->vn[3 * i + 1], -c->vn[3 * i + 2]};
        if (sm__aof_cone_margin(c, i, dv) > sm__aof_cone_margin(c, i, d))
            memcpy(d, dv, sizeof dv);
    }
    push(c, t, p);
    t->medial = flux(c, p) >= c->o->delta;
    if (!t->medial) {
        trace_plain(c, p, t);
    } else if (c->o->medial == SM_MEDIAL_IGNORE) {
        t->outcome = SM__AOF_IGNORED;
        memcpy(t->end, p, 3 * sizeof(double));
    } else {
        trace_medial(c, p, t);
    }
}

int sm__aof_segment_ok(const sm__aof_ctx *c, size_t i, const double e[3])
{
    const double *p = c->m->v + 3 * i;
    double v[3] = {e[0] - p[0], e[1] - p[1], e[2] - p[2]}, len = sm_norm3(v), d[3], prev;
    size_t n;
    if (!(len > 1e-12) || len > c->max_len)
        return 0;
    for (int k = 0; k < 3; k++)
        d[k] = v[k] / len;
    if (sm__aof_cone_margin(c, i, d) <= 0.05)
        return 0;
    n = (size_t)ceil(len / c->step);
    prev = sm_grid_value(c->g, p);
    for (size_t s = 1; s <= n; s++) {
        double x[3], ph;
        axpy(p, len * (double)s / (double)n, d, x);
        if (!solid(c, x, len * (double)s / (double)n, &ph) ||
            ph >= prev - AOF_DEC * len / (double)n)
            return 0;
        prev = ph;
    }
    return 1;
}

void sm__aof_set_end(const sm_mesh *m, sm_extrusion *e, size_t i, const double q[3])
{
    const double *p = m->v + 3 * i;
    double v[3] = {q[0] - p[0], q[1] - p[1], q[2] - p[2]}, len = sm_norm3(v);
    if (len > 0.0) {
        for (int k = 0; k < 3; k++)
            e->dir[3 * i + (size_t)k] = v[k] / len;
        e->len[i] = len;
    } else {
        e->len[i] = 0.0;
    }
}

sm_status sm__aof_run(const sm__aof_ctx *c, const sm_progress *p, sm__aof_trace *tr,
                      sm_extrusion *e, sm_method_stats *stats)
{
    const size_t nv = c->m->nv;
    size_t medial = 0, hit = 0, crossed = 0, slipped = 0, jump = 0, ignored = 0, corrected = 0,
           steps = 0;
    volatile int canceled = 0;
#pragma omp parallel for schedule(dynamic, 64) \
    reduction(+ : medial, hit, crossed, slipped, jump, ignored, corrected, steps)
    for (size_t i = 0; i < nv; i++) {
        sm__aof_trace *t = tr + i;
        if (canceled)
            continue;
        sm__aof_trace_vertex(c, i, t);
        memcpy(e->dir + 3 * i, t->dir, 3 * sizeof(double));
        sm__aof_set_end(c->m, e, i, t->end);
        medial += t->medial != 0;
        hit += t->outcome == SM__AOF_HIT;
        crossed += t->outcome == SM__AOF_CROSSED;
        slipped += t->outcome == SM__AOF_SLIPPED;
        jump += t->outcome == SM__AOF_JUMP;
        ignored += t->outcome == SM__AOF_IGNORED;
        corrected += t->corrected;
        steps += t->steps;
        if ((i & 1023) == 0 && sm_progress_canceled(p))
            canceled = 1;
    }
    if (canceled)
        return SM_ECANCELED;
    e->steps = steps;
    if (stats) {
        stats->medial = medial;
        stats->hit_medial = hit;
        stats->crossed = crossed;
        stats->slipped_off = slipped;
        stats->discontinuity = jump;
        stats->ignored = ignored;
        stats->corrected = corrected;
    }
    return SM_OK;
}

void sm__aof_trace_replace(const sm__aof_ctx *c, sm__aof_trace *t, size_t i, const double q[3])
{
    t->npts = 0;
    push(c, t, c->m->v + 3 * i);
    push(c, t, q);
    memcpy(t->end, q, 3 * sizeof(double));
}

sm_status sm__aof_collect_traces(const sm__aof_ctx *c, const sm__aof_trace *tr,
                                 sm_extrusion *e)
{
    const size_t nv = c->m->nv;
    size_t total = 0;
    sm_traces *t;
    if (!c->o->keep_traces)
        return SM_OK;
    t = sm_calloc_array(1, sizeof *t);
    if (!t)
        return SM_ENOMEM;
    for (size_t i = 0; i < nv; i++)
        total += tr[i].npts;
    t->nv = nv;
    t->off = sm_malloc_array(nv + 1, sizeof(size_t));
    t->pts = sm_malloc_array(total, 3 * sizeof(float));
    if (!t->off || !t->pts) {
        sm_traces_destroy(t);
        return SM_ENOMEM;
    }
    t->off[0] = 0;
    for (size_t i = 0; i < nv; i++) {
        if (tr[i].npts)
            memcpy(t->pts + 3 * t->off[i], tr[i].pts, tr[i].npts * 3 * sizeof(float));
        t->off[i + 1] = t->off[i] + tr[i].npts;
    }
    sm_traces_destroy(e->traces);
    e->traces = t;
    return SM_OK;
}

void sm__aof_traces_free(sm__aof_trace *tr, size_t nv)
{
    if (!tr)
        return;
    for (size_t i = 0; i < nv; i++)
        sm_free(tr[i].pts);
    sm_free(tr);
}

/* Vertex adjacency through triangle edges, CSR: the neighbours of v are adj[off[v] ..
 * off[v + 1]), each edge listed once per triangle (twice on a closed surface; the umbrella
 * weights stay uniform). 0 on success. */
static int vertex_adjacency(const sm_mesh *m, size_t **off_out, size_t **adj_out)
{
    size_t *off = sm_calloc_array(m->nv + 1, sizeof(size_t));
    size_t *adj = sm_malloc_array(m->nt, 6 * sizeof(size_t));
    size_t *pos = sm_malloc_array(m->nv, sizeof(size_t));
    *off_out = *adj_out = NULL;
    if (!off || !adj || !pos) {
        sm_free(off);
        sm_free(adj);
        sm_free(pos);
        return -1;
    }
    for (size_t t = 0; t < m->nt; t++)
        for (int k = 0; k < 3; k++)
            off[m->t[3 * t + (size_t)k] + 1] += 2;
    for (size_t i = 0; i < m->nv; i++)
        off[i + 1] += off[i];
    memcpy(pos, off, m->nv * sizeof(size_t));
    for (size_t t = 0; t < m->nt; t++)
        for (int k = 0; k < 3; k++) {
            size_t a = m->t[3 * t + (size_t)k], b = m->t[3 * t + (size_t)(k + 1) % 3];
            adj[pos[a]++] = b;
            adj[pos[b]++] = a;
        }
    sm_free(pos);
    *off_out = off;
    *adj_out = adj;
    return 0;
}

/* FILL (aof.h): medial vertices connected (through medial vertices) to a non-medial one get
 * the harmonic interpolation of the end points, non-medial end points held fixed, where the
 * straight extrusion to it is valid. Returns the number of vertices moved, or (size_t)-1
 * when out of memory. */
static size_t fill_medial(const sm__aof_ctx *c, sm__aof_trace *tr, sm_extrusion *e)
{
    const sm_mesh *m = c->m;
    const size_t nv = m->nv;
    size_t *off = NULL, *adj = NULL, *queue = NULL, filled = 0;
    double *x = NULL;
    unsigned char *reach = NULL;
    size_t head = 0, tail = 0;

    queue = sm_malloc_array(nv, sizeof(size_t));
    x = sm_malloc_array(nv, 3 * sizeof(double));
    reach = sm_calloc_array(nv, 1);
    if (!queue || !x || !reach || vertex_adjacency(m, &off, &adj) != 0) {
        filled = (size_t)-1;
        goto done;
    }
    /* medial vertices reachable from a non-medial one */
    for (size_t i = 0; i < nv; i++) {
        memcpy(x + 3 * i, tr[i].end, 3 * sizeof(double));
        if (!tr[i].medial) {
            reach[i] = 2;
            queue[tail++] = i;
        }
    }
    while (head < tail) {
        size_t v = queue[head++];
        for (size_t k = off[v]; k < off[v + 1]; k++)
            if (!reach[adj[k]]) {
                reach[adj[k]] = 1;
                queue[tail++] = adj[k];
            }
    }
    /* Gauss-Seidel on the umbrella operator, in BFS order (nearest the fixed ones first) */
    for (int it = 0; it < 1000; it++) {
        double change = 0.0;
        for (size_t qi = 0; qi < tail; qi++) {
            size_t v = queue[qi], n = off[v + 1] - off[v];
            double s[3] = {0, 0, 0};
            if (reach[v] != 1 || n == 0)
                continue;
            for (size_t k = off[v]; k < off[v + 1]; k++)
                for (int a = 0; a < 3; a++)
                    s[a] += x[3 * adj[k] + (size_t)a];
            for (int a = 0; a < 3; a++) {
                double nx = s[a] / (double)n;
                change = fmax(change, fabs(nx - x[3 * v + (size_t)a]));
                x[3 * v + (size_t)a] = nx;
            }
        }
        if (change < 1e-4 * c->step)
            break;
    }
    for (size_t v = 0; v < nv; v++) {
        if (reach[v] != 1 || !sm__aof_segment_ok(c, v, x + 3 * v))
            continue;
        sm__aof_set_end(m, e, v, x + 3 * v);
        sm__aof_trace_replace(c, tr + v, v, x + 3 * v);
        filled++;
    }
done:
    sm_free(off);
    sm_free(adj);
    sm_free(queue);
    sm_free(x);
    sm_free(reach);
    return filled;
}

/* Is the inner triangle of t folded over: the cosine between its normal and the surface
 * triangle's at most UNFOLD_COS, with an area above 10 % of the surface triangle's?
 * (Smaller inner triangles are collapsed onto a seam or point, which welding handles; moving
 * them costs fill: cylinder 99.7 -> 98.3 %.) */
#define UNFOLD_COS 0.1
#define UNFOLD_AREA2 1e-2   /* squared area ratio: 10 % */
#define UNFOLD_ITERS 10

static int folded(const sm_mesh *m, const double *x, size_t t)
{
    const uint32_t *q = m->t + 3 * t;
    double u[3], w[3], no[3], ni[3], nn, ii;
    for (int k = 0; k < 3; k++) {
        u[k] = m->v[3 * (size_t)q[1] + (size_t)k] - m->v[3 * (size_t)q[0] + (size_t)k];
        w[k] = m->v[3 * (size_t)q[2] + (size_t)k] - m->v[3 * (size_t)q[0] + (size_t)k];
    }
    no[0] = u[1] * w[2] - u[2] * w[1];
    no[1] = u[2] * w[0] - u[0] * w[2];
    no[2] = u[0] * w[1] - u[1] * w[0];
    for (int k = 0; k < 3; k++) {
        u[k] = x[3 * (size_t)q[1] + (size_t)k] - x[3 * (size_t)q[0] + (size_t)k];
        w[k] = x[3 * (size_t)q[2] + (size_t)k] - x[3 * (size_t)q[0] + (size_t)k];
    }
    ni[0] = u[1] * w[2] - u[2] * w[1];
    ni[1] = u[2] * w[0] - u[0] * w[2];
    ni[2] = u[0] * w[1] - u[1] * w[0];
    nn = sm_dot3(no, no);
    ii = sm_dot3(ni, ni);
    return ii > UNFOLD_AREA2 * nn && sm_dot3(ni, no) <= UNFOLD_COS * sqrt(ii * nn);
}

size_t sm__aof_unfold(const sm__aof_ctx *c, sm__aof_trace *tr, sm_extrusion *e)
{
    const sm_mesh *m = c->m;
    const size_t nv = m->nv;
    size_t *off = NULL, *adj = NULL, moved = 0;
    unsigned char *bad = sm_malloc_array(nv, 1);
    double *x = sm_malloc_array(nv, 3 * sizeof(double));
    if (!bad || !x || vertex_adjacency(m, &off, &adj) != 0) {
        moved = (size_t)-1;
        goto done;
    }
    for (int it = 0; it < UNFOLD_ITERS; it++) {
        size_t nbad = 0;
        for (size_t i = 0; i < nv; i++)
            axpy(m->v + 3 * i, e->len[i], e->dir + 3 * i, x + 3 * i);
        memset(bad, 0, nv);
        for (size_t t = 0; t < m->nt; t++)
            if (folded(m, x, t)) {
                for (int k = 0; k < 3; k++)
                    bad[m->t[3 * t + (size_t)k]] = 1;
                nbad++;
            }
        if (!nbad)
            break;
        /* Jacobi step: every vertex of a folded triangle moves to its neighbours' mean */
        for (size_t v = 0; v < nv; v++) {
            double s[3] = {0, 0, 0}, n = (double)(off[v + 1] - off[v]);
            if (!bad[v] || n == 0)
                continue;
            for (size_t k = off[v]; k < off[v + 1]; k++)
                for (int a = 0; a < 3; a++)
                    s[a] += x[3 * adj[k] + (size_t)a];
            for (int a = 0; a < 3; a++)
                s[a] /= n;
            if (!sm__aof_segment_ok(c, v, s))
                continue;
            sm__aof_set_end(m, e, v, s);
            sm__aof_trace_replace(c, tr + v, v, s);
            moved++;
        }
    }
done:
    sm_free(off);
    sm_free(adj);
    sm_free(bad);
    sm_free(x);
    return moved;
}

sm_status sm_extrude_aof(const sm_mesh *m, const sm_grid *g, const sm_grid *f,
                         const sm_aof_opts *o, const sm_progress *p, sm_extrusion **out,
                         sm_method_stats *stats, sm_report *r)
{
    sm_status st;
    sm__aof_ctx c;
    sm__aof_trace *tr = NULL;
    sm_extrusion *e = NULL;
    sm_method_stats ms;

    *out = NULL;
    memset(&ms, 0, sizeof ms);
    memset(&c, 0, sizeof c);
    if (!f || f->nx != g->nx || f->ny != g->ny || f->nz != g->nz) {
        sm_report_error(r, "aof: the flux field does not match the distance field");
        return SM_EINVAL;
    }
    st = sm__aof_ctx_init(&c, m, g, f, o);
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
    if (o->medial == SM_MEDIAL_FILL) {
        size_t n = fill_medial(&c, tr, e);
        if (n == (size_t)-1) {
            st = SM_ENOMEM;
            goto done;
        }
        ms.filled = n;
    }
    if (o->unfold) {
        size_t n = sm__aof_unfold(&c, tr, e);
        if (n == (size_t)-1) {
            st = SM_ENOMEM;
            goto done;
        }
        ms.unfolded = n;
    }
    st = sm__aof_collect_traces(&c, tr, e);
    if (st != SM_OK)
        goto done;
    if (ms.ignored)
        sm_report_warn(r, "medial_ignored", ms.ignored, -1,
                       "%zu vertices on the medial surface were not extruded (medial = ignore)",
                       ms.ignored);
    sm_progress_update(p, "extrude", 1.0);
    if (stats)
        *stats = ms;
    *out = e;
    e = NULL;
done:
    if (st == SM_ENOMEM)
        sm_report_error(r, "aof: out of memory");
    sm__aof_traces_free(tr, m->nv);
    sm_extrusion_destroy(e);
    sm__aof_ctx_free(&c);
    return st;
}
