/* shellmesh: tests of force-following (core/force.c): the curvature flow against its exact
 * speed on a sphere and on planes, traces on the box and the sphere, junction versus trace
 * end, statistics, cancellation and allocation failures. */
#include "check.h"
#include "core/alloc.h"
#include "core/force.h"
#include "core/sdf.h"
#include "proto/read.h"
#include <stdatomic.h>

/* An n^3 grid of spacing h centred on the origin with phi(x) = f(x). */
static sm_grid *analytic(int n, double h, double (*f)(const double x[3]))
{
    sm_grid *g = sm_calloc_array(1, sizeof *g);
    REQUIRE(g);
    g->nx = g->ny = g->nz = n;
    g->h = h;
    for (int a = 0; a < 3; a++)
        g->origin[a] = -0.5 * h * (n - 1);
    g->phi = sm_malloc_array((size_t)n * n * n, sizeof(float));
    REQUIRE(g->phi);
    for (int k = 0; k < n; k++)
        for (int j = 0; j < n; j++)
            for (int i = 0; i < n; i++) {
                double x[3] = {g->origin[0] + h * i, g->origin[1] + h * j, g->origin[2] + h * k};
                g->phi[(size_t)i + (size_t)n * ((size_t)j + (size_t)n * (size_t)k)] = (float)f(x);
            }
    return g;
}

static double sphere_phi(const double x[3])
{
    return sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]) - 1.5;
}

static double slab_phi(const double x[3]) { return fabs(x[2]) - 1.0; }

/* Level sets of a sphere move inward under mean-curvature flow at speed 2 / r: phi rises
 * by n dt 2 / r (dt = 0.15 h^2 in mesh units) at radius r. */
static void test_smooth_sphere_speed(void)
{
    const double h = 0.1;
    sm_grid *g = analytic(41, h, sphere_phi), *s = NULL;
    double x[3] = {1.0, 0.0, 0.0}, y[3] = {0.0, -0.6, 0.0};
    REQUIRE(sm_force_smooth(g, 10, 1, NULL, &s) == SM_OK);
    CHECK_NEAR(sm_grid_value(s, x) - sm_grid_value(g, x), 10 * 0.15 * h * h * 2.0 / 1.0, 0.003);
    CHECK_NEAR(sm_grid_value(s, y) - sm_grid_value(g, y), 10 * 0.15 * h * h * 2.0 / 0.6, 0.004);
    /* outside the band (phi >= h) nothing moves */
    {
        double z[3] = {1.9, 0.0, 0.0};
        CHECK_NEAR(sm_grid_value(s, z), sm_grid_value(g, z), 1e-7);
    }
    sm_grid_destroy(g);
    sm_grid_destroy(s);
}

/* Planar level sets have zero curvature: a slab's field is a fixed point, its mid-plane
 * kink included (the flow smooths level-set creases, not 1-D profiles). */
static void test_smooth_slab_fixed(void)
{
    sm_grid *g = analytic(21, 0.1, slab_phi), *s = NULL;
    size_t n = 21 * 21 * 21;
    double worst = 0;
    REQUIRE(sm_force_smooth(g, 20, 0, NULL, &s) == SM_OK);
    for (size_t i = 0; i < n; i++)
        worst = fmax(worst, fabs((double)s->phi[i] - (double)g->phi[i]));
    CHECK_NEAR(worst, 0.0, 1e-6);
    sm_grid_destroy(g);
    sm_grid_destroy(s);
}

typedef struct fixture {
    sm_mesh *m;
    sm_grid *g;
} fixture;

static fixture load(const char *name, int res)
{
    char path[512];
    fixture x = {0};
    sm_sdf_opts o;
    sm_report r;
    sm_report_init(&r);
    snprintf(path, sizeof path, "%s/%s", sm_test_data_dir(), name);
    REQUIRE(sm_read_mesh_file(path, NULL, &x.m, &r) == SM_OK);
    sm_sdf_opts_default(&o);
    o.resolution = res;
    REQUIRE(sm_sdf_build(x.m, &o, NULL, &x.g, &r) == SM_OK);
    return x;
}

