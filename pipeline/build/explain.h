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

#include <stdbool.h>
#include <stddef.h>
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

/* One change between two records, grouped by object: a setting whose value changed (or
 * that appeared or went), a volume it blends with whose key changed, or `count` instances or
 * lights of one object whose entries changed, appeared or went. */
typedef enum kp_input_kind {
	KP_INPUT_SETTING, KP_INPUT_INSTANCE, KP_INPUT_LIGHT, KP_INPUT_VOLUME
} kp_input_kind;
typedef enum kp_change_kind { KP_CHANGE_CHANGED, KP_CHANGE_ADDED, KP_CHANGE_REMOVED } kp_change_kind;

typedef struct kp_explain_change {
	kp_input_kind input;
	kp_change_kind change;
	char *object;     /* setting: its field; instance: "<mesh file>#<mesh>"; light: its name;
	                     volume: its id ("wad/volume") */
	char *file;       /* instance: the mesh file; light: the file it is in; else NULL */
	char *via;        /* instance: the chain of files that placed it, " > " between them */
	char *old_value;  /* setting: the value before (NULL when added); volume: its key before */
	char *new_value;  /* setting: the value now (NULL when removed); volume: its key now */
	uint32_t count;   /* instance, light: how many entries of the object (one for the rest) */
} kp_explain_change;

typedef struct kp_explain {
	bool previous;             /* there was a previous record to compare with */
	kp_explain_change *v;
	size_t n;
} kp_explain;

/* The changes from old to new, sorted by input kind, then object. old NULL: previous false,
 * no changes. Lines not of the record format above are ignored (old comes back from disk: a
 * damaged record must not be read past its lines). 0, or -1 when out of memory (*out empty). */
int kp_explain_compute(const char *old_rec, const char *new_rec, kp_explain *out);
void kp_explain_free(kp_explain *e);

/* "setting", "instance", "light", "volume"; "changed", "added", "removed". */
const char *kp_input_kind_name(kp_input_kind k);
const char *kp_change_kind_name(kp_change_kind k);

/* The changes as text, one "  <what>\n" line each: "  setting rays: 512 -> 1024",
 * "  light changed: lamp in lights.gltf", "  instance added: a.gltf#chair via w.wad.json > a.gltf
 * (3 instances)" (a count is printed only when more than one), "  higher-priority volume
 * w/hi changed"; without a previous record "  no previous build of this volume". malloc'd
 * ("" when nothing changed); NULL when out of memory. */
char *kp_explain_text(const kp_explain *e);

/* kp_explain_compute then kp_explain_text. */
char *kp_explain_diff(const char *old_rec, const char *new_rec);

#endif
