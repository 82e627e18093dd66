/* shelld: the one life of a job, for both stores: decode the untrusted Draco upload in a
 * sandboxed child, run the core pipeline with progress and cancellation, build the
 * diagnostics, write the result bytes (the shell binary of proto/shellbin.h, when the store
 * keeps bytes) and publish the outcome.
 * The store (in-process: worker.c; Redis: redis_run.c) supplies the callbacks below; the
 * runner never touches a store's data itself. */
#ifndef SM_RUNNER_H
#define SM_RUNNER_H
#include <stdatomic.h>
#include <stddef.h>
#include "../core/pipeline.h"
#include "../proto/read.h"
#include "../proto/write.h"
#include "config.h"
#include "jobs.h"
#include "problem.h"

/* A store's own cancel reasons start here (e.g. the Redis store's "another node took the
 * job over"); the runner passes them to stopped() unchanged. */
#define SM_CANCEL_STORE 100

/* What the runner needs of one job; every pointer stays valid during sm_runner_run. */
typedef struct sm_run_job {
    const char *id;
    const unsigned char *upload;
    size_t upload_len;
    const sm_params *params;
    sm_tet_format format;
    atomic_int *cancel;          /* nonzero: the core stops with SM_ECANCELED */
    atomic_int *cancel_reason;   /* sm_cancel_reason (or >= SM_CANCEL_STORE) once cancel is set */
} sm_run_job;

/* The store's side. ud is the store's per-job context. Every callback but progress ends the
 * job (exactly one of fail, stopped or publish is called, or none when result_end says the
 * store gave the job up). */
typedef struct sm_run_ops {
    /* stage and fraction in [0, 1] within it; may be called often */
    void (*progress)(void *ud, const char *stage, double fraction);
    /* the upload is no longer needed (may be NULL) */
    void (*decoded)(void *ud);
    /* the job failed: kind (sm_problem_for_status for core statuses) and a precise detail */
    void (*fail)(void *ud, sm_problem kind, const char *detail);
    /* the job stopped on its cancel flag for why (not SM_CANCEL_TIMEOUT: that is a failure) */
    void (*stopped)(void *ud, int why);
    /* result bytes: a sink taking the shell binary (proto/shellbin.h: tets and surface,
     * every format and the preview can be made from it), or NULL when the store keeps the
     * result object (then result_end is not called). May be NULL itself. */
    const sm_sink *(*result_sink)(void *ud);
    /* after the write into result_sink: wst is the writer's status. Returns 0 to publish;
     * 1 to fail the job with *kind and detail (set by the store, e.g. over its byte cap);
     * 2 when the store gave the job up (logged by the store; nothing else is called). */
    int (*result_end)(void *ud, sm_status wst, sm_problem *kind, char *detail, size_t dn);
    /* success: takes res and diag (sm_malloc'ed compact JSON); seconds since the decode */
    void (*publish)(void *ud, sm_result *res, char *diag, double seconds);
} sm_run_ops;

/* Runs job to its end with threads OpenMP threads, under cfg's decode limits. */
void sm_runner_run(const sm_config *cfg, int threads, const sm_run_job *job,
                   const sm_run_ops *ops, void *ud);
/* Limits applied to uploads (also used by the HTTP pre-filter). */
void sm_runner_limits(const sm_config *cfg, sm_read_limits *lim);

#endif
