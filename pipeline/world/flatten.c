/* flatten.c - loads wads and resolves layers, refnodes and stacked wads into kp_world.
 *
 * Two steps per file, so a prefab used a million times is read and overlaid once:
 *  1. a template: the file's objects relative to its own root (for a manifest, its layers
 *     overlaid by node path, its refnodes and volumes; for a scene, its node hierarchy),
 *     built the first time the file is expanded;
 *  2. expansion: the template's items multiplied by the placing transform; refnode items
 *     recurse. A stack of the files being expanded catches cycles and prints the chain.
 * Instances store a 3x4 transform, a mesh index and a chain index, nothing per-vertex. */
#include "pipeline/world/world.h"

#include <errno.h>
#include <float.h>
#include <pthread.h>
#include <math.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "formats/alloc.h"
#include "formats/sampler.h"
#include "formats/read_file.h"
#include "pipeline/common/map.h"
#include "pipeline/world/flatcache.h"
#include "pipeline/world/scenecache.h"

/* ---- growable arrays ---- */

/* Appends an element to arr (count of them, capacity capv) and is a pointer to it, not
 * initialised; NULL on out of memory, with arr, count and capv unchanged (the caller reports
 * it with kf_nomem). c->grown holds kf_grow's result until it is known not to be NULL. */
#define PUSH(c, arr, count, capv) \
	(((c)->grown = kf_grow((arr), sizeof *(arr), (uint64_t)(count) + 1, &(capv))) == NULL ? NULL \
		: ((arr) = (c)->grown, &(arr)[(count)++]))

/* NULL for NULL, and on out of memory (the caller tells the two apart by s) */
static char *xstrdup(const char *s) { return s ? kf_strdup(s) : NULL; }

/* ---- templates ---- */

typedef enum item_kind { IT_MESH, IT_LIGHT, IT_REF, IT_VOLUME, IT_PROBE, IT_FOG } item_kind;

typedef struct item {
	item_kind kind;
	kf_mat4 local;       /* relative to the template's root */
	kf_flags flags;      /* authored flags, outer objects override inner ones */
	const char *category;
	uint32_t a, b;       /* mesh: kp_mesh; light: scene file, light index; ref: target file */
	char *name;          /* ref: refnode name; light: node path; volume: volume name */
	kf_loc loc;          /* ref and volume: where authored (line 0 for glTF extras) */
	char *what;          /* "scene.gltf: node 'x'" for objects from glTF extras */
	kf_gi_volume *vol;   /* volume definition (owned) */
	kf_reflection_probe probe; /* IT_PROBE: its definition */
	kf_fog fog;          /* IT_FOG: its definition */
	const kf_bake_settings *bake; /* volume: the prefab manifest's settings, or NULL */
	uint32_t src_file;   /* the file that authored the item */
} item;

typedef struct tmpl {
	item *items; uint32_t count; uint64_t cap;
	bool built;
	uint32_t *layers; uint32_t layer_count; /* a manifest's layer files */
	uint8_t lv;          /* has_lv's answer: 0 not asked, 1 no lights or volumes, 2 some, 3 asking */
} tmpl;

typedef struct stack_entry {
	uint32_t file;
	kf_loc loc;          /* where the ref entering this file was written */
	const char *what;
} stack_entry;

typedef struct ctx {
	kp_world *w;
	const kp_world_options *opt;
	uint64_t file_cap, edge_cap, wad_cap, mesh_cap, inst_cap, light_cap, vol_cap, chain_cap,
		warn_cap;
	tmpl *tmpls; uint64_t tmpl_cap;
	kp_strmap file_by_path;
	kp_u64map mesh_by_key, edge_set, chain_by_key;
	kp_strmap volume_names;
	kp_strmap probe_names; /* "wad:name" -> probe index */
	uint64_t probe_cap;
	kp_strmap fog_names;   /* "wad:name" -> fog box index */
	uint64_t fog_cap;
	kp_strmap defer_by_name;  /* kp_world_options.defer_wads -> index */
	struct world_internal *in;
	stack_entry stack[256]; uint32_t depth;
	bool skip_meshes;    /* expanding a wad whose instances come from the flattened-wad cache */
	uint64_t deferred_total; /* instances of deferred wads: in the instance limit as if loaded */
	uint8_t *inside; uint64_t inside_cap; /* by file: resolve_ref found it inside the root */
	uint32_t *stamp; uint64_t stamp_cap; uint32_t stamp_mark; /* wad_fingerprint's visits */
	kf_error *err;
	void *grown;         /* PUSH's temporary */
} ctx;

/* A wad whose instances wait in the flattened-wad cache (kp_world_undefer). */
typedef struct deferred_wad {
	uint32_t wad;
	kp_flat flat;
	uint32_t *mesh, *chain; /* the entry's meshes and chains in this world */
} deferred_wad;

typedef struct world_internal {
	kp_strmap file_by_path;
	tmpl *tmpls; uint32_t tmpl_count;
	deferred_wad *def; uint32_t def_count; uint64_t def_cap;
	uint64_t inst_cap;  /* of kp_world.instances */
	char *flat_dir;
	char *scene_dir;    /* kp_world_options.scene_cache, and what saving there takes */
	kp_hash scene_salt;
	int64_t scene_settle_ns;
	pthread_mutex_t data_lock; /* kp_world_scene_data's */
} world_internal;

/* ---- paths ---- */

/* Lexically normalises dir + "/" + rel (or rel when absolute) into out: "." and ".." removed. */
static void path_join_norm(const char *dir, const char *rel, char *out, size_t outsz)
{
	char buf[PATH_MAX * 2];
	if (rel[0] == '/')
		snprintf(buf, sizeof buf, "%s", rel);
	else
		snprintf(buf, sizeof buf, "%s/%s", dir, rel);
	const char *parts[512];
	size_t lens[512];
	int n = 0;
	for (const char *p = buf; *p;) {
		while (*p == '/')
			p++;
		if (!*p)
			break;
		const char *s = p;
		while (*p && *p != '/')
			p++;
		size_t l = (size_t)(p - s);
		if (l == 1 && s[0] == '.')
			continue;
		if (l == 2 && s[0] == '.' && s[1] == '.') {
			if (n > 0)
				n--;
			continue;
		}
		if (n < 512) {
			parts[n] = s;
			lens[n] = l;
			n++;
		}
	}
	size_t o = 0;
	out[0] = 0;
	for (int i = 0; i < n && o + lens[i] + 2 < outsz; i++) {
		out[o++] = '/';
		memcpy(out + o, parts[i], lens[i]);
		o += lens[i];
	}
	if (o == 0 && outsz > 1)
		out[o++] = '/';
	out[o] = 0;
}

static void path_dir(const char *path, char *out, size_t outsz)
{
	snprintf(out, outsz, "%s", path);
	char *s = strrchr(out, '/');
	if (s && s != out)
		*s = 0;
	else if (s)
		s[1] = 0;
}

static bool path_under(const char *root, const char *abs)
{
	size_t n = strlen(root);
	if (n == 1 && root[0] == '/')
		return true;
	return strncmp(root, abs, n) == 0 && (abs[n] == '/' || abs[n] == 0);
}

/* path_under, for where the file really is too when it exists: a symlink inside the root
 * that points out of it leaves the root (the errors still name the path as written) */
static bool inside_root(const char *root, const char *abs)
{
	if (!path_under(root, abs))
		return false;
	char *real = realpath(abs, NULL);
	if (!real)
		return true; /* not there: the missing-file error says so */
	char *rr = realpath(root, NULL);
	bool in = !rr || path_under(rr, real);
	free(real);
	free(rr);
	return in;
}

static bool ends_with(const char *s, const char *suf)
{
	size_t a = strlen(s), b = strlen(suf);
	return a >= b && strcasecmp(s + a - b, suf) == 0;
}

static kp_file_kind kind_of(const char *path, bool *ok)
{
	*ok = true;
	if (ends_with(path, ".wad.json"))
		return KP_FILE_MANIFEST;
	if (ends_with(path, ".gltf") || ends_with(path, ".glb"))
		return KP_FILE_SCENE;
	if (ends_with(path, ".exr"))
		return KP_FILE_SKY;
	*ok = false;
	return KP_FILE_SCENE;
}

static const char *kind_word(kp_file_kind k)
{
	return k == KP_FILE_MANIFEST ? "wad manifest" : k == KP_FILE_SCENE ? "scene" : "sky EXR";
}

/* ---- file table ---- */

/* The file index of abs in *out, added to the table when new; -1 with c->err on out of memory. */
static int file_add(ctx *c, const char *abs, kp_file_kind kind, uint32_t *out)
{
	uint32_t idx;
	if (kp_strmap_get(&c->file_by_path, abs, &idx)) {
		*out = idx;
		return 0;
	}
	kp_world *w = c->w;
	char *fabs = kf_strdup(abs), *fpath;
	if (path_under(w->root, abs) && strlen(abs) > strlen(w->root))
		fpath = kf_strdup(abs + strlen(w->root) + (strcmp(w->root, "/") ? 1 : 0));
	else
		fpath = kf_strdup(abs);
	/* the template table keeps up with the file table (kp_world_free walks one by the other) */
	tmpl *nt = fabs && fpath ? kf_grow(c->tmpls, sizeof *c->tmpls, (uint64_t)w->file_count + 1, &c->tmpl_cap) : NULL;
	if (nt)
		c->tmpls = nt;
	kp_file *f = nt ? PUSH(c, w->files, w->file_count, c->file_cap) : NULL;
	if (!f) {
		free(fabs);
		free(fpath);
		return kf_nomem(c->err, "%s: file table entry", abs);
	}
	memset(f, 0, sizeof *f);
	f->abs = fabs;
	f->kind = kind;
	f->path = fpath;
	idx = w->file_count - 1;
	memset(&c->tmpls[idx], 0, sizeof c->tmpls[idx]);
	if (kp_strmap_put(&c->file_by_path, abs, idx) != 0) {
		w->file_count--;
		free(fabs);
		free(fpath);
		return kf_nomem(c->err, "%s: file table entry", abs);
	}
	*out = idx;
	return 0;
}

/* 0, or -1 with c->err on out of memory. */
static int edge_add(ctx *c, uint32_t from, uint32_t to, kp_edge_kind kind)
{
	uint64_t key = ((uint64_t)from << 34) | ((uint64_t)to << 2) | (uint64_t)kind;
	if (kp_u64map_get(&c->edge_set, key, NULL))
		return 0;
	kp_edge *e = PUSH(c, c->w->edges, c->w->edge_count, c->edge_cap);
	if (!e || kp_u64map_put(&c->edge_set, key, 1) != 0) {
		if (e)
			c->w->edge_count--;
		return kf_nomem(c->err, "file graph edge %s -> %s", c->w->files[from].path, c->w->files[to].path);
	}
	e->from = from;
	e->to = to;
	e->kind = kind;
	return 0;
}

