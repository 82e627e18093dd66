/* Fuzz harness: untrusted Draco, the daemon's path. The header pre-filter, then (if it
 * passes) the sandboxed decode in a forked child under small limits, then the input checks
 * and repair of the decoded mesh. Nothing may crash, leak or grow without bound in this
 * process; a hostile stream may only cost the child. */
#include <stdlib.h>
#include "../../core/mesh.h"
#include "../../core/repair.h"
#include "../../proto/draco.h"
#include "fuzz.h"

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    (void)argc;
    (void)argv;
    return 0;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    sm_read_limits lim = {1u << 20, 100000, 400000};
    sm_draco_sandbox sb = {(size_t)256 << 20, 2};
    sm_report rep;
    sm_mesh *m = NULL;
    sm_status st;
    sm_report_init(&rep);
    st = sm_draco_prefilter(data, size, &lim, &rep);
    if (st != SM_OK) {
        if (rep.error[0] == '\0')
            abort();   /* every refusal says why */
        return 0;
    }
    sm_report_init(&rep);
    st = sm_draco_decode_safe(data, size, &lim, &sb, &m, &rep);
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
    sm_report_init(&rep);
    st = sm_repair(m, NULL, NULL, &rep);
    if (st != SM_OK && rep.error[0] == '\0')
        abort();
    sm_mesh_destroy(m);
    return 0;
}
