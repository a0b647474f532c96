/* build.c - targets, keys, the up-to-date check, the scheduler and the state files. */
#include "pipeline/build/build.h"

#include <elf.h>
#include <errno.h>
#include <fcntl.h>
#include <link.h>
#include <signal.h>
#include <ctype.h>
#include <ftw.h>
#include <limits.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "formats/alloc.h"
#include "formats/atomic_write.h"
#include "formats/read_file.h"
#include "formats/volume.h"
#include "pipeline/bake/bake.h"
#include "pipeline/bake/bake_threads.h"
#include "pipeline/volume/blend.h"
#include "pipeline/build/buildlog.h"
#include "pipeline/build/cache.h"
#include "pipeline/world/deps.h"
#include "pipeline/build/eta.h"
#include "pipeline/build/explain.h"
#include "pipeline/bake/gather.h"
#include "pipeline/world/index.h"
#include "pipeline/build/key.h"
#include "pipeline/volume/estimate.h"
#include "pipeline/volume/output.h"
#include "pipeline/build/plan.h"
#include "pipeline/build/planstate.h"
#include "pipeline/build/shard.h"
#include "pipeline/bake/vulkan/bake_vk.h"
#include "pipeline/bake/progress.h"
#include "pipeline/build/statcache.h"
#include "pipeline/volume/volbake.h"

/* kp_volume_output_exts: pipeline/volume/output.c; a volume has kp_output_count of them */
enum { NOUT = KP_OUTPUT_FILES };

static const char *backend_name(const kp_build_options *opt) { return opt->vulkan ? "vulkan" : "cpu"; }

/* path made absolute and free of symlinks (realpath, into buf), or as given when it cannot be
 * (a wad that does not exist fails later, with the path as typed); NULL for NULL */
static const char *resolve_into(const char *path, char buf[PATH_MAX])
{
	return path && realpath(path, buf) ? buf : path;
}

/* The same, malloc'd; NULL when out of memory (path must not be NULL). */
static char *resolved(const char *path)
{
	char buf[PATH_MAX];
	return kf_strdup(resolve_into(path, buf));
}

/* What hash_program hands find_build_id. */
struct build_id { kp_hasher *h; bool found; };

/* dl_iterate_phdr: the GNU build id of the first object, the program itself. */
static int find_build_id(struct dl_phdr_info *info, size_t size, void *data)
{
	(void)size;
	struct build_id *b = data;
	for (int i = 0; i < info->dlpi_phnum; i++) {
		const ElfW(Phdr) *ph = &info->dlpi_phdr[i];
		if (ph->p_type != PT_NOTE)
			continue;
		const unsigned char *p = (const unsigned char *)(info->dlpi_addr + ph->p_vaddr);
		const unsigned char *end = p + ph->p_memsz;
		while (p + sizeof(ElfW(Nhdr)) <= end) {
			const ElfW(Nhdr) *nh = (const ElfW(Nhdr) *)(const void *)p;
			size_t name = (nh->n_namesz + 3) & ~(size_t)3, desc = (nh->n_descsz + 3) & ~(size_t)3;
			const unsigned char *np = p + sizeof *nh, *dp = np + name;
			if (dp + nh->n_descsz > end)
				break;
			if (nh->n_type == NT_GNU_BUILD_ID && nh->n_namesz == 4 && memcmp(np, "GNU", 4) == 0) {
				kp_hasher_field(b->h, "build id", dp, nh->n_descsz);
				b->found = true;
				return 1;
			}
			p = dp + desc;
		}
	}
	return 1; /* only the first object: the program */
}

/* What identifies this kiln's code: its version, the baker's, and the linker's build id of
 * the program (a hash of its contents: a rebuilt kiln with any change to the bake or to what
 * keys cover is another kiln, so its first build plans instead of trusting the no-op check;
 * the same binary copied elsewhere is the same kiln). Without a build id, the executable's
 * size and mtime. */
static void hash_program(kp_hasher *h)
{
	kp_hasher_str(h, "kiln", KILN_VERSION);
	kp_hasher_str(h, "baker", KP_BAKER_VERSION);
	struct build_id b = {h, false};
	dl_iterate_phdr(find_build_id, &b);
	if (b.found)
		return;
	struct stat st;
	if (stat("/proc/self/exe", &st) == 0) {
		kp_hasher_u64(h, "exe size", (uint64_t)st.st_size);
		kp_hasher_u64(h, "exe mtime", (uint64_t)st.st_mtim.tv_sec * 1000000000ull + (uint64_t)st.st_mtim.tv_nsec);
	}
}

kp_hash kp_build_args_hash(const kp_build_options *opt)
{
	/* the paths as they resolve, not as typed: the same "world.wad.json" from two
	 * directories is two worlds */
	kp_hasher h;
	kp_hasher_init(&h);
	hash_program(&h);
	kp_hasher_str(&h, "backend", backend_name(opt));
	kp_hasher_u64(&h, "wads", opt->wad_count);
	char buf[PATH_MAX];
	for (uint32_t i = 0; i < opt->wad_count; i++)
		kp_hasher_str(&h, "wad", resolve_into(opt->wads[i], buf));
	kp_hasher_str(&h, "root", resolve_into(opt->root, buf));
	kp_hasher_u64(&h, "outside", opt->allow_outside_root);
	return kp_hasher_final(&h);
}

static void state_path(const char *out_dir, const char *name, char *buf, size_t n)
{
	snprintf(buf, n, "%s/.kiln/%s", out_dir, name);
}

bool kp_build_is_noop(const kp_build_options *opt)
{
	char lp[4096], sp[4096];
	state_path(opt->out_dir, "log", lp, sizeof lp);
	state_path(opt->out_dir, "stat", sp, sizeof sp);
	kp_buildlog log;
	/* inputs first: an edit is found by reading the log's inputs and a thousand stats, not
	 * after the outputs' (tens of thousands of lines and stats); a no-op does both */
	if (kp_buildlog_load_ex(lp, &log, KP_LOG_INPUTS) != 1)
		return false; /* none, or out of memory: the build finds out */
	kp_hash args = kp_build_args_hash(opt);
	bool ok = kp_hash_eq(&args, &log.args);
	kp_statcache sc;
	if (kp_statcache_load(&sc, sp) != 0)
		ok = false; /* out of memory */
	for (uint32_t i = 0; ok && i < log.input_count; i++) {
		kp_hash h;
		ok = kp_statcache_hash(&sc, log.inputs[i].path, &h, NULL, NULL) == 0 &&
			kp_hash_eq(&h, &log.inputs[i].hash); /* -1 also when out of memory */
	}
	/* the inputs are as they were: the rest of the log, from the text read already */
	ok = ok && kp_buildlog_resume(&log) == 1 && log.complete && log.target_count > 0;
	if (ok && log.output_count) {
		/* seventy thousand outputs in a big world: stat'ed on every CPU, from their
		 * directories (pipeline/build/statcache.h) */
		uint64_t n = log.output_count;
		kp_stat *got = kf_mallocarray(n, sizeof *got);
		uint8_t *sok = kf_malloc(n);
		volatile int differs = 0;
		ok = got && sok;
		if (ok)
			kp_stat_many(log.lean_path, n, log.lean_st, got, sok, kp_cpu_count(), &differs);
		ok = ok && !differs;
		free(got);
		free(sok);
	}
	if (ok && sc.dirty)
		kp_statcache_save(&sc, sp, NULL); /* touched, not edited: remember the new stats */
	kp_statcache_free(&sc);
	kp_buildlog_free(&log);
	return ok;
}

char **kp_build_last_wads(const char *out_dir, uint32_t *n, kf_error *err)
{
	char lp[4096];
	state_path(out_dir, "log", lp, sizeof lp);
	kp_buildlog log;
	*n = 0;
	int lrc = kp_buildlog_load(lp, &log);
	if (lrc < 0)
		kf_nomem(err, "%s", lp);
	if (lrc != 1 || log.wad_count == 0) {
		kp_buildlog_free(&log);
		return NULL;
	}
	char **w = log.wads;
	*n = log.wad_count;
	log.wads = NULL;
	log.wad_count = 0;
	kp_buildlog_free(&log);
	return w;
}

