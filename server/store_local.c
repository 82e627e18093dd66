/* shelld: the in-process job store behind store.h: the store of jobs.h (states, SSE
 * history, results in memory), the bounded queue and worker threads of jobq.h running
 * worker.c. Results are kept as meshes, so any format is written per download and previews
 * are rendered from the shell (at most --workers at once). */
#include "store.h"
#include <pthread.h>
#include <semaphore.h>
#include <stdio.h>
#include <string.h>
#include "../core/alloc.h"
#include "../proto/params.h"
#include "../proto/upload.h"
#include "jobq.h"
#include "log.h"
#include "pview.h"
#include "worker.h"

#define RESULT_RING (256 * 1024)

typedef struct local {
    sm_jobstore base;
    const sm_config *cfg;
    sm_store store;
    sm_worker_ctx wctx;
    sm_jobq *q;
    sem_t render_slots;   /* previews rendering at once: --workers */
} local;

static sm_js_code out_of_memory(sm_js_error *e)
{
    return sm__js_fail(e, SM_PB_INTERNAL, "out of memory");
}

/* ---- submit, status, DELETE ------------------------------------------------------------------ */

static sm_js_code l_admit(sm_jobstore *js, sm_js_error *e)
{
    local *l = (local *)js;
    size_t queued = 0;
    sm_jobq_stats(l->q, &queued, NULL);
    if (queued >= (size_t)l->cfg->queue)
        return sm__js_fail(e, SM_PB_QUEUE_FULL, "%zu jobs are waiting (--queue %d); retry "
                           "later", queued, l->cfg->queue);
    return SM_JS_OK;
}

static sm_js_code l_submit(sm_jobstore *js, const sm_js_submit *sub, char id[SM_ID_LEN + 1],
                           sm_js_error *e)
{
    local *l = (local *)js;
    sm_store *s = &l->store;
    sm_job *job = NULL;
    size_t pos = 0;
    sm_status st = sm_job_create(sub->params, sub->format, sub->upload, sub->len, &job);
    if (st != SM_OK)
        return sm__js_fail(e, SM_PB_INTERNAL, "cannot create the job: %s", sm_status_str(st));
    SM_LOGI(job->id, "accepted: %zu bytes, resolution %d, layers %d, format %s%s",
            sub->len - SM_UPLOAD_TAG_LEN, sub->params->resolution, sub->params->layers,
            sm__tet_format_name(sub->format), sub->wait ? ", wait" : "");
    sm_store_insert(s, job);
    sm_job_ref(s, job);   /* the queue's reference */
    st = sm_jobq_push(l->q, job, &pos);
    if (st != SM_OK) {
        SM_LOGI(job->id, "rejected: %s", st == SM_ELIMIT ? "queue full" : "shutting down");
        sm_store_remove(s, job);
        sm_job_unref(s, job);
        sm_job_unref(s, job);
        if (st == SM_ELIMIT)
            return sm__js_fail(e, SM_PB_QUEUE_FULL, "the job queue is full (--queue %d); "
                               "retry later", l->cfg->queue);
        return sm__js_fail(e, SM_PB_DRAINING, "the server is shutting down");
    }
    memcpy(id, job->id, SM_ID_LEN + 1);
    sm_job_unref(s, job);
    return SM_JS_OK;
}

static sm_js_code l_job_json(sm_jobstore *js, const char *id, char **json, sm_js_error *e)
{
    local *l = (local *)js;
    sm_job *job = sm_store_get(&l->store, id);
    if (!job)
        return SM_JS_NOTFOUND;
    *json = sm_job_json(&l->store, job);
    sm_job_unref(&l->store, job);
    return *json ? SM_JS_OK : out_of_memory(e);
}

