/* map.c - linear-probing hash maps, load factor at most 1/2. */
#include "pipeline/common/map.h"

#include <stdlib.h>
#include <string.h>

#include "formats/alloc.h"

uint64_t kp_hash_str64(const char *s)
{
	uint64_t h = 1469598103934665603ull;
	for (; *s; s++)
		h = (h ^ (uint8_t)*s) * 1099511628211ull;
	return kp_mix64(h);
}

static int strmap_grow(kp_strmap *m)
{
	uint32_t ncap = m->cap ? m->cap * 2 : 64;
	char **nk = kf_calloc(ncap, sizeof *nk);
	uint32_t *nv = kf_calloc(ncap, sizeof *nv);
	if (!nk || !nv) {
		free(nk);
		free(nv);
		return -1;
	}
	for (uint32_t i = 0; i < m->cap; i++) {
		if (!m->keys[i])
			continue;
		uint32_t j = (uint32_t)kp_hash_str64(m->keys[i]) & (ncap - 1);
		while (nk[j])
			j = (j + 1) & (ncap - 1);
		nk[j] = m->keys[i];
		nv[j] = m->vals[i];
	}
	free(m->keys);
	free(m->vals);
	m->keys = nk;
	m->vals = nv;
	m->cap = ncap;
	return 0;
}

bool kp_strmap_get(const kp_strmap *m, const char *key, uint32_t *val)
{
	if (!m->cap)
		return false;
	uint32_t j = (uint32_t)kp_hash_str64(key) & (m->cap - 1);
	while (m->keys[j]) {
		if (strcmp(m->keys[j], key) == 0) {
			if (val)
				*val = m->vals[j];
			return true;
		}
		j = (j + 1) & (m->cap - 1);
	}
	return false;
}

int kp_strmap_put(kp_strmap *m, const char *key, uint32_t val)
{
	if ((m->count + 1) * 2 > m->cap && strmap_grow(m) != 0)
		return -1;
	uint32_t j = (uint32_t)kp_hash_str64(key) & (m->cap - 1);
	while (m->keys[j]) {
		if (strcmp(m->keys[j], key) == 0) {
			m->vals[j] = val;
			return 0;
		}
		j = (j + 1) & (m->cap - 1);
	}
	char *k = kf_strdup(key);
	if (!k)
		return -1;
	m->keys[j] = k;
	m->vals[j] = val;
	m->count++;
	return 0;
}

void kp_strmap_free(kp_strmap *m)
{
	for (uint32_t i = 0; i < m->cap; i++)
		free(m->keys[i]);
	free(m->keys);
	free(m->vals);
	memset(m, 0, sizeof *m);
}

static int u64map_grow(kp_u64map *m)
{
	uint32_t ncap = m->cap ? m->cap * 2 : 64;
	uint64_t *nk = kf_calloc(ncap, sizeof *nk);
	uint32_t *nv = kf_calloc(ncap, sizeof *nv);
	uint8_t *nu = kf_calloc(ncap, 1);
	if (!nk || !nv || !nu) {
		free(nk);
		free(nv);
		free(nu);
		return -1;
	}
	for (uint32_t i = 0; i < m->cap; i++) {
		if (!m->used[i])
			continue;
		uint32_t j = (uint32_t)kp_mix64(m->keys[i]) & (ncap - 1);
		while (nu[j])
			j = (j + 1) & (ncap - 1);
		nk[j] = m->keys[i];
		nv[j] = m->vals[i];
		nu[j] = 1;
	}
	free(m->keys);
	free(m->vals);
	free(m->used);
	m->keys = nk;
	m->vals = nv;
	m->used = nu;
	m->cap = ncap;
	return 0;
}

bool kp_u64map_get(const kp_u64map *m, uint64_t key, uint32_t *val)
{
	if (!m->cap)
		return false;
	uint32_t j = (uint32_t)kp_mix64(key) & (m->cap - 1);
	while (m->used[j]) {
		if (m->keys[j] == key) {
			if (val)
				*val = m->vals[j];
			return true;
		}
		j = (j + 1) & (m->cap - 1);
	}
	return false;
}

int kp_u64map_put(kp_u64map *m, uint64_t key, uint32_t val)
{
	if ((m->count + 1) * 2 > m->cap && u64map_grow(m) != 0)
		return -1;
	uint32_t j = (uint32_t)kp_mix64(key) & (m->cap - 1);
	while (m->used[j]) {
		if (m->keys[j] == key) {
			m->vals[j] = val;
			return 0;
		}
		j = (j + 1) & (m->cap - 1);
	}
	m->keys[j] = key;
	m->vals[j] = val;
	m->used[j] = 1;
	m->count++;
	return 0;
}

void kp_u64map_free(kp_u64map *m)
{
	free(m->keys);
	free(m->vals);
	free(m->used);
	memset(m, 0, sizeof *m);
}
