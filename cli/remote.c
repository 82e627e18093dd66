/* shellmesh CLI: jobs on shelld through libcurl (see remote.h). One job: POST /shell
 * (multipart: the input's bytes with its media type, every parameter as JSON), GET the SSE
 * stream until the final event, GET /jobs/{id}, GET the result (and preview), DELETE the job.
 * Several inputs: o->jobs threads, each running one job at a time. */
#include "cli/remote.h"
#include <cJSON.h>
#include <curl/curl.h>
#include <errno.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>
#include "core/alloc.h"
#include "proto/params.h"
#include "proto/read.h"
#include "proto/upload.h"

#define MAX_SUBMITS 60           /* 503 answers retried after Retry-After, at most */
#define CONNECT_TIMEOUT_MS 5000  /* an unreachable server fails fast */
#define STALL_SECONDS 60         /* an upload or download that stalls this long fails */

int sm_cli_exit_for(sm_status st)
{
    switch (st) {
    case SM_OK: return EXIT_OK;
    case SM_EINVAL: return EXIT_USAGE;
    case SM_EIO: case SM_EPARSE: case SM_EFORMAT: case SM_ELIMIT: return EXIT_INPUT;
    case SM_EEMPTY: case SM_ENONFINITE: case SM_EINDEX: case SM_EDEGENERATE:
    case SM_ENONMANIFOLD: case SM_EOPEN: case SM_ENONORIENTABLE: return EXIT_REFUSED;
    case SM_ECANCELED: return EXIT_CANCELED;
    case SM_EINVALIDSHELL: return EXIT_INVALID;
    default: return EXIT_INTERNAL;
    }
}

/* The local exit status for a problem document of the daemon (server/problem.h): the type,
 * and for a failed job the core status its detail ends with, "... (SM_EOPEN)". */
static int exit_for_problem(const char *slug, const char *detail, unsigned status)
{
    static const char *const usage[] = {"invalid-parameters", "malformed-json", "bad-request",
                                        "malformed-multipart", "unauthorized",
                                        "method-not-allowed", "not-found"};
    static const char *const input[] = {"too-large", "unsupported-media-type",
                                        "length-required"};
    for (size_t i = 0; i < sizeof usage / sizeof usage[0]; i++)
        if (strcmp(slug, usage[i]) == 0)
            return EXIT_USAGE;
    for (size_t i = 0; i < sizeof input / sizeof input[0]; i++)
        if (strcmp(slug, input[i]) == 0)
            return EXIT_INPUT;
    if (strcmp(slug, "invalid-shell") == 0)
        return EXIT_INVALID;
    if (strcmp(slug, "job-canceled") == 0)
        return EXIT_CANCELED;
    if (strcmp(slug, "invalid-mesh") == 0) {
        const char *p = strrchr(detail, '(');
        size_t n = strlen(detail);
        if (p && n > 0 && detail[n - 1] == ')')
            for (int s = 0; s <= (int)SM_EINTERNAL; s++) {
                const char *name = sm_status_name((sm_status)s);
                size_t k = strlen(name);
                if ((size_t)(detail + n - 1 - (p + 1)) == k && strncmp(p + 1, name, k) == 0)
                    return sm_cli_exit_for((sm_status)s);
            }
        return strncmp(detail, "the mesh was refused", 20) == 0 ? EXIT_REFUSED : EXIT_INPUT;
    }
    (void)status;
    return EXIT_INTERNAL;
}

/* ---- one HTTP exchange ------------------------------------------------------------------ */

typedef struct buf {
    char *p;
    size_t n, cap;
} buf;

static int buf_add(buf *b, const char *d, size_t n)
{
    if (b->n + n + 1 > b->cap) {
        size_t cap = b->cap ? b->cap : 4096;
        char *np;
        while (cap < b->n + n + 1)
            cap *= 2;
        np = sm_realloc_array(b->p, cap, 1);
        if (!np)
            return -1;
        b->p = np;
        b->cap = cap;
    }
    memcpy(b->p + b->n, d, n);
    b->n += n;
    b->p[b->n] = '\0';
    return 0;
}

