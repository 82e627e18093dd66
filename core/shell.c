/* shellmesh: prism layers, the conforming smallest-label prism split, inversion repair by
 * shortening, and welding of coincident inner points by spatial hashing (report 2.2). */
#include "shell.h"
#include "alloc.h"
#include <math.h>
#include <string.h>

#define SM__FIX_ROUNDS 48
#define SM__FIX_FACTOR 0.6

void sm_shell_layer_fractions(int layers, sm_spacing spacing, double ratio, double *s)
{
    double total = 0.0, w = 1.0, acc = 0.0;
    s[0] = 0.0;
    if (spacing == SM_SPACING_UNIFORM || ratio == 1.0) {
        for (int l = 1; l <= layers; l++)
            s[l] = (double)l / layers;
        return;
    }
    for (int l = 0; l < layers; l++, w *= ratio)
        total += w;
    w = 1.0;
    for (int l = 1; l <= layers; l++, w *= ratio) {
        acc += w;
        s[l] = acc / total;
    }
    s[layers] = 1.0;
}

/* Reference prism: bottom z = 0 counter-clockwise seen from +z (the outside), top z = -1. */
static const double sm__ref[6][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0},
                                     {0, 0, -1}, {1, 0, -1}, {0, 1, -1}};

void sm_prism_split(const uint32_t lab[6], uint32_t tets[3][4])
{
    /* Slot permutations that keep the prism's structure (k+3 below k): 3 rotations, and the
     * bottom/top swap; find the one that puts the smallest label in slot 0. */
    int s[6], best = 0;
    uint32_t t[3][4];
    for (int k = 1; k < 6; k++)
        if (lab[k] < lab[best])
            best = k;
    {
        int r = best % 3, top = best >= 3;
        for (int k = 0; k < 3; k++) {
            int b = (r + k) % 3;
            s[k] = top ? b + 3 : b;
            s[k + 3] = top ? b : b + 3;
        }
    }
    /* s[0] holds the smallest label: diagonals s0-s4 and s0-s5; the quad s1 s2 s5 s4 is cut
     * through its own smallest label. */
    {
        uint32_t l1 = lab[s[1]], l2 = lab[s[2]], l4 = lab[s[4]], l5 = lab[s[5]];
        uint32_t mn = l1;
        if (l2 < mn) mn = l2;
        if (l4 < mn) mn = l4;
        if (l5 < mn) mn = l5;
        if (mn == l1 || mn == l5) { /* diagonal s1-s5 */
            uint32_t a[3][4] = {{(uint32_t)s[0], (uint32_t)s[1], (uint32_t)s[2], (uint32_t)s[5]},
                                {(uint32_t)s[0], (uint32_t)s[1], (uint32_t)s[5], (uint32_t)s[4]},
                                {(uint32_t)s[0], (uint32_t)s[4], (uint32_t)s[5], (uint32_t)s[3]}};
            memcpy(t, a, sizeof t);
        } else { /* diagonal s2-s4 */
            uint32_t a[3][4] = {{(uint32_t)s[0], (uint32_t)s[1], (uint32_t)s[2], (uint32_t)s[4]},
                                {(uint32_t)s[0], (uint32_t)s[4], (uint32_t)s[2], (uint32_t)s[5]},
                                {(uint32_t)s[0], (uint32_t)s[4], (uint32_t)s[5], (uint32_t)s[3]}};
            memcpy(t, a, sizeof t);
        }
    }
    for (int i = 0; i < 3; i++) {
        if (sm_det3(sm__ref[t[i][0]], sm__ref[t[i][1]], sm__ref[t[i][2]], sm__ref[t[i][3]]) < 0) {
            uint32_t x = t[i][2];
            t[i][2] = t[i][3];
            t[i][3] = x;
        }
        for (int k = 0; k < 4; k++)
            tets[i][k] = lab[t[i][k]];
    }
}

uint8_t sm_shell_default_order(const sm_extrusion *e, const uint32_t tri[3])
{
    uint64_t key[3];
    uint8_t ord = 0;
    for (int k = 0; k < 3; k++)
        key[k] = ((uint64_t)(e->len[tri[k]] > 0.0) << 32) | tri[k];
    for (int k = 0; k < 3; k++) {
        int r = (key[(k + 1) % 3] < key[k]) + (key[(k + 2) % 3] < key[k]);
        ord |= (uint8_t)(r << (2 * k));
    }
    return ord;
}

