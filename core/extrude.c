/* shellmesh: line-stepping extrusion in the signed distance field (report section 2,
 * eq. 1-10). phi < 0 inside; grad phi points outward, so a vertex steps along -grad phi. */
#include "extrude.h"
#include "alloc.h"
#include <math.h>
#include <string.h>

sm_status sm_extrusion_create(size_t nv, sm_extrusion **out)
{
    sm_extrusion *e;
    *out = NULL;
    e = sm_calloc_array(1, sizeof *e);
    if (!e)
        return SM_ENOMEM;
    e->dir = sm_calloc_array(nv, 3 * sizeof(double));
    e->len = sm_calloc_array(nv, sizeof(double));
    if (!e->dir || !e->len) {
        sm_extrusion_destroy(e);
        return SM_ENOMEM;
    }
    e->nv = nv;
    *out = e;
    return SM_OK;
}

void sm_traces_destroy(sm_traces *t)
{
    if (!t)
        return;
    sm_free(t->off);
    sm_free(t->pts);
    sm_free(t);
}

void sm_extrusion_destroy(sm_extrusion *e)
{
    if (!e)
        return;
    sm_free(e->dir);
    sm_free(e->len);
    sm_traces_destroy(e->traces);
    sm_free(e);
}

static double sm__norm(const double v[3]) { return sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]); }

/* Smallest cosine between inward direction d and the inward normals of the vertex's
 * triangles (1 = all aligned; <= 0 means d leaves the inward cone). */
static double sm__cone_margin(const double d[3], const double *fn, const size_t *vt_off,
                              const uint32_t *vt, size_t i)
{
    double worst = 1.0;
    for (size_t k = vt_off[i]; k < vt_off[i + 1]; k++) {
        const double *n = fn + 3 * (size_t)vt[k];
        double c = -(d[0] * n[0] + d[1] * n[1] + d[2] * n[2]);
        if (c < worst)
            worst = c;
    }
    return worst;
}

