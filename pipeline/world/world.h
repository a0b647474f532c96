/* world.h - the flattened world: every wad loaded, refnodes resolved into instances.
 *
 * kp_world_load reads the top-level manifests, follows layers, refnodes (from manifests and
 * from glTF node extras) and stacked wads, and produces flat arrays: unique meshes (each
 * scene file is loaded once and its meshes shared by every instance), instances (mesh x world
 * transform x flags), lights and GI volumes in world space, and the file table with the
 * edges between files that `kiln graph` and `kiln query` print. Content hashes of meshes,
 * materials and textures are computed once here: they start every volume's key. */
#ifndef KILN_WORLD_H
#define KILN_WORLD_H

#include <stdbool.h>
#include <stdint.h>

#include "formats/error.h"
#include "formats/manifest.h"
#include "formats/scene.h"
#include "pipeline/common/hash.h"

typedef enum kp_file_kind {
	KP_FILE_MANIFEST, /* a *.wad.json */
	KP_FILE_SCENE,    /* a .gltf / .glb */
	KP_FILE_SKY,      /* a sky EXR */
	KP_FILE_KIND_COUNT
} kp_file_kind;

typedef enum kp_edge_kind {
	KP_EDGE_LAYER,    /* manifest -> scene it overlays */
	KP_EDGE_REFNODE,  /* manifest or scene -> prefab it instances */
	KP_EDGE_STACKED,  /* manifest -> wad that lives inside it */
	KP_EDGE_SKY,      /* manifest -> its sky EXR */
	KP_EDGE_KIND_COUNT
} kp_edge_kind;

/* What a stat says of a file, taken before it is read: the scene cache trusts an entry while
 * the file's stat is still this (docs/build.md, "The scene cache"). */
typedef struct kp_file_stamp {
	uint64_t size, ino;
	int64_t mtime_ns, ctime_ns;
	int64_t read_ns;   /* CLOCK_REALTIME just before the file was read */
	bool ok;
} kp_file_stamp;

typedef struct kp_file {
	char *path;        /* relative to the project root, '/'-separated: the name users see */
	char *abs;         /* as opened */
	kp_file_kind kind;
	kp_hash hash;      /* of the file's bytes (manifests, sky) or decoded content (scenes) */
	kf_manifest *manifest; /* KP_FILE_MANIFEST: parsed (owned) */
	kf_scene *scene;       /* KP_FILE_SCENE: loaded (owned); with summary set, only what
	                          flattening reads (nodes, mesh names and bounds, lights, cameras,
	                          warnings, the files it reads): its meshes have no primitives and
	                          it has no materials or images. kp_world_scene_data has them. */
	kp_hash *mesh_hashes;  /* KP_FILE_SCENE: content hash per mesh (owned) */
	uint64_t *mesh_tris;   /* KP_FILE_SCENE: triangles per mesh (owned) */
	bool summary;          /* KP_FILE_SCENE: scene came from the scene cache
	                          (kp_world_options.scene_cache), not from the file */
	bool root_limited;     /* KP_FILE_SCENE: the files it names must stay inside the root */
	kp_file_stamp stamp;   /* KP_FILE_SCENE: the file's stat before it was read (stamp.ok
	                          false: not taken), and when it was read */
	kf_scene *data;        /* KP_FILE_SCENE with summary: the scene read in full by
	                          kp_world_scene_data, or NULL (owned) */
	kf_error *data_error;  /* why kp_world_scene_data could not, once it failed (owned) */
} kp_file;

typedef struct kp_edge {
	uint32_t from, to; /* file indices */
	kp_edge_kind kind;
} kp_edge;

/* A unique mesh: one glTF mesh of one scene file, shared by all its instances. */
typedef struct kp_mesh {
	uint32_t file;     /* the scene file */
	uint32_t mesh;     /* index into that scene's meshes */
	kp_hash hash;      /* of its decoded geometry and its materials' content hashes */
	kf_aabb bounds;    /* local */
	uint64_t tri_count;
} kp_mesh;

/* The file sequence from a top-level wad down to the file that placed an object: what it
 * depends on besides its own content (dedup'd: a million cups in one nesting pattern share
 * one chain). */
typedef struct kp_chain {
	uint32_t *files; uint32_t file_count;
} kp_chain;

