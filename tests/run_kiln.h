/* run_kiln.h - runs the kiln executable ($KILN_BIN, set by ctest) from a test, with stdout and
 * stderr captured: what the CLI tests assert on. */
#ifndef KILN_TEST_RUN_KILN_H
#define KILN_TEST_RUN_KILN_H

#include <stdio.h>
#include <stdlib.h>
#include <sys/wait.h>

typedef struct run_result {
	int code; /* the exit code; 128 when it did not exit */
	char out[1 << 16], err[1 << 16];
} run_result;

static inline void run_slurp(const char *path, char *buf, size_t cap)
{
	FILE *f = fopen(path, "rb");
	size_t n = f ? fread(buf, 1, cap - 1, f) : 0;
	buf[n] = 0;
	if (f)
		fclose(f);
}

/* Runs "$KILN_BIN args" in dir with a shell; the result is static (the next call reuses it). */
static inline run_result *run(const char *dir, const char *args)
{
	static run_result r;
	const char *bin = getenv("KILN_BIN");
	char cmd[8192], p[4096];
	snprintf(cmd, sizeof cmd, "cd '%s' && '%s' %s >'%s/.out' 2>'%s/.err'", dir, bin ? bin : "kiln",
		args, dir, dir);
	int st = system(cmd);
	r.code = WIFEXITED(st) ? WEXITSTATUS(st) : 128;
	snprintf(p, sizeof p, "%s/.out", dir);
	run_slurp(p, r.out, sizeof r.out);
	snprintf(p, sizeof p, "%s/.err", dir);
	run_slurp(p, r.err, sizeof r.err);
	return &r;
}

#endif