/* Fills info from job, whose reference info takes (as its pin). */
static void fill_info(local *l, sm_job *job, sm_js_info *info)
{
    size_t n;
    sm_store_lock(&l->store);
    snprintf(info->id, sizeof info->id, "%s", job->id);
    info->state = job->state;
    info->format = job->format;
    info->error_kind = job->error_kind;
    n = job->error_json ? strlen(job->error_json) + 1 : 0;
    /* a failed copy leaves error_json NULL: answered as a job that ended without a result */
    info->error_json = n ? sm_malloc_array(n, 1) : NULL;
    if (info->error_json)
        memcpy(info->error_json, job->error_json, n);
    sm_store_unlock(&l->store);
    info->pin = job;
}

static sm_js_code l_job_info(sm_jobstore *js, const char *id, sm_js_info *info,
                             sm_js_error *e)
{
    local *l = (local *)js;
    sm_job *job = sm_store_get(&l->store, id);
    (void)e;
    if (!job)
        return SM_JS_NOTFOUND;
    fill_info(l, job, info);
    return SM_JS_OK;
}

static void l_info_free(sm_jobstore *js, sm_js_info *info)
{
    local *l = (local *)js;
    sm_free(info->error_json);
    info->error_json = NULL;
    sm_job_unref(&l->store, info->pin);
    info->pin = NULL;
}

/* The job info pins, with a reference of its own. */
static sm_job *pinned(local *l, const sm_js_info *info)
{
    sm_job *job = info->pin;
    sm_job_ref(&l->store, job);
    return job;
}

static sm_js_code l_remove(sm_jobstore *js, const char *id, int *http, sm_js_error *e)
{
    local *l = (local *)js;
    sm_store *s = &l->store;
    sm_job *job = sm_store_get(s, id);
    sm_job_state st;
    (void)e;
    if (!job)
        return SM_JS_NOTFOUND;
    st = sm_job_state_get(s, job);
    if (st == SM_JOB_QUEUED && sm_jobq_remove(l->q, job)) {
        SM_LOGI(job->id, "canceled while queued");
        sm_job_canceled(s, job, SM_CANCEL_CLIENT);
        sm_job_unref(s, job);   /* the queue's reference */
        *http = 200;
    } else if (st == SM_JOB_QUEUED || st == SM_JOB_RUNNING) {
        SM_LOGI(job->id, "cancel requested");
        sm_job_request_cancel(job, SM_CANCEL_CLIENT);
        *http = 202;
    } else {
        SM_LOGI(job->id, "deleted (%s)", sm_job_state_name(st));
        sm_store_remove(s, job);
        *http = 204;
    }
    sm_job_unref(s, job);
    return SM_JS_OK;
}

/* ---- SSE: read straight from the job's history, sleeping on a store waiter ------------------ */

typedef struct local_sse {
    sm_js_stream base;
    local *l;
    sm_job *job;          /* a reference */
    size_t index, offset;
    size_t sent;
    sm_waiter w;
    sm_js_hooks hooks;
} local_sse;

static void sse_wake(sm_waiter *w)
{
    local_sse *e = w->ud;
    e->hooks.wake(e->hooks.ud);
}

static ssize_t sse_read(sm_js_stream *st, char *buf, size_t max, void (*suspend)(void *arg),
                        void *arg)
{
    static const char hb[] = ": heartbeat\n\n";
    local_sse *e = (local_sse *)st;
    sm_store *s = &e->l->store;
    size_t n;
    sm_store_lock(s);
    n = sm_evlog_read(&e->job->events, &e->index, &e->offset, buf, max);
    if (n == 0 && e->w.hb_due && max >= sizeof hb - 1) {
        memcpy(buf, hb, sizeof hb - 1);
        n = sizeof hb - 1;
    }
    if (n > 0) {
        e->w.hb_due = 0;
        e->w.last_write = sm_util_mono();
        sm_store_unlock(s);
        e->sent += n;
        return (ssize_t)n;
    }
    if (e->job->state >= SM_JOB_SUCCEEDED || s->closing) {
        sm_store_unlock(s);
        return -1;
    }
    /* armed and suspended under the lock: a change after the read above wakes us */
    e->w.armed = 1;
    suspend(arg);
    sm_store_unlock(s);
    return 0;
}

