/* shelld: the shared job store on Redis (backend.h, server/redis_*.c) behind store.h. It
 * keeps a job's shell as bytes (proto/shellbin.h); each download decodes it and writes the
 * asked format or renders the cut view with the producer the in-process store uses
 * (pview.h), so both answer with the same bytes. Redis unreachable is 503
 * queue-unavailable. */
#include "store.h"
#include <semaphore.h>
#include <stdatomic.h>
#include <stdio.h>
#include <string.h>
#include "../core/alloc.h"
#include "../proto/params.h"
#include "../proto/upload.h"
#include "backend.h"
#include "log.h"

typedef struct shared {
    sm_jobstore base;
    const sm_config *cfg;
    sm_metrics *m;
    sm_redis *b;
    atomic_int draining;   /* the node shuts down: an unfinished wait says so */
    sem_t render_slots;    /* previews rendering at once on this node: --workers */
} shared;

static sm_js_code down(shared *r, sm_js_error *e)
{
    return sm__js_fail(e, SM_PB_QUEUE_DOWN, "the shared job queue (%s) is unreachable; "
                       "retry shortly", r->cfg->queue_url);
}

static sm_js_code answer(shared *r, sm_rb_code rc, sm_js_error *e)
{
    switch (rc) {
    case SM_RB_OK: return SM_JS_OK;
    case SM_RB_NOTFOUND: return SM_JS_NOTFOUND;
    case SM_RB_NOMEM: return sm__js_fail(e, SM_PB_INTERNAL, "out of memory");
    default: return down(r, e);
    }
}

static sm_js_code full(shared *r, size_t waiting, sm_js_error *e)
{
    return sm__js_fail(e, SM_PB_QUEUE_FULL, "%zu jobs are waiting in the shared queue "
                       "(--queue %d); retry later", waiting, r->cfg->queue);
}

/* ---- submit, status, DELETE ------------------------------------------------------------------ */

/* Refused before the upload; the submit script checks again. */
static sm_js_code r_admit(sm_jobstore *js, sm_js_error *e)
{
    shared *r = (shared *)js;
    size_t queued = 0;
    if (sm_redis_waiting(r->b, &queued) != SM_RB_OK)
        return down(r, e);
    if (queued >= (size_t)r->cfg->queue)
        return full(r, queued, e);
    return SM_JS_OK;
}

static sm_js_code r_submit(sm_jobstore *js, const sm_js_submit *sub, char id[SM_ID_LEN + 1],
                           sm_js_error *e)
{
    shared *r = (shared *)js;
    size_t pos = 0, waiting = 0;
    sm_rb_code rc = sm_redis_submit(r->b, sub->params, sub->format, sub->upload, sub->len, id,
                                    &pos, &waiting);
    sm_free(sub->upload);
    if (rc == SM_RB_FULL)
        return full(r, waiting, e);
    if (rc != SM_RB_OK)
        return answer(r, rc, e);
    SM_LOGI(id, "accepted into the shared queue (place %zu): %zu bytes, resolution %d, "
            "layers %d, format %s%s", pos, sub->len - SM_UPLOAD_TAG_LEN,
            sub->params->resolution, sub->params->layers, sm__tet_format_name(sub->format),
            sub->wait ? ", wait" : "");
    return SM_JS_OK;
}

static sm_js_code r_job_json(sm_jobstore *js, const char *id, char **json, sm_js_error *e)
{
    shared *r = (shared *)js;
    return answer(r, sm_redis_job_json(r->b, id, json), e);
}

static sm_js_code r_job_info(sm_jobstore *js, const char *id, sm_js_info *info,
                             sm_js_error *e)
{
    shared *r = (shared *)js;
    return answer(r, sm_redis_job_info(r->b, id, info), e);
}

static void r_info_free(sm_jobstore *js, sm_js_info *info)
{
    (void)js;
    sm_free(info->error_json);
    info->error_json = NULL;
}

static sm_js_code r_remove(sm_jobstore *js, const char *id, int *http, sm_js_error *e)
{
    shared *r = (shared *)js;
    sm_rb_code rc = sm_redis_delete(r->b, id, http);
    if (rc != SM_RB_OK)
        return answer(r, rc, e);
    SM_LOGI(id, "%s", *http == 200 ? "canceled while queued" : *http == 202
            ? "cancel requested (the job's node stops it)" : "deleted");
    if (*http == 200)   /* as the in-process store counts a queued job's cancel */
        sm_metrics_job_done(r->m, SM_OUT_CANCELED, 0);
    return SM_JS_OK;
}

/* ---- streams: each has a writer thread with its own Redis connection ------------------------ */

