/* test_volume.c - the .kvol container and the SH compression: bit-exact round trips, error
 * bounds of half and 8-bit storage, every truncation and every flipped byte refused, version
 * rules, forward compatibility through optional sections. */
#include <dirent.h>
#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "formats/compress.h"
#include "formats/crc32c.h"
#include "formats/shmath.h"
#include "formats/volume.h"
#include "test.h"
#include "volume_fixture.h"

/* ---- half floats against references computed another way ---- */

/* binary16 value of bits h, from the definition (sign, 5-bit exponent bias 15, 10 bits). */
static double ref_half_value(uint16_t h)
{
	int s = h >> 15, e = (h >> 10) & 31, m = h & 1023;
	double v = e == 0 ? ldexp(m, -24) : e == 31 ? (m ? NAN : INFINITY) : ldexp(1024 + m, e - 25);
	return s ? -v : v;
}

/* x rounded to binary16 by arithmetic: the representable spacing at x's binade, nearbyint
 * (round half to even in the default mode); >= 65520 overflows. */
static double ref_half_round(double x)
{
	double a = fabs(x);
	if (a >= 65520.0)
		return x < 0 ? -INFINITY : INFINITY;
	int e;
	frexp(a, &e); /* a = f 2^e, f in [0.5, 1) */
	int q = e - 11 < -24 ? -24 : e - 11; /* 11 significant bits; subnormal spacing 2^-24 */
	return copysign(ldexp(nearbyint(ldexp(a, -q)), q), x);
}

static int half_checks_failed;
static void check_half(float f)
{
	uint16_t h = kf_half_from_float(f);
	double want = ref_half_round(f), got = kf_half_to_float(h);
	int ok = (want == got && !!signbit(want) == !!signbit(got)) || (isnan(f) && isnan(got));
#if defined(__FLT16_MANT_DIG__)
	/* the compiler's own conversion (gcc 12 _Float16 on x86-64) as a second reference */
	if (!isnan(f)) {
		_Float16 r = (_Float16)f;
		uint16_t rb;
		memcpy(&rb, &r, 2);
		ok = ok && rb == h;
	}
#endif
	if (!ok && half_checks_failed++ < 5)
		fprintf(stderr, "half(%a): got %04x = %a, want %a\n", (double)f, h, got, want);
}

static void test_half(void)
{
	int bad = 0;
	for (uint32_t h = 0; h < 65536; h++) {
		double want = ref_half_value((uint16_t)h);
		float got = kf_half_to_float((uint16_t)h);
		if (isnan(want) ? !isnan(got) : (double)got != want || !!signbit(got) != !!signbit(want))
			bad++;
		else if (!isnan(want) && kf_half_from_float(got) != h)
			bad++; /* every half survives half -> float -> half */
	}
	CHECKF(bad == 0, "%d of 65536 halves decode wrongly", bad);
	/* ties and their neighbours: the midpoint of every pair of adjacent finite halves is
	 * exact in binary32, and so are the floats one ulp either side of it */
	for (uint32_t h = 0; h < 0x7bff; h++) {
		float mid = (float)((ref_half_value((uint16_t)h) + ref_half_value((uint16_t)(h + 1))) / 2);
		check_half(mid);
		check_half(-mid);
		check_half(nextafterf(mid, 0));
		check_half(nextafterf(mid, INFINITY));
	}
	check_half(65504.0f);
	check_half(65519.996f);
	check_half(65520.0f);
	check_half(1e30f);
	check_half(-INFINITY);
	check_half(0x1p-25f);
	check_half(nextafterf(0x1p-25f, 1));
	check_half(0x1p-26f);
	check_half(-0.0f);
	/* a sweep of all binary32 bit patterns with a prime stride */
	for (uint64_t x = 0; x < 0x100000000ull; x += 65521) {
		uint32_t b = (uint32_t)x;
		float f;
		memcpy(&f, &b, 4);
		check_half(f);
	}
	CHECKF(half_checks_failed == 0, "%d float -> half conversions disagree", half_checks_failed);
	uint16_t qn = kf_half_from_float(NAN);
	CHECK((qn & 0x7c00) == 0x7c00 && (qn & 0x3ff) != 0);
}

/* ---- round trips ---- */

