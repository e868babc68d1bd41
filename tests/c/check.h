/* Minimal assertion helpers for the C unit tests: each failed check prints where and why. */
#ifndef HGDO_TEST_CHECK_H
#define HGDO_TEST_CHECK_H

#include <math.h>
#include <stdio.h>

#define HGDO_PI_CHECK 3.14159274f

static int check_failures = 0;
static int check_count = 0;

#define CHECK(cond)                                                                            \
    do {                                                                                       \
        check_count++;                                                                         \
        if (!(cond)) {                                                                         \
            check_failures++;                                                                  \
            printf("%s:%d: CHECK failed: %s\n", __FILE__, __LINE__, #cond);                   \
        }                                                                                      \
    } while (0)

/* |actual - expected| <= tol, printing both on failure (NaN always fails). */
#define CHECK_NEAR(actual, expected, tol)                                                      \
    do {                                                                                       \
        float check_a_ = (float)(actual), check_e_ = (float)(expected);                        \
        check_count++;                                                                         \
        if (!(fabsf(check_a_ - check_e_) <= (float)(tol))) {                                   \
            check_failures++;                                                                  \
            printf("%s:%d: %s = %.9g, expected %.9g (tol %.3g)\n", __FILE__, __LINE__,         \
                   #actual, (double)check_a_, (double)check_e_, (double)(tol));                \
        }                                                                                      \
    } while (0)

#define RUN_TEST(fn)                                                                           \
    do {                                                                                       \
        int before_ = check_failures;                                                          \
        fn();                                                                                  \
        printf("%s %s\n", (check_failures == before_) ? "ok  " : "FAIL", #fn);                 \
    } while (0)

static int check_summary(void)
{
    printf("%d checks, %d failed\n", check_count, check_failures);
    return check_failures == 0 ? 0 : 1;
}

#endif
