/* shellmesh: building a shell that validates (no inverted or flat tets, no crossing boundary
 * faces, no wrapped boundary components, hence no overlaps) while keeping as much thickness
 * as possible: a per-vertex bisection on the extrusion length.
 *   shrink: vertices of offending elements are shortened (x 0.9) until the shell validates;
 *   grow:   every shortened vertex then tries the midpoint between its last valid length
 *           and the shortest length known to fail; the tried vertices flagged by a failing
 *           check (or the tried vertices it was welded with in the last valid shell, or
 *           those within SM__MV_RINGS rings of a flagged vertex, or near a flagged point in
 *           space) revert and the shell is checked again, until it validates; successes stay.
 *           A valid step whose tried vertices made new tets below grow_min_deg degrees
 *           reverts those vertices the same way (SM__MV_QTAIL times per step, then the
 *           slivers stay).
 *   then: thin ends (below a tenth of an edge) set to length 0 (sm__flatten_thin), end points
 *           of poor tets moved (sm__relocate, when asked), free side diagonals, the sliver
 *           collapse (converged groups, pairs, clusters); each validated, kept only if valid.
 * Every round after the first re-checks only what changed (sm_validator, on a view of the
 * shell whose points are labels and whose tets are prism slots, stable from round to round),
 * so a round costs about what its moved vertices touch, plus one rebuild of the shell.
 * Guaranteed end: the rounds are bounded; after SM__MV_SHRINK rounds offending lengths drop
 * to a tiny fraction of the original (a thin offset along directions inside each vertex's
 * inward cone), and a failed growth round can always revert to the last valid shell. */
#include "makevalid.h"
#include "uf.h"
#include "alloc.h"
#include "cone.h"
#include "predicates.h"
#include "vec3.h"
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define SM__MV_SHRINK 16      /* shrink rounds (x 0.9) before the thin fallback */
#define SM__MV_FACTOR 0.9
#define SM__MV_HALVINGS 48    /* thin-fallback rounds (each halves what still fails) */
#define SM__MV_THIN 0.1       /* thin length: this times shortest edge times cone margin */
#define SM__MV_PIN 1e-3       /* cone margin below which a vertex stays on the surface */
#define SM__MV_KEEP 0.05      /* the method's direction stays if its margin is at least this
                                 share of the best one (any margin > 0 makes a thin shell
                                 valid; at 0.25, 1422 of the rocker-arm's potential
                                 directions turned and its fill fell 80.8 -> 76.7 %) */
#define SM__MV_TURN 0.25      /* a direction below that turns until it has this share: the
                                 thin fallback needs a margin well clear of rounding
                                 (turned to 5 %, cheburashka had no valid shell) */
#ifndef SM__MV_GROW
#define SM__MV_GROW 12         /* bisection steps of the growth phase */
#endif
#define SM__MV_PRECISION 1e-2 /* growth stops within 1 % of the shortest failing length:
                                  a quarter fewer rounds than at 0.1 % for at most 0.5
                                  points of fill (2 % cost the tube 1.2 points) */
#define SM__MV_RINGS 2         /* rings searched for a tried vertex behind a failure */
#define SM__MV_QTAIL 2        /* sliver checks of one growth step; after them slivers pass */
#define SM__MV_TAIL 8         /* failed checks of one growth step before reverts widen */
#define SM__MV_STALL 0.9      /* ... or sooner, once a check fails at more than this share of
                                 the elements the one before failed at (the reverts miss
                                 what is behind the failure): bunny x16 63 -> 51 rounds */
#define SM__MV_NEAR_MAX 256   /* flagged points searched for tried points near them */
#define SM__MV_MAX_ROUNDS 160 /* hard bound on build/validate rounds */

static double sm__mv_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* 1 if the validator found nothing: the shell is valid. */
static int sm__passed(const sm_validate_result *vr)
{
    return vr->crossing_pairs == 0 && vr->inverted_tets == 0 && vr->flat_tets == 0 &&
           vr->wrapped_components == 0 && vr->folded_edges == 0 && vr->folded_points == 0;
}

/* normalize(dir + t d) into x and its margin over the k inward normals nb (-1 if zero). */
static double sm__turned(const double dir[3], const double d[3], double t, const double *nb,
                         size_t k, double x[3])
{
    double n;
    for (int c = 0; c < 3; c++)
        x[c] = dir[c] + t * d[c];
    n = sm_norm3(x);
    if (!(n > 0))
        return -1;
    for (int c = 0; c < 3; c++)
        x[c] /= n;
    return sm_cone_margin(nb, k, x);
}

/* Directions and lengths from which a valid shell exists. Every vertex gets a direction
 * strictly inside its inward cone: the method's own if its margin is at least SM__MV_KEEP of
 * the best one, else that direction turned toward the max-margin one (sm_cone_direction)
 * until its margin is SM__MV_TURN of the best. A vertex whose cone is
 * empty (a saddle whose triangles face every way) stays on the surface: its prisms become
 * pyramids and tets. A vertex of zero length that can move gets the mean of its moving
 * neighbours' lengths (the repair shortens it as needed), so that every triangle with a
 * movable corner keeps its tet. thin[v] is a height at which the vertex's prisms are
 * positive to first order: SM__MV_THIN times its shortest edge times its margin. */
static sm_status sm__prepare(const sm_mesh *m, sm_extrusion *e, const size_t *voff,
                             const uint32_t *vadj, double *thin, unsigned char *pinned,
                             sm_makevalid_stats *vst)
{
    const size_t nv = m->nv;
    size_t *toff = sm_malloc_array(nv + 1, sizeof(size_t));
    uint32_t *vt = sm_malloc_array(m->nt ? 3 * m->nt : 1, sizeof(uint32_t));
    double *fn = sm_malloc_array(m->nt ? m->nt : 1, 3 * sizeof(double));
    double *nbuf = NULL;
    size_t maxdeg = 0;
    sm_status st = SM_OK;
    if (!toff || !vt || !fn) {
        st = SM_ENOMEM;
        goto done;
    }
    sm_mesh_face_normals(m, fn);
    sm_mesh_vertex_triangles(m, toff, vt);
    for (size_t v = 0; v < nv; v++)
        maxdeg = toff[v + 1] - toff[v] > maxdeg ? toff[v + 1] - toff[v] : maxdeg;
    nbuf = sm_malloc_array(maxdeg ? maxdeg : 1, 3 * sizeof(double));
    if (!nbuf) {
        st = SM_ENOMEM;
        goto done;
    }
    for (size_t v = 0; v < nv; v++) {
        size_t k = 0;
        double d[3], best, own, emin = INFINITY, *dir = e->dir + 3 * v;
        for (size_t j = toff[v]; j < toff[v + 1]; j++) {
            const double *n = fn + 3 * (size_t)vt[j];
            if (n[0] != 0 || n[1] != 0 || n[2] != 0) {
                for (int c = 0; c < 3; c++)
                    nbuf[3 * k + (size_t)c] = -n[c]; /* inward */
                k++;
            }
        }
        for (size_t j = voff[v]; j < voff[v + 1]; j++) {
            double u[3];
            sm_sub3(m->v + 3 * (size_t)vadj[j], m->v + 3 * v, u);
            emin = fmin(emin, sm_norm3(u));
        }
        pinned[v] = 0;
        if (k == 0) {
            pinned[v] = 1;
        } else {
            best = sm_cone_direction(nbuf, k, d);
            own = sm_cone_margin(nbuf, k, dir);
            if (best < SM__MV_PIN) {
                pinned[v] = 1;
            } else if (!(own >= SM__MV_KEEP * best)) {
                /* the direction nearest the method's with SM__MV_TURN of the best margin:
                 * dir + t d for the smallest such t (bisection), so that the end point
                 * moves as little as the cone allows */
                double lo = 0, hi = 1, x[3];
                const double want = SM__MV_TURN * best;
                while (hi < 1e6 && sm__turned(dir, d, hi, nbuf, k, x) < want) {
                    lo = hi;
                    hi *= 4;
                }
                for (int it = 0; it < 40 && hi < 1e6; it++) {
                    double mid = 0.5 * (lo + hi);
                    if (sm__turned(dir, d, mid, nbuf, k, x) >= want)
                        hi = mid;
                    else
                        lo = mid;
                }
                if (hi < 1e6)
                    sm__turned(dir, d, hi, nbuf, k, d);
                own = sm_cone_margin(nbuf, k, d);
                memcpy(dir, d, sizeof d);
                vst->redirected++;
            }
            thin[v] = SM__MV_THIN * emin * own;
        }
        if (pinned[v]) {
            if (e->len[v] > 0)
                vst->pinned++;
            e->len[v] = 0;
            thin[v] = 0;
        }
    }
    for (size_t v = 0; v < nv; v++) {
        double sum = 0;
        size_t n = 0;
        if (pinned[v] || e->len[v] > 0)
            continue;
        for (size_t j = voff[v]; j < voff[v + 1]; j++)
            if (e->len[vadj[j]] > 0) {
                sum += e->len[vadj[j]];
                n++;
            }
        e->len[v] = n ? sum / (double)n : 10.0 * thin[v];
        vst->lifted++;
    }
    for (size_t t = 0; t < m->nt; t++) {
        const uint32_t *tv = m->t + 3 * t;
        if (pinned[tv[0]] && pinned[tv[1]] && pinned[tv[2]]) {
            if (!vst->stuck_triangles)
                vst->first_stuck = t;
            vst->stuck_triangles++;
        }
    }
done:
    sm_free(toff);
    sm_free(vt);
    sm_free(fn);
    sm_free(nbuf);
    return st;
}

/* One bisection step of the growth phase: every vertex below the shortest length known to
 * fail (or its original length) by more than 1 % of it and more than tol tries the midpoint.
 * Returns 0 if no vertex can grow. */
static int sm__grow_step(size_t nv, double *len, const double *fail, const double *len0,
                         double tol, unsigned char *tried)
{
    int grew = 0;
    memset(tried, 0, nv);
    for (size_t v = 0; v < nv; v++) {
        double hi = fmin(fail[v], len0[v]);
        if (hi > len[v] * (1.0 + SM__MV_PRECISION) && hi - len[v] > 1e-12 &&
            hi - len[v] > tol) {
            len[v] = 0.5 * (len[v] + hi);
            tried[v] = 1;
            grew = 1;
        }
    }
    return grew;
}

/* flag[] grows by one ring of surface neighbours (scratch: nv bytes) */
static void sm__dilate(size_t nv, const size_t *voff, const uint32_t *vadj, unsigned char *flag,
                       unsigned char *scratch)
{
    memcpy(scratch, flag, nv);
    for (size_t v = 0; v < nv; v++)
        if (scratch[v])
            for (size_t j = voff[v]; j < voff[v + 1]; j++)
                flag[vadj[j]] = 1;
}

static double sm__tet_volume(const sm_tetmesh *t)
{
    double v = 0;
    for (size_t i = 0; i < t->ntet; i++)
        v += sm_det3(t->p + 3 * (size_t)t->tet[4 * i], t->p + 3 * (size_t)t->tet[4 * i + 1],
                     t->p + 3 * (size_t)t->tet[4 * i + 2], t->p + 3 * (size_t)t->tet[4 * i + 3]);
    return v / 6.0;
}

/* The shell as the incremental validator sees it from round to round (sm_validator): point
 * = label (l nv + v: a label keeps its index whatever the welding and the compaction of
 * sm_shell_build do; a welded label is represented by the label it joined), tet slot
 * 3 (t L + l) + i = split tet i of prism (t, l), SM_NO_TET where that tet was dropped. Tets
 * that match no slot (not expected) go to slots after the last prism, in order. Fills
 * S (points and tets), lab_of (compact point -> label) and comp_of (slot -> compact tet). */
typedef struct sm__slots {
    sm_tetmesh view;
    double *p;
    uint32_t *tet, *lab_of, *comp_of;
    size_t cap_tet;
} sm__slots;

static sm_status sm__slots_build(const sm_mesh *m, const sm_extrusion *e,
                                 const sm_shell_opts *o, const sm_tetmesh *tm,
                                 const uint32_t *label_point, sm__slots *S)
{
    const size_t nv = m->nv, L = (size_t)o->layers, nl = (L + 1) * nv, nslot = 3 * L * m->nt;
    size_t extra = nslot, j = 0;
    if (tm->ntet + nslot > S->cap_tet) {
        uint32_t *t = sm_realloc_array(S->tet, tm->ntet + nslot, 4 * sizeof(uint32_t));
        uint32_t *c;
        if (!t)
            return SM_ENOMEM;
        S->tet = t;
        c = sm_realloc_array(S->comp_of, tm->ntet + nslot, sizeof(uint32_t));
        if (!c)
            return SM_ENOMEM;
        S->comp_of = c;
        S->cap_tet = tm->ntet + nslot;
    }
    for (size_t q = 0; q < tm->np; q++)
        S->lab_of[q] = UINT32_MAX;
    for (size_t l = 0; l < nl; l++) {
        uint32_t q = label_point[l];
        if (q != UINT32_MAX && S->lab_of[q] == UINT32_MAX)
            S->lab_of[q] = (uint32_t)l;
    }
    memset(S->p, 0, nl * 3 * sizeof(double));
    for (size_t q = 0; q < tm->np; q++)
        if (S->lab_of[q] != UINT32_MAX)
            memcpy(S->p + 3 * (size_t)S->lab_of[q], tm->p + 3 * q, 3 * sizeof(double));
    for (size_t k = 0; k < nslot; k++)
        S->tet[4 * k] = SM_NO_TET;
    while (j < tm->ntet) {
        size_t t = (size_t)tm->tri[j], l = (size_t)tm->layer[j];
        uint32_t tt[3][4];
        int i = 0;
        sm_shell_prism_tets(m, e, o->order, t, l, tt);
        /* this prism's tets come in split order, dropped ones missing */
        for (; j < tm->ntet && (size_t)tm->tri[j] == t && (size_t)tm->layer[j] == l; j++) {
            const uint32_t *ct = tm->tet + 4 * j;
            size_t slot = SIZE_MAX;
            for (; i < 3 && slot == SIZE_MAX; i++)
                if (label_point[tt[i][0]] == ct[0] && label_point[tt[i][1]] == ct[1] &&
                    label_point[tt[i][2]] == ct[2] && label_point[tt[i][3]] == ct[3])
                    slot = 3 * (t * L + l) + (size_t)i;
            if (slot == SIZE_MAX)
                slot = extra++;
            for (int k = 0; k < 4; k++)
                S->tet[4 * slot + (size_t)k] = S->lab_of[ct[k]];
            S->comp_of[slot] = (uint32_t)j;
        }
    }
    S->view.np = nl;
    S->view.ntet = extra;
    S->view.nsurf = nv;
    S->view.nlayers = o->layers;
    S->view.p = S->p;
    S->view.tet = S->tet;
    S->view.layer = NULL;
    S->view.tri = NULL;
    return SM_OK;
}

