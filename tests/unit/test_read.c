/* shellmesh: tests of the surface mesh readers (proto/read.h): every format, polygons,
 * OBJ relative indices and CRLF, hostile headers, limits, every truncated prefix and
 * random mutations of small valid files, allocation failures. */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include "check.h"
#include "../../core/alloc.h"
#include "../../proto/read.h"

/* Parses an exact-size heap copy of buf (so ASan sees any read past the end). */
static sm_status parse(const void *buf, size_t n, sm_mesh_format f, const sm_read_limits *lim,
                       sm_mesh **m, sm_report *r)
{
    void *copy = malloc(n ? n : 1);
    sm_status st;
    REQUIRE(copy);
    if (n)
        memcpy(copy, buf, n);
    sm_report_init(r);
    st = sm_read_mesh_memory(copy, n, f, lim, m, r);
    free(copy);
    return st;
}

static sm_status parse_str(const char *s, sm_mesh_format f, sm_mesh **m, sm_report *r)
{
    return parse(s, strlen(s), f, NULL, m, r);
}

static void check_tri(const sm_mesh *m, size_t i, uint32_t a, uint32_t b, uint32_t c)
{
    CHECK_EQ(m->t[3 * i], a);
    CHECK_EQ(m->t[3 * i + 1], b);
    CHECK_EQ(m->t[3 * i + 2], c);
}

/* Every prefix and 400 random single-byte mutations of a valid file: an error or a mesh,
 * never a crash or an out-of-bounds read. */
static void fuzz_prefixes(const void *buf, size_t n, sm_mesh_format f)
{
    unsigned char *mut = malloc(n);
    unsigned seed = 12345;
    size_t ok = 0;
    REQUIRE(mut);
    for (size_t k = 0; k <= n; k++) {
        sm_mesh *m = NULL;
        sm_report r;
        sm_status st = parse(buf, k, f, NULL, &m, &r);
        CHECK(st == SM_OK || r.error[0] != '\0');
        if (st == SM_OK) {
            REQUIRE(m);
            CHECK(m->v && m->t);
            ok++;
        } else
            CHECK(m == NULL);
        sm_mesh_destroy(m);
    }
    CHECK(ok >= 1);   /* at least the full file */
    for (int it = 0; it < 400; it++) {
        sm_mesh *m = NULL;
        sm_report r;
        memcpy(mut, buf, n);
        for (int j = 0; j < 1 + it % 4; j++) {
            seed = seed * 1103515245u + 12345u;
            mut[(seed >> 8) % n] = (unsigned char)(seed >> 20);
        }
        sm_status st = parse(mut, n, f, NULL, &m, &r);
        CHECK(st == SM_OK || r.error[0] != '\0');
        sm_mesh_destroy(m);
    }
    free(mut);
}

/* ---- OBJ ---- */

static const char *cube_obj =
    "# a unit cube with quad faces\n"
    "mtllib cube.mtl\n"
    "o cube\n"
    "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
    "v 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n"
    "vn 0 0 -1\nvt 0 0\n"
    "g side\ns off\nusemtl red\n"
    "f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n";

static void obj_cube_quads(void)
{
    sm_mesh *m = NULL;
    sm_report r;
    REQUIRE(parse_str(cube_obj, SM_MESH_OBJ, &m, &r) == SM_OK);
    CHECK_EQ(m->nv, 8);
    CHECK_EQ(m->nt, 12);
    CHECK_NEAR(m->v[3 * 6 + 0], 1.0, 0);
    CHECK_NEAR(m->v[3 * 6 + 1], 1.0, 0);
    CHECK_NEAR(m->v[3 * 6 + 2], 1.0, 0);
    check_tri(m, 0, 0, 3, 2);   /* fan of (1 4 3 2) */
    check_tri(m, 1, 0, 2, 1);
    check_tri(m, 11, 3, 4, 7);
    CHECK_NEAR(sm_mesh_volume(m), 1.0, 1e-12);
    sm_mesh_destroy(m);
}

