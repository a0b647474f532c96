/* scenecache.c - see scenecache.h. */
#include "pipeline/world/scenecache.h"

#include <errno.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "formats/alloc.h"
#include "formats/atomic_write.h"
#include "formats/crc32c.h"
#include "formats/read_file.h"
#include "pipeline/common/buf.h"
#include "pipeline/common/map.h"
#include "pipeline/common/sweep.h"

#define SCENE_MAGIC "kiln-scene 2\n\0\0\0" /* 16 bytes */
#define NO_STR 0xffffffffu
/* an entry larger than this is not one kiln wrote for any scene it can flatten */
#define MAX_ENTRY ((size_t)1 << 30)

int kp_file_stamp_take(const char *path, kp_file_stamp *st)
{
	memset(st, 0, sizeof *st);
	struct timespec now;
	clock_gettime(CLOCK_REALTIME, &now);
	struct stat s;
	if (stat(path, &s) != 0 || !S_ISREG(s.st_mode))
		return -1;
	st->size = (uint64_t)s.st_size;
	st->ino = (uint64_t)s.st_ino;
	st->mtime_ns = (int64_t)s.st_mtim.tv_sec * 1000000000 + s.st_mtim.tv_nsec;
	st->ctime_ns = (int64_t)s.st_ctim.tv_sec * 1000000000 + s.st_ctim.tv_nsec;
	st->read_ns = (int64_t)now.tv_sec * 1000000000 + now.tv_nsec;
	st->ok = true;
	return 0;
}

static bool stamp_same(const kp_file_stamp *a, const kp_file_stamp *b)
{
	return a->ok && b->ok && a->size == b->size && a->ino == b->ino && a->mtime_ns == b->mtime_ns &&
		a->ctime_ns == b->ctime_ns;
}

/* The entry's file name in dir. */
static void entry_path(const char *dir, const kp_hash *salt, const char *abs, const char *root,
	char *out, size_t n, char hex[65])
{
	kp_hasher h;
	kp_hasher_init(&h);
	kp_hasher_hash(&h, "salt", salt);
	kp_hasher_str(&h, "path", abs);
	kp_hasher_str(&h, "root", root);
	kp_hash k = kp_hasher_final(&h);
	kp_hash_hex(&k, hex);
	snprintf(out, n, "%s/%s", dir, hex);
}

void kp_scene_cache_drop(const char *dir, const kp_hash *salt, const char *abs, const char *root)
{
	char path[4096], hex[65];
	entry_path(dir, salt, abs, root, path, sizeof path, hex);
	unlink(path);
}

/* ---- writing ---- */

static void put64(kp_buf *b, uint64_t v) { kp_buf_put(b, &v, 8); }
static void put_i32(kp_buf *b, int32_t v) { kp_buf_put(b, &v, 4); }
static void put_u8(kp_buf *b, bool v) { uint8_t x = v; kp_buf_put(b, &x, 1); }

static void put_str(kp_buf *b, const char *s)
{
	if (!s) {
		kp_buf_put32(b, NO_STR);
		return;
	}
	size_t n = strlen(s);
	kp_buf_put32(b, (uint32_t)n);
	kp_buf_put(b, s, n);
}

static void put_stamp(kp_buf *b, const kp_file_stamp *st)
{
	put64(b, st->size);
	put64(b, st->ino);
	put64(b, (uint64_t)st->mtime_ns);
	put64(b, (uint64_t)st->ctime_ns);
}

