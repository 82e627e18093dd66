/* shellmesh: surface and tet mesh containers and basic measures (see mesh.h). */
#include "mesh.h"
#include "alloc.h"
#include "vec3.h"
#include <math.h>
#include <string.h>

sm_status sm_mesh_create(size_t nv, size_t nt, sm_mesh **out)
{
    sm_mesh *m;
    *out = NULL;
    m = sm_calloc_array(1, sizeof *m);
    if (!m)
        return SM_ENOMEM;
    m->v = sm_calloc_array(nv, 3 * sizeof(double));
    m->t = sm_calloc_array(nt, 3 * sizeof(uint32_t));
    if (!m->v || !m->t || nv > SIZE_MAX / 3 || nt > SIZE_MAX / 3) {
        sm_mesh_destroy(m);
        return SM_ENOMEM;
    }
    m->nv = nv;
    m->nt = nt;
    *out = m;
    return SM_OK;
}

void sm_mesh_destroy(sm_mesh *m)
{
    if (!m)
        return;
    sm_free(m->v);
    sm_free(m->t);
    sm_free(m);
}

sm_status sm_mesh_clone(const sm_mesh *m, sm_mesh **out)
{
    sm_status st = sm_mesh_create(m->nv, m->nt, out);
    if (st != SM_OK)
        return st;
    memcpy((*out)->v, m->v, m->nv * 3 * sizeof(double));
    memcpy((*out)->t, m->t, m->nt * 3 * sizeof(uint32_t));
    return SM_OK;
}

sm_status sm_mesh_resize(sm_mesh *m, size_t nv, size_t nt)
{
    double *v = sm_realloc_array(m->v, nv ? nv : 1, 3 * sizeof(double));
    uint32_t *t;
    if (!v)
        return SM_ENOMEM;
    m->v = v;
    t = sm_realloc_array(m->t, nt ? nt : 1, 3 * sizeof(uint32_t));
    if (!t)
        return SM_ENOMEM;
    m->t = t;
    if (nv > m->nv)
        memset(m->v + 3 * m->nv, 0, (nv - m->nv) * 3 * sizeof(double));
    if (nt > m->nt)
        memset(m->t + 3 * m->nt, 0, (nt - m->nt) * 3 * sizeof(uint32_t));
    m->nv = nv;
    m->nt = nt;
    return SM_OK;
}

void sm_mesh_bbox(const sm_mesh *m, double lo[3], double hi[3])
{
    size_t i;
    int k;
    for (k = 0; k < 3; k++)
        lo[k] = hi[k] = m->nv ? m->v[k] : 0.0;
    for (i = 1; i < m->nv; i++)
        for (k = 0; k < 3; k++) {
            double x = m->v[3 * i + (size_t)k];
            if (x < lo[k])
                lo[k] = x;
            if (x > hi[k])
                hi[k] = x;
        }
}

double sm_mesh_volume(const sm_mesh *m)
{
    /* Sum of signed tet volumes against the bbox centre (better conditioned than origin). */
    double lo[3], hi[3], c[3], vol = 0.0;
    size_t i;
    sm_mesh_bbox(m, lo, hi);
    for (int k = 0; k < 3; k++)
        c[k] = 0.5 * (lo[k] + hi[k]);
    for (i = 0; i < m->nt; i++) {
        const uint32_t *t = m->t + 3 * i;
        vol += sm_det3(c, m->v + 3 * (size_t)t[0], m->v + 3 * (size_t)t[1],
                       m->v + 3 * (size_t)t[2]);
    }
    return vol / 6.0;
}

static void sm__cross(const double a[3], const double b[3], double c[3])
{
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}

double sm_mesh_area(const sm_mesh *m)
{
    double area = 0.0;
    for (size_t i = 0; i < m->nt; i++) {
        const double *a = m->v + 3 * (size_t)m->t[3 * i], *b = m->v + 3 * (size_t)m->t[3 * i + 1],
                     *c = m->v + 3 * (size_t)m->t[3 * i + 2];
        double e1[3], e2[3], n[3];
        for (int k = 0; k < 3; k++) {
            e1[k] = b[k] - a[k];
            e2[k] = c[k] - a[k];
        }
        sm__cross(e1, e2, n);
        area += 0.5 * sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    }
    return area;
}

