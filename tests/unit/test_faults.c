/* Fault injection over the whole core and the readers: the Nth allocation fails, for every
 * N a run makes (core/alloc.h). Each run must end in SM_OK or a clean SM_ENOMEM with a
 * message and no partial result; under config=sanitize LeakSanitizer checks that nothing
 * leaks (every test is a forked process that exits normally). One thread, so that the
 * allocation sequence is deterministic. */
#include <stdio.h>
#include <omp.h>
#include <pthread.h>
#include <stdatomic.h>
#include <sys/wait.h>
#include <unistd.h>
#include <string.h>
#include "check.h"
#include "core/alloc.h"
#include "core/pipeline.h"
#include "proto/diag_json.h"
#include "proto/draco.h"
#include "proto/read.h"

/* An octahedron subdivided once (18 vertices, 32 triangles): closed, outward, tiny. */
static sm_mesh *octa(void)
{
    static const double V[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0},
                                   {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
    static const unsigned F[8][3] = {{0, 2, 4}, {2, 1, 4}, {1, 3, 4}, {3, 0, 4},
                                     {2, 0, 5}, {1, 2, 5}, {3, 1, 5}, {0, 3, 5}};
    sm_mesh *m = NULL;
    size_t nv = 6;
    unsigned mid[6][6];
    if (sm_mesh_create(18, 32, &m) != SM_OK)
        return NULL;
    memcpy(m->v, V, sizeof V);
    memset(mid, 0xff, sizeof mid);
    for (int f = 0; f < 8; f++) {
        unsigned e[3];
        for (int k = 0; k < 3; k++) {
            unsigned a = F[f][k], b = F[f][(k + 1) % 3];
            if (mid[a][b] == 0xffffffffu) {
                for (int c = 0; c < 3; c++)
                    m->v[3 * nv + c] = 0.5 * (V[a][c] + V[b][c]);
                mid[a][b] = mid[b][a] = (unsigned)nv++;
            }
            e[k] = mid[a][b];
        }
        unsigned t[4][3] = {{F[f][0], e[0], e[2]}, {e[0], F[f][1], e[1]},
                            {e[2], e[1], F[f][2]}, {e[0], e[1], e[2]}};
        memcpy(m->t + 12 * f, t, sizeof t);
    }
    return m;
}

typedef struct outcome {
    unsigned long total;
    int ok, nomem, other;
} outcome;

/* Runs the pipeline (and the diagnostics JSON) with allocation n failing, n = 1..total+1. */
static outcome pipeline_faults(const sm_params *p)
{
    outcome o = {0, 0, 0, 0};
    sm_mesh *m = octa();
    sm_result *res = NULL;
    sm_report r;
    REQUIRE(m != NULL);
    sm_report_init(&r);
    sm_alloc_fail_after(0);
    REQUIRE(sm_pipeline_run(m, p, NULL, &res, &r) == SM_OK);
    o.total = sm_alloc_count();
    sm_result_destroy(res);
    for (unsigned long n = 1; n <= o.total + 1; n++) {
        sm_status st;
        res = NULL;
        sm_report_init(&r);
        sm_alloc_fail_after(n);
        st = sm_pipeline_run(m, p, NULL, &res, &r);
        sm_alloc_fail_after(0);
        if (st == SM_OK && res) {
            o.ok++;
        } else if (st == SM_ENOMEM && res == NULL && r.error[0]) {
            o.nomem++;
        } else {
            if (o.other < 5)
                fprintf(stderr, "  allocation %lu: %s (%s), result %p\n", n,
                        sm_status_name(st), r.error, (void *)res);
            o.other++;
        }
        sm_result_destroy(res);
    }
    printf("  %lu allocations: %d runs out of memory, %d succeeded\n", o.total, o.nomem, o.ok);
    sm_mesh_destroy(m);
    return o;
}

static void small_params(sm_params *p)
{
    sm_params_default(p);
    p->resolution = 12;
    p->diag_samples = 16;
    p->threads = 1;
}

static void pipeline_sdf(void)
{
    sm_params p;
    outcome o;
    small_params(&p);
    p.method = SM_METHOD_SDF;
    p.layers = 2;
    o = pipeline_faults(&p);
    CHECK_EQ(o.other, 0);
    CHECK_EQ(o.ok, 1);
    CHECK_EQ(o.nomem, (int)o.total);
}

static void pipeline_aof_preprocess(void)
{
    sm_params p;
    outcome o;
    small_params(&p);
    p.method = SM_METHOD_AOF;
    p.preprocess = 1;
    p.split_area = 0.05;
    o = pipeline_faults(&p);
    CHECK_EQ(o.other, 0);
    CHECK_EQ(o.ok, 1);
    CHECK_EQ(o.nomem, (int)o.total);
}

static void pipeline_junctions_geometric(void)
{
    sm_params p;
    outcome o;
    small_params(&p);
    p.method = SM_METHOD_JUNCTIONS;
    p.layers = 3;
    p.spacing = SM_SPACING_GEOMETRIC;
    p.keep_traces = 1;
    o = pipeline_faults(&p);
    CHECK_EQ(o.other, 0);
    CHECK_EQ(o.ok, 1);
    CHECK_EQ(o.nomem, (int)o.total);
}

static void pipeline_force(void)
{
    sm_params p;
    outcome o;
    small_params(&p);
    p.method = SM_METHOD_FORCE;
    o = pipeline_faults(&p);
    CHECK_EQ(o.other, 0);
    CHECK_EQ(o.ok, 1);
    CHECK_EQ(o.nomem, (int)o.total);
}

/* threads = 1 caps every stage, also those without a thread count of their own (the
 * validator, the diagnostics): then the allocation count of a run never varies, and the
 * caller's OpenMP default is back afterwards. Each counted run is the first of a new
 * process (forked before this process used OpenMP), since a cold OpenMP pool is where two
 * threads split the dynamic loops differently from run to run. */
static atomic_int spin_stop;

static void *spinner(void *arg)
{
    (void)arg;
    while (!atomic_load(&spin_stop))
        ;
    return NULL;
}

static unsigned long count_in_child(const sm_mesh *m, const sm_params *p)
{
    int fd[2];
    unsigned long count = 0;
    pid_t pid;
    if (pipe(fd) != 0)
        return 0;
    pid = fork();
    if (pid == 0) {
        sm_result *res = NULL;
        sm_report r;
        pthread_t busy[2];
        int nbusy = 0;
        /* two busy threads compete for the cores, as other jobs would */
        while (nbusy < 2 && pthread_create(&busy[nbusy], NULL, spinner, NULL) == 0)
            nbusy++;
        sm_report_init(&r);
        sm_alloc_fail_after(0);
        if (sm_pipeline_run(m, p, NULL, &res, &r) == SM_OK)
            count = sm_alloc_count();
        atomic_store(&spin_stop, 1);
        while (nbusy > 0)
            pthread_join(busy[--nbusy], NULL);
        sm_result_destroy(res);
        if (write(fd[1], &count, sizeof count) != (ssize_t)sizeof count)
            _exit(1);
        _exit(0);
    }
    close(fd[1]);
    if (pid < 0 || read(fd[0], &count, sizeof count) != (ssize_t)sizeof count)
        count = 0;
    close(fd[0]);
    if (pid > 0)
        waitpid(pid, NULL, 0);
    return count;
}

static void pipeline_threads_cap(void)
{
    sm_params p;
    sm_mesh *m = octa();
    unsigned long first = 0;
    int differ = 0;
    REQUIRE(m);
    small_params(&p);
    p.method = SM_METHOD_AOF;
    p.preprocess = 1;
    p.split_area = 0.05;
    for (int i = 0; i < 16; i++) {
        unsigned long c = count_in_child(m, &p);
        REQUIRE(c > 0);
        if (i == 0)
            first = c;
        else if (c != first)
            differ++;
    }
    printf("  %d of 16 runs made a different number of allocations\n", differ);
    CHECK_EQ(differ, 0);
    omp_set_num_threads(2);
    {
        sm_result *res = NULL;
        sm_report r;
        sm_report_init(&r);
        REQUIRE(sm_pipeline_run(m, &p, NULL, &res, &r) == SM_OK);
        sm_result_destroy(res);
    }
    CHECK_EQ(omp_get_max_threads(), 2);
    sm_mesh_destroy(m);
}

/* The diagnostics JSON of a finished result, every allocation failing in turn. */
static void diagnostics_json(void)
{
    sm_params p;
    sm_mesh *m = octa();
    sm_result *res = NULL;
    sm_report r;
    unsigned long total;
    int nomem = 0, ok = 0;
    char *js = NULL;
    small_params(&p);
    sm_report_init(&r);
    REQUIRE(m && sm_pipeline_run(m, &p, NULL, &res, &r) == SM_OK);
    sm_alloc_fail_after(0);
    REQUIRE(sm_diag_to_json(res, &r, &p, SM_TET_MSH, 0, &js) == SM_OK);
    total = sm_alloc_count();
    sm_free(js);
    for (unsigned long n = 1; n <= total + 1; n++) {
        sm_status st;
        js = NULL;
        sm_alloc_fail_after(n);
        st = sm_diag_to_json(res, &r, &p, SM_TET_MSH, 0, &js);
        sm_alloc_fail_after(0);
        if (st == SM_OK && js)
            ok++;
        else if (st == SM_ENOMEM && !js)
            nomem++;
        sm_free(js);
    }
    printf("  %lu allocations: %d runs out of memory, %d succeeded\n", total, nomem, ok);
    CHECK_EQ(nomem, (int)total);
    CHECK_EQ(ok, 1);
    sm_result_destroy(res);
    sm_mesh_destroy(m);
}

/* Every reader on every allocation of its run (test_read.c covers the first 19). */
static void readers_every_allocation(void)
{
    static const char obj[] = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n"
                              "f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
    static const char off[] = "OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n"
                              "3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";
    static const char ply[] = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\n"
                              "property float y\nproperty float z\nelement face 4\n"
                              "property list uchar int vertex_indices\nend_header\n"
                              "0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";
    static const char stl[] = "solid t\nfacet normal 0 0 0\nouter loop\nvertex 0 0 0\n"
                              "vertex 0 1 0\nvertex 1 0 0\nendloop\nendfacet\n"
                              "facet normal 0 0 0\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n"
                              "vertex 0 0 1\nendloop\nendfacet\nendsolid t\n";
    const char *texts[] = {obj, off, ply, stl};
    for (int t = 0; t < 4; t++) {
        sm_mesh *m = NULL;
        sm_report r;
        unsigned long total;
        int ok = 0, nomem = 0;
        sm_report_init(&r);
        sm_alloc_fail_after(0);
        REQUIRE(sm_read_mesh_memory(texts[t], strlen(texts[t]), SM_MESH_UNKNOWN, NULL, &m,
                                    &r) == SM_OK);
        total = sm_alloc_count();
        sm_mesh_destroy(m);
        for (unsigned long n = 1; n <= total + 1; n++) {
            sm_status st;
            m = NULL;
            sm_report_init(&r);
            sm_alloc_fail_after(n);
            st = sm_read_mesh_memory(texts[t], strlen(texts[t]), SM_MESH_UNKNOWN, NULL, &m,
                                     &r);
            sm_alloc_fail_after(0);
            if (st == SM_OK && m)
                ok++;
            else if (st == SM_ENOMEM && !m && r.error[0])
                nomem++;
            sm_mesh_destroy(m);
        }
        /* the final trim of the arrays may fail harmlessly (the untrimmed ones are kept) */
        CHECK_EQ(nomem + ok, (int)total + 1);
        CHECK(ok >= 1 && ok <= 3);
    }
}

/* Draco in process (trusted files) and encoding: the mesh arrays are ours to fail. */
static void draco_every_allocation(void)
{
    sm_mesh *m = octa(), *back = NULL;
    void *buf = NULL;
    size_t n = 0;
    sm_report r;
    unsigned long total;
    int ok = 0, nomem = 0;
    REQUIRE(m != NULL);
    sm_report_init(&r);
    REQUIRE(sm_draco_encode(m, 14, &buf, &n, &r) == SM_OK);
    sm_alloc_fail_after(0);
    REQUIRE(sm_draco_decode(buf, n, NULL, &back, &r) == SM_OK);
    total = sm_alloc_count();
    sm_mesh_destroy(back);
    for (unsigned long k = 1; k <= total + 1; k++) {
        sm_status st;
        back = NULL;
        sm_report_init(&r);
        sm_alloc_fail_after(k);
        st = sm_draco_decode(buf, n, NULL, &back, &r);
        sm_alloc_fail_after(0);
        if (st == SM_OK && back)
            ok++;
        else if (st == SM_ENOMEM && !back && r.error[0])
            nomem++;
        sm_mesh_destroy(back);
    }
    CHECK_EQ(nomem, (int)total);
    CHECK_EQ(ok, 1);
    sm_free(buf);
    sm_alloc_fail_after(1);
    buf = NULL;
    CHECK_EQ(sm_draco_encode(m, 14, &buf, &n, &r), SM_ENOMEM);
    sm_alloc_fail_after(0);
    CHECK(buf == NULL);
    sm_mesh_destroy(m);
}

TEST_MAIN("faults", T(pipeline_sdf), T(pipeline_force), T(pipeline_aof_preprocess),
          T(pipeline_junctions_geometric), T(pipeline_threads_cap), T(diagnostics_json), T(readers_every_allocation),
          T(draco_every_allocation))
