/* cache.c - action records and blobs on disk. */
#include "pipeline/build/cache.h"

#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "formats/alloc.h"
#include "formats/atomic_write.h"
#include "formats/read_file.h"
#include "pipeline/build/remote.h"

static int mkdir_p(const char *dir, kf_error *err)
{
	char buf[4096];
	snprintf(buf, sizeof buf, "%s/", dir);
	for (char *p = buf + 1; *p; p++) {
		if (*p != '/')
			continue;
		*p = 0;
		if (mkdir(buf, 0777) != 0 && errno != EEXIST)
			return kf_fail(err, KF_ERR_IO, "%s: cannot create directory: %s", buf, strerror(errno));
		*p = '/';
	}
	return 0;
}

int kp_cache_open(kp_cache *c, const char *dir, kf_error *err)
{
	char p[4096];
	memset(c, 0, sizeof *c);
	c->dir = kf_strdup(dir);
	if (!c->dir)
		return kf_nomem(err, "cache %s: its directory name", dir);
	snprintf(p, sizeof p, "%s/ac", dir);
	int rc = mkdir_p(p, err);
	snprintf(p, sizeof p, "%s/cas", dir);
	if (rc == 0)
		rc = mkdir_p(p, err);
	if (rc != 0)
		kp_cache_close(c);
	return rc;
}

void kp_cache_close(kp_cache *c)
{
	free(c->dir);
	c->dir = NULL;
}

void kp_cache_set_salt(kp_cache *c, const char *salt)
{
	c->salted = salt && *salt;
	if (c->salted)
		c->salt = kp_hash_bytes(salt, strlen(salt));
}

kp_hash kp_cache_action_key(const kp_cache *c, const kp_hash *key)
{
	if (!c->salted)
		return *key;
	kp_hasher h;
	kp_hasher_init(&h);
	kp_hasher_str(&h, "action", "kiln-ac 2");
	kp_hasher_hash(&h, "salt", &c->salt);
	kp_hasher_hash(&h, "key", key);
	return kp_hasher_final(&h);
}

enum { AC_MAX_ENTRIES = 32, AC_MAX_BYTES = 1 << 16 };

typedef struct ac_entry { kp_hash sha; uint64_t size; char name[64]; } ac_entry;

/* Parses the action record of key; returns the entry count, or -1 when malformed or when it
 * names another key (a record moved or copied to another name is not this key's). */
static int parse_ac(char *text, const char *key_hex, ac_entry *out, int cap)
{
	char *save = NULL;
	char *line = strtok_r(text, "\n", &save);
	char want[128];
	snprintf(want, sizeof want, "kiln-ac 2 %s", key_hex);
	if (!line || strcmp(line, want) != 0)
		return -1;
	int n = 0;
	while ((line = strtok_r(NULL, "\n", &save)) != NULL) {
		char hex[65];
		unsigned long long size;
		if (n == cap || sscanf(line, "%64s %llu %63s", hex, &size, out[n].name) != 3 ||
			kp_hash_from_hex(hex, &out[n].sha) != 0)
			return -1;
		out[n].size = size;
		n++;
	}
	return n;
}

/* The record's text for entries ents (malloc'd; NULL when out of memory). */
static char *format_ac(const char *key_hex, const ac_entry *ents, int m, size_t *len)
{
	size_t cap = 64 + (size_t)m * 200;
	char *rec = kf_malloc(cap);
	if (!rec)
		return NULL;
	size_t l = (size_t)snprintf(rec, cap, "kiln-ac 2 %s\n", key_hex);
	for (int j = 0; j < m; j++) {
		char bh[65];
		kp_hash_hex(&ents[j].sha, bh);
		l += (size_t)snprintf(rec + l, cap - l, "%s %llu %s\n", bh, (unsigned long long)ents[j].size,
			ents[j].name);
	}
	*len = l;
	return rec;
}

static void touch(const char *path)
{
	utimensat(AT_FDCWD, path, NULL, 0);
}

static void blob_path(const kp_cache *c, const kp_hash *sha, char *buf, size_t n)
{
	char bh[65];
	kp_hash_hex(sha, bh);
	snprintf(buf, n, "%s/cas/%s", c->dir, bh);
}

/* ---- the remote behind the cache (remote.h) ---- */

/* Uploads the entry akey (record text from ents, blob j's bytes data[j]) when the remote takes
 * uploads and lacks it, or holds it wrong or incomplete (found so by this build). Blobs the
 * remote lacks (or holds wrong) first, then the record, so no reader finds a record whose
 * blobs are not there yet. Failures are the remote's warnings. */
