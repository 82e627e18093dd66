/* shelld: request framing checks that libmicrohttpd 0.9.75 leaves to the application (NOTES.md):
 * several Content-Length headers or a list value, Content-Length together with
 * Transfer-Encoding, a Transfer-Encoding other than chunked -> 400; no Content-Length where
 * a body is required -> 411; a declared length above the limit -> 413. Decided from the
 * headers alone, before any body byte is read. */
#ifndef SM_FRAMING_H
#define SM_FRAMING_H
#include <stddef.h>

typedef struct sm_framing {
    const char *content_length[4];   /* values of every Content-Length header seen */
    size_t n_content_length;         /* how many were seen (may exceed 4) */
    const char *transfer_encoding[4];
    size_t n_transfer_encoding;
} sm_framing;

/* Returns 0 when acceptable (then *length is the declared body length, 0 if none), or the
 * HTTP status to answer (400, 411, 413) with a sentence in detail. body_required: the route
 * needs a body with a Content-Length (chunked uploads are refused with 411). */
int sm_framing_check(const sm_framing *f, int body_required, size_t max_body, size_t *length,
                     char *detail, size_t n);

#endif
