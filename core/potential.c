/* shellmesh: the generalized potential field method (report 5.1, 5.2; see potential.h).
 * Rays go through Embree 3 in packets of 16 that share the evaluation point as origin. */
#include "potential.h"
#include "vec3.h"
#include "alloc.h"
#include <embree3/rtcore.h>
#include <math.h>
#include <pmmintrin.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <xmmintrin.h>
#ifdef _OPENMP
#include <omp.h>
#endif

struct sm_potential {
    RTCDevice dev;
    RTCScene scene;
    float *vb;          /* 3 nv + 1 floats, centred on ctr */
    uint32_t *ib;
    double *fn;         /* 3 nt unit face normals (outward for an outward mesh) */
    double ctr[3];
    size_t ndir;
    float *dir;         /* 3 ndir floats, padded to a multiple of 16 rays */
    int m;
    double tmin;        /* ray start offset that clears float rounding at the mesh's scale */
    char err[160];
};

void sm_potential_opts_default(sm_potential_opts *o)
{
    memset(o, 0, sizeof *o);
    o->m = 1;
    o->level = 2;
    o->step = 1.0;
    o->min_step = 0.0;
    o->adaptive = 1;
    o->junction_tol = 0.0;
    o->max_length = 1e300;
    o->max_steps = 0;
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void set_ftz(void)
{
    _MM_SET_FLUSH_ZERO_MODE(_MM_FLUSH_ZERO_ON);
    _MM_SET_DENORMALS_ZERO_MODE(_MM_DENORMALS_ZERO_ON);
}

/* ---- icosphere --------------------------------------------------------------------- */

sm_status sm_icosphere(int level, size_t *n_out, double **dirs_out)
{
    const double t = (1.0 + sqrt(5.0)) / 2.0;
    static const int faces[20][3] = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                                     {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                                     {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                                     {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
    const double base[12][3] = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0},
                                {0, -1, t}, {0, 1, t}, {0, -1, -t}, {0, 1, -t},
                                {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
    size_t nv = 12, nf = 20, cap_v, cap_f, cap_e;
    double *v = NULL;
    uint32_t *f = NULL, *f2 = NULL, *emid = NULL;
    uint64_t *ekey = NULL;
    sm_status st = SM_ENOMEM;
    *n_out = 0;
    *dirs_out = NULL;
    if (level < 0 || level > 6)
        return SM_EINVAL;
    cap_v = 10 * ((size_t)1 << (2 * level)) + 2;
    cap_f = 20 * ((size_t)1 << (2 * level));
    cap_e = 3 * cap_f; /* edge table per level: open addressing, load <= 1/2 */
    v = sm_malloc_array(cap_v, 3 * sizeof *v);
    f = sm_malloc_array(cap_f, 3 * sizeof *f);
    f2 = sm_malloc_array(cap_f, 3 * sizeof *f2);
    ekey = sm_malloc_array(cap_e, sizeof *ekey);
    emid = sm_malloc_array(cap_e, sizeof *emid);
    if (!v || !f || !f2 || !ekey || !emid)
        goto done;
    memcpy(v, base, sizeof base);
    for (size_t i = 0; i < 20; i++)
        for (int c = 0; c < 3; c++)
            f[3 * i + (size_t)c] = (uint32_t)faces[i][c];
    for (int lv = 0; lv < level; lv++) {
        size_t nf2 = 0;
        memset(ekey, 0xff, cap_e * sizeof *ekey);
        for (size_t i = 0; i < nf; i++) {
            uint32_t mid[3], a, b, c;
            for (int e = 0; e < 3; e++) {
                uint32_t p = f[3 * i + (size_t)e], q = f[3 * i + (size_t)(e + 1) % 3];
                uint64_t key = p < q ? ((uint64_t)p << 32 | q) : ((uint64_t)q << 32 | p);
                size_t h = (size_t)((key * 0x9E3779B97F4A7C15ull) >> 20) % cap_e;
                while (ekey[h] != UINT64_MAX && ekey[h] != key)
                    h = (h + 1) % cap_e;
                if (ekey[h] == UINT64_MAX) {
                    ekey[h] = key;
                    for (int k = 0; k < 3; k++)
                        v[3 * nv + (size_t)k] = 0.5 * (v[3 * (size_t)p + (size_t)k] +
                                                       v[3 * (size_t)q + (size_t)k]);
                    emid[h] = (uint32_t)nv++;
                }
                mid[e] = emid[h];
            }
            a = f[3 * i], b = f[3 * i + 1], c = f[3 * i + 2];
            {
                const uint32_t q4[4][3] = {{a, mid[0], mid[2]}, {mid[0], b, mid[1]},
                                           {mid[2], mid[1], c}, {mid[0], mid[1], mid[2]}};
                memcpy(f2 + 3 * nf2, q4, sizeof q4);
                nf2 += 4;
            }
        }
        memcpy(f, f2, nf2 * 3 * sizeof *f);
        nf = nf2;
    }
    for (size_t i = 0; i < nv; i++) {
        double *p = v + 3 * i, l = sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
        p[0] /= l, p[1] /= l, p[2] /= l;
    }
    *n_out = nv;
    *dirs_out = v;
    v = NULL;
    st = SM_OK;
done:
    sm_free(v);
    sm_free(f);
    sm_free(f2);
    sm_free(ekey);
    sm_free(emid);
    return st;
}

/* ---- ray scene --------------------------------------------------------------------- */

static void embree_error(void *ud, enum RTCError code, const char *str)
{
    sm_potential *p = ud;
    if (!p->err[0])
        snprintf(p->err, sizeof p->err, "Embree error %d: %s", (int)code, str ? str : "");
}

void sm_potential_destroy(sm_potential *p)
{
    if (!p)
        return;
    if (p->scene)
        rtcReleaseScene(p->scene);
    if (p->dev)
        rtcReleaseDevice(p->dev);
    sm_free(p->vb);
    sm_free(p->ib);
    sm_free(p->fn);
    sm_free(p->dir);
    sm_free(p);
}

size_t sm_potential_directions(const sm_potential *p) { return p->ndir; }

/* Builds an Embree scene of nv vertices (centred on ctr) and nt triangles into p->dev and p->scene;
 * vb gets the one spare float Embree reads past the last vertex. */
static sm_status build_scene(sm_potential *p, const double *v, size_t nv, const uint32_t *t,
                             size_t nt, int threads, RTCFilterFunctionN filter,
                             sm_report *r)
{
    RTCGeometry geom;
    char cfg[64];
    p->vb = sm_malloc_array(3 * nv + 1, sizeof *p->vb);
    p->ib = sm_malloc_array(nt, 3 * sizeof *p->ib);
    if (!p->vb || !p->ib)
        return SM_ENOMEM;
    for (size_t i = 0; i < nv; i++)
        for (int a = 0; a < 3; a++)
            p->vb[3 * i + (size_t)a] = (float)(v[3 * i + (size_t)a] - p->ctr[a]);
    p->vb[3 * nv] = 0.0f;
    memcpy(p->ib, t, nt * 3 * sizeof *p->ib);
    if (threads > 0)
        snprintf(cfg, sizeof cfg, "threads=%d", threads);
    else
        cfg[0] = '\0';
    p->dev = rtcNewDevice(cfg);
    if (!p->dev) {
        sm_report_error(r, "potential: cannot create the Embree device (error %d)",
                        (int)rtcGetDeviceError(NULL));
        return SM_EEMBREE;
    }
    rtcSetDeviceErrorFunction(p->dev, embree_error, p);
    p->scene = rtcNewScene(p->dev);
    geom = p->scene ? rtcNewGeometry(p->dev, RTC_GEOMETRY_TYPE_TRIANGLE) : NULL;
    if (!geom) {
        sm_report_error(r, "potential: Embree scene setup failed");
        return SM_EEMBREE;
    }
    rtcSetSceneFlags(p->scene, RTC_SCENE_FLAG_ROBUST);
    rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, p->vb, 0,
                               3 * sizeof *p->vb, nv);
    rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, p->ib, 0,
                               3 * sizeof *p->ib, nt);
    if (filter)
        rtcSetGeometryIntersectFilterFunction(geom, filter);
    rtcCommitGeometry(geom);
    rtcAttachGeometry(p->scene, geom);
    rtcReleaseGeometry(geom);
    rtcCommitScene(p->scene);
    if (p->err[0] || rtcGetDeviceError(p->dev) != RTC_ERROR_NONE) {
        sm_report_error(r, "potential: %s", p->err[0] ? p->err : "Embree scene setup failed");
        return SM_EEMBREE;
    }
    return SM_OK;
}

static void mesh_centre(const sm_mesh *m, double ctr[3])
{
    double lo[3], hi[3];
    sm_mesh_bbox(m, lo, hi);
    for (int a = 0; a < 3; a++)
        ctr[a] = 0.5 * (lo[a] + hi[a]);
}

sm_status sm_potential_create(const sm_mesh *m, int level, int exponent, int threads,
                              sm_potential **out, sm_report *r)
{
    sm_potential *p;
    double *d = NULL;
    size_t nd = 0, padded;
    sm_status st;
    *out = NULL;
    if (level < 0 || level > 5 || exponent < 1 || exponent > 8 || m->nt == 0) {
        sm_report_error(r, "potential: bad options (level %d, exponent %d, %zu triangles)",
                        level, exponent, m->nt);
        return SM_EINVAL;
    }
    p = sm_calloc_array(1, sizeof *p);
    if (!p)
        return SM_ENOMEM;
    p->m = exponent;
    mesh_centre(m, p->ctr);
    st = sm_icosphere(level, &nd, &d);
    if (st != SM_OK)
        goto fail;
    p->ndir = nd;
    padded = (nd + 15) / 16 * 16;
    p->dir = sm_malloc_array(padded, 3 * sizeof *p->dir);
    p->fn = sm_malloc_array(m->nt, 3 * sizeof *p->fn);
    if (!p->dir || !p->fn) {
        st = SM_ENOMEM;
        goto fail;
    }
    for (size_t i = 0; i < padded; i++)
        for (int a = 0; a < 3; a++)
            p->dir[3 * i + (size_t)a] = (float)d[3 * (i < nd ? i : nd - 1) + (size_t)a];
    for (size_t i = 0; i < m->nt; i++) {
        const double *a = m->v + 3 * (size_t)m->t[3 * i], *b = m->v + 3 * (size_t)m->t[3 * i + 1];
        const double *c = m->v + 3 * (size_t)m->t[3 * i + 2];
        double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
        double w[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
        double n[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2],
                       u[0] * w[1] - u[1] * w[0]};
        double l = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
        for (int k = 0; k < 3; k++)
            p->fn[3 * i + (size_t)k] = l > 0 ? n[k] / l : 0.0;
    }
    st = build_scene(p, m->v, m->nv, m->t, m->nt, threads, NULL, r);
    if (st != SM_OK)
        goto fail;
    for (size_t i = 0; i < 3 * m->nv; i++)
        p->tmin = fmax(p->tmin, fabs((double)p->vb[i]));
    p->tmin *= 1e-5;   /* ~100 float ulps of the largest centred coordinate */
    sm_free(d);
    *out = p;
    return SM_OK;
fail:
    sm_free(d);
    sm_potential_destroy(p);
    return st;
}

static void init_ray1(struct RTCRayHit *rh, const float o[3], const double d[3], float tfar)
{
    memset(rh, 0, sizeof *rh);
    rh->ray.org_x = o[0], rh->ray.org_y = o[1], rh->ray.org_z = o[2];
    rh->ray.dir_x = (float)d[0], rh->ray.dir_y = (float)d[1], rh->ray.dir_z = (float)d[2];
    rh->ray.tnear = 0.0f;
    rh->ray.tfar = tfar;
    rh->ray.mask = 0xFFFFFFFFu;
    rh->ray.flags = 0;
    rh->ray.time = 0.0f;
    rh->hit.geomID = RTC_INVALID_GEOMETRY_ID;
    rh->hit.primID = RTC_INVALID_GEOMETRY_ID;
    rh->hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
}

void sm_potential_probe_at(const sm_potential *p, const double q[3], sm_potential_probe *out)
{
    struct RTCIntersectContext ctx;
    float o[3];
    double g[3] = {0, 0, 0}, rmin = INFINITY;
    size_t exits = 0, entries = 0, misses = 0;
    const int m = p->m;
    set_ftz();
    rtcInitIntersectContext(&ctx);
    for (int a = 0; a < 3; a++)
        o[a] = (float)(q[a] - p->ctr[a]);
    for (size_t d0 = 0; d0 < p->ndir; d0 += 16) {
        struct RTCRayHit16 rh;
        _Alignas(64) int valid[16];   /* Embree reads the mask as one aligned vector */
        for (int i = 0; i < 16; i++) {
            size_t di = d0 + (size_t)i;
            valid[i] = di < p->ndir ? -1 : 0;
            rh.ray.org_x[i] = o[0], rh.ray.org_y[i] = o[1], rh.ray.org_z[i] = o[2];
            rh.ray.dir_x[i] = p->dir[3 * di];
            rh.ray.dir_y[i] = p->dir[3 * di + 1];
            rh.ray.dir_z[i] = p->dir[3 * di + 2];
            rh.ray.tnear[i] = 0.0f;
            rh.ray.tfar[i] = INFINITY;
            rh.ray.time[i] = 0.0f;
            rh.ray.mask[i] = 0xFFFFFFFFu;
            rh.ray.id[i] = 0;
            rh.ray.flags[i] = 0;
            rh.hit.geomID[i] = RTC_INVALID_GEOMETRY_ID;
            rh.hit.primID[i] = RTC_INVALID_GEOMETRY_ID;
            rh.hit.instID[0][i] = RTC_INVALID_GEOMETRY_ID;
        }
        rtcIntersect16(valid, p->scene, &ctx, &rh);
        for (int i = 0; i < 16; i++) {
            double t, w, dd[3];
            const double *n;
            if (!valid[i])
                continue;
            if (rh.hit.geomID[i] == RTC_INVALID_GEOMETRY_ID) {
                misses++;
                continue;
            }
            t = rh.ray.tfar[i];
            if (t < 1e-30)
                t = 1e-30;
            dd[0] = rh.ray.dir_x[i], dd[1] = rh.ray.dir_y[i], dd[2] = rh.ray.dir_z[i];
            n = p->fn + 3 * (size_t)rh.hit.primID[i];
            if (dd[0] * n[0] + dd[1] * n[1] + dd[2] * n[2] > 0)
                exits++;
            else
                entries++;
            rmin = fmin(rmin, t);
            w = (double)m / pow(t, (double)(m + 1));
            for (int a = 0; a < 3; a++)
                g[a] += w * dd[a];
        }
    }
    memcpy(out->g, g, sizeof g);
    out->rmin = rmin;
    out->exits = exits;
    out->entries = entries;
    out->misses = misses;
}

/* First surface hit along q + t d, t in [tnear, tfar); INFINITY when none. */
static double first_hit(const sm_potential *p, const double q[3], const double d[3],
                        double tnear, double tfar)
{
    struct RTCIntersectContext ctx;
    struct RTCRayHit rh;
    float o[3];
    for (int a = 0; a < 3; a++)
        o[a] = (float)(q[a] - p->ctr[a]);
    rtcInitIntersectContext(&ctx);
    init_ray1(&rh, o, d, (float)tfar);
    rh.ray.tnear = (float)tnear;
    rtcIntersect1(p->scene, &ctx, &rh);
    return rh.hit.geomID == RTC_INVALID_GEOMETRY_ID ? INFINITY : (double)rh.ray.tfar;
}

/* ---- tracing ----------------------------------------------------------------------- */

typedef struct trace_buf {
    double *p;       /* 4 per point: x, y, z, rmin */
    size_t n, cap;
} trace_buf;

static int tb_push(trace_buf *b, const double q[3], double rmin)
{
    if (b->n == b->cap) {
        size_t nc = b->cap ? 2 * b->cap : 64;
        double *np = sm_malloc_array(nc, 4 * sizeof *np);
        if (!np)
            return -1;
        if (b->n)
            memcpy(np, b->p, b->n * 4 * sizeof *np);
        sm_free(b->p);
        b->p = np;
        b->cap = nc;
    }
    memcpy(b->p + 4 * b->n, q, 3 * sizeof *q);
    b->p[4 * b->n + 3] = rmin;
    b->n++;
    return 0;
}

typedef struct trace_stats {
    size_t evaluations, rays, steps, escapes, outside, missed, reversals;
} trace_stats;

static int probe_inside(const sm_potential_probe *pr, size_t ndir)
{
    /* more than half the directions leave through the surface: the point is enclosed (for a
     * closed outward surface every direction does; outside, only those through a hole) */
    return 2 * pr->exits > ndir;
}

/* One trace in progress: the current point, its probe, the step control. */
typedef struct trace_state {
    double q[3];
    sm_potential_probe cur;
    double step, total;
    int bisect, nsteps, active;
} trace_state;

/* Starts the trace of surface vertex v (outward unit normal n) in b: the vertex itself, then
 * a start point just inside. Returns -1 on allocation failure. */
static int trace_begin(const sm_potential *P, const sm_potential_opts *o, const double v[3],
                       const double n[3], trace_buf *b, trace_state *s, trace_stats *ts)
{
    const size_t nd = P->ndir;
    double eps = 0.25 * o->step, t, back[3] = {-n[0], -n[1], -n[2]};
    memset(s, 0, sizeof *s);
    b->n = 0;
    if (tb_push(b, v, 0.0))
        return -1;
    /* a quarter step along the inward normal, or half the way to the first wall behind the
     * vertex (thin parts); where that point is not enclosed (a saddle vertex whose normal
     * grazes its own triangles, an open rim) 4 and 16 times farther */
    for (int tries = 0; tries < 3; tries++, eps *= 4.0) {
        double e = eps;
        t = first_hit(P, v, back, P->tmin, 2.0 * e);
        ts->rays++;
        if (t < 2.0 * e)
            e = 0.5 * t;
        for (int a = 0; a < 3; a++)
            s->q[a] = v[a] + e * back[a];
        sm_potential_probe_at(P, s->q, &s->cur);
        ts->evaluations++, ts->rays += nd, ts->missed += s->cur.misses;
        if (sm_norm3(s->cur.g) > 0 && probe_inside(&s->cur, nd))
            break;
    }
    if (!(sm_norm3(s->cur.g) > 0) || !probe_inside(&s->cur, nd)) {
        return 0; /* not enclosed here (an open rim, a soup): no extrusion */
    }
    if (tb_push(b, s->q, s->cur.rmin))
        return -1;
    s->step = o->step;
    s->active = 1;
    return 0;
}

/* Advances a trace by one accepted step (appended to b; returns 1), or ends it (returns 0:
 * reversal, wall, length or step limit; a reversal appends the midpoint as the end), or -1 on
 * allocation failure. Adaptive: retries with half the step after a reversal (bisection) or
 * a refused end point, the step doubles while the direction is steady and halves where it
 * turns; never longer than the distance to the nearest hit. */
static int trace_advance(const sm_potential *P, const sm_potential_opts *o, trace_buf *b,
                         trace_state *s, trace_stats *ts)
{
    const size_t nd = P->ndir;
    const double s0 = o->step, smin = o->min_step > 0 ? o->min_step : 0.25 * o->step;
    const double smax = 32.0 * s0;
    const int max_steps = o->max_steps > 0 ? o->max_steps : 100000;
    sm_potential_probe nx;
    while (s->nsteps < max_steps && s->total < o->max_length) {
        double st = o->adaptive ? s->step : s0, gl = sm_norm3(s->cur.g), qn[3], d[3], t, c;
        for (int a = 0; a < 3; a++)
            d[a] = -s->cur.g[a] / gl;
        if (o->adaptive && st > s->cur.rmin)
            st = fmax(s->cur.rmin, smin);   /* never farther than the nearest surface point */
        if (st > o->max_length - s->total)
            st = o->max_length - s->total;
        /* segment test: would this step cross the surface? */
        t = first_hit(P, s->q, d, 0.0, st);
        ts->rays++;
        if (t < st) {
            ts->escapes++;
            st = 0.5 * t;
            if (st < 0.5 * smin)
                break;                      /* pressed against a wall: stop inside */
        }
        for (int a = 0; a < 3; a++)
            qn[a] = s->q[a] + st * d[a];
        sm_potential_probe_at(P, qn, &nx);
        ts->evaluations++, ts->rays += nd, ts->missed += nx.misses;
        if (!probe_inside(&nx, nd)) {
            ts->outside++;                  /* outside through a hole: refuse the step */
            if (o->adaptive && st > smin) {
                s->step = 0.5 * st;
                continue;
            }
            break;
        }
        if (!(sm_norm3(nx.g) > 0) || sm_dot3(nx.g, s->cur.g) < 0) {
            /* eq. 35: the gradient reversed, a critical point lies between q and qn */
            if (o->adaptive && st > smin) {
                s->step = 0.5 * st;
                s->bisect = 1;
                continue;
            }
            if (o->adaptive && sm_norm3(nx.g) > 0 &&
                sm_dot3(nx.g, s->cur.g) > -0.5 * sm_norm3(nx.g) * gl) {
                /* turned by less than 120 degrees: the step crossed a valley of E (the
                 * skeleton) rather than a critical point; go on from its midpoint */
                double mq[3];
                for (int a = 0; a < 3; a++)
                    mq[a] = 0.5 * (s->q[a] + qn[a]);
                sm_potential_probe_at(P, mq, &nx);
                ts->evaluations++, ts->rays += nd, ts->missed += nx.misses;
                if (probe_inside(&nx, nd) && sm_norm3(nx.g) > 0) {
                    memcpy(s->q, mq, sizeof mq);
                    s->cur = nx;
                    s->total += 0.5 * st;
                    s->nsteps++;
                    ts->steps++;
                    s->step = smin;
                    return tb_push(b, s->q, s->cur.rmin) ? -1 : 1;
                }
            }
            ts->reversals++;
            for (int a = 0; a < 3; a++)
                s->q[a] = 0.5 * (s->q[a] + qn[a]);
            s->active = 0;
            return tb_push(b, s->q, 0.5 * (s->cur.rmin + nx.rmin)) ? -1 : 0;
        }
        c = sm_dot3(nx.g, s->cur.g) / (sm_norm3(nx.g) * gl);
        memcpy(s->q, qn, sizeof qn);
        s->cur = nx;
        s->total += st;
        s->nsteps++;
        ts->steps++;
        if (o->adaptive) {
            if (c < 0.7)
                s->step = fmax(0.5 * st, smin);   /* turning: shorter steps */
            else if (c > 0.98 && !s->bisect)
                s->step = fmin(2.0 * st, smax);   /* steady: longer steps */
            else
                s->step = st;
        }
        return tb_push(b, s->q, s->cur.rmin) ? -1 : 1;
    }
    s->active = 0;
    return 0;
}

/* ---- junctions (algorithm 5.2) ----------------------------------------------------- */

/* A growing spatial hash of trace segments: cell -> chain of (trace, segment). Segment k of
 * a trace joins its points k and k + 1. */
typedef struct seg_node {
    uint32_t trace, seg, next;
} seg_node;

typedef struct seg_hash {
    uint64_t *key;      /* cap slots, UINT64_MAX = empty */
    uint32_t *head;
    size_t cap, used;
    seg_node *node;
    size_t nnode, node_cap;
    double lo[3], cell;
} seg_hash;

static uint64_t cell_key(int64_t x, int64_t y, int64_t z)
{
    const uint64_t mask = (1u << 21) - 1;
    return ((uint64_t)x & mask) << 42 | ((uint64_t)y & mask) << 21 | ((uint64_t)z & mask);
}

static size_t slot_of(const seg_hash *h, uint64_t key)
{
    size_t i = (size_t)((key * 0x9E3779B97F4A7C15ull) >> 17) & (h->cap - 1);
    while (h->key[i] != UINT64_MAX && h->key[i] != key)
        i = (i + 1) & (h->cap - 1);
    return i;
}

static int hash_grow(seg_hash *h)
{
    size_t oc = h->cap, nc = oc ? 2 * oc : 4096;
    uint64_t *ok = h->key;
    uint32_t *oh = h->head;
    h->key = sm_malloc_array(nc, sizeof *h->key);
    h->head = sm_malloc_array(nc, sizeof *h->head);
    if (!h->key || !h->head) {
        sm_free(h->key), sm_free(h->head);
        h->key = ok, h->head = oh;
        return -1;
    }
    memset(h->key, 0xff, nc * sizeof *h->key);
    h->cap = nc;
    for (size_t i = 0; i < oc; i++)
        if (ok[i] != UINT64_MAX) {
            size_t j = slot_of(h, ok[i]);
            h->key[j] = ok[i];
            h->head[j] = oh[i];
        }
    sm_free(ok), sm_free(oh);
    return 0;
}

static void cell_range(const seg_hash *h, const double *a, const double *b, double pad,
                       int64_t c0[3], int64_t c1[3])
{
    for (int ax = 0; ax < 3; ax++) {
        c0[ax] = (int64_t)floor((fmin(a[ax], b[ax]) - pad - h->lo[ax]) / h->cell);
        c1[ax] = (int64_t)floor((fmax(a[ax], b[ax]) + pad - h->lo[ax]) / h->cell);
    }
}

static int hash_insert(seg_hash *h, const double *a, const double *b, uint32_t trace,
                       uint32_t seg)
{
    int64_t c0[3], c1[3];
    cell_range(h, a, b, 0.0, c0, c1);
    for (int64_t z = c0[2]; z <= c1[2]; z++)
        for (int64_t y = c0[1]; y <= c1[1]; y++)
            for (int64_t x = c0[0]; x <= c1[0]; x++) {
                uint64_t key = cell_key(x, y, z);
                size_t i;
                if (2 * (h->used + 1) > h->cap && hash_grow(h))
                    return -1;
                if (h->nnode == h->node_cap) {
                    size_t nc = h->node_cap ? 2 * h->node_cap : 4096;
                    seg_node *nn = sm_malloc_array(nc, sizeof *nn);
                    if (!nn)
                        return -1;
                    if (h->nnode)
                        memcpy(nn, h->node, h->nnode * sizeof *nn);
                    sm_free(h->node);
                    h->node = nn;
                    h->node_cap = nc;
                }
                i = slot_of(h, key);
                if (h->key[i] == UINT64_MAX) {
                    h->key[i] = key;
                    h->head[i] = UINT32_MAX;
                    h->used++;
                }
                h->node[h->nnode].trace = trace;
                h->node[h->nnode].seg = seg;
                h->node[h->nnode].next = h->head[i];
                h->head[i] = (uint32_t)h->nnode++;
            }
    return 0;
}

static void hash_free(seg_hash *h)
{
    sm_free(h->key);
    sm_free(h->head);
    sm_free(h->node);
}

static int cmp_u64(const void *a, const void *b)
{
    uint64_t x = *(const uint64_t *)a, y = *(const uint64_t *)b;
    return (x > y) - (x < y);
}

/* Closest points of segments [a0, a1] and [b0, b1]: parameters s, t in [0, 1]; returns the
 * squared distance. */
static double seg_seg(const double *a0, const double *a1, const double *b0, const double *b1,
                      double *s_out, double *t_out)
{
    double d1[3], d2[3], r[3], a, e, f, s, t, c, bb, den, dd[3];
    for (int k = 0; k < 3; k++) {
        d1[k] = a1[k] - a0[k];
        d2[k] = b1[k] - b0[k];
        r[k] = a0[k] - b0[k];
    }
    a = sm_dot3(d1, d1), e = sm_dot3(d2, d2), f = sm_dot3(d2, r);
    if (a <= 1e-300 && e <= 1e-300) {
        s = t = 0;
    } else if (a <= 1e-300) {
        s = 0;
        t = fmin(fmax(f / e, 0), 1);
    } else {
        c = sm_dot3(d1, r);
        if (e <= 1e-300) {
            t = 0;
            s = fmin(fmax(-c / a, 0), 1);
        } else {
            bb = sm_dot3(d1, d2);
            den = a * e - bb * bb;
            s = den > 0 ? fmin(fmax((bb * f - c * e) / den, 0), 1) : 0;
            t = (bb * s + f) / e;
            if (t < 0) {
                t = 0;
                s = fmin(fmax(-c / a, 0), 1);
            } else if (t > 1) {
                t = 1;
                s = fmin(fmax((bb - c) / a, 0), 1);
            }
        }
    }
    for (int k = 0; k < 3; k++)
        dd[k] = (a0[k] + s * d1[k]) - (b0[k] + t * d2[k]);
    *s_out = s;
    *t_out = t;
    return sm_dot3(dd, dd);
}

/* The first junction of each trace: the smallest position (segment index + parameter) at
 * which another trace came within tol, found by the trace itself or by the other one. */
typedef struct junction {
    double pos;          /* along the trace; INFINITY = none */
    double at[3];
    size_t owner;        /* the trace this one ran into (its own detection), or SIZE_MAX */
    size_t by;           /* the trace whose test found the meeting at pos (ties: the lowest) */
    double own_pos, own_at[3];
} junction;

/* Tests the newest segment of trace i (points n-2, n-1 of tb[i]) against the hash. Meetings
 * count when both segment ends lie deeper than tol and the start vertices are more than
 * 2 tol apart (neighbours that start together have not met). Returns 1 on a meeting: the
 * point on the other trace goes to jn[i], and the other trace learns of it too. */
static int meet_test(const seg_hash *h, const sm_mesh *m, const trace_buf *tb, size_t i,
                     double tol, const size_t *root, junction *jn)
{
    const trace_buf *b = &tb[i];
    const double *a0 = b->p + 4 * (b->n - 2), *a1 = b->p + 4 * (b->n - 1), *v0 = m->v + 3 * i;
    double best_s = 2.0, best_t = 0, at[3];
    size_t best_j = SIZE_MAX, best_k = 0;
    int64_t c0[3], c1[3];
    if (a0[3] <= tol || a1[3] <= tol || h->cap == 0)
        return 0;
    cell_range(h, a0, a1, tol, c0, c1);
    for (int64_t z = c0[2]; z <= c1[2]; z++)
        for (int64_t y = c0[1]; y <= c1[1]; y++)
            for (int64_t x = c0[0]; x <= c1[0]; x++) {
                size_t sl = slot_of(h, cell_key(x, y, z));
                if (h->key[sl] == UINT64_MAX)
                    continue;
                for (uint32_t nd = h->head[sl]; nd != UINT32_MAX; nd = h->node[nd].next) {
                    size_t j = h->node[nd].trace, k = h->node[nd].seg;
                    const double *c = tb[j].p + 4 * k, *d = tb[j].p + 4 * (k + 1);
                    const double *w0 = m->v + 3 * j;
                    double s, t, dv[3] = {v0[0] - w0[0], v0[1] - w0[1], v0[2] - w0[2]};
                    if (j == i || c[3] <= tol || d[3] <= tol || sm_dot3(dv, dv) <= 4 * tol * tol)
                        continue;
                    if (root && root[j] == i)
                        continue;   /* it merged into this one: no cycles */
                    if (seg_seg(a0, a1, c, d, &s, &t) < tol * tol && s < best_s) {
                        best_s = s, best_t = t, best_j = j, best_k = k;
                    }
                }
            }
    if (best_j == SIZE_MAX)
        return 0;
    {
        const double *c = tb[best_j].p + 4 * best_k, *d = tb[best_j].p + 4 * (best_k + 1);
        for (int ax = 0; ax < 3; ax++)
            at[ax] = c[ax] + best_t * (d[ax] - c[ax]);
    }
    jn[i].own_pos = (double)(b->n - 2) + best_s;
    memcpy(jn[i].own_at, at, sizeof at);
    jn[i].owner = best_j;
    /* jn[x].pos is the smallest of the meetings on x, found by x or by others in any order
     * (threads): kept as a minimum under one lock, ties to the same point either way */
#pragma omp critical(sm_potential_junction)
    {
        double pos = (double)best_k + best_t;
        if (jn[i].own_pos < jn[i].pos || (jn[i].own_pos == jn[i].pos && i < jn[i].by)) {
            jn[i].pos = jn[i].own_pos;
            jn[i].by = i;
            memcpy(jn[i].at, at, sizeof at);
        }
        if (pos < jn[best_j].pos || (pos == jn[best_j].pos && i < jn[best_j].by)) {
            jn[best_j].pos = pos;
            jn[best_j].by = i;
            memcpy(jn[best_j].at, at, sizeof at);
        }
    }
    return 1;
}

/* Smallest cosine between the inward direction d and the inward normals of vertex i's
 * triangles (<= 0: d leaves the inward cone). */
static double cone_margin(const double d[3], const double *fn, const size_t *vt_off,
                          const uint32_t *vt, size_t i)
{
    double worst = 1.0;
    for (size_t k = vt_off[i]; k < vt_off[i + 1]; k++) {
        const double *n = fn + 3 * (size_t)vt[k];
        double c = -sm_dot3(d, n);
        if (c < worst)
            worst = c;
    }
    return worst;
}

/* 1 if some edge of m is used by one triangle only (the surface has holes). */
static int has_boundary(const sm_mesh *m, int *out)
{
    size_t ne = 3 * m->nt;
    uint64_t *k = sm_malloc_array(ne ? ne : 1, sizeof *k);
    *out = 0;
    if (!k)
        return -1;
    for (size_t t = 0; t < m->nt; t++)
        for (int e = 0; e < 3; e++) {
            uint64_t a = m->t[3 * t + (size_t)e], b = m->t[3 * t + (size_t)(e + 1) % 3];
            k[3 * t + (size_t)e] = a < b ? (a << 32 | b) : (b << 32 | a);
        }
    qsort(k, ne, sizeof *k, cmp_u64);
    for (size_t i = 0; i < ne && !*out;) {
        size_t j = i;
        while (j < ne && k[j] == k[i])
            j++;
        *out = j - i == 1;
        i = j;
    }
    sm_free(k);
    return 0;
}

/* ---- the method ---------------------------------------------------------------------- */

/* auto trace end: a basin is a star when every triangle's inner side sees its point at a
 * height of at least this share of the point's distance (prisms then become positive tets) */
#define SM__STAR_MARGIN 1e-3

/* what the end choice of one vertex reads */
typedef struct end_ctx {
    const sm_mesh *m;
    const sm_potential *P;
    const trace_buf *tb;
    const junction *jn;
    size_t *seen;
    const size_t *vt_off;
    const uint32_t *vt;
    const double *nrm;
    int open;
    double max_length;
    /* out */
    size_t root_of;       /* critical: the trace whose end was the first candidate */
    int junction;         /* the vertex had a junction candidate */
    const double *key_at; /* its junction site (for counting sites), or NULL */
} end_ctx;

/* 1 if vertex i reaches q in a straight line: the direction stays in the inward cone of its
 * triangles, the segment meets no surface on the way and (open input) q lies inside; then
 * *len and dir are set */
static int end_reaches(const end_ctx *c, size_t i, const double q[3], double *len,
                       double dir[3])
{
    const double *v = c->m->v + 3 * i;
    double d[3], l;
    for (int a = 0; a < 3; a++)
        d[a] = q[a] - v[a];
    l = sm_norm3(d);
    if (!(l > 0))
        return 0;
    for (int a = 0; a < 3; a++)
        d[a] /= l;
    if (cone_margin(d, c->P->fn, c->vt_off, c->vt, i) > 0.05 &&
        first_hit(c->P, v, d, c->P->tmin, l) >= l &&
        (!c->open || sm_mesh_winding_number(c->m, q) >= 0.5)) {
        *len = l;
        memcpy(dir, d, 3 * sizeof(double));
        return 1;
    }
    return 0;
}

/* Sets vertex i's extrusion in e. crit: the end of the trace it merged into (then its own
 * junction), else the first junction along its trace (report 5.2); then the trace's own points
 * from there back: the first whose straight segment from the vertex stays in the inward cone
 * of its triangles and meets no surface on the way (a trace bends, its chord may cut a
 * corner). Returns the index of the candidate taken (0: the first), -1 if none (length 0,
 * along the inward normal). */
static int end_choose(end_ctx *c, size_t i, int crit, sm_extrusion *e)
{
    const double *cand[3];
    const trace_buf *b = &c->tb[i];
    const junction *jn = c->jn;
    double best_l = 0, best_d[3];
    int found = -1, nc = 0, tried = 0;
    size_t last = b->n ? b->n - 1 : 0;
    c->root_of = SIZE_MAX;
    c->junction = 0;
    c->key_at = NULL;
    if (crit && jn[i].owner != SIZE_MAX) {
        /* merged flow lines share their future: the end of the trace this one ran into,
         * followed while that one ran into another (a cycle: traces that met each other in
         * the same round; the walk stops at the first repeat) */
        size_t j = jn[i].owner;
        c->seen[i] = i + 1;
        while (jn[j].owner != SIZE_MAX && c->seen[j] != i + 1) {
            c->seen[j] = i + 1;
            j = jn[j].owner;
        }
        c->root_of = j;
        cand[nc++] = c->tb[j].p + 4 * (c->tb[j].n - 1);
        cand[nc++] = jn[i].own_at;
        last = (size_t)floor(jn[i].own_pos);
        c->junction = 1;
    } else if (!crit && isfinite(jn[i].pos)) {
        cand[nc++] = jn[i].at;
        last = (size_t)floor(jn[i].pos);
        c->junction = 1;
    } else if (crit && jn[i].owner == SIZE_MAX && b->n > 1) {
        /* a trace that ran into none: its own end is the critical point of its basin */
        c->root_of = i;
    }
    if (nc)
        c->key_at = cand[nc - 1];
    if (b->n && last > b->n - 1)
        last = b->n - 1;
    for (int k = 0; k < nc && found < 0; k++, tried++)
        if (end_reaches(c, i, cand[k], &best_l, best_d))
            found = tried;
    for (size_t k = last; found < 0 && k >= 1 && k < b->n; k--, tried++)
        if (end_reaches(c, i, b->p + 4 * k, &best_l, best_d))
            found = tried;
    if (found < 0) {
        for (int a = 0; a < 3; a++)
            best_d[a] = -c->nrm[3 * i + (size_t)a];
        best_l = 0.0;
    }
    memcpy(e->dir + 3 * i, best_d, sizeof best_d);
    e->len[i] = fmin(best_l, c->max_length);
    return found;
}

sm_status sm_extrude_potential(const sm_mesh *m, const sm_potential_opts *o,
                               const sm_progress *pr, sm_extrusion **out, sm_method_stats *ms,
                               sm_report *r)
{
    sm_potential *P = NULL;
    sm_extrusion *e = NULL;
    trace_buf *tb = NULL;
    trace_state *ts_all = NULL;
    junction *jn = NULL;
    double *nrm = NULL, t0, tol = o->junction_tol;
    size_t nv = m->nv, nsites = 0, njv = 0, nactive, *vt_off = NULL, fallback = 0;
    uint32_t *vt = NULL;
    unsigned char *stepped = NULL;
    size_t *root = NULL, *stamp = NULL, walk = 0;
    seg_hash hs;
    trace_stats tot;
    int fail = 0, open = 0, nthr = o->threads > 0 ? o->threads : omp_get_max_threads();
    size_t cut_back = 0, crit_v = 0;
    sm_status st;

    *out = NULL;
    memset(&tot, 0, sizeof tot);
    memset(&hs, 0, sizeof hs);
    if (!(o->step > 0) || !(o->min_step >= 0) || !(o->junction_tol >= 0) ||
        !(o->max_length > 0)) {
        sm_report_error(r, "potential: step, min_step, junction_tol and max_length must be "
                           "positive");
        return SM_EINVAL;
    }
    st = sm_potential_create(m, o->level, o->m, o->threads, &P, r);
    if (st != SM_OK)
        return st;
    st = sm_extrusion_create(nv, &e);
    if (st != SM_OK)
        goto done;
    nrm = sm_malloc_array(nv ? nv : 1, 3 * sizeof *nrm);
    tb = sm_calloc_array(nv ? nv : 1, sizeof *tb);
    ts_all = sm_calloc_array(nv ? nv : 1, sizeof *ts_all);
    jn = sm_malloc_array(nv ? nv : 1, sizeof *jn);
    stepped = sm_calloc_array(nv ? nv : 1, 1);
    root = sm_malloc_array(nv ? nv : 1, sizeof *root);
    stamp = sm_calloc_array(nv ? nv : 1, sizeof *stamp);
    vt_off = sm_calloc_array(nv + 1, sizeof *vt_off);
    vt = sm_malloc_array(3 * m->nt, sizeof *vt);
    if (!nrm || !tb || !ts_all || !jn || !stepped || !root || !stamp || !vt_off || !vt) {
        st = SM_ENOMEM;
        goto done;
    }
    sm_mesh_vertex_normals(m, nrm);
    for (size_t i = 0; i < nv; i++)
        jn[i].pos = jn[i].own_pos = INFINITY, jn[i].owner = jn[i].by = SIZE_MAX, root[i] = i;
    {
        double lo[3], hi[3];
        sm_mesh_bbox(m, lo, hi);
        hs.cell = fmax(4.0 * tol, o->step);
        for (int a = 0; a < 3; a++)
            hs.lo[a] = lo[a] - 4.0 * hs.cell;
    }
    t0 = now_s();
    sm_progress_update(pr, "extrude", 0.0);
#pragma omp parallel num_threads(nthr)
    {
        trace_stats ts;
        memset(&ts, 0, sizeof ts);
        set_ftz();
#pragma omp for schedule(dynamic, 16)
        for (size_t i = 0; i < nv; i++)
            if (trace_begin(P, o, m->v + 3 * i, nrm + 3 * i, &tb[i], &ts_all[i], &ts) != 0) {
#pragma omp atomic write
                fail = 1;
            }
#pragma omp critical(sm_potential_stats)
        {
            tot.evaluations += ts.evaluations, tot.rays += ts.rays, tot.missed += ts.missed;
        }
    }
    /* all traces advance in lockstep, one step per round: a trace that meets one already
     * there stops at its first junction (5.2) and costs no further rays */
    for (int round = 0; !fail; round++) {
        nactive = 0;
        for (size_t i = 0; i < nv; i++)
            nactive += ts_all[i].active;
        if (!nactive)
            break;
        if (sm_progress_canceled(pr)) {
            st = SM_ECANCELED;
            goto done;
        }
#pragma omp parallel num_threads(nthr)
        {
            trace_stats ts;
            memset(&ts, 0, sizeof ts);
            set_ftz();
#pragma omp for schedule(dynamic, 4)
            for (size_t i = 0; i < nv; i++) {
                int rc;
                stepped[i] = 0;
                if (!ts_all[i].active)
                    continue;
                rc = trace_advance(P, o, &tb[i], &ts_all[i], &ts);
                if (rc < 0) {
#pragma omp atomic write
                    fail = 1;
                } else if (rc > 0) {
                    stepped[i] = 1;
                }
            }
#pragma omp critical(sm_potential_stats)
            {
                tot.evaluations += ts.evaluations, tot.rays += ts.rays;
                tot.steps += ts.steps, tot.escapes += ts.escapes, tot.outside += ts.outside;
                tot.missed += ts.missed, tot.reversals += ts.reversals;
            }
            if (tol > 0) {
#pragma omp for schedule(dynamic, 32)
                for (size_t i = 0; i < nv; i++)
                    if (stepped[i] && meet_test(&hs, m, tb, i, tol, o->critical ? root : NULL, jn))
                        ts_all[i].active = 0;
            }
        }
        if (tol > 0 && o->critical)
            for (size_t i = 0; i < nv; i++) {
                /* traces that ran into each other in the same round form a cycle of
                 * merges: its first trace goes on, so that the group still reaches a
                 * critical point */
                size_t j = i, lo;
                if (!stepped[i] || jn[i].owner == SIZE_MAX)
                    continue;
                walk++;
                while (j != SIZE_MAX && stamp[j] != walk) {
                    stamp[j] = walk;
                    j = jn[j].owner;
                }
                if (j == SIZE_MAX)
                    continue;
                lo = j;
                for (size_t k = jn[j].owner; k != j; k = jn[k].owner)
                    lo = k < lo ? k : lo;
                jn[lo].owner = SIZE_MAX;
                jn[lo].pos = jn[lo].own_pos = INFINITY;
                jn[lo].by = SIZE_MAX;
                ts_all[lo].active = 1;
            }
        if (tol > 0 && o->critical) {
            /* root[i]: the trace at the end of i's chain of merges (i itself if none) */
            for (size_t i = 0; i < nv; i++) {
                size_t j = i, hops = 0;
                while (jn[j].owner != SIZE_MAX && hops++ < 64)
                    j = jn[j].owner;
                root[i] = j;
            }
        }
        if (tol > 0)
            for (size_t i = 0; i < nv && !fail; i++)
                if (stepped[i] && hash_insert(&hs, tb[i].p + 4 * (tb[i].n - 2),
                                              tb[i].p + 4 * (tb[i].n - 1), (uint32_t)i,
                                              (uint32_t)(tb[i].n - 2)))
                    fail = 1;
        sm_progress_update(pr, "extrude", fmin(0.9, 0.9 * (1.0 - (double)nactive / (double)nv)));
        (void)round;
    }
    if (fail) {
        st = SM_ENOMEM;
        goto done;
    }
    if (has_boundary(m, &open)) {
        st = SM_ENOMEM;
        goto done;
    }
    if (open) {
        /* the ray test per step sees only the surface it hits: with holes, make sure by the
         * winding number that no trace ends outside (walk back to its last inside point) */
#pragma omp parallel for schedule(dynamic, 8) num_threads(nthr) reduction(+ : cut_back)
        for (size_t i = 0; i < nv; i++) {
            trace_buf *b = &tb[i];
            size_t n0 = b->n;
            while (b->n > 1 && sm_mesh_winding_number(m, b->p + 4 * (b->n - 1)) < 0.5)
                b->n--;
            cut_back += b->n < n0;
        }
    }
    /* vertex -> triangles, for the inward-cone test (face normals: the probe's) */
    sm_mesh_vertex_triangles(m, vt_off, vt);
    {
        uint64_t *keys = sm_malloc_array(nv ? nv : 1, sizeof *keys);
        size_t nk = 0, *seen = sm_calloc_array(nv ? nv : 1, sizeof *seen);
        size_t *basin = NULL;
        unsigned char *star = NULL;
        end_ctx ec;
        if (!keys || !seen) {
            sm_free(keys);
            sm_free(seen);
            st = SM_ENOMEM;
            goto done;
        }
        ec.m = m, ec.P = P, ec.tb = tb, ec.jn = jn, ec.seen = seen, ec.vt_off = vt_off;
        ec.vt = vt, ec.nrm = nrm, ec.open = open, ec.max_length = o->max_length;
        if (o->critical == 2) {
            /* auto: the critical end where it makes a star (next comment), else the first
             * junction. A basin is the set of vertices that took the end of the same merged
             * trace; its prisms become tets toward that one point, valid when every triangle
             * of the basin sees the point on its inner side. Convex parts (box, sphere,
             * torus) are such stars and get a shell without a repair; on the folded parts of
             * other shapes one point gathers vertices from faces that look away from it
             * (rocker-arm: 1,649 inner points on one point, 232,510 crossing face pairs to
             * repair), and there the first junction is the better end */
            basin = sm_malloc_array(nv ? nv : 1, sizeof *basin);
            star = sm_malloc_array(nv ? nv : 1, 1);
            if (!basin || !star) {
                sm_free(keys);
                sm_free(seen);
                sm_free(basin);
                sm_free(star);
                st = SM_ENOMEM;
                goto done;
            }
            for (size_t i = 0; i < nv; i++)
                star[i] = 1;
            for (size_t i = 0; i < nv; i++) {
                int which = end_choose(&ec, i, 1, e);
                basin[i] = ec.root_of;
                if (which != 0 && ec.root_of != SIZE_MAX)
                    star[ec.root_of] = 0; /* a vertex that cannot reach the point */
            }
            for (size_t t = 0; t < m->nt; t++) {
                const uint32_t *tv = m->t + 3 * t;
                size_t b = basin[tv[0]];
                const double *a = m->v + 3 * (size_t)tv[0], *bb = m->v + 3 * (size_t)tv[1];
                const double *c = m->v + 3 * (size_t)tv[2], *q;
                double u[3], w[3], n[3], d[3], h, nn;
                if (b == SIZE_MAX || basin[tv[1]] != b || basin[tv[2]] != b || !star[b])
                    continue;
                q = tb[b].p + 4 * (tb[b].n - 1);
                for (int k = 0; k < 3; k++)
                    u[k] = bb[k] - a[k], w[k] = c[k] - a[k], d[k] = q[k] - a[k];
                sm_cross3(u, w, n);
                nn = sm_norm3(n);
                h = nn > 0 ? -sm_dot3(d, n) / nn : 0; /* height of q over the inner side */
                if (!(h > SM__STAR_MARGIN * sm_norm3(d)))
                    star[b] = 0;
            }
            for (size_t i = 0; i < nv; i++)
                if (basin[i] != SIZE_MAX && !star[basin[i]])
                    basin[i] = SIZE_MAX;
        }
        for (size_t i = 0; i < nv; i++) {
            int crit = o->critical == 1 || (o->critical == 2 && basin[i] != SIZE_MAX);
            int which = end_choose(&ec, i, crit, e);
            if (which > 0)
                fallback++;
            njv += ec.junction;
            crit_v += crit && o->critical == 2;
            if (ec.key_at)
                keys[nk++] = cell_key((int64_t)floor((ec.key_at[0] - hs.lo[0]) / tol),
                                      (int64_t)floor((ec.key_at[1] - hs.lo[1]) / tol),
                                      (int64_t)floor((ec.key_at[2] - hs.lo[2]) / tol));
        }
        if (nk)
            qsort(keys, nk, sizeof *keys, cmp_u64);
        for (size_t i = 0; i < nk; i++)
            nsites += i == 0 || keys[i] != keys[i - 1];
        sm_free(keys);
        sm_free(seen);
        sm_free(basin);
        sm_free(star);
    }
    if (cut_back)
        sm_report_warn(r, "traces_cut_back", cut_back, -1,
                       "%zu traces ended outside the open surface (winding number < 0.5) and "
                       "were cut back to their last point inside", cut_back);
    if (fallback)
        sm_report_warn(r, "cone_fallback", fallback, -1,
                       "%zu vertices took a shallower point of their trace: the straight "
                       "segment to their extrusion point left the inward cone of their "
                       "triangles or crossed the surface", fallback);
    e->steps = tot.steps;
    if (o->keep_traces) {
        sm_traces *t = sm_calloc_array(1, sizeof *t);
        size_t total = 0;
        if (!t) {
            st = SM_ENOMEM;
            goto done;
        }
        e->traces = t;
        t->nv = nv;
        for (size_t i = 0; i < nv; i++)
            total += tb[i].n;
        t->off = sm_malloc_array(nv + 1, sizeof *t->off);
        t->pts = sm_malloc_array(total ? total : 1, 3 * sizeof *t->pts);
        if (!t->off || !t->pts) {
            st = SM_ENOMEM;
            goto done;
        }
        t->off[0] = 0;
        for (size_t i = 0; i < nv; i++) {
            for (size_t k = 0; k < tb[i].n; k++)
                for (int a = 0; a < 3; a++)
                    t->pts[3 * (t->off[i] + k) + (size_t)a] = (float)tb[i].p[4 * k + (size_t)a];
            t->off[i + 1] = t->off[i] + tb[i].n;
        }
    }
    if (ms) {
        ms->rays = tot.rays;
        ms->evaluations = tot.evaluations;
        ms->steps = tot.steps;
        ms->escapes = tot.escapes;
        ms->outside = tot.outside;
        ms->missed_rays = tot.missed;
        ms->reversals = tot.reversals;
        ms->junctions = nsites;
        ms->junction_vertices = njv;
        ms->critical_vertices = crit_v;
        ms->trace_seconds = now_s() - t0;
    }
    if (tot.missed)
        sm_report_warn(r, "missed_rays", tot.missed, -1,
                       "%zu potential rays hit nothing (they left through holes or the input "
                       "is open)", tot.missed);
    sm_progress_update(pr, "extrude", 1.0);
    *out = e;
    e = NULL;
    st = SM_OK;
done:
    if (tb)
        for (size_t i = 0; i < nv; i++)
            sm_free(tb[i].p);
    hash_free(&hs);
    sm_free(tb);
    sm_free(ts_all);
    sm_free(jn);
    sm_free(stepped);
    sm_free(root);
    sm_free(stamp);
    sm_free(vt_off);
    sm_free(vt);
    sm_free(nrm);
    sm_extrusion_destroy(e);
    sm_potential_destroy(P);
    return st;
}

/* ---- post-processing (end of 5.2) ----------------------------------------------------- */

typedef struct post_ctx {
    struct RTCIntersectContext ctx;  /* first: Embree hands back this pointer */
    const uint32_t *tri;             /* 2 nt triangles: surface, then inner (vertex + nv) */
    const double *inner;             /* nv inner points */
    size_t nv;
    uint32_t vertex;                 /* the segment's vertex */
    double tol2;                     /* squared weld tolerance */
} post_ctx;

static void post_filter(const struct RTCFilterFunctionNArguments *args)
{
    const post_ctx *c = (const post_ctx *)(const void *)args->context;
    const struct RTCHit *hit = (const struct RTCHit *)args->hit;
    const uint32_t *t;
    const double *pi = c->inner + 3 * (size_t)c->vertex;
    if (args->N != 1)
        return;
    t = c->tri + 3 * (size_t)hit->primID;
    for (int k = 0; k < 3; k++) {
        uint32_t w = t[k] >= c->nv ? t[k] - (uint32_t)c->nv : t[k];
        if (w == c->vertex) {
            args->valid[0] = 0;   /* a face of the segment's own vertex */
            return;
        }
        if (t[k] >= c->nv) {
            const double *pj = c->inner + 3 * (size_t)w;
            double dx = pj[0] - pi[0], dy = pj[1] - pi[1], dz = pj[2] - pi[2];
            if (dx * dx + dy * dy + dz * dz <= c->tol2) {
                args->valid[0] = 0;   /* welded to the segment's end point */
                return;
            }
        }
    }
}

sm_status sm_potential_postprocess(const sm_mesh *m, sm_extrusion *e, double weld_tol,
                                   int rounds, int threads, size_t *shortened, sm_report *r)
{
    size_t nv = m->nv, nt = m->nt, count = 0;
    double *pv = NULL;
    uint32_t *tri = NULL;
    unsigned char *mark = NULL;
    sm_status st = SM_OK;
    *shortened = 0;
    if (nv == 0 || nt == 0)
        return SM_OK;
    pv = sm_malloc_array(2 * nv, 3 * sizeof *pv);
    tri = sm_malloc_array(2 * nt, 3 * sizeof *tri);
    mark = sm_calloc_array(nv, 1);
    if (!pv || !tri || !mark) {
        st = SM_ENOMEM;
        goto done;
    }
    memcpy(pv, m->v, nv * 3 * sizeof *pv);
    for (size_t i = 0; i < 3 * nt; i++) {
        tri[i] = m->t[i];
        tri[3 * nt + i] = m->t[i] + (uint32_t)nv;
    }
    for (int round = 0; round < rounds; round++) {
        sm_potential *S = sm_calloc_array(1, sizeof *S);
        size_t changed = 0;
        if (!S) {
            st = SM_ENOMEM;
            goto done;
        }
        mesh_centre(m, S->ctr);
        for (size_t i = 0; i < nv; i++)
            for (int a = 0; a < 3; a++)
                pv[3 * (nv + i) + (size_t)a] =
                    m->v[3 * i + (size_t)a] + e->len[i] * e->dir[3 * i + (size_t)a];
        st = build_scene(S, pv, 2 * nv, tri, 2 * nt, threads, post_filter, r);
        if (st != SM_OK) {
            sm_potential_destroy(S);
            goto done;
        }
#pragma omp parallel num_threads(threads > 0 ? threads : omp_get_max_threads()) \
    reduction(+ : changed)
        {
            post_ctx pc;
            set_ftz();
            rtcInitIntersectContext(&pc.ctx);
            pc.tri = tri;
            pc.inner = pv + 3 * nv;
            pc.nv = nv;
            pc.tol2 = weld_tol * weld_tol;
#pragma omp for schedule(dynamic, 64)
            for (size_t i = 0; i < nv; i++) {
                struct RTCRayHit rh;
                float o[3];
                if (!(e->len[i] > 0))
                    continue;
                for (int a = 0; a < 3; a++)
                    o[a] = (float)(m->v[3 * i + (size_t)a] - S->ctr[a]);
                pc.vertex = (uint32_t)i;
                init_ray1(&rh, o, e->dir + 3 * i, (float)e->len[i]);
                rtcIntersect1(S->scene, &pc.ctx, &rh);
                if (rh.hit.geomID != RTC_INVALID_GEOMETRY_ID && rh.ray.tfar < e->len[i]) {
                    e->len[i] = 0.9 * (double)rh.ray.tfar;
                    mark[i] = 1;
                    changed++;
                }
            }
        }
        sm_potential_destroy(S);
        if (!changed)
            break;
    }
    for (size_t i = 0; i < nv; i++)
        count += mark[i];
    *shortened = count;
done:
    sm_free(pv);
    sm_free(tri);
    sm_free(mark);
    return st;
}
