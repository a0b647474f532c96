/* enospc_preload.c - an LD_PRELOAD library for tests: write() and pwrite() to a file whose
 * path contains $ENOSPC_MATCH fail with ENOSPC, as on a full disk, so a test can fill the
 * disk under exactly one kind of file (a volume's .kvol temporary, the build log's). */
#include <dlfcn.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static int full(int fd)
{
	const char *m = getenv("ENOSPC_MATCH");
	if (!m || !*m || fd < 3)
		return 0;
	char link[64], path[4096];
	snprintf(link, sizeof link, "/proc/self/fd/%d", fd);
	ssize_t n = readlink(link, path, sizeof path - 1);
	if (n <= 0)
		return 0;
	path[n] = 0;
	return strstr(path, m) != NULL;
}

ssize_t write(int fd, const void *buf, size_t count)
{
	static ssize_t (*real)(int, const void *, size_t);
	if (!real)
		real = (ssize_t (*)(int, const void *, size_t))dlsym(RTLD_NEXT, "write");
	if (full(fd)) {
		errno = ENOSPC;
		return -1;
	}
	return real(fd, buf, count);
}

ssize_t pwrite(int fd, const void *buf, size_t count, off_t off)
{
	static ssize_t (*real)(int, const void *, size_t, off_t);
	if (!real)
		real = (ssize_t (*)(int, const void *, size_t, off_t))dlsym(RTLD_NEXT, "pwrite");
	if (full(fd)) {
		errno = ENOSPC;
		return -1;
	}
	return real(fd, buf, count, off);
}
