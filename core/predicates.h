/* shellmesh: exact geometric predicates on double-precision inputs. A floating-point filter
 * with a forward error bound decides almost every call; when it cannot, the determinant is
 * evaluated exactly: in floating-point expansion arithmetic when the coordinates' magnitudes
 * allow (|x| in [2^-250, 2^250] or 0), else in integers (GMP). The sign is always correct. */
#ifndef SM_PREDICATES_H
#define SM_PREDICATES_H

/* Sign of det(b - a, c - a, d - a): +1, -1 or 0 (exactly). Positive when d lies on the side
 * of plane (a, b, c) that (b - a) x (c - a) points to... note the convention: for a tet with
 * sm_det3 > 0 this returns +1. */
int sm_orient3d(const double a[3], const double b[3], const double c[3], const double d[3]);

/* 1 if the open segment (p, q) crosses the interior of triangle (a, b, c) properly: p and q
 * strictly on opposite sides of its plane and the crossing point strictly inside it. */
int sm_segment_crosses_triangle(const double p[3], const double q[3], const double a[3],
                                const double b[3], const double c[3]);

/* 1 if the closed segment [p, q], not lying in the plane of triangle (a, b, c), meets the
 * closed triangle (its edges and corners included). Exact. A triangle without area: 0. */
int sm_segment_meets_triangle(const double p[3], const double q[3], const double a[3],
                              const double b[3], const double c[3]);

/* The two exact stages on their own (for tests): expansion arithmetic (only exact for
 * coordinates in the range above) and GMP (any finite input). */
int sm_orient3d_expansion(const double a[3], const double b[3], const double c[3],
                          const double d[3]);
int sm_orient3d_gmp(const double a[3], const double b[3], const double c[3], const double d[3]);

/* Number of calls that needed the exact fallback (for statistics and tests). */
unsigned long sm_predicates_exact_calls(void);

#endif
