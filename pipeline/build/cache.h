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
 * the mtime of the record and its blobs to now.
 *
 * The action key. An entry is filed under its action key: the volume's key itself (which
 * holds the baker's version, KP_BAKER_VERSION, and everything else that reaches the bake), or,
 * with a salt (kiln build --cache-salt, kiln.project's cache_salt), SHA-256 over the tag
 * "kiln-ac 2", the salt and the key: another namespace of the same layout, so entries written
 * under one salt are never read under another, as REAPI's Action.salt does. Outputs do not
 * change with the salt (a .kvol names the volume's key, not the action key).
 *
 * The shared cache (remote.h) behind this one: a lookup that misses here (or finds a corrupt
 * entry) asks the remote for ac/<action key>, fetches every blob its record names, checks
 * each against its size, its SHA-256 and verify, and only then lands them here (blobs first,
 * then the record, each atomically) and serves them as a local hit. A record or blob that
 * fails a check is discarded with a warning (the lookup is then KP_CACHE_CORRUPT and the
 * volume bakes), and remembered, so an upload may replace it. A remote that cannot be
 * reached, times out or answers an error is left for the rest of the build (remote.h): a
 * miss, never a failure. With uploads on, a store (and a local hit the remote lacks) is
 * uploaded: blobs the remote lacks first, then the record; an entry the remote already has
 * is never overwritten unless this build found it wrong or incomplete. */
#ifndef KILN_CACHE_H
#define KILN_CACHE_H

#include <stdbool.h>
#include <stdint.h>

#include "formats/error.h"
#include "pipeline/common/hash.h"

typedef struct kp_remote kp_remote;

typedef struct kp_cache {
	char *dir;
	bool salted;            /* kp_cache_set_salt */
	kp_hash salt;
	kp_remote *remote;      /* NULL, or the shared cache behind this one (not owned: the
	                           caller opens and closes it) */
} kp_cache;

/* Creates DIR/ac and DIR/cas as needed. 0, or -1 with err (KF_ERR_IO, KF_ERR_NOMEM; c then
 * holds nothing, kp_cache_close is harmless). No salt, no remote. */
int kp_cache_open(kp_cache *c, const char *dir, kf_error *err);
void kp_cache_close(kp_cache *c);

/* The salt entries are filed under (NULL or "": none). */
void kp_cache_set_salt(kp_cache *c, const char *salt);

/* The action key key's entry is filed under (see above). */
kp_hash kp_cache_action_key(const kp_cache *c, const kp_hash *key);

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

/* Looks up key (filed under its action key; the remote too when there is one and this cache
 * misses); on a hit writes each of the n files names[i] to paths[i] (atomically) and
 * returns KP_CACHE_HIT. Records and blobs are read only when they are regular files (no FIFO
 * can hang a build, no symlink to a device can feed it), and no further than the record
 * states. Every blob must match its hash and pass verify (may be NULL) before any output is
 * written: a miss or a corrupt entry writes nothing. -1 with err on I/O errors writing the
 * outputs or out of memory. On a hit, hashes[i] (hashes may be NULL) gets the SHA-256 of what
 * was written to paths[i] (checked against the record: the build logs it unread). */
int kp_cache_get(const kp_cache *c, const kp_hash *key, const char *const *names,
	const char *const *paths, uint32_t n, kp_cache_verify_fn verify, void *user, kp_hash *hashes,
	kf_error *err);

/* Stores the files paths[i] as names[i] under key (and uploads them when the remote takes
 * uploads: its failures are warnings, never this function's); hashes[i] (hashes may be NULL) gets the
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
