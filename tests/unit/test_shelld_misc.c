/* Tests of the daemon's small modules: problem+json (server/problem.c), Prometheus text
 * (server/metrics.c), ids and constant-time comparison (server/util.c), settings
 * (server/config.c). */
#include <cJSON.h>
#include <stdlib.h>
#include <string.h>
#include "check.h"
#include "core/alloc.h"
#include "proto/params.h"
#include "server/config.h"
#include "server/metrics.h"
#include "server/problem.h"
#include "server/util.h"

static void problem_documents(void)
{
    char *s = sm_problem_json(SM_PB_PARAMS, "parameter 'layers' must be \"1..64\"", "/shell",
                              NULL);
    cJSON *o;
    REQUIRE(s != NULL);
    o = sm__json_parse(s, strlen(s), NULL);
    REQUIRE(o != NULL);
    CHECK_STR(cJSON_GetObjectItem(o, "type")->valuestring,
              "urn:shellmesh:problem:invalid-parameters");
    CHECK_STR(cJSON_GetObjectItem(o, "title")->valuestring, "Invalid parameters");
    CHECK_EQ(cJSON_GetObjectItem(o, "status")->valuedouble, 422);
    CHECK_STR(cJSON_GetObjectItem(o, "detail")->valuestring,
              "parameter 'layers' must be \"1..64\"");
    CHECK_STR(cJSON_GetObjectItem(o, "instance")->valuestring, "/shell");
    CHECK(cJSON_GetObjectItem(o, "job") == NULL);
    cJSON_Delete(o);
    sm_free(s);
    CHECK_EQ(sm_problem_status(SM_PB_LENGTH), 411);
    CHECK_EQ(sm_problem_status(SM_PB_TOO_LARGE), 413);
    CHECK_EQ(sm_problem_status(SM_PB_MEDIA), 415);
    CHECK_EQ(sm_problem_status(SM_PB_QUEUE_FULL), 503);
    CHECK_EQ(sm_problem_status(SM_PB_TOO_MANY), 429);
    CHECK_EQ(sm_problem_status(SM_PB_UNAUTHORIZED), 401);
    CHECK_EQ(sm_problem_status((sm_problem)999), 500);
    for (int i = 0; i < SM_PB_COUNT; i++) {
        int st = sm_problem_status((sm_problem)i);
        CHECK(st >= 400 && st < 600);
        CHECK(strlen(sm_problem_slug((sm_problem)i)) > 0);
    }
}

static void metrics_text(void)
{
    sm_metrics m;
    sm_metrics_gauges g;
    char buf[16384];
    size_t n, small;
    sm_metrics_init(&m);
    memset(&g, 0, sizeof g);
    g.jobs[0] = 3;
    g.jobs[2] = 7;
    g.queue_depth = 3;
    g.workers = 2;
    atomic_store(&m.submitted, 11);
    sm_metrics_job_done(&m, SM_OUT_SUCCEEDED, 0.3);
    sm_metrics_job_done(&m, SM_OUT_SUCCEEDED, 7);
    sm_metrics_job_done(&m, SM_OUT_FAILED, 1000);
    sm_metrics_reject(&m, SM_PB_QUEUE_FULL);
    sm_metrics_reject(&m, SM_PB_QUEUE_FULL);
    n = sm_metrics_render(&m, &g, buf, sizeof buf);
    CHECK(n < sizeof buf);
    CHECK_EQ(strlen(buf), n);
    CHECK(strstr(buf, "shelld_jobs{state=\"queued\"} 3\n") != NULL);
    CHECK(strstr(buf, "shelld_jobs{state=\"succeeded\"} 7\n") != NULL);
    CHECK(strstr(buf, "shelld_jobs_submitted_total 11\n") != NULL);
    CHECK(strstr(buf, "shelld_jobs_finished_total{outcome=\"succeeded\"} 2\n") != NULL);
    CHECK(strstr(buf, "shelld_job_duration_seconds_bucket{le=\"0.25\"} 0\n") != NULL);
    CHECK(strstr(buf, "shelld_job_duration_seconds_bucket{le=\"0.5\"} 1\n") != NULL);
    CHECK(strstr(buf, "shelld_job_duration_seconds_bucket{le=\"10\"} 2\n") != NULL);
    CHECK(strstr(buf, "shelld_job_duration_seconds_bucket{le=\"900\"} 2\n") != NULL);
    CHECK(strstr(buf, "shelld_job_duration_seconds_bucket{le=\"+Inf\"} 3\n") != NULL);
    CHECK(strstr(buf, "shelld_job_duration_seconds_sum 1007.300000\n") != NULL);
    CHECK(strstr(buf, "shelld_rejects_total{reason=\"queue-full\",status=\"503\"} 2\n") != NULL);
    CHECK(strstr(buf, "# TYPE shelld_job_duration_seconds histogram\n") != NULL);
    /* too small a buffer: truncated but NUL-terminated, the needed length returned */
    small = sm_metrics_render(&m, &g, buf, 100);
    CHECK_EQ(small, n);
    CHECK_EQ(strlen(buf), 99);
    sm_metrics_destroy(&m);
}

