/* shellmesh: shell diagnostics. fill/overlap are measured on a cell-centred sample grid:
 * a sample is inside the surface by crossing parity along its x-row (exact edge tie-break,
 * so shared edges count once), and covered by a tet by a barycentric test. */
#include "diag.h"
#include "uf.h"
#include "alloc.h"
#include "predicates.h"
#include "vec3.h"
#include <math.h>
#include <stdlib.h>
#include <string.h>

void sm_diag_add_time(sm_diag *d, const char *stage, double seconds)
{
    for (int i = 0; i < d->nstages; i++)
        if (strcmp(d->stages[i].name, stage) == 0) {
            d->stages[i].seconds += seconds;
            return;
        }
    if (d->nstages < SM_DIAG_MAX_STAGES) {
        sm_stage_time *s = &d->stages[d->nstages++];
        strncpy(s->name, stage, sizeof s->name - 1);
        s->name[sizeof s->name - 1] = 0;
        s->seconds = seconds;
    }
}

typedef struct sm__grid3 {
    double lo[3], h;
    int n[3];
} sm__grid3;

/* 2D orientation of (a, b, p) in the yz plane. */
static double sm__orient2(const double *a, const double *b, double py, double pz)
{
    return (b[1] - a[1]) * (pz - a[2]) - (b[2] - a[2]) * (py - a[1]);
}

/* A row's crossing of a surface triangle: where, and +1 entering / -1 leaving. */
typedef struct sm__xing {
    double x;
    int s;
} sm__xing;

static int sm__cmp_xing(const void *a, const void *b)
{
    double x = ((const sm__xing *)a)->x, y = ((const sm__xing *)b)->x;
    return (x > y) - (x < y);
}

/* Marks inside[] for every sample of g whose x-row crosses the surface an odd number of
 * times before it. Edge ties are broken by the edge's canonical direction (lower vertex
 * index first): of two triangles sharing an edge exactly one claims a row through it. */
static sm_status sm__inside_samples(const sm_mesh *m, const sm__grid3 *g, unsigned char *inside,
                                    signed char *wind)
{
    const int ny = g->n[1], nz = g->n[2], nx = g->n[0];
    size_t nrows = (size_t)ny * (size_t)nz, *cnt = NULL, *off = NULL, total = 0;
    sm__xing *xs = NULL;
    sm_status st = SM_OK;
    cnt = sm_calloc_array(nrows + 1, sizeof(size_t));
    off = sm_calloc_array(nrows + 1, sizeof(size_t));
    if (!cnt || !off) {
        st = SM_ENOMEM;
        goto done;
    }
    for (int pass = 0; pass < 2; pass++) {
        if (pass == 1) {
            for (size_t i = 0; i < nrows; i++)
                off[i + 1] = off[i] + cnt[i];
            total = off[nrows];
            xs = sm_malloc_array(total ? total : 1, sizeof *xs);
            if (!xs) {
                st = SM_ENOMEM;
                goto done;
            }
            memset(cnt, 0, nrows * sizeof(size_t));
        }
        for (size_t t = 0; t < m->nt; t++) {
            const uint32_t *tv = m->t + 3 * t;
            const double *p[3] = {m->v + 3 * (size_t)tv[0], m->v + 3 * (size_t)tv[1],
                                  m->v + 3 * (size_t)tv[2]};
            double ylo = p[0][1], yhi = p[0][1], zlo = p[0][2], zhi = p[0][2];
            double area = sm__orient2(p[0], p[1], p[2][1], p[2][2]);
            int j0, j1, k0, k1;
            if (area == 0.0)
                continue;
            for (int c = 1; c < 3; c++) {
                ylo = fmin(ylo, p[c][1]);
                yhi = fmax(yhi, p[c][1]);
                zlo = fmin(zlo, p[c][2]);
                zhi = fmax(zhi, p[c][2]);
            }
            j0 = (int)ceil((ylo - g->lo[1]) / g->h - 0.5);
            j1 = (int)floor((yhi - g->lo[1]) / g->h - 0.5);
            k0 = (int)ceil((zlo - g->lo[2]) / g->h - 0.5);
            k1 = (int)floor((zhi - g->lo[2]) / g->h - 0.5);
            if (j0 < 0) j0 = 0;
            if (k0 < 0) k0 = 0;
            if (j1 > ny - 1) j1 = ny - 1;
            if (k1 > nz - 1) k1 = nz - 1;
            for (int k = k0; k <= k1; k++)
                for (int j = j0; j <= j1; j++) {
                    double py = g->lo[1] + (j + 0.5) * g->h, pz = g->lo[2] + (k + 0.5) * g->h;
                    double w[3];
                    int in = 1;
                    for (int c = 0; c < 3 && in; c++) {
                        uint32_t ia = tv[c], ib = tv[(c + 1) % 3];
                        const double *a = p[c], *b = p[(c + 1) % 3];
                        /* evaluate with canonical endpoint order so both triangles of an
                         * edge compute the bitwise same value */
                        double e = ia < ib ? sm__orient2(a, b, py, pz) : -sm__orient2(b, a, py, pz);
                        double se = area > 0 ? e : -e;
                        w[c] = e;
                        if (se < 0 || (se == 0 && !((ia < ib) == (area > 0))))
                            in = 0;
                    }
                    if (!in)
                        continue;
                    {
                        size_t row = (size_t)k * (size_t)ny + (size_t)j;
                        if (pass == 1) {
                            /* barycentric weights from the edge functions (opposite vertex) */
                            double s = w[0] + w[1] + w[2];
                            double x = (w[1] * p[0][0] + w[2] * p[1][0] + w[0] * p[2][0]) / s;
                            xs[off[row] + cnt[row]].x = x;
                            /* the normal's x part has the sign of area: a row running +x
                             * enters an outward surface where it is negative */
                            xs[off[row] + cnt[row]].s = area < 0 ? 1 : -1;
                        }
                        cnt[row]++;
                    }
                }
        }
    }
#pragma omp parallel for schedule(dynamic, 16)
    for (size_t row = 0; row < nrows; row++) {
        sm__xing *x = xs + off[row];
        size_t c = cnt[row], q = 0;
        int w = 0;
        unsigned char *out = inside + row * (size_t)nx;
        qsort(x, c, sizeof *x, sm__cmp_xing);
        for (int i = 0; i < nx; i++) {
            double px = g->lo[0] + (i + 0.5) * g->h;
            while (q < c && x[q].x < px)
                w += x[q++].s;
            out[i] = (unsigned char)(q & 1);
            if (wind)
                wind[row * (size_t)nx + (size_t)i] = (signed char)(w < -100 ? -100 : w > 100 ? 100 : w);
        }
    }
done:
    sm_free(cnt);
    sm_free(off);
    sm_free(xs);
    return st;
}