static void upload_entry(const kp_cache *c, const kp_hash *akey, const char *hex,
	const ac_entry *ents, int m, void *const *data)
{
	kp_remote *r = c->remote;
	if (!r || !kp_remote_can_upload(r))
		return;
	if (!kp_remote_is_bad(r, akey) && kp_remote_head(r, "ac", hex) != KP_REMOTE_MISSING)
		return; /* there (never overwritten), or the remote failed */
	for (int j = 0; j < m; j++) {
		char bh[65];
		kp_hash_hex(&ents[j].sha, bh);
		if (!kp_remote_is_bad(r, &ents[j].sha)) {
			int h = kp_remote_head(r, "cas", bh);
			if (h == KP_REMOTE_OK)
				continue;
			if (h != KP_REMOTE_MISSING)
				return;
		}
		if (kp_remote_put(r, "cas", bh, data[j], (size_t)ents[j].size) != KP_REMOTE_OK)
			return;
	}
	size_t len;
	char *rec = format_ac(hex, ents, m, &len);
	if (!rec)
		return; /* out of memory: not uploaded, and nothing else is wrong */
	if (kp_remote_put(r, "ac", hex, rec, len) == KP_REMOTE_OK)
		kp_remote_count_event(r, KP_REMOTE_UPLOADED);
	free(rec);
}

/* Whether local blob path holds exactly size bytes hashing to sha; its bytes in *data then. */
static bool local_blob(const char *path, const kp_hash *sha, uint64_t size, void **data)
{
	size_t got;
	*data = NULL;
	if (kf_read_file_limited(path, (size_t)size, data, &got, NULL) != 0)
		return false;
	kp_hash h = kp_hash_bytes(*data, got);
	if (got == size && kp_hash_eq(&h, sha))
		return true;
	free(*data);
	*data = NULL;
	return false;
}

/* Fetches entry akey from the remote: its record, then every blob it names, each checked
 * (size, SHA-256, verify) before anything is written; then lands the blobs and the record in
 * the local cache, atomically, blobs first. KP_CACHE_HIT (landed), KP_CACHE_MISS (not there,
 * incomplete, or the remote failed: warned by remote.c), KP_CACHE_CORRUPT (a wrong record or
 * blob: warned, discarded, remembered), or -1 with err (out of memory; I/O writing the local
 * cache). */