/* 0, or -1 with c->err on out of memory. */
static int warn(ctx *c, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static int warn(ctx *c, const char *fmt, ...)
{
	char buf[1024];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(buf, sizeof buf, fmt, ap);
	va_end(ap);
	char *d = kf_strdup(buf);
	char **s = d ? PUSH(c, c->w->warnings, c->w->warning_count, c->warn_cap) : NULL;
	if (!s) {
		free(d);
		return kf_nomem(c->err, "warning '%s'", buf);
	}
	*s = d;
	return 0;
}

/* Resolves a path written in file `from` (at loc, or described by what) into a file index,
 * checking that it exists, has a known kind, and stays under the root. */
static int resolve_ref(ctx *c, uint32_t from, const char *rel, kf_loc loc, const char *what,
	bool allow_outside, uint32_t *out)
{
	kp_world *w = c->w;
	char dir[PATH_MAX], abs[PATH_MAX];
	path_dir(w->files[from].abs, dir, sizeof dir);
	path_join_norm(dir, rel, abs, sizeof abs);
#define REF_FAIL(id, ...) (loc.line > 0 ? kf_fail_at(c->err, id, loc.path, loc.line, loc.col, __VA_ARGS__) \
	: kf_fail(c->err, id, __VA_ARGS__))
	/* a file resolved before (a prefab placed by a thousand wads): checked then; the root
	 * check holds for the path, whichever manifest names it */
	uint32_t known;
	if (kp_strmap_get(&c->file_by_path, abs, &known) && (allow_outside || c->opt->allow_outside_root ||
		(known < c->inside_cap && c->inside[known]))) {
		*out = known;
		return 0;
	}
	if (!allow_outside && !c->opt->allow_outside_root && !inside_root(w->root, abs))
		return REF_FAIL(KF_ERR_PATH, "%s%s'%s' leaves the project root %s (set \"allow_outside_root\": "
			"true in the manifest or pass --allow-outside-root)", what ? what : "", what ? ": " : "",
			rel, w->root);
	bool ok;
	kp_file_kind kind = kind_of(abs, &ok);
	if (!ok)
		return REF_FAIL(KF_ERR_SCHEMA, "%s%s'%s' is neither a wad manifest (*.wad.json) nor a scene "
			"(.gltf, .glb)", what ? what : "", what ? ": " : "", rel);
	struct stat st;
	if (stat(abs, &st) != 0 || !S_ISREG(st.st_mode))
		return REF_FAIL(KF_ERR_MISSING, "%s%s%s '%s' not found (%s)", what ? what : "", what ? ": " : "",
			kind_word(kind), rel, abs);
#undef REF_FAIL
	if (file_add(c, abs, kind, out) != 0)
		return -1;
	if (!allow_outside && !c->opt->allow_outside_root) {
		if (*out >= c->inside_cap) {
			uint64_t cap = (uint64_t)*out * 2 + 64;
			uint8_t *ni = kf_realloc(c->inside, cap);
			if (!ni)
				return kf_nomem(c->err, "%s: file table entry", abs);
			memset(ni + c->inside_cap, 0, cap - c->inside_cap);
			c->inside = ni;
			c->inside_cap = cap;
		}
		c->inside[*out] = 1;
	}
	return 0;
}

/* ---- content hashes ---- */

static kp_hash image_hash(const kf_image *im)
{
	kp_hasher h;
	kp_hasher_init(&h);
	kp_hasher_u64(&h, "w", im->width);
	kp_hasher_u64(&h, "h", im->height);
	kp_hasher_field(&h, "rgba", im->rgba, (size_t)im->width * im->height * 4);
	return kp_hasher_final(&h);
}

static void hash_texref(kp_hasher *h, const char *tag, const kf_texture_ref *t, const kp_hash *imgs)
{
	if (t->image < 0) {
		kp_hasher_u64(h, tag, 0);
		return;
	}
	kp_hasher_hash(h, tag, &imgs[t->image]);
	kp_hasher_u64(h, "texcoord", t->texcoord);
	kp_hasher_u64(h, "wrap", (uint64_t)(uint32_t)t->wrap_s << 32 | (uint32_t)t->wrap_t);
	if (t->has_transform) /* only then: keys of untransformed textures stay as they were */
		kp_hasher_field(h, "uv_transform", t->transform, sizeof t->transform);
}

/* Content hash of a material: its factors and the decoded pixels of what it samples. */
static kp_hash material_hash(const kf_material *m, const kp_hash *imgs)
{
	kp_hasher h;
	kp_hasher_init(&h);
	kp_hasher_field(&h, "base", m->base_color, sizeof m->base_color);
	hash_texref(&h, "base_tex", &m->base_color_texture, imgs);
	kp_hasher_field(&h, "emissive", m->emissive, sizeof m->emissive);
	hash_texref(&h, "emissive_tex", &m->emissive_texture, imgs);
	kp_hasher_u64(&h, "double_sided", m->double_sided);
	if (m->alpha_mode != KF_ALPHA_OPAQUE) { /* only then: opaque materials keep their keys */
		kp_hasher_u64(&h, "alpha_mode", m->alpha_mode);
		if (m->alpha_mode == KF_ALPHA_MASK)
			kp_hasher_field(&h, "alpha_cutoff", &m->alpha_cutoff, sizeof m->alpha_cutoff);
	}
	return kp_hasher_final(&h);
}

static kp_hash default_material_hash(void)
{
	return kp_hash_bytes("kiln default material", 21);
}

/* Content hash of a mesh: the decoded attributes and indices of every primitive and its
 * material's content hash. File bytes are not used: re-exporting the same mesh, or moving
 * it to another file, must not rebake anything. */
static kp_hash mesh_hash(const kf_mesh *m, const kp_hash *mats)
{
	kp_hasher h;
	kp_hasher_init(&h);
	kp_hasher_u64(&h, "prims", m->primitive_count);
	for (uint32_t p = 0; p < m->primitive_count; p++) {
		const kf_primitive *pr = &m->primitives[p];
		size_t n = pr->vertex_count;
		kp_hasher_field(&h, "pos", pr->positions, n * 12);
		kp_hasher_field(&h, "nrm", pr->normals, n * 12);
		kp_hasher_field(&h, "uv", pr->uvs, n * 8);
		kp_hasher_field(&h, "col", pr->colors, n * 16);
		kp_hasher_field(&h, "idx", pr->indices, (size_t)pr->index_count * 4);
		kp_hash mh = pr->material >= 0 ? mats[pr->material] : default_material_hash();
		kp_hasher_hash(&h, "mat", &mh);
	}
	return kp_hasher_final(&h);
}

/* The content hash and triangle count of every mesh of s, in (*mh)[i] and (*mt)[i] (malloc'd).
 * 0, or -1 with err when out of memory. */
static int scene_hashes(const kf_scene *s, const char *what, kp_hash **mh, uint64_t **mt, kf_error *err)
{
	kp_hash *imgs = kf_calloc((size_t)s->image_count + 1, sizeof *imgs);
	kp_hash *mats = kf_calloc((size_t)s->material_count + 1, sizeof *mats);
	*mh = kf_calloc((size_t)s->mesh_count + 1, sizeof **mh);
	*mt = kf_calloc((size_t)s->mesh_count + 1, sizeof **mt);
	if (!imgs || !mats || !*mh || !*mt) {
		free(imgs);
		free(mats);
		return kf_nomem(err, "%s: hashes of %u meshes, %u materials and %u images", what,
			s->mesh_count, s->material_count, s->image_count);
	}
	for (uint32_t i = 0; i < s->image_count; i++)
		imgs[i] = image_hash(&s->images[i]);
	for (uint32_t i = 0; i < s->material_count; i++)
		mats[i] = material_hash(&s->materials[i], imgs);
	for (uint32_t i = 0; i < s->mesh_count; i++) {
		const kf_mesh *m = &s->meshes[i];
		(*mh)[i] = mesh_hash(m, mats);
		for (uint32_t p = 0; p < m->primitive_count; p++)
			(*mt)[i] += m->primitives[p].index_count / 3;
	}
	free(imgs);
	free(mats);
	return 0;
}

/* ---- loading a file's content ---- */

static int load_file(ctx *c, uint32_t fi)
{
	kp_world *w = c->w;
	kp_file *f = &w->files[fi];
	if (f->manifest || f->scene)
		return 0;
	if (f->kind == KP_FILE_MANIFEST) {
		f->manifest = kf_calloc(1, sizeof *f->manifest);
		if (!f->manifest)
			return kf_nomem(c->err, "%s: manifest", f->path);
		/* read once: parsed and hashed from the same bytes (a thousand wads) */
		void *buf;
		size_t len;
		if (kf_read_file(f->abs, &buf, &len, c->err) != 0)
			return -1;
		int rc = kf_manifest_parse(f->abs, buf, len, f->manifest, c->err);
		if (rc == 0)
			f->hash = kp_hash_bytes(buf, len);
		free(buf);
		return rc;
	}
	if (f->kind == KP_FILE_SCENE) {
		/* the files it names stay inside the root, unless outside is allowed or it is itself
		 * outside (a layer a manifest allowed there) */
		f->root_limited = !c->opt->allow_outside_root && inside_root(w->root, f->abs);
		const char *root = f->root_limited ? w->root : NULL;
		int hit = 0;
		if (c->opt->scene_cache &&
			(hit = kp_scene_cache_get(c->opt->scene_cache, &c->opt->flat_salt, root ? root : "", f, c->err)) < 0)
			return -1;
		if (!hit) {
			kp_file_stamp_take(f->abs, &f->stamp); /* before the read: an edit after it shows */
			f->scene = kf_calloc(1, sizeof *f->scene);
			if (!f->scene)
				return kf_nomem(c->err, "%s: scene", f->path);
			if (kf_scene_load_in(f->abs, root, f->scene, c->err) != 0 ||
				scene_hashes(f->scene, f->path, &f->mesh_hashes, &f->mesh_tris, c->err) != 0 ||
				kp_hash_file(f->abs, &f->hash, c->err) != 0)
				return -1;
		}
		for (uint32_t i = 0; i < f->scene->warning_count; i++)
			if (warn(c, "%s", f->scene->warnings[i]) != 0) /* the loader's warnings name the file */
				return -1;
		return 0;
	}
	return kp_hash_file(f->abs, &f->hash, c->err);
}

/* ---- templates ---- */

/* The kp_mesh index of mesh mi of file fi in *out; -1 with c->err on out of memory. */
static int mesh_get(ctx *c, uint32_t fi, uint32_t mi, uint32_t *out)
{
	uint64_t key = (uint64_t)fi << 32 | mi;
	uint32_t idx;
	if (kp_u64map_get(&c->mesh_by_key, key, &idx)) {
		*out = idx;
		return 0;
	}
	kp_world *w = c->w;
	const kf_mesh *m = &w->files[fi].scene->meshes[mi];
	kp_mesh *km = PUSH(c, w->meshes, w->mesh_count, c->mesh_cap);
	if (!km)
		return kf_nomem(c->err, "%s: mesh '%s'", w->files[fi].path, m->name);
	km->file = fi;
	km->mesh = mi;
	km->hash = w->files[fi].mesh_hashes[mi];
	km->bounds = m->bounds;
	km->tri_count = w->files[fi].mesh_tris[mi];
	idx = w->mesh_count - 1;
	if (kp_u64map_put(&c->mesh_by_key, key, idx) != 0) {
		w->mesh_count--;
		return kf_nomem(c->err, "%s: mesh '%s'", w->files[fi].path, m->name);
	}
	*out = idx;
	return 0;
}

/* Authored flags of `outer` override those of `inner` (a refnode's or parent's word is
 * final for everything inside it); unset ones leave inner's. */
static kf_flags flags_over(kf_flags inner, const kf_flags *outer)
{
#define F(x) if (outer->has_##x) { inner.x = outer->x; inner.has_##x = true; }
	F(exclude_from_bake) F(two_sided) F(bake_only) F(do_not_bake)
#undef F
	return inner;
}

static kf_flags flags_of_kiln(const kf_node_kiln *k)
{
	kf_flags f = {0};
#define F(x) f.x = k->x; f.has_##x = k->has_##x;
	F(exclude_from_bake) F(two_sided) F(bake_only) F(do_not_bake)
#undef F
	return f;
}

typedef struct onode {
	const char *path;
	const char *name;   /* the node's own name (its path's last part, unless the name has a '/') */
	int32_t parent;
	kf_mat4 local;
	uint32_t mesh_file; int32_t mesh;
	const kf_mat4 *instances; uint32_t instance_count;
	uint32_t light_file; int32_t light;
	uint32_t ref_file; const char *ref;        /* kiln.ref and the file it was written in */
	uint32_t vol_file; const char *vol_json;
	uint32_t probe_file; const char *probe_json;
	uint32_t fog_file; const char *fog_json;
	const char *category;
	kf_flags flags;
	bool hidden;
} onode;

/* A new zeroed item of t; NULL with c->err on out of memory. */
static item *item_push(ctx *c, tmpl *t, item_kind kind, uint32_t src)
{
	item *it = PUSH(c, t->items, t->count, t->cap);
	if (!it) {
		kf_nomem(c->err, "%s: template item %u", c->w->files[src].path, t->count);
		return NULL;
	}
	memset(it, 0, sizeof *it);
	it->kind = kind;
	it->src_file = src;
	return it;
}

/* Overlays the scenes of `layers` (file indices, in order) by node path into items of t. */

/* An item of a node's extras that takes the node's name (a reflection probe, a fog box: the
 * name is theirs, and one in index.json), placed at local, named in messages by what; NULL
 * with c->err set on a bad name or no memory. */
