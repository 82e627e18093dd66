/* shellmesh: tests of the potential field method (core/potential.c, report 5.1, 5.2): the
 * icosphere, the ray-estimated gradient on a sphere, traces that end at the box's centre,
 * the adaptive step against the fixed one, escapes caught on a thin slab, the report's
 * post-processing, open input (a bunny with holes) with no trace ending outside, and thread
 * independence. */
#include "check.h"
#include "core/alloc.h"
#include "core/extrude.h"
#include "core/pipeline.h"
#include "core/potential.h"
#include "proto/read.h"

static sm_mesh *load(const char *name)
{
    char path[512];
    sm_mesh *m = NULL;
    snprintf(path, sizeof path, "%s/%s", sm_test_data_dir(), name);
    REQUIRE(sm_read_mesh_file(path, NULL, &m, NULL) == SM_OK);
    return m;
}

static double dot(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

/* Generalized winding number of q with respect to m (brute force over the triangles). */
static double winding(const sm_mesh *m, const double q[3])
{
    double w = 0;
    for (size_t t = 0; t < m->nt; t++) {
        double a[3], b[3], c[3], la, lb, lc, det, den;
        for (int k = 0; k < 3; k++) {
            a[k] = m->v[3 * (size_t)m->t[3 * t] + (size_t)k] - q[k];
            b[k] = m->v[3 * (size_t)m->t[3 * t + 1] + (size_t)k] - q[k];
            c[k] = m->v[3 * (size_t)m->t[3 * t + 2] + (size_t)k] - q[k];
        }
        la = sqrt(dot(a, a)), lb = sqrt(dot(b, b)), lc = sqrt(dot(c, c));
        det = a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) +
              a[2] * (b[0] * c[1] - b[1] * c[0]);
        den = la * lb * lc + dot(a, b) * lc + dot(a, c) * lb + dot(b, c) * la;
        w += 2.0 * atan2(det, den);
    }
    return w / (4.0 * M_PI);
}

static void test_icosphere(void)
{
    static const size_t want[] = {12, 42, 162, 642, 2562};
    for (int k = 0; k <= 4; k++) {
        size_t n = 0;
        double *d = NULL, sum[3] = {0, 0, 0}, closest = 1e300;
        REQUIRE(sm_icosphere(k, &n, &d) == SM_OK);
        CHECK_EQ(n, want[k]);
        for (size_t i = 0; i < n; i++) {
            CHECK_NEAR(dot(d + 3 * i, d + 3 * i), 1.0, 1e-12);
            for (int a = 0; a < 3; a++)
                sum[a] += d[3 * i + (size_t)a];
        }
        /* evenly spread: symmetric, and no two directions closer than ~0.8 of the edge */
        for (int a = 0; a < 3; a++)
            CHECK_NEAR(sum[a], 0.0, 1e-9);
        if (k <= 3)
            for (size_t i = 0; i < n; i++)
                for (size_t j = i + 1; j < n; j++)
                    closest = fmin(closest, acos(fmin(1.0, dot(d + 3 * i, d + 3 * j))));
        if (k == 3)
            CHECK(closest > 0.8 * (1.1071487 / 8.0));   /* icosahedron edge angle / 2^k */
        sm_free(d);
    }
    {
        size_t n;
        double *d;
        CHECK_EQ(sm_icosphere(-1, &n, &d), SM_EINVAL);
        CHECK_EQ(sm_icosphere(7, &n, &d), SM_EINVAL);
    }
}

