/* settings.c - see settings.h. */
#include "pipeline/bake/settings.h"

#include <math.h>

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
	const float *lprev1)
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
