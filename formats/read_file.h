/* read_file.h - a whole file into memory: the one reader behind manifests, volume files, the
 * build log, cache records and blobs. */
#ifndef KILN_READ_FILE_H
#define KILN_READ_FILE_H

#include <stddef.h>

#include "formats/error.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Reads all of path into *data (malloc'd, with a NUL after the last byte so text can be parsed
 * in place; *size counts the bytes without it). Returns 0, or -1 with err (may be NULL):
 * KF_ERR_IO "<path>: cannot open: <why>" or "<path>: cannot read: <why>", with errno left as
 * the failing call set it (ENOENT: no such file), or KF_ERR_NOMEM naming the size; *data is
 * then NULL. */
int kf_read_file(const char *path, void **data, size_t *size, kf_error *err);

/* The same for files kiln wrote itself (the cache, OUT/.kiln), which something else may have
 * replaced: path must be a regular file, not reached through a symbolic link (O_NOFOLLOW),
 * opened without blocking (a FIFO cannot hang the build), of at most max bytes; else
 * KF_ERR_CORRUPT ("is a symbolic link", "not a regular file") or KF_ERR_LIMIT. */
int kf_read_file_limited(const char *path, size_t max, void **data, size_t *size, kf_error *err);

/* The same as kf_read_file_limited, into pages of its own (kf_map_pages: a log of ten
 * megabytes costs one mapping call instead of a fault per page): *map_len is what
 * kf_unmap_pages(*data, *map_len) releases. A file that grows while it is read is an error
 * (KF_ERR_IO): these are files kiln replaces whole, never appends to. */
int kf_read_file_pages(const char *path, size_t max, void **data, size_t *size, size_t *map_len,
	kf_error *err);

#ifdef __cplusplus
}
#endif
#endif