static void obj_slashes_negative_crlf(void)
{
    const char *s = "v 0 0 0 1.0 0.5 0.25\r\n"     /* extra tokens: vertex colour */
                    "v 1 0 0\r\n"
                    "v 0 1 0   # trailing comment\r\n"
                    "vt 0 0\r\nvt 1 0\r\nvt 0 1\r\nvn 0 0 1\r\n"
                    "f 1/1/1 2/2/1 3/3/1\r\n"
                    "v 0 0 1\r\n"
                    "f -4//1 -1//1 -3//1\r\n"       /* relative: 1 4 2 */
                    "f -3/2 -2/3 -1/1 extra\r\n"    /* 'extra' is not an index */
                    "\r\n";
    sm_mesh *m = NULL;
    sm_report r;
    sm_status st = parse_str(s, SM_MESH_OBJ, &m, &r);
    CHECK_EQ(st, SM_EPARSE);   /* the bad token on line 10 */
    CHECK(strstr(r.error, "line 11") != NULL);
    sm_mesh_destroy(m);

    s = "v 0 0 0 1.0 0.5 0.25\r\n"
        "v 1 0 0\r\n"
        "v 0 1 0   # trailing comment\r\n"
        "vt 0 0\r\nvt 1 0\r\nvt 0 1\r\nvn 0 0 1\r\n"
        "f 1/1/1 2/2/1 3/3/1\r\n"
        "v 0 0 1\r\n"
        "f -4//1 -1//1 -3//1\r\n"
        "f\t-3/2 -2/3\t-1/1\r\n"
        "l 1 2\r\n";
    REQUIRE(parse_str(s, SM_MESH_OBJ, &m, &r) == SM_OK);
    CHECK_EQ(m->nv, 4);
    CHECK_EQ(m->nt, 3);
    check_tri(m, 0, 0, 1, 2);
    check_tri(m, 1, 0, 3, 1);
    check_tri(m, 2, 1, 2, 3);
    CHECK_NEAR(m->v[2 * 3 + 1], 1.0, 0);
    CHECK_NEAR(m->v[3 * 3 + 2], 1.0, 0);
    sm_mesh_destroy(m);
}

static void obj_unresolvable_indices(void)
{
    /* 0, a relative index before the first vertex and a too large index are passed on. */
    const char *s = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\nf -5 1 2\nf 1 2 99\n"
                    "f 1 2 99999999999999999999\n";
    sm_mesh *m = NULL;
    sm_report r;
    REQUIRE(parse_str(s, SM_MESH_OBJ, &m, &r) == SM_OK);
    CHECK_EQ(m->nt, 4);
    check_tri(m, 0, UINT32_MAX, 0, 1);
    check_tri(m, 1, UINT32_MAX, 0, 1);
    check_tri(m, 2, 0, 1, 98);
    check_tri(m, 3, 0, 1, UINT32_MAX);
    sm_mesh_destroy(m);
}

static void obj_errors_name_the_line(void)
{
    sm_mesh *m = NULL;
    sm_report r;
    CHECK_EQ(parse_str("v 0 0 0\nv 1 0\n", SM_MESH_OBJ, &m, &r), SM_EPARSE);
    CHECK(strstr(r.error, "line 2") != NULL);
    CHECK_EQ(parse_str("v 0 0 0\n\n\nv 1 zero 0\n", SM_MESH_OBJ, &m, &r), SM_EPARSE);
    CHECK(strstr(r.error, "line 4") != NULL);
    CHECK_EQ(parse_str("v 0 0 0\nv 1 0 0\nf 1 2\n", SM_MESH_OBJ, &m, &r), SM_EPARSE);
    CHECK(strstr(r.error, "line 3") != NULL);
    CHECK(m == NULL);
    /* Nothing but comments: an empty mesh, not an error. */
    REQUIRE(parse_str("# nothing\n", SM_MESH_OBJ, &m, &r) == SM_OK);
    CHECK_EQ(m->nv, 0);
    CHECK_EQ(m->nt, 0);
    sm_mesh_destroy(m);
}

static void obj_bunny_file(void)
{
    char path[512];
    sm_mesh *m = NULL;
    sm_report r;
    sm_report_init(&r);
    snprintf(path, sizeof path, "%s/bunny.obj", sm_test_data_dir());
    REQUIRE(sm_read_mesh_file(path, NULL, &m, &r) == SM_OK);
    CHECK_EQ(m->nv, 1839);
    CHECK_EQ(m->nt, 3674);
    CHECK_NEAR(m->v[0], 1.301895, 0);
    CHECK_NEAR(m->v[2], 2.550061, 0);
    CHECK_NEAR(sm_mesh_volume(m), 194.288, 0.001);
    sm_mesh_destroy(m);
}

static void obj_prefixes(void)
{
    fuzz_prefixes(cube_obj, strlen(cube_obj), SM_MESH_OBJ);
}

/* ---- OFF ---- */