static void ids_and_comparison(void)
{
    char a[SM_ID_LEN + 1], b[SM_ID_LEN + 1];
    char ts[40];
    REQUIRE(sm_util_random_id(a) == 0);
    REQUIRE(sm_util_random_id(b) == 0);
    CHECK_EQ(strlen(a), 32);
    CHECK(sm_util_is_id(a));
    CHECK(strcmp(a, b) != 0);
    CHECK(!sm_util_is_id("0123456789ABCDEF0123456789abcdef"));
    CHECK(!sm_util_is_id("0123456789abcdef0123456789abcde"));
    CHECK(!sm_util_is_id("0123456789abcdef0123456789abcdef0"));
    CHECK(sm_util_ct_equal("secret", 6, "secret", 6));
    CHECK(!sm_util_ct_equal("secreT", 6, "secret", 6));
    CHECK(!sm_util_ct_equal("secret!", 7, "secret", 6));
    CHECK(!sm_util_ct_equal("secre", 5, "secret", 6));
    CHECK(!sm_util_ct_equal("", 0, "secret", 6));
    /* lengths that agree modulo 2^32 are still different lengths */
    CHECK(!sm_util_ct_equal("secret", (size_t)6 + ((size_t)1 << 32), "secret", 6));
    sm_util_rfc3339(1700000000.25, ts, sizeof ts);
    CHECK_STR(ts, "2023-11-14T22:13:20.250Z");
}

/* Details quote client bytes; the document must still be UTF-8 JSON (found by fuzz_params:
 * an unknown parameter name of 0xff bytes, and a '%.64s' cut through a multi-byte
 * character). Valid characters are kept, each invalid byte becomes U+FFFD. */
static void problem_documents_are_utf8(void)
{
    const char *detail = "unknown parameter 'lay\xff\xfe' caf\xc3\xa9 \xe2\x82 \xed\xa0\x80 "
                         "\xc0\xaf \xf0\x9f\x98\x80";
    char *s = sm_problem_json(SM_PB_PARAMS, detail, "/jobs/\x80x", NULL);
    cJSON *o;
    REQUIRE(s != NULL);
    for (const unsigned char *u = (const unsigned char *)s; *u; u++)
        CHECK(*u != 0xff && *u != 0xfe && *u != 0xc0 && *u != 0xed);
    o = sm__json_parse(s, strlen(s), NULL);
    REQUIRE(o != NULL);
    CHECK_STR(cJSON_GetObjectItem(o, "detail")->valuestring,
              "unknown parameter 'lay\xef\xbf\xbd\xef\xbf\xbd' caf\xc3\xa9 "
              "\xef\xbf\xbd\xef\xbf\xbd \xef\xbf\xbd\xef\xbf\xbd\xef\xbf\xbd "
              "\xef\xbf\xbd\xef\xbf\xbd \xf0\x9f\x98\x80");
    CHECK_STR(cJSON_GetObjectItem(o, "instance")->valuestring, "/jobs/\xef\xbf\xbdx");
    cJSON_Delete(o);
    sm_free(s);
    /* out of memory: no document, no leak */
    sm_alloc_fail_after(1);
    CHECK(sm_problem_json(SM_PB_PARAMS, detail, "/x", NULL) == NULL);
    sm_alloc_fail_after(2);
    CHECK(sm_problem_json(SM_PB_PARAMS, detail, "/x", NULL) == NULL);
    sm_alloc_fail_after(0);
}

/* --token-file: the first line, trailing whitespace dropped; errors name the file, never
 * the token. */
