/* shellmesh: Object File Format (OFF) reader, ASCII only: "[ST][C][N]OFF" header, counts
 * line, one vertex per line (extra values such as colours ignored), one polygon per line
 * ("n i0 .. in-1 [colour]"), fan-triangulated. '#' starts a comment. */
#include "read_impl.h"
#include <string.h>

/* Next non-empty, comment-stripped line; 0 at end of input. */
static int sm__off_line(sm__text *t, const char **ls, const char **le)
{
    while (sm__text_line(t, ls, le)) {
        const char *p = *ls, *ts, *te, *h = *ls;
        while (h < *le && *h != '#')
            h++;
        *le = h;
        if (sm__tok(&p, *le, &ts, &te))
            return 1;
    }
    return 0;
}

/* Header keyword: optional ST, C, N prefixes then "OFF". 4OFF / nOFF (other dimensions)
 * and "OFF BINARY" are refused by the caller. */
static int sm__off_keyword(const char *ts, const char *te)
{
    size_t len = (size_t)(te - ts);
    const char *s = ts;
    if (len < 3 || memcmp(te - 3, "OFF", 3) != 0)
        return 0;
    if (te - 3 - s >= 2 && s[0] == 'S' && s[1] == 'T')
        s += 2;
    if (s < te - 3 && *s == 'C')
        s++;
    if (s < te - 3 && *s == 'N')
        s++;
    return s == te - 3;
}

static int sm__off_count(const char *ts, const char *te, int64_t *v)
{
    return sm__parse_int(ts, te, v) && *v >= 0;
}

