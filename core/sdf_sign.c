/* shellmesh: inside/outside of every SDF node (report section 2): one Embree ray per grid row
 * along each axis collects all crossings; 3-axis median vote. Open meshes: holes are closed by
 * fan patches P, and w_S = w_{S+P} - w_P (generalized winding number, inside >= 0.5). */
#include "alloc.h"
#include "uf.h"
#include "sdf_internal.h"
#include <embree3/rtcore.h>
#include <math.h>
#include <omp.h>
#include <pmmintrin.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <xmmintrin.h>

#define SIGN_ATTEMPTS 3

/* Ray offsets from the node rows in cells: rows never run exactly along mesh faces or edges
 * lying in grid planes. A node nearer to the surface than ~0.006 cells may take the sign of
 * the offset point; its |phi| is that small, so the error stays below 0.012 cells. Retried
 * offsets are used for rows whose crossings do not add up (ray hit an edge exactly). */
static const double sign_jitter[3][SIGN_ATTEMPTS][2] = {
    {{0.00311, 0.00447}, {-0.00423, 0.00291}, {0.00237, -0.00371}},
    {{0.00373, 0.00263}, {-0.00281, -0.00409}, {0.00457, -0.00223}},
    {{0.00239, 0.00419}, {0.00397, -0.00317}, {-0.00353, 0.00251}},
};

typedef struct sign_hit {
    float t;
    uint32_t prim;
} sign_hit;

/* Intersection context extended with the hit list; Embree hands it back to the filter. */
typedef struct hit_ctx {
    struct RTCIntersectContext ctx;
    sign_hit *h;
    size_t n, cap;
    int oom;
} hit_ctx;

typedef struct sign_scene {
    RTCDevice dev;
    RTCScene scene;
    int8_t *orient;       /* 3 per triangle: +1 if a ray along +axis enters through it */
    size_t ntri;          /* mesh + patch triangles */
    double *pv;           /* patch geometry: 3 * 3 * npatch corner coordinates (cells) */
    double *pbox;         /* per patch triangle: bbox lo[3], hi[3], area (cells) */
    size_t npatch;
    size_t ncomp;
    double (*box)[6];     /* per boundary component: grown bbox lo[3], hi[3] (cells) */
    char err[160];
} sign_scene;

static void embree_error(void *ud, enum RTCError code, const char *str)
{
    sign_scene *s = ud;
    if (!s->err[0])
        snprintf(s->err, sizeof s->err, "Embree error %d: %s", (int)code, str ? str : "");
}

static void collect_filter(const struct RTCFilterFunctionNArguments *args)
{
    hit_ctx *hc = (hit_ctx *)args->context;
    const struct RTCRay *ray = (const struct RTCRay *)args->ray;
    const struct RTCHit *hit = (const struct RTCHit *)args->hit;
    if (args->N != 1 || args->valid[0] == 0)
        return;
    args->valid[0] = 0;   /* reject every hit so traversal goes on to the next */
    if (hc->n == hc->cap) {
        size_t cap = hc->cap ? 2 * hc->cap : 64;
        sign_hit *nh = sm_realloc_array(hc->h, cap, sizeof *nh);
        if (!nh) {
            hc->oom = 1;
            return;
        }
        hc->h = nh;
        hc->cap = cap;
    }
    hc->h[hc->n].t = ray->tfar;
    hc->h[hc->n].prim = hit->primID;
    hc->n++;
}

static int cmp_prim(const void *a, const void *b)
{
    const sign_hit *x = a, *y = b;
    return (x->prim > y->prim) - (x->prim < y->prim);
}

static int cmp_t(const void *a, const void *b)
{
    const sign_hit *x = a, *y = b;
    if (x->t != y->t)
        return (x->t > y->t) - (x->t < y->t);
    return (x->prim > y->prim) - (x->prim < y->prim);
}

/* Traces one row: origin `org` (centred cell coordinates), direction +axis, all hits into hc,
 * deduplicated by triangle and sorted along the ray. Returns 0, or -1 when out of memory. */
