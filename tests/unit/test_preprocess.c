/* shellmesh: tests of the surface pre-processing (core/preprocess.c, report section 2.1):
 * conforming midpoint splits, Delaunay flips of planar edges only, the shape (volume) kept,
 * closed and consistently oriented results, counts. */
#include "check.h"
#include "core/alloc.h"
#include "core/edges.h"
#include "core/preprocess.h"
#include "proto/read.h"

/* Unit cube [0,1]^3, vertex i at (i & 1, i >> 1 & 1, i >> 2 & 1), outward. */
static const uint32_t cube_t[36] = {0, 2, 1, 1, 2, 3, 4, 5, 6, 5, 7, 6, 0, 1, 4, 1, 5, 4,
                                    2, 6, 3, 3, 6, 7, 0, 4, 2, 2, 4, 6, 1, 3, 5, 3, 7, 5};

static sm_mesh *cube(void)
{
    sm_mesh *m = NULL;
    REQUIRE(sm_mesh_create(8, 12, &m) == SM_OK);
    for (int i = 0; i < 8; i++) {
        m->v[3 * i] = i & 1;
        m->v[3 * i + 1] = i >> 1 & 1;
        m->v[3 * i + 2] = i >> 2 & 1;
    }
    memcpy(m->t, cube_t, sizeof cube_t);
    return m;
}

/* A prism over the rhombus (0,0) (1,0) (1.5,s) (0.5,s), s = sqrt(3)/2, height 1; top and
 * bottom are cut along the long diagonal (the angles opposite it are 120 degrees). */
static sm_mesh *rhombus_prism(void)
{
    static const double xy[4][2] = {{0, 0}, {1, 0}, {1.5, 0.86602540378443865}, {0.5, 0.86602540378443865}};
    static const uint32_t t[12][3] = {
        {0, 2, 1}, {0, 3, 2},             /* bottom (z = 0, facing -z): diagonal 0-2 */
        {4, 5, 6}, {4, 6, 7},             /* top (z = 1): diagonal 4-6 */
        {0, 1, 5}, {0, 5, 4}, {1, 2, 6}, {1, 6, 5},
        {2, 3, 7}, {2, 7, 6}, {3, 0, 4}, {3, 4, 7}};
    sm_mesh *m = NULL;
    REQUIRE(sm_mesh_create(8, 12, &m) == SM_OK);
    for (int i = 0; i < 8; i++) {
        m->v[3 * i] = xy[i % 4][0];
        m->v[3 * i + 1] = xy[i % 4][1];
        m->v[3 * i + 2] = i / 4;
    }
    memcpy(m->t, t, sizeof t);
    return m;
}

/* Every edge used by exactly two triangles, in opposite directions. */
static int closed_oriented(const sm_mesh *m)
{
    sm__edges e;
    int ok = 1;
    REQUIRE(sm__edges_build(m->t, m->nt, m->nv, &e) == SM_OK);
    for (size_t i = 0; i < e.ne && ok; i++) {
        uint32_t h1, h2;
        if (sm__edges_uses(&e, i) != 2) {
            ok = 0;
            break;
        }
        h1 = e.he[e.off[i]];
        h2 = e.he[e.off[i] + 1];
        ok = m->t[h1] == m->t[h2 % 3 == 2 ? h2 - 2 : h2 + 1] &&
             m->t[h2] == m->t[h1 % 3 == 2 ? h1 - 2 : h1 + 1];
    }
    sm__edges_free(&e);
    return ok;
}

static int has_edge(const sm_mesh *m, uint32_t a, uint32_t b)
{
    for (size_t t = 0; t < m->nt; t++)
        for (int k = 0; k < 3; k++) {
            uint32_t x = m->t[3 * t + (size_t)k], y = m->t[3 * t + (size_t)(k + 1) % 3];
            if ((x == a && y == b) || (x == b && y == a))
                return 1;
        }
    return 0;
}

static sm_preprocess_opts opts(double area, double angle_deg, int rounds)
{
    sm_preprocess_opts o;
    o.max_area = area;
    o.flip_angle = angle_deg * M_PI / 180.0;
    o.rounds = rounds;
    return o;
}

