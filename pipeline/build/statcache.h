/* statcache.h - what a file's bytes hash to, remembered by its stat (path, size, mtime_ns,
 * inode), as git's index and ninja's log do: a no-op build must not re-read and re-hash files
 * that did not change (docs/design.md, "What a GI volume's key covers").
 *
 * Persisted as OUT/.kiln/stat, one line per file: "<size> <mtime_ns> <inode> <sha256> <path>".
 * A file whose stat differs is re-hashed, so a touch without an edit costs one read and is
 * still recognised as unchanged content. */
#ifndef KILN_STATCACHE_H
#define KILN_STATCACHE_H

#include <stdbool.h>
#include <stdint.h>

#include "formats/error.h"
#include "pipeline/common/hash.h"
#include "pipeline/common/map.h"

/* The parts of a stat that say "this file was not rewritten". */
typedef struct kp_stat {
	uint64_t size;
	int64_t mtime_ns;
	uint64_t ino;
} kp_stat;

typedef struct kp_statcache_entry {
	char *path;
	kp_stat st;
	kp_hash hash;
} kp_statcache_entry;

typedef struct kp_statcache {
	kp_statcache_entry *e; uint32_t count, cap;
	kp_strmap by_path;  /* path -> index into e */
	bool dirty;         /* set by kp_statcache_hash when it learnt something new */
} kp_statcache;

/* Stats path into *out; 0, or -1 (errno set) when it does not exist or cannot be read. */
int kp_stat_path(const char *path, kp_stat *out);

/* Stats n paths into out[i] (ok[i] 1 when it could be stat'ed, else 0), with up to threads
 * threads over contiguous slices, each path relative to a descriptor of its directory (a run
 * of paths in one directory, as OUT's outputs are listed, costs one path walk, not one a
 * file). With stop (may be NULL): a thread returns once *stop is set, and sets it when a stat
 * differs from want[i] (want may be NULL) or fails; what was not reached then has ok 0. */
void kp_stat_many(const char *const *paths, uint64_t n, const kp_stat *want, kp_stat *out,
	uint8_t *ok, uint32_t threads, volatile int *stop);

/* True when two stats are identical. */
static inline bool kp_stat_eq(const kp_stat *a, const kp_stat *b)
{
	return a->size == b->size && a->mtime_ns == b->mtime_ns && a->ino == b->ino;
}

/* Loads the cache from file (a missing or malformed file gives an empty cache: it only ever
 * saves work). 0, or -1 when out of memory (the cache is then empty; the caller reports it
 * with kf_nomem). */
int kp_statcache_load(kp_statcache *c, const char *file);

/* The SHA-256 of path's bytes: the remembered one when its stat is unchanged, else read and
 * hashed (and remembered). *st (may be NULL) gets the stat. -1 with err when unreadable, or
 * KF_ERR_NOMEM when out of memory (c unchanged). */
int kp_statcache_hash(kp_statcache *c, const char *path, kp_hash *out, kp_stat *st, kf_error *err);

/* Writes the cache to file atomically (nothing written when out of memory: -1, KF_ERR_NOMEM). */
int kp_statcache_save(const kp_statcache *c, const char *file, kf_error *err);

void kp_statcache_free(kp_statcache *c);

#endif
