/* planstate.c - see planstate.h. */
#include "pipeline/build/planstate.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "formats/alloc.h"
#include "formats/atomic_write.h"
#include "formats/read_file.h"
#include "pipeline/common/buf.h"
#include "pipeline/common/map.h"
#include "pipeline/common/sweep.h"
#include "pipeline/volume/output.h"
#include "pipeline/world/deps.h"
#include "pipeline/world/inputs.h"
#include "pipeline/build/key.h"

#define STATE_MAGIC "kiln-plan 4"
#define ENTRIES_MAGIC "kiln-plan-wad 1\n" /* 16 bytes */

/* ---- the previous plan ---- */

typedef struct old_wad {
	char *name;
	kp_hash fp, lights, entries, runtime;
	kf_aabb bounds;
} old_wad;

typedef struct old_vol {
	char *id;
	kp_hash key, settings;
	kf_aabb box;
	uint32_t dep_first, dep_count; /* into dep_ids */
} old_vol;

struct kp_plan_state {
	char *out_dir;
	kp_hash args;      /* the build arguments it was made for (its A line) */
	old_wad *wads; uint32_t wad_count; uint64_t wad_cap;
	old_vol *vols; uint32_t vol_count; uint64_t vol_cap;
	char **dep_ids; uint32_t dep_n; uint64_t dep_cap;
	kp_strmap wad_by_name, vol_by_id;
};

/* One instance entry as the entry files hold it: the entry hash (pipeline/world/inputs.h) and the
 * instance's world bounds. */
typedef struct entry {
	uint8_t h[32];
	double b[6];
} entry;

/* What this plan knows of each wad of its world (p->wadstate). */
typedef struct wad_new {
	kp_hash fp, lights;
	kf_aabb bounds;         /* of all its instances (excluded ones too: the index holds them) */
	bool dirty;             /* no previous record, or another fingerprint */
	bool have_entries;      /* entries_sha names its entry file (a clean wad: the old one) */
	bool have_runtime;      /* runtime holds its index's runtime hash (a clean wad: the old one;
	                           else the build's, kp_plan_state_set_runtime) */
	kp_hash runtime;
	kp_hash entries_sha;
	uint8_t *blob; size_t blob_size; /* its entry file, to be written */
} wad_new;

typedef struct wadstate {
	wad_new *w; uint32_t count;
} wadstate;

void kp_plan_state_free(kp_plan_state *s)
{
	if (!s)
		return;
	for (uint32_t i = 0; i < s->wad_count; i++)
		free(s->wads[i].name);
	for (uint32_t i = 0; i < s->vol_count; i++)
		free(s->vols[i].id);
	for (uint32_t i = 0; i < s->dep_n; i++)
		free(s->dep_ids[i]);
	free(s->wads);
	free(s->vols);
	free(s->dep_ids);
	free(s->out_dir);
	kp_strmap_free(&s->wad_by_name);
	kp_strmap_free(&s->vol_by_id);
	free(s);
}

void kp_plan_state_wads_free(kp_plan *p)
{
	wadstate *ws = p->wadstate;
	if (!ws)
		return;
	for (uint32_t i = 0; i < ws->count; i++)
		free(ws->w[i].blob);
	free(ws->w);
	free(ws);
	p->wadstate = NULL;
}

kp_hash kp_plan_state_args(const kp_hash *build_args, const kp_plan_options *o, const char *root)
{
	kp_hasher h;
	kp_hasher_init(&h);
	kp_hasher_str(&h, "state", STATE_MAGIC);
	kp_hasher_hash(&h, "build", build_args);
	kp_hasher_str(&h, "backend", o->backend ? o->backend : "cpu");
	kp_hasher_u64(&h, "rays", o->rays);
	kp_hasher_u64(&h, "preview", o->preview);
	kp_hasher_str(&h, "root", root);
	return kp_hasher_final(&h);
}

static void state_file(const char *out_dir, char *buf, size_t n)
{
	snprintf(buf, n, "%s/.kiln/plan", out_dir);
}