sm_status sm_extrude_sdf(const sm_mesh *m, const sm_grid *g, const sm_extrude_opts *o,
                         const sm_progress *p, sm_extrusion **out, sm_report *r)
{
    sm_status st = SM_OK;
    sm_extrusion *e = NULL;
    double *vn = NULL, *fn = NULL;
    size_t *vt_off = NULL, *cnt = NULL;
    uint32_t *vt = NULL;
    size_t *nsteps = NULL;
    float **tr = NULL;
    const double step = o->step > 0 ? o->step : 0.5 * g->h;
    const size_t max_steps = (size_t)ceil(o->max_length / step) + 1;
    size_t total_steps = 0, replaced = 0;
    volatile int canceled = 0;

    *out = NULL;
    st = sm_extrusion_create(m->nv, &e);
    if (st != SM_OK)
        goto done;
    vn = sm_malloc_array(m->nv, 3 * sizeof(double));
    fn = sm_malloc_array(m->nt, 3 * sizeof(double));
    vt_off = sm_calloc_array(m->nv + 1, sizeof(size_t));
    vt = sm_malloc_array(m->nt, 3 * sizeof(uint32_t));
    cnt = sm_calloc_array(m->nv, sizeof(size_t));
    nsteps = sm_calloc_array(m->nv, sizeof(size_t));
    if (!vn || !fn || !vt_off || !vt || !cnt || !nsteps) {
        st = SM_ENOMEM;
        goto done;
    }
    if (o->keep_traces) {
        tr = sm_calloc_array(m->nv, sizeof(float *));
        if (!tr) {
            st = SM_ENOMEM;
            goto done;
        }
    }
    sm_mesh_vertex_normals(m, vn);
    /* unit outward face normals and the vertex -> triangle incidence lists */
    sm_mesh_face_normals(m, fn);
    sm_mesh_vertex_triangles(m, vt_off, vt);

    sm_progress_update(p, "extrude", 0.0);
#pragma omp parallel for schedule(dynamic, 64) reduction(+ : replaced)
    for (size_t i = 0; i < m->nv; i++) {
        const double *x = m->v + 3 * i;
        double n[3], d[3], q[3], gq[3], len = 0.0, gl;
        size_t s, cap = 0, used = 0;
        float *trace = NULL;
        if (canceled)
            continue;
        /* eq. 1: n = grad phi(p); fall back to the vertex normal when the field's gradient
         * is too weak or leaves the inward cone of the vertex's triangles */
        sm_grid_gradient(g, x, n);
        gl = sm__norm(n);
        for (int k = 0; k < 3; k++)
            d[k] = gl > 1e-9 ? -n[k] / gl : 0.0;
        if (gl <= 1e-9 || sm__cone_margin(d, fn, vt_off, vt, i) <= 0.05) {
            double dv[3] = {-vn[3 * i], -vn[3 * i + 1], -vn[3 * i + 2]};
            if (sm__cone_margin(dv, fn, vt_off, vt, i) > sm__cone_margin(d, fn, vt_off, vt, i)) {
                memcpy(d, dv, sizeof d);
                replaced++;
            }
        }
        for (int k = 0; k < 3; k++)
            n[k] = -d[k]; /* outward unit normal used by the normal test */
        if (tr) {
            cap = 16;
            trace = sm_malloc_array(cap, 3 * sizeof(float));
            if (trace) {
                for (int k = 0; k < 3; k++)
                    trace[k] = (float)x[k];
                used = 1;
            }
        }
        /* eq. 3-4 and 7: step while phi decreases in the direction of n within angle rho */
        for (s = 1; s <= max_steps; s++) {
            double eps = (double)s * step;
            if (eps > o->max_length)
                break;
            for (int k = 0; k < 3; k++)
                q[k] = x[k] + eps * d[k];
            if (!sm_grid_contains(g, q) || sm_grid_value(g, q) >= 0.0)
                break;
            sm_grid_gradient(g, q, gq);
            gl = sm__norm(gq);
            if (gl <= 1e-12 || (gq[0] * n[0] + gq[1] * n[1] + gq[2] * n[2]) / gl <= o->rho)
                break;
            len = eps;
            if (trace) {
                if (used == cap) {
                    float *nt = sm_realloc_array(trace, cap * 2, 3 * sizeof(float));
                    if (nt) {
                        trace = nt;
                        cap *= 2;
                    }
                }
                if (used < cap) {
                    for (int k = 0; k < 3; k++)
                        trace[3 * used + (size_t)k] = (float)q[k];
                    used++;
                }
            }
        }
        nsteps[i] = s;
        e->len[i] = len;
        memcpy(e->dir + 3 * i, d, sizeof d);
        if (tr) {
            tr[i] = trace;
            cnt[i] = used;
        }
        if ((i & 1023) == 0 && sm_progress_canceled(p))
            canceled = 1;
    }
    if (canceled) {
        st = SM_ECANCELED;
        goto done;
    }
    for (size_t i = 0; i < m->nv; i++)
        total_steps += nsteps[i];
    e->steps = total_steps;
    if (replaced)
        sm_report_warn(r, "normal_fallback", replaced, -1,
                       "%zu vertices used the mesh normal because the field gradient left "
                       "the inward cone of their triangles",
                       replaced);
    if (tr) {
        size_t total = 0;
        sm_traces *t = sm_calloc_array(1, sizeof *t);
        if (!t) {
            st = SM_ENOMEM;
            goto done;
        }
        e->traces = t;
        t->nv = m->nv;
        t->off = sm_malloc_array(m->nv + 1, sizeof(size_t));
        for (size_t i = 0; i < m->nv; i++)
            total += tr[i] ? cnt[i] : 0;
        t->pts = sm_malloc_array(total, 3 * sizeof(float));
        if (!t->off || !t->pts) {
            st = SM_ENOMEM;
            goto done;
        }
        t->off[0] = 0;
        for (size_t i = 0; i < m->nv; i++) {
            size_t c = tr[i] ? cnt[i] : 0;
            if (c)
                memcpy(t->pts + 3 * t->off[i], tr[i], c * 3 * sizeof(float));
            t->off[i + 1] = t->off[i] + c;
        }
    }
    sm_progress_update(p, "extrude", 1.0);
    *out = e;
    e = NULL;
done:
    if (tr) {
        for (size_t i = 0; i < m->nv; i++)
            sm_free(tr[i]);
        sm_free(tr);
    }
    sm_extrusion_destroy(e);
    sm_free(vn);
    sm_free(fn);
    sm_free(vt_off);
    sm_free(vt);
    sm_free(cnt);
    sm_free(nsteps);
    return st;
}

size_t sm_extrusion_limit_slope(const sm_mesh *m, sm_extrusion *e, double slope)
{
    size_t changed = 0;
    unsigned char *hit;
    if (slope <= 0)
        return 0;
    hit = sm_calloc_array(m->nv, 1);
    /* Bellman-Ford style sweeps over the triangle edges, forward and backward; lengths only
     * decrease, so it terminates; it converges in a few sweeps on surface meshes. */
    for (int sweep = 0; sweep < 200; sweep++) {
        int any = 0;
        for (size_t pass = 0; pass < 2; pass++)
            for (size_t i = 0; i < m->nt; i++) {
                size_t t = pass ? m->nt - 1 - i : i;
                for (int k = 0; k < 3; k++) {
                    uint32_t a = m->t[3 * t + (size_t)k], b = m->t[3 * t + (size_t)(k + 1) % 3];
                    const double *pa = m->v + 3 * (size_t)a, *pb = m->v + 3 * (size_t)b;
                    double d = sqrt((pa[0] - pb[0]) * (pa[0] - pb[0]) + (pa[1] - pb[1]) * (pa[1] - pb[1]) +
                                    (pa[2] - pb[2]) * (pa[2] - pb[2])) * slope;
                    if (e->len[a] > e->len[b] + d) {
                        e->len[a] = e->len[b] + d;
                        if (hit && !hit[a]) { hit[a] = 1; changed++; }
                        any = 1;
                    } else if (e->len[b] > e->len[a] + d) {
                        e->len[b] = e->len[a] + d;
                        if (hit && !hit[b]) { hit[b] = 1; changed++; }
                        any = 1;
                    }
                }
            }
        if (!any)
            break;
    }
    sm_free(hit);
    return changed;
}

