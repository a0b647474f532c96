/* gather.h - what one GI volume bakes: its voxel grid and the triangles and lights that reach
 * its influence region, in world space (a kp_bake_scene for any backend). */
#ifndef KILN_GATHER_H
#define KILN_GATHER_H

#include <stdint.h>

#include "pipeline/bake/bake.h"
#include "pipeline/world/index.h"
#include "pipeline/world/world.h"

/* Bytes per voxel of the four SH textures as stored: band 0 RGBA half (8) or float (16), band
 * 1 three RGBA8 (12) compressed or three RGBA float (48) uncompressed. */
uint32_t kp_volume_bytes_per_voxel(const kf_gi_volume *def);

/* Uniform grid of a volume: voxel_size metres per voxel along each box axis, coarsened
 * (keeping the aspect) until the SH textures fit the memory budget. */
void kp_volume_grid(const kp_volume *v, uint32_t dims[3]);

/* The same grid, and in *spacing (may be NULL) the voxel edge it settled on: voxel_size, or
 * larger where the budget coarsened it (each axis's voxels are then its length / dims, at
 * most that). kp_volume_grid is this; kiln check's estimate (pipeline/volume/estimate.h) too. */
void kp_volume_grid_spacing(const kp_volume *v, uint32_t dims[3], double *spacing);

/* World positions of the voxel centres, cell-centred: voxel (i,j,k) sits at box-local
 * -1 + (2i+1)/nx (etc.), x fastest. Returns a malloc'd array of 3*nx*ny*nz doubles, NULL when
 * out of memory (the caller reports it with kf_nomem). */
double *kp_volume_points(const kp_volume *v, const uint32_t dims[3]);

/* Fills *out with the triangles of non-excluded instances, the lights that reach volume vi's
 * influence region and its media (its wad's fog, then world.h kp_volume_fog_boxes) (the instances' triangles whose bounds touch the region grown by the
 * bakers' far-surfel extent, KP_BAKE_FAR_EXTENT region diagonals). Texture pointers
 * borrow from w, which must outlive *out. Free with kp_bake_scene_free. Returns 0, or -1 with
 * err (KF_ERR_NOMEM when out of memory; *out is then empty). */
int kp_gather_scene(const kp_world *w, const kp_index *ix, uint32_t vi, kp_bake_scene *out,
	kf_error *err);

/* What kp_surfel_estimate would say of kp_gather_scene's scene at `spacing`, without holding
 * the scene (its triangles are taken a few thousand at a time): *surfels, *area (m^2 in the
 * region, two-sided ones twice) and *tris (the triangles gathered), each may be NULL. Returns 0,
 * or -1 with err as kp_gather_scene (a singular instance transform, KF_ERR_NOMEM). */
int kp_gather_estimate(const kp_world *w, const kp_index *ix, uint32_t vi, double spacing,
	double *surfels, double *area, uint64_t *tris, kf_error *err);

/* Fills *out with the triangles of every instance of w whose flags have none of skip_flags
 * (KP_INST_*; kiln render skips KP_INST_BAKE_ONLY, what the runtime does not draw), materials
 * made as kp_gather_scene makes them, no lights; out->region is the triangles' bounds. Texture
 * pointers borrow from w. 0, or -1 with err as kp_gather_scene (*out is then empty). */
int kp_gather_world(const kp_world *w, uint16_t skip_flags, kp_bake_scene *out, kf_error *err);

/* Light l as the bakers see it, with reach `range` metres (kp_light_range's; not finite: the
 * authored range, 0 for none). */
void kp_bake_light_of(const kp_world *w, const kp_light *l, double range, kp_bake_light *out);

#endif
