/* Unit tests for proto/upload.c and sm_mesh_decode_safe(): media types, the submission
 * checks, the tag, and the sandboxed parse of the plain formats (positions bit for bit as the
 * in-process reader gives them, every truncated prefix refused with a message or parsed,
 * the child's memory limit, the zygote). */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "../../core/alloc.h"
#include "../../proto/upload.h"
#include "check.h"

static unsigned char *load_file(const char *name, size_t *n)
{
    char path[512];
    FILE *f;
    long len;
    unsigned char *buf;
    snprintf(path, sizeof path, "%s/%s", sm_test_data_dir(), name);
    REQUIRE((f = fopen(path, "rb")) != NULL);
    fseek(f, 0, SEEK_END);
    len = ftell(f);
    fseek(f, 0, SEEK_SET);
    REQUIRE(len > 0);
    buf = malloc((size_t)len);
    REQUIRE(buf && fread(buf, 1, (size_t)len, f) == (size_t)len);
    fclose(f);
    *n = (size_t)len;
    return buf;
}

/* The upload as the daemon keeps it: tag + bytes (malloc'ed). */
static unsigned char *tagged(sm_mesh_format f, const void *buf, size_t n, size_t *len)
{
    unsigned char *up = malloc(n + SM_UPLOAD_TAG_LEN);
    REQUIRE(up != NULL);
    sm_upload_tag(up, f);
    memcpy(up + SM_UPLOAD_TAG_LEN, buf, n);
    *len = n + SM_UPLOAD_TAG_LEN;
    return up;
}

static void media_types(void)
{
    sm_mesh_format f = SM_MESH_UNKNOWN;
    CHECK(sm_upload_media_format("model/obj", &f) && f == SM_MESH_OBJ);
    CHECK(sm_upload_media_format("MODEL/STL", &f) && f == SM_MESH_STL);
    CHECK(sm_upload_media_format(" model/x-ply; charset=binary", &f) && f == SM_MESH_PLY);
    CHECK(sm_upload_media_format("model/ply", &f) && f == SM_MESH_PLY);
    CHECK(sm_upload_media_format("model/x-off", &f) && f == SM_MESH_OFF);
    CHECK(sm_upload_media_format("model/off", &f) && f == SM_MESH_OFF);
    CHECK(sm_upload_media_format("application/x-draco", &f) && f == SM_MESH_DRACO);
    CHECK(sm_upload_media_format("application/octet-stream", &f) && f == SM_MESH_UNKNOWN);
    CHECK(!sm_upload_media_format("model/objx", &f));
    CHECK(!sm_upload_media_format("model/ob", &f));
    CHECK(!sm_upload_media_format("text/plain", &f));
    CHECK(!sm_upload_media_format("", &f));
    CHECK(!sm_upload_media_format(NULL, &f));
    CHECK_STR(sm_upload_media_type(SM_MESH_OBJ), "model/obj");
    CHECK_STR(sm_upload_media_type(SM_MESH_PLY), "model/x-ply");
    CHECK_STR(sm_upload_media_type(SM_MESH_OFF), "model/x-off");
    CHECK_STR(sm_upload_media_type(SM_MESH_DRACO), "application/x-draco");
    CHECK_STR(sm_upload_media_type(SM_MESH_UNKNOWN), "application/octet-stream");
}

