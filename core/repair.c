/* shellmesh: checking and repairing an input surface (see repair.h). Works on scratch arrays
 * and replaces the mesh's arrays only once every stage succeeded, so on any error the input
 * is unchanged. Every message names vertices and triangles in the input's numbering. */
#include "repair.h"
#include "vec3.h"
#include "alloc.h"
#include "edges.h"
#include <math.h>
#include <stdint.h>
#include <string.h>

#define NONE UINT32_MAX

typedef struct ctx {
    const sm_mesh *m;
    const sm_repair_opts *o;
    sm_report *r;
    sm_repair_stats st;
    double lo[3], hi[3], diag;   /* bounds of the referenced vertices */
    uint32_t *vmap;   /* nv: input vertex -> its weld representative; NONE = unreferenced */
    size_t n;         /* surviving triangles */
    uint32_t *tri;    /* 3 * n: surviving triangles; half-edge h starts at vertex tri[h] */
    uint32_t *tid;    /* n: input index of each surviving triangle */
    size_t nv;        /* surviving vertices */
    uint32_t *vorig;  /* nv: input index of each surviving vertex */
    double *pv;       /* 3 * nv: coordinates of the surviving vertices */
    sm__edges e;
    uint8_t *flip;    /* n: 1 = reverse this triangle */
    uint32_t *order;  /* n: triangles grouped by component, in BFS order */
    uint32_t *cstart; /* ncomp + 1: component c is order[cstart[c] .. cstart[c + 1]) */
    size_t ncomp;
} ctx;

void sm_repair_opts_default(sm_repair_opts *o)
{
    o->weld_tol = 1e-9;
    o->min_area_rel = 1e-14;
    o->allow_open = 0;
    o->allow_components = 1;
    o->allow_nonmanifold = 0;
}

static uint64_t mix64(uint64_t x)
{
    x ^= x >> 33;
    x *= 0xff51afd7ed558ccdULL;
    x ^= x >> 33;
    x *= 0xc4ceb9fe1a85ec53ULL;
    x ^= x >> 33;
    return x;
}

/* Smallest power of two >= 2 n (load factor <= 1/2), at least 16. */
static size_t table_size(size_t n)
{
    size_t cap = 16;
    while (cap < n || cap - n < n)
        cap *= 2;
    return cap;
}

static const double *pos(const ctx *c, uint32_t v) { return c->pv + 3 * (size_t)v; }

static const char *plural(size_t n, const char *one, const char *many)
{
    return n == 1 ? one : many;
}

/* ---- stage 1: empty, non-finite, out-of-range ---------------------------------------- */

static sm_status check_input(ctx *c)
{
    const sm_mesh *m = c->m;
    size_t bad = 0, first = 0, i;
    int axis = 0;
    double val = 0.0;
    uint32_t badidx = 0;

    if (m->nv == 0 || m->nt == 0) {
        sm_report_error(c->r, "the mesh is empty: %zu vertices and %zu triangles", m->nv, m->nt);
        return SM_EEMPTY;
    }
    if (!m->v || !m->t) {
        sm_report_error(c->r, "the mesh has no %s array", m->v ? "triangle" : "vertex");
        return SM_EINVAL;
    }
    if (m->nv >= NONE || m->nt > (UINT32_MAX - 1) / 3) {
        sm_report_error(c->r, "the mesh has %zu vertices and %zu triangles; at most %lu vertices "
                        "and %lu triangles are supported", m->nv, m->nt,
                        (unsigned long)NONE - 1, (unsigned long)((UINT32_MAX - 1) / 3));
        return SM_ELIMIT;
    }
    for (i = 0; i < m->nv; i++)
        for (int k = 0; k < 3; k++)
            if (!isfinite(m->v[3 * i + (size_t)k])) {
                if (bad++ == 0) {
                    first = i;
                    axis = k;
                    val = m->v[3 * i + (size_t)k];
                }
                break;
            }
    if (bad) {
        sm_report_error(c->r, "vertex %zu has a non-finite coordinate (%c = %g); %zu %s affected",
                        first, "xyz"[axis], val, bad, plural(bad, "vertex", "vertices"));
        return SM_ENONFINITE;
    }
    for (i = 0; i < m->nt; i++)
        for (int k = 0; k < 3; k++)
            if (m->t[3 * i + (size_t)k] >= m->nv) {
                if (bad++ == 0) {
                    first = i;
                    badidx = m->t[3 * i + (size_t)k];
                }
                break;
            }
    if (bad) {
        sm_report_error(c->r, "triangle %zu references vertex %zu but the mesh has %zu vertices; "
                        "%zu %s affected", first, (size_t)badidx, m->nv, bad,
                        plural(bad, "triangle", "triangles"));
        return SM_EINDEX;
    }
    return SM_OK;
}

/* ---- stage 2: bounds and welding ------------------------------------------------------ */

static sm_status bounds(ctx *c)
{
    const sm_mesh *m = c->m;
    size_t i;
    int init = 0;
    for (i = 0; i < 3 * m->nt; i++)
        c->vmap[m->t[i]] = 0;
    for (i = 0; i < m->nv; i++) {
        const double *p = m->v + 3 * i;
        if (c->vmap[i] == NONE)
            continue;
        for (int k = 0; k < 3; k++) {
            if (!init || p[k] < c->lo[k])
                c->lo[k] = p[k];
            if (!init || p[k] > c->hi[k])
                c->hi[k] = p[k];
        }
        init = 1;
    }
    {
        double d[3];
        sm_sub3(c->hi, c->lo, d);
        c->diag = sqrt(sm_dot3(d, d));
    }
    if (!isfinite(c->diag * c->diag)) {
        sm_report_error(c->r, "the coordinates are too large: the bounding box diagonal "
                        "squared overflows a double");
        return SM_ELIMIT;
    }
    return SM_OK;
}

typedef struct weld_grid {
    const double *v, *lo;
    double inv;        /* 1 / cell side */
    uint32_t *slots;   /* cap: first representative of a cell, NONE = empty */
    size_t cap, used;
} weld_grid;