static void test_gradient_points_to_centre(void)
{
    sm_mesh *m = load("sphere.obj");
    sm_potential *P = NULL;
    double lo[3], hi[3], c[3];
    sm_mesh_bbox(m, lo, hi);
    for (int a = 0; a < 3; a++)
        c[a] = 0.5 * (lo[a] + hi[a]);
    REQUIRE(sm_potential_create(m, 3, 1, 0, &P, NULL) == SM_OK);
    CHECK_EQ(sm_potential_directions(P), 642);
    for (int i = 0; i < 50; i++) {
        /* points on a spiral at radius 0.2 .. 0.8 of the unit sphere */
        double r = 0.2 + 0.6 * i / 49.0, th = 2.39996 * i, z = 1.0 - 2.0 * (i + 0.5) / 50.0;
        double s = sqrt(1 - z * z), q[3] = {c[0] + r * s * cos(th), c[1] + r * s * sin(th),
                                            c[2] + r * z};
        double to_c[3] = {c[0] - q[0], c[1] - q[1], c[2] - q[2]}, gl, cosang;
        sm_potential_probe pr;
        sm_potential_probe_at(P, q, &pr);
        gl = sqrt(dot(pr.g, pr.g));
        cosang = -dot(pr.g, to_c) / (gl * sqrt(dot(to_c, to_c)));
        CHECK(cosang > 0.99);                  /* -grad E points to the centre */
        CHECK_EQ(pr.misses, 0);
        CHECK_EQ(pr.exits, 642);               /* every first hit leaves the sphere */
        CHECK(pr.rmin > 0.95 * (1 - r) && pr.rmin < 1.05 * (1 - r));
    }
    sm_potential_destroy(P);
    sm_mesh_destroy(m);
}

static sm_potential_opts opts(double step)
{
    sm_potential_opts o;
    sm_potential_opts_default(&o);
    o.step = step;
    o.max_length = 10;
    o.keep_traces = 1;
    return o;
}

/* Mean and largest distance of the trace ends from c. */
static void ends_from(const sm_extrusion *e, const double c[3], double *mean, double *max)
{
    double s = 0, mx = 0;
    for (size_t i = 0; i < e->traces->nv; i++) {
        size_t k = e->traces->off[i + 1] - 1;
        double d = 0;
        for (int a = 0; a < 3; a++)
            d += (e->traces->pts[3 * k + (size_t)a] - c[a]) * (e->traces->pts[3 * k + (size_t)a] - c[a]);
        s += sqrt(d);
        mx = fmax(mx, sqrt(d));
    }
    *mean = s / (double)e->traces->nv;
    *max = mx;
}

static void test_box_traces_end_at_centre(void)
{
    sm_mesh *m = load("box.obj");   /* 2 x 1.4 x 1, centred on the origin */
    const double c[3] = {0, 0, 0};
    sm_potential_opts o = opts(0.01);
    sm_method_stats st;
    sm_extrusion *e = NULL;
    double mean, mx;
    memset(&st, 0, sizeof st);
    o.junction_tol = 0;   /* every trace to its end */
    REQUIRE(sm_extrude_potential(m, &o, NULL, &e, &st, NULL) == SM_OK);
    ends_from(e, c, &mean, &mx);
    printf("  box: trace ends %.4f from the centre on average, %.4f at most; %zu reversals, "
           "%.1f evaluations per vertex\n", mean, mx, st.reversals,
           (double)st.evaluations / (double)m->nv);
    CHECK(mx < 0.05);
    CHECK(st.reversals > m->nv / 2);
    CHECK_EQ(st.escapes, 0);
    CHECK_EQ(st.outside, 0);
    CHECK_EQ(st.missed_rays, 0);
    for (size_t i = 0; i < m->nv; i++) {
        CHECK(e->len[i] > 0);
        CHECK(e->len[i] < 1.33);   /* the corners are 1.32 from the centre */
    }
    sm_extrusion_destroy(e);
    sm_mesh_destroy(m);
}

