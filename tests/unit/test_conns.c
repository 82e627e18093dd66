/* Tests of the connection limits and deadlines (server/conns.c) without sockets: admission
 * by total, per-address and reserve limits, the counts freed at close, the header deadline
 * and the minimum upload rate (fd -1: nothing is shut down, the sweep only counts), and the
 * settings' checks (server/config.c). The real daemon: tests/api/slow_clients.sh. */
#include <arpa/inet.h>
#include <netinet/in.h>
#include <string.h>
#include "check.h"
#include "server/config.h"
#include "server/conns.h"
#include "server/metrics.h"
#include "server/util.h"

static struct sockaddr_in v4(const char *ip)
{
    struct sockaddr_in a;
    memset(&a, 0, sizeof a);
    a.sin_family = AF_INET;
    inet_pton(AF_INET, ip, &a.sin_addr);
    return a;
}

#define SA(a) ((const struct sockaddr *)(const void *)&(a)), (socklen_t)sizeof(a)

static void limits(void)
{
    sm_config cfg;
    sm_metrics m;
    sm_conns *c;
    sm_conn *k[20];
    struct sockaddr_in a = v4("10.0.0.1"), b = v4("10.0.0.2"), n = v4("10.0.0.9");
    struct sockaddr_in6 mapped;
    int i;
    sm_config_default(&cfg);
    cfg.max_conns = 16;
    cfg.max_conns_per_ip = 8;
    cfg.conn_reserve = 4;
    sm_metrics_init(&m);
    CHECK_EQ(sm_conns_create(&cfg, &m, 0, &c), SM_OK);
    for (i = 0; i < 8; i++) {
        CHECK_EQ(sm_conns_admit(c, SA(a)), 1);
        k[i] = sm_conns_open(c, -1, SA(a), 0);
    }
    CHECK_EQ(sm_conns_admit(c, SA(a)), 0);   /* per address */
    CHECK_EQ(atomic_load(&m.conn_refused[SM_CONN_PER_IP]), 1);
    /* the same address as IPv4-mapped IPv6 counts as one */
    memset(&mapped, 0, sizeof mapped);
    mapped.sin6_family = AF_INET6;
    inet_pton(AF_INET6, "::ffff:10.0.0.1", &mapped.sin6_addr);
    CHECK_EQ(sm_conns_admit(c, SA(mapped)), 0);
    for (i = 8; i < 12; i++) {   /* b fills up to max_conns - reserve */
        CHECK_EQ(sm_conns_admit(c, SA(b)), 1);
        k[i] = sm_conns_open(c, -1, SA(b), 0);
    }
    CHECK_EQ(sm_conns_count(c), 12);
    CHECK_EQ(sm_conns_admit(c, SA(b)), 0);   /* reserve: b holds some already */
    CHECK_EQ(atomic_load(&m.conn_refused[SM_CONN_RESERVE]), 1);
    for (i = 12; i < 16; i++) {   /* new addresses take the reserve */
        struct sockaddr_in x = v4(i == 12 ? "10.0.0.9" : i == 13 ? "10.0.1.1"
                                  : i == 14 ? "10.0.1.2" : "10.0.1.3");
        CHECK_EQ(sm_conns_admit(c, SA(x)), 1);
        k[i] = sm_conns_open(c, -1, SA(x), 0);
    }
    CHECK_EQ(sm_conns_admit(c, SA(n)), 0);   /* the total */
    CHECK_EQ(atomic_load(&m.conn_refused[SM_CONN_TOTAL]), 1);
    for (i = 0; i < 16; i++)
        sm_conns_close(c, k[i]);
    CHECK_EQ(sm_conns_count(c), 0);
    for (i = 0; i < 6; i++) {   /* counts were freed: a is admitted again */
        CHECK_EQ(sm_conns_admit(c, SA(a)), 1);
        k[i] = sm_conns_open(c, -1, SA(a), 0);
    }
    for (i = 0; i < 6; i++)
        sm_conns_close(c, k[i]);
    sm_conns_close(c, NULL);
    sm_conns_destroy(c);
    sm_conns_destroy(NULL);
    sm_metrics_destroy(&m);
}

