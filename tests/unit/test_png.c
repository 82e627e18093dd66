/* shellmesh: tests of the PNG writer and the cut-view pictures (proto/png.c): PNGs decoded
 * back with libpng, colours at known pixels (layer fill, void, overlap, outside), sink
 * failure and chunking, files, cut specs, bad input and allocation failure. */
#include "check.h"
#include "core/alloc.h"
#include "core/mesh.h"
#include "proto/png.h"
#include <png.h>
#include <sys/stat.h>

/* ---- sinks and decoding -------------------------------------------------------------------- */

typedef struct mem_sink {
    unsigned char *buf;
    size_t len, cap, calls, max_call;
    size_t fail_at;   /* fail once len would exceed this (0: never) */
} mem_sink;

static int mem_write(void *ud, const void *p, size_t n)
{
    mem_sink *m = ud;
    if (m->fail_at && m->len + n > m->fail_at)
        return -1;
    if (m->len + n > m->cap) {
        size_t cap = 2 * (m->len + n);
        unsigned char *b = realloc(m->buf, cap);
        if (!b)
            return -1;
        m->buf = b;
        m->cap = cap;
    }
    memcpy(m->buf + m->len, p, n);
    m->len += n;
    m->calls++;
    if (n > m->max_call)
        m->max_call = n;
    return 0;
}

/* Decodes an 8-bit RGB PNG; NULL when libpng refuses it or it is not 8-bit RGB. */
static unsigned char *decode(const void *buf, size_t n, int *w, int *h)
{
    png_image im;
    unsigned char *px;
    memset(&im, 0, sizeof im);
    im.version = PNG_IMAGE_VERSION;
    if (!png_image_begin_read_from_memory(&im, buf, n))
        return NULL;
    if (im.format != PNG_FORMAT_RGB) {
        png_image_free(&im);
        return NULL;
    }
    px = malloc(PNG_IMAGE_SIZE(im));
    if (!px || !png_image_finish_read(&im, NULL, px, 0, NULL)) {
        free(px);
        png_image_free(&im);
        return NULL;
    }
    *w = (int)im.width;
    *h = (int)im.height;
    return px;
}

static unsigned char *read_file(const char *path, size_t *n)
{
    FILE *f = fopen(path, "rb");
    unsigned char *b = NULL;
    long len;
    if (!f)
        return NULL;
    if (fseek(f, 0, SEEK_END) == 0 && (len = ftell(f)) > 0 && fseek(f, 0, SEEK_SET) == 0) {
        b = malloc((size_t)len);
        if (b && fread(b, 1, (size_t)len, f) != (size_t)len) {
            free(b);
            b = NULL;
        }
        *n = (size_t)len;
    }
    fclose(f);
    return b;
}

#define PX(img, w, x, y) ((img) + 3 * ((size_t)(y) * (size_t)(w) + (size_t)(x)))
#define CHECK_RGB(p, r_, g_, b_)     \
    do {                             \
        CHECK_EQ((p)[0], (r_));      \
        CHECK_EQ((p)[1], (g_));      \
        CHECK_EQ((p)[2], (b_));      \
    } while (0)

/* ---- meshes ------------------------------------------------------------------------------ */

/* The unit cube as an n^3 grid of cells, 6 Kuhn tets per cell, keeping only the cells for
 * which keep(i, j, k) is nonzero; its value - 1 is the layer. The surface is the cube's
 * boundary (two triangles per side, outward), sharing no points with the tets. */
typedef int (*keep_fn)(int i, int j, int k, int n);

