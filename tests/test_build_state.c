/* test_build_state.c - the build engine's state, module by module (the scenario scripts cover
 * them only through whole builds):
 *   cache (pipeline/build/cache.h): the record and blob layout against SHA-256 computed here
 *     with OpenSSL's EVP directly, hits byte for byte, misses and corrupt blobs writing
 *     nothing, least-recently-used eviction;
 *   build log (buildlog.h): every record type round-trips, a path with spaces included; a
 *     truncated, foreign or missing log is refused;
 *   stat cache (statcache.h): an unchanged stat is trusted (content swapped under the same
 *     stat is not re-read: the remembered hash comes back), a changed stat re-hashes, a
 *     touch without an edit keeps the hash and marks the cache dirty, save/load round-trips;
 *   lock (lock.h): a second process is refused with KF_ERR_LOCKED, a released or killed
 *     holder frees it. */
#include <fcntl.h>
#include <openssl/evp.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "formats/alloc.h"
#include "formats/read_file.h"
#include "pipeline/build/buildlog.h"
#include "pipeline/build/cache.h"
#include "pipeline/build/lock.h"
#include "pipeline/build/statcache.h"
#include "test.h"
#include "world_fixture.h"

static void sha256_hex(const void *data, size_t n, char hex[65])
{
	unsigned char md[32];
	unsigned int len = 0;
	EVP_Digest(data, n, md, &len, EVP_sha256(), NULL);
	for (int i = 0; i < 32; i++)
		snprintf(hex + 2 * i, 3, "%02x", md[i]);
}

static void write_bytes(const char *path, const void *data, size_t n)
{
	FILE *f = fopen(path, "wb");
	REQUIRE(f && fwrite(data, 1, n, f) == n);
	fclose(f);
}

static bool same_file(const char *path, const void *data, size_t n)
{
	void *got;
	size_t size;
	if (kf_read_file(path, &got, &size, NULL))
		return false;
	bool same = size == n && memcmp(got, data, n) == 0;
	free(got);
	return same;
}

static kp_hash key_of(const char *s)
{
	return kp_hash_bytes(s, strlen(s));
}

static void set_mtime(const char *path, time_t t)
{
	struct timespec ts[2] = {{t, 0}, {t, 0}};
	REQUIRE(utimensat(AT_FDCWD, path, ts, 0) == 0);
}

/* ---- cache ---- */

static int refuse_kvol(void *user, const char *name, const void *data, size_t size, kf_error *err)
{
	(void)user;
	(void)data;
	(void)size;
	(void)err;
	return strcmp(name, "kvol") != 0;
}

