/* shellmesh: tests of the tet and surface writers: byte layout of every format parsed back
 * field by field, sink failure, chunking, validation and files. With SM_WRITE_DIR set, the
 * "export" test also writes every format there for tests/integration/readback.sh. */
#include "check.h"
#include "core/alloc.h"
#include "core/mesh.h"
#include "proto/write.h"
#include "proto/write_impl.h"
#include <errno.h>
#include <stdint.h>
#include <sys/stat.h>

/* ---- meshes --------------------------------------------------------------------------- */

/* Cubes of side h at integer offsets; each split into the 6 Kuhn tets around its main
 * diagonal, oriented positively. Point coordinates get a non-representable offset so the
 * ASCII round trip is a real test. Tets of different layers are interleaved. */
static sm_tetmesh *make_grid(int nx, int ny, int nz, int nlayers)
{
    static const int perms[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2},
                                    {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
    size_t np = (size_t)(nx + 1) * (size_t)(ny + 1) * (size_t)(nz + 1);
    size_t ntet = 6 * (size_t)nx * (size_t)ny * (size_t)nz, t = 0;
    sm_tetmesh *m = NULL;
    REQUIRE(sm_tetmesh_create(np, ntet, &m) == SM_OK);
    m->nlayers = nlayers;
    for (int k = 0; k <= nz; k++)
        for (int j = 0; j <= ny; j++)
            for (int i = 0; i <= nx; i++) {
                double *p = m->p + 3 * ((size_t)i + (size_t)(nx + 1) * ((size_t)j + (size_t)(ny + 1) * (size_t)k));
                p[0] = 0.1 * i + 1.0 / 3.0;
                p[1] = 0.1 * j - 2.0 / 7.0;
                p[2] = 0.1 * k + 1e-3 / 3.0;
            }
    for (int k = 0; k < nz; k++)
        for (int j = 0; j < ny; j++)
            for (int i = 0; i < nx; i++)
                for (int q = 0; q < 6; q++) {
                    int b[3] = {i, j, k};
                    uint32_t v[4];
                    for (int s = 0; s < 4; s++) {
                        if (s > 0)
                            b[perms[q][s - 1]]++;
                        v[s] = (uint32_t)((size_t)b[0] + (size_t)(nx + 1) * ((size_t)b[1] + (size_t)(ny + 1) * (size_t)b[2]));
                    }
                    if (sm_det3(m->p + 3 * (size_t)v[0], m->p + 3 * (size_t)v[1],
                                m->p + 3 * (size_t)v[2], m->p + 3 * (size_t)v[3]) < 0) {
                        uint32_t x = v[2];
                        v[2] = v[3];
                        v[3] = x;
                    }
                    memcpy(m->tet + 4 * t, v, sizeof v);
                    m->layer[t] = (int32_t)((size_t)(i + j + k + q) % (size_t)nlayers);
                    m->tri[t] = (int32_t)(1000 + 7 * t);
                    t++;
                }
    return m;
}

/* Two cubes side by side, one per layer, their tets interleaved (tet 2k of cube 0, 2k + 1
 * of cube 1): 12 points, 12 tets. */
static sm_tetmesh *make_two_cubes(void)
{
    sm_tetmesh *m = make_grid(2, 1, 1, 2);
    uint32_t tet[48];
    int32_t tri[12];
    for (size_t i = 0; i < 12; i++) {
        size_t src = (i % 2) * 6 + i / 2;
        memcpy(tet + 4 * i, m->tet + 4 * src, 4 * sizeof *tet);
        tri[i] = m->tri[src];
    }
    memcpy(m->tet, tet, sizeof tet);
    memcpy(m->tri, tri, sizeof tri);
    for (size_t i = 0; i < m->ntet; i++)
        m->layer[i] = (int32_t)(i % 2);
    return m;
}

/* ---- sinks ---------------------------------------------------------------------------- */

typedef struct membuf {
    unsigned char *p;
    size_t n, cap;
    size_t calls, max_call;
    size_t fail_at;      /* 1-based call number that fails; 0 = never */
    size_t calls_after_fail;
} membuf;

static int mem_write(void *ud, const void *buf, size_t n)
{
    membuf *b = ud;
    b->calls++;
    if (b->fail_at && b->calls > b->fail_at)
        b->calls_after_fail++;
    if (b->fail_at && b->calls >= b->fail_at)
        return -1;
    if (n > b->max_call)
        b->max_call = n;
    if (b->n + n + 1 > b->cap) {
        size_t cap = 2 * (b->n + n + 1);
        unsigned char *q = realloc(b->p, cap);
        if (!q)
            return -1;
        b->p = q;
        b->cap = cap;
    }
    memcpy(b->p + b->n, buf, n);
    b->n += n;
    b->p[b->n] = 0;
    return 0;
}

static membuf write_mem(const sm_tetmesh *m, sm_tet_format f, sm_status *st)
{
    membuf b;
    sm_sink s = {mem_write, &b};
    memset(&b, 0, sizeof b);
    *st = sm_write_tets(m, f, &s);
    return b;
}

static membuf write_mem_ok(const sm_tetmesh *m, sm_tet_format f)
{
    sm_status st;
    membuf b = write_mem(m, f, &st);
    CHECK_EQ(st, SM_OK);
    REQUIRE(st == SM_OK && b.p);
    return b;
}

/* ---- a cursor over written bytes ------------------------------------------------------ */

typedef struct cur {
    const unsigned char *p;
    size_t n, pos;
    int bad;
} cur;

static void lit(cur *c, const char *s)
{
    size_t k = strlen(s);
    if (c->bad || c->pos + k > c->n || memcmp(c->p + c->pos, s, k) != 0) {
        if (!c->bad)
            fprintf(stderr, "  expected \"%s\" at byte %zu\n", s, c->pos);
        c->bad = 1;
        return;
    }
    c->pos += k;
}

static uint64_t uint_at(cur *c, int nbytes, int be)
{
    uint64_t v = 0;
    if (c->bad || c->pos + (size_t)nbytes > c->n) {
        c->bad = 1;
        return 0;
    }
    for (int k = 0; k < nbytes; k++) {
        uint64_t byte = c->p[c->pos + (size_t)k];
        v |= byte << (8 * (be ? nbytes - 1 - k : k));
    }
    c->pos += (size_t)nbytes;
    return v;
}

static double f64_at(cur *c, int be)
{
    uint64_t bits = uint_at(c, 8, be);
    double x;
    memcpy(&x, &bits, sizeof x);
    return x;
}

/* Next whitespace-separated token of an ASCII stream (static buffer). */
static const char *tok(cur *c)
{
    static char t[128];
    size_t k = 0;
    while (c->pos < c->n && strchr(" \t\r\n", c->p[c->pos]))
        c->pos++;
    while (c->pos < c->n && !strchr(" \t\r\n", c->p[c->pos]) && k + 1 < sizeof t)
        t[k++] = (char)c->p[c->pos++];
    t[k] = 0;
    if (k == 0)
        c->bad = 1;
    return t;
}

static long long tok_int(cur *c)
{
    const char *t = tok(c);
    char *end;
    long long v = strtoll(t, &end, 10);
    if (*end)
        c->bad = 1;
    return v;
}

static double tok_double(cur *c)
{
    const char *t = tok(c);
    char *end;
    double v = strtod(t, &end);
    if (*end)
        c->bad = 1;
    return v;
}

static void tok_is(cur *c, const char *s)
{
    const char *t = tok(c);
    if (strcmp(t, s) != 0) {
        fprintf(stderr, "  expected token \"%s\", got \"%s\"\n", s, t);
        c->bad = 1;
    }
}

/* Tets in MSH file order: stable by layer. */
static size_t *layer_order(const sm_tetmesh *m)
{
    size_t *ord = malloc((m->ntet + 1) * sizeof *ord), k = 0;
    REQUIRE(ord);
    for (int l = 0; l < m->nlayers; l++)
        for (size_t i = 0; i < m->ntet; i++)
            if (m->layer[i] == l)
                ord[k++] = i;
    REQUIRE(k == m->ntet);
    return ord;
}

static int same_double(double a, double b) { return memcmp(&a, &b, sizeof a) == 0; }

/* ---- names ---------------------------------------------------------------------------- */

static void test_format_names(void)
{
    CHECK_EQ(sm_tet_format_from_name("msh"), SM_TET_MSH);
    CHECK_EQ(sm_tet_format_from_name("msh-ascii"), SM_TET_MSH_ASCII);
    CHECK_EQ(sm_tet_format_from_name("vtu"), SM_TET_VTU);
    CHECK_EQ(sm_tet_format_from_name("vtk"), SM_TET_VTK);
    CHECK_EQ(sm_tet_format_from_name("mesh"), SM_TET_MEDIT);
    CHECK_EQ(sm_tet_format_from_name("node"), SM_TET_NODE);
    CHECK_EQ(sm_tet_format_from_name("ele"), SM_TET_ELE);
    CHECK_EQ(sm_tet_format_from_name("MSH"), SM_TET_UNKNOWN);
    CHECK_EQ(sm_tet_format_from_name("stl"), SM_TET_UNKNOWN);
    CHECK_EQ(sm_tet_format_from_name(NULL), SM_TET_UNKNOWN);
    CHECK_EQ(sm_tet_format_from_path("out/a.msh", 0), SM_TET_MSH);
    CHECK_EQ(sm_tet_format_from_path("out/a.MSH", 1), SM_TET_MSH_ASCII);
    CHECK_EQ(sm_tet_format_from_path("a.vtu", 0), SM_TET_VTU);
    CHECK_EQ(sm_tet_format_from_path("a.b.vtk", 0), SM_TET_VTK);
    CHECK_EQ(sm_tet_format_from_path("a.mesh", 0), SM_TET_MEDIT);
    CHECK_EQ(sm_tet_format_from_path("a.node", 0), SM_TET_NODE);
    CHECK_EQ(sm_tet_format_from_path("a.ele", 0), SM_TET_ELE);
    CHECK_EQ(sm_tet_format_from_path("dir.msh/a", 0), SM_TET_UNKNOWN);
    CHECK_EQ(sm_tet_format_from_path("a.msh-ascii", 0), SM_TET_UNKNOWN);
    CHECK_EQ(sm_tet_format_from_path("a", 0), SM_TET_UNKNOWN);
    CHECK_STR(sm_tet_format_mime(SM_TET_MSH), "application/octet-stream");
    CHECK_STR(sm_tet_format_mime(SM_TET_VTU), "application/xml");
    CHECK(strncmp(sm_tet_format_mime(SM_TET_MEDIT), "text/plain", 10) == 0);
    CHECK(strncmp(sm_tet_format_mime(SM_TET_MSH_ASCII), "text/plain", 10) == 0);
    CHECK_STR(sm_tet_format_mime(SM_TET_UNKNOWN), "application/octet-stream");
}

/* ---- MSH ------------------------------------------------------------------------------ */

static void test_msh_binary_layout(void)
{
    sm_tetmesh *m = make_two_cubes();
    membuf b = write_mem_ok(m, SM_TET_MSH);
    cur c = {b.p, b.n, 0, 0};
    size_t *ord = layer_order(m), k = 0;
    static const unsigned char one_le[4] = {1, 0, 0, 0};

    lit(&c, "$MeshFormat\n4.1 1 8\n");
    CHECK(c.pos + 4 <= b.n && memcmp(b.p + c.pos, one_le, 4) == 0);
    c.pos += 4;
    lit(&c, "\n$EndMeshFormat\n$PhysicalNames\n2\n3 1 \"layer_1\"\n3 2 \"layer_2\"\n"
            "$EndPhysicalNames\n$Entities\n");
    for (int d = 0; d < 3; d++)
        CHECK_EQ(uint_at(&c, 8, 0), 0);
    CHECK_EQ(uint_at(&c, 8, 0), 2);
    for (int l = 0; l < 2; l++) {
        CHECK_EQ(uint_at(&c, 4, 0), l + 1);
        /* layer 0 is the cube at x in [1/3, 1/3 + 0.1]; layer 1 the next one. */
        CHECK(same_double(f64_at(&c, 0), m->p[3 * (size_t)l]));
        CHECK(same_double(f64_at(&c, 0), m->p[1]));
        CHECK(same_double(f64_at(&c, 0), m->p[2]));
        CHECK(same_double(f64_at(&c, 0), m->p[3 * (size_t)(l + 1)]));
        CHECK(same_double(f64_at(&c, 0), m->p[3 * 11 + 1]));
        CHECK(same_double(f64_at(&c, 0), m->p[3 * 11 + 2]));
        CHECK_EQ(uint_at(&c, 8, 0), 1);       /* numPhysicalTags */
        CHECK_EQ(uint_at(&c, 4, 0), l + 1);   /* physical tag */
        CHECK_EQ(uint_at(&c, 8, 0), 0);       /* no bounding surfaces */
    }
    lit(&c, "\n$EndEntities\n$Nodes\n");
    CHECK_EQ(uint_at(&c, 8, 0), 1);
    CHECK_EQ(uint_at(&c, 8, 0), m->np);
    CHECK_EQ(uint_at(&c, 8, 0), 1);
    CHECK_EQ(uint_at(&c, 8, 0), m->np);
    CHECK_EQ(uint_at(&c, 4, 0), 3);
    CHECK_EQ(uint_at(&c, 4, 0), 1);
    CHECK_EQ(uint_at(&c, 4, 0), 0);
    CHECK_EQ(uint_at(&c, 8, 0), m->np);
    for (size_t i = 0; i < m->np; i++)
        CHECK_EQ(uint_at(&c, 8, 0), i + 1);
    /* first node: the raw IEEE bytes of the coordinates (little-endian host here) */
    CHECK(c.pos + 24 <= b.n && memcmp(b.p + c.pos, m->p, 24) == 0);
    for (size_t i = 0; i < 3 * m->np; i++)
        CHECK(same_double(f64_at(&c, 0), m->p[i]));
    lit(&c, "\n$EndNodes\n$Elements\n");
    CHECK_EQ(uint_at(&c, 8, 0), 2);
    CHECK_EQ(uint_at(&c, 8, 0), m->ntet);
    CHECK_EQ(uint_at(&c, 8, 0), 1);
    CHECK_EQ(uint_at(&c, 8, 0), m->ntet);
    for (int l = 0; l < 2; l++) {
        CHECK_EQ(uint_at(&c, 4, 0), 3);
        CHECK_EQ(uint_at(&c, 4, 0), l + 1);
        CHECK_EQ(uint_at(&c, 4, 0), 4);
        CHECK_EQ(uint_at(&c, 8, 0), 6);
        for (int e = 0; e < 6; e++, k++) {
            CHECK_EQ(uint_at(&c, 8, 0), k + 1);
            for (int q = 0; q < 4; q++)
                CHECK_EQ(uint_at(&c, 8, 0), m->tet[4 * ord[k] + (size_t)q] + 1);
            CHECK_EQ(m->layer[ord[k]], l);
        }
    }
    lit(&c, "\n$EndElements\n$ElementData\n1\n\"triangle\"\n1\n0\n3\n0\n1\n12\n");
    for (k = 0; k < m->ntet; k++) {
        CHECK_EQ(uint_at(&c, 4, 0), k + 1);
        CHECK_EQ(f64_at(&c, 0), m->tri[ord[k]]);
    }
    lit(&c, "\n$EndElementData\n");
    CHECK(!c.bad);
    CHECK_EQ(c.pos, b.n);
    free(ord);
    free(b.p);
    sm_tetmesh_destroy(m);
}

static void test_msh_ascii_layout(void)
{
    sm_tetmesh *m = make_grid(3, 2, 2, 3);
    membuf b = write_mem_ok(m, SM_TET_MSH_ASCII);
    cur c = {b.p, b.n, 0, 0};
    size_t *ord = layer_order(m), k = 0;
    size_t count[3] = {0, 0, 0};
    for (size_t i = 0; i < m->ntet; i++)
        count[m->layer[i]]++;

    lit(&c, "$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$PhysicalNames\n3\n3 1 \"layer_1\"\n"
            "3 2 \"layer_2\"\n3 3 \"layer_3\"\n$EndPhysicalNames\n$Entities\n0 0 0 3\n");
    for (int l = 0; l < 3; l++) {
        CHECK_EQ(tok_int(&c), l + 1);
        for (int q = 0; q < 6; q++)
            (void)tok_double(&c);
        CHECK_EQ(tok_int(&c), 1);
        CHECK_EQ(tok_int(&c), l + 1);
        CHECK_EQ(tok_int(&c), 0);
    }
    tok_is(&c, "$EndEntities");
    tok_is(&c, "$Nodes");
    CHECK_EQ(tok_int(&c), 1);
    CHECK_EQ(tok_int(&c), m->np);
    CHECK_EQ(tok_int(&c), 1);
    CHECK_EQ(tok_int(&c), m->np);
    CHECK_EQ(tok_int(&c), 3);
    CHECK_EQ(tok_int(&c), 1);
    CHECK_EQ(tok_int(&c), 0);
    CHECK_EQ(tok_int(&c), m->np);
    for (size_t i = 0; i < m->np; i++)
        CHECK_EQ(tok_int(&c), i + 1);
    for (size_t i = 0; i < 3 * m->np; i++) {
        double x = tok_double(&c);
        if (!same_double(x, m->p[i])) {   /* %.17g must round-trip exactly */
            CHECK(same_double(x, m->p[i]));
            break;
        }
    }
    tok_is(&c, "$EndNodes");
    tok_is(&c, "$Elements");
    CHECK_EQ(tok_int(&c), 3);
    CHECK_EQ(tok_int(&c), m->ntet);
    CHECK_EQ(tok_int(&c), 1);
    CHECK_EQ(tok_int(&c), m->ntet);
    for (int l = 0; l < 3; l++) {
        CHECK_EQ(tok_int(&c), 3);
        CHECK_EQ(tok_int(&c), l + 1);
        CHECK_EQ(tok_int(&c), 4);
        CHECK_EQ(tok_int(&c), count[l]);
        for (size_t e = 0; e < count[l]; e++, k++) {
            CHECK_EQ(tok_int(&c), k + 1);
            for (int q = 0; q < 4; q++)
                CHECK_EQ(tok_int(&c), m->tet[4 * ord[k] + (size_t)q] + 1);
        }
    }
    tok_is(&c, "$EndElements");
    tok_is(&c, "$ElementData");
    CHECK_EQ(tok_int(&c), 1);
    tok_is(&c, "\"triangle\"");
    CHECK_EQ(tok_int(&c), 1);
    CHECK_EQ(tok_int(&c), 0);
    CHECK_EQ(tok_int(&c), 3);
    CHECK_EQ(tok_int(&c), 0);
    CHECK_EQ(tok_int(&c), 1);
    CHECK_EQ(tok_int(&c), m->ntet);
    for (k = 0; k < m->ntet; k++) {
        CHECK_EQ(tok_int(&c), k + 1);
        CHECK_EQ(tok_int(&c), m->tri[ord[k]]);
    }
    tok_is(&c, "$EndElementData");
    CHECK(!c.bad);
    CHECK_EQ(b.p[b.n - 1], '\n');
    free(ord);
    free(b.p);
    sm_tetmesh_destroy(m);
}

/* ---- VTU ------------------------------------------------------------------------------ */

static int b64_value(int ch)
{
    const char *a = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    const char *s = ch ? strchr(a, ch) : NULL;
    return s ? (int)(s - a) : -1;
}

/* Decodes one base64 stream (no whitespace inside); returns bytes or NULL. */
static unsigned char *b64_decode(const char *s, size_t len, size_t *out_n)
{
    unsigned char *out = malloc(len / 4 * 3 + 3);
    size_t n = 0;
    REQUIRE(out);
    if (len % 4 != 0) {
        free(out);
        return NULL;
    }
    for (size_t i = 0; i < len; i += 4) {
        int v[4];
        for (int k = 0; k < 4; k++)
            v[k] = s[i + (size_t)k] == '=' ? 0 : b64_value(s[i + (size_t)k]);
        if (v[0] < 0 || v[1] < 0 || v[2] < 0 || v[3] < 0 ||
            (i + 4 < len && memchr(s + i, '=', 4))) {
            free(out);
            return NULL;
        }
        uint32_t w = (uint32_t)v[0] << 18 | (uint32_t)v[1] << 12 | (uint32_t)v[2] << 6 |
                     (uint32_t)v[3];
        out[n++] = (unsigned char)(w >> 16);
        if (s[i + 2] != '=')
            out[n++] = (unsigned char)(w >> 8);
        if (s[i + 3] != '=')
            out[n++] = (unsigned char)w;
    }
    *out_n = n;
    return out;
}

/* Finds <DataArray ... Name="name" ...> and decodes its payload; checks the UInt64 header
 * and returns the data after it. */
static unsigned char *vtu_array(const char *xml, const char *name, const char *type,
                                size_t *n)
{
    char key[64];
    const char *a, *open, *start, *end;
    unsigned char *raw, *data;
    size_t rn;
    uint64_t header = 0;
    snprintf(key, sizeof key, "Name=\"%s\"", name);
    a = strstr(xml, key);
    REQUIRE(a);
    open = a;
    while (open > xml && *open != '<')
        open--;
    {
        char want[64];
        snprintf(want, sizeof want, "type=\"%s\"", type);
        const char *tp = strstr(open, want);
        CHECK(tp && tp < strchr(a, '>'));
    }
    CHECK(strstr(open, "format=\"binary\"") < strchr(a, '>'));
    start = strchr(a, '>') + 1;
    while (*start == ' ' || *start == '\n')
        start++;
    end = start;
    while (*end && !strchr(" \n<", *end))
        end++;
    raw = b64_decode(start, (size_t)(end - start), &rn);
    REQUIRE(raw && rn >= 8);
    for (int k = 0; k < 8; k++)
        header |= (uint64_t)raw[k] << (8 * k);
    CHECK_EQ(header, rn - 8);
    *n = rn - 8;
    data = malloc(rn - 8 + 1);
    REQUIRE(data);
    memcpy(data, raw + 8, rn - 8);
    free(raw);
    return data;
}

static void test_vtu_layout(void)
{
    sm_tetmesh *m = make_grid(3, 2, 2, 3);
    membuf b = write_mem_ok(m, SM_TET_VTU);
    const char *xml = (const char *)b.p;
    unsigned char *d;
    size_t n;
    char piece[128];

    const char *head = "<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" "
                       "version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">";
    CHECK(strncmp(xml, head, strlen(head)) == 0);
    snprintf(piece, sizeof piece, "<Piece NumberOfPoints=\"%zu\" NumberOfCells=\"%zu\">",
             m->np, m->ntet);
    CHECK(strstr(xml, piece) != NULL);
    CHECK(strstr(xml, "NumberOfComponents=\"3\"") != NULL);

    d = vtu_array(xml, "Points", "Float64", &n);
    CHECK_EQ(n, 24 * m->np);
    CHECK(memcmp(d, m->p, n) == 0);   /* little-endian host */
    free(d);
    d = vtu_array(xml, "connectivity", "Int32", &n);
    CHECK_EQ(n, 16 * m->ntet);
    for (size_t i = 0; i < 4 * m->ntet && i * 4 < n; i++) {
        uint32_t v;
        memcpy(&v, d + 4 * i, 4);
        CHECK_EQ(v, m->tet[i]);
    }
    free(d);
    d = vtu_array(xml, "offsets", "Int32", &n);
    CHECK_EQ(n, 4 * m->ntet);
    for (size_t i = 0; i < m->ntet && i * 4 < n; i++) {
        int32_t v;
        memcpy(&v, d + 4 * i, 4);
        CHECK_EQ(v, 4 * (i + 1));
    }
    free(d);
    d = vtu_array(xml, "types", "UInt8", &n);
    CHECK_EQ(n, m->ntet);
    for (size_t i = 0; i < n; i++)
        CHECK_EQ(d[i], 10);
    free(d);
    d = vtu_array(xml, "layer", "Int32", &n);
    CHECK_EQ(n, 4 * m->ntet);
    CHECK(n == 4 * m->ntet && memcmp(d, m->layer, n) == 0);
    free(d);
    d = vtu_array(xml, "triangle", "Int32", &n);
    CHECK(n == 4 * m->ntet && memcmp(d, m->tri, n) == 0);
    free(d);
    CHECK(strstr(xml, "</VTKFile>\n") == xml + b.n - 11);
    free(b.p);
    sm_tetmesh_destroy(m);
}

/* ---- legacy VTK ----------------------------------------------------------------------- */

static void test_vtk_layout(void)
{
    sm_tetmesh *m = make_two_cubes();
    membuf b = write_mem_ok(m, SM_TET_VTK);
    cur c = {b.p, b.n, 0, 0};
    unsigned char first_be[8];
    uint64_t bits;
    char line[64];

    lit(&c, "# vtk DataFile Version 4.2\nshellmesh tetrahedral shell\nBINARY\n"
            "DATASET UNSTRUCTURED_GRID\nPOINTS 12 double\n");
    memcpy(&bits, &m->p[0], 8);
    for (int k = 0; k < 8; k++)
        first_be[k] = (unsigned char)(bits >> (56 - 8 * k));
    CHECK(c.pos + 8 <= b.n && memcmp(b.p + c.pos, first_be, 8) == 0);
    for (size_t i = 0; i < 3 * m->np; i++)
        CHECK(same_double(f64_at(&c, 1), m->p[i]));
    lit(&c, "\nCELLS 12 60\n");
    for (size_t i = 0; i < m->ntet; i++) {
        CHECK_EQ(uint_at(&c, 4, 1), 4);
        for (int q = 0; q < 4; q++)
            CHECK_EQ(uint_at(&c, 4, 1), m->tet[4 * i + (size_t)q]);
    }
    lit(&c, "\nCELL_TYPES 12\n");
    for (size_t i = 0; i < m->ntet; i++)
        CHECK_EQ(uint_at(&c, 4, 1), 10);
    snprintf(line, sizeof line, "\nCELL_DATA %zu\nSCALARS layer int 1\nLOOKUP_TABLE default\n",
             m->ntet);
    lit(&c, line);
    for (size_t i = 0; i < m->ntet; i++)
        CHECK_EQ(uint_at(&c, 4, 1), m->layer[i]);
    lit(&c, "\nSCALARS triangle int 1\nLOOKUP_TABLE default\n");
    for (size_t i = 0; i < m->ntet; i++)
        CHECK_EQ(uint_at(&c, 4, 1), m->tri[i]);
    lit(&c, "\n");
    CHECK(!c.bad);
    CHECK_EQ(c.pos, b.n);
    free(b.p);
    sm_tetmesh_destroy(m);
}

/* ---- MEDIT and TetGen ----------------------------------------------------------------- */

static void test_medit_layout(void)
{
    sm_tetmesh *m = make_two_cubes();
    membuf b = write_mem_ok(m, SM_TET_MEDIT);
    cur c = {b.p, b.n, 0, 0};
    lit(&c, "MeshVersionFormatted 2\n\nDimension 3\n\nVertices\n12\n");
    for (size_t i = 0; i < m->np; i++) {
        for (int k = 0; k < 3; k++)
            CHECK(same_double(tok_double(&c), m->p[3 * i + (size_t)k]));
        CHECK_EQ(tok_int(&c), 0);
    }
    tok_is(&c, "Tetrahedra");
    CHECK_EQ(tok_int(&c), m->ntet);
    for (size_t i = 0; i < m->ntet; i++) {
        for (int k = 0; k < 4; k++)
            CHECK_EQ(tok_int(&c), m->tet[4 * i + (size_t)k] + 1);
        CHECK_EQ(tok_int(&c), m->layer[i] + 1);
    }
    tok_is(&c, "End");
    CHECK(!c.bad);
    CHECK_EQ(b.p[b.n - 1], '\n');
    free(b.p);
    sm_tetmesh_destroy(m);
}

static void test_tetgen_layout(void)
{
    sm_tetmesh *m = make_two_cubes();
    membuf b = write_mem_ok(m, SM_TET_NODE);
    cur c = {b.p, b.n, 0, 0};
    lit(&c, "# shellmesh: 12 points, indices start at 1\n12 3 0 0\n");
    for (size_t i = 0; i < m->np; i++) {
        CHECK_EQ(tok_int(&c), i + 1);
        for (int k = 0; k < 3; k++)
            CHECK(same_double(tok_double(&c), m->p[3 * i + (size_t)k]));
    }
    CHECK(!c.bad);
    CHECK_EQ(c.pos, b.n - 1);
    free(b.p);

    b = write_mem_ok(m, SM_TET_ELE);
    c = (cur){b.p, b.n, 0, 0};
    lit(&c, "# shellmesh: 12 tetrahedra, indices start at 1, attribute = layer\n12 4 1\n");
    for (size_t i = 0; i < m->ntet; i++) {
        CHECK_EQ(tok_int(&c), i + 1);
        for (int k = 0; k < 4; k++)
            CHECK_EQ(tok_int(&c), m->tet[4 * i + (size_t)k] + 1);
        CHECK_EQ(tok_int(&c), m->layer[i]);
    }
    CHECK(!c.bad);
    CHECK_EQ(c.pos, b.n - 1);
    free(b.p);
    sm_tetmesh_destroy(m);
}

/* ---- sinks, chunks, validation -------------------------------------------------------- */

static const sm_tet_format all_formats[] = {SM_TET_MSH,   SM_TET_MSH_ASCII, SM_TET_VTU,
                                            SM_TET_VTK,   SM_TET_MEDIT,     SM_TET_NODE,
                                            SM_TET_ELE};
#define NFORMATS (sizeof all_formats / sizeof all_formats[0])

static void test_chunked_equals_oneshot(void)
{
    sm_tetmesh *m = make_grid(12, 12, 12, 3);   /* 10,368 tets: every format > 64 KiB */
    for (size_t f = 0; f < NFORMATS; f++) {
        membuf ref = write_mem_ok(m, all_formats[f]);
        size_t chunks[] = {1, 3, 7, 4096, ref.n + 1};
        CHECK(ref.max_call <= SM__OUT_CHUNK);
        CHECK_EQ(ref.calls, (ref.n + SM__OUT_CHUNK - 1) / SM__OUT_CHUNK);
        CHECK(ref.calls > 1);
        for (size_t k = 0; k < sizeof chunks / sizeof chunks[0]; k++) {
            membuf b;
            sm_sink s = {mem_write, &b};
            memset(&b, 0, sizeof b);
            CHECK_EQ(sm__write_tets_chunked(m, all_formats[f], &s, chunks[k], NULL), SM_OK);
            CHECK_EQ(b.n, ref.n);
            CHECK(b.n == ref.n && memcmp(b.p, ref.p, b.n) == 0);
            CHECK(b.max_call <= chunks[k]);
            if (chunks[k] > ref.n)
                CHECK_EQ(b.calls, 1);
            free(b.p);
        }
        free(ref.p);
    }
    sm_tetmesh_destroy(m);
}

static void test_failing_sink_stops(void)
{
    sm_tetmesh *m = make_grid(8, 8, 8, 3);
    for (size_t f = 0; f < NFORMATS; f++)
        for (size_t at = 1; at <= 2; at++) {
            membuf b;
            sm_sink s = {mem_write, &b};
            sm_report r;
            sm_report_init(&r);
            memset(&b, 0, sizeof b);
            b.fail_at = at;
            CHECK_EQ(sm__write_tets_chunked(m, all_formats[f], &s, 4096, &r), SM_EIO);
            CHECK_EQ(b.calls, at);           /* nothing after the failing call */
            CHECK_EQ(b.calls_after_fail, 0);
            CHECK(strstr(r.error, "sink failed") != NULL);
            free(b.p);
        }
    sm_tetmesh_destroy(m);
}

static void test_invalid_meshes(void)
{
    sm_tetmesh *m = make_two_cubes();
    membuf b;
    sm_sink s = {mem_write, &b};
    sm_sink nosink = {NULL, NULL};
    sm_report r;
    memset(&b, 0, sizeof b);
    CHECK_EQ(sm_write_tets(NULL, SM_TET_MSH, &s), SM_EINVAL);
    CHECK_EQ(sm_write_tets(m, SM_TET_MSH, NULL), SM_EINVAL);
    CHECK_EQ(sm_write_tets(m, SM_TET_MSH, &nosink), SM_EINVAL);
    CHECK_EQ(sm_write_tets(m, SM_TET_UNKNOWN, &s), SM_EFORMAT);
    CHECK_EQ(sm_write_tets(m, (sm_tet_format)99, &s), SM_EFORMAT);
    m->tet[4 * 5 + 2] = 12;
    sm_report_init(&r);
    CHECK_EQ(sm__write_tets_chunked(m, SM_TET_VTU, &s, 4096, &r), SM_EINVAL);
    CHECK(strstr(r.error, "tet 5 references point 12") != NULL);
    m->tet[4 * 5 + 2] = 1;
    m->layer[7] = 2;
    sm_report_init(&r);
    CHECK_EQ(sm__write_tets_chunked(m, SM_TET_MSH, &s, 4096, &r), SM_EINVAL);
    CHECK(strstr(r.error, "tet 7 has layer 2") != NULL);
    m->layer[7] = -1;
    CHECK_EQ(sm_write_tets(m, SM_TET_MEDIT, &s), SM_EINVAL);
    CHECK_EQ(b.calls, 0);   /* validation happens before any output */
    sm_tetmesh_destroy(m);
}

static void test_no_layer_array_and_empty(void)
{
    sm_tetmesh *m = make_two_cubes(), *e = NULL;
    membuf b;
    sm_free(m->layer);
    sm_free(m->tri);
    m->layer = NULL;
    m->tri = NULL;
    m->nlayers = 0;
    b = write_mem_ok(m, SM_TET_MSH_ASCII);
    CHECK(strstr((char *)b.p, "$PhysicalNames\n1\n3 1 \"layer_1\"\n") != NULL);
    CHECK(strstr((char *)b.p, "$ElementData") == NULL);
    free(b.p);
    b = write_mem_ok(m, SM_TET_VTU);
    CHECK(strstr((char *)b.p, "Name=\"layer\"") != NULL);
    CHECK(strstr((char *)b.p, "Name=\"triangle\"") == NULL);
    free(b.p);
    REQUIRE(sm_tetmesh_create(0, 0, &e) == SM_OK);
    for (size_t f = 0; f < NFORMATS; f++) {
        b = write_mem_ok(e, all_formats[f]);
        CHECK(b.n > 0);
        free(b.p);
    }
    b = write_mem_ok(e, SM_TET_MSH_ASCII);
    CHECK(strstr((char *)b.p, "$Nodes\n0 0 0 0\n$EndNodes\n$Elements\n0 0 0 0\n$EndElements\n")
          != NULL);
    free(b.p);
    sm_tetmesh_destroy(e);
    sm_tetmesh_destroy(m);
}

static void test_alloc_failure(void)
{
    sm_tetmesh *m = make_two_cubes();
    membuf b;
    sm_sink s = {mem_write, &b};
    memset(&b, 0, sizeof b);
    sm_alloc_fail_after(1);
    CHECK_EQ(sm_write_tets(m, SM_TET_VTK, &s), SM_ENOMEM);
    sm_alloc_fail_after(2);   /* buffer ok, MSH layer table fails */
    CHECK_EQ(sm_write_tets(m, SM_TET_MSH, &s), SM_ENOMEM);
    sm_alloc_fail_after(0);
    CHECK_EQ(b.calls, 0);
    sm_tetmesh_destroy(m);
}

/* ---- files ---------------------------------------------------------------------------- */

static unsigned char *slurp(const char *path, size_t *n)
{
    FILE *f = fopen(path, "rb");
    unsigned char *p;
    long len;
    if (!f)
        return NULL;
    fseek(f, 0, SEEK_END);
    len = ftell(f);
    fseek(f, 0, SEEK_SET);
    p = malloc((size_t)len + 1);
    REQUIRE(p);
    *n = fread(p, 1, (size_t)len, f);
    p[*n] = 0;
    fclose(f);
    return p;
}

static void make_tmpdir(char *dir, size_t n)
{
    snprintf(dir, n, "/tmp/sm_test_write_XXXXXX");
    REQUIRE(mkdtemp(dir) != NULL);
}

static void test_files(void)
{
    sm_tetmesh *m = make_grid(4, 3, 2, 2);
    char dir[64], path[128], ele[128];
    sm_report r;
    membuf ref;
    unsigned char *got;
    size_t n = 0;
    make_tmpdir(dir, sizeof dir);

    snprintf(path, sizeof path, "%s/a.msh", dir);
    sm_report_init(&r);
    CHECK_EQ(sm_write_tets_file(m, path, SM_TET_MSH, &r), SM_OK);
    ref = write_mem_ok(m, SM_TET_MSH);
    got = slurp(path, &n);
    CHECK(got && n == ref.n && memcmp(got, ref.p, n) == 0);
    free(got);
    free(ref.p);

    snprintf(path, sizeof path, "%s/b.node", dir);
    snprintf(ele, sizeof ele, "%s/b.ele", dir);
    CHECK_EQ(sm_write_tets_file(m, path, SM_TET_NODE, &r), SM_OK);
    ref = write_mem_ok(m, SM_TET_ELE);
    got = slurp(ele, &n);
    CHECK(got && n == ref.n && memcmp(got, ref.p, n) == 0);
    free(got);
    free(ref.p);
    ref = write_mem_ok(m, SM_TET_NODE);
    got = slurp(path, &n);
    CHECK(got && n == ref.n && memcmp(got, ref.p, n) == 0);
    free(got);
    free(ref.p);
    unlink(path);
    unlink(ele);

    /* an invalid mesh does not create (or truncate) the file */
    snprintf(path, sizeof path, "%s/bad.vtk", dir);
    m->tet[0] = 99999;
    CHECK_EQ(sm_write_tets_file(m, path, SM_TET_VTK, &r), SM_EINVAL);
    CHECK(access(path, F_OK) != 0);
    m->tet[0] = 0;

    snprintf(path, sizeof path, "%s/missing/a.vtu", dir);
    sm_report_init(&r);
    CHECK_EQ(sm_write_tets_file(m, path, SM_TET_VTU, &r), SM_EIO);
    CHECK(strstr(r.error, path) != NULL);
    CHECK(strstr(r.error, strerror(ENOENT)) != NULL);

    /* /dev/full: the write fails, the error names the path and ENOSPC */
    if (access("/dev/full", W_OK) == 0) {
        sm_report_init(&r);
        CHECK_EQ(sm_write_tets_file(m, "/dev/full", SM_TET_MSH_ASCII, &r), SM_EIO);
        CHECK(strstr(r.error, "/dev/full") != NULL);
        CHECK(strstr(r.error, strerror(ENOSPC)) != NULL);
    }
    snprintf(path, sizeof path, "%s/a.msh", dir);
    unlink(path);
    CHECK_EQ(rmdir(dir), 0);
    sm_tetmesh_destroy(m);
}

static sm_mesh *make_tetra_surface(void)
{
    static const double v[] = {0.1, 0.2, 0.3, 1.1, 0.2, 0.3, 0.1, 1.0 / 3.0, 0.3, 0.1, 0.2, 1.3};
    static const uint32_t t[] = {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3};
    sm_mesh *s = NULL;
    REQUIRE(sm_mesh_create(4, 4, &s) == SM_OK);
    memcpy(s->v, v, sizeof v);
    memcpy(s->t, t, sizeof t);
    return s;
}

static void test_surface_files(void)
{
    sm_mesh *s = make_tetra_surface();
    char dir[64], path[128];
    sm_report r;
    unsigned char *got;
    size_t n = 0;
    const char *hdr = "ply\nformat binary_little_endian 1.0\ncomment shellmesh inner surface\n"
                      "element vertex 4\nproperty double x\nproperty double y\n"
                      "property double z\nelement face 4\n"
                      "property list uchar int vertex_indices\nend_header\n";
    make_tmpdir(dir, sizeof dir);
    sm_report_init(&r);

    snprintf(path, sizeof path, "%s/s.obj", dir);
    CHECK_EQ(sm_write_surface_file(s, path, &r), SM_OK);
    got = slurp(path, &n);
    REQUIRE(got);
    CHECK(strstr((char *)got, "\nv 0.10000000000000001 0.20000000000000001 "
                              "0.29999999999999999\n") != NULL);
    CHECK(strstr((char *)got, "\nv 0.10000000000000001 0.33333333333333331 ") != NULL);
    CHECK(strstr((char *)got, "\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n") != NULL);
    free(got);
    unlink(path);

    snprintf(path, sizeof path, "%s/s.PLY", dir);
    CHECK_EQ(sm_write_surface_file(s, path, &r), SM_OK);
    got = slurp(path, &n);
    REQUIRE(got);
    CHECK_EQ(n, strlen(hdr) + 4 * 24 + 4 * 13);
    CHECK(memcmp(got, hdr, strlen(hdr)) == 0);
    {
        cur c = {got, n, strlen(hdr), 0};
        for (int i = 0; i < 12; i++)
            CHECK(same_double(f64_at(&c, 0), s->v[i]));
        for (int i = 0; i < 4; i++) {
            CHECK_EQ(uint_at(&c, 1, 0), 3);
            for (int k = 0; k < 3; k++)
                CHECK_EQ(uint_at(&c, 4, 0), s->t[3 * i + k]);
        }
        CHECK(!c.bad);
    }
    free(got);
    unlink(path);

    snprintf(path, sizeof path, "%s/s.stl", dir);
    CHECK_EQ(sm_write_surface_file(s, path, &r), SM_EFORMAT);
    CHECK(access(path, F_OK) != 0);
    snprintf(path, sizeof path, "%s/s.obj", dir);
    s->t[5] = 4;
    CHECK_EQ(sm_write_surface_file(s, path, &r), SM_EINDEX);
    CHECK(access(path, F_OK) != 0);
    CHECK_EQ(rmdir(dir), 0);
    sm_mesh_destroy(s);
}

/* ---- export for tests/integration/readback.sh ----------------------------------------- */

/* Reference text: "np ntet nlayers", np lines "x y z", ntet lines "a b c d layer tri". */
static void export_mesh(const char *dir, const char *name, const sm_tetmesh *m)
{
    static const struct {
        sm_tet_format f;
        const char *suffix;
    } outs[] = {{SM_TET_MSH, ".msh"},     {SM_TET_MSH_ASCII, "_ascii.msh"},
                {SM_TET_VTU, ".vtu"},     {SM_TET_VTK, ".vtk"},
                {SM_TET_MEDIT, ".mesh"},  {SM_TET_NODE, ".node"}};
    char path[512];
    FILE *f;
    for (size_t i = 0; i < sizeof outs / sizeof outs[0]; i++) {
        sm_report r;
        sm_report_init(&r);
        snprintf(path, sizeof path, "%s/%s%s", dir, name, outs[i].suffix);
        CHECK_EQ(sm_write_tets_file(m, path, outs[i].f, &r), SM_OK);
        if (r.error[0])
            fprintf(stderr, "  %s\n", r.error);
    }
    snprintf(path, sizeof path, "%s/%s.ref", dir, name);
    f = fopen(path, "w");
    REQUIRE(f);
    fprintf(f, "%zu %zu %d\n", m->np, m->ntet, m->nlayers);
    for (size_t i = 0; i < m->np; i++)
        fprintf(f, "%.17g %.17g %.17g\n", m->p[3 * i], m->p[3 * i + 1], m->p[3 * i + 2]);
    for (size_t i = 0; i < m->ntet; i++)
        fprintf(f, "%u %u %u %u %d %d\n", m->tet[4 * i], m->tet[4 * i + 1], m->tet[4 * i + 2],
                m->tet[4 * i + 3], m->layer[i], m->tri[i]);
    CHECK_EQ(fclose(f), 0);
}

static void test_export(void)
{
    const char *dir = getenv("SM_WRITE_DIR");
    sm_tetmesh *m;
    if (!dir)
        return;
    m = make_two_cubes();
    export_mesh(dir, "cubes", m);
    sm_tetmesh_destroy(m);
    m = make_grid(12, 10, 8, 4);
    export_mesh(dir, "grid", m);
    sm_tetmesh_destroy(m);
}

TEST_MAIN("write", T(test_format_names), T(test_msh_binary_layout), T(test_msh_ascii_layout),
          T(test_vtu_layout), T(test_vtk_layout), T(test_medit_layout), T(test_tetgen_layout),
          T(test_chunked_equals_oneshot), T(test_failing_sink_stops), T(test_invalid_meshes),
          T(test_no_layer_array_and_empty), T(test_alloc_failure), T(test_files),
          T(test_surface_files), T(test_export))