static item *named_item(ctx *c, tmpl *t, item_kind kind, const onode *o, uint32_t file,
	const kf_mat4 *local, const char *what, const char *kind_name)
{
	if (kf_name_check(what, o->name, c->err) != 0) {
		kf_error_prefix(c->err, "the %s takes its node's name", kind_name);
		return NULL;
	}
	item *it = item_push(c, t, kind, file);
	if (!it)
		return NULL;
	it->local = *local;
	it->name = kf_strdup(o->name);
	it->what = it->name ? kf_strdup(what) : NULL;
	if (!it->what) {
		kf_nomem(c->err, "%s: %s", what, kind_name);
		return NULL;
	}
	return it;
}

static int overlay_scenes(ctx *c, uint32_t owner, const uint32_t *layers, uint32_t layer_count,
	bool allow_outside, tmpl *t)
{
	kp_world *w = c->w;
	onode *on = NULL;
	uint64_t on_cap = 0;
	uint32_t on_count = 0;
	kp_strmap by_path = {0};
	int rc = 0;
	for (uint32_t li = 0; li < layer_count && rc == 0; li++) {
		uint32_t fi = layers[li];
		const kf_scene *s = w->files[fi].scene;
		for (uint32_t ni = 0; ni < s->node_count && rc == 0; ni++) {
			const kf_node *n = &s->nodes[ni];
			uint32_t oi;
			onode *o;
			/* one layer overrides nothing: its nodes are the onodes, in order, and a parent's
			 * index is its own (paths are unique within a scene) */
			bool one = layer_count == 1;
			if (!one && kp_strmap_get(&by_path, n->path, &oi)) {
				o = &on[oi]; /* a later layer overrides transform and flags */
				o->local = n->local;
				o->flags = flags_over(o->flags, &(kf_flags){0});
				kf_flags nf = flags_of_kiln(&n->kiln);
				o->flags = flags_over(o->flags, &nf);
				o->hidden = n->hidden;
			} else {
				o = PUSH(c, on, on_count, on_cap);
				if (!o) {
					rc = kf_nomem(c->err, "%s: node '%s'", w->files[fi].path, n->path);
					break;
				}
				memset(o, 0, sizeof *o);
				oi = on_count - 1;
				o->path = n->path;
				o->name = n->name;
				o->local = n->local;
				o->mesh = o->light = -1;
				o->flags = flags_of_kiln(&n->kiln);
				o->hidden = n->hidden;
				o->parent = -1;
				uint32_t pi;
				if (one)
					o->parent = n->parent;
				else if (n->parent >= 0 && kp_strmap_get(&by_path, s->nodes[n->parent].path, &pi))
					o->parent = (int32_t)pi;
				if (!one && kp_strmap_put(&by_path, n->path, oi) != 0) {
					rc = kf_nomem(c->err, "%s: node '%s'", w->files[fi].path, n->path);
					break;
				}
			}
			if (n->mesh >= 0) {
				o->mesh_file = fi;
				o->mesh = n->mesh;
				o->instances = n->instances;
				o->instance_count = n->instance_count;
			}
			if (n->light >= 0) {
				o->light_file = fi;
				o->light = n->light;
			}
			if (n->kiln.ref) {
				o->ref_file = fi;
				o->ref = n->kiln.ref;
			}
			if (n->kiln.gi_volume_json) {
				o->vol_file = fi;
				o->vol_json = n->kiln.gi_volume_json;
			}
			if (n->kiln.reflection_probe_json) {
				o->probe_file = fi;
				o->probe_json = n->kiln.reflection_probe_json;
			}
			if (n->kiln.fog_json) {
				o->fog_file = fi;
				o->fog_json = n->kiln.fog_json;
			}
			if (n->kiln.category)
				o->category = n->kiln.category;
		}
	}
	/* world (template-space) transforms and inherited flags, parents first */
	kf_mat4 *tw = NULL;
	if (rc == 0 && !(tw = kf_mallocarray((size_t)on_count + 1, sizeof *tw)))
		rc = kf_nomem(c->err, "%s: transforms of %u nodes", w->files[owner].path, on_count);
	for (uint32_t i = 0; i < on_count && rc == 0; i++) {
		onode *o = &on[i];
		if (o->parent >= 0) {
			tw[i] = kf_mat4_mul(&tw[o->parent], &o->local);
			o->flags = flags_over(o->flags, &on[o->parent].flags);
			o->hidden = o->hidden || on[o->parent].hidden;
			if (!o->category)
				o->category = on[o->parent].category;
		} else {
			tw[i] = o->local;
		}
		if (o->hidden)
			continue;
		char what[1024];
		if (o->mesh >= 0) {
			uint32_t mi = 0;
			if (mesh_get(c, o->mesh_file, (uint32_t)o->mesh, &mi) != 0) {
				rc = -1;
				break;
			}
			uint32_t n = o->instance_count ? o->instance_count : 1;
			for (uint32_t k = 0; k < n; k++) {
				item *it = item_push(c, t, IT_MESH, o->mesh_file);
				if (!it) {
					rc = -1;
					break;
				}
				it->local = o->instance_count ? kf_mat4_mul(&tw[i], &o->instances[k]) : tw[i];
				it->flags = o->flags;
				it->a = mi;
			}
			if (rc != 0)
				break;
		}
		if (o->light >= 0) {
			item *it = item_push(c, t, IT_LIGHT, o->light_file);
			if (!it) {
				rc = -1;
				break;
			}
			it->local = tw[i];
			it->flags = o->flags;
			it->category = o->category;
			it->a = o->light_file;
			it->b = (uint32_t)o->light;
			if (!(it->name = kf_strdup(o->path))) {
				rc = kf_nomem(c->err, "%s: light node '%s'", w->files[o->light_file].path, o->path);
				break;
			}
		}
		if (o->ref) {
			snprintf(what, sizeof what, "%s: node '%s': kiln.ref", w->files[o->ref_file].path, o->path);
			uint32_t target;
			kf_loc noloc = {0};
			if (resolve_ref(c, o->ref_file, o->ref, noloc, what, allow_outside, &target) != 0) {
				rc = -1;
				break;
			}
			item *it = NULL;
			if (edge_add(c, o->ref_file, target, KP_EDGE_REFNODE) != 0 ||
				!(it = item_push(c, t, IT_REF, o->ref_file))) {
				rc = -1;
				break;
			}
			it->local = tw[i];
			it->flags = o->flags;
			it->category = o->category;
			it->a = target;
			const char *base = strrchr(o->path, '/');
			it->name = kf_strdup(base ? base + 1 : o->path);
			it->what = it->name ? kf_strdup(what) : NULL;
			if (!it->what) {
				rc = kf_nomem(c->err, "%s", what);
				break;
			}
		}
		if (o->vol_json) {
			snprintf(what, sizeof what, "%s: node '%s'", w->files[o->vol_file].path, o->path);
			kf_gi_volume *v = kf_calloc(1, sizeof *v);
			if (!v) {
				rc = kf_nomem(c->err, "%s: GI volume", what);
				break;
			}
			if (kf_gi_volume_parse_extras(what, o->vol_json, v, c->err) != 0) {
				kf_gi_volume_free(v);
				free(v);
				rc = -1;
				break;
			}
			if (!kf_mat4_valid(&tw[i])) {
				kf_gi_volume_free(v);
				free(v);
				rc = kf_fail(c->err, KF_ERR_TRANSFORM, "%s: the GI volume's transform is degenerate "
					"(zero scale or not finite)", what);
				break;
			}
			const char *vname = v->name ? v->name : o->name;
			if (!v->name && kf_name_check(what, vname, c->err) != 0) {
				/* the node's name becomes the volume's, and so a file name */
				kf_error_prefix(c->err, "the GI volume takes its node's name");
				kf_gi_volume_free(v);
				free(v);
				rc = -1;
				break;
			}
			item *it = item_push(c, t, IT_VOLUME, o->vol_file);
			if (!it) {
				kf_gi_volume_free(v);
				free(v);
				rc = -1;
				break;
			}
			it->local = tw[i];
			it->vol = v;
			it->name = kf_strdup(vname);
			it->what = it->name ? kf_strdup(what) : NULL;
			if (!it->what) {
				rc = kf_nomem(c->err, "%s: GI volume '%s'", what, vname);
				break;
			}
		}
		if (o->probe_json) {
			snprintf(what, sizeof what, "%s: node '%s'", w->files[o->probe_file].path, o->path);
			kf_reflection_probe pr;
			item *it = NULL;
			if (kf_reflection_probe_parse_extras(what, o->probe_json, &pr, c->err) != 0 ||
				!(it = named_item(c, t, IT_PROBE, o, o->probe_file, &tw[i], what, "reflection probe"))) {
				rc = -1;
				break;
			}
			it->probe = pr;
		}
		if (o->fog_json) {
			snprintf(what, sizeof what, "%s: node '%s'", w->files[o->fog_file].path, o->path);
			kf_fog fg;
			item *it = NULL;
			if (kf_fog_parse_extras(what, o->fog_json, &fg, c->err) != 0 ||
				!(it = named_item(c, t, IT_FOG, o, o->fog_file, &tw[i], what, "fog box"))) {
				rc = -1;
				break;
			}
			it->fog = fg;
		}
	}
	free(tw);
	free(on);
	kp_strmap_free(&by_path);
	return rc;
}

static int build_template(ctx *c, uint32_t fi)
{
	kp_world *w = c->w;
	if (c->tmpls[fi].built)
		return 0;
	if (load_file(c, fi) != 0)
		return -1;
	kp_file *f = &w->files[fi];
	tmpl t = {0};
	int rc = 0;
	if (f->kind == KP_FILE_SCENE) {
		rc = overlay_scenes(c, fi, &fi, 1, false, &t);
	} else if (f->kind == KP_FILE_MANIFEST) {
		const kf_manifest *m = f->manifest;
		uint32_t *layers = kf_mallocarray((size_t)m->layer_count + 1, sizeof *layers);
		if (!layers)
			rc = kf_nomem(c->err, "%s: %u layers", f->path, m->layer_count);
		for (uint32_t i = 0; i < m->layer_count && rc == 0; i++) {
			const kf_path_ref *pr = &m->layers[i];
			if (resolve_ref(c, fi, pr->path, pr->loc, "layer", m->allow_outside_root, &layers[i]) != 0) {
				rc = -1;
				break;
			}
			if (w->files[layers[i]].kind != KP_FILE_SCENE) {
				rc = kf_fail_at(c->err, KF_ERR_SCHEMA, pr->loc.path, pr->loc.line, pr->loc.col,
					"layer '%s' must be a .gltf or .glb scene", pr->path);
				break;
			}
			if (edge_add(c, fi, layers[i], KP_EDGE_LAYER) != 0) {
				rc = -1;
				break;
			}
			if (load_file(c, layers[i]) != 0) {
				kf_error_prefix(c->err, "%s:%d:%d: in layer '%s'", pr->loc.path, pr->loc.line,
					pr->loc.col, pr->path);
				rc = -1;
			}
		}
		if (rc == 0)
			rc = overlay_scenes(c, fi, layers, m->layer_count, m->allow_outside_root, &t);
		t.layers = layers;
		t.layer_count = layers && rc == 0 ? m->layer_count : 0;
		f = &w->files[fi];
		m = f->manifest;
		for (uint32_t i = 0; i < m->refnode_count && rc == 0; i++) {
			const kf_refnode *r = &m->refnodes[i];
			uint32_t target;
			if (resolve_ref(c, fi, r->ref, r->loc, NULL, m->allow_outside_root, &target) != 0) {
				rc = -1;
				break;
			}
			item *it = NULL;
			if (edge_add(c, fi, target, KP_EDGE_REFNODE) != 0 || !(it = item_push(c, &t, IT_REF, fi))) {
				rc = -1;
				break;
			}
			it->local = r->transform;
			it->flags = r->flags;
			it->category = r->category;
			it->a = target;
			it->loc = r->loc;
			if (!(it->name = kf_strdup(r->name))) {
				rc = kf_nomem(c->err, "%s: refnode '%s'", w->files[fi].path, r->name);
				break;
			}
		}
		for (uint32_t i = 0; i < m->volume_count && rc == 0; i++) {
			const kf_gi_volume *v = &m->volumes[i];
			item *it = item_push(c, &t, IT_VOLUME, fi);
			if (!it) {
				rc = -1;
				break;
			}
			it->local = v->transform;
			it->vol = NULL; /* borrowed from the manifest: found again by index */
			it->b = i;
			it->loc = v->loc;
			it->bake = &m->bake;
			if (!(it->name = kf_strdup(v->name))) {
				rc = kf_nomem(c->err, "%s: GI volume '%s'", w->files[fi].path, v->name);
				break;
			}
		}
	}
	c->tmpls[fi] = t;
	c->tmpls[fi].built = true;
	return rc;
}

