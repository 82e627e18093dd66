/* shelld: the job store as the HTTP side (http.c) and main() see it: where a job waits,
 * runs, keeps its state, its SSE history and its result. One interface, two implementations:
 *
 *   store_local.c  in-process (the default): jobs.h (states, SSE history, results in
 *                  memory), jobq.h (bounded queue, worker threads) and worker.h;
 *   store_redis.c  shared (--queue redis://host:port/db): backend.h and server/redis_*.c.
 *
 * sm_jobstore_create() picks one by cfg->queue_url; nothing else looks at which store runs.
 * Each change to a job's life (accepted, canceled, deleted, ...) is made and logged inside
 * the store, once. What a store cannot do it says with its answer: every call that can fail
 * returns SM_JS_NOTFOUND (no such job: the caller answers 404) or SM_JS_ERROR with the
 * problem to answer in an sm_js_error (queue full, store unreachable, shutting down, out of
 * memory). Both serve every format and the preview of a succeeded job, written from a shell
 * in memory by the same producer (pview.h): the in-process store's result, or the shell
 * binary (proto/shellbin.h) the Redis store keeps, decoded per download.
 *
 * Every function may be called from any thread (the HTTP pool threads, main). */
#ifndef SM_STORE_H
#define SM_STORE_H
#include <stddef.h>
#include <sys/types.h>
#include "../core/pipeline.h"
#include "../proto/png.h"
#include "../proto/write.h"
#include "config.h"
#include "jobs.h"
#include "metrics.h"
#include "problem.h"
#include "rstream.h"

typedef struct sm_jobstore sm_jobstore;

typedef enum sm_js_code {
    SM_JS_OK,
    SM_JS_NOTFOUND,   /* no such job (unknown, deleted, evicted, expired, not an id) */
    SM_JS_ERROR       /* the store refused or failed: the sm_js_error says what to answer */
} sm_js_code;

/* The answer to a request the store could not serve. */
typedef struct sm_js_error {
    sm_problem kind;
    char detail[512];
} sm_js_error;

/* What the HTTP side needs to know about a job to pick its answer, and the job itself for
 * the streams: the in-process store pins it (a reference), so a job evicted meanwhile is
 * still sent whole. sm_jobstore_info_free() releases both. */
typedef struct sm_js_info {
    char id[SM_ID_LEN + 1];
    sm_job_state state;
    sm_tet_format format;    /* the job's own format (its default download) */
    sm_problem error_kind;   /* failed or canceled */
    char *error_json;        /* failed or canceled: the stored problem (sm_free()), else NULL */
    void *pin;               /* the store's hold on the job, or NULL */
} sm_js_info;

/* POST /shell, once the upload passed the checks. */
typedef struct sm_js_submit {
    const sm_params *params;
    sm_tet_format format;
    unsigned char *upload;   /* tagged (proto/upload.h), sm_malloc'ed: the store takes it */
    size_t len;              /* bytes, tag included */
    int wait;                /* the client waits (?wait=true): for the log line only */
} sm_js_submit;

/* A byte stream for one response (SSE frames, result bytes, a preview PNG) with the reader
 * contract of sm_rstream_read: > 0 bytes copied; 0 when nothing is ready, after calling
 * suspend(arg) under the stream's lock (hooks->wake follows); -1 at the end; -2 when the
 * writer failed. release: the reader is gone; st must not be used afterwards. */
typedef struct sm_js_stream sm_js_stream;
struct sm_js_stream {
    ssize_t (*read)(sm_js_stream *st, char *buf, size_t max, void (*suspend)(void *arg),
                    void *arg);
    void (*release)(sm_js_stream *st);
};

typedef struct sm_js_hooks {
    /* the reader was told to wait and data or the end arrived (any thread, no locks held) */
    void (*wake)(void *ud);
    /* both sides are done: sent bytes were handed to the reader, st is the writer's status
     * and why its failure detail ("" when none). Called once, after the store let go of the
     * job, from whichever side ended last. */
    void (*finalize)(void *ud, size_t sent, sm_status st, const char *why);
    void *ud;
} sm_js_hooks;

/* POST ?wait=true: resume(arg) is called once, when the job is final or the store gives up
 * on it (closing, unreachable), never before sm_jobstore_wait_arm(). Implementations embed
 * this as their first member. */
typedef struct sm_js_wait {
    sm_jobstore *store;
} sm_js_wait;