typedef struct client {
    const sm_remote_opts *o;
    const char *input;   /* for messages */
    int single;          /* the only input: progress bar */
    CURL *h;
    char err[CURL_ERROR_SIZE];
    /* the running exchange */
    buf body;
    FILE *out;           /* download target, or NULL to collect into body */
    int sse;             /* parse body as SSE */
    buf line;
    char ev_name[32];
    buf ev_data;
    long last_id;
    int final;           /* a final SSE event arrived */
    int no_cancel;       /* this exchange is not aborted by the cancel flag (the DELETE) */
    buf diag;            /* the data of the "diagnostics" event: numbers as the job wrote them */
} client;

static void client_free(client *c)
{
    curl_easy_cleanup(c->h);
    sm_free(c->body.p);
    sm_free(c->line.p);
    sm_free(c->ev_data.p);
    sm_free(c->diag.p);
}

static size_t on_sse_line(client *c, const char *s, size_t n)
{
    if (n == 0) {   /* dispatch */
        if (strcmp(c->ev_name, "progress") == 0 && c->single && c->o->progress && c->ev_data.p) {
            cJSON *d = sm__json_parse(c->ev_data.p, c->ev_data.n, NULL);
            cJSON *st = cJSON_GetObjectItemCaseSensitive(d, "stage");
            cJSON *fr = cJSON_GetObjectItemCaseSensitive(d, "fraction");
            if (cJSON_IsString(st) && cJSON_IsNumber(fr))
                c->o->progress(c->o->progress_ud, st->valuestring, fr->valuedouble);
            cJSON_Delete(d);
        }
        if (strcmp(c->ev_name, "diagnostics") == 0 && c->ev_data.p) {
            c->diag.n = 0;
            if (buf_add(&c->diag, c->ev_data.p, c->ev_data.n) != 0)
                return 1;
        }
        if (strcmp(c->ev_name, "succeeded") == 0 || strcmp(c->ev_name, "failed") == 0 ||
            strcmp(c->ev_name, "canceled") == 0)
            c->final = 1;
        c->ev_name[0] = '\0';
        c->ev_data.n = 0;
        return 0;
    }
    if (s[0] == ':')
        return 0;
    if (n > 7 && memcmp(s, "event: ", 7) == 0)
        snprintf(c->ev_name, sizeof c->ev_name, "%.*s", (int)(n - 7), s + 7);
    else if (n > 6 && memcmp(s, "data: ", 6) == 0)
        return buf_add(&c->ev_data, s + 6, n - 6) == 0 ? 0 : 1;
    else if (n > 4 && memcmp(s, "id: ", 4) == 0)
        c->last_id = strtol(s + 4, NULL, 10);
    return 0;
}

static size_t on_write(char *d, size_t size, size_t nmemb, void *ud)
{
    client *c = ud;
    size_t n = size * nmemb;
    if (c->out)
        return fwrite(d, 1, n, c->out);
    if (!c->sse)
        return buf_add(&c->body, d, n) == 0 ? n : 0;
    for (size_t i = 0; i < n; i++) {
        if (d[i] == '\n') {
            size_t k = c->line.n;
            if (k > 0 && c->line.p[k - 1] == '\r')
                k--;
            if (on_sse_line(c, c->line.p ? c->line.p : "", k) != 0)
                return 0;
            c->line.n = 0;
        } else if (buf_add(&c->line, d + i, 1) != 0) {
            return 0;
        }
    }
    return n;
}

static int on_xfer(void *ud, curl_off_t dt, curl_off_t dn, curl_off_t ut, curl_off_t un)
{
    client *c = ud;
    (void)dt, (void)dn, (void)ut, (void)un;
    return !c->no_cancel && c->o->cancel && atomic_load(c->o->cancel) ? 1 : 0;
}

typedef struct answer {
    long status;
    CURLcode rc;
    curl_off_t retry_after;
} answer;

