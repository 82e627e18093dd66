/* shelld: preview query and the producer of a shell's downloads (see pview.h). */
#include "pview.h"
#include <errno.h>
#include <string.h>
#include "../core/alloc.h"

sm_status sm_pview_query(sm_preview_opts *o, const char *key, const char *value, sm_report *r)
{
    if (!value)
        value = "";
    if (strcmp(key, "cut") == 0) {
        sm_preview_opts t = *o;
        const char *frac = strchr(value, ':');
        /* a plain decimal fraction: strtod's hex floats and "inf" are not part of the API */
        if ((frac && frac[1 + strspn(frac + 1, "0123456789.eE+-")] != '\0') ||
            sm_preview_parse_cut(value, &t, NULL) != SM_OK) {
            sm_report_error(r, "parameter 'cut' must be x, y, z or xyz, optionally followed "
                            "by :fraction with the fraction in [0, 1] (e.g. z:0.5) (got "
                            "\"%.64s\")", value);
            return SM_EINVAL;
        }
        *o = t;
        return SM_OK;
    }
    if (strcmp(key, "size") == 0) {
        long v = 0;
        size_t i = 0;
        /* digits only, at most 5 of them: no sign, spaces, hex or overflow */
        while (value[i] >= '0' && value[i] <= '9' && i < 5)
            v = v * 10 + (value[i++] - '0');
        if (i == 0 || value[i] != '\0' || v < SM_PVIEW_MIN_SIZE || v > SM_PVIEW_MAX_SIZE) {
            sm_report_error(r, "parameter 'size' must be an integer in %d..%d (got \"%.64s\")",
                            SM_PVIEW_MIN_SIZE, SM_PVIEW_MAX_SIZE, value);
            return SM_EINVAL;
        }
        o->size = (int)v;
        return SM_OK;
    }
    sm_report_error(r, "unknown query parameter '%.64s' (preview.png takes cut and size)",
                    key);
    return SM_EINVAL;
}

typedef struct membuf {
    unsigned char *p;
    size_t n, cap;
    int oom;
} membuf;

static int mem_write(void *ud, const void *buf, size_t n)
{
    membuf *m = ud;
    if (n > m->cap - m->n) {
        size_t cap = m->cap ? m->cap : 64 * 1024;
        unsigned char *p;
        while (n > cap - m->n) {
            if (cap > ((size_t)-1) / 2) {
                m->oom = 1;
                return -1;
            }
            cap *= 2;
        }
        p = sm_realloc_array(m->p, cap, 1);
        if (!p) {
            m->oom = 1;
            return -1;
        }
        m->p = p;
        m->cap = cap;
    }
    memcpy(m->p + m->n, buf, n);
    m->n += n;
    return 0;
}

sm_status sm_pview_produce(void *ctx, const sm_sink *sink)
{
    sm_pview *v = ctx;
    sm_image *img = NULL;
    membuf mb = {NULL, 0, 0, 0};
    sm_sink mem = {mem_write, &mb};
    sm_status st;
    int held = 0;
    if (v->format != SM_TET_UNKNOWN) {
        if (!v->tets) {
            sm_report_error(&v->rep, "no tets to write");
            return SM_EINVAL;
        }
        return sm_write_tets(v->tets, v->format, sink);
    }
    if (v->slots) {
        int rc;
        while ((rc = sem_wait(v->slots)) != 0 && errno == EINTR)
            ;
        held = rc == 0;
    }
    st = sm_preview_render(v->surface, v->tets, &v->opts, &img, NULL, &v->rep);
    if (st == SM_OK)
        st = sm_png_write(img, &mem, &v->rep);
    sm_image_destroy(img);
    if (held)
        sem_post(v->slots);
    if (st != SM_OK && mb.oom)
        st = SM_ENOMEM;
    if (st == SM_OK) {
        v->png_bytes = mb.n;
        if (sink->write(sink->ud, mb.p, mb.n) != 0)
            st = SM_EIO;
    }
    sm_free(mb.p);
    return st;
}
