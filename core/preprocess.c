/* shellmesh: surface pre-processing (report section 2.1, see preprocess.h): conforming
 * midpoint subdivision (big triangles 1:4, their neighbours 1:2 or 1:3) and Delaunay flips
 * of planar edges. The report words the flip test as "outside the circumscribed sphere";
 * the Delaunay criterion flips when the opposite vertex is inside, i.e. when the two angles
 * opposite the edge add up to more than pi, which is what is done here. */
#include "preprocess.h"
#include "vec3.h"
#include "alloc.h"
#include "edges.h"
#include <math.h>
#include <string.h>

#define PP_MAX_PASSES 1000   /* flip passes per round; planar Delaunay flipping ends far sooner */
#define PP_ANGLE_EPS 1e-9    /* flip only when the opposite angles exceed pi by this: no cycling */

/* Unnormalised normal (twice the area) of triangle (a, b, c). */
static void tri_normal(const sm_mesh *m, uint32_t a, uint32_t b, uint32_t c, double *n)
{
    double u[3], w[3];
    sm_sub3(m->v + 3 * (size_t)b, m->v + 3 * (size_t)a, u);
    sm_sub3(m->v + 3 * (size_t)c, m->v + 3 * (size_t)a, w);
    sm_cross3(u, w, n);
}

/* Angle at vertex c of triangle (a, b, c). */
static double angle_at(const sm_mesh *m, uint32_t a, uint32_t b, uint32_t c)
{
    double u[3], w[3], x[3];
    sm_sub3(m->v + 3 * (size_t)a, m->v + 3 * (size_t)c, u);
    sm_sub3(m->v + 3 * (size_t)b, m->v + 3 * (size_t)c, w);
    sm_cross3(u, w, x);
    return atan2(sqrt(sm_dot3(x, x)), sm_dot3(u, w));
}

