/* atlas.h - packs the variable-resolution blocks into one 3D atlas texture.
 *
 * The seed's "3D pooled allocator for 32x32x32 sections": blocks, largest first, go into the
 * first section position where they fit (first fit over an occupancy map, so every section is
 * filled as tightly as the remaining blocks allow); then the sections are arranged as an
 * a x b x c grid, searched over every (a, b, c) for the least waste. A block never straddles
 * two sections, so it stays contiguous in the texture.
 *
 * A region can be reserved at the atlas origin (variable resolution's shared base lattice,
 * pipeline/volume/varres.h, which may be larger than a section): the sections then stack beside it
 * along one axis, the axis and the grid across it searched for the fewest texels. */
#ifndef KILN_ATLAS_H
#define KILN_ATLAS_H

#include <stdint.h>

#include "formats/error.h"

/* Atlas limits: the indirection entry packs x, y, z in 10 bits each (formats/README.md). */
enum { KP_ATLAS_MAX_X = 1024, KP_ATLAS_MAX_Y = 1024, KP_ATLAS_MAX_Z = 1024 };

typedef struct kp_atlas {
	uint32_t section;        /* section edge in texels (set by kp_atlas_pack) */
	uint32_t sections;       /* sections used (0: a region alone) */
	uint32_t grid[3];        /* sections per axis: grid product >= sections */
	uint32_t dims[3];        /* atlas texels per axis: grid * section, beside a region
	                            max(region, grid * section) across its axis */
	uint32_t *offset;        /* per block: x, y, z of its texel (0,0,0) in the atlas (3 each) */
	uint32_t block_count;
	uint32_t region[3];      /* the reserved region at the origin (0 when none) */
	uint32_t region_axis;    /* with a region: the axis the sections stack along, past it */
	uint64_t used;           /* texels claimed: the region, then blocks (sum of k^3) */
	uint64_t texels;         /* dims product */
} kp_atlas;

/* Packs block_count cubic blocks of edge k[i] (1..section) into sections of edge section
 * texels. Deterministic. Returns 0; 1 with err (KF_ERR_LIMIT) when the atlas would exceed
 * KP_ATLAS_MAX_*; -1 with err on other failures (KF_ERR_NOMEM). Free with kp_atlas_free. */
int kp_atlas_pack(const uint8_t *k, uint32_t block_count, uint32_t section, kp_atlas *out,
	kf_error *err);

/* The same with region (NULL or a zero edge: none) reserved at texels [0, region): the
 * blocks' sections stack past it along region_axis; grid is then the sections' grid beside it
 * (0 when there are no blocks: the atlas is the region). */
int kp_atlas_pack_region(const uint32_t region[3], const uint8_t *k, uint32_t block_count,
	uint32_t section, kp_atlas *out, kf_error *err);

/* Fraction of the atlas no block claims: 1 - used / texels. */
double kp_atlas_waste(const kp_atlas *a);

/* Releases a kp_atlas and zeroes it. */
void kp_atlas_free(kp_atlas *a);

#endif
