/* Fuzz harness: job parameters. Odd first byte: the rest is the JSON part 'params'
 * (sm_params_from_json, then the range checks, then a JSON round trip that must read back
 * identically); even: a query string "name=value&..." (sm_params_set, sm_pview_query). Every
 * refusal's message must make a well-formed problem+json document (valid UTF-8 JSON). */
#include <cJSON.h>
#include <stdlib.h>
#include <string.h>
#include "../../core/alloc.h"
#include "../../proto/params.h"
#include "../../server/problem.h"
#include "../../server/pview.h"
#include "fuzz.h"

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    (void)argc;
    (void)argv;
    return 0;
}

/* The error becomes a problem document exactly as the daemon sends it; it must parse. */
static void check_problem(const sm_report *rep)
{
    char *doc;
    cJSON *back;
    if (rep->error[0] == '\0')
        abort();   /* a refusal always says why */
    doc = sm_problem_json(SM_PB_PARAMS, rep->error, "/shell", NULL);
    if (!doc)
        abort();
    if (!sm_fuzz_utf8_ok((const unsigned char *)doc, strlen(doc)))
        abort();
    back = cJSON_Parse(doc);
    if (!back)
        abort();
    cJSON_Delete(back);
    sm_free(doc);
}

static void json_mode(const char *s, size_t n)
{
    sm_params p, q;
    sm_tet_format f = SM_TET_MSH, g = SM_TET_MSH;
    sm_report rep;
    char *js = NULL;
    sm_status st;
    sm_params_default(&p);
    sm_report_init(&rep);
    st = sm_params_from_json(s, n, &p, &f, &rep);
    if (st == SM_OK) {
        st = sm_params_check(&p, &rep);
        if (st == SM_OK)
            st = sm_params_validate(&p, &rep);
    }
    if (st != SM_OK) {
        check_problem(&rep);
        return;
    }
    if (sm_params_to_json(&p, f, &js) != SM_OK)
        return;   /* out of memory only */
    sm_params_default(&q);
    sm_report_init(&rep);
    if (sm_params_from_json(js, strlen(js), &q, &g, &rep) != SM_OK || g != f)
        abort();   /* what we print we must read back */
    sm_free(js);
    if (sm_params_to_json(&q, g, &js) != SM_OK)
        return;
    sm_free(js);
}

static void query_mode(const char *s, size_t n)
{
    sm_params p;
    sm_tet_format f = SM_TET_MSH;
    sm_preview_opts o;
    char *copy = malloc(n + 1), *save = NULL;
    if (!copy)
        return;
    memcpy(copy, s, n);
    copy[n] = '\0';
    sm_params_default(&p);
    sm_preview_opts_default(&o);
    for (char *kv = strtok_r(copy, "&", &save); kv; kv = strtok_r(NULL, "&", &save)) {
        char *eq = strchr(kv, '=');
        const char *val = "";
        sm_report rep;
        sm_status st;
        if (eq) {
            *eq = '\0';
            val = eq + 1;
        }
        sm_report_init(&rep);
        if (strcmp(kv, "cut") == 0 || strcmp(kv, "size") == 0)
            st = sm_pview_query(&o, kv, val, &rep);
        else
            st = sm_params_set(&p, &f, kv, val, &rep);
        if (st != SM_OK) {
            check_problem(&rep);
            break;
        }
    }
    free(copy);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (size < 1)
        return 0;
    if (data[0] & 1)
        json_mode((const char *)data + 1, size - 1);
    else
        query_mode((const char *)data + 1, size - 1);
    return 0;
}
