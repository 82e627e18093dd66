/* shellmesh: the shell's validity invariant (core/makevalid.c) on inputs built to break it:
 * random (even outward) directions and lengths on real meshes, near-touching sheets, a
 * needle cone, zero-length corners, and a self-intersecting surface (no valid shell: the
 * run must say so). Every shell is checked from scratch: every tet positive by the exact
 * predicate, the full validator clean, every input triangle the face of exactly one tet. */
#include "check.h"
#include "core/alloc.h"
#include "core/makevalid.h"
#include "core/pipeline.h"
#include "core/potential.h"
#include "core/predicates.h"
#include "core/shell.h"
#include "core/validate.h"
#include "proto/read.h"
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static uint64_t rng = 0x2545f4914f6cdd1dULL;
static double rnd(void)
{
    rng ^= rng << 13;
    rng ^= rng >> 7;
    rng ^= rng << 17;
    return (double)(rng >> 11) / 9007199254740992.0;
}

static sm_mesh *load(const char *name)
{
    char path[512];
    sm_mesh *m = NULL;
    snprintf(path, sizeof path, "%s/%s", sm_test_data_dir(), name);
    REQUIRE(sm_read_mesh_file(path, NULL, &m, NULL) == SM_OK);
    return m;
}

static double diag_of(const sm_mesh *m)
{
    double lo[3], hi[3];
    sm_mesh_bbox(m, lo, hi);
    return sqrt((hi[0] - lo[0]) * (hi[0] - lo[0]) + (hi[1] - lo[1]) * (hi[1] - lo[1]) +
                (hi[2] - lo[2]) * (hi[2] - lo[2]));
}

/* angle-weighted-free vertex normals: the sum of incident face normals, inward, unit */
static void inward_normals(const sm_mesh *m, double *n)
{
    memset(n, 0, 3 * m->nv * sizeof(double));
    for (size_t t = 0; t < m->nt; t++) {
        const uint32_t *tv = m->t + 3 * t;
        const double *a = m->v + 3 * (size_t)tv[0], *b = m->v + 3 * (size_t)tv[1],
                     *c = m->v + 3 * (size_t)tv[2];
        double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
        double w[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
        double x[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2],
                       u[0] * w[1] - u[1] * w[0]};
        for (int k = 0; k < 3; k++)
            for (int q = 0; q < 3; q++)
                n[3 * (size_t)tv[k] + (size_t)q] -= x[q];
    }
    for (size_t v = 0; v < m->nv; v++) {
        double *x = n + 3 * v, l = sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
        for (int q = 0; q < 3; q++)
            x[q] = l > 0 ? x[q] / l : 0;
    }
}

typedef struct tri_key {
    uint32_t v[3];
} tri_key;

static int cmp_key(const void *a, const void *b)
{
    return memcmp(a, b, sizeof(tri_key));
}

static void sort3(uint32_t *v)
{
    uint32_t t;
    if (v[0] > v[1]) { t = v[0]; v[0] = v[1]; v[1] = t; }
    if (v[1] > v[2]) { t = v[1]; v[1] = v[2]; v[2] = t; }
    if (v[0] > v[1]) { t = v[0]; v[0] = v[1]; v[1] = t; }
}

/* The invariant, checked from scratch; returns the number of violations. */
static size_t check_invariant(const sm_mesh *s, const sm_tetmesh *tm)
{
    static const int fv[4][3] = {{1, 2, 3}, {0, 3, 2}, {0, 1, 3}, {0, 2, 1}};
    sm_validate_result vr;
    size_t bad = 0, nf = 4 * tm->ntet;
    tri_key *f = sm_malloc_array(nf ? nf : 1, sizeof *f);
    REQUIRE(f);
    for (size_t t = 0; t < tm->ntet; t++) {
        const uint32_t *q = tm->tet + 4 * t;
        if (sm_orient3d(tm->p + 3 * (size_t)q[0], tm->p + 3 * (size_t)q[1],
                        tm->p + 3 * (size_t)q[2], tm->p + 3 * (size_t)q[3]) <= 0)
            bad++;
        for (int k = 0; k < 4; k++) {
            for (int c = 0; c < 3; c++)
                f[4 * t + (size_t)k].v[c] = q[fv[k][c]];
            sort3(f[4 * t + (size_t)k].v);
        }
    }
    qsort(f, nf, sizeof *f, cmp_key);
    for (size_t t = 0; t < s->nt; t++) {
        tri_key key;
        size_t uses = 0;
        tri_key *hit;
        memcpy(key.v, s->t + 3 * t, sizeof key.v);
        sort3(key.v);
        hit = bsearch(&key, f, nf, sizeof *f, cmp_key);
        if (hit) {
            size_t lo = (size_t)(hit - f), hi = lo;
            while (lo > 0 && cmp_key(&f[lo - 1], &key) == 0)
                lo--;
            while (hi + 1 < nf && cmp_key(&f[hi + 1], &key) == 0)
                hi++;
            uses = hi - lo + 1;
        }
        bad += uses != 1;
    }
    sm_free(f);
    {
        /* no point is covered twice: random points of the bounding box against every tet */
        double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
        size_t twice = 0;
        for (size_t i = 0; i < tm->np; i++)
            for (int k = 0; k < 3; k++) {
                lo[k] = fmin(lo[k], tm->p[3 * i + (size_t)k]);
                hi[k] = fmax(hi[k], tm->p[3 * i + (size_t)k]);
            }
        for (int sidx = 0; sidx < 400; sidx++) {
            double x[3];
            int cover = 0;
            for (int k = 0; k < 3; k++)
                x[k] = lo[k] + (hi[k] - lo[k]) * rnd();
            for (size_t t = 0; t < tm->ntet && cover < 2; t++) {
                const double *q[4];
                for (int k = 0; k < 4; k++)
                    q[k] = tm->p + 3 * (size_t)tm->tet[4 * t + (size_t)k];
                cover += sm_orient3d(x, q[1], q[2], q[3]) > 0 && sm_orient3d(q[0], x, q[2], q[3]) > 0 &&
                         sm_orient3d(q[0], q[1], x, q[3]) > 0 && sm_orient3d(q[0], q[1], q[2], x) > 0;
            }
            twice += cover >= 2;
        }
        if (twice)
            fprintf(stderr, "  invariant: %zu of 400 sample points covered twice\n", twice);
        bad += twice;
    }
    REQUIRE(sm_validate_shell(tm, NULL, &vr, NULL, 0) == SM_OK);
    bad += vr.inverted_tets + vr.flat_tets + vr.crossing_pairs + vr.wrapped_components +
           vr.folded_edges + vr.folded_points;
    if (bad)
        fprintf(stderr, "  invariant: %zu violations (inverted %zu flat %zu crossing %zu "
                "wrapped %zu folded %zu/%zu)\n", bad, vr.inverted_tets, vr.flat_tets,
                vr.crossing_pairs, vr.wrapped_components, vr.folded_edges, vr.folded_points);
    return bad;
}

