/* shellmesh: tests of the Draco wrapper (proto/draco.h): encode/decode round trips, the
 * Debian draco_encoder bunny, the header pre-filter on hostile streams, truncated and random
 * input, and the forked sandbox's memory limit. */
#include <math.h>
#include <pthread.h>
#include <signal.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>
#include "check.h"
#include "../../core/alloc.h"
#include "../../proto/draco.h"
#include "../../proto/read.h"

static sm_mesh *load_bunny(void)
{
    char path[512];
    sm_mesh *m = NULL;
    sm_report r;
    sm_report_init(&r);
    snprintf(path, sizeof path, "%s/bunny.obj", sm_test_data_dir());
    REQUIRE(sm_read_mesh_file(path, NULL, &m, &r) == SM_OK);
    return m;
}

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

/* Largest distance from a vertex of a to the nearest vertex of b (brute force). */
static double max_nearest(const sm_mesh *a, const sm_mesh *b)
{
    double worst = 0;
    for (size_t i = 0; i < a->nv; i++) {
        double best = INFINITY;
        for (size_t j = 0; j < b->nv; j++) {
            double d = 0;
            for (int k = 0; k < 3; k++) {
                double e = a->v[3 * i + k] - b->v[3 * j + k];
                d += e * e;
            }
            if (d < best)
                best = d;
        }
        if (best > worst)
            worst = best;
    }
    return sqrt(worst);
}

/* Quantisation step of Draco's position quantiser: largest bbox side / (2^q - 1). */
static double quant_step(const sm_mesh *m, int q)
{
    double lo[3], hi[3], range = 0;
    sm_mesh_bbox(m, lo, hi);
    for (int k = 0; k < 3; k++)
        if (hi[k] - lo[k] > range)
            range = hi[k] - lo[k];
    return range / (double)((1 << q) - 1);
}

static int indices_valid(const sm_mesh *m)
{
    for (size_t i = 0; i < 3 * m->nt; i++)
        if (m->t[i] >= m->nv)
            return 0;
    return 1;
}

static void encode_decode_bunny(void)
{
    sm_mesh *m = load_bunny(), *a = NULL, *b = NULL;
    void *buf = NULL;
    size_t n = 0;
    sm_report r;
    double tol = 0.5 * sqrt(3.0) * quant_step(m, 14) * 1.01;
    sm_report_init(&r);
    REQUIRE(sm_draco_encode(m, 14, &buf, &n, &r) == SM_OK);
    CHECK(n > 1000 && n < 20000);
    CHECK_EQ(sm_draco_prefilter(buf, n, NULL, &r), SM_OK);
    REQUIRE(sm_draco_decode(buf, n, NULL, &a, &r) == SM_OK);
    REQUIRE(sm_draco_decode_safe(buf, n, NULL, NULL, &b, &r) == SM_OK);
    CHECK_EQ(a->nv, 1839);
    CHECK_EQ(a->nt, 3674);
    CHECK_EQ(b->nv, a->nv);
    CHECK_EQ(b->nt, a->nt);
    CHECK(memcmp(a->v, b->v, a->nv * 3 * sizeof(double)) == 0);
    CHECK(memcmp(a->t, b->t, a->nt * 3 * sizeof(uint32_t)) == 0);
    CHECK(indices_valid(a));
    CHECK(max_nearest(a, m) <= tol);
    CHECK(max_nearest(m, a) <= tol);
    CHECK_NEAR(sm_mesh_volume(a), 194.288, 0.2);
    sm_free(buf);
    /* qbits 0 = 20 bits: closer still. */
    REQUIRE(sm_draco_encode(m, 0, &buf, &n, &r) == SM_OK);
    sm_mesh_destroy(b);
    REQUIRE(sm_draco_decode_safe(buf, n, NULL, NULL, &b, &r) == SM_OK);
    CHECK(max_nearest(b, m) <= 0.5 * sqrt(3.0) * quant_step(m, 20) * 1.01 + 1e-6);
    sm_free(buf);
    sm_mesh_destroy(m);
    sm_mesh_destroy(a);
    sm_mesh_destroy(b);
}

