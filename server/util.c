/* shelld: clocks, ids, constant-time comparison, timestamps (see util.h). */
#include "util.h"
#include <errno.h>
#include <stdio.h>
#include <string.h>
#include <sys/random.h>
#include <time.h>

double sm_util_mono(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

double sm_util_wall(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int sm_util_random_id(char *out)
{
    static const char hex[] = "0123456789abcdef";
    unsigned char b[SM_ID_LEN / 2];
    size_t got = 0;
    while (got < sizeof b) {
        ssize_t k = getrandom(b + got, sizeof b - got, 0);
        if (k < 0) {
            if (errno == EINTR)
                continue;
            return -1;
        }
        got += (size_t)k;
    }
    for (size_t i = 0; i < sizeof b; i++) {
        out[2 * i] = hex[b[i] >> 4];
        out[2 * i + 1] = hex[b[i] & 15];
    }
    out[SM_ID_LEN] = '\0';
    return 0;
}

int sm_util_is_id(const char *s)
{
    size_t i;
    for (i = 0; i < SM_ID_LEN; i++)
        if (!((s[i] >= '0' && s[i] <= '9') || (s[i] >= 'a' && s[i] <= 'f')))
            return 0;
    return s[i] == '\0';
}

int sm_util_ct_equal(const char *a, size_t an, const char *b, size_t bn)
{
    /* The lengths are compared as a whole: folding an ^ bn into an unsigned would let a
     * length differing by a multiple of 2^32 compare equal. */
    unsigned diff = an != bn;
    for (size_t i = 0; i < bn; i++) {
        unsigned char x = i < an ? (unsigned char)a[i] : 0;
        diff |= (unsigned)(x ^ (unsigned char)b[i]);
    }
    return diff == 0;
}

void sm_util_rfc3339(double wall, char *buf, size_t n)
{
    time_t t = (time_t)wall;
    struct tm tm;
    int ms = (int)((wall - (double)t) * 1000.0);
    if (ms < 0)
        ms = 0;
    if (ms > 999)
        ms = 999;
    gmtime_r(&t, &tm);
    snprintf(buf, n, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", tm.tm_year + 1900, tm.tm_mon + 1,
             tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec, ms);
}
