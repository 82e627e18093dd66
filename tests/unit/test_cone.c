/* shellmesh: tests of the max-margin inward direction (core/cone.c). */
#include "check.h"
#include "core/cone.h"
#include <math.h>
#include <stdint.h>

static uint64_t rng = 0x9e3779b97f4a7c15ULL;
static double rnd(void)
{
    rng ^= rng << 13;
    rng ^= rng >> 7;
    rng ^= rng << 17;
    return (double)(rng >> 11) / 9007199254740992.0;
}

static void unit(double *v)
{
    double n = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    for (int k = 0; k < 3; k++)
        v[k] /= n;
}

static void test_cone_simple_cases(void)
{
    double one[3] = {0, 0, 1}, d[3];
    double corner[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    double opposite[6] = {1, 0, 0, -1, 0, 0};
    double axes[18] = {1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1};
    CHECK_NEAR(sm_cone_direction(one, 1, d), 1.0, 1e-12);
    CHECK_NEAR(d[2], 1.0, 1e-12);
    CHECK_NEAR(sm_cone_direction(corner, 3, d), 1.0 / sqrt(3.0), 1e-12);
    for (int k = 0; k < 3; k++)
        CHECK_NEAR(d[k], 1.0 / sqrt(3.0), 1e-12);
    CHECK_NEAR(sm_cone_direction(opposite, 2, d), 0.0, 1e-12);
    CHECK_NEAR(sm_cone_direction(axes, 6, d), 0.0, 1e-12);
    CHECK_NEAR(sm_cone_margin(corner, 3, (double[3]){1, 0, 0}), 0.0, 1e-15);
}

/* Normals of a wide saddle star (+-h, +-h, 1): the best direction is the axis. */
static void test_cone_saddle(void)
{
    double m[12], d[3], h = 3;
    for (int i = 0; i < 4; i++) {
        m[3 * i] = (i & 1) ? h : -h;
        m[3 * i + 1] = (i & 2) ? h : -h;
        m[3 * i + 2] = 1;
        unit(m + 3 * i);
    }
    CHECK_NEAR(sm_cone_direction(m, 4, d), 1.0 / sqrt(2 * h * h + 1), 1e-12);
    CHECK_NEAR(d[2], 1.0, 1e-12);
}

/* Random normal sets: the returned margin is the exact margin of the returned direction, no
 * sampled direction does better, and an empty cone (normals on both sides of a plane through
 * the origin, every way) gives 0. */
static void test_cone_random_optimal(void)
{
    for (int trial = 0; trial < 300; trial++) {
        double m[3 * 40], d[3], axis[3], best = -2;
        size_t k = 1 + (size_t)(rnd() * 39);
        double spread = 0.2 + 1.6 * rnd(); /* radians off the axis */
        for (int c = 0; c < 3; c++)
            axis[c] = rnd() - 0.5;
        unit(axis);
        for (size_t f = 0; f < k; f++) {
            for (int c = 0; c < 3; c++)
                m[3 * f + (size_t)c] = axis[c] + tan(spread * rnd()) * (rnd() - 0.5) * 2.0;
            unit(m + 3 * f);
        }
        double got = sm_cone_direction(m, k, d);
        CHECK_NEAR(d[0] * d[0] + d[1] * d[1] + d[2] * d[2], 1.0, 1e-9);
        if (got > 0)
            CHECK_NEAR(got, sm_cone_margin(m, k, d), 1e-12);
        for (int s = 0; s < 4000; s++) {
            double x[3] = {rnd() - 0.5, rnd() - 0.5, rnd() - 0.5};
            unit(x);
            best = fmax(best, sm_cone_margin(m, k, x));
        }
        CHECK(got >= best - 1e-9 || (best <= 0 && got == 0));
        if (!(got >= best - 1e-9 || (best <= 0 && got == 0)))
            fprintf(stderr, "  trial %d k %zu: got %.12g, sampled %.12g\n", trial, k, got, best);
    }
}

TEST_MAIN("cone", {"simple_cases", test_cone_simple_cases}, {"saddle", test_cone_saddle},
          {"random_optimal", test_cone_random_optimal})
