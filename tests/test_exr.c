/* test_exr.c - formats/exr (read, atomic write, reject cases) and pipeline/sky (projection of
 * equirectangular skies onto L1 SH against analytic integrals; the sky SH file). */
#include <dirent.h>
#include <errno.h>
#include <stdint.h>
#include <sys/stat.h>
#include <unistd.h>

#include <OpenEXR/openexr.h>

#include "formats/exr.h"
#include "formats/shmath.h"
#include "formats/sky.h"
#include "test.h"

#define PI 3.14159265358979323846
#define Y0 0.282095
#define Y1 0.488603

static char tmpdir[4096];

static const char *tmp_path(const char *name)
{
	static char buf[8][4096];
	static int slot;
	char *b = buf[slot++ & 7];
	if (snprintf(b, 4096, "%s/%s", tmpdir, name) >= 4096)
		abort();
	return b;
}

static const char *sky_path(const char *name)
{
	static char buf[4096];
	const char *root = getenv("KILN_SOURCE_DIR");
	snprintf(buf, sizeof buf, "%s/manifests/sky/%s", root ? root : "..", name);
	return buf;
}

/* Files in tmpdir whose name contains ".tmp." (a leftover of a failed atomic write). */
static int count_temps(void)
{
	DIR *d = opendir(tmpdir);
	int n = 0;
	struct dirent *e;
	while (d && (e = readdir(d)))
		n += strstr(e->d_name, ".tmp.") != NULL;
	if (d)
		closedir(d);
	return n;
}

/* Deterministic values that exercise float bits: negatives, tiny, huge, fractions. */
static float test_value(uint32_t i)
{
	uint32_t x = i * 2654435761u + 12345u;
	x ^= x >> 13;
	float f = (float)(x % 100000u) / 997.0f - 40.0f;
	if (i % 17 == 0)
		f *= 1e-30f;
	if (i % 29 == 0)
		f *= 1e20f;
	return f;
}

static void test_float_roundtrip(void)
{
	const uint32_t w = 37, h = 21; /* not a multiple of the 16-line ZIP chunk */
	float *px = malloc(sizeof(float) * w * h * 4);
	for (uint32_t i = 0; i < w * h * 4; i++)
		px[i] = test_value(i);
	const char *names[4] = {"R", "G", "B", "A"};
	for (int zip = 0; zip < 2; zip++) {
		kf_error err = {0};
		kf_exr_write_options o = {.zip = zip};
		const char *p = tmp_path(zip ? "f_zip.exr" : "f_raw.exr");
		REQUIRE(kf_exr_write(p, w, h, names, 4, px, &o, &err) == 0);
		uint32_t rw, rh;
		float *back = NULL;
		CHECKF(kf_exr_read_rgba(p, &rw, &rh, &back, &err) == 0, "%s", err.msg);
		REQUIRE(back);
		CHECK(rw == w && rh == h);
		CHECK(memcmp(back, px, sizeof(float) * w * h * 4) == 0); /* bit-exact */
		free(back);
	}
	free(px);
	CHECK(count_temps() == 0);
}

/* Half RGBA, as the sky files are: OpenEXRCore 3.1 has a special path for 4 half channels
 * that once swapped them (A B G R stored order) on the way into interleaved floats. */
static void test_half_rgba(void)
{
	const uint32_t w = 33, h = 18;
	float *px = malloc(sizeof(float) * w * h * 4);
	for (uint32_t i = 0; i < w * h * 4; i++)
		px[i] = (float)(i % 4) + 0.25f * (float)((i / 4) % 7); /* exact in half */
	const char *names[4] = {"R", "G", "B", "A"};
	kf_error err = {0};
	kf_exr_write_options o = {.half = true, .zip = true};
	REQUIRE(kf_exr_write(tmp_path("h4.exr"), w, h, names, 4, px, &o, &err) == 0);
	uint32_t rw, rh;
	float *back = NULL;
	CHECKF(kf_exr_read_rgba(tmp_path("h4.exr"), &rw, &rh, &back, &err) == 0, "%s", err.msg);
	REQUIRE(back && rw == w && rh == h);
	CHECK(memcmp(back, px, sizeof(float) * w * h * 4) == 0);
	free(back);
	free(px);
}

