/* sampler.h - the runtime lookup of baked GI in C: what an engine's shader does with the
 * textures (shaders/gi_sample.glsl is the same algorithm in GLSL), used by `kiln sample` and
 * as the reference the GLSL include is tested against.
 *
 * Sampling at world point p with surface normal n and normal offset d:
 *  1. q = p + normalize(n) * d (the seed: "offset the GI sample away from the receiving
 *     surface along the normal", which inflates objects so they sample outside themselves
 *     instead of their own occluded voxels);
 *  2. among the volumes whose box contains q, the highest priority wins (ties: the lower
 *     index, i.e. the earlier loaded), so the result is deterministic;
 *  3. q goes to the box's local space u in [-1,1]^3; the continuous voxel coordinate is
 *     x = (u + 1) / 2 * n - 1/2, clamped to [0, n - 1] (clamp to the edge voxel centres, which
 *     is what CLAMP_TO_EDGE linear filtering of the texture does); trilinear interpolation of
 *     the decoded texels (band 1 after scale and bias) gives the SH.
 *  3'. layout 1 (variable resolution, formats/README.md): per axis of n cells with the
 *     volume's inset r (kf_volume.inset; the cells' grid is the box less r of a cell at each
 *     face), x = ((u + 1) / 2 * n - r) * n / (n - 2r), clamped to [0, n]; the cell is floor(x) (the last one at the far face), t = x - cell
 *     in [0,1]; its INDR entry gives a k^3 block at an atlas offset whose samples sit on the
 *     cell's corners, so the texel coordinate is offset + t (k - 1) and the 8 texels blended
 *     are all in that block (at t = 1 the last interval with weight 1); band 1 decodes with
 *     the block's own scale and bias (BLKS). */
#ifndef KILN_SAMPLER_H
#define KILN_SAMPLER_H

#include <stdint.h>

#include "formats/error.h"
#include "formats/linalg.h"
#include "formats/volume.h"

#ifdef __cplusplus
extern "C" {
#endif

#define KF_SAMPLE_NONE (-1)

/* A box contains a point when its local coordinates are within 1 + KF_SAMPLER_EPS of the
 * centre on every axis (points on a face belong to it despite rounding). */
#define KF_SAMPLER_EPS 1e-9

typedef struct kf_sampler {
	kf_volume *volumes; uint32_t volume_count; /* in load order */
	kf_mat4 *world_to_local;                   /* inverse box transforms */
	float **decoded;                           /* per volume, voxels x 16 floats (bake layout) */
} kf_sampler;

typedef struct kf_gi_sample {
	int32_t volume;      /* index into kf_sampler.volumes, KF_SAMPLE_NONE: no volume contains
	                        the offset point (then everything below is zero) */
	kf_vec3 point;       /* the world point sampled: p + normalize(n) * offset */
	kf_vec3 local;       /* point in the chosen box's [-1,1]^3 */
	float sh[16];        /* [coef][RGBA], bake layout */
	double bounce[3];    /* irradiance of RGB at the normal */
	double sky_vis;      /* irradiance of A: what a white unit sky gives */
	double total[3];     /* bounce + the sky term (shmath.h); = bounce when no sky is given */
	/* where the point falls among the volume's samples: the interval of samples it lies in
	 * along each box axis, counted from the box's low face (layout 0: the lower voxel of the
	 * 8 blended; layout 1: its cell x (k - 1) + the interval inside the cell's block), and the
	 * distance between samples there along each axis, in metres (layout 0: the box's edge /
	 * dims; layout 1: the cell's edge / (k - 1)) */
	uint32_t lattice[3];
	double spacing[3];
} kf_gi_sample;

/* Loads count .kvol files into s (zeroed first) in order. -1 with err naming the file
 * (KF_ERR_NOMEM when out of memory); s is then empty (what it had loaded is freed). */
int kf_sampler_load(kf_sampler *s, const char *const *paths, uint32_t count, kf_error *err);

/* Adds a volume already in memory (encoded): its contents move into s and *v is zeroed. */
int kf_sampler_add(kf_sampler *s, kf_volume *v, kf_error *err);

/* Index of the volume that serves world point q (no offset applied), or KF_SAMPLE_NONE. */
int32_t kf_sampler_pick(const kf_sampler *s, kf_vec3 q);

/* Samples at p with normal n (need not be unit; zero = no offset and irradiance for +Y),
 * offset by normal_offset metres; sky_rgb is the sky's radiance SH [coef][RGB] or NULL. Returns out->volume. */
int32_t kf_sampler_sample(const kf_sampler *s, kf_vec3 p, kf_vec3 n, double normal_offset,
	const float sky_rgb[4][3], kf_gi_sample *out);

/* kf_sampler_sample's flags: KF_SAMPLE_CHARACTER turns the normal offset off (the seed's
 * G-buffer bit: characters and other dynamic receivers, which are no part of the bake, would
 * push their sample out of the space they stand in). */
enum { KF_SAMPLE_CHARACTER = 1u << 0 };

/* The volumes an engine binds for a frame: the max (at most 64) whose boxes are nearest the
 * view position (distance from it to the box, 0 inside; ties: higher priority, then load
 * order), written to out in the order the runtime walks them: priority highest first, ties
 * in load order. Returns how many (fewer when s holds fewer). No allocation. */
uint32_t kf_sampler_nearest(const kf_sampler *s, kf_vec3 view, uint32_t max, int32_t *out);

/* kf_sampler_sample over ids[0..n) alone, in that order (kf_sampler_nearest's): the first
 * whose box contains the offset point serves it, as gi_sample.glsl's GI_WALK4 walks its bound
 * volumes. flags: KF_SAMPLE_*. */
int32_t kf_sampler_sample_among(const kf_sampler *s, const int32_t *ids, uint32_t n, kf_vec3 p,
	kf_vec3 nrm, double normal_offset, uint32_t flags, const float sky_rgb[4][3], kf_gi_sample *out);

/* Cubemap normalization (shaders/gi_sample.glsl gi_probe_scale, the same arithmetic): the
 * factor a reflection probe's cubemap texels take at a receiver whose total irradiance on its
 * normal n (unit) is gi[3] (kf_gi_sample.total): gi / E_probe(n) per channel, E_probe the
 * irradiance of the probe's softened SH probe_sh [coef][RGB] on n, at least
 * KF_PROBE_FLOOR x the luminance of the probe's mean irradiance (pi Y0 probe_sh[0]); 1 for a
 * black probe. */
#define KF_PROBE_FLOOR 0.0625

/* A runtime fog's light from the GI (shaders/gi_sample.glsl gi_fog_inscatter, the same
 * arithmetic; docs/engine.md section 7): the radiance a fog scatters per unit of scattering
 * coefficient at a point whose SH is sh [coef][RGBA] (kf_gi_sample.sh), under a sky of SH
 * sky_rgb (NULL: none): Y0 sh0.rgb + Y0^2 sh0.a sky0, RGB into out. */
void kf_fog_inscatter(const float sh[16], const float sky_rgb[4][3], double out[3]);
void kf_probe_scale(const double gi[3], const float probe_sh[4][3], const double n[3],
	double out[3]);

void kf_sampler_free(kf_sampler *s);

#ifdef __cplusplus
}
#endif
#endif
