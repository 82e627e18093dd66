/* shellmesh: timing of sm_repair on the bunny and on a synthetic ~1M-triangle UV sphere
 * (clean, inside out with every third triangle reversed, and as an unwelded STL soup).
 * Usage: bench_repair [data_dir] [nlat nlon]; prints one line per case. */
#include "core/alloc.h"
#include "core/mesh.h"
#include "core/repair.h"
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static double now(clockid_t id)
{
    struct timespec ts;
    clock_gettime(id, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static sm_mesh *load_obj(const char *path)
{
    char line[256];
    size_t nv = 0, nt = 0, iv = 0, it = 0;
    sm_mesh *m = NULL;
    FILE *f = fopen(path, "r");
    if (!f)
        return NULL;
    while (fgets(line, sizeof line, f)) {
        nv += line[0] == 'v' && line[1] == ' ';
        nt += line[0] == 'f' && line[1] == ' ';
    }
    if (sm_mesh_create(nv, nt, &m) != SM_OK) {
        fclose(f);
        return NULL;
    }
    rewind(f);
    while (fgets(line, sizeof line, f)) {
        char *s = line + 2;
        if (line[0] == 'v' && line[1] == ' ' && iv < nv) {
            for (int k = 0; k < 3; k++)
                m->v[3 * iv + (size_t)k] = strtod(s, &s);
            iv++;
        } else if (line[0] == 'f' && line[1] == ' ' && it < nt) {
            for (int k = 0; k < 3; k++) {
                m->t[3 * it + (size_t)k] = (uint32_t)(strtol(s, &s, 10) - 1);
                while (*s && *s != ' ')
                    s++;
            }
            it++;
        }
    }
    fclose(f);
    return m;
}

static sm_mesh *sphere(int nlat, int nlon)
{
    size_t nv = 2 + (size_t)(nlat - 1) * (size_t)nlon, nt = 2 * (size_t)nlon * (size_t)(nlat - 1);
    size_t t = 0;
    sm_mesh *m = NULL;
    if (sm_mesh_create(nv, nt, &m) != SM_OK)
        return NULL;
    m->v[2] = 1.0;
    m->v[3 * (nv - 1) + 2] = -1.0;
    for (int i = 1; i < nlat; i++)
        for (int j = 0; j < nlon; j++) {
            double th = M_PI * i / nlat, ph = 2 * M_PI * j / nlon;
            double *p = m->v + 3 * (1 + (size_t)(i - 1) * (size_t)nlon + (size_t)j);
            p[0] = sin(th) * cos(ph);
            p[1] = sin(th) * sin(ph);
            p[2] = cos(th);
        }
#define RING(i, j) ((uint32_t)(1 + (size_t)((i) - 1) * (size_t)nlon + (size_t)((j) % nlon)))
    for (int j = 0; j < nlon; j++) {
        uint32_t *q = m->t + 3 * t++;
        q[0] = 0, q[1] = RING(1, j), q[2] = RING(1, j + 1);
    }
    for (int i = 1; i < nlat - 1; i++)
        for (int j = 0; j < nlon; j++) {
            uint32_t a = RING(i, j), b = RING(i, j + 1), c = RING(i + 1, j), d = RING(i + 1, j + 1);
            uint32_t *q = m->t + 3 * t;
            q[0] = a, q[1] = c, q[2] = b, q[3] = b, q[4] = c, q[5] = d;
            t += 2;
        }
    for (int j = 0; j < nlon; j++) {
        uint32_t *q = m->t + 3 * t++;
        q[0] = RING(nlat - 1, j), q[1] = (uint32_t)(nv - 1), q[2] = RING(nlat - 1, j + 1);
    }
#undef RING
    return m;
}

static void bench(const char *name, const sm_mesh *in)
{
    sm_mesh *m = NULL;
    sm_report r;
    sm_repair_stats st;
    double t0, t1, c0, c1;
    sm_status s;
    if (!in || sm_mesh_clone(in, &m) != SM_OK) {
        printf("%-28s could not build the mesh\n", name);
        return;
    }
    sm_report_init(&r);
    t0 = now(CLOCK_MONOTONIC);
    c0 = now(CLOCK_PROCESS_CPUTIME_ID);
    s = sm_repair(m, NULL, &st, &r);
    c1 = now(CLOCK_PROCESS_CPUTIME_ID);
    t1 = now(CLOCK_MONOTONIC);
    printf("%-28s %8zu tris in  %8zu tris out  %6.3f s (cpu %6.3f s)  %s  welded %zu flipped %zu "
           "inverted %zu volume %.4f\n", name, in->nt, m->nt, t1 - t0, c1 - c0, sm_status_name(s),
           st.welded_vertices, st.flipped_triangles, st.inverted_components,
           s == SM_OK ? sm_mesh_volume(m) : 0.0);
    sm_mesh_destroy(m);
}

int main(int argc, char **argv)
{
    char path[1024];
    int nlat = argc > 3 ? atoi(argv[2]) : 500, nlon = argc > 3 ? atoi(argv[3]) : 1000;
    sm_mesh *bunny, *sp, *soup = NULL;
    snprintf(path, sizeof path, "%s/bunny.obj", argc > 1 ? argv[1] : "tests/data");
    bunny = load_obj(path);
    bench("bunny", bunny);
    sp = sphere(nlat, nlon);
    bench("sphere clean", sp);
    if (sp) {
        for (size_t t = 0; t < sp->nt; t++) {
            uint32_t x = sp->t[3 * t + 1];
            if (t % 3 != 0) {   /* inside out, except every third triangle */
                sp->t[3 * t + 1] = sp->t[3 * t + 2];
                sp->t[3 * t + 2] = x;
            }
        }
        bench("sphere inside out, 1/3 flip", sp);
        if (sm_mesh_create(3 * sp->nt, sp->nt, &soup) == SM_OK) {
            for (size_t i = 0; i < 3 * sp->nt; i++) {
                memcpy(soup->v + 3 * i, sp->v + 3 * (size_t)sp->t[i], 3 * sizeof(double));
                soup->t[i] = (uint32_t)i;
            }
            bench("sphere as soup", soup);
        }
    }
    sm_mesh_destroy(bunny);
    sm_mesh_destroy(sp);
    sm_mesh_destroy(soup);
    return 0;
}
