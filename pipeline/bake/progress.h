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
 * the bake), the later bounce passes reuse them (0.5% to 0.7% of the first's time per
 * direction on the sample world's four volumes), and the resolve gathers at the points along
 * resolve_rays directions: the first `rays` of them are the bounce directions, whose links it
 * reuses (priced as a later bounce), the rest build lists of the point texels alone (16% to 29%
 * of the first pass's time per direction there). Each stage's cost per direction is
 * measured while it runs (from the report that ended the stage before it, so the first batch
 * of directions counts); a stage not reached yet is priced from the measured first pass by
 * those ratios (KP_ETA_REUSE, KP_ETA_RESOLVE), then by its own rate once it starts. Times
 * are passed in (now, seconds), so the estimate is a pure function of the progress reports
 * and their times: tests drive it without a clock. */
#define KP_ETA_REUSE 0.007
#define KP_ETA_RESOLVE 0.2

typedef struct kp_bake_eta {
	uint32_t bounces;
	double rays, resolve_rays;  /* directions of a bounce pass and of the final gather */
	double start;               /* when the bake started */
	double last;                /* when the last report came (a stage ends at its last) */
	char stage[32];             /* the stage being timed, and since when */
	double stage_start;
	double split_t, split_done; /* resolve: the last report within its first `rays`
	                               directions (the reused ones), and how many it had done */
	double c_list, c_reuse;     /* measured seconds per direction, 0 = not yet: bounce 1, */
	double c_rreuse, c_resolve; /* later bounces, the resolve's reused directions, its own */
} kp_bake_eta;

static inline void kp_bake_eta_init(kp_bake_eta *e, uint32_t bounces, uint32_t rays,
	uint32_t resolve_rays, double now)
{
	memset(e, 0, sizeof *e);
	e->bounces = bounces;
	e->rays = rays;
	e->resolve_rays = resolve_rays;
	e->start = e->stage_start = e->last = now;
}

/* The resolve's directions that reuse the bounce passes' links: none without a bounce pass. */
static inline double kp_bake_eta_reused(const kp_bake_eta *e)
{
	if (e->bounces == 0)
		return 0;
	return e->resolve_rays < e->rays ? e->resolve_rays : e->rays;
}

/* Takes a progress report (stage, done of total at time now) and returns the seconds left,
 * or -1 while there is nothing to calibrate on (before the first bounce pass has done a
 * direction; without bounces, before the resolve's first lists); *fraction (may be NULL) gets
 * the part done by time, 0..1 (0 when unknown). */
static inline double kp_bake_eta_update(kp_bake_eta *e, const char *stage, uint64_t done,
	uint64_t total, double now, double *fraction)
{
	if (strncmp(e->stage, stage, sizeof e->stage - 1) != 0) {
		snprintf(e->stage, sizeof e->stage, "%s", stage);
		/* the stage began when the one before it ended: at the last report (a backend need
		 * not report 0 of a stage before its first batch) */
		e->stage_start = e->last;
		e->split_t = e->last;
		e->split_done = 0;
	}
	e->last = now;
	unsigned k = 0;
	bool bounce = sscanf(stage, "bounce %u", &k) == 1 && k >= 1;
	bool resolve = strcmp(stage, "resolve") == 0;
	if (resolve && total)
		e->resolve_rays = (double)total;
	double reused = kp_bake_eta_reused(e), d = (double)done;
	if (done && bounce)
		*(k == 1 ? &e->c_list : &e->c_reuse) = (now - e->stage_start) / d;
	else if (done && resolve && d <= reused) {
		e->c_rreuse = (now - e->stage_start) / d;
		e->split_t = now;
		e->split_done = d;
	} else if (resolve && d > e->split_done)
		e->c_resolve = (now - e->split_t) / (d - e->split_done);
	if (fraction)
		*fraction = 0;
	if (!bounce && !resolve)
		return -1;
	/* prices per direction, -1 when unknown */
	double list = e->c_list > 0 ? e->c_list : -1;
	double reuse = e->c_reuse > 0 ? e->c_reuse : list > 0 ? KP_ETA_REUSE * list : -1;
	double rreuse = e->c_rreuse > 0 ? e->c_rreuse : reuse;
	double res = e->c_resolve > 0 ? e->c_resolve : list > 0 ? KP_ETA_RESOLVE * list : -1;
	/* directions left of each kind */
	double left_here = total > done ? (double)(total - done) : 0;
	double n_list = 0, n_reuse = 0, n_rreuse = reused, n_res = e->resolve_rays - reused;
	double later = e->bounces > k ? (double)(e->bounces - k) * e->rays : 0;
	if (bounce && k == 1) {
		n_list = left_here;
		n_reuse = later;
	} else if (bounce)
		n_reuse = left_here + later;
	else if (d <= reused) {
		n_rreuse = reused - d;
	} else {
		n_rreuse = 0;
		n_res = left_here;
	}
	if (n_res < 0)
		n_res = 0;
	if ((n_list > 0 && list < 0) || (n_reuse > 0 && reuse < 0) || (n_rreuse > 0 && rreuse < 0) ||
		(n_res > 0 && res < 0))
		return -1;
	double left = n_list * (list > 0 ? list : 0) + n_reuse * (reuse > 0 ? reuse : 0) +
		n_rreuse * (rreuse > 0 ? rreuse : 0) + n_res * (res > 0 ? res : 0);
	double spent = now - e->start;
	if (fraction && spent + left > 0)
		*fraction = spent / (spent + left);
	return left;
}

#endif
