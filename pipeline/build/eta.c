/* eta.c - the whole build's time left (eta.h). */
#include "pipeline/build/eta.h"

#include <stdlib.h>
#include <string.h>

#include "formats/alloc.h"
#include "pipeline/bake/progress.h"

double kp_build_eta_cost(double surfels, double samples, uint32_t rays, uint32_t bounces,
	uint32_t resolve_rays)
{
	double l = KP_ETA_CUT * (surfels > 0 ? surfels : 0) + 2.0 * (samples > 0 ? samples : 0);
	double r = rays, g = resolve_rays;
	double d = KP_ETA_SETUP;
	if (bounces > 0) {
		double reused = g < r ? g : r;
		d += r + KP_ETA_REUSE * r * (double)(bounces - 1) + KP_ETA_REUSE * reused +
			KP_ETA_RESOLVE * (g - reused);
	} else
		d += KP_ETA_RESOLVE * g;
	return l * d;
}

int kp_build_eta_init(kp_build_eta *e, uint32_t n, uint32_t jobs, double prior, const double *cost,
	const uint32_t *dep_start, const uint32_t *deps, kf_error *err)
{
	memset(e, 0, sizeof *e);
	e->n = n;
	e->jobs = jobs ? jobs : 1;
	e->prior = prior > 0 ? prior : KP_ETA_PRIOR;
	uint32_t nd = dep_start ? dep_start[n] : 0;
	e->t = kf_calloc((size_t)n + 1, sizeof *e->t);
	e->deps = kf_mallocarray((size_t)nd + 1, sizeof *e->deps);
	e->finish = kf_mallocarray((size_t)n + 1, sizeof *e->finish);
	e->placed = kf_mallocarray((size_t)n + 1, sizeof *e->placed);
	e->next = kf_mallocarray((size_t)n + 1, sizeof *e->next);
	/* more slots than jobs only if more run than jobs (they do not: the scheduler's limit) */
	e->slots = kf_mallocarray((size_t)e->jobs + n + 1, sizeof *e->slots);
	if (!e->t || !e->deps || !e->finish || !e->placed || !e->next || !e->slots) {
		kp_build_eta_free(e);
		return kf_nomem(err, "the build's estimate of %u targets", n);
	}
	if (nd)
		memcpy(e->deps, deps, (size_t)nd * sizeof *deps);
	for (uint32_t i = 0; i < n; i++) {
		e->t[i].cost = cost && cost[i] > 0 ? cost[i] : 0;
		e->t[i].state = KP_ETA_QUEUED;
		if (dep_start) {
			e->t[i].dep0 = dep_start[i];
			e->t[i].ndep = dep_start[i + 1] - dep_start[i];
		}
	}
	return 0;
}

void kp_build_eta_free(kp_build_eta *e)
{
	free(e->t);
	free(e->deps);
	free(e->finish);
	free(e->placed);
	free(e->next);
	free(e->slots);
	memset(e, 0, sizeof *e);
}

void kp_build_eta_started(kp_build_eta *e, uint32_t i, double now)
{
	if (i >= e->n)
		return;
	kp_eta_target *t = &e->t[i];
	t->state = KP_ETA_RUNNING;
	t->start = t->at = now;
	t->known = false;
	t->left = -1;
	t->fraction = 0;
}

void kp_build_eta_progress(kp_build_eta *e, uint32_t i, double left, double fraction, double now)
{
	if (i >= e->n || e->t[i].state != KP_ETA_RUNNING)
		return;
	kp_eta_target *t = &e->t[i];
	t->at = now;
	t->known = left >= 0;
	t->left = left;
	t->fraction = fraction < 0 ? 0 : fraction > 1 ? 1 : fraction;
}

void kp_build_eta_finished(kp_build_eta *e, uint32_t i, double seconds, bool baked)
{
	if (i >= e->n)
		return;
	kp_eta_target *t = &e->t[i];
	if (baked && t->cost > 0) {
		e->done_seconds += seconds > 0 ? seconds : 0;
		e->done_cost += t->cost;
	}
	t->state = KP_ETA_DONE;
}

void kp_build_eta_drop_queued(kp_build_eta *e)
{
	for (uint32_t i = 0; i < e->n; i++)
		if (e->t[i].state == KP_ETA_QUEUED)
			e->t[i].state = KP_ETA_DROPPED;
}

