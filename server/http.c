/* shelld: libmicrohttpd glue and routes (see http.h, openapi.yaml). The access handler is
 * called several times per request: once after the headers (all checks that need no body
 * happen here, so 4xx answers go out before any upload), once per body chunk, and once
 * after the body; suspended requests (POST ?wait=true) are called again when resumed. */
#include "http.h"
#include <microhttpd.h>
#include <netdb.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>
#include "../core/alloc.h"
#include "../proto/draco.h"
#include "../proto/params.h"
#include "../proto/upload.h"
#include "conns.h"
#include "framing.h"
#include "log.h"
#include "multipart.h"
#include "pview.h"
#include "runner.h"

#define SSE_BLOCK 4096
#define RESULT_BLOCK (64 * 1024)

struct sm_http {
    struct MHD_Daemon *d;
    const sm_config *cfg;
    sm_jobstore *js;              /* where jobs go (store.h) */
    sm_metrics *m;
    sm_conns *conns;              /* connection limits and deadlines */
    atomic_int draining;
    atomic_int sse, downloads, waits;
    atomic_size_t upload_bytes;   /* bodies being received, bounded by upload_cap */
    size_t upload_cap;
    char *tls_cert, *tls_key;     /* PEM text of --tls-cert / --tls-key, NULL for HTTP */
};

typedef enum route {
    R_NONE, R_ROOT, R_SHELL, R_JOB, R_EVENTS, R_RESULT, R_PREVIEW, R_HEALTHZ, R_READYZ,
    R_METRICS
} route;

typedef struct request {
    sm_http *h;
    struct MHD_Connection *conn;
    route route;
    char id[SM_ID_LEN + 1];
    char path[96];
    /* POST /shell */
    int uploading;
    size_t reserved;        /* bytes counted in h->upload_bytes */
    unsigned char *body;    /* SM_UPLOAD_TAG_LEN bytes for the tag, then the body */
    size_t len, cap;        /* of the body after the tag */
    sm_mesh_format mfmt;    /* of a raw body: from its Content-Type (UNKNOWN = sniff) */
    int multipart;
    char boundary[SM_MP_MAX_BOUNDARY + 1];
    int wait, waiting;
    int deferred;           /* answered once the request is complete (all but POST /shell) */
    sm_params params;
    sm_tet_format fmt;
    sm_js_wait *jwait;      /* ?wait=true: the store watching the job until it is final */
    sm_conn *ck;            /* the connection's entry in h->conns (may be NULL) */
    size_t body_len;        /* declared Content-Length (0: none) */
    int chunked;            /* Transfer-Encoding: chunked */
    size_t ignored;         /* body bytes of a route that needs none, discarded */
    /* lingering close: an early refusal answered once the body is read and discarded */
    int lingering;
    size_t linger_left;
    double linger_until;
    sm_problem refusal;
    char refusal_detail[768];
    int close_after;        /* answer with Connection: close */
} request;

/* ---- responses ------------------------------------------------------------------------- */


static enum MHD_Result queue(request *rq, unsigned status, struct MHD_Response *r)
{
    enum MHD_Result ok;
    if (!r)
        return MHD_NO;
    ok = MHD_queue_response(rq->conn, status, r);
    MHD_destroy_response(r);
    return ok;
}

static struct MHD_Response *buffer_response(sm_http *h, const char *ctype, const char *body,
                                            size_t n)
{
    struct MHD_Response *r =
        MHD_create_response_from_buffer(n, (void *)(uintptr_t)body, MHD_RESPMEM_MUST_COPY);
    if (r) {
        MHD_add_response_header(r, MHD_HTTP_HEADER_CONTENT_TYPE, ctype);
        MHD_add_response_header(r, MHD_HTTP_HEADER_CACHE_CONTROL, "no-store");
        atomic_fetch_add(&h->m->bytes_out, n);
    }
    return r;
}

static enum MHD_Result send_json(request *rq, unsigned status, const char *json)
{
    return queue(rq, status, buffer_response(rq->h, "application/json", json, strlen(json)));
}

static const char *allow_for(route r)
{
    switch (r) {
    case R_SHELL: return "POST";
    case R_JOB: return "GET, HEAD, DELETE";
    default: return "GET, HEAD";
    }
}

static enum MHD_Result send_problem(request *rq, sm_problem p, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));
static enum MHD_Result send_problem(request *rq, sm_problem p, const char *fmt, ...)
{
    char detail[768];
    char *body;
    va_list ap;
    struct MHD_Response *r;
    va_start(ap, fmt);
    vsnprintf(detail, sizeof detail, fmt, ap);
    va_end(ap);
    sm_metrics_reject(rq->h->m, p);
    /* the log's job field only ever holds a well-formed id (rq->id may be client bytes) */
    SM_LOGI(sm_util_is_id(rq->id) ? rq->id : NULL, "%d %s: %s", sm_problem_status(p), rq->path,
            detail);
    body = sm_problem_json(p, detail, rq->path, NULL);
    if (!body)
        return MHD_NO;
    r = buffer_response(rq->h, "application/problem+json", body, strlen(body));
    sm_free(body);
    if (!r)
        return MHD_NO;
    if (p == SM_PB_UNAUTHORIZED)
        MHD_add_response_header(r, MHD_HTTP_HEADER_WWW_AUTHENTICATE, "Bearer realm=\"shelld\"");
    if (rq->close_after)
        MHD_add_response_header(r, MHD_HTTP_HEADER_CONNECTION, "close");
    if (p == SM_PB_QUEUE_FULL)
        MHD_add_response_header(r, MHD_HTTP_HEADER_RETRY_AFTER, "5");
    if (p == SM_PB_TOO_MANY)
        MHD_add_response_header(r, MHD_HTTP_HEADER_RETRY_AFTER, "2");
    if (p == SM_PB_DRAINING)
        MHD_add_response_header(r, MHD_HTTP_HEADER_RETRY_AFTER, "30");
    if (p == SM_PB_QUEUE_DOWN)
        MHD_add_response_header(r, MHD_HTTP_HEADER_RETRY_AFTER, "5");
    if (p == SM_PB_METHOD)
        MHD_add_response_header(r, MHD_HTTP_HEADER_ALLOW, allow_for(rq->route));
    return queue(rq, (unsigned)sm_problem_status(p), r);
}

/* An early refusal of a request whose body is still to come (POST /shell checks, 401, 405).
 * A client that sent Expect: 100-continue has not sent its body: answered at once (it then
 * sends none). Any other client is sending it already; closing now, with its bytes unread,
 * makes the kernel reset the connection and the client may lose the answer. So the body is
 * read and discarded first (lingering close: at most --linger-bytes, for --linger-seconds),
 * then the problem is answered and the connection closed. A declared body above
 * --linger-bytes is answered at once. */
