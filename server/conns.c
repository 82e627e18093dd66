/* shelld: connection limits and deadlines (see conns.h). One mutex guards the list of
 * connections and the per-address counts (a chained hash table). The library's pool
 * threads accept at once, each admitting then setting up its connection: an admission is
 * counted as pending until its connection is set up, so two threads cannot both take the
 * last slot; a pending count whose connection never came (the library dropped it) is
 * forgotten after PENDING_TTL seconds. */
#include "conns.h"
#include <netinet/in.h>
#include <pthread.h>
#include <stdatomic.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include "../core/alloc.h"
#include "log.h"
#include "util.h"

#define BUCKETS 4096
#define PENDING_TTL 2.0

typedef enum phase { PH_HEADER, PH_BUSY, PH_BODY } phase;

/* A client address: the IPv4 or IPv6 bytes (an IPv4-mapped IPv6 address counts as IPv4). */
typedef struct addr_key {
    unsigned char b[16];
    unsigned char n;
} addr_key;

typedef struct ip_count {
    addr_key key;
    size_t count;        /* connections set up */
    size_t pending;      /* admitted, not yet set up */
    double pending_t;    /* monotonic time of the last admission */
    struct ip_count *next;
} ip_count;

struct sm_conn {
    int fd;
    addr_key key;
    phase ph;
    double since;        /* monotonic: start of the header wait or of the body */
    size_t body;         /* body bytes since since */
    int shut;            /* already shut down by the sweeper */
    sm_conn *prev, *next;
};

struct sm_conns {
    const sm_config *cfg;
    sm_metrics *m;
    pthread_mutex_t mu;
    ip_count *bucket[BUCKETS];
    sm_conn *head;
    size_t open, pending;
    double header_timeout;
    pthread_t th;
    int has_thread;
    atomic_int stop;
    double last_log;
};

static int key_of(const struct sockaddr *sa, socklen_t len, addr_key *k)
{
    static const unsigned char mapped[12] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0xff, 0xff};
    memset(k, 0, sizeof *k);
    if (!sa)
        return -1;
    if (sa->sa_family == AF_INET && len >= (socklen_t)sizeof(struct sockaddr_in)) {
        memcpy(k->b, &((const struct sockaddr_in *)(const void *)sa)->sin_addr, 4);
        k->n = 4;
        return 0;
    }
    if (sa->sa_family == AF_INET6 && len >= (socklen_t)sizeof(struct sockaddr_in6)) {
        const unsigned char *a =
            ((const struct sockaddr_in6 *)(const void *)sa)->sin6_addr.s6_addr;
        if (memcmp(a, mapped, 12) == 0) {
            memcpy(k->b, a + 12, 4);
            k->n = 4;
        } else {
            memcpy(k->b, a, 16);
            k->n = 16;
        }
        return 0;
    }
    return -1;
}

static size_t hash_of(const addr_key *k)
{
    size_t h = 2166136261u;
    for (unsigned i = 0; i < k->n; i++)
        h = (h ^ k->b[i]) * 16777619u;
    return h % BUCKETS;
}

/* The count of k's address, created when add; NULL if none (or out of memory). */
static ip_count *find(sm_conns *c, const addr_key *k, int add)
{
    size_t h = hash_of(k);
    ip_count *e;
    for (e = c->bucket[h]; e; e = e->next)
        if (e->key.n == k->n && memcmp(e->key.b, k->b, k->n) == 0)
            return e;
    if (!add)
        return NULL;
    e = sm_calloc_array(1, sizeof *e);
    if (!e)
        return NULL;
    e->key = *k;
    e->next = c->bucket[h];
    c->bucket[h] = e;
    return e;
}

static void drop_count(sm_conns *c, const addr_key *k)
{
    size_t h = hash_of(k);
    for (ip_count **p = &c->bucket[h]; *p; p = &(*p)->next) {
        ip_count *e = *p;
        if (e->key.n == k->n && memcmp(e->key.b, k->b, k->n) == 0) {
            if (e->count > 0)
                e->count--;
            if (e->count == 0 && e->pending == 0) {
                *p = e->next;
                sm_free(e);
            }
            return;
        }
    }
}

