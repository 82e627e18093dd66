/* shelld: what a worker thread does with one job: decode the untrusted Draco upload in a
 * sandboxed child, run the core pipeline with progress and cancellation, build the
 * diagnostics, and record the outcome in the store. */
#ifndef SM_WORKER_H
#define SM_WORKER_H
#include "config.h"
#include "../proto/read.h"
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
/* Limits applied to uploads (also used by the HTTP pre-filter). */
void sm_worker_limits(const sm_config *cfg, sm_read_limits *lim);

#endif
