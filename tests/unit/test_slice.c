/* shellmesh: tests of the plane sections (core/slice.c): section areas of single tets and of
 * tet grids of the unit cube, plane-through-vertex cases, and the pixel classification. */
#include "check.h"
#include "core/alloc.h"
#include "core/mesh.h"
#include "core/slice.h"
#include "proto/read.h"

/* ---- meshes --------------------------------------------------------------------------- */

/* The unit cube as an n^3 grid of cubes, each split into the 6 Kuhn tets around its main
 * diagonal, positively oriented; interior points moved by up to jitter * spacing (a
 * deterministic pattern). layer = cube index % nlayers. */
static sm_tetmesh *make_cube(int n, double jitter, int nlayers)
{
    static const int perms[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2},
                                    {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
    int n1 = n + 1;
    size_t np = (size_t)n1 * (size_t)n1 * (size_t)n1, t = 0;
    sm_tetmesh *m = NULL;
    REQUIRE(sm_tetmesh_create(np, 6 * (size_t)n * (size_t)n * (size_t)n, &m) == SM_OK);
    m->nlayers = nlayers;
    for (int k = 0; k <= n; k++)
        for (int j = 0; j <= n; j++)
            for (int i = 0; i <= n; i++) {
                double *p = m->p + 3 * ((size_t)i + (size_t)n1 * ((size_t)j + (size_t)n1 * (size_t)k));
                int g[3] = {i, j, k};
                for (int c = 0; c < 3; c++) {
                    p[c] = (double)g[c] / n;
                    if (g[c] > 0 && g[c] < n)
                        p[c] += jitter / n * sin(1.7 * i + 2.3 * j + 3.1 * k + c);
                }
            }
    for (int k = 0; k < n; k++)
        for (int j = 0; j < n; j++)
            for (int i = 0; i < n; i++)
                for (int q = 0; q < 6; q++) {
                    int b[3] = {i, j, k};
                    uint32_t v[4];
                    for (int s = 0; s < 4; s++) {
                        if (s > 0)
                            b[perms[q][s - 1]]++;
                        v[s] = (uint32_t)(b[0] + n1 * (b[1] + n1 * b[2]));
                    }
                    if (sm_det3(m->p + 3 * v[0], m->p + 3 * v[1], m->p + 3 * v[2],
                                m->p + 3 * v[3]) < 0) {
                        uint32_t x = v[2];
                        v[2] = v[3];
                        v[3] = x;
                    }
                    memcpy(m->tet + 4 * t, v, sizeof v);
                    m->layer[t] = (i + n * (j + n * k)) % nlayers;
                    m->tri[t] = -1;
                    t++;
                }
    return m;
}

/* The tets' faces that lie on a side of the unit cube, as a surface sharing the points. */
static sm_mesh *cube_surface(const sm_tetmesh *m)
{
    static const int faces[4][3] = {{1, 2, 3}, {0, 3, 2}, {0, 1, 3}, {0, 2, 1}};
    sm_mesh *s = NULL;
    size_t nt = 0;
    REQUIRE(sm_mesh_create(m->np, 4 * m->ntet, &s) == SM_OK);
    memcpy(s->v, m->p, 3 * m->np * sizeof *s->v);
    for (size_t t = 0; t < m->ntet; t++)
        for (int f = 0; f < 4; f++) {
            const uint32_t *q = m->tet + 4 * t;
            for (int c = 0; c < 3; c++) {
                int same = 1;
                double x = m->p[3 * q[faces[f][0]] + (size_t)c];
                if (x != 0.0 && x != 1.0)
                    continue;
                for (int e = 1; e < 3; e++)
                    same &= m->p[3 * q[faces[f][e]] + (size_t)c] == x;
                if (same) {
                    for (int e = 0; e < 3; e++)
                        s->t[3 * nt + (size_t)e] = q[faces[f][e]];
                    nt++;
                    break;
                }
            }
        }
    REQUIRE(sm_mesh_resize(s, m->np, nt) == SM_OK);
    return s;
}

static sm_tetmesh *make_tets(const double *p, size_t np, const uint32_t *tet, size_t ntet)
{
    sm_tetmesh *m = NULL;
    REQUIRE(sm_tetmesh_create(np, ntet, &m) == SM_OK);
    memcpy(m->p, p, 3 * np * sizeof *p);
    memcpy(m->tet, tet, 4 * ntet * sizeof *tet);
    m->nlayers = 1;
    for (size_t t = 0; t < ntet; t++)
        m->layer[t] = 0;
    return m;
}

static double total_area(const sm_slice *s)
{
    double a = 0.0;
    for (size_t k = 0; k < s->npoly; k++)
        a += sm_slice_poly_area(s, k);
    return a;
}

/* ---- sections --------------------------------------------------------------------------- */

static void single_tet_triangle(void)
{
    static const double p[] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1};
    static const uint32_t tet[] = {0, 1, 2, 3};
    sm_tetmesh *m = make_tets(p, 4, tet, 1);
    for (int k = 1; k < 10; k++) {
        double z = 0.1 * k;
        sm_slice *s = NULL;
        REQUIRE(sm_slice_create(NULL, m, 2, z, &s) == SM_OK);
        CHECK_EQ(s->npoly, 1);
        CHECK_EQ(s->off[1] - s->off[0], 3);
        CHECK_NEAR(sm_slice_poly_area(s, 0), 0.5 * (1 - z) * (1 - z), 1e-12);
        CHECK_EQ(s->tet[0], 0);
        CHECK_EQ(s->nseg, 0);
        sm_slice_destroy(s);
    }
    /* an x cut uses (u, v) = (y, z) */
    {
        sm_slice *s = NULL;
        REQUIRE(sm_slice_create(NULL, m, 0, 0.25, &s) == SM_OK);
        CHECK_EQ(s->ua, 1);
        CHECK_EQ(s->va, 2);
        CHECK_EQ(s->npoly, 1);
        CHECK_NEAR(sm_slice_poly_area(s, 0), 0.5 * 0.75 * 0.75, 1e-12);
        sm_slice_destroy(s);
    }
    /* planes that miss the tet, touch it at a vertex, or hold its base (the plane sits
     * infinitely little below the offset, so it misses the tet) */
    {
        static const double off[] = {-0.5, 1.5, 1.0, 0.0};
        for (int k = 0; k < 4; k++) {
            sm_slice *s = NULL;
            REQUIRE(sm_slice_create(NULL, m, 2, off[k], &s) == SM_OK);
            CHECK_EQ(s->npoly, 0);
            sm_slice_destroy(s);
        }
    }
    sm_tetmesh_destroy(m);
}