static void entries_file(const char *out_dir, const kp_hash *sha, char *buf, size_t n)
{
	char hex[65];
	kp_hash_hex(sha, hex);
	snprintf(buf, n, "%s/.kiln/plan.d/%s", out_dir, hex);
}

/* Six doubles written with %a (exact), read back with strtod. */
static bool read_box(char **s, kf_aabb *b)
{
	double v[6];
	for (int i = 0; i < 6; i++) {
		char *e;
		v[i] = strtod(*s, &e);
		if (e == *s)
			return false;
		*s = e;
	}
	b->lo = kf_v3(v[0], v[1], v[2]);
	b->hi = kf_v3(v[3], v[4], v[5]);
	return true;
}

static char *next_word(char **s)
{
	char *p = *s;
	while (*p == ' ')
		p++;
	if (!*p)
		return NULL;
	char *w = p;
	while (*p && *p != ' ')
		p++;
	if (*p)
		*p++ = 0;
	*s = p;
	return w;
}

/* Room for one more element of arr (n of them, capacity cap): kf_grow, arr kept on failure. */
#define GROW(arr, n, cap) grow_one((void **)&(arr), sizeof *(arr), (n), &(cap))
static bool grow_one(void **arr, size_t elem, uint64_t n, uint64_t *cap)
{
	void *q = kf_grow(*arr, elem, n + 1, cap);
	if (!q)
		return false;
	*arr = q;
	return true;
}

/* Parses the state text; 1 when whole, 0 when damaged, -1 when out of memory. */
static int parse_state(kp_plan_state *s, char *text, const kp_hash *args)
{
	char *line = text, *nl;
	bool first = true, have_args = false;
	for (; *line; line = nl) {
		nl = strchr(line, '\n');
		if (!nl)
			return 0; /* cut short */
		*nl++ = 0;
		if (first) {
			if (strcmp(line, STATE_MAGIC) != 0)
				return 0;
			first = false;
			continue;
		}
		char *p = line;
		char *tag = next_word(&p);
		if (!tag)
			return 0;
		if (strcmp(tag, "A") == 0) {
			kp_hash a;
			char *hx = next_word(&p);
			if (!hx || kp_hash_from_hex(hx, &a) != 0 || (args && !kp_hash_eq(&a, args)))
				return 0;
			s->args = a;
			have_args = true;
		} else if (strcmp(tag, "W") == 0) {
			if (!GROW(s->wads, s->wad_count, s->wad_cap))
				return -1;
			old_wad *o = &s->wads[s->wad_count];
			char *name = next_word(&p), *fp = next_word(&p), *li = next_word(&p), *en = next_word(&p),
				*rt = next_word(&p);
			if (!rt || kp_hash_from_hex(fp, &o->fp) || kp_hash_from_hex(li, &o->lights) ||
				kp_hash_from_hex(en, &o->entries) || kp_hash_from_hex(rt, &o->runtime) ||
				!read_box(&p, &o->bounds))
				return 0;
			if (!(o->name = kf_strdup(name)))
				return -1;
			s->wad_count++;
			if (kp_strmap_put(&s->wad_by_name, name, s->wad_count - 1) != 0)
				return -1;
		} else if (strcmp(tag, "V") == 0) {
			if (!GROW(s->vols, s->vol_count, s->vol_cap))
				return -1;
			old_vol *o = &s->vols[s->vol_count];
			char *id = next_word(&p), *key = next_word(&p), *set = next_word(&p);
			if (!set || kp_hash_from_hex(key, &o->key) || kp_hash_from_hex(set, &o->settings) ||
				!read_box(&p, &o->box))
				return 0;
			char *cnt = next_word(&p), *e;
			if (!cnt)
				return 0;
			unsigned long dc = strtoul(cnt, &e, 10);
			if (*e || dc > 1u << 24)
				return 0;
			if (!(o->id = kf_strdup(id)))
				return -1;
			o->dep_first = s->dep_n;
			o->dep_count = (uint32_t)dc;
			s->vol_count++;
			for (unsigned long k = 0; k < dc; k++) {
				char *d = next_word(&p);
				if (!d)
					return 0;
				if (!GROW(s->dep_ids, s->dep_n, s->dep_cap) || !(s->dep_ids[s->dep_n] = kf_strdup(d)))
					return -1;
				s->dep_n++;
			}
			if (kp_strmap_put(&s->vol_by_id, id, s->vol_count - 1) != 0)
				return -1;
		} else
			return 0;
	}
	return have_args ? 1 : 0;
}

