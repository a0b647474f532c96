/* atomic_write.h - replace a file so readers see the old bytes or the new, never a torn mix.
 *
 * A build tool killed mid-write (Ctrl-C, OOM, power) must not leave a half file that a later
 * no-op build takes for an output: the bytes go to a temporary file in the same directory
 * (so rename stays on one filesystem), are fsync'ed, and the temporary is renamed over path;
 * then the directory is fsync'ed so the rename itself is durable. */
#ifndef KILN_ATOMIC_WRITE_H
#define KILN_ATOMIC_WRITE_H

#include <stddef.h>

#include "formats/error.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Writes size bytes of data to path atomically. Returns 0, or -1 with KF_ERR_IO (path and
 * errno text in the message); on failure the temporary is removed and path is untouched. */
int kf_write_atomic(const char *path, const void *data, size_t size, kf_error *err);

#ifdef __cplusplus
}
#endif
#endif