/* Random extrusions: directions anywhere from the inward normal to fully random (some
 * outward), lengths up to half the diagonal, a few zero; layers 1 and 3; welding on; the
 * growth's sliver gate on in two trials of three. */
static void random_extrusions(const char *name, int trials)
{
    sm_mesh *s = load(name);
    double dg = diag_of(s), *n = sm_malloc_array(s->nv, 3 * sizeof(double));
    REQUIRE(n);
    inward_normals(s, n);
    for (int trial = 0; trial < trials; trial++) {
        sm_extrusion *e = NULL;
        sm_tetmesh *tm = NULL;
        sm_makevalid_stats vs;
        sm_shell_opts o = {trial % 2 ? 3 : 1, SM_SPACING_UNIFORM, 1.0, 0.01 * dg, NULL, NULL, 0.0,
                           NULL, 0, 0.0, trial % 3 ? 1.0 : 0.0, trial < 2, 1};
        double wild = (double)trial / (trials > 1 ? trials - 1 : 1); /* 0 .. 1 */
        REQUIRE(sm_extrusion_create(s->nv, &e) == SM_OK);
        for (size_t v = 0; v < s->nv; v++) {
            double d[3], l;
            for (int k = 0; k < 3; k++)
                d[k] = n[3 * v + (size_t)k] + 2.0 * wild * (rnd() - 0.5);
            l = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
            for (int k = 0; k < 3; k++)
                e->dir[3 * v + (size_t)k] = l > 0 ? d[k] / l : 0;
            e->len[v] = rnd() < 0.05 ? 0.0 : 0.5 * dg * rnd();
        }
        REQUIRE(sm_shell_build_valid(s, e, &o, 1, NULL, &tm, NULL, &vs, NULL) == SM_OK);
        CHECK_EQ(vs.valid, 1);
        CHECK_EQ(vs.stuck_triangles, 0);
        CHECK(tm->ntet > 0);
        CHECK_EQ(check_invariant(s, tm), 0);
        sm_tetmesh_destroy(tm);
        sm_extrusion_destroy(e);
    }
    sm_free(n);
    sm_mesh_destroy(s);
}

static void test_random_sphere(void) { random_extrusions("sphere.obj", 4); }
static void test_random_torus(void) { random_extrusions("torus.obj", 3); }
static void test_random_pointy(void) { random_extrusions("pointy.obj", 3); }
static void test_random_bunny(void) { random_extrusions("bunny.obj", 2); }

/* Near-touching sheets: the box squashed to 1 % of its height; every extrusion along the
 * inward normal is 50 times longer than the gap, so it pierces the opposite sheet. */
static void test_near_touching_sheets(void)
{
    sm_mesh *s = load("box.obj");
    sm_extrusion *e = NULL;
    sm_tetmesh *tm = NULL;
    sm_makevalid_stats vs;
    double *n;
    sm_shell_opts o = {1, SM_SPACING_UNIFORM, 1.0, 0.0, NULL, NULL, 0.0, NULL, 0, 0.0, 0.0, 0, 0};
    for (size_t v = 0; v < s->nv; v++)
        s->v[3 * v + 2] *= 0.01;
    n = sm_malloc_array(s->nv, 3 * sizeof(double));
    REQUIRE(n);
    inward_normals(s, n);
    REQUIRE(sm_extrusion_create(s->nv, &e) == SM_OK);
    memcpy(e->dir, n, 3 * s->nv * sizeof(double));
    for (size_t v = 0; v < s->nv; v++)
        e->len[v] = 0.5;
    REQUIRE(sm_shell_build_valid(s, e, &o, 1, NULL, &tm, NULL, &vs, NULL) == SM_OK);
    CHECK_EQ(vs.valid, 1);
    CHECK(vs.initial_crossings > 0);
    CHECK_EQ(check_invariant(s, tm), 0);
    for (size_t v = 0; v < s->nv; v++)
        if (fabs(s->v[3 * v]) < 0.8 && fabs(s->v[3 * v + 1]) < 0.6) /* inside the sheets */
            CHECK(e->len[v] < 0.011);
    sm_tetmesh_destroy(tm);
    sm_extrusion_destroy(e);
    sm_free(n);
    sm_mesh_destroy(s);
}

/* A needle: a cone of half-angle about 0.6 degrees, the apex's inward cone that narrow;
 * the directions are the worst case (all along the axis, even at the apex's neighbours). */
static void test_needle_cone(void)
{
    const int nseg = 24;
    sm_mesh *s = NULL;
    sm_extrusion *e = NULL;
    sm_tetmesh *tm = NULL;
    sm_makevalid_stats vs;
    sm_shell_opts o = {2, SM_SPACING_UNIFORM, 1.0, 0.0, NULL, NULL, 0.0, NULL, 0, 0.0, 0.0, 0, 0};
    size_t nv = (size_t)nseg + 2, nt = 2 * (size_t)nseg;
    REQUIRE(sm_mesh_create(nv, nt, &s) == SM_OK);
    s->v[0] = 0; s->v[1] = 0; s->v[2] = 1;      /* apex */
    s->v[3] = 0; s->v[4] = 0; s->v[5] = 0;      /* base centre */
    for (int i = 0; i < nseg; i++) {
        double a = 2 * M_PI * i / nseg;
        s->v[3 * (size_t)(i + 2)] = 0.01 * cos(a);
        s->v[3 * (size_t)(i + 2) + 1] = 0.01 * sin(a);
        s->v[3 * (size_t)(i + 2) + 2] = 0;
    }
    for (int i = 0; i < nseg; i++) {
        uint32_t a = (uint32_t)(i + 2), b = (uint32_t)((i + 1) % nseg + 2);
        uint32_t *f = s->t + 6 * (size_t)i;
        f[0] = 0; f[1] = a; f[2] = b;           /* side, outward */
        f[3] = 1; f[4] = b; f[5] = a;           /* base, facing -z */
    }
    REQUIRE(sm_mesh_volume(s) > 0);
    REQUIRE(sm_extrusion_create(nv, &e) == SM_OK);
    for (size_t v = 0; v < nv; v++) {
        e->dir[3 * v + 2] = v == 1 ? 1.0 : -1.0;
        e->len[v] = 0.5;
    }
    REQUIRE(sm_shell_build_valid(s, e, &o, 1, NULL, &tm, NULL, &vs, NULL) == SM_OK);
    CHECK_EQ(vs.valid, 1);
    CHECK(vs.redirected > 0);   /* the rim's straight-down directions leave their cones */
    CHECK_EQ(check_invariant(s, tm), 0);
    sm_tetmesh_destroy(tm);
    sm_extrusion_destroy(e);
    sm_mesh_destroy(s);
}

/* Every vertex of zero length: each is lifted (given its neighbours' or a thin length), so
 * every triangle keeps its tet. */