int kp_plan_state_load(const char *out_dir, const kp_hash *args, kp_plan_state **out, kf_error *err)
{
	*out = NULL;
	char path[4096];
	state_file(out_dir, path, sizeof path);
	void *data;
	size_t size;
	kf_error rerr = {0};
	if (kf_read_file_limited(path, (size_t)1 << 31, &data, &size, &rerr) != 0) {
		if (rerr.id == KF_ERR_NOMEM) {
			if (err)
				*err = rerr;
			return -1;
		}
		return 0; /* none (or unreadable): a full plan */
	}
	kp_plan_state *s = kf_calloc(1, sizeof *s);
	char *text = kf_malloc(size + 1);
	if (!s || !text || !(s->out_dir = kf_strdup(out_dir))) {
		free(data);
		free(text);
		kp_plan_state_free(s);
		return kf_nomem(err, "%s", path);
	}
	memcpy(text, data, size);
	text[size] = 0;
	free(data);
	int prc = strlen(text) == size ? parse_state(s, text, args) : 0;
	free(text);
	if (prc < 0) {
		kp_plan_state_free(s);
		return kf_nomem(err, "%s", path);
	}
	if (prc == 0) {
		kp_plan_state_free(s);
		return 0;
	}
	*out = s;
	return 0;
}

bool kp_plan_state_made_for(const kp_plan_state *s, const kp_hash *args)
{
	return s && kp_hash_eq(&s->args, args);
}

/* ---- this plan's wads ---- */

static int cmp_entry(const void *a, const void *b)
{
	return memcmp(a, b, sizeof(entry));
}

/* The wad's entry file: its instances' entries (excluded ones are not in any key), sorted;
 * and o->bounds, the box of all its instances. */
static int make_blob(const kp_world *w, uint32_t wi, wad_new *o)
{
	const kp_wad *wd = &w->wads[wi];
	size_t n = 0;
	entry *e = kf_mallocarray(wd->instance_count + 1, sizeof *e);
	if (!e)
		return -1;
	o->bounds = kf_aabb_empty();
	for (uint64_t i = wd->instance_first; i < wd->instance_first + wd->instance_count; i++) {
		const kp_instance *in = &w->instances[i];
		kf_aabb b = kp_instance_bounds(w, in);
		o->bounds.lo = kf_v3_min(o->bounds.lo, b.lo);
		o->bounds.hi = kf_v3_max(o->bounds.hi, b.hi);
		if (in->flags & KP_INST_EXCLUDED)
			continue;
		kp_hash h = kp_instance_entry_hash(w, in);
		entry *x = &e[n++];
		memset(x, 0, sizeof *x);
		memcpy(x->h, h.b, 32);
		double bb[6] = {b.lo.x, b.lo.y, b.lo.z, b.hi.x, b.hi.y, b.hi.z};
		memcpy(x->b, bb, sizeof bb);
	}
	qsort(e, n, sizeof *e, cmp_entry);
	size_t size = 16 + 8 + n * sizeof *e;
	uint8_t *blob = kf_malloc(size);
	if (!blob) {
		free(e);
		return -1;
	}
	memcpy(blob, ENTRIES_MAGIC, 16);
	uint64_t n64 = n;
	memcpy(blob + 16, &n64, 8);
	if (n)
		memcpy(blob + 24, e, n * sizeof *e);
	free(e);
	o->blob = blob;
	o->blob_size = size;
	o->entries_sha = kp_hash_bytes(blob, size);
	o->have_entries = true;
	return 0;
}

/* Reads an old entry file; 1 with *out (malloc'd) and *n, 0 when missing or damaged, -1 out of
 * memory. */