/* One round of conforming midpoint subdivision. */
static sm_status split_round(sm_mesh *m, double max_area, sm_preprocess_stats *st)
{
    sm_status s;
    sm__edges e;
    uint32_t *mid = NULL, *nt = NULL;
    size_t nmark = 0, ntri = 0, nv0 = m->nv, red = 0, out = 0;

    s = sm__edges_build(m->t, m->nt, m->nv, &e);
    if (s != SM_OK)
        return s;
    mid = sm_malloc_array(e.ne, sizeof(uint32_t));
    if (!mid) {
        s = SM_ENOMEM;
        goto done;
    }
    for (size_t i = 0; i < e.ne; i++)
        mid[i] = UINT32_MAX;
    for (size_t t = 0; t < m->nt; t++) {
        double n[3];
        tri_normal(m, m->t[3 * t], m->t[3 * t + 1], m->t[3 * t + 2], n);
        if (0.5 * sqrt(sm_dot3(n, n)) <= max_area)
            continue;
        red++;
        for (int k = 0; k < 3; k++)
            mid[e.he_edge[3 * t + (size_t)k]] = 0;
    }
    if (!red)
        goto done;
    for (size_t i = 0; i < e.ne; i++)
        if (mid[i] == 0)
            mid[i] = (uint32_t)(nv0 + nmark++);
    for (size_t t = 0; t < m->nt; t++) {
        size_t c = 1;
        for (int k = 0; k < 3; k++)
            c += mid[e.he_edge[3 * t + (size_t)k]] != UINT32_MAX;
        ntri += c;
    }
    if (nv0 + nmark >= 0x7FFFFFFFu || ntri >= 0x7FFFFFFFu) {
        s = SM_ELIMIT;
        goto done;
    }
    nt = sm_malloc_array(ntri, 3 * sizeof(uint32_t));
    if (!nt) {
        s = SM_ENOMEM;
        goto done;
    }
    for (size_t t = 0; t < m->nt; t++) {
        uint32_t v[3], mk[3];
        int r = 0, cnt = 0;
        for (int k = 0; k < 3; k++) {
            mk[k] = mid[e.he_edge[3 * t + (size_t)k]];
            cnt += mk[k] != UINT32_MAX;
        }
        /* rotate: one split edge -> edge 0; two -> the unsplit one is edge 2 */
        if (cnt == 1)
            r = mk[0] != UINT32_MAX ? 0 : mk[1] != UINT32_MAX ? 1 : 2;
        else if (cnt == 2)
            r = mk[2] == UINT32_MAX ? 0 : mk[0] == UINT32_MAX ? 1 : 2;
        {
            uint32_t v0[3] = {m->t[3 * t], m->t[3 * t + 1], m->t[3 * t + 2]}, m0[3];
            memcpy(m0, mk, sizeof m0);
            for (int k = 0; k < 3; k++) {
                v[k] = v0[(k + r) % 3];
                mk[k] = m0[(k + r) % 3];
            }
        }
#define EMIT(x, y, z)               \
    do {                            \
        nt[3 * out] = (x);          \
        nt[3 * out + 1] = (y);      \
        nt[3 * out + 2] = (z);      \
        out++;                      \
    } while (0)
        if (cnt == 0) {
            EMIT(v[0], v[1], v[2]);
        } else if (cnt == 1) {
            EMIT(v[0], mk[0], v[2]);
            EMIT(mk[0], v[1], v[2]);
        } else if (cnt == 2) {
            EMIT(mk[0], v[1], mk[1]);
            /* quad v0 m0 m1 v2: cut along the shorter diagonal */
            {
                /* midpoint positions are written later: compute them here */
                double d02[3], d1[3], p0[3], p1[3];
                const double *a = m->v + 3 * (size_t)v[0], *b = m->v + 3 * (size_t)v[1],
                             *c = m->v + 3 * (size_t)v[2];
                for (int k = 0; k < 3; k++) {
                    p0[k] = 0.5 * (a[k] + b[k]);   /* m0 */
                    p1[k] = 0.5 * (b[k] + c[k]);   /* m1 */
                    d02[k] = p1[k] - a[k];         /* diagonal v0 - m1 */
                    d1[k] = c[k] - p0[k];          /* diagonal m0 - v2 */
                }
                if (sm_dot3(d02, d02) <= sm_dot3(d1, d1)) {
                    EMIT(v[0], mk[0], mk[1]);
                    EMIT(v[0], mk[1], v[2]);
                } else {
                    EMIT(v[0], mk[0], v[2]);
                    EMIT(mk[0], mk[1], v[2]);
                }
            }
        } else {
            EMIT(v[0], mk[0], mk[2]);
            EMIT(mk[0], v[1], mk[1]);
            EMIT(mk[2], mk[1], v[2]);
            EMIT(mk[0], mk[1], mk[2]);
        }
#undef EMIT
    }
    s = sm_mesh_resize(m, nv0 + nmark, m->nt);
    if (s != SM_OK)
        goto done;
    for (size_t i = 0; i < e.ne; i++) {
        uint32_t h, a, b;
        if (mid[i] == UINT32_MAX)
            continue;
        h = e.he[e.off[i]];
        a = m->t[h];
        b = m->t[h % 3 == 2 ? h - 2 : h + 1];
        for (int k = 0; k < 3; k++)
            m->v[3 * (size_t)mid[i] + (size_t)k] =
                0.5 * (m->v[3 * (size_t)a + (size_t)k] + m->v[3 * (size_t)b + (size_t)k]);
    }
    sm_free(m->t);
    m->t = nt;
    m->nt = ntri;
    nt = NULL;
    st->splits += red;
    st->new_vertices += nmark;
done:
    sm_free(nt);
    sm_free(mid);
    sm__edges_free(&e);
    return s;
}

/* Is (a, b) an edge? Edges of the table are numbered by lower vertex, ascending. */
static int has_edge(const uint32_t *vstart, const uint32_t *hi_of, uint32_t a, uint32_t b)
{
    uint32_t lo = a < b ? a : b, hi = a < b ? b : a, l = vstart[lo], r = vstart[lo + 1];
    while (l < r) {
        uint32_t mid = l + (r - l) / 2;
        if (hi_of[mid] == hi)
            return 1;
        if (hi_of[mid] < hi)
            l = mid + 1;
        else
            r = mid;
    }
    return 0;
}

/* One pass of Delaunay flips on planar edges; no vertex takes part in two flips of a pass,
 * so the edge table stays exact for the checks. Returns flips done, or (size_t)-1 on OOM. */
