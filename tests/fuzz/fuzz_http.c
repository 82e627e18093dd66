/* Fuzz harness: HTTP request handling of the real daemon. LLVMFuzzerInitialize starts the
 * daemon's pieces in this process (job store, one worker, libmicrohttpd on 127.0.0.1, port
 * chosen by the kernel), twice: without a token and with the token "fuzz-token". Each input
 * is raw bytes sent on a fresh connection (first byte: which daemon), the write side is then
 * closed and the answers read until the server closes or goes quiet. Checked: every answer
 * starts with an HTTP/1.x status line, and a problem+json body with a Content-Length is
 * well-formed UTF-8 JSON. Jobs that a valid upload creates run on the worker as usual. */
#include <arpa/inet.h>
#include <cJSON.h>
#include <netinet/in.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>
#include "../../proto/draco.h"
#include "../../server/config.h"
#include "../../server/http.h"
#include "../../server/log.h"
#include "../../server/metrics.h"
#include "../../server/store.h"
#include "../../server/util.h"
#include "fuzz.h"

typedef struct daemon_ {
    sm_config cfg;
    sm_metrics metrics;
    sm_jobstore *js;
    sm_http *http;
    int port;
} daemon_;

static daemon_ D[2];

/* tests/fuzz/replay.c: the daemons run until the process ends, so the replay _exit()s. */
extern const int sm_fuzz_live_threads;
const int sm_fuzz_live_threads = 1;

static void *ticker(void *arg)
{
    (void)arg;
    for (;;) {
        struct timespec ts = {0, 200 * 1000 * 1000};
        nanosleep(&ts, NULL);
        for (int i = 0; i < 2; i++)
            sm_jobstore_tick(D[i].js, sm_util_mono());
    }
    return NULL;
}

static void start(daemon_ *d, const char *token)
{
    char err[256];
    sm_config_default(&d->cfg);
    snprintf(d->cfg.host, sizeof d->cfg.host, "127.0.0.1");
    d->cfg.port = 0;
    d->cfg.workers = 1;
    d->cfg.queue = 2;
    d->cfg.max_upload = (size_t)1 << 20;
    d->cfg.max_vertices = 20000;
    d->cfg.job_timeout = 5;
    d->cfg.result_ttl = 5;
    d->cfg.max_results_bytes = (size_t)8 << 20;
    d->cfg.conn_timeout = 2;
    d->cfg.heartbeat = 0.5;
    d->cfg.decode_memory = (size_t)256 << 20;
    d->cfg.decode_cpu = 2;
    d->cfg.max_streams = 8;
    d->cfg.threads = 1;
    snprintf(d->cfg.token, sizeof d->cfg.token, "%s", token);
    sm_metrics_init(&d->metrics);
    if (sm_jobstore_create(&d->cfg, &d->metrics, 1, &d->js, err, sizeof err) != SM_OK) {
        fprintf(stderr, "fuzz_http: %s\n", err);
        abort();
    }
    if (sm_http_start(&d->cfg, d->js, &d->metrics, &d->http, &d->port, err, sizeof err) !=
        SM_OK) {
        fprintf(stderr, "fuzz_http: %s\n", err);
        abort();
    }
}

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    pthread_t t;
    (void)argc;
    (void)argv;
    signal(SIGPIPE, SIG_IGN);
    sm_log_set_level(getenv("SM_FUZZ_LOG") ? SM_LOG_DEBUG : SM_LOG_ERROR);
    {   /* as shelld does, before any thread: the Draco children come from the zygote */
        sm_report zr;
        sm_report_init(&zr);
        if (sm_draco_zygote_start(&zr) != SM_OK)
            fprintf(stderr, "fuzz_http: %s\n", zr.error);
    }
    start(&D[0], "");
    start(&D[1], "fuzz-token");
    if (pthread_create(&t, NULL, ticker, NULL) != 0)
        abort();
    pthread_detach(t);
    return 0;
}

static double now(void)
{
    return sm_util_mono();
}