static void serialize(const kp_file *f, const char *root, const kp_hash *salt,
	const kp_file_stamp *side, kp_buf *o)
{
	const kf_scene *s = f->scene;
	kp_buf_put(o, SCENE_MAGIC, 16);
	kp_buf_put(o, salt->b, sizeof salt->b);
	put_str(o, f->abs);
	put_str(o, root);
	put_stamp(o, &f->stamp);
	kp_buf_put32(o, s->file_count);
	for (uint32_t i = 0; i < s->file_count; i++)
		put_str(o, s->files[i]);
	kp_buf_put32(o, s->opened_count);
	for (uint32_t i = 0; i < s->opened_count; i++) {
		put_str(o, s->opened[i]);
		kp_buf_put32(o, s->opened_file[i]);
		put_stamp(o, &side[i]);
	}
	kp_buf_put(o, f->hash.b, sizeof f->hash.b);
	kp_buf_put32(o, s->mesh_count);
	for (uint32_t i = 0; i < s->mesh_count; i++) {
		const kf_mesh *m = &s->meshes[i];
		put_str(o, m->name);
		kp_buf_put(o, &m->bounds, sizeof m->bounds);
		kp_buf_put(o, f->mesh_hashes[i].b, sizeof f->mesh_hashes[i].b);
		put64(o, f->mesh_tris[i]);
	}
	kp_buf_put32(o, s->node_count);
	for (uint32_t i = 0; i < s->node_count; i++) {
		const kf_node *n = &s->nodes[i];
		put_str(o, n->name);
		put_str(o, n->path);
		put_i32(o, n->parent);
		kp_buf_put(o, n->local.m, sizeof n->local.m);
		put_i32(o, n->mesh);
		put_i32(o, n->light);
		put_i32(o, n->camera);
		kp_buf_put32(o, n->instance_count);
		for (uint32_t k = 0; k < n->instance_count; k++)
			kp_buf_put(o, n->instances[k].m, sizeof n->instances[k].m);
		const kf_node_kiln *k = &n->kiln;
		put_str(o, k->ref);
		put_str(o, k->gi_volume_json);
		put_str(o, k->reflection_probe_json);
		put_str(o, k->fog_json);
		put_str(o, k->category);
		bool flags[9] = { k->exclude_from_bake, k->two_sided, k->bake_only, k->do_not_bake,
			k->has_exclude_from_bake, k->has_two_sided, k->has_bake_only, k->has_do_not_bake,
			n->hidden };
		for (int j = 0; j < 9; j++)
			put_u8(o, flags[j]);
	}
	kp_buf_put32(o, s->light_count);
	for (uint32_t i = 0; i < s->light_count; i++) {
		const kf_light *l = &s->lights[i];
		put_str(o, l->name);
		kp_buf_put32(o, (uint32_t)l->type);
		kp_buf_put(o, l->color, sizeof l->color);
		kp_buf_put(o, &l->intensity, 4);
		kp_buf_put(o, &l->range, 4);
		kp_buf_put(o, &l->inner_cone, 4);
		kp_buf_put(o, &l->outer_cone, 4);
	}
	kp_buf_put32(o, s->camera_count);
	for (uint32_t i = 0; i < s->camera_count; i++) {
		const kf_camera *c = &s->cameras[i];
		put_str(o, c->name);
		put_u8(o, c->perspective);
		kp_buf_put(o, &c->yfov, 4);
		kp_buf_put(o, &c->aspect, 4);
	}
	kp_buf_put32(o, s->warning_count);
	for (uint32_t i = 0; i < s->warning_count; i++)
		put_str(o, s->warnings[i]);
	kp_buf_put32(o, s->ignored_count);
	for (uint32_t i = 0; i < s->ignored_count; i++)
		put_str(o, s->ignored[i]);
	if (!o->oom) {
		uint32_t crc = kf_crc32c(0, o->s, o->len);
		kp_buf_put32(o, crc);
	}
}