/* A tet with edge AB on z = 0 along x and edge CD on z = 1 along y: the section at height t
 * is the rectangle 2(1 - t) by 2t. */
static void single_tet_quad(void)
{
    static const double p[] = {-1, 0, 0, 1, 0, 0, 0, -1, 1, 0, 1, 1};
    static const uint32_t tet[] = {0, 1, 2, 3};
    sm_tetmesh *m = make_tets(p, 4, tet, 1);
    for (int k = 1; k < 10; k++) {
        double z = 0.1 * k;
        sm_slice *s = NULL;
        REQUIRE(sm_slice_create(NULL, m, 2, z, &s) == SM_OK);
        REQUIRE(s->npoly == 1);
        CHECK_EQ(s->off[1] - s->off[0], 4);
        CHECK_NEAR(sm_slice_poly_area(s, 0), 4 * z * (1 - z), 1e-12);
        for (size_t i = 0; i < 4; i++) {
            CHECK_NEAR(fabs(s->xy[2 * i]), 1 - z, 1e-12);
            CHECK_NEAR(fabs(s->xy[2 * i + 1]), z, 1e-12);
        }
        sm_slice_destroy(s);
    }
    sm_tetmesh_destroy(m);
}

static void cube_sections_sum_to_one(void)
{
    static const struct { int n; double jitter; int axis; double z; } cases[] = {
        {1, 0.0, 2, 0.5}, {1, 0.0, 0, 0.3}, {3, 0.2, 2, 0.5}, {3, 0.2, 1, 0.77},
        {4, 0.0, 2, 0.5} /* through a layer of points */, {4, 0.0, 0, 0.25},
        {4, 0.0, 2, 1.0} /* the top face */, {5, 0.3, 2, 0.61}};
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        sm_tetmesh *m = make_cube(cases[c].n, cases[c].jitter, 2);
        sm_slice *s = NULL;
        REQUIRE(sm_slice_create(NULL, m, cases[c].axis, cases[c].z, &s) == SM_OK);
        CHECK_NEAR(total_area(s), 1.0, 1e-12);
        for (size_t k = 0; k < s->npoly; k++) {
            size_t nv = s->off[k + 1] - s->off[k];
            CHECK(nv == 3 || nv == 4);
            CHECK(sm_slice_poly_area(s, k) > 0);
        }
        sm_slice_destroy(s);
        sm_tetmesh_destroy(m);
    }
    /* the bottom face: every point is on or above the plane: nothing */
    {
        sm_tetmesh *m = make_cube(2, 0.0, 1);
        sm_slice *s = NULL;
        REQUIRE(sm_slice_create(NULL, m, 2, 0.0, &s) == SM_OK);
        CHECK_EQ(s->npoly, 0);
        sm_slice_destroy(s);
        sm_tetmesh_destroy(m);
    }
}

