/* exr.h - OpenEXR images in and out: sky maps in, debug slices of GI volumes out.
 *
 * Built on OpenEXR's C core (OpenEXRCore) with kiln's own file I/O callbacks, so errors come
 * back as kf_error text (the core would otherwise print to stderr) and writes can be made
 * atomic. Only the first part and level 0 of a file are read; deep files are refused. */
#ifndef KILN_EXR_H
#define KILN_EXR_H

#include <stdbool.h>
#include <stdint.h>

#include "formats/error.h"

/* The most pixels kf_exr_read_rgba reads: 2^26 (1 GiB as RGBA floats). A header claiming more
 * (a 368-byte file can) is refused before anything is allocated. */
#define KF_EXR_MAX_PIXELS (INT64_C(1) << 26)
/* ...and at most this many pixels per byte of the file (half-float RGB at ZIP's ~1000:1 is
 * under 200; 2048 leaves room for any real image, and refuses a tiny file claiming millions). */
#define KF_EXR_MAX_PIXELS_PER_BYTE 2048

#ifdef __cplusplus
extern "C" {
#endif

/* Reads the R, G, B (and A, 1 where absent) channels of a scanline or tiled EXR of half,
 * float or uint pixels into *rgba: malloc'd w*h*4 linear floats, interleaved, row 0 = the
 * top row of the data window (the caller frees it). Returns 0, or -1 with err (KF_ERR_IO:
 * cannot open; KF_ERR_SYNTAX: not an EXR; KF_ERR_SCHEMA: no R/G/B or unsupported layout;
 * KF_ERR_CORRUPT: truncated or damaged pixel data). *rgba is NULL on failure. */
int kf_exr_read_rgba(const char *path, uint32_t *w, uint32_t *h, float **rgba, kf_error *err);

/* How kf_exr_write stores its pixels; all zero = float, uncompressed, interleaved input. */
typedef struct kf_exr_write_options {
	bool half;     /* store 16-bit half floats (what artists' tools expect for images) */
	bool zip;      /* ZIP compression (lossless, 16 scanlines per chunk) */
	bool planar;   /* input is channel by channel (all of channel 0, then 1, ...) rather
	                  than interleaved per pixel */
} kf_exr_write_options;

/* Writes a w x h scanline EXR with channel_count channels named channel_names[i] (unique,
 * non-empty) from data (w*h*channel_count floats, row 0 on top; layout per opt, NULL =
 * defaults). Atomic: writes "path.tmp.<pid>", fsyncs and renames over path, so a reader sees
 * the old file or the whole new one; on failure the temporary is removed. Returns 0 or -1. */
int kf_exr_write(const char *path, uint32_t w, uint32_t h, const char *const *channel_names,
	uint32_t channel_count, const float *data, const kf_exr_write_options *opt, kf_error *err);

#ifdef __cplusplus
}
#endif
#endif
