/* shellmesh: tests of AOF line-stepping (core/extrude_aof.c): end points on the medial
 * surface of the box, cylinder and sphere, the three medial modes, the slip-off correction on
 * a synthetic curved sheet (linear and binary search, eq. 14-19), traces. */
#include "check.h"
#include "core/alloc.h"
#include "core/aof_internal.h"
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
    sm_report r;
    sm_report_init(&r);
    snprintf(path, sizeof path, "%s/%s", sm_test_data_dir(), name);
    REQUIRE(sm_read_mesh_file(path, NULL, &x.m, &r) == SM_OK);
    sm_sdf_opts_default(&o);
    o.resolution = res;
    REQUIRE(sm_sdf_build(x.m, &o, NULL, &x.g, &r) == SM_OK);
    REQUIRE(sm_aof_build(x.g, 0, NULL, &x.f, &r) == SM_OK);
    return x;
}

static void unload(fixture *x)
{
    sm_mesh_destroy(x->m);
    sm_grid_destroy(x->g);
    sm_grid_destroy(x->f);
}

static sm_extrusion *run(const fixture *x, sm_medial_mode mode, double gap_cells,
                         sm_method_stats *st)
{
    sm_aof_opts o;
    sm_extrusion *e = NULL;
    sm_report r;
    sm_report_init(&r);
    sm_aof_opts_default(&o);
    o.medial = mode;
    o.step = 0.5 * x->g->h;
    o.gap = gap_cells * x->g->h;
    o.max_length = 5.0;
    o.unfold = 0;   /* the stepping itself; unfolding is tested on its own */
    REQUIRE(sm_extrude_aof(x->m, x->g, x->f, &o, NULL, &e, st, &r) == SM_OK);
    return e;
}

static size_t find_vertex(const sm_mesh *m, double x, double y, double z)
{
    for (size_t i = 0; i < m->nv; i++)
        if (fabs(m->v[3 * i] - x) < 1e-9 && fabs(m->v[3 * i + 1] - y) < 1e-9 &&
            fabs(m->v[3 * i + 2] - z) < 1e-9)
            return i;
    REQUIRE(!"vertex not found");
    return 0;
}

/* Box [-1,1] x [-0.7,0.7] x [-0.5,0.5]: a face vertex's end point is where its normal meets
 * the medial surface: depth min(0.5, distance to the nearest other face). */
static void test_box_face_vertices_reach_medial_surface(void)
{
    fixture x = load("box.obj", 64);
    sm_method_stats st;
    sm_extrusion *e = run(&x, SM_MEDIAL_FILL, 0.0, &st);
    const double H[3] = {1.0, 0.7, 0.5}, h = x.g->h;
    size_t faces = 0, edges = 0, bad = 0;
    double worst = 0;
    for (size_t i = 0; i < x.m->nv; i++) {
        const double *p = x.m->v + 3 * i;
        int on = 0, axis = 0;
        for (int a = 0; a < 3; a++)
            if (fabs(fabs(p[a]) - H[a]) < 1e-9) {
                on++;
                axis = a;
            }
        if (on >= 2) {
            edges++;
            continue;
        }
        double want = H[axis];
        for (int a = 0; a < 3; a++)
            if (a != axis)
                want = fmin(want, H[a] - fabs(p[a]));
        faces++;
        worst = fmax(worst, fabs(e->len[i] - want));
        bad += fabs(e->len[i] - want) > 0.6 * h;
    }
    printf("  box: %zu face vertices, worst |len - depth| %.4f (h %.4f); %zu edge/corner "
           "vertices, %zu medial\n", faces, worst, h, edges, st.medial);
    CHECK_EQ(bad, 0);
    CHECK_EQ(st.medial, edges);       /* exactly the convex edge and corner vertices */
    CHECK_EQ(st.hit_medial, faces);
    CHECK_NEAR(e->len[find_vertex(x.m, 0, 0, 0.5)], 0.5, 0.25 * h);
    sm_extrusion_destroy(e);
    unload(&x);
}

/* The medial modes on the box: IGNORE leaves the 92 edge and corner vertices at 0 (report
 * 3.2); FILL gives every one of them a length comparable to its neighbours'; TRACE sends a
 * corner along its seam. */
