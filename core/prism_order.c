/* shellmesh: quality-driven choice of the prisms' side diagonals (sm_shell_improve_order).
 * An order per triangle fixes its prism's split; neighbouring orders agree on the shared
 * edge, so the mesh stays conforming; a flip of one edge's diagonal swaps two corners that
 * are adjacent in both orders, so both stay total orders and can always be split. */
#include "shell.h"
#include "alloc.h"
#include "edges.h"
#include "predicates.h"
#include <math.h>
#include <string.h>

#define SM__ORDER_PASSES 4
#ifndef SM__ORDER_POOR
#define SM__ORDER_POOR 10.0 /* prisms below this many degrees try every order of theirs */
#endif

static int sm__rank(uint8_t o, int k) { return (o >> (2 * k)) & 3; }

/* The prism's tets in every layer under order ord: -1 if a tet is not positive by the exact
 * predicate (or flat), or the input triangle loses its tet; else, with angles, their smallest
 * dihedral angle (degrees), stopping at the first tet at or below bound (returning its angle:
 * the callers reject such an order whatever the rest), and without, 180. With wlab (per
 * label), only the tets with a label flagged there are looked at. */
static double sm__prism_eval(const sm_mesh *m, const sm_shell_opts *o, const double *pts,
                             const uint32_t *label_point, const unsigned char *wlab, size_t t,
                             uint8_t ord, int angles, double bound)
{
    double q = 180.0;
    for (size_t l = 0; l < (size_t)o->layers; l++) {
        uint32_t tt[3][4];
        sm_shell_prism_tets_order(m, ord, t, l, tt);
        for (int i = 0; i < 3; i++) {
            uint32_t p[4];
            int rep = 0, unused = 0;
            if (wlab && !(wlab[tt[i][0]] || wlab[tt[i][1]] || wlab[tt[i][2]] || wlab[tt[i][3]]))
                continue;
            for (int k = 0; k < 4; k++) {
                p[k] = label_point[tt[i][k]];
                unused |= p[k] == UINT32_MAX;
            }
            for (int a = 0; a < 4; a++)
                for (int b = a + 1; b < 4; b++)
                    rep |= p[a] == p[b];
            if (unused)
                return -1;
            if (rep) {
                if (l == 0 && i == 0)
                    return -1; /* the tet on the input triangle is split tet 0 of layer 0 */
                continue;
            }
            {
                const double *x[4];
                for (int k = 0; k < 4; k++)
                    x[k] = pts + 3 * (size_t)p[k];
                if (sm_orient3d(x[0], x[1], x[2], x[3]) <= 0 ||
                    sm_tet_flat_or_inverted(x[0], x[1], x[2], x[3]))
                    return -1;
                if (!angles)
                    continue;
                q = fmin(q, sm_tet_min_dihedral(x[0], x[1], x[2], x[3]));
                if (q <= bound)
                    return q;
            }
        }
    }
    return q;
}

/* Smallest dihedral angle over the prism's tets, -1 if one is not positive (sm__prism_eval). */
static double sm__prism_quality(const sm_mesh *m, const sm_shell_opts *o, const double *pts,
                                const uint32_t *label_point, size_t t, uint8_t ord, double bound)
{
    return sm__prism_eval(m, o, pts, label_point, NULL, t, ord, 1, bound);
}

/* 1 if the prism's tets (those with a label flagged in wlab, if given) are positive. */
static int sm__prism_positive(const sm_mesh *m, const sm_shell_opts *o, const double *pts,
                              const uint32_t *label_point, const unsigned char *wlab, size_t t,
                              uint8_t ord)
{
    return sm__prism_eval(m, o, pts, label_point, wlab, t, ord, 0, 0.0) > 0;
}

/* ord with the ranks of global vertices a and b swapped, if they are adjacent ranks in
 * triangle t; returns 0 otherwise. */
static int sm__swapped(const sm_mesh *m, size_t t, uint8_t ord, uint32_t a, uint32_t b,
                       uint8_t *out)
{
    const uint32_t *tv = m->t + 3 * t;
    int ka = -1, kb = -1, ra, rb;
    for (int k = 0; k < 3; k++) {
        if (tv[k] == a) ka = k;
        if (tv[k] == b) kb = k;
    }
    if (ka < 0 || kb < 0)
        return 0;
    ra = sm__rank(ord, ka);
    rb = sm__rank(ord, kb);
    if (ra - rb != 1 && rb - ra != 1)
        return 0;
    ord = (uint8_t)(ord & ~(3u << (2 * ka)) & ~(3u << (2 * kb)));
    *out = (uint8_t)(ord | (unsigned)rb << (2 * ka) | (unsigned)ra << (2 * kb));
    return 1;
}

