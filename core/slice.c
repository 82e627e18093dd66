/* shellmesh: plane sections of tets and surface triangles, and the pixel classification of
 * the cut plane (inside / covered n times) behind the cut-view pictures (issue 6, part 4). */
#include "slice.h"
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "alloc.h"

/* Growable arrays for the slice under construction. */
typedef struct slice_build {
    sm_slice *s;
    size_t cap_poly, cap_xy, cap_seg;
} slice_build;

static int lex_less(const double *a, const double *b)
{
    if (a[0] != b[0]) return a[0] < b[0];
    if (a[1] != b[1]) return a[1] < b[1];
    return a[2] < b[2];
}

/* (u, v) of the intersection of edge ab with the plane; a and b lie on different sides
 * (side: p[axis] - offset >= 0). Computed from the lexicographically smaller endpoint so
 * that both orders give the same bits. */
static void edge_point(const sm_slice *s, const double *a, const double *b, double uv[2])
{
    const double *p = a, *q = b;
    double dp, dq, t;
    if (lex_less(b, a)) {
        p = b;
        q = a;
    }
    dp = p[s->axis] - s->offset;
    dq = q[s->axis] - s->offset;
    if (dp == 0.0) {
        uv[0] = p[s->ua];
        uv[1] = p[s->va];
        return;
    }
    if (dq == 0.0) {
        uv[0] = q[s->ua];
        uv[1] = q[s->va];
        return;
    }
    t = dp / (dp - dq);
    uv[0] = p[s->ua] + t * (q[s->ua] - p[s->ua]);
    uv[1] = p[s->va] + t * (q[s->va] - p[s->va]);
}

static double poly_area(const double *xy, size_t n)
{
    double a = 0.0;
    for (size_t i = 0; i < n; i++) {
        size_t k = (i + 1) % n;
        a += xy[2 * i] * xy[2 * k + 1] - xy[2 * k] * xy[2 * i + 1];
    }
    return 0.5 * a;
}

double sm_slice_poly_area(const sm_slice *s, size_t k)
{
    return poly_area(s->xy + 2 * s->off[k], s->off[k + 1] - s->off[k]);
}

static sm_status push_poly(slice_build *b, const double *xy, size_t n, int32_t layer,
                           uint32_t tet)
{
    sm_slice *s = b->s;
    size_t nxy = s->off[s->npoly];
    if (s->npoly + 1 >= b->cap_poly) {
        size_t cap = 2 * b->cap_poly;
        size_t *off = sm_realloc_array(s->off, cap + 1, sizeof *off);
        int32_t *layer_a;
        uint32_t *tet_a;
        if (!off) return SM_ENOMEM;
        s->off = off;
        layer_a = sm_realloc_array(s->layer, cap, sizeof *layer_a);
        if (!layer_a) return SM_ENOMEM;
        s->layer = layer_a;
        tet_a = sm_realloc_array(s->tet, cap, sizeof *tet_a);
        if (!tet_a) return SM_ENOMEM;
        s->tet = tet_a;
        b->cap_poly = cap;
    }
    if (nxy + n > b->cap_xy) {
        size_t cap = 2 * b->cap_xy + n;
        double *xy_a = sm_realloc_array(s->xy, cap, 2 * sizeof *xy_a);
        if (!xy_a) return SM_ENOMEM;
        s->xy = xy_a;
        b->cap_xy = cap;
    }
    memcpy(s->xy + 2 * nxy, xy, 2 * n * sizeof *xy);
    s->layer[s->npoly] = layer;
    s->tet[s->npoly] = tet;
    s->npoly++;
    s->off[s->npoly] = nxy + n;
    return SM_OK;
}

