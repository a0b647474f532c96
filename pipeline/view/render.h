/* render.h - the picture a lighting artist reviews (`kiln render`, docs/debug.md): the runtime
 * scene ray traced from a camera, every visible point shaded as the game shades it with the
 * baked GI.
 *
 * A pixel is the mean of aa x aa rays through a regular grid of points inside it (a box
 * filter). A ray hits the nearest triangle of the scene (kp_gather_world: every instance the
 * runtime draws, bake_only ones left out), passing through the back of single-sided ones (the
 * runtime culls them) and through cut-out holes (kp_bvh_nearest's rule). At the hit point p,
 * with albedo a and emission e (kp_tri_shade: what a surfel cut there would take) and shading
 * normal n (the interpolated vertex normals, turned to the viewer on a two-sided back face):
 *
 *   lit         e + a / pi x (E_direct + E_gi)
 *   gi          E_gi / pi (a white surface lit by the GI alone)
 *   skyvis      V / pi, grey (V: the irradiance a white unit sky gives through the baked
 *               visibility: 1 under an open sky)
 *   albedo      a
 *   normal      n x 0.5 + 0.5
 *   resolution  the GI's sample spacing at the point sampled, as a colour (kp_view_spacing_rgb)
 *               on a checkerboard of its sample cells, so cell size reads directly; grey where
 *               no volume serves the point
 *   volumes     a x (0.2 + 0.8 |n . v|) (v: towards the eye), every GI volume's box drawn over
 *               it in the volume's colour (kp_view_volume_rgb), full where it is nearer than the
 *               surface behind it, half as bright where hidden
 *
 * E_direct: the runtime lights (those not bake_only), each I x falloff x cone (kp_light_arrival)
 * x max(0, n . l) x colour, zero where a shadow ray to the light meets a triangle (through
 * cut-outs, kp_bvh_transmittance). E_gi: kf_sampler_sample at p + n x normal_offset, what the
 * runtime's sampler returns (bounce + the sky of the volume's wad through its visibility),
 * each channel clamped at 0 (L1 SH goes negative for light more directional than a
 * hemisphere). A ray that hits nothing sees, in lit view, the background sky's radiance
 * (its L1 SH evaluated in the ray's direction, clamped at 0); in every other view black.
 * Deterministic: the same inputs give the same floats for any thread count. */
#ifndef KILN_RENDER_H
#define KILN_RENDER_H

#include <stdbool.h>
#include <stdint.h>

#include "formats/error.h"
#include "formats/linalg.h"
#include "formats/sampler.h"
#include "pipeline/bake/bake.h"
#include "pipeline/bake/bvh.h"

typedef enum kp_view {
	KP_VIEW_LIT, KP_VIEW_GI, KP_VIEW_SKYVIS, KP_VIEW_ALBEDO, KP_VIEW_NORMAL,
	KP_VIEW_RESOLUTION, KP_VIEW_VOLUMES, KP_VIEW_COUNT
} kp_view;

/* "lit", "gi", ... in kp_view order */
extern const char *const kp_view_names[KP_VIEW_COUNT];

/* A pinhole camera: eye, orthonormal right / up / forward (the image's x to the right, y up,
 * looking along forward), the full vertical field of view, the image size. The pixel (x, y),
 * row 0 at the top, spans [x, x+1] x [y, y+1] of the image plane. */
typedef struct kp_camera {
	double eye[3], right[3], up[3], fwd[3];
	double yfov;
	uint32_t width, height;
} kp_camera;

/* Looks from eye at `at` with up as the up hint. false (c untouched) when at is eye or the view
 * is parallel to up. */
bool kp_camera_look(kp_camera *c, const double eye[3], const double at[3], const double up[3]);

/* The camera of a glTF camera node's world matrix (it looks down its local -Z, +Y up; the scale
 * is taken out). false when the matrix is singular. */
bool kp_camera_from_matrix(kp_camera *c, const kf_mat4 *world);

/* A sky's radiance as L1 SH (formats/sky.h's basis), [coefficient][R, G, B]; set false: none
 * (black) */
typedef struct kp_sky_rgb {
	bool set;
	float sh[4][3];
} kp_sky_rgb;

typedef struct kp_render_input {
	const kp_bake_scene *scene;   /* what is drawn (kp_gather_world) */
	const kp_bvh *bvh;            /* over scene's triangles, in that order, cut-outs set */
	const kp_bake_light *lights; uint32_t light_count; /* the runtime's lights */
	const kf_sampler *gi;         /* the baked volumes; may hold none */
	const kp_sky_rgb *volume_sky; /* per gi volume, its wad's sky (NULL: none for any) */
	const kp_sky_rgb *background; /* lit view's sky where rays miss; NULL: black */
	double normal_offset;         /* metres (kf_sampler_sample) */
	uint32_t aa;                  /* aa x aa rays a pixel, 0 = 1 */
	uint32_t threads;             /* 0 = all cores */
	const kf_mat4 *boxes; uint32_t box_count; /* volumes view: every GI volume's box */
	/* called from the calling thread between bands of rows (may be NULL) */
	void (*progress)(void *user, uint32_t rows_done, uint32_t rows);
	void *progress_user;
} kp_render_input;

/* Renders view from cam into rgb (width x height x 3 linear floats, row 0 at the top). 0, or
 * -1 with err (KF_ERR_NOMEM). */
int kp_render(const kp_render_input *in, const kp_camera *cam, kp_view view, float *rgb,
	kf_error *err);

/* The resolution view's colour of a sample spacing s (metres): along log2(s) from 1/8 m red
 * (1, 0, 0), 1/4 orange (1, 0.5, 0), 1/2 yellow (1, 1, 0), 1 green (0, 1, 0), 2 cyan (0, 1, 1),
 * 4 blue (0, 0.3, 1) to 8 m magenta (1, 0, 1), linear between, clamped at both ends. The
 * checkerboard's other cells are 0.6 x that. */
void kp_view_spacing_rgb(double s, float rgb[3]);

/* The volumes view's colour of the i-th box: eight distinct hues, repeating. */
void kp_view_volume_rgb(uint32_t i, float rgb[3]);

#endif