static void check_same_header(const kf_volume *a, const kf_volume *b)
{
	CHECK(strcmp(a->name, b->name) == 0);
	CHECK(strcmp(a->wad, b->wad) == 0);
	CHECK(memcmp(a->transform.m, b->transform.m, sizeof a->transform.m) == 0);
	CHECK(a->priority == b->priority);
	CHECK(memcmp(&a->voxel_size, &b->voxel_size, sizeof(double)) == 0);
	CHECK(memcmp(a->dims, b->dims, sizeof a->dims) == 0);
	CHECK(a->band0 == b->band0 && a->band1 == b->band1);
	CHECK(memcmp(a->scale, b->scale, sizeof a->scale) == 0);
	CHECK(memcmp(a->bias, b->bias, sizeof a->bias) == 0);
	CHECK(memcmp(a->bake_key, b->bake_key, 32) == 0);
}

static uint8_t *serialize(const kf_volume *v, size_t *size)
{
	*size = kf_volume_serialized_size(v);
	uint8_t *buf = malloc(*size);
	kf_error err;
	int64_t n = kf_volume_serialize(v, buf, *size, &err);
	CHECKF(n == (int64_t)*size, "serialize: %s", err.msg);
	return buf;
}

static void test_round_trip_exact(void)
{
	kf_volume v, r;
	kf_error err;
	float *sh;
	kf_mat4 box = fx_box();
	REQUIRE(fx_make(&v, "hall", 5, 4, 3, &box, KF_BAND0_FLOAT, KF_BAND1_FLOAT, fx_smooth, &sh,
		&err) == 0);
	v.priority = -7; /* negative priorities survive the unsigned field */
	size_t size;
	uint8_t *buf = serialize(&v, &size);
	REQUIRE(kf_volume_parse(buf, size, "mem", &r, &err) == 0);
	check_same_header(&v, &r);
	size_t n = kf_volume_voxels(&v);
	for (int c = 0; c < 4; c++)
		CHECK(memcmp(v.tex[c], r.tex[c], n * 16) == 0);
	/* decoded values are the baked floats bit for bit */
	int bad = 0;
	for (size_t i = 0; i < n; i++) {
		float d[16];
		kf_volume_decode_voxel(&r, i, d);
		bad += memcmp(d, sh + i * 16, sizeof d) != 0;
	}
	CHECKF(bad == 0, "%d voxels not bit-exact", bad);
	/* serializing the parsed volume reproduces the file byte for byte */
	size_t size2;
	uint8_t *buf2 = serialize(&r, &size2);
	CHECK(size2 == size && memcmp(buf, buf2, size) == 0);
	kf_volume_stats st;
	CHECK(kf_volume_stats_compute(&r, sh, &st, NULL) == 0);
	CHECK(st.max_error == 0 && st.rms_error == 0);
	CHECK(st.bytes_float == n * 64 && st.bytes_stored == n * 64);
	free(buf2);
	free(buf);
	free(sh);
	kf_volume_free(&r);
	kf_volume_free(&v);
}

