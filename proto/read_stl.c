/* shellmesh: STL reader, ASCII and binary. STL stores every triangle with its own corner
 * positions, so exactly equal positions (bitwise, with -0 == +0) are merged through a hash
 * table to give an indexed mesh. Binary vs ASCII: exact binary size first, then text that
 * starts with "solid" (binary files whose 80-byte header starts with "solid" exist). */
#include "read_impl.h"
#include <string.h>
#include "../core/alloc.h"

/* ---- exact-position vertex merging ---- */

typedef struct sm__vhash {
    uint32_t *slot;   /* vertex id or UINT32_MAX; capacity is a power of two */
    size_t cap;
} sm__vhash;

static uint64_t sm__dbits(double x)
{
    uint64_t u;
    if (x == 0.0)
        x = 0.0;   /* -0 and +0 are the same position */
    memcpy(&u, &x, sizeof u);
    return u;
}

static size_t sm__vhash_of(const double *p)
{
    uint64_t h = 0x9e3779b97f4a7c15ull;
    for (int k = 0; k < 3; k++) {
        h ^= sm__dbits(p[k]) + 0x9e3779b97f4a7c15ull + (h << 6) + (h >> 2);
        h *= 0xff51afd7ed558ccdull;
        h ^= h >> 33;
    }
    return (size_t)h;
}

static sm_status sm__vhash_resize(sm__vhash *h, size_t cap, const sm__mb *b)
{
    uint32_t *s = sm_malloc_array(cap, sizeof *s);
    if (!s)
        return SM_ENOMEM;
    memset(s, 0xff, cap * sizeof *s);
    for (size_t i = 0; i < b->nv; i++) {
        size_t j = sm__vhash_of(b->v + 3 * i) & (cap - 1);
        while (s[j] != UINT32_MAX)
            j = (j + 1) & (cap - 1);
        s[j] = (uint32_t)i;
    }
    sm_free(h->slot);
    h->slot = s;
    h->cap = cap;
    return SM_OK;
}

/* Index of the vertex at p, adding it when new. */
static sm_status sm__vhash_add(sm__vhash *h, sm__mb *b, const double p[3], uint32_t *id)
{
    size_t j;
    sm_status st;
    if (2 * (b->nv + 1) > h->cap) {
        if (h->cap > SIZE_MAX / 4)
            return SM_ENOMEM;
        st = sm__vhash_resize(h, h->cap ? 2 * h->cap : 1024, b);
        if (st != SM_OK)
            return st;
    }
    j = sm__vhash_of(p) & (h->cap - 1);
    while (h->slot[j] != UINT32_MAX) {
        const double *q = b->v + 3 * (size_t)h->slot[j];
        if (q[0] == p[0] && q[1] == p[1] && q[2] == p[2]) {
            *id = h->slot[j];
            return SM_OK;
        }
        j = (j + 1) & (h->cap - 1);
    }
    st = sm__mb_vertex(b, p[0], p[1], p[2]);
    if (st != SM_OK)
        return st;
    h->slot[j] = (uint32_t)(b->nv - 1);
    *id = h->slot[j];
    return SM_OK;
}

/* ---- format detection ---- */

