/* inputs.c - see inputs.h. */
#include "pipeline/world/inputs.h"

#include <stdlib.h>
#include <string.h>

#include "formats/alloc.h"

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
	*out = NULL;
	if (n == UINT64_MAX)
		return UINT64_MAX;
	keyed *k = kf_mallocarray(n + 1, sizeof *k);
	if (!k) {
		free(hits);
		return UINT64_MAX;
	}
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

uint32_t kp_volume_lights(const kp_world *w, uint32_t vi, uint32_t **out)
{
	const kp_volume *v = &w->volumes[vi];
	keyed *k = kf_mallocarray((size_t)w->light_count + 1, sizeof *k);
	uint32_t *idx = kf_mallocarray((size_t)w->light_count + 1, sizeof *idx);
	if (!k || !idx) {
		free(k);
		free(idx);
		*out = NULL;
		return UINT32_MAX;
	}
	uint32_t n = 0;
	for (uint32_t i = 0; i < w->light_count; i++)
		if (kp_light_reaches(w, &w->lights[i], v)) {
			k[n].h = kp_light_entry_hash(&w->lights[i]);
			k[n].i = i;
			n++;
		}
	qsort(k, n, sizeof *k, cmp_keyed);
	for (uint32_t i = 0; i < n; i++)
		idx[i] = (uint32_t)k[i].i;
	free(k);
	*out = idx;
	return n;
}
