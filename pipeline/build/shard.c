/* shard.c - the deterministic partition of a plan's volumes among machines (shard.h). */
#include "pipeline/build/shard.h"

#include <errno.h>
#include <stdlib.h>
#include <string.h>

#include "formats/alloc.h"
#include "pipeline/volume/estimate.h"

void kp_shard_plan_free(kp_shard_plan *sp)
{
	free(sp->jobs);
	free(sp->load);
	memset(sp, 0, sizeof *sp);
}

int kp_shard_parse(const char *s, uint32_t *index, uint32_t *count)
{
	char *end;
	errno = 0;
	if (!s || *s < '0' || *s > '9')
		return -1;
	unsigned long i = strtoul(s, &end, 10);
	if (errno || *end != '/' || end[1] < '0' || end[1] > '9')
		return -1;
	unsigned long n = strtoul(end + 1, &end, 10);
	if (errno || *end || n < 1 || n > 65536 || i >= n)
		return -1;
	*index = (uint32_t)i;
	*count = (uint32_t)n;
	return 0;
}

static uint32_t find(uint32_t *parent, uint32_t v)
{
	while (parent[v] != v) {
		parent[v] = parent[parent[v]];
		v = parent[v];
	}
	return v;
}

typedef struct unit { uint32_t root; double cost; const kp_hash *min_key; } unit;

static int key_cmp(const kp_hash *a, const kp_hash *b) { return memcmp(a->b, b->b, 32); }

static int cmp_unit(const void *a, const void *b)
{
	const unit *x = a, *y = b;
	if (x->cost != y->cost)
		return x->cost > y->cost ? -1 : 1;
	return key_cmp(x->min_key, y->min_key);
}

int kp_shard_plan_make(const kp_plan *p, uint32_t shards, kp_shard_plan *out, kf_error *err)
{
	memset(out, 0, sizeof *out);
	uint32_t n = p->count;
	if (shards < 1)
		return kf_fail(err, KF_ERR_INTERNAL, "shards: %u", shards);
	out->count = n;
	out->shards = shards;
	out->jobs = kf_calloc((size_t)n + 1, sizeof *out->jobs);
	out->load = kf_calloc(shards, sizeof *out->load);
	uint32_t *parent = kf_mallocarray((size_t)n + 1, sizeof *parent);
	unit *units = kf_calloc((size_t)n + 1, sizeof *units);
	int32_t *unit_of_root = kf_mallocarray((size_t)n + 1, sizeof *unit_of_root);
	if (!out->jobs || !out->load || !parent || !units || !unit_of_root) {
		free(parent);
		free(units);
		free(unit_of_root);
		return kf_nomem(err, "the shards of %u volumes", n);
	}
	int rc = 0;
	for (uint32_t v = 0; v < n && rc == 0; v++) {
		kp_volume_estimate e;
		rc = kp_volume_estimate_of(p->w, &p->ix, v, &e, err);
		if (rc != 0)
			break;
		kp_shard_job *j = &out->jobs[v];
		j->vol = v;
		j->samples = e.samples;
		j->surfels = e.surfels > 0 ? (uint64_t)(e.surfels + 0.5) : 0;
		j->cost = (double)(e.samples ? e.samples : 1) * (e.surfels > 1 ? e.surfels : 1);
		parent[v] = v;
	}
	if (rc == 0) {
		/* units: a volume joined with every volume it blends with */
		for (uint32_t v = 0; v < n; v++)
			for (uint32_t k = 0; k < p->t[v].dep_count; k++) {
				uint32_t a = find(parent, v), b = find(parent, p->t[v].deps[k]);
				if (a != b)
					parent[a > b ? a : b] = a < b ? a : b;
			}
		uint32_t nu = 0;
		for (uint32_t v = 0; v < n; v++)
			unit_of_root[v] = -1;
		/* in priority order, so a unit is named by its first volume in that order */
		for (uint32_t i = 0; i < n; i++) {
			uint32_t v = p->order[i], r = find(parent, v);
			if (unit_of_root[r] < 0) {
				unit_of_root[r] = (int32_t)nu;
				units[nu++] = (unit){.root = v, .cost = 0, .min_key = &p->t[v].key};
			}
			unit *u = &units[unit_of_root[r]];
			u->cost += out->jobs[v].cost;
			if (key_cmp(&p->t[v].key, u->min_key) < 0)
				u->min_key = &p->t[v].key;
			out->jobs[v].unit = u->root;
		}
		qsort(units, nu, sizeof *units, cmp_unit);
		/* largest first, each to the least loaded shard (ties: the lowest) */
		uint32_t *shard_of_root = (uint32_t *)unit_of_root; /* reused: by root volume */
		for (uint32_t k = 0; k < nu; k++) {
			uint32_t best = 0;
			for (uint32_t s = 1; s < shards; s++)
				if (out->load[s] < out->load[best])
					best = s;
			out->load[best] += units[k].cost;
			shard_of_root[units[k].root] = best;
		}
		for (uint32_t v = 0; v < n; v++)
			out->jobs[v].shard = shard_of_root[out->jobs[v].unit];
	}
	free(parent);
	free(units);
	free(unit_of_root);
	return rc;
}
