/* shellmesh: internals shared by the mesh readers: a growable mesh builder with limits,
 * a bounds-checked text cursor (lines, tokens, numbers) and the per-format entry points.
 * Nothing here reads past [p, end): the input buffers are not NUL-terminated. */
#ifndef SM_READ_IMPL_H
#define SM_READ_IMPL_H
#include <locale.h>
#include <stddef.h>
#include <stdint.h>
#include "read.h"

/* ---- mesh builder ---- */
typedef struct sm__mb {
    double *v;
    uint32_t *t;
    size_t nv, nt, capv, capt;
    size_t maxv, maxt;   /* 0 = unlimited */
    char over;           /* which limit the last SM_ELIMIT hit: 'v' or 't' */
} sm__mb;

void sm__mb_init(sm__mb *b, const sm_read_limits *lim);
/* Ensures room for nv vertices and nt triangles in total (a hint, not a limit). */
sm_status sm__mb_reserve(sm__mb *b, size_t nv, size_t nt);
/* SM_ELIMIT beyond the limits, SM_ENOMEM on allocation failure. */
sm_status sm__mb_vertex(sm__mb *b, double x, double y, double z);
sm_status sm__mb_tri(sm__mb *b, uint32_t a, uint32_t c, uint32_t d);
/* Hands the arrays over as an sm_mesh (the builder is emptied either way). */
sm_status sm__mb_finish(sm__mb *b, sm_mesh **out);
void sm__mb_free(sm__mb *b);
/* Turns a builder status into a message prefixed by the position, e.g. "line 12". */
sm_status sm__mb_fail(const sm__mb *b, sm_status st, sm_report *r, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));

/* ---- text cursor ---- */
typedef struct sm__text {
    const char *p, *end;
    size_t line;          /* 1-based number of the line last returned / last token's line */
    size_t pline;         /* 1-based number of the line p is on */
    locale_t c_locale;    /* "C" numeric locale for strtod_l */
} sm__text;

/* Returns 0 on success; SM_ENOMEM if the C locale cannot be created. */
sm_status sm__text_init(sm__text *t, const void *buf, size_t n);
void sm__text_free(sm__text *t);
/* Next line [*ls, *le) without its terminator (\n, \r\n or \r); 0 at end of input. Sets
 * t->line to that line's number. */
int sm__text_line(sm__text *t, const char **ls, const char **le);
/* Next whitespace-separated token within [*p, le); 0 when the line is exhausted. */
int sm__tok(const char **p, const char *le, const char **ts, const char **te);
/* Next token across lines (t->line follows); 0 at end of input. */
int sm__text_tok(sm__text *t, const char **ts, const char **te);
/* Parses the whole token as a double (decimal, exponent, inf, nan); 0 on failure. */
int sm__parse_double(const sm__text *t, const char *ts, const char *te, double *out);
/* Parses the whole token as a signed decimal integer, saturating at +-INT64_MAX; 0 on
 * failure. */
int sm__parse_int(const char *ts, const char *te, int64_t *out);
/* 1 if [ts, te) equals the NUL-terminated word (case-sensitive). */
int sm__tok_is(const char *ts, const char *te, const char *word);
/* Case-insensitive variant. */
int sm__tok_is_ci(const char *ts, const char *te, const char *word);

/* An index as passed on to the mesh: values outside [0, UINT32_MAX] become UINT32_MAX. */
static inline uint32_t sm__clamp_index(int64_t i)
{
    return (i < 0 || i > (int64_t)UINT32_MAX) ? UINT32_MAX : (uint32_t)i;
}

/* ---- formats ---- */
sm_status sm__read_obj(const void *buf, size_t n, const sm_read_limits *lim, sm_mesh **out,
                       sm_report *r);
sm_status sm__read_off(const void *buf, size_t n, const sm_read_limits *lim, sm_mesh **out,
                       sm_report *r);
sm_status sm__read_ply(const void *buf, size_t n, const sm_read_limits *lim, sm_mesh **out,
                       sm_report *r);
sm_status sm__read_stl(const void *buf, size_t n, const sm_read_limits *lim, sm_mesh **out,
                       sm_report *r);
/* 1 if buf is a binary STL (exact size match, or not text starting with "solid"). */
int sm__stl_is_binary(const unsigned char *buf, size_t n);

#endif
