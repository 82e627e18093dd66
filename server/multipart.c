/* shelld: multipart/form-data parser (see multipart.h). Scans for "\r\n--boundary" with
 * memmem, so it never depends on NUL bytes or text encodings inside the parts. */
#include "multipart.h"
#include <stdio.h>
#include <string.h>
#include <strings.h>

#define MAX_HEADER_BLOCK 8192

static const char *skip_ws(const char *s)
{
    while (*s == ' ' || *s == '\t')
        s++;
    return s;
}

/* Parses one "; name=value" parameter list entry starting at s (after the ';'). Returns the
 * position after it, or NULL on a syntax error. Unquoted values end at ';' or whitespace. */
static const char *param(const char *s, char *name, size_t nn, char *val, size_t vn, int *trunc)
{
    size_t k = 0;
    s = skip_ws(s);
    while (*s && *s != '=' && *s != ';' && *s != ' ' && *s != '\t') {
        if (k + 1 < nn)
            name[k++] = *s;
        s++;
    }
    name[k] = '\0';
    s = skip_ws(s);
    k = 0;
    val[0] = '\0';
    if (*s != '=')
        return k == 0 && name[0] == '\0' ? NULL : s;   /* a flag without value */
    s = skip_ws(s + 1);
    if (*s == '"') {
        s++;
        while (*s && *s != '"') {
            if (*s == '\\' && s[1])
                s++;
            if (k + 1 < vn)
                val[k++] = *s;
            else
                *trunc = 1;
            s++;
        }
        if (*s != '"')
            return NULL;
        s++;
    } else {
        while (*s && *s != ';' && *s != ' ' && *s != '\t') {
            if (k + 1 < vn)
                val[k++] = *s;
            else
                *trunc = 1;
            s++;
        }
    }
    val[k] = '\0';
    return skip_ws(s);
}

int sm_multipart_is_form(const char *ct)
{
    const char *t = "multipart/form-data";
    size_t n = strlen(t);
    if (!ct)
        return 0;
    ct = skip_ws(ct);
    return strncasecmp(ct, t, n) == 0 &&
           (ct[n] == '\0' || ct[n] == ';' || ct[n] == ' ' || ct[n] == '\t');
}

sm_status sm_multipart_boundary(const char *ct, char *out, sm_report *r)
{
    const char *s = ct ? strchr(ct, ';') : NULL;
    out[0] = '\0';
    while (s && *s == ';') {
        char name[32], val[SM_MP_MAX_BOUNDARY + 2];
        int trunc = 0;
        s = param(s + 1, name, sizeof name, val, sizeof val, &trunc);
        if (!s) {
            sm_report_error(r, "Content-Type: malformed parameter list");
            return SM_EPARSE;
        }
        if (strcasecmp(name, "boundary") == 0) {
            size_t len = strlen(val);
            if (trunc || len > SM_MP_MAX_BOUNDARY || len == 0) {
                sm_report_error(r, "Content-Type: boundary must be 1..70 characters");
                return SM_EPARSE;
            }
            memcpy(out, val, len + 1);
            return SM_OK;
        }
        if (*s && *s != ';') {
            sm_report_error(r, "Content-Type: malformed parameter list");
            return SM_EPARSE;
        }
    }
    sm_report_error(r, "Content-Type: multipart/form-data without a boundary parameter");
    return SM_EPARSE;
}

/* Copies one header line [s, e) into buf as a C string. */
static void line_copy(const unsigned char *s, const unsigned char *e, char *buf, size_t n)
{
    size_t k = (size_t)(e - s) < n - 1 ? (size_t)(e - s) : n - 1;
    memcpy(buf, s, k);
    buf[k] = '\0';
}

