/* shellmesh: checking and repairing an input surface before meshing.
 * Every defect is either repaired, with a warning in the report that counts it and names the
 * first offending index, or refused with a status and a precise message. Nothing aborts. */
#ifndef SM_REPAIR_H
#define SM_REPAIR_H
#include "mesh.h"
#include "report.h"

typedef struct sm_repair_opts {
    double weld_tol;       /* duplicate-vertex tolerance relative to the bbox diagonal,
                              in [0, 1], default 1e-9 (0 = exact duplicates only) */
    double min_area_rel;   /* triangles with area below min_area_rel * diag^2 are degenerate,
                              default 1e-14 */
    int allow_open;        /* 1: boundary edges give a warning, 0: SM_EOPEN (default 0) */
    int allow_components;  /* 1: several components give a warning (default 1), 0: refused */
    int allow_nonmanifold; /* 1: non-manifold edges give a warning, 0: SM_ENONMANIFOLD (0) */
} sm_repair_opts;

typedef struct sm_repair_stats {
    size_t welded_vertices;      /* vertices merged into another within weld_tol */
    size_t unused_vertices;      /* vertices referenced by no triangle, removed */
    size_t degenerate_triangles; /* zero-area or repeated-index triangles, removed */
    size_t degenerate_flips;     /* edges flipped to make zero-area triangles non-degenerate
                                    (a corner on the opposite edge: the surface is the same) */
    size_t duplicate_triangles;  /* same vertex set as an earlier triangle, removed (both
                                    sides of an internal double wall included) */
    size_t flipped_triangles;    /* reoriented to agree with their neighbours */
    size_t components;           /* edge-connected components */
    size_t inverted_components;  /* components flipped because they enclosed negative volume */
    size_t boundary_edges;       /* edges used by one triangle (holes) */
    size_t nonmanifold_edges;    /* edges used by more than two triangles */
    int closed;                  /* 1 when no boundary and no non-manifold edges remain */
} sm_repair_stats;

void sm_repair_opts_default(sm_repair_opts *o);

/* Checks and repairs m in place (arrays may be reallocated, vertices renumbered). Order:
 * empty -> SM_EEMPTY; NaN/Inf -> SM_ENONFINITE; index >= nv -> SM_EINDEX; then weld
 * duplicates, flip the longest edge of zero-area triangles (a corner on the opposite edge)
 * into their neighbours, drop what stays degenerate and duplicate triangles, drop unused vertices, classify edges,
 * orient each component consistently, orient outward by enclosed volume (a component inside
 * an odd number of others is a cavity and faces inward). stats may be NULL; o may be NULL
 * (defaults). Bounds and tolerances use the referenced vertices only.
 * On success the vertices are the surviving ones in input order and the triangles the
 * surviving ones in input order. On any error m is unchanged and r names the first offender
 * in input numbering: SM_EEMPTY, SM_ENONFINITE, SM_EINDEX, SM_ELIMIT (more than 2^32 - 2
 * vertices or (2^32 - 2) / 3 triangles, or overflowing coordinates), SM_EINVAL (bad options,
 * or several components with !allow_components), SM_EDEGENERATE (nothing left),
 * SM_ENONMANIFOLD (checked before boundary edges), SM_EOPEN, SM_ENONORIENTABLE, SM_ENOMEM.
 * Warning codes: welded_vertices, degenerate_flips, degenerate_triangles, duplicate_triangles, double_walls,
 * unused_vertices, nonmanifold_edges, boundary_edges, flipped_triangles, components,
 * inverted_components. Non-manifold edges (when allowed) do not join components; only
 * closed components count as containers when deciding what is a cavity. */
sm_status sm_repair(sm_mesh *m, const sm_repair_opts *o, sm_repair_stats *stats,
                    sm_report *r);

#endif
