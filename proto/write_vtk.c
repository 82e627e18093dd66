/* shellmesh: legacy VTK 4.2 writer (BINARY, big-endian as the format demands): POINTS double,
 * CELLS as "4 a b c d" int records, CELL_TYPES 10, CELL_DATA scalars "layer" and
 * "triangle". Every binary block ends with a newline before the next keyword. */
#include "write_impl.h"
#include <stdint.h>

static void sm__vtk_scalars(sm__out *o, const char *name, const int32_t *v, size_t n)
{
    sm__out_fmt(o, "SCALARS %s int 1\nLOOKUP_TABLE default\n", name);
    for (size_t i = 0; i < n && sm__out_ok(o); i++)
        sm__out_u32(o, (uint32_t)(v ? v[i] : 0), SM__BE);
    sm__out_str(o, "\n");
}

sm_status sm__write_vtk(const sm_tetmesh *m, sm__out *o)
{
    /* Legacy readers hold point ids and the CELLS size (5 ints per tet) in a C int. */
    if (m->np > INT32_MAX || m->ntet > INT32_MAX / 5)
        return SM_ELIMIT;
    sm__out_str(o, "# vtk DataFile Version 4.2\n"
                   "shellmesh tetrahedral shell\n"
                   "BINARY\n"
                   "DATASET UNSTRUCTURED_GRID\n");
    sm__out_fmt(o, "POINTS %zu double\n", m->np);
    for (size_t i = 0; i < 3 * m->np && sm__out_ok(o); i++)
        sm__out_f64(o, m->p[i], SM__BE);
    sm__out_str(o, "\n");
    sm__out_fmt(o, "CELLS %zu %zu\n", m->ntet, 5 * m->ntet);
    for (size_t i = 0; i < m->ntet && sm__out_ok(o); i++) {
        sm__out_u32(o, 4, SM__BE);
        for (int k = 0; k < 4; k++)
            sm__out_u32(o, m->tet[4 * i + (size_t)k], SM__BE);
    }
    sm__out_str(o, "\n");
    sm__out_fmt(o, "CELL_TYPES %zu\n", m->ntet);
    for (size_t i = 0; i < m->ntet && sm__out_ok(o); i++)
        sm__out_u32(o, 10, SM__BE);
    sm__out_str(o, "\n");
    sm__out_fmt(o, "CELL_DATA %zu\n", m->ntet);
    sm__vtk_scalars(o, "layer", m->layer, m->ntet);
    if (m->tri)
        sm__vtk_scalars(o, "triangle", m->tri, m->ntet);
    return SM_OK;
}
