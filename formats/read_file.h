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

#ifdef __cplusplus
}
#endif
#endif