/* ---- per-target state ---- */

/* T_UNWANTED: not a goal of this build nor needed by one (kp_build_options.only): left as it
 * is, its log entry kept */
typedef enum tstate { T_UPTODATE, T_PENDING, T_RUNNING, T_OK, T_FAILED, T_UNWANTED } tstate;

/* Whether target id (or its volume name) is one of opt->only. */
static bool is_goal(const kp_build_options *opt, const char *id, const char *name)
{
	for (uint32_t k = 0; k < opt->only_count; k++)
		if (strcmp(opt->only[k], id) == 0 || strcmp(opt->only[k], name) == 0)
			return true;
	return false;
}

typedef struct target {
	uint32_t vol;
	const kp_plan_target *plan;           /* id, key, dependencies, resolved bake options */
	bool wanted;                          /* a goal (opt->only) or one of their dependencies */
	tstate state;
	kf_error_id fail_id;                  /* T_FAILED: why (KF_ERR_NOMEM passes to dependents) */
	uint32_t index;                       /* 1-based among the targets with work */
	const char *reason;
	bool checked, checked_uptodate;       /* up_to_date's answer (reason set), known before
	                                         the plan's index is built */
	const kp_stat *pst; const uint8_t *pok; /* its outputs' stats, taken together with every
	                                         other volume's (up_to_date), or NULL */
	char *record;                         /* explain record, when computed */
	double seconds;
	bool hashed;                          /* out_hash holds its outputs' SHA-256, as the cache */
	kp_hash out_hash[NOUT];               /* read or wrote them (log_output need not reread) */
} target;

typedef struct ctx {
	const kp_world *w;
	const kp_plan *plan;
	const kp_index *ix;
	const kp_build_options *opt;
	kp_cache cache;
	target *t;          /* per volume */
	uint32_t *order;    /* volume indices, priority descending */
	uint32_t work_total, running;
	bool stop;
	uint32_t threads_per_bake;
	pthread_mutex_t mu;
	pthread_cond_t cv;
	kp_build_result *res;
	/* the whole build's estimate (pipeline/build/eta.h), by work index - 1; told every event */
	kp_build_eta eta;
	bool eta_on;
	double eta_at, eta_left; /* when it was last laid out, and what it said */
} ctx;

/* Above this many targets the estimate is laid out again at most every ETA_EVERY seconds
 * (the last one aged in between): a layout walks every queued target. */
#define ETA_SMALL 256
#define ETA_EVERY 0.1

/* Tells the build's estimate what an event says, and sets ev->build_left. */
static void eta_event(ctx *c, kp_build_event *ev)
{
	ev->build_left = -1;
	if (!c->eta_on || ev->kind == KP_BUILD_PLANNED || ev->index == 0 || ev->index > c->eta.n)
		return;
	uint32_t i = ev->index - 1;
	double now = kp_now_seconds();
	switch (ev->kind) {
	case KP_BUILD_STARTED:
		kp_build_eta_started(&c->eta, i, now);
		break;
	case KP_BUILD_PROGRESS:
		kp_build_eta_progress(&c->eta, i, ev->left, ev->fraction, now);
		break;
	case KP_BUILD_FINISHED:
	case KP_BUILD_CACHED:
	case KP_BUILD_FAILED:
		kp_build_eta_finished(&c->eta, i, ev->seconds, ev->kind == KP_BUILD_FINISHED);
		if (ev->kind == KP_BUILD_FAILED && !c->opt->keep_going)
			kp_build_eta_drop_queued(&c->eta); /* no new bake starts after a failure */
		break;
	default:
		break;
	}
	if (ev->kind == KP_BUILD_STARTED)
		return;
	bool stale = c->eta.n > ETA_SMALL && c->eta_at > 0 && now - c->eta_at < ETA_EVERY;
	if (!stale) {
		c->eta_left = kp_build_eta_left(&c->eta, now);
		c->eta_at = now;
	}
	double left = stale ? c->eta_left - (now - c->eta_at) : c->eta_left;
	ev->build_left = left > 0 ? left : 0;
}

static void emit(ctx *c, kp_build_event *ev)
{
	eta_event(c, ev);
	if (c->opt->event)
		c->opt->event(c->opt->user, ev);
}

/* A bake's directions and bounces, its options' defaults applied (pipeline/bake/bake.h). */
static void bake_counts(const kp_bake_options *bo, uint32_t *rays, uint32_t *bounces,
	uint32_t *resolve_rays)
{
	*rays = bo->rays ? bo->rays : 512;
	*bounces = bo->bounces == KP_BOUNCES_NONE ? 0 : bo->bounces ? bo->bounces : 8;
	*resolve_rays = bo->resolve_rays ? bo->resolve_rays : 2 * *rays;
}

/* The build's estimate over the targets with work (by index), each priced by its estimate
 * (pipeline/volume/estimate.h: the surfels of the triangles that reach it, its samples; a
 * variable-resolution volume's at most max_block^3 a cell), waiting for the targets it blends
 * with. 0, or -1 with err when out of memory. */
static int eta_setup(ctx *c, uint32_t jobs, kf_error *err)
{
	uint32_t n = c->work_total, nd = 0;
	if (!n || !c->opt->event)
		return 0;
	for (uint32_t v = 0; v < c->w->volume_count; v++)
		if (c->t[v].index)
			for (uint32_t k = 0; k < c->t[v].plan->dep_count; k++)
				nd += c->t[c->t[v].plan->deps[k]].index != 0;
	double *cost = kf_calloc((size_t)n + 1, sizeof *cost);
	uint32_t *start = kf_calloc((size_t)n + 2, sizeof *start);
	uint32_t *deps = kf_calloc((size_t)nd + 1, sizeof *deps);
	uint32_t *at = kf_calloc((size_t)n + 1, sizeof *at); /* work index - 1 -> volume */
	int rc = cost && start && deps && at ? 0 : kf_nomem(err, "the build's estimate of %u targets", n);
	if (rc == 0) {
		for (uint32_t v = 0; v < c->w->volume_count; v++)
			if (c->t[v].index)
				at[c->t[v].index - 1] = v;
		for (uint32_t i = 0; i < n; i++) {
			const target *t = &c->t[at[i]];
			kp_volume_estimate est;
			kf_error e = {0};
			double samples = 0, surfels = 0;
			if (kp_volume_estimate_of(c->w, c->ix, t->vol, &est, &e) != 0 && e.id == KF_ERR_NOMEM) {
				if (err)
					*err = e;
				rc = -1;
				break;
			} else if (e.id == KF_OK) {
				samples = (double)est.samples;
				surfels = est.surfels;
				if (est.variable) {
					uint32_t mb = c->w->volumes[t->vol].def.max_block ? c->w->volumes[t->vol].def.max_block : 9;
					double most = (double)est.cell_count * mb * mb * mb;
					samples = most < samples ? most : samples;
				}
			} /* else the bake fails with it: priced at nothing */
			uint32_t rays, bounces, resolve_rays;
			bake_counts(&t->plan->bake, &rays, &bounces, &resolve_rays);
			cost[i] = kp_build_eta_cost(surfels, samples, rays, bounces, resolve_rays);
			start[i + 1] = start[i];
			for (uint32_t k = 0; k < t->plan->dep_count; k++) {
				uint32_t d = c->t[t->plan->deps[k]].index;
				if (d)
					deps[start[i + 1]++] = d - 1;
			}
		}
		if (rc == 0) /* the prior per bake is set once the threads a bake gets are known */
			rc = kp_build_eta_init(&c->eta, n, jobs, KP_ETA_PRIOR, cost, start, deps, err);
		c->eta_on = rc == 0;
	}
	free(cost);
	free(start);
	free(deps);
	free(at);
	return rc;
}

typedef struct prog { ctx *c; target *t; double start; kp_bake_eta eta; } prog;

