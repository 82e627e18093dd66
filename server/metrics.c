/* shelld: Prometheus metrics (see metrics.h). */
#include "metrics.h"
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

static const double bounds[SM_METRICS_BUCKETS] = {0.1, 0.25, 0.5, 1, 2.5, 5,
                                                  10, 30, 60, 120, 300, 900};
static const char *const outcome_names[SM_OUT_COUNT] = {"succeeded", "failed", "canceled"};
static const char *const refusal_names[SM_CONN_REFUSAL_COUNT] = {"per-ip", "total",
                                                                  "reserve"};
static const char *const close_names[SM_CONN_CLOSE_COUNT] = {"header-timeout",
                                                             "slow-upload"};
static const char *const linger_names[SM_LINGER_COUNT] = {"answered", "cut"};
static const char *const state_names[5] = {"queued", "running", "succeeded", "failed",
                                           "canceled"};

void sm_metrics_init(sm_metrics *m)
{
    memset(m, 0, sizeof *m);
    pthread_mutex_init(&m->mu, NULL);
}

void sm_metrics_destroy(sm_metrics *m)
{
    pthread_mutex_destroy(&m->mu);
}

void sm_metrics_job_done(sm_metrics *m, sm_outcome o, double seconds)
{
    if ((unsigned)o < SM_OUT_COUNT)
        atomic_fetch_add(&m->outcomes[o], 1);
    pthread_mutex_lock(&m->mu);
    for (int i = 0; i < SM_METRICS_BUCKETS; i++)
        if (seconds <= bounds[i])
            m->bucket[i]++;
    m->count++;
    m->sum += seconds;
    pthread_mutex_unlock(&m->mu);
}

void sm_metrics_conn_refused(sm_metrics *m, sm_conn_refusal why)
{
    if ((unsigned)why < SM_CONN_REFUSAL_COUNT)
        atomic_fetch_add(&m->conn_refused[why], 1);
}

void sm_metrics_conn_closed(sm_metrics *m, sm_conn_close why, size_t n)
{
    if ((unsigned)why < SM_CONN_CLOSE_COUNT)
        atomic_fetch_add(&m->conn_closed[why], n);
}

void sm_metrics_linger(sm_metrics *m, sm_linger outcome)
{
    if ((unsigned)outcome < SM_LINGER_COUNT)
        atomic_fetch_add(&m->linger[outcome], 1);
}

void sm_metrics_reject(sm_metrics *m, sm_problem p)
{
    if ((unsigned)p < SM_PB_COUNT)
        atomic_fetch_add(&m->rejects[p], 1);
}

typedef struct out {
    char *buf;
    size_t n, len;
} out;

