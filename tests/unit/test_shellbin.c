/* shellmesh: tests of the shell binary (proto/shellbin.h): a real shell (tests/data/sphere.obj
 * through the pipeline) round trips bit for bit, and every tet format and the cut view
 * written from the decoded shell are the bytes written from the original; every truncated
 * prefix, a trailing byte, each corrupted header field, corrupt payload bytes and out-of-range
 * indices (behind a valid checksum) are refused with a message; allocation failures. */
#include "check.h"
#include "core/alloc.h"
#include "core/pipeline.h"
#include "proto/png.h"
#include "proto/read.h"
#include "proto/shellbin.h"
#include "proto/write.h"
#include <stdint.h>

typedef struct mem {
    unsigned char *buf;
    size_t n, cap;
    long fail_after;   /* > 0: the nth write fails */
    long writes;
} mem;

static int mem_write(void *ud, const void *p, size_t n)
{
    mem *m = ud;
    if (m->fail_after > 0 && ++m->writes >= m->fail_after)
        return -1;
    if (n > m->cap - m->n) {
        size_t cap = m->cap ? m->cap : 4096;
        while (n > cap - m->n)
            cap *= 2;
        m->buf = realloc(m->buf, cap);
        REQUIRE(m->buf != NULL);
        m->cap = cap;
    }
    memcpy(m->buf + m->n, p, n);
    m->n += n;
    return 0;
}

/* The pipeline's result for sphere.obj: 2 layers at a small resolution, one thread. */
static sm_result *sphere_shell(void)
{
    char path[512];
    sm_mesh *in = NULL;
    sm_result *res = NULL;
    sm_params p;
    sm_report r;
    sm_report_init(&r);
    snprintf(path, sizeof path, "%s/sphere.obj", sm_test_data_dir());
    REQUIRE(sm_read_mesh_file(path, NULL, &in, &r) == SM_OK);
    sm_params_default(&p);
    p.resolution = 24;
    p.layers = 2;
    p.diag_samples = 16;
    p.threads = 1;
    REQUIRE(sm_pipeline_run(in, &p, NULL, &res, &r) == SM_OK);
    sm_mesh_destroy(in);
    REQUIRE(res->tets && res->surface && res->tets->ntet > 0);
    return res;
}

static mem encode(const sm_mesh *s, const sm_tetmesh *t)
{
    mem m = {0};
    sm_sink sink = {mem_write, &m};
    sm_report r;
    sm_report_init(&r);
    REQUIRE(sm_shellbin_write(s, t, &sink, &r) == SM_OK);
    return m;
}

static void put32(unsigned char *p, uint32_t v)
{
    for (int k = 0; k < 4; k++)
        p[k] = (unsigned char)(v >> (8 * k));
}

static void put64(unsigned char *p, uint64_t v)
{
    put32(p, (uint32_t)v);
    put32(p + 4, (uint32_t)(v >> 32));
}

/* A valid checksum over corrupted bytes, to reach the checks behind it. */
static void reseal(unsigned char *b, size_t n)
{
    put32(b + n - 4, sm_shellbin_crc32(0, b, n - 4));
}

/* Decoding b must fail with want (0: any error) and a message, leaving both outputs NULL. */
static void refused(const unsigned char *b, size_t n, sm_status want, const char *needle)
{
    sm_mesh *s = (sm_mesh *)1;
    sm_tetmesh *t = (sm_tetmesh *)1;
    sm_report r;
    sm_status st;
    sm_report_init(&r);
    st = sm_shellbin_read(b, n, &s, &t, &r);
    if (want)
        CHECK_EQ(st, want);
    else
        CHECK(st == SM_EPARSE || st == SM_EFORMAT);
    CHECK(s == NULL && t == NULL);
    CHECK(r.error[0] != '\0');
    if (needle && !strstr(r.error, needle)) {
        fprintf(stderr, "  message \"%s\" lacks \"%s\"\n", r.error, needle);
        CHECK(0);
    }
}

static int same_tets(const sm_tetmesh *a, const sm_tetmesh *b)
{
    return a->np == b->np && a->ntet == b->ntet && a->nsurf == b->nsurf &&
           a->nlayers == b->nlayers && memcmp(a->p, b->p, 3 * a->np * sizeof(double)) == 0 &&
           memcmp(a->tet, b->tet, 4 * a->ntet * sizeof(uint32_t)) == 0 &&
           (!a->layer) == (!b->layer) && (!a->tri) == (!b->tri) &&
           (!a->layer || memcmp(a->layer, b->layer, a->ntet * sizeof(int32_t)) == 0) &&
           (!a->tri || memcmp(a->tri, b->tri, a->ntet * sizeof(int32_t)) == 0);
}

