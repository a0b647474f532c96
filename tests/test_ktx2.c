/* test_ktx2.c - the KTX2 export checked by an independent reader written here from the KTX
 * 2.0 specification's tables (File Structure, Index, Level Index, Data Format Descriptor,
 * Key/Value Data, mipPadding) and the Khronos Data Format basic block: the four SH textures
 * of every volume, and a variable-resolution volume's indirection (3D R32_UINT) and block
 * table (2D R32G32B32A32_SFLOAT, gi_sample.glsl's layout, assembled here from BLKS's). */
#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "formats/compress.h"
#include "formats/ktx2.h"
#include "test.h"
#include "volume_fixture.h"

static uint32_t rd32(const uint8_t *p) { return p[0] | p[1] << 8 | p[2] << 16 | (uint32_t)p[3] << 24; }
static uint64_t rd64(const uint8_t *p) { return rd32(p) | (uint64_t)rd32(p + 4) << 32; }

typedef struct ktx_info {
	uint32_t vk_format, type_size, w, h, d;
	uint64_t level_offset, level_length;
	char scale[128], bias[128], coefficient[64], writer[64], role[64], atlas[64], cells[64], inset[64];
	int kv_count;
} ktx_info;

/* Returns NULL when f is a valid KTX2 file of the shape kiln writes, else what is wrong. */
static const char *ktx_read(const uint8_t *f, size_t size, ktx_info *out)
{
	static const uint8_t id[12] = {0xAB, 'K', 'T', 'X', ' ', '2', '0', 0xBB, '\r', '\n', 0x1A, '\n'};
	memset(out, 0, sizeof *out);
	if (size < 104 || memcmp(f, id, 12))
		return "identifier";
	out->vk_format = rd32(f + 12);
	out->type_size = rd32(f + 16);
	out->w = rd32(f + 20); out->h = rd32(f + 24); out->d = rd32(f + 28);
	if (rd32(f + 32) != 0 || rd32(f + 36) != 1 || rd32(f + 40) != 1 || rd32(f + 44) != 0)
		return "layerCount/faceCount/levelCount/supercompression";
	uint32_t bits, texel, is_float, nsamples = 4, is_uint = 0;
	switch (out->vk_format) {
	case 37: bits = 8; is_float = 0; break;   /* R8G8B8A8_UNORM */
	case 97: bits = 16; is_float = 1; break;  /* R16G16B16A16_SFLOAT */
	case 98: bits = 32; is_float = 0; is_uint = 1; nsamples = 1; break; /* R32_UINT */
	case 109: bits = 32; is_float = 1; break; /* R32G32B32A32_SFLOAT */
	default: return "vkFormat";
	}
	texel = bits / 8 * nsamples;
	if (out->type_size != bits / 8)
		return "typeSize";
	uint32_t dfd_off = rd32(f + 48), dfd_len = rd32(f + 52), kvd_off = rd32(f + 56),
		kvd_len = rd32(f + 60);
	if (rd64(f + 64) != 0 || rd64(f + 72) != 0)
		return "sgd";
	/* the DFD immediately follows the one-entry level index */
	if (dfd_off != 80 + 24 || dfd_len > size - dfd_off || rd32(f + dfd_off) != dfd_len)
		return "dfd offset/length";
	const uint8_t *b = f + dfd_off + 4;
	if (dfd_len != 4 + 24 + 16 * nsamples)
		return "dfd size";
	if ((rd32(b) & 0x1ffff) != 0 || rd32(b) >> 17 != 0)
		return "vendorId/descriptorType";
	if ((rd32(b + 4) & 0xffff) != 2 || rd32(b + 4) >> 16 != 24 + 16 * nsamples)
		return "versionNumber/descriptorBlockSize";
	if (b[8] != 1 || b[9] != 1 || b[10] != 1 || b[11] != 0)
		return "colorModel/primaries/transfer/flags";
	if (rd32(b + 12) != 0 || b[16] != texel || b[17] || b[18] || b[19] || rd32(b + 20))
		return "texelBlockDimension/bytesPlane";
	static const uint8_t chan[4] = {0, 1, 2, 15};
	for (uint32_t s = 0; s < nsamples; s++) {
		const uint8_t *q = b + 24 + 16 * s;
		uint32_t w0 = rd32(q);
		if ((w0 & 0xffff) != s * bits || ((w0 >> 16) & 0xff) != bits - 1)
			return "sample bitOffset/bitLength";
		if ((q[3] & 0x0f) != chan[s] || (q[3] >> 4) != (is_float ? 0xC : 0))
			return "sample channelType";
		if (rd32(q + 4) != 0)
			return "samplePosition";
		/* SFLOAT -1.0f..1.0f; UNORM 0..2^bits - 1; an unnormalised integer 0..1 */
		uint32_t lo = rd32(q + 8), hi = rd32(q + 12);
		if (is_float ? (lo != 0xBF800000u || hi != 0x3F800000u) : (lo != 0 || hi != (is_uint ? 1u : 255u)))
			return "sampleLower/Upper";
	}
	/* key/value data right after the DFD; sorted, NUL-terminated keys, 4-byte padding */
	if (kvd_off != dfd_off + dfd_len || kvd_len > size - kvd_off || kvd_len % 4)
		return "kvd offset/length";
	const uint8_t *k = f + kvd_off, *end = k + kvd_len;
	char prev[256] = "";
	while (k < end) {
		if (end - k < 4)
			return "kvd entry";
		uint32_t len = rd32(k);
		if (len > (size_t)(end - k) - 4)
			return "kvd entry length";
		const char *key = (const char *)k + 4;
		size_t kl = strnlen(key, len);
		if (kl == len || kl == 0 || kl >= sizeof prev)
			return "kvd key terminator";
		if (strcmp(prev, key) >= 0)
			return "kvd not sorted";
		memcpy(prev, key, kl + 1);
		const char *val = key + kl + 1;
		size_t vl = len - kl - 1;
		char *dst = !strcmp(key, "kiln.scale") ? out->scale : !strcmp(key, "kiln.bias") ? out->bias :
			!strcmp(key, "kiln.coefficient") ? out->coefficient : !strcmp(key, "KTXwriter") ?
			out->writer : !strcmp(key, "kiln.role") ? out->role : !strcmp(key, "kiln.atlas") ?
			out->atlas : !strcmp(key, "kiln.cells") ? out->cells : !strcmp(key, "kiln.inset") ?
			out->inset : NULL;
		if (dst) {
			if (vl == 0 || vl > 64 || val[vl - 1] != 0)
				return "kvd value";
			memcpy(dst, val, vl);
		}
		size_t pad = (4 - len % 4) % 4;
		if (pad > (size_t)(end - k) - 4 - len)
			return "kvd padding";
		for (size_t i = 0; i < pad; i++)
			if (k[4 + len + i])
				return "kvd padding";
		k += 4 + len + pad;
		out->kv_count++;
	}
	/* the level: aligned to lcm(texel block size, 4), zero mipPadding before it */
	out->level_offset = rd64(f + 80);
	out->level_length = rd64(f + 88);
	uint32_t align = texel % 4 ? texel * 4 : texel;
	if (out->level_offset % align || out->level_offset < (uint64_t)kvd_off + kvd_len ||
		out->level_offset - kvd_off - kvd_len >= align)
		return "level alignment";
	for (uint64_t i = kvd_off + kvd_len; i < out->level_offset; i++)
		if (f[i])
			return "mipPadding";
	/* pixelDepth 0: a 2D texture (pixelHeight > 0 then) */
	if (out->w == 0 || out->h == 0)
		return "pixelWidth/pixelHeight";
	if (rd64(f + 96) != out->level_length ||
		out->level_length != (uint64_t)out->w * out->h * (out->d ? out->d : 1) * texel)
		return "level length";
	if (out->level_offset + out->level_length != size)
		return "file size";
	return NULL;
}

