/* ktx2.c - KTX 2.0 writer for 3D RGBA textures (KTX File Format Specification 2.0, sections
 * File Structure, Index, Level Index, Data Format Descriptor, Key/Value Data, mipPadding;
 * Khronos Data Format Specification for the Basic descriptor block). */
#include "formats/ktx2.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "formats/alloc.h"
#include "formats/atomic_write.h"

#ifndef KILN_VERSION
#define KILN_VERSION "0"
#endif

static const uint8_t ktx2_identifier[12] = {
	0xAB, 0x4B, 0x54, 0x58, 0x20, 0x32, 0x30, 0xBB, 0x0D, 0x0A, 0x1A, 0x0A,
};

enum {
	HEADER_BYTES = 80,          /* identifier 12 + 9 u32 + index (4 u32 + 2 u64) */
	LEVEL_INDEX_BYTES = 24,     /* one level: byteOffset, byteLength, uncompressedByteLength */
	DFD_BYTES = 4 + 24 + 4 * 16, /* dfdTotalSize + basic block header + 4 samples */
	MAX_KV = 4,
};

static void put_u32(uint8_t *p, uint32_t v)
{
	for (int i = 0; i < 4; i++)
		p[i] = (uint8_t)(v >> (8 * i));
}
static void put_u64(uint8_t *p, uint64_t v)
{
	for (int i = 0; i < 8; i++)
		p[i] = (uint8_t)(v >> (8 * i));
}
static size_t align_up(size_t x, size_t a) { return (x + a - 1) / a * a; }

uint32_t kf_ktx2_vk_format(const kf_volume *v, int c)
{
	if (c == 0)
		return v->band0 == KF_BAND0_HALF ? KF_VK_FORMAT_R16G16B16A16_SFLOAT :
			KF_VK_FORMAT_R32G32B32A32_SFLOAT;
	return v->band1 == KF_BAND1_UNORM8 ? KF_VK_FORMAT_R8G8B8A8_UNORM :
		KF_VK_FORMAT_R32G32B32A32_SFLOAT;
}

typedef struct kv_pair {
	char key[32];
	char value[128]; /* text, written with its terminating NUL as the spec asks of strings */
} kv_pair;

static int kv_cmp(const void *a, const void *b)
{
	/* sorted by key as raw UTF-8 bytes: strcmp compares as unsigned char, which is that */
	return strcmp(((const kv_pair *)a)->key, ((const kv_pair *)b)->key);
}

static uint32_t make_kv(const kf_volume *v, int c, kv_pair kv[MAX_KV])
{
	uint32_t n = 0;
	snprintf(kv[n].key, sizeof kv[n].key, "KTXwriter");
	snprintf(kv[n++].value, sizeof kv[0].value, "kiln %s", KILN_VERSION);
	snprintf(kv[n].key, sizeof kv[n].key, "kiln.coefficient");
	snprintf(kv[n++].value, sizeof kv[0].value, "%d", c);
	if (c > 0 && v->band1 == KF_BAND1_UNORM8) {
		const float *s = v->scale[c - 1], *b = v->bias[c - 1];
		snprintf(kv[n].key, sizeof kv[n].key, "kiln.scale");
		snprintf(kv[n++].value, sizeof kv[0].value, "%.9g %.9g %.9g %.9g", (double)s[0],
			(double)s[1], (double)s[2], (double)s[3]);
		snprintf(kv[n].key, sizeof kv[n].key, "kiln.bias");
		snprintf(kv[n++].value, sizeof kv[0].value, "%.9g %.9g %.9g %.9g", (double)b[0],
			(double)b[1], (double)b[2], (double)b[3]);
	}
	qsort(kv, n, sizeof kv[0], kv_cmp);
	return n;
}

/* keyAndValueByteLength = key + NUL + value (+ its NUL); each pair padded to 4 bytes */
static size_t kv_entry_bytes(const kv_pair *kv)
{
	return 4 + strlen(kv->key) + 1 + strlen(kv->value) + 1;
}