sm_status sm_extrusion_smooth_rough(const sm_mesh *m, sm_extrusion *e, int passes, double rough,
                                    size_t *moved)
{
    const size_t nv = m->nv;
    double *end, *acc, *elen;
    unsigned char *hit;
    size_t n = 0;
    *moved = 0;
    if (passes <= 0 || !nv || !m->nt)
        return SM_OK;
    end = sm_malloc_array(nv, 3 * sizeof(double));
    acc = sm_malloc_array(nv, 4 * sizeof(double));
    elen = sm_calloc_array(nv, 2 * sizeof(double));
    hit = sm_calloc_array(nv, 1);
    if (!end || !acc || !elen || !hit) {
        sm_free(end);
        sm_free(acc);
        sm_free(elen);
        sm_free(hit);
        return SM_ENOMEM;
    }
    /* mean incident edge length (each interior edge is seen from both its triangles) */
    for (size_t t = 0; t < m->nt; t++)
        for (int k = 0; k < 3; k++) {
            uint32_t a = m->t[3 * t + (size_t)k], b = m->t[3 * t + (size_t)(k + 1) % 3];
            const double *pa = m->v + 3 * (size_t)a, *pb = m->v + 3 * (size_t)b;
            double l = sqrt((pa[0] - pb[0]) * (pa[0] - pb[0]) + (pa[1] - pb[1]) * (pa[1] - pb[1]) +
                            (pa[2] - pb[2]) * (pa[2] - pb[2]));
            elen[2 * a] += l;
            elen[2 * a + 1] += 1;
            elen[2 * b] += l;
            elen[2 * b + 1] += 1;
        }
    for (size_t v = 0; v < nv; v++) {
        elen[v] = elen[2 * v + 1] > 0 ? elen[2 * v] / elen[2 * v + 1] : 0;
        for (int k = 0; k < 3; k++)
            end[3 * v + (size_t)k] = m->v[3 * v + (size_t)k] + e->len[v] * e->dir[3 * v + (size_t)k];
    }
    for (int pass = 0; pass < passes; pass++) {
        int any = 0;
        memset(acc, 0, nv * 4 * sizeof(double));
        for (size_t t = 0; t < m->nt; t++)
            for (int k = 0; k < 3; k++) {
                uint32_t a = m->t[3 * t + (size_t)k], b = m->t[3 * t + (size_t)(k + 1) % 3];
                for (int c = 0; c < 3; c++) {
                    acc[4 * (size_t)a + (size_t)c] += end[3 * (size_t)b + (size_t)c];
                    acc[4 * (size_t)b + (size_t)c] += end[3 * (size_t)a + (size_t)c];
                }
                acc[4 * (size_t)a + 3] += 1;
                acc[4 * (size_t)b + 3] += 1;
            }
        /* Jacobi: every move of a pass is computed from the previous pass's end points */
        for (size_t v = 0; v < nv; v++) {
            double d[3], r, w;
            if (!(acc[4 * v + 3] > 0) || !(elen[v] > 0))
                continue;
            for (int c = 0; c < 3; c++) {
                acc[4 * v + (size_t)c] /= acc[4 * v + 3];
                d[c] = acc[4 * v + (size_t)c] - end[3 * v + (size_t)c];
            }
            r = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) / elen[v];
            if (!(r > rough))
                continue;
            w = r >= 2 * rough ? 0.5 : 0.5 * (r - rough) / rough;
            acc[4 * v + 3] = -w; /* the weight, applied below */
            any = 1;
        }
        if (!any)
            break;
        for (size_t v = 0; v < nv; v++)
            if (acc[4 * v + 3] < 0) {
                double w = -acc[4 * v + 3];
                for (int c = 0; c < 3; c++)
                    end[3 * v + (size_t)c] += w * (acc[4 * v + (size_t)c] - end[3 * v + (size_t)c]);
                hit[v] = 1;
            }
    }
    for (size_t v = 0; v < nv; v++) {
        double d[3], l;
        if (!hit[v])
            continue;
        for (int c = 0; c < 3; c++)
            d[c] = end[3 * v + (size_t)c] - m->v[3 * v + (size_t)c];
        l = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        if (!(l > 0))
            continue; /* an end point on its surface point: keep the direction */
        for (int c = 0; c < 3; c++)
            e->dir[3 * v + (size_t)c] = d[c] / l;
        if (l < e->len[v])
            e->len[v] = l;
        n++;
    }
    sm_free(end);
    sm_free(acc);
    sm_free(elen);
    sm_free(hit);
    *moved = n;
    return SM_OK;
}
