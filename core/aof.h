/* shellmesh: average outward flux (AOF) of the SDF gradient (report section 3, eq. 12-13),
 * the divergence-based indicator of the medial surface, and the extrusion methods built on it:
 * AOF line-stepping with slip-off correction (sections 3.1, 3.2) and junctions (section 4).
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
#include "extrude.h"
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

typedef struct sm_aof_opts {
    double delta;        /* medial threshold on F (0.1) */
    double jump;         /* discontinuity stop: |F(q) - F(p)| / F(p) > jump (1.0) */
    sm_medial_mode medial;
    sm_correction correction;
    double step;         /* step length; 0 = h / 2 (report eq. 5) */
    double max_length;   /* absolute cap on the extrusion length (mesh units) */
    double gap;          /* non-medial end points stop this far (mesh units) before the
                            medial surface (0) */
    int unfold;          /* 1: untangle folded inner triangles afterwards (1) */
    int keep_traces;
} sm_aof_opts;

void sm_aof_opts_default(sm_aof_opts *o);

/* Report Fig. 5 / Fig. 11: AOF line-stepping of every vertex p of m (repaired, closed,
 * outward) in the SDF g with AOF field f (from sm_aof_build(g)), with step h / 2 along the
 * inward direction d (-grad phi(p), or the vertex normal where that leaves the inward cone).
 * Every trace stops where phi stops decreasing (it would cross the medial surface), leaves
 * the solid, or reaches max_length.
 * - Non-medial vertices (F(p) < delta) step until F >= delta, keep stepping while F rises,
 *   then take the F maximum on the bracketing segment (golden-section search; 3.2, Fig. 11).
 * - Medial vertices (F(p) >= delta): per o->medial. TRACE steps along the medial surface;
 *   when F falls below delta at the next position q' (slip-off), it searches the F maximum on
 *   q' .. q' - 2 step unit(grad phi(q')) (linear or binary, Fig. 8-9), back-projects it onto
 *   the step sphere around q (eq. 14-19) and stops if F is still below delta there; it also
 *   stops when |F(q') - F(p)| / F(p) > jump (a discontinuity: seam or junction). IGNORE
 *   leaves them at length 0 (3.2). FILL (default) traces them, then moves each medial vertex
 *   that is connected through medial vertices to a non-medial one to the harmonic
 *   interpolation of the end points (umbrella weights, non-medial end points fixed), where
 *   the straight segment to it stays in the solid with phi decreasing and inside the inward
 *   cone of its triangles. Why: a trace along a sheet ends far deeper than the neighbours'
 *   end points on both sides of that sheet (a box edge reaches the junction line while its
 *   neighbours stop one edge length deep), which folds the inner triangles over; the
 *   interpolated end keeps the inner surface consistent with the tessellation.
 * - Unfolding (o->unfold, after the above): an inner triangle is folded when its normal is
 *   turned by more than 84 degrees (cosine <= 0.1) from its surface triangle's while its
 *   area is above 10 % of the surface triangle's (smaller ones are collapsed onto a seam or
 *   a point, which the weld handles). Up to 10 Jacobi rounds move every vertex of a folded
 *   triangle to the mean of its neighbours' end points, where that end is reachable as for
 *   FILL. Folds come from neighbours whose end points lie on different medial features
 *   (an arm's axis and the central junction of the pointy shape); they would make inverted
 *   prisms and crossings that the overlap repair can only remove by shortening.
 * - Non-medial end points are placed at the phi kink (sub-cell, see kink() in
 *   extrude_aof.c) and pulled back by gap, so that end points from the two sides of a sheet
 *   do not touch or cross.
 * The end point q gives dir = unit(q - p) and len = |q - p| (the report's final correction).
 * Sets *out = NULL first; stats may be NULL. */
sm_status sm_extrude_aof(const sm_mesh *m, const sm_grid *g, const sm_grid *f,
                         const sm_aof_opts *o, const sm_progress *p, sm_extrusion **out,
                         sm_method_stats *stats, sm_report *r);

/* Report section 4: AOF line-stepping of the non-medial vertices (their end points form E),
 * junction points J of the medial surface (sm_aof_junctions), and every medial vertex takes
 * the closest point of E u J that it can reach (straight segment inside the solid with phi
 * decreasing, inside the inward cone of its triangles); where none is reachable it keeps its
 * medial trace. (The report words the last step "for each non-medial surface vertex"; the
 * non-medial ones have their own end point, so it is read as the medial ones.) Same
 * ownership rules as sm_extrude_aof; stats->junctions = |J|, stats->snapped = medial
 * vertices that took a point of E u J. */
sm_status sm_extrude_junctions(const sm_mesh *m, const sm_grid *g, const sm_grid *f,
                               const sm_aof_opts *o, const sm_progress *p,
                               sm_extrusion **out, sm_method_stats *stats, sm_report *r);

/* Junction points of the medial surface (report section 4, with the critical-point heuristic
 * it quotes): grid cells inside the solid in which each of the three components of the
 * node gradients (central differences) changes sign among the 8 corners, refined inside the
 * cell to the zero of the trilinear gradient (Newton; the F maximum of the cell where Newton
 * fails), kept where F >= min_aof, and clustered within 1.5 cells of the strongest
 * candidate (F-weighted centroid).
 * Sub-cell accurate, unlike the 26-neighbour minima the report shows to be noisy (Fig. 14).
 * Sets *pts (3 * *n doubles, free with sm_free) to NULL first. threads: 0 = default. */
sm_status sm_aof_junctions(const sm_grid *g, const sm_grid *f, double min_aof, int threads,
                           double **pts, size_t *n, sm_report *r);
/* min_aof of the junctions method: above the ideal sheet value 0.472, so that seams,
 * junctions and medial points pass and sheets do not. */
#define SM_AOF_JUNCTION_MIN 0.5

#endif