static sm_tetmesh *make_cells(int n, keep_fn keep)
{
    static const int perms[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2},
                                    {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
    int n1 = n + 1, nl = 1;
    size_t np = (size_t)n1 * (size_t)n1 * (size_t)n1, t = 0, cells = 0;
    sm_tetmesh *m = NULL;
    for (int k = 0; k < n; k++)
        for (int j = 0; j < n; j++)
            for (int i = 0; i < n; i++)
                cells += keep(i, j, k, n) != 0;
    REQUIRE(sm_tetmesh_create(np, 6 * cells, &m) == SM_OK);
    for (int k = 0; k <= n; k++)
        for (int j = 0; j <= n; j++)
            for (int i = 0; i <= n; i++) {
                double *p = m->p + 3 * ((size_t)i + (size_t)n1 * ((size_t)j + (size_t)n1 * (size_t)k));
                p[0] = (double)i / n;
                p[1] = (double)j / n;
                p[2] = (double)k / n;
            }
    for (int k = 0; k < n; k++)
        for (int j = 0; j < n; j++)
            for (int i = 0; i < n; i++) {
                int lay = keep(i, j, k, n);
                if (!lay)
                    continue;
                if (lay > nl)
                    nl = lay;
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
                    m->layer[t] = lay - 1;
                    m->tri[t] = -1;
                    t++;
                }
            }
    m->nlayers = nl;
    return m;
}

static sm_mesh *unit_cube_surface(void)
{
    static const double v[8][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0},
                                   {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}};
    static const uint32_t t[12][3] = {{0, 2, 1}, {0, 3, 2}, {4, 5, 6}, {4, 6, 7},
                                      {0, 1, 5}, {0, 5, 4}, {1, 2, 6}, {1, 6, 5},
                                      {2, 3, 7}, {2, 7, 6}, {3, 0, 4}, {3, 4, 7}};
    sm_mesh *m = NULL;
    REQUIRE(sm_mesh_create(8, 12, &m) == SM_OK);
    memcpy(m->v, v, sizeof v);
    memcpy(m->t, t, sizeof t);
    return m;
}

/* Cells touching the cube's sides: layer 0 (the ring); the 2 x 2 x 2 core is empty. */
static int keep_ring(int i, int j, int k, int n)
{
    return i == 0 || j == 0 || k == 0 || i == n - 1 || j == n - 1 || k == n - 1;
}

/* Outer ring layer 0, next ring layer 1, the rest empty (n = 6). */
static int keep_two_rings(int i, int j, int k, int n)
{
    int d = i;
    int e[5] = {j, k, n - 1 - i, n - 1 - j, n - 1 - k};
    for (int c = 0; c < 5; c++)
        if (e[c] < d)
            d = e[c];
    return d == 0 ? 1 : d == 1 ? 2 : 0;
}

/* ---- PNG encoding ------------------------------------------------------------------------ */

static void png_round_trip(void)
{
    sm_image *img = NULL;
    mem_sink ms = {0};
    sm_sink sink = {mem_write, &ms};
    unsigned char *px;
    int w = 0, h = 0;
    REQUIRE(sm_image_create(37, 21, &img) == SM_OK);
    CHECK_RGB(PX(img->rgb, 37, 36, 20), 255, 255, 255);
    for (int y = 0; y < 21; y++)
        for (int x = 0; x < 37; x++) {
            uint8_t *p = PX(img->rgb, 37, x, y);
            p[0] = (uint8_t)(7 * x);
            p[1] = (uint8_t)(11 * y);
            p[2] = (uint8_t)(x ^ y);
        }
    CHECK_EQ(sm_png_write(img, &sink, NULL), SM_OK);
    CHECK(ms.len > 8 && memcmp(ms.buf, "\x89PNG\r\n\x1a\n", 8) == 0);
    px = decode(ms.buf, ms.len, &w, &h);
    REQUIRE(px != NULL);
    CHECK_EQ(w, 37);
    CHECK_EQ(h, 21);
    CHECK(memcmp(px, img->rgb, 37 * 21 * 3) == 0);
    CHECK_RGB(PX(px, 37, 5, 3), 35, 33, 6);
    free(px);
    free(ms.buf);
    sm_image_destroy(img);
    sm_image_destroy(NULL);
}

