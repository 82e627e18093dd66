/* shelld: daemon settings from defaults, then environment variables (SHELLD_*), then
 * command-line flags (--name value or --name=value). */
#ifndef SM_CONFIG_H
#define SM_CONFIG_H
#include <stddef.h>
#include "log.h"

typedef struct sm_config {
    char host[256];
    int port;
    int workers;               /* job worker threads, default = online cores */
    int queue;                 /* queued jobs waiting for a worker */
    size_t max_upload;         /* request body bytes */
    size_t max_vertices;       /* decoded mesh vertices (triangles: 4x) */
    double job_timeout;        /* seconds a job may run */
    double result_ttl;         /* seconds a finished job is kept */
    size_t max_results_bytes;  /* memory for finished results, oldest evicted first */
    char token[256];           /* bearer token, "" = no authentication */
    char tls_cert[256];        /* PEM certificate (chain) file: HTTPS when set, with tls_key */
    char tls_key[256];         /* PEM private key file */
    sm_log_level log_level;
    int threads;               /* OpenMP threads per job, 0 = max(1, cores / workers) */
    int conn_timeout;          /* idle connection timeout, seconds */
    /* connection limits and deadlines (conns.h) */
    int max_conns;             /* open connections in all; beyond: closed at accept */
    int max_conns_per_ip;      /* open connections of one client address */
    int conn_reserve;          /* the last slots of max_conns: addresses holding none only */
    double header_timeout;     /* seconds a request header may take (capped by conn_timeout) */
    size_t min_upload_rate;    /* bytes/s an upload must average after header_timeout; 0 off */
    /* lingering close after an early refusal (http.c) */
    size_t linger_bytes;       /* the most body bytes read and discarded; 0 = never linger */
    double linger_seconds;     /* the longest time spent reading them */
    double heartbeat;          /* SSE heartbeat comment interval, seconds */
    double drain_timeout;      /* on SIGTERM: seconds running jobs may take to finish */
    size_t decode_memory;      /* RLIMIT_AS of the Draco decoding child, bytes */
    unsigned decode_cpu;       /* RLIMIT_CPU of the Draco decoding child, seconds */
    int max_streams;           /* concurrent result downloads (and, separately, SSE streams) */
    /* shared queue on Redis (server/redis_*.c); queue_url "" = in-process queue */
    char queue_url[256];       /* redis://host[:port][/db] */
    char queue_prefix[256];    /* prefix of every Redis key */
    double claim_timeout;      /* a job held this long without a heartbeat is claimed */
    int max_attempts;          /* starts of one job before it fails (nodes lost meanwhile) */
} sm_config;

void sm_config_default(sm_config *c);
/* Applies SHELLD_* environment variables, then argv. Returns 0 on success, 1 when --help
 * was asked (the caller prints sm_config_help()), -1 on a bad value with the reason in err. */
int sm_config_parse(sm_config *c, int argc, char **argv, char *err, size_t errn);
/* The --help text. */
const char *sm_config_help(void);
/* Parses "123", "64K", "16M", "1G" (binary multiples) into *out; -1 on error. */
int sm_config_parse_size(const char *s, size_t *out);

#endif
