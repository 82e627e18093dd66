/* shelld: the in-process store's worker: takes a job from the bounded queue (jobq.h) and
 * runs it through the shared runner (runner.h) with the store of jobs.h recording progress,
 * cancellation and the outcome. */
#ifndef SM_WORKER_H
#define SM_WORKER_H
#include "config.h"
#include "jobs.h"

typedef struct sm_worker_ctx {
    sm_store *store;
    const sm_config *cfg;
    int threads;   /* OpenMP threads per job */
} sm_worker_ctx;

/* sm_jobq_fn: ud is an sm_worker_ctx, item an sm_job whose reference the queue owned. */
void sm_worker_run(void *ud, void *item, int worker);
/* Drop callback for sm_jobq_close(): the job is canceled (shutdown) and released. */
void sm_worker_drop(void *ud, void *item);

#endif