static void test_cache(void)
{
	const char *d = fx_tmpdir();
	char dir[256], a[300], b[300], oa[300], ob[300];
	snprintf(dir, sizeof dir, "%s/cache", d);
	snprintf(a, sizeof a, "%s/a.kvol", d);
	snprintf(b, sizeof b, "%s/a.sh0.ktx2", d);
	snprintf(oa, sizeof oa, "%s/out.kvol", d);
	snprintf(ob, sizeof ob, "%s/out.sh0.ktx2", d);
	const char ba[] = "kvol bytes\0with a NUL", bb[] = "ktx2 bytes";
	write_bytes(a, ba, sizeof ba);
	write_bytes(b, bb, sizeof bb - 1);
	kp_cache c;
	kf_error err = {0};
	REQUIRE(kp_cache_open(&c, dir, &err) == 0);
	const char *names[2] = {"kvol", "sh0.ktx2"}, *in[2] = {a, b}, *out[2] = {oa, ob};
	kp_hash k = key_of("volume key 1");
	CHECK(kp_cache_put(&c, &k, names, in, 2, NULL, &err) == 0);

	/* the layout: the record names each blob by its SHA-256 and size */
	char khex[65], ha[65], hb[65], path[600];
	kp_hash_hex(&k, khex);
	sha256_hex(ba, sizeof ba, ha);
	sha256_hex(bb, sizeof bb - 1, hb);
	snprintf(path, sizeof path, "%s/ac/%s", dir, khex);
	void *rec;
	size_t rn;
	REQUIRE(kf_read_file(path, &rec, &rn, &err) == 0);
	char want[400];
	snprintf(want, sizeof want, "%s %zu kvol\n", ha, sizeof ba);
	CHECKF(strstr(rec, want) != NULL, "record lacks \"%s\":\n%s", want, (char *)rec);
	snprintf(want, sizeof want, "%s %zu sh0.ktx2\n", hb, sizeof bb - 1);
	CHECKF(strstr(rec, want) != NULL, "record lacks \"%s\":\n%s", want, (char *)rec);
	snprintf(want, sizeof want, "kiln-ac 2 %s\n", khex); /* the record names its own key */
	CHECK(strncmp(rec, want, strlen(want)) == 0);
	free(rec);
	snprintf(path, sizeof path, "%s/cas/%s", dir, ha);
	CHECK(same_file(path, ba, sizeof ba));

	/* a hit writes the bytes; a miss writes nothing */
	CHECK(kp_cache_get(&c, &k, names, out, 2, NULL, NULL, NULL, &err) == KP_CACHE_HIT);
	CHECK(same_file(oa, ba, sizeof ba) && same_file(ob, bb, sizeof bb - 1));
	unlink(oa);
	unlink(ob);
	kp_hash other = key_of("volume key 2");
	CHECK(kp_cache_get(&c, &other, names, out, 2, NULL, NULL, NULL, &err) == KP_CACHE_MISS);
	CHECK(access(oa, F_OK) != 0 && access(ob, F_OK) != 0);
	/* a name the record does not hold is a miss too */
	const char *names3[3] = {"kvol", "sh0.ktx2", "sh1.ktx2"}, *out3[3] = {oa, ob, a};
	CHECK(kp_cache_get(&c, &k, names3, out3, 3, NULL, NULL, NULL, &err) == KP_CACHE_MISS);
	CHECK(access(oa, F_OK) != 0);

	/* a record moved under another key's name is not that key's: refused and removed */
	{
		kp_hash k2 = key_of("volume key 2");
		char k2hex[65], p1[600], p2[600];
		kp_hash_hex(&k2, k2hex);
		snprintf(p1, sizeof p1, "%s/ac/%s", dir, khex);
		snprintf(p2, sizeof p2, "%s/ac/%s", dir, k2hex);
		void *r1;
		size_t n1;
		REQUIRE(kf_read_file(p1, &r1, &n1, &err) == 0);
		write_bytes(p2, r1, n1);
		free(r1);
		CHECK(kp_cache_get(&c, &k2, names, out, 2, NULL, NULL, NULL, &err) == KP_CACHE_CORRUPT);
		CHECK(access(oa, F_OK) != 0 && access(p2, F_OK) != 0);
		CHECK(kp_cache_get(&c, &k, names, out, 2, NULL, NULL, NULL, &err) == KP_CACHE_HIT); /* the right one stays */
		unlink(oa);
		unlink(ob);
	}
	/* the caller's check of the content (the build's: the .kvol's own key) can refuse it */
	CHECK(kp_cache_get(&c, &k, names, out, 2, refuse_kvol, NULL, NULL, &err) == KP_CACHE_CORRUPT);
	CHECK(access(oa, F_OK) != 0 && access(ob, F_OK) != 0);
	CHECK(kp_cache_put(&c, &k, names, in, 2, NULL, &err) == 0);
	/* a record that is a FIFO or a symlink, a blob that is a symlink to /dev/zero: refused at
	 * once, nothing read without bound, nothing written */
	{
		kp_hash kf = key_of("fifo key");
		char kfhex[65], pf[600];
		kp_hash_hex(&kf, kfhex);
		snprintf(pf, sizeof pf, "%s/ac/%s", dir, kfhex);
		REQUIRE(mkfifo(pf, 0644) == 0);
		CHECK(kp_cache_get(&c, &kf, names, out, 2, NULL, NULL, NULL, &err) == KP_CACHE_MISS);
		unlink(pf);
		char target[600];
		snprintf(target, sizeof target, "%s/ac/%s", dir, khex);
		REQUIRE(symlink(target, pf) == 0);
		CHECK(kp_cache_get(&c, &kf, names, out, 2, NULL, NULL, NULL, &err) == KP_CACHE_MISS);
		unlink(pf);
		snprintf(path, sizeof path, "%s/cas/%s", dir, ha);
		unlink(path);
		REQUIRE(symlink("/dev/zero", path) == 0);
		CHECK(kp_cache_get(&c, &k, names, out, 2, NULL, NULL, NULL, &err) == KP_CACHE_CORRUPT);
		CHECK(access(oa, F_OK) != 0 && access(ob, F_OK) != 0);
		unlink(path);
		CHECK(kp_cache_put(&c, &k, names, in, 2, NULL, &err) == 0);
		CHECK(kp_cache_get(&c, &k, names, out, 2, NULL, NULL, NULL, &err) == KP_CACHE_HIT);
		unlink(oa);
		unlink(ob);
	}

	/* a blob that no longer matches its name: corrupt, nothing written, the record gone */
	snprintf(path, sizeof path, "%s/cas/%s", dir, hb);
	chmod(path, 0644);
	char bad[sizeof bb];
	memcpy(bad, bb, sizeof bb);
	bad[0] ^= 1;
	write_bytes(path, bad, sizeof bb - 1);
	CHECK(kp_cache_get(&c, &k, names, out, 2, NULL, NULL, NULL, &err) == KP_CACHE_CORRUPT);
	CHECK(access(oa, F_OK) != 0 && access(ob, F_OK) != 0);
	CHECK(kp_cache_get(&c, &k, names, out, 2, NULL, NULL, NULL, &err) == KP_CACHE_MISS);

	/* least recently used first: three entries of one 1000-byte blob each, made at t = 1000,
	 * 2000, 3000; a hit on the oldest makes it the newest; a budget of two blobs and their
	 * records drops the one used longest ago */
	char blob[3][1000];
	kp_hash keys[3];
	char bp[3][300];
	for (int i = 0; i < 3; i++) {
		memset(blob[i], 'a' + i, sizeof blob[i]);
		snprintf(bp[i], sizeof bp[i], "%s/blob%d", d, i);
		write_bytes(bp[i], blob[i], sizeof blob[i]);
		char ks[32];
		snprintf(ks, sizeof ks, "lru %d", i);
		keys[i] = key_of(ks);
		const char *nm[1] = {"kvol"}, *ip[1] = {bp[i]};
		REQUIRE(kp_cache_put(&c, &keys[i], nm, ip, 1, NULL, &err) == 0);
		char h[65], kh[65];
		sha256_hex(blob[i], sizeof blob[i], h);
		kp_hash_hex(&keys[i], kh);
		snprintf(path, sizeof path, "%s/cas/%s", dir, h);
		set_mtime(path, 1000 * (i + 1));
		snprintf(path, sizeof path, "%s/ac/%s", dir, kh);
		set_mtime(path, 1000 * (i + 1));
	}
	const char *nm[1] = {"kvol"}, *op[1] = {oa};
	CHECK(kp_cache_get(&c, &keys[0], nm, op, 1, NULL, NULL, NULL, &err) == KP_CACHE_HIT); /* now the newest */
	unlink(oa);
	kp_cache_gc_stats gs;
	CHECK(kp_cache_gc(&c, 2 * 1000 + 2 * 200, &gs, &err) == 0);
	CHECKF(gs.bytes_after <= 2400 && gs.bytes_after < gs.bytes_before && gs.files_removed >= 1,
		"gc: %llu -> %llu bytes, %llu files", (unsigned long long)gs.bytes_before,
		(unsigned long long)gs.bytes_after, (unsigned long long)gs.files_removed);
	CHECK(kp_cache_get(&c, &keys[1], nm, op, 1, NULL, NULL, NULL, &err) == KP_CACHE_MISS);  /* used longest ago */
	CHECK(kp_cache_get(&c, &keys[0], nm, op, 1, NULL, NULL, NULL, &err) == KP_CACHE_HIT);
	CHECK(same_file(oa, blob[0], sizeof blob[0]));
	CHECK(kp_cache_get(&c, &keys[2], nm, op, 1, NULL, NULL, NULL, &err) == KP_CACHE_HIT);
	CHECK(same_file(oa, blob[2], sizeof blob[2]));
	kp_cache_close(&c);
}

