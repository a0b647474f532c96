/* atomic_write.c - temp file + fsync + rename + directory fsync. */
#include "formats/atomic_write.h"
#include "formats/alloc.h"

#include <errno.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

int kf_write_atomic(const char *path, const void *data, size_t size, kf_error *err)
{
	/* "<path>.tmp.<pid>.XXXXXX": the writer's pid, so a sweep of leftovers removes only those
	 * whose writer is gone (pipeline/build/build.c) */
	size_t pl = strlen(path), cap = pl + 40;
	char *tmp = kf_malloc(cap);
	if (!tmp)
		return kf_nomem(err, "%s: temporary file name", path);
	memcpy(tmp, path, pl);
	snprintf(tmp + pl, cap - pl, ".tmp.%ld.XXXXXX", (long)getpid());
	int fd = mkstemp(tmp);
	if (fd < 0) {
		int e = errno;
		free(tmp);
		return kf_fail(err, KF_ERR_IO, "%s: cannot create temporary file: %s", path, strerror(e));
	}
	const unsigned char *p = data;
	size_t left = size;
	while (left > 0) {
		ssize_t w = write(fd, p, left);
		if (w < 0 && errno == EINTR)
			continue;
		if (w <= 0) {
			int e = w < 0 ? errno : EIO;
			close(fd);
			unlink(tmp);
			free(tmp);
			return kf_fail(err, KF_ERR_IO, "%s: write failed: %s", path, strerror(e));
		}
		p += w;
		left -= (size_t)w;
	}
	/* mkstemp makes 0600; outputs are ordinary files others may read */
	if (fchmod(fd, 0644) != 0 || fsync(fd) != 0) {
		int e = errno;
		close(fd);
		unlink(tmp);
		free(tmp);
		return kf_fail(err, KF_ERR_IO, "%s: fsync failed: %s", path, strerror(e));
	}
	if (close(fd) != 0 || rename(tmp, path) != 0) {
		int e = errno;
		unlink(tmp);
		free(tmp);
		return kf_fail(err, KF_ERR_IO, "%s: cannot replace file: %s", path, strerror(e));
	}
	/* make the rename durable; a failure to open the directory is not an error of the data.
	 * The directory name is cut from a copy of path in tmp (pl + 40 bytes), so nothing here
	 * allocates after the rename. */
	char *dir = tmp;
	memcpy(dir, path, pl + 1);
	{
		char *slash = strrchr(dir, '/');
		const char *d = ".";
		if (slash) {
			*(slash == dir ? slash + 1 : slash) = 0;
			d = dir;
		}
		int dfd = open(d, O_RDONLY | O_DIRECTORY);
		if (dfd >= 0) {
			fsync(dfd);
			close(dfd);
		}
	}
	free(tmp);
	return 0;
}
