/* shellmesh: tests of core/repair.c: every defect on its own (status, warning code, count,
 * first index), orientation fixes, nesting, welding, the bunny, and fault injection. */
#include "check.h"
#include "core/alloc.h"
#include "core/mesh.h"
#include "core/repair.h"

#include <stdint.h>

/* Unit cube [0,1]^3, vertex i at (i & 1, i >> 1 & 1, i >> 2 & 1), outward. */
static const uint32_t cube_t[36] = {0, 2, 1, 1, 2, 3, 4, 5, 6, 5, 7, 6, 0, 1, 4, 1, 5, 4,
                                    2, 6, 3, 3, 6, 7, 0, 4, 2, 2, 4, 6, 1, 3, 5, 3, 7, 5};

static sm_mesh *mesh_new(size_t nv, size_t nt)
{
    sm_mesh *m = NULL;
    REQUIRE(sm_mesh_create(nv, nt, &m) == SM_OK);
    return m;
}

static void cube_vertex(int i, double ox, double oy, double oz, double s, double *p)
{
    p[0] = ox + s * (i & 1);
    p[1] = oy + s * (i >> 1 & 1);
    p[2] = oz + s * (i >> 2 & 1);
}

/* A cube with `extra_v` spare vertices and `extra_t` spare (zero) triangles at the end. */
static sm_mesh *cube_mesh(size_t extra_v, size_t extra_t)
{
    sm_mesh *m = mesh_new(8 + extra_v, 12 + extra_t);
    for (int i = 0; i < 8; i++)
        cube_vertex(i, 0, 0, 0, 1, m->v + 3 * i);
    memcpy(m->t, cube_t, sizeof cube_t);
    return m;
}

static void flip_tri(sm_mesh *m, size_t t)
{
    uint32_t x = m->t[3 * t + 1];
    m->t[3 * t + 1] = m->t[3 * t + 2];
    m->t[3 * t + 2] = x;
}

/* UV sphere: 2 + (nlat - 1) nlon vertices, 2 nlon (nlat - 1) triangles, outward. */
static void sphere_into(sm_mesh *m, size_t v0, size_t t0, const double *c, double r, int nlat,
                        int nlon, int inward)
{
    size_t nv = 2 + (size_t)(nlat - 1) * (size_t)nlon, t = t0;
    uint32_t np = (uint32_t)v0, sp = (uint32_t)(v0 + nv - 1);
    double *v = m->v + 3 * v0;
    v[0] = c[0], v[1] = c[1], v[2] = c[2] + r;
    for (int i = 1; i < nlat; i++)
        for (int j = 0; j < nlon; j++) {
            double th = M_PI * i / nlat, ph = 2 * M_PI * j / nlon;
            double *p = v + 3 * (1 + (size_t)(i - 1) * (size_t)nlon + (size_t)j);
            p[0] = c[0] + r * sin(th) * cos(ph);
            p[1] = c[1] + r * sin(th) * sin(ph);
            p[2] = c[2] + r * cos(th);
        }
    v += 3 * (nv - 1);
    v[0] = c[0], v[1] = c[1], v[2] = c[2] - r;
#define RING(i, j) ((uint32_t)(v0 + 1 + (size_t)((i) - 1) * (size_t)nlon + (size_t)((j) % nlon)))
    for (int j = 0; j < nlon; j++) {
        uint32_t tri[3] = {np, RING(1, j), RING(1, j + 1)};
        memcpy(m->t + 3 * t++, tri, sizeof tri);
    }
    for (int i = 1; i < nlat - 1; i++)
        for (int j = 0; j < nlon; j++) {
            uint32_t a = RING(i, j), b = RING(i, j + 1), cc = RING(i + 1, j);
            uint32_t d = RING(i + 1, j + 1);
            uint32_t q[6] = {a, cc, b, b, cc, d};
            memcpy(m->t + 3 * t, q, sizeof q);
            t += 2;
        }
    for (int j = 0; j < nlon; j++) {
        uint32_t tri[3] = {RING(nlat - 1, j), sp, RING(nlat - 1, j + 1)};
        memcpy(m->t + 3 * t++, tri, sizeof tri);
    }
#undef RING
    /* The construction above is outward (counter-clockwise seen from outside). */
    for (size_t i = t0; i < t; i++)
        if (inward)
            flip_tri(m, i);
}

static size_t sphere_nv(int nlat, int nlon) { return 2 + (size_t)(nlat - 1) * (size_t)nlon; }
static size_t sphere_nt(int nlat, int nlon) { return 2 * (size_t)nlon * (size_t)(nlat - 1); }

static sm_mesh *sphere_mesh(double r, int nlat, int nlon, int inward)
{
    static const double c0[3] = {0.1, -0.2, 0.3};
    sm_mesh *m = mesh_new(sphere_nv(nlat, nlon), sphere_nt(nlat, nlon));
    sphere_into(m, 0, 0, c0, r, nlat, nlon, inward);
    return m;
}

static const sm_warning *find_warning(const sm_report *r, const char *code)
{
    for (size_t i = 0; i < r->nwarnings; i++)
        if (strcmp(r->warnings[i].code, code) == 0)
            return &r->warnings[i];
    return NULL;
}

static int same_mesh(const sm_mesh *a, const sm_mesh *b)
{
    return a->nv == b->nv && a->nt == b->nt &&
           memcmp(a->v, b->v, a->nv * 3 * sizeof(double)) == 0 &&
           memcmp(a->t, b->t, a->nt * 3 * sizeof(uint32_t)) == 0;
}

/* Every edge used exactly twice, in opposite directions (brute force, small meshes). */
static int consistently_closed(const sm_mesh *m)
{
    for (size_t i = 0; i < 3 * m->nt; i++) {
        uint32_t a = m->t[i], b = m->t[i % 3 == 2 ? i - 2 : i + 1];
        int fwd = 0, rev = 0;
        for (size_t j = 0; j < 3 * m->nt; j++) {
            uint32_t c = m->t[j], d = m->t[j % 3 == 2 ? j - 2 : j + 1];
            fwd += c == a && d == b;
            rev += c == b && d == a;
        }
        if (fwd != 1 || rev != 1)
            return 0;
    }
    return 1;
}

static sm_status run(sm_mesh *m, const sm_repair_opts *o, sm_repair_stats *st, sm_report *r)
{
    sm_report_init(r);
    memset(st, 0xab, sizeof *st);
    return sm_repair(m, o, st, r);
}

/* ---- input validation ---------------------------------------------------------------- */

static void test_empty(void)
{
    sm_report r;
    sm_repair_stats st;
    sm_mesh *m = mesh_new(0, 0);
    CHECK_EQ(run(m, NULL, &st, &r), SM_EEMPTY);
    CHECK_STR(r.error, "the mesh is empty: 0 vertices and 0 triangles");
    sm_mesh_destroy(m);
    m = mesh_new(5, 0);
    CHECK_EQ(run(m, NULL, &st, &r), SM_EEMPTY);
    CHECK_EQ(m->nv, 5);
    sm_mesh_destroy(m);
    CHECK_EQ(sm_repair(NULL, NULL, NULL, NULL), SM_EINVAL);
}