static const char *cube_off =
    "OFF\n"
    "# cube\n"
    "8 6 12\n"
    "0 0 0\n1 0 0\n1 1 0\n0 1 0\n0 0 1\n1 0 1\n1 1 1\n0 1 1\n"
    "4 0 3 2 1\n4 4 5 6 7\n4 0 1 5 4\n4 1 2 6 5\n4 2 3 7 6\n4 3 0 4 7\n";

static void off_cube(void)
{
    sm_mesh *m = NULL;
    sm_report r;
    REQUIRE(parse_str(cube_off, SM_MESH_OFF, &m, &r) == SM_OK);
    CHECK_EQ(m->nv, 8);
    CHECK_EQ(m->nt, 12);
    check_tri(m, 0, 0, 3, 2);
    check_tri(m, 1, 0, 2, 1);
    CHECK_NEAR(sm_mesh_volume(m), 1.0, 1e-12);
    sm_mesh_destroy(m);
}

static void off_variants(void)
{
    /* Counts on the header line, colours per vertex and face, CRLF, a comment. */
    const char *s = "COFF 3 1 0\r\n0 0 0 255 0 0 255\r\n1 0 0 0 255 0 255\r\n"
                    "0 1 0 0 0 255 255 # blue\r\n3 0 1 2 0.5 0.5 0.5\r\n";
    sm_mesh *m = NULL;
    sm_report r;
    REQUIRE(parse_str(s, SM_MESH_UNKNOWN, &m, &r) == SM_OK);
    CHECK_EQ(m->nv, 3);
    CHECK_EQ(m->nt, 1);
    check_tri(m, 0, 0, 1, 2);
    CHECK_NEAR(m->v[7], 1.0, 0);
    sm_mesh_destroy(m);
    CHECK_EQ(parse_str("OFF BINARY\n3 1 0\n", SM_MESH_OFF, &m, &r), SM_EFORMAT);
    CHECK_EQ(parse_str("4OFF\n1 0 0\n0 0 0 0\n", SM_MESH_OFF, &m, &r), SM_EFORMAT);
    CHECK_EQ(parse_str("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n2 10 11\n", SM_MESH_OFF, &m, &r),
             SM_EPARSE);
    CHECK(strstr(r.error, "line 6") != NULL);
    CHECK_EQ(parse_str("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n4 0 1 2\n", SM_MESH_OFF, &m, &r),
             SM_EPARSE);
    CHECK(strstr(r.error, "line 6") != NULL);
}

static void off_hostile_counts(void)
{
    sm_mesh *m = NULL;
    sm_report r;
    sm_read_limits lim = {0, 100, 100};
    CHECK_EQ(parse_str("OFF\n1000000000000 1 0\n0 0 0\n", SM_MESH_OFF, &m, &r), SM_EPARSE);
    CHECK(strstr(r.error, "claims") != NULL);
    CHECK_EQ(parse_str("OFF\n99999999999999999999999 1 0\n", SM_MESH_OFF, &m, &r), SM_EPARSE);
    CHECK_EQ(parse_str("OFF\n-3 1 0\n", SM_MESH_OFF, &m, &r), SM_EPARSE);
    CHECK_EQ(parse(cube_off, strlen(cube_off), SM_MESH_OFF, &(sm_read_limits){0, 7, 0}, &m,
                   &r),
             SM_ELIMIT);
    CHECK_EQ(parse(cube_off, strlen(cube_off), SM_MESH_OFF, &(sm_read_limits){0, 0, 11}, &m,
                   &r),
             SM_ELIMIT);
    CHECK(strstr(r.error, "11 triangles") && strstr(r.error, "max_triangles"));
    /* Exactly at the vertex limit, over the triangle limit: the message names triangles. */
    CHECK_EQ(parse(cube_obj, strlen(cube_obj), SM_MESH_OBJ, &(sm_read_limits){0, 8, 5}, &m,
                   &r),
             SM_ELIMIT);
    CHECK(strstr(r.error, "5 triangles") != NULL);
    CHECK_EQ(parse(cube_off, strlen(cube_off), SM_MESH_OFF, &lim, &m, &r), SM_OK);
    sm_mesh_destroy(m);
}

static void off_prefixes(void)
{
    fuzz_prefixes(cube_off, strlen(cube_off), SM_MESH_OFF);
}

/* ---- PLY ---- */

