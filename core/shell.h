/* shellmesh: prism layers between the surface and its extrusion, the conforming 3-tet split
 * of every prism, and welding of coincident inner points (report section 2.2). */
#ifndef SM_SHELL_H
#define SM_SHELL_H
#include "extrude.h"
#include "mesh.h"
#include "pipeline.h"
#include "report.h"

typedef struct sm_shell_opts {
    int layers;            /* >= 1 */
    sm_spacing spacing;
    double ratio;          /* geometric: each layer is `ratio` times thicker than the last */
    double weld_tol;       /* absolute weld distance; 0 disables welding */
} sm_shell_opts;

typedef struct sm_shell_stats {
    size_t shortened_vertices;  /* extrusions shortened so that every tet is positive */
    size_t collapsed_vertices;  /* extrusions that had to go to zero length */
    size_t welded_points;       /* inner points merged into another point */
    size_t unwelded_points;     /* merges undone because they would invert a tet */
    size_t dropped_tets;        /* tets with repeated points after welding */
} sm_shell_stats;

/* Fractions s[0..L] along each extrusion (s[0] = 0, s[L] = 1) for L layers. */
void sm_shell_layer_fractions(int layers, sm_spacing spacing, double ratio, double *s);

/* Splits the triangular prism with vertex labels lab[0..2] (bottom, counter-clockwise seen
 * from outside, i.e. outward normal) and lab[3..5] (lab[k+3] below lab[k], toward the
 * inside) into 3 tets: every quad face is cut along the diagonal through its smallest label
 * (Dompierre et al. 1999), so prisms sharing a quad agree. Each tet is ordered to be
 * positive for an undistorted prism. Labels must be distinct. */
void sm_prism_split(const uint32_t lab[6], uint32_t tets[3][4]);

/* Shortens extrusion lengths (in place) until every tet of every prism layer is positively
 * oriented; vertices whose tets cannot be made positive end with length 0. */
sm_status sm_shell_fix_inverted(const sm_mesh *m, const sm_shell_opts *o, sm_extrusion *e,
                                sm_shell_stats *st);

/* Builds the layered, split, welded tet mesh. The first m->nv points are the surface
 * vertices, unchanged. Sets *out = NULL first. label_point (may be NULL; caller-allocated,
 * (layers + 1) * nv entries) receives, for label l * nv + v (vertex v at layer l), the index
 * of the tet mesh point that represents it, or UINT32_MAX if no tet uses it. */
sm_status sm_shell_build(const sm_mesh *m, const sm_extrusion *e, const sm_shell_opts *o,
                         sm_tetmesh **out, uint32_t *label_point, sm_shell_stats *st,
                         sm_report *r);

#endif
