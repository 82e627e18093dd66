/* shelld: writer thread -> ring buffer -> HTTP reader (see rstream.h). Two references (the
 * writer thread and the reader) keep the stream alive; the last one frees it. */
#include "rstream.h"
#include <pthread.h>
#include <string.h>
#include "../core/alloc.h"

struct sm_rstream {
    pthread_mutex_t mu;
    pthread_cond_t cv;        /* the writer waits here for space */
    unsigned char *ring;
    size_t cap, head, len;
    size_t sent;
    int refs;
    int armed;                /* the reader waits for a wake() */
    int done;                 /* writer finished */
    int gone;                 /* reader released */
    sm_status st;
    sm_rstream_produce_fn produce;
    void *ctx;
    const sm_tetmesh *mesh;   /* sm_rstream_start: the producer is write_mesh(s) */
    sm_tet_format fmt;
    sm_rstream_hooks hooks;
};

static void destroy(sm_rstream *s)
{
    s->hooks.finalize(s->hooks.ud, s->sent, s->st);
    pthread_cond_destroy(&s->cv);
    pthread_mutex_destroy(&s->mu);
    sm_free(s->ring);
    sm_free(s);
}

static int sink_write(void *ud, const void *buf, size_t n)
{
    sm_rstream *s = ud;
    const unsigned char *p = buf;
    while (n > 0) {
        int wake = 0;
        size_t k, tail, first;
        pthread_mutex_lock(&s->mu);
        while (s->len == s->cap && !s->gone)
            pthread_cond_wait(&s->cv, &s->mu);
        if (s->gone) {
            pthread_mutex_unlock(&s->mu);
            return -1;
        }
        k = s->cap - s->len < n ? s->cap - s->len : n;
        tail = (s->head + s->len) % s->cap;
        first = s->cap - tail < k ? s->cap - tail : k;
        memcpy(s->ring + tail, p, first);
        memcpy(s->ring, p + first, k - first);
        s->len += k;
        if (s->armed) {
            s->armed = 0;
            wake = 1;
        }
        pthread_mutex_unlock(&s->mu);
        if (wake)
            s->hooks.wake(s->hooks.ud);
        p += k;
        n -= k;
    }
    return 0;
}

static sm_status write_mesh(void *ctx, const sm_sink *sink)
{
    sm_rstream *s = ctx;
    return sm_write_tets(s->mesh, s->fmt, sink);
}

static void *writer_main(void *arg)
{
    sm_rstream *s = arg;
    sm_sink sink = {sink_write, s};
    sm_status st = s->produce(s->ctx, &sink);
    int wake = 0, last;
    pthread_mutex_lock(&s->mu);
    s->done = 1;
    s->st = st;
    if (s->armed) {
        s->armed = 0;
        wake = 1;
    }
    last = --s->refs == 0;
    pthread_mutex_unlock(&s->mu);
    if (wake)
        s->hooks.wake(s->hooks.ud);
    if (last)
        destroy(s);
    return NULL;
}

/* Allocates the stream; the caller fills the producer and starts the thread. */
static sm_rstream *stream_new(size_t cap, const sm_rstream_hooks *hooks)
{
    sm_rstream *s = sm_calloc_array(1, sizeof *s);
    if (!s)
        return NULL;
    s->ring = sm_malloc_array(cap, 1);
    if (!s->ring) {
        sm_free(s);
        return NULL;
    }
    pthread_mutex_init(&s->mu, NULL);
    pthread_cond_init(&s->cv, NULL);
    s->cap = cap;
    s->refs = 2;
    s->hooks = *hooks;
    return s;
}

static sm_status stream_run(sm_rstream *s, sm_rstream **out)
{
    pthread_t th;
    pthread_attr_t attr;
    int rc;
    pthread_attr_init(&attr);
    pthread_attr_setdetachstate(&attr, PTHREAD_CREATE_DETACHED);
    rc = pthread_create(&th, &attr, writer_main, s);
    pthread_attr_destroy(&attr);
    if (rc != 0) {
        pthread_cond_destroy(&s->cv);
        pthread_mutex_destroy(&s->mu);
        sm_free(s->ring);
        sm_free(s);
        return SM_EINTERNAL;
    }
    *out = s;
    return SM_OK;
}

sm_status sm_rstream_start(const sm_tetmesh *m, sm_tet_format f, size_t cap,
                           const sm_rstream_hooks *hooks, sm_rstream **out)
{
    sm_rstream *s;
    *out = NULL;
    if (cap == 0)
        return SM_EINVAL;
    s = stream_new(cap, hooks);
    if (!s)
        return SM_ENOMEM;
    s->mesh = m;
    s->fmt = f;
    s->produce = write_mesh;
    s->ctx = s;
    return stream_run(s, out);
}

sm_status sm_rstream_start_fn(sm_rstream_produce_fn produce, void *ctx, size_t cap,
                              const sm_rstream_hooks *hooks, sm_rstream **out)
{
    sm_rstream *s;
    *out = NULL;
    if (cap == 0 || !produce)
        return SM_EINVAL;
    s = stream_new(cap, hooks);
    if (!s)
        return SM_ENOMEM;
    s->produce = produce;
    s->ctx = ctx;
    return stream_run(s, out);
}

ssize_t sm_rstream_read(sm_rstream *s, char *buf, size_t max, void (*suspend)(void *arg),
                        void *arg)
{
    ssize_t r;
    pthread_mutex_lock(&s->mu);
    if (s->len > 0) {
        size_t k = s->len < max ? s->len : max;
        size_t first = s->cap - s->head < k ? s->cap - s->head : k;
        memcpy(buf, s->ring + s->head, first);
        memcpy(buf + first, s->ring, k - first);
        s->head = (s->head + k) % s->cap;
        s->len -= k;
        s->sent += k;
        pthread_cond_signal(&s->cv);
        r = (ssize_t)k;
    } else if (s->done) {
        r = s->st == SM_OK ? -1 : -2;
    } else {
        s->armed = 1;
        suspend(arg);
        r = 0;
    }
    pthread_mutex_unlock(&s->mu);
    return r;
}

void sm_rstream_release(sm_rstream *s)
{
    int last;
    pthread_mutex_lock(&s->mu);
    s->gone = 1;
    s->armed = 0;
    pthread_cond_signal(&s->cv);
    last = --s->refs == 0;
    pthread_mutex_unlock(&s->mu);
    if (last)
        destroy(s);
}