/* Planar input, channels given out of alphabetical order, half storage, no A channel. */
static void test_half_planar(void)
{
	const uint32_t w = 16, h = 40;
	float *pl = malloc(sizeof(float) * w * h * 3);
	const char *names[3] = {"B", "R", "G"}; /* plane 0 is B */
	for (uint32_t i = 0; i < w * h * 3; i++)
		pl[i] = (float)((i % 1000) * 0.37 - 50.0) * (i % 3 == 0 ? 1e-3f : 1.0f);
	kf_error err = {0};
	kf_exr_write_options o = {.half = true, .zip = true, .planar = true};
	REQUIRE(kf_exr_write(tmp_path("h.exr"), w, h, names, 3, pl, &o, &err) == 0);
	uint32_t rw, rh;
	float *back = NULL;
	CHECKF(kf_exr_read_rgba(tmp_path("h.exr"), &rw, &rh, &back, &err) == 0, "%s", err.msg);
	REQUIRE(back && rw == w && rh == h);
	int bad = 0, bad_a = 0;
	for (uint32_t y = 0; y < h; y++)
		for (uint32_t x = 0; x < w; x++) {
			const float *b = back + (y * w + x) * 4;
			float r = pl[1 * w * h + y * w + x], g = pl[2 * w * h + y * w + x], bl = pl[y * w + x];
			float want[3] = {r, g, bl};
			for (int k = 0; k < 3; k++) /* half: 11-bit significand, rel error <= 2^-11 */
				if (fabsf(b[k] - want[k]) > fabsf(want[k]) * (1.0f / 2048.0f) + 1e-7f)
					bad++;
			bad_a += b[3] != 1.0f;
		}
	CHECKF(bad == 0, "%d values off by more than half precision", bad);
	CHECK(bad_a == 0);
	free(back);
	free(pl);
}

/* A tiled file written straight with the OpenEXR core (kiln writes only scanlines). */
static int write_tiled(const char *path, uint32_t w, uint32_t h, uint32_t tile, const float *rgba)
{
	exr_context_t c = NULL;
	exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
	int part = 0;
	if (exr_start_write(&c, path, EXR_WRITE_FILE_DIRECTLY, &init) != 0)
		return -1;
	int rv = exr_add_part(c, NULL, EXR_STORAGE_TILED, &part);
	rv |= exr_initialize_required_attr_simple(c, part, (int)w, (int)h, EXR_COMPRESSION_ZIP);
	rv |= exr_set_tile_descriptor(c, part, tile, tile, EXR_TILE_ONE_LEVEL, EXR_TILE_ROUND_DOWN);
	const char *names[4] = {"A", "B", "G", "R"};
	for (int k = 0; k < 4; k++)
		rv |= exr_add_channel(c, part, names[k], EXR_PIXEL_FLOAT, EXR_PERCEPTUALLY_LOGARITHMIC, 1, 1);
	rv |= exr_write_header(c);
	for (uint32_t ty = 0; rv == 0 && ty < (h + tile - 1) / tile; ty++)
		for (uint32_t tx = 0; rv == 0 && tx < (w + tile - 1) / tile; tx++) {
			exr_chunk_info_t ci;
			exr_encode_pipeline_t enc = EXR_ENCODE_PIPELINE_INITIALIZER;
			rv |= exr_write_tile_chunk_info(c, part, (int)tx, (int)ty, 0, 0, &ci);
			rv |= exr_encoding_initialize(c, part, &ci, &enc);
			for (int k = 0; rv == 0 && k < enc.channel_count; k++) {
				exr_coding_channel_info_t *ch = &enc.channels[k];
				int slot = ch->channel_name[0] == 'R' ? 0 : ch->channel_name[0] == 'G' ? 1 :
					ch->channel_name[0] == 'B' ? 2 : 3;
				ch->encode_from_ptr = (const uint8_t *)(rgba + ((size_t)ty * tile * w + tx * tile) * 4 + slot);
				ch->user_pixel_stride = 16;
				ch->user_line_stride = (int32_t)w * 16;
				ch->user_data_type = EXR_PIXEL_FLOAT;
				ch->user_bytes_per_element = 4;
			}
			if (rv == 0)
				rv |= exr_encoding_choose_default_routines(c, part, &enc);
			if (rv == 0)
				rv |= exr_encoding_run(c, part, &enc);
			exr_encoding_destroy(c, &enc);
		}
	rv |= exr_finish(&c);
	return rv == 0 ? 0 : -1;
}

