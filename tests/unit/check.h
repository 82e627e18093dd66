/* shellmesh: a minimal unit-test harness. Each TEST runs in its own forked process, so a
 * crash or leak-check failure in one test cannot hide the others. Assertions print both
 * operands. A test binary prints one line per test and "N passed, N failed" at the end. */
#ifndef SM_CHECK_H
#define SM_CHECK_H
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

static int sm__check_failures;

#define CHECK(cond)                                                                  \
    do {                                                                             \
        if (!(cond)) {                                                               \
            fprintf(stderr, "  %s:%d: CHECK(%s) failed\n", __FILE__, __LINE__, #cond); \
            sm__check_failures++;                                                    \
        }                                                                            \
    } while (0)

#define CHECK_EQ(a, b)                                                               \
    do {                                                                             \
        long long sm__a = (long long)(a), sm__b = (long long)(b);                    \
        if (sm__a != sm__b) {                                                        \
            fprintf(stderr, "  %s:%d: %s == %s failed: %lld vs %lld\n", __FILE__,    \
                    __LINE__, #a, #b, sm__a, sm__b);                                 \
            sm__check_failures++;                                                    \
        }                                                                            \
    } while (0)

#define CHECK_NEAR(a, b, tol)                                                        \
    do {                                                                             \
        double sm__a = (double)(a), sm__b = (double)(b), sm__t = (double)(tol);      \
        if (!(fabs(sm__a - sm__b) <= sm__t)) {                                       \
            fprintf(stderr, "  %s:%d: |%s - %s| <= %g failed: %.9g vs %.9g\n",       \
                    __FILE__, __LINE__, #a, #b, sm__t, sm__a, sm__b);                \
            sm__check_failures++;                                                    \
        }                                                                            \
    } while (0)

#define CHECK_STR(a, b)                                                              \
    do {                                                                             \
        const char *sm__a = (a), *sm__b = (b);                                       \
        if (!sm__a || !sm__b || strcmp(sm__a, sm__b) != 0) {                         \
            fprintf(stderr, "  %s:%d: %s == %s failed: \"%s\" vs \"%s\"\n", __FILE__, \
                    __LINE__, #a, #b, sm__a ? sm__a : "(null)", sm__b ? sm__b : "(null)"); \
            sm__check_failures++;                                                    \
        }                                                                            \
    } while (0)

/* Stop the current test early (e.g. a pointer needed below is NULL). */
#define REQUIRE(cond)                                                                \
    do {                                                                             \
        if (!(cond)) {                                                               \
            fprintf(stderr, "  %s:%d: REQUIRE(%s) failed\n", __FILE__, __LINE__, #cond); \
            exit(1);                                                                 \
        }                                                                            \
    } while (0)

typedef void (*sm_test_fn)(void);
typedef struct sm_test_case {
    const char *name;
    sm_test_fn fn;
} sm_test_case;

/* Directory holding tests/data, overridable with SM_TEST_DATA. */
static inline const char *sm_test_data_dir(void)
{
    const char *d = getenv("SM_TEST_DATA");
    return d ? d : "tests/data";
}

static inline int sm_test_main(const char *suite, const sm_test_case *tests, size_t n,
                               int argc, char **argv)
{
    int passed = 0, failed = 0;
    for (size_t i = 0; i < n; i++) {
        pid_t pid;
        int status = 0;
        if (argc > 1 && strstr(tests[i].name, argv[1]) == NULL)
            continue;
        fflush(stdout);
        fflush(stderr);
        pid = fork();
        if (pid == 0) {
            sm__check_failures = 0;
            tests[i].fn();
            fflush(stdout);
            fflush(stderr);
            exit(sm__check_failures ? 1 : 0);
        }
        if (pid < 0 || waitpid(pid, &status, 0) < 0) {
            printf("FAIL %s.%s (fork)\n", suite, tests[i].name);
            failed++;
            continue;
        }
        if (WIFEXITED(status) && WEXITSTATUS(status) == 0) {
            printf("PASS %s.%s\n", suite, tests[i].name);
            passed++;
        } else {
            if (WIFSIGNALED(status))
                printf("FAIL %s.%s (signal %d)\n", suite, tests[i].name, WTERMSIG(status));
            else
                printf("FAIL %s.%s\n", suite, tests[i].name);
            failed++;
        }
    }
    printf("%d passed, %d failed\n", passed, failed);
    return failed ? 1 : 0;
}

#define TEST_MAIN(suite, ...)                                                        \
    int main(int argc, char **argv)                                                  \
    {                                                                                \
        static const sm_test_case sm__tests[] = {__VA_ARGS__};                       \
        return sm_test_main(suite, sm__tests, sizeof sm__tests / sizeof sm__tests[0], \
                            argc, argv);                                             \
    }
#define T(fn) {#fn, fn}

#endif
