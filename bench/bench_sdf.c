/* shellmesh: SDF benchmark. Usage:
 *   bench_sdf [-t T[,T...]] [-c SAMPLES] [-x] mesh.obj... N...
 * Prints one row per mesh x N x threads: nodes, wall seconds, CPU seconds (total and per stage:
 * band, sweeps, refinement, sign), M nodes per wall second, and
 * with -c the max |error| in cells and sign mismatches at SAMPLES random nodes vs brute force;
 * with -x the max |error| in cells over every node against an exact closest-point query
 * (Embree BVH, radius started at |phi|) and the number of nodes off by more than 0.05 cells. */
#include "core/alloc.h"
#include "core/mesh.h"
#include "core/sdf.h"
#include "core/sdf_internal.h"
#include <ctype.h>
#include <embree3/rtcore.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* CPU seconds of all threads: on a shared machine wall time overstates the cost. */
static double cpu_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Tiny OBJ reader: "v x y z" and "f i j k ..." (i, i/t, i/t/n, negative indices), fans. */
static sm_mesh *load_obj(const char *path)
{
    FILE *f = fopen(path, "r");
    char line[4096];
    double *v = NULL;
    uint32_t *t = NULL;
    size_t nv = 0, cv = 0, nt = 0, ct = 0;
    sm_mesh *m = NULL;
    if (!f)
        return NULL;
    while (fgets(line, sizeof line, f)) {
        if (line[0] == 'v' && line[1] == ' ') {
            if (nv == cv) {
                cv = cv ? 2 * cv : 1024;
                v = realloc(v, cv * 3 * sizeof *v);
            }
            if (sscanf(line + 2, "%lf %lf %lf", &v[3 * nv], &v[3 * nv + 1], &v[3 * nv + 2]) == 3)
                nv++;
        } else if (line[0] == 'f' && line[1] == ' ') {
            long idx[64];
            int n = 0, k;
            char *p = line + 2, *e;
            while (n < 64) {
                long x = strtol(p, &e, 10);
                if (e == p)
                    break;
                idx[n++] = x < 0 ? (long)nv + x : x - 1;
                p = e;
                while (*p && !isspace((unsigned char)*p))
                    p++;
            }
            for (k = 2; k < n; k++) {
                if (nt == ct) {
                    ct = ct ? 2 * ct : 1024;
                    t = realloc(t, ct * 3 * sizeof *t);
                }
                t[3 * nt] = (uint32_t)idx[0];
                t[3 * nt + 1] = (uint32_t)idx[k - 1];
                t[3 * nt + 2] = (uint32_t)idx[k];
                nt++;
            }
        }
    }
    fclose(f);
    if (sm_mesh_create(nv, nt, &m) == SM_OK) {
        memcpy(m->v, v, nv * 3 * sizeof *v);
        memcpy(m->t, t, nt * 3 * sizeof *t);
    }
    free(v);
    free(t);
    return m;
}

typedef struct stamps {
    double t0, band, sweep, refine, end;
} stamps;

static void on_progress(void *ud, const char *stage, double f)
{
    stamps *s = ud;
    (void)stage;
    if (f <= 0.06)
        s->t0 = cpu_now();
    else if (f > 0.29 && f < 0.31)
        s->band = cpu_now();
    else if (f > 0.59 && f < 0.61)
        s->sweep = cpu_now();
    else if (f > 0.79 && f < 0.81)
        s->refine = cpu_now();
    else if (f >= 1.0)
        s->end = cpu_now();
}