/* After a failed check of a quality step (flatten, relocate, collapse, smooth): if local
 * failures (crossings, folds, inverted or flat tets: flag 1) are flagged, the other points of
 * a wrapped component (flag 2) are unflagged. Those failures make the winding number jump,
 * so undoing the changes at them is what unwraps the component; undoing every change the
 * component holds threw whole collapse sweeps away (the bunny's 750 collapses for 3 crossing
 * pairs and one fold). Only a component wrapped with no local failure is undone whole. */
static void sm__local_first(unsigned char *bad, size_t nl)
{
    size_t ones = 0;
    for (size_t l = 0; l < nl && !ones; l++)
        ones += bad[l] == 1;
    if (ones)
        for (size_t l = 0; l < nl; l++)
            if (bad[l] == 2)
                bad[l] = 0;
}

/* The incremental check of a quality step's shell, the view S (bad: nl labels, cleared
 * first; local failures first, as in sm__local_first). */
static sm_status sm__check_step(sm__slots *S, sm_validator *val, unsigned char *bad, size_t nl,
                                sm_validate_result *vr)
{
    sm_status st;
    memset(bad, 0, nl);
    st = sm_validator_check(val, &S->view, bad, vr, NULL, 0);
    if (st == SM_OK)
        sm__local_first(bad, nl);
    return st;
}

/* After points of tm moved in place (connectivity unchanged): their positions into the view
 * S and the check (sm__check_step). */
static sm_status sm__check_moved(const sm_tetmesh *tm, sm__slots *S, sm_validator *val,
                                 unsigned char *bad, size_t nl, sm_validate_result *vr)
{
    for (size_t q = 0; q < tm->np; q++)
        if (S->lab_of[q] != UINT32_MAX)
            memcpy(S->p + 3 * (size_t)S->lab_of[q], tm->p + 3 * q, 3 * sizeof(double));
    return sm__check_step(S, val, bad, nl, vr);
}

/* The tets around each point of tm: ptoff (np + 1 offsets) and ptet (tet indices), CSR;
 * caller frees both. */
/* Thin ends onto the surface (after the repair, on its valid shell): a vertex left with a
 * length below SM__FLAT_THIN of its shortest edge and below SM__FLAT_CUT of the method's own
 * length (the repair's thin fallback, at saddles whose inward cone is nearly empty) makes needles and flat tets with its own surface point;
 * at length 0 its prisms are pyramids and tets on the surface vertex instead. Every triangle
 * keeps a vertex with a length (its longest, where all three would be 0), so it keeps a tet.
 * The shell is rebuilt and validated; the vertices next to failing elements get their length
 * back and it is checked again (3 times, then none is kept). *tmp and lp/best_lp: the valid
 * shell and its label map, replaced when the flattened one validates. */
#define SM__FLAT_THIN 0.1
#define SM__FLAT_CUT 0.25 /* ... and the repair cut it to this share of the method's length or
                             less (a thin part's own short lengths stay: a plate a tenth of
                             an edge thick lost 13 points of fill without this) */
static sm_status sm__flatten_thin(const sm_mesh *m, sm_extrusion *e, const sm_shell_opts *o,
                                  const double *len0, const size_t *voff,
                                  const uint32_t *vadj, sm_tetmesh **tmp,
                                  uint32_t *lp, uint32_t *best_lp, uint8_t *ord,
                                  uint8_t *best_ord, sm__slots *S, sm_validator *val,
                                  unsigned char *bad, unsigned char *cand, size_t *flattened)
{
    const size_t nv = m->nv, nl = ((size_t)o->layers + 1) * nv;
    double *old = sm_malloc_array(nv ? nv : 1, sizeof(double));
    size_t nc = 0;
    sm_status st = SM_OK;
    *flattened = 0;
    if (!old)
        return SM_ENOMEM;
    memcpy(old, e->len, nv * sizeof(double));
    for (size_t v = 0; v < nv; v++) {
        double emin = INFINITY;
        for (size_t j = voff[v]; j < voff[v + 1]; j++)
            emin = fmin(emin, sqrt(sm_dist2(m->v + 3 * v, m->v + 3 * (size_t)vadj[j])));
        cand[v] = e->len[v] > 0 && e->len[v] < SM__FLAT_THIN * emin &&
                  e->len[v] < SM__FLAT_CUT * len0[v];
    }
    for (size_t t = 0; t < m->nt; t++) {
        const uint32_t *tv = m->t + 3 * t;
        int keep = -1;
        for (int k = 0; k < 3; k++)
            if (!cand[tv[k]] && e->len[tv[k]] > 0)
                keep = 3; /* a vertex that keeps its length */
        if (keep == 3)
            continue;
        for (int k = 0; k < 3; k++)
            if (cand[tv[k]] && (keep < 0 || e->len[tv[k]] > e->len[tv[keep]]))
                keep = k;
        if (keep >= 0)
            cand[tv[keep]] = 0;
    }
    for (size_t v = 0; v < nv; v++)
        if (cand[v]) {
            e->len[v] = 0;
            nc++;
        }
    for (int tries = 0; tries < 3 && nc; tries++) {
        sm_tetmesh *t2 = NULL;
        sm_validate_result vr;
        size_t back = 0;
        sm_shell_opts of = *o;
        st = sm_shell_build(m, e, o, &t2, lp, ord, NULL, NULL);
        of.order = ord;
        if (st == SM_OK)
            st = sm__slots_build(m, e, &of, t2, lp, S);
        if (st == SM_OK)
            st = sm__check_step(S, val, bad, nl, &vr);
        if (st != SM_OK) {
            sm_tetmesh_destroy(t2);
            break;
        }
        if (sm__passed(&vr)) {
            sm_tetmesh_destroy(*tmp);
            *tmp = t2;
            memcpy(best_lp, lp, nl * sizeof(uint32_t));
            memcpy(best_ord, ord, m->nt);
            *flattened = nc;
            break;
        }
        /* a flattened vertex with a flagged point among its own or its neighbours' gets its
         * length back */
        for (size_t v = 0; v < nv; v++) {
            int hit = 0;
            if (!cand[v])
                continue;
            for (size_t l = 0; l < nl / nv && !hit; l++) {
                uint32_t pt = lp[l * nv + v];
                hit = pt != UINT32_MAX && S->lab_of[pt] != UINT32_MAX && bad[S->lab_of[pt]];
                for (size_t j = voff[v]; j < voff[v + 1] && !hit; j++) {
                    uint32_t q = lp[l * nv + vadj[j]];
                    hit = q != UINT32_MAX && S->lab_of[q] != UINT32_MAX && bad[S->lab_of[q]];
                }
            }
            if (hit || tries == 1) {
                cand[v] = 0;
                e->len[v] = old[v];
                back++;
                nc--;
            }
        }
        sm_tetmesh_destroy(t2);
        if (!back)
            break;
    }
    if (!*flattened) {
        /* nothing kept: the lengths and the label map of the valid shell */
        memcpy(e->len, old, nv * sizeof(double));
        memcpy(lp, best_lp, nl * sizeof(uint32_t));
    }
    sm_free(old);
    return st;
}

static sm_status sm__point_tets(const sm_tetmesh *tm, size_t **ptoff_out, uint32_t **ptet_out)
{
    size_t *ptoff = sm_calloc_array(tm->np + 1, sizeof(size_t));
    uint32_t *ptet = sm_malloc_array(tm->ntet ? 4 * tm->ntet : 1, sizeof(uint32_t));
    size_t *at = sm_malloc_array(tm->np ? tm->np : 1, sizeof(size_t));
    *ptoff_out = NULL;
    *ptet_out = NULL;
    if (!ptoff || !ptet || !at) {
        sm_free(ptoff);
        sm_free(ptet);
        sm_free(at);
        return SM_ENOMEM;
    }
    for (size_t t = 0; t < tm->ntet; t++)
        for (int k = 0; k < 4; k++)
            ptoff[tm->tet[4 * t + (size_t)k] + 1]++;
    for (size_t q = 0; q < tm->np; q++)
        ptoff[q + 1] += ptoff[q];
    memcpy(at, ptoff, tm->np * sizeof(size_t));
    for (size_t t = 0; t < tm->ntet; t++)
        for (int k = 0; k < 4; k++)
            ptet[at[tm->tet[4 * t + (size_t)k]]++] = (uint32_t)t;
    sm_free(at);
    *ptoff_out = ptoff;
    *ptet_out = ptet;
    return SM_OK;
}

/* Smallest dihedral angle of the tets around points pts[0..n) of tm (CSR ptoff/ptet), or -1
 * if one of them is not positive (exact) or flat. */
static double sm__local_quality(const sm_tetmesh *tm, const size_t *ptoff, const uint32_t *ptet,
                                const uint32_t *pts, int n)
{
    double q = 180.0;
    for (int i = 0; i < n; i++)
        for (size_t j = ptoff[pts[i]]; j < ptoff[pts[i] + 1]; j++) {
            const uint32_t *tv = tm->tet + 4 * (size_t)ptet[j];
            const double *x[4];
            for (int k = 0; k < 4; k++)
                x[k] = tm->p + 3 * (size_t)tv[k];
            if (sm_orient3d(x[0], x[1], x[2], x[3]) <= 0 ||
                sm_tet_flat_or_inverted(x[0], x[1], x[2], x[3]))
                return -1;
            q = fmin(q, sm_tet_min_dihedral(x[0], x[1], x[2], x[3]));
        }
    return q;
}

/* Quality by moving inner points (after the shell is valid): a vertex whose tets have a
 * dihedral angle below SM__RELOC_BELOW degrees, whose layer points are its own (not welded),
 * tries its end point pulled half way toward the mean end point of its neighbours (an inner
 * surface with fewer needles and twists), turned toward it at the same length (and half of
 * that turn), and shortened along its own direction (x 0.85); it takes the candidate that
 * raises the smallest angle of its points' tets most, by at least SM__RELOC_GAIN degrees
 * (SM__RELOC_SHORTEN_GAIN for the shortened one), every one of them positive. Measured: the
 * bunny's tets below 1 degree (force, one layer) 3.0 -> 2.5 % for 0.1 points of fill, but
 * sdf 90.0 -> 88.7 % and aof 95.0 -> 94.0 % of fill: so it runs only when asked (opts
 * relocate: layers auto, where it takes the bunny from 0.46 to 0.1 % below 1 degree). No two neighbours move in one
 * pass; the moved shell is validated (incremental), the moves at failing elements revert.
 * Positions change in tm (connectivity stays) and in e (lengths and directions). */
