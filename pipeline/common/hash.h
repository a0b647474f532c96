/* hash.h - SHA-256 content hashes (OpenSSL's libcrypto, which uses the CPU's SHA extensions).
 *
 * SHA-256 because the cache is content-addressed and must later speak the Bazel remote cache
 * layout (/cas/<sha256>); one hash everywhere keeps keys, cache addresses and file hashes
 * comparable. */
#ifndef KILN_HASH_H
#define KILN_HASH_H

#include <openssl/sha.h>
#include <stddef.h>
#include <stdint.h>

#include "formats/error.h"

typedef struct kp_hash { uint8_t b[32]; } kp_hash;

/* An incremental hasher; kp_hasher_init/update/final as with any digest. Its state is held
 * inline (OpenSSL's SHA256_CTX, not the EVP context, which is allocated): hashing allocates
 * nothing and cannot fail. */
typedef struct kp_hasher { SHA256_CTX ctx; } kp_hasher;

void kp_hasher_init(kp_hasher *h);
void kp_hasher_update(kp_hasher *h, const void *data, size_t len);
/* Hashes a tagged field: the tag and the length are mixed in so adjacent fields can never run
 * together ("ab"+"c" differs from "a"+"bc"). */
void kp_hasher_field(kp_hasher *h, const char *tag, const void *data, size_t len);
void kp_hasher_u64(kp_hasher *h, const char *tag, uint64_t v);
void kp_hasher_str(kp_hasher *h, const char *tag, const char *s); /* NULL hashes as absent */
void kp_hasher_hash(kp_hasher *h, const char *tag, const kp_hash *v);
kp_hash kp_hasher_final(kp_hasher *h);

/* One-shot hash of a buffer. */
kp_hash kp_hash_bytes(const void *data, size_t len);

/* Hash of a file's bytes, streamed; -1 with err when it cannot be read. */
int kp_hash_file(const char *path, kp_hash *out, kf_error *err);

/* 64 lowercase hex digits and a NUL into out[65]. */
void kp_hash_hex(const kp_hash *h, char out[65]);

/* Parses 64 hex digits; 0 on success. */
int kp_hash_from_hex(const char *hex, kp_hash *out);

static inline int kp_hash_eq(const kp_hash *a, const kp_hash *b)
{
	for (int i = 0; i < 32; i++)
		if (a->b[i] != b->b[i])
			return 0;
	return 1;
}

#endif
