/* shellmesh: the shell binary (see shellbin.h): written through the writers' bounded output
 * buffer (write_impl.h) with a running CRC, read back from untrusted bytes. */
#include "shellbin.h"
#include <string.h>
#include "../core/alloc.h"
#include "write_impl.h"

#define F_LAYER 1u
#define F_TRI 2u
#define F_SURFACE 4u
#define F_SHARED 8u   /* surface vertices = the tets' first nsurf points: not stored */
#define F_ALL (F_LAYER | F_TRI | F_SURFACE | F_SHARED)
#define TRAILER 4

static const unsigned char magic[8] = {'S', 'M', 'S', 'H', 'E', 'L', 'L', '\0'};

/* CRC-32, reflected polynomial 0xEDB88320, four bits at a time: a 16-entry table needs no
 * initialisation (so no race between threads) and runs at a few hundred MB/s, well ahead
 * of Redis. */
uint32_t sm_shellbin_crc32(uint32_t crc, const void *p, size_t n)
{
    static const uint32_t t[16] = {
        0x00000000u, 0x1DB71064u, 0x3B6E20C8u, 0x26D930ACu, 0x76DC4190u, 0x6B6B51F4u,
        0x4DB26158u, 0x5005713Cu, 0xEDB88320u, 0xF00F9344u, 0xD6D6A3E8u, 0xCB61B38Cu,
        0x9B64C2B0u, 0x86D3D2D4u, 0xA00AE278u, 0xBDBDF21Cu};
    const unsigned char *b = p;
    crc = ~crc;
    for (size_t i = 0; i < n; i++) {
        crc ^= b[i];
        crc = (crc >> 4) ^ t[crc & 15];
        crc = (crc >> 4) ^ t[crc & 15];
    }
    return ~crc;
}

/* What the header says. */
typedef struct counts {
    uint32_t flags;
    uint64_t np, ntet, nsurf, nv, nt;
    int32_t nlayers;
} counts;

/* *total += n * k, 0; -1 when that overflows size_t. */
static int add_array(size_t *total, uint64_t n, size_t k)
{
    size_t bytes;
    if (n > SIZE_MAX || sm_mul_size((size_t)n, k, &bytes) != 0 || bytes > SIZE_MAX - *total)
        return -1;
    *total += bytes;
    return 0;
}

/* The byte length the counts give, header and trailer included; -1 on overflow. */
static int layout_size(const counts *c, size_t *out)
{
    size_t t = SM_SHELLBIN_HEADER + TRAILER;
    int surf = (c->flags & F_SURFACE) != 0;
    if (add_array(&t, c->np, 3 * sizeof(double)) ||
        (surf && !(c->flags & F_SHARED) && add_array(&t, c->nv, 3 * sizeof(double))) ||
        add_array(&t, c->ntet, 4 * sizeof(uint32_t)) ||
        ((c->flags & F_LAYER) && add_array(&t, c->ntet, sizeof(int32_t))) ||
        ((c->flags & F_TRI) && add_array(&t, c->ntet, sizeof(int32_t))) ||
        (surf && add_array(&t, c->nt, 3 * sizeof(uint32_t))))
        return -1;
    *out = t;
    return 0;
}

static void counts_of(const sm_mesh *s, const sm_tetmesh *m, counts *c)
{
    memset(c, 0, sizeof *c);
    c->flags = (m->layer ? F_LAYER : 0) | (m->tri ? F_TRI : 0);
    c->np = m->np;
    c->ntet = m->ntet;
    c->nsurf = m->nsurf;
    c->nlayers = m->nlayers;
    if (!s)
        return;
    c->flags |= F_SURFACE;
    c->nv = s->nv;
    c->nt = s->nt;
    /* the pipeline's case (mesh.h: the first nsurf points are the surface vertices); a
     * surface that differs in any bit is stored whole */
    if (s->nv == m->nsurf && m->nsurf <= m->np &&
        (s->nv == 0 || memcmp(s->v, m->p, s->nv * 3 * sizeof(double)) == 0))
        c->flags |= F_SHARED;
}

sm_status sm_shellbin_size(const sm_mesh *surface, const sm_tetmesh *tets, size_t *out)
{
    counts c;
    *out = 0;
    if (!tets)
        return SM_EINVAL;
    counts_of(surface, tets, &c);
    return layout_size(&c, out) == 0 ? SM_OK : SM_ELIMIT;
}

/* ---- writing ------------------------------------------------------------------------------ */

