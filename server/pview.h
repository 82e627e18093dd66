/* shelld: the pieces of GET /jobs/{id}/preview.png: its query (cut, size in the server's
 * range) and the stream producer that renders a job's result (proto/png.h) into a PNG in
 * memory, frees the picture, then writes the PNG, so a slow client holds only the PNG. */
#ifndef SM_PVIEW_H
#define SM_PVIEW_H
#include <semaphore.h>
#include "../proto/png.h"

#define SM_PVIEW_MIN_SIZE 64     /* the renderer's own minimum */
#define SM_PVIEW_MAX_SIZE 2048   /* a picture is at most 3 * 2048^2 bytes (12 MiB) */

/* One preview to render. surface and tets (either may be NULL, not both) must stay valid
 * until the producer returns; slots, when set, bounds how many previews render at once. */
typedef struct sm_pview {
    const sm_mesh *surface;
    const sm_tetmesh *tets;
    sm_preview_opts opts;
    sem_t *slots;
    size_t png_bytes;   /* set once rendered */
    sm_report rep;      /* why rendering failed (sm_report_init by the caller) */
} sm_pview;

/* Applies one query parameter: cut (x|y|z|xyz[:fraction in [0, 1]]) or size (an integer in
 * SM_PVIEW_MIN_SIZE..SM_PVIEW_MAX_SIZE). SM_EINVAL for another name or a bad value, with a
 * message in r naming the parameter and its allowed values. */
sm_status sm_pview_query(sm_preview_opts *o, const char *key, const char *value, sm_report *r);

/* sm_rstream producer: ctx is an sm_pview. Returns the renderer's status (details in
 * v->rep), SM_ENOMEM, or SM_EIO when the sink fails. */
sm_status sm_pview_produce(void *ctx, const sm_sink *sink);

#endif
