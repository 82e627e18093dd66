/* shellmesh: max-margin direction of a vertex's inward cone as the minimum-norm point of the
 * convex hull of its triangles' inward normals (Gilbert 1966; the simplex step solves every
 * face of the current simplex of at most 4 points, which is exact and cheap at that size). */
#include "cone.h"
#include "vec3.h"
#include <math.h>
#include <string.h>

double sm_cone_margin(const double *m, size_t k, const double d[3])
{
    double mn = INFINITY;
    for (size_t f = 0; f < k; f++)
        mn = fmin(mn, sm_dot3(m + 3 * f, d));
    return mn;
}

/* Minimum-norm point of the affine hull of the n points p (n <= 4) if it lies strictly
 * inside their convex hull: barycentric weights w, point x; returns 0 otherwise. */
static int sm__affine_min(const double p[4][3], int n, double w[4], double x[3])
{
    double e[3][3], g[3][3], b[3], mu[3] = {0, 0, 0};
    int q = n - 1;
    for (int i = 0; i < q; i++)
        sm_sub3(p[i + 1], p[0], e[i]);
    for (int i = 0; i < q; i++) {
        for (int j = 0; j < q; j++)
            g[i][j] = sm_dot3(e[i], e[j]);
        b[i] = -sm_dot3(e[i], p[0]);
    }
    if (q == 1) {
        if (!(g[0][0] > 1e-24))
            return 0;
        mu[0] = b[0] / g[0][0];
    } else if (q == 2) {
        double det = g[0][0] * g[1][1] - g[0][1] * g[1][0];
        if (!(fabs(det) > 1e-24 * (g[0][0] * g[1][1] + 1e-300)))
            return 0;
        mu[0] = (b[0] * g[1][1] - g[0][1] * b[1]) / det;
        mu[1] = (g[0][0] * b[1] - b[0] * g[1][0]) / det;
    } else if (q == 3) {
        double c[3][3], det;
        sm_cross3(g[1], g[2], c[0]);
        sm_cross3(g[2], g[0], c[1]);
        sm_cross3(g[0], g[1], c[2]);
        det = sm_dot3(g[0], c[0]);
        if (!(fabs(det) > 1e-24 * (g[0][0] * g[1][1] * g[2][2] + 1e-300)))
            return 0;
        /* g is symmetric: its inverse is the cofactor matrix (rows c) over det */
        for (int i = 0; i < 3; i++)
            mu[i] = sm_dot3(c[i], b) / det;
    }
    w[0] = 1.0;
    for (int i = 0; i < q; i++) {
        w[i + 1] = mu[i];
        w[0] -= mu[i];
    }
    for (int i = 0; i < n; i++)
        if (!(w[i] > 0))
            return 0;
    memcpy(x, p[0], 3 * sizeof(double));
    for (int i = 0; i < q; i++)
        for (int c = 0; c < 3; c++)
            x[c] += mu[i] * e[i][c];
    return 1;
}

double sm_cone_direction(const double *m, size_t k, double d[3])
{
    double s[4][3], x[3];
    int ns = 1;
    memcpy(s[0], m, 3 * sizeof(double));
    memcpy(x, m, 3 * sizeof(double));
    for (int it = 0; it < 64; it++) {
        double xx = sm_dot3(x, x), best = INFINITY, bw[4] = {1, 0, 0, 0}, bx[3];
        size_t f = 0;
        int bmask = 0;
        if (xx < 1e-24)
            break; /* the origin is in the hull: no inward direction */
        for (size_t j = 0; j < k; j++) {
            double v = sm_dot3(x, m + 3 * j);
            if (v < best) {
                best = v;
                f = j;
            }
        }
        if (xx - best <= 1e-12 * xx)
            break; /* x is the minimum-norm point: no support point is below its plane */
        memcpy(s[ns++], m + 3 * f, 3 * sizeof(double));
        /* the minimum-norm point of the new simplex lies in the relative interior of one of
         * its faces that contains the new point */
        {
            double bn = INFINITY;
            for (int mask = 1; mask < (1 << ns); mask++) {
                double p[4][3], w[4], y[3];
                int n = 0;
                if (!(mask & (1 << (ns - 1))))
                    continue;
                for (int i = 0; i < ns; i++)
                    if (mask & (1 << i))
                        memcpy(p[n++], s[i], 3 * sizeof(double));
                if (n == 1) {
                    w[0] = 1;
                    memcpy(y, p[0], sizeof y);
                } else if (!sm__affine_min(p, n, w, y)) {
                    continue;
                }
                if (sm_dot3(y, y) < bn) {
                    bn = sm_dot3(y, y);
                    bmask = mask;
                    memcpy(bw, w, sizeof bw);
                    memcpy(bx, y, sizeof bx);
                }
            }
            if (!bmask || bn >= xx)
                break; /* no progress (rounding): keep the current point */
            {
                double t[4][3];
                int n = 0;
                for (int i = 0; i < ns; i++)
                    if (bmask & (1 << i))
                        memcpy(t[n++], s[i], 3 * sizeof(double));
                memcpy(s, t, sizeof t);
                ns = n;
            }
            memcpy(x, bx, sizeof x);
            if (ns == 4) {
                /* a full tetrahedron around the minimum: the origin is inside */
                x[0] = x[1] = x[2] = 0;
                break;
            }
        }
    }
    {
        double n = sm_norm3(x);
        if (n < 1e-12) {
            memcpy(d, m, 3 * sizeof(double));
            return 0;
        }
        for (int c = 0; c < 3; c++)
            d[c] = x[c] / n;
        /* the exact margin of the returned direction (>= 0 inside the cone) */
        return fmax(0.0, sm_cone_margin(m, k, d));
    }
}
