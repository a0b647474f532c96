/* plan.h - what a build of a world will do, computed once: for every GI volume its target id,
 * the bake options its settings resolve to, the higher-priority volumes it blends with, and
 * its key, in priority order. `kiln build` and `kiln bake` (both pipeline/build/build.h) and the
 * tests read the same plan, so the order, the options and the keys cannot differ between
 * them.
 *
 * Keys are computed highest priority first: a lower volume's key holds the keys of the
 * volumes it blends with (pipeline/build/key.h). */
#ifndef KILN_PLAN_H
#define KILN_PLAN_H

#include <stdint.h>

#include "formats/error.h"
#include "pipeline/bake/bake.h"
#include "pipeline/common/hash.h"
#include "pipeline/world/index.h"
#include "pipeline/world/world.h"

typedef struct kp_plan_options {
	const char *backend;    /* "cpu" or "vulkan": part of every key */
	uint32_t rays;          /* 0, or the ray directions of every volume (kiln bake --rays),
	                           in place of its settings'; the final gather follows it unless
	                           the volume sets final_gather_rays */
	bool preview;           /* kiln bake --preview: kp_bake_preview over them */
} kp_plan_options;

typedef struct kp_plan_target {
	uint32_t vol;           /* volume index in the world */
	char *id;               /* "wad/volume" */
	kp_bake_options bake;   /* resolved (kp_volume_bake_options, then the plan's options);
	                           threads, progress and cancel are the caller's */
	uint32_t *deps; uint32_t dep_count; /* higher-priority volumes it blends with, sorted */
	kp_hash key;
	char key_hex[65];
	kp_hash settings;       /* kp_plan_volume_settings (pipeline/build/planstate.h): kept in the
	                           plan's state to tell a changed volume from an unchanged one */
} kp_plan_target;

typedef struct kp_plan {
	const kp_world *w;
	kp_index ix;            /* the world's spatial index: over every instance, or in a plan
	                           made from a previous one over the wads that can reach a volume
	                           whose key it computes or that kp_plan_need marked */
	const char *backend;
	uint32_t count;         /* = w->volume_count */
	kp_plan_target *t;      /* by volume index */
	uint32_t *order;        /* volume indices by priority, highest first (ties by index) */
	uint8_t *fresh;         /* by volume: 1 when this plan computes its key and dependencies,
	                           0 when they are the previous plan's (pipeline/build/planstate.h) */
	uint8_t *need;          /* by volume: 1 when the caller will bake or explain it (kp_plan_need) */
	uint32_t fresh_count;   /* keys computed */
	bool incremental;       /* made from a previous plan */
	uint8_t *index_wads;    /* by wad: those the index holds (incremental; kp_plan_end computes
	                           it when the caller did not), owned */
	void *wadstate;         /* per-wad fingerprints and entries (planstate.c), owned */
} kp_plan;

/* Plans every volume of w. 0, or -1 with err (KF_ERR_NOMEM); free with kp_plan_free either
 * way. */
int kp_plan_make(const kp_world *w, const kp_plan_options *o, kp_plan *p, kf_error *err);

struct kp_plan_state;

/* kp_plan_make in two steps, from the previous plan old (NULL: in full). kp_plan_begin orders
 * the volumes, resolves their options and decides which keys to compute (p->fresh); the
 * others' keys and dependencies are old's, final already. The caller then sets p->need[v] for
 * each volume it will bake, explain or estimate (the index must reach it), and kp_plan_end
 * builds the index and computes the fresh keys. Both 0, or -1 with err (KF_ERR_NOMEM). */
int kp_plan_begin(const kp_world *w, const kp_plan_options *o, const struct kp_plan_state *old,
	kp_plan *p, kf_error *err);
int kp_plan_end(kp_plan *p, kf_error *err);

void kp_plan_free(kp_plan *p);

/* The volume whose target id is id ("wad/volume"), or whose name is id when that is unique;
 * -1 when there is none, -2 when a bare name is ambiguous. */
int64_t kp_plan_find(const kp_plan *p, const char *id);

/* Target v's input record for --explain (pipeline/build/explain.h), malloc'd; NULL when out
 * of memory (the caller reports it with kf_nomem). */
char *kp_plan_record(const kp_plan *p, uint32_t v);

#endif