static void test_round_trip_compressed(void)
{
	kf_volume v, r;
	kf_error err;
	float *sh;
	kf_mat4 box = fx_box();
	REQUIRE(fx_make(&v, "hall_c", 7, 6, 5, &box, KF_BAND0_HALF, KF_BAND1_UNORM8, fx_smooth, &sh,
		&err) == 0);
	size_t size;
	uint8_t *buf = serialize(&v, &size);
	REQUIRE(kf_volume_parse(buf, size, "mem", &r, &err) == 0);
	check_same_header(&v, &r);
	size_t n = kf_volume_voxels(&v);
	CHECK(memcmp(v.tex[0], r.tex[0], n * 8) == 0);
	for (int c = 1; c < 4; c++)
		CHECK(memcmp(v.tex[c], r.tex[c], n * 4) == 0);
	/* the min/max are the field's own, computed here independently */
	double lo[16], hi[16];
	for (int k = 0; k < 16; k++) {
		lo[k] = INFINITY;
		hi[k] = -INFINITY;
	}
	for (size_t i = 0; i < n * 16; i++) {
		lo[i % 16] = fmin(lo[i % 16], sh[i]);
		hi[i % 16] = fmax(hi[i % 16], sh[i]);
	}
	for (int k = 4; k < 16; k++) {
		CHECK(r.bias[k / 4 - 1][k % 4] == (float)lo[k]);
		CHECK_NEAR(r.scale[k / 4 - 1][k % 4], hi[k] - lo[k], 1e-6 * (hi[k] - lo[k]));
	}
	/* band 1 within half an 8-bit step (plus binary32 rounding of bias + scale * q/255);
	 * band 0 within half-float rounding, 2^-11 relative */
	double worst1 = 0, worst0 = 0, max_err[4] = {0};
	int bad0 = 0, bad1 = 0;
	for (size_t i = 0; i < n; i++) {
		float d[16];
		kf_volume_decode_voxel(&r, i, d);
		for (int k = 0; k < 16; k++) {
			double o = sh[i * 16 + k], e = fabs(d[k] - o);
			max_err[k / 4] = fmax(max_err[k / 4], e);
			if (k < 4) {
				bad0 += e > ldexp(fabs(o), -11);
				worst0 = fmax(worst0, e / fabs(o));
			} else {
				double step = (hi[k] - lo[k]) / 255;
				double tol = step / 2 + 4 * ldexp(fmax(fabs(lo[k]), fabs(hi[k])), -24);
				bad1 += e > tol;
				worst1 = fmax(worst1, e / step);
			}
		}
	}
	CHECKF(bad0 == 0, "%d band-0 values outside 2^-11 relative", bad0);
	CHECKF(bad1 == 0, "%d band-1 values outside half a step", bad1);
	/* the errors are really there: not a float path in disguise */
	CHECK(worst1 > 0.3 && worst1 <= 0.5 + 1e-5);
	CHECK(worst0 > ldexp(1, -13));
	printf("compressed round trip: band 1 worst %.4f steps, band 0 worst %.3g relative\n",
		worst1, worst0);
	/* the stats: sizes exactly, irradiance error within the bound the per-coefficient
	 * errors imply (|n_m| <= 1 per axis) */
	kf_volume_stats st;
	CHECK(kf_volume_stats_compute(&r, sh, &st, NULL) == 0);
	CHECK(st.bytes_float == n * 64);
	CHECK(st.bytes_stored == n * (8 + 3 * 4));
	double bound = M_PI * KF_SH_Y0 * max_err[0] +
		2 * M_PI / 3 * KF_SH_Y1 * (max_err[1] + max_err[2] + max_err[3]);
	CHECKF(st.max_error > 0 && st.max_error <= bound * (1 + 1e-9), "max %g bound %g",
		st.max_error, bound);
	CHECK(st.rms_error > 0 && st.rms_error <= st.max_error);
	CHECK(st.max_irradiance > 1);
	printf("compression: %llu -> %llu bytes, irradiance max err %.4g rms %.4g (peak %.4g)\n",
		(unsigned long long)st.bytes_float, (unsigned long long)st.bytes_stored, st.max_error,
		st.rms_error, st.max_irradiance);
	free(buf);
	free(sh);
	kf_volume_free(&r);
	kf_volume_free(&v);
}

static void test_encode_rejects(void)
{
	kf_volume v;
	kf_error err;
	kf_mat4 box = fx_box();
	REQUIRE(fx_make(&v, "hot", 2, 2, 2, &box, KF_BAND0_HALF, KF_BAND1_UNORM8, fx_smooth, NULL,
		&err) == 0);
	float sh[8 * 16];
	for (int i = 0; i < 8 * 16; i++)
		sh[i] = 1;
	sh[5 * 16 + 2] = 70000; /* voxel (1,0,1), band 0 blue */
	CHECK(kf_volume_encode(&v, sh, &err) == -1 && err.id == KF_ERR_LIMIT);
	CHECK_CONTAINS(err.msg, "(1,0,1)");
	CHECK_CONTAINS(err.msg, "band0_full_float");
	v.band0 = KF_BAND0_FLOAT; /* the fix the message names works */
	CHECK(kf_volume_encode(&v, sh, &err) == 0);
	sh[3 * 16 + 9] = NAN;
	CHECK(kf_volume_encode(&v, sh, &err) == -1 && err.id == KF_ERR_INTERNAL);
	CHECK_CONTAINS(err.msg, "not finite");
	kf_volume_free(&v);
	kf_volume empty;
	memset(&empty, 0, sizeof empty);
	CHECK(kf_volume_serialized_size(&empty) == 0);
	uint8_t tmp[16];
	CHECK(kf_volume_serialize(&empty, tmp, sizeof tmp, &err) == -1);
}

