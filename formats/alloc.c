/* alloc.c - checked allocation with a failure-injection hook (alloc.h). */
#include "formats/alloc.h"

#include <errno.h>
#include <stdarg.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>

static _Atomic uint64_t calls;
static _Atomic uint64_t fail_at; /* absolute call number to fail, 0 = none */
static atomic_bool fired;
static _Thread_local size_t last_failed;

/* Counts the call; true when this one is to fail. */
static bool inject(size_t bytes)
{
	uint64_t n = atomic_fetch_add_explicit(&calls, 1, memory_order_relaxed) + 1;
	uint64_t f = atomic_load_explicit(&fail_at, memory_order_relaxed);
	if (f && n == f) {
		atomic_store(&fired, true);
		last_failed = bytes;
		errno = ENOMEM;
		return true;
	}
	return false;
}

static void *failed(size_t bytes)
{
	last_failed = bytes;
	errno = ENOMEM;
	return NULL;
}

void *kf_malloc(size_t bytes)
{
	if (inject(bytes))
		return NULL;
	void *p = malloc(bytes ? bytes : 1);
	return p ? p : failed(bytes);
}

void *kf_calloc(size_t count, size_t size)
{
	size_t bytes;
	if (__builtin_mul_overflow(count, size, &bytes))
		return failed(SIZE_MAX);
	if (inject(bytes))
		return NULL;
	void *p = calloc(count ? count : 1, size ? size : 1);
	return p ? p : failed(bytes);
}

void *kf_realloc(void *p, size_t bytes)
{
	if (inject(bytes))
		return NULL;
	void *q = realloc(p, bytes ? bytes : 1);
	return q ? q : failed(bytes);
}

void *kf_mallocarray(size_t count, size_t size)
{
	size_t bytes;
	if (__builtin_mul_overflow(count, size, &bytes))
		return failed(SIZE_MAX);
	return kf_malloc(bytes);
}

void *kf_reallocarray(void *p, size_t count, size_t size)
{
	size_t bytes;
	if (__builtin_mul_overflow(count, size, &bytes))
		return failed(SIZE_MAX);
	return kf_realloc(p, bytes);
}

char *kf_strdup(const char *s)
{
	size_t n = strlen(s) + 1;
	char *d = kf_malloc(n);
	if (d)
		memcpy(d, s, n);
	return d;
}

void *kf_grow(void *p, size_t elem, uint64_t need, uint64_t *cap)
{
	if (p && need <= *cap)
		return p;
	uint64_t n = *cap ? *cap : 16;
	while (n < need) {
		if (n > UINT64_MAX / 2) {
			n = need;
			break;
		}
		n += n / 2 + 16;
	}
	if (n > SIZE_MAX)
		return failed(SIZE_MAX);
	void *q = kf_reallocarray(p, (size_t)n, elem ? elem : 1);
	if (q)
		*cap = n;
	return q;
}

void *kf_map_pages(size_t bytes)
{
	if (inject(bytes))
		return NULL;
	void *p = mmap(NULL, bytes ? bytes : 1, PROT_READ | PROT_WRITE,
		MAP_PRIVATE | MAP_ANONYMOUS | MAP_POPULATE, -1, 0);
	return p != MAP_FAILED ? p : failed(bytes);
}

void kf_unmap_pages(void *p, size_t bytes)
{
	if (p)
		munmap(p, bytes ? bytes : 1);
}

size_t kf_alloc_last_failed(void) { return last_failed; }

int kf_nomem(kf_error *err, const char *fmt, ...)
{
	if (!err)
		return -1;
	char what[1024];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(what, sizeof what, fmt, ap);
	va_end(ap);
	if (last_failed == SIZE_MAX)
		return kf_fail(err, KF_ERR_NOMEM, "%s: out of memory (the size overflows)", what);
	return kf_fail(err, KF_ERR_NOMEM, "%s: out of memory (allocating %zu bytes)", what,
		last_failed);
}

void kf_alloc_fail_nth(uint64_t n)
{
	atomic_store(&fired, false);
	atomic_store(&fail_at, n ? atomic_load(&calls) + n : 0);
}

uint64_t kf_alloc_calls(void) { return atomic_load(&calls); }

bool kf_alloc_fired(void) { return atomic_load(&fired); }
