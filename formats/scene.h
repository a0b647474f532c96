/* scene.h - a glTF 2.0 / GLB scene as kiln reads it: what baking needs, decoded.
 *
 * Loaded by kf_scene_load (formats/gltf.cpp, the one C++ file: tinygltf with Draco). All
 * arrays are owned by the kf_scene and released by kf_scene_free. Indices into the arrays are
 * uint32; -1 (as int32) means "none". */
#ifndef KILN_SCENE_H
#define KILN_SCENE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "formats/error.h"
#include "formats/linalg.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Limits of a scene's node hierarchy (KF_ERR_LIMIT past them, naming the node): levels from
 * a root, and bytes of a node's path. Each node keeps its whole path, so without them a deep
 * chain costs memory quadratic in its depth. */
enum { KF_MAX_NODE_DEPTH = 256, KF_MAX_NODE_PATH = 4096 };
/* The most bytes one Draco-compressed primitive may decode to (its attributes at their
 * accessors' component sizes, and its indices): 1 GiB. */
#define KF_MAX_DECODED_MESH_BYTES (UINT64_C(1) << 30)

/* One triangle list: a glTF primitive in mode TRIANGLES (strips and fans are converted to
 * lists). Every attribute array has vertex_count entries; absent attributes are filled:
 * normals with flat face normals (vertices are then unwelded so each triangle has its own),
 * uvs with 0, colors with 1. */
typedef struct kf_primitive {
	uint32_t vertex_count;
	float *positions;  /* 3 per vertex, mesh-local metres */
	float *normals;    /* 3 per vertex, unit length */
	float *uvs;        /* 2 per vertex, TEXCOORD_n named by the material's baseColor texCoord */
	float *colors;     /* 4 per vertex, linear RGBA (COLOR_0) */
	uint32_t index_count; /* multiple of 3 */
	uint32_t *indices;
	int32_t material;  /* index into kf_scene.materials, -1 = glTF default material */
	bool had_normals;  /* false when normals were generated */
	bool was_draco;    /* decoded from KHR_draco_mesh_compression */
} kf_primitive;

typedef struct kf_mesh {
	char *name;        /* glTF name or "mesh<i>" */
	kf_primitive *primitives;
	uint32_t primitive_count;
	kf_aabb bounds;    /* mesh-local bounds of all primitives */
} kf_mesh;

/* A decoded image: RGBA 8-bit, rows top to bottom as glTF UV (0,0) is the top-left. */
typedef struct kf_image {
	char *name;
	uint32_t width, height;
	uint8_t *rgba;     /* width*height*4, sRGB-encoded as stored (base colour, emissive) */
} kf_image;

typedef struct kf_texture_ref {
	int32_t image;     /* index into kf_scene.images, -1 = none */
	uint32_t texcoord; /* TEXCOORD set */
	int32_t wrap_s, wrap_t; /* glTF sampler wrap (10497 repeat, 33071 clamp, 33648 mirror) */
	bool has_transform;     /* KHR_texture_transform: uv' = (x[0] u + x[1] v + x[2],
	                                                          x[3] u + x[4] v + x[5]) */
	float transform[6];     /* T(offset) R(rotation) S(scale) as the extension defines; the
	                           identity when has_transform is false */
} kf_texture_ref;

/* glTF's alphaMode: how the base colour's alpha (factor x texture x vertex colour) covers the
 * surface. */
typedef enum kf_alpha_mode {
	KF_ALPHA_OPAQUE, /* alpha ignored */
	KF_ALPHA_MASK,   /* opaque where alpha >= alpha_cutoff, a hole elsewhere (leaves, grates) */
	KF_ALPHA_BLEND,  /* alpha is the share of light the surface stops (docs/baker.md's rule) */
} kf_alpha_mode;

typedef struct kf_material {
	char *name;
	float base_color[4];       /* linear RGBA factor */
	kf_texture_ref base_color_texture;
	float emissive[3];         /* linear RGB factor, already multiplied by
	                              KHR_materials_emissive_strength */
	kf_texture_ref emissive_texture;
	bool double_sided;
	kf_alpha_mode alpha_mode;
	float alpha_cutoff;        /* MASK's threshold (glTF default 0.5) */
} kf_material;

typedef enum kf_light_type {
	KF_LIGHT_DIRECTIONAL, /* intensity in lux, shines along the node's -Z */
	KF_LIGHT_POINT,       /* intensity in candela */
	KF_LIGHT_SPOT,        /* intensity in candela, cone along the node's -Z */
	KF_LIGHT_TYPE_COUNT
} kf_light_type;

