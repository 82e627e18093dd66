/* shelld: framing checks (see framing.h). */
#include "framing.h"
#include <stdio.h>
#include <string.h>
#include <strings.h>

int sm_framing_check(const sm_framing *f, int body_required, size_t max_body, size_t *length,
                     char *detail, size_t n)
{
    unsigned long long v = 0;
    const char *s;
    int overflow = 0;
    *length = 0;
    if (f->n_transfer_encoding > 1) {
        snprintf(detail, n, "several Transfer-Encoding headers");
        return 400;
    }
    if (f->n_transfer_encoding == 1) {
        const char *te = f->transfer_encoding[0];
        if (strcasecmp(te, "chunked") != 0) {
            snprintf(detail, n, "Transfer-Encoding '%.64s' is not supported (only chunked)", te);
            return 400;
        }
        if (f->n_content_length > 0) {
            snprintf(detail, n, "both Content-Length and Transfer-Encoding are present");
            return 400;
        }
    }
    if (f->n_content_length > 1) {
        snprintf(detail, n, "%zu Content-Length headers", f->n_content_length);
        return 400;
    }
    if (f->n_content_length == 0) {
        if (body_required) {
            snprintf(detail, n, "%s", f->n_transfer_encoding
                                          ? "chunked uploads are not accepted: send the body "
                                            "with a Content-Length"
                                          : "a Content-Length header is required");
            return 411;
        }
        return 0;
    }
    s = f->content_length[0];
    if (s[0] == '\0') {
        snprintf(detail, n, "empty Content-Length");
        return 400;
    }
    for (const char *c = s; *c; c++) {
        if (*c < '0' || *c > '9') {
            snprintf(detail, n, "Content-Length '%.32s' is not a decimal number", s);
            return 400;
        }
        if (v > (~0ULL - 9) / 10)
            overflow = 1;
        else
            v = v * 10 + (unsigned long long)(*c - '0');
    }
    if (overflow || v > (unsigned long long)max_body) {
        snprintf(detail, n, "Content-Length %.24s exceeds the limit of %zu bytes", s, max_body);
        return 413;
    }
    if (body_required && v == 0) {
        snprintf(detail, n, "the request body is empty");
        return 400;
    }
    *length = (size_t)v;
    return 0;
}
