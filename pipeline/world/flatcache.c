/* flatcache.c - see flatcache.h. */
#include "pipeline/world/flatcache.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include "formats/alloc.h"
#include "formats/atomic_write.h"
#include "formats/read_file.h"
#include "pipeline/common/buf.h"
#include "pipeline/common/map.h"
#include "pipeline/common/sweep.h"

#define FLAT_MAGIC "kiln-flat 1\n\0\0\0\0" /* 16 bytes */
#define INST_SIZE KP_FLAT_INST_SIZE

static void entry_path(const char *dir, const kp_hash *key, char *out, size_t n)
{
	char hex[65];
	kp_hash_hex(key, hex);
	snprintf(out, n, "%s/%s", dir, hex);
}

/* Wad wi's instances as an entry; -1 when out of memory. remap: file_count + chain_count +
 * mesh_count entries of scratch, all UINT32_MAX, left so. */
static int serialize(const kp_world *w, uint32_t wi, uint32_t *remap, kp_buf *o)
{
	const kp_wad *wd = &w->wads[wi];
	uint32_t *fmap = remap, *cmap = remap + w->file_count, *mmap = cmap + w->chain_count;
	uint32_t *paths = NULL, *chains = NULL, *meshes = NULL, np = 0, nc = 0, nm = 0;
	int rc = 0;
	paths = kf_mallocarray((size_t)w->file_count + 1, sizeof *paths);
	chains = kf_mallocarray((size_t)w->chain_count + 1, sizeof *chains);
	meshes = kf_mallocarray((size_t)w->mesh_count + 1, sizeof *meshes);
	if (!paths || !chains || !meshes) {
		rc = -1;
		goto out;
	}
	uint64_t first = wd->instance_first, end = first + wd->instance_count;
	for (uint64_t i = first; i < end; i++) {
		const kp_instance *in = &w->instances[i];
		if (cmap[in->chain] == UINT32_MAX) {
			cmap[in->chain] = nc;
			chains[nc++] = in->chain;
			const kp_chain *ch = &w->chains[in->chain];
			for (uint32_t k = 0; k < ch->file_count; k++)
				if (fmap[ch->files[k]] == UINT32_MAX) {
					fmap[ch->files[k]] = np;
					paths[np++] = ch->files[k];
				}
		}
		if (mmap[in->mesh] == UINT32_MAX) {
			mmap[in->mesh] = nm;
			meshes[nm++] = in->mesh;
			uint32_t f = w->meshes[in->mesh].file;
			if (fmap[f] == UINT32_MAX) {
				fmap[f] = np;
				paths[np++] = f;
			}
		}
	}
	kp_buf_put(o, FLAT_MAGIC, 16);
	uint64_t cnt = wd->instance_count;
	kp_buf_put(o, &cnt, 8);
	kp_buf_put32(o, np);
	kp_buf_put32(o, nc);
	kp_buf_put32(o, nm);
	kp_buf_put32(o, 0);
	for (uint32_t k = 0; k < np; k++) {
		const char *a = w->files[paths[k]].abs;
		kp_buf_put32(o, (uint32_t)strlen(a));
		kp_buf_put(o, a, strlen(a));
	}
	for (uint32_t k = 0; k < nc; k++) {
		const kp_chain *ch = &w->chains[chains[k]];
		kp_buf_put32(o, ch->file_count);
		for (uint32_t j = 0; j < ch->file_count; j++)
			kp_buf_put32(o, fmap[ch->files[j]]);
	}
	for (uint32_t k = 0; k < nm; k++) {
		kp_buf_put32(o, fmap[w->meshes[meshes[k]].file]);
		kp_buf_put32(o, w->meshes[meshes[k]].mesh);
	}
	uint8_t zero[6] = {0};
	for (uint64_t i = first; i < end; i++) {
		const kp_instance *in = &w->instances[i];
		kp_buf_put(o, in->xf, sizeof in->xf);
		kp_buf_put32(o, mmap[in->mesh]);
		kp_buf_put32(o, cmap[in->chain]);
		kp_buf_put(o, &in->flags, 2);
		kp_buf_put(o, zero, 6);
	}
	kp_hash h = kp_hash_bytes(o->s, o->len);
	kp_buf_put(o, h.b, 32);
	if (o->oom)
		rc = -1;
out:
	for (uint32_t k = 0; k < np; k++)
		fmap[paths[k]] = UINT32_MAX;
	for (uint32_t k = 0; k < nc; k++)
		cmap[chains[k]] = UINT32_MAX;
	for (uint32_t k = 0; k < nm; k++)
		mmap[meshes[k]] = UINT32_MAX;
	free(paths);
	free(chains);
	free(meshes);
	return rc;
}

