/* shellmesh: cut-view pictures (issue 6, part 4): rasterises the plane sections of
 * core/slice.h into an RGB image (fills by layer, anti-aliased lines, a 5x7 bitmap font for
 * the legend) and encodes it as PNG with libpng through an sm_sink. */
#include "png.h"
#include <math.h>
#include <png.h>
#include <setjmp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "../core/alloc.h"
#include "../core/slice.h"
#include "write_impl.h"

/* ---- images ------------------------------------------------------------------------------ */

sm_status sm_image_create(int w, int h, sm_image **out)
{
    sm_image *img;
    *out = NULL;
    if (w < 1 || h < 1 || w > 16384 || h > 16384)
        return SM_EINVAL;
    img = sm_malloc_array(1, sizeof *img);
    if (!img)
        return SM_ENOMEM;
    img->w = w;
    img->h = h;
    img->rgb = sm_malloc_array((size_t)w * (size_t)h, 3);
    if (!img->rgb) {
        sm_free(img);
        return SM_ENOMEM;
    }
    memset(img->rgb, 255, (size_t)w * (size_t)h * 3);
    *out = img;
    return SM_OK;
}

void sm_image_destroy(sm_image *img)
{
    if (!img)
        return;
    sm_free(img->rgb);
    sm_free(img);
}

/* ---- PNG encoding ------------------------------------------------------------------------ */

typedef struct png_ctx {
    sm__out out;
    char msg[160];
} png_ctx;

static void png_on_error(png_structp png, png_const_charp msg)
{
    png_ctx *c = png_get_error_ptr(png);
    snprintf(c->msg, sizeof c->msg, "%s", msg ? msg : "libpng error");
    png_longjmp(png, 1);
}

static void png_on_warning(png_structp png, png_const_charp msg)
{
    (void)png;
    (void)msg;
}

static void png_on_write(png_structp png, png_bytep data, size_t n)
{
    png_ctx *c = png_get_io_ptr(png);
    sm__out_bytes(&c->out, data, n);
    if (!sm__out_ok(&c->out))
        png_error(png, "sink failed");
}

static void png_on_flush(png_structp png)
{
    (void)png;
}

