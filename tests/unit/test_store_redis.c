/* Tests of the shared queue's settings (server/redis_conn.c, server/config.c) that need no
 * Redis server: URL parsing and --queue taking either a capacity or a redis:// URL. The
 * queue itself is tested against a real redis-server by tests/api/redis_*.sh. */
#include <string.h>
#include "check.h"
#include "server/backend.h"
#include "server/config.h"

static void url_parsing(void)
{
    char host[64], err[256];
    int port = 0, db = -1;
    CHECK_EQ(sm_redis_parse_url("redis://10.0.0.5:6380/2", host, sizeof host, &port, &db, err,
                                sizeof err), 0);
    CHECK_STR(host, "10.0.0.5");
    CHECK_EQ(port, 6380);
    CHECK_EQ(db, 2);
    CHECK_EQ(sm_redis_parse_url("redis://cache", host, sizeof host, &port, &db, err,
                                sizeof err), 0);
    CHECK_STR(host, "cache");
    CHECK_EQ(port, 6379);
    CHECK_EQ(db, 0);
    CHECK_EQ(sm_redis_parse_url("redis://cache/", host, sizeof host, &port, &db, err,
                                sizeof err), 0);
    CHECK_EQ(db, 0);
    CHECK_EQ(sm_redis_parse_url("http://cache", host, sizeof host, &port, &db, err, sizeof err),
             -1);
    CHECK(strstr(err, "redis://host[:port][/db]") != NULL);
    CHECK_EQ(sm_redis_parse_url("redis://:6379", host, sizeof host, &port, &db, err, sizeof err),
             -1);
    CHECK_EQ(sm_redis_parse_url("redis://h:0", host, sizeof host, &port, &db, err, sizeof err),
             -1);
    CHECK_EQ(sm_redis_parse_url("redis://h:70000", host, sizeof host, &port, &db, err,
                                sizeof err), -1);
    CHECK_EQ(sm_redis_parse_url("redis://h:12x", host, sizeof host, &port, &db, err,
                                sizeof err), -1);
    CHECK(strstr(err, "port must be in 1..65535") != NULL);
    CHECK_EQ(sm_redis_parse_url("redis://h/db1", host, sizeof host, &port, &db, err,
                                sizeof err), -1);
    CHECK_EQ(sm_redis_parse_url("redis://user:pw@h", host, sizeof host, &port, &db, err,
                                sizeof err), -1);
    CHECK(strstr(err, "passwords") != NULL);
    CHECK_EQ(sm_redis_parse_url("redis://averyveryveryveryveryveryveryveryveryveryverylonghostname",
                                host, 16, &port, &db, err, sizeof err), -1);
}

static void queue_flag(void)
{
    sm_config c;
    char err[256];
    sm_config_default(&c);
    CHECK_STR(c.queue_url, "");
    CHECK_STR(c.queue_prefix, "shellmesh:");
    CHECK_EQ(c.claim_timeout, 30);
    CHECK_EQ(c.max_attempts, 3);
    {
        char *a[] = {"shelld", "--queue", "32", "--queue", "redis://127.0.0.1:7000/1",
                     "--queue-prefix", "studio:", "--claim-timeout", "5", "--max-attempts",
                     "4", NULL};
        CHECK_EQ(sm_config_parse(&c, 11, a, err, sizeof err), 0);
        CHECK_EQ(c.queue, 32);
        CHECK_STR(c.queue_url, "redis://127.0.0.1:7000/1");
        CHECK_STR(c.queue_prefix, "studio:");
        CHECK_EQ(c.claim_timeout, 5);
        CHECK_EQ(c.max_attempts, 4);
    }
    {
        char *a[] = {"shelld", "--queue-url=redis://h", "--max-attempts", "0", NULL};
        CHECK_EQ(sm_config_parse(&c, 4, a, err, sizeof err), -1);
        CHECK_STR(c.queue_url, "redis://h");
        CHECK(strstr(err, "--max-attempts must be an integer in 1..100") != NULL);
    }
    {
        char *a[] = {"shelld", "--queue", "rediss://h", NULL};
        CHECK_EQ(sm_config_parse(&c, 3, a, err, sizeof err), -1);
        CHECK(strstr(err, "--queue must be an integer") != NULL);
    }
    CHECK(strstr(sm_config_help(), "--queue-url") != NULL);
}

TEST_MAIN("store_redis", T(url_parsing), T(queue_flag))
