/* shellmesh: tests of the prism split (conformity, positivity), layer fractions, inversion
 * repair and welding. */
#include "check.h"
#include "core/alloc.h"
#include "core/shell.h"
#include <stdint.h>

static const double ref[6][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, -1}, {1, 0, -1}, {0, 1, -1}};

static int slot_of(const uint32_t lab[6], uint32_t x)
{
    for (int k = 0; k < 6; k++)
        if (lab[k] == x)
            return k;
    return -1;
}

/* Every labeling of the 6 prism slots with distinct labels gives 3 positive tets whose
 * volumes add up to the prism volume (1/2) and which use each slot. */
static void test_split_positive_all_labelings(void)
{
    int count = 0;
    /* all 720 permutations of the labels 0..5, found among the 6^6 assignments */
    for (int code = 0; code < 46656; code++) {
        uint32_t perm[6], tets[3][4];
        int used = 0, x = code, ok = 1;
        double vol = 0;
        for (int k = 0; k < 6; k++, x /= 6) {
            perm[k] = (uint32_t)(x % 6);
            if (used & (1 << perm[k]))
                ok = 0;
            used |= 1 << perm[k];
        }
        if (!ok)
            continue;
        sm_prism_split(perm, tets);
        for (int t = 0; t < 3; t++) {
            int s[4];
            for (int k = 0; k < 4; k++)
                s[k] = slot_of(perm, tets[t][k]);
            double d = sm_det3(ref[s[0]], ref[s[1]], ref[s[2]], ref[s[3]]);
            CHECK(d > 0);
            vol += d / 6.0;
        }
        CHECK_NEAR(vol, 0.5, 1e-12);
        count++;
    }
    CHECK_EQ(count, 720);
}

/* Does the tet set contain edge (a, b)? */
static int has_edge(uint32_t tets[3][4], uint32_t a, uint32_t b)
{
    for (int t = 0; t < 3; t++) {
        int ha = 0, hb = 0;
        for (int k = 0; k < 4; k++) {
            ha |= tets[t][k] == a;
            hb |= tets[t][k] == b;
        }
        if (ha && hb)
            return 1;
    }
    return 0;
}

/* Two prisms sharing a quad face, with random labels: both sides cut the quad along the same
 * diagonal (exactly one of the two diagonals appears, and the same one in both). */
static void test_split_conforming_random(void)
{
    srand(12345);
    for (int iter = 0; iter < 20000; iter++) {
        uint32_t lab[8], A[6], B[6], ta[3][4], tb[3][4];
        /* 4 bottom points p0 p1 p2 p3: prism A = (p0 p1 p2), prism B = (p2 p1 p3); shared
         * quad p1 p2 p2' p1' */
        for (int k = 0; k < 8; k++) {
            int dup;
            do {
                lab[k] = (uint32_t)(rand() % 1000);
                dup = 0;
                for (int j = 0; j < k; j++)
                    dup |= lab[j] == lab[k];
            } while (dup);
        }
        A[0] = lab[0]; A[1] = lab[1]; A[2] = lab[2];
        A[3] = lab[4]; A[4] = lab[5]; A[5] = lab[6];
        B[0] = lab[2]; B[1] = lab[1]; B[2] = lab[3];
        B[3] = lab[6]; B[4] = lab[5]; B[5] = lab[7];
        sm_prism_split(A, ta);
        sm_prism_split(B, tb);
        {
            int a1 = has_edge(ta, lab[1], lab[6]), a2 = has_edge(ta, lab[2], lab[5]);
            int b1 = has_edge(tb, lab[1], lab[6]), b2 = has_edge(tb, lab[2], lab[5]);
            CHECK(a1 != a2);
            CHECK(b1 != b2);
            CHECK(a1 == b1);
            if (a1 != b1)
                return;
        }
    }
}

static void test_layer_fractions(void)
{
    double s[5];
    sm_shell_layer_fractions(4, SM_SPACING_UNIFORM, 1.0, s);
    CHECK_NEAR(s[0], 0.0, 0);
    CHECK_NEAR(s[1], 0.25, 1e-15);
    CHECK_NEAR(s[4], 1.0, 0);
    sm_shell_layer_fractions(3, SM_SPACING_GEOMETRIC, 2.0, s);
    /* thicknesses 1, 2, 4 of 7 */
    CHECK_NEAR(s[1], 1.0 / 7.0, 1e-15);
    CHECK_NEAR(s[2], 3.0 / 7.0, 1e-15);
    CHECK_NEAR(s[3], 1.0, 0);
}

/* A closed octahedron, extruded toward its centre: every prism layer is positive, the
 * surface vertices come first and unchanged, and with welding all innermost points meet. */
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