/* ---- expansion ---- */

/* The chain of parent followed by file in *out; -1 with c->err on out of memory. */
static int chain_child(ctx *c, uint32_t parent, uint32_t file, uint32_t *out)
{
	kp_world *w = c->w;
	uint64_t key = parent == UINT32_MAX ? ((uint64_t)0xffffffffu << 32 | file) : ((uint64_t)parent << 32 | file);
	uint32_t idx;
	if (kp_u64map_get(&c->chain_by_key, key, &idx)) {
		*out = idx;
		return 0;
	}
	kp_chain *ch = PUSH(c, w->chains, w->chain_count, c->chain_cap);
	if (!ch)
		return kf_nomem(c->err, "%s: file chain", w->files[file].path);
	uint32_t pn = parent == UINT32_MAX ? 0 : w->chains[parent].file_count;
	ch->files = kf_mallocarray((size_t)pn + 1, sizeof *ch->files);
	if (!ch->files) {
		w->chain_count--;
		return kf_nomem(c->err, "%s: file chain of %u files", w->files[file].path, pn + 1);
	}
	if (pn)
		memcpy(ch->files, w->chains[parent].files, pn * sizeof *ch->files);
	ch->files[pn] = file;
	ch->file_count = pn + 1;
	idx = w->chain_count - 1;
	if (kp_u64map_put(&c->chain_by_key, key, idx) != 0) {
		free(ch->files);
		w->chain_count--;
		return kf_nomem(c->err, "%s: file chain of %u files", w->files[file].path, pn + 1);
	}
	*out = idx;
	return 0;
}

static int cycle_error(ctx *c, uint32_t target, kf_loc loc, const char *what)
{
	kp_world *w = c->w;
	char buf[1800];
	size_t o = 0;
	uint32_t start = 0;
	for (uint32_t i = 0; i < c->depth; i++)
		if (c->stack[i].file == target)
			start = i;
	o += (size_t)snprintf(buf + o, sizeof buf - o, "%s", w->files[c->stack[start].file].path);
	for (uint32_t i = start + 1; i <= c->depth && o < sizeof buf; i++) {
		const stack_entry *e = i < c->depth ? &c->stack[i] : NULL;
		uint32_t f = e ? e->file : target;
		kf_loc l = e ? e->loc : loc;
		const char *wh = e ? e->what : what;
		if (l.line > 0)
			o += (size_t)snprintf(buf + o, sizeof buf - o, " -> %s (%s:%d:%d)", w->files[f].path,
				l.path, l.line, l.col);
		else
			o += (size_t)snprintf(buf + o, sizeof buf - o, " -> %s (%s)", w->files[f].path,
				wh ? wh : "?");
	}
	if (loc.line > 0)
		return kf_fail_at(c->err, KF_ERR_CYCLE, loc.path, loc.line, loc.col, "refnode cycle: %s", buf);
	return kf_fail(c->err, KF_ERR_CYCLE, "%s: refnode cycle: %s", what ? what : "?", buf);
}

/* World transforms and what they place must stay within a 32-bit float's range: the bake's
 * triangles and lights (kp_bake_tri), surfels and the runtime's sampling are single precision,
 * so a translation of 1e39, or a product of refnodes that overflows, would silently become
 * infinite there. The index of the first element of m (column-major) beyond it; else 16 when
 * ext (may be NULL: half extents, local |x|, |y|, |z| at most these) can reach beyond it through
 * m (bounded by |t| + |M| ext per world axis, *val that bound); else -1. */
static int float_overflow(const kf_mat4 *m, const double *ext, double *val)
{
	for (int i = 0; i < 16; i++)
		if (!(fabs(m->m[i]) <= FLT_MAX)) {
			*val = m->m[i];
			return i;
		}
	if (ext)
		for (int r = 0; r < 3; r++) {
			double x = fabs(m->m[12 + r]) + fabs(m->m[r]) * ext[0] + fabs(m->m[4 + r]) * ext[1] +
				fabs(m->m[8 + r]) * ext[2];
			if (!(x <= FLT_MAX)) {
				*val = x;
				return 16;
			}
		}
	return -1;
}

/* The error for float_overflow's answer el, naming where the item was authored (file:line:col,
 * or the glTF node, or the file) and the refnode path it was placed through. */
static int overflow_fail(ctx *c, const item *it, uint32_t fi, const char *kind, const char *name,
	const char *prefix, int el, double val)
{
	char what[160];
	if (el < 16)
		snprintf(what, sizeof what, "element %d of its world matrix (column-major) is %g", el, val);
	else
		snprintf(what, sizeof what, "its world coordinates reach %g", val);
	char via[1100] = "";
	if (prefix[0])
		snprintf(via, sizeof via, " (placed as '%s')", prefix);
	if (it->loc.line > 0)
		return kf_fail_at(c->err, KF_ERR_TRANSFORM, it->loc.path, it->loc.line, it->loc.col,
			"%s '%s'%s: %s, beyond a 32-bit float's range (%g): kiln's geometry is single precision",
			kind, name, via, what, (double)FLT_MAX);
	return kf_fail(c->err, KF_ERR_TRANSFORM, "%s: %s '%s'%s: %s, beyond a 32-bit float's range "
		"(%g): kiln's geometry is single precision", it->what ? it->what : c->w->files[fi].path,
		kind, name, via, what, (double)FLT_MAX);
}

static int add_volume(ctx *c, const item *it, const kf_mat4 *W, const char *prefix, uint16_t wad,
	uint32_t chain)
{
	kp_world *w = c->w;
	const kf_gi_volume *src = it->vol ? it->vol : &w->files[it->src_file].manifest->volumes[it->b];
	char name[1024];
	if (prefix[0])
		snprintf(name, sizeof name, "%s/%s", prefix, it->name);
	else
		snprintf(name, sizeof name, "%s", it->name);
	char key[1100];
	snprintf(key, sizeof key, "%u:%s", wad, name);
	uint32_t prev;
	if (kp_strmap_get(&c->volume_names, key, &prev)) {
		const kp_volume *pv = &w->volumes[prev];
		char where[600];
		if (pv->loc.line > 0)
			snprintf(where, sizeof where, "%s:%d:%d", pv->loc.path, pv->loc.line, pv->loc.col);
		else
			snprintf(where, sizeof where, "%s", w->files[pv->file].path);
		if (it->loc.line > 0)
			return kf_fail_at(c->err, KF_ERR_DUPLICATE, it->loc.path, it->loc.line, it->loc.col,
				"GI volume '%s' is already defined in wad '%s' (at %s)", name, w->wads[wad].name, where);
		return kf_fail(c->err, KF_ERR_DUPLICATE, "%s: GI volume '%s' is already defined in wad '%s' (at %s)",
			it->what ? it->what : w->files[it->src_file].path, name, w->wads[wad].name, where);
	}
	if (!kf_mat4_valid(W)) {
		if (it->loc.line > 0)
			return kf_fail_at(c->err, KF_ERR_TRANSFORM, it->loc.path, it->loc.line, it->loc.col,
				"GI volume '%s' has a degenerate world transform", name);
		return kf_fail(c->err, KF_ERR_TRANSFORM, "%s: GI volume '%s' has a degenerate world transform",
			it->what ? it->what : "?", name);
	}
	{
		const double unit[3] = {1, 1, 1}; /* the box is W applied to [-1,1]^3 */
		double val;
		int el = float_overflow(W, unit, &val);
		if (el >= 0)
			return overflow_fail(c, it, it->src_file, "GI volume", name, "", el, val);
	}
	kp_volume *v = PUSH(c, w->volumes, w->volume_count, c->vol_cap);
	if (!v)
		return kf_nomem(c->err, "wad '%s': GI volume '%s'", w->wads[wad].name, name);
	memset(v, 0, sizeof *v);
	if (!(v->name = kf_strdup(name))) {
		w->volume_count--;
		return kf_nomem(c->err, "wad '%s': GI volume '%s'", w->wads[wad].name, name);
	}
	v->wad = wad;
	v->chain = chain;
	v->file = it->src_file;
	v->loc = it->loc;
	if (v->loc.line == 0 && it->what)
		v->loc.path = it->what; /* glTF extras: "scene.gltf: node 'x'" (the template owns it) */
	v->def = *src;
	v->def.name = NULL;
	memset(&v->def.bake, 0, sizeof v->def.bake);
	v->def.transform = *W;
	kf_bake_settings_defaults(&v->bake);
	if (kf_bake_settings_merge(&v->bake, &w->wads[wad].bake, c->err) != 0 ||
		(it->bake && it->bake != &w->files[w->wads[wad].file].manifest->bake &&
		kf_bake_settings_merge(&v->bake, it->bake, c->err) != 0) ||
		kf_bake_settings_merge(&v->bake, &src->bake, c->err) != 0)
		return -1;
	/* from here the volume is complete: a failure leaves it in the table, to be freed */
	if (w->wads[wad].sky_file >= 0 && !(v->sky_abs = kf_strdup(w->files[w->wads[wad].sky_file].abs)))
		return kf_nomem(c->err, "wad '%s': GI volume '%s': sky path", w->wads[wad].name, name);
	if (kp_strmap_put(&c->volume_names, key, w->volume_count - 1) != 0)
		return kf_nomem(c->err, "wad '%s': GI volume '%s'", w->wads[wad].name, name);
	return 0;
}

/* The name of a node-named object of a wad (a reflection probe, a fog box: its refnodes'
 * prefix and the node's name) into name[1024] and its key in names ("wad:name") into
 * key[1100]; fails on a name the wad has (whats: the what of each object so far, by index)
 * and on a transform no float holds. */
static int node_object(ctx *c, const item *it, const kf_mat4 *W, const char *prefix, uint16_t wad,
	const kp_strmap *names, const char *kind, const char *(*what_of)(const kp_world *, uint32_t),
	char *name, char *key)
{
	kp_world *w = c->w;
	snprintf(name, 1024, "%s%s%s", prefix, prefix[0] ? "/" : "", it->name);
	snprintf(key, 1100, "%u:%s", wad, name);
	uint32_t prev;
	if (kp_strmap_get(names, key, &prev))
		return kf_fail(c->err, KF_ERR_DUPLICATE, "%s: %s '%s' is already defined in wad '%s' (at %s)",
			it->what, kind, name, w->wads[wad].name, what_of(w, prev));
	double val;
	int el = float_overflow(W, NULL, &val);
	if (el >= 0)
		return overflow_fail(c, it, it->src_file, kind, name, "", el, val);
	return 0;
}

static const char *probe_what(const kp_world *w, uint32_t i)
{
	return w->probes[i].what;
}

static const char *fog_box_what(const kp_world *w, uint32_t i)
{
	return w->fog_boxes[i].what;
}

static int add_probe(ctx *c, const item *it, const kf_mat4 *W, const char *prefix, uint16_t wad)
{
	kp_world *w = c->w;
	char name[1024], key[1100];
	if (node_object(c, it, W, prefix, wad, &c->probe_names, "reflection probe", probe_what, name, key))
		return -1;
	if (it->probe.box && !kf_mat4_valid(W))
		return kf_fail(c->err, KF_ERR_TRANSFORM, "%s: reflection probe '%s': its box's transform "
			"is degenerate (zero scale or not finite)", it->what, name);
	kp_probe *p = PUSH(c, w->probes, w->probe_count, c->probe_cap);
	if (!p)
		return kf_nomem(c->err, "wad '%s': reflection probe '%s'", w->wads[wad].name, name);
	memset(p, 0, sizeof *p);
	p->name = kf_strdup(name);
	p->what = kf_strdup(it->what);
	if (!p->name || !p->what)
		return kf_nomem(c->err, "wad '%s': reflection probe '%s'", w->wads[wad].name, name);
	p->wad = wad;
	p->file = it->src_file;
	p->world = *W;
	p->def = it->probe;
	if (kp_strmap_put(&c->probe_names, key, w->probe_count - 1) != 0)
		return kf_nomem(c->err, "wad '%s': reflection probe '%s'", w->wads[wad].name, name);
	return 0;
}

