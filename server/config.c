/* shelld: settings (see config.h). One table lists every flag, its environment variable and
 * its range, so --help, the environment and argv agree. */
#include "config.h"
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

typedef enum { O_STR, O_INT, O_SIZE, O_SECS, O_LEVEL, O_TOKEN_FILE } okind;

typedef struct opt {
    const char *flag;    /* without "--" */
    const char *env;
    okind k;
    double lo, hi;
    size_t off;
} opt;

#define OFF(f) offsetof(sm_config, f)
static const opt opts[] = {
    {"host", "SHELLD_HOST", O_STR, 0, 0, OFF(host)},
    {"port", "SHELLD_PORT", O_INT, 0, 65535, OFF(port)},
    {"workers", "SHELLD_WORKERS", O_INT, 1, 256, OFF(workers)},
    {"queue", "SHELLD_QUEUE", O_INT, 1, 100000, OFF(queue)},
    {"max-upload", "SHELLD_MAX_UPLOAD", O_SIZE, 1024, 4.0 * 1024 * 1024 * 1024, OFF(max_upload)},
    {"max-vertices", "SHELLD_MAX_VERTICES", O_SIZE, 4, 1e9, OFF(max_vertices)},
    {"job-timeout", "SHELLD_JOB_TIMEOUT", O_SECS, 0.1, 86400, OFF(job_timeout)},
    {"result-ttl", "SHELLD_RESULT_TTL", O_SECS, 1, 30 * 86400, OFF(result_ttl)},
    {"max-results-bytes", "SHELLD_MAX_RESULTS_BYTES", O_SIZE, 0, 1e15, OFF(max_results_bytes)},
    {"token", "SHELLD_TOKEN", O_STR, 0, 0, OFF(token)},
    {"token-file", "SHELLD_TOKEN_FILE", O_TOKEN_FILE, 0, 0, OFF(token)},
    {"tls-cert", "SHELLD_TLS_CERT", O_STR, 0, 0, OFF(tls_cert)},
    {"tls-key", "SHELLD_TLS_KEY", O_STR, 0, 0, OFF(tls_key)},
    {"log-level", "SHELLD_LOG_LEVEL", O_LEVEL, 0, 0, OFF(log_level)},
    {"threads", "SHELLD_THREADS", O_INT, 0, 256, OFF(threads)},
    {"conn-timeout", "SHELLD_CONN_TIMEOUT", O_INT, 1, 3600, OFF(conn_timeout)},
    {"max-conns", "SHELLD_MAX_CONNS", O_INT, 16, 100000, OFF(max_conns)},
    {"max-conns-per-ip", "SHELLD_MAX_CONNS_PER_IP", O_INT, 1, 100000, OFF(max_conns_per_ip)},
    {"conn-reserve", "SHELLD_CONN_RESERVE", O_INT, 0, 99999, OFF(conn_reserve)},
    {"header-timeout", "SHELLD_HEADER_TIMEOUT", O_SECS, 0.5, 3600, OFF(header_timeout)},
    {"min-upload-rate", "SHELLD_MIN_UPLOAD_RATE", O_SIZE, 0, 1024.0 * 1024 * 1024,
     OFF(min_upload_rate)},
    {"linger-bytes", "SHELLD_LINGER_BYTES", O_SIZE, 0, 4.0 * 1024 * 1024 * 1024,
     OFF(linger_bytes)},
    {"linger-seconds", "SHELLD_LINGER_SECONDS", O_SECS, 0, 600, OFF(linger_seconds)},
    {"heartbeat", "SHELLD_HEARTBEAT", O_SECS, 0.1, 3600, OFF(heartbeat)},
    {"drain-timeout", "SHELLD_DRAIN_TIMEOUT", O_SECS, 0, 3600, OFF(drain_timeout)},
    {"decode-memory", "SHELLD_DECODE_MEMORY", O_SIZE, 16.0 * 1024 * 1024, 1e13, OFF(decode_memory)},
    {"decode-cpu", "SHELLD_DECODE_CPU", O_INT, 1, 3600, OFF(decode_cpu)},
    {"max-streams", "SHELLD_MAX_STREAMS", O_INT, 1, 10000, OFF(max_streams)},
    {"queue-url", "SHELLD_QUEUE_URL", O_STR, 0, 0, OFF(queue_url)},
    {"queue-prefix", "SHELLD_QUEUE_PREFIX", O_STR, 0, 0, OFF(queue_prefix)},
    {"claim-timeout", "SHELLD_CLAIM_TIMEOUT", O_SECS, 1, 3600, OFF(claim_timeout)},
    {"max-attempts", "SHELLD_MAX_ATTEMPTS", O_INT, 1, 100, OFF(max_attempts)},
};
#define NOPTS (sizeof opts / sizeof opts[0])
/* --queue also accepts a redis:// URL: it then sets queue-url */
static const opt queue_url_opt = {"queue", "SHELLD_QUEUE", O_STR, 0, 0, OFF(queue_url)};

