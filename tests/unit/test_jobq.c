/* Tests of server/jobq.c: bounded FIFO, workers, removal, close with drop, inline mode. */
#include <pthread.h>
#include <stdatomic.h>
#include <string.h>
#include <time.h>
#include "check.h"
#include "server/jobq.h"

typedef struct ctx {
    atomic_int ran[64];
    atomic_int total;
    atomic_int gate;      /* workers spin (sleeping) while 0 */
    atomic_int order[64];
    atomic_int next;
    atomic_int max_worker;
} ctx;

static void nap(long us)
{
    struct timespec ts = {0, us * 1000};
    nanosleep(&ts, NULL);
}

static void run(void *ud, void *item, int worker)
{
    ctx *c = ud;
    int i = (int)(long)item;
    while (!atomic_load(&c->gate))
        nap(1000);
    atomic_fetch_add(&c->ran[i], 1);
    atomic_store(&c->order[atomic_fetch_add(&c->next, 1)], i);
    atomic_fetch_add(&c->total, 1);
    if (worker > atomic_load(&c->max_worker))
        atomic_store(&c->max_worker, worker);
}

static void every_item_runs_once(void)
{
    static ctx c;
    sm_jobq *q = NULL;
    memset(&c, 0, sizeof c);
    atomic_store(&c.gate, 1);
    REQUIRE(sm_jobq_create(3, 64, run, &c, &q) == SM_OK);
    for (long i = 0; i < 40; i++)
        CHECK_EQ(sm_jobq_push(q, (void *)i, NULL), SM_OK);
    CHECK(sm_jobq_wait_idle(q, 10));
    CHECK_EQ(atomic_load(&c.total), 40);
    for (int i = 0; i < 40; i++)
        CHECK_EQ(atomic_load(&c.ran[i]), 1);
    CHECK(atomic_load(&c.max_worker) <= 2);
    sm_jobq_destroy(q);
}

static void full_queue_is_elimit_and_fifo(void)
{
    static ctx c;
    sm_jobq *q = NULL;
    size_t pos = 0, queued, running;
    memset(&c, 0, sizeof c);
    REQUIRE(sm_jobq_create(1, 2, run, &c, &q) == SM_OK);
    CHECK_EQ(sm_jobq_push(q, (void *)1L, &pos), SM_OK);   /* taken by the worker, blocks */
    for (int i = 0; i < 100; i++) {
        sm_jobq_stats(q, &queued, &running);
        if (running == 1)
            break;
        nap(2000);
    }
    CHECK_EQ(running, 1);
    CHECK_EQ(sm_jobq_push(q, (void *)2L, &pos), SM_OK);
    CHECK_EQ(pos, 1);
    CHECK_EQ(sm_jobq_push(q, (void *)3L, &pos), SM_OK);
    CHECK_EQ(pos, 2);
    CHECK_EQ(sm_jobq_push(q, (void *)4L, &pos), SM_ELIMIT);
    sm_jobq_stats(q, &queued, &running);
    CHECK_EQ(queued, 2);
    atomic_store(&c.gate, 1);
    CHECK(sm_jobq_wait_idle(q, 10));
    CHECK_EQ(atomic_load(&c.order[0]), 1);
    CHECK_EQ(atomic_load(&c.order[1]), 2);
    CHECK_EQ(atomic_load(&c.order[2]), 3);
    CHECK_EQ(atomic_load(&c.ran[4]), 0);
    sm_jobq_destroy(q);
}