static void config_token_file(void)
{
    sm_config c;
    char err[512], path[] = "/tmp/sm_token_XXXXXX", longp[] = "/tmp/sm_token_XXXXXX";
    int fd = mkstemp(path), fd2 = mkstemp(longp);
    char big[400];
    REQUIRE(fd >= 0 && fd2 >= 0);
    REQUIRE(write(fd, "s3cr3t-t0ken \r\nsecond line\n", 27) == 27);
    close(fd);
    memset(big, 'k', sizeof big);
    REQUIRE(write(fd2, big, sizeof big) == (ssize_t)sizeof big);
    close(fd2);
    sm_config_default(&c);
    {
        char *a[] = {"shelld", "--token-file", path, NULL};
        CHECK_EQ(sm_config_parse(&c, 3, a, err, sizeof err), 0);
        CHECK_STR(c.token, "s3cr3t-t0ken");
    }
    {
        char *a[] = {"shelld", "--token-file", longp, NULL};
        CHECK_EQ(sm_config_parse(&c, 3, a, err, sizeof err), -1);
        CHECK(strstr(err, "longer than 255 bytes") != NULL);
        CHECK(strstr(err, "kkkk") == NULL);
        CHECK_STR(c.token, "");
    }
    {
        char *a[] = {"shelld", "--token-file", "/nonexistent/token", NULL};
        CHECK_EQ(sm_config_parse(&c, 3, a, err, sizeof err), -1);
        CHECK(strstr(err, "cannot open '/nonexistent/token'") != NULL);
    }
    REQUIRE(truncate(path, 0) == 0);
    {
        char *a[] = {"shelld", "--token-file", path, NULL};
        CHECK_EQ(sm_config_parse(&c, 3, a, err, sizeof err), -1);
        CHECK(strstr(err, "holds no token") != NULL);
    }
    unlink(path);
    unlink(longp);
}

static void config_flags_env_and_errors(void)
{
    sm_config c;
    char err[256];
    char *ok[] = {"shelld", "--port", "9000", "--workers=3", "--max-upload", "2M",
                  "--job-timeout", "1.5", "--token", "abc", "--log-level", "debug", NULL};
    sm_config_default(&c);
    CHECK_STR(c.host, "127.0.0.1");
    CHECK_EQ(c.port, 8080);
    CHECK_EQ(c.heartbeat, 15);
    setenv("SHELLD_QUEUE", "5", 1);
    setenv("SHELLD_PORT", "7000", 1);
    CHECK_EQ(sm_config_parse(&c, 12, ok, err, sizeof err), 0);
    CHECK_EQ(c.port, 9000);   /* flag beats environment */
    CHECK_EQ(c.queue, 5);
    CHECK_EQ(c.workers, 3);
    CHECK_EQ(c.max_upload, 2u << 20);
    CHECK_NEAR(c.job_timeout, 1.5, 0);
    CHECK_STR(c.token, "abc");
    CHECK_EQ(c.log_level, SM_LOG_DEBUG);
    unsetenv("SHELLD_QUEUE");
    unsetenv("SHELLD_PORT");
    {
        char *a[] = {"shelld", "--help", NULL};
        CHECK_EQ(sm_config_parse(&c, 2, a, err, sizeof err), 1);
    }
    {
        char *a[] = {"shelld", "--port", "70000", NULL};
        CHECK_EQ(sm_config_parse(&c, 3, a, err, sizeof err), -1);
        CHECK_STR(err, "argument: --port must be an integer in 0..65535 (got '70000')");
    }
    {
        char *a[] = {"shelld", "--colour", "red", NULL};
        CHECK_EQ(sm_config_parse(&c, 3, a, err, sizeof err), -1);
        CHECK_STR(err, "unknown option '--colour' (see --help)");
    }
    {
        char *a[] = {"shelld", "--queue", NULL};
        CHECK_EQ(sm_config_parse(&c, 2, a, err, sizeof err), -1);
        CHECK_STR(err, "option '--queue' needs a value");
    }
    {
        char *a[] = {"shelld", "--max-upload", "12Q", NULL};
        CHECK_EQ(sm_config_parse(&c, 3, a, err, sizeof err), -1);
    }
    setenv("SHELLD_WORKERS", "zero", 1);
    {
        char *a[] = {"shelld", NULL};
        CHECK_EQ(sm_config_parse(&c, 1, a, err, sizeof err), -1);
        CHECK(strncmp(err, "SHELLD_WORKERS: --workers must be", 33) == 0);
    }
    unsetenv("SHELLD_WORKERS");
    {
        size_t v = 0;
        CHECK_EQ(sm_config_parse_size("64K", &v), 0);
        CHECK_EQ(v, 65536);
        CHECK_EQ(sm_config_parse_size("1G", &v), 0);
        CHECK_EQ(v, 1u << 30);
        CHECK_EQ(sm_config_parse_size("1.5K", &v), 0);
        CHECK_EQ(v, 1536);
        CHECK_EQ(sm_config_parse_size("-1", &v), -1);
        CHECK_EQ(sm_config_parse_size("1.3", &v), -1);
    }
    CHECK(strstr(sm_config_help(), "--max-results-bytes") != NULL);
}

TEST_MAIN("shelld_misc", T(problem_documents), T(problem_documents_are_utf8), T(metrics_text), T(ids_and_comparison),
          T(config_flags_env_and_errors), T(config_token_file))