static void test_nonfinite(void)
{
    sm_report r;
    sm_repair_stats st;
    sm_mesh *m = cube_mesh(12, 0), *orig = NULL;
    m->v[3 * 17] = NAN;
    m->v[3 * 18 + 1] = INFINITY;
    m->v[3 * 19 + 2] = -INFINITY;
    m->v[3 * 19] = NAN;
    REQUIRE(sm_mesh_clone(m, &orig) == SM_OK);
    CHECK_EQ(run(m, NULL, &st, &r), SM_ENONFINITE);
    CHECK_STR(r.error, "vertex 17 has a non-finite coordinate (x = nan); 3 vertices affected");
    CHECK(same_mesh(m, orig));
    m->v[3 * 17] = 0.0;
    m->v[3 * 19] = 0.0;
    m->v[3 * 19 + 2] = 0.0;
    CHECK_EQ(run(m, NULL, &st, &r), SM_ENONFINITE);
    CHECK_STR(r.error, "vertex 18 has a non-finite coordinate (y = inf); 1 vertex affected");
    sm_mesh_destroy(m);
    sm_mesh_destroy(orig);
}

static void test_index(void)
{
    sm_report r;
    sm_repair_stats st;
    sm_mesh *m = cube_mesh(392, 0), *orig = NULL;
    m->t[3 * 5 + 1] = 900;
    m->t[3 * 9 + 2] = 400;
    REQUIRE(sm_mesh_clone(m, &orig) == SM_OK);
    CHECK_EQ(run(m, NULL, &st, &r), SM_EINDEX);
    CHECK_STR(r.error, "triangle 5 references vertex 900 but the mesh has 400 vertices; "
                       "2 triangles affected");
    CHECK(same_mesh(m, orig));
    sm_mesh_destroy(m);
    sm_mesh_destroy(orig);
}

static void test_bad_options(void)
{
    sm_report r;
    sm_repair_stats st;
    sm_repair_opts o;
    sm_mesh *m = cube_mesh(0, 0);
    sm_repair_opts_default(&o);
    o.weld_tol = -1;
    CHECK_EQ(run(m, &o, &st, &r), SM_EINVAL);
    sm_repair_opts_default(&o);
    o.min_area_rel = NAN;
    CHECK_EQ(run(m, &o, &st, &r), SM_EINVAL);
    CHECK(strstr(r.error, "min_area_rel = nan") != NULL);
    sm_repair_opts_default(&o);
    o.weld_tol = 2.0;
    CHECK_EQ(run(m, &o, &st, &r), SM_EINVAL);
    CHECK_STR(r.error, "repair options out of range: weld_tol = 2 must be in [0, 1] and "
                       "min_area_rel = 1e-14 finite and >= 0");
    o.weld_tol = 1.0; /* legal: everything within the diagonal welds into one vertex */
    CHECK_EQ(run(m, &o, &st, &r), SM_EDEGENERATE);
    CHECK(st.welded_vertices >= 6); /* vertex 7 sits at exactly the tolerance */
    CHECK_EQ(st.degenerate_triangles, 12);
    sm_mesh_destroy(m);
}

/* ---- clean input --------------------------------------------------------------------- */

static void test_clean_cube_untouched(void)
{
    sm_report r;
    sm_repair_stats st;
    sm_mesh *m = cube_mesh(0, 0), *orig = NULL;
    REQUIRE(sm_mesh_clone(m, &orig) == SM_OK);
    CHECK_EQ(run(m, NULL, &st, &r), SM_OK);
    CHECK_STR(r.error, "");
    CHECK_EQ(r.nwarnings, 0);
    CHECK(same_mesh(m, orig));
    CHECK_EQ(st.welded_vertices, 0);
    CHECK_EQ(st.unused_vertices, 0);
    CHECK_EQ(st.degenerate_triangles, 0);
    CHECK_EQ(st.duplicate_triangles, 0);
    CHECK_EQ(st.flipped_triangles, 0);
    CHECK_EQ(st.components, 1);
    CHECK_EQ(st.inverted_components, 0);
    CHECK_EQ(st.boundary_edges, 0);
    CHECK_EQ(st.nonmanifold_edges, 0);
    CHECK_EQ(st.closed, 1);
    sm_mesh_destroy(m);
    sm_mesh_destroy(orig);
}

/* ---- welding ------------------------------------------------------------------------- */

/* STL-like soup: 36 separate vertices, each corner jittered by < tol / 3. */
static sm_mesh *cube_soup(double jitter)
{
    sm_mesh *m = mesh_new(36, 12);
    uint32_t seed = 12345;
    for (size_t i = 0; i < 36; i++) {
        cube_vertex((int)cube_t[i], 0, 0, 0, 1, m->v + 3 * i);
        for (int k = 0; k < 3; k++) {
            seed = seed * 1664525u + 1013904223u;
            m->v[3 * i + (size_t)k] += jitter * ((double)(seed >> 8) / 16777216.0 - 0.5);
        }
        m->t[i] = (uint32_t)i;
    }
    return m;
}

static void test_weld_soup(void)
{
    sm_report r;
    sm_repair_stats st;
    const sm_warning *w;
    sm_mesh *m = cube_soup(1e-10);
    CHECK_EQ(run(m, NULL, &st, &r), SM_OK);
    CHECK_EQ(m->nv, 8);
    CHECK_EQ(m->nt, 12);
    CHECK_EQ(st.welded_vertices, 28);
    CHECK_EQ(st.unused_vertices, 0);
    CHECK_EQ(st.closed, 1);
    CHECK(consistently_closed(m));
    CHECK_NEAR(sm_mesh_volume(m), 1.0, 1e-8);
    w = find_warning(&r, "welded_vertices");
    REQUIRE(w != NULL);
    CHECK_EQ(w->count, 28);
    CHECK_EQ(w->first, 3); /* soup vertex 3 is cube vertex 1 again, first seen as vertex 2 */
    CHECK(strstr(w->message, "first: vertex 3 onto vertex 2") != NULL);
    CHECK_EQ(r.nwarnings, 1);
    sm_mesh_destroy(m);
}

static void test_weld_exact(void)
{
    sm_report r;
    sm_repair_stats st;
    sm_repair_opts o;
    sm_mesh *m = cube_soup(0.0);
    sm_repair_opts_default(&o);
    o.weld_tol = 0.0;
    CHECK_EQ(run(m, &o, &st, &r), SM_OK);
    CHECK_EQ(m->nv, 8);
    CHECK_EQ(st.welded_vertices, 28);
    sm_mesh_destroy(m);
    /* exact mode does not weld a jittered soup: every edge is a boundary edge */
    m = cube_soup(1e-10);
    CHECK_EQ(run(m, &o, &st, &r), SM_EOPEN);
    CHECK_EQ(st.welded_vertices, 0);
    CHECK_EQ(st.boundary_edges, 36);
    CHECK_EQ(m->nv, 36);
    sm_mesh_destroy(m);
}

/* A vertex copy displaced by delta along x replaces vertex 0 in triangle 0. */
static void test_weld_tolerance(void)
{
    sm_report r;
    sm_repair_stats st;
    sm_repair_opts o;
    double tol = 1e-9 * sqrt(3.0);
    sm_mesh *m = cube_mesh(1, 0);
    sm_repair_opts_default(&o);
    m->t[0] = 8;
    m->v[24] = 0.6 * tol;
    CHECK_EQ(run(m, &o, &st, &r), SM_OK);
    CHECK_EQ(st.welded_vertices, 1);
    CHECK_EQ(m->nv, 8);
    CHECK_EQ(find_warning(&r, "welded_vertices")->first, 8);
    sm_mesh_destroy(m);

    m = cube_mesh(1, 0);
    m->t[0] = 8;
    m->v[24] = 1.5 * tol;
    CHECK_EQ(run(m, &o, &st, &r), SM_EOPEN);
    CHECK_EQ(st.welded_vertices, 0);
    CHECK_EQ(st.boundary_edges, 4); /* triangle 0's two edges at the copy, twice */
    /* the bigger tolerance welds it */
    o.weld_tol = 1e-6;
    CHECK_EQ(run(m, &o, &st, &r), SM_OK);
    CHECK_EQ(st.welded_vertices, 1);
    sm_mesh_destroy(m);
}