static void surface_segments_close(void)
{
    sm_tetmesh *m = make_cube(3, 0.2, 1);
    sm_mesh *surf = cube_surface(m);
    sm_slice *s = NULL;
    double len = 0.0;
    CHECK_EQ(surf->nt, 6 * 9 * 2);
    CHECK_NEAR(sm_mesh_area(surf), 6.0, 1e-12);
    REQUIRE(sm_slice_create(surf, NULL, 2, 0.4, &s) == SM_OK);
    CHECK_EQ(s->npoly, 0);
    CHECK_EQ(s->nseg, 4 * 3 * 2);
    for (size_t k = 0; k < s->nseg; k++)
        len += hypot(s->seg[4 * k + 2] - s->seg[4 * k], s->seg[4 * k + 3] - s->seg[4 * k + 1]);
    CHECK_NEAR(len, 4.0, 1e-12);
    /* every endpoint is shared by exactly two segments, bit for bit */
    for (size_t k = 0; k < 2 * s->nseg; k++) {
        int same = 0;
        for (size_t l = 0; l < 2 * s->nseg; l++)
            same += s->seg[2 * l] == s->seg[2 * k] && s->seg[2 * l + 1] == s->seg[2 * k + 1];
        CHECK_EQ(same, 2);
    }
    sm_slice_destroy(s);
    sm_mesh_destroy(surf);
    sm_tetmesh_destroy(m);
}

static void bad_arguments(void)
{
    sm_slice *s = (sm_slice *)1;
    sm_slice_raster *r = (sm_slice_raster *)1;
    sm_slice_grid g = {0, 0, 0.0, 10, 10};
    CHECK_EQ(sm_slice_create(NULL, NULL, 3, 0.5, &s), SM_EINVAL);
    CHECK(s == NULL);
    CHECK_EQ(sm_slice_create(NULL, NULL, 0, NAN, &s), SM_EINVAL);
    REQUIRE(sm_slice_create(NULL, NULL, 0, 0.5, &s) == SM_OK);
    CHECK_EQ(s->npoly + s->nseg, 0);
    CHECK_EQ(sm_slice_rasterize(s, &g, &r), SM_EINVAL);
    CHECK(r == NULL);
    g.px = 1.0;
    g.w = 0;
    CHECK_EQ(sm_slice_rasterize(s, &g, &r), SM_EINVAL);
    sm_slice_destroy(s);
    sm_slice_destroy(NULL);
    sm_slice_raster_destroy(NULL);
}

