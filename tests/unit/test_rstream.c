/* Tests of server/rstream.c: the streamed result equals sm_write_tets() output byte for byte
 * through a small ring, with the reader sleeping and being woken; an early release stops the
 * writer with SM_EIO and finalize runs once; a producer function streams its bytes, and its
 * failure reaches the reader (-2) and finalize. */
#include <pthread.h>
#include <string.h>
#include "check.h"
#include "core/alloc.h"
#include "server/rstream.h"

typedef struct mem {
    unsigned char *buf;
    size_t n, cap;
} mem;

static int mem_write(void *ud, const void *p, size_t n)
{
    mem *m = ud;
    if (m->n + n > m->cap) {
        size_t nc = (m->n + n) * 2;
        m->buf = sm_realloc_array(m->buf, nc, 1);
        m->cap = nc;
    }
    memcpy(m->buf + m->n, p, n);
    m->n += n;
    return 0;
}

typedef struct side {
    pthread_mutex_t mu;
    pthread_cond_t cv;
    int sleeping, wakes, suspends, finalized;
    size_t sent;
    sm_status st;
} side;

static void wake(void *ud)
{
    side *s = ud;
    pthread_mutex_lock(&s->mu);
    s->sleeping = 0;
    s->wakes++;
    pthread_cond_signal(&s->cv);
    pthread_mutex_unlock(&s->mu);
}

static void finalize(void *ud, size_t sent, sm_status st)
{
    side *s = ud;
    pthread_mutex_lock(&s->mu);
    s->finalized++;
    s->sent = sent;
    s->st = st;
    pthread_cond_signal(&s->cv);
    pthread_mutex_unlock(&s->mu);
}

/* Called under the stream lock, like MHD_suspend_connection. */
static void suspend(void *arg)
{
    side *s = arg;
    pthread_mutex_lock(&s->mu);
    s->sleeping = 1;
    s->suspends++;
    pthread_mutex_unlock(&s->mu);
}

static sm_tetmesh *make_mesh(size_t nt)
{
    sm_tetmesh *m = NULL;
    REQUIRE(sm_tetmesh_create(nt + 3, nt, &m) == SM_OK);
    m->nlayers = 1;
    for (size_t i = 0; i < nt + 3; i++) {
        m->p[3 * i] = (double)i;
        m->p[3 * i + 1] = (double)(i % 2);
        m->p[3 * i + 2] = (double)((i / 2) % 2);
    }
    for (size_t t = 0; t < nt; t++) {
        m->tet[4 * t] = (uint32_t)t;
        m->tet[4 * t + 1] = (uint32_t)t + 1;
        m->tet[4 * t + 2] = (uint32_t)t + 2;
        m->tet[4 * t + 3] = (uint32_t)t + 3;
        m->layer[t] = 0;
        m->tri[t] = (int32_t)t;
    }
    return m;
}

static void streams_exact_bytes(void)
{
    sm_tetmesh *m = make_mesh(3000);
    mem want = {0}, got = {0};
    sm_sink sink = {mem_write, &want};
    side sd;
    sm_rstream_hooks hooks = {wake, finalize, &sd};
    sm_rstream *rs = NULL;
    char buf[1000];
    memset(&sd, 0, sizeof sd);
    pthread_mutex_init(&sd.mu, NULL);
    pthread_cond_init(&sd.cv, NULL);
    REQUIRE(sm_write_tets(m, SM_TET_MSH_ASCII, &sink) == SM_OK);
    REQUIRE(sm_rstream_start(m, SM_TET_MSH_ASCII, 4096, &hooks, &rs) == SM_OK);
    for (;;) {
        ssize_t n = sm_rstream_read(rs, buf, sizeof buf, suspend, &sd);
        if (n < 0) {
            CHECK_EQ(n, -1);
            break;
        }
        if (n == 0) {   /* sleep until woken, as a suspended connection would */
            pthread_mutex_lock(&sd.mu);
            while (sd.sleeping)
                pthread_cond_wait(&sd.cv, &sd.mu);
            pthread_mutex_unlock(&sd.mu);
            continue;
        }
        mem_write(&got, buf, (size_t)n);
    }
    sm_rstream_release(rs);
    pthread_mutex_lock(&sd.mu);
    while (!sd.finalized)
        pthread_cond_wait(&sd.cv, &sd.mu);
    pthread_mutex_unlock(&sd.mu);
    CHECK_EQ(got.n, want.n);
    CHECK(got.n == want.n && memcmp(got.buf, want.buf, got.n) == 0);
    CHECK_EQ(sd.finalized, 1);
    CHECK_EQ(sd.sent, want.n);
    CHECK_EQ(sd.st, SM_OK);
    CHECK(want.n > 4096);   /* more than the ring: the writer had to wait for the reader */
    sm_free(want.buf);
    sm_free(got.buf);
    sm_tetmesh_destroy(m);
}

