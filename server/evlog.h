/* shelld: a job's Server-Sent Events history. Events are numbered 1, 2, ... in order and kept
 * as ready-to-send SSE frames ("id: N\nevent: TYPE\ndata: ...\n\n"), so a late client or one
 * resuming with Last-Event-ID gets exactly the frames it missed. Not thread-safe. */
#ifndef SM_EVLOG_H
#define SM_EVLOG_H
#include <stddef.h>
#include "../core/status.h"

typedef struct sm_evlog {
    size_t n, cap;
    char **frames;
    size_t *lens;
} sm_evlog;

void sm_evlog_init(sm_evlog *l);
void sm_evlog_free(sm_evlog *l);
/* Appends event number n + 1. type: [a-z_]+; data: any text (a line break starts a new
 * "data:" line). SM_EINVAL for a bad type, SM_ENOMEM. */
sm_status sm_evlog_append(sm_evlog *l, const char *type, const char *data);
/* Index of the first event after the one named by a Last-Event-ID value: 0 when absent or
 * not a number, clamped to n. */
size_t sm_evlog_resume_index(const char *last_event_id, size_t n);
/* Copies frame bytes starting at frame *index, byte *offset into buf (at most max bytes) and
 * advances the cursor; returns the bytes copied (0 when the cursor is at the end). */
size_t sm_evlog_read(const sm_evlog *l, size_t *index, size_t *offset, char *buf, size_t max);

#endif