#define SM__RELOC_BELOW 10.0
#define SM__RELOC_GAIN 1.0
#define SM__RELOC_SHORTEN_GAIN 3.0 /* the shortened candidate costs fill: a larger gain */
#define SM__RELOC_PASSES 3
static sm_status sm__relocate(const sm_mesh *m, sm_extrusion *e, const sm_shell_opts *o,
                              sm_tetmesh *tm, const uint32_t *lp, const size_t *voff,
                              const uint32_t *vadj, sm__slots *S, sm_validator *val,
                              unsigned char *bad, size_t *moved_out)
{
    const size_t nv = m->nv, L = (size_t)o->layers, nl = (L + 1) * nv;
    size_t *ptoff = NULL, moved_total = 0;
    uint32_t *ptet = NULL;
    uint32_t *owners = sm_calloc_array(tm->np ? tm->np : 1, sizeof(uint32_t));
    uint32_t *owner_v = sm_malloc_array(tm->np ? tm->np : 1, sizeof(uint32_t));
    unsigned char *mark = sm_malloc_array(nv ? nv : 1, 1), *moved = sm_malloc_array(nv ? nv : 1, 1);
    double *old = sm_malloc_array(nv ? nv : 1, 4 * sizeof(double)); /* len, dir */
    double s[65];
    sm_status st = SM_OK;
    if (!owners || !owner_v || !mark || !moved || !old) {
        st = SM_ENOMEM;
        goto out;
    }
    sm_shell_layer_fractions(o->layers, o->spacing, o->ratio, s);
    st = sm__point_tets(tm, &ptoff, &ptet);
    if (st != SM_OK)
        goto out;
    /* labels per point and the vertex they belong to (UINT32_MAX - 1: several vertices,
     * i.e. a weld across vertices): only a vertex whose points carry its own labels alone
     * may move them */
    for (size_t q = 0; q < tm->np; q++)
        owner_v[q] = UINT32_MAX;
    for (size_t l = nv; l < nl; l++)
        if (lp[l] != UINT32_MAX) {
            uint32_t q = lp[l], v = (uint32_t)(l % nv);
            owners[q]++;
            owner_v[q] = owner_v[q] == UINT32_MAX || owner_v[q] == v ? v : UINT32_MAX - 1;
        }
    for (int pass = 0; pass < SM__RELOC_PASSES; pass++) {
        size_t nmoved = 0;
        memset(mark, 0, nv);
        memset(moved, 0, nv);
        for (size_t v = 0; v < nv; v++) {
            uint32_t pts[64];
            size_t lv = o->vlayers ? o->vlayers[v] : L;
            int np = 0, own = 1;
            double q0, best, cand[4][3], qend[3], mean[3] = {0, 0, 0}, bestp[3];
            size_t nn = 0;
            if (mark[v] || !(e->len[v] > 0) || lv > 64)
                continue;
            for (size_t l = 1; l <= lv; l++) {
                uint32_t pt = lp[l * nv + v];
                if (pt == UINT32_MAX || pt < nv || owner_v[pt] != (uint32_t)v ||
                    owners[pt] != (o->vlayers && l == lv ? 1 + L - lv : 1))
                    own = 0;
                else
                    pts[np++] = pt;
            }
            if (!own || np == 0)
                continue;
            q0 = sm__local_quality(tm, ptoff, ptet, pts, np);
            if (!(q0 >= 0 && q0 < SM__RELOC_BELOW))
                continue;
            for (int k = 0; k < 3; k++)
                qend[k] = m->v[3 * v + (size_t)k] + e->len[v] * e->dir[3 * v + (size_t)k];
            for (size_t j = voff[v]; j < voff[v + 1]; j++) {
                uint32_t u = vadj[j];
                for (int k = 0; k < 3; k++)
                    mean[k] += m->v[3 * (size_t)u + (size_t)k] + e->len[u] * e->dir[3 * (size_t)u + (size_t)k];
                nn++;
            }
            {
                /* candidates: the end half way to the neighbours' mean end, the end turned
                 * toward that (same length), half of that turn, and the end shortened
                 * (x 0.85: thinner, so it needs a larger gain) */
                double d[3], l2, x[3];
                memcpy(x, m->v + 3 * v, sizeof x);
                for (int k = 0; k < 3; k++) {
                    mean[k] = nn ? mean[k] / (double)nn : qend[k];
                    cand[0][k] = 0.5 * (qend[k] + mean[k]);
                    d[k] = cand[0][k] - x[k];
                    cand[3][k] = x[k] + 0.85 * (qend[k] - x[k]);
                }
                l2 = sm_norm3(d);
                for (int k = 0; k < 3; k++) {
                    cand[1][k] = l2 > 0 ? x[k] + e->len[v] * d[k] / l2 : qend[k];
                    cand[2][k] = 0.5 * (cand[1][k] + qend[k]);
                }
            }
            best = q0;
            for (int c = 0; c < 4; c++) {
                double q;
                for (int i = 0; i < np; i++) {
                    size_t l = (size_t)i + 1;
                    double f = sm_shell_frac(o, s, l, v);
                    for (int k = 0; k < 3; k++)
                        tm->p[3 * (size_t)pts[i] + (size_t)k] =
                            m->v[3 * v + (size_t)k] + f * (cand[c][k] - m->v[3 * v + (size_t)k]);
                }
                q = sm__local_quality(tm, ptoff, ptet, pts, np);
                if (q > best + (c == 3 ? SM__RELOC_SHORTEN_GAIN : SM__RELOC_GAIN)) {
                    best = q;
                    memcpy(bestp, cand[c], sizeof bestp);
                }
            }
            if (best > q0) {
                double d[3], len;
                for (int k = 0; k < 3; k++)
                    d[k] = bestp[k] - m->v[3 * v + (size_t)k];
                len = sm_norm3(d);
                old[4 * v] = e->len[v];
                memcpy(old + 4 * v + 1, e->dir + 3 * v, 3 * sizeof(double));
                e->len[v] = len;
                for (int k = 0; k < 3; k++)
                    e->dir[3 * v + (size_t)k] = d[k] / len;
                moved[v] = 1;
                nmoved++;
                mark[v] = 1;
                for (size_t j = voff[v]; j < voff[v + 1]; j++)
                    mark[vadj[j]] = 1;
            }
            /* the points at the chosen (or the old) end */
            for (int i = 0; i < np; i++) {
                size_t l = (size_t)i + 1;
                double f = sm_shell_frac(o, s, l, v);
                for (int k = 0; k < 3; k++)
                    tm->p[3 * (size_t)pts[i] + (size_t)k] =
                        m->v[3 * v + (size_t)k] + f * e->len[v] * e->dir[3 * v + (size_t)k];
            }
        }
        if (!nmoved)
            break;
        /* validate the moved shell; moves at failing elements revert, then check again */
        for (int tries = 0; tries < 4; tries++) {
            sm_validate_result vr;
            size_t reverted = 0;
            st = sm__check_moved(tm, S, val, bad, nl, &vr);
            if (st != SM_OK)
                goto out;
            if (sm__passed(&vr))
                break;
            for (size_t v = 0; v < nv; v++) {
                int hit = tries == 3; /* the last try reverts every move */
                size_t lv = o->vlayers ? o->vlayers[v] : L;
                if (!moved[v])
                    continue;
                for (size_t l = 1; l <= lv && !hit; l++) {
                    uint32_t pt = lp[l * nv + v];
                    hit = pt != UINT32_MAX && S->lab_of[pt] != UINT32_MAX && bad[S->lab_of[pt]];
                }
                for (size_t j = voff[v]; j < voff[v + 1] && !hit; j++) {
                    uint32_t pt = lp[nv + vadj[j]];
                    hit = pt != UINT32_MAX && pt >= nv && S->lab_of[pt] != UINT32_MAX &&
                          bad[S->lab_of[pt]];
                }
                if (!hit)
                    continue;
                e->len[v] = old[4 * v];
                memcpy(e->dir + 3 * v, old + 4 * v + 1, 3 * sizeof(double));
                for (size_t l = 1; l <= lv; l++) {
                    uint32_t pt = lp[l * nv + v];
                    double f = sm_shell_frac(o, s, l, v);
                    for (int k = 0; k < 3; k++)
                        tm->p[3 * (size_t)pt + (size_t)k] =
                            m->v[3 * v + (size_t)k] + f * e->len[v] * e->dir[3 * v + (size_t)k];
                }
                moved[v] = 0;
                reverted++;
                nmoved--;
            }
            if (!reverted && tries < 3) {
                /* nothing moved is near the failure (not expected): revert all next */
                continue;
            }
        }
        moved_total += nmoved;
    }
    *moved_out = moved_total;
out:
    sm_free(ptoff);
    sm_free(ptet);
    sm_free(owners);
    sm_free(owner_v);
    sm_free(mark);
    sm_free(moved);
    sm_free(old);
    return st;
}

/* Quality by collapsing inner edges of slivers (after the repair and the side diagonals):
 * where traces converge, inner points end close together but apart (the builder welds only
 * within the weld distance, and undoes a weld made in one go with its cluster when that
 * inverts a tet), and their prisms' tets are slivers (potential on the bunny: 93 % of the
 * prisms with a tet below 1 degree had a top a few thousandths of an edge across). For each
 * tet below SM__COLLAPSE_BELOW degrees, each of its edges between two inner points no
 * longer than SM__COLLAPSE_REACH weld distances (and, as the builder asks, deeper than twice
 * their length, so no weld across a thin part) may collapse: one point takes the other's
 * place in every tet (the tets with both are dropped: a weld) if every changed tet stays
 * positive (exact) and not flat, at most SM__COLLAPSE_VOL of the volume around the two is
 * lost, and the smallest angle of the tets around them rises by SM__COLLAPSE_GAIN degrees
 * or stays as large with fewer tets below the threshold; the better direction is taken.
 * From the second pass on, an edge whose two collapses are both refused may collapse its
 * cluster (sm__cl_greedy) into one point (in the first pass too, it cost the pair collapses
 * of the small meshes: pointy sdf 0.23 -> 0.75 % below 1 degree; from the second pass on,
 * no mesh and method of 32 lost, potential's bunny 8.6 -> 7.0 %, the sphere's force 8.5 ->
 * 5.2 %). Before those passes, a pass of converged groups (sm__cl_stars: inner points much
 * closer to each other than to the surface, each group into one point if every tet around
 * it stays positive, as where every trace runs to one centre), validated on its own, whose
 * failures freeze nothing for the passes after it. Collapses are applied one after the other
 * (each judged on the shell as the ones before left it). Each pass re-splits the shell with the new welds (label_point) and validates
 * it; on a failure the flagged points are frozen (for every later pass too) and the sweep
 * runs again from the shell as it was (SM__COLLAPSE_TRIES checks, then none is kept); a
 * valid pass is kept if it has no more tets below 1 and 5 degrees than before. Surface
 * points never move; the tet under each input triangle has one inner point, so it is never
 * dropped. o->order: the prism orders the shell was split with (not NULL). */
#ifndef SM__COLLAPSE_BELOW
#define SM__COLLAPSE_BELOW 5.0
#endif
#ifndef SM__COLLAPSE_GAIN
#define SM__COLLAPSE_GAIN 1.0
#endif
#ifndef SM__COLLAPSE_ROUNDS
#define SM__COLLAPSE_ROUNDS 3 /* collapse, then side diagonals, while something collapses */
#endif
#ifndef SM__COLLAPSE_PASSES
#define SM__COLLAPSE_PASSES 2
#endif
#define SM__COLLAPSE_REACH 8.0 /* collapses up to this many weld distances long (1: the
                                  bunny's force shell 3.3 % below 1 degree, 8: 1.1 %; 16 no better) */
