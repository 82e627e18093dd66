/* Tests of server/pview.c: the preview query (cut and size accepted and refused, messages
 * naming the parameter and its range) and the producer (the same PNG as
 * sm_preview_write_png, its size in the IHDR, render and sink failures, render slots). */
#include <string.h>
#include "check.h"
#include "core/alloc.h"
#include "proto/read.h"
#include "server/pview.h"

typedef struct mem {
    unsigned char *buf;
    size_t n, cap;
    size_t fail_after;   /* fail a write once this many bytes were taken (0: never) */
} mem;

static int mem_write(void *ud, const void *p, size_t n)
{
    mem *m = ud;
    if (m->fail_after && m->n + n > m->fail_after)
        return -1;
    if (m->n + n > m->cap) {
        size_t nc = (m->n + n) * 2;
        unsigned char *b = sm_realloc_array(m->buf, nc, 1);
        if (!b)
            return -1;
        m->buf = b;
        m->cap = nc;
    }
    memcpy(m->buf + m->n, p, n);
    m->n += n;
    return 0;
}

static unsigned be32(const unsigned char *p)
{
    return (unsigned)p[0] << 24 | (unsigned)p[1] << 16 | (unsigned)p[2] << 8 | p[3];
}

static sm_mesh *box(void)
{
    char path[512];
    sm_mesh *m = NULL;
    snprintf(path, sizeof path, "%s/box.obj", sm_test_data_dir());
    REQUIRE(sm_read_mesh_file(path, NULL, &m, NULL) == SM_OK);
    return m;
}

static void query_cut(void)
{
    static const char *const bad[] = {"", "q", "w:0.5", "z:", "z:2", "z:-0.1", "z:0.5x",
                                      "xy", "xyz:nan", "Z", "z:0x0.8", "z:0.5 ",
                                      "z:.5:"};
    sm_preview_opts o;
    sm_report r;
    sm_preview_opts_default(&o);
    CHECK_EQ(sm_pview_query(&o, "cut", "x:0.25", NULL), SM_OK);
    CHECK_EQ(o.axis, 0);
    CHECK_NEAR(o.offset, 0.25, 0);
    CHECK_EQ(sm_pview_query(&o, "cut", "z", NULL), SM_OK);
    CHECK_EQ(o.axis, 2);
    CHECK_NEAR(o.offset, 0.25, 0);   /* an axis alone keeps the offset */
    CHECK_EQ(sm_pview_query(&o, "cut", "y:5e-1", NULL), SM_OK);
    CHECK_EQ(o.axis, 1);
    CHECK_NEAR(o.offset, 0.5, 0);
    CHECK_EQ(sm_pview_query(&o, "cut", "xyz:1", NULL), SM_OK);
    CHECK_EQ(o.axis, SM_PREVIEW_XYZ);
    CHECK_NEAR(o.offset, 1.0, 0);
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        sm_report_init(&r);
        CHECK_EQ(sm_pview_query(&o, "cut", bad[i], &r), SM_EINVAL);
        CHECK(strstr(r.error, "parameter 'cut'") != NULL);
        CHECK(strstr(r.error, "x, y, z or xyz") != NULL);
        CHECK(strstr(r.error, "[0, 1]") != NULL);
        CHECK_EQ(o.axis, SM_PREVIEW_XYZ);   /* unchanged by a refusal */
        CHECK_NEAR(o.offset, 1.0, 0);
    }
    sm_report_init(&r);
    CHECK_EQ(sm_pview_query(&o, "cut", NULL, &r), SM_EINVAL);
    CHECK(strstr(r.error, "(got \"\")") != NULL);
}

