/* shellmesh (internal): undirected edge table of a triangle list. Every edge lists the
 * half-edges that use it; built in O(n) by bucketing half-edges on their lower vertex. */
#ifndef SM_EDGES_H
#define SM_EDGES_H
#include <stddef.h>
#include <stdint.h>
#include "status.h"

/* Half-edge h = 3 * t + k of triangle t runs from t[k] to t[(k + 1) % 3]. */
typedef struct sm__edges {
    size_t ne;          /* undirected edges, numbered by (lower vertex, higher vertex) */
    uint32_t *he_edge;  /* 3 * nt: the edge of each half-edge */
    uint32_t *off;      /* ne + 1: the half-edges of edge e are he[off[e] .. off[e + 1]) */
    uint32_t *he;       /* 3 * nt half-edge ids grouped by edge, ascending within an edge */
} sm__edges;

/* Builds the table of nt triangles t[3 * nt] over vertices 0 .. nv - 1. Requires valid
 * indices, no repeated index within a triangle, and 3 * nt < UINT32_MAX. On failure
 * (SM_ENOMEM) *e is left empty; sm__edges_free is safe either way. */
sm_status sm__edges_build(const uint32_t *t, size_t nt, size_t nv, sm__edges *e);
void sm__edges_free(sm__edges *e);

static inline size_t sm__edges_uses(const sm__edges *e, size_t edge)
{
    return (size_t)(e->off[edge + 1] - e->off[edge]);
}

#endif
