/* manifest.c - wad manifests and GI volume extras: schema checks over the positioned JSON.
 *
 * Every object is read in document order by dispatching on its keys, so the error reported is
 * the first one an author reading from the top would meet. The schema is manifests/README.md;
 * keep the two in step. */
#include "formats/manifest.h"

#include <errno.h>
#include <float.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "formats/alloc.h"
#include "formats/json.h"
#include "formats/read_file.h"
#include "formats/suggest.h"

/* Where messages go: a manifest names path:line:col; glTF extras have no useful position (the
 * JSON is a string inside the glTF), so they name the node and the key path instead. */
typedef struct ctx {
	const char *path;   /* manifest path, or NULL in extras mode */
	const char *what;   /* extras: the node, "scene.glb: node 'hall_gi'" */
	const char *scope;  /* extras: enclosing key ("bake") or NULL */
	kf_error *err;
} ctx;

static int fail_pos(ctx *c, kf_json_pos pos, kf_error_id id, const char *fmt, ...)
	__attribute__((format(printf, 4, 5)));

static int fail_pos(ctx *c, kf_json_pos pos, kf_error_id id, const char *fmt, ...)
{
	char msg[1536];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(msg, sizeof msg, fmt, ap);
	va_end(ap);
	if (c->path)
		return kf_fail_at(c->err, id, c->path, pos.line, pos.col, "%s", msg);
	if (c->scope)
		return kf_fail(c->err, id, "%s: in '%s': %s", c->what, c->scope, msg);
	return kf_fail(c->err, id, "%s: %s", c->what, msg);
}

#define FAIL_AT(c, v, id, ...) fail_pos((c), (v)->pos, (id), __VA_ARGS__)
#define FAIL_KEY(c, v, id, ...) fail_pos((c), (v)->key_pos, (id), __VA_ARGS__)

/* Out of memory while reading the value named name (kf_nomem: says how much). */
static int oom(ctx *c, const char *name)
{
	return kf_nomem(c->err, "%s: '%s'", c->path ? c->path : c->what, name);
}

/* A string made safe to quote in a message: at most 64 bytes, control bytes as '?'. */
static const char *show(const char *s, char buf[80])
{
	size_t n = 0;
	for (; s[n] && n < 64; n++)
		buf[n] = (unsigned char)s[n] < 0x20 || s[n] == 0x7f ? '?' : s[n];
	if (s[n])
		memcpy(buf + n, "...", 4);
	else
		buf[n] = 0;
	return buf;
}

static kf_loc loc_of(ctx *c, const kf_json *v)
{
	kf_loc l = {c->path, 0, 0};
	if (c->path) {
		l.line = v->pos.line;
		l.col = v->pos.col;
	}
	return l;
}

/* ---- unknown keys ---- */

/* Index of member m's key in known[0..n), or -1 after failing with "unknown key". */
static int key_index(ctx *c, const kf_json *m, const char *const *known, int n)
{
	for (int i = 0; i < n; i++)
		if (strlen(known[i]) == m->key_len && memcmp(known[i], m->key, m->key_len) == 0)
			return i;
	char kb[80];
	const char *hint = kf_suggest(m->key, known, n);
	if (hint)
		return FAIL_KEY(c, m, KF_ERR_SCHEMA, "unknown key '%s' (did you mean '%s'?)",
			show(m->key, kb), hint);
	char list[512];
	size_t at = 0;
	list[0] = 0;
	for (int i = 0; i < n && at < sizeof list; i++)
		at += (size_t)snprintf(list + at, sizeof list - at, "%s%s", i ? ", " : "", known[i]);
	return FAIL_KEY(c, m, KF_ERR_SCHEMA, "unknown key '%s' (known keys: %s)", show(m->key, kb),
		list);
}

/* ---- typed values ---- */

static int need_type(ctx *c, const kf_json *v, const char *name, kf_json_type t,
	const char *desc)
{
	if (v->type == t)
		return 0;
	return FAIL_AT(c, v, KF_ERR_SCHEMA, "'%s' must be %s, got %s", name, desc, kf_json_kind(v));
}

static int read_bool(ctx *c, const kf_json *v, const char *name, bool *out)
{
	if (need_type(c, v, name, KF_JSON_BOOL, "a boolean"))
		return -1;
	*out = v->boolean;
	return 0;
}

/* An integer literal in lo..hi (1.0 and 1e3 are not integers: a count written as a real is
 * more likely a mistake than a style). */
static int read_int(ctx *c, const kf_json *v, const char *name, int64_t lo, int64_t hi,
	int64_t *out)
{
	if (v->type != KF_JSON_NUMBER || !v->is_integer)
		return FAIL_AT(c, v, KF_ERR_SCHEMA, "'%s' must be an integer, got %s", name,
			kf_json_kind(v));
	if (v->integer < lo || v->integer > hi) {
		if (hi == INT64_MAX && lo == 1)
			return FAIL_AT(c, v, KF_ERR_SCHEMA, "'%s' must be > 0, got %lld", name,
				(long long)v->integer);
		if (hi == INT64_MAX)
			return FAIL_AT(c, v, KF_ERR_SCHEMA, "'%s' must be >= %lld, got %lld", name,
				(long long)lo, (long long)v->integer);
		return FAIL_AT(c, v, KF_ERR_SCHEMA, "'%s' must be in %lld..%lld, got %lld", name,
			(long long)lo, (long long)hi, (long long)v->integer);
	}
	*out = v->integer;
	return 0;
}

/* A number >= lo (> lo when open). JSON cannot spell NaN or infinity and jansson rejects
 * overflowing literals, so every number here is finite. */
static int read_num(ctx *c, const kf_json *v, const char *name, double lo, bool open,
	double *out)
{
	if (need_type(c, v, name, KF_JSON_NUMBER, "a number"))
		return -1;
	if (open ? !(v->number > lo) : !(v->number >= lo))
		return FAIL_AT(c, v, KF_ERR_SCHEMA, "'%s' must be %s %g, got %g", name, open ? ">" : ">=",
			lo, v->number);
	*out = v->number;
	return 0;
}