static const char *cube_ply_ascii =
    "ply\n"
    "format ascii 1.0\n"
    "comment made by hand\n"
    "obj_info nothing\n"
    "element vertex 8\n"
    "property float x\nproperty float y\nproperty float z\n"
    "property uchar red\nproperty list uchar float extra\n"
    "element face 6\n"
    "property uchar flags\n"
    "property list uchar int vertex_indices\n"
    "element edge 1\nproperty int vertex1\nproperty int vertex2\n"
    "end_header\n"
    "0 0 0 1 0\n1 0 0 2 1 0.5\n1 1 0 3 0\n0 1 0 4 2 1 2\n0 0 1 5 0\n1 0 1 6 0\n"
    "1 1 1 7 0\n0 1 1 8 0\n"
    "0 4 0 3 2 1\n0 4 4 5 6 7\n0 4 0 1 5 4\n0 4 1 2 6 5\n0 4 2 3 7 6\n0 4 3 0 4 7\n"
    "0 1\n";

static void ply_ascii_cube(void)
{
    sm_mesh *m = NULL;
    sm_report r;
    REQUIRE(parse_str(cube_ply_ascii, SM_MESH_UNKNOWN, &m, &r) == SM_OK);
    CHECK_EQ(m->nv, 8);
    CHECK_EQ(m->nt, 12);
    check_tri(m, 0, 0, 3, 2);
    check_tri(m, 11, 3, 4, 7);
    CHECK_NEAR(m->v[3 * 3 + 1], 1.0, 0);
    CHECK_NEAR(sm_mesh_volume(m), 1.0, 1e-12);
    sm_mesh_destroy(m);
}

/* A byte writer for binary PLY / STL test files. */
typedef struct bytes {
    unsigned char d[4096];
    size_t n;
    int be;
} bytes;

static void put(bytes *b, const void *p, size_t k)
{
    const unsigned char *s = p;
    REQUIRE(b->n + k <= sizeof b->d);
    for (size_t i = 0; i < k; i++)
        b->d[b->n + i] = s[b->be ? k - 1 - i : i];   /* host is little-endian */
    b->n += k;
}
static void put_str(bytes *b, const char *s)
{
    size_t k = strlen(s);
    REQUIRE(b->n + k <= sizeof b->d);
    memcpy(b->d + b->n, s, k);
    b->n += k;
}
static void put_f32(bytes *b, float x) { put(b, &x, 4); }
static void put_f64(bytes *b, double x) { put(b, &x, 8); }
static void put_u8(bytes *b, uint8_t x) { put(b, &x, 1); }
static void put_i32(bytes *b, int32_t x) { put(b, &x, 4); }
static void put_u16(bytes *b, uint16_t x) { put(b, &x, 2); }
static void put_u32(bytes *b, uint32_t x) { put(b, &x, 4); }

static const double cube_v[8][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0},
                                    {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}};
static const int cube_q[6][4] = {{0, 3, 2, 1}, {4, 5, 6, 7}, {0, 1, 5, 4},
                                 {1, 2, 6, 5}, {2, 3, 7, 6}, {3, 0, 4, 7}};

/* Binary cube PLY. variant 0: float xyz, uchar/int lists; 1: double xyz, ushort/uint lists
 * plus skipped properties of every kind. */
static void make_ply_binary(bytes *b, int be, int variant)
{
    memset(b, 0, sizeof *b);
    put_str(b, "ply\r\n");
    put_str(b, be ? "format binary_big_endian 1.0\r\n" : "format binary_little_endian 1.0\r\n");
    put_str(b, "element vertex 8\r\n");
    if (variant == 0)
        put_str(b, "property float x\nproperty float y\nproperty float z\n");
    else
        put_str(b, "property short s\nproperty double x\nproperty list uchar float uv\n"
                   "property double y\nproperty double z\nproperty uint8 q\n");
    put_str(b, "element face 6\n");
    if (variant == 0)
        put_str(b, "property list uchar int vertex_indices\n");
    else
        put_str(b, "property float w\nproperty list ushort uint vertex_index\n"
                   "property list int double other\n");
    put_str(b, "end_header\r\n");
    b->be = be;
    for (int i = 0; i < 8; i++) {
        if (variant == 0) {
            for (int k = 0; k < 3; k++)
                put_f32(b, (float)cube_v[i][k]);
        } else {
            put_u16(b, 7);
            put_f64(b, cube_v[i][0]);
            put_u8(b, 2);
            put_f32(b, 0.25f);
            put_f32(b, 0.75f);
            put_f64(b, cube_v[i][1]);
            put_f64(b, cube_v[i][2]);
            put_u8(b, 9);
        }
    }
    for (int f = 0; f < 6; f++) {
        if (variant == 0) {
            put_u8(b, 4);
            for (int k = 0; k < 4; k++)
                put_i32(b, cube_q[f][k]);
        } else {
            put_f32(b, 1.5f);
            put_u16(b, 4);
            for (int k = 0; k < 4; k++)
                put_u32(b, (uint32_t)cube_q[f][k]);
            put_i32(b, 1);
            put_f64(b, 3.0);
        }
    }
    b->be = 0;
}

