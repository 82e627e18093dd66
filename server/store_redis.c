/* shelld: the shared job queue and result store on Redis (see backend.h).
 *
 * Keys (P = --queue-prefix, default "shellmesh:"):
 *   P queue               stream of {id}; consumer group "workers", one consumer per node
 *   P job:ID              hash: status params format input_bytes created started finished
 *                         stage fraction overall cancel attempts node worker heartbeat
 *                         nevents diag error error_kind result_bytes result_chunks
 *                         result_attempt
 *   P ev:ID               stream of SSE events, entry id 0-N for event N (type t, data d)
 *   P up:ID               the Draco upload, deleted when the job ends
 *   P res:ID:A:K          chunk K of the mesh written by attempt A (CHUNK bytes each)
 *   P results, rsize, rbytes   succeeded jobs by finish time, their bytes, the total
 *
 * Every state change is one Lua script, so a change and its SSE event are atomic and two
 * nodes never both move a job. `attempts` is the fencing token: a worker changes a job only
 * while the job's attempts equals the attempt it started, so a node that was presumed dead
 * and comes back cannot overwrite the work of the node that took its job over. Entries are
 * acknowledged (XACK + XDEL) by the script that stores the job's end, so a node dying at
 * any point leaves the entry pending, to be claimed by XAUTOCLAIM after --claim-timeout.
 * While a job runs, the node's heartbeat thread re-claims its entry every HB_PERIOD
 * (XCLAIM JUSTID resets the idle time) and polls the job's cancel flag.
 *
 * The keys of one job are named inside the scripts, so this needs one Redis server (or a
 * primary with replicas), not Redis Cluster. */
#include "backend.h"
#include <cJSON.h>
#include <errno.h>
#include <hiredis/hiredis.h>
#include <math.h>
#include <pthread.h>
#include <semaphore.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>
#include "../core/alloc.h"
#include "../proto/diag_json.h"
#include "../proto/draco.h"
#include "../proto/upload.h"
#include "../proto/params.h"
#include "log.h"
#include "worker.h"

#define GROUP "workers"
#define CHUNK ((size_t)512 * 1024)
#define POOL_IDLE 8
#define CONNECT_MS 1000
#define COMMAND_MS 5000
#define BLOCK_MS 1000
#define HB_PERIOD 0.25
#define CANCEL_LOST 100     /* slot cancel reason: another node took the job over */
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

/* ---- small helpers ------------------------------------------------------------------------ */

static void nap(double s)
{
    struct timespec ts;
    ts.tv_sec = (time_t)s;
    ts.tv_nsec = (long)((s - (double)ts.tv_sec) * 1e9);
    nanosleep(&ts, NULL);
}

static double usec(double s)
{
    return floor(s * 1e6 + 0.5) / 1e6;
}

static void key(const sm_redis *b, char *out, const char *kind, const char *id)
{
    snprintf(out, KEYLEN, "%s%s%s", b->cfg->queue_prefix, kind, id ? id : "");
}

typedef struct args {
    int n;
    const char *v[MAXARGS];
    size_t l[MAXARGS];
    char num[MAXARGS][40];
} args;

static void a_bin(args *a, const void *p, size_t n)
{
    a->v[a->n] = p;
    a->l[a->n] = n;
    a->n++;
}

static void a_str(args *a, const char *s)
{
    a_bin(a, s, strlen(s));
}

static void a_int(args *a, double v)
{
    snprintf(a->num[a->n], sizeof a->num[0], "%.0f", v);
    a_str(a, a->num[a->n]);
}

static void a_dbl(args *a, double v)
{
    snprintf(a->num[a->n], sizeof a->num[0], "%.6f", v);
    a_str(a, a->num[a->n]);
}

static int is_err(const redisReply *r)
{
    return !r || r->type == REDIS_REPLY_ERROR;
}

static long long r_int(const redisReply *r)
{
    if (!r)
        return 0;
    if (r->type == REDIS_REPLY_INTEGER)
        return r->integer;
    if (r->type == REDIS_REPLY_STRING)
        return strtoll(r->str, NULL, 10);
    return 0;
}

/* ---- connections ---------------------------------------------------------------------------- */

static redisContext *rconnect(sm_redis *b)
{
    struct timeval ct = {CONNECT_MS / 1000, (CONNECT_MS % 1000) * 1000};
    struct timeval t = {COMMAND_MS / 1000, (COMMAND_MS % 1000) * 1000};
    redisContext *c = redisConnectWithTimeout(b->host, b->port, ct);
    if (!c)
        return NULL;
    if (c->err || redisSetTimeout(c, t) != REDIS_OK) {
        redisFree(c);
        return NULL;
    }
    redisEnableKeepAlive(c);
    if (b->db != 0) {
        redisReply *r = redisCommand(c, "SELECT %d", b->db);
        int ok = !is_err(r);
        if (r)
            freeReplyObject(r);
        if (!ok) {
            redisFree(c);
            return NULL;
        }
    }
    return c;
}

static void note_state(sm_redis *b, int up)
{
    int changed;
    pthread_mutex_lock(&b->pmu);
    changed = b->down == up;
    b->down = !up;
    if (up) {
        b->backoff = 0;
        b->down_until = 0;
    } else {
        b->backoff = b->backoff > 0 ? (b->backoff * 2 > 4 ? 4 : b->backoff * 2) : 0.25;
        b->down_until = sm_util_mono() + b->backoff;
    }
    pthread_mutex_unlock(&b->pmu);
    if (changed && up)
        SM_LOGI(NULL, "redis %s:%d reachable again", b->host, b->port);
    else if (changed)
        SM_LOGW(NULL, "redis %s:%d unreachable; retrying with backoff", b->host, b->port);
}

/* A connection for this thread alone; NULL when Redis is down (fails fast during backoff). */
static redisContext *pool_get(sm_redis *b, int *fresh)
{
    redisContext *c = NULL;
    int wait;
    pthread_mutex_lock(&b->pmu);
    if (b->nidle > 0)
        c = b->idle[--b->nidle];
    wait = !c && sm_util_mono() < b->down_until;
    pthread_mutex_unlock(&b->pmu);
    *fresh = 0;
    if (c || wait)
        return c;
    c = rconnect(b);
    note_state(b, c != NULL);
    *fresh = 1;
    return c;
}

static void pool_put(sm_redis *b, redisContext *c)
{
    if (!c)
        return;
    if (c->err) {
        redisFree(c);
        return;
    }
    pthread_mutex_lock(&b->pmu);
    if (b->nidle < POOL_IDLE) {
        b->idle[b->nidle++] = c;
        c = NULL;
    }
    pthread_mutex_unlock(&b->pmu);
    if (c)
        redisFree(c);
}

/* A connection for a stream thread: a pooled one is checked with PING first. */
static redisContext *pool_get_live(sm_redis *b)
{
    int fresh;
    redisContext *c = pool_get(b, &fresh);
    redisReply *r;
    if (!c || fresh)
        return c;
    r = redisCommand(c, "PING");
    if (r && r->type != REDIS_REPLY_ERROR) {
        freeReplyObject(r);
        return c;
    }
    if (r)
        freeReplyObject(r);
    redisFree(c);
    c = rconnect(b);
    note_state(b, c != NULL);
    return c;
}

/* One command on a pooled connection; a pooled connection that turns out dead (Redis
 * restarted) is replaced once. NULL when Redis is unreachable. */
static redisReply *pcmd(sm_redis *b, args *a)
{
    for (int tries = 0; tries < 2; tries++) {
        int fresh;
        redisContext *c = pool_get(b, &fresh);
        redisReply *r;
        if (!c)
            return NULL;
        r = redisCommandArgv(c, a->n, a->v, a->l);
        pool_put(b, c);
        if (r) {
            if (r->type == REDIS_REPLY_ERROR)
                SM_LOGW(NULL, "redis: %s", r->str);
            return r;
        }
        if (fresh) {
            note_state(b, 0);
            return NULL;
        }
    }
    return NULL;
}

/* One command on a thread's own connection; drops the connection on an I/O error. */
static redisReply *ccmd(redisContext **c, args *a)
{
    redisReply *r;
    if (!*c)
        return NULL;
    r = redisCommandArgv(*c, a->n, a->v, a->l);
    if (!r) {
        redisFree(*c);
        *c = NULL;
    } else if (r->type == REDIS_REPLY_ERROR) {
        SM_LOGW(NULL, "redis: %s", r->str);
    }
    return r;
}

static void ensure_group(sm_redis *b, redisContext **c)
{
    char q[KEYLEN];
    args a = {0};
    redisReply *r;
    key(b, q, "queue", NULL);
    a_str(&a, "XGROUP");
    a_str(&a, "CREATE");
    a_str(&a, q);
    a_str(&a, GROUP);
    a_str(&a, "0");
    a_str(&a, "MKSTREAM");
    r = redisCommandArgv(*c, a.n, a.v, a.l);   /* BUSYGROUP when it exists: fine */
    if (!r) {
        redisFree(*c);
        *c = NULL;
        return;
    }
    freeReplyObject(r);
}

/* ---- scripts -------------------------------------------------------------------------------- */

#define LUA_EV                                                                            \
    "local function ev(h, e, t, d) local n = redis.call('HINCRBY', h, 'nevents', 1) "     \
    "redis.call('XADD', e, '0-' .. n, 't', t, 'd', d) return n end\n"
#define LUA_FINAL                                                                         \
    "local function final(s) return s == 'succeeded' or s == 'failed' or s == 'canceled' "  \
    "end\n"

/* KEYS job ev up queue; ARGV group maxwait id params format input_bytes now upload upttl
 * queued-data */
