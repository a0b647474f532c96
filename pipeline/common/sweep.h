/* sweep.h - content-addressed directories kiln keeps (OUT/.kiln/flat, OUT/.kiln/plan.d) hold
 * one file per live key: after a new set of keys is in place, the others are removed. */
#ifndef KILN_SWEEP_H
#define KILN_SWEEP_H

#include "pipeline/common/map.h"

/* Removes every file of dir whose name is not a key of keep (names starting with '.' stay: a
 * writer's temporaries are atomic_write's to clean). A directory that cannot be read is left. */
void kp_dir_keep_only(const char *dir, const kp_strmap *keep);

#endif