/* The libpng part, kept apart so that nothing it changes is live across the longjmp. */
static int png_encode(png_structp png, png_infop info, const sm_image *img)
{
    if (setjmp(png_jmpbuf(png)))
        return -1;
    png_set_IHDR(png, info, (png_uint_32)img->w, (png_uint_32)img->h, 8, PNG_COLOR_TYPE_RGB,
                 PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    png_write_info(png, info);
    for (int y = 0; y < img->h; y++)
        png_write_row(png, img->rgb + (size_t)y * (size_t)img->w * 3);
    png_write_end(png, info);
    return 0;
}

sm_status sm_png_write(const sm_image *img, const sm_sink *sink, sm_report *r)
{
    png_ctx c;
    png_structp png = NULL;
    png_infop info = NULL;
    sm_status st;
    if (!img || !img->rgb || img->w < 1 || img->h < 1 || !sink || !sink->write) {
        sm_report_error(r, "png: no image or sink");
        return SM_EINVAL;
    }
    memset(&c, 0, sizeof c);
    st = sm__out_init(&c.out, sink, SM__OUT_CHUNK);
    if (st != SM_OK)
        return st;
    png = png_create_write_struct(PNG_LIBPNG_VER_STRING, &c, png_on_error, png_on_warning);
    if (png)
        info = png_create_info_struct(png);
    if (!png || !info) {
        st = SM_ENOMEM;
        goto done;
    }
    png_set_write_fn(png, &c, png_on_write, png_on_flush);
    if (png_encode(png, info, img) != 0) {
        st = sm__out_ok(&c.out) ? SM_EINTERNAL : c.out.status;
        if (st == SM_EINTERNAL)
            sm_report_error(r, "png: %s", c.msg);
    }
done:
    png_destroy_write_struct(png ? &png : NULL, info ? &info : NULL);
    {
        sm_status fin = sm__out_finish(&c.out);
        if (st == SM_OK)
            st = fin;
    }
    return st;
}

static sm_status produce_image(void *ud, const sm_sink *sink, sm_report *r)
{
    return sm_png_write(ud, sink, r);
}

sm_status sm_png_write_file(const sm_image *img, const char *path, sm_report *r)
{
    if (!img || !img->rgb) {
        sm_report_error(r, "png: no image");
        return SM_EINVAL;
    }
    return sm__write_file(path, produce_image, (void *)img, r);
}

/* ---- drawing primitives ------------------------------------------------------------------ */

typedef struct rgb {
    uint8_t r, g, b;
} rgb;

/* A clip rectangle [x0, x1) x [y0, y1) inside the image. */
typedef struct clip {
    int x0, y0, x1, y1;
} clip;

static void blend(sm_image *img, int x, int y, rgb c, double a)
{
    uint8_t *p = img->rgb + 3 * ((size_t)y * (size_t)img->w + (size_t)x);
    if (a >= 1.0) {
        p[0] = c.r;
        p[1] = c.g;
        p[2] = c.b;
    } else if (a > 0.0) {
        p[0] = (uint8_t)lrint(p[0] + a * (c.r - p[0]));
        p[1] = (uint8_t)lrint(p[1] + a * (c.g - p[1]));
        p[2] = (uint8_t)lrint(p[2] + a * (c.b - p[2]));
    }
}

static void fill_rect(sm_image *img, int x0, int y0, int w, int h, rgb c)
{
    for (int y = y0 < 0 ? 0 : y0; y < y0 + h && y < img->h; y++)
        for (int x = x0 < 0 ? 0 : x0; x < x0 + w && x < img->w; x++)
            blend(img, x, y, c, 1.0);
}

/* Where fn(ud, x, y) is nonzero, a line is drawn in colour c instead of its own. */
typedef struct line_recolor {
    int (*fn)(void *ud, int x, int y);
    void *ud;
    rgb c;
} line_recolor;

/* Clips segment (ax, ay)-(bx, by) to the clip rectangle grown by pad (Liang-Barsky), so
 * that points far outside the picture (a stray tet) cost nothing; 0 when nothing is left. */
static int clip_segment(const clip *cl, double pad, double *ax, double *ay, double *bx,
                        double *by)
{
    double t0 = 0.0, t1 = 1.0, dx = *bx - *ax, dy = *by - *ay;
    double p[4] = {-dx, dx, -dy, dy};
    double q[4] = {*ax - (cl->x0 - pad), (cl->x1 + pad) - *ax, *ay - (cl->y0 - pad),
                   (cl->y1 + pad) - *ay};
    if (!isfinite(dx) || !isfinite(dy))
        return 0;
    for (int k = 0; k < 4; k++) {
        if (p[k] == 0.0) {
            if (q[k] < 0.0)
                return 0;
        } else {
            double t = q[k] / p[k];
            if (p[k] < 0.0) {
                if (t > t1) return 0;
                if (t > t0) t0 = t;
            } else {
                if (t < t0) return 0;
                if (t < t1) t1 = t;
            }
        }
    }
    *bx = *ax + t1 * dx;
    *by = *ay + t1 * dy;
    *ax = *ax + t0 * dx;
    *ay = *ay + t0 * dy;
    return 1;
}

/* Anti-aliased segment of width wd between (ax, ay) and (bx, by) in continuous image
 * coordinates (pixel (x, y) spans [x, x + 1) x [y, y + 1)), opacity alpha, clipped. Each pixel
 * is painted once, with coverage from its centre's distance to the segment. */
static void draw_line(sm_image *img, const clip *cl, double ax, double ay, double bx,
                      double by, double wd, rgb c, double alpha, const line_recolor *rc)
{
    double dx, dy, len2, r = 0.5 * wd;
    int steep;
    double lo, hi, reach;
    if (!clip_segment(cl, r + 2.0, &ax, &ay, &bx, &by))
        return;
    dx = bx - ax;
    dy = by - ay;
    len2 = dx * dx + dy * dy;
    steep = fabs(dy) > fabs(dx);
    /* iterate along the major axis; across it, far enough for any centre within r + 1 */
    lo = steep ? fmin(ay, by) : fmin(ax, bx);
    hi = steep ? fmax(ay, by) : fmax(ax, bx);
    reach = (r + 1.0) * (len2 > 0 ? sqrt(len2) / fmax(fabs(steep ? dy : dx), 1e-300) : 1.0);
    if (reach > r + 3.0)
        reach = r + 3.0;
    for (int m = (int)floor(lo - r - 1); m <= (int)ceil(hi + r); m++) {
        double mc = m + 0.5, t, across;
        int n0, n1;
        if (steep) {
            t = dy != 0 ? (mc - ay) / dy : 0.0;
        } else {
            t = dx != 0 ? (mc - ax) / dx : 0.0;
        }
        t = t < 0 ? 0 : t > 1 ? 1 : t;
        across = steep ? ax + t * dx : ay + t * dy;
        n0 = (int)floor(across - reach);
        n1 = (int)ceil(across + reach);
        for (int n = n0; n <= n1; n++) {
            int x = steep ? n : m, y = steep ? m : n;
            double px, py, s, ex, ey, d, cov;
            if (x < cl->x0 || x >= cl->x1 || y < cl->y0 || y >= cl->y1)
                continue;
            px = x + 0.5;
            py = y + 0.5;
            s = len2 > 0 ? ((px - ax) * dx + (py - ay) * dy) / len2 : 0.0;
            s = s < 0 ? 0 : s > 1 ? 1 : s;
            ex = px - (ax + s * dx);
            ey = py - (ay + s * dy);
            d = sqrt(ex * ex + ey * ey);
            cov = r + 0.5 - d;
            if (cov <= 0)
                continue;
            blend(img, x, y, rc && rc->fn(rc->ud, x, y) ? rc->c : c, alpha * (cov > 1 ? 1 : cov));
        }
    }
}

/* ---- 5x7 bitmap font (and one descender row) --------------------------------------------------------------------- */

typedef struct glyph {
    char c;
    const char *rows[8];   /* row 7 holds descenders */
} glyph;

static const glyph font[] = {
    {'0', {".###.", "#...#", "#..##", "#.#.#", "##..#", "#...#", ".###.", "....."}},
    {'1', {"..#..", ".##..", "..#..", "..#..", "..#..", "..#..", ".###.", "....."}},
    {'2', {".###.", "#...#", "....#", "...#.", "..#..", ".#...", "#####", "....."}},
    {'3', {"#####", "...#.", "..#..", "...#.", "....#", "#...#", ".###.", "....."}},
    {'4', {"...#.", "..##.", ".#.#.", "#..#.", "#####", "...#.", "...#.", "....."}},
    {'5', {"#####", "#....", "####.", "....#", "....#", "#...#", ".###.", "....."}},
    {'6', {"..##.", ".#...", "#....", "####.", "#...#", "#...#", ".###.", "....."}},
    {'7', {"#####", "....#", "...#.", "..#..", ".#...", ".#...", ".#...", "....."}},
    {'8', {".###.", "#...#", "#...#", ".###.", "#...#", "#...#", ".###.", "....."}},
    {'9', {".###.", "#...#", "#...#", ".####", "....#", "...#.", ".##..", "....."}},
    {'.', {".....", ".....", ".....", ".....", ".....", ".##..", ".##..", "....."}},
    {',', {".....", ".....", ".....", ".....", ".....", ".##..", "..#..", ".#..."}},
    {'%', {"##...", "##..#", "...#.", "..#..", ".#...", "#..##", "...##", "....."}},
    {':', {".....", ".##..", ".##..", ".....", ".##..", ".##..", ".....", "....."}},
    {'=', {".....", ".....", "#####", ".....", "#####", ".....", ".....", "....."}},
    {'(', {"...#.", "..#..", ".#...", ".#...", ".#...", "..#..", "...#.", "....."}},
    {')', {".#...", "..#..", "...#.", "...#.", "...#.", "..#..", ".#...", "....."}},
    {'-', {".....", ".....", ".....", "#####", ".....", ".....", ".....", "....."}},
    {'+', {".....", "..#..", "..#..", "#####", "..#..", "..#..", ".....", "....."}},
    {'/', {".....", "....#", "...#.", "..#..", ".#...", "#....", ".....", "....."}},
    {'a', {".....", ".....", ".###.", "....#", ".####", "#...#", ".####", "....."}},
    {'b', {"#....", "#....", "#.##.", "##..#", "#...#", "#...#", "####.", "....."}},
    {'c', {".....", ".....", ".###.", "#....", "#....", "#...#", ".###.", "....."}},
    {'d', {"....#", "....#", ".##.#", "#..##", "#...#", "#...#", ".####", "....."}},
    {'e', {".....", ".....", ".###.", "#...#", "#####", "#....", ".###.", "....."}},
    {'f', {"..##.", ".#..#", ".#...", "###..", ".#...", ".#...", ".#...", "....."}},
    {'g', {".....", ".....", ".####", "#...#", "#...#", ".####", "....#", ".###."}},
    {'h', {"#....", "#....", "#.##.", "##..#", "#...#", "#...#", "#...#", "....."}},
    {'i', {"..#..", ".....", ".##..", "..#..", "..#..", "..#..", ".###.", "....."}},
    {'j', {"...#.", ".....", "..##.", "...#.", "...#.", "...#.", "#..#.", ".##.."}},
    {'k', {"#....", "#....", "#..#.", "#.#..", "##...", "#.#..", "#..#.", "....."}},
    {'l', {".##..", "..#..", "..#..", "..#..", "..#..", "..#..", ".###.", "....."}},
    {'m', {".....", ".....", "##.#.", "#.#.#", "#.#.#", "#...#", "#...#", "....."}},
    {'n', {".....", ".....", "#.##.", "##..#", "#...#", "#...#", "#...#", "....."}},
    {'o', {".....", ".....", ".###.", "#...#", "#...#", "#...#", ".###.", "....."}},
    {'p', {".....", ".....", "####.", "#...#", "#...#", "####.", "#....", "#...."}},
    {'q', {".....", ".....", ".####", "#...#", "#...#", ".####", "....#", "....#"}},
    {'r', {".....", ".....", "#.##.", "##..#", "#....", "#....", "#....", "....."}},
    {'s', {".....", ".....", ".###.", "#....", ".###.", "....#", "####.", "....."}},
    {'t', {".#...", ".#...", "###..", ".#...", ".#...", ".#..#", "..##.", "....."}},
    {'u', {".....", ".....", "#...#", "#...#", "#...#", "#..##", ".##.#", "....."}},
    {'v', {".....", ".....", "#...#", "#...#", "#...#", ".#.#.", "..#..", "....."}},
    {'w', {".....", ".....", "#...#", "#...#", "#.#.#", "#.#.#", ".#.#.", "....."}},
    {'x', {".....", ".....", "#...#", ".#.#.", "..#..", ".#.#.", "#...#", "....."}},
    {'y', {".....", ".....", "#...#", "#...#", "#...#", ".####", "....#", ".###."}},
    {'z', {".....", ".....", "#####", "...#.", "..#..", ".#...", "#####", "....."}},
};

static const glyph *find_glyph(char c)
{
    if (c >= 'A' && c <= 'Z')
        c = (char)(c - 'A' + 'a');
    for (size_t i = 0; i < sizeof font / sizeof font[0]; i++)
        if (font[i].c == c)
            return &font[i];
    return NULL;   /* space and anything unknown: blank */
}

/* Width in pixels of s at scale sc: 6 sc per character, no trailing gap. */
static int text_width(const char *s, int sc)
{
    int n = (int)strlen(s);
    return n > 0 ? n * 6 * sc - sc : 0;
}

/* Draws s with its top-left corner at (x, y), 7 sc pixels tall plus sc for descenders. */
static void draw_text(sm_image *img, int x, int y, int sc, const char *s, rgb c)
{
    for (; *s; s++, x += 6 * sc) {
        const glyph *g = find_glyph(*s);
        if (!g)
            continue;
        for (int row = 0; row < 8; row++)
            for (int col = 0; col < 5; col++)
                if (g->rows[row][col] == '#')
                    fill_rect(img, x + col * sc, y + row * sc, sc, sc, c);
    }
}

/* ---- the cut view ------------------------------------------------------------------------ */

#define PALETTE_N 8

/* Layer fills: distinct, light enough for black and dark outlines on top, and none of them
 * close to the void pink or the overlap magenta. */
static const rgb palette[PALETTE_N] = {
    {110, 165, 230},  /* blue */
    {250, 185, 90},   /* orange */
    {125, 200, 120},  /* green */
    {185, 150, 225},  /* violet */
    {235, 220, 95},   /* yellow */
    {100, 200, 200},  /* teal */
    {200, 165, 120},  /* tan */
    {165, 170, 180},  /* grey */
};
static const rgb c_black = {0, 0, 0};
static const rgb c_text = {30, 30, 30};
static const rgb c_void = {255, 214, 222};
static const rgb c_hatch = {228, 70, 95};
static const rgb c_overlap = {210, 0, 190};
static const rgb c_overlap_edge = {110, 0, 100};

static rgb layer_fill(int32_t layer)
{
    return palette[(layer < 0 ? 0 : layer) % PALETTE_N];
}

static rgb darker(rgb c, double f)
{
    rgb d = {(uint8_t)(c.r * f), (uint8_t)(c.g * f), (uint8_t)(c.b * f)};
    return d;
}

void sm_preview_opts_default(sm_preview_opts *o)
{
    o->axis = 2;
    o->offset = 0.5;
    o->size = 800;
    o->legend = 1;
    o->tet_edges = 1;
}

sm_status sm_preview_parse_cut(const char *spec, sm_preview_opts *o, sm_report *r)
{
    const char *colon;
    size_t n;
    int axis;
    if (!spec || !*spec) {
        sm_report_error(r, "cut: empty (use x|y|z[:fraction] or xyz[:fraction])");
        return SM_EINVAL;
    }
    colon = strchr(spec, ':');
    n = colon ? (size_t)(colon - spec) : strlen(spec);
    if (n == 1 && spec[0] >= 'x' && spec[0] <= 'z')
        axis = spec[0] - 'x';
    else if (n == 3 && strncmp(spec, "xyz", 3) == 0)
        axis = SM_PREVIEW_XYZ;
    else {
        sm_report_error(r, "cut '%s': axis must be x, y, z or xyz", spec);
        return SM_EINVAL;
    }
    if (colon) {
        char *end = NULL;
        double f = strtod(colon + 1, &end);
        if (end == colon + 1 || *end || !(f >= 0.0 && f <= 1.0)) {
            sm_report_error(r, "cut '%s': offset must be a fraction in [0, 1]", spec);
            return SM_EINVAL;
        }
        o->offset = f;
    }
    o->axis = axis;
    return SM_OK;
}

static sm_status check_input(const sm_mesh *s, const sm_tetmesh *t, const sm_preview_opts *o,
                             sm_report *r)
{
    if (!o || o->axis < 0 || o->axis > SM_PREVIEW_XYZ) {
        sm_report_error(r, "preview: axis must be 0..2 (x, y, z) or 3 (xyz)");
        return SM_EINVAL;
    }
    if (!(o->offset >= 0.0 && o->offset <= 1.0)) {
        sm_report_error(r, "preview: offset must be a fraction in [0, 1]");
        return SM_EINVAL;
    }
    if (o->size < 64 || o->size > 4096) {
        sm_report_error(r, "preview: size must be 64..4096 pixels");
        return SM_EINVAL;
    }
    if ((!s || s->nt == 0) && (!t || t->ntet == 0)) {
        sm_report_error(r, "preview: nothing to draw (no surface triangles and no tets)");
        return SM_EINVAL;
    }
    for (size_t i = 0; s && i < 3 * s->nv; i++)
        if (!isfinite(s->v[i])) {
            sm_report_error(r, "preview: surface vertex %zu has a non-finite coordinate", i / 3);
            return SM_EINVAL;
        }
    for (size_t i = 0; t && i < 3 * t->np; i++)
        if (!isfinite(t->p[i])) {
            sm_report_error(r, "preview: tet point %zu has a non-finite coordinate", i / 3);
            return SM_EINVAL;
        }
    for (size_t i = 0; s && i < 3 * s->nt; i++)
        if (s->t[i] >= s->nv) {
            sm_report_error(r, "preview: surface triangle %zu has vertex index %u >= %zu",
                            i / 3, s->t[i], s->nv);
            return SM_EINVAL;
        }
    for (size_t i = 0; t && i < 4 * t->ntet; i++)
        if (t->tet[i] >= t->np) {
            sm_report_error(r, "preview: tet %zu has point index %u >= %zu", i / 4, t->tet[i],
                            t->np);
            return SM_EINVAL;
        }
    return SM_OK;
}

/* The surface's bbox (the tets' without a surface), grown to take in tets that stick out of
 * it, by at most a tenth of the diagonal on each side (a stray point far away must not
 * shrink the picture to nothing). */
static void bbox_of(const sm_mesh *s, const sm_tetmesh *t, int grow, double lo[3],
                    double hi[3])
{
    int surf = s && s->nt > 0;
    const double *p = surf ? s->v : t->p;
    size_t n = surf ? s->nv : t->np;
    double glo[3], ghi[3], d = 0.0;
    for (int c = 0; c < 3; c++) {
        lo[c] = n ? p[c] : 0.0;
        hi[c] = n ? p[c] : 0.0;
    }
    for (size_t i = 1; i < n; i++)
        for (int c = 0; c < 3; c++) {
            double x = p[3 * i + (size_t)c];
            if (x < lo[c]) lo[c] = x;
            if (x > hi[c]) hi[c] = x;
        }
    if (!grow || !surf || !t)
        return;
    for (int c = 0; c < 3; c++)
        d += (hi[c] - lo[c]) * (hi[c] - lo[c]);
    d = 0.1 * sqrt(d);
    for (int c = 0; c < 3; c++) {
        glo[c] = lo[c] - d;
        ghi[c] = hi[c] + d;
    }
    for (size_t i = 0; i < t->np; i++)
        for (int c = 0; c < 3; c++) {
            double x = t->p[3 * i + (size_t)c];
            if (x < lo[c]) lo[c] = x < glo[c] ? glo[c] : x;
            if (x > hi[c]) hi[c] = x > ghi[c] ? ghi[c] : x;
        }
}

/* One cut's place in the picture. */
typedef struct panel {
    int axis;
    double offset;           /* mesh units */
    int x0, y0;              /* top-left pixel of its grid in the image */
    sm_slice_grid g;
    sm_slice *s;
    sm_slice_raster *r;
} panel;

static void panel_to_image(const panel *p, double u, double v, double *x, double *y)
{
    *x = p->x0 + (u - p->g.u0) / p->g.px;
    *y = p->y0 + p->g.h - (v - p->g.v0) / p->g.px;
}

/* Typical section width in pixels: 4 area / perimeter (the side of a square, about twice
 * the thickness of a sliver), as the area-weighted median, so that slivers (from planes
 * through vertex rings) do not count for more than the area they cover. Outlines fade out
 * as sections get so thin that they would hide the fill. */
typedef struct width_area {
    double w, a;
} width_area;

static int cmp_width(const void *x, const void *y)
{
    double a = ((const width_area *)x)->w, b = ((const width_area *)y)->w;
    return (a > b) - (a < b);
}

static double median_section_px(const panel *p)
{
    size_t n = p->s->npoly;
    width_area *wa;
    double total = 0.0, acc = 0.0, med = 0.0;
    if (n == 0)
        return 0.0;
    wa = sm_malloc_array(n, sizeof *wa);
    if (!wa)
        return 10.0;
    for (size_t i = 0; i < n; i++) {
        const double *xy = p->s->xy + 2 * p->s->off[i];
        size_t m = p->s->off[i + 1] - p->s->off[i];
        double per = 0.0, a = fabs(sm_slice_poly_area(p->s, i));
        for (size_t e = 0; e < m; e++)
            per += hypot(xy[2 * ((e + 1) % m)] - xy[2 * e], xy[2 * ((e + 1) % m) + 1] - xy[2 * e + 1]);
        wa[i].w = per > 0.0 ? 4.0 * a / per / p->g.px : 0.0;
        wa[i].a = a;
        total += a;
    }
    qsort(wa, n, sizeof *wa, cmp_width);
    for (size_t i = 0; i < n; i++) {
        acc += wa[i].a;
        med = wa[i].w;
        if (acc >= 0.5 * total)
            break;
    }
    sm_free(wa);
    return med;
}

/* Image pixel (x, y) of panel p is drawn as an overlap (or a stray). */
static int is_overlap_px(void *ud, int x, int y)
{
    const panel *p = ud;
    int i = x - p->x0, j = p->y0 + p->g.h - 1 - y;
    size_t k;
    if (i < 0 || j < 0 || i >= p->g.w || j >= p->g.h)
        return 0;
    k = (size_t)j * (size_t)p->g.w + (size_t)i;
    return p->r->cover[k] >= 2 || (p->r->cover[k] == 1 && !p->r->inside[k]);
}

/* Overlaps a few pixels large would go unseen: a connected group of overlap pixels smaller
 * than SMALL_OVERLAP_PX gets a magenta ring around it (at most MAX_RINGS), unless a larger
 * group is close by. */
#define SMALL_OVERLAP_PX 150
#define MAX_RINGS 256

static void draw_ring(sm_image *img, const clip *cl, double cx, double cy, double rad, rgb c)
{
    const int n = 40;
    for (int k = 0; k < n; k++) {
        double a0 = 2.0 * M_PI * k / n, a1 = 2.0 * M_PI * (k + 1) / n;
        draw_line(img, cl, cx + rad * cos(a0), cy + rad * sin(a0), cx + rad * cos(a1),
                  cy + rad * sin(a1), 2.0, c, 1.0, NULL);
    }
}

static int overlap_at(const panel *p, size_t k)
{
    return p->r->cover[k] >= 2 || (p->r->cover[k] == 1 && !p->r->inside[k]);
}

/* A group of overlap pixels: 4-connected, its size, centre and bbox in grid pixels. */
typedef struct ogroup {
    size_t count;
    double sx, sy;
    int x0, x1, y0, y1;
} ogroup;

static sm_status ring_small_overlaps(sm_image *img, const panel *p)
{
    static const int d[4][2] = {{1, 0}, {-1, 0}, {0, 1}, {0, -1}};
    size_t n = (size_t)p->g.w * (size_t)p->g.h, *stack = NULL, ngroups = 0, cap = 64;
    int32_t *label = NULL;
    ogroup *gr = NULL;
    double ring[MAX_RINGS][3];
    int rings = 0;
    clip cl = {0, 0, img->w, img->h};
    sm_status st = SM_OK;
    if (p->r->overlaps + p->r->strays == 0)
        return SM_OK;
    label = sm_malloc_array(n, sizeof *label);
    stack = sm_malloc_array(n, sizeof *stack);
    gr = sm_malloc_array(cap, sizeof *gr);
    if (!label || !stack || !gr) {
        st = SM_ENOMEM;
        goto done;
    }
    memset(label, 0xff, n * sizeof *label);
    for (size_t k0 = 0; k0 < n; k0++) {
        size_t top = 0;
        ogroup g = {0, 0, 0, p->g.w, -1, p->g.h, -1};
        if (label[k0] >= 0 || !overlap_at(p, k0))
            continue;
        if (ngroups == cap || ngroups >= INT32_MAX) {
            ogroup *more = ngroups < INT32_MAX ? sm_realloc_array(gr, 2 * cap, sizeof *gr) : NULL;
            if (!more) {
                st = SM_ENOMEM;
                goto done;
            }
            gr = more;
            cap *= 2;
        }
        label[k0] = (int32_t)ngroups;
        stack[top++] = k0;
        while (top > 0) {
            size_t k = stack[--top];
            int i = (int)(k % (size_t)p->g.w), j = (int)(k / (size_t)p->g.w);
            g.count++;
            g.sx += i;
            g.sy += j;
            if (i < g.x0) g.x0 = i;
            if (i > g.x1) g.x1 = i;
            if (j < g.y0) g.y0 = j;
            if (j > g.y1) g.y1 = j;
            for (int e = 0; e < 4; e++) {
                int a = i + d[e][0], b = j + d[e][1];
                size_t q;
                if (a < 0 || b < 0 || a >= p->g.w || b >= p->g.h)
                    continue;
                q = (size_t)b * (size_t)p->g.w + (size_t)a;
                if (label[q] >= 0 || !overlap_at(p, q))
                    continue;
                label[q] = (int32_t)ngroups;
                stack[top++] = q;
            }
        }
        gr[ngroups++] = g;
    }
    /* a small group gets a ring unless a large group is within reach (it is seen already)
     * or a ring is already drawn around it */
    for (size_t q = 0; q < ngroups && rings < MAX_RINGS; q++) {
        const ogroup *g = &gr[q];
        double ci = g->sx / (double)g->count, cj = g->sy / (double)g->count;
        double rad = 0.5 * hypot(g->x1 - g->x0 + 1, g->y1 - g->y0 + 1) + 6.0, cx, cy;
        int near = 0, reach;
        if (g->count >= SMALL_OVERLAP_PX)
            continue;
        if (rad < 10.0)
            rad = 10.0;
        reach = (int)(2.0 * rad);
        for (int j = (int)cj - reach; j <= (int)cj + reach && !near; j++)
            for (int i = (int)ci - reach; i <= (int)ci + reach && !near; i++) {
                size_t k;
                if (i < 0 || j < 0 || i >= p->g.w || j >= p->g.h)
                    continue;
                k = (size_t)j * (size_t)p->g.w + (size_t)i;
                near = label[k] >= 0 && gr[label[k]].count >= SMALL_OVERLAP_PX;
            }
        cx = p->x0 + ci + 0.5;
        cy = p->y0 + p->g.h - 1 - cj + 0.5;
        for (int k = 0; k < rings && !near; k++)
            near = hypot(cx - ring[k][0], cy - ring[k][1]) < ring[k][2];
        if (near)
            continue;
        draw_ring(img, &cl, cx, cy, rad, c_overlap);
        ring[rings][0] = cx;
        ring[rings][1] = cy;
        ring[rings][2] = rad;
        rings++;
    }
done:
    sm_free(label);
    sm_free(stack);
    sm_free(gr);
    return st;
}

static sm_status draw_panel(sm_image *img, const panel *p, const sm_preview_opts *o)
{
    const sm_slice_raster *r = p->r;
    clip cl = {p->x0, p->y0, p->x0 + p->g.w, p->y0 + p->g.h};
    for (int j = 0; j < p->g.h; j++) {
        int y = p->y0 + p->g.h - 1 - j;
        for (int i = 0; i < p->g.w; i++) {
            size_t k = (size_t)j * (size_t)p->g.w + (size_t)i;
            int x = p->x0 + i;
            if (r->cover[k] >= 2 || (r->cover[k] == 1 && !r->inside[k]))
                blend(img, x, y, c_overlap, 1.0);
            else if (r->cover[k] == 1)
                blend(img, x, y, layer_fill(r->layer[k]), 1.0);
            else if (r->inside[k])
                blend(img, x, y, (x + y) % 9 < 2 ? c_hatch : c_void, 1.0);
        }
    }
    if (o->tet_edges && p->s->npoly > 0) {
        double med = median_section_px(p);
        line_recolor rc = {is_overlap_px, (void *)p, c_overlap_edge};
        double alpha = med >= 8.0 ? 1.0 : med <= 2.0 ? 0.0 : 0.3 + 0.7 * (med - 2.0) / 6.0;
        for (size_t k = 0; alpha > 0.0 && k < p->s->npoly; k++) {
            size_t a = p->s->off[k], n = p->s->off[k + 1] - a;
            rgb c = darker(layer_fill(p->s->layer[k]), 0.55);
            for (size_t e = 0; e < n; e++) {
                const double *u = p->s->xy + 2 * (a + e), *v = p->s->xy + 2 * (a + (e + 1) % n);
                double ax, ay, bx, by;
                panel_to_image(p, u[0], u[1], &ax, &ay);
                panel_to_image(p, v[0], v[1], &bx, &by);
                draw_line(img, &cl, ax, ay, bx, by, 1.0, c, alpha, &rc);
            }
        }
    }
    {
        /* the outline may reach a pixel past the grid */
        clip wide = {cl.x0 - 2, cl.y0 - 2, cl.x1 + 2, cl.y1 + 2};
        if (wide.x0 < 0) wide.x0 = 0;
        if (wide.y0 < 0) wide.y0 = 0;
        if (wide.x1 > img->w) wide.x1 = img->w;
        if (wide.y1 > img->h) wide.y1 = img->h;
        for (size_t k = 0; k < p->s->nseg; k++) {
            const double *sg = p->s->seg + 4 * k;
            double ax, ay, bx, by;
            panel_to_image(p, sg[0], sg[1], &ax, &ay);
            panel_to_image(p, sg[2], sg[3], &bx, &by);
            draw_line(img, &wide, ax, ay, bx, by, 2.0, c_black, 1.0, NULL);
        }
    }
    return ring_small_overlaps(img, p);
}

/* Legend items flow left to right and wrap; returns the height used (or needed, with
 * img == NULL). */
static int draw_legend(sm_image *img, int x0, int y0, int width, int sc, int nlayers,
                       const sm_preview_stats *st)
{
    char label[64];
    int x = x0, y = y0, line = 10 * sc, box = 7 * sc, gap = 4 * sc, shown;
    double inside = st->inside > 0 ? (double)st->inside : 1.0;
    shown = nlayers < PALETTE_N ? nlayers : PALETTE_N;
    for (int item = 0; item < shown + 2; item++) {
        rgb fill;
        int w;
        if (item < shown) {
            /* beyond PALETTE_N layers the colours repeat: "layer 1, 9, 17" */
            int len = snprintf(label, sizeof label, "layer %d", item + 1);
            for (int l = item + PALETTE_N; l < nlayers && len < 40; l += PALETTE_N)
                len += snprintf(label + len, sizeof label - (size_t)len, ", %d", l + 1);
            if (item == 0 && nlayers > 1 && len < 48)
                snprintf(label + len, sizeof label - (size_t)len, " (outer)");
            fill = palette[item];
        } else if (item == shown) {
            snprintf(label, sizeof label, "void %.1f %%", 100.0 * (double)st->voids / inside);
            fill = c_void;
        } else {
            snprintf(label, sizeof label, "overlap %.2f %%",
                     100.0 * (double)(st->overlaps + st->strays) / inside);
            fill = c_overlap;
        }
        w = box + sc * 3 + text_width(label, sc);
        if (x > x0 && x + w > x0 + width) {
            x = x0;
            y += line;
        }
        if (img) {
            fill_rect(img, x, y, box, box, darker(fill, 0.55));
            fill_rect(img, x + sc / 2 + (sc > 1 ? 0 : 1), y + sc / 2 + (sc > 1 ? 0 : 1),
                      box - 2 * (sc / 2 + (sc > 1 ? 0 : 1)), box - 2 * (sc / 2 + (sc > 1 ? 0 : 1)),
                      fill);
            if (item == shown)
                for (int k = 0; k < box; k++)
                    for (int m = 0; m < box; m++)
                        if ((x + k + y + m) % 9 < 2 && k > 0 && m > 0 && k < box - 1 && m < box - 1)
                            blend(img, x + k, y + m, c_hatch, 1.0);
            draw_text(img, x + box + 3 * sc, y, sc, label, c_text);
        }
        x += w + 2 * gap;
    }
    return y - y0 + line;
}

/* "cut z = 1.234 (50 %)", shortened until it fits above its panel; the position is rounded
 * to about a thousandth of extent (the bbox diagonal). */
static void draw_cut_label(sm_image *img, const panel *p, double extent, double frac,
                           int margin, int sc)
{
    static const char axis_name[3] = {'x', 'y', 'z'};
    char label[3][96];
    int dec = 3 - (int)floor(log10(extent));
    double pos = p->offset;
    if (dec < 0) dec = 0;
    if (dec > 12) dec = 12;
    if (fabs(pos) < 0.5 * pow(10.0, -dec))
        pos = 0.0;   /* no "-0.000" */
    snprintf(label[0], sizeof label[0], "cut %c = %.*f (%.0f %%)", axis_name[p->axis], dec, pos,
             100.0 * frac);
    snprintf(label[1], sizeof label[1], "%c = %.*f", axis_name[p->axis], dec, pos);
    snprintf(label[2], sizeof label[2], "%c", axis_name[p->axis]);
    for (int k = 0; k < 3; k++)
        if (k == 2 || text_width(label[k], sc) <= p->g.w + margin - 6 * sc) {
            draw_text(img, p->x0, margin, sc, label[k], c_text);
            return;
        }
}

static int max_layer_count(const sm_tetmesh *t)
{
    int n = t && t->nlayers > 0 ? t->nlayers : 1;
    for (size_t i = 0; t && t->layer && i < t->ntet; i++)
        if (t->layer[i] >= n)
            n = t->layer[i] + 1;
    return n;
}

sm_status sm_preview_render(const sm_mesh *surface, const sm_tetmesh *tets,
                            const sm_preview_opts *o, sm_image **out, sm_preview_stats *st,
                            sm_report *r)
{
    panel pn[3];
    sm_preview_stats stats;
    sm_image *img = NULL;
    double lo[3], hi[3], cut_lo[3], cut_hi[3], ext[3], diag = 0.0, sumw = 0.0, maxh = 0.0, scale;
    int np, margin, sc, label_h, legend_h, avail_w, avail_h, w, h, nlayers, legend = o->legend;
    sm_status st_ = SM_OK;
    *out = NULL;
    memset(pn, 0, sizeof pn);
    memset(&stats, 0, sizeof stats);
    st_ = check_input(surface, tets, o, r);
    if (st_ != SM_OK)
        return st_;
    bbox_of(surface, tets, 0, cut_lo, cut_hi);
    bbox_of(surface, tets, 1, lo, hi);
    for (int c = 0; c < 3; c++) {
        if (!isfinite(lo[c]) || !isfinite(hi[c])) {
            sm_report_error(r, "preview: non-finite coordinates");
            return SM_EINVAL;
        }
        ext[c] = hi[c] - lo[c];
        diag += ext[c] * ext[c];
    }
    diag = sqrt(diag);
    if (!(diag > 0.0))
        diag = 1.0;
    for (int c = 0; c < 3; c++)
        if (ext[c] < 1e-6 * diag) {
            /* a flat side: give it a sliver of width so the picture has an area */
            lo[c] -= 0.5e-6 * diag;
            hi[c] += 0.5e-6 * diag;
            ext[c] = hi[c] - lo[c];
        }
    np = o->axis == SM_PREVIEW_XYZ ? 3 : 1;
    nlayers = max_layer_count(tets);
    sc = o->size >= 1200 ? 3 : o->size >= 500 ? 2 : 1;
    margin = o->size / 40 > 6 ? o->size / 40 : 6;
    for (int k = 0; k < np; k++) {
        panel *p = &pn[k];
        p->axis = np == 3 ? k : o->axis;
        p->offset = cut_lo[p->axis] + o->offset * (cut_hi[p->axis] - cut_lo[p->axis]);
        st_ = sm_slice_create(surface, tets, p->axis, p->offset, &p->s);
        if (st_ != SM_OK)
            goto done;
        sumw += ext[p->s->ua];
        maxh = fmax(maxh, ext[p->s->va]);
    }
    /* scale: the long side is o->size. The legend wraps, so its height depends on the width,
     * which depends on the scale: iterate to a fixed point (it grows as the width shrinks).
     * Small pictures of many layers have no room for it: when it would leave the drawing
     * less than a quarter of the long side, the labels and the legend are left out. */
    for (int pass = 0; pass < 2; pass++) {
        label_h = legend ? 10 * sc : 0;
        legend_h = legend ? 10 * sc + margin / 2 : 0;
        for (int iter = 0; iter < 4; iter++) {
            int need;
            avail_w = o->size - 2 * margin - (np - 1) * margin;
            avail_h = o->size - 2 * margin - label_h - legend_h;
            scale = fmin(avail_w / sumw, avail_h / maxh);
            w = 2 * margin + (np - 1) * margin;
            for (int k = 0; k < np; k++)
                w += (int)ceil(ext[pn[k].s->ua] * scale);
            if (!legend)
                break;
            need = draw_legend(NULL, 0, 0, w - 2 * margin, sc, nlayers, &stats) + margin / 2;
            if (need == legend_h)
                break;
            legend_h = need;
        }
        if (!legend || avail_h >= o->size / 4)
            break;
        legend = 0;
    }
    if (!(scale > 0.0) || !isfinite(scale)) {
        sm_report_error(r, "preview: size %d is too small for the legend", o->size);
        st_ = SM_EINVAL;
        goto done;
    }
    h = 2 * margin + label_h + (int)ceil(maxh * scale) + legend_h;
    /* the long side gets exactly o->size pixels: the slack becomes white space, and a pixel
     * or two of rounding up is taken from the margin */
    if (w >= h)
        w = o->size;
    else
        h = o->size;
    if (w > o->size) w = o->size;
    if (h > o->size) h = o->size;
    {
        int x = margin;
        for (int k = 0; k < np; k++) {
            panel *p = &pn[k];
            double cu = ext[p->s->ua], cv = ext[p->s->va];
            p->g.px = 1.0 / scale;
            p->g.w = (int)ceil(cu * scale);
            p->g.h = (int)ceil(cv * scale);
            if (p->g.w < 1) p->g.w = 1;
            if (p->g.h < 1) p->g.h = 1;
            /* centre the bbox in the grid */
            p->g.u0 = lo[p->s->ua] - 0.5 * (p->g.w * p->g.px - cu);
            p->g.v0 = lo[p->s->va] - 0.5 * (p->g.h * p->g.px - cv);
            p->x0 = x;
            p->y0 = margin + label_h;
            x += p->g.w + margin;
            st_ = sm_slice_rasterize(p->s, &p->g, &p->r);
            if (st_ != SM_OK)
                goto done;
            stats.inside += p->r->filled + p->r->voids + p->r->overlaps;
            stats.voids += p->r->voids;
            stats.overlaps += p->r->overlaps;
            stats.strays += p->r->strays;
            stats.sections += p->s->npoly;
        }
    }
    st_ = sm_image_create(w, h, &img);
    if (st_ != SM_OK) {
        if (st_ == SM_EINVAL)
            sm_report_error(r, "preview: image of %d x %d pixels is too large", w, h);
        goto done;
    }
    for (int k = 0; k < np; k++) {
        st_ = draw_panel(img, &pn[k], o);
        if (st_ != SM_OK)
            goto done;
        if (legend)
            draw_cut_label(img, &pn[k], diag, o->offset, margin, sc);
    }
    if (legend)
        draw_legend(img, margin, h - margin - legend_h + margin / 2, w - 2 * margin, sc, nlayers,
                    &stats);
    stats.width = w;
    stats.height = h;
    stats.panels = np;
done:
    for (int k = 0; k < 3; k++) {
        sm_slice_raster_destroy(pn[k].r);
        sm_slice_destroy(pn[k].s);
    }
    if (st_ != SM_OK) {
        if (st_ == SM_ENOMEM)
            sm_report_error(r, "preview: out of memory");
        sm_image_destroy(img);
        return st_;
    }
    if (st)
        *st = stats;
    *out = img;
    return SM_OK;
}

sm_status sm_preview_write_png(const sm_mesh *surface, const sm_tetmesh *tets,
                               const sm_preview_opts *o, const sm_sink *sink, sm_report *r)
{
    sm_image *img = NULL;
    sm_status st = sm_preview_render(surface, tets, o, &img, NULL, r);
    if (st == SM_OK)
        st = sm_png_write(img, sink, r);
    sm_image_destroy(img);
    return st;
}

sm_status sm_preview_write_png_file(const sm_mesh *surface, const sm_tetmesh *tets,
                                    const sm_preview_opts *o, const char *path,
                                    sm_report *r)
{
    sm_image *img = NULL;
    /* render first: a bad option or mesh creates no file */
    sm_status st = sm_preview_render(surface, tets, o, &img, NULL, r);
    if (st == SM_OK)
        st = sm_png_write_file(img, path, r);
    sm_image_destroy(img);
    return st;
}
