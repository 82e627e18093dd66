/* Tests of proto/params.c: JSON and text parameters, ranges, messages naming the field. */
#include <cJSON.h>
#include <string.h>
#include "check.h"
#include "core/alloc.h"
#include "proto/params.h"

static sm_status from_json(const char *s, sm_params *p, sm_tet_format *f, sm_report *r)
{
    sm_params_default(p);
    *f = SM_TET_MSH;
    sm_report_init(r);
    return sm_params_from_json(s, strlen(s), p, f, r);
}

static void json_sets_every_field(void)
{
    sm_params p;
    sm_tet_format f;
    sm_report r;
    const char *s = "{\"method\":\"sdf\",\"resolution\":96,\"rho\":-0.5,\"layers\":3,"
                    "\"spacing\":\"geometric\",\"ratio\":2.5,\"max_length\":0.25,\"weld_tol\":0,"
                    "\"diag_samples\":64,\"slope\":0,\"repair\":false,\"allow_open\":true,\"format\":\"vtu\"}";
    CHECK_EQ(from_json(s, &p, &f, &r), SM_OK);
    CHECK_STR(r.error, "");
    CHECK_EQ(p.method, SM_METHOD_SDF);
    CHECK_EQ(p.resolution, 96);
    CHECK_NEAR(p.rho, -0.5, 0);
    CHECK_EQ(p.layers, 3);
    CHECK_EQ(p.spacing, SM_SPACING_GEOMETRIC);
    CHECK_NEAR(p.ratio, 2.5, 0);
    CHECK_NEAR(p.max_length, 0.25, 0);
    CHECK_NEAR(p.weld_tol, 0, 0);
    CHECK_EQ(p.diag_samples, 64);
    CHECK_NEAR(p.slope, 0, 0);
    CHECK_EQ(p.fix_overlaps, 0);
    CHECK_EQ(p.repair.allow_open, 1);
    CHECK_EQ(f, SM_TET_VTU);
    CHECK_EQ(sm_params_check(&p, &r), SM_OK);
    CHECK_EQ(sm_params_validate(&p, &r), SM_OK);
}

static void empty_object_keeps_defaults(void)
{
    sm_params p, d;
    sm_tet_format f;
    sm_report r;
    CHECK_EQ(from_json(" { } \n", &p, &f, &r), SM_OK);
    sm_params_default(&d);
    CHECK(memcmp(&p, &d, sizeof p) == 0);
    CHECK_EQ(f, SM_TET_MSH);
}

static void out_of_range_names_field_and_range(void)
{
    sm_params p;
    sm_tet_format f;
    sm_report r;
    CHECK_EQ(from_json("{\"resolution\":4}", &p, &f, &r), SM_EINVAL);
    CHECK_STR(r.error, "parameter 'resolution' must be an integer in 8..512 (got 4)");
    CHECK_EQ(from_json("{\"resolution\":96.5}", &p, &f, &r), SM_EINVAL);
    CHECK(strstr(r.error, "'resolution'") && strstr(r.error, "96.5"));
    CHECK_EQ(from_json("{\"rho\":1}", &p, &f, &r), SM_EINVAL);
    CHECK_STR(r.error, "parameter 'rho' must be a number in (-1, 1) (got 1)");
    CHECK_EQ(from_json("{\"max_length\":0}", &p, &f, &r), SM_EINVAL);
    CHECK_STR(r.error, "parameter 'max_length' must be a number in (0, 1] (got 0)");
    CHECK_EQ(from_json("{\"max_length\":1}", &p, &f, &r), SM_OK);
    CHECK_EQ(from_json("{\"layers\":65}", &p, &f, &r), SM_EINVAL);
    CHECK(strstr(r.error, "1..64") != NULL);
    CHECK_EQ(from_json("{\"weld_tol\":4.5}", &p, &f, &r), SM_EINVAL);
    CHECK(strstr(r.error, "[0, 4]") != NULL);
    CHECK_EQ(from_json("{\"diag_samples\":8}", &p, &f, &r), SM_EINVAL);
    CHECK(strstr(r.error, "16..1024") != NULL);
    CHECK_EQ(from_json("{\"ratio\":0.01}", &p, &f, &r), SM_EINVAL);
    CHECK(strstr(r.error, "(0.01, 100)") != NULL);
    CHECK_EQ(from_json("{\"resolution\":1e999}", &p, &f, &r), SM_EINVAL);
    CHECK_EQ(from_json("{\"slope\":101}", &p, &f, &r), SM_EINVAL);
    CHECK_STR(r.error, "parameter 'slope' must be a number in [0, 100] (got 101)");
}