/* The one formula for cell coordinates: monotone in x, so the cells between those of
 * x - tol and x + tol include the cell of every point within tol of x. */
static int64_t cell_coord(const weld_grid *g, double x, int k)
{
    return (int64_t)floor((x - g->lo[k]) * g->inv);
}

static uint64_t hash_cell(const int64_t *k)
{
    uint64_t h = mix64((uint64_t)k[0] + 0x9e3779b97f4a7c15ULL);
    h = mix64(h ^ (uint64_t)k[1]);
    return mix64(h ^ (uint64_t)k[2]);
}

/* The slot holding cell `key`, or the empty slot where it would go. A slot's cell is
 * recomputed from its representative's coordinates, which the caller reads anyway. */
static size_t cell_slot(const weld_grid *g, const int64_t *key)
{
    size_t mask = g->cap - 1, h = (size_t)hash_cell(key) & mask;
    while (g->slots[h] != NONE) {
        const double *q = g->v + 3 * (size_t)g->slots[h];
        if (cell_coord(g, q[0], 0) == key[0] && cell_coord(g, q[1], 1) == key[1] &&
            cell_coord(g, q[2], 2) == key[2])
            break;
        h = (h + 1) & mask;
    }
    return h;
}

/* Doubles the table when it is half full; chains move with their first representative. */
static sm_status grid_grow(weld_grid *g)
{
    weld_grid old = *g;
    g->cap *= 2;
    g->slots = sm_malloc_array(g->cap, sizeof *g->slots);
    if (!g->slots) {
        *g = old;
        return SM_ENOMEM;
    }
    memset(g->slots, 0xff, g->cap * sizeof *g->slots);
    for (size_t i = 0; i < old.cap; i++)
        if (old.slots[i] != NONE) {
            const double *q = g->v + 3 * (size_t)old.slots[i];
            int64_t key[3] = {cell_coord(g, q[0], 0), cell_coord(g, q[1], 1),
                              cell_coord(g, q[2], 2)};
            g->slots[cell_slot(g, key)] = old.slots[i];
        }
    sm_free(old.slots);
    return SM_OK;
}

/* Greedy welding in index order: a vertex within tol of an earlier representative joins the
 * nearest one, otherwise it becomes a representative. Representatives are hashed on cubic
 * cells of side 8 tol: the tol-ball around a vertex then touches 1.25 cells per axis on
 * average (always a subset of the 27 cells around its own), and a cell holds few
 * representatives unless vertices are spaced below ~8 tol. The side is at least
 * diag * 2^-40 so cell coordinates stay small integers (tol = 0 welds exact duplicates). */
static sm_status weld(ctx *c)
{
    const sm_mesh *m = c->m;
    sm_status st = SM_ENOMEM;
    size_t i, welded = 0, first = 0, into = 0;
    uint32_t *next = NULL;
    double tol = c->o->weld_tol * c->diag, tol2 = tol * tol, cell;
    weld_grid g;

    cell = 8.0 * tol;
    if (cell < c->diag * 0x1p-40)
        cell = c->diag * 0x1p-40;
    if (!(cell > 0.0) || !isfinite(cell))
        cell = 1.0;   /* all vertices coincide (or tol overflowed): one cell */
    g.v = m->v;
    g.lo = c->lo;
    g.inv = 1.0 / cell;
    g.cap = 1024;
    g.used = 0;
    g.slots = sm_malloc_array(g.cap, sizeof *g.slots);
    next = sm_malloc_array(m->nv, sizeof *next);
    if (!g.slots || !next)
        goto cleanup;
    memset(g.slots, 0xff, g.cap * sizeof *g.slots);

    for (i = 0; i < m->nv; i++) {
        const double *p = m->v + 3 * i;
        int64_t r0[3], r1[3], key[3];
        uint32_t best = NONE;
        double bestd = INFINITY;
        size_t s;
        if (c->vmap[i] == NONE)
            continue;
        for (int k = 0; k < 3; k++) {
            r0[k] = cell_coord(&g, p[k] - tol, k);
            r1[k] = cell_coord(&g, p[k] + tol, k);
        }
        for (key[0] = r0[0]; key[0] <= r1[0]; key[0]++)
            for (key[1] = r0[1]; key[1] <= r1[1]; key[1]++)
                for (key[2] = r0[2]; key[2] <= r1[2]; key[2]++) {
                    s = cell_slot(&g, key);
                    for (uint32_t j = g.slots[s]; j != NONE; j = next[j]) {
                        double d[3], d2;
                        sm_sub3(p, m->v + 3 * (size_t)j, d);
                        d2 = sm_dot3(d, d);
                        if (d2 <= tol2 && (d2 < bestd || (d2 == bestd && j < best))) {
                            best = j;
                            bestd = d2;
                        }
                    }
                }
        if (best != NONE) {
            c->vmap[i] = best;
            if (welded++ == 0) {
                first = i;
                into = best;
            }
            continue;
        }
        c->vmap[i] = (uint32_t)i;
        for (int k = 0; k < 3; k++)
            key[k] = cell_coord(&g, p[k], k);
        s = cell_slot(&g, key);
        if (g.slots[s] == NONE) {
            if (2 * (g.used + 1) > g.cap) {
                if (grid_grow(&g) != SM_OK)
                    goto cleanup;
                s = cell_slot(&g, key);
            }
            g.used++;
        }
        next[i] = g.slots[s];
        g.slots[s] = (uint32_t)i;
    }
    c->st.welded_vertices = welded;
    if (welded)
        sm_report_warn(c->r, "welded_vertices", welded, (long long)first,
                       "welded %zu %s onto another vertex within %g (%g of the bounding box "
                       "diagonal); first: vertex %zu onto vertex %zu", welded,
                       plural(welded, "vertex", "vertices"), tol, c->o->weld_tol, first, into);
    st = SM_OK;

cleanup:
    sm_free(g.slots);
    sm_free(next);
    return st;
}

