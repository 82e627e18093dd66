/* shelld: the job runner shared by both stores (see runner.h). */
#include "runner.h"
#include <stdio.h>
#include <string.h>
#include "../core/alloc.h"
#include "../proto/diag_json.h"
#include "../proto/draco.h"
#include "../proto/shellbin.h"
#include "../proto/upload.h"
#include "log.h"
#include "util.h"

void sm_runner_limits(const sm_config *cfg, sm_read_limits *lim)
{
    memset(lim, 0, sizeof *lim);
    lim->max_bytes = cfg->max_upload;
    lim->max_vertices = cfg->max_vertices;
    lim->max_triangles = cfg->max_vertices * 4;
}

/* A core status caused by the input (422) or the server (500): sm_problem_for_status. */
static void fail_status(const sm_run_job *job, const sm_run_ops *ops, void *ud,
                        const char *what, sm_status st, const sm_report *rep)
{
    char detail[700];
    snprintf(detail, sizeof detail, "%s: %s (%s)", what,
             rep->error[0] ? rep->error : sm_status_str(st), sm_status_name(st));
    SM_LOGW(job->id, "failed: %s", detail);
    ops->fail(ud, sm_problem_for_status(st), detail);
}

/* The core stopped on the job's cancel flag: the time limit is a failure, the rest the
 * store's to record (client, shutdown, or a reason of its own). */
static void stopped(const sm_config *cfg, const sm_run_job *job, const sm_run_ops *ops,
                    void *ud)
{
    int why = atomic_load(job->cancel_reason);
    if (why == SM_CANCEL_TIMEOUT) {
        char detail[160];
        snprintf(detail, sizeof detail, "the job ran longer than the server's limit of %.0f s "
                 "(--job-timeout); lower resolution or layers", cfg->job_timeout);
        SM_LOGW(job->id, "failed: %s", detail);
        ops->fail(ud, SM_PB_TIME_LIMIT, detail);
        return;
    }
    ops->stopped(ud, why);
}

void sm_runner_run(const sm_config *cfg, int threads, const sm_run_job *job,
                   const sm_run_ops *ops, void *ud)
{
    sm_read_limits lim;
    sm_draco_sandbox sb;
    sm_report rep;
    sm_mesh *mesh = NULL;
    sm_result *res = NULL;
    sm_params p;
    sm_progress pr;
    sm_status st;
    const sm_sink *sink;
    char *diag = NULL;
    double t0, t1;

    sm_runner_limits(cfg, &lim);
    sb.max_memory = cfg->decode_memory;
    sb.cpu_seconds = cfg->decode_cpu;
    sm_report_init(&rep);
    ops->progress(ud, "decode", 0);
    t0 = sm_util_mono();
    st = sm_upload_decode_safe(job->upload, job->upload_len, &lim, &sb, &mesh, &rep);
    t1 = sm_util_mono();
    if (ops->decoded)
        ops->decoded(ud);
    if (st != SM_OK) {
        fail_status(job, ops, ud, "the mesh could not be decoded", st, &rep);
        goto done;
    }
    ops->progress(ud, "decode", 1);
    SM_LOGI(job->id, "decoded %zu vertices, %zu triangles in %.3f s", mesh->nv, mesh->nt,
            t1 - t0);

    p = *job->params;
    p.threads = threads;
    pr.fn = ops->progress;
    pr.ud = ud;
    pr.cancel = job->cancel;
    st = sm_pipeline_run(mesh, &p, &pr, &res, &rep);
    /* a job whose cancel flag was set ends as canceled (or timed out), whatever the core
     * returned after that */
    if (st == SM_ECANCELED || atomic_load(job->cancel)) {
        stopped(cfg, job, ops, ud);
        goto done;
    }
    if (st != SM_OK) {
        fail_status(job, ops, ud, sm_problem_for_status(st) == SM_PB_MESH
                    ? "the mesh was refused" : "meshing failed", st, &rep);
        goto done;
    }
    sm_diag_add_time(&res->diag, "decode", t1 - t0);
    st = sm_diag_to_json(res, &rep, job->params, job->format, 0, &diag);
    if (st != SM_OK) {
        sm_report_init(&rep);
        fail_status(job, ops, ud, "the diagnostics could not be built", st, &rep);
        goto done;
    }
    sink = ops->result_sink ? ops->result_sink(ud) : NULL;
    if (sink) {
        sm_problem kind = SM_PB_INTERNAL;
        char detail[400] = "";
        int end;
        /* the shell, not one format of it: the store then serves every format and the
         * preview from it, as the in-process store does from res */
        sm_report_init(&rep);
        st = sm_shellbin_write(res->surface, res->tets, sink, &rep);
        end = ops->result_end(ud, st, &kind, detail, sizeof detail);
        if (end == 2)
            goto done;
        if (end == 1) {
            SM_LOGW(job->id, "failed: %s", detail);
            ops->fail(ud, kind, detail);
            goto done;
        }
        if (st != SM_OK) {
            fail_status(job, ops, ud, "the result could not be written", st, &rep);
            goto done;
        }
    }
    SM_LOGI(job->id, "succeeded: %zu points, %zu tets in %.3f s", res->tets ? res->tets->np : 0,
            res->tets ? res->tets->ntet : 0, sm_util_mono() - t0);
    ops->publish(ud, res, diag, sm_util_mono() - t0);
    res = NULL;
    diag = NULL;
done:
    sm_free(diag);
    sm_result_destroy(res);
    sm_mesh_destroy(mesh);
}