/* A non-empty string, duplicated into *out (which must be NULL or is replaced). */
static int read_string(ctx *c, const kf_json *v, const char *name, char **out)
{
	if (need_type(c, v, name, KF_JSON_STRING, "a string"))
		return -1;
	if (v->string_len == 0)
		return FAIL_AT(c, v, KF_ERR_SCHEMA, "'%s' must not be empty", name);
	char *s = kf_strdup(v->string);
	if (!s)
		return oom(c, name);
	free(*out);
	*out = s;
	return 0;
}

static bool ends_with(const char *s, const char *suffix)
{
	size_t n = strlen(s), k = strlen(suffix);
	return n > k && strcasecmp(s + n - k, suffix) == 0;
}

enum { EXT_SCENE = 1, EXT_WAD = 2, EXT_EXR = 4 };

/* A path string whose extension says what it is; the flattener loads by extension. */
static int read_path(ctx *c, const kf_json *v, const char *name, int exts, char **out,
	kf_loc *loc)
{
	if (read_string(c, v, name, out))
		return -1;
	bool ok = ((exts & EXT_SCENE) && (ends_with(*out, ".gltf") || ends_with(*out, ".glb"))) ||
		((exts & EXT_WAD) && ends_with(*out, ".wad.json")) ||
		((exts & EXT_EXR) && ends_with(*out, ".exr"));
	if (!ok) {
		const char *want = exts == EXT_SCENE ? "a glTF scene (.gltf or .glb)"
			: exts == EXT_WAD ? "a wad manifest (.wad.json)"
			: exts == EXT_EXR ? "an OpenEXR image (.exr)"
			: "a wad manifest (.wad.json) or a glTF scene (.gltf or .glb)";
		char sb[80];
		return FAIL_AT(c, v, KF_ERR_SCHEMA, "'%s' must name %s, got '%s'", name, want,
			show(*out, sb));
	}
	if (loc)
		*loc = loc_of(c, v);
	return 0;
}

/* Names become directory and file names of the outputs, so they are one portable path
 * component: [A-Za-z0-9_.-]+, and not "." or "..". What is wrong with s (len bytes) into
 * why, or false when nothing is. */
static bool name_problem(const char *s, size_t len, char *why, size_t n)
{
	char sb[80];
	if (len == 0) {
		snprintf(why, n, "a name is empty (names become directory names: use [A-Za-z0-9_.-])");
		return true;
	}
	for (size_t i = 0; i < len; i++) {
		unsigned char ch = (unsigned char)s[i];
		if ((ch >= 'A' && ch <= 'Z') || (ch >= 'a' && ch <= 'z') || (ch >= '0' && ch <= '9') ||
			ch == '_' || ch == '.' || ch == '-')
			continue;
		char cb[8];
		if (ch >= 0x20 && ch < 0x7f)
			snprintf(cb, sizeof cb, "'%c'", ch);
		else
			snprintf(cb, sizeof cb, "0x%02x", ch);
		snprintf(why, n, "invalid character %s at index %zu in name '%s' (names become directory "
			"names: use only [A-Za-z0-9_.-])", cb, i, show(s, sb));
		return true;
	}
	if (!strcmp(s, ".") || !strcmp(s, "..")) {
		snprintf(why, n, "name '%s' is not allowed (it is a directory name)", s);
		return true;
	}
	return false;
}

int kf_name_check(const char *what, const char *name, kf_error *err)
{
	char why[512];
	if (name_problem(name, strlen(name), why, sizeof why))
		return kf_fail(err, KF_ERR_SCHEMA, "%s: %s", what, why);
	return 0;
}

static int read_name(ctx *c, const kf_json *v, char **out)
{
	if (read_string(c, v, "name", out))
		return -1;
	char why[512];
	if (name_problem(v->string, v->string_len, why, sizeof why))
		return FAIL_AT(c, v, KF_ERR_SCHEMA, "%s", why);
	return 0;
}

/* n numbers into out; a wrong length is a transform error, a wrong element type a schema one. */
static int read_numbers(ctx *c, const kf_json *v, const char *name, uint32_t n, double *out)
{
	char desc[48];
	snprintf(desc, sizeof desc, "an array of %u numbers", n);
	if (need_type(c, v, name, KF_JSON_ARRAY, desc))
		return -1;
	if (v->item_count != n)
		return FAIL_AT(c, v, KF_ERR_TRANSFORM, "'%s' must be an array of %u numbers, got %u",
			name, n, v->item_count);
	for (uint32_t i = 0; i < n; i++) {
		const kf_json *e = v->items[i];
		if (e->type != KF_JSON_NUMBER)
			return FAIL_AT(c, e, KF_ERR_SCHEMA, "'%s[%u]' must be a number, got %s", name, i,
				kf_json_kind(e));
		out[i] = e->number;
	}
	return 0;
}

/* ---- transforms ---- */

/* kiln's geometry is single precision (the bake's triangles, the runtime's boxes): a transform
 * value no float holds (1e39) would become infinite there, silently. v: a transform array that
 * read_numbers accepted. */
static int float_range(ctx *c, const kf_json *v, const char *name)
{
	for (uint32_t i = 0; v && i < v->item_count; i++) {
		const kf_json *e = v->items[i];
		if (!(fabs(e->number) <= FLT_MAX))
			return FAIL_AT(c, e, KF_ERR_TRANSFORM, "'%s[%u]' is %g, beyond a 32-bit float's range "
				"(%g): kiln's geometry is single precision", name, i, e->number, (double)FLT_MAX);
	}
	return 0;
}

typedef struct xform_keys {
	const kf_json *t, *r, *s, *m;
} xform_keys;

enum { XF_T, XF_R, XF_S, XF_M };

/* Records a transform member, failing when it mixes a matrix with TRS: which would win is a
 * guess, so neither does. */
