/* sampler.c - volume selection and trilinear filtering of decoded SH textures. */
#include "formats/sampler.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "formats/alloc.h"
#include "formats/compress.h"
#include "formats/shmath.h"

/* Points on a face after a round trip through the inverse transform may land a few ulps
 * outside; a containment test that flickers there would make adjacent boxes leave gaps. */
#define CONTAIN_EPS KF_SAMPLER_EPS

int kf_sampler_add(kf_sampler *s, kf_volume *v, kf_error *err)
{
	kf_mat4 inv;
	if (!kf_mat4_inverse_affine(&v->transform, &inv))
		return kf_fail(err, KF_ERR_TRANSFORM, "volume '%s': box transform is singular",
			v->name ? v->name : "");
	size_t n = kf_volume_voxels(v);
	for (int c = 0; c < 4; c++)
		if (!v->tex[c] || n == 0)
			return kf_fail(err, KF_ERR_INTERNAL, "volume '%s': not encoded",
				v->name ? v->name : "");
	/* each array grows on its own; one that grew and one that did not are both still valid */
	float *dec = kf_mallocarray(n, 16 * sizeof(float));
	kf_volume *nv = dec ? kf_reallocarray(s->volumes, (size_t)s->volume_count + 1, sizeof *nv) : NULL;
	if (nv)
		s->volumes = nv;
	kf_mat4 *ni = nv ? kf_reallocarray(s->world_to_local, (size_t)s->volume_count + 1, sizeof *ni) : NULL;
	if (ni)
		s->world_to_local = ni;
	float **nd = ni ? kf_reallocarray(s->decoded, (size_t)s->volume_count + 1, sizeof *nd) : NULL;
	if (nd)
		s->decoded = nd;
	if (!nd) {
		free(dec);
		return kf_nomem(err, "volume '%s': sampler", v->name ? v->name : "");
	}
	for (size_t i = 0; i < n; i++)
		kf_volume_decode_voxel(v, i, dec + i * 16);
	if (v->layout == 1 && v->block_scale_bias) /* min/max per block: decode block by block */
		for (size_t c = 0; c < (size_t)v->indirection_dims[0] * v->indirection_dims[1] *
			v->indirection_dims[2]; c++) {
			uint32_t e = v->indirection[c], k = (1u << (e >> 30)) + 1;
			for (uint32_t l = 0; l < k; l++)
				for (uint32_t j = 0; j < k; j++)
					for (uint32_t i = 0; i < k; i++) {
						size_t t = ((size_t)(((e >> 20) & 1023u) + l) * v->dims[1] +
							((e >> 10) & 1023u) + j) * v->dims[0] + (e & 1023u) + i;
						kf_volume_decode_block_voxel(v, (uint32_t)c, t, dec + t * 16);
					}
		}
	uint32_t k = s->volume_count++;
	s->volumes[k] = *v;
	s->world_to_local[k] = inv;
	s->decoded[k] = dec;
	memset(v, 0, sizeof *v);
	return 0;
}

int kf_sampler_load(kf_sampler *s, const char *const *paths, uint32_t count, kf_error *err)
{
	memset(s, 0, sizeof *s);
	for (uint32_t i = 0; i < count; i++) {
		kf_volume v;
		if (kf_volume_load(paths[i], &v, err) != 0) {
			kf_sampler_free(s);
			return -1;
		}
		if (kf_sampler_add(s, &v, err) != 0) {
			kf_error_prefix(err, "%s", paths[i]);
			kf_volume_free(&v);
			kf_sampler_free(s);
			return -1;
		}
	}
	return 0;
}

static bool contains(const kf_mat4 *w2l, kf_vec3 q, kf_vec3 *local)
{
	kf_vec3 u = kf_mat4_point(w2l, q);
	*local = u;
	return fabs(u.x) <= 1 + CONTAIN_EPS && fabs(u.y) <= 1 + CONTAIN_EPS &&
		fabs(u.z) <= 1 + CONTAIN_EPS;
}

int32_t kf_sampler_pick(const kf_sampler *s, kf_vec3 q)
{
	int32_t best = KF_SAMPLE_NONE;
	for (uint32_t i = 0; i < s->volume_count; i++) {
		kf_vec3 u;
		if (!contains(&s->world_to_local[i], q, &u))
			continue;
		/* strictly greater: on a tie the earlier volume stays */
		if (best < 0 || s->volumes[i].priority > s->volumes[best].priority)
			best = (int32_t)i;
	}
	return best;
}

/* Layout 1: the cell holding u (clamped into the cells' grid: the box less the inset), then
 * the continuous texel coordinate inside its block, offset + t (k - 1) with t the cell-local
 * position in [0,1]: corner-placed samples, so the 8 texels blended always belong to this one
 * block. */
