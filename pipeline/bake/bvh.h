/* bvh.h - a bounding volume hierarchy over a bake scene's triangles for exact shadow rays.
 *
 * Direct light needs visibility from each surfel to each light. A BVH with exact
 * ray-triangle tests is exact at any light position and distance, where a surfel list along
 * the light direction would alias at the list texel size and cannot serve point lights;
 * binned SAH keeps traversal near log(n). Built by kp_bvh_build, released by kp_bvh_free. */
#ifndef KILN_BVH_H
#define KILN_BVH_H

#include <stdbool.h>
#include <stdint.h>

#include "formats/error.h"
#include "pipeline/bake/bake.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct kp_bvh_node {
	float lo[3], hi[3];
	uint32_t first;  /* leaf: first triangle in kp_bvh.tri order; inner: left child (right = +1) */
	uint32_t count;  /* triangles in a leaf, 0 for an inner node */
} kp_bvh_node;

typedef struct kp_bvh {
	kp_bvh_node *nodes;
	uint32_t node_count;
	float *tri;          /* 9 floats per triangle in leaf order: v0, v1 - v0, v2 - v0 */
	uint32_t tri_count;
	uint32_t *order;     /* per triangle in leaf order: its index in the tris given to the build */
	/* cut-out materials (kp_bvh_set_cutouts): per triangle in leaf order, 1 where its material
	 * is MASK or BLEND, and the scene whose materials and uvs say where it is open; NULL when
	 * no material cuts (every hit then stops a ray, as before) */
	uint8_t *cut;
	const kp_bake_scene *cut_scene;
} kp_bvh;

/* Builds the hierarchy over tris (binned SAH, leaves of at most 4). Deterministic. Returns 0
 * or -1 with err (no memory). */
int kp_bvh_build(const kp_bake_tri *tris, uint32_t count, kp_bvh *out, kf_error *err);

/* Lets the rays see through the holes of scene's cut-out materials (scene: the one whose tris
 * were built, kept by pointer). Nothing to do (0, cut stays NULL) when none cuts; -1 with err
 * when out of memory. */
int kp_bvh_set_cutouts(kp_bvh *bvh, const kp_bake_scene *scene, kf_error *err);

/* The share of light the ray org + t dir, 0 < t < tmax, carries past the triangles (either
 * side) it meets (dir need not be unit; tmax in units of dir): 0 when an opaque one is hit, 1
 * when none is, and through cut-outs the product of (1 - kp_tri_opacity) at each hit. */
double kp_bvh_transmittance(const kp_bvh *bvh, const double org[3], const double dir[3],
	double tmax);

/* Distance along d (units of d) to the nearest triangle (either side) hit for 0 < t < tmax,
 * or tmax when none is nearer. A cut-out triangle counts where kp_tri_opacity is 0.5 or
 * more. */
float kp_bvh_nearest(const kp_bvh *bvh, const float o[3], const float d[3], float tmax);

/* kp_bvh_nearest that also names the triangle: *tri = its index in the tris given to
 * kp_bvh_build (equal distances: the lowest index), or UINT32_MAX when none is nearer than
 * tmax. */
float kp_bvh_closest(const kp_bvh *bvh, const float o[3], const float d[3], float tmax,
	uint32_t *tri);

/* kp_bvh_closest seeing only the front of single-sided triangles, as a rasterizer that culls
 * back faces draws them: front[i] (per triangle given to the build) is 0 for a triangle seen
 * from both sides, +1 when its front is the side its (v1 - v0) x (v2 - v0) points to, -1 when
 * the other; a ray leaving through a front is not stopped there. Its triangles are a hair (1e-5
 * of their barycentric range) wider than exact, so a ray through an edge two triangles share
 * meets one of them (the exact test in float can let it through both: a closed room shows
 * cracks). */
float kp_bvh_closest_culled(const kp_bvh *bvh, const float o[3], const float d[3], float tmax,
	const int8_t *front, uint32_t *tri);

/* Releases a kp_bvh and zeroes it. */
void kp_bvh_free(kp_bvh *bvh);

#ifdef __cplusplus
}
#endif
#endif
