/* sample_world.h - loads the sample world (SOURCE_DIR/manifests/forest/forest.wad.json) and
 * its instance index, for the tests and benchmarks that measure it. */
#ifndef KILN_TESTS_SAMPLE_WORLD_H
#define KILN_TESTS_SAMPLE_WORLD_H

#include <stdio.h>

#include "pipeline/world/index.h"
#include "pipeline/world/world.h"

/* 0, or prints "who: error" to stderr and returns 1 (a bench's exit code); src NULL is ".". */
static inline int kp_load_sample_world(const char *who, const char *src, kp_world *w, kp_index *ix)
{
	char path[4096];
	snprintf(path, sizeof path, "%s/manifests/forest/forest.wad.json", src ? src : ".");
	const char *m[1] = {path};
	kf_error err = {0};
	if (kp_world_load(m, 1, NULL, w, &err) != 0) {
		fprintf(stderr, "%s: %s\n", who, err.msg);
		kp_world_free(w);
		return 1;
	}
	if (kp_index_build(w, ix, &err) != 0) {
		fprintf(stderr, "%s: %s\n", who, err.msg);
		kp_world_free(w);
		return 1;
	}
	return 0;
}

#endif