static sm_status push_seg(slice_build *b, const double *ab, uint32_t tri)
{
    sm_slice *s = b->s;
    if (s->nseg == b->cap_seg) {
        size_t cap = 2 * b->cap_seg;
        double *seg = sm_realloc_array(s->seg, cap, 4 * sizeof *seg);
        uint32_t *tri_a;
        if (!seg) return SM_ENOMEM;
        s->seg = seg;
        tri_a = sm_realloc_array(s->tri, cap, sizeof *tri_a);
        if (!tri_a) return SM_ENOMEM;
        s->tri = tri_a;
        b->cap_seg = cap;
    }
    memcpy(s->seg + 4 * s->nseg, ab, 4 * sizeof *ab);
    s->tri[s->nseg++] = tri;
    return SM_OK;
}

/* Section of tet t (points p[0..3]); nothing when the plane misses it or the section has
 * zero area. */
static sm_status cut_tet(slice_build *b, const double *p[4], int32_t layer, uint32_t t)
{
    const sm_slice *s = b->s;
    int up[4], nup = 0;
    double xy[8];
    size_t n = 0;
    for (int i = 0; i < 4; i++) {
        up[i] = p[i][s->axis] - s->offset >= 0.0;
        nup += up[i];
    }
    if (nup == 0 || nup == 4)
        return SM_OK;
    if (nup == 1 || nup == 3) {
        /* the lone vertex and the three edges from it */
        int lone = 0;
        while (up[lone] != (nup == 1))
            lone++;
        for (int i = 0; i < 4; i++)
            if (i != lone)
                edge_point(s, p[lone], p[i], xy + 2 * n++);
    } else {
        /* above {a, b}, below {c, d}: the cycle ac, ad, bd, bc walks around the quad */
        int ab[2], cd[2], na = 0, nc = 0;
        for (int i = 0; i < 4; i++) {
            if (up[i]) ab[na++] = i;
            else cd[nc++] = i;
        }
        edge_point(s, p[ab[0]], p[cd[0]], xy + 2 * n++);
        edge_point(s, p[ab[0]], p[cd[1]], xy + 2 * n++);
        edge_point(s, p[ab[1]], p[cd[1]], xy + 2 * n++);
        edge_point(s, p[ab[1]], p[cd[0]], xy + 2 * n++);
    }
    {
        double a = poly_area(xy, n);
        if (a == 0.0 || !isfinite(a))
            return SM_OK;
        if (a < 0.0)
            for (size_t i = 0; i < n / 2; i++)
                for (int c = 0; c < 2; c++) {
                    double x = xy[2 * i + (size_t)c];
                    xy[2 * i + (size_t)c] = xy[2 * (n - 1 - i) + (size_t)c];
                    xy[2 * (n - 1 - i) + (size_t)c] = x;
                }
    }
    return push_poly(b, xy, n, layer, t);
}

static sm_status cut_tri(slice_build *b, const double *p[3], uint32_t t)
{
    const sm_slice *s = b->s;
    int up[3], nup = 0, lone = 0;
    double ab[4];
    size_t n = 0;
    for (int i = 0; i < 3; i++) {
        up[i] = p[i][s->axis] - s->offset >= 0.0;
        nup += up[i];
    }
    if (nup == 0 || nup == 3)
        return SM_OK;
    while (up[lone] != (nup == 1))
        lone++;
    for (int i = 0; i < 3; i++)
        if (i != lone)
            edge_point(s, p[lone], p[i], ab + 2 * n++);
    if (ab[0] == ab[2] && ab[1] == ab[3])
        return SM_OK;
    {
        /* orient with the inside (against the normal, projected on the plane) on the left */
        double e1[3], e2[3], nrm[3], du = ab[2] - ab[0], dv = ab[3] - ab[1];
        for (int c = 0; c < 3; c++) {
            e1[c] = p[1][c] - p[0][c];
            e2[c] = p[2][c] - p[0][c];
        }
        nrm[0] = e1[1] * e2[2] - e1[2] * e2[1];
        nrm[1] = e1[2] * e2[0] - e1[0] * e2[2];
        nrm[2] = e1[0] * e2[1] - e1[1] * e2[0];
        if (du * -nrm[s->va] - dv * -nrm[s->ua] < 0.0) {
            double x = ab[0], y = ab[1];
            ab[0] = ab[2];
            ab[1] = ab[3];
            ab[2] = x;
            ab[3] = y;
        }
    }
    return push_seg(b, ab, t);
}

