/* test_flatcache.c - reading a flattened-wad entry (pipeline/world/flatcache.h) that the test
 * writes itself from the format in the header's comment, whole and damaged.
 *
 * The entries here are not made by kp_world_flat_save, so the reader is checked against the
 * documented layout, not against its own writer. */
#include "test.h"

#include <stdint.h>
#include <sys/stat.h>
#include <unistd.h>

#include "formats/alloc.h"
#include "pipeline/common/hash.h"
#include "pipeline/world/flatcache.h"

typedef struct wbuf { uint8_t b[1 << 20]; size_t n; } wbuf;
static void put(wbuf *w, const void *p, size_t n) { memcpy(w->b + w->n, p, n); w->n += n; }
static void put32(wbuf *w, uint32_t v) { put(w, &v, 4); }
static void put64(wbuf *w, uint64_t v) { put(w, &v, 8); }

/* The magic and the counts: n instances, then paths, chains and meshes. */
static void put_head(wbuf *w, uint64_t n, uint32_t paths, uint32_t chains, uint32_t meshes)
{
	put(w, "kiln-flat 1\n\0\0\0\0", 16);
	put64(w, n);
	put32(w, paths);
	put32(w, chains);
	put32(w, meshes);
	put32(w, 0);
}

/* Three paths, two chains (lengths 1 and 3), two meshes, n instances; the chain counts and
 * lengths can be bent to damage it (chain_len0 0 is a damaged entry). */
static void make_entry(wbuf *w, uint64_t n, uint32_t chain_len0, uint32_t chain_count)
{
	static const char *paths[] = {"/p/a.wad.json", "/p/b.gltf", "/p/c d.gltf"};
	w->n = 0;
	put_head(w, n, 3, chain_count, 2);
	for (int i = 0; i < 3; i++) {
		put32(w, (uint32_t)strlen(paths[i]));
		put(w, paths[i], strlen(paths[i]));
	}
	put32(w, chain_len0);
	for (uint32_t k = 0; k < chain_len0; k++)
		put32(w, 0);
	put32(w, 3);
	put32(w, 0), put32(w, 1), put32(w, 2);
	put32(w, 1), put32(w, 0); /* mesh 0: mesh 0 of b.gltf */
	put32(w, 2), put32(w, 4); /* mesh 1: mesh 4 of "c d.gltf" */
	for (uint64_t i = 0; i < n; i++) {
		double m[12];
		for (int k = 0; k < 12; k++)
			m[k] = (double)i + k / 16.0;
		put(w, m, sizeof m);
		put32(w, (uint32_t)(i % 2));
		put32(w, (uint32_t)(i % 2));
		uint16_t flags = (uint16_t)i;
		put(w, &flags, 2);
		put(w, "\0\0\0\0\0\0", 6);
	}
	kp_hash h = kp_hash_bytes(w->b, w->n);
	put(w, h.b, 32);
}

static char dir[] = "/tmp/kiln-flat-XXXXXX";
static const kp_hash key = {{1, 2, 3}};

static void write_entry(const wbuf *w)
{
	char hex[65], path[4200];
	kp_hash_hex(&key, hex);
	snprintf(path, sizeof path, "%s/%s", dir, hex);
	FILE *f = fopen(path, "wb");
	REQUIRE(f && fwrite(w->b, 1, w->n, f) == w->n && fclose(f) == 0);
}

