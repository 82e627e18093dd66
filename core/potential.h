/* shellmesh: the generalized potential field method (report sections 5.1, 5.2).
 *
 * The gradient of the generalized potential E(q) = int_S dS / |p - q|^m is estimated by rays:
 * from q, one ray per direction d_i of an icosphere (icosahedron subdivided `level` times,
 * 10 4^level + 2 directions; level 3 = the report's 642), first hit p_i only (the surface as
 * an insulator), grad E ~ sum m d_i / |p_i - q|^(m+1) (eq. 33). No distance field, no inside /
 * outside field: open meshes and polygon soups work, a ray that leaves through a hole misses.
 *
 * Every surface vertex is traced along -grad E / |grad E| (eq. 34) until the gradient
 * reverses (eq. 35), with a fixed step (Fig. 16) or an adaptive one (grown while the
 * direction is steady, halved when it turns, bisected at the reversal). Every step is tested
 * against the surface first (one ray from q along the step, Embree): a step that would cross
 * it is shortened (an "escape" caught), and a step whose end point sees more entering than
 * exiting surface (outside through a hole) is refused, so no trace ends outside.
 * Algorithm 5.2: where traces meet (segments closer than junction_tol) are the junctions; each
 * vertex takes the first junction along its own trace, else its trace's end, as its
 * extrusion point. */
#ifndef SM_POTENTIAL_H
#define SM_POTENTIAL_H
#include "diag.h"
#include "extrude.h"
#include "mesh.h"
#include "progress.h"
#include "report.h"

typedef struct sm_potential_opts {
    int m;               /* exponent of the potential, 1..8 (1, as in the report's Fig. 17) */
    int level;           /* icosphere subdivisions, 0..5 (2: 162 rays per evaluation) */
    double step;         /* fixed step, or the adaptive start step (mesh units, > 0) */
    double min_step;     /* adaptive: shortest step, where the bisection ends; 0 = step / 4 */
    int adaptive;        /* 1: adaptive step (default), 0: fixed step as in Fig. 16 */
    double junction_tol; /* traces closer than this meet (mesh units); 0 = trace ends only */
    int critical;        /* 0: report 5.2, each vertex takes the first junction along its
                            own trace; 1: a trace that runs into another stops there and takes
                            the end (critical point) of the trace it merged into; 2: auto,
                            traced as 1, the critical end for the vertices of a basin (those
                            sharing one end) whose triangles all see it on their inner side
                            and whose vertices all reach it, the first junction elsewhere */
    double max_length;   /* longest trace (mesh units) */
    int max_steps;       /* accepted steps per trace (0 = 100000) */
    int keep_traces;
    int threads;         /* 0 = OpenMP default */
} sm_potential_opts;

void sm_potential_opts_default(sm_potential_opts *o);

/* Icosphere directions: *n = 10 4^level + 2 unit vectors in *dirs (3 n doubles, caller frees
 * with sm_free). level 0..6. */
sm_status sm_icosphere(int level, size_t *n, double **dirs);

/* A ray scene of a surface for potential evaluations (thread-safe queries). */
typedef struct sm_potential sm_potential;

typedef struct sm_potential_probe {
    double g[3];         /* grad E (eq. 33) */
    double rmin;         /* shortest hit distance (INFINITY when every ray missed) */
    size_t exits;        /* first hits on a face seen from behind (leaving an outward mesh) */
    size_t entries;      /* first hits on a face seen from the front */
    size_t misses;       /* rays that hit nothing */
} sm_potential_probe;

sm_status sm_potential_create(const sm_mesh *m, int level, int exponent, int threads,
                              sm_potential **out, sm_report *r);
void sm_potential_destroy(sm_potential *p);
size_t sm_potential_directions(const sm_potential *p);
/* Evaluates the gradient at q (must be called from a thread with flush-to-zero set, or the
 * calling thread; it sets the mode itself). */
void sm_potential_probe_at(const sm_potential *p, const double q[3], sm_potential_probe *out);

/* Traces every vertex of m (an oriented surface; need not be closed) and sets each vertex's
 * extrusion to its extrusion point (algorithm 5.2). Statistics go to ms (rays, evaluations,
 * steps, escapes, junctions, ...). */
sm_status sm_extrude_potential(const sm_mesh *m, const sm_potential_opts *o,
                               const sm_progress *p, sm_extrusion **out, sm_method_stats *ms,
                               sm_report *r);

/* Post-processing of 5.2: each extrusion segment [v_i, v_i + len_i dir_i] is tested against
 * the extruded (inner) faces it does not belong to (faces whose points lie within weld_tol
 * of its own end point count as its own: they are welded to it) and against the surface
 * faces away from v_i; a segment that crosses one is shortened to 0.9 of the distance to the
 * crossing. Repeated until nothing crosses (at most `rounds` rounds). *shortened: the number
 * of distinct vertices shortened. */
sm_status sm_potential_postprocess(const sm_mesh *m, sm_extrusion *e, double weld_tol,
                                   int rounds, int threads, size_t *shortened, sm_report *r);

#endif
