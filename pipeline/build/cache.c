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

static void touch(const char *path)
{
	utimensat(AT_FDCWD, path, NULL, 0);
}

int kp_cache_get(const kp_cache *c, const kp_hash *key, const char *const *names,
	const char *const *paths, uint32_t n, kp_cache_verify_fn verify, void *user, kp_hash *hashes,
	kf_error *err)
{
	char hex[65], acp[4096];
	kp_hash_hex(key, hex);
	snprintf(acp, sizeof acp, "%s/ac/%s", c->dir, hex);
	size_t len;
	void *text;
	kf_error rerr = {0};
	if (kf_read_file_limited(acp, 1 << 16, &text, &len, &rerr))
		return rerr.id == KF_ERR_NOMEM ? kf_fail(err, KF_ERR_NOMEM, "%s", rerr.msg) : KP_CACHE_MISS;
	ac_entry ents[32];
	int m = parse_ac(text, hex, ents, 32);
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
		char bh[65], bp[4096];
		kp_hash_hex(&ents[k].sha, bh);
		snprintf(bp, sizeof bp, "%s/cas/%s", c->dir, bh);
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
				char bh[65], bp[4096];
				kp_hash_hex(&ents[j].sha, bh);
				snprintf(bp, sizeof bp, "%s/cas/%s", c->dir, bh);
				touch(bp);
			}
		}
	}
	for (uint32_t i = 0; i < n; i++)
		free(blobs[i]);
	free(blobs);
	free(sizes);
	return rc;
}

int kp_cache_put(const kp_cache *c, const kp_hash *key, const char *const *names,
	const char *const *paths, uint32_t n, kp_hash *hashes, kf_error *err)
{
	size_t cap = 64 + (size_t)n * 200, len = 0;
	char *rec = kf_malloc(cap);
	if (!rec)
		return kf_nomem(err, "the cache record of %u files", n);
	char khex[65];
	kp_hash_hex(key, khex);
	len += (size_t)snprintf(rec, cap, "kiln-ac 2 %s\n", khex);
	for (uint32_t i = 0; i < n; i++) {
		size_t size;
		void *data;
		if (kf_read_file(paths[i], &data, &size, err)) {
			free(rec);
			return -1;
		}
		kp_hash h = kp_hash_bytes(data, size);
		if (hashes)
			hashes[i] = h;
		char bh[65], bp[4096];
		kp_hash_hex(&h, bh);
		snprintf(bp, sizeof bp, "%s/cas/%s", c->dir, bh);
		struct stat s;
		int rc = 0;
		/* a blob with the right size under its own hash name is the same blob (verified again
		 * on read) */
		if (stat(bp, &s) == 0 && (uint64_t)s.st_size == size)
			touch(bp);
		else
			rc = kf_write_atomic(bp, data, size, err);
		free(data);
		if (rc != 0) {
			free(rec);
			return -1;
		}
		len += (size_t)snprintf(rec + len, cap - len, "%s %llu %s\n", bh, (unsigned long long)size,
			names[i]);
	}
	char hex[65], acp[4096];
	kp_hash_hex(key, hex);
	snprintf(acp, sizeof acp, "%s/ac/%s", c->dir, hex);
	int rc = kf_write_atomic(acp, rec, len, err);
	free(rec);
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
