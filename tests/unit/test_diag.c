/* shellmesh: tests of the diagnostics: sampled fill and overlap against exact volumes,
 * inverted counts, boundary-face check and quality of a regular tet. */
#include "check.h"
#include "core/predicates.h"
#include <math.h>
#include <string.h>
#include "core/alloc.h"
#include "core/diag.h"
#include "core/shell.h"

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

static sm_tetmesh *shell_of(const sm_mesh *m, double len, double weld)
{
    sm_extrusion *e = NULL;
    sm_tetmesh *tm = NULL;
    sm_shell_opts o = {1, SM_SPACING_UNIFORM, 1.0, weld, NULL, NULL, 0.0, NULL, 0, 0.0, 0.0, 0, 0};
    REQUIRE(sm_extrusion_create(m->nv, &e) == SM_OK);
    for (size_t i = 0; i < m->nv; i++) {
        for (int k = 0; k < 3; k++)
            e->dir[3 * i + (size_t)k] = -m->v[3 * i + (size_t)k];
        e->len[i] = len;
    }
    REQUIRE(sm_shell_build(m, e, &o, &tm, NULL, NULL, NULL, NULL) == SM_OK);
    sm_extrusion_destroy(e);
    return tm;
}

/* A shell down to 0.5: fill = 1 - 0.5^3 = 0.875 exactly in volume; sampling agrees. */
static void test_fill_partial_shell(void)
{
    sm_mesh *m = octahedron();
    sm_tetmesh *tm = shell_of(m, 0.5, 0.0);
    sm_diag d;
    memset(&d, 0, sizeof d);
    REQUIRE(sm_diag_compute(m, tm, 128, NULL, &d, NULL) == SM_OK);
    CHECK_NEAR(d.surface_volume, 4.0 / 3.0, 1e-12);
    CHECK_NEAR(d.tet_volume, 4.0 / 3.0 * 0.875, 1e-12);
    CHECK_NEAR(d.fill, 0.875, 0.01);
    CHECK_NEAR(d.overlap, 0.0, 1e-9);
    CHECK_NEAR(d.void_share, 0.125, 0.01);
    CHECK_EQ(d.inverted_tets, 0);
    CHECK_EQ(d.boundary_faces_missing, 0);
    CHECK_EQ(d.tets, 24);
    CHECK_EQ(d.tets_per_layer[0], 24);
    CHECK(d.fill_error_bound > 0 && d.fill_error_bound < 0.1);
    sm_tetmesh_destroy(tm);
    sm_mesh_destroy(m);
}

/* Full extrusion to the centre, welded: the octahedron is filled completely. */
static void test_fill_complete(void)
{
    sm_mesh *m = octahedron();
    sm_tetmesh *tm = shell_of(m, 1.0, 1e-6);
    sm_diag d;
    memset(&d, 0, sizeof d);
    REQUIRE(sm_diag_compute(m, tm, 96, NULL, &d, NULL) == SM_OK);
    CHECK_NEAR(d.fill, 1.0, 0.002);
    CHECK_NEAR(d.overlap, 0.0, 1e-9);
    CHECK_EQ(d.tets, 8);
    CHECK_EQ(d.boundary_faces_missing, 0);
    sm_tetmesh_destroy(tm);
    sm_mesh_destroy(m);
}

/* Extruding past the centre (len 1.5) folds the shell over itself: the middle is covered
 * several times and the overlap share is measured, not zero. */
static void test_overlap_measured(void)
{
    sm_mesh *m = octahedron();
    sm_tetmesh *tm = shell_of(m, 1.5, 0.0);
    sm_diag d;
    memset(&d, 0, sizeof d);
    REQUIRE(sm_diag_compute(m, tm, 96, NULL, &d, NULL) == SM_OK);
    CHECK(d.overlap > 0.05);
    CHECK_NEAR(d.fill, 1.0, 0.01);
    sm_tetmesh_destroy(tm);
    sm_mesh_destroy(m);
}

/* One regular tetrahedron as the surface and as the mesh: all dihedral angles 70.53 deg,
 * radius ratio 1, fill 1. */
static void test_regular_tet_quality(void)
{
    static const double v[4][3] = {{1, 1, 1}, {1, -1, -1}, {-1, 1, -1}, {-1, -1, 1}};
    sm_mesh *s = NULL;
    sm_tetmesh *tm = NULL;
    sm_diag d;
    REQUIRE(sm_mesh_create(4, 4, &s) == SM_OK);
    memcpy(s->v, v, sizeof v);
    REQUIRE(sm_tetmesh_create(4, 1, &tm) == SM_OK);
    memcpy(tm->p, v, sizeof v);
    tm->tet[0] = 0; tm->tet[1] = 1; tm->tet[2] = 2; tm->tet[3] = 3;
    if (sm_det3(v[0], v[1], v[2], v[3]) < 0) { tm->tet[2] = 3; tm->tet[3] = 2; }
    tm->nlayers = 1;
    /* outward faces: opposite each vertex, ordered to face away from it */
    {
        uint32_t f[4][3] = {{1, 2, 3}, {0, 3, 2}, {0, 1, 3}, {0, 2, 1}};
        for (int i = 0; i < 4; i++) {
            for (int k = 0; k < 3; k++) s->t[3 * i + k] = f[i][k];
        }
        if (sm_mesh_volume(s) < 0)
            for (int i = 0; i < 4; i++) { uint32_t x = s->t[3 * i + 1]; s->t[3 * i + 1] = s->t[3 * i + 2]; s->t[3 * i + 2] = x; }
    }
    memset(&d, 0, sizeof d);
    REQUIRE(sm_diag_compute(s, tm, 64, NULL, &d, NULL) == SM_OK);
    CHECK_NEAR(d.min_dihedral_deg, 70.528779, 1e-4);
    CHECK_NEAR(d.max_dihedral_deg, 70.528779, 1e-4);
    CHECK_NEAR(d.min_radius_ratio, 1.0, 1e-9);
    CHECK_NEAR(d.fill, 1.0, d.fill_error_bound);
    CHECK_EQ(d.dihedral_hist[7], 6);
    CHECK_EQ(d.radius_ratio_hist[9], 1);
    CHECK_EQ(d.boundary_faces_missing, 0);
    /* flip the tet: it counts as inverted and covers nothing */
    { uint32_t x = tm->tet[2]; tm->tet[2] = tm->tet[3]; tm->tet[3] = x; }
    memset(&d, 0, sizeof d);
    REQUIRE(sm_diag_compute(s, tm, 64, NULL, &d, NULL) == SM_OK);
    CHECK_EQ(d.inverted_tets, 1);
    CHECK_NEAR(d.fill, 0.0, 1e-9);
    sm_tetmesh_destroy(tm);
    sm_mesh_destroy(s);
}

