/* shellmesh (internal): AOF line-stepping shared by the aof and junctions methods
 * (extrude_aof.c, junctions.c): per-vertex frames, one vertex's trace, segment checks. */
#ifndef SM_AOF_INTERNAL_H
#define SM_AOF_INTERNAL_H
#include "aof.h"

typedef struct sm__aof_ctx {
    const sm_mesh *m;
    const sm_grid *g, *f;
    const sm_aof_opts *o;
    double step, max_len;
    double *vn;        /* 3 * nv angle-weighted outward vertex normals */
    double *fn;        /* 3 * nt unit outward face normals */
    size_t *vt_off;    /* nv + 1: triangles of vertex v are vt[vt_off[v] .. vt_off[v + 1]) */
    uint32_t *vt;
} sm__aof_ctx;

/* How one trace ended. */
enum {
    SM__AOF_LIMIT = 0,   /* max_length or the surface reached, or no step possible */
    SM__AOF_HIT,         /* non-medial: reached the medial surface (F maximum taken) */
    SM__AOF_CROSSED,     /* phi stopped decreasing */
    SM__AOF_SLIPPED,     /* medial: slipped off the medial surface */
    SM__AOF_JUMP,        /* medial: AOF discontinuity */
    SM__AOF_IGNORED      /* medial, not traced */
};

typedef struct sm__aof_trace {
    double end[3];       /* last accepted position (p when nothing was accepted) */
    double dir[3];       /* initial inward unit direction */
    int medial, outcome;
    size_t steps, corrected;
    float *pts;          /* polyline p .. end when traces are kept (sm_free), else NULL */
    size_t npts, cap;
} sm__aof_trace;

sm_status sm__aof_ctx_init(sm__aof_ctx *c, const sm_mesh *m, const sm_grid *g,
                           const sm_grid *f, const sm_aof_opts *o);
void sm__aof_ctx_free(sm__aof_ctx *c);

/* Traces vertex i (medial vertices per c->o->medial, IGNORE -> outcome IGNORED). */
void sm__aof_trace_vertex(const sm__aof_ctx *c, size_t i, sm__aof_trace *t);

/* Smallest cosine between inward direction d and the inward normals of vertex i's
 * triangles (<= 0: d leaves the inward cone). */
double sm__aof_cone_margin(const sm__aof_ctx *c, size_t i, const double d[3]);

/* 1 if vertex i may be extruded straight to e: e != p, the direction stays inside the inward
 * cone (margin > 0.05) and phi decreases along the segment (samples every step). */
int sm__aof_segment_ok(const sm__aof_ctx *c, size_t i, const double e[3]);

/* Traces every vertex in parallel (OpenMP) into tr[0 .. nv) (caller-allocated, zeroed),
 * sets e's dir and len from the end points and counts outcomes into stats (may be NULL).
 * SM_ECANCELED when p's cancel flag is raised. */
sm_status sm__aof_run(const sm__aof_ctx *c, const sm_progress *p, sm__aof_trace *tr,
                      sm_extrusion *e, sm_method_stats *stats);
/* Resets vertex i's polyline to p -> q (after a method moved its end point). */
void sm__aof_trace_replace(const sm__aof_ctx *c, sm__aof_trace *t, size_t i, const double q[3]);
/* Copies the kept polylines into e->traces (when c->o->keep_traces). */
sm_status sm__aof_collect_traces(const sm__aof_ctx *c, const sm__aof_trace *tr,
                                 sm_extrusion *e);
void sm__aof_traces_free(sm__aof_trace *tr, size_t nv);

/* Unfolding (aof.h): up to 10 Jacobi rounds in which every vertex of a folded inner triangle
 * moves to the mean of its neighbours' end points where that end is reachable. Returns the
 * number of moves, (size_t)-1 when out of memory. */
size_t sm__aof_unfold(const sm__aof_ctx *c, sm__aof_trace *tr, sm_extrusion *e);

/* Sets vertex i's extrusion toward end point q (len = |q - p|, dir = unit(q - p); a zero
 * length keeps the current dir). */
void sm__aof_set_end(const sm_mesh *m, sm_extrusion *e, size_t i, const double q[3]);

#endif
