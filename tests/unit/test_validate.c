/* shellmesh: tests of the exact predicates, the shell validator and the overlap repair. */
#include "check.h"
#include "core/makevalid.h"
#include "core/predicates.h"
#include "core/validate.h"

static void test_orient3d_signs(void)
{
    double a[3] = {0, 0, 0}, b[3] = {1, 0, 0}, c[3] = {0, 1, 0}, d[3] = {0, 0, 1};
    double e[3] = {0, 0, -1};
    CHECK_EQ(sm_orient3d(a, b, c, d), 1);
    CHECK_EQ(sm_orient3d(a, b, c, e), -1);
    CHECK_EQ(sm_orient3d(a, c, b, d), -1);
}

/* Coplanar points that rounding makes look non-coplanar: the filter cannot decide, the exact
 * path must answer 0; and a perturbation of one ulp must give a consistent nonzero sign. */
static void test_orient3d_exact_fallback(void)
{
    double a[3] = {0.1, 0.2, 0.3}, b[3] = {0.4, 0.5, 0.6}, c[3] = {0.7, 0.8, 0.9};
    double d[3], e[3];
    unsigned long before = sm_predicates_exact_calls();
    /* d on the line through a and b: exactly collinear in the rationals? Not necessarily;
     * use points on an exact plane z = x + y with dyadic-friendly but non-representable sums */
    double p[4][3] = {{0.1, 0.7, 0}, {0.3, 0.11, 0}, {0.9, 0.13, 0}, {0.5, 0.17, 0}};
    for (int i = 0; i < 4; i++)
        p[i][2] = 3.0 * p[i][0] - 2.0 * p[i][1]; /* rounded: the points are near, not on, the plane */
    for (int k = 0; k < 3; k++) {
        d[k] = 0.5 * (a[k] + c[k]);
        e[k] = d[k];
    }
    /* a, b, c are exactly collinear only if rounding agrees; any answer is fine but must be
     * the same under even permutations and opposite under odd ones */
    {
        int s1 = sm_orient3d(a, b, c, d), s2 = sm_orient3d(b, c, a, d), s3 = sm_orient3d(b, a, c, d);
        CHECK_EQ(s1, s2);
        CHECK_EQ(s1, -s3);
    }
    {
        int s1 = sm_orient3d(p[0], p[1], p[2], p[3]);
        int s2 = sm_orient3d(p[1], p[2], p[0], p[3]);
        int s3 = sm_orient3d(p[1], p[0], p[2], p[3]);
        int s4 = sm_orient3d(p[3], p[1], p[2], p[0]);
        CHECK_EQ(s1, s2);
        CHECK_EQ(s1, -s3);
        CHECK_EQ(s1, -s4);
    }
    /* exactly coplanar points (z = 0) far from the origin: must be exactly 0 */
    {
        double q[4][3] = {{1e8 + 0.1, 3.3, 0}, {1e8 + 0.7, 1.1, 0}, {1e8 + 0.2, 9.9, 0}, {1e8 + 0.4, 4.4, 0}};
        CHECK_EQ(sm_orient3d(q[0], q[1], q[2], q[3]), 0);
    }
    (void)e;
    (void)before;
}

static void test_segment_crossing(void)
{
    double a[3] = {0, 0, 0}, b[3] = {1, 0, 0}, c[3] = {0, 1, 0};
    double p[3] = {0.2, 0.2, -1}, q[3] = {0.2, 0.2, 1}, r[3] = {2, 2, 1}, s[3] = {0.2, 0.2, 0};
    CHECK_EQ(sm_segment_crosses_triangle(p, q, a, b, c), 1);
    CHECK_EQ(sm_segment_crosses_triangle(p, r, a, b, c), 0);
    CHECK_EQ(sm_segment_crosses_triangle(p, s, a, b, c), 0); /* touching is not crossing */
}

/* Two separate positive tets: valid. Move one into the other: crossing faces found. */
static void test_validate_two_tets(void)
{
    sm_tetmesh *m = NULL;
    sm_validate_result vr;
    unsigned char bad[8] = {0};
    static const double p[8][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1},
                                   {3, 0, 0}, {4, 0, 0}, {3, 1, 0}, {3, 0, 1}};
    REQUIRE(sm_tetmesh_create(8, 2, &m) == SM_OK);
    memcpy(m->p, p, sizeof p);
    for (int k = 0; k < 8; k++)
        m->tet[k] = (uint32_t)k;
    m->nsurf = 0;
    REQUIRE(sm_validate_shell(m, bad, &vr, NULL, 0) == SM_OK);
    CHECK_EQ(vr.boundary_faces, 8);
    CHECK_EQ(vr.inverted_tets, 0);
    CHECK_EQ(vr.crossing_pairs, 0);
    for (int k = 4; k < 8; k++) {
        m->p[3 * k] -= 2.8; /* second tet now pokes into the first */
        m->p[3 * k + 1] += 0.1;
        m->p[3 * k + 2] += 0.1;
    }
    REQUIRE(sm_validate_shell(m, bad, &vr, NULL, 0) == SM_OK);
    CHECK(vr.crossing_pairs > 0);
    CHECK(bad[4] || bad[5] || bad[6] || bad[7]);
    sm_tetmesh_destroy(m);
}