static void test_zero_lengths_lifted(void)
{
    sm_mesh *s = load("sphere.obj");
    sm_extrusion *e = NULL;
    sm_tetmesh *tm = NULL;
    sm_makevalid_stats vs;
    sm_shell_opts o = {1, SM_SPACING_UNIFORM, 1.0, 0.0, NULL, NULL, 0.0, NULL, 0, 0.0, 0.0, 0, 0};
    REQUIRE(sm_extrusion_create(s->nv, &e) == SM_OK);
    for (size_t v = 0; v < s->nv; v++) {
        for (int k = 0; k < 3; k++)
            e->dir[3 * v + (size_t)k] = -s->v[3 * v + (size_t)k];
        e->len[v] = v % 3 ? 0.0 : 0.5; /* two thirds on the surface */
    }
    REQUIRE(sm_shell_build_valid(s, e, &o, 1, NULL, &tm, NULL, &vs, NULL) == SM_OK);
    CHECK_EQ(vs.valid, 1);
    CHECK(vs.lifted > 0);
    CHECK_EQ(check_invariant(s, tm), 0);
    sm_tetmesh_destroy(tm);
    sm_extrusion_destroy(e);
    sm_mesh_destroy(s);
}

/* A vertex of zero length keeps its triangles' tets through the prism order: the tet on
 * each input triangle takes a moved corner as its apex (a pyramid around the still vertex). */
static void test_prism_order_keeps_triangle(void)
{
    sm_mesh *s = load("sphere.obj");
    sm_extrusion *e = NULL;
    sm_tetmesh *tm = NULL;
    sm_shell_opts o = {1, SM_SPACING_UNIFORM, 1.0, 0.0, NULL, NULL, 0.0, NULL, 0, 0.0, 0.0, 0, 0};
    REQUIRE(sm_extrusion_create(s->nv, &e) == SM_OK);
    for (size_t v = 0; v < s->nv; v++) {
        for (int k = 0; k < 3; k++)
            e->dir[3 * v + (size_t)k] = -s->v[3 * v + (size_t)k];
        e->len[v] = 0.05;
    }
    e->len[0] = 0; /* vertex 0 has the smallest index: the old rule made it the apex */
    REQUIRE(sm_shell_build(s, e, &o, &tm, NULL, NULL, NULL, NULL) == SM_OK);
    CHECK_EQ(check_invariant(s, tm), 0);
    sm_tetmesh_destroy(tm);
    sm_extrusion_destroy(e);
    sm_mesh_destroy(s);
}

/* A surface that crosses itself (the sphere's north pole pushed through the south side): no
 * valid shell exists. The run fails with SM_EINVALIDSHELL and a message saying so, or with
 * allow_invalid returns the shell with the warning invalid_shell. */
static void test_self_intersecting_fails(void)
{
    sm_mesh *s = load("sphere.obj");
    sm_params p;
    sm_result *res = NULL;
    sm_report r;
    size_t top = 0;
    for (size_t v = 1; v < s->nv; v++)
        if (s->v[3 * v + 2] > s->v[3 * top + 2])
            top = v;
    s->v[3 * top + 2] = -1.6;
    sm_params_default(&p);
    p.method = SM_METHOD_POTENTIAL;
    p.resolution = 32;
    p.threads = 1;
    p.diag_samples = 32;
    sm_report_init(&r);
    CHECK_EQ(sm_pipeline_run(s, &p, NULL, &res, &r), SM_EINVALIDSHELL);
    CHECK(res == NULL);
    CHECK(strstr(r.error, "no valid shell") != NULL);
    if (!strstr(r.error, "no valid shell"))
        fprintf(stderr, "  error: %s\n", r.error);
    sm_report_init(&r);
    p.allow_invalid = 1;
    CHECK_EQ(sm_pipeline_run(s, &p, NULL, &res, &r), SM_OK);
    REQUIRE(res != NULL);
    {
        int found = 0;
        for (size_t i = 0; i < r.nwarnings; i++)
            found |= strcmp(r.warnings[i].code, "invalid_shell") == 0;
        CHECK(found);
    }
    CHECK_EQ(res->diag.valid, 0);
    sm_result_destroy(res);
    sm_mesh_destroy(s);
}

/* A lens so thin at its rim (caps z = +-t (1 - r^2), t = 1e-4) that the rim vertices' inward
 * cones are (nearly) empty: the top and bottom triangles there face almost opposite ways.
 * They stay on the surface (pinned), their prisms become pyramids and tets, every triangle
 * keeps its tet and the shell is valid. */
static void test_empty_cone_rim(void)
{
    const int nr = 6, ns = 24; /* rings per cap (excluding the pole), segments */
    const double t = 1e-4;
    size_t nv = 2 + (size_t)(2 * (nr - 1) + 1) * (size_t)ns, nt = 4 * (size_t)ns * (size_t)nr - 2 * (size_t)ns, k = 0;
    sm_mesh *s = NULL;
    sm_extrusion *e = NULL;
    sm_tetmesh *tm = NULL;
    sm_makevalid_stats vs;
    sm_shell_opts o = {1, SM_SPACING_UNIFORM, 1.0, 0.0, NULL, NULL, 0.0, NULL, 0, 0.0, 0.0, 0, 0};
    double *n;
    REQUIRE(sm_mesh_create(nv, nt, &s) == SM_OK);
    /* vertex 0: top pole, 1: bottom pole; ring i (1..nr-1) of the top, then the rim (shared),
     * then ring i of the bottom */
#define TOP(i, j) ((uint32_t)(2 + (size_t)((i) - 1) * (size_t)ns + (size_t)(((j) + ns) % ns)))
#define RIM(j) ((uint32_t)(2 + (size_t)(nr - 1) * (size_t)ns + (size_t)(((j) + ns) % ns)))
#define BOT(i, j) ((uint32_t)(2 + (size_t)nr * (size_t)ns + (size_t)((i) - 1) * (size_t)ns + (size_t)(((j) + ns) % ns)))
    s->v[2] = t;
    s->v[5] = -t;
    for (int i = 1; i <= nr; i++)
        for (int j = 0; j < ns; j++) {
            double r = (double)i / nr, a = 2 * M_PI * j / ns;
            double *x = s->v + 3 * (size_t)(i < nr ? TOP(i, j) : RIM(j));
            x[0] = r * cos(a);
            x[1] = r * sin(a);
            x[2] = t * (1 - r * r);
            if (i < nr) {
                double *y = s->v + 3 * (size_t)BOT(i, j);
                y[0] = x[0];
                y[1] = x[1];
                y[2] = -x[2];
            }
        }
    for (int j = 0; j < ns; j++) {
        uint32_t *f = s->t + 3 * k++;
        f[0] = 0; f[1] = TOP(1, j); f[2] = TOP(1, j + 1);
        f = s->t + 3 * k++;
        f[0] = 1; f[1] = BOT(1, j + 1); f[2] = BOT(1, j);
    }
    for (int i = 1; i < nr; i++)
        for (int j = 0; j < ns; j++) {
            uint32_t a0 = TOP(i, j), a1 = TOP(i, j + 1);
            uint32_t b0 = i + 1 < nr ? TOP(i + 1, j) : RIM(j), b1 = i + 1 < nr ? TOP(i + 1, j + 1) : RIM(j + 1);
            uint32_t c0 = BOT(i, j), c1 = BOT(i, j + 1);
            uint32_t d0 = i + 1 < nr ? BOT(i + 1, j) : RIM(j), d1 = i + 1 < nr ? BOT(i + 1, j + 1) : RIM(j + 1);
            uint32_t *f = s->t + 3 * k++;
            f[0] = a0; f[1] = b0; f[2] = b1;
            f = s->t + 3 * k++;
            f[0] = a0; f[1] = b1; f[2] = a1;
            f = s->t + 3 * k++;
            f[0] = c0; f[1] = d1; f[2] = d0;
            f = s->t + 3 * k++;
            f[0] = c0; f[1] = c1; f[2] = d1;
        }
#undef TOP
#undef RIM
#undef BOT
    REQUIRE(k == nt);
    REQUIRE(sm_mesh_volume(s) > 0);
    n = sm_malloc_array(nv, 3 * sizeof(double));
    REQUIRE(n);
    inward_normals(s, n);
    REQUIRE(sm_extrusion_create(nv, &e) == SM_OK);
    memcpy(e->dir, n, 3 * nv * sizeof(double));
    for (size_t v = 0; v < nv; v++)
        e->len[v] = 0.3; /* far through the lens */
    REQUIRE(sm_shell_build_valid(s, e, &o, 1, NULL, &tm, NULL, &vs, NULL) == SM_OK);
    CHECK_EQ(vs.valid, 1);
    CHECK(vs.pinned >= (size_t)ns); /* the rim */
    CHECK_EQ(vs.stuck_triangles, 0);
    CHECK_EQ(check_invariant(s, tm), 0);
    sm_tetmesh_destroy(tm);
    sm_extrusion_destroy(e);
    sm_free(n);
    sm_mesh_destroy(s);
}

