/* compress.c - half floats, band-1 min/max quantisation, and the cost of both. */
#include "formats/compress.h"
#include "formats/alloc.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "formats/shmath.h"

uint16_t kf_half_from_float(float f)
{
	uint32_t x;
	memcpy(&x, &f, 4);
	uint32_t sign = (x >> 16) & 0x8000u;
	uint32_t ax = x & 0x7fffffffu;
	if (ax >= 0x7f800000u) /* inf, or NaN with the top payload bits and the quiet bit */
		return (uint16_t)(sign | 0x7c00u | (ax > 0x7f800000u ? 0x200u | ((ax >> 13) & 0x3ffu) : 0));
	if (ax >= 0x477ff000u) /* >= 65520 = 65504 + half an ulp: rounds to infinity */
		return (uint16_t)(sign | 0x7c00u);
	if (ax < 0x38800000u) { /* below 2^-14: a half subnormal, h = round(|f| * 2^24) */
		if (ax < 0x33000000u) /* < 2^-25: rounds to zero (2^-25 itself ties to even 0) */
			return (uint16_t)sign;
		uint32_t e = ax >> 23, m = (ax & 0x7fffffu) | 0x800000u;
		uint32_t shift = 126 - e; /* 14..24 */
		uint32_t q = m >> shift, rem = m & ((1u << shift) - 1), halfway = 1u << (shift - 1);
		if (rem > halfway || (rem == halfway && (q & 1u)))
			q++;
		return (uint16_t)(sign | q);
	}
	/* normal: rebias the exponent (127 -> 15) and drop 13 mantissa bits, rounding; a carry
	 * out of the mantissa correctly bumps the exponent */
	uint32_t h = (ax - 0x38000000u) >> 13, rem = ax & 0x1fffu;
	if (rem > 0x1000u || (rem == 0x1000u && (h & 1u)))
		h++;
	return (uint16_t)(sign | h);
}

float kf_half_to_float(uint16_t h)
{
	uint32_t sign = (uint32_t)(h & 0x8000u) << 16, e = (h >> 10) & 0x1fu, m = h & 0x3ffu, x;
	if (e == 0) {
		float f = (float)m * 0x1p-24f; /* subnormal (or zero): exact in binary32 */
		return sign ? -f : f;
	}
	if (e == 31)
		x = sign | 0x7f800000u | (m << 13);
	else
		x = sign | ((e + 112) << 23) | (m << 13);
	float f;
	memcpy(&f, &x, 4);
	return f;
}

size_t kf_volume_voxels(const kf_volume *v)
{
	return (size_t)v->dims[0] * v->dims[1] * v->dims[2];
}

size_t kf_volume_texel_bytes(const kf_volume *v, int c)
{
	if (c == 0)
		return v->band0 == KF_BAND0_HALF ? 8 : 16;
	return v->band1 == KF_BAND1_UNORM8 ? 4 : 16;
}

/* q in 0..255 nearest to (x - lo) / scale * 255 */
static uint8_t quantize(double x, double lo, double scale)
{
	if (!(scale > 0))
		return 0;
	double t = (x - lo) / scale * 255.0 + 0.5;
	if (t <= 0)
		return 0;
	if (t >= 255)
		return 255;
	return (uint8_t)t;
}