static int same_surface(const sm_mesh *a, const sm_mesh *b)
{
    return a->nv == b->nv && a->nt == b->nt &&
           memcmp(a->v, b->v, 3 * a->nv * sizeof(double)) == 0 &&
           memcmp(a->t, b->t, 3 * a->nt * sizeof(uint32_t)) == 0;
}

static void crc_check_value(void)
{
    /* the standard check value of CRC-32 (zlib's crc32) */
    CHECK_EQ(sm_shellbin_crc32(0, "123456789", 9), 0xCBF43926u);
    CHECK_EQ(sm_shellbin_crc32(sm_shellbin_crc32(0, "1234", 4), "56789", 5), 0xCBF43926u);
    CHECK_EQ(sm_shellbin_crc32(0, "", 0), 0);
}

/* The real shell: bit-exact, only the triangles of the surface stored, and every format
 * and the cut view the same bytes from the decoded shell. */
static void round_trip(void)
{
    static const sm_tet_format fmts[] = {SM_TET_MSH, SM_TET_MSH_ASCII, SM_TET_VTU, SM_TET_VTK,
                                         SM_TET_MEDIT, SM_TET_NODE, SM_TET_ELE};
    sm_result *res = sphere_shell();
    const sm_tetmesh *t0 = res->tets;
    const sm_mesh *s0 = res->surface;
    mem m = encode(s0, t0), again;
    sm_mesh *s = NULL;
    sm_tetmesh *t = NULL;
    sm_report r;
    size_t size = 0;
    sm_preview_opts o;
    REQUIRE(sm_shellbin_size(s0, t0, &size) == SM_OK);
    CHECK_EQ(m.n, size);
    /* the surface's vertices are the tets' first points: not stored twice */
    CHECK_EQ(s0->nv, t0->nsurf);
    CHECK_EQ(size, SM_SHELLBIN_HEADER + 24 * t0->np + 24 * t0->ntet + 12 * s0->nt + 4);
    CHECK(memcmp(m.buf, "SMSHELL\0\1\0\0\0", 12) == 0);
    sm_report_init(&r);
    CHECK_EQ(sm_shellbin_read(m.buf, m.n, &s, &t, &r), SM_OK);
    REQUIRE(s && t);
    CHECK(same_tets(t0, t));
    CHECK(same_surface(s0, s));
    again = encode(s, t);
    CHECK(again.n == m.n && memcmp(again.buf, m.buf, m.n) == 0);
    for (size_t k = 0; k < sizeof fmts / sizeof fmts[0]; k++) {
        mem a = {0}, b = {0};
        sm_sink sa = {mem_write, &a}, sb = {mem_write, &b};
        CHECK_EQ(sm_write_tets(t0, fmts[k], &sa), SM_OK);
        CHECK_EQ(sm_write_tets(t, fmts[k], &sb), SM_OK);
        CHECK(a.n > 0 && a.n == b.n && memcmp(a.buf, b.buf, a.n) == 0);
        free(a.buf);
        free(b.buf);
    }
    sm_preview_opts_default(&o);
    o.size = 200;
    o.axis = SM_PREVIEW_XYZ;
    for (int pass = 0; pass < 2; pass++) {
        mem a = {0}, b = {0};
        sm_sink sa = {mem_write, &a}, sb = {mem_write, &b};
        CHECK_EQ(sm_preview_write_png(s0, t0, &o, &sa, NULL), SM_OK);
        CHECK_EQ(sm_preview_write_png(s, t, &o, &sb, NULL), SM_OK);
        CHECK(a.n > 0 && a.n == b.n && memcmp(a.buf, b.buf, a.n) == 0);
        free(a.buf);
        free(b.buf);
        o.axis = 1;
        o.offset = 0.3;
    }
    printf("  %zu points, %zu tets, %zu surface triangles: %zu bytes\n", t0->np, t0->ntet,
           s0->nt, m.n);
    sm_mesh_destroy(s);
    sm_tetmesh_destroy(t);
    free(m.buf);
    free(again.buf);
    sm_result_destroy(res);
}