static void png_sink_failure_and_chunks(void)
{
    sm_image *img = NULL;
    mem_sink whole = {0};
    sm_sink sink = {mem_write, &whole};
    sm_report r;
    REQUIRE(sm_image_create(700, 600, &img) == SM_OK);
    {
        uint32_t x = 2463534242u;   /* xorshift noise: does not compress */
        for (size_t k = 0; k < 700 * 600 * 3; k++) {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            img->rgb[k] = (uint8_t)(x >> 24);
        }
    }
    REQUIRE(sm_png_write(img, &sink, NULL) == SM_OK);
    CHECK(whole.len > 700 * 600 * 3 / 2);
    CHECK(whole.max_call <= 64 * 1024);
    CHECK(whole.calls > 10);
    for (size_t at = 1; at < whole.len; at += whole.len / 7) {
        mem_sink part = {0};
        sm_sink s2 = {mem_write, &part};
        part.fail_at = at;
        sm_report_init(&r);
        CHECK_EQ(sm_png_write(img, &s2, &r), SM_EIO);
        free(part.buf);
    }
    sm_report_init(&r);
    CHECK_EQ(sm_png_write(NULL, &sink, &r), SM_EINVAL);
    CHECK(r.error[0] != 0);
    free(whole.buf);
    sm_image_destroy(img);
    {
        sm_image *bad = (sm_image *)1;
        CHECK_EQ(sm_image_create(0, 5, &bad), SM_EINVAL);
        CHECK(bad == NULL);
        CHECK_EQ(sm_image_create(5, 20000, &bad), SM_EINVAL);
    }
}

/* ---- cut specs --------------------------------------------------------------------------- */

static void parse_cut_specs(void)
{
    sm_preview_opts o;
    sm_report r;
    sm_preview_opts_default(&o);
    CHECK_EQ(o.axis, 2);
    CHECK_NEAR(o.offset, 0.5, 0);
    CHECK_EQ(o.size, 800);
    sm_report_init(&r);
    CHECK_EQ(sm_preview_parse_cut("x:0.3", &o, &r), SM_OK);
    CHECK_EQ(o.axis, 0);
    CHECK_NEAR(o.offset, 0.3, 0);
    CHECK_EQ(sm_preview_parse_cut("y", &o, &r), SM_OK);
    CHECK_EQ(o.axis, 1);
    CHECK_NEAR(o.offset, 0.3, 0);
    CHECK_EQ(sm_preview_parse_cut("z:1", &o, &r), SM_OK);
    CHECK_EQ(o.axis, 2);
    CHECK_NEAR(o.offset, 1.0, 0);
    CHECK_EQ(sm_preview_parse_cut("xyz", &o, &r), SM_OK);
    CHECK_EQ(o.axis, SM_PREVIEW_XYZ);
    CHECK_EQ(sm_preview_parse_cut("xyz:0", &o, &r), SM_OK);
    CHECK_NEAR(o.offset, 0.0, 0);
    {
        static const char *bad[] = {"", "w", "xy", "x:", "x:1.5", "z:-0.1", "z:0.5x", "x:nan",
                                    "xyz:2", "X:0.5"};
        for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
            sm_preview_opts before = o;
            sm_report_init(&r);
            CHECK_EQ(sm_preview_parse_cut(bad[k], &o, &r), SM_EINVAL);
            CHECK(r.error[0] != 0);
            CHECK_EQ(o.axis, before.axis);
        }
    }
    CHECK_EQ(sm_preview_parse_cut(NULL, &o, NULL), SM_EINVAL);
}

/* ---- cut views --------------------------------------------------------------------------- */

/* Image pixel of plane point (u, v) for a single square panel of the unit cube rendered
 * without legend at size 200: margin 6, scale 188. */
static void at(double u, double v, int *x, int *y)
{
    *x = (int)(6 + u * 188);
    *y = (int)(6 + (1 - v) * 188);
}

