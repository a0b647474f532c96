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

/* Opens path for reading; strict: a regular file only, not through a symlink, opened without
 * blocking (a FIFO), at most max bytes. The descriptor, or -1 with err. */
static int open_checked(const char *path, bool strict, size_t max, struct stat *stp, kf_error *err)
{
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
	*stp = st;
	return fd;
}

/* Reads into buf until n bytes or the end: 0 with *got, or -1 (errno set). */
static int read_upto(int fd, char *buf, size_t n, size_t *got)
{
	*got = 0;
	while (*got < n) {
		ssize_t r = read(fd, buf + *got, n - *got);
		if (r < 0 && errno == EINTR)
			continue;
		if (r < 0)
			return -1;
		if (r == 0)
			break;
		*got += (size_t)r;
	}
	return 0;
}

static int read_all(const char *path, bool strict, size_t max, void **data, size_t *size, kf_error *err)
{
	*data = NULL;
	*size = 0;
	struct stat st;
	int fd = open_checked(path, strict, max, &st, err);
	if (fd < 0)
		return -1;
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
		size_t got;
		if (read_upto(fd, buf + len, cap - len, &got) != 0) {
			int e = errno;
			free(buf);
			close(fd);
			errno = e;
			return kf_fail(err, KF_ERR_IO, "%s: cannot read: %s", path, strerror(e));
		}
		len += got;
		if (strict && len > max) { /* grew while read */
			free(buf);
			close(fd);
			return kf_fail(err, KF_ERR_LIMIT, "%s: more than the %zu bytes expected", path, max);
		}
		if (len < cap)
			break; /* the end */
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

int kf_read_file_pages(const char *path, size_t max, void **data, size_t *size, size_t *map_len,
	kf_error *err)
{
	*data = NULL;
	*size = 0;
	*map_len = 0;
	struct stat st;
	int fd = open_checked(path, true, max, &st, err);
	if (fd < 0)
		return -1;
	/* the size stat gives, a NUL, and one byte more to see that the end is the end */
	size_t cap = (size_t)st.st_size + 2;
	char *buf = kf_map_pages(cap);
	if (!buf) {
		close(fd);
		return kf_nomem(err, "%s: file contents", path);
	}
	size_t len = 0;
	if (read_upto(fd, buf, cap - 1, &len) != 0) {
		int e = errno;
		kf_unmap_pages(buf, cap);
		close(fd);
		errno = e;
		return kf_fail(err, KF_ERR_IO, "%s: cannot read: %s", path, strerror(e));
	}
	close(fd);
	if (len > (size_t)st.st_size) {
		kf_unmap_pages(buf, cap);
		return kf_fail(err, KF_ERR_IO, "%s: grew while it was read", path);
	}
	buf[len] = 0;
	*data = buf;
	*size = len;
	*map_len = cap;
	return 0;
}