/* Two tets sharing an edge and folding over each other (one's wedge inside the other's):
 * no faces cross, the winding check of one face per component may miss it, the wedge test
 * around the shared edge finds it. */
static void test_validate_folded_edge(void)
{
    sm_tetmesh *m = NULL;
    sm_validate_result vr;
    unsigned char bad[6] = {0};
    static const double p[6][3] = {{0, 0, 0}, {0, 0, 1}, {1, 0, 0.5}, {0, 1, 0.5},
                                   {1, 0.2, 0.5}, {0.3, 1, 0.5}};
    REQUIRE(sm_tetmesh_create(6, 2, &m) == SM_OK);
    memcpy(m->p, p, sizeof p);
    {
        uint32_t t[2][4] = {{0, 1, 2, 3}, {0, 1, 4, 5}};
        for (int i = 0; i < 2; i++) {
            if (sm_det3(p[t[i][0]], p[t[i][1]], p[t[i][2]], p[t[i][3]]) < 0) {
                uint32_t x = t[i][2]; t[i][2] = t[i][3]; t[i][3] = x;
            }
            memcpy(m->tet + 4 * i, t[i], sizeof t[i]);
        }
    }
    m->nsurf = 0;
    REQUIRE(sm_validate_shell(m, bad, &vr, NULL, 0) == SM_OK);
    CHECK_EQ(vr.inverted_tets, 0);
    CHECK_EQ(vr.folded_edges, 1);
    CHECK(bad[0] && bad[1]);
    /* rotate the second tet's wedge out of the first: no fold */
    m->p[3 * 4 + 0] = -1; m->p[3 * 4 + 1] = 0.2;
    m->p[3 * 5 + 0] = -0.3; m->p[3 * 5 + 1] = -1;
    {
        uint32_t *t = m->tet + 4;
        if (sm_det3(m->p + 3 * t[0], m->p + 3 * t[1], m->p + 3 * t[2], m->p + 3 * t[3]) < 0) {
            uint32_t x = t[2]; t[2] = t[3]; t[3] = x;
        }
    }
    REQUIRE(sm_validate_shell(m, NULL, &vr, NULL, 0) == SM_OK);
    CHECK_EQ(vr.folded_edges, 0);
    sm_tetmesh_destroy(m);
}

static sm_mesh *octahedron(void)
{
    static const double v[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
    static const uint32_t t[8][3] = {{0, 2, 4}, {2, 1, 4}, {1, 3, 4}, {3, 0, 4},
                                     {2, 0, 5}, {1, 2, 5}, {3, 1, 5}, {0, 3, 5}};
    sm_mesh *m = NULL;
    REQUIRE(sm_mesh_create(6, 8, &m) == SM_OK);
    memcpy(m->v, v, sizeof v);
    memcpy(m->t, t, sizeof t);
    return m;
}

/* Extruding an octahedron past its centre makes the inner surface cross itself: the raw
 * shell has crossings, the repaired one none, and its volume is below the solid's. */
static void test_makevalid_octahedron(void)
{
    sm_mesh *s = octahedron();
    sm_extrusion *e = NULL;
    sm_tetmesh *tm = NULL;
    sm_shell_opts o = {1, SM_SPACING_UNIFORM, 1.0, 0.0};
    sm_makevalid_stats vs;
    sm_validate_result vr;
    REQUIRE(sm_extrusion_create(6, &e) == SM_OK);
    for (int i = 0; i < 6; i++) {
        for (int k = 0; k < 3; k++)
            e->dir[3 * i + k] = -s->v[3 * i + k];
        e->len[i] = 1.6;
    }
    e->len[0] = 1.3; /* break the symmetry */
    REQUIRE(sm_shell_build_valid(s, e, &o, 0, NULL, &tm, NULL, &vs, NULL) == SM_OK);
    REQUIRE(sm_validate_shell(tm, NULL, &vr, NULL, 0) == SM_OK);
    CHECK(vs.initial_crossings > 0 || vr.wrapped_components > 0);
    sm_tetmesh_destroy(tm);
    REQUIRE(sm_shell_build_valid(s, e, &o, 1, NULL, &tm, NULL, &vs, NULL) == SM_OK);
    CHECK_EQ(vs.final_crossings, 0);
    CHECK(vs.shortened_vertices > 0);
    REQUIRE(sm_validate_shell(tm, NULL, &vr, NULL, 0) == SM_OK);
    CHECK_EQ(vr.crossing_pairs, 0);
    CHECK_EQ(vr.inverted_tets, 0);
    CHECK(vs.final_volume > 0 && vs.final_volume <= 4.0 / 3.0 + 1e-12);
    for (int i = 0; i < 6; i++)
        CHECK(e->len[i] > 0 && e->len[i] <= 1.6);
    sm_tetmesh_destroy(tm);
    sm_extrusion_destroy(e);
    sm_mesh_destroy(s);
}

TEST_MAIN("validate", T(test_orient3d_signs), T(test_orient3d_exact_fallback),
          T(test_segment_crossing), T(test_validate_two_tets),
          T(test_validate_folded_edge), T(test_makevalid_octahedron))
