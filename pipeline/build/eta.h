/* eta.h - the whole build's time left: the volumes baking now, by their own stage-aware
 * estimates (pipeline/bake/progress.h, kp_bake_eta), and the volumes still queued, priced by
 * an estimate of their bake's cost made before they start (kp_build_eta_cost, from
 * pipeline/volume/estimate.h's surfels and samples and the bake's directions) at a rate in
 * seconds per unit of cost measured from the bakes of this build.
 *
 * The rate is the time the build's bakes have spent over the cost they have done: a finished
 * bake counts its seconds and its whole cost, a running one the seconds it has run and its cost
 * times the fraction its own estimate says is done. Before any bake has reported a fraction
 * (or finished) the rate is a stated prior (KP_ETA_PRIOR, per thread of a bake). Cached and
 * failed volumes do not count towards it. The queued volumes are then laid out as the
 * scheduler runs them: `jobs` at a time, in priority order, each starting on the first slot
 * that frees once the volumes it blends with have finished, a later ready volume going first
 * when an earlier one waits (as build.c's next_ready does). The build's time left is when the
 * last of them ends.
 *
 * Everything is a pure function of what it is told and the times passed in (now, seconds):
 * no clock, so tests drive it with synthetic report sequences. Not thread-safe: build.c calls
 * it under the build's mutex, with the events. */
#ifndef KILN_BUILD_ETA_H
#define KILN_BUILD_ETA_H

#include <stdbool.h>
#include <stdint.h>

#include "formats/error.h"

/* The cost model (units: one list element in one bounce-1 direction).
 *
 * A bake's cost is L x D. L is what one bounce-1 direction sorts into lists: the surfels,
 * KP_ETA_CUT times the estimate (cells cut by triangle edges and the coarser surfels around the
 * region make the real count larger: 1.57, 1.73, 1.89 and 2.57 times on the sample world), and
 * two texels per sample. D is the bake in bounce-1 directions, by progress.h's ratios:
 * KP_ETA_SETUP for the rest (gathering, surfels, direct light, blending and writing: 18 to
 * 26 directions' worth on the sample world), rays for bounce 1, KP_ETA_REUSE x rays for each
 * later bounce and for the resolve's first `rays` directions, KP_ETA_RESOLVE for each of its
 * other directions (all of them without bounces).
 *
 * KP_ETA_PRIOR: seconds per unit on one thread before anything is measured: 5e-7, the sample
 * world's bakes on this project's 2-core reference machine (2.3e-7 to 3.6e-7 s with 2 threads). */
#define KP_ETA_CUT 1.7
#define KP_ETA_SETUP 20.0
#define KP_ETA_PRIOR 5e-7

/* The cost of a bake of `surfels` estimated surfels and `samples` samples with these
 * directions and bounces (0 bounces: none). */
double kp_build_eta_cost(double surfels, double samples, uint32_t rays, uint32_t bounces,
	uint32_t resolve_rays);

typedef enum kp_eta_state {
	KP_ETA_QUEUED,
	KP_ETA_RUNNING,
	KP_ETA_DONE,     /* baked, cached or failed */
	KP_ETA_DROPPED   /* will not run: the build stops after a failure without -k */
} kp_eta_state;

typedef struct kp_eta_target {
	double cost;
	uint32_t dep0, ndep;   /* its dependencies: kp_build_eta.deps[dep0 .. dep0 + ndep) */
	kp_eta_state state;
	double start;          /* running: when it started */
	bool known;            /* running: its own estimate has reported (left >= 0) */
	double at, left, fraction; /* that estimate's last report: when, seconds left, done */
} kp_eta_target;

typedef struct kp_build_eta {
	uint32_t n, jobs;
	double prior;          /* seconds per unit until something is measured */
	kp_eta_target *t;      /* in the scheduler's order (priority descending) */
	uint32_t *deps;        /* target indices, each lower than its dependent's */
	double done_seconds, done_cost; /* the finished bakes */
	double *finish, *slots; /* scratch for kp_build_eta_left: n and jobs */
	bool *placed;
	uint32_t *next;
} kp_build_eta;

/* n targets in the scheduler's order, with costs (n of them) and dependencies: target i
 * waits for deps[dep_start[i] .. dep_start[i + 1]), indices below i (dep_start: n + 1 entries,
 * or NULL with deps NULL for none); jobs at a time; prior: seconds per unit before anything is
 * measured (KP_ETA_PRIOR over the threads each bake gets). 0, or -1 with err when out of
 * memory. */
int kp_build_eta_init(kp_build_eta *e, uint32_t n, uint32_t jobs, double prior, const double *cost,
	const uint32_t *dep_start, const uint32_t *deps, kf_error *err);
void kp_build_eta_free(kp_build_eta *e);

/* What the build reports: target i started baking; its own estimate said `left` seconds
 * left (< 0: not known yet) and `fraction` done at time now; it finished after `seconds`,
 * baked (counts towards the rate) or not (cached, failed). */
void kp_build_eta_started(kp_build_eta *e, uint32_t i, double now);
void kp_build_eta_progress(kp_build_eta *e, uint32_t i, double left, double fraction, double now);
void kp_build_eta_finished(kp_build_eta *e, uint32_t i, double seconds, bool baked);
/* Every queued target will not run (a failure without -k stops the build). */
void kp_build_eta_drop_queued(kp_build_eta *e);

/* Seconds per unit of cost: measured, or the prior; *measured (may be NULL) says which. */
double kp_build_eta_rate(const kp_build_eta *e, bool *measured);

/* The whole build's seconds left at time now (>= 0). */
double kp_build_eta_left(kp_build_eta *e, double now);

#endif
