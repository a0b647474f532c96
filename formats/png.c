/* png.c - PNG encoding into memory with libpng, then one atomic write. */
#include "formats/png.h"

#include <png.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "formats/alloc.h"
#include "formats/atomic_write.h"

typedef struct membuf {
	uint8_t *data;
	size_t len, cap;
	int failed;
	char msg[256]; /* libpng's error message, kept so no message reaches stderr */
} membuf;

/* libpng's error callback: keeps the message and returns to the setjmp (it must not return).
 * libpng's own allocation failures say "Out of memory" or "insufficient memory". */
static void on_error(png_structp png, png_const_charp msg)
{
	membuf *m = png_get_error_ptr(png);
	if (m && !m->msg[0])
		snprintf(m->msg, sizeof m->msg, "%s", msg ? msg : "");
	png_longjmp(png, 1);
}

static int is_png_nomem(const membuf *m)
{
	return strstr(m->msg, "memory") != NULL;
}

static void on_write(png_structp png, png_bytep data, png_size_t n)
{
	membuf *m = png_get_io_ptr(png);
	if (m->failed)
		return;
	if (m->len + n > m->cap) {
		size_t nc = (m->cap ? m->cap * 2 : 4096) + n;
		uint8_t *nd = kf_realloc(m->data, nc);
		if (!nd) {
			m->failed = 1;
			return;
		}
		m->data = nd;
		m->cap = nc;
	}
	memcpy(m->data + m->len, data, n);
	m->len += n;
}

static void on_flush(png_structp png) { (void)png; }

int kf_png_write_rgb8(const char *path, uint32_t w, uint32_t h, const uint8_t *rgb,
	kf_error *err)
{
	if (w == 0 || h == 0)
		return kf_fail(err, KF_ERR_INTERNAL, "%s: empty image", path);
	png_bytep *rows = kf_mallocarray(h, sizeof *rows);
	/* volatile: modified between setjmp and a longjmp from libpng */
	membuf *volatile mp = rows ? kf_calloc(1, sizeof *mp) : NULL;
	if (!mp) {
		free(rows);
		return kf_nomem(err, "%s: PNG rows", path);
	}
	png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, mp, on_error, NULL);
	png_infop info = png ? png_create_info_struct(png) : NULL;
	if (!png || !info) {
		png_destroy_write_struct(&png, &info);
		free(rows);
		free(mp);
		return kf_fail(err, KF_ERR_NOMEM, "%s: PNG encoder: out of memory (inside libpng)", path);
	}
	if (setjmp(png_jmpbuf(png))) {
		png_destroy_write_struct(&png, &info);
		free(rows);
		int nomem = is_png_nomem(mp);
		free(mp->data);
		free(mp);
		if (nomem)
			return kf_fail(err, KF_ERR_NOMEM, "%s: PNG encoding: out of memory (inside libpng)", path);
		return kf_fail(err, KF_ERR_IO, "%s: PNG encoding failed", path);
	}
	png_set_write_fn(png, mp, on_write, on_flush);
	png_set_IHDR(png, info, w, h, 8, PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE,
		PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
	for (uint32_t y = 0; y < h; y++)
		rows[y] = (png_bytep)(rgb + (size_t)y * w * 3);
	png_set_rows(png, info, rows);
	png_write_png(png, info, PNG_TRANSFORM_IDENTITY, NULL);
	png_destroy_write_struct(&png, &info);
	free(rows);
	int rc = 0;
	if (mp->failed)
		rc = kf_nomem(err, "%s: PNG encoding buffer", path);
	else
		rc = kf_write_atomic(path, mp->data, mp->len, err);
	free(mp->data);
	free(mp);
	return rc;
}