static sm_result *run_pipeline_at(const char *name, int layers, double converge, int resolution)
{
    sm_mesh *s = load(name);
    sm_params p;
    sm_result *res = NULL;
    sm_report r;
    sm_params_default(&p);
    p.resolution = resolution;
    p.layers = layers;
    p.weld_converge = converge;
    p.diag_samples = 48;
    sm_report_init(&r);
    REQUIRE(sm_pipeline_run(s, &p, NULL, &res, &r) == SM_OK);
    sm_mesh_destroy(s);
    REQUIRE(res && res->tets);
    return res;
}

static sm_result *run_pipeline(const char *name, int layers, double converge)
{
    return run_pipeline_at(name, layers, converge, 64);
}

/* s with `method` at `resolution` (0: the default), diagnostics on `samples` cells */
static sm_result *run_method(const sm_mesh *s, sm_method method, int resolution, int samples)
{
    sm_params p;
    sm_result *res = NULL;
    sm_report r;
    sm_params_default(&p);
    p.method = method;
    if (resolution)
        p.resolution = resolution;
    p.diag_samples = samples;
    sm_report_init(&r);
    REQUIRE(sm_pipeline_run(s, &p, NULL, &res, &r) == SM_OK);
    REQUIRE(res && res->tets);
    return res;
}

/* Converging traces (a sphere: every trace runs to the centre) make prisms with tiny tops;
 * the converging welds turn them into tets: no slivers, the shell still valid. (At N = 64
 * the collapse's converged groups do it too: both shells are one tet per prism; before
 * them, the shell without the welds kept 3 % of its tets below 5 degrees.) */
static void test_converging_welds(void)
{
    sm_result *a = run_pipeline("sphere.obj", 1, 0.0), *b = run_pipeline("sphere.obj", 1, 0.2);
    CHECK_EQ(a->diag.valid, 1);
    CHECK_EQ(b->diag.valid, 1);
    CHECK(b->diag.welded_points > a->diag.welded_points); /* the welds did it there */
    CHECK(b->diag.below_1_deg < 0.001);
    CHECK(b->diag.below_5_deg < 0.005);
    CHECK(a->diag.below_5_deg < 0.005);
    CHECK(b->diag.median_min_dihedral_deg > 50);
    CHECK(b->tets->ntet <= a->tets->ntet);
    CHECK(b->tets->ntet <= a->surface->nt + a->surface->nt / 50);
    CHECK(b->diag.fill > 0.98);
    CHECK_EQ(check_invariant(b->surface, b->tets), 0);
    if (!(b->diag.below_1_deg < 0.01))
        fprintf(stderr, "  below 1 deg: %g -> %g\n", a->diag.below_1_deg, b->diag.below_1_deg);
    sm_result_destroy(a);
    sm_result_destroy(b);
}

/* layers auto: several layers where the extrusion is long against the edges, valid, far
 * fewer slivers than one layer, a median smallest angle above 30 degrees. */
static void test_layers_auto(void)
{
    sm_result *a = run_pipeline("pointy.obj", 1, 0.0), *b = run_pipeline("pointy.obj", 0, 0.0);
    CHECK_EQ(b->diag.valid, 1);
    CHECK(b->tets->nlayers > 1);
    CHECK(b->diag.below_5_deg < 0.5 * a->diag.below_5_deg);
    /* one layer's median is high too since the collapse (36 degrees at N = 64): the median of
     * layers auto is held to the target instead */
    CHECK(b->diag.median_min_dihedral_deg > 30);
    CHECK(b->diag.fill > a->diag.fill - 0.01);
    CHECK_EQ(check_invariant(b->surface, b->tets), 0);
    fprintf(stderr, "  pointy: 1 layer below 5 deg %.4f median %.1f; auto (%d layers) %.4f, %.1f\n",
            a->diag.below_5_deg, a->diag.median_min_dihedral_deg, b->tets->nlayers,
            b->diag.below_5_deg, b->diag.median_min_dihedral_deg);
    sm_result_destroy(a);
    sm_result_destroy(b);
}

/* layers auto on the box: along its edges the traces of the edge vertices run on the medial
 * sheet, where the ends of their neighbours (fewer layers) lie too, so the transition tets
 * between them are flat (0.2 % of the tets below 1 degree, 2.6 % below 5, at N = 128); the
 * middle layer points are interior and move inside their stars: the inner surface (hence
 * fill) the same as without (the 1-layer shell's end points). None below 1 degree with single
 * diagonal flips; with the prisms' 6 orders 2 of 4228 (0.8 degrees: a pair of inner-boundary
 * points 0.004 apart that the collapse leaves, its neighbourhood frozen by a failed sweep),
 * and 0.92 % below 5 (1.12). (This compared the fraction as an integer before.) */
static void test_smooth_interior(void)
{
    sm_result *a = run_pipeline_at("box.obj", 1, 0.0, 128), *b = run_pipeline_at("box.obj", 0, 0.0, 128);
    CHECK_EQ(b->diag.valid, 1);
    CHECK(b->tets->nlayers > 1);
    CHECK(b->diag.smoothed > 0);
    CHECK(b->diag.below_1_deg < 0.001);
    CHECK(b->diag.below_5_deg < 0.015);
    CHECK(b->diag.median_min_dihedral_deg > 30);
    CHECK(b->diag.fill > a->diag.fill - 0.01);
    CHECK_EQ(check_invariant(b->surface, b->tets), 0);
    fprintf(stderr, "  box auto (%d layers): %zu points smoothed, below 1 deg %.4f, below 5 %.4f, "
            "median %.1f, fill %.3f (1 layer %.3f)\n", b->tets->nlayers, b->diag.smoothed,
            b->diag.below_1_deg, b->diag.below_5_deg, b->diag.median_min_dihedral_deg,
            b->diag.fill, a->diag.fill);
    sm_result_destroy(a);
    sm_result_destroy(b);
}

