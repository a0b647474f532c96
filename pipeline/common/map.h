/* map.h - open-addressing hash maps: string -> uint32 and uint64 -> uint32.
 *
 * Used where lookups dominate (file table by path, mesh by (file, index), chain by
 * (parent, file)). Keys are copied (strings) or stored inline; values are uint32 indices into
 * the owner's arrays. */
#ifndef KILN_MAP_H
#define KILN_MAP_H

#include <stdbool.h>
#include <stdint.h>

typedef struct kp_strmap {
	char **keys; uint32_t *vals; uint32_t cap, count;
} kp_strmap;

typedef struct kp_u64map {
	uint64_t *keys; uint32_t *vals; uint8_t *used; uint32_t cap, count;
} kp_u64map;

/* Finds key; true and *val set when present. */
bool kp_strmap_get(const kp_strmap *m, const char *key, uint32_t *val);
/* Inserts or replaces key -> val (the key is copied). 0, or -1 on out of memory with the map
 * unchanged (the caller reports it with kf_nomem). */
int kp_strmap_put(kp_strmap *m, const char *key, uint32_t val);
void kp_strmap_free(kp_strmap *m);

bool kp_u64map_get(const kp_u64map *m, uint64_t key, uint32_t *val);
/* Inserts or replaces key -> val. 0, or -1 on out of memory with the map unchanged. */
int kp_u64map_put(kp_u64map *m, uint64_t key, uint32_t val);
void kp_u64map_free(kp_u64map *m);

/* FNV-1a of a string, and a 64-bit mixer (splitmix64's finaliser). */
uint64_t kp_hash_str64(const char *s);
static inline uint64_t kp_mix64(uint64_t x)
{
	x ^= x >> 30; x *= 0xbf58476d1ce4e5b9ull;
	x ^= x >> 27; x *= 0x94d049bb133111ebull;
	return x ^ (x >> 31);
}

#endif