static enum MHD_Result refuse(request *rq, sm_problem p, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));
static enum MHD_Result refuse(request *rq, sm_problem p, const char *fmt, ...)
{
    const sm_config *cfg = rq->h->cfg;
    const char *expect = MHD_lookup_connection_value(rq->conn, MHD_HEADER_KIND,
                                                     MHD_HTTP_HEADER_EXPECT);
    size_t want = rq->chunked ? cfg->linger_bytes : rq->body_len;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(rq->refusal_detail, sizeof rq->refusal_detail, fmt, ap);
    va_end(ap);
    if (want == 0 || cfg->linger_bytes == 0 || !(cfg->linger_seconds > 0) ||
        want > cfg->linger_bytes || (expect && strcasecmp(expect, "100-continue") == 0))
        return send_problem(rq, p, "%s", rq->refusal_detail);
    rq->lingering = 1;
    rq->linger_left = want;
    rq->linger_until = sm_util_mono() + cfg->linger_seconds;
    rq->refusal = p;
    sm_conn_body_start(rq->h->conns, rq->ck, sm_util_mono());
    return MHD_YES;
}

/* One call of the access handler while lingering: discard, or answer at the end. */
static enum MHD_Result linger_step(request *rq, size_t *size)
{
    sm_http *h = rq->h;
    if (*size > 0) {
        size_t n = *size;
        *size = 0;
        sm_conn_body_bytes(h->conns, rq->ck, n);
        if (n > rq->linger_left || sm_util_mono() > rq->linger_until) {
            sm_metrics_linger(h->m, SM_LINGER_CUT);
            sm_metrics_reject(h->m, rq->refusal);
            SM_LOGI(sm_util_is_id(rq->id) ? rq->id : NULL, "%d %s: %s; closed while reading "
                    "the body (over --linger-bytes %zu or --linger-seconds %g)",
                    sm_problem_status(rq->refusal), rq->path, rq->refusal_detail,
                    h->cfg->linger_bytes, h->cfg->linger_seconds);
            rq->lingering = 0;
            return MHD_NO;
        }
        rq->linger_left -= n;
        return MHD_YES;
    }
    rq->lingering = 0;
    sm_conn_busy(h->conns, rq->ck);
    sm_metrics_linger(h->m, SM_LINGER_ANSWERED);
    rq->close_after = 1;
    return send_problem(rq, rq->refusal, "%s", rq->refusal_detail);
}

/* A job's stored problem (failed or canceled) with its own status. */
static enum MHD_Result not_found_job(request *rq)
{
    if (!sm_util_is_id(rq->id)) {
        const char *given = rq->path + 6;   /* after "/jobs/" */
        int n = (int)strcspn(given, "/");
        return send_problem(rq, SM_PB_NOT_FOUND, "no job '%.*s%s': job ids are 32 lowercase "
                            "hexadecimal digits", n > 40 ? 40 : n, given, n > 40 ? "..." : "");
    }
    return send_problem(rq, SM_PB_NOT_FOUND, "no job '%.40s': unknown, deleted, evicted or "
                        "expired (finished jobs are kept %.0f s)", rq->id,
                        rq->h->cfg->result_ttl);
}

/* What the store said instead of doing it: 404, or the problem it named. */
static enum MHD_Result store_answer(request *rq, sm_js_code rc, const sm_js_error *e)
{
    if (rc == SM_JS_NOTFOUND)
        return not_found_job(rq);
    return send_problem(rq, e->kind, "%s", e->detail);
}

/* A job's stored problem (failed or canceled) with its own status. */
static enum MHD_Result send_job_error(request *rq, const sm_js_info *info)
{
    if (!info->error_json)
        return send_problem(rq, SM_PB_INTERNAL, "the job ended without a result");
    sm_metrics_reject(rq->h->m, info->error_kind);
    return queue(rq, (unsigned)sm_problem_status(info->error_kind),
                 buffer_response(rq->h, "application/problem+json", info->error_json,
                                 strlen(info->error_json)));
}

/* ---- streams: result, preview, SSE ---------------------------------------------------------- */

/* One streamed answer: the store's stream (store.h) read by libmicrohttpd, which suspends
 * the connection while nothing is ready. */
typedef struct download {
    sm_http *h;
    char id[SM_ID_LEN + 1];
    atomic_int *count;  /* h->downloads, or h->sse for an event stream */
    sm_js_stream *st;
    struct MHD_Connection *conn;
    const char *what;   /* "result", "preview" or "event stream", for the log */
} download;

static void dl_suspend(void *arg)
{
    MHD_suspend_connection(arg);
}

static void dl_wake(void *ud)
{
    download *d = ud;
    MHD_resume_connection(d->conn);
}

static void dl_finalize(void *ud, size_t sent, sm_status st, const char *why)
{
    download *d = ud;
    atomic_fetch_add(&d->h->m->bytes_out, sent);
    if (st != SM_OK)
        SM_LOGI(d->id, "%s download ended early after %zu bytes (%s%s%s)", d->what, sent,
                sm_status_str(st), why[0] ? ": " : "", why);
    else
        SM_LOGI(d->id, "%s sent, %zu bytes", d->what, sent);
    atomic_fetch_sub(d->count, 1);
    sm_free(d);
}

static ssize_t dl_read(void *cls, uint64_t pos, char *buf, size_t max)
{
    download *d = cls;
    ssize_t n = d->st->read(d->st, buf, max, dl_suspend, d->conn);
    (void)pos;
    if (n == -1)
        return MHD_CONTENT_READER_END_OF_STREAM;
    if (n == -2)
        return MHD_CONTENT_READER_END_WITH_ERROR;
    return n;
}

static void dl_free(void *cls)
{
    download *d = cls;
    d->st->release(d->st);   /* finalize frees d */
}

static const char *format_ext(sm_tet_format f)
{
    switch (f) {
    case SM_TET_VTU: return "vtu";
    case SM_TET_VTK: return "vtk";
    case SM_TET_MEDIT: return "mesh";
    case SM_TET_NODE: return "node";
    case SM_TET_ELE: return "ele";
    default: return "msh";
    }
}

/* Counts a stream against --max-streams (event streams and downloads apart) and allocates
 * it; hooks are set for the store. NULL when refused: *ok then holds the answer queued. */
static download *download_new(request *rq, const char *what, int events, sm_js_hooks *hooks,
                              enum MHD_Result *ok)
{
    sm_http *h = rq->h;
    atomic_int *count = events ? &h->sse : &h->downloads;
    download *d;
    if (atomic_fetch_add(count, 1) >= h->cfg->max_streams) {
        atomic_fetch_sub(count, 1);
        *ok = send_problem(rq, SM_PB_TOO_MANY, "%d %s are already open (--max-streams); "
                           "retry shortly", h->cfg->max_streams,
                           events ? "event streams" : "result and preview downloads");
        return NULL;
    }
    d = sm_calloc_array(1, sizeof *d);
    if (!d) {
        atomic_fetch_sub(count, 1);
        *ok = send_problem(rq, SM_PB_INTERNAL, "out of memory");
        return NULL;
    }
    d->h = h;
    snprintf(d->id, sizeof d->id, "%s", rq->id);
    d->count = count;
    d->conn = rq->conn;
    d->what = what;
    hooks->wake = dl_wake;
    hooks->finalize = dl_finalize;
    hooks->ud = d;
    return d;
}