/* The implementation's side: http.c and main.c use the functions further down. */
typedef struct sm_jobstore_ops {
    sm_js_code (*admit)(sm_jobstore *s, sm_js_error *e);
    sm_js_code (*submit)(sm_jobstore *s, const sm_js_submit *sub, char id[SM_ID_LEN + 1],
                         sm_js_error *e);
    sm_js_code (*job_json)(sm_jobstore *s, const char *id, char **json, sm_js_error *e);
    sm_js_code (*job_info)(sm_jobstore *s, const char *id, sm_js_info *info, sm_js_error *e);
    void (*info_free)(sm_jobstore *s, sm_js_info *info);
    sm_js_code (*remove)(sm_jobstore *s, const char *id, int *http, sm_js_error *e);
    sm_js_code (*events)(sm_jobstore *s, const sm_js_info *info, const char *last_event_id,
                         const sm_js_hooks *hooks, sm_js_stream **out, sm_js_error *e);
    sm_js_code (*result)(sm_jobstore *s, const sm_js_info *info, sm_tet_format f,
                         const sm_js_hooks *hooks, sm_js_stream **out, sm_js_error *e);
    sm_js_code (*preview)(sm_jobstore *s, const sm_js_info *info, const sm_preview_opts *o,
                          const sm_js_hooks *hooks, sm_js_stream **out, sm_js_error *e);
    sm_js_code (*wait_start)(sm_jobstore *s, const char *id, void (*resume)(void *arg),
                             void *arg, sm_js_wait **out, sm_js_error *e);
    void (*wait_arm)(sm_js_wait *w);
    sm_js_code (*wait_end)(sm_js_wait *w, sm_js_info *info, sm_js_error *e);
    sm_js_code (*ready)(sm_jobstore *s, char *json, size_t n, sm_js_error *e);
    void (*gauges)(sm_jobstore *s, sm_metrics_gauges *g);
    void (*tick)(sm_jobstore *s, double now);
    void (*drain)(sm_jobstore *s);
    int (*wait_idle)(sm_jobstore *s, double seconds);
    void (*stop_running)(sm_jobstore *s);
    void (*close)(sm_jobstore *s);
    void (*destroy)(sm_jobstore *s);
} sm_jobstore_ops;

/* Implementations embed this as their first member. */
struct sm_jobstore {
    const sm_jobstore_ops *ops;
};

/* ---- life cycle (main.c) ------------------------------------------------------------------ */

/* The Redis store when cfg->queue_url is set, else the in-process one; cfg->workers worker
 * threads running jobs with threads OpenMP threads each. cfg and m must outlive the store.
 * Sets *out = NULL first; SM_EINVAL for a bad setting (err says why; exit status 2),
 * SM_ENOMEM, SM_EINTERNAL (threads, randomness). */
sm_status sm_jobstore_create(const sm_config *cfg, sm_metrics *m, int threads,
                             sm_jobstore **out, char *err, size_t errn);
/* About once a second: deadlines, expiry, SSE heartbeats (the in-process store's duties). */
void sm_jobstore_tick(sm_jobstore *s, double now);
/* Shutdown, in this order: drain (no new job starts; the in-process store cancels its
 * queued jobs, the Redis store leaves them in the shared queue), wait_idle (1 once no job
 * runs, waiting at most seconds), stop_running (the drain deadline passed: running jobs are
 * canceled, or handed back to the shared queue; logged), close (streams and waits end;
 * may be repeated), destroy (joins the threads, frees; NULL is a no-op). */
void sm_jobstore_drain(sm_jobstore *s);
int sm_jobstore_wait_idle(sm_jobstore *s, double seconds);
void sm_jobstore_stop_running(sm_jobstore *s);
void sm_jobstore_close(sm_jobstore *s);
void sm_jobstore_destroy(sm_jobstore *s);

/* ---- jobs (http.c) ------------------------------------------------------------------------ */

/* POST /shell before its body is read: OK when a job could be queued now, else the refusal
 * (queue full, store unreachable). */
sm_js_code sm_jobstore_admit(sm_jobstore *s, sm_js_error *e);
/* Stores and queues a job (logged as accepted); id gets its id. The upload is the store's
 * whatever the outcome. ERROR: queue full, shutting down, unreachable, out of memory. */
sm_js_code sm_jobstore_submit(sm_jobstore *s, const sm_js_submit *sub, char id[SM_ID_LEN + 1],
                              sm_js_error *e);