static int add_fog(ctx *c, const item *it, const kf_mat4 *W, const char *prefix, uint16_t wad)
{
	kp_world *w = c->w;
	char name[1024], key[1100];
	if (node_object(c, it, W, prefix, wad, &c->fog_names, "fog box", fog_box_what, name, key))
		return -1;
	kf_mat4 inv;
	if (!kf_mat4_valid(W) || !kf_mat4_inverse_affine(W, &inv))
		return kf_fail(c->err, KF_ERR_TRANSFORM, "%s: fog box '%s': its transform is degenerate "
			"(zero scale or not finite): the box holds no fog", it->what, name);
	kp_fog_box *f = PUSH(c, w->fog_boxes, w->fog_box_count, c->fog_cap);
	if (!f)
		return kf_nomem(c->err, "wad '%s': fog box '%s'", w->wads[wad].name, name);
	memset(f, 0, sizeof *f);
	f->name = kf_strdup(name);
	f->what = kf_strdup(it->what);
	if (!f->name || !f->what)
		return kf_nomem(c->err, "wad '%s': fog box '%s'", w->wads[wad].name, name);
	f->wad = wad;
	f->file = it->src_file;
	f->world = *W;
	f->inv = inv;
	f->def = it->fog;
	f->bounds = kf_aabb_empty();
	for (int k = 0; k < 8; k++) {
		kf_vec3 p = kf_mat4_point(W, kf_v3(k & 1 ? 1 : -1, k & 2 ? 1 : -1, k & 4 ? 1 : -1));
		kf_aabb_add(&f->bounds, p);
	}
	if (kp_strmap_put(&c->fog_names, key, w->fog_box_count - 1) != 0)
		return kf_nomem(c->err, "wad '%s': fog box '%s'", w->wads[wad].name, name);
	return 0;
}

/* Each probe's volume: the one the runtime samples at its capture point. A probe in no
 * volume is an error: its cubemap is rendered from a volume's bake. */
static int assign_probes(kp_world *w, kf_error *err)
{
	if (w->probe_count == 0)
		return 0;
	kf_mat4 *inv = kf_mallocarray((size_t)w->volume_count + 1, sizeof *inv);
	if (!inv)
		return kf_nomem(err, "the boxes of %u GI volumes", w->volume_count);
	for (uint32_t v = 0; v < w->volume_count; v++)
		if (!kf_mat4_inverse_affine(&w->volumes[v].def.transform, &inv[v])) {
			/* degenerate (add_volume refuses it first): maps every point to infinity, so it
			 * contains none */
			memset(&inv[v], 0, sizeof inv[v]);
			inv[v].m[12] = inv[v].m[13] = inv[v].m[14] = INFINITY;
			inv[v].m[15] = 1;
		}
	int rc = 0;
	for (uint32_t i = 0; i < w->probe_count && rc == 0; i++) {
		kp_probe *p = &w->probes[i];
		kf_vec3 q = kf_v3(p->world.m[12], p->world.m[13], p->world.m[14]);
		int64_t best = -1;
		for (uint32_t v = 0; v < w->volume_count; v++) {
			kf_vec3 u = kf_mat4_point(&inv[v], q);
			if (!(fabs(u.x) <= 1 + KF_SAMPLER_EPS && fabs(u.y) <= 1 + KF_SAMPLER_EPS &&
					fabs(u.z) <= 1 + KF_SAMPLER_EPS))
				continue; /* the runtime's test (formats/sampler.c kf_sampler_pick) */
			if (best < 0 || w->volumes[v].def.priority > w->volumes[best].def.priority)
				best = v;
		}
		if (best < 0)
			rc = kf_fail(err, KF_ERR_SCHEMA, "%s: reflection probe '%s' at (%g, %g, %g) lies in no GI "
				"volume: its cubemap is rendered from the bake of the volume that serves its "
				"capture point; move the probe into a volume or add one around it", p->what,
				p->name, q.x, q.y, q.z);
		else {
			p->volume = (uint32_t)best;
			w->volumes[best].probe_count++;
		}
	}
	/* a volume's probes are one cube array: one resolution (its first probe's, by volume in one
	 * pass: worlds hold thousands of probes) */
	uint32_t *first = rc == 0 ? kf_mallocarray((size_t)w->volume_count + 1, sizeof *first) : NULL;
	if (rc == 0 && !first)
		rc = kf_nomem(err, "the reflection probes of %u GI volumes", w->volume_count);
	for (uint32_t v = 0; first && v < w->volume_count; v++)
		first[v] = UINT32_MAX;
	for (uint32_t i = 0; first && i < w->probe_count && rc == 0; i++) {
		const kp_probe *b = &w->probes[i];
		if (first[b->volume] == UINT32_MAX) {
			first[b->volume] = i;
			continue;
		}
		const kp_probe *a = &w->probes[first[b->volume]];
		if (a->def.resolution != b->def.resolution)
			rc = kf_fail(err, KF_ERR_SCHEMA, "%s: reflection probe '%s' has resolution %u, but "
				"'%s' (%s) in the same GI volume '%s' has %u: a volume's probes are one cube "
				"array, of one resolution", b->what, b->name, b->def.resolution, a->name,
				a->what, w->volumes[a->volume].name, a->def.resolution);
	}
	free(first);
	free(inv);
	return rc;
}

static void mat_to_xf(const kf_mat4 *m, double xf[12])
{
	for (int col = 0; col < 4; col++)
		for (int r = 0; r < 3; r++)
			xf[col * 3 + r] = m->m[col * 4 + r];
}

static int expand(ctx *c, uint32_t fi, const kf_mat4 *M, const kf_flags *outer, const char *category,
	const char *prefix, uint16_t wad, uint32_t chain)
{
	if (build_template(c, fi) != 0)
		return -1;
	kp_world *w = c->w;
	/* the template table grows as refs reach new files: hold the items array, which a built
	 * template never reallocates, not a pointer into the table */
	const item *items = c->tmpls[fi].items;
	uint32_t count = c->tmpls[fi].count;
	for (uint32_t i = 0; i < count; i++) {
		const item *it = &items[i];
		kf_mat4 W = kf_mat4_mul(M, &it->local);
		kf_flags fl = flags_over(it->flags, outer);
		switch (it->kind) {
		case IT_MESH: {
			if (c->skip_meshes)
				break; /* from the flattened-wad cache */
			uint64_t limit = c->opt->max_instances ? c->opt->max_instances : KP_MAX_INSTANCES;
			if (w->instance_count + c->deferred_total >= limit) /* deferred ones count */
				return kf_fail(c->err, KF_ERR_LIMIT, "wad '%s': the world reaches %llu mesh "
					"instances, the limit (--max-instances raises it), while placing %s%s%s",
					w->wads[wad].name, (unsigned long long)limit, w->files[fi].path,
					*prefix ? " at " : "", prefix);
			{
				const kf_aabb *mb = &w->meshes[it->a].bounds;
				const double ext[3] = {fmax(fabs(mb->lo.x), fabs(mb->hi.x)),
					fmax(fabs(mb->lo.y), fabs(mb->hi.y)), fmax(fabs(mb->lo.z), fabs(mb->hi.z))};
				double val; /* an empty mesh's bounds are infinite: only its transform counts */
				int el = float_overflow(&W, mb->lo.x <= mb->hi.x ? ext : NULL, &val);
				if (el >= 0) {
					const kp_mesh *km = &w->meshes[it->a];
					return overflow_fail(c, it, km->file, "mesh",
						w->files[km->file].scene->meshes[km->mesh].name, prefix, el, val);
				}
			}
			kp_instance *in = PUSH(c, w->instances, w->instance_count, c->inst_cap);
			if (!in)
				return kf_nomem(c->err, "wad '%s': %llu instances", w->wads[wad].name,
					(unsigned long long)w->instance_count + 1);
			mat_to_xf(&W, in->xf);
			in->mesh = it->a;
			in->chain = chain;
			in->wad = wad;
			uint16_t f = 0;
			if (fl.exclude_from_bake) f |= KP_INST_EXCLUDED;
			if (fl.two_sided) f |= KP_INST_TWO_SIDED;
			if (fl.bake_only) f |= KP_INST_BAKE_ONLY;
			if (fl.do_not_bake) f |= KP_INST_DO_NOT_BAKE;
			if (kf_mat4_det3(&W) < 0) f |= KP_INST_MIRRORED;
			in->flags = f;
			w->triangle_count += w->meshes[it->a].tri_count;
			break;
		}
		case IT_LIGHT: {
			kp_light *l = PUSH(c, w->lights, w->light_count, c->light_cap);
			char name[1024];
			snprintf(name, sizeof name, "%s%s%s", prefix, prefix[0] ? "/" : "", it->name);
			if (!l)
				return kf_nomem(c->err, "wad '%s': light '%s'", w->wads[wad].name, name);
			double lval;
			int lel = float_overflow(&W, NULL, &lval);
			if (lel >= 0) {
				w->light_count--;
				return overflow_fail(c, it, it->a, "light", it->name, prefix, lel, lval);
			}
			memset(l, 0, sizeof *l);
			if (!(l->name = kf_strdup(name)))
				return kf_nomem(c->err, "wad '%s': light '%s'", w->wads[wad].name, name);
			l->file = it->a;
			l->scene_light = it->b;
			l->chain = chain;
			l->wad = wad;
			l->flags = (uint16_t)((fl.bake_only ? KP_INST_BAKE_ONLY : 0) | (fl.do_not_bake ? KP_INST_DO_NOT_BAKE : 0));
			const char *cat = it->category ? it->category : category;
			if (!(l->category = xstrdup(cat)) && cat)
				return kf_nomem(c->err, "wad '%s': light '%s': category", w->wads[wad].name, name);
			l->world = W;
			const kf_light *sl = &w->files[it->a].scene->lights[it->b];
			kp_hasher h;
			kp_hasher_init(&h);
			kp_hasher_u64(&h, "type", sl->type);
			kp_hasher_field(&h, "color", sl->color, sizeof sl->color);
			kp_hasher_field(&h, "intensity", &sl->intensity, sizeof sl->intensity);
			kp_hasher_field(&h, "range", &sl->range, sizeof sl->range);
			if (sl->type == KF_LIGHT_SPOT) {
				kp_hasher_field(&h, "inner", &sl->inner_cone, sizeof sl->inner_cone);
				kp_hasher_field(&h, "outer", &sl->outer_cone, sizeof sl->outer_cone);
			}
			/* only what reaches the bake: a directional light's position does not */
			kf_vec3 dir = kf_v3_norm(kf_mat4_dir(&W, kf_v3(0, 0, -1)));
			if (sl->type != KF_LIGHT_POINT)
				kp_hasher_field(&h, "dir", &dir, sizeof dir);
			if (sl->type != KF_LIGHT_DIRECTIONAL)
				kp_hasher_field(&h, "pos", &W.m[12], 3 * sizeof(double));
			l->hash = kp_hasher_final(&h);
			break;
		}
		case IT_VOLUME:
			if (add_volume(c, it, &W, prefix, wad, chain) != 0)
				return -1;
			break;
		case IT_PROBE:
			if (add_probe(c, it, &W, prefix, wad) != 0)
				return -1;
			break;
		case IT_FOG:
			if (add_fog(c, it, &W, prefix, wad) != 0)
				return -1;
			break;
		case IT_REF: {
			uint32_t target = it->a;
			const kf_manifest *tm = w->files[target].manifest;
			if (tm && tm->has_fog) { /* a wad's fog is its own volumes': a prefab has none */
				const kf_loc *floc = &tm->fog_loc;
				return kf_fail_at(c->err, KF_ERR_SCHEMA, floc->path, floc->line, floc->col, "'fog' fills all "
					"of space for a wad's own GI volumes, so a prefab cannot carry one (this "
					"manifest is placed by refnode '%s'%s%s); give the prefab a fog box node instead",
					it->name, it->what ? " in " : "", it->what ? it->what : "");
			}
			if (c->skip_meshes && c->tmpls[target].lv == 1)
				break; /* only meshes there, and they come from the cache */
			for (uint32_t s = 0; s < c->depth; s++)
				if (c->stack[s].file == target)
					return cycle_error(c, target, it->loc, it->what);
			if (c->depth >= sizeof c->stack / sizeof c->stack[0])
				return kf_fail(c->err, KF_ERR_LIMIT, "refnodes nested deeper than %zu levels",
					sizeof c->stack / sizeof c->stack[0]);
			if (!kf_mat4_valid(&W)) {
				if (it->loc.line > 0)
					return kf_fail_at(c->err, KF_ERR_TRANSFORM, it->loc.path, it->loc.line, it->loc.col,
						"refnode '%s' has a degenerate world transform", it->name);
				return kf_fail(c->err, KF_ERR_TRANSFORM, "%s: degenerate world transform",
					it->what ? it->what : it->name);
			}
			double rval;
			int rel = float_overflow(&W, NULL, &rval);
			if (rel >= 0)
				return overflow_fail(c, it, fi, "refnode", it->name, prefix, rel, rval);
			c->stack[c->depth].file = target;
			c->stack[c->depth].loc = it->loc;
			c->stack[c->depth].what = it->what;
			c->depth++;
			char np[1024];
			snprintf(np, sizeof np, "%s%s%s", prefix, prefix[0] ? "/" : "", it->name);
			uint32_t child;
			int rc = chain_child(c, chain, target, &child);
			if (rc == 0)
				rc = expand(c, target, &W, &fl, it->category ? it->category : category, np, wad, child);
			c->depth--;
			if (rc != 0) {
				return -1;
			}
			break;
		}
		}
	}
	return 0;
}

