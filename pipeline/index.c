/* index.c - a median-split BVH over instance bounds (build O(n log n), query output-sensitive). */
#include "index.h"

#include <stdlib.h>
#include <string.h>

enum { LEAF_SIZE = 8 };

static double centre(const kf_aabb *b, int axis)
{
	return 0.5 * (kf_v3_get(b->lo, axis) + kf_v3_get(b->hi, axis));
}

typedef struct build_ctx {
	kp_index *ix;
	uint32_t cap;
} build_ctx;

static const kf_aabb *g_bounds; /* qsort has no context argument; build is single-threaded */
static int g_axis;
static int cmp_centre(const void *a, const void *b)
{
	double ca = centre(&g_bounds[*(const uint64_t *)a], g_axis);
	double cb = centre(&g_bounds[*(const uint64_t *)b], g_axis);
	if (ca != cb)
		return ca < cb ? -1 : 1;
	uint64_t x = *(const uint64_t *)a, y = *(const uint64_t *)b;
	return x < y ? -1 : x > y;
}

static uint32_t new_node(build_ctx *c)
{
	kp_index *ix = c->ix;
	if (ix->node_count == c->cap) {
		c->cap = c->cap ? c->cap * 2 : 256;
		ix->nodes = realloc(ix->nodes, c->cap * sizeof *ix->nodes);
	}
	return ix->node_count++;
}

static uint32_t build(build_ctx *c, uint64_t first, uint64_t count)
{
	kp_index *ix = c->ix;
	uint32_t ni = new_node(c);
	kf_aabb box = kf_aabb_empty(), cbox = kf_aabb_empty();
	for (uint64_t i = first; i < first + count; i++) {
		const kf_aabb *b = &ix->bounds[ix->order[i]];
		kf_aabb_add(&box, b->lo);
		kf_aabb_add(&box, b->hi);
		kf_aabb_add(&cbox, kf_v3_scale(kf_v3_add(b->lo, b->hi), 0.5));
	}
	ix->nodes[ni].box = box;
	if (count <= LEAF_SIZE) {
		ix->nodes[ni].first = (uint32_t)first;
		ix->nodes[ni].count = (uint32_t)count;
		return ni;
	}
	kf_vec3 ext = kf_v3_sub(cbox.hi, cbox.lo);
	g_axis = ext.x >= ext.y && ext.x >= ext.z ? 0 : ext.y >= ext.z ? 1 : 2;
	g_bounds = ix->bounds;
	qsort(ix->order + first, count, sizeof *ix->order, cmp_centre);
	uint64_t half = count / 2;
	build(c, first, half);
	uint32_t right = build(c, first + half, count - half);
	ix->nodes[ni].first = right;
	ix->nodes[ni].count = 0;
	return ni;
}

void kp_index_build(const kp_world *w, kp_index *out)
{
	memset(out, 0, sizeof *out);
	out->count = w->instance_count;
	out->bounds = malloc((out->count + 1) * sizeof *out->bounds);
	out->order = malloc((out->count + 1) * sizeof *out->order);
	for (uint64_t i = 0; i < out->count; i++) {
		out->bounds[i] = kp_instance_bounds(w, &w->instances[i]);
		out->order[i] = i;
	}
	build_ctx c = {out, 0};
	if (out->count)
		build(&c, 0, out->count);
}

static int cmp_u64(const void *a, const void *b)
{
	uint64_t x = *(const uint64_t *)a, y = *(const uint64_t *)b;
	return x < y ? -1 : x > y;
}

uint64_t kp_index_query(const kp_index *ix, const kf_aabb *box, uint64_t **out)
{
	uint64_t n = 0, cap = 64;
	uint64_t *res = malloc(cap * sizeof *res);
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
						cap *= 2;
						res = realloc(res, cap * sizeof *res);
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