/* Sends the stream the store opened (rc, e: its answer), or undoes download_new. An event
 * stream has no disposition. */
static enum MHD_Result download_send(request *rq, download *d, sm_js_code rc,
                                     const sm_js_error *e, const char *ctype,
                                     const char *disposition, const char *ext)
{
    const char *id = d->id;
    struct MHD_Response *r;
    char hdr[160];
    if (rc != SM_JS_OK) {
        atomic_fetch_sub(d->count, 1);
        sm_free(d);
        return store_answer(rq, rc, e);
    }
    r = MHD_create_response_from_callback(MHD_SIZE_UNKNOWN,
                                          disposition ? RESULT_BLOCK : SSE_BLOCK, dl_read, d,
                                          dl_free);
    if (!r) {
        d->st->release(d->st);   /* finalize frees d */
        return MHD_NO;
    }
    MHD_add_response_header(r, MHD_HTTP_HEADER_CONTENT_TYPE, ctype);
    MHD_add_response_header(r, MHD_HTTP_HEADER_CACHE_CONTROL, "no-store");
    if (!disposition) {
        MHD_add_response_header(r, "X-Accel-Buffering", "no");
        return queue(rq, MHD_HTTP_OK, r);
    }
    snprintf(hdr, sizeof hdr, "%s; filename=\"%s.%s\"", disposition, id, ext);
    MHD_add_response_header(r, MHD_HTTP_HEADER_CONTENT_DISPOSITION, hdr);
    snprintf(hdr, sizeof hdr, "/jobs/%s", id);
    MHD_add_response_header(r, MHD_HTTP_HEADER_LOCATION, hdr);
    MHD_add_response_header(r, "X-Job-Id", id);
    return queue(rq, MHD_HTTP_OK, r);
}

/* The mesh of a succeeded job (info) in format f. */
static enum MHD_Result send_result(request *rq, const sm_js_info *info, sm_tet_format f)
{
    sm_js_hooks hooks;
    sm_js_error e;
    enum MHD_Result ok = MHD_NO;
    download *d = download_new(rq, "result", 0, &hooks, &ok);
    sm_js_code rc;
    if (!d)
        return ok;
    rc = sm_jobstore_result(rq->h->js, info, f, &hooks, &d->st, &e);
    return download_send(rq, d, rc, &e, sm_tet_format_mime(f), "attachment", format_ext(f));
}

/* The cut view of a succeeded job: rendered and encoded by the store's writer, streamed. */
static enum MHD_Result send_preview(request *rq, const sm_js_info *info,
                                    const sm_preview_opts *o)
{
    sm_js_hooks hooks;
    sm_js_error e;
    enum MHD_Result ok = MHD_NO;
    download *d = download_new(rq, "preview", 0, &hooks, &ok);
    sm_js_code rc;
    if (!d)
        return ok;
    rc = sm_jobstore_preview(rq->h->js, info, o, &hooks, &d->st, &e);
    return download_send(rq, d, rc, &e, "image/png", "inline", "png");
}

/* GET /jobs/{id}/events: the job first (404, 503), then the stream limit (429). */
static enum MHD_Result send_events(request *rq)
{
    const char *last = MHD_lookup_connection_value(rq->conn, MHD_HEADER_KIND, "Last-Event-ID");
    sm_js_hooks hooks;
    sm_js_info info;
    sm_js_error e;
    enum MHD_Result ok = MHD_NO;
    sm_js_code rc = sm_jobstore_job_info(rq->h->js, rq->id, &info, &e);
    download *d = NULL;
    if (rc != SM_JS_OK)
        ok = store_answer(rq, rc, &e);
    else
        d = download_new(rq, "event stream", 1, &hooks, &ok);
    if (d) {
        rc = sm_jobstore_events(rq->h->js, &info, last, &hooks, &d->st, &e);
        ok = download_send(rq, d, rc, &e, "text/event-stream", NULL, NULL);
    }
    sm_jobstore_info_free(rq->h->js, &info);
    return ok;
}

/* ---- request parsing helpers ----------------------------------------------------------- */

static route parse_route(const char *url, char *id)
{
    id[0] = '\0';
    if (strcmp(url, "/") == 0)
        return R_ROOT;
    if (strcmp(url, "/shell") == 0)
        return R_SHELL;
    if (strcmp(url, "/healthz") == 0)
        return R_HEALTHZ;
    if (strcmp(url, "/readyz") == 0)
        return R_READYZ;
    if (strcmp(url, "/metrics") == 0)
        return R_METRICS;
    if (strncmp(url, "/jobs/", 6) == 0) {
        const char *p = url + 6, *slash = strchr(p, '/');
        size_t n = slash ? (size_t)(slash - p) : strlen(p);
        if (n == 0 || n > SM_ID_LEN)
            return n == 0 ? R_NONE : R_JOB;   /* too long: a job that cannot exist */
        memcpy(id, p, n);
        id[n] = '\0';
        if (!slash)
            return R_JOB;
        if (strcmp(slash, "/events") == 0)
            return R_EVENTS;
        if (strcmp(slash, "/result") == 0)
            return R_RESULT;
        if (strcmp(slash, "/preview.png") == 0)
            return R_PREVIEW;
    }
    return R_NONE;
}

static enum MHD_Result collect_framing(void *cls, enum MHD_ValueKind kind, const char *key,
                                       const char *value)
{
    sm_framing *f = cls;
    (void)kind;
    if (strcasecmp(key, "Content-Length") == 0) {
        if (f->n_content_length < 4)
            f->content_length[f->n_content_length] = value ? value : "";
        f->n_content_length++;
    } else if (strcasecmp(key, "Transfer-Encoding") == 0) {
        if (f->n_transfer_encoding < 4)
            f->transfer_encoding[f->n_transfer_encoding] = value ? value : "";
        f->n_transfer_encoding++;
    }
    return MHD_YES;
}

static int authorized(request *rq)
{
    const char *tok = rq->h->cfg->token, *a;
    if (!tok[0])
        return 1;
    a = MHD_lookup_connection_value(rq->conn, MHD_HEADER_KIND, MHD_HTTP_HEADER_AUTHORIZATION);
    if (!a || strncasecmp(a, "Bearer ", 7) != 0)
        return 0;
    a += 7;
    while (*a == ' ')
        a++;
    return sm_util_ct_equal(a, strlen(a), tok, strlen(tok));
}

typedef struct query_ctx {
    request *rq;
    int allow_params, allow_wait;
    int bad;
    sm_report rep;
} query_ctx;