static const char lua_submit[] = LUA_EV
    "redis.pcall('XGROUP', 'CREATE', KEYS[4], ARGV[1], '0', 'MKSTREAM')\n"
    "local waiting = redis.call('XLEN', KEYS[4]) - redis.call('XPENDING', KEYS[4], ARGV[1])[1]\n"
    "if waiting >= tonumber(ARGV[2]) then return {0, waiting} end\n"
    "redis.call('HSET', KEYS[1], 'status', 'queued', 'params', ARGV[4], 'format', ARGV[5],\n"
    "  'input_bytes', ARGV[6], 'created', ARGV[7], 'attempts', 0, 'cancel', 0, 'nevents', 0,\n"
    "  'stage', '', 'fraction', 0, 'overall', 0)\n"
    "redis.call('SET', KEYS[3], ARGV[8], 'EX', ARGV[9])\n"
    "ev(KEYS[1], KEYS[2], 'queued', ARGV[10])\n"
    "redis.call('XADD', KEYS[4], '*', 'id', ARGV[3])\n"
    "return {1, waiting + 1}\n";

/* KEYS job ev queue; ARGV group eid node worker now max_attempts.
 * {0}: not startable (acknowledged), {1, attempt}: started, {2, attempts, node}: attempts
 * used up, {3}: cancel requested before the start. */
static const char lua_begin[] = LUA_EV
    "local st = redis.call('HGET', KEYS[1], 'status')\n"
    "if st ~= 'queued' and st ~= 'running' then\n"
    "  redis.call('XACK', KEYS[3], ARGV[1], ARGV[2]) redis.call('XDEL', KEYS[3], ARGV[2])\n"
    "  return {0} end\n"
    "if redis.call('HGET', KEYS[1], 'cancel') == '1' then return {3} end\n"
    "local a = tonumber(redis.call('HGET', KEYS[1], 'attempts') or '0')\n"
    "if a >= tonumber(ARGV[6]) then return {2, a, redis.call('HGET', KEYS[1], 'node') or ''} end\n"
    "a = a + 1\n"
    "local created = tonumber(redis.call('HGET', KEYS[1], 'created') or ARGV[5])\n"
    "redis.call('HSET', KEYS[1], 'status', 'running', 'attempts', a, 'node', ARGV[3],\n"
    "  'worker', ARGV[4], 'started', ARGV[5], 'heartbeat', ARGV[5])\n"
    "ev(KEYS[1], KEYS[2], 'started', '{\"status\":\"running\",\"worker\":' .. ARGV[4] ..\n"
    "  ',\"node\":\"' .. ARGV[3] .. '\",\"attempt\":' .. a .. ',\"queued_seconds\":' ..\n"
    "  string.format('%.6f', tonumber(ARGV[5]) - created) .. '}')\n"
    "return {1, a}\n";

/* KEYS job ev; ARGV attempt stage fraction overall emit data. 0 when the job is not ours. */
static const char lua_progress[] = LUA_EV
    "if redis.call('HGET', KEYS[1], 'attempts') ~= ARGV[1] or\n"
    "   redis.call('HGET', KEYS[1], 'status') ~= 'running' then return 0 end\n"
    "redis.call('HSET', KEYS[1], 'stage', ARGV[2], 'fraction', ARGV[3])\n"
    "if tonumber(ARGV[4]) > tonumber(redis.call('HGET', KEYS[1], 'overall') or '0') then\n"
    "  redis.call('HSET', KEYS[1], 'overall', ARGV[4]) end\n"
    "if ARGV[5] == '1' then ev(KEYS[1], KEYS[2], 'progress', ARGV[6]) end\n"
    "return 1\n";

/* KEYS job ev up queue results rsize rbytes; ARGV attempt('' = any) status now ttl error
 * error_kind diag data bytes chunks group eid id. 1 stored, 0 already final, -1 not ours. */
static const char lua_finish[] = LUA_EV LUA_FINAL
    "local st = redis.call('HGET', KEYS[1], 'status')\n"
    "if not st or final(st) then\n"
    "  if ARGV[12] ~= '' then redis.call('XACK', KEYS[4], ARGV[11], ARGV[12])\n"
    "    redis.call('XDEL', KEYS[4], ARGV[12]) end\n"
    "  return 0 end\n"
    "if ARGV[1] ~= '' and (st ~= 'running' or redis.call('HGET', KEYS[1], 'attempts') ~= ARGV[1])\n"
    "  then return -1 end\n"
    "redis.call('HSET', KEYS[1], 'status', ARGV[2], 'finished', ARGV[3])\n"
    "if ARGV[5] ~= '' then\n"
    "  redis.call('HSET', KEYS[1], 'error', ARGV[5], 'error_kind', ARGV[6]) end\n"
    "if ARGV[2] == 'succeeded' then\n"
    "  redis.call('HSET', KEYS[1], 'stage', 'done', 'fraction', 1, 'diag', ARGV[7],\n"
    "    'result_bytes', ARGV[9], 'result_chunks', ARGV[10], 'result_attempt', ARGV[1])\n"
    "  ev(KEYS[1], KEYS[2], 'diagnostics', ARGV[7])\n"
    "  redis.call('ZADD', KEYS[5], ARGV[3], ARGV[13])\n"
    "  redis.call('HSET', KEYS[6], ARGV[13], ARGV[9])\n"
    "  redis.call('INCRBY', KEYS[7], ARGV[9])\n"
    "end\n"
    "ev(KEYS[1], KEYS[2], ARGV[2], ARGV[8])\n"
    "redis.call('DEL', KEYS[3])\n"
    "redis.call('EXPIRE', KEYS[1], ARGV[4]) redis.call('EXPIRE', KEYS[2], ARGV[4])\n"
    "if ARGV[12] ~= '' then redis.call('XACK', KEYS[4], ARGV[11], ARGV[12])\n"
    "  redis.call('XDEL', KEYS[4], ARGV[12]) end\n"
    "return 1\n";

/* KEYS job ev queue; ARGV attempt group eid id data: a running job goes back to the queue
 * (its node shuts down); the start does not count as an attempt. */
static const char lua_requeue[] = LUA_EV
    "if redis.call('HGET', KEYS[1], 'attempts') ~= ARGV[1] or\n"
    "   redis.call('HGET', KEYS[1], 'status') ~= 'running' then return 0 end\n"
    "redis.call('HSET', KEYS[1], 'status', 'queued', 'stage', '', 'fraction', 0,\n"
    "  'attempts', tonumber(ARGV[1]) - 1)\n"
    "redis.call('XACK', KEYS[3], ARGV[2], ARGV[3]) redis.call('XDEL', KEYS[3], ARGV[3])\n"
    "redis.call('XADD', KEYS[3], '*', 'id', ARGV[4])\n"
    "ev(KEYS[1], KEYS[2], 'queued', ARGV[5])\n"
    "return 1\n";

/* KEYS queue; ARGV group eid id: an entry taken while draining goes back, not started. */
static const char lua_giveback[] =
    "redis.call('XACK', KEYS[1], ARGV[1], ARGV[2]) redis.call('XDEL', KEYS[1], ARGV[2])\n"
    "redis.call('XADD', KEYS[1], '*', 'id', ARGV[3])\n"
    "return 1\n";

/* KEYS job queue; ARGV group consumer eid attempt now. {ours, cancel}. */
static const char lua_heartbeat[] =
    "if redis.call('HGET', KEYS[1], 'attempts') ~= ARGV[4] or\n"
    "   redis.call('HGET', KEYS[1], 'status') ~= 'running' then return {0, 0} end\n"
    "redis.pcall('XCLAIM', KEYS[2], ARGV[1], ARGV[2], 0, ARGV[3], 'JUSTID')\n"
    "redis.call('HSET', KEYS[1], 'heartbeat', ARGV[5])\n"
    "return {1, tonumber(redis.call('HGET', KEYS[1], 'cancel') or '0')}\n";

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

/* KEYS job ev up results rsize rbytes; ARGV now ttl error kind data id prefix.
 * 200 queued job canceled, 202 cancel requested, 204 deleted, 404 no such job. */
static const char lua_delete[] = LUA_EV LUA_DROP
    "local st = redis.call('HGET', KEYS[1], 'status')\n"
    "if not st then return 404 end\n"
    "if st == 'queued' then\n"
    "  redis.call('HSET', KEYS[1], 'status', 'canceled', 'finished', ARGV[1], 'error', ARGV[3],\n"
    "    'error_kind', ARGV[4])\n"
    "  ev(KEYS[1], KEYS[2], 'canceled', ARGV[5])\n"
    "  redis.call('DEL', KEYS[3])\n"
    "  redis.call('EXPIRE', KEYS[1], ARGV[2]) redis.call('EXPIRE', KEYS[2], ARGV[2])\n"
    "  return 200 end\n"
    "if st == 'running' then redis.call('HSET', KEYS[1], 'cancel', 1) return 202 end\n"
    "drop(ARGV[7], ARGV[6], KEYS[4], KEYS[5], KEYS[6])\n"
    "return 204\n";

/* KEYS results rsize rbytes queue; ARGV now ttl cap prefix keep group sweep: drops results
 * past the TTL, then the oldest while the store holds more than cap bytes (never keep), and
 * when sweep is 1 the consumers of nodes gone for an hour that hold no entry (a live node
 * reads every second). Returns "xID" for each expired and "eID" for each evicted job. */