static void check_cube(const sm_mesh *m)
{
    CHECK_EQ(m->nv, 8);
    CHECK_EQ(m->nt, 12);
    for (int i = 0; i < 8; i++)
        for (int k = 0; k < 3; k++)
            CHECK_NEAR(m->v[3 * i + k], cube_v[i][k], 0);
    check_tri(m, 0, 0, 3, 2);
    check_tri(m, 1, 0, 2, 1);
    check_tri(m, 11, 3, 4, 7);
}

static void ply_binary_both_endians(void)
{
    for (int be = 0; be < 2; be++)
        for (int variant = 0; variant < 2; variant++) {
            bytes b;
            sm_mesh *m = NULL;
            sm_report r;
            make_ply_binary(&b, be, variant);
            REQUIRE(parse(b.d, b.n, SM_MESH_UNKNOWN, NULL, &m, &r) == SM_OK);
            check_cube(m);
            sm_mesh_destroy(m);
        }
}

static void ply_hostile_headers(void)
{
    const char *huge = "ply\nformat binary_little_endian 1.0\n"
                       "element vertex 1000000000000\n"
                       "property float x\nproperty float y\nproperty float z\n"
                       "element face 1\nproperty list uchar int vertex_indices\n"
                       "end_header\n0123456789012345678901234567890123456789";
    const char *huge_ascii = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                             "property float y\nproperty float z\n"
                             "element face 1000000000000\n"
                             "property list uchar int vertex_indices\n"
                             "end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
    const char *zero_props = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                             "property float y\nproperty float z\n"
                             "element nothing 1000000000000000\n"
                             "element face 1\n"
                             "property list uchar int vertex_indices\n"
                             "end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
    sm_mesh *m = NULL;
    sm_report r;
    CHECK(strlen(huge) < 250);
    CHECK_EQ(parse_str(huge, SM_MESH_PLY, &m, &r), SM_EPARSE);
    CHECK(strstr(r.error, "line 3") && strstr(r.error, "1000000000000"));
    CHECK_EQ(parse(huge, strlen(huge), SM_MESH_PLY, &(sm_read_limits){0, 1000000, 0}, &m, &r),
             SM_ELIMIT);
    CHECK_EQ(parse_str(huge_ascii, SM_MESH_PLY, &m, &r), SM_EPARSE);
    CHECK(strstr(r.error, "line 7") != NULL);
    /* An element without properties holds no data, whatever its count. */
    REQUIRE(parse_str(zero_props, SM_MESH_PLY, &m, &r) == SM_OK);
    CHECK_EQ(m->nt, 1);
    sm_mesh_destroy(m);
    /* A face list whose count runs past the end. */
    {
        bytes b;
        make_ply_binary(&b, 0, 0);
        b.d[b.n - 17] = 250;   /* the last face's count */
        CHECK_EQ(parse(b.d, b.n, SM_MESH_PLY, NULL, &m, &r), SM_EPARSE);
        CHECK(strstr(r.error, "byte") != NULL);
    }
    CHECK_EQ(parse_str("ply\nformat binary_middle_endian 1.0\nend_header\n", SM_MESH_PLY, &m,
                       &r),
             SM_EFORMAT);
    CHECK_EQ(parse_str("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
                       "end_header\n1\n", SM_MESH_PLY, &m, &r),
             SM_EPARSE);
    CHECK_EQ(parse_str("ply\nformat ascii 1.0\nelement vertex 1\n", SM_MESH_PLY, &m, &r),
             SM_EPARSE);
    CHECK_EQ(parse_str("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
                       "property float y\nproperty float z\nelement face 1\n"
                       "property list uchar int indices\nend_header\n0 0 0\n3 0 0 0\n",
                       SM_MESH_PLY, &m, &r),
             SM_EPARSE);
    CHECK(strstr(r.error, "line 7") && strstr(r.error, "vertex_indices"));
}

static void ply_prefixes(void)
{
    bytes b;
    fuzz_prefixes(cube_ply_ascii, strlen(cube_ply_ascii), SM_MESH_PLY);
    for (int be = 0; be < 2; be++)
        for (int variant = 0; variant < 2; variant++) {
            make_ply_binary(&b, be, variant);
            fuzz_prefixes(b.d, b.n, SM_MESH_PLY);
        }
}