/* A surface that is not the tets' first points is stored whole; absent arrays stay absent. */
static void other_shapes(void)
{
    sm_result *res = sphere_shell();
    sm_mesh *s = NULL, *moved = NULL;
    sm_tetmesh *t = NULL;
    mem m;
    size_t with_shared;
    REQUIRE(sm_mesh_clone(res->surface, &moved) == SM_OK);
    moved->v[5] = nextafter(moved->v[5], 10.0);   /* one bit differs */
    REQUIRE(sm_shellbin_size(res->surface, res->tets, &with_shared) == SM_OK);
    m = encode(moved, res->tets);
    CHECK_EQ(m.n, with_shared + 24 * moved->nv);
    CHECK_EQ(sm_shellbin_read(m.buf, m.n, &s, &t, NULL), SM_OK);
    REQUIRE(s && t);
    CHECK(same_surface(moved, s));
    CHECK(same_tets(res->tets, t));
    sm_mesh_destroy(s);
    sm_tetmesh_destroy(t);
    free(m.buf);
    /* no surface, no layer, no tri */
    sm_free(res->tets->layer);
    sm_free(res->tets->tri);
    res->tets->layer = res->tets->tri = NULL;
    m = encode(NULL, res->tets);
    CHECK_EQ(m.n, SM_SHELLBIN_HEADER + 24 * res->tets->np + 16 * res->tets->ntet + 4);
    s = (sm_mesh *)1;
    CHECK_EQ(sm_shellbin_read(m.buf, m.n, &s, &t, NULL), SM_OK);
    REQUIRE(t != NULL);
    CHECK(s == NULL);
    CHECK(t->layer == NULL && t->tri == NULL);
    CHECK(same_tets(res->tets, t));
    sm_tetmesh_destroy(t);
    free(m.buf);
    /* an empty shell */
    {
        sm_tetmesh *e = NULL;
        sm_mesh *es = NULL;
        REQUIRE(sm_tetmesh_create(0, 0, &e) == SM_OK);
        REQUIRE(sm_mesh_create(0, 0, &es) == SM_OK);
        m = encode(es, e);
        CHECK_EQ(m.n, SM_SHELLBIN_HEADER + 4);
        CHECK_EQ(sm_shellbin_read(m.buf, m.n, &s, &t, NULL), SM_OK);
        CHECK(s && t && t->np == 0 && t->ntet == 0 && s->nv == 0 && s->nt == 0);
        sm_mesh_destroy(s);
        sm_tetmesh_destroy(t);
        sm_mesh_destroy(es);
        sm_tetmesh_destroy(e);
        free(m.buf);
    }
    sm_mesh_destroy(moved);
    sm_result_destroy(res);
}

static void truncated_prefixes(void)
{
    sm_result *res = sphere_shell();
    mem m = encode(res->surface, res->tets);
    unsigned char *longer;
    for (size_t n = 0; n < m.n; n++)
        refused(m.buf, n, 0, n < SM_SHELLBIN_HEADER + 4 ? "shorter than" : "(truncated)");
    refused(NULL, 0, SM_EPARSE, "0 bytes");
    longer = malloc(m.n + 1);
    REQUIRE(longer != NULL);
    memcpy(longer, m.buf, m.n);
    longer[m.n] = 0;
    refused(longer, m.n + 1, SM_EPARSE, "bytes after the end");
    printf("  %zu prefixes refused\n", m.n);
    free(longer);
    free(m.buf);
    sm_result_destroy(res);
}