static int note_xform(ctx *c, xform_keys *x, const kf_json *v, int which)
{
	const kf_json *other = NULL;
	if (which == XF_M)
		other = x->t ? x->t : x->r ? x->r : x->s;
	else
		other = x->m;
	if (other) {
		char ob[80], vb[80];
		return FAIL_KEY(c, v, KF_ERR_TRANSFORM,
			"'%s' and '%s' cannot both be given: use either 'matrix' or "
			"'translation'/'rotation'/'scale'", show(v->key, vb), show(other->key, ob));
	}
	const kf_json **slot = which == XF_T ? &x->t : which == XF_R ? &x->r : which == XF_S ? &x->s
		: &x->m;
	*slot = v;
	return 0;
}

/* The transform the keys describe (identity when none), checked to be usable: finite,
 * affine, invertible. at is the enclosing object, for a degenerate product of valid parts. */
static int build_xform(ctx *c, const xform_keys *x, const kf_json *at, kf_mat4 *out)
{
	kf_mat4 m;
	const kf_json *where = at;
	if (x->m) {
		where = x->m;
		if (read_numbers(c, x->m, "matrix", 16, m.m))
			return -1;
		if (m.m[3] != 0 || m.m[7] != 0 || m.m[11] != 0 || m.m[15] != 1)
			return FAIL_AT(c, x->m, KF_ERR_TRANSFORM,
				"'matrix' is not affine: elements 3, 7, 11, 15 (its last row; the matrix is "
				"column-major) must be 0 0 0 1, got %g %g %g %g",
				m.m[3], m.m[7], m.m[11], m.m[15]);
	} else {
		double t[3] = {0, 0, 0}, q[4] = {0, 0, 0, 1}, s[3] = {1, 1, 1};
		if (x->t && read_numbers(c, x->t, "translation", 3, t))
			return -1;
		if (x->r) {
			if (read_numbers(c, x->r, "rotation", 4, q))
				return -1;
			/* glTF requires unit quaternions; a clearly non-unit one is likely Euler angles
			 * or a typo, which normalising would silently turn into some other rotation */
			double n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
			if (!(fabs(n - 1.0) <= 1e-3))
				return FAIL_AT(c, x->r, KF_ERR_TRANSFORM,
					"'rotation' must be a unit quaternion (x, y, z, w), got length %g", n);
		}
		if (x->s) {
			where = x->s;
			if (read_numbers(c, x->s, "scale", 3, s))
				return -1;
			for (uint32_t i = 0; i < 3; i++)
				if (s[i] == 0)
					return FAIL_AT(c, x->s->items[i], KF_ERR_TRANSFORM,
						"'scale[%u]' must not be zero (the transform would be singular)", i);
		}
		m = kf_mat4_trs(t, q, s);
	}
	double det = kf_mat4_det3(&m);
	if (!isfinite(det))
		return FAIL_AT(c, where, KF_ERR_TRANSFORM,
			"transform is not finite: its determinant overflows");
	if (!kf_mat4_valid(&m))
		return FAIL_AT(c, where, KF_ERR_TRANSFORM,
			"transform is singular (determinant %g): it must be invertible", det);
	if (float_range(c, x->m, "matrix") || float_range(c, x->t, "translation") ||
		float_range(c, x->r, "rotation") || float_range(c, x->s, "scale"))
		return -1;
	for (int i = 0; i < 16; i++) /* a product of float-range parts past it (scale x rotation) */
		if (!(fabs(m.m[i]) <= FLT_MAX))
			return FAIL_AT(c, where, KF_ERR_TRANSFORM, "transform element %d (column-major) is "
				"%g, beyond a 32-bit float's range (%g)", i, m.m[i], (double)FLT_MAX);
	*out = m;
	return 0;
}

/* ---- bake settings ---- */

void kf_bake_settings_defaults(kf_bake_settings *s)
{
	memset(s, 0, sizeof *s);
	s->rays = 512;
	s->surfel_spacing = 0.1;
	s->margin = 2.0;
	s->bounces = 8;
	s->seed = 1;
	s->light_cutoff_lux = KF_LIGHT_CUTOFF_LUX;
}

void kf_bake_settings_free(kf_bake_settings *s)
{
	if (!s)
		return;
	free(s->sky);
	s->sky = NULL;
	for (uint32_t i = 0; i < s->exclude_category_count; i++)
		free(s->exclude_categories[i]);
	free(s->exclude_categories);
	s->exclude_categories = NULL;
	s->exclude_category_count = 0;
}

static char **dup_strings(char *const *src, uint32_t n)
{
	char **r = kf_calloc(n ? n : 1, sizeof *r);
	if (!r)
		return NULL;
	for (uint32_t i = 0; i < n; i++)
		if (!(r[i] = kf_strdup(src[i]))) {
			for (uint32_t k = 0; k < i; k++)
				free(r[k]);
			free(r);
			return NULL;
		}
	return r;
}

/* Strings are copied first and the field replaced only once the copy exists, so out of
 * memory leaves that field as it was rather than half-merged. */