static enum MHD_Result each_query(void *cls, enum MHD_ValueKind kind, const char *key,
                                  const char *value)
{
    query_ctx *qc = cls;
    (void)kind;
    if (qc->bad)
        return MHD_NO;
    if (!value)
        value = "";
    if (strcmp(key, "wait") == 0 && qc->allow_wait) {
        if (strcmp(value, "true") == 0 || strcmp(value, "1") == 0 || value[0] == '\0')
            qc->rq->wait = 1;
        else if (strcmp(value, "false") == 0 || strcmp(value, "0") == 0)
            qc->rq->wait = 0;
        else {
            sm_report_error(&qc->rep, "parameter 'wait' must be true or false (got \"%.64s\")",
                            value);
            qc->bad = 1;
        }
        return qc->bad ? MHD_NO : MHD_YES;
    }
    if ((!qc->allow_params && strcmp(key, "format") != 0) || strcmp(key, "threads") == 0) {
        /* threads is a CLI-only parameter: the server decides (--threads) */
        sm_report_error(&qc->rep, "unknown query parameter '%.64s'", key);
        qc->bad = 1;
        return MHD_NO;
    }
    if (sm_params_set(&qc->rq->params, &qc->rq->fmt, key, value, &qc->rep) != SM_OK) {
        qc->bad = 1;
        return MHD_NO;
    }
    return MHD_YES;
}

static int media_is(const char *ct, const char *type)
{
    size_t n = strlen(type);
    while (ct && (*ct == ' ' || *ct == '\t'))
        ct++;
    return ct && strncasecmp(ct, type, n) == 0 &&
           (ct[n] == '\0' || ct[n] == ';' || ct[n] == ' ' || ct[n] == '\t');
}

/* ---- routes ---------------------------------------------------------------------------- */

static enum MHD_Result get_root(request *rq)
{
    return send_json(rq, MHD_HTTP_OK,
        "{\"service\":\"shelld\",\"description\":\"shell meshing: POST a surface mesh (Draco, OBJ, PLY, STL, OFF), "
        "get a tetrahedral shell\",\"openapi\":\"openapi.yaml in the source tree\","
        "\"routes\":{\"submit\":\"POST /shell\",\"status\":\"GET /jobs/{id}\","
        "\"events\":\"GET /jobs/{id}/events\",\"result\":\"GET /jobs/{id}/result\","
        "\"preview\":\"GET /jobs/{id}/preview.png\","
        "\"cancel\":\"DELETE /jobs/{id}\",\"health\":\"GET /healthz\","
        "\"ready\":\"GET /readyz\",\"metrics\":\"GET /metrics\"}}");
}

static enum MHD_Result get_readyz(request *rq)
{
    sm_http *h = rq->h;
    char buf[256];
    sm_js_error e;
    if (atomic_load(&h->draining))
        return send_problem(rq, SM_PB_DRAINING, "the server is draining and accepts no jobs");
    if (sm_jobstore_ready(h->js, buf, sizeof buf, &e) != SM_JS_OK)
        return send_problem(rq, e.kind, "%s", e.detail);
    return send_json(rq, MHD_HTTP_OK, buf);
}

static enum MHD_Result get_metrics(request *rq)
{
    sm_http *h = rq->h;
    sm_metrics_gauges g;
    size_t need, cap = 16384;
    char *buf;
    struct MHD_Response *r;
    memset(&g, 0, sizeof g);
    sm_jobstore_gauges(h->js, &g);
    g.queue_capacity = (size_t)h->cfg->queue;
    g.workers = (size_t)h->cfg->workers;
    g.result_bytes_cap = h->cfg->max_results_bytes;
    g.streams = (size_t)atomic_load(&h->downloads) + (size_t)atomic_load(&h->sse);
    g.draining = atomic_load(&h->draining);
    g.connections = sm_conns_count(h->conns);
    for (;;) {
        buf = sm_malloc_array(cap, 1);
        if (!buf)
            return send_problem(rq, SM_PB_INTERNAL, "out of memory");
        need = sm_metrics_render(h->m, &g, buf, cap);
        if (need < cap)
            break;
        sm_free(buf);
        cap = need + 1;
    }
    r = buffer_response(h, "text/plain; version=0.0.4; charset=utf-8", buf, need);
    sm_free(buf);
    return queue(rq, MHD_HTTP_OK, r);
}

/* The status JSON of rq->id: 200, or 202 (submitted, cancel requested) with Location. */
static enum MHD_Result get_job(request *rq, unsigned status)
{
    char *json, loc[64];
    sm_js_error e;
    sm_js_code rc = sm_jobstore_job_json(rq->h->js, rq->id, &json, &e);
    struct MHD_Response *r;
    if (rc != SM_JS_OK)
        return store_answer(rq, rc, &e);
    r = buffer_response(rq->h, "application/json", json, strlen(json));
    sm_free(json);
    if (r && status == MHD_HTTP_ACCEPTED) {
        snprintf(loc, sizeof loc, "/jobs/%s", rq->id);
        MHD_add_response_header(r, MHD_HTTP_HEADER_LOCATION, loc);
    }
    return queue(rq, status, r);
}

static enum MHD_Result delete_job(request *rq)
{
    int code = 0;
    sm_js_error e;
    sm_js_code rc = sm_jobstore_remove(rq->h->js, rq->id, &code, &e);
    if (rc != SM_JS_OK)
        return store_answer(rq, rc, &e);
    if (code == MHD_HTTP_NO_CONTENT)
        return queue(rq, MHD_HTTP_NO_CONTENT,
                     MHD_create_response_from_buffer(0, NULL, MHD_RESPMEM_PERSISTENT));
    return get_job(rq, (unsigned)code);
}

/* 409 for a job that has not succeeded (what: "result" or "preview"). */
static enum MHD_Result not_finished(request *rq, sm_job_state st, const char *what)
{
    return send_problem(rq, SM_PB_NOT_FINISHED, "job %s is %s%s; the %s exists once it has "
                        "succeeded", rq->id, sm_job_state_name(st),
                        st == SM_JOB_FAILED || st == SM_JOB_CANCELED
                            ? " (see GET /jobs/{id} for the error)" : "", what);
}

/* GET result: the query first (422), then the job (404, 503), then its state (409). */
static enum MHD_Result get_result(request *rq)
{
    query_ctx qc;
    sm_js_info info;
    sm_js_error e;
    sm_js_code rc;
    enum MHD_Result ok;
    memset(&qc, 0, sizeof qc);
    qc.rq = rq;
    rq->fmt = SM_TET_UNKNOWN;   /* none asked: the job's own */
    sm_params_default(&rq->params);
    MHD_get_connection_values(rq->conn, MHD_GET_ARGUMENT_KIND, each_query, &qc);
    if (qc.bad)
        return send_problem(rq, SM_PB_PARAMS, "%s", qc.rep.error);
    rc = sm_jobstore_job_info(rq->h->js, rq->id, &info, &e);
    if (rc != SM_JS_OK)
        ok = store_answer(rq, rc, &e);
    else if (info.state != SM_JOB_SUCCEEDED)
        ok = not_finished(rq, info.state, "result");
    else
        ok = send_result(rq, &info, rq->fmt == SM_TET_UNKNOWN ? info.format : rq->fmt);
    sm_jobstore_info_free(rq->h->js, &info);
    return ok;
}

