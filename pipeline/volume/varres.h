/* varres.h - variable resolution: how finely each indirection cell of a GI volume is sampled,
 * decided before the bake from the scene's geometry alone (the seed, "Variable resolution").
 *
 * The box is cut into indirection cells of about KP_VARRES_CELL metres; each cell is backed
 * by a block of k^3 samples in the atlas (pipeline/volume/atlas.h). Samples sit on the block's
 * corners: sample (i, j, l) of a cell is at cell-local (i, j, l) / (k - 1), so a block holds
 * its cell's boundary and trilinear filtering inside a cell never reads a neighbouring block.
 * k is one of 2, 3, 5, 9 (1, 2, 4, 8 intervals): every coarser block's face samples are then
 * also sample positions of a finer neighbour's face, which lets the seam fixup
 * (pipeline/volume/seam.h) make interpolation agree exactly across faces.
 *
 * The inset: the cells' grid is the box less a quarter of the base level's spacing at every
 * face (kp_varres_options.inset, kf_volume.inset), so that the outer layer of corner samples
 * does not lie on the ground, wall or ceiling the box was laid against; between the grid and
 * a face the runtime reads the grid's face. The layout is chosen on the whole box.
 *
 * The base lattice: cells that are not promoted keep the base level's block edge (2, 3, 5
 * or 9) and no block of their own. Their samples are one lattice shared by every base cell,
 * cells x (base_k - 1) + 1 texels per axis, stored whole at the atlas's origin as a region
 * the sections of private blocks stack beside (pipeline/volume/atlas.h); a base cell's indirection
 * entry points at its corner in it. Trilinear filtering reads k^3 texels from there, which
 * are also its neighbours' samples, so the seed's "1x1x1" open-air cell costs one texel
 * here as there (at base level 2: one lattice sample per cell), and is continuous with its
 * neighbours for free. Only a promoted cell has a private k^3 block, paying (k / (k - 1))^3
 * per interval. Every base level the budget holds is tried (the greedy below, from it), and
 * the one whose packed layout has the least estimated error is kept: at a budget near a
 * uniform grid's the finer lattice with a few private blocks, at a small one the coarse
 * lattice with more.
 *
 * Choosing k: a distance pass casts rays (256 by default) from every cell centre against the
 * triangles and averages the nearest-hit distance d (misses count as max_distance). Treating
 * every surface as detailed, an observer at distance d that moves one sample spacing h sees
 * the surface shift by the parallax angle atan(h / d): that is the cell's estimated error.
 * The average is harmonic (1 / mean(1 / t)), the parallax sense of "average distance": an
 * arithmetic mean lets the misses drown the few near surfaces.
 * A greedy loop starts from every cell at the base level and promotes the cell whose next
 * step cuts the error most (a max-heap) until the memory budget (atlas texels x bytes per
 * voxel + 4 bytes per indirection cell) is spent; a step off the base level costs the whole
 * private block, later steps the difference. Section waste is known only once the atlas
 * is packed, so the layout is the longest prefix of the greedy order whose packed atlas fits
 * (a binary search over prefixes), and then the rest of the order step by step, each kept
 * when it still packs (one 9^3 block too large for what is left must not end the
 * allocation). The same is done with the order by error cut per byte; of all these
 * layouts (base levels x the two orders) the least estimated error wins.
 *
 * Cell size: the manifest's indirection_cell is the cell edge asked for. When the budget
 * stops those cells short of their finest, cells of twice the edge are laid out too (the
 * seed: "usually 4 meters per voxel, sometimes larger"), and kept when their estimated
 * error, summed over the cells asked for, is lower: a larger cell's private block pays less
 * for its duplicated faces. When even the coarsest lattice does not fit, cells double until
 * it does, as a uniform grid coarsens its voxels.
 *
 * Corner samples land on whatever is at the cell corners: a box floor below the ground puts
 * a whole layer inside it. kp_volume_bake_run (pipeline/volume/volbake.h) marks such samples by
 * back-face rays and fills them from valid neighbours across shared block faces
 * (pipeline/volume/validity.h) before the seam fixup.
 *
 * Cost: a private k^3 block covers (k - 1)^3 intervals, so its spacing costs (k / (k - 1))^3
 * times the texels a uniform grid pays for it: 3.4x at 3, 2x at 5, 1.4x at 9; the base
 * lattice costs what a uniform grid at its spacing does. Variable resolution wins where the
 * detail is concentrated enough to pay for the private blocks (bench/README, "Variable vs
 * uniform"). */
#ifndef KILN_VARRES_H
#define KILN_VARRES_H

#include <stdbool.h>
#include <signal.h>
#include <stdint.h>

#include "formats/error.h"
#include "formats/linalg.h"
#include "pipeline/volume/atlas.h"
#include "pipeline/bake/bake.h"

/* Indirection cell edge in metres by default (the seed: "usually 4 meters per voxel"); a
 * volume's manifest sets its own with "indirection_cell", and its largest block with
 * "max_block" (manifests/README.md). */
#define KP_VARRES_CELL 4.0