static void out_of_memory(void)
{
    sm_tetmesh *m = make_cube(3, 0.2, 2);
    sm_mesh *surf = cube_surface(m);
    sm_slice_grid g = {-0.1, -0.1, 0.012, 100, 100};
    for (unsigned long n = 1; n < 40; n++) {
        sm_slice *s = NULL;
        sm_slice_raster *r = NULL;
        sm_status st;
        sm_alloc_fail_after(n);
        st = sm_slice_create(surf, m, 2, 0.45, &s);
        if (st == SM_OK)
            st = sm_slice_rasterize(s, &g, &r);
        sm_alloc_fail_after(0);
        CHECK(st == SM_OK || st == SM_ENOMEM);
        CHECK((st == SM_OK) == (r != NULL));
        sm_slice_raster_destroy(r);
        sm_slice_destroy(s);
    }
    sm_mesh_destroy(surf);
    sm_tetmesh_destroy(m);
}

/* ---- raster ----------------------------------------------------------------------------- */

typedef struct count_ctx {
    size_t pixels;
    int bad;
    int w, h;
} count_ctx;

static void count_span(void *ud, int j, int i0, int i1)
{
    count_ctx *c = ud;
    if (j < 0 || j >= c->h || i0 < 0 || i1 > c->w || i0 >= i1)
        c->bad++;
    c->pixels += (size_t)(i1 - i0);
}

static void scan_triangle_area(void)
{
    /* right triangle of legs 30 and 20 pixels, at a fractional position */
    static const double xy[] = {5.3, 4.1, 35.3, 4.1, 5.3, 24.1};
    sm_slice_grid g = {0.0, 0.0, 1.0, 50, 40};
    count_ctx c = {0, 0, 50, 40};
    sm_slice_scan_polygon(xy, 3, &g, count_span, &c);
    CHECK_EQ(c.bad, 0);
    CHECK_NEAR((double)c.pixels, 300.0, 25.0);
    /* clipped by the grid: only the part inside is emitted */
    g.w = 20;
    g.h = 10;
    c.pixels = 0;
    c.w = 20;
    c.h = 10;
    sm_slice_scan_polygon(xy, 3, &g, count_span, &c);
    CHECK_EQ(c.bad, 0);
    CHECK(c.pixels > 0 && c.pixels <= 200);
}

/* Pixel centres of the grid in [0, 1) along one axis. */
static size_t centres_in_unit(double u0, double px, int w)
{
    size_t n = 0;
    for (int i = 0; i < w; i++) {
        double u = u0 + ((double)i + 0.5) * px;
        n += u >= 0.0 && u < 1.0;
    }
    return n;
}

/* Sections of a tet grid partition the cut square: every inside pixel is covered exactly
 * once, for a generic plane, a plane through a layer of points and a plane through a cube
 * side (x = 1), with a pixel grid whose centres sit on the grid lines 0.25, 0.5, ... */
static void cube_raster_covered_once(void)
{
    static const struct { int n; double jitter; int axis; double z; double px; } cases[] = {
        {3, 0.2, 2, 0.45, 0.012}, {4, 0.0, 2, 0.5, 0.0125}, {4, 0.0, 1, 0.25, 0.0125},
        {4, 0.0, 0, 1.0, 0.0125}};
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        sm_tetmesh *m = make_cube(cases[c].n, cases[c].jitter, 3);
        sm_mesh *surf = cube_surface(m);
        sm_slice *s = NULL;
        sm_slice_raster *r = NULL;
        double px = cases[c].px, u0 = -0.1 - 0.5 * px;
        int w = (int)(1.2 / px) + 1;
        sm_slice_grid g = {u0, u0, px, w, w};
        size_t in = centres_in_unit(u0, px, w);
        REQUIRE(sm_slice_create(surf, m, cases[c].axis, cases[c].z, &s) == SM_OK);
        REQUIRE(sm_slice_rasterize(s, &g, &r) == SM_OK);
        CHECK_EQ(r->voids, 0);
        CHECK_EQ(r->overlaps, 0);
        CHECK_EQ(r->strays, 0);
        CHECK_EQ(r->filled, in * in);
        CHECK_EQ(r->outside + r->filled, (size_t)w * (size_t)w);
        /* layers: pixel at (0.1, 0.1) belongs to a tet of the first cube column */
        {
            int i = (int)((0.1 - u0) / px);
            CHECK(r->layer[(size_t)i * (size_t)w + (size_t)i] >= 0);
            CHECK_EQ(r->layer[0], -1);
            CHECK_EQ(r->inside[0], 0);
        }
        sm_slice_raster_destroy(r);
        sm_slice_destroy(s);
        sm_mesh_destroy(surf);
        sm_tetmesh_destroy(m);
    }
}