int kf_volume_encode(kf_volume *v, const float *sh, kf_error *err)
{
	size_t n = kf_volume_voxels(v);
	if (n == 0 || v->band0 >= KF_BAND0_FORMAT_COUNT || v->band1 >= KF_BAND1_FORMAT_COUNT)
		return kf_fail(err, KF_ERR_INTERNAL, "volume '%s': invalid dims or formats",
			v->name ? v->name : "");
	for (size_t i = 0; i < n * 16; i++)
		if (!isfinite(sh[i])) {
			size_t vox = i / 16;
			return kf_fail(err, KF_ERR_INTERNAL,
				"volume '%s': voxel (%zu,%zu,%zu) coefficient %zu channel %zu is not finite",
				v->name ? v->name : "", vox % v->dims[0], vox / v->dims[0] % v->dims[1],
				vox / v->dims[0] / v->dims[1], i / 4 % 4, i % 4);
		}
	void *t[4] = {0};
	for (int c = 0; c < 4; c++) {
		t[c] = kf_mallocarray(n, kf_volume_texel_bytes(v, c));
		if (!t[c]) {
			for (int k = 0; k < c; k++)
				free(t[k]);
			return kf_nomem(err, "volume '%s': texture %d", v->name ? v->name : "", c);
		}
	}
	if (v->band0 == KF_BAND0_HALF) {
		uint16_t *h = t[0];
		for (size_t i = 0; i < n; i++)
			for (int ch = 0; ch < 4; ch++) {
				uint16_t q = kf_half_from_float(sh[i * 16 + ch]);
				if ((q & 0x7c00u) == 0x7c00u) {
					for (int k = 0; k < 4; k++)
						free(t[k]);
					return kf_fail(err, KF_ERR_LIMIT,
						"volume '%s': voxel (%zu,%zu,%zu) band 0 channel %d = %g exceeds half "
						"float (65504); set band0_full_float", v->name ? v->name : "",
						i % v->dims[0], i / v->dims[0] % v->dims[1], i / v->dims[0] / v->dims[1],
						ch, (double)sh[i * 16 + ch]);
				}
				h[i * 4 + ch] = q;
			}
	} else {
		float *f = t[0];
		for (size_t i = 0; i < n; i++)
			memcpy(f + i * 4, sh + i * 16, 16);
	}
	for (int c = 1; c < 4; c++) {
		for (int ch = 0; ch < 4; ch++) {
			if (v->band1 == KF_BAND1_FLOAT) {
				v->scale[c - 1][ch] = 1.0f;
				v->bias[c - 1][ch] = 0.0f;
				continue;
			}
			float lo = INFINITY, hi = -INFINITY;
			for (size_t i = 0; i < n; i++) {
				float x = sh[i * 16 + c * 4 + ch];
				lo = fminf(lo, x);
				hi = fmaxf(hi, x);
			}
			v->bias[c - 1][ch] = lo;
			v->scale[c - 1][ch] = hi - lo;
		}
		if (v->band1 == KF_BAND1_FLOAT) {
			float *f = t[c];
			for (size_t i = 0; i < n; i++)
				memcpy(f + i * 4, sh + i * 16 + c * 4, 16);
		} else {
			uint8_t *q = t[c];
			for (size_t i = 0; i < n; i++)
				for (int ch = 0; ch < 4; ch++)
					q[i * 4 + ch] = quantize(sh[i * 16 + c * 4 + ch], v->bias[c - 1][ch],
						v->scale[c - 1][ch]);
		}
	}
	for (int c = 0; c < 4; c++) {
		free(v->tex[c]);
		v->tex[c] = t[c];
	}
	return 0;
}

void kf_volume_decode_voxel(const kf_volume *v, size_t idx, float out[16])
{
	if (v->band0 == KF_BAND0_HALF) {
		const uint16_t *h = v->tex[0];
		for (int ch = 0; ch < 4; ch++)
			out[ch] = kf_half_to_float(h[idx * 4 + ch]);
	} else {
		memcpy(out, (const float *)v->tex[0] + idx * 4, 16);
	}
	for (int c = 1; c < 4; c++) {
		if (v->band1 == KF_BAND1_FLOAT) {
			memcpy(out + c * 4, (const float *)v->tex[c] + idx * 4, 16);
			continue;
		}
		const uint8_t *q = v->tex[c];
		for (int ch = 0; ch < 4; ch++) /* the GPU's order: UNORM to float, then scale, bias */
			out[c * 4 + ch] = v->bias[c - 1][ch] + v->scale[c - 1][ch] * ((float)q[idx * 4 + ch] / 255.0f);
	}
}

/* Texel index of sample (i, j, l) of a layout-1 cell entry, and the block edge. */
static size_t block_texel(const kf_volume *v, uint32_t e, uint32_t i, uint32_t j, uint32_t l)
{
	uint32_t x = (e & 1023u) + i, y = ((e >> 10) & 1023u) + j, z = ((e >> 20) & 1023u) + l;
	return ((size_t)z * v->dims[1] + y) * v->dims[0] + x;
}

static size_t cell_count(const kf_volume *v)
{
	return v->indirection ? (size_t)v->indirection_dims[0] * v->indirection_dims[1] *
		v->indirection_dims[2] : 0;
}

