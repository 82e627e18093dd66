/* shelld: the Redis store's shared queue (see redis_int.h): submit, the stream read by the
 * consumer group "workers" (one consumer per node), the worker threads that take entries
 * from it (stale ones first, through XAUTOCLAIM), and the heartbeat thread that keeps this
 * node's entries claimed, enforces --job-timeout and notices cancel requests. */
#include "redis_int.h"
#include "../core/alloc.h"
#include "../proto/params.h"
#include "log.h"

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


/* KEYS job queue; ARGV group consumer eid attempt now. {ours, cancel}. */
static const char lua_heartbeat[] =
    "if redis.call('HGET', KEYS[1], 'attempts') ~= ARGV[4] or\n"
    "   redis.call('HGET', KEYS[1], 'status') ~= 'running' then return {0, 0} end\n"
    "redis.pcall('XCLAIM', KEYS[2], ARGV[1], ARGV[2], 0, ARGV[3], 'JUSTID')\n"
    "redis.call('HSET', KEYS[1], 'heartbeat', ARGV[5])\n"
    "return {1, tonumber(redis.call('HGET', KEYS[1], 'cancel') or '0')}\n";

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
    r = sm__redis_pcmd(b, &a);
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
    r = sm__redis_pcmd(b, &a);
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

/* 1 (reply freed) if a queue read failed; a missing consumer group is created again for the
 * next try. */
static int read_failed(sm_redis *b, redisContext **c, redisReply *r)
{
    if (!is_err(r))
        return 0;
    if (r && strncmp(r->str, "NOGROUP", 7) == 0)
        sm__redis_ensure_group(b, c);
    if (r)
        freeReplyObject(r);
    return 1;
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
    r = sm__redis_ccmd(c, &a);
    if (read_failed(b, c, r))
        return -1;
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
        r = sm__redis_ccmd(c, &a);
        if (read_failed(b, c, r))
            return -1;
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

void *sm__redis_worker_main(void *arg)
{
    slot *s = arg;
    sm_redis *b = s->b;
    redisContext *c = NULL;
    double backoff = 0.25;
    while (!atomic_load(&b->stop) && !atomic_load(&b->draining)) {
        char eid[48], id[80];
        int got;
        if (!c) {
            c = sm__redis_connect(b);
            sm__redis_note(b, c != NULL);
            if (!c) {
                nap(backoff);
                backoff = backoff * 2 > 5 ? 5 : backoff * 2;
                continue;
            }
            backoff = 0.25;
            sm__redis_ensure_group(b, &c);
            if (!c)
                continue;
        }
        got = next_entry(s, &c, eid, sizeof eid, id, sizeof id);
        if (got == 1)
            sm__redis_run_entry(s, &c, eid, id);
        else if (got < 0)
            nap(0.25);
    }
    if (c)
        redisFree(c);
    return NULL;
}

/* ---- heartbeat --------------------------------------------------------------------------- */

void *sm__redis_hb_main(void *arg)
{
    sm_redis *b = arg;
    redisContext *c = NULL;
    double last_tick = 0, last_sweep = 0;
    while (!atomic_load(&b->stop)) {
        nap(HB_PERIOD);
        if (!c) {
            c = sm__redis_connect(b);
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
            r = sm__redis_ccmd(&c, &a);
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
            sm__redis_tick(b, &c, "", sweep);
        }
    }
    if (c)
        redisFree(c);
    return NULL;
}
