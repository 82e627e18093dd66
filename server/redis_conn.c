/* shelld: the shared job queue and result store on Redis (see backend.h and redis_int.h):
 * connections, their pool and the node's life cycle.
 *
 * Keys (P = --queue-prefix, default "shellmesh:"):
 *   P queue               stream of {id}; consumer group "workers", one consumer per node
 *   P job:ID              hash: status params format input_bytes created started finished
 *                         stage fraction overall cancel attempts node worker heartbeat
 *                         nevents diag error error_kind (the problem's slug) result_bytes
 *                         result_chunks result_attempt
 *   P ev:ID               stream of SSE events, entry id 0-N for event N (type t, data d)
 *   P up:ID               the Draco upload, deleted when the job ends
 *   P res:ID:A:K          chunk K of the shell binary (proto/shellbin.h) written by
 *                         attempt A (CHUNK bytes each; result_bytes in all)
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
#include "redis_int.h"
#include <errno.h>
#include <unistd.h>
#include "../core/alloc.h"
#include "log.h"

/* ---- connections ---------------------------------------------------------------------------- */

redisContext *sm__redis_connect(sm_redis *b)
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

void sm__redis_note(sm_redis *b, int up)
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
redisContext *sm__redis_pool_get(sm_redis *b, int *fresh)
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
    c = sm__redis_connect(b);
    sm__redis_note(b, c != NULL);
    *fresh = 1;
    return c;
}

void sm__redis_pool_put(sm_redis *b, redisContext *c)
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
redisContext *sm__redis_pool_live(sm_redis *b)
{
    int fresh;
    redisContext *c = sm__redis_pool_get(b, &fresh);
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
    c = sm__redis_connect(b);
    sm__redis_note(b, c != NULL);
    return c;
}

/* One command on a pooled connection; a pooled connection that turns out dead (Redis
 * restarted) is replaced once. NULL when Redis is unreachable. */
redisReply *sm__redis_pcmd(sm_redis *b, args *a)
{
    for (int tries = 0; tries < 2; tries++) {
        int fresh;
        redisContext *c = sm__redis_pool_get(b, &fresh);
        redisReply *r;
        if (!c)
            return NULL;
        r = redisCommandArgv(c, a->n, a->v, a->l);
        sm__redis_pool_put(b, c);
        if (r) {
            if (r->type == REDIS_REPLY_ERROR)
                SM_LOGW(NULL, "redis: %s", r->str);
            return r;
        }
        if (fresh) {
            sm__redis_note(b, 0);
            return NULL;
        }
    }
    return NULL;
}

/* One command on a thread's own connection; drops the connection on an I/O error. */
redisReply *sm__redis_ccmd(redisContext **c, args *a)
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

void sm__redis_ensure_group(sm_redis *b, redisContext **c)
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
        if (pthread_create(&b->slots[i].th, NULL, sm__redis_worker_main, &b->slots[i]) != 0) {
            snprintf(err, errn, "cannot start worker threads");
            sm_redis_destroy(b);
            return SM_EINTERNAL;
        }
        b->started++;
    }
    if (pthread_create(&b->hb, NULL, sm__redis_hb_main, b) != 0) {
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


sm_rb_code sm_redis_ping(sm_redis *b)
{
    args a = {0};
    redisReply *r;
    int ok;
    a_str(&a, "PING");
    r = sm__redis_pcmd(b, &a);
    ok = !is_err(r);
    if (r)
        freeReplyObject(r);
    return ok ? SM_RB_OK : SM_RB_DOWN;
}

size_t sm_redis_running(sm_redis *b)
{
    return (size_t)atomic_load(&b->running);
}
