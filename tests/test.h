/* test.h - the assertion helpers every C unit test uses.
 *
 * CHECK records a failure and goes on (so one run shows every broken case); REQUIRE stops the
 * test. A test's main returns test_finish(), which prints "N passed, N failed". */
#ifndef KILN_TEST_H
#define KILN_TEST_H

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int test_passed_, test_failed_;

#define CHECK(cond) do { if (cond) test_passed_++; else { test_failed_++; \
	fprintf(stderr, "%s:%d: CHECK failed: %s\n", __FILE__, __LINE__, #cond); } } while (0)
#define CHECKF(cond, ...) do { if (cond) test_passed_++; else { test_failed_++; \
	fprintf(stderr, "%s:%d: CHECK failed: %s: ", __FILE__, __LINE__, #cond); \
	fprintf(stderr, __VA_ARGS__); fputc('\n', stderr); } } while (0)
#define REQUIRE(cond) do { if (cond) test_passed_++; else { test_failed_++; \
	fprintf(stderr, "%s:%d: REQUIRE failed: %s\n", __FILE__, __LINE__, #cond); \
	exit(test_finish()); } } while (0)
#define CHECK_NEAR(a, b, tol) do { double a_ = (a), b_ = (b); \
	if (fabs(a_ - b_) <= (tol)) test_passed_++; else { test_failed_++; \
	fprintf(stderr, "%s:%d: CHECK_NEAR failed: %s = %.9g, %s = %.9g, tol %.3g\n", \
		__FILE__, __LINE__, #a, a_, #b, b_, (double)(tol)); } } while (0)
#define CHECK_CONTAINS(hay, needle) do { const char *h_ = (hay), *n_ = (needle); \
	if (h_ && strstr(h_, n_)) test_passed_++; else { test_failed_++; \
	fprintf(stderr, "%s:%d: '%s' not in '%s'\n", __FILE__, __LINE__, n_, h_ ? h_ : "(null)"); } } while (0)

static inline int test_finish(void)
{
	printf("%d passed, %d failed\n", test_passed_, test_failed_);
	return test_failed_ ? 1 : 0;
}

/* Path of a file under tests/data (KILN_TEST_DATA), in a static buffer per call slot. */
static inline const char *test_data(const char *rel)
{
	static char buf[8][4096];
	static int slot;
	const char *root = getenv("KILN_TEST_DATA");
	char *b = buf[slot++ & 7];
	snprintf(b, 4096, "%s/%s", root ? root : "tests/data", rel);
	return b;
}

#endif