static void test_box_medial_modes(void)
{
    fixture x = load("box.obj", 64);
    sm_method_stats si, sf, stt;
    sm_extrusion *ei = run(&x, SM_MEDIAL_IGNORE, 0.1, &si);
    sm_extrusion *ef = run(&x, SM_MEDIAL_FILL, 0.1, &sf);
    sm_extrusion *et = run(&x, SM_MEDIAL_TRACE, 0.1, &stt);
    size_t corner = find_vertex(x.m, 1, 0.7, 0.5), zero_i = 0, zero_f = 0;
    for (size_t i = 0; i < x.m->nv; i++) {
        zero_i += ei->len[i] == 0.0;
        zero_f += ef->len[i] <= 0.0;
    }
    printf("  box: ignore %zu zero lengths; fill %zu zero, %zu filled, corner %.3f; trace "
           "corner %.3f\n", zero_i, zero_f, sf.filled, ef->len[corner], et->len[corner]);
    CHECK_EQ(si.ignored, si.medial);
    CHECK_EQ(zero_i, si.medial);
    CHECK_EQ(zero_f, 0);
    CHECK_EQ(sf.filled, sf.medial);
    CHECK(ef->len[corner] > 0.1 && ef->len[corner] < 0.35);
    /* the corner's seam runs along (-1,-1,-1) toward the junction (0.5, 0.2, 0) */
    CHECK(et->len[corner] > 0.5);
    CHECK(et->dir[3 * corner] < -0.4 && et->dir[3 * corner + 1] < -0.4 &&
          et->dir[3 * corner + 2] < -0.4);
    sm_extrusion_destroy(ei);
    sm_extrusion_destroy(ef);
    sm_extrusion_destroy(et);
    unload(&x);
}

/* Sphere: every vertex reaches the centre; cylinder: the side vertices reach the axis. */
static void test_sphere_and_cylinder(void)
{
    fixture s = load("sphere.obj", 64), c = load("cylinder.obj", 64);
    sm_method_stats ss, sc;
    sm_extrusion *es = run(&s, SM_MEDIAL_FILL, 0.0, &ss);
    sm_extrusion *ec = run(&c, SM_MEDIAL_FILL, 0.0, &sc);
    double worst = 0, worst_c = 0;
    size_t side = 0;
    for (size_t i = 0; i < s.m->nv; i++) {
        const double *p = s.m->v + 3 * i;
        double r = sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
        worst = fmax(worst, fabs(es->len[i] - r));
    }
    for (size_t i = 0; i < c.m->nv; i++) {
        const double *p = c.m->v + 3 * i;
        if (fabs(p[2]) > 0.3)
            continue;
        side++;
        worst_c = fmax(worst_c, fabs(ec->len[i] - 0.6));
    }
    printf("  sphere: medial %zu, worst |len - r| %.4f (h %.4f); cylinder: %zu side "
           "vertices, worst |len - 0.6| %.4f\n", ss.medial, worst, s.g->h, side, worst_c);
    CHECK_EQ(ss.medial, 0);
    CHECK(worst < 2.0 * s.g->h);
    CHECK(side > 0);
    CHECK(worst_c < 1.0 * c.g->h);
    sm_extrusion_destroy(es);
    sm_extrusion_destroy(ec);
    unload(&s);
    unload(&c);
}

/* Traces: one polyline per vertex, from the vertex to its end point. */
static void test_traces(void)
{
    fixture x = load("cylinder.obj", 48);
    sm_aof_opts o;
    sm_extrusion *e = NULL;
    size_t bad = 0;
    sm_aof_opts_default(&o);
    o.keep_traces = 1;
    o.max_length = 5.0;
    REQUIRE(sm_extrude_aof(x.m, x.g, x.f, &o, NULL, &e, NULL, NULL) == SM_OK);
    REQUIRE(e->traces != NULL);
    CHECK_EQ(e->traces->nv, x.m->nv);
    for (size_t i = 0; i < x.m->nv; i++) {
        const float *a = e->traces->pts + 3 * e->traces->off[i];
        const float *b = e->traces->pts + 3 * (e->traces->off[i + 1] - 1);
        if (e->traces->off[i + 1] - e->traces->off[i] < 2) {
            bad++;
            continue;
        }
        for (int k = 0; k < 3; k++) {
            double end = x.m->v[3 * i + (size_t)k] + e->len[i] * e->dir[3 * i + (size_t)k];
            if (fabs(a[k] - x.m->v[3 * i + (size_t)k]) > 1e-5 || fabs(b[k] - end) > 1e-5)
                bad++;
        }
    }
    CHECK_EQ(bad, 0);
    sm_extrusion_destroy(e);
    unload(&x);
}