void sm_config_default(sm_config *c)
{
    long cores = sysconf(_SC_NPROCESSORS_ONLN);
    memset(c, 0, sizeof *c);
    snprintf(c->host, sizeof c->host, "127.0.0.1");
    c->port = 8080;
    c->workers = cores > 0 ? (int)(cores > 256 ? 256 : cores) : 1;
    c->queue = 16;
    c->max_upload = (size_t)64 << 20;
    c->max_vertices = 2000000;
    c->job_timeout = 300;
    c->result_ttl = 3600;
    c->max_results_bytes = (size_t)1 << 30;
    c->log_level = SM_LOG_INFO;
    c->threads = 0;
    c->conn_timeout = 60;
    c->max_conns = 1024;
    c->max_conns_per_ip = 64;
    c->conn_reserve = 64;
    c->header_timeout = 10;
    c->min_upload_rate = 1024;
    c->linger_bytes = (size_t)64 << 20;
    c->linger_seconds = 10;
    c->heartbeat = 15;
    c->drain_timeout = 30;
    c->decode_memory = (size_t)1 << 30;
    c->decode_cpu = 10;
    c->max_streams = 64;
    snprintf(c->queue_prefix, sizeof c->queue_prefix, "shellmesh:");
    c->claim_timeout = 30;
    c->max_attempts = 3;
}