/* Enters variable-resolution volumes' cache keys (pipeline/build/key.c): a different planner lays
 * out different samples, so its entries must not be served. 2: the shared base lattice; 3: the
 * cells' grid inset from the box's faces. */
#define KP_VARRES_LAYOUT_VERSION "varres-3"
enum { KP_VARRES_MAX_K = 9, KP_VARRES_MIN_K = 2 };

/* Options; zero means the default. */
/* Indirection cells a variable-resolution box may have (256^3): the distance pass casts its
 * rays from every cell, so a 10 km box at the default cell would run for hours. Past it
 * kp_varres_plan fails up front (KF_ERR_LIMIT) with the count and the cell size that fits. */
#define KP_VARRES_MAX_CELLS (1u << 24)

typedef struct kp_varres_options {
	volatile sig_atomic_t *cancel; /* polled by the distance pass (KF_ERR_CANCELLED); may be NULL */
	double cell_size;      /* metres, 0 = KP_VARRES_CELL */
	uint32_t max_k;        /* largest block edge: 2, 3, 5 or 9; 0 = 9 */
	double min_spacing;    /* metres: a block is not promoted below this sample spacing
	                          (kiln bake passes the volume's voxel_size); 0 = no limit */
	uint32_t rays;         /* distance-pass directions per cell, 0 = 256 */
	double max_distance;   /* metres a miss counts as, 0 = 4 cell edges */
	uint32_t section;      /* atlas section edge, 0 = 32 when the budget holds at least 8
	                          sections of 32^3, else the edge (2..32, at least the largest
	                          block) giving the smallest atlas: one partly filled 32^3
	                          section must not eat most of a small budget */
	uint32_t base_k;       /* the base level (2, 3, 5 or 9), 0 = the one with the least
	                          estimated error among those the budget holds */
	bool seed_only;        /* one greedy order (gain_per_byte's) and the cells asked for, no
	                          doubling under a tight budget (tests that need every block
	                          size); base levels and the step-by-step fill still run */
	bool gain_per_byte;    /* rank promotions by error cut per byte instead of the seed's
	                          error cut (false) */
	double inset;          /* base-level sample spacings between the box's faces and the
	                          cells' grid (the outer samples), 0 = KP_VARRES_INSET; negative:
	                          none, the grid spans the box and its outer samples lie on its
	                          faces */
} kp_varres_options;

/* The inset by default: a quarter of the base lattice's spacing. Corner samples on the box's
 * faces sit on the ground, walls and ceilings a box is usually laid against, where they see
 * half the scene or none of it; a uniform grid's outer voxel centres sit half a spacing in.
 * Measured on the sample world (bench/README, "The cells' grid inset"): a quarter gave the
 * least error over its volumes and budgets, a half lost on the larger budgets and collapses
 * a one-cell axis of a base-2 lattice onto one plane. */
#define KP_VARRES_INSET 0.25

/* A chosen layout. Owns k, distance, cell_err, offset and atlas (kp_varres_free). */
typedef struct kp_varres {
	kf_mat4 transform;     /* the box: transform applied to [-1,1]^3 */
	uint32_t cells[3];     /* indirection cells per box axis */
	uint32_t cell_count;
	double cell_len[3];    /* metres per cell along each box axis (of the grid: the box less
	                          the inset) */
	float inset;           /* kf_volume.inset: the grid is the box with inset cells (of the
	                          box's length over cells) cut from each face; a float, as the file
	                          stores it, so that the positions baked are the ones the runtime
	                          reads */
	uint8_t *k;            /* per cell (x fastest): block edge in samples */
	float *distance;       /* per cell: average nearest-surface distance, metres (of merged
	                          cells: the harmonic mean of their parts') */
	uint32_t merge;        /* cells of the grid asked for per cell edge (1, or 2, 4 ... when
	                          the budget chose larger cells) */
	double *cell_err;      /* per cell, 4 each: the estimated error at k = 2, 3, 5, 9, summed
	                          over the cells asked for that it covers */
	kp_atlas atlas;        /* the base lattice (its region), then the promoted cells' private
	                          blocks in cell order */
	uint32_t *offset;      /* per cell: atlas texel (x, y, z) of its block's sample (0,0,0);
	                          a base cell's lies in the lattice, shared with its neighbours */
	uint32_t base_k;       /* the base level's block edge (2, 3, 5, 9): a cell at it is a
	                          lattice cell */
	uint32_t bytes_per_voxel;
	uint64_t bytes;        /* atlas texels x bytes_per_voxel + 4 x cell_count */
	uint64_t budget;
	double error;          /* the estimate: sum over the cells asked for (a merged cell's
	                          parts) of atan(spacing / distance), radians */
	uint32_t promotions;    /* greedy steps taken */
	uint32_t demotions;     /* steps the blocks alone had room for but section waste did not */
} kp_varres;

/* The parallax-angle error of a cell with average surface distance d metres sampled at
 * spacing h metres: atan(h / d). */
double kp_varres_error(double h, double d);

/* The next block edge after k (2 -> 3 -> 5 -> 9), or 0 when k is the largest. */
uint32_t kp_varres_next_k(uint32_t k);