/* The texel bytes the file must hold, assembled here from the volume's values. */
static uint8_t *expected_texels(const kf_volume *v, int c, size_t *len)
{
	size_t n = kf_volume_voxels(v) * 4;
	size_t tb = c == 0 ? (v->band0 == KF_BAND0_HALF ? 2 : 4) : (v->band1 == KF_BAND1_UNORM8 ? 1 : 4);
	uint8_t *e = malloc(n * tb);
	for (size_t i = 0; i < n; i++) {
		uint32_t x;
		if (tb == 1)
			x = ((const uint8_t *)v->tex[c])[i];
		else if (tb == 2)
			x = ((const uint16_t *)v->tex[c])[i];
		else
			memcpy(&x, (const float *)v->tex[c] + i, 4);
		for (size_t b = 0; b < tb; b++)
			e[i * tb + b] = (uint8_t)(x >> (8 * b));
	}
	*len = n * tb;
	return e;
}

static void check_volume_export(kf_band0_format b0, kf_band1_format b1)
{
	kf_volume v;
	kf_error err;
	kf_mat4 box = fx_box();
	REQUIRE(fx_make(&v, "k", 5, 3, 2, &box, b0, b1, fx_smooth, NULL, &err) == 0);
	for (int c = 0; c < 4; c++) {
		size_t size = kf_ktx2_size(&v, c);
		REQUIRE(size > 0);
		uint8_t *f = malloc(size);
		CHECK(kf_ktx2_encode(&v, c, f, size, &err) == (int64_t)size);
		ktx_info info;
		const char *why = ktx_read(f, size, &info);
		CHECKF(why == NULL, "coefficient %d: %s", c, why);
		if (why) {
			free(f);
			continue;
		}
		uint32_t want_fmt = c == 0 ? (b0 == KF_BAND0_HALF ? 97 : 109) : (b1 == KF_BAND1_UNORM8 ? 37 : 109);
		CHECK(info.vk_format == want_fmt);
		CHECK(info.w == 5 && info.h == 3 && info.d == 2);
		CHECK(atoi(info.coefficient) == c);
		CHECK(strncmp(info.writer, "kiln ", 5) == 0);
		size_t elen;
		uint8_t *e = expected_texels(&v, c, &elen);
		CHECK(info.level_length == elen && memcmp(f + info.level_offset, e, elen) == 0);
		free(e);
		if (c > 0 && b1 == KF_BAND1_UNORM8) {
			CHECK(info.kv_count == 4);
			float s[4], bb[4];
			CHECK(sscanf(info.scale, "%g %g %g %g", &s[0], &s[1], &s[2], &s[3]) == 4);
			CHECK(sscanf(info.bias, "%g %g %g %g", &bb[0], &bb[1], &bb[2], &bb[3]) == 4);
			CHECK(memcmp(s, v.scale[c - 1], 16) == 0); /* %.9g round-trips binary32 */
			CHECK(memcmp(bb, v.bias[c - 1], 16) == 0);
		} else {
			CHECK(info.kv_count == 2 && info.scale[0] == 0);
		}
		free(f);
	}
	kf_volume_free(&v);
}

