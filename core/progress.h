/* shellmesh: progress reporting and cooperative cancellation for long core operations.
 * A NULL sm_progress pointer means "no reporting, never canceled". The callback is only
 * ever called from the thread that called into the core (never from OpenMP workers). */
#ifndef SM_PROGRESS_H
#define SM_PROGRESS_H
#include <stdatomic.h>

typedef void (*sm_progress_fn)(void *ud, const char *stage, double fraction);

typedef struct sm_progress {
    sm_progress_fn fn;          /* may be NULL */
    void *ud;
    const atomic_int *cancel;   /* may be NULL; nonzero means stop with SM_ECANCELED */
} sm_progress;

static inline int sm_progress_canceled(const sm_progress *p)
{
    return p && p->cancel && atomic_load(p->cancel) != 0;
}

/* fraction in [0, 1] within the named stage. */
static inline void sm_progress_update(const sm_progress *p, const char *stage, double fraction)
{
    if (p && p->fn)
        p->fn(p->ud, stage, fraction);
}

#endif
