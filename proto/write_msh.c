/* shellmesh: Gmsh MSH 4.1 writer, binary (little-endian, size_t = 8 bytes) and ASCII.
 * One discrete volume entity per layer (entity tag = physical tag = layer + 1, named
 * "layer_<n>"); all nodes sit in one block on volume 1; elements (type 4) are grouped by
 * layer in a stable order and tagged 1..ntet in file order; $ElementData "triangle" holds
 * the source surface triangle of each element in the same order. */
#include "write_impl.h"
#include "../core/alloc.h"
#include <stdint.h>
#include <string.h>

typedef struct sm__msh_layer {
    size_t count, first, last;   /* tets of this layer lie in [first, last] */
    double lo[3], hi[3];         /* bounding box of their nodes */
} sm__msh_layer;

static void sm__msh_scan(const sm_tetmesh *m, sm__msh_layer *ls, int nl)
{
    for (int l = 0; l < nl; l++)
        memset(&ls[l], 0, sizeof ls[l]);
    for (size_t i = 0; i < m->ntet; i++) {
        sm__msh_layer *L = &ls[sm__tet_layer(m, i)];
        for (int k = 0; k < 4; k++) {
            const double *p = m->p + 3 * (size_t)m->tet[4 * i + (size_t)k];
            for (int c = 0; c < 3; c++) {
                if ((L->count == 0 && k == 0) || p[c] < L->lo[c])
                    L->lo[c] = p[c];
                if ((L->count == 0 && k == 0) || p[c] > L->hi[c])
                    L->hi[c] = p[c];
            }
        }
        if (L->count == 0)
            L->first = i;
        L->last = i;
        L->count++;
    }
}

/* Writes a size_t field: binary u64 or ASCII decimal followed by sep. */
static void sm__msh_size(sm__out *o, int binary, uint64_t v, const char *sep)
{
    if (binary)
        sm__out_u64(o, v, SM__LE);
    else
        sm__out_fmt(o, "%llu%s", (unsigned long long)v, sep);
}

static void sm__msh_int(sm__out *o, int binary, int32_t v, const char *sep)
{
    if (binary)
        sm__out_u32(o, (uint32_t)v, SM__LE);
    else
        sm__out_fmt(o, "%d%s", (int)v, sep);
}

static void sm__msh_double(sm__out *o, int binary, double x, const char *sep)
{
    if (binary)
        sm__out_f64(o, x, SM__LE);
    else
        sm__out_fmt(o, "%.17g%s", x, sep);
}

static void sm__msh_header(sm__out *o, int binary, int nl)
{
    sm__out_str(o, "$MeshFormat\n");
    if (binary) {
        sm__out_str(o, "4.1 1 8\n");
        sm__out_u32(o, 1, SM__LE);   /* endianness marker */
        sm__out_str(o, "\n");
    } else {
        sm__out_str(o, "4.1 0 8\n");
    }
    sm__out_str(o, "$EndMeshFormat\n");
    /* $PhysicalNames is ASCII in both variants. */
    sm__out_fmt(o, "$PhysicalNames\n%d\n", nl);
    for (int l = 0; l < nl; l++)
        sm__out_fmt(o, "3 %d \"layer_%d\"\n", l + 1, l + 1);
    sm__out_str(o, "$EndPhysicalNames\n");
}

static void sm__msh_entities(sm__out *o, int binary, const sm__msh_layer *ls, int nl)
{
    sm__out_str(o, "$Entities\n");
    for (int d = 0; d < 3; d++)
        sm__msh_size(o, binary, 0, " ");
    sm__msh_size(o, binary, (uint64_t)nl, "\n");
    for (int l = 0; l < nl; l++) {
        sm__msh_int(o, binary, l + 1, " ");
        for (int c = 0; c < 3; c++)
            sm__msh_double(o, binary, ls[l].lo[c], " ");
        for (int c = 0; c < 3; c++)
            sm__msh_double(o, binary, ls[l].hi[c], " ");
        sm__msh_size(o, binary, 1, " ");          /* one physical tag */
        sm__msh_int(o, binary, l + 1, " ");
        sm__msh_size(o, binary, 0, "\n");         /* no bounding surfaces */
    }
    sm__out_str(o, binary ? "\n$EndEntities\n" : "$EndEntities\n");
}

