/* shellmesh: tests of the AOF field (core/aof.c) on analytic distance fields (slab, cylinder,
 * sphere, with the medial sheet on and between nodes) and on SDFs of the test meshes: the
 * flux is large on the medial surface (sheet < seam < point) and ~0 elsewhere. Prints the
 * values it measures. */
#include "check.h"
#include "core/alloc.h"
#include "core/aof.h"
#include "core/sdf.h"
#include "proto/read.h"

typedef double (*field_fn)(const double x[3]);

/* An n^3 grid of spacing h centred on the origin (node n/2 at 0 when off = 0; shifted by
 * off * h otherwise), phi = fn. */
static sm_grid *analytic(int n, double h, double off, field_fn fn)
{
    sm_grid *g = sm_calloc_array(1, sizeof *g);
    REQUIRE(g);
    g->nx = g->ny = g->nz = n;
    g->h = h;
    for (int a = 0; a < 3; a++)
        g->origin[a] = -(n / 2) * h + off * h;
    g->phi = sm_malloc_array((size_t)n * (size_t)n * (size_t)n, sizeof(float));
    REQUIRE(g->phi);
    for (int k = 0; k < n; k++)
        for (int j = 0; j < n; j++)
            for (int i = 0; i < n; i++) {
                double x[3] = {g->origin[0] + i * h, g->origin[1] + j * h, g->origin[2] + k * h};
                g->phi[(size_t)i + (size_t)n * ((size_t)j + (size_t)n * (size_t)k)] = (float)fn(x);
            }
    return g;
}

static double node_f(const sm_grid *f, int i, int j, int k)
{
    return f->phi[(size_t)i + (size_t)f->nx * ((size_t)j + (size_t)f->ny * (size_t)k)];
}

static double at(const sm_grid *f, double x, double y, double z)
{
    double p[3] = {x, y, z};
    return sm_grid_value(f, p);
}

static double slab(const double x[3]) { return fabs(x[2]) - 0.5; }
static double cylinder(const double x[3]) { return sqrt(x[0] * x[0] + x[1] * x[1]) - 0.5; }
static double sphere(const double x[3])
{
    return sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]) - 0.5;
}

/* Ideal sheet value: (2 / 26) (1 + 4 / sqrt 2 + 4 / sqrt 3). */
#define SHEET 0.472141

/* Slab |z| < 0.5 with nodes on its mid-plane: exact values (phi is piecewise linear). */
static void test_slab_on_nodes(void)
{
    const int n = 33, c = 16;
    const double h = 1.0 / 16;
    sm_grid *g = analytic(n, h, 0.0, slab), *f = NULL;
    REQUIRE(sm_aof_build(g, 0, NULL, &f, NULL) == SM_OK);
    printf("  slab: F(z=0) %.5f, F(z=h) %.5f, F(z=2h) %.5f, F(z=5h) %.5f\n",
           node_f(f, c, c, c), node_f(f, c, c, c + 1), node_f(f, c, c, c + 2),
           node_f(f, c, c, c + 5));
    CHECK_NEAR(node_f(f, c, c, c), SHEET, 1e-4);
    CHECK_NEAR(node_f(f, 5, 27, c), SHEET, 1e-4);
    CHECK_NEAR(node_f(f, c, c, c + 1), SHEET / 2, 1e-4);
    CHECK_NEAR(node_f(f, c, c, c - 1), SHEET / 2, 1e-4);
    for (int k = 2; k < 8; k++) {
        CHECK_NEAR(node_f(f, c, c, c + k), 0.0, 1e-5);
        CHECK_NEAR(node_f(f, c, c, c - k), 0.0, 1e-5);
    }
    /* the surface z = +-0.5 is a kink of |z| - 0.5 only at z = 0: F stays 0 across it */
    CHECK_NEAR(node_f(f, c, c, c + 8), 0.0, 1e-5);
    /* the border layer is 0 by definition */
    CHECK_EQ(node_f(f, 0, c, c), 0.0);
    CHECK_EQ(node_f(f, c, c, n - 1), 0.0);
    sm_grid_destroy(f);
    sm_grid_destroy(g);
}

/* The same slab with its mid-plane half-way between two node layers: both get 3/4 of the
 * ideal value, and the interpolated maximum lies on the sheet. */