static int remote_fetch(const kp_cache *c, const kp_hash *akey, const char *hex,
	const char *const *names, uint32_t n, kp_cache_verify_fn verify, void *user, kf_error *err)
{
	kp_remote *r = c->remote;
	if (!kp_remote_can_read(r))
		return KP_CACHE_MISS;
	void *text;
	size_t len;
	int g = kp_remote_get(r, "ac", hex, AC_MAX_BYTES, &text, &len, err);
	if (g < 0)
		return -1;
	if (g == KP_REMOTE_FAILED)
		return KP_CACHE_MISS;
	if (g == KP_REMOTE_MISSING) {
		kp_remote_count_event(r, KP_REMOTE_MISS);
		return KP_CACHE_MISS;
	}
	ac_entry ents[AC_MAX_ENTRIES];
	int m = g == KP_REMOTE_OK ? parse_ac(text, hex, ents, AC_MAX_ENTRIES) : -1;
	free(text);
	/* a record that names every output asked for */
	for (uint32_t i = 0; m >= 0 && i < n; i++) {
		bool found = false;
		for (int j = 0; j < m && !found; j++)
			found = strcmp(ents[j].name, names[i]) == 0;
		if (!found)
			m = -1;
	}
	if (m < 0) {
		kp_remote_warn(r, "ac/%.16s is not a kiln action record of this key (or lacks an "
			"output): discarded; baking it here", hex);
		kp_remote_mark_bad(r, akey);
		kp_remote_count_event(r, KP_REMOTE_BAD);
		return KP_CACHE_CORRUPT;
	}
	void *data[AC_MAX_ENTRIES] = {0};
	bool have_local[AC_MAX_ENTRIES] = {0};
	int res = KP_CACHE_HIT;
	for (int j = 0; j < m && res == KP_CACHE_HIT; j++) {
		char bh[65], bp[4096];
		kp_hash_hex(&ents[j].sha, bh);
		blob_path(c, &ents[j].sha, bp, sizeof bp);
		size_t got = 0;
		if (local_blob(bp, &ents[j].sha, ents[j].size, &data[j]))
			have_local[j] = true; /* the same bytes are here already */
		else {
			g = kp_remote_get(r, "cas", bh, (size_t)ents[j].size, &data[j], &got, err);
			if (g < 0) {
				res = -1;
				break;
			}
			if (g == KP_REMOTE_FAILED) {
				res = KP_CACHE_MISS;
				break;
			}
			if (g == KP_REMOTE_MISSING) {
				/* evicted under its record: a miss, and the entry may be uploaded again */
				kp_remote_mark_bad(r, akey);
				kp_remote_count_event(r, KP_REMOTE_MISS);
				res = KP_CACHE_MISS;
				break;
			}
			kp_hash h = g == KP_REMOTE_OK ? kp_hash_bytes(data[j], got) : (kp_hash){{0}};
			if (g != KP_REMOTE_OK || got != ents[j].size || !kp_hash_eq(&h, &ents[j].sha)) {
				kp_remote_warn(r, "cas/%.16s (%s of ac/%.16s) is %s: discarded; baking it here",
					bh, ents[j].name, hex, g == KP_REMOTE_TOO_BIG || got > ents[j].size ?
					"larger than its record says" : got < ents[j].size ? "shorter than its record "
					"says (truncated)" : "not the blob of its hash");
				kp_remote_mark_bad(r, &ents[j].sha);
				kp_remote_mark_bad(r, akey);
				kp_remote_count_event(r, KP_REMOTE_BAD);
				res = KP_CACHE_CORRUPT;
				break;
			}
		}
		if (verify) {
			int v = verify(user, ents[j].name, data[j], (size_t)ents[j].size, err);
			if (v < 0)
				res = -1;
			else if (v == 0) {
				kp_remote_warn(r, "cas/%.16s (%s of ac/%.16s) is not the output of this key: "
					"discarded; baking it here", bh, ents[j].name, hex);
				kp_remote_mark_bad(r, akey);
				kp_remote_count_event(r, KP_REMOTE_BAD);
				res = KP_CACHE_CORRUPT;
			}
		}
	}
	/* land it: blobs, then the record */
	for (int j = 0; j < m && res == KP_CACHE_HIT; j++) {
		char bp[4096];
		blob_path(c, &ents[j].sha, bp, sizeof bp);
		if (!have_local[j] && kf_write_atomic(bp, data[j], (size_t)ents[j].size, err) != 0)
			res = -1;
	}
	if (res == KP_CACHE_HIT) {
		char *rec = format_ac(hex, ents, m, &len);
		char acp[4096];
		snprintf(acp, sizeof acp, "%s/ac/%s", c->dir, hex);
		if (!rec)
			res = kf_nomem(err, "the cache record of %d files", m);
		else if (kf_write_atomic(acp, rec, len, err) != 0)
			res = -1;
		free(rec);
	}
	if (res == KP_CACHE_HIT)
		kp_remote_count_event(r, KP_REMOTE_HIT);
	for (int j = 0; j < m; j++)
		free(data[j]);
	return res;
}

/* ---- the local cache ---- */

/* kp_cache_get on this cache alone (akey, hex: the action key). On a hit, when the remote
 * takes uploads and offer is set, the entry is offered to it (upload_entry). */
