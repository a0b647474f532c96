/* settings.c - see settings.h. */
#include "pipeline/bake/settings.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "formats/alloc.h"
#include "formats/manifest.h"
#include "pipeline/bake/lists.h"

int kp_bake_settings(const kp_bake_scene *scene, const double *points, uint32_t point_count,
	const kp_bake_options *opt, double *spacing, uint32_t *rays, uint32_t *resolve_rays,
	uint32_t *bounces, kf_error *err)
{
	const kf_aabb *r = &scene->region;
	if (!(r->lo.x <= r->hi.x && r->lo.y <= r->hi.y && r->lo.z <= r->hi.z) ||
		!isfinite(r->lo.x + r->lo.y + r->lo.z + r->hi.x + r->hi.y + r->hi.z))
		return kf_fail(err, KF_ERR_SCHEMA, "bake region is empty or not finite");
	kf_bake_settings def;
	kf_bake_settings_defaults(&def);
	*spacing = opt->surfel_spacing > 0 ? opt->surfel_spacing : def.surfel_spacing;
	if (!isfinite(*spacing))
		return kf_fail(err, KF_ERR_SCHEMA, "surfel spacing is not finite");
	*rays = opt->rays ? opt->rays : def.rays;
	if (*rays > KP_BAKE_MAX_RAYS)
		return kf_fail(err, KF_ERR_LIMIT, "%u ray directions: at most %u", *rays, KP_BAKE_MAX_RAYS);
	uint64_t rr = opt->resolve_rays ? opt->resolve_rays : (uint64_t)*rays * KP_RESOLVE_RAYS_MUL;
	if (rr > KP_BAKE_MAX_RAYS * (uint64_t)KP_RESOLVE_RAYS_MUL)
		return kf_fail(err, KF_ERR_LIMIT, "%llu final gather directions: at most %u",
			(unsigned long long)rr, KP_BAKE_MAX_RAYS * KP_RESOLVE_RAYS_MUL);
	*resolve_rays = (uint32_t)rr;
	*bounces = opt->bounces == KP_BOUNCES_NONE ? 0 : opt->bounces ? opt->bounces : def.bounces;
	for (uint32_t p = 0; p < point_count; p++)
		if (!isfinite(points[p * 3] + points[p * 3 + 1] + points[p * 3 + 2]))
			return kf_fail(err, KF_ERR_SCHEMA, "bake point %u is not finite", p);
	return 0;
}

void kp_bake_preview(kp_bake_options *o)
{
	kf_bake_settings def;
	kf_bake_settings_defaults(&def);
	uint32_t rays = o->rays ? o->rays : def.rays;
	o->rays = rays < KP_PREVIEW_RAYS ? rays : KP_PREVIEW_RAYS;
	o->resolve_rays = o->rays * KP_RESOLVE_RAYS_MUL;
	if (o->bounces != KP_BOUNCES_NONE) {
		uint32_t b = o->bounces ? o->bounces : def.bounces;
		o->bounces = b < KP_PREVIEW_BOUNCES ? b : KP_PREVIEW_BOUNCES;
	}
	o->surfel_spacing = (o->surfel_spacing > 0 ? o->surfel_spacing : def.surfel_spacing) *
		KP_PREVIEW_SPACING_MUL;
}

void kp_resolve_directions(uint32_t rays, uint32_t resolve_rays, uint64_t seed, double *dirs)
{
	if (resolve_rays <= rays) {
		kp_directions(resolve_rays, seed, dirs);
		return;
	}
	kp_directions(rays, seed, dirs);
	kp_directions(resolve_rays - rays, seed ^ 0x5E7C0FFEE0DDBA11ull, dirs + (size_t)rays * 3);
}

