/* manifest.h - wad manifests (*.wad.json): the schema is in manifests/README.md.
 *
 * kf_manifest_load parses one manifest file; it does not follow references (layers, refnodes,
 * stacked wads are paths, resolved and loaded by pipeline/flatten). Every value keeps the
 * source position it came from (kf_loc) so later stages can report "file:line:col".
 * All strings and arrays are owned by the manifest and released by kf_manifest_free. */
#ifndef KILN_MANIFEST_H
#define KILN_MANIFEST_H

#include <stdbool.h>
#include <stdint.h>

#include "formats/error.h"
#include "formats/linalg.h"

#ifdef __cplusplus
extern "C" {
#endif

/* A position in a source file, 1-based; line 0 means "no position" (e.g. glTF extras, which
 * are named by their node instead). */
typedef struct kf_loc {
	const char *path; /* points into the owning manifest's path */
	int line, col;
} kf_loc;

/* Flags that refnodes, nodes and volumes carry; "has_" says the value was authored, so an
 * unset flag inherits from the parent instead of overriding it with false. */
typedef struct kf_flags {
	bool exclude_from_bake, two_sided, bake_only, do_not_bake;
	bool has_exclude_from_bake, has_two_sided, has_bake_only, has_do_not_bake;
} kf_flags;

/* Bake settings; has_* marks the authored ones so per-volume overrides merge field by field
 * over the wad's settings, which merge over kiln's defaults (kf_bake_settings_defaults). */
typedef struct kf_bake_settings {
	uint32_t rays;            /* ray directions, default 512 */
	uint32_t final_gather_rays; /* directions of the final gather at the volume's samples,
	                              0 (the default) = 2 x rays */
	double surfel_spacing;    /* metres between surfels; unauthored (has_surfel_spacing false) a
	                             volume bakes at a quarter of its voxel_size (kp_volume_surfel_spacing) */
	double margin;            /* metres the influence region extends beyond the box, default 2 */
	uint32_t bounces;         /* surfel-only bounce passes before the final gather, default 8 */
	uint64_t seed;            /* for the direction rotation and jitter, default 1 */
	char *sky;                /* sky EXR path, relative to the manifest; NULL = none */
	kf_loc sky_loc;
	char **exclude_categories; uint32_t exclude_category_count; /* light categories left out */
	double light_cutoff_lux;  /* illuminance (lux) below which a point or spot light without a
	                             range is taken to end: its reach is sqrt(I x max colour / this)
	                             (pipeline/world/world.h kp_light_range), default 0.1 */
	double target_error;      /* the final gather stops once its estimate of the volume's band-0
	                             relative error is at most this (docs/baker.md, "A final gather
	                             that stops"): 0 (the default) gathers every final_gather_rays
	                             direction; at most 1 */
	bool has_rays, has_final_gather_rays, has_surfel_spacing, has_margin, has_bounces, has_seed, has_sky,
		has_exclude_categories, has_light_cutoff_lux, has_target_error;
} kf_bake_settings;

/* The default light_cutoff_lux: 0.1 lux, about a full moon's illuminance (manifests/README.md
 * says why). */
#define KF_LIGHT_CUTOFF_LUX 0.1

/* Fills *s with kiln's defaults and every has_ flag false. */
void kf_bake_settings_defaults(kf_bake_settings *s);

/* Copies every authored field of over into base (strings duplicated). Returns 0, or -1 with
 * KF_ERR_NOMEM when a string could not be copied; base is then still valid and freeable
 * (the fields before the failing one merged, that one and the rest as they were). */
int kf_bake_settings_merge(kf_bake_settings *base, const kf_bake_settings *over, kf_error *err);

/* Releases the strings and arrays of a settings value. */
void kf_bake_settings_free(kf_bake_settings *s);

/* The largest memory_budget a volume may ask for (1 GiB of SH textures: 54 million voxels
 * compressed; the bake holds several times that in floats). A larger space is several
 * volumes. */
#define KF_MAX_MEMORY_BUDGET (INT64_C(1) << 30)

typedef struct kf_gi_volume {
	char *name;
	kf_loc loc;
	kf_mat4 transform;        /* the box is this transform applied to the cube [-1,1]^3 */
	int32_t priority;         /* higher wins where volumes overlap, default 0 */
	double voxel_size;        /* metres per voxel, default 1.0 */
	uint64_t memory_budget;   /* bytes for the SH textures, default 8 MiB, at most
	                             KF_MAX_MEMORY_BUDGET */
	bool variable_resolution; /* default false */
	double indirection_cell;  /* variable resolution: indirection cell edge, metres, default 4 */
	uint32_t max_block;       /* variable resolution: largest block edge in samples (2, 3, 5
	                             or 9), default 9 */
	bool compression;         /* band 1 as 8-bit min/max, default true */
	bool band0_full_float;    /* band 0 as 32-bit float instead of half, default false */
	kf_bake_settings bake;    /* per-volume overrides (only has_ fields apply) */
} kf_gi_volume;

typedef struct kf_refnode {
	char *name;
	kf_loc loc;               /* of its "ref" string: where a missing file or a cycle is reported */
	char *ref;                /* path of a wad manifest or a .gltf/.glb, relative to the manifest */
	kf_mat4 transform;
	kf_flags flags;
	char *category;           /* light category applied to the prefab's lights, or NULL */
} kf_refnode;

typedef struct kf_path_ref {
	char *path;               /* as written, relative to the manifest */
	kf_loc loc;
} kf_path_ref;

/* Fog, a participating medium the light of the bake crosses (docs/baker.md, "Fog"): a wad
 * manifest's "fog" fills all of space for the bakes of its GI volumes; a glTF node's extras
 * {"kiln": {"fog": {...}}} make a fog box, the node's [-1,1]^3, whose density adds to the
 * wad's inside it (for every volume whose influence region it reaches). Keys:
 *   density         extinction sigma_t in 1/m (at falloff_base when there is a falloff),
 *                   required, 0 or KF_FOG_DENSITY_MIN..KF_FOG_DENSITY_MAX
 *   albedo          single-scattering albedo [r, g, b], each 0..1 (default [1, 1, 1]: a fog
 *                   that scatters all it stops)
 *   falloff_height  metres, >= KF_FOG_FALLOFF_MIN: the density is density x exp(-(y - falloff_base) /
 *                   falloff_height), an exponential height fog; absent: homogeneous
 *   falloff_base    metres, the height the density is given at (default 0) */
#define KF_FOG_DENSITY_MAX 100.0
#define KF_FOG_DENSITY_MIN 1e-6  /* a density above 0 is at least this (the bakers' floats) */
#define KF_FOG_FALLOFF_MIN 1e-3  /* metres: a thinner layer is a step, not a falloff */
typedef struct kf_fog {
	double density;
	double albedo[3];
	double falloff_height; /* 0: homogeneous */
	double falloff_base;
} kf_fog;

/* Parses a node's fog extras (JSON text); what names the node for messages. 0, or -1 with err
 * (KF_ERR_SYNTAX, KF_ERR_SCHEMA). */
int kf_fog_parse_extras(const char *what, const char *json, kf_fog *out, kf_error *err);

typedef struct kf_manifest {
	char *path;               /* as given to kf_manifest_load */
	char *name;
	kf_loc name_loc;
	kf_path_ref *layers; uint32_t layer_count;
	kf_refnode *refnodes; uint32_t refnode_count;
	kf_path_ref *wads; uint32_t wad_count;     /* stacked wads inside this one */
	kf_gi_volume *volumes; uint32_t volume_count;
	kf_bake_settings bake;
	bool allow_outside_root;  /* "allow_outside_root": paths may leave the project root */
	bool has_fog;             /* "fog": the wad's fog (kf_fog above) */
	kf_fog fog;
	kf_loc fog_loc;
} kf_manifest;

/* Parses the manifest at path. On error returns -1 with err = "path:line:col: what"; *out is
 * left empty but must still be passed to kf_manifest_free. */
int kf_manifest_load(const char *path, kf_manifest *out, kf_error *err);

/* Same, from a buffer (path used only for messages and relative paths). */
int kf_manifest_parse(const char *path, const char *text, size_t len, kf_manifest *out,
	kf_error *err);

/* A reflection probe, authored as a glTF node's extras {"kiln": {"reflection_probe": {...}}}:
 * captured at the node's world position; the bake renders its radiance cubemap from the GI
 * volume that serves that point (pipeline/bake/probe.h) and the runtime normalizes it by the
 * GI (docs/engine.md). Keys, all optional:
 *   resolution      texels a cube face side, a power of two in 4..256 (default 32)
 *   desaturate      0..1: the probe SH's colour pulled towards its luminance (default 0.5)
 *   directionality  0..1: the probe SH's band 1 kept (default 0.5)
 *   box             true: the node's [-1,1]^3 is the probe's box for the runtime (its
 *                   influence or parallax volume), recorded in index.json (default false) */
enum { KF_PROBE_RESOLUTION_MIN = 4, KF_PROBE_RESOLUTION_MAX = 256, KF_PROBE_RESOLUTION_DEFAULT = 32 };
#define KF_PROBE_DESATURATE_DEFAULT 0.5
#define KF_PROBE_DIRECTIONALITY_DEFAULT 0.5
typedef struct kf_reflection_probe {
	uint32_t resolution;
	double desaturate, directionality;
	bool box;
} kf_reflection_probe;

/* Parses a node's reflection_probe extras (JSON text); what names the node for messages
 * ("scene.gltf: node 'hall_probe'"). 0, or -1 with err (KF_ERR_SYNTAX, KF_ERR_SCHEMA). */
int kf_reflection_probe_parse_extras(const char *what, const char *json, kf_reflection_probe *out,
	kf_error *err);

/* Parses a GI volume from a glTF node's extras ("gi_volume" object as JSON text), with the
 * same keys and defaults as a manifest's gi_volumes entry except that the transform comes
 * from the node (transform keys are an error there). what names the node for messages
 * ("scene.glb: node 'hall_gi'"). */
int kf_gi_volume_parse_extras(const char *what, const char *json, kf_gi_volume *out,
	kf_error *err);

/* The rule for every name that becomes a path component of the outputs (wads, volumes,
 * refnodes): [A-Za-z0-9_.-]+, not "." or "..". 0, or -1 with err: "<what>: <why>". */
int kf_name_check(const char *what, const char *name, kf_error *err);

void kf_gi_volume_free(kf_gi_volume *v);
void kf_manifest_free(kf_manifest *m);

#ifdef __cplusplus
}
#endif
#endif