/* Performs a request on c->h (method, path relative to the server, optional multipart);
 * the body goes to c->body (or c->out). */
static answer perform(client *c, const char *method, const char *path, curl_mime *mime,
                      const char *last_event_id)
{
    answer a = {0, CURLE_OK, 0};
    struct curl_slist *hd = NULL;
    char url[2048], auth[600], lei[64];
    snprintf(url, sizeof url, "%s%s", c->o->server, path);
    /* a trailing slash on the server URL must not double */
    {
        size_t k = strlen(c->o->server);
        if (k && c->o->server[k - 1] == '/')
            snprintf(url, sizeof url, "%.*s%s", (int)(k - 1), c->o->server, path);
    }
    curl_easy_reset(c->h);
    c->body.n = 0;
    c->err[0] = '\0';
    curl_easy_setopt(c->h, CURLOPT_URL, url);
    curl_easy_setopt(c->h, CURLOPT_NOSIGNAL, 1L);
    curl_easy_setopt(c->h, CURLOPT_ERRORBUFFER, c->err);
    curl_easy_setopt(c->h, CURLOPT_CONNECTTIMEOUT_MS, (long)CONNECT_TIMEOUT_MS);
    /* the event stream is quiet for long stretches (a heartbeat every --heartbeat s):
     * there a vanished server is noticed by TCP keepalive, elsewhere by the stall limit */
    curl_easy_setopt(c->h, CURLOPT_TCP_KEEPALIVE, 1L);
    curl_easy_setopt(c->h, CURLOPT_TCP_KEEPIDLE, 30L);
    curl_easy_setopt(c->h, CURLOPT_TCP_KEEPINTVL, 10L);
    if (!c->sse) {
        curl_easy_setopt(c->h, CURLOPT_LOW_SPEED_LIMIT, 1L);
        curl_easy_setopt(c->h, CURLOPT_LOW_SPEED_TIME, (long)STALL_SECONDS);
    }
    curl_easy_setopt(c->h, CURLOPT_WRITEFUNCTION, on_write);
    curl_easy_setopt(c->h, CURLOPT_WRITEDATA, c);
    curl_easy_setopt(c->h, CURLOPT_NOPROGRESS, 0L);
    curl_easy_setopt(c->h, CURLOPT_XFERINFOFUNCTION, on_xfer);
    curl_easy_setopt(c->h, CURLOPT_XFERINFODATA, c);
    curl_easy_setopt(c->h, CURLOPT_USERAGENT, "shellmesh-cli");
    if (strcmp(method, "GET") != 0 && !mime)
        curl_easy_setopt(c->h, CURLOPT_CUSTOMREQUEST, method);
    if (mime)
        curl_easy_setopt(c->h, CURLOPT_MIMEPOST, mime);
    if (c->o->cacert)
        curl_easy_setopt(c->h, CURLOPT_CAINFO, c->o->cacert);
    if (c->o->token) {
        snprintf(auth, sizeof auth, "Authorization: Bearer %s", c->o->token);
        hd = curl_slist_append(hd, auth);
    }
    if (last_event_id) {
        snprintf(lei, sizeof lei, "Last-Event-ID: %s", last_event_id);
        hd = curl_slist_append(hd, lei);
    }
    if (hd)
        curl_easy_setopt(c->h, CURLOPT_HTTPHEADER, hd);
    a.rc = curl_easy_perform(c->h);
    curl_easy_getinfo(c->h, CURLINFO_RESPONSE_CODE, &a.status);
    curl_easy_getinfo(c->h, CURLINFO_RETRY_AFTER, &a.retry_after);
    curl_slist_free_all(hd);
    return a;
}

static int canceled(const client *c)
{
    return c->o->cancel && atomic_load(c->o->cancel);
}