void sm_shell_prism_tets(const sm_mesh *m, const sm_extrusion *e, const uint8_t *ord,
                         size_t t, size_t l, uint32_t tets[3][4])
{
    sm_shell_prism_tets_order(m, ord ? ord[t] : sm_shell_default_order(e, m->t + 3 * t), t, l,
                              tets);
}

void sm_shell_prism_tets_order(const sm_mesh *m, uint8_t o, size_t t, size_t l,
                               uint32_t tets[3][4])
{
    const uint32_t *tri = m->t + 3 * t;
    const size_t nv = m->nv;
    uint32_t lab[6], back[6], tt[3][4];
    for (int k = 0; k < 3; k++) {
        uint32_t r = (o >> (2 * k)) & 3u;
        lab[k] = r;
        lab[k + 3] = 3 + r;
        back[r] = (uint32_t)(l * nv + tri[k]);
        back[3 + r] = (uint32_t)((l + 1) * nv + tri[k]);
    }
    {
        /* sm_prism_split of these labels, by table: in rank space its tets depend only on
         * the order's parity (an odd order mirrors the prism) */
        static const uint8_t split[2][3][4] = {{{0, 1, 5, 2}, {0, 1, 4, 5}, {0, 4, 3, 5}},
                                               {{0, 2, 5, 1}, {0, 5, 4, 1}, {0, 5, 3, 4}}};
        uint32_t r0 = lab[0], r1 = lab[1], r2 = lab[2];
        if (r0 < 3 && r1 < 3 && r2 < 3 && r0 != r1 && r1 != r2 && r0 != r2) {
            int odd = (r0 > r1) + (r0 > r2) + (r1 > r2);
            for (int i = 0; i < 3; i++)
                for (int k = 0; k < 4; k++)
                    tets[i][k] = back[split[odd & 1][i][k]];
            return;
        }
    }
    sm_prism_split(lab, tt);
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 4; k++)
            tets[i][k] = back[tt[i][k]];
}

double sm_shell_frac(const sm_shell_opts *o, const double *s, size_t l, size_t v)
{
    if (o->vlayers) {
        size_t lv = o->vlayers[v];
        return l >= lv ? 1.0 : (double)l / (double)lv;
    }
    return s[l];
}

static void sm__point(const sm_mesh *m, const sm_extrusion *e, const sm_shell_opts *o,
                      const double *s, size_t l, size_t v, double out[3])
{
    double f = sm_shell_frac(o, s, l, v) * e->len[v];
    for (int k = 0; k < 3; k++)
        out[k] = m->v[3 * v + (size_t)k] + f * e->dir[3 * v + (size_t)k];
}

/* Point identity of layer point (l, v): layer 0 and zero-length extrusions are the surface
 * vertex itself; past its own layer count a vertex's points are its innermost one. */
static size_t sm__ident(const sm_extrusion *e, const sm_shell_opts *o, size_t nv, size_t l,
                        size_t v)
{
    if (l == 0 || e->len[v] <= 0.0)
        return v;
    if (o->vlayers && l > o->vlayers[v])
        l = o->vlayers[v];
    return l * nv + v;
}

sm_status sm_shell_fix_inverted(const sm_mesh *m, const sm_shell_opts *o, sm_extrusion *e,
                                sm_shell_stats *st)
{
    const size_t nv = m->nv, L = (size_t)o->layers;
    double s[65];
    unsigned char *mark = sm_calloc_array(nv, 1), *ever = sm_calloc_array(nv, 1);
    size_t shortened = 0, collapsed = 0;
    if (!mark || !ever) {
        sm_free(mark);
        sm_free(ever);
        return SM_ENOMEM;
    }
    sm_shell_layer_fractions(o->layers, o->spacing, o->ratio, s);
    for (int round = 0; round < SM__FIX_ROUNDS; round++) {
        size_t bad = 0;
        memset(mark, 0, nv);
#pragma omp parallel for schedule(static) reduction(+ : bad)
        for (size_t t = 0; t < m->nt; t++) {
            for (size_t l = 0; l < L; l++) {
                uint32_t tets[3][4];
                sm_shell_prism_tets(m, e, NULL, t, l, tets);
                for (int i = 0; i < 3; i++) {
                    double p[4][3];
                    size_t id[4];
                    int rep = 0;
                    for (int k = 0; k < 4; k++) {
                        size_t ll = tets[i][k] / nv, v = tets[i][k] % nv;
                        id[k] = sm__ident(e, o, nv, ll, v);
                        sm__point(m, e, o, s, ll, v, p[k]);
                    }
                    for (int a = 0; a < 4; a++)
                        for (int b = a + 1; b < 4; b++)
                            rep |= id[a] == id[b];
                    if (rep || !sm_tet_flat_or_inverted(p[0], p[1], p[2], p[3]))
                        continue;
                    bad++;
                    for (int k = 0; k < 4; k++)
                        if (tets[i][k] >= nv) {
#pragma omp atomic write
                            mark[tets[i][k] % nv] = 1;
                        }
                }
            }
        }
        if (!bad)
            break;
        for (size_t v = 0; v < nv; v++) {
            if (!mark[v] || e->len[v] <= 0.0)
                continue;
            if (!ever[v]) {
                ever[v] = 1;
                shortened++;
            }
            e->len[v] = round == SM__FIX_ROUNDS - 1 ? 0.0 : e->len[v] * SM__FIX_FACTOR;
            if (e->len[v] == 0.0)
                collapsed++;
        }
    }
    if (st) {
        st->shortened_vertices += shortened;
        st->collapsed_vertices += collapsed;
    }
    sm_free(mark);
    sm_free(ever);
    return SM_OK;
}

