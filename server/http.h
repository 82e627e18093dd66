/* shelld: the HTTP face: libmicrohttpd daemon, routes, authentication, framing checks,
 * uploads (multipart/form-data or raw application/x-draco), SSE and streamed results.
 * Nothing here does geometry: jobs go to the queue, streams sleep in suspended connections. */
#ifndef SM_HTTP_H
#define SM_HTTP_H
#include "config.h"
#include "metrics.h"
#include "store.h"

typedef struct sm_http sm_http;

/* Binds cfg->host:cfg->port and starts serving; every job route goes to js (store.h), which
 * must outlive h. *port gets the bound port (useful with --port 0). Sets *out = NULL first;
 * on failure err holds the reason. */
sm_status sm_http_start(const sm_config *cfg, sm_jobstore *js, sm_metrics *m, sm_http **out,
                        int *port, char *err, size_t errn);
/* Draining: POST /shell answers 503, /readyz 503. */
void sm_http_drain(sm_http *h);
/* Stops accepting new connections (existing ones continue). */
void sm_http_quiesce(sm_http *h);
/* Open SSE streams, result downloads and held POST ?wait=true requests. */
size_t sm_http_active(sm_http *h);
/* Stops the daemon and frees h (call after sm_jobstore_close() and once active is 0). */
void sm_http_stop(sm_http *h);

#endif