/* A variable-resolution volume's two tables: a layout-1 volume made here (its atlas the
 * fixture's grid, cells of 2^3 blocks at arbitrary atlas positions), with per-block band-1
 * scale and bias (blocks = true) or without (the volume's in every cell). */
static void check_tables_export(bool blocks)
{
	kf_volume v;
	kf_error err;
	kf_mat4 box = fx_box();
	REQUIRE(fx_make(&v, "t", 5, 3, 2, &box, KF_BAND0_HALF, KF_BAND1_UNORM8, fx_smooth, NULL,
		&err) == 0);
	/* a uniform volume has neither */
	CHECK(kf_ktx2_size(&v, KF_KTX2_INDIRECTION) == 0 && kf_ktx2_size(&v, KF_KTX2_BLOCKS) == 0);
	CHECK(!kf_ktx2_has(&v, KF_KTX2_INDIRECTION) && !kf_ktx2_has(&v, KF_KTX2_BLOCKS));
	const uint32_t cx = 3, cy = 2, cz = 4, nc = cx * cy * cz;
	v.layout = 1;
	v.indirection_dims[0] = cx;
	v.indirection_dims[1] = cy;
	v.indirection_dims[2] = cz;
	v.indirection = malloc(nc * sizeof *v.indirection);
	for (uint32_t c = 0; c < nc; c++)
		v.indirection[c] = (c % 4) | (c % 2) << 10 | 0u << 20 | 0u << 30;
	v.indirection[5] = 2 | 1 << 10 | 1u << 30; /* log2(k - 1) = 1: a 3^3 block */
	v.inset = 0.125f; /* the cells' grid inset from the box (kiln.inset) */
	if (blocks) {
		v.block_scale_bias = malloc((size_t)nc * 24 * sizeof *v.block_scale_bias);
		for (uint32_t k = 0; k < nc * 24; k++)
			v.block_scale_bias[k] = (float)(k % 24 < 12 ? 0.5 + k * 0.25 : -(double)k / 8);
	}
	for (int t = KF_KTX2_INDIRECTION; t <= KF_KTX2_BLOCKS; t++) {
		CHECK(kf_ktx2_has(&v, t));
		size_t size = kf_ktx2_size(&v, t);
		REQUIRE(size > 0);
		uint8_t *f = malloc(size);
		CHECK(kf_ktx2_encode(&v, t, f, size, &err) == (int64_t)size);
		ktx_info info;
		const char *why = ktx_read(f, size, &info);
		CHECKF(why == NULL, "%s: %s", kf_ktx2_role(t), why);
		if (why) {
			free(f);
			continue;
		}
		CHECK(strncmp(info.writer, "kiln ", 5) == 0 && info.coefficient[0] == 0);
		CHECK(strcmp(info.role, t == KF_KTX2_INDIRECTION ? "indirection" : "blocks") == 0);
		CHECK(info.kv_count == (t == KF_KTX2_INDIRECTION ? 5 : 4)); /* + kiln.inset */
		uint32_t dims[3];
		CHECK(kf_ktx2_dims(&v, t, dims) == 0);
		CHECK(dims[0] == info.w && dims[1] == info.h && dims[2] == info.d);
		const uint8_t *lv = f + info.level_offset;
		if (t == KF_KTX2_INDIRECTION) {
			/* 3D R32_UINT, one texel per cell, the entries as they are (x fastest) */
			CHECK(info.vk_format == 98 && info.type_size == 4);
			CHECK(info.w == cx && info.h == cy && info.d == cz);
			CHECK(strcmp(info.atlas, "5 3 2") == 0);
			CHECKF(strcmp(info.inset, "0.125") == 0, "kiln.inset '%s'", info.inset);
			CHECK(info.level_length == nc * 4);
			for (uint32_t z = 0; z < cz; z++)
				for (uint32_t y = 0; y < cy; y++)
					for (uint32_t x = 0; x < cx; x++) {
						uint32_t c = (z * cy + y) * cx + x;
						CHECK(rd32(lv + 4 * ((size_t)(z * cy + y) * cx + x)) == v.indirection[c]);
					}
		} else {
			/* 2D RGBA32F, 6 cx wide, cy cz high: cell (x, y, z) at row y + cy z, columns
			 * 6x .. 6x+5 = scale of y, z, x then bias of y, z, x (gi_sample.glsl) */
			CHECK(info.vk_format == 109 && info.type_size == 4);
			CHECK(info.w == 6 * cx && info.h == cy * cz && info.d == 0);
			CHECK(strcmp(info.cells, "3 2 4") == 0);
			int bad = 0;
			for (uint32_t z = 0; z < cz; z++)
				for (uint32_t y = 0; y < cy; y++)
					for (uint32_t x = 0; x < cx; x++)
						for (uint32_t col = 0; col < 6; col++)
							for (int ch = 0; ch < 4; ch++) {
								uint32_t c = (z * cy + y) * cx + x, q = col % 3;
								const float *sb = v.block_scale_bias ? v.block_scale_bias + (size_t)c * 24 : NULL;
								float want = col < 3 ? (sb ? sb[q * 4 + ch] : v.scale[q][ch]) :
									(sb ? sb[12 + q * 4 + ch] : v.bias[q][ch]);
								size_t texel = (size_t)(y + cy * z) * (6 * cx) + 6 * x + col;
								uint32_t bits = rd32(lv + texel * 16 + (size_t)ch * 4), wb;
								memcpy(&wb, &want, 4);
								bad += bits != wb;
							}
			CHECKF(bad == 0, "%d block-table values differ", bad);
		}
		free(f);
	}
	/* a layout-1 volume still exports its SH textures as before */
	CHECK(kf_ktx2_size(&v, 0) > 0);
	kf_volume_free(&v);
}

