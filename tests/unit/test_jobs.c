/* Tests of server/jobs.c: the job store's life cycle, events, waiters, TTL, byte cap,
 * deadlines and heartbeats, without any HTTP. */
#include <cJSON.h>
#include <string.h>
#include "check.h"
#include "core/alloc.h"
#include "proto/params.h"
#include "server/jobs.h"

static sm_job *new_job(sm_store *s)
{
    sm_params p;
    sm_job *j = NULL;
    unsigned char *up = sm_malloc_array(16, 1);
    memset(up, 7, 16);
    sm_params_default(&p);
    REQUIRE(sm_job_create(&p, SM_TET_MSH, up, 16, &j) == SM_OK);
    sm_store_insert(s, j);
    return j;
}

static sm_result *fake_result(size_t np, size_t ntet)
{
    sm_result *res = sm_calloc_array(1, sizeof *res);
    REQUIRE(res && sm_tetmesh_create(np, ntet, &res->tets) == SM_OK);
    return res;
}

static char *dupstr(const char *s)
{
    char *d = sm_malloc_array(strlen(s) + 1, 1);
    strcpy(d, s);
    return d;
}

static int event_is(const sm_job *j, size_t i, const char *type)
{
    char want[64];
    snprintf(want, sizeof want, "id: %zu\nevent: %s\n", i + 1, type);
    return i < j->events.n && strncmp(j->events.frames[i], want, strlen(want)) == 0;
}

typedef struct counter {
    sm_waiter w;
    int wakes;
} counter;

static void on_wake(sm_waiter *w)
{
    ((counter *)w->ud)->wakes++;
}

static void life_cycle_and_events(void)
{
    sm_store s;
    sm_job *j, *g;
    char *json;
    cJSON *o;
    size_t count[5], bytes;
    REQUIRE(sm_store_init(&s, 1 << 20, 60, 100, NULL) == SM_OK);
    j = new_job(&s);
    CHECK(sm_util_is_id(j->id));
    g = sm_store_get(&s, j->id);
    CHECK(g == j);
    sm_job_unref(&s, g);
    CHECK(sm_store_get(&s, "0123456789abcdef0123456789abcdef") == NULL);
    CHECK(sm_store_get(&s, "../etc") == NULL);
    CHECK(event_is(j, 0, "queued"));
    CHECK_EQ(sm_job_begin(&s, j, 1), 1);
    CHECK_EQ(sm_job_state_get(&s, j), SM_JOB_RUNNING);
    CHECK(event_is(j, 1, "started"));
    CHECK_EQ(sm_job_begin(&s, j, 1), 0);   /* not queued any more */
    /* progress: throttled to steps of 0.02 within a stage, always on a stage change */
    for (int i = 0; i <= 100; i++)
        sm_job_progress(&s, j, "sdf", i / 1000.0);
    CHECK_EQ(j->events.n, 2 + 5);   /* at 0, 0.02, 0.041, 0.062, 0.083 */
    sm_job_progress(&s, j, "extrude", 0);
    REQUIRE(event_is(j, 7, "progress"));
    CHECK(strstr(j->events.frames[7], "\"stage\":\"extrude\"") != NULL);
    sm_store_stats(&s, count, &bytes);
    CHECK_EQ(count[SM_JOB_RUNNING], 1);
    sm_job_succeed(&s, j, fake_result(10, 5), dupstr("{\"tets\":5}"));
    CHECK_EQ(sm_job_state_get(&s, j), SM_JOB_SUCCEEDED);
    CHECK(event_is(j, 8, "diagnostics"));
    CHECK(event_is(j, 9, "succeeded"));
    CHECK_EQ(j->events.n, 10);
    sm_store_stats(&s, count, &bytes);
    CHECK_EQ(count[SM_JOB_SUCCEEDED], 1);
    CHECK_EQ(count[SM_JOB_RUNNING], 0);
    CHECK(bytes >= 10 * 24 + 5 * 24);
    json = sm_job_json(&s, j);
    REQUIRE(json != NULL);
    o = sm__json_parse(json, strlen(json), NULL);
    REQUIRE(o != NULL);
    CHECK_STR(cJSON_GetObjectItem(o, "status")->valuestring, "succeeded");
    CHECK_EQ(cJSON_GetObjectItem(cJSON_GetObjectItem(o, "diagnostics"), "tets")->valuedouble, 5);
    CHECK_EQ(cJSON_GetObjectItem(o, "progress")->valuedouble, 1);
    CHECK_EQ(cJSON_GetObjectItem(o, "input_bytes")->valuedouble, 16);
    CHECK(cJSON_IsString(cJSON_GetObjectItem(o, "finished_at")));
    CHECK(strstr(cJSON_GetObjectItem(cJSON_GetObjectItem(o, "links"), "result")->valuestring,
                 j->id) != NULL);
    {
        char want[64];
        snprintf(want, sizeof want, "/jobs/%s/preview.png", j->id);
        CHECK_STR(cJSON_GetObjectItem(cJSON_GetObjectItem(o, "links"), "preview")->valuestring,
                  want);
    }
    cJSON_Delete(o);
    sm_free(json);
    sm_store_remove(&s, j);
    CHECK(sm_store_get(&s, j->id) == NULL);
    sm_job_unref(&s, j);   /* the creator's reference: frees the job */
    sm_store_destroy(&s);
}