static void test_adaptive_fewer_evaluations(void)
{
    sm_mesh *m = load("box.obj");
    const double c[3] = {0, 0, 0};
    sm_potential_opts of = opts(0.01), oa = opts(0.04);
    sm_method_stats sf, sa;
    sm_extrusion *ef = NULL, *ea = NULL;
    double mf, xf, ma, xa, diff = 0;
    memset(&sf, 0, sizeof sf);
    memset(&sa, 0, sizeof sa);
    of.adaptive = 0;
    of.junction_tol = oa.junction_tol = 0;
    oa.min_step = 0.01;   /* the fixed step: the same end-point resolution */
    REQUIRE(sm_extrude_potential(m, &of, NULL, &ef, &sf, NULL) == SM_OK);
    REQUIRE(sm_extrude_potential(m, &oa, NULL, &ea, &sa, NULL) == SM_OK);
    ends_from(ef, c, &mf, &xf);
    ends_from(ea, c, &ma, &xa);
    for (size_t i = 0; i < m->nv; i++) {
        size_t k = ef->traces->off[i + 1] - 1, l = ea->traces->off[i + 1] - 1;
        double d = 0;
        for (int a = 0; a < 3; a++)
            d += (ef->traces->pts[3 * k + (size_t)a] - ea->traces->pts[3 * l + (size_t)a]) *
                 (ef->traces->pts[3 * k + (size_t)a] - ea->traces->pts[3 * l + (size_t)a]);
        diff = fmax(diff, sqrt(d));
    }
    printf("  fixed: %.1f evaluations per vertex, ends %.4f from the centre; adaptive: %.1f, "
           "%.4f; ends differ by %.4f at most\n", (double)sf.evaluations / (double)m->nv, mf,
           (double)sa.evaluations / (double)m->nv, ma, diff);
    CHECK(sa.evaluations * 3 < sf.evaluations);
    CHECK(diff < 0.05);
    CHECK(xa < 0.05 && xf < 0.05);
    sm_extrusion_destroy(ef);
    sm_extrusion_destroy(ea);
    sm_mesh_destroy(m);
}

static void test_escape_caught_on_a_slab(void)
{
    sm_mesh *m = load("box.obj");
    sm_potential_opts o = opts(0.08);   /* steps longer than the slab is thick */
    sm_method_stats st;
    sm_extrusion *e = NULL;
    size_t outside = 0;
    memset(&st, 0, sizeof st);
    for (size_t i = 0; i < m->nv; i++)
        m->v[3 * i + 2] *= 0.05;   /* 2 x 1.4 x 0.05 */
    o.adaptive = 0;
    o.junction_tol = 0;
    REQUIRE(sm_extrude_potential(m, &o, NULL, &e, &st, NULL) == SM_OK);
    for (size_t k = 0; k < e->traces->off[m->nv]; k++) {
        const float *p = e->traces->pts + 3 * k;
        outside += fabsf(p[2]) > 0.025f || fabsf(p[0]) > 1.0f || fabsf(p[1]) > 0.7f;
    }
    printf("  slab: %zu escapes caught, %zu trace points outside\n", st.escapes, outside);
    CHECK(st.escapes > 0);
    CHECK_EQ(outside, 0);
    sm_extrusion_destroy(e);
    sm_mesh_destroy(m);
}

static void test_postprocess_shortens_crossings(void)
{
    sm_mesh *m = load("sphere.obj");
    sm_extrusion *e = NULL;
    double nrm[3 * 642];
    size_t shortened = 0, crossing = 0;
    REQUIRE(m->nv == 642);
    REQUIRE(sm_extrusion_create(m->nv, &e) == SM_OK);
    sm_mesh_vertex_normals(m, nrm);
    for (size_t i = 0; i < m->nv; i++) {
        for (int a = 0; a < 3; a++)
            e->dir[3 * i + (size_t)a] = -nrm[3 * i + (size_t)a];
        e->len[i] = 1.5;   /* through the centre: every segment crosses the others' faces */
    }
    REQUIRE(sm_potential_postprocess(m, e, 1e-3, 8, 0, &shortened, NULL) == SM_OK);
    printf("  sphere: %zu of %zu segments shortened\n", shortened, m->nv);
    CHECK(shortened > m->nv / 2);
    for (size_t i = 0; i < m->nv; i++) {
        CHECK(e->len[i] < 1.5);
        crossing += e->len[i] > 1.0;   /* beyond the centre */
    }
    CHECK_EQ(crossing, 0);
    sm_extrusion_destroy(e);
    sm_mesh_destroy(m);
}

