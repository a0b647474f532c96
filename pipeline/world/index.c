/* index.c - a median-split BVH over instance bounds (build O(n log n), query output-sensitive). */
#include "pipeline/world/index.h"

#include <math.h>
#include <stdbool.h>
#include <stdlib.h>
#include <string.h>

#include "formats/alloc.h"

enum { LEAF_SIZE = 8 };

/* Build by median split: a quickselect on the longest axis of the centroids' bounds puts the
 * median at half and partitions around it, O(n) per level, so O(n log n) in all (a full sort per
 * level, as before, was O(n log^2 n) and dominated loading a million-instance world). Ties
 * break by instance index, so the tree is the same on every run. */
typedef struct build_ctx {
	kp_index *ix;
	uint32_t cap;
	float *cen;        /* 3 per instance: bounds centre */
	bool nomem;        /* a node could not be allocated: the tree is incomplete */
} build_ctx;

static inline bool less(const build_ctx *c, uint64_t a, uint64_t b, int axis)
{
	float x = c->cen[a * 3 + (uint64_t)axis], y = c->cen[b * 3 + (uint64_t)axis];
	return x < y || (x == y && a < b);
}

/* Rearranges v[0..n) so v[k] is the k-th smallest and everything before it is not larger. */
static void select_kth(const build_ctx *c, uint64_t *v, uint64_t n, uint64_t k, int axis)
{
	uint64_t lo = 0, hi = n - 1;
	while (lo < hi) {
		/* median of three as the pivot, moved to hi */
		uint64_t mid = lo + (hi - lo) / 2;
		if (less(c, v[mid], v[lo], axis)) { uint64_t t = v[mid]; v[mid] = v[lo]; v[lo] = t; }
		if (less(c, v[hi], v[lo], axis)) { uint64_t t = v[hi]; v[hi] = v[lo]; v[lo] = t; }
		if (less(c, v[mid], v[hi], axis)) { uint64_t t = v[mid]; v[mid] = v[hi]; v[hi] = t; }
		uint64_t pivot = v[hi], store = lo;
		for (uint64_t i = lo; i < hi; i++)
			if (less(c, v[i], pivot, axis)) {
				uint64_t t = v[i]; v[i] = v[store]; v[store] = t;
				store++;
			}
		v[hi] = v[store];
		v[store] = pivot;
		if (store == k)
			return;
		if (store < k)
			lo = store + 1;
		else
			hi = store - 1;
	}
}

/* A new node's index; on out of memory c->nomem is set and the index is not to be used. */
static uint32_t new_node(build_ctx *c)
{
	kp_index *ix = c->ix;
	if (ix->node_count == c->cap) {
		uint32_t cap = c->cap ? c->cap * 2 : 256;
		kp_index_node *nodes = kf_reallocarray(ix->nodes, cap, sizeof *ix->nodes);
		if (!nodes) {
			c->nomem = true;
			return 0;
		}
		ix->nodes = nodes;
		c->cap = cap;
	}
	return ix->node_count++;
}

static uint32_t build(build_ctx *c, uint64_t first, uint64_t count)
{
	kp_index *ix = c->ix;
	uint32_t ni = new_node(c);
	if (c->nomem)
		return 0;
	kf_aabb box = kf_aabb_empty();
	float clo[3] = {INFINITY, INFINITY, INFINITY}, chi[3] = {-INFINITY, -INFINITY, -INFINITY};
	for (uint64_t i = first; i < first + count; i++) {
		uint64_t inst = ix->order[i];
		const kf_aabb *b = &ix->bounds[inst];
		box.lo = kf_v3_min(box.lo, b->lo);
		box.hi = kf_v3_max(box.hi, b->hi);
		for (int a = 0; a < 3; a++) {
			float x = c->cen[inst * 3 + (uint64_t)a];
			clo[a] = x < clo[a] ? x : clo[a];
			chi[a] = x > chi[a] ? x : chi[a];
		}
	}
	ix->nodes[ni].box = box;
	if (count <= LEAF_SIZE) {
		ix->nodes[ni].first = (uint32_t)first;
		ix->nodes[ni].count = (uint32_t)count;
		return ni;
	}
	float ex = chi[0] - clo[0], ey = chi[1] - clo[1], ez = chi[2] - clo[2];
	int axis = ex >= ey && ex >= ez ? 0 : ey >= ez ? 1 : 2;
	uint64_t half = count / 2;
	select_kth(c, ix->order + first, count, half, axis);
	build(c, first, half);
	uint32_t right = c->nomem ? 0 : build(c, first + half, count - half);
	if (c->nomem)
		return 0;
	ix->nodes[ni].first = right;
	ix->nodes[ni].count = 0;
	return ni;
}