int kp_scene_cache_save(const kp_world *w, const char *dir, const kp_hash *salt, int64_t settle_ns,
	kf_error *err)
{
	int64_t settle = settle_ns ? settle_ns : KP_SCENE_SETTLE_NS;
	if (settle < KP_SCENE_SETTLE_MIN_NS)
		settle = KP_SCENE_SETTLE_MIN_NS;
	char path[4096], hex[65];
	bool wrote = false;
	int rc = 0;
	for (uint32_t fi = 0; fi < w->file_count && rc == 0; fi++) {
		const kp_file *f = &w->files[fi];
		if (f->kind != KP_FILE_SCENE || !f->scene || f->summary || !f->stamp.ok)
			continue;
		const kf_scene *s = f->scene;
		/* changed within the settle time before it was read: another edit could leave the
		 * same stat (a timestamp's tick), so it is not remembered */
		int64_t by = f->stamp.read_ns - settle;
		if (f->stamp.ctime_ns >= by)
			continue;
		kp_file_stamp *side = kf_calloc((size_t)s->opened_count + 1, sizeof *side);
		if (!side) {
			rc = kf_nomem(err, "%s: the stats of %u files", f->path, s->opened_count);
			break;
		}
		/* each side file stamped through every path it was opened by (a link retargeted
		 * later shows), each path still leading to the file that was read through it */
		bool settled = true;
		for (uint32_t i = 0; i < s->opened_count && settled; i++) {
			kp_file_stamp real;
			char rp[PATH_MAX];
			settled = s->opened_file[i] < s->file_count && realpath(s->opened[i], rp) &&
				strcmp(rp, s->files[s->opened_file[i]]) == 0 &&
				kp_file_stamp_take(s->opened[i], &side[i]) == 0 && side[i].ctime_ns < by &&
				kp_file_stamp_take(rp, &real) == 0 && stamp_same(&side[i], &real);
		}
		if (settled) {
			const char *root = f->root_limited ? w->root : "";
			entry_path(dir, salt, f->abs, root, path, sizeof path, hex);
			kp_buf o = {0};
			serialize(f, root, salt, side, &o);
			if (o.oom)
				rc = kf_nomem(err, "%s: its summary", f->path);
			else if (kf_write_atomic(path, o.s, o.len, err) != 0)
				rc = -1;
			wrote = true;
			kp_buf_free(&o);
		}
		free(side);
	}
	if (rc != 0 || !wrote)
		return rc;
	/* entries no scene of this world names: scenes since deleted, or renamed */
	kp_strmap keep = {0};
	bool ok = true;
	for (uint32_t fi = 0; fi < w->file_count && ok; fi++) {
		const kp_file *f = &w->files[fi];
		if (f->kind != KP_FILE_SCENE)
			continue;
		entry_path(dir, salt, f->abs, f->root_limited ? w->root : "", path, sizeof path, hex);
		ok = kp_strmap_put(&keep, hex, 1) == 0;
	}
	if (ok)
		kp_dir_keep_only(dir, &keep);
	kp_strmap_free(&keep);
	return ok ? 0 : kf_nomem(err, "%s: the entries it no longer needs", dir);
}

/* ---- reading ---- */

typedef struct rd { const uint8_t *p, *end; bool bad, nomem; } rd;

static bool get(rd *r, void *out, size_t n)
{
	if (r->bad || (size_t)(r->end - r->p) < n) {
		r->bad = true;
		memset(out, 0, n);
		return false;
	}
	memcpy(out, r->p, n);
	r->p += n;
	return true;
}

static uint32_t get32(rd *r) { uint32_t v; get(r, &v, 4); return v; }
static int32_t get_i32(rd *r) { int32_t v; get(r, &v, 4); return v; }
static uint64_t get64(rd *r) { uint64_t v; get(r, &v, 8); return v; }
static bool get_u8(rd *r) { uint8_t v; get(r, &v, 1); if (v > 1) r->bad = true; return v; }

/* A count of items at least min_bytes each: bad when the rest cannot hold them. */
static uint32_t get_count(rd *r, size_t min_bytes)
{
	uint32_t n = get32(r);
	if (!r->bad && (size_t)(r->end - r->p) / min_bytes < n)
		r->bad = true;
	return r->bad ? 0 : n;
}

/* A string, malloc'd (NULL for a NULL string or when bad or out of memory). */
static char *get_str(rd *r)
{
	uint32_t n = get32(r);
	if (r->bad || n == NO_STR)
		return NULL;
	if ((size_t)(r->end - r->p) < n || memchr(r->p, 0, n)) {
		r->bad = true;
		return NULL;
	}
	char *s = kf_malloc((size_t)n + 1);
	if (!s) {
		r->nomem = r->bad = true;
		return NULL;
	}
	memcpy(s, r->p, n);
	s[n] = 0;
	r->p += n;
	return s;
}

/* Whether the next string is s (a NULL s matches a NULL string). */
static bool str_is(rd *r, const char *s)
{
	uint32_t n = get32(r);
	if (r->bad)
		return false;
	if (n == NO_STR)
		return s == NULL;
	if (!s || strlen(s) != n || (size_t)(r->end - r->p) < n || memcmp(r->p, s, n) != 0)
		return false;
	r->p += n;
	return true;
}

static void get_stamp(rd *r, kp_file_stamp *st)
{
	st->size = get64(r);
	st->ino = get64(r);
	st->mtime_ns = (int64_t)get64(r);
	st->ctime_ns = (int64_t)get64(r);
	st->ok = !r->bad;
}

static void *arr(rd *r, size_t n, size_t size)
{
	if (r->bad)
		return NULL;
	void *p = kf_calloc(n + 1, size);
	if (!p)
		r->nomem = r->bad = true;
	return p;
}

/* A count and that many strings (none NULL) into *out and *count (how many were read, for the
 * caller's free when one is bad). */
