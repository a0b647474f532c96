/* varres.c - the nearest-distance pass, the greedy block-size allocation, sample positions
 * and the debug slice image of variable-resolution volumes. */
#include "pipeline/volume/varres.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "formats/alloc.h"
#include "formats/png.h"
#include "formats/volume.h"
#include "pipeline/bake/bvh.h"
#include "pipeline/volume/validity.h"

double kp_varres_error(double h, double d)
{
	/* a surface touching the centre (d = 0) is the worst case, a right angle */
	return d > 0 ? atan(h / d) : M_PI / 2;
}

uint32_t kp_varres_next_k(uint32_t k)
{
	return k >= KP_VARRES_MAX_K ? 0 : k < 2 ? 2 : 2 * k - 1; /* 2, 3, 5, 9: intervals double */
}

void kp_varres_grid(const kf_mat4 *transform, double cell_size, uint32_t cells[3],
	double cell_len[3])
{
	if (!(cell_size > 0))
		cell_size = KP_VARRES_CELL;
	for (int a = 0; a < 3; a++) {
		const double *c = &transform->m[a * 4];
		double len = 2.0 * sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
		double n = ceil(len / cell_size - 1e-9);
		cells[a] = n < 1 ? 1 : n > 1023 ? 1023 : (uint32_t)n; /* the lattice at k = 2: <= 1024 texels */
		cell_len[a] = len / cells[a];
	}
}

int kp_varres_distances(const kp_bvh *bvh, const kf_mat4 *transform, const uint32_t cells[3],
	uint32_t rays, double max_distance, float *distance, volatile sig_atomic_t *cancel,
	kf_error *err)
{
	if (rays == 0)
		rays = 256;
	/* a Fibonacci sphere: even coverage for any count, no randomness to seed (the validity
	 * pass's directions) */
	float (*dirs)[3] = kf_mallocarray(rays, sizeof *dirs);
	if (!dirs)
		return kf_nomem(err, "variable resolution: %u distance rays", rays);
	kp_validity_directions(rays, &dirs[0][0]);
	uint32_t c = 0;
	for (uint32_t l = 0; l < cells[2]; l++)
		for (uint32_t j = 0; j < cells[1]; j++) {
			if (cancel && *cancel) {
				free(dirs);
				return kf_fail(err, KF_ERR_CANCELLED, "bake cancelled");
			}
			for (uint32_t i = 0; i < cells[0]; i++, c++) {
				kf_vec3 w = kf_mat4_point(transform, kf_v3(-1 + (2.0 * i + 1) / cells[0],
					-1 + (2.0 * j + 1) / cells[1], -1 + (2.0 * l + 1) / cells[2]));
				float o[3] = {(float)w.x, (float)w.y, (float)w.z};
				/* the harmonic mean, 1 / mean(1 / t): parallax goes as 1 / t, and with the
				 * arithmetic mean the misses (and far hits) drown the near surfaces that make
				 * the error (a cell beside a cluster of boxes measured within 10% of one over
				 * open ground) */
				double sum = 0;
				for (uint32_t r = 0; r < rays; r++)
					sum += 1.0 / fmax(1e-3, kp_bvh_nearest(bvh, o, dirs[r], (float)max_distance));
				distance[c] = (float)(rays / sum);
			}
		}
	free(dirs);
	return 0;
}

/* ---- greedy allocation ---- */

typedef struct heap_item {
	double gain;   /* error cut per byte of the next promotion */
	uint32_t cell;
} heap_item;

static int heap_less(const heap_item *a, const heap_item *b)
{
	/* max-heap on gain; equal gains: lower cell first (deterministic) */
	return a->gain < b->gain || (a->gain == b->gain && a->cell > b->cell);
}

static void heap_push(heap_item *h, uint32_t *n, heap_item it)
{
	uint32_t i = (*n)++;
	h[i] = it;
	while (i > 0) {
		uint32_t p = (i - 1) / 2;
		if (!heap_less(&h[p], &h[i]))
			break;
		heap_item t = h[p]; h[p] = h[i]; h[i] = t;
		i = p;
	}
}

static heap_item heap_pop(heap_item *h, uint32_t *n)
{
	heap_item top = h[0];
	h[0] = h[--(*n)];
	uint32_t i = 0;
	for (;;) {
		uint32_t l = 2 * i + 1, r = l + 1, m = i;
		if (l < *n && heap_less(&h[m], &h[l]))
			m = l;
		if (r < *n && heap_less(&h[m], &h[r]))
			m = r;
		if (m == i)
			break;
		heap_item t = h[m]; h[m] = h[i]; h[i] = t;
		i = m;
	}
	return top;
}

static double spacing(const double cell_len[3], uint32_t k)
{
	double l = fmax(cell_len[0], fmax(cell_len[1], cell_len[2]));
	return l / (k - 1);
}

static uint64_t cube(uint64_t k) { return k * k * k; }

/* The section edge when not searched: the option (at least the largest block), else 32 as
 * in the seed. */
static uint32_t pick_section(const kp_varres_options *opt, uint32_t max_k)
{
	if (opt && opt->section)
		return opt->section < max_k ? max_k : opt->section > 32 ? 32 : opt->section;
	return 32;
}

/* The base lattice's texels per axis: nc (base_k - 1) + 1 (0 when over the atlas limit). */
static void lattice_dims(const uint32_t nc[3], uint32_t base_k, uint32_t L[3])
{
	static const uint32_t lim[3] = {KP_ATLAS_MAX_X, KP_ATLAS_MAX_Y, KP_ATLAS_MAX_Z};
	for (int a = 0; a < 3; a++) {
		uint64_t t = (uint64_t)nc[a] * (base_k - 1) + 1;
		L[a] = t > lim[a] ? 0 : (uint32_t)t;
	}
}