/* Collapsing one section to a point leaves a void of its area. */
static void cube_raster_void(void)
{
    sm_tetmesh *m = make_cube(3, 0.2, 1);
    sm_mesh *surf = cube_surface(m);
    sm_slice *s = NULL;
    sm_slice_raster *r = NULL;
    double px = 0.004, u0 = -0.05, a_hole;
    sm_slice_grid g = {u0, u0, px, 275, 275};
    REQUIRE(sm_slice_create(surf, m, 2, 0.45, &s) == SM_OK);
    REQUIRE(s->npoly > 10);
    a_hole = sm_slice_poly_area(s, 3);
    for (size_t k = s->off[3]; k < s->off[4]; k++) {
        s->xy[2 * k] = s->xy[2 * s->off[3]];
        s->xy[2 * k + 1] = s->xy[2 * s->off[3] + 1];
    }
    REQUIRE(sm_slice_rasterize(s, &g, &r) == SM_OK);
    CHECK_EQ(r->overlaps, 0);
    CHECK_EQ(r->strays, 0);
    CHECK(r->voids > 100);
    CHECK_NEAR((double)r->voids * px * px, a_hole, 0.02 * a_hole + 60 * px * px);
    sm_slice_raster_destroy(r);
    sm_slice_destroy(s);
    sm_mesh_destroy(surf);
    sm_tetmesh_destroy(m);
}

/* Two copies of a tet, the second shifted by 0.2 in x: their sections overlap in a known
 * strip; the pixel there counts 2, elsewhere 1 or 0. */
static void overlapping_tets_count_two(void)
{
    static const double p[] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1,
                               0.2, 0, 0, 1.2, 0, 0, 0.2, 1, 0, 0.2, 0, 1};
    static const uint32_t tet[] = {0, 1, 2, 3, 4, 5, 6, 7};
    sm_tetmesh *m = make_tets(p, 8, tet, 2);
    sm_slice *s = NULL;
    sm_slice_raster *r = NULL;
    sm_slice_grid g = {0.0, 0.0, 0.01, 150, 100};
    m->layer[1] = 1;
    m->nlayers = 2;
    REQUIRE(sm_slice_create(NULL, m, 2, 0.2, &s) == SM_OK);
    REQUIRE(s->npoly == 2);
    REQUIRE(sm_slice_rasterize(s, &g, &r) == SM_OK);
    /* (0.1, 0.1): only the first; (0.4, 0.2): both; (0.9, 0.05): only the second */
#define AT(u, v) ((size_t)((v) / 0.01) * 150 + (size_t)((u) / 0.01))
    CHECK_EQ(r->cover[AT(0.1, 0.1)], 1);
    CHECK_EQ(r->layer[AT(0.1, 0.1)], 0);
    CHECK_EQ(r->cover[AT(0.4, 0.2)], 2);
    CHECK_EQ(r->layer[AT(0.4, 0.2)], 0);
    CHECK_EQ(r->cover[AT(0.9, 0.05)], 1);
    CHECK_EQ(r->layer[AT(0.9, 0.05)], 1);
    CHECK_EQ(r->cover[AT(0.1, 0.9)], 0);
#undef AT
    /* without a surface, inside = covered: the overlap is the intersection of two triangles
     * of legs 0.8 shifted by 0.2, a triangle of legs 0.6 (area 0.18) */
    CHECK_NEAR((double)r->overlaps * 1e-4, 0.18, 0.01);
    CHECK_NEAR((double)(r->filled + r->overlaps) * 1e-4, 0.32 + 0.32 - 0.18, 0.01);
    CHECK_EQ(r->voids, 0);
    sm_slice_raster_destroy(r);
    sm_slice_destroy(s);
    sm_tetmesh_destroy(m);
}

