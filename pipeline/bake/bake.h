/* bake.h - the backend-neutral input and output of one GI volume bake.
 *
 * pipeline/flatten gathers, for one volume, the world-space triangles and lights that reach
 * its influence region into a kp_bake_scene; a backend (CPU reference: pipeline/bake/cpu/bake_cpu.c;
 * Vulkan: pipeline/bake/vulkan/bake_vk.c) bakes L1 SH at a list of world points; the independent path
 * tracer (tests/oracle) computes the same quantity by Monte Carlo.
 *
 * What is baked at a point x (the definition both the baker and the oracle follow):
 *  - RGB: incident radiance L(x, w) from analytic lights and emissive surfaces after any
 *    number of diffuse bounces, with the sky black;
 *  - A:   incident radiance from a uniform sky of radiance 1 (white) after diffuse bounces
 *         with the monochrome albedo (Rec.709 luminance of the RGB albedo); so A's band 0
 *         is the sky visibility plus the sky's bounce, and a new sky needs no rebake.
 * projected onto real L1 SH, coefficient c of channel ch:
 *    sh[c][ch] = integral over the sphere of L(x, w) Y_c(w) dw,
 *    Y_0 = 0.282095, Y_1 = 0.488603 w.y, Y_2 = 0.488603 w.z, Y_3 = 0.488603 w.x
 * (w is the direction the light comes from, world axes, glTF's +Y up). */
#ifndef KILN_BAKE_H
#define KILN_BAKE_H

#include <signal.h>
#include <stdbool.h>
#include <stdint.h>

#include "formats/error.h"
#include "formats/linalg.h"
#include "formats/scene.h"

