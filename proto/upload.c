/* shellmesh: mesh uploads for the daemon (see upload.h). */
#include "upload.h"
#include <stdint.h>
#include <string.h>
#include <strings.h>
#include "read_impl.h"

static const unsigned char tag_magic[5] = {'S', 'M', 'U', 'P', '1'};

static const struct {
    const char *type;
    sm_mesh_format f;
} media[] = {
    {"application/x-draco", SM_MESH_DRACO}, {"model/obj", SM_MESH_OBJ},
    {"model/stl", SM_MESH_STL},             {"model/x-ply", SM_MESH_PLY},
    {"model/ply", SM_MESH_PLY},             {"model/x-off", SM_MESH_OFF},
    {"model/off", SM_MESH_OFF},             {"application/octet-stream", SM_MESH_UNKNOWN},
};

int sm_upload_media_format(const char *ct, sm_mesh_format *f)
{
    size_t n;
    if (!ct)
        return 0;
    while (*ct == ' ' || *ct == '\t')
        ct++;
    n = 0;
    while (ct[n] && ct[n] != ';' && ct[n] != ' ' && ct[n] != '\t')
        n++;
    for (size_t i = 0; i < sizeof media / sizeof media[0]; i++)
        if (strlen(media[i].type) == n && strncasecmp(ct, media[i].type, n) == 0) {
            *f = media[i].f;
            return 1;
        }
    return 0;
}

const char *sm_upload_media_type(sm_mesh_format f)
{
    for (size_t i = 0; i < sizeof media / sizeof media[0]; i++)
        if (media[i].f == f)
            return media[i].type;
    return "application/octet-stream";
}

static const char *format_name(sm_mesh_format f)
{
    switch (f) {
    case SM_MESH_OBJ: return "OBJ";
    case SM_MESH_OFF: return "OFF";
    case SM_MESH_PLY: return "PLY";
    case SM_MESH_STL: return "STL";
    case SM_MESH_DRACO: return "Draco";
    default: return "unknown";
    }
}

sm_status sm_upload_prefilter(sm_mesh_format *f, const void *buf, size_t n,
                              const sm_read_limits *lim, sm_report *r)
{
    const unsigned char *u = buf;
    sm_mesh_format sniffed = sm_mesh_format_sniff(buf, n);
    if (*f == SM_MESH_UNKNOWN) {
        if (sniffed == SM_MESH_UNKNOWN) {
            sm_report_error(r, "the format of the %zu bytes is not recognised (expected OBJ, "
                               "OFF, PLY, STL or Draco); name it with the Content-Type", n);
            return SM_EFORMAT;
        }
        *f = sniffed;
    }
    if (*f == SM_MESH_DRACO)
        return sm_draco_prefilter(buf, n, lim, r);
    if ((sniffed == SM_MESH_DRACO || sniffed == SM_MESH_PLY) && sniffed != *f) {
        sm_report_error(r, "the body is a %s file, not %s as its media type says",
                        format_name(sniffed), format_name(*f));
        return SM_EFORMAT;
    }
    if (*f == SM_MESH_PLY && sniffed != SM_MESH_PLY) {
        sm_report_error(r, "PLY byte 0: no 'ply' line (a PLY file starts with \"ply\" and a "
                           "line break)");
        return SM_EPARSE;
    }
    if (*f == SM_MESH_STL && n >= 84 && sm__stl_is_binary(u, n)) {
        uint32_t nt = (uint32_t)u[80] | (uint32_t)u[81] << 8 | (uint32_t)u[82] << 16 |
                      (uint32_t)u[83] << 24;
        if (lim && lim->max_triangles && nt > lim->max_triangles) {
            sm_report_error(r, "STL (binary) byte 80: %u triangles exceed the max_triangles "
                               "limit of %zu", nt, lim->max_triangles);
            return SM_ELIMIT;
        }
    }
    return SM_OK;
}

void sm_upload_tag(unsigned char *tag, sm_mesh_format f)
{
    memcpy(tag, tag_magic, sizeof tag_magic);
    tag[5] = (unsigned char)f;
    tag[6] = 0;
    tag[7] = 0;
}

sm_status sm_upload_decode_safe(const void *buf, size_t n, const sm_read_limits *lim,
                                const sm_draco_sandbox *sb, sm_mesh **out, sm_report *r)
{
    const unsigned char *u = buf;
    *out = NULL;
    if (buf && n >= SM_UPLOAD_TAG_LEN && memcmp(u, tag_magic, sizeof tag_magic) == 0 &&
        u[6] == 0 && u[7] == 0) {
        sm_mesh_format f = (sm_mesh_format)u[5];
        if (f != SM_MESH_OBJ && f != SM_MESH_OFF && f != SM_MESH_PLY && f != SM_MESH_STL &&
            f != SM_MESH_DRACO) {
            sm_report_error(r, "upload tag names unknown format %u", (unsigned)u[5]);
            return SM_EINTERNAL;
        }
        return sm_mesh_decode_safe(u + SM_UPLOAD_TAG_LEN, n - SM_UPLOAD_TAG_LEN, f, lim, sb,
                                   out, r);
    }
    return sm_mesh_decode_safe(buf, n, SM_MESH_DRACO, lim, sb, out, r);
}