/* Synthetic curved sheet in the plane z = 0 (report 3.1: the correction rides the edge of
 * the band F >= delta, turning a little at every slip-off): phi = y + 0.5 |x - c(y)| - 10 with
 * c(y) = 0.5 (1 - y)^2 (grad phi points away from the sheet x = c(y), as on both sides of a
 * medial sheet), F = 0.4 exp(-(x - c(y))^2 / (2 (1.5 h)^2)). A vertex at (0, 1, 0) starts on
 * the sheet heading straight down (-grad phi), so the bending sheet slips away from it. */
static double sheet_c(double y) { return 0.5 * (1.0 - y) * (1.0 - y); }

static sm_grid *synth(double h, int flux)
{
    sm_grid *g = sm_calloc_array(1, sizeof *g);
    REQUIRE(g);
    g->nx = 65;
    g->ny = 65;
    g->nz = 17;
    g->h = h;
    g->origin[0] = -0.5;
    g->origin[1] = -0.5;
    g->origin[2] = -8 * h;
    g->phi = sm_malloc_array((size_t)65 * 65 * 17, sizeof(float));
    REQUIRE(g->phi);
    for (int k = 0; k < 17; k++)
        for (int j = 0; j < 65; j++)
            for (int i = 0; i < 65; i++) {
                double x = g->origin[0] + i * h, y = g->origin[1] + j * h, dx = x - sheet_c(y);
                double s = 1.5 * h;
                g->phi[(size_t)i + 65 * ((size_t)j + 65 * (size_t)k)] =
                    (float)(flux ? 0.4 * exp(-dx * dx / (2 * s * s)) : y + 0.5 * fabs(dx) - 10.0);
            }
    return g;
}

static void trace_synth(sm_correction corr, sm__aof_trace *t, double *err)
{
    const double h = 1.0 / 32;
    sm_grid *g = synth(h, 0), *f = synth(h, 1);
    sm_mesh *m = NULL;
    sm_aof_opts o;
    sm__aof_ctx c;
    REQUIRE(sm_mesh_create(3, 1, &m) == SM_OK);
    /* one triangle in the plane y = 1, normal +y, vertex 0 at (0, 1, 0) */
    const double v[9] = {0, 1, 0, 0, 1, 1, 1, 1, 0};
    memcpy(m->v, v, sizeof v);
    m->t[0] = 0, m->t[1] = 1, m->t[2] = 2;
    sm_aof_opts_default(&o);
    o.medial = SM_MEDIAL_TRACE;
    o.correction = corr;
    o.max_length = 1.0;
    REQUIRE(sm__aof_ctx_init(&c, m, g, f, &o) == SM_OK);
    memset(t, 0, sizeof *t);
    sm__aof_trace_vertex(&c, 0, t);
    *err = fabs(t->end[0] - sheet_c(t->end[1]));
    sm__aof_ctx_free(&c);
    sm_free(t->pts);
    sm_mesh_destroy(m);
    sm_grid_destroy(g);
    sm_grid_destroy(f);
}

static void test_slip_off_correction(void)
{
    sm__aof_trace tn, tb, tl;
    double en, eb, el;
    trace_synth(SM_CORRECTION_NONE, &tn, &en);
    trace_synth(SM_CORRECTION_BINARY, &tb, &eb);
    trace_synth(SM_CORRECTION_LINEAR, &tl, &el);
    printf("  curved sheet: none stops at y %.3f (outcome %d); binary y %.3f, %zu corrections, "
           "off-sheet %.4f; linear y %.3f, %zu corrections, off-sheet %.4f\n", tn.end[1],
           tn.outcome, tb.end[1], tb.corrected, eb, tl.end[1], tl.corrected, el);
    CHECK(tn.medial && tb.medial && tl.medial);
    CHECK_EQ(tn.outcome, SM__AOF_SLIPPED);
    CHECK_EQ(tn.corrected, 0);
    /* without correction the trace leaves the band F >= delta (|x - c| < 2.5 h) early */
    CHECK(tn.end[1] > 0.5 && tn.end[1] < 0.7);
    CHECK(tb.corrected >= 3);
    CHECK(tl.corrected >= 3);
    /* the corrected traces follow the bend (slope 0.66 at y = 0.35) inside that band */
    CHECK(tb.end[1] < 0.35);
    CHECK(tl.end[1] < 0.35);
    CHECK(eb < 2.6 / 32);
    CHECK(el < 2.6 / 32);
}

