/* shellmesh: union-find over uint32 indices (path halving), shared by the modules that
 * group points, cells or faces. */
#ifndef SM_UF_H
#define SM_UF_H
#include <stdint.h>

/* the root of x's set; parent[r] == r for a root */
static inline uint32_t sm_uf_find(uint32_t *parent, uint32_t x)
{
    while (parent[x] != x) {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    return x;
}

#endif
