/* test_inspect_png.c - `kiln inspect FILE --png OUT.png` and the voxel size inspect prints.
 *
 * The PNG side is checked against an independent oracle: EXR files and a volume container
 * with known values are written through formats/ (exr.h, volume.h), kiln draws them, and the
 * PNG is read back with libpng and compared byte for byte with the documented tone map worked
 * out here (99th percentile of max(R, G, B) by nearest rank -> 1, clamp, sRGB, round),
 * including a pixel layout that a flip or a transposed slice would break. Other files are
 * refused with nothing written.
 *
 * The voxel size: a world whose volume's memory_budget forces a coarser grid is baked, and
 * the spacing inspect prints must be the box's edge over the voxel count the file holds
 * (read back through formats/volume.h), with the authored voxel_size beside it; a volume
 * whose budget is ample says "as authored". */
#include <dirent.h>
#include <png.h>
#include <stdbool.h>
#include <stdint.h>
#include <sys/wait.h>

#include "formats/compress.h"
#include "formats/exr.h"
#include "formats/volume.h"
#include "run_kiln.h"
#include "test.h"
#include "world_fixture.h"


static const char *path_in(const char *dir, const char *rel)
{
	static char buf[4][4096];
	static int slot;
	char *b = buf[slot++ & 3];
	snprintf(b, 4096, "%s/%s", dir, rel);
	return b;
}

static bool exists(const char *p)
{
	return access(p, F_OK) == 0;
}

/* Files in dir other than the expected ones: a temporary left behind shows here. */
static int count_files(const char *dir)
{
	DIR *d = opendir(dir);
	int n = 0;
	struct dirent *e;
	while (d && (e = readdir(d)))
		n += e->d_name[0] != '.';
	if (d)
		closedir(d);
	return n;
}

/* Reads an 8-bit RGB PNG with libpng (the oracle's own reader): malloc'd w*h*3 bytes. */
static uint8_t *read_png(const char *path, uint32_t *w, uint32_t *h)
{
	png_image img;
	memset(&img, 0, sizeof img);
	img.version = PNG_IMAGE_VERSION;
	if (!png_image_begin_read_from_file(&img, path))
		return NULL;
	CHECKF((img.format & PNG_FORMAT_FLAG_COLOR) && !(img.format & PNG_FORMAT_FLAG_ALPHA) &&
		!(img.format & PNG_FORMAT_FLAG_LINEAR), "%s: format %#x, not RGB8", path, img.format);
	img.format = PNG_FORMAT_RGB;
	uint8_t *px = malloc(PNG_IMAGE_SIZE(img));
	if (!px || !png_image_finish_read(&img, NULL, px, 0, NULL)) {
		free(px);
		png_image_free(&img);
		return NULL;
	}
	*w = img.width;
	*h = img.height;
	return px;
}

/* The documented tone map, worked out independently of cmd/inspect.c. */
static double oracle_value(float x)
{
	return x == x && x > 0 && x <= 3.4e38f ? x : 0; /* negative, NaN, inf: 0 */
}

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y;
}

/* P: the nearest-rank 99th percentile (rank ceil(0.99 n)) of max(R, G, B) over n pixels. */
static double oracle_p99(const float *rgb, size_t n)
{
	double *m = malloc(n * sizeof *m);
	for (size_t i = 0; i < n; i++) {
		double v = 0;
		for (int c = 0; c < 3; c++)
			v = fmax(v, oracle_value(rgb[i * 3 + c]));
		m[i] = v;
	}
	qsort(m, n, sizeof *m, cmp_double);
	size_t rank = (size_t)ceil(0.99 * (double)n - 1e-9);
	double p = m[rank - 1];
	free(m);
	return p;
}

static int oracle_byte(float x, double p)
{
	if (!(p > 0))
		return 0;
	double c = oracle_value(x) / p;
	c = c > 1 ? 1 : c;
	double s = c <= 0.0031308 ? 12.92 * c : 1.055 * pow(c, 1 / 2.4) - 0.055;
	return (int)lround(255 * s);
}