/* Indirection grid of a box: cells of about cell_size metres per box axis. */
void kp_varres_grid(const kf_mat4 *transform, double cell_size, uint32_t cells[3],
	double cell_len[3]);

/* Average nearest-hit distance from each cell centre of out->cells (set by kp_varres_grid)
 * into distance[] over rays directions, misses = max_distance. bvh covers the scene.
 * Returns 0, or -1 with err (KF_ERR_NOMEM; distance[] is then not filled). */
struct kp_bvh;
int kp_varres_distances(const struct kp_bvh *bvh, const kf_mat4 *transform,
	const uint32_t cells[3], uint32_t rays, double max_distance, float *distance,
	volatile sig_atomic_t *cancel, kf_error *err);

/* Box-local coordinate (-1..1) along axis a of grid coordinate g (0..cells[a], in cells)
 * of vr's cells: the grid is the box less the inset at both faces. */
double kp_varres_local(const kp_varres *vr, int a, double g);

/* Greedy allocation over given per-cell distances: fills out (transform, cells, k, base_k,
 * atlas, offset, bytes, inset) so that out->bytes <= budget. Cells grow (doubling) while no
 * allowed base level (or the one opt->base_k asks for) packs within the budget. Returns 0,
 * or -1 with err (KF_ERR_LIMIT; KF_ERR_NOMEM when out of memory, out then empty). */
int kp_varres_allocate(const kf_mat4 *transform, const uint32_t cells[3], const float *distance,
	uint64_t budget, uint32_t bytes_per_voxel, const kp_varres_options *opt, kp_varres *out,
	kf_error *err);

/* The whole pass for a bake scene: grid, distances (BVH over scene->tris), allocation.
 * More than KP_VARRES_MAX_CELLS cells: KF_ERR_LIMIT before any work. */
int kp_varres_plan(const kp_bake_scene *scene, const kf_mat4 *transform, uint64_t budget,
	uint32_t bytes_per_voxel, const kp_varres_options *opt, kp_varres *out, kf_error *err);

struct kf_volume;

/* World positions (3 doubles each) of every block sample, cell by cell, sample x fastest
 * (a sample on a shared face, edge or corner once per cell that holds it). *count = sum of
 * k^3. malloc'd; NULL when out of memory. */
double *kp_varres_points(const kp_varres *vr, uint64_t *count);

/* The distinct positions among kp_varres_points: node[s] (malloc'd, *count entries) is the
 * index of sample s's position, *nodes of them, numbered in lattice order (x fastest) on the
 * lattice of eighths of a cell (block faces of 1, 2, 4, 8 intervals nest, and base cells
 * share their lattice). NULL when out of memory or at 2^32 samples or more. */
uint32_t *kp_varres_sample_nodes(const kp_varres *vr, uint64_t *count, uint64_t *nodes);

/* Those positions, each at its first copy's: what the resolve stage bakes. *map =
 * kp_varres_sample_nodes (malloc'd), *unique = its node count. NULL (and *map NULL) when
 * out of memory. */
double *kp_varres_unique_points(const kp_varres *vr, uint32_t **map, uint64_t *count,
	uint64_t *unique);

/* Scatters baked SH (16 floats per point, kp_varres_points order) into an atlas-sized array
 * (16 floats per atlas texel; unclaimed texels 0). */
void kp_varres_scatter(const kp_varres *vr, const float *sh_points, float *sh_atlas);

/* The indirection entry of cell c: atlas x | y << 10 | z << 20 | log2(k - 1) << 30. */
uint32_t kp_varres_entry(const kp_varres *vr, uint32_t c);

/* Sets v's layout 1 fields from vr: dims = the atlas's, layout = 1, indirection_dims = the
 * cells, indirection = the entries (malloc'd, replacing any). Returns 0 or -1 with err
 * (KF_ERR_NOMEM; v unchanged). */
struct kf_volume;
int kp_varres_to_volume(const kp_varres *vr, struct kf_volume *v, kf_error *err);

/* Writes a PNG of the chosen resolution (the seed's debug view): every layer of cells along
 * the box's z axis as a slice, side by side (+y up), scale pixels per cell (0 = 8), a dark
 * line between slices; colour by sample spacing h, t = log2(KP_VARRES_CELL / h) / 3 from
 * cold (blue, t = 0: 4 m, a 4 m cell at k = 2) over cyan and yellow to warm (red, t = 1:
 * 0.5 m, k = 9), clamped. Returns 0 or -1 with err (KF_ERR_IO). */
int kp_varres_write_png(const kp_varres *vr, const char *path, uint32_t scale, kf_error *err);

/* The same image from an encoded volume: layout 1 from its indirection entries; layout 0 as
 * the uniform grid's spacing (the largest over the axes) on the KP_VARRES_CELL cells its box
 * would have (one colour: "this GI volume is uniform"). What kiln writes as <volume>.res.png. */
int kp_volume_write_res_png(const struct kf_volume *v, const char *path, uint32_t scale,
	kf_error *err);

/* Releases what kp_varres owns and zeroes it. */
void kp_varres_free(kp_varres *vr);

#endif
