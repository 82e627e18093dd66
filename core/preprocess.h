/* shellmesh: surface pre-processing (report section 2.1): triangles above an area threshold
 * are split at their edge midpoints, then Delaunay edge flips on planar edges, iterated, so
 * that flat regions get enough, well-shaped triangles. The shape is kept: midpoints lie on
 * the edges and only edges whose two triangles are coplanar within flip_angle are flipped. */
#ifndef SM_PREPROCESS_H
#define SM_PREPROCESS_H
#include "mesh.h"
#include "report.h"

typedef struct sm_preprocess_opts {
    double max_area;    /* triangles with a larger area (mesh units^2) are split */
    double flip_angle;  /* radians: an edge is planar when its two triangles' normals differ by
                           less than this */
    int rounds;         /* split rounds; each is followed by flip passes to a fixpoint */
} sm_preprocess_opts;

typedef struct sm_preprocess_stats {
    size_t splits;      /* triangles above max_area split into 4 (their neighbours into 2 or 3
                           to stay conforming; those are not counted) */
    size_t new_vertices;
    size_t flips;       /* Delaunay edge flips */
    int flip_passes;
} sm_preprocess_stats;

/* Pre-processes the repaired, closed, manifold mesh m in place: flips, then `rounds` times
 * split + flips (report Fig. 4: two splits interleaved by three Delaunay passes). Existing
 * vertices keep their indices; new ones are appended. The result is closed and manifold
 * again and encloses the same volume (up to rounding for flips within flip_angle > 0).
 * SM_ENOMEM leaves m valid (possibly partly processed); SM_ELIMIT if the mesh would exceed
 * 2^31 vertices or triangles. st may be NULL. */
sm_status sm_preprocess(sm_mesh *m, const sm_preprocess_opts *o, sm_preprocess_stats *st,
                        sm_report *r);

#endif