/* ---- STL ---- */

static const double tet_v[4][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
static const int tet_t[4][3] = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};

static const char *tet_stl_ascii =
    "solid tet made by hand\n"
    "  facet normal 0 0 -1\n    outer loop\n"
    "      vertex 0 0 0\n      vertex 0 1 0\n      vertex 1 0 0\n"
    "    endloop\n  endfacet\n"
    "  facet normal 0 -1 0\n    outer loop\n"
    "      vertex 0 0 0\n      vertex 1 0 0\n      vertex 0 0 1\n"
    "    endloop\n  endfacet\n"
    "  facet normal -1 0 0\r\n    outer loop\r\n"
    "      vertex -0 0 0\r\n      vertex 0 0 1\r\n      vertex 0 1 0\r\n"
    "    endloop\r\n  endfacet\r\n"
    "  facet normal 0.577 0.577 0.577\n    outer loop\n"
    "      vertex 1.0e0 0 0\n      vertex 0 1 0\n      vertex 0 0 1\n"
    "    endloop\n  endfacet\n"
    "endsolid tet\n";

static void check_tet(const sm_mesh *m)
{
    CHECK_EQ(m->nv, 4);
    CHECK_EQ(m->nt, 4);
    for (size_t i = 0; i < m->nt && m->nv == 4; i++)
        for (int c = 0; c < 3; c++)
            for (int k = 0; k < 3; k++)
                CHECK_NEAR(m->v[3 * m->t[3 * i + c] + k], tet_v[tet_t[i][c]][k], 0);
    CHECK_NEAR(sm_mesh_volume(m), 1.0 / 6.0, 1e-12);
}

static void make_stl_binary(bytes *b, const char *header)
{
    char h[80];
    memset(b, 0, sizeof *b);
    memset(h, ' ', sizeof h);
    memcpy(h, header, strlen(header));
    memcpy(b->d, h, 80);
    b->n = 80;
    put_u32(b, 4);
    for (int i = 0; i < 4; i++) {
        for (int k = 0; k < 3; k++)
            put_f32(b, 0.0f);   /* normal, ignored */
        for (int c = 0; c < 3; c++)
            for (int k = 0; k < 3; k++)
                put_f32(b, (float)tet_v[tet_t[i][c]][k]);
        put_u16(b, 0);
    }
}

static void stl_ascii_merges(void)
{
    sm_mesh *m = NULL;
    sm_report r;
    REQUIRE(parse_str(tet_stl_ascii, SM_MESH_UNKNOWN, &m, &r) == SM_OK);
    check_tet(m);
    sm_mesh_destroy(m);
    CHECK_EQ(parse_str("solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n"
                       "vertex 1 0 0\nendloop\nendfacet\nendsolid\n", SM_MESH_STL, &m, &r),
             SM_EPARSE);
    CHECK(strstr(r.error, "line 6") != NULL);
    CHECK_EQ(parse_str("solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n"
                       "vertex 1 0 zero\n", SM_MESH_STL, &m, &r),
             SM_EPARSE);
    CHECK(strstr(r.error, "line 5") != NULL);
}

static void stl_binary_with_and_without_solid(void)
{
    const char *headers[] = {"binary STL", "solid but actually binary", ""};
    for (int i = 0; i < 3; i++) {
        bytes b;
        sm_mesh *m = NULL;
        sm_report r;
        make_stl_binary(&b, headers[i]);
        CHECK_EQ(b.n, 84 + 4 * 50);
        CHECK_EQ(sm_mesh_format_sniff(b.d, b.n), SM_MESH_STL);
        REQUIRE(parse(b.d, b.n, SM_MESH_UNKNOWN, NULL, &m, &r) == SM_OK);
        check_tet(m);
        sm_mesh_destroy(m);
        /* Trailing bytes: a warning; a count larger than the file: an error. */
        b.n += 3;
        REQUIRE(parse(b.d, b.n, SM_MESH_STL, NULL, &m, &r) == SM_OK);
        CHECK_EQ(r.nwarnings, 1);
        check_tet(m);
        sm_mesh_destroy(m);
        b.n -= 3;
        b.d[80] = 0xff;
        b.d[83] = 0x7f;
        CHECK_EQ(parse(b.d, b.n, SM_MESH_STL, NULL, &m, &r), SM_EPARSE);
        CHECK(strstr(r.error, "byte 80") && strstr(r.error, "2130706687"));
        CHECK(m == NULL);
    }
}

