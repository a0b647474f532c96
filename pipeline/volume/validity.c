/* validity.c - back-face detection of samples inside geometry and the dilation fill. */
#include "pipeline/volume/validity.h"

#include <math.h>
#include <stdbool.h>
#include <stdlib.h>
#include <string.h>

#include "formats/alloc.h"
#include "pipeline/bake/bake_threads.h"
#include "pipeline/bake/bvh.h"

void kp_validity_directions(uint32_t rays, float *dirs)
{
	/* a Fibonacci sphere: even coverage for any count, nothing to seed */
	const double golden = M_PI * (3.0 - sqrt(5.0));
	for (uint32_t r = 0; r < rays; r++) {
		double z = 1.0 - (2.0 * r + 1.0) / rays, s = sqrt(fmax(0.0, 1.0 - z * z));
		dirs[r * 3] = (float)(s * cos(golden * r));
		dirs[r * 3 + 1] = (float)(s * sin(golden * r));
		dirs[r * 3 + 2] = (float)z;
	}
}

typedef struct mark_ctx {
	const kp_bake_scene *scene;
	const kp_bvh *bvh;
	const double *points;
	const float *dirs;
	uint32_t rays;
	uint32_t limit;  /* invalid when more back-face hits than this */
	float tmax;
	uint8_t *invalid;
	uint8_t *enclosed; /* may be NULL */
	double *moved;     /* relocation (kp_validity_options), or NULL */
	const double *spacing;
	double min_push;
	bool has_box;      /* moved samples stay in the box: inv_box maps it onto [-1,1]^3 */
	kf_mat4 inv_box;
} mark_ctx;

/* Whether a ray along d that reaches triangle t arrives at its back: t is one-sided and d
 * runs along its front normal (+Ng or -Ng, the side the vertex normals point to). */
static bool hits_back(const kp_bake_scene *s, const kp_bake_tri *t, const float d[3])
{
	if ((t->flags & KP_TRI_TWO_SIDED) ||
		(t->material < s->material_count && s->materials[t->material].double_sided))
		return false;
	double e1[3], e2[3], ng[3], ns = 0, dn = 0;
	for (int c = 0; c < 3; c++) {
		e1[c] = (double)t->p[1][c] - t->p[0][c];
		e2[c] = (double)t->p[2][c] - t->p[0][c];
	}
	ng[0] = e1[1] * e2[2] - e1[2] * e2[1];
	ng[1] = e1[2] * e2[0] - e1[0] * e2[2];
	ng[2] = e1[0] * e2[1] - e1[1] * e2[0];
	for (int c = 0; c < 3; c++) {
		ns += ng[c] * ((double)t->n[0][c] + t->n[1][c] + t->n[2][c]);
		dn += ng[c] * d[c];
	}
	return ns < 0 ? dn < 0 : dn > 0;
}

/* Relocation candidates: the nearest back-face hits whose exits qualify, nearest first. */
enum { CANDIDATES = KP_RELOCATE_TRIES };
typedef struct cands { uint32_t n; uint32_t r[CANDIDATES]; double step[CANDIDATES]; } cands;

/* Whether o + d step is a place the sample may move to: within reach and, with a box, inside
 * the volume's box (a sample stands for the light of its volume: one that left the box
 * through a wall would bring in the light on the wall's other side). */
static bool exit_ok(const mark_ctx *m, const double o[3], const float d[3], double step, double reach)
{
	if (!(step <= reach))
		return false;
	if (!m->has_box)
		return true;
	kf_vec3 u = kf_mat4_point(&m->inv_box, kf_v3(o[0] + d[0] * step, o[1] + d[1] * step, o[2] + d[2] * step));
	return fabs(u.x) <= 1 + 1e-9 && fabs(u.y) <= 1 + 1e-9 && fabs(u.z) <= 1 + 1e-9;
}

/* The test at o: back-face hits over the rays (all of them when c is wanted, else until
 * the limit is passed) and how many rays escaped; c (may be NULL) gets the nearest back-face
 * hits whose exit (push past the face) exit_ok allows. */
static uint32_t probe(const mark_ctx *m, const double od[3], double push, double reach, uint32_t *open_out,
	cands *c)
{
	float o[3] = {(float)od[0], (float)od[1], (float)od[2]};
	uint32_t back = 0, open = 0;
	if (c)
		c->n = 0;
	for (uint32_t r = 0; r < m->rays && (c || back <= m->limit); r++) {
		const float *d = m->dirs + (size_t)r * 3;
		uint32_t ti;
		float t = kp_bvh_closest(m->bvh, o, d, m->tmax, &ti);
		if (ti == UINT32_MAX) {
			open++;
			continue;
		}
		if (!hits_back(m->scene, &m->scene->tris[ti], d))
			continue;
		back++;
		double step = (double)t + push;
		if (!c || !exit_ok(m, od, d, step, reach))
			continue;
		/* kept sorted by step, ties by ray: the same for any thread */
		uint32_t k = c->n < CANDIDATES ? c->n++ : CANDIDATES;
		if (k == CANDIDATES) {
			if (!(step < c->step[CANDIDATES - 1]))
				continue;
			k = CANDIDATES - 1;
		}
		while (k > 0 && c->step[k - 1] > step) {
			c->step[k] = c->step[k - 1];
			c->r[k] = c->r[k - 1];
			k--;
		}
		c->step[k] = step;
		c->r[k] = r;
	}
	*open_out = open;
	return back;
}

