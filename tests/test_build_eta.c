/* test_build_eta.c - the time-left estimates with synthetic report sequences whose right answers
 * are worked by hand in the comments: one bake's (pipeline/bake/progress.h, kp_bake_eta: the
 * first batch of a stage, the resolve's reused and own directions) and the whole build's
 * (pipeline/build/eta.h: the cost model, the prior, the rate measured from finished and running
 * bakes, -j slots, dependencies, a later ready volume going first, dropped and cached volumes),
 * and a replay of a four-volume build like the sample world's through both, checked against
 * the time it really had left. No clock: every time is passed in. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "pipeline/bake/progress.h"
#include "pipeline/build/eta.h"
#include "test.h"

/* One bake: 2 bounces of 64 directions, a resolve of 192 (the first 64 reuse the bounce links).
 * The backend reports after each batch of 32 and never 0 of a stage, so a stage's first batch
 * is timed from the report that ended the stage before it. */
static void bake_eta_stages(void)
{
	kp_bake_eta e;
	double f;
	kp_bake_eta_init(&e, 2, 64, 192, 0);
	CHECK(kp_bake_eta_update(&e, "surfels", 1, 1, 0.5, &f) < 0 && f == 0);
	CHECK(kp_bake_eta_update(&e, "direct", 1, 1, 1.0, &f) < 0);
	/* bounce 1: 32 directions in 0.32 s after direct ended at 1.0: 0.01 s each. Left: 32 x 0.01
	 * (bounce 1) + 64 x 0.00007 (bounce 2: KP_ETA_REUSE 0.007 x 0.01) + 64 x 0.00007 (the
	 * resolve's reused directions, priced as bounce 2) + 128 x 0.002 (its own: KP_ETA_RESOLVE
	 * 0.2 x 0.01) = 0.32 + 0.00448 + 0.00448 + 0.256 = 0.58496; done by time
	 * 1.32 / (1.32 + 0.58496) */
	CHECK(KP_ETA_REUSE == 0.007 && KP_ETA_RESOLVE == 0.2); /* the priors the sums below use */
	double l = kp_bake_eta_update(&e, "bounce 1", 32, 64, 1.32, &f);
	CHECK_NEAR(l, 0.58496, 1e-9);
	CHECK_NEAR(f, 1.32 / (1.32 + 0.58496), 1e-9);
	kp_bake_eta_update(&e, "bounce 1", 64, 64, 1.64, NULL);
	/* bounce 2: 0.0002 s a direction (measured, twice the prior): 32 x 0.0002 + the reused 64
	 * at the same + 128 x 0.002 = 0.0064 + 0.0128 + 0.256 */
	l = kp_bake_eta_update(&e, "bounce 2", 32, 64, 1.6464, NULL);
	CHECK_NEAR(l, 0.2752, 1e-9);
	kp_bake_eta_update(&e, "bounce 2", 64, 64, 1.6528, NULL);
	/* the reused 64 at 0.0003: what is left is the resolve's own 128 at the prior, 0.256 */
	l = kp_bake_eta_update(&e, "resolve", 64, 192, 1.6528 + 64 * 0.0003, NULL);
	CHECK_NEAR(l, 0.256, 1e-9);
	/* its own directions measured from where the reused ones ended: 64 in 0.192 s, 0.003
	 * each (1.5 x the prior), 64 left */
	l = kp_bake_eta_update(&e, "resolve", 128, 192, 1.672 + 64 * 0.003, &f);
	CHECK_NEAR(l, 64 * 0.003, 1e-9);
	CHECK(kp_bake_eta_update(&e, "resolve", 192, 192, 2.056, &f) == 0 && f == 1);
	/* no bounces: the resolve builds lists from its first direction, and nothing calibrates
	 * it before then */
	kp_bake_eta_init(&e, 0, 64, 128, 0);
	CHECK(kp_bake_eta_update(&e, "direct", 1, 1, 1, NULL) < 0);
	l = kp_bake_eta_update(&e, "resolve", 32, 128, 1.64, NULL);
	CHECK_NEAR(l, 96 * 0.02, 1e-9);
}

