/* shellmesh: a finished shell as compact bytes, so a store that keeps bytes (the Redis store)
 * can write it in any tet format and render its cut view later, as the in-process store
 * does from the sm_result it holds: the tet mesh (points, tets, layer and source triangle
 * per tet) and the surface the shell was built on.
 *
 * Layout, little-endian, doubles as their IEEE 754 bits (a round trip is bit-exact):
 *    0  8  magic "SMSHELL\0"
 *    8  4  version (1)
 *   12  4  flags: 1 layer array, 2 tri array, 4 surface, 8 the surface's vertices are the
 *          tets' first nsurf points (only its triangles are stored)
 *   16  8  np      24  8  ntet     32  8  nsurf
 *   40  8  nv (surface vertices; 0 without a surface)      48  8  nt (surface triangles)
 *   56  4  nlayers (int32 >= 0)    60  4  reserved (0)
 *   64     p[3 np] f64, surface v[3 nv] f64 (flags 4 without 8), tet[4 ntet] u32,
 *          layer[ntet] i32 (flag 1), tri[ntet] i32 (flag 2), surface t[3 nt] u32 (flag 4)
 *  end  4  CRC-32 (IEEE, as zlib's crc32) of every byte before it */
#ifndef SM_SHELLBIN_H
#define SM_SHELLBIN_H
#include <stddef.h>
#include <stdint.h>
#include "../core/mesh.h"
#include "../core/report.h"
#include "write.h"

#define SM_SHELLBIN_VERSION 1
#define SM_SHELLBIN_HEADER 64   /* bytes before the arrays */

/* Bytes of the binary of (surface, tets) into *out; SM_ELIMIT when that overflows size_t.
 * surface may be NULL; tets may not. */
sm_status sm_shellbin_size(const sm_mesh *surface, const sm_tetmesh *tets, size_t *out);

/* Streams the binary through sink in bounded chunks. surface (the mesh the preview outlines;
 * may be NULL) is stored as triangles only when its vertices are bit for bit the tets'
 * first nsurf points. SM_EINVAL (r says what) for a mesh the reader would refuse: missing
 * arrays, an index out of range, a layer outside [0, max(nlayers, 1)), nsurf > np;
 * SM_ENOMEM; SM_EIO when the sink fails (the writer stops at once). r may be NULL. */
sm_status sm_shellbin_write(const sm_mesh *surface, const sm_tetmesh *tets,
                            const sm_sink *sink, sm_report *r);

/* Decodes len bytes at buf, which are not trusted: every count is checked against len
 * (without overflow), the checksum, every index (tet points < np, surface triangle vertices
 * < nv, nsurf <= np) and layer (in [0, max(nlayers, 1))). Sets *surface = *tets = NULL
 * first; on success the caller owns both (*surface stays NULL when none was stored; a
 * missing layer or tri array stays NULL, as it was written). SM_EFORMAT: not a shell binary
 * or another version; SM_EPARSE: truncated or corrupt; SM_ENOMEM. r says which and where. */
sm_status sm_shellbin_read(const void *buf, size_t len, sm_mesh **surface, sm_tetmesh **tets,
                           sm_report *r);

/* CRC-32 of n bytes continuing from crc (0 to start), the checksum the trailer holds. */
uint32_t sm_shellbin_crc32(uint32_t crc, const void *p, size_t n);

#endif