/* A fine sphere as a soup of separate, jittered vertices welds back to the original
 * vertex count; cell boundaries are crossed thousands of times. */
static void test_weld_sphere_soup(void)
{
    sm_report r;
    sm_repair_stats st;
    sm_mesh *s = sphere_mesh(1.0, 30, 60, 0), *m = mesh_new(3 * s->nt, s->nt);
    uint32_t seed = 7;
    double tol = 1e-9 * 2.0 * sqrt(3.0) * 0.99;   /* the soup's bbox diagonal is ~2 sqrt 3 */
    for (size_t i = 0; i < 3 * s->nt; i++) {
        memcpy(m->v + 3 * i, s->v + 3 * (size_t)s->t[i], 3 * sizeof(double));
        for (int k = 0; k < 3; k++) {
            seed = seed * 1664525u + 1013904223u;
            m->v[3 * i + (size_t)k] += 0.5 * tol * ((double)(seed >> 8) / 16777216.0 - 0.5);
        }
        m->t[i] = (uint32_t)i;
    }
    CHECK_EQ(run(m, NULL, &st, &r), SM_OK);
    CHECK_EQ(m->nv, s->nv);
    CHECK_EQ(m->nt, s->nt);
    CHECK_EQ(st.welded_vertices, 3 * s->nt - s->nv);
    CHECK_EQ(st.closed, 1);
    CHECK_NEAR(sm_mesh_volume(m), sm_mesh_volume(s), 1e-6);
    sm_mesh_destroy(m);
    sm_mesh_destroy(s);
}

/* ---- triangles ----------------------------------------------------------------------- */

static void test_degenerate_repeated(void)
{
    sm_report r;
    sm_repair_stats st;
    const sm_warning *w;
    sm_mesh *m = cube_mesh(0, 3);
    uint32_t extra[9] = {0, 0, 1, 2, 5, 2, 7, 7, 7};
    memcpy(m->t + 36, extra, sizeof extra);
    CHECK_EQ(run(m, NULL, &st, &r), SM_OK);
    CHECK_EQ(m->nt, 12);
    CHECK_EQ(st.degenerate_triangles, 3);
    w = find_warning(&r, "degenerate_triangles");
    REQUIRE(w != NULL);
    CHECK_EQ(w->count, 3);
    CHECK_EQ(w->first, 12);
    CHECK(strstr(w->message, "3 with a repeated vertex") != NULL);
    CHECK_EQ(r.nwarnings, 1);
    CHECK(consistently_closed(m));
    sm_mesh_destroy(m);
}

/* Welding can make a triangle degenerate: vertex 8 is a copy of vertex 1. */
static void test_degenerate_after_weld(void)
{
    sm_report r;
    sm_repair_stats st;
    sm_mesh *m = cube_mesh(1, 1);
    uint32_t extra[3] = {1, 8, 3};
    cube_vertex(1, 0, 0, 0, 1, m->v + 24);
    memcpy(m->t + 36, extra, sizeof extra);
    CHECK_EQ(run(m, NULL, &st, &r), SM_OK);
    CHECK_EQ(st.welded_vertices, 1);
    CHECK_EQ(st.degenerate_triangles, 1);
    CHECK_EQ(find_warning(&r, "degenerate_triangles")->first, 12);
    CHECK_EQ(m->nv, 8);
    CHECK_EQ(m->nt, 12);
    sm_mesh_destroy(m);
}

static void test_degenerate_area(void)
{
    sm_report r;
    sm_repair_stats st;
    sm_repair_opts o;
    const sm_warning *w;
    /* diag^2 = 3, so the default threshold is an area of 3e-14. Triangle 0 (area 5e-14) is
     * kept, triangle 1 (collinear, area 0) and triangle 2 (area 5e-15) are degenerate; the
     * cube follows as triangles 3 .. 14. Every vertex is far (> tol) from every other. */
    static const double v[21] = {0.2, 0.2, 0.2, 0.4, 0.2, 0.2, 0.3, 0.2 + 5e-13, 0.2,
                                 0.5, 0.5, 0.5, 0.6, 0.5, 0.5, 0.8, 0.5, 0.5,
                                 0.7, 0.5 + 1e-13, 0.5};
    static const uint32_t tri[9] = {8, 9, 10, 11, 12, 13, 14, 12, 11};
    sm_mesh *m = mesh_new(15, 15), *orig = NULL;
    for (int i = 0; i < 8; i++)
        cube_vertex(i, 0, 0, 0, 1, m->v + 3 * i);
    memcpy(m->v + 24, v, sizeof v);
    memcpy(m->t, tri, sizeof tri);
    memcpy(m->t + 9, cube_t, sizeof cube_t);
    sm_repair_opts_default(&o);
    o.allow_open = 1;
    REQUIRE(sm_mesh_clone(m, &orig) == SM_OK);
    CHECK_EQ(run(m, &o, &st, &r), SM_OK);
    CHECK_EQ(st.degenerate_triangles, 2);
    w = find_warning(&r, "degenerate_triangles");
    REQUIRE(w != NULL);
    CHECK_EQ(w->count, 2);
    CHECK_EQ(w->first, 1);
    CHECK(strstr(w->message, "0 with a repeated vertex after welding, 2 with area below") != NULL);
    CHECK_EQ(m->nt, 13);             /* the cube and the small triangle */
    CHECK_EQ(st.unused_vertices, 4); /* 11, 12, 13, 14 */
    CHECK_EQ(find_warning(&r, "unused_vertices")->first, 11);
    CHECK_EQ(st.boundary_edges, 3);
    CHECK_EQ(st.components, 2);
    sm_mesh_destroy(m);

    /* min_area_rel = 0 keeps the 5e-15 sliver but still drops the exactly flat one */
    o.min_area_rel = 0.0;
    CHECK_EQ(run(orig, &o, &st, &r), SM_OK);
    CHECK_EQ(st.degenerate_triangles, 1);
    CHECK_EQ(find_warning(&r, "degenerate_triangles")->first, 1);
    CHECK_EQ(orig->nt, 14);
    sm_mesh_destroy(orig);
}

/* A closed tetrahedron whose edge (0, 1) carries a vertex 4 on it: one side is split at 4,
 * the other side keeps the whole edge, and the zero-area cap (0, 4, 1) closes the gap (as a
 * CAD export leaves a vertex on a fan's edge). Removing the cap would open the surface; it is
 * flipped into its neighbour instead: the same solid, closed, no triangle removed. */
