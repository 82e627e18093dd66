/* shelld: connection limits and deadlines, so that a slow or greedy client cannot starve
 * the others. Limits at accept: --max-conns in all, --max-conns-per-ip per client address,
 * and the last --conn-reserve slots only for addresses holding no connection (new clients
 * still get in when the rest is taken). Deadlines, checked by a sweeper thread every
 * SM_CONNS_SWEEP seconds: a request header (the first, or the next one on a kept-alive
 * connection) must be complete within --header-timeout (capped by --conn-timeout); a
 * request body must average --min-upload-rate bytes/s once it has had --header-timeout.
 * What is over a limit is closed (at accept, or by shutdown() of its socket: the HTTP
 * library then closes it as a vanished client); each is counted in the metrics.
 * Knows nothing of HTTP: http.c reports each connection's phase. Thread-safe. */
#ifndef SM_CONNS_H
#define SM_CONNS_H
#include <stddef.h>
#include <sys/socket.h>
#include "../core/status.h"
#include "config.h"
#include "metrics.h"

#define SM_CONNS_SWEEP 0.25

typedef struct sm_conns sm_conns;
typedef struct sm_conn sm_conn;

/* Starts the sweeper thread unless sweep_thread is 0 (tests call sm_conns_sweep). Sets
 * *out = NULL first; SM_ENOMEM, SM_EINTERNAL (thread). m may be NULL. */
sm_status sm_conns_create(const sm_config *cfg, sm_metrics *m, int sweep_thread,
                          sm_conns **out);
/* Stops the sweeper; connections still listed are freed. NULL is a no-op. */
void sm_conns_destroy(sm_conns *c);

/* Accept policy: 1 to admit a connection from sa, 0 to close it (counted by reason). */
int sm_conns_admit(sm_conns *c, const struct sockaddr *sa, socklen_t len);
/* A connection was set up (fd: its socket, shut down when a deadline passes; -1 for none):
 * listed in the header phase. NULL when out of memory (the connection is then not limited
 * by deadlines, but still counted by nothing: callers pass NULL on to the calls below,
 * which ignore it). */
sm_conn *sm_conns_open(sm_conns *c, int fd, const struct sockaddr *sa, socklen_t len,
                       double now);
/* The connection ended (frees k; before its socket is closed). */
void sm_conns_close(sm_conns *c, sm_conn *k);
/* Phases: a request header arrived (no deadline until the answer); a body is expected (the
 * rate rule applies from now); n more body bytes arrived; the body is done; the answer is
 * done (the next request header is due within --header-timeout). */
void sm_conn_busy(sm_conns *c, sm_conn *k);
void sm_conn_body_start(sm_conns *c, sm_conn *k, double now);
void sm_conn_body_bytes(sm_conns *c, sm_conn *k, size_t n);
void sm_conn_idle(sm_conns *c, sm_conn *k, double now);

/* Shuts down every connection past a deadline at time now (monotonic seconds); returns how
 * many. Called by the sweeper thread. */
size_t sm_conns_sweep(sm_conns *c, double now);
/* Connections open now. */
size_t sm_conns_count(sm_conns *c);

#endif