static void put(out *o, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void put(out *o, const char *fmt, ...)
{
    va_list ap;
    int k;
    char dummy[1];
    va_start(ap, fmt);
    if (o->len < o->n)
        k = vsnprintf(o->buf + o->len, o->n - o->len, fmt, ap);
    else
        k = vsnprintf(dummy, 0, fmt, ap);
    va_end(ap);
    if (k > 0)
        o->len += (size_t)k;
}

size_t sm_metrics_render(sm_metrics *m, const sm_metrics_gauges *g, char *buf, size_t n)
{
    out o = {buf, n, 0};
    unsigned long long bucket[SM_METRICS_BUCKETS], count;
    double sum;
    if (n)
        buf[0] = '\0';
    pthread_mutex_lock(&m->mu);
    memcpy(bucket, m->bucket, sizeof bucket);
    count = m->count;
    sum = m->sum;
    pthread_mutex_unlock(&m->mu);

    put(&o, "# HELP shelld_jobs Jobs held by the daemon, by state.\n# TYPE shelld_jobs gauge\n");
    for (int i = 0; i < 5; i++)
        put(&o, "shelld_jobs{state=\"%s\"} %zu\n", state_names[i], g->jobs[i]);
    put(&o, "# HELP shelld_jobs_submitted_total Jobs accepted since start.\n"
            "# TYPE shelld_jobs_submitted_total counter\n"
            "shelld_jobs_submitted_total %llu\n", atomic_load(&m->submitted));
    put(&o, "# HELP shelld_jobs_finished_total Jobs finished since start, by outcome.\n"
            "# TYPE shelld_jobs_finished_total counter\n");
    for (int i = 0; i < SM_OUT_COUNT; i++)
        put(&o, "shelld_jobs_finished_total{outcome=\"%s\"} %llu\n", outcome_names[i],
            atomic_load(&m->outcomes[i]));
    put(&o, "# HELP shelld_queue_depth Jobs waiting for a worker.\n"
            "# TYPE shelld_queue_depth gauge\nshelld_queue_depth %zu\n", g->queue_depth);
    put(&o, "# HELP shelld_queue_capacity Longest allowed queue.\n"
            "# TYPE shelld_queue_capacity gauge\nshelld_queue_capacity %zu\n",
        g->queue_capacity);
    put(&o, "# HELP shelld_workers Worker threads.\n# TYPE shelld_workers gauge\n"
            "shelld_workers %zu\n", g->workers);
    put(&o, "# HELP shelld_workers_busy Worker threads running a job.\n"
            "# TYPE shelld_workers_busy gauge\nshelld_workers_busy %zu\n", g->workers_busy);
    put(&o, "# HELP shelld_job_duration_seconds Run time of finished jobs.\n"
            "# TYPE shelld_job_duration_seconds histogram\n");
    for (int i = 0; i < SM_METRICS_BUCKETS; i++)
        put(&o, "shelld_job_duration_seconds_bucket{le=\"%g\"} %llu\n", bounds[i], bucket[i]);
    put(&o, "shelld_job_duration_seconds_bucket{le=\"+Inf\"} %llu\n", count);
    put(&o, "shelld_job_duration_seconds_sum %.6f\nshelld_job_duration_seconds_count %llu\n",
        sum, count);
    put(&o, "# HELP shelld_received_bytes_total Request body bytes received.\n"
            "# TYPE shelld_received_bytes_total counter\nshelld_received_bytes_total %llu\n",
        atomic_load(&m->bytes_in));
    put(&o, "# HELP shelld_sent_bytes_total Response body bytes sent.\n"
            "# TYPE shelld_sent_bytes_total counter\nshelld_sent_bytes_total %llu\n",
        atomic_load(&m->bytes_out));
    put(&o, "# HELP shelld_http_requests_total HTTP requests received.\n"
            "# TYPE shelld_http_requests_total counter\nshelld_http_requests_total %llu\n",
        atomic_load(&m->requests));
    put(&o, "# HELP shelld_rejects_total Requests answered with an error, by reason.\n"
            "# TYPE shelld_rejects_total counter\n");
    for (int i = 0; i < SM_PB_COUNT; i++)
        put(&o, "shelld_rejects_total{reason=\"%s\",status=\"%d\"} %llu\n",
            sm_problem_slug((sm_problem)i), sm_problem_status((sm_problem)i),
            atomic_load(&m->rejects[i]));
    put(&o, "# HELP shelld_result_bytes Memory held by finished results.\n"
            "# TYPE shelld_result_bytes gauge\nshelld_result_bytes %zu\n", g->result_bytes);
    put(&o, "# HELP shelld_result_bytes_limit Result memory cap.\n"
            "# TYPE shelld_result_bytes_limit gauge\nshelld_result_bytes_limit %zu\n",
        g->result_bytes_cap);
    put(&o, "# HELP shelld_streams Open result downloads.\n# TYPE shelld_streams gauge\n"
            "shelld_streams %zu\n", g->streams);
    put(&o, "# HELP shelld_connections Open HTTP connections.\n"
            "# TYPE shelld_connections gauge\nshelld_connections %zu\n", g->connections);
    put(&o, "# HELP shelld_connections_refused_total Connections closed at accept, by limit.\n"
            "# TYPE shelld_connections_refused_total counter\n");
    for (int i = 0; i < SM_CONN_REFUSAL_COUNT; i++)
        put(&o, "shelld_connections_refused_total{limit=\"%s\"} %llu\n", refusal_names[i],
            atomic_load(&m->conn_refused[i]));
    put(&o, "# HELP shelld_connections_closed_total Connections closed past a deadline.\n"
            "# TYPE shelld_connections_closed_total counter\n");
    for (int i = 0; i < SM_CONN_CLOSE_COUNT; i++)
        put(&o, "shelld_connections_closed_total{reason=\"%s\"} %llu\n", close_names[i],
            atomic_load(&m->conn_closed[i]));
    put(&o, "# HELP shelld_lingering_total Early refusals whose body was read before the "
            "answer (answered) or that hit --linger-bytes/--linger-seconds (cut).\n"
            "# TYPE shelld_lingering_total counter\n");
    for (int i = 0; i < SM_LINGER_COUNT; i++)
        put(&o, "shelld_lingering_total{outcome=\"%s\"} %llu\n", linger_names[i],
            atomic_load(&m->linger[i]));
    put(&o, "# HELP shelld_draining 1 while shutting down.\n# TYPE shelld_draining gauge\n"
            "shelld_draining %d\n", g->draining);
    return o.len;
}