static int trace_row(const sign_scene *s, hit_ctx *hc, int axis, const float org[3], float tfar)
{
    struct RTCRayHit rh;
    size_t i, w;
    memset(&rh, 0, sizeof rh);
    rh.ray.org_x = org[0];
    rh.ray.org_y = org[1];
    rh.ray.org_z = org[2];
    rh.ray.dir_x = axis == 0 ? 1.0f : 0.0f;
    rh.ray.dir_y = axis == 1 ? 1.0f : 0.0f;
    rh.ray.dir_z = axis == 2 ? 1.0f : 0.0f;
    rh.ray.tnear = 0.0f;
    rh.ray.tfar = tfar;
    rh.ray.time = 0.0f;
    rh.ray.mask = 0xFFFFFFFFu;
    rh.ray.id = 0;
    rh.ray.flags = 0;
    rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
    rh.hit.primID = RTC_INVALID_GEOMETRY_ID;
    rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
    hc->n = 0;
    rtcIntersect1(s->scene, &hc->ctx, &rh);
    if (hc->oom)
        return -1;
    if (hc->n > 1) {
        /* the BVH may report a triangle more than once */
        qsort(hc->h, hc->n, sizeof *hc->h, cmp_prim);
        for (i = 1, w = 1; i < hc->n; i++)
            if (hc->h[i].prim != hc->h[w - 1].prim)
                hc->h[w++] = hc->h[i];
        hc->n = w;
        qsort(hc->h, hc->n, sizeof *hc->h, cmp_t);
    }
    return 0;
}

/* Crossing count before each of n nodes (node q at ray parameter q + 1) as a 2-bit code
 * (count clamped to -1..2, plus 1) into votes[q * stride] at bit `shift`. Returns 1 if the row
 * is consistent (winding: crossings sum to 0; parity: even number of crossings). */
static int row_votes(const sign_scene *s, const hit_ctx *hc, int axis, int winding, int n,
                     uint8_t *votes, size_t stride, int shift)
{
    size_t h = 0;
    int q, c = 0;
    for (q = 0; q < n; q++) {
        int v;
        while (h < hc->n && hc->h[h].t < (float)(q + 1)) {
            c += winding ? s->orient[3 * (size_t)hc->h[h].prim + (size_t)axis] : 1;
            h++;
        }
        v = winding ? c : (c & 1);
        v = v < -1 ? -1 : v > 2 ? 2 : v;
        votes[(size_t)q * stride] = (uint8_t)((votes[(size_t)q * stride] &
                                               ~(3u << shift)) | (unsigned)(v + 1) << shift);
    }
    for (; h < hc->n; h++)
        c += winding ? s->orient[3 * (size_t)hc->h[h].prim + (size_t)axis] : 1;
    return winding ? c == 0 : (c & 1) == 0;
}

/* Rays along `axis` for every row; returns rows still inconsistent after all offsets in
 * *bad. Rows along x are independent; y rows are grouped by z-plane and z rows by y-plane so
 * each thread writes only its own plane of votes. */
static sm_status cast_axis(const sm__sdf_ctx *c, const sign_scene *s, int axis, int winding,
                           uint8_t *votes, size_t *bad)
{
    const int n[3] = {c->nx, c->ny, c->nz};
    const double ctr[3] = {0.5 * (c->nx - 1), 0.5 * (c->ny - 1), 0.5 * (c->nz - 1)};
    const int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
    const size_t sx = 1, sy = (size_t)c->nx, sz = (size_t)c->nx * (size_t)c->ny;
    const size_t stride[3] = {sx, sy, sz};
    long outer = axis == 0 ? (long)c->ny * c->nz : axis == 1 ? c->nz : c->ny;
    int inner = axis == 0 ? 1 : c->nx;
    atomic_int stop = 0, oom = 0;
    size_t nbad = 0;
    long o;

#pragma omp parallel num_threads(c->threads) reduction(+ : nbad)
    {
        unsigned csr = _mm_getcsr();
        hit_ctx hc;
        _MM_SET_FLUSH_ZERO_MODE(_MM_FLUSH_ZERO_ON);
        _MM_SET_DENORMALS_ZERO_MODE(_MM_DENORMALS_ZERO_ON);
        memset(&hc, 0, sizeof hc);
        rtcInitIntersectContext(&hc.ctx);
#pragma omp for schedule(dynamic, 1)
        for (o = 0; o < outer; o++) {
            int u;
            if (atomic_load(&stop) || sm_progress_canceled(c->p)) {
                atomic_store(&stop, 1);
                continue;
            }
            for (u = 0; u < inner; u++) {
                int idx[3], att, ok = 0;
                float org[3];
                size_t base;
                if (axis == 0) {
                    idx[1] = (int)(o % c->ny);
                    idx[2] = (int)(o / c->ny);
                } else if (axis == 1) {
                    idx[0] = u;
                    idx[2] = (int)o;
                } else {
                    idx[0] = u;
                    idx[1] = (int)o;
                }
                idx[axis] = 0;
                base = (size_t)idx[0] * sx + (size_t)idx[1] * sy + (size_t)idx[2] * sz;
                for (att = 0; att < SIGN_ATTEMPTS && !ok; att++) {
                    org[axis] = (float)(-ctr[axis] - 1.0);
                    org[a1] = (float)(idx[a1] - ctr[a1] + sign_jitter[axis][att][0]);
                    org[a2] = (float)(idx[a2] - ctr[a2] + sign_jitter[axis][att][1]);
                    if (trace_row(s, &hc, axis, org, (float)(n[axis] + 1)) != 0) {
                        atomic_store(&oom, 1);
                        atomic_store(&stop, 1);
                        break;
                    }
                    ok = row_votes(s, &hc, axis, winding, n[axis], votes + base,
                                   stride[axis], 2 * axis);
                }
                if (!ok)
                    nbad++;
            }
        }
        sm_free(hc.h);
        _mm_setcsr(csr);
    }
    *bad += nbad;
    if (atomic_load(&oom))
        return SM_ENOMEM;
    return atomic_load(&stop) ? SM_ECANCELED : SM_OK;
}

