/* key.c - volume keys. */
#include "key.h"

#include <stdlib.h>
#include <string.h>

#include "gather.h"
#include "varres.h"

kp_hash kp_instance_entry_hash(const kp_world *w, const kp_instance *in)
{
	kp_hasher h;
	kp_hasher_init(&h);
	kp_hasher_hash(&h, "mesh", &w->meshes[in->mesh].hash);
	double xf[12];
	for (int i = 0; i < 12; i++)
		xf[i] = in->xf[i] == 0 ? 0 : in->xf[i]; /* -0 == +0 */
	kp_hasher_field(&h, "xf", xf, sizeof xf);
	kp_hasher_u64(&h, "flags", in->flags & (KP_INST_EXCLUDED | KP_INST_TWO_SIDED));
	return kp_hasher_final(&h);
}

kp_hash kp_light_entry_hash(const kp_light *l)
{
	kp_hasher h;
	kp_hasher_init(&h);
	kp_hasher_hash(&h, "light", &l->hash);
	return kp_hasher_final(&h);
}

typedef struct keyed { kp_hash h; uint64_t i; } keyed;

static int cmp_keyed(const void *a, const void *b)
{
	const keyed *x = a, *y = b;
	int c = memcmp(x->h.b, y->h.b, 32);
	if (c)
		return c;
	return x->i < y->i ? -1 : x->i > y->i;
}

uint64_t kp_volume_inputs(const kp_world *w, const kp_index *ix, uint32_t vi, uint64_t **out)
{
	kf_aabb region = kp_volume_region(&w->volumes[vi]);
	uint64_t *hits;
	uint64_t n = kp_index_query(ix, &region, &hits);
	keyed *k = malloc((n + 1) * sizeof *k);
	uint64_t m = 0;
	for (uint64_t i = 0; i < n; i++) {
		const kp_instance *in = &w->instances[hits[i]];
		if (in->flags & KP_INST_EXCLUDED)
			continue;
		k[m].h = kp_instance_entry_hash(w, in);
		k[m].i = hits[i];
		m++;
	}
	qsort(k, m, sizeof *k, cmp_keyed);
	for (uint64_t i = 0; i < m; i++)
		hits[i] = k[i].i;
	free(k);
	*out = hits;
	return m;
}

void kp_volume_key_compute(const kp_world *w, const kp_index *ix, uint32_t vi, const char *backend,
	const kp_hash *dep_keys, uint32_t dep_count, kp_volume_key *out)
{
	memset(out, 0, sizeof *out);
	const kp_volume *v = &w->volumes[vi];
	/* settings: everything authored that reaches the bake or the file format */
	kp_hasher h;
	kp_hasher_init(&h);
	kp_hasher_str(&h, "baker", KP_BAKER_VERSION);
	kp_hasher_str(&h, "backend", backend);
	kp_hasher_str(&h, "wad", w->wads[v->wad].name);
	kp_hasher_str(&h, "name", v->name);
	kp_hasher_field(&h, "transform", v->def.transform.m, sizeof v->def.transform.m);
	kp_hasher_u64(&h, "priority", (uint64_t)(int64_t)v->def.priority);
	kp_hasher_f64(&h, "voxel_size", v->def.voxel_size);
	kp_hasher_u64(&h, "budget", v->def.memory_budget);
	kp_hasher_u64(&h, "varres", v->def.variable_resolution);
	if (v->def.variable_resolution) { /* what only variable resolution reads */
		kp_hasher_str(&h, "varres_layout", KP_VARRES_LAYOUT_VERSION);
		kp_hasher_f64(&h, "indirection_cell", v->def.indirection_cell);
		kp_hasher_u64(&h, "max_block", v->def.max_block);
	}
	kp_hasher_u64(&h, "compression", v->def.compression);
	kp_hasher_u64(&h, "band0_float", v->def.band0_full_float);
	kp_hasher_u64(&h, "rays", v->bake.rays);
	kp_hasher_f64(&h, "spacing", v->bake.surfel_spacing);
	kp_hasher_f64(&h, "margin", v->bake.margin);
	kp_hasher_u64(&h, "bounces", v->bake.bounces);
	kp_hasher_u64(&h, "seed", v->bake.seed);
	/* exclude_categories reach the key through the light set; the sky does not at all */
	out->settings = kp_hasher_final(&h);

	uint64_t *ins;
	uint64_t n = kp_volume_inputs(w, ix, vi, &ins);
	kp_hasher_init(&h);
	for (uint64_t i = 0; i < n; i++) {
		kp_hash e = kp_instance_entry_hash(w, &w->instances[ins[i]]);
		kp_hasher_update(&h, e.b, 32);
	}
	out->instances = kp_hasher_final(&h);
	out->instance_count = n;
	free(ins);

	keyed *lk = malloc((w->light_count + 1) * sizeof *lk);
	uint32_t ln = 0;
	for (uint32_t i = 0; i < w->light_count; i++)
		if (kp_light_reaches(w, &w->lights[i], v)) {
			lk[ln].h = kp_light_entry_hash(&w->lights[i]);
			lk[ln].i = i;
			ln++;
		}
	qsort(lk, ln, sizeof *lk, cmp_keyed);
	kp_hasher_init(&h);
	for (uint32_t i = 0; i < ln; i++)
		kp_hasher_update(&h, lk[i].h.b, 32);
	out->lights = kp_hasher_final(&h);
	out->light_count = ln;
	free(lk);

	kp_hasher_init(&h);
	kp_hasher_hash(&h, "settings", &out->settings);
	kp_hasher_hash(&h, "instances", &out->instances);
	kp_hasher_hash(&h, "lights", &out->lights);
	for (uint32_t i = 0; i < dep_count; i++)
		kp_hasher_hash(&h, "dep", &dep_keys[i]);
	out->key = kp_hasher_final(&h);
}