/* A transport failure: message and exit status. */
static int transport_fail(client *c, const answer *a)
{
    if (a->rc == CURLE_ABORTED_BY_CALLBACK || canceled(c)) {
        fprintf(stderr, "shellmesh: %s: interrupted\n", c->input);
        return EXIT_CANCELED;
    }
    fprintf(stderr, "shellmesh: %s: cannot reach the server %s: %s\n", c->input, c->o->server,
            c->err[0] ? c->err : curl_easy_strerror(a->rc));
    return EXIT_INTERNAL;
}

/* An error answer (problem+json, or anything else): message and exit status. */
static int answer_fail(client *c, const answer *a)
{
    cJSON *d = c->body.p ? sm__json_parse(c->body.p, c->body.n, NULL) : NULL;
    cJSON *ty = cJSON_GetObjectItemCaseSensitive(d, "type");
    cJSON *de = cJSON_GetObjectItemCaseSensitive(d, "detail");
    const char *type = cJSON_IsString(ty) ? ty->valuestring : "";
    const char *detail = cJSON_IsString(de) ? de->valuestring : "";
    const char *slug = strncmp(type, "urn:shellmesh:problem:", 22) == 0 ? type + 22 : "";
    int rc;
    if (detail[0])
        fprintf(stderr, "shellmesh: %s: %s\n", c->input, detail);
    else
        fprintf(stderr, "shellmesh: %s: the server answered HTTP %ld\n", c->input, a->status);
    rc = exit_for_problem(slug, detail, (unsigned)a->status);
    cJSON_Delete(d);
    return rc;
}

static void sleep_ms(long ms)
{
    struct timespec ts = {ms / 1000, (ms % 1000) * 1000000L};
    while (nanosleep(&ts, &ts) != 0 && errno == EINTR) {
    }
}

/* Reads a whole file (malloc'ed). 0 or an exit status with the message printed. */
static int read_input(const char *path, unsigned char **data, size_t *n)
{
    FILE *f = fopen(path, "rb");
    buf b = {0};
    char chunk[65536];
    size_t k;
    *data = NULL;
    *n = 0;
    if (!f) {
        fprintf(stderr, "shellmesh: %s: cannot open '%s': %s\n", path, path, strerror(errno));
        return EXIT_INPUT;
    }
    while ((k = fread(chunk, 1, sizeof chunk, f)) > 0)
        if (buf_add(&b, chunk, k) != 0) {
            fclose(f);
            sm_free(b.p);
            fprintf(stderr, "shellmesh: %s: out of memory\n", path);
            return EXIT_INTERNAL;
        }
    if (ferror(f)) {
        fprintf(stderr, "shellmesh: %s: cannot read '%s': %s\n", path, path, strerror(errno));
        fclose(f);
        sm_free(b.p);
        return EXIT_INPUT;
    }
    fclose(f);
    *data = (unsigned char *)b.p;
    *n = b.n;
    return 0;
}

/* Downloads path (relative to the server) into dst through dst.part. */
static int download(client *c, const char *path, const char *dst)
{
    char tmp[4096];
    answer a;
    snprintf(tmp, sizeof tmp, "%s.part", dst);
    c->out = fopen(tmp, "wb");
    if (!c->out) {
        fprintf(stderr, "shellmesh: %s: %s\n", dst, strerror(errno));
        return EXIT_OUTPUT;
    }
    a = perform(c, "GET", path, NULL, NULL);
    if (fclose(c->out) != 0 && a.rc == CURLE_OK && a.status == 200) {
        c->out = NULL;
        fprintf(stderr, "shellmesh: %s: %s\n", dst, strerror(errno));
        remove(tmp);
        return EXIT_OUTPUT;
    }
    c->out = NULL;
    if (a.rc != CURLE_OK || a.status != 200) {
        int rc;
        if (a.rc == CURLE_OK) {   /* the problem document went to the file: read it back */
            FILE *f = fopen(tmp, "rb");
            char chunk[4096];
            size_t k;
            c->body.n = 0;
            while (f && (k = fread(chunk, 1, sizeof chunk, f)) > 0 && c->body.n < 65536)
                if (buf_add(&c->body, chunk, k) != 0)
                    break;
            if (f)
                fclose(f);
        }
        remove(tmp);
        if (a.rc == CURLE_WRITE_ERROR) {
            fprintf(stderr, "shellmesh: %s: cannot write\n", dst);
            return EXIT_OUTPUT;
        }
        if (a.rc != CURLE_OK)
            return transport_fail(c, &a);
        rc = answer_fail(c, &a);
        return rc == EXIT_OK ? EXIT_INTERNAL : rc;
    }
    if (rename(tmp, dst) != 0) {
        fprintf(stderr, "shellmesh: %s: %s\n", dst, strerror(errno));
        remove(tmp);
        return EXIT_OUTPUT;
    }
    return EXIT_OK;
}

