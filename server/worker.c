/* shelld: the job runner (see worker.h). */
#include "worker.h"
#include <stdio.h>
#include <string.h>
#include "../core/alloc.h"
#include "../proto/diag_json.h"
#include "../proto/draco.h"
#include "../proto/upload.h"
#include "log.h"

typedef struct progress_ctx {
    sm_store *store;
    sm_job *job;
} progress_ctx;

static void on_progress(void *ud, const char *stage, double fraction)
{
    progress_ctx *pc = ud;
    sm_job_progress(pc->store, pc->job, stage, fraction);
}

void sm_worker_limits(const sm_config *cfg, sm_read_limits *lim)
{
    memset(lim, 0, sizeof *lim);
    lim->max_bytes = cfg->max_upload;
    lim->max_vertices = cfg->max_vertices;
    lim->max_triangles = cfg->max_vertices * 4;
}

/* Statuses caused by the input (422) versus the server (500). */
static void fail_status(sm_store *s, sm_job *job, const char *what, sm_status st,
                        const sm_report *rep)
{
    char detail[700];
    snprintf(detail, sizeof detail, "%s: %s (%s)", what,
             rep->error[0] ? rep->error : sm_status_str(st), sm_status_name(st));
    SM_LOGW(job->id, "failed: %s", detail);
    sm_job_fail(s, job, sm_problem_for_status(st), detail);
}

void sm_worker_run(void *ud, void *item, int worker)
{
    sm_worker_ctx *ctx = ud;
    sm_job *job = item;
    sm_store *s = ctx->store;
    sm_read_limits lim;
    sm_draco_sandbox sb;
    sm_report rep;
    sm_mesh *mesh = NULL;
    sm_result *res = NULL;
    sm_params p;
    progress_ctx pc = {s, job};
    sm_progress pr;
    sm_status st;
    char *diag = NULL;
    double t0, t1;

    if (!sm_job_begin(s, job, worker)) {
        SM_LOGI(job->id, "canceled before it started");
        goto done;
    }
    SM_LOGI(job->id, "started on worker %d (%zu input bytes)", worker, job->upload_len);
    sm_worker_limits(ctx->cfg, &lim);
    sb.max_memory = ctx->cfg->decode_memory;
    sb.cpu_seconds = ctx->cfg->decode_cpu;
    sm_report_init(&rep);
    sm_job_progress(s, job, "decode", 0);
    t0 = sm_util_mono();
    st = sm_upload_decode_safe(job->upload, job->upload_len, &lim, &sb, &mesh, &rep);
    t1 = sm_util_mono();
    sm_free(job->upload);
    job->upload = NULL;
    if (st != SM_OK) {
        fail_status(s, job, "the mesh could not be decoded", st, &rep);
        goto done;
    }
    sm_job_progress(s, job, "decode", 1);
    SM_LOGI(job->id, "decoded %zu vertices, %zu triangles in %.3f s", mesh->nv, mesh->nt,
            t1 - t0);

    p = job->params;
    p.threads = ctx->threads;
    pr.fn = on_progress;
    pr.ud = &pc;
    pr.cancel = &job->cancel;
    st = sm_pipeline_run(mesh, &p, &pr, &res, &rep);
    if (st == SM_ECANCELED || (st == SM_OK && atomic_load(&job->cancel))) {
        sm_cancel_reason why = (sm_cancel_reason)atomic_load(&job->cancel_reason);
        if (why == SM_CANCEL_TIMEOUT) {
            char detail[160];
            snprintf(detail, sizeof detail, "the job ran longer than the server's limit of "
                     "%.0f s (--job-timeout); lower resolution or layers",
                     ctx->cfg->job_timeout);
            SM_LOGW(job->id, "failed: %s", detail);
            sm_job_fail(s, job, SM_PB_TIME_LIMIT, detail);
        } else {
            SM_LOGI(job->id, "canceled (%s) after %.3f s",
                    why == SM_CANCEL_SHUTDOWN ? "shutdown" : "client", sm_util_mono() - t0);
            sm_job_canceled(s, job, why);
        }
        goto done;
    }
    if (st != SM_OK) {
        fail_status(s, job, sm_problem_for_status(st) == SM_PB_MESH ? "the mesh was refused"
                                                                     : "meshing failed", st, &rep);
        goto done;
    }
    sm_diag_add_time(&res->diag, "decode", t1 - t0);
    st = sm_diag_to_json(res, &rep, &job->params, job->format, 0, &diag);
    if (st != SM_OK) {
        sm_report_init(&rep);
        fail_status(s, job, "the diagnostics could not be built", st, &rep);
        goto done;
    }
    SM_LOGI(job->id, "succeeded: %zu points, %zu tets in %.3f s", res->tets ? res->tets->np : 0,
            res->tets ? res->tets->ntet : 0, sm_util_mono() - t0);
    sm_job_succeed(s, job, res, diag);
    res = NULL;
    diag = NULL;
done:
    sm_free(diag);
    sm_result_destroy(res);
    sm_mesh_destroy(mesh);
    sm_job_unref(s, job);
}

void sm_worker_drop(void *ud, void *item)
{
    sm_worker_ctx *ctx = ud;
    sm_job *job = item;
    SM_LOGI(job->id, "canceled: the server is shutting down");
    sm_job_canceled(ctx->store, job, SM_CANCEL_SHUTDOWN);
    sm_job_unref(ctx->store, job);
}