/* Every cube triangle (area 1/2) is split 1:4: 48 triangles, one new vertex per edge. */
static void test_cube_split_all(void)
{
    sm_mesh *m = cube();
    sm_preprocess_opts o = opts(0.4, 0.01, 1);
    sm_preprocess_stats st;
    REQUIRE(sm_preprocess(m, &o, &st, NULL) == SM_OK);
    CHECK_EQ(st.splits, 12);
    CHECK_EQ(st.new_vertices, 18);
    CHECK_EQ(m->nt, 48);
    CHECK_EQ(m->nv, 26);
    CHECK(closed_oriented(m));
    CHECK_NEAR(sm_mesh_volume(m), 1.0, 1e-14);
    /* the original vertices keep their places and indices */
    CHECK_NEAR(m->v[3 * 7], 1.0, 0);
    CHECK_NEAR(m->v[3 * 7 + 2], 1.0, 0);
    /* a second round splits the 1/8 triangles again only if they are above the area */
    o.rounds = 2;
    o.max_area = 0.1;
    sm_mesh_destroy(m);
    m = cube();
    REQUIRE(sm_preprocess(m, &o, &st, NULL) == SM_OK);
    CHECK_EQ(st.splits, 12 + 48);
    CHECK_EQ(m->nt, 192);
    CHECK(closed_oriented(m));
    CHECK_NEAR(sm_mesh_volume(m), 1.0, 1e-14);
    sm_mesh_destroy(m);
}

/* One big triangle among small ones: it is split 1:4 and its three neighbours 1:2, so the
 * mesh stays conforming (no hanging midpoint). */
static void test_partial_split_conforming(void)
{
    sm_mesh *m = cube();
    sm_preprocess_opts o = opts(0.4, 0.01, 1);
    sm_preprocess_stats st;
    /* make triangle 0 (0, 2, 1) the only big one: scale the cube so all are 1/2 but raise
     * the threshold, then push vertex 0 outward to enlarge the triangles at it */
    m->v[0] = -1.0;
    m->v[1] = -1.0;
    o.max_area = 1.1;   /* only the two bottom-face triangles at vertex 0 ... */
    {
        size_t big = 0;
        for (size_t t = 0; t < m->nt; t++) {
            const double *a = m->v + 3 * (size_t)m->t[3 * t], *b = m->v + 3 * (size_t)m->t[3 * t + 1],
                         *c = m->v + 3 * (size_t)m->t[3 * t + 2];
            double u[3], w[3], n[3];
            for (int k = 0; k < 3; k++) {
                u[k] = b[k] - a[k];
                w[k] = c[k] - a[k];
            }
            n[0] = u[1] * w[2] - u[2] * w[1];
            n[1] = u[2] * w[0] - u[0] * w[2];
            n[2] = u[0] * w[1] - u[1] * w[0];
            big += 0.5 * sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]) > o.max_area;
        }
        printf("  %zu triangles above the threshold\n", big);
        REQUIRE(big >= 1 && big < 12);
        double vol = sm_mesh_volume(m);
        REQUIRE(sm_preprocess(m, &o, &st, NULL) == SM_OK);
        CHECK_EQ(st.splits, big);
        CHECK(m->nt > 12 + 3 * big);
        CHECK(closed_oriented(m));
        CHECK_NEAR(sm_mesh_volume(m), vol, 1e-14);
    }
    sm_mesh_destroy(m);
}

/* The rhombus faces flip to their short diagonals; the rectangular sides (cocircular) and
 * the non-planar edges do not flip. */
static void test_rhombus_flips(void)
{
    sm_mesh *m = rhombus_prism();
    sm_preprocess_opts o = opts(10.0, 0.01, 1);
    sm_preprocess_stats st;
    double vol = sm_mesh_volume(m);
    CHECK_NEAR(vol, 0.86602540378443865, 1e-14);
    CHECK(has_edge(m, 0, 2) && has_edge(m, 4, 6));
    REQUIRE(sm_preprocess(m, &o, &st, NULL) == SM_OK);
    CHECK_EQ(st.flips, 2);
    CHECK_EQ(st.splits, 0);
    CHECK(!has_edge(m, 0, 2) && !has_edge(m, 4, 6));
    CHECK(has_edge(m, 1, 3) && has_edge(m, 5, 7));
    CHECK(closed_oriented(m));
    CHECK_NEAR(sm_mesh_volume(m), vol, 1e-14);
    /* a second run finds nothing to do */
    REQUIRE(sm_preprocess(m, &o, &st, NULL) == SM_OK);
    CHECK_EQ(st.flips, 0);
    sm_mesh_destroy(m);
}

/* A non-planar edge is not flipped even when the Delaunay test would: tilt the top rhombus
 * along its long diagonal by 5 degrees; 1 degree of tolerance keeps it, 10 flip it. */
