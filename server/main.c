/* shelld: the shell-meshing HTTP daemon. main() parses the settings, starts the worker pool
 * and the HTTP server, then runs the one-second tick (deadlines, TTL, SSE heartbeats) and
 * waits for SIGTERM/SIGINT to drain: refuse new jobs, cancel queued ones, let running jobs
 * finish (bounded by --drain-timeout), end streams, stop, exit 0. */
#include <errno.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <sys/resource.h>
#include <time.h>
#include <unistd.h>
#include "../core/pipeline.h"
#include "../proto/draco.h"
#include "../proto/params.h"
#include "backend.h"
#include "config.h"
#include "http.h"
#include "jobq.h"
#include "jobs.h"
#include "log.h"
#include "metrics.h"
#include "worker.h"

/* Cancels every running job (the drain deadline passed). */
static void cancel_running(sm_store *s)
{
    sm_store_lock(s);
    for (sm_job *j = s->head; j; j = j->next)
        if (j->state == SM_JOB_RUNNING)
            sm_job_request_cancel(j, SM_CANCEL_SHUTDOWN);
    sm_store_unlock(s);
}

/* --max-conns connections need as many descriptors, and some for Redis, decoding children
 * and files: raise the soft limit towards the hard one when it is lower. */
static void raise_nofile(const sm_config *cfg)
{
    struct rlimit rl;
    rlim_t want = (rlim_t)cfg->max_conns + 256;
    if (getrlimit(RLIMIT_NOFILE, &rl) != 0 || rl.rlim_cur >= want)
        return;
    rl.rlim_cur = rl.rlim_max == RLIM_INFINITY || rl.rlim_max >= want ? want : rl.rlim_max;
    if (setrlimit(RLIMIT_NOFILE, &rl) != 0 || rl.rlim_cur < want)
        SM_LOGW(NULL, "open-file limit %llu is below --max-conns %d + 256: connections past it "
                "fail at accept", (unsigned long long)rl.rlim_cur, cfg->max_conns);
}