/* Compares the PNG at path with the oracle's bytes of the w x h image rgb; returns the count
 * of bytes that differ. */
static int compare_png(const char *path, const float *rgb, uint32_t w, uint32_t h, double p)
{
	uint32_t pw = 0, ph = 0;
	uint8_t *px = read_png(path, &pw, &ph);
	CHECKF(px != NULL, "%s: not a readable PNG", path);
	CHECKF(pw == w && ph == h, "%s: %ux%u, expected %ux%u", path, pw, ph, w, h);
	if (!px || pw != w || ph != h) {
		free(px);
		return -1;
	}
	int bad = 0;
	for (size_t i = 0; i < (size_t)w * h * 3; i++)
		if (px[i] != oracle_byte(rgb[i], p)) {
			if (bad++ < 5)
				fprintf(stderr, "%s: byte %zu (pixel %zu,%zu channel %zu) is %d, expected %d\n", path,
					i, i / 3 % w, i / 3 / w, i % 3, px[i], oracle_byte(rgb[i], p));
		}
	free(px);
	return bad;
}

/* The number after "label" in text, or NAN. */
static double number_after(const char *text, const char *label)
{
	const char *s = strstr(text, label);
	return s ? strtod(s + strlen(label), NULL) : NAN;
}

/* An EXR of known values: 20 x 5 pixels, R rising along the rows (pixel index p: 0.02 (p + 1),
 * so a flipped or mirrored image fails), G = R / 2, B = R / 4; pixel 0 has R and B negative
 * and G NaN (all count as 0), pixel 7 a G above every R (max(R, G, B) is not R alone). */
static void test_exr(void)
{
	const char *d = fx_tmpdir();
	enum { W = 20, H = 5 };
	static float rgb[W * H * 3];
	for (int p = 0; p < W * H; p++) {
		rgb[p * 3] = 0.02f * (float)(p + 1);
		rgb[p * 3 + 1] = rgb[p * 3] / 2;
		rgb[p * 3 + 2] = rgb[p * 3] / 4;
	}
	rgb[0] = -1;
	rgb[1] = NAN;
	rgb[2] = -0.25f;
	rgb[7 * 3 + 1] = 50;
	/* by hand: the maxima are 0 (pixel 0), 50 (pixel 7) and 0.02 (p + 1) otherwise; sorted, the
	 * 99th of 100 is the second largest: pixel 99's 2.0 is the largest R, 50 larger still, so
	 * P = 2.0 */
	double p = oracle_p99(rgb, W * H);
	CHECK_NEAR(p, 2.0, 1e-6);
	static const char *names[3] = {"R", "G", "B"};
	kf_error e = {0};
	kf_exr_write_options full = {.half = false, .zip = true};
	REQUIRE(kf_exr_write(path_in(d, "x.exr"), W, H, names, 3, rgb, &full, &e) == 0);
	run_result *r = run(d, "inspect x.exr --png y.png");
	CHECKF(r->code == 0, "exit %d: %s", r->code, r->err);
	CHECK_CONTAINS(r->out, "png: y.png, 20x5 pixels");
	CHECK_NEAR(number_after(r->out, "max(R, G, B) "), 2.0, 1e-5);
	CHECK(compare_png(path_in(d, "y.png"), rgb, W, H, p) == 0);
	/* a few bytes by hand: R of pixel 49 is 1.0 -> 0.5 -> sRGB 0.7354 -> 188; pixel 99's R is
	 * P itself -> 255; pixel 7's G is over P -> 255; pixel 0 is black */
	uint32_t w, h;
	uint8_t *px = read_png(path_in(d, "y.png"), &w, &h);
	REQUIRE(px != NULL);
	CHECK(px[49 * 3] == 188);
	CHECK(px[99 * 3] == 255);
	CHECK(px[7 * 3 + 1] == 255);
	CHECK(px[0] == 0 && px[1] == 0 && px[2] == 0);
	free(px);
	/* --scale 3: each pixel a 3 x 3 square of the same bytes */
	r = run(d, "inspect x.exr --png s.png --scale 3");
	CHECKF(r->code == 0, "exit %d: %s", r->code, r->err);
	CHECK_CONTAINS(r->out, "20x5 pixels of EXR R, G, B, each 3x3");
	static float big[W * 3 * H * 3 * 3];
	for (int y = 0; y < H * 3; y++)
		for (int x = 0; x < W * 3; x++)
			memcpy(big + ((size_t)y * W * 3 + x) * 3, rgb + ((size_t)(y / 3) * W + x / 3) * 3, 3 * sizeof *big);
	CHECK(compare_png(path_in(d, "s.png"), big, W * 3, H * 3, p) == 0);
	/* the same through a half-float EXR (what kiln writes): the values as half stores them */
	kf_exr_write_options half = {.half = true, .zip = true};
	REQUIRE(kf_exr_write(path_in(d, "h.exr"), W, H, names, 3, rgb, &half, &e) == 0);
	uint32_t hw = 0, hh = 0;
	float *rgba = NULL;
	REQUIRE(kf_exr_read_rgba(path_in(d, "h.exr"), &hw, &hh, &rgba, &e) == 0);
	static float back[W * H * 3];
	for (int i = 0; i < W * H; i++)
		memcpy(back + i * 3, rgba + i * 4, 3 * sizeof *back);
	free(rgba);
	r = run(d, "inspect h.exr --png h.png");
	CHECKF(r->code == 0, "exit %d: %s", r->code, r->err);
	CHECK(compare_png(path_in(d, "h.png"), back, W, H, oracle_p99(back, W * H)) == 0);
	/* an all-black image: P = 0, every pixel 0 */
	static float black[4 * 2 * 3];
	REQUIRE(kf_exr_write(path_in(d, "k.exr"), 4, 2, names, 3, black, &full, &e) == 0);
	r = run(d, "inspect k.exr --png k.png");
	CHECKF(r->code == 0, "exit %d: %s", r->code, r->err);
	CHECK(compare_png(path_in(d, "k.png"), black, 4, 2, 0) == 0);
}