static void stl_limits(void)
{
    bytes b;
    sm_mesh *m = NULL;
    sm_report r;
    make_stl_binary(&b, "");
    CHECK_EQ(parse(b.d, b.n, SM_MESH_STL, &(sm_read_limits){0, 3, 0}, &m, &r), SM_ELIMIT);
    CHECK(strstr(r.error, "max_vertices") != NULL);
    CHECK_EQ(parse(b.d, b.n, SM_MESH_STL, &(sm_read_limits){0, 0, 3}, &m, &r), SM_ELIMIT);
    CHECK_EQ(parse(b.d, b.n, SM_MESH_STL, &(sm_read_limits){100, 0, 0}, &m, &r), SM_ELIMIT);
    CHECK(strstr(r.error, "max_bytes") != NULL);
    CHECK_EQ(parse_str(tet_stl_ascii, SM_MESH_STL, &m, &r), SM_OK);
    sm_mesh_destroy(m);
    CHECK_EQ(parse(tet_stl_ascii, strlen(tet_stl_ascii), SM_MESH_STL,
                   &(sm_read_limits){0, 0, 3}, &m, &r),
             SM_ELIMIT);
    CHECK(strstr(r.error, "line 27") != NULL);
}

static void stl_prefixes(void)
{
    bytes b;
    fuzz_prefixes(tet_stl_ascii, strlen(tet_stl_ascii), SM_MESH_STL);
    make_stl_binary(&b, "solid binary");
    fuzz_prefixes(b.d, b.n, SM_MESH_STL);
}

/* ---- front end ---- */

static void format_names_and_sniffing(void)
{
    bytes b;
    CHECK_EQ(sm_mesh_format_from_name("a/b/Bunny.OBJ"), SM_MESH_OBJ);
    CHECK_EQ(sm_mesh_format_from_name("x.off"), SM_MESH_OFF);
    CHECK_EQ(sm_mesh_format_from_name("x.Ply"), SM_MESH_PLY);
    CHECK_EQ(sm_mesh_format_from_name("x.stl"), SM_MESH_STL);
    CHECK_EQ(sm_mesh_format_from_name("x.drc"), SM_MESH_DRACO);
    CHECK_EQ(sm_mesh_format_from_name("x.obj.gz"), SM_MESH_UNKNOWN);
    CHECK_EQ(sm_mesh_format_from_name("dir.obj/file"), SM_MESH_UNKNOWN);
    CHECK_EQ(sm_mesh_format_from_name(NULL), SM_MESH_UNKNOWN);
    CHECK_EQ(sm_mesh_format_sniff(cube_obj, strlen(cube_obj)), SM_MESH_OBJ);
    CHECK_EQ(sm_mesh_format_sniff(cube_off, strlen(cube_off)), SM_MESH_OFF);
    CHECK_EQ(sm_mesh_format_sniff(cube_ply_ascii, strlen(cube_ply_ascii)), SM_MESH_PLY);
    CHECK_EQ(sm_mesh_format_sniff(tet_stl_ascii, strlen(tet_stl_ascii)), SM_MESH_STL);
    CHECK_EQ(sm_mesh_format_sniff("DRACO\002\002", 7), SM_MESH_DRACO);
    CHECK_EQ(sm_mesh_format_sniff("hello world", 11), SM_MESH_UNKNOWN);
    CHECK_EQ(sm_mesh_format_sniff("", 0), SM_MESH_UNKNOWN);
    make_ply_binary(&b, 1, 0);
    CHECK_EQ(sm_mesh_format_sniff(b.d, b.n), SM_MESH_PLY);
    {
        sm_mesh *m = NULL;
        sm_report r;
        CHECK_EQ(parse_str("hello world", SM_MESH_UNKNOWN, &m, &r), SM_EFORMAT);
        CHECK(r.error[0] != '\0');
    }
}