typedef struct preview_query {
    sm_preview_opts opts;
    int bad;
    sm_report rep;
} preview_query;

static enum MHD_Result each_preview_query(void *cls, enum MHD_ValueKind kind, const char *key,
                                          const char *value)
{
    preview_query *pq = cls;
    (void)kind;
    if (pq->bad)
        return MHD_NO;
    if (sm_pview_query(&pq->opts, key, value, &pq->rep) != SM_OK) {
        pq->bad = 1;
        return MHD_NO;
    }
    return MHD_YES;
}

/* GET preview.png: the query (422), the job (404, 503), its state (409), then the store. */
static enum MHD_Result get_preview(request *rq)
{
    preview_query pq;
    sm_js_info info;
    sm_js_error e;
    sm_js_code rc;
    enum MHD_Result ok;
    memset(&pq, 0, sizeof pq);
    sm_preview_opts_default(&pq.opts);
    sm_report_init(&pq.rep);
    MHD_get_connection_values(rq->conn, MHD_GET_ARGUMENT_KIND, each_preview_query, &pq);
    if (pq.bad)
        return send_problem(rq, SM_PB_PARAMS, "%s", pq.rep.error);
    rc = sm_jobstore_job_info(rq->h->js, rq->id, &info, &e);
    if (rc != SM_JS_OK)
        ok = store_answer(rq, rc, &e);
    else if (info.state != SM_JOB_SUCCEEDED)
        ok = not_finished(rq, info.state, "preview");
    else
        ok = send_preview(rq, &info, &pq.opts);
    sm_jobstore_info_free(rq->h->js, &info);
    return ok;
}

/* POST /shell, after the headers: everything that can be refused without the body. */
static enum MHD_Result begin_upload(request *rq)
{
    sm_http *h = rq->h;
    const char *ct = MHD_lookup_connection_value(rq->conn, MHD_HEADER_KIND,
                                                 MHD_HTTP_HEADER_CONTENT_TYPE);
    sm_framing fr;
    char detail[256];
    size_t len = 0;
    sm_report rep;
    sm_js_error e;
    query_ctx qc;
    int code;
    if (atomic_load(&h->draining))
        return refuse(rq, SM_PB_DRAINING, "the server is shutting down and accepts no "
                      "new jobs");
    memset(&fr, 0, sizeof fr);
    MHD_get_connection_values(rq->conn, MHD_HEADER_KIND, collect_framing, &fr);
    code = sm_framing_check(&fr, 1, h->cfg->max_upload, &len, detail, sizeof detail);
    if (code == 411)
        return refuse(rq, SM_PB_LENGTH, "%s", detail);
    if (code == 413)
        return refuse(rq, SM_PB_TOO_LARGE, "%s (--max-upload)", detail);
    if (code != 0)
        return send_problem(rq, SM_PB_BAD_FRAMING, "%s", detail);
    if (sm_multipart_is_form(ct)) {
        sm_report_init(&rep);
        if (sm_multipart_boundary(ct, rq->boundary, &rep) != SM_OK)
            return refuse(rq, SM_PB_MALFORMED_MULTIPART, "%s", rep.error);
        rq->multipart = 1;
    } else if (!sm_upload_media_format(ct, &rq->mfmt)) {
        return refuse(rq, SM_PB_MEDIA, "Content-Type '%.80s' is not accepted: send "
                      "multipart/form-data (parts 'mesh' and 'params') or a raw mesh: "
                      "application/x-draco, model/obj, model/stl, model/x-ply, "
                      "model/x-off (application/octet-stream: format from the bytes)",
                      ct ? ct : "(none)");
    }
    sm_params_default(&rq->params);
    rq->fmt = SM_TET_MSH;
    memset(&qc, 0, sizeof qc);
    qc.rq = rq;
    qc.allow_params = 1;
    qc.allow_wait = 1;
    MHD_get_connection_values(rq->conn, MHD_GET_ARGUMENT_KIND, each_query, &qc);
    if (qc.bad)
        return refuse(rq, SM_PB_PARAMS, "%s", qc.rep.error);
    if (sm_jobstore_admit(h->js, &e) != SM_JS_OK)   /* queue full, store unreachable */
        return refuse(rq, e.kind, "%s", e.detail);
    if (atomic_fetch_add(&h->upload_bytes, len) + len > h->upload_cap) {
        atomic_fetch_sub(&h->upload_bytes, len);
        return refuse(rq, SM_PB_QUEUE_FULL, "too many uploads in progress (%zu bytes "
                      "at most); retry later", h->upload_cap);
    }
    rq->reserved = len;
    rq->body = sm_malloc_array(len + SM_UPLOAD_TAG_LEN, 1);
    if (!rq->body)
        return refuse(rq, SM_PB_INTERNAL, "out of memory for a %zu-byte upload", len);
    rq->cap = len;
    rq->uploading = 1;
    sm_conn_body_start(h->conns, rq->ck, sm_util_mono());
    return MHD_YES;
}

static void wait_resume(void *arg)
{
    request *rq = arg;
    MHD_resume_connection(rq->conn);
}

/* POST /shell?wait=true, called again once the store resumed the connection: the result,
 * the job's problem, or why the store stopped waiting. */
static enum MHD_Result wait_step(request *rq)
{
    sm_js_error e;
    sm_js_info info;
    sm_js_code rc = sm_jobstore_wait_end(rq->jwait, &info, &e);
    enum MHD_Result ok;
    rq->jwait = NULL;
    if (rc != SM_JS_OK)
        ok = store_answer(rq, rc, &e);
    else if (info.state == SM_JOB_SUCCEEDED)
        ok = send_result(rq, &info, info.format);
    else if (info.state == SM_JOB_FAILED || info.state == SM_JOB_CANCELED)
        ok = send_job_error(rq, &info);
    else
        ok = send_problem(rq, e.kind, "%s", e.detail);
    sm_jobstore_info_free(rq->h->js, &info);
    return ok;
}

