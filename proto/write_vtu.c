/* shellmesh: VTK XML UnstructuredGrid (.vtu) writer. Inline binary: each DataArray is one
 * base64 stream of a UInt64 byte count followed by little-endian data (VTKFile version 1.0,
 * header_type UInt64). Cells are type 10 (tetra); cell data Int32 "layer" and "triangle".
 * Connectivity and offsets are Int32 when they fit, Int64 otherwise. */
#include "write_impl.h"
#include <stdint.h>

static void sm__vtu_array_begin(sm__out *o, const char *type, const char *name, int ncomp,
                                uint64_t nbytes)
{
    sm__out_fmt(o, "        <DataArray type=\"%s\" Name=\"%s\"", type, name);
    if (ncomp > 1)
        sm__out_fmt(o, " NumberOfComponents=\"%d\"", ncomp);
    sm__out_str(o, " format=\"binary\">\n          ");
    sm__out_b64_begin(o);
    sm__out_u64(o, nbytes, SM__LE);
}

static void sm__vtu_array_end(sm__out *o)
{
    sm__out_b64_end(o);
    sm__out_str(o, "\n        </DataArray>\n");
}

/* Writes v as Int32 or Int64 little-endian. */
static void sm__vtu_int(sm__out *o, uint64_t v, int wide)
{
    if (wide)
        sm__out_u64(o, v, SM__LE);
    else
        sm__out_u32(o, (uint32_t)v, SM__LE);
}

sm_status sm__write_vtu(const sm_tetmesh *m, sm__out *o)
{
    int wide_conn = m->np > INT32_MAX;
    int wide_off = m->ntet > INT32_MAX / 4;
    size_t cw = wide_conn ? 8 : 4, ow = wide_off ? 8 : 4;

    sm__out_str(o, "<?xml version=\"1.0\"?>\n"
                   "<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" "
                   "byte_order=\"LittleEndian\" header_type=\"UInt64\">\n"
                   "  <UnstructuredGrid>\n");
    sm__out_fmt(o, "    <Piece NumberOfPoints=\"%zu\" NumberOfCells=\"%zu\">\n", m->np,
                m->ntet);

    sm__out_str(o, "      <Points>\n");
    sm__vtu_array_begin(o, "Float64", "Points", 3, (uint64_t)m->np * 24);
    for (size_t i = 0; i < 3 * m->np && sm__out_ok(o); i++)
        sm__out_f64(o, m->p[i], SM__LE);
    sm__vtu_array_end(o);
    sm__out_str(o, "      </Points>\n");

    sm__out_str(o, "      <Cells>\n");
    sm__vtu_array_begin(o, wide_conn ? "Int64" : "Int32", "connectivity", 1,
                        (uint64_t)m->ntet * 4 * cw);
    for (size_t i = 0; i < 4 * m->ntet && sm__out_ok(o); i++)
        sm__vtu_int(o, m->tet[i], wide_conn);
    sm__vtu_array_end(o);
    sm__vtu_array_begin(o, wide_off ? "Int64" : "Int32", "offsets", 1,
                        (uint64_t)m->ntet * ow);
    for (size_t i = 0; i < m->ntet && sm__out_ok(o); i++)
        sm__vtu_int(o, 4 * ((uint64_t)i + 1), wide_off);
    sm__vtu_array_end(o);
    sm__vtu_array_begin(o, "UInt8", "types", 1, (uint64_t)m->ntet);
    for (size_t i = 0; i < m->ntet && sm__out_ok(o); i++)
        sm__out_u8(o, 10);
    sm__vtu_array_end(o);
    sm__out_str(o, "      </Cells>\n");

    sm__out_str(o, "      <CellData Scalars=\"layer\">\n");
    sm__vtu_array_begin(o, "Int32", "layer", 1, (uint64_t)m->ntet * 4);
    for (size_t i = 0; i < m->ntet && sm__out_ok(o); i++)
        sm__out_u32(o, (uint32_t)sm__tet_layer(m, i), SM__LE);
    sm__vtu_array_end(o);
    if (m->tri) {
        sm__vtu_array_begin(o, "Int32", "triangle", 1, (uint64_t)m->ntet * 4);
        for (size_t i = 0; i < m->ntet && sm__out_ok(o); i++)
            sm__out_u32(o, (uint32_t)m->tri[i], SM__LE);
        sm__vtu_array_end(o);
    }
    sm__out_str(o, "      </CellData>\n"
                   "    </Piece>\n"
                   "  </UnstructuredGrid>\n"
                   "</VTKFile>\n");
    return SM_OK;
}