/* one layer (every inner point on the inner boundary): the points of poor tets move where
 * their stars lose no volume and the validator passes the moved inner surface; the bunny's
 * sdf shell at N = 64 had 0.20 % of its tets below 1 degree and 1.3 % below 5 (fill 89.3 %) */
static void test_smooth_inner_boundary(void)
{
    sm_mesh *s = load("bunny.obj");
    sm_result *res = run_method(s, SM_METHOD_SDF, 64, 48);
    fprintf(stderr, "  bunny sdf N 64: %zu points smoothed, below 1 deg %.4f, below 5 %.4f, fill %.4f\n",
            res->diag.smoothed, res->diag.below_1_deg, res->diag.below_5_deg, res->diag.fill);
    CHECK_EQ(res->diag.valid, 1);
    CHECK_EQ(check_invariant(res->surface, res->tets), 0);
    CHECK(res->diag.smoothed > 0);
    CHECK(res->diag.below_1_deg < 0.0015);
    CHECK(res->diag.below_5_deg < 0.01);
    CHECK(res->diag.fill > 0.885);
    sm_result_destroy(res);
    sm_mesh_destroy(s);
}

/* layers auto with converging welds: an inner point welded across two vertices (one's
 * innermost point, another's inner layer) has as many labels as an unwelded innermost point
 * of a vertex with fewer layers; the quality pass must not move it as that vertex's own
 * (it did: spot at N = 64, K = 0.2 had no valid shell, exit 7). */
static void test_layers_auto_welded(void)
{
    sm_result *b = run_pipeline("spot.obj", 0, 0.2);
    CHECK_EQ(b->diag.valid, 1);
    CHECK(b->tets->nlayers > 1);
    CHECK_EQ(b->diag.inverted_tets, 0);
    CHECK_EQ(check_invariant(b->surface, b->tets), 0);
    sm_result_destroy(b);
}

/* CAD-like slivers: every triangle of the box split at a point 1 % of its height off one
 * edge into a cap (angle near 180 degrees) and two halves. One prism per triangle cannot be
 * both thick and positive there (docs/RESULTS.md, known limits), so the repair thins a lot;
 * every method must still end with a valid shell that keeps every input triangle. */
static void test_cap_slivers(void)
{
    sm_mesh *s = load("box.obj"), *c = NULL;
    const sm_method methods[] = {SM_METHOD_SDF, SM_METHOD_AOF, SM_METHOD_JUNCTIONS,
                                 SM_METHOD_FORCE, SM_METHOD_POTENTIAL};
    REQUIRE(sm_mesh_create(s->nv + s->nt, 3 * s->nt, &c) == SM_OK);
    memcpy(c->v, s->v, 3 * s->nv * sizeof(double));
    for (size_t t = 0; t < s->nt; t++) {
        const uint32_t a = s->t[3 * t], b = s->t[3 * t + 1], d = s->t[3 * t + 2];
        const uint32_t i = (uint32_t)(s->nv + t);
        const uint32_t tri[3][3] = {{a, b, i}, {b, d, i}, {d, a, i}};
        for (int k = 0; k < 3; k++) {
            double mid = 0.5 * (s->v[3 * a + (size_t)k] + s->v[3 * b + (size_t)k]);
            c->v[3 * (size_t)i + (size_t)k] = mid + 0.01 * (s->v[3 * d + (size_t)k] - mid);
        }
        memcpy(c->t + 9 * t, tri, sizeof tri);
    }
    for (size_t k = 0; k < sizeof methods / sizeof methods[0]; k++) {
        sm_params p;
        sm_result *res = NULL;
        sm_report r;
        sm_params_default(&p);
        p.method = methods[k];
        p.resolution = 40;
        p.diag_samples = 32;
        sm_report_init(&r);
        REQUIRE(sm_pipeline_run(c, &p, NULL, &res, &r) == SM_OK);
        CHECK_EQ(res->diag.valid, 1);
        CHECK_EQ(res->diag.inverted_tets, 0);
        CHECK_EQ(check_invariant(res->surface, res->tets), 0);
        sm_result_destroy(res);
    }
    sm_mesh_destroy(c);
    sm_mesh_destroy(s);
}

/* Growth back must not make slivers (grow_min_deg): the bunny along its inward normals at a
 * fifth of its diagonal (the traces cross: shrink, then growth), with the gate off and at 1
 * degree. Both valid; with the gate fewer tets below 1 degree than without. */
static size_t below_deg(const sm_tetmesh *tm, double deg)
{
    size_t n = 0;
    for (size_t t = 0; t < tm->ntet; t++) {
        const uint32_t *tv = tm->tet + 4 * t;
        n += sm_tet_min_dihedral(tm->p + 3 * (size_t)tv[0], tm->p + 3 * (size_t)tv[1],
                                 tm->p + 3 * (size_t)tv[2], tm->p + 3 * (size_t)tv[3]) < deg;
    }
    return n;
}

static void test_growth_sliver_gate(void)
{
    sm_mesh *s = load("bunny.obj");
    double dg = diag_of(s), *n = sm_malloc_array(s->nv, 3 * sizeof(double));
    size_t slivers[2];
    REQUIRE(n);
    inward_normals(s, n);
    for (int gate = 0; gate < 2; gate++) {
        sm_extrusion *e = NULL;
        sm_tetmesh *tm = NULL;
        sm_makevalid_stats vs;
        sm_shell_opts o = {1, SM_SPACING_UNIFORM, 1.0, 0.005 * dg, NULL, NULL, 0.0, NULL, 0,
                           0.0, gate ? 1.0 : 0.0, 0, 0};
        REQUIRE(sm_extrusion_create(s->nv, &e) == SM_OK);
        memcpy(e->dir, n, 3 * s->nv * sizeof(double));
        for (size_t v = 0; v < s->nv; v++)
            e->len[v] = 0.2 * dg;
        REQUIRE(sm_shell_build_valid(s, e, &o, 1, NULL, &tm, NULL, &vs, NULL) == SM_OK);
        CHECK_EQ(vs.valid, 1);
        CHECK(vs.shortened_vertices > 0);
        CHECK_EQ(check_invariant(s, tm), 0);
        slivers[gate] = below_deg(tm, 1.0);
        sm_tetmesh_destroy(tm);
        sm_extrusion_destroy(e);
    }
    CHECK(slivers[1] < slivers[0]);
    if (!(slivers[1] < slivers[0]))
        fprintf(stderr, "  tets below 1 degree: gate off %zu, on %zu\n", slivers[0], slivers[1]);
    sm_free(n);
    sm_mesh_destroy(s);
}

