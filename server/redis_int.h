/* shelld: internals shared by the Redis store's files (see backend.h for the store and the
 * key layout in redis_conn.c): the node and its worker slots, command arguments,
 * connections, and the Lua fragments more than one file's scripts use.
 *   redis_conn.c    URL, connections and their pool, node life cycle
 *   redis_queue.c   submit, the shared queue and its consumers, the heartbeat
 *   redis_jobs.c    job status, DELETE, the SSE history stream, POST ?wait=true
 *   redis_result.c  result bytes: chunked storage, downloads, expiry and eviction
 *   redis_run.c     one job on a worker: start, the runner's callbacks, the end */
#ifndef SM_REDIS_INT_H
#define SM_REDIS_INT_H
#include <hiredis/hiredis.h>
#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "backend.h"
#include "runner.h"


#define GROUP "workers"
#define CHUNK ((size_t)512 * 1024)
#define POOL_IDLE 8
#define CONNECT_MS 1000
#define COMMAND_MS 5000
#define BLOCK_MS 1000
#define HB_PERIOD 0.25
#define CANCEL_LOST SM_CANCEL_STORE   /* slot cancel reason: another node took the job over */
#define KEYLEN 400
#define MAXARGS 24

typedef struct slot {
    sm_redis *b;
    int index;
    pthread_t th;
    pthread_mutex_t mu;    /* busy, id, eid, attempt, deadline: read by the heartbeat */
    int busy;
    char id[SM_ID_LEN + 1];
    char eid[48];
    char attempt[24];
    double deadline;       /* monotonic */
    atomic_int cancel;
    atomic_int reason;     /* sm_cancel_reason or CANCEL_LOST */
} slot;

struct sm_redis {
    const sm_config *cfg;
    sm_metrics *m;
    char host[256];
    int port, db;
    char node[80];
    int threads;
    pthread_mutex_t pmu;   /* pool and up/down state */
    redisContext *idle[POOL_IDLE];
    int nidle;
    double down_until, backoff;
    int down;
    atomic_int draining, closing, stop;
    atomic_int running;
    slot *slots;
    int nslots, started;
    pthread_t hb;
    int hb_started;
};


/* ---- small helpers ---------------------------------------------------------------------- */


static inline void nap(double s)
{
    struct timespec ts;
    ts.tv_sec = (time_t)s;
    ts.tv_nsec = (long)((s - (double)ts.tv_sec) * 1e9);
    nanosleep(&ts, NULL);
}

static inline double usec(double s)
{
    return floor(s * 1e6 + 0.5) / 1e6;
}

static inline void key(const sm_redis *b, char *out, const char *kind, const char *id)
{
    snprintf(out, KEYLEN, "%s%s%s", b->cfg->queue_prefix, kind, id ? id : "");
}

typedef struct args {
    int n;
    const char *v[MAXARGS];
    size_t l[MAXARGS];
    char num[MAXARGS][40];
} args;

static inline void a_bin(args *a, const void *p, size_t n)
{
    a->v[a->n] = p;
    a->l[a->n] = n;
    a->n++;
}

static inline void a_str(args *a, const char *s)
{
    a_bin(a, s, strlen(s));
}

static inline void a_int(args *a, double v)
{
    snprintf(a->num[a->n], sizeof a->num[0], "%.0f", v);
    a_str(a, a->num[a->n]);
}

static inline void a_dbl(args *a, double v)
{
    snprintf(a->num[a->n], sizeof a->num[0], "%.6f", v);
    a_str(a, a->num[a->n]);
}

static inline int is_err(const redisReply *r)
{
    return !r || r->type == REDIS_REPLY_ERROR;
}

static inline long long r_int(const redisReply *r)
{
    if (!r)
        return 0;
    if (r->type == REDIS_REPLY_INTEGER)
        return r->integer;
    if (r->type == REDIS_REPLY_STRING)
        return strtoll(r->str, NULL, 10);
    return 0;
}

static inline void a_eval(args *a, const char *script, int nkeys)
{
    a->n = 0;
    a_str(a, "EVAL");
    a_str(a, script);
    a_int(a, nkeys);
}

/* ---- connections (redis_conn.c) ------------------------------------------------------------ */

/* A new connection (timeouts set, database selected), or NULL. */
redisContext *sm__redis_connect(sm_redis *b);
/* Records Redis as reachable (up = 1) or not; logs the change; sets the backoff. */
void sm__redis_note(sm_redis *b, int up);
/* A pooled connection for this thread alone; NULL when Redis is down (fails fast during
 * backoff). *fresh: it was just opened. */