static void corrupt_headers(void)
{
    sm_result *res = sphere_shell();
    mem m = encode(res->surface, res->tets);
    unsigned char *b = malloc(m.n);
    const sm_tetmesh *t0 = res->tets;
    size_t n = m.n;
    REQUIRE(b != NULL);
#define RESET() memcpy(b, m.buf, n)
    RESET();
    b[0] = 'X';
    refused(b, n, SM_EFORMAT, "not a shell binary");
    refused(b, 16, SM_EFORMAT, "shorter than");
    RESET();
    put32(b + 8, 2);
    refused(b, n, SM_EFORMAT, "version 2");
    RESET();
    put32(b + 12, 0x10 | 7);
    refused(b, n, SM_EPARSE, "unknown flags 0x17");
    RESET();
    put32(b + 12, 8 | 3);   /* shared vertices without a surface */
    refused(b, n, SM_EPARSE, "without a surface");
    RESET();
    put32(b + 12, 3);       /* no surface, yet surface counts */
    refused(b, n, SM_EPARSE, "without a surface");
    RESET();
    put32(b + 60, 1);
    refused(b, n, SM_EPARSE, "reserved");
    RESET();
    put32(b + 56, (uint32_t)-3);
    refused(b, n, SM_EPARSE, "-3 layers");
    RESET();
    put64(b + 32, t0->np + 1);
    refused(b, n, SM_EPARSE, "surface points of");
    RESET();
    put64(b + 40, t0->nsurf - 1);   /* shared, yet fewer vertices than surface points */
    refused(b, n, SM_EPARSE, "cannot be the first");
    /* counts whose sizes overflow, or that the bytes do not hold */
    RESET();
    put64(b + 16, UINT64_MAX / 8);
    refused(b, n, SM_EPARSE, "overflow");
    RESET();
    put64(b + 24, (uint64_t)1 << 60);
    refused(b, n, SM_EPARSE, "overflow");
    RESET();
    put64(b + 48, UINT64_MAX);
    refused(b, n, SM_EPARSE, "overflow");
    RESET();
    put64(b + 24, t0->ntet + 1);
    refused(b, n, SM_EPARSE, "(truncated)");
    RESET();
    put64(b + 24, t0->ntet - 1);
    refused(b, n, SM_EPARSE, "bytes after the end");
    /* one flipped bit anywhere in the arrays or the checksum */
    for (size_t at = SM_SHELLBIN_HEADER; at < n; at += 997) {
        RESET();
        b[at] ^= 0x10;
        refused(b, n, SM_EPARSE, "checksum");
    }
    RESET();
    b[n - 1] ^= 1;
    refused(b, n, SM_EPARSE, "checksum");
    /* behind a valid checksum: indices and layers out of range */
    {
        size_t tet0 = SM_SHELLBIN_HEADER + 24 * t0->np;   /* tet[] */
        size_t layer0 = tet0 + 16 * t0->ntet, tri0 = layer0 + 4 * t0->ntet;
        size_t surf0 = tri0 + 4 * t0->ntet;
        RESET();
        put32(b + tet0 + 4 * 7, (uint32_t)t0->np);
        reseal(b, n);
        refused(b, n, SM_EPARSE, "tet 1 references point");
        RESET();
        put32(b + tet0 + 16 * (t0->ntet - 1) + 12, UINT32_MAX);
        reseal(b, n);
        refused(b, n, SM_EPARSE, "references point 4294967295");
        RESET();
        put32(b + layer0 + 4 * 5, 2);   /* 2 layers: 0 and 1 */
        reseal(b, n);
        refused(b, n, SM_EPARSE, "tet 5 has layer 2 outside [0, 2)");
        RESET();
        put32(b + layer0, (uint32_t)-1);
        reseal(b, n);
        refused(b, n, SM_EPARSE, "tet 0 has layer -1");
        RESET();
        put32(b + surf0 + 12 * 3 + 8, (uint32_t)res->surface->nv);
        reseal(b, n);
        refused(b, n, SM_EPARSE, "surface triangle 3 references vertex");
        /* the source triangle is data the writers print, not an index: any value is kept */
        RESET();
        put32(b + tri0, (uint32_t)-7);
        reseal(b, n);
        {
            sm_mesh *s = NULL;
            sm_tetmesh *t = NULL;
            CHECK_EQ(sm_shellbin_read(b, n, &s, &t, NULL), SM_OK);
            CHECK(t && t->tri[0] == -7);
            sm_mesh_destroy(s);
            sm_tetmesh_destroy(t);
        }
    }
#undef RESET
    free(b);
    free(m.buf);
    sm_result_destroy(res);
}

/* Random bytes behind a valid checksum: decoded or refused, never a crash (the sanitizer
 * build checks every access). */
static void random_corruption(void)
{
    sm_result *res = sphere_shell();
    mem m = encode(res->surface, res->tets);
    unsigned char *b = malloc(m.n);
    unsigned long long x = 88172645463325252ull;
    int ok = 0, bad = 0;
    REQUIRE(b != NULL);
    for (int round = 0; round < 300; round++) {
        sm_mesh *s = NULL;
        sm_tetmesh *t = NULL;
        sm_report r;
        sm_status st;
        memcpy(b, m.buf, m.n);
        for (int k = 0; k < 1 + round % 8; k++) {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            b[(size_t)(x % (m.n - 4))] = (unsigned char)(x >> 32);
        }
        reseal(b, m.n);
        sm_report_init(&r);
        st = sm_shellbin_read(b, m.n, &s, &t, &r);
        if (st == SM_OK) {
            CHECK(s && t);
            ok++;
        } else {
            CHECK(st == SM_EPARSE || st == SM_EFORMAT);
            CHECK(s == NULL && t == NULL && r.error[0]);
            bad++;
        }
        sm_mesh_destroy(s);
        sm_tetmesh_destroy(t);
    }
    printf("  300 corruptions: %d decoded, %d refused\n", ok, bad);
    free(b);
    free(m.buf);
    sm_result_destroy(res);
}