/* POST /shell after the whole body arrived. */
static enum MHD_Result finish_upload(request *rq)
{
    sm_http *h = rq->h;
    sm_report rep;
    sm_read_limits lim;
    unsigned char *mesh = rq->body + SM_UPLOAD_TAG_LEN;
    size_t n = rq->len, pos = 0;
    sm_js_submit sub;
    sm_js_error e;
    sm_js_code rc;
    sm_status st;
    rq->uploading = 0;
    atomic_fetch_sub(&h->upload_bytes, rq->reserved);
    rq->reserved = 0;
    atomic_fetch_add(&h->m->bytes_in, rq->len);
    sm_report_init(&rep);
    if (rq->multipart) {
        sm_mp_part parts[8];
        size_t np = 0;
        const sm_mp_part *mp = NULL, *pp = NULL;
        st = sm_multipart_parse(mesh, rq->len, rq->boundary, parts, 8, &np, &rep);
        if (st != SM_OK)
            return send_problem(rq, SM_PB_MALFORMED_MULTIPART, "%s", rep.error);
        for (size_t i = 0; i < np; i++) {
            const sm_mp_part **slot = strcmp(parts[i].name, "mesh") == 0     ? &mp
                                      : strcmp(parts[i].name, "params") == 0 ? &pp
                                                                             : NULL;
            if (!slot)
                return send_problem(rq, SM_PB_PARAMS, "unknown form field '%s' (expected "
                                    "'mesh' and optionally 'params')", parts[i].name);
            if (*slot)
                return send_problem(rq, SM_PB_PARAMS, "form field '%s' is given twice",
                                    parts[i].name);
            *slot = &parts[i];
        }
        if (!mp)
            return send_problem(rq, SM_PB_PARAMS, "form field 'mesh' (the mesh file) is "
                                "missing");
        if (pp) {
            st = sm_params_from_json((const char *)pp->data, pp->len, &rq->params, &rq->fmt,
                                     &rep);
            if (st == SM_EPARSE)
                return send_problem(rq, SM_PB_MALFORMED_JSON, "%s", rep.error);
            if (st != SM_OK)
                return send_problem(rq, SM_PB_PARAMS, "%s", rep.error);
        }
        /* The part's format: its mesh media type, else its file name's extension, else
         * sniffed from the bytes. */
        if (mp->content_type[0] && !sm_upload_media_format(mp->content_type, &rq->mfmt) &&
            !media_is(mp->content_type, "text/plain"))
            return send_problem(rq, SM_PB_MEDIA, "form field 'mesh' has Content-Type '%.80s': "
                                "send the file as application/octet-stream (format from its "
                                "name or bytes) or application/x-draco, model/obj, model/stl, "
                                "model/x-ply, model/x-off", mp->content_type);
        if (rq->mfmt == SM_MESH_UNKNOWN)
            rq->mfmt = sm_mesh_format_from_name(mp->filename);
        /* Keep only the mesh bytes: move them to the front of the body, after the tag. */
        pos = (size_t)(mp->data - mesh);
        n = mp->len;
        memmove(mesh, mesh + pos, n);
        mesh = sm_realloc_array(rq->body, n + SM_UPLOAD_TAG_LEN, 1);
        if (mesh)
            rq->body = mesh;
        mesh = rq->body + SM_UPLOAD_TAG_LEN;
    }
    if (n == 0)
        return send_problem(rq, SM_PB_MESH, "the mesh is empty");
    if (sm_params_check(&rq->params, &rep) != SM_OK ||
        sm_params_validate(&rq->params, &rep) != SM_OK)
        return send_problem(rq, SM_PB_PARAMS, "%s", rep.error);
    sm_runner_limits(h->cfg, &lim);
    st = sm_upload_prefilter(&rq->mfmt, mesh, n, &lim, &rep);
    if (st != SM_OK)
        return send_problem(rq, SM_PB_MESH, "not an acceptable %s triangle mesh: %s%s",
                            rq->mfmt == SM_MESH_DRACO ? "Draco" : "surface",
                            rep.error[0] ? rep.error : sm_status_str(st),
                            st == SM_ELIMIT ? " (server limit --max-vertices)" : "");
    sm_upload_tag(rq->body, rq->mfmt);
    sub.params = &rq->params;
    sub.format = rq->fmt;
    sub.upload = rq->body;
    sub.len = n + SM_UPLOAD_TAG_LEN;
    sub.wait = rq->wait;
    rq->body = NULL;   /* the store's now */
    rc = sm_jobstore_submit(h->js, &sub, rq->id, &e);
    if (rc != SM_JS_OK) {
        rq->id[0] = '\0';
        return store_answer(rq, rc, &e);
    }
    atomic_fetch_add(&h->m->submitted, 1);
    if (!rq->wait)
        return get_job(rq, MHD_HTTP_ACCEPTED);
    rc = sm_jobstore_wait_start(h->js, rq->id, wait_resume, rq, &rq->jwait, &e);
    if (rc != SM_JS_OK)
        return store_answer(rq, rc, &e);
    rq->waiting = 1;
    atomic_fetch_add(&h->waits, 1);
    /* suspended first: the store may resume us at once (a job already final) */
    MHD_suspend_connection(rq->conn);
    sm_jobstore_wait_arm(rq->jwait);
    return MHD_YES;
}

/* After the headers. Only POST /shell answers here (a refusal then also skips the upload,
 * and libmicrohttpd closes the connection); every other request is answered on the next
 * call, once the request is complete, so its connection stays open for keep-alive. */
static enum MHD_Result first_call(request *rq, const char *url, const char *method)
{
    sm_framing fr;
    char detail[256];
    size_t len;
    snprintf(rq->path, sizeof rq->path, "%s", url);
    SM_LOGD(NULL, "%s %s", method, url);
    memset(&fr, 0, sizeof fr);
    MHD_get_connection_values(rq->conn, MHD_HEADER_KIND, collect_framing, &fr);
    if (sm_framing_check(&fr, 0, (size_t)-1, &len, detail, sizeof detail) == 400)
        return send_problem(rq, SM_PB_BAD_FRAMING, "%s", detail);
    rq->body_len = len;
    rq->chunked = fr.n_transfer_encoding > 0;
    rq->route = parse_route(url, rq->id);
    if (rq->route != R_SHELL) {
        rq->deferred = 1;
        if (len > 0 || rq->chunked)   /* a body it will discard: the rate rule applies */
            sm_conn_body_start(rq->h->conns, rq->ck, sm_util_mono());
        return MHD_YES;
    }
    if (!authorized(rq))
        return refuse(rq, SM_PB_UNAUTHORIZED, "this server needs 'Authorization: Bearer "
                      "<token>'");
    if (strcmp(method, "POST") != 0)
        return refuse(rq, SM_PB_METHOD, "%s /shell: use POST", method);
    return begin_upload(rq);
}