static void render_known_pixels(void)
{
    sm_tetmesh *t = make_cells(4, keep_ring);
    sm_mesh *s = unit_cube_surface();
    sm_preview_opts o;
    sm_preview_stats st;
    sm_image *img = NULL;
    mem_sink ms = {0};
    sm_sink sink = {mem_write, &ms};
    unsigned char *px;
    int w = 0, h = 0, x, y;
    sm_preview_opts_default(&o);
    o.size = 200;
    o.legend = 0;
    o.tet_edges = 0;
    o.offset = 0.4;   /* through the second layer of cells: a ring of cells around a void */
    REQUIRE(sm_preview_render(s, t, &o, &img, &st, NULL) == SM_OK);
    CHECK_EQ(st.width, 200);
    CHECK_EQ(st.height, 200);
    CHECK_EQ(st.panels, 1);
    CHECK_EQ(st.overlaps, 0);
    CHECK_EQ(st.strays, 0);
    CHECK_NEAR((double)st.inside, 188.0 * 188.0, 1.0);
    CHECK_NEAR((double)st.voids / (double)st.inside, 0.25, 0.01);
    CHECK_EQ(st.sections, 12 * 6);
    REQUIRE(sm_png_write(img, &sink, NULL) == SM_OK);
    px = decode(ms.buf, ms.len, &w, &h);
    REQUIRE(px != NULL);
    CHECK_EQ(w, 200);
    CHECK_EQ(h, 200);
    CHECK(memcmp(px, img->rgb, (size_t)w * (size_t)h * 3) == 0);
    /* a ring cell: layer 0 fill */
    at(0.1, 0.15, &x, &y);
    CHECK_RGB(PX(px, w, x, y), 110, 165, 230);
    at(0.9, 0.6, &x, &y);
    CHECK_RGB(PX(px, w, x, y), 110, 165, 230);
    /* the core: void pink or its hatching */
    at(0.5, 0.5, &x, &y);
    {
        const unsigned char *p = PX(px, w, x, y);
        CHECK((p[0] == 255 && p[1] == 214 && p[2] == 222) ||
              (p[0] == 228 && p[1] == 70 && p[2] == 95));
    }
    /* in the margin: white; on the outline: black */
    CHECK_RGB(PX(px, w, 2, 100), 255, 255, 255);
    CHECK_RGB(PX(px, w, 199, 199), 255, 255, 255);
    at(0.0, 0.5, &x, &y);
    CHECK_RGB(PX(px, w, x, y), 0, 0, 0);
    free(px);
    free(ms.buf);
    sm_image_destroy(img);
    sm_mesh_destroy(s);
    sm_tetmesh_destroy(t);
}

/* Two layers, outlines and legend on: layer colours alternate, outlines are darker. */
static void render_layers_and_legend(void)
{
    sm_tetmesh *t = make_cells(6, keep_two_rings);
    sm_mesh *s = unit_cube_surface();
    sm_preview_opts o;
    sm_preview_stats st;
    sm_image *img = NULL;
    int x, y, dark = 0, blue = 0, orange = 0;
    sm_preview_opts_default(&o);
    REQUIRE(sm_preview_parse_cut("y:0.45", &o, NULL) == SM_OK);
    REQUIRE(sm_preview_render(s, t, &o, &img, &st, NULL) == SM_OK);
    CHECK_EQ(t->nlayers, 2);
    CHECK(st.width == 800 || st.height == 800);
    CHECK(st.width <= 800 && st.height <= 800);
    CHECK(st.height > st.width);   /* a square panel plus the legend below */
    CHECK_NEAR((double)st.voids / (double)st.inside, 4.0 / 36.0, 0.01);
    for (y = 0; y < img->h; y++)
        for (x = 0; x < img->w; x++) {
            const uint8_t *p = PX(img->rgb, img->w, x, y);
            blue += p[0] == 110 && p[1] == 165 && p[2] == 230;
            orange += p[0] == 250 && p[1] == 185 && p[2] == 90;
            /* outline pixels: between the blue and 0.55 x the blue (60, 90, 126) */
            dark += p[0] >= 60 && p[0] < 100 && p[1] > p[0] && p[2] > p[1] && p[2] < 215;
        }
    /* areas: ring 0 is 20/36 of the section, ring 1 12/36 */
    CHECK(blue > orange);
    CHECK(orange > 10000);
    CHECK(dark > 500);
    sm_image_destroy(img);
    sm_mesh_destroy(s);
    sm_tetmesh_destroy(t);
}

