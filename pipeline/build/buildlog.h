/* buildlog.h - what the last build of an output directory used and made (OUT/.kiln/log): the
 * command line's hash and wad list, every input file with the hash of its bytes, every output
 * file with its stat, and each target's key. The no-op check reads only this and the stat
 * cache: when every input is unchanged (by stat, else by hash), the command line is the same
 * and every output is stat-identical, nothing can have changed and the world is not loaded.
 *
 * Each output also carries the SHA-256 of its bytes when it was recorded, for `kiln build
 * --verify` (which re-reads every output instead of trusting its stat).
 *
 * Text, one record per line, the path last so it may hold spaces:
 *   "kiln-log 2 <kiln version> <baker version>"
 *   "A <args sha256>"   "W <wad argument>"
 *   "I <sha256> <path>"                       input file
 *   "O <size> <mtime_ns> <inode> <sha256> <path>"  output file
 *   "T <key sha256> <target>"                 a volume ("wad/volume") or a wad ("wad:<name>")
 *   "C complete"                              last: no target failed or was skipped */
#ifndef KILN_BUILDLOG_H
#define KILN_BUILDLOG_H

#include <stdbool.h>
#include <stdint.h>

#include "formats/error.h"
#include "pipeline/common/hash.h"
#include "pipeline/common/map.h"
#include "pipeline/build/statcache.h"

typedef struct kp_log_input { char *path; kp_hash hash; } kp_log_input;
typedef struct kp_log_output { char *path; kp_stat st; kp_hash hash; } kp_log_output;
typedef struct kp_log_target { char *id; kp_hash key; } kp_log_target;

typedef struct kp_buildlog {
	kp_hash args;
	bool complete;      /* every target was built: the only log a no-op may trust */
	char **wads; uint32_t wad_count;
	kp_log_input *inputs; uint32_t input_count, input_cap;
	kp_log_output *outputs; uint32_t output_count, output_cap;
	/* KP_LOG_LEAN (and a resumed KP_LOG_INPUTS log) keeps its outputs in these instead, as
	 * kp_stat_many takes them (outputs stays NULL): paths into text, and their stats */
	const char **lean_path; kp_stat *lean_st;
	kp_log_target *targets; uint32_t target_count, target_cap;
	kp_strmap output_by_path, target_by_id; /* built by kp_buildlog_index */
	char *text;         /* kp_buildlog_load_ex without index: the file, which the outputs'
	                       paths point into (owned: kf_unmap_pages(text, text_map)) */
	size_t text_map;
	size_t resume;      /* KP_LOG_INPUTS: where its outputs begin in text (kp_buildlog_resume) */
} kp_buildlog;

/* Reads the log: 1; 0 (and an empty log) when it is missing, from another version or
 * malformed: then everything is rebuilt (checked against the cache); -1 (and an empty log)
 * when out of memory (the caller reports it with kf_nomem). */
int kp_buildlog_load(const char *file, kp_buildlog *log);

/* The same, in one of three depths. KP_LOG_FULL is kp_buildlog_load. KP_LOG_LEAN has no
 * lookup tables and does not read its outputs' hashes: their paths (into log->text) and
 * stats are in lean_path and lean_st, which the no-op check stats as they are (seventy
 * thousand outputs would be as many allocations and map insertions). KP_LOG_INPUTS stops before the outputs
 * (args, wads and inputs only; complete is false): an edit is found without reading them.
 * The last two are only to be read and freed. */
enum { KP_LOG_FULL, KP_LOG_LEAN, KP_LOG_INPUTS };
int kp_buildlog_load_ex(const char *file, kp_buildlog *log, int depth);

/* Reads the rest of a KP_LOG_INPUTS log as KP_LOG_LEAN does, from the text it read (the
 * file is not read again): 1, 0 when that rest is not whole, -1 out of memory (free the log
 * either way). */
int kp_buildlog_resume(kp_buildlog *log);

/* Builds the path and id lookup tables (kp_buildlog_load does it). 0, or -1 when out of
 * memory (the tables are then incomplete: free the log). */
int kp_buildlog_index(kp_buildlog *log);

/* Append a record (the string is copied). 0, or -1 when out of memory with the log
 * unchanged (the caller reports it with kf_nomem). */
int kp_buildlog_add_input(kp_buildlog *log, const char *path, const kp_hash *h);
int kp_buildlog_add_output(kp_buildlog *log, const char *path, const kp_stat *st,
	const kp_hash *hash);
int kp_buildlog_add_target(kp_buildlog *log, const char *id, const kp_hash *key);

/* The recorded output / target, or NULL. */
const kp_log_output *kp_buildlog_output(const kp_buildlog *log, const char *path);
const kp_log_target *kp_buildlog_target(const kp_buildlog *log, const char *id);

/* Writes the log atomically (nothing written when out of memory: -1, KF_ERR_NOMEM). */
int kp_buildlog_save(const char *file, const kp_buildlog *log, kf_error *err);

void kp_buildlog_free(kp_buildlog *log);

#endif
