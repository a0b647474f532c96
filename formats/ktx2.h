/* ktx2.h - export of a GI volume's textures as KTX 2.0 files, for engines that load textures
 * with libktx or their own KTX2 reader.
 *
 * Texture t of a volume (kf_ktx2_texture):
 *   0..3  the SH coefficients (every volume): 3D, band 0 as VK_FORMAT_R16G16B16A16_SFLOAT (97)
 *         or R32G32B32A32_SFLOAT (109), each band-1 coefficient as R8G8B8A8_UNORM (37) (or
 *         R32G32B32A32_SFLOAT uncompressed); texels are the volume's textures byte for byte
 *         (x fastest, then y, then z).
 *   4     the indirection (layout 1 only): 3D, R32_UINT (98), one texel per indirection cell,
 *         the INDR entries as they are: x | y << 10 | z << 20 | log2(k - 1) << 30, a k^3 block
 *         at atlas texel (x, y, z) (formats/README.md, "Variable resolution").
 *   5     the blocks (layout 1 only): 2D, R32G32B32A32_SFLOAT (109), 6 cx texels wide and
 *         cy cz high for cx x cy x cz cells: cell (x, y, z) at row y + cy z, columns 6x .. 6x+5
 *         = band-1 scale of coefficients y, z, x, then bias of y, z, x, RGBA: the BLKS section
 *         as gi_sample.glsl reads it (without BLKS, or with float band 1: HEAD's scale and
 *         bias in every cell).
 * One mip level, no supercompression, a Basic Data Format Descriptor matching the vkFormat,
 * and key/value data (sorted by key):
 *   "KTXwriter"         "kiln <version>"                                          every file
 *   "kiln.coefficient"  "0".."3" (SH coefficient: 0, y, z, x)                    0..3
 *   "kiln.scale", "kiln.bias"  (UNORM band 1 only) four floats as text "%.9g %.9g %.9g %.9g"
 *                       (9 digits round-trip binary32): value = bias + scale * texel, RGBA.
 *   "kiln.role"         "indirection" or "blocks"                                 4, 5
 *   "kiln.atlas"        "NX NY NZ": the atlas the entries address (the SH textures' size)  4
 *   "kiln.encoding"     the entry's bit layout, as text                           4
 *   "kiln.cells"        "CX CY CZ": the indirection cells                         5
 *   "kiln.layout"       the row and column layout above, as text                  5 */
#ifndef KILN_KTX2_H
#define KILN_KTX2_H

#include <stddef.h>
#include <stdint.h>

#include "formats/error.h"
#include "formats/volume.h"

#ifdef __cplusplus
extern "C" {
#endif

enum {
	KF_VK_FORMAT_R8G8B8A8_UNORM = 37,
	KF_VK_FORMAT_R16G16B16A16_SFLOAT = 97,
	KF_VK_FORMAT_R32_UINT = 98,
	KF_VK_FORMAT_R32G32B32A32_SFLOAT = 109,
};

typedef enum kf_ktx2_texture {
	KF_KTX2_SH0 = 0, KF_KTX2_SH1, KF_KTX2_SH2, KF_KTX2_SH3,
	KF_KTX2_INDIRECTION = 4,
	KF_KTX2_BLOCKS = 5,
	KF_KTX2_TEXTURE_COUNT
} kf_ktx2_texture;

/* vkFormat that texture t (0..5) of v is exported as. */
uint32_t kf_ktx2_vk_format(const kf_volume *v, int t);

/* The Vulkan name of the formats above without the VK_FORMAT_ prefix ("R8G8B8A8_UNORM", ...);
 * "UNDEFINED" for any other. */
const char *kf_ktx2_format_name(uint32_t vk_format);

/* "sh0".."sh3", "indirection", "blocks"; NULL for another t. */
const char *kf_ktx2_role(int t);

/* Whether v exports texture t: 0..3 always, 4 and 5 for a variable-resolution volume. */
int kf_ktx2_has(const kf_volume *v, int t);

/* The texture's pixelWidth, pixelHeight, pixelDepth (0 for the 2D blocks texture). 0, or -1
 * when v does not export t. */
int kf_ktx2_dims(const kf_volume *v, int t, uint32_t dims[3]);

/* Exact size of the KTX2 file for texture t of v; 0 when v or t is invalid. */
size_t kf_ktx2_size(const kf_volume *v, int t);

/* Writes the KTX2 file for texture t into buf (cap bytes). Returns its size, or -1 with err
 * (KF_ERR_INTERNAL: bad t, textures missing, or t 4/5 of a uniform volume; KF_ERR_LIMIT: cap
 * too small). */
int64_t kf_ktx2_encode(const kf_volume *v, int t, void *buf, size_t cap, kf_error *err);

/* Writes it to path atomically. Returns bytes written or -1. */
int64_t kf_ktx2_write(const char *path, const kf_volume *v, int t, kf_error *err);

/* Reflection probes' radiance cube maps (pipeline/bake/probe.h) as a KTX2 cube: faceCount 6
 * in formats/cube.h's order (+X, -X, +Y, -Y, +Z, -Z, each edge x edge, rows top to bottom),
 * layerCount = layers (0: one cube; n: a cube array of n, layer by layer, each its six faces),
 * VK_FORMAT_R16G16B16A16_SFLOAT (rgba[6 edge^2 max(1, layers) 4] floats rounded to half), one
 * level, the same DFD and "KTXwriter" as above plus the text pairs kv (key, value, ..., NULL;
 * NULL = none; at most 5, keys under 32 bytes and not "KTX..."/"ktx...", each once, values
 * under 192). A texel past the half range (65504) is an error (KF_ERR_LIMIT), not an
 * infinity. */
size_t kf_ktx2_cube_size(uint32_t edge, uint32_t layers, const char *const *kv);
int64_t kf_ktx2_encode_cube(uint32_t edge, uint32_t layers, const float *rgba,
	const char *const *kv, void *buf, size_t cap, kf_error *err);
int64_t kf_ktx2_write_cube(const char *path, uint32_t edge, uint32_t layers, const float *rgba,
	const char *const *kv, kf_error *err);

#ifdef __cplusplus
}
#endif
#endif
