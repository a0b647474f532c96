/* lock.c - the output directory's lock. */
#include "pipeline/build/lock.h"

#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <string.h>
#include <sys/file.h>
#include <unistd.h>

#include "pipeline/volume/output.h"

static int open_lock(const char *out_dir, kf_error *err)
{
	char path[4096];
	if (snprintf(path, sizeof path, "%s/.kiln/lock", out_dir) >= (int)sizeof path)
		return kf_fail(err, KF_ERR_PATH, "%.80s...: the output directory's path is too long (%zu "
			"bytes; its lock's path would be over %zu)", out_dir, strlen(out_dir), sizeof path - 1);
	if (kp_mkdirs_below(out_dir, path, err) != 0)
		return -1;
	int fd = open(path, O_RDWR | O_CREAT | O_CLOEXEC | O_NOFOLLOW, 0644);
	if (fd < 0)
		return kf_fail(err, KF_ERR_IO, "%s: cannot open lock: %s", path, strerror(errno));
	return fd;
}

int kp_lock_acquire(const char *out_dir, bool wait, volatile sig_atomic_t *cancel, kf_error *err)
{
	int fd = open_lock(out_dir, err);
	if (fd < 0)
		return -1;
	for (;;) {
		if (flock(fd, LOCK_EX | (wait ? 0 : LOCK_NB)) == 0)
			return fd;
		if (errno == EINTR && wait && !(cancel && *cancel))
			continue; /* another signal: keep waiting */
		int e = errno;
		close(fd);
		if (e == EWOULDBLOCK || e == EINTR)
			return kf_fail(err, e == EINTR ? KF_ERR_CANCELLED : KF_ERR_LOCKED,
				e == EINTR ? "interrupted while waiting for the lock of %s (%s/.kiln/lock)" :
				"%s is locked by another kiln (%s/.kiln/lock); pass --wait to wait for it",
				out_dir, out_dir);
		return kf_fail(err, KF_ERR_IO, "%s/.kiln/lock: %s", out_dir, strerror(e));
	}
}

bool kp_lock_busy(const char *out_dir)
{
	char path[4096];
	if (snprintf(path, sizeof path, "%s/.kiln/lock", out_dir) >= (int)sizeof path)
		return false; /* kp_lock_acquire says why */
	int fd = open(path, O_RDWR | O_CLOEXEC);
	if (fd < 0)
		return false;
	bool busy = flock(fd, LOCK_EX | LOCK_NB) != 0 && errno == EWOULDBLOCK;
	close(fd);
	return busy;
}

void kp_lock_release(int fd)
{
	if (fd >= 0)
		close(fd);
}