static void wrong_types_and_words(void)
{
    sm_params p;
    sm_tet_format f;
    sm_report r;
    CHECK_EQ(from_json("{\"layers\":\"3\"}", &p, &f, &r), SM_EINVAL);
    CHECK_STR(r.error, "parameter 'layers' must be an integer in 1..64 or \"auto\" (got a string)");
    CHECK_EQ(from_json("{\"method\":\"voronoi\"}", &p, &f, &r), SM_EINVAL);
    CHECK_STR(r.error, "parameter 'method' must be one of \"sdf\", \"aof\", \"junctions\", "
                       "\"force\", \"potential\" (got \"voronoi\")");
    CHECK_EQ(from_json("{\"spacing\":null}", &p, &f, &r), SM_EINVAL);
    CHECK(strstr(r.error, "(got null)") != NULL);
    CHECK_EQ(from_json("{\"repair\":1}", &p, &f, &r), SM_EINVAL);
    CHECK_STR(r.error, "parameter 'repair' must be true or false (got a number)");
    CHECK_EQ(from_json("{\"format\":\"obj\"}", &p, &f, &r), SM_EINVAL);
    CHECK(strstr(r.error, "\"msh-ascii\"") != NULL);
    CHECK_EQ(from_json("{\"resolution\":[96]}", &p, &f, &r), SM_EINVAL);
    CHECK(strstr(r.error, "an array") != NULL);
}

static void unknown_duplicate_and_cli_only_keys(void)
{
    sm_params p;
    sm_tet_format f;
    sm_report r;
    CHECK_EQ(from_json("{\"layers\":2,\"colour\":1}", &p, &f, &r), SM_EINVAL);
    CHECK(strncmp(r.error, "unknown parameter 'colour' (known: method,", 41) == 0);
    CHECK_EQ(from_json("{\"layers\":2,\"layers\":3}", &p, &f, &r), SM_EINVAL);
    CHECK_STR(r.error, "parameter 'layers' is given twice");
    CHECK_EQ(from_json("{\"threads\":2}", &p, &f, &r), SM_EINVAL);
    CHECK(strstr(r.error, "unknown parameter 'threads'") != NULL);
    /* Without an output format the key "format" is unknown too. */
    sm_params_default(&p);
    sm_report_init(&r);
    CHECK_EQ(sm_params_from_json("{\"format\":\"vtu\"}", 16, &p, NULL, &r), SM_EINVAL);
    CHECK(strstr(r.error, "unknown parameter 'format'") != NULL);
}

static void malformed_json_is_eparse_with_offset(void)
{
    sm_params p;
    sm_tet_format f;
    sm_report r;
    CHECK_EQ(from_json("{\"layers\":2,", &p, &f, &r), SM_EPARSE);
    CHECK(strncmp(r.error, "params: malformed JSON at byte ", 31) == 0);
    CHECK_EQ(from_json("[1,2]", &p, &f, &r), SM_EPARSE);
    CHECK_STR(r.error, "params: expected a JSON object");
    CHECK_EQ(from_json("{} {}", &p, &f, &r), SM_EPARSE);
    CHECK_STR(r.error, "params: malformed JSON at byte 3");
    CHECK_EQ(from_json("", &p, &f, &r), SM_EPARSE);
    /* Not NUL-terminated: only n bytes are read. */
    sm_params_default(&p);
    sm_report_init(&r);
    CHECK_EQ(sm_params_from_json("{\"layers\":2}GARBAGE", 12, &p, &f, &r), SM_OK);
    CHECK_EQ(p.layers, 2);
}