int kf_bake_settings_merge(kf_bake_settings *base, const kf_bake_settings *over, kf_error *err)
{
	if (over->has_rays) { base->rays = over->rays; base->has_rays = true; }
	if (over->has_final_gather_rays) {
		base->final_gather_rays = over->final_gather_rays;
		base->has_final_gather_rays = true;
	}
	if (over->has_surfel_spacing) {
		base->surfel_spacing = over->surfel_spacing;
		base->has_surfel_spacing = true;
	}
	if (over->has_margin) { base->margin = over->margin; base->has_margin = true; }
	if (over->has_bounces) { base->bounces = over->bounces; base->has_bounces = true; }
	if (over->has_seed) { base->seed = over->seed; base->has_seed = true; }
	if (over->has_light_cutoff_lux) {
		base->light_cutoff_lux = over->light_cutoff_lux;
		base->has_light_cutoff_lux = true;
	}
	if (over->has_target_error) {
		base->target_error = over->target_error;
		base->has_target_error = true;
	}
	if (over->has_sky) {
		char *sky = over->sky ? kf_strdup(over->sky) : NULL;
		if (!sky && over->sky)
			return kf_nomem(err, "bake settings: 'sky'");
		free(base->sky);
		base->sky = sky;
		base->sky_loc = over->sky_loc;
		base->has_sky = true;
	}
	if (over->has_exclude_categories) {
		char **cats = dup_strings(over->exclude_categories, over->exclude_category_count);
		if (!cats)
			return kf_nomem(err, "bake settings: 'exclude_categories'");
		for (uint32_t i = 0; i < base->exclude_category_count; i++)
			free(base->exclude_categories[i]);
		free(base->exclude_categories);
		base->exclude_categories = cats;
		base->exclude_category_count = over->exclude_category_count;
		base->has_exclude_categories = true;
	}
	return 0;
}

static const char *const bake_keys[] = {
	"rays", "final_gather_rays", "surfel_spacing", "margin", "bounces", "seed", "sky",
	"exclude_categories", "light_cutoff_lux", "target_error",
};
enum { BK_RAYS, BK_FINAL_GATHER_RAYS, BK_SPACING, BK_MARGIN, BK_BOUNCES, BK_SEED, BK_SKY, BK_EXCLUDE,
	BK_LIGHT_CUTOFF, BK_TARGET_ERROR, BK_COUNT };

/* Reads a "bake" object into b (already defaulted), setting has_ for each key present. */
static int parse_bake(ctx *c, const kf_json *o, kf_bake_settings *b)
{
	if (need_type(c, o, "bake", KF_JSON_OBJECT, "an object"))
		return -1;
	const char *saved = c->scope;
	c->scope = "bake";
	int rc = -1;
	for (uint32_t i = 0; i < o->item_count; i++) {
		const kf_json *v = o->items[i];
		int64_t n;
		switch (key_index(c, v, bake_keys, BK_COUNT)) {
		case BK_RAYS:
			if (read_int(c, v, "rays", 1, 65536, &n))
				goto out;
			b->rays = (uint32_t)n;
			b->has_rays = true;
			break;
		case BK_FINAL_GATHER_RAYS:
			if (read_int(c, v, "final_gather_rays", 1, 131072, &n))
				goto out;
			b->final_gather_rays = (uint32_t)n;
			b->has_final_gather_rays = true;
			break;
		case BK_SPACING:
			if (read_num(c, v, "surfel_spacing", 0, true, &b->surfel_spacing))
				goto out;
			b->has_surfel_spacing = true;
			break;
		case BK_MARGIN:
			if (read_num(c, v, "margin", 0, false, &b->margin))
				goto out;
			b->has_margin = true;
			break;
		case BK_BOUNCES:
			if (read_int(c, v, "bounces", 0, 64, &n))
				goto out;
			b->bounces = (uint32_t)n;
			b->has_bounces = true;
			break;
		case BK_SEED:
			if (read_int(c, v, "seed", 0, INT64_MAX, &n))
				goto out;
			b->seed = (uint64_t)n;
			b->has_seed = true;
			break;
		case BK_SKY:
			if (read_path(c, v, "sky", EXT_EXR, &b->sky, &b->sky_loc))
				goto out;
			b->has_sky = true;
			break;
		case BK_EXCLUDE: {
			if (need_type(c, v, "exclude_categories", KF_JSON_ARRAY, "an array of strings"))
				goto out;
			for (uint32_t k = 0; k < b->exclude_category_count; k++)
				free(b->exclude_categories[k]);
			free(b->exclude_categories);
			b->exclude_category_count = 0;
			b->exclude_categories = kf_calloc(v->item_count ? v->item_count : 1,
				sizeof *b->exclude_categories);
			if (!b->exclude_categories) {
				oom(c, "exclude_categories");
				goto out;
			}
			b->exclude_category_count = v->item_count;
			for (uint32_t k = 0; k < v->item_count; k++) {
				char nb[48];
				snprintf(nb, sizeof nb, "exclude_categories[%u]", k);
				if (read_string(c, v->items[k], nb, &b->exclude_categories[k]))
					goto out;
			}
			b->has_exclude_categories = true;
			break;
		}
		case BK_LIGHT_CUTOFF:
			if (read_num(c, v, "light_cutoff_lux", 0, true, &b->light_cutoff_lux))
				goto out;
			if (!isfinite(b->light_cutoff_lux)) { /* jansson refuses overflow; kept explicit */
				FAIL_AT(c, v, KF_ERR_SCHEMA, "'light_cutoff_lux' must be finite, got %g",
					b->light_cutoff_lux);
				goto out;
			}
			b->has_light_cutoff_lux = true;
			break;
		case BK_TARGET_ERROR:
			if (read_num(c, v, "target_error", 0, true, &b->target_error))
				goto out;
			if (!(b->target_error <= 1)) {
				FAIL_AT(c, v, KF_ERR_SCHEMA, "'target_error' is a relative error: at most 1, got %g",
					b->target_error);
				goto out;
			}
			b->has_target_error = true;
			break;
		default:
			goto out;
		}
	}
	rc = 0;
out:
	c->scope = saved;
	return rc;
}

/* ---- GI volumes ---- */

static const char *const volume_keys[] = {
	"name", "translation", "rotation", "scale", "matrix", "priority", "voxel_size",
	"memory_budget", "memory_budget_mib", "variable_resolution", "compression",
	"band0_float32", "bake", "indirection_cell", "max_block",
};
enum {
	VK_NAME, VK_T, VK_R, VK_S, VK_M, VK_PRIORITY, VK_VOXEL, VK_BUDGET, VK_BUDGET_MIB,
	VK_VARRES, VK_COMPRESSION, VK_BAND0, VK_BAKE, VK_CELL, VK_MAXBLOCK, VK_COUNT
};

