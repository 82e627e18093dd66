/* shellmesh: Stanford PLY reader: ascii, binary_little_endian and binary_big_endian. Uses
 * the "vertex" element's x/y/z (any scalar type) and the "face" element's vertex_indices /
 * vertex_index list (any count and index types); every other element and property is
 * skipped by its type. Counts in the header are checked against the bytes that follow. */
#include "read_impl.h"
#include <math.h>
#include <stdio.h>
#include <string.h>
#include "../core/alloc.h"

#define SM_PLY_MAX_ELEMENTS 32
#define SM_PLY_MAX_PROPS 64

typedef enum sm__ply_type {
    SM_PLY_NONE = 0, SM_PLY_I8, SM_PLY_U8, SM_PLY_I16, SM_PLY_U16, SM_PLY_I32, SM_PLY_U32,
    SM_PLY_F32, SM_PLY_F64
} sm__ply_type;

enum { SM_PLY_SKIP = 0, SM_PLY_X, SM_PLY_Y, SM_PLY_Z, SM_PLY_INDICES };
enum { SM_PLY_OTHER = 0, SM_PLY_VERTEX, SM_PLY_FACE };
enum { SM_PLY_ASCII = 0, SM_PLY_LE, SM_PLY_BE };

typedef struct sm__ply_prop {
    sm__ply_type type;    /* scalar type, or list item type */
    sm__ply_type ctype;   /* list count type; SM_PLY_NONE for a scalar */
    int role;
} sm__ply_prop;

typedef struct sm__ply_elem {
    int kind;
    uint64_t count;
    int nprops;
    sm__ply_prop props[SM_PLY_MAX_PROPS];
    size_t header_line;
} sm__ply_elem;

typedef struct sm__ply {
    int format;
    int nelems;
    sm__ply_elem elems[SM_PLY_MAX_ELEMENTS];
    sm__text t;           /* ASCII body: token cursor */
    const unsigned char *base, *p, *end;   /* binary body */
    sm__mb b;
    sm_report *r;
} sm__ply;

static sm__ply_type sm__ply_type_of(const char *ts, const char *te)
{
    static const struct { const char *name; sm__ply_type type; } names[] = {
        {"char", SM_PLY_I8},     {"int8", SM_PLY_I8},      {"uchar", SM_PLY_U8},
        {"uint8", SM_PLY_U8},    {"short", SM_PLY_I16},    {"int16", SM_PLY_I16},
        {"ushort", SM_PLY_U16},  {"uint16", SM_PLY_U16},   {"int", SM_PLY_I32},
        {"int32", SM_PLY_I32},   {"uint", SM_PLY_U32},     {"uint32", SM_PLY_U32},
        {"float", SM_PLY_F32},   {"float32", SM_PLY_F32},  {"double", SM_PLY_F64},
        {"float64", SM_PLY_F64},
    };
    for (size_t i = 0; i < sizeof names / sizeof names[0]; i++)
        if (sm__tok_is(ts, te, names[i].name))
            return names[i].type;
    return SM_PLY_NONE;
}

static size_t sm__ply_size(sm__ply_type t)
{
    static const size_t sizes[] = {0, 1, 1, 2, 2, 4, 4, 4, 8};
    return sizes[t];
}

/* Bytes one instance needs at least: binary = scalars + list counts (lists may be empty);
 * ASCII = one digit and one separator per value (the last may lack its separator). */
static uint64_t sm__ply_min_bytes(const sm__ply *P, const sm__ply_elem *e)
{
    uint64_t s = 0;
    for (int i = 0; i < e->nprops; i++) {
        const sm__ply_prop *q = &e->props[i];
        if (P->format == SM_PLY_ASCII)
            s += 2;
        else
            s += sm__ply_size(q->ctype != SM_PLY_NONE ? q->ctype : q->type);
    }
    return s;
}

