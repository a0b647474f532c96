/* flatcache.h - a wad's flattened instances, kept between builds (kp_world_options.flat_cache).
 *
 * One file a wad, named by kp_wad.flat_key (its fingerprint with the caller's salt), written
 * atomically and checked whole when read (a SHA-256 of its bytes ends it):
 *   "kiln-flat 1\n" and 4 zero bytes; u64 instances, u32 paths, u32 chains, u32 meshes, u32 0;
 *   paths (u32 length, bytes: the absolute paths of the files its meshes and chains name);
 *   chains (u32 count, that many path indices); meshes (u32 path index, u32 mesh index in that
 *   scene); instances (12 doubles of transform, u32 mesh, u32 chain, u16 flags, 6 zero bytes);
 *   the SHA-256 of everything before it.
 * Integers are little-endian as the machine writes them (the cache is this machine's). */
#ifndef KILN_FLATCACHE_H
#define KILN_FLATCACHE_H

#include <stdbool.h>
#include <stdint.h>

#include "pipeline/world/world.h"

/* A parsed entry: the tables owned, the instances read in place from the mapped file. */
typedef struct kp_flat {
	uint64_t count;
	uint32_t path_count, chain_count, mesh_count;
	char **paths;
	uint32_t *chain_first, *chain_len, *chain_files; /* chain c: chain_len[c] path indices from
	                                                    chain_files + chain_first[c] */
	uint32_t *mesh_path, *mesh_index;
	const uint8_t *inst;  /* count records of KP_FLAT_INST_SIZE bytes (layout above); NULL
	                         until kp_flat_verify when read without verify */
	void *map; size_t map_size;
	/* read without verify: the file, its size and the bytes its tables came from */
	char *path; uint64_t file_size; uint8_t *head; size_t head_len;
	bool bad;             /* kp_flat_verify found it damaged or replaced: it stays so */
} kp_flat;

enum { KP_FLAT_INST_SIZE = 12 * 8 + 4 + 4 + 2 + 6 };

/* Reads dir/<key hex>: 1 with *f filled, 0 when missing or damaged, -1 when out of memory.
 * With verify, the file is mapped and checked whole (its SHA-256, every instance's
 * references); without, only its header and tables are read (f->inst stays NULL until
 * kp_flat_verify maps the rest). */
int kp_flat_read(const char *dir, const kp_hash *key, bool verify, kp_flat *f);

/* The check kp_flat_read skipped without verify: maps the instances (where not mapped yet).
 * 1 when the entry is whole and still the file the tables were read from; 0 when damaged or
 * replaced (and every later call 0); -1 out of memory, address space or descriptors (the
 * entry may be whole: not a reason to remove it). */
int kp_flat_verify(kp_flat *f);

void kp_flat_free(kp_flat *f);

#endif
