/* bake_threads.c - kp_parallel_for: pthreads pulling fixed-size blocks off an atomic counter. */
#include "pipeline/bake/bake_threads.h"

#include "formats/alloc.h"

#include <pthread.h>
#include <sched.h>
#include <time.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <unistd.h>

typedef struct pf_shared {
	kp_range_fn fn;
	void *ctx;
	uint64_t count, block;
	atomic_uint_fast64_t next;
	atomic_int cancelled;
	volatile sig_atomic_t *cancel;
} pf_shared;

typedef struct pf_worker {
	pf_shared *sh;
	uint32_t id;
} pf_worker;

static void *pf_run(void *arg)
{
	pf_worker *w = arg;
	pf_shared *sh = w->sh;
	for (;;) {
		if (sh->cancel && *sh->cancel) {
			atomic_store(&sh->cancelled, 1);
			break;
		}
		uint64_t b = atomic_fetch_add(&sh->next, sh->block);
		if (b >= sh->count)
			break;
		uint64_t e = b + sh->block < sh->count ? b + sh->block : sh->count;
		sh->fn(sh->ctx, w->id, b, e);
	}
	return NULL;
}

uint32_t kp_cpu_count(void)
{
	cpu_set_t set;
	if (sched_getaffinity(0, sizeof set, &set) == 0) {
		int n = CPU_COUNT(&set);
		if (n > 0)
			return (uint32_t)n;
	}
	long n = sysconf(_SC_NPROCESSORS_ONLN);
	return n > 0 ? (uint32_t)n : 1;
}

uint32_t kp_threads_resolve(uint32_t requested)
{
	return requested ? requested : kp_cpu_count();
}

int kp_parallel_for(uint32_t threads, uint64_t count, uint64_t block, kp_range_fn fn,
	void *ctx, volatile sig_atomic_t *cancel)
{
	if (block == 0)
		block = 1;
	if (threads == 0)
		threads = 1;
	uint64_t blocks = (count + block - 1) / block;
	if (threads > blocks)
		threads = blocks ? (uint32_t)blocks : 1;
	pf_shared sh = { .fn = fn, .ctx = ctx, .count = count, .block = block, .cancel = cancel };
	atomic_init(&sh.next, 0);
	atomic_init(&sh.cancelled, 0);
	pf_worker local[16];
	pthread_t tid_local[16];
	pf_worker *w = threads <= 16 ? local : kf_mallocarray(threads, sizeof *w);
	pthread_t *tid = threads <= 16 ? tid_local : kf_mallocarray(threads, sizeof *tid);
	uint32_t started = 1;
	if (!w || !tid) {
		/* no memory for the bookkeeping: run everything on the caller */
		if (w && w != local) free(w);
		if (tid && tid != tid_local) free(tid);
		pf_worker one = { &sh, 0 };
		pf_run(&one);
		return atomic_load(&sh.cancelled) ? 1 : 0;
	}
	for (uint32_t i = 0; i < threads; i++) {
		w[i].sh = &sh;
		w[i].id = i;
	}
	for (uint32_t i = 1; i < threads; i++) {
		if (pthread_create(&tid[started], NULL, pf_run, &w[started]) != 0)
			break;
		started++;
	}
	pf_run(&w[0]);
	for (uint32_t i = 1; i < started; i++)
		pthread_join(tid[i], NULL);
	if (w != local) free(w);
	if (tid != tid_local) free(tid);
	return atomic_load(&sh.cancelled) ? 1 : 0;
}

double kp_now_seconds(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}
