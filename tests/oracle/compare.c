/* compare.c - the oracle metric (compare.h). */
#include "compare.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "formats/sampler.h"
#include "pipeline/volume/validity.h"

const char *const kp_compare_label[KP_CMP_COUNT] = {"RGB band 0", "RGB band 1", "A band 0", "A band 1"};

void kp_compare_sh(const float *kiln, const float *ora, const float *se, uint32_t n, kp_compare *out)
{
	double err2[KP_CMP_COUNT] = {0}, ref2[KP_CMP_COUNT] = {0}, noise2[KP_CMP_COUNT] = {0};
	for (uint32_t p = 0; p < n; p++)
		for (int coef = 0; coef < 4; coef++)
			for (int ch = 0; ch < 4; ch++) {
				uint64_t i = (uint64_t)p * 16 + (uint64_t)coef * 4 + (uint64_t)ch;
				int k = (ch == 3 ? KP_CMP_A0 : KP_CMP_RGB0) + (coef > 0);
				double d = (double)kiln[i] - ora[i];
				err2[k] += d * d;
				ref2[k] += (double)ora[i] * ora[i];
				if (se)
					noise2[k] += (double)se[i] * se[i];
			}
	for (int k = 0; k < KP_CMP_COUNT; k++) {
		out->rel[k] = ref2[k] > 0 ? sqrt(err2[k] / ref2[k]) : INFINITY;
		out->noise[k] = ref2[k] > 0 ? sqrt(noise2[k] / ref2[k]) : INFINITY;
	}
}

/* Squared distance from p to triangle t (Ericson's closest point on a triangle). */
double kp_point_tri_dist2(const kp_bake_tri *t, const double p[3])
{
	double a[3], b[3], c[3];
	for (int k = 0; k < 3; k++) {
		a[k] = t->p[0][k];
		b[k] = t->p[1][k];
		c[k] = t->p[2][k];
	}
#define SUB(r, x, y) double r[3] = {x[0] - y[0], x[1] - y[1], x[2] - y[2]}
#define DOT(x, y) (x[0] * y[0] + x[1] * y[1] + x[2] * y[2])
	SUB(ab, b, a); SUB(ac, c, a); SUB(ap, p, a);
	double d1 = DOT(ab, ap), d2 = DOT(ac, ap), q[3];
	if (d1 <= 0 && d2 <= 0) { q[0] = a[0]; q[1] = a[1]; q[2] = a[2]; goto out; }
	SUB(bp, p, b);
	double d3 = DOT(ab, bp), d4 = DOT(ac, bp);
	if (d3 >= 0 && d4 <= d3) { q[0] = b[0]; q[1] = b[1]; q[2] = b[2]; goto out; }
	double vc = d1 * d4 - d3 * d2;
	if (vc <= 0 && d1 >= 0 && d3 <= 0) {
		double v = d1 / (d1 - d3);
		for (int k = 0; k < 3; k++) q[k] = a[k] + v * ab[k];
		goto out;
	}
	SUB(cp, p, c);
	double d5 = DOT(ab, cp), d6 = DOT(ac, cp);
	if (d6 >= 0 && d5 <= d6) { q[0] = c[0]; q[1] = c[1]; q[2] = c[2]; goto out; }
	double vb = d5 * d2 - d1 * d6;
	if (vb <= 0 && d2 >= 0 && d6 <= 0) {
		double w = d2 / (d2 - d6);
		for (int k = 0; k < 3; k++) q[k] = a[k] + w * ac[k];
		goto out;
	}
	double va = d3 * d6 - d5 * d4;
	if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
		double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
		for (int k = 0; k < 3; k++) q[k] = b[k] + w * (c[k] - b[k]);
		goto out;
	}
	{
		double den = 1.0 / (va + vb + vc), v = vb * den, w = vc * den;
		for (int k = 0; k < 3; k++) q[k] = a[k] + ab[k] * v + ac[k] * w;
	}
out:;
	double dx = p[0] - q[0], dy = p[1] - q[1], dz = p[2] - q[2];
	return dx * dx + dy * dy + dz * dz;
#undef SUB
#undef DOT
}


uint32_t kp_pick_probes(const kp_bake_scene *s, const double *points, uint32_t total, uint32_t max,
	double min_dist, double *out, uint32_t *index_out)
{
	/* the candidates outside geometry, in order, then the stride walk over those */
	uint8_t *inside = malloc(total ? total : 1);
	uint32_t *open = malloc(sizeof *open * (total ? total : 1));
	kf_error err = {0};
	uint32_t n = 0, m = 0;
	if (inside && open && kp_validity_mark(s, points, total, NULL, inside, NULL, &err) == 0)
		for (uint32_t i = 0; i < total; i++)
			if (!inside[i])
				open[m++] = i;
	free(inside);
	uint32_t stride = m && 7919 % m ? 7919 % m : 1;
	for (uint32_t k = 0, i = 0; k < m && n < max; k++, i = (i + stride) % m) {
		const double *p = points + 3 * (size_t)open[i];
		bool ok = true;
		for (uint32_t t = 0; t < s->tri_count && ok; t++)
			ok = kp_point_tri_dist2(&s->tris[t], p) >= min_dist * min_dist;
		if (ok) {
			memcpy(out + 3 * (size_t)n, p, 3 * sizeof(double));
			if (index_out)
				index_out[n] = open[i];
			n++;
		}
	}
	free(open);
	return n;
}

void kp_box_r3_points(const kf_mat4 *box, uint32_t n, double *out)
{
	const double g = 1.22074408460575947536; /* the plastic number: R3's powers */
	for (uint32_t i = 0; i < n; i++) {
		double u[3] = {fmod(0.5 + (i + 1) / g, 1), fmod(0.5 + (i + 1) / (g * g), 1),
			fmod(0.5 + (i + 1) / (g * g * g), 1)};
		kf_vec3 p = kf_mat4_point(box, kf_v3(2 * u[0] - 1, 2 * u[1] - 1, 2 * u[2] - 1));
		out[3 * i] = p.x;
		out[3 * i + 1] = p.y;
		out[3 * i + 2] = p.z;
	}
}

int kp_sample_runtime(kf_volume *vol, const double *points, uint32_t n, float *sh, kf_error *err)
{
	kf_sampler s;
	memset(&s, 0, sizeof s);
	if (kf_sampler_add(&s, vol, err) != 0)
		return -1;
	for (uint32_t p = 0; p < n; p++) {
		kf_gi_sample gs;
		kf_sampler_sample(&s, kf_v3(points[3 * p], points[3 * p + 1], points[3 * p + 2]), kf_v3(0, 0, 0), 0,
			NULL, &gs);
		memcpy(sh + 16 * (size_t)p, gs.sh, sizeof gs.sh);
	}
	kf_sampler_free(&s);
	return 0;
}

void kp_compare_bands(const float *kiln, const float *ora, uint32_t n, double out[2])
{
	double e[2] = {0, 0}, r[2] = {0, 0};
	for (uint32_t p = 0; p < n; p++)
		for (int c = 0; c < 16; c++) {
			int band = c >= 4;
			double d = (double)kiln[(size_t)p * 16 + (size_t)c] - ora[(size_t)p * 16 + (size_t)c];
			e[band] += d * d;
			r[band] += (double)ora[(size_t)p * 16 + (size_t)c] * ora[(size_t)p * 16 + (size_t)c];
		}
	for (int b = 0; b < 2; b++)
		out[b] = r[b] > 0 ? sqrt(e[b] / r[b]) : 0;
}