static void test_whole(void)
{
	static wbuf w;
	make_entry(&w, 1000, 1, 2);
	write_entry(&w);
	for (int verify = 0; verify < 2; verify++) {
		kp_flat f;
		REQUIRE(kp_flat_read(dir, &key, verify, &f) == 1);
		CHECK(f.count == 1000 && f.path_count == 3 && f.chain_count == 2 && f.mesh_count == 2);
		CHECK(strcmp(f.paths[2], "/p/c d.gltf") == 0);
		CHECK(f.chain_first[0] == 0 && f.chain_len[0] == 1 && f.chain_first[1] == 1 &&
			f.chain_len[1] == 3);
		CHECK(f.chain_files[0] == 0 && f.chain_files[1] == 0 && f.chain_files[2] == 1 &&
			f.chain_files[3] == 2);
		CHECK(f.mesh_path[1] == 2 && f.mesh_index[1] == 4);
		/* without verify only the tables are read: the instances come with the check */
		CHECK(verify ? f.inst != NULL : f.inst == NULL);
		REQUIRE(kp_flat_verify(&f) == 1 && f.inst);
		double m[12];
		memcpy(m, f.inst + 999 * KP_FLAT_INST_SIZE, sizeof m);
		CHECK(m[0] == 999.0 && m[11] == 999.0 + 11 / 16.0);
		kp_flat_free(&f);
	}
	/* every allocation's failure is reported as out of memory, nothing leaked (ASan) */
	for (int verify = 0; verify < 2; verify++) {
		uint64_t before = kf_alloc_calls();
		kp_flat f;
		REQUIRE(kp_flat_read(dir, &key, verify, &f) == 1);
		kp_flat_free(&f);
		uint64_t calls = kf_alloc_calls() - before;
		CHECK(calls >= 6);
		for (uint64_t n = 1; n <= calls; n++) {
			kf_alloc_fail_nth(n);
			int rc = kp_flat_read(dir, &key, verify, &f);
			kf_alloc_fail_nth(0);
			CHECKF(rc == -1, "allocation %llu of %llu failing gave %d (verify %d)",
				(unsigned long long)n, (unsigned long long)calls, rc, verify);
			if (rc == 1)
				kp_flat_free(&f);
		}
	}
}

