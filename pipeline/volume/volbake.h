/* volbake.h - one GI volume from the flattened world to its encoded container: the step
 * `kiln bake` (cmd/bake.c) and `kiln build` (pipeline/build/build.c) share.
 *
 *   uniform (kf_gi_volume.variable_resolution false): the grid of kp_volume_grid, the
 *     samples inside geometry marked and moved out where they can be, the baker at every
 *     voxel centre (or where it was moved to), the samples that stayed inside filled from
 *     their valid neighbours (pipeline/volume/validity.h, 6-neighbourhood), priority blending
 *     (pipeline/volume/blend.h), kp_output_volume;
 *   variable resolution: kp_varres_plan over the gathered triangles (budget = the volume's
 *     memory_budget, min_spacing = its voxel_size), the baker once at every distinct block
 *     sample position (kp_varres_unique_points), the same marking and fill over those
 *     positions joined at shared block faces (kp_fill_varres_nodes), blending of them, then
 *     each copied to every block sample there (kp_varres_points order), kp_varres_scatter
 *     into the atlas, kp_seam_fixup, kp_varres_to_volume and kf_volume_encode_blocks (.kvol
 *     layout 1).
 * Invalid samples are baked like the others (the resolve of a point is a small part of a
 * bake, and a volume with no valid sample keeps what was baked) and then replaced. A moved
 * sample is read by the runtime at its grid place: only the point it was baked at moved. The fill
 * happens before blending, and blending before the seam fixup, so the fixup sees the values
 * the runtime keeps. */
#ifndef KILN_VOLBAKE_H
#define KILN_VOLBAKE_H

#include <stdbool.h>
#include <stdint.h>

#include "formats/error.h"
#include "formats/volume.h"
#include "pipeline/bake/bake.h"
#include "pipeline/common/hash.h"
#include "pipeline/world/index.h"
#include "pipeline/volume/output.h"
#include "pipeline/volume/varres.h"
#include "pipeline/world/world.h"

/* A baker: kp_bake_cpu or any backend with its signature (kp_bake_vk). */
typedef int (*kp_baker_fn)(const kp_bake_scene *scene, const double *points, uint32_t point_count,
	const kp_bake_options *opt, float *sh_out, kp_bake_stats *stats, kf_error *err);

typedef struct kp_volume_bake {
	kf_volume vol;         /* the encoded container (layout 0 or 1) */
	float *sh;             /* the float SH it was encoded from, 16 per texel of vol.dims (for
	                          layout 1 the atlas; unclaimed texels 0): debug slices, stats */
	uint64_t points;       /* points baked (voxels, or the distinct positions of every cell's
	                          block samples: kp_varres_unique_points) */
	uint64_t moved;        /* of those, moved out of geometry before the bake and baked there
	                          (pipeline/volume/validity.h, relocation) */
	uint64_t invalid;      /* of those, inside geometry where they could not be moved */
	uint64_t filled;       /* of those, filled from valid neighbours (the rest: none in reach) */
	uint64_t blended;      /* of those, taken from higher-priority volumes */
	uint64_t enclosed;     /* valid samples from which no direction reaches the sky
	                          (pipeline/volume/validity.h: every ray meets a triangle) */
	double enclosed_sky, enclosed_sky_max; /* their baked sky light (A's band 0 as a share of
	                          an open sky's), mean and largest: 0 unless light leaks in */
	kp_bake_stats stats;   /* the baker's */
	bool variable;         /* layout 1 */
	uint32_t cells[3];     /* layout 1: indirection cells */
	uint32_t blocks[10];   /* layout 1: cells per block edge k (index 2, 3, 5, 9) */
	uint32_t base_k;       /* layout 1: the base level (its cells share the lattice) */
	double waste;          /* layout 1: atlas fraction no block claims */
	uint64_t seam_samples; /* layout 1: samples the seam fixup changed */
	kp_probe_bake *probes; /* the reflection probes it bakes, kp_volume_probes' order: their
	                          cubes are rendered from this bake (their points baked with the
	                          volume's, left out of target_error's estimate) */
	uint32_t probe_count;
} kp_volume_bake;

/* The surfel spacing where no manifest authors one, as a fraction of the volume's voxel_size:
 * the knee of bench_bake --spacing's error/time curve on the sample world (finer spacings cost
 * up to 20x the time for no lower error; at 0.45 the house's volumes lose 0.6-1.4 points). */
#define KP_SPACING_PER_VOXEL 0.25

/* The volume's surfel spacing: as authored (bake.surfel_spacing in its wad's or its own
 * settings), else KP_SPACING_PER_VOXEL x its voxel: the edge of the voxels it bakes
 * (kp_volume_grid_spacing: voxel_size, coarser where memory_budget says so), or for variable
 * resolution its voxel_size (its finest blocks' spacing). */
double kp_volume_surfel_spacing(const kp_volume *v);

/* The bake options volume v's settings give (rays, final gather directions, surfel spacing,
 * bounces, seed; the manifest's defaults are already merged in, its bounces 0 becomes
 * KP_BOUNCES_NONE); threads, progress and cancel are left 0 for the caller. The one place a
 * volume's settings become a bake's options. */
kp_bake_options kp_volume_bake_options(const kp_volume *v);

/* Bakes volume vi of w (ix its index) with bake and options bo (rays etc. as the caller
 * chose), blends it with the containers at blend_paths (its higher-priority overlapping
 * volumes, kp_volume_deps order; count may be 0) and encodes it with key. 0, or -1 with err
 * (out is then empty). Free with kp_volume_bake_free. */
int kp_volume_bake_run(const kp_world *w, const kp_index *ix, uint32_t vi, kp_baker_fn bake,
	const kp_bake_options *bo, const char *const *blend_paths, uint32_t blend_count,
	const kp_hash *key, kp_volume_bake *out, kf_error *err);

/* The resolution, for messages: "21x11x21 voxels" or "10x3x10 cells (base 3^3; 2^3 0,
 * 3^3 296, 5^3 4, 9^3 0) in a 26x7x21 atlas, waste 6.1%". */
void kp_volume_bake_describe(const kp_volume_bake *b, char *buf, size_t n);

/* Whether the bake looks like a leak: every valid sample enclosed (a closed room), yet their
 * mean sky light is more than KP_LEAK_SKY of an open sky's; then a sentence for a warning in
 * buf ("every sample is enclosed by geometry, yet it sees 2.3% of the sky on average (at most
 * 4.1%): light leaks through a gap between its meshes"). */
#define KP_LEAK_SKY 0.001
bool kp_volume_bake_leaks(const kp_volume_bake *b, char *buf, size_t n);

void kp_volume_bake_free(kp_volume_bake *b);

#endif