/* Cancels (running) or deletes (finished) the job; also when interrupted. */
static void delete_job(client *c, const char *id)
{
    char path[96];
    snprintf(path, sizeof path, "/jobs/%s", id);
    c->no_cancel = 1;
    (void)perform(c, "DELETE", path, NULL, NULL);
    c->no_cancel = 0;
}

/* 1 if s is a job id: 32 lowercase hexadecimal digits. */
static int is_job_id(const char *s)
{
    size_t i = 0;
    for (; s[i]; i++)
        if (!((s[i] >= '0' && s[i] <= '9') || (s[i] >= 'a' && s[i] <= 'f')))
            return 0;
    return i == 32;
}

static int write_text(const char *path, const char *text)
{
    FILE *f = strcmp(path, "-") == 0 ? stdout : fopen(path, "w");
    if (!f || fputs(text, f) < 0 || fputc('\n', f) < 0 || (f != stdout && fclose(f) != 0)) {
        fprintf(stderr, "shellmesh: %s: %s\n", path, strerror(errno));
        return EXIT_OUTPUT;
    }
    if (f == stdout)
        fflush(stdout);
    return EXIT_OK;
}

static double num(const cJSON *o, const char *k)
{
    const cJSON *v = cJSON_GetObjectItemCaseSensitive(o, k);
    return cJSON_IsNumber(v) ? v->valuedouble : 0;
}

/* After the job succeeded: warnings, outputs, the summary line. */
static int finish(client *c, const sm_remote_item *it, sm_tet_format fmt, const char *id,
                  const cJSON *job)
{
    const cJSON *diag = cJSON_GetObjectItemCaseSensitive(job, "diagnostics");
    const cJSON *w, *q;
    char path[256];
    int rc;
    if (!c->o->quiet)
        cJSON_ArrayForEach(w, cJSON_GetObjectItemCaseSensitive(diag, "warnings")) {
            const cJSON *m = cJSON_GetObjectItemCaseSensitive(w, "message");
            if (cJSON_IsString(m))
                fprintf(stderr, "shellmesh: warning: %s\n", m->valuestring);
        }
    snprintf(path, sizeof path, "/jobs/%s/result?format=%s", id, sm__tet_format_name(fmt));
    rc = download(c, path, it->output);
    if (rc == EXIT_OK && fmt == SM_TET_NODE) {   /* TetGen: the .ele beside the .node */
        char ele[4096];
        const char *dot = strrchr(it->output, '.');
        size_t k = dot ? (size_t)(dot - it->output) : strlen(it->output);
        snprintf(ele, sizeof ele, "%.*s.ele", (int)k, it->output);
        snprintf(path, sizeof path, "/jobs/%s/result?format=ele", id);
        rc = download(c, path, ele);
    }
    if (rc == EXIT_OK && it->preview) {
        size_t k = (size_t)snprintf(path, sizeof path, "/jobs/%s/preview.png", id);
        char sep = '?';
        if (c->o->cut) {
            char *e = curl_easy_escape(c->h, c->o->cut, 0);
            k += (size_t)snprintf(path + k, sizeof path - k, "%ccut=%s", sep, e ? e : "");
            curl_free(e);
            sep = '&';
        }
        if (c->o->preview_size && k < sizeof path)
            snprintf(path + k, sizeof path - k, "%csize=%d", sep, c->o->preview_size);
        rc = download(c, path, it->preview);
    }
    if (rc == EXIT_OK && it->diagnostics) {
        /* the event's text keeps every number bit for bit (cJSON's printer may not) */
        char *txt = c->diag.n ? NULL : cJSON_PrintUnformatted(diag);
        rc = c->diag.n ? write_text(it->diagnostics, c->diag.p)
                       : txt ? write_text(it->diagnostics, txt) : EXIT_INTERNAL;
        cJSON_free(txt);
    }
    if (rc != EXIT_OK || c->o->quiet)
        return rc;
    q = cJSON_GetObjectItemCaseSensitive(diag, "quality");
    fprintf(stderr,
            "shellmesh: %s: %.0f tets, %.0f points, fill %.1f %%, overlap %.2f %%, inverted %.0f, "
            "tets below 1/5/10 deg %.2f/%.2f/%.2f %%, median min dihedral %.1f deg (job %s)\n",
            it->input, num(diag, "tets"), num(diag, "points"), 100.0 * num(diag, "fill"),
            100.0 * num(diag, "overlap"), num(diag, "inverted_tets"),
            100.0 * num(q, "below_1_deg"), 100.0 * num(q, "below_5_deg"),
            100.0 * num(q, "below_10_deg"), num(q, "median_min_dihedral_deg"), id);
    return EXIT_OK;
}