/* The bounces past the last pass, as a geometric tail. After a few passes the change each
 * pass makes, D_k = L_k - L_(k-1), shrinks by a near-constant ratio r per pass (the transport
 * operator's leading eigenvalue, about the scene's mean albedo times how closed it is), so
 * the bounces not run add D_B (r + r^2 + ...) = D_B r / (1 - r). r is measured per channel
 * over the whole cloud, area-weighted, from the last two changes, and capped (at 0.95) so an
 * unsettled ratio cannot blow up. Without it B passes miss a fraction ~r^(B+1) of the light
 * (4 passes in an emissive room of albedo 0.6-0.75: 2.4% too dark). The furnace's closed
 * box is exactly geometric: there the tail is exact. */
void kp_bake_bounce_tail(uint32_t S, const float *area, float *lout, const float *lprev0,
	const float *lprev1, double gain_out[4])
{
	double num[4] = { 0, 0, 0, 0 }, den[4] = { 0, 0, 0, 0 };
	for (uint32_t i = 0; i < S; i++) {
		double a = area[i];
		for (int ch = 0; ch < 4; ch++) {
			double d1 = (double)lout[i * 4 + ch] - lprev0[i * 4 + ch];
			double d0 = (double)lprev0[i * 4 + ch] - lprev1[i * 4 + ch];
			num[ch] += a * d1;
			den[ch] += a * d0;
		}
	}
	double gain[4];
	for (int ch = 0; ch < 4; ch++) {
		double r = den[ch] > 0 ? num[ch] / den[ch] : 0;
		r = r < 0 ? 0 : r > 0.95 ? 0.95 : r;
		gain[ch] = r / (1 - r);
		if (gain_out)
			gain_out[ch] = gain[ch];
	}
	for (uint32_t i = 0; i < S; i++)
		for (int ch = 0; ch < 4; ch++) {
			float *lo = lout + i * 4 + ch;
			double d1 = (double)*lo - lprev0[i * 4 + ch];
			/* a surfel the last pass darkened (noise) gets no tail rather than less light */
			if (d1 > 0)
				*lo = (float)(*lo + gain[ch] * d1);
		}
}

/* ---- a final gather that stops ---- */

static uint32_t round_step(uint32_t rays)
{
	uint32_t s = rays / KP_GATHER_ROUND_DIV;
	return s > KP_GATHER_ROUND_MIN ? s : KP_GATHER_ROUND_MIN;
}

bool kp_gather_rounds_apply(uint32_t rays, uint32_t resolve_rays, double target)
{
	return target > 0 && resolve_rays > rays && (resolve_rays - rays) / round_step(rays) >= 2;
}

/* The residues of the later rounds among `rounds`, in order: bit-reversed, so the first 2^j
 * rounds together are every (rounds / 2^j)-th direction of the set, spread over all of it. */
static void round_residues(uint32_t rounds, uint32_t *out)
{
	uint32_t bits = 0;
	while ((1u << bits) < rounds)
		bits++;
	for (uint32_t v = 0, n = 0; n < rounds; v++) {
		uint32_t r = 0;
		for (uint32_t b = 0; b < bits; b++)
			r |= ((v >> b) & 1u) << (bits - 1 - b);
		if (r < rounds)
			out[n++] = r;
	}
}

int kp_gather_rounds_init(kp_gather_rounds *r, uint32_t point_count, uint32_t rays,
	uint32_t resolve_rays, double target, const uint8_t *skip, kf_error *err)
{
	memset(r, 0, sizeof *r);
	r->points = point_count;
	r->rays = rays;
	r->max_dirs = resolve_rays;
	r->rounds = (resolve_rays - rays) / round_step(rays);
	r->step = (resolve_rays - rays) / r->rounds;
	r->target = target;
	r->skip = skip;
	r->error = INFINITY;
	size_t n = (size_t)(point_count ? point_count : 1) * 4;
	r->last = kf_calloc(n, sizeof *r->last);
	r->sum = kf_calloc(n, sizeof *r->sum);
	r->residue = kf_calloc((size_t)r->rounds + 1, sizeof *r->residue);
	if (r->residue)
		round_residues(r->rounds, r->residue);
	if (!r->last || !r->sum || !r->residue) {
		kp_gather_rounds_free(r);
		return kf_nomem(err, "the final gather's rounds (%u points)", point_count);
	}
	return 0;
}