static void test_open_mesh_accepted(void)
{
    sm_mesh *m = load("bunny_holes.obj");
    sm_params p;
    sm_report r;
    sm_result *res = NULL;
    size_t outside = 0, warned = 0;
    sm_params_default(&p);
    p.method = SM_METHOD_POTENTIAL;
    p.keep_traces = 1;
    p.resolution = 64;
    p.diag_samples = 64;
    /* the other methods refuse holes unless allow_open; potential accepts them (warning) */
    p.method = SM_METHOD_SDF;
    sm_report_init(&r);
    CHECK_EQ(sm_pipeline_run(m, &p, NULL, &res, &r), SM_EOPEN);
    CHECK(res == NULL);
    p.method = SM_METHOD_POTENTIAL;
    sm_report_init(&r);
    REQUIRE(sm_pipeline_run(m, &p, NULL, &res, &r) == SM_OK);
    for (size_t i = 0; i < r.nwarnings; i++)
        warned += strcmp(r.warnings[i].code, "open_input") == 0;
    CHECK_EQ(warned, 1);
    CHECK(res->diag.boundary_edges > 0);
    CHECK(res->diag.method.missed_rays > 0);
    CHECK_EQ(res->diag.inverted_tets, 0);
    CHECK_EQ(res->diag.boundary_faces_missing, 0);
    CHECK(res->diag.fill > 0.6 && res->diag.fill <= 1.0);
    CHECK(res->diag.overlap == 0.0);
    /* no trace ends outside: the generalized winding number of every end is >= 0.5 */
    for (size_t i = 0; i < res->traces->nv; i++) {
        size_t k = res->traces->off[i + 1] - 1;
        double q[3];
        if (res->traces->off[i + 1] - res->traces->off[i] < 2)
            continue;
        for (int a = 0; a < 3; a++)
            q[a] = res->traces->pts[3 * k + (size_t)a];
        outside += winding(res->surface, q) < 0.5;
    }
    printf("  bunny with holes: fill %.3f, %zu boundary edges, %zu missed rays, %zu steps "
           "refused outside, %zu trace ends outside\n", res->diag.fill,
           res->diag.boundary_edges, res->diag.method.missed_rays, res->diag.method.outside,
           outside);
    CHECK_EQ(outside, 0);
    sm_result_destroy(res);
    sm_mesh_destroy(m);
}

/* every trace end mode gives the same extrusion on 1 and 2 threads, twice on 2 (junctions
 * found in the same round by several traces, or by a trace and the one it runs into, at the
 * same position: the first junction was the one whose thread came last) */
static void test_threads_deterministic(void)
{
    sm_mesh *m = load("pointy.obj");
    for (int mode = 0; mode < 3; mode++) {
        sm_potential_opts o = opts(0.02);
        sm_extrusion *e[3] = {NULL, NULL, NULL};
        size_t differ = 0;
        o.junction_tol = 0.02;
        o.critical = mode;
        for (int k = 0; k < 3; k++) {
            o.threads = k ? 2 : 1;
            REQUIRE(sm_extrude_potential(m, &o, NULL, &e[k], NULL, NULL) == SM_OK);
        }
        for (int k = 1; k < 3; k++)
            for (size_t i = 0; i < m->nv; i++)
                differ += e[0]->len[i] != e[k]->len[i] ||
                          memcmp(e[0]->dir + 3 * i, e[k]->dir + 3 * i, 3 * sizeof(double)) != 0;
        if (differ)
            printf("  trace end mode %d: %zu vertices differ between runs\n", mode, differ);
        CHECK_EQ(differ, 0);
        for (int k = 0; k < 3; k++)
            sm_extrusion_destroy(e[k]);
    }
    sm_mesh_destroy(m);
}

static void test_bad_options(void)
{
    sm_mesh *m = load("box.obj");
    sm_potential_opts o = opts(0.0);
    sm_extrusion *e = NULL;
    sm_report r;
    sm_potential *P = NULL;
    sm_report_init(&r);
    CHECK_EQ(sm_extrude_potential(m, &o, NULL, &e, NULL, &r), SM_EINVAL);
    CHECK(e == NULL);
    CHECK_EQ(sm_potential_create(m, 6, 1, 0, &P, &r), SM_EINVAL);
    CHECK_EQ(sm_potential_create(m, 3, 0, 0, &P, &r), SM_EINVAL);
    CHECK(P == NULL);
    sm_mesh_destroy(m);
}