/* ---- build log ---- */

static void test_buildlog(void)
{
	const char *d = fx_tmpdir();
	char lp[300];
	snprintf(lp, sizeof lp, "%s/log", d);
	kp_buildlog l = {0};
	l.args = key_of("args");
	l.complete = true;
	const char *wads[2] = {"forest/forest.wad.json", "a dir/with spaces.wad.json"};
	l.wad_count = 2;
	l.wads = malloc(2 * sizeof *l.wads);
	for (int i = 0; i < 2; i++)
		l.wads[i] = strdup(wads[i]);
	kp_hash hi = key_of("input"), kt = key_of("target"), kw = key_of("wad"), ko = key_of("output");
	kp_buildlog_add_input(&l, "/abs/path with spaces/scene.gltf", &hi);
	kp_stat st = {.size = 123456789012ull, .mtime_ns = 1734400000123456789ll, .ino = 42};
	kp_buildlog_add_output(&l, "out/forest/clearing.kvol", &st, &ko);
	kp_buildlog_add_target(&l, "forest/clearing", &kt);
	kp_buildlog_add_target(&l, "wad:forest", &kw);
	kf_error err = {0};
	REQUIRE(kp_buildlog_save(lp, &l, &err) == 0);
	kp_buildlog r;
	REQUIRE(kp_buildlog_load(lp, &r));
	CHECK(r.complete && kp_hash_eq(&r.args, &l.args));
	CHECK(r.wad_count == 2 && strcmp(r.wads[0], wads[0]) == 0 && strcmp(r.wads[1], wads[1]) == 0);
	CHECK(r.input_count == 1 && strcmp(r.inputs[0].path, "/abs/path with spaces/scene.gltf") == 0 &&
		kp_hash_eq(&r.inputs[0].hash, &hi));
	const kp_log_output *o = kp_buildlog_output(&r, "out/forest/clearing.kvol");
	CHECK(o && kp_stat_eq(&o->st, &st) && kp_hash_eq(&o->hash, &ko));
	const kp_log_target *t = kp_buildlog_target(&r, "forest/clearing");
	CHECK(t && kp_hash_eq(&t->key, &kt));
	t = kp_buildlog_target(&r, "wad:forest");
	CHECK(t && kp_hash_eq(&t->key, &kw));
	CHECK(kp_buildlog_target(&r, "forest/none") == NULL && kp_buildlog_output(&r, "out/x") == NULL);
	kp_buildlog_free(&r);
	/* the no-op check's reads: lean (outputs as paths and stats, no hashes), and the inputs
	 * first with the rest resumed from the same text */
	REQUIRE(kp_buildlog_load_ex(lp, &r, KP_LOG_LEAN) == 1);
	CHECK(r.outputs == NULL && r.output_count == 1 && r.lean_path && r.lean_st);
	CHECK(strcmp(r.lean_path[0], "out/forest/clearing.kvol") == 0 && kp_stat_eq(&r.lean_st[0], &st));
	CHECK(r.complete && r.target_count == 2 && r.input_count == 1);
	kp_buildlog_free(&r);
	REQUIRE(kp_buildlog_load_ex(lp, &r, KP_LOG_INPUTS) == 1);
	CHECK(r.input_count == 1 && r.output_count == 0 && r.target_count == 0 && !r.complete);
	REQUIRE(kp_buildlog_resume(&r) == 1);
	CHECK(r.output_count == 1 && strcmp(r.lean_path[0], "out/forest/clearing.kvol") == 0 &&
		r.complete && r.target_count == 2);
	kp_buildlog_free(&r);

	/* an incomplete build's log loads, and says so */
	l.complete = false;
	REQUIRE(kp_buildlog_save(lp, &l, &err) == 0);
	REQUIRE(kp_buildlog_load(lp, &r));
	CHECK(!r.complete && r.target_count == 2);
	kp_buildlog_free(&r);

	/* cut mid-record, another version's header, a missing file: refused (empty log) */
	void *text;
	size_t n;
	REQUIRE(kf_read_file(lp, &text, &n, &err) == 0);
	char *nl = strstr(text, "\nT ");
	REQUIRE(nl != NULL);
	write_bytes(lp, text, (size_t)(nl - (char *)text) + 10);
	CHECK(!kp_buildlog_load(lp, &r) && r.target_count == 0 && r.input_count == 0);
	kp_buildlog_free(&r);
	char *p = strstr(text, "kiln-log 2 ");
	REQUIRE(p == text);
	p[9] = '9';
	write_bytes(lp, text, n);
	CHECK(!kp_buildlog_load(lp, &r));
	kp_buildlog_free(&r);
	free(text);
	unlink(lp);
	CHECK(!kp_buildlog_load(lp, &r));
	kp_buildlog_free(&r);
	kp_buildlog_free(&l);
}

