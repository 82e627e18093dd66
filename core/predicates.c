/* shellmesh: exact orientation predicate: a static-error filter (the bound of Shewchuk's
 * orient3d "A" stage, derived for the expansion below), then an exact stage in
 * floating-point expansion arithmetic (error-free sums and products, Shewchuk 1997) for
 * inputs whose magnitudes keep every partial product a normal double, and exact integer
 * arithmetic in GMP for the rest. */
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
int sm_orient3d_gmp(const double a[3], const double b[3], const double c[3], const double d[3])
{
    const double *pts[4] = {a, b, c, d};
    mpz_t v[4][3], m[3][3], t, u, det;
    int ex[4][3], emin = 0, first = 1, s;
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

/* ---- floating-point expansions: a value held exactly as a sum of doubles, nonoverlapping
 * and in increasing magnitude, zero components dropped (the sign is that of the last). ---- */

static inline void sm__two_sum(double a, double b, double *x, double *y)
{
    double s = a + b, bv = s - a, av = s - bv;
    *x = s;
    *y = (a - av) + (b - bv);
}

static inline void sm__two_diff(double a, double b, double *x, double *y)
{
    double s = a - b, bv = a - s, av = s + bv;
    *x = s;
    *y = (a - av) + (bv - b);
}

/* Veltkamp's split: a = hi + lo, each of at most 26 significant bits. */
static inline void sm__split(double a, double *hi, double *lo)
{
    double c = 134217729.0 * a; /* 2^27 + 1 */
    double big = c - a;
    *hi = c - big;
    *lo = a - *hi;
}

/* Dekker's product: x + y = a * b exactly (no overflow or underflow assumed; needs every
 * product and difference rounded on its own, which -ffp-contract=off in the Makefile keeps:
 * a compiler fusing them into FMAs would break it). */
static inline void sm__two_product(double a, double b, double *x, double *y)
{
    double p = a * b, ahi, alo, bhi, blo, e1, e2, e3;
    sm__split(a, &ahi, &alo);
    sm__split(b, &bhi, &blo);
    e1 = p - ahi * bhi;
    e2 = e1 - alo * bhi;
    e3 = e2 - ahi * blo;
    *x = p;
    *y = alo * blo - e3;
}

/* e += b (Shewchuk's grow-expansion with zero elimination); returns the new length. */
static int sm__grow(double *e, int n, double b)
{
    double q = b;
    int k = 0;
    for (int i = 0; i < n; i++) {
        double x, y;
        sm__two_sum(q, e[i], &x, &y);
        q = x;
        if (y != 0.0)
            e[k++] = y;
    }
    if (q != 0.0)
        e[k++] = q;
    return k;
}

/* The largest expansion of the determinant: 6 terms of 2 x 2 x 2 components, each product
 * of three doubles 4 components, all grown into one: at most 192 + 1 components (a
 * nonoverlapping expansion of doubles in range holds far fewer). */
#define SM__EXP_MAX 200

/* 1 if every nonzero coordinate is within [2^-250, 2^250]: then the differences' parts are
 * multiples of 2^-302 and below 2^251, so every product of three stays a normal double
 * with a normal rounding error, and the expansion stage is exact. */
static int sm__in_range(const double *const pts[4])
{
    for (int i = 0; i < 4; i++)
        for (int k = 0; k < 3; k++) {
            double v = fabs(pts[i][k]);
            if (v != 0.0 && !(v >= 0x1p-250 && v <= 0x1p250))
                return 0;
        }
    return 1;
}

int sm_orient3d_expansion(const double a[3], const double b[3], const double c[3],
                          const double d[3])
{
    /* det = bx (cy dz - cz dy) - by (cx dz - cz dx) + bz (cx dy - cy dx), every difference
     * an exact two-component expansion */
    double u[3][3][2]; /* u[row][axis] = (b|c|d - a)[axis] as hi, lo */
    const double *rows[3] = {b, c, d};
    static const int term[6][4] = {
        /* axis of rows 0, 1, 2 and the sign */
        {0, 1, 2, 1}, {0, 2, 1, -1}, {1, 0, 2, -1}, {1, 2, 0, 1}, {2, 0, 1, 1}, {2, 1, 0, -1}};
    double e[SM__EXP_MAX];
    int n = 0;
    for (int r = 0; r < 3; r++)
        for (int k = 0; k < 3; k++)
            sm__two_diff(rows[r][k], a[k], &u[r][k][0], &u[r][k][1]);
    for (int t = 0; t < 6; t++) {
        const double *x = u[0][term[t][0]], *y = u[1][term[t][1]], *z = u[2][term[t][2]];
        const double sg = term[t][3];
        for (int i = 0; i < 2; i++) {
            if (x[i] == 0.0)
                continue;
            for (int j = 0; j < 2; j++) {
                double p1, p0;
                if (y[j] == 0.0)
                    continue;
                sm__two_product(x[i], y[j], &p1, &p0);
                for (int k = 0; k < 2; k++) {
                    double q1, q0;
                    if (z[k] == 0.0)
                        continue;
                    sm__two_product(p1, z[k], &q1, &q0);
                    n = sm__grow(e, n, sg * q0);
                    n = sm__grow(e, n, sg * q1);
                    if (p0 != 0.0) {
                        sm__two_product(p0, z[k], &q1, &q0);
                        n = sm__grow(e, n, sg * q0);
                        n = sm__grow(e, n, sg * q1);
                    }
                }
            }
        }
    }
    return n == 0 ? 0 : e[n - 1] > 0.0 ? 1 : -1;
}

static int sm__orient3d_exact(const double a[3], const double b[3], const double c[3],
                              const double d[3])
{
    const double *pts[4] = {a, b, c, d};
    atomic_fetch_add(&sm__exact_calls, 1);
    if (sm__in_range(pts))
        return sm_orient3d_expansion(a, b, c, d);
    return sm_orient3d_gmp(a, b, c, d);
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
    if (sm__same(d, a) || sm__same(d, b) || sm__same(d, c) || sm__same(a, b) || sm__same(a, c) ||
        sm__same(b, c))
        return 0; /* two equal points: exactly degenerate */
    /* left: a determinant below the bound, or products that overflowed or underflowed (then
     * the exact stage decides too) */
    for (int k = 0; k < 3; k++)
        if (!isfinite(a[k]) || !isfinite(b[k]) || !isfinite(c[k]) || !isfinite(d[k]))
            return 0; /* no sign for non-finite input */
    return sm__orient3d_exact(a, b, c, d);
}

int sm_segment_meets_triangle(const double p[3], const double q[3], const double a[3],
                              const double b[3], const double c[3])
{
    int sp = sm_orient3d(a, b, c, p), sq = sm_orient3d(a, b, c, q);
    int s1, s2, s3;
    if ((sp == sq && sp != 0) || (sp == 0 && sq == 0))
        return 0;
    s1 = sm_orient3d(p, q, a, b);
    s2 = sm_orient3d(p, q, b, c);
    s3 = sm_orient3d(p, q, c, a);
    if (s1 == 0 && s2 == 0 && s3 == 0)
        return 0;
    return (s1 >= 0 && s2 >= 0 && s3 >= 0) || (s1 <= 0 && s2 <= 0 && s3 <= 0);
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
