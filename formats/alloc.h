/* alloc.h - every heap allocation kiln's own code makes goes through these.
 *
 * The policy (pipeline/README.md, "Out of memory"): any allocation may fail. The caller checks the result, frees
 * what it already holds, and returns kf_nomem(err, "what was being allocated"), which fills
 * KF_ERR_NOMEM (exit 6) with that text and the size of the request that failed. Library code
 * never aborts or prints on out of memory, and nothing partial is written: outputs are
 * written atomically, after the work that allocates.
 *
 * count * size products are overflow-checked; an overflow fails like an allocation of
 * SIZE_MAX bytes. Release with free().
 *
 * Tests walk every failure path with kf_alloc_fail_nth: the Nth call from then on (counting
 * every kf_ allocation on every thread, and jansson's, which json.c routes here) returns
 * NULL once. kf_alloc_calls counts the calls so a test knows how many N to try. */
#ifndef KILN_ALLOC_H
#define KILN_ALLOC_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "formats/error.h"

#ifdef __cplusplus
extern "C" {
#endif

void *kf_malloc(size_t bytes);
void *kf_calloc(size_t count, size_t size);
void *kf_realloc(void *p, size_t bytes);              /* p is kept on failure */
void *kf_mallocarray(size_t count, size_t size);
void *kf_reallocarray(void *p, size_t count, size_t size); /* p is kept on failure */
char *kf_strdup(const char *s);                       /* s must not be NULL */
/* Grows p (an array of elem-byte items with capacity *cap) to hold at least need items, by
 * half again at least, and returns it (p itself when it is big enough). NULL on failure,
 * with p still valid and *cap unchanged:
 *     T *q = kf_grow(a, sizeof *a, n + 1, &cap); if (!q) return kf_nomem(err, ...); a = q; */
void *kf_grow(void *p, size_t elem, uint64_t need, uint64_t *cap);

/* Zeroed memory of its own pages, all of them mapped now (one call, not a fault a page: a
 * big buffer that is written whole, such as a file read into memory). Counted and failed
 * like the allocations above; released with kf_unmap_pages(p, bytes), not free(). */
void *kf_map_pages(size_t bytes);
void kf_unmap_pages(void *p, size_t bytes);

/* Fills err with KF_ERR_NOMEM: "<what>: out of memory (allocating N bytes)", N being the
 * size of this thread's last failed request. what is printf-formatted. Returns -1. */
int kf_nomem(kf_error *err, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

/* The size of this thread's last failed request (0 if none). */
size_t kf_alloc_last_failed(void);

/* Test hooks: fail the nth allocation call from now (1 = the next one; 0 = never). */
void kf_alloc_fail_nth(uint64_t n);
/* Allocation calls made since the process started (all threads). */
uint64_t kf_alloc_calls(void);
/* Whether the failure armed by kf_alloc_fail_nth has happened. */
bool kf_alloc_fired(void);

#ifdef __cplusplus
}
#endif
#endif
