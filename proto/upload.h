/* shellmesh: mesh uploads as the daemon keeps them for a job: SM_UPLOAD_TAG_LEN bytes of tag
 * naming the format (written by the daemon, never taken from the client), then the client's
 * bytes unchanged. Media types of the upload formats, the cheap checks made when a body
 * arrives, and the sandboxed decode a worker runs (draco.h, sm_mesh_decode_safe()). */
#ifndef SM_UPLOAD_H
#define SM_UPLOAD_H
#include <stddef.h>
#include "../core/mesh.h"
#include "../core/report.h"
#include "draco.h"
#include "read.h"

#define SM_UPLOAD_TAG_LEN 8

/* 1 if the media type (parameters ignored, case-insensitive) is an accepted upload type, with
 * *f its format: application/x-draco, model/obj, model/stl, model/x-ply (or model/ply),
 * model/x-off (or model/off); application/octet-stream gives SM_MESH_UNKNOWN (sniffed from
 * the bytes). 0 for any other type or NULL. */
int sm_upload_media_format(const char *media_type, sm_mesh_format *f);
/* The media type of a format ("application/octet-stream" for SM_MESH_UNKNOWN). */
const char *sm_upload_media_type(sm_mesh_format f);

/* Checks made before a job is created, header-deep only (the bytes are parsed in the
 * sandbox): *f = SM_MESH_UNKNOWN is resolved by sniffing (SM_EFORMAT if unsure); Draco goes
 * through sm_draco_prefilter(); a body whose magic bytes name another format than *f, a PLY
 * body without its "ply" line and a binary STL claiming more triangles than lim allows are
 * refused (SM_EFORMAT, SM_EPARSE, SM_ELIMIT), each with the reason in r. */
sm_status sm_upload_prefilter(sm_mesh_format *f, const void *buf, size_t n,
                              const sm_read_limits *lim, sm_report *r);

/* Writes the tag for format f (not SM_MESH_UNKNOWN) into tag[0 .. SM_UPLOAD_TAG_LEN). */
void sm_upload_tag(unsigned char *tag, sm_mesh_format f);

/* Decodes a kept upload (tag + bytes) with sm_mesh_decode_safe(); bytes without a tag are
 * Draco (uploads kept before the tag existed). Errors as sm_mesh_decode_safe(). */
sm_status sm_upload_decode_safe(const void *buf, size_t n, const sm_read_limits *lim,
                                const sm_draco_sandbox *sb, sm_mesh **out, sm_report *r);

#endif
