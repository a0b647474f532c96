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
} kp_bvh;

/* Builds the hierarchy over tris (binned SAH, leaves of at most 4). Deterministic. Returns 0
 * or -1 with err (no memory). */
int kp_bvh_build(const kp_bake_tri *tris, uint32_t count, kp_bvh *out, kf_error *err);

/* True when a triangle (either side) intersects the ray org + t dir for 0 < t < tmax
 * (dir need not be unit; tmax in units of dir). */
bool kp_bvh_occluded(const kp_bvh *bvh, const double org[3], const double dir[3], double tmax);

/* Distance along d (units of d) to the nearest triangle (either side) hit for 0 < t < tmax,
 * or tmax when none is nearer. */
float kp_bvh_nearest(const kp_bvh *bvh, const float o[3], const float d[3], float tmax);

/* kp_bvh_nearest that also names the triangle: *tri = its index in the tris given to
 * kp_bvh_build (equal distances: the lowest index), or UINT32_MAX when none is nearer than
 * tmax. */
float kp_bvh_closest(const kp_bvh *bvh, const float o[3], const float d[3], float tmax,
	uint32_t *tri);

/* Releases a kp_bvh and zeroes it. */
void kp_bvh_free(kp_bvh *bvh);

#ifdef __cplusplus
}
#endif
#endif
