/* shellmesh: sampling a grid built by sm_sdf_build(): trilinear value, interpolated
 * central-difference gradient, containment (see sdf.h for the node layout). */
#include "alloc.h"
#include "sdf.h"
#include <math.h>

void sm_grid_destroy(sm_grid *g)
{
    if (!g)
        return;
    sm_free(g->phi);
    sm_free(g);
}

static double node(const sm_grid *g, int i, int j, int k)
{
    return g->phi[(size_t)i + (size_t)g->nx * ((size_t)j + (size_t)g->ny * (size_t)k)];
}

/* Cell index (lower corner) and fraction along one axis, x clamped onto the node range. An axis
 * with a single node has cell 0 and fraction 0 (and the upper corner aliases the lower). */
static void locate(double x, double origin, double h, int n, int *i0, double *f)
{
    double u = (x - origin) / h;
    int i;
    if (!(u > 0.0))      /* also catches NaN */
        u = 0.0;
    if (u > (double)(n - 1))
        u = (double)(n - 1);
    i = (int)u;
    if (i > n - 2)
        i = n - 2 < 0 ? 0 : n - 2;
    *i0 = i;
    *f = n > 1 ? u - (double)i : 0.0;
}

static int upper(int i, int n)
{
    return i + 1 < n ? i + 1 : i;
}

double sm_grid_value(const sm_grid *g, const double x[3])
{
    int i, j, k, i1, j1, k1;
    double fx, fy, fz, c00, c10, c01, c11;
    locate(x[0], g->origin[0], g->h, g->nx, &i, &fx);
    locate(x[1], g->origin[1], g->h, g->ny, &j, &fy);
    locate(x[2], g->origin[2], g->h, g->nz, &k, &fz);
    i1 = upper(i, g->nx);
    j1 = upper(j, g->ny);
    k1 = upper(k, g->nz);
    c00 = node(g, i, j, k) + fx * (node(g, i1, j, k) - node(g, i, j, k));
    c10 = node(g, i, j1, k) + fx * (node(g, i1, j1, k) - node(g, i, j1, k));
    c01 = node(g, i, j, k1) + fx * (node(g, i1, j, k1) - node(g, i, j, k1));
    c11 = node(g, i, j1, k1) + fx * (node(g, i1, j1, k1) - node(g, i, j1, k1));
    c00 += fy * (c10 - c00);
    c01 += fy * (c11 - c01);
    return c00 + fz * (c01 - c00);
}

/* Central difference of phi along axis a at node (i, j, k); one-sided at the border, 0 on an
 * axis with a single node. */
static double node_diff(const sm_grid *g, int i, int j, int k, int a)
{
    int idx[3] = {i, j, k}, n[3] = {g->nx, g->ny, g->nz}, lo[3], hi[3];
    int m;
    for (m = 0; m < 3; m++) {
        lo[m] = idx[m];
        hi[m] = idx[m];
    }
    if (idx[a] > 0)
        lo[a]--;
    if (idx[a] < n[a] - 1)
        hi[a]++;
    if (hi[a] == lo[a])
        return 0.0;
    return (node(g, hi[0], hi[1], hi[2]) - node(g, lo[0], lo[1], lo[2])) /
           ((double)(hi[a] - lo[a]) * g->h);
}

void sm_grid_gradient(const sm_grid *g, const double x[3], double grad[3])
{
    int i, j, k, c[3][2], a, di, dj, dk;
    double f[3];
    locate(x[0], g->origin[0], g->h, g->nx, &i, &f[0]);
    locate(x[1], g->origin[1], g->h, g->ny, &j, &f[1]);
    locate(x[2], g->origin[2], g->h, g->nz, &k, &f[2]);
    c[0][0] = i;
    c[0][1] = upper(i, g->nx);
    c[1][0] = j;
    c[1][1] = upper(j, g->ny);
    c[2][0] = k;
    c[2][1] = upper(k, g->nz);
    for (a = 0; a < 3; a++)
        grad[a] = 0.0;
    for (dk = 0; dk < 2; dk++)
        for (dj = 0; dj < 2; dj++)
            for (di = 0; di < 2; di++) {
                double w = (di ? f[0] : 1.0 - f[0]) * (dj ? f[1] : 1.0 - f[1]) *
                           (dk ? f[2] : 1.0 - f[2]);
                if (w == 0.0)
                    continue;
                for (a = 0; a < 3; a++)
                    grad[a] += w * node_diff(g, c[0][di], c[1][dj], c[2][dk], a);
            }
}

int sm_grid_contains(const sm_grid *g, const double x[3])
{
    const int n[3] = {g->nx, g->ny, g->nz};
    int a;
    for (a = 0; a < 3; a++) {
        double u = (x[a] - g->origin[a]) / g->h;
        if (!(u >= 0.0 && u <= (double)(n[a] - 1)))
            return 0;
    }
    return 1;
}
