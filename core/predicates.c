/* shellmesh: exact orientation predicate: a static-error filter (the bound of Shewchuk's
 * orient3d "A" stage, derived for the expansion below) with a GMP rational fallback. */
#include "predicates.h"
#include <float.h>
#include <gmp.h>
#include <math.h>
#include <stdatomic.h>

static atomic_ulong sm__exact_calls;

unsigned long sm_predicates_exact_calls(void) { return atomic_load(&sm__exact_calls); }

/* Exact sign: every double is M * 2^E with an integer mantissa M (53 bits); all 12 inputs
 * are brought to the smallest E as big integers, so differences, products and sums are
 * exact integer arithmetic (no rationals, no gcd). */
static int sm__orient3d_exact(const double a[3], const double b[3], const double c[3],
                              const double d[3])
{
    const double *pts[4] = {a, b, c, d};
    mpz_t v[4][3], m[3][3], t, u, det;
    int ex[4][3], emin = 0, first = 1, s;
    atomic_fetch_add(&sm__exact_calls, 1);
    for (int i = 0; i < 4; i++)
        for (int k = 0; k < 3; k++) {
            int e = 0;
            double f = frexp(pts[i][k], &e); /* |f| in [0.5, 1) or 0 */
            mpz_init_set_d(v[i][k], ldexp(f, 53)); /* exact: 53-bit integer */
            ex[i][k] = e - 53;
            if (pts[i][k] != 0.0 && (first || ex[i][k] < emin)) {
                emin = ex[i][k];
                first = 0;
            }
        }
    for (int i = 0; i < 4; i++)
        for (int k = 0; k < 3; k++)
            if (mpz_sgn(v[i][k]) != 0)
                mpz_mul_2exp(v[i][k], v[i][k], (mp_bitcnt_t)(ex[i][k] - emin));
    mpz_inits(t, u, det, NULL);
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++) {
            mpz_init(m[i][k]);
            mpz_sub(m[i][k], v[i + 1][k], v[0][k]);
        }
    mpz_mul(t, m[1][1], m[2][2]);
    mpz_submul(t, m[1][2], m[2][1]);
    mpz_mul(det, t, m[0][0]);
    mpz_mul(t, m[1][0], m[2][2]);
    mpz_submul(t, m[1][2], m[2][0]);
    mpz_submul(det, t, m[0][1]);
    mpz_mul(t, m[1][0], m[2][1]);
    mpz_submul(t, m[1][1], m[2][0]);
    mpz_addmul(det, t, m[0][2]);
    s = mpz_sgn(det);
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++)
            mpz_clear(m[i][k]);
    for (int i = 0; i < 4; i++)
        for (int k = 0; k < 3; k++)
            mpz_clear(v[i][k]);
    mpz_clears(t, u, det, NULL);
    return s;
}

static int sm__same(const double *p, const double *q)
{
    return p == q || (p[0] == q[0] && p[1] == q[1] && p[2] == q[2]);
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
    if (sm__same(d, a) || sm__same(d, b) || sm__same(d, c) || sm__same(a, b) || sm__same(a, c) ||
        sm__same(b, c))
        return 0; /* two equal points: exactly degenerate */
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
