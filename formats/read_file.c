/* read_file.c - see read_file.h. */
#include "formats/read_file.h"
#include "formats/alloc.h"

#include <errno.h>
#include <fcntl.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

/* strict: a regular file only, not through a symlink, opened without blocking (a FIFO),
 * at most max bytes */
static int read_all(const char *path, bool strict, size_t max, void **data, size_t *size, kf_error *err)
{
	*data = NULL;
	*size = 0;
	int fd = open(path, O_RDONLY | O_CLOEXEC | (strict ? O_NOFOLLOW | O_NONBLOCK : 0));
	if (fd < 0) {
		int e = errno;
		if (strict && e == ELOOP) {
			errno = e;
			return kf_fail(err, KF_ERR_CORRUPT, "%s: is a symbolic link, not a file kiln wrote", path);
		}
		errno = e;
		return kf_fail(err, KF_ERR_IO, "%s: cannot open: %s", path, strerror(e));
	}
	struct stat st;
	if (fstat(fd, &st) != 0) {
		int e = errno;
		close(fd);
		errno = e;
		return kf_fail(err, KF_ERR_IO, "%s: cannot read: %s", path, strerror(e));
	}
	if (strict && !S_ISREG(st.st_mode)) {
		close(fd);
		return kf_fail(err, KF_ERR_CORRUPT, "%s: not a regular file", path);
	}
	if (strict && (uint64_t)st.st_size > max) {
		close(fd);
		return kf_fail(err, KF_ERR_LIMIT, "%s: %llu bytes, more than the %zu expected", path,
			(unsigned long long)st.st_size, max);
	}
	/* the size stat gives, plus room to see the end (a file that grows meanwhile is read whole) */
	size_t cap = st.st_size > 0 && (uint64_t)st.st_size < SIZE_MAX / 2 ? (size_t)st.st_size + 1 : 16384;
	size_t len = 0;
	char *buf = kf_malloc(cap + 1);
	if (!buf) {
		close(fd);
		return kf_nomem(err, "%s: file contents", path);
	}
	for (;;) {
		if (len == cap) {
			size_t ncap = cap * 2;
			if (ncap <= cap) {
				free(buf);
				close(fd);
				return kf_fail(err, KF_ERR_NOMEM, "%s: file contents: out of memory (the size overflows)", path);
			}
			char *nb = kf_realloc(buf, ncap + 1);
			if (!nb) {
				free(buf);
				close(fd);
				return kf_nomem(err, "%s: file contents", path);
			}
			buf = nb;
			cap = ncap;
		}
		ssize_t r = read(fd, buf + len, cap - len);
		if (r < 0 && errno == EINTR)
			continue;
		if (r < 0) {
			int e = errno;
			free(buf);
			close(fd);
			errno = e;
			return kf_fail(err, KF_ERR_IO, "%s: cannot read: %s", path, strerror(e));
		}
		if (r == 0)
			break;
		len += (size_t)r;
		if (strict && len > max) { /* grew while read */
			free(buf);
			close(fd);
			return kf_fail(err, KF_ERR_LIMIT, "%s: more than the %zu bytes expected", path, max);
		}
	}
	close(fd);
	buf[len] = 0;
	*data = buf;
	*size = len;
	return 0;
}

int kf_read_file(const char *path, void **data, size_t *size, kf_error *err)
{
	return read_all(path, false, SIZE_MAX, data, size, err);
}

int kf_read_file_limited(const char *path, size_t max, void **data, size_t *size, kf_error *err)
{
	return read_all(path, true, max, data, size, err);
}
