/* shellmesh: extrusion of surface vertices toward the medial structure.
 * An extrusion gives each surface vertex i an inward unit direction dir[i] and a length
 * len[i] >= 0 (mesh units); its innermost point is v[i] + len[i] * dir[i]. */
#ifndef SM_EXTRUDE_H
#define SM_EXTRUDE_H
#include "mesh.h"
#include "pipeline.h"
#include "progress.h"
#include "report.h"
#include "sdf.h"

typedef struct sm_extrusion {
    size_t nv;
    double *dir;        /* 3 * nv unit inward directions, owned */
    double *len;        /* nv lengths, owned */
    sm_traces *traces;  /* NULL unless requested, owned */
    size_t steps;       /* total line-stepping steps taken */
} sm_extrusion;

typedef struct sm_extrude_opts {
    double rho;          /* normal test: continue while grad(q) . n > rho */
    double step;         /* step length; 0 = h / 2 (report eq. 5) */
    double max_length;   /* absolute cap on the extrusion length (mesh units) */
    int keep_traces;
} sm_extrude_opts;

sm_status sm_extrusion_create(size_t nv, sm_extrusion **out);
void sm_extrusion_destroy(sm_extrusion *e);
void sm_traces_destroy(sm_traces *t);

/* Report section 2: line-stepping from each vertex against the SDF gradient n = grad phi(p)
 * with step h/2, while grad phi(q) . n > rho (eq. 7-10), phi(q) < 0 and the length is below
 * max_length. Directions that leave the inward cone of the vertex's triangles are replaced
 * by the angle-weighted vertex normal. */
sm_status sm_extrude_sdf(const sm_mesh *m, const sm_grid *g, const sm_extrude_opts *o,
                         const sm_progress *p, sm_extrusion **out, sm_report *r);



/* Limits how fast the extrusion length may change along the surface: afterwards
 * len[v] <= len[u] + slope * |u v| for every edge (u, v) (a min-plus relaxation, exact after
 * convergence). Abrupt length changes between neighbours make flat or inverted prisms.
 * slope <= 0 does nothing. Returns the number of lengths reduced. */
size_t sm_extrusion_limit_slope(const sm_mesh *m, sm_extrusion *e, double slope);

/* Smooths rough end points: `passes` Jacobi passes in which every end point x_v + len_v dir_v
 * that lies more than `rough` times its mean incident edge length off the mean end point of
 * its neighbours moves toward that mean (half way at 2 `rough` and beyond, linearly less
 * below, not at all under `rough`). A smooth inner surface (a few edge lengths of curvature
 * radius) is left exactly as it is; a noisy one (ray-sampled traces) loses its spikes, which
 * the repair would otherwise shorten with their neighbours. Directions follow the moved end
 * points; a length never grows past its own (the method's bound on the depth). Returns the
 * number of vertices whose end point moved; ENOMEM leaves e unchanged. */
sm_status sm_extrusion_smooth_rough(const sm_mesh *m, sm_extrusion *e, int passes, double rough,
                                    size_t *moved);
#endif
