/* shellmesh: Embree ray throughput for the potential method (report section 5.1): from points
 * just inside the surface, first hits in the directions of an icosphere, as single rays,
 * packets of 4/8/16 and one stream per point, on 1 and 2 threads.
 * Usage: bench_rays [-j] [-k K] [-d DEPTH] [-p POINTS] [-n RUNS] mesh; -j prints JSON lines. */
#include "core/alloc.h"
#include "core/mesh.h"
#include "proto/read.h"
#include <embree3/rtcore.h>
#include <math.h>
#include <omp.h>
#include <pmmintrin.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <xmmintrin.h>

typedef struct dirs {
    size_t n;
    float *d; /* 3 n unit vectors */
} dirs;

typedef struct job {
    RTCScene scene;
    const float *org; /* 3 np points */
    size_t np;
    const dirs *dir;
} job;

typedef enum mode { M_SINGLE, M_P4, M_P8, M_P16, M_STREAM, M_COUNT } mode;
static const char *const mode_name[M_COUNT] = {"single", "packet4", "packet8", "packet16",
                                               "stream"};

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Icosahedron subdivided k times, vertices pushed onto the unit sphere: 10 4^k + 2 of them
 * (k = 3: the report's 642 directions). Edge midpoints are shared through a small table. */
static int icosphere(int k, dirs *out)
{
    const double t = (1.0 + sqrt(5.0)) / 2.0;
    const double base[12][3] = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0},
                                {0, -1, t}, {0, 1, t}, {0, -1, -t}, {0, 1, -t},
                                {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
    const int faces[20][3] = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                              {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                              {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                              {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
    size_t nv = 12, nf = 20, cap_v = 10 * ((size_t)1 << (2 * k)) + 2;
    size_t cap_f = 20 * ((size_t)1 << (2 * k));
    double *v = sm_malloc_array(3 * cap_v, sizeof *v);
    int *f = sm_malloc_array(3 * cap_f, sizeof *f), *nf2 = sm_malloc_array(3 * cap_f, sizeof *f);
    int *ea = sm_malloc_array(3 * cap_f, sizeof *ea), *eb = sm_malloc_array(3 * cap_f, sizeof *eb);
    int *em = sm_malloc_array(3 * cap_f, sizeof *em), rc = -1;
    if (!v || !f || !nf2 || !ea || !eb || !em)
        goto done;
    memcpy(v, base, sizeof base);
    memcpy(f, faces, sizeof faces);
    for (int level = 0; level < k; level++) {
        size_t ne = 0, nf_new = 0;
        for (size_t i = 0; i < nf; i++) {
            int m[3];
            for (int e = 0; e < 3; e++) {
                int a = f[3 * i + (size_t)e], b = f[3 * i + (size_t)(e + 1) % 3];
                int lo = a < b ? a : b, hi = a < b ? b : a;
                size_t j = 0;
                while (j < ne && (ea[j] != lo || eb[j] != hi))
                    j++;
                if (j == ne) {
                    for (int c = 0; c < 3; c++)
                        v[3 * nv + (size_t)c] = 0.5 * (v[3 * (size_t)a + (size_t)c] +
                                                       v[3 * (size_t)b + (size_t)c]);
                    ea[ne] = lo, eb[ne] = hi, em[ne++] = (int)nv++;
                }
                m[e] = em[j];
            }
            int a = f[3 * i], b = f[3 * i + 1], c = f[3 * i + 2];
            int q[4][3] = {{a, m[0], m[2]}, {m[0], b, m[1]}, {m[2], m[1], c}, {m[0], m[1], m[2]}};
            memcpy(nf2 + 3 * nf_new, q, sizeof q);
            nf_new += 4;
        }
        memcpy(f, nf2, 3 * nf_new * sizeof *f);
        nf = nf_new;
    }
    out->n = nv;
    out->d = sm_malloc_array(3 * nv, sizeof *out->d);
    if (!out->d)
        goto done;
    for (size_t i = 0; i < nv; i++) {
        double *p = v + 3 * i, l = sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
        for (int c = 0; c < 3; c++)
            out->d[3 * i + (size_t)c] = (float)(p[c] / l);
    }
    rc = 0;
done:
    sm_free(v), sm_free(f), sm_free(nf2), sm_free(ea), sm_free(eb), sm_free(em);
    return rc;
}

/* Start points: every vertex moved inward along its area-weighted normal by depth (mesh units),
 * where the potential method's traces begin. */
static float *inner_points(const sm_mesh *m, double depth, size_t np)
{
    double *n = sm_calloc_array(3 * m->nv, sizeof *n);
    float *p = sm_malloc_array(3 * np, sizeof *p);
    if (!n || !p) {
        sm_free(n), sm_free(p);
        return NULL;
    }
    for (size_t t = 0; t < m->nt; t++) {
        const double *a = m->v + 3 * m->t[3 * t], *b = m->v + 3 * m->t[3 * t + 1];
        const double *c = m->v + 3 * m->t[3 * t + 2];
        double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
        double w[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
        double x[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2],
                       u[0] * w[1] - u[1] * w[0]};
        for (int k = 0; k < 3; k++)
            for (int c2 = 0; c2 < 3; c2++)
                n[3 * m->t[3 * t + (size_t)k] + (size_t)c2] += x[c2];
    }
    for (size_t i = 0; i < np; i++) {
        size_t vi = i * m->nv / np;
        double *q = n + 3 * vi, l = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]);
        for (int c = 0; c < 3; c++)
            p[3 * i + (size_t)c] = (float)(m->v[3 * vi + (size_t)c] - depth * q[c] / (l > 0 ? l : 1));
    }
    sm_free(n);
    return p;
}

static void init_ray(struct RTCRayHit *rh, const float *o, const float *d)
{
    memset(rh, 0, sizeof *rh);
    rh->ray.org_x = o[0], rh->ray.org_y = o[1], rh->ray.org_z = o[2];
    rh->ray.dir_x = d[0], rh->ray.dir_y = d[1], rh->ray.dir_z = d[2];
    rh->ray.tnear = 0.0f;
    rh->ray.tfar = INFINITY;
    rh->ray.mask = 0xFFFFFFFFu;
    rh->hit.geomID = RTC_INVALID_GEOMETRY_ID;
    rh->hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
}

/* Packet of width w (4, 8 or 16) in the SOA layout shared by RTCRayHit4/8/16: fills rays
 * [d0, d0 + w) of point o, traces them and adds hits and distances. */
#define PACKET(W)                                                                             \
    static void packet##W(RTCScene s, struct RTCIntersectContext *ctx, const float *o,        \
                          const dirs *dr, size_t d0, size_t *hits, double *sum)               \
    {                                                                                         \
        struct RTCRayHit##W rh;                                                               \
        _Alignas(4 * W) int valid[W]; /* Embree loads the mask as one aligned vector */       \
        memset(&rh, 0, sizeof rh);                                                            \
        for (int i = 0; i < W; i++) {                                                         \
            size_t di = d0 + (size_t)i;                                                       \
            valid[i] = di < dr->n ? -1 : 0;                                                   \
            if (di >= dr->n)                                                                  \
                di = dr->n - 1;                                                               \
            rh.ray.org_x[i] = o[0], rh.ray.org_y[i] = o[1], rh.ray.org_z[i] = o[2];           \
            rh.ray.dir_x[i] = dr->d[3 * di], rh.ray.dir_y[i] = dr->d[3 * di + 1];             \
            rh.ray.dir_z[i] = dr->d[3 * di + 2];                                              \
            rh.ray.tnear[i] = 0.0f, rh.ray.tfar[i] = INFINITY, rh.ray.mask[i] = 0xFFFFFFFFu; \
            rh.hit.geomID[i] = RTC_INVALID_GEOMETRY_ID;                                       \
            rh.hit.instID[0][i] = RTC_INVALID_GEOMETRY_ID;                                    \
        }                                                                                     \
        rtcIntersect##W(valid, s, ctx, &rh);                                                  \
        for (int i = 0; i < W; i++)                                                           \
            if (valid[i] && rh.hit.geomID[i] != RTC_INVALID_GEOMETRY_ID)                      \
                (*hits)++, *sum += rh.ray.tfar[i];                                            \
    }
PACKET(4)
PACKET(8)
PACKET(16)

/* Traces every ray of every point in mode md on nthreads; returns seconds, sets hits and the
 * summed hit distance (the same in every mode when the modes agree). */
static double trace(const job *jb, mode md, int nthreads, size_t *hits_out, double *sum_out)
{
    size_t hits = 0;
    double sum = 0.0, t0 = now();
#pragma omp parallel num_threads(nthreads) reduction(+ : hits, sum)
    {
        struct RTCIntersectContext ctx;
        struct RTCRayHit *stream = NULL;
        _MM_SET_FLUSH_ZERO_MODE(_MM_FLUSH_ZERO_ON);
        _MM_SET_DENORMALS_ZERO_MODE(_MM_DENORMALS_ZERO_ON);
        rtcInitIntersectContext(&ctx);
        if (md == M_STREAM) {
            stream = sm_malloc_array(jb->dir->n, sizeof *stream);
            ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT; /* one origin per stream */
        }
#pragma omp for schedule(dynamic, 16)
        for (size_t p = 0; p < jb->np; p++) {
            const float *o = jb->org + 3 * p;
            const dirs *dr = jb->dir;
            switch (md) {
            case M_SINGLE:
                for (size_t d = 0; d < dr->n; d++) {
                    struct RTCRayHit rh;
                    init_ray(&rh, o, dr->d + 3 * d);
                    rtcIntersect1(jb->scene, &ctx, &rh);
                    if (rh.hit.geomID != RTC_INVALID_GEOMETRY_ID)
                        hits++, sum += rh.ray.tfar;
                }
                break;
            case M_P4:
                for (size_t d = 0; d < dr->n; d += 4)
                    packet4(jb->scene, &ctx, o, dr, d, &hits, &sum);
                break;
            case M_P8:
                for (size_t d = 0; d < dr->n; d += 8)
                    packet8(jb->scene, &ctx, o, dr, d, &hits, &sum);
                break;
            case M_P16:
                for (size_t d = 0; d < dr->n; d += 16)
                    packet16(jb->scene, &ctx, o, dr, d, &hits, &sum);
                break;
            case M_STREAM:
                if (!stream)
                    break;
                for (size_t d = 0; d < dr->n; d++)
                    init_ray(stream + d, o, dr->d + 3 * d);
                rtcIntersect1M(jb->scene, &ctx, stream, (unsigned)dr->n, sizeof *stream);
                for (size_t d = 0; d < dr->n; d++)
                    if (stream[d].hit.geomID != RTC_INVALID_GEOMETRY_ID)
                        hits++, sum += stream[d].ray.tfar;
                break;
            default:
                break;
            }
        }
        sm_free(stream);
    }
    *hits_out = hits;
    *sum_out = sum;
    return now() - t0;
}

/* 1 if Embree's ISA runs this packet width natively (otherwise it splits the packet). */
static int native_packet(RTCDevice dev, mode md)
{
    switch (md) {
    case M_P4: return (int)rtcGetDeviceProperty(dev, RTC_DEVICE_PROPERTY_NATIVE_RAY4_SUPPORTED);
    case M_P8: return (int)rtcGetDeviceProperty(dev, RTC_DEVICE_PROPERTY_NATIVE_RAY8_SUPPORTED);
    case M_P16: return (int)rtcGetDeviceProperty(dev, RTC_DEVICE_PROPERTY_NATIVE_RAY16_SUPPORTED);
    default: return 1;
    }
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv)
{
    int json = 0, k = 3, runs = 3, rc = 1;
    double depth_rel = 0.005;
    size_t np = 0;
    const char *path = NULL;
    sm_report rep;
    sm_mesh *m = NULL;
    dirs dr = {0, NULL};
    float *org = NULL, *vb = NULL;
    unsigned *ib = NULL;
    RTCDevice dev = NULL;
    RTCScene scene = NULL;

    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "-j") == 0)
            json = 1;
        else if (i + 1 < argc && strcmp(argv[i], "-k") == 0)
            k = atoi(argv[++i]);
        else if (i + 1 < argc && strcmp(argv[i], "-d") == 0)
            depth_rel = atof(argv[++i]);
        else if (i + 1 < argc && strcmp(argv[i], "-p") == 0)
            np = (size_t)atol(argv[++i]);
        else if (i + 1 < argc && strcmp(argv[i], "-n") == 0)
            runs = atoi(argv[++i]);
        else
            path = argv[i];
    }
    if (!path || k < 0 || k > 6 || runs < 1) {
        fprintf(stderr, "usage: bench_rays [-j] [-k K] [-d DEPTH] [-p POINTS] [-n RUNS] mesh\n");
        return 2;
    }
    sm_report_init(&rep);
    if (sm_read_mesh_file(path, NULL, &m, &rep) != SM_OK) {
        fprintf(stderr, "bench_rays: %s: %s\n", path, rep.error);
        return 3;
    }
    if (np == 0 || np > m->nv)
        np = m->nv;
    if (icosphere(k, &dr) != 0)
        goto done;
    {
        double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
        for (size_t i = 0; i < m->nv; i++)
            for (int c = 0; c < 3; c++) {
                lo[c] = fmin(lo[c], m->v[3 * i + (size_t)c]);
                hi[c] = fmax(hi[c], m->v[3 * i + (size_t)c]);
            }
        double diag = sqrt((hi[0] - lo[0]) * (hi[0] - lo[0]) + (hi[1] - lo[1]) * (hi[1] - lo[1]) +
                           (hi[2] - lo[2]) * (hi[2] - lo[2]));
        org = inner_points(m, depth_rel * diag, np);
    }
    vb = sm_malloc_array(3 * m->nv + 1, sizeof *vb); /* Embree reads 16 bytes per vertex */
    ib = sm_malloc_array(3 * m->nt, sizeof *ib);
    if (!org || !vb || !ib)
        goto done;
    for (size_t i = 0; i < 3 * m->nv; i++)
        vb[i] = (float)m->v[i];
    vb[3 * m->nv] = 0.0f;
    for (size_t i = 0; i < 3 * m->nt; i++)
        ib[i] = m->t[i];
    dev = rtcNewDevice(NULL);
    if (!dev)
        goto done;
    scene = rtcNewScene(dev);
    rtcSetSceneFlags(scene, RTC_SCENE_FLAG_ROBUST);
    {
        RTCGeometry g = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE);
        rtcSetSharedGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, vb, 0,
                                   3 * sizeof(float), m->nv);
        rtcSetSharedGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, ib, 0,
                                   3 * sizeof(unsigned), m->nt);
        rtcCommitGeometry(g);
        rtcAttachGeometry(scene, g);
        rtcReleaseGeometry(g);
    }
    rtcCommitScene(scene);
    if (rtcGetDeviceError(dev) != RTC_ERROR_NONE)
        goto done;
    if (!json)
        printf("%-9s %3s %10s %8s %9s %10s %6s  (%zu points x %zu directions, %zu triangles)\n",
               "mode", "thr", "rays", "seconds", "Mrays/s", "evals/s", "miss", np, dr.n, m->nt);
    {
        job jb = {scene, org, np, &dr};
        int maxthr = omp_get_max_threads() < 2 ? 1 : 2;
        for (int thr = 1; thr <= maxthr; thr++)
            for (int md = 0; md < M_COUNT; md++) {
                double t[16], sum = 0.0;
                size_t hits = 0, rays = np * dr.n;
                /* Embree 3 takes every packet size on every ISA (non-native ones are split) */
                if (md == M_STREAM &&
                    !rtcGetDeviceProperty(dev, RTC_DEVICE_PROPERTY_RAY_STREAM_SUPPORTED))
                    continue;
                for (int r = 0; r < runs && r < 16; r++)
                    t[r] = trace(&jb, (mode)md, thr, &hits, &sum);
                qsort(t, (size_t)(runs < 16 ? runs : 16), sizeof t[0], cmp_double);
                double med = t[(runs < 16 ? runs : 16) / 2], mr = (double)rays / med / 1e6;
                if (json)
                    printf("{\"mode\": \"%s\", \"threads\": %d, \"points\": %zu, \"dirs\": %zu, "
                           "\"triangles\": %zu, \"rays\": %zu, \"seconds\": %.6f, "
                           "\"mrays_s\": %.4f, \"misses\": %zu, \"mean_hit\": %.6g, "
                           "\"native\": %d}\n",
                           mode_name[md], thr, np, dr.n, m->nt, rays, med, mr, rays - hits,
                           hits ? sum / (double)hits : 0.0, native_packet(dev, (mode)md));
                else
                    printf("%-9s %3d %10zu %8.3f %9.2f %10.0f %6zu\n", mode_name[md], thr, rays,
                           med, mr, mr * 1e6 / (double)dr.n, rays - hits);
                fflush(stdout);
            }
    }
    rc = 0;
done:
    if (rc != 0)
        fprintf(stderr, "bench_rays: setup failed\n");
    if (scene)
        rtcReleaseScene(scene);
    if (dev)
        rtcReleaseDevice(dev);
    sm_free(vb), sm_free(ib), sm_free(org), sm_free(dr.d);
    sm_mesh_destroy(m);
    return rc;
}