sm_status sm__read_off(const void *buf, size_t n, const sm_read_limits *lim, sm_mesh **out,
                       sm_report *r)
{
    sm__text t;
    sm__mb b;
    const char *ls, *le, *p, *ts, *te;
    int64_t cnt[3] = {0, 0, 0};
    int ncnt = 0;
    size_t nv, nf, rest;
    sm_status st;
    *out = NULL;
    sm__mb_init(&b, lim);
    st = sm__text_init(&t, buf, n);
    if (st != SM_OK) {
        sm_report_error(r, "OFF: cannot create the C locale");
        goto done;
    }
    st = SM_EPARSE;
    if (!sm__off_line(&t, &ls, &le)) {
        sm_report_error(r, "OFF: empty input");
        goto done;
    }
    p = ls;
    sm__tok(&p, le, &ts, &te);
    if (!sm__off_keyword(ts, te)) {
        if (te - ts >= 4 && memcmp(te - 4, "4OFF", 4) == 0)
            st = SM_EFORMAT;
        sm_report_error(r, "OFF line %zu: expected an OFF header keyword, found '%.*s'",
                        t.line, (int)(te - ts > 40 ? 40 : te - ts), ts);
        goto done;
    }
    /* Counts may follow on the header line or come on the next line. */
    while (ncnt < 3) {
        if (!sm__tok(&p, le, &ts, &te)) {
            if (ncnt > 0)
                break;
            if (!sm__off_line(&t, &ls, &le)) {
                sm_report_error(r, "OFF: missing the vertex/face counts line");
                goto done;
            }
            p = ls;
            continue;
        }
        if (ncnt == 0 && sm__tok_is_ci(ts, te, "BINARY")) {
            st = SM_EFORMAT;
            sm_report_error(r, "OFF line %zu: binary OFF is not supported", t.line);
            goto done;
        }
        if (!sm__off_count(ts, te, &cnt[ncnt])) {
            sm_report_error(r, "OFF line %zu: bad count '%.*s'", t.line,
                            (int)(te - ts > 40 ? 40 : te - ts), ts);
            goto done;
        }
        ncnt++;
    }
    if (ncnt < 2) {
        sm_report_error(r, "OFF line %zu: expected vertex and face counts", t.line);
        goto done;
    }
    /* Every vertex line holds at least "x y z\n" (6 bytes), every face line "3 a b c\n"
     * (8 bytes); the last line may lack its terminator. */
    rest = (size_t)(t.end - t.p);
    if ((uint64_t)cnt[0] > rest / 6 + 1 || (uint64_t)cnt[1] > rest / 8 + 1 ||
        (uint64_t)cnt[0] * 6 + (uint64_t)cnt[1] * 8 > (uint64_t)rest + 1) {
        sm_report_error(r,
                        "OFF line %zu: header claims %lld vertices and %lld faces, but only "
                        "%zu bytes follow",
                        t.line, (long long)cnt[0], (long long)cnt[1], rest);
        goto done;
    }
    nv = (size_t)cnt[0];
    nf = (size_t)cnt[1];
    if (lim && lim->max_vertices && nv > lim->max_vertices) {
        st = SM_ELIMIT;
        sm_report_error(r, "OFF line %zu: %zu vertices exceed the max_vertices limit of %zu",
                        t.line, nv, lim->max_vertices);
        goto done;
    }
    if (lim && lim->max_triangles && nf > lim->max_triangles) {
        st = SM_ELIMIT;
        sm_report_error(r, "OFF line %zu: %zu faces exceed the max_triangles limit of %zu",
                        t.line, nf, lim->max_triangles);
        goto done;
    }
    st = sm__mb_reserve(&b, nv, nf);
    if (st != SM_OK) {
        sm__mb_fail(&b, st, r, "OFF line %zu", t.line);
        goto done;
    }
    for (size_t i = 0; i < nv; i++) {
        double x[3];
        st = SM_EPARSE;
        if (!sm__off_line(&t, &ls, &le)) {
            sm_report_error(r, "OFF line %zu: input ends after %zu of %zu vertices", t.line, i,
                                nv);
            goto done;
        }
        p = ls;
        for (int k = 0; k < 3; k++) {
            if (!sm__tok(&p, le, &ts, &te)) {
                sm_report_error(r, "OFF line %zu: vertex has %d coordinates, needs 3", t.line,
                                k);
                goto done;
            }
            if (!sm__parse_double(&t, ts, te, &x[k])) {
                sm_report_error(r, "OFF line %zu: bad vertex coordinate '%.*s'", t.line,
                                (int)(te - ts > 40 ? 40 : te - ts), ts);
                goto done;
            }
        }
        st = sm__mb_vertex(&b, x[0], x[1], x[2]);
        if (st != SM_OK) {
            sm__mb_fail(&b, st, r, "OFF line %zu", t.line);
            goto done;
        }
    }
    for (size_t f = 0; f < nf; f++) {
        int64_t k, idx;
        uint32_t first = 0, prev = 0;
        st = SM_EPARSE;
        if (!sm__off_line(&t, &ls, &le)) {
            sm_report_error(r, "OFF line %zu: input ends after %zu of %zu faces", t.line, f,
                                nf);
            goto done;
        }
        p = ls;
        sm__tok(&p, le, &ts, &te);
        if (!sm__parse_int(ts, te, &k) || k < 3) {
            sm_report_error(r, "OFF line %zu: bad face vertex count '%.*s' (needs >= 3)",
                            t.line, (int)(te - ts > 40 ? 40 : te - ts), ts);
            goto done;
        }
        for (int64_t j = 0; j < k; j++) {
            uint32_t cur;
            if (!sm__tok(&p, le, &ts, &te)) {
                sm_report_error(r, "OFF line %zu: face declares %lld vertices but lists %lld",
                                t.line, (long long)k, (long long)j);
                goto done;
            }
            if (!sm__parse_int(ts, te, &idx)) {
                sm_report_error(r, "OFF line %zu: bad face index '%.*s'", t.line,
                                (int)(te - ts > 40 ? 40 : te - ts), ts);
                goto done;
            }
            cur = sm__clamp_index(idx);
            if (j == 0)
                first = cur;
            else if (j >= 2) {
                st = sm__mb_tri(&b, first, prev, cur);
                if (st != SM_OK) {
                    sm__mb_fail(&b, st, r, "OFF line %zu", t.line);
                    goto done;
                }
                st = SM_EPARSE;
            }
            prev = cur;
        }
    }
    st = sm__mb_finish(&b, out);
    if (st != SM_OK)
        sm_report_error(r, "OFF: out of memory");
done:
    sm__mb_free(&b);
    sm__text_free(&t);
    return st;
}
