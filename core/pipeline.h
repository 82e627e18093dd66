/* shellmesh: the whole shell pipeline, surface in, tets out, as one call shared by the CLI
 * and the daemon: repair -> distance field -> extrusion -> layers and prisms -> tet split ->
 * welding -> diagnostics. */
#ifndef SM_PIPELINE_H
#define SM_PIPELINE_H
#include "diag.h"
#include "mesh.h"
#include "progress.h"
#include "repair.h"
#include "report.h"

typedef enum sm_method {
    SM_METHOD_SDF = 0   /* line-stepping in the signed distance field, report section 2 */
} sm_method;

typedef enum sm_spacing {
    SM_SPACING_UNIFORM = 0,
    SM_SPACING_GEOMETRIC   /* layer thickness grows by `ratio` from the surface inward */
} sm_spacing;

typedef struct sm_params {
    sm_method method;
    int resolution;      /* SDF cells along the longest padded side, 8..512 (128) */
    double rho;          /* normal test threshold, cos of the accepted angle (0.9) */
    int layers;          /* prism layers, 1..64 (1) */
    sm_spacing spacing;
    double ratio;        /* geometric spacing ratio, > 0 (1.5) */
    double max_length;   /* longest extrusion, relative to the bbox diagonal (0.5) */
    double weld_tol;     /* weld tolerance in grid cells (1.0); 0 disables welding */
    int threads;         /* 0 = OpenMP default */
    int diag_samples;    /* fill/overlap sampling cells along the longest side (128) */
    int keep_traces;     /* 1: keep every vertex's line-stepping trace in the result */
    double slope;        /* max extrusion length change per unit of surface distance (2.0);
                            0 = unlimited */
    int fix_overlaps;    /* 1: shorten extrusions until the shell validates (default 1) */
    sm_repair_opts repair;
} sm_params;

/* Extrusion traces: vertex i's polyline is pts[3*off[i] .. 3*off[i+1]). */
typedef struct sm_traces {
    size_t nv;
    size_t *off;     /* nv + 1 */
    float *pts;
} sm_traces;

typedef struct sm_result {
    sm_mesh *surface;     /* the repaired input surface (what the shell is built on) */
    sm_mesh *inner;       /* the innermost extruded surface (before welding) */
    sm_tetmesh *tets;
    sm_traces *traces;    /* NULL unless keep_traces */
    sm_diag diag;
    sm_repair_stats repair;
} sm_result;

void sm_params_default(sm_params *p);
/* Checks every field's range; on error names the field and its allowed range in r. */
sm_status sm_params_validate(const sm_params *p, sm_report *r);

/* Runs the pipeline on a copy of input. Sets *out = NULL first; the caller frees the result
 * with sm_result_destroy(). Warnings (repairs, clamped values) go to r. Reports progress
 * stages "repair", "sdf", "extrude", "shell", "weld", "diagnostics"; checks the cancel flag
 * between and inside stages (SM_ECANCELED). */
sm_status sm_pipeline_run(const sm_mesh *input, const sm_params *p, const sm_progress *pr,
                          sm_result **out, sm_report *r);
void sm_result_destroy(sm_result *res);

const char *sm_method_name(sm_method m);
/* "sdf" -> SM_METHOD_SDF; returns -1 when unknown. */
int sm_method_from_name(const char *name, sm_method *out);

#endif