static int local_get(const kp_cache *c, const kp_hash *akey, const char *hex,
	const char *const *names, const char *const *paths, uint32_t n, kp_cache_verify_fn verify,
	void *user, kp_hash *hashes, bool offer, kf_error *err)
{
	char acp[4096];
	snprintf(acp, sizeof acp, "%s/ac/%s", c->dir, hex);
	size_t len;
	void *text;
	kf_error rerr = {0};
	if (kf_read_file_limited(acp, AC_MAX_BYTES, &text, &len, &rerr))
		return rerr.id == KF_ERR_NOMEM ? kf_fail(err, KF_ERR_NOMEM, "%s", rerr.msg) : KP_CACHE_MISS;
	ac_entry ents[AC_MAX_ENTRIES];
	int m = parse_ac(text, hex, ents, AC_MAX_ENTRIES);
	free(text);
	if (m < 0) {
		unlink(acp);
		return KP_CACHE_CORRUPT;
	}
	/* read and verify every blob before writing any output, so a bad entry writes nothing */
	void **blobs = kf_calloc((size_t)n + 1, sizeof *blobs);
	size_t *sizes = blobs ? kf_calloc((size_t)n + 1, sizeof *sizes) : NULL;
	if (!blobs || !sizes) {
		free(blobs);
		free(sizes);
		return kf_nomem(err, "%u cache blobs", n);
	}
	int of_entry[AC_MAX_ENTRIES]; /* the output each entry was read for, -1 none */
	for (int j = 0; j < m; j++)
		of_entry[j] = -1;
	int res = KP_CACHE_HIT;
	for (uint32_t i = 0; i < n && res == KP_CACHE_HIT; i++) {
		int k = -1;
		for (int j = 0; j < m; j++)
			if (strcmp(ents[j].name, names[i]) == 0)
				k = j;
		if (k < 0) {
			res = KP_CACHE_MISS;
			break;
		}
		of_entry[k] = (int)i;
		char bp[4096];
		blob_path(c, &ents[k].sha, bp, sizeof bp);
		/* a regular file, read no further than the size the record states */
		kf_error berr = {0};
		if (kf_read_file_limited(bp, ents[k].size, &blobs[i], &sizes[i], &berr)) {
			if (berr.id == KF_ERR_NOMEM) {
				if (err)
					*err = berr;
				res = -1; /* the entry may be good: kept */
			} else if (berr.id == KF_ERR_LIMIT || berr.id == KF_ERR_CORRUPT) {
				unlink(bp);
				res = KP_CACHE_CORRUPT;
			} else {
				res = KP_CACHE_MISS; /* evicted */
			}
			break;
		}
		kp_hash got = kp_hash_bytes(blobs[i], sizes[i]);
		if (hashes)
			hashes[i] = got;
		if (sizes[i] != ents[k].size || !kp_hash_eq(&got, &ents[k].sha)) {
			unlink(bp); /* the blob is bad */
			res = KP_CACHE_CORRUPT;
		} else if (verify) {
			int v = verify(user, names[i], blobs[i], sizes[i], err);
			if (v < 0)
				res = -1; /* not known: the entry is kept */
			else if (v == 0)
				res = KP_CACHE_CORRUPT; /* a good blob, the wrong one for this key: the record goes */
		}
	}
	if (res == KP_CACHE_CORRUPT)
		unlink(acp);
	int rc = res;
	if (res == KP_CACHE_HIT) {
		for (uint32_t i = 0; i < n; i++) {
			if (kf_write_atomic(paths[i], blobs[i], sizes[i], err) != 0) {
				rc = -1;
				break;
			}
		}
		if (rc == KP_CACHE_HIT) {
			touch(acp);
			for (int j = 0; j < m; j++) {
				char bp[4096];
				blob_path(c, &ents[j].sha, bp, sizeof bp);
				touch(bp);
			}
		}
	}
	/* the remote lacks what this cache has (a new or evicted remote): offered, when every
	 * blob of the record was read (and checked) for an output */
	bool whole = rc == KP_CACHE_HIT && offer && c->remote;
	void *edata[AC_MAX_ENTRIES];
	for (int j = 0; whole && j < m; j++) {
		whole = of_entry[j] >= 0;
		edata[j] = whole ? blobs[of_entry[j]] : NULL;
	}
	if (whole && kp_remote_can_upload(c->remote))
		upload_entry(c, akey, hex, ents, m, edata);
	for (uint32_t i = 0; i < n; i++)
		free(blobs[i]);
	free(blobs);
	free(sizes);
	return rc;
}

int kp_cache_get(const kp_cache *c, const kp_hash *key, const char *const *names,
	const char *const *paths, uint32_t n, kp_cache_verify_fn verify, void *user, kp_hash *hashes,
	kf_error *err)
{
	char hex[65];
	kp_hash akey = kp_cache_action_key(c, key);
	kp_hash_hex(&akey, hex);
	int res = local_get(c, &akey, hex, names, paths, n, verify, user, hashes, true, err);
	if (res < 0 || res == KP_CACHE_HIT || !c->remote)
		return res;
	int rr = remote_fetch(c, &akey, hex, names, n, verify, user, err);
	if (rr < 0)
		return -1;
	if (rr == KP_CACHE_HIT) {
		/* landed here whole: served as any local hit (and never offered back) */
		int again = local_get(c, &akey, hex, names, paths, n, verify, user, hashes, false, err);
		return again == KP_CACHE_HIT || again < 0 ? again : res;
	}
	return rr == KP_CACHE_CORRUPT ? KP_CACHE_CORRUPT : res;
}

