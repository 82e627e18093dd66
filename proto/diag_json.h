/* shellmesh: the diagnostics of a finished shell (core/diag.h, repair stats, warnings, stage
 * times, parameters) as one JSON object, shared by the CLI (--diag) and the daemon. */
#ifndef SM_DIAG_JSON_H
#define SM_DIAG_JSON_H
#include "../core/pipeline.h"
#include "write.h"

struct cJSON;

/* Builds the object with keys surface_vertices, surface_triangles, points, tets,
 * tets_per_layer, inverted_tets, surface_volume, tet_volume, fill, overlap, void,
 * min/mean/max_dihedral_deg, dihedral_histogram, radius_ratio, extrusion, weld,
 * boundary_faces_missing, validation (overlap repair), sampling, repair (input surface),
 * warnings, seconds, method, params.
 * rep (warnings) and p (params; method) may be NULL: then warnings is [] and method/params
 * are omitted. fmt is added to params unless SM_TET_UNKNOWN. pretty: 1 indented, 0 one line.
 * *out is a malloc'ed NUL-terminated string freed with sm_free(); SM_ENOMEM on failure. */
sm_status sm_diag_to_json(const sm_result *res, const sm_report *rep, const sm_params *p,
                          sm_tet_format fmt, int pretty, char **out);

/* The same object as a cJSON tree (NULL on allocation failure); caller cJSON_Delete()s. */
struct cJSON *sm__diag_cjson(const sm_result *res, const sm_report *rep, const sm_params *p,
                             sm_tet_format fmt);

#endif
