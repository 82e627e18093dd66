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
    SM_METHOD_SDF = 0,  /* line-stepping in the signed distance field, report section 2 */
    SM_METHOD_AOF,      /* line-stepping in the AOF field, report section 3 (core/aof.h) */
    SM_METHOD_JUNCTIONS, /* AOF stepping plus medial junction points, report section 4 */
    SM_METHOD_FORCE,    /* force-following in the smoothed SDF, report section 5 (force.h) */
    SM_METHOD_POTENTIAL  /* generalized potential field traced with rays, report 5.1, 5.2
                            (core/potential.h); needs no distance field, accepts open input */
} sm_method;

/* AOF methods: what happens to vertices that start on the medial surface (F(p) >= delta:
 * convex and saddle vertices). */
typedef enum sm_medial_mode {
    SM_MEDIAL_FILL = 0,  /* default: the harmonic interpolation of the non-medial vertices'
                            end points where valid, else TRACE */
    SM_MEDIAL_TRACE,     /* step along the medial surface with the slip-off correction (3.1) */
    SM_MEDIAL_IGNORE     /* report 3.2: not extruded (length 0) */
} sm_medial_mode;

/* AOF methods: search for the flux maximum after a slip-off (report 3.1). */
typedef enum sm_correction {
    SM_CORRECTION_BINARY = 0,  /* bisection on the flux slope (Fig. 9) */
    SM_CORRECTION_LINEAR,      /* evenly spaced samples (Fig. 8) */
    SM_CORRECTION_NONE         /* no correction: a slip-off stops the trace */
} sm_correction;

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
    double weld_converge; /* also weld inner points closer than this share of their depth,
                             [0, 0.5] (0: off): converging traces make pyramids and tets
                             instead of slivers, at some cost in fill */
    int threads;         /* 0 = OpenMP default */
    int diag_samples;    /* fill/overlap sampling cells along the longest side (128) */
    int keep_traces;     /* 1: keep every vertex's line-stepping trace in the result */
    double slope;        /* max extrusion length change per unit of surface distance (2.0);
                            0 = unlimited */
    int fix_overlaps;    /* 1: shorten extrusions until the shell validates (default 1) */
    int allow_invalid;   /* 1: a shell that fails the exact checks is returned with the warning
                            "invalid_shell" instead of failing with SM_EINVALIDSHELL (0) */
    /* AOF methods aof and junctions (core/aof.h) */
    double delta;        /* medial threshold on the flux F, (0, 1) (0.1) */
    double jump;         /* discontinuity stop |F(q) - F(p)| / F(p) > jump, (0, 100] (1.0) */
    double gap;          /* distance kept from the medial surface, grid cells, [0, 4] (0.1) */
    sm_medial_mode medial;
    sm_correction correction;
    int unfold;          /* 1: untangle folded inner triangles (default 1) */
    /* method force (core/force.h) */
    int smooth;          /* curvature-flow iterations on the SDF, 0..400 (50) */
    double stop_grad;    /* stop where |grad phi| < stop_grad * its start value, (0, 1)
                            (0.001) */
    int stop_at_junction; /* 1: end at the first junction the trace meets (default 1) */
    double merge_tol;    /* traces meet within merge_tol steps, (0, 8] (0.5) */
    /* method potential (core/potential.h) */
    int exponent;        /* m of the generalized potential, 1..8 (1) */
    int sphere_level;    /* icosphere subdivisions for the ray directions, 0..5 (2: 162) */
    double step;         /* trace step (fixed) or start step (adaptive), grid cells,
                            (0, 8] (0.5) */
    int adaptive;        /* 1: adaptive step (default), 0: fixed step as in the report */
    double junction_tol; /* traces closer than junction_tol * step meet, [0, 8] (1);
                            0 = every vertex takes its trace's end */
    int critical;        /* trace_end: 0 = "junction" (report 5.2: the first junction along
                            the vertex's own trace), 1 = "critical" (a trace that runs into
                            another stops there and takes the end of the trace it merged into),
                            2 = "auto" (default: critical where the vertices sharing that end
                            make a star around it, else junction) */
    int postprocess;     /* 1: shorten extrusion segments that cross other extruded faces
                            before validation (report 5.2, default 1) */
    int end_smooth;      /* passes of sm_extrusion_smooth_rough over the end points before
                            the repair, 0..100 (10; 0 = off): ray-sampled traces end in
                            spikes that the repair would shorten with their neighbours */
    /* surface pre-processing, report section 2.1 (core/preprocess.h) */
    int preprocess;      /* 1: split big triangles and flip planar edges first (default 0) */
    double split_area;   /* split triangles larger than split_area * (bbox diagonal)^2,
                            (0, 1] (0.001) */
    double flip_angle;   /* degrees: edges flatter than this may be flipped, [0, 10] (0.001) */
    int preprocess_rounds; /* split rounds, 1..8 (2) */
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
 * stages "repair", "preprocess" (if on), "sdf", "aof" (AOF methods), "smooth" (force),
 * "extrude", "shell",
 * "weld", "diagnostics";
 * checks the cancel flag between and inside stages (SM_ECANCELED). */
sm_status sm_pipeline_run(const sm_mesh *input, const sm_params *p, const sm_progress *pr,
                          sm_result **out, sm_report *r);
void sm_result_destroy(sm_result *res);

const char *sm_method_name(sm_method m);
/* "sdf" -> SM_METHOD_SDF, "aof", "junctions", "force", "potential"; -1 when unknown. */
int sm_method_from_name(const char *name, sm_method *out);
/* "fill" "trace" "ignore"; "binary" "linear" "none"; -1 when unknown. */
const char *sm_medial_mode_name(sm_medial_mode m);
int sm_medial_mode_from_name(const char *name, sm_medial_mode *out);
const char *sm_correction_name(sm_correction c);
int sm_correction_from_name(const char *name, sm_correction *out);

#endif
