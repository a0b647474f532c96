/* bvh.c - binned-SAH BVH build and any-hit traversal (Moller-Trumbore triangles). */
#include "pipeline/bake/bvh.h"

#include "formats/alloc.h"
#include "pipeline/bake/surfel.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

enum { BINS = 16, LEAF_MAX = 4, STACK = 64 };

typedef struct box { float lo[3], hi[3]; } box;

static void box_empty(box *b)
{
	for (int i = 0; i < 3; i++) {
		b->lo[i] = FLT_MAX;
		b->hi[i] = -FLT_MAX;
	}
}
static void box_grow(box *b, const box *o)
{
	for (int i = 0; i < 3; i++) {
		b->lo[i] = fminf(b->lo[i], o->lo[i]);
		b->hi[i] = fmaxf(b->hi[i], o->hi[i]);
	}
}
static float box_area(const box *b)
{
	float d[3];
	for (int i = 0; i < 3; i++)
		d[i] = b->hi[i] > b->lo[i] ? b->hi[i] - b->lo[i] : 0;
	return d[0] * d[1] + d[1] * d[2] + d[2] * d[0];
}

void kp_bvh_free(kp_bvh *bvh)
{
	free(bvh->nodes);
	free(bvh->tri);
	free(bvh->order);
	free(bvh->cut);
	memset(bvh, 0, sizeof *bvh);
}