/* Close inner points welded after the repair (opts collapse): the potential method's traces
 * on the bunny end a few thousandths of an edge apart where they converge, and the builder
 * leaves many such pairs unwelded (welded in one go with their clusters they invert tets):
 * slivers. With the collapse: valid, the invariant holds, fewer tets below 1 degree, the
 * volume within 1 %. */
static double tet_volume(const sm_tetmesh *tm)
{
    double v = 0;
    for (size_t t = 0; t < tm->ntet; t++) {
        const double *x[4];
        double a[3], b[3], c[3];
        for (int k = 0; k < 4; k++)
            x[k] = tm->p + 3 * (size_t)tm->tet[4 * t + (size_t)k];
        for (int k = 0; k < 3; k++)
            a[k] = x[1][k] - x[0][k], b[k] = x[2][k] - x[0][k], c[k] = x[3][k] - x[0][k];
        v += (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) +
              a[2] * (b[0] * c[1] - b[1] * c[0])) / 6.0;
    }
    return v;
}

static void test_collapse_close_points(void)
{
    sm_mesh *s = load("bunny.obj");
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    double h, vol[2];
    size_t slivers[2], collapsed[2];
    sm_potential_opts po;
    sm_extrusion *e0 = NULL;
    for (size_t i = 0; i < s->nv; i++)
        for (int k = 0; k < 3; k++) {
            lo[k] = fmin(lo[k], s->v[3 * i + (size_t)k]);
            hi[k] = fmax(hi[k], s->v[3 * i + (size_t)k]);
        }
    h = fmax(hi[0] - lo[0], fmax(hi[1] - lo[1], hi[2] - lo[2])) / 64.0;
    sm_potential_opts_default(&po);
    po.step = 0.5 * h;
    po.junction_tol = 0.5 * h;
    po.critical = 1;
    po.max_length = 0.5 * diag_of(s);
    REQUIRE(sm_extrude_potential(s, &po, NULL, &e0, NULL, NULL) == SM_OK);
    for (int on = 0; on < 2; on++) {
        sm_extrusion *e = NULL;
        sm_tetmesh *tm = NULL;
        sm_makevalid_stats vs;
        sm_shell_opts o = {1, SM_SPACING_UNIFORM, 1.0, h, NULL, NULL, 0.0, NULL, 0, 0.1 * h, 0.0, on, 0};
        REQUIRE(sm_extrusion_create(s->nv, &e) == SM_OK);
        memcpy(e->dir, e0->dir, 3 * s->nv * sizeof(double));
        memcpy(e->len, e0->len, s->nv * sizeof(double));
        REQUIRE(sm_shell_build_valid(s, e, &o, 1, NULL, &tm, NULL, &vs, NULL) == SM_OK);
        CHECK_EQ(vs.valid, 1);
        CHECK_EQ(check_invariant(s, tm), 0);
        slivers[on] = below_deg(tm, 1.0);
        collapsed[on] = vs.collapsed;
        vol[on] = tet_volume(tm);
        if (on)
            fprintf(stderr, "  bunny, potential at N = 64: %zu tets below 1 degree without the "
                    "collapse, %zu with (%zu points welded; volume %.4f -> %.4f)\n", slivers[0],
                    slivers[1], collapsed[1], vol[0], vol[1]);
        sm_tetmesh_destroy(tm);
        sm_extrusion_destroy(e);
    }
    CHECK_EQ(collapsed[0], 0);
    CHECK(collapsed[1] > 0);
    CHECK(slivers[1] < slivers[0]);
    CHECK(fabs(vol[1] - vol[0]) < 0.01 * vol[0]);
    sm_extrusion_destroy(e0);
    sm_mesh_destroy(s);
}

/* A collapse pass whose checks keep failing keeps the collapses away from the failures:
 * those are undone, the rest checked again (before, the pass kept none: spot's aof shell
 * lost every collapse to 34, 6, then 4 crossing face pairs, 1.97 % of its tets below 1
 * degree against 0.2 % with the undo). Since the build keeps welds with other prism orders
 * and star groups take their stray points, none of the test meshes' default runs has such a
 * check; pointy with sdf at N = 160 still has one (3 points undone, 287 kept). */
static void test_collapse_undo_at_failures(void)
{
    sm_mesh *s = load("pointy.obj");
    sm_params p;
    sm_result *res = NULL;
    sm_report r;
    sm_params_default(&p);
    p.method = SM_METHOD_SDF;
    p.resolution = 160;
    p.diag_samples = 48;
    sm_report_init(&r);
    REQUIRE(sm_pipeline_run(s, &p, NULL, &res, &r) == SM_OK);
    REQUIRE(res && res->tets);
    CHECK_EQ(res->diag.valid, 1);
    CHECK(res->diag.collapses_undone > 0);
    CHECK(res->diag.collapsed > 10 * res->diag.collapses_undone);
    /* the case is chosen for its failing check, not its quality (0.5 % and 5.9 %) */
    CHECK(res->diag.below_1_deg < 0.01);
    CHECK(res->diag.below_5_deg < 0.1);
    CHECK_EQ(check_invariant(res->surface, res->tets), 0);
    fprintf(stderr, "  pointy sdf, N = 160: %zu points collapsed, %zu undone; %.2f %% below 1 "
            "degree, %.2f %% below 5\n", res->diag.collapsed, res->diag.collapses_undone,
            100 * res->diag.below_1_deg, 100 * res->diag.below_5_deg);
    sm_result_destroy(res);
    sm_mesh_destroy(s);
}

/* The box with sdf: along its long edges the edge vertices' traces run on the medial sheet
 * and end in the plane of the next row of surface vertices, so a prism's top triangle lies
 * in the plane of its side face over that row, and only the order that starts both
 * diagonals at the third corner splits it without a flat tet: two flips at once, the one
 * flip on the way mending nothing. The prisms' orders reach it (1.23 % of the tets below 1
 * degree and 9.6 % below 5 with single flips only). */
static void test_prism_orders_coplanar_top(void)
{
    sm_mesh *s = load("box.obj");
    sm_result *res = run_method(s, SM_METHOD_SDF, 0, 48);
    CHECK_EQ(res->diag.valid, 1);
    CHECK_EQ(check_invariant(res->surface, res->tets), 0);
    CHECK(res->diag.below_1_deg == 0);
    CHECK(res->diag.below_5_deg < 0.08);
    fprintf(stderr, "  box sdf: %.2f %% below 1 degree, %.2f %% below 5, %zu diagonal flips\n",
            100 * res->diag.below_1_deg, 100 * res->diag.below_5_deg, res->diag.diagonal_flips);
    sm_result_destroy(res);
    sm_mesh_destroy(s);
}

/* At the box's long edges a side vertex's trace and the edge vertex's end on the same point
 * of the 45-degree medial sheet; welded, the prism of a triangle with two edge vertices has a
 * side quad in the sheet's plane, and under the default split one of its tets holds that
 * whole quad (flat). The build gives those prisms another order instead of undoing the weld
 * (before: 30 welds undone at N = 128, the close pairs left 0.74 % of the tets below 1
 * degree). */
