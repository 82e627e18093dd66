/* shellmesh: error and warning record (see report.h). */
#include "report.h"
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

void sm_report_init(sm_report *r)
{
    if (r)
        memset(r, 0, sizeof *r);
}

void sm_report_error(sm_report *r, const char *fmt, ...)
{
    va_list ap;
    if (!r || r->error[0])
        return;
    va_start(ap, fmt);
    vsnprintf(r->error, sizeof r->error, fmt, ap);
    va_end(ap);
}

void sm_report_warn(sm_report *r, const char *code, size_t count, long long first,
                    const char *fmt, ...)
{
    va_list ap;
    sm_warning *w;
    if (!r)
        return;
    if (r->nwarnings >= SM_REPORT_MAX_WARNINGS) {
        r->dropped++;
        return;
    }
    w = &r->warnings[r->nwarnings++];
    snprintf(w->code, sizeof w->code, "%s", code);
    w->count = count;
    w->first = first;
    va_start(ap, fmt);
    vsnprintf(w->message, sizeof w->message, fmt, ap);
    va_end(ap);
}