#ifndef SM__COLLAPSE_VOL
#define SM__COLLAPSE_VOL 0.03  /* a collapse may lose this share of the volume around it
                                  (unbounded: pointy's sdf shell lost 1.1 points of fill) */
#endif
#ifndef SM__COLLAPSE_UNDOS
#define SM__COLLAPSE_UNDOS 4 /* checks after undoing the collapses at failures */
#endif
#ifndef SM__COLLAPSE_TRIES
#define SM__COLLAPSE_TRIES 3 /* validations per pass; failures freeze their points */
#endif

typedef struct sm__cl {
    const sm_tetmesh *tm;
    const size_t *ptoff;
    const uint32_t *ptet;
    uint32_t *root, *next; /* merged point -> its point; members of a point, chained */
    unsigned char *dead;   /* tets dropped by a collapse */
    double *q;             /* smallest dihedral angle of each live tet, as it is now */
    const double *q0;      /* ... of each tet of the shell as it was */
    uint32_t *pmark, *tmark, pstamp, tstamp; /* scratch: members and tets of a candidate */
    /* rejected pair collapses (sm__cl_greedy): a try depends only on the tets around its two
     * points, and every point of a tet that a collapse changes gets a new version, so a pair
     * refused at the versions its points still have is refused again without a try. Every
     * sweep starts from the shell as it was (versions 0), so a refusal at versions 0 holds for
     * every sweep of the pass, and one at later stamps only where those same changes were
     * made. */
    uint32_t *ver, vclock; /* a point's version: 0 = as in the shell, else the stamp of the
                              last change around it (stamps never repeat within a pass) */
    uint64_t *mkey, *mval; /* open addressing, mcap a power of 2; key 0 = empty */
    size_t mcap, mn;
} sm__cl;

static uint64_t sm__cl_mkey(uint32_t from, uint32_t to)
{
    return (((uint64_t)from << 32) | to) + 1; /* never 0: from, to < UINT32_MAX */
}

static size_t sm__cl_mslot(const sm__cl *c, uint64_t k)
{
    uint64_t h = k * 0x9e3779b97f4a7c15ULL;
    size_t i = (size_t)(h >> 20) & (c->mcap - 1);
    while (c->mkey[i] && c->mkey[i] != k)
        i = (i + 1) & (c->mcap - 1);
    return i;
}

/* 1 if moving `from` onto `to` was refused at the points' present versions */
static int sm__cl_refused(const sm__cl *c, uint32_t from, uint32_t to)
{
    uint64_t k = sm__cl_mkey(from, to);
    size_t i;
    if (!c->mcap || c->vclock > UINT32_MAX - 64)
        return 0; /* (no room, or the stamps could wrap: try again) */
    i = sm__cl_mslot(c, k);
    return c->mkey[i] == k && c->mval[i] == (((uint64_t)c->ver[from] << 32) | c->ver[to]);
}

/* records a refusal (best effort: with no room the next try is simply made again) */
static void sm__cl_refuse(sm__cl *c, uint32_t from, uint32_t to)
{
    uint64_t k = sm__cl_mkey(from, to);
    size_t i;
    if (2 * (c->mn + 1) > c->mcap) {
        size_t ncap = c->mcap ? 2 * c->mcap : 4096, oc = c->mcap;
        uint64_t *nk = sm_calloc_array(ncap, sizeof(uint64_t));
        uint64_t *nvl = sm_malloc_array(ncap, sizeof(uint64_t));
        uint64_t *ok = c->mkey, *ov = c->mval;
        if (!nk || !nvl) {
            sm_free(nk);
            sm_free(nvl);
            return;
        }
        c->mkey = nk, c->mval = nvl, c->mcap = ncap;
        for (size_t j = 0; j < oc; j++)
            if (ok[j]) {
                size_t s2 = sm__cl_mslot(c, ok[j]);
                c->mkey[s2] = ok[j];
                c->mval[s2] = ov[j];
            }
        sm_free(ok);
        sm_free(ov);
    }
    i = sm__cl_mslot(c, k);
    if (!c->mkey[i])
        c->mn++;
    c->mkey[i] = k;
    c->mval[i] = ((uint64_t)c->ver[from] << 32) | c->ver[to];
}

static uint32_t sm__cl_find(const sm__cl *c, uint32_t p)
{
    while (c->root[p] != p)
        p = c->root[p];
    return p;
}

/* Calls: every live tet around point r (a root), by its index. */
#define SM__CL_FOR_TETS(c, r, j, t)                                                          \
    for (uint32_t mem_ = (r); mem_ != UINT32_MAX; mem_ = (c)->next[mem_])                  \
        for (size_t j = (c)->ptoff[mem_]; j < (c)->ptoff[mem_ + 1]; j++)                   \
            for (uint32_t t = (c)->ptet[j], once_ = 1; once_ && !(c)->dead[t]; once_ = 0)

/* The tet t with `from` at `to`'s place, as roots; positions x. */
static void sm__cl_pts(const sm__cl *c, uint32_t t, uint32_t from, uint32_t to, const double *x[4])
{
    for (int k = 0; k < 4; k++) {
        uint32_t r = sm__cl_find(c, c->tm->tet[4 * (size_t)t + (size_t)k]);
        x[k] = c->tm->p + 3 * (size_t)(r == from ? to : r);
    }
}

/* 6 times the volume of tet t with `from` at `to`'s place */
static double sm__cl_vol6(const sm__cl *c, uint32_t t, uint32_t from, uint32_t to)
{
    const double *x[4];
    sm__cl_pts(c, t, from, to, x);
    return sm_det3(x[0], x[1], x[2], x[3]);
}

/* A candidate collapse: the points C[0..n) (roots) all go to C[target]. Returns 1 if it is
 * accepted: every changed tet stays positive and not flat, at most SM__COLLAPSE_VOL of the
 * volume around is lost, and the smallest angle around rises by SM__COLLAPSE_GAIN or stays
 * with fewer tets below SM__COLLAPSE_BELOW; then *ev holds the figures (the smallest angle
 * and the number of tets below SM__COLLAPSE_BELOW around the points before and after, the
 * volume (6 V) around them and the volume lost). The cheap tests come first and the angles
 * of the changed tets stop at the first that decides a rejection (the smallest angle only
 * falls and the count only rises as tets are added), so most rejections cost no angle. */
typedef struct sm__cl_eval {
    double before, after, vol_all, vol_lost;
    size_t nb_before, nb_after;
    uint32_t fail_tet; /* the tet that would not stay positive, or UINT32_MAX */
} sm__cl_eval;

/* The tet t as it would be after the candidate of sm__cl_try (points marked with the current
 * pstamp at `to`): x, and how many of its points are marked. */
static int sm__cl_moved(const sm__cl *c, uint32_t t, uint32_t to, const double *x[4])
{
    int hits = 0;
    for (int k = 0; k < 4; k++) {
        uint32_t r = sm__cl_find(c, c->tm->tet[4 * (size_t)t + (size_t)k]);
        if (c->pmark[r] == c->pstamp)
            r = to, hits++;
        x[k] = c->tm->p + 3 * (size_t)r;
    }
    return hits;
}

static int sm__cl_try(sm__cl *c, const uint32_t *C, int n, int target, sm__cl_eval *ev)
{
    const uint32_t to = C[target];
    ev->before = ev->after = 180.0;
    ev->vol_all = ev->vol_lost = 0;
    ev->nb_before = ev->nb_after = 0;
    ev->fail_tet = UINT32_MAX;
    c->pstamp++;
    c->tstamp++;
    for (int i = 0; i < n; i++)
        c->pmark[C[i]] = c->pstamp;
    /* the tets as they are, the orientation and volume of the changed ones */
    for (int i = 0; i < n; i++)
        SM__CL_FOR_TETS(c, C[i], j, t) {
            const double *x[4];
            double v0;
            if (c->tmark[t] == c->tstamp)
                continue;
            c->tmark[t] = c->tstamp;
            v0 = sm__cl_vol6(c, t, UINT32_MAX, UINT32_MAX);
            ev->before = fmin(ev->before, c->q[t]);
            ev->nb_before += c->q[t] < SM__COLLAPSE_BELOW;
            ev->vol_all += v0;
            if (sm__cl_moved(c, t, to, x) >= 2) {
                ev->vol_lost += v0; /* dropped */
                continue;
            }
            if (sm_orient3d(x[0], x[1], x[2], x[3]) <= 0 ||
                sm_tet_flat_or_inverted(x[0], x[1], x[2], x[3])) {
                ev->fail_tet = (uint32_t)t;
                return 0;
            }
            ev->vol_lost += v0 - sm_det3(x[0], x[1], x[2], x[3]);
        }
    if (!(ev->vol_lost <= SM__COLLAPSE_VOL * ev->vol_all))
        return 0;
    /* the angles of the changed tets */
    c->tstamp++;
    for (int i = 0; i < n; i++)
        SM__CL_FOR_TETS(c, C[i], j, t) {
            const double *x[4];
            double qq;
            if (c->tmark[t] == c->tstamp)
                continue;
            c->tmark[t] = c->tstamp;
            if (sm__cl_moved(c, t, to, x) >= 2)
                continue;
            qq = sm_tet_min_dihedral(x[0], x[1], x[2], x[3]);
            ev->after = fmin(ev->after, qq);
            ev->nb_after += qq < SM__COLLAPSE_BELOW;
            if (ev->after <= ev->before + SM__COLLAPSE_GAIN &&
                (ev->after < ev->before || ev->nb_after >= ev->nb_before))
                return 0;
        }
    return 1;
}

/* Applies a candidate that sm__cl_try judged: the tets with two of C dropped, the points of
 * C merged into C[target], the angles of the tets around it updated. */
static void sm__cl_apply(sm__cl *c, const uint32_t *C, int n, int target)
{
    const uint32_t to = C[target];
    uint32_t last = to;
    c->pstamp++;
    for (int i = 0; i < n; i++)
        c->pmark[C[i]] = c->pstamp;
    for (int i = 0; i < n; i++)
        SM__CL_FOR_TETS(c, C[i], j, t) {
            int hits = 0;
            for (int k = 0; k < 4; k++)
                hits += c->pmark[sm__cl_find(c, c->tm->tet[4 * (size_t)t + (size_t)k])] == c->pstamp;
            if (hits >= 2) {
                c->dead[t] = 1;
                for (int k = 0; k < 4; k++)
                    c->ver[sm__cl_find(c, c->tm->tet[4 * (size_t)t + (size_t)k])] = ++c->vclock;
            }
        }
    while (c->next[last] != UINT32_MAX)
        last = c->next[last];
    for (int i = 0; i < n; i++) {
        if (i == target)
            continue;
        c->root[C[i]] = to;
        c->next[last] = C[i];
        while (c->next[last] != UINT32_MAX)
            last = c->next[last];
    }
    SM__CL_FOR_TETS(c, to, j, t) {
        const double *x[4];
        sm__cl_pts(c, t, UINT32_MAX, UINT32_MAX, x);
        c->q[t] = sm_tet_min_dihedral(x[0], x[1], x[2], x[3]);
        for (int k = 0; k < 4; k++)
            c->ver[sm__cl_find(c, c->tm->tet[4 * (size_t)t + (size_t)k])] = ++c->vclock;
    }
}

#define SM__STAR_NEAR 0.1 /* star groups: inner points closer than this share of their depth */
#ifndef SM__STAR_GROW
#define SM__STAR_GROW 32  /* a star group takes the inner points of a tet it would invert, up
                             to this many times */
#endif
#ifndef SM__STAR_FAR
#define SM__STAR_FAR 0.35 /* ... each nearer the target than this share of its depth */
#endif
/* and a group must leave at most a quarter of the poor tets around it, its smallest angle no
 * lower (sm__cl_try alone takes any rise of the smallest angle, and a large group can trade
 * that for many new poor tets). Measured on 10 meshes x 5 methods: with fewer poor tets as
 * the rule, pointy's force shell went from 0 to 0.39 % below 1 degree (a group taken where
 * the pairs did better), with half of them the torus's force shell 0.58 -> 0.23 % but
 * pointy's sdf shell 0.11 -> 0.25 %; a quarter changes the sphere alone among the force
 * shells (2.47 -> 0.16 %, 13.1 -> 0.7 % below 5 degrees) */
#define SM__STAR_RULE(ev) (4 * (ev).nb_after <= (ev).nb_before && (ev).after >= (ev).before)

/* Converged groups (sm__cl_greedy, before the pairs): inner points that lie much closer to
 * each other than to the surface (tet edges shorter than SM__STAR_NEAR of their depth and
 * the collapse reach) are the top of prisms whose traces converge on one point or curve;
 * their tets are needles that no pair collapse can mend (any pair inverts a tet there). A
 * whole group goes to its point nearest the group's centroid if sm__cl_try accepts it: every
 * tet around it then has one inner point and must be positive (the group's prisms are a star
 * around that point), as on the sphere, whose traces all run to the centre. */
static size_t sm__cl_stars(sm__cl *c, size_t nv, double tol, const double *depth,
                           const unsigned char *frozen)
{
    const sm_tetmesh *tm = c->tm;
    const size_t np = tm->np;
    uint32_t *u = sm_malloc_array(np ? np : 1, sizeof(uint32_t));
    uint32_t *ord = sm_malloc_array(np ? np : 1, sizeof(uint32_t));
    uint32_t *G = sm_malloc_array(np ? np : 1, sizeof(uint32_t));
    size_t nmerge = 0;
    if (!u || !ord || !G) {
        sm_free(u);
        sm_free(ord);
        sm_free(G);
        return 0; /* an optimisation only: nothing merged */
    }
    for (size_t i = 0; i < np; i++)
        u[i] = (uint32_t)i;
    for (size_t t = 0; t < tm->ntet; t++) {
        const uint32_t *tv = tm->tet + 4 * t;
        for (int a = 0; a < 4; a++)
            for (int b = a + 1; b < 4; b++) {
                uint32_t pa = tv[a], pb = tv[b];
                double d;
                if (pa < nv || pb < nv || pa == pb || frozen[pa] || frozen[pb])
                    continue;
                d = sqrt(sm_dist2(tm->p + 3 * (size_t)pa, tm->p + 3 * (size_t)pb));
                if (d <= tol && d <= SM__STAR_NEAR * fmin(depth[pa], depth[pb])) {
                    uint32_t ra = sm_uf_find(u, pa), rb = sm_uf_find(u, pb);
                    if (ra != rb)
                        u[ra < rb ? rb : ra] = ra < rb ? ra : rb;
                }
            }
    }
    /* the groups, each as a run of ord (counting sort by group) */
    {
        size_t *cnt = sm_calloc_array(np + 1, sizeof(size_t));
        if (!cnt) {
            sm_free(u);
            sm_free(ord);
            sm_free(G);
            return 0;
        }
        for (size_t i = 0; i < np; i++) {
            u[i] = sm_uf_find(u, (uint32_t)i); /* every entry its root from here on */
            cnt[u[i] + 1]++;
        }
        for (size_t i = 0; i < np; i++)
            cnt[i + 1] += cnt[i];
        for (size_t i = 0; i < np; i++)
            ord[cnt[u[i]]++] = (uint32_t)i;
        for (size_t i = 0; i < np;) {
            size_t n = 1, target = 0, g = 0;
            double cen[3] = {0, 0, 0}, best = INFINITY;
            sm__cl_eval ev;
            while (i + n < np && u[ord[i + n]] == u[ord[i]])
                n++;
            /* members not already taken by an earlier group's growth (below) */
            for (size_t k = 0; k < n; k++)
                if (c->root[ord[i + k]] == ord[i + k])
                    G[g++] = ord[i + k];
            if (g >= 3 && ord[i] >= nv && g <= INT32_MAX) {
                for (size_t k = 0; k < g; k++)
                    for (int a = 0; a < 3; a++)
                        cen[a] += tm->p[3 * (size_t)G[k] + (size_t)a] / (double)g;
                for (size_t k = 0; k < g; k++) {
                    double d2 = sm_dist2(tm->p + 3 * (size_t)G[k], cen);
                    if (d2 < best)
                        best = d2, target = k;
                }
                /* a tet that would invert holds an inner point just outside the group (the
                 * sphere's traces end scattered around the centre, and the repair leaves a
                 * few shortened ones further out, beyond the reach of the edges above): the
                 * group takes it if it is within twice the reach of the target and within
                 * SM__STAR_FAR of its own depth, and tries again. On the sphere with force
                 * at N = 112 and 128 the whole group failed on such a point and 2.9-3.1 % of
                 * the tets stayed below 1 degree; now every trace ends at the one centre at
                 * N = 96-160. */
                for (int grow = 0;; grow++) {
                    int added = 0;
                    if (sm__cl_try(c, G, (int)g, (int)target, &ev) && SM__STAR_RULE(ev)) {
                        sm__cl_apply(c, G, (int)g, (int)target);
                        nmerge += g - 1;
                        break;
                    }
                    if (grow >= SM__STAR_GROW || ev.fail_tet == UINT32_MAX)
                        break;
                    for (int k = 0; k < 4; k++) {
                        uint32_t r = sm__cl_find(c, tm->tet[4 * (size_t)ev.fail_tet + (size_t)k]);
                        double d;
                        int dup = 0;
                        if (r < nv || frozen[r] || c->root[r] != r)
                            continue;
                        for (size_t q = 0; q < g && !dup; q++)
                            dup = G[q] == r;
                        d = sqrt(sm_dist2(tm->p + 3 * (size_t)r, tm->p + 3 * (size_t)G[target]));
                        if (dup || !(d <= 2.0 * tol) || !(d <= SM__STAR_FAR * depth[r]))
                            continue;
                        G[g++] = r;
                        added = 1;
                    }
                    if (!added || g > INT32_MAX)
                        break;
                }
            }
            i += n;
        }
        sm_free(cnt);
    }
    sm_free(u);
    sm_free(ord);
    sm_free(G);
    return nmerge;
}

#define SM__CL_MAX 16 /* points of one cluster collapse */
/* the sweeps of sm__collapse's passes: converged groups first (2, checked on their own: a
 * failing group must not take the pairs' collapses with it), then pairs (0), then pairs
 * and their clusters (1) */
#define SM__CL_MODE(pass) ((pass) == 0 ? 2 : (pass) > 1)

/* One greedy sweep over the shell's poor tets (sm__collapse): collapses applied one after
 * the other; points with frozen[p] set never move nor take another. For an edge of a poor
 * tet, either of its points may take the other's place; if neither is accepted, its
 * cluster (the inner points sharing a tet with either, within the edge's length of its
 * midpoint) may go to the one of them nearest their centroid (traces converging on one
 * point: any pair collapse there inverts a tet, all of them at once do not). Resets c
 * first. Returns the number of points merged away. */
static size_t sm__cl_greedy(sm__cl *c, size_t nv, double tol, const double *depth,
                            const unsigned char *frozen, int mode /* SM__CL_MODE */)
{
    const sm_tetmesh *tm = c->tm;
    size_t nmerge = 0;
    for (size_t i = 0; i < tm->np; i++)
        c->root[i] = (uint32_t)i, c->next[i] = UINT32_MAX, c->pmark[i] = 0, c->ver[i] = 0;
    c->pstamp = c->tstamp = 0;
    memset(c->dead, 0, tm->ntet);
    memset(c->tmark, 0, tm->ntet * sizeof(uint32_t));
    memcpy(c->q, c->q0, tm->ntet * sizeof(double)); /* the shell as it was */
    if (mode == 2)
        return sm__cl_stars(c, nv, tol, depth, frozen);
    for (size_t t0 = 0; t0 < tm->ntet; t0++) {
        int again = 1;
        while (again && !c->dead[t0] && c->q[t0] < SM__COLLAPSE_BELOW) {
            uint32_t tv[4];
            again = 0;
            for (int k = 0; k < 4; k++)
                tv[k] = sm__cl_find(c, tm->tet[4 * t0 + (size_t)k]);
            for (int a = 0; a < 4 && !again; a++)
                for (int b = a + 1; b < 4 && !again; b++) {
                    uint32_t pa = tv[a], pb = tv[b], C[SM__CL_MAX];
                    double d[3], dl, mid[3];
                    sm__cl_eval ev[2];
                    int ok[2], n = 2;
                    if (pa < nv || pb < nv || pa == pb || frozen[pa] || frozen[pb])
                        continue;
                    sm_sub3(tm->p + 3 * (size_t)pa, tm->p + 3 * (size_t)pb, d);
                    dl = sm_norm3(d);
                    if (!(dl <= tol) || 4.0 * dl * dl > fmin(depth[pa], depth[pb]) * fmin(depth[pa], depth[pb]))
                        continue;
                    C[0] = pa, C[1] = pb;
                    for (int side = 0; side < 2; side++) {
                        /* side 0: pb goes to pa */
                        uint32_t from = C[1 - side], to = C[side];
                        if (sm__cl_refused(c, from, to)) {
                            ok[side] = 0;
                            continue;
                        }
                        ok[side] = sm__cl_try(c, C, 2, side, &ev[side]);
                        if (!ok[side])
                            sm__cl_refuse(c, from, to);
                    }
                    if (ok[0] || ok[1]) {
                        int side = ok[1] && (!ok[0] || ev[1].nb_after < ev[0].nb_after ||
                                             (ev[1].nb_after == ev[0].nb_after && ev[1].after > ev[0].after));
                        sm__cl_apply(c, C, 2, side);
                        nmerge++;
                        again = 1; /* t0 may be gone, or still poor: look again */
                        continue;
                    }
                    if (mode != 1)
                        continue;
                    /* the cluster around the edge */
                    for (int k = 0; k < 3; k++)
                        mid[k] = 0.5 * (tm->p[3 * (size_t)pa + (size_t)k] + tm->p[3 * (size_t)pb + (size_t)k]);
                    for (int w = 0; w < 2 && n < SM__CL_MAX; w++)
                        SM__CL_FOR_TETS(c, C[w], j, t) {
                            for (int k = 0; k < 4 && n < SM__CL_MAX; k++) {
                                uint32_t r = sm__cl_find(c, tm->tet[4 * (size_t)t + (size_t)k]);
                                double e2[3], dr;
                                int dup = 0;
                                if (r < nv || frozen[r])
                                    continue;
                                for (int i = 0; i < n; i++)
                                    dup |= C[i] == r;
                                if (dup)
                                    continue;
                                sm_sub3(tm->p + 3 * (size_t)r, mid, e2);
                                dr = sm_norm3(e2);
                                if (dr <= dl && 4.0 * dr * dr <= depth[r] * depth[r])
                                    C[n++] = r;
                            }
                        }
                    if (n > 2) {
                        double cen[3] = {0, 0, 0}, best = INFINITY;
                        int target = 0;
                        for (int i = 0; i < n; i++)
                            for (int k = 0; k < 3; k++)
                                cen[k] += tm->p[3 * (size_t)C[i] + (size_t)k] / n;
                        for (int i = 0; i < n; i++) {
                            double e2[3];
                            sm_sub3(tm->p + 3 * (size_t)C[i], cen, e2);
                            if (sm_norm3(e2) < best)
                                best = sm_norm3(e2), target = i;
                        }
                        if (sm__cl_try(c, C, n, target, &ev[0])) {
                            sm__cl_apply(c, C, n, target);
                            nmerge += (size_t)n - 1;
                            again = 1;
                        }
                    }
                }
        }
    }
    return nmerge;
}

/* The collapses of a sweep (c's roots) whose merged group holds a point with flag[p] set are
 * undone, the others stay; *left = the points still merged away. */
static sm_status sm__cl_undo_near(sm__cl *c, const unsigned char *flag, size_t *left)
{
    const size_t np = c->tm->np;
    uint32_t *r = sm_malloc_array(np ? np : 1, sizeof(uint32_t));
    unsigned char *undo = sm_calloc_array(np ? np : 1, 1);
    *left = 0;
    if (!r || !undo) {
        sm_free(r);
        sm_free(undo);
        return SM_ENOMEM;
    }
    for (size_t p = 0; p < np; p++) {
        r[p] = sm__cl_find(c, (uint32_t)p);
        if (flag[p])
            undo[r[p]] = 1;
    }
    for (size_t p = 0; p < np; p++) {
        if (undo[r[p]])
            c->root[p] = (uint32_t)p, c->next[p] = UINT32_MAX;
        *left += c->root[p] != p;
    }
    sm_free(r);
    sm_free(undo);
    return SM_OK;
}

static sm_status sm__collapse(const sm_mesh *m, const sm_extrusion *e, const sm_shell_opts *o,
                              sm_tetmesh **tmp, uint32_t *lp, sm__slots *S, sm_validator *val,
                              unsigned char *bad, size_t *done_out, size_t *undone_out)
{
    const size_t nv = m->nv, L = (size_t)o->layers, nl = (L + 1) * nv;
    const double tol = SM__COLLAPSE_REACH * o->weld_tol;
    sm_status st = SM_OK;
    size_t total = 0, total_undone = 0;
    uint32_t *lp0 = sm_malloc_array(nl ? nl : 1, sizeof(uint32_t));
    unsigned char *frozen_lab = sm_calloc_array(nl ? nl : 1, 1);
    *done_out = 0;
    *undone_out = 0;
    if (!lp0 || !frozen_lab || !(tol > 0) || !o->order) {
        sm_free(lp0);
        sm_free(frozen_lab);
        return lp0 && frozen_lab ? SM_OK : SM_ENOMEM;
    }
    for (int pass = 0; pass < 1 + SM__COLLAPSE_PASSES; pass++) {
        sm_tetmesh *tm = *tmp;
        const size_t np = tm->np;
        size_t *ptoff = NULL;
        uint32_t *ptet = NULL;
        uint32_t *root = sm_malloc_array(np ? np : 1, sizeof(uint32_t));
        uint32_t *next = sm_malloc_array(np ? np : 1, sizeof(uint32_t));
        unsigned char *dead = sm_calloc_array(tm->ntet ? tm->ntet : 1, 1);
        double *q = sm_malloc_array(tm->ntet ? tm->ntet : 1, sizeof(double));
        double *q0 = sm_malloc_array(tm->ntet ? tm->ntet : 1, sizeof(double));
        double *depth = sm_malloc_array(np ? np : 1, sizeof(double));
        unsigned char *near = sm_calloc_array(np ? np : 1, 1);
        uint32_t *pmark = sm_malloc_array(np ? np : 1, sizeof(uint32_t));
        uint32_t *tmark = sm_malloc_array(tm->ntet ? tm->ntet : 1, sizeof(uint32_t));
        uint32_t *ver = sm_malloc_array(np ? np : 1, sizeof(uint32_t));
        size_t nmerge = 0;
        sm__cl c;
        memset(&c, 0, sizeof c);
        if (!root || !next || !dead || !q || !q0 || !depth || !near || !pmark || !tmark || !ver)
            st = SM_ENOMEM;
        if (st == SM_OK)
            st = sm__point_tets(tm, &ptoff, &ptet);
        if (st == SM_OK)
            for (size_t t = 0; t < tm->ntet; t++) {
                const uint32_t *tv = tm->tet + 4 * t;
                q0[t] = sm_tet_min_dihedral(tm->p + 3 * (size_t)tv[0], tm->p + 3 * (size_t)tv[1],
                                            tm->p + 3 * (size_t)tv[2], tm->p + 3 * (size_t)tv[3]);
            }
        if (st == SM_OK) {
            c.tm = tm, c.ptoff = ptoff, c.ptet = ptet, c.root = root, c.next = next;
            c.dead = dead, c.q = q, c.q0 = q0, c.pmark = pmark, c.tmark = tmark;
            c.ver = ver, c.mkey = c.mval = NULL, c.mcap = c.mn = 0;
            /* depth of a point: distance to the surface point of (one of) its labels */
            for (size_t i = 0; i < np; i++)
                depth[i] = 0, root[i] = (uint32_t)i, next[i] = UINT32_MAX;
            for (size_t l = nv; l < nl; l++)
                if (lp[l] != UINT32_MAX && lp[l] >= nv && depth[lp[l]] == 0) {
                    const double *a = tm->p + 3 * (size_t)lp[l], *b = m->v + 3 * (l % nv);
                    double d[3] = {a[0] - b[0], a[1] - b[1], a[2] - b[2]};
                    depth[lp[l]] = sm_norm3(d);
                }
            /* points frozen by the failures of earlier passes stay frozen (their labels) */
            for (size_t l = nv; l < nl; l++)
                if (lp[l] != UINT32_MAX && frozen_lab[l])
                    near[lp[l]] = 1;
            nmerge = sm__cl_greedy(&c, nv, tol, depth, near, SM__CL_MODE(pass));
        }
        if (st == SM_OK && nmerge) {
            /* apply in label space, re-split, validate; revert the collapses at failures */
            memcpy(lp0, lp, nl * sizeof(uint32_t));
            int last = SM__COLLAPSE_TRIES, partial = 0;
            size_t undone = 0;
            for (int tries = 0; tries < last && nmerge; tries++) {
                sm_tetmesh *t2 = NULL;
                sm_validate_result vr;
                memcpy(lp, lp0, nl * sizeof(uint32_t));
                for (size_t l = 0; l < nl; l++)
                    if (lp[l] != UINT32_MAX)
                        lp[l] = sm__cl_find(&c, lp[l]);
                st = sm_shell_resplit(m, o, tm, lp, &t2);
                if (st == SM_OK)
                    st = sm__slots_build(m, e, o, t2, lp, S);
                if (st == SM_OK)
                    st = sm__check_step(S, val, bad, nl, &vr);
                if (st != SM_OK) {
                    sm_tetmesh_destroy(t2);
                    break;
                }
                if (sm__passed(&vr)) {
                    /* kept if no more tets below 1 or 5 degrees than before: a partial
                     * revert leaves collapses whose neighbourhood was judged otherwise */
                    /* (the sweep's angles are those of the re-split shell: the same tets,
                     * the dropped ones dead) */
                    size_t n1[2] = {0, 0}, n5[2] = {0, 0};
                    for (size_t t = 0; t < tm->ntet; t++) {
                        n1[0] += q0[t] < 1.0;
                        n5[0] += q0[t] < 5.0;
                        if (!dead[t] && !partial) {
                            n1[1] += q[t] < 1.0;
                            n5[1] += q[t] < 5.0;
                        }
                    }
                    for (size_t t = 0; partial && t < t2->ntet; t++) {
                        /* a partial undo: the angles of the re-split shell itself */
                        const uint32_t *tv = t2->tet + 4 * t;
                        double a = sm_tet_min_dihedral(t2->p + 3 * (size_t)tv[0],
                                                       t2->p + 3 * (size_t)tv[1],
                                                       t2->p + 3 * (size_t)tv[2],
                                                       t2->p + 3 * (size_t)tv[3]);
                        n1[1] += a < 1.0;
                        n5[1] += a < 5.0;
                    }
                    if (n1[1] > n1[0] || n5[1] > n5[0]) {
                        sm_tetmesh_destroy(t2);
                        nmerge = 0;
                        break;
                    }
                    sm_tetmesh_destroy(*tmp);
                    *tmp = t2;
                    total += nmerge;
                    total_undone += undone;
                    break;
                }
                sm_tetmesh_destroy(t2);
                /* the points flagged (through any of their labels) are frozen and the sweep
                 * runs again from the shell as it was (every collapse it keeps judged where
                 * it is); after the last sweep, the collapses with a flagged point are
                 * undone and the others checked again, up to SM__COLLAPSE_UNDOS times
                 * (spot's aof shell: 34, 6, then 4 crossings in three sweeps, and no
                 * collapse at all without this); if that fails too, none is kept */
                if (partial >= SM__COLLAPSE_UNDOS) {
                    nmerge = 0;
                    break;
                }
                for (size_t l = 0; l < nl; l++) {
                    uint32_t p0 = lp0[l];
                    if (p0 != UINT32_MAX && (bad[l] || (lp[l] != UINT32_MAX && S->lab_of[lp[l]] != UINT32_MAX &&
                                                        bad[S->lab_of[lp[l]]])))
                        near[p0] = 1, frozen_lab[l] = pass > 0 || frozen_lab[l];
                }
                if (tries >= SM__COLLAPSE_TRIES - 1) {
                    size_t before = nmerge;
                    st = sm__cl_undo_near(&c, near, &nmerge);
                    if (st != SM_OK)
                        break;
                    undone += before - nmerge;
                    partial++;
                    last++;
                    continue;
                }
                nmerge = sm__cl_greedy(&c, nv, tol, depth, near, SM__CL_MODE(pass));
            }
            if (st == SM_OK && !nmerge) {
                /* nothing kept: the view and lp back to the shell as it was */
                memcpy(lp, lp0, nl * sizeof(uint32_t));
                st = sm__slots_build(m, e, o, *tmp, lp, S);
            }
        }
        sm_free(ptoff);
        sm_free(ptet);
        sm_free(root);
        sm_free(next);
        sm_free(dead);
        sm_free(q);
        sm_free(q0);
        sm_free(depth);
        sm_free(near);
        sm_free(pmark);
        sm_free(tmark);
        sm_free(ver);
        sm_free(c.mkey);
        sm_free(c.mval);
        if (st != SM_OK || (!nmerge && pass > 0))
            break; /* (the group pass may find nothing: the pairs come next) */
    }
    sm_free(lp0);
    sm_free(frozen_lab);
    *done_out = total;
    *undone_out = total_undone;
    return st;
}

/* Quality by smoothing inner points (after the collapse, on the final shell). A point on no
 * boundary face (a middle layer point of a vertex with several layers, or one welded there)
 * has a closed link; while every tet of its star stays positive (exact) the star tiles the
 * same region wherever the point is (the link's winding number), so it may move anywhere
 * inside that kernel without changing the shell's faces, its fill or its validity. A point on
 * the inner boundary (every point of a one-layer shell but the surface's) moves too, as long
 * as its star loses no volume (the shell only thickens there), and the validator judges the
 * moved inner surface (crossings, folds). Each inner point of a poor tet (below
 * SM__SMOOTH_BELOW degrees for one layer, SM__SMOOTH_BELOW_L for several) tries the
 * centroid of its link and half way to it, then a compass search (the
 * three axes both ways, and the normal of the face opposite it in its worst tet), halving
 * the step when no direction gains. A candidate is better if every tet stays positive and
 * not flat, the smallest angle of the star does not fall, no more of its tets fall below 1
 * and 5 degrees (with several layers, counting those below 10 too kept the box's last tet
 * below 1 degree: a move that mends it pushes another below 10), and the sum of 1 / sqrt(1 - cos) over its tets' smallest
 * angles (about sqrt 2 over the angle: the worst weigh most) falls: raising the smallest
 * angle alone took the sphere's median (--layers auto) from 44.9 to 42.0 degrees and
 * pointy's from 30.0 to 29.3, the sum keeps the good tets around. Up to SM__SMOOTH_PASSES
 * sweeps over the poor tets (Gauss-Seidel; after the first only points whose star changed);
 * then validated (incremental: the moved points' tets), the moves at failures undone (with
 * one ring around them, two from the second failure on), SM__SMOOTH_CHECKS times, then all.
 * Measured on 10 meshes x 5 methods, one layer: below 1 degree lower or equal on every run
 * (bunny sdf 0.24 -> 0.05 %, rocker-arm sdf 0.32 -> 0.07, sphere force 0.15 -> 0), fill up by
 * 0-0.5 points; letting a star lose 0.5 % or 2 % of its volume gained little more quality
 * for up to 1.3 points of fill. Layer transitions under --layers auto (an inner point of a
 * vertex with fewer layers next to two of a neighbour's) left the box and the cylinder 0.19 %
 * of tets below 1 degree; this takes the box to none. */
#define SM__SMOOTH_BELOW 5.0   /* one layer */
#define SM__SMOOTH_BELOW_L 10.0 /* several layers (the quality mode) */
#define SM__SMOOTH_HALVINGS 4   /* the step halves this many times before a point stops */
#define SM__SMOOTH_PASSES 3
#define SM__SMOOTH_CHECKS 6 /* validations with partial reverts before every move goes back */
#define SM__SMOOTH_STAR 256 /* larger stars are left as they are */
#define SM__SMOOTH_ITERS 40 /* compass steps per point (12 gave the same shells) */
#define SM__SMOOTH_H 0.25   /* first step: this share of the mean distance to the link */

typedef struct sm__star {
    const sm_tetmesh *tm;
    double c_below, c5, c1; /* cosines of the poor tets' bound, 5 and 1 degrees */
    double vmin;            /* an open star's 6 V may not fall below this (-1: closed) */
    uint32_t p, t[SM__SMOOTH_STAR];
    int n;
} sm__star;

/* The star with its point at x: the largest cosine of its tets' smallest angles (-2 if a tet
 * is not positive or is flat, or if a tet's cosine is at or above bound), how many of its
 * tets are below 5 and 1 degrees (packed, each count in 10 bits: a star has
 * at most SM__SMOOTH_STAR tets), the sum of 1 / sqrt(1 - cos) (about sqrt 2 / angle: the
 * worst tets weigh most), and *worst = the index of the worst tet (tried first). */
static double sm__star_eval(const sm__star *s, const double x[3], double bound, int first,
                            int *nbelow, int *worst, double *pen)
{
    double cw = -1.0, vol = 0;
    *nbelow = 0;
    *worst = first;
    *pen = 0;
    for (int i0 = 0; i0 < s->n; i0++) {
        int i = i0 == 0 ? first : i0 == first ? 0 : i0;
        const uint32_t *tv = s->tm->tet + 4 * (size_t)s->t[i];
        const double *y[4];
        double cs;
        for (int k = 0; k < 4; k++)
            y[k] = tv[k] == s->p ? x : s->tm->p + 3 * (size_t)tv[k];
        cs = sm_tet_max_dihedral_cos(y[0], y[1], y[2], y[3]);
        if (bound > 1.5) {
            /* the point where it is (bound 2): its flat tets (passed by the validator,
             * whose bound is far below sm_tet_flat_or_inverted's) are what a move mends */
            if (sm_orient3d(y[0], y[1], y[2], y[3]) <= 0)
                return -2;
            cs = fmin(cs, 1.0);
        } else if (cs >= bound || cs >= 1.0 || sm_orient3d(y[0], y[1], y[2], y[3]) <= 0 ||
                   sm_tet_flat_or_inverted(y[0], y[1], y[2], y[3]))
            return -2;
        *nbelow += (cs > s->c5) + ((cs > s->c1) << 10);
        vol += s->vmin >= 0 ? sm_det3(y[0], y[1], y[2], y[3]) : 0;
        *pen += 1.0 / sqrt(fmax(1.0 - cs, 1e-300));
        if (cs > cw)
            cw = cs, *worst = i;
    }
    return s->vmin >= 0 && vol < s->vmin ? -2 : cw;
}

/* 1 if no count of a (packed as by sm__star_eval) is above b's */
static int sm__star_no_more(int a, int b)
{
    for (int k = 0; k < 2; k++)
        if (((a >> (10 * k)) & 1023) > ((b >> (10 * k)) & 1023))
            return 0;
    return 1;
}

/* 1 if point p of tm (star in s) is on no boundary face: every edge of its link is shared by
 * two of its tets */
static int sm__star_closed(const sm__star *s)
{
    uint64_t e[3 * SM__SMOOTH_STAR];
    int ne = 0;
    for (int i = 0; i < s->n; i++) {
        const uint32_t *tv = s->tm->tet + 4 * (size_t)s->t[i];
        uint32_t o[3];
        int k2 = 0;
        for (int k = 0; k < 4; k++)
            if (tv[k] != s->p)
                o[k2++] = tv[k];
        if (k2 != 3)
            return 0;
        for (int a = 0; a < 3; a++) {
            uint32_t u = o[a], w = o[(a + 1) % 3];
            e[ne++] = u < w ? ((uint64_t)u << 32) | w : ((uint64_t)w << 32) | u;
        }
    }
    /* insertion sort: stars are small */
    for (int i = 1; i < ne; i++) {
        uint64_t k = e[i];
        int j = i - 1;
        while (j >= 0 && e[j] > k) {
            e[j + 1] = e[j];
            j--;
        }
        e[j + 1] = k;
    }
    for (int i = 0; i < ne;) {
        int j = i;
        while (j < ne && e[j] == e[i])
            j++;
        if (j - i != 2)
            return 0;
        i = j;
    }
    return 1;
}

/* moves point s->p of tm (in place, pt) to a better position (as above); 1 if it moved */
static int sm__smooth_point(sm__star *s, double *pt, int open)
{
    double x[3], best[3], cen[3] = {0, 0, 0}, c0, cb, pb, h = 0;
    int nb0, worst, nlink = 0;
    memcpy(x, pt, sizeof x);
    s->vmin = -1;
    if (open) {
        double v = 0;
        for (int i = 0; i < s->n; i++) {
            const uint32_t *tv = s->tm->tet + 4 * (size_t)s->t[i];
            v += sm_det3(s->tm->p + 3 * (size_t)tv[0], s->tm->p + 3 * (size_t)tv[1],
                         s->tm->p + 3 * (size_t)tv[2], s->tm->p + 3 * (size_t)tv[3]);
        }
        s->vmin = v;
    }
    c0 = sm__star_eval(s, x, 2.0, 0, &nb0, &worst, &pb);
    if (c0 < -1.5)
        return 0;
    for (int i = 0; i < s->n; i++) {
        const uint32_t *tv = s->tm->tet + 4 * (size_t)s->t[i];
        for (int k = 0; k < 4; k++)
            if (tv[k] != s->p) {
                const double *y = s->tm->p + 3 * (size_t)tv[k];
                for (int c = 0; c < 3; c++)
                    cen[c] += y[c];
                h += sqrt(sm_dist2(y, x));
                nlink++;
            }
    }
    if (!nlink)
        return 0;
    for (int c = 0; c < 3; c++)
        cen[c] /= nlink;
    h = SM__SMOOTH_H * h / nlink;
    memcpy(best, x, sizeof best);
    cb = c0;
    for (int it = -2, fails = 0; it < SM__SMOOTH_ITERS && fails < SM__SMOOTH_HALVINGS; it++) {
        double dirs[7][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}, {0, 0, 0}};
        double gc = cb, gp = pb, yb[3];
        int gw = worst, found = 0, nd = 7;
        if (it < 0) {
            /* the link's centroid, then half way to it */
            for (int c = 0; c < 3; c++)
                dirs[0][c] = (it == -2 ? cen[c] : 0.5 * (cen[c] + x[c])) - best[c];
            nd = 1;
        } else {
            /* the worst tet's height direction at the point: away from its opposite face */
            const uint32_t *tv = s->tm->tet + 4 * (size_t)s->t[worst];
            const double *f[3];
            double u[3], v[3], n[3], d[3], nn;
            int k2 = 0;
            for (int k = 0; k < 4; k++)
                if (tv[k] != s->p)
                    f[k2++] = s->tm->p + 3 * (size_t)tv[k];
            sm_sub3(f[1], f[0], u);
            sm_sub3(f[2], f[0], v);
            sm_cross3(u, v, n);
            sm_sub3(best, f[0], d);
            nn = sm_norm3(n);
            if (!(nn > 0))
                nd = 6;
            else
                for (int c = 0; c < 3; c++)
                    dirs[6][c] = (sm_dot3(n, d) >= 0 ? 1 : -1) * h * n[c] / nn;
            for (int dI = 0; dI < 6; dI++)
                for (int c = 0; c < 3; c++)
                    dirs[dI][c] *= h;
        }
        for (int dI = 0; dI < nd; dI++) {
            double y[3], cq, pen;
            int nb, w;
            for (int c = 0; c < 3; c++)
                y[c] = best[c] + dirs[dI][c];
            /* the smallest angle may not fall (its cosine not rise) */
            cq = sm__star_eval(s, y, cb + 1e-15, worst, &nb, &w, &pen);
            if (cq < -1.5 || !sm__star_no_more(nb, nb0))
                continue;
            if (pen < gp * (1 - 1e-9))
                gc = cq, gp = pen, gw = w, memcpy(yb, y, sizeof yb), found = 1;
        }
        if (found) {
            cb = gc, pb = gp, worst = gw;
            memcpy(best, yb, sizeof best);
        } else if (it >= 0) {
            h *= 0.5;
            fails++;
        }
    }
    if (memcmp(best, x, sizeof x) == 0 || !(cb <= c0))
        return 0;
    memcpy(pt, best, sizeof best);
    return 1;
}