static void sse_release(sm_js_stream *st)
{
    local_sse *e = (local_sse *)st;
    sm_js_hooks hooks = e->hooks;
    size_t sent = e->sent;
    sm_store_unwatch(&e->l->store, &e->w);
    sm_job_unref(&e->l->store, e->job);
    sm_free(e);
    hooks.finalize(hooks.ud, sent, SM_OK, "");
}

static sm_js_code l_events(sm_jobstore *js, const sm_js_info *info, const char *last_event_id,
                           const sm_js_hooks *hooks, sm_js_stream **out, sm_js_error *e)
{
    local *l = (local *)js;
    sm_job *job = pinned(l, info);
    local_sse *ev = sm_calloc_array(1, sizeof *ev);
    if (!ev) {
        sm_job_unref(&l->store, job);
        return out_of_memory(e);
    }
    ev->base.read = sse_read;
    ev->base.release = sse_release;
    ev->l = l;
    ev->job = job;
    ev->hooks = *hooks;
    ev->w.wake = sse_wake;
    ev->w.ud = ev;
    ev->w.job = job;
    ev->w.heartbeat = 1;
    ev->w.last_write = sm_util_mono();
    sm_store_lock(&l->store);
    ev->index = sm_evlog_resume_index(last_event_id, job->events.n);
    sm_store_unlock(&l->store);
    sm_store_watch(&l->store, &ev->w);
    *out = &ev->base;
    return SM_JS_OK;
}

/* ---- result and preview: written from the job's meshes by a stream writer ------------------ */

/* What a writer uses; the job's reference keeps its (immutable) result alive. */
typedef struct local_dl {
    sm_store *s;
    sm_job *job;
    sm_pview pv;
} local_dl;

static const char *dl_why(void *ctx)
{
    local_dl *c = ctx;
    return c->pv.rep.error;
}

static void dl_done(void *ctx)
{
    local_dl *c = ctx;
    sm_job_unref(c->s, c->job);
    sm_free(c);
}

/* The job (succeeded, as the caller checked) with its meshes, in a new download context. */
static sm_js_code dl_open(local *l, const sm_js_info *info, int need_tets, local_dl **out,
                          sm_js_error *e)
{
    sm_job *job = pinned(l, info);
    const sm_result *r = job->result;
    local_dl *c;
    *out = NULL;
    if (!r || (need_tets ? !r->tets : (!r->surface && !r->tets))) {
        sm_job_unref(&l->store, job);
        return sm__js_fail(e, SM_PB_INTERNAL, "job %s succeeded without a mesh", job->id);
    }
    c = sm_calloc_array(1, sizeof *c);
    if (!c) {
        sm_job_unref(&l->store, job);
        return out_of_memory(e);
    }
    c->s = &l->store;
    c->job = job;
    sm_report_init(&c->pv.rep);
    *out = c;
    return SM_JS_OK;
}

/* Starts the writer of c->pv (pview.h: the same producer the Redis store runs on the shell
 * it decodes, so both stores write the same bytes). */
static sm_js_code dl_start(local_dl *c, const char *what, const sm_js_hooks *hooks,
                           sm_js_stream **out, sm_js_error *e)
{
    sm_rstream_hooks rh;
    sm__js_rs *w = sm__js_rs_new(hooks, dl_why, dl_done, c, &rh);
    sm_status st;
    if (!w) {
        dl_done(c);
        return out_of_memory(e);
    }
    st = sm_rstream_start_fn(sm_pview_produce, &c->pv, RESULT_RING, &rh, &w->rs);
    if (st != SM_OK) {
        sm__js_rs_free(w);
        dl_done(c);
        return sm__js_fail(e, SM_PB_INTERNAL, "cannot start the %s writer: %s", what,
                           sm_status_str(st));
    }
    *out = &w->base;
    return SM_JS_OK;
}