static const char lua_tick[] = LUA_DROP
    "local out = {}\n"
    "if ARGV[7] == '1' then\n"
    "  local ok, cs = pcall(redis.call, 'XINFO', 'CONSUMERS', KEYS[4], ARGV[6])\n"
    "  if ok then for _, c in ipairs(cs) do\n"
    "    local f = {}\n"
    "    for i = 1, #c, 2 do f[c[i]] = c[i + 1] end\n"
    "    if f['pending'] == 0 and f['idle'] and f['idle'] > 3600000 then\n"
    "      redis.call('XGROUP', 'DELCONSUMER', KEYS[4], ARGV[6], f['name']) end\n"
    "  end end\n"
    "end\n"
    "local old = redis.call('ZRANGEBYSCORE', KEYS[1], '-inf',\n"
    "  tonumber(ARGV[1]) - tonumber(ARGV[2]),\n"
    "  'LIMIT', 0, 100)\n"
    "for _, id in ipairs(old) do drop(ARGV[4], id, KEYS[1], KEYS[2], KEYS[3])\n"
    "  table.insert(out, 'x' .. id) end\n"
    "while tonumber(redis.call('GET', KEYS[3]) or '0') > tonumber(ARGV[3]) do\n"
    "  local ids = redis.call('ZRANGE', KEYS[1], 0, 1)\n"
    "  local v = ids[1]\n"
    "  if v == ARGV[5] then v = ids[2] end\n"
    "  if not v then break end\n"
    "  drop(ARGV[4], v, KEYS[1], KEYS[2], KEYS[3]) table.insert(out, 'e' .. v)\n"
    "end\n"
    "return out\n";

static void a_eval(args *a, const char *script, int nkeys)
{
    a->n = 0;
    a_str(a, "EVAL");
    a_str(a, script);
    a_int(a, nkeys);
}

/* ---- URL and life cycle ------------------------------------------------------------------ */

int sm_redis_parse_url(const char *url, char *host, size_t hostn, int *port, int *db,
                       char *err, size_t errn)
{
    const char *p, *colon, *slash, *end;
    char *e = NULL;
    long v;
    *port = 6379;
    *db = 0;
    if (strncmp(url, "redis://", 8) != 0) {
        snprintf(err, errn, "--queue-url must look like redis://host[:port][/db] (got '%s')",
                 url);
        return -1;
    }
    p = url + 8;
    if (strchr(p, '@') || strchr(p, '?')) {
        snprintf(err, errn, "--queue-url: user names, passwords and options are not "
                 "supported (got '%s')", url);
        return -1;
    }
    slash = strchr(p, '/');
    end = slash ? slash : p + strlen(p);
    colon = memchr(p, ':', (size_t)(end - p));
    if ((colon ? colon : end) == p || (size_t)((colon ? colon : end) - p) >= hostn) {
        snprintf(err, errn, "--queue-url: missing or too long host in '%s'", url);
        return -1;
    }
    memcpy(host, p, (size_t)((colon ? colon : end) - p));
    host[(colon ? colon : end) - p] = '\0';
    if (colon) {
        errno = 0;
        v = strtol(colon + 1, &e, 10);
        if (errno || e != end || e == colon + 1 || v < 1 || v > 65535) {
            snprintf(err, errn, "--queue-url: port must be in 1..65535 (got '%s')", url);
            return -1;
        }
        *port = (int)v;
    }
    if (slash && slash[1]) {
        errno = 0;
        v = strtol(slash + 1, &e, 10);
        if (errno || *e || v < 0 || v > 1000000) {
            snprintf(err, errn, "--queue-url: database must be a number (got '%s')", url);
            return -1;
        }
        *db = (int)v;
    }
    return 0;
}

static void *worker_main(void *arg);
static void *hb_main(void *arg);

sm_status sm_redis_create(const sm_config *cfg, sm_metrics *m, int threads, sm_redis **out,
                          char *err, size_t errn)
{
    sm_redis *b;
    char hn[40] = "node";
    char rid[SM_ID_LEN + 1];
    *out = NULL;
    for (const char *c = cfg->queue_prefix; *c; c++)
        if (*c <= ' ' || *c == 127) {
            snprintf(err, errn, "--queue-prefix must not contain spaces or control characters");
            return SM_EINVAL;
        }
    b = sm_calloc_array(1, sizeof *b);
    if (!b)
        return SM_ENOMEM;
    if (sm_redis_parse_url(cfg->queue_url, b->host, sizeof b->host, &b->port, &b->db, err,
                           errn) != 0) {
        sm_free(b);
        return SM_EINVAL;
    }
    b->cfg = cfg;
    b->m = m;
    b->threads = threads;
    gethostname(hn, sizeof hn - 1);
    hn[sizeof hn - 1] = '\0';
    for (char *c = hn; *c; c++)
        if (!((*c >= 'a' && *c <= 'z') || (*c >= 'A' && *c <= 'Z') || (*c >= '0' && *c <= '9') ||
              *c == '-' || *c == '.'))
            *c = '_';
    if (sm_util_random_id(rid) != 0) {
        sm_free(b);
        snprintf(err, errn, "no randomness for the node id");
        return SM_EINTERNAL;
    }
    snprintf(b->node, sizeof b->node, "%s-%d-%.8s", hn, (int)getpid(), rid);
    pthread_mutex_init(&b->pmu, NULL);
    atomic_init(&b->draining, 0);
    atomic_init(&b->closing, 0);
    atomic_init(&b->stop, 0);
    atomic_init(&b->running, 0);
    b->nslots = cfg->workers;
    b->slots = sm_calloc_array((size_t)b->nslots, sizeof *b->slots);
    if (!b->slots) {
        pthread_mutex_destroy(&b->pmu);
        sm_free(b);
        return SM_ENOMEM;
    }
    for (int i = 0; i < b->nslots; i++) {
        slot *s = &b->slots[i];
        s->b = b;
        s->index = i;
        pthread_mutex_init(&s->mu, NULL);
        atomic_init(&s->cancel, 0);
        atomic_init(&s->reason, SM_CANCEL_NONE);
    }
    for (int i = 0; i < b->nslots; i++) {
        if (pthread_create(&b->slots[i].th, NULL, worker_main, &b->slots[i]) != 0) {
            snprintf(err, errn, "cannot start worker threads");
            sm_redis_destroy(b);
            return SM_EINTERNAL;
        }
        b->started++;
    }
    if (pthread_create(&b->hb, NULL, hb_main, b) != 0) {
        snprintf(err, errn, "cannot start the heartbeat thread");
        sm_redis_destroy(b);
        return SM_EINTERNAL;
    }
    b->hb_started = 1;
    SM_LOGI(NULL, "shared queue: redis %s:%d db %d prefix '%s', node %s, claim timeout %.0f s, "
            "%d attempts", b->host, b->port, b->db, cfg->queue_prefix, b->node,
            cfg->claim_timeout, cfg->max_attempts);
    *out = b;
    return SM_OK;
}

void sm_redis_drain(sm_redis *b)
{
    atomic_store(&b->draining, 1);
}

int sm_redis_wait_idle(sm_redis *b, double seconds)
{
    double until = sm_util_mono() + seconds;
    while (atomic_load(&b->running) > 0 && sm_util_mono() < until)
        nap(0.05);
    return atomic_load(&b->running) == 0;
}

void sm_redis_requeue_running(sm_redis *b)
{
    for (int i = 0; i < b->nslots; i++) {
        slot *s = &b->slots[i];
        pthread_mutex_lock(&s->mu);
        if (s->busy && !atomic_load(&s->cancel)) {
            atomic_store(&s->reason, SM_CANCEL_SHUTDOWN);
            atomic_store(&s->cancel, 1);
        }
        pthread_mutex_unlock(&s->mu);
    }
}

void sm_redis_close(sm_redis *b)
{
    atomic_store(&b->draining, 1);
    atomic_store(&b->closing, 1);
}

void sm_redis_destroy(sm_redis *b)
{
    if (!b)
        return;
    atomic_store(&b->draining, 1);
    atomic_store(&b->closing, 1);
    atomic_store(&b->stop, 1);
    for (int i = 0; i < b->started; i++)
        pthread_join(b->slots[i].th, NULL);
    if (b->hb_started)
        pthread_join(b->hb, NULL);
    for (int i = 0; i < b->nslots; i++)
        pthread_mutex_destroy(&b->slots[i].mu);
    for (int i = 0; i < b->nidle; i++)
        redisFree(b->idle[i]);
    pthread_mutex_destroy(&b->pmu);
    sm_free(b->slots);
    sm_free(b);
}

/* ---- HTTP side -------------------------------------------------------------------------- */

sm_rb_code sm_redis_submit(sm_redis *b, const sm_params *p, sm_tet_format fmt,
                           const unsigned char *upload, size_t n, char id[SM_ID_LEN + 1],
                           size_t *position, size_t *waiting)
{
    char kj[KEYLEN], ke[KEYLEN], ku[KEYLEN], kq[KEYLEN], qd[128];
    char *pj = NULL;
    args a;
    redisReply *r;
    sm_rb_code rc;
    if (sm_util_random_id(id) != 0)
        return SM_RB_DOWN;
    if (sm_params_to_json(p, fmt, &pj) != SM_OK)
        return SM_RB_NOMEM;
    key(b, kj, "job:", id);
    key(b, ke, "ev:", id);
    key(b, ku, "up:", id);
    key(b, kq, "queue", NULL);
    snprintf(qd, sizeof qd, "{\"id\":\"%s\",\"status\":\"queued\"}", id);
    a_eval(&a, lua_submit, 4);
    a_str(&a, kj);
    a_str(&a, ke);
    a_str(&a, ku);
    a_str(&a, kq);
    a_str(&a, GROUP);
    a_int(&a, b->cfg->queue);
    a_str(&a, id);
    a_str(&a, pj);
    a_str(&a, sm__tet_format_name(fmt));
    a_int(&a, (double)n);
    a_dbl(&a, sm_util_wall());
    a_bin(&a, upload, n);
    a_int(&a, b->cfg->result_ttl + 86400);
    a_str(&a, qd);
    r = pcmd(b, &a);
    sm_free(pj);
    if (is_err(r) || r->type != REDIS_REPLY_ARRAY || r->elements != 2) {
        if (r)
            freeReplyObject(r);
        return SM_RB_DOWN;
    }
    rc = r_int(r->element[0]) == 1 ? SM_RB_OK : SM_RB_FULL;
    if (rc == SM_RB_OK)
        *position = (size_t)r_int(r->element[1]);
    else
        *waiting = (size_t)r_int(r->element[1]);
    freeReplyObject(r);
    return rc;
}