static int median3(uint8_t v)
{
    int a = v & 3, b = (v >> 2) & 3, c = (v >> 4) & 3;
    int lo = a < b ? a : b, hi = a < b ? b : a;
    return (hi < c ? hi : (lo > c ? lo : c)) - 1;
}

static double solid_angle(const double x[3], const double *tri)
{
    double A[3], B[3], C[3], la, lb, lc, num, den;
    int k;
    for (k = 0; k < 3; k++) {
        A[k] = tri[k] - x[k];
        B[k] = tri[3 + k] - x[k];
        C[k] = tri[6 + k] - x[k];
    }
    la = sqrt(A[0] * A[0] + A[1] * A[1] + A[2] * A[2]);
    lb = sqrt(B[0] * B[0] + B[1] * B[1] + B[2] * B[2]);
    lc = sqrt(C[0] * C[0] + C[1] * C[1] + C[2] * C[2]);
    num = A[0] * (B[1] * C[2] - B[2] * C[1]) + A[1] * (B[2] * C[0] - B[0] * C[2]) +
          A[2] * (B[0] * C[1] - B[1] * C[0]);
    den = la * lb * lc + (A[0] * B[0] + A[1] * B[1] + A[2] * B[2]) * lc +
          (B[0] * C[0] + B[1] * C[1] + B[2] * C[2]) * la +
          (C[0] * A[0] + C[1] * A[1] + C[2] * A[2]) * lb;
    return 2.0 * atan2(num, den);
}

typedef struct edge_key {
    uint64_t key;   /* lo << 32 | hi */
    int s;          /* +1 if the triangle runs lo -> hi */
} edge_key;

static int cmp_edge(const void *a, const void *b)
{
    const edge_key *x = a, *y = b;
    return (x->key > y->key) - (x->key < y->key);
}

/* Boundary half-edges: per undirected edge the net count of its two directions; a nonzero
 * net leaves |net| half-edges without a twin. *be holds 2 * *nbe vertex ids (tail, head). */