static void test_damaged(void)
{
	static wbuf w;
	kp_flat f;
	/* a chain of no files */
	make_entry(&w, 10, 0, 2);
	write_entry(&w);
	CHECK(kp_flat_read(dir, &key, false, &f) == 0);
	/* a chain longer than the file: its count must not size anything */
	make_entry(&w, 10, 1, 2);
	uint32_t huge = 0x3fffffff;
	memcpy(w.b + 16 + 24 + (4 + 13) + (4 + 9) + (4 + 11), &huge, 4);
	write_entry(&w);
	CHECK(kp_flat_read(dir, &key, false, &f) == 0);
	/* more chains than written: the meshes read as chains run out */
	make_entry(&w, 10, 1, 40);
	write_entry(&w);
	CHECK(kp_flat_read(dir, &key, false, &f) == 0);
	/* one byte of an instance flipped: only a verifying read sees it */
	make_entry(&w, 10, 1, 2);
	w.b[w.n - 32 - 50] ^= 1;
	write_entry(&w);
	CHECK(kp_flat_read(dir, &key, true, &f) == 0);
	REQUIRE(kp_flat_read(dir, &key, false, &f) == 1);
	CHECK(kp_flat_verify(&f) == 0);
	kp_flat_free(&f);
	/* read without verify, then replaced before the check: by an entry with other tables
	 * (the same length), or by one whose instances alone differ (a whole, valid file) */
	make_entry(&w, 10, 1, 2);
	write_entry(&w);
	REQUIRE(kp_flat_read(dir, &key, false, &f) == 1);
	memcpy(w.b + 16 + 24 + 4, "/q", 2); /* "/p/a.wad.json" -> "/q/a.wad.json" */
	kp_hash h = kp_hash_bytes(w.b, w.n - 32);
	memcpy(w.b + w.n - 32, h.b, 32);
	write_entry(&w);
	CHECK(kp_flat_verify(&f) == 0);
	/* and asked again: still 0 (once read its instances against the old tables) */
	CHECK(kp_flat_verify(&f) == 0 && f.inst == NULL);
	kp_flat_free(&f);
	make_entry(&w, 10, 1, 2);
	write_entry(&w);
	REQUIRE(kp_flat_read(dir, &key, false, &f) == 1);
	w.b[w.n - 32 - 50] ^= 1;
	h = kp_hash_bytes(w.b, w.n - 32);
	memcpy(w.b + w.n - 32, h.b, 32);
	write_entry(&w);
	CHECK(kp_flat_verify(&f) == 1); /* whole and the same tables: its new instances are read */
	double m0;
	memcpy(&m0, f.inst + 9 * KP_FLAT_INST_SIZE + 56, 8);
	double want;
	memcpy(&want, w.b + w.n - 32 - KP_FLAT_INST_SIZE + 56, 8);
	CHECK(memcmp(&m0, &want, 8) == 0);
	kp_flat_free(&f);
	/* tables longer than the first read (16 KiB): read in steps */
	{
		static wbuf big;
		big.n = 0;
		put_head(&big, 1, 1, 1, 20000);
		put32(&big, 2);
		put(&big, "/x", 2);
		put32(&big, 1);
		put32(&big, 0);
		for (uint32_t k = 0; k < 20000; k++)
			put32(&big, 0), put32(&big, k);
		uint8_t inst[KP_FLAT_INST_SIZE] = {0};
		uint32_t mesh = 19999;
		memcpy(inst + 96, &mesh, 4);
		put(&big, inst, sizeof inst);
		kp_hash hb = kp_hash_bytes(big.b, big.n);
		put(&big, hb.b, 32);
		write_entry(&big);
		REQUIRE(kp_flat_read(dir, &key, false, &f) == 1);
		CHECK(f.mesh_count == 20000 && f.mesh_index[19999] == 19999 && f.head_len > 160000);
		CHECK(kp_flat_verify(&f) == 1);
		kp_flat_free(&f);
	}
	/* a chain table that goes on past the first 16 KiB read (16 paths of 1,000 bytes, one
	 * chain of 1,000 files): read in steps, not called damaged */
	{
		static wbuf big;
		big.n = 0;
		put_head(&big, 1, 16, 1, 1);
		char name[1000];
		memset(name, 'a', sizeof name);
		name[0] = '/';
		for (int i = 0; i < 16; i++) {
			name[1] = (char)('a' + i);
			put32(&big, sizeof name);
			put(&big, name, sizeof name);
		}
		put32(&big, 1000);
		for (uint32_t k = 0; k < 1000; k++)
			put32(&big, k % 16);
		put32(&big, 0), put32(&big, 0);
		uint8_t inst[KP_FLAT_INST_SIZE] = {0};
		put(&big, inst, sizeof inst);
		kp_hash hb = kp_hash_bytes(big.b, big.n);
		put(&big, hb.b, 32);
		write_entry(&big);
		REQUIRE(kp_flat_read(dir, &key, false, &f) == 1);
		CHECK(f.path_count == 16 && f.chain_len[0] == 1000 && f.chain_files[999] == 999 % 16);
		CHECK(kp_flat_verify(&f) == 1);
		kp_flat_free(&f);
		/* the same with a file index out of range: damaged, whatever length is read */
		uint32_t bad = 16;
		memcpy(big.b + big.n - 32 - KP_FLAT_INST_SIZE - 8 - 4, &bad, 4);
		hb = kp_hash_bytes(big.b, big.n - 32);
		memcpy(big.b + big.n - 32, hb.b, 32);
		write_entry(&big);
		CHECK(kp_flat_read(dir, &key, false, &f) == 0);
		CHECK(kp_flat_read(dir, &key, true, &f) == 0);
	}
	/* truncated */
	make_entry(&w, 10, 1, 2);
	w.n -= 40;
	write_entry(&w);
	CHECK(kp_flat_read(dir, &key, false, &f) == 0);
}

int main(void)
{
	REQUIRE(mkdtemp(dir));
	test_whole();
	test_damaged();
	char hex[65], path[4200];
	kp_hash_hex(&key, hex);
	snprintf(path, sizeof path, "%s/%s", dir, hex);
	unlink(path);
	rmdir(dir);
	return test_finish();
}