/* Every route but POST /shell, once the request is complete. */
static enum MHD_Result dispatch(request *rq, const char *url, const char *method)
{
    int get = strcmp(method, "GET") == 0 || strcmp(method, "HEAD") == 0;
    rq->deferred = 0;
    if (rq->route == R_NONE)
        return send_problem(rq, SM_PB_NOT_FOUND, "no route %.64s (see GET / or openapi.yaml)",
                            url);
    if (rq->route != R_HEALTHZ && !authorized(rq))
        return send_problem(rq, SM_PB_UNAUTHORIZED, "this server needs 'Authorization: "
                            "Bearer <token>'");
    if (!get && !(rq->route == R_JOB && strcmp(method, "DELETE") == 0))
        return send_problem(rq, SM_PB_METHOD, "%s is not allowed on %s (allowed: %s)", method,
                            url, allow_for(rq->route));
    switch (rq->route) {
    case R_ROOT: return get_root(rq);
    case R_HEALTHZ: return send_json(rq, MHD_HTTP_OK, "{\"status\":\"ok\"}");
    case R_READYZ: return get_readyz(rq);
    case R_METRICS: return get_metrics(rq);
    default: break;
    }
    if (!sm_util_is_id(rq->id))   /* before any query check: no such job can exist */
        return not_found_job(rq);
    switch (rq->route) {
    case R_JOB: return get ? get_job(rq, MHD_HTTP_OK) : delete_job(rq);
    case R_EVENTS: return send_events(rq);
    case R_RESULT: return get_result(rq);
    default: return get_preview(rq);
    }
}

static enum MHD_Result on_request(void *cls, struct MHD_Connection *c, const char *url,
                                  const char *method, const char *version, const char *data,
                                  size_t *size, void **con_cls)
{
    sm_http *h = cls;
    request *rq = *con_cls;
    (void)version;
    if (!rq) {
        const union MHD_ConnectionInfo *ci;
        rq = sm_calloc_array(1, sizeof *rq);
        if (!rq)
            return MHD_NO;
        rq->h = h;
        rq->conn = c;
        ci = MHD_get_connection_info(c, MHD_CONNECTION_INFO_SOCKET_CONTEXT);
        rq->ck = ci ? ci->socket_context : NULL;
        sm_conn_busy(h->conns, rq->ck);   /* the header is complete */
        *con_cls = rq;
        atomic_fetch_add(&h->m->requests, 1);
        return first_call(rq, url, method);
    }
    if (rq->lingering)
        return linger_step(rq, size);
    if (rq->uploading) {
        if (*size > 0) {
            size_t k = *size < rq->cap - rq->len ? *size : rq->cap - rq->len;
            memcpy(rq->body + SM_UPLOAD_TAG_LEN + rq->len, data, k);
            rq->len += k;
            sm_conn_body_bytes(h->conns, rq->ck, *size);
            *size = 0;
            return MHD_YES;
        }
        sm_conn_busy(h->conns, rq->ck);
        return finish_upload(rq);
    }
    if (rq->waiting)
        return wait_step(rq);
    if (*size > 0) {   /* a body on a route that needs none: discarded, up to --linger-bytes */
        rq->ignored += *size;
        sm_conn_body_bytes(h->conns, rq->ck, *size);
        *size = 0;
        if (rq->ignored > h->cfg->linger_bytes) {
            SM_LOGI(NULL, "%s: closed after %zu body bytes on a route that takes none "
                    "(--linger-bytes %zu)", rq->path, rq->ignored, h->cfg->linger_bytes);
            return MHD_NO;
        }
        return MHD_YES;
    }
    if (rq->deferred) {
        sm_conn_busy(h->conns, rq->ck);
        return dispatch(rq, url, method);
    }
    return send_problem(rq, SM_PB_INTERNAL, "request in an unexpected state");
}

static void on_completed(void *cls, struct MHD_Connection *c, void **con_cls,
                         enum MHD_RequestTerminationCode toe)
{
    sm_http *h = cls;
    request *rq = *con_cls;
    (void)c;
    if (!rq)
        return;
    if (toe != MHD_REQUEST_TERMINATED_COMPLETED_OK && rq->uploading)
        SM_LOGI(NULL, "upload aborted after %zu of %zu bytes", rq->len, rq->cap);
    sm_conn_idle(h->conns, rq->ck, sm_util_mono());   /* the next request header is due */
    if (rq->reserved)
        atomic_fetch_sub(&h->upload_bytes, rq->reserved);
    if (rq->waiting)
        atomic_fetch_sub(&h->waits, 1);
    if (rq->jwait) {   /* the request ended before the store resumed it */
        sm_js_error e;
        sm_jobstore_wait_end(rq->jwait, NULL, &e);
    }
    sm_free(rq->body);
    sm_free(rq);
    *con_cls = NULL;
}

/* Accept policy: the limits of conns.h (a refused connection is closed at once). */
static enum MHD_Result on_accept(void *cls, const struct sockaddr *addr, socklen_t addrlen)
{
    sm_http *h = cls;
    return sm_conns_admit(h->conns, addr, addrlen) ? MHD_YES : MHD_NO;
}

/* Every connection is listed in h->conns from its start to its end (the socket is still
 * open when CLOSED is notified, so the sweeper may shut it down until then). */
static void on_connection(void *cls, struct MHD_Connection *c, void **socket_context,
                          enum MHD_ConnectionNotificationCode code)
{
    sm_http *h = cls;
    if (code == MHD_CONNECTION_NOTIFY_STARTED) {
        const union MHD_ConnectionInfo *fd = MHD_get_connection_info(
            c, MHD_CONNECTION_INFO_CONNECTION_FD);
        const union MHD_ConnectionInfo *ad = MHD_get_connection_info(
            c, MHD_CONNECTION_INFO_CLIENT_ADDRESS);
        const struct sockaddr *sa = ad ? ad->client_addr : NULL;
        socklen_t len = !sa ? 0 : sa->sa_family == AF_INET6
                        ? (socklen_t)sizeof(struct sockaddr_in6)
                        : (socklen_t)sizeof(struct sockaddr_in);
        *socket_context = sm_conns_open(h->conns, fd ? (int)fd->connect_fd : -1, sa, len,
                                        sm_util_mono());
    } else if (code == MHD_CONNECTION_NOTIFY_CLOSED) {
        sm_conns_close(h->conns, *socket_context);
        *socket_context = NULL;
    }
}

#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wformat-nonliteral"
static void mhd_log(void *cls, const char *fm, va_list ap)
{
    char buf[512];
    (void)cls;
    vsnprintf(buf, sizeof buf, fm, ap);
    SM_LOGW(NULL, "libmicrohttpd: %s", buf);
}
#pragma GCC diagnostic pop

/* A whole PEM file as a NUL-terminated string (at most 1 MiB), or NULL with err set. */
static char *read_pem(const char *path, const char *what, char *err, size_t errn)
{
    FILE *f = fopen(path, "rb");
    char *buf;
    size_t n;
    if (!f) {
        snprintf(err, errn, "cannot open %s '%s'", what, path);
        return NULL;
    }
    buf = sm_malloc_array((size_t)1 << 20, 1);
    n = buf ? fread(buf, 1, ((size_t)1 << 20) - 1, f) : 0;
    fclose(f);
    if (!buf || n == 0) {
        snprintf(err, errn, "cannot read %s '%s'", what, path);
        sm_free(buf);
        return NULL;
    }
    buf[n] = '\0';
    return buf;
}

