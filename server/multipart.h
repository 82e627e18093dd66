/* shelld: multipart/form-data (RFC 7578, delimiters per RFC 2046) parsed from a body held in
 * memory. Parts point into the body (no copies); binary content is kept byte for byte. */
#ifndef SM_MULTIPART_H
#define SM_MULTIPART_H
#include <stddef.h>
#include "../core/report.h"
#include "../core/status.h"

#define SM_MP_MAX_BOUNDARY 70

typedef struct sm_mp_part {
    char name[64];            /* Content-Disposition name, "" if absent */
    char filename[256];       /* Content-Disposition filename, "" if absent */
    char content_type[128];   /* Content-Type of the part, "" if absent */
    const unsigned char *data;
    size_t len;
} sm_mp_part;

/* 1 if the media type of content_type is multipart/form-data (case-insensitive). */
int sm_multipart_is_form(const char *content_type);
/* Copies the boundary parameter of a multipart Content-Type into out[SM_MP_MAX_BOUNDARY + 1].
 * SM_EPARSE with the reason when it is missing, empty, too long or badly quoted. */
sm_status sm_multipart_boundary(const char *content_type, char *out, sm_report *r);
/* Splits body[0..n) into at most max parts (*count set). SM_EPARSE with the byte offset on a
 * missing delimiter, unterminated part, bad header or a name-less part; SM_ELIMIT when there
 * are more than max parts or a part's headers exceed 8 KiB. */
sm_status sm_multipart_parse(const void *body, size_t n, const char *boundary,
                             sm_mp_part *parts, size_t max, size_t *count, sm_report *r);

#endif
