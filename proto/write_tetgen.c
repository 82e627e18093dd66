/* shellmesh: TetGen .node and .ele writers (ASCII). Indices are 1-based: TetGen takes the
 * numbering base from the first node index, and a comment line states it. .node: no
 * attributes, no boundary markers; .ele: 4 nodes per tet, one region attribute = layer. */
#include "write_impl.h"

sm_status sm__write_node(const sm_tetmesh *m, sm__out *o)
{
    sm__out_fmt(o, "# shellmesh: %zu points, indices start at 1\n%zu 3 0 0\n", m->np, m->np);
    for (size_t i = 0; i < m->np && sm__out_ok(o); i++) {
        const double *p = m->p + 3 * i;
        sm__out_fmt(o, "%zu %.17g %.17g %.17g\n", i + 1, p[0], p[1], p[2]);
    }
    return SM_OK;
}

sm_status sm__write_ele(const sm_tetmesh *m, sm__out *o)
{
    sm__out_fmt(o,
                "# shellmesh: %zu tetrahedra, indices start at 1, attribute = layer\n"
                "%zu 4 1\n",
                m->ntet, m->ntet);
    for (size_t i = 0; i < m->ntet && sm__out_ok(o); i++) {
        const uint32_t *t = m->tet + 4 * i;
        sm__out_fmt(o, "%zu %lu %lu %lu %lu %ld\n", i + 1, (unsigned long)t[0] + 1,
                    (unsigned long)t[1] + 1, (unsigned long)t[2] + 1,
                    (unsigned long)t[3] + 1, (long)sm__tet_layer(m, i));
    }
    return SM_OK;
}
