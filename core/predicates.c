/* shellmesh: exact orientation predicate: a static-error filter (the bound of Shewchuk's
 * orient3d "A" stage, derived for the expansion below) with a GMP rational fallback. */
#include "predicates.h"
#include <float.h>
#include <gmp.h>
#include <math.h>
#include <stdatomic.h>

static atomic_ulong sm__exact_calls;

unsigned long sm_predicates_exact_calls(void) { return atomic_load(&sm__exact_calls); }

static int sm__orient3d_exact(const double a[3], const double b[3], const double c[3],
                              const double d[3])
{
    mpq_t m[3][3], t, u, det;
    int s;
    atomic_fetch_add(&sm__exact_calls, 1);
    mpq_inits(t, u, det, NULL);
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++) {
            const double *p = i == 0 ? b : i == 1 ? c : d;
            mpq_init(m[i][k]);
            mpq_set_d(m[i][k], p[k]);
            mpq_set_d(t, a[k]);
            mpq_sub(m[i][k], m[i][k], t);
        }
    /* det = m00 (m11 m22 - m12 m21) - m01 (m10 m22 - m12 m20) + m02 (m10 m21 - m11 m20) */
    mpq_set_ui(det, 0, 1);
    mpq_mul(t, m[1][1], m[2][2]);
    mpq_mul(u, m[1][2], m[2][1]);
    mpq_sub(t, t, u);
    mpq_mul(t, t, m[0][0]);
    mpq_add(det, det, t);
    mpq_mul(t, m[1][0], m[2][2]);
    mpq_mul(u, m[1][2], m[2][0]);
    mpq_sub(t, t, u);
    mpq_mul(t, t, m[0][1]);
    mpq_sub(det, det, t);
    mpq_mul(t, m[1][0], m[2][1]);
    mpq_mul(u, m[1][1], m[2][0]);
    mpq_sub(t, t, u);
    mpq_mul(t, t, m[0][2]);
    mpq_add(det, det, t);
    s = mpq_sgn(det);
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++)
            mpq_clear(m[i][k]);
    mpq_clears(t, u, det, NULL);
    return s;
}

int sm_orient3d(const double a[3], const double b[3], const double c[3], const double d[3])
{
    const double eps = DBL_EPSILON * 0.5;
    /* the same expansion as the exact path, on differences rounded once each */
    double bx = b[0] - a[0], by = b[1] - a[1], bz = b[2] - a[2];
    double cx = c[0] - a[0], cy = c[1] - a[1], cz = c[2] - a[2];
    double dx = d[0] - a[0], dy = d[1] - a[1], dz = d[2] - a[2];
    double m1 = cy * dz, m2 = cz * dy, m3 = cx * dz, m4 = cz * dx, m5 = cx * dy, m6 = cy * dx;
    double det = bx * (m1 - m2) - by * (m3 - m4) + bz * (m5 - m6);
    double perm = fabs(bx) * (fabs(m1) + fabs(m2)) + fabs(by) * (fabs(m3) + fabs(m4)) +
                  fabs(bz) * (fabs(m5) + fabs(m6));
    /* Shewchuk's o3derrboundA = (7 + 56 eps) eps covers the rounding of the differences,
     * products and sums of this expansion. */
    double bound = (7.0 + 56.0 * eps) * eps * perm;
    if (det > bound)
        return 1;
    if (-det > bound)
        return -1;
    if (!(perm > 0))
        return 0; /* all differences zero: exactly degenerate */
    if (!isfinite(det))
        return 0;
    return sm__orient3d_exact(a, b, c, d);
}

int sm_segment_crosses_triangle(const double p[3], const double q[3], const double a[3],
                                const double b[3], const double c[3])
{
    int sp = sm_orient3d(a, b, c, p), sq = sm_orient3d(a, b, c, q);
    int s1, s2, s3;
    if (sp == 0 || sq == 0 || sp == sq)
        return 0;
    s1 = sm_orient3d(p, q, a, b);
    s2 = sm_orient3d(p, q, b, c);
    s3 = sm_orient3d(p, q, c, a);
    return s1 != 0 && s1 == s2 && s2 == s3;
}
