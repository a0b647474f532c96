/* probe.h - reflection probes: a low-resolution radiance cubemap of the baked scene seen from a
 * capture point, and its L1 SH, which the runtime uses to normalize the cubemap by the GI
 * (the seed's "cubemap normalization", which it notes ends up as Lazarov 2013's: a cubemap sees
 * the bright block, not the dark corner it is applied in, so its texels are scaled by
 * E_gi(receiver) / E_probe, formats/sampler.h kf_probe_scale).
 *
 * Texel (face, i, j) (formats/cube.h's convention, KTX2's face order) shows what the ray from
 * the capture point through its centre meets first (kp_bvh_closest: either side of any
 * triangle; a cut-out where its opacity is at least 0.5):
 *  - the front of a surface: its outgoing radiance, Lambertian with the flat normal of the side
 *    hit (as the bakers and the path tracer shade), Le + albedo / pi (E_lights + E_baked):
 *    E_lights is the direct light of the analytic lights at the hit (the light's arrival,
 *    cosine, and a shadow ray through the BVH from spacing x KP_BAKE_SHADOW_OFFSET off the
 *    surface, as the bakers start theirs); E_baked is the irradiance the bake gives on that
 *    normal at a point spacing x KP_PROBE_POINT_OFFSET off the surface (kp_probe_view.points,
 *    baked by the volume's own backend with its points),
 *    read as the runtime reads a volume sample (formats/shmath.h kf_sh_irradiance_total, with
 *    the sky). So the cubemap holds every bounce the volume holds, the sky's share included,
 *    and its L1 SH at the capture point is the GI there, seen through one more bounce;
 *  - the back of a one-sided surface: black (the bakers' and the path tracer's rule);
 *  - nothing: the sky in that direction (the EXR's texel when given, else the sky's L1 SH
 *    clamped at 0; black without a sky).
 * With fog in the scene (pipeline/bake/fog.h), what a texel shows comes through it: its
 * transmittance along the ray times the above, plus the fog's in-scatter over the pieces of the
 * ray (kp_fog_pieces, taps at their middles): the analytic lights' single scattering at each
 * tap exactly (kp_direct_at with shadow rays, through the fog), and the GI's S (formats/sampler.h
 * kf_fog_inscatter) linear along the ray from the capture point (the bake's SH there: the
 * view's last point) to the hit's read point. A back face brings nothing, as in the bakers.
 * One ray per texel centre: a probe's texels are large and its purpose is intensity and
 * balance, not sharp reflections. Deterministic; no threads (a 32-texel cube is 6,144 rays). */
#ifndef KILN_PROBE_H
#define KILN_PROBE_H

#include <stdint.h>

#include "formats/error.h"
#include "pipeline/bake/bake.h"
#include "pipeline/bake/bvh.h"

#ifdef __cplusplus
extern "C" {
#endif

enum {
	KP_PROBE_SKY = -1,    /* the texel's ray meets nothing */
	KP_PROBE_BLACK = -2,  /* it meets the back of a one-sided surface */
	KP_PROBE_EDGE_MIN = 4, KP_PROBE_EDGE_MAX = 256,
};

/* The read point's distance off a hit surface, in surfel spacings: half, so that it clears
 * the surface's own surfels (a disc of about one spacing) without reaching past a slab of
 * one spacing's thickness. */
#define KP_PROBE_POINT_OFFSET 0.5

typedef struct kp_probe_texel {
	int32_t point;        /* index into kp_probe_view.points, or KP_PROBE_SKY / KP_PROBE_BLACK */
	float normal[3];      /* the flat normal of the side hit (facing the capture point) */
	float albedo[3];      /* at the hit (kp_tri_shade) */
	float radiance[3];    /* what is known before the bake: Le + albedo / pi E_lights; for
	                         KP_PROBE_SKY the sky across the texel */
	float fog_t;          /* fog: the ray's transmittance (read only with fog) */
	float fog_direct[3];  /* fog: the lights' single scattering along the ray */
	float fog_gi[2][3];   /* fog: the ray's in-scatter per unit S of the GI, S taken linear
	                         along the ray from the capture point's [0] to the hit's [1] (the
	                         bake's SH at both; a sky texel: the capture point's alone) */
} kp_probe_texel;

typedef struct kp_probe_view {
	uint32_t edge;        /* texels a face side */
	kp_probe_texel *texels; /* KF_CUBE_FACES x edge x edge: face, then row j, then column i */
	double *points;       /* 3 doubles a hit texel: where the bake's irradiance is needed; with
	                         fog the capture point last */
	uint32_t point_count;
	int32_t capture;      /* fog: the capture point's index in points; -1 without fog */
} kp_probe_view;

/* The sky the texels that meet nothing show: sh [coef][RGB] (the wad's sky.json) or NULL; the
 * equirectangular RGBA EXR it was projected from (formats/sky.h's layout, row 0 = zenith),
 * nearest texel, or rgba NULL: the SH itself, clamped at 0. All NULL: no sky (black). */
typedef struct kp_probe_sky {
	const float (*sh)[3];
	const float *rgba;
	uint32_t w, h;
} kp_probe_sky;

/* Traces the cube of edge texels a side from pos through bvh (built over scene's triangles,
 * cut-outs set) and fills out (zeroed first). spacing: the bake's surfel spacing (metres),
 * which sets the read points' and shadow rays' offsets above; sky (may be NULL) the sky the
 * texels that meet nothing show. 0, or -1 with err
 * (KF_ERR_NOMEM; KF_ERR_INTERNAL for an edge outside KP_PROBE_EDGE_MIN..MAX); free with
 * kp_probe_view_free either way. */
int kp_probe_view_make(const kp_bake_scene *scene, const kp_bvh *bvh, const double pos[3],
	uint32_t edge, double spacing, const kp_probe_sky *sky, kp_probe_view *out, kf_error *err);

/* The cubemap's texels (RGBA float, A = 1, rgba[KF_CUBE_FACES * edge^2 * 4]) from v and the
 * baked SH at v's points (sh[point_count * 16], bake layout; NULL when it has none), the
 * surfaces' sky share from sky's SH (sky may be NULL). */
void kp_probe_shade(const kp_probe_view *v, const float *sh, const kp_probe_sky *sky, float *rgba);

/* The L1 SH [coef][RGB] (bake.h's basis) of a cube of radiance (RGBA, edge a side): each
 * texel's radiance x its exact solid angle (formats/cube.h) x Y at its centre. */
void kp_probe_project(const float *rgba, uint32_t edge, float sh[4][3]);

/* The probe SH the runtime divides by, made "less directional and less saturated" as the seed
 * does to keep the division tame: every coefficient's colour pulled towards its Rec.709
 * luminance by desaturate (0 keeps it, 1 is grey), then band 1 scaled by directionality
 * (1 keeps it, 0 leaves band 0 alone). out may be in. */
void kp_probe_soften(const float in[4][3], double desaturate, double directionality,
	float out[4][3]);

void kp_probe_view_free(kp_probe_view *v);

#ifdef __cplusplus
}
#endif
#endif