static sm_status sm__smooth(const sm_mesh *m, sm_extrusion *e, const sm_shell_opts *o,
                            sm_tetmesh *tm, const uint32_t *lp, sm__slots *S,
                            sm_validator *val, unsigned char *bad, size_t *moved_out)
{
    const size_t nv = m->nv, nl = ((size_t)o->layers + 1) * nv;
    size_t *ptoff = NULL, nmoved = 0;
    uint32_t *ptet = NULL;
    unsigned char *state = sm_calloc_array(tm->np ? tm->np : 1, 1); /* 1 closed, 2 not */
    unsigned char *hitp = sm_malloc_array(tm->np ? tm->np : 1, 1);
    double *old = NULL;
    sm__star *s = sm_malloc_array(1, sizeof *s);
    sm_status st = SM_OK;
    *moved_out = 0;
    if (!state || !s || !hitp) {
        st = SM_ENOMEM;
        goto out;
    }
    st = sm__point_tets(tm, &ptoff, &ptet);
    if (st != SM_OK)
        goto out;
    old = sm_malloc_array(tm->np ? tm->np : 1, 3 * sizeof(double));
    if (!old) {
        st = SM_ENOMEM;
        goto out;
    }
    s->tm = tm;
    s->c_below = cos((o->layers > 1 ? SM__SMOOTH_BELOW_L : SM__SMOOTH_BELOW) * M_PI / 180.0);
    s->c5 = cos(5.0 * M_PI / 180.0);
    s->c1 = cos(1.0 * M_PI / 180.0);
    /* phase 0: points on the inner boundary (validated, moves at failures undone); phase 1:
     * interior points, on the inner surface phase 0 left (valid by construction) */
    for (int phase = 0; phase < 2; phase++) {
        size_t pmoved = 0;
        memcpy(old, tm->p, tm->np * 3 * sizeof(double));
        for (int pass = 0; pass < SM__SMOOTH_PASSES; pass++) {
            size_t moved = 0;
            /* each point once per pass, and after the first pass only those whose star
             * changed (state bit 4: to try in this pass; bit 8: a point of its star moved) */
            for (size_t q = 0; q < tm->np; q++)
                state[q] = (unsigned char)((state[q] & 3) | (pass == 0 || (state[q] & 8) ? 4 : 0));
            for (size_t t = 0; t < tm->ntet; t++) {
                const uint32_t *tv = tm->tet + 4 * t;
                if (sm_tet_max_dihedral_cos(tm->p + 3 * (size_t)tv[0], tm->p + 3 * (size_t)tv[1],
                                            tm->p + 3 * (size_t)tv[2],
                                            tm->p + 3 * (size_t)tv[3]) <= s->c_below)
                    continue;
                for (int k = 0; k < 4; k++) {
                    uint32_t p = tv[k];
                    size_t deg = ptoff[p + 1] - ptoff[p];
                    if (p < nv || deg > SM__SMOOTH_STAR || !(state[p] & 4))
                        continue;
                    state[p] &= (unsigned char)~4; /* once per pass */
                    s->p = p;
                    s->n = (int)deg;
                    for (size_t j = 0; j < deg; j++)
                        s->t[j] = ptet[ptoff[p] + j];
                    if (!(state[p] & 3))
                        state[p] |= sm__star_closed(s) ? 1 : 2;
                    if ((state[p] & 3) != (phase ? 1 : 2))
                        continue;
                    if (sm__smooth_point(s, tm->p + 3 * (size_t)p, phase == 0)) {
                        moved++;
                        for (int i = 0; i < s->n; i++)
                            for (int k2 = 0; k2 < 4; k2++)
                                state[tm->tet[4 * (size_t)s->t[i] + (size_t)k2]] |= 8;
                    }
                }
            }
            pmoved += moved;
            if (!moved)
                break;
        }
        /* validate; the moved points at failing elements go back, with those sharing a tet
         * with one (from the second failure on, two rings), up to SM__SMOOTH_CHECKS times,
         * then every move of the phase (the shell as it was, valid) */
        for (int tries = 0; pmoved && tries <= SM__SMOOTH_CHECKS + 1; tries++) {
            sm_validate_result vr;
            size_t back = 0;
            st = sm__check_moved(tm, S, val, bad, nl, &vr);
            if (st != SM_OK || sm__passed(&vr) || tries > SM__SMOOTH_CHECKS)
                break;
            for (size_t q = 0; q < tm->np; q++)
                hitp[q] = tries == SM__SMOOTH_CHECKS || (S->lab_of[q] != UINT32_MAX && bad[S->lab_of[q]]);
            for (int ring = 0; ring < (tries ? 2 : 1); ring++) {
                for (size_t t = 0; t < tm->ntet; t++) {
                    const uint32_t *tv = tm->tet + 4 * t;
                    int hit = 0;
                    for (int k = 0; k < 4; k++)
                        hit |= hitp[tv[k]] & 1;
                    for (int k = 0; k < 4 && hit; k++)
                        hitp[tv[k]] |= 2;
                }
                for (size_t q = 0; q < tm->np; q++)
                    hitp[q] = (unsigned char)(hitp[q] ? 1 : 0);
            }
            for (size_t q = 0; q < tm->np; q++)
                if (hitp[q] && memcmp(old + 3 * q, tm->p + 3 * q, 3 * sizeof(double))) {
                    memcpy(tm->p + 3 * q, old + 3 * q, 3 * sizeof(double));
                    back++;
                }
            if (!back && tries < SM__SMOOTH_CHECKS)
                tries = SM__SMOOTH_CHECKS - 1; /* nothing moved near the failure: all back next */
        }
        if (st != SM_OK)
            goto out;
        /* moved points count once however many passes moved them */
        for (size_t q = 0; pmoved && q < tm->np; q++)
            nmoved += memcmp(old + 3 * q, tm->p + 3 * q, 3 * sizeof(double)) != 0;
        /* the extrusion follows its moved end points (the inner surface handed out) */
        for (size_t v = 0; pmoved && phase == 0 && v < nv; v++) {
            size_t lv = o->vlayers ? o->vlayers[v] : (size_t)o->layers;
            uint32_t q = lp[lv * nv + v];
            double d[3], len;
            if (q == UINT32_MAX || q < nv || !memcmp(old + 3 * (size_t)q, tm->p + 3 * (size_t)q, 3 * sizeof(double)))
                continue;
            sm_sub3(tm->p + 3 * (size_t)q, m->v + 3 * v, d);
            len = sm_norm3(d);
            if (!(len > 0))
                continue;
            e->len[v] = len;
            for (int k = 0; k < 3; k++)
                e->dir[3 * v + (size_t)k] = d[k] / len;
        }
    }
    *moved_out = nmoved;
out:
    sm_free(ptoff);
    sm_free(ptet);
    sm_free(state);
    sm_free(hitp);
    sm_free(old);
    sm_free(s);
    return st;
}
/* The smallest dihedral angle of the tets around each vertex's inner points (q[v], 180 if
 * none); only vertices with only[v] set when only is not NULL (the others get 180). */