redisContext *sm__redis_pool_get(sm_redis *b, int *fresh);
void sm__redis_pool_put(sm_redis *b, redisContext *c);
/* For a long-lived stream thread: a pooled connection is checked with PING first. */
redisContext *sm__redis_pool_live(sm_redis *b);
/* One command on a pooled connection (a dead pooled one is replaced once); NULL when Redis
 * is unreachable. */
redisReply *sm__redis_pcmd(sm_redis *b, args *a);
/* One command on a thread's own connection; drops the connection on an I/O error. */
redisReply *sm__redis_ccmd(redisContext **c, args *a);
void sm__redis_ensure_group(sm_redis *b, redisContext **c);

/* ---- threads (redis_queue.c) and jobs on them (redis_run.c) -------------------------------- */

void *sm__redis_worker_main(void *arg);
void *sm__redis_hb_main(void *arg);
/* Starts the stream entry eid (job id) on slot s and runs it to its end. */
void sm__redis_run_entry(slot *s, redisContext **c, const char *eid, const char *id);

/* ---- events and results (redis_jobs.c, redis_result.c) ------------------------------------- */

int sm__redis_is_final(const char *status);
redisReply *sm__redis_xread(redisContext **c, const char *kev, unsigned long long after, int ms);
redisReply *sm__redis_hget(redisContext **c, const char *k, const char *field);
/* Writes the entries of one XREAD reply as SSE frames (sink may be NULL: only counts);
 * *after is the last entry's number, *done set at a final event. 0, or -1. */
int sm__redis_write_entries(const redisReply *r, const sm_sink *sink, unsigned long long *after,
                            int *done);
/* An sm_rstream whose thread runs fn(ctx) with a stream_ctx for id (arg: the producer's
 * own, e.g. the download's sm_pview; not freed with the context). */
typedef struct stream_ctx {
    sm_redis *b;
    char id[SM_ID_LEN + 1];
    unsigned long long after;
    void *arg;
} stream_ctx;
sm_status sm__redis_stream_start(sm_redis *b, const char *id, unsigned long long after,
                                 void *arg, sm_rstream_produce_fn fn,
                                 const sm_rstream_hooks *hooks, sm_rstream **out);
/* Expiry and eviction of stored results (never keep); sweep: also forget consumers of
 * nodes gone for an hour. */
void sm__redis_tick(sm_redis *b, redisContext **c, const char *keep, int sweep);

/* Result bytes of one attempt, as chunks of CHUNK bytes (redis_result.c). */
typedef struct sm__redis_chunks {
    sm_redis *b;
    redisContext **c;
    const char *id, *attempt;
    unsigned char *buf;
    size_t n, total, k, cap;
    int over, failed;
    sm_sink sink;
} sm__redis_chunks;
/* Sets up cs (cap: --max-results-bytes) and its sink; SM_ENOMEM. */
sm_status sm__redis_chunks_open(sm__redis_chunks *cs, sm_redis *b, redisContext **c,
                                const char *id, const char *attempt);
/* Stores the last partial chunk; 0, or -1 (cs->failed). */
int sm__redis_chunks_flush(sm__redis_chunks *cs);
/* Frees the buffer; with drop, deletes the chunks stored so far. */
void sm__redis_chunks_close(sm__redis_chunks *cs, int drop);

/* ---- Lua fragments -------------------------------------------------------------------------- */

#define LUA_EV                                                                            \
    "local function ev(h, e, t, d) local n = redis.call('HINCRBY', h, 'nevents', 1) "     \
    "redis.call('XADD', e, '0-' .. n, 't', t, 'd', d) return n end\n"
#define LUA_FINAL                                                                         \
    "local function final(s) return s == 'succeeded' or s == 'failed' or s == 'canceled' "  \
    "end\n"

#define LUA_DROP                                                                          \
    "local function drop(p, id, results, rsize, rbytes)\n"                                \
    "  local h = p .. 'job:' .. id\n"                                                     \
    "  local n = tonumber(redis.call('HGET', h, 'result_chunks') or '0')\n"               \
    "  local a = redis.call('HGET', h, 'result_attempt') or ''\n"                         \
    "  for k = 0, n - 1 do redis.call('DEL', p .. 'res:' .. id .. ':' .. a .. ':' .. k) end\n" \
    "  redis.call('DEL', h, p .. 'ev:' .. id, p .. 'up:' .. id)\n"                        \
    "  local b = redis.call('HGET', rsize, id)\n"                                         \
    "  if b then redis.call('DECRBY', rbytes, b) end\n"                                   \
    "  redis.call('HDEL', rsize, id) redis.call('ZREM', results, id)\n"                   \
    "end\n"


#endif