typedef struct sm__edge_use {
    uint64_t key;
    uint32_t a, b;   /* as its triangle runs it */
} sm__edge_use;

static int sm__cmp_edge_use(const void *x, const void *y)
{
    uint64_t a = ((const sm__edge_use *)x)->key, b = ((const sm__edge_use *)y)->key;
    return (a > b) - (a < b);
}

/* Holes capped: every boundary edge (used by one triangle) a -> b gets the triangle
 * (b, a, apex of its hole), the apex being the mean of the edge midpoints of its connected
 * set of boundary edges: a closed surface S u H. */
typedef struct sm__caps {
    sm_mesh *capped;     /* NULL when the surface has no boundary edge */
    size_t npatch;       /* the cap triangles, the last npatch of capped */
    size_t nhole;
    double *area;        /* per hole: total cap area */
    double *lo, *hi;     /* per hole: bounding box of its cap triangles */
    uint32_t *hole;      /* per cap triangle */
} sm__caps;

static void sm__caps_free(sm__caps *c)
{
    sm_mesh_destroy(c->capped);
    sm_free(c->area);
    sm_free(c->lo);
    sm_free(c->hi);
    sm_free(c->hole);
}

static uint32_t sm__find(uint32_t *p, uint32_t x)
{
    while (p[x] != x)
        x = p[x] = p[p[x]];
    return x;
}