static int read_entries(const char *out_dir, const kp_hash *sha, entry **out, size_t *n)
{
	char path[4096];
	entries_file(out_dir, sha, path, sizeof path);
	void *data;
	size_t size;
	kf_error rerr = {0};
	*out = NULL;
	*n = 0;
	if (kf_read_file_limited(path, (size_t)1 << 34, &data, &size, &rerr) != 0)
		return rerr.id == KF_ERR_NOMEM ? -1 : 0;
	kp_hash got = kp_hash_bytes(data, size);
	uint64_t cnt = 0;
	if (size >= 24)
		memcpy(&cnt, (uint8_t *)data + 16, 8);
	if (!kp_hash_eq(&got, sha) || size < 24 || memcmp(data, ENTRIES_MAGIC, 16) != 0 ||
		cnt != (size - 24) / sizeof(entry) || (size - 24) % sizeof(entry)) {
		free(data);
		return 0;
	}
	entry *e = kf_mallocarray(cnt + 1, sizeof *e);
	if (!e) {
		free(data);
		return -1;
	}
	if (cnt)
		memcpy(e, (uint8_t *)data + 24, cnt * sizeof *e);
	free(data);
	*out = e;
	*n = cnt;
	return 1;
}

static kf_aabb box_of(const entry *e)
{
	kf_aabb b = {kf_v3(e->b[0], e->b[1], e->b[2]), kf_v3(e->b[3], e->b[4], e->b[5])};
	return b;
}

typedef struct boxes { kf_aabb *b; uint32_t n; uint64_t cap; kf_aabb all; } boxes;

static bool box_push(boxes *s, kf_aabb b)
{
	if (!GROW(s->b, s->n, s->cap))
		return false;
	s->b[s->n++] = b;
	s->all.lo = kf_v3_min(s->all.lo, b.lo);
	s->all.hi = kf_v3_max(s->all.hi, b.hi);
	return true;
}

/* The entries in one sorted list and not the other (a changed instance is in both: its old
 * entry and its new), their bounds into ch. */
static bool diff_entries(const entry *a, size_t an, const entry *b, size_t bn, boxes *ch)
{
	size_t i = 0, j = 0;
	while (i < an || j < bn) {
		int c = i == an ? 1 : j == bn ? -1 : cmp_entry(&a[i], &b[j]);
		if (c == 0) {
			i++;
			j++;
		} else if (c < 0) {
			if (!box_push(ch, box_of(&a[i++])))
				return false;
		} else if (!box_push(ch, box_of(&b[j++])))
			return false;
	}
	return true;
}

/* Overlap of closed boxes, a little grown (the exact tests decide; this only says what to test). */
static bool meet(const kf_aabb *a, const kf_aabb *b)
{
	double s = 1e-9 * (1 + fabs(a->lo.x) + fabs(a->lo.y) + fabs(a->lo.z) + fabs(a->hi.x) +
		fabs(a->hi.y) + fabs(a->hi.z));
	return !(b->lo.x > a->hi.x + s || b->hi.x < a->lo.x - s || b->lo.y > a->hi.y + s ||
		b->hi.y < a->lo.y - s || b->lo.z > a->hi.z + s || b->hi.z < a->lo.z - s);
}

static bool meets_any(const kf_aabb *r, const boxes *s)
{
	if (!s->n || !meet(r, &s->all))
		return false;
	for (uint32_t i = 0; i < s->n; i++)
		if (meet(r, &s->b[i]))
			return true;
	return false;
}

static kp_hash lights_hash(const kp_world *w, uint32_t wi)
{
	const kp_wad *wd = &w->wads[wi];
	kp_hasher h;
	kp_hasher_init(&h);
	for (uint32_t i = wd->light_first; i < wd->light_first + wd->light_count; i++) {
		const kp_light *l = &w->lights[i];
		kp_hasher_hash(&h, "light", &l->hash);
		kp_hasher_u64(&h, "flags", l->flags);
		kp_hasher_str(&h, "category", l->category);
	}
	return kp_hasher_final(&h);
}

