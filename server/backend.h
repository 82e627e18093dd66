/* shelld: the shared job store on Redis (--queue redis://host:port/db), the functions
 * store_redis.c adapts to the store interface of store.h (http.c and main.c use only that).
 * server/redis_*.c implement it (redis_int.h lists them). Jobs go onto a Redis stream read
 * by a consumer group; every node's workers take jobs from it, store status, progress
 * events and the finished shell (proto/shellbin.h) in Redis, so any node answers for any
 * job, in any format. A job held by a node that stopped heartbeating is claimed by another
 * node (XAUTOCLAIM) after --claim-timeout, at most --max-attempts starts.
 *
 * Every function here may be called from any thread; each Redis connection is used by one
 * thread at a time (a small pool for the HTTP threads, one connection per worker, per stream
 * and for the heartbeat thread). Redis unreachable gives SM_RB_DOWN (503 queue-unavailable),
 * never a crash; connections are retried with backoff. */
#ifndef SM_BACKEND_H
#define SM_BACKEND_H
#include <stddef.h>
#include "../core/pipeline.h"
#include "../proto/write.h"
#include "config.h"
#include "jobs.h"
#include "metrics.h"
#include "problem.h"
#include "pview.h"
#include "rstream.h"
#include "store.h"

typedef struct sm_redis sm_redis;

/* Outcomes of the calls below. */
typedef enum sm_rb_code {
    SM_RB_OK,
    SM_RB_NOTFOUND,   /* no such job (unknown, deleted, evicted, expired) */
    SM_RB_DOWN,       /* Redis unreachable or answered with an error */
    SM_RB_FULL,       /* the shared queue holds --queue waiting jobs */
    SM_RB_NOMEM
} sm_rb_code;

/* Parses redis://host[:port][/db] (port 6379, db 0 by default). 0, or -1 with err set. */
int sm_redis_parse_url(const char *url, char *host, size_t hostn, int *port, int *db,
                       char *err, size_t errn);

/* Starts cfg->workers worker threads (threads: OpenMP threads per job) and the heartbeat
 * thread. Redis need not be up yet (the threads retry). Sets *out = NULL first; SM_EINVAL
 * for a bad URL or prefix (err says why), SM_ENOMEM, SM_EINTERNAL (threads). */
sm_status sm_redis_create(const sm_config *cfg, sm_metrics *m, int threads, sm_redis **out,
                          char *err, size_t errn);

/* Stores the job (params, upload) and appends it to the queue. id gets the new job's id,
 * *position its 1-based place among the waiting jobs, *waiting (when FULL) how many wait. */
sm_rb_code sm_redis_submit(sm_redis *b, const sm_params *p, sm_tet_format fmt,
                           const unsigned char *upload, size_t n, char id[SM_ID_LEN + 1],
                           size_t *position, size_t *waiting);
/* GET /jobs/{id}: the status JSON (the in-process shape plus "node" and "attempts"),
 * malloc'ed (sm_free()). */
sm_rb_code sm_redis_job_json(sm_redis *b, const char *id, char **json);
/* State, format and error of a job (error_json: sm_free() it; pin stays NULL). */
sm_rb_code sm_redis_job_info(sm_redis *b, const char *id, sm_js_info *info);
/* DELETE /jobs/{id}: *http = 200 (queued job canceled), 202 (cancel of the running job
 * requested; its node stops it within a heartbeat), 204 (finished job deleted). */
sm_rb_code sm_redis_delete(sm_redis *b, const char *id, int *http);

/* Streams from Redis through an sm_rstream (see rstream.h; the writer thread has its own
 * Redis connection). events: the job's SSE frames after Last-Event-ID `after`, live until
 * the job ends, ": heartbeat" comments every heartbeat seconds. shell: result and preview,
 * the stored shell binary (proto/shellbin.h) read back and decoded, then written by
 * sm_pview_produce(v) (pview.h: the tets in v->format, or the cut view); v must stay valid
 * until finalize, and v->rep then says why a failed stream failed (a chunk gone, a corrupt
 * binary, the renderer). The caller checked the job exists (and succeeded). */
sm_status sm_redis_events_start(sm_redis *b, const char *id, unsigned long long after,
                                const sm_rstream_hooks *hooks, sm_rstream **out);
sm_status sm_redis_shell_start(sm_redis *b, const char *id, sm_pview *v,
                               const sm_rstream_hooks *hooks, sm_rstream **out);

/* POST ?wait=true: a thread that calls resume(arg) once the job is final, the node closes,
 * or Redis stayed unreachable for a few seconds, but not before sm_redis_wait_arm() (call
 * it once the connection is suspended). sm_redis_wait_end joins and frees it. */
typedef struct sm_redis_wait sm_redis_wait;
sm_status sm_redis_wait_start(sm_redis *b, const char *id, void (*resume)(void *arg),
                              void *arg, sm_redis_wait **out);
void sm_redis_wait_arm(sm_redis_wait *w);
void sm_redis_wait_end(sm_redis_wait *w);

/* /readyz and /metrics: PING; jobs waiting in the shared queue (not yet taken by a worker),
 * jobs this node's workers run. */
sm_rb_code sm_redis_ping(sm_redis *b);
sm_rb_code sm_redis_waiting(sm_redis *b, size_t *waiting);
size_t sm_redis_running(sm_redis *b);
/* /metrics: succeeded jobs whose results the shared store holds, and their bytes. */
sm_rb_code sm_redis_stored(sm_redis *b, size_t *succeeded, size_t *bytes);

/* Shutdown, in this order: drain (workers take no new job), wait_idle (running jobs may
 * finish), requeue_running (the rest go back to the queue for another node, at once),
 * close (streams and waits end), destroy (joins the threads). */
void sm_redis_drain(sm_redis *b);
int sm_redis_wait_idle(sm_redis *b, double seconds);
void sm_redis_requeue_running(sm_redis *b);
void sm_redis_close(sm_redis *b);
void sm_redis_destroy(sm_redis *b);

#endif
