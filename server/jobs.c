/* shelld: job life cycle and store (see jobs.h). Functions that change a job collect the
 * waiters to wake and the jobs to free under the lock and act on them after unlocking. */
#include "jobs.h"
#include <cJSON.h>
#include <math.h>
#include <stdio.h>
#include <string.h>
#include "../core/alloc.h"
#include "../proto/params.h"
#include "log.h"

/* Stages in the order the worker and core/pipeline.c report them (validate runs inside
 * shell), for the overall progress estimate. */
static const char *const stage_order[] = {"decode",  "repair", "preprocess", "sdf",
                                          "aof",     "smooth", "extrude",    "shell",
                                          "validate", "weld",  "diagnostics"};
#define NSTAGES (sizeof stage_order / sizeof stage_order[0])

const char *sm_job_state_name(sm_job_state st)
{
    static const char *const n[] = {"queued", "running", "succeeded", "failed", "canceled"};
    return (unsigned)st < 5 ? n[st] : "unknown";
}

/* Seconds rounded to microseconds, so JSON shows 0.012345 rather than 17 digits. */
static double usec(double s)
{
    return floor(s * 1e6 + 0.5) / 1e6;
}

static unsigned hash_id(const char *id)
{
    unsigned h = 2166136261u;
    for (; *id; id++)
        h = (h ^ (unsigned char)*id) * 16777619u;
    return h % SM_STORE_BUCKETS;
}

static size_t result_size(const sm_result *r)
{
    size_t b = sizeof *r;
    if (!r)
        return 0;
    if (r->tets)
        b += r->tets->np * 24 + r->tets->ntet * 24;
    if (r->surface)
        b += r->surface->nv * 24 + r->surface->nt * 12;
    if (r->inner)
        b += r->inner->nv * 24 + r->inner->nt * 12;
    if (r->traces && r->traces->off)
        b += (r->traces->nv + 1) * sizeof(size_t) + r->traces->off[r->traces->nv] * 12;
    return b;
}

static void job_free(sm_job *j)
{
    if (!j)
        return;
    sm_evlog_free(&j->events);
    sm_result_destroy(j->result);
    sm_free(j->diag_json);
    sm_free(j->error_json);
    sm_free(j->upload);
    sm_free(j);
}

sm_status sm_store_init(sm_store *s, size_t max_result_bytes, double ttl, double job_timeout,
                        sm_metrics *metrics)
{
    memset(s, 0, sizeof *s);
    if (pthread_mutex_init(&s->mu, NULL) != 0)
        return SM_EINTERNAL;
    s->max_result_bytes = max_result_bytes;
    s->ttl = ttl;
    s->job_timeout = job_timeout;
    s->metrics = metrics;
    return SM_OK;
}

void sm_store_destroy(sm_store *s)
{
    sm_job *j = s->head;
    while (j) {
        sm_job *next = j->next;
        if (--j->refs == 0)
            job_free(j);
        j = next;
    }
    pthread_mutex_destroy(&s->mu);
    memset(s, 0, sizeof *s);
}

void sm_store_lock(sm_store *s)
{
    pthread_mutex_lock(&s->mu);
}

void sm_store_unlock(sm_store *s)
{
    pthread_mutex_unlock(&s->mu);
}

sm_status sm_job_create(const sm_params *p, sm_tet_format fmt, unsigned char *upload,
                        size_t n, sm_job **out)
{
    sm_job *j;
    *out = NULL;
    j = sm_calloc_array(1, sizeof *j);
    if (!j) {
        sm_free(upload);
        return SM_ENOMEM;
    }
    if (sm_util_random_id(j->id) != 0) {
        sm_free(upload);
        sm_free(j);
        return SM_EINTERNAL;
    }
    j->params = *p;
    j->format = fmt;
    j->upload = upload;
    j->upload_len = n;
    j->input_bytes = n;
    j->refs = 1;
    j->state = SM_JOB_QUEUED;
    j->worker = -1;
    j->created_wall = sm_util_wall();
    j->created = sm_util_mono();
    j->last_progress_f = -1;
    atomic_init(&j->cancel, 0);
    atomic_init(&j->cancel_reason, SM_CANCEL_NONE);
    sm_evlog_init(&j->events);
    *out = j;
    return SM_OK;
}