/* A duplicated cell overlaps: magenta there; xyz gives three panels side by side. */
static void render_overlap_and_xyz(void)
{
    sm_tetmesh *t = make_cells(4, keep_ring), *t2 = NULL;
    sm_mesh *s = unit_cube_surface();
    sm_preview_opts o;
    sm_preview_stats st;
    sm_image *img = NULL;
    int x, y;
    /* append copies of the first 6 tets (cell (0, 0, 0)) */
    REQUIRE(sm_tetmesh_create(t->np, t->ntet + 6, &t2) == SM_OK);
    memcpy(t2->p, t->p, 3 * t->np * sizeof *t->p);
    memcpy(t2->tet, t->tet, 4 * t->ntet * sizeof *t->tet);
    memcpy(t2->tet + 4 * t->ntet, t->tet, 4 * 6 * sizeof *t->tet);
    for (size_t k = 0; k < t2->ntet; k++)
        t2->layer[k] = 0;
    t2->nlayers = 1;
    sm_preview_opts_default(&o);
    o.size = 200;
    o.legend = 0;
    o.tet_edges = 0;
    o.offset = 0.1;
    REQUIRE(sm_preview_render(s, t2, &o, &img, &st, NULL) == SM_OK);
    CHECK_NEAR((double)st.overlaps, 47.0 * 47.0, 200.0);
    at(0.12, 0.12, &x, &y);
    CHECK_RGB(PX(img->rgb, img->w, x, y), 210, 0, 190);
    at(0.5, 0.5, &x, &y);
    CHECK_RGB(PX(img->rgb, img->w, x, y), 110, 165, 230);   /* bottom cells: all kept */
    sm_image_destroy(img);
    img = NULL;
    o.axis = SM_PREVIEW_XYZ;
    o.size = 600;
    REQUIRE(sm_preview_render(s, t2, &o, &img, &st, NULL) == SM_OK);
    CHECK_EQ(st.panels, 3);
    CHECK_EQ(st.width, 600);
    CHECK(st.height > 150 && st.height < 250);
    CHECK(st.overlaps > 0);
    sm_image_destroy(img);
    sm_mesh_destroy(s);
    sm_tetmesh_destroy(t);
    sm_tetmesh_destroy(t2);
}

/* An overlap a few pixels large gets a magenta ring that makes it visible: two copies of a
 * small tet at the centre of the unit square (its section about 9 px across), beside a big
 * tet that only sets the picture's extent. */
static void render_small_overlap_ringed(void)
{
    static const double pts[] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1,
                                 0.5, 0.5, 0.4, 0.6, 0.5, 0.4, 0.5, 0.6, 0.4, 0.5, 0.5, 0.6,
                                 1, 1, 1};
    static const uint32_t tets[] = {0, 1, 2, 3, 4, 5, 6, 7, 4, 5, 6, 7};
    sm_tetmesh *t = NULL;
    sm_preview_opts o;
    sm_preview_stats st;
    sm_image *img = NULL;
    size_t magenta = 0, far = 0;
    REQUIRE(sm_tetmesh_create(9, 3, &t) == SM_OK);
    memcpy(t->p, pts, sizeof pts);
    memcpy(t->tet, tets, sizeof tets);
    t->layer[0] = t->layer[1] = t->layer[2] = 0;
    t->nlayers = 1;
    sm_preview_opts_default(&o);
    o.size = 200;
    o.legend = 0;
    REQUIRE(sm_preview_render(NULL, t, &o, &img, &st, NULL) == SM_OK);
    CHECK(st.overlaps > 20 && st.overlaps < 80);
    for (int y = 0; y < img->h; y++)
        for (int x = 0; x < img->w; x++) {
            const uint8_t *p = PX(img->rgb, img->w, x, y);
            if (p[0] == 210 && p[1] == 0 && p[2] == 190) {
                magenta++;
                /* the section spans about (100..110, 90..100) */
                far += hypot(x - 105.0, y - 95.0) > 9.0;
            }
        }
    /* a ring of radius about 13 px, 2 px wide, anti-aliased: some 80 pixels of full colour */
    CHECK(magenta > 60);
    CHECK(far > 50);
    sm_image_destroy(img);
    sm_tetmesh_destroy(t);
}

/* A tet reaching far outside the picture (1e12 units) is clipped, not walked pixel by pixel,
 * and counts as a stray where it leaves the surface; 20 layers label their repeated colours. */
