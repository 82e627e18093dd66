/* shellmesh: internals shared by the SDF stages (sdf.c: grid, exact distances, sweeps;
 * sdf_sign.c: inside/outside by Embree ray crossings and generalized winding numbers).
 * All geometry here is in grid-local cell units: node (i, j, k) sits at (i, j, k). */
#ifndef SM_SDF_INTERNAL_H
#define SM_SDF_INTERNAL_H
#include <stddef.h>
#include <stdint.h>
#include "sdf.h"

typedef struct sm__sdf_ctx {
    const sm_mesh *m;
    int nx, ny, nz;          /* nodes per axis */
    size_t nnodes;
    double *v;               /* 3 * m->nv vertex coordinates in cell units */
    int threads;             /* resolved OpenMP thread count, >= 1 */
    const sm_progress *p;
    sm_report *r;
    float *d2;               /* squared distance per node in cells^2 (becomes phi) */
    int32_t *tri;            /* closest triangle per node (packed, see sdf.c), -1 = none */
    float outside2;          /* refinement outside only below this d2 (cells^2); < 0: all */
    double sign_at;          /* progress of the sdf stage when the sign stage starts */
} sm__sdf_ctx;

/* Sign stage: fills inside[nnodes] with 1 for nodes inside the solid, 0 outside; inside may
 * alias ctx->tri (the closest-triangle ids are dead by then). SM_SIGN_AUTO picks parity for a
 * closed mesh, the winding number when boundary edges exist (with a warning into ctx->r). */
sm_status sm__sdf_sign(const sm__sdf_ctx *ctx, sm_sign_mode mode, uint8_t *inside);

/* Squared distance from point p to triangle (a, b, c), any shape including degenerate. */
double sm__point_tri_dist2(const double p[3], const double a[3], const double b[3],
                           const double c[3]);

#endif