/* kf_read_file_pages: the bytes and a NUL after them at every size about a page boundary;
 * what kf_read_file_limited refuses, refused alike */
static void test_read_pages(void)
{
	const char *d = fx_tmpdir();
	char p[300];
	snprintf(p, sizeof p, "%s/pages", d);
	static char want[3 * 4096 + 8];
	for (size_t i = 0; i < sizeof want; i++)
		want[i] = (char)('a' + i % 23);
	static const size_t sizes[] = {0, 1, 4094, 4095, 4096, 4097, 8192, 3 * 4096 + 7};
	for (size_t k = 0; k < sizeof sizes / sizeof *sizes; k++) {
		write_bytes(p, want, sizes[k]);
		void *data;
		size_t n, map_len;
		kf_error err = {0};
		REQUIRE(kf_read_file_pages(p, 1 << 20, &data, &n, &map_len, &err) == 0);
		CHECKF(n == sizes[k] && memcmp(data, want, n) == 0 && ((char *)data)[n] == 0 &&
			map_len > n, "%zu bytes read as %zu", sizes[k], n);
		kf_unmap_pages(data, map_len);
	}
	void *data;
	size_t n, map_len;
	kf_error err = {0};
	CHECK(kf_read_file_pages(p, 100, &data, &n, &map_len, &err) == -1 && err.id == KF_ERR_LIMIT &&
		data == NULL);
	char l[300];
	snprintf(l, sizeof l, "%s/pages-link", d);
	REQUIRE(symlink(p, l) == 0);
	CHECK(kf_read_file_pages(l, 1 << 20, &data, &n, &map_len, &err) == -1 && err.id == KF_ERR_CORRUPT);
	unlink(l);
	snprintf(l, sizeof l, "%s/missing", d);
	CHECK(kf_read_file_pages(l, 1 << 20, &data, &n, &map_len, &err) == -1 && err.id == KF_ERR_IO);
	/* its pages are an allocation like any other: a failure is out of memory */
	kf_alloc_fail_nth(1);
	CHECK(kf_read_file_pages(p, 1 << 20, &data, &n, &map_len, &err) == -1 && err.id == KF_ERR_NOMEM);
	kf_alloc_fail_nth(0);
	unlink(p);
}

