/* shellmesh: MEDIT / Gamma Mesh Format ASCII writer (.mesh): MeshVersionFormatted 2 (double
 * precision), Dimension 3, Vertices with reference 0, Tetrahedra with reference = layer + 1.
 * Indices are 1-based; coordinates use %.17g so they read back bit-exact. */
#include "write_impl.h"

sm_status sm__write_medit(const sm_tetmesh *m, sm__out *o)
{
    sm__out_fmt(o, "MeshVersionFormatted 2\n\nDimension 3\n\nVertices\n%zu\n", m->np);
    for (size_t i = 0; i < m->np && sm__out_ok(o); i++) {
        const double *p = m->p + 3 * i;
        sm__out_fmt(o, "%.17g %.17g %.17g 0\n", p[0], p[1], p[2]);
    }
    sm__out_fmt(o, "\nTetrahedra\n%zu\n", m->ntet);
    for (size_t i = 0; i < m->ntet && sm__out_ok(o); i++) {
        const uint32_t *t = m->tet + 4 * i;
        sm__out_fmt(o, "%lu %lu %lu %lu %ld\n", (unsigned long)t[0] + 1,
                    (unsigned long)t[1] + 1, (unsigned long)t[2] + 1,
                    (unsigned long)t[3] + 1, (long)sm__tet_layer(m, i) + 1);
    }
    sm__out_str(o, "\nEnd\n");
    return SM_OK;
}