/* ---- the shared meshes -------------------------------------------------------------------- */

static sm_mesh *load(const char *name)
{
    char path[512];
    sm_mesh *m = NULL;
    snprintf(path, sizeof path, "%s/%s", sm_test_data_dir(), name);
    REQUIRE(sm_read_mesh_file(path, NULL, &m, NULL) == SM_OK);
    return m;
}

static double seg_area(const sm_slice *s)
{
    double a = 0.0;
    for (size_t k = 0; k < s->nseg; k++) {
        const double *q = s->seg + 4 * k;
        a += 0.5 * (q[0] * q[3] - q[2] * q[1]);
    }
    return a;
}

/* Every mesh, every axis, two offsets: the oriented segments enclose a positive area, and
 * the parity raster finds that area to within the pixels along the outline. */
static void shared_meshes_inside_area(void)
{
    static const char *names[] = {"box.obj", "cylinder.obj", "pointy.obj", "sphere.obj",
                                  "torus.obj", "tube.obj", "bunny.obj"};
    static const double fr[] = {0.5, 0.37};
    for (size_t n = 0; n < sizeof names / sizeof names[0]; n++) {
        sm_mesh *m = load(names[n]);
        double lo[3], hi[3];
        sm_mesh_bbox(m, lo, hi);
        for (int axis = 0; axis < 3; axis++)
            for (size_t f = 0; f < 2; f++) {
                sm_slice *s = NULL;
                sm_slice_raster *r = NULL;
                int ua = axis == 0 ? 1 : 0, va = axis == 2 ? 1 : 2;
                double px = fmax(hi[ua] - lo[ua], hi[va] - lo[va]) / 400.0, area, len = 0.0;
                sm_slice_grid g = {lo[ua] - 2 * px, lo[va] - 2 * px, px,
                                   (int)((hi[ua] - lo[ua]) / px) + 4,
                                   (int)((hi[va] - lo[va]) / px) + 4};
                REQUIRE(sm_slice_create(m, NULL, axis, lo[axis] + fr[f] * (hi[axis] - lo[axis]),
                                        &s) == SM_OK);
                REQUIRE(sm_slice_rasterize(s, &g, &r) == SM_OK);
                area = seg_area(s);
                for (size_t k = 0; k < s->nseg; k++)
                    len += hypot(s->seg[4 * k + 2] - s->seg[4 * k], s->seg[4 * k + 3] - s->seg[4 * k + 1]);
                CHECK(area > 0.0);
                CHECK_NEAR((double)r->voids * px * px, area, 0.5 * len * px + 4 * px * px);
                CHECK_EQ(r->filled + r->overlaps + r->strays, 0);
                sm_slice_raster_destroy(r);
                sm_slice_destroy(s);
            }
        sm_mesh_destroy(m);
    }
}

/* The torus cut through its axis: two discs of radius r, r = half the extent along z. */
static void torus_section_is_two_discs(void)
{
    sm_mesh *m = load("torus.obj");
    sm_slice *s = NULL;
    double lo[3], hi[3], r, a;
    sm_mesh_bbox(m, lo, hi);
    r = 0.5 * (hi[2] - lo[2]);
    REQUIRE(sm_slice_create(m, NULL, 1, 0.5 * (lo[1] + hi[1]), &s) == SM_OK);
    a = seg_area(s);
    CHECK(a < 2 * M_PI * r * r);
    CHECK(a > 0.97 * 2 * M_PI * r * r);
    sm_slice_destroy(s);
    sm_mesh_destroy(m);
}

TEST_MAIN("slice", T(single_tet_triangle), T(single_tet_quad), T(cube_sections_sum_to_one),
          T(surface_segments_close), T(bad_arguments), T(out_of_memory), T(scan_triangle_area),
          T(cube_raster_covered_once), T(cube_raster_void),
          T(overlapping_tets_count_two), T(shared_meshes_inside_area),
          T(torus_section_is_two_discs))
