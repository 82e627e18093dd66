/* shellmesh: caller-owned record of what went wrong (one error) and what was repaired or
 * noticed (warnings, each with a count and the first offending index). Every function that
 * takes an sm_report accepts NULL. Not thread-safe: fill it from one thread. */
#ifndef SM_REPORT_H
#define SM_REPORT_H
#include <stddef.h>

#define SM_REPORT_MAX_WARNINGS 64

typedef struct sm_warning {
    char code[32];     /* stable machine-readable name, e.g. "welded_vertices" */
    size_t count;      /* how many items it concerns */
    long long first;   /* first offending index (vertex/triangle/edge), -1 if none */
    char message[224]; /* human-readable sentence */
} sm_warning;

typedef struct sm_report {
    char error[512];   /* precise message of the failure, "" when none */
    size_t nwarnings;  /* <= SM_REPORT_MAX_WARNINGS; later warnings are counted in dropped */
    size_t dropped;
    sm_warning warnings[SM_REPORT_MAX_WARNINGS];
} sm_report;

void sm_report_init(sm_report *r);
/* Sets r->error (printf-style); keeps the first error if one is already set. */
void sm_report_error(sm_report *r, const char *fmt, ...)
    __attribute__((format(printf, 2, 3)));
void sm_report_warn(sm_report *r, const char *code, size_t count, long long first,
                    const char *fmt, ...) __attribute__((format(printf, 5, 6)));

#endif
