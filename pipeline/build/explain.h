/* explain.h - why a volume rebuilt, in terms of content: ninja's `-d explain`, but naming the
 * file, object and field that changed instead of a timestamp.
 *
 * A volume's record lists its key's inputs one per line, sorted:
 *   "S <field> <value>"                       a bake/format setting
 *   "I <entry> <mesh file>#<mesh> via <chain>" an instance (entry: its entry hash, 16 hex)
 *   "L <entry> <light> in <file>"             a light that reaches the region
 *   "D <volume id> <key>"                     a higher-priority volume it blends with
 * The build keeps the record of each key it built (OUT/.kiln/entries/<key>); the diff of the
 * previous build's record and the new one is the explanation. */
#ifndef KILN_EXPLAIN_H
#define KILN_EXPLAIN_H

#include <stdint.h>

#include "pipeline/bake/bake.h"
#include "pipeline/common/hash.h"
#include "pipeline/world/index.h"
#include "pipeline/world/world.h"

/* The record of volume vi baked by backend ("cpu", "vulkan") with options bo (dep_ids/
 * dep_keys: its higher-priority volumes). The S lines are kp_volume_key_fields
 * (pipeline/build/key.h). malloc'd text; NULL when out of memory. */
char *kp_explain_record(const kp_world *w, const kp_index *ix, uint32_t vi, const char *backend,
	const kp_bake_options *bo, const char *const *dep_ids, const kp_hash *dep_keys, uint32_t dep_count);

/* What changed from old to new, one "  <what>\n" line each, grouped by object; old NULL
 * gives a line saying there is no previous record. Lines not of the record format above are
 * ignored (old comes back from disk: a damaged record must not be read past its lines).
 * malloc'd text ("" when equal); NULL when out of memory. */
char *kp_explain_diff(const char *old_rec, const char *new_rec);

#endif