static void volume_init(kf_gi_volume *v)
{
	memset(v, 0, sizeof *v);
	v->transform = kf_mat4_identity();
	v->voxel_size = 1.0;
	v->indirection_cell = 4.0;
	v->max_block = 9;
	v->memory_budget = 8u << 20;
	v->compression = true;
	kf_bake_settings_defaults(&v->bake);
}

/* One volume object. In extras mode (c->path NULL) the node places the box, so transform
 * keys are refused and the name is optional; in a manifest the name is required. */
static int parse_volume(ctx *c, const kf_json *o, kf_gi_volume *vol, const kf_json **name_v)
{
	if (need_type(c, o, c->path ? "gi_volumes[]" : "gi_volume", KF_JSON_OBJECT, "an object"))
		return -1;
	vol->loc = loc_of(c, o);
	xform_keys x = {0};
	const kf_json *budget = NULL;
	*name_v = NULL;
	for (uint32_t i = 0; i < o->item_count; i++) {
		const kf_json *v = o->items[i];
		int k = key_index(c, v, volume_keys, VK_COUNT);
		int64_t n;
		if (k < 0)
			return -1;
		if (!c->path && k >= VK_T && k <= VK_M)
			return FAIL_KEY(c, v, KF_ERR_SCHEMA,
				"'%s' is not allowed in a node's gi_volume extras: the node's transform "
				"places the volume", volume_keys[k]);
		switch (k) {
		case VK_NAME:
			if (read_name(c, v, &vol->name))
				return -1;
			*name_v = v;
			break;
		case VK_T: if (note_xform(c, &x, v, XF_T)) return -1; break;
		case VK_R: if (note_xform(c, &x, v, XF_R)) return -1; break;
		case VK_S: if (note_xform(c, &x, v, XF_S)) return -1; break;
		case VK_M: if (note_xform(c, &x, v, XF_M)) return -1; break;
		case VK_PRIORITY:
			if (read_int(c, v, "priority", INT32_MIN, INT32_MAX, &n))
				return -1;
			vol->priority = (int32_t)n;
			break;
		case VK_VOXEL:
			if (read_num(c, v, "voxel_size", 0, true, &vol->voxel_size))
				return -1;
			break;
		case VK_BUDGET:
		case VK_BUDGET_MIB:
			if (budget) {
				char kb[80];
				return FAIL_KEY(c, v, KF_ERR_SCHEMA,
					"'%s' and '%s' cannot both be given: they are one budget in two units",
					volume_keys[k], show(budget->key, kb));
			}
			budget = v;
			if (k == VK_BUDGET) {
				if (read_int(c, v, "memory_budget", 1, KF_MAX_MEMORY_BUDGET, &n))
					return -1;
				vol->memory_budget = (uint64_t)n;
			} else {
				double mib = 0;
				if (read_num(c, v, "memory_budget_mib", 0, true, &mib))
					return -1;
				double bytes = round(mib * 1048576.0);
				if (!(bytes >= 1) || !(bytes <= (double)KF_MAX_MEMORY_BUDGET))
					return FAIL_AT(c, v, KF_ERR_SCHEMA,
						"'memory_budget_mib' must be between 1 byte and %llu MiB, got %g MiB",
						(unsigned long long)(KF_MAX_MEMORY_BUDGET >> 20), mib);
				vol->memory_budget = (uint64_t)bytes;
			}
			break;
		case VK_VARRES:
			if (read_bool(c, v, "variable_resolution", &vol->variable_resolution))
				return -1;
			break;
		case VK_COMPRESSION:
			if (read_bool(c, v, "compression", &vol->compression))
				return -1;
			break;
		case VK_BAND0:
			if (read_bool(c, v, "band0_float32", &vol->band0_full_float))
				return -1;
			break;
		case VK_BAKE:
			if (parse_bake(c, v, &vol->bake))
				return -1;
			break;
		case VK_CELL:
			if (read_num(c, v, "indirection_cell", 0, true, &vol->indirection_cell))
				return -1;
			break;
		case VK_MAXBLOCK:
			if (read_int(c, v, "max_block", 2, 9, &n))
				return -1;
			if (n != 2 && n != 3 && n != 5 && n != 9)
				return FAIL_AT(c, v, KF_ERR_SCHEMA,
					"'max_block' must be 2, 3, 5 or 9 samples (1, 2, 4 or 8 intervals), got %lld",
					(long long)n);
			vol->max_block = (uint32_t)n;
			break;
		default:
			return -1;
		}
	}
	if (c->path && !vol->name)
		return FAIL_AT(c, o, KF_ERR_SCHEMA, "gi_volume: missing required key 'name'");
	return build_xform(c, &x, o, &vol->transform);
}

void kf_gi_volume_free(kf_gi_volume *v)
{
	if (!v)
		return;
	free(v->name);
	v->name = NULL;
	kf_bake_settings_free(&v->bake);
}

int kf_gi_volume_parse_extras(const char *what, const char *json, kf_gi_volume *out,
	kf_error *err)
{
	volume_init(out);
	if (!what)
		what = "glTF extras";
	if (!json)
		return kf_fail(err, KF_ERR_SCHEMA, "%s: no gi_volume extras text", what);
	kf_json_doc doc;
	if (kf_json_parse("extras", json, strlen(json), &doc, err)) {
		kf_error_prefix(err, "%s", what);
		return -1;
	}
	ctx c = {NULL, what, NULL, err};
	const kf_json *name_v;
	int rc = parse_volume(&c, doc.root, out, &name_v);
	kf_json_doc_free(&doc);
	if (rc) {
		kf_gi_volume_free(out);
		volume_init(out);
	}
	return rc;
}

/* ---- reflection probes (glTF node extras) ---- */

static const char *const probe_keys[] = {"resolution", "desaturate", "directionality", "box"};
enum { PK_RES, PK_DESAT, PK_DIR, PK_BOX, PK_COUNT };