/* --- welding: spatial hash of inner points on cells of size tol --- */

typedef struct sm__hash {
    size_t cap;         /* power of two */
    uint64_t *key;      /* cell key + 1 (0 = empty) */
    size_t *head;       /* first point in the cell's chain */
} sm__hash;

static uint64_t sm__cell_key(long long x, long long y, long long z)
{
    return ((uint64_t)(x & 0x1fffff) << 42) | ((uint64_t)(y & 0x1fffff) << 21) |
           (uint64_t)(z & 0x1fffff);
}

static size_t sm__hash_slot(const sm__hash *h, uint64_t key)
{
    uint64_t x = key * 0x9e3779b97f4a7c15ULL;
    size_t i = (size_t)(x >> 17) & (h->cap - 1);
    while (h->key[i] && h->key[i] != key + 1)
        i = (i + 1) & (h->cap - 1);
    return i;
}

sm_status sm_shell_resplit(const sm_mesh *m, const sm_shell_opts *o, const sm_tetmesh *tm,
                           uint32_t *label_point, sm_tetmesh **out)
{
    const size_t nv = m->nv, L = (size_t)o->layers, nl = (L + 1) * nv;
    size_t ntet = 0, npts = nv;
    uint32_t *newid = NULL;
    sm_tetmesh *r = NULL;
    sm_status st;
    *out = NULL;
    if (!o->order)
        return SM_EINVAL;
    st = sm_tetmesh_create(tm->np, 3 * L * m->nt, &r);
    if (st != SM_OK)
        return st;
    newid = sm_malloc_array(tm->np ? tm->np : 1, sizeof(uint32_t));
    if (!newid) {
        sm_tetmesh_destroy(r);
        return SM_ENOMEM;
    }
    for (size_t i = 0; i < tm->np; i++)
        newid[i] = i < nv ? (uint32_t)i : UINT32_MAX;
    for (size_t t = 0; t < m->nt; t++)
        for (size_t l = 0; l < L; l++) {
            uint32_t tt[3][4];
            sm_shell_prism_tets(m, NULL, o->order, t, l, tt);
            for (int i = 0; i < 3; i++) {
                uint32_t p[4];
                int rep = 0;
                for (int k = 0; k < 4; k++)
                    p[k] = label_point[tt[i][k]];
                for (int a = 0; a < 4; a++)
                    for (int b = a + 1; b < 4; b++)
                        rep |= p[a] == p[b] || p[a] == UINT32_MAX;
                if (rep || p[3] == UINT32_MAX)
                    continue;
                for (int k = 0; k < 4; k++) {
                    if (newid[p[k]] == UINT32_MAX)
                        newid[p[k]] = (uint32_t)npts++;
                    r->tet[4 * ntet + (size_t)k] = newid[p[k]];
                }
                r->layer[ntet] = (int32_t)l;
                r->tri[ntet] = (int32_t)t;
                ntet++;
            }
        }
    for (size_t i = 0; i < tm->np; i++)
        if (newid[i] != UINT32_MAX)
            memcpy(r->p + 3 * (size_t)newid[i], tm->p + 3 * i, 3 * sizeof(double));
    for (size_t i = 0; i < nl; i++)
        if (label_point[i] != UINT32_MAX)
            label_point[i] = newid[label_point[i]];
    r->np = npts;
    r->ntet = ntet;
    r->nsurf = nv;
    r->nlayers = o->layers;
    sm_free(newid);
    *out = r;
    return SM_OK;
}

