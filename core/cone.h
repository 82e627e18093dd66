/* shellmesh: the inward cone of a surface vertex: the directions d with d . m_f > 0 for the
 * inward unit normals m_f of all its triangles. A thin shell along directions inside every
 * vertex's cone has positive tets (to first order in the height), so these directions are
 * the shell's fallback (the small QP of Jiang et al. 2020: min |x|^2 s.t. x . m_f >= 1). */
#ifndef SM_CONE_H
#define SM_CONE_H
#include <stddef.h>

/* The unit direction d maximising min_f d . m_f over the k unit vectors m[3 * f .. 3 * f + 2]
 * (k >= 1), and that margin. It is the minimum-norm point x of the convex hull of the m_f
 * (Gilbert's algorithm on simplices of at most 4 points): d = x / |x|, margin = |x|. If the
 * origin is in the hull (the cone is empty), returns 0 and d is the last iterate's direction
 * (or m_0). */
double sm_cone_direction(const double *m, size_t k, double d[3]);

/* min_f d . m_f: the margin of a given unit direction (negative outside the cone). */
double sm_cone_margin(const double *m, size_t k, const double d[3]);

#endif
