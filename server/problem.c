/* shelld: problem details (see problem.h). */
#include "problem.h"
#include <cJSON.h>
#include <string.h>
#include "../core/alloc.h"

static const struct {
    int status;
    const char *slug, *title;
} table[] = {
#define SM__PB_ROW(name, status, slug, title) {status, slug, title},
    SM_PROBLEM_LIST(SM__PB_ROW)
#undef SM__PB_ROW
};

int sm_problem_status(sm_problem p)
{
    return (unsigned)p < SM_PB_COUNT ? table[p].status : 500;
}

const char *sm_problem_slug(sm_problem p)
{
    return (unsigned)p < SM_PB_COUNT ? table[p].slug : "internal";
}

const char *sm_problem_title(sm_problem p)
{
    return (unsigned)p < SM_PB_COUNT ? table[p].title : "Internal error";
}

char *sm_problem_json(sm_problem p, const char *detail, const char *instance, const char *job)
{
    char type[96];
    cJSON *o = cJSON_CreateObject();
    char *s = NULL, *out = NULL;
    int ok = o != NULL;
    strcpy(type, SM_PROBLEM_TYPE_PREFIX);
    strncat(type, sm_problem_slug(p), sizeof type - strlen(type) - 1);
    ok = ok && cJSON_AddStringToObject(o, "type", type);
    ok = ok && cJSON_AddStringToObject(o, "title", sm_problem_title(p));
    ok = ok && cJSON_AddNumberToObject(o, "status", sm_problem_status(p));
    ok = ok && cJSON_AddStringToObject(o, "detail", detail ? detail : "");
    if (ok && instance)
        ok = cJSON_AddStringToObject(o, "instance", instance) != NULL;
    if (ok && job)
        ok = cJSON_AddStringToObject(o, "job", job) != NULL;
    if (ok)
        s = cJSON_PrintUnformatted(o);
    cJSON_Delete(o);
    if (s) {
        size_t n = strlen(s) + 1;
        out = sm_malloc_array(n, 1);
        if (out)
            memcpy(out, s, n);
        cJSON_free(s);
    }
    return out;
}