static void on_progress(void *user, const char *stage, uint64_t done, uint64_t total)
{
	prog *p = user;
	pthread_mutex_lock(&p->c->mu);
	double now = kp_now_seconds(), fraction = 0;
	double left = kp_bake_eta_update(&p->eta, stage, done, total, now, &fraction);
	kp_build_event ev = {.kind = KP_BUILD_PROGRESS, .id = p->t->plan->id, .key_hex = p->t->plan->key_hex,
		.index = p->t->index, .total = p->c->work_total, .stage = stage, .done = done, .work = total,
		.seconds = now - p->start, .fraction = fraction, .left = left};
	emit(p->c, &ev);
	pthread_mutex_unlock(&p->c->mu);
}

/* Volume v's output paths (kp_output_exts' order) and, when exts is not NULL, their
 * extensions; returns how many. */
static uint32_t output_paths(const ctx *c, uint32_t v, char paths[NOUT][4096], const char **exts)
{
	const char *e[NOUT];
	uint32_t n = kp_output_exts(c->w, v, e);
	for (uint32_t i = 0; i < n; i++) {
		kp_output_path(c->w, v, c->opt->out_dir, e[i], paths[i], 4096);
		if (exts)
			exts[i] = e[i];
	}
	for (uint32_t i = n; i < NOUT; i++)
		paths[i][0] = 0;
	return n;
}

/* A bake's summary line: the preview's settings (160), the grid (256) and the figures. */
enum { KP_SUMMARY_MAX = 1024 };

/* Bakes one volume and writes its outputs and cache entry (unless opt->no_cache); warn (256
 * bytes) gets what looks wrong with the bake, or stays empty; summary (KP_SUMMARY_MAX bytes)
 * what was baked. */
static int bake_target(ctx *c, target *t, char *warn, char *summary, kf_error *err)
{
	const kp_world *w = c->w;
	uint32_t v = t->vol;
	if (c->opt->fail_volume && strcmp(c->opt->fail_volume, t->plan->id) == 0)
		return kf_fail(err, KF_ERR_INTERNAL, "%s: injected failure (KILN_TEST_FAIL)", t->plan->id);
	/* the limits kiln check enforces (pipeline/volume/estimate.h), before any bake work: the
	 * volume fails with the same message, naming where it was authored. The grid's only: the
	 * surfel limit needs the triangles, which the bake is about to gather, and
	 * kp_surfelize_far refuses them up front with the same estimate */
	kp_volume_estimate est;
	if (kp_volume_estimate_of(w, NULL, v, &est, err) != 0)
		return -1;
	for (int l = 0; l < KP_LIMIT_COUNT; l++)
		if (l != KP_LIMIT_SURFELS && kp_volume_check_limit(w, v, &est, (kp_volume_limit)l, err) != 0)
			return -1;
	prog pr = {c, t, kp_now_seconds(), {0}};
	kp_bake_options bo = t->plan->bake;
	{
		uint32_t rays, bounces, resolve_rays;
		bake_counts(&bo, &rays, &bounces, &resolve_rays);
		kp_bake_eta_init(&pr.eta, bounces, rays, resolve_rays, pr.start);
	}
	bo.threads = c->threads_per_bake;
	bo.progress = on_progress;
	bo.progress_user = &pr;
	bo.cancel = c->opt->cancel;
	/* gather, grid (uniform or variable resolution), bake, blend, encode: pipeline/volume/volbake.h */
	char (*kp)[4096] = kf_mallocarray((size_t)t->plan->dep_count + 1, sizeof *kp);
	const char **kpp = kp ? kf_mallocarray((size_t)t->plan->dep_count + 1, sizeof *kpp) : NULL;
	if (!kpp) {
		free(kp);
		return kf_nomem(err, "%s: the paths of %u volumes it blends with", t->plan->id,
			t->plan->dep_count);
	}
	for (uint32_t i = 0; i < t->plan->dep_count; i++) {
		kp_output_path(w, t->plan->deps[i], c->opt->out_dir, "kvol", kp[i], sizeof kp[i]);
		kpp[i] = kp[i];
	}
	kp_volume_bake vb;
	int rc = kp_volume_bake_run(w, c->ix, v, c->opt->vulkan ? kp_bake_vk : kp_bake_cpu, &bo, kpp, t->plan->dep_count, &t->plan->key, &vb, err);
	if (rc != 0 && err && err->id == KF_ERR_LIMIT) /* the surfels: worded as kiln check does */
		kp_volume_error_at(w, v, err);
	free(kpp);
	free(kp);
	kf_volume_stats vs = {0};
	if (rc == 0 && kp_output_write_volume(w, v, &vb.vol, vb.sh, vb.probes, vb.probe_count, c->opt->out_dir, &vs, err) < 0)
		rc = -1;
	if (rc == 0) {
		char res[256];
		kp_volume_bake_describe(&vb, res, sizeof res);
		char pv[160] = "";
		if (c->opt->preview)
			snprintf(pv, sizeof pv, "PREVIEW (%u directions, final gather %u, %u bounces, surfels at "
				"%g m; kiln build bakes the volume's own settings): ", bo.rays, bo.resolve_rays,
				bo.bounces == KP_BOUNCES_NONE ? 0 : bo.bounces, bo.surfel_spacing);
		char ge[128] = "";
		if (bo.target_error > 0 && vb.stats.gather_directions > 0)
			snprintf(ge, sizeof ge, " (final gather stopped at %llu directions, error estimate %.3g%%, "
				"target %.3g%%)", (unsigned long long)vb.stats.gather_directions,
				100 * vb.stats.gather_error, 100 * bo.target_error);
		snprintf(summary, KP_SUMMARY_MAX, "%s%s, %llu surfels, %llu directions%s, %.2f s; SH %llu -> %llu bytes "
			"(%.1f%%), irradiance error max %.4g rms %.4g (max %.4g)", pv, res,
			(unsigned long long)vb.stats.surfels, (unsigned long long)vb.stats.directions, ge,
			vb.stats.seconds, (unsigned long long)vs.bytes_float, (unsigned long long)vs.bytes_stored,
			vs.bytes_float ? 100.0 * (double)vs.bytes_stored / (double)vs.bytes_float : 0.0,
			vs.max_error, vs.rms_error, vs.max_irradiance);
	}
	if (rc == 0 && !kp_volume_bake_leaks(&vb, warn, 256))
		warn[0] = 0;
	kp_volume_bake_free(&vb);
	if (rc == 0 && !c->opt->no_cache) {
		char paths[NOUT][4096];
		const char *exts[NOUT];
		uint32_t np = output_paths(c, v, paths, exts);
		const char *pp[NOUT];
		for (uint32_t i = 0; i < np; i++)
			pp[i] = paths[i];
		rc = kp_cache_put(&c->cache, &t->plan->key, exts, pp, np, t->out_hash, err);
		t->hashed = rc == 0;
	}
	return rc;
}

/* The cache's check of an entry (kp_cache_verify_fn): its .kvol holds the key it is served
 * for (the record names its key too; this catches a blob swapped under a right record). */
static int kvol_is_of(void *user, const char *name, const void *data, size_t size, kf_error *err)
{
	if (strcmp(name, "kvol") != 0)
		return 1;
	const kp_hash *key = user;
	kf_volume vol;
	kf_error perr = {0};
	if (kf_volume_parse(data, size, "cached .kvol", &vol, &perr) != 0) {
		if (perr.id != KF_ERR_NOMEM)
			return 0;
		if (err)
			*err = perr;
		return -1;
	}
	bool same = memcmp(vol.bake_key, key->b, 32) == 0;
	kf_volume_free(&vol);
	return same;
}