static void nap(double s)
{
    struct timespec ts;
    ts.tv_sec = (time_t)s;
    ts.tv_nsec = (long)((s - (double)ts.tv_sec) * 1e9);
    nanosleep(&ts, NULL);
}

static void *sweeper(void *arg)
{
    sm_conns *c = arg;
    while (!atomic_load(&c->stop)) {
        nap(SM_CONNS_SWEEP);
        sm_conns_sweep(c, sm_util_mono());
    }
    return NULL;
}

sm_status sm_conns_create(const sm_config *cfg, sm_metrics *m, int sweep_thread,
                          sm_conns **out)
{
    sm_conns *c;
    *out = NULL;
    c = sm_calloc_array(1, sizeof *c);
    if (!c)
        return SM_ENOMEM;
    c->cfg = cfg;
    c->m = m;
    c->header_timeout = cfg->header_timeout < cfg->conn_timeout ? cfg->header_timeout
                                                                 : (double)cfg->conn_timeout;
    pthread_mutex_init(&c->mu, NULL);
    atomic_init(&c->stop, 0);
    if (sweep_thread) {
        if (pthread_create(&c->th, NULL, sweeper, c) != 0) {
            pthread_mutex_destroy(&c->mu);
            sm_free(c);
            return SM_EINTERNAL;
        }
        c->has_thread = 1;
    }
    *out = c;
    return SM_OK;
}

void sm_conns_destroy(sm_conns *c)
{
    if (!c)
        return;
    atomic_store(&c->stop, 1);
    if (c->has_thread)
        pthread_join(c->th, NULL);
    while (c->head) {
        sm_conn *k = c->head;
        c->head = k->next;
        sm_free(k);
    }
    for (size_t i = 0; i < BUCKETS; i++)
        while (c->bucket[i]) {
            ip_count *e = c->bucket[i];
            c->bucket[i] = e->next;
            sm_free(e);
        }
    pthread_mutex_destroy(&c->mu);
    sm_free(c);
}

int sm_conns_admit(sm_conns *c, const struct sockaddr *sa, socklen_t len)
{
    addr_key k;
    ip_count *e;
    size_t mine, total;
    int why = -1;
    const sm_config *cfg = c->cfg;
    if (key_of(sa, len, &k) != 0)
        return 1;   /* not an IP address (cannot happen on a TCP listener): no per-IP rule */
    pthread_mutex_lock(&c->mu);
    e = find(c, &k, 0);
    mine = e ? e->count + e->pending : 0;
    total = c->open + c->pending;
    if (total >= (size_t)cfg->max_conns)
        why = SM_CONN_TOTAL;
    else if (mine >= (size_t)cfg->max_conns_per_ip)
        why = SM_CONN_PER_IP;
    else if (mine > 0 && total >= (size_t)(cfg->max_conns - cfg->conn_reserve))
        why = SM_CONN_RESERVE;
    if (why < 0 && (e || (e = find(c, &k, 1)) != NULL)) {
        e->pending++;
        e->pending_t = sm_util_mono();
        c->pending++;
    }
    pthread_mutex_unlock(&c->mu);
    if (why < 0)
        return 1;
    if (c->m)
        sm_metrics_conn_refused(c->m, (sm_conn_refusal)why);
    return 0;
}

sm_conn *sm_conns_open(sm_conns *c, int fd, const struct sockaddr *sa, socklen_t len,
                       double now)
{
    sm_conn *k = sm_calloc_array(1, sizeof *k);
    ip_count *e;
    if (!k)
        return NULL;
    k->fd = fd;
    k->ph = PH_HEADER;
    k->since = now;
    key_of(sa, len, &k->key);
    pthread_mutex_lock(&c->mu);
    e = find(c, &k->key, 1);
    if (e && e->pending > 0) {   /* the admission of this connection */
        e->pending--;
        c->pending--;
    }
    if (e)
        e->count++;
    else
        k->key.n = 0xff;   /* not counted: nothing to drop at close */
    k->next = c->head;
    if (c->head)
        c->head->prev = k;
    c->head = k;
    c->open++;
    pthread_mutex_unlock(&c->mu);
    return k;
}

