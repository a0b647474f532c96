/* build.h - the incremental build: every GI volume is a target, rebuilt when, and only when,
 * its key changes (docs/design.md, "What a GI volume's key covers"), its outputs fetched from the
 * content-addressed cache when some earlier build made them.
 *
 * A target is up to date when the build log holds its key and its output files are
 * stat-identical to what the log recorded; else its outputs come from the cache (event
 * CACHED), else it bakes (STARTED, then FINISHED or FAILED). Volumes bake higher priority
 * first: a lower one blends in their outputs (pipeline/volume/blend.h). State lives in OUT/.kiln/:
 * log (buildlog.h), stat (statcache.h), entries/<key> (explain.h), lock (lock.h), and the
 * cache at OUT/.kiln/cache unless another is named. Events are delivered one at a time (under
 * the build's mutex), so the callback need not lock. */
#ifndef KILN_BUILD_H
#define KILN_BUILD_H

#include <signal.h>
#include <stdbool.h>
#include <stdint.h>

#include "formats/error.h"
#include "pipeline/build/explain.h"
#include "pipeline/build/remote.h"
#include "pipeline/common/hash.h"
#include "pipeline/world/world.h"

typedef enum kp_build_ev {
	KP_BUILD_PLANNED,   /* a target that is not up to date (dry run: what would happen) */
	KP_BUILD_STARTED,   /* a bake began */
	KP_BUILD_PROGRESS,  /* a bake's progress (stage, done/total) */
	KP_BUILD_FINISHED,  /* a bake's outputs are written */
	KP_BUILD_CACHED,    /* outputs materialised from the cache, no bake */
	KP_BUILD_FAILED,
	KP_BUILD_EV_COUNT
} kp_build_ev;

typedef struct kp_build_event {
	kp_build_ev kind;
	const char *id;        /* "wad/volume" */
	const char *key_hex;   /* the target's key */
	uint32_t index, total; /* 1-based position among the targets with work, their count */
	double seconds;        /* FINISHED/FAILED/CACHED: time of this target; PROGRESS: so far */
	double fraction;       /* PROGRESS: how much of this bake is done by time, 0..1 (progress.h) */
	double left;           /* PROGRESS: seconds it has left (kp_bake_eta), < 0 not known yet */
	double build_left;     /* PROGRESS, FINISHED, CACHED, FAILED: seconds the whole build has
	                          left, queued volumes included (pipeline/build/eta.h); < 0 for
	                          the other events and a dry run */
	const char *stage; uint64_t done, work; /* PROGRESS */
	const char *reason;    /* PLANNED: "new", "key changed", "forced", "output missing",
	                          "output modified" */
	const char *explain;   /* PLANNED with explain: the input diff, "  line\n"... */
	const kp_explain *changes; /* PLANNED with explain: the same diff, structured */
	bool cache_corrupt;    /* STARTED: a cache entry for the key failed its hash */
	const char *warning;   /* FINISHED: what looks wrong with the bake (an enclosed volume
	                          that sees sky: kp_volume_bake_leaks), else NULL */
	const char *summary;   /* FINISHED: what was baked ("21x11x21 voxels, 104710 surfels,
	                          512 directions, 16.2 s; SH ... bytes, irradiance error ...") */
	const kf_error *err;   /* FAILED */
} kp_build_event;

