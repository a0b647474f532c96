/* fuzz_file.h - for harnesses whose parser reads a path: the input written to a file in this
 * process's own temporary directory (made once, removed at exit). */
#ifndef KILN_FUZZ_FILE_H
#define KILN_FUZZ_FILE_H

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static char fuzz_dir_[64];

static void fuzz_dir_remove_(void)
{
	char cmd[128];
	snprintf(cmd, sizeof cmd, "rm -rf '%s'", fuzz_dir_);
	if (system(cmd) != 0)
		fprintf(stderr, "fuzz: could not remove %s\n", fuzz_dir_);
}

/* The directory; abort()s if it cannot be made (the harness cannot run at all). */
static inline const char *fuzz_dir(void)
{
	if (!fuzz_dir_[0]) {
		snprintf(fuzz_dir_, sizeof fuzz_dir_, "/tmp/kiln-fuzz-XXXXXX");
		if (!mkdtemp(fuzz_dir_))
			abort();
		atexit(fuzz_dir_remove_);
	}
	return fuzz_dir_;
}

/* Writes data to <dir>/<name> and returns the path (static buffer). */
static inline const char *fuzz_file(const char *name, const uint8_t *data, size_t size)
{
	static char path[256];
	snprintf(path, sizeof path, "%s/%s", fuzz_dir(), name);
	FILE *f = fopen(path, "wb");
	if (!f || (size && fwrite(data, 1, size, f) != size) || fclose(f) != 0)
		abort();
	return path;
}

/* A failure must say why: a set id and a message. */
#define FUZZ_EXPECT_REASON(err) do { if ((err).id == KF_OK || (err).msg[0] == 0) abort(); } while (0)

#endif