static void debian_encoder_bunny(void)
{
    size_t n;
    unsigned char *buf = load_file("bunny.drc", &n);
    sm_mesh *m = load_bunny(), *a = NULL, *b = NULL;
    sm_report r;
    sm_report_init(&r);
    REQUIRE(sm_draco_decode_safe(buf, n, NULL, NULL, &a, &r) == SM_OK);
    CHECK_EQ(a->nv, 1839);
    CHECK_EQ(a->nt, 3674);
    CHECK(indices_valid(a));
    CHECK(max_nearest(a, m) <= 0.5 * sqrt(3.0) * quant_step(m, 14) * 1.01);
    CHECK_NEAR(sm_mesh_volume(a), 194.288, 0.2);
    /* Through the generic reader: sniffed, decoded in-process. */
    REQUIRE(sm_read_mesh_memory(buf, n, SM_MESH_UNKNOWN, NULL, &b, &r) == SM_OK);
    CHECK_EQ(b->nv, a->nv);
    CHECK(memcmp(a->v, b->v, a->nv * 3 * sizeof(double)) == 0);
    sm_mesh_destroy(b);
    /* Limits apply to the decoded mesh. */
    CHECK_EQ(sm_draco_decode_safe(buf, n, &(sm_read_limits){0, 1000, 0}, NULL, &b, &r),
             SM_ELIMIT);
    sm_report_init(&r);
    CHECK_EQ(sm_draco_decode_safe(buf, n, &(sm_read_limits){0, 0, 3000}, NULL, &b, &r),
             SM_ELIMIT);
    CHECK(strstr(r.error, "max_triangles") != NULL);
    CHECK(b == NULL);
    free(buf);
    sm_mesh_destroy(m);
    sm_mesh_destroy(a);
}

static void truncated_prefixes(void)
{
    size_t n;
    unsigned char *buf = load_file("bunny.drc", &n);
    size_t ok = 0;
    /* Every prefix of the first KiB (the headers), then every third length. */
    for (size_t k = 0; k < n; k += k < 1024 ? 1 : 3) {
        unsigned char *p = malloc(k ? k : 1);
        sm_mesh *m = NULL;
        sm_report r;
        sm_status st;
        REQUIRE(p);
        memcpy(p, buf, k);
        sm_report_init(&r);
        st = sm_draco_decode(p, k, NULL, &m, &r);
        CHECK(st == SM_OK || r.error[0] != '\0');
        ok += st == SM_OK;
        if (st == SM_OK)
            CHECK(m && m->nv <= 1839 && m->nt <= 3674);
        sm_mesh_destroy(m);
        if (k % 397 == 0) {   /* a sample through the sandbox as well */
            sm_report_init(&r);
            st = sm_draco_decode_safe(p, k, NULL, NULL, &m, &r);
            CHECK(st == SM_OK || r.error[0] != '\0');
            sm_mesh_destroy(m);
        }
        free(p);
    }
    CHECK(ok < n / 4);
    free(buf);
}

static void random_bytes(void)
{
    size_t n;
    unsigned char *bunny = load_file("bunny.drc", &n);
    unsigned seed = 4242;
    for (int it = 0; it < 120; it++) {
        unsigned char buf[600];
        size_t len = 11 + (size_t)(it * 37 % 580);
        sm_mesh *m = NULL;
        sm_report r;
        sm_status st;
        for (size_t i = 0; i < len; i++) {
            seed = seed * 1103515245u + 12345u;
            buf[i] = (unsigned char)(seed >> 16);
        }
        if (it % 3 == 0)
            memcpy(buf, "DRACO\002\002\001\001\000\000", 11);   /* valid header, junk */
        else if (it % 3 == 1)
            memcpy(buf, bunny, len);   /* a real prefix with mutations */
        if (it % 3 == 1)
            for (int j = 0; j < 4; j++) {
                seed = seed * 1103515245u + 12345u;
                buf[11 + (seed >> 8) % (len - 11)] ^= (unsigned char)(1u << ((seed >> 4) % 8));
            }
        sm_report_init(&r);
        st = sm_draco_decode_safe(buf, len, NULL, &(sm_draco_sandbox){256u << 20, 5}, &m, &r);
        CHECK(st == SM_OK || r.error[0] != '\0');
        if (st == SM_OK)
            CHECK(m != NULL);
        sm_mesh_destroy(m);
    }
    free(bunny);
}

