/* ktx2.h - export of a GI volume's SH textures as KTX 2.0 3D textures, for engines that load
 * textures with libktx or their own KTX2 reader.
 *
 * One file per texture: band 0 as VK_FORMAT_R16G16B16A16_SFLOAT (97) or
 * R32G32B32A32_SFLOAT (109), each band-1 coefficient as VK_FORMAT_R8G8B8A8_UNORM (37) (or
 * R32G32B32A32_SFLOAT uncompressed). One mip level, no supercompression, a Basic Data Format
 * Descriptor matching the vkFormat, and key/value data:
 *   "KTXwriter"         "kiln <version>"
 *   "kiln.coefficient"  "0".."3" (SH coefficient: 0, y, z, x)
 *   "kiln.scale", "kiln.bias"  (UNORM band 1 only) four floats as text "%.9g %.9g %.9g %.9g"
 *                       (9 digits round-trip binary32): value = bias + scale * texel, RGBA.
 * Texels are the volume's textures byte for byte (x fastest, then y, then z). */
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
	KF_VK_FORMAT_R32G32B32A32_SFLOAT = 109,
};

/* vkFormat that texture c (0..3) of v is exported as. */
uint32_t kf_ktx2_vk_format(const kf_volume *v, int c);

/* Exact size of the KTX2 file for texture c of v; 0 when v or c is invalid. */
size_t kf_ktx2_size(const kf_volume *v, int c);

/* Writes the KTX2 file for texture c into buf (cap bytes). Returns its size, or -1 with err
 * (KF_ERR_INTERNAL: bad c or textures missing; KF_ERR_LIMIT: cap too small). */
int64_t kf_ktx2_encode(const kf_volume *v, int c, void *buf, size_t cap, kf_error *err);

/* Writes it to path atomically. Returns bytes written or -1. */
int64_t kf_ktx2_write(const char *path, const kf_volume *v, int c, kf_error *err);

#ifdef __cplusplus
}
#endif
#endif
