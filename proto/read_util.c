/* shellmesh: reader helpers (see read_impl.h): the growable mesh builder that enforces
 * sm_read_limits, and the bounds-checked text cursor used by the OBJ, OFF, PLY and STL
 * parsers. */
#include "read_impl.h"
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "../core/alloc.h"

/* ---- mesh builder ---- */

void sm__mb_init(sm__mb *b, const sm_read_limits *lim)
{
    memset(b, 0, sizeof *b);
    if (lim) {
        b->maxv = lim->max_vertices;
        b->maxt = lim->max_triangles;
    }
}

static sm_status sm__mb_grow_v(sm__mb *b, size_t need)
{
    size_t cap = b->capv ? b->capv : 256;
    double *v;
    while (cap < need)
        cap = cap > SIZE_MAX / 2 ? need : cap * 2;
    if (b->maxv && cap > b->maxv)
        cap = need > b->maxv ? need : b->maxv;
    v = sm_realloc_array(b->v, cap, 3 * sizeof(double));
    if (!v)
        return SM_ENOMEM;
    b->v = v;
    b->capv = cap;
    return SM_OK;
}

static sm_status sm__mb_grow_t(sm__mb *b, size_t need)
{
    size_t cap = b->capt ? b->capt : 256;
    uint32_t *t;
    while (cap < need)
        cap = cap > SIZE_MAX / 2 ? need : cap * 2;
    if (b->maxt && cap > b->maxt)
        cap = need > b->maxt ? need : b->maxt;
    t = sm_realloc_array(b->t, cap, 3 * sizeof(uint32_t));
    if (!t)
        return SM_ENOMEM;
    b->t = t;
    b->capt = cap;
    return SM_OK;
}

sm_status sm__mb_reserve(sm__mb *b, size_t nv, size_t nt)
{
    sm_status st = SM_OK;
    if (b->maxv && nv > b->maxv)
        nv = b->maxv;
    if (b->maxt && nt > b->maxt)
        nt = b->maxt;
    if (nv > b->capv)
        st = sm__mb_grow_v(b, nv);
    if (st == SM_OK && nt > b->capt)
        st = sm__mb_grow_t(b, nt);
    return st;
}

sm_status sm__mb_vertex(sm__mb *b, double x, double y, double z)
{
    double *p;
    if ((b->maxv && b->nv >= b->maxv) || b->nv >= UINT32_MAX) {
        b->over = 'v';
        return SM_ELIMIT;
    }
    if (b->nv >= b->capv) {
        sm_status st = sm__mb_grow_v(b, b->nv + 1);
        if (st != SM_OK)
            return st;
    }
    p = b->v + 3 * b->nv++;
    p[0] = x;
    p[1] = y;
    p[2] = z;
    return SM_OK;
}

sm_status sm__mb_tri(sm__mb *b, uint32_t a, uint32_t c, uint32_t d)
{
    uint32_t *p;
    if (b->maxt && b->nt >= b->maxt) {
        b->over = 't';
        return SM_ELIMIT;
    }
    if (b->nt >= b->capt) {
        sm_status st = sm__mb_grow_t(b, b->nt + 1);
        if (st != SM_OK)
            return st;
    }
    p = b->t + 3 * b->nt++;
    p[0] = a;
    p[1] = c;
    p[2] = d;
    return SM_OK;
}

sm_status sm__mb_finish(sm__mb *b, sm_mesh **out)
{
    sm_mesh *m;
    sm_status st = SM_ENOMEM;
    *out = NULL;
    m = sm_calloc_array(1, sizeof *m);
    if (!m)
        goto done;
    /* Make sure both arrays exist (sm_mesh never has NULL arrays), then trim. */
    if ((!b->v && sm__mb_grow_v(b, 1) != SM_OK) || (!b->t && sm__mb_grow_t(b, 1) != SM_OK))
        goto done;
    if (b->capv > b->nv + 16) {
        double *v = sm_realloc_array(b->v, b->nv ? b->nv : 1, 3 * sizeof(double));
        if (v)
            b->v = v;
    }
    if (b->capt > b->nt + 16) {
        uint32_t *t = sm_realloc_array(b->t, b->nt ? b->nt : 1, 3 * sizeof(uint32_t));
        if (t)
            b->t = t;
    }
    m->v = b->v;
    m->t = b->t;
    m->nv = b->nv;
    m->nt = b->nt;
    b->v = NULL;
    b->t = NULL;
    *out = m;
    m = NULL;
    st = SM_OK;
done:
    sm_free(m);
    sm__mb_free(b);
    return st;
}

void sm__mb_free(sm__mb *b)
{
    sm_free(b->v);
    sm_free(b->t);
    b->v = NULL;
    b->t = NULL;
    b->nv = b->nt = b->capv = b->capt = 0;
}