/* ---- the byte layout (formats/README.md) ---- */

static uint32_t le32(const uint8_t *p) { return p[0] | p[1] << 8 | p[2] << 16 | (uint32_t)p[3] << 24; }
static uint64_t le64(const uint8_t *p) { return le32(p) | (uint64_t)le32(p + 4) << 32; }

static void test_layout(void)
{
	kf_volume v;
	kf_error err;
	kf_mat4 box = fx_box();
	REQUIRE(fx_make(&v, "ab", 2, 1, 1, &box, KF_BAND0_HALF, KF_BAND1_UNORM8, fx_smooth, NULL,
		&err) == 0);
	size_t size;
	uint8_t *f = serialize(&v, &size);
	static const uint8_t magic[8] = {0xAB, 'K', 'V', 'O', 'L', 0x0D, 0x0A, 0x1A};
	CHECK(memcmp(f, magic, 8) == 0);
	CHECK(f[8] == 1 && f[9] == 0 && f[10] == 1 && f[11] == 0); /* version 1.1 */
	CHECK(le32(f + 12) == 5);                                  /* HEAD + 4 textures */
	CHECK(le64(f + 16) == size);
	static const char *tags[5] = {"HEAD", "SHC0", "SHC1", "SHC2", "SHC3"};
	/* HEAD at 32 + 5 * 32 = 192, then each texture at the next multiple of 16 */
	uint64_t want_off = 192, want_size[5] = {316 + 2 + 8, 2 * 8, 2 * 4, 2 * 4, 2 * 4};
	for (int i = 0; i < 5; i++) {
		const uint8_t *e = f + 32 + 32 * i;
		CHECK(memcmp(e, tags[i], 4) == 0);
		CHECK(le32(e + 4) == 1); /* required */
		CHECK(le64(e + 8) == want_off);
		CHECK(le64(e + 16) == want_size[i]);
		CHECK(le32(e + 24) == kf_crc32c(0, f + want_off, want_size[i]));
		want_off = (want_off + want_size[i] + 15) / 16 * 16;
	}
	CHECK(size == 192 + 336 + 16 + 16 + 16 + 8);
	/* HEAD fields at their documented offsets */
	const uint8_t *h = f + 192;
	CHECK(le32(h) == 2 && le32(h + 4) == 1 && le32(h + 8) == 1 && le32(h + 12) == 3);
	double m0;
	uint64_t m0b = le64(h + 16);
	memcpy(&m0, &m0b, 8);
	CHECK(m0 == box.m[0]);
	CHECK(le32(h + 156) == 0 && le32(h + 160) == 0);
	CHECK(h[184] == 11 && h[185] == (uint8_t)(37 + 11));
	CHECK(h[312] == 2 && h[314] == 8 && memcmp(h + 316, "abtest_wad", 10) == 0);
	/* band 0 texel 0 red is the half of the field, little-endian */
	uint16_t want = kf_half_from_float((float)fx_smooth(0, fx_voxel_world(&v, 0, 0, 0)));
	CHECK(f[528] == (want & 0xff) && f[529] == want >> 8);
	free(f);
	kf_volume_free(&v);
	/* the documented CRC-32C check value */
	CHECK(kf_crc32c(0, "123456789", 9) == 0xE3069283u);
	CHECK(kf_crc32c(kf_crc32c(0, "1234", 4), "56789", 5) == 0xE3069283u);
}

/* ---- rejects ---- */