/* Any format: each download writes the mesh anew. */
static sm_js_code l_result(sm_jobstore *js, const sm_js_info *info, sm_tet_format f,
                           const sm_js_hooks *hooks, sm_js_stream **out, sm_js_error *e)
{
    local_dl *c;
    sm_js_code rc = dl_open((local *)js, info, 1, &c, e);
    if (rc != SM_JS_OK)
        return rc;
    c->pv.tets = c->job->result->tets;
    c->pv.format = f;
    return dl_start(c, "result", hooks, out, e);
}

static sm_js_code l_preview(sm_jobstore *js, const sm_js_info *info, const sm_preview_opts *o,
                            const sm_js_hooks *hooks, sm_js_stream **out, sm_js_error *e)
{
    local *l = (local *)js;
    local_dl *c;
    sm_js_code rc = dl_open(l, info, 0, &c, e);
    if (rc != SM_JS_OK)
        return rc;
    c->pv.surface = c->job->result->surface;
    c->pv.tets = c->job->result->tets;
    c->pv.opts = *o;
    c->pv.slots = &l->render_slots;
    return dl_start(c, "preview", hooks, out, e);
}

/* ---- POST ?wait=true: a store waiter that re-arms until the job is final ------------------- */

typedef struct local_wait {
    sm_js_wait base;
    local *l;
    sm_job *job;   /* a reference */
    sm_waiter w;
    void (*resume)(void *arg);
    void *arg;
} local_wait;

/* Resumes the owner once the job is final or the store closes, else waits for the next
 * change (the store disarms a waiter when it wakes it). */
static void wait_check(local_wait *lw)
{
    sm_store *s = &lw->l->store;
    int done;
    sm_store_lock(s);
    done = lw->job->state >= SM_JOB_SUCCEEDED || s->closing;
    if (!done)
        lw->w.armed = 1;
    sm_store_unlock(s);
    if (done)
        lw->resume(lw->arg);
}

static void wait_wake(sm_waiter *w)
{
    wait_check(w->ud);
}

static sm_js_code l_wait_start(sm_jobstore *js, const char *id, void (*resume)(void *arg),
                               void *arg, sm_js_wait **out, sm_js_error *e)
{
    local *l = (local *)js;
    sm_job *job = sm_store_get(&l->store, id);
    local_wait *lw;
    if (!job)
        return SM_JS_NOTFOUND;
    lw = sm_calloc_array(1, sizeof *lw);
    if (!lw) {
        sm_job_unref(&l->store, job);
        return out_of_memory(e);
    }
    lw->base.store = js;
    lw->l = l;
    lw->job = job;
    lw->resume = resume;
    lw->arg = arg;
    lw->w.wake = wait_wake;
    lw->w.ud = lw;
    lw->w.job = job;
    sm_store_watch(&l->store, &lw->w);
    *out = &lw->base;
    return SM_JS_OK;
}

static void l_wait_arm(sm_js_wait *w)
{
    wait_check((local_wait *)w);
}

/* The job held all along: answered even if it was evicted since it finished. */
static sm_js_code l_wait_end(sm_js_wait *w, sm_js_info *info, sm_js_error *e)
{
    local_wait *lw = (local_wait *)w;
    sm__js_fail(e, SM_PB_DRAINING, "the server shut down before job %s finished", lw->job->id);
    sm_store_unwatch(&lw->l->store, &lw->w);
    if (info)
        fill_info(lw->l, lw->job, info);   /* the wait's reference goes to info */
    else
        sm_job_unref(&lw->l->store, lw->job);
    sm_free(lw);
    return SM_JS_OK;
}

/* ---- /readyz, /metrics, life cycle ---------------------------------------------------------- */

static sm_js_code l_ready(sm_jobstore *js, char *json, size_t n, sm_js_error *e)
{
    local *l = (local *)js;
    size_t queued = 0, running = 0;
    (void)e;
    sm_jobq_stats(l->q, &queued, &running);
    snprintf(json, n, "{\"status\":\"ready\",\"queued\":%zu,\"running\":%zu,\"workers\":%d,"
             "\"queue_capacity\":%d}", queued, running, l->cfg->workers, l->cfg->queue);
    return SM_JS_OK;
}

