/* planstate.h - the plan a build made, kept for the next one, so an edit costs what it touches
 * (docs/build.md, "An edit plans what it touches").
 *
 * OUT/.kiln/plan records, for every wad, its fingerprint (pipeline/world/world.h
 * kp_wad.fingerprint: the files its own content is flattened from and the decoded content of
 * their meshes; not its stacked wads, nor its sky), a hash of its lights and the bounds of its
 * instances; and for every volume its key, box and the higher-priority volumes it blends with.
 * Each wad's instance entries (entry hash and world bounds, sorted) are a content-addressed
 * file under OUT/.kiln/plan.d/, written when the wad changes.
 *
 * The next build compares: a wad whose fingerprint is unchanged flattens to the same
 * instances, so only the entries of changed wads are diffed against their old ones, and a
 * volume's key is computed again only when it is new or its settings hash (kp_volume_key_settings,
 * recorded per volume) changed, its region meets the old or new bounds of an entry that
 * differs, its box meets the old or new box of a volume added, removed or changed, or a volume
 * it blends with is computed again. The settings of every volume are computed again when any
 * wad changed (reflection probes reach a volume from any wad), and those of a volume with
 * probes on every build (the sky's content, in their key, is in no fingerprint). Every other key is the
 * recorded one: the same bytes a full plan computes (tests/scenario/t0026 edits a world at
 * random and compares with builds from scratch). A changed light, another kiln, backend, set
 * of wads, root or --rays/--preview plans in full. A clean wad's runtime hash (what its
 * index.json lists besides volumes) is recorded too, so a build need not read the instances
 * of a wad its edit does not reach (pipeline/world/world.h kp_world_undefer). */
#ifndef KILN_PLANSTATE_H
#define KILN_PLANSTATE_H

#include <stdbool.h>

#include "formats/error.h"
#include "pipeline/build/plan.h"
#include "pipeline/common/hash.h"

typedef struct kp_plan_state kp_plan_state;

/* Loads OUT/.kiln/plan. 0 with *out NULL when there is none, it was made for other arguments
 * (args: the build's, see build.c; NULL: any, for kp_plan_state_wad) or any part of it is
 * damaged: the plan is then made in full. -1 with err only when out of memory. */
int kp_plan_state_load(const char *out_dir, const kp_hash *args, kp_plan_state **out, kf_error *err);

void kp_plan_state_free(kp_plan_state *s);

/* True when s (loaded with args NULL) was made for the build arguments args. */
bool kp_plan_state_made_for(const kp_plan_state *s, const kp_hash *args);

/* Called by kp_plan_begin: compares the world with old (NULL: everything is fresh) and fills
 * p->fresh, and the keys and dependencies of the volumes that are not. 0, or -1 with err
 * (KF_ERR_NOMEM). */
int kp_plan_state_mark(const kp_plan_state *old, kp_plan *p, kf_error *err);

/* Writes p's state to OUT/.kiln/plan (and the entry files it names), atomically; nothing is
 * written when p computed no key and old is its state already. 0, or -1 with err. */
int kp_plan_state_save(const kp_plan *p, const kp_plan_state *old, const char *out_dir,
	const kp_hash *args, kf_error *err);

/* For kp_plan_end: *wads (malloc'd, by wad) marks the wads whose instances can reach a volume
 * that is fresh or needed. 0, or -1 when out of memory. */
int kp_plan_state_index_wads(const kp_plan *p, uint8_t **wads);

/* Frees p->wadstate. */
void kp_plan_state_wads_free(kp_plan *p);

/* A wad's runtime hash (pipeline/volume/output.h kp_output_wad_runtime_hashes) as the previous
 * plan has it, for a wad whose fingerprint is unchanged: true with *out, else false (the build
 * computes it). kp_plan_state_set_runtime records the one the build used, for the next. */
bool kp_plan_state_runtime(const kp_plan *p, uint32_t wi, kp_hash *out);
void kp_plan_state_set_runtime(kp_plan *p, uint32_t wi, const kp_hash *h);

/* The wads of a state, with their fingerprints: what the world's loader may defer
 * (pipeline/world/world.h kp_world_options.defer_wads). */
uint32_t kp_plan_state_wad_count(const kp_plan_state *s);
void kp_plan_state_wad(const kp_plan_state *s, uint32_t i, const char **name, kp_hash *fp);

/* What the state records of volume v's settings: the settings part of its key
 * (kp_volume_key_settings) and what reaches the key through the light set instead (its
 * exclude_categories). Equal, the volume's own definition did not change. */
kp_hash kp_plan_volume_settings(const kp_plan *p, uint32_t v);

/* The hash a state is filed under, from the build's arguments hash and what else decides the
 * keys: the options of the plan and the world's root. */
kp_hash kp_plan_state_args(const kp_hash *build_args, const kp_plan_options *o, const char *root);

#endif