static void render_far_tet_and_many_layers(void)
{
    sm_tetmesh *t = make_cells(4, keep_ring), *t2 = NULL;
    sm_mesh *s = unit_cube_surface();
    sm_preview_opts o;
    sm_preview_stats st;
    sm_image *img = NULL;
    size_t np = t->np + 1;
    REQUIRE(sm_tetmesh_create(np, t->ntet + 1, &t2) == SM_OK);
    memcpy(t2->p, t->p, 3 * t->np * sizeof *t->p);
    t2->p[3 * t->np] = 1e12;
    t2->p[3 * t->np + 1] = 0.5;
    t2->p[3 * t->np + 2] = 0.5;
    memcpy(t2->tet, t->tet, 4 * t->ntet * sizeof *t->tet);
    /* a tet on an x = 1 boundary face of cell (3, 1, 1) and the far point */
    {
        uint32_t n1 = 5, a = 4 + n1 * (1 + n1 * 1), b = 4 + n1 * (2 + n1 * 1),
                 c = 4 + n1 * (1 + n1 * 2);
        uint32_t v[4] = {a, b, c, (uint32_t)t->np};
        memcpy(t2->tet + 4 * t->ntet, v, sizeof v);
    }
    for (size_t k = 0; k < t2->ntet; k++)
        t2->layer[k] = (int32_t)(k % 20);
    t2->nlayers = 20;
    sm_preview_opts_default(&o);
    o.axis = 2;
    o.offset = 0.3;
    REQUIRE(sm_preview_render(s, t2, &o, &img, &st, NULL) == SM_OK);
    CHECK(st.strays > 1000);
    CHECK(img->w == 800 || img->h == 800);
    sm_image_destroy(img);
    sm_mesh_destroy(s);
    sm_tetmesh_destroy(t);
    sm_tetmesh_destroy(t2);
}

/* Small pictures of several layers have no room for the legend: it is left out (the same
 * pixels as with legend = 0) instead of refusing a size in the documented range; at 800 px
 * the same mesh keeps it. */
static void small_size_drops_legend(void)
{
    sm_tetmesh *t = make_cells(6, keep_two_rings);
    sm_mesh *s = unit_cube_surface();
    sm_preview_opts o, bare;
    sm_image *img = NULL, *ref = NULL;
    sm_preview_opts_default(&o);
    for (int axis = 0; axis <= SM_PREVIEW_XYZ; axis++) {
        o.axis = axis;
        o.size = 64;
        bare = o;
        bare.legend = 0;
        REQUIRE(sm_preview_render(s, t, &o, &img, NULL, NULL) == SM_OK);
        REQUIRE(sm_preview_render(s, t, &bare, &ref, NULL, NULL) == SM_OK);
        CHECK(img->w == 64 || img->h == 64);
        CHECK_EQ(img->w, ref->w);
        CHECK_EQ(img->h, ref->h);
        CHECK(img->w == ref->w && img->h == ref->h &&
              memcmp(img->rgb, ref->rgb, (size_t)img->w * (size_t)img->h * 3) == 0);
        sm_image_destroy(img);
        sm_image_destroy(ref);
        o.size = 800;
        bare.size = 800;
        REQUIRE(sm_preview_render(s, t, &o, &img, NULL, NULL) == SM_OK);
        REQUIRE(sm_preview_render(s, t, &bare, &ref, NULL, NULL) == SM_OK);
        CHECK(img->w < ref->w || img->h > ref->h);   /* room kept for labels and legend */
        sm_image_destroy(img);
        sm_image_destroy(ref);
    }
    sm_mesh_destroy(s);
    sm_tetmesh_destroy(t);
}