static uint64_t lattice_texels(const uint32_t nc[3], uint32_t base_k)
{
	uint32_t L[3];
	lattice_dims(nc, base_k, L);
	return L[0] && L[1] && L[2] ? (uint64_t)L[0] * L[1] * L[2] : UINT64_MAX;
}

/* Packs out->k (every cell at out->base_k or above) with section edge S: the base lattice as
 * the atlas's reserved region at the origin, one private k^3 block per promoted cell in the
 * sections beside it (pipeline/volume/atlas.h); out->offset (per cell) = its block's texel (0,0,0):
 * a base cell's is its corner in the lattice, shared with its neighbours. 0; 1 (err set)
 * when over the texture limits; -1 on error. */
static int pack_layout(kp_varres *out, uint32_t S, kf_error *err)
{
	const uint32_t *nc = out->cells;
	uint32_t bk = out->base_k, n = out->cell_count, L[3], items = 0;
	lattice_dims(nc, bk, L);
	if (!L[0] || !L[1] || !L[2]) {
		kf_fail(err, KF_ERR_LIMIT, "variable resolution: the base lattice exceeds the atlas");
		return 1;
	}
	for (uint32_t c = 0; c < n; c++)
		items += out->k[c] > bk;
	uint8_t *kp = kf_malloc((size_t)items + 1);
	uint32_t *off = kp ? kf_reallocarray(out->offset, 3 * ((size_t)n + 1), sizeof *off) : NULL;
	if (off)
		out->offset = off;
	kp_atlas_free(&out->atlas);
	if (!kp || !off) {
		free(kp);
		return kf_nomem(err, "variable resolution: %u cells", n);
	}
	uint32_t it = 0;
	for (uint32_t c = 0; c < n; c++)
		if (out->k[c] > bk)
			kp[it++] = out->k[c];
	int rc = kp_atlas_pack_region(L, kp, items, S, &out->atlas, err);
	free(kp);
	if (rc != 0)
		return rc; /* 1: over the texture limits, does not fit */
	it = 0;
	for (uint32_t c = 0; c < n; c++) {
		uint32_t ci[3] = {c % nc[0], c / nc[0] % nc[1], c / nc[0] / nc[1]};
		if (out->k[c] > bk) {
			memcpy(&off[c * 3], &out->atlas.offset[it * 3], 3 * sizeof *off);
			it++;
			continue;
		}
		for (int a = 0; a < 3; a++)
			off[c * 3 + a] = ci[a] * (bk - 1);
	}
	return 0;
}

/* out->atlas.used for the layout packed: of the lattice only the texels some base cell reads
 * (under a promoted cell whose neighbours are all promoted too, none does), so the waste
 * reported counts the rest. 0 or -1 (err). */
static int count_claimed(kp_varres *out, kf_error *err)
{
	uint32_t bk = out->base_k, L[3];
	lattice_dims(out->cells, bk, L);
	uint64_t lt = (uint64_t)L[0] * L[1] * L[2], read = 0;
	uint8_t *seen = kf_calloc(lt + 1, 1);
	if (!seen)
		return kf_nomem(err, "variable resolution: %u cells", out->cell_count);
	for (uint32_t c = 0; c < out->cell_count; c++) {
		if (out->k[c] > bk)
			continue;
		const uint32_t *o = &out->offset[c * 3];
		for (uint32_t l = 0; l < bk; l++)
			for (uint32_t j = 0; j < bk; j++)
				for (uint32_t i = 0; i < bk; i++) {
					size_t t = ((size_t)(o[2] + l) * L[1] + o[1] + j) * L[0] + o[0] + i;
					read += !seen[t];
					seen[t] = 1;
				}
	}
	free(seen);
	out->atlas.used -= lt - read;
	return 0;
}

/* Packs the layout of the first m promotions of seq (cells in greedy order, from every cell
 * at out->base_k); returns 1 when it fits vox_budget texels, 0 when not, -1 on error.
 * fixed_section (when it holds the largest block) packs at that section edge only instead
 * of searching the edges of a small budget. */
static int try_prefix(kp_varres *out, const uint32_t *seq, uint32_t m, const kp_varres_options *o,
	uint64_t vox_budget, uint32_t fixed_section, kf_error *err)
{
	uint32_t n = out->cell_count, kmax = out->base_k;
	for (uint32_t c = 0; c < n; c++)
		out->k[c] = (uint8_t)out->base_k;
	for (uint32_t i = 0; i < m; i++)
		out->k[seq[i]] = (uint8_t)kp_varres_next_k(out->k[seq[i]]);
	for (uint32_t c = 0; c < n; c++)
		kmax = out->k[c] > kmax ? out->k[c] : kmax;
	if ((o && o->section) || vox_budget >= 8 * cube(32) || (fixed_section >= kmax)) {
		int r = pack_layout(out, fixed_section >= kmax && !(o && o->section) ? fixed_section :
			pick_section(o, kmax), err);
		return r < 0 ? -1 : r == 0 && out->atlas.texels <= vox_budget;
	}
	/* a budget of fewer than 8 sections of 32^3: one partly filled 32^3 section would eat most
	 * of it, so smaller section edges (each holding the largest block) are tried and the
	 * smallest atlas kept */
	static const uint32_t edges[] = {2, 3, 4, 5, 6, 8, 9, 10, 12, 15, 16, 18, 20, 24, 25, 27, 30, 32};
	uint32_t best = 0;
	uint64_t best_texels = UINT64_MAX;
	for (size_t e = 0; e < sizeof edges / sizeof edges[0]; e++) {
		if (edges[e] < kmax)
			continue;
		int r = pack_layout(out, edges[e], err);
		if (r < 0)
			return -1;
		if (r == 0 && out->atlas.texels < best_texels) {
			best_texels = out->atlas.texels;
			best = edges[e];
		}
	}
	if (best == 0) /* over the texture limits at every section edge */
		return 0;
	if (pack_layout(out, best, err) != 0)
		return -1;
	return out->atlas.texels <= vox_budget;
}