static void test_slab_between_nodes(void)
{
    const int n = 33;
    const double h = 1.0 / 16;
    sm_grid *g = analytic(n, h, 0.5, slab), *f = NULL;
    REQUIRE(sm_aof_build(g, 0, NULL, &f, NULL) == SM_OK);
    printf("  slab (sheet between nodes): F(0) %.5f, F(h/2) %.5f, F(3h/2) %.5f, F(5h/2) %.5f\n",
           at(f, 0.05, 0.05, 0.0), at(f, 0.05, 0.05, h / 2), at(f, 0.05, 0.05, 1.5 * h),
           at(f, 0.05, 0.05, 2.5 * h));
    CHECK_NEAR(at(f, 0, 0, h / 2), 0.75 * SHEET, 1e-4);
    CHECK_NEAR(at(f, 0, 0, -h / 2), 0.75 * SHEET, 1e-4);
    CHECK_NEAR(at(f, 0, 0, 0), 0.75 * SHEET, 1e-4);
    CHECK_NEAR(at(f, 0, 0, 1.5 * h), 0.25 * SHEET, 1e-4);
    CHECK_NEAR(at(f, 0, 0, 2.5 * h), 0.0, 1e-5);
    sm_grid_destroy(f);
    sm_grid_destroy(g);
}

/* Infinite cylinder r < 0.5: a seam (the axis) is stronger than a sheet; off the axis F
 * follows the divergence 1 / r of grad phi: F ~ SHEET * h / r. */
static void test_cylinder_axis(void)
{
    const int n = 33, c = 16;
    const double h = 1.0 / 16;
    sm_grid *g = analytic(n, h, 0.0, cylinder), *f = NULL;
    double axis, r3, r6;
    REQUIRE(sm_aof_build(g, 0, NULL, &f, NULL) == SM_OK);
    axis = node_f(f, c, c, c);
    r3 = node_f(f, c + 3, c, c);
    r6 = node_f(f, c + 6, c, c);
    printf("  cylinder: F(axis) %.5f, F(r=h) %.5f, F(r=3h) %.5f, F(r=6h) %.5f\n", axis,
           node_f(f, c + 1, c, c), r3, r6);
    CHECK(axis > 0.7 && axis < 0.85);
    CHECK(axis > SHEET);
    CHECK_NEAR(node_f(f, c, c, c + 5), axis, 1e-5);   /* the same all along the axis */
    CHECK_NEAR(r3, SHEET / 3, 0.01);
    CHECK_NEAR(r6, SHEET / 6, 0.003);
    sm_grid_destroy(f);
    sm_grid_destroy(g);
}

/* Sphere r < 0.5: the centre (a point of the medial surface) is the strongest feature;
 * off-centre F ~ 2 SHEET h / r (divergence 2 / r). */
static void test_sphere_centre(void)
{
    const int n = 33, c = 16;
    const double h = 1.0 / 16;
    sm_grid *g = analytic(n, h, 0.0, sphere), *f = NULL;
    double centre, r3, r6;
    REQUIRE(sm_aof_build(g, 0, NULL, &f, NULL) == SM_OK);
    centre = node_f(f, c, c, c);
    r3 = node_f(f, c, c + 3, c);
    r6 = node_f(f, c, c, c + 6);
    printf("  sphere: F(centre) %.5f, F(r=h) %.5f, F(r=3h) %.5f, F(r=6h) %.5f\n", centre,
           node_f(f, c + 1, c, c), r3, r6);
    CHECK(centre > 0.9 && centre <= 1.0 + 1e-6);
    CHECK_NEAR(r3, 2 * SHEET / 3, 0.01);
    CHECK_NEAR(r6, 2 * SHEET / 6, 0.003);
    sm_grid_destroy(f);
    sm_grid_destroy(g);
}

/* Threads do not change the values. */
static void test_threads_identical(void)
{
    sm_grid *g = analytic(29, 1.0 / 14, 0.3, sphere), *f1 = NULL, *f2 = NULL;
    size_t n = 29 * 29 * 29, diff = 0;
    REQUIRE(sm_aof_build(g, 1, NULL, &f1, NULL) == SM_OK);
    REQUIRE(sm_aof_build(g, 3, NULL, &f2, NULL) == SM_OK);
    for (size_t i = 0; i < n; i++)
        diff += f1->phi[i] != f2->phi[i];
    CHECK_EQ(diff, 0);
    CHECK_EQ(f1->nx, 29);
    CHECK_EQ(f1->h, g->h);
    sm_grid_destroy(f1);
    sm_grid_destroy(f2);
    sm_grid_destroy(g);
}