static size_t flip_pass(sm_mesh *m, double cos_flat)
{
    sm__edges e;
    uint32_t *vstart = NULL, *hi_of = NULL;
    unsigned char *touched = NULL;
    size_t flips = 0;

    if (sm__edges_build(m->t, m->nt, m->nv, &e) != SM_OK)
        return (size_t)-1;
    vstart = sm_calloc_array(m->nv + 1, sizeof(uint32_t));
    hi_of = sm_malloc_array(e.ne ? e.ne : 1, sizeof(uint32_t));
    touched = sm_calloc_array(m->nv, 1);
    if (!vstart || !hi_of || !touched) {
        flips = (size_t)-1;
        goto done;
    }
    for (size_t i = 0; i < e.ne; i++) {
        uint32_t h = e.he[e.off[i]], a = m->t[h], b = m->t[h % 3 == 2 ? h - 2 : h + 1];
        vstart[(a < b ? a : b) + 1]++;
        hi_of[i] = a < b ? b : a;
    }
    for (size_t v = 0; v < m->nv; v++)
        vstart[v + 1] += vstart[v];
    for (size_t i = 0; i < e.ne; i++) {
        uint32_t h1, h2, t1, t2, k1, k2, a, b, c, d;
        double n1[3], n2[3], l1, l2, na[3], nb[3], s[3];
        if (sm__edges_uses(&e, i) != 2)
            continue;
        h1 = e.he[e.off[i]];
        h2 = e.he[e.off[i] + 1];
        t1 = h1 / 3;
        k1 = h1 % 3;
        t2 = h2 / 3;
        k2 = h2 % 3;
        a = m->t[3 * t1 + k1];
        b = m->t[3 * t1 + (k1 + 1) % 3];
        c = m->t[3 * t1 + (k1 + 2) % 3];
        d = m->t[3 * t2 + (k2 + 2) % 3];
        /* consistently oriented neighbours run the edge the other way */
        if (m->t[3 * t2 + k2] != b || m->t[3 * t2 + (k2 + 1) % 3] != a || c == d)
            continue;
        if (touched[a] || touched[b] || touched[c] || touched[d])
            continue;
        tri_normal(m, a, b, c, n1);
        tri_normal(m, b, a, d, n2);
        l1 = sqrt(sm_dot3(n1, n1));
        l2 = sqrt(sm_dot3(n2, n2));
        if (!(l1 > 0 && l2 > 0) || sm_dot3(n1, n2) < cos_flat * l1 * l2)
            continue;
        if (angle_at(m, a, b, c) + angle_at(m, a, b, d) <= M_PI + PP_ANGLE_EPS)
            continue;
        if (has_edge(vstart, hi_of, c, d))
            continue;
        /* the new triangles (c, a, d), (d, b, c) face the same way as the old ones */
        tri_normal(m, c, a, d, na);
        tri_normal(m, d, b, c, nb);
        for (int k = 0; k < 3; k++)
            s[k] = n1[k] / l1 + n2[k] / l2;
        if (!(sm_dot3(na, s) > 1e-12 * (l1 + l2)) || !(sm_dot3(nb, s) > 1e-12 * (l1 + l2)))
            continue;
        m->t[3 * t1] = c, m->t[3 * t1 + 1] = a, m->t[3 * t1 + 2] = d;
        m->t[3 * t2] = d, m->t[3 * t2 + 1] = b, m->t[3 * t2 + 2] = c;
        touched[a] = touched[b] = touched[c] = touched[d] = 1;
        flips++;
    }
done:
    sm_free(vstart);
    sm_free(hi_of);
    sm_free(touched);
    sm__edges_free(&e);
    return flips;
}

static sm_status flip_all(sm_mesh *m, double cos_flat, sm_preprocess_stats *st)
{
    for (int pass = 0; pass < PP_MAX_PASSES; pass++) {
        size_t n = flip_pass(m, cos_flat);
        if (n == (size_t)-1)
            return SM_ENOMEM;
        st->flip_passes++;
        if (n == 0)
            break;
        st->flips += n;
    }
    return SM_OK;
}

sm_status sm_preprocess(sm_mesh *m, const sm_preprocess_opts *o, sm_preprocess_stats *st,
                        sm_report *r)
{
    sm_preprocess_stats local;
    sm_status s;
    const double cos_flat = cos(o->flip_angle);
    if (!st)
        st = &local;
    memset(st, 0, sizeof *st);
    if (o->rounds < 0 || !(o->max_area > 0) || !(o->flip_angle >= 0)) {
        sm_report_error(r, "preprocess: invalid options");
        return SM_EINVAL;
    }
    s = flip_all(m, cos_flat, st);
    for (int i = 0; s == SM_OK && i < o->rounds; i++) {
        size_t before = st->splits;
        s = split_round(m, o->max_area, st);
        if (s == SM_OK)
            s = flip_all(m, cos_flat, st);
        if (st->splits == before)
            break;
    }
    if (s == SM_ENOMEM)
        sm_report_error(r, "preprocess: out of memory");
    else if (s == SM_ELIMIT)
        sm_report_error(r, "preprocess: subdivision would exceed 2^31 vertices or triangles");
    return s;
}