/* ---- a wad's own files, and its instances from the flattened-wad cache ---- */

/* Whether file fi's content, or what its refs reach, holds lights or GI volumes (*out): a wad
 * whose instances come from the cache expands only those parts. Builds the template of every
 * file it reaches, so all of a wad's own files are loaded and hashed. A cycle, or nesting past
 * the expansion's limit, answers true: the expansion then reports it. */
static int has_lv(ctx *c, uint32_t fi, uint32_t depth, bool *out)
{
	if (build_template(c, fi) != 0)
		return -1;
	uint8_t st = c->tmpls[fi].lv;
	if (st == 1 || st == 2) {
		*out = st == 2;
		return 0;
	}
	if (st == 3 || depth > sizeof c->stack / sizeof c->stack[0]) {
		*out = true;
		return 0;
	}
	c->tmpls[fi].lv = 3;
	const item *items = c->tmpls[fi].items; /* a built template's items stay where they are */
	uint32_t count = c->tmpls[fi].count;
	bool any = false;
	for (uint32_t i = 0; i < count; i++) {
		if (items[i].kind == IT_LIGHT || items[i].kind == IT_VOLUME || items[i].kind == IT_PROBE ||
			items[i].kind == IT_FOG)
			any = true;
		else if (items[i].kind == IT_REF) {
			bool sub; /* every ref, not up to the first: each file of the wad is loaded */
			if (has_lv(c, items[i].a, depth + 1, &sub) != 0)
				return -1;
			any |= sub;
		}
	}
	c->tmpls[fi].lv = any ? 2 : 1;
	*out = any;
	return 0;
}

static int cmp_file_path(const void *a, const void *b, void *u)
{
	const kp_world *w = u;
	return strcmp(w->files[*(const uint32_t *)a].path, w->files[*(const uint32_t *)b].path);
}

/* kp_wad.fingerprint of the wad whose manifest is fi (its templates built: has_lv). */
static int wad_fingerprint(ctx *c, uint32_t fi, kp_hash *out)
{
	kp_world *w = c->w;
	if (c->stamp_cap < w->file_count) {
		uint32_t *ns = kf_reallocarray(c->stamp, (size_t)w->file_count + 64, sizeof *ns);
		if (!ns)
			return kf_nomem(c->err, "%s: its files", w->files[fi].path);
		memset(ns + c->stamp_cap, 0, ((size_t)w->file_count + 64 - c->stamp_cap) * sizeof *ns);
		c->stamp = ns;
		c->stamp_cap = (uint64_t)w->file_count + 64;
	}
	uint32_t *q = kf_mallocarray((size_t)w->file_count + 1, sizeof *q);
	if (!q)
		return kf_nomem(c->err, "%s: its files", w->files[fi].path);
	uint32_t mark = ++c->stamp_mark, qn = 0, qi = 0;
	q[qn++] = fi;
	c->stamp[fi] = mark;
	while (qi < qn) {
		const tmpl *t = &c->tmpls[q[qi++]];
		for (uint32_t k = 0; k < t->layer_count; k++)
			if (c->stamp[t->layers[k]] != mark) {
				c->stamp[t->layers[k]] = mark;
				q[qn++] = t->layers[k];
			}
		for (uint32_t k = 0; k < t->count; k++)
			if (t->items[k].kind == IT_REF && c->stamp[t->items[k].a] != mark) {
				c->stamp[t->items[k].a] = mark;
				q[qn++] = t->items[k].a;
			}
	}
	qsort_r(q, qn, sizeof *q, cmp_file_path, w);
	kp_hasher h;
	kp_hasher_init(&h);
	for (uint32_t k = 0; k < qn; k++) {
		const kp_file *f = &w->files[q[k]];
		kp_hasher_str(&h, "file", f->path);
		kp_hasher_u64(&h, "kind", f->kind);
		kp_hasher_hash(&h, "hash", &f->hash);
		/* the decoded content of the meshes it places (a buffer or an image is not a file of
		 * the table; its content is in the mesh's hash) */
		const tmpl *t = &c->tmpls[q[k]];
		for (uint32_t j = 0; j < t->count; j++)
			if (t->items[j].kind == IT_MESH) {
				const kp_mesh *me = &w->meshes[t->items[j].a];
				kp_hasher_str(&h, "mesh_file", w->files[me->file].path);
				kp_hasher_u64(&h, "mesh", me->mesh);
				kp_hasher_hash(&h, "content", &me->hash);
			}
	}
	free(q);
	*out = kp_hasher_final(&h);
	return 0;
}

/* The cache entry f mapped onto this world: its paths' files, meshes and chains. */
typedef struct flat_map { uint32_t *mesh, *chain; } flat_map;

/* 1 when entry f fits this world (m filled), 0 when it does not (it is expanded in full), -1
 * with c->err on out of memory. Before the wad's expansion, so a miss has added nothing. */
static int flat_resolve(ctx *c, uint16_t wi, const kp_flat *f, flat_map *m)
{
	kp_world *w = c->w;
	uint64_t limit = c->opt->max_instances ? c->opt->max_instances : KP_MAX_INSTANCES;
	if (w->instance_count + c->deferred_total + f->count > limit)
		return 0; /* the expansion reports the limit where it is reached */
	uint32_t *pf = kf_mallocarray((size_t)f->path_count + 1, sizeof *pf);
	m->mesh = kf_mallocarray((size_t)f->mesh_count + 1, sizeof *m->mesh);
	m->chain = kf_mallocarray((size_t)f->chain_count + 1, sizeof *m->chain);
	int rc = 1;
	if (!pf || !m->mesh || !m->chain) {
		rc = kf_nomem(c->err, "wad '%s': its cached instances", w->wads[wi].name);
		goto out;
	}
	/* each a file of the wad's own closure (wad_fingerprint just marked it) */
	for (uint32_t k = 0; k < f->path_count && rc == 1; k++)
		if (!kp_strmap_get(&c->file_by_path, f->paths[k], &pf[k]) || pf[k] >= c->stamp_cap ||
			c->stamp[pf[k]] != c->stamp_mark)
			rc = 0;
	for (uint32_t k = 0; k < f->mesh_count && rc == 1; k++) {
		uint32_t fi = pf[f->mesh_path[k]];
		/* placed by a template of the wad's: a prefab's own, or the wad's whose layers hold it */
		if (!kp_u64map_get(&c->mesh_by_key, (uint64_t)fi << 32 | f->mesh_index[k], &m->mesh[k]))
			rc = 0; /* a mesh its templates do not place */
	}
	for (uint32_t k = 0; k < f->chain_count && rc == 1; k++) {
		uint32_t ch = UINT32_MAX;
		for (uint32_t j = 0; j < f->chain_len[k] && rc == 1; j++)
			if (chain_child(c, ch, pf[f->chain_files[f->chain_first[k] + j]], &ch) != 0)
				rc = -1;
		m->chain[k] = ch;
	}
out:
	free(pf);
	return rc;
}

/* Appends entry f's instances to wad wi (after its lights and volumes are expanded). */
static int append_instances(kp_world *w, uint64_t *cap, uint32_t wi, const kp_flat *f,
	const uint32_t *mesh, const uint32_t *chain, kf_error *err)
{
	kp_instance *ni = kf_grow(w->instances, sizeof *w->instances, w->instance_count + f->count, cap);
	if (!ni)
		return kf_nomem(err, "wad '%s': %llu instances", w->wads[wi].name,
			(unsigned long long)(w->instance_count + f->count));
	w->instances = ni;
	for (uint64_t i = 0; i < f->count; i++) {
		const uint8_t *r = f->inst + i * KP_FLAT_INST_SIZE; /* kp_flat_read checked the indices */
		kp_instance *in = &w->instances[w->instance_count++];
		uint32_t mc[2];
		memcpy(in->xf, r, sizeof in->xf);
		memcpy(mc, r + 96, 8);
		memcpy(&in->flags, r + 104, 2);
		in->mesh = mesh[mc[0]];
		in->chain = chain[mc[1]];
		in->wad = (uint16_t)wi;
		w->triangle_count += w->meshes[in->mesh].tri_count;
	}
	return 0;
}

static int flat_append(ctx *c, uint16_t wi, const kp_flat *f, const flat_map *m)
{
	return append_instances(c->w, &c->inst_cap, wi, f, m->mesh, m->chain, c->err);
}

int kp_world_undefer(kp_world *w, const uint8_t *wads, kf_error *err)
{
	world_internal *in = w->internal;
	if (!in)
		return 0;
	uint32_t kept = 0;
	int rc = 0;
	for (uint32_t i = 0; i < in->def_count; i++) {
		deferred_wad *d = &in->def[i];
		if (rc != 0 || (wads && !wads[d->wad])) {
			in->def[kept++] = *d;
			continue;
		}
		kp_wad *wd = &w->wads[d->wad];
		int vr = kp_flat_verify(&d->flat);
		if (vr < 0) { /* no memory to map it: the entry stays, the build fails */
			rc = kf_nomem(err, "wad '%s': mapping its flattened instances", wd->name);
			in->def[kept++] = *d;
			continue;
		}
		if (vr == 0) {
			char path[4096], hex[65];
			kp_hash_hex(&wd->flat_key, hex);
			snprintf(path, sizeof path, "%s/%s", in->flat_dir, hex);
			unlink(path);
			w->flat_damaged = true;
			rc = kf_fail(err, KF_ERR_CORRUPT, "%s: the flattened instances of wad '%s' are damaged "
				"(removed; the world is loaded again without them)", path, wd->name);
			in->def[kept++] = *d;
			continue;
		}
		uint64_t first = w->instance_count;
		if (append_instances(w, &in->inst_cap, d->wad, &d->flat, d->mesh, d->chain, err) != 0) {
			rc = -1;
			in->def[kept++] = *d;
			continue;
		}
		wd->instance_first = first;
		wd->instance_count = d->flat.count;
		wd->deferred = 0;
		kp_flat_free(&d->flat);
		free(d->mesh);
		free(d->chain);
	}
	in->def_count = kept;
	return rc;
}

/* ---- wads ---- */