static void test_tiled(void)
{
	const uint32_t w = 45, h = 30; /* partial edge tiles */
	float *px = malloc(sizeof(float) * w * h * 4);
	for (uint32_t i = 0; i < w * h * 4; i++)
		px[i] = test_value(i + 7);
	REQUIRE(write_tiled(tmp_path("tiled.exr"), w, h, 16, px) == 0);
	uint32_t rw, rh;
	float *back = NULL;
	kf_error err = {0};
	CHECKF(kf_exr_read_rgba(tmp_path("tiled.exr"), &rw, &rh, &back, &err) == 0, "%s", err.msg);
	REQUIRE(back && rw == w && rh == h);
	CHECK(memcmp(back, px, sizeof(float) * w * h * 4) == 0);
	free(back);
	free(px);
}

static void write_bytes(const char *path, const void *data, size_t n)
{
	FILE *f = fopen(path, "wb");
	REQUIRE(f);
	if (n)
		REQUIRE(fwrite(data, 1, n, f) == n);
	fclose(f);
}

static void test_reject(void)
{
	kf_error err = {0};
	uint32_t w = 7, h = 7;
	float *px = (float *)1;
	CHECK(kf_exr_read_rgba(tmp_path("nope.exr"), &w, &h, &px, &err) == -1);
	CHECK(err.id == KF_ERR_MISSING && px == NULL && w == 0 && h == 0);
	CHECK_CONTAINS(err.msg, "nope.exr");
	CHECK_CONTAINS(err.msg, "cannot open");

	/* a 368-byte header claiming a 20013940 x 3 window (fuzzing found it: it allocated 1 GiB
	 * and timed out): refused for its size before anything is allocated */
	{
		char p[4096];
		const char *root = getenv("KILN_SOURCE_DIR");
		snprintf(p, sizeof p, "%s/tests/fuzz/corpus/exr/timeout-huge-window", root ? root : "..");
		memset(&err, 0, sizeof err);
		CHECK(kf_exr_read_rgba(p, &w, &h, &px, &err) == -1);
		CHECKF(err.id == KF_ERR_CORRUPT && strstr(err.msg, "20013940x3 in a file of 368 bytes"),
			"%s", err.msg);
		CHECK(px == NULL);
	}
	write_bytes(tmp_path("text.exr"), "P6\n1 1\n255\nabc", 14);
	CHECK(kf_exr_read_rgba(tmp_path("text.exr"), &w, &h, &px, &err) == -1);
	CHECK(err.id == KF_ERR_SYNTAX);
	CHECK_CONTAINS(err.msg, "not an OpenEXR file");
	write_bytes(tmp_path("empty.exr"), "", 0);
	CHECK(kf_exr_read_rgba(tmp_path("empty.exr"), &w, &h, &px, &err) == -1);
	CHECK(err.id == KF_ERR_SYNTAX);

	/* No R/G/B channels. */
	const char *names[2] = {"depth", "mask"};
	float two[2 * 4 * 4] = {0};
	REQUIRE(kf_exr_write(tmp_path("nrgb.exr"), 4, 4, names, 2, two, NULL, &err) == 0);
	CHECK(kf_exr_read_rgba(tmp_path("nrgb.exr"), &w, &h, &px, &err) == -1);
	CHECK(err.id == KF_ERR_SCHEMA);
	CHECK_CONTAINS(err.msg, "no R channel");

	/* Truncation: every cut of a real sky file must fail cleanly (ASan checks the rest). */
	FILE *f = fopen(sky_path("sky_day.exr"), "rb");
	REQUIRE(f);
	fseek(f, 0, SEEK_END);
	long n = ftell(f);
	fseek(f, 0, SEEK_SET);
	unsigned char *buf = malloc((size_t)n);
	REQUIRE(fread(buf, 1, (size_t)n, f) == (size_t)n);
	fclose(f);
	long cuts[] = {3, 8, 100, 300, n / 4, n / 2, n - 100, n - 1};
	for (size_t i = 0; i < sizeof cuts / sizeof cuts[0]; i++) {
		write_bytes(tmp_path("cut.exr"), buf, (size_t)cuts[i]);
		px = (float *)1;
		int r = kf_exr_read_rgba(tmp_path("cut.exr"), &w, &h, &px, &err);
		CHECKF(r == -1 && px == NULL, "cut at %ld of %ld read", cuts[i], n);
		CHECKF(err.id == KF_ERR_CORRUPT || err.id == KF_ERR_SYNTAX, "cut %ld: %s", cuts[i], err.msg);
		if (cuts[i] > n / 2)
			CHECKF(err.id == KF_ERR_CORRUPT, "cut %ld: %s", cuts[i], err.msg);
	}
	free(buf);

	/* Writer rejects. */
	const char *dup[2] = {"R", "R"};
	CHECK(kf_exr_write(tmp_path("dup.exr"), 2, 2, dup, 2, two, NULL, &err) == -1);
	CHECK(err.id == KF_ERR_DUPLICATE);
	CHECK(kf_exr_write(tmp_path("nodir/x.exr"), 2, 2, names, 2, two, NULL, &err) == -1);
	CHECK(err.id == KF_ERR_IO);
	/* The rename fails (the target is a non-empty directory): the temp must be gone. */
	REQUIRE(mkdir(tmp_path("isdir.exr"), 0755) == 0);
	write_bytes(tmp_path("isdir.exr/keep"), "x", 1);
	CHECK(kf_exr_write(tmp_path("isdir.exr"), 4, 4, names, 2, two, NULL, &err) == -1);
	CHECK(err.id == KF_ERR_IO);
	CHECK_CONTAINS(err.msg, "rename");
	CHECK(count_temps() == 0);
	unlink(tmp_path("isdir.exr/keep"));
	rmdir(tmp_path("isdir.exr"));
}

