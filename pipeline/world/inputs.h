/* inputs.h - the inputs of a GI volume as entries: each reaching instance and light hashed
 * on its own (its content, transform and flags), and the reaching instances in canonical
 * order. The key (pipeline/build/key.h) combines the entry hashes, gather (gather.h) hands the
 * baker the instances in this order, and --explain lists them, so all three see one set.
 *
 * Entry hashes are sorted before they are combined, so the key depends on the set of inputs,
 * not on the order files list them; the bake's bytes depend on the set too. */
#ifndef KILN_INPUTS_H
#define KILN_INPUTS_H

#include <stdint.h>

#include "pipeline/common/hash.h"
#include "pipeline/world/index.h"
#include "pipeline/world/world.h"

/* Hash of one instance as an input: its mesh's content hash, world transform and the flags
 * that change surfels. */
kp_hash kp_instance_entry_hash(const kp_world *w, const kp_instance *in);

/* Hash of one light as an input (its world-space content and bake flags). */
kp_hash kp_light_entry_hash(const kp_light *l);

/* The reaching instances of volume vi (not excluded) in canonical order (by entry hash, then
 * index): *out malloc'd, returns the count; UINT64_MAX (and *out NULL) when out of memory. */
uint64_t kp_volume_inputs(const kp_world *w, const kp_index *ix, uint32_t vi, uint64_t **out);

/* The lights that reach volume vi (kp_light_reaches) in canonical order (by entry hash, then
 * index): *out malloc'd, returns the count; UINT32_MAX (and *out NULL) when out of memory. */
uint32_t kp_volume_lights(const kp_world *w, uint32_t vi, uint32_t **out);

#endif
