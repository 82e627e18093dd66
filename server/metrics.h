/* shelld: counters and the job duration histogram, rendered in the Prometheus text
 * exposition format (version 0.0.4). Counters are atomics; the histogram has its own mutex. */
#ifndef SM_METRICS_H
#define SM_METRICS_H
#include <pthread.h>
#include <stdatomic.h>
#include <stddef.h>
#include "problem.h"

#define SM_METRICS_BUCKETS 12

typedef enum sm_outcome { SM_OUT_SUCCEEDED, SM_OUT_FAILED, SM_OUT_CANCELED, SM_OUT_COUNT } sm_outcome;

/* Connections refused at accept, closed past a deadline (conns.h), and early refusals
 * answered after reading the body (lingering close, http.c) or cut at the linger bound. */
typedef enum sm_conn_refusal {
    SM_CONN_PER_IP, SM_CONN_TOTAL, SM_CONN_RESERVE, SM_CONN_REFUSAL_COUNT
} sm_conn_refusal;
typedef enum sm_conn_close {
    SM_CONN_HEADER_TIMEOUT, SM_CONN_SLOW_UPLOAD, SM_CONN_CLOSE_COUNT
} sm_conn_close;
typedef enum sm_linger { SM_LINGER_ANSWERED, SM_LINGER_CUT, SM_LINGER_COUNT } sm_linger;

typedef struct sm_metrics {
    atomic_ullong submitted;
    atomic_ullong outcomes[SM_OUT_COUNT];
    atomic_ullong bytes_in, bytes_out;
    atomic_ullong requests;
    atomic_ullong rejects[SM_PB_COUNT];
    atomic_ullong conn_refused[SM_CONN_REFUSAL_COUNT];
    atomic_ullong conn_closed[SM_CONN_CLOSE_COUNT];
    atomic_ullong linger[SM_LINGER_COUNT];
    pthread_mutex_t mu;
    unsigned long long bucket[SM_METRICS_BUCKETS];   /* cumulative counts per upper bound */
    unsigned long long count;
    double sum;
} sm_metrics;

/* Point-in-time values the caller gathers from the queue and the store. */
typedef struct sm_metrics_gauges {
    size_t jobs[5];          /* by sm_job_state: queued running succeeded failed canceled */
    size_t queue_depth, queue_capacity;
    size_t workers, workers_busy;
    size_t result_bytes, result_bytes_cap;
    size_t streams;
    size_t connections;      /* open HTTP connections */
    int draining;
} sm_metrics_gauges;

void sm_metrics_init(sm_metrics *m);
void sm_metrics_destroy(sm_metrics *m);
/* A job finished after running for `seconds` (start to end). */
void sm_metrics_job_done(sm_metrics *m, sm_outcome o, double seconds);
void sm_metrics_reject(sm_metrics *m, sm_problem p);
void sm_metrics_conn_refused(sm_metrics *m, sm_conn_refusal why);
void sm_metrics_conn_closed(sm_metrics *m, sm_conn_close why, size_t n);
void sm_metrics_linger(sm_metrics *m, sm_linger outcome);
/* Writes the exposition text into buf (NUL-terminated, truncated to n - 1); returns the
 * length the whole text needs (so a caller can retry with a larger buffer). */
size_t sm_metrics_render(sm_metrics *m, const sm_metrics_gauges *g, char *buf, size_t n);

#endif