/* HGETALL of the job hash as a small field table. */
typedef struct jfields {
    redisReply *r;
} jfields;

static const redisReply *jget(const jfields *f, const char *name)
{
    for (size_t i = 0; i + 1 < f->r->elements; i += 2)
        if (f->r->element[i]->type == REDIS_REPLY_STRING &&
            strcmp(f->r->element[i]->str, name) == 0)
            return f->r->element[i + 1];
    return NULL;
}

static const char *jstr(const jfields *f, const char *name)
{
    const redisReply *v = jget(f, name);
    return v && v->type == REDIS_REPLY_STRING ? v->str : NULL;
}

static double jnum(const jfields *f, const char *name)
{
    const char *s = jstr(f, name);
    return s && s[0] ? strtod(s, NULL) : 0;
}

static sm_rb_code load_job(sm_redis *b, const char *id, jfields *f)
{
    char kj[KEYLEN];
    args a = {0};
    if (!sm_util_is_id(id))
        return SM_RB_NOTFOUND;
    key(b, kj, "job:", id);
    a_str(&a, "HGETALL");
    a_str(&a, kj);
    f->r = pcmd(b, &a);
    if (is_err(f->r) || f->r->type != REDIS_REPLY_ARRAY) {
        if (f->r)
            freeReplyObject(f->r);
        f->r = NULL;
        return SM_RB_DOWN;
    }
    if (f->r->elements == 0 || !jstr(f, "status")) {
        freeReplyObject(f->r);
        f->r = NULL;
        return SM_RB_NOTFOUND;
    }
    return SM_RB_OK;
}

static sm_job_state state_from(const char *s)
{
    for (int i = 0; i < 5; i++)
        if (s && strcmp(s, sm_job_state_name((sm_job_state)i)) == 0)
            return (sm_job_state)i;
    return SM_JOB_FAILED;
}

static void add_time(cJSON *o, const char *k, double wall)
{
    char ts[40];
    if (wall <= 0) {
        cJSON_AddNullToObject(o, k);
        return;
    }
    sm_util_rfc3339(wall, ts, sizeof ts);
    cJSON_AddStringToObject(o, k, ts);
}

sm_rb_code sm_redis_job_json(sm_redis *b, const char *id, char **json)
{
    jfields f;
    sm_rb_code rc = load_job(b, id, &f);
    cJSON *o, *links;
    const char *stage, *pj, *diag, *err, *node;
    double created, started, finished, now = sm_util_wall();
    sm_job_state st;
    sm_params p;
    sm_tet_format fmt = SM_TET_MSH;
    sm_report rep;
    char buf[96], *txt;
    *json = NULL;
    if (rc != SM_RB_OK)
        return rc;
    o = cJSON_CreateObject();
    if (!o) {
        freeReplyObject(f.r);
        return SM_RB_NOMEM;
    }
    st = state_from(jstr(&f, "status"));
    stage = jstr(&f, "stage");
    created = jnum(&f, "created");
    started = jnum(&f, "started");
    finished = jnum(&f, "finished");
    cJSON_AddStringToObject(o, "id", id);
    cJSON_AddStringToObject(o, "status", sm_job_state_name(st));
    if (stage && stage[0])
        cJSON_AddStringToObject(o, "stage", stage);
    else
        cJSON_AddNullToObject(o, "stage");
    cJSON_AddNumberToObject(o, "fraction", jnum(&f, "fraction"));
    cJSON_AddNumberToObject(o, "progress", st == SM_JOB_SUCCEEDED ? 1 :
                            (double)(int)(jnum(&f, "overall") * 1000 + 0.5) / 1000);
    cJSON_AddBoolToObject(o, "cancel_requested", jnum(&f, "cancel") != 0);
    add_time(o, "created_at", created);
    add_time(o, "started_at", started);
    add_time(o, "finished_at", finished);
    cJSON_AddNumberToObject(o, "queued_seconds",
                            usec((started > 0 ? started : finished > 0 ? finished : now) -
                                 created));
    cJSON_AddNumberToObject(o, "run_seconds",
                            usec(started > 0 ? (finished > 0 ? finished : now) - started : 0));
    cJSON_AddNumberToObject(o, "input_bytes", jnum(&f, "input_bytes"));
    pj = jstr(&f, "params");
    sm_params_default(&p);
    sm_report_init(&rep);
    if (pj)
        sm_params_from_json(pj, strlen(pj), &p, &fmt, &rep);
    cJSON_AddStringToObject(o, "format", sm__tet_format_name(fmt));
    cJSON_AddItemToObject(o, "params", sm__params_cjson(&p, SM_TET_UNKNOWN));
    cJSON_AddNumberToObject(o, "events", jnum(&f, "nevents"));
    diag = jstr(&f, "diag");
    err = jstr(&f, "error");
    if (diag && diag[0])
        cJSON_AddRawToObject(o, "diagnostics", diag);
    if (err && err[0])
        cJSON_AddRawToObject(o, "error", err);
    node = jstr(&f, "node");
    if (node)
        cJSON_AddStringToObject(o, "node", node);
    else
        cJSON_AddNullToObject(o, "node");
    cJSON_AddNumberToObject(o, "attempts", jnum(&f, "attempts"));
    links = cJSON_AddObjectToObject(o, "links");
    if (links) {
        snprintf(buf, sizeof buf, "/jobs/%s", id);
        cJSON_AddStringToObject(links, "self", buf);
        snprintf(buf, sizeof buf, "/jobs/%s/events", id);
        cJSON_AddStringToObject(links, "events", buf);
        snprintf(buf, sizeof buf, "/jobs/%s/result", id);
        cJSON_AddStringToObject(links, "result", buf);
        snprintf(buf, sizeof buf, "/jobs/%s/preview.png", id);
        cJSON_AddStringToObject(links, "preview", buf);
    }
    freeReplyObject(f.r);
    txt = cJSON_PrintUnformatted(o);
    cJSON_Delete(o);
    if (!txt)
        return SM_RB_NOMEM;
    *json = sm_malloc_array(strlen(txt) + 1, 1);
    if (*json)
        memcpy(*json, txt, strlen(txt) + 1);
    cJSON_free(txt);
    return *json ? SM_RB_OK : SM_RB_NOMEM;
}

sm_rb_code sm_redis_job_info(sm_redis *b, const char *id, sm_rb_info *info)
{
    jfields f;
    sm_rb_code rc = load_job(b, id, &f);
    const char *err, *fmt, *kind;
    memset(info, 0, sizeof *info);
    if (rc != SM_RB_OK)
        return rc;
    info->state = state_from(jstr(&f, "status"));
    fmt = jstr(&f, "format");
    info->format = fmt ? sm_tet_format_from_name(fmt) : SM_TET_MSH;
    kind = jstr(&f, "error_kind");
    info->error_kind = kind ? (sm_problem)atoi(kind) : SM_PB_INTERNAL;
    if ((unsigned)info->error_kind >= SM_PB_COUNT)
        info->error_kind = SM_PB_INTERNAL;
    err = jstr(&f, "error");
    if (err && err[0]) {
        info->error_json = sm_malloc_array(strlen(err) + 1, 1);
        if (info->error_json)
            memcpy(info->error_json, err, strlen(err) + 1);
    }
    freeReplyObject(f.r);
    return SM_RB_OK;
}

void sm_rb_info_free(sm_rb_info *info)
{
    sm_free(info->error_json);
    info->error_json = NULL;
}

sm_rb_code sm_redis_delete(sm_redis *b, const char *id, int *http)
{
    char kj[KEYLEN], ke[KEYLEN], ku[KEYLEN], kr[KEYLEN], ks[KEYLEN], kb[KEYLEN], inst[64];
    char *pj;
    args a;
    redisReply *r;
    long long code;
    if (!sm_util_is_id(id))
        return SM_RB_NOTFOUND;
    snprintf(inst, sizeof inst, "/jobs/%s", id);
    pj = sm_problem_json(SM_PB_CANCELED, "the job was canceled by a DELETE request", inst, id);
    if (!pj)
        return SM_RB_NOMEM;
    key(b, kj, "job:", id);
    key(b, ke, "ev:", id);
    key(b, ku, "up:", id);
    key(b, kr, "results", NULL);
    key(b, ks, "rsize", NULL);
    key(b, kb, "rbytes", NULL);
    a_eval(&a, lua_delete, 6);
    a_str(&a, kj);
    a_str(&a, ke);
    a_str(&a, ku);
    a_str(&a, kr);
    a_str(&a, ks);
    a_str(&a, kb);
    a_dbl(&a, sm_util_wall());
    a_int(&a, b->cfg->result_ttl);
    a_str(&a, pj);
    a_int(&a, SM_PB_CANCELED);
    a_str(&a, "{\"status\":\"canceled\",\"reason\":\"client\"}");
    a_str(&a, id);
    a_str(&a, b->cfg->queue_prefix);
    r = pcmd(b, &a);
    sm_free(pj);
    if (is_err(r) || r->type != REDIS_REPLY_INTEGER) {
        if (r)
            freeReplyObject(r);
        return SM_RB_DOWN;
    }
    code = r->integer;
    freeReplyObject(r);
    if (code == 404)
        return SM_RB_NOTFOUND;
    *http = (int)code;
    return SM_RB_OK;
}

sm_rb_code sm_redis_ping(sm_redis *b)
{
    args a = {0};
    redisReply *r;
    int ok;
    a_str(&a, "PING");
    r = pcmd(b, &a);
    ok = !is_err(r);
    if (r)
        freeReplyObject(r);
    return ok ? SM_RB_OK : SM_RB_DOWN;
}

