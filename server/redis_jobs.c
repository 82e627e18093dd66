/* shelld: the Redis store's jobs as the HTTP side sees them (see redis_int.h): status JSON,
 * state and error, DELETE (cancel or drop), the SSE history stream (P ev:ID, read with
 * XREAD) and POST ?wait=true. */
#include "redis_int.h"
#include <cJSON.h>
#include <errno.h>
#include <semaphore.h>
#include "../core/alloc.h"
#include "../proto/params.h"
#include "log.h"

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
    f->r = sm__redis_pcmd(b, &a);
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

sm_rb_code sm_redis_job_info(sm_redis *b, const char *id, sm_js_info *info)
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
    info->error_kind = sm_problem_from_slug(kind);
    err = jstr(&f, "error");
    if (err && err[0]) {
        info->error_json = sm_malloc_array(strlen(err) + 1, 1);
        if (info->error_json)
            memcpy(info->error_json, err, strlen(err) + 1);
    }
    freeReplyObject(f.r);
    return SM_RB_OK;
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
    a_str(&a, sm_problem_slug(SM_PB_CANCELED));
    a_str(&a, "{\"status\":\"canceled\",\"reason\":\"client\"}");
    a_str(&a, id);
    a_str(&a, b->cfg->queue_prefix);
    r = sm__redis_pcmd(b, &a);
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

/* ---- the SSE history -------------------------------------------------------------------- */

int sm__redis_is_final(const char *s)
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
int sm__redis_write_entries(const redisReply *r, const sm_sink *sink, unsigned long long *after,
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
        if (sm__redis_is_final(t))
            *done = 1;
    }
    return 0;
}

redisReply *sm__redis_xread(redisContext **c, const char *kev, unsigned long long after, int ms)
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
    return sm__redis_ccmd(c, &a);
}

redisReply *sm__redis_hget(redisContext **c, const char *k, const char *field)
{
    args a = {0};
    a_str(&a, "HGET");
    a_str(&a, k);
    a_str(&a, field);
    return sm__redis_ccmd(c, &a);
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
    redisContext *c = sm__redis_pool_live(b);
    sm_status st = SM_OK;
    key(b, kj, "job:", sc->id);
    key(b, ke, "ev:", sc->id);
    if (ms < 1)
        ms = 1;
    while (!done && !atomic_load(&b->closing)) {
        redisReply *r = sm__redis_xread(&c, ke, sc->after, ms);
        if (is_err(r)) {
            st = SM_EIO;
            if (r)
                freeReplyObject(r);
            break;
        }
        if (r->type == REDIS_REPLY_NIL) {
            redisReply *s;
            freeReplyObject(r);
            s = sm__redis_hget(&c, kj, "status");
            if (is_err(s)) {
                st = SM_EIO;
                if (s)
                    freeReplyObject(s);
                break;
            }
            /* gone (expired, deleted) or final with every event read: the end */
            done = s->type != REDIS_REPLY_STRING || sm__redis_is_final(s->str);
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
        if (sm__redis_write_entries(r, sink, &sc->after, &done) != 0)
            st = SM_EIO;
        freeReplyObject(r);
        if (st != SM_OK)
            break;
        last_write = sm_util_mono();
    }
    if (c)
        sm__redis_pool_put(b, c);
    else
        sm__redis_note(b, 0);
    sm_free(sc);
    return st;
}

sm_status sm_redis_events_start(sm_redis *b, const char *id, unsigned long long after,
                                const sm_rstream_hooks *hooks, sm_rstream **out)
{
    return sm__redis_stream_start(b, id, after, NULL, events_produce, hooks, out);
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
            c = sm__redis_pool_live(b);
        if (c) {
            r = sm__redis_hget(&c, kj, "status");
            if (!is_err(r)) {
                bad_since = 0;
                done = r->type != REDIS_REPLY_STRING || sm__redis_is_final(r->str);
            }
            if (r)
                freeReplyObject(r);
            if (done)
                break;
            if (c) {
                r = sm__redis_xread(&c, ke, after, BLOCK_MS);
                if (!is_err(r))
                    sm__redis_write_entries(r, NULL, &after, &done);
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
    sm__redis_pool_put(b, c);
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