static void unload(fixture *x)
{
    sm_mesh_destroy(x->m);
    sm_grid_destroy(x->g);
}

static sm_extrusion *run(const fixture *x, int junction, sm_method_stats *st, int traces)
{
    sm_force_opts o;
    sm_extrusion *e = NULL;
    sm_report r;
    sm_report_init(&r);
    sm_force_opts_default(&o);
    o.stop_at_junction = junction;
    o.max_length = 5.0;
    o.keep_traces = traces;
    REQUIRE(sm_extrude_force(x->m, x->g, &o, NULL, &e, st, &r) == SM_OK);
    return e;
}

static void end_point(const sm_mesh *m, const sm_extrusion *e, size_t i, double q[3])
{
    for (int k = 0; k < 3; k++)
        q[k] = m->v[3 * i + (size_t)k] + e->len[i] * e->dir[3 * i + (size_t)k];
}

/* Box [-1,1] x [-0.7,0.7] x [-0.5,0.5] (depth 0.5 at most): every end point is inside with
 * phi below its start, no deeper than the box allows, and the traces merge. */
static void test_box_ends_inside(void)
{
    fixture x = load("box.obj", 64);
    sm_method_stats st;
    sm_extrusion *e = run(&x, 1, &st, 0);
    size_t deep = 0, zero = 0;
    double worst = -1.0;
    for (size_t i = 0; i < x.m->nv; i++) {
        double q[3], ph;
        end_point(x.m, e, i, q);
        ph = sm_grid_value(x.g, q);
        worst = fmax(worst, ph);
        deep += ph < -0.25;
        zero += e->len[i] <= 0.0;
        CHECK(ph > -0.5 - 0.5 * x.g->h);
    }
    CHECK(worst < 0.0);
    CHECK_EQ(zero, 0);          /* the corners too (sdf leaves them at length 0) */
    CHECK(deep > x.m->nv / 4);
    CHECK(st.merged > x.m->nv / 2);
    CHECK(st.junctions > 0 && st.junctions <= st.merged);
    CHECK_EQ(st.reversed + st.stalled <= x.m->nv, 1);
    sm_extrusion_destroy(e);
    unload(&x);
}

/* Without the junction stop every trace runs on to its end: deeper on average. */
static void test_trace_end_is_deeper(void)
{
    fixture x = load("box.obj", 64);
    sm_extrusion *a = run(&x, 1, NULL, 0), *b = run(&x, 0, NULL, 0);
    double la = 0, lb = 0;
    for (size_t i = 0; i < x.m->nv; i++) {
        la += a->len[i];
        lb += b->len[i];
    }
    CHECK(lb > 1.05 * la);
    sm_extrusion_destroy(a);
    sm_extrusion_destroy(b);
    unload(&x);
}

/* Sphere of radius 1: traces are radial and meet only where they have come together,
 * i.e. close to the centre; their trace ends are the centre itself. */
static void test_sphere_traces_meet_at_centre(void)
{
    fixture x = load("sphere.obj", 64);
    sm_method_stats st;
    sm_extrusion *a = run(&x, 1, &st, 1), *b = run(&x, 0, NULL, 0);
    double worst_a = 0, worst_b = 0;
    for (size_t i = 0; i < x.m->nv; i++) {
        double q[3];
        end_point(x.m, a, i, q);
        worst_a = fmax(worst_a, sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]));
        end_point(x.m, b, i, q);
        worst_b = fmax(worst_b, sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]));
    }
    CHECK(worst_a < 0.35);
    CHECK(worst_b < 3.0 * x.g->h);
    CHECK_EQ(st.merged, x.m->nv);
    /* traces kept: one polyline per vertex from the vertex to the end point */
    REQUIRE(a->traces);
    CHECK_EQ(a->traces->nv, x.m->nv);
    for (size_t i = 0; i < x.m->nv; i += 97) {
        const float *p0 = a->traces->pts + 3 * a->traces->off[i];
        const float *p1 = a->traces->pts + 3 * (a->traces->off[i + 1] - 1);
        double q[3];
        REQUIRE(a->traces->off[i + 1] - a->traces->off[i] >= 2);
        end_point(x.m, a, i, q);
        CHECK_NEAR(p0[0], x.m->v[3 * i], 1e-6);
        CHECK_NEAR(p1[0], q[0], 1e-5);
        CHECK_NEAR(p1[2], q[2], 1e-5);
    }
    sm_extrusion_destroy(a);
    sm_extrusion_destroy(b);
    unload(&x);
}