/* --- sky SH --- */

static float *make_sky(uint32_t w, uint32_t h, double (*fn)(const double d[3], void *), void *user)
{
	float *px = malloc(sizeof(float) * w * h * 4);
	for (uint32_t j = 0; j < h; j++)
		for (uint32_t i = 0; i < w; i++) {
			double d[3];
			kp_sky_texel_dir((i + 0.5) / w, (j + 0.5) / h, d);
			float v = (float)fn(d, user);
			float *p = px + ((size_t)j * w + i) * 4;
			p[0] = v; p[1] = 2 * v; p[2] = 0.5f * v; p[3] = 1;
		}
	return px;
}

static double sky_const(const double d[3], void *u) { (void)d; return *(double *)u; }
static double sky_cos_up(const double d[3], void *u) { (void)u; return d[1] > 0 ? d[1] : 0; }
/* 1 within ~5 degrees of the unit direction u, else 0. */
static double sky_patch(const double d[3], void *u)
{
	const double *t = u;
	return d[0] * t[0] + d[1] * t[1] + d[2] * t[2] > cos(5 * PI / 180) ? 1 : 0;
}

static void test_sky_analytic(void)
{
	const uint32_t w = 512, h = 256;
	float sh[4][3];
	kf_error err = {0};
	double c = 1.75;
	float *px = make_sky(w, h, sky_const, &c);
	REQUIRE(kp_sky_project(px, w, h, sh, &err) == 0);
	for (int ch = 0; ch < 3; ch++) {
		double s = ch == 0 ? 1 : ch == 1 ? 2 : 0.5;
		CHECK_NEAR(sh[0][ch], c * s * 4 * PI * Y0, 1e-5 * c * s * 4 * PI * Y0); /* 3.5449 c */
		for (int k = 1; k < 4; k++)
			CHECK_NEAR(sh[k][ch], 0, 1e-5);
	}
	free(px);

	/* max(0, cos) about +Y: L0 = Y0 pi, L1y = Y1 2pi/3, others 0. The texel-centre rule's
	 * error is O(1/h^2) ~ 1e-5; 1e-4 relative leaves room. */
	px = make_sky(w, h, sky_cos_up, NULL);
	REQUIRE(kp_sky_project(px, w, h, sh, &err) == 0);
	CHECK_NEAR(sh[0][0], Y0 * PI, 1e-4 * Y0 * PI);
	CHECK_NEAR(sh[1][0], Y1 * 2 * PI / 3, 1e-4 * Y1 * 2 * PI / 3);
	CHECK_NEAR(sh[2][0], 0, 1e-5);
	CHECK_NEAR(sh[3][0], 0, 1e-5);
	CHECK_NEAR(sh[1][1], 2 * Y1 * 2 * PI / 3, 2e-4 * Y1 * 2 * PI / 3);
	free(px);

	/* A small patch: band 1 points at it (axis mapping check) and L1/L0 = (Y1/Y0) cos-average,
	 * about 1.732 * 0.998 for a 5-degree cap. */
	double dirs[4][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 0, -1}, {0, 0, 1}};
	for (int t = 0; t < 4; t++) {
		px = make_sky(w, h, sky_patch, dirs[t]);
		REQUIRE(kp_sky_project(px, w, h, sh, &err) == 0);
		double l1[3] = {sh[3][0], sh[1][0], sh[2][0]}; /* x, y, z */
		double len = sqrt(l1[0] * l1[0] + l1[1] * l1[1] + l1[2] * l1[2]);
		double cosang = (l1[0] * dirs[t][0] + l1[1] * dirs[t][1] + l1[2] * dirs[t][2]) / len;
		CHECKF(cosang > 0.9999, "patch %d: band 1 = (%g, %g, %g)", t, l1[0], l1[1], l1[2]);
		double cap = 0.5 * (1 + cos(5 * PI / 180)); /* mean cos over the cap */
		CHECK_NEAR(len / sh[0][0], Y1 / Y0 * cap, 0.01 * Y1 / Y0);
		free(px);
	}
	/* The image's own landmarks: texel centre of the middle column at the horizon faces -Z,
	 * three quarters across +X. */
	double d[3];
	kp_sky_texel_dir(0.5, 0.5, d);
	CHECK(fabs(d[0]) < 1e-12 && fabs(d[1]) < 1e-12 && fabs(d[2] + 1) < 1e-12);
	kp_sky_texel_dir(0.75, 0.5, d);
	CHECK(fabs(d[0] - 1) < 1e-12 && fabs(d[1]) < 1e-12 && fabs(d[2]) < 1e-12);
	kp_sky_texel_dir(0.3, 0.0, d);
	CHECK(fabs(d[1] - 1) < 1e-12);

	float one[4] = {NAN, 0, 0, 1};
	CHECK(kp_sky_project(one, 1, 1, sh, &err) == -1 && err.id == KF_ERR_SCHEMA);
	CHECK(kp_sky_project(one, 0, 1, sh, &err) == -1);
}