static void indirect(const kf_volume *v, kf_vec3 u, uint32_t i0[3], uint32_t i1[3], double f[3],
	uint32_t lattice[3], uint32_t *per_cell)
{
	const uint32_t *nc = v->indirection_dims;
	uint32_t ci[3];
	double t[3];
	for (int a = 0; a < 3; a++) {
		/* the box's inset r is in cells of the box's length (len / nc): the grid starts r
		 * of them in and its nc cells span nc - 2r of them */
		double r = v->inset;
		double x = ((kf_v3_get(u, a) + 1) * 0.5 * nc[a] - r) * (nc[a] / (nc[a] - 2 * r));
		x = x < 0 ? 0 : x > nc[a] ? nc[a] : x;
		double fl = floor(x);
		ci[a] = fl >= nc[a] ? nc[a] - 1 : (uint32_t)fl;
		t[a] = x - ci[a];
	}
	uint32_t e = v->indirection[((size_t)ci[2] * nc[1] + ci[1]) * nc[0] + ci[0]];
	uint32_t k = (1u << (e >> 30)) + 1, off[3] = {e & 1023u, (e >> 10) & 1023u, (e >> 20) & 1023u};
	for (int a = 0; a < 3; a++) {
		double x = t[a] * (k - 1), fl = floor(x);
		if (fl > k - 2)
			fl = k - 2;
		i0[a] = off[a] + (uint32_t)fl;
		i1[a] = i0[a] + 1;
		f[a] = x - fl;
		lattice[a] = ci[a] * (k - 1) + (uint32_t)fl;
	}
	*per_cell = k - 1;
}

/* The first of ids (n of them; NULL: kf_sampler_pick over all) whose box contains q */
static int32_t pick_among(const kf_sampler *s, const int32_t *ids, uint32_t n, kf_vec3 q)
{
	if (!ids)
		return kf_sampler_pick(s, q);
	for (uint32_t i = 0; i < n; i++) {
		kf_vec3 u;
		if (ids[i] >= 0 && (uint32_t)ids[i] < s->volume_count && contains(&s->world_to_local[ids[i]], q, &u))
			return ids[i];
	}
	return KF_SAMPLE_NONE;
}

static int32_t sample_core(const kf_sampler *s, const int32_t *ids, uint32_t nids, kf_vec3 p,
	kf_vec3 n, double normal_offset, uint32_t flags, const float sky_rgb[4][3], kf_gi_sample *out)
{
	memset(out, 0, sizeof *out);
	kf_vec3 nn = kf_v3_norm(n);
	if (flags & KF_SAMPLE_CHARACTER)
		normal_offset = 0;
	kf_vec3 q = kf_v3_add(p, kf_v3_scale(nn, normal_offset));
	out->point = q;
	out->volume = pick_among(s, ids, nids, q);
	if (out->volume < 0)
		return KF_SAMPLE_NONE;
	const kf_volume *v = &s->volumes[out->volume];
	const float *d = s->decoded[out->volume];
	kf_vec3 u = kf_mat4_point(&s->world_to_local[out->volume], q);
	out->local = u;
	uint32_t i0[3], i1[3], per_cell = 1;
	double f[3];
	if (v->layout == 1)
		indirect(v, u, i0, i1, f, out->lattice, &per_cell);
	else
	for (int a = 0; a < 3; a++) {
		double x = (kf_v3_get(u, a) + 1) * 0.5 * v->dims[a] - 0.5;
		double hi = (double)v->dims[a] - 1;
		x = x < 0 ? 0 : x > hi ? hi : x;
		double fl = floor(x);
		i0[a] = (uint32_t)fl;
		i1[a] = i0[a] + 1 < v->dims[a] ? i0[a] + 1 : i0[a];
		f[a] = x - fl;
		out->lattice[a] = i0[a];
	}
	for (int a = 0; a < 3; a++) {
		const double *c = &v->transform.m[4 * a];
		uint32_t cells = v->layout == 1 ? v->indirection_dims[a] * per_cell : v->dims[a];
		/* layout 1: the grid is the box less its inset */
		double grid = v->layout == 1 ? 1 - 2.0 * v->inset / v->indirection_dims[a] : 1;
		out->spacing[a] = 2 * sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]) * grid / cells;
	}
	double acc[16] = {0};
	for (int corner = 0; corner < 8; corner++) {
		uint32_t ii = corner & 1 ? i1[0] : i0[0], jj = corner & 2 ? i1[1] : i0[1],
			kk = corner & 4 ? i1[2] : i0[2];
		double w = (corner & 1 ? f[0] : 1 - f[0]) * (corner & 2 ? f[1] : 1 - f[1]) *
			(corner & 4 ? f[2] : 1 - f[2]);
		if (w == 0)
			continue;
		const float *t = d + (((size_t)kk * v->dims[1] + jj) * v->dims[0] + ii) * 16;
		for (int k = 0; k < 16; k++)
			acc[k] += w * t[k];
	}
	for (int k = 0; k < 16; k++)
		out->sh[k] = (float)acc[k];
	/* a zero normal has no surface to integrate over; +Y (up) keeps the numbers defined */
	kf_vec3 en = kf_v3_len(nn) > 0 ? nn : kf_v3(0, 1, 0);
	kf_sh_irradiance_total(out->sh, sky_rgb, en.x, en.y, en.z, out->bounce, &out->sky_vis,
		out->total);
	return out->volume;
}