int kp_world_flat_save(const kp_world *w, const char *dir, kf_error *err)
{
	size_t rn = (size_t)w->file_count + w->chain_count + w->mesh_count + 1;
	uint32_t *remap = kf_mallocarray(rn, sizeof *remap);
	if (!remap)
		return kf_nomem(err, "the flattened wads");
	for (size_t i = 0; i < rn; i++)
		remap[i] = UINT32_MAX;
	char path[4096];
	int rc = 0;
	bool wrote = false;
	for (uint32_t wi = 0; wi < w->wad_count && rc == 0; wi++) {
		if (w->wads[wi].flat_hit)
			continue;
		entry_path(dir, &w->wads[wi].flat_key, path, sizeof path);
		struct stat st;
		if (stat(path, &st) == 0)
			continue; /* another wad of the same content wrote it */
		kp_buf o = {0};
		if (serialize(w, wi, remap, &o) != 0)
			rc = kf_nomem(err, "wad '%s': its flattened instances", w->wads[wi].name);
		else if (kf_write_atomic(path, o.s, o.len, err) != 0)
			rc = -1;
		wrote = true;
		kp_buf_free(&o);
	}
	free(remap);
	if (rc != 0 || !wrote)
		return rc;
	/* entries no wad names: older contents of these wads */
	kp_strmap keep = {0};
	bool ok = true;
	for (uint32_t wi = 0; wi < w->wad_count && ok; wi++) {
		char hex[65];
		kp_hash_hex(&w->wads[wi].flat_key, hex);
		ok = kp_strmap_put(&keep, hex, 1) == 0;
	}
	if (ok)
		kp_dir_keep_only(dir, &keep);
	kp_strmap_free(&keep);
	return ok ? 0 : kf_nomem(err, "%s: the entries it no longer needs", dir);
}

static void free_tables(kp_flat *f)
{
	for (uint32_t i = 0; f->paths && i < f->path_count; i++)
		free(f->paths[i]);
	free(f->paths);
	free(f->chain_first);
	free(f->chain_len);
	free(f->chain_files);
	free(f->mesh_path);
	free(f->mesh_index);
	f->paths = NULL;
	f->chain_first = f->chain_len = f->chain_files = f->mesh_path = f->mesh_index = NULL;
}

void kp_flat_free(kp_flat *f)
{
	free_tables(f);
	free(f->head);
	free(f->path);
	if (f->map)
		munmap(f->map, f->map_size);
	memset(f, 0, sizeof *f);
}

/* A reader over data[..end); cut: end is where the bytes read so far stop, not the entry's
 * end, so running out there sets short_ (read more), not only bad. */
typedef struct rd { const uint8_t *p, *end; bool bad, cut, short_; } rd;

/* Whether n more bytes are at hand; false sets bad, and short_ when the reader is cut. */
static bool have(rd *r, size_t n)
{
	if (r->bad)
		return false;
	if ((size_t)(r->end - r->p) < n) {
		r->bad = true;
		r->short_ = r->cut;
		return false;
	}
	return true;
}

static bool get(rd *r, void *out, size_t n)
{
	if (!have(r, n))
		return false;
	memcpy(out, r->p, n);
	r->p += n;
	return true;
}

static uint32_t get32(rd *r)
{
	uint32_t v = 0;
	get(r, &v, 4);
	return v;
}

/* The instances' references in range: flat_append trusts them. */
static bool refs_ok(const kp_flat *f)
{
	for (uint64_t i = 0; i < f->count; i++) {
		uint32_t mc[2];
		memcpy(mc, f->inst + i * INST_SIZE + 96, 8);
		if (mc[0] >= f->mesh_count || mc[1] >= f->chain_count)
			return false;
	}
	return true;
}

