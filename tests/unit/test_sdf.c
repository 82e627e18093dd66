/* shellmesh: tests of the signed distance field (core/sdf.c, core/sdf_sign.c, core/grid.c)
 * against brute force over all triangles, analytic sphere and box SDFs, winding numbers on a
 * mesh with holes, gradients, cancellation and allocation failures. */
#include "check.h"
#include <string.h>
#include "core/alloc.h"
#include "core/mesh.h"
#include "core/sdf.h"
#include "core/sdf_internal.h"
#include <ctype.h>
#include <stdatomic.h>

/* Tiny OBJ reader for the test meshes ("v x y z", "f a b c" with optional /t/n). */
static sm_mesh *load(const char *name)
{
    char path[512], line[512];
    FILE *f;
    size_t nv = 0, nt = 0, iv = 0, it = 0;
    sm_mesh *m = NULL;
    snprintf(path, sizeof path, "%s/%s", sm_test_data_dir(), name);
    f = fopen(path, "r");
    REQUIRE(f != NULL);
    while (fgets(line, sizeof line, f)) {
        nv += line[0] == 'v' && line[1] == ' ';
        nt += line[0] == 'f' && line[1] == ' ';
    }
    REQUIRE(sm_mesh_create(nv, nt, &m) == SM_OK);
    rewind(f);
    while (fgets(line, sizeof line, f)) {
        if (line[0] == 'v' && line[1] == ' ') {
            REQUIRE(sscanf(line + 2, "%lf %lf %lf", &m->v[3 * iv], &m->v[3 * iv + 1],
                           &m->v[3 * iv + 2]) == 3);
            iv++;
        } else if (line[0] == 'f' && line[1] == ' ') {
            char *p = line + 2, *e;
            int k;
            for (k = 0; k < 3; k++) {
                long x = strtol(p, &e, 10);
                REQUIRE(e != p);
                m->t[3 * it + (size_t)k] = (uint32_t)(x - 1);
                p = e;
                while (*p && !isspace((unsigned char)*p))
                    p++;
            }
            it++;
        }
    }
    fclose(f);
    return m;
}