static sm_status boundary_edges(const sm_mesh *m, uint32_t **be, size_t *nbe)
{
    edge_key *e = NULL;
    uint32_t *out = NULL;
    size_t ne = 3 * m->nt, i, j, cnt = 0, w = 0;
    sm_status st = SM_OK;
    *be = NULL;
    *nbe = 0;
    e = sm_malloc_array(ne, sizeof *e);
    if (!e) {
        st = SM_ENOMEM;
        goto done;
    }
    for (i = 0; i < m->nt; i++) {
        int k;
        for (k = 0; k < 3; k++) {
            uint32_t a = m->t[3 * i + (size_t)k], b = m->t[3 * i + (size_t)(k + 1) % 3];
            edge_key *q = &e[3 * i + (size_t)k];
            q->key = a < b ? ((uint64_t)a << 32 | b) : ((uint64_t)b << 32 | a);
            q->s = a < b ? 1 : -1;
        }
    }
    qsort(e, ne, sizeof *e, cmp_edge);
    for (i = 0; i < ne; i = j) {
        int net = 0;
        for (j = i; j < ne && e[j].key == e[i].key; j++)
            net += e[j].s;
        cnt += (size_t)abs(net);
    }
    if (cnt == 0)
        goto done;
    out = sm_malloc_array(cnt, 2 * sizeof *out);
    if (!out) {
        st = SM_ENOMEM;
        goto done;
    }
    for (i = 0; i < ne; i = j) {
        int net = 0, r;
        uint32_t lo = (uint32_t)(e[i].key >> 32), hi = (uint32_t)e[i].key;
        for (j = i; j < ne && e[j].key == e[i].key; j++)
            net += e[j].s;
        for (r = 0; r < abs(net); r++) {
            out[2 * w] = net > 0 ? lo : hi;
            out[2 * w + 1] = net > 0 ? hi : lo;
            w++;
        }
    }
    *be = out;
    *nbe = cnt;
    out = NULL;
done:
    sm_free(e);
    sm_free(out);
    return st;
}

/* Fan patches closing the holes: one apex per connected component of boundary edges (the
 * centroid of its vertices), a triangle (head, tail, apex) per boundary half-edge, so the
 * patched surface has no boundary. Fills s->pv, s->box and the patch part of ib/vb. */
static sm_status build_patches(const sm__sdf_ctx *c, const uint32_t *be, size_t nbe,
                               sign_scene *s, double **apex_out, uint32_t **ptri_out)
{
    const sm_mesh *m = c->m;
    uint32_t *par = NULL, *comp = NULL, *ptri = NULL;
    double *apex = NULL, *cnt = NULL, *area = NULL;
    size_t i, ncomp = 0;
    sm_status st = SM_OK;
    *apex_out = NULL;
    *ptri_out = NULL;
    par = sm_malloc_array(m->nv, sizeof *par);
    comp = sm_malloc_array(m->nv, sizeof *comp);
    ptri = sm_malloc_array(nbe, 3 * sizeof *ptri);
    s->pv = sm_malloc_array(nbe, 9 * sizeof *s->pv);
    s->pbox = sm_malloc_array(nbe, 7 * sizeof *s->pbox);
    if (!par || !comp || !ptri || !s->pv || !s->pbox) {
        st = SM_ENOMEM;
        goto done;
    }
    for (i = 0; i < m->nv; i++) {
        par[i] = (uint32_t)i;
        comp[i] = UINT32_MAX;
    }
    for (i = 0; i < nbe; i++) {
        uint32_t ra = sm_uf_find(par, be[2 * i]), rb = sm_uf_find(par, be[2 * i + 1]);
        if (ra != rb)
            par[ra] = rb;
    }
    for (i = 0; i < nbe; i++) {
        uint32_t r = sm_uf_find(par, be[2 * i]);
        if (comp[r] == UINT32_MAX)
            comp[r] = (uint32_t)ncomp++;
    }
    apex = sm_calloc_array(ncomp, 3 * sizeof *apex);
    cnt = sm_calloc_array(ncomp, sizeof *cnt);
    area = sm_calloc_array(ncomp, sizeof *area);
    s->box = sm_malloc_array(ncomp, sizeof *s->box);
    if (!apex || !cnt || !area || !s->box) {
        st = SM_ENOMEM;
        goto done;
    }
    for (i = 0; i < nbe; i++) {
        uint32_t k = comp[sm_uf_find(par, be[2 * i])];
        int a;
        for (a = 0; a < 3; a++)
            apex[3 * k + (size_t)a] += c->v[3 * (size_t)be[2 * i] + (size_t)a];
        cnt[k] += 1.0;
    }
    for (i = 0; i < ncomp; i++) {
        int a;
        for (a = 0; a < 3; a++) {
            apex[3 * i + (size_t)a] /= cnt[i];
            s->box[i][a] = HUGE_VAL;
            s->box[i][3 + a] = -HUGE_VAL;
        }
    }
    for (i = 0; i < nbe; i++) {
        uint32_t k = comp[sm_uf_find(par, be[2 * i])];
        const double *p0 = c->v + 3 * (size_t)be[2 * i + 1], *p1 = c->v + 3 * (size_t)be[2 * i];
        const double *p2 = apex + 3 * (size_t)k;
        double *q = s->pv + 9 * i, e1[3], e2[3], nx, ny, nz;
        int a;
        ptri[3 * i] = be[2 * i + 1];
        ptri[3 * i + 1] = be[2 * i];
        ptri[3 * i + 2] = (uint32_t)(m->nv + k);
        for (a = 0; a < 3; a++) {
            q[a] = p0[a];
            q[3 + a] = p1[a];
            q[6 + a] = p2[a];
            e1[a] = p1[a] - p0[a];
            e2[a] = p2[a] - p0[a];
            s->box[k][a] = fmin(s->box[k][a], fmin(p0[a], fmin(p1[a], p2[a])));
            s->box[k][3 + a] = fmax(s->box[k][3 + a], fmax(p0[a], fmax(p1[a], p2[a])));
        }
        nx = e1[1] * e2[2] - e1[2] * e2[1];
        ny = e1[2] * e2[0] - e1[0] * e2[2];
        nz = e1[0] * e2[1] - e1[1] * e2[0];
        for (a = 0; a < 3; a++) {
            s->pbox[7 * i + (size_t)a] = fmin(p0[a], fmin(p1[a], p2[a]));
            s->pbox[7 * i + 3 + (size_t)a] = fmax(p0[a], fmax(p1[a], p2[a]));
        }
        s->pbox[7 * i + 6] = 0.5 * sqrt(nx * nx + ny * ny + nz * nz);
        area[k] += s->pbox[7 * i + 6];
    }
    /* A patch of area A seen from distance d spans a solid angle <= A / d^2. Outside every
     * box grown by R = sqrt(ncomp A / 2 pi) each component adds < 1 / (2 ncomp) to |w_P|,
     * so |w_P| < 1/2 and the integer winding number of S + P decides alone. +1 cell margin. */
    for (i = 0; i < ncomp; i++) {
        double R = sqrt((double)ncomp * area[i] / (2.0 * M_PI)) + 1.0;
        int a;
        for (a = 0; a < 3; a++) {
            s->box[i][a] -= R;
            s->box[i][3 + a] += R;
        }
    }
    s->npatch = nbe;
    s->ncomp = ncomp;
    *apex_out = apex;
    *ptri_out = ptri;
    apex = NULL;
    ptri = NULL;
done:
    sm_free(par);
    sm_free(comp);
    sm_free(ptri);
    sm_free(apex);
    sm_free(cnt);
    sm_free(area);
    return st;
}