static sm_js_code started(sm__js_rs *w, sm_status st, const char *what, sm_js_stream **out,
                          sm_js_error *e)
{
    if (st != SM_OK) {
        sm__js_rs_free(w);
        return sm__js_fail(e, SM_PB_INTERNAL, "cannot start the %s writer: %s", what,
                           sm_status_str(st));
    }
    *out = &w->base;
    return SM_JS_OK;
}

static sm_js_code r_events(sm_jobstore *js, const sm_js_info *info, const char *last_event_id,
                           const sm_js_hooks *hooks, sm_js_stream **out, sm_js_error *e)
{
    shared *r = (shared *)js;
    sm_rstream_hooks rh;
    sm__js_rs *w = sm__js_rs_new(hooks, NULL, NULL, NULL, &rh);
    if (!w)
        return sm__js_fail(e, SM_PB_INTERNAL, "out of memory");
    return started(w, sm_redis_events_start(r->b, info->id,
                                            sm_evlog_resume_index(last_event_id, (size_t)-1),
                                            &rh, &w->rs),
                   "event stream", out, e);
}

/* result and preview: the sm_pview the writer thread fills with the decoded shell, holding
 * why it failed until the stream ends. */
static const char *dl_why(void *ctx)
{
    return ((sm_pview *)ctx)->rep.error;
}

static void dl_done(void *ctx)
{
    sm_free(ctx);
}

static sm_pview *dl_new(void)
{
    sm_pview *v = sm_calloc_array(1, sizeof *v);
    if (v)
        sm_report_init(&v->rep);
    return v;
}

static sm_js_code dl_start(shared *r, const sm_js_info *info, sm_pview *v, const char *what,
                           const sm_js_hooks *hooks, sm_js_stream **out, sm_js_error *e)
{
    sm_rstream_hooks rh;
    sm__js_rs *w = sm__js_rs_new(hooks, dl_why, dl_done, v, &rh);
    sm_status st;
    if (!w) {
        sm_free(v);
        return sm__js_fail(e, SM_PB_INTERNAL, "out of memory");
    }
    st = sm_redis_shell_start(r->b, info->id, v, &rh, &w->rs);
    if (st != SM_OK)
        sm_free(v);   /* the stream did not start: done is not called */
    return started(w, st, what, out, e);
}

/* Any format, written from the decoded shell per download. */
static sm_js_code r_result(sm_jobstore *js, const sm_js_info *info, sm_tet_format f,
                           const sm_js_hooks *hooks, sm_js_stream **out, sm_js_error *e)
{
    sm_pview *v = dl_new();
    if (!v)
        return sm__js_fail(e, SM_PB_INTERNAL, "out of memory");
    v->format = f;
    return dl_start((shared *)js, info, v, "result", hooks, out, e);
}

static sm_js_code r_preview(sm_jobstore *js, const sm_js_info *info, const sm_preview_opts *o,
                            const sm_js_hooks *hooks, sm_js_stream **out, sm_js_error *e)
{
    shared *r = (shared *)js;
    sm_pview *v = dl_new();
    if (!v)
        return sm__js_fail(e, SM_PB_INTERNAL, "out of memory");
    v->opts = *o;
    v->slots = &r->render_slots;
    return dl_start(r, info, v, "preview", hooks, out, e);
}

/* ---- POST ?wait=true: a thread watching the job in Redis -------------------------------------- */

typedef struct shared_wait {
    sm_js_wait base;
    sm_redis_wait *rw;
    char id[SM_ID_LEN + 1];
} shared_wait;

static sm_js_code r_wait_start(sm_jobstore *js, const char *id, void (*resume)(void *arg),
                               void *arg, sm_js_wait **out, sm_js_error *e)
{
    shared *r = (shared *)js;
    shared_wait *sw = sm_calloc_array(1, sizeof *sw);
    if (!sw)
        return sm__js_fail(e, SM_PB_INTERNAL, "out of memory");
    sw->base.store = js;
    snprintf(sw->id, sizeof sw->id, "%s", id);
    if (sm_redis_wait_start(r->b, id, resume, arg, &sw->rw) != SM_OK) {
        sm_free(sw);
        return sm__js_fail(e, SM_PB_INTERNAL, "cannot wait for job %s (no thread); poll "
                           "/jobs/%s", id, id);
    }
    *out = &sw->base;
    return SM_JS_OK;
}

static void r_wait_arm(sm_js_wait *w)
{
    sm_redis_wait_arm(((shared_wait *)w)->rw);
}