static void test_out_of_memory(void)
{
    sm_mesh *m = load("box.obj");
    sm_potential_opts o = opts(0.05);
    int ok = 0;
    for (int n = 0; n < 200 && !ok; n++) {
        sm_extrusion *e = NULL;
        sm_status st;
        sm_alloc_fail_after(n);
        st = sm_extrude_potential(m, &o, NULL, &e, NULL, NULL);
        sm_alloc_fail_after(-1);
        CHECK(st == SM_OK || st == SM_ENOMEM);
        CHECK((st == SM_OK) == (e != NULL));
        ok = st == SM_OK;
        sm_extrusion_destroy(e);
    }
    CHECK(ok);
    sm_mesh_destroy(m);
}

/* A sphere's end points at 0.6 of the radius, toward the centre (a smooth inner surface);
 * `spike` >= 0: that vertex's end point is moved sideways by 3 mean edge lengths. */
static sm_extrusion *sphere_ends(const sm_mesh *m, long spike, double *edge)
{
    sm_extrusion *e = NULL;
    double c[3] = {0, 0, 0}, el = 0;
    REQUIRE(sm_extrusion_create(m->nv, &e) == SM_OK);
    for (size_t v = 0; v < m->nv; v++)
        for (int k = 0; k < 3; k++)
            c[k] += m->v[3 * v + (size_t)k] / (double)m->nv;
    for (size_t t = 0; t < m->nt; t++)
        for (int k = 0; k < 3; k++) {
            const double *a = m->v + 3 * (size_t)m->t[3 * t + (size_t)k];
            const double *b = m->v + 3 * (size_t)m->t[3 * t + (size_t)(k + 1) % 3];
            el += sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                       (a[2] - b[2]) * (a[2] - b[2])) / (3.0 * (double)m->nt);
        }
    for (size_t v = 0; v < m->nv; v++) {
        double d[3], l;
        for (int k = 0; k < 3; k++)
            d[k] = c[k] - m->v[3 * v + (size_t)k];
        l = sqrt(dot(d, d));
        e->len[v] = 0.6 * l;
        for (int k = 0; k < 3; k++)
            e->dir[3 * v + (size_t)k] = d[k] / l;
    }
    if (spike >= 0) {
        size_t v = (size_t)spike;
        double end[3], side[3], l;
        /* a tangent: the direction crossed with an axis it is not parallel to */
        const double *d = e->dir + 3 * v;
        double ax[3] = {fabs(d[0]) < 0.9 ? 1 : 0, fabs(d[0]) < 0.9 ? 0 : 1, 0};
        side[0] = d[1] * ax[2] - d[2] * ax[1];
        side[1] = d[2] * ax[0] - d[0] * ax[2];
        side[2] = d[0] * ax[1] - d[1] * ax[0];
        l = sqrt(dot(side, side));
        for (int k = 0; k < 3; k++)
            end[k] = m->v[3 * v + (size_t)k] + e->len[v] * d[k] + 3 * el * side[k] / l;
        for (int k = 0; k < 3; k++)
            end[k] -= m->v[3 * v + (size_t)k];
        l = sqrt(dot(end, end));
        e->len[v] = l;
        for (int k = 0; k < 3; k++)
            e->dir[3 * v + (size_t)k] = end[k] / l;
    }
    *edge = el;
    return e;
}

/* Rough end points: a smooth inner surface is not touched (bit for bit); a spike is pulled
 * in among its neighbours' end points, no length grows, only vertices near it move. */