/* ---- stage 3: degenerate and duplicate triangles -------------------------------------- */

static void sort3(const uint32_t *t, uint32_t *s)
{
    uint32_t a = t[0], b = t[1], x = t[2], tmp;
    if (a > b) { tmp = a; a = b; b = tmp; }
    if (b > x) { tmp = b; b = x; x = tmp; }
    if (a > b) { tmp = a; a = b; b = tmp; }
    s[0] = a;
    s[1] = b;
    s[2] = x;
}

/* 1 when (a, b, c) with distinct entries is an even permutation of its sorted order. */
static int even_perm(const uint32_t *t)
{
    return (t[0] < t[1]) + (t[1] < t[2]) + (t[2] < t[0]) == 2;
}

/* twice the area vector of triangle t of m */
static void tri_normal(const sm_mesh *m, const uint32_t *t, double nrm[3])
{
    double e1[3], e2[3];
    const double *a = m->v + 3 * (size_t)t[0];
    sm_sub3(m->v + 3 * (size_t)t[1], a, e1);
    sm_sub3(m->v + 3 * (size_t)t[2], a, e2);
    sm_cross3(e1, e2, nrm);
}

/* 1 if triangle t has zero area or less than min_area */
static int tri_degenerate(const sm_mesh *m, const uint32_t *t, double min_area)
{
    double nrm[3], area;
    tri_normal(m, t, nrm);
    area = 0.5 * sqrt(sm_dot3(nrm, nrm));
    return area == 0.0 || area < min_area;
}

/* directed half-edges (u, v) -> 3 * triangle + corner of u; open addressing, key 0 empty */
typedef struct hemap {
    uint64_t *key;
    uint32_t *val;
    size_t cap, used; /* used: slots with a key (a deleted key keeps its slot) */
} hemap;

static size_t he_slot(const hemap *h, uint64_t k)
{
    size_t i = (size_t)((k * 0x9e3779b97f4a7c15ULL) >> 17) & (h->cap - 1);
    while (h->key[i] && h->key[i] != k)
        i = (i + 1) & (h->cap - 1);
    return i;
}

static uint64_t he_key(uint32_t u, uint32_t v) { return (((uint64_t)u << 32) | v) + 1; }

/* NONE if absent, NONE - 1 if the half-edge is used twice (non-manifold: left alone) */
static uint32_t he_get(const hemap *h, uint32_t u, uint32_t v)
{
    size_t i = he_slot(h, he_key(u, v));
    return h->key[i] ? h->val[i] : NONE;
}

static void he_put(hemap *h, uint32_t u, uint32_t v, uint32_t x)
{
    size_t i = he_slot(h, he_key(u, v));
    if (h->key[i] && h->val[i] != NONE && h->val[i] != x)
        x = NONE - 1;
    h->used += !h->key[i];
    h->key[i] = he_key(u, v);
    h->val[i] = x;
}

/* (deleting from linear probing: the slot is kept with NONE, which reads as absent) */
static void he_del(hemap *h, uint32_t u, uint32_t v)
{
    size_t i = he_slot(h, he_key(u, v));
    if (h->key[i])
        h->val[i] = NONE;
}

/* Zero-area triangles (below min_area) whose corners are distinct are collinear: one corner
 * lies on the opposite edge, which is then the longest. Dropping such a triangle opens the
 * surface (CAD and scan exports have them: a vertex on an edge of a fan), so it is flipped
 * instead: with the neighbour (c, b, d) across its longest edge (b, c) it becomes (a, b, d)
 * and (a, d, c), the neighbour split at a, the same surface. A flip is made only where the
 * edges are manifold, the new edge (a, d) is not already there, and both new triangles face
 * the way the neighbour did; a new triangle still of zero area (d on the line too) is tried
 * again, up to 8 rounds. What stays degenerate is dropped below. deg[i]: 1 if triangle i is
 * degenerate (updated). Returns the number of flips, SIZE_MAX when out of memory. */
static size_t flip_degenerate(ctx *c, unsigned char *deg, double min_area)
{
    const sm_mesh *m = c->m;
    hemap h;
    size_t flips = 0, nd = 0;
    for (size_t i = 0; i < c->n; i++)
        nd += deg[i];
    if (!nd)
        return 0;
    h.cap = 16;
    h.used = 0;
    while (h.cap < 6 * c->n)
        h.cap *= 2;
    h.key = sm_calloc_array(h.cap, sizeof *h.key);
    h.val = sm_malloc_array(h.cap, sizeof *h.val);
    if (!h.key || !h.val) {
        sm_free(h.key);
        sm_free(h.val);
        return SIZE_MAX;
    }
    for (size_t i = 0; i < c->n; i++)
        for (int k = 0; k < 3; k++)
            he_put(&h, c->tri[3 * i + (size_t)k], c->tri[3 * i + (size_t)(k + 1) % 3],
                   (uint32_t)(3 * i + (size_t)k));
    for (int round = 0; round < 8; round++) {
        size_t before = flips;
        for (size_t i = 0; i < c->n; i++) {
            uint32_t *t = c->tri + 3 * i, *u, x, a, b, cc, d;
            double best = -1, n0[3], n1[3], n2[3];
            int kl = 0;
            size_t j;
            if (!deg[i] || 2 * (h.used + 6) > h.cap)
                continue; /* (no room left for new keys: the rest is dropped) */
            for (int k = 0; k < 3; k++) {
                const double *p = m->v + 3 * (size_t)t[k], *q = m->v + 3 * (size_t)t[(k + 1) % 3];
                double d2 = (p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1]) +
                            (p[2] - q[2]) * (p[2] - q[2]);
                if (d2 > best) {
                    best = d2;
                    kl = k;
                }
            }
            b = t[kl];
            cc = t[(kl + 1) % 3];
            a = t[(kl + 2) % 3];
            if (he_get(&h, b, cc) != 3 * i + (size_t)kl)
                continue; /* (b, c) used twice */
            x = he_get(&h, cc, b);
            if (x >= NONE - 1)
                continue; /* a boundary or non-manifold edge */
            j = x / 3;
            u = c->tri + 3 * j;
            d = u[(x % 3 + 2) % 3];
            if (j == i || d == a || he_get(&h, a, d) != NONE || he_get(&h, d, a) != NONE)
                continue;
            {
                uint32_t t1[3] = {a, b, d}, t2[3] = {a, d, cc};
                tri_normal(m, u, n0);
                tri_normal(m, t1, n1);
                tri_normal(m, t2, n2);
                if (!(sm_dot3(n0, n1) > 0) || !(sm_dot3(n0, n2) > 0))
                    continue;
                for (int k = 0; k < 3; k++) {
                    he_del(&h, t[k], t[(k + 1) % 3]);
                    he_del(&h, u[k], u[(k + 1) % 3]);
                }
                memcpy(t, t1, sizeof t1);
                memcpy(u, t2, sizeof t2);
                for (int k = 0; k < 3; k++) {
                    he_put(&h, t[k], t[(k + 1) % 3], (uint32_t)(3 * i + (size_t)k));
                    he_put(&h, u[k], u[(k + 1) % 3], (uint32_t)(3 * j + (size_t)k));
                }
                deg[i] = (unsigned char)tri_degenerate(m, t, min_area);
                deg[j] = (unsigned char)tri_degenerate(m, u, min_area);
                flips++;
            }
        }
        if (flips == before)
            break;
    }
    sm_free(h.key);
    sm_free(h.val);
    return flips;
}

