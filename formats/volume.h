/* volume.h - one baked GI volume in memory and its container file "<volume>.kvol".
 *
 * The byte layout is documented in formats/README.md ("GI volume files"); volume.c is the only
 * code that reads or writes it. Compression of the SH textures (what fills tex[]) lives in
 * formats/compress.h; KTX2 export in formats/ktx2.h; runtime sampling in formats/sampler.h.
 *
 * Texel order of every texture: x fastest, then y, then z: texel (i, j, k) is at
 * (k * ny + j) * nx + i, as a 3D texture's rows and slices are laid out (KTX2, Vulkan).
 * Voxel mapping is cell-centred: voxel (i, j, k) sits at local -1 + (2i + 1) / n per axis of
 * the box's [-1,1]^3; a variable-resolution volume's cells instead span the box less its
 * inset (voxel mapping 1 in the file, kf_volume.inset). */
#ifndef KILN_VOLUME_H
#define KILN_VOLUME_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "formats/error.h"
#include "formats/linalg.h"

#ifdef __cplusplus
extern "C" {
#endif

enum { KF_VOLUME_MAJOR = 1, KF_VOLUME_MINOR = 1 }; /* 1.1: layout 1's inset (voxel mapping 1) */

typedef enum kf_band0_format {
	KF_BAND0_HALF = 0,   /* IEEE binary16 RGBA (default) */
	KF_BAND0_FLOAT = 1,  /* IEEE binary32 RGBA (kf_gi_volume.band0_full_float) */
	KF_BAND0_FORMAT_COUNT
} kf_band0_format;

typedef enum kf_band1_format {
	KF_BAND1_UNORM8 = 0, /* 8-bit UNORM, value = bias + scale * q / 255 (kf_gi_volume.compression) */
	KF_BAND1_FLOAT = 1,  /* IEEE binary32 RGBA, bit-exact; scale 1, bias 0 */
	KF_BAND1_FORMAT_COUNT
} kf_band1_format;

/* A baked GI volume. Owns name, wad, tex[] and indirection (malloc'd; kf_volume_free). */
typedef struct kf_volume {
	char *name;               /* the GI volume's name (UTF-8, < 64 KiB), set by the caller */
	char *wad;                /* name of the wad that authored it */
	kf_mat4 transform;        /* box = transform applied to [-1,1]^3 (kf_gi_volume.transform) */
	int32_t priority;         /* higher wins where volumes overlap */
	double voxel_size;        /* metres per voxel as authored (dims decide the grid) */
	uint32_t dims[3];         /* voxels per local axis, each >= 1 */
	kf_band0_format band0;
	kf_band1_format band1;
	float scale[3][4];        /* band-1 coefficient 1..3 (index 0..2), RGBA; set by encode */
	float bias[3][4];
	uint8_t bake_key[32];     /* SHA-256 of the bake's inputs (pipeline's; opaque here) */
	/* Texture c (0 = band 0, 1..3 = band-1 coefficients y, z, x): dims product RGBA texels
	 * in the stored format: band 0 uint16_t halves or floats; band 1 uint8_t or floats. */
	void *tex[4];
	/* Variable resolution, reserved: an optional per-cell table (cells of the indirection
	 * grid) kept and round-tripped opaquely until the variable-resolution baker defines it. */
	uint32_t *indirection;    /* NULL = none */
	uint32_t indirection_dims[3];
	/* Variable resolution (formats/README.md, layout 1): layout 1 makes dims the atlas's size
	 * and indirection (then required) the cells' blocks: entry = x | y << 10 | z << 20 |
	 * log2(k - 1) << 30, a k^3 block (k = 2, 3, 5, 9) at atlas texel (x, y, z) whose samples sit on the cell's
	 * corners (sample i at cell-local i / (k - 1)). */
	uint32_t layout;          /* 0 = uniform grid, 1 = variable resolution */
	float inset;              /* layout 1: the cells' grid is the box with inset cells cut
	                             from each face (0 <= inset < 0.5; written as voxel mapping 1
	                             when not 0): along box axis a the cells span local
	                             -1 + 2 inset / n_a .. 1 - 2 inset / n_a (n_a cells), so no
	                             sample sits on the box's faces; points between the grid and a
	                             face read the grid's face, as a uniform grid's clamp to its
	                             outer voxel centres. 0 elsewhere */
	float *block_scale_bias;  /* layout 1, UNORM band 1: per cell 24 floats, band-1 scale
	                             [3][4] then bias [3][4] for its block's texels (min/max per
	                             block); NULL = the per-volume scale and bias (malloc'd) */
} kf_volume;

/* Number of voxels (dims product), or 0 when a dimension is 0. */
size_t kf_volume_voxels(const kf_volume *v);

/* Bytes per texel of texture c (0..3) in v's formats: 8/16 for band 0, 4/16 for band 1. */
size_t kf_volume_texel_bytes(const kf_volume *v, int c);

/* Exact size of v's .kvol file (the buffer kf_volume_serialize needs), 0 if v is invalid. */
size_t kf_volume_serialized_size(const kf_volume *v);

/* Writes v's file bytes into buf (cap bytes). Returns the size, or -1 with err (KF_ERR_LIMIT
 * when cap is short, KF_ERR_INTERNAL when v is inconsistent). */
int64_t kf_volume_serialize(const kf_volume *v, void *buf, size_t cap, kf_error *err);

/* Writes v to path atomically (temp file, fsync, rename). Returns bytes written or -1. */
int64_t kf_volume_write(const char *path, const kf_volume *v, kf_error *err);

/* Parses a .kvol image of size bytes; what names it in messages. On error returns -1 with
 * KF_ERR_CORRUPT (truncated, bad magic, checksum: the message names the section) or
 * KF_ERR_VERSION (newer major version or an unknown required section); *out is then empty
 * but may still be passed to kf_volume_free. */
int kf_volume_parse(const void *data, size_t size, const char *what, kf_volume *out,
	kf_error *err);

/* Reads and parses the file at path (KF_ERR_IO when it cannot be read). */
int kf_volume_load(const char *path, kf_volume *out, kf_error *err);

/* Releases what v owns and zeroes it. */
void kf_volume_free(kf_volume *v);

#ifdef __cplusplus
}
#endif
#endif