static void test_degenerate_cap_flipped(void)
{
    sm_report r;
    sm_repair_stats st;
    const sm_warning *w;
    static const double v[15] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0.5, 0, 0};
    static const uint32_t tri[18] = {0, 2, 4, 4, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3, 0, 4, 1};
    sm_mesh *m = mesh_new(5, 6);
    memcpy(m->v, v, sizeof v);
    memcpy(m->t, tri, sizeof tri);
    CHECK_EQ(run(m, NULL, &st, &r), SM_OK);
    CHECK_EQ(st.degenerate_flips, 1);
    CHECK_EQ(st.degenerate_triangles, 0);
    CHECK_EQ(st.closed, 1);
    CHECK_EQ(m->nt, 6);
    CHECK_NEAR(sm_mesh_volume(m), 1.0 / 6.0, 1e-12);
    CHECK(consistently_closed(m));
    w = find_warning(&r, "degenerate_flips");
    REQUIRE(w != NULL);
    CHECK_EQ(w->count, 1);
    CHECK(find_warning(&r, "degenerate_triangles") == NULL);
    for (size_t t = 0; t < m->nt; t++) {
        double e1[3], e2[3], n[3];
        const double *a = m->v + 3 * (size_t)m->t[3 * t];
        for (int k = 0; k < 3; k++) {
            e1[k] = m->v[3 * (size_t)m->t[3 * t + 1] + (size_t)k] - a[k];
            e2[k] = m->v[3 * (size_t)m->t[3 * t + 2] + (size_t)k] - a[k];
        }
        n[0] = e1[1] * e2[2] - e1[2] * e2[1];
        n[1] = e1[2] * e2[0] - e1[0] * e2[2];
        n[2] = e1[0] * e2[1] - e1[1] * e2[0];
        CHECK(n[0] * n[0] + n[1] * n[1] + n[2] * n[2] > 1e-6); /* every triangle has area */
    }
    sm_mesh_destroy(m);
}

static void test_all_degenerate(void)
{
    sm_report r;
    sm_repair_stats st;
    sm_mesh *m = mesh_new(3, 2), *orig = NULL;
    uint32_t t[6] = {0, 1, 2, 1, 1, 0};
    double v[9] = {0, 0, 0, 1, 0, 0, 2, 0, 0};
    memcpy(m->v, v, sizeof v);
    memcpy(m->t, t, sizeof t);
    REQUIRE(sm_mesh_clone(m, &orig) == SM_OK);
    CHECK_EQ(run(m, NULL, &st, &r), SM_EDEGENERATE);
    CHECK_STR(r.error, "no triangle is left: all 2 triangles are degenerate, duplicates or "
                       "internal double walls");
    CHECK_EQ(st.degenerate_triangles, 2);
    CHECK(same_mesh(m, orig));
    sm_mesh_destroy(m);
    sm_mesh_destroy(orig);
}

static void test_duplicate_same_orientation(void)
{
    sm_report r;
    sm_repair_stats st;
    const sm_warning *w;
    sm_mesh *m = cube_mesh(0, 2);
    uint32_t extra[6] = {5, 4, 1, 6, 5, 7}; /* rotations of triangles 5 and 3 */
    memcpy(m->t + 36, extra, sizeof extra);
    CHECK_EQ(run(m, NULL, &st, &r), SM_OK);
    CHECK_EQ(st.duplicate_triangles, 2);
    w = find_warning(&r, "duplicate_triangles");
    REQUIRE(w != NULL);
    CHECK_EQ(w->count, 2);
    CHECK_EQ(w->first, 12);
    CHECK(find_warning(&r, "double_walls") == NULL);
    CHECK_EQ(m->nt, 12);
    CHECK(consistently_closed(m));
    CHECK_NEAR(sm_mesh_volume(m), 1.0, 1e-12);
    sm_mesh_destroy(m);
}

/* Two unit cubes glued face to face, each with its own copy of the shared face (opposite
 * orientations): the double wall is removed and a closed 2x1x1 box remains. */
static void test_double_wall(void)
{
    sm_report r;
    sm_repair_stats st;
    const sm_warning *w;
    sm_mesh *m = mesh_new(12, 24);
    uint32_t map[8];
    for (int i = 0; i < 8; i++)
        cube_vertex(i, 0, 0, 0, 1, m->v + 3 * i);
    for (int i = 0; i < 8; i++) {
        /* second cube: local vertex i at (1 + x, y, z); x = 0 ones are the first's x = 1 */
        if ((i & 1) == 0)
            map[i] = (uint32_t)(i | 1);
        else {
            map[i] = (uint32_t)(8 + (i >> 1));
            cube_vertex(i, 1, 0, 0, 1, m->v + 3 * map[i]);
        }
    }
    memcpy(m->t, cube_t, sizeof cube_t);
    for (int i = 0; i < 36; i++)
        m->t[36 + i] = map[cube_t[i]];
    CHECK_EQ(run(m, NULL, &st, &r), SM_OK);
    CHECK_EQ(st.duplicate_triangles, 4);
    w = find_warning(&r, "double_walls");
    REQUIRE(w != NULL);
    CHECK_EQ(w->count, 4);
    CHECK_EQ(w->first, 10);   /* the first cube's x = 1 face */
    CHECK(find_warning(&r, "duplicate_triangles") == NULL);
    CHECK_EQ(m->nt, 20);
    CHECK_EQ(m->nv, 12);
    CHECK_EQ(st.closed, 1);
    CHECK_EQ(st.components, 1);
    CHECK(consistently_closed(m));
    CHECK_NEAR(sm_mesh_volume(m), 2.0, 1e-12);
    sm_mesh_destroy(m);
}

/* ---- vertices ------------------------------------------------------------------------ */

static void test_unused_vertices(void)
{
    sm_report r;
    sm_repair_stats st;
    const sm_warning *w;
    sm_mesh *m = mesh_new(11, 12);
    /* vertex 0 and 5 and 10 are unused; cube vertex i sits at index map(i) */
    uint32_t map[8] = {1, 2, 3, 4, 6, 7, 8, 9};
    for (int i = 0; i < 11; i++)
        m->v[3 * i] = m->v[3 * i + 1] = m->v[3 * i + 2] = 50.0 + i;
    for (int i = 0; i < 8; i++)
        cube_vertex(i, 0, 0, 0, 1, m->v + 3 * map[i]);
    for (int i = 0; i < 36; i++)
        m->t[i] = map[cube_t[i]];
    CHECK_EQ(run(m, NULL, &st, &r), SM_OK);
    CHECK_EQ(st.unused_vertices, 3);
    w = find_warning(&r, "unused_vertices");
    REQUIRE(w != NULL);
    CHECK_EQ(w->count, 3);
    CHECK_EQ(w->first, 0);
    CHECK_EQ(m->nv, 8);
    /* renumbered in input order: the result is exactly the reference cube */
    CHECK(memcmp(m->t, cube_t, sizeof cube_t) == 0);
    for (int i = 0; i < 8; i++) {
        double p[3];
        cube_vertex(i, 0, 0, 0, 1, p);
        CHECK(memcmp(m->v + 3 * i, p, sizeof p) == 0);
    }
    sm_mesh_destroy(m);
}

/* ---- edges --------------------------------------------------------------------------- */

static void test_open_refused_and_allowed(void)
{
    sm_report r;
    sm_repair_stats st;
    sm_repair_opts o;
    const sm_warning *w;
    sm_mesh *m = cube_mesh(0, 0), *orig = NULL;
    memmove(m->t + 12, m->t + 15, (36 - 15) * sizeof(uint32_t)); /* drop triangle 4 */
    m->nt = 11;
    REQUIRE(sm_mesh_clone(m, &orig) == SM_OK);
    CHECK_EQ(run(m, NULL, &st, &r), SM_EOPEN);
    /* triangle 4 was (0, 1, 4); its edge (0, 1) is left alone in triangle 0 */
    CHECK_STR(r.error, "the mesh is open: edge (0, 1) of triangle 0 is used by no other "
                       "triangle; 3 boundary edges");
    CHECK_EQ(st.boundary_edges, 3);
    CHECK_EQ(st.closed, 0);
    CHECK(same_mesh(m, orig));
    sm_repair_opts_default(&o);
    o.allow_open = 1;
    CHECK_EQ(run(m, &o, &st, &r), SM_OK);
    w = find_warning(&r, "boundary_edges");
    REQUIRE(w != NULL);
    CHECK_EQ(w->count, 3);
    CHECK_EQ(w->first, 0);
    CHECK_EQ(st.closed, 0);
    CHECK_EQ(m->nt, 11);
    sm_mesh_destroy(m);
    sm_mesh_destroy(orig);
}