const char *sm_config_help(void)
{
    return "usage: shelld [options]\n"
           "Shell-meshing HTTP service: POST a surface mesh (Draco, OBJ, PLY, STL, OFF) to /shell, get a tet mesh.\n"
           "Every option can also be set by the environment variable in brackets;\n"
           "flags win over the environment. Sizes take K, M, G suffixes (binary).\n"
           "\n"
           "  --host ADDR              listen address, IPv4 or IPv6 (127.0.0.1) [SHELLD_HOST]\n"
           "  --port N                 listen port, 0 = any free port (8080) [SHELLD_PORT]\n"
           "  --workers N              job worker threads (online cores) [SHELLD_WORKERS]\n"
           "  --queue N                jobs waiting for a worker; beyond: 503 (16) [SHELLD_QUEUE]\n"
           "  --queue redis://HOST:PORT/DB  the same as --queue-url\n"
           "  --max-upload SIZE        largest request body; beyond: 413 (64M)\n"
           "                           [SHELLD_MAX_UPLOAD]\n"
           "  --max-vertices N         largest decoded mesh; triangles up to 4N (2000000)\n"
           "                           [SHELLD_MAX_VERTICES]\n"
           "  --job-timeout SECONDS    time limit of one job (300) [SHELLD_JOB_TIMEOUT]\n"
           "  --result-ttl SECONDS     finished jobs are kept this long (3600)\n"
           "                           [SHELLD_RESULT_TTL]\n"
           "  --max-results-bytes SIZE memory for finished meshes, oldest evicted first (1G)\n"
           "                           [SHELLD_MAX_RESULTS_BYTES]\n"
           "  --token TOKEN            require 'Authorization: Bearer TOKEN' on every route\n"
           "                           but /healthz (none) [SHELLD_TOKEN]\n"
           "  --token-file FILE        the token from the first line of FILE (kept out of the\n"
           "                           process list) [SHELLD_TOKEN_FILE]\n"
           "  --tls-cert FILE          serve HTTPS (GnuTLS) with this PEM certificate chain;\n"
           "                           needs --tls-key (none: plain HTTP) [SHELLD_TLS_CERT]\n"
           "  --tls-key FILE           PEM private key of --tls-cert [SHELLD_TLS_KEY]\n"
           "  --log-level LEVEL        error, warn, info or debug (info) [SHELLD_LOG_LEVEL]\n"
           "  --threads N              OpenMP threads per job, 0 = cores / workers (0)\n"
           "                           [SHELLD_THREADS]\n"
           "  --conn-timeout SECONDS   idle connection timeout (60) [SHELLD_CONN_TIMEOUT]\n"
           "  --max-conns N            open connections in all, 16..100000; beyond: closed at\n"
           "                           accept (1024) [SHELLD_MAX_CONNS]\n"
           "  --max-conns-per-ip N     open connections of one client address, 1..100000;\n"
           "                           beyond: closed at accept (64) [SHELLD_MAX_CONNS_PER_IP]\n"
           "  --conn-reserve N         the last N of --max-conns only for addresses with no\n"
           "                           connection open, 0..99999 (64) [SHELLD_CONN_RESERVE]\n"
           "  --header-timeout SECONDS a request header (also the next one on a kept-alive\n"
           "                           connection) must arrive within this, 0.5..3600, at most\n"
           "                           --conn-timeout; else closed (10) [SHELLD_HEADER_TIMEOUT]\n"
           "  --min-upload-rate SIZE   bytes per second a request body must average once it\n"
           "                           has had --header-timeout; else closed; 0 = off (1K)\n"
           "                           [SHELLD_MIN_UPLOAD_RATE]\n"
           "  --linger-bytes SIZE      after an early refusal (413, 415, 401, ...) of a client\n"
           "                           that sends its body without Expect: 100-continue, read\n"
           "                           and discard up to this many body bytes, then answer\n"
           "                           and close; 0 = answer at once (64M) [SHELLD_LINGER_BYTES]\n"
           "  --linger-seconds SECONDS the longest such reading, 0..600; then closed (10)\n"
           "                           [SHELLD_LINGER_SECONDS]\n"
           "  --heartbeat SECONDS      SSE heartbeat comment interval (15) [SHELLD_HEARTBEAT]\n"
           "  --drain-timeout SECONDS  on SIGTERM/SIGINT, how long running jobs may finish\n"
           "                           before they are canceled (30) [SHELLD_DRAIN_TIMEOUT]\n"
           "  --decode-memory SIZE     address-space limit of the decoding child (1G)\n"
           "                           [SHELLD_DECODE_MEMORY]\n"
           "  --decode-cpu SECONDS     CPU limit of the decoding child (10)\n"
           "                           [SHELLD_DECODE_CPU]\n"
           "  --max-streams N          concurrent result downloads, and concurrent event\n"
           "                           streams; beyond: 429 (64 each)\n"
           "                           [SHELLD_MAX_STREAMS]\n"
           "  --queue-url URL          share the job queue and results with other nodes on\n"
           "                           Redis: redis://host[:port][/db] (in-process)\n"
           "                           [SHELLD_QUEUE_URL]\n"
           "  --queue-prefix PREFIX    prefix of every Redis key (shellmesh:)\n"
           "                           [SHELLD_QUEUE_PREFIX]\n"
           "  --claim-timeout SECONDS  Redis: a job whose node stopped heartbeating this long\n"
           "                           is taken over by another node (30) [SHELLD_CLAIM_TIMEOUT]\n"
           "  --max-attempts N         Redis: starts of one job before it fails (3)\n"
           "                           [SHELLD_MAX_ATTEMPTS]\n"
           "  --help                   this text\n";
}

int sm_config_parse_size(const char *s, size_t *out)
{
    char *end = NULL;
    double v, mul = 1;
    if (!s || s[0] < '0' || s[0] > '9')
        return -1;
    errno = 0;
    v = strtod(s, &end);
    if (errno || end == s)
        return -1;
    switch (*end) {
    case 'k': case 'K': mul = 1024.0; end++; break;
    case 'm': case 'M': mul = 1024.0 * 1024; end++; break;
    case 'g': case 'G': mul = 1024.0 * 1024 * 1024; end++; break;
    default: break;
    }
    if (*end == 'B' || *end == 'b')
        end++;
    v *= mul;
    if (*end != '\0' || !(v >= 0) || v > 1.8e19 || v != floor(v))
        return -1;
    *out = (size_t)v;
    return 0;
}