sm_rb_code sm_redis_waiting(sm_redis *b, size_t *waiting)
{
    static const char lua[] =
        "local ok, p = pcall(redis.call, 'XPENDING', KEYS[1], ARGV[1])\n"
        "return redis.call('XLEN', KEYS[1]) - (ok and p[1] or 0)\n";
    char kq[KEYLEN];
    args a;
    redisReply *r;
    key(b, kq, "queue", NULL);
    a_eval(&a, lua, 1);
    a_str(&a, kq);
    a_str(&a, GROUP);
    r = pcmd(b, &a);
    *waiting = 0;
    if (is_err(r) || r->type != REDIS_REPLY_INTEGER) {
        if (r)
            freeReplyObject(r);
        return SM_RB_DOWN;
    }
    *waiting = r->integer > 0 ? (size_t)r->integer : 0;
    freeReplyObject(r);
    return SM_RB_OK;
}

size_t sm_redis_running(sm_redis *b)
{
    return (size_t)atomic_load(&b->running);
}

/* ---- streams: events and results ------------------------------------------------------ */

typedef struct stream_ctx {
    sm_redis *b;
    char id[SM_ID_LEN + 1];
    unsigned long long after;
} stream_ctx;

static int is_final(const char *s)
{
    return s && (strcmp(s, "succeeded") == 0 || strcmp(s, "failed") == 0 ||
                 strcmp(s, "canceled") == 0);
}

/* "id: N\nevent: T\ndata: D\n\n" (a line break in D starts a new data line), as evlog.c. */
static int write_frame(const sm_sink *sink, unsigned long long n, const char *t,
                       const char *d, size_t dl)
{
    size_t cap = 64 + strlen(t) + dl * 2, pos;
    char *f = sm_malloc_array(cap, 1);
    int rc;
    if (!f)
        return -1;
    pos = (size_t)snprintf(f, cap, "id: %llu\nevent: %s\ndata: ", n, t);
    for (size_t i = 0; i < dl; i++) {
        if (d[i] == '\r')
            continue;
        if (d[i] == '\n') {
            memcpy(f + pos, "\ndata: ", 7);
            pos += 7;
        } else {
            f[pos++] = d[i];
        }
    }
    f[pos++] = '\n';
    f[pos++] = '\n';
    rc = sink->write(sink->ud, f, pos);
    sm_free(f);
    return rc;
}

/* Writes the entries of one XREAD reply; sets *done at a final event. 0, or -1. */
static int write_entries(const redisReply *r, const sm_sink *sink, unsigned long long *after,
                         int *done)
{
    const redisReply *entries;
    if (r->type != REDIS_REPLY_ARRAY || r->elements < 1 || r->element[0]->elements < 2)
        return 0;
    entries = r->element[0]->element[1];
    for (size_t i = 0; i < entries->elements; i++) {
        const redisReply *e = entries->element[i], *fv;
        const char *t = NULL, *d = "";
        size_t dl = 0;
        unsigned long long n;
        if (e->type != REDIS_REPLY_ARRAY || e->elements < 2)
            continue;
        n = strtoull(strchr(e->element[0]->str, '-') ? strchr(e->element[0]->str, '-') + 1
                                                     : e->element[0]->str, NULL, 10);
        fv = e->element[1];
        for (size_t k = 0; k + 1 < fv->elements; k += 2) {
            if (strcmp(fv->element[k]->str, "t") == 0)
                t = fv->element[k + 1]->str;
            else if (strcmp(fv->element[k]->str, "d") == 0) {
                d = fv->element[k + 1]->str;
                dl = fv->element[k + 1]->len;
            }
        }
        *after = n;
        if (!t)
            continue;
        if (sink && write_frame(sink, n, t, d, dl) != 0)
            return -1;
        if (is_final(t))
            *done = 1;
    }
    return 0;
}

static redisReply *xread(redisContext **c, const char *kev, unsigned long long after, int ms)
{
    args a = {0};
    char last[48];
    snprintf(last, sizeof last, "0-%llu", after);
    a_str(&a, "XREAD");
    a_str(&a, "COUNT");
    a_str(&a, "64");
    a_str(&a, "BLOCK");
    a_int(&a, ms);
    a_str(&a, "STREAMS");
    a_str(&a, kev);
    a_str(&a, last);
    return ccmd(c, &a);
}

static redisReply *hget(redisContext **c, const char *k, const char *field)
{
    args a = {0};
    a_str(&a, "HGET");
    a_str(&a, k);
    a_str(&a, field);
    return ccmd(c, &a);
}

static sm_status events_produce(void *ctx, const sm_sink *sink)
{
    static const char hb[] = ": heartbeat\n\n";
    stream_ctx *sc = ctx;
    sm_redis *b = sc->b;
    char kj[KEYLEN], ke[KEYLEN];
    int done = 0;
    int ms = (int)(b->cfg->heartbeat * 1000) < BLOCK_MS ? (int)(b->cfg->heartbeat * 1000)
                                                       : BLOCK_MS;
    double last_write = sm_util_mono();
    redisContext *c = pool_get_live(b);
    sm_status st = SM_OK;
    key(b, kj, "job:", sc->id);
    key(b, ke, "ev:", sc->id);
    if (ms < 1)
        ms = 1;
    while (!done && !atomic_load(&b->closing)) {
        redisReply *r = xread(&c, ke, sc->after, ms);
        if (is_err(r)) {
            st = SM_EIO;
            if (r)
                freeReplyObject(r);
            break;
        }
        if (r->type == REDIS_REPLY_NIL) {
            redisReply *s;
            freeReplyObject(r);
            s = hget(&c, kj, "status");
            if (is_err(s)) {
                st = SM_EIO;
                if (s)
                    freeReplyObject(s);
                break;
            }
            /* gone (expired, deleted) or final with every event read: the end */
            done = s->type != REDIS_REPLY_STRING || is_final(s->str);
            freeReplyObject(s);
            if (!done && sm_util_mono() - last_write >= b->cfg->heartbeat) {
                if (sink->write(sink->ud, hb, sizeof hb - 1) != 0) {
                    st = SM_EIO;
                    break;
                }
                last_write = sm_util_mono();
            }
            continue;
        }
        if (write_entries(r, sink, &sc->after, &done) != 0)
            st = SM_EIO;
        freeReplyObject(r);
        if (st != SM_OK)
            break;
        last_write = sm_util_mono();
    }
    if (c)
        pool_put(b, c);
    else
        note_state(b, 0);
    sm_free(sc);
    return st;
}

static sm_status result_produce(void *ctx, const sm_sink *sink)
{
    stream_ctx *sc = ctx;
    sm_redis *b = sc->b;
    char kj[KEYLEN], kc[KEYLEN + 64];
    long long chunks = 0;
    char attempt[24] = "";
    args a = {0};
    redisReply *r;
    redisContext *c = pool_get_live(b);
    sm_status st = SM_OK;
    key(b, kj, "job:", sc->id);
    a_str(&a, "HMGET");
    a_str(&a, kj);
    a_str(&a, "result_chunks");
    a_str(&a, "result_attempt");
    r = ccmd(&c, &a);
    if (is_err(r) || r->type != REDIS_REPLY_ARRAY || r->elements != 2 ||
        r->element[1]->type != REDIS_REPLY_STRING) {
        st = SM_EIO;
    } else {
        chunks = r_int(r->element[0]);
        snprintf(attempt, sizeof attempt, "%s", r->element[1]->str);
    }
    if (r)
        freeReplyObject(r);
    for (long long k = 0; st == SM_OK && k < chunks; k++) {
        snprintf(kc, sizeof kc, "%sres:%s:%s:%lld", b->cfg->queue_prefix, sc->id, attempt, k);
        a.n = 0;
        a_str(&a, "GET");
        a_str(&a, kc);
        r = ccmd(&c, &a);
        if (is_err(r) || r->type != REDIS_REPLY_STRING)
            st = SM_EIO;   /* evicted or expired meanwhile */
        else if (sink->write(sink->ud, r->str, r->len) != 0)
            st = SM_EIO;
        if (r)
            freeReplyObject(r);
    }
    if (c)
        pool_put(b, c);
    sm_free(sc);
    return st;
}

static sm_status stream_start(sm_redis *b, const char *id, unsigned long long after,
                              sm_rstream_produce_fn fn, const sm_rstream_hooks *hooks,
                              sm_rstream **out)
{
    stream_ctx *sc = sm_calloc_array(1, sizeof *sc);
    sm_status st;
    *out = NULL;
    if (!sc)
        return SM_ENOMEM;
    sc->b = b;
    snprintf(sc->id, sizeof sc->id, "%s", id);
    sc->after = after;
    st = sm_rstream_start_fn(fn, sc, 256 * 1024, hooks, out);
    if (st != SM_OK)
        sm_free(sc);
    return st;
}

sm_status sm_redis_events_start(sm_redis *b, const char *id, unsigned long long after,
                                const sm_rstream_hooks *hooks, sm_rstream **out)
{
    return stream_start(b, id, after, events_produce, hooks, out);
}

sm_status sm_redis_result_start(sm_redis *b, const char *id, const sm_rstream_hooks *hooks,
                                sm_rstream **out)
{
    return stream_start(b, id, 0, result_produce, hooks, out);
}

/* ---- POST ?wait=true -------------------------------------------------------------------- */

struct sm_redis_wait {
    sm_redis *b;
    pthread_t th;
    sem_t armed;
    char id[SM_ID_LEN + 1];
    void (*resume)(void *arg);
    void *arg;
};