static sm_status sm__cap_holes(const sm_mesh *m, sm__caps *out)
{
    size_t ne = 3 * m->nt, nb = 0, nh = 0;
    sm__edge_use *e = sm_malloc_array(ne ? ne : 1, sizeof *e);
    uint32_t *par = sm_malloc_array(m->nv ? m->nv : 1, sizeof *par);
    uint32_t *hid = sm_malloc_array(m->nv ? m->nv : 1, sizeof *hid);
    double *apex = NULL;
    size_t *cnt = NULL;
    sm_status st = SM_OK;
    memset(out, 0, sizeof *out);
    if (!e || !par || !hid) {
        st = SM_ENOMEM;
        goto done;
    }
    for (size_t t = 0; t < m->nt; t++)
        for (int k = 0; k < 3; k++) {
            uint32_t a = m->t[3 * t + (size_t)k], b = m->t[3 * t + (size_t)(k + 1) % 3];
            sm__edge_use *u = &e[3 * t + (size_t)k];
            u->key = a < b ? ((uint64_t)a << 32 | b) : ((uint64_t)b << 32 | a);
            u->a = a, u->b = b;
        }
    qsort(e, ne, sizeof *e, sm__cmp_edge_use);
    for (size_t i = 0; i < ne;) {
        size_t j = i;
        while (j < ne && e[j].key == e[i].key)
            j++;
        if (j - i == 1)
            e[nb++] = e[i];
        i = j;
    }
    if (nb == 0)
        goto done;
    for (size_t v = 0; v < m->nv; v++)
        par[v] = (uint32_t)v, hid[v] = UINT32_MAX;
    for (size_t i = 0; i < nb; i++) {
        uint32_t x = sm__find(par, e[i].a), y = sm__find(par, e[i].b);
        if (x != y)
            par[x] = y;
    }
    for (size_t i = 0; i < nb; i++) {
        uint32_t r = sm__find(par, e[i].a);
        if (hid[r] == UINT32_MAX)
            hid[r] = (uint32_t)nh++;
    }
    apex = sm_calloc_array(nh, 3 * sizeof *apex);
    cnt = sm_calloc_array(nh, sizeof *cnt);
    out->area = sm_calloc_array(nh, sizeof *out->area);
    out->lo = sm_malloc_array(nh, 3 * sizeof *out->lo);
    out->hi = sm_malloc_array(nh, 3 * sizeof *out->hi);
    out->hole = sm_malloc_array(nb, sizeof *out->hole);
    if (!apex || !cnt || !out->area || !out->lo || !out->hi || !out->hole) {
        st = SM_ENOMEM;
        goto done;
    }
    for (size_t i = 0; i < nb; i++) {
        uint32_t h = hid[sm__find(par, e[i].a)];
        out->hole[i] = h;
        cnt[h]++;
        for (int c = 0; c < 3; c++)
            apex[3 * h + (size_t)c] += 0.5 * (m->v[3 * (size_t)e[i].a + (size_t)c] +
                                              m->v[3 * (size_t)e[i].b + (size_t)c]);
    }
    st = sm_mesh_create(m->nv + nh, m->nt + nb, &out->capped);
    if (st != SM_OK)
        goto done;
    memcpy(out->capped->v, m->v, m->nv * 3 * sizeof(double));
    for (size_t h = 0; h < nh; h++)
        for (int c = 0; c < 3; c++) {
            out->capped->v[3 * (m->nv + h) + (size_t)c] = apex[3 * h + (size_t)c] / (double)cnt[h];
            out->lo[3 * h + (size_t)c] = INFINITY;
            out->hi[3 * h + (size_t)c] = -INFINITY;
        }
    memcpy(out->capped->t, m->t, m->nt * 3 * sizeof(uint32_t));
    for (size_t i = 0; i < nb; i++) {
        uint32_t *t = out->capped->t + 3 * (m->nt + i), h = out->hole[i];
        const double *p[3];
        double u[3], w[3], x[3];
        t[0] = e[i].b, t[1] = e[i].a, t[2] = (uint32_t)(m->nv + h);
        for (int k = 0; k < 3; k++)
            p[k] = out->capped->v + 3 * (size_t)t[k];
        for (int c = 0; c < 3; c++) {
            u[c] = p[1][c] - p[0][c];
            w[c] = p[2][c] - p[0][c];
            for (int k = 0; k < 3; k++) {
                out->lo[3 * h + (size_t)c] = fmin(out->lo[3 * h + (size_t)c], p[k][c]);
                out->hi[3 * h + (size_t)c] = fmax(out->hi[3 * h + (size_t)c], p[k][c]);
            }
        }
        x[0] = u[1] * w[2] - u[2] * w[1];
        x[1] = u[2] * w[0] - u[0] * w[2];
        x[2] = u[0] * w[1] - u[1] * w[0];
        out->area[h] += 0.5 * sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
    }
    out->npatch = nb;
    out->nhole = nh;
done:
    sm_free(e);
    sm_free(par);
    sm_free(hid);
    sm_free(apex);
    sm_free(cnt);
    return st;
}

/* Signed solid angle of triangle (p0, p1, p2) seen from q (Van Oosterom and Strackee 1983):
 * positive from the side its counter-clockwise normal points away from. */
static double sm__solid_angle(const double *p0, const double *p1, const double *p2,
                              const double *q)
{
    double a[3], b[3], c[3], la, lb, lc, det, den;
    for (int k = 0; k < 3; k++) {
        a[k] = p0[k] - q[k];
        b[k] = p1[k] - q[k];
        c[k] = p2[k] - q[k];
    }
    la = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
    lb = sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]);
    lc = sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
    det = a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) +
          a[2] * (b[0] * c[1] - b[1] * c[0]);
    den = la * lb * lc + (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) * lc +
          (a[0] * c[0] + a[1] * c[1] + a[2] * c[2]) * lb +
          (b[0] * c[0] + b[1] * c[1] + b[2] * c[2]) * la;
    return 2.0 * atan2(det, den);
}

/* Open surfaces: inside = generalized winding number >= 0.5 (Jacobson et al. 2013). The
 * winding number of S is that of the capped S u H (an integer: signed crossings along the
 * row) minus that of the caps H alone (their solid angles), exactly. A cap of area A at
 * distance d subtends at most A / d^2: where all caps together subtend less than 2 pi
 * (half the sphere) they cannot move the winding number across 0.5 and are skipped. */
static sm_status sm__inside_open(const sm__caps *cp, const sm__grid3 *g, unsigned char *inside)
{
    size_t ns = (size_t)g->n[0] * (size_t)g->n[1] * (size_t)g->n[2];
    const sm_mesh *capped = cp->capped;
    const size_t t0 = capped->nt - cp->npatch;
    signed char *wind = sm_malloc_array(ns, 1);
    sm_status st;
    if (!wind)
        return SM_ENOMEM;
    st = sm__inside_samples(capped, g, inside, wind);
    if (st == SM_OK) {
#pragma omp parallel for schedule(dynamic, 1)
        for (int z = 0; z < g->n[2]; z++)
            for (int y = 0; y < g->n[1]; y++)
                for (int x = 0; x < g->n[0]; x++) {
                    size_t i = (size_t)x + (size_t)g->n[0] * ((size_t)y + (size_t)g->n[1] * (size_t)z);
                    double q[3] = {g->lo[0] + (x + 0.5) * g->h, g->lo[1] + (y + 0.5) * g->h,
                                   g->lo[2] + (z + 0.5) * g->h}, om = 0, bound = 0;
                    for (size_t h = 0; h < cp->nhole; h++) {
                        double d2 = 0;
                        for (int c = 0; c < 3; c++) {
                            double dc = fmax(0.0, fmax(cp->lo[3 * h + (size_t)c] - q[c],
                                                       q[c] - cp->hi[3 * h + (size_t)c]));
                            d2 += dc * dc;
                        }
                        bound += d2 > 0 ? cp->area[h] / d2 : INFINITY;
                    }
                    if (bound < 2.0 * M_PI) {
                        inside[i] = wind[i] >= 1;
                        continue;
                    }
                    for (size_t t = t0; t < capped->nt; t++) {
                        const uint32_t *tv = capped->t + 3 * t;
                        om += sm__solid_angle(capped->v + 3 * (size_t)tv[0], capped->v + 3 * (size_t)tv[1],
                                              capped->v + 3 * (size_t)tv[2], q);
                    }
                    inside[i] = (double)wind[i] - om / (4.0 * M_PI) >= 0.5;
                }
    }
    sm_free(wind);
    return st;
}

