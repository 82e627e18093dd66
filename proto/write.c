/* shellmesh: tet writer plumbing (see write.h): the bounded output buffer with its base64
 * stage, format names and MIME types, mesh validation, dispatch and the file sink. */
#include "write_impl.h"
#include "../core/alloc.h"
#include <errno.h>
#include <fcntl.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>
#include <strings.h>
#include <unistd.h>

/* ---- output buffer ---------------------------------------------------------------- */

sm_status sm__out_init(sm__out *o, const sm_sink *sink, size_t cap)
{
    memset(o, 0, sizeof *o);
    o->sink = sink;
    o->cap = cap ? cap : 1;
    o->buf = sm_malloc_array(o->cap, 1);
    o->status = o->buf ? SM_OK : SM_ENOMEM;
    return o->status;
}

static void sm__out_flush(sm__out *o)
{
    if (o->status != SM_OK || o->len == 0)
        return;
    if (o->sink->write(o->sink->ud, o->buf, o->len) != 0)
        o->status = SM_EIO;
    else
        o->total += o->len;
    o->len = 0;
}

sm_status sm__out_finish(sm__out *o)
{
    sm_status st;
    if (o->b64)
        sm__out_b64_end(o);
    sm__out_flush(o);
    st = o->status;
    sm_free(o->buf);
    o->buf = NULL;
    return st;
}

/* Copies into the buffer, flushing each time it fills up. */
static void sm__out_raw(sm__out *o, const unsigned char *p, size_t n)
{
    while (n > 0 && o->status == SM_OK) {
        size_t k = o->cap - o->len;
        if (k > n)
            k = n;
        memcpy(o->buf + o->len, p, k);
        o->len += k;
        p += k;
        n -= k;
        if (o->len == o->cap)
            sm__out_flush(o);
    }
}

static const char sm__b64_alphabet[] =
    "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

static void sm__b64_group(sm__out *o, const unsigned char *in, int n)
{
    unsigned char q[4];
    uint32_t v = (uint32_t)in[0] << 16;
    if (n > 1)
        v |= (uint32_t)in[1] << 8;
    if (n > 2)
        v |= in[2];
    q[0] = (unsigned char)sm__b64_alphabet[(v >> 18) & 63];
    q[1] = (unsigned char)sm__b64_alphabet[(v >> 12) & 63];
    q[2] = n > 1 ? (unsigned char)sm__b64_alphabet[(v >> 6) & 63] : '=';
    q[3] = n > 2 ? (unsigned char)sm__b64_alphabet[v & 63] : '=';
    sm__out_raw(o, q, 4);
}

void sm__out_bytes(sm__out *o, const void *p, size_t n)
{
    const unsigned char *s = p;
    if (o->status != SM_OK)
        return;
    if (!o->b64) {
        sm__out_raw(o, s, n);
        return;
    }
    for (size_t i = 0; i < n && o->status == SM_OK; i++) {
        o->b64in[o->b64n++] = s[i];
        if (o->b64n == 3) {
            sm__b64_group(o, o->b64in, 3);
            o->b64n = 0;
        }
    }
}

void sm__out_b64_begin(sm__out *o)
{
    o->b64 = 1;
    o->b64n = 0;
}

void sm__out_b64_end(sm__out *o)
{
    if (o->b64n > 0)
        sm__b64_group(o, o->b64in, o->b64n);
    o->b64 = 0;
    o->b64n = 0;
}

void sm__out_str(sm__out *o, const char *s) { sm__out_bytes(o, s, strlen(s)); }

void sm__out_fmt(sm__out *o, const char *fmt, ...)
{
    char line[512];
    va_list ap;
    int n;
    if (o->status != SM_OK)
        return;
    va_start(ap, fmt);
    n = vsnprintf(line, sizeof line, fmt, ap);
    va_end(ap);
    if (n < 0 || (size_t)n >= sizeof line) {
        o->status = SM_EINTERNAL;
        return;
    }
    sm__out_bytes(o, line, (size_t)n);
}

static void sm__out_uint(sm__out *o, uint64_t v, int nbytes, int order)
{
    unsigned char b[8];
    for (int k = 0; k < nbytes; k++) {
        int shift = 8 * (order == SM__BE ? nbytes - 1 - k : k);
        b[k] = (unsigned char)(v >> shift);
    }
    sm__out_bytes(o, b, (size_t)nbytes);
}

void sm__out_u8(sm__out *o, unsigned v)
{
    unsigned char b = (unsigned char)v;
    sm__out_bytes(o, &b, 1);
}

void sm__out_u32(sm__out *o, uint32_t v, int order) { sm__out_uint(o, v, 4, order); }
void sm__out_u64(sm__out *o, uint64_t v, int order) { sm__out_uint(o, v, 8, order); }