int kf_reflection_probe_parse_extras(const char *what, const char *json, kf_reflection_probe *out,
	kf_error *err)
{
	*out = (kf_reflection_probe){KF_PROBE_RESOLUTION_DEFAULT, KF_PROBE_DESATURATE_DEFAULT,
		KF_PROBE_DIRECTIONALITY_DEFAULT, false};
	if (!what)
		what = "glTF extras";
	if (!json)
		return kf_fail(err, KF_ERR_SCHEMA, "%s: no reflection_probe extras text", what);
	kf_json_doc doc;
	if (kf_json_parse("extras", json, strlen(json), &doc, err)) {
		kf_error_prefix(err, "%s", what);
		return -1;
	}
	ctx c = {NULL, what, NULL, err};
	int rc = need_type(&c, doc.root, "reflection_probe", KF_JSON_OBJECT, "an object");
	for (uint32_t i = 0; i < doc.root->item_count && rc == 0; i++) {
		const kf_json *v = doc.root->items[i];
		int k = key_index(&c, v, probe_keys, PK_COUNT);
		int64_t n;
		double x;
		switch (k) {
		case PK_RES:
			rc = read_int(&c, v, "resolution", KF_PROBE_RESOLUTION_MIN, KF_PROBE_RESOLUTION_MAX, &n);
			if (rc == 0 && (n & (n - 1)) != 0)
				rc = FAIL_AT(&c, v, KF_ERR_SCHEMA, "'resolution' must be a power of two (texels "
					"a cube face side: engines prefilter probe cubes into mip chains), got %lld",
					(long long)n);
			out->resolution = (uint32_t)n;
			break;
		case PK_DESAT:
		case PK_DIR:
			rc = need_type(&c, v, probe_keys[k], KF_JSON_NUMBER, "a number");
			x = v->number;
			if (rc == 0 && !(x >= 0 && x <= 1))
				rc = FAIL_AT(&c, v, KF_ERR_SCHEMA, "'%s' must be between 0 and 1, got %g",
					probe_keys[k], x);
			if (k == PK_DESAT)
				out->desaturate = x;
			else
				out->directionality = x;
			break;
		case PK_BOX:
			rc = read_bool(&c, v, "box", &out->box);
			break;
		default:
			rc = -1;
		}
	}
	kf_json_doc_free(&doc);
	return rc;
}

/* ---- fog (a manifest's "fog", a node's extras) ---- */

static const char *const fog_keys[] = {"density", "albedo", "falloff_height", "falloff_base"};
enum { FK_DENSITY, FK_ALBEDO, FK_HEIGHT, FK_BASE, FK_COUNT };

static int parse_fog(ctx *c, const kf_json *o, kf_fog *out)
{
	*out = (kf_fog){0, {1, 1, 1}, 0, 0};
	if (need_type(c, o, "fog", KF_JSON_OBJECT, "an object"))
		return -1;
	bool has_density = false;
	for (uint32_t i = 0; i < o->item_count; i++) {
		const kf_json *v = o->items[i];
		int k = key_index(c, v, fog_keys, FK_COUNT);
		switch (k) {
		case FK_DENSITY:
			if (read_num(c, v, "density", 0, false, &out->density))
				return -1;
			if (out->density > 0 && out->density < KF_FOG_DENSITY_MIN)
				return FAIL_AT(c, v, KF_ERR_SCHEMA, "'density' must be 0 (no fog) or at least %g "
					"(1/m: a mean free path of a thousand kilometres), got %g", KF_FOG_DENSITY_MIN,
					out->density);
			if (out->density > KF_FOG_DENSITY_MAX)
				return FAIL_AT(c, v, KF_ERR_SCHEMA, "'density' must be at most %g (1/m: the mean "
					"distance light travels in the fog is 1 / density), got %g",
					KF_FOG_DENSITY_MAX, out->density);
			has_density = true;
			break;
		case FK_ALBEDO:
			if (read_numbers(c, v, "albedo", 3, out->albedo))
				return -1;
			for (int j = 0; j < 3; j++)
				if (!(out->albedo[j] >= 0 && out->albedo[j] <= 1))
					return FAIL_AT(c, v->items[j], KF_ERR_SCHEMA, "'albedo[%d]' must be between "
						"0 and 1 (the share of the light the fog stops that it scatters), got %g",
						j, out->albedo[j]);
			break;
		case FK_HEIGHT:
			if (read_num(c, v, "falloff_height", KF_FOG_FALLOFF_MIN, false, &out->falloff_height))
				return -1;
			if (!(out->falloff_height <= FLT_MAX))
				return FAIL_AT(c, v, KF_ERR_SCHEMA, "'falloff_height' is beyond a 32-bit float's "
					"range");
			break;
		case FK_BASE:
			if (need_type(c, v, "falloff_base", KF_JSON_NUMBER, "a number"))
				return -1;
			out->falloff_base = v->number;
			if (!(fabs(out->falloff_base) <= FLT_MAX))
				return FAIL_AT(c, v, KF_ERR_SCHEMA, "'falloff_base' is beyond a 32-bit float's "
					"range");
			break;
		default:
			return -1;
		}
	}
	if (!has_density)
		return FAIL_AT(c, o, KF_ERR_SCHEMA, "fog: missing required key 'density' (extinction, 1/m)");
	return 0;
}

int kf_fog_parse_extras(const char *what, const char *json, kf_fog *out, kf_error *err)
{
	*out = (kf_fog){0, {1, 1, 1}, 0, 0};
	if (!what)
		what = "glTF extras";
	if (!json)
		return kf_fail(err, KF_ERR_SCHEMA, "%s: no fog extras text", what);
	kf_json_doc doc;
	if (kf_json_parse("extras", json, strlen(json), &doc, err)) {
		kf_error_prefix(err, "%s", what);
		return -1;
	}
	ctx c = {NULL, what, "fog", err};
	int rc = parse_fog(&c, doc.root, out);
	kf_json_doc_free(&doc);
	return rc;
}

/* ---- manifests ---- */

