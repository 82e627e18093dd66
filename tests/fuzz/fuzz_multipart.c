/* Fuzz harness: multipart/form-data as the daemon receives it. The first line is the
 * request's Content-Type, the rest the body: media type test, boundary, parse into at most 8
 * parts. Parts must lie inside the body, and every refusal must make a well-formed
 * problem+json document. */
#include <cJSON.h>
#include <stdlib.h>
#include <string.h>
#include "../../core/alloc.h"
#include "../../server/multipart.h"
#include "../../server/problem.h"
#include "fuzz.h"

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    (void)argc;
    (void)argv;
    return 0;
}

static void check_problem(const sm_report *rep)
{
    char *doc;
    cJSON *back;
    if (rep->error[0] == '\0')
        abort();
    doc = sm_problem_json(SM_PB_MALFORMED_MULTIPART, rep->error, "/shell", NULL);
    if (!doc || !sm_fuzz_utf8_ok((const unsigned char *)doc, strlen(doc)))
        abort();
    back = cJSON_Parse(doc);
    if (!back)
        abort();
    cJSON_Delete(back);
    sm_free(doc);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    const uint8_t *nl = memchr(data, '\n', size < 512 ? size : 512);
    char ct[513], boundary[SM_MP_MAX_BOUNDARY + 1];
    sm_mp_part parts[8];
    size_t clen, np = 0;
    const uint8_t *body;
    size_t n;
    sm_report rep;
    sm_status st;
    if (!nl)
        return 0;
    clen = (size_t)(nl - data);
    memcpy(ct, data, clen);
    ct[clen] = '\0';
    if (memchr(ct, '\0', clen))
        return 0;   /* header values never hold NUL */
    body = nl + 1;
    n = size - clen - 1;
    /* A private copy of exactly n bytes, so reads past the body are caught. */
    uint8_t *copy = malloc(n ? n : 1);
    if (!copy)
        return 0;
    memcpy(copy, body, n);
    if (!sm_multipart_is_form(ct)) {
        free(copy);
        return 0;
    }
    sm_report_init(&rep);
    st = sm_multipart_boundary(ct, boundary, &rep);
    if (st != SM_OK) {
        check_problem(&rep);
        free(copy);
        return 0;
    }
    if (strlen(boundary) == 0 || strlen(boundary) > SM_MP_MAX_BOUNDARY)
        abort();
    sm_report_init(&rep);
    st = sm_multipart_parse(copy, n, boundary, parts, 8, &np, &rep);
    if (st != SM_OK) {
        check_problem(&rep);
    } else {
        if (np > 8)
            abort();
        for (size_t i = 0; i < np; i++) {
            if (parts[i].data < copy || parts[i].data + parts[i].len > copy + n)
                abort();
            if (parts[i].name[0] == '\0')
                abort();
        }
    }
    free(copy);
    return 0;
}
