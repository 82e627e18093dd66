/* Tests of proto/diag_json.c: every key, nested objects, null for non-finite numbers. */
#include <cJSON.h>
#include <math.h>
#include <string.h>
#include "check.h"
#include "core/alloc.h"
#include "proto/diag_json.h"
#include "proto/params.h"

static void fill(sm_result *res)
{
    sm_diag *d = &res->diag;
    memset(res, 0, sizeof *res);
    d->surface_vertices = 1839;
    d->surface_triangles = 3674;
    d->points = 3634;
    d->tets = 10907;
    d->layers = 2;
    d->tets_per_layer[0] = 6000;
    d->tets_per_layer[1] = 4907;
    d->inverted_tets = 0;
    d->surface_volume = 194.288;
    d->tet_volume = 163.25;
    d->fill = 0.84;
    d->overlap = 0.001;
    d->void_share = 0.16;
    d->min_dihedral_deg = 0.5;
    d->mean_dihedral_deg = 60;
    d->max_dihedral_deg = 179;
    d->dihedral_hist[0] = 3;
    d->dihedral_hist[17] = 9;
    d->min_radius_ratio = NAN;
    d->mean_radius_ratio = 0.4;
    d->radius_ratio_below_01 = 12;
    d->min_extrusion = 0;
    d->mean_extrusion = 0.7;
    d->max_extrusion = 2.5;
    d->zero_extrusions = 4;
    d->welded_points = 44;
    d->dropped_tets = 167;
    d->welds_undone = 3;
    d->weld_orders = 21;
    d->boundary_faces_missing = 0;
    d->samples_inside = 123456;
    d->sample_spacing = 0.05;
    d->fill_error_bound = 0.003;
    d->repair_enabled = 1;
    d->repair_rounds = 2;
    d->crossings_initial = 10;
    d->shrink_rounds = 9;
    d->flattened = 5;
    d->grow_steps = 4;
    d->sec_collapse = 0.25;
    d->sec_smooth = 0.125;
    d->smoothed = 11;
    d->crossings_final = 0;
    d->nstages = 2;
    strcpy(d->stages[0].name, "sdf");
    d->stages[0].seconds = 0.5;
    strcpy(d->stages[1].name, "shell");
    d->stages[1].seconds = 0.25;
    res->repair.components = 1;
    res->repair.closed = 1;
    res->repair.welded_vertices = 7;
}

static double num(const cJSON *o, const char *k)
{
    const cJSON *it = cJSON_GetObjectItemCaseSensitive(o, k);
    return cJSON_IsNumber(it) ? it->valuedouble : -12345;
}

