/* shelld: one job on a Redis worker (see redis_int.h): the start (fenced by `attempts`),
 * the store's side of the shared runner (runner.h: progress, cancel, failure and the
 * result bytes in chunks), and the end, each one Lua script. */
#include "redis_int.h"
#include <cJSON.h>
#include "../core/alloc.h"
#include "../proto/params.h"
#include "log.h"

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
    redisReply *up;                    /* the upload, until decoded */
    sm__redis_chunks cs;
    int nomem;                         /* no buffer for the chunks */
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
    r = sm__redis_ccmd(rn->c, &a);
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
            *rn->c = sm__redis_connect(b);
            sm__redis_note(b, *rn->c != NULL);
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
            a_str(&a, sm_problem_slug(kind));
            a_str(&a, diag ? diag : "");
            a_str(&a, data);
            a_int(&a, (double)bytes);
            a_int(&a, (double)chunks);
            a_str(&a, GROUP);
            a_str(&a, s->eid);
            a_str(&a, s->id);
            r = sm__redis_ccmd(rn->c, &a);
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

/* ---- the runner's callbacks ----------------------------------------------------------------- */

static void on_decoded(void *ud)
{
    run *rn = ud;
    if (rn->up)
        freeReplyObject(rn->up);
    rn->up = NULL;
}

static void on_fail(void *ud, sm_problem kind, const char *detail)
{
    run *rn = ud;
    if (run_finish(rn, rn->s->attempt, "failed", kind, detail, NULL, 0, 0) == 1)
        count_outcome(rn, SM_OUT_FAILED);
}

/* After the core stopped because s->cancel was set (not by the time limit). */
static void on_stopped(void *ud, int why)
{
    run *rn = ud;
    slot *s = rn->s;
    if (why == SM_CANCEL_SHUTDOWN) {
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
        r = sm__redis_ccmd(rn->c, &a);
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

static int refuse_write(void *ud, const void *p, size_t n)
{
    (void)ud;
    (void)p;
    (void)n;
    return -1;
}

static const sm_sink no_sink = {refuse_write, NULL};

static const sm_sink *on_result_sink(void *ud)
{
    run *rn = ud;
    if (sm__redis_chunks_open(&rn->cs, rn->b, rn->c, rn->s->id, rn->s->attempt) != SM_OK) {
        rn->nomem = 1;
        return &no_sink;
    }
    return &rn->cs.sink;
}

static int on_result_end(void *ud, sm_status wst, sm_problem *kind, char *detail, size_t dn)
{
    run *rn = ud;
    sm__redis_chunks *cs = &rn->cs;
    if (rn->nomem) {
        *kind = sm_problem_for_status(SM_ENOMEM);
        snprintf(detail, dn, "the result could not be stored: %s (%s)", sm_status_str(SM_ENOMEM),
                 sm_status_name(SM_ENOMEM));
        return 1;
    }
    if (wst == SM_OK && !cs->over && !cs->failed)
        sm__redis_chunks_flush(cs);
    if (!cs->over && !cs->failed && wst == SM_OK) {
        sm__redis_chunks_close(cs, 0);
        return 0;
    }
    sm__redis_chunks_close(cs, 1);
    if (cs->over) {
        *kind = SM_PB_RESULT_LIMIT;
        snprintf(detail, dn, "the result needs more than %zu bytes, more than the shared result "
                 "store holds (--max-results-bytes); lower resolution or layers",
                 rn->b->cfg->max_results_bytes);
        return 1;
    }
    if (cs->failed) {
        SM_LOGW(rn->s->id, "the result could not be stored in redis; the job stays pending");
        return 2;
    }
    return 0;   /* the writer's own failure: the runner reports wst */
}

static void on_publish(void *ud, sm_result *res, char *diag, double seconds)
{
    run *rn = ud;
    slot *s = rn->s;
    sm__redis_chunks *cs = &rn->cs;
    int fin = run_finish(rn, s->attempt, "succeeded", SM_PB_INTERNAL, NULL, diag, cs->total,
                         cs->k);
    if (fin == 1) {
        SM_LOGI(s->id, "stored: %zu bytes in %zu chunks, %.3f s after the decode", cs->total,
                cs->k, seconds);
        count_outcome(rn, SM_OUT_SUCCEEDED);
        if (*rn->c)
            sm__redis_tick(rn->b, rn->c, s->id, 0);
    } else {
        sm__redis_chunks_close(cs, 1);
        SM_LOGW(s->id, "result discarded: %s", fin == -1 ? "another node has taken the job over"
                : fin == 0 ? "the job ended meanwhile" : "redis unreachable");
    }
    sm_free(diag);
    sm_result_destroy(res);
}

static const sm_run_ops redis_ops = {
    run_progress, on_decoded, on_fail, on_stopped, on_result_sink, on_result_end, on_publish
};

/* A job that cannot start: what failed, as the runner words a core status. */
static void fail_start(run *rn, const char *what, const sm_report *rep)
{
    char detail[700];
    snprintf(detail, sizeof detail, "%s: %s (%s)", what,
             rep->error[0] ? rep->error : sm_status_str(SM_EINTERNAL),
             sm_status_name(SM_EINTERNAL));
    SM_LOGW(rn->s->id, "failed: %s", detail);
    on_fail(rn, sm_problem_for_status(SM_EINTERNAL), detail);
}

/* The stored parameters and upload, then the shared runner. */
static void run_body(run *rn)
{
    slot *s = rn->s;
    sm_report rep;
    sm_params p;
    sm_tet_format fmt = SM_TET_MSH;
    sm_run_job rj;
    args a = {0};
    redisReply *pj;

    sm_report_init(&rep);
    a_str(&a, "HGET");
    a_str(&a, rn->kj);
    a_str(&a, "params");
    pj = sm__redis_ccmd(rn->c, &a);
    sm_params_default(&p);
    if (is_err(pj) || pj->type != REDIS_REPLY_STRING ||
        sm_params_from_json(pj->str, pj->len, &p, &fmt, &rep) != SM_OK) {
        if (pj)
            freeReplyObject(pj);
        if (*rn->c)
            fail_start(rn, "the stored parameters are unreadable", &rep);
        return;
    }
    freeReplyObject(pj);
    a.n = 0;
    a_str(&a, "GET");
    a_str(&a, rn->ku);
    rn->up = sm__redis_ccmd(rn->c, &a);
    if (is_err(rn->up) || rn->up->type != REDIS_REPLY_STRING) {
        on_decoded(rn);
        if (*rn->c)
            fail_start(rn, "the upload is no longer in the shared store", &rep);
        return;
    }
    SM_LOGI(s->id, "started on worker %d, attempt %s (%zu input bytes)", s->index, s->attempt,
            rn->up->len);
    rj.id = s->id;
    rj.upload = (const unsigned char *)rn->up->str;
    rj.upload_len = rn->up->len;
    rj.params = &p;
    rj.format = fmt;
    rj.cancel = &s->cancel;
    rj.cancel_reason = &s->reason;
    sm_runner_run(rn->b->cfg, rn->b->threads, &rj, &redis_ops, rn);
    on_decoded(rn);
}

void sm__redis_run_entry(slot *s, redisContext **c, const char *eid, const char *id)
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
        r = sm__redis_ccmd(c, &a);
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
        r = sm__redis_ccmd(c, &a);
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
    r = sm__redis_ccmd(c, &a);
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