#ifndef SM__WELD_ORDER_MIN
#define SM__WELD_ORDER_MIN 0.0 /* a weld's new order must reach this smallest angle */
#endif

#define SM__NO_NEIGHBOUR SIZE_MAX         /* a boundary edge: its diagonal is free */
#define SM__NONMANIFOLD (SIZE_MAX - 1)     /* an edge of 3 or more triangles: it stays */

/* The triangle across edge k (from corner k to k + 1) of triangle t, or one of the two
 * markers above. */
static size_t sm__across(const sm__edges *E, size_t t, int k)
{
    uint32_t h = E->he_edge[3 * t + (size_t)k], h1, h2;
    if (sm__edges_uses(E, h) != 2)
        return sm__edges_uses(E, h) > 2 ? SM__NONMANIFOLD : SM__NO_NEIGHBOUR;
    h1 = E->he[E->off[h]];
    h2 = E->he[E->off[h] + 1];
    return (h1 / 3 == t ? h2 : h1) / 3;
}

/* The 6 orders of a triangle's corners, as rank triples. */
static const uint8_t sm__perms[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2},
                                        {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};

/* Prism t (neighbours nb across its edges, sm__across) going from ord[t] to order no: the
 * neighbours across the edges whose diagonal changes take the matching swap (nn[k], changed
 * bit k). Returns 0 where one cannot (a non-manifold edge, or the two corners not adjacent
 * in the neighbour's order). */
static int sm__order_neighbours(const sm_mesh *m, const uint8_t *ord, size_t t,
                                const size_t nb[3], uint8_t no, uint8_t nn[3], int *changed)
{
    const uint32_t *tv = m->t + 3 * t;
    *changed = 0;
    for (int k = 0; k < 3; k++) {
        int a = k, b = (k + 1) % 3;
        int was = sm__rank(ord[t], a) < sm__rank(ord[t], b);
        int now = sm__rank(no, a) < sm__rank(no, b);
        nn[k] = 0;
        if (was == now || nb[k] == SM__NO_NEIGHBOUR)
            continue;
        if (nb[k] == SM__NONMANIFOLD || !sm__swapped(m, nb[k], ord[nb[k]], tv[a], tv[b], &nn[k]))
            return 0;
        *changed |= 1 << k;
    }
    return 1;
}

/* A neighbour across two edges, or the prism itself: such a prism is left alone. */
static int sm__neighbour_twice(const size_t nb[3], size_t t)
{
    int twice = nb[0] == t || nb[1] == t || nb[2] == t;
    for (int k = 0; k < 3; k++)
        twice |= nb[k] < SM__NONMANIFOLD && nb[k] == nb[(k + 1) % 3];
    return twice;
}

/* Prism t and its neighbours across its manifold edges try again in the next sweep (dirty);
 * those later in this sweep than the current prism are tried in it anyway (was_dirty). */
static void sm__mark_around(const sm__edges *E, size_t t, unsigned char *dirty,
                            unsigned char *was_dirty)
{
    dirty[t] = 1;
    for (int k = 0; k < 3; k++) {
        size_t u = sm__across(E, t, k);
        if (u < SM__NONMANIFOLD)
            dirty[u] = was_dirty[u] = 1;
    }
}

