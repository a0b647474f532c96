/* exr.c - OpenEXR reading and atomic writing on OpenEXR's C core (see exr.h). */
#include "formats/exr.h"
#include "formats/alloc.h"

#include <errno.h>
#include <fcntl.h>
#include <libgen.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include <OpenEXR/openexr.h>

/* Our stream: the core calls back into these so that no message reaches stderr and every
 * failure keeps its text for the kf_error. */
typedef struct exr_io {
	int fd;
	int64_t size;       /* file size (reading) */
	int io_errno;       /* errno of the first failed read or write */
	char msg[512];      /* first message the core reported */
} exr_io;

static void io_error_handler(exr_const_context_t ctxt, exr_result_t code, const char *msg)
{
	void *ud = NULL;
	if (exr_get_user_data(ctxt, &ud) != EXR_ERR_SUCCESS || !ud)
		return;
	exr_io *io = ud;
	if (!io->msg[0])
		snprintf(io->msg, sizeof io->msg, "%s", msg ? msg : exr_get_default_error_message(code));
}

static int64_t io_read(exr_const_context_t ctxt, void *ud, void *buf, uint64_t sz, uint64_t off,
	exr_stream_error_func_ptr_t error_cb)
{
	(void)ctxt; (void)error_cb;
	exr_io *io = ud;
	uint64_t done = 0;
	while (done < sz) {
		ssize_t r = pread(io->fd, (char *)buf + done, sz - done, (off_t)(off + done));
		if (r < 0 && errno == EINTR)
			continue;
		if (r < 0) {
			if (!io->io_errno)
				io->io_errno = errno;
			return -1;
		}
		if (r == 0)
			break; /* end of file: the core sees a short read and reports truncation */
		done += (uint64_t)r;
	}
	return (int64_t)done;
}

static int64_t io_size(exr_const_context_t ctxt, void *ud)
{
	(void)ctxt;
	return ((exr_io *)ud)->size;
}

static int64_t io_write(exr_const_context_t ctxt, void *ud, const void *buf, uint64_t sz,
	uint64_t off, exr_stream_error_func_ptr_t error_cb)
{
	(void)ctxt; (void)error_cb;
	exr_io *io = ud;
	uint64_t done = 0;
	while (done < sz) {
		ssize_t r = pwrite(io->fd, (const char *)buf + done, sz - done, (off_t)(off + done));
		if (r < 0 && errno == EINTR)
			continue;
		if (r <= 0) {
			if (!io->io_errno)
				io->io_errno = r < 0 ? errno : ENOSPC;
			return -1;
		}
		done += (uint64_t)r;
	}
	return (int64_t)done;
}

/* The core's error text, or its code's default text when the handler saw nothing. */
static const char *io_msg(const exr_io *io, exr_result_t rv)
{
	if (io->io_errno)
		return strerror(io->io_errno);
	return io->msg[0] ? io->msg : exr_get_default_error_message(rv);
}

/* An allocation inside OpenEXR failed (its own allocator, not kf_malloc: no size is known). */
static int exr_nomem(kf_error *err, const char *path, const char *what)
{
	return kf_fail(err, KF_ERR_NOMEM, "%s: %s: out of memory (inside OpenEXR)", path, what);
}

/* Which of R, G, B, A (0..3) a channel name is: exact, or the last component of a layer
 * name ("diffuse.R"); -1 for other channels. */
static int rgba_slot(const char *name, int exact)
{
	static const char *names[4] = {"R", "G", "B", "A"};
	const char *last = strrchr(name, '.');
	for (int k = 0; k < 4; k++) {
		if (exact ? strcmp(name, names[k]) == 0 : (last && strcmp(last + 1, names[k]) == 0))
			return k;
	}
	return -1;
}

/* Decodes one chunk whose top-left pixel is (x0, y0) relative to the data window. Each
 * channel is decoded into its own plane of scratch and interleaved here: OpenEXRCore 3.1's
 * specialised 4-channel half -> float interleaving routine ignores the pointer order, so
 * decoding an (alphabetically stored) ABGR file straight into RGBA swapped the channels. */