/* The cost model, by hand: 1000 estimated surfels and 100 samples are 1.7 x 1000 + 2 x 100 =
 * 1900 list elements a direction; 64 rays, 3 bounces, 128 resolve directions are 20 (setup) +
 * 64 + 0.007 x 64 x 2 + 0.007 x 64 (reused) + 0.2 x 64 (own) = 98.144 bounce-1 directions. */
static void cost_model(void)
{
	CHECK(KP_ETA_CUT == 1.7 && KP_ETA_SETUP == 20.0);
	CHECK_NEAR(kp_build_eta_cost(1000, 100, 64, 3, 128), 1900 * 98.144, 1e-6);
	/* no bounces: the setup and every resolve direction at 0.2 */
	CHECK_NEAR(kp_build_eta_cost(1000, 100, 64, 0, 128), 1900 * (20 + 0.2 * 128), 1e-6);
	/* fewer resolve directions than rays: all of them reused */
	CHECK_NEAR(kp_build_eta_cost(0, 50, 64, 1, 32), 100 * (20 + 64 + 0.007 * 32), 1e-9);
	/* the cost grows with each of voxels, surfels and directions */
	double c = kp_build_eta_cost(1000, 100, 64, 3, 128);
	CHECK(kp_build_eta_cost(2000, 100, 64, 3, 128) > c && kp_build_eta_cost(1000, 200, 64, 3, 128) > c &&
		kp_build_eta_cost(1000, 100, 128, 3, 128) > c && kp_build_eta_cost(1000, 100, 64, 3, 256) > c);
}

static void build_eta_basics(void)
{
	kp_build_eta e;
	double cost[3] = {100, 200, 300};
	bool measured;
	/* nothing run yet: the prior, 0.01 s a unit: 6 s one at a time */
	REQUIRE(kp_build_eta_init(&e, 3, 1, 0.01, cost, NULL, NULL, NULL) == 0);
	CHECK_NEAR(kp_build_eta_rate(&e, &measured), 0.01, 1e-15);
	CHECK(!measured);
	CHECK_NEAR(kp_build_eta_left(&e, 0), 6, 1e-9);
	kp_build_eta_free(&e);
	/* two at a time: 1 s and 2 s side by side, the 3 s one on the first slot to free (at 1):
	 * done at 4 */
	REQUIRE(kp_build_eta_init(&e, 3, 2, 0.01, cost, NULL, NULL, NULL) == 0);
	CHECK_NEAR(kp_build_eta_left(&e, 0), 4, 1e-9);
	kp_build_eta_free(&e);

	/* one bake finished: 3 s for 100 units is 0.03 a unit; the two queued 500 units take 15 s */
	REQUIRE(kp_build_eta_init(&e, 3, 1, 0.01, cost, NULL, NULL, NULL) == 0);
	kp_build_eta_started(&e, 0, 0);
	kp_build_eta_finished(&e, 0, 3, true);
	CHECK_NEAR(kp_build_eta_rate(&e, &measured), 0.03, 1e-12);
	CHECK(measured);
	CHECK_NEAR(kp_build_eta_left(&e, 3), 15, 1e-9);
	/* the next one running, its own estimate at 5: half done, 2 s left. The rate pools what was
	 * spent over the cost done: (3 + 2) s / (100 + 0.5 x 200) = 0.025; the last one's 300
	 * units take 7.5 s after these 2 */
	kp_build_eta_started(&e, 1, 3);
	kp_build_eta_progress(&e, 1, 2, 0.5, 5);
	CHECK_NEAR(kp_build_eta_rate(&e, NULL), 0.025, 1e-12);
	CHECK_NEAR(kp_build_eta_left(&e, 5), 9.5, 1e-9);
	/* a second later with no report: the running one's 2 s are 1 */
	CHECK_NEAR(kp_build_eta_left(&e, 6), 8.5, 1e-9);
	kp_build_eta_free(&e);

	/* calibration from a running bake alone: a quarter done after 2 s of 100 units is 0.08 a
	 * unit: its own 6 s left, then 16 s and 24 s */
	REQUIRE(kp_build_eta_init(&e, 3, 1, 0.01, cost, NULL, NULL, NULL) == 0);
	kp_build_eta_started(&e, 0, 0);
	/* before its own estimate knows anything: the prior, 1 s for it, 5 s for the rest */
	kp_build_eta_progress(&e, 0, -1, 0, 0.5);
	CHECK_NEAR(kp_build_eta_left(&e, 0.5), 0.5 + 5, 1e-9);
	kp_build_eta_progress(&e, 0, 6, 0.25, 2);
	CHECK_NEAR(kp_build_eta_rate(&e, NULL), 0.08, 1e-12);
	CHECK_NEAR(kp_build_eta_left(&e, 2), 6 + 16 + 24, 1e-9);
	/* it finishes after 7.9 s; a volume from the cache does not count towards the rate */
	kp_build_eta_finished(&e, 0, 7.9, true);
	kp_build_eta_finished(&e, 1, 0.01, false);
	CHECK_NEAR(kp_build_eta_rate(&e, NULL), 0.079, 1e-12);
	CHECK_NEAR(kp_build_eta_left(&e, 8), 300 * 0.079, 1e-9);
	/* a failure without -k: nothing more starts, nothing is left */
	kp_build_eta_drop_queued(&e);
	CHECK_NEAR(kp_build_eta_left(&e, 8), 0, 1e-12);
	kp_build_eta_free(&e);
}