int main(int argc, char **argv)
{
    sm_config cfg;
    sm_metrics metrics;
    sm_store store;
    sm_worker_ctx wctx;
    sm_jobq *q = NULL;
    sm_redis *rb = NULL;
    sm_http *http = NULL;
    sigset_t set;
    char err[512];
    int rc, port = 0, sig = 0;
    long cores = sysconf(_SC_NPROCESSORS_ONLN);
    sm_status st;
    double t;

    sm_config_default(&cfg);
    rc = sm_config_parse(&cfg, argc, argv, err, sizeof err);
    if (rc == 1) {
        fputs(sm_config_help(), stdout);
        fputs("\nJob parameters (JSON part 'params' or query string of POST /shell):\n",
              stdout);
        fputs(sm_params_help(), stdout);
        return 0;
    }
    if (rc != 0) {
        fprintf(stderr, "shelld: %s\n", err);
        return 2;
    }
    sm_log_set_level(cfg.log_level);
    raise_nofile(&cfg);

    /* Before any thread exists: the helper that forks the Draco decoding children (a fork
     * from the multi-threaded daemon could inherit a lock held by another thread). */
    {
        sm_report zr;
        sm_report_init(&zr);
        if (sm_draco_zygote_start(&zr) != SM_OK)
            SM_LOGW(NULL, "%s; decoding children are forked by the workers", zr.error);
    }

    /* Signals are taken synchronously by this thread; every other thread inherits the mask. */
    sigemptyset(&set);
    sigaddset(&set, SIGTERM);
    sigaddset(&set, SIGINT);
    pthread_sigmask(SIG_BLOCK, &set, NULL);
    signal(SIGPIPE, SIG_IGN);

    sm_metrics_init(&metrics);
    if (sm_store_init(&store, cfg.max_results_bytes, cfg.result_ttl, cfg.job_timeout,
                      &metrics) != SM_OK) {
        fprintf(stderr, "shelld: cannot initialise the job store\n");
        return 1;
    }
    wctx.store = &store;
    wctx.cfg = &cfg;
    wctx.threads = cfg.threads > 0 ? cfg.threads
                                   : (int)(cores / cfg.workers > 1 ? cores / cfg.workers : 1);
    if (cfg.queue_url[0]) {   /* the shared queue on Redis (backend.h) */
        st = sm_redis_create(&cfg, &metrics, wctx.threads, &rb, err, sizeof err);
        if (st != SM_OK) {
            fprintf(stderr, "shelld: %s\n", err);
            return st == SM_EINVAL ? 2 : 1;
        }
    } else {
        st = sm_jobq_create(cfg.workers, (size_t)cfg.queue, sm_worker_run, &wctx, &q);
        if (st != SM_OK) {
            fprintf(stderr, "shelld: cannot start %d workers: %s\n", cfg.workers,
                    sm_status_str(st));
            return 1;
        }
    }
    st = sm_http_start(&cfg, &store, q, rb, &metrics, &http, &port, err, sizeof err);
    if (st != SM_OK) {
        fprintf(stderr, "shelld: %s\n", err);
        sm_jobq_destroy(q);
        sm_redis_destroy(rb);
        return 1;
    }
    SM_LOGI(NULL, "listening on %s://%s%s%s:%d workers=%d threads/job=%d queue=%d%s%s "
            "max-upload=%zu auth=%s", cfg.tls_cert[0] ? "https" : "http",
            strchr(cfg.host, ':') ? "[" : "", cfg.host,
            strchr(cfg.host, ':') ? "]" : "", port, cfg.workers, wctx.threads, cfg.queue,
            rb ? " " : "", rb ? cfg.queue_url : "", cfg.max_upload,
            cfg.token[0] ? "bearer" : "none");

    for (;;) {
        struct timespec ts = {1, 0};
        siginfo_t si;
        sig = sigtimedwait(&set, &si, &ts);
        if (sig == SIGTERM || sig == SIGINT)
            break;
        if (sig < 0 && errno != EAGAIN && errno != EINTR) {
            SM_LOGE(NULL, "sigtimedwait: %s", strerror(errno));
            break;
        }
        sm_store_tick(&store, sm_util_mono(), cfg.heartbeat);
    }

    SM_LOGI(NULL, "%s: draining (running jobs may take %.0f s)",
            sig == SIGINT ? "SIGINT" : "SIGTERM", cfg.drain_timeout);
    sm_http_drain(http);
    if (rb) {
        /* queued jobs stay in the shared queue for the other nodes; running ones may finish,
         * then go back to the queue */
        sm_redis_drain(rb);
        if (!sm_redis_wait_idle(rb, cfg.drain_timeout)) {
            SM_LOGW(NULL, "drain timeout: handing running jobs back to the shared queue");
            sm_redis_requeue_running(rb);
            if (!sm_redis_wait_idle(rb, 10.0))
                SM_LOGE(NULL, "jobs did not stop; exiting anyway");
        }
    } else {
        sm_jobq_close(q, sm_worker_drop, &wctx);
    }
    t = sm_util_mono() + cfg.drain_timeout;
    while (q && !sm_jobq_wait_idle(q, 1.0)) {
        sm_store_tick(&store, sm_util_mono(), cfg.heartbeat);
        if (sm_util_mono() >= t) {
            SM_LOGW(NULL, "drain timeout: canceling running jobs");
            cancel_running(&store);
            if (!sm_jobq_wait_idle(q, 10.0))
                SM_LOGE(NULL, "jobs did not stop after cancel; exiting anyway");
            break;
        }
    }
    sm_http_quiesce(http);
    sm_store_close(&store);
    if (rb)
        sm_redis_close(rb);
    t = sm_util_mono() + 10.0;
    while (sm_http_active(http) > 0 && sm_util_mono() < t) {
        struct timespec nap = {0, 50 * 1000 * 1000};
        sm_store_close(&store);
        nanosleep(&nap, NULL);
    }
    if (sm_http_active(http) > 0)
        SM_LOGW(NULL, "%zu streams still open at exit", sm_http_active(http));
    sm_http_stop(http);
    sm_jobq_destroy(q);
    sm_redis_destroy(rb);
    sm_store_destroy(&store);
    sm_metrics_destroy(&metrics);
    sm_draco_zygote_stop();
    SM_LOGI(NULL, "stopped");
    return 0;
}