static void text_form(void)
{
    sm_params p;
    sm_tet_format f = SM_TET_MSH;
    sm_report r;
    sm_params_default(&p);
    sm_report_init(&r);
    CHECK_EQ(sm_params_set(&p, &f, "resolution", "1e2", &r), SM_OK);
    CHECK_EQ(p.resolution, 100);
    CHECK_EQ(sm_params_set(&p, &f, "rho", "0.25", &r), SM_OK);
    CHECK_NEAR(p.rho, 0.25, 0);
    CHECK_EQ(sm_params_set(&p, &f, "repair", "false", &r), SM_OK);
    CHECK_EQ(p.fix_overlaps, 0);
    CHECK_EQ(sm_params_set(&p, &f, "allow_open", "1", &r), SM_OK);
    CHECK_EQ(p.repair.allow_open, 1);
    CHECK_EQ(sm_params_set(&p, &f, "threads", "4", &r), SM_OK);
    CHECK_EQ(p.threads, 4);
    CHECK_EQ(sm_params_set(&p, &f, "format", "msh-ascii", &r), SM_OK);
    CHECK_EQ(f, SM_TET_MSH_ASCII);
    CHECK_EQ(sm_params_set(&p, &f, "layers", "12abc", &r), SM_EINVAL);
    CHECK_STR(r.error, "parameter 'layers' must be an integer in 1..64 or \"auto\" (got \"12abc\")");
    sm_report_init(&r);
    CHECK_EQ(sm_params_set(&p, &f, "layers", "auto", &r), SM_OK);
    CHECK_EQ(p.layers, 0);
    CHECK_EQ(sm_params_check(&p, &r), SM_OK);
    CHECK_EQ(sm_params_from_json("{\"layers\":\"auto\"}", 17, &p, &f, &r), SM_OK);
    CHECK_EQ(p.layers, 0);
    CHECK_EQ(sm_params_from_json("{\"layers\":\"many\"}", 17, &p, &f, &r), SM_EINVAL);
    sm_report_init(&r);
    CHECK_EQ(sm_params_set(&p, &f, "layers", "0", &r), SM_EINVAL);
    sm_report_init(&r);
    CHECK_EQ(sm_params_set(&p, &f, "layers", "", &r), SM_EINVAL);
    sm_report_init(&r);
    CHECK_EQ(sm_params_set(&p, &f, "rho", "nan", &r), SM_EINVAL);
    sm_report_init(&r);
    CHECK_EQ(sm_params_set(&p, &f, "repair", "yes", &r), SM_EINVAL);
    CHECK_STR(r.error, "parameter 'repair' must be true or false (got \"yes\")");
    sm_report_init(&r);
    CHECK_EQ(sm_params_set(&p, NULL, "format", "vtu", &r), SM_EINVAL);
    CHECK_EQ(f, SM_TET_MSH_ASCII);
}

static void json_round_trip(void)
{
    sm_params p, q;
    sm_tet_format f = SM_TET_VTK, g = SM_TET_MSH;
    sm_report r;
    char *s = NULL;
    sm_params_default(&p);
    p.resolution = 200;
    p.layers = 5;
    p.rho = 0.1 + 0.2;   /* not exactly representable: must survive the round trip */
    p.spacing = SM_SPACING_GEOMETRIC;
    p.fix_overlaps = 0;
    REQUIRE(sm_params_to_json(&p, f, &s) == SM_OK);
    sm_params_default(&q);
    sm_report_init(&r);
    CHECK_EQ(sm_params_from_json(s, strlen(s), &q, &g, &r), SM_OK);
    CHECK_EQ(q.resolution, 200);
    CHECK_EQ(q.layers, 5);
    CHECK(q.rho == p.rho);
    CHECK_EQ(q.spacing, SM_SPACING_GEOMETRIC);
    CHECK_EQ(q.fix_overlaps, 0);
    CHECK_EQ(g, SM_TET_VTK);
    CHECK(strstr(s, "\"format\":\"vtk\"") != NULL);
    sm_free(s);
    REQUIRE(sm_params_to_json(&p, SM_TET_UNKNOWN, &s) == SM_OK);
    CHECK(strstr(s, "format") == NULL);
    sm_free(s);
}