static void test_reader_rejects(void)
{
	/* the oracle itself must notice broken files, or the checks above prove nothing */
	kf_volume v;
	kf_error err;
	kf_mat4 box = fx_box();
	REQUIRE(fx_make(&v, "k", 3, 2, 2, &box, KF_BAND0_HALF, KF_BAND1_UNORM8, fx_smooth, NULL,
		&err) == 0);
	size_t size = kf_ktx2_size(&v, 1);
	uint8_t *f = malloc(size), *t = malloc(size);
	kf_ktx2_encode(&v, 1, f, size, &err);
	ktx_info info;
	REQUIRE(ktx_read(f, size, &info) == NULL);
	struct { size_t at; uint8_t x; } muts[] = {
		{0, 0x01}, {12, 0x01} /* vkFormat 36 */, {44, 1} /* supercompression */,
		{104 + 4 + 8, 2} /* colour model */, {104 + 4 + 24 + 3, 0x80} /* float flag on UNORM */,
		{80, 4} /* level offset misaligned */,
	};
	for (size_t i = 0; i < sizeof muts / sizeof muts[0]; i++) {
		memcpy(t, f, size);
		t[muts[i].at] ^= muts[i].x;
		CHECKF(ktx_read(t, size, &info) != NULL, "mutation %zu accepted", i);
	}
	/* swapping the first two keys' first letters breaks the sort order */
	memcpy(t, f, size);
	uint32_t kvd = rd32(f + 56);
	uint32_t l0 = rd32(f + kvd);
	size_t second = kvd + 4 + l0 + (4 - l0 % 4) % 4;
	uint8_t tmp = t[kvd + 4];
	t[kvd + 4] = t[second + 4];
	t[second + 4] = tmp;
	CHECK(ktx_read(t, size, &info) != NULL);
	CHECK(ktx_read(f, size - 1, &info) != NULL);
	free(t);
	free(f);
	/* the writer's own rejects */
	uint8_t small[64];
	CHECK(kf_ktx2_encode(&v, 4, small, sizeof small, &err) == -1 && err.id == KF_ERR_INTERNAL);
	CHECK(kf_ktx2_size(&v, -1) == 0);
	CHECK(kf_ktx2_encode(&v, 0, small, sizeof small, &err) == -1 && err.id == KF_ERR_LIMIT);
	free(v.tex[2]);
	v.tex[2] = NULL;
	CHECK(kf_ktx2_encode(&v, 2, small, sizeof small, &err) == -1 && err.id == KF_ERR_INTERNAL);
	CHECK(kf_ktx2_write("/nonexistent_dir_kiln/x.ktx2", &v, 0, &err) == -1 && err.id == KF_ERR_IO);
	kf_volume_free(&v);
}