/* 84-byte edgebreaker stream whose header claims faces, as Draco varints. */
static size_t hostile_stream(unsigned char *b, uint32_t faces)
{
    size_t n = 0;
    memcpy(b, "DRACO\002\002\001\001\000\000\002", 12);
    n = 12;
    b[n++] = 100;                           /* encoded vertices */
    for (uint32_t v = faces;; v >>= 7) {    /* faces */
        b[n++] = (unsigned char)((v & 0x7f) | (v > 0x7f ? 0x80 : 0));
        if (v <= 0x7f)
            break;
    }
    b[n++] = 0;                             /* attribute data */
    b[n++] = 0;                             /* symbols */
    b[n++] = 0;                             /* split symbols */
    memset(b + n, 0, 84 - n);
    return 84;
}

static void prefilter_refuses_hostile_headers(void)
{
    unsigned char b[128];
    sm_mesh *m = NULL;
    sm_report r;
    size_t n = hostile_stream(b, 0x55555554u);
    sm_report_init(&r);
    CHECK_EQ(sm_draco_prefilter(b, n, NULL, &r), SM_EPARSE);
    CHECK(strstr(r.error, "1431655764") && strstr(r.error, "implausible"));
    sm_report_init(&r);
    CHECK_EQ(sm_draco_decode_safe(b, n, NULL, NULL, &m, &r), SM_EPARSE);
    CHECK_EQ(sm_draco_decode(b, n, NULL, &m, &r), SM_EPARSE);
    CHECK(m == NULL);
    /* Plausible for the size but above a configured limit. */
    n = hostile_stream(b, 5000);
    sm_report_init(&r);
    CHECK_EQ(sm_draco_prefilter(b, n, &(sm_read_limits){0, 0, 1000}, &r), SM_ELIMIT);
    CHECK(strstr(r.error, "max_triangles") != NULL);
    /* Over the size an index array needs: sequential, raw 8-bit indices. */
    memcpy(b, "DRACO\002\002\001\000\000\000\x90\x4e\x10\001", 15);
    sm_report_init(&r);
    CHECK_EQ(sm_draco_prefilter(b, 40, NULL, &r), SM_EPARSE);
    CHECK(strstr(r.error, "10000 faces") != NULL);
    /* Version, type, method, magic, size. */
    hostile_stream(b, 10);
    b[6] = 1;
    sm_report_init(&r);
    CHECK_EQ(sm_draco_prefilter(b, 84, NULL, &r), SM_EPARSE);
    CHECK(strstr(r.error, "2.1") != NULL);
    hostile_stream(b, 10);
    b[7] = 0;
    sm_report_init(&r);
    CHECK_EQ(sm_draco_prefilter(b, 84, NULL, &r), SM_EPARSE);
    CHECK(strstr(r.error, "point cloud") != NULL);
    hostile_stream(b, 10);
    b[8] = 7;
    CHECK_EQ(sm_draco_prefilter(b, 84, NULL, &r), SM_EPARSE);
    b[0] = 'd';
    CHECK_EQ(sm_draco_prefilter(b, 84, NULL, &r), SM_EPARSE);
    CHECK_EQ(sm_draco_prefilter(b, 10, NULL, &r), SM_EPARSE);
    CHECK_EQ(sm_draco_prefilter(NULL, 0, NULL, &r), SM_EPARSE);
    hostile_stream(b, 10);
    CHECK_EQ(sm_draco_prefilter(b, 84, &(sm_read_limits){50, 0, 0}, &r), SM_ELIMIT);
}