/* Bilinear lookup of an equirectangular map (wrap across, clamp down), in texel-centre
 * coordinates; written independently of formats/sky.c. */
static void lookup(const float *px, uint32_t w, uint32_t h, double u, double v, double out[3])
{
	double x = u * w - 0.5, y = v * h - 0.5;
	double fx = floor(x), fy = floor(y);
	double ax = x - fx, ay = y - fy;
	int x0 = (int)fx, y0 = (int)fy;
	for (int k = 0; k < 3; k++)
		out[k] = 0;
	for (int dy = 0; dy < 2; dy++)
		for (int dx = 0; dx < 2; dx++) {
			int xi = ((x0 + dx) % (int)w + (int)w) % (int)w;
			int yi = y0 + dy < 0 ? 0 : y0 + dy >= (int)h ? (int)h - 1 : y0 + dy;
			double wgt = (dx ? ax : 1 - ax) * (dy ? ay : 1 - ay);
			for (int k = 0; k < 3; k++)
				out[k] += wgt * px[((size_t)yi * w + xi) * 4 + k];
		}
}

static uint64_t rng_next(uint64_t *s)
{
	*s += 0x9e3779b97f4a7c15ull;
	uint64_t z = *s;
	z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
	z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
	return z ^ (z >> 31);
}
static double rng_unit(uint64_t *s) { return (rng_next(s) >> 11) * (1.0 / 9007199254740992.0); }