static void test_write_file(void)
{
	kf_volume v;
	kf_error err;
	kf_mat4 box = fx_box();
	REQUIRE(fx_make(&v, "k", 4, 4, 4, &box, KF_BAND0_HALF, KF_BAND1_UNORM8, fx_smooth, NULL,
		&err) == 0);
	char dir[] = "/tmp/kiln_test_ktx2_XXXXXX";
	REQUIRE(mkdtemp(dir));
	char path[256];
	snprintf(path, sizeof path, "%s/k_sh0.ktx2", dir);
	int64_t n = kf_ktx2_write(path, &v, 0, &err);
	CHECK(n == (int64_t)kf_ktx2_size(&v, 0));
	FILE *fp = fopen(path, "rb");
	REQUIRE(fp);
	uint8_t *f = malloc((size_t)n + 1);
	CHECK(fread(f, 1, (size_t)n + 1, fp) == (size_t)n);
	fclose(fp);
	ktx_info info;
	CHECK(ktx_read(f, (size_t)n, &info) == NULL);
	free(f);
	unlink(path);
	rmdir(dir);
	kf_volume_free(&v);
}

int main(void)
{
	check_volume_export(KF_BAND0_HALF, KF_BAND1_UNORM8);
	check_volume_export(KF_BAND0_FLOAT, KF_BAND1_FLOAT);
	check_volume_export(KF_BAND0_HALF, KF_BAND1_FLOAT);
	check_tables_export(true);
	check_tables_export(false);
	test_reader_rejects();
	test_write_file();
	return test_finish();
}