static void prefilter_checks_metadata(void)
{
    unsigned char b[256];
    size_t n = 11;
    sm_report r;
    memcpy(b, "DRACO\002\002\001\001\000\200", 11);   /* flags: metadata present */
    b[n++] = 0;                          /* no attribute metadata */
    for (int d = 0; d < 40; d++) {       /* 40 nested sub-blocks */
        b[n++] = 0;                      /* entries */
        b[n++] = 1;                      /* one sub-block */
        b[n++] = 0;                      /* its empty name */
    }
    memset(b + n, 0, sizeof b - n);
    sm_report_init(&r);
    CHECK_EQ(sm_draco_prefilter(b, sizeof b, NULL, &r), SM_EPARSE);
    CHECK(strstr(r.error, "metadata") != NULL);
    /* An entry claiming 4 GB of value bytes. */
    n = 12;
    b[n++] = 1;                                      /* one entry */
    b[n++] = 1;                                      /* name length */
    b[n++] = 'k';
    memcpy(b + n, "\xff\xff\xff\xff\x0f", 5);        /* value size */
    sm_report_init(&r);
    CHECK_EQ(sm_draco_prefilter(b, sizeof b, NULL, &r), SM_EPARSE);
    /* A small, well-formed block followed by a valid edgebreaker header passes. */
    n = 12;
    b[n++] = 1;
    b[n++] = 1;
    b[n++] = 'k';
    b[n++] = 2;
    b[n++] = 'v';
    b[n++] = 'v';
    b[n++] = 0;   /* no sub-blocks */
    memcpy(b + n, "\002\144\012\000\012\000", 6);
    sm_report_init(&r);
    CHECK_EQ(sm_draco_prefilter(b, 84, NULL, &r), SM_OK);
}

/* A UV sphere with (2 * seg) * seg quads. */
static sm_mesh *make_sphere(int seg)
{
    sm_mesh *m = NULL;
    size_t nu = 2 * (size_t)seg, nvr = (size_t)seg - 1, t = 0;
    const double pi = 3.14159265358979323846;
    REQUIRE(sm_mesh_create(nu * nvr + 2, 2 * nu * (nvr - 1) + 2 * nu, &m) == SM_OK);
    for (size_t j = 0; j < nvr; j++)
        for (size_t i = 0; i < nu; i++) {
            double th = pi * (double)(j + 1) / seg, ph = 2 * pi * (double)i / (double)nu;
            double *p = m->v + 3 * (j * nu + i);
            p[0] = sin(th) * cos(ph);
            p[1] = sin(th) * sin(ph);
            p[2] = cos(th);
        }
    m->v[3 * (nu * nvr) + 2] = 1;
    m->v[3 * (nu * nvr + 1) + 2] = -1;
    for (size_t j = 0; j + 1 < nvr; j++)
        for (size_t i = 0; i < nu; i++) {
            uint32_t a = (uint32_t)(j * nu + i), b = (uint32_t)(j * nu + (i + 1) % nu);
            uint32_t c = (uint32_t)(a + nu), d = (uint32_t)(b + nu);
            uint32_t *q = m->t + 3 * t;
            q[0] = a, q[1] = c, q[2] = d, q[3] = a, q[4] = d, q[5] = b;
            t += 2;
        }
    for (size_t i = 0; i < nu; i++) {
        uint32_t *q = m->t + 3 * t;
        q[0] = (uint32_t)(nu * nvr), q[1] = (uint32_t)i, q[2] = (uint32_t)((i + 1) % nu);
        q[3] = (uint32_t)(nu * nvr + 1);
        q[4] = (uint32_t)((nvr - 1) * nu + (i + 1) % nu);
        q[5] = (uint32_t)((nvr - 1) * nu + i);
        t += 2;
    }
    REQUIRE(t == m->nt);
    return m;
}