static uint32_t sm__le32(const unsigned char *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

/* Starts with "solid" (after blanks) and the first bytes look like text. */
static int sm__stl_is_ascii(const unsigned char *buf, size_t n)
{
    size_t i = 0, lim = n < 512 ? n : 512;
    while (i < n && (buf[i] == ' ' || buf[i] == '\t' || buf[i] == '\r' || buf[i] == '\n'))
        i++;
    if (n - i < 5 || memcmp(buf + i, "solid", 5) != 0)
        return 0;
    for (i = 0; i < lim; i++) {
        unsigned char c = buf[i];
        if (c < 0x20 && c != '\t' && c != '\n' && c != '\r' && c != '\f' && c != '\v')
            return 0;
    }
    return 1;
}

int sm__stl_is_binary(const unsigned char *buf, size_t n)
{
    if (n < 84)
        return 0;
    if ((uint64_t)84 + (uint64_t)50 * sm__le32(buf + 80) == (uint64_t)n)
        return 1;
    return !sm__stl_is_ascii(buf, n);
}

/* ---- binary ---- */

static double sm__lef32(const unsigned char *p)
{
    uint32_t w = sm__le32(p);
    float f;
    memcpy(&f, &w, sizeof f);
    return (double)f;
}

static sm_status sm__stl_binary(const unsigned char *buf, size_t n, sm__mb *b, sm__vhash *h,
                                const sm_read_limits *lim, sm_report *r)
{
    uint32_t nt = sm__le32(buf + 80);
    uint64_t need = (uint64_t)84 + (uint64_t)50 * nt;
    sm_status st;
    if (need > n) {
        sm_report_error(r,
                        "STL (binary) byte 80: header claims %u triangles (%llu bytes), but "
                        "the input has %zu bytes",
                        nt, (unsigned long long)need, n);
        return SM_EPARSE;
    }
    if (lim && lim->max_triangles && nt > lim->max_triangles) {
        sm_report_error(r, "STL (binary) byte 80: %u triangles exceed the max_triangles "
                           "limit of %zu", nt, lim->max_triangles);
        return SM_ELIMIT;
    }
    if (need < n)
        sm_report_warn(r, "stl_trailing_bytes", (size_t)(n - need), -1,
                       "binary STL: %zu bytes after the %u triangles were ignored",
                       (size_t)(n - need), nt);
    /* Closed meshes have about half as many vertices as triangles. */
    st = sm__mb_reserve(b, nt / 2 + 3, nt);
    if (st == SM_OK)
        st = sm__vhash_resize(h, 1024, b);
    if (st != SM_OK) {
        sm_report_error(r, "STL (binary): out of memory for %u triangles", nt);
        return st;
    }
    for (uint32_t i = 0; i < nt; i++) {
        const unsigned char *f = buf + 84 + (size_t)50 * i + 12;   /* skip the normal */
        uint32_t id[3];
        for (int c = 0; c < 3; c++) {
            double p[3];
            for (int k = 0; k < 3; k++)
                p[k] = sm__lef32(f + 12 * c + 4 * k);
            st = sm__vhash_add(h, b, p, &id[c]);
            if (st != SM_OK)
                return sm__mb_fail(b, st, r, "STL (binary) byte %zu",
                                   (size_t)(f - buf) + (size_t)(12 * c));
        }
        st = sm__mb_tri(b, id[0], id[1], id[2]);
        if (st != SM_OK)
            return sm__mb_fail(b, st, r, "STL (binary) byte %zu", (size_t)(f - 12 - buf));
    }
    return SM_OK;
}

/* ---- ASCII ---- */

static void sm__skip_line(sm__text *t)
{
    while (t->p < t->end && *t->p != '\n' && *t->p != '\r')
        t->p++;
}

static sm_status sm__stl_numbers(sm__text *t, double x[3], const char *what, sm_report *r)
{
    const char *ts, *te;
    for (int k = 0; k < 3; k++) {
        if (!sm__text_tok(t, &ts, &te)) {
            sm_report_error(r, "STL line %zu: input ends inside a %s", t->line, what);
            return SM_EPARSE;
        }
        if (!sm__parse_double(t, ts, te, &x[k])) {
            sm_report_error(r, "STL line %zu: bad number '%.*s' in a %s", t->line,
                            (int)(te - ts > 40 ? 40 : te - ts), ts, what);
            return SM_EPARSE;
        }
    }
    return SM_OK;
}

static sm_status sm__stl_ascii(const unsigned char *buf, size_t n, sm__mb *b, sm__vhash *h,
                               sm_report *r)
{
    sm__text t;
    const char *ts, *te;
    int in_facet = 0, in_loop = 0, nloop = 0, have_solid = 0;
    uint32_t first = 0, prev = 0;
    sm_status st = sm__text_init(&t, buf, n);
    if (st != SM_OK) {
        sm_report_error(r, "STL: cannot create the C locale");
        goto done;
    }
    st = sm__vhash_resize(h, 1024, b);
    if (st != SM_OK) {
        sm_report_error(r, "STL: out of memory");
        goto done;
    }
    st = SM_EPARSE;
    while (sm__text_tok(&t, &ts, &te)) {
        double x[3];
        if (sm__tok_is(ts, te, "solid")) {
            if (in_facet)
                goto unexpected;
            have_solid = 1;
            sm__skip_line(&t);   /* the solid's name */
        } else if (!have_solid) {
            sm_report_error(r, "STL line %zu: expected 'solid'", t.line);
            goto done;
        } else if (sm__tok_is(ts, te, "endsolid")) {
            if (in_facet)
                goto unexpected;
            sm__skip_line(&t);
        } else if (sm__tok_is(ts, te, "facet")) {
            if (in_facet)
                goto unexpected;
            in_facet = 1;
            if (!sm__text_tok(&t, &ts, &te) || !sm__tok_is(ts, te, "normal")) {
                sm_report_error(r, "STL line %zu: expected 'facet normal'", t.line);
                goto done;
            }
            if ((st = sm__stl_numbers(&t, x, "facet normal", r)) != SM_OK)
                goto done;
            st = SM_EPARSE;
        } else if (sm__tok_is(ts, te, "outer")) {
            if (!in_facet || in_loop)
                goto unexpected;
            if (!sm__text_tok(&t, &ts, &te) || !sm__tok_is(ts, te, "loop")) {
                sm_report_error(r, "STL line %zu: expected 'outer loop'", t.line);
                goto done;
            }
            in_loop = 1;
            nloop = 0;
        } else if (sm__tok_is(ts, te, "vertex")) {
            uint32_t id;
            size_t line = t.line;
            if (!in_loop)
                goto unexpected;
            if ((st = sm__stl_numbers(&t, x, "vertex", r)) != SM_OK)
                goto done;
            st = sm__vhash_add(h, b, x, &id);
            if (st == SM_OK && nloop >= 2)
                st = sm__mb_tri(b, first, prev, id);   /* polygons: fan */
            if (st != SM_OK) {
                sm__mb_fail(b, st, r, "STL line %zu", line);
                goto done;
            }
            st = SM_EPARSE;
            if (nloop == 0)
                first = id;
            prev = id;
            if (nloop < 3)
                nloop++;
        } else if (sm__tok_is(ts, te, "endloop")) {
            if (!in_loop)
                goto unexpected;
            if (nloop < 3) {
                sm_report_error(r, "STL line %zu: facet has %d vertices, needs 3", t.line,
                                nloop);
                goto done;
            }
            in_loop = 0;
        } else if (sm__tok_is(ts, te, "endfacet")) {
            if (!in_facet || in_loop)
                goto unexpected;
            in_facet = 0;
        } else {
            goto unexpected;
        }
    }
    if (!have_solid) {
        sm_report_error(r, "STL: empty input");
        goto done;
    }
    if (in_facet) {
        sm_report_error(r, "STL line %zu: input ends inside a facet", t.line);
        goto done;
    }
    st = SM_OK;
    goto done;
unexpected:
    st = SM_EPARSE;
    sm_report_error(r, "STL line %zu: unexpected '%.*s'", t.line,
                    (int)(te - ts > 40 ? 40 : te - ts), ts);
done:
    sm__text_free(&t);
    return st;
}

sm_status sm__read_stl(const void *buf, size_t n, const sm_read_limits *lim, sm_mesh **out,
                       sm_report *r)
{
    const unsigned char *u = buf;
    sm__mb b;
    sm__vhash h = {NULL, 0};
    sm_status st;
    *out = NULL;
    sm__mb_init(&b, lim);
    if (sm__stl_is_binary(u, n))
        st = sm__stl_binary(u, n, &b, &h, lim, r);
    else if (sm__stl_is_ascii(u, n))
        st = sm__stl_ascii(u, n, &b, &h, r);
    else {
        st = SM_EPARSE;
        sm_report_error(r, "STL: %zu bytes are neither ASCII STL (starting with 'solid') nor "
                           "binary STL (84-byte header)", n);
    }
    if (st == SM_OK) {
        st = sm__mb_finish(&b, out);
        if (st != SM_OK)
            sm_report_error(r, "STL: out of memory");
    }
    sm_free(h.slot);
    sm__mb_free(&b);
    return st;
}
