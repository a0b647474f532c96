/* seam.c - corner, edge and face consistency of neighbouring variable-resolution blocks. */
#include "pipeline/volume/seam.h"

#include <math.h>
#include <string.h>

/* The 16 floats of sample (i, j, l) of cell c's block. */
static float *sample(const kp_varres *vr, float *sh, uint32_t c, uint32_t i, uint32_t j, uint32_t l)
{
	const uint32_t *o = &vr->offset[c * 3], *d = vr->atlas.dims;
	return sh + (((size_t)(o[2] + l) * d[1] + o[1] + j) * d[0] + o[0] + i) * 16;
}

/* An entity: on the degenerate axes (mask bit set) the integer plane b[a] in 0..cells[a];
 * on the others the span of cell b[a]. Its sharers are the cells whose box contains it. */
static uint32_t sharers(const kp_varres *vr, const uint32_t b[3], unsigned mask, uint32_t out[8],
	uint8_t below[8])
{
	uint32_t n = 0;
	for (unsigned s = 0; s < 8; s++) {
		if (s & ~mask)
			continue; /* only vary the degenerate axes */
		int32_t ci[3];
		int ok = 1;
		uint8_t bl = 0;
		for (int a = 0; a < 3; a++) {
			if (mask & (1u << a)) {
				ci[a] = (int32_t)b[a] - 1 + (int32_t)((s >> a) & 1);
				if (!((s >> a) & 1))
					bl |= (uint8_t)(1u << a); /* the cell lies below the plane: its top side */
			} else {
				ci[a] = (int32_t)b[a];
			}
			if (ci[a] < 0 || ci[a] >= (int32_t)vr->cells[a])
				ok = 0;
		}
		if (!ok)
			continue;
		out[n] = ((uint32_t)ci[2] * vr->cells[1] + (uint32_t)ci[1]) * vr->cells[0] + (uint32_t)ci[0];
		below[n] = bl;
		n++;
	}
	return n;
}

/* Sample index on axis a of a block of edge k for entity parameter t (in intervals of m) */
static void block_index(uint32_t k, unsigned mask, uint8_t below, const uint32_t t[3], uint32_t m,
	uint32_t idx[3])
{
	for (int a = 0; a < 3; a++)
		if (mask & (1u << a))
			idx[a] = (below >> a) & 1 ? k - 1 : 0;
		else
			idx[a] = t[a] * ((k - 1) / m);
}

static void fix_entity(const kp_varres *vr, float *sh, const uint32_t b[3], unsigned mask,
	uint64_t *changed)
{
	uint32_t cs[8];
	uint8_t bl[8];
	uint32_t ns = sharers(vr, b, mask, cs, bl);
	if (ns < 2)
		return;
	uint32_t m = 8;
	for (uint32_t s = 0; s < ns; s++)
		if (vr->k[cs[s]] - 1u < m)
			m = vr->k[cs[s]] - 1u;
	/* grid values at the coarsest sharer's samples: (m + 1)^2 <= 81 at most, on a face */
	float g[81][16];
	uint32_t ext[3];
	for (int a = 0; a < 3; a++)
		ext[a] = mask & (1u << a) ? 1 : m + 1;
	for (uint32_t tz = 0; tz < ext[2]; tz++)
		for (uint32_t ty = 0; ty < ext[1]; ty++)
			for (uint32_t tx = 0; tx < ext[0]; tx++) {
				uint32_t t[3] = {tx, ty, tz}, idx[3];
				float acc[16] = {0};
				for (uint32_t s = 0; s < ns; s++) {
					block_index(vr->k[cs[s]], mask, bl[s], t, m, idx);
					const float *v = sample(vr, sh, cs[s], idx[0], idx[1], idx[2]);
					for (int q = 0; q < 16; q++)
						acc[q] += v[q];
				}
				for (int q = 0; q < 16; q++)
					g[(tz * ext[1] + ty) * ext[0] + tx][q] = acc[q] / (float)ns;
			}
	/* every sharer's samples on the entity (its rim included: the rim was settled by a lower
	 * dimensional entity, and interpolating the settled values gives them back) */
	for (uint32_t s = 0; s < ns; s++) {
		uint32_t k = vr->k[cs[s]], r = (k - 1) / m, se[3];
		for (int a = 0; a < 3; a++)
			se[a] = mask & (1u << a) ? 1 : k;
		for (uint32_t pz = 0; pz < se[2]; pz++)
			for (uint32_t py = 0; py < se[1]; py++)
				for (uint32_t px = 0; px < se[0]; px++) {
					uint32_t p[3] = {px, py, pz}, idx[3], g0[3];
					double f[3];
					for (int a = 0; a < 3; a++) {
						if (mask & (1u << a)) {
							idx[a] = (bl[s] >> a) & 1 ? k - 1 : 0;
							g0[a] = 0;
							f[a] = 0;
						} else {
							idx[a] = p[a];
							g0[a] = p[a] / r;
							f[a] = (double)(p[a] % r) / r;
							if (g0[a] == m) { /* the last sample: the grid's end, weight 1 */
								g0[a] = m - 1;
								f[a] = 1;
							}
						}
					}
					float v[16] = {0};
					for (unsigned corner = 0; corner < 8; corner++) {
						double w = 1;
						uint32_t gi[3];
						int skip = 0;
						for (int a = 0; a < 3; a++) {
							unsigned hi = (corner >> a) & 1;
							if (mask & (1u << a)) {
								if (hi) skip = 1;
								gi[a] = 0;
								continue;
							}
							w *= hi ? f[a] : 1 - f[a];
							gi[a] = g0[a] + hi;
						}
						if (skip || w == 0)
							continue;
						for (int q = 0; q < 16; q++)
							v[q] += (float)(w * g[(gi[2] * ext[1] + gi[1]) * ext[0] + gi[0]][q]);
					}
					float *dst = sample(vr, sh, cs[s], idx[0], idx[1], idx[2]);
					for (int q = 0; q < 16; q++)
						if (fabsf(dst[q] - v[q]) > 1e-6f * fmaxf(1.0f, fabsf(v[q]))) {
							(*changed)++;
							break;
						}
					memcpy(dst, v, sizeof v);
				}
	}
}