static void test_sky_day(void)
{
	uint32_t w, h;
	float *px = NULL;
	kf_error err = {0};
	REQUIRE(kf_exr_read_rgba(sky_path("sky_day.exr"), &w, &h, &px, &err) == 0);
	CHECK(w == 512 && h == 256);
	kp_sky_sh sky;
	CHECKF(kp_sky_project_file(sky_path("sky_day.exr"), &sky, &err) == 0, "%s", err.msg);
	for (int ch = 0; ch < 3; ch++) {
		/* clearly positive: a quarter of band 0 or more (a constant channel gives 0) */
		CHECKF(sky.sh[1][ch] > 0.25 * sky.sh[0][ch], "band 1 y of channel %d = %g (band 0 %g)", ch,
			sky.sh[1][ch], sky.sh[0][ch]);
		CHECK(sky.sh[0][ch] > 0);
	}
	/* Independent band 0: stratified uniform directions over the sphere (z = cos uniform,
	 * phi uniform), inverse-mapped to (u, v) and looked up bilinearly. */
	const int n = 384;
	double sum[3] = {0};
	uint64_t s = 42;
	for (int a = 0; a < n; a++)
		for (int b = 0; b < n; b++) {
			double y = 1 - 2 * (a + rng_unit(&s)) / n;
			double phi = 2 * PI * (b + rng_unit(&s)) / n;
			double r = sqrt(fmax(0, 1 - y * y));
			double dx = r * cos(phi), dz = r * sin(phi);
			/* inverse of the mapping: theta = acos(y), az = atan2(x, -z) in (-pi, pi] */
			double v = acos(y) / PI, u = atan2(dx, -dz) / (2 * PI) + 0.5;
			double l[3];
			lookup(px, w, h, u, v, l);
			for (int k = 0; k < 3; k++)
				sum[k] += l[k];
		}
	for (int k = 0; k < 3; k++) {
		double mc = sum[k] / ((double)n * n) * 4 * PI * Y0;
		CHECKF(fabs(sky.sh[0][k] - mc) <= 0.01 * mc, "channel %d: project %g, brute force %g", k,
			sky.sh[0][k], mc);
		printf("sky_day band 0 ch %d: %.6g (brute force %.6g, %.3f%%), band 1 (x,y,z) = (%.4g, %.4g, %.4g)\n",
			k, sky.sh[0][k], mc, 100 * (sky.sh[0][k] - mc) / mc, sky.sh[3][k], sky.sh[1][k], sky.sh[2][k]);
	}
	free(px);

	/* The sky SH file round-trips bit-exactly and is refused when wrong. */
	REQUIRE(kp_sky_sh_write(tmp_path("sky.json"), &sky, &err) == 0);
	CHECK(count_temps() == 0);
	kp_sky_sh back;
	CHECKF(kp_sky_sh_read(tmp_path("sky.json"), &back, &err) == 0, "%s", err.msg);
	CHECK(memcmp(back.sh, sky.sh, sizeof sky.sh) == 0);
	CHECK(strcmp(back.source, sky.source) == 0);

	const char *newer = "{\"format\": \"kiln-sky-sh\", \"version\": 2, \"sh\": []}";
	write_bytes(tmp_path("v2.json"), newer, strlen(newer));
	CHECK(kp_sky_sh_read(tmp_path("v2.json"), &back, &err) == -1 && err.id == KF_ERR_VERSION);
	const char *bad = "{\"format\": \"kiln-sky-sh\",\n \"version\": 1,\n \"sh\": [[1, 2, 3]]}";
	write_bytes(tmp_path("bad.json"), bad, strlen(bad));
	CHECK(kp_sky_sh_read(tmp_path("bad.json"), &back, &err) == -1 && err.id == KF_ERR_SCHEMA);
	const char *syn = "{\"format\": \"kiln-sky-sh\",\n \"version\": 1,\n \"sh\": [[1, 2, 3],, ]}";
	write_bytes(tmp_path("syn.json"), syn, strlen(syn));
	CHECK(kp_sky_sh_read(tmp_path("syn.json"), &back, &err) == -1 && err.id == KF_ERR_SYNTAX);
	CHECK_CONTAINS(err.msg, "syn.json:3:");
	CHECK(kp_sky_sh_read(tmp_path("none.json"), &back, &err) == -1 && err.id == KF_ERR_MISSING);
}

static void test_sky_dusk(void)
{
	/* Dusk: the sun 4 degrees up; the sky still brighter above than below the horizon
	 * (the lower hemisphere of a Nishita render is dark ground), and dimmer than day. */
	kp_sky_sh day, dusk;
	kf_error err = {0};
	REQUIRE(kp_sky_project_file(sky_path("sky_dusk.exr"), &dusk, &err) == 0);
	REQUIRE(kp_sky_project_file(sky_path("sky_day.exr"), &day, &err) == 0);
	CHECK(dusk.sh[0][1] < day.sh[0][1]);
	CHECK(dusk.sh[1][1] > 0);
}