static void *wait_main(void *arg)
{
    sm_redis_wait *w = arg;
    sm_redis *b = w->b;
    char kj[KEYLEN], ke[KEYLEN];
    redisContext *c = NULL;
    unsigned long long after = 0;
    double bad_since = 0;
    key(b, kj, "job:", w->id);
    key(b, ke, "ev:", w->id);
    while (!atomic_load(&b->closing)) {
        redisReply *r;
        int done = 0;
        if (!c)
            c = pool_get_live(b);
        if (c) {
            r = hget(&c, kj, "status");
            if (!is_err(r)) {
                bad_since = 0;
                done = r->type != REDIS_REPLY_STRING || is_final(r->str);
            }
            if (r)
                freeReplyObject(r);
            if (done)
                break;
            if (c) {
                r = xread(&c, ke, after, BLOCK_MS);
                if (!is_err(r))
                    write_entries(r, NULL, &after, &done);
                if (r)
                    freeReplyObject(r);
                continue;
            }
        }
        if (bad_since == 0)
            bad_since = sm_util_mono();
        if (sm_util_mono() - bad_since > 5)
            break;   /* Redis stays away: answer 503 */
        nap(0.25);
    }
    pool_put(b, c);
    while (sem_wait(&w->armed) != 0 && errno == EINTR)
        ;
    w->resume(w->arg);
    return NULL;
}

sm_status sm_redis_wait_start(sm_redis *b, const char *id, void (*resume)(void *arg),
                              void *arg, sm_redis_wait **out)
{
    sm_redis_wait *w = sm_calloc_array(1, sizeof *w);
    *out = NULL;
    if (!w)
        return SM_ENOMEM;
    w->b = b;
    snprintf(w->id, sizeof w->id, "%s", id);
    w->resume = resume;
    w->arg = arg;
    sem_init(&w->armed, 0, 0);
    if (pthread_create(&w->th, NULL, wait_main, w) != 0) {
        sem_destroy(&w->armed);
        sm_free(w);
        return SM_EINTERNAL;
    }
    *out = w;
    return SM_OK;
}

void sm_redis_wait_arm(sm_redis_wait *w)
{
    sem_post(&w->armed);
}

void sm_redis_wait_end(sm_redis_wait *w)
{
    if (!w)
        return;
    pthread_join(w->th, NULL);
    sem_destroy(&w->armed);
    sm_free(w);
}

/* ---- workers ----------------------------------------------------------------------------- */

static const char *const stage_order[] = {"decode", "repair", "sdf", "extrude", "shell",
                                          "validate", "weld", "diagnostics"};
#define NSTAGES (sizeof stage_order / sizeof stage_order[0])

typedef struct run {
    sm_redis *b;
    slot *s;
    redisContext **c;
    char kj[KEYLEN], ke[KEYLEN], ku[KEYLEN], kq[KEYLEN];
    char last_stage[24];
    double last_f, overall, started;   /* started: wall clock */
} run;

static void run_progress(void *ud, const char *stage, double f)
{
    run *rn = ud;
    char data[128];
    args a;
    redisReply *r;
    int changed;
    if (!(f >= 0))
        f = 0;
    if (f > 1)
        f = 1;
    for (size_t k = 0; k < NSTAGES; k++) {
        double o = ((double)k + f) / (double)NSTAGES;
        if (strcmp(stage, stage_order[k]) == 0 && o > rn->overall)
            rn->overall = o;
    }
    changed = strcmp(rn->last_stage, stage) != 0;
    if (!changed && !(f - rn->last_f >= 0.02) && !(f == 1 && rn->last_f < 1))
        return;   /* Redis hears of every event, not of every callback */
    snprintf(rn->last_stage, sizeof rn->last_stage, "%s", stage);
    rn->last_f = f;
    snprintf(data, sizeof data, "{\"stage\":\"%s\",\"fraction\":%g}", rn->last_stage,
             (double)(int)(f * 1000 + 0.5) / 1000);
    a_eval(&a, lua_progress, 2);
    a_str(&a, rn->kj);
    a_str(&a, rn->ke);
    a_str(&a, rn->s->attempt);
    a_str(&a, rn->last_stage);
    a_dbl(&a, f);
    a_dbl(&a, rn->overall);
    a_str(&a, "1");
    a_str(&a, data);
    r = ccmd(rn->c, &a);
    if (r && r->type == REDIS_REPLY_INTEGER && r->integer == 0 && !atomic_load(&rn->s->cancel)) {
        atomic_store(&rn->s->reason, CANCEL_LOST);
        atomic_store(&rn->s->cancel, 1);
    }
    if (r)
        freeReplyObject(r);
}

/* Ends the job: status is succeeded, failed or canceled; attempt "" = whoever holds it.
 * Retries for a while when Redis is unreachable. 1 stored, 0 already final, -1 not ours,
 * -2 Redis unreachable (the entry stays pending; another node will take the job). */
static int run_finish(run *rn, const char *attempt, const char *status, sm_problem kind,
                      const char *detail, const char *diag, size_t bytes, size_t chunks)
{
    sm_redis *b = rn->b;
    slot *s = rn->s;
    char inst[64], link[64], kr[KEYLEN], ks[KEYLEN], kb[KEYLEN];
    char *pj = NULL, *data = NULL;
    cJSON *d = cJSON_CreateObject();
    int res = -2;
    snprintf(inst, sizeof inst, "/jobs/%s", s->id);
    snprintf(link, sizeof link, "/jobs/%s/result", s->id);
    if (detail)
        pj = sm_problem_json(kind, detail, inst, s->id);
    if (d) {
        cJSON_AddStringToObject(d, "status", status);
        if (strcmp(status, "succeeded") == 0) {
            cJSON_AddNumberToObject(d, "seconds", usec(sm_util_wall() - rn->started));
            cJSON_AddStringToObject(d, "result", link);
        } else if (strcmp(status, "canceled") == 0) {
            cJSON_AddStringToObject(d, "reason", "client");
        } else if (pj) {
            cJSON_AddRawToObject(d, "error", pj);
        }
        data = cJSON_PrintUnformatted(d);
        cJSON_Delete(d);
    }
    key(b, kr, "results", NULL);
    key(b, ks, "rsize", NULL);
    key(b, kb, "rbytes", NULL);
    for (int tries = 0; tries < 20 && data && (!detail || pj); tries++) {
        args a;
        redisReply *r;
        if (!*rn->c) {
            *rn->c = rconnect(b);
            note_state(b, *rn->c != NULL);
        }
        if (*rn->c) {
            a_eval(&a, lua_finish, 7);
            a_str(&a, rn->kj);
            a_str(&a, rn->ke);
            a_str(&a, rn->ku);
            a_str(&a, rn->kq);
            a_str(&a, kr);
            a_str(&a, ks);
            a_str(&a, kb);
            a_str(&a, attempt);
            a_str(&a, status);
            a_dbl(&a, sm_util_wall());
            a_int(&a, b->cfg->result_ttl);
            a_str(&a, pj ? pj : "");
            a_int(&a, kind);
            a_str(&a, diag ? diag : "");
            a_str(&a, data);
            a_int(&a, (double)bytes);
            a_int(&a, (double)chunks);
            a_str(&a, GROUP);
            a_str(&a, s->eid);
            a_str(&a, s->id);
            r = ccmd(rn->c, &a);
            if (r && r->type == REDIS_REPLY_INTEGER) {
                res = (int)r->integer;
                freeReplyObject(r);
                break;
            }
            if (r) {
                freeReplyObject(r);
                break;   /* a script error: retrying will not help */
            }
        }
        nap(0.5);
    }
    sm_free(pj);
    if (data)
        cJSON_free(data);
    return res;
}

static void count_outcome(run *rn, sm_outcome o)
{
    if (rn->b->m)
        sm_metrics_job_done(rn->b->m, o, sm_util_wall() - rn->started);
}

typedef struct chunk_sink {
    run *rn;
    unsigned char *buf;
    size_t n, total, k, cap;
    int over, failed;
} chunk_sink;

static int chunk_flush(chunk_sink *cs)
{
    char kc[KEYLEN + 64];
    args a = {0};
    redisReply *r;
    if (cs->n == 0)
        return 0;
    snprintf(kc, sizeof kc, "%sres:%s:%s:%zu", cs->rn->b->cfg->queue_prefix, cs->rn->s->id,
             cs->rn->s->attempt, cs->k);
    a_str(&a, "SET");
    a_str(&a, kc);
    a_bin(&a, cs->buf, cs->n);
    a_str(&a, "EX");
    a_int(&a, cs->rn->b->cfg->result_ttl + 60);
    r = ccmd(cs->rn->c, &a);
    if (is_err(r)) {
        cs->failed = 1;
        if (r)
            freeReplyObject(r);
        return -1;
    }
    freeReplyObject(r);
    cs->k++;
    cs->n = 0;
    return 0;
}

static int chunk_write(void *ud, const void *p, size_t n)
{
    chunk_sink *cs = ud;
    const unsigned char *q = p;
    cs->total += n;
    if (cs->total > cs->cap) {
        cs->over = 1;
        return -1;
    }
    while (n > 0) {
        size_t k = CHUNK - cs->n < n ? CHUNK - cs->n : n;
        memcpy(cs->buf + cs->n, q, k);
        cs->n += k;
        q += k;
        n -= k;
        if (cs->n == CHUNK && chunk_flush(cs) != 0)
            return -1;
    }
    return 0;
}

static void chunks_delete(run *rn, size_t k)
{
    for (size_t i = 0; i < k && *rn->c; i++) {
        char kc[KEYLEN + 64];
        args a = {0};
        redisReply *r;
        snprintf(kc, sizeof kc, "%sres:%s:%s:%zu", rn->b->cfg->queue_prefix, rn->s->id,
                 rn->s->attempt, i);
        a_str(&a, "DEL");
        a_str(&a, kc);
        r = ccmd(rn->c, &a);
        if (r)
            freeReplyObject(r);
    }
}