void sm_mesh_vertex_normals(const sm_mesh *m, double *n)
{
    memset(n, 0, m->nv * 3 * sizeof(double));
    for (size_t i = 0; i < m->nt; i++) {
        const uint32_t *t = m->t + 3 * i;
        double fn[3], e1[3], e2[3], len;
        const double *p0 = m->v + 3 * (size_t)t[0], *p1 = m->v + 3 * (size_t)t[1],
                     *p2 = m->v + 3 * (size_t)t[2];
        for (int k = 0; k < 3; k++) {
            e1[k] = p1[k] - p0[k];
            e2[k] = p2[k] - p0[k];
        }
        sm__cross(e1, e2, fn);
        len = sqrt(fn[0] * fn[0] + fn[1] * fn[1] + fn[2] * fn[2]);
        if (len <= 0.0)
            continue;
        for (int c = 0; c < 3; c++) {
            const double *a = m->v + 3 * (size_t)t[c], *b = m->v + 3 * (size_t)t[(c + 1) % 3],
                         *d = m->v + 3 * (size_t)t[(c + 2) % 3];
            double u[3], w[3], lu = 0, lw = 0, dot = 0, ang;
            for (int k = 0; k < 3; k++) {
                u[k] = b[k] - a[k];
                w[k] = d[k] - a[k];
                lu += u[k] * u[k];
                lw += w[k] * w[k];
                dot += u[k] * w[k];
            }
            if (lu <= 0 || lw <= 0)
                continue;
            dot /= sqrt(lu * lw);
            ang = acos(dot < -1 ? -1 : dot > 1 ? 1 : dot);
            for (int k = 0; k < 3; k++)
                n[3 * (size_t)t[c] + (size_t)k] += ang * fn[k] / len;
        }
    }
    for (size_t i = 0; i < m->nv; i++) {
        double *x = n + 3 * i, len = sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
        if (len > 0)
            for (int k = 0; k < 3; k++)
                x[k] /= len;
    }
}

sm_status sm_tetmesh_create(size_t np, size_t ntet, sm_tetmesh **out)
{
    sm_tetmesh *m;
    *out = NULL;
    m = sm_calloc_array(1, sizeof *m);
    if (!m)
        return SM_ENOMEM;
    m->p = sm_calloc_array(np, 3 * sizeof(double));
    m->tet = sm_calloc_array(ntet, 4 * sizeof(uint32_t));
    m->layer = sm_calloc_array(ntet, sizeof(int32_t));
    m->tri = sm_calloc_array(ntet, sizeof(int32_t));
    if (!m->p || !m->tet || !m->layer || !m->tri) {
        sm_tetmesh_destroy(m);
        return SM_ENOMEM;
    }
    m->np = np;
    m->ntet = ntet;
    *out = m;
    return SM_OK;
}

void sm_tetmesh_destroy(sm_tetmesh *m)
{
    if (!m)
        return;
    sm_free(m->p);
    sm_free(m->tet);
    sm_free(m->layer);
    sm_free(m->tri);
    sm_free(m);
}

double sm_det3(const double a[3], const double b[3], const double c[3], const double d[3])
{
    double u[3], v[3], w[3];
    for (int k = 0; k < 3; k++) {
        u[k] = b[k] - a[k];
        v[k] = c[k] - a[k];
        w[k] = d[k] - a[k];
    }
    return u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0]) +
           u[2] * (v[0] * w[1] - v[1] * w[0]);
}

void sm_mesh_face_normals(const sm_mesh *m, double *fn)
{
    for (size_t t = 0; t < m->nt; t++) {
        const uint32_t *tv = m->t + 3 * t;
        double u[3], w[3], *n = fn + 3 * t, len;
        sm_sub3(m->v + 3 * (size_t)tv[1], m->v + 3 * (size_t)tv[0], u);
        sm_sub3(m->v + 3 * (size_t)tv[2], m->v + 3 * (size_t)tv[0], w);
        sm_cross3(u, w, n);
        len = sm_norm3(n);
        for (int k = 0; k < 3; k++)
            n[k] = len > 0 ? n[k] / len : 0.0;
    }
}