static void files_and_limits(void)
{
    char dir[] = "/tmp/sm_test_read_XXXXXX", path[256];
    sm_mesh *m = NULL;
    sm_report r;
    FILE *f;
    REQUIRE(mkdtemp(dir) != NULL);
    /* .ply name, OBJ content: the extension decides (and the parse fails). */
    snprintf(path, sizeof path, "%s/cube.ply", dir);
    REQUIRE((f = fopen(path, "wb")) != NULL);
    fputs(cube_obj, f);
    fclose(f);
    sm_report_init(&r);
    CHECK_EQ(sm_read_mesh_file(path, NULL, &m, &r), SM_EPARSE);
    /* No extension: sniffed. */
    snprintf(path, sizeof path, "%s/cube", dir);
    REQUIRE((f = fopen(path, "wb")) != NULL);
    fputs(cube_obj, f);
    fclose(f);
    sm_report_init(&r);
    REQUIRE(sm_read_mesh_file(path, NULL, &m, &r) == SM_OK);
    CHECK_EQ(m->nt, 12);
    sm_mesh_destroy(m);
    sm_report_init(&r);
    CHECK_EQ(sm_read_mesh_file(path, &(sm_read_limits){100, 0, 0}, &m, &r), SM_ELIMIT);
    CHECK(strstr(r.error, "max_bytes") != NULL);
    sm_report_init(&r);
    CHECK_EQ(sm_read_mesh_file(path, &(sm_read_limits){strlen(cube_obj), 0, 0}, &m, &r),
             SM_OK);
    sm_mesh_destroy(m);
    remove(path);
    snprintf(path, sizeof path, "%s/cube.ply", dir);
    remove(path);
    sm_report_init(&r);
    CHECK_EQ(sm_read_mesh_file(path, NULL, &m, &r), SM_EIO);
    CHECK(strstr(r.error, "No such file") != NULL);
    sm_report_init(&r);
    CHECK_EQ(sm_read_mesh_file(dir, NULL, &m, &r), SM_EIO);
    rmdir(dir);
    CHECK(m == NULL);
}

static void random_bytes_never_crash(void)
{
    unsigned seed = 777;
    unsigned char buf[512], c;
    static const char alphabet[] = " 0123456789.-\nvf/#e";
    static const sm_mesh_format fs[] = {SM_MESH_UNKNOWN, SM_MESH_OBJ, SM_MESH_OFF,
                                        SM_MESH_PLY, SM_MESH_STL};
    for (int it = 0; it < 3000; it++) {
        size_t n;
        sm_mesh *m = NULL;
        sm_report r;
        seed = seed * 1103515245u + 12345u;
        n = (seed >> 8) % sizeof buf;
        for (size_t i = 0; i < n; i++) {
            seed = seed * 1103515245u + 12345u;
            /* Mostly text-like bytes, so that parsers get past their first checks. */
            c = (unsigned char)(seed >> 20);
            buf[i] = (seed >> 16) % 4 ? (unsigned char)alphabet[c % 19] : c;
        }
        if (it % 5 == 3 && n > 10)
            memcpy(buf, "ply\nformat ascii 1.0\nelement vertex ", n < 36 ? n : 36);
        parse(buf, n, fs[it % 5], NULL, &m, &r);
        sm_mesh_destroy(m);
    }
}

static void allocation_failures(void)
{
    /* Fail every allocation in turn: a clean SM_ENOMEM (or success), no leak. */
    bytes b;
    const char *texts[] = {cube_obj, cube_off, cube_ply_ascii, tet_stl_ascii};
    make_stl_binary(&b, "");
    for (int t = 0; t < 5; t++) {
        const void *buf = t < 4 ? (const void *)texts[t] : (const void *)b.d;
        size_t n = t < 4 ? strlen(texts[t]) : b.n;
        for (unsigned long k = 1; k < 20; k++) {
            sm_mesh *m = NULL;
            sm_report r;
            sm_status st;
            sm_report_init(&r);
            sm_alloc_fail_after(k);
            st = sm_read_mesh_memory(buf, n, SM_MESH_UNKNOWN, NULL, &m, &r);
            sm_alloc_fail_after(0);
            CHECK(st == SM_OK || st == SM_ENOMEM);
            if (st == SM_ENOMEM)
                CHECK(m == NULL && r.error[0] != '\0');
            sm_mesh_destroy(m);
        }
    }
}

TEST_MAIN("read", T(obj_cube_quads), T(obj_slashes_negative_crlf), T(obj_unresolvable_indices),
          T(obj_errors_name_the_line), T(obj_bunny_file), T(obj_prefixes), T(off_cube),
          T(off_variants), T(off_hostile_counts), T(off_prefixes), T(ply_ascii_cube),
          T(ply_binary_both_endians), T(ply_hostile_headers), T(ply_prefixes),
          T(stl_ascii_merges), T(stl_binary_with_and_without_solid), T(stl_limits),
          T(stl_prefixes), T(format_names_and_sniffing), T(files_and_limits),
          T(random_bytes_never_crash), T(allocation_failures))