/* ---- under the lock ------------------------------------------------------------------ */

static sm_waiter *collect(sm_store *s, const sm_job *job, int all)
{
    sm_waiter *batch = NULL;
    for (sm_waiter *w = s->waiters; w; w = w->next) {
        if (w->armed && (all || w->job == job)) {
            w->armed = 0;
            w->wnext = batch;
            batch = w;
        }
    }
    return batch;
}

static void wake_all(sm_waiter *batch)
{
    while (batch) {
        sm_waiter *next = batch->wnext;
        batch->wake(batch);
        batch = next;
    }
}

/* Appends an event built from a cJSON object (consumed). Allocation failures lose the event
 * (logged): the state itself is still updated by the caller. */
static void emit(sm_job *j, const char *type, cJSON *data)
{
    char *s = data ? cJSON_PrintUnformatted(data) : NULL;
    if (!s || sm_evlog_append(&j->events, type, s) != SM_OK)
        SM_LOGE(j->id, "out of memory recording event %s", type);
    if (s)
        cJSON_free(s);
    cJSON_Delete(data);
}

static void emit_raw(sm_job *j, const char *type, const char *json)
{
    if (sm_evlog_append(&j->events, type, json) != SM_OK)
        SM_LOGE(j->id, "out of memory recording event %s", type);
}

static void unlist(sm_store *s, sm_job *j, sm_job **to_free)
{
    sm_job **pp = &s->bucket[hash_id(j->id)];
    if (!j->listed)
        return;
    while (*pp && *pp != j)
        pp = &(*pp)->hnext;
    if (*pp)
        *pp = j->hnext;
    if (j->prev)
        j->prev->next = j->next;
    else
        s->head = j->next;
    if (j->next)
        j->next->prev = j->prev;
    else
        s->tail = j->prev;
    j->prev = j->next = j->hnext = NULL;
    j->listed = 0;
    s->count[j->state]--;
    s->result_bytes -= j->result_bytes;
    if (--j->refs == 0) {
        j->next = *to_free;
        *to_free = j;
    }
}

static void free_list(sm_job *j)
{
    while (j) {
        sm_job *next = j->next;
        job_free(j);
        j = next;
    }
}

static void set_state(sm_store *s, sm_job *j, sm_job_state st)
{
    if (j->listed) {
        s->count[j->state]--;
        s->count[st]++;
    }
    j->state = st;
}

static void finish(sm_store *s, sm_job *j, sm_job_state st, sm_outcome o)
{
    double now = sm_util_mono();
    set_state(s, j, st);
    j->finished = now;
    if (s->metrics)
        sm_metrics_job_done(s->metrics, o, j->started > 0 ? now - j->started : 0);
}

/* Evicts the oldest finished results until the store fits its cap; keeps `keep`. Also caps
 * the number of finished jobs kept. */
static void evict(sm_store *s, const sm_job *keep, sm_job **to_free)
{
    size_t finished = s->count[SM_JOB_SUCCEEDED] + s->count[SM_JOB_FAILED] +
                      s->count[SM_JOB_CANCELED];
    sm_job *j = s->head;
    while (j && (s->result_bytes > s->max_result_bytes || finished > SM_STORE_MAX_FINISHED)) {
        sm_job *next = j->next;
        if (j != keep && j->state >= SM_JOB_SUCCEEDED &&
            (j->result_bytes > 0 || finished > SM_STORE_MAX_FINISHED)) {
            SM_LOGI(j->id, "evicted (result store holds %zu of %zu bytes)", s->result_bytes,
                    s->max_result_bytes);
            unlist(s, j, to_free);
            finished--;
        }
        j = next;
    }
}

