/* deps.c - volume dependency sets. */
#include "pipeline/world/deps.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "formats/alloc.h"

static int cmp_u32(const void *a, const void *b)
{
	uint32_t x = *(const uint32_t *)a, y = *(const uint32_t *)b;
	return x < y ? -1 : x > y;
}

/* Sorts and removes duplicates in place; returns the new count. */
static uint32_t uniq(uint32_t *v, uint32_t n)
{
	qsort(v, n, sizeof *v, cmp_u32);
	uint32_t o = 0;
	for (uint32_t i = 0; i < n; i++)
		if (o == 0 || v[o - 1] != v[i])
			v[o++] = v[i];
	return o;
}

/* failed: an append ran out of memory (later ones do nothing; v is still to be freed) */
typedef struct u32vec { uint32_t *v; uint32_t n, cap; bool failed; } u32vec;
static void push(u32vec *a, uint32_t x)
{
	if (a->failed)
		return;
	if (a->n == a->cap) {
		uint32_t cap = a->cap ? a->cap * 2 : 64;
		uint32_t *nv = kf_reallocarray(a->v, cap, sizeof *a->v);
		if (!nv) {
			a->failed = true;
			return;
		}
		a->v = nv;
		a->cap = cap;
	}
	a->v[a->n++] = x;
}

/* Whether volume b's world bounds meet box a (bounds a little grown: the exact test decides). */
static bool aabb_meet(const kf_aabb *a, const kp_volume *b)
{
	kf_aabb o = kp_volume_bounds(b);
	double s = 1e-9 * (1 + fabs(a->hi.x) + fabs(a->hi.y) + fabs(a->hi.z));
	return !(o.lo.x > a->hi.x + s || o.hi.x < a->lo.x - s || o.lo.y > a->hi.y + s ||
		o.hi.y < a->lo.y - s || o.lo.z > a->hi.z + s || o.hi.z < a->lo.z - s);
}

int kp_volume_deps_compute(const kp_world *w, const kp_index *ix, uint32_t vi, kp_volume_deps *out,
	kf_error *err)
{
	memset(out, 0, sizeof *out);
	const kp_volume *v = &w->volumes[vi];
	kf_aabb region = kp_volume_region(v);
	u32vec files = {0};
	/* chains are shared by many instances: mark each once */
	uint8_t *seen_chain = kf_calloc((size_t)w->chain_count + 1, 1);
	uint8_t *seen_mesh = kf_calloc((size_t)w->mesh_count + 1, 1);
	if (!seen_chain || !seen_mesh) {
		free(seen_chain);
		free(seen_mesh);
		return kf_nomem(err, "volume '%s/%s': dependencies", w->wads[v->wad].name, v->name);
	}
	const kp_chain *own = &w->chains[v->chain];
	for (uint32_t i = 0; i < own->file_count; i++)
		push(&files, own->files[i]);
	push(&files, v->file);
	push(&files, w->wads[v->wad].file);
	uint64_t *hits;
	uint64_t n = kp_index_query(ix, &region, &hits);
	if (n == UINT64_MAX) {
		free(seen_chain);
		free(seen_mesh);
		free(files.v);
		memset(out, 0, sizeof *out);
		return kf_nomem(err, "volume '%s/%s': dependencies", w->wads[v->wad].name, v->name);
	}
	for (uint64_t h = 0; h < n; h++) {
		const kp_instance *in = &w->instances[hits[h]];
		if (!(in->flags & KP_INST_EXCLUDED))
			out->instance_count++;
		if (!seen_chain[in->chain]) {
			seen_chain[in->chain] = 1;
			const kp_chain *c = &w->chains[in->chain];
			for (uint32_t i = 0; i < c->file_count; i++)
				push(&files, c->files[i]);
		}
		if (!seen_mesh[in->mesh]) {
			seen_mesh[in->mesh] = 1;
			push(&files, w->meshes[in->mesh].file);
		}
	}
	free(hits);
	for (uint32_t li = 0; li < w->light_count; li++) {
		const kp_light *l = &w->lights[li];
		if (!kp_light_reaches(w, l, v))
			continue;
		out->light_count++;
		push(&files, l->file);
		if (!seen_chain[l->chain]) {
			seen_chain[l->chain] = 1;
			const kp_chain *c = &w->chains[l->chain];
			for (uint32_t i = 0; i < c->file_count; i++)
				push(&files, c->files[i]);
		}
	}
	free(seen_chain);
	free(seen_mesh);
	if (files.failed) {
		free(files.v);
		memset(out, 0, sizeof *out);
		return kf_nomem(err, "volume '%s/%s': dependencies", w->wads[v->wad].name, v->name);
	}
	/* the manifests whose layers placed a scene: a layer's manifest is on the chain already
	 * (chains hold the manifests entered); the layer files are the scene files pushed above */
	out->file_count = uniq(files.v, files.n);
	out->files = files.v;
	u32vec vols = {0};
	kf_aabb vb = kp_volume_bounds(v);
	for (uint32_t o = 0; o < w->volume_count; o++) {
		if (o == vi)
			continue;
		const kp_volume *b = &w->volumes[o];
		/* equal priorities do not blend (neither replaces the other); boxes whose world
		 * bounds are apart cannot overlap (the cheap test first: ten thousand volumes) */
		if (b->def.priority > v->def.priority && aabb_meet(&vb, b) && kp_volumes_overlap(v, b))
			push(&vols, o);
	}
	out->volume_count = vols.n;
	out->volumes = vols.v;
	if (vols.failed) {
		kp_volume_deps_free(out);
		return kf_nomem(err, "volume '%s/%s': dependencies", w->wads[v->wad].name, v->name);
	}
	return 0;
}

