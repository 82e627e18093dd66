/* Fuzz harness: a POST /shell mesh upload, the daemon's path for every format. The first byte
 * picks the declared format (OBJ, OFF, PLY, STL, Draco, or sniffed as for
 * application/octet-stream); then the submission checks (sm_upload_prefilter), the tag, the
 * sandboxed decode of the kept upload in a forked child under small limits, and the input
 * checks. A mesh the sandbox accepts must be bit for bit the one the in-process reader gives
 * (Draco excepted: its in-process decoder is for trusted files only). */
#include <stdlib.h>
#include <string.h>
#include "../../core/alloc.h"
#include "../../core/mesh.h"
#include "../../core/repair.h"
#include "../../proto/upload.h"
#include "fuzz.h"

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    (void)argc;
    (void)argv;
    return 0;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static const sm_mesh_format fmts[] = {SM_MESH_UNKNOWN, SM_MESH_OBJ, SM_MESH_OFF,
                                          SM_MESH_PLY, SM_MESH_STL, SM_MESH_DRACO};
    sm_read_limits lim = {1u << 20, 100000, 400000};
    sm_draco_sandbox sb = {(size_t)256 << 20, 2};
    sm_mesh_format f;
    sm_report rep;
    sm_mesh *m = NULL, *ref = NULL;
    unsigned char *up;
    sm_status st;
    if (size < 1)
        return 0;
    f = fmts[data[0] % 6];
    data++;
    size--;
    sm_report_init(&rep);
    st = sm_upload_prefilter(&f, data, size, &lim, &rep);
    if (st != SM_OK) {
        if (rep.error[0] == '\0')
            abort();   /* every refusal says why */
        return 0;
    }
    if (f == SM_MESH_UNKNOWN)
        abort();   /* the prefilter resolves the format */
    up = sm_malloc_array(size + SM_UPLOAD_TAG_LEN, 1);
    if (!up)
        return 0;
    sm_upload_tag(up, f);
    if (size)
        memcpy(up + SM_UPLOAD_TAG_LEN, data, size);
    sm_report_init(&rep);
    st = sm_upload_decode_safe(up, size + SM_UPLOAD_TAG_LEN, &lim, &sb, &m, &rep);
    sm_free(up);
    if (st != SM_OK) {
        if (m || rep.error[0] == '\0')
            abort();
        return 0;
    }
    if (!m || m->nv > lim.max_vertices || m->nt > lim.max_triangles)
        abort();
    for (size_t i = 0; i < 3 * m->nv; i++)
        if (!(m->v[i] == m->v[i]) || m->v[i] - m->v[i] != 0)
            abort();   /* decode_safe promises finite positions */
    if (f != SM_MESH_DRACO) {
        sm_report_init(&rep);
        if (sm_read_mesh_memory(data, size, f, &lim, &ref, &rep) != SM_OK || ref->nv != m->nv ||
            ref->nt != m->nt || memcmp(ref->v, m->v, 3 * m->nv * sizeof(double)) != 0 ||
            memcmp(ref->t, m->t, 3 * m->nt * sizeof(uint32_t)) != 0)
            abort();   /* the sandbox hands back exactly what the reader parsed */
        sm_mesh_destroy(ref);
    }
    sm_report_init(&rep);
    st = sm_repair(m, NULL, NULL, &rep);
    if (st != SM_OK && rep.error[0] == '\0')
        abort();
    sm_mesh_destroy(m);
    return 0;
}