int kp_bvh_build(const kp_bake_tri *tris, uint32_t count, kp_bvh *out, kf_error *err)
{
	memset(out, 0, sizeof *out);
	size_t n = count ? count : 1;
	box *tb = kf_mallocarray(n, sizeof *tb);
	float *cen = kf_mallocarray(3 * n, sizeof *cen);
	uint32_t *idx = kf_mallocarray(n, sizeof *idx);
	out->nodes = kf_mallocarray(2 * n, sizeof *out->nodes);
	out->tri = kf_mallocarray(9 * n, sizeof *out->tri);
	if (!tb || !cen || !idx || !out->nodes || !out->tri) {
		free(tb); free(cen); free(idx);
		kp_bvh_free(out);
		return kf_nomem(err, "a BVH over %u triangles", count);
	}
	for (uint32_t t = 0; t < count; t++) {
		box_empty(&tb[t]);
		for (int v = 0; v < 3; v++)
			for (int c = 0; c < 3; c++) {
				tb[t].lo[c] = fminf(tb[t].lo[c], tris[t].p[v][c]);
				tb[t].hi[c] = fmaxf(tb[t].hi[c], tris[t].p[v][c]);
			}
		for (int c = 0; c < 3; c++)
			cen[t * 3 + c] = 0.5f * (tb[t].lo[c] + tb[t].hi[c]);
		idx[t] = t;
	}
	struct task { uint32_t node, begin, end; } stack[STACK * 2];
	int sp = 0;
	out->node_count = 1;
	stack[sp++] = (struct task){ 0, 0, count };
	while (sp > 0) {
		struct task tk = stack[--sp];
		kp_bvh_node *nd = &out->nodes[tk.node];
		box b, cb;
		box_empty(&b);
		box_empty(&cb);
		for (uint32_t i = tk.begin; i < tk.end; i++) {
			box_grow(&b, &tb[idx[i]]);
			box c1 = { { cen[idx[i] * 3], cen[idx[i] * 3 + 1], cen[idx[i] * 3 + 2] },
				{ cen[idx[i] * 3], cen[idx[i] * 3 + 1], cen[idx[i] * 3 + 2] } };
			box_grow(&cb, &c1);
		}
		memcpy(nd->lo, b.lo, sizeof b.lo);
		memcpy(nd->hi, b.hi, sizeof b.hi);
		uint32_t cnt = tk.end - tk.begin;
		if (cnt <= LEAF_MAX || sp >= STACK * 2 - 2) {
			nd->first = tk.begin;
			nd->count = cnt;
			continue;
		}
		int axis = 0;
		float ext[3];
		for (int c = 0; c < 3; c++)
			ext[c] = cb.hi[c] - cb.lo[c];
		if (ext[1] > ext[axis]) axis = 1;
		if (ext[2] > ext[axis]) axis = 2;
		uint32_t mid;
		if (!(ext[axis] > 0)) {
			mid = tk.begin + cnt / 2; /* all centroids coincide: split by order */
		} else {
			box bins[BINS];
			uint32_t bc[BINS] = { 0 };
			for (int i = 0; i < BINS; i++)
				box_empty(&bins[i]);
			float k = BINS / ext[axis];
			for (uint32_t i = tk.begin; i < tk.end; i++) {
				int bi = (int)((cen[idx[i] * 3 + axis] - cb.lo[axis]) * k);
				if (bi >= BINS) bi = BINS - 1;
				if (bi < 0) bi = 0;
				bc[bi]++;
				box_grow(&bins[bi], &tb[idx[i]]);
			}
			/* SAH: cost of a split after bin s = A(left) N(left) + A(right) N(right) */
			float right_area[BINS];
			uint32_t right_cnt[BINS];
			box acc;
			box_empty(&acc);
			uint32_t rc = 0;
			for (int i = BINS - 1; i > 0; i--) {
				box_grow(&acc, &bins[i]);
				rc += bc[i];
				right_area[i] = box_area(&acc);
				right_cnt[i] = rc;
			}
			box_empty(&acc);
			uint32_t lc = 0;
			float best = FLT_MAX;
			int best_s = 1;
			for (int s = 1; s < BINS; s++) {
				box_grow(&acc, &bins[s - 1]);
				lc += bc[s - 1];
				if (lc == 0 || right_cnt[s] == 0)
					continue;
				float cost = box_area(&acc) * lc + right_area[s] * right_cnt[s];
				if (cost < best) {
					best = cost;
					best_s = s;
				}
			}
			/* partition: bin < best_s to the left */
			uint32_t i = tk.begin, j = tk.end;
			while (i < j) {
				int bi = (int)((cen[idx[i] * 3 + axis] - cb.lo[axis]) * k);
				if (bi >= BINS) bi = BINS - 1;
				if (bi < best_s) {
					i++;
				} else {
					uint32_t tmp = idx[i];
					idx[i] = idx[--j];
					idx[j] = tmp;
				}
			}
			mid = i;
			if (mid == tk.begin || mid == tk.end)
				mid = tk.begin + cnt / 2;
		}
		uint32_t left = out->node_count;
		out->node_count += 2;
		nd->first = left;
		nd->count = 0;
		stack[sp++] = (struct task){ left + 1, mid, tk.end };
		stack[sp++] = (struct task){ left, tk.begin, mid };
	}
	for (uint32_t i = 0; i < count; i++) {
		const kp_bake_tri *t = &tris[idx[i]];
		for (int c = 0; c < 3; c++) {
			out->tri[i * 9 + c] = t->p[0][c];
			out->tri[i * 9 + 3 + c] = t->p[1][c] - t->p[0][c];
			out->tri[i * 9 + 6 + c] = t->p[2][c] - t->p[0][c];
		}
	}
	out->tri_count = count;
	if (count == 0)
		out->node_count = 0;
	free(tb);
	free(cen);
	out->order = idx; /* leaf order -> input index, for kp_bvh_closest */
	return 0;
}

static bool hit_box(const kp_bvh_node *n, const float o[3], const float inv[3], float tmax)
{
	float t0 = 0, t1 = tmax;
	for (int c = 0; c < 3; c++) {
		float a = (n->lo[c] - o[c]) * inv[c], b = (n->hi[c] - o[c]) * inv[c];
		if (a > b) { float t = a; a = b; b = t; }
		/* NaN from 0 * inf (origin on a slab with a parallel ray) leaves the bound alone */
		t0 = a > t0 ? a : t0;
		t1 = b < t1 ? b : t1;
		if (t0 > t1)
			return false;
	}
	return true;
}