static void remove_takes_a_waiting_item(void)
{
    static ctx c;
    sm_jobq *q = NULL;
    size_t running = 0;
    memset(&c, 0, sizeof c);
    REQUIRE(sm_jobq_create(1, 8, run, &c, &q) == SM_OK);
    CHECK_EQ(sm_jobq_push(q, (void *)1L, NULL), SM_OK);
    for (int i = 0; i < 100 && running == 0; i++) {
        sm_jobq_stats(q, NULL, &running);
        nap(2000);
    }
    CHECK_EQ(sm_jobq_push(q, (void *)2L, NULL), SM_OK);
    CHECK_EQ(sm_jobq_push(q, (void *)3L, NULL), SM_OK);
    CHECK_EQ(sm_jobq_push(q, (void *)4L, NULL), SM_OK);
    CHECK_EQ(sm_jobq_remove(q, (void *)3L), 1);
    CHECK_EQ(sm_jobq_remove(q, (void *)3L), 0);
    CHECK_EQ(sm_jobq_remove(q, (void *)1L), 0);   /* running, not waiting */
    atomic_store(&c.gate, 1);
    CHECK(sm_jobq_wait_idle(q, 10));
    CHECK_EQ(atomic_load(&c.total), 3);
    CHECK_EQ(atomic_load(&c.ran[3]), 0);
    CHECK_EQ(atomic_load(&c.order[1]), 2);
    CHECK_EQ(atomic_load(&c.order[2]), 4);
    sm_jobq_destroy(q);
}

static atomic_int dropped[8];
static void drop(void *ud, void *item)
{
    (void)ud;
    atomic_fetch_add(&dropped[(long)item], 1);
}

static void close_drops_waiting_items_and_refuses_new(void)
{
    static ctx c;
    sm_jobq *q = NULL;
    size_t running = 0;
    memset(&c, 0, sizeof c);
    REQUIRE(sm_jobq_create(1, 8, run, &c, &q) == SM_OK);
    CHECK_EQ(sm_jobq_push(q, (void *)1L, NULL), SM_OK);
    for (int i = 0; i < 100 && running == 0; i++) {
        sm_jobq_stats(q, NULL, &running);
        nap(2000);
    }
    CHECK_EQ(sm_jobq_push(q, (void *)2L, NULL), SM_OK);
    CHECK_EQ(sm_jobq_push(q, (void *)3L, NULL), SM_OK);
    sm_jobq_close(q, drop, NULL);
    CHECK_EQ(atomic_load(&dropped[2]), 1);
    CHECK_EQ(atomic_load(&dropped[3]), 1);
    CHECK_EQ(atomic_load(&dropped[1]), 0);
    CHECK_EQ(sm_jobq_push(q, (void *)4L, NULL), SM_ECANCELED);
    CHECK_EQ(sm_jobq_wait_idle(q, 0.05), 0);   /* item 1 still runs */
    atomic_store(&c.gate, 1);
    CHECK_EQ(sm_jobq_wait_idle(q, 10), 1);
    CHECK_EQ(atomic_load(&c.ran[1]), 1);
    sm_jobq_destroy(q);
}

static void inline_mode_runs_in_push(void)
{
    static ctx c;
    sm_jobq *q = NULL;
    memset(&c, 0, sizeof c);
    atomic_store(&c.gate, 1);
    REQUIRE(sm_jobq_create(0, 1, run, &c, &q) == SM_OK);
    CHECK_EQ(sm_jobq_push(q, (void *)5L, NULL), SM_OK);
    CHECK_EQ(atomic_load(&c.ran[5]), 1);   /* already done when push returns */
    CHECK_EQ(sm_jobq_push(q, (void *)6L, NULL), SM_OK);
    CHECK_EQ(atomic_load(&c.total), 2);
    sm_jobq_close(q, NULL, NULL);
    CHECK_EQ(sm_jobq_push(q, (void *)7L, NULL), SM_ECANCELED);
    sm_jobq_destroy(q);
}

static void bad_arguments(void)
{
    sm_jobq *q = (sm_jobq *)1;
    CHECK_EQ(sm_jobq_create(1, 0, run, NULL, &q), SM_EINVAL);
    CHECK(q == NULL);
    CHECK_EQ(sm_jobq_create(-1, 4, run, NULL, &q), SM_EINVAL);
    sm_jobq_destroy(NULL);
}

TEST_MAIN("jobq", T(every_item_runs_once), T(full_queue_is_elimit_and_fifo),
          T(remove_takes_a_waiting_item), T(close_drops_waiting_items_and_refuses_new),
          T(inline_mode_runs_in_push), T(bad_arguments))