/* The watcher ends at a final state, at shutdown, or when Redis stayed away. */
static sm_js_code r_wait_end(sm_js_wait *w, sm_js_info *info, sm_js_error *e)
{
    shared_wait *sw = (shared_wait *)w;
    shared *r = (shared *)w->store;
    sm_js_code rc = SM_JS_OK;
    sm_redis_wait_end(sw->rw);
    if (info) {
        rc = r_job_info(w->store, sw->id, info, e);
        snprintf(info->id, sizeof info->id, "%s", sw->id);
    }
    if (rc == SM_JS_OK && atomic_load(&r->draining))
        sm__js_fail(e, SM_PB_DRAINING, "the server shut down before job %s finished (the job "
                    "goes on in the shared queue: GET /jobs/%s on another node)", sw->id,
                    sw->id);
    else if (rc == SM_JS_OK)
        down(r, e);
    sm_free(sw);
    return rc;
}

/* ---- /readyz, /metrics, life cycle ---------------------------------------------------------- */

static sm_js_code r_ready(sm_jobstore *js, char *json, size_t n, sm_js_error *e)
{
    shared *r = (shared *)js;
    size_t queued = 0;
    if (sm_redis_ping(r->b) != SM_RB_OK || sm_redis_waiting(r->b, &queued) != SM_RB_OK)
        return down(r, e);
    snprintf(json, n, "{\"status\":\"ready\",\"queue\":\"redis\",\"queued\":%zu,"
             "\"running\":%zu,\"workers\":%d,\"queue_capacity\":%d}", queued,
             sm_redis_running(r->b), r->cfg->workers, r->cfg->queue);
    return SM_JS_OK;
}

/* The shared queue's depth and stored results; this node's busy workers. Redis away: the
 * gauges it would give stay 0. */
static void r_gauges(sm_jobstore *js, sm_metrics_gauges *g)
{
    shared *r = (shared *)js;
    sm_redis_waiting(r->b, &g->queue_depth);
    sm_redis_stored(r->b, &g->jobs[SM_JOB_SUCCEEDED], &g->result_bytes);
    g->workers_busy = sm_redis_running(r->b);
    g->jobs[SM_JOB_RUNNING] = g->workers_busy;
}

/* Deadlines, expiry and heartbeats run on the store's own threads. */
static void r_tick(sm_jobstore *js, double now)
{
    (void)js;
    (void)now;
}

/* Queued jobs stay in the shared queue for the other nodes; running ones may finish. */
static void r_drain(sm_jobstore *js)
{
    shared *r = (shared *)js;
    atomic_store(&r->draining, 1);
    sm_redis_drain(r->b);
}

static int r_wait_idle(sm_jobstore *js, double seconds)
{
    return sm_redis_wait_idle(((shared *)js)->b, seconds);
}

static void r_stop_running(sm_jobstore *js)
{
    SM_LOGW(NULL, "drain timeout: handing running jobs back to the shared queue");
    sm_redis_requeue_running(((shared *)js)->b);
}

static void r_close(sm_jobstore *js)
{
    shared *r = (shared *)js;
    atomic_store(&r->draining, 1);
    sm_redis_close(r->b);
}

static void r_destroy(sm_jobstore *js)
{
    shared *r = (shared *)js;
    sm_redis_destroy(r->b);
    sem_destroy(&r->render_slots);
    sm_free(r);
}

static const sm_jobstore_ops shared_ops = {
    r_admit,     r_submit,   r_job_json, r_job_info,     r_info_free, r_remove,
    r_events,    r_result,   r_preview,  r_wait_start,   r_wait_arm,  r_wait_end,
    r_ready,     r_gauges,   r_tick,     r_drain,        r_wait_idle, r_stop_running,
    r_close,     r_destroy
};

sm_status sm__jobstore_redis_create(const sm_config *cfg, sm_metrics *m, int threads,
                                    sm_jobstore **out, char *err, size_t errn)
{
    shared *r = sm_calloc_array(1, sizeof *r);
    sm_status st;
    *out = NULL;
    if (!r) {
        snprintf(err, errn, "out of memory");
        return SM_ENOMEM;
    }
    r->base.ops = &shared_ops;
    r->cfg = cfg;
    r->m = m;
    atomic_init(&r->draining, 0);
    if (sem_init(&r->render_slots, 0, cfg->workers > 0 ? (unsigned)cfg->workers : 1) != 0) {
        snprintf(err, errn, "cannot create the preview semaphore");
        sm_free(r);
        return SM_EINTERNAL;
    }
    st = sm_redis_create(cfg, m, threads, &r->b, err, errn);
    if (st != SM_OK) {
        sem_destroy(&r->render_slots);
        sm_free(r);
        return st;
    }
    *out = &r->base;
    return SM_OK;
}