/* Distance along d to triangle tr (either side), or -1 when the ray misses its plane's
 * triangle (Moller-Trumbore); *bu, *bv the hit's barycentric weights of v1 and v2. */
static float ray_tri_uv_eps(const float *tr, const float o[3], const float d[3], float *bu, float *bv,
	float eps);

static float ray_tri_uv(const float *tr, const float o[3], const float d[3], float *bu, float *bv)
{
	return ray_tri_uv_eps(tr, o, d, bu, bv, 0);
}

/* The ray-triangle test with the barycentric bounds widened by eps (0: exact): a ray through
 * the edge two triangles share then meets one of them for sure, where the exact test in float
 * can let it slip between */
static float ray_tri_uv_eps(const float *tr, const float o[3], const float d[3], float *bu, float *bv,
	float eps)
{
	const float *e1 = tr + 3, *e2 = tr + 6;
	float p[3] = { d[1] * e2[2] - d[2] * e2[1], d[2] * e2[0] - d[0] * e2[2], d[0] * e2[1] - d[1] * e2[0] };
	float det = e1[0] * p[0] + e1[1] * p[1] + e1[2] * p[2];
	if (fabsf(det) < 1e-20f)
		return -1;
	float inv = 1.0f / det;
	float s[3] = { o[0] - tr[0], o[1] - tr[1], o[2] - tr[2] };
	float u = (s[0] * p[0] + s[1] * p[1] + s[2] * p[2]) * inv;
	if (u < -eps || u > 1 + eps)
		return -1;
	float q[3] = { s[1] * e1[2] - s[2] * e1[1], s[2] * e1[0] - s[0] * e1[2], s[0] * e1[1] - s[1] * e1[0] };
	float v = (d[0] * q[0] + d[1] * q[1] + d[2] * q[2]) * inv;
	if (v < -eps || u + v > 1 + eps)
		return -1;
	*bu = u;
	*bv = v;
	return (e2[0] * q[0] + e2[1] * q[1] + e2[2] * q[2]) * inv;
}

/* The share of light leaf-order triangle li stops at the hit (u, v): 1 unless it cuts. */
static double hit_opacity(const kp_bvh *bvh, uint32_t li, float u, float v)
{
	if (!bvh->cut || !bvh->cut[li])
		return 1;
	double lam[3] = { 1.0 - (double)u - (double)v, u, v };
	lam[0] = lam[0] < 0 ? 0 : lam[0];
	return kp_tri_opacity(bvh->cut_scene, &bvh->cut_scene->tris[bvh->order[li]], lam);
}

int kp_bvh_set_cutouts(kp_bvh *bvh, const kp_bake_scene *scene, kf_error *err)
{
	bool any = false;
	for (uint32_t m = 0; m < scene->material_count && !any; m++)
		any = kp_material_cuts(&scene->materials[m]);
	if (!any || bvh->tri_count == 0)
		return 0;
	uint8_t *cut = kf_malloc(bvh->tri_count);
	if (!cut)
		return kf_nomem(err, "cut-out flags of %u triangles", bvh->tri_count);
	for (uint32_t li = 0; li < bvh->tri_count; li++)
		cut[li] = kp_material_cuts(&scene->materials[scene->tris[bvh->order[li]].material]);
	free(bvh->cut);
	bvh->cut = cut;
	bvh->cut_scene = scene;
	return 0;
}

float kp_bvh_nearest(const kp_bvh *bvh, const float o[3], const float d[3], float tmax)
{
	uint32_t tri;
	return kp_bvh_closest(bvh, o, d, tmax, &tri);
}