static sm_status drop_degenerate(ctx *c)
{
    const sm_mesh *m = c->m;
    double min_area = c->o->min_area_rel * c->diag * c->diag;
    size_t nrep = 0, narea = 0, first = 0, flips, w = 0, i;
    unsigned char *deg;

    c->n = 0;
    for (i = 0; i < m->nt; i++) {
        uint32_t *t = c->tri + 3 * c->n;
        for (int k = 0; k < 3; k++)
            t[k] = c->vmap[m->t[3 * i + (size_t)k]];
        if (t[0] == t[1] || t[1] == t[2] || t[2] == t[0]) {
            if (nrep++ == 0)
                first = i;
            continue;
        }
        c->tid[c->n++] = (uint32_t)i;
    }
    deg = sm_malloc_array(c->n ? c->n : 1, 1);
    if (!deg)
        return SM_ENOMEM;
    for (i = 0; i < c->n; i++)
        deg[i] = (unsigned char)tri_degenerate(m, c->tri + 3 * i, min_area);
    flips = flip_degenerate(c, deg, min_area);
    if (flips == SIZE_MAX) {
        sm_free(deg);
        return SM_ENOMEM;
    }
    c->st.degenerate_flips = flips;
    if (flips)
        sm_report_warn(c->r, "degenerate_flips", flips, -1,
                       "flipped %zu edges of zero-area triangles (a corner on the opposite "
                       "edge) so that no triangle is removed: the surface is the same",
                       flips);
    for (i = 0; i < c->n; i++) {
        if (deg[i]) {
            if (nrep + narea++ == 0 || c->tid[i] < first)
                first = c->tid[i];
            continue;
        }
        memmove(c->tri + 3 * w, c->tri + 3 * i, 3 * sizeof *c->tri);
        c->tid[w++] = c->tid[i];
    }
    c->n = w;
    sm_free(deg);
    c->st.degenerate_triangles = nrep + narea;
    if (nrep + narea)
        sm_report_warn(c->r, "degenerate_triangles", nrep + narea, (long long)first,
                       "removed %zu degenerate %s (%zu with a repeated vertex after welding, "
                       "%zu with area below %g); first: triangle %zu", nrep + narea,
                       plural(nrep + narea, "triangle", "triangles"), nrep, narea, min_area,
                       first);
    return SM_OK;
}

/* Triangles over the same vertex set: copies of opposite orientation cancel in pairs (an
 * internal double wall); of the rest, one copy of the majority orientation is kept. */
static sm_status drop_duplicates(ctx *c)
{
    sm_status st = SM_ENOMEM;
    size_t n = c->n, cap = table_size(n), s, w = 0;
    size_t walls = 0, dups = 0, first_wall = 0, first_dup = 0, nwall = 0, ndup = 0;
    uint32_t *slots = sm_malloc_array(cap, sizeof *slots);
    uint32_t *grp = sm_malloc_array(n, sizeof *grp);
    uint32_t *same = sm_malloc_array(n, sizeof *same);
    uint32_t *opp = sm_malloc_array(n, sizeof *opp);
    uint32_t *fopp = sm_malloc_array(n, sizeof *fopp);
    if (!slots || !grp || !same || !opp || !fopp)
        goto cleanup;
    memset(slots, 0xff, cap * sizeof *slots);

    for (s = 0; s < n; s++) {
        uint32_t key[3], q[3];
        size_t h;
        sort3(c->tri + 3 * s, key);
        h = (size_t)mix64(((uint64_t)key[0] << 32 | key[1]) ^ mix64(key[2])) & (cap - 1);
        for (; slots[h] != NONE; h = (h + 1) & (cap - 1)) {
            sort3(c->tri + 3 * (size_t)slots[h], q);
            if (q[0] == key[0] && q[1] == key[1] && q[2] == key[2])
                break;
        }
        if (slots[h] == NONE) {
            slots[h] = (uint32_t)s;
            grp[s] = (uint32_t)s;
            same[s] = 1;
            opp[s] = 0;
            fopp[s] = NONE;
            continue;
        }
        grp[s] = slots[h];
        if (even_perm(c->tri + 3 * s) == even_perm(c->tri + 3 * (size_t)grp[s]))
            same[grp[s]]++;
        else if (opp[grp[s]]++ == 0)
            fopp[grp[s]] = (uint32_t)s;
    }
    for (s = 0; s < n; s++) {
        uint32_t g = grp[s], p = same[g], q = opp[g], lo = p < q ? p : q, hi = p < q ? q : p;
        int keep = (p > q && s == g) || (q > p && s == fopp[g]);
        if (s == g) {
            walls += 2 * (size_t)lo;
            dups += hi > lo ? hi - lo - 1 : 0;
        }
        if (!keep) {
            if (lo > 0 && nwall++ == 0)
                first_wall = c->tid[s];
            if (lo == 0 && ndup++ == 0)
                first_dup = c->tid[s];
            continue;
        }
        memmove(c->tri + 3 * w, c->tri + 3 * s, 3 * sizeof *c->tri);
        c->tid[w++] = c->tid[s];
    }
    c->n = w;
    c->st.duplicate_triangles = walls + dups;
    if (!ndup)
        first_dup = first_wall;   /* copies beyond a cancelled pair in the same group */
    if (dups)
        sm_report_warn(c->r, "duplicate_triangles", dups, (long long)first_dup,
                       "removed %zu duplicate %s (same vertices and orientation as a kept "
                       "triangle); first: triangle %zu", dups,
                       plural(dups, "triangle", "triangles"), first_dup);
    if (walls)
        sm_report_warn(c->r, "double_walls", walls, (long long)first_wall,
                       "removed %zu triangles forming internal double walls (pairs over the same "
                       "vertices with opposite orientation); first: triangle %zu", walls,
                       first_wall);
    if (w == 0) {
        sm_report_error(c->r, "no triangle is left: all %zu triangles are degenerate, duplicates "
                        "or internal double walls", c->m->nt);
        st = SM_EDEGENERATE;
        goto cleanup;
    }
    st = SM_OK;

cleanup:
    sm_free(slots);
    sm_free(grp);
    sm_free(same);
    sm_free(opp);
    sm_free(fopp);
    return st;
}