typedef struct kf_light {
	char *name;
	kf_light_type type;
	float color[3];        /* linear RGB */
	float intensity;       /* lux or candela */
	float range;           /* metres; 0 = infinite (glTF: undefined) */
	float inner_cone, outer_cone; /* radians, spot only */
} kf_light;

/* A glTF camera: what kiln render's --camera takes; no bake and no key reads it. */
typedef struct kf_camera {
	char *name;
	bool perspective;      /* false: orthographic (kiln render draws perspective only) */
	float yfov;            /* radians, perspective */
	float aspect;          /* aspectRatio, 0 when not given */
} kf_camera;

/* kiln's authoring data from a node's extras: {"kiln": {...}}. */
typedef struct kf_node_kiln {
	char *ref;             /* "ref": path of a prefab (wad manifest or scene file), or NULL */
	char *gi_volume_json;  /* "gi_volume": the object re-serialised as JSON text, or NULL;
	                          the manifest module parses it with the same schema as a
	                          manifest's gi_volumes entry (the box is the node's [-1,1]^3) */
	char *reflection_probe_json; /* "reflection_probe": the object as JSON text, or NULL
	                          (formats/manifest.h kf_reflection_probe_parse_extras) */
	char *fog_json;        /* "fog": a fog box, the object as JSON text, or NULL
	                          (formats/manifest.h kf_fog_parse_extras) */
	bool exclude_from_bake, two_sided, bake_only, do_not_bake;
	bool has_exclude_from_bake, has_two_sided, has_bake_only, has_do_not_bake; /* set at all */
	char *category;        /* a light's category ("fx", "cinematic", ...), or NULL */
} kf_node_kiln;

typedef struct kf_node {
	char *name;            /* glTF name or "node<i>" */
	char *path;            /* "/"-joined names from the scene root: the key layers overlay by */
	int32_t parent;        /* -1 for a root */
	kf_mat4 local;         /* from matrix or TRS */
	int32_t mesh;          /* -1 = none */
	int32_t light;         /* KHR_lights_punctual, -1 = none */
	int32_t camera;        /* -1 = none */
	kf_mat4 *instances;    /* EXT_mesh_gpu_instancing: per-instance local transforms */
	uint32_t instance_count; /* 0 = not instanced */
	kf_node_kiln kiln;
	bool hidden;           /* reserved for layer overrides ("visible": false) */
} kf_node;

typedef struct kf_scene {
	char *path;            /* as given to kf_scene_load */
	kf_mesh *meshes; uint32_t mesh_count;
	kf_material *materials; uint32_t material_count;
	kf_image *images; uint32_t image_count;
	kf_light *lights; uint32_t light_count;
	kf_camera *cameras; uint32_t camera_count;
	kf_node *nodes; uint32_t node_count;   /* only nodes of the default scene, parents
	                                          before children */
	char **warnings; uint32_t warning_count; /* "skipping X of Y: why", one per object */
	char **ignored; uint32_t ignored_count; /* extensions it uses that cannot change a diffuse
	                                           bake (KHR_materials_specular, ior, ...): not
	                                           warned, listed by kiln check --verbose */
	char **files; uint32_t file_count; /* the files it read besides itself (external buffers
	                                      and images), absolute and resolved, in order */
	char **opened; uint32_t opened_count; /* every path it opened those by (a URI joined to
	                                         the scene's folder, links not resolved), once */
	uint32_t *opened_file; /* opened[i] led to files[opened_file[i]] when it was read */
} kf_scene;

/* Loads a .gltf or .glb file (with its buffers and images) into *out. Returns 0, or -1 with
 * err set (the path and the object at fault). *out must be freed with kf_scene_free even on
 * failure (it is left empty then). */
int kf_scene_load(const char *path, kf_scene *out, kf_error *err);

/* The same, reading the files the scene names (buffers, images) only inside root (NULL =
 * anywhere): a URI that leads out of it, by "..", percent escapes or a symlink, fails with
 * KF_ERR_PATH naming the file and the root. */
int kf_scene_load_in(const char *path, const char *root, kf_scene *out, kf_error *err);

/* Releases everything kf_scene_load allocated. */
void kf_scene_free(kf_scene *scene);

#ifdef __cplusplus
}
#endif
#endif