void sm_conns_close(sm_conns *c, sm_conn *k)
{
    if (!k)
        return;
    pthread_mutex_lock(&c->mu);
    if (k->key.n != 0xff)
        drop_count(c, &k->key);
    if (k->prev)
        k->prev->next = k->next;
    else
        c->head = k->next;
    if (k->next)
        k->next->prev = k->prev;
    c->open--;
    pthread_mutex_unlock(&c->mu);
    sm_free(k);
}

static void set_phase(sm_conns *c, sm_conn *k, phase ph, double now)
{
    if (!k)
        return;
    pthread_mutex_lock(&c->mu);
    k->ph = ph;
    k->since = now;
    k->body = 0;
    pthread_mutex_unlock(&c->mu);
}

void sm_conn_busy(sm_conns *c, sm_conn *k)
{
    set_phase(c, k, PH_BUSY, 0);
}

void sm_conn_body_start(sm_conns *c, sm_conn *k, double now)
{
    set_phase(c, k, PH_BODY, now);
}

void sm_conn_idle(sm_conns *c, sm_conn *k, double now)
{
    set_phase(c, k, PH_HEADER, now);
}

void sm_conn_body_bytes(sm_conns *c, sm_conn *k, size_t n)
{
    if (!k)
        return;
    pthread_mutex_lock(&c->mu);
    k->body += n;
    pthread_mutex_unlock(&c->mu);
}

size_t sm_conns_sweep(sm_conns *c, double now)
{
    size_t shut[SM_CONN_CLOSE_COUNT] = {0}, n = 0;
    double rate = (double)c->cfg->min_upload_rate;
    pthread_mutex_lock(&c->mu);
    for (size_t i = 0; c->pending > 0 && i < BUCKETS; i++)
        for (ip_count **p = &c->bucket[i]; *p;) {
            ip_count *e = *p;
            if (e->pending > 0 && now - e->pending_t > PENDING_TTL) {
                c->pending -= e->pending;
                e->pending = 0;
            }
            if (e->count == 0 && e->pending == 0) {
                *p = e->next;
                sm_free(e);
            } else {
                p = &e->next;
            }
        }
    for (sm_conn *k = c->head; k; k = k->next) {
        int why = -1;
        double age = now - k->since;
        if (k->shut)
            continue;
        if (k->ph == PH_HEADER && age > c->header_timeout)
            why = SM_CONN_HEADER_TIMEOUT;
        else if (k->ph == PH_BODY && rate > 0 && age > c->header_timeout &&
                 (double)k->body < rate * age)
            why = SM_CONN_SLOW_UPLOAD;
        if (why < 0)
            continue;
        /* the socket is still open: it is closed only after sm_conns_close() */
        if (k->fd >= 0)
            shutdown(k->fd, SHUT_RDWR);
        k->shut = 1;
        shut[why]++;
        n++;
    }
    pthread_mutex_unlock(&c->mu);
    for (int i = 0; i < SM_CONN_CLOSE_COUNT; i++)
        if (shut[i] && c->m)
            sm_metrics_conn_closed(c->m, (sm_conn_close)i, shut[i]);
    if (n > 0 && now - c->last_log >= 1) {   /* one line a second at most */
        c->last_log = now;
        SM_LOGI(NULL, "closed %zu connection(s): %zu without a complete request header after "
                "%.1f s, %zu uploading slower than %zu bytes/s", n,
                shut[SM_CONN_HEADER_TIMEOUT], c->header_timeout, shut[SM_CONN_SLOW_UPLOAD],
                c->cfg->min_upload_rate);
    }
    return n;
}

size_t sm_conns_count(sm_conns *c)
{
    size_t n;
    pthread_mutex_lock(&c->mu);
    n = c->open;
    pthread_mutex_unlock(&c->mu);
    return n;
}