static void sm__msh_nodes(const sm_tetmesh *m, sm__out *o, int binary)
{
    uint64_t np = m->np;
    sm__out_str(o, "$Nodes\n");
    sm__msh_size(o, binary, np ? 1 : 0, " ");
    sm__msh_size(o, binary, np, " ");
    sm__msh_size(o, binary, np ? 1 : 0, " ");
    sm__msh_size(o, binary, np, "\n");
    if (np) {
        sm__msh_int(o, binary, 3, " ");   /* entityDim */
        sm__msh_int(o, binary, 1, " ");   /* entityTag */
        sm__msh_int(o, binary, 0, " ");   /* not parametric */
        sm__msh_size(o, binary, np, "\n");
        for (size_t i = 0; i < m->np && sm__out_ok(o); i++)
            sm__msh_size(o, binary, i + 1, "\n");
        for (size_t i = 0; i < m->np && sm__out_ok(o); i++) {
            const double *p = m->p + 3 * i;
            if (binary) {
                for (int c = 0; c < 3; c++)
                    sm__out_f64(o, p[c], SM__LE);
            } else {
                sm__out_fmt(o, "%.17g %.17g %.17g\n", p[0], p[1], p[2]);
            }
        }
    }
    sm__out_str(o, binary ? "\n$EndNodes\n" : "$EndNodes\n");
}

static void sm__msh_elements(const sm_tetmesh *m, sm__out *o, int binary,
                             const sm__msh_layer *ls, int nl)
{
    uint64_t tag = 0, nblocks = 0;
    for (int l = 0; l < nl; l++)
        nblocks += ls[l].count > 0;
    sm__out_str(o, "$Elements\n");
    sm__msh_size(o, binary, nblocks, " ");
    sm__msh_size(o, binary, m->ntet, " ");
    sm__msh_size(o, binary, m->ntet ? 1 : 0, " ");
    sm__msh_size(o, binary, m->ntet, "\n");
    for (int l = 0; l < nl && sm__out_ok(o); l++) {
        if (ls[l].count == 0)
            continue;
        sm__msh_int(o, binary, 3, " ");
        sm__msh_int(o, binary, l + 1, " ");
        sm__msh_int(o, binary, 4, " ");   /* 4-node tetrahedron */
        sm__msh_size(o, binary, ls[l].count, "\n");
        for (size_t i = ls[l].first; i <= ls[l].last && sm__out_ok(o); i++) {
            const uint32_t *t = m->tet + 4 * i;
            if (sm__tet_layer(m, i) != l)
                continue;
            tag++;
            if (binary) {
                sm__out_u64(o, tag, SM__LE);
                for (int k = 0; k < 4; k++)
                    sm__out_u64(o, (uint64_t)t[k] + 1, SM__LE);
            } else {
                sm__out_fmt(o, "%llu %llu %llu %llu %llu\n", (unsigned long long)tag,
                            (unsigned long long)t[0] + 1, (unsigned long long)t[1] + 1,
                            (unsigned long long)t[2] + 1, (unsigned long long)t[3] + 1);
            }
        }
    }
    sm__out_str(o, binary ? "\n$EndElements\n" : "$EndElements\n");
}

/* Element tags are int here (MSH 4.1 post-processing data), hence the caller's size cap. */
static void sm__msh_triangle_data(const sm_tetmesh *m, sm__out *o, int binary,
                                  const sm__msh_layer *ls, int nl)
{
    int32_t tag = 0;
    sm__out_fmt(o, "$ElementData\n1\n\"triangle\"\n1\n0\n3\n0\n1\n%zu\n", m->ntet);
    for (int l = 0; l < nl && sm__out_ok(o); l++) {
        if (ls[l].count == 0)
            continue;
        for (size_t i = ls[l].first; i <= ls[l].last && sm__out_ok(o); i++) {
            if (sm__tet_layer(m, i) != l)
                continue;
            tag++;
            if (binary) {
                sm__out_u32(o, (uint32_t)tag, SM__LE);
                sm__out_f64(o, (double)m->tri[i], SM__LE);
            } else {
                sm__out_fmt(o, "%d %d\n", (int)tag, (int)m->tri[i]);
            }
        }
    }
    sm__out_str(o, binary ? "\n$EndElementData\n" : "$EndElementData\n");
}

sm_status sm__write_msh(const sm_tetmesh *m, int binary, sm__out *o)
{
    int nl = sm__tet_nlayers(m);
    sm__msh_layer *ls;
    if (m->ntet > INT32_MAX)
        return SM_ELIMIT;
    ls = sm_malloc_array((size_t)nl, sizeof *ls);
    if (!ls)
        return SM_ENOMEM;
    sm__msh_scan(m, ls, nl);
    sm__msh_header(o, binary, nl);
    sm__msh_entities(o, binary, ls, nl);
    sm__msh_nodes(m, o, binary);
    sm__msh_elements(m, o, binary, ls, nl);
    if (m->tri && m->ntet)
        sm__msh_triangle_data(m, o, binary, ls, nl);
    sm_free(ls);
    return SM_OK;
}