static sm_status sm__ply_header(sm__ply *P, size_t n)
{
    sm__text *t = &P->t;
    const char *ls, *le, *p, *ts, *te;
    sm__ply_elem *cur = NULL;
    int have_format = 0;
    sm_report *r = P->r;

    if (!sm__text_line(t, &ls, &le) || (p = ls, !sm__tok(&p, le, &ts, &te)) ||
        !sm__tok_is(ts, te, "ply")) {
        sm_report_error(r, "PLY line 1: missing the 'ply' magic line");
        return SM_EPARSE;
    }
    for (;;) {
        if (!sm__text_line(t, &ls, &le)) {
            sm_report_error(r, "PLY: header has no end_header line (%zu bytes)", n);
            return SM_EPARSE;
        }
        p = ls;
        if (!sm__tok(&p, le, &ts, &te))
            continue;
        if (sm__tok_is(ts, te, "end_header"))
            break;
        if (sm__tok_is(ts, te, "comment") || sm__tok_is(ts, te, "obj_info"))
            continue;
        if (sm__tok_is(ts, te, "format")) {
            if (!sm__tok(&p, le, &ts, &te)) {
                sm_report_error(r, "PLY line %zu: format without a value", t->line);
                return SM_EPARSE;
            }
            if (sm__tok_is(ts, te, "ascii"))
                P->format = SM_PLY_ASCII;
            else if (sm__tok_is(ts, te, "binary_little_endian"))
                P->format = SM_PLY_LE;
            else if (sm__tok_is(ts, te, "binary_big_endian"))
                P->format = SM_PLY_BE;
            else {
                sm_report_error(r, "PLY line %zu: unknown format '%.*s'", t->line,
                                (int)(te - ts > 40 ? 40 : te - ts), ts);
                return SM_EFORMAT;
            }
            have_format = 1;
        } else if (sm__tok_is(ts, te, "element")) {
            const char *ns, *ne;
            int64_t count;
            if (P->nelems >= SM_PLY_MAX_ELEMENTS) {
                sm_report_error(r, "PLY line %zu: more than %d elements", t->line,
                                SM_PLY_MAX_ELEMENTS);
                return SM_ELIMIT;
            }
            if (!sm__tok(&p, le, &ns, &ne) || !sm__tok(&p, le, &ts, &te) ||
                !sm__parse_int(ts, te, &count) || count < 0) {
                sm_report_error(r, "PLY line %zu: expected 'element <name> <count>'", t->line);
                return SM_EPARSE;
            }
            cur = &P->elems[P->nelems++];
            memset(cur, 0, sizeof *cur);
            cur->count = (uint64_t)count;
            cur->header_line = t->line;
            /* Only the first vertex and face elements are used. */
            cur->kind = SM_PLY_OTHER;
            if (sm__tok_is(ns, ne, "vertex") || sm__tok_is(ns, ne, "face")) {
                int want = sm__tok_is(ns, ne, "vertex") ? SM_PLY_VERTEX : SM_PLY_FACE;
                int seen = 0;
                for (int i = 0; i < P->nelems - 1; i++)
                    seen |= P->elems[i].kind == want;
                if (!seen)
                    cur->kind = want;
            }
        } else if (sm__tok_is(ts, te, "property")) {
            sm__ply_prop *q;
            if (!cur) {
                sm_report_error(r, "PLY line %zu: property before any element", t->line);
                return SM_EPARSE;
            }
            if (cur->nprops >= SM_PLY_MAX_PROPS) {
                sm_report_error(r, "PLY line %zu: more than %d properties in one element",
                                t->line, SM_PLY_MAX_PROPS);
                return SM_ELIMIT;
            }
            q = &cur->props[cur->nprops];
            memset(q, 0, sizeof *q);
            if (!sm__tok(&p, le, &ts, &te)) {
                sm_report_error(r, "PLY line %zu: property without a type", t->line);
                return SM_EPARSE;
            }
            if (sm__tok_is(ts, te, "list")) {
                if (!sm__tok(&p, le, &ts, &te) ||
                    (q->ctype = sm__ply_type_of(ts, te)) == SM_PLY_NONE ||
                    !sm__tok(&p, le, &ts, &te) ||
                    (q->type = sm__ply_type_of(ts, te)) == SM_PLY_NONE) {
                    sm_report_error(r, "PLY line %zu: bad list property types", t->line);
                    return SM_EPARSE;
                }
            } else if ((q->type = sm__ply_type_of(ts, te)) == SM_PLY_NONE) {
                sm_report_error(r, "PLY line %zu: unknown property type '%.*s'", t->line,
                                (int)(te - ts > 40 ? 40 : te - ts), ts);
                return SM_EPARSE;
            }
            if (!sm__tok(&p, le, &ts, &te)) {
                sm_report_error(r, "PLY line %zu: property without a name", t->line);
                return SM_EPARSE;
            }
            q->role = SM_PLY_SKIP;
            if (cur->kind == SM_PLY_VERTEX && q->ctype == SM_PLY_NONE) {
                int role = sm__tok_is(ts, te, "x")   ? SM_PLY_X
                           : sm__tok_is(ts, te, "y") ? SM_PLY_Y
                           : sm__tok_is(ts, te, "z") ? SM_PLY_Z
                                                     : SM_PLY_SKIP;
                for (int i = 0; i < cur->nprops && role; i++)
                    if (cur->props[i].role == role)
                        role = SM_PLY_SKIP;   /* a repeated name: the first one wins */
                q->role = role;
            } else if (cur->kind == SM_PLY_FACE && q->ctype != SM_PLY_NONE &&
                       (sm__tok_is(ts, te, "vertex_indices") ||
                        sm__tok_is(ts, te, "vertex_index"))) {
                int seen = 0;
                for (int i = 0; i < cur->nprops; i++)
                    seen |= cur->props[i].role == SM_PLY_INDICES;
                q->role = seen ? SM_PLY_SKIP : SM_PLY_INDICES;
            }
            cur->nprops++;
        } else {
            sm_report_error(r, "PLY line %zu: unknown header keyword '%.*s'", t->line,
                            (int)(te - ts > 40 ? 40 : te - ts), ts);
            return SM_EPARSE;
        }
    }
    if (!have_format) {
        sm_report_error(r, "PLY: header has no format line");
        return SM_EPARSE;
    }
    return SM_OK;
}