static void check_catches_bad_structs(void)
{
    sm_params p;
    sm_report r;
    sm_params_default(&p);
    sm_report_init(&r);
    CHECK_EQ(sm_params_check(&p, &r), SM_OK);
    p.layers = 0; /* auto */
    CHECK_EQ(sm_params_check(&p, &r), SM_OK);
    p.layers = -1;
    CHECK_EQ(sm_params_check(&p, &r), SM_EINVAL);
    CHECK_STR(r.error, "parameter 'layers' must be an integer in 1..64 or \"auto\" (got -1)");
    sm_params_default(&p);
    sm_report_init(&r);
    p.spacing = (sm_spacing)7;
    CHECK_EQ(sm_params_check(&p, &r), SM_EINVAL);
    CHECK(strstr(r.error, "'spacing'") != NULL);
}

static void format_names_agree_with_writers(void)
{
    static const char *const names[] = {"msh", "msh-ascii", "vtu", "vtk", "mesh", "node", "ele"};
    for (size_t i = 0; i < 7; i++) {
        sm_tet_format f = sm_tet_format_from_name(names[i]);
        CHECK(f != SM_TET_UNKNOWN);
        CHECK_STR(sm__tet_format_name(f), names[i]);
    }
    CHECK_STR(sm__tet_format_name(SM_TET_UNKNOWN), "unknown");
}

static void help_lists_every_json_name(void)
{
    const char *h = sm_params_help();
    static const char *const names[] = {"method", "resolution", "rho", "layers", "spacing",
                                        "ratio", "max_length", "weld_tol", "diag_samples",
                                        "slope", "repair", "allow_open", "format"};
    for (size_t i = 0; i < sizeof names / sizeof names[0]; i++)
        CHECK(strstr(h, names[i]) != NULL);
}

/* The table as JSON (shellmesh --params-json): every parameter, ranges as the checks apply
 * them, defaults as sm_params_default() sets them. */
static void table_json_describes_the_checks(void)
{
    char *js = NULL;
    cJSON *t, *e;
    int n = 0, seen = 0;
    CHECK_EQ(sm_params_table_json(&js), SM_OK);
    t = js ? cJSON_Parse(js) : NULL;
    CHECK(cJSON_IsArray(t));
    cJSON_ArrayForEach(e, t) {
        const char *name = cJSON_GetStringValue(cJSON_GetObjectItem(e, "name"));
        n++;
        if (name && strcmp(name, "rho") == 0) {
            seen++;
            CHECK_NEAR(cJSON_GetNumberValue(cJSON_GetObjectItem(e, "exclusiveMinimum")), -1, 0);
            CHECK_NEAR(cJSON_GetNumberValue(cJSON_GetObjectItem(e, "exclusiveMaximum")), 1, 0);
            CHECK_NEAR(cJSON_GetNumberValue(cJSON_GetObjectItem(e, "default")), 0.9, 0);
        } else if (name && strcmp(name, "layers") == 0) {
            seen++;
            CHECK_NEAR(cJSON_GetNumberValue(cJSON_GetObjectItem(e, "maximum")), 64, 0);
            CHECK_STR(cJSON_GetStringValue(cJSON_GetArrayItem(cJSON_GetObjectItem(e, "enum"), 0)),
                      "auto");
        } else if (name && strcmp(name, "threads") == 0) {
            seen++;
            CHECK(cJSON_IsFalse(cJSON_GetObjectItem(e, "json")));
        } else if (name && strcmp(name, "trace_end") == 0) {
            seen++;
            CHECK_STR(cJSON_GetStringValue(cJSON_GetObjectItem(e, "default")), "auto");
            CHECK_EQ(cJSON_GetArraySize(cJSON_GetObjectItem(e, "enum")), 3);
        }
    }
    CHECK_EQ(seen, 4);
    CHECK_EQ(n, 38);
    cJSON_Delete(t);
    sm_free(js);
}