int kf_volume_encode_blocks(kf_volume *v, const float *sh, kf_error *err)
{
	if (!v->indirection || v->layout != 1)
		return kf_fail(err, KF_ERR_INTERNAL, "volume '%s': per-block encoding needs layout 1",
			v->name ? v->name : "");
	if (kf_volume_encode(v, sh, err) != 0)
		return -1;
	free(v->block_scale_bias);
	v->block_scale_bias = NULL;
	if (v->band1 != KF_BAND1_UNORM8)
		return 0;
	size_t cells = cell_count(v), n = kf_volume_voxels(v);
	if (cells >= UINT32_MAX)
		return kf_fail(err, KF_ERR_LIMIT, "volume '%s': %zu cells are too many for per-block "
			"encoding", v->name ? v->name : "", cells);
	float *sb = kf_mallocarray(cells, 24 * sizeof *sb);
	uint32_t *owner = sb ? kf_mallocarray(n, sizeof *owner) : NULL;
	uint32_t *root = owner ? kf_mallocarray(cells, sizeof *root) : NULL;
	if (!root) {
		free(sb);
		free(owner);
		return kf_nomem(err, "volume '%s': per-block scale and bias", v->name ? v->name : "");
	}
	/* cells whose blocks share texels (a variable-resolution volume's base cells share one
	 * lattice) form one group with one scale and bias, so a shared texel has one meaning:
	 * union-find over the texels' first owners */
	for (size_t i = 0; i < n; i++)
		owner[i] = UINT32_MAX;
	for (size_t cell = 0; cell < cells; cell++)
		root[cell] = (uint32_t)cell;
	for (size_t cell = 0; cell < cells; cell++) {
		uint32_t e = v->indirection[cell], k = (1u << (e >> 30)) + 1;
		for (uint32_t l = 0; l < k; l++)
			for (uint32_t j = 0; j < k; j++)
				for (uint32_t i = 0; i < k; i++) {
					size_t t = block_texel(v, e, i, j, l);
					if (owner[t] == UINT32_MAX) {
						owner[t] = (uint32_t)cell;
						continue;
					}
					uint32_t a = owner[t], b = (uint32_t)cell;
					while (root[a] != a)
						a = root[a] = root[root[a]];
					while (root[b] != b)
						b = root[b] = root[root[b]];
					if (a != b) /* the lower index is the root: deterministic */
						root[a > b ? a : b] = a < b ? a : b;
				}
	}
	for (size_t cell = 0; cell < cells; cell++) { /* flatten */
		uint32_t a = (uint32_t)cell;
		while (root[a] != a)
			a = root[a];
		root[cell] = a;
	}
	for (int c = 1; c < 4; c++)
		memset(v->tex[c], 0, n * 4);
	/* min/max per group (in its root's slot), then every cell takes its group's */
	for (size_t cell = 0; cell < cells; cell++)
		for (int q = 0; q < 12; q++) {
			sb[cell * 24 + q] = -INFINITY;     /* max while gathering */
			sb[cell * 24 + 12 + q] = INFINITY; /* min */
		}
	for (size_t cell = 0; cell < cells; cell++) {
		uint32_t e = v->indirection[cell], k = (1u << (e >> 30)) + 1;
		float *hi = sb + (size_t)root[cell] * 24, *lo = hi + 12;
		for (uint32_t l = 0; l < k; l++)
			for (uint32_t j = 0; j < k; j++)
				for (uint32_t i = 0; i < k; i++) {
					const float *x = sh + block_texel(v, e, i, j, l) * 16 + 4;
					for (int q = 0; q < 12; q++) {
						lo[q] = fminf(lo[q], x[q]);
						hi[q] = fmaxf(hi[q], x[q]);
					}
				}
	}
	for (size_t cell = 0; cell < cells; cell++)
		if (root[cell] == cell)
			for (int q = 0; q < 12; q++) /* scale = max - min, bias = min */
				sb[cell * 24 + q] -= sb[cell * 24 + 12 + q];
	for (size_t cell = 0; cell < cells; cell++) {
		if (root[cell] != cell)
			memcpy(sb + cell * 24, sb + (size_t)root[cell] * 24, 24 * sizeof *sb);
		uint32_t e = v->indirection[cell], k = (1u << (e >> 30)) + 1;
		const float *scale = sb + cell * 24, *bias = scale + 12;
		for (uint32_t l = 0; l < k; l++)
			for (uint32_t j = 0; j < k; j++)
				for (uint32_t i = 0; i < k; i++) {
					size_t t = block_texel(v, e, i, j, l);
					for (int c = 1; c < 4; c++) {
						uint8_t *q = v->tex[c];
						for (int ch = 0; ch < 4; ch++)
							q[t * 4 + ch] = quantize(sh[t * 16 + c * 4 + ch],
								bias[(c - 1) * 4 + ch], scale[(c - 1) * 4 + ch]);
					}
				}
	}
	free(owner);
	free(root);
	v->block_scale_bias = sb;
	return 0;
}