enum {
	KP_INST_EXCLUDED = 1u << 0,   /* exclude_from_bake: no surfels */
	KP_INST_TWO_SIDED = 1u << 1,
	KP_INST_BAKE_ONLY = 1u << 2,
	KP_INST_DO_NOT_BAKE = 1u << 3,
	KP_INST_MIRRORED = 1u << 4,   /* negative determinant: winding flips */
};

typedef struct kp_instance {
	double xf[12];     /* world transform, column-major 3x4 (the last row is 0 0 0 1) */
	uint32_t mesh;     /* index into kp_world.meshes */
	uint32_t chain;    /* index into kp_world.chains */
	uint16_t wad;      /* the wad it belongs to (index into kp_world.wads) */
	uint16_t flags;    /* KP_INST_* */
} kp_instance;

typedef struct kp_light {
	char *name;        /* node path within its scene, prefixed by the refnode path */
	uint32_t file;     /* scene file holding the light */
	uint32_t scene_light; /* index into that scene's lights */
	uint32_t chain;
	uint16_t wad;
	uint16_t flags;    /* KP_INST_BAKE_ONLY, KP_INST_DO_NOT_BAKE */
	char *category;    /* NULL = none */
	kf_mat4 world;
	kp_hash hash;      /* of its content in world space (type, colour, intensity, range,
	                      cones, position, direction) */
} kp_light;

typedef struct kp_volume {
	char *name;        /* unique within its wad; refnode-instanced volumes are prefixed
	                      "refnode/..." */
	uint16_t wad;
	uint32_t chain;
	uint32_t file;     /* the manifest or scene that authored it */
	kf_loc loc;        /* where (line 0 for glTF extras) */
	kf_gi_volume def;  /* as authored; def.transform replaced by the world transform */
	kf_bake_settings bake; /* defaults <- wad settings <- volume overrides, merged */
	char *sky_abs;     /* the wad's sky EXR (absolute path) or NULL */
	uint32_t probe_count; /* the reflection probes it bakes (kp_probe.volume == its index) */
} kp_volume;

/* A fog box (formats/manifest.h kf_fog), authored on a glTF node: the node's world transform
 * applied to [-1,1]^3 holds its fog, added to what else is there. */
typedef struct kp_fog_box {
	char *name;        /* the node's name, prefixed "refnode/..." like a volume's; unique in its wad */
	uint16_t wad;
	uint32_t file;     /* the scene that authored it */
	char *what;        /* "scene.gltf: node 'x'", for messages */
	kf_mat4 world, inv; /* its world transform, and that inverted (world to box-local) */
	kf_aabb bounds;    /* the box's world bounds */
	kf_fog def;
} kp_fog_box;

/* A reflection probe (formats/manifest.h kf_reflection_probe), authored on a glTF node. */
typedef struct kp_probe {
	char *name;        /* the node's name, prefixed "refnode/..." like a volume's; unique in its wad */
	uint16_t wad;
	uint32_t file;     /* the scene that authored it */
	char *what;        /* "scene.gltf: node 'x'", for messages */
	kf_mat4 world;     /* the node's world transform: the capture point is its translation; the
	                      probe's box (def.box) is it applied to [-1,1]^3 */
	kf_reflection_probe def;
	uint32_t volume;   /* the GI volume that serves the capture point, as the runtime picks
	                      (formats/sampler.h kf_sampler_pick: the highest priority whose box
	                      contains it, ties the lower index): it bakes the probe */
} kp_probe;

typedef struct kp_wad {
	char *name;
	uint32_t file;     /* its manifest */
	int32_t parent;    /* the wad it is stacked inside, -1 for a top-level wad */
	kf_bake_settings bake; /* defaults <- the manifest's bake */
	int32_t sky_file;  /* file index of its sky, -1 */
	bool has_fog;      /* its fog fills all of space for its volumes' bakes: its manifest's
	                      "fog", or a stacked wad's parent's when it has none */
	kf_fog fog;
	/* its own instances and lights (not its stacked wads'): one contiguous range each of
	 * kp_world.instances and kp_world.lights, as a wad's content is flattened in one go */
	uint64_t instance_first, instance_count;
	uint32_t light_first, light_count;
	/* what its own content is flattened from: the files its manifest's layers and refnodes
	 * reach (paths, kinds, content hashes, the decoded content of the meshes they place; not
	 * its stacked wads, nor its sky). The same fingerprint flattens to the same instances. */
	kp_hash fingerprint;
	kp_hash flat_key;  /* its entry in the flattened-wad cache (kp_world_options.flat_cache) */
	bool flat_hit;     /* its instances come from there, not expanded */
	uint64_t deferred; /* instances not loaded yet (kp_world_options.defer_*): its range is
	                      empty until kp_world_undefer appends them */
} kp_wad;

