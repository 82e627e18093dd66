/* shelld: line logger (see log.h). */
#include "log.h"
#include <stdarg.h>
#include <stdatomic.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>
#include "util.h"

static atomic_int level = SM_LOG_INFO;
static const char *const names[] = {"error", "warn", "info", "debug"};

void sm_log_set_level(sm_log_level l)
{
    atomic_store(&level, (int)l);
}

int sm_log_enabled(sm_log_level l)
{
    return (int)l <= atomic_load(&level);
}

int sm_log_level_from_name(const char *name, sm_log_level *out)
{
    for (int i = 0; i < 4; i++) {
        if (strcmp(name, names[i]) == 0) {
            *out = (sm_log_level)i;
            return 0;
        }
    }
    return -1;
}

void sm_log(sm_log_level l, const char *job, const char *fmt, ...)
{
    char line[1024], ts[40];
    va_list ap;
    int n, k;
    if (!sm_log_enabled(l))
        return;
    sm_util_rfc3339(sm_util_wall(), ts, sizeof ts);
    n = snprintf(line, sizeof line, "%s %-5s job=%s ", ts, names[l], job ? job : "-");
    if (n < 0)
        return;
    va_start(ap, fmt);
    k = vsnprintf(line + n, sizeof line - (size_t)n - 1, fmt, ap);
    va_end(ap);
    if (k < 0)
        k = 0;
    n += k;
    if (n > (int)sizeof line - 2)
        n = (int)sizeof line - 2;
    /* one event, one line, and no terminal escapes: messages quote client bytes (paths,
     * names), so every control character becomes a space */
    for (int i = 0; i < n; i++)
        if ((unsigned char)line[i] < 0x20 || line[i] == 0x7f)
            line[i] = ' ';
    line[n++] = '\n';
    if (write(STDERR_FILENO, line, (size_t)n) < 0) {
        /* nowhere left to report it */
    }
}