int kp_cache_put(const kp_cache *c, const kp_hash *key, const char *const *names,
	const char *const *paths, uint32_t n, kp_hash *hashes, kf_error *err)
{
	if (n > AC_MAX_ENTRIES)
		return kf_fail(err, KF_ERR_INTERNAL, "cache: %u files in one entry, over %d", n,
			AC_MAX_ENTRIES);
	kp_hash akey = kp_cache_action_key(c, key);
	char hex[65];
	kp_hash_hex(&akey, hex);
	ac_entry ents[AC_MAX_ENTRIES];
	void *data[AC_MAX_ENTRIES] = {0};
	bool upload = c->remote && kp_remote_can_upload(c->remote);
	int rc = 0;
	for (uint32_t i = 0; i < n && rc == 0; i++) {
		size_t size;
		if (kf_read_file(paths[i], &data[i], &size, err)) {
			rc = -1;
			break;
		}
		kp_hash h = kp_hash_bytes(data[i], size);
		if (hashes)
			hashes[i] = h;
		ents[i].sha = h;
		ents[i].size = size;
		snprintf(ents[i].name, sizeof ents[i].name, "%s", names[i]);
		char bp[4096];
		blob_path(c, &h, bp, sizeof bp);
		struct stat s;
		/* a blob with the right size under its own hash name is the same blob (verified again
		 * on read) */
		if (stat(bp, &s) == 0 && (uint64_t)s.st_size == size)
			touch(bp);
		else
			rc = kf_write_atomic(bp, data[i], size, err);
		if (!upload) { /* kept only for the upload */
			free(data[i]);
			data[i] = NULL;
		}
	}
	if (rc == 0) {
		size_t len;
		char *rec = format_ac(hex, ents, (int)n, &len);
		char acp[4096];
		snprintf(acp, sizeof acp, "%s/ac/%s", c->dir, hex);
		if (!rec)
			rc = kf_nomem(err, "the cache record of %u files", n);
		else
			rc = kf_write_atomic(acp, rec, len, err);
		free(rec);
	}
	if (rc == 0 && upload)
		upload_entry(c, &akey, hex, ents, (int)n, data);
	for (uint32_t i = 0; i < n; i++)
		free(data[i]);
	return rc;
}

typedef struct gc_file { char *path; int64_t mtime_ns; uint64_t size; } gc_file;

static int cmp_gc(const void *a, const void *b)
{
	const gc_file *x = a, *y = b;
	if (x->mtime_ns != y->mtime_ns)
		return x->mtime_ns < y->mtime_ns ? -1 : 1;
	return strcmp(x->path, y->path);
}

/* Appends dir's regular files; 0, or -1 when out of memory (*files keeps what it holds). */
static int list_dir(const char *dir, gc_file **files, size_t *n, size_t *cap, uint64_t *total)
{
	DIR *d = opendir(dir);
	if (!d)
		return 0;
	struct dirent *de;
	while ((de = readdir(d)) != NULL) {
		if (de->d_name[0] == '.')
			continue;
		char p[4096];
		snprintf(p, sizeof p, "%s/%s", dir, de->d_name);
		struct stat s;
		if (stat(p, &s) != 0 || !S_ISREG(s.st_mode))
			continue;
		if (*n == *cap) {
			size_t ncap = *cap ? *cap * 2 : 1024;
			gc_file *nf = kf_reallocarray(*files, ncap, sizeof **files);
			if (!nf) {
				closedir(d);
				return -1;
			}
			*files = nf;
			*cap = ncap;
		}
		(*files)[*n].path = kf_strdup(p);
		if (!(*files)[*n].path) {
			closedir(d);
			return -1;
		}
		(*files)[*n].mtime_ns = (int64_t)s.st_mtim.tv_sec * 1000000000 + s.st_mtim.tv_nsec;
		(*files)[*n].size = (uint64_t)s.st_size;
		*total += (uint64_t)s.st_size;
		(*n)++;
	}
	closedir(d);
	return 0;
}

int kp_cache_gc(const kp_cache *c, uint64_t max_bytes, kp_cache_gc_stats *st, kf_error *err)
{
	gc_file *files = NULL;
	size_t n = 0, cap = 0;
	uint64_t total = 0;
	char p[4096];
	snprintf(p, sizeof p, "%s/ac", c->dir);
	int lrc = list_dir(p, &files, &n, &cap, &total);
	snprintf(p, sizeof p, "%s/cas", c->dir);
	if (lrc == 0)
		lrc = list_dir(p, &files, &n, &cap, &total);
	memset(st, 0, sizeof *st);
	if (lrc != 0) {
		kf_nomem(err, "cache %s: the list of %zu files", c->dir, n + 1);
		for (size_t i = 0; i < n; i++)
			free(files[i].path);
		free(files);
		return -1;
	}
	if (n)
		qsort(files, n, sizeof *files, cmp_gc);
	st->bytes_before = total;
	/* oldest first: a record and its blobs were touched together, so an entry goes whole */
	for (size_t i = 0; i < n && total > max_bytes; i++) {
		if (unlink(files[i].path) == 0) {
			total -= files[i].size;
			st->files_removed++;
		}
	}
	st->bytes_after = total;
	for (size_t i = 0; i < n; i++)
		free(files[i].path);
	free(files);
	return 0;
}
