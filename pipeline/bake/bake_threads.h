/* bake_threads.h - the one parallel loop every CPU bake stage runs on.
 *
 * Determinism (pipeline/bake/bake.h: same bytes for any thread count) is the caller's part: an
 * item must own its outputs (no two items write one value, no shared float sums), so which
 * thread happens to run an item cannot change a result. */
#ifndef KILN_BAKE_THREADS_H
#define KILN_BAKE_THREADS_H

#include <signal.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Work on items [begin, end) as worker `worker` (0 .. threads-1, for per-worker scratch). */
typedef void (*kp_range_fn)(void *ctx, uint32_t worker, uint64_t begin, uint64_t end);

/* Seconds on the monotonic clock (for stage timings and time-left estimates). */
double kp_now_seconds(void);

/* The CPUs this process may run on: its affinity mask's count (what Slurm, taskset, a cgroup
 * cpuset or docker --cpuset-cpus leave it), else the online cores; at least 1. */
uint32_t kp_cpu_count(void);

/* Number of threads to use for a request (0 = kp_cpu_count), at least 1. */
uint32_t kp_threads_resolve(uint32_t requested);

/* Runs fn over [0, count) in blocks of `block` items on up to `threads` threads, the caller
 * being worker 0. Polls *cancel (may be NULL) before every block. Returns 0 when every item
 * ran, 1 when cancelled (some items did not run). If a thread cannot be created the others
 * take its share, so the only failure is cancellation. */
int kp_parallel_for(uint32_t threads, uint64_t count, uint64_t block, kp_range_fn fn,
	void *ctx, volatile sig_atomic_t *cancel);

#ifdef __cplusplus
}
#endif
#endif