/* ---- stage 4: unused vertices, renumbering -------------------------------------------- */

static sm_status drop_unused(ctx *c)
{
    size_t nv0 = c->m->nv, i, unused = 0, first = 0;
    uint32_t *newidx = sm_malloc_array(nv0, sizeof *newidx);
    if (!newidx)
        return SM_ENOMEM;
    c->vorig = sm_malloc_array(nv0, sizeof *c->vorig);
    if (!c->vorig) {
        sm_free(newidx);
        return SM_ENOMEM;
    }
    memset(newidx, 0xff, nv0 * sizeof *newidx);
    for (i = 0; i < 3 * c->n; i++)
        newidx[c->tri[i]] = 0;
    c->nv = 0;
    for (i = 0; i < nv0; i++) {
        if (newidx[i] != NONE) {
            newidx[i] = (uint32_t)c->nv;
            c->vorig[c->nv++] = (uint32_t)i;
        } else if (c->vmap[i] == NONE || c->vmap[i] == i) {
            if (unused++ == 0)   /* neither used nor welded onto another vertex */
                first = i;
        }
    }
    for (i = 0; i < 3 * c->n; i++)
        c->tri[i] = newidx[c->tri[i]];
    sm_free(newidx);
    c->pv = sm_malloc_array(c->nv, 3 * sizeof *c->pv);
    if (!c->pv)
        return SM_ENOMEM;
    for (i = 0; i < c->nv; i++)
        memcpy(c->pv + 3 * i, c->m->v + 3 * (size_t)c->vorig[i], 3 * sizeof *c->pv);
    c->st.unused_vertices = unused;
    if (unused)
        sm_report_warn(c->r, "unused_vertices", unused, (long long)first,
                       "removed %zu %s used by no remaining triangle; first: vertex %zu", unused,
                       plural(unused, "vertex", "vertices"), first);
    return SM_OK;
}

/* Input indices of the ends of half-edge h, lower first. */
static void edge_ends(const ctx *c, size_t h, size_t *a, size_t *b)
{
    size_t x = c->vorig[c->tri[h]], y = c->vorig[c->tri[h % 3 == 2 ? h - 2 : h + 1]];
    *a = x < y ? x : y;
    *b = x < y ? y : x;
}

/* ---- stage 5: edges ------------------------------------------------------------------- */

static sm_status classify_edges(ctx *c)
{
    sm_status st = sm__edges_build(c->tri, c->n, c->nv, &c->e);
    size_t nb = 0, nnm = 0, fb = 0, fnm = 0, h;
    if (st != SM_OK)
        return st;
    for (h = 0; h < 3 * c->n; h++) {
        uint32_t e = c->e.he_edge[h];
        size_t uses = sm__edges_uses(&c->e, e);
        if (uses == 1 && nb++ == 0)
            fb = h;
        if (uses > 2 && c->e.he[c->e.off[e]] == h && nnm++ == 0)
            fnm = h;
    }
    c->st.boundary_edges = nb;
    c->st.nonmanifold_edges = nnm;
    c->st.closed = nb == 0 && nnm == 0;
    if (nnm) {
        size_t a, b, uses = sm__edges_uses(&c->e, c->e.he_edge[fnm]), t = c->tid[fnm / 3];
        edge_ends(c, fnm, &a, &b);
        if (!c->o->allow_nonmanifold) {
            sm_report_error(c->r, "edge (%zu, %zu) is shared by %zu triangles (first: triangle "
                            "%zu); %zu non-manifold %s", a, b, uses, t, nnm,
                            plural(nnm, "edge", "edges"));
            return SM_ENONMANIFOLD;
        }
        sm_report_warn(c->r, "nonmanifold_edges", nnm, (long long)t,
                       "%zu non-manifold %s (used by more than two triangles); first: edge "
                       "(%zu, %zu) shared by %zu triangles, first of them triangle %zu", nnm,
                       plural(nnm, "edge", "edges"), a, b, uses, t);
    }
    if (nb) {
        size_t a, b, t = c->tid[fb / 3];
        edge_ends(c, fb, &a, &b);
        if (!c->o->allow_open) {
            sm_report_error(c->r, "the mesh is open: edge (%zu, %zu) of triangle %zu is used by "
                            "no other triangle; %zu boundary %s", a, b, t, nb,
                            plural(nb, "edge", "edges"));
            return SM_EOPEN;
        }
        sm_report_warn(c->r, "boundary_edges", nb, (long long)t,
                       "the mesh is open: %zu boundary %s (used by one triangle); first: edge "
                       "(%zu, %zu) of triangle %zu", nb, plural(nb, "edge", "edges"), a, b, t);
    }
    return SM_OK;
}

