/* Tests of the job runner shared by both stores (server/runner.c) with a fake store: the
 * order of the callbacks, the failure mapping (sm_problem_for_status), the cancel flag
 * (client, the time limit, a store's own reason) and the result bytes (the shell binary
 * written into the store's sink, refused by the store, given up by the store). Input: tests/data/cube_uv.drc
 * (a unit cube, 24 points, 12 triangles). The stores themselves: the tests/api scripts, run on
 * both (SM_STORE=local|redis). */
#include <stdio.h>
#include <string.h>
#include "check.h"
#include "core/alloc.h"
#include "proto/shellbin.h"
#include "server/runner.h"

typedef struct fake {
    char calls[256];           /* one letter per callback: p(rogress) d f s k e P */
    sm_problem kind;
    char detail[700];
    int why;
    int end;                   /* what result_end returns */
    sm_problem end_kind;
    size_t bytes;              /* written into the sink */
    unsigned char *buf;        /* what was written (malloc'ed; free() it) */
    int cancel_at_progress;    /* set the cancel flag at this progress call (0: never) */
    int reason;
    atomic_int *cancel, *cancel_reason;
    int nprogress;
    sm_sink sink;
    size_t tets;
} fake;

static void add(fake *f, char c)
{
    size_t n = strlen(f->calls);
    if (n + 1 < sizeof f->calls && (c != 'p' || n == 0 || f->calls[n - 1] != 'p')) {
        f->calls[n] = c;
        f->calls[n + 1] = '\0';
    }
}

static void on_progress(void *ud, const char *stage, double fraction)
{
    fake *f = ud;
    (void)stage;
    (void)fraction;
    add(f, 'p');
    if (++f->nprogress == f->cancel_at_progress) {
        atomic_store(f->cancel_reason, f->reason);
        atomic_store(f->cancel, 1);
    }
}

static void on_decoded(void *ud) { add(ud, 'd'); }

static void on_fail(void *ud, sm_problem kind, const char *detail)
{
    fake *f = ud;
    add(f, 'f');
    f->kind = kind;
    snprintf(f->detail, sizeof f->detail, "%s", detail);
}

static void on_stopped(void *ud, int why)
{
    fake *f = ud;
    add(f, 's');
    f->why = why;
}

static int count_bytes(void *ud, const void *p, size_t n)
{
    fake *f = ud;
    unsigned char *b = realloc(f->buf, f->bytes + n);
    REQUIRE(b != NULL);
    memcpy(b + f->bytes, p, n);
    f->buf = b;
    f->bytes += n;
    return 0;
}

static const sm_sink *on_sink(void *ud)
{
    fake *f = ud;
    add(f, 'k');
    f->sink.write = count_bytes;
    f->sink.ud = f;
    return &f->sink;
}

static int on_end(void *ud, sm_status wst, sm_problem *kind, char *detail, size_t dn)
{
    fake *f = ud;
    add(f, 'e');
    CHECK_EQ(wst, SM_OK);
    if (f->end == 1) {
        *kind = f->end_kind;
        snprintf(detail, dn, "the fake store is full");
    }
    return f->end;
}

static void on_publish(void *ud, sm_result *res, char *diag, double seconds)
{
    fake *f = ud;
    add(f, 'P');
    CHECK(seconds >= 0);
    CHECK(diag && strstr(diag, "\"tets\"") != NULL);
    f->tets = res->tets ? res->tets->ntet : 0;
    sm_free(diag);
    sm_result_destroy(res);
}

/* Frees what the last run wrote and clears f for the next. */
static void reset(fake *f)
{
    free(f->buf);
    memset(f, 0, sizeof *f);
}

static const sm_run_ops keeps_result = {
    on_progress, on_decoded, on_fail, on_stopped, NULL, NULL, on_publish
};
static const sm_run_ops writes_bytes = {
    on_progress, on_decoded, on_fail, on_stopped, on_sink, on_end, on_publish
};

static unsigned char *cube(size_t *n)
{
    char path[512];
    FILE *fp;
    long len;
    unsigned char *buf;
    snprintf(path, sizeof path, "%s/cube_uv.drc", sm_test_data_dir());
    REQUIRE((fp = fopen(path, "rb")) != NULL);
    fseek(fp, 0, SEEK_END);
    len = ftell(fp);
    fseek(fp, 0, SEEK_SET);
    REQUIRE(len > 0);
    buf = malloc((size_t)len);
    REQUIRE(buf && fread(buf, 1, (size_t)len, fp) == (size_t)len);
    fclose(fp);
    *n = (size_t)len;
    return buf;
}

