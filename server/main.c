/* shelld: the shell-meshing HTTP daemon. main() parses the settings, starts the job store
 * (store.h: its workers) and the HTTP server, then runs the one-second tick (deadlines, TTL, SSE heartbeats) and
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
#include "config.h"
#include "http.h"
#include "log.h"
#include "metrics.h"
#include "store.h"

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
    sm_jobstore *js = NULL;
    sm_http *http = NULL;
    sigset_t set;
    char err[512];
    int rc, port = 0, sig = 0, threads;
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
    threads = cfg.threads > 0 ? cfg.threads
                              : (int)(cores / cfg.workers > 1 ? cores / cfg.workers : 1);
    /* in-process, or the shared queue on Redis with --queue-url (store.h) */
    st = sm_jobstore_create(&cfg, &metrics, threads, &js, err, sizeof err);
    if (st != SM_OK) {
        fprintf(stderr, "shelld: %s\n", err);
        return st == SM_EINVAL ? 2 : 1;
    }
    st = sm_http_start(&cfg, js, &metrics, &http, &port, err, sizeof err);
    if (st != SM_OK) {
        fprintf(stderr, "shelld: %s\n", err);
        sm_jobstore_destroy(js);
        return 1;
    }
    SM_LOGI(NULL, "listening on %s://%s%s%s:%d workers=%d threads/job=%d queue=%d%s%s "
            "max-upload=%zu auth=%s", cfg.tls_cert[0] ? "https" : "http",
            strchr(cfg.host, ':') ? "[" : "", cfg.host,
            strchr(cfg.host, ':') ? "]" : "", port, cfg.workers, threads, cfg.queue,
            cfg.queue_url[0] ? " " : "", cfg.queue_url, cfg.max_upload,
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
        sm_jobstore_tick(js, sm_util_mono());
    }

    SM_LOGI(NULL, "%s: draining (running jobs may take %.0f s)",
            sig == SIGINT ? "SIGINT" : "SIGTERM", cfg.drain_timeout);
    sm_http_drain(http);
    sm_jobstore_drain(js);
    t = sm_util_mono() + cfg.drain_timeout;
    for (;;) {
        /* never past the deadline: --drain-timeout 0 hands running jobs back at once */
        double left = t - sm_util_mono();
        if (sm_jobstore_wait_idle(js, left > 1.0 ? 1.0 : left > 0 ? left : 0.0))
            break;
        sm_jobstore_tick(js, sm_util_mono());
        if (sm_util_mono() >= t) {
            sm_jobstore_stop_running(js);
            if (!sm_jobstore_wait_idle(js, 10.0))
                SM_LOGE(NULL, "jobs did not stop; exiting anyway");
            break;
        }
    }
    sm_http_quiesce(http);
    sm_jobstore_close(js);
    t = sm_util_mono() + 10.0;
    while (sm_http_active(http) > 0 && sm_util_mono() < t) {
        struct timespec nap = {0, 50 * 1000 * 1000};
        sm_jobstore_close(js);   /* again: streams armed since the first close */
        nanosleep(&nap, NULL);
    }
    if (sm_http_active(http) > 0)
        SM_LOGW(NULL, "%zu streams still open at exit", sm_http_active(http));
    sm_http_stop(http);
    sm_jobstore_destroy(js);
    sm_metrics_destroy(&metrics);
    sm_draco_zygote_stop();
    SM_LOGI(NULL, "stopped");
    return 0;
}