/* Index of block edge k (2, 3, 5, 9) in kp_varres.cell_err. */
static uint32_t k_index(uint32_t k)
{
	return k <= 2 ? 0 : k <= 3 ? 1 : k <= 5 ? 2 : 3;
}

/* The greedy order from every cell at base_k (out->cells, cell_len, distance set): seq[] the
 * promoted cells in order, *ns their count, *fits the longest prefix whose blocks alone fit
 * vox_budget (the base lattice plus every promoted cell's private block) and
 * *err_fits the estimated error after it. Returns 0, or -1 when even the base lattice does
 * not fit. */
static int greedy_order(kp_varres *out, uint32_t base_k, const kp_varres_options *o,
	uint32_t max_k, uint64_t vox_budget, heap_item *heap, uint32_t *seq, uint32_t *ns_out,
	uint32_t *fits, double *err_fits)
{
	uint32_t n = out->cell_count;
	uint64_t total = lattice_texels(out->cells, base_k);
	if (total > vox_budget)
		return -1;
	double min_h = o->min_spacing > 0 ? o->min_spacing : 0;
	const double *cl = out->cell_len;
	/* a promotion is allowed within max_k while the block it replaces is still coarser than
	 * the authored spacing: so the finest level reaches at least the authored resolution (a
	 * 3.9 m cell at 0.5 m voxels gets 9^3 blocks, 0.49 m, not 5^3 at 0.98 m), never a level
	 * finer than needed for it */
#define ALLOWED(kk) ((kk) != 0 && (kk) <= max_k && spacing(cl, ((kk) - 1) / 2 + 1) > min_h * (1 + 1e-9))
#define ERR(c, kk) out->cell_err[(size_t)(c) * 4 + k_index(kk)]
	/* texels a step from k0 to k1 adds: the whole private block when leaving the lattice */
#define COST(k0, k1) ((k0) == base_k ? cube(k1) : cube(k1) - cube(k0))
	/* the seed's rule: the promotion that cuts the estimated error most; per byte as an
	 * option (it spreads the budget as cheap steps over every cell near any surface) */
#define GAIN(c, k0, k1) ((ERR(c, k0) - ERR(c, k1)) / (o->gain_per_byte ? (double)COST(k0, k1) : 1.0))
	uint32_t hn = 0, ns = 0;
	double e = 0;
	for (uint32_t c = 0; c < n; c++) {
		out->k[c] = (uint8_t)base_k;
		e += ERR(c, base_k);
		uint32_t nk = kp_varres_next_k(base_k);
		if (ALLOWED(nk))
			heap_push(heap, &hn, (heap_item){GAIN(c, base_k, nk), c});
	}
	*fits = 0;
	*err_fits = e;
	while (hn > 0) {
		heap_item it = heap_pop(heap, &hn);
		uint32_t c = it.cell, k = out->k[c], nk = kp_varres_next_k(k);
		total += COST(k, nk);
		e += ERR(c, nk) - ERR(c, k);
		out->k[c] = (uint8_t)nk;
		seq[ns++] = c;
		if (total <= vox_budget) {
			*fits = ns;
			*err_fits = e;
		}
		uint32_t nnk = kp_varres_next_k(nk);
		if (ALLOWED(nnk))
			heap_push(heap, &hn, (heap_item){GAIN(c, nk, nnk), c});
	}
	*ns_out = ns;
	return 0;
}

/* The longest prefix of seq[0 .. fits) whose packed atlas fits vox_budget (a binary search:
 * packing only grows with the prefix): 1 with *lo and out laid out at it, 0 when not even
 * the empty prefix (the lattice alone) fits, -1 on error. */
static int longest_packing(kp_varres *out, const uint32_t *seq, uint32_t fits,
	const kp_varres_options *o, uint64_t vox_budget, uint32_t *lo_out, kf_error *err)
{
	uint32_t lo = 0, hi = fits;
	int r = try_prefix(out, seq, hi, o, vox_budget, 0, err);
	if (r != 0) {
		*lo_out = hi;
		return r;
	}
	/* the search packs at the section edge chosen for the whole prefix (every shorter one's
	 * blocks fit it); the layout found is packed with the edges searched again */
	uint32_t S = out->atlas.section;
	r = try_prefix(out, seq, 0, o, vox_budget, S, err);
	if (r <= 0)
		r = try_prefix(out, seq, 0, o, vox_budget, 0, err);
	if (r <= 0)
		return r;
	while (hi - lo > 1) {
		uint32_t mid = lo + (hi - lo) / 2;
		r = try_prefix(out, seq, mid, o, vox_budget, S, err);
		if (r < 0)
			return -1;
		if (r)
			lo = mid;
		else
			hi = mid;
	}
	*lo_out = lo;
	return try_prefix(out, seq, lo, o, vox_budget, 0, err) == 1 ? 1 : -1;
}

/* After the longest prefix that packs (seq[0 .. *m)): the rest of the greedy order, each
 * step kept when the layout with it still packs within the budget, so that one block too
 * large for what is left (a 9^3 next to a small lattice) does not end the allocation. A
 * step of a cell whose earlier step was dropped is dropped too (one cell's steps go in
 * order). A step whose blocks alone (lattice plus private blocks) exceed the budget is
 * dropped without packing; at most 64 packings are tried, and the fill stops after 8 misses
 * in a row (the budget is then about spent). seq[0 .. *m) becomes the kept
 * sequence and out is laid out at it. Returns 0 or -1 (err). */