/* The AOF method's parameters (core/aof.h): JSON and text forms, ranges, words. */
static void aof_parameters(void)
{
    sm_params p;
    sm_tet_format f = SM_TET_MSH;
    sm_report r;
    char *js = NULL;
    const char *s = "{\"method\":\"aof\",\"delta\":0.25,\"jump\":3,\"gap\":0.5,"
                    "\"medial\":\"ignore\",\"correction\":\"linear\"}";
    CHECK_EQ(from_json(s, &p, &f, &r), SM_OK);
    CHECK_EQ(p.method, SM_METHOD_AOF);
    CHECK_NEAR(p.delta, 0.25, 0);
    CHECK_NEAR(p.jump, 3, 0);
    CHECK_NEAR(p.gap, 0.5, 0);
    CHECK_EQ(p.medial, SM_MEDIAL_IGNORE);
    CHECK_EQ(p.correction, SM_CORRECTION_LINEAR);
    CHECK_EQ(sm_params_validate(&p, &r), SM_OK);
    CHECK_EQ(sm_params_to_json(&p, SM_TET_UNKNOWN, &js), SM_OK);
    CHECK(js && strstr(js, "\"medial\":\"ignore\"") && strstr(js, "\"correction\":\"linear\"") &&
          strstr(js, "\"gap\":0.5") && strstr(js, "\"method\":\"aof\""));
    sm_free(js);
    sm_params_default(&p);
    CHECK_EQ(p.medial, SM_MEDIAL_FILL);
    CHECK_EQ(p.correction, SM_CORRECTION_BINARY);
    CHECK_EQ(p.unfold, 1);
    CHECK_NEAR(p.delta, 0.1, 0);
    CHECK_NEAR(p.gap, 0.1, 0);
    CHECK_EQ(sm_params_set(&p, NULL, "medial", "trace", &r), SM_OK);
    CHECK_EQ(p.medial, SM_MEDIAL_TRACE);
    CHECK_EQ(sm_params_set(&p, NULL, "unfold", "false", &r), SM_OK);
    CHECK_EQ(p.unfold, 0);
    CHECK_EQ(sm_params_set(&p, NULL, "correction", "none", &r), SM_OK);
    CHECK_EQ(p.correction, SM_CORRECTION_NONE);
    sm_report_init(&r);
    CHECK_EQ(sm_params_set(&p, NULL, "medial", "skip", &r), SM_EINVAL);
    CHECK_STR(r.error, "parameter 'medial' must be one of \"fill\", \"trace\", \"ignore\" (got \"skip\")");
    sm_report_init(&r);
    CHECK_EQ(sm_params_set(&p, NULL, "correction", "ternary", &r), SM_EINVAL);
    CHECK(strstr(r.error, "\"binary\", \"linear\", \"none\"") != NULL);
    CHECK_EQ(from_json("{\"delta\":0}", &p, &f, &r), SM_EINVAL);
    CHECK_STR(r.error, "parameter 'delta' must be a number in (0, 1) (got 0)");
    CHECK_EQ(from_json("{\"jump\":100.5}", &p, &f, &r), SM_EINVAL);
    CHECK_STR(r.error, "parameter 'jump' must be a number in (0, 100] (got 100.5)");
    CHECK_EQ(from_json("{\"gap\":-1}", &p, &f, &r), SM_EINVAL);
    CHECK_STR(r.error, "parameter 'gap' must be a number in [0, 4] (got -1)");
    CHECK_EQ(from_json("{\"medial\":1}", &p, &f, &r), SM_EINVAL);
    CHECK(strstr(r.error, "'medial'") && strstr(r.error, "a number"));
    sm_params_default(&p);
    p.medial = (sm_medial_mode)7;
    sm_report_init(&r);
    CHECK_EQ(sm_params_check(&p, &r), SM_EINVAL);
    CHECK(strstr(r.error, "'medial'") != NULL);
    CHECK_EQ(sm_params_validate(&p, &r), SM_EINVAL);
}

