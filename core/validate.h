/* shellmesh: validation of a finished shell (issue: a valid shell, always). A conforming
 * mesh of positive tets covers a point as many times as its boundary surface winds around
 * it, so the shell is free of overlaps when its tets are positive and its boundary faces
 * (the input surface plus the exposed inner faces) do not cross each other. This module
 * finds boundary faces that cross, with exact predicates (core/predicates.h). */
#ifndef SM_VALIDATE_H
#define SM_VALIDATE_H
#include "mesh.h"
#include "report.h"

typedef struct sm_validate_result {
    size_t boundary_faces;     /* faces used by exactly one tet */
    size_t inverted_tets;      /* det <= 0 (exact sign) */
    size_t flat_tets;          /* positive but flatter than 1e-10 relative (see validate.c) */
    size_t crossing_pairs;     /* pairs of boundary faces whose interiors cross */
    size_t surface_pairs;      /* reserved: pairs of input faces are not tested */
    size_t nonmanifold_faces;  /* faces used by more than two tets */
    size_t boundary_components;/* edge-connected components of the boundary faces */
    size_t wrapped_components; /* components with a nonzero winding number just outside */
    size_t folded_edges;       /* edges whose tets' dihedral angles add up to more than 2 pi */
    size_t folded_points;      /* points whose tets' solid angles add up to more than 4 pi */
    double first_crossing[3];  /* a point near the first crossing found */
} sm_validate_result;

/* Checks m. bad_point (may be NULL) is an array of m->np flags set to 1 for every point of a
 * crossing face, a folded edge or point, or an inverted or flat tet, and to 2 for the other
 * points of a wrapped boundary component (points of the input surface are never flagged
 * since they cannot move). pairs_out (may be NULL): up to max_pairs (face, face) crossing pairs as
 * indices of tets (tet of face A, tet of face B). */
/* Pairs of triangles of the surface s that cross or touch away from their common points (the
 * exact tests of the shell's boundary faces), found through a uniform grid of their boxes.
 * *pairs receives the count (stopping at max_pairs), first a point near the first pair. For
 * the diagnosis of a failed shell: a surface that crosses itself has no valid shell. */
sm_status sm_mesh_self_crossings(const sm_mesh *s, size_t max_pairs, size_t *pairs,
                                 double first[3]);

sm_status sm_validate_shell(const sm_tetmesh *m, unsigned char *bad_point,
                            sm_validate_result *res, size_t *pairs_out, size_t max_pairs);

/* Incremental validation of a sequence of meshes in which point i and tet k keep their
 * meaning from one mesh to the next (a point may move, a tet may get other points or be
 * absent: first index SM_NO_TET). The first check is a full validation; later ones redo only
 * what the changed points and tets touch: their orientations, the boundary faces they own
 * and the face pairs those faces take part in (a multi-level grid over the boundary faces
 * finds every pair whose bounding boxes meet), the edge fans and point stars around them,
 * and the winding numbers (cached per face, so only changed faces are summed anew). The
 * counts and flags equal those of sm_validate_shell() on the same mesh (the winding number
 * is summed in another order, which matters only for a point on a boundary face); the
 * crossing pairs in pairs_out may come in another order. Tets with an absent first index are
 * skipped; other indices must be below np (else SM_EINVAL). */
#define SM_NO_TET UINT32_MAX
typedef struct sm_validator sm_validator;
sm_status sm_validator_create(sm_validator **out);
void sm_validator_destroy(sm_validator *v);
sm_status sm_validator_check(sm_validator *v, const sm_tetmesh *m, unsigned char *bad_point,
                             sm_validate_result *res, size_t *pairs_out, size_t max_pairs);

#endif