int32_t kf_sampler_sample(const kf_sampler *s, kf_vec3 p, kf_vec3 n, double normal_offset,
	const float sky_rgb[4][3], kf_gi_sample *out)
{
	return sample_core(s, NULL, 0, p, n, normal_offset, 0, sky_rgb, out);
}

int32_t kf_sampler_sample_among(const kf_sampler *s, const int32_t *ids, uint32_t n, kf_vec3 p,
	kf_vec3 nrm, double normal_offset, uint32_t flags, const float sky_rgb[4][3], kf_gi_sample *out)
{
	return sample_core(s, ids, n, p, nrm, normal_offset, flags, sky_rgb, out);
}

/* Distance from q to volume i's box, measured in world space (0 inside) */
static double box_distance(const kf_sampler *s, uint32_t i, kf_vec3 q)
{
	kf_vec3 u = kf_mat4_point(&s->world_to_local[i], q);
	double c[3];
	for (int a = 0; a < 3; a++) {
		double x = kf_v3_get(u, a);
		c[a] = x < -1 ? -1 : x > 1 ? 1 : x;
	}
	kf_vec3 w = kf_mat4_point(&s->volumes[i].transform, kf_v3(c[0], c[1], c[2]));
	return kf_v3_len(kf_v3_sub(w, q));
}

typedef struct near_item {
	double d;
	int32_t i, prio;
} near_item;

static int cmp_near(const void *a, const void *b)
{
	const near_item *x = a, *y = b;
	if (x->d != y->d)
		return x->d < y->d ? -1 : 1;
	if (x->prio != y->prio)
		return x->prio > y->prio ? -1 : 1;
	return x->i < y->i ? -1 : x->i > y->i;
}

static int cmp_walk(const void *a, const void *b)
{
	const near_item *x = a, *y = b;
	if (x->prio != y->prio)
		return x->prio > y->prio ? -1 : 1;
	return x->i < y->i ? -1 : x->i > y->i;
}

uint32_t kf_sampler_nearest(const kf_sampler *s, kf_vec3 view, uint32_t max, int32_t *out)
{
	enum { CAP = 64 };
	if (max > CAP)
		max = CAP;
	/* the max nearest so far, kept sorted (an engine calls this per frame: no allocation) */
	near_item best[CAP];
	uint32_t n = 0;
	for (uint32_t i = 0; i < s->volume_count && max; i++) {
		near_item it = { box_distance(s, i, view), (int32_t)i, s->volumes[i].priority };
		if (n == max && cmp_near(&it, &best[n - 1]) >= 0)
			continue;
		uint32_t k = n < max ? n++ : n - 1;
		while (k > 0 && cmp_near(&it, &best[k - 1]) < 0) {
			best[k] = best[k - 1];
			k--;
		}
		best[k] = it;
	}
	qsort(best, n, sizeof *best, cmp_walk);
	for (uint32_t k = 0; k < n; k++)
		out[k] = best[k].i;
	return n;
}

void kf_sampler_free(kf_sampler *s)
{
	if (!s)
		return;
	for (uint32_t i = 0; i < s->volume_count; i++) {
		kf_volume_free(&s->volumes[i]);
		free(s->decoded[i]);
	}
	free(s->volumes);
	free(s->world_to_local);
	free(s->decoded);
	memset(s, 0, sizeof *s);
}

void kf_fog_inscatter(const float sh[16], const float sky_rgb[4][3], double out[3])
{
	for (int k = 0; k < 3; k++)
		out[k] = KF_SH_Y0 * sh[k] + (sky_rgb ? KF_SH_Y0 * KF_SH_Y0 * sh[3] * sky_rgb[0][k] : 0.0);
}

void kf_probe_scale(const double gi[3], const float probe_sh[4][3], const double n[3],
	double out[3])
{
	double m[3], e[3];
	for (int k = 0; k < 3; k++) {
		m[k] = KF_SH_A0 * KF_SH_Y0 * probe_sh[0][k];
		e[k] = m[k] + KF_SH_A1 * KF_SH_Y1 * (probe_sh[1][k] * n[1] + probe_sh[2][k] * n[2] +
			probe_sh[3][k] * n[0]);
	}
	double mean = 0.2126 * m[0] + 0.7152 * m[1] + 0.0722 * m[2];
	for (int k = 0; k < 3; k++)
		out[k] = mean > 0 ? gi[k] / fmax(e[k], KF_PROBE_FLOOR * mean) : 1.0;
}