static void mark_range(void *ctx, uint32_t worker, uint64_t begin, uint64_t end)
{
	(void)worker;
	const mark_ctx *m = ctx;
	for (uint64_t p = begin; p < end; p++) {
		const double *pp = m->points + p * 3;
		uint32_t open;
		cands c;
		double push = m->moved ? fmax(KP_RELOCATE_PUSH * m->spacing[p], m->min_push) : 0;
		double reach = m->moved ? KP_RELOCATE_MAX * m->spacing[p] : 0;
		uint32_t back = probe(m, pp, push, reach, &open, m->moved ? &c : NULL);
		bool inv = back > m->limit;
		if (m->moved) {
			double *q = m->moved + p * 3;
			memcpy(q, pp, 3 * sizeof *q);
			/* along the ray to a near back face, push past it (DDGI's relocation): the
			 * nearest exit that stays in the box and is outside the geometry by the same test */
			for (uint32_t k = 0; inv && k < c.n; k++) {
				const float *d = m->dirs + (size_t)c.r[k] * 3;
				double x[3] = {pp[0] + d[0] * c.step[k], pp[1] + d[1] * c.step[k], pp[2] + d[2] * c.step[k]};
				uint32_t open2;
				if (probe(m, x, 0, 0, &open2, NULL) <= m->limit) {
					memcpy(q, x, sizeof x);
					inv = false;
					open = open2;
				}
			}
		}
		m->invalid[p] = inv;
		if (m->enclosed)
			m->enclosed[p] = !inv && open == 0;
	}
}

int kp_validity_mark(const kp_bake_scene *scene, const double *points, uint64_t count,
	const kp_validity_options *opt, uint8_t *invalid, uint64_t *invalid_count, kf_error *err)
{
	kp_validity_options o = opt ? *opt : (kp_validity_options){0};
	uint32_t rays = o.rays ? o.rays : KP_VALIDITY_RAYS;
	double frac = o.backface > 0 ? o.backface : KP_VALIDITY_BACKFACE;
	memset(invalid, 0, count);
	if (o.enclosed)
		memset(o.enclosed, 0, count);
	if (invalid_count)
		*invalid_count = 0;
	if (o.moved_count)
		*o.moved_count = 0;
	if (o.moved && o.spacing && count)
		memcpy(o.moved, points, count * 3 * sizeof *points);
	if (count == 0 || scene->tri_count == 0)
		return 0;
	float *dirs = kf_mallocarray((size_t)rays * 3, sizeof *dirs);
	if (!dirs)
		return kf_nomem(err, "sample validity: %u ray directions", rays);
	kp_validity_directions(rays, dirs);
	kp_bvh bvh;
	if (kp_bvh_build(scene->tris, scene->tri_count, &bvh, err) != 0 ||
		kp_bvh_set_cutouts(&bvh, scene, err) != 0) { /* rays pass a leaf's holes */
		kp_bvh_free(&bvh);
		free(dirs);
		return -1;
	}
	mark_ctx m = {scene, &bvh, points, dirs, rays, (uint32_t)floor(frac * rays),
		o.max_distance > 0 ? (float)o.max_distance : INFINITY, invalid, o.enclosed,
		o.moved && o.spacing ? o.moved : NULL, o.spacing, o.min_push, false, kf_mat4_identity()};
	if (o.box)
		m.has_box = kf_mat4_inverse_affine(o.box, &m.inv_box);
	int cancelled = kp_parallel_for(kp_threads_resolve(o.threads), count, 64, mark_range, &m,
		o.cancel);
	kp_bvh_free(&bvh);
	free(dirs);
	if (cancelled)
		return kf_fail(err, KF_ERR_CANCELLED, "bake cancelled");
	if (invalid_count) {
		uint64_t n = 0;
		for (uint64_t p = 0; p < count; p++)
			n += invalid[p];
		*invalid_count = n;
	}
	if (m.moved && o.moved_count) {
		uint64_t n = 0;
		for (uint64_t p = 0; p < count; p++)
			n += memcmp(m.moved + p * 3, points + p * 3, 3 * sizeof *points) != 0;
		*o.moved_count = n;
	}
	return 0;
}

/* ---- the dilation ---- */

