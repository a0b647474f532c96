/* progress.h - how far a bake is, from the stage names the backends report (pipeline/bake/bake.h's
 * progress callback): "surfels" and "direct" (short), then "bounce 1" .. "bounce B" and
 * "resolve", each a pass over ray directions. */
#ifndef KILN_PROGRESS_H
#define KILN_PROGRESS_H

#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

/* A stage-aware estimate of the time a bake has left, calibrated as it runs. The stages do
 * not cost alike: the first bounce pass builds every direction's lists and links (the bulk of
 * the bake), the later bounce passes reuse them (about 1% of the first's time per direction on
 * the sample interior), and the resolve's final gather (resolve_rays directions) builds lists
 * for the points only (about 20% of the first pass's time per direction there). Each stage's
 * cost per direction is measured while it runs; a stage not reached yet is priced from the
 * measured first pass by those ratios (KP_ETA_REUSE, KP_ETA_RESOLVE), then by its own rate
 * once it starts. Times are passed in (now, seconds), so the estimate is a pure function of
 * the progress reports and their times: tests drive it without a clock. */
#define KP_ETA_REUSE 0.01
#define KP_ETA_RESOLVE 0.2

typedef struct kp_bake_eta {
	uint32_t bounces;
	double rays, resolve_rays;  /* directions of a bounce pass and of the final gather */
	double start;               /* when the bake started */
	char stage[32];             /* the stage being timed, and since when */
	double stage_start;
	double c_list, c_reuse, c_resolve; /* measured seconds per direction, 0 = not yet */
} kp_bake_eta;

static inline void kp_bake_eta_init(kp_bake_eta *e, uint32_t bounces, uint32_t rays,
	uint32_t resolve_rays, double now)
{
	memset(e, 0, sizeof *e);
	e->bounces = bounces;
	e->rays = rays;
	e->resolve_rays = resolve_rays;
	e->start = e->stage_start = now;
}

/* Takes a progress report (stage, done of total at time now) and returns the seconds left,
 * or -1 while there is nothing to calibrate on (before the first bounce pass has done a
 * direction); *fraction (may be NULL) gets the part done by time, 0..1 (0 when unknown). */
static inline double kp_bake_eta_update(kp_bake_eta *e, const char *stage, uint64_t done,
	uint64_t total, double now, double *fraction)
{
	if (strncmp(e->stage, stage, sizeof e->stage - 1) != 0) {
		snprintf(e->stage, sizeof e->stage, "%s", stage);
		e->stage_start = now;
	}
	unsigned k = 0;
	bool bounce = sscanf(stage, "bounce %u", &k) == 1 && k >= 1;
	bool resolve = strcmp(stage, "resolve") == 0;
	if (resolve && total)
		e->resolve_rays = (double)total;
	double rate = done ? (now - e->stage_start) / (double)done : 0;
	if (bounce && k == 1 && done)
		e->c_list = rate;
	else if (bounce && k > 1 && done)
		e->c_reuse = rate;
	else if (resolve && done)
		e->c_resolve = rate;
	if (fraction)
		*fraction = 0;
	bool known = (bounce && k == 1 && e->c_list > 0) ||
		(bounce && k > 1 && (e->c_reuse > 0 || e->c_list > 0)) ||
		(resolve && (e->c_resolve > 0 || e->c_list > 0));
	if (!known)
		return -1;
	double reuse = e->c_reuse > 0 ? e->c_reuse : KP_ETA_REUSE * e->c_list;
	double res = e->c_resolve > 0 ? e->c_resolve : KP_ETA_RESOLVE * e->c_list;
	double left_here = total > done ? (double)(total - done) : 0, left;
	if (bounce && k == 1)
		left = left_here * e->c_list + (double)(e->bounces > 1 ? e->bounces - 1 : 0) * e->rays * reuse +
			e->resolve_rays * res;
	else if (bounce)
		left = left_here * reuse + (double)(e->bounces > k ? e->bounces - k : 0) * e->rays * reuse +
			e->resolve_rays * res;
	else
		left = left_here * res;
	double spent = now - e->start;
	if (fraction && spent + left > 0)
		*fraction = spent / (spent + left);
	return left;
}

#endif