/* Two cubes sharing only the edge (3, 7): it is used by four triangles. */
static void test_nonmanifold(void)
{
    sm_report r;
    sm_repair_stats st;
    sm_repair_opts o;
    const sm_warning *w;
    sm_mesh *m = mesh_new(14, 24);
    uint32_t map[8];
    for (int i = 0; i < 8; i++)
        cube_vertex(i, 0, 0, 0, 1, m->v + 3 * i);
    for (int i = 0, n = 8; i < 8; i++) {
        if ((i & 3) == 0)
            map[i] = (uint32_t)(i == 0 ? 3 : 7);
        else {
            map[i] = (uint32_t)n;
            cube_vertex(i, 1, 1, 0, 1, m->v + 3 * n++);
        }
    }
    memcpy(m->t, cube_t, sizeof cube_t);
    for (int i = 0; i < 36; i++)
        m->t[36 + i] = map[cube_t[i]];
    CHECK_EQ(run(m, NULL, &st, &r), SM_ENONMANIFOLD);
    CHECK_STR(r.error, "edge (3, 7) is shared by 4 triangles (first: triangle 7); "
                       "1 non-manifold edge");
    CHECK_EQ(st.nonmanifold_edges, 1);
    CHECK_EQ(st.closed, 0);
    sm_repair_opts_default(&o);
    o.allow_nonmanifold = 1;
    CHECK_EQ(run(m, &o, &st, &r), SM_OK);
    w = find_warning(&r, "nonmanifold_edges");
    REQUIRE(w != NULL);
    CHECK_EQ(w->count, 1);
    CHECK_EQ(w->first, 7);
    CHECK_EQ(st.components, 2);
    CHECK_EQ(st.flipped_triangles, 0);
    CHECK_EQ(st.inverted_components, 0);
    CHECK_NEAR(sm_mesh_volume(m), 2.0, 1e-12);
    sm_mesh_destroy(m);
}

/* ---- orientation --------------------------------------------------------------------- */

static void test_cube_flipped_faces(void)
{
    sm_report r;
    sm_repair_stats st;
    const sm_warning *w;
    sm_mesh *m = cube_mesh(0, 0);
    /* faces z = 1 and y = 1 reversed, plus one half of face x = 1 */
    flip_tri(m, 2);
    flip_tri(m, 3);
    flip_tri(m, 6);
    flip_tri(m, 7);
    flip_tri(m, 11);
    CHECK_EQ(run(m, NULL, &st, &r), SM_OK);
    CHECK_EQ(st.flipped_triangles, 5);
    CHECK_EQ(st.inverted_components, 0);
    w = find_warning(&r, "flipped_triangles");
    REQUIRE(w != NULL);
    CHECK_EQ(w->count, 5);
    CHECK_EQ(w->first, 2);
    CHECK(memcmp(m->t, cube_t, sizeof cube_t) == 0);
    sm_mesh_destroy(m);

    /* seven of twelve reversed: the five others are flipped, then the whole cube */
    m = cube_mesh(0, 0);
    for (size_t t = 0; t < 7; t++)
        flip_tri(m, t);
    CHECK_EQ(run(m, NULL, &st, &r), SM_OK);
    CHECK_EQ(st.flipped_triangles, 5);
    CHECK_EQ(st.inverted_components, 1);
    CHECK_EQ(find_warning(&r, "flipped_triangles")->first, 7);
    CHECK(memcmp(m->t, cube_t, sizeof cube_t) == 0);
    CHECK_NEAR(sm_mesh_volume(m), 1.0, 1e-12);
    sm_mesh_destroy(m);
}

static void test_inside_out_sphere(void)
{
    sm_report r;
    sm_repair_stats st;
    const sm_warning *w;
    sm_mesh *m = sphere_mesh(1.5, 24, 48, 1);
    double v0 = sm_mesh_volume(m);
    CHECK(v0 < -13.0);
    CHECK_EQ(run(m, NULL, &st, &r), SM_OK);
    CHECK_EQ(st.flipped_triangles, 0);
    CHECK_EQ(st.inverted_components, 1);
    w = find_warning(&r, "inverted_components");
    REQUIRE(w != NULL);
    CHECK_EQ(w->count, 1);
    CHECK_EQ(w->first, 0);
    CHECK_NEAR(sm_mesh_volume(m), -v0, 1e-9);
    CHECK_EQ(r.nwarnings, 1);
    sm_mesh_destroy(m);
}

/* Outer sphere r = 2 and inner sphere r = 1 (a hollow ball); orientations given per case. */
static sm_mesh *hollow_ball(int outer_inward, int inner_inward)
{
    static const double c[3] = {0.5, 0.25, -0.5};
    sm_mesh *m = mesh_new(2 * sphere_nv(16, 32), 2 * sphere_nt(16, 32));
    sphere_into(m, 0, 0, c, 2.0, 16, 32, outer_inward);
    sphere_into(m, sphere_nv(16, 32), sphere_nt(16, 32), c, 1.0, 16, 32, inner_inward);
    return m;
}

static void test_hollow_ball(void)
{
    sm_report r;
    sm_repair_stats st;
    const sm_warning *w;
    sm_mesh *m = hollow_ball(0, 1), *orig = NULL;
    size_t nt1 = sphere_nt(16, 32);
    double vol;
    REQUIRE(sm_mesh_clone(m, &orig) == SM_OK);
    vol = sm_mesh_volume(m);
    CHECK(vol > 25.0 && vol < 29.3); /* 4/3 pi (8 - 1) = 29.3 for the exact spheres */
    CHECK_EQ(run(m, NULL, &st, &r), SM_OK);
    CHECK_EQ(st.components, 2);
    CHECK_EQ(st.inverted_components, 0);
    CHECK(same_mesh(m, orig));
    w = find_warning(&r, "components");
    REQUIRE(w != NULL);
    CHECK_EQ(w->count, 2);
    CHECK_EQ(w->first, (long long)nt1);
    CHECK(strstr(w->message, "1 of them a cavity") != NULL);
    sm_mesh_destroy(m);
    sm_mesh_destroy(orig);

    /* both outward: the inner one is reversed */
    m = hollow_ball(0, 0);
    CHECK_EQ(run(m, NULL, &st, &r), SM_OK);
    CHECK_EQ(st.inverted_components, 1);
    CHECK_EQ(find_warning(&r, "inverted_components")->first, (long long)nt1);
    CHECK_NEAR(sm_mesh_volume(m), vol, 1e-9);
    sm_mesh_destroy(m);

    /* the whole ball inside out: both reversed */
    m = hollow_ball(1, 0);
    CHECK_EQ(run(m, NULL, &st, &r), SM_OK);
    CHECK_EQ(st.inverted_components, 2);
    CHECK_NEAR(sm_mesh_volume(m), vol, 1e-9);
    sm_mesh_destroy(m);
}