void sm__out_f64(sm__out *o, double x, int order)
{
    uint64_t bits;
    memcpy(&bits, &x, sizeof bits);
    sm__out_uint(o, bits, 8, order);
}

/* ---- names -------------------------------------------------------------------------- */

static const struct {
    const char *name;
    sm_tet_format f;
    const char *mime;
} sm__formats[] = {
    {"msh", SM_TET_MSH, "application/octet-stream"},
    {"msh-ascii", SM_TET_MSH_ASCII, "text/plain; charset=us-ascii"},
    {"vtu", SM_TET_VTU, "application/xml"},
    {"vtk", SM_TET_VTK, "application/octet-stream"},
    {"mesh", SM_TET_MEDIT, "text/plain; charset=us-ascii"},
    {"node", SM_TET_NODE, "text/plain; charset=us-ascii"},
    {"ele", SM_TET_ELE, "text/plain; charset=us-ascii"},
};
#define SM__NFORMATS (sizeof sm__formats / sizeof sm__formats[0])

sm_tet_format sm_tet_format_from_name(const char *name)
{
    if (!name)
        return SM_TET_UNKNOWN;
    for (size_t i = 0; i < SM__NFORMATS; i++)
        if (strcmp(name, sm__formats[i].name) == 0)
            return sm__formats[i].f;
    return SM_TET_UNKNOWN;
}

sm_tet_format sm_tet_format_from_path(const char *path, int ascii)
{
    static const struct {
        const char *ext;
        sm_tet_format f;
    } exts[] = {{"vtu", SM_TET_VTU}, {"vtk", SM_TET_VTK}, {"mesh", SM_TET_MEDIT},
                {"node", SM_TET_NODE}, {"ele", SM_TET_ELE}};
    const char *dot = path ? strrchr(path, '.') : NULL;
    const char *slash = path ? strrchr(path, '/') : NULL;
    if (!dot || (slash && slash > dot))
        return SM_TET_UNKNOWN;
    if (strcasecmp(dot + 1, "msh") == 0)
        return ascii ? SM_TET_MSH_ASCII : SM_TET_MSH;
    for (size_t i = 0; i < sizeof exts / sizeof exts[0]; i++)
        if (strcasecmp(dot + 1, exts[i].ext) == 0)
            return exts[i].f;
    return SM_TET_UNKNOWN;
}

const char *sm_tet_format_mime(sm_tet_format f)
{
    for (size_t i = 0; i < SM__NFORMATS; i++)
        if (sm__formats[i].f == f)
            return sm__formats[i].mime;
    return "application/octet-stream";
}

/* ---- validation and dispatch -------------------------------------------------------- */

static sm_status sm__tets_validate(const sm_tetmesh *m, sm_report *r)
{
    int nl;
    if (!m || (m->np && !m->p) || (m->ntet && !m->tet)) {
        sm_report_error(r, "tet writer: missing mesh or arrays");
        return SM_EINVAL;
    }
    nl = sm__tet_nlayers(m);
    for (size_t i = 0; i < m->ntet; i++) {
        const uint32_t *t = m->tet + 4 * i;
        int32_t l = sm__tet_layer(m, i);
        for (int k = 0; k < 4; k++)
            if (t[k] >= m->np) {
                sm_report_error(r, "tet writer: tet %zu references point %u of %zu", i,
                                (unsigned)t[k], m->np);
                return SM_EINVAL;
            }
        if (l < 0 || l >= nl) {
            sm_report_error(r, "tet writer: tet %zu has layer %d outside [0, %d)", i,
                            (int)l, nl);
            return SM_EINVAL;
        }
    }
    return SM_OK;
}

sm_status sm__write_tets_chunked(const sm_tetmesh *m, sm_tet_format f, const sm_sink *sink,
                                 size_t chunk, sm_report *r)
{
    sm__out o;
    sm_status st, fin;
    if (!sink || !sink->write) {
        sm_report_error(r, "tet writer: no sink");
        return SM_EINVAL;
    }
    if (f <= SM_TET_UNKNOWN || f > SM_TET_ELE) {
        sm_report_error(r, "tet writer: unknown format %d", (int)f);
        return SM_EFORMAT;
    }
    st = sm__tets_validate(m, r);
    if (st != SM_OK)
        return st;
    st = sm__out_init(&o, sink, chunk);
    if (st != SM_OK)
        goto done;
    switch (f) {
    case SM_TET_MSH: st = sm__write_msh(m, 1, &o); break;
    case SM_TET_MSH_ASCII: st = sm__write_msh(m, 0, &o); break;
    case SM_TET_VTU: st = sm__write_vtu(m, &o); break;
    case SM_TET_VTK: st = sm__write_vtk(m, &o); break;
    case SM_TET_MEDIT: st = sm__write_medit(m, &o); break;
    case SM_TET_NODE: st = sm__write_node(m, &o); break;
    case SM_TET_ELE: st = sm__write_ele(m, &o); break;
    default: st = SM_EFORMAT; break;
    }
done:
    fin = sm__out_finish(&o);
    if (st == SM_OK)
        st = fin;
    if (st == SM_EIO)
        sm_report_error(r, "tet writer: the sink failed after %zu bytes", o.total);
    else if (st == SM_ELIMIT)
        sm_report_error(r, "tet writer: mesh too large for this format's integer fields");
    return st;
}