static int fill_rest(kp_varres *out, uint32_t *seq, uint32_t ns, uint32_t *m,
	const kp_varres_options *o, uint64_t vox_budget, kf_error *err)
{
	/* each step packed at the section edge of the layout it extends (searching the edges
	 * again, up to 18 packings a step, made planning a 13k-cell volume take 23 s); the
	 * final layout searches them once more */
	uint32_t n = out->cell_count, bk = out->base_k, kept = *m, tries = 0, misses = 0,
		S = out->atlas.section;
	uint8_t *kk = kf_malloc((size_t)n + 1), *dropped = kk ? kf_calloc((size_t)n + 1, 1) : NULL;
	if (!kk || !dropped) {
		free(kk);
		free(dropped);
		return kf_nomem(err, "variable resolution: %u cells", n);
	}
	uint64_t total = lattice_texels(out->cells, bk);
	for (uint32_t c = 0; c < n; c++)
		kk[c] = (uint8_t)bk;
	for (uint32_t i = 0; i < kept; i++) {
		uint32_t c = seq[i], k1 = kp_varres_next_k(kk[c]);
		total += kk[c] == bk ? cube(k1) : cube(k1) - cube(kk[c]);
		kk[c] = (uint8_t)k1;
	}
	int rc = 0;
	for (uint32_t j = kept; j < ns && tries < 64 && misses < 8; j++) {
		uint32_t c = seq[j], k1 = kp_varres_next_k(kk[c]);
		uint64_t cost = kk[c] == bk ? cube(k1) : cube(k1) - cube(kk[c]);
		if (dropped[c] || total + cost > vox_budget) {
			dropped[c] = 1;
			continue;
		}
		seq[kept] = c; /* kept <= j: positions before j are consumed */
		tries++;
		int r = try_prefix(out, seq, kept + 1, o, vox_budget, S, err);
		if (r < 0) {
			rc = -1;
			break;
		}
		if (r) {
			kept++;
			total += cost;
			kk[c] = (uint8_t)k1;
			misses = 0;
		} else {
			dropped[c] = 1;
			misses++;
		}
	}
	free(kk);
	free(dropped);
	if (rc == 0 && try_prefix(out, seq, kept, o, vox_budget, 0, err) != 1)
		rc = -1;
	*m = kept;
	return rc;
}

/* One allocation at a given cell grid: returns 0 (fits), 1 (even the coarsest lattice does
 * not fit the budget at this grid) or -1 (err).
 *
 * Every base level (the k every cell starts at, its samples one shared lattice) that the
 * budget holds gets its greedy order, computed once without the budget: the max-heap hands
 * out promotions until every cell is at its largest block. Its layout is the longest prefix
 * of that order whose packed atlas fits the budget (a binary search over prefixes, each one
 * packed: the section waste is known only after packing), and the base level whose layout
 * has the least estimated error is taken. */