/* ---- stat cache ---- */

static void test_statcache(void)
{
	const char *d = fx_tmpdir();
	char f[300], sp[300];
	snprintf(f, sizeof f, "%s/scene.gltf", d);
	snprintf(sp, sizeof sp, "%s/stat", d);
	const char v1[] = "version one", v2[] = "version two";
	write_bytes(f, v1, sizeof v1 - 1);
	set_mtime(f, 5000);
	kp_statcache c;
	kp_statcache_load(&c, sp); /* missing: empty */
	CHECK(c.count == 0);
	kp_hash h, want1 = kp_hash_bytes(v1, sizeof v1 - 1), want2 = kp_hash_bytes(v2, sizeof v2 - 1);
	kp_stat st;
	kf_error err = {0};
	CHECK(kp_statcache_hash(&c, f, &h, &st, &err) == 0 && kp_hash_eq(&h, &want1) && c.dirty);
	CHECK(st.size == sizeof v1 - 1 && st.mtime_ns == 5000ll * 1000000000ll);
	kf_error serr = {0};
	CHECK(kp_statcache_save(&c, sp, &serr) == 0);
	kp_statcache_free(&c);

	/* same size, same mtime, same inode, other bytes: the stat is trusted (what a no-op
	 * build relies on), a cache without the entry reads the truth */
	int fd = open(f, O_WRONLY);
	REQUIRE(fd >= 0 && pwrite(fd, v2, sizeof v2 - 1, 0) == (ssize_t)(sizeof v2 - 1));
	close(fd);
	set_mtime(f, 5000);
	kp_statcache_load(&c, sp);
	CHECK(c.count == 1 && !c.dirty);
	CHECK(kp_statcache_hash(&c, f, &h, NULL, &err) == 0 && kp_hash_eq(&h, &want1) && !c.dirty);
	kp_statcache fresh;
	kp_statcache_load(&fresh, "/nonexistent/stat");
	CHECK(kp_statcache_hash(&fresh, f, &h, NULL, &err) == 0 && kp_hash_eq(&h, &want2));
	kp_statcache_free(&fresh);

	/* a new mtime: re-hashed, learnt */
	set_mtime(f, 6000);
	CHECK(kp_statcache_hash(&c, f, &h, NULL, &err) == 0 && kp_hash_eq(&h, &want2) && c.dirty);
	kp_statcache_free(&c);
	/* touched, not edited: the same hash, the new stat remembered */
	kp_statcache_load(&c, sp);
	set_mtime(f, 7000);
	CHECK(kp_statcache_hash(&c, f, &h, NULL, &err) == 0 && kp_hash_eq(&h, &want2) && c.dirty);
	CHECK(kp_statcache_save(&c, sp, &serr) == 0);
	kp_statcache_free(&c);
	kp_statcache_load(&c, sp);
	CHECK(c.count == 1 && c.e[0].st.mtime_ns == 7000ll * 1000000000ll && kp_hash_eq(&c.e[0].hash, &want2));
	/* unreadable: an error naming it */
	char gone[320];
	snprintf(gone, sizeof gone, "%s/gone.gltf", d);
	CHECK(kp_statcache_hash(&c, gone, &h, NULL, &err) == -1 && strstr(err.msg, "gone.gltf"));
	kp_statcache_free(&c);
}