uint64_t kp_seam_fixup(const kp_varres *vr, float *sh)
{
	uint64_t changed = 0;
	const uint32_t *nc = vr->cells;
	/* masks with 3, then 2, then 1 degenerate axes: corners, edges, faces */
	static const unsigned order[7] = {7, 3, 5, 6, 1, 2, 4};
	for (int oi = 0; oi < 7; oi++) {
		unsigned mask = order[oi];
		uint32_t lim[3];
		for (int a = 0; a < 3; a++)
			lim[a] = mask & (1u << a) ? nc[a] + 1 : nc[a];
		for (uint32_t z = 0; z < lim[2]; z++)
			for (uint32_t y = 0; y < lim[1]; y++)
				for (uint32_t x = 0; x < lim[0]; x++) {
					uint32_t b[3] = {x, y, z};
					fix_entity(vr, sh, b, mask, &changed);
				}
	}
	return changed;
}

/* Bilinear interpolation of cell c's block on its face (axis a, side hi) at face-local
 * (u, v) in [0,1]^2 over the two other axes in increasing order. */
static void face_value(const kp_varres *vr, const float *sh, uint32_t c, int a, int hi, double u,
	double v, double out[16])
{
	uint32_t k = vr->k[c];
	int a1 = (a + 1) % 3, a2 = (a + 2) % 3;
	if (a1 > a2) { int t = a1; a1 = a2; a2 = t; }
	double x1 = u * (k - 1), x2 = v * (k - 1);
	uint32_t i1 = (uint32_t)fmin(floor(x1), k - 2), i2 = (uint32_t)fmin(floor(x2), k - 2);
	double f1 = x1 - i1, f2 = x2 - i2;
	memset(out, 0, 16 * sizeof *out);
	for (int corner = 0; corner < 4; corner++) {
		uint32_t idx[3];
		idx[a] = hi ? k - 1 : 0;
		idx[a1] = i1 + (corner & 1);
		idx[a2] = i2 + (corner >> 1);
		double w = (corner & 1 ? f1 : 1 - f1) * (corner & 2 ? f2 : 1 - f2);
		const float *s = sample(vr, (float *)sh, c, idx[0], idx[1], idx[2]);
		for (int q = 0; q < 16; q++)
			out[q] += w * s[q];
	}
}

double kp_seam_max_jump(const kp_varres *vr, const float *sh, uint32_t probes)
{
	if (probes == 0)
		probes = 8;
	const uint32_t *nc = vr->cells;
	double worst = 0;
	for (uint32_t c = 0; c < vr->cell_count; c++) {
		uint32_t ci[3] = {c % nc[0], c / nc[0] % nc[1], c / nc[0] / nc[1]};
		for (int a = 0; a < 3; a++) {
			if (ci[a] + 1 >= nc[a])
				continue;
			uint32_t step = a == 0 ? 1 : a == 1 ? nc[0] : nc[0] * nc[1];
			uint32_t nb = c + step;
			for (uint32_t pu = 0; pu <= probes; pu++)
				for (uint32_t pv = 0; pv <= probes; pv++) {
					double A[16], B[16];
					face_value(vr, sh, c, a, 1, (double)pu / probes, (double)pv / probes, A);
					face_value(vr, sh, nb, a, 0, (double)pu / probes, (double)pv / probes, B);
					for (int q = 0; q < 16; q++)
						worst = fmax(worst, fabs(A[q] - B[q]));
				}
		}
	}
	return worst;
}