static void free_secret(char *s)
{
    if (s) {
        volatile char *v = s;
        for (size_t i = 0; s[i]; i++)
            v[i] = 0;   /* the private key does not outlive the daemon in freed memory */
        sm_free(s);
    }
}

sm_status sm_http_start(const sm_config *cfg, sm_jobstore *js, sm_metrics *m, sm_http **out,
                        int *port, char *err, size_t errn)
{
    struct MHD_OptionItem tls[3];
    struct addrinfo hints, *ai = NULL;
    struct sockaddr_storage addr;
    char portstr[16];
    /* poll(), not epoll: with epoll, libmicrohttpd 0.9.75 misses a client's FIN that arrives
     * together with a burst of body bytes (edge-triggered, the socket is not read to EAGAIN),
     * so a client that sends part of an upload and disconnects held its connection and its
     * upload reservation until --conn-timeout (tests/api/faults.sh). poll() sees it at once;
     * with at most 1024 connections over the pool threads its cost is negligible. */
    unsigned flags = MHD_USE_INTERNAL_POLLING_THREAD | MHD_USE_POLL |
                     MHD_ALLOW_SUSPEND_RESUME | MHD_USE_ERROR_LOG;
    long cores = sysconf(_SC_NPROCESSORS_ONLN);
    unsigned pool = cores < 2 ? 2 : cores > 8 ? 8 : (unsigned)cores;
    const union MHD_DaemonInfo *info;
    sm_http *h;
    int rc;
    *out = NULL;
    memset(&hints, 0, sizeof hints);
    hints.ai_family = AF_UNSPEC;
    hints.ai_socktype = SOCK_STREAM;
    hints.ai_flags = AI_PASSIVE | AI_NUMERICSERV;
    snprintf(portstr, sizeof portstr, "%d", cfg->port);
    rc = getaddrinfo(cfg->host, portstr, &hints, &ai);
    if (rc != 0 || !ai) {
        snprintf(err, errn, "cannot resolve --host '%s': %s", cfg->host, gai_strerror(rc));
        if (ai)
            freeaddrinfo(ai);
        return SM_EINVAL;
    }
    memset(&addr, 0, sizeof addr);
    memcpy(&addr, ai->ai_addr, ai->ai_addrlen);
    if (ai->ai_family == AF_INET6)
        flags |= MHD_USE_IPv6;
    freeaddrinfo(ai);
    h = sm_calloc_array(1, sizeof *h);
    if (!h)
        return SM_ENOMEM;
    memset(tls, 0, sizeof tls);
    tls[0].option = tls[1].option = tls[2].option = MHD_OPTION_END;
    if (cfg->tls_cert[0]) {
        h->tls_cert = read_pem(cfg->tls_cert, "--tls-cert", err, errn);
        h->tls_key = h->tls_cert ? read_pem(cfg->tls_key, "--tls-key", err, errn) : NULL;
        if (!h->tls_key) {
            sm_free(h->tls_cert);
            sm_free(h);
            return SM_EIO;
        }
        flags |= MHD_USE_TLS;
        tls[0].option = MHD_OPTION_HTTPS_MEM_CERT;
        tls[0].ptr_value = h->tls_cert;
        tls[1].option = MHD_OPTION_HTTPS_MEM_KEY;
        tls[1].ptr_value = h->tls_key;
    }
    h->cfg = cfg;
    /* Bodies in flight: as many as the queue and the workers can hold. */
    h->upload_cap = cfg->max_upload * (size_t)(cfg->queue + cfg->workers);
    h->js = js;
    h->m = m;
    if (sm_conns_create(cfg, m, 1, &h->conns) != SM_OK) {
        snprintf(err, errn, "cannot start the connection sweeper");
        free_secret(h->tls_key);
        sm_free(h->tls_cert);
        sm_free(h);
        return SM_EINTERNAL;
    }
    /* The library's own limit is divided among the pool threads (NOTES.md): set it well
     * above --max-conns, which on_accept enforces over the whole daemon. */
    h->d = MHD_start_daemon(flags, (uint16_t)cfg->port, on_accept, h, on_request, h,
                            MHD_OPTION_EXTERNAL_LOGGER, mhd_log, h,
                            MHD_OPTION_SOCK_ADDR, (struct sockaddr *)&addr,
                            MHD_OPTION_THREAD_POOL_SIZE, pool,
                            MHD_OPTION_CONNECTION_TIMEOUT, (unsigned)cfg->conn_timeout,
                            MHD_OPTION_CONNECTION_LIMIT, (unsigned)cfg->max_conns * 2 + pool,
                            MHD_OPTION_NOTIFY_COMPLETED, on_completed, h,
                            MHD_OPTION_NOTIFY_CONNECTION, on_connection, h,
                            MHD_OPTION_ARRAY, tls,
                            MHD_OPTION_END);
    if (!h->d) {
        if (h->tls_cert)
            snprintf(err, errn, "cannot listen with TLS on %s:%d (address in use, or the "
                     "certificate and key do not load or do not match)", cfg->host, cfg->port);
        else
            snprintf(err, errn, "cannot listen on %s:%d (address in use or not permitted?)",
                     cfg->host, cfg->port);
        sm_conns_destroy(h->conns);
        free_secret(h->tls_key);
        sm_free(h->tls_cert);
        sm_free(h);
        return SM_EIO;
    }
    info = MHD_get_daemon_info(h->d, MHD_DAEMON_INFO_BIND_PORT);
    *port = info ? (int)info->port : cfg->port;
    *out = h;
    return SM_OK;
}

void sm_http_drain(sm_http *h)
{
    atomic_store(&h->draining, 1);
}

void sm_http_quiesce(sm_http *h)
{
    MHD_socket s = MHD_quiesce_daemon(h->d);
    if (s != MHD_INVALID_SOCKET)
        close(s);
}

size_t sm_http_active(sm_http *h)
{
    return (size_t)atomic_load(&h->sse) + (size_t)atomic_load(&h->downloads) +
           (size_t)atomic_load(&h->waits);
}

void sm_http_stop(sm_http *h)
{
    double until;
    if (!h)
        return;
    MHD_stop_daemon(h->d);
    /* Closing the connections released their result streams; their writer threads stop at
     * the next write and then finalize (which uses h): wait for them. (The Redis store's
     * event streams have writer threads too, counted in sse.) */
    until = sm_util_mono() + 5.0;
    while (atomic_load(&h->downloads) + atomic_load(&h->sse) > 0 && sm_util_mono() < until) {
        struct timespec nap = {0, 10 * 1000 * 1000};
        nanosleep(&nap, NULL);
    }
    if (atomic_load(&h->downloads) + atomic_load(&h->sse) > 0) {
        SM_LOGE(NULL, "%d stream writers still running at exit",
                atomic_load(&h->downloads) + atomic_load(&h->sse));
        return;   /* leave h allocated: the writers still reference it */
    }
    sm_conns_destroy(h->conns);
    free_secret(h->tls_key);
    sm_free(h->tls_cert);
    sm_free(h);
}