/* Checks the header's claims: x/y/z present, counts within limits and within what the
 * remaining bytes can hold. */
static sm_status sm__ply_check(sm__ply *P, const sm_read_limits *lim, size_t rest)
{
    uint64_t need = 0;
    int have_vertex = 0;
    for (int i = 0; i < P->nelems; i++) {
        const sm__ply_elem *e = &P->elems[i];
        uint64_t mb = sm__ply_min_bytes(P, e);
        if (e->kind == SM_PLY_VERTEX) {
            int got = 0;
            for (int k = 0; k < e->nprops; k++)
                got |= e->props[k].role ? 1 << e->props[k].role : 0;
            if (got != ((1 << SM_PLY_X) | (1 << SM_PLY_Y) | (1 << SM_PLY_Z))) {
                sm_report_error(P->r, "PLY line %zu: vertex element lacks scalar x, y and z",
                                e->header_line);
                return SM_EPARSE;
            }
            have_vertex = 1;
            if (lim && lim->max_vertices && e->count > lim->max_vertices) {
                sm_report_error(P->r,
                                "PLY line %zu: %llu vertices exceed the max_vertices limit "
                                "of %zu",
                                e->header_line, (unsigned long long)e->count,
                                lim->max_vertices);
                return SM_ELIMIT;
            }
        }
        if (e->kind == SM_PLY_FACE && e->count > 0) {
            int got = 0;
            for (int k = 0; k < e->nprops; k++)
                got |= e->props[k].role == SM_PLY_INDICES;
            if (!got) {
                sm_report_error(P->r, "PLY line %zu: face element has no vertex_indices or "
                                      "vertex_index list", e->header_line);
                return SM_EPARSE;
            }
        }
        if (e->kind == SM_PLY_FACE && lim && lim->max_triangles &&
            e->count > lim->max_triangles) {
            sm_report_error(P->r,
                            "PLY line %zu: %llu faces exceed the max_triangles limit of %zu",
                            e->header_line, (unsigned long long)e->count, lim->max_triangles);
            return SM_ELIMIT;
        }
        if (mb == 0)
            continue;   /* no data at all: nothing to read, whatever the count */
        if (e->count > ((uint64_t)rest + 1) / mb || need + e->count * mb > (uint64_t)rest + 1) {
            sm_report_error(P->r,
                            "PLY line %zu: header claims %llu elements of at least %llu bytes, "
                            "but only %zu bytes of data follow the header",
                            e->header_line, (unsigned long long)e->count,
                            (unsigned long long)mb, rest);
            return SM_EPARSE;
        }
        need += e->count * mb;
    }
    if (!have_vertex) {
        sm_report_error(P->r, "PLY: no vertex element");
        return SM_EPARSE;
    }
    return SM_OK;
}

/* ---- values ---- */

/* Reads one binary value of type ty; 0 if the data ends first. */
static int sm__ply_bin(sm__ply *P, sm__ply_type ty, double *out)
{
    size_t sz = sm__ply_size(ty);
    unsigned char b[8];
    uint64_t u = 0;
    if ((size_t)(P->end - P->p) < sz)
        return 0;
    for (size_t i = 0; i < sz; i++)
        b[i] = P->p[P->format == SM_PLY_BE ? sz - 1 - i : i];   /* little-endian order */
    P->p += sz;
    for (size_t i = sz; i-- > 0;)
        u = (u << 8) | b[i];
    switch (ty) {
    case SM_PLY_I8: *out = (double)(int8_t)(uint8_t)u; break;
    case SM_PLY_U8: *out = (double)(uint8_t)u; break;
    case SM_PLY_I16: *out = (double)(int16_t)(uint16_t)u; break;
    case SM_PLY_U16: *out = (double)(uint16_t)u; break;
    case SM_PLY_I32: *out = (double)(int32_t)(uint32_t)u; break;
    case SM_PLY_U32: *out = (double)(uint32_t)u; break;
    case SM_PLY_F32: {
        uint32_t w = (uint32_t)u;
        float f;
        memcpy(&f, &w, sizeof f);
        *out = (double)f;
        break;
    }
    case SM_PLY_F64: memcpy(out, &u, sizeof *out); break;
    default: return 0;
    }
    return 1;
}