static void test_weld_orders_box_edges(void)
{
    sm_mesh *s = load("box.obj");
    sm_result *res = run_method(s, SM_METHOD_JUNCTIONS, 0, 48);
    CHECK_EQ(res->diag.valid, 1);
    CHECK_EQ(check_invariant(res->surface, res->tets), 0);
    CHECK(res->diag.weld_orders > 0);
    CHECK_EQ(res->diag.welds_undone, 0);
    CHECK(res->diag.below_1_deg == 0);
    CHECK(res->diag.below_5_deg < 0.005);
    fprintf(stderr, "  box junctions: %zu orders changed, %zu welds undone, %.2f %% below 1 "
                    "degree, %.2f %% below 5\n", res->diag.weld_orders, res->diag.welds_undone,
            100 * res->diag.below_1_deg, 100 * res->diag.below_5_deg);
    sm_result_destroy(res);
    sm_mesh_destroy(s);
}

/* The sphere with force: every trace runs to the centre, and the collapse's star group goes
 * to one point. At N = 112 a few shortened traces end just outside the group; their tets
 * inverted and the whole group failed (2.9 % of the tets below 1 degree). The group now takes
 * the inner points of a tet it would invert and tries again: one inner point, a tet per
 * triangle. */
static void test_star_group_grows(void)
{
    sm_mesh *s = load("sphere.obj");
    sm_result *res = run_method(s, SM_METHOD_FORCE, 112, 32);
    CHECK_EQ(res->diag.valid, 1);
    CHECK_EQ(check_invariant(res->surface, res->tets), 0);
    CHECK_EQ(res->tets->np, res->surface->nv + 1);
    CHECK_EQ(res->tets->ntet, res->surface->nt);
    CHECK(res->diag.below_1_deg == 0);
    CHECK(res->diag.below_5_deg == 0);
    fprintf(stderr, "  sphere force, N = 112: %zu inner points, %zu tets, %.2f %% below 1 degree\n",
            res->tets->np - res->surface->nv, res->tets->ntet, 100 * res->diag.below_1_deg);
    sm_result_destroy(res);
    sm_mesh_destroy(s);
}

/* The bunny with 20 zero-area caps (a corner of a triangle moved onto the opposite edge, as
 * CAD and scan exports leave them): the repair flips them into their neighbours instead of
 * removing them (which opened the surface: every distance-field method refused it, and
 * potential had no valid shell), and every method makes a valid shell on it. */
static void test_zero_area_caps(void)
{
    sm_mesh *s = load("bunny.obj");
    unsigned char *used = sm_calloc_array(s->nv, 1);
    int moved = 0;
    REQUIRE(used);
    for (size_t t = 0; t < s->nt && moved < 20; t += 181) {
        const uint32_t *tv = s->t + 3 * t;
        if (used[tv[0]] || used[tv[1]] || used[tv[2]])
            continue;
        used[tv[0]] = used[tv[1]] = used[tv[2]] = 1;
        for (int k = 0; k < 3; k++)
            s->v[3 * (size_t)tv[0] + (size_t)k] =
                0.5 * (s->v[3 * (size_t)tv[1] + (size_t)k] + s->v[3 * (size_t)tv[2] + (size_t)k]);
        moved++;
    }
    sm_free(used);
    for (int k = 0; k < 3; k++) {
        static const sm_method methods[3] = {SM_METHOD_FORCE, SM_METHOD_SDF, SM_METHOD_POTENTIAL};
        sm_result *res = run_method(s, methods[k], 64, 32);
        CHECK_EQ(res->repair.degenerate_flips, (size_t)moved);
        CHECK_EQ(res->repair.degenerate_triangles, 0);
        CHECK_EQ(res->repair.closed, 1);
        CHECK_EQ(res->surface->nt, s->nt);
        CHECK_EQ(res->diag.valid, 1);
        CHECK_EQ(check_invariant(res->surface, res->tets), 0);
        sm_result_destroy(res);
    }
    fprintf(stderr, "  bunny with %d zero-area caps: flipped, valid shells (force, sdf, potential)\n",
            moved);
    sm_mesh_destroy(s);
}

/* force with one layer moves the inner points of poor tets (the relocation of layers auto):
 * fewer slivers for little fill, valid; sdf does not (it would cost fill). */
static void test_relocate_force_one_layer(void)
{
    sm_mesh *s = load("pointy.obj");
    sm_result *res[2] = {NULL, NULL};
    for (int k = 0; k < 2; k++) {
        sm_params p;
        sm_report r;
        sm_params_default(&p);
        p.method = k ? SM_METHOD_FORCE : SM_METHOD_SDF;
        p.diag_samples = 48;
        sm_report_init(&r);
        REQUIRE(sm_pipeline_run(s, &p, NULL, &res[k], &r) == SM_OK);
        REQUIRE(res[k] && res[k]->tets);
        CHECK_EQ(res[k]->diag.valid, 1);
        CHECK_EQ(check_invariant(res[k]->surface, res[k]->tets), 0);
    }
    CHECK_EQ(res[0]->diag.relocated, 0);
    CHECK(res[1]->diag.relocated > 0);
    /* the phases of the shell stage: sdf relocates nothing (no time of its own there), every
     * phase lies within the stage */
    for (int k = 0; k < 2; k++) {
        const sm_diag *d = &res[k]->diag;
        double shell = 0;
        for (int i = 0; i < d->nstages; i++)
            if (strcmp(d->stages[i].name, "shell") == 0)
                shell = d->stages[i].seconds;
        CHECK(d->shrink_rounds > 0 && d->grow_steps > 0);
        CHECK(d->shrink_rounds + d->grow_steps <= d->repair_rounds);
        CHECK(d->sec_repair > 0 && d->sec_collapse > 0);
        CHECK(d->sec_repair + d->sec_relocate + d->sec_diagonals + d->sec_collapse <= shell);
    }
    CHECK(res[1]->diag.sec_relocate > 0);
    /* pointy, N = 128: 0.22 % below 1 degree and 2.3 % below 5 without, 0 and 1.2 % with
     * when it came; with the build's weld orders 0.04 and 2.3 % (the one-layer targets: 0.2
     * and 5 %) */
    CHECK(res[1]->diag.below_1_deg < 0.002);
    CHECK(res[1]->diag.below_5_deg < 0.05);
    CHECK(res[1]->diag.fill > 0.975); /* 98.4 % at 48 sampling cells */
    fprintf(stderr, "  pointy force: %zu vertices relocated; %.2f %% below 1 degree, %.2f %% below "
            "5, fill %.2f %%\n", res[1]->diag.relocated, 100 * res[1]->diag.below_1_deg,
            100 * res[1]->diag.below_5_deg, 100 * res[1]->diag.fill);
    sm_result_destroy(res[0]);
    sm_result_destroy(res[1]);
    sm_mesh_destroy(s);
}

/* The default run on s (diagnostics sampled with `samples` cells), valid and keeping every
 * input triangle as one boundary face */