/* ---- stage 6: consistent orientation per component ------------------------------------ */

/* BFS over triangles joined by manifold edges (exactly two uses). Two neighbours agree when
 * they run their shared edge in opposite directions; flip[w] = flip[u] ^ same-direction.
 * A contradiction means the component is not orientable. Per component the smaller of the
 * two consistent choices is flipped (ties keep the component's first triangle). */
static sm_status orient(ctx *c)
{
    size_t n = c->n, head = 0, tail = 0, s, flipped = 0, first = 0;
    uint32_t *comp;
    c->flip = sm_calloc_array(n, sizeof *c->flip);
    c->order = sm_malloc_array(n, sizeof *c->order);
    c->cstart = sm_malloc_array(n + 1, sizeof *c->cstart);
    comp = sm_malloc_array(n, sizeof *comp);
    if (!c->flip || !c->order || !c->cstart || !comp) {
        sm_free(comp);
        return SM_ENOMEM;
    }
    memset(comp, 0xff, n * sizeof *comp);
    c->ncomp = 0;
    for (s = 0; s < n; s++) {
        size_t f = 0, size, i;
        if (comp[s] != NONE)
            continue;
        c->cstart[c->ncomp] = (uint32_t)tail;
        comp[s] = (uint32_t)c->ncomp;
        c->order[tail++] = (uint32_t)s;
        while (head < tail) {
            uint32_t u = c->order[head++];
            for (size_t h = 3 * (size_t)u; h < 3 * (size_t)u + 3; h++) {
                uint32_t e = c->e.he_edge[h], o, w;
                uint8_t want;
                if (sm__edges_uses(&c->e, e) != 2)
                    continue;
                o = c->e.he[c->e.off[e]] == h ? c->e.he[c->e.off[e] + 1] : c->e.he[c->e.off[e]];
                w = o / 3;
                want = (uint8_t)(c->flip[u] ^ (c->tri[h] == c->tri[o]));
                if (comp[w] == NONE) {
                    comp[w] = (uint32_t)c->ncomp;
                    c->flip[w] = want;
                    c->order[tail++] = w;
                } else if (c->flip[w] != want) {
                    size_t a, b;
                    edge_ends(c, h, &a, &b);
                    sm_report_error(c->r, "the surface is not orientable (like a Moebius strip or "
                                    "a Klein bottle): the component of triangle %zu cannot give "
                                    "triangles %zu and %zu agreeing orientations across edge "
                                    "(%zu, %zu)", (size_t)c->tid[s], (size_t)c->tid[u],
                                    (size_t)c->tid[w], a, b);
                    sm_free(comp);
                    return SM_ENONORIENTABLE;
                }
            }
        }
        size = tail - c->cstart[c->ncomp];
        for (i = c->cstart[c->ncomp]; i < tail; i++)
            f += c->flip[c->order[i]];
        if (2 * f > size) {
            for (i = c->cstart[c->ncomp]; i < tail; i++)
                c->flip[c->order[i]] ^= 1;
            f = size - f;
        }
        flipped += f;
        c->ncomp++;
    }
    c->cstart[c->ncomp] = (uint32_t)tail;
    sm_free(comp);
    for (s = 0; s < n; s++)
        if (c->flip[s]) {
            first = c->tid[s];
            break;
        }
    c->st.flipped_triangles = flipped;
    c->st.components = c->ncomp;
    if (flipped)
        sm_report_warn(c->r, "flipped_triangles", flipped, (long long)first,
                       "flipped %zu %s to agree with their neighbours; first: triangle %zu",
                       flipped, plural(flipped, "triangle", "triangles"), first);
    return SM_OK;
}

/* ---- stage 7: outward orientation ----------------------------------------------------- */

/* Ray parity along +x, exactly consistent between triangles that share an edge: an edge's
 * side test is always evaluated from its lower vertex index, and an exact zero is resolved
 * by the symbolic perturbation p + (0, e, e^2), so a ray through a vertex or an edge of a
 * closed surface is counted once. Returns the edge function's magnitude (for the hit
 * depth) and its perturbed sign along the directed edge a -> b in *sign. */
static double side(const double *a, uint32_t ia, const double *b, uint32_t ib, const double *p,
                   int *sign)
{
    const double *u = ia < ib ? a : b, *w = ia < ib ? b : a;
    int s = ia < ib ? 1 : -1;
    double e = (w[1] - u[1]) * (p[2] - u[2]) - (w[2] - u[2]) * (p[1] - u[1]), x = e;
    if (x == 0.0)
        x = u[2] - w[2];
    if (x == 0.0)
        x = w[1] - u[1];
    *sign = x > 0.0 ? s : x < 0.0 ? -s : 0;
    return fabs(e);
}

/* 1 when the ray p + s (1, 0, 0), s > 0, crosses triangle t (either orientation). */
static int ray_crosses(const ctx *c, const uint32_t *t, const double *p)
{
    const double *a = pos(c, t[0]), *b = pos(c, t[1]), *q = pos(c, t[2]);
    int s0, s1, s2;
    double wc = side(a, t[0], b, t[1], p, &s0), wa = side(b, t[1], q, t[2], p, &s1);
    double wb = side(q, t[2], a, t[0], p, &s2), sum = wa + wb + wc, x;
    if (s0 == 0 || s0 != s1 || s1 != s2)
        return 0;
    x = sum > 0.0 ? (wa * a[0] + wb * b[0] + wc * q[0]) / sum : (a[0] + b[0] + q[0]) / 3.0;
    return x > p[0];
}

