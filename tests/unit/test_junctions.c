/* shellmesh: tests of the junctions method (core/junctions.c, report section 4): junction
 * points found with sub-cell accuracy where the medial structure is known (sphere centre,
 * cylinder cone apexes, the box's four junctions), none on an analytic slab, and the
 * extrusion that snaps the medial vertices to E u J. */
#include "check.h"
#include "core/alloc.h"
#include "core/aof.h"
#include "core/sdf.h"
#include "proto/read.h"

typedef struct fixture {
    sm_mesh *m;
    sm_grid *g, *f;
} fixture;

static fixture load(const char *name, int res)
{
    char path[512];
    fixture x = {0};
    sm_sdf_opts o;
    snprintf(path, sizeof path, "%s/%s", sm_test_data_dir(), name);
    REQUIRE(sm_read_mesh_file(path, NULL, &x.m, NULL) == SM_OK);
    sm_sdf_opts_default(&o);
    o.resolution = res;
    REQUIRE(sm_sdf_build(x.m, &o, NULL, &x.g, NULL) == SM_OK);
    REQUIRE(sm_aof_build(x.g, 0, NULL, &x.f, NULL) == SM_OK);
    return x;
}

static void unload(fixture *x)
{
    sm_mesh_destroy(x->m);
    sm_grid_destroy(x->g);
    sm_grid_destroy(x->f);
}

/* Distance from q to the nearest of the n points p. */
static double nearest(const double *p, size_t n, const double q[3])
{
    double best = HUGE_VAL;
    for (size_t i = 0; i < n; i++) {
        double d = 0;
        for (int k = 0; k < 3; k++)
            d += (p[3 * i + (size_t)k] - q[k]) * (p[3 * i + (size_t)k] - q[k]);
        best = fmin(best, sqrt(d));
    }
    return best;
}

static void test_known_junctions(void)
{
    static const struct {
        const char *mesh;
        size_t n;
        double pts[4][3];
    } cases[] = {
        {"sphere.obj", 1, {{0, 0, 0}}},
        {"pointy.obj", 1, {{0, 0, 0}}},
        {"cylinder.obj", 2, {{0, 0, 0.4}, {0, 0, -0.4}}},   /* apexes of the rim cones */
        {"box.obj", 4, {{0.5, 0.2, 0}, {0.5, -0.2, 0}, {-0.5, 0.2, 0}, {-0.5, -0.2, 0}}},
    };
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        fixture x = load(cases[c].mesh, 128);
        double *p = NULL, worst = 0;
        size_t n = 0;
        REQUIRE(sm_aof_junctions(x.g, x.f, SM_AOF_JUNCTION_MIN, 0, &p, &n, NULL) == SM_OK);
        for (size_t k = 0; k < cases[c].n; k++)
            worst = fmax(worst, nearest(p, n, cases[c].pts[k]));
        printf("  %s: %zu junctions, worst distance to the known ones %.4f (h %.4f)\n",
               cases[c].mesh, n, worst, x.g->h);
        CHECK_EQ(n, cases[c].n);
        CHECK(worst < 0.6 * x.g->h);   /* sub-cell */
        sm_free(p);
        unload(&x);
    }
}

static double slab(double z) { return fabs(z) - 0.5; }

/* A slab's mid-plane is a plateau of minima (grad phi = 0 there in x and y everywhere): no
 * sign change in those components, so no junction; the flux is only sheet-high anyway. */
static void test_no_junctions_on_a_sheet(void)
{
    const int n = 33;
    sm_grid *g = sm_calloc_array(1, sizeof *g), *f = NULL;
    double *p = (double *)&n;
    size_t np = 7;
    REQUIRE(g);
    g->nx = g->ny = g->nz = n;
    g->h = 1.0 / 16;
    for (int a = 0; a < 3; a++)
        g->origin[a] = -1.0;
    g->phi = sm_malloc_array((size_t)n * n * n, sizeof(float));
    REQUIRE(g->phi);
    for (int k = 0; k < n; k++)
        for (int j = 0; j < n * n; j++)
            g->phi[(size_t)j + (size_t)n * n * (size_t)k] = (float)slab(-1.0 + k * g->h);
    REQUIRE(sm_aof_build(g, 0, NULL, &f, NULL) == SM_OK);
    CHECK_EQ(sm_aof_junctions(g, f, 0.3, 0, &p, &np, NULL), SM_OK);
    CHECK_EQ(np, 0);
    sm_free(p);
    sm_grid_destroy(f);
    sm_grid_destroy(g);
}

/* Threads do not change the result. */
static void test_threads_deterministic(void)
{
    fixture x = load("bunny.obj", 64);
    double *a = NULL, *b = NULL;
    size_t na = 0, nb = 0;
    REQUIRE(sm_aof_junctions(x.g, x.f, SM_AOF_JUNCTION_MIN, 1, &a, &na, NULL) == SM_OK);
    REQUIRE(sm_aof_junctions(x.g, x.f, SM_AOF_JUNCTION_MIN, 2, &b, &nb, NULL) == SM_OK);
    printf("  bunny at 64: %zu junctions\n", na);
    CHECK(na > 0);
    CHECK_EQ(na, nb);
    CHECK(na == nb && memcmp(a, b, na * 3 * sizeof(double)) == 0);
    sm_free(a);
    sm_free(b);
    unload(&x);
}

/* The method on the box: every medial (edge and corner) vertex snaps to a point of E u J
 * inside its inward cone; the face vertices keep their AOF end points. */
static void test_extrude_junctions_box(void)
{
    fixture x = load("box.obj", 64);
    sm_aof_opts o;
    sm_method_stats st;
    sm_extrusion *e = NULL, *ea = NULL;
    size_t zero = 0, same = 0, faces = 0;
    sm_aof_opts_default(&o);
    o.max_length = 5.0;
    o.unfold = 0;   /* unfolding would move face vertices next to the snapped ones */
    REQUIRE(sm_extrude_junctions(x.m, x.g, x.f, &o, NULL, &e, &st, NULL) == SM_OK);
    REQUIRE(sm_extrude_aof(x.m, x.g, x.f, &o, NULL, &ea, NULL, NULL) == SM_OK);
    for (size_t i = 0; i < x.m->nv; i++) {
        const double *p = x.m->v + 3 * i;
        int on = (fabs(fabs(p[0]) - 1) < 1e-9) + (fabs(fabs(p[1]) - 0.7) < 1e-9) +
                 (fabs(fabs(p[2]) - 0.5) < 1e-9);
        zero += e->len[i] <= 0;
        if (on == 1) {
            faces++;
            same += e->len[i] == ea->len[i];
        }
    }
    printf("  box: %zu junctions, %zu medial, %zu snapped\n", st.junctions, st.medial,
           st.snapped);
    CHECK_EQ(st.junctions, 4);
    CHECK_EQ(st.medial, 92);
    CHECK_EQ(st.snapped, 92);
    CHECK_EQ(zero, 0);
    CHECK_EQ(same, faces);
    sm_extrusion_destroy(e);
    sm_extrusion_destroy(ea);
    unload(&x);
}

TEST_MAIN("junctions", T(test_known_junctions), T(test_no_junctions_on_a_sheet),
          T(test_threads_deterministic), T(test_extrude_junctions_box))