static int allocate_at(const uint32_t cells_in[3], uint32_t merge, const float *distance,
	const kp_varres_options *o, uint32_t max_k, kp_varres *out, bool *saturated, kf_error *err)
{
	*saturated = false;
	uint32_t *cells = out->cells;
	for (int a = 0; a < 3; a++) {
		cells[a] = (cells_in[a] + merge - 1) / merge;
		/* box-local cell length per axis (from the box: the grid may have been coarsened) */
		const double *c = &out->transform.m[a * 4];
		out->cell_len[a] = 2.0 * sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]) / cells[a];
	}
	uint32_t n = cells[0] * cells[1] * cells[2], bpv = out->bytes_per_voxel;
	out->cell_count = n;
	out->promotions = out->demotions = 0;
	free(out->k);
	free(out->distance);
	free(out->offset);
	out->offset = NULL;
	kp_atlas_free(&out->atlas);
	out->k = kf_malloc(n);
	out->distance = out->k ? kf_mallocarray(n, sizeof *out->distance) : NULL;
	heap_item *heap = out->distance ? kf_mallocarray(n, sizeof *heap) : NULL;
	uint32_t *seq = heap ? kf_mallocarray(3 * (size_t)n + 1, sizeof *seq) : NULL; /* at most 3 steps a cell */
	uint32_t *best_seq = seq ? kf_mallocarray(3 * (size_t)n + 1, sizeof *best_seq) : NULL;
	int rc = -1;
	if (!out->k || !out->distance || !heap || !seq || !best_seq) {
		kf_nomem(err, "variable resolution: %u cells", n);
		goto done;
	}
	rc = 1;
	if (4ull * n >= out->budget)
		goto done;
	/* a merged cell takes the harmonic mean of the distances of the cells it covers, as the
	 * distance pass averages its rays: the sum of its parts' parallax errors at one spacing
	 * h, sum atan(h / d_i), is about parts x atan(h / harmonic mean) */
	double *inv = kf_calloc((size_t)n + 1, sizeof *inv);
	uint32_t *parts = inv ? kf_calloc((size_t)n + 1, sizeof *parts) : NULL;
	if (!inv || !parts) {
		free(inv);
		free(parts);
		rc = -1;
		kf_nomem(err, "variable resolution: %u cells", n);
		goto done;
	}
	for (uint32_t l = 0; l < cells_in[2]; l++)
		for (uint32_t j = 0; j < cells_in[1]; j++)
			for (uint32_t i = 0; i < cells_in[0]; i++) {
				uint32_t c = ((l / merge) * cells[1] + j / merge) * cells[0] + i / merge;
				float d = distance[((size_t)l * cells_in[1] + j) * cells_in[0] + i];
				inv[c] += 1.0 / fmax(1e-3, d);
				parts[c]++;
			}
	for (uint32_t c = 0; c < n; c++)
		out->distance[c] = (float)(parts[c] / inv[c]);
	free(inv);
	free(parts);
	/* the estimate per cell and block edge: atan(h / d) summed over the cells asked for
	 * that it covers (itself unless merged), each with its own distance, so that layouts
	 * at different cell grids compare */
	free(out->cell_err);
	out->merge = merge;
	out->cell_err = kf_calloc((size_t)n * 4 + 1, sizeof *out->cell_err);
	if (!out->cell_err) {
		rc = -1;
		kf_nomem(err, "variable resolution: %u cells", n);
		goto done;
	}
	for (uint32_t l = 0; l < cells_in[2]; l++)
		for (uint32_t j = 0; j < cells_in[1]; j++)
			for (uint32_t i = 0; i < cells_in[0]; i++) {
				uint32_t c = ((l / merge) * cells[1] + j / merge) * cells[0] + i / merge;
				float d = distance[((size_t)l * cells_in[1] + j) * cells_in[0] + i];
				static const uint32_t ladder[4] = {2, 3, 5, 9};
				for (int q = 0; q < 4; q++)
					out->cell_err[(size_t)c * 4 + q] += kp_varres_error(spacing(out->cell_len,
						ladder[q]), d);
			}
	uint64_t vox_budget = (out->budget - 4ull * n) / bpv; /* texels the atlas may hold */
	double min_h = o->min_spacing > 0 ? o->min_spacing : 0;
	/* every base level the budget holds: its greedy order, its longest prefix that packs;
	 * the least estimated error after packing wins (ties: the smaller atlas, then the
	 * coarser base) */
	uint32_t best_k = 0, best_lo = 0, best_fits = 0, best_ns = 0;
	double best_err = INFINITY;
	uint64_t best_texels = UINT64_MAX;
	const double *cl = out->cell_len;
	for (uint32_t bk = KP_VARRES_MIN_K; bk != 0 && bk <= max_k; bk = kp_varres_next_k(bk)) {
		if (o->base_k && bk != o->base_k)
			continue;
		/* a base finer than the authored spacing needs is never taken (as for promotions),
		 * unless forced */
		if (!o->base_k && bk != KP_VARRES_MIN_K &&
				!(spacing(cl, (bk - 1) / 2 + 1) > min_h * (1 + 1e-9)))
			break;
		/* two orders: the seed's (the step that cuts the error most) and, unless asked for
		 * already, per byte; under a tight budget the seed's can spend it on one 9^3 block
		 * that then leaves no room for anything else */
		int too_big = 0;
		for (int pb = o->gain_per_byte ? 1 : 0; pb < (o->seed_only && !o->gain_per_byte ? 1 : 2) &&
				!too_big; pb++) {
			kp_varres_options ob = *o;
			ob.gain_per_byte = pb;
			uint32_t ns, fits, lo;
			double e;
			out->base_k = bk;
			if (greedy_order(out, bk, &ob, max_k, vox_budget, heap, seq, &ns, &fits, &e) != 0) {
				too_big = 1; /* finer bases cost more */
				break;
			}
			int r = longest_packing(out, seq, fits, o, vox_budget, &lo, err);
			if (r < 0) {
				rc = -1;
				goto done;
			}
			if (r == 0)
				continue; /* the lattice alone does not pack */
			if (fill_rest(out, seq, ns, &lo, o, vox_budget, err) != 0) {
				rc = -1;
				goto done;
			}
			e = 0;
			for (uint32_t c = 0; c < n; c++)
				e += ERR(c, out->k[c]);
			/* equal error (every cell as fine: the lattice holds what private blocks would):
			 * the smaller atlas */
			if (e < best_err * (1 - 1e-12) || (e <= best_err * (1 + 1e-12) &&
					out->atlas.texels < best_texels)) {
				best_err = e;
				best_texels = out->atlas.texels;
				best_k = bk;
				best_lo = lo;
				best_fits = fits;
				best_ns = ns;
				memcpy(best_seq, seq, sizeof *seq * lo);
			}
		}
		if (too_big)
			break;
	}
	if (best_k) {
		out->base_k = best_k;
		if (try_prefix(out, best_seq, best_lo, o, vox_budget, 0, err) != 1 ||
				count_claimed(out, err) != 0) {
			rc = -1;
			goto done;
		}
		out->promotions = best_lo;
		out->demotions = best_fits > best_lo ? best_fits - best_lo : 0;
		*saturated = best_lo == best_ns; /* every cell as fine as it may be */
		out->error = best_err;
		out->bytes = out->atlas.texels * bpv + 4ull * n;
		rc = 0;
		goto done;
	}
	rc = 1; /* no base level packs within the budget: a coarser grid */
#undef ALLOWED
#undef ERR
#undef COST
#undef GAIN
done:
	free(heap);
	free(seq);
	free(best_seq);
	return rc;
}

double kp_varres_local(const kp_varres *vr, int a, double g)
{
	double n = vr->cells[a], r = vr->inset;
	return -1 + 2 * (r + g * ((n - 2 * r) / n)) / n;
}

/* Cuts the inset from the chosen layout's box: a fraction of the base lattice's spacing
 * (kp_varres_options.inset) on every face, in cells of the box's length (as the file stores
 * it; kf_volume.inset). The layout was chosen on the whole box: the inset shortens the
 * spacing by 2 inset / cells, which the estimate does not see. */
static void apply_inset(kp_varres *out, const kp_varres_options *o)
{
	double mu = o->inset < 0 ? 0 : o->inset > 0 ? o->inset : KP_VARRES_INSET;
	/* a base spacing is 1 / (base_k - 1) cells; below 0.5 a cell, so that the grid is not
	 * empty even on a one-cell axis */
	double r = mu / (out->base_k - 1);
	out->inset = (float)(r < 0.49 ? r : 0.49);
	for (int a = 0; a < 3; a++) {
		const double *c = &out->transform.m[a * 4];
		out->cell_len[a] = 2.0 * sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]) *
			(1 - 2.0 * out->inset / out->cells[a]) / out->cells[a];
	}
}

static int allocate_layout(const kf_mat4 *transform, const uint32_t cells_in[3],
	const float *distance, uint64_t budget, uint32_t bpv, const kp_varres_options *opt,
	kp_varres *out, kf_error *err);