/* Neighbours of node u into out (at most max), returning how many. */
typedef uint32_t (*nbr_fn)(const void *ctx, uint64_t u, uint64_t *out);

/* The fill over n nodes of 16 floats each: rounds of "every invalid node with a valid
 * neighbour takes their average", the round's results applied together. */
static int dilate(uint64_t n, float *val, uint8_t *inv, nbr_fn nbr, const void *ctx,
	uint32_t max_nbr, uint64_t *filled, kf_error *err)
{
	uint64_t left = 0;
	for (uint64_t u = 0; u < n; u++)
		left += inv[u] != 0;
	*filled = 0;
	if (left == 0 || left == n)
		return 0; /* nothing to fill, or nothing to fill from */
	uint64_t *todo = kf_mallocarray(left, sizeof *todo);
	uint64_t *front = todo ? kf_mallocarray(left, sizeof *front) : NULL;
	uint64_t *nb = front ? kf_mallocarray(max_nbr, sizeof *nb) : NULL;
	float *tmp = nb ? kf_mallocarray(left, 16 * sizeof *tmp) : NULL;
	if (!todo || !front || !nb || !tmp) {
		free(todo); free(front); free(nb); free(tmp);
		return kf_nomem(err, "sample fill: %llu samples", (unsigned long long)left);
	}
	uint64_t t = 0;
	for (uint64_t u = 0; u < n; u++)
		if (inv[u])
			todo[t++] = u;
	for (;;) {
		uint64_t nf = 0, keep = 0;
		for (uint64_t i = 0; i < left; i++) {
			uint64_t u = todo[i];
			uint32_t m = nbr(ctx, u, nb), cnt = 0;
			double sum[16] = {0};
			for (uint32_t j = 0; j < m; j++) {
				if (inv[nb[j]])
					continue;
				const float *v = val + nb[j] * 16;
				for (int c = 0; c < 16; c++)
					sum[c] += v[c];
				cnt++;
			}
			if (cnt == 0) {
				todo[keep++] = u;
				continue;
			}
			for (int c = 0; c < 16; c++)
				tmp[nf * 16 + c] = (float)(sum[c] / cnt);
			front[nf++] = u;
		}
		if (nf == 0)
			break;
		for (uint64_t i = 0; i < nf; i++) {
			memcpy(val + front[i] * 16, tmp + i * 16, 16 * sizeof *tmp);
			inv[front[i]] = 0;
		}
		*filled += nf;
		left = keep;
	}
	free(todo); free(front); free(nb); free(tmp);
	return 0;
}

typedef struct grid_ctx { uint32_t d[3]; } grid_ctx;

static uint32_t grid_nbr(const void *ctx, uint64_t u, uint64_t *out)
{
	const uint32_t *d = ((const grid_ctx *)ctx)->d;
	uint64_t i = u % d[0], j = u / d[0] % d[1], l = u / d[0] / d[1], sy = d[0],
		sz = (uint64_t)d[0] * d[1];
	uint32_t m = 0;
	if (i > 0) out[m++] = u - 1;
	if (i + 1 < d[0]) out[m++] = u + 1;
	if (j > 0) out[m++] = u - sy;
	if (j + 1 < d[1]) out[m++] = u + sy;
	if (l > 0) out[m++] = u - sz;
	if (l + 1 < d[2]) out[m++] = u + sz;
	return m;
}

int kp_fill_grid(const uint32_t dims[3], float *sh, uint8_t *invalid, uint64_t *filled,
	kf_error *err)
{
	grid_ctx g = {{dims[0], dims[1], dims[2]}};
	uint64_t f = 0;
	int rc = dilate((uint64_t)dims[0] * dims[1] * dims[2], sh, invalid, grid_nbr, &g, 6, &f, err);
	if (filled)
		*filled = f;
	return rc;
}

/* Variable resolution: nodes are the distinct sample positions on the lattice of 8
 * intervals per cell (every block edge of 1, 2, 4 or 8 intervals lands on it), edges the
 * in-block face neighbours of every copy, in CSR form. */
typedef struct csr_ctx { const uint64_t *start; const uint32_t *adj; } csr_ctx;

static uint32_t csr_nbr(const void *ctx, uint64_t u, uint64_t *out)
{
	const csr_ctx *c = ctx;
	uint32_t m = 0;
	for (uint64_t e = c->start[u]; e < c->start[u + 1]; e++)
		out[m++] = c->adj[e];
	return m;
}

static int u64_cmp(const void *a, const void *b)
{
	uint64_t x = *(const uint64_t *)a, y = *(const uint64_t *)b;
	return x < y ? -1 : x > y;
}

