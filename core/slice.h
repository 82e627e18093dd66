/* shellmesh: a plane cut through a shell for the cut-view pictures (issue 6, part 4): the
 * section polygon of every tet the plane crosses, the surface triangles' section segments,
 * and a raster of the plane's pixels: inside the surface or not, covered by how many tets. */
#ifndef SM_SLICE_H
#define SM_SLICE_H
#include <stddef.h>
#include <stdint.h>
#include "mesh.h"
#include "status.h"

/* Plane coordinates: a cut across axis x uses (u, v) = (y, z), across y (x, z), across z
 * (x, y); u points right and v up in a picture.
 * Robustness: a point whose coordinate along the axis equals the offset counts as above the
 * plane (symbolic perturbation: the plane sits infinitesimally below the offset), and every
 * edge-plane intersection is computed from the edge's endpoints in lexicographic order, so
 * a tet face or a surface triangle shared by two elements yields bit-identical section
 * points in both. Sections are closed polylines on a closed surface. */
typedef struct sm_slice {
    int axis;          /* 0 = x, 1 = y, 2 = z */
    double offset;     /* plane position along axis, mesh units */
    int ua, va;        /* mesh axes used as the u and v plane coordinates */
    /* tet sections: polygon k has the convex, counter-clockwise (u, v) vertices
     * xy[2 * off[k] .. 2 * off[k + 1]), 3 or 4 of them */
    size_t npoly;
    size_t *off;       /* npoly + 1 */
    double *xy;
    int32_t *layer;    /* npoly: layer of the tet (0 when the tet mesh has none) */
    uint32_t *tet;     /* npoly: tet index */
    /* surface sections: segment k from (seg[4k], seg[4k+1]) to (seg[4k+2], seg[4k+3]),
     * oriented with the inside of an outward surface on its left, so that the sum of
     * (x1 y2 - x2 y1) / 2 over the segments is the enclosed section area */
    size_t nseg;
    double *seg;
    uint32_t *tri;     /* nseg: surface triangle index */
} sm_slice;

/* Cuts surface and tets (either may be NULL) with the plane {p[axis] = offset}. Indices must
 * be in range. Sets *out = NULL first; the caller frees it with sm_slice_destroy().
 * SM_EINVAL for an axis outside 0..2 or a non-finite offset. */
sm_status sm_slice_create(const sm_mesh *surface, const sm_tetmesh *tets, int axis,
                          double offset, sm_slice **out);
void sm_slice_destroy(sm_slice *s);
/* Signed area of polygon k (positive: counter-clockwise). */
double sm_slice_poly_area(const sm_slice *s, size_t k);

/* Pixel grid on the plane: pixel (i, j), 0 <= i < w, 0 <= j < h, is sampled at its centre
 * (u0 + (i + 0.5) px, v0 + (j + 0.5) px); row j = 0 is the bottom one. */
typedef struct sm_slice_grid {
    double u0, v0, px;
    int w, h;
} sm_slice_grid;

/* Calls fn(ud, j, i0, i1) for every row j of g and pixel run [i0, i1) whose centres lie in
 * the polygon xy[0 .. 2n) (any orientation; 3 <= n <= SM_SLICE_POLY_MAX, else nothing is
 * emitted). Half-open rule: a centre on an edge
 * belongs to exactly one of two polygons sharing that edge, as long as both hold the edge's
 * endpoints bit-identically. */
#define SM_SLICE_POLY_MAX 64
typedef void (*sm_slice_span_fn)(void *ud, int j, int i0, int i1);
void sm_slice_scan_polygon(const double *xy, size_t n, const sm_slice_grid *g,
                           sm_slice_span_fn fn, void *ud);

#define SM_SLICE_COVER_MAX 65535u

typedef struct sm_slice_raster {
    sm_slice_grid g;
    uint8_t *inside;   /* w * h, row j at [j * w]: 1 = centre inside the surface */
    uint16_t *cover;   /* tets whose section contains the centre (saturating) */
    int32_t *layer;    /* layer of the first (lowest index) covering polygon, -1 if none */
    size_t outside;    /* pixels outside the surface and not covered */
    size_t filled;     /* inside, covered exactly once */
    size_t voids;      /* inside, covered by no tet */
    size_t overlaps;   /* inside, covered two or more times */
    size_t strays;     /* outside the surface but covered */
} sm_slice_raster;

/* Classifies every pixel of g. Inside means an odd number of surface segments cross the
 * pixel row to the left of the centre (same half-open rule as the polygon scan, so a tet face
 * on the surface covers exactly the inside pixels next to it). Without surface segments,
 * inside = covered. Sets *out = NULL first; free with sm_slice_raster_destroy().
 * SM_EINVAL for a grid with w, h < 1, w * h > 2^28 or px <= 0; SM_ENOMEM. */
sm_status sm_slice_rasterize(const sm_slice *s, const sm_slice_grid *g,
                             sm_slice_raster **out);
void sm_slice_raster_destroy(sm_slice_raster *r);

#endif