static size_t grid_cell(double x, double lo, double inv, size_t g)
{
    double f = floor((x - lo) * inv);
    if (!(f > 0.0))
        return 0;
    return f >= (double)g ? g - 1 : (size_t)f;
}

/* depth[q] = number of closed components (other than q) containing pt[q]. One pass over
 * the triangles of every closed component against a grid of the K test points in (y, z):
 * O(T + K^2) box tests in the worst case, O(T + K) for a few scattered components. */
static sm_status nesting_depths(const ctx *c, const double *pt, const double *box,
                                const uint8_t *open, uint32_t *depth)
{
    sm_status st = SM_ENOMEM;
    size_t K = c->ncomp, g = 1, q, d, b;
    double lo[2], hi[2], inv[2];
    uint32_t *off = NULL, *item = NULL, *cnt = NULL, *touched = NULL;

    while (g < 1024 && g * g < K)
        g++;
    for (int k = 0; k < 2; k++) {
        lo[k] = hi[k] = pt[1 + k];
        for (q = 1; q < K; q++) {
            lo[k] = pt[3 * q + 1 + (size_t)k] < lo[k] ? pt[3 * q + 1 + (size_t)k] : lo[k];
            hi[k] = pt[3 * q + 1 + (size_t)k] > hi[k] ? pt[3 * q + 1 + (size_t)k] : hi[k];
        }
        inv[k] = hi[k] > lo[k] ? (double)g / (hi[k] - lo[k]) : 0.0;
    }
    off = sm_calloc_array(g * g + 1, sizeof *off);
    item = sm_malloc_array(K, sizeof *item);
    cnt = sm_calloc_array(K, sizeof *cnt);
    touched = sm_malloc_array(K, sizeof *touched);
    if (!off || !item || !cnt || !touched)
        goto cleanup;
    for (q = 0; q < K; q++)
        off[grid_cell(pt[3 * q + 1], lo[0], inv[0], g) +
            g * grid_cell(pt[3 * q + 2], lo[1], inv[1], g) + 1]++;
    for (b = 0; b < g * g; b++)
        off[b + 1] += off[b];
    for (q = 0; q < K; q++)
        item[off[grid_cell(pt[3 * q + 1], lo[0], inv[0], g) +
                 g * grid_cell(pt[3 * q + 2], lo[1], inv[1], g)]++] = (uint32_t)q;
    for (b = g * g; b > 0; b--)   /* off[b] is now the end of cell b: shift back */
        off[b] = off[b - 1];
    off[0] = 0;

    for (d = 0; d < K; d++) {
        const double *bx = box + 6 * d;
        size_t ntouched = 0;
        if (open[d])
            continue;
        for (size_t i = c->cstart[d]; i < c->cstart[d + 1]; i++) {
            const uint32_t *t = c->tri + 3 * (size_t)c->order[i];
            const double *p0 = pos(c, t[0]), *p1 = pos(c, t[1]), *p2 = pos(c, t[2]);
            double tlo[2], thi[2];
            for (int k = 1; k < 3; k++) {
                tlo[k - 1] = fmin(p0[k], fmin(p1[k], p2[k]));
                thi[k - 1] = fmax(p0[k], fmax(p1[k], p2[k]));
            }
            if (thi[0] < lo[0] || tlo[0] > hi[0] || thi[1] < lo[1] || tlo[1] > hi[1])
                continue;
            for (size_t cz = grid_cell(tlo[1], lo[1], inv[1], g),
                        cz1 = grid_cell(thi[1], lo[1], inv[1], g); cz <= cz1; cz++)
                for (size_t cy = grid_cell(tlo[0], lo[0], inv[0], g),
                            cy1 = grid_cell(thi[0], lo[0], inv[0], g); cy <= cy1; cy++)
                    for (size_t j = off[cy + g * cz]; j < off[cy + g * cz + 1]; j++) {
                        const double *p = pt + 3 * (size_t)item[j];
                        if (item[j] == d || p[0] < bx[0] || p[1] < bx[1] || p[2] < bx[2] ||
                            p[0] > bx[3] || p[1] > bx[4] || p[2] > bx[5] ||
                            !ray_crosses(c, t, p))
                            continue;
                        if (cnt[item[j]]++ == 0)
                            touched[ntouched++] = item[j];
                    }
        }
        for (size_t i = 0; i < ntouched; i++) {
            depth[touched[i]] += cnt[touched[i]] & 1;
            cnt[touched[i]] = 0;
        }
    }
    st = SM_OK;

cleanup:
    sm_free(off);
    sm_free(item);
    sm_free(cnt);
    sm_free(touched);
    return st;
}

/* Signed volume of each component (relative to its bbox centre, flips applied); a component
 * whose test point (its first triangle's centroid) lies inside an odd number of other closed
 * components is a cavity and must enclose negative volume, every other one positive. */
