/* cache.h - the local content-addressed cache of build outputs, laid out as the Bazel HTTP
 * cache is (so it can later be served by, or mirrored to, nginx WebDAV or bazel-remote):
 *   DIR/ac/<key hex>   action record: "kiln-ac 2 <key hex>" (the key it is the record of: a
 *                      record moved to another key's name is refused) then one line per output file,
 *                      "<sha256 hex> <size> <name>" (name: "kvol", "sh0.ktx2", ...)
 *   DIR/cas/<sha256>   the blob's bytes
 * Every write is atomic (temporary, fsync, rename) and the record is written after its blobs,
 * so a build killed at any moment leaves only whole entries. A blob is checked against its
 * name on every read: a corrupted entry is a miss (and is removed), never an output.
 * Least recently used entries go first when the cache is over its size: a hit or a store sets
 * the mtime of the record and its blobs to now. */
#ifndef KILN_CACHE_H
#define KILN_CACHE_H

#include <stdbool.h>
#include <stdint.h>

#include "formats/error.h"
#include "pipeline/common/hash.h"

typedef struct kp_cache {
	char *dir;
} kp_cache;

/* Creates DIR/ac and DIR/cas as needed. 0, or -1 with err (KF_ERR_IO, KF_ERR_NOMEM; c then
 * holds nothing, kp_cache_close is harmless). */
int kp_cache_open(kp_cache *c, const char *dir, kf_error *err);
void kp_cache_close(kp_cache *c);

typedef enum kp_cache_result {
	KP_CACHE_MISS = 0,
	KP_CACHE_HIT = 1,
	KP_CACHE_CORRUPT = 2,  /* an entry existed but a blob failed its hash: removed, a miss */
} kp_cache_result;

/* A check of a blob's content before anything is written (the build's: a .kvol's embedded
 * key is the key asked for): 1 right; 0 wrong, which makes the entry corrupt; -1 with err
 * when the check could not be made (out of memory): kp_cache_get then fails, the entry kept. */
typedef int (*kp_cache_verify_fn)(void *user, const char *name, const void *data, size_t size,
	kf_error *err);

/* Looks up key; on a hit writes each of the n files names[i] to paths[i] (atomically) and
 * returns KP_CACHE_HIT. Records and blobs are read only when they are regular files (no FIFO
 * can hang a build, no symlink to a device can feed it), and no further than the record
 * states. Every blob must match its hash and pass verify (may be NULL) before any output is
 * written: a miss or a corrupt entry writes nothing. -1 with err on I/O errors writing the
 * outputs or out of memory. On a hit, hashes[i] (hashes may be NULL) gets the SHA-256 of what
 * was written to paths[i] (checked against the record: the build logs it unread). */
int kp_cache_get(const kp_cache *c, const kp_hash *key, const char *const *names,
	const char *const *paths, uint32_t n, kp_cache_verify_fn verify, void *user, kp_hash *hashes,
	kf_error *err);

/* Stores the files paths[i] as names[i] under key; hashes[i] (hashes may be NULL) gets the
 * SHA-256 of the bytes it read from paths[i]. 0, or -1 with err (I/O, out of memory); the
 * record is written last, so a failure leaves no entry that names a missing blob. */
int kp_cache_put(const kp_cache *c, const kp_hash *key, const char *const *names,
	const char *const *paths, uint32_t n, kp_hash *hashes, kf_error *err);

typedef struct kp_cache_gc_stats {
	uint64_t bytes_before, bytes_after;
	uint64_t files_removed;
} kp_cache_gc_stats;

/* Removes least recently used records and blobs until the cache holds at most max_bytes
 * (records first lose their blobs' referents: a record whose blob is gone is a miss). 0, or
 * -1 with err when out of memory listing the cache (nothing removed). */
int kp_cache_gc(const kp_cache *c, uint64_t max_bytes, kp_cache_gc_stats *st, kf_error *err);

#endif