static void get_strs(rd *r, char ***out, uint32_t *count)
{
	uint32_t n = get_count(r, 4);
	*out = arr(r, n, sizeof **out);
	for (uint32_t i = 0; i < n && !r->bad; i++) {
		(*out)[i] = get_str(r);
		*count = i + 1;
		r->bad |= !(*out)[i];
	}
}

/* The summary in r into *s and f's hashes; false when bad (what was read is left in s and f,
 * freed by the caller). */
static bool read_summary(rd *r, kf_scene *s, kp_hash *hash, kp_hash **mh, uint64_t **mt)
{
	get(r, hash->b, sizeof hash->b);
	uint32_t meshes = get_count(r, 4 + sizeof(kf_aabb) + 32 + 8);
	s->meshes = arr(r, meshes, sizeof *s->meshes);
	*mh = arr(r, meshes, sizeof **mh);
	*mt = arr(r, meshes, sizeof **mt);
	if (!r->bad)
		s->mesh_count = meshes; /* counted once the arrays are there: kf_scene_free walks them */
	for (uint32_t i = 0; i < s->mesh_count && !r->bad; i++) {
		kf_mesh *m = &s->meshes[i];
		m->name = get_str(r);
		get(r, &m->bounds, sizeof m->bounds);
		get(r, (*mh)[i].b, sizeof (*mh)[i].b);
		(*mt)[i] = get64(r);
		r->bad |= !m->name;
	}
	/* twelve 4-byte fields (string lengths, indices, the instance count), the transform, 9 flags */
	uint32_t nodes = get_count(r, 12 * 4 + sizeof(kf_mat4) + 9);
	s->nodes = arr(r, nodes, sizeof *s->nodes);
	for (uint32_t i = 0; i < nodes && !r->bad; i++) {
		kf_node *n = &s->nodes[i];
		s->node_count = i + 1;
		n->name = get_str(r);
		n->path = get_str(r);
		n->parent = get_i32(r);
		get(r, n->local.m, sizeof n->local.m);
		n->mesh = get_i32(r);
		n->light = get_i32(r);
		n->camera = get_i32(r);
		uint32_t ni = get_count(r, sizeof(kf_mat4));
		if (ni) {
			n->instances = arr(r, ni, sizeof *n->instances);
			for (uint32_t k = 0; k < ni && !r->bad; k++)
				get(r, n->instances[k].m, sizeof n->instances[k].m);
			n->instance_count = r->bad ? 0 : ni;
		}
		kf_node_kiln *k = &n->kiln;
		k->ref = get_str(r);
		k->gi_volume_json = get_str(r);
		k->reflection_probe_json = get_str(r);
		k->fog_json = get_str(r);
		k->category = get_str(r);
		k->exclude_from_bake = get_u8(r);
		k->two_sided = get_u8(r);
		k->bake_only = get_u8(r);
		k->do_not_bake = get_u8(r);
		k->has_exclude_from_bake = get_u8(r);
		k->has_two_sided = get_u8(r);
		k->has_bake_only = get_u8(r);
		k->has_do_not_bake = get_u8(r);
		n->hidden = get_u8(r);
		/* what the flattener indexes by: parents before children, indices in range */
		r->bad |= !n->name || !n->path || n->parent < -1 || n->parent >= (int32_t)i ||
			n->mesh < -1 || (n->mesh >= 0 && (uint32_t)n->mesh >= s->mesh_count) ||
			n->light < -1 || n->camera < -1;
	}
	uint32_t lights = get_count(r, 4 + 4 + 28);
	s->lights = arr(r, lights, sizeof *s->lights);
	for (uint32_t i = 0; i < lights && !r->bad; i++) {
		kf_light *l = &s->lights[i];
		s->light_count = i + 1;
		l->name = get_str(r);
		uint32_t t = get32(r);
		l->type = t < KF_LIGHT_TYPE_COUNT ? (kf_light_type)t : KF_LIGHT_POINT;
		get(r, l->color, sizeof l->color);
		get(r, &l->intensity, 4);
		get(r, &l->range, 4);
		get(r, &l->inner_cone, 4);
		get(r, &l->outer_cone, 4);
		r->bad |= !l->name || t >= KF_LIGHT_TYPE_COUNT;
	}
	uint32_t cams = get_count(r, 4 + 9);
	s->cameras = arr(r, cams, sizeof *s->cameras);
	for (uint32_t i = 0; i < cams && !r->bad; i++) {
		kf_camera *c = &s->cameras[i];
		s->camera_count = i + 1;
		c->name = get_str(r);
		c->perspective = get_u8(r);
		get(r, &c->yfov, 4);
		get(r, &c->aspect, 4);
		r->bad |= !c->name;
	}
	for (uint32_t i = 0; i < s->node_count && !r->bad; i++)
		r->bad |= (s->nodes[i].light >= 0 && (uint32_t)s->nodes[i].light >= s->light_count) ||
			(s->nodes[i].camera >= 0 && (uint32_t)s->nodes[i].camera >= s->camera_count);
	get_strs(r, &s->warnings, &s->warning_count);
	get_strs(r, &s->ignored, &s->ignored_count);
	return !r->bad && r->p == r->end;
}