sm_status sm_slice_create(const sm_mesh *surface, const sm_tetmesh *tets, int axis,
                          double offset, sm_slice **out)
{
    static const int uv[3][2] = {{1, 2}, {0, 2}, {0, 1}};
    slice_build b;
    sm_slice *s = NULL;
    sm_status st = SM_OK;
    *out = NULL;
    if (axis < 0 || axis > 2 || !isfinite(offset))
        return SM_EINVAL;
    s = sm_calloc_array(1, sizeof *s);
    if (!s)
        return SM_ENOMEM;
    s->axis = axis;
    s->offset = offset;
    s->ua = uv[axis][0];
    s->va = uv[axis][1];
    b.s = s;
    b.cap_poly = b.cap_xy = b.cap_seg = 64;
    s->off = sm_calloc_array(b.cap_poly + 1, sizeof *s->off);
    s->layer = sm_malloc_array(b.cap_poly, sizeof *s->layer);
    s->tet = sm_malloc_array(b.cap_poly, sizeof *s->tet);
    s->xy = sm_malloc_array(b.cap_xy, 2 * sizeof *s->xy);
    s->seg = sm_malloc_array(b.cap_seg, 4 * sizeof *s->seg);
    s->tri = sm_malloc_array(b.cap_seg, sizeof *s->tri);
    if (!s->off || !s->layer || !s->tet || !s->xy || !s->seg || !s->tri) {
        st = SM_ENOMEM;
        goto done;
    }
    for (size_t t = 0; tets && t < tets->ntet && st == SM_OK; t++) {
        const uint32_t *q = tets->tet + 4 * t;
        const double *p[4];
        for (int i = 0; i < 4; i++)
            p[i] = tets->p + 3 * (size_t)q[i];
        st = cut_tet(&b, p, tets->layer ? tets->layer[t] : 0, (uint32_t)t);
    }
    for (size_t t = 0; surface && t < surface->nt && st == SM_OK; t++) {
        const uint32_t *q = surface->t + 3 * t;
        const double *p[3];
        for (int i = 0; i < 3; i++)
            p[i] = surface->v + 3 * (size_t)q[i];
        st = cut_tri(&b, p, (uint32_t)t);
    }
done:
    if (st != SM_OK) {
        sm_slice_destroy(s);
        return st;
    }
    *out = s;
    return SM_OK;
}

void sm_slice_destroy(sm_slice *s)
{
    if (!s)
        return;
    sm_free(s->off);
    sm_free(s->xy);
    sm_free(s->layer);
    sm_free(s->tet);
    sm_free(s->seg);
    sm_free(s->tri);
    sm_free(s);
}

/* ---- scan conversion --------------------------------------------------------------------- */

static double row_v(const sm_slice_grid *g, int j)
{
    return g->v0 + ((double)j + 0.5) * g->px;
}

static double col_u(const sm_slice_grid *g, int i)
{
    return g->u0 + ((double)i + 0.5) * g->px;
}

/* u where segment (a, b) crosses the row at height vc, or 0 with *hit = 0. The endpoints are
 * ordered by (v, u) first so that a segment gives the same bits in either direction; the
 * crossing rule is va <= vc < vb. */
static double cross_u(const double *a, const double *b, double vc, int *hit)
{
    const double *p = a, *q = b;
    if (b[1] < a[1] || (b[1] == a[1] && b[0] < a[0])) {
        p = b;
        q = a;
    }
    *hit = p[1] <= vc && vc < q[1];
    if (!*hit)
        return 0.0;
    return p[0] + (vc - p[1]) * (q[0] - p[0]) / (q[1] - p[1]);
}