/* Fingerprints (the world's: pipeline/world/world.h kp_wad.fingerprint) and light hashes of
 * every wad of p's world into p->wadstate. */
static int wads_compute(kp_plan *p)
{
	const kp_world *w = p->w;
	wadstate *ws = kf_calloc(1, sizeof *ws);
	if (!ws)
		return -1;
	p->wadstate = ws;
	ws->w = kf_calloc((size_t)w->wad_count + 1, sizeof *ws->w);
	if (!ws->w)
		return -1;
	ws->count = w->wad_count;
	for (uint32_t wi = 0; wi < w->wad_count; wi++) {
		wad_new *o = &ws->w[wi];
		o->fp = w->wads[wi].fingerprint;
		o->lights = lights_hash(w, wi);
		o->bounds = kf_aabb_empty();
	}
	return 0;
}

int kp_plan_state_mark(const kp_plan_state *old, kp_plan *p, kf_error *err)
{
	const kp_world *w = p->w;
	uint32_t n = p->count;
	if (wads_compute(p) != 0)
		return kf_nomem(err, "planning %u wads: their fingerprints", w->wad_count);
	wadstate *ws = p->wadstate;
	bool all = old == NULL;
	boxes changed = {0}, moved = {0};
	changed.all = moved.all = kf_aabb_empty();
	uint8_t *seen_old = NULL;
	kp_strmap by_id = {0};
	int rc = 0;
	if (!all && !(seen_old = kf_calloc((size_t)old->wad_count + 1, 1))) {
		rc = -1;
		goto out;
	}
	/* volumes, found by id (kp_plan_find is a scan: ten thousand volumes) */
	for (uint32_t v = 0; v < n && !all; v++)
		if (kp_strmap_put(&by_id, p->t[v].id, v) != 0) {
			rc = -1;
			goto out;
		}
	/* wads: clean (same fingerprint: the same instances) or dirty (diffed) */
	for (uint32_t wi = 0; wi < w->wad_count && !all; wi++) {
		wad_new *o = &ws->w[wi];
		uint32_t oi;
		const old_wad *ow = kp_strmap_get(&old->wad_by_name, w->wads[wi].name, &oi) ? &old->wads[oi] : NULL;
		if (ow)
			seen_old[oi] = 1;
		if (ow && kp_hash_eq(&ow->fp, &o->fp)) {
			o->bounds = ow->bounds;
			o->entries_sha = ow->entries;
			o->have_entries = true;
			o->runtime = ow->runtime; /* a function of its files, as its instances are */
			o->have_runtime = true;
			if (!kp_hash_eq(&ow->lights, &o->lights))
				all = true; /* cannot be: the same files give the same lights; plan in full */
			continue;
		}
		o->dirty = true;
		if (make_blob(w, wi, o) != 0) {
			rc = -1;
			goto out;
		}
		if (!ow ? w->wads[wi].light_count > 0 : !kp_hash_eq(&ow->lights, &o->lights)) {
			all = true; /* a light changed: where it reaches is every volume's question */
			break;
		}
		entry *oe = NULL;
		size_t on = 0;
		if (ow) {
			int r = read_entries(old->out_dir, &ow->entries, &oe, &on);
			if (r < 0) {
				rc = -1;
				goto out;
			}
			if (r == 0) {
				all = true; /* the old entries are gone: nothing to diff against */
				break;
			}
		}
		const entry *ne = (const entry *)(o->blob + 24);
		size_t nn = (o->blob_size - 24) / sizeof(entry);
		bool ok = diff_entries(oe, on, ne, nn, &changed);
		free(oe);
		if (!ok) {
			rc = -1;
			goto out;
		}
		/* its volumes that changed (settings: transform, priority, ...), were added or are
		 * gone, old and new boxes: a volume that overlaps one may blend otherwise */
		for (uint32_t v = 0; v < n; v++) {
			if (w->volumes[v].wad != wi)
				continue;
			kp_plan_target *t = &p->t[v];
			t->settings = kp_plan_volume_settings(p, v);
			uint32_t ov;
			const old_vol *ovl = kp_strmap_get(&old->vol_by_id, t->id, &ov) ? &old->vols[ov] : NULL;
			if ((!ovl || !kp_hash_eq(&ovl->settings, &t->settings)) && !box_push(&moved, kp_volume_bounds(&w->volumes[v]))) {
				rc = -1;
				goto out;
			}
		}
		if (ow) {
			size_t nl = strlen(ow->name);
			for (uint32_t k = 0; k < old->vol_count; k++) {
				const old_vol *ovl = &old->vols[k];
				if (strncmp(ovl->id, ow->name, nl) != 0 || ovl->id[nl] != '/')
					continue;
				uint32_t v;
				bool same = kp_strmap_get(&by_id, ovl->id, &v) && w->volumes[v].wad == wi &&
					kp_hash_eq(&ovl->settings, &p->t[v].settings);
				if (!same && !box_push(&moved, ovl->box)) {
					rc = -1;
					goto out;
				}
			}
		}
	}
	/* wads that are gone: their instances and volumes were there */
	for (uint32_t oi = 0; !all && oi < old->wad_count; oi++) {
		if (seen_old[oi])
			continue;
		const old_wad *ow = &old->wads[oi];
		kp_hasher h;
		kp_hasher_init(&h);
		kp_hash empty = kp_hasher_final(&h);
		if (!kp_hash_eq(&ow->lights, &empty)) {
			all = true;
			break;
		}
		entry *oe = NULL;
		size_t on = 0;
		int r = read_entries(old->out_dir, &ow->entries, &oe, &on);
		if (r < 0) {
			rc = -1;
			goto out;
		}
		if (r == 0) {
			all = true;
			break;
		}
		bool ok = diff_entries(oe, on, NULL, 0, &changed);
		free(oe);
		size_t nl = strlen(ow->name);
		for (uint32_t k = 0; ok && k < old->vol_count; k++)
			if (strncmp(old->vols[k].id, ow->name, nl) == 0 && old->vols[k].id[nl] == '/')
				ok = box_push(&moved, old->vols[k].box);
		if (!ok) {
			rc = -1;
			goto out;
		}
	}
	/* reflection probes reach a volume's settings from any wad (a probe of one wad may sit in
	 * another's volume), and the sky's content reaches those of a volume with probes: with any
	 * wad changed, every volume's settings are computed again, and always those of a volume
	 * with probes (cheap: a hash of its fields) */
	bool any_dirty = false;
	for (uint32_t wi = 0; wi < w->wad_count && !all; wi++)
		any_dirty |= ws->w[wi].dirty;
	for (uint32_t i = 0; i < n; i++) {
		uint32_t v = p->order[i];
		kp_plan_target *t = &p->t[v];
		uint32_t ov;
		const old_vol *o = NULL;
		if (!all && kp_strmap_get(&old->vol_by_id, t->id, &ov))
			o = &old->vols[ov];
		bool wad_dirty = ws->w[w->volumes[v].wad].dirty;
		bool recheck = !all && !wad_dirty && (any_dirty || w->volumes[v].probe_count > 0);
		if (recheck)
			t->settings = kp_plan_volume_settings(p, v);
		/* a changed wad's volume, or one rechecked: computed again when its settings changed
		 * (a clean wad's others are its files', as they were) */
		bool fresh = all || !o || ((wad_dirty || recheck) && !kp_hash_eq(&o->settings, &t->settings));
		if (!fresh) {
			kf_aabb region = kp_volume_region(&w->volumes[v]), box = kp_volume_bounds(&w->volumes[v]);
			fresh = meets_any(&region, &changed) || meets_any(&box, &moved);
		}
		if (!fresh) {
			/* the previous dependencies, in volume order as a full plan lists them, each
			 * planned already (higher priority) and not computed again */
			t->deps = kf_mallocarray((size_t)o->dep_count + 1, sizeof *t->deps);
			if (!t->deps) {
				rc = -1;
				goto out;
			}
			t->dep_count = o->dep_count;
			for (uint32_t k = 0; k < o->dep_count && !fresh; k++) {
				uint32_t f;
				if (!kp_strmap_get(&by_id, old->dep_ids[o->dep_first + k], &f) || p->fresh[f] ||
					(k > 0 && f <= t->deps[k - 1]))
					fresh = true;
				else
					t->deps[k] = f;
			}
			if (fresh) {
				free(t->deps);
				t->deps = NULL;
				t->dep_count = 0;
			}
		}
		if (fresh) {
			p->fresh[v] = 1;
			p->fresh_count++;
			continue;
		}
		t->key = o->key;
		t->settings = o->settings;
		kp_hash_hex(&t->key, t->key_hex);
	}
	p->incremental = !all;
out:
	kp_strmap_free(&by_id);
	free(seen_old);
	free(changed.b);
	free(moved.b);
	if (rc != 0)
		return kf_nomem(err, "planning %u volumes from the previous plan", n);
	return 0;
}

