/* crc32c.h - CRC-32C (Castagnoli), the checksum of every section of a .kvol file.
 *
 * Why CRC-32C: it catches accidental damage (a flipped bit, a torn copy) with certainty for
 * every burst up to 32 bits and has a better Hamming distance than zlib's CRC-32 at the sizes
 * we store (iSCSI, ext4 and btrfs chose it for that); it needs no library, and the bake key
 * already gives content addressing, so a cryptographic hash would only cost time. */
#ifndef KILN_CRC32C_H
#define KILN_CRC32C_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Continues crc (0 to start) over size bytes; crc32c("123456789") = 0xE3069283. */
uint32_t kf_crc32c(uint32_t crc, const void *data, size_t size);

#ifdef __cplusplus
}
#endif
#endif