static sm_status build_scene(const sm__sdf_ctx *c, sign_scene *s, const double *apex,
                             const uint32_t *ptri, float **vb_out, uint32_t **ib_out)
{
    const sm_mesh *m = c->m;
    const double ctr[3] = {0.5 * (c->nx - 1), 0.5 * (c->ny - 1), 0.5 * (c->nz - 1)};
    size_t nvert = m->nv + s->ncomp, i;
    float *vb = NULL;
    uint32_t *ib = NULL;
    RTCGeometry geom;
    char cfg[64];
    sm_status st = SM_OK;

    s->ntri = m->nt + s->npatch;
    vb = sm_malloc_array(3 * nvert + 1, sizeof *vb);   /* +1: Embree reads 16 bytes */
    ib = sm_malloc_array(s->ntri, 3 * sizeof *ib);
    s->orient = sm_malloc_array(s->ntri, 3 * sizeof *s->orient);
    *vb_out = vb;
    *ib_out = ib;
    if (!vb || !ib || !s->orient) {
        st = SM_ENOMEM;
        goto done;
    }
    for (i = 0; i < nvert; i++) {
        const double *p = i < m->nv ? c->v + 3 * i : apex + 3 * (i - m->nv);
        int a;
        for (a = 0; a < 3; a++)
            vb[3 * i + (size_t)a] = (float)(p[a] - ctr[a]);
    }
    vb[3 * nvert] = 0.0f;
    memcpy(ib, m->t, m->nt * 3 * sizeof *ib);
    if (s->npatch)
        memcpy(ib + 3 * m->nt, ptri, s->npatch * 3 * sizeof *ib);
    for (i = 0; i < s->ntri; i++) {
        const uint32_t *t = ib + 3 * i;
        const double *p[3];
        double e1[3], e2[3], n[3];
        int a;
        for (a = 0; a < 3; a++)
            p[a] = t[a] < m->nv ? c->v + 3 * (size_t)t[a] : apex + 3 * (size_t)(t[a] - m->nv);
        for (a = 0; a < 3; a++) {
            e1[a] = p[1][a] - p[0][a];
            e2[a] = p[2][a] - p[0][a];
        }
        n[0] = e1[1] * e2[2] - e1[2] * e2[1];
        n[1] = e1[2] * e2[0] - e1[0] * e2[2];
        n[2] = e1[0] * e2[1] - e1[1] * e2[0];
        /* a ray along +axis enters (counts +1) through a face whose normal opposes it */
        for (a = 0; a < 3; a++)
            s->orient[3 * i + (size_t)a] = (int8_t)(n[a] < 0.0 ? 1 : n[a] > 0.0 ? -1 : 0);
    }

    snprintf(cfg, sizeof cfg, "threads=%d", c->threads);
    s->dev = rtcNewDevice(cfg);
    if (!s->dev) {
        sm_report_error(c->r, "sdf: cannot create the Embree device (error %d)",
                        (int)rtcGetDeviceError(NULL));
        st = SM_EEMBREE;
        goto done;
    }
    rtcSetDeviceErrorFunction(s->dev, embree_error, s);
    if (!rtcGetDeviceProperty(s->dev, RTC_DEVICE_PROPERTY_FILTER_FUNCTION_SUPPORTED)) {
        sm_report_error(c->r, "sdf: this Embree build has no filter functions");
        st = SM_EEMBREE;
        goto done;
    }
    s->scene = rtcNewScene(s->dev);
    if (!s->scene) {
        st = SM_EEMBREE;
        goto done;
    }
    rtcSetSceneFlags(s->scene, RTC_SCENE_FLAG_ROBUST);
    geom = rtcNewGeometry(s->dev, RTC_GEOMETRY_TYPE_TRIANGLE);
    if (!geom) {
        st = SM_EEMBREE;
        goto done;
    }
    rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, vb, 0,
                               3 * sizeof *vb, nvert);
    rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, ib, 0,
                               3 * sizeof *ib, s->ntri);
    rtcSetGeometryIntersectFilterFunction(geom, collect_filter);
    rtcCommitGeometry(geom);
    rtcAttachGeometry(s->scene, geom);
    rtcReleaseGeometry(geom);
    rtcCommitScene(s->scene);
    if (s->err[0] || rtcGetDeviceError(s->dev) != RTC_ERROR_NONE)
        st = SM_EEMBREE;