static int load_wad(ctx *c, uint32_t fi, int32_t parent, kf_loc loc)
{
	kp_world *w = c->w;
	for (uint32_t i = 0; i < w->wad_count; i++)
		if (w->wads[i].file == fi) {
			if (parent < 0)
				return 0; /* named twice on the command line, or also stacked: load once */
			return kf_fail_at(c->err, KF_ERR_DUPLICATE, loc.path, loc.line, loc.col,
				"wad '%s' is stacked more than once", w->files[fi].path);
		}
	if (load_file(c, fi) != 0)
		return -1;
	if (w->files[fi].kind != KP_FILE_MANIFEST)
		return kf_fail(c->err, KF_ERR_SCHEMA, "%s: a wad must be a *.wad.json manifest", w->files[fi].path);
	const kf_manifest *m = w->files[fi].manifest;
	for (uint32_t i = 0; i < w->wad_count; i++)
		if (strcmp(w->wads[i].name, m->name) == 0)
			return kf_fail_at(c->err, KF_ERR_DUPLICATE, m->name_loc.path, m->name_loc.line, m->name_loc.col,
				"wad name '%s' is already used by %s", m->name, w->files[w->wads[i].file].path);
	if (w->wad_count >= 65535)
		return kf_fail(c->err, KF_ERR_LIMIT, "more than 65535 wads");
	kp_wad *wd = PUSH(c, w->wads, w->wad_count, c->wad_cap);
	if (!wd)
		return kf_nomem(c->err, "wad '%s'", m->name);
	memset(wd, 0, sizeof *wd);
	if (!(wd->name = kf_strdup(m->name))) {
		w->wad_count--;
		return kf_nomem(c->err, "wad '%s'", m->name);
	}
	wd->file = fi;
	wd->parent = parent;
	wd->sky_file = -1;
	kf_bake_settings_defaults(&wd->bake);
	if (kf_bake_settings_merge(&wd->bake, &m->bake, c->err) != 0)
		return -1;
	uint16_t wi = (uint16_t)(w->wad_count - 1);
	if (m->has_fog) {
		wd->has_fog = true;
		wd->fog = m->fog;
	} else if (parent >= 0 && w->wads[parent].has_fog) { /* as its sky: the parent's */
		wd->has_fog = true;
		wd->fog = w->wads[parent].fog;
	}
	if (m->bake.has_sky && m->bake.sky) {
		char dir[PATH_MAX], abs[PATH_MAX];
		path_dir(w->files[fi].abs, dir, sizeof dir);
		path_join_norm(dir, m->bake.sky, abs, sizeof abs);
		const kf_loc *sl = &m->bake.sky_loc;
		struct stat st;
		if (!m->allow_outside_root && !c->opt->allow_outside_root && !inside_root(w->root, abs))
			return kf_fail_at(c->err, KF_ERR_PATH, sl->path, sl->line, sl->col,
				"sky '%s' leaves the project root %s", m->bake.sky, w->root);
		if (stat(abs, &st) != 0 || !S_ISREG(st.st_mode))
			return kf_fail_at(c->err, KF_ERR_MISSING, sl->path, sl->line, sl->col,
				"sky EXR '%s' not found (%s)", m->bake.sky, abs);
		uint32_t sf;
		if (file_add(c, abs, KP_FILE_SKY, &sf) != 0)
			return -1;
		if (kp_hash_file(abs, &w->files[sf].hash, c->err) != 0)
			return -1;
		w->wads[wi].sky_file = (int32_t)sf;
		if (edge_add(c, fi, sf, KP_EDGE_SKY) != 0)
			return -1;
	} else if (parent >= 0) {
		w->wads[wi].sky_file = w->wads[parent].sky_file; /* a stacked wad shares its parent's sky */
	}
	c->depth = 1;
	c->stack[0].file = fi;
	c->stack[0].loc = loc;
	c->stack[0].what = NULL;
	kf_mat4 I = kf_mat4_identity();
	kf_flags none = {0};
	uint32_t chain;
	if (chain_child(c, UINT32_MAX, fi, &chain) != 0)
		return -1;
	/* its own files, all loaded (their templates built) and fingerprinted; with the same
	 * fingerprint as an entry of the flattened-wad cache, its instances come from there */
	bool lv;
	if (has_lv(c, fi, 0, &lv) != 0 || wad_fingerprint(c, fi, &w->wads[wi].fingerprint) != 0)
		return -1;
	kp_flat flat = {0};
	flat_map fm = {0};
	int hit = 0;
	if (c->opt->flat_cache) {
		kp_hasher h;
		kp_hasher_init(&h);
		kp_hasher_str(&h, "flat", "kiln-flat 1");
		kp_hasher_hash(&h, "salt", &c->opt->flat_salt);
		kp_hasher_hash(&h, "wad", &w->wads[wi].fingerprint);
		w->wads[wi].flat_key = kp_hasher_final(&h);
		uint32_t di;
		bool defer = kp_strmap_get(&c->defer_by_name, w->wads[wi].name, &di) &&
			kp_hash_eq(&c->opt->defer_fps[di], &w->wads[wi].fingerprint);
		hit = kp_flat_read(c->opt->flat_cache, &w->wads[wi].flat_key, !defer, &flat);
		if (hit > 0 && defer && flat.count == 0) {
			/* nothing to defer: checked now (a damaged one is expanded) */
			int vr = kp_flat_verify(&flat);
			hit = vr < 0 ? -1 : vr;
		}
		if (hit > 0)
			hit = flat_resolve(c, wi, &flat, &fm);
		if (hit > 0 && defer && flat.count > 0) {
			/* the previous plan has this wad as it is: its instances wait for
			 * kp_world_undefer, checked then */
			deferred_wad *d = PUSH(c, c->in->def, c->in->def_count, c->in->def_cap);
			if (!d) {
				kp_flat_free(&flat);
				free(fm.mesh);
				free(fm.chain);
				return kf_nomem(c->err, "wad '%s': its cached instances", m->name);
			}
			*d = (deferred_wad){wi, flat, fm.mesh, fm.chain};
			memset(&flat, 0, sizeof flat);
			fm.mesh = fm.chain = NULL;
			w->wads[wi].deferred = d->flat.count;
			c->deferred_total += d->flat.count;
			hit = 2;
		}
		if (hit < 0) {
			kp_flat_free(&flat);
			free(fm.mesh);
			free(fm.chain);
			return c->err && c->err->id == KF_ERR_NOMEM ? -1 : kf_nomem(c->err, "wad '%s': its cached instances", m->name);
		}
	}
	w->wads[wi].instance_first = w->instance_count;
	w->wads[wi].light_first = w->light_count;
	c->skip_meshes = hit >= 1;
	int erc = expand(c, fi, &I, &none, NULL, "", wi, chain);
	c->skip_meshes = false;
	if (erc == 0 && hit == 1)
		erc = flat_append(c, wi, &flat, &fm);
	w->wads[wi].flat_hit = erc == 0 && hit >= 1;
	kp_flat_free(&flat);
	free(fm.mesh);
	free(fm.chain);
	if (erc != 0)
		return -1;
	w->wads[wi].instance_count = w->instance_count - w->wads[wi].instance_first;
	w->wads[wi].light_count = w->light_count - w->wads[wi].light_first;
	c->depth = 0;
	/* stacked wads, in world coordinates, after this wad's own content */
	m = w->files[fi].manifest;
	for (uint32_t i = 0; i < m->wad_count; i++) {
		const kf_path_ref *pr = &m->wads[i];
		uint32_t sub;
		if (resolve_ref(c, fi, pr->path, pr->loc, "stacked wad", m->allow_outside_root, &sub) != 0)
			return -1;
		if (edge_add(c, fi, sub, KP_EDGE_STACKED) != 0)
			return -1;
		uint32_t depth = 0;
		for (int32_t p = (int32_t)wi; p >= 0; p = w->wads[p].parent, depth++)
			if (w->wads[p].file == sub)
				return kf_fail_at(c->err, KF_ERR_CYCLE, pr->loc.path, pr->loc.line, pr->loc.col,
					"stacked wad cycle: '%s' contains itself", w->files[sub].path);
		/* load_wad recurses once a level: bounded like refnode nesting */
		if (depth >= KP_MAX_WAD_DEPTH)
			return kf_fail_at(c->err, KF_ERR_LIMIT, pr->loc.path, pr->loc.line, pr->loc.col,
				"wads stacked deeper than %u levels (at '%s')", KP_MAX_WAD_DEPTH, w->files[sub].path);
		if (load_wad(c, sub, (int32_t)wi, pr->loc) != 0)
			return -1;
		m = w->files[fi].manifest;
	}
	return 0;
}

/* NULL on out of memory */
static char *find_root(const char *manifest_abs)
{
	char dir[PATH_MAX];
	path_dir(manifest_abs, dir, sizeof dir);
	char cur[PATH_MAX];
	snprintf(cur, sizeof cur, "%s", dir);
	for (;;) {
		char marker[PATH_MAX + 32];
		snprintf(marker, sizeof marker, "%s/%s", strcmp(cur, "/") ? cur : "", KP_PROJECT_MARKER);
		if (access(marker, F_OK) == 0)
			return kf_strdup(cur);
		if (strcmp(cur, "/") == 0)
			break;
		char up[PATH_MAX];
		path_dir(cur, up, sizeof up);
		snprintf(cur, sizeof cur, "%s", up);
	}
	return kf_strdup(dir);
}

int kp_world_load(const char *const *manifests, uint32_t manifest_count, const kp_world_options *opt,
	kp_world *w, kf_error *err)
{
	memset(w, 0, sizeof *w);
	kp_world_options defopt = {0};
	ctx c;
	memset(&c, 0, sizeof c);
	c.w = w;
	c.opt = opt ? opt : &defopt;
	c.err = err;
	if (manifest_count == 0)
		return kf_fail(err, KF_ERR_SCHEMA, "no wad manifest given");
	char cwd[PATH_MAX];
	if (!getcwd(cwd, sizeof cwd))
		return kf_fail(err, KF_ERR_IO, "cannot get the current directory: %s", strerror(errno));
	char first[PATH_MAX];
	path_join_norm(cwd, manifests[0], first, sizeof first);
	if (c.opt->root) {
		char r[PATH_MAX];
		path_join_norm(cwd, c.opt->root, r, sizeof r);
		struct stat st;
		if (stat(r, &st) != 0 || !S_ISDIR(st.st_mode))
			return kf_fail(err, KF_ERR_MISSING, "--root %s: not a directory", c.opt->root);
		w->root = kf_strdup(r);
	} else {
		w->root = find_root(first);
	}
	if (!w->root)
		return kf_nomem(err, "the project root");
	/* allocated before the work, so that the work's tables are always handed to w */
	world_internal *in = kf_calloc(1, sizeof *in);
	if (!in)
		return kf_nomem(err, "the world's lookup tables");
	pthread_mutex_init(&in->data_lock, NULL);
	int rc = 0;
	w->flat_keys = c.opt->flat_cache != NULL;
	c.in = in;
	if (c.opt->flat_cache && !(in->flat_dir = kf_strdup(c.opt->flat_cache)))
		rc = kf_nomem(err, "the flattened-wad cache's path");
	w->scene_cached = c.opt->scene_cache != NULL;
	in->scene_salt = c.opt->flat_salt;
	in->scene_settle_ns = c.opt->scene_settle_ns;
	if (c.opt->scene_cache && !(in->scene_dir = kf_strdup(c.opt->scene_cache)))
		rc = kf_nomem(err, "the scene cache's path");
	for (uint32_t i = 0; i < c.opt->defer_count && rc == 0; i++)
		if (kp_strmap_put(&c.defer_by_name, c.opt->defer_wads[i], i) != 0)
			rc = kf_nomem(err, "the wads of the previous plan");
	for (uint32_t i = 0; i < manifest_count && rc == 0; i++) {
		char abs[PATH_MAX];
		path_join_norm(cwd, manifests[i], abs, sizeof abs);
		struct stat st;
		if (stat(abs, &st) != 0 || !S_ISREG(st.st_mode)) {
			rc = kf_fail(err, KF_ERR_MISSING, "%s: wad manifest not found", manifests[i]);
			break;
		}
		bool ok;
		if (kind_of(abs, &ok) != KP_FILE_MANIFEST || !ok) {
			rc = kf_fail(err, KF_ERR_SCHEMA, "%s: a wad must be a *.wad.json manifest", manifests[i]);
			break;
		}
		if (!c.opt->allow_outside_root && !inside_root(w->root, abs)) {
			rc = kf_fail(err, KF_ERR_PATH, "%s: outside the project root %s", manifests[i], w->root);
			break;
		}
		uint32_t fi;
		if (file_add(&c, abs, KP_FILE_MANIFEST, &fi) != 0) {
			rc = -1;
			break;
		}
		kf_loc noloc = {0};
		rc = load_wad(&c, fi, -1, noloc);
	}
	in->file_by_path = c.file_by_path;
	in->tmpls = c.tmpls;
	in->tmpl_count = w->file_count;
	in->inst_cap = c.inst_cap;
	w->internal = in;
	kp_strmap_free(&c.defer_by_name);
	kp_u64map_free(&c.mesh_by_key);
	kp_u64map_free(&c.edge_set);
	kp_u64map_free(&c.chain_by_key);
	kp_strmap_free(&c.volume_names);
	kp_strmap_free(&c.probe_names);
	kp_strmap_free(&c.fog_names);
	if (rc == 0)
		rc = assign_probes(w, err);
	free(c.stamp);
	free(c.inside);
	return rc;
}

