/* ktx2.c - KTX 2.0 writer for a volume's 3D RGBA SH textures and, for variable resolution,
 * its R32_UINT indirection and 2D RGBA32F block table (KTX File Format Specification 2.0,
 * sections File Structure, Index, Level Index, Data Format Descriptor, Key/Value Data,
 * mipPadding; Khronos Data Format Specification for the Basic descriptor block). */
#include "formats/ktx2.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "formats/alloc.h"
#include "formats/atomic_write.h"
#include "formats/compress.h"
#include <math.h>

#ifndef KILN_VERSION
#define KILN_VERSION "0"
#endif

static const uint8_t ktx2_identifier[12] = {
	0xAB, 0x4B, 0x54, 0x58, 0x20, 0x32, 0x30, 0xBB, 0x0D, 0x0A, 0x1A, 0x0A,
};

enum {
	HEADER_BYTES = 80,          /* identifier 12 + 9 u32 + index (4 u32 + 2 u64) */
	LEVEL_INDEX_BYTES = 24,     /* one level: byteOffset, byteLength, uncompressedByteLength */
	DFD_BLOCK_HEADER = 24,      /* the basic block's words before its samples */
	DFD_SAMPLE = 16,
	MAX_KV = 6,
};

/* the channels' kind: what the DFD's sample qualifiers and bounds say */
enum { KIND_UNORM, KIND_SFLOAT, KIND_UINT };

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
static void put_f32(uint8_t *p, float f)
{
	uint32_t x;
	memcpy(&x, &f, 4);
	put_u32(p, x);
}
static size_t align_up(size_t x, size_t a) { return (x + a - 1) / a * a; }

uint32_t kf_ktx2_vk_format(const kf_volume *v, int t)
{
	if (t == KF_KTX2_INDIRECTION)
		return KF_VK_FORMAT_R32_UINT;
	if (t == KF_KTX2_BLOCKS)
		return KF_VK_FORMAT_R32G32B32A32_SFLOAT;
	if (t == 0)
		return v->band0 == KF_BAND0_HALF ? KF_VK_FORMAT_R16G16B16A16_SFLOAT :
			KF_VK_FORMAT_R32G32B32A32_SFLOAT;
	return v->band1 == KF_BAND1_UNORM8 ? KF_VK_FORMAT_R8G8B8A8_UNORM :
		KF_VK_FORMAT_R32G32B32A32_SFLOAT;
}

const char *kf_ktx2_format_name(uint32_t f)
{
	switch (f) {
	case KF_VK_FORMAT_R8G8B8A8_UNORM: return "R8G8B8A8_UNORM";
	case KF_VK_FORMAT_R16G16B16A16_SFLOAT: return "R16G16B16A16_SFLOAT";
	case KF_VK_FORMAT_R32_UINT: return "R32_UINT";
	case KF_VK_FORMAT_R32G32B32A32_SFLOAT: return "R32G32B32A32_SFLOAT";
	default: return "UNDEFINED";
	}
}

const char *kf_ktx2_role(int t)
{
	static const char *const roles[KF_KTX2_TEXTURE_COUNT] = {"sh0", "sh1", "sh2", "sh3",
		"indirection", "blocks"};
	return t >= 0 && t < KF_KTX2_TEXTURE_COUNT ? roles[t] : NULL;
}

static uint64_t cell_count(const kf_volume *v)
{
	return (uint64_t)v->indirection_dims[0] * v->indirection_dims[1] * v->indirection_dims[2];
}

int kf_ktx2_has(const kf_volume *v, int t)
{
	if (t >= 0 && t < 4)
		return 1;
	return (t == KF_KTX2_INDIRECTION || t == KF_KTX2_BLOCKS) && v->layout == 1 &&
		v->indirection && cell_count(v) > 0;
}

int kf_ktx2_dims(const kf_volume *v, int t, uint32_t dims[3])
{
	if (!kf_ktx2_has(v, t))
		return -1;
	const uint32_t *c = v->indirection_dims;
	if (t < 4)
		memcpy(dims, v->dims, 3 * sizeof *dims);
	else if (t == KF_KTX2_INDIRECTION)
		memcpy(dims, c, 3 * sizeof *dims);
	else {
		dims[0] = 6 * c[0];
		dims[1] = c[1] * c[2];
		dims[2] = 0; /* a 2D texture */
	}
	return 0;
}

typedef struct kv_pair {
	char key[32];
	char value[192]; /* text, written with its terminating NUL as the spec asks of strings */
} kv_pair;