done:
    if (st == SM_EEMBREE && s->err[0])
        sm_report_error(c->r, "sdf: %s", s->err);
    else if (st == SM_EEMBREE)
        sm_report_error(c->r, "sdf: Embree scene setup failed");
    return st;
}

/* Upper bound of one patch triangle's |solid angle| / 4 pi at x: area / (4 pi d^2) with d the
 * distance from x to the triangle's bbox (infinite inside the bbox). */
static double patch_bound(const double *bb, const double x[3])
{
    double d2 = 0.0, e;
    int a;
    for (a = 0; a < 3; a++) {
        e = bb[a] - x[a] > x[a] - bb[3 + a] ? bb[a] - x[a] : x[a] - bb[3 + a];
        if (e > 0.0)
            d2 += e * e;
    }
    return d2 > 0.0 ? bb[6] / (4.0 * M_PI * d2) : HUGE_VAL;
}

/* Nodes inside the patch boxes whose per-triangle bound allows |w_P| >= 1/2 get the exact
 * w_P; the decision there is count - w_P >= 1/2. Bit 7 marks a node decided here, bit 6 is
 * its inside flag; all other nodes keep the integer count's decision. */
static sm_status patch_correction(const sm__sdf_ctx *c, const sign_scene *s, uint8_t *votes)
{
    const int n[3] = {c->nx, c->ny, c->nz};
    atomic_int stop = 0;
    size_t b;
    for (b = 0; b < s->ncomp && !atomic_load(&stop); b++) {
        int lo[3], hi[3], a;
        long k;
        for (a = 0; a < 3; a++) {
            double l = ceil(s->box[b][a]), h = floor(s->box[b][3 + a]);
            lo[a] = l < 0.0 ? 0 : (int)fmin(l, (double)n[a]);
            hi[a] = h > (double)(n[a] - 1) ? n[a] - 1 : (int)fmax(h, -1.0);
        }
#pragma omp parallel for schedule(dynamic, 1) num_threads(c->threads)
        for (k = lo[2]; k <= hi[2]; k++) {
            int i, j;
            if (atomic_load(&stop) || sm_progress_canceled(c->p)) {
                atomic_store(&stop, 1);
                continue;
            }
            for (j = lo[1]; j <= hi[1]; j++)
                for (i = lo[0]; i <= hi[0]; i++) {
                    size_t q = (size_t)i + (size_t)c->nx * ((size_t)j + (size_t)c->ny * (size_t)k);
                    double x[3] = {i, j, (double)k}, w = 0.0, bound = 0.0;
                    size_t t;
                    if (votes[q] & 0x80)
                        continue;
                    /* a patch triangle of area A at bbox distance d adds at most
                     * A / (4 pi d^2) to |w_P|; below 1/2 in all the integer count decides
                     * (most nodes of the box), else sum the solid angles */
                    for (t = 0; t < s->npatch && bound < 0.5; t++)
                        bound += patch_bound(s->pbox + 7 * t, x);
                    if (bound < 0.5)
                        continue;
                    for (t = 0; t < s->npatch; t++)
                        w += solid_angle(x, s->pv + 9 * t);
                    w = median3(votes[q]) - w / (4.0 * M_PI);
                    votes[q] = (uint8_t)(votes[q] | 0x80 | (w >= 0.5 ? 0x40 : 0));
                }
        }
    }
    return atomic_load(&stop) ? SM_ECANCELED : SM_OK;
}

