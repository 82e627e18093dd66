/* shellmesh: internals shared by the tet and surface writers: a bounded output buffer in
 * front of a sink (with an optional streaming base64 stage) and explicit-endian binary
 * helpers. Not a public interface. */
#ifndef SM_WRITE_IMPL_H
#define SM_WRITE_IMPL_H
#include <stddef.h>
#include <stdint.h>
#include "write.h"

#define SM__OUT_CHUNK ((size_t)64 * 1024)   /* default sink call size, bytes */

enum { SM__LE = 0, SM__BE = 1 };

/* Output buffer. The first failure (sink error, formatting overflow) is kept in status and
 * turns every later call into a no-op, so writers only test sm__out_ok() in their loops. */
typedef struct sm__out {
    const sm_sink *sink;
    unsigned char *buf;
    size_t cap, len;
    size_t total;             /* bytes handed to the sink so far */
    sm_status status;
    int b64;                  /* 1 while bytes are base64-encoded on the way out */
    int b64n;                 /* pending input bytes (0..2) */
    unsigned char b64in[3];
} sm__out;

/* cap = sink call size (>= 1). SM_ENOMEM when the buffer cannot be allocated. */
sm_status sm__out_init(sm__out *o, const sm_sink *sink, size_t cap);
/* Flushes what is left and frees the buffer; returns the first failure or SM_OK. */
sm_status sm__out_finish(sm__out *o);

static inline int sm__out_ok(const sm__out *o) { return o->status == SM_OK; }

void sm__out_bytes(sm__out *o, const void *p, size_t n);
void sm__out_str(sm__out *o, const char *s);
/* printf into the stream; one call must produce fewer than 512 characters. */
void sm__out_fmt(sm__out *o, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
void sm__out_u8(sm__out *o, unsigned v);
void sm__out_u32(sm__out *o, uint32_t v, int order);
void sm__out_u64(sm__out *o, uint64_t v, int order);
void sm__out_f64(sm__out *o, double x, int order);
/* Between begin and end, every byte written is base64-encoded (RFC 4648, no line breaks);
 * end adds the padding of the final group. */
void sm__out_b64_begin(sm__out *o);
void sm__out_b64_end(sm__out *o);

/* Layer of tet i (0 when the mesh has no layer array) and the layer count to declare:
 * max(nlayers, 1). */
static inline int32_t sm__tet_layer(const sm_tetmesh *m, size_t i)
{
    return m->layer ? m->layer[i] : 0;
}
static inline int sm__tet_nlayers(const sm_tetmesh *m)
{
    return m->nlayers > 0 ? m->nlayers : 1;
}

/* Format writers; the mesh has been validated (indices < np, 0 <= layer < nlayers). */
sm_status sm__write_msh(const sm_tetmesh *m, int binary, sm__out *o);
sm_status sm__write_vtu(const sm_tetmesh *m, sm__out *o);
sm_status sm__write_vtk(const sm_tetmesh *m, sm__out *o);
sm_status sm__write_medit(const sm_tetmesh *m, sm__out *o);
sm_status sm__write_node(const sm_tetmesh *m, sm__out *o);
sm_status sm__write_ele(const sm_tetmesh *m, sm__out *o);

/* sm_write_tets() with an explicit sink call size (tests compare chunk sizes) and a report
 * for validation messages (r may be NULL). */
sm_status sm__write_tets_chunked(const sm_tetmesh *m, sm_tet_format f, const sm_sink *sink,
                                 size_t chunk, sm_report *r);

/* Streams a sink into a newly created file at path (mode 0644 before umask); on failure the
 * partial file is removed and r names the path and the OS error. */
typedef sm_status (*sm__produce_fn)(void *ud, const sm_sink *sink, sm_report *r);
sm_status sm__write_file(const char *path, sm__produce_fn produce, void *ud, sm_report *r);

#endif