static void sm__sub(const double *a, const double *b, double *c)
{
    c[0] = a[0] - b[0];
    c[1] = a[1] - b[1];
    c[2] = a[2] - b[2];
}
static void sm__cross(const double *a, const double *b, double *c)
{
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}
static double sm__dot(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
static double sm__len(const double *a) { return sqrt(sm__dot(a, a)); }

/* Dihedral angles (degrees) at the 6 edges, and radius ratio 3 r_in / R_circ. */
static void sm__tet_quality(const double *p[4], double dih[6], double *rr)
{
    static const int faces[4][3] = {{1, 2, 3}, {0, 3, 2}, {0, 1, 3}, {0, 2, 1}};
    static const int edges[6][2] = {{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 3}};
    double n[4][3], area[4], sum_area = 0, a[3], b[3], c[3], bc[3], ca[3], ab[3], o[3];
    double vol6;
    for (int f = 0; f < 4; f++) {
        double u[3], w[3];
        sm__sub(p[faces[f][1]], p[faces[f][0]], u);
        sm__sub(p[faces[f][2]], p[faces[f][0]], w);
        sm__cross(u, w, n[f]);
        area[f] = 0.5 * sm__len(n[f]);
        sum_area += area[f];
    }
    for (int e = 0; e < 6; e++) {
        /* the two faces sharing edge e are the ones opposite the other two vertices */
        int f1 = -1, f2 = -1;
        for (int v = 0; v < 4; v++)
            if (v != edges[e][0] && v != edges[e][1]) {
                if (f1 < 0)
                    f1 = v;
                else
                    f2 = v;
            }
        {
            double l1 = sm__len(n[f1]), l2 = sm__len(n[f2]), cs;
            cs = (l1 > 0 && l2 > 0) ? -sm__dot(n[f1], n[f2]) / (l1 * l2) : 1.0;
            if (cs > 1) cs = 1;
            if (cs < -1) cs = -1;
            dih[e] = acos(cs) * (180.0 / M_PI);
        }
    }
    sm__sub(p[1], p[0], a);
    sm__sub(p[2], p[0], b);
    sm__sub(p[3], p[0], c);
    sm__cross(b, c, bc);
    sm__cross(c, a, ca);
    sm__cross(a, b, ab);
    vol6 = sm__dot(a, bc);
    if (fabs(vol6) <= 0 || sum_area <= 0) {
        *rr = 0.0;
        return;
    }
    for (int k = 0; k < 3; k++)
        o[k] = (sm__dot(a, a) * bc[k] + sm__dot(b, b) * ca[k] + sm__dot(c, c) * ab[k]) / (2 * vol6);
    {
        double R = sm__len(o), rin = fabs(vol6) / 2.0 / sum_area; /* 3V / A, V = vol6 / 6 */
        *rr = R > 0 ? 3.0 * rin / R : 0.0;
    }
}

typedef struct sm__face {
    uint32_t v[3];
} sm__face;

static int sm__cmp_face(const void *a, const void *b)
{
    const sm__face *x = a, *y = b;
    for (int k = 0; k < 3; k++)
        if (x->v[k] != y->v[k])
            return x->v[k] < y->v[k] ? -1 : 1;
    return 0;
}

static void sm__sort3(uint32_t v[3])
{
    uint32_t t;
    if (v[0] > v[1]) { t = v[0]; v[0] = v[1]; v[1] = t; }
    if (v[1] > v[2]) { t = v[1]; v[1] = v[2]; v[2] = t; }
    if (v[0] > v[1]) { t = v[0]; v[0] = v[1]; v[1] = t; }
}

/* Counts input triangles that are not a boundary face (used by exactly one tet). */
static sm_status sm__missing_faces(const sm_mesh *s, const sm_tetmesh *m, size_t *missing)
{
    static const int fv[4][3] = {{1, 2, 3}, {0, 3, 2}, {0, 1, 3}, {0, 2, 1}};
    size_t nf = 4 * m->ntet, miss = 0;
    sm__face *f = sm_malloc_array(nf ? nf : 1, sizeof *f);
    if (!f)
        return SM_ENOMEM;
    for (size_t t = 0; t < m->ntet; t++)
        for (int k = 0; k < 4; k++) {
            sm__face *x = &f[4 * t + (size_t)k];
            for (int c = 0; c < 3; c++)
                x->v[c] = m->tet[4 * t + (size_t)fv[k][c]];
            sm__sort3(x->v);
        }
    qsort(f, nf, sizeof *f, sm__cmp_face);
    for (size_t t = 0; t < s->nt; t++) {
        sm__face key, *hit;
        size_t lo, hi, uses = 0;
        memcpy(key.v, s->t + 3 * t, sizeof key.v);
        sm__sort3(key.v);
        hit = bsearch(&key, f, nf, sizeof *f, sm__cmp_face);
        if (hit) {
            lo = hi = (size_t)(hit - f);
            while (lo > 0 && sm__cmp_face(&f[lo - 1], &key) == 0)
                lo--;
            while (hi + 1 < nf && sm__cmp_face(&f[hi + 1], &key) == 0)
                hi++;
            uses = hi - lo + 1;
        }
        if (uses != 1)
            miss++;
    }
    sm_free(f);
    *missing = miss;
    return SM_OK;
}

/* Connected (6-neighbour) regions of interior samples that no tet covers: count, and the
 * largest SM_DIAG_MAX_VOIDS with volume, centroid and bounding box. */
static sm_status sm__void_regions(const sm__grid3 *g, const unsigned char *inside,
                                  const uint16_t *cover, sm_diag *d)
{
    const size_t nx = (size_t)g->n[0], ny = (size_t)g->n[1], nz = (size_t)g->n[2];
    const size_t ns = nx * ny * nz;
    uint32_t *parent = NULL, *slot = NULL;
    double (*acc)[10] = NULL; /* count, sum x y z, lo xyz, hi xyz */
    size_t nreg = 0;
    sm_status st = SM_OK;
    d->void_regions = 0;
    d->nvoids = 0;
    if (ns > UINT32_MAX)
        return SM_OK;
    parent = sm_malloc_array(ns, sizeof(uint32_t));
    if (!parent)
        return SM_ENOMEM;
    for (size_t i = 0; i < ns; i++)
        parent[i] = (uint32_t)i;
#define SM__VOID(i) (inside[i] && cover[i] == 0)
    for (size_t z = 0; z < nz; z++)
        for (size_t y = 0; y < ny; y++)
            for (size_t x = 0; x < nx; x++) {
                size_t i = x + nx * (y + ny * z);
                if (!SM__VOID(i))
                    continue;
                if (x > 0 && SM__VOID(i - 1)) {
                    uint32_t a = sm_uf_find(parent, (uint32_t)i), b = sm_uf_find(parent, (uint32_t)(i - 1));
                    if (a != b) parent[a] = b;
                }
                if (y > 0 && SM__VOID(i - nx)) {
                    uint32_t a = sm_uf_find(parent, (uint32_t)i), b = sm_uf_find(parent, (uint32_t)(i - nx));
                    if (a != b) parent[a] = b;
                }
                if (z > 0 && SM__VOID(i - nx * ny)) {
                    uint32_t a = sm_uf_find(parent, (uint32_t)i), b = sm_uf_find(parent, (uint32_t)(i - nx * ny));
                    if (a != b) parent[a] = b;
                }
            }
    slot = sm_malloc_array(ns, sizeof(uint32_t));
    if (!slot) {
        st = SM_ENOMEM;
        goto out;
    }
    for (size_t i = 0; i < ns; i++)
        if (SM__VOID(i) && sm_uf_find(parent, (uint32_t)i) == i)
            slot[i] = (uint32_t)nreg++;
    d->void_regions = nreg;
    if (nreg == 0)
        goto out;
    acc = sm_calloc_array(nreg, sizeof *acc);
    if (!acc) {
        st = SM_ENOMEM;
        goto out;
    }
    for (size_t i = 0; i < ns; i++) {
        double p[3];
        double *a;
        if (!SM__VOID(i))
            continue;
        a = acc[slot[sm_uf_find(parent, (uint32_t)i)]];
        p[0] = g->lo[0] + ((double)(i % nx) + 0.5) * g->h;
        p[1] = g->lo[1] + ((double)((i / nx) % ny) + 0.5) * g->h;
        p[2] = g->lo[2] + ((double)(i / (nx * ny)) + 0.5) * g->h;
        if (a[0] == 0)
            for (int k = 0; k < 3; k++)
                a[4 + k] = a[7 + k] = p[k];
        a[0] += 1;
        for (int k = 0; k < 3; k++) {
            a[1 + k] += p[k];
            a[4 + k] = fmin(a[4 + k], p[k]);
            a[7 + k] = fmax(a[7 + k], p[k]);
        }
    }
#undef SM__VOID
    /* the largest regions, by selection (few) */
    for (size_t k = 0; k < SM_DIAG_MAX_VOIDS && k < nreg; k++) {
        size_t best = SIZE_MAX;
        for (size_t r = 0; r < nreg; r++)
            if (acc[r][0] > 0 && (best == SIZE_MAX || acc[r][0] > acc[best][0]))
                best = r;
        if (best == SIZE_MAX)
            break;
        {
            sm_void_region *v = &d->voids[d->nvoids++];
            double n = acc[best][0];
            v->volume = n * g->h * g->h * g->h;
            for (int c = 0; c < 3; c++) {
                v->centroid[c] = acc[best][1 + c] / n;
                v->lo[c] = acc[best][4 + c] - 0.5 * g->h;
                v->hi[c] = acc[best][7 + c] + 0.5 * g->h;
            }
        }
        acc[best][0] = -1;
    }
out:
    sm_free(parent);
    sm_free(slot);
    sm_free(acc);
    return st;
}

/* Shares of tets whose smallest dihedral is below 1, 5 and 10 degrees and its median, from
 * the per-tet minima tmin (degrees; a flat or inverted tet counts as 0); the smallest angle
 * of the surface triangles. */
static sm_status sm__quality(const sm_mesh *surface, const sm_tetmesh *m, const float *tmin,
                             sm_diag *d)
{
    enum { NB = 18000 }; /* 0.01-degree bins over [0, 180) */
    size_t *bins = sm_calloc_array(NB, sizeof(size_t));
    size_t b1 = 0, b5 = 0, b10 = 0, acc = 0;
    double amin = 180;
    if (!bins)
        return SM_ENOMEM;
    for (size_t t = 0; t < m->ntet; t++) {
        double a = tmin[t] > 0 ? tmin[t] : 0;
        long b = (long)(a * 100.0);
        b1 += a < 1.0;
        b5 += a < 5.0;
        b10 += a < 10.0;
        bins[b < 0 ? 0 : b >= NB ? NB - 1 : b]++;
    }
    d->below_1_deg = m->ntet ? (double)b1 / (double)m->ntet : 0;
    d->below_5_deg = m->ntet ? (double)b5 / (double)m->ntet : 0;
    d->below_10_deg = m->ntet ? (double)b10 / (double)m->ntet : 0;
    d->median_min_dihedral_deg = 0;
    for (size_t b = 0; b < NB && m->ntet; b++) {
        acc += bins[b];
        if (2 * acc >= m->ntet) {
            d->median_min_dihedral_deg = ((double)b + 0.5) / 100.0;
            break;
        }
    }
    sm_free(bins);
    for (size_t t = 0; t < surface->nt; t++) {
        const double *q[3];
        for (int k = 0; k < 3; k++)
            q[k] = surface->v + 3 * (size_t)surface->t[3 * t + (size_t)k];
        for (int k = 0; k < 3; k++) {
            const double *a = q[k], *b = q[(k + 1) % 3], *c = q[(k + 2) % 3];
            double u[3], w[3], cr[3];
            sm_sub3(b, a, u);
            sm_sub3(c, a, w);
            sm_cross3(u, w, cr);
            amin = fmin(amin, atan2(sm_norm3(cr), sm_dot3(u, w)) * 180.0 / M_PI);
        }
    }
    d->surface_min_angle_deg = surface->nt ? amin : 0;
    return SM_OK;
}

/* The samples of grid (lo, h, n) strictly inside the positive tet q (the four exact
 * orientations of the sample against the faces all positive: a sample on a face shared by
 * two tets is in neither, never in both), each counted once into cover (atomically).
 * Row by row (y, z): each face's orientation is affine along the row, so floating point
 * finds the samples that are surely in (counted without exact tests) and surely out
 * (skipped); only the few within the error bound of a face get the exact test. exact != 0
 * tests every sample of the bounding box exactly (the reference the row path must match).
 * Returns the number of samples counted. */
size_t sm_diag_tet_cover(const double *const q[4], const double lo[3], double h, const int n[3],
                         uint16_t *cover, int exact)
{
    /* g_j(s) = orientation with q_j replaced by s = sg[j] * nrm[j] . (s - q[org[j]]) */
    static const int fa[4][3] = {{1, 2, 3}, {0, 2, 3}, {0, 1, 3}, {0, 1, 2}};
    static const double sg[4] = {-1, 1, -1, 1};
    double nrm[4][3], err[4], blo[3], bhi[3], d1 = 0;
    int i0[3], i1[3];
    size_t counted = 0;
    for (int k = 0; k < 3; k++) {
        blo[k] = fmin(fmin(q[0][k], q[1][k]), fmin(q[2][k], q[3][k]));
        bhi[k] = fmax(fmax(q[0][k], q[1][k]), fmax(q[2][k], q[3][k]));
        i0[k] = (int)ceil((blo[k] - lo[k]) / h - 0.5);
        i1[k] = (int)floor((bhi[k] - lo[k]) / h - 0.5);
        if (i0[k] < 0) i0[k] = 0;
        if (i1[k] > n[k] - 1) i1[k] = n[k] - 1;
        d1 += bhi[k] - blo[k] + 4.0 * h;
    }
    for (int j = 0; j < 4; j++) {
        const double *a = q[fa[j][0]], *b = q[fa[j][1]], *c = q[fa[j][2]];
        double u[3], w[3], u1 = 0, w1 = 0;
        sm_sub3(b, a, u);
        sm_sub3(c, a, w);
        sm_cross3(u, w, nrm[j]);
        for (int k = 0; k < 3; k++) {
            nrm[j][k] *= sg[j];
            u1 += fabs(u[k]);
            w1 += fabs(w[k]);
        }
        /* every rounding of the differences, the cross product, the dot product and the
         * row's affine steps is far below this (about 20 eps of the same magnitude) */
        err[j] = 1e-12 * u1 * w1 * d1;
    }
    for (int z = i0[2]; z <= i1[2]; z++)
        for (int y = i0[1]; y <= i1[1]; y++) {
            double s0[3] = {lo[0] + 0.5 * h, lo[1] + (y + 0.5) * h, lo[2] + (z + 0.5) * h};
            double in_lo = i0[0], in_hi = i1[0], may_lo = i0[0], may_hi = i1[0];
            int a0, a1, m0, m1;
            if (!exact) {
                for (int j = 0; j < 4 && may_lo <= may_hi; j++) {
                    const double *o = q[fa[j][0]];
                    double A = nrm[j][0] * (s0[0] - o[0]) + nrm[j][1] * (s0[1] - o[1]) +
                               nrm[j][2] * (s0[2] - o[2]);
                    double B = nrm[j][0] * h, E = err[j];
                    /* A + B x > E: surely positive; A + B x < -E: surely negative */
                    if (B > 0) {
                        in_lo = fmax(in_lo, (E - A) / B);
                        may_lo = fmax(may_lo, (-E - A) / B);
                    } else if (B < 0) {
                        in_hi = fmin(in_hi, (E - A) / B);
                        may_hi = fmin(may_hi, (-E - A) / B);
                    } else {
                        if (!(A > E))
                            in_lo = INFINITY;
                        if (A < -E)
                            may_lo = INFINITY;
                    }
                }
                if (!(may_lo <= may_hi + 1e-6))
                    continue; /* the row misses the tet */
                /* the divisions round by an ulp (sample indices are below 2^13): a millionth
                 * of a sample of slack keeps both ranges on their safe side */
                m0 = (int)fmax((double)i0[0], ceil(may_lo - 1e-6));
                m1 = (int)fmin((double)i1[0], floor(may_hi + 1e-6));
                if (in_lo <= in_hi) {
                    a0 = (int)fmax((double)m0, ceil(fmin(in_lo + 1e-6, (double)i1[0] + 1.0)));
                    a1 = (int)fmin((double)m1, floor(fmax(in_hi - 1e-6, (double)i0[0] - 1.0)));
                } else {
                    a0 = m1 + 1;
                    a1 = m1;
                }
            } else {
                m0 = i0[0];
                m1 = i1[0];
                a0 = m1 + 1;
                a1 = m1;
            }
            for (int x = m0; x <= m1; x++) {
                size_t idx = (size_t)x + (size_t)n[0] * ((size_t)y + (size_t)n[1] * (size_t)z);
                if (x >= a0 && x <= a1) {
                    /* surely inside: the exact test would agree */
#pragma omp atomic
                    cover[idx]++;
                    counted++;
                    continue;
                }
                {
                    double s[3] = {lo[0] + (x + 0.5) * h, s0[1], s0[2]};
                    if (sm_orient3d(s, q[1], q[2], q[3]) > 0 && sm_orient3d(q[0], s, q[2], q[3]) > 0 &&
                        sm_orient3d(q[0], q[1], s, q[3]) > 0 && sm_orient3d(q[0], q[1], q[2], s) > 0) {
#pragma omp atomic
                        cover[idx]++;
                        counted++;
                    }
                }
            }
        }
    return counted;
}

sm_status sm_diag_compute(const sm_mesh *surface, const sm_tetmesh *m, int samples,
                          const sm_progress *p, sm_diag *d, sm_report *r)
{
    sm_status st = SM_OK;
    sm__grid3 g;
    double lo[3], hi[3], ext = 0;
    unsigned char *inside = NULL;
    uint16_t *cover = NULL;
    sm__caps caps = {0};
    size_t ns, nin = 0, nfill = 0, nover = 0, inverted = 0, rr_low = 0;
    double tvol = 0, dmin = 180, dmax = 0, dsum = 0, rrmin = 1e300, rrsum = 0;
    size_t hist[SM_DIAG_HIST_BINS] = {0};
    size_t rrhist[10] = {0};
    size_t tpl[SM_DIAG_MAX_LAYERS] = {0};
    float *tmin = NULL;
    (void)r;

    if (samples < 8)
        samples = 8;
    sm_mesh_bbox(surface, lo, hi);
    for (int k = 0; k < 3; k++)
        if (hi[k] - lo[k] > ext)
            ext = hi[k] - lo[k];
    g.h = ext / samples;
    if (!(g.h > 0))
        return SM_EDEGENERATE;
    for (int k = 0; k < 3; k++) {
        /* a tiny irrational offset keeps sample rows off the vertices of axis-aligned meshes */
        g.n[k] = (int)ceil((hi[k] - lo[k]) / g.h) + 1;
        g.lo[k] = lo[k] - 0.5 * g.h + 1e-7 * M_SQRT2 * g.h * (k + 1);
    }
    ns = (size_t)g.n[0] * (size_t)g.n[1] * (size_t)g.n[2];
    inside = sm_calloc_array(ns, 1);
    cover = sm_calloc_array(ns, sizeof(uint16_t));
    tmin = sm_malloc_array(m->ntet ? m->ntet : 1, sizeof(float));
    if (!inside || !cover || !tmin) {
        st = SM_ENOMEM;
        goto done;
    }
    sm_progress_update(p, "diagnostics", 0.0);
    st = sm__cap_holes(surface, &caps);
    if (st != SM_OK)
        goto done;
    st = caps.capped ? sm__inside_open(&caps, &g, inside)
                     : sm__inside_samples(surface, &g, inside, NULL);
    if (st != SM_OK)
        goto done;
    if (sm_progress_canceled(p)) {
        st = SM_ECANCELED;
        goto done;
    }

#pragma omp parallel for schedule(dynamic, 256) reduction(+ : tvol, inverted, dsum, rrsum, rr_low) \
    reduction(min : dmin, rrmin) reduction(max : dmax)
    for (size_t t = 0; t < m->ntet; t++) {
        const double *q[4];
        double dih[6], rr, det;
        size_t hloc[SM_DIAG_HIST_BINS] = {0};
        for (int k = 0; k < 4; k++)
            q[k] = m->p + 3 * (size_t)m->tet[4 * t + (size_t)k];
        det = sm_det3(q[0], q[1], q[2], q[3]);
        tvol += det / 6.0;
        if (det <= 0)
            inverted++;
        sm__tet_quality(q, dih, &rr);
        tmin[t] = (float)fmin(fmin(fmin(dih[0], dih[1]), fmin(dih[2], dih[3])),
                              fmin(dih[4], dih[5]));
        for (int e = 0; e < 6; e++) {
            int b = (int)(dih[e] / 10.0);
            if (b >= SM_DIAG_HIST_BINS) b = SM_DIAG_HIST_BINS - 1;
            if (b < 0) b = 0;
            hloc[b]++;
            dsum += dih[e];
            if (dih[e] < dmin) dmin = dih[e];
            if (dih[e] > dmax) dmax = dih[e];
        }
        rrsum += rr;
        if (rr < rrmin) rrmin = rr;
        if (rr < 0.1) rr_low++;
        {
            int b = (int)(rr * 10.0);
            if (b > 9) b = 9;
            if (b < 0) b = 0;
#pragma omp atomic
            rrhist[b]++;
        }
        for (int b = 0; b < SM_DIAG_HIST_BINS; b++)
            if (hloc[b]) {
#pragma omp atomic
                hist[b] += hloc[b];
            }
        if (det <= 0)
            continue;
        sm_diag_tet_cover(q, g.lo, g.h, g.n, cover, 0);
    }
    if (sm_progress_canceled(p)) {
        st = SM_ECANCELED;
        goto done;
    }
    for (size_t i = 0; i < ns; i++) {
        if (!inside[i])
            continue;
        nin++;
        nfill += cover[i] >= 1;
        nover += cover[i] >= 2;
    }
    st = sm__void_regions(&g, inside, cover, d);
    if (st != SM_OK)
        goto done;
    for (size_t t = 0; t < m->ntet; t++) {
        int l = m->layer[t];
        if (l >= 0 && l < SM_DIAG_MAX_LAYERS)
            tpl[l]++;
    }
    d->surface_vertices = surface->nv;
    d->surface_triangles = surface->nt;
    d->points = m->np;
    d->tets = m->ntet;
    d->layers = m->nlayers;
    memcpy(d->tets_per_layer, tpl, sizeof tpl);
    d->inverted_tets = inverted;
    /* an open surface encloses no volume of its own: that of the capped surface instead */
    d->surface_volume = sm_mesh_volume(caps.capped ? caps.capped : surface);
    d->boundary_edges = caps.npatch;
    d->tet_volume = tvol;
    d->samples_inside = nin;
    d->sample_spacing = g.h;
    d->fill = nin ? (double)nfill / (double)nin : 0.0;
    d->overlap = nin ? (double)nover / (double)nin : 0.0;
    d->void_share = 1.0 - d->fill;
    /* a sample can be misjudged only if a boundary (surface or tet face) passes within
     * half a cell diagonal of it: bound by the surface's share of such samples */
    d->fill_error_bound = d->surface_volume > 0
                              ? fmin(1.0, sm_mesh_area(surface) * g.h * 0.5 * sqrt(3.0) /
                                              d->surface_volume)
                              : 1.0;
    d->min_dihedral_deg = m->ntet ? dmin : 0;
    d->max_dihedral_deg = m->ntet ? dmax : 0;
    d->mean_dihedral_deg = m->ntet ? dsum / (6.0 * (double)m->ntet) : 0;
    memcpy(d->dihedral_hist, hist, sizeof hist);
    d->min_radius_ratio = m->ntet ? rrmin : 0;
    d->mean_radius_ratio = m->ntet ? rrsum / (double)m->ntet : 0;
    d->radius_ratio_below_01 = rr_low;
    memcpy(d->radius_ratio_hist, rrhist, sizeof rrhist);
    st = sm__quality(surface, m, tmin, d);
    if (st != SM_OK)
        goto done;
    st = sm__missing_faces(surface, m, &d->boundary_faces_missing);
    sm_progress_update(p, "diagnostics", 1.0);
done:
    sm_free(tmin);
    sm__caps_free(&caps);
    sm_free(inside);
    sm_free(cover);
    return st;
}