static void tick(sm_redis *b, redisContext **c, const char *keep, int sweep)
{
    char kr[KEYLEN], ks[KEYLEN], kb[KEYLEN], kq[KEYLEN];
    args a;
    redisReply *r;
    key(b, kr, "results", NULL);
    key(b, ks, "rsize", NULL);
    key(b, kb, "rbytes", NULL);
    key(b, kq, "queue", NULL);
    a_eval(&a, lua_tick, 4);
    a_str(&a, kr);
    a_str(&a, ks);
    a_str(&a, kb);
    a_str(&a, kq);
    a_dbl(&a, sm_util_wall());
    a_int(&a, b->cfg->result_ttl);
    a_int(&a, (double)b->cfg->max_results_bytes);
    a_str(&a, b->cfg->queue_prefix);
    a_str(&a, keep);
    a_str(&a, GROUP);
    a_str(&a, sweep ? "1" : "0");
    r = ccmd(c, &a);
    if (r && r->type == REDIS_REPLY_ARRAY)
        for (size_t i = 0; i < r->elements; i++)
            if (r->element[i]->type == REDIS_REPLY_STRING && r->element[i]->len > 1) {
                if (r->element[i]->str[0] == 'e')
                    SM_LOGI(r->element[i]->str + 1, "evicted (shared result store over %zu "
                            "bytes)", b->cfg->max_results_bytes);
                else
                    SM_LOGI(r->element[i]->str + 1, "expired after %.0f s", b->cfg->result_ttl);
            }
    if (r)
        freeReplyObject(r);
}

/* Statuses caused by the input (422) versus the server (500), as worker.c. */
static void run_fail(run *rn, const char *what, sm_status st, const sm_report *rep)
{
    char detail[700];
    snprintf(detail, sizeof detail, "%s: %s (%s)", what,
             rep->error[0] ? rep->error : sm_status_str(st), sm_status_name(st));
    SM_LOGW(rn->s->id, "failed: %s", detail);
    if (run_finish(rn, rn->s->attempt, "failed", sm_problem_for_status(st), detail, NULL, 0, 0) == 1)
        count_outcome(rn, SM_OUT_FAILED);
}

/* After the core stopped because s->cancel was set. */
static void run_canceled(run *rn)
{
    sm_redis *b = rn->b;
    slot *s = rn->s;
    int why = atomic_load(&s->reason);
    if (why == SM_CANCEL_TIMEOUT) {
        char detail[160];
        snprintf(detail, sizeof detail, "the job ran longer than the server's limit of %.0f s "
                 "(--job-timeout); lower resolution or layers", b->cfg->job_timeout);
        SM_LOGW(s->id, "failed: %s", detail);
        if (run_finish(rn, s->attempt, "failed", SM_PB_TIME_LIMIT, detail, NULL, 0, 0) == 1)
            count_outcome(rn, SM_OUT_FAILED);
    } else if (why == SM_CANCEL_SHUTDOWN) {
        char data[128];
        args a;
        redisReply *r;
        snprintf(data, sizeof data, "{\"id\":\"%s\",\"status\":\"queued\",\"reason\":"
                 "\"node-shutdown\"}", s->id);
        a_eval(&a, lua_requeue, 3);
        a_str(&a, rn->kj);
        a_str(&a, rn->ke);
        a_str(&a, rn->kq);
        a_str(&a, s->attempt);
        a_str(&a, GROUP);
        a_str(&a, s->eid);
        a_str(&a, s->id);
        a_str(&a, data);
        r = ccmd(rn->c, &a);
        SM_LOGI(s->id, "%s: this node shuts down", r && r->type == REDIS_REPLY_INTEGER &&
                r->integer == 1 ? "back in the shared queue" : "left to another node");
        if (r)
            freeReplyObject(r);
    } else if (why == CANCEL_LOST) {
        SM_LOGW(s->id, "stopped: another node has taken the job over");
    } else {
        SM_LOGI(s->id, "canceled (client)");
        if (run_finish(rn, s->attempt, "canceled", SM_PB_CANCELED,
                       "the job was canceled by a DELETE request", NULL, 0, 0) == 1)
            count_outcome(rn, SM_OUT_CANCELED);
    }
}

/* The job's pipeline, from the upload to the stored result. */
static void run_body(run *rn)
{
    sm_redis *b = rn->b;
    slot *s = rn->s;
    sm_read_limits lim;
    sm_draco_sandbox sb;
    sm_report rep;
    sm_mesh *mesh = NULL;
    sm_result *res = NULL;
    sm_params p;
    sm_tet_format fmt = SM_TET_MSH;
    sm_progress pr;
    sm_status st;
    char *diag = NULL;
    double t0, t1;
    args a = {0};
    redisReply *up = NULL, *pj;
    chunk_sink cs;
    sm_sink sink = {chunk_write, &cs};
    int fin;

    sm_report_init(&rep);
    a_str(&a, "HGET");
    a_str(&a, rn->kj);
    a_str(&a, "params");
    pj = ccmd(rn->c, &a);
    sm_params_default(&p);
    if (is_err(pj) || pj->type != REDIS_REPLY_STRING ||
        sm_params_from_json(pj->str, pj->len, &p, &fmt, &rep) != SM_OK) {
        if (pj)
            freeReplyObject(pj);
        if (*rn->c)
            run_fail(rn, "the stored parameters are unreadable", SM_EINTERNAL, &rep);
        return;
    }
    freeReplyObject(pj);
    a.n = 0;
    a_str(&a, "GET");
    a_str(&a, rn->ku);
    up = ccmd(rn->c, &a);
    if (is_err(up) || up->type != REDIS_REPLY_STRING) {
        if (up)
            freeReplyObject(up);
        if (*rn->c)
            run_fail(rn, "the upload is no longer in the shared store", SM_EINTERNAL, &rep);
        return;
    }
    SM_LOGI(s->id, "started on worker %d, attempt %s (%zu input bytes)", s->index, s->attempt,
            up->len);
    sm_worker_limits(b->cfg, &lim);
    sb.max_memory = b->cfg->decode_memory;
    sb.cpu_seconds = b->cfg->decode_cpu;
    run_progress(rn, "decode", 0);
    t0 = sm_util_mono();
    st = sm_upload_decode_safe((const unsigned char *)up->str, up->len, &lim, &sb, &mesh, &rep);
    t1 = sm_util_mono();
    freeReplyObject(up);
    if (st != SM_OK) {
        run_fail(rn, "the mesh could not be decoded", st, &rep);
        goto done;
    }
    run_progress(rn, "decode", 1);
    p.threads = b->threads;
    pr.fn = run_progress;
    pr.ud = rn;
    pr.cancel = &s->cancel;
    st = sm_pipeline_run(mesh, &p, &pr, &res, &rep);
    if (st == SM_ECANCELED || atomic_load(&s->cancel)) {
        run_canceled(rn);
        goto done;
    }
    if (st != SM_OK) {
        run_fail(rn, sm_problem_for_status(st) == SM_PB_MESH ? "the mesh was refused" : "meshing failed",
                 st, &rep);
        goto done;
    }
    sm_diag_add_time(&res->diag, "decode", t1 - t0);
    st = sm_diag_to_json(res, &rep, &p, fmt, 0, &diag);
    if (st != SM_OK) {
        sm_report_init(&rep);
        run_fail(rn, "the diagnostics could not be built", st, &rep);
        goto done;
    }
    memset(&cs, 0, sizeof cs);
    cs.rn = rn;
    cs.cap = b->cfg->max_results_bytes;
    cs.buf = sm_malloc_array(CHUNK, 1);
    if (!cs.buf) {
        run_fail(rn, "the result could not be stored", SM_ENOMEM, &rep);
        goto done;
    }
    st = sm_write_tets(res->tets, fmt, &sink);
    if (st == SM_OK && !cs.over && !cs.failed)
        chunk_flush(&cs);
    sm_free(cs.buf);
    if (cs.over || cs.failed || st != SM_OK) {
        chunks_delete(rn, cs.k);
        if (cs.over) {
            char detail[256];
            snprintf(detail, sizeof detail, "the result needs more than %zu bytes, more than "
                     "the shared result store holds (--max-results-bytes); lower resolution or "
                     "layers", b->cfg->max_results_bytes);
            SM_LOGW(s->id, "failed: %s", detail);
            if (run_finish(rn, s->attempt, "failed", SM_PB_RESULT_LIMIT, detail, NULL, 0, 0) == 1)
                count_outcome(rn, SM_OUT_FAILED);
        } else if (!cs.failed) {
            run_fail(rn, "the result could not be written", st, &rep);
        } else {
            SM_LOGW(s->id, "the result could not be stored in redis; the job stays pending");
        }
        goto done;
    }
    fin = run_finish(rn, s->attempt, "succeeded", SM_PB_INTERNAL, NULL, diag, cs.total, cs.k);
    if (fin == 1) {
        SM_LOGI(s->id, "succeeded: %zu points, %zu tets, %zu bytes in %zu chunks in %.3f s",
                res->tets ? res->tets->np : 0, res->tets ? res->tets->ntet : 0, cs.total, cs.k,
                sm_util_mono() - t0);
        count_outcome(rn, SM_OUT_SUCCEEDED);
        if (*rn->c)
            tick(b, rn->c, s->id, 0);
    } else {
        chunks_delete(rn, cs.k);
        SM_LOGW(s->id, "result discarded: %s", fin == -1 ? "another node has taken the job over"
                : fin == 0 ? "the job ended meanwhile" : "redis unreachable");
    }
done:
    sm_free(diag);
    sm_result_destroy(res);
    sm_mesh_destroy(mesh);
}

