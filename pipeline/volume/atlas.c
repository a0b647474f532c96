/* atlas.c - first-fit packing of cubic blocks into sections, and the search for the section
 * grid (beside a reserved region, when there is one). */
#include "pipeline/volume/atlas.h"

#include <stdlib.h>
#include <string.h>

#include "formats/alloc.h"

typedef struct section_map {
	uint8_t *occ;            /* section^3 bytes, 1 = claimed, x fastest */
	uint32_t cursor[33];     /* per block edge: first position worth trying (earlier ones
	                            failed for that edge and occupancy only grows) */
} section_map;

static int fits(const uint8_t *occ, uint32_t S, uint32_t x, uint32_t y, uint32_t z, uint32_t k)
{
	if (x + k > S || y + k > S || z + k > S)
		return 0;
	/* the far corner first: a neighbour that overlaps at all usually overlaps there */
	if (occ[((size_t)(z + k - 1) * S + (y + k - 1)) * S + x + k - 1])
		return 0;
	for (uint32_t c = z; c < z + k; c++)
		for (uint32_t b = y; b < y + k; b++) {
			const uint8_t *row = occ + ((size_t)c * S + b) * S + x;
			for (uint32_t a = 0; a < k; a++)
				if (row[a])
					return 0;
		}
	return 1;
}

static int place(section_map *m, uint32_t S, uint32_t k, uint32_t pos[3])
{
	uint64_t n = (uint64_t)S * S * S;
	for (uint64_t p = m->cursor[k]; p < n; p++) {
		uint32_t x = (uint32_t)(p % S), y = (uint32_t)(p / S % S), z = (uint32_t)(p / S / S);
		if (m->occ[p] || !fits(m->occ, S, x, y, z, k))
			continue;
		for (uint32_t c = z; c < z + k; c++)
			for (uint32_t b = y; b < y + k; b++)
				memset(m->occ + ((size_t)c * S + b) * S + x, 1, k);
		m->cursor[k] = (uint32_t)p;
		pos[0] = x; pos[1] = y; pos[2] = z;
		return 1;
	}
	m->cursor[k] = (uint32_t)n;
	return 0;
}

/* a x b x c >= n with the least empty sections, then the most cube-like (smallest largest
 * side: texture dimensions have per-axis limits), within the axis limits. */
static int best_grid(uint32_t n, uint32_t S, uint32_t g[3])
{
	uint64_t best_waste = UINT64_MAX;
	uint32_t best_max = UINT32_MAX;
	uint32_t lim[3] = {KP_ATLAS_MAX_X / S, KP_ATLAS_MAX_Y / S, KP_ATLAS_MAX_Z / S};
	for (uint32_t a = 1; a <= lim[0] && a <= n; a++)
		for (uint32_t b = 1; b <= lim[1] && (uint64_t)a * b <= (uint64_t)n * 2; b++) {
			uint64_t ab = (uint64_t)a * b;
			uint64_t c = (n + ab - 1) / ab;
			if (c > lim[2])
				continue;
			uint64_t waste = ab * c - n;
			uint32_t mx = a > b ? a : b;
			mx = mx > c ? mx : (uint32_t)c;
			if (waste < best_waste || (waste == best_waste && mx < best_max)) {
				best_waste = waste;
				best_max = mx;
				g[0] = a; g[1] = b; g[2] = (uint32_t)c;
			}
			if (c == 1)
				break; /* larger b only adds empty sections */
		}
	return best_waste != UINT64_MAX;
}

/* Beside a region R at the origin: sections stacked on axis t past R, a x b of them across the
 * other two axes (u < v), c = ceil(n / (a b)) deep; the atlas is max(R, grid) across and
 * R[t] + c S along t. The least texels, then the smallest largest side, within the limits. */
static int best_region_grid(uint32_t n, uint32_t S, const uint32_t R[3], uint32_t g[3],
	uint32_t *axis, uint32_t dims[3])
{
	static const uint32_t lim[3] = {KP_ATLAS_MAX_X, KP_ATLAS_MAX_Y, KP_ATLAS_MAX_Z};
	uint64_t best = UINT64_MAX;
	uint32_t best_max = UINT32_MAX;
	for (uint32_t t = 0; t < 3; t++) {
		uint32_t u = t == 0 ? 1 : 0, v = t == 2 ? 1 : 2;
		for (uint32_t a = 1; a <= n && a * S <= lim[u]; a++)
			for (uint32_t b = 1; b <= n && b * S <= lim[v]; b++) {
				uint64_t c = (n + (uint64_t)a * b - 1) / ((uint64_t)a * b);
				uint32_t d[3];
				d[u] = a * S > R[u] ? a * S : R[u];
				d[v] = b * S > R[v] ? b * S : R[v];
				if (R[t] + c * S > lim[t])
					continue;
				d[t] = R[t] + (uint32_t)c * S;
				uint64_t tex = (uint64_t)d[0] * d[1] * d[2];
				uint32_t mx = d[0] > d[1] ? d[0] : d[1];
				mx = mx > d[2] ? mx : d[2];
				if (tex < best || (tex == best && mx < best_max)) {
					best = tex;
					best_max = mx;
					g[u] = a; g[v] = b; g[t] = (uint32_t)c;
					*axis = t;
					memcpy(dims, d, sizeof d);
				}
				if (c == 1)
					break; /* larger b only adds empty sections */
			}
	}
	return best != UINT64_MAX;
}

int kp_atlas_pack(const uint8_t *k, uint32_t block_count, uint32_t section, kp_atlas *out,
	kf_error *err)
{
	return kp_atlas_pack_region(NULL, k, block_count, section, out, err);
}

