/* estimate.h - what a GI volume's bake will take, known before it starts, and the limits a
 * volume is refused by before any bake work (README.md, "Limits"): `kiln check` prints and
 * enforces these, `kiln build` and `kiln bake` may do the same before they bake.
 *
 * Every figure comes from the functions the bake itself uses, not from a copy of them:
 *   the uniform grid        kp_volume_grid_spacing (pipeline/bake/gather.h): voxel_size,
 *                           coarsened until the SH textures fit memory_budget;
 *   the surfels             kp_gather_estimate: kp_surfel_estimate over exactly the triangles
 *                           kp_gather_scene hands the baker, against KP_MAX_SURFELS;
 *   the indirection cells   kp_varres_grid at the volume's indirection_cell, as kp_varres_plan,
 *                           against KP_VARRES_MAX_CELLS;
 *   the debug images        <volume>.res.png (kp_volume_write_res_png: 8 pixels per indirection
 *                           cell, z-slices side by side; a uniform volume drawn on the
 *                           KP_VARRES_CELL cells its box would have) and <volume>.band0.exr /
 *                           .skyvis.exr (z-slices of the grid, or of a variable-resolution
 *                           volume's atlas), against KP_MAX_DEBUG_IMAGE_BYTES and, for the PNG,
 *                           libpng's KP_MAX_PNG_SIDE.
 * A variable-resolution volume's samples are only known once its distance pass has run (that is
 * the planning a check must not do), so they, and what depends on them, are upper bounds: the
 * atlas texels memory_budget holds. */
#ifndef KILN_ESTIMATE_H
#define KILN_ESTIMATE_H

#include <stdbool.h>
#include <stdint.h>

#include "formats/error.h"
#include "pipeline/world/index.h"
#include "pipeline/world/world.h"

/* The most bytes of pixels one debug image may take in memory while it is written (res.png
 * 3 a pixel, each EXR slice image 12 a pixel): 1 GiB, as KF_MAX_MEMORY_BUDGET. */
#define KP_MAX_DEBUG_IMAGE_BYTES (UINT64_C(1) << 30)
/* The widest and tallest PNG libpng writes (its default user limit; past it png_set_IHDR
 * fails, at the end of the bake). */
#define KP_MAX_PNG_SIDE 1000000u
/* Pixels per indirection cell of <volume>.res.png (what kp_volume_write_res_png draws with
 * the scale 0 pipeline/volume/output.c passes). */
#define KP_RES_PNG_SCALE 8u

/* Bytes of bake memory, about, per surfel (the kp_surfels arrays, 89, and the baker's
 * per-surfel radiance, 92) and per sample (position 24, SH 64, the gather's double SH 128,
 * validity 2). */
enum { KP_EST_SURFEL_BYTES = 181, KP_EST_SAMPLE_BYTES = 218 };

typedef struct kp_volume_estimate {
	bool variable;          /* variable resolution: cells, and samples at most */
	uint32_t bytes_per_voxel;
	/* uniform */
	uint32_t dims[3];       /* the grid kp_volume_grid gives */
	double spacing;         /* the voxel edge it settled on (voxel_size, or coarser) */
	double voxel[3];        /* metres per voxel along each box axis (box length / dims) */
	/* variable resolution */
	uint32_t cells[3];      /* indirection cells per box axis at indirection_cell */
	uint64_t cell_count;
	double cell_len[3];     /* metres per cell */
	double cell_size;       /* indirection_cell, metres */
	double box[3];          /* the box's edge lengths, metres */
	/* both */
	uint64_t samples;       /* uniform: voxels; variable: at most the atlas texels the budget
	                           holds */
	uint64_t tris;          /* triangles the gather hands the baker */
	double surface;         /* m^2 of them inside the region (two-sided ones twice) */
	double surfels;         /* kp_surfel_estimate: surface / surfel_spacing^2 */
	double surfel_spacing;
	uint64_t mem_textures, mem_samples, mem_surfels, mem_tris, mem_links;
	uint64_t memory;        /* about: the sum of the five */
	uint64_t png_w, png_h, png_bytes;  /* <volume>.res.png; variable: at most */
	uint64_t exr_w, exr_h, exr_bytes;  /* each EXR slice image; variable: bytes at most,
	                                      w and h 0 (the atlas's shape is not known yet) */
} kp_volume_estimate;

/* Fills *e for volume vi of w (ix: w's index, kp_index_build). Walks the triangles that reach
 * the volume, as the gather does, without holding them; ix NULL: the grid-derived figures only
 * (surfels, surface and triangles 0: what a bake about to gather anyway checks, leaving the
 * surfel limit to kp_surfelize_far). Returns 0, or -1 with err (a singular instance
 * transform, KF_ERR_NOMEM). */
int kp_volume_estimate_of(const kp_world *w, const kp_index *ix, uint32_t vi,
	kp_volume_estimate *e, kf_error *err);

/* The limits, in the order kiln check reports them. */
typedef enum kp_volume_limit {
	KP_LIMIT_SURFELS,   /* e->surfels <= KP_MAX_SURFELS */
	KP_LIMIT_CELLS,     /* variable: e->cell_count <= KP_VARRES_MAX_CELLS */
	KP_LIMIT_RES_PNG,   /* res.png: KP_MAX_PNG_SIDE a side, KP_MAX_DEBUG_IMAGE_BYTES */
	KP_LIMIT_EXR,       /* the EXR slices: KP_MAX_DEBUG_IMAGE_BYTES */
	KP_LIMIT_COUNT
} kp_volume_limit;

/* Whether e is within limit `which`: 0, or -1 with err (KF_ERR_LIMIT) saying where the volume
 * was authored ("file:line:col: " or "scene.gltf: node 'x': "), the volume, the estimate, the
 * limit and the setting that would allow it, in the bake's wording ("... over the 134217728
 * allowed: set surfel_spacing to 0.865 m or more"). */
int kp_volume_check_limit(const kp_world *w, uint32_t vi, const kp_volume_estimate *e,
	kp_volume_limit which, kf_error *err);

/* Prefixes err's message with where volume vi was authored and its id, as
 * kp_volume_check_limit words it ("file:line:col: volume 'w/v': ..."): for a limit the bake
 * itself refuses (the surfels, once gathered), so kiln build says what kiln check says. */
void kp_volume_error_at(const kp_world *w, uint32_t vi, kf_error *err);

/* The surfel_spacing, rounded up to three significant digits, at which `surfels` surfels at
 * `spacing` fall within KP_MAX_SURFELS. */
double kp_surfel_spacing_fit(double spacing, double surfels);

#endif