sm_status sm__sdf_sign(const sm__sdf_ctx *c, sm_sign_mode mode, uint8_t *inside)
{
    sign_scene s;
    uint32_t *be = NULL, *ptri = NULL, *ib = NULL;
    double *apex = NULL;
    float *vb = NULL;
    size_t nbe = 0, bad = 0;
    sm_status st;
    int axis, winding;
    long q;

    memset(&s, 0, sizeof s);
    if ((st = boundary_edges(c->m, &be, &nbe)) != SM_OK)
        goto done;
    if (mode == SM_SIGN_AUTO)
        mode = nbe ? SM_SIGN_WINDING : SM_SIGN_PARITY;
    if (nbe)
        sm_report_warn(c->r, mode == SM_SIGN_WINDING ? "sdf_open_winding" : "sdf_open_parity",
                       nbe, (long long)be[0],
                       mode == SM_SIGN_WINDING
                           ? "mesh has %zu boundary edges: SDF sign from the generalized "
                             "winding number"
                           : "mesh has %zu boundary edges: SDF sign by ray parity is "
                             "unreliable",
                       nbe);
    winding = mode == SM_SIGN_WINDING;
    if (winding && nbe && (st = build_patches(c, be, nbe, &s, &apex, &ptri)) != SM_OK)
        goto done;
    if ((st = build_scene(c, &s, apex, ptri, &vb, &ib)) != SM_OK)
        goto done;
    memset(inside, 0, c->nnodes);
    for (axis = 0; axis < 3; axis++) {
        if ((st = cast_axis(c, &s, axis, winding, inside, &bad)) != SM_OK)
            goto done;
        sm_progress_update(c->p, "sdf", c->sign_at + 0.05 * (axis + 1));
    }
    if (bad)
        sm_report_warn(c->r, "sdf_sign_rows", bad, -1,
                       "%zu grid rows had inconsistent ray crossings; their sign comes from "
                       "the other two axes", bad);
    if (s.ncomp && (st = patch_correction(c, &s, inside)) != SM_OK)
        goto done;
#pragma omp parallel for schedule(static) num_threads(c->threads)
    for (q = 0; q < (long)c->nnodes; q++) {
        uint8_t v = inside[q];
        inside[q] = (uint8_t)((v & 0x80) ? (v >> 6) & 1 : median3(v) >= 1);
    }
done:
    if (s.scene)
        rtcReleaseScene(s.scene);
    if (s.dev)
        rtcReleaseDevice(s.dev);
    sm_free(vb);
    sm_free(ib);
    sm_free(be);
    sm_free(ptri);
    sm_free(apex);
    sm_free(s.orient);
    sm_free(s.pv);
    sm_free(s.pbox);
    sm_free(s.box);
    return st;
}
