/* index.h - a bounding-volume hierarchy over instance world bounds, to find what reaches a
 * volume's influence region without testing every instance (a nightly world has a million
 * instances and ten thousand volumes). */
#ifndef KILN_INDEX_H
#define KILN_INDEX_H

#include <stdint.h>

#include "pipeline/world/world.h"

typedef struct kp_index_node {
	kf_aabb box;
	uint32_t first, count; /* leaf: range in kp_index.order; inner: count 0, first = right child */
} kp_index_node;

typedef struct kp_index {
	kp_index_node *nodes; uint32_t node_count;
	uint64_t *order;      /* instance indices, leaves' ranges index into this */
	kf_aabb *bounds;      /* per instance world bounds */
	uint64_t count;
} kp_index;

/* Builds the index over all of w's instances. 0, or -1 with err on out of memory (*out is
 * then empty; kp_index_free may still be called). */
int kp_index_build(const kp_world *w, kp_index *out, kf_error *err);

/* The same over the instances of the wads marked in wads[] (by wad index, their own instances,
 * kp_wad.instance_first/count): a query finds only those. */
int kp_index_build_wads(const kp_world *w, const uint8_t *wads, kp_index *out, kf_error *err);

/* Calls fn for each instance whose world bounds overlap box, in increasing instance order
 * (so callers that hash what they visit get the same key whatever the tree's shape). The
 * result array *out (malloc'd, caller frees) holds the indices; returns the count, or
 * UINT64_MAX (and *out NULL) when out of memory. */
uint64_t kp_index_query(const kp_index *ix, const kf_aabb *box, uint64_t **out);

void kp_index_free(kp_index *ix);

#endif