static void test_rejects(void)
{
	kf_volume v, r;
	kf_error err;
	kf_mat4 box = fx_box();
	REQUIRE(fx_make(&v, "tiny", 2, 2, 1, &box, KF_BAND0_HALF, KF_BAND1_UNORM8, fx_smooth, NULL,
		&err) == 0);
	size_t size;
	uint8_t *f = serialize(&v, &size);
	REQUIRE(kf_volume_parse(f, size, "tiny.kvol", &r, &err) == 0);
	kf_volume_free(&r);

	/* every truncation, each in its own exact-size heap copy so ASan sees any overread */
	int bad = 0;
	for (size_t len = 0; len < size; len++) {
		uint8_t *t = malloc(len ? len : 1);
		memcpy(t, f, len);
		err.id = KF_OK;
		int rc = kf_volume_parse(t, len, "tiny.kvol", &r, &err);
		if (rc != -1 || err.id != KF_ERR_CORRUPT) {
			if (bad++ < 3)
				fprintf(stderr, "truncation to %zu: rc %d id %s\n", len, rc, kf_error_name(err.id));
			if (rc == 0)
				kf_volume_free(&r);
		}
		free(t);
	}
	CHECKF(bad == 0, "%d truncations not refused as corrupt", bad);
	/* a trailing byte is refused too */
	uint8_t *longer = calloc(size + 1, 1);
	memcpy(longer, f, size);
	CHECK(kf_volume_parse(longer, size + 1, "x", &r, &err) == -1 && err.id == KF_ERR_CORRUPT);
	free(longer);

	/* every byte flipped: refused; inside a section, the message names that section */
	uint64_t sec_off[5], sec_size[5];
	char sec_tag[5][5];
	for (int i = 0; i < 5; i++) {
		sec_off[i] = le64(f + 32 + 32 * i + 8);
		sec_size[i] = le64(f + 32 + 32 * i + 16);
		memcpy(sec_tag[i], f + 32 + 32 * i, 4);
		sec_tag[i][4] = 0;
	}
	int accepted = 0, unnamed = 0, sections_hit[5] = {0};
	for (size_t b = 0; b < size; b++) {
		uint8_t *t = malloc(size);
		memcpy(t, f, size);
		t[b] ^= 0x5A;
		int rc = kf_volume_parse(t, size, "tiny.kvol", &r, &err);
		if (rc == 0) {
			accepted++;
			kf_volume_free(&r);
		} else {
			int want_version = b == 8 || b == 9; /* the major version field */
			if (err.id != (want_version && le32(t + 8) % 65536 > 1 ? KF_ERR_VERSION : KF_ERR_CORRUPT))
				accepted++;
			for (int i = 0; i < 5; i++)
				if (b >= sec_off[i] && b < sec_off[i] + sec_size[i]) {
					char want[32];
					snprintf(want, sizeof want, "'%s'", sec_tag[i]);
					if (strstr(err.msg, want) && strstr(err.msg, "checksum"))
						sections_hit[i]++;
					else if (unnamed++ < 3)
						fprintf(stderr, "flip at %zu: %s\n", b, err.msg);
				}
		}
		free(t);
	}
	CHECKF(accepted == 0, "%d flipped bytes accepted or misclassified", accepted);
	CHECKF(unnamed == 0, "%d flips inside a section not blamed on it", unnamed);
	for (int i = 0; i < 5; i++)
		CHECK(sections_hit[i] == (int)sec_size[i]);

	/* wrong magic */
	uint8_t *t = malloc(size);
	memcpy(t, f, size);
	memcpy(t, "\x89PNG\r\n\x1a\n", 8);
	CHECK(kf_volume_parse(t, size, "x.kvol", &r, &err) == -1 && err.id == KF_ERR_CORRUPT);
	CHECK_CONTAINS(err.msg, "magic");
	CHECK_CONTAINS(err.msg, "x.kvol");
	/* a future major version: refused as a version error before any checksum */
	memcpy(t, f, size);
	t[8] = 2;
	CHECK(kf_volume_parse(t, size, "x.kvol", &r, &err) == -1 && err.id == KF_ERR_VERSION);
	CHECK_CONTAINS(err.msg, "2.1 is newer");
	/* a future minor version is read (the CRC covers the header, so refresh it) */
	memcpy(t, f, size);
	t[10] = 7;
	uint32_t crc = kf_crc32c(kf_crc32c(0, t, 24), t + 32, 5 * 32);
	t[24] = (uint8_t)crc; t[25] = (uint8_t)(crc >> 8); t[26] = (uint8_t)(crc >> 16); t[27] = (uint8_t)(crc >> 24);
	CHECK(kf_volume_parse(t, size, "x.kvol", &r, &err) == 0);
	kf_volume_free(&r);
	free(t);
	free(f);
	kf_volume_free(&v);
}