/* Runs one target: the cache first, else a bake. Called without the mutex. */
static void run_target(ctx *c, target *t)
{
	double t0 = kp_now_seconds();
	kf_error err = {0};
	int rc;
	char warn[256] = "", summary[KP_SUMMARY_MAX] = "";
	char paths[NOUT][4096];
	const char *exts[NOUT];
	uint32_t np = output_paths(c, t->vol, paths, exts);
	const char *pp[NOUT];
	for (uint32_t i = 0; i < np; i++)
		pp[i] = paths[i];
	if (c->opt->interrupt_volume && strcmp(c->opt->interrupt_volume, t->plan->id) == 0 && c->opt->cancel)
		*c->opt->cancel = 1;
	rc = kp_mkdirs_below(c->opt->out_dir, paths[0], &err);
	int hit = rc != 0 ? -1 : c->opt->no_cache ? KP_CACHE_MISS :
		kp_cache_get(&c->cache, &t->plan->key, exts, pp, np, kvol_is_of,
			(void *)&t->plan->key, t->out_hash, &err);
	if (hit == KP_CACHE_HIT) {
		t->hashed = true;
		pthread_mutex_lock(&c->mu);
		t->seconds = kp_now_seconds() - t0;
		kp_build_event ev = {.kind = KP_BUILD_CACHED, .id = t->plan->id, .key_hex = t->plan->key_hex,
			.index = t->index, .total = c->work_total, .seconds = t->seconds};
		emit(c, &ev);
		c->res->cached++;
		t->state = T_OK;
		pthread_mutex_unlock(&c->mu);
		return;
	}
	if (hit >= 0) {
		pthread_mutex_lock(&c->mu);
		kp_build_event ev = {.kind = KP_BUILD_STARTED, .id = t->plan->id, .key_hex = t->plan->key_hex,
			.index = t->index, .total = c->work_total, .cache_corrupt = hit == KP_CACHE_CORRUPT};
		emit(c, &ev);
		pthread_mutex_unlock(&c->mu);
		rc = bake_target(c, t, warn, summary, &err);
	} else
		rc = -1;
	pthread_mutex_lock(&c->mu);
	t->seconds = kp_now_seconds() - t0;
	kp_build_event ev = {.kind = rc == 0 ? KP_BUILD_FINISHED : KP_BUILD_FAILED, .id = t->plan->id,
		.key_hex = t->plan->key_hex, .index = t->index, .total = c->work_total, .seconds = t->seconds,
		.err = rc == 0 ? NULL : &err, .warning = rc == 0 && warn[0] ? warn : NULL,
		.summary = rc == 0 ? summary : NULL};
	emit(c, &ev);
	if (rc == 0) {
		c->res->baked++;
		t->state = T_OK;
	} else {
		c->res->failed++;
		t->state = T_FAILED;
		t->fail_id = err.id;
		if (err.id == KF_ERR_CANCELLED)
			c->res->cancelled = true;
		if (!c->opt->keep_going)
			c->stop = true;
	}
	pthread_mutex_unlock(&c->mu);
}

/* The next pending target whose dependencies are done, failing those whose dependencies
 * failed; NULL when none is ready. Called with the mutex held. */
static target *next_ready(ctx *c, bool *any_pending)
{
	*any_pending = false;
	for (uint32_t i = 0; i < c->w->volume_count; i++) {
		target *t = &c->t[c->order[i]];
		if (t->state != T_PENDING)
			continue;
		bool ready = true, failed = false, nomem = false;
		for (uint32_t k = 0; k < t->plan->dep_count; k++) {
			const target *d = &c->t[t->plan->deps[k]];
			if (d->state == T_FAILED) {
				failed = true;
				nomem |= d->fail_id == KF_ERR_NOMEM;
			} else if (d->state == T_PENDING || d->state == T_RUNNING)
				ready = false;
		}
		if (failed) {
			kf_error err;
			if (nomem)
				kf_fail(&err, KF_ERR_NOMEM, "%s: not built: a higher-priority volume it blends with "
					"failed: out of memory", t->plan->id);
			else
				kf_fail(&err, KF_ERR_INTERNAL, "%s: not built: a higher-priority volume it blends with failed",
					t->plan->id);
			t->state = T_FAILED;
			t->fail_id = err.id;
			c->res->failed++;
			kp_build_event ev = {.kind = KP_BUILD_FAILED, .id = t->plan->id, .key_hex = t->plan->key_hex,
				.index = t->index, .total = c->work_total, .err = &err};
			emit(c, &ev);
			i = (uint32_t)-1; /* a failure may make earlier ones fail: rescan */
			continue;
		}
		*any_pending = true;
		if (ready)
			return t;
	}
	return NULL;
}

static void *worker(void *arg)
{
	ctx *c = arg;
	pthread_mutex_lock(&c->mu);
	for (;;) {
		bool pending;
		if (c->stop || (c->opt->cancel && *c->opt->cancel))
			break;
		target *t = next_ready(c, &pending);
		if (!t) {
			if (!pending)
				break;
			pthread_cond_wait(&c->cv, &c->mu);
			continue;
		}
		t->state = T_RUNNING;
		c->running++;
		pthread_mutex_unlock(&c->mu);
		run_target(c, t);
		pthread_mutex_lock(&c->mu);
		c->running--;
		pthread_cond_broadcast(&c->cv);
	}
	pthread_cond_broadcast(&c->cv);
	pthread_mutex_unlock(&c->mu);
	return NULL;
}

/* ---- inputs: the world's files and the buffers and images a .gltf names ---- */

/* 0, or -1 with err when out of memory. */
static int add_input(kp_buildlog *log, kp_statcache *sc, kp_strmap *seen, const char *path,
	kf_error *err)
{
	uint32_t dummy;
	if (kp_strmap_get(seen, path, &dummy))
		return 0;
	if (kp_strmap_put(seen, path, 0) != 0)
		return kf_nomem(err, "%s: the set of inputs", path);
	kp_hash h;
	kf_error herr = {0};
	if (kp_statcache_hash(sc, path, &h, NULL, &herr) != 0) {
		if (herr.id == KF_ERR_NOMEM) {
			if (err)
				*err = herr;
			return -1;
		}
		memset(&h, 0, sizeof h); /* unreadable now: recorded so the next build notices */
	}
	if (kp_buildlog_add_input(log, path, &h) != 0)
		return kf_nomem(err, "%s: its build log record", path);
	return 0;
}

/* The files a scene read besides itself (its external buffers and images, as the glTF loader
 * resolved them: kf_scene.files). 0, or -1 with err when out of memory. */
static int add_gltf_side_files(kp_buildlog *log, kp_statcache *sc, kp_strmap *seen, const kf_scene *scene,
	kf_error *err)
{
	for (uint32_t i = 0; scene && i < scene->file_count; i++)
		if (add_input(log, sc, seen, scene->files[i], err) != 0)
			return -1;
	return 0;
}

static bool file_exists(const char *p)
{
	struct stat s;
	return stat(p, &s) == 0;
}

/* Whether the outputs are what the log recorded: by stat, and with verify by the SHA-256 of
 * their bytes too (an edit that kept size, mtime and inode). */
/* pst/pok (may be NULL): the paths' stats, taken already (kp_stat_many) */
static bool outputs_same(const kp_buildlog *log, const char *const *paths, uint32_t n, bool verify,
	const char **why, const kp_stat *pst, const uint8_t *pok)
{
	for (uint32_t i = 0; i < n; i++) {
		const kp_log_output *o = kp_buildlog_output(log, paths[i]);
		kp_stat st;
		if (pst ? (st = pst[i], !pok[i]) : kp_stat_path(paths[i], &st) != 0) {
			*why = "output missing";
			return false;
		}
		if (!o || !kp_stat_eq(&o->st, &st)) {
			*why = "output modified";
			return false;
		}
	}
	for (uint32_t i = 0; verify && i < n; i++) {
		const kp_log_output *o = kp_buildlog_output(log, paths[i]);
		kp_hash h;
		if (kp_hash_file(paths[i], &h, NULL) != 0 || !kp_hash_eq(&h, &o->hash)) {
			*why = "output content differs from the log (--verify)";
			return false;
		}
	}
	return true;
}

/* Adds output path, as it is now, to the new log: its stat, and its hash, taken from the old
 * log when the stat is unchanged (an up-to-date output is not re-read), else read. A missing
 * file is left out. 0, or -1 with err. */
/* known (may be NULL): the content's hash when this build already has it (the cache read or
 * wrote these bytes under OUT's lock), so the file is not read again. */