static sm_status sm__vertex_quality(const sm_mesh *m, const sm_shell_opts *o, const sm_tetmesh *tm,
                                    const uint32_t *lp, const unsigned char *only, double *q)
{
    const size_t nv = m->nv, nl = ((size_t)o->layers + 1) * nv;
    uint32_t *pv = sm_malloc_array(tm->np ? tm->np : 1, sizeof(uint32_t));
    if (!pv)
        return SM_ENOMEM;
    for (size_t v = 0; v < nv; v++)
        q[v] = 180.0;
    for (size_t p = 0; p < tm->np; p++)
        pv[p] = UINT32_MAX;
    for (size_t l = nv; l < nl; l++)
        if (lp[l] != UINT32_MAX && lp[l] < tm->np && (!only || only[l % nv]))
            pv[lp[l]] = (uint32_t)(l % nv);
    for (size_t t = 0; t < tm->ntet; t++) {
        const uint32_t *tv = tm->tet + 4 * t;
        double d;
        int any = 0;
        for (int k = 0; k < 4; k++)
            any |= pv[tv[k]] != UINT32_MAX;
        if (!any)
            continue;
        d = sm_tet_min_dihedral(tm->p + 3 * (size_t)tv[0], tm->p + 3 * (size_t)tv[1],
                                tm->p + 3 * (size_t)tv[2], tm->p + 3 * (size_t)tv[3]);
        for (int k = 0; k < 4; k++)
            if (pv[tv[k]] != UINT32_MAX && d < q[pv[tv[k]]])
                q[pv[tv[k]]] = d;
    }
    sm_free(pv);
    return SM_OK;
}