typedef struct layout {
	uint32_t vk_format, type_size, texel_bytes;
	size_t kvd_offset, kvd_length, level_offset, level_length, total;
	kv_pair kv[MAX_KV];
	uint32_t kv_count;
} layout;

static int plan(const kf_volume *v, int c, layout *L, kf_error *err)
{
	if (c < 0 || c > 3)
		return kf_fail(err, KF_ERR_INTERNAL, "ktx2: SH coefficient %d out of 0..3", c);
	if (!v->tex[c] || kf_volume_voxels(v) == 0)
		return kf_fail(err, KF_ERR_INTERNAL, "volume '%s': texture %d missing (not encoded)",
			v->name ? v->name : "", c);
	if (v->band0 >= KF_BAND0_FORMAT_COUNT || v->band1 >= KF_BAND1_FORMAT_COUNT)
		return kf_fail(err, KF_ERR_INTERNAL, "volume '%s': invalid texture format",
			v->name ? v->name : "");
	L->vk_format = kf_ktx2_vk_format(v, c);
	L->texel_bytes = (uint32_t)kf_volume_texel_bytes(v, c);
	L->type_size = L->texel_bytes / 4; /* one channel's size: 1, 2 or 4 */
	L->kv_count = make_kv(v, c, L->kv);
	L->kvd_offset = HEADER_BYTES + LEVEL_INDEX_BYTES + DFD_BYTES;
	L->kvd_length = 0;
	for (uint32_t i = 0; i < L->kv_count; i++)
		L->kvd_length += align_up(kv_entry_bytes(&L->kv[i]), 4);
	/* mipPadding: align(lcm(texel block size, 4)); the texel sizes 4, 8, 16 are their own lcm */
	L->level_offset = align_up(L->kvd_offset + L->kvd_length, L->texel_bytes);
	L->level_length = kf_volume_voxels(v) * L->texel_bytes;
	L->total = L->level_offset + L->level_length;
	return 0;
}

size_t kf_ktx2_size(const kf_volume *v, int c)
{
	layout L;
	return plan(v, c, &L, NULL) == 0 ? L.total : 0;
}

static void write_dfd(uint8_t *p, const layout *L)
{
	uint32_t bits = L->type_size * 8;
	int is_float = L->vk_format != KF_VK_FORMAT_R8G8B8A8_UNORM;
	put_u32(p, DFD_BYTES);                                   /* dfdTotalSize */
	uint8_t *b = p + 4;
	put_u32(b + 0, 0);                                       /* vendorId 0 (Khronos) | descriptorType 0 (basic) */
	put_u32(b + 4, 2u | (uint32_t)(24 + 16 * 4) << 16);      /* versionNumber 2 (1.3) | descriptorBlockSize */
	put_u32(b + 8, 1u | 1u << 8 | 1u << 16 | 0u << 24);      /* RGBSDA | BT709 | LINEAR | alpha straight */
	put_u32(b + 12, 0);                                      /* texelBlockDimension0..3 = 1x1x1x1 (stored minus 1) */
	put_u32(b + 16, L->texel_bytes);                         /* bytesPlane0 */
	put_u32(b + 20, 0);                                      /* bytesPlane4..7 */
	static const uint32_t channel_id[4] = {0, 1, 2, 15};     /* R, G, B, A of RGBSDA */
	for (int s = 0; s < 4; s++) {
		uint8_t *q = b + 24 + 16 * s;
		uint32_t type = channel_id[s] | (is_float ? 0x80u | 0x40u : 0u); /* FLOAT | SIGNED */
		put_u32(q + 0, (uint32_t)s * bits | (bits - 1) << 16 | type << 24);
		put_u32(q + 4, 0);                                   /* samplePosition0..3 */
		/* sampleLower/Upper: 0..255 for UNORM; -1.0f..1.0f (as binary32 bits) for SFLOAT */
		put_u32(q + 8, is_float ? 0xBF800000u : 0u);
		put_u32(q + 12, is_float ? 0x3F800000u : (1u << bits) - 1);
	}
}