sm_status sm_write_tets(const sm_tetmesh *m, sm_tet_format f, const sm_sink *sink)
{
    return sm__write_tets_chunked(m, f, sink, SM__OUT_CHUNK, NULL);
}

/* ---- files -------------------------------------------------------------------------- */

typedef struct sm__fd_sink {
    int fd;
    int err;   /* errno of the first failed write */
} sm__fd_sink;

static int sm__fd_write(void *ud, const void *buf, size_t n)
{
    sm__fd_sink *s = ud;
    const char *p = buf;
    while (n > 0) {
        ssize_t k = write(s->fd, p, n);
        if (k < 0 && errno == EINTR)
            continue;
        if (k <= 0) {
            s->err = k < 0 ? errno : EIO;
            return -1;
        }
        p += k;
        n -= (size_t)k;
    }
    return 0;
}

sm_status sm__write_file(const char *path, sm__produce_fn produce, void *ud, sm_report *r)
{
    sm__fd_sink fs = {-1, 0};
    sm_sink sink = {sm__fd_write, &fs};
    sm_status st;
    if (!path) {
        sm_report_error(r, "writer: no path");
        return SM_EINVAL;
    }
    fs.fd = open(path, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fs.fd < 0) {
        sm_report_error(r, "cannot create %s: %s", path, strerror(errno));
        return SM_EIO;
    }
    st = produce(ud, &sink, r);
    if (close(fs.fd) != 0 && st == SM_OK) {
        fs.err = errno;
        st = SM_EIO;
    }
    if (st != SM_OK) {
        if (st == SM_EIO)
            sm_report_error(r, "cannot write %s: %s", path, strerror(fs.err ? fs.err : EIO));
        unlink(path);
    }
    return st;
}

typedef struct sm__tets_job {
    const sm_tetmesh *m;
    sm_tet_format f;
} sm__tets_job;

static sm_status sm__produce_tets(void *ud, const sm_sink *sink, sm_report *r)
{
    const sm__tets_job *j = ud;
    sm_report local;
    sm_status st;
    /* The file layer reports I/O errors with the path and errno; keep other messages. */
    sm_report_init(&local);
    st = sm__write_tets_chunked(j->m, j->f, sink, SM__OUT_CHUNK, &local);
    if (st != SM_OK && st != SM_EIO)
        sm_report_error(r, "%s", local.error);
    return st;
}

/* PATH.node -> PATH.ele; any other name gets ".ele" appended. Caller frees. */
static char *sm__ele_path(const char *path)
{
    size_t n = strlen(path);
    char *s = sm_malloc_array(n + 5, 1);
    if (!s)
        return NULL;
    memcpy(s, path, n + 1);
    if (n >= 5 && strcasecmp(path + n - 5, ".node") == 0)
        n -= 5;
    memcpy(s + n, ".ele", 5);
    return s;
}

sm_status sm_write_tets_file(const sm_tetmesh *m, const char *path, sm_tet_format f,
                             sm_report *r)
{
    sm__tets_job job = {m, f};
    char *ele = NULL;
    sm_status st;
    if (f <= SM_TET_UNKNOWN || f > SM_TET_ELE) {
        sm_report_error(r, "tet writer: unknown format %d", (int)f);
        return SM_EFORMAT;
    }
    /* Validate before creating (and truncating) anything. */
    st = sm__tets_validate(m, r);
    if (st != SM_OK)
        return st;
    if (!path) {
        sm_report_error(r, "tet writer: no path");
        return SM_EINVAL;
    }
    st = sm__write_file(path, sm__produce_tets, &job, r);
    if (st != SM_OK || f != SM_TET_NODE)
        goto done;
    ele = sm__ele_path(path);
    if (!ele) {
        st = SM_ENOMEM;
        goto done;
    }
    job.f = SM_TET_ELE;
    st = sm__write_file(ele, sm__produce_tets, &job, r);
    if (st != SM_OK)
        unlink(path);   /* never leave a .node without its .ele */
done:
    sm_free(ele);
    return st;
}