static void test_two_cubes(void)
{
    sm_report r;
    sm_repair_stats st;
    sm_repair_opts o;
    const sm_warning *w;
    sm_mesh *m = mesh_new(16, 24), *orig = NULL;
    for (int i = 0; i < 8; i++) {
        cube_vertex(i, 0, 0, 0, 1, m->v + 3 * i);
        cube_vertex(i, 3, 0, 0, 2, m->v + 3 * (8 + i));
    }
    for (int i = 0; i < 36; i++) {
        m->t[i] = cube_t[i];
        m->t[36 + i] = 8 + cube_t[i];
    }
    flip_tri(m, 12);
    REQUIRE(sm_mesh_clone(m, &orig) == SM_OK);
    CHECK_EQ(run(m, NULL, &st, &r), SM_OK);
    CHECK_EQ(st.components, 2);
    CHECK_EQ(st.flipped_triangles, 1);
    w = find_warning(&r, "components");
    REQUIRE(w != NULL);
    CHECK_EQ(w->count, 2);
    CHECK_EQ(w->first, 12);
    CHECK(strstr(w->message, "0 of them cavities") != NULL);
    CHECK_NEAR(sm_mesh_volume(m), 9.0, 1e-12);
    sm_mesh_destroy(m);

    sm_repair_opts_default(&o);
    o.allow_components = 0;
    CHECK_EQ(run(orig, &o, &st, &r), SM_EINVAL);
    CHECK_STR(r.error, "the mesh has 2 edge-connected components (the second starts at "
                       "triangle 12) and allow_components is off");
    sm_mesh_destroy(orig);
}

/* Appends the tetrahedron with corners q[0..3] at vertex v0 and triangle t0; its first
 * triangle is (q0, q1, q2); outward when det(q1 - q0, q2 - q0, q3 - q0) < 0. */
static void tetra_into(sm_mesh *m, size_t v0, size_t t0, const double q[12])
{
    static const uint32_t tt[12] = {0, 1, 2, 0, 3, 1, 0, 2, 3, 1, 3, 2};
    memcpy(m->v + 3 * v0, q, 12 * sizeof(double));
    for (int i = 0; i < 12; i++)
        m->t[3 * t0 + (size_t)i] = (uint32_t)v0 + tt[i];
}

static double tetra_volume(const double q[12]) { return fabs(sm_det3(q, q + 3, q + 6, q + 9)) / 6; }

/* An octahedron with two tetrahedral cavities whose test rays (+x from the centroid of
 * their first triangle) run exactly through an octahedron vertex and an octahedron edge. */
static void test_nesting_degenerate_rays(void)
{
    static const double ov[18] = {2, 0, 0, -2, 0, 0, 0, 2, 0, 0, -2, 0, 0, 0, 2, 0, 0, -2};
    static const double t1[12] = {-0.1, 0.3, 0, -0.1, -0.3, 0.3, -0.1, 0, -0.3, 0.2, 0, 0};
    static const double t2[12] = {0.5, 1.0, 0, 0.5, 0.8, 0.1, 0.5, 0.9, -0.1, 0.7, 0.9, 0};
    sm_report r;
    sm_repair_stats st;
    const sm_warning *w;
    sm_mesh *m = mesh_new(14, 16);
    size_t t = 0;
    memcpy(m->v, ov, sizeof ov);
    for (int sx = 0; sx < 2; sx++)
        for (int sy = 0; sy < 2; sy++)
            for (int sz = 0; sz < 2; sz++) {
                uint32_t x = (uint32_t)sx, y = (uint32_t)(2 + sy), z = (uint32_t)(4 + sz);
                uint32_t *q = m->t + 3 * t++;
                q[0] = x;
                q[1] = (sx + sy + sz) % 2 ? z : y;
                q[2] = (sx + sy + sz) % 2 ? y : z;
            }
    tetra_into(m, 6, 8, t1);
    tetra_into(m, 10, 12, t2);
    CHECK_EQ(run(m, NULL, &st, &r), SM_OK);
    CHECK_EQ(st.components, 3);
    w = find_warning(&r, "components");
    REQUIRE(w != NULL);
    CHECK(strstr(w->message, "2 of them cavities") != NULL);
    CHECK_NEAR(sm_mesh_volume(m), 32.0 / 3 - tetra_volume(t1) - tetra_volume(t2), 1e-12);
    sm_mesh_destroy(m);
}

/* A sphere among 3375 small outward tetrahedra on a lattice: those inside become
 * cavities (reversed), those outside stay. */
static void test_many_components(void)
{
    static const double c0[3] = {0.1, -0.2, 0.3};
    enum { L = 15 };
    const double s = 0.02;
    sm_report r;
    sm_repair_stats st;
    size_t nin = 0, nout = 0, ns = sphere_nt(40, 80), nsv = sphere_nv(40, 80);
    sm_mesh *m = mesh_new(nsv + 4 * L * L * L, ns + 4 * L * L * L);
    double vs;
    sphere_into(m, 0, 0, c0, 1.0, 40, 80, 0);
    m->nv = nsv;
    m->nt = ns;
    vs = sm_mesh_volume(m);
    for (int i = 0; i < L; i++)
        for (int j = 0; j < L; j++)
            for (int k = 0; k < L; k++) {
                double p[3] = {c0[0] - 1.4 + 0.2 * i, c0[1] - 1.4 + 0.2 * j, c0[2] - 1.4 + 0.2 * k};
                double d = sqrt((p[0] - c0[0]) * (p[0] - c0[0]) + (p[1] - c0[1]) * (p[1] - c0[1]) +
                                (p[2] - c0[2]) * (p[2] - c0[2]));
                double q[12] = {p[0], p[1], p[2], p[0], p[1] + s, p[2],
                                p[0] + s, p[1], p[2], p[0], p[1], p[2] + s};
                if (d > 0.9 && d < 1.1)
                    continue;
                nin += d <= 0.9;
                nout += d >= 1.1;
                tetra_into(m, m->nv, m->nt, q);
                m->nv += 4;
                m->nt += 4;
            }
    CHECK(nin > 300 && nout > 1500);
    CHECK_EQ(run(m, NULL, &st, &r), SM_OK);
    CHECK_EQ(st.components, 1 + nin + nout);
    CHECK_EQ(st.inverted_components, nin);
    CHECK_EQ(st.flipped_triangles, 0);
    CHECK_NEAR(sm_mesh_volume(m), vs + ((double)nout - (double)nin) * s * s * s / 6, 1e-9);
    sm_mesh_destroy(m);
}

/* Moebius strip: n quads, the last one glued back with a half twist. Open. */
static void test_moebius(void)
{
    enum { N = 20 };
    sm_report r;
    sm_repair_stats st;
    sm_repair_opts o;
    sm_mesh *m = mesh_new(2 * N, 2 * N), *orig = NULL;
    for (int i = 0; i < N; i++)
        for (int s = 0; s < 2; s++) {
            double u = 2 * M_PI * i / N, w = s ? 0.5 : -0.5, *p = m->v + 3 * (2 * i + s);
            p[0] = (1 + 0.5 * w * cos(u / 2)) * cos(u);
            p[1] = (1 + 0.5 * w * cos(u / 2)) * sin(u);
            p[2] = 0.5 * w * sin(u / 2);
        }
    for (int i = 0; i < N; i++) {
        uint32_t a = (uint32_t)(2 * i), d = a + 1, b, c;
        if (i + 1 < N)
            b = a + 2, c = a + 3;
        else
            b = 1, c = 0;
        uint32_t q[6] = {a, b, c, a, c, d};
        memcpy(m->t + 6 * i, q, sizeof q);
    }
    REQUIRE(sm_mesh_clone(m, &orig) == SM_OK);
    CHECK_EQ(run(m, NULL, &st, &r), SM_EOPEN);
    sm_repair_opts_default(&o);
    o.allow_open = 1;
    CHECK_EQ(run(m, &o, &st, &r), SM_ENONORIENTABLE);
    CHECK(strstr(r.error, "not orientable") != NULL);
    CHECK(strstr(r.error, "the component of triangle 0") != NULL);
    CHECK(same_mesh(m, orig));
    sm_mesh_destroy(m);
    sm_mesh_destroy(orig);
}

