/* lock.h - one kiln at a time per output directory: flock(2) on OUT/.kiln/lock.
 *
 * flock rather than a pid file: the kernel drops it when the holder dies (SIGKILL included),
 * so a killed build never leaves a stale lock behind. */
#ifndef KILN_LOCK_H
#define KILN_LOCK_H

#include <signal.h>
#include <stdbool.h>

#include "formats/error.h"

/* Creates OUT/.kiln and locks OUT/.kiln/lock. When another process holds it: wait (blocking)
 * if wait is true, else fail with KF_ERR_LOCKED naming the directory. A signal that sets
 * *cancel (may be NULL) while waiting ends the wait with KF_ERR_CANCELLED. Returns the lock's
 * fd (keep it open for the build's duration; kp_lock_release closes it) or -1 with err. */
int kp_lock_acquire(const char *out_dir, bool wait, volatile sig_atomic_t *cancel, kf_error *err);

/* True when acquiring would block right now (another process holds the lock). */
bool kp_lock_busy(const char *out_dir);

void kp_lock_release(int fd);

#endif