/* kp_bvh_closest, and with front (non-NULL) the culling of kp_bvh_closest_culled */
static float closest(const kp_bvh *bvh, const float o[3], const float d[3], float tmax,
	const int8_t *front, uint32_t *tri)
{
	*tri = UINT32_MAX;
	if (bvh->node_count == 0)
		return tmax;
	float inv[3] = {1.0f / d[0], 1.0f / d[1], 1.0f / d[2]};
	uint32_t stack[STACK * 2 + 4];
	int sp = 0;
	stack[sp++] = 0;
	float best = tmax;
	uint32_t best_i = UINT32_MAX;
	while (sp > 0) {
		const kp_bvh_node *n = &bvh->nodes[stack[--sp]];
		if (!hit_box(n, o, inv, best))
			continue;
		if (n->count) {
			for (uint32_t i = 0; i < n->count; i++) {
				uint32_t li = n->first + i;
				const float *tr = bvh->tri + (size_t)li * 9;
				if (front && front[bvh->order[li]]) {
					/* e1 x e2 . d: positive when the ray leaves through that side */
					float gx = tr[4] * tr[8] - tr[5] * tr[7], gy = tr[5] * tr[6] - tr[3] * tr[8],
						gz = tr[3] * tr[7] - tr[4] * tr[6];
					float f = (gx * d[0] + gy * d[1] + gz * d[2]) * front[bvh->order[li]];
					if (f > 0)
						continue;
				}
				float u = 0, v = 0;
				float t = ray_tri_uv_eps(tr, o, d, &u, &v, front ? 1e-5f : 0);
				/* equal distances (a ray through a shared edge): the lower input index, so
				 * the answer does not depend on the traversal order */
				if (t > 0 && (t < best || (t == best && best_i != UINT32_MAX &&
						bvh->order[li] < bvh->order[best_i])) && hit_opacity(bvh, li, u, v) >= 0.5) {
					best = t;
					best_i = li;
				}
			}
		} else {
			stack[sp++] = n->first;
			stack[sp++] = n->first + 1;
		}
	}
	if (best_i != UINT32_MAX)
		*tri = bvh->order[best_i];
	return best;
}

float kp_bvh_closest(const kp_bvh *bvh, const float o[3], const float d[3], float tmax,
	uint32_t *tri)
{
	return closest(bvh, o, d, tmax, NULL, tri);
}

float kp_bvh_closest_culled(const kp_bvh *bvh, const float o[3], const float d[3], float tmax,
	const int8_t *front, uint32_t *tri)
{
	return closest(bvh, o, d, tmax, front, tri);
}

double kp_bvh_transmittance(const kp_bvh *bvh, const double org[3], const double dir[3],
	double tmax)
{
	if (bvh->node_count == 0)
		return 1;
	float o[3], d[3], inv[3];
	for (int c = 0; c < 3; c++) {
		o[c] = (float)org[c];
		d[c] = (float)dir[c];
		inv[c] = 1.0f / d[c];
	}
	float tm = tmax < FLT_MAX ? (float)tmax : FLT_MAX;
	/* the build caps the depth at about 2 * STACK levels (then makes a leaf), and a depth-first
	 * walk holds at most one pending sibling per level */
	uint32_t stack[STACK * 2 + 4];
	int sp = 0;
	stack[sp++] = 0;
	double T = 1;
	while (sp > 0) {
		const kp_bvh_node *n = &bvh->nodes[stack[--sp]];
		if (!hit_box(n, o, inv, tm))
			continue;
		if (n->count) {
			for (uint32_t i = 0; i < n->count; i++) {
				uint32_t li = n->first + i;
				float u = 0, v = 0, t = ray_tri_uv(bvh->tri + (size_t)li * 9, o, d, &u, &v);
				if (!(t > 0 && t < tm))
					continue;
				T *= 1 - hit_opacity(bvh, li, u, v);
				if (T <= 0)
					return 0;
			}
		} else {
			stack[sp++] = n->first;
			stack[sp++] = n->first + 1;
		}
	}
	return T;
}