static sm_status parse_headers(const unsigned char *s, const unsigned char *e, sm_mp_part *p,
                               size_t base, sm_report *r)
{
    char line[MAX_HEADER_BLOCK + 1];
    int disposition = 0;
    while (s < e) {
        const unsigned char *eol = memmem(s, (size_t)(e - s), "\r\n", 2);
        char *colon, *v;
        if (!eol)
            eol = e;
        line_copy(s, eol, line, sizeof line);
        if (memchr(s, '\0', (size_t)(eol - s)) || !(colon = strchr(line, ':'))) {
            sm_report_error(r, "multipart: malformed part header at byte %zu", base);
            return SM_EPARSE;
        }
        *colon = '\0';
        v = (char *)skip_ws(colon + 1);
        for (char *t = v + strlen(v); t > v && (t[-1] == ' ' || t[-1] == '\t'); t--)
            t[-1] = '\0';
        if (strcasecmp(line, "Content-Disposition") == 0) {
            const char *q = v;
            size_t tl = strcspn(v, "; \t");
            if (tl != 9 || strncasecmp(v, "form-data", 9) != 0) {
                sm_report_error(r, "multipart: part at byte %zu is not form-data", base);
                return SM_EPARSE;
            }
            q = skip_ws(v + tl);
            while (*q == ';') {
                char name[32], val[256];
                int trunc = 0;
                q = param(q + 1, name, sizeof name, val, sizeof val, &trunc);
                if (!q) {
                    sm_report_error(r, "multipart: malformed Content-Disposition at byte %zu",
                                    base);
                    return SM_EPARSE;
                }
                if (strcasecmp(name, "name") == 0) {
                    if (trunc || strlen(val) >= sizeof p->name) {
                        sm_report_error(r, "multipart: part name too long at byte %zu", base);
                        return SM_EPARSE;
                    }
                    strcpy(p->name, val);
                } else if (strcasecmp(name, "filename") == 0) {
                    snprintf(p->filename, sizeof p->filename, "%s", val);
                }
            }
            disposition = 1;
        } else if (strcasecmp(line, "Content-Type") == 0) {
            snprintf(p->content_type, sizeof p->content_type, "%s", v);
        }
        s = eol + 2;
    }
    if (!disposition || p->name[0] == '\0') {
        sm_report_error(r, "multipart: part at byte %zu has no Content-Disposition name", base);
        return SM_EPARSE;
    }
    return SM_OK;
}

sm_status sm_multipart_parse(const void *body, size_t n, const char *boundary,
                             sm_mp_part *parts, size_t max, size_t *count, sm_report *r)
{
    const unsigned char *b = body, *end = b + n, *pos;
    char delim[SM_MP_MAX_BOUNDARY + 5];
    size_t dl;
    *count = 0;
    dl = (size_t)snprintf(delim, sizeof delim, "\r\n--%s", boundary);
    if (dl >= sizeof delim || strlen(boundary) == 0) {
        sm_report_error(r, "multipart: bad boundary");
        return SM_EPARSE;
    }
    /* The first delimiter may start the body (no preamble) or follow a preamble line. */
    if (n >= dl - 2 && memcmp(b, delim + 2, dl - 2) == 0) {
        pos = b + dl - 2;
    } else {
        const unsigned char *f = memmem(b, n, delim, dl);
        if (!f) {
            sm_report_error(r, "multipart: boundary '%s' not found in the body", boundary);
            return SM_EPARSE;
        }
        pos = f + dl;
    }
    for (;;) {
        const unsigned char *hdr, *hend, *data, *next;
        sm_mp_part *p;
        sm_status st;
        if (end - pos >= 2 && pos[0] == '-' && pos[1] == '-')
            return SM_OK;   /* close delimiter; the epilogue is ignored */
        while (pos < end && (*pos == ' ' || *pos == '\t'))
            pos++;
        if (end - pos < 2 || pos[0] != '\r' || pos[1] != '\n') {
            sm_report_error(r, "multipart: expected CRLF after the boundary at byte %zu",
                            (size_t)(pos - b));
            return SM_EPARSE;
        }
        hdr = pos + 2;
        if (end - hdr >= 2 && hdr[0] == '\r' && hdr[1] == '\n') {
            hend = hdr;
            data = hdr + 2;
        } else {
            size_t span = (size_t)(end - hdr) < MAX_HEADER_BLOCK + 4 ? (size_t)(end - hdr)
                                                                       : MAX_HEADER_BLOCK + 4;
            hend = memmem(hdr, span, "\r\n\r\n", 4);
            if (!hend) {
                if (span == MAX_HEADER_BLOCK + 4) {
                    sm_report_error(r, "multipart: part headers at byte %zu exceed %d bytes",
                                    (size_t)(hdr - b), MAX_HEADER_BLOCK);
                    return SM_ELIMIT;
                }
                sm_report_error(r, "multipart: unterminated part headers at byte %zu",
                                (size_t)(hdr - b));
                return SM_EPARSE;
            }
            data = hend + 4;
        }
        next = memmem(data, (size_t)(end - data), delim, dl);
        if (!next) {
            sm_report_error(r, "multipart: part at byte %zu has no closing boundary (body "
                               "truncated?)", (size_t)(hdr - b));
            return SM_EPARSE;
        }
        if (*count == max) {
            sm_report_error(r, "multipart: more than %zu parts", max);
            return SM_ELIMIT;
        }
        p = &parts[*count];
        memset(p, 0, sizeof *p);
        st = parse_headers(hdr, hend, p, (size_t)(hdr - b), r);
        if (st != SM_OK)
            return st;
        p->data = data;
        p->len = (size_t)(next - data);
        (*count)++;
        pos = next + dl;
    }
}