sm_status sm_shell_improve_order(const sm_mesh *m, const sm_shell_opts *o, const sm_tetmesh *tm,
                                 const uint32_t *label_point, uint8_t *ord, size_t *flips)
{
    sm__edges E;
    double *q = NULL;
    unsigned char *dirty = NULL, *was_dirty = NULL;
    size_t nflip = 0;
    sm_status st;
    *flips = 0;
    st = sm__edges_build(m->t, m->nt, m->nv, &E);
    if (st != SM_OK)
        return st;
    q = sm_malloc_array(m->nt ? m->nt : 1, sizeof(double));
    dirty = sm_malloc_array(m->nt ? m->nt : 1, 1);
    was_dirty = sm_malloc_array(m->nt ? m->nt : 1, 1);
    if (!q || !dirty || !was_dirty) {
        sm_free(q);
        sm_free(dirty);
        sm_free(was_dirty);
        sm__edges_free(&E);
        return SM_ENOMEM;
    }
#pragma omp parallel for schedule(dynamic, 256)
    for (size_t t = 0; t < m->nt; t++)
        q[t] = sm__prism_quality(m, o, tm->p, label_point, t, ord[t], -INFINITY);
    for (int pass = 0; pass < SM__ORDER_PASSES; pass++) {
        size_t before = nflip;
        for (size_t e = 0; e < E.ne; e++) {
            uint32_t h1, h2;
            size_t t1, t2;
            uint32_t a, b;
            uint8_t o1, o2;
            double n1, n2;
            if (sm__edges_uses(&E, e) != 2)
                continue;
            h1 = E.he[E.off[e]];
            h2 = E.he[E.off[e] + 1];
            t1 = h1 / 3;
            t2 = h2 / 3;
            a = m->t[h1];
            b = m->t[3 * t1 + (h1 % 3 + 1) % 3];
            if (t1 == t2 || !sm__swapped(m, t1, ord[t1], a, b, &o1) ||
                !sm__swapped(m, t2, ord[t2], a, b, &o2))
                continue;
            n1 = sm__prism_quality(m, o, tm->p, label_point, t1, o1, fmin(q[t1], q[t2]));
            if (!(n1 > fmin(q[t1], q[t2])))
                continue;
            n2 = sm__prism_quality(m, o, tm->p, label_point, t2, o2, fmin(q[t1], q[t2]) + 1e-9);
            if (!(fmin(n1, n2) > fmin(q[t1], q[t2]) + 1e-9))
                continue;
            ord[t1] = o1;
            ord[t2] = o2;
            q[t1] = n1;
            q[t2] = n2;
            nflip++;
        }
        if (nflip == before)
            break;
    }
    /* A flip changes one diagonal; a prism can need two at once (a top triangle in the
     * plane of one side face, as where a medial sheet meets a flat side: only the order
     * that starts both diagonals at the third corner's bottom splits it without a flat tet,
     * and the one flip on the way there mends nothing). So poor prisms also try each of
     * their 6 orders, their neighbours across every changed edge taking the swap (allowed
     * as above), kept when the smallest angle over the prism and all its neighbours rises
     * (over the changed prisms only, a prism next to a worse one it leaves alone: 28 of 35
     * one-layer targets met instead of 30, 4.3 against 3.0 points below 1 degree). A prism's
     * tries depend on its own order and its neighbours' (orders and angles): after the
     * first sweep only the prisms next to a change try again (bunny x16: the phase 1.4 s
     * against 0.7 s with single flips when every poor prism tried in every sweep). */
    memset(dirty, 1, m->nt);
    for (int pass = 0; pass < SM__ORDER_PASSES; pass++) {
        size_t before = nflip;
        memcpy(was_dirty, dirty, m->nt);
        memset(dirty, 0, m->nt);
        for (size_t t = 0; t < m->nt; t++) {
            size_t nb[3];
            uint8_t bestn[3] = {0, 0, 0}, besto = ord[t];
            double bestq, base;
            int changed_best = 0;
            if (!was_dirty[t] || !(q[t] < SM__ORDER_POOR))
                continue;
            base = q[t];
            for (int k = 0; k < 3; k++) {
                nb[k] = sm__across(&E, t, k);
                if (nb[k] < SM__NONMANIFOLD)
                    base = fmin(base, q[nb[k]]);
            }
            if (sm__neighbour_twice(nb, t))
                continue;
            bestq = base;
            for (int pi = 0; pi < 6; pi++) {
                uint8_t no = (uint8_t)(sm__perms[pi][0] | sm__perms[pi][1] << 2 |
                                       sm__perms[pi][2] << 4);
                uint8_t nn[3];
                int changed;
                double qt, qm;
                if (no == ord[t] || !sm__order_neighbours(m, ord, t, nb, no, nn, &changed))
                    continue;
                qt = sm__prism_quality(m, o, tm->p, label_point, t, no, bestq + 1e-9);
                if (!(qt > bestq + 1e-9))
                    continue;
                qm = qt;
                for (int k = 0; k < 3 && qm > bestq + 1e-9; k++)
                    if (changed & (1 << k))
                        qm = fmin(qm, sm__prism_quality(m, o, tm->p, label_point, nb[k], nn[k],
                                                        bestq + 1e-9));
                    else if (nb[k] < SM__NONMANIFOLD)
                        qm = fmin(qm, q[nb[k]]);
                if (!(qm > bestq + 1e-9))
                    continue;
                bestq = qm;
                besto = no;
                changed_best = changed;
                memcpy(bestn, nn, sizeof bestn);
            }
            if (besto == ord[t])
                continue;
            ord[t] = besto;
            q[t] = sm__prism_quality(m, o, tm->p, label_point, t, besto, -INFINITY);
            sm__mark_around(&E, t, dirty, was_dirty);
            for (int k = 0; k < 3; k++)
                if (changed_best & (1 << k)) {
                    ord[nb[k]] = bestn[k];
                    q[nb[k]] = sm__prism_quality(m, o, tm->p, label_point, nb[k], bestn[k],
                                                 -INFINITY);
                    sm__mark_around(&E, nb[k], dirty, was_dirty);
                    nflip++;
                }
        }
        if (nflip == before)
            break;
    }
    *flips = nflip;
    sm_free(q);
    sm_free(dirty);
    sm_free(was_dirty);
    sm__edges_free(&E);
    return SM_OK;
}