static void preview_sink_and_file(void)
{
    sm_tetmesh *t = make_cells(4, keep_ring);
    sm_mesh *s = unit_cube_surface();
    sm_preview_opts o;
    mem_sink ms = {0};
    sm_sink sink = {mem_write, &ms};
    char path[] = "/tmp/sm_test_png_XXXXXX";
    char file[64];
    unsigned char *buf, *px;
    size_t n = 0;
    int w = 0, h = 0, fd = mkstemp(path);
    struct stat sb;
    sm_report r;
    REQUIRE(fd >= 0);
    close(fd);
    unlink(path);
    REQUIRE(mkdir(path, 0700) == 0);
    snprintf(file, sizeof file, "%s/cut.png", path);
    sm_preview_opts_default(&o);
    o.axis = 0;
    o.size = 300;
    REQUIRE(sm_preview_write_png(s, t, &o, &sink, NULL) == SM_OK);
    px = decode(ms.buf, ms.len, &w, &h);
    REQUIRE(px != NULL);
    CHECK(w == 300 || h == 300);
    free(px);
    sm_report_init(&r);
    REQUIRE(sm_preview_write_png_file(s, t, &o, file, &r) == SM_OK);
    buf = read_file(file, &n);
    REQUIRE(buf != NULL);
    CHECK_EQ(n, ms.len);
    CHECK(memcmp(buf, ms.buf, n) == 0);
    free(buf);
    unlink(file);
    /* bad options: no file */
    o.size = 10;
    sm_report_init(&r);
    CHECK_EQ(sm_preview_write_png_file(s, t, &o, file, &r), SM_EINVAL);
    CHECK(strstr(r.error, "size") != NULL);
    CHECK(stat(file, &sb) != 0);
    /* unwritable path */
    o.size = 300;
    sm_report_init(&r);
    snprintf(file, sizeof file, "%s/no/such/dir.png", path);
    CHECK_EQ(sm_preview_write_png_file(s, t, &o, file, &r), SM_EIO);
    CHECK(strstr(r.error, "dir.png") != NULL);
    rmdir(path);
    free(ms.buf);
    sm_mesh_destroy(s);
    sm_tetmesh_destroy(t);
}

static void bad_input(void)
{
    sm_tetmesh *t = make_cells(2, keep_ring);
    sm_mesh *s = unit_cube_surface();
    sm_preview_opts o;
    sm_image *img = (sm_image *)1;
    sm_report r;
    sm_preview_opts_default(&o);
    sm_report_init(&r);
    CHECK_EQ(sm_preview_render(NULL, NULL, &o, &img, NULL, &r), SM_EINVAL);
    CHECK(img == NULL);
    CHECK(r.error[0] != 0);
    o.axis = 4;
    CHECK_EQ(sm_preview_render(s, t, &o, &img, NULL, NULL), SM_EINVAL);
    o.axis = 1;
    o.offset = 1.5;
    CHECK_EQ(sm_preview_render(s, t, &o, &img, NULL, NULL), SM_EINVAL);
    o.offset = 0.5;
    t->tet[5] = (uint32_t)t->np;
    sm_report_init(&r);
    CHECK_EQ(sm_preview_render(s, t, &o, &img, NULL, &r), SM_EINVAL);
    CHECK(strstr(r.error, "tet 1") != NULL);
    t->tet[5] = 0;
    s->v[4] = NAN;
    CHECK_EQ(sm_preview_render(s, t, &o, &img, NULL, NULL), SM_EINVAL);
    s->v[4] = 0.0;
    /* surface only, tets only */
    CHECK_EQ(sm_preview_render(s, NULL, &o, &img, NULL, NULL), SM_OK);
    sm_image_destroy(img);
    CHECK_EQ(sm_preview_render(NULL, t, &o, &img, NULL, NULL), SM_OK);
    sm_image_destroy(img);
    sm_mesh_destroy(s);
    sm_tetmesh_destroy(t);
}

static void out_of_memory(void)
{
    sm_tetmesh *t = make_cells(4, keep_ring);
    sm_mesh *s = unit_cube_surface();
    sm_preview_opts o;
    int ok = 0;
    sm_preview_opts_default(&o);
    o.axis = SM_PREVIEW_XYZ;
    o.size = 120;
    for (unsigned long n = 1; n < 80; n++) {
        mem_sink ms = {0};
        sm_sink sink = {mem_write, &ms};
        sm_status st;
        sm_alloc_fail_after(n);
        st = sm_preview_write_png(s, t, &o, &sink, NULL);
        sm_alloc_fail_after(0);
        CHECK(st == SM_OK || st == SM_ENOMEM);
        ok += st == SM_OK;
        free(ms.buf);
    }
    CHECK(ok > 0);
    sm_mesh_destroy(s);
    sm_tetmesh_destroy(t);
}

TEST_MAIN("png", T(png_round_trip), T(png_sink_failure_and_chunks), T(parse_cut_specs),
          T(render_known_pixels), T(render_layers_and_legend), T(render_overlap_and_xyz),
          T(render_small_overlap_ringed),
          T(render_far_tet_and_many_layers), T(small_size_drops_legend),
          T(preview_sink_and_file), T(bad_input), T(out_of_memory))