/* Fails at the earliest-written name that repeats an earlier one; names[i] is the value
 * node of item i's name. Sorted so thousands of refnodes stay cheap. */
typedef struct name_ref {
	const kf_json *v;
} name_ref;

static int name_ref_cmp(const void *a, const void *b)
{
	const kf_json *x = ((const name_ref *)a)->v, *y = ((const name_ref *)b)->v;
	int r = strcmp(x->string, y->string);
	if (r)
		return r;
	return x->pos.offset < y->pos.offset ? -1 : x->pos.offset > y->pos.offset;
}

static int check_unique(ctx *c, const kf_json *const *names, uint32_t n, const char *kind)
{
	if (n < 2)
		return 0;
	name_ref *r = kf_mallocarray(n, sizeof *r);
	if (!r)
		return oom(c, kind);
	for (uint32_t i = 0; i < n; i++)
		r[i].v = names[i];
	qsort(r, n, sizeof *r, name_ref_cmp);
	const kf_json *second = NULL, *first = NULL;
	for (uint32_t i = 1; i < n; i++)
		if (!strcmp(r[i].v->string, r[i - 1].v->string)) {
			uint32_t f = i - 1;
			while (f > 0 && !strcmp(r[f - 1].v->string, r[i].v->string))
				f--;
			if (f + 1 == i && (!second || r[i].v->pos.offset < second->pos.offset)) {
				second = r[i].v;
				first = r[f].v;
			}
		}
	free(r);
	if (!second)
		return 0;
	char nb[80];
	return FAIL_AT(c, second, KF_ERR_DUPLICATE, "duplicate %s name '%s' (first at line %d)",
		kind, show(second->string, nb), first->pos.line);
}

static const char *const refnode_keys[] = {
	"name", "ref", "translation", "rotation", "scale", "matrix", "exclude_from_bake",
	"two_sided", "bake_only", "do_not_bake", "category",
};
enum {
	RK_NAME, RK_REF, RK_T, RK_R, RK_S, RK_M, RK_EXCLUDE, RK_TWO_SIDED, RK_BAKE_ONLY,
	RK_DO_NOT_BAKE, RK_CATEGORY, RK_COUNT
};

static int parse_refnode(ctx *c, const kf_json *o, kf_refnode *r, const kf_json **name_v)
{
	if (need_type(c, o, "refnodes[]", KF_JSON_OBJECT, "an object"))
		return -1;
	r->transform = kf_mat4_identity();
	xform_keys x = {0};
	const kf_json *ref = NULL;
	*name_v = NULL;
	for (uint32_t i = 0; i < o->item_count; i++) {
		const kf_json *v = o->items[i];
		kf_flags *f = &r->flags;
		switch (key_index(c, v, refnode_keys, RK_COUNT)) {
		case RK_NAME:
			if (read_name(c, v, &r->name))
				return -1;
			*name_v = v;
			break;
		case RK_REF:
			if (read_path(c, v, "ref", EXT_SCENE | EXT_WAD, &r->ref, NULL))
				return -1;
			ref = v;
			break;
		case RK_T: if (note_xform(c, &x, v, XF_T)) return -1; break;
		case RK_R: if (note_xform(c, &x, v, XF_R)) return -1; break;
		case RK_S: if (note_xform(c, &x, v, XF_S)) return -1; break;
		case RK_M: if (note_xform(c, &x, v, XF_M)) return -1; break;
		case RK_EXCLUDE:
			if (read_bool(c, v, "exclude_from_bake", &f->exclude_from_bake))
				return -1;
			f->has_exclude_from_bake = true;
			break;
		case RK_TWO_SIDED:
			if (read_bool(c, v, "two_sided", &f->two_sided))
				return -1;
			f->has_two_sided = true;
			break;
		case RK_BAKE_ONLY:
			if (read_bool(c, v, "bake_only", &f->bake_only))
				return -1;
			f->has_bake_only = true;
			break;
		case RK_DO_NOT_BAKE:
			if (read_bool(c, v, "do_not_bake", &f->do_not_bake))
				return -1;
			f->has_do_not_bake = true;
			break;
		case RK_CATEGORY:
			if (read_string(c, v, "category", &r->category))
				return -1;
			break;
		default:
			return -1;
		}
	}
	if (!r->name)
		return FAIL_AT(c, o, KF_ERR_SCHEMA, "refnode: missing required key 'name'");
	if (!ref)
		return FAIL_AT(c, o, KF_ERR_SCHEMA, "refnode '%s': missing required key 'ref'", r->name);
	/* the flattener reports a missing file or a cycle at the path that names it */
	r->loc = loc_of(c, ref);
	return build_xform(c, &x, o, &r->transform);
}

/* An array of paths (layers, wads). */
static int parse_paths(ctx *c, const kf_json *v, const char *name, int exts, kf_path_ref **out,
	uint32_t *count)
{
	if (need_type(c, v, name, KF_JSON_ARRAY, "an array of paths"))
		return -1;
	*out = kf_calloc(v->item_count ? v->item_count : 1, sizeof **out);
	if (!*out)
		return oom(c, name);
	*count = v->item_count;
	for (uint32_t i = 0; i < v->item_count; i++) {
		char nb[48];
		snprintf(nb, sizeof nb, "%s[%u]", name, i);
		if (read_path(c, v->items[i], nb, exts, &(*out)[i].path, &(*out)[i].loc))
			return -1;
	}
	return 0;
}

static const char *const manifest_keys[] = {
	"name", "layers", "refnodes", "wads", "gi_volumes", "bake", "allow_outside_root", "fog",
};
enum { MK_NAME, MK_LAYERS, MK_REFNODES, MK_WADS, MK_VOLUMES, MK_BAKE, MK_OUTSIDE, MK_FOG, MK_COUNT };

