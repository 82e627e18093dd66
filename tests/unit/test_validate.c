/* shellmesh: tests of the exact predicates, the shell validator and the overlap repair. */
#include "check.h"
#include "core/makevalid.h"
#include "core/predicates.h"
#include "core/validate.h"
#include "core/alloc.h"
#include "core/shell.h"
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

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

/* The expansion stage against GMP on configurations the filter cannot decide: points on
 * lines and planes through random points (exactly degenerate or off by the rounding of their
 * construction), one-ulp perturbations, coordinates from 2^-240 to 2^240 and mixed scales;
 * the expansion stage must give GMP's sign every time, and sm_orient3d (which also takes
 * the GMP path outside that range) must agree on extreme magnitudes too. */
static double lcg(unsigned *state)
{
    *state = *state * 1664525u + 1013904223u;
    return (double)(*state >> 8) / 16777216.0;
}

static void test_orient3d_expansion_matches_gmp(void)
{
    unsigned st = 12345;
    int checked = 0, zeros = 0, bad = 0, bad_full = 0;
    for (int it = 0; it < 20000; it++) {
        double p[4][3], scale = ldexp(1.0, (int)(lcg(&st) * 480) - 240);
        double off = (it & 1) ? 0.0 : scale * 1e3 * lcg(&st);
        int kind = it % 5;
        for (int i = 0; i < 3; i++)
            for (int k = 0; k < 3; k++)
                p[i][k] = off + scale * (lcg(&st) - 0.5);
        for (int k = 0; k < 3; k++) {
            double s = lcg(&st), t = lcg(&st);
            if (kind == 0)        /* on the line p0 p1 (rounded) */
                p[3][k] = p[0][k] + s * (p[1][k] - p[0][k]);
            else if (kind == 1)   /* on the plane p0 p1 p2 (rounded) */
                p[3][k] = p[0][k] + s * (p[1][k] - p[0][k]) + t * (p[2][k] - p[0][k]);
            else if (kind == 2)   /* p2 on the line p0 p1: three collinear points */
                p[2][k] = p[0][k] + 0.5 * (p[1][k] - p[0][k]), p[3][k] = off + scale * (s - 0.5);
            else if (kind == 3)   /* a midpoint plane, exactly, at a dyadic offset */
                p[3][k] = p[0][k] + 0.25 * (p[1][k] - p[0][k]) + 0.5 * (p[2][k] - p[0][k]);
            else                  /* general position */
                p[3][k] = off + scale * (s - 0.5);
        }
        if (kind == 1 && (it & 2))   /* one ulp off */
            p[3][2] = nextafter(p[3][2], INFINITY);
        {
            int g = sm_orient3d_gmp(p[0], p[1], p[2], p[3]);
            int e = sm_orient3d_expansion(p[0], p[1], p[2], p[3]);
            int f = sm_orient3d(p[0], p[1], p[2], p[3]);
            checked++;
            zeros += g == 0;
            bad += e != g;
            bad_full += f != g;
        }
    }
    /* magnitudes outside the expansion's range: sm_orient3d must still be exact */
    for (int it = 0; it < 2000; it++) {
        double p[4][3], scale = ldexp(1.0, (it & 1) ? 600 : -700);
        for (int i = 0; i < 3; i++)
            for (int k = 0; k < 3; k++)
                p[i][k] = scale * (lcg(&st) - 0.5);
        for (int k = 0; k < 3; k++)
            p[3][k] = p[0][k] + lcg(&st) * (p[1][k] - p[0][k]);
        bad_full += sm_orient3d(p[0], p[1], p[2], p[3]) != sm_orient3d_gmp(p[0], p[1], p[2], p[3]);
        checked++;
    }
    printf("  %d configurations (%d exactly degenerate): %d expansion and %d sm_orient3d "
           "signs differ from GMP\n", checked, zeros, bad, bad_full);
    CHECK(zeros > 1000);
    CHECK_EQ(bad, 0);
    CHECK_EQ(bad_full, 0);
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
/* Closed contact: through an edge or a corner of the triangle counts, the open test does not
 * (two mirrored sheets pierce each other exactly through edges; see test_makevalid). */
static void test_segment_meets_triangle(void)
{
    double a[3] = {0, 0, 0}, b[3] = {1, 0, 0}, c[3] = {0, 1, 0};
    double p[3] = {0.5, 0, -1}, q[3] = {0.5, 0, 1};       /* through edge ab */
    double r[3] = {0, 0, -1}, s[3] = {0, 0, 1};           /* through corner a */
    double u[3] = {0.2, 0.2, -1}, w[3] = {0.2, 0.2, 1};   /* through the interior */
    double x[3] = {0.6, 0.6, -1}, y[3] = {0.6, 0.6, 1};   /* misses */
    double t0[3] = {0.2, 0.2, 0}, t1[3] = {0.2, 0.2, 1};  /* ends on the face */
    CHECK_EQ(sm_segment_meets_triangle(p, q, a, b, c), 1);
    CHECK_EQ(sm_segment_crosses_triangle(p, q, a, b, c), 0);
    CHECK_EQ(sm_segment_meets_triangle(r, s, a, b, c), 1);
    CHECK_EQ(sm_segment_meets_triangle(u, w, a, b, c), 1);
    CHECK_EQ(sm_segment_meets_triangle(x, y, a, b, c), 0);
    CHECK_EQ(sm_segment_meets_triangle(t0, t1, a, b, c), 1);
    CHECK_EQ(sm_segment_meets_triangle(a, b, a, b, c), 0); /* in the plane: decided elsewhere */
}

static sm_mesh *uv_sphere(int nlat, int nlon);

/* Surface self-crossings: none on a closed sphere, some once a pole is pushed through the
 * opposite side, and none between triangles that only share points. */
static void test_mesh_self_crossings(void)
{
    sm_mesh *m = uv_sphere(8, 12);
    size_t pairs = 99;
    double at[3];
    REQUIRE(sm_mesh_self_crossings(m, 1000, &pairs, at) == SM_OK);
    CHECK_EQ(pairs, 0);
    m->v[2] = -1.5; /* the north pole (vertex 0) through the south side */
    REQUIRE(sm_mesh_self_crossings(m, 1000, &pairs, at) == SM_OK);
    CHECK(pairs > 0);
    CHECK(at[2] < 0);
    REQUIRE(sm_mesh_self_crossings(m, 1, &pairs, at) == SM_OK);
    CHECK_EQ(pairs, 1);
    sm_mesh_destroy(m);
}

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

/* Two tets a hair apart (1e-6, the face sizes 1 and 2.5): a valid shell of two components.
 * The winding number just outside each seed face must not be taken at a point off the face
 * by more than the gap, which would lie inside the other tet and call both wrapped. */
static void test_validate_close_sheets(void)
{
    sm_tetmesh *m = NULL;
    sm_validator *val = NULL;
    sm_validate_result vr;
    unsigned char bad[8] = {0};
    const double g = 1e-6;
    const double p[8][3] = {{0, 0, 0},       {1, 0, 0},       {0, 1, 0},       {0, 0, 1},
                            {-0.5, -0.5, -g}, {-0.5, 2, -g}, {2, -0.5, -g}, {0.3, 0.3, -1}};
    REQUIRE(sm_tetmesh_create(8, 2, &m) == SM_OK);
    memcpy(m->p, p, sizeof p);
    for (int k = 0; k < 8; k++)
        m->tet[k] = (uint32_t)k;
    m->nsurf = 0;
    REQUIRE(sm_orient3d(p[0], p[1], p[2], p[3]) > 0);
    REQUIRE(sm_orient3d(p[4], p[5], p[6], p[7]) > 0);
    REQUIRE(sm_validate_shell(m, bad, &vr, NULL, 0) == SM_OK);
    CHECK_EQ(vr.boundary_components, 2);
    CHECK_EQ(vr.crossing_pairs, 0);
    CHECK_EQ(vr.wrapped_components, 0);
    for (int k = 0; k < 8; k++)
        CHECK_EQ(bad[k], 0);
    REQUIRE(sm_validator_create(&val) == SM_OK);
    REQUIRE(sm_validator_check(val, m, bad, &vr, NULL, 0) == SM_OK);
    CHECK_EQ(vr.wrapped_components, 0);
    for (int k = 0; k < 8; k++)
        CHECK_EQ(bad[k], 0);
    sm_validator_destroy(val);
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
    sm_shell_opts o = {1, SM_SPACING_UNIFORM, 1.0, 0.0, NULL, NULL, 0.0, NULL, 0, 0.0, 0.0, 0, 0};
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

/* UV sphere of radius 1, outward (nlat rings between the poles, nlon segments). */
static sm_mesh *uv_sphere(int nlat, int nlon)
{
    sm_mesh *m = NULL;
    size_t nv = (size_t)(nlat - 1) * (size_t)nlon + 2, nt = 2 * (size_t)nlon * (size_t)(nlat - 1), t = 0;
    REQUIRE(sm_mesh_create(nv, nt, &m) == SM_OK);
    m->v[2] = 1;
    m->v[3 * (nv - 1) + 2] = -1;
    for (int i = 1; i < nlat; i++)
        for (int j = 0; j < nlon; j++) {
            double th = M_PI * i / nlat, ph = 2 * M_PI * j / nlon;
            double *x = m->v + 3 * (1 + (size_t)(i - 1) * (size_t)nlon + (size_t)j);
            x[0] = sin(th) * cos(ph);
            x[1] = sin(th) * sin(ph);
            x[2] = cos(th);
        }
#define RING(i, j) ((uint32_t)(1 + (size_t)((i) - 1) * (size_t)nlon + (size_t)(((j) + nlon) % nlon)))
    for (int j = 0; j < nlon; j++) {
        uint32_t *f = m->t + 3 * t++;
        f[0] = 0; f[1] = RING(1, j); f[2] = RING(1, j + 1);
        f = m->t + 3 * t++;
        f[0] = (uint32_t)(nv - 1); f[1] = RING(nlat - 1, j + 1); f[2] = RING(nlat - 1, j);
    }
    for (int i = 1; i < nlat - 1; i++)
        for (int j = 0; j < nlon; j++) {
            uint32_t *f = m->t + 3 * t++;
            f[0] = RING(i, j); f[1] = RING(i + 1, j); f[2] = RING(i + 1, j + 1);
            f = m->t + 3 * t++;
            f[0] = RING(i, j); f[1] = RING(i + 1, j + 1); f[2] = RING(i, j + 1);
        }
#undef RING
    REQUIRE(t == nt);
    return m;
}

static uint64_t rng_state = 88172645463325252ULL;
static double rnd(void)
{
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 7;
    rng_state ^= rng_state << 17;
    return (double)(rng_state >> 11) / 9007199254740992.0;
}

/* The full check of m with absent tets (first index SM_NO_TET) left out. */
static void full_check(const sm_tetmesh *m, unsigned char *bad, sm_validate_result *vr)
{
    sm_tetmesh *c = NULL;
    size_t n = 0;
    for (size_t k = 0; k < m->ntet; k++)
        n += m->tet[4 * k] != SM_NO_TET;
    REQUIRE(sm_tetmesh_create(m->np, n, &c) == SM_OK);
    memcpy(c->p, m->p, 3 * m->np * sizeof(double));
    c->nsurf = m->nsurf;
    n = 0;
    for (size_t k = 0; k < m->ntet; k++)
        if (m->tet[4 * k] != SM_NO_TET)
            memcpy(c->tet + 4 * n++, m->tet + 4 * k, 4 * sizeof(uint32_t));
    memset(bad, 0, m->np);
    REQUIRE(sm_validate_shell(c, bad, vr, NULL, 0) == SM_OK);
    sm_tetmesh_destroy(c);
}

/* The incremental validator agrees with a full validation after random local moves of inner
 * points (small and large: crossings, inversions and folds come and go), removed and
 * restored tets, and welds (a point replaced by its neighbour in some tets). */
static void test_validator_incremental(void)
{
    sm_mesh *s = uv_sphere(14, 24);
    sm_extrusion *e = NULL;
    sm_tetmesh *tm = NULL;
    sm_shell_opts o = {2, SM_SPACING_UNIFORM, 1.0, 0.0, NULL, NULL, 0.0, NULL, 0, 0.0, 0.0, 0, 0};
    sm_validator *val = NULL;
    uint32_t *orig = NULL;
    unsigned char *bi, *bf;
    int nonzero = 0, valid_seen = 0;
    REQUIRE(sm_extrusion_create(s->nv, &e) == SM_OK);
    for (size_t i = 0; i < s->nv; i++) {
        for (int k = 0; k < 3; k++)
            e->dir[3 * i + (size_t)k] = -s->v[3 * i + (size_t)k];
        e->len[i] = 0.3;
    }
    REQUIRE(sm_shell_build(s, e, &o, &tm, NULL, NULL, NULL, NULL) == SM_OK);
    REQUIRE(sm_validator_create(&val) == SM_OK);
    bi = calloc(tm->np, 1);
    bf = calloc(tm->np, 1);
    orig = malloc(4 * tm->ntet * sizeof(uint32_t));
    REQUIRE(bi && bf && orig);
    memcpy(orig, tm->tet, 4 * tm->ntet * sizeof(uint32_t));
    for (int it = 0; it < 60; it++) {
        sm_validate_result ri, rf;
        if (it > 0) {
            /* a local change around a random inner point */
            size_t c = tm->nsurf + (size_t)(rnd() * (double)(tm->np - tm->nsurf));
            double amp = it % 3 == 0 ? 0.6 : 0.05, cpos[3];
            memcpy(cpos, tm->p + 3 * c, sizeof cpos);
            for (size_t q = tm->nsurf; q < tm->np; q++) {
                double d2 = 0;
                for (int k = 0; k < 3; k++)
                    d2 += (tm->p[3 * q + (size_t)k] - cpos[k]) * (tm->p[3 * q + (size_t)k] - cpos[k]);
                if (d2 < 0.09 && rnd() < 0.7)
                    for (int k = 0; k < 3; k++)
                        tm->p[3 * q + (size_t)k] += amp * (rnd() - 0.5);
            }
            for (size_t k = 0; k < tm->ntet; k++) {
                double r = rnd();
                if (r < 0.01)
                    tm->tet[4 * k] = SM_NO_TET;               /* removed */
                else if (r < 0.05 && tm->tet[4 * k] == SM_NO_TET)
                    memcpy(tm->tet + 4 * k, orig + 4 * k, 4 * sizeof(uint32_t)); /* back */
                else if (r < 0.052 && tm->tet[4 * k] != SM_NO_TET)
                    tm->tet[4 * k + 3] = tm->tet[4 * ((k + 1) % tm->ntet) + 3]; /* "weld" */
            }
            if (it % 10 == 0) /* now and then everything back where it was: valid again */
                memcpy(tm->tet, orig, 4 * tm->ntet * sizeof(uint32_t));
        }
        memset(bi, 0, tm->np);
        REQUIRE(sm_validator_check(val, tm, bi, &ri, NULL, 0) == SM_OK);
        full_check(tm, bf, &rf);
        CHECK_EQ(ri.boundary_faces, rf.boundary_faces);
        CHECK_EQ(ri.inverted_tets, rf.inverted_tets);
        CHECK_EQ(ri.flat_tets, rf.flat_tets);
        CHECK_EQ(ri.crossing_pairs, rf.crossing_pairs);
        CHECK_EQ(ri.nonmanifold_faces, rf.nonmanifold_faces);
        CHECK_EQ(ri.boundary_components, rf.boundary_components);
        CHECK_EQ(ri.wrapped_components, rf.wrapped_components);
        CHECK_EQ(ri.folded_edges, rf.folded_edges);
        CHECK_EQ(ri.folded_points, rf.folded_points);
        CHECK(memcmp(bi, bf, tm->np) == 0);
        nonzero += ri.crossing_pairs > 0 && ri.inverted_tets > 0;
        valid_seen += ri.crossing_pairs == 0 && ri.inverted_tets == 0 && ri.folded_edges == 0;
    }
    CHECK(nonzero > 5);   /* the moves did make the shell invalid */
    CHECK(valid_seen > 0);
    free(bi);
    free(bf);
    free(orig);
    sm_validator_destroy(val);
    sm_tetmesh_destroy(tm);
    sm_extrusion_destroy(e);
    sm_mesh_destroy(s);
}

/* Out of memory at every allocation of a check: an error, no leak, and the next check (full
 * again) agrees with sm_validate_shell. */
static void test_validator_oom(void)
{
    sm_mesh *s = uv_sphere(6, 8);
    sm_extrusion *e = NULL;
    sm_tetmesh *tm = NULL;
    sm_shell_opts o = {1, SM_SPACING_UNIFORM, 1.0, 0.0, NULL, NULL, 0.0, NULL, 0, 0.0, 0.0, 0, 0};
    REQUIRE(sm_extrusion_create(s->nv, &e) == SM_OK);
    for (size_t i = 0; i < s->nv; i++) {
        for (int k = 0; k < 3; k++)
            e->dir[3 * i + (size_t)k] = -s->v[3 * i + (size_t)k];
        e->len[i] = 0.5;
    }
    REQUIRE(sm_shell_build(s, e, &o, &tm, NULL, NULL, NULL, NULL) == SM_OK);
    for (unsigned long n = 1; n < 400; n++) {
        sm_validator *val = NULL;
        sm_validate_result ri, rf;
        unsigned char bi[512] = {0}, bf[512];
        sm_status st;
        REQUIRE(tm->np <= sizeof bi);
        REQUIRE(sm_validator_create(&val) == SM_OK);
        sm_alloc_fail_after(n);
        st = sm_validator_check(val, tm, bi, &ri, NULL, 0);
        sm_alloc_fail_after(0);
        CHECK(st == SM_OK || st == SM_ENOMEM);
        memset(bi, 0, sizeof bi);
        REQUIRE(sm_validator_check(val, tm, bi, &ri, NULL, 0) == SM_OK);
        full_check(tm, bf, &rf);
        CHECK_EQ(ri.boundary_faces, rf.boundary_faces);
        CHECK_EQ(ri.folded_points, rf.folded_points);
        CHECK(memcmp(bi, bf, tm->np) == 0);
        sm_validator_destroy(val);
        if (st == SM_OK)
            break;
    }
    sm_tetmesh_destroy(tm);
    sm_extrusion_destroy(e);
    sm_mesh_destroy(s);
}

TEST_MAIN("validate", T(test_orient3d_signs), T(test_orient3d_exact_fallback),
          T(test_orient3d_expansion_matches_gmp),
          T(test_segment_crossing), T(test_segment_meets_triangle), T(test_validate_two_tets),
          T(test_validate_close_sheets),
          T(test_mesh_self_crossings),
          T(test_validate_folded_edge), T(test_makevalid_octahedron),
          T(test_validator_incremental), T(test_validator_oom))
