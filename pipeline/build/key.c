/* key.c - volume keys. */
#include "pipeline/build/key.h"

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "formats/alloc.h"
#include "pipeline/world/inputs.h"
#include "pipeline/volume/varres.h"

/* ---- the settings fields ---- */

typedef struct field_out { kp_key_field *f; uint32_t n; } field_out;

static void put(field_out *o, const char *name, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static void put(field_out *o, const char *name, const char *fmt, ...)
{
	if (o->n >= KP_KEY_FIELD_MAX)
		return; /* the table below has fewer: test_key checks */
	kp_key_field *f = &o->f[o->n++];
	f->name = name;
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(f->text, sizeof f->text, fmt, ap);
	va_end(ap);
}

static int probe_cmp(const kp_world *w, const kp_probe *a, const kp_probe *b)
{
	int c = strcmp(w->wads[a->wad].name, w->wads[b->wad].name);
	return c ? c : strcmp(a->name, b->name);
}

static int fog_cmp(const kp_world *w, const kp_fog_box *a, const kp_fog_box *b)
{
	int c = strcmp(w->wads[a->wad].name, w->wads[b->wad].name);
	return c ? c : strcmp(a->name, b->name);
}

/* -0 and +0 bake the same: one text for both */
static double unsigned_zero(double v)
{
	return v == 0 ? 0 : v;
}

/* A probe's or a fog box's wad, name and world transform */
static void hash_place(kp_hasher *h, const char *wad, const char *name, const kf_mat4 *world)
{
	kp_hasher_str(h, "wad", wad);
	kp_hasher_str(h, "name", name);
	double xf[16];
	for (int j = 0; j < 16; j++)
		xf[j] = unsigned_zero(world->m[j]);
	kp_hasher_field(h, "world", xf, sizeof xf);
}

static void hash_fog(kp_hasher *h, const char *tag, const kf_fog *f)
{
	double v[6] = { unsigned_zero(f->density), unsigned_zero(f->albedo[0]), unsigned_zero(f->albedo[1]),
		unsigned_zero(f->albedo[2]), unsigned_zero(f->falloff_height), unsigned_zero(f->falloff_base) };
	kp_hasher_field(h, tag, v, sizeof v);
}

uint32_t kp_volume_key_fields(const kp_world *w, uint32_t vi, const char *backend,
	const kp_bake_options *bo, kp_key_field *out)
{
	const kp_volume *v = &w->volumes[vi];
	field_out o = {out, 0};
	/* everything authored that reaches the bake or the file format, and what made it */
	put(&o, "baker", "%s", KP_BAKER_VERSION);
	put(&o, "backend", "%s", backend);
	put(&o, "wad", "%s", w->wads[v->wad].name);
	put(&o, "name", "%s", v->name);
	const double *m = v->def.transform.m;
	put(&o, "transform", "%.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g",
		unsigned_zero(m[0]), unsigned_zero(m[1]), unsigned_zero(m[2]), unsigned_zero(m[4]),
		unsigned_zero(m[5]), unsigned_zero(m[6]), unsigned_zero(m[8]), unsigned_zero(m[9]),
		unsigned_zero(m[10]), unsigned_zero(m[12]), unsigned_zero(m[13]), unsigned_zero(m[14]));
	put(&o, "priority", "%d", v->def.priority);
	put(&o, "voxel_size", "%.17g", unsigned_zero(v->def.voxel_size));
	put(&o, "memory_budget", "%llu", (unsigned long long)v->def.memory_budget);
	put(&o, "variable_resolution", "%d", v->def.variable_resolution);
	if (v->def.variable_resolution) { /* what only variable resolution reads */
		put(&o, "varres_layout", "%s", KP_VARRES_LAYOUT_VERSION);
		put(&o, "indirection_cell", "%.17g", unsigned_zero(v->def.indirection_cell));
		put(&o, "max_block", "%u", v->def.max_block);
	}
	put(&o, "compression", "%d", v->def.compression);
	put(&o, "band0_full_float", "%d", v->def.band0_full_float);
	put(&o, "rays", "%u", bo->rays);
	/* the count the baker uses (bake.h: 0 = KP_RESOLVE_RAYS_MUL x rays) */
	put(&o, "final_gather_rays", "%llu", (unsigned long long)(bo->resolve_rays ? bo->resolve_rays :
		(uint64_t)bo->rays * KP_RESOLVE_RAYS_MUL));
	put(&o, "surfel_spacing", "%.17g", unsigned_zero(bo->surfel_spacing));
	put(&o, "margin", "%.17g", unsigned_zero(v->bake.margin)); /* gather's, not the baker's */
	put(&o, "bounces", "%u", bo->bounces == KP_BOUNCES_NONE ? 0 : bo->bounces);
	put(&o, "seed", "%llu", (unsigned long long)bo->seed);
	if (bo->target_error > 0) { /* only then: keys of volumes without it stay as they were */
		put(&o, "target_error", "%.17g", bo->target_error);
		/* what the estimate covers: since kiln-bake-6's first rounds it leaves out the
		 * samples inside geometry (volbake.c); a key of the old estimate's bytes differs */
		put(&o, "target_error_over", "%s", "valid samples");
	}
	/* the reflection probes it bakes (only when it has any: other keys stay as they were):
	 * each one's name, place and settings, and the sky, which a probe's cubemap shows and its
	 * surfaces reflect (a volume's own light takes the sky at runtime) */
	uint32_t np = kp_volume_probes(w, vi, NULL);
	if (np) {
		kp_hasher h;
		kp_hasher_init(&h);
		kp_hasher_str(&h, "probe_render", KP_PROBE_RENDER_VERSION);
		/* in kp_volume_probes' order, found without allocating: each next is the least
		 * (wad name, name) above the last (names are unique in a wad) */
		const kp_probe *last = NULL;
		for (uint32_t k = 0; k < np; k++) {
			const kp_probe *p = NULL;
			for (uint32_t i = 0; i < w->probe_count; i++) {
				const kp_probe *q = &w->probes[i];
				if (q->volume != vi || (last && probe_cmp(w, q, last) <= 0))
					continue;
				if (!p || probe_cmp(w, q, p) < 0)
					p = q;
			}
			last = p;
			hash_place(&h, w->wads[p->wad].name, p->name, &p->world);
			kp_hasher_u64(&h, "resolution", p->def.resolution);
			kp_hasher_field(&h, "desaturate", &p->def.desaturate, sizeof p->def.desaturate);
			kp_hasher_field(&h, "directionality", &p->def.directionality, sizeof p->def.directionality);
			kp_hasher_u64(&h, "box", p->def.box);
		}
		int32_t sf = w->wads[v->wad].sky_file;
		if (sf >= 0)
			kp_hasher_hash(&h, "sky", &w->files[sf].hash);
		kp_hash ph = kp_hasher_final(&h);
		char hex[65];
		kp_hash_hex(&ph, hex);
		put(&o, "reflection_probes", "%u %s", np, hex);
	}
	/* the fog its bake crosses (only when there is some: other keys stay as they were): its
	 * wad's, then the boxes that reach its region, each one's place and definition, and how
	 * the bakers treat fog (a stacked wad's inherited fog is its parent's values: the same) */
	const kp_wad *wd = &w->wads[v->wad];
	bool wad_fog = wd->has_fog && wd->fog.density > 0;
	uint32_t nf = kp_volume_fog_boxes(w, vi, NULL);
	if (wad_fog || nf) {
		kp_hasher h;
		kp_hasher_init(&h);
		kp_hasher_str(&h, "fog_transfer", KP_FOG_VERSION);
		if (wad_fog)
			hash_fog(&h, "wad_fog", &wd->fog);
		/* in kp_volume_fog_boxes' order, found without allocating (as the probes above) */
		const kp_fog_box *last = NULL;
		for (uint32_t k = 0; k < nf; k++) {
			const kp_fog_box *p = NULL;
			kf_aabb r = kp_volume_region(v);
			for (uint32_t i = 0; i < w->fog_box_count; i++) {
				const kp_fog_box *q = &w->fog_boxes[i];
				if (!(q->def.density > 0) || !kf_aabb_overlap(&q->bounds, &r) ||
					(last && fog_cmp(w, q, last) <= 0))
					continue;
				if (!p || fog_cmp(w, q, p) < 0)
					p = q;
			}
			last = p;
			hash_place(&h, w->wads[p->wad].name, p->name, &p->world);
			hash_fog(&h, "fog", &p->def);
		}
		kp_hash fh = kp_hasher_final(&h);
		char hex[65];
		kp_hash_hex(&fh, hex);
		put(&o, "fog", "%s%u %s", wad_fog ? "wad + " : "", nf, hex);
	}
	/* the gather's and the dependencies' (kp_light_range): how far a light without a range
	 * reaches, so which lights are inputs and the range the bakers window them with */
	put(&o, "light_cutoff_lux", "%.17g", v->bake.light_cutoff_lux);
	/* exclude_categories reach the key through the light set; the sky does not at all */
	return o.n;
}

kp_hash kp_volume_key_settings(const kp_world *w, uint32_t vi, const char *backend,
	const kp_bake_options *bo)
{
	kp_key_field f[KP_KEY_FIELD_MAX];
	uint32_t nf = kp_volume_key_fields(w, vi, backend, bo, f);
	kp_hasher h;
	kp_hasher_init(&h);
	for (uint32_t i = 0; i < nf; i++)
		kp_hasher_str(&h, f[i].name, f[i].text);
	return kp_hasher_final(&h);
}

int kp_volume_key_compute(const kp_world *w, const kp_index *ix, uint32_t vi, const char *backend,
	const kp_bake_options *bo, const kp_hash *dep_keys, uint32_t dep_count, kp_volume_key *out,
	kf_error *err)
{
	memset(out, 0, sizeof *out);
	out->settings = kp_volume_key_settings(w, vi, backend, bo);
	kp_hasher h;

	uint64_t *ins;
	uint64_t n = kp_volume_inputs(w, ix, vi, &ins);
	if (n == UINT64_MAX)
		return kf_nomem(err, "volume '%s': its instances", w->volumes[vi].name);
	kp_hasher_init(&h);
	for (uint64_t i = 0; i < n; i++) {
		kp_hash e = kp_instance_entry_hash(w, &w->instances[ins[i]]);
		kp_hasher_update(&h, e.b, 32);
	}
	out->instances = kp_hasher_final(&h);
	out->instance_count = n;
	free(ins);

	uint32_t *lights;
	uint32_t ln = kp_volume_lights(w, vi, &lights);
	if (ln == UINT32_MAX)
		return kf_nomem(err, "volume '%s': its lights", w->volumes[vi].name);
	kp_hasher_init(&h);
	for (uint32_t i = 0; i < ln; i++) {
		kp_hash e = kp_light_entry_hash(&w->lights[lights[i]]);
		kp_hasher_update(&h, e.b, 32);
	}
	out->lights = kp_hasher_final(&h);
	out->light_count = ln;
	free(lights);

	kp_hasher_init(&h);
	kp_hasher_hash(&h, "settings", &out->settings);
	kp_hasher_hash(&h, "instances", &out->instances);
	kp_hasher_hash(&h, "lights", &out->lights);
	for (uint32_t i = 0; i < dep_count; i++)
		kp_hasher_hash(&h, "dep", &dep_keys[i]);
	out->key = kp_hasher_final(&h);
	return 0;
}