/* A container of known band 0: 3 x 2 x 2 voxels, band 0 stored as float (exact), each voxel's
 * L0 distinct (R = 1 + i + 3 j + 6 k, G = 12 - that, B = 2), so the picture must put voxel
 * (i, j, k) at column k * 3 + i, row 1 - j, holding L0 x 0.282095. */
static void test_kvol(void)
{
	const char *d = fx_tmpdir();
	kf_volume v;
	memset(&v, 0, sizeof v);
	v.name = strdup("v");
	v.wad = strdup("w");
	v.transform = (kf_mat4){{1.5, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1}};
	v.voxel_size = 1;
	v.dims[0] = 3;
	v.dims[1] = 2;
	v.dims[2] = 2;
	v.band0 = KF_BAND0_FLOAT;
	v.band1 = KF_BAND1_UNORM8;
	static float sh[12 * 16];
	for (int k = 0; k < 2; k++)
		for (int j = 0; j < 2; j++)
			for (int i = 0; i < 3; i++) {
				float *s = sh + (((k * 2 + j) * 3 + i) * 16);
				s[0] = (float)(1 + i + 3 * j + 6 * k);
				s[1] = 12 - s[0];
				s[2] = 2;
				s[3] = 0.5f; /* sky visibility: not drawn */
				s[4] = 0.1f * s[0]; /* band 1: not drawn */
			}
	kf_error e = {0};
	REQUIRE(kf_volume_encode(&v, sh, &e) == 0);
	REQUIRE(kf_volume_write(path_in(d, "v.kvol"), &v, &e) > 0);
	kf_volume_free(&v);
	static float rgb[6 * 2 * 3];
	for (int k = 0; k < 2; k++)
		for (int j = 0; j < 2; j++)
			for (int i = 0; i < 3; i++)
				for (int c = 0; c < 3; c++)
					rgb[(((1 - j) * 6) + k * 3 + i) * 3 + c] =
						(float)(sh[(((k * 2 + j) * 3 + i) * 16) + c] * 0.28209479177387814);
	double p = oracle_p99(rgb, 12);
	/* by hand: the maxima are max(R, 12 - R) x Y0 over R = 1..12, largest 12 x Y0 (R = 12)
	 * and 11 x Y0 twice (R = 11, R = 1); rank ceil(11.88) = 12 of 12: P = 12 x Y0 */
	CHECK_NEAR(p, 12 * 0.28209479177387814, 1e-6);
	run_result *r = run(d, "inspect v.kvol --png v.png");
	CHECKF(r->code == 0, "exit %d: %s", r->code, r->err);
	CHECK_CONTAINS(r->out, "png: v.png, 6x2 pixels of band 0");
	CHECK(compare_png(path_in(d, "v.png"), rgb, 6, 2, p) == 0);
	/* the report of the same file: 3 m / 3 voxels = 1 m = voxel_size */
	r = run(d, "inspect v.kvol");
	CHECKF(r->code == 0, "%s", r->err);
	CHECK_CONTAINS(r->out, "grid: 3x2x2 voxels (12), voxel size 1 m (as authored)\n");
}