static void test_smooth_rough_ends(void)
{
    sm_mesh *m = load("sphere.obj");
    double el = 0;
    size_t moved = 99;
    sm_extrusion *e = sphere_ends(m, -1, &el), *e0 = sphere_ends(m, -1, &el);
    REQUIRE(sm_extrusion_smooth_rough(m, e, 10, 0.5, &moved) == SM_OK);
    CHECK_EQ(moved, 0);
    CHECK(memcmp(e->len, e0->len, m->nv * sizeof(double)) == 0);
    CHECK(memcmp(e->dir, e0->dir, 3 * m->nv * sizeof(double)) == 0);
    sm_extrusion_destroy(e);
    sm_extrusion_destroy(e0);

    e = sphere_ends(m, 7, &el);
    e0 = sphere_ends(m, 7, &el);
    REQUIRE(sm_extrusion_smooth_rough(m, e, 10, 0.5, &moved) == SM_OK);
    CHECK(moved >= 1 && moved < 20);
    {
        double mean[3] = {0, 0, 0}, end[3], d[3];
        size_t nn = 0, far_moved = 0;
        for (size_t t = 0; t < m->nt; t++)
            for (int k = 0; k < 3; k++)
                if (m->t[3 * t + (size_t)k] == 7) {
                    uint32_t u = m->t[3 * t + (size_t)(k + 1) % 3];
                    for (int a = 0; a < 3; a++)
                        mean[a] += m->v[3 * (size_t)u + (size_t)a] + e->len[u] * e->dir[3 * (size_t)u + (size_t)a];
                    nn++;
                }
        REQUIRE(nn > 0);
        for (int a = 0; a < 3; a++) {
            end[a] = m->v[21 + (size_t)a] + e->len[7] * e->dir[21 + (size_t)a];
            d[a] = end[a] - mean[a] / (double)nn;
        }
        /* 3 edge lengths off before; within the threshold's reach (about 1) after */
        CHECK(sqrt(dot(d, d)) < 1.2 * el);
        for (size_t v = 0; v < m->nv; v++) {
            CHECK(e->len[v] <= e0->len[v]);
            CHECK_NEAR(dot(e->dir + 3 * v, e->dir + 3 * v), 1.0, 1e-12);
            if (e->len[v] != e0->len[v] || memcmp(e->dir + 3 * v, e0->dir + 3 * v, 3 * sizeof(double))) {
                double x[3];
                for (int a = 0; a < 3; a++)
                    x[a] = m->v[3 * v + (size_t)a] - m->v[21 + (size_t)a];
                far_moved += sqrt(dot(x, x)) > 4 * el;
            }
        }
        CHECK_EQ(far_moved, 0);
    }
    /* out of memory: ENOMEM and nothing changed */
    {
        int failed = 0;
        for (unsigned long n = 0; n < 4; n++) {
            sm_extrusion *f = sphere_ends(m, 7, &el);
            sm_status st;
            sm_alloc_fail_after(n);
            st = sm_extrusion_smooth_rough(m, f, 10, 0.5, &moved);
            sm_alloc_fail_after(-1);
            if (st == SM_ENOMEM) {
                failed++;
                CHECK(memcmp(f->len, e0->len, m->nv * sizeof(double)) == 0);
                CHECK(memcmp(f->dir, e0->dir, 3 * m->nv * sizeof(double)) == 0);
            } else
                CHECK_EQ(st, SM_OK);
            sm_extrusion_destroy(f);
        }
        CHECK(failed >= 1);
    }
    sm_extrusion_destroy(e);
    sm_extrusion_destroy(e0);
    sm_mesh_destroy(m);
}

/* On the bunny the potential's end points are rough: the smoothing (default) keeps more
 * of the depth after the repair than no smoothing (measured 91.0 -> 95.1 % at N = 128). */
static void test_end_smooth_fills_more(void)
{
    sm_mesh *m = load("bunny.obj");
    double fill[2];
    size_t smoothed[2];
    for (int i = 0; i < 2; i++) {
        sm_params p;
        sm_report r;
        sm_result *res = NULL;
        sm_params_default(&p);
        p.method = SM_METHOD_POTENTIAL;
        p.end_smooth = i ? 10 : 0;
        sm_report_init(&r);
        REQUIRE(sm_pipeline_run(m, &p, NULL, &res, &r) == SM_OK);
        CHECK_EQ(res->diag.inverted_tets, 0);
        CHECK_EQ(res->diag.boundary_faces_missing, 0);
        fill[i] = res->diag.fill;
        smoothed[i] = res->diag.method.end_smoothed;
        sm_result_destroy(res);
    }
    printf("  bunny, potential: fill %.3f without end smoothing, %.3f with (%zu end points moved)\n",
           fill[0], fill[1], smoothed[1]);
    CHECK_EQ(smoothed[0], 0);
    CHECK(smoothed[1] > 0);
    CHECK(fill[1] > fill[0] + 0.02);
    sm_mesh_destroy(m);
}

