/* shellmesh: surface mesh readers: OBJ, OFF, PLY (ASCII, binary LE/BE), STL (ASCII, binary)
 * and Draco (.drc). Polygons are fan-triangulated. Readers only parse: indices are passed on
 * unchecked beyond what the format itself demands (sm_repair() validates them), coordinates
 * become double precision. */
#ifndef SM_READ_H
#define SM_READ_H
#include <stddef.h>
#include "../core/mesh.h"
#include "../core/report.h"

typedef enum sm_mesh_format {
    SM_MESH_UNKNOWN = 0, SM_MESH_OBJ, SM_MESH_OFF, SM_MESH_PLY, SM_MESH_STL, SM_MESH_DRACO
} sm_mesh_format;

typedef struct sm_read_limits {
    size_t max_bytes;      /* 0 = unlimited */
    size_t max_vertices;   /* 0 = unlimited */
    size_t max_triangles;  /* 0 = unlimited */
} sm_read_limits;

/* Format from a file name's extension (case-insensitive); SM_MESH_UNKNOWN if none fits. */
sm_mesh_format sm_mesh_format_from_name(const char *path);
/* Format from the first bytes (magic numbers / keywords); SM_MESH_UNKNOWN if unsure. */
sm_mesh_format sm_mesh_format_sniff(const void *buf, size_t n);

/* Parses buf[0..n) in the given format (SM_MESH_UNKNOWN = sniff). Sets *out = NULL first.
 * Errors: SM_EPARSE (with line/byte position in r->error), SM_EFORMAT, SM_ELIMIT, SM_ENOMEM.
 * Draco data is decoded in-process here; untrusted Draco goes through sm_draco_decode_safe(). */
sm_status sm_read_mesh_memory(const void *buf, size_t n, sm_mesh_format f,
                              const sm_read_limits *lim, sm_mesh **out, sm_report *r);
/* Reads a whole file and parses it (format by extension, else sniffed). lim may be NULL. */
sm_status sm_read_mesh_file(const char *path, const sm_read_limits *lim, sm_mesh **out,
                            sm_report *r);

#endif