/* Runs one item; returns its exit status. */
static int run_one(client *c, const sm_remote_opts *o, const char *params_json,
                   sm_tet_format fmt, const sm_remote_item *it)
{
    unsigned char *data = NULL;
    size_t n = 0;
    sm_mesh_format mf;
    curl_mime *mime = NULL;
    curl_mimepart *part;
    cJSON *job = NULL;
    char id[64] = "", path[128];
    const char *base;
    answer a;
    int rc, reconnects = 0;
    c->o = o;
    c->input = it->input;
    rc = read_input(it->input, &data, &n);
    if (rc != 0)
        return rc;
    mf = sm_mesh_format_from_name(it->input);
    if (mf == SM_MESH_UNKNOWN)
        mf = sm_mesh_format_sniff(data, n);
    if (mf == SM_MESH_UNKNOWN) {
        fprintf(stderr, "shellmesh: %s: unrecognised mesh format (%zu bytes; expected OBJ, "
                        "OFF, PLY, STL or Draco)\n", it->input, n);
        rc = EXIT_INPUT;
        goto done;
    }
    base = strrchr(it->input, '/');
    base = base ? base + 1 : it->input;
    for (int attempt = 0;; attempt++) {
        /* a fresh form per attempt: a refused one may have been read partly */
        curl_mime_free(mime);
        mime = curl_mime_init(c->h);
        part = curl_mime_addpart(mime);
        curl_mime_name(part, "mesh");
        curl_mime_data(part, (const char *)data, n);
        curl_mime_filename(part, base);
        curl_mime_type(part, sm_upload_media_type(mf));
        part = curl_mime_addpart(mime);
        curl_mime_name(part, "params");
        curl_mime_data(part, params_json, CURL_ZERO_TERMINATED);
        curl_mime_type(part, "application/json");
        a = perform(c, "POST", "/shell", mime, NULL);
        if (a.rc != CURLE_OK) {
            rc = transport_fail(c, &a);
            goto done;
        }
        if (a.status == 503 && attempt < MAX_SUBMITS) {
            long ms = a.retry_after > 0 ? (long)a.retry_after * 1000 : 2000;
            if (ms > 60000)
                ms = 60000;
            if (!o->quiet && attempt == 0)
                fprintf(stderr, "shellmesh: %s: the server is busy (HTTP 503); retrying every "
                                "%ld s\n", it->input, ms / 1000);
            for (long t = 0; t < ms && !canceled(c); t += 100)
                sleep_ms(100);
            if (canceled(c)) {
                fprintf(stderr, "shellmesh: %s: interrupted\n", it->input);
                rc = EXIT_CANCELED;
                goto done;
            }
            continue;
        }
        break;
    }
    sm_free(data);
    data = NULL;
    if (a.status != 202) {
        rc = answer_fail(c, &a);
        if (rc == EXIT_OK)
            rc = EXIT_INTERNAL;
        goto done;
    }
    {
        cJSON *j = sm__json_parse(c->body.p, c->body.n, NULL);
        cJSON *v = cJSON_GetObjectItemCaseSensitive(j, "id");
        if (cJSON_IsString(v))
            snprintf(id, sizeof id, "%s", v->valuestring);
        cJSON_Delete(j);
    }
    if (!is_job_id(id)) {
        fprintf(stderr, "shellmesh: %s: the server's answer has no job id\n", it->input);
        rc = EXIT_INTERNAL;
        goto done;
    }

    /* follow the events to the end (a dropped stream resumes after the last id) */
    c->sse = 1;
    c->diag.n = 0;
    c->last_id = 0;
    c->final = 0;
    c->ev_name[0] = '\0';
    c->ev_data.n = 0;
    snprintf(path, sizeof path, "/jobs/%s/events", id);
    for (;;) {
        char lei[32];
        snprintf(lei, sizeof lei, "%ld", c->last_id);
        c->line.n = 0;
        a = perform(c, "GET", path, NULL, c->last_id > 0 ? lei : NULL);
        if (c->final)
            break;
        if (canceled(c) || a.rc == CURLE_ABORTED_BY_CALLBACK) {
            c->sse = 0;
            delete_job(c, id);
            fprintf(stderr, "shellmesh: %s: interrupted (job %s canceled)\n", it->input, id);
            rc = EXIT_CANCELED;
            goto done;
        }
        if (a.rc == CURLE_OK && a.status != 200) {
            c->sse = 0;
            rc = answer_fail(c, &a);
            goto done;
        }
        if (++reconnects > 5) {
            c->sse = 0;
            rc = a.rc != CURLE_OK ? transport_fail(c, &a) : EXIT_INTERNAL;
            if (a.rc == CURLE_OK)
                fprintf(stderr, "shellmesh: %s: the event stream of job %s ended early\n",
                        it->input, id);
            goto done;
        }
        sleep_ms(200);
    }
    c->sse = 0;
    if (c->single && o->progress && !o->quiet && isatty(STDERR_FILENO))
        fputc('\n', stderr);

    snprintf(path, sizeof path, "/jobs/%s", id);
    a = perform(c, "GET", path, NULL, NULL);
    if (a.rc != CURLE_OK) {
        rc = transport_fail(c, &a);
        goto done;
    }
    if (a.status != 200) {
        rc = answer_fail(c, &a);
        goto done;
    }
    job = sm__json_parse(c->body.p, c->body.n, NULL);
    {
        const cJSON *st = cJSON_GetObjectItemCaseSensitive(job, "status");
        const char *s = cJSON_IsString(st) ? st->valuestring : "";
        if (strcmp(s, "succeeded") != 0) {
            const cJSON *err = cJSON_GetObjectItemCaseSensitive(job, "error");
            const cJSON *ty = cJSON_GetObjectItemCaseSensitive(err, "type");
            const cJSON *de = cJSON_GetObjectItemCaseSensitive(err, "detail");
            const char *type = cJSON_IsString(ty) ? ty->valuestring : "";
            const char *detail = cJSON_IsString(de) ? de->valuestring : "";
            if (strcmp(s, "canceled") == 0) {
                fprintf(stderr, "shellmesh: %s: job %s was canceled on the server\n",
                        it->input, id);
                rc = EXIT_CANCELED;
            } else {
                fprintf(stderr, "shellmesh: %s: %s\n", it->input,
                        detail[0] ? detail : "the job failed");
                rc = exit_for_problem(strncmp(type, "urn:shellmesh:problem:", 22) == 0
                                          ? type + 22 : "", detail, 422);
            }
            delete_job(c, id);
            goto done;
        }
    }
    rc = finish(c, it, fmt, id, job);
    delete_job(c, id);
done:
    cJSON_Delete(job);
    curl_mime_free(mime);
    sm_free(data);
    return rc;
}