/* ---- public ---------------------------------------------------------------------------- */

void sm_store_insert(sm_store *s, sm_job *job)
{
    cJSON *d = cJSON_CreateObject();
    unsigned h = hash_id(job->id);
    if (d) {
        cJSON_AddStringToObject(d, "id", job->id);
        cJSON_AddStringToObject(d, "status", "queued");
    }
    pthread_mutex_lock(&s->mu);
    job->refs++;
    job->listed = 1;
    job->hnext = s->bucket[h];
    s->bucket[h] = job;
    job->prev = s->tail;
    job->next = NULL;
    if (s->tail)
        s->tail->next = job;
    else
        s->head = job;
    s->tail = job;
    s->count[job->state]++;
    emit(job, "queued", d);
    pthread_mutex_unlock(&s->mu);
}

void sm_store_remove(sm_store *s, sm_job *job)
{
    sm_job *to_free = NULL;
    pthread_mutex_lock(&s->mu);
    unlist(s, job, &to_free);
    pthread_mutex_unlock(&s->mu);
    free_list(to_free);
}

sm_job *sm_store_get(sm_store *s, const char *id)
{
    sm_job *j;
    if (!sm_util_is_id(id))
        return NULL;
    pthread_mutex_lock(&s->mu);
    for (j = s->bucket[hash_id(id)]; j; j = j->hnext)
        if (strcmp(j->id, id) == 0)
            break;
    if (j)
        j->refs++;
    pthread_mutex_unlock(&s->mu);
    return j;
}

void sm_job_ref(sm_store *s, sm_job *job)
{
    pthread_mutex_lock(&s->mu);
    job->refs++;
    pthread_mutex_unlock(&s->mu);
}

void sm_job_unref(sm_store *s, sm_job *job)
{
    int last;
    if (!job)
        return;
    pthread_mutex_lock(&s->mu);
    last = --job->refs == 0;
    pthread_mutex_unlock(&s->mu);
    if (last)
        job_free(job);
}

int sm_job_begin(sm_store *s, sm_job *job, int worker)
{
    cJSON *d;
    sm_waiter *batch;
    int ok;
    if (atomic_load(&job->cancel)) {
        sm_job_canceled(s, job, (sm_cancel_reason)atomic_load(&job->cancel_reason));
        return 0;
    }
    d = cJSON_CreateObject();
    pthread_mutex_lock(&s->mu);
    ok = job->state == SM_JOB_QUEUED;
    if (ok) {
        set_state(s, job, SM_JOB_RUNNING);
        job->started = sm_util_mono();
        job->deadline = job->started + s->job_timeout;
        job->worker = worker;
        if (d) {
            cJSON_AddStringToObject(d, "status", "running");
            cJSON_AddNumberToObject(d, "worker", worker);
            cJSON_AddNumberToObject(d, "queued_seconds", usec(job->started - job->created));
        }
        emit(job, "started", d);
        d = NULL;
    }
    batch = collect(s, job, 0);
    pthread_mutex_unlock(&s->mu);
    cJSON_Delete(d);
    wake_all(batch);
    return ok;
}

void sm_job_progress(sm_store *s, sm_job *job, const char *stage, double f)
{
    sm_waiter *batch = NULL;
    int changed;
    if (!(f >= 0))
        f = 0;
    if (f > 1)
        f = 1;
    pthread_mutex_lock(&s->mu);
    snprintf(job->stage, sizeof job->stage, "%s", stage);
    job->fraction = f;
    for (size_t k = 0; k < NSTAGES; k++) {
        double o = ((double)k + f) / (double)NSTAGES;
        if (strcmp(job->stage, stage_order[k]) == 0 && o > job->overall)
            job->overall = o;
    }
    changed = strcmp(job->last_progress_stage, job->stage) != 0;
    if (changed || f - job->last_progress_f >= 0.02 || (f == 1 && job->last_progress_f < 1)) {
        cJSON *d = cJSON_CreateObject();
        if (d) {
            cJSON_AddStringToObject(d, "stage", job->stage);
            cJSON_AddNumberToObject(d, "fraction", (double)(int)(f * 1000 + 0.5) / 1000);
        }
        emit(job, "progress", d);
        memcpy(job->last_progress_stage, job->stage, sizeof job->stage);
        job->last_progress_f = f;
        batch = collect(s, job, 0);
    }
    pthread_mutex_unlock(&s->mu);
    wake_all(batch);
}