int kp_flat_verify(kp_flat *f)
{
	if (f->bad)
		return 0;
	if (!f->map) {
		/* read without its instances: mapped now, and the same file only if its head is
		 * the bytes the tables were read from (the digest below covers the rest) */
		int fd = f->path ? open(f->path, O_RDONLY | O_CLOEXEC) : -1;
		if (fd < 0) {
			if (errno == EMFILE || errno == ENFILE || errno == ENOMEM)
				return -1; /* out of descriptors or memory: not a damaged entry */
			f->bad = true;
			return 0;
		}
		struct stat st;
		void *map = MAP_FAILED;
		int merr = 0;
		if (fstat(fd, &st) == 0 && S_ISREG(st.st_mode) && (uint64_t)st.st_size == f->file_size) {
			map = mmap(NULL, (size_t)st.st_size, PROT_READ, MAP_PRIVATE, fd, 0);
			merr = map == MAP_FAILED ? errno : 0;
		}
		close(fd);
		if (map == MAP_FAILED) {
			if (merr == ENOMEM)
				return -1; /* out of address space */
			f->bad = true;
			return 0;
		}
		if (memcmp(map, f->head, f->head_len) != 0) {
			munmap(map, (size_t)st.st_size);
			f->bad = true; /* another file now: sticks, whatever it is replaced by next */
			return 0;
		}
		f->map = map;
		f->map_size = (size_t)st.st_size;
		f->inst = (const uint8_t *)map + f->head_len;
	}
	const uint8_t *data = f->map;
	kp_hash h = kp_hash_bytes(data, f->map_size - 32);
	if (!f->inst || memcmp(h.b, data + f->map_size - 32, 32) != 0 || !refs_ok(f)) {
		f->bad = true;
		return 0;
	}
	return 1;
}

/* The header and tables of an entry of size bytes from data (avail of them at hand): 1 with
 * f's tables filled and *head_len where the instances begin, 0 when damaged, -1 out of
 * memory, 2 when the tables go on past avail (read more). The tables are freed unless 1. */
static int parse_tables(const uint8_t *data, size_t avail, size_t size, kp_flat *f, size_t *head_len)
{
	if (memcmp(data, FLAT_MAGIC, 16) != 0)
		return 0;
	bool all = avail >= size;
	rd r = {data + 16, data + (all ? size - 32 : avail), false, !all, false};
	int rc = 0;
	uint64_t cnt = 0;
	get(&r, &cnt, 8);
	f->path_count = get32(&r);
	f->chain_count = get32(&r);
	f->mesh_count = get32(&r);
	get32(&r);
	size_t left = size - 32 - (size_t)(r.p - data); /* of the file, not of what is at hand */
	if (r.bad || cnt > left / INST_SIZE || f->path_count > left / 4 || f->chain_count > left / 4 ||
		f->mesh_count > left / 8)
		goto out;
	f->count = cnt;
	f->paths = kf_calloc((size_t)f->path_count + 1, sizeof *f->paths);
	f->chain_first = kf_mallocarray((size_t)f->chain_count + 1, sizeof *f->chain_first);
	f->chain_len = kf_mallocarray((size_t)f->chain_count + 1, sizeof *f->chain_len);
	f->mesh_path = kf_mallocarray((size_t)f->mesh_count + 1, sizeof *f->mesh_path);
	f->mesh_index = kf_mallocarray((size_t)f->mesh_count + 1, sizeof *f->mesh_index);
	if (!f->paths || !f->chain_first || !f->chain_len || !f->mesh_path || !f->mesh_index) {
		rc = -1;
		goto out;
	}
	for (uint32_t i = 0; i < f->path_count && !r.bad; i++) {
		uint32_t l = get32(&r);
		if (r.bad || l >= 4096 || !have(&r, l)) {
			r.bad = true;
			break;
		}
		if (!(f->paths[i] = kf_malloc((size_t)l + 1))) {
			rc = -1;
			goto out;
		}
		get(&r, f->paths[i], l);
		f->paths[i][l] = 0;
	}
	/* the chains' files, counted first: the table is as long as they are, not as the file */
	size_t total = 0;
	rd r2 = r;
	for (uint32_t c = 0; c < f->chain_count && !r2.bad; c++) {
		uint32_t l = get32(&r2);
		if (r2.bad || l == 0 || !have(&r2, (size_t)l * 4)) {
			r2.bad = true;
			break;
		}
		r2.p += (size_t)l * 4;
		total += l;
	}
	if (r2.bad) {
		r.bad = true;
		r.short_ = r2.short_;
		goto out;
	}
	if (!(f->chain_files = kf_mallocarray(total + 1, sizeof *f->chain_files))) {
		rc = -1;
		goto out;
	}
	uint32_t nf = 0;
	for (uint32_t c = 0; c < f->chain_count && !r.bad; c++) {
		uint32_t l = get32(&r);
		f->chain_first[c] = nf;
		f->chain_len[c] = l;
		for (uint32_t k = 0; k < l; k++) {
			uint32_t x = get32(&r);
			if (x >= f->path_count)
				r.bad = true;
			f->chain_files[nf++] = x;
		}
	}
	for (uint32_t m = 0; m < f->mesh_count && !r.bad; m++) {
		f->mesh_path[m] = get32(&r);
		f->mesh_index[m] = get32(&r);
		if (f->mesh_path[m] >= f->path_count)
			r.bad = true;
	}
	*head_len = (size_t)(r.p - data);
	if (!r.bad && size - 32 - *head_len == cnt * INST_SIZE)
		rc = 1;
out:
	if (rc != 1) {
		free_tables(f);
		/* ran out of what was at hand, not of the file: more is needed (a table plainly
		 * wrong, an index or a length out of range, is damage at any length read) */
		if (rc == 0 && r.short_)
			rc = 2;
	}
	return rc;
}