static void failure_and_cancel(void)
{
    sm_store s;
    sm_job *a, *b;
    char *json;
    REQUIRE(sm_store_init(&s, 1 << 20, 60, 100, NULL) == SM_OK);
    a = new_job(&s);
    b = new_job(&s);
    CHECK(strcmp(a->id, b->id) != 0);
    sm_job_begin(&s, a, 0);
    sm_job_fail(&s, a, SM_PB_MESH, "mesh is not closed: 3 boundary edges");
    CHECK_EQ(sm_job_state_get(&s, a), SM_JOB_FAILED);
    CHECK(event_is(a, 2, "failed"));
    CHECK(strstr(a->events.frames[2], "boundary edges") != NULL);
    json = sm_job_json(&s, a);
    CHECK(strstr(json, "\"error\":{\"type\":\"urn:shellmesh:problem:invalid-mesh\"") != NULL);
    sm_free(json);
    sm_job_canceled(&s, a, SM_CANCEL_CLIENT);   /* already final: ignored */
    CHECK_EQ(sm_job_state_get(&s, a), SM_JOB_FAILED);
    /* a queued job whose cancel flag is set never starts */
    sm_job_request_cancel(b, SM_CANCEL_CLIENT);
    sm_job_request_cancel(b, SM_CANCEL_SHUTDOWN);   /* the first reason stays */
    CHECK_EQ(atomic_load(&b->cancel_reason), SM_CANCEL_CLIENT);
    CHECK_EQ(sm_job_begin(&s, b, 0), 0);
    CHECK_EQ(sm_job_state_get(&s, b), SM_JOB_CANCELED);
    CHECK(event_is(b, 1, "canceled"));
    CHECK(strstr(b->events.frames[1], "\"reason\":\"client\"") != NULL);
    CHECK_EQ(b->error_kind, SM_PB_CANCELED);
    sm_job_unref(&s, a);
    sm_job_unref(&s, b);
    sm_store_destroy(&s);
}

static void waiters_are_woken(void)
{
    sm_store s;
    sm_job *j;
    counter c, other;
    REQUIRE(sm_store_init(&s, 1 << 20, 60, 100, NULL) == SM_OK);
    j = new_job(&s);
    memset(&c, 0, sizeof c);
    memset(&other, 0, sizeof other);
    c.w.wake = on_wake;
    c.w.ud = &c;
    c.w.job = j;
    other.w.wake = on_wake;
    other.w.ud = &other;
    other.w.job = NULL;
    sm_store_watch(&s, &c.w);
    sm_store_watch(&s, &other.w);
    sm_job_begin(&s, j, 0);
    CHECK_EQ(c.wakes, 0);   /* not armed */
    sm_store_lock(&s);
    c.w.armed = 1;
    other.w.armed = 1;
    sm_store_unlock(&s);
    sm_job_progress(&s, j, "sdf", 0.5);
    CHECK_EQ(c.wakes, 1);
    CHECK_EQ(c.w.armed, 0);
    CHECK_EQ(other.wakes, 0);   /* watches another job */
    sm_job_progress(&s, j, "sdf", 0.6);
    CHECK_EQ(c.wakes, 1);       /* disarmed until it sleeps again */
    sm_store_close(&s);
    CHECK_EQ(other.wakes, 1);
    CHECK_EQ(s.closing, 1);
    sm_store_unwatch(&s, &c.w);
    sm_store_unwatch(&s, &other.w);
    CHECK(s.waiters == NULL);
    sm_job_unref(&s, j);
    sm_store_destroy(&s);
}

