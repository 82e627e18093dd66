/* shelld: a bounded FIFO of opaque items feeding a pool of worker threads; one mutex and one
 * condition variable. With 0 workers push runs the item inline (deterministic tests). */
#ifndef SM_JOBQ_H
#define SM_JOBQ_H
#include <stddef.h>
#include "../core/status.h"

/* Runs one item on worker number `worker` (0-based), without the queue's lock held. */
typedef void (*sm_jobq_fn)(void *ud, void *item, int worker);
typedef struct sm_jobq sm_jobq;

/* Starts `workers` threads (0: inline mode). capacity >= 1 is the queued-item bound.
 * Sets *out = NULL first; SM_ENOMEM / SM_EINTERNAL (thread creation) on failure. */
sm_status sm_jobq_create(int workers, size_t capacity, sm_jobq_fn fn, void *ud, sm_jobq **out);
/* Appends item. SM_OK (position: 1-based place in the queue, may be NULL), SM_ELIMIT when
 * the queue is full, SM_ECANCELED after sm_jobq_close(). Inline mode runs it before return. */
sm_status sm_jobq_push(sm_jobq *q, void *item, size_t *position);
/* Removes item if it is still waiting; returns 1 if it was removed, 0 otherwise. */
int sm_jobq_remove(sm_jobq *q, void *item);
void sm_jobq_stats(sm_jobq *q, size_t *queued, size_t *running);
/* Stops accepting and hands every waiting item to drop(ud, item) (in this thread, lock not
 * held). Running items continue. drop may be NULL. */
void sm_jobq_close(sm_jobq *q, void (*drop)(void *ud, void *item), void *ud);
/* Waits until no item runs or `seconds` pass; returns 1 when idle. */
int sm_jobq_wait_idle(sm_jobq *q, double seconds);
/* Closes (dropping nothing), waits for the workers to finish their items, joins and frees.
 * NULL is a no-op. */
void sm_jobq_destroy(sm_jobq *q);

#endif