int kp_plan_state_index_wads(const kp_plan *p, uint8_t **out)
{
	const kp_world *w = p->w;
	const wadstate *ws = p->wadstate;
	uint8_t *m = kf_calloc((size_t)w->wad_count + 1, 1);
	boxes r = {0};
	r.all = kf_aabb_empty();
	if (!m)
		return -1;
	for (uint32_t v = 0; v < p->count; v++)
		if ((p->fresh[v] || p->need[v]) && !box_push(&r, kp_volume_region(&w->volumes[v]))) {
			free(m);
			free(r.b);
			return -1;
		}
	for (uint32_t wi = 0; wi < w->wad_count; wi++) {
		const kf_aabb *b = &ws->w[wi].bounds;
		uint64_t count = w->wads[wi].instance_count + w->wads[wi].deferred; /* loaded or not */
		if (count && b->lo.x <= b->hi.x)
			m[wi] = meets_any(b, &r);
		else if (count)
			m[wi] = 1; /* no bounds known: index it */
	}
	free(r.b);
	*out = m;
	return 0;
}

/* %a: exact, and strtod reads it back (inf too) */
static int put_box(char *buf, size_t n, const kf_aabb *b)
{
	return snprintf(buf, n, " %a %a %a %a %a %a", b->lo.x, b->lo.y, b->lo.z, b->hi.x, b->hi.y, b->hi.z);
}

