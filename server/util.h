/* shelld: small helpers shared by the daemon's modules: clocks, random job ids,
 * constant-time comparison, RFC 3339 timestamps. */
#ifndef SM_UTIL_H
#define SM_UTIL_H
#include <stddef.h>

#define SM_ID_LEN 32   /* 128 random bits as lowercase hex */

/* Seconds on CLOCK_MONOTONIC (durations, deadlines). */
double sm_util_mono(void);
/* Seconds since the Unix epoch (timestamps shown to users). */
double sm_util_wall(void);
/* Fills out[SM_ID_LEN + 1] with 128 bits from getrandom(); returns 0, or -1 if the kernel
 * gives no randomness (the caller must then refuse to create the job). */
int sm_util_random_id(char *out);
/* 1 if out looks like an id (SM_ID_LEN lowercase hex digits), else 0. */
int sm_util_is_id(const char *s);
/* Compares a[0..an) and b[0..bn) in time that depends only on bn (the secret's length). */
int sm_util_ct_equal(const char *a, size_t an, const char *b, size_t bn);
/* "2024-05-01T12:00:00.250Z" into buf (>= 32 bytes). */
void sm_util_rfc3339(double wall, char *buf, size_t n);

#endif