/* Klein bottle (figure-8 immersion), closed: u wraps with v -> -v. */
static void test_klein_bottle(void)
{
    enum { N = 24, M = 12 };
    sm_report r;
    sm_repair_stats st;
    sm_mesh *m = mesh_new(N * M, 2 * N * M);
    for (int i = 0; i < N; i++)
        for (int j = 0; j < M; j++) {
            double u = 2 * M_PI * i / N, v = 2 * M_PI * (j + 0.5) / M, *p = m->v + 3 * (i * M + j);
            double rr = 3 + cos(u / 2) * sin(v) - sin(u / 2) * sin(2 * v);
            p[0] = rr * cos(u);
            p[1] = rr * sin(u);
            p[2] = sin(u / 2) * sin(v) + cos(u / 2) * sin(2 * v);
        }
#define KV(i, j) ((i) < N ? (uint32_t)((i) * M + (j) % M) : (uint32_t)((M - 1 - (j) % M)))
    for (int i = 0; i < N; i++)
        for (int j = 0; j < M; j++) {
            uint32_t a = KV(i, j), b = KV(i + 1, j), c = KV(i + 1, j + 1), d = KV(i, j + 1);
            uint32_t q[6] = {a, b, c, a, c, d};
            memcpy(m->t + 6 * (i * M + j), q, sizeof q);
        }
#undef KV
    CHECK_EQ(run(m, NULL, &st, &r), SM_ENONORIENTABLE);
    CHECK_EQ(st.closed, 1);
    CHECK_EQ(st.boundary_edges, 0);
    CHECK_EQ(st.nonmanifold_edges, 0);
    CHECK(strstr(r.error, "Klein bottle") != NULL);
    sm_mesh_destroy(m);
}

/* ---- real data and size -------------------------------------------------------------- */

static sm_mesh *load_obj(const char *name)
{
    char path[512], line[256];
    size_t nv = 0, nt = 0, iv = 0, it = 0;
    sm_mesh *m;
    FILE *f;
    snprintf(path, sizeof path, "%s/%s", sm_test_data_dir(), name);
    f = fopen(path, "r");
    REQUIRE(f != NULL);
    while (fgets(line, sizeof line, f)) {
        nv += line[0] == 'v' && line[1] == ' ';
        nt += line[0] == 'f' && line[1] == ' ';
    }
    m = mesh_new(nv, nt);
    rewind(f);
    while (fgets(line, sizeof line, f)) {
        char *s = line + 2;
        if (line[0] == 'v' && line[1] == ' ') {
            for (int k = 0; k < 3; k++)
                m->v[3 * iv + (size_t)k] = strtod(s, &s);
            iv++;
        } else if (line[0] == 'f' && line[1] == ' ') {
            for (int k = 0; k < 3; k++) {
                m->t[3 * it + (size_t)k] = (uint32_t)(strtol(s, &s, 10) - 1);
                while (*s && *s != ' ')
                    s++;
            }
            it++;
        }
    }
    fclose(f);
    return m;
}

static void test_bunny(void)
{
    sm_report r;
    sm_repair_stats st;
    sm_mesh *m = load_obj("bunny.obj");
    size_t nt = m->nt;
    CHECK_EQ(nt, 3674);
    CHECK_EQ(run(m, NULL, &st, &r), SM_OK);
    CHECK_EQ(st.closed, 1);
    CHECK_EQ(st.components, 1);
    CHECK_EQ(st.flipped_triangles, 0);
    CHECK_EQ(st.inverted_components, 0);
    CHECK_EQ(m->nt, nt);
    CHECK_NEAR(sm_mesh_volume(m), 194.288, 0.001);
    /* inside out and with a few reversed triangles it comes back the same */
    for (size_t t = 0; t < m->nt; t++)
        flip_tri(m, t);
    flip_tri(m, 100);
    flip_tri(m, 2000);
    CHECK_EQ(run(m, NULL, &st, &r), SM_OK);
    CHECK_EQ(st.flipped_triangles, 2);
    CHECK_EQ(st.inverted_components, 1);
    CHECK_NEAR(sm_mesh_volume(m), 194.288, 0.001);
    sm_mesh_destroy(m);
}

static void test_data_meshes(void)
{
    static const char *names[] = {"box.obj", "cylinder.obj", "pointy.obj", "sphere.obj",
                                  "torus.obj", "tube.obj"};
    static const double vols[] = {2.8000, 2.2555, 3.5484, 4.1527, 2.3837, 2.3025};
    for (size_t i = 0; i < sizeof names / sizeof names[0]; i++) {
        sm_report r;
        sm_repair_stats st;
        sm_mesh *m = load_obj(names[i]);
        sm_status s = run(m, NULL, &st, &r);
        if (s != SM_OK)
            fprintf(stderr, "  %s: %s\n", names[i], r.error);
        CHECK_EQ(s, SM_OK);
        CHECK_EQ(st.closed, 1);
        CHECK_EQ(st.inverted_components, 0);
        CHECK_NEAR(sm_mesh_volume(m), vols[i], 1e-4);
        sm_mesh_destroy(m);
    }
}

/* ~200k triangles, a third of them reversed, the whole inside out. */
static void test_large_sphere(void)
{
    sm_report r;
    sm_repair_stats st;
    sm_mesh *m = sphere_mesh(1.0, 250, 400, 1);
    size_t nt = m->nt, nv = m->nv;
    double v0 = sm_mesh_volume(m);
    for (size_t t = 0; t < nt; t += 3)
        flip_tri(m, t);
    CHECK_EQ(run(m, NULL, &st, &r), SM_OK);
    CHECK_EQ(m->nt, nt);
    CHECK_EQ(m->nv, nv);
    CHECK_EQ(st.flipped_triangles, (nt + 2) / 3);
    CHECK_EQ(st.inverted_components, 1);
    CHECK_EQ(st.closed, 1);
    CHECK_NEAR(sm_mesh_volume(m), -v0, 1e-9);
    sm_mesh_destroy(m);
}

/* ---- randomized defects --------------------------------------------------------------- */

static uint32_t rnd(uint32_t *seed)
{
    *seed = *seed * 1664525u + 1013904223u;
    return *seed >> 8;
}

/* Random damage to a small sphere (flips, copies either way round, deletions, soup-split
 * vertices, unused vertices) or fully random triangles over a few vertices. With everything
 * allowed the repair must succeed or refuse with a structural status, and on success the
 * output must be clean: a second repair changes nothing. */
