/* shelld: streams a tet mesh (or any producer's output, e.g. a preview PNG) to an HTTP client
 * without a second copy in memory. A writer thread runs sm_write_tets() (or the producer) into
 * a bounded ring buffer; the HTTP content reader drains it and sleeps (suspends its
 * connection) when it is empty; each side wakes the other. */
#ifndef SM_RSTREAM_H
#define SM_RSTREAM_H
#include <stddef.h>
#include <sys/types.h>
#include "../core/mesh.h"
#include "../proto/write.h"

typedef struct sm_rstream sm_rstream;

typedef struct sm_rstream_hooks {
    /* The reader was told to wait (sm_rstream_read returned 0) and data or the end arrived.
     * Called without locks from the writer thread. */
    void (*wake)(void *ud);
    /* Both sides are finished: the mesh is no longer used. sent = bytes handed to the
     * reader, st = the writer's status. Called once, from whichever side ends last. */
    void (*finalize)(void *ud, size_t sent, sm_status st);
    void *ud;
} sm_rstream_hooks;

/* Writes the whole stream through sink and returns its status (SM_EIO once the reader is
 * gone). Runs on the writer thread. */
typedef sm_status (*sm_rstream_produce_fn)(void *ctx, const sm_sink *sink);

/* Starts the writer thread on m (which must stay valid until finalize). cap: ring bytes.
 * Sets *out = NULL first; SM_ENOMEM or SM_EINTERNAL (no thread); finalize is not called on
 * failure. */
sm_status sm_rstream_start(const sm_tetmesh *m, sm_tet_format f, size_t cap,
                           const sm_rstream_hooks *hooks, sm_rstream **out);
/* The same with produce(ctx, sink) as the writer; ctx must stay valid until finalize. */
sm_status sm_rstream_start_fn(sm_rstream_produce_fn produce, void *ctx, size_t cap,
                              const sm_rstream_hooks *hooks, sm_rstream **out);
/* Reader: copies up to max bytes. Returns > 0 bytes copied; 0 when nothing is ready, after
 * calling suspend(arg) under the stream lock (the next wake() follows it); -1 at the end;
 * -2 when the writer failed. */
ssize_t sm_rstream_read(sm_rstream *s, char *buf, size_t max, void (*suspend)(void *arg),
                        void *arg);
/* The reader is gone (finished or the client vanished): the writer stops at its next write.
 * s must not be used afterwards. */
void sm_rstream_release(sm_rstream *s);

#endif