/* Files --png does not draw, and command lines it refuses: a clear message on stderr, a
 * non-zero exit, and no PNG (nor a temporary) written. */
static void test_refused(void)
{
	const char *d = fx_tmpdir();
	fx_write(d, "w.wad.json", "{\"name\": \"w\", \"layers\": []}\n");
	fx_write(d, "t.ktx2", "\xabKTX 20\xbb\r\n\x1a\n");
	int before = count_files(d);
	run_result *r = run(d, "inspect w.wad.json --png a.png");
	CHECK(r->code == 3);
	CHECK_CONTAINS(r->err, "w.wad.json: not an EXR image or a GI volume container (.kvol)");
	CHECK(r->out[0] == 0);
	r = run(d, "inspect t.ktx2 --png a.png");
	CHECK(r->code == 3);
	CHECK_CONTAINS(r->err, "t.ktx2: not an EXR image or a GI volume container");
	r = run(d, "inspect missing.exr --png a.png");
	CHECK(r->code == 4);
	CHECK_CONTAINS(r->err, "missing.exr: cannot open");
	/* a damaged container: its checksum fails before anything is drawn */
	fx_write(d, "bad.kvol", "\xabKVOL\r\n\x1a" "0123456789abcdef0123456789abcdef");
	r = run(d, "inspect bad.kvol --png a.png");
	CHECK(r->code == 4);
	CHECK(r->err[0] != 0);
	r = run(d, "inspect w.wad.json bad.kvol --png a.png");
	CHECK(r->code == 2);
	CHECK_CONTAINS(r->err, "--png draws one file");
	r = run(d, "inspect bad.kvol --png");
	CHECK(r->code == 2);
	CHECK_CONTAINS(r->err, "--png needs the path");
	r = run(d, "inspect bad.kvol --png a.png --scale 0");
	CHECK(r->code == 2);
	CHECK_CONTAINS(r->err, "--scale needs a whole number");
	r = run(d, "inspect bad.kvol --scale 2");
	CHECK(r->code == 2);
	CHECK_CONTAINS(r->err, "--scale goes with --png");
	CHECK(!exists(path_in(d, "a.png")));
	CHECK(count_files(d) == before + 1); /* bad.kvol only */
	/* a PNG that cannot be written (no such directory): exit 4, nothing left */
	static const char *names[3] = {"R", "G", "B"};
	static float one[3] = {1, 1, 1};
	kf_error e = {0};
	REQUIRE(kf_exr_write(path_in(d, "one.exr"), 1, 1, names, 3, one, NULL, &e) == 0);
	r = run(d, "inspect one.exr --png nodir/one.png");
	CHECK(r->code == 4);
	CHECK(r->err[0] != 0);
	CHECK(!exists(path_in(d, "nodir")));
	r = run(d, "inspect --help");
	CHECK(r->code == 0);
	CHECK_CONTAINS(r->out, "kiln inspect FILE --png OUT.png");
	CHECK_CONTAINS(r->out, "99th percentile");
}

