/* shelld: the job store interface (see store.h): the choice of implementation, the calls
 * through its table, and the pieces both implementations share. */
#include "store.h"
#include <stdarg.h>
#include <stdio.h>
#include <string.h>
#include "../core/alloc.h"

sm_status sm_jobstore_create(const sm_config *cfg, sm_metrics *m, int threads,
                             sm_jobstore **out, char *err, size_t errn)
{
    *out = NULL;
    if (cfg->queue_url[0])
        return sm__jobstore_redis_create(cfg, m, threads, out, err, errn);
    return sm__jobstore_local_create(cfg, m, threads, out, err, errn);
}

void sm_jobstore_tick(sm_jobstore *s, double now)
{
    s->ops->tick(s, now);
}

void sm_jobstore_drain(sm_jobstore *s)
{
    s->ops->drain(s);
}

int sm_jobstore_wait_idle(sm_jobstore *s, double seconds)
{
    return s->ops->wait_idle(s, seconds);
}

void sm_jobstore_stop_running(sm_jobstore *s)
{
    s->ops->stop_running(s);
}

void sm_jobstore_close(sm_jobstore *s)
{
    s->ops->close(s);
}

void sm_jobstore_destroy(sm_jobstore *s)
{
    if (s)
        s->ops->destroy(s);
}

sm_js_code sm_jobstore_admit(sm_jobstore *s, sm_js_error *e)
{
    return s->ops->admit(s, e);
}

sm_js_code sm_jobstore_submit(sm_jobstore *s, const sm_js_submit *sub, char id[SM_ID_LEN + 1],
                              sm_js_error *e)
{
    id[0] = '\0';
    return s->ops->submit(s, sub, id, e);
}

sm_js_code sm_jobstore_job_json(sm_jobstore *s, const char *id, char **json, sm_js_error *e)
{
    *json = NULL;
    if (!sm_util_is_id(id))
        return SM_JS_NOTFOUND;
    return s->ops->job_json(s, id, json, e);
}

sm_js_code sm_jobstore_job_info(sm_jobstore *s, const char *id, sm_js_info *info,
                                sm_js_error *e)
{
    sm_js_code rc;
    memset(info, 0, sizeof *info);
    if (!sm_util_is_id(id))
        return SM_JS_NOTFOUND;
    rc = s->ops->job_info(s, id, info, e);
    snprintf(info->id, sizeof info->id, "%s", id);
    return rc;
}

void sm_jobstore_info_free(sm_jobstore *s, sm_js_info *info)
{
    if (info)
        s->ops->info_free(s, info);
}

sm_js_code sm_jobstore_remove(sm_jobstore *s, const char *id, int *http, sm_js_error *e)
{
    if (!sm_util_is_id(id))
        return SM_JS_NOTFOUND;
    return s->ops->remove(s, id, http, e);
}

sm_js_code sm_jobstore_events(sm_jobstore *s, const sm_js_info *info,
                              const char *last_event_id, const sm_js_hooks *hooks,
                              sm_js_stream **out, sm_js_error *e)
{
    *out = NULL;
    return s->ops->events(s, info, last_event_id, hooks, out, e);
}

sm_js_code sm_jobstore_result(sm_jobstore *s, const sm_js_info *info, sm_tet_format f,
                              const sm_js_hooks *hooks, sm_js_stream **out, sm_js_error *e)
{
    *out = NULL;
    return s->ops->result(s, info, f, hooks, out, e);
}

sm_js_code sm_jobstore_preview(sm_jobstore *s, const sm_js_info *info,
                               const sm_preview_opts *o, const sm_js_hooks *hooks,
                               sm_js_stream **out, sm_js_error *e)
{
    *out = NULL;
    return s->ops->preview(s, info, o, hooks, out, e);
}

sm_js_code sm_jobstore_wait_start(sm_jobstore *s, const char *id, void (*resume)(void *arg),
                                  void *arg, sm_js_wait **out, sm_js_error *e)
{
    *out = NULL;
    return s->ops->wait_start(s, id, resume, arg, out, e);
}

void sm_jobstore_wait_arm(sm_js_wait *w)
{
    w->store->ops->wait_arm(w);
}

sm_js_code sm_jobstore_wait_end(sm_js_wait *w, sm_js_info *info, sm_js_error *e)
{
    if (info)
        memset(info, 0, sizeof *info);
    if (!w)
        return sm__js_fail(e, SM_PB_INTERNAL, "no job is waited for");
    return w->store->ops->wait_end(w, info, e);
}

sm_js_code sm_jobstore_ready(sm_jobstore *s, char *json, size_t n, sm_js_error *e)
{
    return s->ops->ready(s, json, n, e);
}

void sm_jobstore_gauges(sm_jobstore *s, sm_metrics_gauges *g)
{
    s->ops->gauges(s, g);
}

/* ---- shared by the implementations ---------------------------------------------------------- */

sm_js_code sm__js_fail(sm_js_error *e, sm_problem kind, const char *fmt, ...)
{
    va_list ap;
    e->kind = kind;
    va_start(ap, fmt);
    vsnprintf(e->detail, sizeof e->detail, fmt, ap);
    va_end(ap);
    return SM_JS_ERROR;
}

static ssize_t rs_read(sm_js_stream *st, char *buf, size_t max, void (*suspend)(void *arg),
                       void *arg)
{
    sm__js_rs *w = (sm__js_rs *)st;
    return sm_rstream_read(w->rs, buf, max, suspend, arg);
}

static void rs_release(sm_js_stream *st)
{
    sm__js_rs *w = (sm__js_rs *)st;
    sm_rstream_release(w->rs);   /* finalize (below) frees w once the writer stops */
}

static void rs_wake(void *ud)
{
    sm__js_rs *w = ud;
    w->hooks.wake(w->hooks.ud);
}

/* The store lets go of the job first (done), then the caller hears of the end: it may count
 * the stream closed, after which the store may be destroyed. */
static void rs_finalize(void *ud, size_t sent, sm_status st)
{
    sm__js_rs *w = ud;
    sm_js_hooks hooks = w->hooks;
    char why[512] = "";
    if (w->why) {
        const char *y = w->why(w->ctx);
        snprintf(why, sizeof why, "%s", y ? y : "");
    }
    if (w->done)
        w->done(w->ctx);
    sm_free(w);
    hooks.finalize(hooks.ud, sent, st, why);
}

sm__js_rs *sm__js_rs_new(const sm_js_hooks *hooks, const char *(*why)(void *ctx),
                         void (*done)(void *ctx), void *ctx, sm_rstream_hooks *rh)
{
    sm__js_rs *w = sm_calloc_array(1, sizeof *w);
    if (!w)
        return NULL;
    w->base.read = rs_read;
    w->base.release = rs_release;
    w->hooks = *hooks;
    w->why = why;
    w->done = done;
    w->ctx = ctx;
    rh->wake = rs_wake;
    rh->finalize = rs_finalize;
    rh->ud = w;
    return w;
}

void sm__js_rs_free(sm__js_rs *w)
{
    sm_free(w);
}