static exr_result_t decode_chunk(exr_context_t ctxt, const exr_chunk_info_t *ci, const char *slot_names[4],
	float *rgba, uint32_t w, uint32_t h, uint32_t x0, uint32_t y0, bool *scratch_failed)
{
	size_t cw = (size_t)ci->width, chh = (size_t)ci->height;
	if (ci->width <= 0 || ci->height <= 0 || x0 + cw > w || y0 + chh > h)
		return EXR_ERR_CORRUPT_CHUNK;
	float *scratch = kf_mallocarray(cw * chh, 4 * sizeof(float));
	if (!scratch) {
		*scratch_failed = true;
		return EXR_ERR_OUT_OF_MEMORY;
	}
	exr_decode_pipeline_t dec = EXR_DECODE_PIPELINE_INITIALIZER;
	exr_result_t rv = exr_decoding_initialize(ctxt, 0, ci, &dec);
	if (rv != EXR_ERR_SUCCESS) {
		free(scratch);
		return rv;
	}
	int used[4] = {0, 0, 0, 0};
	for (int c = 0; c < dec.channel_count; c++) {
		exr_coding_channel_info_t *ch = &dec.channels[c];
		ch->decode_to_ptr = NULL;
		for (int k = 0; k < 4; k++) {
			if (slot_names[k] && strcmp(slot_names[k], ch->channel_name) == 0) {
				ch->decode_to_ptr = (uint8_t *)(scratch + (size_t)k * cw * chh);
				ch->user_pixel_stride = (int32_t)sizeof(float);
				ch->user_line_stride = (int32_t)(cw * sizeof(float));
				ch->user_data_type = EXR_PIXEL_FLOAT;
				ch->user_bytes_per_element = sizeof(float);
				used[k] = 1;
			}
		}
	}
	rv = exr_decoding_choose_default_routines(ctxt, 0, &dec);
	if (rv == EXR_ERR_SUCCESS)
		rv = exr_decoding_run(ctxt, 0, &dec);
	exr_result_t rd = exr_decoding_destroy(ctxt, &dec);
	if (rv == EXR_ERR_SUCCESS)
		rv = rd;
	if (rv == EXR_ERR_SUCCESS)
		for (size_t yy = 0; yy < chh; yy++)
			for (size_t xx = 0; xx < cw; xx++)
				for (int k = 0; k < 4; k++)
					if (used[k])
						rgba[(((size_t)y0 + yy) * w + x0 + xx) * 4 + k] = scratch[(size_t)k * cw * chh + yy * cw + xx];
	free(scratch);
	return rv;
}