/* After a valid growth step: flag[v] = 1 (flag cleared first) for the tried vertices whose
 * worst tet is below min_deg and worse than in the last valid shell (qbest: a sliver that
 * was there before is no reason to revert); *n = how many. qnow: nv scratch. */
static sm_status sm__grow_slivers(const sm_mesh *m, const sm_shell_opts *o, const sm_tetmesh *tm,
                                  const uint32_t *lp, const unsigned char *tried,
                                  const double *qbest, double min_deg, double *qnow,
                                  unsigned char *flag, int *n)
{
    sm_status st = sm__vertex_quality(m, o, tm, lp, tried, qnow);
    *n = 0;
    if (st != SM_OK)
        return st;
    memset(flag, 0, m->nv);
    for (size_t v = 0; v < m->nv; v++)
        if (tried[v] && qnow[v] < min_deg && qnow[v] < qbest[v]) {
            flag[v] = 1;
            (*n)++;
        }
    return SM_OK;
}

/* The inner labels of every point of a shell (CSR over points: labels of point q are
 * lab[off[q] .. off[q + 1])), from its label -> point map lp; the arrays grow as needed
 * (*cap: points the offsets have room for). */
static sm_status sm__weld_groups(const uint32_t *lp, size_t nl, size_t nv, size_t np,
                                 size_t **off, uint32_t **lab, size_t *cap)
{
    size_t *o;
    if (np + 1 > *cap) {
        size_t *no = sm_realloc_array(*off, np + 1, sizeof(size_t));
        uint32_t *nlb;
        if (!no)
            return SM_ENOMEM;
        *off = no;
        nlb = sm_realloc_array(*lab, nl, sizeof(uint32_t));
        if (!nlb)
            return SM_ENOMEM;
        *lab = nlb;
        *cap = np + 1;
    }
    o = *off;
    memset(o, 0, (np + 1) * sizeof(size_t));
    for (size_t l = nv; l < nl; l++)
        if (lp[l] != UINT32_MAX && lp[l] < np)
            o[lp[l] + 1]++;
    for (size_t q = 0; q < np; q++)
        o[q + 1] += o[q];
    for (size_t l = nv; l < nl; l++)
        if (lp[l] != UINT32_MAX && lp[l] < np)
            (*lab)[o[lp[l]]++] = (uint32_t)l;
    for (size_t q = np; q > 0; q--)
        o[q] = o[q - 1];
    o[0] = 0;
    return SM_OK;
}

/* The shell *tmp split again with the orders ord (its welds: best_lp, copied to
 * label_point for the result) and validated; *ok = 1 if it passed, and then *tmp and best_lp
 * are the re-split shell's, else they stay as they were. */
static sm_status sm__resplit_checked(const sm_mesh *m, const sm_extrusion *e,
                                     const sm_shell_opts *o, uint8_t *ord, sm_tetmesh **tmp,
                                     uint32_t *best_lp, uint32_t *label_point, sm__slots *S,
                                     sm_validator *val, unsigned char *bad, int *ok)
{
    const size_t nl = ((size_t)o->layers + 1) * m->nv;
    sm_shell_opts o2 = *o;
    sm_tetmesh *t2 = NULL;
    sm_validate_result vr;
    sm_status st;
    *ok = 0;
    o2.order = ord;
    memcpy(label_point, best_lp, nl * sizeof(uint32_t));
    st = sm_shell_resplit(m, &o2, *tmp, label_point, &t2);
    if (st == SM_OK)
        st = sm__slots_build(m, e, &o2, t2, label_point, S);
    if (st == SM_OK) {
        memset(bad, 0, nl);
        st = sm_validator_check(val, &S->view, bad, &vr, NULL, 0);
    }
    if (st != SM_OK || !sm__passed(&vr)) {
        sm_tetmesh_destroy(t2);
        return st;
    }
    *ok = 1;
    sm_tetmesh_destroy(*tmp);
    *tmp = t2;
    memcpy(best_lp, label_point, nl * sizeof(uint32_t));
    return SM_OK;
}

/* The weld figures of a build (into sst, if given). */
static void sm__weld_stats(sm_shell_stats *sst, const sm_shell_stats *b)
{
    if (!sst)
        return;
    sst->welded_points = b->welded_points;
    sst->unwelded_points = b->unwelded_points;
    sst->dropped_tets = b->dropped_tets;
    sst->weld_orders = b->weld_orders;
}