static void prefilter(void)
{
    static const char obj[] = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
    static const char ply[] = "ply\nformat ascii 1.0\nend_header\n";
    unsigned char stl[134];
    sm_read_limits lim = {0, 100, 400};
    sm_mesh_format f;
    sm_report r;
    sm_report_init(&r);
    f = SM_MESH_UNKNOWN;   /* sniffed */
    CHECK_EQ(sm_upload_prefilter(&f, obj, sizeof obj - 1, &lim, &r), SM_OK);
    CHECK_EQ(f, SM_MESH_OBJ);
    f = SM_MESH_UNKNOWN;
    CHECK_EQ(sm_upload_prefilter(&f, "12 34", 5, &lim, &r), SM_EFORMAT);
    CHECK(strstr(r.error, "not recognised") != NULL);
    sm_report_init(&r);
    f = SM_MESH_OBJ;   /* a PLY sent as OBJ */
    CHECK_EQ(sm_upload_prefilter(&f, ply, sizeof ply - 1, &lim, &r), SM_EFORMAT);
    CHECK_STR(r.error, "the body is a PLY file, not OBJ as its media type says");
    sm_report_init(&r);
    f = SM_MESH_PLY;   /* no ply line */
    CHECK_EQ(sm_upload_prefilter(&f, obj, sizeof obj - 1, &lim, &r), SM_EPARSE);
    CHECK(strstr(r.error, "PLY byte 0: no 'ply' line") != NULL);
    sm_report_init(&r);
    f = SM_MESH_OFF;   /* header-deep only: a malformed OFF passes, the sandbox parses */
    CHECK_EQ(sm_upload_prefilter(&f, "OFF\n1 2", 7, &lim, &r), SM_OK);
    memset(stl, 0, sizeof stl);
    stl[80] = 0xe8;   /* 1000 triangles claimed, more than 400 */
    stl[81] = 0x03;
    f = SM_MESH_STL;
    CHECK_EQ(sm_upload_prefilter(&f, stl, sizeof stl, &lim, &r), SM_ELIMIT);
    CHECK(strstr(r.error, "1000 triangles exceed the max_triangles limit of 400") != NULL);
    sm_report_init(&r);
    f = SM_MESH_STL;
    {
        size_t n;
        unsigned char *drc = load_file("bunny.drc", &n);
        CHECK_EQ(sm_upload_prefilter(&f, drc, n, &lim, &r), SM_EFORMAT);
        CHECK_STR(r.error, "the body is a Draco file, not STL as its media type says");
        f = SM_MESH_UNKNOWN;
        sm_report_init(&r);
        CHECK_EQ(sm_upload_prefilter(&f, drc, n, NULL, &r), SM_OK);
        CHECK_EQ(f, SM_MESH_DRACO);
        free(drc);
    }
}

/* Coordinates a float cannot hold come back bit for bit, as the in-process reader reads
 * them; OFF, PLY and the untagged (Draco) path alike. */
static void sandbox_keeps_doubles(void)
{
    static const char off[] =
        "OFF\n4 4 0\n0.1 0.2 0.30000000000000004\n1.0000000000000002 0 1e-300\n"
        "0 0.3333333333333333 0\n0 0 123456789.12345679\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";
    sm_mesh *m = NULL, *ref = NULL;
    sm_report r;
    size_t len, n;
    unsigned char *up = tagged(SM_MESH_OFF, off, sizeof off - 1, &len), *drc;
    sm_report_init(&r);
    CHECK_EQ(sm_upload_decode_safe(up, len, NULL, NULL, &m, &r), SM_OK);
    REQUIRE(m != NULL);
    REQUIRE(sm_read_mesh_memory(off, sizeof off - 1, SM_MESH_OFF, NULL, &ref, &r) == SM_OK);
    CHECK_EQ(m->nv, 4);
    CHECK_EQ(m->nt, 4);
    CHECK(memcmp(m->v, ref->v, 12 * sizeof(double)) == 0);
    CHECK(memcmp(m->t, ref->t, 12 * sizeof(uint32_t)) == 0);
    CHECK(m->v[2] == 0.30000000000000004 && m->v[5] == 1e-300 && m->v[11] == 123456789.12345679);
    sm_mesh_destroy(m);
    sm_mesh_destroy(ref);
    free(up);
    /* an untagged upload is Draco */
    drc = load_file("bunny.drc", &n);
    m = NULL;
    CHECK_EQ(sm_upload_decode_safe(drc, n, NULL, NULL, &m, &r), SM_OK);
    CHECK(m && m->nt == 3674);
    sm_mesh_destroy(m);
    free(drc);
}

/* Every prefix of a binary PLY and of an ASCII STL: parsed or refused with a message, never
 * a mesh and an error together. */