int kf_exr_read_rgba(const char *path, uint32_t *w_out, uint32_t *h_out, float **rgba_out, kf_error *err)
{
	*rgba_out = NULL;
	*w_out = *h_out = 0;
	exr_io io = {.fd = -1};
	io.fd = open(path, O_RDONLY | O_CLOEXEC);
	if (io.fd < 0)
		return kf_fail(err, errno == ENOENT ? KF_ERR_MISSING : KF_ERR_IO, "%s: cannot open: %s", path,
			strerror(errno));
	struct stat st;
	if (fstat(io.fd, &st) != 0 || !S_ISREG(st.st_mode)) {
		close(io.fd);
		return kf_fail(err, KF_ERR_IO, "%s: not a regular file", path);
	}
	io.size = st.st_size;

	/* Check the magic ourselves: "not an EXR" should say so, not "bad header". */
	unsigned char magic[4] = {0};
	if (io_read(NULL, &io, magic, 4, 0, NULL) != 4 || magic[0] != 0x76 || magic[1] != 0x2f ||
		magic[2] != 0x31 || magic[3] != 0x01) {
		close(io.fd);
		return kf_fail(err, KF_ERR_SYNTAX, "%s: not an OpenEXR file (bad magic number)", path);
	}

	exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
	init.error_handler_fn = io_error_handler;
	init.user_data = &io;
	init.read_fn = io_read;
	init.size_fn = io_size;
	/* A truncated file must fail, not be silently patched up with missing chunks. */
	init.flags = EXR_CONTEXT_FLAG_DISABLE_CHUNK_RECONSTRUCTION;
	exr_context_t ctxt = NULL;
	exr_result_t rv = exr_start_read(&ctxt, path, &init);
	int ret = -1;
	float *rgba = NULL;
	if (rv == EXR_ERR_OUT_OF_MEMORY) {
		exr_nomem(err, path, "reading the header");
		goto done;
	}
	if (rv != EXR_ERR_SUCCESS) {
		kf_fail(err, rv == EXR_ERR_READ_IO ? KF_ERR_CORRUPT : KF_ERR_SYNTAX,
			"%s: bad OpenEXR header: %s", path, io_msg(&io, rv));
		goto done;
	}
	exr_storage_t storage;
	exr_attr_box2i_t dw;
	const exr_attr_chlist_t *chl = NULL;
	if (exr_get_storage(ctxt, 0, &storage) != EXR_ERR_SUCCESS ||
		exr_get_data_window(ctxt, 0, &dw) != EXR_ERR_SUCCESS ||
		exr_get_channels(ctxt, 0, &chl) != EXR_ERR_SUCCESS || !chl) {
		kf_fail(err, KF_ERR_SYNTAX, "%s: OpenEXR header lacks storage, data window or channels", path);
		goto done;
	}
	if (storage != EXR_STORAGE_SCANLINE && storage != EXR_STORAGE_TILED) {
		kf_fail(err, KF_ERR_SCHEMA, "%s: deep OpenEXR images are not supported", path);
		goto done;
	}
	int64_t w = (int64_t)dw.max.x - dw.min.x + 1, h = (int64_t)dw.max.y - dw.min.y + 1;
	if (w <= 0 || h <= 0 || w * h > KF_EXR_MAX_PIXELS) {
		kf_fail(err, KF_ERR_LIMIT, "%s: data window %lldx%lld is empty or over the %lld pixels kiln "
			"reads (1 GiB as RGBA floats; a sky needs far fewer)", path, (long long)w, (long long)h,
			(long long)KF_EXR_MAX_PIXELS);
		goto done;
	}
	/* no image compresses past about a thousand to one (ZIP's bound; RLE's is 64): a header
	 * claiming more pixels than that of its file is a bomb, refused before the allocation */
	if (w * h > (int64_t)io.size * KF_EXR_MAX_PIXELS_PER_BYTE) {
		kf_fail(err, KF_ERR_CORRUPT, "%s: data window %lldx%lld in a file of %lld bytes: more "
			"pixels than any compression holds (%d a byte)", path, (long long)w, (long long)h,
			(long long)io.size, KF_EXR_MAX_PIXELS_PER_BYTE);
		goto done;
	}

	/* Map channels to R, G, B, A: exact names first, else layer-suffixed ones. */
	const char *slot_names[4] = {NULL, NULL, NULL, NULL};
	for (int pass = 1; pass >= 0; pass--)
		for (int c = 0; c < chl->num_channels; c++) {
			const exr_attr_chlist_entry_t *e = &chl->entries[c];
			int k = rgba_slot(e->name.str, pass);
			if (k < 0 || slot_names[k])
				continue;
			if (e->x_sampling != 1 || e->y_sampling != 1) {
				kf_fail(err, KF_ERR_SCHEMA, "%s: channel %s is subsampled (%dx%d); not supported",
					path, e->name.str, e->x_sampling, e->y_sampling);
				goto done;
			}
			slot_names[k] = e->name.str;
		}
	for (int k = 0; k < 3; k++)
		if (!slot_names[k]) {
			kf_fail(err, KF_ERR_SCHEMA, "%s: no %c channel (an RGB or RGBA image is needed)", path,
				"RGB"[k]);
			goto done;
		}

	rgba = kf_mallocarray((size_t)(w * h), 4 * sizeof(float));
	if (!rgba) {
		kf_nomem(err, "%s: %lldx%lld pixels", path, (long long)w, (long long)h);
		goto done;
	}
	bool scratch_failed = false;
	for (int64_t i = 0; i < w * h; i++) {
		rgba[i * 4 + 0] = rgba[i * 4 + 1] = rgba[i * 4 + 2] = 0.0f;
		rgba[i * 4 + 3] = 1.0f;
	}

	if (storage == EXR_STORAGE_SCANLINE) {
		int32_t spc = 0;
		rv = exr_get_scanlines_per_chunk(ctxt, 0, &spc);
		if (rv != EXR_ERR_SUCCESS || spc <= 0) {
			kf_fail(err, KF_ERR_SYNTAX, "%s: bad scanline chunking: %s", path, io_msg(&io, rv));
			goto done;
		}
		for (int64_t y = dw.min.y; y <= dw.max.y; y += spc) {
			exr_chunk_info_t ci;
			rv = exr_read_scanline_chunk_info(ctxt, 0, (int)y, &ci);
			if (rv == EXR_ERR_SUCCESS)
				rv = decode_chunk(ctxt, &ci, slot_names, rgba, (uint32_t)w, (uint32_t)h, 0,
					(uint32_t)(ci.start_y - dw.min.y), &scratch_failed);
			if (scratch_failed) {
				kf_nomem(err, "%s: scanlines from %lld: decoding scratch", path,
					(long long)(y - dw.min.y));
				goto done;
			}
			if (rv == EXR_ERR_OUT_OF_MEMORY) {
				exr_nomem(err, path, "decoding scanlines");
				goto done;
			}
			if (rv != EXR_ERR_SUCCESS) {
				kf_fail(err, KF_ERR_CORRUPT, "%s: scanlines from %lld: truncated or damaged pixel data: %s",
					path, (long long)(y - dw.min.y), io_msg(&io, rv));
				goto done;
			}
		}
	} else {
		int32_t tw = 0, th = 0;
		rv = exr_get_tile_sizes(ctxt, 0, 0, 0, &tw, &th);
		if (rv != EXR_ERR_SUCCESS || tw <= 0 || th <= 0) {
			kf_fail(err, KF_ERR_SYNTAX, "%s: bad tile description: %s", path, io_msg(&io, rv));
			goto done;
		}
		int64_t ntx = (w + tw - 1) / tw, nty = (h + th - 1) / th;
		for (int64_t ty = 0; ty < nty; ty++)
			for (int64_t tx = 0; tx < ntx; tx++) {
				exr_chunk_info_t ci;
				rv = exr_read_tile_chunk_info(ctxt, 0, (int)tx, (int)ty, 0, 0, &ci);
				if (rv == EXR_ERR_SUCCESS)
					rv = decode_chunk(ctxt, &ci, slot_names, rgba, (uint32_t)w, (uint32_t)h, (uint32_t)(tx * tw),
						(uint32_t)(ty * th), &scratch_failed);
				if (scratch_failed) {
					kf_nomem(err, "%s: tile (%lld, %lld): decoding scratch", path,
						(long long)tx, (long long)ty);
					goto done;
				}
				if (rv == EXR_ERR_OUT_OF_MEMORY) {
					exr_nomem(err, path, "decoding tiles");
					goto done;
				}
				if (rv != EXR_ERR_SUCCESS) {
					kf_fail(err, KF_ERR_CORRUPT, "%s: tile (%lld, %lld): truncated or damaged pixel data: %s",
						path, (long long)tx, (long long)ty, io_msg(&io, rv));
					goto done;
				}
			}
	}
	*rgba_out = rgba;
	rgba = NULL;
	*w_out = (uint32_t)w;
	*h_out = (uint32_t)h;
	ret = 0;
done:
	free(rgba);
	if (ctxt)
		exr_finish(&ctxt);
	close(io.fd);
	return ret;
}