static void test_non_planar_not_flipped(void)
{
    sm_mesh *m = rhombus_prism();
    sm_preprocess_opts o = opts(10.0, 1.0, 1);
    sm_preprocess_stats st;
    /* lift vertices 5 and 7 (off the diagonal 4-6) by the same amount: a fold along 4-6 */
    m->v[3 * 5 + 2] += 0.04;
    m->v[3 * 7 + 2] += 0.04;
    REQUIRE(sm_preprocess(m, &o, &st, NULL) == SM_OK);
    /* the bottom rhombus, and the two sides that the lift turned into (planar) trapezoids */
    CHECK_EQ(st.flips, 3);
    CHECK(has_edge(m, 1, 3));
    CHECK(has_edge(m, 4, 6));       /* the folded top is kept */
    o.flip_angle = 10.0 * M_PI / 180.0;
    REQUIRE(sm_preprocess(m, &o, &st, NULL) == SM_OK);
    CHECK_EQ(st.flips, 1);          /* now the top too: its fold is 9.1 degrees */
    CHECK(has_edge(m, 5, 7));
    CHECK(closed_oriented(m));
    sm_mesh_destroy(m);
}

static sm_mesh *load(const char *name)
{
    char path[512];
    sm_mesh *m = NULL;
    snprintf(path, sizeof path, "%s/%s", sm_test_data_dir(), name);
    REQUIRE(sm_read_mesh_file(path, NULL, &m, NULL) == SM_OK);
    return m;
}

/* The test meshes: closed and oriented afterwards, volume kept to rounding (the torus'
 * trapezoids are planar up to rounding, so their flips move the volume by ~1e-11). */
static void test_meshes_keep_shape(void)
{
    static const char *names[] = {"box.obj", "cylinder.obj", "torus.obj", "tube.obj",
                                  "sphere.obj", "bunny.obj"};
    for (size_t i = 0; i < sizeof names / sizeof names[0]; i++) {
        sm_mesh *m = load(names[i]);
        double lo[3], hi[3], d2, vol = sm_mesh_volume(m), area = sm_mesh_area(m);
        size_t nt = m->nt;
        sm_preprocess_opts o;
        sm_preprocess_stats st;
        sm_mesh_bbox(m, lo, hi);
        d2 = (hi[0] - lo[0]) * (hi[0] - lo[0]) + (hi[1] - lo[1]) * (hi[1] - lo[1]) +
             (hi[2] - lo[2]) * (hi[2] - lo[2]);
        o = opts(0.001 * d2, 0.001, 2);
        REQUIRE(sm_preprocess(m, &o, &st, NULL) == SM_OK);
        printf("  %s: %zu -> %zu triangles, %zu splits, %zu flips, volume %.12g -> %.12g\n",
               names[i], nt, m->nt, st.splits, st.flips, vol, sm_mesh_volume(m));
        CHECK(closed_oriented(m));
        CHECK_NEAR(sm_mesh_volume(m), vol, 1e-10 * vol);
        CHECK_NEAR(sm_mesh_area(m), area, 1e-12 * area);
        CHECK_EQ(m->nt, nt + 2 * st.new_vertices);   /* Euler: closed, genus unchanged */
        sm_mesh_destroy(m);
    }
}

static void test_invalid_options(void)
{
    sm_mesh *m = cube();
    sm_preprocess_opts o = opts(0.0, 0.01, 1);
    sm_report r;
    sm_report_init(&r);
    CHECK_EQ(sm_preprocess(m, &o, NULL, &r), SM_EINVAL);
    CHECK(strstr(r.error, "preprocess") != NULL);
    CHECK_EQ(m->nt, 12);
    sm_mesh_destroy(m);
}

static void test_out_of_memory(void)
{
    /* every allocation failing in turn leaves a valid closed mesh behind */
    for (unsigned long n = 1; n < 40; n++) {
        sm_mesh *m = cube();
        sm_preprocess_opts o = opts(0.1, 0.01, 2);
        sm_status s;
        sm_alloc_fail_after(n);
        s = sm_preprocess(m, &o, NULL, NULL);
        sm_alloc_fail_after(0);
        CHECK(s == SM_OK || s == SM_ENOMEM);
        CHECK(closed_oriented(m));
        CHECK_NEAR(sm_mesh_volume(m), 1.0, 1e-14);
        sm_mesh_destroy(m);
    }
}

TEST_MAIN("preprocess", T(test_cube_split_all), T(test_partial_split_conforming),
          T(test_rhombus_flips), T(test_non_planar_not_flipped), T(test_meshes_keep_shape),
          T(test_invalid_options), T(test_out_of_memory))