/* Removes entry files no state names (after a new state is in place); -1 when out of memory
 * (nothing removed: the files are only stale). */
static int sweep_entries(const char *dir, const kp_plan *p)
{
	const wadstate *ws = p->wadstate;
	kp_strmap keep = {0};
	bool ok = true;
	for (uint32_t wi = 0; wi < ws->count && ok; wi++) {
		char hex[65];
		kp_hash_hex(&ws->w[wi].entries_sha, hex);
		ok = kp_strmap_put(&keep, hex, 1) == 0;
	}
	if (ok)
		kp_dir_keep_only(dir, &keep);
	kp_strmap_free(&keep);
	return ok ? 0 : -1;
}

int kp_plan_state_save(const kp_plan *p, const kp_plan_state *old, const char *out_dir,
	const kp_hash *args, kf_error *err)
{
	const kp_world *w = p->w;
	wadstate *ws = p->wadstate;
	bool dirty = false;
	for (uint32_t wi = 0; wi < ws->count; wi++)
		dirty |= ws->w[wi].dirty;
	if (old && p->incremental && p->fresh_count == 0 && !dirty)
		return 0; /* the same plan */
	char dir[4096], path[4096];
	snprintf(dir, sizeof dir, "%s/.kiln/plan.d", out_dir);
	bool wrote = false;
	for (uint32_t wi = 0; wi < ws->count; wi++) {
		wad_new *o = &ws->w[wi];
		if (!o->have_entries) {
			if (make_blob(w, wi, o) != 0)
				return kf_nomem(err, "wad '%s': its plan entries", w->wads[wi].name);
		}
		if (!o->blob)
			continue;
		entries_file(out_dir, &o->entries_sha, path, sizeof path);
		struct stat st;
		if (stat(path, &st) == 0)
			continue;
		if (kp_mkdirs_below(out_dir, path, err) != 0 || kf_write_atomic(path, o->blob, o->blob_size, err) != 0)
			return -1;
		wrote = true;
	}
	kp_buf b = {0};
	char line[8192], hex[3][65];
	kp_buf_puts(&b, STATE_MAGIC "\n");
	kp_hash_hex(args, hex[0]);
	snprintf(line, sizeof line, "A %s\n", hex[0]);
	kp_buf_puts(&b, line);
	for (uint32_t wi = 0; wi < ws->count; wi++) {
		const wad_new *o = &ws->w[wi];
		char rt[65];
		kp_hash_hex(&o->fp, hex[0]);
		kp_hash_hex(&o->lights, hex[1]);
		kp_hash_hex(&o->entries_sha, hex[2]);
		kp_hash_hex(&o->runtime, rt);
		int l = snprintf(line, sizeof line, "W %s %s %s %s %s", w->wads[wi].name, hex[0], hex[1],
			hex[2], rt);
		put_box(line + l, sizeof line - (size_t)l, &o->bounds);
		kp_buf_puts(&b, line);
		kp_buf_puts(&b, "\n");
	}
	for (uint32_t v = 0; v < p->count; v++) {
		const kp_plan_target *t = &p->t[v];
		kf_aabb box = kp_volume_bounds(&w->volumes[v]);
		char set[65];
		kp_hash_hex(&t->settings, set);
		int l = snprintf(line, sizeof line, "V %s %s %s", t->id, t->key_hex, set);
		l += put_box(line + l, sizeof line - (size_t)l, &box);
		snprintf(line + l, sizeof line - (size_t)l, " %u", t->dep_count);
		kp_buf_puts(&b, line);
		for (uint32_t k = 0; k < t->dep_count; k++) {
			kp_buf_puts(&b, " ");
			kp_buf_puts(&b, p->t[t->deps[k]].id);
		}
		kp_buf_puts(&b, "\n");
	}
	if (b.oom) {
		kp_buf_free(&b);
		return kf_nomem(err, "the plan's state");
	}
	state_file(out_dir, path, sizeof path);
	int rc = kp_mkdirs_below(out_dir, path, err) == 0 && kf_write_atomic(path, b.s, b.len, err) == 0 ? 0 : -1;
	free(b.s);
	if (rc == 0 && wrote && sweep_entries(dir, p) != 0)
		rc = kf_nomem(err, "%s: the entries it no longer names", dir);
	return rc;
}