/* HEAD's field at off (a u32) set to val in a copy of f, the section's and the table's CRCs
 * refreshed: a well-formed file whose header says something else. */
static uint8_t *patch_head(const uint8_t *f, size_t size, size_t off, uint32_t val)
{
	uint8_t *t = malloc(size);
	memcpy(t, f, size);
	uint64_t h = le64(t + 32 + 8), hs = le64(t + 32 + 16);
	for (int k = 0; k < 4; k++)
		t[h + off + k] = (uint8_t)(val >> (8 * k));
	uint32_t c = kf_crc32c(0, t + h, hs);
	for (int k = 0; k < 4; k++)
		t[32 + 24 + k] = (uint8_t)(c >> (8 * k));
	c = kf_crc32c(kf_crc32c(0, t, 24), t + 32, 32 * (size_t)le32(t + 12));
	for (int k = 0; k < 4; k++)
		t[24 + k] = (uint8_t)(c >> (8 * k));
	return t;
}

static uint32_t f32_bits(float x) { uint32_t u; memcpy(&u, &x, 4); return u; }

/* Layout 1's inset (voxel mapping 1, the f32 at HEAD offset 180): written only when not 0,
 * read back to the bit, and refused where it cannot be: in layout 0, outside (0, 0.5), a
 * non-zero field under mapping 0; a mapping this kiln does not know is a version error. */
static void test_inset(void)
{
	kf_volume v, r;
	kf_error err;
	kf_mat4 box = fx_box();
	REQUIRE(fx_make(&v, "vr", 5, 3, 2, &box, KF_BAND0_HALF, KF_BAND1_FLOAT, fx_smooth, NULL,
		&err) == 0);
	/* a uniform volume: mapping 0, the field 0 */
	size_t size;
	uint8_t *f = serialize(&v, &size);
	uint64_t h = le64(f + 32 + 8);
	CHECK(le32(f + h + 152) == 0 && le32(f + h + 180) == 0);
	uint8_t *t = patch_head(f, size, 180, f32_bits(0.25f));
	CHECK(kf_volume_parse(t, size, "u.kvol", &r, &err) == -1 && err.id == KF_ERR_CORRUPT);
	CHECK_CONTAINS(err.msg, "reserved field not zero");
	kf_volume_free(&r);
	free(t);
	uint8_t *t2 = patch_head(f, size, 152, 1);
	t = patch_head(t2, size, 180, f32_bits(0.25f));
	CHECK(kf_volume_parse(t, size, "u.kvol", &r, &err) == -1 && err.id == KF_ERR_CORRUPT);
	CHECK_CONTAINS(err.msg, "only layout 1");
	kf_volume_free(&r);
	free(t);
	free(t2);
	t = patch_head(f, size, 152, 2);
	CHECK(kf_volume_parse(t, size, "u.kvol", &r, &err) == -1 && err.id == KF_ERR_VERSION);
	CHECK_CONTAINS(err.msg, "voxel mapping 2 is unknown");
	kf_volume_free(&r);
	free(t);
	free(f);
	/* -0 is no inset: mapping 0, the field's bits all 0 */
	v.inset = -0.0f;
	f = serialize(&v, &size);
	CHECK(le32(f + h + 152) == 0 && le32(f + h + 180) == 0);
	t = patch_head(f, size, 180, 0x80000000u); /* -0 written there: not the zero mapping 0 asks */
	CHECK(kf_volume_parse(t, size, "u.kvol", &r, &err) == -1 && err.id == KF_ERR_CORRUPT);
	kf_volume_free(&r);
	free(t);
	free(f);
	/* an inset on a uniform volume is the writer's caller's mistake */
	v.inset = 0.25f;
	CHECK(kf_volume_serialized_size(&v) == 0);
	/* layout 1: one 2^3 block at the atlas origin, cells inset by 0.1875 */
	v.layout = 1;
	v.indirection_dims[0] = v.indirection_dims[1] = v.indirection_dims[2] = 1;
	v.indirection = calloc(1, sizeof *v.indirection);
	v.inset = 0.1875f;
	f = serialize(&v, &size);
	h = le64(f + 32 + 8);
	CHECK(le32(f + h + 152) == 1 && le32(f + h + 180) == f32_bits(0.1875f));
	CHECK(kf_volume_parse(f, size, "v.kvol", &r, &err) == 0 && r.layout == 1 && r.inset == 0.1875f);
	kf_volume_free(&r);
	/* mapping 1 came with 1.1: a file that says 1.0 cannot carry it */
	t2 = malloc(size);
	memcpy(t2, f, size);
	t2[10] = 0;
	t = patch_head(t2, size, 180, f32_bits(0.1875f)); /* refreshes the header's CRC */
	CHECK(kf_volume_parse(t, size, "v.kvol", &r, &err) == -1 && err.id == KF_ERR_CORRUPT);
	CHECK_CONTAINS(err.msg, "version 1.0 file");
	kf_volume_free(&r);
	free(t);
	free(t2);
	/* the writer refuses what the reader would */
	const float refused[3] = {0.5f, -0.25f, NAN};
	for (int i = 0; i < 3; i++) {
		v.inset = refused[i];
		CHECKF(kf_volume_serialized_size(&v) == 0, "inset %g written", (double)refused[i]);
	}
	v.inset = 0.1875f;
	const float bad[4] = {0.0f, 0.5f, -0.1f, NAN};
	for (int i = 0; i < 4; i++) {
		t = patch_head(f, size, 180, f32_bits(bad[i]));
		CHECKF(kf_volume_parse(t, size, "v.kvol", &r, &err) == -1 && err.id == KF_ERR_CORRUPT,
			"inset %g", (double)bad[i]);
		CHECK_CONTAINS(err.msg, "outside (0, 0.5)");
		kf_volume_free(&r);
		free(t);
	}
	free(f);
	kf_volume_free(&v);
}