/* Reads bytes [from, n) of fd into buf + from. */
static bool pread_range(int fd, uint8_t *buf, size_t from, size_t n)
{
	size_t got = from;
	while (got < n) {
		ssize_t k = pread(fd, buf + got, n - got, (off_t)got);
		if (k < 0 && errno == EINTR)
			continue;
		if (k <= 0)
			return false;
		got += (size_t)k;
	}
	return true;
}

int kp_flat_read(const char *dir, const kp_hash *key, bool verify, kp_flat *f)
{
	memset(f, 0, sizeof *f);
	char path[4096];
	entry_path(dir, key, path, sizeof path);
	int fd = open(path, O_RDONLY | O_CLOEXEC);
	if (fd < 0)
		return 0;
	struct stat st;
	if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode) || st.st_size < 16 + 24 + 32) {
		close(fd);
		return 0;
	}
	size_t size = (size_t)st.st_size, head_len = 0;
	int rc = 0;
	if (verify) {
		/* mapped, not read: a million instances are 112 MB, copied once (into the world) */
		void *map = mmap(NULL, size, PROT_READ, MAP_PRIVATE, fd, 0);
		int merr = errno;
		close(fd);
		if (map == MAP_FAILED)
			return merr == ENOMEM ? -1 : 0; /* out of address space is out of memory */
		f->map = map;
		f->map_size = size;
		rc = parse_tables(map, size, size, f, &head_len);
		if (rc == 1) {
			f->inst = (const uint8_t *)map + head_len;
			rc = kp_flat_verify(f);
		}
	} else {
		/* the tables only, read (a mapping per wad of a thousand costs more to make and
		 * undo than the few kilobytes of tables): the instances are mapped by
		 * kp_flat_verify if they are wanted */
		size_t cap = 16384, have = 0;
		uint8_t *buf = NULL;
		for (rc = 2; rc == 2; cap *= 4) {
			size_t want = cap < size ? cap : size;
			uint8_t *nb = kf_realloc(buf, want);
			if (!nb) {
				rc = -1;
				break;
			}
			buf = nb;
			/* only what the last try did not read */
			rc = pread_range(fd, buf, have, want) ? parse_tables(buf, want, size, f, &head_len) : 0;
			have = want;
		}
		close(fd);
		if (rc == 1) {
			uint8_t *head = kf_realloc(buf, head_len);
			f->head = head ? head : buf;
			buf = NULL;
			f->head_len = head_len;
			f->file_size = size;
			if (!head || !(f->path = kf_strdup(path)))
				rc = -1;
		}
		free(buf);
	}
	if (rc != 1)
		kp_flat_free(f);
	return rc;
}