static sm_status orient_outward(ctx *c)
{
    sm_status st = SM_ENOMEM;
    size_t K = c->ncomp, d, i, inverted = 0, cavities = 0, first = 0;
    double *box = sm_malloc_array(K, 6 * sizeof *box);
    double *pt = sm_malloc_array(K, 3 * sizeof *pt);
    uint8_t *open = sm_calloc_array(K, sizeof *open);
    uint32_t *depth = sm_calloc_array(K, sizeof *depth);
    if (!box || !pt || !open || !depth)
        goto cleanup;
    if (K > 1 && !c->o->allow_components) {
        sm_report_error(c->r, "the mesh has %zu edge-connected components (the second starts at "
                        "triangle %zu) and allow_components is off", K,
                        (size_t)c->tid[c->order[c->cstart[1]]]);
        st = SM_EINVAL;
        goto cleanup;
    }
    for (d = 0; d < K; d++) {
        double *bx = box + 6 * d;
        const uint32_t *t0 = c->tri + 3 * (size_t)c->order[c->cstart[d]];
        for (int k = 0; k < 3; k++) {
            pt[3 * d + (size_t)k] = (pos(c, t0[0])[k] + pos(c, t0[1])[k] + pos(c, t0[2])[k]) / 3.0;
            bx[k] = bx[3 + k] = pos(c, t0[0])[k];
        }
        for (i = c->cstart[d]; i < c->cstart[d + 1]; i++) {
            size_t s = c->order[i];
            for (int k = 0; k < 3; k++) {
                const double *p = pos(c, c->tri[3 * s + (size_t)k]);
                for (int j = 0; j < 3; j++) {
                    bx[j] = p[j] < bx[j] ? p[j] : bx[j];
                    bx[3 + j] = p[j] > bx[3 + j] ? p[j] : bx[3 + j];
                }
                if (sm__edges_uses(&c->e, c->e.he_edge[3 * s + (size_t)k]) != 2)
                    open[d] = 1;
            }
        }
    }
    if (K > 1 && (st = nesting_depths(c, pt, box, open, depth)) != SM_OK)
        goto cleanup;
    for (d = 0; d < K; d++) {
        double ctr[3], vol = 0.0;
        for (int k = 0; k < 3; k++)
            ctr[k] = 0.5 * (box[6 * d + (size_t)k] + box[6 * d + 3 + (size_t)k]);
        for (i = c->cstart[d]; i < c->cstart[d + 1]; i++) {
            size_t s = c->order[i];
            const uint32_t *t = c->tri + 3 * s;
            double v6 = sm_det3(ctr, pos(c, t[0]), pos(c, t[1]), pos(c, t[2]));
            vol += c->flip[s] ? -v6 : v6;
        }
        cavities += depth[d] % 2;
        if (vol == 0.0 || (vol < 0.0) == (depth[d] % 2 == 1))
            continue;
        for (i = c->cstart[d]; i < c->cstart[d + 1]; i++)
            c->flip[c->order[i]] ^= 1;
        if (inverted++ == 0)
            first = c->tid[c->order[c->cstart[d]]];
    }
    c->st.inverted_components = inverted;
    if (K > 1)
        sm_report_warn(c->r, "components", K, (long long)c->tid[c->order[c->cstart[1]]],
                       "the mesh has %zu edge-connected components (%zu of them %s inside "
                       "another and %s inward); the second starts at triangle %zu", K, cavities,
                       plural(cavities, "a cavity", "cavities"), plural(cavities, "faces", "face"),
                       (size_t)c->tid[c->order[c->cstart[1]]]);
    if (inverted)
        sm_report_warn(c->r, "inverted_components", inverted, (long long)first,
                       "reversed %zu %s that enclosed volume with the wrong sign (inside out); "
                       "first: the component of triangle %zu", inverted,
                       plural(inverted, "component", "components"), first);
    st = SM_OK;

cleanup:
    sm_free(box);
    sm_free(pt);
    sm_free(open);
    sm_free(depth);
    return st;
}

/* ---- driver --------------------------------------------------------------------------- */

static sm_status commit(ctx *c, sm_mesh *m)
{
    uint32_t *t = sm_malloc_array(c->n, 3 * sizeof *t);
    if (!t)
        return SM_ENOMEM;
    for (size_t s = 0; s < c->n; s++) {
        const uint32_t *q = c->tri + 3 * s;
        t[3 * s] = q[0];
        t[3 * s + 1] = c->flip[s] ? q[2] : q[1];
        t[3 * s + 2] = c->flip[s] ? q[1] : q[2];
    }
    sm_free(m->v);
    sm_free(m->t);
    m->v = c->pv;
    m->t = t;
    m->nv = c->nv;
    m->nt = c->n;
    c->pv = NULL;
    return SM_OK;
}

sm_status sm_repair(sm_mesh *m, const sm_repair_opts *o, sm_repair_stats *stats, sm_report *r)
{
    sm_status st;
    sm_repair_opts def;
    ctx c;

    memset(&c, 0, sizeof c);
    if (!o) {
        sm_repair_opts_default(&def);
        o = &def;
    }
    c.m = m;
    c.o = o;
    c.r = r;
    if (!m) {
        sm_report_error(r, "no mesh given");
        st = SM_EINVAL;
        goto cleanup;
    }
    if (!(o->weld_tol >= 0.0 && o->weld_tol <= 1.0) || !(o->min_area_rel >= 0.0) ||
        !isfinite(o->min_area_rel)) {
        sm_report_error(r, "repair options out of range: weld_tol = %g must be in [0, 1] and "
                        "min_area_rel = %g finite and >= 0", o->weld_tol, o->min_area_rel);
        st = SM_EINVAL;
        goto cleanup;
    }
    if ((st = check_input(&c)) != SM_OK)
        goto cleanup;
    st = SM_ENOMEM;
    c.vmap = sm_malloc_array(m->nv, sizeof *c.vmap);
    c.tri = sm_malloc_array(m->nt, 3 * sizeof *c.tri);
    c.tid = sm_malloc_array(m->nt, sizeof *c.tid);
    if (!c.vmap || !c.tri || !c.tid)
        goto cleanup;
    memset(c.vmap, 0xff, m->nv * sizeof *c.vmap);
    if ((st = bounds(&c)) != SM_OK || (st = weld(&c)) != SM_OK ||
        (st = drop_degenerate(&c)) != SM_OK || (st = drop_duplicates(&c)) != SM_OK ||
        (st = drop_unused(&c)) != SM_OK || (st = classify_edges(&c)) != SM_OK ||
        (st = orient(&c)) != SM_OK || (st = orient_outward(&c)) != SM_OK)
        goto cleanup;
    st = commit(&c, m);

cleanup:
    if (st == SM_ENOMEM)
        sm_report_error(r, "out of memory while repairing the mesh");
    if (stats)
        *stats = c.st;
    sm_free(c.vmap);
    sm_free(c.tri);
    sm_free(c.tid);
    sm_free(c.vorig);
    sm_free(c.pv);
    sm__edges_free(&c.e);
    sm_free(c.flip);
    sm_free(c.order);
    sm_free(c.cstart);
    return st;
}