/* Builds a copy of file f with one extra section (tag, flags, payload) appended, laid out
 * as formats/README.md says: table grown by one entry, sections moved, CRCs recomputed. */
static uint8_t *add_section(const uint8_t *f, const char *tag, uint32_t flags,
	const uint8_t *payload, size_t plen, size_t *out_size)
{
	uint32_t n = le32(f + 12);
	size_t table_end = 32 + 32 * (size_t)(n + 1), at = table_end;
	uint64_t off[80];
	for (uint32_t i = 0; i <= n; i++) {
		at = (at + 15) / 16 * 16;
		off[i] = at;
		at += i < n ? le64(f + 32 + 32 * i + 16) : plen;
	}
	uint8_t *g = calloc(at, 1);
	memcpy(g, f, 32);
	for (uint32_t i = 0; i <= n; i++) {
		uint8_t *e = g + 32 + 32 * i;
		uint64_t sz = i < n ? le64(f + 32 + 32 * i + 16) : plen;
		if (i < n) {
			memcpy(e, f + 32 + 32 * i, 32);
			memcpy(g + off[i], f + le64(f + 32 + 32 * i + 8), sz);
		} else {
			memcpy(e, tag, 4);
			e[4] = (uint8_t)flags;
			memcpy(g + off[i], payload, plen);
			uint32_t c = kf_crc32c(0, payload, plen);
			for (int k = 0; k < 4; k++)
				e[24 + k] = (uint8_t)(c >> (8 * k));
			for (int k = 0; k < 8; k++)
				e[16 + k] = (uint8_t)(sz >> (8 * k));
		}
		for (int k = 0; k < 8; k++)
			e[8 + k] = (uint8_t)(off[i] >> (8 * k));
	}
	g[12] = (uint8_t)(n + 1);
	for (int k = 0; k < 8; k++)
		g[16 + k] = (uint8_t)((uint64_t)at >> (8 * k));
	uint32_t c = kf_crc32c(kf_crc32c(0, g, 24), g + 32, 32 * (size_t)(n + 1));
	for (int k = 0; k < 4; k++)
		g[24 + k] = (uint8_t)(c >> (8 * k));
	*out_size = at;
	return g;
}