static void l_gauges(sm_jobstore *js, sm_metrics_gauges *g)
{
    local *l = (local *)js;
    sm_store_stats(&l->store, g->jobs, &g->result_bytes);
    sm_jobq_stats(l->q, &g->queue_depth, &g->workers_busy);
}

static void l_tick(sm_jobstore *js, double now)
{
    local *l = (local *)js;
    sm_store_tick(&l->store, now, l->cfg->heartbeat);
}

/* Queued jobs are canceled (shutdown); running ones go on. */
static void l_drain(sm_jobstore *js)
{
    local *l = (local *)js;
    sm_jobq_close(l->q, sm_worker_drop, &l->wctx);
}

static int l_wait_idle(sm_jobstore *js, double seconds)
{
    return sm_jobq_wait_idle(((local *)js)->q, seconds);
}

static void l_stop_running(sm_jobstore *js)
{
    sm_store *s = &((local *)js)->store;
    SM_LOGW(NULL, "drain timeout: canceling running jobs");
    sm_store_lock(s);
    for (sm_job *j = s->head; j; j = j->next)
        if (j->state == SM_JOB_RUNNING)
            sm_job_request_cancel(j, SM_CANCEL_SHUTDOWN);
    sm_store_unlock(s);
}

static void l_close(sm_jobstore *js)
{
    sm_store_close(&((local *)js)->store);
}

static void l_destroy(sm_jobstore *js)
{
    local *l = (local *)js;
    sm_jobq_destroy(l->q);
    sm_store_destroy(&l->store);
    sem_destroy(&l->render_slots);
    sm_free(l);
}

static const sm_jobstore_ops local_ops = {
    l_admit,     l_submit,   l_job_json, l_job_info,     l_info_free, l_remove,
    l_events,    l_result,   l_preview,  l_wait_start,   l_wait_arm,  l_wait_end,
    l_ready,     l_gauges,   l_tick,     l_drain,        l_wait_idle, l_stop_running,
    l_close,     l_destroy
};

sm_status sm__jobstore_local_create(const sm_config *cfg, sm_metrics *m, int threads,
                                    sm_jobstore **out, char *err, size_t errn)
{
    local *l = sm_calloc_array(1, sizeof *l);
    sm_status st;
    *out = NULL;
    if (!l) {
        snprintf(err, errn, "cannot initialise the job store");
        return SM_ENOMEM;
    }
    l->base.ops = &local_ops;
    l->cfg = cfg;
    if (sem_init(&l->render_slots, 0, cfg->workers > 0 ? (unsigned)cfg->workers : 1) != 0) {
        snprintf(err, errn, "cannot create the preview semaphore");
        sm_free(l);
        return SM_EINTERNAL;
    }
    st = sm_store_init(&l->store, cfg->max_results_bytes, cfg->result_ttl, cfg->job_timeout, m);
    if (st != SM_OK) {
        snprintf(err, errn, "cannot initialise the job store");
        sem_destroy(&l->render_slots);
        sm_free(l);
        return st == SM_EINVAL ? SM_EINTERNAL : st;
    }
    l->wctx.store = &l->store;
    l->wctx.cfg = cfg;
    l->wctx.threads = threads;
    st = sm_jobq_create(cfg->workers, (size_t)cfg->queue, sm_worker_run, &l->wctx, &l->q);
    if (st != SM_OK) {
        snprintf(err, errn, "cannot start %d workers: %s", cfg->workers, sm_status_str(st));
        sm_store_destroy(&l->store);
        sem_destroy(&l->render_slots);
        sm_free(l);
        return st == SM_EINVAL ? SM_EINTERNAL : st;
    }
    *out = &l->base;
    return SM_OK;
}