/* Inner triangles turned over (cosine to the surface triangle's normal <= 0.1, area above
 * 10 % of it) on the pointy shape: the arm necks end on the arm axes, the concave vertices
 * between the arms at the central junction; unfolding removes (nearly) all. */
static size_t count_folded(const sm_mesh *m, const sm_extrusion *e)
{
    size_t n = 0;
    for (size_t t = 0; t < m->nt; t++) {
        double x[3][3], u[3], w[3], no[3], ni[3];
        const uint32_t *q = m->t + 3 * t;
        for (int j = 0; j < 3; j++)
            for (int k = 0; k < 3; k++)
                x[j][k] = m->v[3 * (size_t)q[j] + (size_t)k] + e->len[q[j]] * e->dir[3 * (size_t)q[j] + (size_t)k];
        for (int k = 0; k < 3; k++) {
            u[k] = m->v[3 * (size_t)q[1] + (size_t)k] - m->v[3 * (size_t)q[0] + (size_t)k];
            w[k] = m->v[3 * (size_t)q[2] + (size_t)k] - m->v[3 * (size_t)q[0] + (size_t)k];
        }
        no[0] = u[1] * w[2] - u[2] * w[1], no[1] = u[2] * w[0] - u[0] * w[2], no[2] = u[0] * w[1] - u[1] * w[0];
        for (int k = 0; k < 3; k++) {
            u[k] = x[1][k] - x[0][k];
            w[k] = x[2][k] - x[0][k];
        }
        ni[0] = u[1] * w[2] - u[2] * w[1], ni[1] = u[2] * w[0] - u[0] * w[2], ni[2] = u[0] * w[1] - u[1] * w[0];
        double nn = no[0] * no[0] + no[1] * no[1] + no[2] * no[2];
        double ii = ni[0] * ni[0] + ni[1] * ni[1] + ni[2] * ni[2];
        double d = no[0] * ni[0] + no[1] * ni[1] + no[2] * ni[2];
        n += ii > 1e-2 * nn && d <= 0.1 * sqrt(ii * nn);
    }
    return n;
}

static void test_unfold(void)
{
    fixture x = load("pointy.obj", 96);
    sm_aof_opts o;
    sm_method_stats s0, s1;
    sm_extrusion *e0 = NULL, *e1 = NULL;
    size_t f0, f1, zero = 0;
    sm_aof_opts_default(&o);
    o.max_length = 5.0;
    o.unfold = 0;
    REQUIRE(sm_extrude_aof(x.m, x.g, x.f, &o, NULL, &e0, &s0, NULL) == SM_OK);
    o.unfold = 1;
    REQUIRE(sm_extrude_aof(x.m, x.g, x.f, &o, NULL, &e1, &s1, NULL) == SM_OK);
    f0 = count_folded(x.m, e0);
    f1 = count_folded(x.m, e1);
    for (size_t i = 0; i < x.m->nv; i++)
        zero += e1->len[i] <= 0;
    printf("  pointy: %zu folded inner triangles without unfolding, %zu with (%zu moves)\n", f0,
           f1, s1.unfolded);
    CHECK(f0 > 50);
    CHECK(f1 * 10 < f0);
    CHECK_EQ(s0.unfolded, 0);
    CHECK(s1.unfolded > 0);
    CHECK_EQ(zero, 0);
    sm_extrusion_destroy(e0);
    sm_extrusion_destroy(e1);
    unload(&x);
}

static void test_mismatched_field(void)
{
    fixture x = load("sphere.obj", 32);
    sm_grid *other = NULL;
    sm_aof_opts o;
    sm_extrusion *e = (sm_extrusion *)&o;
    sm_report r;
    sm_sdf_opts so;
    sm_report_init(&r);
    sm_sdf_opts_default(&so);
    so.resolution = 24;
    REQUIRE(sm_sdf_build(x.m, &so, NULL, &other, &r) == SM_OK);
    sm_aof_opts_default(&o);
    CHECK_EQ(sm_extrude_aof(x.m, x.g, other, &o, NULL, &e, NULL, &r), SM_EINVAL);
    CHECK(e == NULL);
    CHECK(strstr(r.error, "flux field") != NULL);
    sm_grid_destroy(other);
    unload(&x);
}

TEST_MAIN("extrude_aof", T(test_box_face_vertices_reach_medial_surface), T(test_box_medial_modes),
          T(test_sphere_and_cylinder), T(test_traces), T(test_slip_off_correction),
          T(test_unfold), T(test_mismatched_field))
