/* png.h - 8-bit RGB PNG writing for debug images (libpng), written atomically. */
#ifndef KILN_PNG_H
#define KILN_PNG_H

#include <stdint.h>

#include "formats/error.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Writes w x h RGB8 pixels (row 0 = top, 3 bytes a pixel) to path. Returns 0 or -1 with err
 * (KF_ERR_IO). */
int kf_png_write_rgb8(const char *path, uint32_t w, uint32_t h, const uint8_t *rgb,
	kf_error *err);

#ifdef __cplusplus
}
#endif
#endif