/* Pre-processing parameters (core/preprocess.h). */
static void preprocess_parameters(void)
{
    sm_params p;
    sm_tet_format f = SM_TET_MSH;
    sm_report r;
    const char *s = "{\"preprocess\":true,\"split_area\":0.01,\"flip_angle\":0.5,"
                    "\"preprocess_rounds\":3}";
    CHECK_EQ(from_json(s, &p, &f, &r), SM_OK);
    CHECK_EQ(p.preprocess, 1);
    CHECK_NEAR(p.split_area, 0.01, 0);
    CHECK_NEAR(p.flip_angle, 0.5, 0);
    CHECK_EQ(p.preprocess_rounds, 3);
    CHECK_EQ(sm_params_validate(&p, &r), SM_OK);
    sm_params_default(&p);
    CHECK_EQ(p.preprocess, 0);
    CHECK_NEAR(p.split_area, 0.001, 0);
    CHECK_NEAR(p.flip_angle, 0.001, 0);
    CHECK_EQ(p.preprocess_rounds, 2);
    CHECK_EQ(from_json("{\"split_area\":0}", &p, &f, &r), SM_EINVAL);
    CHECK_STR(r.error, "parameter 'split_area' must be a number in (0, 1] (got 0)");
    CHECK_EQ(from_json("{\"flip_angle\":11}", &p, &f, &r), SM_EINVAL);
    CHECK_STR(r.error, "parameter 'flip_angle' must be a number in [0, 10] (got 11)");
    CHECK_EQ(from_json("{\"preprocess_rounds\":0}", &p, &f, &r), SM_EINVAL);
    CHECK_STR(r.error, "parameter 'preprocess_rounds' must be an integer in 1..8 (got 0)");
    CHECK_EQ(from_json("{\"preprocess\":1}", &p, &f, &r), SM_EINVAL);
    sm_params_default(&p);
    sm_report_init(&r);
    CHECK_EQ(sm_params_set(&p, NULL, "preprocess", "true", &r), SM_OK);
    CHECK_EQ(p.preprocess, 1);
}

static void force_parameters(void)
{
    sm_params p;
    sm_tet_format f = SM_TET_MSH;
    sm_report r;
    char *js = NULL;
    const char *s = "{\"method\":\"force\",\"smooth\":20,\"stop_grad\":0.01,"
                    "\"stop_at_junction\":false,\"merge_tol\":2}";
    sm_params_default(&p);
    CHECK_EQ(p.method, SM_METHOD_FORCE);   /* the default method */
    CHECK_EQ(p.smooth, 50);
    CHECK_NEAR(p.stop_grad, 1e-3, 0);
    CHECK_EQ(p.stop_at_junction, 1);
    CHECK_NEAR(p.merge_tol, 0.5, 0);
    CHECK_EQ(from_json(s, &p, &f, &r), SM_OK);
    CHECK_EQ(p.method, SM_METHOD_FORCE);
    CHECK_EQ(p.smooth, 20);
    CHECK_NEAR(p.stop_grad, 0.01, 0);
    CHECK_EQ(p.stop_at_junction, 0);
    CHECK_NEAR(p.merge_tol, 2, 0);
    CHECK_EQ(sm_params_validate(&p, &r), SM_OK);
    CHECK_EQ(sm_params_to_json(&p, SM_TET_UNKNOWN, &js), SM_OK);
    CHECK(js && strstr(js, "\"smooth\":20") && strstr(js, "\"stop_at_junction\":false") &&
          strstr(js, "\"merge_tol\":2") && strstr(js, "\"method\":\"force\""));
    sm_free(js);
    CHECK_EQ(from_json("{\"smooth\":401}", &p, &f, &r), SM_EINVAL);
    CHECK(strstr(r.error, "smooth") != NULL);
    CHECK_EQ(from_json("{\"stop_grad\":1}", &p, &f, &r), SM_EINVAL);
    CHECK(strstr(r.error, "stop_grad") != NULL);
    CHECK_EQ(from_json("{\"merge_tol\":0}", &p, &f, &r), SM_EINVAL);
    CHECK(strstr(r.error, "merge_tol") != NULL);
}

