/* shellmesh: surface writers for the inner (extruded) surface: OBJ (ASCII, %.17g, 1-based),
 * PLY (binary_little_endian 1.0, double x y z, uchar/int index lists) and Draco (through
 * sm_draco_encode, positions quantised to the encoder's default 20 bits). */
#include "draco.h"
#include "write_impl.h"
#include "../core/alloc.h"
#include <stdint.h>
#include <string.h>
#include <strings.h>

typedef enum { SM__SURF_OBJ, SM__SURF_PLY, SM__SURF_DRC } sm__surf_kind;

typedef struct sm__surf_job {
    const sm_mesh *m;
    sm__surf_kind kind;
    const void *bytes;   /* SM__SURF_DRC: the encoded stream */
    size_t nbytes;
} sm__surf_job;

static void sm__surf_obj(const sm_mesh *m, sm__out *o)
{
    sm__out_fmt(o, "# shellmesh inner surface: %zu vertices, %zu triangles\n", m->nv, m->nt);
    for (size_t i = 0; i < m->nv && sm__out_ok(o); i++) {
        const double *p = m->v + 3 * i;
        sm__out_fmt(o, "v %.17g %.17g %.17g\n", p[0], p[1], p[2]);
    }
    for (size_t i = 0; i < m->nt && sm__out_ok(o); i++) {
        const uint32_t *t = m->t + 3 * i;
        sm__out_fmt(o, "f %lu %lu %lu\n", (unsigned long)t[0] + 1, (unsigned long)t[1] + 1,
                    (unsigned long)t[2] + 1);
    }
}

static void sm__surf_ply(const sm_mesh *m, sm__out *o)
{
    sm__out_fmt(o,
                "ply\nformat binary_little_endian 1.0\ncomment shellmesh inner surface\n"
                "element vertex %zu\nproperty double x\nproperty double y\n"
                "property double z\nelement face %zu\n"
                "property list uchar int vertex_indices\nend_header\n",
                m->nv, m->nt);
    for (size_t i = 0; i < 3 * m->nv && sm__out_ok(o); i++)
        sm__out_f64(o, m->v[i], SM__LE);
    for (size_t i = 0; i < m->nt && sm__out_ok(o); i++) {
        sm__out_u8(o, 3);
        for (int k = 0; k < 3; k++)
            sm__out_u32(o, m->t[3 * i + (size_t)k], SM__LE);
    }
}

static sm_status sm__produce_surface(void *ud, const sm_sink *sink, sm_report *r)
{
    const sm__surf_job *j = ud;
    sm__out o;
    sm_status st = sm__out_init(&o, sink, SM__OUT_CHUNK);
    (void)r;
    if (st == SM_OK) {
        if (j->kind == SM__SURF_OBJ)
            sm__surf_obj(j->m, &o);
        else if (j->kind == SM__SURF_PLY)
            sm__surf_ply(j->m, &o);
        else
            sm__out_bytes(&o, j->bytes, j->nbytes);
    }
    return sm__out_finish(&o);
}

sm_status sm_write_surface_file(const sm_mesh *m, const char *path, sm_report *r)
{
    sm__surf_job job;
    const char *dot = path ? strrchr(path, '.') : NULL;
    void *drc = NULL;
    sm_status st = SM_OK;
    memset(&job, 0, sizeof job);
    job.m = m;
    if (!m || !path || (m->nv && !m->v) || (m->nt && !m->t)) {
        sm_report_error(r, "surface writer: missing mesh, arrays or path");
        return SM_EINVAL;
    }
    if (dot && strcasecmp(dot, ".obj") == 0) {
        job.kind = SM__SURF_OBJ;
    } else if (dot && strcasecmp(dot, ".ply") == 0) {
        job.kind = SM__SURF_PLY;
    } else if (dot && strcasecmp(dot, ".drc") == 0) {
        job.kind = SM__SURF_DRC;
    } else {
        sm_report_error(r, "surface writer: %s: unknown extension (use .obj, .ply or .drc)",
                        path);
        return SM_EFORMAT;
    }
    if (m->nv > INT32_MAX) {
        sm_report_error(r, "surface writer: %zu vertices exceed the index range", m->nv);
        return SM_ELIMIT;
    }
    for (size_t i = 0; i < 3 * m->nt; i++)
        if (m->t[i] >= m->nv) {
            sm_report_error(r, "surface writer: triangle %zu references vertex %u of %zu",
                            i / 3, (unsigned)m->t[i], m->nv);
            return SM_EINDEX;
        }
    if (job.kind == SM__SURF_DRC) {
        st = sm_draco_encode(m, 0, &drc, &job.nbytes, r);
        if (st != SM_OK)
            goto done;
        job.bytes = drc;
    }
    st = sm__write_file(path, sm__produce_surface, &job, r);
done:
    sm_free(drc);
    return st;
}