void kp_volume_deps_free(kp_volume_deps *d)
{
	free(d->files);
	free(d->volumes);
	memset(d, 0, sizeof *d);
}

/* An oriented box from a volume: centre, three unit axes, half extents. */
typedef struct obb { kf_vec3 c, u[3]; double e[3]; } obb;

static obb obb_of(const kp_volume *v)
{
	obb o;
	const double *m = v->def.transform.m;
	o.c = kf_v3(m[12], m[13], m[14]);
	for (int a = 0; a < 3; a++) {
		kf_vec3 col = kf_v3(m[a * 4], m[a * 4 + 1], m[a * 4 + 2]);
		o.e[a] = kf_v3_len(col);
		o.u[a] = kf_v3_scale(col, 1.0 / o.e[a]);
	}
	return o;
}

static bool separated(const obb *a, const obb *b, kf_vec3 axis)
{
	double l = kf_v3_len(axis);
	if (l < 1e-12)
		return false;
	axis = kf_v3_scale(axis, 1.0 / l);
	double ra = 0, rb = 0;
	for (int i = 0; i < 3; i++) {
		ra += a->e[i] * fabs(kf_v3_dot(a->u[i], axis));
		rb += b->e[i] * fabs(kf_v3_dot(b->u[i], axis));
	}
	double d = fabs(kf_v3_dot(kf_v3_sub(b->c, a->c), axis));
	return d > ra + rb;
}

bool kp_volumes_overlap(const kp_volume *va, const kp_volume *vb)
{
	/* boxes from skewed transforms are treated as the oriented box of their axes' lengths */
	obb a = obb_of(va), b = obb_of(vb);
	for (int i = 0; i < 3; i++) {
		if (separated(&a, &b, a.u[i]) || separated(&a, &b, b.u[i]))
			return false;
		for (int j = 0; j < 3; j++)
			if (separated(&a, &b, kf_v3_cross(a.u[i], b.u[j])))
				return false;
	}
	return true;
}

uint32_t kp_files_reachable(const kp_world *w, uint32_t f, uint32_t **out)
{
	/* edges grouped by their source (counting sort), then a breadth-first walk: O(E + F) */
	uint32_t F = w->file_count;
	uint32_t *start = kf_calloc((size_t)F + 2, sizeof *start);
	uint32_t *adj = kf_mallocarray((size_t)w->edge_count + 1, sizeof *adj);
	uint32_t *fill = kf_mallocarray((size_t)F + 1, sizeof *fill);
	uint8_t *seen = kf_calloc((size_t)F + 1, 1);
	uint32_t *q = kf_mallocarray((size_t)F + 1, sizeof *q);
	if (!start || !adj || !fill || !seen || !q) {
		free(start);
		free(adj);
		free(fill);
		free(seen);
		free(q);
		*out = NULL;
		return UINT32_MAX;
	}
	for (uint32_t e = 0; e < w->edge_count; e++)
		start[w->edges[e].from + 1]++;
	for (uint32_t i = 0; i < F; i++)
		start[i + 1] += start[i];
	memcpy(fill, start, (size_t)F * sizeof *fill);
	for (uint32_t e = 0; e < w->edge_count; e++)
		adj[fill[w->edges[e].from]++] = w->edges[e].to;
	free(fill);
	uint32_t qn = 0, qi = 0;
	q[qn++] = f;
	seen[f] = 1;
	while (qi < qn) {
		uint32_t x = q[qi++];
		for (uint32_t k = start[x]; k < start[x + 1]; k++)
			if (!seen[adj[k]]) {
				seen[adj[k]] = 1;
				q[qn++] = adj[k];
			}
	}
	free(seen);
	free(start);
	free(adj);
	qn = uniq(q, qn);
	*out = q;
	return qn;
}