static void potential_parameters(void)
{
    sm_params p;
    sm_tet_format f = SM_TET_MSH;
    sm_report r;
    char *json = NULL;
    const char *s = "{\"method\":\"potential\",\"exponent\":2,\"sphere_level\":1,"
                    "\"step\":1.5,\"adaptive\":false,\"junction_tol\":0,"
                    "\"trace_end\":\"junction\",\"postprocess\":false,\"end_smooth\":3}";
    sm_params_default(&p);
    CHECK_EQ(p.end_smooth, 10);
    CHECK_EQ(p.exponent, 1);
    CHECK_EQ(p.sphere_level, 2);
    CHECK_NEAR(p.step, 0.5, 0);
    CHECK_EQ(p.adaptive, 1);
    CHECK_NEAR(p.junction_tol, 1.0, 0);
    CHECK_EQ(p.critical, 2);
    CHECK_EQ(p.postprocess, 1);
    CHECK_EQ(from_json(s, &p, &f, &r), SM_OK);
    CHECK_EQ(p.method, SM_METHOD_POTENTIAL);
    CHECK_EQ(p.exponent, 2);
    CHECK_EQ(p.sphere_level, 1);
    CHECK_NEAR(p.step, 1.5, 0);
    CHECK_EQ(p.adaptive, 0);
    CHECK_NEAR(p.junction_tol, 0.0, 0);
    CHECK_EQ(p.critical, 0);
    CHECK_EQ(p.postprocess, 0);
    CHECK_EQ(p.end_smooth, 3);
    CHECK_EQ(sm_params_validate(&p, &r), SM_OK);
    REQUIRE(sm_params_to_json(&p, SM_TET_UNKNOWN, &json) == SM_OK);
    CHECK(strstr(json, "\"method\":\"potential\"") != NULL);
    CHECK(strstr(json, "\"trace_end\":\"junction\"") != NULL);
    CHECK(strstr(json, "\"sphere_level\":1") != NULL);
    CHECK(strstr(json, "\"end_smooth\":3") != NULL);
    sm_free(json);
    CHECK_EQ(from_json("{\"end_smooth\":101}", &p, &f, &r), SM_EINVAL);
    CHECK_STR(r.error, "parameter 'end_smooth' must be an integer in 0..100 (got 101)");
    CHECK_EQ(from_json("{\"end_smooth\":2.5}", &p, &f, &r), SM_EINVAL);
    CHECK_EQ(from_json("{\"step\":0}", &p, &f, &r), SM_EINVAL);
    CHECK_STR(r.error, "parameter 'step' must be a number in (0, 8] (got 0)");
    CHECK_EQ(from_json("{\"sphere_level\":6}", &p, &f, &r), SM_EINVAL);
    CHECK_STR(r.error, "parameter 'sphere_level' must be an integer in 0..5 (got 6)");
    CHECK_EQ(from_json("{\"trace_end\":\"end\"}", &p, &f, &r), SM_EINVAL);
    CHECK_STR(r.error, "parameter 'trace_end' must be one of \"auto\", \"junction\", \"critical\" "
                       "(got \"end\")");
    sm_params_default(&p);
    sm_report_init(&r);
    CHECK_EQ(sm_params_set(&p, NULL, "trace_end", "critical", &r), SM_OK);
    CHECK_EQ(p.critical, 1);
    CHECK_EQ(sm_params_set(&p, NULL, "trace_end", "auto", &r), SM_OK);
    CHECK_EQ(p.critical, 2);
    p.critical = 3;
    CHECK_EQ(sm_params_validate(&p, &r), SM_EINVAL);
}

TEST_MAIN("params", T(json_sets_every_field), T(empty_object_keeps_defaults),
          T(out_of_range_names_field_and_range), T(wrong_types_and_words),
          T(unknown_duplicate_and_cli_only_keys), T(malformed_json_is_eparse_with_offset),
          T(text_form), T(json_round_trip), T(check_catches_bad_structs),
          T(format_names_agree_with_writers), T(help_lists_every_json_name),
          T(table_json_describes_the_checks),
          T(aof_parameters), T(preprocess_parameters), T(force_parameters),
          T(potential_parameters))