void sm_mesh_vertex_triangles(const sm_mesh *m, size_t *off, uint32_t *vt)
{
    memset(off, 0, (m->nv + 1) * sizeof(size_t));
    for (size_t k = 0; k < 3 * m->nt; k++)
        off[m->t[k] + 1]++;
    for (size_t v = 0; v < m->nv; v++)
        off[v + 1] += off[v];
    /* fill through off[v + 1] as a cursor, then shift it back */
    for (size_t k = 0; k < 3 * m->nt; k++)
        vt[off[m->t[k]]++] = (uint32_t)(k / 3);
    for (size_t v = m->nv; v > 0; v--)
        off[v] = off[v - 1];
    off[0] = 0;
}

/* Generalized winding number of q (Jacobson et al. 2013): the solid angles of every
 * triangle over 4 pi (Van Oosterom and Strackee 1983). >= 0.5 is inside an open surface. */
double sm_mesh_winding_number(const sm_mesh *m, const double q[3])
{
    double w = 0;
    for (size_t t = 0; t < m->nt; t++) {
        double a[3], b[3], c[3], la, lb, lc, det, den;
        for (int k = 0; k < 3; k++) {
            a[k] = m->v[3 * (size_t)m->t[3 * t] + (size_t)k] - q[k];
            b[k] = m->v[3 * (size_t)m->t[3 * t + 1] + (size_t)k] - q[k];
            c[k] = m->v[3 * (size_t)m->t[3 * t + 2] + (size_t)k] - q[k];
        }
        la = sm_norm3(a), lb = sm_norm3(b), lc = sm_norm3(c);
        det = a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) +
              a[2] * (b[0] * c[1] - b[1] * c[0]);
        den = la * lb * lc + sm_dot3(a, b) * lc + sm_dot3(a, c) * lb + sm_dot3(b, c) * la;
        w += 2.0 * atan2(det, den);
    }
    return w / (4.0 * M_PI);
}

double sm_tet_max_dihedral_cos(const double a[3], const double b[3], const double c[3],
                               const double d[3])
{
    /* face k is opposite vertex k; the dihedral at the edge between faces i and j is
     * pi minus the angle of their outward normals */
    const double *p[4] = {a, b, c, d};
    static const int fv[4][3] = {{1, 2, 3}, {0, 3, 2}, {0, 1, 3}, {0, 2, 1}};
    double n[4][3], l[4], cmax = -1.0;
    for (int f = 0; f < 4; f++) {
        double u[3], w[3];
        for (int k = 0; k < 3; k++) {
            u[k] = p[fv[f][1]][k] - p[fv[f][0]][k];
            w[k] = p[fv[f][2]][k] - p[fv[f][0]][k];
        }
        n[f][0] = u[1] * w[2] - u[2] * w[1];
        n[f][1] = u[2] * w[0] - u[0] * w[2];
        n[f][2] = u[0] * w[1] - u[1] * w[0];
        l[f] = sqrt(n[f][0] * n[f][0] + n[f][1] * n[f][1] + n[f][2] * n[f][2]);
        if (!(l[f] > 0))
            return 1.0;
    }
    for (int i = 0; i < 4; i++)
        for (int j = i + 1; j < 4; j++) {
            double cs = -(n[i][0] * n[j][0] + n[i][1] * n[j][1] + n[i][2] * n[j][2]) / (l[i] * l[j]);
            cmax = fmax(cmax, cs);
        }
    return cmax > 1 ? 1 : cmax;
}

double sm_tet_min_dihedral(const double a[3], const double b[3], const double c[3],
                           const double d[3])
{
    /* the smallest angle is the one of the largest cosine: one acos, not six */
    return acos(sm_tet_max_dihedral_cos(a, b, c, d)) * (180.0 / M_PI);
}

int sm_tet_flat_or_inverted(const double a[3], const double b[3], const double c[3],
                            const double d[3])
{
    double det = sm_det3(a, b, c, d), l1 = 0, l2 = 0, l3 = 0;
    for (int k = 0; k < 3; k++) {
        l1 += (b[k] - a[k]) * (b[k] - a[k]);
        l2 += (c[k] - a[k]) * (c[k] - a[k]);
        l3 += (d[k] - a[k]) * (d[k] - a[k]);
    }
    return det <= SM_TET_FLAT_REL * sqrt(l1 * l2 * l3);
}