int kp_scene_cache_get(const char *dir, const kp_hash *salt, const char *root, kp_file *f,
	kf_error *err)
{
	char path[4096], hex[65];
	entry_path(dir, salt, f->abs, root, path, sizeof path, hex);
	void *buf = NULL;
	size_t len = 0;
	kf_error rerr = {0};
	if (kf_read_file_limited(path, MAX_ENTRY, &buf, &len, &rerr) != 0) {
		if (rerr.id == KF_ERR_NOMEM) {
			*err = rerr;
			return -1;
		}
		return 0; /* none (or unreadable: a miss all the same) */
	}
	const uint8_t *b = buf;
	uint32_t crc = 0;
	if (len < 16 + 32 + 4 || memcmp(b, SCENE_MAGIC, 16) != 0 ||
		(memcpy(&crc, b + len - 4, 4), kf_crc32c(0, b, len - 4) != crc) ||
		memcmp(b + 16, salt->b, sizeof salt->b) != 0) {
		free(buf);
		return 0;
	}
	rd r = { b + 16 + 32, b + len - 4, false, false };
	kf_scene *s = NULL;
	kp_hash *mh = NULL;
	uint64_t *mt = NULL;
	int rc = 0;
	/* the same file, read with the same root, and every file it read as it was then */
	if (!str_is(&r, f->abs) || !str_is(&r, root))
		goto out;
	kp_file_stamp want, now;
	get_stamp(&r, &want);
	if (r.bad || kp_file_stamp_take(f->abs, &now) != 0 || !stamp_same(&want, &now))
		goto out;
	s = kf_calloc(1, sizeof *s);
	if (!s) {
		rc = kf_nomem(err, "%s: its summary", f->path);
		goto out;
	}
	uint32_t nf = get_count(&r, 4);
	s->files = arr(&r, nf, sizeof *s->files);
	for (uint32_t i = 0; i < nf && !r.bad; i++) {
		s->files[i] = get_str(&r);
		s->file_count = i + 1;
		r.bad |= !s->files[i];
	}
	uint32_t no = get_count(&r, 4 + 4 + 32);
	s->opened = arr(&r, no, sizeof *s->opened);
	s->opened_file = arr(&r, no, sizeof *s->opened_file);
	for (uint32_t i = 0; i < no && !r.bad; i++) {
		s->opened[i] = get_str(&r);
		s->opened_count = i + 1;
		s->opened_file[i] = get32(&r);
		kp_file_stamp ws, ns;
		get_stamp(&r, &ws);
		/* through the path it was opened by: a link since pointed elsewhere is another file */
		if (!s->opened[i] || r.bad || s->opened_file[i] >= s->file_count ||
			kp_file_stamp_take(s->opened[i], &ns) != 0 || !stamp_same(&ws, &ns))
			r.bad = true;
	}
	kp_hash hash;
	bool whole = !r.bad && read_summary(&r, s, &hash, &mh, &mt);
	if (r.nomem || (whole && !(s->path = kf_strdup(f->abs)))) {
		rc = kf_nomem(err, "%s: its summary", f->path);
		goto out;
	}
	if (!whole)
		goto out; /* damaged, or another layout: a miss */
	f->scene = s;
	f->hash = hash;
	f->mesh_hashes = mh;
	f->mesh_tris = mt;
	f->stamp = now;
	f->summary = true;
	s = NULL;
	mh = NULL;
	mt = NULL;
	rc = 1;
out:
	if (s) {
		kf_scene_free(s);
		free(s);
	}
	free(mh);
	free(mt);
	free(buf);
	return rc;
}
