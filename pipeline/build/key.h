/* key.h - a GI volume's key: the hash of exactly what can change its bake (docs/design.md, "What a
 * GI volume's key covers").
 *
 * Entries (instances, lights) are hashed one by one and the entry hashes sorted before they
 * are combined, so the key depends on the set of inputs, not on the order files list them;
 * gather uses the same order so the bake's bytes depend on the set too. */
#ifndef KILN_KEY_H
#define KILN_KEY_H

#include <stdint.h>

#include "formats/error.h"
#include "pipeline/bake/bake.h"
#include "pipeline/common/hash.h"
#include "pipeline/world/index.h"
#include "pipeline/world/inputs.h"
#include "pipeline/world/world.h"

/* Bumped whenever a change to the baker or the output format changes output bytes (2: the
 * invalid-sample fill, footprint-averaged direct light, edge surfels, 8 bounces; 3: surfels
 * cut from welded surfaces, exact footprints, rays that see walls next to them; 4: ray
 * directions taken in golden-ratio order, pipeline/bake/lists.h kp_directions; 5: samples
 * inside geometry moved out before the bake, pipeline/volume/validity.h; 6: sliver surfels' rays
 * start at a neighbour's centroid, footprints a few ulps wider to a ray, pipeline/bake/surfel.h
 * KP_SURFEL_SLIVER and lists.h KP_FOOTPRINT_SLACK; 7: .kvol 1.1, whose header every volume's
 * file carries, formats/README.md). A change
 * to variable resolution's layout alone bumps KP_VARRES_LAYOUT_VERSION (pipeline/volume/varres.h)
 * instead, so uniform volumes keep their cache entries. */
#define KP_BAKER_VERSION "kiln-bake-7"
/* The reflection probes' rendering (pipeline/bake/probe.h): in the key of a volume that bakes
 * probes, bumped when their cubemaps' bytes change. */
#define KP_PROBE_RENDER_VERSION "kiln-probe-1"
/* How the bakers carry light through fog (pipeline/bake/fog.h: the grid of S, its taps, the
 * iteration): in the key field "fog" of volumes with fog only. */
#define KP_FOG_VERSION "kiln-fog-1"

/* The settings a volume's key covers, as one table of named fields: kp_volume_key_compute
 * hashes each field's name and text, and --explain's record (pipeline/build/explain.h) prints them
 * as "S <name> <text>", so the key and the explanation cannot drift apart. The text is exact
 * (integers in decimal, numbers as %.17g, which reads back to the same double). A field that
 * does not apply to the volume (variable resolution's on a uniform volume) is left out. */
enum { KP_KEY_FIELD_MAX = 32, KP_KEY_TEXT_MAX = 512 };
typedef struct kp_key_field {
	const char *name;            /* "rays", "final_gather_rays", "backend", ... */
	char text[KP_KEY_TEXT_MAX];
} kp_key_field;

/* Fills out (KP_KEY_FIELD_MAX entries) with volume vi's settings fields for backend ("cpu",
 * "vulkan") and the bake options bo it bakes with (pipeline/build/plan.h resolves them: the
 * volume's settings, kiln bake's --rays over them), returns the count. */
uint32_t kp_volume_key_fields(const kp_world *w, uint32_t vi, const char *backend,
	const kp_bake_options *bo, kp_key_field *out);

/* The settings part of volume vi's key: the hash of its kp_volume_key_fields. */
kp_hash kp_volume_key_settings(const kp_world *w, uint32_t vi, const char *backend,
	const kp_bake_options *bo);

typedef struct kp_key_part {
	const char *what;   /* "settings", "instances", "lights", "volume <id>" */
	kp_hash hash;
} kp_key_part;

/* The parts a key is made of, for --explain: settings, the instance set, the light set, each
 * higher-priority volume's key. Filled into parts (at least 3 + dep count entries). */
typedef struct kp_volume_key {
	kp_hash key;
	kp_hash settings, instances, lights;
	uint64_t instance_count, light_count;
} kp_volume_key;

/* Computes volume vi's key; dep_keys are the keys of the higher-priority volumes it blends
 * with (kp_volume_deps order), backend names the baker ("cpu", "vulkan"), bo the options it
 * bakes with (as for kp_volume_key_fields). 0, or -1 with err (KF_ERR_NOMEM: *out is then
 * not a key). */
int kp_volume_key_compute(const kp_world *w, const kp_index *ix, uint32_t vi, const char *backend,
	const kp_bake_options *bo, const kp_hash *dep_keys, uint32_t dep_count, kp_volume_key *out,
	kf_error *err);

#endif