static void sandbox_memory_limit(void)
{
    sm_mesh *m = make_sphere(300), *a = NULL;
    void *buf = NULL;
    size_t n = 0;
    sm_report r;
    sm_report_init(&r);
    REQUIRE(sm_draco_encode(m, 14, &buf, &n, &r) == SM_OK);
    CHECK_EQ(m->nt, 358800);
    /* Legitimate under the default sandbox. */
    REQUIRE(sm_draco_decode_safe(buf, n, NULL, NULL, &a, &r) == SM_OK);
    CHECK_EQ(a->nv, m->nv);
    CHECK_EQ(a->nt, m->nt);
    CHECK(indices_valid(a));
    CHECK_NEAR(sm_mesh_volume(a), sm_mesh_volume(m), 1e-3);
    sm_mesh_destroy(a);
    a = NULL;
    /* 4 MiB is far too little: the child dies or fails, the caller gets SM_ELIMIT. */
    sm_report_init(&r);
    CHECK_EQ(sm_draco_decode_safe(buf, n, NULL, &(sm_draco_sandbox){4u << 20, 10}, &a, &r),
             SM_ELIMIT);
    {
        int ok = strstr(r.error, "memory limit of 4 MiB") != NULL;
#ifdef __SANITIZE_ADDRESS__
        /* Under ASan the child may instead hang in ASan's own out-of-memory path (its
         * internal mmap fails at the limit); the parent's wall-clock kill still ends it. */
        ok = ok || strstr(r.error, "wall-clock limit") != NULL;
#endif
        if (!ok)
            fprintf(stderr, "  error: %s\n", r.error);
        CHECK(ok);
    }
    CHECK(a == NULL);
    sm_free(buf);
    sm_mesh_destroy(m);
}

/* cube_uv.drc: draco_encoder -qp 14 of a unit cube with a UV seam on every edge (24 points,
 * 8 positions). Indexing by position value keeps it closed. */
static void seams_share_positions(void)
{
    size_t n;
    unsigned char *buf = load_file("cube_uv.drc", &n);
    sm_mesh *m = NULL;
    sm_report r;
    sm_report_init(&r);
    REQUIRE(sm_draco_decode_safe(buf, n, NULL, NULL, &m, &r) == SM_OK);
    CHECK_EQ(m->nv, 8);
    CHECK_EQ(m->nt, 12);
    CHECK(indices_valid(m));
    CHECK_NEAR(sm_mesh_volume(m), 1.0, 1e-3);
    sm_mesh_destroy(m);
    free(buf);
}

/* hostile_alloc.drc: 217 bytes (cube_uv.drc with 6 bytes changed, found by fuzzing) that
 * pass the pre-filter but make Draco 1.5.5 allocate about 260 MB before failing. */
static void sandbox_stops_hostile_allocation(void)
{
    size_t n;
    unsigned char *buf = load_file("hostile_alloc.drc", &n);
    sm_mesh *m = NULL;
    sm_report r;
    CHECK_EQ(n, 217);
    sm_report_init(&r);
    CHECK_EQ(sm_draco_prefilter(buf, n, NULL, &r), SM_OK);
    CHECK_EQ(sm_draco_decode_safe(buf, n, NULL, &(sm_draco_sandbox){64u << 20, 10}, &m, &r),
             SM_ELIMIT);
    CHECK(strstr(r.error, "memory limit of 64 MiB") != NULL);
    CHECK(m == NULL);
    /* The caller carries on: a legitimate decode right after works. */
    free(buf);
    buf = load_file("bunny.drc", &n);
    sm_report_init(&r);
    REQUIRE(sm_draco_decode_safe(buf, n, NULL, NULL, &m, &r) == SM_OK);
    CHECK_EQ(m->nt, 3674);
    sm_mesh_destroy(m);
    free(buf);
}

/* Sandboxed decodes from several threads at once (zygote_forks_the_decoders): each child
 * closes the other decodes' pipes, so no caller waits on a sibling's child. */
typedef struct job {
    const unsigned char *buf;
    size_t n;
    int ok;
} job;

static void *decode_worker(void *arg)
{
    job *j = arg;
    for (int i = 0; i < 5; i++) {
        sm_mesh *m = NULL;
        sm_report r;
        sm_report_init(&r);
        if (sm_draco_decode_safe(j->buf, j->n, NULL, NULL, &m, &r) == SM_OK && m->nt == 3674)
            j->ok++;
        sm_mesh_destroy(m);
    }
    return NULL;
}

/* The zygote: started while this process is single-threaded, it forks the decoding
 * children (as shelld does: forking from a multi-threaded process can inherit another
 * thread's locks, and under ASan did hang now and then), so decodes from several threads at
 * once fork nothing here (counted by an atfork handler); hostile streams meet the same
 * limits; if the zygote is killed, decodes go on with children forked here. */
static atomic_int forks_here;
static void count_fork(void) { atomic_fetch_add(&forks_here, 1); }

