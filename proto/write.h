/* shellmesh: tet mesh writers. Each writer streams through a sink in bounded chunks, so a
 * daemon can send a mesh without holding a second copy of it in memory.
 * Formats: Gmsh MSH 4.1 binary and ASCII, VTU (XML, inline base64 binary, UInt64 headers),
 * legacy VTK 4.2 (binary, big-endian), MEDIT .mesh, TetGen .node/.ele (1-based). ASCII
 * coordinates are %.17g (bit-exact round trip). Cell data: layer and source surface triangle
 * where the format can hold it (MSH: one volume entity per layer, entity tag = physical tag =
 * layer + 1 named "layer_<n>", elements grouped by layer in stable order and tagged in file
 * order, $ElementData "triangle"; VTU/VTK: Int32 "layer" and "triangle" cell arrays; MEDIT:
 * reference = layer + 1; .ele: attribute = layer).
 * Errors: SM_EINVAL (missing arrays, index >= np, layer outside [0, max(nlayers, 1)), checked
 * before anything is written), SM_EFORMAT, SM_ENOMEM, SM_ELIMIT (counts beyond a format's int
 * fields), SM_EIO (the sink returned nonzero; the writer stops at once). A NULL layer array
 * means layer 0 everywhere; a NULL tri array omits the triangle data. */
#ifndef SM_WRITE_H
#define SM_WRITE_H
#include <stddef.h>
#include "../core/mesh.h"
#include "../core/report.h"

/* Returns 0 on success; nonzero aborts the writer with SM_EIO. */
typedef int (*sm_sink_fn)(void *ud, const void *buf, size_t n);
typedef struct sm_sink {
    sm_sink_fn write;
    void *ud;
} sm_sink;

typedef enum sm_tet_format {
    SM_TET_UNKNOWN = 0,
    SM_TET_MSH,        /* Gmsh 4.1 binary */
    SM_TET_MSH_ASCII,  /* Gmsh 4.1 ASCII */
    SM_TET_VTU,
    SM_TET_VTK,
    SM_TET_MEDIT,
    SM_TET_NODE,       /* TetGen .node only */
    SM_TET_ELE         /* TetGen .ele only */
} sm_tet_format;

/* "msh", "msh-ascii", "vtu", "vtk", "mesh", "node", "ele" -> format; UNKNOWN otherwise. */
sm_tet_format sm_tet_format_from_name(const char *name);
/* From a path's extension (.msh .vtu .vtk .mesh .node .ele); ascii selects MSH ASCII. */
sm_tet_format sm_tet_format_from_path(const char *path, int ascii);
/* MIME type suitable for an HTTP response. */
const char *sm_tet_format_mime(sm_tet_format f);

sm_status sm_write_tets(const sm_tetmesh *m, sm_tet_format f, const sm_sink *sink);
/* Writes to a file; SM_TET_NODE writes path and the matching .ele beside it (x.node -> x.ele,
 * any other name gets ".ele" appended). Nothing is created for an invalid mesh; a failed write
 * removes its partial file(s). r names the path and the OS error. */
sm_status sm_write_tets_file(const sm_tetmesh *m, const char *path, sm_tet_format f,
                             sm_report *r);
/* Surface writer for the inner (extruded) surface, by extension: .obj (ASCII, %.17g), .ply
 * (binary little-endian, double coordinates) or .drc (sm_draco_encode, default quantisation).
 * SM_EFORMAT for another extension, SM_EINDEX for a triangle index >= nv. */
sm_status sm_write_surface_file(const sm_mesh *m, const char *path, sm_report *r);

#endif