typedef struct kp_world_options {
	const char *root;      /* project root; NULL = search for the marker upwards */
	bool allow_outside_root; /* paths may leave the root (else only where a manifest
	                            says allow_outside_root) */
	uint64_t max_instances;  /* mesh instances the flattened world may hold; 0 =
	                            KP_MAX_INSTANCES. Past it the load fails (KF_ERR_LIMIT) naming
	                            the count, the wad and the file being expanded */
	const char *flat_cache;  /* a directory of flattened wads (kiln build: OUT/.kiln/flat), or
	                            NULL: a wad whose fingerprint has an entry there takes its
	                            instances from it instead of expanding its meshes (its lights
	                            and volumes are expanded as always); kp_world_flat_save writes
	                            the others */
	kp_hash flat_salt;       /* what else decides the entries (the kiln binary, the root) */
	/* wads (by name, with their fingerprint in the previous build's plan) whose instances,
	 * when they come from the flat_cache with that fingerprint, are only loaded on
	 * kp_world_undefer: a build whose edit cannot reach them never reads them */
	const char *const *defer_wads; const kp_hash *defer_fps; uint32_t defer_count;
	/* a directory of scene summaries (kiln build: OUT/.kiln/scenes), or NULL: a scene file
	 * whose entry there still matches its stat (and its buffers' and images') is not read;
	 * its summary stands in for it and kp_world_scene_data reads it when a bake needs its
	 * triangles. kp_world_scene_cache_save writes the entries of the scenes read. The entries
	 * are salted with flat_salt. */
	const char *scene_cache;
	int64_t scene_settle_ns; /* a file changed less than this before it was read is not
	                            remembered (its stat could repeat after another edit):
	                            0 = KP_SCENE_SETTLE_NS; at least KP_SCENE_SETTLE_MIN_NS */
} kp_world_options;

/* How long a file must have stood unchanged before it was read for its summary to be kept:
 * at least the filesystem's timestamp step (2 s on FAT, nanoseconds on ext4, xfs, btrfs,
 * tmpfs), so an edit after the read shows in its stat (git's "racily clean" entries). It
 * assumes the files' timestamps come from this machine's clock (a network filesystem whose
 * server clock lags it by more than this can defeat it). 2 s; tests may ask for down to
 * 20 ms. */
#define KP_SCENE_SETTLE_NS 2000000000ll
#define KP_SCENE_SETTLE_MIN_NS 20000000ll

/* The default instance limit: 10 million, about 1.1 GB of instances (kp_instance). */
#define KP_MAX_INSTANCES 10000000ull

/* How deep wads may stack inside each other (refnodes nest at most 256 levels too). */
#define KP_MAX_WAD_DEPTH 256u

/* The marker file whose directory is the project root. */
#define KP_PROJECT_MARKER "kiln.project"

typedef struct kp_world {
	char *root;        /* absolute project root */
	kp_file *files; uint32_t file_count;
	kp_edge *edges; uint32_t edge_count;
	kp_wad *wads; uint32_t wad_count;
	kp_mesh *meshes; uint32_t mesh_count;
	kp_instance *instances; uint64_t instance_count;
	kp_light *lights; uint32_t light_count;
	kp_volume *volumes; uint32_t volume_count;
	kp_probe *probes; uint32_t probe_count; /* in load order */
	kp_fog_box *fog_boxes; uint32_t fog_box_count; /* in load order */
	kp_chain *chains; uint32_t chain_count;
	uint64_t triangle_count; /* over all instances */
	char **warnings; uint32_t warning_count;
	bool flat_keys;    /* loaded with a flat_cache: every wad has its flat_key */
	bool scene_cached; /* loaded with a scene_cache */
	bool flat_damaged; /* kp_world_undefer found an entry damaged (and removed it): load again
	                      without the cache */
	void *internal;    /* lookup tables, owned */
} kp_world;

/* Loads the top-level manifests and everything they reach, validates and flattens. Returns 0,
 * or -1 with err naming file:line:col. *w must be freed with kp_world_free either way. */