/* ---- several inputs --------------------------------------------------------------------- */

typedef struct batch {
    const sm_remote_opts *o;
    const char *params_json;
    sm_tet_format fmt;
    const sm_remote_item *items;
    size_t n;
    int *rcs;
    pthread_mutex_t mu;
    size_t next, done;
} batch;

static void *batch_worker(void *ud)
{
    batch *b = ud;
    client c;
    memset(&c, 0, sizeof c);
    c.h = curl_easy_init();
    for (;;) {
        size_t i;
        int rc;
        pthread_mutex_lock(&b->mu);
        i = b->next < b->n && !(b->o->cancel && atomic_load(b->o->cancel)) ? b->next++ : b->n;
        pthread_mutex_unlock(&b->mu);
        if (i >= b->n)
            break;
        rc = c.h ? run_one(&c, b->o, b->params_json, b->fmt, &b->items[i]) : EXIT_INTERNAL;
        pthread_mutex_lock(&b->mu);
        b->rcs[i] = rc;
        b->done++;
        if (!b->o->quiet)
            fprintf(stderr, "shellmesh: [%zu/%zu] %s -> %s: %s\n", b->done, b->n,
                    b->items[i].input, b->items[i].output, rc == EXIT_OK ? "ok" : "failed");
        pthread_mutex_unlock(&b->mu);
    }
    client_free(&c);
    return NULL;
}