/* Where we are, for messages: "line N" (ASCII) or "byte N" (binary). */
static void sm__ply_where(const sm__ply *P, char *buf, size_t n)
{
    if (P->format == SM_PLY_ASCII)
        snprintf(buf, n, "PLY line %zu", P->t.line);
    else
        snprintf(buf, n, "PLY byte %zu", (size_t)(P->p - P->base));
}

static sm_status sm__ply_value(sm__ply *P, sm__ply_type ty, double *out, const char *what,
                               uint64_t inst)
{
    char where[48];
    if (P->format == SM_PLY_ASCII) {
        const char *ts, *te;
        if (!sm__text_tok(&P->t, &ts, &te)) {
            sm_report_error(P->r, "PLY line %zu: input ends inside %s %llu", P->t.line, what,
                            (unsigned long long)inst);
            return SM_EPARSE;
        }
        if (!sm__parse_double(&P->t, ts, te, out)) {
            sm_report_error(P->r, "PLY line %zu: bad number '%.*s' in %s %llu", P->t.line,
                            (int)(te - ts > 40 ? 40 : te - ts), ts, what,
                            (unsigned long long)inst);
            return SM_EPARSE;
        }
        return SM_OK;
    }
    if (!sm__ply_bin(P, ty, out)) {
        sm__ply_where(P, where, sizeof where);
        sm_report_error(P->r, "%s: input ends inside %s %llu", where, what,
                        (unsigned long long)inst);
        return SM_EPARSE;
    }
    return SM_OK;
}

/* A list count: a non-negative integer. */
static sm_status sm__ply_count(sm__ply *P, sm__ply_type ty, uint64_t *out, const char *what,
                               uint64_t inst)
{
    double d;
    char where[48];
    sm_status st = sm__ply_value(P, ty, &d, what, inst);
    if (st != SM_OK)
        return st;
    if (!(d >= 0 && d <= 4294967295.0) || d != floor(d)) {
        sm__ply_where(P, where, sizeof where);
        sm_report_error(P->r, "%s: bad list count %g in %s %llu", where, d, what,
                        (unsigned long long)inst);
        return SM_EPARSE;
    }
    *out = (uint64_t)d;
    return SM_OK;
}

static sm_status sm__ply_skip_list(sm__ply *P, const sm__ply_prop *q, const char *what,
                                   uint64_t inst)
{
    uint64_t cnt;
    double d;
    sm_status st = sm__ply_count(P, q->ctype, &cnt, what, inst);
    if (st != SM_OK)
        return st;
    if (P->format != SM_PLY_ASCII) {
        uint64_t bytes = cnt * sm__ply_size(q->type);
        char where[48];
        if (bytes > (uint64_t)(P->end - P->p)) {
            sm__ply_where(P, where, sizeof where);
            sm_report_error(P->r, "%s: list of %llu items in %s %llu runs past the end",
                            where, (unsigned long long)cnt, what, (unsigned long long)inst);
            return SM_EPARSE;
        }
        P->p += bytes;
        return SM_OK;
    }
    for (uint64_t i = 0; i < cnt; i++)
        if ((st = sm__ply_value(P, q->type, &d, what, inst)) != SM_OK)
            return st;
    return SM_OK;
}