static void early_release_stops_writer(void)
{
    sm_tetmesh *m = make_mesh(20000);
    side sd;
    sm_rstream_hooks hooks = {wake, finalize, &sd};
    sm_rstream *rs = NULL;
    char buf[512];
    ssize_t n;
    memset(&sd, 0, sizeof sd);
    pthread_mutex_init(&sd.mu, NULL);
    pthread_cond_init(&sd.cv, NULL);
    REQUIRE(sm_rstream_start(m, SM_TET_MSH_ASCII, 1024, &hooks, &rs) == SM_OK);
    do {
        n = sm_rstream_read(rs, buf, sizeof buf, suspend, &sd);
    } while (n == 0 && (pthread_mutex_lock(&sd.mu), pthread_mutex_unlock(&sd.mu), 1));
    CHECK(n > 0);
    sm_rstream_release(rs);   /* the client vanished after one chunk */
    pthread_mutex_lock(&sd.mu);
    while (!sd.finalized)
        pthread_cond_wait(&sd.cv, &sd.mu);
    pthread_mutex_unlock(&sd.mu);
    CHECK_EQ(sd.finalized, 1);
    CHECK_EQ(sd.st, SM_EIO);
    CHECK_EQ(sd.sent, (size_t)n);
    sm_tetmesh_destroy(m);
}

/* Producer: `total` bytes of a counting pattern in uneven pieces, then `fail_with`. */
typedef struct pattern {
    size_t total;
    sm_status fail_with;
} pattern;

static sm_status produce_pattern(void *ctx, const sm_sink *sink)
{
    const pattern *pt = ctx;
    unsigned char piece[777];
    size_t done = 0;
    while (done < pt->total) {
        size_t k = pt->total - done < sizeof piece ? pt->total - done : sizeof piece;
        for (size_t i = 0; i < k; i++)
            piece[i] = (unsigned char)((done + i) * 7 % 251);
        if (sink->write(sink->ud, piece, k) != 0)
            return SM_EIO;
        done += k;
    }
    return pt->fail_with;
}

/* Reads the stream to its end into got, sleeping like a suspended connection; returns the
 * final read result (-1 or -2). */
static ssize_t drain(sm_rstream *rs, side *sd, mem *got)
{
    char buf[1000];
    for (;;) {
        ssize_t n = sm_rstream_read(rs, buf, sizeof buf, suspend, sd);
        if (n < 0)
            return n;
        if (n == 0) {
            pthread_mutex_lock(&sd->mu);
            while (sd->sleeping)
                pthread_cond_wait(&sd->cv, &sd->mu);
            pthread_mutex_unlock(&sd->mu);
            continue;
        }
        mem_write(got, buf, (size_t)n);
    }
}

static void producer_streams_and_fails(void)
{
    for (int fail = 0; fail < 2; fail++) {
        pattern pt = {10000, fail ? SM_ENOMEM : SM_OK};
        mem got = {0};
        side sd;
        sm_rstream_hooks hooks = {wake, finalize, &sd};
        sm_rstream *rs = NULL;
        size_t bad = 0;
        memset(&sd, 0, sizeof sd);
        pthread_mutex_init(&sd.mu, NULL);
        pthread_cond_init(&sd.cv, NULL);
        REQUIRE(sm_rstream_start_fn(produce_pattern, &pt, 1500, &hooks, &rs) == SM_OK);
        CHECK_EQ(drain(rs, &sd, &got), fail ? -2 : -1);
        sm_rstream_release(rs);
        pthread_mutex_lock(&sd.mu);
        while (!sd.finalized)
            pthread_cond_wait(&sd.cv, &sd.mu);
        pthread_mutex_unlock(&sd.mu);
        CHECK_EQ(got.n, pt.total);   /* bytes written before a failure are still delivered */
        for (size_t i = 0; i < got.n; i++)
            bad += got.buf[i] != (unsigned char)(i * 7 % 251);
        CHECK_EQ(bad, 0);
        CHECK_EQ(sd.finalized, 1);
        CHECK_EQ(sd.sent, pt.total);
        CHECK_EQ(sd.st, pt.fail_with);
        sm_free(got.buf);
    }
    {
        sm_rstream *rs = (sm_rstream *)1;
        side sd;
        sm_rstream_hooks hooks = {wake, finalize, &sd};
        CHECK_EQ(sm_rstream_start_fn(NULL, NULL, 1500, &hooks, &rs), SM_EINVAL);
        CHECK(rs == NULL);
    }
}

TEST_MAIN("rstream", T(streams_exact_bytes), T(early_release_stops_writer),
          T(producer_streams_and_fails))