static void ttl_deadline_and_heartbeat(void)
{
    sm_store s;
    sm_job *a, *b;
    counter c;
    char id[SM_ID_LEN + 1];
    REQUIRE(sm_store_init(&s, 1 << 20, 60, 5, NULL) == SM_OK);
    a = new_job(&s);
    b = new_job(&s);
    memcpy(id, a->id, sizeof id);
    sm_job_begin(&s, a, 0);
    sm_job_fail(&s, a, SM_PB_MESH, "x");
    sm_job_begin(&s, b, 1);
    sm_job_unref(&s, a);   /* only the table holds a now */
    memset(&c, 0, sizeof c);
    c.w.wake = on_wake;
    c.w.ud = &c;
    c.w.job = b;
    c.w.heartbeat = 1;
    c.w.last_write = sm_util_mono();
    sm_store_watch(&s, &c.w);
    sm_store_lock(&s);
    c.w.armed = 1;
    sm_store_unlock(&s);
    sm_store_tick(&s, sm_util_mono() + 1, 15);
    CHECK_EQ(c.wakes, 0);
    CHECK_EQ(atomic_load(&b->cancel), 0);
    CHECK(sm_store_get(&s, id) != NULL);
    sm_job_unref(&s, a);
    sm_store_tick(&s, sm_util_mono() + 61, 15);   /* TTL, deadline and heartbeat all due */
    CHECK(sm_store_get(&s, id) == NULL);         /* expired (and freed) */
    CHECK_EQ(atomic_load(&b->cancel), 1);
    CHECK_EQ(atomic_load(&b->cancel_reason), SM_CANCEL_TIMEOUT);
    CHECK_EQ(c.wakes, 1);
    CHECK_EQ(c.w.hb_due, 1);
    CHECK_EQ(sm_job_state_get(&s, b), SM_JOB_RUNNING);   /* running jobs never expire */
    sm_store_unwatch(&s, &c.w);
    sm_job_unref(&s, b);
    sm_store_destroy(&s);
}

static void byte_cap_evicts_oldest(void)
{
    sm_store s;
    sm_job *a, *b, *c;
    char ida[SM_ID_LEN + 1];
    size_t count[5], bytes;
    /* one result of 1000 points + 1000 tets is ~48 kB: the cap holds one, not two */
    REQUIRE(sm_store_init(&s, 70000, 60, 100, NULL) == SM_OK);
    a = new_job(&s);
    b = new_job(&s);
    c = new_job(&s);
    memcpy(ida, a->id, sizeof ida);
    sm_job_begin(&s, a, 0);
    sm_job_succeed(&s, a, fake_result(1000, 1000), NULL);
    sm_job_unref(&s, a);
    sm_job_begin(&s, b, 0);
    sm_job_succeed(&s, b, fake_result(1000, 1000), NULL);
    CHECK(sm_store_get(&s, ida) == NULL);   /* evicted */
    sm_store_stats(&s, count, &bytes);
    CHECK_EQ(count[SM_JOB_SUCCEEDED], 1);
    CHECK(bytes > 48000 && bytes <= 70000);
    /* a result larger than the whole cap fails its job instead */
    sm_job_begin(&s, c, 0);
    sm_job_succeed(&s, c, fake_result(5000, 5000), NULL);
    CHECK_EQ(sm_job_state_get(&s, c), SM_JOB_FAILED);
    CHECK_EQ(c->error_kind, SM_PB_RESULT_LIMIT);
    CHECK(strstr(c->error_json, "more than the server's result store holds") != NULL);
    CHECK(sm_store_get(&s, b->id) == b);   /* still there */
    sm_job_unref(&s, b);
    sm_job_unref(&s, b);
    sm_job_unref(&s, c);
    sm_store_destroy(&s);
}

TEST_MAIN("jobs", T(life_cycle_and_events), T(failure_and_cancel), T(waiters_are_woken),
          T(ttl_deadline_and_heartbeat), T(byte_cap_evicts_oldest))