static double dot(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static double seg2(const double *p, const double *a, const double *b)
{
    double e[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, w[3] = {p[0] - a[0], p[1] - a[1],
                                                                   p[2] - a[2]};
    double ee = dot(e, e), s = ee > 0 ? dot(w, e) / ee : 0, d[3];
    s = s < 0 ? 0 : s > 1 ? 1 : s;
    d[0] = w[0] - s * e[0];
    d[1] = w[1] - s * e[1];
    d[2] = w[2] - s * e[2];
    return dot(d, d);
}

/* Reference point-triangle distance, written differently from the library's: project onto the
 * plane, test barycentric coordinates, else the nearest of the three edges. */
static double ref_dist(const double *p, const double *a, const double *b, const double *c)
{
    double e1[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    double e2[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    double n[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                   e1[0] * e2[1] - e1[1] * e2[0]};
    double nn = dot(n, n), w[3] = {p[0] - a[0], p[1] - a[1], p[2] - a[2]}, m, x;
    if (nn > 1e-20 * dot(e1, e1) * dot(e2, e2)) {
        double s = dot(w, n) / nn, q[3] = {w[0] - s * n[0], w[1] - s * n[1], w[2] - s * n[2]};
        double d00 = dot(e1, e1), d01 = dot(e1, e2), d11 = dot(e2, e2), d20 = dot(q, e1);
        double d21 = dot(q, e2), den = d00 * d11 - d01 * d01;
        double v = (d11 * d20 - d01 * d21) / den, u = (d00 * d21 - d01 * d20) / den;
        if (v >= 0 && u >= 0 && v + u <= 1)
            return sqrt(s * s * nn);
    }
    m = seg2(p, a, b);
    x = seg2(p, b, c);
    m = x < m ? x : m;
    x = seg2(p, c, a);
    m = x < m ? x : m;
    return sqrt(m);
}

/* Distance to the nearest of all triangles. Uses the library's point-triangle distance, which
 * test_point_triangle_distance checks against ref_dist(): this tests the propagation. */
static double brute_dist(const sm_mesh *m, const double *x)
{
    double best = HUGE_VAL;
    size_t t;
    for (t = 0; t < m->nt; t++) {
        const uint32_t *v = m->t + 3 * t;
        double d = sm__point_tri_dist2(x, m->v + 3 * v[0], m->v + 3 * v[1], m->v + 3 * v[2]);
        best = d < best ? d : best;
    }
    return sqrt(best);
}

static double brute_winding(const sm_mesh *m, const double *x)
{
    double w = 0.0;
    size_t t;
    for (t = 0; t < m->nt; t++) {
        double A[3], B[3], C[3], la, lb, lc;
        int k;
        for (k = 0; k < 3; k++) {
            A[k] = m->v[3 * m->t[3 * t] + (size_t)k] - x[k];
            B[k] = m->v[3 * m->t[3 * t + 1] + (size_t)k] - x[k];
            C[k] = m->v[3 * m->t[3 * t + 2] + (size_t)k] - x[k];
        }
        la = sqrt(dot(A, A));
        lb = sqrt(dot(B, B));
        lc = sqrt(dot(C, C));
        w += 2.0 * atan2(A[0] * (B[1] * C[2] - B[2] * C[1]) + A[1] * (B[2] * C[0] - B[0] * C[2]) +
                             A[2] * (B[0] * C[1] - B[1] * C[0]),
                         la * lb * lc + dot(A, B) * lc + dot(B, C) * la + dot(C, A) * lb);
    }
    return w / (4.0 * M_PI);
}

static void node_pos(const sm_grid *g, size_t q, double x[3])
{
    size_t i = q % (size_t)g->nx, j = q / (size_t)g->nx % (size_t)g->ny;
    size_t k = q / ((size_t)g->nx * (size_t)g->ny);
    x[0] = g->origin[0] + g->h * (double)i;
    x[1] = g->origin[1] + g->h * (double)j;
    x[2] = g->origin[2] + g->h * (double)k;
}

static size_t nodes(const sm_grid *g)
{
    return (size_t)g->nx * (size_t)g->ny * (size_t)g->nz;
}

static sm_grid *build(const sm_mesh *m, int res, sm_sign_mode sign, sm_report *r)
{
    sm_sdf_opts o;
    sm_grid *g = NULL;
    sm_status st;
    sm_sdf_opts_default(&o);
    o.resolution = res;
    o.sign = sign;
    sm_report_init(r);
    st = sm_sdf_build(m, &o, NULL, &g, r);
    if (st != SM_OK)
        fprintf(stderr, "  sm_sdf_build: %s (%s)\n", sm_status_str(st), r->error);
    REQUIRE(st == SM_OK && g != NULL);
    return g;
}

/* Max |phi| error in cells against brute force over every node, and the number of sign
 * mismatches against the winding number at every wstride-th node clearly off the surface. */
static void compare_brute(const sm_mesh *m, const sm_grid *g, size_t wstride, double *maxerr,
                          int *signbad)
{
    size_t n = nodes(g);
    double me = 0.0;
    int bad = 0;
    long lq;
#pragma omp parallel for schedule(dynamic, 64) reduction(max : me) reduction(+ : bad)
    for (lq = 0; lq < (long)n; lq++) {
        double x[3], d, e;
        size_t q = (size_t)lq;
        node_pos(g, q, x);
        d = brute_dist(m, x);
        e = fabs(fabs(g->phi[q]) - d) / g->h;
        me = e > me ? e : me;
        if (q % wstride == 0 && d > 0.05 * g->h &&
            (g->phi[q] < 0) != (brute_winding(m, x) >= 0.5))
            bad++;
    }
    *maxerr = me;
    *signbad = bad;
}

static void test_point_triangle_distance(void)
{
    unsigned long long s = 12345;
    double maxe = 0.0;
    int it;
    for (it = 0; it < 200000; it++) {
        double P[4][3], d1, d2;
        int i, k;
        for (i = 0; i < 4; i++)
            for (k = 0; k < 3; k++) {
                s = s * 6364136223846793005ULL + 1442695040888963407ULL;
                P[i][k] = (double)(s >> 11) / 9007199254740992.0 * 4.0 - 2.0;
            }
        if (it % 10 == 0)   /* collinear, then coincident corners */
            for (k = 0; k < 3; k++)
                P[2][k] = it % 20 ? 2 * P[1][k] - P[0][k] : P[0][k];
        d1 = sqrt(sm__point_tri_dist2(P[3], P[0], P[1], P[2]));
        d2 = ref_dist(P[3], P[0], P[1], P[2]);
        if (fabs(d1 - d2) > maxe)
            maxe = fabs(d1 - d2);
    }
    printf("  point-triangle distance: max difference %.3g\n", maxe);
    CHECK_NEAR(maxe, 0.0, 1e-12);
}

static void test_opts_validation(void)
{
    sm_mesh *m = load("box.obj"), *e = NULL;
    sm_sdf_opts o;
    sm_report r;
    sm_grid *g = (sm_grid *)&o;   /* must be reset to NULL */
    sm_sdf_opts_default(&o);
    CHECK_EQ(o.resolution, 128);
    CHECK_EQ(o.padding, 3);
    CHECK_EQ(o.sign, SM_SIGN_AUTO);
    CHECK_EQ(o.threads, 0);

    o.resolution = 7;
    sm_report_init(&r);
    CHECK_EQ(sm_sdf_build(m, &o, NULL, &g, &r), SM_EINVAL);
    CHECK(g == NULL);
    CHECK_STR(r.error, "sdf: resolution 7 out of range 8..512");
    o.resolution = 513;
    sm_report_init(&r);
    CHECK_EQ(sm_sdf_build(m, &o, NULL, &g, &r), SM_EINVAL);
    CHECK_STR(r.error, "sdf: resolution 513 out of range 8..512");
    o.resolution = 16;
    o.padding = 8;
    sm_report_init(&r);
    CHECK_EQ(sm_sdf_build(m, &o, NULL, &g, &r), SM_EINVAL);
    CHECK_STR(r.error, "sdf: padding 8 out of range 0..7 for resolution 16 (at least 2 cells "
                       "must span the mesh)");
    o.padding = -1;
    sm_report_init(&r);
    CHECK_EQ(sm_sdf_build(m, &o, NULL, &g, &r), SM_EINVAL);
    o.padding = 3;
    o.sign = (sm_sign_mode)7;
    sm_report_init(&r);
    CHECK_EQ(sm_sdf_build(m, &o, NULL, &g, &r), SM_EINVAL);
    CHECK_STR(r.error, "sdf: sign mode 7 unknown (0 = auto, 1 = parity, 2 = winding)");
    o.sign = SM_SIGN_AUTO;
    o.threads = -2;
    sm_report_init(&r);
    CHECK_EQ(sm_sdf_build(m, &o, NULL, &g, &r), SM_EINVAL);
    CHECK_STR(r.error, "sdf: threads -2 out of range 0..1024 (0 = default)");
    o.threads = 0;
    CHECK_EQ(sm_sdf_build(NULL, &o, NULL, &g, NULL), SM_EINVAL);

    REQUIRE(sm_mesh_create(3, 0, &e) == SM_OK);
    sm_report_init(&r);
    CHECK_EQ(sm_sdf_build(e, &o, NULL, &g, &r), SM_EEMPTY);
    sm_mesh_destroy(e);

    m->t[7] = (uint32_t)m->nv;
    sm_report_init(&r);
    CHECK_EQ(sm_sdf_build(m, &o, NULL, &g, &r), SM_EINDEX);
    CHECK_STR(r.error, "sdf: triangle 2 references vertex 386 of 386");
    m->t[7] = 0;
    m->v[5] = NAN;
    sm_report_init(&r);
    CHECK_EQ(sm_sdf_build(m, &o, NULL, &g, &r), SM_ENONFINITE);
    CHECK_STR(r.error, "sdf: vertex 1 has a non-finite coordinate");
    memset(m->v, 0, m->nv * 3 * sizeof *m->v);
    sm_report_init(&r);
    CHECK_EQ(sm_sdf_build(m, &o, NULL, &g, &r), SM_EDEGENERATE);
    CHECK(g == NULL);
    sm_grid_destroy(NULL);
    sm_mesh_destroy(m);
}

/* box.obj spans [-1, 1] x [-0.7, 0.7] x [-0.5, 0.5]; its SDF is exact and analytic. */
static void test_box_analytic(void)
{
    sm_mesh *m = load("box.obj");
    sm_report r;
    sm_grid *g = build(m, 32, SM_SIGN_AUTO, &r);
    const double b[3] = {1.0, 0.7, 0.5};
    double me = 0.0, h = 2.0 / 26.0;
    size_t q;
    /* h = 2 / (32 - 2 * 3); x has 32 cells, y ceil(1.4 / h) + 6 = 25, z 13 + 6 = 19 */
    CHECK_NEAR(g->h, h, 1e-15);
    CHECK_EQ(g->nx, 33);
    CHECK_EQ(g->ny, 26);
    CHECK_EQ(g->nz, 20);
    CHECK_NEAR(g->origin[0], -1.0 - 3 * h, 1e-12);
    CHECK_NEAR(g->origin[1], -12.5 * h, 1e-12);
    CHECK_NEAR(g->origin[2], -9.5 * h, 1e-12);
    CHECK_EQ(r.nwarnings, 0);
    for (q = 0; q < nodes(g); q++) {
        double x[3], d[3], out = 0.0, in = -HUGE_VAL, ref;
        int k;
        node_pos(g, q, x);
        for (k = 0; k < 3; k++) {
            d[k] = fabs(x[k]) - b[k];
            out += d[k] > 0 ? d[k] * d[k] : 0.0;
            in = d[k] > in ? d[k] : in;
        }
        ref = sqrt(out) + (in < 0 ? in : 0.0);
        if (fabs(g->phi[q] - ref) / g->h > me)
            me = fabs(g->phi[q] - ref) / g->h;
    }
    printf("  box 32: max |phi - analytic| = %.3g cells\n", me);
    CHECK_NEAR(me, 0.0, 1e-4);
    sm_grid_destroy(g);
    sm_mesh_destroy(m);
}

/* sphere.obj is an icosphere inscribed in the unit sphere: against brute force the SDF is
 * exact; against |x| - 1 it differs by at most the largest gap between sphere and faces. */
static void test_sphere(void)
{
    sm_mesh *m = load("sphere.obj");
    sm_report r;
    sm_grid *g = build(m, 32, SM_SIGN_AUTO, &r);
    double gap, me = 0.0, ma = 0.0, cen[3] = {0, 0, 0};
    int signbad;
    size_t q;
    /* the faces lie inside the unit ball: the widest gap is at the face nearest the centre */
    gap = 1.0 - brute_dist(m, cen);
    compare_brute(m, g, 3, &me, &signbad);
    for (q = 0; q < nodes(g); q++) {
        double x[3], e;
        node_pos(g, q, x);
        e = fabs(g->phi[q] - (sqrt(dot(x, x)) - 1.0));
        ma = e > ma ? e : ma;
    }
    printf("  sphere 32: max error vs brute force %.3g cells, vs |x|-1 %.3g (gap %.3g), "
           "sign mismatches %d\n", me, ma, gap, signbad);
    CHECK_NEAR(me, 0.0, 0.05);
    CHECK_EQ(signbad, 0);
    CHECK(ma <= gap + 1e-6);
    CHECK(gap > 0.0 && gap < 0.02);
    CHECK_NEAR(sm_grid_value(g, cen), -(1.0 - gap), 1e-6);   /* the centre is a node */
    sm_grid_destroy(g);
    sm_mesh_destroy(m);
}

static void test_bunny_bruteforce(void)
{
    sm_mesh *m = load("bunny.obj");
    sm_report r;
    sm_grid *g = build(m, 32, SM_SIGN_AUTO, &r);
    double me;
    int signbad;
    compare_brute(m, g, 5, &me, &signbad);
    printf("  bunny 32 (%d x %d x %d): max error vs brute force %.4f cells, sign mismatches "
           "%d\n", g->nx, g->ny, g->nz, me, signbad);
    CHECK(me <= 0.05);
    CHECK_EQ(signbad, 0);
    CHECK_EQ(r.nwarnings, 0);
    sm_grid_destroy(g);
    sm_mesh_destroy(m);
}

/* Every sign mode agrees on a closed mesh, and results do not depend on the thread count. */
static void test_modes_and_threads(void)
{
    sm_mesh *m = load("torus.obj");
    sm_report r;
    sm_sdf_opts o;
    sm_grid *a = build(m, 48, SM_SIGN_PARITY, &r), *b = build(m, 48, SM_SIGN_WINDING, &r);
    sm_grid *c = NULL;
    CHECK(memcmp(a->phi, b->phi, nodes(a) * sizeof *a->phi) == 0);
    sm_sdf_opts_default(&o);
    o.resolution = 48;
    o.threads = 1;
    REQUIRE(sm_sdf_build(m, &o, NULL, &c, NULL) == SM_OK);
    CHECK(memcmp(a->phi, c->phi, nodes(a) * sizeof *a->phi) == 0);
    sm_grid_destroy(c);
    o.threads = 2;
    REQUIRE(sm_sdf_build(m, &o, NULL, &c, NULL) == SM_OK);
    CHECK(memcmp(a->phi, c->phi, nodes(a) * sizeof *a->phi) == 0);
    sm_grid_destroy(a);
    sm_grid_destroy(b);
    sm_grid_destroy(c);
    sm_mesh_destroy(m);
}

/* Drops the triangles with a corner within `radius` of point c (a hole around c). */
static size_t cut_hole(sm_mesh *m, const double c[3], double radius)
{
    size_t t, w = 0;
    for (t = 0; t < m->nt; t++) {
        int k, drop = 0;
        for (k = 0; k < 3; k++) {
            const double *p = m->v + 3 * m->t[3 * t + (size_t)k];
            double d[3] = {p[0] - c[0], p[1] - c[1], p[2] - c[2]};
            drop |= dot(d, d) < radius * radius;
        }
        if (!drop) {
            memmove(m->t + 3 * w, m->t + 3 * t, 3 * sizeof *m->t);
            w++;
        }
    }
    t = m->nt - w;
    m->nt = w;
    return t;
}

static void check_holed_sphere(sm_mesh *m, int res, const char *what)
{
    sm_report r;
    sm_grid *g = build(m, res, SM_SIGN_AUTO, &r), *w;
    size_t q, n = nodes(g);
    int inside_bad = 0, outside_bad = 0, gwn_bad = 0, gwn_checked = 0;
    CHECK(r.nwarnings >= 1);
    CHECK_STR(r.warnings[0].code, "sdf_open_winding");
    for (q = 0; q < n; q++) {
        double x[3], rr;
        node_pos(g, q, x);
        rr = sqrt(dot(x, x));
        inside_bad += rr < 0.7 && !(g->phi[q] < 0);
        outside_bad += rr > 1.3 && !(g->phi[q] > 0);
        if (q % 5 == 0) {
            double wn = brute_winding(m, x);
            if (fabs(wn - 0.5) > 0.05 && fabs(g->phi[q]) > 0.05 * g->h) {
                gwn_checked++;
                gwn_bad += (g->phi[q] < 0) != (wn >= 0.5);
            }
        }
    }
    printf("  %s: %zu boundary edges, %d inside positive, %d outside negative, %d of %d "
           "winding-number signs differ\n", what, r.warnings[0].count, inside_bad,
           outside_bad, gwn_bad, gwn_checked);
    CHECK_EQ(inside_bad, 0);
    CHECK_EQ(outside_bad, 0);
    CHECK_EQ(gwn_bad, 0);
    w = build(m, res, SM_SIGN_WINDING, &r);
    CHECK(memcmp(g->phi, w->phi, n * sizeof *g->phi) == 0);
    sm_grid_destroy(w);
    sm_grid_destroy(g);
}

static void test_sign_with_holes(void)
{
    sm_mesh *m = load("sphere.obj");
    const double c1[3] = {0.0, 0.0, 1.0}, c2[3] = {0.6, -0.8, 0.0}, c3[3] = {-1.0, 0.0, 0.0};
    size_t cut = cut_hole(m, c1, 0.15);
    CHECK(cut > 0 && cut < 20);
    check_holed_sphere(m, 32, "sphere, one small hole");
    cut_hole(m, c2, 0.2);
    check_holed_sphere(m, 40, "sphere, two holes");
    cut = cut_hole(m, c3, 0.6);
    CHECK(cut > 60);
    check_holed_sphere(m, 40, "sphere, two holes and a wide cap");
    sm_mesh_destroy(m);
}

/* The gradient of a sphere's SDF points radially and has unit length. The icosphere's own
 * field deviates from radial near the surface (outside, it points away from the nearest
 * vertex or edge), so the probes stay inside radius 0.8 and outside radius 1.4. */
static void test_gradient_radial(void)
{
    sm_mesh *m = load("sphere.obj");
    sm_report r;
    sm_grid *g = build(m, 48, SM_SIGN_AUTO, &r);
    unsigned long long s = 99;
    double worst_cos = 1.0, worst_len = 0.0;
    int it;
    for (it = 0; it < 1000; it++) {
        static const double radii[] = {0.3, 0.45, 0.6, 0.8, 1.4, 1.6, 1.8, 2.0};
        double dir[3], x[3], gr[3], len, rad = radii[it % 8];
        int k;
        for (k = 0; k < 3; k++) {
            s = s * 6364136223846793005ULL + 1442695040888963407ULL;
            dir[k] = (double)(s >> 11) / 9007199254740992.0 - 0.5;
        }
        len = sqrt(dot(dir, dir));
        for (k = 0; k < 3; k++)
            x[k] = rad * dir[k] / len;
        if (!sm_grid_contains(g, x))
            continue;
        sm_grid_gradient(g, x, gr);
        len = sqrt(dot(gr, gr));
        if (dot(gr, x) / (len * rad) < worst_cos)
            worst_cos = dot(gr, x) / (len * rad);
        if (fabs(len - 1.0) > worst_len)
            worst_len = fabs(len - 1.0);
    }
    printf("  sphere gradient: min cos to radial %.5f, max | |grad| - 1 | %.4f\n", worst_cos,
           worst_len);
    CHECK(worst_cos > 0.995);
    CHECK(worst_len < 0.05);
    sm_grid_destroy(g);
    sm_mesh_destroy(m);
}

static void test_value_and_contains(void)
{
    sm_mesh *m = load("box.obj");
    sm_report r;
    sm_grid *g = build(m, 16, SM_SIGN_AUTO, &r);
    size_t q = (size_t)3 + (size_t)g->nx * (5 + (size_t)g->ny * 2);
    double x[3], y[3], lo[3], hi[3], gr[3], mid;
    int k;
    node_pos(g, q, x);
    CHECK_NEAR(sm_grid_value(g, x), g->phi[q], 1e-6);
    CHECK(sm_grid_contains(g, x));
    /* halfway between two nodes along x: the mean */
    y[0] = x[0] + 0.5 * g->h;
    y[1] = x[1];
    y[2] = x[2];
    mid = 0.5 * (g->phi[q] + g->phi[q + 1]);
    CHECK_NEAR(sm_grid_value(g, y), mid, 1e-6);
    for (k = 0; k < 3; k++) {
        lo[k] = g->origin[k];
        hi[k] = g->origin[k] + g->h * (k == 0 ? g->nx - 1 : k == 1 ? g->ny - 1 : g->nz - 1);
    }
    CHECK(sm_grid_contains(g, lo));
    CHECK(sm_grid_contains(g, hi));
    /* outside: clamped onto the box */
    y[0] = hi[0] + 5.0;
    y[1] = lo[1] - 3.0;
    y[2] = x[2];
    CHECK(!sm_grid_contains(g, y));
    x[0] = hi[0];
    x[1] = lo[1];
    CHECK_NEAR(sm_grid_value(g, y), sm_grid_value(g, x), 1e-12);
    /* the corner node's gradient uses one-sided differences and stays finite */
    sm_grid_gradient(g, lo, gr);
    CHECK(isfinite(gr[0]) && isfinite(gr[1]) && isfinite(gr[2]));
    CHECK(gr[0] < 0 && gr[1] < 0 && gr[2] < 0);
    sm_grid_destroy(g);
    sm_mesh_destroy(m);
}

typedef struct prog {
    atomic_int cancel;
    double cancel_at;
    double last;
    int calls, bad_stage, backwards;
} prog;

static void on_progress(void *ud, const char *stage, double f)
{
    prog *p = ud;
    p->calls++;
    p->bad_stage += strcmp(stage, "sdf") != 0;
    p->backwards += f < p->last;
    p->last = f;
    if (p->cancel_at >= 0 && f >= p->cancel_at)
        atomic_store(&p->cancel, 1);
}

static void test_progress_and_cancel(void)
{
    sm_mesh *m = load("bunny.obj");
    static const double at[] = {-1.0, 0.0, 0.05, 0.3, 0.5, 0.8, 0.85, 0.9};
    size_t i;
    for (i = 0; i < sizeof at / sizeof at[0]; i++) {
        prog pd;
        sm_progress pr;
        sm_sdf_opts o;
        sm_report r;
        sm_grid *g = NULL;
        sm_status st;
        atomic_init(&pd.cancel, 0);
        pd.cancel_at = at[i];
        pd.last = -1.0;
        pd.calls = pd.bad_stage = pd.backwards = 0;
        pr.fn = on_progress;
        pr.ud = &pd;
        pr.cancel = &pd.cancel;
        sm_sdf_opts_default(&o);
        o.resolution = 48;
        sm_report_init(&r);
        st = sm_sdf_build(m, &o, &pr, &g, &r);
        CHECK_EQ(pd.bad_stage, 0);
        CHECK_EQ(pd.backwards, 0);
        if (at[i] < 0) {
            CHECK_EQ(st, SM_OK);
            CHECK(g != NULL);
            CHECK_NEAR(pd.last, 1.0, 0.0);
            CHECK(pd.calls >= 8);
        } else {
            CHECK_EQ(st, SM_ECANCELED);
            CHECK(g == NULL);
            CHECK_STR(r.error, "sdf: canceled");
            CHECK(pd.last <= at[i] + 0.1);
        }
        sm_grid_destroy(g);
    }
    sm_mesh_destroy(m);
}

/* Failing each allocation in turn yields SM_ENOMEM, never a crash or a leak (run under the
 * sanitize config to see leaks). */
static void test_alloc_failures(void)
{
    sm_mesh *m = load("torus.obj");
    sm_sdf_opts o;
    unsigned long n, total;
    sm_grid *g = NULL;
    int ok = 0, nomem = 0, other = 0;
    sm_sdf_opts_default(&o);
    o.resolution = 16;
    o.threads = 1;   /* one hit buffer: the allocation sequence is deterministic */
    sm_alloc_fail_after(0);
    REQUIRE(sm_sdf_build(m, &o, NULL, &g, NULL) == SM_OK);
    total = sm_alloc_count();
    sm_grid_destroy(g);
    for (n = 1; n <= total + 1; n++) {
        sm_report r;
        sm_status st;
        sm_report_init(&r);
        sm_alloc_fail_after(n);
        st = sm_sdf_build(m, &o, NULL, &g, &r);
        sm_alloc_fail_after(0);
        if (st == SM_OK) {
            ok++;
            sm_grid_destroy(g);
        } else if (st == SM_ENOMEM && g == NULL && r.error[0]) {
            nomem++;
        } else {
            other++;
        }
    }
    printf("  %lu allocations: %d runs out of memory, %d succeeded\n", total, nomem, ok);
    CHECK_EQ(other, 0);
    CHECK_EQ(nomem, (int)total);
    CHECK_EQ(ok, 1);
    sm_mesh_destroy(m);
}

/* Refinement outside limited to a few cells (what the pipeline asks for): every node inside
 * and within that distance outside has the value of the full refinement bit for bit, every
 * sign is the same, and beyond it the sweeps' estimate is never below the true distance.
 * Bunny and torus, 1 and 2 threads, with the progress still rising. */
static void test_outside_limited(void)
{
    const char *names[2] = {"bunny.obj", "torus.obj"};
    for (int mi = 0; mi < 2; mi++)
        for (int th = 1; th <= 2; th++) {
            sm_mesh *m = load(names[mi]);
            sm_sdf_opts o;
            sm_grid *a = NULL, *b = NULL;
            sm_report r;
            sm_progress pr;
            prog pg;
            size_t n, same = 0, far = 0, diff = 0;
            memset(&pr, 0, sizeof pr);
            memset(&pg, 0, sizeof pg);
            pg.cancel_at = -1;
            pr.fn = on_progress;
            pr.ud = &pg;
            sm_sdf_opts_default(&o);
            o.resolution = 64;
            o.threads = th;
            sm_report_init(&r);
            REQUIRE(sm_sdf_build(m, &o, NULL, &a, &r) == SM_OK);
            o.outside = 3.0;
            REQUIRE(sm_sdf_build(m, &o, &pr, &b, &r) == SM_OK);
            CHECK_EQ(pg.backwards, 0);
            CHECK_EQ(pg.bad_stage, 0);
            CHECK(pg.last >= 1.0);
            n = (size_t)a->nx * (size_t)a->ny * (size_t)a->nz;
            for (size_t q = 0; q < n; q++) {
                float x = a->phi[q], y = b->phi[q];
                CHECK((x < 0) == (y < 0));
                if (x <= 3.0f * (float)a->h) {
                    same += x == y;
                    diff += x != y;
                } else {
                    far++;
                    if (!(y >= x * (1.0f - 1e-6f)))
                        diff++;
                }
            }
            CHECK_EQ(diff, 0);
            CHECK(same > n / 10);
            CHECK(far > n / 10);
            sm_grid_destroy(a);
            sm_grid_destroy(b);
            sm_mesh_destroy(m);
        }
}

TEST_MAIN("sdf", T(test_point_triangle_distance), T(test_opts_validation),
          T(test_box_analytic), T(test_sphere), T(test_bunny_bruteforce),
          T(test_modes_and_threads), T(test_sign_with_holes), T(test_gradient_radial),
          T(test_value_and_contains), T(test_progress_and_cancel), T(test_alloc_failures),
          T(test_outside_limited))