int kp_world_load(const char *const *manifests, uint32_t manifest_count,
	const kp_world_options *opt, kp_world *w, kf_error *err);

void kp_world_free(kp_world *w);

/* Loads the deferred instances of the wads marked in wads[] (by wad index; NULL: all),
 * each checked whole first, appended at the end of w->instances (the wad's range set). 0, or -1
 * with err: KF_ERR_CORRUPT when an entry is damaged (it is removed and w->flat_damaged set:
 * nothing of the world is usable, load it again), KF_ERR_NOMEM. */
int kp_world_undefer(kp_world *w, const uint8_t *wads, kf_error *err);

/* Writes the flattened instances of every wad that did not come from the cache into dir
 * (kp_world_options.flat_cache, which must exist), one file a wad named by its flat_key,
 * atomically, and removes the entries no wad of w names. 0, or -1 with err. */
int kp_world_flat_save(const kp_world *w, const char *dir, kf_error *err);

/* Writes the summary of every scene file w read in full (not from the cache) into the
 * scene_cache it was loaded with (which must exist by now; salted with flat_salt), one file a
 * scene named by a hash of its path, atomically, when the scene and the files it reads had
 * stood unchanged for scene_settle_ns before they were read; when it wrote any, it removes the
 * entries no file of w names (pipeline/world/scenecache.h). Nothing for a world loaded without
 * a scene cache. 0, or -1 with err. */
int kp_world_scene_cache_save(const kp_world *w, kf_error *err);

/* Scene file fi in full, with its meshes' triangles, materials and decoded images: f->scene,
 * or for a summary, the file read now (once; safe from several threads) and checked against
 * the summary (the same meshes with the same content hashes). NULL with err when it cannot be
 * read, or KF_ERR_IO when it no longer holds what the build planned with (changed since). The world
 * is const to its readers; this only fills a cache in it. */
const kf_scene *kp_world_scene_data(const kp_world *w, uint32_t fi, kf_error *err);

/* The file index of a root-relative or absolute path, or -1. */
int32_t kp_world_find_file(const kp_world *w, const char *path);

/* World-space bounds of an instance. */
kf_aabb kp_instance_bounds(const kp_world *w, const kp_instance *inst);

/* Expands an instance's 3x4 transform to a kf_mat4. */
kf_mat4 kp_instance_matrix(const kp_instance *inst);

/* The reflection probes volume vi bakes (kp_probe.volume == vi), sorted by wad name then
 * probe name (the order of its probe cubemaps' layers): their indices into out (NULL: only
 * counted; else room for w->probe_count). Returns how many. */
uint32_t kp_volume_probes(const kp_world *w, uint32_t vi, uint32_t *out);

/* The fog boxes that reach volume vi's influence region (their bounds overlap it; a density of
 * 0 holds no fog), any wad's, sorted by wad name then name: their indices into out (NULL: only
 * counted; else room for w->fog_box_count). Returns how many. With its wad's fog (kp_wad
 * has_fog) they are the media of its bake, and its key's field "fog". */
uint32_t kp_volume_fog_boxes(const kp_world *w, uint32_t vi, uint32_t *out);

/* The world AABB of the volume's box (its transform applied to [-1,1]^3). */
kf_aabb kp_volume_bounds(const kp_volume *v);

/* The volume's influence region: world AABB of its box grown by the margin (metres). */
kf_aabb kp_volume_region(const kp_volume *v);

/* How far a light reaches for volume v, in metres: INFINITY for a directional light; a point
 * or spot light's authored range; without one (range 0), where its brightest channel's
 * illuminance I x max(colour) / d^2 falls to v's light_cutoff_lux:
 * sqrt(I x max(colour) / light_cutoff_lux), rounded to float; 0 when it gives no light. Both
 * kp_light_reaches and the bake (gather.c, the bake light's range) use it, so a light is a
 * volume's input exactly where it lights the volume. */
double kp_light_range(const kp_world *w, const kp_light *l, const kp_volume *v);

/* Whether a light can reach a volume's region: directional always; point and spot when the
 * region is within kp_light_range of the light (a range of 0, no light, reaches nothing);
 * category exclusions and do-not-bake by the volume's settings. */
bool kp_light_reaches(const kp_world *w, const kp_light *l, const kp_volume *v);

#endif