/* Dependencies and -j 2, with the prior at 0.05 s a unit: t0 (running, 10 s left), t1 waits
 * for t0 (5 s), t2 for nothing (10 s), t3 for t1 and t2 (5 s). The scheduler runs t2 beside t0
 * while t1 waits (0..10), t1 when t0 ends (10..15) and t3 after t1 (15..20): 20 s. Taken in
 * order without that, t1 would hold the free slot from 0 until 10, t2 run 10..20, t3 20..25. */
static void build_eta_deps(void)
{
	kp_build_eta e;
	double cost[4] = {200, 100, 200, 100};
	uint32_t start[5] = {0, 0, 1, 1, 3}, deps[3] = {0, 1, 2};
	REQUIRE(kp_build_eta_init(&e, 4, 2, 0.05, cost, start, deps, NULL) == 0);
	kp_build_eta_started(&e, 0, 0);
	kp_build_eta_progress(&e, 0, 10, 0, 0); /* a fraction of 0 calibrates nothing */
	CHECK_NEAR(kp_build_eta_rate(&e, NULL), 0.05, 1e-15);
	CHECK_NEAR(kp_build_eta_left(&e, 0), 20, 1e-9);
	/* one at a time: 10 + 5 + 10 + 5 */
	e.jobs = 1;
	CHECK_NEAR(kp_build_eta_left(&e, 0), 30, 1e-9);
	/* t0 failed with -k: what waited for it is failed by the scheduler (reported as
	 * finished, not baked); t2 and t3 are left: 10 + 5 one at a time */
	kp_build_eta_finished(&e, 0, 1, false);
	kp_build_eta_finished(&e, 1, 0, false);
	CHECK_NEAR(kp_build_eta_left(&e, 1), 15, 1e-9);
	kp_build_eta_free(&e);
	/* 10,000 targets, -j 4, the prior 0.01 s a unit: t0 running with 100 s left, t1 (1 s)
	 * waiting for it, 9,998 of 1 s each waiting for nothing. Three slots take 300 of those by
	 * 100; then t1 runs 100..101 beside them and the other 9,698 fill four slots: three run
	 * 2,425 each from 100, the fourth 2,424 from 101 (4 x 2,425 - 1 = 9,699 >= 9,698), so the
	 * last ends at 100 + 2,425 = 2,525. The layout looks past t1 while it waits. */
	enum { BIG = 10000 };
	static double big_cost[BIG];
	static uint32_t big_start[BIG + 1], big_dep[1] = {0};
	for (uint32_t i = 0; i < BIG; i++) {
		big_cost[i] = 100;
		big_start[i + 1] = i >= 1 ? 1 : 0;
	}
	REQUIRE(kp_build_eta_init(&e, BIG, 4, 0.01, big_cost, big_start, big_dep, NULL) == 0);
	kp_build_eta_started(&e, 0, 0);
	kp_build_eta_progress(&e, 0, 100, 0, 0);
	CHECK_NEAR(kp_build_eta_left(&e, 0), 2525, 1e-6);
	kp_build_eta_free(&e);
	/* no targets: nothing left */
	REQUIRE(kp_build_eta_init(&e, 0, 4, 0, NULL, NULL, NULL, NULL) == 0);
	CHECK(kp_build_eta_left(&e, 3) == 0);
	kp_build_eta_free(&e);
}

