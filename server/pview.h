/* shelld: the pieces of GET /jobs/{id}/preview.png: its query (cut, size in the server's
 * range), and the stream producer both stores serve a finished shell in memory with: the
 * tets in one format (proto/write.h), or the cut view (proto/png.h) rendered into a PNG in
 * memory, the picture freed, then the PNG written, so a slow client holds only the PNG. */
#ifndef SM_PVIEW_H
#define SM_PVIEW_H
#include <semaphore.h>
#include "../proto/png.h"

#define SM_PVIEW_MIN_SIZE 64     /* the renderer's own minimum */
#define SM_PVIEW_MAX_SIZE 2048   /* a picture is at most 3 * 2048^2 bytes (12 MiB) */

/* One download of a shell: format SM_TET_UNKNOWN (0) renders the cut view with opts from
 * surface and tets (either may be NULL, not both); another format writes tets in it.
 * surface and tets must stay valid until the producer returns; slots, when set, bounds how
 * many previews render at once (a format takes no slot). */
typedef struct sm_pview {
    const sm_mesh *surface;
    const sm_tetmesh *tets;
    sm_tet_format format;
    sm_preview_opts opts;
    sem_t *slots;
    size_t png_bytes;   /* set once rendered */
    sm_report rep;      /* why rendering failed (sm_report_init by the caller) */
} sm_pview;

/* Applies one query parameter: cut (x|y|z|xyz[:fraction in [0, 1]]) or size (an integer in
 * SM_PVIEW_MIN_SIZE..SM_PVIEW_MAX_SIZE). SM_EINVAL for another name or a bad value, with a
 * message in r naming the parameter and its allowed values. */
sm_status sm_pview_query(sm_preview_opts *o, const char *key, const char *value, sm_report *r);

/* sm_rstream producer: ctx is an sm_pview. Returns the renderer's or the writer's status
 * (details in v->rep), SM_ENOMEM, or SM_EIO when the sink fails. */
sm_status sm_pview_produce(void *ctx, const sm_sink *sink);

#endif