static void test_sections(void)
{
	kf_volume v, r;
	kf_error err;
	kf_mat4 box = fx_box();
	REQUIRE(fx_make(&v, "s", 3, 2, 2, &box, KF_BAND0_FLOAT, KF_BAND1_FLOAT, fx_smooth, NULL,
		&err) == 0);
	size_t size, gsize;
	uint8_t *f = serialize(&v, &size);
	const uint8_t payload[5] = {1, 2, 3, 4, 5};
	/* an unknown optional section (a later minor version's addition) is skipped */
	uint8_t *g = add_section(f, "XTRA", 0, payload, 5, &gsize);
	CHECKF(kf_volume_parse(g, gsize, "g", &r, &err) == 0, "%s", err.msg);
	if (r.tex[0])
		CHECK(memcmp(r.tex[0], v.tex[0], kf_volume_voxels(&v) * 16) == 0);
	kf_volume_free(&r);
	free(g);
	/* an unknown required one is a version error naming it */
	g = add_section(f, "XTRA", 1, payload, 5, &gsize);
	CHECK(kf_volume_parse(g, gsize, "g", &r, &err) == -1 && err.id == KF_ERR_VERSION);
	CHECK_CONTAINS(err.msg, "'XTRA'");
	free(g);
	/* a duplicate known section is corrupt */
	g = add_section(f, "HEAD", 1, payload, 5, &gsize);
	CHECK(kf_volume_parse(g, gsize, "g", &r, &err) == -1 && err.id == KF_ERR_CORRUPT);
	free(g);
	free(f);
	/* the reserved indirection section round-trips */
	v.indirection_dims[0] = 2; v.indirection_dims[1] = 1; v.indirection_dims[2] = 3;
	v.indirection = malloc(6 * 4);
	for (int i = 0; i < 6; i++)
		v.indirection[i] = 0x01020304u * (uint32_t)(i + 1);
	f = serialize(&v, &size);
	CHECK(le32(f + 12) == 6);
	REQUIRE(kf_volume_parse(f, size, "i", &r, &err) == 0);
	CHECK(r.indirection && memcmp(r.indirection, v.indirection, 24) == 0);
	CHECK(r.indirection_dims[2] == 3);
	kf_volume_free(&r);
	free(f);
	kf_volume_free(&v);
}

/* ---- files ---- */

static void test_files(void)
{
	char dir[] = "/tmp/kiln_test_volume_XXXXXX";
	REQUIRE(mkdtemp(dir));
	char path[256];
	snprintf(path, sizeof path, "%s/hall.kvol", dir);
	kf_volume v, r;
	kf_error err;
	kf_mat4 box = fx_box();
	REQUIRE(fx_make(&v, "hall", 4, 3, 2, &box, KF_BAND0_HALF, KF_BAND1_UNORM8, fx_smooth, NULL,
		&err) == 0);
	int64_t n = kf_volume_write(path, &v, &err);
	CHECK(n == (int64_t)kf_volume_serialized_size(&v));
	struct stat st;
	CHECK(stat(path, &st) == 0 && st.st_size == n);
	n = kf_volume_write(path, &v, &err); /* replacing an existing file */
	CHECK(n > 0);
	REQUIRE(kf_volume_load(path, &r, &err) == 0);
	check_same_header(&v, &r);
	kf_volume_free(&r);
	/* no temporary left behind */
	DIR *d = opendir(dir);
	int entries = 0;
	for (struct dirent *e; d && (e = readdir(d));)
		entries += e->d_name[0] != '.';
	if (d)
		closedir(d);
	CHECK(entries == 1);
	/* errors */
	char bad[300];
	snprintf(bad, sizeof bad, "%s/no/such/dir/x.kvol", dir);
	CHECK(kf_volume_write(bad, &v, &err) == -1 && err.id == KF_ERR_IO);
	CHECK_CONTAINS(err.msg, bad);
	CHECK(kf_volume_load(bad, &r, &err) == -1 && err.id == KF_ERR_IO);
	unlink(path);
	rmdir(dir);
	kf_volume_free(&v);
}

int main(void)
{
	test_half();
	test_round_trip_exact();
	test_round_trip_compressed();
	test_encode_rejects();
	test_layout();
	test_rejects();
	test_inset();
	test_sections();
	test_files();
	return test_finish();
}