double kp_build_eta_rate(const kp_build_eta *e, bool *measured)
{
	double secs = e->done_seconds, cost = e->done_cost;
	for (uint32_t i = 0; i < e->n; i++) {
		const kp_eta_target *t = &e->t[i];
		if (t->state == KP_ETA_RUNNING && t->known && t->fraction > 0 && t->cost > 0) {
			secs += t->at - t->start;
			cost += t->fraction * t->cost;
		}
	}
	bool m = cost > 0 && secs > 0;
	if (measured)
		*measured = m;
	return m ? secs / cost : e->prior;
}

/* A binary min-heap of slot free times. */
static void sift_down(double *h, uint32_t n, uint32_t i)
{
	for (;;) {
		uint32_t l = 2 * i + 1, r = l + 1, m = i;
		if (l < n && h[l] < h[m])
			m = l;
		if (r < n && h[r] < h[m])
			m = r;
		if (m == i)
			return;
		double x = h[i];
		h[i] = h[m];
		h[m] = x;
		i = m;
	}
}

/* How far past the first unplaced target the simulation looks for one that is ready, when
 * the first waits for a dependency (bounds its cost on huge builds; the scheduler looks at
 * all of them). */
#define ETA_LOOKAHEAD 64

/* The first target at or after i not placed yet (n when none): next[] skips placed ones,
 * halving the paths it walks. */
static uint32_t unplaced(uint32_t *next, uint32_t n, uint32_t i)
{
	while (i < n && next[i] != i) {
		uint32_t j = next[i];
		next[i] = j < n ? next[j] : j;
		i = j;
	}
	return i;
}

double kp_build_eta_left(kp_build_eta *e, double now)
{
	double rate = kp_build_eta_rate(e, NULL);
	uint32_t ns = 0, queued = 0;
	double end = now;
	for (uint32_t i = 0; i < e->n; i++) {
		kp_eta_target *t = &e->t[i];
		e->placed[i] = t->state != KP_ETA_QUEUED;
		e->next[i] = e->placed[i] ? i + 1 : i;
		e->finish[i] = now; /* done or dropped: nothing to wait for */
		if (t->state == KP_ETA_QUEUED)
			queued++;
		if (t->state != KP_ETA_RUNNING)
			continue;
		double rem = t->known ? t->left - (now - t->at) : rate * t->cost - (now - t->start);
		e->finish[i] = now + (rem > 0 ? rem : 0);
		e->slots[ns++] = e->finish[i];
		end = e->finish[i] > end ? e->finish[i] : end;
	}
	while (ns < e->jobs)
		e->slots[ns++] = now;
	for (uint32_t i = ns / 2; i-- > 0;)
		sift_down(e->slots, ns, i);
	while (queued > 0) {
		double at = e->slots[0];
		uint32_t first = unplaced(e->next, e->n, 0);
		/* the first queued target, in order, whose dependencies have ended by then */
		uint32_t pick = e->n, seen = 0;
		for (uint32_t i = first; i < e->n && seen <= ETA_LOOKAHEAD; i = unplaced(e->next, e->n, i + 1)) {
			seen++;
			const kp_eta_target *t = &e->t[i];
			bool ready = true;
			for (uint32_t k = 0; k < t->ndep && ready; k++) {
				uint32_t d = e->deps[t->dep0 + k];
				ready = d >= e->n || (e->placed[d] && e->finish[d] <= at);
			}
			if (ready) {
				pick = i;
				break;
			}
		}
		if (pick == e->n) {
			/* none ready: this slot idles until the next bake ends */
			double next = -1;
			for (uint32_t s = 0; s < ns; s++)
				if (e->slots[s] > at && (next < 0 || e->slots[s] < next))
					next = e->slots[s];
			if (next < 0) /* nothing ends later: what it waits for will not run */
				pick = first;
			else {
				e->slots[0] = next;
				sift_down(e->slots, ns, 0);
				continue;
			}
		}
		double f = at + rate * e->t[pick].cost;
		e->finish[pick] = f;
		e->placed[pick] = true;
		e->next[pick] = pick + 1;
		queued--;
		end = f > end ? f : end;
		e->slots[0] = f;
		sift_down(e->slots, ns, 0);
	}
	return end - now;
}