/* trace_end auto: the critical end where a basin is a star (the box: every vertex, the same
 * shell as critical), the first junction elsewhere (the bunny: its folded parts gather
 * vertices from faces that look away from the shared point; critical leaves the repair
 * 182,449 crossing face pairs, auto 4-5 thousand, and far fewer slivers) */
static void test_trace_end_auto(void)
{
    const char *names[2] = {"box.obj", "bunny.obj"};
    for (int k = 0; k < 2; k++) {
        sm_mesh *m = load(names[k]);
        sm_result *res[2][2] = {{NULL, NULL}, {NULL, NULL}}; /* [auto][repair] */
        for (int a = 0; a < 2; a++)
            for (int rep = 0; rep < 2; rep++) {
                sm_params p;
                sm_report r;
                sm_params_default(&p);
                p.method = SM_METHOD_POTENTIAL;
                p.critical = a ? 2 : 1;
                p.fix_overlaps = rep;
                p.allow_invalid = !rep;
                p.diag_samples = 64;
                sm_report_init(&r);
                REQUIRE(sm_pipeline_run(m, &p, NULL, &res[a][rep], &r) == SM_OK);
                if (rep) {
                    CHECK_EQ(res[a][rep]->diag.valid, 1);
                    CHECK_EQ(res[a][rep]->diag.inverted_tets, 0);
                    CHECK_EQ(res[a][rep]->diag.boundary_faces_missing, 0);
                }
            }
        printf("  %s: critical vertices %zu of %zu; raw crossings %zu critical, %zu auto; "
               "below 1 degree %.2f %% / %.2f %%, fill %.3f / %.3f\n", names[k],
               res[1][1]->diag.method.critical_vertices, m->nv,
               res[0][0]->diag.crossings_initial, res[1][0]->diag.crossings_initial,
               100 * res[0][1]->diag.below_1_deg, 100 * res[1][1]->diag.below_1_deg,
               res[0][1]->diag.fill, res[1][1]->diag.fill);
        CHECK_EQ(res[0][1]->diag.method.critical_vertices, 0); /* counted by auto only */
        if (k == 0) {
            CHECK_EQ(res[1][1]->diag.method.critical_vertices, m->nv);
            CHECK_EQ(res[1][0]->diag.crossings_initial, 0);
            CHECK_EQ(res[1][1]->tets->ntet, res[0][1]->tets->ntet);
            CHECK_EQ(memcmp(res[1][1]->tets->p, res[0][1]->tets->p,
                            3 * sizeof(double) * res[0][1]->tets->np), 0);
            CHECK(res[1][1]->diag.fill > 0.999);
        } else {
            CHECK(res[1][1]->diag.method.critical_vertices < m->nv / 2);
            CHECK(5 * res[1][0]->diag.crossings_initial < res[0][0]->diag.crossings_initial);
            CHECK(4 * res[1][1]->diag.below_1_deg < res[0][1]->diag.below_1_deg);
            CHECK(res[1][1]->diag.fill > res[0][1]->diag.fill - 0.005);
        }
        for (int a = 0; a < 2; a++)
            for (int rep = 0; rep < 2; rep++)
                sm_result_destroy(res[a][rep]);
        sm_mesh_destroy(m);
    }
}

TEST_MAIN("potential", T(test_icosphere), T(test_gradient_points_to_centre),
          T(test_box_traces_end_at_centre), T(test_adaptive_fewer_evaluations),
          T(test_escape_caught_on_a_slab), T(test_postprocess_shortens_crossings),
          T(test_open_mesh_accepted), T(test_threads_deterministic), T(test_bad_options),
          T(test_out_of_memory), T(test_smooth_rough_ends), T(test_end_smooth_fills_more),
          T(test_trace_end_auto))