sm_status sm_shell_build(const sm_mesh *m, const sm_extrusion *e, const sm_shell_opts *o,
                         sm_tetmesh **out, uint32_t *label_point, uint8_t *order_out,
                         sm_shell_stats *st, sm_report *r)
{
    const size_t nv = m->nv, L = (size_t)o->layers, np = (L + 1) * nv;
    const size_t ntet_max = 3 * L * m->nt;
    sm_status status = SM_OK;
    double s[65];
    double *pos = NULL;
    size_t *rep = NULL, *next = NULL, *newid = NULL;
    uint32_t *tet = NULL;
    int32_t *layer = NULL, *tri = NULL;
    sm__hash h = {0, NULL, NULL};
    uint32_t *slot_lab = NULL;
    uint8_t *slot_out = NULL;
    uint64_t *utime = NULL;
    const uint8_t *order = o->order;
    sm_tetmesh *tm = NULL;
    size_t welded = 0, unwelded = 0, dropped = 0, ntet = 0, npts = 0;

    *out = NULL;
    if (np > UINT32_MAX || ntet_max > UINT32_MAX) {
        sm_report_error(r, "shell too large: %zu points, %zu tets exceed 32-bit indices", np,
                        ntet_max);
        return SM_ELIMIT;
    }
    sm_shell_layer_fractions(o->layers, o->spacing, o->ratio, s);
    pos = sm_malloc_array(np, 3 * sizeof(double));
    rep = sm_malloc_array(np, sizeof(size_t));
    tet = sm_malloc_array(ntet_max, 4 * sizeof(uint32_t));
    layer = sm_malloc_array(ntet_max, sizeof(int32_t));
    tri = sm_malloc_array(ntet_max, sizeof(int32_t));
    if (!pos || !rep || !tet || !layer || !tri) {
        status = SM_ENOMEM;
        goto done;
    }
    for (size_t l = 0; l <= L; l++)
        for (size_t v = 0; v < nv; v++) {
            size_t i = l * nv + v;
            sm__point(m, e, o, s, l, v, pos + 3 * i);
            rep[i] = sm__ident(e, o, nv, l, v);
        }

    /* Weld: an inner point joins the first earlier inner point within tol (report 2.2: the
     * first point inserted represents its neighbourhood). Surface points never move. */
    if (o->weld_tol > 0 && L > 0) {
        const double kappa = o->weld_converge;
        double tol = o->weld_tol, tol2;
        size_t cap = 16;
        for (size_t i = nv; i < np; i++)
            tol = fmax(tol, kappa * sm_shell_frac(o, s, i / nv, i % nv) * e->len[i % nv]);
        tol2 = tol * tol;
        while (cap < 2 * np)
            cap *= 2;
        h.cap = cap;
        h.key = sm_calloc_array(cap, sizeof(uint64_t));
        h.head = sm_malloc_array(cap, sizeof(size_t));
        next = sm_malloc_array(np, sizeof(size_t));
        if (!h.key || !h.head || !next) {
            status = SM_ENOMEM;
            goto done;
        }
        for (size_t i = nv; i < np; i++) {
            const double *x = pos + 3 * i;
            long long c[3];
            size_t found = SIZE_MAX;
            double di = sm_shell_frac(o, s, i / nv, i % nv) * e->len[i % nv];
            if (rep[i] != i)
                continue;
            for (int k = 0; k < 3; k++)
                c[k] = (long long)floor(x[k] / tol);
            for (int dz = -1; dz <= 1 && found == SIZE_MAX; dz++)
                for (int dy = -1; dy <= 1 && found == SIZE_MAX; dy++)
                    for (int dx = -1; dx <= 1 && found == SIZE_MAX; dx++) {
                        uint64_t key = sm__cell_key(c[0] + dx, c[1] + dy, c[2] + dz);
                        size_t slot = sm__hash_slot(&h, key);
                        if (!h.key[slot])
                            continue;
                        for (size_t j = h.head[slot]; j != SIZE_MAX; j = next[j]) {
                            const double *y = pos + 3 * j;
                            double d2 = (x[0] - y[0]) * (x[0] - y[0]) +
                                        (x[1] - y[1]) * (x[1] - y[1]) +
                                        (x[2] - y[2]) * (x[2] - y[2]);
                            /* points near the surface never weld: a thin part of the
                             * shell keeps its own prisms (a weld across it folds them) */
                            double dj = sm_shell_frac(o, s, j / nv, j % nv) * e->len[j % nv];
                            double lim = (o->weld_block && (o->weld_block[i] || o->weld_block[j]))
                                             ? o->weld_tol
                                             : fmax(o->weld_tol, kappa * fmin(di, dj));
                            if (d2 <= tol2 && d2 <= lim * lim && 4.0 * d2 <= fmin(di * di, dj * dj)) {
                                found = j;
                                break;
                            }
                        }
                    }
            if (found != SIZE_MAX) {
                rep[i] = found;
                welded++;
            } else {
                uint64_t key = sm__cell_key(c[0], c[1], c[2]);
                size_t slot = sm__hash_slot(&h, key);
                if (!h.key[slot]) {
                    h.key[slot] = key + 1;
                    h.head[slot] = SIZE_MAX;
                }
                next[i] = h.head[slot];
                h.head[slot] = i;
            }
        }
    }

    /* Orders: the given or default ones; with order_out, prisms that a weld flattens take
     * another order where one keeps them positive (sm_shell_weld_orders) */
    if (order_out) {
        for (size_t t = 0; t < m->nt; t++)
            order_out[t] = o->order ? o->order[t] : sm_shell_default_order(e, m->t + 3 * t);
        if (welded) {
            uint32_t *lp = sm_malloc_array(np, sizeof(uint32_t));
            unsigned char *wv = sm_calloc_array(np ? np : 1, 1);
            size_t changed = 0;
            if (!lp || !wv) {
                sm_free(lp);
                sm_free(wv);
                status = SM_ENOMEM;
                goto done;
            }
            for (size_t i = 0; i < np; i++) {
                lp[i] = (uint32_t)rep[i];
                wv[i] = i >= nv && rep[i] != sm__ident(e, o, nv, i / nv, i % nv);
            }
            status = sm_shell_weld_orders(m, o, pos, lp, wv, order_out, &changed);
            sm_free(lp);
            sm_free(wv);
            if (status != SM_OK)
                goto done;
            if (st)
                st->weld_orders += changed;
        }
        order = order_out;
    }
    /* Tets: split every prism, map to representatives, drop repeated-point tets; a weld that
     * flattens or inverts a tet is undone and the pass repeated (bounded: each undo is
     * permanent). */
    /* Pass 0 lists every tet slot's labels and outcome; a later pass repeats a slot's
     * outcome unless one of its labels was unwelded between the slot's turn in the previous
     * pass and its turn now (the outcome depends on nothing else): the same tets as
     * evaluating every slot again, in the same order. */
    slot_lab = sm_malloc_array(ntet_max ? ntet_max : 1, 4 * sizeof(uint32_t));
    slot_out = sm_malloc_array(ntet_max ? ntet_max : 1, 1);
    utime = sm_malloc_array(np ? np : 1, sizeof(uint64_t));
    if (!slot_lab || !slot_out || !utime) {
        status = SM_ENOMEM;
        goto done;
    }
    for (size_t i = 0; i < np; i++)
        utime[i] = UINT64_MAX; /* never unwelded */
    for (int pass = 0; pass < 8; pass++) {
        size_t undone = 0, slot = 0;
        ntet = 0;
        dropped = 0;
        for (size_t t = 0; t < m->nt; t++) {
            for (size_t l = 0; l < L; l++) {
                uint32_t tt[3][4];
                if (pass == 0)
                    sm_shell_prism_tets(m, e, order, t, l, tt);
                else
                    memcpy(tt, slot_lab + 4 * slot, sizeof tt);
                for (int i = 0; i < 3; i++, slot++) {
                    size_t id[4];
                    int repd = 0;
                    const uint64_t now = (uint64_t)pass * ntet_max + slot;
                    if (pass == 0) {
                        memcpy(slot_lab + 4 * slot, tt[i], sizeof tt[i]);
                    } else if (slot_out[slot] != 2) {
                        const uint64_t before = now - ntet_max;
                        int again = 0;
                        for (int k = 0; k < 4; k++) {
                            uint64_t u = utime[tt[i][k]];
                            again |= u != UINT64_MAX && u >= before && u < now;
                        }
                        if (!again) {
                            if (slot_out[slot] == 1) {
                                dropped++;
                                continue;
                            }
                            for (int k = 0; k < 4; k++)
                                tet[4 * ntet + (size_t)k] = (uint32_t)rep[tt[i][k]];
                            layer[ntet] = (int32_t)l;
                            tri[ntet] = (int32_t)t;
                            ntet++;
                            continue;
                        }
                    }
                    for (int k = 0; k < 4; k++)
                        id[k] = rep[tt[i][k]];
                    for (int a = 0; a < 4; a++)
                        for (int b = a + 1; b < 4; b++)
                            repd |= id[a] == id[b];
                    if (repd) {
                        dropped++;
                        slot_out[slot] = 1;
                        continue;
                    }
                    int wd = 0;
                    for (int k = 0; k < 4 && !wd; k++)
                        wd = rep[tt[i][k]] != sm__ident(e, o, nv, tt[i][k] / nv, tt[i][k] % nv);
                    /* only a welded point can be given back: unwelded tets are kept as they
                     * are (the validator judges them) */
                    if (wd && sm_tet_flat_or_inverted(pos + 3 * id[0], pos + 3 * id[1],
                                                      pos + 3 * id[2], pos + 3 * id[3])) {
                        /* undo welds of this tet's points if that restores it */
                        int any = 0;
                        for (int k = 0; k < 4; k++)
                            if (rep[tt[i][k]] != sm__ident(e, o, nv, tt[i][k] / nv, tt[i][k] % nv)) {
                                rep[tt[i][k]] = sm__ident(e, o, nv, tt[i][k] / nv, tt[i][k] % nv);
                                utime[tt[i][k]] = now;
                                any = 1;
                            }
                        if (any) {
                            undone++;
                            slot_out[slot] = 2;
                            continue;
                        }
                    }
                    slot_out[slot] = 0;
                    for (int k = 0; k < 4; k++)
                        tet[4 * ntet + (size_t)k] = (uint32_t)id[k];
                    layer[ntet] = (int32_t)l;
                    tri[ntet] = (int32_t)t;
                    ntet++;
                }
            }
        }
        unwelded += undone;
        if (!undone)
            break;
        /* points that pointed at an undone point keep their target: representatives are
         * never themselves redirected, since only non-representatives are reset */
    }
    /* chains: a representative may itself have been welded onto an earlier point? No: only
     * points with rep[i] == i are inserted into the hash, so rep is one level deep. */

    /* Compact: surface points first (unchanged), then referenced inner points. */
    newid = sm_malloc_array(np, sizeof(size_t));
    if (!newid) {
        status = SM_ENOMEM;
        goto done;
    }
    for (size_t i = 0; i < np; i++)
        newid[i] = i < nv ? i : SIZE_MAX;
    npts = nv;
    for (size_t j = 0; j < 4 * ntet; j++) {
        size_t i = tet[j];
        if (newid[i] == SIZE_MAX)
            newid[i] = npts++;
        tet[j] = (uint32_t)newid[i];
    }
    status = sm_tetmesh_create(npts, ntet, &tm);
    if (status != SM_OK)
        goto done;
    for (size_t i = 0; i < np; i++)
        if (newid[i] != SIZE_MAX)
            memcpy(tm->p + 3 * newid[i], i < nv ? m->v + 3 * i : pos + 3 * i, 3 * sizeof(double));
    if (label_point)
        for (size_t i = 0; i < np; i++) {
            size_t rp = rep[i];
            label_point[i] = newid[rp] == SIZE_MAX ? UINT32_MAX : (uint32_t)newid[rp];
        }
    memcpy(tm->tet, tet, ntet * 4 * sizeof(uint32_t));
    memcpy(tm->layer, layer, ntet * sizeof(int32_t));
    memcpy(tm->tri, tri, ntet * sizeof(int32_t));
    tm->nsurf = nv;
    tm->nlayers = o->layers;
    if (st) {
        st->welded_points += welded - (unwelded < welded ? unwelded : welded);
        st->unwelded_points += unwelded;
        st->dropped_tets += dropped;
    }
    if (unwelded)
        sm_report_warn(r, "welds_undone", unwelded, -1,
                       "%zu welds were undone because they would have inverted a tet",
                       unwelded);
    *out = tm;
    tm = NULL;
done:
    sm_tetmesh_destroy(tm);
    sm_free(pos);
    sm_free(rep);
    sm_free(next);
    sm_free(newid);
    sm_free(tet);
    sm_free(layer);
    sm_free(tri);
    sm_free(h.key);
    sm_free(h.head);
    sm_free(slot_lab);
    sm_free(slot_out);
    sm_free(utime);
    return status;
}