void kf_volume_decode_block_voxel(const kf_volume *v, uint32_t cell, size_t idx, float out[16])
{
	kf_volume_decode_voxel(v, idx, out);
	if (!v->block_scale_bias)
		return;
	const float *scale = v->block_scale_bias + (size_t)cell * 24, *bias = scale + 12;
	for (int c = 1; c < 4; c++) {
		const uint8_t *q = v->tex[c];
		for (int ch = 0; ch < 4; ch++)
			out[c * 4 + ch] = bias[(c - 1) * 4 + ch] + scale[(c - 1) * 4 + ch] *
				((float)q[idx * 4 + ch] / 255.0f);
	}
}

int kf_volume_stats_compute(const kf_volume *v, const float *sh, kf_volume_stats *out,
	kf_error *err)
{
	static const double dirs[14][3] = {
		{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1},
		{1, 1, 1}, {1, 1, -1}, {1, -1, 1}, {1, -1, -1},
		{-1, 1, 1}, {-1, 1, -1}, {-1, -1, 1}, {-1, -1, -1},
	};
	size_t n = kf_volume_voxels(v);
	memset(out, 0, sizeof *out);
	out->bytes_float = (uint64_t)n * 4 * 16;
	for (int c = 0; c < 4; c++)
		out->bytes_stored += (uint64_t)n * kf_volume_texel_bytes(v, c);
	double sum2 = 0;
	/* layout 1 with per-block scale and bias: each texel's cell (unclaimed texels: none) */
	uint32_t *cell_of = NULL;
	if (v->block_scale_bias) {
		if (!(cell_of = kf_mallocarray(n, sizeof *cell_of)))
			return kf_nomem(err, "volume '%s': statistics", v->name ? v->name : "");
		for (size_t i = 0; i < n; i++)
			cell_of[i] = UINT32_MAX;
		for (size_t cell = 0; cell < cell_count(v); cell++) {
			uint32_t e = v->indirection[cell], k = (1u << (e >> 30)) + 1;
			for (uint32_t l = 0; l < k; l++)
				for (uint32_t j = 0; j < k; j++)
					for (uint32_t i = 0; i < k; i++)
						cell_of[block_texel(v, e, i, j, l)] = (uint32_t)cell;
		}
	}
	size_t counted = 0; /* texels compared: layout 1 leaves atlas texels no block claims */
	for (size_t i = 0; i < n; i++) {
		float d[16];
		if (cell_of && cell_of[i] == UINT32_MAX)
			continue;
		counted++;
		if (cell_of)
			kf_volume_decode_block_voxel(v, cell_of[i], i, d);
		else
			kf_volume_decode_voxel(v, i, d);
		for (int ch = 0; ch < 4; ch++) {
			double a[4], b[4];
			for (int c = 0; c < 4; c++) {
				a[c] = sh[i * 16 + c * 4 + ch];
				b[c] = d[c * 4 + ch];
			}
			for (int k = 0; k < 14; k++) {
				double s = k < 6 ? 1.0 : 1.0 / sqrt(3.0);
				double x = dirs[k][0] * s, y = dirs[k][1] * s, z = dirs[k][2] * s;
				double ea = kf_sh_irradiance(a, x, y, z), eb = kf_sh_irradiance(b, x, y, z);
				double e = fabs(ea - eb);
				out->max_error = fmax(out->max_error, e);
				out->max_irradiance = fmax(out->max_irradiance, fabs(ea));
				sum2 += e * e;
			}
		}
	}
	free(cell_of);
	out->rms_error = counted ? sqrt(sum2 / ((double)counted * 4 * 14)) : 0;
	return 0;
}
