/* shelld: the in-process store's side of the runner (see worker.h). */
#include "worker.h"
#include "../core/alloc.h"
#include "log.h"
#include "runner.h"

typedef struct local_run {
    sm_store *store;
    sm_job *job;
} local_run;

static void on_progress(void *ud, const char *stage, double fraction)
{
    local_run *lr = ud;
    sm_job_progress(lr->store, lr->job, stage, fraction);
}

static void on_decoded(void *ud)
{
    local_run *lr = ud;
    sm_free(lr->job->upload);
    lr->job->upload = NULL;
}

static void on_fail(void *ud, sm_problem kind, const char *detail)
{
    local_run *lr = ud;
    sm_job_fail(lr->store, lr->job, kind, detail);
}

static void on_stopped(void *ud, int why)
{
    local_run *lr = ud;
    SM_LOGI(lr->job->id, "canceled (%s)", why == SM_CANCEL_SHUTDOWN ? "shutdown" : "client");
    sm_job_canceled(lr->store, lr->job, (sm_cancel_reason)why);
}

static void on_publish(void *ud, sm_result *res, char *diag, double seconds)
{
    local_run *lr = ud;
    (void)seconds;
    sm_job_succeed(lr->store, lr->job, res, diag);
}

/* The result object stays in memory (written per download in the asked format): no sink. */
static const sm_run_ops local_ops = {
    on_progress, on_decoded, on_fail, on_stopped, NULL, NULL, on_publish
};

void sm_worker_run(void *ud, void *item, int worker)
{
    sm_worker_ctx *ctx = ud;
    sm_job *job = item;
    local_run lr = {ctx->store, job};
    sm_run_job rj;

    if (!sm_job_begin(ctx->store, job, worker)) {
        SM_LOGI(job->id, "canceled before it started");
        sm_job_unref(ctx->store, job);
        return;
    }
    SM_LOGI(job->id, "started on worker %d (%zu input bytes)", worker, job->upload_len);
    rj.id = job->id;
    rj.upload = job->upload;
    rj.upload_len = job->upload_len;
    rj.params = &job->params;
    rj.format = job->format;
    rj.cancel = &job->cancel;
    rj.cancel_reason = &job->cancel_reason;
    sm_runner_run(ctx->cfg, ctx->threads, &rj, &local_ops, &lr);
    sm_job_unref(ctx->store, job);
}

void sm_worker_drop(void *ud, void *item)
{
    sm_worker_ctx *ctx = ud;
    sm_job *job = item;
    SM_LOGI(job->id, "canceled: the server is shutting down");
    sm_job_canceled(ctx->store, job, SM_CANCEL_SHUTDOWN);
    sm_job_unref(ctx->store, job);
}
