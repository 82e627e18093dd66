/* shload: a small load client for shelld on loopback (make load, tests/load/run.sh).
 *   shload --port P [--conns 8] [--seconds 30] [--mesh FILE] [--query Q] [--sse N]
 *          [--sse-job ID] [--token T] [--get-ratio K] [--delete 1] [--max-jobs M]
 * --conns threads each keep one HTTP/1.1 keep-alive connection and loop for --seconds:
 * POST /shell?Q with the Draco mesh as application/x-draco (202 = accepted; the job id is
 * kept), and after every submission K status requests GET /jobs/{id}. --sse connections
 * subscribe to GET /jobs/{sse-job}/events and stay open (idle, heartbeats only) for the whole
 * run. With --max-jobs the clients stop submitting once M jobs are accepted in all (a daemon
 * keeps at most 10,000 finished jobs, so a longer run would see the first ones evicted).
 * Afterwards every accepted job is polled until it is final: an accepted job that is
 * missing (404) or not succeeded counts as lost; with --delete 1 each one is then deleted
 * (204), as a client that has its result would. Prints request counts by status and reason,
 * throughput, latency p50/p90/p99/max, the SSE subscribers still open at the end, and
 * "lost N" last; exit status 0 when nothing was lost and every subscriber stayed open. */
#include <arpa/inet.h>
#include <errno.h>
#include <math.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

static int port = 0, conns = 8, seconds = 30, nsse = 0, get_ratio = 1, delete_after = 0;
static long max_jobs = 0;
static atomic_long accepted_all;
static const char *query = "resolution=16";
static const char *token = NULL;
static const char *sse_job = NULL;
static unsigned char *mesh;
static size_t mesh_n;
static double t_end;

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ---- one HTTP/1.1 connection ---- */

typedef struct conn {
    int fd;
    char buf[1 << 16];
    size_t have;
} conn;