void sm_job_succeed(sm_store *s, sm_job *job, sm_result *res, char *diag_json)
{
    size_t bytes = result_size(res);
    sm_job *to_free = NULL;
    sm_waiter *batch;
    cJSON *d;
    char link[64];
    if (bytes > s->max_result_bytes) {
        char detail[256];
        snprintf(detail, sizeof detail, "the result needs %zu bytes, more than the server's "
                 "result store holds (%zu bytes); lower resolution or layers", bytes,
                 s->max_result_bytes);
        sm_result_destroy(res);
        sm_free(diag_json);
        sm_job_fail(s, job, SM_PB_RESULT_LIMIT, detail);
        return;
    }
    d = cJSON_CreateObject();
    snprintf(link, sizeof link, "/jobs/%s/result", job->id);
    pthread_mutex_lock(&s->mu);
    job->result = res;
    job->result_bytes = bytes;
    job->diag_json = diag_json;
    if (job->listed)
        s->result_bytes += bytes;
    finish(s, job, SM_JOB_SUCCEEDED, SM_OUT_SUCCEEDED);
    snprintf(job->stage, sizeof job->stage, "done");
    job->fraction = 1;
    if (diag_json)
        emit_raw(job, "diagnostics", diag_json);
    if (d) {
        cJSON_AddStringToObject(d, "status", "succeeded");
        cJSON_AddNumberToObject(d, "seconds", usec(job->finished - job->started));
        cJSON_AddStringToObject(d, "result", link);
    }
    emit(job, "succeeded", d);
    evict(s, job, &to_free);
    batch = collect(s, job, 0);
    pthread_mutex_unlock(&s->mu);
    wake_all(batch);
    free_list(to_free);
}

void sm_job_fail(sm_store *s, sm_job *job, sm_problem kind, const char *detail)
{
    char inst[64];
    char *pj;
    cJSON *d = cJSON_CreateObject();
    sm_waiter *batch;
    sm_job *to_free = NULL;
    snprintf(inst, sizeof inst, "/jobs/%s", job->id);
    pj = sm_problem_json(kind, detail, inst, job->id);
    if (d) {
        cJSON_AddStringToObject(d, "status", "failed");
        if (pj)
            cJSON_AddRawToObject(d, "error", pj);
    }
    pthread_mutex_lock(&s->mu);
    if (job->state >= SM_JOB_SUCCEEDED) {   /* already final */
        pthread_mutex_unlock(&s->mu);
        cJSON_Delete(d);
        sm_free(pj);
        return;
    }
    job->error_json = pj;
    job->error_kind = kind;
    finish(s, job, SM_JOB_FAILED, SM_OUT_FAILED);
    emit(job, "failed", d);
    evict(s, job, &to_free);
    batch = collect(s, job, 0);
    pthread_mutex_unlock(&s->mu);
    wake_all(batch);
    free_list(to_free);
}