int sm_remote_run(const sm_remote_opts *o, const sm_params *p, sm_tet_format fmt,
                  const sm_remote_item *items, size_t n)
{
    char *params_json = NULL;
    batch b;
    pthread_t th[64];
    int nth, rc = EXIT_OK;
    if (curl_global_init(CURL_GLOBAL_DEFAULT) != CURLE_OK) {
        fprintf(stderr, "shellmesh: cannot initialise libcurl\n");
        return EXIT_INTERNAL;
    }
    /* every parameter, and the format as the job's own (recorded with the job; each
     * download below names its format anyway) */
    if (sm_params_to_json(p, fmt == SM_TET_ELE ? SM_TET_NODE : fmt, &params_json) != SM_OK) {
        curl_global_cleanup();
        return EXIT_INTERNAL;
    }
    memset(&b, 0, sizeof b);
    b.o = o;
    b.params_json = params_json;
    b.fmt = fmt;
    b.items = items;
    b.n = n;
    b.rcs = sm_calloc_array(n ? n : 1, sizeof *b.rcs);
    if (!b.rcs) {
        sm_free(params_json);
        curl_global_cleanup();
        return EXIT_INTERNAL;
    }
    if (n == 1) {   /* one input: on this thread, with the progress bar */
        client c;
        memset(&c, 0, sizeof c);
        c.single = 1;
        c.h = curl_easy_init();
        b.rcs[0] = c.h ? run_one(&c, o, params_json, fmt, &items[0]) : EXIT_INTERNAL;
        client_free(&c);
    } else {
        pthread_mutex_init(&b.mu, NULL);
        nth = o->jobs < 1 ? 1 : o->jobs > 64 ? 64 : o->jobs;
        if ((size_t)nth > n)
            nth = (int)n;
        for (int i = 0; i < nth; i++)
            if (pthread_create(&th[i], NULL, batch_worker, &b) != 0) {
                nth = i;
                break;
            }
        if (nth == 0)
            batch_worker(&b);
        for (int i = 0; i < nth; i++)
            pthread_join(th[i], NULL);
        pthread_mutex_destroy(&b.mu);
    }
    for (size_t i = 0; i < n; i++)
        if (b.rcs[i] != EXIT_OK && rc == EXIT_OK)
            rc = b.rcs[i];
    if (o->cancel && atomic_load(o->cancel))
        rc = EXIT_CANCELED;
    sm_free(b.rcs);
    sm_free(params_json);
    curl_global_cleanup();
    return rc;
}