static void query_size_and_unknown(void)
{
    static const char *const bad[] = {"", "63", "2049", "0", "-100", "+100", "100px", " 100",
                                      "99999", "123456", "1e3", "0x100"};
    sm_preview_opts o;
    sm_report r;
    sm_preview_opts_default(&o);
    CHECK_EQ(sm_pview_query(&o, "size", "64", NULL), SM_OK);
    CHECK_EQ(o.size, 64);
    CHECK_EQ(sm_pview_query(&o, "size", "2048", NULL), SM_OK);
    CHECK_EQ(o.size, 2048);
    CHECK_EQ(sm_pview_query(&o, "size", "0300", NULL), SM_OK);
    CHECK_EQ(o.size, 300);
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        sm_report_init(&r);
        CHECK_EQ(sm_pview_query(&o, "size", bad[i], &r), SM_EINVAL);
        CHECK(strstr(r.error, "parameter 'size' must be an integer in 64..2048") != NULL);
        CHECK_EQ(o.size, 300);
    }
    sm_report_init(&r);
    CHECK_EQ(sm_pview_query(&o, "format", "vtu", &r), SM_EINVAL);
    CHECK_STR(r.error, "unknown query parameter 'format' (preview.png takes cut and size)");
}

static void produce_png(void)
{
    sm_mesh *s = box();
    sm_pview v;
    mem got = {0}, want = {0};
    sm_sink gs = {mem_write, &got}, ws = {mem_write, &want};
    sem_t slots;
    int free_slots = -1;
    REQUIRE(sem_init(&slots, 0, 1) == 0);
    memset(&v, 0, sizeof v);
    sm_report_init(&v.rep);
    v.surface = s;
    v.slots = &slots;
    sm_preview_opts_default(&v.opts);
    REQUIRE(sm_pview_query(&v.opts, "cut", "xyz:0.4", NULL) == SM_OK);
    REQUIRE(sm_pview_query(&v.opts, "size", "300", NULL) == SM_OK);
    CHECK_EQ(sm_pview_produce(&v, &gs), SM_OK);
    CHECK_EQ(sm_preview_write_png(s, NULL, &v.opts, &ws, NULL), SM_OK);
    CHECK_EQ(got.n, want.n);
    CHECK(got.n == want.n && memcmp(got.buf, want.buf, got.n) == 0);
    CHECK_EQ(v.png_bytes, got.n);
    REQUIRE(got.n > 33);
    CHECK(memcmp(got.buf, "\x89PNG\r\n\x1a\n\0\0\0\rIHDR", 16) == 0);
    /* three panels side by side: the width is the long side */
    CHECK_EQ(be32(got.buf + 16), 300);
    CHECK(be32(got.buf + 20) < 300 && be32(got.buf + 20) > 0);
    CHECK_EQ(sem_getvalue(&slots, &free_slots), 0);
    CHECK_EQ(free_slots, 1);   /* the slot was given back */
    sem_destroy(&slots);
    sm_free(got.buf);
    sm_free(want.buf);
    sm_mesh_destroy(s);
}

static void produce_failures(void)
{
    sm_mesh *s = box();
    sm_pview v;
    mem m = {0};
    sm_sink sink = {mem_write, &m};
    memset(&v, 0, sizeof v);
    sm_report_init(&v.rep);
    sm_preview_opts_default(&v.opts);
    v.opts.size = 64;
    /* nothing to draw: the renderer's refusal, no bytes */
    CHECK_EQ(sm_pview_produce(&v, &sink), SM_EINVAL);
    CHECK(v.rep.error[0] != '\0');
    CHECK_EQ(m.n, 0);
    CHECK_EQ(v.png_bytes, 0);
    /* the client is gone: SM_EIO */
    sm_report_init(&v.rep);
    v.surface = s;
    m.fail_after = 1;
    CHECK_EQ(sm_pview_produce(&v, &sink), SM_EIO);
    CHECK_EQ(m.n, 0);
    sm_free(m.buf);
    sm_mesh_destroy(s);
}

TEST_MAIN("pview", T(query_cut), T(query_size_and_unknown), T(produce_png),
          T(produce_failures))