static int kv_cmp(const void *a, const void *b)
{
	/* sorted by key as raw UTF-8 bytes: strcmp compares as unsigned char, which is that */
	return strcmp(((const kv_pair *)a)->key, ((const kv_pair *)b)->key);
}

static uint32_t make_kv(const kf_volume *v, int t, kv_pair kv[MAX_KV])
{
	uint32_t n = 0;
	snprintf(kv[n].key, sizeof kv[n].key, "KTXwriter");
	snprintf(kv[n++].value, sizeof kv[0].value, "kiln %s", KILN_VERSION);
	if (t < 4) {
		snprintf(kv[n].key, sizeof kv[n].key, "kiln.coefficient");
		snprintf(kv[n++].value, sizeof kv[0].value, "%d", t);
	} else {
		snprintf(kv[n].key, sizeof kv[n].key, "kiln.role");
		snprintf(kv[n++].value, sizeof kv[0].value, "%s", kf_ktx2_role(t));
	}
	if (t > 0 && t < 4 && v->band1 == KF_BAND1_UNORM8) {
		const float *s = v->scale[t - 1], *b = v->bias[t - 1];
		snprintf(kv[n].key, sizeof kv[n].key, "kiln.scale");
		snprintf(kv[n++].value, sizeof kv[0].value, "%.9g %.9g %.9g %.9g", (double)s[0],
			(double)s[1], (double)s[2], (double)s[3]);
		snprintf(kv[n].key, sizeof kv[n].key, "kiln.bias");
		snprintf(kv[n++].value, sizeof kv[0].value, "%.9g %.9g %.9g %.9g", (double)b[0],
			(double)b[1], (double)b[2], (double)b[3]);
	}
	if (t == KF_KTX2_INDIRECTION) {
		snprintf(kv[n].key, sizeof kv[n].key, "kiln.atlas");
		snprintf(kv[n++].value, sizeof kv[0].value, "%u %u %u", v->dims[0], v->dims[1], v->dims[2]);
		snprintf(kv[n].key, sizeof kv[n].key, "kiln.encoding");
		snprintf(kv[n++].value, sizeof kv[0].value, "x | y << 10 | z << 20 | log2(k - 1) << 30: "
			"a k^3 block at atlas texel (x, y, z), samples on the cell's corners");
		snprintf(kv[n].key, sizeof kv[n].key, "kiln.inset");
		snprintf(kv[n++].value, sizeof kv[0].value, "%.9g", (double)v->inset);
	}
	if (t == KF_KTX2_BLOCKS) {
		const uint32_t *c = v->indirection_dims;
		snprintf(kv[n].key, sizeof kv[n].key, "kiln.cells");
		snprintf(kv[n++].value, sizeof kv[0].value, "%u %u %u", c[0], c[1], c[2]);
		snprintf(kv[n].key, sizeof kv[n].key, "kiln.layout");
		snprintf(kv[n++].value, sizeof kv[0].value, "cell (x, y, z) at row y + cy z, columns "
			"6x..6x+5: band-1 scale of coefficients y, z, x, then bias of y, z, x (RGBA)");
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
	uint32_t vk_format, kind, channels, type_size, texel_bytes, faces, layers;
	uint32_t dims[3];
	size_t texels, dfd_bytes, kvd_offset, kvd_length, level_offset, level_length, total;
	kv_pair kv[MAX_KV];
	uint32_t kv_count;
} layout;

/* The file's parts after the header from L's channels, texel size, texel count and key/value
 * pairs: the DFD, the key/value data, the level and the total. */
static void place(layout *L)
{
	L->dfd_bytes = 4 + DFD_BLOCK_HEADER + DFD_SAMPLE * L->channels;
	L->kvd_offset = HEADER_BYTES + LEVEL_INDEX_BYTES + L->dfd_bytes;
	L->kvd_length = 0;
	for (uint32_t i = 0; i < L->kv_count; i++)
		L->kvd_length += align_up(kv_entry_bytes(&L->kv[i]), 4);
	/* mipPadding: align(lcm(texel block size, 4)); the texel sizes 4, 8, 16 are their own lcm */
	L->level_offset = align_up(L->kvd_offset + L->kvd_length, L->texel_bytes);
	L->level_length = L->texels * L->texel_bytes;
	L->total = L->level_offset + L->level_length;
}

static int plan(const kf_volume *v, int t, layout *L, kf_error *err)
{
	if (t < 0 || t >= KF_KTX2_TEXTURE_COUNT)
		return kf_fail(err, KF_ERR_INTERNAL, "ktx2: texture %d out of 0..%d", t,
			KF_KTX2_TEXTURE_COUNT - 1);
	const char *name = v->name ? v->name : "";
	if (v->band0 >= KF_BAND0_FORMAT_COUNT || v->band1 >= KF_BAND1_FORMAT_COUNT)
		return kf_fail(err, KF_ERR_INTERNAL, "volume '%s': invalid texture format", name);
	if (t < 4 && (!v->tex[t] || kf_volume_voxels(v) == 0))
		return kf_fail(err, KF_ERR_INTERNAL, "volume '%s': texture %d missing (not encoded)",
			name, t);
	if (t >= 4 && !kf_ktx2_has(v, t))
		return kf_fail(err, KF_ERR_INTERNAL, "volume '%s': no %s texture (not a "
			"variable-resolution volume)", name, kf_ktx2_role(t));
	kf_ktx2_dims(v, t, L->dims);
	L->vk_format = kf_ktx2_vk_format(v, t);
	if (t < 4) {
		L->channels = 4;
		L->texel_bytes = (uint32_t)kf_volume_texel_bytes(v, t);
		L->kind = L->vk_format == KF_VK_FORMAT_R8G8B8A8_UNORM ? KIND_UNORM : KIND_SFLOAT;
		L->texels = kf_volume_voxels(v);
	} else {
		L->channels = t == KF_KTX2_INDIRECTION ? 1 : 4;
		L->texel_bytes = 4 * L->channels;
		L->kind = t == KF_KTX2_INDIRECTION ? KIND_UINT : KIND_SFLOAT;
		L->texels = (size_t)cell_count(v) * (t == KF_KTX2_BLOCKS ? 6 : 1);
	}
	L->faces = 1;
	L->layers = 0;
	L->type_size = L->texel_bytes / L->channels; /* one channel's size: 1, 2 or 4 */
	L->kv_count = make_kv(v, t, L->kv);
	place(L);
	return 0;
}

size_t kf_ktx2_size(const kf_volume *v, int t)
{
	layout L;
	return plan(v, t, &L, NULL) == 0 ? L.total : 0;
}

static void write_dfd(uint8_t *p, const layout *L)
{
	uint32_t bits = L->type_size * 8;
	put_u32(p, (uint32_t)L->dfd_bytes);                     /* dfdTotalSize */
	uint8_t *b = p + 4;
	put_u32(b + 0, 0);                                       /* vendorId 0 (Khronos) | descriptorType 0 (basic) */
	put_u32(b + 4, 2u | (uint32_t)(DFD_BLOCK_HEADER + DFD_SAMPLE * L->channels) << 16); /* versionNumber 2 (1.3) | descriptorBlockSize */
	put_u32(b + 8, 1u | 1u << 8 | 1u << 16 | 0u << 24);      /* RGBSDA | BT709 | LINEAR | alpha straight */
	put_u32(b + 12, 0);                                      /* texelBlockDimension0..3 = 1x1x1x1 (stored minus 1) */
	put_u32(b + 16, L->texel_bytes);                         /* bytesPlane0 */
	put_u32(b + 20, 0);                                      /* bytesPlane4..7 */
	static const uint32_t channel_id[4] = {0, 1, 2, 15};     /* R, G, B, A of RGBSDA */
	for (uint32_t s = 0; s < L->channels; s++) {
		uint8_t *q = b + DFD_BLOCK_HEADER + DFD_SAMPLE * s;
		uint32_t type = channel_id[s] | (L->kind == KIND_SFLOAT ? 0x80u | 0x40u : 0u); /* FLOAT | SIGNED */
		put_u32(q + 0, s * bits | (bits - 1) << 16 | type << 24);
		put_u32(q + 4, 0);                                   /* samplePosition0..3 */
		/* sampleLower/Upper: 0..255 for UNORM; -1.0f..1.0f (as binary32 bits) for SFLOAT;
		 * 0..1 for an unnormalised integer (the value 1 is 1) */
		put_u32(q + 8, L->kind == KIND_SFLOAT ? 0xBF800000u : 0u);
		put_u32(q + 12, L->kind == KIND_SFLOAT ? 0x3F800000u : L->kind == KIND_UINT ? 1u :
			(1u << bits) - 1);
	}
}

static void write_texels(uint8_t *p, const kf_volume *v, int t, size_t n)
{
	if (t == KF_KTX2_INDIRECTION) {
		for (size_t i = 0; i < n; i++)
			put_u32(p + 4 * i, v->indirection[i]);
	} else if (t == KF_KTX2_BLOCKS) {
		/* n = 6 texels a cell: the cell's 24 floats in INDR order are its row's 6 texels */
		for (size_t c = 0; c < n / 6; c++)
			for (int k = 0; k < 24; k++) {
				float f = v->block_scale_bias ? v->block_scale_bias[c * 24 + (size_t)k] :
					k < 12 ? v->scale[k / 4][k % 4] : v->bias[(k - 12) / 4][k % 4];
				put_f32(p + (c * 24 + (size_t)k) * 4, f);
			}
	} else if (t == 0 && v->band0 == KF_BAND0_HALF) {
		const uint16_t *h = v->tex[t];
		for (size_t i = 0; i < n * 4; i++) {
			p[2 * i] = (uint8_t)h[i];
			p[2 * i + 1] = (uint8_t)(h[i] >> 8);
		}
	} else if (t > 0 && v->band1 == KF_BAND1_UNORM8) {
		memcpy(p, v->tex[t], n * 4);
	} else {
		const float *f = v->tex[t];
		for (size_t i = 0; i < n * 4; i++)
			put_f32(p + 4 * i, f[i]);
	}
}

/* The header, level index, DFD and key/value data of L into p (L.total bytes, zeroed first:
 * all padding is zero-filled, align() in the spec); the texels are the caller's, at
 * p + L.level_offset. */
static void write_head(uint8_t *p, const layout *Lp)
{
	const layout L = *Lp;
	memset(p, 0, L.total);
	memcpy(p, ktx2_identifier, 12);
	put_u32(p + 12, L.vk_format);
	put_u32(p + 16, L.type_size);
	put_u32(p + 20, L.dims[0]);              /* pixelWidth */
	put_u32(p + 24, L.dims[1]);              /* pixelHeight */
	put_u32(p + 28, L.dims[2]);              /* pixelDepth: 0 for a 2D texture */
	put_u32(p + 32, L.layers);               /* layerCount: 0, not an array */
	put_u32(p + 36, L.faces);                /* faceCount: 6 for a cube map */
	put_u32(p + 40, 1);                      /* levelCount: the base level only */
	put_u32(p + 44, 0);                      /* supercompressionScheme: none */
	put_u32(p + 48, HEADER_BYTES + LEVEL_INDEX_BYTES); /* dfdByteOffset */
	put_u32(p + 52, (uint32_t)L.dfd_bytes);  /* dfdByteLength */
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
}

int64_t kf_ktx2_encode(const kf_volume *v, int t, void *buf, size_t cap, kf_error *err)
{
	layout L;
	if (plan(v, t, &L, err) != 0)
		return -1;
	if (cap < L.total)
		return kf_fail(err, KF_ERR_LIMIT, "ktx2: buffer of %zu bytes, file needs %zu", cap,
			L.total);
	write_head(buf, &L);
	write_texels((uint8_t *)buf + L.level_offset, v, t, L.texels);
	return (int64_t)L.total;
}

int64_t kf_ktx2_write(const char *path, const kf_volume *v, int t, kf_error *err)
{
	size_t size = kf_ktx2_size(v, t);
	if (size == 0) {
		layout L;
		plan(v, t, &L, err);
		kf_error_prefix(err, "%s", path);
		return -1;
	}
	uint8_t *buf = kf_malloc(size);
	if (!buf)
		return kf_nomem(err, "%s: KTX2 image", path);
	int64_t n = kf_ktx2_encode(v, t, buf, size, err);
	if (n < 0 || kf_write_atomic(path, buf, size, err) != 0) {
		free(buf);
		return -1;
	}
	free(buf);
	return n;
}

/* ---- reflection-probe cube maps ---- */

static int plan_cube(uint32_t edge, uint32_t layers, const char *const *kv, layout *L, kf_error *err)
{
	memset(L, 0, sizeof *L);
	if (edge == 0 || edge > 16384 || layers > 65536)
		return kf_fail(err, KF_ERR_INTERNAL, "ktx2: a cube map of %u texels a side, %u layers",
			edge, layers);
	L->vk_format = KF_VK_FORMAT_R16G16B16A16_SFLOAT;
	L->kind = KIND_SFLOAT;
	L->channels = 4;
	L->texel_bytes = 8;
	L->type_size = 2;
	L->faces = 6;
	L->layers = layers;
	L->dims[0] = L->dims[1] = edge;
	L->dims[2] = 0;
	L->texels = (size_t)6 * edge * edge * (layers ? layers : 1);
	snprintf(L->kv[0].key, sizeof L->kv[0].key, "KTXwriter");
	snprintf(L->kv[0].value, sizeof L->kv[0].value, "kiln %s", KILN_VERSION);
	L->kv_count = 1;
	for (uint32_t i = 0; kv && kv[2 * i]; i++) {
		if (!kv[2 * i + 1])
			return kf_fail(err, KF_ERR_INTERNAL, "ktx2: key '%s' has no value", kv[2 * i]);
		if (L->kv_count == MAX_KV || strlen(kv[2 * i]) >= sizeof L->kv[0].key ||
			strlen(kv[2 * i + 1]) >= sizeof L->kv[0].value)
			return kf_fail(err, KF_ERR_INTERNAL, "ktx2: key/value '%s' does not fit", kv[2 * i]);
		/* the spec reserves the "KTX" and "ktx" prefixes and allows a key once */
		if (strncmp(kv[2 * i], "KTX", 3) == 0 || strncmp(kv[2 * i], "ktx", 3) == 0 || !kv[2 * i][0])
			return kf_fail(err, KF_ERR_INTERNAL, "ktx2: key '%s' is reserved or empty", kv[2 * i]);
		for (uint32_t j = 0; j < i; j++)
			if (strcmp(kv[2 * j], kv[2 * i]) == 0)
				return kf_fail(err, KF_ERR_INTERNAL, "ktx2: key '%s' given twice", kv[2 * i]);
		snprintf(L->kv[L->kv_count].key, sizeof L->kv[0].key, "%s", kv[2 * i]);
		snprintf(L->kv[L->kv_count].value, sizeof L->kv[0].value, "%s", kv[2 * i + 1]);
		L->kv_count++;
	}
	qsort(L->kv, L->kv_count, sizeof L->kv[0], kv_cmp);
	/* a cube map's level is its six faces one after the other (of each layer in turn, for an
	 * array), no padding between them (the face images are multiples of 4 bytes) */
	place(L);
	return 0;
}

size_t kf_ktx2_cube_size(uint32_t edge, uint32_t layers, const char *const *kv)
{
	layout L;
	return plan_cube(edge, layers, kv, &L, NULL) == 0 ? L.total : 0;
}

int64_t kf_ktx2_encode_cube(uint32_t edge, uint32_t layers, const float *rgba,
	const char *const *kv, void *buf, size_t cap, kf_error *err)
{
	layout L;
	if (plan_cube(edge, layers, kv, &L, err) != 0)
		return -1;
	if (cap < L.total)
		return kf_fail(err, KF_ERR_LIMIT, "ktx2: buffer of %zu bytes, file needs %zu", cap,
			L.total);
	for (size_t i = 0; i < L.texels * 4; i++)
		if (!(fabsf(rgba[i]) <= 65504.0f))
			return kf_fail(err, KF_ERR_LIMIT, "ktx2: cube map texel %zu channel %zu is %g, "
				"past the half-float range", i / 4, i % 4, (double)rgba[i]);
	uint8_t *p = buf;
	write_head(p, &L);
	uint8_t *q = p + L.level_offset;
	for (size_t i = 0; i < L.texels * 4; i++) {
		uint16_t h = kf_half_from_float(rgba[i]);
		q[2 * i] = (uint8_t)h;
		q[2 * i + 1] = (uint8_t)(h >> 8);
	}
	return (int64_t)L.total;
}

int64_t kf_ktx2_write_cube(const char *path, uint32_t edge, uint32_t layers, const float *rgba,
	const char *const *kv, kf_error *err)
{
	size_t size = kf_ktx2_cube_size(edge, layers, kv);
	if (size == 0) {
		layout L;
		plan_cube(edge, layers, kv, &L, err);
		kf_error_prefix(err, "%s", path);
		return -1;
	}
	uint8_t *buf = kf_malloc(size);
	if (!buf)
		return kf_nomem(err, "%s: KTX2 cube map", path);
	int64_t n = kf_ktx2_encode_cube(edge, layers, rgba, kv, buf, size, err);
	if (n < 0 || kf_write_atomic(path, buf, size, err) != 0) {
		if (n < 0)
			kf_error_prefix(err, "%s", path);
		free(buf);
		return -1;
	}
	free(buf);
	return n;
}