/* A weld that flattens a tet under the prism's order is often kept by another order: where
 * a medial sheet meets two flat sides at an edge of the solid, a side vertex's trace and the
 * edge vertex's end on the same point; welded, the prism of a triangle with two edge
 * vertices has a side quad in the plane of the edge and its neighbours' inner points, and
 * only the orders that cut it away from the collapsed corner split it without a flat tet.
 * Prisms with a welded point whose split is not positive try their 6 orders, neighbours
 * across each changed edge taking the swap (as above); the order kept makes the prism
 * positive, keeps its positive neighbours positive and has the largest smallest angle over
 * them. Positions: label l at pts[label_point[l]]. */
sm_status sm_shell_weld_orders(const sm_mesh *m, const sm_shell_opts *o, const double *pts,
                               const uint32_t *label_point, const unsigned char *welded,
                               uint8_t *ord, size_t *changed_out)
{
    const size_t nv = m->nv, L = (size_t)o->layers;
    sm__edges E;
    int have_edges = 0;
    size_t nchanged = 0;
    sm_status st = SM_OK;
    *changed_out = 0;
    for (size_t t = 0; t < m->nt; t++) {
        const uint32_t *tv = m->t + 3 * t;
        size_t nb[3];
        uint8_t bestn[3] = {0, 0, 0}, besto = ord[t];
        double bestq = SM__WELD_ORDER_MIN;
        int was_pos[3];
        int changed_best = 0;
        int any = 0;
        for (size_t l = 1; l <= L && !any; l++)
            any = welded[l * nv + tv[0]] || welded[l * nv + tv[1]] || welded[l * nv + tv[2]];
        /* only where a tet with a welded point is not positive (the others are the repair's) */
        if (!any || sm__prism_positive(m, o, pts, label_point, welded, t, ord[t]))
            continue;
        if (!have_edges) {
            st = sm__edges_build(m->t, m->nt, m->nv, &E);
            if (st != SM_OK)
                return st;
            have_edges = 1;
        }
        for (int k = 0; k < 3; k++) {
            nb[k] = sm__across(&E, t, k);
            was_pos[k] = -1; /* not known yet: found when a candidate needs it */
        }
        if (sm__neighbour_twice(nb, t))
            continue;
        for (int pi = 0; pi < 6; pi++) {
            uint8_t no = (uint8_t)(sm__perms[pi][0] | sm__perms[pi][1] << 2 |
                                   sm__perms[pi][2] << 4);
            uint8_t nn[3];
            int changed;
            double qm;
            if (no == ord[t] || !sm__order_neighbours(m, ord, t, nb, no, nn, &changed))
                continue;
            qm = sm__prism_quality(m, o, pts, label_point, t, no, bestq);
            /* a neighbour that was not positive may stay so (its own turn comes) */
            for (int k = 0; k < 3 && qm > bestq; k++) {
                if (!(changed & (1 << k)))
                    continue;
                if (was_pos[k] < 0)
                    was_pos[k] = sm__prism_positive(m, o, pts, label_point, NULL, nb[k],
                                                    ord[nb[k]]);
                if (was_pos[k])
                    qm = fmin(qm, sm__prism_quality(m, o, pts, label_point, nb[k], nn[k], bestq));
            }
            if (!(qm > bestq))
                continue;
            bestq = qm;
            besto = no;
            changed_best = changed;
            memcpy(bestn, nn, sizeof bestn);
        }
        if (besto == ord[t])
            continue;
        ord[t] = besto;
        nchanged++;
        for (int k = 0; k < 3; k++)
            if (changed_best & (1 << k)) {
                ord[nb[k]] = bestn[k];
                nchanged++;
            }
    }
    if (have_edges)
        sm__edges_free(&E);
    *changed_out = nchanged;
    return SM_OK;
}
