/* shellmesh CLI: running jobs on shelld (--server URL) with libcurl: the input file's bytes
 * uploaded as they are (the surface comes back bit for bit) with every parameter as JSON,
 * the SSE stream followed for progress, the result downloaded in the format of -o, the
 * daemon's problem types mapped onto the local exit statuses. */
#ifndef SM_CLI_REMOTE_H
#define SM_CLI_REMOTE_H
#include <stdatomic.h>
#include <stddef.h>
#include "core/pipeline.h"
#include "proto/write.h"

enum {
    EXIT_OK = 0,
    EXIT_USAGE = 2,     /* bad command line or parameter */
    EXIT_INPUT = 3,     /* input missing, unreadable or malformed */
    EXIT_REFUSED = 4,   /* mesh refused by the checks (open, non-manifold, ...) */
    EXIT_OUTPUT = 5,    /* an output file could not be written */
    EXIT_INTERNAL = 6,  /* out of memory or internal error (remote: also no server) */
    EXIT_INVALID = 7,   /* no valid shell could be built (nothing written) */
    EXIT_CANCELED = 130 /* interrupted (SIGINT / SIGTERM) */
};

/* The exit status of a core status. */
int sm_cli_exit_for(sm_status st);

typedef struct sm_remote_opts {
    const char *server;   /* base URL, e.g. http://127.0.0.1:8080 */
    const char *token;    /* bearer token, NULL for none */
    const char *cacert;   /* PEM file of the CA (or certificate) to trust for https, NULL for
                             the system's */
    int jobs;             /* jobs in flight when there are several inputs (>= 1) */
    int quiet;
    const char *cut;      /* --cut as given, NULL for the server's default */
    int preview_size;     /* --preview-size, 0 for the server's default */
    const atomic_int *cancel;   /* set on SIGINT / SIGTERM: jobs are DELETEd, exit 130 */
    /* progress of a single input (stage, fraction in [0, 1]); NULL for none */
    void (*progress)(void *ud, const char *stage, double fraction);
    void *progress_ud;
} sm_remote_opts;

typedef struct sm_remote_item {
    const char *input;
    const char *output;        /* tet mesh, in fmt */
    const char *diagnostics;   /* NULL, a path or "-" (stdout) */
    const char *preview;       /* NULL or a PNG path */
} sm_remote_item;

/* Runs every item as one job on the server, at most o->jobs at once, and writes its outputs
 * (each through a temporary file, renamed when complete; nothing is written for a failed
 * job). Messages go to stderr. Returns the exit status: 0, or that of the first failed item
 * in input order (EXIT_CANCELED when interrupted). */
int sm_remote_run(const sm_remote_opts *o, const sm_params *p, sm_tet_format fmt,
                  const sm_remote_item *items, size_t n);

#endif