static int set_opt(sm_config *c, const opt *o, const char *val, const char *from, char *err,
                   size_t errn)
{
    char *p = (char *)c + o->off;
    char *end = NULL;
    double v = 0;
    size_t sz = 0;
    switch (o->k) {
    case O_STR:
        /* every string setting is a char[256] */
        if (strlen(val) >= sizeof c->host) {
            snprintf(err, errn, "%s: value of --%s is too long", from, o->flag);
            return -1;
        }
        strcpy(p, val);
        return 0;
    case O_TOKEN_FILE: {
        /* The token's value never appears in a message, only the file's name. */
        FILE *f = fopen(val, "r");
        size_t n;
        if (!f) {
            snprintf(err, errn, "%s: --%s: cannot open '%s': %s", from, o->flag, val,
                     strerror(errno));
            return -1;
        }
        if (!fgets(c->token, sizeof c->token, f))
            c->token[0] = '\0';
        n = strlen(c->token);
        if (n == sizeof c->token - 1 && c->token[n - 1] != '\n' && fgetc(f) != EOF) {
            fclose(f);
            memset(c->token, 0, sizeof c->token);
            snprintf(err, errn, "%s: --%s: the token in '%s' is longer than %zu bytes", from,
                     o->flag, val, sizeof c->token - 1);
            return -1;
        }
        fclose(f);
        while (n > 0 && (c->token[n - 1] == '\n' || c->token[n - 1] == '\r' ||
                         c->token[n - 1] == ' ' || c->token[n - 1] == '\t'))
            c->token[--n] = '\0';
        if (n == 0) {
            snprintf(err, errn, "%s: --%s: '%s' holds no token on its first line", from,
                     o->flag, val);
            return -1;
        }
        return 0;
    }
    case O_LEVEL:
        if (sm_log_level_from_name(val, (sm_log_level *)(void *)p) != 0) {
            snprintf(err, errn, "%s: --%s must be one of error, warn, info, debug (got '%s')",
                     from, o->flag, val);
            return -1;
        }
        return 0;
    case O_SIZE:
        if (sm_config_parse_size(val, &sz) != 0 || (double)sz < o->lo || (double)sz > o->hi) {
            snprintf(err, errn, "%s: --%s must be a size in %.0f..%.0f bytes (got '%s')", from,
                     o->flag, o->lo, o->hi, val);
            return -1;
        }
        *(size_t *)(void *)p = sz;
        return 0;
    case O_INT:
    case O_SECS:
        if (o->off == OFF(queue) && strncmp(val, "redis://", 8) == 0)
            return set_opt(c, &queue_url_opt, val, from, err, errn);
        errno = 0;
        v = strtod(val, &end);
        if (errno || end == val || *end != '\0' || !(v >= o->lo && v <= o->hi) ||
            (o->k == O_INT && v != floor(v))) {
            snprintf(err, errn, "%s: --%s must be %s in %g..%g (got '%s')", from, o->flag,
                     o->k == O_INT ? "an integer" : "a number of seconds", o->lo, o->hi, val);
            return -1;
        }
        if (o->k == O_SECS)
            *(double *)(void *)p = v;
        else if (o->off == OFF(decode_cpu))
            *(unsigned *)(void *)p = (unsigned)v;
        else
            *(int *)(void *)p = (int)v;
        return 0;
    }
    return -1;
}

int sm_config_parse(sm_config *c, int argc, char **argv, char *err, size_t errn)
{
    for (size_t i = 0; i < NOPTS; i++) {
        const char *e = getenv(opts[i].env);
        if (e && e[0] && set_opt(c, &opts[i], e, opts[i].env, err, errn) != 0)
            return -1;
    }
    for (int a = 1; a < argc; a++) {
        const char *arg = argv[a], *val = NULL, *eq;
        size_t len;
        const opt *o = NULL;
        if (strcmp(arg, "--help") == 0 || strcmp(arg, "-h") == 0)
            return 1;
        if (strncmp(arg, "--", 2) != 0) {
            snprintf(err, errn, "unexpected argument '%s' (see --help)", arg);
            return -1;
        }
        arg += 2;
        eq = strchr(arg, '=');
        len = eq ? (size_t)(eq - arg) : strlen(arg);
        for (size_t i = 0; i < NOPTS; i++)
            if (strlen(opts[i].flag) == len && strncmp(opts[i].flag, arg, len) == 0)
                o = &opts[i];
        if (!o) {
            snprintf(err, errn, "unknown option '--%.*s' (see --help)", (int)len, arg);
            return -1;
        }
        if (eq) {
            val = eq + 1;
        } else if (a + 1 < argc) {
            val = argv[++a];
        } else {
            snprintf(err, errn, "option '--%s' needs a value", o->flag);
            return -1;
        }
        if (set_opt(c, o, val, "argument", err, errn) != 0)
            return -1;
    }
    if (c->conn_reserve >= c->max_conns) {
        snprintf(err, errn, "--conn-reserve (%d) must be below --max-conns (%d)",
                 c->conn_reserve, c->max_conns);
        return -1;
    }
    if (!c->tls_cert[0] != !c->tls_key[0]) {
        snprintf(err, errn, "--tls-cert and --tls-key go together (one of them is missing)");
        return -1;
    }
    return 0;
}