/* A synthetic volume: its estimate's surfels and samples, directions, and the true seconds per
 * direction of each stage. */
typedef struct synth {
	const char *name;
	double surfels, samples;
	uint32_t rays, bounces, grays;
	double setup, c1, cr, cg_reuse, cg;  /* seconds: setup, per direction of each stage */
	double tail;                         /* after the resolve: blending, writing */
} synth;

static double synth_time(const synth *s)
{
	return s->setup + s->rays * s->c1 + (s->bounces - 1) * s->rays * s->cr + s->rays * s->cg_reuse +
		(s->grays - s->rays) * s->cg + s->tail;
}

/* A report: what the build is told at time t, and the estimates then. */
typedef struct replay {
	kp_build_eta *b;
	const synth *v;
	uint32_t n;
	double total;      /* the build's true length */
	double worst_from; /* report the worst ratio over reports after this share of the build */
	double worst, t;
} replay;

static void report(replay *r, uint32_t i, kp_bake_eta *e, const char *stage, uint64_t done,
	uint64_t work)
{
	double f;
	double left = kp_bake_eta_update(e, stage, done, work, r->t, &f);
	kp_build_eta_progress(r->b, i, left, f, r->t);
	double est = kp_build_eta_left(r->b, r->t), actual = r->total - r->t;
	if (r->t >= r->worst_from * r->total && actual > 0.02 * r->total) {
		double q = est > actual ? est / actual : actual / est;
		r->worst = q > r->worst ? q : r->worst;
	}
}

/* Replays a build one bake at a time in order (each reporting every 32 directions, as the CPU
 * baker does), the build's estimate taken at every report; returns its worst ratio either way
 * to the true time left from `from` of the build on, and checks it is never unknown. */
static double replay_build(const synth *v, uint32_t n, double from, double *at25)
{
	double cost[8], total = 0;
	for (uint32_t i = 0; i < n; i++) {
		cost[i] = kp_build_eta_cost(v[i].surfels, v[i].samples, v[i].rays, v[i].bounces, v[i].grays);
		total += synth_time(&v[i]);
	}
	kp_build_eta b;
	REQUIRE(kp_build_eta_init(&b, n, 1, KP_ETA_PRIOR / 2, cost, NULL, NULL, NULL) == 0);
	replay r = {&b, v, n, total, from, 1, 0};
	*at25 = -1;
	for (uint32_t i = 0; i < n; i++) {
		const synth *s = &v[i];
		double t0 = r.t;
		kp_build_eta_started(&b, i, r.t);
		kp_bake_eta e;
		kp_bake_eta_init(&e, s->bounces, s->rays, s->grays, r.t);
		r.t += s->setup * 0.4;
		report(&r, i, &e, "surfels", 1, 1);
		r.t += s->setup * 0.6;
		report(&r, i, &e, "direct", 1, 1);
		for (uint32_t k = 1; k <= s->bounces; k++) {
			char st[32];
			snprintf(st, sizeof st, "bounce %u", k);
			for (uint32_t d = 32; d <= s->rays; d += 32) {
				r.t += 32 * (k == 1 ? s->c1 : s->cr);
				if (*at25 < 0 && r.t >= 0.25 * total)
					*at25 = kp_build_eta_left(&b, r.t);
				report(&r, i, &e, st, d, s->rays);
			}
		}
		for (uint32_t d = 32; d <= s->grays; d += 32) {
			r.t += 32 * (d <= s->rays ? s->cg_reuse : s->cg);
			report(&r, i, &e, "resolve", d, s->grays);
		}
		r.t += s->tail;
		kp_build_eta_finished(&b, i, r.t - t0, true);
	}
	CHECK_NEAR(r.t, total, 1e-6);
	kp_build_eta_free(&b);
	return r.worst;
}

