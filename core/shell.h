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
    const uint8_t *order;  /* NULL or nt prism orders (sm_shell_prism_tets); not owned */
    const uint8_t *vlayers; /* NULL, or per vertex its own layer count L_v in 1..layers:
                               layer l ends at min(l, L_v) / L_v of the extrusion (uniform;
                               the layers past L_v have no height: those points are one,
                               their prisms pyramids and tets), not owned */
    double weld_converge;  /* > 0: also weld inner points closer than this times their depth
                              (distance from the surface along the extrusion): converging
                              traces, whose prisms would be slivers with tiny tops, become
                              pyramids and tets; 0 = only weld_tol */
    const unsigned char *weld_block; /* NULL, or per label: 1 = only weld_tol welds it */
    int relocate;          /* 1: sm_shell_build_valid moves inner points for quality (a
                              little fill for fewer slivers; used by layers auto) */
    double grow_tol;       /* sm_shell_build_valid: a shortened extrusion stops growing back
                              within this length of its failing one (besides 1 % of it);
                              0 = only the 1 % */
    double grow_min_deg;   /* sm_shell_build_valid: a growth step may not make a tet whose
                              smallest dihedral angle is below this (degrees; the vertices
                              that would revert, as if invalid); 0 = any valid tet */
    int collapse;          /* 1: sm_shell_build_valid collapses inner edges of slivers (up to
                              8 weld_tol long) after the repair and the side diagonals, where
                              every changed tet stays positive; validated */
    int smooth;            /* 1: sm_shell_build_valid then moves the inner points of poor tets
                              inside their stars (the inner boundary's only where they lose
                              no volume); validated */
} sm_shell_opts;

typedef struct sm_shell_stats {
    size_t shortened_vertices;  /* extrusions shortened so that every tet is positive */
    size_t collapsed_vertices;  /* extrusions that had to go to zero length */
    size_t welded_points;       /* inner points merged into another point */
    size_t unwelded_points;     /* merges undone because they would invert a tet */
    size_t dropped_tets;        /* tets with repeated points after welding */
    size_t weld_orders;         /* prism orders changed so that a weld keeps them positive */
} sm_shell_stats;

/* Fractions s[0..L] along each extrusion (s[0] = 0, s[L] = 1) for L layers. */
void sm_shell_layer_fractions(int layers, sm_spacing spacing, double ratio, double *s);

/* Splits the triangular prism with vertex labels lab[0..2] (bottom, counter-clockwise seen
 * from outside, i.e. outward normal) and lab[3..5] (lab[k+3] below lab[k], toward the
 * inside) into 3 tets: every quad face is cut along the diagonal through its smallest label
 * (Dompierre et al. 1999), so prisms sharing a quad agree. Each tet is ordered to be
 * positive for an undistorted prism. Labels must be distinct. */
void sm_prism_split(const uint32_t lab[6], uint32_t tets[3][4]);

/* Fraction of vertex v's extrusion at the end of layer l: s[l] (sm_shell_layer_fractions of
 * o), or with o->vlayers min(l, L_v) / L_v. */
double sm_shell_frac(const sm_shell_opts *o, const double *s, size_t l, size_t v);

/* Prism orders. The split of prism (t, l) follows an order of triangle t's three corners:
 * each side quad is cut along the diagonal from the bottom of its earlier corner to the top
 * of its later one, so the earliest corner's bottom is the smallest label of
 * sm_prism_split. An order is a byte: bits 2k, 2k + 1 hold the rank (0, 1, 2) of corner k.
 * Orders must agree on every shared edge (the two prisms then cut their common quad alike:
 * a conforming mesh); an order is total, so its three diagonals never form a cycle and
 * every prism splits into 3 tets. The default order puts corners whose extrusion has zero
 * length first, then follows the vertex index: the tet on the input triangle then has a
 * moved apex (a pyramid where a corner stays on the surface), so no input triangle loses
 * its tet while one of its corners moves. */
uint8_t sm_shell_default_order(const sm_extrusion *e, const uint32_t tri[3]);