static int log_output(kp_buildlog *nl, const kp_buildlog *old, const char *path, const kp_hash *known,
	kf_error *err)
{
	kp_stat st;
	if (kp_stat_path(path, &st) != 0)
		return 0;
	const kp_log_output *o = kp_buildlog_output(old, path);
	kp_hash h;
	if (known)
		h = *known;
	else if (o && kp_stat_eq(&o->st, &st))
		h = o->hash;
	else if (kp_hash_file(path, &h, err) != 0)
		return -1;
	if (kp_buildlog_add_output(nl, path, &st, &h) != 0)
		return kf_nomem(err, "%s: its build log record", path);
	return 0;
}

/* A kiln writer's temporary: "<name>.tmp.<pid>.<suffix>" (formats/atomic_write.c: mkstemp's
 * suffix; formats/exr.c: "exr"); an older kiln's "<name>.tmp.<suffix>" (no pid, *pid 0).
 * Whether base is one, with the writer's pid in *pid. */
static bool is_temp_name(const char *base, long *pid)
{
	const char *t = strstr(base, ".tmp.");
	if (!t || t == base)
		return false;
	const char *q = t + 5, *dot = strchr(q, '.');
	*pid = 0;
	if (dot) {
		/* the pid, then the suffix */
		if (dot == q || dot - q > 10)
			return false;
		long p = 0;
		for (const char *d = q; d < dot; d++) {
			if (!isdigit((unsigned char)*d))
				return false;
			p = p * 10 + (*d - '0');
		}
		*pid = p;
		q = dot + 1;
	}
	if (!*q)
		return false;
	for (const char *d = q; *d; d++)
		if (!isalnum((unsigned char)*d))
			return false;
	return true;
}

/* Whether the process that wrote a temporary is gone (pid 0: an older kiln's name, whose
 * writer is taken to be gone). This process has written nothing yet when it sweeps. */
static bool writer_gone(long pid)
{
	if (pid <= 0 || pid == (long)getpid())
		return true;
	return kill((pid_t)pid, 0) != 0 && errno == ESRCH;
}

static int sweep_one(const char *path, const struct stat *st, int type, struct FTW *f)
{
	(void)st;
	long pid;
	if (type == FTW_F && is_temp_name(path + f->base, &pid) && writer_gone(pid))
		unlink(path);
	return 0;
}

/* Removes the temporaries a killed kiln left under out_dir: writes go to a temporary and are
 * renamed, so a SIGKILL between the two leaves one behind. The caller holds OUT's lock, but
 * a kiln that started before `.kiln` was removed under it (kiln clean, gc, rm -rf) may still
 * be writing, under the lock file that was removed: only temporaries whose writer is gone
 * are removed. */
static void sweep_temporaries(const char *out_dir)
{
	nftw(out_dir, sweep_one, 16, FTW_PHYS);
}

/* Loads wad wi's deferred instances (its index lists the bake-only ones). */
static int undefer_one(kp_world *w, uint32_t wi, kf_error *err)
{
	if (!w->wads[wi].deferred)
		return 0;
	uint8_t *m = kf_calloc((size_t)w->wad_count + 1, 1);
	if (!m)
		return kf_nomem(err, "wad '%s': its instances", w->wads[wi].name);
	m[wi] = 1;
	int rc = kp_world_undefer(w, m, err);
	free(m);
	return rc;
}

/* Whether target t is up to date: the log's key is its key, it is not forced, its outputs are
 * as the log recorded them; else t->reason says why not. */
static bool up_to_date(ctx *c, const kp_buildlog *old, target *t)
{
	const kp_build_options *opt = c->opt;
	const kp_log_target *lt = kp_buildlog_target(old, t->plan->id);
	char paths[NOUT][4096];
	output_paths(c, t->vol, paths, NULL);
	const char *pp[NOUT];
	for (int k = 0; k < NOUT; k++)
		pp[k] = paths[k];
	bool goal = opt->only_count == 0 || is_goal(opt, t->plan->id, c->w->volumes[t->vol].name);
	if (!lt)
		t->reason = "new";
	else if (!kp_hash_eq(&lt->key, &t->plan->key))
		t->reason = "key changed";
	else if (opt->force && goal)
		t->reason = "forced";
	else if (outputs_same(old, pp, kp_output_count(c->w, t->vol), opt->verify, &t->reason, t->pst, t->pok))
		return true;
	return false;
}

