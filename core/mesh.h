/* shellmesh: triangle surface mesh (positions in double precision) and tet mesh types.
 * Orientation convention: a closed surface is oriented outward, i.e. triangles (a, b, c) are
 * counter-clockwise seen from outside and the signed enclosed volume is positive. */
#ifndef SM_MESH_H
#define SM_MESH_H
#include <stddef.h>
#include <stdint.h>
#include "status.h"

typedef struct sm_mesh {
    size_t nv;    /* vertices */
    size_t nt;    /* triangles */
    double *v;    /* 3 * nv coordinates, owned */
    uint32_t *t;  /* 3 * nt vertex indices, owned; may be out of range before sm_repair() */
} sm_mesh;

/* Allocates a mesh with nv vertices and nt triangles, arrays zeroed. Sets *out = NULL first;
 * on success the caller owns *out and frees it with sm_mesh_destroy(). */
sm_status sm_mesh_create(size_t nv, size_t nt, sm_mesh **out);
/* NULL is a no-op. */
void sm_mesh_destroy(sm_mesh *m);
sm_status sm_mesh_clone(const sm_mesh *m, sm_mesh **out);
/* Shrinks/grows the arrays (contents kept up to the smaller size; new entries zeroed). */
sm_status sm_mesh_resize(sm_mesh *m, size_t nv, size_t nt);

/* Axis-aligned bounds of the vertices; lo = hi = 0 for an empty mesh. */
void sm_mesh_bbox(const sm_mesh *m, double lo[3], double hi[3]);
/* Signed enclosed volume (divergence theorem); positive for an outward closed surface.
 * Requires valid indices. */
double sm_mesh_volume(const sm_mesh *m);
double sm_mesh_area(const sm_mesh *m);
/* Angle-weighted unit vertex normals (outward for an outward mesh) into n[3 * nv]. */
void sm_mesh_vertex_normals(const sm_mesh *m, double *n);
/* Unit face normals (b - a) x (c - a) / |...| into fn[3 * nt] (outward for an outward mesh;
 * 0 for a triangle without area). */
void sm_mesh_face_normals(const sm_mesh *m, double *fn);
/* Vertex -> triangle incidence as CSR: the triangles of vertex v, ascending, are
 * vt[off[v] .. off[v + 1]). Caller-allocated: off[nv + 1], vt[3 * nt]. */
void sm_mesh_vertex_triangles(const sm_mesh *m, size_t *off, uint32_t *vt);

/* A tetrahedral mesh. Every tet is positively oriented: det(p1-p0, p2-p0, p3-p0) > 0.
 * The first nsurf points are the input surface vertices, bit-identical to the input. */
typedef struct sm_tetmesh {
    size_t np;        /* points */
    size_t ntet;      /* tetrahedra */
    size_t nsurf;     /* leading points that are the (unchanged) surface vertices */
    int nlayers;      /* number of prism layers */
    double *p;        /* 3 * np, owned */
    uint32_t *tet;    /* 4 * ntet, owned */
    int32_t *layer;   /* ntet: 0 = outermost layer (touching the surface), owned */
    int32_t *tri;     /* ntet: source surface triangle index, owned */
} sm_tetmesh;

sm_status sm_tetmesh_create(size_t np, size_t ntet, sm_tetmesh **out);
void sm_tetmesh_destroy(sm_tetmesh *m);

/* 1 if tet (a, b, c, d) is inverted or flatter than SM_TET_FLAT_REL: its 6 V relative to
 * the product of its three edges at a. Beyond that the orientation computed in double
 * precision is not trustworthy and the tet is useless as an element. */
#define SM_TET_FLAT_REL 1e-10
int sm_tet_flat_or_inverted(const double a[3], const double b[3], const double c[3],
                            const double d[3]);

/* The largest cosine of the 6 dihedral angles of tet (a, b, c, d) (that of its smallest
 * angle), at most 1; 1 for a tet with a degenerate face. Cheaper than the angle: compare
 * cosines against cos(bound). */
double sm_tet_max_dihedral_cos(const double a[3], const double b[3], const double c[3],
                               const double d[3]);

/* The smallest of the 6 dihedral angles of tet (a, b, c, d), degrees; 0 for a flat one. */
double sm_tet_min_dihedral(const double a[3], const double b[3], const double c[3],
                           const double d[3]);

/* Generalized winding number of q (Jacobson et al. 2013): the solid angles of every
 * triangle over 4 pi (Van Oosterom and Strackee 1983). >= 0.5 is inside an open surface;
 * 1 inside, 0 outside a closed outward one. O(nt). */
double sm_mesh_winding_number(const sm_mesh *m, const double q[3]);

/* 6 * signed volume of tet (a, b, c, d): det(b - a, c - a, d - a). */
double sm_det3(const double a[3], const double b[3], const double c[3], const double d[3]);

#endif