sm_status sm_shell_build_valid(const sm_mesh *m, sm_extrusion *e, const sm_shell_opts *o,
                               int repair, const sm_progress *p, sm_tetmesh **out,
                               sm_shell_stats *sst, sm_makevalid_stats *vst, sm_report *r)
{
    const size_t nv = m->nv, nl = ((size_t)o->layers + 1) * nv;
    sm_status st = SM_OK;
    uint32_t *label_point = NULL, *best_lp = NULL;
    uint8_t *ord = NULL, *bord = NULL, *best_ord = NULL;
    unsigned char *bad = NULL, *vbad = NULL, *ever = NULL, *tried = NULL, *scratch = NULL;
    size_t *voff = NULL;
    uint32_t *vadj = NULL;
    double *len0 = NULL, *good = NULL, *fail = NULL, *thin = NULL;
    unsigned char *pinned = NULL;
    sm_tetmesh *tm = NULL, *best = NULL;
    sm_validate_result vr;
    size_t pairs[2 * SM_DIAG_MAX_OVERLAPS];
    int have_good = 0, grow_steps = 0, shrink_rounds = 0;
    int sub_rounds = 0, q_rounds = 0; /* failed and sliver checks of this growth step */
    size_t prev_local = SIZE_MAX; /* local failures at the last check (see below) */
    size_t prev_fails = SIZE_MAX; /* failing elements at the last failed check of the step */
    sm_validator *val = NULL;
    sm__slots S;
    size_t *wgoff = NULL, wgcap = 0;
    double *qbest = NULL, *qnow = NULL;
    uint32_t *wglab = NULL;
    double t0, t1;

    *out = NULL;
    memset(vst, 0, sizeof *vst);
    memset(&S, 0, sizeof S);
    t0 = sm__mv_now();
    label_point = sm_malloc_array(nl, sizeof(uint32_t));
    best_lp = sm_malloc_array(nl, sizeof(uint32_t));
    S.p = sm_malloc_array(nl, 3 * sizeof(double));
    S.lab_of = sm_malloc_array(nl, sizeof(uint32_t));
    bad = sm_malloc_array(nl, 1);
    vbad = sm_malloc_array(nv, 1);
    ever = sm_calloc_array(nv, 1);
    tried = sm_calloc_array(nv, 1);
    len0 = sm_malloc_array(nv, sizeof(double));
    good = sm_malloc_array(nv, sizeof(double));
    fail = sm_malloc_array(nv, sizeof(double));
    thin = sm_malloc_array(nv ? nv : 1, sizeof(double));
    pinned = sm_malloc_array(nv ? nv : 1, 1);
    qbest = sm_malloc_array(nv ? nv : 1, sizeof(double));
    qnow = sm_malloc_array(nv ? nv : 1, sizeof(double));
    scratch = sm_malloc_array(nv, 1);
    bord = sm_malloc_array(m->nt ? m->nt : 1, 1);
    best_ord = sm_malloc_array(m->nt ? m->nt : 1, 1);
    voff = sm_calloc_array(nv + 1, sizeof(size_t));
    vadj = sm_malloc_array(m->nt, 6 * sizeof(uint32_t));
    if (!label_point || !best_lp || !qbest || !qnow || !vbad || !ever || !tried || !len0 ||
        !good || !fail || !S.p || !thin ||
        !pinned || !bord || !best_ord ||
        !S.lab_of || !bad || !scratch || !voff || !vadj || sm_validator_create(&val) != SM_OK) {
        st = SM_ENOMEM;
        goto done;
    }
    /* surface neighbours of every vertex (CSR; an edge is listed once per triangle) */
    for (size_t t = 0; t < 3 * m->nt; t++)
        voff[m->t[t] + 1] += 2;
    for (size_t v = 0; v < nv; v++)
        voff[v + 1] += voff[v];
    {
        size_t *at = sm_malloc_array(nv, sizeof(size_t));
        if (!at) {
            st = SM_ENOMEM;
            goto done;
        }
        memcpy(at, voff, nv * sizeof(size_t));
        for (size_t t = 0; t < m->nt; t++)
            for (int k = 0; k < 3; k++) {
                uint32_t a = m->t[3 * t + (size_t)k];
                vadj[at[a]++] = m->t[3 * t + (size_t)(k + 1) % 3];
                vadj[at[a]++] = m->t[3 * t + (size_t)(k + 2) % 3];
            }
        sm_free(at);
    }
    /* the raw shell (repair off) keeps the method's own directions and lengths */
    if (repair)
        st = sm__prepare(m, e, voff, vadj, thin, pinned, vst);
    else
        memset(pinned, 0, nv);
    if (st != SM_OK)
        goto done;
    memcpy(len0, e->len, nv * sizeof(double));
    for (size_t v = 0; v < nv; v++)
        fail[v] = INFINITY;
    for (int round = 0; round < SM__MV_MAX_ROUNDS; round++) {
        sm_shell_stats tmp;
        sm_shell_opts ob = *o;
        int valid, any_untried = 0, qfail;
        memset(&tmp, 0, sizeof tmp);
        sm_tetmesh_destroy(tm);
        tm = NULL;
        st = sm_shell_build(m, e, o, &tm, label_point, bord, &tmp, NULL);
        if (st != SM_OK)
            goto done;
        ob.order = bord; /* the orders this shell was split with */
        /* the weld figures are those of the shell kept: the last valid one, else this */
        if (!have_good)
            sm__weld_stats(sst, &tmp);
        /* rounds after the first re-check only what changed (same labels, same slots) */
        st = sm__slots_build(m, e, &ob, tm, label_point, &S);
        if (st != SM_OK)
            goto done;
        memset(bad, 0, nl);
        st = sm_validator_check(val, &S.view, bad, &vr, round == 0 ? pairs : NULL,
                                round == 0 ? SM_DIAG_MAX_OVERLAPS : 0);
        if (st != SM_OK)
            goto done;
        if (round == 0) {
            size_t np2 = vr.crossing_pairs < SM_DIAG_MAX_OVERLAPS ? vr.crossing_pairs
                                                                 : SM_DIAG_MAX_OVERLAPS;
            for (size_t k = 0; k < 2 * np2; k++)
                pairs[k] = S.comp_of[pairs[k]];
        }
        vst->rounds = round + 1;
        valid = sm__passed(&vr);
        {
            /* the points of a wrapped component that no local failure flagged (flag 2) wait
             * while the local failures (crossings, folds, inverted or flat tets) become
             * fewer from check to check: those make the winding number jump inside the
             * component, so it is judged again once they are gone. Only when they stall (a
             * surface turned inside out folds at a few points and stays so), or when none
             * of them can move, does the whole component shorten. */
            size_t local = vr.crossing_pairs + vr.inverted_tets + vr.flat_tets +
                           vr.folded_edges + vr.folded_points, ones = 0;
            if (vr.wrapped_components && local > 0 && local < prev_local) {
                for (size_t l = 0; l < nl; l++)
                    ones += bad[l] == 1;
                for (size_t l = 0; l < nl && ones; l++)
                    if (bad[l] == 2)
                        bad[l] = 0;
            }
            prev_local = valid ? SIZE_MAX : local;
        }
        if (round == 0) {
            vst->nsites = vr.crossing_pairs < SM_DIAG_MAX_OVERLAPS ? vr.crossing_pairs
                                                                   : SM_DIAG_MAX_OVERLAPS;
            for (size_t k = 0; k < vst->nsites; k++) {
                sm_overlap_site *o2 = &vst->sites[k];
                o2->tet_a = (uint32_t)pairs[2 * k];
                o2->tet_b = (uint32_t)pairs[2 * k + 1];
                for (int c = 0; c < 3; c++) {
                    double sa = 0, sb = 0;
                    for (int q = 0; q < 4; q++) {
                        sa += tm->p[3 * (size_t)tm->tet[4 * (size_t)o2->tet_a + (size_t)q] + (size_t)c];
                        sb += tm->p[3 * (size_t)tm->tet[4 * (size_t)o2->tet_b + (size_t)q] + (size_t)c];
                    }
                    o2->at[c] = (sa + sb) / 8.0;
                }
            }
            vst->initial_crossings = vr.crossing_pairs + vr.wrapped_components +
                                     vr.folded_edges + vr.folded_points;
            vst->initial_inverted = vr.inverted_tets + vr.flat_tets;
            vst->raw_volume = sm__tet_volume(tm);
        }
        vst->valid = valid;
        if (!valid)
            for (size_t l = 0; l < nl; l++)
                if (bad[l]) {
                    memcpy(vst->fail_at, S.p + 3 * l, sizeof vst->fail_at);
                    break;
                }
        vst->final_crossings = vr.crossing_pairs + vr.wrapped_components + vr.folded_edges +
                               vr.folded_points;
        vst->final_inverted = vr.inverted_tets + vr.flat_tets;
        vst->surface_crossings = vr.surface_pairs;
        if (!repair)
            break;
        if (sm_progress_canceled(p)) {
            st = SM_ECANCELED;
            goto done;
        }
        sm_progress_update(p, "validate", fmin(1.0, (double)(round + 1) / (SM__MV_SHRINK + SM__MV_GROW)));
        qfail = 0;
        if (valid && have_good && o->grow_min_deg > 0 && q_rounds < SM__MV_QTAIL) {
            /* growth must not make slivers: a tried vertex with a moved point in a tet
             * whose smallest dihedral angle is below grow_min_deg fails like an invalid
             * one (it reverts below and the shell is checked again) */
            st = sm__grow_slivers(m, o, tm, label_point, tried, qbest, o->grow_min_deg, qnow,
                                  vbad, &qfail);
            if (st != SM_OK)
                goto done;
            if (qfail) {
                q_rounds++;
                valid = 0;
            }
        }
        if (valid) {
            /* the current lengths are valid: keep the shell, then try to grow back */
            memcpy(good, e->len, nv * sizeof(double));
            have_good = 1;
            sm_tetmesh_destroy(best);
            best = tm;
            tm = NULL;
            memcpy(best_lp, label_point, nl * sizeof(uint32_t));
            memcpy(best_ord, bord, m->nt);
            sm__weld_stats(sst, &tmp);
            st = sm__weld_groups(best_lp, nl, nv, best->np, &wgoff, &wglab, &wgcap);
            if (st == SM_OK && o->grow_min_deg > 0)
                st = sm__vertex_quality(m, o, best, best_lp, NULL, qbest);
            if (st != SM_OK)
                goto done;
            if (grow_steps >= SM__MV_GROW)
                break;
            grow_steps++;
            sub_rounds = q_rounds = 0;
            prev_fails = SIZE_MAX;
            if (!sm__grow_step(nv, e->len, fail, len0, o->grow_tol, tried))
                break;
            continue;
        }
        /* offending vertices: any inner label of theirs maps to a flagged point (or, after
         * a valid growth step, the tried vertices that made slivers: vbad is set) */
        if (!qfail) {
            memset(vbad, 0, nv);
            for (size_t l = 1; l <= (size_t)o->layers; l++)
                for (size_t v = 0; v < nv; v++) {
                    uint32_t pt = label_point[l * nv + v];
                    if (pt != UINT32_MAX && bad[S.lab_of[pt]] && e->len[v] > 0)
                        vbad[v] = 1;
                }
        }
        if (have_good) {
            /* a growth step failed. Every failing element has moved (the last shell was
             * valid), and all its points are flagged: flagged tried vertices revert to their
             * last valid length and remember the failing one, the other tried vertices stay
             * grown and the shell is checked again (only the reverted region changes). If no
             * tried vertex is flagged, every tried vertex reverts (the last valid shell). */
            int any_tried_bad = qfail; /* the sliver vertices are tried ones */
            /* a flagged point that was welded in the last valid shell: the vertices it was
             * welded with are behind the failure too (a tried vertex that moved out of a
             * weld leaves its partner's point where it is: across a thin wall that partner
             * is far away on the surface, out of reach of the rings below) */
            for (size_t l = nv; l < nl && !qfail; l++) {
                uint32_t pt = label_point[l], q;
                if (pt == UINT32_MAX || !bad[S.lab_of[pt]] || (q = best_lp[l]) == UINT32_MAX ||
                    q < nv)
                    continue;
                for (size_t j = wgoff[q]; j < wgoff[q + 1]; j++)
                    if (tried[wglab[j] % nv])
                        vbad[wglab[j] % nv] = 1;
            }
            for (int ring = 0; ring <= SM__MV_RINGS && !any_tried_bad; ring++) {
                /* a failing element can also be one that a weld change gave other points
                 * (a tried point moved away from or onto it): look one ring further */
                if (ring > 0)
                    sm__dilate(nv, voff, vadj, vbad, scratch);
                for (size_t v = 0; v < nv; v++)
                    if (vbad[v] && tried[v])
                        any_tried_bad = 1;
            }
            if (!any_tried_bad && o->weld_tol > 0) {
                /* welds are spatial (a chain of them can pass a change on): tried vertices
                 * with an inner point within 4 weld distances of a flagged point may have
                 * taken or left its weld */
                const double R = 4.0 * o->weld_tol, R2 = R * R;
                uint32_t near[SM__MV_NEAR_MAX];
                size_t nflag = 0;
                for (size_t q = nv; q < tm->np && nflag <= SM__MV_NEAR_MAX; q++)
                    if (S.lab_of[q] != UINT32_MAX && bad[S.lab_of[q]]) {
                        if (nflag < SM__MV_NEAR_MAX)
                            near[nflag] = (uint32_t)q;
                        nflag++;
                    }
                if (nflag <= SM__MV_NEAR_MAX)
                    for (size_t l = nv; l < nl; l++) {
                        uint32_t pt = label_point[l];
                        const double *x;
                        if (!tried[l % nv] || pt == UINT32_MAX || pt < nv)
                            continue;
                        x = tm->p + 3 * (size_t)pt;
                        for (size_t i = 0; i < nflag; i++) {
                            const double *y = tm->p + 3 * (size_t)near[i];
                            if ((x[0] - y[0]) * (x[0] - y[0]) + (x[1] - y[1]) * (x[1] - y[1]) +
                                    (x[2] - y[2]) * (x[2] - y[2]) <= R2) {
                                vbad[l % nv] = 1;
                                any_tried_bad = 1;
                                break;
                            }
                        }
                    }
            }
            any_untried = !any_tried_bad;
            if (!qfail) {
                /* a stalled tail widens the reverts at once */
                size_t fails = vr.crossing_pairs + vr.inverted_tets + vr.flat_tets +
                               vr.wrapped_components + vr.folded_edges + vr.folded_points;
                if (any_tried_bad && prev_fails != SIZE_MAX &&
                    (double)fails > SM__MV_STALL * (double)prev_fails && sub_rounds < SM__MV_TAIL)
                    sub_rounds = SM__MV_TAIL;
                prev_fails = fails;
            }
            if (any_tried_bad && ++sub_rounds > SM__MV_TAIL)
                /* a long tail (each revert exposing one more failure next to it): the
                 * flagged vertices' tried neighbours revert too */
                sm__dilate(nv, voff, vadj, vbad, scratch);
            for (size_t v = 0; v < nv; v++) {
                if (!tried[v])
                    continue;
                if (vbad[v] || any_untried) {
                    fail[v] = e->len[v];
                    e->len[v] = good[v];
                    tried[v] = 0;
                }
            }
            if (any_untried) {
                /* the lengths are those of the last valid shell (best): no need to check it
                 * again, grow from there */
                if (grow_steps >= SM__MV_GROW)
                    break;
                grow_steps++;
                sub_rounds = q_rounds = 0;
                prev_fails = SIZE_MAX;
                if (!sm__grow_step(nv, e->len, fail, len0, o->grow_tol, tried))
                    break;
            }
            continue;
        }
        {
            size_t nbad = 0;
            shrink_rounds++;
            for (size_t v = 0; v < nv; v++) {
                if (!vbad[v])
                    continue;
                nbad++;
                if (!ever[v]) {
                    ever[v] = 1;
                    vst->shortened_vertices++;
                }
                fail[v] = fmin(fail[v], e->len[v]);
                if (shrink_rounds > SM__MV_SHRINK)
                    e->len[v] = fmin(e->len[v] * 0.5, thin[v]); /* thin fallback */
                else
                    e->len[v] *= SM__MV_FACTOR;
            }
            if (nbad == 0)
                break; /* nothing movable is involved: the input surface crosses itself */
            if (shrink_rounds > SM__MV_SHRINK + SM__MV_HALVINGS)
                break; /* even the thinnest shell fails: no valid shell from these directions */
        }
    }
    if (best) {
        sm_tetmesh_destroy(tm);
        tm = best;
        best = NULL;
        memcpy(e->len, good, nv * sizeof(double));
        vst->final_crossings = 0;
        vst->final_inverted = 0;
        vst->valid = 1;
    }
    if (repair && vst->valid && m->nt) {
        st = sm__flatten_thin(m, e, o, len0, voff, vadj, &tm, label_point, best_lp, bord,
                              best_ord, &S, val, bad, scratch, &vst->flattened);
        if (st != SM_OK)
            goto done;
    }
    vst->shrink_rounds = shrink_rounds;
    vst->grow_steps = grow_steps;
    t1 = sm__mv_now();
    vst->sec_repair = t1 - t0;
    t0 = t1;
    if (repair && vst->valid && m->nt && o->relocate) {
        /* quality: inner points moved where their tets are poor (sm__relocate) */
        size_t moved = 0;
        sm_shell_opts ob = *o;
        ob.order = best_ord;
        st = sm__slots_build(m, e, &ob, tm, best_lp, &S);
        if (st == SM_OK)
            st = sm__relocate(m, e, o, tm, best_lp, voff, vadj, &S, val, bad, &moved);
        if (st != SM_OK)
            goto done;
        vst->relocated = moved;
    }
    t1 = sm__mv_now();
    vst->sec_relocate = t1 - t0;
    t0 = t1;
    if (repair && vst->valid && m->nt) {
        /* quality: free side diagonals (sm_shell_improve_order), then the exact checks once
         * more (incremental: only the re-split prisms changed); kept only if still valid */
        size_t flips = 0;
        ord = sm_malloc_array(m->nt, 1);
        if (!ord) {
            st = SM_ENOMEM;
            goto done;
        }
        memcpy(ord, best_ord, m->nt);
        st = sm_shell_improve_order(m, o, tm, best_lp, ord, &flips);
        if (st != SM_OK)
            goto done;
        if (flips) {
            int ok;
            st = sm__resplit_checked(m, e, o, ord, &tm, best_lp, label_point, &S, val, bad, &ok);
            if (st != SM_OK)
                goto done;
            vst->rounds++;
            if (ok)
                vst->diagonal_flips = flips;
            else
                vst->diagonal_flips_rejected = flips;
        }
    }
    t1 = sm__mv_now();
    vst->sec_diagonals = t1 - t0;
    t0 = t1;
    if (repair && vst->valid && m->nt && o->collapse) {
        /* quality: close inner points welded where they make slivers (sm__collapse), on the
         * shell with its chosen diagonals (flips first: a collapsed prism has none to flip;
         * measured the other way round, the cylinder's aof shell kept 3.6 % below 1 degree
         * against 0.1 %) */
        size_t nc = 0, nu = 0;
        sm_shell_opts o2 = *o;
        if (!ord)
            ord = sm_malloc_array(m->nt, 1);
        if (!ord) {
            st = SM_ENOMEM;
            goto done;
        }
        if (!vst->diagonal_flips)
            memcpy(ord, best_ord, m->nt);
        o2.order = ord;
        /* rounds of collapse then side diagonals again (the prisms around a collapse have new
         * neighbours): bunny force below 1 degree 1.13 % after one collapse, 0.96 % with the
         * diagonals after it, 0.39 % after 3 rounds, 0.36 % after 6. Each round costs a
         * sweep of the diagonals and validations: 6 rounds of 3 passes of up to 8 checks took
         * the bunny subdivided to 58,784 triangles from 4.9 to 11.7 s of shell stage, 3 of 2
         * of 3 to 9.7 s for the same quality (0.43 % below 1 degree against 7.9 without) */
        for (int round = 0; round < SM__COLLAPSE_ROUNDS; round++) {
            st = sm__slots_build(m, e, &o2, tm, best_lp, &S);
            if (st == SM_OK)
                st = sm__collapse(m, e, &o2, &tm, best_lp, &S, val, bad, &nc, &nu);
            if (st != SM_OK)
                goto done;
            vst->collapsed += nc;
            vst->collapses_undone += nu;
            if (nc) {
                size_t flips = 0;
                uint8_t *ord2 = sm_malloc_array(m->nt, 1);
                if (!ord2) {
                    st = SM_ENOMEM;
                    goto done;
                }
                memcpy(ord2, ord, m->nt);
                st = sm_shell_improve_order(m, &o2, tm, best_lp, ord2, &flips);
                if (st == SM_OK && flips) {
                    int ok;
                    st = sm__resplit_checked(m, e, o, ord2, &tm, best_lp, label_point, &S, val,
                                             bad, &ok);
                    if (st == SM_OK && ok) {
                        memcpy(ord, ord2, m->nt);
                        vst->diagonal_flips += flips;
                    }
                }
                sm_free(ord2);
                if (st != SM_OK)
                    goto done;
            }
            if (!nc)
                break;
        }
    }
    t1 = sm__mv_now();
    vst->sec_collapse = t1 - t0;
    t0 = t1;
    if (repair && vst->valid && m->nt && o->smooth) {
        /* quality: inner points moved inside their stars (sm__smooth) */
        size_t sm = 0;
        sm_shell_opts o3 = *o;
        if (ord)
            o3.order = ord;
        st = sm__slots_build(m, e, &o3, tm, best_lp, &S);
        if (st == SM_OK)
            st = sm__smooth(m, e, o, tm, best_lp, &S, val, bad, &sm);
        if (st != SM_OK)
            goto done;
        vst->smoothed = sm;
    }
    vst->sec_smooth = sm__mv_now() - t0;
    vst->final_volume = sm__tet_volume(tm);
    {
        size_t shorter = 0;
        for (size_t v = 0; v < nv; v++)
            shorter += e->len[v] < len0[v];
        vst->shortened_vertices = shorter;
    }
    if (vst->shortened_vertices)
        sm_report_warn(r, "overlap_repair", vst->shortened_vertices, -1,
                       "%zu extrusions were shortened to remove %zu crossing face pairs and "
                       "%zu inverted or flat tets (%d rounds; tet volume %.6g -> %.6g)",
                       vst->shortened_vertices, vst->initial_crossings, vst->initial_inverted,
                       vst->rounds, vst->raw_volume, vst->final_volume);
    if (vst->final_crossings || vst->final_inverted)
        sm_report_warn(r, "invalid_left", vst->final_crossings + vst->final_inverted, -1,
                       "%zu crossing boundary-face pairs and %zu inverted or flat tets remain%s",
                       vst->final_crossings, vst->final_inverted,
                       repair ? " after repair" : " (repair is off)");
    if (vst->surface_crossings)
        sm_report_warn(r, "surface_self_intersections", vst->surface_crossings, -1,
                       "the input surface crosses itself at %zu face pairs",
                       vst->surface_crossings);
    *out = tm;
    tm = NULL;
done:
    sm_free(qbest);
    sm_free(qnow);
    sm_free(wgoff);
    sm_free(wglab);
    sm_validator_destroy(val);
    sm_free(S.p);
    sm_free(S.tet);
    sm_free(S.lab_of);
    sm_free(S.comp_of);
    sm_tetmesh_destroy(tm);
    sm_tetmesh_destroy(best);
    sm_free(label_point);
    sm_free(best_lp);
    sm_free(ord);
    sm_free(bord);
    sm_free(best_ord);
    sm_free(bad);
    sm_free(vbad);
    sm_free(ever);
    sm_free(scratch);
    sm_free(voff);
    sm_free(vadj);
    sm_free(tried);
    sm_free(len0);
    sm_free(good);
    sm_free(fail);
    sm_free(thin);
    sm_free(pinned);
    return st;
}