static void truncated_prefixes(void)
{
    unsigned char ply[400];
    static const char stl[] = "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n"
                              "vertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n";
    const char *head = "ply\nformat binary_little_endian 1.0\nelement vertex 3\n"
                       "property double x\nproperty double y\nproperty double z\n"
                       "element face 1\nproperty list uchar int vertex_indices\nend_header\n";
    size_t hn = strlen(head), pn;
    double v[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
    int32_t idx[3] = {0, 1, 2};
    int ok = 0, refused = 0;
    memcpy(ply, head, hn);
    memcpy(ply + hn, v, sizeof v);
    ply[hn + sizeof v] = 3;
    memcpy(ply + hn + sizeof v + 1, idx, sizeof idx);
    pn = hn + sizeof v + 1 + sizeof idx;
    for (int which = 0; which < 2; which++) {
        const unsigned char *src = which ? (const unsigned char *)stl : ply;
        size_t total = which ? sizeof stl - 1 : pn;
        for (size_t k = 1; k <= total; k++) {
            sm_mesh *m = NULL;
            sm_report r;
            sm_status st;
            sm_report_init(&r);
            st = sm_mesh_decode_safe(src, k, which ? SM_MESH_STL : SM_MESH_PLY, NULL, NULL, &m, &r);
            if (st == SM_OK) {
                CHECK(m != NULL);
                ok++;
            } else {
                CHECK(m == NULL && r.error[0] != '\0');
                refused++;
            }
            sm_mesh_destroy(m);
        }
    }
    CHECK(ok >= 2);          /* the whole files */
    CHECK(refused > 100);
}

/* A parse that needs more memory than the child may have: SM_ELIMIT naming the limit; the
 * caller is unharmed. */
static void sandbox_memory_limit(void)
{
    size_t nv = 1500000, n = 8 * nv + 8;
    char *obj = malloc(n + 1);
    sm_draco_sandbox sb = {(size_t)32 << 20, 5};
    sm_mesh *m = NULL;
    sm_report r;
    REQUIRE(obj != NULL);
    for (size_t i = 0; i < nv; i++)
        memcpy(obj + 8 * i, "v 0 0 0\n", 8);
    memcpy(obj + 8 * nv, "f 1 2 3\n", 8);
    sm_report_init(&r);
    CHECK_EQ(sm_mesh_decode_safe(obj, n, SM_MESH_OBJ, NULL, &sb, &m, &r), SM_ELIMIT);
    CHECK(m == NULL);
    CHECK(strstr(r.error, "memory limit of 32 MiB") != NULL);
    free(obj);
}

/* The reader's own limits apply in the child, with its message. */
static void reader_limits_in_the_child(void)
{
    static const char obj[] = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\n";
    sm_read_limits lim = {0, 3, 0};
    sm_mesh *m = NULL;
    sm_report r;
    sm_report_init(&r);
    CHECK_EQ(sm_mesh_decode_safe(obj, sizeof obj - 1, SM_MESH_OBJ, &lim, NULL, &m, &r),
             SM_ELIMIT);
    CHECK(strstr(r.error, "OBJ line 4") != NULL);
    lim.max_vertices = 0;
    lim.max_bytes = 10;
    sm_report_init(&r);
    CHECK_EQ(sm_mesh_decode_safe(obj, sizeof obj - 1, SM_MESH_OBJ, &lim, NULL, &m, &r),
             SM_ELIMIT);
    CHECK(strstr(r.error, "exceed the max_bytes limit of 10") != NULL);
    sm_report_init(&r);
    CHECK_EQ(sm_mesh_decode_safe("", 0, SM_MESH_OBJ, NULL, NULL, &m, &r), SM_EPARSE);
    CHECK(m == NULL);
}

/* Through the zygote, as in shelld. */
static void zygote_parses_plain_formats(void)
{
    size_t n;
    unsigned char *obj = load_file("box.obj", &n);
    sm_mesh *m = NULL;
    sm_report r;
    sm_report_init(&r);
    REQUIRE(sm_draco_zygote_start(&r) == SM_OK);
    CHECK(sm_draco_zygote_pid() > 0);
    CHECK_EQ(sm_mesh_decode_safe(obj, n, SM_MESH_OBJ, NULL, NULL, &m, &r), SM_OK);
    CHECK(m && m->nv == 386 && m->nt == 768);
    sm_mesh_destroy(m);
    sm_draco_zygote_stop();
    free(obj);
}

TEST_MAIN("upload", T(media_types), T(prefilter), T(sandbox_keeps_doubles),
          T(truncated_prefixes), T(sandbox_memory_limit), T(reader_limits_in_the_child),
          T(zygote_parses_plain_formats))