/* A volume like one of the sample world's: its estimate (surfels, samples), directions, and
 * its true stage costs as measured there (kiln build --json, 2 threads): seconds per list
 * element of a bounce-1 direction (rate x KP_ETA_CUT x surfels + 2 x samples is the true
 * seconds of one), later bounces 0.0065 of that, the resolve's reused directions 0.002, its
 * own `own` (0.16 to 0.29), setup and tail in bounce-1 directions. */
static synth like(const char *name, double surfels, double samples, uint32_t rays, uint32_t grays,
	double rate, double own, double setup, double tail)
{
	double c1 = rate * (KP_ETA_CUT * surfels + 2 * samples);
	return (synth){name, surfels, samples, rays, 8, grays, setup * c1, c1, 0.0065 * c1, 0.002 * c1,
		own * c1, tail * c1};
}

/* The sample world's four bakes, one at a time in priority order. Their rates per unit of
 * cost differ as measured (2.1e-7 to 3.0e-7 s with 2 threads: the cost model is not exact),
 * and the resolve's own directions cost what they did (not the prior's 0.2): the whole
 * build's estimate is within 1.5x of the truth from 25% of the build on. Then the interior
 * at twice that rate (it ran so on a busy machine: 47.5 s, against 22.5 s in another run):
 * the queued volumes, priced from it, look up to twice too dear until they are measured
 * themselves (within 2.5x from 25%). */
static void build_eta_replay(void)
{
	synth world[4] = {
		like("house/interior", 66890, 2916, 512, 1536, 2.4e-7, 0.285, 14, 4),
		like("house/porch", 38624, 560, 256, 512, 2.5e-7, 0.158, 23, 3),
		like("forest/truck_lot", 11466, 420, 512, 1024, 3.0e-7, 0.18, 15, 7),
		like("forest/clearing", 82578, 16000, 512, 1024, 2.06e-7, 0.235, 10.5, 9),
	};
	double at25, total = 0;
	for (int i = 0; i < 4; i++)
		total += synth_time(&world[i]);
	double w = replay_build(world, 4, 0.25, &at25);
	printf("build eta: sample-world replay, %.1f s in all; at 25%% %.1f s left (truly %.1f), worst "
		"ratio from 25%%: %.2f\n", total, at25, 0.75 * total, w);
	CHECKF(w <= 1.5, "build estimate off by %.2fx from 25%%", w);
	world[0] = like("house/interior", 66890, 2916, 512, 1536, 4.8e-7, 0.285, 14, 4);
	total = 0;
	for (int i = 0; i < 4; i++)
		total += synth_time(&world[i]);
	double wl = replay_build(world, 4, 0.25, &at25);
	printf("build eta: the interior twice as slow, %.1f s in all; worst ratio from 25%%: %.2f\n", total, wl);
	CHECKF(wl <= 2.5, "build estimate off by %.2fx from 25%%", wl);
}

int main(void)
{
	bake_eta_stages();
	cost_model();
	build_eta_basics();
	build_eta_deps();
	build_eta_replay();
	return test_finish();
}