/* Checks one answer (the bytes the server sent on this connection). */
static void check_answer(const unsigned char *a, size_t n)
{
    const unsigned char *hend, *body;
    char head[4096];
    size_t hn, blen;
    const char *cl;
    if (n == 0)
        return;   /* closed without an answer (e.g. garbage before any request line) */
    if (n < 12 || memcmp(a, "HTTP/1.", 7) != 0 || a[8] != ' ' || a[9] < '1' || a[9] > '5')
        abort();
    hend = memmem(a, n, "\r\n\r\n", 4);
    if (!hend)
        return;   /* cut off by the time limit */
    hn = (size_t)(hend - a) < sizeof head - 1 ? (size_t)(hend - a) : sizeof head - 1;
    memcpy(head, a, hn);
    head[hn] = '\0';
    body = hend + 4;
    if (!strcasestr(head, "\r\nContent-Type: application/problem+json"))
        return;
    cl = strcasestr(head, "\r\nContent-Length:");
    if (!cl)
        return;
    blen = (size_t)strtoul(cl + 17, NULL, 10);
    if (blen > (size_t)(a + n - body))
        return;   /* a HEAD answer, or cut off */
    if (!sm_fuzz_utf8_ok(body, blen))
        abort();
    {
        char *copy = malloc(blen + 1);
        cJSON *j;
        if (!copy)
            return;
        memcpy(copy, body, blen);
        copy[blen] = '\0';
        j = cJSON_Parse(copy);
        if (!j)
            abort();
        cJSON_Delete(j);
        free(copy);
    }
}

/* 1 once a of n holds a whole answer with a Content-Length body. */
static int answer_complete(const unsigned char *a, size_t n)
{
    const unsigned char *hend = memmem(a, n, "\r\n\r\n", 4);
    char head[2048];
    const char *cl;
    size_t hn;
    if (!hend)
        return 0;
    hn = (size_t)(hend - a) < sizeof head - 1 ? (size_t)(hend - a) : sizeof head - 1;
    memcpy(head, a, hn);
    head[hn] = '\0';
    cl = strcasestr(head, "\r\nContent-Length:");
    return cl && (size_t)(a + n - (hend + 4)) >= (size_t)strtoul(cl + 17, NULL, 10);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    struct sockaddr_in sa;
    static unsigned char ans[1 << 16];
    size_t got = 0, sent = 0;
    double until;
    int fd;
    if (size < 1)
        return 0;
    memset(&sa, 0, sizeof sa);
    sa.sin_family = AF_INET;
    sa.sin_port = htons((uint16_t)D[data[0] & 1].port);
    sa.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    data++;
    size--;
    fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    if (fd < 0)
        return 0;
    if (connect(fd, (struct sockaddr *)&sa, sizeof sa) != 0) {
        close(fd);
        return 0;
    }
    until = now() + 2.0;
    while (sent < size && now() < until) {
        struct pollfd p = {fd, POLLOUT | POLLIN, 0};
        if (poll(&p, 1, 100) <= 0)
            continue;
        if (p.revents & POLLOUT) {
            ssize_t k = send(fd, data + sent, size - sent, MSG_NOSIGNAL);
            if (k <= 0)
                break;
            sent += (size_t)k;
        }
        if (p.revents & (POLLIN | POLLHUP | POLLERR))
            break;   /* answered (or closed) before the whole input went out */
    }
    shutdown(fd, SHUT_WR);
    /* libmicrohttpd keeps a connection open until its timeout even after the client's FIN
     * (idle keep-alive, or a body shorter than its Content-Length): once an answer has
     * arrived 50 ms of silence ends the input, before that 100 ms (a ?wait=true request
     * then ends as a client that went away while waiting). */
    while (now() < until) {
        struct pollfd p = {fd, POLLIN, 0};
        ssize_t k;
        if (poll(&p, 1, got > 0 ? 50 : 100) <= 0)
            break;
        k = recv(fd, got < sizeof ans ? ans + got : ans, got < sizeof ans ? sizeof ans - got
                                                                        : sizeof ans, 0);
        if (k <= 0)
            break;
        if (got < sizeof ans)
            got += (size_t)k;
        if (answer_complete(ans, got))
            break;   /* later pipelined requests are then cut off: a client going away */
    }
    close(fd);
    check_answer(ans, got);
    return 0;
}
