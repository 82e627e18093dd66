/* shellmesh: Wavefront OBJ reader. Uses "v" and "f" statements (v/vt/vn index triples,
 * negative = relative indices), fan-triangulates polygons, ignores every other statement,
 * comments and extra tokens. */
#include "read_impl.h"

/* Resolves an OBJ index (1-based, or negative = relative to the vertices read so far) to a
 * 0-based index; unresolvable indices become UINT32_MAX and are left to sm_repair(). */
static uint32_t sm__obj_index(int64_t i, size_t nv)
{
    if (i > 0)
        return sm__clamp_index(i - 1);
    if (i < 0 && (uint64_t)(-(i + 1)) < (uint64_t)nv)
        return sm__clamp_index((int64_t)nv + i);
    return UINT32_MAX;
}

/* The vertex index of a face corner "v", "v/vt", "v//vn" or "v/vt/vn". */
static int sm__obj_corner(const char *ts, const char *te, int64_t *out)
{
    const char *s = ts;
    while (s < te && *s != '/')
        s++;
    return sm__parse_int(ts, s, out);
}

sm_status sm__read_obj(const void *buf, size_t n, const sm_read_limits *lim, sm_mesh **out,
                       sm_report *r)
{
    sm__text t;
    sm__mb b;
    const char *ls, *le;
    sm_status st;
    *out = NULL;
    sm__mb_init(&b, lim);
    st = sm__text_init(&t, buf, n);
    if (st != SM_OK) {
        sm_report_error(r, "OBJ: cannot create the C locale");
        goto done;
    }
    while (sm__text_line(&t, &ls, &le)) {
        const char *p = ls, *ts, *te, *hash = ls;
        while (hash < le && *hash != '#')
            hash++;
        le = hash;   /* a comment runs to the end of the line */
        if (!sm__tok(&p, le, &ts, &te))
            continue;
        if (sm__tok_is(ts, te, "v")) {
            double x[3];
            for (int k = 0; k < 3; k++) {
                if (!sm__tok(&p, le, &ts, &te)) {
                    st = SM_EPARSE;
                    sm_report_error(r, "OBJ line %zu: vertex has %d coordinates, needs 3",
                                    t.line, k);
                    goto done;
                }
                if (!sm__parse_double(&t, ts, te, &x[k])) {
                    st = SM_EPARSE;
                    sm_report_error(r, "OBJ line %zu: bad vertex coordinate '%.*s'", t.line,
                                    (int)(te - ts > 40 ? 40 : te - ts), ts);
                    goto done;
                }
            }
            st = sm__mb_vertex(&b, x[0], x[1], x[2]);
            if (st != SM_OK) {
                sm__mb_fail(&b, st, r, "OBJ line %zu", t.line);
                goto done;
            }
        } else if (sm__tok_is(ts, te, "f")) {
            uint32_t first = 0, prev = 0;
            int k = 0;
            while (sm__tok(&p, le, &ts, &te)) {
                int64_t i;
                uint32_t cur;
                if (!sm__obj_corner(ts, te, &i)) {
                    st = SM_EPARSE;
                    sm_report_error(r, "OBJ line %zu: bad face index '%.*s'", t.line,
                                    (int)(te - ts > 40 ? 40 : te - ts), ts);
                    goto done;
                }
                cur = sm__obj_index(i, b.nv);
                if (k == 0)
                    first = cur;
                else if (k >= 2) {
                    st = sm__mb_tri(&b, first, prev, cur);
                    if (st != SM_OK) {
                        sm__mb_fail(&b, st, r, "OBJ line %zu", t.line);
                        goto done;
                    }
                }
                prev = cur;
                k++;
            }
            if (k < 3) {
                st = SM_EPARSE;
                sm_report_error(r, "OBJ line %zu: face has %d vertices, needs at least 3",
                                t.line, k);
                goto done;
            }
        }
        /* vt, vn, o, g, s, usemtl, mtllib, l, p, ...: not needed for a surface. */
    }
    st = sm__mb_finish(&b, out);
    if (st != SM_OK)
        sm_report_error(r, "OBJ: out of memory");
done:
    sm__mb_free(&b);
    sm__text_free(&t);
    return st;
}