/* Runs the cube (or bytes) through the runner with fake f. */
static void run(fake *f, const sm_run_ops *ops, const unsigned char *up, size_t n,
                const sm_params *p)
{
    sm_config cfg;
    sm_run_job j;
    static atomic_int cancel, reason;
    sm_config_default(&cfg);
    cfg.job_timeout = 42;
    atomic_store(&cancel, 0);
    atomic_store(&reason, SM_CANCEL_NONE);
    f->cancel = &cancel;
    f->cancel_reason = &reason;
    j.id = "00000000000000000000000000000000";
    j.upload = up;
    j.upload_len = n;
    j.params = p;
    j.format = SM_TET_MSH;
    j.cancel = &cancel;
    j.cancel_reason = &reason;
    sm_runner_run(&cfg, 1, &j, ops, f);
}

static void small(sm_params *p)
{
    sm_params_default(p);
    p->method = SM_METHOD_SDF;
    p->resolution = 16;
    p->diag_samples = 16;
}

static void success(void)
{
    fake f = {0};
    sm_params p;
    size_t n;
    unsigned char *up = cube(&n);
    small(&p);
    reset(&f);
    run(&f, &keeps_result, up, n, &p);
    CHECK_STR(f.calls, "pdpP");   /* no sink: the store keeps the result object */
    CHECK(f.tets > 0);
    reset(&f);
    run(&f, &writes_bytes, up, n, &p);
    CHECK_STR(f.calls, "pdpkeP");
    {
        /* the shell went into the sink: the tets and the cube's 12 surface triangles */
        sm_mesh *s = NULL;
        sm_tetmesh *t = NULL;
        CHECK_EQ(sm_shellbin_read(f.buf, f.bytes, &s, &t, NULL), SM_OK);
        CHECK(t && t->ntet == f.tets && f.tets > 0);
        CHECK(s && s->nt == 12);
        sm_mesh_destroy(s);
        sm_tetmesh_destroy(t);
    }
    reset(&f);
    free(up);
}

static void failures(void)
{
    fake f = {0};
    sm_params p;
    size_t n;
    unsigned char *up = cube(&n);
    small(&p);
    reset(&f);   /* not Draco: decode fails, 422 invalid-mesh */
    run(&f, &writes_bytes, (const unsigned char *)"not a mesh", 10, &p);
    CHECK_STR(f.calls, "pdf");
    CHECK_EQ(f.kind, SM_PB_MESH);
    CHECK(strstr(f.detail, "the mesh could not be decoded: ") == f.detail);
    reset(&f);   /* the store refuses the bytes: its problem */
    f.end = 1;
    f.end_kind = SM_PB_RESULT_LIMIT;
    run(&f, &writes_bytes, up, n, &p);
    CHECK_STR(f.calls, "pdpkef");
    CHECK_EQ(f.kind, SM_PB_RESULT_LIMIT);
    CHECK_STR(f.detail, "the fake store is full");
    reset(&f);   /* the store gives the job up: nothing more */
    f.end = 2;
    run(&f, &writes_bytes, up, n, &p);
    CHECK_STR(f.calls, "pdpke");
    reset(&f);
    free(up);
}

static void cancel(void)
{
    fake f = {0};
    sm_params p;
    size_t n;
    unsigned char *up = cube(&n);
    small(&p);
    reset(&f);   /* a client's DELETE while the core runs */
    f.cancel_at_progress = 3;
    f.reason = SM_CANCEL_CLIENT;
    run(&f, &writes_bytes, up, n, &p);
    CHECK_STR(f.calls, "pdps");
    CHECK_EQ(f.why, SM_CANCEL_CLIENT);
    reset(&f);   /* the time limit: a failure, 422 time-limit */
    f.cancel_at_progress = 3;
    f.reason = SM_CANCEL_TIMEOUT;
    run(&f, &keeps_result, up, n, &p);
    CHECK_STR(f.calls, "pdpf");
    CHECK_EQ(f.kind, SM_PB_TIME_LIMIT);
    CHECK(strstr(f.detail, "limit of 42 s (--job-timeout)") != NULL);
    reset(&f);   /* a store's own reason is passed on */
    f.cancel_at_progress = 1;
    f.reason = SM_CANCEL_STORE;
    run(&f, &writes_bytes, up, n, &p);
    CHECK_EQ(f.why, SM_CANCEL_STORE);
    CHECK(strchr(f.calls, 'P') == NULL && strchr(f.calls, 'k') == NULL);
    reset(&f);
    free(up);
}

TEST_MAIN("runner", T(success), T(failures), T(cancel))