int kp_atlas_pack_region(const uint32_t region[3], const uint8_t *k, uint32_t block_count,
	uint32_t section, kp_atlas *out, kf_error *err)
{
	memset(out, 0, sizeof *out);
	if (region && region[0] && region[1] && region[2]) {
		if (region[0] > KP_ATLAS_MAX_X || region[1] > KP_ATLAS_MAX_Y || region[2] > KP_ATLAS_MAX_Z) {
			kf_fail(err, KF_ERR_LIMIT, "atlas: a %ux%ux%u region exceeds %ux%ux%u texels",
				region[0], region[1], region[2], KP_ATLAS_MAX_X, KP_ATLAS_MAX_Y, KP_ATLAS_MAX_Z);
			return 1;
		}
		memcpy(out->region, region, sizeof out->region);
	}
	if (section < 1 || section > 32)
		return kf_fail(err, KF_ERR_INTERNAL, "atlas section edge %u out of 1..32", section);
	uint32_t S = section;
	out->section = S;
	out->block_count = block_count;
	out->offset = kf_mallocarray((size_t)block_count * 3 + 1, sizeof *out->offset);
	uint32_t *order = out->offset ? kf_mallocarray((size_t)block_count + 1, sizeof *order) : NULL;
	uint32_t *sec_of = order ? kf_mallocarray((size_t)block_count + 1, sizeof *sec_of) : NULL;
	section_map *maps = NULL;
	uint32_t nmaps = 0, cap = 0;
	int rc = -1;
	if (!out->offset || !order || !sec_of) {
		kf_nomem(err, "atlas: %u blocks", block_count);
		goto done;
	}
	/* largest first (counting sort by edge, stable by index: deterministic) */
	uint32_t n = 0;
	for (uint32_t e = S; e >= 1; e--)
		for (uint32_t i = 0; i < block_count; i++)
			if (k[i] == e)
				order[n++] = i;
	if (n != block_count) {
		kf_fail(err, KF_ERR_INTERNAL, "atlas: a block edge is out of 1..%u", S);
		goto done;
	}
	for (uint32_t o = 0; o < n; o++) {
		uint32_t i = order[o], pos[3];
		uint32_t s = 0;
		for (; s < nmaps; s++)
			if (place(&maps[s], S, k[i], pos))
				break;
		if (s == nmaps) {
			if (nmaps == cap) {
				uint32_t ncap = cap ? cap * 2 : 8;
				section_map *nm = kf_reallocarray(maps, ncap, sizeof *nm);
				if (!nm) {
					kf_nomem(err, "atlas: %u section maps", ncap);
					goto done;
				}
				maps = nm;
				cap = ncap;
			}
			memset(&maps[nmaps], 0, sizeof maps[nmaps]);
			maps[nmaps].occ = kf_calloc((size_t)S * S * S, 1);
			if (!maps[nmaps].occ) {
				kf_nomem(err, "atlas: occupancy of section %u", nmaps);
				goto done;
			}
			nmaps++;
			place(&maps[s], S, k[i], pos); /* an empty section holds any block <= S */
		}
		sec_of[i] = s;
		memcpy(&out->offset[i * 3], pos, sizeof pos);
		out->used += (uint64_t)k[i] * k[i] * k[i];
	}
	uint64_t rt = (uint64_t)out->region[0] * out->region[1] * out->region[2];
	uint32_t base[3] = {0, 0, 0}; /* where the section grid starts */
	if (rt && nmaps == 0) { /* the region alone */
		memcpy(out->dims, out->region, sizeof out->dims);
		out->grid[0] = out->grid[1] = out->grid[2] = 0;
	} else if (rt) {
		out->sections = nmaps;
		if (!best_region_grid(nmaps, S, out->region, out->grid, &out->region_axis, out->dims)) {
			kf_fail(err, KF_ERR_LIMIT, "atlas: a %ux%ux%u region and %u sections of %u^3 exceed "
				"%ux%ux%u texels", out->region[0], out->region[1], out->region[2], nmaps, S,
				KP_ATLAS_MAX_X, KP_ATLAS_MAX_Y, KP_ATLAS_MAX_Z);
			rc = 1;
			goto done;
		}
		base[out->region_axis] = out->region[out->region_axis];
	} else {
		out->sections = nmaps ? nmaps : 1;
		if (!best_grid(out->sections, S, out->grid)) {
			kf_fail(err, KF_ERR_LIMIT, "atlas: %u sections of %u^3 exceed %ux%ux%u texels",
				out->sections, S, KP_ATLAS_MAX_X, KP_ATLAS_MAX_Y, KP_ATLAS_MAX_Z);
			rc = 1;
			goto done;
		}
		for (int a = 0; a < 3; a++)
			out->dims[a] = out->grid[a] * S;
	}
	out->used += rt;
	out->texels = (uint64_t)out->dims[0] * out->dims[1] * out->dims[2];
	for (uint32_t i = 0; i < block_count; i++) {
		uint32_t s = sec_of[i];
		out->offset[i * 3 + 0] += base[0] + s % out->grid[0] * S;
		out->offset[i * 3 + 1] += base[1] + s / out->grid[0] % out->grid[1] * S;
		out->offset[i * 3 + 2] += base[2] + s / out->grid[0] / out->grid[1] * S;
	}
	rc = 0;
done:
	for (uint32_t s = 0; s < nmaps; s++)
		free(maps[s].occ);
	free(maps);
	free(order);
	free(sec_of);
	if (rc != 0)
		kp_atlas_free(out);
	return rc;
}

double kp_atlas_waste(const kp_atlas *a)
{
	return a->texels ? 1.0 - (double)a->used / (double)a->texels : 0.0;
}

void kp_atlas_free(kp_atlas *a)
{
	free(a->offset);
	memset(a, 0, sizeof *a);
}