int kp_varres_allocate(const kf_mat4 *transform, const uint32_t cells_in[3], const float *distance,
	uint64_t budget, uint32_t bpv, const kp_varres_options *opt, kp_varres *out, kf_error *err)
{
	int rc = allocate_layout(transform, cells_in, distance, budget, bpv, opt, out, err);
	if (rc == 0) {
		kp_varres_options o = opt ? *opt : (kp_varres_options){0};
		apply_inset(out, &o);
	}
	return rc;
}

static int allocate_layout(const kf_mat4 *transform, const uint32_t cells_in[3],
	const float *distance, uint64_t budget, uint32_t bpv, const kp_varres_options *opt,
	kp_varres *out, kf_error *err)
{
	memset(out, 0, sizeof *out);
	kp_varres_options o = opt ? *opt : (kp_varres_options){0};
	uint32_t max_k = o.max_k ? o.max_k : KP_VARRES_MAX_K;
	if (max_k != 2 && max_k != 3 && max_k != 5 && max_k != 9)
		return kf_fail(err, KF_ERR_INTERNAL, "variable resolution: max block edge %u is not 2, 3, "
			"5 or 9", max_k);
	if (o.base_k && (o.base_k > max_k ||
			(o.base_k != 2 && o.base_k != 3 && o.base_k != 5 && o.base_k != 9)))
		return kf_fail(err, KF_ERR_INTERNAL, "variable resolution: base block edge %u is not 2, 3, "
			"5 or 9 up to the largest block", o.base_k);
	if (bpv == 0)
		return kf_fail(err, KF_ERR_INTERNAL, "variable resolution: 0 bytes per voxel");
	out->transform = *transform;
	out->bytes_per_voxel = bpv;
	out->budget = budget;
	/* the budget decides: cells merge 2 x 2 x 2 (doubling their edge) while even the
	 * coarsest lattice does not fit, as the uniform grid coarsens its voxels. And when the
	 * cells of the setting fit but the budget stops them short of their finest, cells of
	 * twice the edge are tried too (the seed: "usually 4 meters per voxel, sometimes
	 * larger"): a larger cell's private block pays less for its shared faces, so a small
	 * budget buys finer blocks where they matter. The layout with the smaller estimated
	 * error, each cell's weighted by its volume, is kept. */
	for (uint32_t merge = 1;; merge *= 2) {
		bool sat;
		int rc = allocate_at(cells_in, merge, distance, &o, max_k, out, &sat, err);
		if (rc == 0 && (sat || out->cell_count == 1 || o.seed_only))
			return 0;
		if (rc == 0) {
			kp_varres first = *out; /* owns its arrays now */
			out->k = NULL;
			out->distance = NULL;
			out->offset = NULL;
			out->cell_err = NULL;
			memset(&out->atlas, 0, sizeof out->atlas);
			kf_error e2 = {0};
			rc = allocate_at(cells_in, merge * 2, distance, &o, max_k, out, &sat, &e2);
			if (err && e2.id != KF_OK)
				*err = e2;
			/* both errors sum over the cells asked for (cell_err) */
			if (rc == 0 && out->error < first.error * (1 - 1e-12)) {
				kp_varres_free(&first);
				return 0;
			}
			kp_varres_free(out);
			if (rc < 0 && e2.id == KF_ERR_NOMEM) { /* not knowing the better layout */
				kp_varres_free(&first);
				return -1;
			}
			*out = first; /* also when the doubled cells failed otherwise: first stands */
			return 0;
		}
		if (rc < 0 || out->cell_count == 1) {
			if (rc > 0)
				kf_fail(err, KF_ERR_LIMIT, "variable resolution: a memory budget of %llu bytes "
					"cannot hold one cell's 2^3 samples (%u bytes a voxel)%s",
					(unsigned long long)budget, bpv, o.base_k ? " at the base level asked for" : "");
			kp_varres_free(out);
			return -1;
		}
	}
}

int kp_varres_plan(const kp_bake_scene *scene, const kf_mat4 *transform, uint64_t budget,
	uint32_t bpv, const kp_varres_options *opt, kp_varres *out, kf_error *err)
{
	kp_varres_options o = opt ? *opt : (kp_varres_options){0};
	uint32_t cells[3];
	double len[3];
	kp_varres_grid(transform, o.cell_size, cells, len);
	double cs = o.cell_size > 0 ? o.cell_size : KP_VARRES_CELL;
	double maxd = o.max_distance > 0 ? o.max_distance : 4 * cs;
	uint32_t n = cells[0] * cells[1] * cells[2]; /* <= 1023^3 */
	if (n > KP_VARRES_MAX_CELLS) {
		memset(out, 0, sizeof *out);
		/* the cell edge x at which ceil(L_a / x) over the three axes multiplies to the limit,
		 * about: the box's volume over the limit, cube-rooted (rounded up) */
		double vol = (len[0] * cells[0]) * (len[1] * cells[1]) * (len[2] * cells[2]);
		double fit = ceil(cbrt(vol / KP_VARRES_MAX_CELLS) * 1.01 * 100) / 100;
		return kf_fail(err, KF_ERR_LIMIT, "variable resolution: a %g x %g x %g m box needs %u x %u "
			"x %u indirection cells (%u) at indirection_cell %g m, over the %u allowed: set "
			"indirection_cell to %g m or more", len[0] * cells[0], len[1] * cells[1],
			len[2] * cells[2], cells[0], cells[1], cells[2], n, cs, KP_VARRES_MAX_CELLS, fit);
	}
	float *dist = kf_mallocarray(n, sizeof *dist);
	kp_bvh bvh;
	memset(&bvh, 0, sizeof bvh);
	if (!dist || kp_bvh_build(scene->tris, scene->tri_count, &bvh, err) != 0 ||
		kp_bvh_set_cutouts(&bvh, scene, err) != 0) {
		kp_bvh_free(&bvh);
		free(dist);
		memset(out, 0, sizeof *out);
		return dist ? -1 : kf_nomem(err, "variable resolution: distances of %u cells", n);
	}
	int drc = kp_varres_distances(&bvh, transform, cells, o.rays, maxd, dist, o.cancel, err);
	kp_bvh_free(&bvh);
	if (drc != 0) {
		free(dist);
		memset(out, 0, sizeof *out);
		return -1;
	}
	int rc = kp_varres_allocate(transform, cells, dist, budget, bpv, &o, out, err);
	free(dist);
	return rc;
}