bool kp_plan_state_runtime(const kp_plan *p, uint32_t wi, kp_hash *out)
{
	const wadstate *ws = p->wadstate;
	if (!ws || wi >= ws->count || !ws->w[wi].have_runtime)
		return false;
	*out = ws->w[wi].runtime;
	return true;
}

void kp_plan_state_set_runtime(kp_plan *p, uint32_t wi, const kp_hash *h)
{
	wadstate *ws = p->wadstate;
	if (!ws || wi >= ws->count)
		return;
	ws->w[wi].runtime = *h;
	ws->w[wi].have_runtime = true;
}

uint32_t kp_plan_state_wad_count(const kp_plan_state *s)
{
	return s ? s->wad_count : 0;
}

void kp_plan_state_wad(const kp_plan_state *s, uint32_t i, const char **name, kp_hash *fp)
{
	*name = s->wads[i].name;
	*fp = s->wads[i].fp;
}

kp_hash kp_plan_volume_settings(const kp_plan *p, uint32_t v)
{
	const kp_volume *vol = &p->w->volumes[v];
	kp_hash k = kp_volume_key_settings(p->w, v, p->backend, &p->t[v].bake);
	kp_hasher h;
	kp_hasher_init(&h);
	kp_hasher_hash(&h, "key settings", &k);
	for (uint32_t i = 0; i < vol->bake.exclude_category_count; i++)
		kp_hasher_str(&h, "exclude category", vol->bake.exclude_categories[i]);
	return kp_hasher_final(&h);
}