void sm_job_canceled(sm_store *s, sm_job *job, sm_cancel_reason why)
{
    char inst[64];
    const char *reason = why == SM_CANCEL_SHUTDOWN ? "shutdown" : "client";
    char *pj;
    cJSON *d = cJSON_CreateObject();
    sm_waiter *batch;
    sm_job *to_free = NULL;
    snprintf(inst, sizeof inst, "/jobs/%s", job->id);
    pj = sm_problem_json(why == SM_CANCEL_SHUTDOWN ? SM_PB_DRAINING : SM_PB_CANCELED,
                         why == SM_CANCEL_SHUTDOWN ? "the job was canceled because the server "
                                                     "is shutting down"
                                                   : "the job was canceled by a DELETE request",
                         inst, job->id);
    if (d) {
        cJSON_AddStringToObject(d, "status", "canceled");
        cJSON_AddStringToObject(d, "reason", reason);
    }
    pthread_mutex_lock(&s->mu);
    if (job->state >= SM_JOB_SUCCEEDED) {
        pthread_mutex_unlock(&s->mu);
        cJSON_Delete(d);
        sm_free(pj);
        return;
    }
    job->error_json = pj;
    job->error_kind = why == SM_CANCEL_SHUTDOWN ? SM_PB_DRAINING : SM_PB_CANCELED;
    finish(s, job, SM_JOB_CANCELED, SM_OUT_CANCELED);
    emit(job, "canceled", d);
    evict(s, job, &to_free);
    batch = collect(s, job, 0);
    pthread_mutex_unlock(&s->mu);
    wake_all(batch);
    free_list(to_free);
}

void sm_job_request_cancel(sm_job *job, sm_cancel_reason why)
{
    int none = SM_CANCEL_NONE;
    atomic_compare_exchange_strong(&job->cancel_reason, &none, (int)why);
    atomic_store(&job->cancel, 1);
}

sm_job_state sm_job_state_get(sm_store *s, sm_job *job)
{
    sm_job_state st;
    pthread_mutex_lock(&s->mu);
    st = job->state;
    pthread_mutex_unlock(&s->mu);
    return st;
}

static void add_time(cJSON *o, const char *key, const sm_job *j, double mono)
{
    char ts[40];
    if (mono <= 0) {
        cJSON_AddNullToObject(o, key);
        return;
    }
    sm_util_rfc3339(j->created_wall + (mono - j->created), ts, sizeof ts);
    cJSON_AddStringToObject(o, key, ts);
}

char *sm_job_json(sm_store *s, sm_job *j)
{
    cJSON *o = cJSON_CreateObject(), *links;
    char buf[96], *txt = NULL, *out = NULL;
    double now = sm_util_mono(), overall = 0;
    if (!o)
        return NULL;
    pthread_mutex_lock(&s->mu);
    cJSON_AddStringToObject(o, "id", j->id);
    cJSON_AddStringToObject(o, "status", sm_job_state_name(j->state));
    if (j->stage[0])
        cJSON_AddStringToObject(o, "stage", j->stage);
    else
        cJSON_AddNullToObject(o, "stage");
    cJSON_AddNumberToObject(o, "fraction", j->fraction);
    overall = j->state == SM_JOB_SUCCEEDED ? 1 : j->overall;
    cJSON_AddNumberToObject(o, "progress", (double)(int)(overall * 1000 + 0.5) / 1000);
    cJSON_AddBoolToObject(o, "cancel_requested", atomic_load(&j->cancel) != 0);
    add_time(o, "created_at", j, j->created);
    add_time(o, "started_at", j, j->started);
    add_time(o, "finished_at", j, j->finished);
    cJSON_AddNumberToObject(o, "queued_seconds",
                            usec((j->started > 0 ? j->started : j->finished > 0 ? j->finished
                                                                                : now) -
                                 j->created));
    cJSON_AddNumberToObject(o, "run_seconds",
                            usec(j->started > 0 ? (j->finished > 0 ? j->finished : now) -
                                                      j->started
                                                : 0));
    cJSON_AddNumberToObject(o, "input_bytes", (double)j->input_bytes);
    cJSON_AddStringToObject(o, "format", sm__tet_format_name(j->format));
    cJSON_AddItemToObject(o, "params", sm__params_cjson(&j->params, SM_TET_UNKNOWN));
    cJSON_AddNumberToObject(o, "events", (double)j->events.n);
    if (j->diag_json)
        cJSON_AddRawToObject(o, "diagnostics", j->diag_json);
    if (j->error_json)
        cJSON_AddRawToObject(o, "error", j->error_json);
    links = cJSON_AddObjectToObject(o, "links");
    if (links) {
        snprintf(buf, sizeof buf, "/jobs/%s", j->id);
        cJSON_AddStringToObject(links, "self", buf);
        snprintf(buf, sizeof buf, "/jobs/%s/events", j->id);
        cJSON_AddStringToObject(links, "events", buf);
        snprintf(buf, sizeof buf, "/jobs/%s/result", j->id);
        cJSON_AddStringToObject(links, "result", buf);
        snprintf(buf, sizeof buf, "/jobs/%s/preview.png", j->id);
        cJSON_AddStringToObject(links, "preview", buf);
    }
    pthread_mutex_unlock(&s->mu);
    txt = cJSON_PrintUnformatted(o);
    cJSON_Delete(o);
    if (txt) {
        size_t n = strlen(txt) + 1;
        out = sm_malloc_array(n, 1);
        if (out)
            memcpy(out, txt, n);
        cJSON_free(txt);
    }
    return out;
}