/* First pixel index whose centre is >= u, in [0, w]. */
static int first_at_or_right(const sm_slice_grid *g, double u)
{
    double f = (u - g->u0) / g->px - 0.5;
    int i;
    if (!(f > -1.0))
        return 0;
    if (f >= (double)g->w)
        return g->w;
    i = (int)ceil(f);
    if (i < 0) i = 0;
    if (i > g->w) i = g->w;
    while (i > 0 && col_u(g, i - 1) >= u)
        i--;
    while (i < g->w && col_u(g, i) < u)
        i++;
    return i;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* Emits the runs between crossing pairs (c[0], c[1]), (c[2], c[3]), ... of row j. */
static void emit_pairs(const sm_slice_grid *g, int j, double *c, size_t m,
                       sm_slice_span_fn fn, void *ud)
{
    if (m > 2)
        qsort(c, m, sizeof *c, cmp_double);
    else if (m == 2 && c[1] < c[0]) {
        double x = c[0];
        c[0] = c[1];
        c[1] = x;
    }
    for (size_t k = 0; k + 1 < m; k += 2) {
        int i0 = first_at_or_right(g, c[k]), i1 = first_at_or_right(g, c[k + 1]);
        if (i1 > i0)
            fn(ud, j, i0, i1);
    }
}

/* Row range [*j0, *j1] that can hold centres with v in [lo, hi]; empty when *j0 > *j1. */
static void row_range(const sm_slice_grid *g, double lo, double hi, int *j0, int *j1)
{
    double f0 = (lo - g->v0) / g->px - 1.5, f1 = (hi - g->v0) / g->px + 0.5;
    *j0 = f0 <= 0.0 ? 0 : f0 >= (double)g->h ? g->h : (int)f0;
    *j1 = f1 < 0.0 ? -1 : f1 >= (double)(g->h - 1) ? g->h - 1 : (int)f1;
}

void sm_slice_scan_polygon(const double *xy, size_t n, const sm_slice_grid *g,
                           sm_slice_span_fn fn, void *ud)
{
    double lo = xy[1], hi = xy[1], c[SM_SLICE_POLY_MAX];
    int j0, j1;
    if (n < 3 || n > SM_SLICE_POLY_MAX)
        return;
    for (size_t k = 1; k < n; k++) {
        if (xy[2 * k + 1] < lo) lo = xy[2 * k + 1];
        if (xy[2 * k + 1] > hi) hi = xy[2 * k + 1];
    }
    if (!(lo <= hi))
        return;
    row_range(g, lo, hi, &j0, &j1);
    for (int j = j0; j <= j1; j++) {
        double vc = row_v(g, j);
        size_t m = 0;
        for (size_t k = 0; k < n; k++) {
            int hit;
            double u = cross_u(xy + 2 * k, xy + 2 * ((k + 1) % n), vc, &hit);
            if (hit)
                c[m++] = u;
        }
        emit_pairs(g, j, c, m, fn, ud);
    }
}

/* ---- raster ------------------------------------------------------------------------------ */

typedef struct cover_ctx {
    sm_slice_raster *r;
    int32_t layer;
} cover_ctx;

static void cover_span(void *ud, int j, int i0, int i1)
{
    cover_ctx *c = ud;
    size_t row = (size_t)j * (size_t)c->r->g.w;
    for (int i = i0; i < i1; i++) {
        size_t k = row + (size_t)i;
        if (c->r->cover[k] < SM_SLICE_COVER_MAX)
            c->r->cover[k]++;
        if (c->r->layer[k] < 0)
            c->r->layer[k] = c->layer;
    }
}

static void inside_span(void *ud, int j, int i0, int i1)
{
    sm_slice_raster *r = ud;
    memset(r->inside + (size_t)j * (size_t)r->g.w + (size_t)i0, 1, (size_t)(i1 - i0));
}

/* Parity fill of the surface sections: crossings bucketed by row, then paired per row. */
static sm_status fill_inside(const sm_slice *s, sm_slice_raster *r)
{
    const sm_slice_grid *g = &r->g;
    size_t *start = NULL, total = 0;
    double *cross = NULL;
    sm_status st = SM_OK;
    start = sm_calloc_array((size_t)g->h + 1, sizeof *start);
    if (!start)
        return SM_ENOMEM;
    for (int pass = 0; pass < 2; pass++) {
        for (size_t k = 0; k < s->nseg; k++) {
            const double *a = s->seg + 4 * k, *b = a + 2;
            int j0, j1;
            row_range(g, fmin(a[1], b[1]), fmax(a[1], b[1]), &j0, &j1);
            for (int j = j0; j <= j1; j++) {
                int hit;
                double u = cross_u(a, b, row_v(g, j), &hit);
                if (!hit)
                    continue;
                if (pass == 0)
                    start[j + 1]++;
                else
                    cross[start[j]++] = u;
            }
        }
        if (pass == 0) {
            for (int j = 0; j < g->h; j++)
                start[j + 1] += start[j];
            total = start[g->h];
            cross = sm_malloc_array(total, sizeof *cross);
            if (!cross) {
                st = SM_ENOMEM;
                goto done;
            }
        } else {
            /* start[j] now holds the end of row j, i.e. the start of row j + 1 */
            for (int j = g->h; j > 0; j--)
                start[j] = start[j - 1];
            start[0] = 0;
        }
    }
    for (int j = 0; j < g->h; j++)
        emit_pairs(g, j, cross + start[j], start[j + 1] - start[j], inside_span, r);
done:
    sm_free(cross);
    sm_free(start);
    return st;
}

sm_status sm_slice_rasterize(const sm_slice *s, const sm_slice_grid *g,
                             sm_slice_raster **out)
{
    sm_slice_raster *r = NULL;
    size_t n;
    sm_status st = SM_OK;
    *out = NULL;
    if (!s || !g || g->w < 1 || g->h < 1 || !(g->px > 0.0) || !isfinite(g->px) ||
        !isfinite(g->u0) || !isfinite(g->v0) || (size_t)g->w * (size_t)g->h > ((size_t)1 << 28))
        return SM_EINVAL;
    n = (size_t)g->w * (size_t)g->h;
    r = sm_calloc_array(1, sizeof *r);
    if (!r)
        return SM_ENOMEM;
    r->g = *g;
    r->inside = sm_calloc_array(n, 1);
    r->cover = sm_calloc_array(n, sizeof *r->cover);
    r->layer = sm_malloc_array(n, sizeof *r->layer);
    if (!r->inside || !r->cover || !r->layer) {
        st = SM_ENOMEM;
        goto done;
    }
    memset(r->layer, 0xff, n * sizeof *r->layer);
    for (size_t k = 0; k < s->npoly; k++) {
        cover_ctx c = {r, s->layer[k]};
        sm_slice_scan_polygon(s->xy + 2 * s->off[k], s->off[k + 1] - s->off[k], g,
                              cover_span, &c);
    }
    if (s->nseg > 0) {
        st = fill_inside(s, r);
        if (st != SM_OK)
            goto done;
    } else {
        for (size_t k = 0; k < n; k++)
            r->inside[k] = r->cover[k] > 0;
    }
    for (size_t k = 0; k < n; k++) {
        if (!r->inside[k]) {
            if (r->cover[k]) r->strays++;
            else r->outside++;
        } else if (r->cover[k] == 0) {
            r->voids++;
        } else if (r->cover[k] == 1) {
            r->filled++;
        } else {
            r->overlaps++;
        }
    }
done:
    if (st != SM_OK) {
        sm_slice_raster_destroy(r);
        return st;
    }
    *out = r;
    return SM_OK;
}

void sm_slice_raster_destroy(sm_slice_raster *r)
{
    if (!r)
        return;
    sm_free(r->inside);
    sm_free(r->cover);
    sm_free(r->layer);
    sm_free(r);
}
