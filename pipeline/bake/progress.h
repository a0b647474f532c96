/* progress.h - how far a bake is, from the stage names the backends report (pipeline/bake/bake.h's
 * progress callback): "surfels" and "direct" (short), then "bounce 1" .. "bounce B" and
 * "resolve", each a pass over every ray direction. The passes cost about the same, so the
 * fraction of passes done is the fraction of time spent: what "N s left" is computed from. */
#ifndef KILN_PROGRESS_H
#define KILN_PROGRESS_H

#include <stdint.h>
#include <stdio.h>
#include <string.h>

/* Fraction (0..1) of a bake with `bounces` bounce passes that is done when stage reports
 * done of total; 0 before the first pass. */
static inline double kp_bake_fraction(const char *stage, uint64_t done, uint64_t total, uint32_t bounces)
{
	double passes = (double)bounces + 1, f = total ? (double)done / (double)total : 0;
	unsigned k;
	if (sscanf(stage, "bounce %u", &k) == 1 && k >= 1)
		return ((double)(k - 1) + f) / passes;
	if (strcmp(stage, "resolve") == 0)
		return ((double)bounces + f) / passes;
	return 0;
}

#endif