double *kp_varres_points(const kp_varres *vr, uint64_t *count)
{
	uint64_t total = 0;
	for (uint32_t c = 0; c < vr->cell_count; c++)
		total += cube(vr->k[c]);
	*count = total;
	double *p = kf_malloc(total * 3 * sizeof *p + 1);
	if (!p)
		return NULL;
	uint64_t o = 0;
	const uint32_t *nc = vr->cells;
	for (uint32_t c = 0; c < vr->cell_count; c++) {
		uint32_t ci = c % nc[0], cj = c / nc[0] % nc[1], cl = c / nc[0] / nc[1], k = vr->k[c];
		for (uint32_t l = 0; l < k; l++)
			for (uint32_t j = 0; j < k; j++)
				for (uint32_t i = 0; i < k; i++) {
					/* corner-placed: sample i at cell-local i / (k - 1) */
					kf_vec3 u = kf_v3(kp_varres_local(vr, 0, ci + (double)i / (k - 1)),
						kp_varres_local(vr, 1, cj + (double)j / (k - 1)),
						kp_varres_local(vr, 2, cl + (double)l / (k - 1)));
					kf_vec3 w = kf_mat4_point(&vr->transform, u);
					p[o++] = w.x;
					p[o++] = w.y;
					p[o++] = w.z;
				}
	}
	return p;
}

/* lattice keys count eighths of a cell: every block's interval (1, 2, 4 or 8 a cell) is a
 * whole number of them */
_Static_assert(KP_VARRES_MAX_K == 9, "lattice keys assume at most 8 intervals a cell");

typedef struct lattice_item { uint64_t key; uint32_t sample; } lattice_item;

static int lattice_cmp(const void *a, const void *b)
{
	const lattice_item *x = a, *y = b;
	if (x->key != y->key)
		return x->key < y->key ? -1 : 1;
	return x->sample < y->sample ? -1 : x->sample > y->sample;
}

uint32_t *kp_varres_sample_nodes(const kp_varres *vr, uint64_t *count, uint64_t *nodes)
{
	uint64_t total = 0;
	for (uint32_t c = 0; c < vr->cell_count; c++)
		total += cube(vr->k[c]);
	*count = total;
	*nodes = 0;
	if (total >= UINT32_MAX)
		return NULL;
	lattice_item *items = kf_malloc(sizeof *items * total + 1);
	uint32_t *m = items ? kf_malloc(sizeof *m * total + 1) : NULL;
	if (!items || !m) {
		free(items);
		free(m);
		return NULL;
	}
	const uint32_t *nc = vr->cells;
	uint64_t gx = 8ull * nc[0] + 1, gy = 8ull * nc[1] + 1, s = 0;
	for (uint32_t c = 0; c < vr->cell_count; c++) {
		uint64_t ci = c % nc[0], cj = c / nc[0] % nc[1], cl = c / nc[0] / nc[1], k = vr->k[c],
			st = 8 / (k - 1); /* eighths of a cell per interval */
		for (uint64_t l = 0; l < k; l++)
			for (uint64_t j = 0; j < k; j++)
				for (uint64_t i = 0; i < k; i++, s++)
					items[s] = (lattice_item){(8 * ci + st * i) + gx * ((8 * cj + st * j) +
						gy * (8 * cl + st * l)), (uint32_t)s};
	}
	qsort(items, total, sizeof *items, lattice_cmp);
	uint64_t u = 0;
	for (uint64_t i = 0; i < total; i++) {
		if (i > 0 && items[i].key != items[i - 1].key)
			u++;
		m[items[i].sample] = (uint32_t)u;
	}
	*nodes = total ? u + 1 : 0;
	free(items);
	return m;
}

double *kp_varres_unique_points(const kp_varres *vr, uint32_t **map, uint64_t *count,
	uint64_t *unique)
{
	*map = NULL;
	double *all = kp_varres_points(vr, count);
	uint32_t *m = all ? kp_varres_sample_nodes(vr, count, unique) : NULL;
	double *p = m ? kf_malloc(sizeof *p * 3 * *unique + 1) : NULL;
	uint8_t *set = p ? kf_calloc(*unique + 1, 1) : NULL;
	if (!set) {
		free(all);
		free(m);
		free(p);
		*unique = 0;
		return NULL;
	}
	for (uint64_t s = 0; s < *count; s++)
		if (!set[m[s]]) { /* the first copy's position */
			set[m[s]] = 1;
			memcpy(p + 3 * (size_t)m[s], all + 3 * s, 3 * sizeof *p);
		}
	free(set);
	free(all);
	*map = m;
	return p;
}

void kp_varres_scatter(const kp_varres *vr, const float *sh_points, float *sh_atlas)
{
	const uint32_t *d = vr->atlas.dims;
	memset(sh_atlas, 0, (size_t)vr->atlas.texels * 16 * sizeof *sh_atlas);
	uint64_t p = 0;
	for (uint32_t c = 0; c < vr->cell_count; c++) {
		const uint32_t *off = &vr->offset[c * 3];
		uint32_t k = vr->k[c];
		for (uint32_t l = 0; l < k; l++)
			for (uint32_t j = 0; j < k; j++)
				for (uint32_t i = 0; i < k; i++, p++) {
					size_t t = ((size_t)(off[2] + l) * d[1] + off[1] + j) * d[0] + off[0] + i;
					memcpy(sh_atlas + t * 16, sh_points + p * 16, 16 * sizeof(float));
				}
	}
}