static double solid_angle(const double x[3], const double *a, const double *b,
                          const double *c)
{
    double A[3], B[3], C[3], la, lb, lc, num, den;
    int k;
    for (k = 0; k < 3; k++) {
        A[k] = a[k] - x[k];
        B[k] = b[k] - x[k];
        C[k] = c[k] - x[k];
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

/* Brute force at random nodes: exact unsigned distance over all triangles, sign from the
 * winding number over all triangles. */
static void check(const sm_mesh *m, const sm_grid *g, int samples, double *maxerr,
                  int *signbad)
{
    size_t n = (size_t)g->nx * g->ny * g->nz;
    double me = 0.0;
    int bad = 0, s;
    unsigned long long rng = 88172645463325252ULL;
#pragma omp parallel for schedule(dynamic, 16) reduction(max : me) reduction(+ : bad)
    for (s = 0; s < samples; s++) {
        unsigned long long z = rng + 0x9E3779B97F4A7C15ULL * (unsigned long long)(s + 1);
        size_t q, t;
        double x[3], best = HUGE_VAL, w = 0.0, phi, err;
        int i, j, k;
        z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
        z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
        z ^= z >> 31;
        q = (size_t)(z % n);
        i = (int)(q % (size_t)g->nx);
        j = (int)(q / (size_t)g->nx % (size_t)g->ny);
        k = (int)(q / ((size_t)g->nx * g->ny));
        x[0] = g->origin[0] + g->h * i;
        x[1] = g->origin[1] + g->h * j;
        x[2] = g->origin[2] + g->h * k;
        for (t = 0; t < m->nt; t++) {
            const double *a = m->v + 3 * m->t[3 * t], *b = m->v + 3 * m->t[3 * t + 1];
            const double *c = m->v + 3 * m->t[3 * t + 2];
            double d = sm__point_tri_dist2(x, a, b, c);
            if (d < best)
                best = d;
            w += solid_angle(x, a, b, c);
        }
        w /= 4.0 * M_PI;
        phi = g->phi[q];
        err = fabs(fabs(phi) - sqrt(best)) / g->h;
        if (err > me)
            me = err;
        if (sqrt(best) > 0.02 * g->h && ((phi < 0) != (w >= 0.5)))
            bad++;
    }
    *maxerr = me;
    *signbad = bad;
}

typedef struct pq_data {
    const sm_mesh *m;
    double x[3];
    double best2;
} pq_data;

static bool pq_fn(struct RTCPointQueryFunctionArguments *args)
{
    pq_data *d = args->userPtr;
    const uint32_t *t = d->m->t + 3 * (size_t)args->primID;
    double e = sm__point_tri_dist2(d->x, d->m->v + 3 * t[0], d->m->v + 3 * t[1],
                                   d->m->v + 3 * t[2]);
    if (e < d->best2) {
        d->best2 = e;
        args->query->radius = (float)(sqrt(e) * (1.0 + 1e-5));
        return true;
    }
    return false;
}

static void exact_check(const sm_mesh *m, const sm_grid *g, double *maxerr, long *nbad)
{
    RTCDevice dev = rtcNewDevice(NULL);
    RTCScene sc = rtcNewScene(dev);
    RTCGeometry geo = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE);
    float *vb = rtcSetNewGeometryBuffer(geo, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                        3 * sizeof(float), m->nv + 1);
    uint32_t *ib = rtcSetNewGeometryBuffer(geo, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                           3 * sizeof(uint32_t), m->nt);
    double me = 0.0;
    long bad = 0, k;
    size_t i;
    for (i = 0; i < 3 * m->nv; i++)
        vb[i] = (float)m->v[i];
    memcpy(ib, m->t, m->nt * 3 * sizeof *ib);
    rtcCommitGeometry(geo);
    rtcAttachGeometry(sc, geo);
    rtcReleaseGeometry(geo);
    rtcCommitScene(sc);
#pragma omp parallel for schedule(dynamic, 1) reduction(max : me) reduction(+ : bad)
    for (k = 0; k < g->nz; k++) {
        struct RTCPointQueryContext ctx;
        rtcInitPointQueryContext(&ctx);
        for (int j = 0; j < g->ny; j++)
            for (int ii = 0; ii < g->nx; ii++) {
                struct RTCPointQuery q;
                pq_data d;
                size_t qi = (size_t)ii + (size_t)g->nx * ((size_t)j + (size_t)g->ny * (size_t)k);
                double phi = fabs(g->phi[qi]);
                double err;
                d.m = m;
                d.x[0] = g->origin[0] + g->h * ii;
                d.x[1] = g->origin[1] + g->h * j;
                d.x[2] = g->origin[2] + g->h * (double)k;
                d.best2 = HUGE_VAL;
                q.x = (float)d.x[0];
                q.y = (float)d.x[1];
                q.z = (float)d.x[2];
                q.time = 0.0f;
                q.radius = (float)(phi * (1.0 + 1e-5) + 1e-4 * g->h);
                rtcPointQuery(sc, &q, &ctx, pq_fn, &d);
                if (d.best2 == HUGE_VAL)
                    continue;    /* nothing nearer than phi: phi is exact */
                err = (phi - sqrt(d.best2)) / g->h;
                if (err > me)
                    me = err;
                if (err > 0.05)
                    bad++;
            }
    }
    rtcReleaseScene(sc);
    rtcReleaseDevice(dev);
    *maxerr = me;
    *nbad = bad;
}

int main(int argc, char **argv)
{
    const char *meshes[32];
    int res[32], threads[8], nm = 0, nr = 0, nth = 0, samples = 0, exact = 0, a, status = 0;
    for (a = 1; a < argc; a++) {
        if (!strcmp(argv[a], "-t") && a + 1 < argc) {
            char *p = argv[++a];
            while (*p && nth < 8) {
                threads[nth++] = (int)strtol(p, &p, 10);
                if (*p == ',')
                    p++;
            }
        } else if (!strcmp(argv[a], "-x")) {
            exact = 1;
        } else if (!strcmp(argv[a], "-c") && a + 1 < argc) {
            samples = atoi(argv[++a]);
        } else if (isdigit((unsigned char)argv[a][0]) && nr < 32) {
            res[nr++] = atoi(argv[a]);
        } else if (nm < 32) {
            meshes[nm++] = argv[a];
        }
    }
    if (!nm) {
        fprintf(stderr, "usage: bench_sdf [-t T[,T...]] [-c SAMPLES] [-x] mesh.obj... N...\n");
        return 2;
    }
    if (!nr)
        res[nr++] = 128;
    if (!nth)
        threads[nth++] = 0;
    printf("%-12s %4s %3s %11s %8s %7s | cpu: %6s %6s %6s %6s | %8s", "mesh", "N", "thr",
           "nodes", "seconds", "cpu_s", "band", "sweep", "refine", "sign", "Mnodes/s");
    if (samples)
        printf(" %9s %8s", "maxerr", "signbad");
    if (exact)
        printf(" %9s %8s", "xmaxerr", "x>0.05");
    printf("\n");
    for (int im = 0; im < nm; im++) {
        sm_mesh *m = load_obj(meshes[im]);
        const char *base = strrchr(meshes[im], '/');
        base = base ? base + 1 : meshes[im];
        if (!m || !m->nt) {
            fprintf(stderr, "bench_sdf: cannot read %s\n", meshes[im]);
            sm_mesh_destroy(m);
            status = 1;
            continue;
        }
        for (int ir = 0; ir < nr; ir++)
            for (int it = 0; it < nth; it++) {
                sm_sdf_opts o;
                sm_report rep;
                sm_grid *g = NULL;
                stamps s = {0, 0, 0, 0, 0};
                sm_progress pr = {on_progress, &s, NULL};
                double t0, t1, c0, c1;
                sm_status st;
                size_t n;
                sm_sdf_opts_default(&o);
                o.resolution = res[ir];
                o.threads = threads[it];
                sm_report_init(&rep);
                t0 = now();
                c0 = cpu_now();
                st = sm_sdf_build(m, &o, &pr, &g, &rep);
                t1 = now();
                c1 = cpu_now();
                if (st != SM_OK) {
                    fprintf(stderr, "bench_sdf: %s N=%d: %s (%s)\n", base, res[ir],
                            sm_status_str(st), rep.error);
                    status = 1;
                    continue;
                }
                n = (size_t)g->nx * g->ny * g->nz;
                printf("%-12s %4d %3d %4dx%3dx%3d %8.3f %7.3f |      %6.3f %6.3f %6.3f %6.3f | "
                       "%8.2f", base, res[ir], threads[it], g->nx, g->ny, g->nz, t1 - t0, c1 - c0,
                       s.band - c0, s.sweep - s.band, s.refine - s.sweep, s.end - s.refine,
                       (double)n / (t1 - t0) * 1e-6);
                if (samples) {
                    double me;
                    int sb;
                    check(m, g, samples, &me, &sb);
                    printf(" %9.5f %8d", me, sb);
                }
                if (exact) {
                    double me;
                    long nb;
                    exact_check(m, g, &me, &nb);
                    printf(" %9.5f %8ld", me, nb);
                }
                printf("\n");
                fflush(stdout);
                sm_grid_destroy(g);
            }
        sm_mesh_destroy(m);
    }
    return status;
}