#ifdef __cplusplus
extern "C" {
#endif

enum { KP_SH_COEFFS = 4, KP_SH_CHANNELS = 4, KP_SH_FLOATS = 16 };

typedef struct kp_bake_material {
	float base_color[4];          /* linear factor */
	const kf_image *base_texture; /* NULL = none; sampled at the triangle's uv (sRGB decoded) */
	float emissive[3];            /* linear radiance factor (W/sr/m^2 in kiln's units:
	                                 emitted radiance Le = emissive x emissive_texture) */
	const kf_image *emissive_texture;
	bool double_sided;
	/* per texture: its uv transform when has_*_uv (KHR_texture_transform, kf_texture_ref's
	 * layout; else the identity) and its sampler's wrap modes (glTF: 33071 clamp to edge,
	 * 33648 mirrored repeat; anything else, 0 included, repeat). Zeroed is untransformed and
	 * repeating. */
	bool has_base_uv, has_emissive_uv;
	float base_uv[6], emissive_uv[6];
	int32_t base_wrap[2], emissive_wrap[2];
	/* cut-outs (kf_alpha_mode): a point's alpha is base_color[3] x the vertex colour's alpha x
	 * the base texture's alpha at its uv. MASK: a hole where alpha < alpha_cutoff; BLEND: the
	 * surface stops the share alpha of the light crossing it (kp_tri_alpha) */
	kf_alpha_mode alpha_mode;
	float alpha_cutoff;
} kp_bake_material;

enum {
	KP_TRI_TWO_SIDED = 1u << 0,   /* surfels on both sides (material double-sided or flag) */
};

/* One world-space triangle with its vertex attributes. */
typedef struct kp_bake_tri {
	float p[3][3];      /* positions, metres */
	float n[3][3];      /* unit vertex normals; the front side is where they point */
	float uv[3][2];
	float color[3][4];  /* vertex colour, linear, multiplies the base colour */
	uint32_t material;  /* index into kp_bake_scene.materials */
	uint32_t flags;     /* KP_TRI_* */
} kp_bake_tri;

typedef struct kp_bake_light {
	kf_light_type type;
	double position[3];  /* world, point and spot */
	double direction[3]; /* unit, the direction the light travels (node -Z), directional/spot */
	float color[3];      /* linear RGB */
	float intensity;     /* lux (directional) or candela (point, spot) */
	float range;         /* metres, 0 = infinite; falloff windowed as glTF recommends:
	                        E = I/d^2 * clamp(1 - (d/range)^4, 0, 1)^2 */
	float cos_inner, cos_outer; /* spot cone, glTF's smooth attenuation between them */
} kp_bake_light;

/* A participating medium (fog, docs/baker.md "Fog"): extinction sigma_t(p) = sigma_t
 * (homogeneous, height 0) or sigma_t exp(-(p.y - y0) / height), scattering albedo RGB (the A
 * channel scatters with its Rec.709 luminance), isotropic phase function 1 / (4 pi); in all of
 * space (bounded false: a wad's fog) or inside a box (a fog box: to_box maps world points to
 * box-local ones, the box is [-1,1]^3 there). Media add up where they overlap. */
typedef struct kp_bake_fog {
	double sigma_t;     /* 1/m, >= 0 */
	float albedo[3];    /* sigma_s / sigma_t, in [0, 1] */
	double height;      /* > 0: the falloff's scale height (metres); 0: homogeneous */
	double y0;          /* the falloff's base height */
	bool bounded;
	double to_box[12];  /* bounded: world -> box-local, rows of a 3x4 affine map */
	kf_aabb bounds;     /* bounded: the box's world bounds */
} kp_bake_fog;

typedef struct kp_bake_scene {
	kp_bake_tri *tris; uint32_t tri_count;
	kp_bake_material *materials; uint32_t material_count;
	kp_bake_light *lights; uint32_t light_count;
	kp_bake_fog *fogs; uint32_t fog_count; /* media the light crosses (none: no fog, and the
	                     bake is the fog-free one byte for byte) */
	kf_aabb region;      /* influence region (world AABB of the box grown by the margin):
	                        baked at full detail; the triangles given are still the whole
	                        world (the CPU baker surfelizes what lies outside the region
	                        coarser with distance, settings.h), rays that miss them see sky */
} kp_bake_scene;

typedef struct kp_bake_options {
	/* an option left 0 takes the manifest's default (formats/manifest.h
	 * kf_bake_settings_defaults) */
	uint32_t rays;           /* ray directions (each also gives its opposite), 0 = 512 */
	uint32_t resolve_rays;   /* directions of the final gather at the points, 0 = 2 x rays
	                            (KP_RESOLVE_RAYS_MUL): the bounce passes' directions, whose
	                            point links come with theirs, and an independently rotated set
	                            of the rest (kp_resolve_directions). A surfel's radiance is an
	                            average over its gather, and a point sees many surfels: the
	                            points' own gather is where too few directions show (the sample
	                            house's interior: band 0 4.4% off the path tracer with 512, 2.9%
	                            with 1024). The extra lists hold only the texels with points
	                            (kp_lists_build_for_points) */
	double surfel_spacing;   /* metres, 0 = 0.1 (a volume's bake passes kp_volume_surfel_spacing) */
	uint32_t bounces;        /* surfel bounce passes before the final gather, 0 = default 8;
	                            use KP_BOUNCES_NONE for direct light only */
	uint64_t seed;           /* direction rotation and jitter, 0 = 1 */
	double target_error;     /* > 0: the final gather runs in rounds and stops once its estimate
	                            of the band-0 relative error over the points is at most this
	                            (settings.h kp_gather_rounds); 0: every resolve_rays direction */
	const uint8_t *estimate_skip; /* NULL, or per point: nonzero where the point is left out of
	                            target_error's estimate (a volume's samples inside geometry,
	                            which the fill replaces: their light is never seen) */
	uint32_t threads;        /* 0 = all cores; the result does not depend on it */
	/* Called from the baking thread as work completes (may be NULL). */
	void (*progress)(void *user, const char *stage, uint64_t done, uint64_t total);
	void *progress_user;
	volatile sig_atomic_t *cancel; /* polled; when non-zero the bake stops with
	                                  KF_ERR_CANCELLED (may be NULL) */
} kp_bake_options;

#define KP_BOUNCES_NONE 0xffffffffu
#define KP_RESOLVE_RAYS_MUL 2

typedef struct kp_bake_stats {
	uint64_t surfels, directions, points;
	uint64_t gather_directions; /* the final gather's directions (where target_error stopped it) */
	double gather_error;        /* its error estimate then (target_error set), else 0 */
	uint64_t surfel_direction_updates; /* surfels x directions x passes */
	uint32_t links_kept;        /* CPU baker: 2 every direction's links kept across the passes,
	                               1 the surfels' only (the points' made in the resolve), 0 none
	                               (lists rebuilt every pass): what the link budget allowed */
	double seconds;
} kp_bake_stats;

/* Bakes L1 SH (definition above) at point_count world points (3 doubles each) into
 * sh_out[point_count * 16], laid out [point][coefficient][channel]. Deterministic: the same
 * inputs give the same bytes for any thread count. Returns 0 or -1 with err. */
int kp_bake_cpu(const kp_bake_scene *scene, const double *points, uint32_t point_count,
	const kp_bake_options *opt, float *sh_out, kp_bake_stats *stats, kf_error *err);

/* Releases what a kp_bake_scene's builder allocated (tris, materials, lights, fogs arrays). */
void kp_bake_scene_free(kp_bake_scene *scene);

#ifdef __cplusplus
}
#endif
#endif