static int index_build(const kp_world *w, const uint8_t *wads, kp_index *out, kf_error *err)
{
	memset(out, 0, sizeof *out);
	uint64_t total = w->instance_count, n = total;
	if (wads) {
		n = 0;
		for (uint32_t wi = 0; wi < w->wad_count; wi++)
			if (wads[wi])
				n += w->wads[wi].instance_count;
	}
	out->count = n;
	/* bounds are by instance index (a query tests them): only those indexed are filled */
	out->bounds = kf_mallocarray(total + 1, sizeof *out->bounds);
	out->order = kf_mallocarray(n + 1, sizeof *out->order);
	build_ctx c = {out, 0, kf_mallocarray(total + 1, 3 * sizeof(float)), false};
	if (!out->bounds || !out->order || !c.cen) {
		free(c.cen);
		kp_index_free(out);
		return kf_nomem(err, "index of %llu instances", (unsigned long long)n);
	}
	uint64_t k = 0;
	for (uint32_t wi = 0; wi < (wads ? w->wad_count : 1); wi++) {
		uint64_t first = wads ? w->wads[wi].instance_first : 0;
		uint64_t count = wads ? (wads[wi] ? w->wads[wi].instance_count : 0) : total;
		for (uint64_t i = first; i < first + count; i++) {
			kf_aabb b = kp_instance_bounds(w, &w->instances[i]);
			out->bounds[i] = b;
			out->order[k++] = i;
			c.cen[i * 3] = (float)(0.5 * (b.lo.x + b.hi.x));
			c.cen[i * 3 + 1] = (float)(0.5 * (b.lo.y + b.hi.y));
			c.cen[i * 3 + 2] = (float)(0.5 * (b.lo.z + b.hi.z));
		}
	}
	if (out->count)
		build(&c, 0, out->count);
	free(c.cen);
	if (c.nomem) {
		kp_index_free(out);
		return kf_nomem(err, "index of %llu instances: tree nodes", (unsigned long long)n);
	}
	return 0;
}

int kp_index_build(const kp_world *w, kp_index *out, kf_error *err)
{
	return index_build(w, NULL, out, err);
}

int kp_index_build_wads(const kp_world *w, const uint8_t *wads, kp_index *out, kf_error *err)
{
	return index_build(w, wads, out, err);
}

static int cmp_u64(const void *a, const void *b)
{
	uint64_t x = *(const uint64_t *)a, y = *(const uint64_t *)b;
	return x < y ? -1 : x > y;
}

uint64_t kp_index_query(const kp_index *ix, const kf_aabb *box, uint64_t **out)
{
	uint64_t n = 0, cap = 64;
	uint64_t *res = kf_mallocarray(cap, sizeof *res);
	*out = NULL;
	if (!res)
		return UINT64_MAX;
	if (ix->node_count) {
		uint32_t stack[128];
		int sp = 0;
		stack[sp++] = 0;
		while (sp) {
			const kp_index_node *nd = &ix->nodes[stack[--sp]];
			if (!kf_aabb_overlap(&nd->box, box))
				continue;
			if (nd->count) {
				for (uint32_t i = nd->first; i < nd->first + nd->count; i++) {
					uint64_t inst = ix->order[i];
					if (!kf_aabb_overlap(&ix->bounds[inst], box))
						continue;
					if (n == cap) {
						uint64_t *r = kf_reallocarray(res, cap * 2, sizeof *res);
						if (!r) {
							free(res);
							return UINT64_MAX;
						}
						res = r;
						cap *= 2;
					}
					res[n++] = inst;
				}
			} else {
				uint32_t self = (uint32_t)(nd - ix->nodes);
				stack[sp++] = nd->first;  /* right */
				stack[sp++] = self + 1;   /* left child follows its parent */
			}
		}
	}
	qsort(res, n, sizeof *res, cmp_u64);
	*out = res;
	return n;
}

void kp_index_free(kp_index *ix)
{
	free(ix->nodes);
	free(ix->order);
	free(ix->bounds);
	memset(ix, 0, sizeof *ix);
}