/* The 3 tets of layer l of triangle t's prism as labels (layer * nv + vertex), positive for
 * an undistorted prism, in the order of sm_prism_split. ord: per-triangle orders, or NULL
 * for the default order. */
void sm_shell_prism_tets(const sm_mesh *m, const sm_extrusion *e, const uint8_t *ord,
                         size_t t, size_t l, uint32_t tets[3][4]);

/* The same for an explicit order byte. */
void sm_shell_prism_tets_order(const sm_mesh *m, uint8_t order, size_t t, size_t l,
                               uint32_t tets[3][4]);

/* Raises element quality by the free choice of side diagonals: greedy passes over the
 * surface edges flip an edge's diagonal (swap its two corners in both triangles' orders,
 * allowed only where they are adjacent in both, so that every order stays total: no cycle)
 * when that raises the smaller of the two prisms' smallest dihedral angles and every tet of
 * both prisms stays positive by the exact predicate (each input triangle keeping its tet).
 * Positions come from the built shell: label l is at tm->p[label_point[l]] (as returned by
 * sm_shell_build); tets whose labels map to a repeated point are welded away. ord (nt bytes)
 * holds the current orders and receives the new ones. Returns the number of flips in
 * *flips. The result must be validated again (crossings do not depend on the diagonals,
 * but the validator's fold checks do). */
sm_status sm_shell_improve_order(const sm_mesh *m, const sm_shell_opts *o, const sm_tetmesh *tm,
                                 const uint32_t *label_point, uint8_t *ord, size_t *flips);

/* Prisms with a welded inner point whose split under ord is not positive (a flat or
 * inverted tet, or the input triangle's tet welded away) take another of their 6 orders
 * where one makes them positive without making a positive neighbour not positive (the
 * neighbours across each changed edge take the matching swap, so the split stays
 * conforming); only prisms where a tet with a label flagged in welded ((layers + 1) nv
 * bytes: the label was welded) is not positive are looked at. Label l is at
 * pts[3 * label_point[l]] (labels of the build: the first nv are the surface). ord (nt
 * bytes) is updated; *changed counts the prisms whose order changed. */
sm_status sm_shell_weld_orders(const sm_mesh *m, const sm_shell_opts *o, const double *pts,
                               const uint32_t *label_point, const unsigned char *welded,
                               uint8_t *ord, size_t *changed);

/* The shell tm (built by sm_shell_build with the same mesh and layers; label_point its
 * label map) split again with the orders o->order (not NULL, else SM_EINVAL): the same points and welds, each prism's
 * tets from its new order, tets with a repeated point dropped. label_point is updated for
 * the result (points no tet uses any more are removed). Sets *out = NULL first. */
sm_status sm_shell_resplit(const sm_mesh *m, const sm_shell_opts *o, const sm_tetmesh *tm,
                           uint32_t *label_point, sm_tetmesh **out);

/* Shortens extrusion lengths (in place) until every tet of every prism layer is positively
 * oriented; vertices whose tets cannot be made positive end with length 0. */
sm_status sm_shell_fix_inverted(const sm_mesh *m, const sm_shell_opts *o, sm_extrusion *e,
                                sm_shell_stats *st);

/* Builds the layered, split, welded tet mesh. The first m->nv points are the surface
 * vertices, unchanged. Sets *out = NULL first. label_point (may be NULL; caller-allocated,
 * (layers + 1) * nv entries) receives, for label l * nv + v (vertex v at layer l), the index
 * of the tet mesh point that represents it, or UINT32_MAX if no tet uses it. order_out
 * (NULL, or nt bytes) receives the prism orders the shell is split with: o->order or the
 * default ones, where a weld would flatten a prism another order that keeps it positive
 * (sm_shell_weld_orders); without it the shell is split with o->order or the default. */
sm_status sm_shell_build(const sm_mesh *m, const sm_extrusion *e, const sm_shell_opts *o,
                         sm_tetmesh **out, uint32_t *label_point, uint8_t *order_out,
                         sm_shell_stats *st, sm_report *r);

#endif
