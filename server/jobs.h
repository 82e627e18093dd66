/* shelld: jobs and the store that holds them: id table, life cycle (queued -> running ->
 * succeeded | failed | canceled), the SSE history, finished results with a time-to-live and
 * a byte cap (oldest evicted first), and the waiters (suspended HTTP connections) to wake
 * when a job changes. One mutex guards it all; geometry never runs under it. */
#ifndef SM_JOBS_H
#define SM_JOBS_H
#include <pthread.h>
#include <stdatomic.h>
#include "../core/pipeline.h"
#include "../proto/write.h"
#include "evlog.h"
#include "metrics.h"
#include "problem.h"
#include "util.h"

typedef enum sm_job_state {
    SM_JOB_QUEUED, SM_JOB_RUNNING, SM_JOB_SUCCEEDED, SM_JOB_FAILED, SM_JOB_CANCELED
} sm_job_state;

typedef enum sm_cancel_reason {
    SM_CANCEL_NONE, SM_CANCEL_CLIENT, SM_CANCEL_TIMEOUT, SM_CANCEL_SHUTDOWN
} sm_cancel_reason;

/* Something sleeping on a job (a suspended SSE stream or POST ?wait=true). The owner sets
 * armed = 1 under the store lock right before it suspends; the store clears it and calls
 * wake(w) without the lock when the job changes, a heartbeat is due or the server closes. */
typedef struct sm_waiter sm_waiter;
struct sm_waiter {
    void (*wake)(sm_waiter *w);
    void *ud;
    struct sm_job *job;     /* job watched; NULL for "server events only" */
    int armed;
    int heartbeat;          /* 1: wants a heartbeat every interval (SSE) */
    int hb_due;             /* set by sm_store_tick when a heartbeat is due */
    double last_write;      /* monotonic time of the owner's last write */
    sm_waiter *prev, *next; /* store->waiters */
    sm_waiter *wnext;       /* wake batch */
};

typedef struct sm_job {
    char id[SM_ID_LEN + 1];
    /* immutable after sm_job_create() */
    sm_params params;
    sm_tet_format format;
    size_t input_bytes;
    /* owned by the worker once queued: the upload, freed after decoding */
    unsigned char *upload;
    size_t upload_len;
    /* lock-free */
    atomic_int cancel;         /* nonzero: the core stops with SM_ECANCELED */
    atomic_int cancel_reason;  /* sm_cancel_reason */
    /* guarded by the store mutex */
    int refs, listed;
    sm_job_state state;
    char stage[24];
    double fraction;           /* within stage */
    double overall;            /* whole job, never decreasing */
    double created_wall, created, started, finished;   /* wall clock; monotonic x3 */
    double deadline;
    int worker;
    sm_evlog events;
    char *diag_json;           /* compact diagnostics JSON once succeeded */
    char *error_json;          /* problem JSON once failed or canceled */
    sm_problem error_kind;
    sm_result *result;
    size_t result_bytes;
    double last_progress_t, last_progress_f;
    char last_progress_stage[24];
    struct sm_job *hnext, *prev, *next;
} sm_job;

#define SM_STORE_BUCKETS 1024
#define SM_STORE_MAX_FINISHED 10000

typedef struct sm_store {
    pthread_mutex_t mu;
    sm_job *bucket[SM_STORE_BUCKETS];
    sm_job *head, *tail;        /* listed jobs, oldest first */
    size_t count[5];            /* listed jobs by state */
    size_t result_bytes, max_result_bytes;
    double ttl, job_timeout;
    sm_waiter *waiters;
    int closing;
    sm_metrics *metrics;        /* may be NULL */
} sm_store;

sm_status sm_store_init(sm_store *s, size_t max_result_bytes, double ttl, double job_timeout,
                        sm_metrics *metrics);
/* Frees every listed job (callers have stopped the workers and HTTP first). */
void sm_store_destroy(sm_store *s);
void sm_store_lock(sm_store *s);
void sm_store_unlock(sm_store *s);

/* A new unlisted job with a random id owning upload (sm_malloc'ed, taken even on failure);
 * refs = 1 (the caller's). SM_EINTERNAL when no randomness is available. */
sm_status sm_job_create(const sm_params *p, sm_tet_format fmt, unsigned char *upload,
                        size_t n, sm_job **out);
/* Lists job (the table takes its own reference) as queued, with its "queued" event. */
void sm_store_insert(sm_store *s, sm_job *job);
/* Unlists job (e.g. its queue push failed, or DELETE of a finished job). */
void sm_store_remove(sm_store *s, sm_job *job);
/* Listed job by id with a new reference, or NULL. */
sm_job *sm_store_get(sm_store *s, const char *id);
void sm_job_ref(sm_store *s, sm_job *job);
void sm_job_unref(sm_store *s, sm_job *job);

/* Worker side. begin: queued -> running (returns 1), or 0 if the job is no longer queued or
 * already canceled (then it is finished as canceled here). */
int sm_job_begin(sm_store *s, sm_job *job, int worker);
/* Records stage/fraction; emits a "progress" event when the stage changes or the fraction
 * moved by >= 0.02. Called from the worker thread. */
void sm_job_progress(sm_store *s, sm_job *job, const char *stage, double fraction);
/* Terminal transitions; each appends its events and wakes the job's waiters.
 * succeed takes res and diag_json (sm_malloc'ed); it fails the job instead if the result
 * alone exceeds the byte cap. */
void sm_job_succeed(sm_store *s, sm_job *job, sm_result *res, char *diag_json);
void sm_job_fail(sm_store *s, sm_job *job, sm_problem kind, const char *detail);
void sm_job_canceled(sm_store *s, sm_job *job, sm_cancel_reason why);
/* Requests cancellation of a running job (flag only). */
void sm_job_request_cancel(sm_job *job, sm_cancel_reason why);

/* Status JSON of GET /jobs/{id} (malloc'ed, sm_free()); NULL on allocation failure.
 * Takes the lock itself. */
char *sm_job_json(sm_store *s, sm_job *job);
/* Job state, read under the lock. */
sm_job_state sm_job_state_get(sm_store *s, sm_job *job);
const char *sm_job_state_name(sm_job_state st);

/* Waiters: add/remove take the lock themselves. */
void sm_store_watch(sm_store *s, sm_waiter *w);
void sm_store_unwatch(sm_store *s, sm_waiter *w);
/* Periodic duties (call about once a second): cancel jobs past their deadline, expire jobs
 * past the TTL, mark heartbeats due every `heartbeat` seconds and wake those waiters. */
void sm_store_tick(sm_store *s, double now, double heartbeat);
/* Shutdown: sets closing and wakes every armed waiter (they end their streams). */
void sm_store_close(sm_store *s);
/* Counts by state and result bytes, for /metrics. */
void sm_store_stats(sm_store *s, size_t count[5], size_t *result_bytes);

#endif
