/* shellmesh: signed distance field on a regular grid (report section 2).
 * Convention: phi < 0 inside the solid, phi > 0 outside, |phi| = Euclidean distance to the
 * nearest surface point, in mesh units. The grid is cubic-celled (spacing h on every axis);
 * resolution N is the number of cells along the longest side of the padded bounding box.
 * Node (i, j, k) sits at origin + h * (i, j, k); phi is stored x-fastest in float32:
 * phi[i + nx * (j + ny * k)]. */
#ifndef SM_SDF_H
#define SM_SDF_H
#include "mesh.h"
#include "progress.h"
#include "report.h"

typedef enum sm_sign_mode {
    SM_SIGN_AUTO = 0,  /* parity for closed meshes, winding number when boundary edges exist */
    SM_SIGN_PARITY,    /* ray parity, one Embree ray per grid row */
    SM_SIGN_WINDING    /* generalized winding number >= 0.5 means inside */
} sm_sign_mode;

typedef struct sm_sdf_opts {
    int resolution;    /* N, cells along the longest padded side; 8..512, default 128 */
    int padding;       /* extra cells around the bounding box on each side, default 3 */
    sm_sign_mode sign;
    int threads;       /* OpenMP threads, 0 = default */
    double outside;    /* refine distances outside the surface only within this many cells
                          (the sweeps' estimate elsewhere out there); < 0: everywhere
                          (default). Inside the surface every node is exact either way */
} sm_sdf_opts;

typedef struct sm_grid {
    int nx, ny, nz;    /* nodes per axis */
    double origin[3];  /* position of node (0, 0, 0) */
    double h;          /* node spacing */
    float *phi;        /* nx * ny * nz values, owned */
} sm_grid;

void sm_sdf_opts_default(sm_sdf_opts *o);

/* Builds the SDF of a repaired mesh (valid indices, no degenerate triangles). Sets *out = NULL
 * first; the caller frees the grid with sm_grid_destroy(). Checks p's cancel flag.
 * Accuracy: |phi| is the exact distance (to float precision) within 2 cells of the surface;
 * elsewhere it is the distance to some triangle, never below the exact one and in tests at most
 * 0.03 cells above it. The result does not depend on the thread count. The mesh is centred on
 * the grid. Errors: SM_EINVAL (options, named in r), SM_EEMPTY, SM_EINDEX, SM_ENONFINITE,
 * SM_EDEGENERATE (no extent), SM_ELIMIT (> 2^28 - 1 triangles), SM_ENOMEM, SM_EEMBREE,
 * SM_ECANCELED. Warnings: "sdf_open_winding" / "sdf_open_parity" (boundary edges),
 * "sdf_sign_rows" (rows whose ray crossings did not add up; the other axes decided),
 * "sdf_refine_limit" (distance refinement stopped before its fixpoint). */
sm_status sm_sdf_build(const sm_mesh *m, const sm_sdf_opts *o, const sm_progress *p,
                       sm_grid **out, sm_report *r);
void sm_grid_destroy(sm_grid *g);

/* Trilinear interpolation of phi at x; positions outside the grid are clamped onto it. */
double sm_grid_value(const sm_grid *g, const double x[3]);
/* Gradient at x: central-difference gradients at the 8 surrounding nodes (one-sided at the
 * grid border), trilinearly interpolated. Not normalised. */
void sm_grid_gradient(const sm_grid *g, const double x[3], double grad[3]);
/* 1 if x lies inside the grid's node box. */
int sm_grid_contains(const sm_grid *g, const double x[3]);

#endif