static int parse_manifest(ctx *c, const kf_json *root, kf_manifest *m)
{
	if (root->type != KF_JSON_OBJECT)
		return FAIL_AT(c, root, KF_ERR_SCHEMA, "a wad manifest must be a JSON object, got %s",
			kf_json_kind(root));
	bool has_layers = false;
	const kf_json *seen[MK_COUNT] = {0};
	for (uint32_t i = 0; i < root->item_count; i++) {
		const kf_json *v = root->items[i];
		int k = key_index(c, v, manifest_keys, MK_COUNT);
		if (k < 0)
			return -1;
		seen[k] = v;
		switch (k) {
		case MK_NAME:
			if (read_name(c, v, &m->name))
				return -1;
			m->name_loc = loc_of(c, v);
			break;
		case MK_LAYERS:
			if (parse_paths(c, v, "layers", EXT_SCENE, &m->layers, &m->layer_count))
				return -1;
			has_layers = true;
			break;
		case MK_WADS:
			if (parse_paths(c, v, "wads", EXT_WAD, &m->wads, &m->wad_count))
				return -1;
			break;
		case MK_REFNODES: {
			if (need_type(c, v, "refnodes", KF_JSON_ARRAY, "an array of objects"))
				return -1;
			m->refnodes = kf_calloc(v->item_count ? v->item_count : 1, sizeof *m->refnodes);
			const kf_json **names = m->refnodes ?
				kf_calloc(v->item_count ? v->item_count : 1, sizeof *names) : NULL;
			if (!names)
				return oom(c, "refnodes"); /* kf_manifest_free releases m->refnodes */
			m->refnode_count = v->item_count;
			int rc = 0;
			for (uint32_t k2 = 0; k2 < v->item_count && !rc; k2++)
				rc = parse_refnode(c, v->items[k2], &m->refnodes[k2], &names[k2]);
			if (!rc)
				rc = check_unique(c, names, v->item_count, "refnode");
			free(names);
			if (rc)
				return -1;
			break;
		}
		case MK_VOLUMES: {
			if (need_type(c, v, "gi_volumes", KF_JSON_ARRAY, "an array of objects"))
				return -1;
			m->volumes = kf_calloc(v->item_count ? v->item_count : 1, sizeof *m->volumes);
			const kf_json **names = m->volumes ?
				kf_calloc(v->item_count ? v->item_count : 1, sizeof *names) : NULL;
			if (!names)
				return oom(c, "gi_volumes"); /* kf_manifest_free releases m->volumes */
			m->volume_count = v->item_count;
			for (uint32_t k2 = 0; k2 < v->item_count; k2++)
				volume_init(&m->volumes[k2]);
			int rc = 0;
			for (uint32_t k2 = 0; k2 < v->item_count && !rc; k2++)
				rc = parse_volume(c, v->items[k2], &m->volumes[k2], &names[k2]);
			if (!rc)
				rc = check_unique(c, names, v->item_count, "gi_volume");
			free(names);
			if (rc)
				return -1;
			break;
		}
		case MK_BAKE:
			if (parse_bake(c, v, &m->bake))
				return -1;
			break;
		case MK_OUTSIDE:
			if (read_bool(c, v, "allow_outside_root", &m->allow_outside_root))
				return -1;
			break;
		case MK_FOG:
			if (parse_fog(c, v, &m->fog))
				return -1;
			m->has_fog = true;
			m->fog_loc = loc_of(c, v);
			break;
		default:
			return -1;
		}
	}
	if (!seen[MK_NAME])
		return FAIL_AT(c, root, KF_ERR_SCHEMA, "missing required key 'name'");
	if (!has_layers)
		return FAIL_AT(c, root, KF_ERR_SCHEMA,
			"missing required key 'layers' (write \"layers\": [] for a wad with none)");
	return 0;
}

void kf_manifest_free(kf_manifest *m)
{
	if (!m)
		return;
	free(m->path);
	free(m->name);
	for (uint32_t i = 0; i < m->layer_count; i++)
		free(m->layers[i].path);
	free(m->layers);
	for (uint32_t i = 0; i < m->refnode_count; i++) {
		free(m->refnodes[i].name);
		free(m->refnodes[i].ref);
		free(m->refnodes[i].category);
	}
	free(m->refnodes);
	for (uint32_t i = 0; i < m->wad_count; i++)
		free(m->wads[i].path);
	free(m->wads);
	for (uint32_t i = 0; i < m->volume_count; i++)
		kf_gi_volume_free(&m->volumes[i]);
	free(m->volumes);
	kf_bake_settings_free(&m->bake);
	memset(m, 0, sizeof *m);
}

int kf_manifest_parse(const char *path, const char *text, size_t len, kf_manifest *out,
	kf_error *err)
{
	memset(out, 0, sizeof *out);
	if (!path)
		path = "<manifest>";
	/* editors on some systems start UTF-8 files with a byte-order mark, which JSON forbids;
	 * skipping it keeps columns as the editor shows them */
	if (len >= 3 && !memcmp(text, "\xEF\xBB\xBF", 3)) {
		text += 3;
		len -= 3;
	}
	kf_manifest m;
	memset(&m, 0, sizeof m);
	kf_bake_settings_defaults(&m.bake);
	m.path = kf_strdup(path);
	if (!m.path)
		return kf_nomem(err, "%s: manifest", path);
	kf_json_doc doc;
	if (kf_json_parse(path, text, len, &doc, err)) {
		kf_manifest_free(&m);
		return -1;
	}
	ctx c = {m.path, NULL, NULL, err};
	int rc = parse_manifest(&c, doc.root, &m);
	kf_json_doc_free(&doc);
	if (rc) {
		kf_manifest_free(&m);
		return -1;
	}
	*out = m;
	return 0;
}

int kf_manifest_load(const char *path, kf_manifest *out, kf_error *err)
{
	memset(out, 0, sizeof *out);
	void *buf;
	size_t len;
	if (kf_read_file(path, &buf, &len, err))
		return -1;
	int rc = kf_manifest_parse(path, buf, len, out, err);
	free(buf);
	return rc;
}
