/* shellmesh: Draco mesh decoding and encoding (the C++ library behind a C interface).
 * Untrusted data: sm_draco_prefilter() checks the header and the counts it claims against the
 * input size; sm_draco_decode_safe() decodes in a forked child under RLIMIT_AS / RLIMIT_CPU
 * and validates the result, so a hostile stream costs one child process, never the caller;
 * sm_mesh_decode_safe() runs the OBJ, OFF, PLY and STL readers in the same child. */
#ifndef SM_DRACO_H
#define SM_DRACO_H
#include <stddef.h>
#include "../core/mesh.h"
#include "../core/report.h"
#include "read.h"

/* SM_OK if buf looks like a Draco 2.x triangle-mesh stream whose claimed sizes are plausible
 * for n bytes and within lim; otherwise SM_EPARSE / SM_ELIMIT with the reason. */
sm_status sm_draco_prefilter(const void *buf, size_t n, const sm_read_limits *lim,
                             sm_report *r);
/* Decodes in this process (trusted input only). Triangles use position-value indices, so
 * normal / UV seams stay closed; vertex numbering is the decoder's. Errors as
 * sm_read_mesh_memory(), plus SM_ENONFINITE for NaN / Inf positions. */
sm_status sm_draco_decode(const void *buf, size_t n, const sm_read_limits *lim,
                          sm_mesh **out, sm_report *r);

typedef struct sm_draco_sandbox {
    size_t max_memory;     /* address space the child may add to what is mapped at fork
                              (its RLIMIT_AS = mapped + max_memory), bytes; 0 = 1 GiB */
    unsigned cpu_seconds;  /* RLIMIT_CPU for the child; 0 = 10. The parent also kills it
                              after 2 * cpu_seconds + 5 s of wall-clock time. */
} sm_draco_sandbox;

/* prefilter + decode in a forked child + validation. sb may be NULL for defaults. A child
 * over its memory or CPU limit gives SM_ELIMIT, a crashed child SM_EPARSE, each with a
 * message naming the limit. Safe to call from any thread; in a multi-threaded process start
 * the zygote first (below). */
sm_status sm_draco_decode_safe(const void *buf, size_t n, const sm_read_limits *lim,
                               const sm_draco_sandbox *sb, sm_mesh **out, sm_report *r);
/* The same sandbox for any format of read.h: the child runs the Draco path above or
 * sm_read_mesh_memory() (under lim's vertex and triangle limits; max_bytes is checked here)
 * and hands back double positions bit for bit. f = SM_MESH_UNKNOWN sniffs the first bytes
 * (SM_EFORMAT if that fails). Errors as sm_read_mesh_memory(), plus SM_ELIMIT for a child
 * over a limit and SM_ENONFINITE for NaN / Inf positions. */
sm_status sm_mesh_decode_safe(const void *buf, size_t n, sm_mesh_format f,
                              const sm_read_limits *lim, const sm_draco_sandbox *sb,
                              sm_mesh **out, sm_report *r);

/* The decoding zygote. fork() from a multi-threaded process leaves the child with whatever
 * locks other threads held (malloc's, a sanitizer's, the C++ runtime's), so a long-running
 * multi-threaded caller (shelld) calls sm_draco_zygote_start() once while it is still
 * single-threaded: a helper process is forked then, and every later sm_draco_decode_safe()
 * from any thread has its sandboxed child forked by that helper instead. Without a zygote,
 * or if it died, the caller forks the child itself. The helper ends with
 * sm_draco_zygote_stop() (which kills children still running) or with the caller.
 * sm_draco_zygote_pid() is the helper's pid, -1 when none runs. */
sm_status sm_draco_zygote_start(sm_report *r);
void sm_draco_zygote_stop(void);
int sm_draco_zygote_pid(void);

/* Encodes a triangle mesh (positions quantised to qbits, 0 = lossless-ish 20 bits) into a
 * malloc'ed buffer the caller frees with sm_free(). */
sm_status sm_draco_encode(const sm_mesh *m, int qbits, void **buf, size_t *n, sm_report *r);

#endif