static void test_random_defects(void)
{
    uint32_t seed = 2024;
    int ok = 0, closed = 0;
    for (int it = 0; it < 400; it++) {
        sm_repair_opts o;
        sm_report r;
        sm_repair_stats st, st2;
        sm_mesh *s = sphere_mesh(1.0, 5, 8, 0), *m, *again = NULL;
        size_t nt = 0, nv = s->nv + 3 * s->nt + 4;
        sm_status res;
        m = mesh_new(nv, 3 * s->nt);
        memcpy(m->v, s->v, s->nv * 3 * sizeof(double));
        for (size_t i = s->nv; i < nv; i++) /* spare vertices: unused or soup copies */
            for (int k = 0; k < 3; k++)
                m->v[3 * i + (size_t)k] = (double)(rnd(&seed) % 1000) / 300.0;
        if (it % 4 == 3) {
            for (size_t t = 0; t < 2 * s->nt; t++, nt++)
                for (int k = 0; k < 3; k++)
                    m->t[3 * nt + (size_t)k] = rnd(&seed) % 7;
        } else {
            for (size_t t = 0; t < s->nt; t++) {
                uint32_t q[3];
                uint32_t dice = rnd(&seed) % (it % 2 ? 20 : 400);
                memcpy(q, s->t + 3 * t, sizeof q);
                if (dice == 0)
                    continue; /* hole */
                for (int k = 0; k < 3 && dice == 1; k++) { /* soup copy of its corners */
                    size_t c = s->nv + 3 * t + (size_t)k;
                    memcpy(m->v + 3 * c, s->v + 3 * (size_t)q[k], 3 * sizeof(double));
                    q[k] = (uint32_t)c;
                }
                if (dice == 2 || dice == 3) {
                    uint32_t x = q[1];
                    q[1] = q[2];
                    q[2] = x;
                }
                memcpy(m->t + 3 * nt++, q, sizeof q);
                if (dice == 4 || dice == 5) { /* a copy, rotated, either way round */
                    uint32_t c2[3] = {q[1], dice == 4 ? q[2] : q[0], dice == 4 ? q[0] : q[2]};
                    memcpy(m->t + 3 * nt++, c2, sizeof c2);
                }
            }
        }
        m->nt = nt;
        sm_repair_opts_default(&o);
        o.allow_open = o.allow_nonmanifold = o.allow_components = 1;
        res = run(m, &o, &st, &r);
        if (res != SM_OK) {
            if (res != SM_EDEGENERATE && res != SM_ENONORIENTABLE && res != SM_EEMPTY)
                fprintf(stderr, "  iteration %d: %s: %s\n", it, sm_status_name(res), r.error);
            CHECK(res == SM_EDEGENERATE || res == SM_ENONORIENTABLE || res == SM_EEMPTY);
            CHECK(r.error[0] != 0);
        } else {
            ok++;
            for (size_t i = 0; i < 3 * m->nt; i++)
                CHECK(m->t[i] < m->nv);
            REQUIRE(sm_mesh_clone(m, &again) == SM_OK);
            CHECK_EQ(run(again, &o, &st2, &r), SM_OK);
            CHECK(same_mesh(again, m));
            CHECK_EQ(st2.welded_vertices + st2.unused_vertices + st2.degenerate_triangles +
                         st2.duplicate_triangles + st2.flipped_triangles +
                         st2.inverted_components, 0);
            CHECK_EQ(st2.components, st.components);
            CHECK_EQ(st2.boundary_edges, st.boundary_edges);
            CHECK_EQ(st2.nonmanifold_edges, st.nonmanifold_edges);
            if (st.closed && st.components == 1) {
                CHECK(consistently_closed(m));
                CHECK(sm_mesh_volume(m) > 0.0);
                closed++;
            }
            sm_mesh_destroy(again);
        }
        sm_mesh_destroy(m);
        sm_mesh_destroy(s);
    }
    CHECK(ok > 250 && closed > 50);
}

/* ---- fault injection ----------------------------------------------------------------- */

/* A small mesh with most defects at once: a jittered cube soup with a duplicate, a double
 * wall, an unused vertex, a flipped triangle and an outward cube inside it. */
static sm_mesh *messy_mesh(void)
{
    sm_mesh *soup = cube_soup(1e-10), *m = mesh_new(36 + 1 + 8, 12 + 3 + 12);
    memcpy(m->v, soup->v, 36 * 3 * sizeof(double));
    memcpy(m->t, soup->t, 36 * sizeof(uint32_t));
    m->v[3 * 36] = 7.0;
    for (int i = 0; i < 8; i++)
        cube_vertex(i, 0.25, 0.25, 0.25, 0.5, m->v + 3 * (37 + i));
    for (int i = 0; i < 36; i++)
        m->t[45 + i] = 37 + cube_t[i];
    m->t[36] = 0, m->t[37] = 1, m->t[38] = 2;    /* duplicate of triangle 0 */
    /* a rotated copy and a reversed copy of the inner cube's triangle (38, 39, 40): the
     * reversed one and one of the others cancel as a double wall */
    m->t[39] = 40, m->t[40] = 38, m->t[41] = 39;
    m->t[42] = 38, m->t[43] = 40, m->t[44] = 39;
    flip_tri(m, 5);
    sm_mesh_destroy(soup);
    return m;
}

static void test_messy_mesh(void)
{
    sm_report r;
    sm_repair_stats st;
    sm_mesh *m = messy_mesh();
    CHECK_EQ(run(m, NULL, &st, &r), SM_OK);
    CHECK_EQ(st.welded_vertices, 28);
    CHECK_EQ(st.unused_vertices, 1);
    CHECK_EQ(st.duplicate_triangles, 3);
    CHECK_EQ(st.flipped_triangles, 1);
    CHECK_EQ(st.components, 2);
    CHECK_EQ(st.inverted_components, 1);
    CHECK_EQ(m->nv, 16);
    CHECK_EQ(m->nt, 24);
    CHECK_NEAR(sm_mesh_volume(m), 1.0 - 0.125, 1e-8);
    sm_mesh_destroy(m);
}

static void test_fault_injection(void)
{
    sm_mesh *orig = messy_mesh(), *m = NULL;
    unsigned long k;
    int nomem = 0, ok = 0;
    sm_report r;
    REQUIRE(sm_mesh_clone(orig, &m) == SM_OK);
    sm_alloc_fail_after(0);
    REQUIRE(sm_repair(m, NULL, NULL, NULL) == SM_OK);
    k = sm_alloc_count();
    sm_mesh_destroy(m);
    CHECK(k > 10);
    for (unsigned long n = 1; n <= k + 2; n++) {
        sm_status s;
        sm_repair_stats st;
        REQUIRE(sm_mesh_clone(orig, &m) == SM_OK);
        sm_report_init(&r);
        sm_alloc_fail_after(n);
        s = sm_repair(m, NULL, &st, &r);
        sm_alloc_fail_after(0);
        if (s == SM_ENOMEM) {
            nomem++;
            CHECK(same_mesh(m, orig));
            CHECK_STR(r.error, "out of memory while repairing the mesh");
        } else {
            CHECK_EQ(s, SM_OK);
            CHECK_EQ(m->nv, 16);
            CHECK_EQ(m->nt, 24);
            ok++;
        }
        sm_mesh_destroy(m);
    }
    CHECK_EQ(nomem, (long long)k);
    CHECK_EQ(ok, 2);
    sm_mesh_destroy(orig);
}

TEST_MAIN("repair", T(test_empty), T(test_nonfinite), T(test_index), T(test_bad_options),
          T(test_clean_cube_untouched), T(test_weld_soup), T(test_weld_exact),
          T(test_weld_tolerance), T(test_weld_sphere_soup), T(test_degenerate_repeated),
          T(test_degenerate_after_weld), T(test_degenerate_area),
          T(test_degenerate_cap_flipped), T(test_all_degenerate),
          T(test_duplicate_same_orientation), T(test_double_wall), T(test_unused_vertices),
          T(test_open_refused_and_allowed), T(test_nonmanifold), T(test_cube_flipped_faces),
          T(test_inside_out_sphere), T(test_hollow_ball), T(test_two_cubes),
          T(test_nesting_degenerate_rays), T(test_many_components), T(test_moebius),
          T(test_klein_bottle), T(test_bunny), T(test_data_meshes), T(test_large_sphere),
          T(test_random_defects), T(test_messy_mesh), T(test_fault_injection))
