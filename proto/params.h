/* shellmesh: request parameters <-> sm_params (core/pipeline.h) and the output format, as
 * JSON objects (daemon, diagnostics) and as name=value strings (query strings, CLI flags).
 * Names: method resolution rho layers spacing ratio max_length weld_tol diag_samples slope
 * repair allow_open delta jump gap medial correction unfold preprocess split_area flip_angle
 * preprocess_rounds format; "threads" only through
 * sm_params_set() (CLI flags, not JSON). */
#ifndef SM_PARAMS_H
#define SM_PARAMS_H
#include <stddef.h>
#include "../core/pipeline.h"
#include "write.h"

struct cJSON;

/* Applies the members of the JSON object json[0..n) on top of *p and *fmt (set defaults
 * first: sm_params_default(), SM_TET_MSH). fmt may be NULL, then "format" is an unknown key.
 * SM_EPARSE: not JSON or not an object (r->error says where).
 * SM_EINVAL: unknown or duplicate key, wrong type, value out of range; r->error names the
 * field and its allowed range. On error *p and *fmt may be partly updated. */
sm_status sm_params_from_json(const char *json, size_t n, sm_params *p, sm_tet_format *fmt,
                              sm_report *r);

/* Sets one parameter from its text form ("resolution", "96"; booleans true/false/1/0); same
 * names, ranges and errors as the JSON form (SM_EINVAL), plus "threads" (0..256). fmt may be
 * NULL as above. */
sm_status sm_params_set(sm_params *p, sm_tet_format *fmt, const char *name, const char *value,
                        sm_report *r);

/* Checks every field this module exposes against its range (SM_EINVAL naming the field). */
sm_status sm_params_check(const sm_params *p, sm_report *r);

/* One line per parameter, "name: allowed values (default)", for --help texts. */
const char *sm_params_help(void);

/* Compact JSON object of the parameters (and "format" unless fmt is SM_TET_UNKNOWN), in a
 * malloc'ed string the caller frees with sm_free(). SM_ENOMEM on failure. */
sm_status sm_params_to_json(const sm_params *p, sm_tet_format fmt, char **out);

/* The parameter table itself, for tooling and the docs test (tests/integration/param_docs.sh):
 * a JSON array, one object per parameter in the table's order, with "name", "kind" ("integer",
 * "number", "boolean" or "enum"), for numbers "minimum"/"exclusiveMinimum" and
 * "maximum"/"exclusiveMaximum" (OpenAPI's names), "enum" (the accepted words; for "layers"
 * the word accepted besides the integers), "json": false for CLI-only ones ("threads") and
 * "default" (sm_params_default(), format msh). Malloc'ed; free with sm_free(). SM_ENOMEM;
 * SM_EINTERNAL if a listed word is one the parser refuses. */
sm_status sm_params_table_json(char **out);

/* Internal, shared with diag_json.c and the daemon: the same object as a cJSON tree (NULL on
 * allocation failure), and cJSON parsing serialised behind one process-wide mutex (cJSON
 * 1.7.15 writes a global error pointer while parsing; see NOTES.md). */
struct cJSON *sm__params_cjson(const sm_params *p, sm_tet_format fmt);
/* A JSON number that reads back bit-identical (shortest of %.15g..%.17g; cJSON's own printer
 * may drop the last digit), or null when v is not finite. NULL on allocation failure. */
struct cJSON *sm__json_number(double v);
struct cJSON *sm__json_parse(const char *json, size_t n, size_t *error_offset);
const char *sm__tet_format_name(sm_tet_format f);

#endif