void sm_store_watch(sm_store *s, sm_waiter *w)
{
    pthread_mutex_lock(&s->mu);
    w->armed = 0;
    w->prev = NULL;
    w->next = s->waiters;
    if (s->waiters)
        s->waiters->prev = w;
    s->waiters = w;
    pthread_mutex_unlock(&s->mu);
}

void sm_store_unwatch(sm_store *s, sm_waiter *w)
{
    pthread_mutex_lock(&s->mu);
    if (w->prev)
        w->prev->next = w->next;
    else if (s->waiters == w)
        s->waiters = w->next;
    if (w->next)
        w->next->prev = w->prev;
    w->prev = w->next = NULL;
    w->armed = 0;
    pthread_mutex_unlock(&s->mu);
}

void sm_store_tick(sm_store *s, double now, double heartbeat)
{
    sm_job *to_free = NULL, *j;
    sm_waiter *batch = NULL;
    pthread_mutex_lock(&s->mu);
    for (j = s->head; j;) {
        sm_job *next = j->next;
        if (j->state == SM_JOB_RUNNING && now > j->deadline && !atomic_load(&j->cancel)) {
            SM_LOGW(j->id, "time limit of %.0f s reached, canceling", s->job_timeout);
            sm_job_request_cancel(j, SM_CANCEL_TIMEOUT);
        } else if (j->state >= SM_JOB_SUCCEEDED && now > j->finished + s->ttl) {
            SM_LOGI(j->id, "expired after %.0f s", s->ttl);
            unlist(s, j, &to_free);
        }
        j = next;
    }
    for (sm_waiter *w = s->waiters; w; w = w->next)
        if (w->heartbeat && now - w->last_write >= heartbeat)
            w->hb_due = 1;
    for (sm_waiter *w = s->waiters; w; w = w->next) {
        if (w->armed && w->hb_due) {
            w->armed = 0;
            w->wnext = batch;
            batch = w;
        }
    }
    pthread_mutex_unlock(&s->mu);
    wake_all(batch);
    free_list(to_free);
}

void sm_store_close(sm_store *s)
{
    sm_waiter *batch;
    pthread_mutex_lock(&s->mu);
    s->closing = 1;
    batch = collect(s, NULL, 1);
    pthread_mutex_unlock(&s->mu);
    wake_all(batch);
}

void sm_store_stats(sm_store *s, size_t count[5], size_t *result_bytes)
{
    pthread_mutex_lock(&s->mu);
    memcpy(count, s->count, sizeof s->count);
    *result_bytes = s->result_bytes;
    pthread_mutex_unlock(&s->mu);
}