static void test_build_octahedron(void)
{
    sm_mesh *m = octahedron();
    sm_extrusion *e = NULL;
    sm_tetmesh *tm = NULL;
    sm_shell_opts o = {2, SM_SPACING_UNIFORM, 1.0, 0.0, NULL, NULL, 0.0, NULL, 0, 0.0, 0.0, 0, 0};
    sm_shell_stats st;
    memset(&st, 0, sizeof st);
    REQUIRE(sm_extrusion_create(6, &e) == SM_OK);
    for (int i = 0; i < 6; i++) {
        for (int k = 0; k < 3; k++)
            e->dir[3 * i + k] = -m->v[3 * i + k];
        e->len[i] = 0.8;
    }
    REQUIRE(sm_shell_fix_inverted(m, &o, e, &st) == SM_OK);
    CHECK_EQ(st.shortened_vertices, 0);
    REQUIRE(sm_shell_build(m, e, &o, &tm, NULL, NULL, &st, NULL) == SM_OK);
    CHECK_EQ(tm->ntet, 3 * 2 * 8);
    CHECK_EQ(tm->np, 6 * 3);
    CHECK_EQ(tm->nsurf, 6);
    {
        double vol = 0;
        for (size_t t = 0; t < tm->ntet; t++) {
            double d = sm_det3(tm->p + 3 * tm->tet[4 * t], tm->p + 3 * tm->tet[4 * t + 1],
                               tm->p + 3 * tm->tet[4 * t + 2], tm->p + 3 * tm->tet[4 * t + 3]);
            CHECK(d > 0);
            vol += d / 6;
        }
        /* octahedron volume 4/3, shell = 4/3 (1 - 0.2^3) */
        CHECK_NEAR(vol, 4.0 / 3.0 * (1 - 0.008), 1e-12);
    }
    for (int i = 0; i < 6; i++)
        CHECK(memcmp(tm->p + 3 * i, m->v + 3 * i, 3 * sizeof(double)) == 0);
    sm_tetmesh_destroy(tm);
    tm = NULL;

    /* weld: extrude all the way to the centre: the 6 inner points collapse into one */
    for (int i = 0; i < 6; i++)
        e->len[i] = 1.0;
    o.layers = 1;
    o.weld_tol = 1e-6;
    memset(&st, 0, sizeof st);
    REQUIRE(sm_shell_build(m, e, &o, &tm, NULL, NULL, &st, NULL) == SM_OK);
    CHECK_EQ(st.welded_points, 5);
    CHECK_EQ(tm->np, 7);
    /* each prism collapses to the tet (a, b, c, centre): 2 tets per prism dropped */
    CHECK_EQ(tm->ntet, 8);
    CHECK_EQ(st.dropped_tets, 16);
    sm_tetmesh_destroy(tm);
    sm_extrusion_destroy(e);
    sm_mesh_destroy(m);
}

/* The prism tets of every order byte (the table for the 6 orders, sm_prism_split for any
 * other byte) are those of sm_prism_split on the order's ranks, mapped to layer points. */
static void test_order_table(void)
{
    sm_mesh *m = octahedron();
    int checked = 0;
    for (unsigned o = 0; o < 64; o++) {
        uint32_t lab[6], tt[3][4], got[3][4], back[6];
        const uint32_t *tri = m->t + 3 * 5;
        int ok = 1;
        for (int k = 0; k < 3; k++) {
            uint32_t r = (o >> (2 * k)) & 3u;
            lab[k] = r;
            lab[k + 3] = 3 + r;
            ok &= r < 3;
        }
        for (int k = 0; k < 3; k++)
            for (int j = k + 1; j < 3; j++)
                ok &= lab[k] != lab[j];
        if (!ok)
            continue;
        for (int k = 0; k < 3; k++) {
            back[lab[k]] = (uint32_t)(1 * m->nv + tri[k]);
            back[lab[k + 3]] = (uint32_t)(2 * m->nv + tri[k]);
        }
        sm_prism_split(lab, tt);
        sm_shell_prism_tets_order(m, (uint8_t)o, 5, 1, got);
        for (int i = 0; i < 3; i++)
            for (int k = 0; k < 4; k++)
                CHECK_EQ(got[i][k], back[tt[i][k]]);
        checked++;
    }
    CHECK_EQ(checked, 6);
    sm_mesh_destroy(m);
}

/* Directions that cross each other invert tets; the repair shortens them until all tets are
 * positive. */
static void test_fix_inverted(void)
{
    sm_mesh *m = octahedron();
    sm_extrusion *e = NULL;
    sm_tetmesh *tm = NULL;
    sm_shell_opts o = {1, SM_SPACING_UNIFORM, 1.0, 0.0, NULL, NULL, 0.0, NULL, 0, 0.0, 0.0, 0, 0};
    sm_shell_stats st;
    memset(&st, 0, sizeof st);
    REQUIRE(sm_extrusion_create(6, &e) == SM_OK);
    for (int i = 0; i < 6; i++) {
        for (int k = 0; k < 3; k++)
            e->dir[3 * i + k] = -m->v[3 * i + k];
        e->len[i] = 1.6; /* far past the centre: the inner surface turns inside out */
    }
    REQUIRE(sm_shell_fix_inverted(m, &o, e, &st) == SM_OK);
    CHECK(st.shortened_vertices > 0);
    REQUIRE(sm_shell_build(m, e, &o, &tm, NULL, NULL, &st, NULL) == SM_OK);
    for (size_t t = 0; t < tm->ntet; t++) {
        double d = sm_det3(tm->p + 3 * tm->tet[4 * t], tm->p + 3 * tm->tet[4 * t + 1],
                           tm->p + 3 * tm->tet[4 * t + 2], tm->p + 3 * tm->tet[4 * t + 3]);
        CHECK(d > 0);
    }
    for (int i = 0; i < 6; i++)
        CHECK(e->len[i] > 0.0 && e->len[i] <= 1.6);
    sm_tetmesh_destroy(tm);
    sm_extrusion_destroy(e);
    sm_mesh_destroy(m);
}

TEST_MAIN("shell", T(test_split_positive_all_labelings), T(test_split_conforming_random),
          T(test_layer_fractions), T(test_build_octahedron), T(test_fix_inverted), T(test_order_table))