static sm_status check_meshes(const sm_mesh *s, const sm_tetmesh *m, sm_report *r)
{
    int nl;
    if (!m || (m->np && !m->p) || (m->ntet && !m->tet) ||
        (s && ((s->nv && !s->v) || (s->nt && !s->t)))) {
        sm_report_error(r, "shell binary: missing mesh or arrays");
        return SM_EINVAL;
    }
    if (m->nsurf > m->np || m->nlayers < 0) {
        sm_report_error(r, "shell binary: %zu surface points of %zu, %d layers", m->nsurf,
                        m->np, m->nlayers);
        return SM_EINVAL;
    }
    nl = sm__tet_nlayers(m);
    for (size_t i = 0; i < m->ntet; i++) {
        for (int k = 0; k < 4; k++)
            if (m->tet[4 * i + (size_t)k] >= m->np) {
                sm_report_error(r, "shell binary: tet %zu references point %u of %zu", i,
                                (unsigned)m->tet[4 * i + (size_t)k], m->np);
                return SM_EINVAL;
            }
        if (m->layer && (m->layer[i] < 0 || m->layer[i] >= nl)) {
            sm_report_error(r, "shell binary: tet %zu has layer %d outside [0, %d)", i,
                            (int)m->layer[i], nl);
            return SM_EINVAL;
        }
    }
    for (size_t i = 0; s && i < 3 * s->nt; i++)
        if (s->t[i] >= s->nv) {
            sm_report_error(r, "shell binary: surface triangle %zu references vertex %u of %zu",
                            i / 3, (unsigned)s->t[i], s->nv);
            return SM_EINVAL;
        }
    return SM_OK;
}

/* The sink behind the output buffer: every byte goes through the checksum on its way. */
typedef struct crc_sink {
    const sm_sink *to;
    uint32_t crc;
} crc_sink;

static int crc_write(void *ud, const void *p, size_t n)
{
    crc_sink *c = ud;
    c->crc = sm_shellbin_crc32(c->crc, p, n);
    return c->to->write(c->to->ud, p, n);
}

static void out_f64s(sm__out *o, const double *v, size_t n)
{
    for (size_t i = 0; i < n && sm__out_ok(o); i++)
        sm__out_f64(o, v[i], SM__LE);
}

static void out_u32s(sm__out *o, const uint32_t *v, size_t n)
{
    for (size_t i = 0; i < n && sm__out_ok(o); i++)
        sm__out_u32(o, v[i], SM__LE);
}

static void out_i32s(sm__out *o, const int32_t *v, size_t n)
{
    for (size_t i = 0; i < n && sm__out_ok(o); i++)
        sm__out_u32(o, (uint32_t)v[i], SM__LE);
}

sm_status sm_shellbin_write(const sm_mesh *surface, const sm_tetmesh *tets,
                            const sm_sink *sink, sm_report *r)
{
    crc_sink cs = {sink, 0};
    sm_sink through = {crc_write, &cs};
    unsigned char trailer[TRAILER];
    counts c;
    size_t total;
    sm__out o;
    sm_status st = check_meshes(surface, tets, r);
    if (st != SM_OK)
        return st;
    counts_of(surface, tets, &c);
    if (layout_size(&c, &total) != 0) {
        sm_report_error(r, "shell binary: %zu points and %zu tets overflow a size", tets->np,
                        tets->ntet);
        return SM_ELIMIT;
    }
    st = sm__out_init(&o, &through, SM__OUT_CHUNK);
    if (st == SM_OK) {
        sm__out_bytes(&o, magic, sizeof magic);
        sm__out_u32(&o, SM_SHELLBIN_VERSION, SM__LE);
        sm__out_u32(&o, c.flags, SM__LE);
        sm__out_u64(&o, c.np, SM__LE);
        sm__out_u64(&o, c.ntet, SM__LE);
        sm__out_u64(&o, c.nsurf, SM__LE);
        sm__out_u64(&o, c.nv, SM__LE);
        sm__out_u64(&o, c.nt, SM__LE);
        sm__out_u32(&o, (uint32_t)c.nlayers, SM__LE);
        sm__out_u32(&o, 0, SM__LE);
        out_f64s(&o, tets->p, 3 * tets->np);
        if (surface && !(c.flags & F_SHARED))
            out_f64s(&o, surface->v, 3 * surface->nv);
        out_u32s(&o, tets->tet, 4 * tets->ntet);
        if (tets->layer)
            out_i32s(&o, tets->layer, tets->ntet);
        if (tets->tri)
            out_i32s(&o, tets->tri, tets->ntet);
        if (surface)
            out_u32s(&o, surface->t, 3 * surface->nt);
    }
    /* flushed (and checksummed) before the trailer goes straight to the sink */
    st = sm__out_finish(&o);
    if (st == SM_OK) {
        for (int k = 0; k < TRAILER; k++)
            trailer[k] = (unsigned char)(cs.crc >> (8 * k));
        if (sink->write(sink->ud, trailer, sizeof trailer) != 0)
            st = SM_EIO;
    }
    if (st == SM_EIO)
        sm_report_error(r, "shell binary: the sink failed (%zu bytes to write)", total);
    return st;
}

