/* statcache.c - stat -> content hash memo. */
#include "pipeline/build/statcache.h"

#include <errno.h>
#include <fcntl.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "formats/alloc.h"
#include "formats/atomic_write.h"
#include "formats/read_file.h"

static void stat_out(const struct stat *s, kp_stat *out)
{
	out->size = (uint64_t)s->st_size;
	out->mtime_ns = (int64_t)s->st_mtim.tv_sec * 1000000000 + s->st_mtim.tv_nsec;
	out->ino = (uint64_t)s->st_ino;
}

int kp_stat_path(const char *path, kp_stat *out)
{
	struct stat s;
	if (stat(path, &s) != 0)
		return -1;
	stat_out(&s, out);
	return 0;
}

typedef struct stat_job {
	const char *const *paths;
	const kp_stat *want;
	kp_stat *out;
	uint8_t *ok;
	uint64_t first, end;
	volatile int *stop;
} stat_job;

static void *stat_slice(void *arg)
{
	stat_job *j = arg;
	int dfd = -1;
	char dir[4096] = "";
	size_t dl = SIZE_MAX;
	for (uint64_t i = j->first; i < j->end; i++) {
		if (j->stop && __atomic_load_n(j->stop, __ATOMIC_RELAXED))
			break;
		const char *p = j->paths[i], *slash = strrchr(p, '/');
		size_t l = slash ? (size_t)(slash - p) : 0;
		if (slash && l < sizeof dir && (l != dl || memcmp(dir, p, l) != 0)) {
			if (dfd >= 0)
				close(dfd);
			memcpy(dir, p, l);
			dir[l] = 0;
			dl = l;
			dfd = open(l ? dir : "/", O_PATH | O_DIRECTORY | O_CLOEXEC);
		}
		struct stat s;
		int r = slash && l == dl && dfd >= 0 ? fstatat(dfd, slash + 1, &s, 0) : stat(p, &s);
		j->ok[i] = r == 0;
		if (r == 0)
			stat_out(&s, &j->out[i]);
		if (j->stop && (r != 0 || (j->want && !kp_stat_eq(&j->out[i], &j->want[i])))) {
			__atomic_store_n(j->stop, 1, __ATOMIC_RELAXED);
			break;
		}
	}
	if (dfd >= 0)
		close(dfd);
	return NULL;
}

void kp_stat_many(const char *const *paths, uint64_t n, const kp_stat *want, kp_stat *out,
	uint8_t *ok, uint32_t threads, volatile int *stop)
{
	memset(ok, 0, n);
	if (threads < 1)
		threads = 1;
	if (threads > 16)
		threads = 16;
	if (n < 4096)
		threads = 1; /* not worth a thread */
	stat_job jobs[16];
	pthread_t th[16];
	bool started[16] = {0};
	for (uint32_t t = 0; t < threads; t++) {
		jobs[t] = (stat_job){paths, want, out, ok, n * t / threads, n * (t + 1) / threads, stop};
		if (t > 0)
			started[t] = pthread_create(&th[t], NULL, stat_slice, &jobs[t]) == 0;
	}
	stat_slice(&jobs[0]);
	for (uint32_t t = 1; t < threads; t++) {
		if (started[t])
			pthread_join(th[t], NULL);
		else
			stat_slice(&jobs[t]); /* no thread: this one does its share */
	}
}

/* The entry of path, added (zeroed) when new; NULL when out of memory (c unchanged). */
static kp_statcache_entry *put(kp_statcache *c, const char *path)
{
	uint32_t i;
	if (kp_strmap_get(&c->by_path, path, &i))
		return &c->e[i];
	if (c->count == c->cap) {
		uint32_t cap = c->cap ? c->cap * 2 : 256;
		kp_statcache_entry *e = kf_reallocarray(c->e, cap, sizeof *c->e);
		if (!e)
			return NULL;
		c->e = e;
		c->cap = cap;
	}
	char *p = kf_strdup(path);
	if (!p)
		return NULL;
	i = c->count;
	if (kp_strmap_put(&c->by_path, path, i) != 0) {
		free(p);
		return NULL;
	}
	c->count++;
	memset(&c->e[i], 0, sizeof c->e[i]);
	c->e[i].path = p;
	return &c->e[i];
}