/* GET /jobs/{id}: the status JSON, malloc'ed (sm_free()). */
sm_js_code sm_jobstore_job_json(sm_jobstore *s, const char *id, char **json, sm_js_error *e);
/* State, format and error of a job; sm_jobstore_info_free() afterwards (also after a
 * failure; NULL info is a no-op). */
sm_js_code sm_jobstore_job_info(sm_jobstore *s, const char *id, sm_js_info *info,
                                sm_js_error *e);
void sm_jobstore_info_free(sm_jobstore *s, sm_js_info *info);
/* DELETE /jobs/{id} (logged, counted): *http = 200 (a queued job canceled), 202 (cancel of a
 * running job requested), 204 (a finished job deleted). */
sm_js_code sm_jobstore_remove(sm_jobstore *s, const char *id, int *http, sm_js_error *e);

/* Streams of the job info describes (from sm_jobstore_job_info or _wait_end, still held).
 * *out is set only with OK; hooks->finalize is then called once, after release.
 * events: the job's SSE frames after the one named by last_event_id (a Last-Event-ID header
 * value, or NULL: from the first), live until the job ends or the store closes, with
 * ": heartbeat" comments every --heartbeat seconds while nothing else is sent.
 * result: the mesh of a succeeded job in format f (any format).
 * preview: the cut view PNG of a succeeded job, rendered at most --workers at once (per
 * node). */
sm_js_code sm_jobstore_events(sm_jobstore *s, const sm_js_info *info,
                              const char *last_event_id, const sm_js_hooks *hooks,
                              sm_js_stream **out, sm_js_error *e);
sm_js_code sm_jobstore_result(sm_jobstore *s, const sm_js_info *info, sm_tet_format f,
                              const sm_js_hooks *hooks, sm_js_stream **out, sm_js_error *e);
sm_js_code sm_jobstore_preview(sm_jobstore *s, const sm_js_info *info,
                               const sm_preview_opts *o, const sm_js_hooks *hooks,
                               sm_js_stream **out, sm_js_error *e);

/* POST ?wait=true: start watching job id (see sm_js_wait), arm once the connection is
 * suspended, end (always: once resumed, or when the request goes away; NULL w is a no-op).
 * end with info (NULL: only end) gives what sm_jobstore_job_info would, for the job the
 * wait held (free it likewise); with OK and a job still not final, e holds the answer (the
 * server shut down, the store became unreachable). */
sm_js_code sm_jobstore_wait_start(sm_jobstore *s, const char *id, void (*resume)(void *arg),
                                  void *arg, sm_js_wait **out, sm_js_error *e);
void sm_jobstore_wait_arm(sm_js_wait *w);
sm_js_code sm_jobstore_wait_end(sm_js_wait *w, sm_js_info *info, sm_js_error *e);

/* GET /readyz: the body of a 200 answer (NUL-terminated in json[n]), or why not ready. */
sm_js_code sm_jobstore_ready(sm_jobstore *s, char *json, size_t n, sm_js_error *e);
/* GET /metrics: jobs by state, result bytes, queue depth, busy workers. */
void sm_jobstore_gauges(sm_jobstore *s, sm_metrics_gauges *g);

/* ---- for the implementations -------------------------------------------------------------- */

sm_status sm__jobstore_local_create(const sm_config *cfg, sm_metrics *m, int threads,
                                    sm_jobstore **out, char *err, size_t errn);
sm_status sm__jobstore_redis_create(const sm_config *cfg, sm_metrics *m, int threads,
                                    sm_jobstore **out, char *err, size_t errn);
/* Sets e (printf-style detail) and returns SM_JS_ERROR. */
sm_js_code sm__js_fail(sm_js_error *e, sm_problem kind, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

/* An sm_js_stream over an sm_rstream: new allocates it (NULL: out of memory) and fills rh,
 * the hooks to start the sm_rstream with into w->rs; at the stream's end done(ctx) runs
 * (it may free ctx and release the job), then the caller's finalize with why(ctx) (either
 * may be NULL). free undoes new when the rstream did not start. */
typedef struct sm__js_rs sm__js_rs;
struct sm__js_rs {
    sm_js_stream base;
    sm_rstream *rs;
    sm_js_hooks hooks;
    const char *(*why)(void *ctx);
    void (*done)(void *ctx);
    void *ctx;
};
sm__js_rs *sm__js_rs_new(const sm_js_hooks *hooks, const char *(*why)(void *ctx),
                         void (*done)(void *ctx), void *ctx, sm_rstream_hooks *rh);
void sm__js_rs_free(sm__js_rs *w);

#endif
