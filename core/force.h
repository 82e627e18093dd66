/* shellmesh: force-following in the signed distance field (report section 5): every surface
 * vertex follows -grad phi of a curvature-flow-smoothed SDF until the gradient reverses or
 * fades; where traces meet are the junctions, and each vertex stops at the first junction
 * its own trace meets (not the nearest one: report Fig. 15d). */
#ifndef SM_FORCE_H
#define SM_FORCE_H
#include "diag.h"
#include "extrude.h"
#include "mesh.h"
#include "progress.h"
#include "report.h"
#include "sdf.h"

typedef struct sm_force_opts {
    int smooth;          /* curvature-flow iterations on the SDF, 0..400 (50) */
    double stop_grad;    /* stop when |grad phi| < stop_grad * |grad phi| at the start,
                            (0, 1) (0.001, the report's value) */
    int stop_at_junction; /* 1: end at the first junction met (default); 0: at the trace end */
    double merge_tol;    /* traces meet when closer than merge_tol * step, (0, 8] (0.5) */
    double step;         /* largest step (mesh units); 0 = h / 2 */
    double max_length;   /* cap on the extrusion length (mesh units) */
    int unfold;          /* 1: untangle folded inner triangles afterwards (1), as for aof */
    int keep_traces;
    int threads;         /* OpenMP threads, 0 = default */
} sm_force_opts;

void sm_force_opts_default(sm_force_opts *o);

/* Mean-curvature flow of the level sets, phi_t = |grad phi| div(grad phi / |grad phi|),
 * explicit, `iters` steps of dt = 0.15 h^2 (stable for this operator), on every node with
 * phi < h (nodes outside keep their values; the outermost layer is fixed). Smooths the
 * creases of phi at the medial surface over about sqrt(0.3 iters) cells, so that
 * -grad phi runs along a sheet instead of flipping across it. Sets *out = NULL first; free
 * with sm_grid_destroy(). SM_ENOMEM, SM_ECANCELED. */
sm_status sm_force_smooth(const sm_grid *g, int iters, int threads, const sm_progress *p,
                          sm_grid **out);

/* Traces every vertex of m (repaired, closed, outward) in the smoothed field of g:
 * q <- q + s d(q), d = -grad phi_s / |grad phi_s| (the vertex normal at the start where that
 * leaves the inward cone of the vertex's triangles), s up to `step`. A step after which d
 * turns by more than 90 degrees (the trace passed a critical point or crossed a sheet) is
 * undone and retried with s / 2; the trace stops when s < step / 64, when |grad phi_s| falls
 * below stop_grad times its start value, when it would leave the solid (original phi >= 0
 * beyond two cells from the start) or at max_length.
 * Merges: trace i meets trace j at its point x when some point y of trace j lies within
 * merge_tol * step of x and the two traces have come together (|x - y| < |p_i - p_j| / 2,
 * which excludes neighbours that run side by side); the midpoint is a junction. With
 * stop_at_junction each vertex ends at the first junction along its own trace, else at its
 * trace's end. The straight segment to that end must stay in the solid with phi decreasing
 * and in the inward cone of the vertex's triangles; otherwise the farthest earlier trace point
 * that satisfies this is taken. Statistics: merged (traces that met another), junctions
 * (distinct junction points, clustered at merge_tol * step), reversed, stalled.
 * stats may be NULL. Sets *out = NULL first. */
sm_status sm_extrude_force(const sm_mesh *m, const sm_grid *g, const sm_force_opts *o,
                           const sm_progress *p, sm_extrusion **out, sm_method_stats *stats,
                           sm_report *r);

#endif