int kp_statcache_load(kp_statcache *c, const char *file)
{
	memset(c, 0, sizeof *c);
	/* kiln's own file: a regular one, read whole and bounded (1 GiB, ~10 M files) */
	void *data;
	size_t size;
	kf_error rerr = {0};
	if (kf_read_file_limited(file, (size_t)1 << 30, &data, &size, &rerr))
		return rerr.id == KF_ERR_NOMEM ? -1 : 0;
	char *save = NULL;
	for (char *line = strtok_r(data, "\n", &save); line; line = strtok_r(NULL, "\n", &save)) {
		unsigned long long fsize, ino;
		long long mt;
		char hex[65];
		int off = 0;
		if (sscanf(line, "%llu %lld %llu %64s %n", &fsize, &mt, &ino, hex, &off) != 4 || off == 0 ||
			!line[off])
			continue;
		kp_hash h;
		if (kp_hash_from_hex(hex, &h) != 0)
			continue;
		kp_statcache_entry *e = put(c, line + off);
		if (!e) {
			free(data);
			kp_statcache_free(c);
			return -1;
		}
		e->st = (kp_stat){fsize, mt, ino};
		e->hash = h;
	}
	free(data);
	return 0;
}

int kp_statcache_hash(kp_statcache *c, const char *path, kp_hash *out, kp_stat *st, kf_error *err)
{
	kp_stat s;
	if (kp_stat_path(path, &s) != 0)
		return kf_fail(err, KF_ERR_IO, "%s: %s", path, strerror(errno));
	if (st)
		*st = s;
	uint32_t i;
	if (kp_strmap_get(&c->by_path, path, &i) && kp_stat_eq(&c->e[i].st, &s)) {
		*out = c->e[i].hash;
		return 0;
	}
	kp_hash h;
	if (kp_hash_file(path, &h, err) != 0)
		return -1;
	/* a file rewritten within the filesystem's timestamp granularity of our stat would look
	 * unchanged later; re-stat so we remember the stat that belongs to the bytes we read */
	kp_stat s2;
	if (kp_stat_path(path, &s2) != 0 || !kp_stat_eq(&s, &s2))
		s2.mtime_ns = -1; /* never matches: hash again next time */
	kp_statcache_entry *e = put(c, path);
	if (!e)
		return kf_nomem(err, "%s: its stat cache entry", path);
	e->st = s2;
	e->hash = h;
	c->dirty = true;
	*out = h;
	return 0;
}

int kp_statcache_save(const kp_statcache *c, const char *file, kf_error *err)
{
	size_t cap = 4096, len = 0;
	char *buf = kf_malloc(cap);
	if (!buf)
		return kf_nomem(err, "%s: %u entries", file, c->count);
	for (uint32_t i = 0; i < c->count; i++) {
		const kp_statcache_entry *e = &c->e[i];
		size_t need = strlen(e->path) + 140;
		if (len + need > cap) {
			size_t ncap = cap;
			while (len + need > ncap)
				ncap *= 2;
			char *nb = kf_realloc(buf, ncap);
			if (!nb) {
				free(buf);
				return kf_nomem(err, "%s: %u entries", file, c->count);
			}
			buf = nb;
			cap = ncap;
		}
		char hex[65];
		kp_hash_hex(&e->hash, hex);
		len += (size_t)snprintf(buf + len, cap - len, "%llu %lld %llu %s %s\n",
			(unsigned long long)e->st.size, (long long)e->st.mtime_ns,
			(unsigned long long)e->st.ino, hex, e->path);
	}
	int rc = kf_write_atomic(file, buf, len, err);
	free(buf);
	return rc;
}

void kp_statcache_free(kp_statcache *c)
{
	for (uint32_t i = 0; i < c->count; i++)
		free(c->e[i].path);
	free(c->e);
	kp_strmap_free(&c->by_path);
	memset(c, 0, sizeof *c);
}