static sm_grid *mesh_sdf(const char *name, int res)
{
    char path[512];
    sm_mesh *m = NULL;
    sm_grid *g = NULL;
    sm_sdf_opts o;
    sm_report r;
    sm_report_init(&r);
    snprintf(path, sizeof path, "%s/%s", sm_test_data_dir(), name);
    REQUIRE(sm_read_mesh_file(path, NULL, &m, &r) == SM_OK);
    sm_sdf_opts_default(&o);
    o.resolution = res;
    REQUIRE(sm_sdf_build(m, &o, NULL, &g, &r) == SM_OK);
    sm_mesh_destroy(m);
    return g;
}

/* Box [-1,1] x [-0.7,0.7] x [-0.5,0.5]: its medial surface is the mid-plane z = 0 for
 * |x| < 0.5, |y| < 0.2, plus the bisector sheets of the 12 edges. */
static void test_box_mesh(void)
{
    sm_grid *g = mesh_sdf("box.obj", 64), *f = NULL;
    double mid, bis, off1, off2, face;
    REQUIRE(sm_aof_build(g, 0, NULL, &f, NULL) == SM_OK);
    mid = at(f, 0.1, 0.05, 0.0);
    bis = at(f, 0.8, 0.0, 0.3);      /* bisector of the edge x = 1, z = 0.5 */
    off1 = at(f, 0.1, 0.05, 0.25);   /* half-way between mid-plane and top face */
    off2 = at(f, 0.0, 0.45, -0.1);   /* between sheets */
    face = at(f, 0.0, 0.0, 0.5);     /* on the top face */
    printf("  box (h %.4f): mid-plane %.4f, edge bisector %.4f, off-medial %.4f %.4f, "
           "face %.4f\n", g->h, mid, bis, off1, off2, face);
    CHECK(mid > 0.3);
    CHECK(bis > 0.15);
    CHECK(bis < mid);   /* a 90-degree sheet is weaker than the slab's */
    CHECK_NEAR(off1, 0.0, 0.02);
    CHECK_NEAR(off2, 0.0, 0.02);
    CHECK_NEAR(face, 0.0, 0.02);
    sm_grid_destroy(f);
    sm_grid_destroy(g);
}

/* Cylinder r 0.6, |z| < 1: the axis for |z| < 0.4 is a seam; mid-radius points are not
 * medial. Convex rims (flux of the outer fan and the inner cone) are positive. */
static void test_cylinder_mesh(void)
{
    sm_grid *g = mesh_sdf("cylinder.obj", 64), *f = NULL;
    double axis, off, rim;
    REQUIRE(sm_aof_build(g, 0, NULL, &f, NULL) == SM_OK);
    axis = at(f, 0.0, 0.0, 0.1);
    off = at(f, 0.3, 0.0, 0.1);
    rim = at(f, 0.6, 0.0, 1.0);
    printf("  cylinder (h %.4f): axis %.4f, r=0.3 %.4f, rim %.4f\n", g->h, axis, off, rim);
    CHECK(axis > 0.5);
    CHECK_NEAR(off, SHEET * g->h / 0.3, 0.005);   /* divergence 1 / r, not medial */
    CHECK(rim > 0.2);
    sm_grid_destroy(f);
    sm_grid_destroy(g);
}

static void test_sphere_mesh(void)
{
    sm_grid *g = mesh_sdf("sphere.obj", 64), *f = NULL;
    double c, half, surf;
    REQUIRE(sm_aof_build(g, 0, NULL, &f, NULL) == SM_OK);
    c = at(f, 0, 0, 0);
    half = at(f, 0.5, 0.1, 0.0);
    surf = at(f, 0.0, 0.0, 0.999);
    printf("  sphere (h %.4f): centre %.4f, r=0.5 %.4f, surface %.4f\n", g->h, c, half, surf);
    CHECK(c > 0.6);
    CHECK_NEAR(half, 2 * SHEET * g->h / 0.51, 0.005);  /* divergence 2 / r, not medial */
    /* on the faceted surface: the curvature term plus the vertices' convex kinks */
    CHECK(surf > 0.0 && surf < 0.1);
    sm_grid_destroy(f);
    sm_grid_destroy(g);
}

static void test_invalid(void)
{
    sm_grid g;
    sm_grid *f = (sm_grid *)&g;
    sm_report r;
    memset(&g, 0, sizeof g);
    sm_report_init(&r);
    CHECK_EQ(sm_aof_build(&g, 0, NULL, &f, &r), SM_EINVAL);
    CHECK(f == NULL);
    CHECK(strstr(r.error, "aof") != NULL);
}

TEST_MAIN("aof", T(test_slab_on_nodes), T(test_slab_between_nodes), T(test_cylinder_axis),
          T(test_sphere_centre), T(test_threads_identical), T(test_box_mesh),
          T(test_cylinder_mesh), T(test_sphere_mesh), T(test_invalid))
