/* shelld: SSE event history (see evlog.h). */
#include "evlog.h"
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "../core/alloc.h"

void sm_evlog_init(sm_evlog *l)
{
    memset(l, 0, sizeof *l);
}

void sm_evlog_free(sm_evlog *l)
{
    for (size_t i = 0; i < l->n; i++)
        sm_free(l->frames[i]);
    sm_free(l->frames);
    sm_free(l->lens);
    memset(l, 0, sizeof *l);
}

sm_status sm_evlog_append(sm_evlog *l, const char *type, const char *data)
{
    size_t tl = strlen(type), dl = strlen(data), lines = 1, cap, pos;
    char *f;
    if (tl == 0 || tl > 32)
        return SM_EINVAL;
    for (size_t i = 0; i < tl; i++)
        if (!((type[i] >= 'a' && type[i] <= 'z') || type[i] == '_'))
            return SM_EINVAL;
    for (size_t i = 0; i < dl; i++)
        lines += data[i] == '\n';
    if (l->n == l->cap) {
        size_t nc = l->cap ? 2 * l->cap : 16;
        char **fr = sm_realloc_array(l->frames, nc, sizeof *fr);
        size_t *ln;
        if (!fr)
            return SM_ENOMEM;
        l->frames = fr;
        ln = sm_realloc_array(l->lens, nc, sizeof *ln);
        if (!ln)
            return SM_ENOMEM;
        l->lens = ln;
        l->cap = nc;
    }
    /* "id: " 20 digits "\nevent: " type "\n" + per line "data: " ... "\n" + "\n" */
    cap = 4 + 20 + 8 + tl + 1 + dl + 7 * lines + 2;
    f = sm_malloc_array(cap, 1);
    if (!f)
        return SM_ENOMEM;
    pos = (size_t)snprintf(f, cap, "id: %zu\nevent: %s\ndata: ", l->n + 1, type);
    for (size_t i = 0; i < dl; i++) {
        if (data[i] == '\r')
            continue;
        if (data[i] == '\n') {
            memcpy(f + pos, "\ndata: ", 7);
            pos += 7;
        } else {
            f[pos++] = data[i];
        }
    }
    f[pos++] = '\n';
    f[pos++] = '\n';
    l->frames[l->n] = f;
    l->lens[l->n] = pos;
    l->n++;
    return SM_OK;
}

size_t sm_evlog_resume_index(const char *last_event_id, size_t n)
{
    char *end = NULL;
    unsigned long long v;
    if (!last_event_id || last_event_id[0] < '0' || last_event_id[0] > '9')
        return 0;
    v = strtoull(last_event_id, &end, 10);
    while (*end == ' ' || *end == '\t')
        end++;
    if (*end != '\0')
        return 0;
    return v > n ? n : (size_t)v;
}

size_t sm_evlog_read(const sm_evlog *l, size_t *index, size_t *offset, char *buf, size_t max)
{
    size_t done = 0;
    while (done < max && *index < l->n) {
        size_t left = l->lens[*index] - *offset, k = max - done < left ? max - done : left;
        memcpy(buf + done, l->frames[*index] + *offset, k);
        done += k;
        *offset += k;
        if (*offset == l->lens[*index]) {
            (*index)++;
            *offset = 0;
        }
    }
    return done;
}