uint32_t kp_gather_rounds_next(const kp_gather_rounds *r)
{
	if (r->dirs_done == 0)
		return r->rays;
	uint32_t m = r->max_dirs - r->rays, res = r->residue[r->later];
	return m / r->rounds + (res < m % r->rounds ? 1 : 0);
}

int kp_gather_rounds_directions(const kp_gather_rounds *r, uint64_t seed, double *dirs, kf_error *err)
{
	/* kp_resolve_directions' set, its extra part dealt into the rounds: every round-th
	 * direction from the round's residue on */
	kp_resolve_directions(r->rays, r->max_dirs, seed, dirs);
	uint32_t m = r->max_dirs - r->rays;
	double *extra = kf_mallocarray(3 * (size_t)m, sizeof *extra);
	if (!extra)
		return kf_nomem(err, "%u final gather directions", m);
	memcpy(extra, dirs + (size_t)r->rays * 3, sizeof *extra * 3 * (size_t)m);
	double *o = dirs + (size_t)r->rays * 3;
	for (uint32_t k = 0; k < r->rounds; k++)
		for (uint32_t i = r->residue[k]; i < m; i += r->rounds, o += 3)
			memcpy(o, extra + (size_t)i * 3, sizeof *o * 3);
	free(extra);
	return 0;
}

bool kp_gather_rounds_end(kp_gather_rounds *r, uint32_t n, const double *band0, size_t stride)
{
	bool later = r->dirs_done >= r->rays;
	r->dirs_done += n;
	if (!later) { /* round 0: where the later rounds' sums start */
		for (uint32_t p = 0; p < r->points; p++)
			memcpy(r->last + (size_t)p * 4, band0 + (size_t)p * stride, 4 * sizeof(double));
		return r->dirs_done >= r->max_dirs;
	}
	r->later++;
	/* at 2^j later rounds (bit-reversed residues: the first 2^(j-1) and the next 2^(j-1) are
	 * two equally stratified halves of them), the error of the later directions' mean is about
	 * half the difference of the halves' means; spread over every direction gathered */
	bool check = (r->later & (r->later - 1)) == 0 && r->later >= 2;
	if (check) {
		uint32_t L = r->dirs_done - r->rays, na = r->half_dirs[0], nb = L - na;
		double var = 0, sq = 0;
		for (uint32_t p = 0; p < r->points; p++) {
			const double *b = band0 + (size_t)p * stride;
			const double *z = r->last + (size_t)p * 4;
			double *snap = r->sum + (size_t)p * 4; /* the later sums at the last check */
			bool count = !r->skip || !r->skip[p];
			for (int c = 0; c < 4; c++) {
				double all = b[c] - z[c];
				double d = 0.5 * (snap[c] / na - (all - snap[c]) / nb);
				double m = b[c] / r->dirs_done;
				if (count) {
					var += d * d * ((double)L / r->dirs_done);
					sq += m * m;
				}
				snap[c] = all;
			}
		}
		r->error = sq > 0 ? sqrt(var / sq) : 0;
		r->half_dirs[0] = L;
	} else if (r->later == 1) {
		for (uint32_t p = 0; p < r->points; p++)
			for (int c = 0; c < 4; c++)
				r->sum[(size_t)p * 4 + c] = band0[(size_t)p * stride + c] - r->last[(size_t)p * 4 + c];
		r->half_dirs[0] = n;
	}
	return r->dirs_done >= r->max_dirs || (check && r->error <= r->target);
}

void kp_gather_rounds_free(kp_gather_rounds *r)
{
	free(r->last);
	free(r->sum);
	free(r->residue);
	r->last = r->sum = NULL;
	r->residue = NULL;
}
