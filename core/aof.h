/* shellmesh: average outward flux (AOF) of the SDF gradient (report section 3, eq. 12-13),
 * the divergence-based indicator of the medial surface.
 *
 * Sign convention. phi < 0 inside and grad phi points away from the medial surface on both of
 * its sides (toward the nearest surface point), so grad phi diverges from the medial surface
 * and its outward flux there is POSITIVE. The field stores, at node c,
 *     F(c) = (1/26) sum_{a in 26 neighbours of c} grad phi(a) . u(a),   u(a) = unit(a - c),
 * with grad phi(a) by central differences (one-sided at the grid border), so each value uses
 * a 5x5x5 block of phi. F is dimensionless, |F| <= sqrt(3) and in practice <= 1. Measured on
 * exact fields (tests/unit/test_aof.c):
 *   medial sheet where the two sides' gradients meet at angle alpha: 0.472 sin(alpha / 2)
 *   with the sheet on a node layer, 3/4 of that half-way between layers (0.472 / 0.354 for
 *   a slab's mid-plane; about 0.3 for the bisector of a right-angled edge);
 *   medial seam (cylinder axis): 0.73;  isolated medial point (sphere centre): 0.91;
 *   smooth regions: 0.472 h (k1 + k2), k = principal curvatures of the level set (a sphere
 *   of radius 6 h gives 0.157), i.e. small but not 0 near seams and points;
 *   concave creases (shocks of concave surface parts): negative.
 * "Medial" means F >= delta for a small positive delta. */
#ifndef SM_AOF_H
#define SM_AOF_H
#include "mesh.h"
#include "progress.h"
#include "report.h"
#include "sdf.h"

/* Builds the AOF field of sdf as a grid with the same geometry (nx, ny, nz, origin, h); its
 * values (the `phi` member, float32, same layout) are F above. Nodes on the outermost grid
 * layer get 0. threads: OpenMP threads, 0 = default. Sets *out = NULL first; free with
 * sm_grid_destroy(). Sample it with sm_grid_value() (trilinear). */
sm_status sm_aof_build(const sm_grid *sdf, int threads, const sm_progress *p, sm_grid **out,
                       sm_report *r);

#endif