/* ---- lock ---- */

/* In a child: kp_lock_acquire(dir, no wait); exit 0 when it got it, 5 when refused with
 * KF_ERR_LOCKED, 1 otherwise. hold: keep it and die by SIGKILL (never releasing). */
static int child_acquire(const char *dir, bool hold)
{
	pid_t pid = fork();
	if (pid == 0) {
		kf_error err = {0};
		int fd = kp_lock_acquire(dir, false, NULL, &err);
		if (fd >= 0 && hold)
			raise(SIGKILL);
		_exit(fd >= 0 ? 0 : err.id == KF_ERR_LOCKED && strstr(err.msg, dir) ? 5 : 1);
	}
	int st;
	waitpid(pid, &st, 0);
	return WIFEXITED(st) ? WEXITSTATUS(st) : WIFSIGNALED(st) ? 128 + WTERMSIG(st) : -1;
}

static void test_lock(void)
{
	const char *d = fx_tmpdir();
	kf_error err = {0};
	CHECK(!kp_lock_busy(d));
	int fd = kp_lock_acquire(d, false, NULL, &err);
	REQUIRE(fd >= 0);
	CHECK(kp_lock_busy(d));
	CHECK(child_acquire(d, false) == 5);
	kp_lock_release(fd);
	CHECK(!kp_lock_busy(d));
	CHECK(child_acquire(d, false) == 0);
	/* a holder killed with the lock held: the kernel frees it */
	CHECK(child_acquire(d, true) == 128 + SIGKILL);
	CHECK(!kp_lock_busy(d));
	fd = kp_lock_acquire(d, false, NULL, &err);
	CHECK(fd >= 0);
	kp_lock_release(fd);
}

int main(void)
{
	test_cache();
	test_buildlog();
	test_read_pages();
	test_statcache();
	test_lock();
	return test_finish();
}