typedef struct kp_build_options {
	const char *out_dir;        /* required */
	const char *cache_dir;      /* NULL = OUT/.kiln/cache */
	uint64_t cache_size;        /* bytes; 0 = no limit */
	uint32_t jobs;              /* parallel bakes, 0 = 1 */
	uint32_t cores;             /* threads in all, 0 = online CPUs; each bake gets
	                               max(1, cores / jobs) */
	bool keep_going, dry_run, explain;
	const char *const *wads; uint32_t wad_count; /* as given: part of the command-line hash */
	const char *root; bool allow_outside_root;
	void (*event)(void *user, const kp_build_event *ev);
	void *user;
	volatile sig_atomic_t *cancel;
	bool vulkan;                /* bake with kp_bake_vk instead of kp_bake_cpu (the backend
	                               is part of every key: the two agree within a tolerance,
	                               not to the bit) */
	/* kiln bake: every goal rebuilt however up to date (force), the cache neither read nor
	 * written (no_cache), the goals named (only: "wad/volume" ids or unique volume names; none
	 * = every volume; the higher-priority volumes a goal blends with are built too when they
	 * are out of date, the rest are left as they are), and the ray directions of every
	 * volume in place of its settings' (rays; part of the keys, pipeline/build/plan.h) */
	bool force, no_cache;
	/* kiln build --verify: an output is up to date only when its bytes still hash to what the
	 * log recorded (by default its stat is trusted: size, mtime and inode) */
	bool verify;
	const char *const *only; uint32_t only_count;
	uint32_t rays;
	bool preview;               /* kiln bake --preview (pipeline/bake/settings.h kp_bake_preview);
	                               the summary says so */
	/* the shared cache behind the local one (pipeline/build/remote.h; NULL or a NULL url:
	 * none), opened for the build when the cache is used; and the salt of the action keys
	 * entries are filed under, local and remote (NULL or "": none; pipeline/build/cache.h) */
	const kp_remote_options *remote;
	const char *cache_salt;
	/* kiln build --shard I/N: only the volumes pipeline/build/shard.h deals to shard I of N
	 * are goals (the rest are left as they are, as kiln bake's unnamed volumes); 0: all */
	uint32_t shard_index, shard_count;
	/* the previous plan (OUT/.kiln/plan) when the caller loaded it already, for any arguments
	 * (pipeline/build/planstate.h; it is used only when made for this build's): not read
	 * again. NULL: the build reads it itself. Not freed by the build. */
	const struct kp_plan_state *plan_state;
	const char *fail_volume;      /* test hook: this target's bake fails */
	const char *interrupt_volume; /* test hook: the build is cancelled when this one starts */
} kp_build_options;

typedef struct kp_build_result {
	uint32_t targets, uptodate, cached, baked, failed, skipped;
	uint32_t threads_per_bake;  /* each bake's threads (0: nothing was to bake) */
	uint32_t keys_computed;     /* keys the plan computed (the rest: the previous plan's) */
	uint32_t wads_flat_cached;  /* wads whose instances the world read from the flattened-wad
	                               cache (kp_wad.flat_hit) */
	uint32_t scenes_summarised; /* scene files not read: their summaries stood in for them
	                               (pipeline/world/scenecache.h) */
	uint32_t wads_untouched;    /* wads whose instances this build never needed: deferred by
	                               the loader and left unread (kp_world_undefer) */
	bool cancelled;
	bool remote_used;           /* a remote was opened: its counts in remote */
	kp_remote_stats remote;
} kp_build_result;

/* The hash of what of the command line reaches outputs (wads and root as they resolve, so
 * the same relative path from another directory is another world; backend). */
kp_hash kp_build_args_hash(const kp_build_options *opt);

/* The no-op check, without loading the world: true when the log's command line matches and
 * every recorded input and output is unchanged. Updates the stat cache for inputs touched
 * but not edited. False also when out of memory (the build then runs, and reports it if it
 * recurs); the stat cache is then left as it was. */
bool kp_build_is_noop(const kp_build_options *opt);

/* The wads of the last build in out_dir, resolved to absolute paths when it ran (malloc'd
 * array of malloc'd strings; count in *n), for `kiln build` with none named; NULL when there
 * is no log (err untouched), or NULL with err (KF_ERR_NOMEM) when out of memory. */
char **kp_build_last_wads(const char *out_dir, uint32_t *n, kf_error *err);

/* Builds every volume of w that is not up to date (opt->dry_run: only reports the plan).
 * w is written only to load the instances a loader deferred (kp_world_undefer) where the plan
 * needs them.
 * Returns 0 when every target is built, 1 when some failed (details in events and *res;
 * a target that ran out of memory fails with KF_ERR_NOMEM, and so do the ones that blend
 * with it), -1 with err on an error of the build itself (state or cache I/O, out of memory:
 * the build log and the stat cache are then not written, so OUT's state records nothing
 * this build did not finish). */
int kp_build_run(kp_world *w, const kp_build_options *opt, kp_build_result *res,
	kf_error *err);

/* (kp_volume_output_exts, the output file extensions of a volume target: pipeline/volume/output.h) */

#endif
