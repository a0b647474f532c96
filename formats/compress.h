/* compress.h - how a volume's SH is stored: band 0 as half (or float), band 1 as 8-bit
 * UNORM with per-channel min/max (or float).
 *
 * The seed's account: "Total energy of SH is represented in the constant term ... store only
 * constant (band0) as float, and the second band as ldr". Normalising band 1 by band 0 changed
 * the interpolation and exaggerated self-occlusion, so God of War shipped plain min/max of the
 * second band instead, on by default, with lighters turning it off where banding showed. kiln
 * does the same: min/max per volume and channel for a uniform grid, per block for variable
 * resolution (kf_volume_encode_blocks); value = bias + scale * q / 255 is affine in q, so hardware filtering of the UNORM
 * texture followed by scale and bias equals filtering the decoded values. */
#ifndef KILN_COMPRESS_H
#define KILN_COMPRESS_H

#include <stdbool.h>
#include <stdint.h>

#include "formats/volume.h"

#ifdef __cplusplus
extern "C" {
#endif

/* IEEE binary16 from binary32, round to nearest even; overflow gives infinity, NaN stays a
 * (quiet) NaN. */
uint16_t kf_half_from_float(float f);

/* binary32 from binary16, exact. */
float kf_half_to_float(uint16_t h);

/* Fills v->tex[0..3] (and scale/bias) from sh, point_count = kf_volume_voxels(v) blocks of 16
 * floats in pipeline/bake/bake.h's layout [voxel][coef][RGBA], in v->band0 / v->band1 formats.
 * Replaces any textures v held. Returns -1 with KF_ERR_LIMIT when a band-0 value overflows
 * half (the message names the voxel: use band0_full_float), KF_ERR_INTERNAL on a non-finite
 * value. */
int kf_volume_encode(kf_volume *v, const float *sh, kf_error *err);

/* Layout 1 (variable resolution, v->indirection set): as kf_volume_encode over the atlas
 * texels, then, with UNORM band 1, min/max per block: v->block_scale_bias gets each cell's
 * scale and bias and its block's texels are quantised with them (a block's range is far
 * tighter than the volume's, and filtering never leaves a block, so affine decode stays
 * exact under hardware filtering). Cells whose blocks share texels (the base lattice of
 * pipeline/volume/varres.h, whose cells all read one set of texels) are one block here: they get
 * the min/max over all their texels, so a shared texel decodes the same from every cell.
 * The lattice is one connected whole, so its range is the range of every base cell: as wide
 * as a uniform volume's per-volume min/max, which is what the seed shipped; only promoted
 * cells' private blocks get the tighter per-block range.
 * Texels no block claims store 0. */
int kf_volume_encode_blocks(kf_volume *v, const float *sh, kf_error *err);

/* The 16 floats atlas texel idx of cell's block decodes to, with that block's scale and bias
 * (= kf_volume_decode_voxel when v->block_scale_bias is NULL). */
void kf_volume_decode_block_voxel(const kf_volume *v, uint32_t cell, size_t idx, float out[16]);

/* The 16 floats (bake layout) that voxel index idx decodes to: what a GPU sampling the stored
 * textures at the voxel's centre returns after scale and bias. */
void kf_volume_decode_voxel(const kf_volume *v, size_t idx, float out[16]);

/* What compression cost, for the bake to print. Irradiance errors compare the stored volume
 * with the float SH it was encoded from, over every voxel, the 14 normals of the 6 axes and 8
 * cube diagonals, and the 4 channels (A as the irradiance of a white unit sky). */
typedef struct kf_volume_stats {
	uint64_t bytes_float;   /* the 4 textures as RGBA float32 */
	uint64_t bytes_stored;  /* the 4 textures as stored */
	double max_error;       /* max |E_stored - E_float| */
	double rms_error;       /* root mean square of the same */
	double max_irradiance;  /* max |E_float|, to put the errors in scale */
} kf_volume_stats;

/* Computes stats of v (encoded) against sh (what it was encoded from, bake layout). Returns 0,
 * or -1 with KF_ERR_NOMEM (out is then not to be used). */
int kf_volume_stats_compute(const kf_volume *v, const float *sh, kf_volume_stats *out,
	kf_error *err);

#ifdef __cplusplus
}
#endif
#endif