static void write_texels(uint8_t *p, const kf_volume *v, int c, size_t n)
{
	if (c == 0 && v->band0 == KF_BAND0_HALF) {
		const uint16_t *h = v->tex[c];
		for (size_t i = 0; i < n; i++) {
			p[2 * i] = (uint8_t)h[i];
			p[2 * i + 1] = (uint8_t)(h[i] >> 8);
		}
	} else if (c > 0 && v->band1 == KF_BAND1_UNORM8) {
		memcpy(p, v->tex[c], n);
	} else {
		const float *f = v->tex[c];
		for (size_t i = 0; i < n; i++) {
			uint32_t x;
			memcpy(&x, &f[i], 4);
			put_u32(p + 4 * i, x);
		}
	}
}

int64_t kf_ktx2_encode(const kf_volume *v, int c, void *buf, size_t cap, kf_error *err)
{
	layout L;
	if (plan(v, c, &L, err) != 0)
		return -1;
	if (cap < L.total)
		return kf_fail(err, KF_ERR_LIMIT, "ktx2: buffer of %zu bytes, file needs %zu", cap,
			L.total);
	uint8_t *p = buf;
	memset(p, 0, L.total); /* all padding is zero-filled (align() in the spec) */
	memcpy(p, ktx2_identifier, 12);
	put_u32(p + 12, L.vk_format);
	put_u32(p + 16, L.type_size);
	put_u32(p + 20, v->dims[0]);             /* pixelWidth */
	put_u32(p + 24, v->dims[1]);             /* pixelHeight */
	put_u32(p + 28, v->dims[2]);             /* pixelDepth: a 3D texture */
	put_u32(p + 32, 0);                      /* layerCount: not an array */
	put_u32(p + 36, 1);                      /* faceCount */
	put_u32(p + 40, 1);                      /* levelCount: the base level only */
	put_u32(p + 44, 0);                      /* supercompressionScheme: none */
	put_u32(p + 48, HEADER_BYTES + LEVEL_INDEX_BYTES); /* dfdByteOffset */
	put_u32(p + 52, DFD_BYTES);              /* dfdByteLength */
	put_u32(p + 56, (uint32_t)L.kvd_offset); /* kvdByteOffset */
	put_u32(p + 60, (uint32_t)L.kvd_length); /* kvdByteLength */
	put_u64(p + 64, 0);                      /* sgdByteOffset */
	put_u64(p + 72, 0);                      /* sgdByteLength */
	put_u64(p + 80, L.level_offset);
	put_u64(p + 88, L.level_length);
	put_u64(p + 96, L.level_length);         /* uncompressedByteLength = byteLength, scheme 0 */
	write_dfd(p + HEADER_BYTES + LEVEL_INDEX_BYTES, &L);
	uint8_t *k = p + L.kvd_offset;
	for (uint32_t i = 0; i < L.kv_count; i++) {
		size_t kl = strlen(L.kv[i].key), vl = strlen(L.kv[i].value);
		put_u32(k, (uint32_t)(kl + 1 + vl + 1));
		memcpy(k + 4, L.kv[i].key, kl + 1);
		memcpy(k + 4 + kl + 1, L.kv[i].value, vl + 1);
		k += align_up(kv_entry_bytes(&L.kv[i]), 4);
	}
	write_texels(p + L.level_offset, v, c, kf_volume_voxels(v) * 4);
	return (int64_t)L.total;
}

int64_t kf_ktx2_write(const char *path, const kf_volume *v, int c, kf_error *err)
{
	size_t size = kf_ktx2_size(v, c);
	if (size == 0) {
		layout L;
		plan(v, c, &L, err);
		kf_error_prefix(err, "%s", path);
		return -1;
	}
	uint8_t *buf = kf_malloc(size);
	if (!buf)
		return kf_nomem(err, "%s: KTX2 image", path);
	int64_t n = kf_ktx2_encode(v, c, buf, size, err);
	if (n < 0 || kf_write_atomic(path, buf, size, err) != 0) {
		free(buf);
		return -1;
	}
	free(buf);
	return n;
}