/* fsyncs the directory holding path, so the rename itself survives a crash. */
static void sync_parent_dir(const char *path)
{
	char buf[PATH_MAX];
	snprintf(buf, sizeof buf, "%s", path);
	int dfd = open(dirname(buf), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
	if (dfd >= 0) {
		fsync(dfd);
		close(dfd);
	}
}

int kf_exr_write(const char *path, uint32_t w, uint32_t h, const char *const *names,
	uint32_t nc, const float *data, const kf_exr_write_options *opt, kf_error *err)
{
	kf_exr_write_options o = {0};
	if (opt)
		o = *opt;
	if (w == 0 || h == 0 || w > INT32_MAX / 2 || h > INT32_MAX / 2 || nc == 0 || nc > 1024 || !data)
		return kf_fail(err, KF_ERR_SCHEMA, "%s: cannot write a %ux%u EXR of %u channels", path, w, h, nc);
	for (uint32_t i = 0; i < nc; i++) {
		if (!names[i] || !names[i][0] || strlen(names[i]) > 255)
			return kf_fail(err, KF_ERR_SCHEMA, "%s: channel %u has an empty or too long name", path, i);
		for (uint32_t j = 0; j < i; j++)
			if (strcmp(names[i], names[j]) == 0)
				return kf_fail(err, KF_ERR_DUPLICATE, "%s: channel name '%s' given twice", path, names[i]);
	}

	char tmp[PATH_MAX];
	/* "<path>.tmp.<pid>.exr": the writer's pid, as formats/atomic_write.c's temporaries */
	if (snprintf(tmp, sizeof tmp, "%s.tmp.%ld.exr", path, (long)getpid()) >= (int)sizeof tmp)
		return kf_fail(err, KF_ERR_IO, "%s: path too long", path);
	exr_io io = {.fd = -1};
	io.fd = open(tmp, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
	if (io.fd < 0)
		return kf_fail(err, KF_ERR_IO, "%s: cannot create: %s", tmp, strerror(errno));

	exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
	init.error_handler_fn = io_error_handler;
	init.user_data = &io;
	init.write_fn = io_write;
	exr_context_t ctxt = NULL;
	int part = 0;
	const char *stage = "start";
	exr_result_t rv = exr_start_write(&ctxt, tmp, EXR_WRITE_FILE_DIRECTLY, &init);
	if (rv == EXR_ERR_SUCCESS) {
		stage = "header";
		rv = exr_add_part(ctxt, NULL, EXR_STORAGE_SCANLINE, &part);
	}
	if (rv == EXR_ERR_SUCCESS)
		rv = exr_initialize_required_attr_simple(ctxt, part, (int32_t)w, (int32_t)h,
			o.zip ? EXR_COMPRESSION_ZIP : EXR_COMPRESSION_NONE);
	for (uint32_t i = 0; i < nc && rv == EXR_ERR_SUCCESS; i++)
		rv = exr_add_channel(ctxt, part, names[i], o.half ? EXR_PIXEL_HALF : EXR_PIXEL_FLOAT,
			EXR_PERCEPTUALLY_LOGARITHMIC, 1, 1);
	if (rv == EXR_ERR_SUCCESS)
		rv = exr_write_header(ctxt);
	int32_t spc = 0;
	if (rv == EXR_ERR_SUCCESS)
		rv = exr_get_scanlines_per_chunk(ctxt, part, &spc);
	if (rv == EXR_ERR_SUCCESS && spc <= 0)
		rv = EXR_ERR_INVALID_ARGUMENT;
	for (uint32_t y = 0; y < h && rv == EXR_ERR_SUCCESS; y += (uint32_t)spc) {
		stage = "pixels";
		exr_chunk_info_t ci;
		exr_encode_pipeline_t enc = EXR_ENCODE_PIPELINE_INITIALIZER;
		rv = exr_write_scanline_chunk_info(ctxt, part, (int)y, &ci);
		if (rv == EXR_ERR_SUCCESS)
			rv = exr_encoding_initialize(ctxt, part, &ci, &enc);
		if (rv != EXR_ERR_SUCCESS)
			break;
		/* The core sorts channels by name; find each one's place in the caller's list. */
		for (int c = 0; c < enc.channel_count; c++) {
			exr_coding_channel_info_t *ch = &enc.channels[c];
			uint32_t k = 0;
			while (k < nc && strcmp(names[k], ch->channel_name) != 0)
				k++;
			if (k == nc) {
				rv = EXR_ERR_INVALID_ARGUMENT;
				break;
			}
			size_t first = o.planar ? (size_t)k * w * h + (size_t)y * w : ((size_t)y * w) * nc + k;
			ch->encode_from_ptr = (const uint8_t *)(data + first);
			ch->user_pixel_stride = (int32_t)((o.planar ? 1 : nc) * sizeof(float));
			ch->user_line_stride = (int32_t)((o.planar ? 1 : nc) * w * sizeof(float));
			ch->user_data_type = EXR_PIXEL_FLOAT;
			ch->user_bytes_per_element = sizeof(float);
		}
		if (rv == EXR_ERR_SUCCESS)
			rv = exr_encoding_choose_default_routines(ctxt, part, &enc);
		if (rv == EXR_ERR_SUCCESS)
			rv = exr_encoding_run(ctxt, part, &enc);
		exr_result_t rd = exr_encoding_destroy(ctxt, &enc);
		if (rv == EXR_ERR_SUCCESS)
			rv = rd;
	}
	if (ctxt) {
		/* exr_finish writes the chunk offset table; its failure is a failed write too. */
		exr_result_t rf = exr_finish(&ctxt);
		if (rv == EXR_ERR_SUCCESS)
			rv = rf;
	}
	int ret = 0;
	if (rv == EXR_ERR_OUT_OF_MEMORY) {
		ret = kf_fail(err, KF_ERR_NOMEM, "%s: writing EXR (%s): out of memory (inside OpenEXR)",
			path, stage);
	} else if (rv != EXR_ERR_SUCCESS) {
		ret = kf_fail(err, KF_ERR_IO, "%s: writing EXR (%s): %s", path, stage, io_msg(&io, rv));
	} else if (fsync(io.fd) != 0) {
		ret = kf_fail(err, KF_ERR_IO, "%s: fsync: %s", tmp, strerror(errno));
	}
	if (close(io.fd) != 0 && ret == 0)
		ret = kf_fail(err, KF_ERR_IO, "%s: close: %s", tmp, strerror(errno));
	if (ret == 0 && rename(tmp, path) != 0)
		ret = kf_fail(err, KF_ERR_IO, "%s: cannot rename into place: %s", path, strerror(errno));
	if (ret != 0) {
		unlink(tmp);
		return ret;
	}
	sync_parent_dir(path);
	return 0;
}