static sm_status sm__ply_face_list(sm__ply *P, const sm__ply_prop *q, uint64_t inst)
{
    uint64_t cnt;
    uint32_t first = 0, prev = 0;
    char where[48];
    sm_status st = sm__ply_count(P, q->ctype, &cnt, "face", inst);
    if (st != SM_OK)
        return st;
    if (cnt < 3) {
        sm__ply_where(P, where, sizeof where);
        sm_report_error(P->r, "%s: face %llu has %llu vertices, needs at least 3", where,
                        (unsigned long long)inst, (unsigned long long)cnt);
        return SM_EPARSE;
    }
    if (P->format != SM_PLY_ASCII &&
        cnt * sm__ply_size(q->type) > (uint64_t)(P->end - P->p)) {
        sm__ply_where(P, where, sizeof where);
        sm_report_error(P->r, "%s: face %llu with %llu vertices runs past the end", where,
                        (unsigned long long)inst, (unsigned long long)cnt);
        return SM_EPARSE;
    }
    for (uint64_t j = 0; j < cnt; j++) {
        double d;
        uint32_t cur;
        if ((st = sm__ply_value(P, q->type, &d, "face", inst)) != SM_OK)
            return st;
        if (d != floor(d) && !isnan(d)) {
            sm__ply_where(P, where, sizeof where);
            sm_report_error(P->r, "%s: face %llu has a non-integer index %g", where,
                            (unsigned long long)inst, d);
            return SM_EPARSE;
        }
        cur = (d >= 0 && d <= 4294967295.0) ? (uint32_t)d : UINT32_MAX;
        if (j == 0)
            first = cur;
        else if (j >= 2) {
            st = sm__mb_tri(&P->b, first, prev, cur);
            if (st != SM_OK) {
                sm__ply_where(P, where, sizeof where);
                return sm__mb_fail(&P->b, st, P->r, "%s", where);
            }
        }
        prev = cur;
    }
    return SM_OK;
}

static sm_status sm__ply_body(sm__ply *P)
{
    sm_status st = SM_OK;
    char where[48];
    for (int e = 0; e < P->nelems; e++) {
        const sm__ply_elem *el = &P->elems[e];
        const char *what = el->kind == SM_PLY_VERTEX ? "vertex"
                           : el->kind == SM_PLY_FACE ? "face"
                                                     : "element";
        if (el->nprops == 0)
            continue;
        for (uint64_t i = 0; i < el->count; i++) {
            double x[4] = {0, 0, 0, 0}, d;
            for (int k = 0; k < el->nprops; k++) {
                const sm__ply_prop *q = &el->props[k];
                if (q->role == SM_PLY_INDICES)
                    st = sm__ply_face_list(P, q, i);
                else if (q->ctype != SM_PLY_NONE)
                    st = sm__ply_skip_list(P, q, what, i);
                else {
                    st = sm__ply_value(P, q->type, &d, what, i);
                    if (q->role >= SM_PLY_X && q->role <= SM_PLY_Z)
                        x[q->role] = d;
                }
                if (st != SM_OK)
                    return st;
            }
            if (el->kind == SM_PLY_VERTEX) {
                st = sm__mb_vertex(&P->b, x[SM_PLY_X], x[SM_PLY_Y], x[SM_PLY_Z]);
                if (st != SM_OK) {
                    sm__ply_where(P, where, sizeof where);
                    return sm__mb_fail(&P->b, st, P->r, "%s", where);
                }
            }
        }
    }
    return st;
}

sm_status sm__read_ply(const void *buf, size_t n, const sm_read_limits *lim, sm_mesh **out,
                       sm_report *r)
{
    sm__ply *P;
    size_t rest;
    sm_status st;
    *out = NULL;
    P = sm_calloc_array(1, sizeof *P);
    if (!P) {
        sm_report_error(r, "PLY: out of memory");
        return SM_ENOMEM;
    }
    P->r = r;
    sm__mb_init(&P->b, lim);
    st = sm__text_init(&P->t, buf, n);
    if (st != SM_OK) {
        sm_report_error(r, "PLY: cannot create the C locale");
        goto done;
    }
    st = sm__ply_header(P, n);
    if (st != SM_OK)
        goto done;
    rest = (size_t)(P->t.end - P->t.p);
    st = sm__ply_check(P, lim, rest);
    if (st != SM_OK)
        goto done;
    for (int e = 0; e < P->nelems; e++) {
        /* Counts were checked against the input size, so reserving is bounded by it. */
        if (P->elems[e].kind == SM_PLY_VERTEX)
            st = sm__mb_reserve(&P->b, (size_t)P->elems[e].count, P->b.capt);
        else if (P->elems[e].kind == SM_PLY_FACE)
            st = sm__mb_reserve(&P->b, P->b.capv, (size_t)P->elems[e].count);
        if (st != SM_OK) {
            sm__mb_fail(&P->b, st, r, "PLY line %zu", P->elems[e].header_line);
            goto done;
        }
    }
    P->base = (const unsigned char *)buf;
    P->p = (const unsigned char *)P->t.p;
    P->end = P->base + n;
    st = sm__ply_body(P);
    if (st != SM_OK)
        goto done;
    st = sm__mb_finish(&P->b, out);
    if (st != SM_OK)
        sm_report_error(r, "PLY: out of memory");
done:
    sm__mb_free(&P->b);
    sm__text_free(&P->t);
    sm_free(P);
    return st;
}