int kp_fill_varres_nodes(const kp_varres *vr, const uint32_t *node_of, uint64_t nodes,
	float *val, uint8_t *inv, uint64_t *filled, kf_error *err)
{
	uint64_t total = 0;
	for (uint32_t c = 0; c < vr->cell_count; c++)
		total += (uint64_t)vr->k[c] * vr->k[c] * vr->k[c];
	if (filled)
		*filled = 0;
	uint64_t any = 0;
	for (uint64_t u = 0; u < nodes; u++)
		any += inv[u] != 0;
	if (any == 0)
		return 0;
	if (total >= UINT32_MAX / 8)
		return kf_fail(err, KF_ERR_LIMIT, "sample fill: %llu samples", (unsigned long long)total);
	uint64_t *pairs = kf_mallocarray(total, 6 * sizeof *pairs);
	uint64_t *start = pairs ? kf_calloc(nodes + 1, sizeof *start) : NULL;
	uint32_t *adj = NULL;
	int rc = -1;
	if (!pairs || !start)
		goto oom;
	/* edges: each copy's in-block face neighbours, deduplicated */
	uint64_t np = 0, s = 0;
	for (uint32_t c = 0; c < vr->cell_count; c++) {
		uint64_t k = vr->k[c];
		for (uint64_t l = 0; l < k; l++)
			for (uint64_t j = 0; j < k; j++)
				for (uint64_t i = 0; i < k; i++, s++) {
					uint64_t u = node_of[s];
					if (i > 0) pairs[np++] = u << 32 | node_of[s - 1];
					if (i + 1 < k) pairs[np++] = u << 32 | node_of[s + 1];
					if (j > 0) pairs[np++] = u << 32 | node_of[s - k];
					if (j + 1 < k) pairs[np++] = u << 32 | node_of[s + k];
					if (l > 0) pairs[np++] = u << 32 | node_of[s - k * k];
					if (l + 1 < k) pairs[np++] = u << 32 | node_of[s + k * k];
				}
	}
	qsort(pairs, np, sizeof *pairs, u64_cmp);
	adj = kf_mallocarray(np + 1, sizeof *adj);
	if (!adj)
		goto oom;
	uint64_t na = 0;
	uint32_t max_deg = 0;
	for (uint64_t i = 0; i < np; i++) {
		if (i > 0 && pairs[i] == pairs[i - 1])
			continue;
		start[(pairs[i] >> 32) + 1]++;
		adj[na++] = (uint32_t)pairs[i];
	}
	for (uint64_t u = 0; u < nodes; u++) {
		max_deg = start[u + 1] > max_deg ? (uint32_t)start[u + 1] : max_deg;
		start[u + 1] += start[u];
	}
	csr_ctx cc = {start, adj};
	uint64_t f = 0;
	if (dilate(nodes, val, inv, csr_nbr, &cc, max_deg + 1, &f, err) == 0) {
		rc = 0;
		if (filled)
			*filled = f;
	}
	goto done;
oom:
	kf_nomem(err, "sample fill: %llu samples", (unsigned long long)total);
done:
	free(pairs); free(start); free(adj);
	return rc;
}

int kp_fill_varres(const kp_varres *vr, float *sh, uint8_t *invalid, uint64_t *filled,
	kf_error *err)
{
	if (filled)
		*filled = 0;
	/* copies of one position are one node (kp_varres_sample_nodes): the lowest-index copy's
	 * value, invalid when any copy is */
	uint64_t nodes = 0, total;
	uint32_t *node_of = kp_varres_sample_nodes(vr, &total, &nodes);
	if (!node_of && total >= UINT32_MAX)
		return kf_fail(err, KF_ERR_LIMIT, "sample fill: %llu samples", (unsigned long long)total);
	float *val = node_of ? kf_malloc(sizeof *val * 16 * nodes + 1) : NULL;
	uint8_t *inv = val ? kf_calloc(nodes + 1, 1) : NULL, *set = inv ? kf_calloc(nodes + 1, 1) : NULL;
	if (!set) {
		free(node_of); free(val); free(inv);
		return kf_nomem(err, "sample fill: %llu samples", (unsigned long long)total);
	}
	for (uint64_t q = 0; q < total; q++) {
		uint32_t u = node_of[q];
		if (!set[u]) {
			set[u] = 1;
			memcpy(val + (size_t)u * 16, sh + q * 16, 16 * sizeof *val);
		}
		inv[u] |= invalid[q] != 0;
	}
	int rc = kp_fill_varres_nodes(vr, node_of, nodes, val, inv, NULL, err);
	/* every copy of a filled node: its value, valid now */
	for (uint64_t q = 0; rc == 0 && q < total; q++)
		if (invalid[q] && !inv[node_of[q]]) {
			memcpy(sh + q * 16, val + (size_t)node_of[q] * 16, 16 * sizeof *val);
			invalid[q] = 0;
			if (filled)
				(*filled)++;
		}
	free(node_of); free(val); free(inv); free(set);
	return rc;
}