static void every_key_with_values(void)
{
    sm_result res;
    sm_report rep;
    sm_params p;
    char *s = NULL;
    cJSON *o, *sub;
    static const char *const keys[] = {
        "surface_vertices", "surface_triangles", "points", "tets", "tets_per_layer",
        "inverted_tets", "surface_volume", "tet_volume", "fill", "overlap", "void",
        "min_dihedral_deg", "mean_dihedral_deg", "max_dihedral_deg", "dihedral_histogram",
        "radius_ratio", "extrusion", "weld", "boundary_faces_missing", "sampling", "repair",
        "validation", "warnings", "seconds", "method", "params"};
    fill(&res);
    sm_report_init(&rep);
    sm_report_warn(&rep, "welded_vertices", 7, 12, "welded %d duplicate vertices", 7);
    sm_params_default(&p);
    p.layers = 2;
    REQUIRE(sm_diag_to_json(&res, &rep, &p, SM_TET_VTU, 0, &s) == SM_OK);
    CHECK(strchr(s, '\n') == NULL);
    o = sm__json_parse(s, strlen(s), NULL);
    REQUIRE(o != NULL);
    for (size_t i = 0; i < sizeof keys / sizeof keys[0]; i++) {
        if (!cJSON_GetObjectItemCaseSensitive(o, keys[i]))
            fprintf(stderr, "  missing key %s\n", keys[i]);
        CHECK(cJSON_GetObjectItemCaseSensitive(o, keys[i]) != NULL);
    }
    CHECK_EQ(num(o, "tets"), 10907);
    CHECK_NEAR(num(o, "surface_volume"), 194.288, 0);
    CHECK_NEAR(num(o, "void"), 0.16, 0);
    sub = cJSON_GetObjectItemCaseSensitive(o, "tets_per_layer");
    CHECK_EQ(cJSON_GetArraySize(sub), 2);
    CHECK_EQ(cJSON_GetArrayItem(sub, 1)->valuedouble, 4907);
    sub = cJSON_GetObjectItemCaseSensitive(o, "dihedral_histogram");
    CHECK_EQ(cJSON_GetArraySize(sub), SM_DIAG_HIST_BINS);
    CHECK_EQ(cJSON_GetArrayItem(sub, 17)->valuedouble, 9);
    sub = cJSON_GetObjectItemCaseSensitive(o, "radius_ratio");
    CHECK(cJSON_IsNull(cJSON_GetObjectItemCaseSensitive(sub, "min")));
    CHECK_EQ(num(sub, "below_0_1"), 12);
    sub = cJSON_GetObjectItemCaseSensitive(o, "extrusion");
    CHECK_NEAR(num(sub, "max"), 2.5, 0);
    CHECK_EQ(num(sub, "zero"), 4);
    sub = cJSON_GetObjectItemCaseSensitive(o, "weld");
    CHECK_EQ(num(sub, "merged_points"), 44);
    CHECK_EQ(num(sub, "dropped_tets"), 167);
    CHECK_EQ(num(sub, "undone"), 3);
    CHECK_EQ(num(sub, "orders_changed"), 21);
    sub = cJSON_GetObjectItemCaseSensitive(o, "sampling");
    CHECK_EQ(num(sub, "samples_inside"), 123456);
    CHECK_NEAR(num(sub, "error_bound"), 0.003, 0);
    sub = cJSON_GetObjectItemCaseSensitive(o, "repair");
    CHECK_EQ(num(sub, "welded_vertices"), 7);
    CHECK(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(sub, "closed")));
    sub = cJSON_GetObjectItemCaseSensitive(o, "validation");
    CHECK_EQ(num(sub, "crossings_initial"), 10);
    CHECK_EQ(num(sub, "shrink_rounds"), 9);
    CHECK_EQ(num(sub, "flattened_vertices"), 5);
    CHECK_EQ(num(sub, "growth_steps"), 4);
    CHECK_NEAR(num(cJSON_GetObjectItemCaseSensitive(sub, "seconds"), "collapse"), 0.25, 0);
    CHECK_NEAR(num(cJSON_GetObjectItemCaseSensitive(sub, "seconds"), "smooth"), 0.125, 0);
    CHECK_NEAR(num(sub, "smoothed_points"), 11, 0);
    CHECK_NEAR(num(cJSON_GetObjectItemCaseSensitive(sub, "seconds"), "repair"), 0, 0);
    sub = cJSON_GetObjectItemCaseSensitive(o, "warnings");
    CHECK_EQ(cJSON_GetArraySize(sub), 1);
    CHECK_STR(cJSON_GetObjectItemCaseSensitive(cJSON_GetArrayItem(sub, 0), "code")->valuestring,
              "welded_vertices");
    CHECK_EQ(num(cJSON_GetArrayItem(sub, 0), "first"), 12);
    sub = cJSON_GetObjectItemCaseSensitive(o, "seconds");
    CHECK_NEAR(num(sub, "sdf"), 0.5, 0);
    CHECK_NEAR(num(sub, "total"), 0.75, 1e-12);
    CHECK_STR(cJSON_GetObjectItemCaseSensitive(o, "method")->valuestring, "force"); /* the default method */
    sub = cJSON_GetObjectItemCaseSensitive(o, "params");
    CHECK_EQ(num(sub, "layers"), 2);
    CHECK_STR(cJSON_GetObjectItemCaseSensitive(sub, "format")->valuestring, "vtu");
    cJSON_Delete(o);
    sm_free(s);
}

static void pretty_and_without_params(void)
{
    sm_result res;
    char *s = NULL;
    cJSON *o;
    fill(&res);
    res.diag.layers = 99;   /* clamped to the array size */
    REQUIRE(sm_diag_to_json(&res, NULL, NULL, SM_TET_UNKNOWN, 1, &s) == SM_OK);
    CHECK(strchr(s, '\n') != NULL);
    o = sm__json_parse(s, strlen(s), NULL);
    REQUIRE(o != NULL);
    CHECK(cJSON_GetObjectItemCaseSensitive(o, "method") == NULL);
    CHECK(cJSON_GetObjectItemCaseSensitive(o, "params") == NULL);
    CHECK_EQ(cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(o, "warnings")), 0);
    CHECK_EQ(cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(o, "tets_per_layer")),
             SM_DIAG_MAX_LAYERS);
    cJSON_Delete(o);
    sm_free(s);
}

static void allocation_failures_are_enomem(void)
{
    sm_result res;
    char *s = (char *)1;
    fill(&res);
    sm_alloc_fail_after(1);   /* the final copy fails */
    CHECK_EQ(sm_diag_to_json(&res, NULL, NULL, SM_TET_UNKNOWN, 0, &s), SM_ENOMEM);
    CHECK(s == NULL);
    sm_alloc_fail_after(0);
}

TEST_MAIN("diag_json", T(every_key_with_values), T(pretty_and_without_params),
          T(allocation_failures_are_enomem))