/* A turned sky (kp_sky_sh_rotate, docs/engine.md) against the EXR turned and projected afresh:
 * shifting an equirectangular sky k columns turns it about +Y by 360 k / w degrees exactly
 * (texel centres land on texel centres), so the turned SH must be the shifted image's to
 * rounding. The real sky_day.exr (512 x 256) and k = 37 and 128 columns; the direction of a
 * turn pinned with a one-texel sky at +X, which a yaw of +90 degrees sends to -Z. */
static void test_sky_rotation(void)
{
	uint32_t w, h;
	float *px = NULL;
	kf_error err = {0};
	REQUIRE(kf_exr_read_rgba(sky_path("sky_day.exr"), &w, &h, &px, &err) == 0);
	float *shifted = malloc((size_t)w * h * 4 * sizeof *shifted);
	REQUIRE(shifted);
	float sh[4][3], sh2[4][3], turned[4][3];
	REQUIRE(kp_sky_project(px, w, h, sh, &err) == 0);
	const int ks[2] = { 37, 128 };
	double worst = 0;
	for (int t = 0; t < 2; t++) {
		int k = ks[t];
		for (uint32_t y = 0; y < h; y++)
			for (uint32_t x = 0; x < w; x++)
				memcpy(shifted + ((size_t)y * w + (x + (uint32_t)k) % w) * 4, px + ((size_t)y * w + x) * 4,
					4 * sizeof *px);
		REQUIRE(kp_sky_project(shifted, w, h, sh2, &err) == 0);
		/* column c + k shows what column c showed: the sky turned by yaw -360 k / w
		 * (kp_sky_texel_dir's azimuth grows the other way round +Y) */
		double R[9];
		kp_sky_yaw_matrix(-360.0 * k / w, R);
		kp_sky_sh_rotate(sh, R, turned);
		for (int c = 0; c < 4; c++)
			for (int ch = 0; ch < 3; ch++)
				worst = fmax(worst, fabs(turned[c][ch] - sh2[c][ch]) / sh[0][ch]);
		/* and not a turn the other way */
		kp_sky_yaw_matrix(360.0 * k / w, R);
		kp_sky_sh_rotate(sh, R, turned);
		double other = 0;
		for (int c = 1; c < 4; c++)
			for (int ch = 0; ch < 3; ch++)
				other = fmax(other, fabs(turned[c][ch] - sh2[c][ch]) / sh[0][ch]);
		CHECKF(other > 1e-3, "a turn by +%d columns and by -%d agree (%.3g)", k, k, other);
	}
	printf("sky rotation: turned SH vs the turned EXR projected afresh: worst %.3g of band 0\n", worst);
	CHECKF(worst < 1e-5, "turned sky %.3g off the shifted EXR's projection", worst);
	/* the convention: light from +X, turned by +90 degrees about +Y, comes from -Z */
	float dot[4][3] = {{0}}, dt[4][3];
	double b[4];
	kf_sh_basis(1, 0, 0, b);
	for (int c = 0; c < 4; c++)
		dot[c][0] = (float)b[c];
	double R[9];
	kp_sky_yaw_matrix(90, R);
	kp_sky_sh_rotate(dot, R, dt);
	kf_sh_basis(0, 0, -1, b);
	for (int c = 0; c < 4; c++)
		CHECK_NEAR(dt[c][0], b[c], 1e-7);
	free(shifted);
	free(px);
}

static void rm_tree(const char *dir)
{
	DIR *d = opendir(dir);
	struct dirent *e;
	char p[8192];
	while (d && (e = readdir(d))) {
		if (!strcmp(e->d_name, ".") || !strcmp(e->d_name, ".."))
			continue;
		snprintf(p, sizeof p, "%s/%s", dir, e->d_name);
		unlink(p);
	}
	if (d)
		closedir(d);
	rmdir(dir);
}

int main(void)
{
	const char *base = getenv("TMPDIR") ? getenv("TMPDIR") : "/tmp";
	snprintf(tmpdir, sizeof tmpdir, "%s/kiln_test_exr.XXXXXX", base);
	REQUIRE(mkdtemp(tmpdir));
	test_float_roundtrip();
	test_half_rgba();
	test_half_planar();
	test_tiled();
	test_reject();
	test_sky_analytic();
	test_sky_day();
	test_sky_dusk();
	test_sky_rotation();
	rm_tree(tmpdir);
	return test_finish();
}