sm_status sm__mb_fail(const sm__mb *b, sm_status st, sm_report *r, const char *fmt, ...)
{
    char where[96];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(where, sizeof where, fmt, ap);
    va_end(ap);
    if (st == SM_ELIMIT && b->over == 'v' && b->maxv && b->nv >= b->maxv)
        sm_report_error(r, "%s: more than %zu vertices (max_vertices limit)", where, b->maxv);
    else if (st == SM_ELIMIT && b->over == 'v')
        sm_report_error(r, "%s: more than %u vertices (32-bit indices)", where, UINT32_MAX);
    else if (st == SM_ELIMIT)
        sm_report_error(r, "%s: more than %zu triangles (max_triangles limit)", where, b->maxt);
    else if (st == SM_ENOMEM)
        sm_report_error(r, "%s: out of memory after %zu vertices and %zu triangles", where,
                        b->nv, b->nt);
    return st;
}

/* ---- text cursor ---- */

sm_status sm__text_init(sm__text *t, const void *buf, size_t n)
{
    t->p = buf;
    t->end = t->p + n;
    t->line = 0;
    t->pline = 1;
    t->c_locale = newlocale(LC_NUMERIC_MASK, "C", (locale_t)0);
    return t->c_locale == (locale_t)0 ? SM_ENOMEM : SM_OK;
}

void sm__text_free(sm__text *t)
{
    if (t->c_locale != (locale_t)0)
        freelocale(t->c_locale);
    t->c_locale = (locale_t)0;
}

int sm__text_line(sm__text *t, const char **ls, const char **le)
{
    const char *p = t->p;
    if (p >= t->end)
        return 0;
    *ls = p;
    while (p < t->end && *p != '\n' && *p != '\r')
        p++;
    *le = p;
    if (p < t->end && *p == '\r')
        p++;
    if (p < t->end && *p == '\n' && (p == *le || p[-1] == '\r'))
        p++;
    t->p = p;
    t->line = t->pline++;
    return 1;
}

static int sm__is_space(char c)
{
    return c == ' ' || c == '\t' || c == '\v' || c == '\f' || c == '\r' || c == '\n';
}

int sm__tok(const char **p, const char *le, const char **ts, const char **te)
{
    const char *q = *p;
    while (q < le && sm__is_space(*q))
        q++;
    if (q >= le) {
        *p = q;
        return 0;
    }
    *ts = q;
    while (q < le && !sm__is_space(*q))
        q++;
    *te = q;
    *p = q;
    return 1;
}

int sm__text_tok(sm__text *t, const char **ts, const char **te)
{
    const char *q = t->p;
    while (q < t->end && sm__is_space(*q)) {
        /* \r\n counts as one line break, a lone \r as one too. */
        if (*q == '\n' || (*q == '\r' && (q + 1 >= t->end || q[1] != '\n')))
            t->pline++;
        q++;
    }
    t->p = q;
    t->line = t->pline;
    if (q >= t->end)
        return 0;
    *ts = q;
    while (q < t->end && !sm__is_space(*q))
        q++;
    *te = q;
    t->p = q;
    return 1;
}

int sm__parse_double(const sm__text *t, const char *ts, const char *te, double *out)
{
    char tmp[128];
    char *endp;
    size_t len = (size_t)(te - ts);
    if (len == 0 || len >= sizeof tmp)
        return 0;
    memcpy(tmp, ts, len);
    tmp[len] = '\0';
    *out = strtod_l(tmp, &endp, t->c_locale);
    return endp == tmp + len;
}

int sm__parse_int(const char *ts, const char *te, int64_t *out)
{
    int neg = 0;
    int64_t v = 0;
    if (ts < te && (*ts == '-' || *ts == '+')) {
        neg = *ts == '-';
        ts++;
    }
    if (ts >= te)
        return 0;
    for (; ts < te; ts++) {
        int d;
        if (*ts < '0' || *ts > '9')
            return 0;
        d = *ts - '0';
        if (v > (INT64_MAX - d) / 10)
            v = INT64_MAX;
        else
            v = v * 10 + d;
    }
    *out = neg ? -v : v;
    return 1;
}

int sm__tok_is(const char *ts, const char *te, const char *word)
{
    size_t len = strlen(word);
    return (size_t)(te - ts) == len && memcmp(ts, word, len) == 0;
}

int sm__tok_is_ci(const char *ts, const char *te, const char *word)
{
    size_t len = strlen(word);
    if ((size_t)(te - ts) != len)
        return 0;
    for (size_t i = 0; i < len; i++) {
        char a = ts[i], c = word[i];
        if (a >= 'A' && a <= 'Z')
            a = (char)(a - 'A' + 'a');
        if (c >= 'A' && c <= 'Z')
            c = (char)(c - 'A' + 'a');
        if (a != c)
            return 0;
    }
    return 1;
}