static void run_entry(slot *s, redisContext **c, const char *eid, const char *id)
{
    sm_redis *b = s->b;
    run rn;
    args a;
    redisReply *r;
    char w[16];
    long long code;
    memset(&rn, 0, sizeof rn);
    rn.b = b;
    rn.s = s;
    rn.c = c;
    rn.last_f = -1;
    key(b, rn.kj, "job:", id);
    key(b, rn.ke, "ev:", id);
    key(b, rn.ku, "up:", id);
    key(b, rn.kq, "queue", NULL);
    if (!sm_util_is_id(id)) {   /* not ours: drop it */
        a.n = 0;
        a_str(&a, "XACK");
        a_str(&a, rn.kq);
        a_str(&a, GROUP);
        a_str(&a, eid);
        r = ccmd(c, &a);
        if (r)
            freeReplyObject(r);
        return;
    }
    pthread_mutex_lock(&s->mu);
    snprintf(s->id, sizeof s->id, "%s", id);
    snprintf(s->eid, sizeof s->eid, "%s", eid);
    s->attempt[0] = '\0';
    pthread_mutex_unlock(&s->mu);
    if (atomic_load(&b->draining)) {
        a_eval(&a, lua_giveback, 1);
        a_str(&a, rn.kq);
        a_str(&a, GROUP);
        a_str(&a, eid);
        a_str(&a, id);
        r = ccmd(c, &a);
        if (r)
            freeReplyObject(r);
        return;
    }
    snprintf(w, sizeof w, "%d", s->index);
    a_eval(&a, lua_begin, 3);
    a_str(&a, rn.kj);
    a_str(&a, rn.ke);
    a_str(&a, rn.kq);
    a_str(&a, GROUP);
    a_str(&a, eid);
    a_str(&a, b->node);
    a_str(&a, w);
    rn.started = sm_util_wall();
    a_dbl(&a, rn.started);
    a_int(&a, b->cfg->max_attempts);
    r = ccmd(c, &a);
    if (is_err(r) || r->type != REDIS_REPLY_ARRAY || r->elements < 1) {
        if (r)
            freeReplyObject(r);
        return;   /* still pending: taken again later */
    }
    code = r_int(r->element[0]);
    if (code == 1 && r->elements >= 2) {
        snprintf(s->attempt, sizeof s->attempt, "%lld", r_int(r->element[1]));
    } else if (code == 2) {
        char detail[400];
        snprintf(detail, sizeof detail, "the job was started %lld times (--max-attempts %d) "
                 "and each time its node stopped heartbeating before it finished (last: %s); "
                 "it may crash or exhaust the nodes (try a lower resolution)",
                 r_int(r->element[1]), b->cfg->max_attempts,
                 r->elements >= 3 && r->element[2]->type == REDIS_REPLY_STRING
                     ? r->element[2]->str : "?");
        SM_LOGW(id, "failed: %s", detail);
        if (run_finish(&rn, "", "failed", SM_PB_ATTEMPTS, detail, NULL, 0, 0) == 1)
            count_outcome(&rn, SM_OUT_FAILED);
    } else if (code == 3) {
        SM_LOGI(id, "canceled before it started");
        if (run_finish(&rn, "", "canceled", SM_PB_CANCELED,
                       "the job was canceled by a DELETE request", NULL, 0, 0) == 1)
            count_outcome(&rn, SM_OUT_CANCELED);
    }
    freeReplyObject(r);
    if (code != 1)
        return;
    atomic_fetch_add(&b->running, 1);
    pthread_mutex_lock(&s->mu);
    atomic_store(&s->cancel, 0);
    atomic_store(&s->reason, SM_CANCEL_NONE);
    s->deadline = sm_util_mono() + b->cfg->job_timeout;
    s->busy = 1;
    pthread_mutex_unlock(&s->mu);
    run_body(&rn);
    pthread_mutex_lock(&s->mu);
    s->busy = 0;
    pthread_mutex_unlock(&s->mu);
    atomic_fetch_sub(&b->running, 1);
}

/* The next entry for this worker: a stale one (its node stopped heartbeating) first, else a
 * new one (blocking up to BLOCK_MS). 1 with eid/id set, 0 none, -1 Redis trouble. */
static int next_entry(slot *s, redisContext **c, char *eid, size_t eidn, char *id, size_t idn)
{
    sm_redis *b = s->b;
    char kq[KEYLEN];
    args a = {0};
    redisReply *r, *entries = NULL;
    int got = 0;
    key(b, kq, "queue", NULL);
    a_str(&a, "XAUTOCLAIM");
    a_str(&a, kq);
    a_str(&a, GROUP);
    a_str(&a, b->node);
    a_int(&a, b->cfg->claim_timeout * 1000);
    a_str(&a, "0-0");
    a_str(&a, "COUNT");
    a_str(&a, "1");
    r = ccmd(c, &a);
    if (is_err(r)) {
        if (r && strncmp(r->str, "NOGROUP", 7) == 0)
            ensure_group(b, c);
        if (r)
            freeReplyObject(r);
        return -1;
    }
    if (r->type == REDIS_REPLY_ARRAY && r->elements >= 2 &&
        r->element[1]->type == REDIS_REPLY_ARRAY)
        entries = r->element[1];
    if (!entries || entries->elements == 0) {
        freeReplyObject(r);
        if (atomic_load(&b->draining))
            return 0;
        a.n = 0;
        a_str(&a, "XREADGROUP");
        a_str(&a, "GROUP");
        a_str(&a, GROUP);
        a_str(&a, b->node);
        a_str(&a, "COUNT");
        a_str(&a, "1");
        a_str(&a, "BLOCK");
        a_int(&a, BLOCK_MS);
        a_str(&a, "STREAMS");
        a_str(&a, kq);
        a_str(&a, ">");
        r = ccmd(c, &a);
        if (is_err(r)) {
            if (r && strncmp(r->str, "NOGROUP", 7) == 0)
                ensure_group(b, c);
            if (r)
                freeReplyObject(r);
            return -1;
        }
        if (r->type == REDIS_REPLY_ARRAY && r->elements >= 1 && r->element[0]->elements >= 2)
            entries = r->element[0]->element[1];
        else
            entries = NULL;
    } else {
        SM_LOGI(NULL, "claiming a job whose node stopped heartbeating");
    }
    if (entries && entries->elements >= 1) {
        const redisReply *e = entries->element[0];
        if (e->type == REDIS_REPLY_ARRAY && e->elements >= 2 &&
            e->element[0]->type == REDIS_REPLY_STRING) {
            const redisReply *fv = e->element[1];
            snprintf(eid, eidn, "%s", e->element[0]->str);
            snprintf(id, idn, "%s", "");
            for (size_t k = 0; fv->type == REDIS_REPLY_ARRAY && k + 1 < fv->elements; k += 2)
                if (strcmp(fv->element[k]->str, "id") == 0)
                    snprintf(id, idn, "%s", fv->element[k + 1]->str);
            got = 1;
        }
    }
    freeReplyObject(r);
    return got;
}

static void *worker_main(void *arg)
{
    slot *s = arg;
    sm_redis *b = s->b;
    redisContext *c = NULL;
    double backoff = 0.25;
    while (!atomic_load(&b->stop) && !atomic_load(&b->draining)) {
        char eid[48], id[80];
        int got;
        if (!c) {
            c = rconnect(b);
            note_state(b, c != NULL);
            if (!c) {
                nap(backoff);
                backoff = backoff * 2 > 5 ? 5 : backoff * 2;
                continue;
            }
            backoff = 0.25;
            ensure_group(b, &c);
            if (!c)
                continue;
        }
        got = next_entry(s, &c, eid, sizeof eid, id, sizeof id);
        if (got == 1)
            run_entry(s, &c, eid, id);
        else if (got < 0)
            nap(0.25);
    }
    if (c)
        redisFree(c);
    return NULL;
}

/* ---- heartbeat --------------------------------------------------------------------------- */

static void *hb_main(void *arg)
{
    sm_redis *b = arg;
    redisContext *c = NULL;
    double last_tick = 0, last_sweep = 0;
    while (!atomic_load(&b->stop)) {
        nap(HB_PERIOD);
        if (!c) {
            c = rconnect(b);
            if (!c)
                continue;
        }
        for (int i = 0; i < b->nslots && c; i++) {
            slot *s = &b->slots[i];
            char id[SM_ID_LEN + 1], eid[48], attempt[24], kj[KEYLEN], kq[KEYLEN];
            args a;
            redisReply *r;
            int busy, ours = 1, cancel = 0;
            pthread_mutex_lock(&s->mu);
            busy = s->busy;
            memcpy(id, s->id, sizeof id);
            memcpy(eid, s->eid, sizeof eid);
            memcpy(attempt, s->attempt, sizeof attempt);
            if (busy && sm_util_mono() > s->deadline && !atomic_load(&s->cancel)) {
                SM_LOGW(id, "time limit of %.0f s reached, canceling", b->cfg->job_timeout);
                atomic_store(&s->reason, SM_CANCEL_TIMEOUT);
                atomic_store(&s->cancel, 1);
            }
            pthread_mutex_unlock(&s->mu);
            if (!busy)
                continue;
            key(b, kj, "job:", id);
            key(b, kq, "queue", NULL);
            a_eval(&a, lua_heartbeat, 2);
            a_str(&a, kj);
            a_str(&a, kq);
            a_str(&a, GROUP);
            a_str(&a, b->node);
            a_str(&a, eid);
            a_str(&a, attempt);
            a_dbl(&a, sm_util_wall());
            r = ccmd(&c, &a);
            if (r && r->type == REDIS_REPLY_ARRAY && r->elements == 2) {
                ours = r_int(r->element[0]) != 0;
                cancel = r_int(r->element[1]) != 0;
            }
            if (r)
                freeReplyObject(r);
            if (!r)
                break;
            pthread_mutex_lock(&s->mu);
            if (s->busy && strcmp(s->attempt, attempt) == 0 && strcmp(s->id, id) == 0 &&
                !atomic_load(&s->cancel) && (!ours || cancel)) {
                if (cancel)
                    SM_LOGI(id, "cancel requested");
                atomic_store(&s->reason, ours ? SM_CANCEL_CLIENT : CANCEL_LOST);
                atomic_store(&s->cancel, 1);
            }
            pthread_mutex_unlock(&s->mu);
        }
        if (c && sm_util_mono() - last_tick >= 1.0) {
            int sweep = last_tick - last_sweep >= 60;
            last_tick = sm_util_mono();
            if (sweep)
                last_sweep = last_tick;
            tick(b, &c, "", sweep);
        }
    }
    if (c)
        redisFree(c);
    return NULL;
}