/* A baked world: volume "tight" (4 m cube, voxel_size 0.25: 16^3 voxels x 20 bytes = 81920)
 * with a memory_budget of 10000 bytes, which the bake meets by coarsening the grid; volume
 * "ample", the same box elsewhere with the default 8 MiB. */
static void test_coarsened(void)
{
	const char *d = fx_tmpdir();
	fx_write(d, "kiln.project", "");
	fx_gltf(d, "ground.gltf", "[{\"name\": \"g\", \"mesh\": 0, \"rotation\": [-0.7071068, 0, 0, 0.7071068],"
		" \"scale\": [40, 40, 1], \"translation\": [-20, 0, 20]}]", "[0]");
	fx_write(d, "w.wad.json",
		"{\"name\": \"w\", \"layers\": [\"ground.gltf\"],\n"
		" \"bake\": {\"rays\": 16, \"surfel_spacing\": 0.5, \"bounces\": 1, \"margin\": 0.5},\n"
		" \"gi_volumes\": [\n"
		"  {\"name\": \"tight\", \"translation\": [0, 2.5, 0], \"scale\": [2, 2, 2], \"voxel_size\": 0.25,\n"
		"   \"memory_budget\": 10000},\n"
		"  {\"name\": \"ample\", \"translation\": [10, 2.5, 0], \"scale\": [2, 2, 2], \"voxel_size\": 0.25}]}\n");
	run_result *r = run(d, "bake w.wad.json -o out -q");
	REQUIRE(r->code == 0);
	kf_volume v;
	kf_error e = {0};
	REQUIRE(kf_volume_load(path_in(d, "out/w/tight.kvol"), &v, &e) == 0);
	/* coarser than authored (16 a side), within the budget: 8 bytes band 0 (half) + 3 x 4
	 * bytes band 1 (UNORM) a voxel */
	uint64_t n = (uint64_t)v.dims[0] * v.dims[1] * v.dims[2];
	CHECKF(v.dims[0] < 16 && v.dims[1] < 16 && v.dims[2] < 16, "%ux%ux%u", v.dims[0], v.dims[1], v.dims[2]);
	CHECKF(n * 20 <= 10000, "%llu voxels", (unsigned long long)n);
	CHECK_NEAR(v.voxel_size, 0.25, 0);
	double want = 4.0 / v.dims[0]; /* the box's edge over its voxels */
	CHECK(v.dims[0] == v.dims[1] && v.dims[1] == v.dims[2]);
	kf_volume_free(&v);
	r = run(d, "inspect out/w/tight.kvol");
	CHECKF(r->code == 0, "%s", r->err);
	printf("tight: %s", strstr(r->out, "grid:") ? strstr(r->out, "grid:") : r->out);
	CHECK_NEAR(number_after(r->out, "), voxel size "), want, 5e-4 * want);
	CHECK_CONTAINS(r->out, " m (authored 0.25 m, coarsened to fit memory_budget)\n");
	CHECK(strstr(r->out, "as authored") == NULL);
	r = run(d, "inspect out/w/ample.kvol");
	CHECKF(r->code == 0, "%s", r->err);
	CHECK_CONTAINS(r->out, "grid: 16x16x16 voxels (4096), voxel size 0.25 m (as authored)\n");
	/* the baked debug slices and the container draw at the sizes they have */
	r = run(d, "inspect out/w/tight.band0.exr --png b.png");
	CHECKF(r->code == 0, "%s", r->err);
	uint32_t w = 0, h = 0;
	uint8_t *px = read_png(path_in(d, "b.png"), &w, &h);
	CHECK(px != NULL);
	double side = 4.0 / want;
	CHECK_NEAR(w, side * side, 0.5);
	CHECK_NEAR(h, side, 0.5);
	free(px);
	r = run(d, "inspect out/w/ample.kvol --png k.png");
	CHECKF(r->code == 0, "%s", r->err);
	CHECK_CONTAINS(r->out, "256x16 pixels");
}

int main(void)
{
	test_exr();
	test_kvol();
	test_refused();
	test_coarsened();
	return test_finish();
}