static void deadlines(void)
{
    sm_config cfg;
    sm_metrics m;
    sm_conns *c;
    sm_conn *hdr, *busy, *slow, *fast, *idle;
    struct sockaddr_in a = v4("10.0.0.1");
    sm_config_default(&cfg);
    cfg.header_timeout = 5;
    cfg.min_upload_rate = 1000;
    sm_metrics_init(&m);
    CHECK_EQ(sm_conns_create(&cfg, &m, 0, &c), SM_OK);
    hdr = sm_conns_open(c, -1, SA(a), 100);
    busy = sm_conns_open(c, -1, SA(a), 100);
    sm_conn_busy(c, busy);
    slow = sm_conns_open(c, -1, SA(a), 100);
    sm_conn_body_start(c, slow, 100);
    sm_conn_body_bytes(c, slow, 4000);   /* 4000 bytes in 6 s < 1000 bytes/s */
    fast = sm_conns_open(c, -1, SA(a), 100);
    sm_conn_body_start(c, fast, 100);
    sm_conn_body_bytes(c, fast, 9000);
    idle = sm_conns_open(c, -1, SA(a), 100);
    sm_conn_busy(c, idle);
    sm_conn_idle(c, idle, 103);          /* answered at 103: next header due by 108 */
    CHECK_EQ(sm_conns_sweep(c, 104.9), 0);   /* within the header timeout: nothing */
    CHECK_EQ(sm_conns_sweep(c, 106), 2);     /* hdr (header) and slow (rate) */
    CHECK_EQ(atomic_load(&m.conn_closed[SM_CONN_HEADER_TIMEOUT]), 1);
    CHECK_EQ(atomic_load(&m.conn_closed[SM_CONN_SLOW_UPLOAD]), 1);
    CHECK_EQ(sm_conns_sweep(c, 107), 0);     /* each is shut down once */
    CHECK_EQ(sm_conns_sweep(c, 108.5), 1);   /* idle's next header is late */
    CHECK_EQ(sm_conns_sweep(c, 1000), 1);    /* fast's average fell below the rate */
    sm_conns_close(c, hdr);
    sm_conns_close(c, busy);
    sm_conns_close(c, slow);
    sm_conns_close(c, fast);
    sm_conns_close(c, idle);
    sm_conns_destroy(c);
    /* the header deadline is capped by --conn-timeout */
    cfg.conn_timeout = 2;
    CHECK_EQ(sm_conns_create(&cfg, &m, 0, &c), SM_OK);
    hdr = sm_conns_open(c, -1, SA(a), 0);
    CHECK_EQ(sm_conns_sweep(c, 2.5), 1);
    sm_conns_close(c, hdr);
    sm_conns_destroy(c);
    sm_metrics_destroy(&m);
}

static void settings(void)
{
    sm_config c;
    char err[256];
    sm_config_default(&c);
    CHECK_EQ(c.max_conns, 1024);
    CHECK_EQ(c.max_conns_per_ip, 64);
    CHECK_EQ(c.conn_reserve, 64);
    CHECK_EQ(c.header_timeout, 10);
    CHECK_EQ(c.min_upload_rate, 1024);
    CHECK_EQ(c.linger_bytes, (size_t)64 << 20);
    CHECK_EQ(c.linger_seconds, 10);
    {
        char *a[] = {"shelld", "--max-conns", "100", "--conn-reserve", "100", NULL};
        CHECK_EQ(sm_config_parse(&c, 5, a, err, sizeof err), -1);
        CHECK(strstr(err, "--conn-reserve (100) must be below --max-conns (100)") != NULL);
    }
    {
        char *a[] = {"shelld", "--max-conns-per-ip", "0", NULL};
        CHECK_EQ(sm_config_parse(&c, 3, a, err, sizeof err), -1);
        CHECK(strstr(err, "--max-conns-per-ip must be an integer in 1..100000") != NULL);
    }
    {
        char *a[] = {"shelld", "--header-timeout", "0.1", NULL};
        CHECK_EQ(sm_config_parse(&c, 3, a, err, sizeof err), -1);
        CHECK(strstr(err, "--header-timeout must be a number of seconds in 0.5..3600") != NULL);
    }
    {
        char *a[] = {"shelld", "--max-conns", "200", "--conn-reserve", "10",
                     "--min-upload-rate", "4K", "--linger-bytes", "0",
                     "--linger-seconds", "2.5", NULL};
        sm_config_default(&c);
        CHECK_EQ(sm_config_parse(&c, 11, a, err, sizeof err), 0);
        CHECK_EQ(c.max_conns, 200);
        CHECK_EQ(c.conn_reserve, 10);
        CHECK_EQ(c.min_upload_rate, 4096);
        CHECK_EQ(c.linger_bytes, 0);
        CHECK_EQ(c.linger_seconds, 2.5);
    }
}

/* An admission holds its slot until its connection is set up, or PENDING_TTL (2 s). */
static void pending(void)
{
    sm_config cfg;
    sm_conns *c;
    sm_conn *k;
    struct sockaddr_in a = v4("10.0.0.1");
    sm_config_default(&cfg);
    cfg.max_conns_per_ip = 2;
    CHECK_EQ(sm_conns_create(&cfg, NULL, 0, &c), SM_OK);
    CHECK_EQ(sm_conns_admit(c, SA(a)), 1);
    CHECK_EQ(sm_conns_admit(c, SA(a)), 1);
    CHECK_EQ(sm_conns_admit(c, SA(a)), 0);   /* two admitted, none set up yet */
    k = sm_conns_open(c, -1, SA(a), sm_util_mono() + 3);   /* takes one admission */
    CHECK_EQ(sm_conns_admit(c, SA(a)), 0);
    CHECK_EQ(sm_conns_sweep(c, sm_util_mono() + 3), 0);   /* the other one is forgotten */
    CHECK_EQ(sm_conns_admit(c, SA(a)), 1);
    sm_conns_close(c, k);
    sm_conns_destroy(c);
}

TEST_MAIN("conns", T(limits), T(deadlines), T(settings), T(pending))