static int conn_open(conn *c)
{
    struct sockaddr_in sa;
    int one = 1;
    c->have = 0;
    c->fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    if (c->fd < 0)
        return -1;
    memset(&sa, 0, sizeof sa);
    sa.sin_family = AF_INET;
    sa.sin_port = htons((uint16_t)port);
    sa.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    setsockopt(c->fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    if (connect(c->fd, (struct sockaddr *)&sa, sizeof sa) != 0) {
        close(c->fd);
        c->fd = -1;
        return -1;
    }
    return 0;
}

static void conn_close(conn *c)
{
    if (c->fd >= 0)
        close(c->fd);
    c->fd = -1;
    c->have = 0;
}

static int send_all(int fd, const void *p, size_t n)
{
    const char *s = p;
    while (n > 0) {
        ssize_t k = send(fd, s, n, MSG_NOSIGNAL);
        if (k < 0 && errno == EINTR)
            continue;
        if (k <= 0)
            return -1;
        s += k;
        n -= (size_t)k;
    }
    return 0;
}

/* Reads one response with a Content-Length body (shelld's non-streamed answers). Returns the
 * status, copies up to bn-1 body bytes into body; -1 on error. */
static int read_response(conn *c, char *body, size_t bn, int *close_after)
{
    char *hend;
    size_t hlen, blen = 0;
    int status;
    const char *cl;
    for (;;) {
        c->buf[c->have] = '\0';
        hend = strstr(c->buf, "\r\n\r\n");
        if (hend)
            break;
        if (c->have >= sizeof c->buf - 1)
            return -1;
        ssize_t k = recv(c->fd, c->buf + c->have, sizeof c->buf - 1 - c->have, 0);
        if (k < 0 && errno == EINTR)
            continue;
        if (k <= 0)
            return -1;
        c->have += (size_t)k;
    }
    hlen = (size_t)(hend - c->buf) + 4;
    if (sscanf(c->buf, "HTTP/1.%*d %d", &status) != 1)
        return -1;
    *hend = '\0';
    cl = strcasestr(c->buf, "\r\nContent-Length:");
    if (cl)
        blen = strtoul(cl + 17, NULL, 10);
    *close_after = strcasestr(c->buf, "\r\nConnection: close") != NULL;
    while (c->have < hlen + blen) {
        if (c->have >= sizeof c->buf - 1)
            return -1;
        ssize_t k = recv(c->fd, c->buf + c->have, sizeof c->buf - 1 - c->have, 0);
        if (k < 0 && errno == EINTR)
            continue;
        if (k <= 0)
            return -1;
        c->have += (size_t)k;
    }
    if (body) {
        size_t k = blen < bn - 1 ? blen : bn - 1;
        memcpy(body, c->buf + hlen, k);
        body[k] = '\0';
    }
    memmove(c->buf, c->buf + hlen + blen, c->have - hlen - blen);
    c->have -= hlen + blen;
    return status;
}

/* One request on c (reconnecting when needed). Returns the status or -1. */
static int request(conn *c, const char *method, const char *path, const void *data, size_t n,
                   const char *ctype, char *body, size_t bn)
{
    char head[1024];
    int hl, status, close_after = 0;
    if (c->fd < 0 && conn_open(c) != 0)
        return -1;
    hl = snprintf(head, sizeof head,
                  "%s %s HTTP/1.1\r\nHost: 127.0.0.1\r\n%s%s%s%s%s%s", method, path,
                  token ? "Authorization: Bearer " : "", token ? token : "", token ? "\r\n" : "",
                  ctype ? "Content-Type: " : "", ctype ? ctype : "", ctype ? "\r\n" : "");
    if (data)
        hl += snprintf(head + hl, sizeof head - (size_t)hl, "Content-Length: %zu\r\n", n);
    hl += snprintf(head + hl, sizeof head - (size_t)hl, "\r\n");
    if (send_all(c->fd, head, (size_t)hl) != 0 || (data && send_all(c->fd, data, n) != 0)) {
        conn_close(c);
        return -1;
    }
    status = read_response(c, body, bn, &close_after);
    if (status < 0 || close_after)
        conn_close(c);
    return status;
}

/* ---- statistics ---- */

typedef struct stats {
    double *lat;   /* seconds, every answered request */
    size_t nlat, cap;
    size_t by_status[600];
    size_t errors;
    size_t reasons[8];   /* 503 queue-full, 503 shutting-down, 429, 413, other 4xx/5xx */
    char (*ids)[33];
    size_t nids, idcap;
} stats;

static pthread_mutex_t mu = PTHREAD_MUTEX_INITIALIZER;
static stats total;

static void add_lat(stats *s, double v)
{
    if (s->nlat == s->cap) {
        s->cap = s->cap ? 2 * s->cap : 4096;
        s->lat = realloc(s->lat, s->cap * sizeof *s->lat);
        if (!s->lat)
            abort();
    }
    s->lat[s->nlat++] = v;
}

static void add_id(stats *s, const char *id)
{
    if (s->nids == s->idcap) {
        s->idcap = s->idcap ? 2 * s->idcap : 1024;
        s->ids = realloc(s->ids, s->idcap * sizeof *s->ids);
        if (!s->ids)
            abort();
    }
    memcpy(s->ids[s->nids++], id, 33);
}

static int json_str(const char *body, const char *key, char *out, size_t n)
{
    char pat[64];
    const char *p, *e;
    snprintf(pat, sizeof pat, "\"%s\":\"", key);
    p = strstr(body, pat);
    if (!p)
        return -1;
    p += strlen(pat);
    e = strchr(p, '"');
    if (!e || (size_t)(e - p) >= n)
        return -1;
    memcpy(out, p, (size_t)(e - p));
    out[e - p] = '\0';
    return 0;
}

static void count(stats *s, int status, const char *body, double dt)
{
    char type[96];
    if (status < 0) {
        s->errors++;
        return;
    }
    add_lat(s, dt);
    s->by_status[status < 600 ? status : 599]++;
    if (status >= 400 && json_str(body, "type", type, sizeof type) == 0) {
        if (strstr(type, ":queue-full"))
            s->reasons[0]++;
        else if (strstr(type, ":shutting-down"))
            s->reasons[1]++;
        else if (strstr(type, ":too-many-streams"))
            s->reasons[2]++;
        else if (strstr(type, ":too-large"))
            s->reasons[3]++;
        else
            s->reasons[4]++;
    }
}

static void *client(void *arg)
{
    conn *c = calloc(1, sizeof *c);
    stats s;
    char body[8192], path[512], id[40];
    (void)arg;
    memset(&s, 0, sizeof s);
    if (!c)
        return NULL;
    c->fd = -1;
    snprintf(path, sizeof path, "/shell?%s", query);
    while (now() < t_end && (max_jobs <= 0 || atomic_load(&accepted_all) < max_jobs)) {
        double t0 = now();
        int st = request(c, "POST", path, mesh, mesh_n, "application/x-draco", body,
                         sizeof body);
        count(&s, st, body, now() - t0);
        if (st == 202 && json_str(body, "id", id, sizeof id) == 0 && strlen(id) == 32) {
            add_id(&s, id);
            atomic_fetch_add(&accepted_all, 1);
            for (int k = 0; k < get_ratio && now() < t_end; k++) {
                char jp[64];
                snprintf(jp, sizeof jp, "/jobs/%s", id);
                t0 = now();
                st = request(c, "GET", jp, NULL, 0, NULL, body, sizeof body);
                count(&s, st, body, now() - t0);
            }
        } else if (st == 503 || st < 0) {
            struct timespec nap = {0, 20 * 1000 * 1000};   /* back off a little */
            nanosleep(&nap, NULL);
        }
    }
    conn_close(c);
    free(c);
    pthread_mutex_lock(&mu);
    for (size_t i = 0; i < s.nlat; i++)
        add_lat(&total, s.lat[i]);
    for (int i = 0; i < 600; i++)
        total.by_status[i] += s.by_status[i];
    for (int i = 0; i < 8; i++)
        total.reasons[i] += s.reasons[i];
    total.errors += s.errors;
    for (size_t i = 0; i < s.nids; i++)
        add_id(&total, s.ids[i]);
    pthread_mutex_unlock(&mu);
    free(s.lat);
    free(s.ids);
    return NULL;
}

/* ---- idle SSE subscribers ---- */

static atomic_int sse_heartbeats, sse_refused;
static int *sse_fd;

static void sse_start(void)
{
    char req[512];
    int n;
    sse_fd = calloc((size_t)nsse, sizeof *sse_fd);
    if (!sse_fd)
        abort();
    n = snprintf(req, sizeof req, "GET /jobs/%s/events HTTP/1.1\r\nHost: 127.0.0.1\r\n%s%s%s\r\n",
                 sse_job, token ? "Authorization: Bearer " : "", token ? token : "",
                 token ? "\r\n" : "");
    for (int i = 0; i < nsse; i++) {
        conn c;
        sse_fd[i] = -1;
        if (conn_open(&c) != 0 || send_all(c.fd, req, (size_t)n) != 0) {
            conn_close(&c);
            atomic_fetch_add(&sse_refused, 1);
            continue;
        }
        sse_fd[i] = c.fd;
    }
}

/* Reads whatever the subscribers received; returns how many are still open. */
static int sse_poll(double until)
{
    struct pollfd *p = calloc((size_t)nsse, sizeof *p);
    char buf[4096];
    int open_n = 0;
    if (!p)
        abort();
    while (now() < until) {
        int k;
        for (int i = 0; i < nsse; i++) {
            p[i].fd = sse_fd[i];
            p[i].events = POLLIN;
            p[i].revents = 0;
        }
        k = poll(p, (nfds_t)nsse, 200);
        if (k <= 0)
            continue;
        for (int i = 0; i < nsse; i++) {
            if (!(p[i].revents & (POLLIN | POLLHUP | POLLERR)))
                continue;
            ssize_t r = recv(sse_fd[i], buf, sizeof buf - 1, 0);
            if (r <= 0) {
                close(sse_fd[i]);
                sse_fd[i] = -1;
                continue;
            }
            buf[r] = '\0';
            if (strstr(buf, " 429 ") || strstr(buf, " 401 ") || strstr(buf, " 404 ")) {
                close(sse_fd[i]);
                sse_fd[i] = -1;
                atomic_fetch_add(&sse_refused, 1);
                continue;
            }
            for (char *h = buf; (h = strstr(h, ": heartbeat")) != NULL; h++)
                atomic_fetch_add(&sse_heartbeats, 1);
        }
    }
    for (int i = 0; i < nsse; i++)
        open_n += sse_fd[i] >= 0;
    free(p);
    return open_n;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

static double pct(const double *v, size_t n, double q)
{
    size_t i;
    if (n == 0)
        return 0;
    i = (size_t)ceil(q * (double)n);
    return v[i > 0 ? i - 1 : 0];
}

static int read_file(const char *path)
{
    FILE *f = fopen(path, "rb");
    long n;
    if (!f)
        return -1;
    fseek(f, 0, SEEK_END);
    n = ftell(f);
    fseek(f, 0, SEEK_SET);
    mesh = malloc(n > 0 ? (size_t)n : 1);
    mesh_n = n > 0 && mesh ? fread(mesh, 1, (size_t)n, f) : 0;
    fclose(f);
    return mesh_n > 0 ? 0 : -1;
}

int main(int argc, char **argv)
{
    const char *mesh_path = "tests/data/bunny.drc";
    pthread_t *th;
    double t0, elapsed;
    size_t succeeded = 0, lost = 0, failed = 0, canceled = 0, answered;
    int open_end = 0;
    conn c;
    signal(SIGPIPE, SIG_IGN);
    for (int a = 1; a + 1 < argc; a += 2) {
        const char *k = argv[a], *v = argv[a + 1];
        if (!strcmp(k, "--port")) port = atoi(v);
        else if (!strcmp(k, "--conns")) conns = atoi(v);
        else if (!strcmp(k, "--seconds")) seconds = atoi(v);
        else if (!strcmp(k, "--mesh")) mesh_path = v;
        else if (!strcmp(k, "--query")) query = v;
        else if (!strcmp(k, "--sse")) nsse = atoi(v);
        else if (!strcmp(k, "--sse-job")) sse_job = v;
        else if (!strcmp(k, "--token")) token = v;
        else if (!strcmp(k, "--get-ratio")) get_ratio = atoi(v);
        else if (!strcmp(k, "--delete")) delete_after = atoi(v);
        else if (!strcmp(k, "--max-jobs")) max_jobs = atol(v);
        else {
            fprintf(stderr, "shload: unknown option %s\n", k);
            return 2;
        }
    }
    if (port <= 0 || conns < 1 || seconds < 1 || (nsse > 0 && !sse_job)) {
        fprintf(stderr, "usage: shload --port P [--conns N] [--seconds S] [--mesh F] "
                        "[--query Q] [--sse N --sse-job ID] [--token T] [--get-ratio K] [--delete 1] "
                        "[--max-jobs M]\n");
        return 2;
    }
    if (read_file(mesh_path) != 0) {
        fprintf(stderr, "shload: cannot read %s\n", mesh_path);
        return 2;
    }
    if (nsse > 0)
        sse_start();
    th = calloc((size_t)conns, sizeof *th);
    if (!th)
        return 2;
    t0 = now();
    t_end = t0 + seconds;
    for (int i = 0; i < conns; i++)
        pthread_create(&th[i], NULL, client, NULL);
    if (nsse > 0)
        open_end = sse_poll(t_end);
    for (int i = 0; i < conns; i++)
        pthread_join(th[i], NULL);
    elapsed = now() - t0;

    qsort(total.lat, total.nlat, sizeof *total.lat, cmp_double);
    answered = total.nlat;
    printf("duration %.1f s, %d connections, %d idle SSE subscribers, query '%s', mesh %s "
           "(%zu bytes)\n", elapsed, conns, nsse, query, mesh_path, mesh_n);
    printf("requests %zu answered, %zu transport errors, %.1f requests/s\n", answered,
           total.errors, (double)answered / elapsed);
    printf("latency p50 %.2f ms, p90 %.2f ms, p99 %.2f ms, max %.2f ms\n",
           1e3 * pct(total.lat, answered, 0.50), 1e3 * pct(total.lat, answered, 0.90),
           1e3 * pct(total.lat, answered, 0.99), 1e3 * pct(total.lat, answered, 1.0));
    printf("status:");
    for (int i = 0; i < 600; i++)
        if (total.by_status[i])
            printf(" %d=%zu", i, total.by_status[i]);
    printf("\nrejects by reason: queue-full %zu, shutting-down %zu, too-many-streams %zu, "
           "too-large %zu, other %zu\n", total.reasons[0], total.reasons[1], total.reasons[2],
           total.reasons[3], total.reasons[4]);
    printf("accepted jobs %zu (%.1f jobs/s submitted)\n", total.nids,
           (double)total.nids / elapsed);
    if (nsse > 0)
        printf("SSE: %d of %d subscribers open at the end, %d refused, %d heartbeats\n",
               open_end, nsse, atomic_load(&sse_refused), atomic_load(&sse_heartbeats));

    /* Every accepted job must end succeeded. */
    memset(&c, 0, sizeof c);
    c.fd = -1;
    {
        double t1 = now(), deadline = now() + 600;
        for (size_t i = 0; i < total.nids; i++) {
            char path[64], body[8192], st[32];
            snprintf(path, sizeof path, "/jobs/%s", total.ids[i]);
            for (;;) {
                int code = request(&c, "GET", path, NULL, 0, NULL, body, sizeof body);
                if (code == 404) {
                    lost++;
                    fprintf(stderr, "lost: job %s is gone (404)\n", total.ids[i]);
                    break;
                }
                if (code == 200 && json_str(body, "status", st, sizeof st) == 0 &&
                    (!strcmp(st, "succeeded") || !strcmp(st, "failed") ||
                     !strcmp(st, "canceled"))) {
                    if (delete_after &&
                        request(&c, "DELETE", path, NULL, 0, NULL, body, sizeof body) != 204) {
                        lost++;
                        fprintf(stderr, "job %s: DELETE did not answer 204\n", total.ids[i]);
                    }
                    if (!strcmp(st, "succeeded"))
                        succeeded++;
                    else {
                        if (!strcmp(st, "failed"))
                            failed++;
                        else
                            canceled++;
                        fprintf(stderr, "job %s ended %s: %.300s\n", total.ids[i], st, body);
                    }
                    break;
                }
                if (now() > deadline) {
                    lost++;
                    fprintf(stderr, "lost: job %s not final after 600 s\n", total.ids[i]);
                    break;
                }
                struct timespec nap = {0, 50 * 1000 * 1000};
                nanosleep(&nap, NULL);
            }
        }
        printf("drained: %zu succeeded, %zu failed, %zu canceled in %.1f s after the load "
               "(%.1f jobs/s completed over the whole run)\n", succeeded, failed, canceled,
               now() - t1, (double)succeeded / (now() - t0));
    }
    conn_close(&c);
    lost += failed + canceled;
    printf("lost %zu\n", lost);
    for (int i = 0; i < nsse; i++)
        if (sse_fd[i] >= 0)
            close(sse_fd[i]);
    free(sse_fd);
    free(th);
    free(mesh);
    free(total.lat);
    free(total.ids);
    return lost == 0 && (nsse == 0 || open_end == nsse) ? 0 : 1;
}
