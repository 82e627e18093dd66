/* shelld: bounded job queue and worker pool (see jobq.h). Items sit in a ring buffer; the
 * workers sleep on the condition variable `cv`, which also wakes sm_jobq_wait_idle(). */
#include "jobq.h"
#include <errno.h>
#include <pthread.h>
#include <string.h>
#include <time.h>
#include "../core/alloc.h"

struct sm_jobq {
    pthread_mutex_t mu;
    pthread_cond_t cv;
    void **ring;
    size_t cap, head, len;   /* waiting items: ring[(head + i) % cap], i < len */
    size_t running;
    int closed;
    int nworkers, started;
    pthread_t *threads;
    sm_jobq_fn fn;
    void *ud;
};

typedef struct worker_arg {
    sm_jobq *q;
    int index;
} worker_arg;

static void *worker_main(void *arg)
{
    worker_arg *wa = arg;
    sm_jobq *q = wa->q;
    int index = wa->index;
    sm_free(wa);
    pthread_mutex_lock(&q->mu);
    for (;;) {
        void *item;
        while (q->len == 0 && !q->closed)
            pthread_cond_wait(&q->cv, &q->mu);
        if (q->len == 0)
            break;   /* closed and empty */
        item = q->ring[q->head];
        q->head = (q->head + 1) % q->cap;
        q->len--;
        q->running++;
        pthread_mutex_unlock(&q->mu);
        q->fn(q->ud, item, index);
        pthread_mutex_lock(&q->mu);
        q->running--;
        pthread_cond_broadcast(&q->cv);
    }
    pthread_mutex_unlock(&q->mu);
    return NULL;
}

sm_status sm_jobq_create(int workers, size_t capacity, sm_jobq_fn fn, void *ud, sm_jobq **out)
{
    sm_jobq *q;
    pthread_condattr_t ca;
    *out = NULL;
    if (workers < 0 || capacity == 0 || !fn)
        return SM_EINVAL;
    q = sm_calloc_array(1, sizeof *q);
    if (!q)
        return SM_ENOMEM;
    q->ring = sm_calloc_array(capacity, sizeof *q->ring);
    q->threads = sm_calloc_array((size_t)workers, sizeof *q->threads);
    if (!q->ring || !q->threads) {
        sm_free(q->ring);
        sm_free(q->threads);
        sm_free(q);
        return SM_ENOMEM;
    }
    pthread_mutex_init(&q->mu, NULL);
    pthread_condattr_init(&ca);
    pthread_condattr_setclock(&ca, CLOCK_MONOTONIC);
    pthread_cond_init(&q->cv, &ca);
    pthread_condattr_destroy(&ca);
    q->cap = capacity;
    q->fn = fn;
    q->ud = ud;
    q->nworkers = workers;
    for (int i = 0; i < workers; i++) {
        worker_arg *wa = sm_malloc_array(1, sizeof *wa);
        int failed;
        if (wa) {
            wa->q = q;
            wa->index = i;
        }
        failed = !wa || pthread_create(&q->threads[i], NULL, worker_main, wa) != 0;
        if (failed) {
            sm_status st = wa ? SM_EINTERNAL : SM_ENOMEM;
            sm_free(wa);
            sm_jobq_destroy(q);
            return st;
        }
        q->started++;
    }
    *out = q;
    return SM_OK;
}

sm_status sm_jobq_push(sm_jobq *q, void *item, size_t *position)
{
    if (q->nworkers == 0) {
        pthread_mutex_lock(&q->mu);
        if (q->closed) {
            pthread_mutex_unlock(&q->mu);
            return SM_ECANCELED;
        }
        q->running++;
        pthread_mutex_unlock(&q->mu);
        if (position)
            *position = 1;
        q->fn(q->ud, item, 0);
        pthread_mutex_lock(&q->mu);
        q->running--;
        pthread_cond_broadcast(&q->cv);
        pthread_mutex_unlock(&q->mu);
        return SM_OK;
    }
    pthread_mutex_lock(&q->mu);
    if (q->closed) {
        pthread_mutex_unlock(&q->mu);
        return SM_ECANCELED;
    }
    if (q->len == q->cap) {
        pthread_mutex_unlock(&q->mu);
        return SM_ELIMIT;
    }
    q->ring[(q->head + q->len) % q->cap] = item;
    q->len++;
    if (position)
        *position = q->len;
    pthread_cond_broadcast(&q->cv);
    pthread_mutex_unlock(&q->mu);
    return SM_OK;
}

int sm_jobq_remove(sm_jobq *q, void *item)
{
    int found = 0;
    pthread_mutex_lock(&q->mu);
    for (size_t i = 0; i < q->len; i++) {
        if (q->ring[(q->head + i) % q->cap] != item)
            continue;
        for (size_t j = i; j + 1 < q->len; j++)
            q->ring[(q->head + j) % q->cap] = q->ring[(q->head + j + 1) % q->cap];
        q->len--;
        found = 1;
        break;
    }
    pthread_mutex_unlock(&q->mu);
    return found;
}

void sm_jobq_stats(sm_jobq *q, size_t *queued, size_t *running)
{
    pthread_mutex_lock(&q->mu);
    if (queued)
        *queued = q->len;
    if (running)
        *running = q->running;
    pthread_mutex_unlock(&q->mu);
}

void sm_jobq_close(sm_jobq *q, void (*drop)(void *ud, void *item), void *ud)
{
    for (;;) {
        void *item;
        pthread_mutex_lock(&q->mu);
        q->closed = 1;
        pthread_cond_broadcast(&q->cv);
        if (q->len == 0) {
            pthread_mutex_unlock(&q->mu);
            return;
        }
        item = q->ring[q->head];
        q->head = (q->head + 1) % q->cap;
        q->len--;
        pthread_mutex_unlock(&q->mu);
        if (drop)
            drop(ud, item);
    }
}

int sm_jobq_wait_idle(sm_jobq *q, double seconds)
{
    struct timespec ts;
    int idle;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    ts.tv_sec += (time_t)seconds;
    ts.tv_nsec += (long)((seconds - (double)(time_t)seconds) * 1e9);
    if (ts.tv_nsec >= 1000000000L) {
        ts.tv_sec++;
        ts.tv_nsec -= 1000000000L;
    }
    pthread_mutex_lock(&q->mu);
    while (q->running > 0 || (q->len > 0 && !q->closed))
        if (pthread_cond_timedwait(&q->cv, &q->mu, &ts) == ETIMEDOUT)
            break;
    idle = q->running == 0 && (q->len == 0 || q->closed);
    pthread_mutex_unlock(&q->mu);
    return idle;
}

void sm_jobq_destroy(sm_jobq *q)
{
    if (!q)
        return;
    pthread_mutex_lock(&q->mu);
    q->closed = 1;
    pthread_cond_broadcast(&q->cv);
    pthread_mutex_unlock(&q->mu);
    for (int i = 0; i < q->started; i++)
        pthread_join(q->threads[i], NULL);
    pthread_cond_destroy(&q->cv);
    pthread_mutex_destroy(&q->mu);
    sm_free(q->ring);
    sm_free(q->threads);
    sm_free(q);
}
