/* hash.c - SHA-256 through OpenSSL's SHA256_* functions: the same digest code as its EVP
 * interface, on a caller-held context, so nothing is allocated and nothing can fail (EVP
 * allocates its context and, in OpenSSL 3, the provider's state too). They are deprecated in
 * OpenSSL 3.0 in favour of EVP but still there. */
#define OPENSSL_SUPPRESS_DEPRECATED
#include "pipeline/common/hash.h"

#include <errno.h>
#include <stdio.h>
#include <string.h>

void kp_hasher_init(kp_hasher *h)
{
	SHA256_Init(&h->ctx);
}

void kp_hasher_update(kp_hasher *h, const void *data, size_t len)
{
	if (len)
		SHA256_Update(&h->ctx, data, len);
}

void kp_hasher_field(kp_hasher *h, const char *tag, const void *data, size_t len)
{
	uint64_t tl = strlen(tag), l = len;
	uint8_t hdr[16];
	for (int i = 0; i < 8; i++) {
		hdr[i] = (uint8_t)(tl >> (8 * i));
		hdr[8 + i] = (uint8_t)(l >> (8 * i));
	}
	kp_hasher_update(h, hdr, 8);
	kp_hasher_update(h, tag, tl);
	kp_hasher_update(h, hdr + 8, 8);
	kp_hasher_update(h, data, len);
}

void kp_hasher_u64(kp_hasher *h, const char *tag, uint64_t v)
{
	uint8_t b[8];
	for (int i = 0; i < 8; i++)
		b[i] = (uint8_t)(v >> (8 * i));
	kp_hasher_field(h, tag, b, 8);
}

void kp_hasher_str(kp_hasher *h, const char *tag, const char *s)
{
	if (!s) {
		kp_hasher_u64(h, tag, UINT64_MAX);
		return;
	}
	kp_hasher_field(h, tag, s, strlen(s));
}

void kp_hasher_hash(kp_hasher *h, const char *tag, const kp_hash *v)
{
	kp_hasher_field(h, tag, v->b, 32);
}

kp_hash kp_hasher_final(kp_hasher *h)
{
	kp_hash r;
	SHA256_Final(r.b, &h->ctx);
	return r;
}

kp_hash kp_hash_bytes(const void *data, size_t len)
{
	kp_hasher h;
	kp_hasher_init(&h);
	kp_hasher_update(&h, data, len);
	return kp_hasher_final(&h);
}

int kp_hash_file(const char *path, kp_hash *out, kf_error *err)
{
	FILE *f = fopen(path, "rb");
	if (!f)
		return kf_fail(err, KF_ERR_IO, "%s: cannot read: %s", path, strerror(errno));
	kp_hasher h;
	kp_hasher_init(&h);
	static _Thread_local uint8_t buf[1 << 16];
	size_t n;
	while ((n = fread(buf, 1, sizeof buf, f)) > 0)
		kp_hasher_update(&h, buf, n);
	int bad = ferror(f);
	fclose(f);
	*out = kp_hasher_final(&h);
	if (bad)
		return kf_fail(err, KF_ERR_IO, "%s: read error", path);
	return 0;
}

void kp_hash_hex(const kp_hash *h, char out[65])
{
	static const char d[] = "0123456789abcdef";
	for (int i = 0; i < 32; i++) {
		out[2 * i] = d[h->b[i] >> 4];
		out[2 * i + 1] = d[h->b[i] & 15];
	}
	out[64] = 0;
}

int kp_hash_from_hex(const char *hex, kp_hash *out)
{
	for (int i = 0; i < 32; i++) {
		int v = 0;
		for (int k = 0; k < 2; k++) {
			char c = hex[2 * i + k];
			int x = c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10 : -1;
			if (x < 0)
				return -1;
			v = v * 16 + x;
		}
		out->b[i] = (uint8_t)v;
	}
	return hex[64] == 0 ? 0 : -1;
}