uint32_t kp_varres_entry(const kp_varres *vr, uint32_t c)
{
	const uint32_t *o = &vr->offset[c * 3];
	uint32_t lg = 0; /* log2(k - 1): k is 2, 3, 5 or 9 */
	while ((2u << lg) < vr->k[c])
		lg++;
	return o[0] | o[1] << 10 | o[2] << 20 | lg << 30;
}

int kp_varres_to_volume(const kp_varres *vr, kf_volume *v, kf_error *err)
{
	uint32_t *ind = kf_mallocarray(vr->cell_count, sizeof *ind);
	if (!ind)
		return kf_nomem(err, "variable resolution: indirection of %u cells", vr->cell_count);
	for (uint32_t c = 0; c < vr->cell_count; c++)
		ind[c] = kp_varres_entry(vr, c);
	free(v->indirection);
	v->indirection = ind;
	memcpy(v->indirection_dims, vr->cells, sizeof v->indirection_dims);
	memcpy(v->dims, vr->atlas.dims, sizeof v->dims);
	v->layout = 1;
	v->inset = vr->inset;
	return 0;
}

/* The debug image of a grid of cells with sample spacing h[c] metres each: every layer of
 * cells along z a slice, side by side (+y up), scale pixels per cell, a dark line between
 * slices; colour t = log2(KP_VARRES_CELL / h) / 3 on a blue-cyan-yellow-red ramp, so a 4 m
 * cell at k = 2, 3, 5, 9 (4, 2, 1, 0.5 m) gives t = 0, 1/3, 2/3, 1 (clamped outside). */
static int res_png(const char *path, const uint32_t nc[3], const double *h, uint32_t scale,
	kf_error *err)
{
	if (scale == 0)
		scale = 8;
	uint32_t W = nc[2] * (nc[0] * scale + 1) - 1, H = nc[1] * scale;
	uint8_t *img = kf_calloc((size_t)W * H * 3 + 1, 1);
	if (!img)
		return kf_nomem(err, "%s: %ux%u image", path, W, H);
	for (uint32_t y = 0; y < H; y++)
		for (uint32_t x = 0; x < W; x++) {
			uint32_t slice = x / (nc[0] * scale + 1), xi = x % (nc[0] * scale + 1);
			uint8_t *px = img + ((size_t)y * W + x) * 3;
			if (xi == nc[0] * scale) { /* separator between slices */
				px[0] = px[1] = px[2] = 24;
				continue;
			}
			uint32_t i = xi / scale, j = nc[1] - 1 - y / scale;
			double t = log2(KP_VARRES_CELL / h[((size_t)slice * nc[1] + j) * nc[0] + i]) / 3.0;
			t = fmin(1, fmax(0, t));
			double r = fmin(1, fmax(0, 2 * t - 0.5)), g = fmin(1, fmax(0, 1.5 - fabs(4 * t - 2))),
				b = fmin(1, fmax(0, 1.5 - 2 * t));
			int edge = (xi % scale == 0 || y % scale == 0) && scale >= 4; /* cell outlines */
			double dim = edge ? 0.6 : 1.0;
			px[0] = (uint8_t)(255 * r * dim);
			px[1] = (uint8_t)(255 * g * dim);
			px[2] = (uint8_t)(255 * b * dim);
		}
	int rc = kf_png_write_rgb8(path, W, H, img, err);
	free(img);
	return rc;
}

int kp_varres_write_png(const kp_varres *vr, const char *path, uint32_t scale, kf_error *err)
{
	double *h = kf_malloc(sizeof *h * vr->cell_count + 1);
	if (!h)
		return kf_nomem(err, "%s: spacing of %u cells", path, vr->cell_count);
	for (uint32_t c = 0; c < vr->cell_count; c++)
		h[c] = spacing(vr->cell_len, vr->k[c]);
	int rc = res_png(path, vr->cells, h, scale, err);
	free(h);
	return rc;
}

int kp_volume_write_res_png(const kf_volume *v, const char *path, uint32_t scale, kf_error *err)
{
	double len[3], cl[3];
	uint32_t nc[3];
	for (int a = 0; a < 3; a++) {
		const double *c = &v->transform.m[a * 4];
		len[a] = 2.0 * sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
	}
	if (v->layout == 1 && v->indirection)
		for (int a = 0; a < 3; a++) {
			nc[a] = v->indirection_dims[a];
			cl[a] = len[a] * (1 - 2.0 * v->inset / nc[a]) / nc[a]; /* the grid: less the inset */
		}
	else /* a uniform grid shown on the indirection cells it would have */
		kp_varres_grid(&v->transform, KP_VARRES_CELL, nc, cl);
	size_t n = (size_t)nc[0] * nc[1] * nc[2];
	double *h = kf_malloc(sizeof *h * n + 1);
	if (!h)
		return kf_nomem(err, "%s: spacing of %zu cells", path, n);
	double hu = 0;
	for (int a = 0; a < 3; a++)
		hu = fmax(hu, len[a] / (v->dims[a] ? v->dims[a] : 1));
	for (size_t c = 0; c < n; c++)
		h[c] = v->layout == 1 && v->indirection ?
			spacing(cl, (1u << (v->indirection[c] >> 30)) + 1) : hu;
	int rc = res_png(path, nc, h, scale, err);
	free(h);
	return rc;
}

void kp_varres_free(kp_varres *vr)
{
	free(vr->k);
	free(vr->distance);
	free(vr->offset);
	free(vr->cell_err);
	kp_atlas_free(&vr->atlas);
	memset(vr, 0, sizeof *vr);
}