/* A part placed far from the origin (CAD and survey coordinates: here 1e6 + the box) is
 * extruded as at the origin: the traces keep their points relative to the grid, not in
 * absolute floats (24 bits: 0.06 at 1e6, where the box's cells are 0.03). The end points
 * agree to a hundredth of a cell. */
static void test_far_from_origin(void)
{
    fixture x = load("box.obj", 64), y = load("box.obj", 64);
    sm_sdf_opts o;
    sm_report r;
    sm_extrusion *a, *b;
    double worst = 0;
    size_t moved = 0;
    sm_report_init(&r);
    for (size_t i = 0; i < 3 * y.m->nv; i++)
        y.m->v[i] += 1e6;
    sm_grid_destroy(y.g);
    y.g = NULL;
    sm_sdf_opts_default(&o);
    o.resolution = 64;
    REQUIRE(sm_sdf_build(y.m, &o, NULL, &y.g, &r) == SM_OK);
    a = run(&x, 1, NULL, 0);
    b = run(&y, 1, NULL, 0);
    for (size_t i = 0; i < x.m->nv; i++) {
        double p[3], q[3], d = 0;
        end_point(x.m, a, i, p);
        end_point(y.m, b, i, q);
        for (int k = 0; k < 3; k++)
            d = fmax(d, fabs((q[k] - 1e6) - p[k]));
        worst = fmax(worst, d);
        moved += a->len[i] > 0;
    }
    CHECK(moved > x.m->nv / 2);
    CHECK(worst < 0.01 * x.g->h);
    if (!(worst < 0.01 * x.g->h))
        fprintf(stderr, "  worst end point difference %.3g (cell %.3g)\n", worst, x.g->h);
    sm_extrusion_destroy(a);
    sm_extrusion_destroy(b);
    unload(&x);
    unload(&y);
}

static void test_cancel(void)
{
    fixture x = load("box.obj", 32);
    atomic_int flag = 1;
    sm_progress p = {NULL, NULL, &flag};
    sm_force_opts o;
    sm_extrusion *e = (sm_extrusion *)1;
    sm_report r;
    sm_report_init(&r);
    sm_force_opts_default(&o);
    o.max_length = 5.0;
    CHECK_EQ(sm_extrude_force(x.m, x.g, &o, &p, &e, NULL, &r), SM_ECANCELED);
    CHECK(e == NULL);
    unload(&x);
}

/* Every allocation failure is a clean SM_ENOMEM (the sanitize build checks for leaks). */
static void test_alloc_failures(void)
{
    fixture x = load("box.obj", 24);
    sm_force_opts o;
    size_t fails = 0;
    sm_force_opts_default(&o);
    o.max_length = 5.0;
    o.threads = 1;
    o.smooth = 2;
    o.keep_traces = 1;
    for (unsigned long n = 1; n < 4000; n += n < 40 ? 1 : 97) {
        sm_extrusion *e = NULL;
        sm_report r;
        sm_status s;
        sm_report_init(&r);
        sm_alloc_fail_after(n);
        s = sm_extrude_force(x.m, x.g, &o, NULL, &e, NULL, &r);
        sm_alloc_fail_after(0);
        if (s == SM_OK) {
            sm_extrusion_destroy(e);
            break;
        }
        CHECK_EQ(s, SM_ENOMEM);
        CHECK(e == NULL);
        fails++;
    }
    CHECK(fails > 10);
    unload(&x);
}

TEST_MAIN("force", T(test_smooth_sphere_speed), T(test_far_from_origin), T(test_smooth_slab_fixed), T(test_box_ends_inside),
          T(test_trace_end_is_deeper), T(test_sphere_traces_meet_at_centre), T(test_cancel),
          T(test_alloc_failures))