static uint64_t cover_rng = 0x9e3779b97f4a7c15ULL;
static double cover_rnd(void)
{
    cover_rng ^= cover_rng << 13;
    cover_rng ^= cover_rng >> 7;
    cover_rng ^= cover_rng << 17;
    return (double)(cover_rng >> 11) * (1.0 / 9007199254740992.0);
}

/* The row-by-row sample coverage counts exactly the samples the exact test counts, sample
 * for sample: random tets, tets with their corners and faces on sample points and rows
 * (axis-aligned, through shared faces), near-flat tets, slivers and needles, large and tiny
 * coordinates. */
static void test_tet_cover_exact(void)
{
    enum { N = 24 };
    static uint16_t a[N * N * N], b[N * N * N];
    const int n[3] = {N, N, N};
    int kinds[5] = {0, 0, 0, 0, 0};
    size_t total = 0;
    for (int it = 0; it < 4000; it++) {
        double h = (it % 7 == 0) ? 1e-9 : (it % 11 == 0) ? 1e6 : 1.0;
        double lo[3] = {-0.5 * h, -0.5 * h, -0.5 * h}, p[4][3];
        const double *q[4] = {p[0], p[1], p[2], p[3]};
        int kind = it % 5;
        size_t ca, cb;
        if (it % 13 == 0)
            for (int k = 0; k < 3; k++)
                lo[k] = 1e4 * h + (k + 1) * 1e-7 * h; /* far from the origin */
        for (int v = 0; v < 4; v++)
            for (int k = 0; k < 3; k++) {
                double x = 1 + cover_rnd() * (N - 3);
                if (kind == 1)
                    x = floor(x); /* corners on samples: faces through rows of samples */
                p[v][k] = lo[k] + (x + 0.5) * h;
            }
        if (kind == 2) /* near-flat: the fourth corner just off the plane of the others */
            for (int k = 0; k < 3; k++)
                p[3][k] = (p[0][k] + p[1][k] + p[2][k]) / 3.0 + 1e-9 * h * (k == 2);
        if (kind == 3) /* a needle along x */
            for (int v = 1; v < 4; v++) {
                p[v][1] = p[0][1] + 0.3 * h * (v == 2);
                p[v][2] = p[0][2] + 0.3 * h * (v == 3);
            }
        if (kind == 4) { /* two tets sharing the face (0 1 2), the face on sample rows */
            for (int v = 0; v < 3; v++)
                p[v][2] = lo[2] + (N / 2 + 0.5) * h;
        }
        if (sm_orient3d(p[0], p[1], p[2], p[3]) < 0) {
            double t[3];
            memcpy(t, p[2], sizeof t);
            memcpy(p[2], p[3], sizeof t);
            memcpy(p[3], t, sizeof t);
        }
        if (sm_orient3d(p[0], p[1], p[2], p[3]) <= 0)
            continue;
        memset(a, 0, sizeof a);
        memset(b, 0, sizeof b);
        ca = sm_diag_tet_cover(q, lo, h, n, a, 1);
        cb = sm_diag_tet_cover(q, lo, h, n, b, 0);
        CHECK_EQ(ca, cb);
        CHECK(memcmp(a, b, sizeof a) == 0);
        if (kind == 4) {
            /* the mirrored tet across the shared face: no sample is in both */
            double m3[3] = {p[3][0], p[3][1], 2 * p[0][2] - p[3][2]};
            const double *r[4] = {p[0], p[2], p[1], m3};
            size_t cr;
            memset(b, 0, sizeof b);
            cr = sm_diag_tet_cover(r, lo, h, n, b, 0);
            for (size_t i = 0; i < (size_t)N * N * N; i++)
                CHECK(!(a[i] && b[i]));
            memset(a, 0, sizeof a);
            CHECK_EQ(cr, sm_diag_tet_cover(r, lo, h, n, a, 1));
        }
        kinds[kind]++;
        total += ca;
    }
    for (int k = 0; k < 5; k++)
        CHECK(kinds[k] > 100);
    CHECK(total > 100000); /* the tets do cover samples */
}

TEST_MAIN("diag", T(test_tet_cover_exact), T(test_fill_partial_shell), T(test_fill_complete), T(test_overlap_measured),
          T(test_regular_tet_quality))