void kp_world_free(kp_world *w)
{
	world_internal *in = w->internal;
	if (in) {
		for (uint32_t i = 0; i < in->tmpl_count; i++) {
			tmpl *t = &in->tmpls[i];
			for (uint32_t k = 0; k < t->count; k++) {
				free(t->items[k].name);
				free(t->items[k].what);
				if (t->items[k].vol) {
					kf_gi_volume_free(t->items[k].vol);
					free(t->items[k].vol);
				}
			}
			free(t->items);
			free(t->layers);
		}
		free(in->tmpls);
		kp_strmap_free(&in->file_by_path);
		for (uint32_t i = 0; i < in->def_count; i++) {
			kp_flat_free(&in->def[i].flat);
			free(in->def[i].mesh);
			free(in->def[i].chain);
		}
		free(in->def);
		free(in->flat_dir);
		free(in->scene_dir);
		pthread_mutex_destroy(&in->data_lock);
		free(in);
	}
	for (uint32_t i = 0; i < w->file_count; i++) {
		kp_file *f = &w->files[i];
		if (f->manifest) {
			kf_manifest_free(f->manifest);
			free(f->manifest);
		}
		if (f->scene) {
			kf_scene_free(f->scene);
			free(f->scene);
		}
		free(f->mesh_hashes);
		free(f->mesh_tris);
		if (f->data) {
			kf_scene_free(f->data);
			free(f->data);
		}
		free(f->data_error);
		free(f->path);
		free(f->abs);
	}
	free(w->files);
	free(w->edges);
	for (uint32_t i = 0; i < w->wad_count; i++) {
		free(w->wads[i].name);
		kf_bake_settings_free(&w->wads[i].bake);
	}
	free(w->wads);
	free(w->meshes);
	free(w->instances);
	for (uint32_t i = 0; i < w->light_count; i++) {
		free(w->lights[i].name);
		free(w->lights[i].category);
	}
	free(w->lights);
	for (uint32_t i = 0; i < w->volume_count; i++) {
		free(w->volumes[i].name);
		free(w->volumes[i].sky_abs);
		kf_bake_settings_free(&w->volumes[i].bake);
	}
	free(w->volumes);
	for (uint32_t i = 0; i < w->probe_count; i++) {
		free(w->probes[i].name);
		free(w->probes[i].what);
	}
	free(w->probes);
	for (uint32_t i = 0; i < w->fog_box_count; i++) {
		free(w->fog_boxes[i].name);
		free(w->fog_boxes[i].what);
	}
	free(w->fog_boxes);
	for (uint32_t i = 0; i < w->chain_count; i++)
		free(w->chains[i].files);
	free(w->chains);
	for (uint32_t i = 0; i < w->warning_count; i++)
		free(w->warnings[i]);
	free(w->warnings);
	free(w->root);
	memset(w, 0, sizeof *w);
}

int32_t kp_world_find_file(const kp_world *w, const char *path)
{
	const world_internal *in = w->internal;
	if (!in)
		return -1;
	char abs[PATH_MAX];
	if (path[0] == '/') {
		path_join_norm("/", path, abs, sizeof abs);
	} else {
		char cwd[PATH_MAX];
		if (getcwd(cwd, sizeof cwd)) {
			path_join_norm(cwd, path, abs, sizeof abs);
			uint32_t idx;
			if (kp_strmap_get(&in->file_by_path, abs, &idx))
				return (int32_t)idx;
		}
		path_join_norm(w->root, path, abs, sizeof abs);
	}
	uint32_t idx;
	if (kp_strmap_get(&in->file_by_path, abs, &idx))
		return (int32_t)idx;
	return -1;
}

kf_mat4 kp_instance_matrix(const kp_instance *inst)
{
	kf_mat4 m = kf_mat4_identity();
	for (int col = 0; col < 4; col++)
		for (int r = 0; r < 3; r++)
			m.m[col * 4 + r] = inst->xf[col * 3 + r];
	return m;
}

kf_aabb kp_instance_bounds(const kp_world *w, const kp_instance *inst)
{
	kf_mat4 m = kp_instance_matrix(inst);
	return kf_aabb_transform(&w->meshes[inst->mesh].bounds, &m);
}

static int cmp_probe(const void *a, const void *b, void *u)
{
	const kp_world *w = u;
	const kp_probe *x = &w->probes[*(const uint32_t *)a], *y = &w->probes[*(const uint32_t *)b];
	int c = strcmp(w->wads[x->wad].name, w->wads[y->wad].name);
	return c ? c : strcmp(x->name, y->name);
}

uint32_t kp_volume_probes(const kp_world *w, uint32_t vi, uint32_t *out)
{
	if (!out)
		return w->volumes[vi].probe_count;
	uint32_t n = 0;
	for (uint32_t i = 0; i < w->probe_count; i++)
		if (w->probes[i].volume == vi) {
			if (out)
				out[n] = i;
			n++;
		}
	if (out && n > 1)
		qsort_r(out, n, sizeof *out, cmp_probe, (void *)w);
	return n;
}

static int cmp_fog(const void *a, const void *b, void *u)
{
	const kp_world *w = u;
	const kp_fog_box *x = &w->fog_boxes[*(const uint32_t *)a], *y = &w->fog_boxes[*(const uint32_t *)b];
	int c = strcmp(w->wads[x->wad].name, w->wads[y->wad].name);
	return c ? c : strcmp(x->name, y->name);
}

uint32_t kp_volume_fog_boxes(const kp_world *w, uint32_t vi, uint32_t *out)
{
	kf_aabb r = kp_volume_region(&w->volumes[vi]);
	uint32_t n = 0;
	for (uint32_t i = 0; i < w->fog_box_count; i++)
		if (w->fog_boxes[i].def.density > 0 && kf_aabb_overlap(&w->fog_boxes[i].bounds, &r)) {
			if (out)
				out[n] = i;
			n++;
		}
	if (out && n > 1)
		qsort_r(out, n, sizeof *out, cmp_fog, (void *)w);
	return n;
}

kf_aabb kp_volume_bounds(const kp_volume *v)
{
	const double *m = v->def.transform.m;
	double e[3];
	for (int r = 0; r < 3; r++)
		e[r] = fabs(m[r]) + fabs(m[4 + r]) + fabs(m[8 + r]);
	kf_aabb b = {kf_v3(m[12] - e[0], m[13] - e[1], m[14] - e[2]), kf_v3(m[12] + e[0], m[13] + e[1], m[14] + e[2])};
	return b;
}

kf_aabb kp_volume_region(const kp_volume *v)
{
	kf_aabb cube = {{-1, -1, -1}, {1, 1, 1}};
	kf_aabb b = kf_aabb_transform(&cube, &v->def.transform);
	double m = v->bake.margin;
	b.lo = kf_v3_sub(b.lo, kf_v3(m, m, m));
	b.hi = kf_v3_add(b.hi, kf_v3(m, m, m));
	return b;
}

double kp_light_range(const kp_world *w, const kp_light *l, const kp_volume *v)
{
	const kf_light *sl = &w->files[l->file].scene->lights[l->scene_light];
	if (sl->type == KF_LIGHT_DIRECTIONAL)
		return INFINITY;
	if (sl->range > 0)
		return sl->range; /* authored: the runtime's window too, so the bake keeps it */
	/* where I / d^2 (the brightest channel's candela) falls to the volume's cutoff; rounded to
	 * float, the bake light's range field, so the bakers' window ends exactly here */
	double cmax = fmax(fmax(sl->color[0], sl->color[1]), sl->color[2]);
	double imax = (double)sl->intensity * cmax;
	double cut = v->bake.light_cutoff_lux;
	if (!(imax > 0) || !(cut > 0))
		return 0;
	return (float)sqrt(imax / cut);
}

bool kp_light_reaches(const kp_world *w, const kp_light *l, const kp_volume *v)
{
	if (l->flags & KP_INST_DO_NOT_BAKE)
		return false;
	if (l->category)
		for (uint32_t i = 0; i < v->bake.exclude_category_count; i++)
			if (strcmp(v->bake.exclude_categories[i], l->category) == 0)
				return false;
	double range = kp_light_range(w, l, v);
	if (range == INFINITY)
		return true;
	if (!(range > 0)) /* gives no light (a range of 0 would be infinite to the bakers) */
		return false;
	kf_aabb r = kp_volume_region(v);
	kf_vec3 p = kf_v3(l->world.m[12], l->world.m[13], l->world.m[14]);
	kf_vec3 q = kf_v3_max(r.lo, kf_v3_min(p, r.hi));
	return kf_v3_len(kf_v3_sub(p, q)) <= range;
}

/* Reads summary file fi in full into a new scene, checked against the summary; NULL with err. */
static kf_scene *read_data(const kp_world *w, const kp_file *f, kf_error *err)
{
	kf_scene *s = kf_calloc(1, sizeof *s);
	if (!s) {
		kf_nomem(err, "%s: scene", f->path);
		return NULL;
	}
	kp_hash *mh = NULL;
	uint64_t *mt = NULL;
	bool ok = kf_scene_load_in(f->abs, f->root_limited ? w->root : NULL, s, err) == 0 &&
		scene_hashes(s, f->path, &mh, &mt, err) == 0;
	bool loaded = ok;
	if (ok && s->mesh_count != f->scene->mesh_count) {
		kf_fail(err, KF_ERR_IO, "%s: changed while kiln was running (%u meshes now, %u when the "
			"build planned): build again", f->path, s->mesh_count, f->scene->mesh_count);
		ok = false;
	}
	for (uint32_t i = 0; ok && i < s->mesh_count; i++)
		if (!kp_hash_eq(&mh[i], &f->mesh_hashes[i]) || mt[i] != f->mesh_tris[i]) {
			kf_fail(err, KF_ERR_IO, "%s: changed while kiln was running (mesh '%s' is not what "
				"the build planned with): build again", f->path, s->meshes[i].name);
			ok = false;
		}
	const world_internal *in = w->internal;
	if (loaded && !ok && in->scene_dir) /* the summary is not the file: the next build reads it */
		kp_scene_cache_drop(in->scene_dir, &in->scene_salt, f->abs, f->root_limited ? w->root : "");
	free(mh);
	free(mt);
	if (!ok) {
		kf_scene_free(s);
		free(s);
		return NULL;
	}
	return s;
}

const kf_scene *kp_world_scene_data(const kp_world *w, uint32_t fi, kf_error *err)
{
	kp_file *f = &w->files[fi];
	if (!f->summary)
		return f->scene;
	kf_scene *d = __atomic_load_n(&f->data, __ATOMIC_ACQUIRE);
	if (d)
		return d;
	world_internal *in = w->internal;
	pthread_mutex_lock(&in->data_lock);
	d = f->data;
	if (!d && f->data_error) {
		if (err)
			*err = *f->data_error; /* failed once: not read again by every bake that asks */
	} else if (!d) {
		kf_error e = {0};
		if ((d = read_data(w, f, &e)) != NULL)
			__atomic_store_n(&f->data, d, __ATOMIC_RELEASE);
		else {
			if (e.id != KF_ERR_NOMEM && (f->data_error = kf_malloc(sizeof e)) != NULL)
				*f->data_error = e;
			if (err)
				*err = e;
		}
	}
	pthread_mutex_unlock(&in->data_lock);
	return d;
}

int kp_world_scene_cache_save(const kp_world *w, kf_error *err)
{
	const world_internal *in = w->internal;
	if (!in || !in->scene_dir)
		return 0;
	return kp_scene_cache_save(w, in->scene_dir, &in->scene_salt, in->scene_settle_ns, err);
}