int kp_build_run(kp_world *w, const kp_build_options *opt, kp_build_result *res,
	kf_error *err)
{
	memset(res, 0, sizeof *res);
	/* every path under OUT fits kiln's 4096-byte buffers, or the build stops here: a path is
	 * never cut short (a cut one would name another file) */
	size_t longest = strlen(opt->out_dir) + sizeof "/.kiln/entries/" + 64;
	for (uint32_t v = 0; v < w->volume_count; v++) {
		size_t l = strlen(opt->out_dir) + strlen(w->wads[w->volumes[v].wad].name) +
			strlen(w->volumes[v].name) + 3 + 16; /* "/", "/", ".", the longest extension */
		if (l > longest)
			longest = l;
	}
	if (longest >= 4096)
		return kf_fail(err, KF_ERR_PATH, "%.80s...: output paths under this directory would be %zu "
			"bytes, over the 4095 kiln handles: use a shorter output directory", opt->out_dir, longest);
	/* a link planted at OUT/<wad> or OUT/.kiln would have kiln write elsewhere: refused before
	 * anything is written (kp_mkdirs_below checks again as it writes) */
	for (uint32_t wi = 0; wi <= w->wad_count; wi++) {
		char p[4096];
		snprintf(p, sizeof p, "%s/%s", opt->out_dir, wi < w->wad_count ? w->wads[wi].name : ".kiln");
		struct stat st;
		if (lstat(p, &st) == 0 && S_ISLNK(st.st_mode))
			return kf_fail(err, KF_ERR_PATH, "%s: is a symbolic link; kiln writes only into "
				"directories it made itself (remove the link)", p);
	}
	/* OUT/.kiln/running is there while a build writes: found at the start, the last build was
	 * killed and may have left temporaries (a walk of OUT, which holds tens of thousands of
	 * files, only then) */
	char running[4096];
	state_path(opt->out_dir, "running", running, sizeof running);
	bool marked = false;
	if (!opt->dry_run) {
		struct stat rst;
		if (lstat(running, &rst) == 0 || errno != ENOENT)
			sweep_temporaries(opt->out_dir);
		int mfd = -1;
		if (kp_mkdirs_below(opt->out_dir, running, NULL) == 0 &&
			(mfd = open(running, O_WRONLY | O_CREAT | O_TRUNC | O_NOFOLLOW | O_CLOEXEC, 0644)) >= 0) {
			close(mfd);
			marked = true;
		} else
			sweep_temporaries(opt->out_dir); /* cannot mark: sweep every time */
	}
	ctx c = {.w = w, .opt = opt, .res = res};
	pthread_mutex_init(&c.mu, NULL);
	pthread_cond_init(&c.cv, NULL);
	char lp[4096], sp[4096];
	state_path(opt->out_dir, "log", lp, sizeof lp);
	state_path(opt->out_dir, "stat", sp, sizeof sp);
	/* out of memory anywhere below fails the build (rc -1) before the state files are
	 * written: the log and the stat cache stay as the last build left them */
	kp_plan plan = {0};
	const kp_plan_state *pstate = NULL; /* the previous plan */
	kp_plan_state *pstate_own = NULL; /* what this build loaded itself */
	kp_hash state_args = {{0}};
	uint32_t n = w->volume_count;
	int rc = 0;
	kp_buildlog old;
	int lrc = kp_buildlog_load(lp, &old); /* 0: none (old is empty) */
	kp_statcache sc;
	int src = kp_statcache_load(&sc, sp);
	kp_buildlog nl = {0};
	if (lrc < 0 || src < 0) {
		rc = kf_nomem(err, "%s", lrc < 0 ? lp : sp);
		goto done;
	}

	/* the new log's inputs, hashed now (before any bake) so an edit made during the build is
	 * seen by the next one */
	nl.args = kp_build_args_hash(opt);
	nl.wads = kf_mallocarray((size_t)opt->wad_count + 1, sizeof *nl.wads);
	if (!nl.wads) {
		rc = kf_nomem(err, "%s: %u wads", lp, opt->wad_count);
		goto done;
	}
	for (uint32_t i = 0; i < opt->wad_count; i++) {
		nl.wads[i] = resolved(opt->wads[i]); /* so a build with none named finds them anywhere */
		if (!nl.wads[i]) {
			rc = kf_nomem(err, "%s: its path", opt->wads[i]);
			goto done;
		}
		nl.wad_count++;
	}
	kp_strmap seen = {0};
	for (uint32_t f = 0; f < w->file_count && rc == 0; f++) {
		rc = add_input(&nl, &sc, &seen, w->files[f].abs, err);
		if (rc == 0 && w->files[f].kind == KP_FILE_SCENE)
			rc = add_gltf_side_files(&nl, &sc, &seen, w->files[f].scene, err);
	}
	kp_strmap_free(&seen);
	if (rc != 0)
		goto done;

	/* the plan: order, resolved options, dependencies and keys (pipeline/build/plan.h), made
	 * from the previous one where there is one (pipeline/build/planstate.h): only the keys an
	 * edit can reach are computed again. A shard's plan is made in full (the shards are
	 * assigned by every volume's cost, from the whole index). */
	kp_plan_options po = {.backend = backend_name(opt), .rays = opt->rays, .preview = opt->preview};
	state_args = kp_plan_state_args(&nl.args, &po, w->root);
	if (opt->shard_count)
		;
	else if (opt->plan_state)
		pstate = kp_plan_state_made_for(opt->plan_state, &state_args) ? opt->plan_state : NULL;
	else if (kp_plan_state_load(opt->out_dir, &state_args, &pstate_own, err) != 0) {
		rc = -1;
		goto done;
	} else
		pstate = pstate_own;
	if (kp_plan_begin(w, &po, pstate, &plan, err) != 0) {
		rc = -1;
		goto done;
	}
	c.plan = &plan;
	c.order = plan.order;
	c.t = kf_calloc((size_t)n + 1, sizeof *c.t);
	if (!c.t) {
		rc = kf_nomem(err, "%u targets", n);
		goto done;
	}
	/* the outputs of the volumes whose keys are the previous plan's: tens of thousands of
	 * files in a big world, stat'ed together on every CPU (pipeline/build/statcache.h) */
	uint64_t pn = 0;
	for (uint32_t v = 0; v < n; v++)
		pn += plan.fresh[v] ? 0 : kp_output_count(w, v);
	char **ppaths = kf_calloc(pn + 1, sizeof *ppaths);
	kp_stat *pst = kf_mallocarray(pn + 1, sizeof *pst);
	uint8_t *pok = kf_malloc(pn + 1);
	bool pre = ppaths && pst && pok;
	for (uint32_t v = 0, k = 0; pre && v < n; v++) {
		if (plan.fresh[v])
			continue;
		char paths[NOUT][4096];
		output_paths(&c, v, paths, NULL);
		c.t[v].pst = pst + k;
		c.t[v].pok = pok + k;
		for (uint32_t j = 0; pre && j < kp_output_count(w, v); j++)
			pre = (ppaths[k++] = kf_strdup(paths[j])) != NULL;
	}
	if (pre)
		kp_stat_many((const char *const *)ppaths, pn, NULL, pst, pok, kp_cpu_count(), NULL);
	for (uint64_t k = 0; ppaths && k < pn; k++)
		free(ppaths[k]);
	free(ppaths);
	if (!pre) {
		free(pst);
		free(pok);
		rc = kf_nomem(err, "the outputs of %u volumes: their paths", n);
		goto done;
	}
	for (uint32_t v = 0; v < n; v++) {
		const kp_plan_target *pt = &plan.t[v];
		target *t = &c.t[v];
		t->vol = v;
		t->plan = pt;
		t->wanted = opt->only_count == 0;
		/* a key from the previous plan is final: whether it is up to date is known now, and
		 * one that is not must be bakeable (the index must reach it) */
		if (!plan.fresh[v]) {
			t->checked = true;
			t->checked_uptodate = up_to_date(&c, &old, t);
			plan.need[v] = !t->checked_uptodate;
		}
	}
	for (uint32_t v = 0; v < n; v++)
		c.t[v].pst = NULL, c.t[v].pok = NULL;
	free(pst);
	free(pok);
	/* the instances the index needs: every wad's in a full plan, else those of the wads that
	 * can reach a volume whose key is computed or that will be baked (a loader may have
	 * deferred the rest: pipeline/world/world.h kp_world_undefer) */
	if (plan.incremental && kp_plan_state_index_wads(&plan, &plan.index_wads) != 0) {
		rc = kf_nomem(err, "planning %u volumes: the wads to index", n);
		goto done;
	}
	if (kp_world_undefer(w, plan.incremental ? plan.index_wads : NULL, err) != 0 ||
		kp_plan_end(&plan, err) != 0) {
		rc = -1;
		goto done;
	}
	c.ix = &plan.ix;
	res->keys_computed = plan.fresh_count;
	for (uint32_t wi = 0; wi < w->wad_count; wi++) {
		res->wads_flat_cached += w->wads[wi].flat_hit && !w->wads[wi].deferred;
		res->wads_untouched += w->wads[wi].deferred > 0;
	}
	for (uint32_t fi = 0; fi < w->file_count; fi++)
		res->scenes_summarised += w->files[fi].summary;
	if (opt->shard_count) { /* this machine's share (pipeline/build/shard.h) */
		kp_shard_plan shards;
		rc = kp_shard_plan_make(&plan, opt->shard_count, &shards, err);
		for (uint32_t v = 0; v < n && rc == 0; v++)
			c.t[v].wanted = c.t[v].wanted && shards.jobs[v].shard == opt->shard_index;
		kp_shard_plan_free(&shards);
		if (rc != 0)
			goto done;
	}
	/* goals and, through their dependencies, what they need (highest priority last, so a
	 * walk from the lowest up reaches every dependency of a wanted target) */
	for (uint32_t k = 0; k < opt->only_count; k++) {
		int64_t v = kp_plan_find(&plan, opt->only[k]);
		if (v < 0) {
			rc = kf_fail(err, KF_ERR_MISSING, v == -2 ? "%s: more than one volume has this name: "
				"name it as wad/volume" : "%s: no such volume (kiln graph lists them)", opt->only[k]);
			goto done;
		}
		c.t[v].wanted = true;
	}
	for (uint32_t i = n; i-- > 0;) {
		const target *t = &c.t[c.order[i]];
		if (t->wanted)
			for (uint32_t k = 0; k < t->plan->dep_count; k++)
				c.t[t->plan->deps[k]].wanted = true;
	}
	/* the up-to-date check */
	uint32_t unwanted = 0;
	for (uint32_t i = 0; i < n; i++) {
		target *t = &c.t[c.order[i]];
		t->state = T_PENDING;
		if (t->checked ? t->checked_uptodate : up_to_date(&c, &old, t))
			t->state = T_UPTODATE;
		if (t->state != T_UPTODATE && !t->wanted) {
			t->state = T_UNWANTED; /* out of date, but no goal of this build */
			unwanted++;
			continue;
		}
		res->targets++;
		if (t->state == T_UPTODATE) {
			res->uptodate++;
			continue;
		}
		t->index = ++c.work_total;
	}
	char ep[4096];
	for (uint32_t i = 0; i < n; i++) {
		target *t = &c.t[c.order[i]];
		if (t->state == T_UPTODATE || t->state == T_UNWANTED)
			continue;
		char *diff = NULL;
		kp_explain changes = {0};
		bool have_changes = false;
		if (opt->explain || opt->dry_run) {
			t->record = kp_plan_record(c.plan, t->vol);
			if (!t->record) {
				rc = kf_nomem(err, "%s: its input record", t->plan->id);
				goto done;
			}
			const kp_log_target *lt = kp_buildlog_target(&old, t->plan->id);
			char *oldrec = NULL;
			if (lt) {
				char hex[65];
				kp_hash_hex(&lt->key, hex);
				snprintf(ep, sizeof ep, "%s/.kiln/entries/%s", opt->out_dir, hex);
				size_t sz;
				void *rec;
				kf_error rerr = {0};
				oldrec = kf_read_file_limited(ep, (size_t)64 << 20, &rec, &sz, &rerr) == 0 ? rec : NULL;
				if (rerr.id == KF_ERR_NOMEM) {
					if (err)
						*err = rerr;
					rc = -1;
					goto done;
				}
			}
			bool asked = true, oom = false;
			if (lt && !oldrec && strcmp(t->reason, "key changed") == 0) {
				/* changes.previous stays false */
				have_changes = true;
				diff = kf_strdup("  (no record of the previous inputs)\n");
			} else if ((strcmp(t->reason, "key changed") == 0 || !lt) && t->record) {
				oom = kp_explain_compute(oldrec, t->record, &changes) != 0;
				have_changes = !oom;
				diff = oom ? NULL : kp_explain_text(&changes);
			} else
				asked = false;
			free(oldrec);
			if (asked && !diff) {
				kp_explain_free(&changes);
				rc = kf_nomem(err, "%s: its explanation", t->plan->id);
				goto done;
			}
		}
		kp_build_event ev = {.kind = KP_BUILD_PLANNED, .id = t->plan->id, .key_hex = t->plan->key_hex,
			.index = t->index, .total = c.work_total, .reason = t->reason, .explain = diff,
			.changes = have_changes ? &changes : NULL};
		emit(&c, &ev);
		free(diff);
		kp_explain_free(&changes);
	}
	if (opt->dry_run)
		goto done;
	/* the build's estimate, before anything is opened: out of memory leaves nothing to close */
	if (eta_setup(&c, opt->jobs ? opt->jobs : 1, err) != 0) {
		rc = -1;
		goto done;
	}

	const char *cache_dir = opt->cache_dir;
	char cdir[4096];
	if (!cache_dir) {
		state_path(opt->out_dir, "cache", cdir, sizeof cdir);
		cache_dir = cdir;
	}
	bool cache_open = false;
	if (!opt->no_cache) {
		if (kp_cache_open(&c.cache, cache_dir, err) != 0) {
			rc = -1;
			goto done;
		}
		cache_open = true;
		kp_cache_set_salt(&c.cache, opt->cache_salt);
		/* the shared cache behind it (pipeline/build/remote.h): its failures are warnings */
		if (opt->remote && opt->remote->url) {
			kf_error rerr = {0};
			if (kp_remote_open(&c.cache.remote, opt->remote, &rerr) == 0)
				res->remote_used = true;
			else if (rerr.id == KF_ERR_NOMEM) {
				if (err)
					*err = rerr;
				kp_cache_close(&c.cache);
				rc = -1;
				goto done;
			} else if (opt->remote->warn) /* libcurl cannot start: a build without it */
				opt->remote->warn(opt->remote->user, rerr.msg);
		}
	}
	uint32_t jobs = opt->jobs ? opt->jobs : 1;
	uint32_t cores = opt->cores ? opt->cores : kp_cpu_count(); /* the affinity mask's: a Slurm
	                                                           task's CPUs, not the node's */
	c.threads_per_bake = cores / jobs ? cores / jobs : 1;
	res->threads_per_bake = c.work_total ? c.threads_per_bake : 0;
	if (c.eta_on) /* the prior is per thread */
		c.eta.prior = KP_ETA_PRIOR / c.threads_per_bake;
	if (c.work_total) {
		uint32_t nt = jobs < c.work_total ? jobs : c.work_total;
		pthread_t *th = kf_mallocarray(nt, sizeof *th);
		if (!th) /* nothing runs: every target is skipped, and no state is written */
			rc = kf_nomem(err, "%u build threads", nt);
		for (uint32_t i = 0; th && i < nt; i++)
			pthread_create(&th[i], NULL, worker, &c);
		for (uint32_t i = 0; th && i < nt; i++)
			pthread_join(th[i], NULL);
		free(th);
	}
	for (uint32_t i = 0; i < n; i++)
		if (c.t[i].state == T_PENDING)
			res->skipped++;
	if (opt->cancel && *opt->cancel)
		res->cancelled = true;

	/* wad outputs: the index lists keys, so it changes with any volume of the wad */
	kp_hash *keys = kf_calloc((size_t)n + 1, sizeof *keys);
	if (!keys && rc == 0)
		rc = kf_nomem(err, "the keys of %u volumes", n);
	for (uint32_t v = 0; keys && v < n; v++)
		keys[v] = c.t[v].plan->key;
	/* a volume whose bake failed (not one interrupted) has no outputs: files of an earlier
	 * build would be read by kiln sample and the runtime as if they were its bake */
	uint8_t *states = kf_calloc((size_t)n + 1, sizeof *states);
	if (!states && rc == 0)
		rc = kf_nomem(err, "the states of %u volumes", n);
	for (uint32_t v = 0; states && v < n; v++) {
		const target *t = &c.t[v];
		if (t->state != T_OK && t->state != T_UPTODATE)
			states[v] = KP_OUTPUT_OUT_OF_DATE;
		if (t->state != T_FAILED || t->fail_id == KF_ERR_CANCELLED)
			continue;
		states[v] = KP_OUTPUT_FAILED;
		char paths[NOUT][4096]; /* every file a volume can have, whatever it has now */
		for (int k = 0; k < NOUT; k++)
			kp_output_path(c.w, v, c.opt->out_dir, kp_volume_output_exts[k], paths[k], 4096);
		for (int k = 0; k < NOUT; k++)
			if (unlink(paths[k]) != 0 && errno != ENOENT && rc == 0)
				rc = kf_fail(err, KF_ERR_IO, "%s: cannot remove the output of a failed bake: %s",
					paths[k], strerror(errno));
	}
	kp_hash *runtime = kf_calloc((size_t)w->wad_count + 1, sizeof *runtime);
	/* the runtime part of each wad's record: the previous plan's for a wad whose files are
	 * unchanged (a function of them), else computed from its lights and instances */
	uint8_t *rt_need = kf_calloc((size_t)w->wad_count + 1, 1);
	if (rc == 0 && (!runtime || !rt_need))
		rc = kf_nomem(err, "the index records of %u wads", w->wad_count);
	for (uint32_t wi = 0; rc == 0 && wi < w->wad_count; wi++)
		rt_need[wi] = !kp_plan_state_runtime(&plan, wi, &runtime[wi]);
	if (rc == 0 && (kp_world_undefer(w, rt_need, err) != 0 || kp_output_wad_runtime_hashes(w, rt_need, runtime) != 0))
		rc = -1;
	for (uint32_t wi = 0; rc == 0 && wi < w->wad_count; wi++)
		kp_plan_state_set_runtime(&plan, wi, &runtime[wi]);
	free(rt_need);
	/* each wad's volumes, in volume order: one pass, not one a wad */
	uint32_t *wad_first = kf_mallocarray((size_t)w->wad_count + 1, sizeof *wad_first);
	uint32_t *vol_next = kf_mallocarray((size_t)n + 1, sizeof *vol_next);
	if (rc == 0 && (!wad_first || !vol_next))
		rc = kf_nomem(err, "the volumes of %u wads", w->wad_count);
	for (uint32_t wi = 0; rc == 0 && wi < w->wad_count; wi++)
		wad_first[wi] = UINT32_MAX;
	for (uint32_t v = n; rc == 0 && v-- > 0;) {
		vol_next[v] = wad_first[w->volumes[v].wad];
		wad_first[w->volumes[v].wad] = v;
	}
	for (uint32_t wi = 0; wi < w->wad_count && rc == 0; wi++) {
		const kp_wad *wad = &w->wads[wi];
		bool all_ok = true;
		kp_hasher h;
		kp_hasher_init(&h);
		kp_hasher_str(&h, "manifest", w->files[wad->file].path);
		kp_hasher_str(&h, "parent", wad->parent >= 0 ? w->wads[wad->parent].name : NULL);
		if (wad->sky_file >= 0) {
			kp_hasher_hash(&h, "sky", &w->files[wad->sky_file].hash);
			kp_hasher_str(&h, "sky_path", w->files[wad->sky_file].path);
		}
		kp_hasher_hash(&h, "runtime", &runtime[wi]);
		bool any_failed = false;
		for (uint32_t v = wad_first[wi]; v != UINT32_MAX; v = vol_next[v]) {
			if (c.t[v].state != T_OK && c.t[v].state != T_UPTODATE)
				all_ok = false;
			if (states && states[v] == KP_OUTPUT_FAILED)
				any_failed = true;
			kp_hasher_str(&h, "volume", c.t[v].plan->id);
			kp_hasher_hash(&h, "key", &c.t[v].plan->key);
		}
		kp_hash wk = kp_hasher_final(&h);
		if (any_failed) {
			/* the index says which volumes failed (their outputs are gone) and which this
			 * build left out of date; not logged, so the next build writes it again */
			if (undefer_one(w, wi, err) != 0 || kp_output_write_wad(w, wi, keys, states, opt->out_dir, err) != 0)
				rc = -1;
			continue;
		}
		if (!all_ok)
			continue;
		char id[2048], p0[4096], p1[4096];
		snprintf(id, sizeof id, "wad:%s", wad->name);
		snprintf(p0, sizeof p0, "%s/%s/index.json", opt->out_dir, wad->name);
		snprintf(p1, sizeof p1, "%s/%s/sky.json", opt->out_dir, wad->name);
		const char *pp[2] = {p0, p1};
		uint32_t np = wad->sky_file >= 0 ? 2 : 1;
		const kp_log_target *lt = kp_buildlog_target(&old, id);
		const char *why;
		if (!lt || !kp_hash_eq(&lt->key, &wk) || !outputs_same(&old, pp, np, opt->verify, &why, NULL, NULL)) {
			if (undefer_one(w, wi, err) != 0 || kp_output_write_wad(w, wi, keys, NULL, opt->out_dir, err) != 0) {
				rc = -1;
				break;
			}
		}
		if (kp_buildlog_add_target(&nl, id, &wk) != 0 && rc == 0)
			rc = kf_nomem(err, "%s: its build log record", id);
		for (uint32_t k = 0; k < np && rc == 0; k++)
			if (log_output(&nl, &old, pp[k], NULL, err) != 0)
				rc = -1;
	}
	free(keys);
	free(states);
	free(runtime);
	free(wad_first);
	free(vol_next);
	/* volumes: the key and the outputs' stats of every volume that is built */
	for (uint32_t i = 0; i < n; i++) {
		target *t = &c.t[c.order[i]];
		if (t->state == T_UNWANTED) {
			/* left as it was: so is what the last build recorded of it */
			const kp_log_target *lt = kp_buildlog_target(&old, t->plan->id);
			if (!lt)
				continue;
			if (kp_buildlog_add_target(&nl, t->plan->id, &lt->key) != 0 && rc == 0)
				rc = kf_nomem(err, "%s: its build log record", t->plan->id);
			char paths[NOUT][4096];
			output_paths(&c, t->vol, paths, NULL);
			for (int k = 0; k < NOUT; k++) {
				const kp_log_output *o = kp_buildlog_output(&old, paths[k]);
				if (o && kp_buildlog_add_output(&nl, paths[k], &o->st, &o->hash) != 0 && rc == 0)
					rc = kf_nomem(err, "%s: its build log record", paths[k]);
			}
			continue;
		}
		if (t->state != T_OK && t->state != T_UPTODATE)
			continue;
		if (kp_buildlog_add_target(&nl, t->plan->id, &t->plan->key) != 0 && rc == 0)
			rc = kf_nomem(err, "%s: its build log record", t->plan->id);
		char paths[NOUT][4096];
		output_paths(&c, t->vol, paths, NULL);
		for (uint32_t k = 0; k < kp_output_count(w, t->vol) && rc == 0; k++) {
			const kp_log_output *o = t->state == T_UPTODATE ? kp_buildlog_output(&old, paths[k]) : NULL;
			if (o) { /* found as the log has it by this build's check: not stat'ed again */
				if (kp_buildlog_add_output(&nl, paths[k], &o->st, &o->hash) != 0)
					rc = kf_nomem(err, "%s: its build log record", paths[k]);
			} else if (log_output(&nl, &old, paths[k], t->hashed ? &t->out_hash[k] : NULL, err) != 0)
				rc = -1;
		}
		if (t->state != T_OK)
			continue;
		/* the record of the inputs this key was made from, for the next --explain */
		snprintf(ep, sizeof ep, "%s/.kiln/entries/%s", opt->out_dir, t->plan->key_hex);
		if (file_exists(ep))
			continue;
		if (!t->record)
			t->record = kp_plan_record(c.plan, t->vol);
		if (rc == 0 && !t->record)
			rc = kf_nomem(err, "%s: its input record", t->plan->id);
		if (rc == 0 && (kp_mkdirs_below(opt->out_dir, ep, err) != 0 ||
			kf_write_atomic(ep, t->record, strlen(t->record), err) != 0))
			rc = -1;
	}
	/* a build that left targets out of date is not one the next build may skip */
	nl.complete = rc == 0 && res->failed == 0 && res->skipped == 0 && !res->cancelled && unwanted == 0;
	/* (OUT/.kiln may not exist yet when nothing was built: no lock, no record written) */
	if (rc == 0 && (kp_mkdirs_below(opt->out_dir, sp, err) != 0 || kp_statcache_save(&sc, sp, err) != 0))
		rc = -1;
	/* the wads this build flattened, for the next one to read back (pipeline/world/flatcache.h) */
	if (rc == 0 && w->flat_keys) {
		char fd[4096];
		state_path(opt->out_dir, "flat/x", fd, sizeof fd);
		if (kp_mkdirs_below(opt->out_dir, fd, err) != 0)
			rc = -1;
		fd[strlen(fd) - 2] = 0;
		if (rc == 0 && kp_world_flat_save(w, fd, err) != 0)
			rc = -1;
	}
	/* the scenes this build read, summarised for the next one (pipeline/world/scenecache.h) */
	if (rc == 0 && w->scene_cached) {
		char sd[4096];
		state_path(opt->out_dir, "scenes/x", sd, sizeof sd);
		if (kp_mkdirs_below(opt->out_dir, sd, err) != 0 || kp_world_scene_cache_save(w, err) != 0)
			rc = -1;
	}
	/* this plan, for the next build to start from (its keys hold whatever was built) */
	if (rc == 0 && kp_plan_state_save(&plan, pstate, opt->out_dir, &state_args, err) != 0)
		rc = -1;
	if (rc == 0 && kp_buildlog_save(lp, &nl, err) != 0)
		rc = -1;
	if (rc == 0 && opt->cache_size && cache_open) {
		kp_cache_gc_stats gs;
		if (kp_cache_gc(&c.cache, opt->cache_size, &gs, err) != 0)
			rc = -1; /* out of memory: the state is saved, the cache left as it was */
	}
	if (c.cache.remote) {
		kp_remote_get_stats(c.cache.remote, &res->remote);
		kp_remote_close(c.cache.remote);
		c.cache.remote = NULL;
	}
	if (cache_open)
		kp_cache_close(&c.cache);
	if (rc == 0 && (res->failed || res->skipped))
		rc = 1;
done:
	for (uint32_t v = 0; c.t && v < n; v++)
		free(c.t[v].record);
	free(c.t);
	if (c.eta_on)
		kp_build_eta_free(&c.eta);
	kp_plan_free(&plan);
	kp_plan_state_free(pstate_own);
	kp_buildlog_free(&nl);
	kp_buildlog_free(&old);
	kp_statcache_free(&sc);
	pthread_mutex_destroy(&c.mu);
	pthread_cond_destroy(&c.cv);
	if (marked)
		unlink(running); /* finished, whether it failed or not: nothing of it is half written */
	return rc;
}
