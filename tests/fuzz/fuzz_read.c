/* Fuzz harness: the other mesh readers (OBJ, OFF, PLY ASCII / binary, STL ASCII / binary),
 * then the input checks and repair. The first byte picks the format (or sniffing); Draco is
 * left to fuzz_draco (its in-process decoder is for trusted files only). */
#include <stdlib.h>
#include "../../core/mesh.h"
#include "../../core/repair.h"
#include "../../proto/read.h"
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
                                          SM_MESH_PLY, SM_MESH_STL};
    sm_read_limits lim = {0, 0, 0};   /* the CLI's limits: none but what the format implies */
    sm_mesh_format f;
    sm_report rep;
    sm_mesh *m = NULL;
    sm_status st;
    if (size < 1)
        return 0;
    f = fmts[data[0] % 5];
    data++;
    size--;
    if (f == SM_MESH_UNKNOWN && sm_mesh_format_sniff(data, size) == SM_MESH_DRACO)
        return 0;
    sm_report_init(&rep);
    st = sm_read_mesh_memory(data, size, f, &lim, &m, &rep);
    if (st != SM_OK) {
        if (m || rep.error[0] == '\0')
            abort();   /* a refusal leaves no mesh and says why */
        return 0;
    }
    if (!m)
        abort();
    sm_report_init(&rep);
    st = sm_repair(m, NULL, NULL, &rep);
    if (st != SM_OK && rep.error[0] == '\0')
        abort();
    if (st == SM_OK)
        for (size_t i = 0; i < 3 * m->nt; i++)
            if (m->t[i] >= m->nv)
                abort();   /* repair promises valid indices */
    sm_mesh_destroy(m);
    return 0;
}