/* The writer refuses what the reader would, and stops when the sink fails. */
static void writer_refusals(void)
{
    sm_result *res = sphere_shell();
    sm_tetmesh *t = res->tets;
    mem m = {0};
    sm_sink sink = {mem_write, &m};
    sm_report r;
    uint32_t keep = t->tet[9];
    sm_report_init(&r);
    t->tet[9] = (uint32_t)t->np;
    CHECK_EQ(sm_shellbin_write(res->surface, t, &sink, &r), SM_EINVAL);
    CHECK(strstr(r.error, "tet 2 references point") != NULL);
    t->tet[9] = keep;
    sm_report_init(&r);
    t->layer[3] = 5;
    CHECK_EQ(sm_shellbin_write(res->surface, t, &sink, &r), SM_EINVAL);
    CHECK(strstr(r.error, "tet 3 has layer 5") != NULL);
    t->layer[3] = 0;
    sm_report_init(&r);
    res->surface->t[4] = (uint32_t)res->surface->nv;
    CHECK_EQ(sm_shellbin_write(res->surface, t, &sink, &r), SM_EINVAL);
    CHECK(strstr(r.error, "surface triangle 1 references vertex") != NULL);
    res->surface->t[4] = 0;
    CHECK_EQ(m.n, 0);   /* nothing written for a refused mesh */
    sm_report_init(&r);
    CHECK_EQ(sm_shellbin_write(res->surface, NULL, &sink, &r), SM_EINVAL);
    /* the sink fails on its second call: the writer stops there */
    m.fail_after = 2;
    sm_report_init(&r);
    CHECK_EQ(sm_shellbin_write(res->surface, t, &sink, &r), SM_EIO);
    CHECK(strstr(r.error, "the sink failed") != NULL);
    CHECK_EQ(m.writes, 2);
    free(m.buf);
    sm_result_destroy(res);
}

/* Allocation n fails, for every n the writer and the reader make: a clean SM_ENOMEM. */
static void alloc_faults(void)
{
    sm_result *res = sphere_shell();
    mem m = encode(res->surface, res->tets);
    unsigned long total;
    sm_mesh *s = NULL;
    sm_tetmesh *t = NULL;
    sm_alloc_fail_after(0);
    REQUIRE(sm_shellbin_read(m.buf, m.n, &s, &t, NULL) == SM_OK);
    total = sm_alloc_count();
    sm_mesh_destroy(s);
    sm_tetmesh_destroy(t);
    CHECK(total >= 7);   /* 5 for the tets, 3 for the surface */
    for (unsigned long n = 1; n <= total + 1; n++) {
        sm_report r;
        sm_status st;
        sm_report_init(&r);
        sm_alloc_fail_after(n);
        st = sm_shellbin_read(m.buf, m.n, &s, &t, &r);
        sm_alloc_fail_after(0);
        if (n <= total) {
            CHECK_EQ(st, SM_ENOMEM);
            CHECK(s == NULL && t == NULL && r.error[0]);
        } else {
            CHECK_EQ(st, SM_OK);
        }
        sm_mesh_destroy(s);
        sm_tetmesh_destroy(t);
    }
    {
        mem w = {0};
        sm_sink sink = {mem_write, &w};
        sm_alloc_fail_after(1);
        CHECK_EQ(sm_shellbin_write(res->surface, res->tets, &sink, NULL), SM_ENOMEM);
        sm_alloc_fail_after(0);
        CHECK_EQ(w.n, 0);
        free(w.buf);
    }
    free(m.buf);
    sm_result_destroy(res);
}

TEST_MAIN("shellbin", T(crc_check_value), T(round_trip), T(other_shapes),
          T(truncated_prefixes), T(corrupt_headers), T(random_corruption),
          T(writer_refusals), T(alloc_faults))