static void zygote_forks_the_decoders(void)
{
    size_t n, nh;
    unsigned char *buf = load_file("bunny.drc", &n), *bad = load_file("hostile_alloc.drc", &nh);
    pthread_t th[4];
    job jobs[4];
    sm_mesh *m = NULL;
    sm_report r;
    int zpid;
    sm_report_init(&r);
    CHECK_EQ(sm_draco_zygote_pid(), -1);
    REQUIRE(sm_draco_zygote_start(&r) == SM_OK);
    zpid = sm_draco_zygote_pid();
    CHECK(zpid > 0);
    REQUIRE(sm_draco_zygote_start(&r) == SM_OK);   /* a second start keeps the first */
    CHECK_EQ(sm_draco_zygote_pid(), zpid);
    REQUIRE(pthread_atfork(count_fork, NULL, NULL) == 0);
    for (int i = 0; i < 4; i++) {
        jobs[i] = (job){buf, n, 0};
        REQUIRE(pthread_create(&th[i], NULL, decode_worker, &jobs[i]) == 0);
    }
    for (int i = 0; i < 4; i++) {
        pthread_join(th[i], NULL);
        CHECK_EQ(jobs[i].ok, 5);
    }
    sm_report_init(&r);
    CHECK_EQ(sm_draco_decode_safe(bad, nh, NULL, &(sm_draco_sandbox){64u << 20, 10}, &m, &r),
             SM_ELIMIT);
    CHECK(strstr(r.error, "memory limit of 64 MiB") != NULL);
    CHECK(m == NULL);
    CHECK_EQ(atomic_load(&forks_here), 0);
    /* the zygote dies: decodes fall back to children of this process */
    REQUIRE(kill(zpid, SIGKILL) == 0);
    usleep(100 * 1000);
    sm_report_init(&r);
    REQUIRE(sm_draco_decode_safe(buf, n, NULL, NULL, &m, &r) == SM_OK);
    CHECK_EQ(m->nt, 3674);
    sm_mesh_destroy(m);
    m = NULL;
    CHECK_EQ(atomic_load(&forks_here), 1);
    sm_draco_zygote_stop();
    CHECK_EQ(sm_draco_zygote_pid(), -1);
    CHECK(waitpid(zpid, NULL, WNOHANG) < 0);   /* reaped by stop */
    /* a new one, stopped with nothing running */
    REQUIRE(sm_draco_zygote_start(&r) == SM_OK);
    zpid = sm_draco_zygote_pid();
    sm_report_init(&r);
    REQUIRE(sm_draco_decode_safe(buf, n, NULL, NULL, &m, &r) == SM_OK);
    sm_mesh_destroy(m);
    CHECK_EQ(atomic_load(&forks_here), 2);   /* the zygote's own fork, none for the decode */
    sm_draco_zygote_stop();
    CHECK(kill(zpid, 0) < 0);
    free(buf);
    free(bad);
}

static void encode_refuses_bad_meshes(void)
{
    sm_mesh *m = load_bunny();
    void *buf = (void *)1;
    size_t n = 1;
    sm_report r;
    sm_report_init(&r);
    CHECK_EQ(sm_draco_encode(m, 31, &buf, &n, &r), SM_EINVAL);
    CHECK(buf == NULL && n == 0);
    CHECK_EQ(sm_draco_encode(m, -1, &buf, &n, &r), SM_EINVAL);
    m->t[5] = 5000;
    sm_report_init(&r);
    CHECK_EQ(sm_draco_encode(m, 14, &buf, &n, &r), SM_EINDEX);
    CHECK(strstr(r.error, "triangle 1") != NULL);
    m->t[5] = 0;
    m->v[4] = NAN;
    CHECK_EQ(sm_draco_encode(m, 14, &buf, &n, &r), SM_ENONFINITE);
    sm_mesh_destroy(m);
}

TEST_MAIN("draco", T(encode_decode_bunny), T(debian_encoder_bunny), T(truncated_prefixes),
          T(random_bytes), T(prefilter_refuses_hostile_headers), T(prefilter_checks_metadata),
          T(sandbox_memory_limit), T(seams_share_positions),
          T(sandbox_stops_hostile_allocation), T(zygote_forks_the_decoders),
          T(encode_refuses_bad_meshes))
