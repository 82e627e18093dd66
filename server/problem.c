/* shelld: problem details (see problem.h). */
#include "problem.h"
#include <cJSON.h>
#include <string.h>
#include "../core/alloc.h"
#include "../core/status.h"

static const struct {
    int status;
    const char *slug, *title;
} table[] = {
#define SM__PB_ROW(name, status, slug, title) {status, slug, title},
    SM_PROBLEM_LIST(SM__PB_ROW)
#undef SM__PB_ROW
};

int sm_problem_status(sm_problem p)
{
    return (unsigned)p < SM_PB_COUNT ? table[p].status : 500;
}

sm_problem sm_problem_for_status(int st)
{
    switch ((sm_status)st) {
    case SM_ENOMEM:
    case SM_EEMBREE:
    case SM_EINTERNAL:
    case SM_EIO:
        return SM_PB_INTERNAL;
    case SM_EINVAL:
        return SM_PB_PARAMS;
    case SM_EINVALIDSHELL:
        return SM_PB_INVALID_SHELL;
    default:
        return SM_PB_MESH;
    }
}

const char *sm_problem_slug(sm_problem p)
{
    return (unsigned)p < SM_PB_COUNT ? table[p].slug : "internal";
}

sm_problem sm_problem_from_slug(const char *slug)
{
    for (unsigned i = 0; slug && i < SM_PB_COUNT; i++)
        if (strcmp(table[i].slug, slug) == 0)
            return (sm_problem)i;
    return SM_PB_INTERNAL;
}

const char *sm_problem_title(sm_problem p)
{
    return (unsigned)p < SM_PB_COUNT ? table[p].title : "Internal error";
}

/* Length of the well-formed UTF-8 sequence at s (1..4), or 0 if it is not one (a stray or
 * truncated continuation, an overlong form, a surrogate, or beyond U+10FFFF). */
static size_t utf8_len(const unsigned char *s)
{
    unsigned c = s[0], k, cp;
    if (c < 0x80)
        return 1;
    if (c >= 0xc2 && c <= 0xdf)
        k = 1, cp = c & 0x1f;
    else if (c >= 0xe0 && c <= 0xef)
        k = 2, cp = c & 0x0f;
    else if (c >= 0xf0 && c <= 0xf4)
        k = 3, cp = c & 0x07;
    else
        return 0;
    for (unsigned i = 1; i <= k; i++) {
        if ((s[i] & 0xc0) != 0x80)   /* also stops at the terminating NUL */
            return 0;
        cp = (cp << 6) | (s[i] & 0x3f);
    }
    if ((k == 2 && (cp < 0x800 || (cp >= 0xd800 && cp <= 0xdfff))) ||
        (k == 3 && (cp < 0x10000 || cp > 0x10ffff)))
        return 0;
    return k + 1;
}

/* A copy of s that is valid UTF-8: every byte that does not start a well-formed sequence
 * becomes U+FFFD. Details quote client bytes (names, URLs, part headers), and JSON must be
 * UTF-8 (RFC 8259). NULL on allocation failure. */
static char *utf8_clean(const char *s)
{
    const unsigned char *u = (const unsigned char *)s;
    size_t n = strlen(s), k = 0;
    char *out = sm_malloc_array(n + 1, 3);   /* at most 3 bytes out per byte in */
    if (!out)
        return NULL;
    while (*u) {
        size_t l = utf8_len(u);
        if (l == 0) {
            memcpy(out + k, "\xEF\xBF\xBD", 3);
            k += 3;
            u++;
        } else {
            memcpy(out + k, u, l);
            k += l;
            u += l;
        }
    }
    out[k] = '\0';
    return out;
}

char *sm_problem_json(sm_problem p, const char *detail, const char *instance, const char *job)
{
    char type[96];
    cJSON *o = cJSON_CreateObject();
    char *s = NULL, *out = NULL;
    char *d = utf8_clean(detail ? detail : "");
    char *in = instance ? utf8_clean(instance) : NULL;
    int ok = o != NULL && d != NULL && (in != NULL || !instance);
    strcpy(type, SM_PROBLEM_TYPE_PREFIX);
    strncat(type, sm_problem_slug(p), sizeof type - strlen(type) - 1);
    ok = ok && cJSON_AddStringToObject(o, "type", type);
    ok = ok && cJSON_AddStringToObject(o, "title", sm_problem_title(p));
    ok = ok && cJSON_AddNumberToObject(o, "status", sm_problem_status(p));
    ok = ok && cJSON_AddStringToObject(o, "detail", d);
    if (ok && in)
        ok = cJSON_AddStringToObject(o, "instance", in) != NULL;
    if (ok && job)
        ok = cJSON_AddStringToObject(o, "job", job) != NULL;
    if (ok)
        s = cJSON_PrintUnformatted(o);
    cJSON_Delete(o);
    sm_free(d);
    sm_free(in);
    if (s) {
        size_t n = strlen(s) + 1;
        out = sm_malloc_array(n, 1);
        if (out)
            memcpy(out, s, n);
        cJSON_free(s);
    }
    return out;
}