/* ---- reading ------------------------------------------------------------------------------ */

static uint32_t rd32(const unsigned char *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static uint64_t rd64(const unsigned char *p)
{
    return (uint64_t)rd32(p) | (uint64_t)rd32(p + 4) << 32;
}

static const unsigned char *in_f64s(const unsigned char *q, double *v, size_t n)
{
    for (size_t i = 0; i < n; i++, q += 8) {
        uint64_t bits = rd64(q);
        memcpy(&v[i], &bits, sizeof bits);
    }
    return q;
}

static const unsigned char *in_u32s(const unsigned char *q, uint32_t *v, size_t n)
{
    for (size_t i = 0; i < n; i++, q += 4)
        v[i] = rd32(q);
    return q;
}

/* The header's own consistency, before any size is computed from it. */
static sm_status check_header(const counts *c, uint32_t reserved, sm_report *r)
{
    if (c->flags & ~F_ALL) {
        sm_report_error(r, "shell binary: unknown flags 0x%x (version 1 knows 0x%x)",
                        (unsigned)c->flags, (unsigned)F_ALL);
        return SM_EPARSE;
    }
    if (reserved != 0) {
        sm_report_error(r, "shell binary: reserved header field is 0x%x, not 0",
                        (unsigned)reserved);
        return SM_EPARSE;
    }
    if (c->nlayers < 0) {
        sm_report_error(r, "shell binary: %d layers", (int)c->nlayers);
        return SM_EPARSE;
    }
    if (c->nsurf > c->np) {
        sm_report_error(r, "shell binary: %llu surface points of %llu points",
                        (unsigned long long)c->nsurf, (unsigned long long)c->np);
        return SM_EPARSE;
    }
    if (!(c->flags & F_SURFACE) && (c->nv || c->nt || (c->flags & F_SHARED))) {
        sm_report_error(r, "shell binary: surface counts (%llu vertices, %llu triangles) or "
                        "flags without a surface", (unsigned long long)c->nv,
                        (unsigned long long)c->nt);
        return SM_EPARSE;
    }
    if ((c->flags & F_SHARED) && c->nv != c->nsurf) {
        sm_report_error(r, "shell binary: a surface of %llu vertices cannot be the first %llu "
                        "points", (unsigned long long)c->nv, (unsigned long long)c->nsurf);
        return SM_EPARSE;
    }
    return SM_OK;
}

/* Index and layer ranges of the decoded arrays. */
static sm_status check_ranges(const sm_mesh *s, const sm_tetmesh *m, sm_report *r)
{
    int nl = sm__tet_nlayers(m);
    for (size_t i = 0; i < 4 * m->ntet; i++)
        if (m->tet[i] >= m->np) {
            sm_report_error(r, "shell binary: tet %zu references point %u of %zu", i / 4,
                            (unsigned)m->tet[i], m->np);
            return SM_EPARSE;
        }
    for (size_t i = 0; m->layer && i < m->ntet; i++)
        if (m->layer[i] < 0 || m->layer[i] >= nl) {
            sm_report_error(r, "shell binary: tet %zu has layer %d outside [0, %d)", i,
                            (int)m->layer[i], nl);
            return SM_EPARSE;
        }
    for (size_t i = 0; s && i < 3 * s->nt; i++)
        if (s->t[i] >= s->nv) {
            sm_report_error(r, "shell binary: surface triangle %zu references vertex %u of %zu",
                            i / 3, (unsigned)s->t[i], s->nv);
            return SM_EPARSE;
        }
    return SM_OK;
}

sm_status sm_shellbin_read(const void *buf, size_t len, sm_mesh **surface, sm_tetmesh **tets,
                           sm_report *r)
{
    const unsigned char *b = buf, *q;
    sm_mesh *s = NULL;
    sm_tetmesh *m = NULL;
    uint32_t version, want, got;
    size_t need;
    counts c;
    sm_status st;
    *surface = NULL;
    *tets = NULL;
    if (!b)
        len = 0;
    if (len < SM_SHELLBIN_HEADER + TRAILER) {
        sm_report_error(r, "shell binary: %zu bytes, shorter than its %d-byte header and "
                        "checksum", len, SM_SHELLBIN_HEADER + TRAILER);
        return len >= sizeof magic && memcmp(b, magic, sizeof magic) != 0 ? SM_EFORMAT
                                                                          : SM_EPARSE;
    }
    if (memcmp(b, magic, sizeof magic) != 0) {
        sm_report_error(r, "shell binary: the bytes do not start with \"SMSHELL\" (not a "
                        "shell binary)");
        return SM_EFORMAT;
    }
    version = rd32(b + 8);
    if (version != SM_SHELLBIN_VERSION) {
        sm_report_error(r, "shell binary: version %u; this build reads version %d",
                        (unsigned)version, SM_SHELLBIN_VERSION);
        return SM_EFORMAT;
    }
    c.flags = rd32(b + 12);
    c.np = rd64(b + 16);
    c.ntet = rd64(b + 24);
    c.nsurf = rd64(b + 32);
    c.nv = rd64(b + 40);
    c.nt = rd64(b + 48);
    c.nlayers = (int32_t)rd32(b + 56);
    st = check_header(&c, rd32(b + 60), r);
    if (st != SM_OK)
        return st;
    if (layout_size(&c, &need) != 0) {
        sm_report_error(r, "shell binary: its counts (%llu points, %llu tets, %llu surface "
                        "triangles) overflow a size", (unsigned long long)c.np,
                        (unsigned long long)c.ntet, (unsigned long long)c.nt);
        return SM_EPARSE;
    }
    if (need != len) {
        sm_report_error(r, "shell binary: %zu bytes, but its counts (%llu points, %llu tets, "
                        "%llu surface triangles) give %zu%s", len, (unsigned long long)c.np,
                        (unsigned long long)c.ntet, (unsigned long long)c.nt, need,
                        need > len ? " (truncated)" : " (bytes after the end)");
        return SM_EPARSE;
    }
    want = rd32(b + len - TRAILER);
    got = sm_shellbin_crc32(0, b, len - TRAILER);
    if (want != got) {
        sm_report_error(r, "shell binary: checksum 0x%08x, the bytes give 0x%08x (corrupt)",
                        (unsigned)want, (unsigned)got);
        return SM_EPARSE;
    }
    /* every count now fits in size_t (layout_size) and is backed by bytes: the allocations
     * below are at most about len */
    st = sm_tetmesh_create((size_t)c.np, (size_t)c.ntet, &m);
    if (st == SM_OK && (c.flags & F_SURFACE))
        st = sm_mesh_create((size_t)c.nv, (size_t)c.nt, &s);
    if (st != SM_OK) {
        sm_report_error(r, "shell binary: out of memory for %llu points and %llu tets",
                        (unsigned long long)c.np, (unsigned long long)c.ntet);
        goto fail;
    }
    m->nsurf = (size_t)c.nsurf;
    m->nlayers = c.nlayers;
    q = in_f64s(b + SM_SHELLBIN_HEADER, m->p, 3 * m->np);
    if (s && (c.flags & F_SHARED))
        memcpy(s->v, m->p, s->nv * 3 * sizeof(double));
    else if (s)
        q = in_f64s(q, s->v, 3 * s->nv);
    q = in_u32s(q, m->tet, 4 * m->ntet);
    if (c.flags & F_LAYER) {
        q = in_u32s(q, (uint32_t *)m->layer, m->ntet);
    } else {
        sm_free(m->layer);
        m->layer = NULL;
    }
    if (c.flags & F_TRI) {
        q = in_u32s(q, (uint32_t *)m->tri, m->ntet);
    } else {
        sm_free(m->tri);
        m->tri = NULL;
    }
    if (s)
        in_u32s(q, s->t, 3 * s->nt);
    st = check_ranges(s, m, r);
    if (st != SM_OK)
        goto fail;
    *surface = s;
    *tets = m;
    return SM_OK;
fail:
    sm_mesh_destroy(s);
    sm_tetmesh_destroy(m);
    return st;
}