static sm_result *run_default_valid(const sm_mesh *s, int samples)
{
    sm_result *res = run_method(s, SM_METHOD_FORCE, 0, samples); /* force: the default */
    CHECK_EQ(res->diag.valid, 1);
    CHECK_EQ(check_invariant(res->surface, res->tets), 0);
    return res;
}

/* the sphere: every force trace runs to the centre, the inner points end on a small ball
 * around it, each prism under a tiny top; the pairs cannot mend that (any pair inverts a tet
 * there), the converged group does: its points go to one, every prism a tet toward the
 * centre (before: 2.5 % of the tets below 1 degree, 13 % below 5) */
static void test_collapse_converged_group(void)
{
    sm_mesh *s = load("sphere.obj");
    sm_result *res = run_default_valid(s, 48);
    fprintf(stderr, "  sphere force: %zu tets (%zu triangles), %zu points collapsed; %.2f %% below 1 "
            "degree, %.2f %% below 5, fill %.2f %%\n", res->tets->ntet, s->nt,
            res->diag.collapsed, 100 * res->diag.below_1_deg, 100 * res->diag.below_5_deg,
            100 * res->diag.fill);
    CHECK(res->diag.collapsed > 0);
    CHECK(res->tets->ntet < s->nt + s->nt / 10); /* nearly one tet per prism */
    CHECK(res->diag.below_1_deg < 0.002);
    CHECK(res->diag.below_5_deg < 0.01);
    CHECK(res->diag.fill > 0.995);
    sm_result_destroy(res);
    sm_mesh_destroy(s);
}

/* spot: the repair leaves a few vertices at its thin fallback (a hundredth of an edge over
 * the surface, around the saddles of the nostrils), whose own inner point makes needles with
 * their surface point; set to length 0 they make pyramids (before: 0.33 % of the tets below 1
 * degree) */
static void test_flatten_thin_ends(void)
{
    sm_mesh *s = load("spot.obj");
    sm_result *res = run_default_valid(s, 48);
    fprintf(stderr, "  spot force: %zu vertices flattened; %.2f %% below 1 degree, %.2f %% below 5, "
            "fill %.2f %%\n", res->diag.flattened, 100 * res->diag.below_1_deg,
            100 * res->diag.below_5_deg, 100 * res->diag.fill);
    CHECK(res->diag.flattened > 0);
    CHECK(res->diag.below_1_deg <= 0.0021);
    CHECK(res->diag.fill > 0.97);
    sm_result_destroy(res);
    sm_mesh_destroy(s);
}

/* A plate a tenth of an edge thick (a CAD part's thin wall): its own lengths are short
 * against its edges but not cut by the repair, so the thin ends stay (flattening them, as a
 * first rule did, took 13 points of fill) */
static void test_flatten_spares_thin_parts(void)
{
    const int n = 10;
    const size_t nv = 2 * (size_t)(n + 1) * (size_t)(n + 1), nt = 4 * (size_t)n * (size_t)n + 8 * (size_t)n;
    sm_mesh *s = NULL;
    sm_result *res;
    size_t t = 0;
#define PID(i, j, k) ((uint32_t)((k) * (n + 1) * (n + 1) + (j) * (n + 1) + (i)))
    REQUIRE(sm_mesh_create(nv, nt, &s) == SM_OK);
    for (int k = 0; k < 2; k++)
        for (int j = 0; j <= n; j++)
            for (int i = 0; i <= n; i++) {
                double *v = s->v + 3 * (size_t)PID(i, j, k);
                v[0] = (double)i / n, v[1] = (double)j / n, v[2] = k ? 0.01 : 0.0;
            }
    for (int j = 0; j < n; j++)
        for (int i = 0; i < n; i++) {
            uint32_t a = PID(i, j, 0), b = PID(i + 1, j, 0), c = PID(i + 1, j + 1, 0), d = PID(i, j + 1, 0);
            uint32_t e = PID(i, j, 1), f = PID(i + 1, j, 1), g = PID(i + 1, j + 1, 1), h = PID(i, j + 1, 1);
            uint32_t tri[4][3] = {{a, c, b}, {a, d, c}, {e, f, g}, {e, g, h}};
            memcpy(s->t + 3 * t, tri, sizeof tri);
            t += 4;
        }
    for (int i = 0; i < n; i++) {
        int ends[4][4] = {{i, 0, i + 1, 0}, {n, i, n, i + 1}, {i + 1, n, i, n}, {0, i + 1, 0, i}};
        for (int q = 0; q < 4; q++) {
            uint32_t a = PID(ends[q][0], ends[q][1], 0), b = PID(ends[q][2], ends[q][3], 0);
            uint32_t c = PID(ends[q][2], ends[q][3], 1), d = PID(ends[q][0], ends[q][1], 1);
            uint32_t tri[2][3] = {{a, b, c}, {a, c, d}};
            memcpy(s->t + 3 * t, tri, sizeof tri);
            t += 2;
        }
    }
#undef PID
    REQUIRE(t == nt);
    res = run_default_valid(s, 512); /* 5 samples across the plate */
    fprintf(stderr, "  plate 1 x 1 x 0.01 (edges 0.1), force: %zu flattened, fill %.3f\n",
            res->diag.flattened, res->diag.fill);
    CHECK(res->diag.flattened <= nv / 20);
    CHECK(res->diag.fill > 0.98);
    sm_result_destroy(res);
    sm_mesh_destroy(s);
}

TEST_MAIN("makevalid", {"random_sphere", test_random_sphere},
          {"collapse_close_points", test_collapse_close_points},
          {"collapse_undo_at_failures", test_collapse_undo_at_failures},
          {"prism_orders_coplanar_top", test_prism_orders_coplanar_top},
          {"zero_area_caps", test_zero_area_caps},
          {"weld_orders_box_edges", test_weld_orders_box_edges},
          {"star_group_grows", test_star_group_grows},
          {"relocate_force_one_layer", test_relocate_force_one_layer},
          {"collapse_converged_group", test_collapse_converged_group},
          {"flatten_thin_ends", test_flatten_thin_ends},
          {"flatten_spares_thin_parts", test_flatten_spares_thin_parts},
          {"random_torus", test_random_torus}, {"random_pointy", test_random_pointy},
          {"random_bunny", test_random_bunny}, {"near_touching_sheets", test_near_touching_sheets},
          {"needle_cone", test_needle_cone}, {"zero_lengths_lifted", test_zero_lengths_lifted},
          {"prism_order_keeps_triangle", test_prism_order_keeps_triangle},
          {"self_intersecting_fails", test_self_intersecting_fails},
          {"converging_welds", test_converging_welds}, {"layers_auto", test_layers_auto},
          {"layers_auto_welded", test_layers_auto_welded},
          {"smooth_interior", test_smooth_interior},
          {"smooth_inner_boundary", test_smooth_inner_boundary},
          {"empty_cone_rim", test_empty_cone_rim}, {"cap_slivers", test_cap_slivers},
          {"growth_sliver_gate", test_growth_sliver_gate})
