/* plan.c - see plan.h. */
#include "pipeline/build/plan.h"

#include "pipeline/bake/settings.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "formats/alloc.h"
#include "pipeline/world/deps.h"
#include "pipeline/build/explain.h"
#include "pipeline/build/key.h"
#include "pipeline/build/planstate.h"
#include "pipeline/volume/volbake.h"

static int cmp_prio(const void *a, const void *b, void *u)
{
	const kp_world *w = u;
	uint32_t x = *(const uint32_t *)a, y = *(const uint32_t *)b;
	int32_t px = w->volumes[x].def.priority, py = w->volumes[y].def.priority;
	if (px != py)
		return px > py ? -1 : 1;
	return x < y ? -1 : x > y;
}

int kp_plan_begin(const kp_world *w, const kp_plan_options *o, const struct kp_plan_state *old,
	kp_plan *p, kf_error *err)
{
	memset(p, 0, sizeof *p);
	p->w = w;
	p->backend = o->backend ? o->backend : "cpu";
	uint32_t n = w->volume_count;
	p->count = n;
	p->t = kf_calloc((size_t)n + 1, sizeof *p->t);
	p->order = p->t ? kf_mallocarray((size_t)n + 1, sizeof *p->order) : NULL;
	p->fresh = p->order ? kf_calloc((size_t)n + 1, 1) : NULL;
	p->need = p->fresh ? kf_calloc((size_t)n + 1, 1) : NULL;
	if (!p->need)
		return kf_nomem(err, "planning %u volumes", n);
	for (uint32_t v = 0; v < n; v++)
		p->order[v] = v;
	qsort_r(p->order, n, sizeof *p->order, cmp_prio, (void *)w);
	for (uint32_t i = 0; i < n; i++) {
		uint32_t v = p->order[i];
		kp_plan_target *t = &p->t[v];
		t->vol = v;
		size_t idl = strlen(w->wads[w->volumes[v].wad].name) + strlen(w->volumes[v].name) + 2;
		t->id = kf_malloc(idl);
		if (!t->id)
			return kf_nomem(err, "volume '%s': its target id", w->volumes[v].name);
		snprintf(t->id, idl, "%s/%s", w->wads[w->volumes[v].wad].name, w->volumes[v].name);
		t->bake = kp_volume_bake_options(&w->volumes[v]);
		if (o->rays)
			t->bake.rays = o->rays;
		if (o->preview)
			kp_bake_preview(&t->bake);
	}
	/* which keys to compute: all of them without a previous plan */
	return kp_plan_state_mark(old, p, err);
}

int kp_plan_end(kp_plan *p, kf_error *err)
{
	const kp_world *w = p->w;
	uint32_t n = p->count;
	/* the wads whose instances the index holds; all in a full plan */
	if (p->incremental && !p->index_wads && kp_plan_state_index_wads(p, &p->index_wads) != 0)
		return kf_nomem(err, "planning %u volumes: the wads to index", n);
	int irc = p->incremental ? kp_index_build_wads(w, p->index_wads, &p->ix, err) : kp_index_build(w, &p->ix, err);
	if (irc != 0)
		return -1;
	for (uint32_t i = 0; i < n; i++) {
		uint32_t v = p->order[i];
		kp_plan_target *t = &p->t[v];
		if (!p->fresh[v])
			continue; /* the previous plan's key and dependencies */
		kp_volume_deps d;
		if (kp_volume_deps_compute(w, &p->ix, v, &d, err) != 0)
			return -1;
		free(t->deps);
		t->deps = d.volumes;
		t->dep_count = d.volume_count;
		d.volumes = NULL;
		d.volume_count = 0;
		kp_volume_deps_free(&d);
		kp_hash *dk = kf_mallocarray((size_t)t->dep_count + 1, sizeof *dk);
		if (!dk)
			return kf_nomem(err, "%s: %u dependency keys", t->id, t->dep_count);
		for (uint32_t k = 0; k < t->dep_count; k++)
			dk[k] = p->t[t->deps[k]].key; /* higher priority: planned already */
		kp_volume_key key;
		int krc = kp_volume_key_compute(w, &p->ix, v, p->backend, &t->bake, dk, t->dep_count, &key, err);
		free(dk);
		if (krc != 0)
			return -1;
		t->key = key.key;
		t->settings = kp_plan_volume_settings(p, v);
		kp_hash_hex(&t->key, t->key_hex);
	}
	return 0;
}

int kp_plan_make(const kp_world *w, const kp_plan_options *o, kp_plan *p, kf_error *err)
{
	if (kp_plan_begin(w, o, NULL, p, err) != 0)
		return -1;
	return kp_plan_end(p, err);
}

void kp_plan_free(kp_plan *p)
{
	if (p->t)
		for (uint32_t v = 0; v < p->count; v++) {
			free(p->t[v].id);
			free(p->t[v].deps);
		}
	free(p->t);
	free(p->order);
	free(p->fresh);
	free(p->need);
	free(p->index_wads);
	kp_plan_state_wads_free(p);
	if (p->w)
		kp_index_free(&p->ix);
	memset(p, 0, sizeof *p);
}

int64_t kp_plan_find(const kp_plan *p, const char *id)
{
	int64_t found = -1;
	for (uint32_t v = 0; v < p->count; v++)
		if (strcmp(p->t[v].id, id) == 0)
			return v;
	for (uint32_t v = 0; v < p->count; v++)
		if (strcmp(p->w->volumes[v].name, id) == 0) {
			if (found >= 0)
				return -2;
			found = v;
		}
	return found;
}

char *kp_plan_record(const kp_plan *p, uint32_t v)
{
	const kp_plan_target *t = &p->t[v];
	const char **dids = kf_mallocarray((size_t)t->dep_count + 1, sizeof *dids);
	kp_hash *dks = dids ? kf_mallocarray((size_t)t->dep_count + 1, sizeof *dks) : NULL;
	char *rec = NULL;
	if (dids && dks) {
		for (uint32_t k = 0; k < t->dep_count; k++) {
			dids[k] = p->t[t->deps[k]].id;
			dks[k] = p->t[t->deps[k]].key;
		}
		rec = kp_explain_record(p->w, &p->ix, v, p->backend, &t->bake, dids, dks, t->dep_count);
	}
	free(dids);
	free(dks);
	return rec;
}
