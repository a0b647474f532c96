/* inspect.c - `kiln inspect FILE`: a GI volume container's header, sizes, savings and value
 * ranges, for a person checking what a bake produced; `kiln inspect FILE --png OUT.png`: a
 * picture of an EXR debug slice or of a container's band 0 (docs/outputs.md). */
#include <errno.h>
#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "cmd/cmd.h"
#include "formats/alloc.h"
#include "formats/compress.h"
#include "formats/exr.h"
#include "formats/png.h"
#include "formats/shmath.h"
#include "formats/volume.h"

static const char help[] =
	"usage: kiln inspect FILE.kvol...\n"
	"       kiln inspect FILE --png OUT.png [--scale N]\n"
	"\n"
	"Reads GI volume containers (verifying every section's checksum) and prints for each:\n"
	"the volume and wad names, the box transform, priority, grid (the voxel size used: the\n"
	"box's edge over the voxel count per axis, beside the voxel_size authored, which the bake\n"
	"coarsens when the grid would not fit memory_budget), storage formats, band-1 scale and\n"
	"bias, the bake key, the file size, the bytes of the SH textures stored and as float32\n"
	"(the savings of compression), and the min/max of every SH coefficient and channel over\n"
	"the voxels as decoded. Exits 4 when a file is missing or corrupt.\n"
	"\n"
	"--png OUT.png  instead, writes one 8-bit RGB PNG of FILE, which is either\n"
	"  an EXR image (kiln's <volume>.band0.exr and <volume>.skyvis.exr debug slices, or any\n"
	"    EXR with R, G and B channels): its R, G, B as stored, row 0 at the top; or\n"
	"  a GI volume container (.kvol): its band 0 as <volume>.band0.exr lays it out, the\n"
	"    bounce light's L0 x 0.282095 (mean incident radiance) in R, G, B, the z-slices side\n"
	"    by side (slice k at x = k * nx, +y up; a variable-resolution volume shows its atlas).\n"
	"  Tone map: P = the 99th percentile (nearest rank) of max(R, G, B) over the pixels, with\n"
	"  negative and non-finite values as 0; each channel becomes clamp(value / P, 0, 1) (P = 0:\n"
	"  every pixel black), sRGB-encoded (12.92 c up to 0.0031308, else 1.055 c^(1/2.4) - 0.055)\n"
	"  and rounded to the nearest of 0..255. Prints the size and P. The PNG is written\n"
	"  atomically; nothing is written on an error. Other kinds of file are refused (exit 3).\n"
	"--scale N      draws each pixel (voxel) as an N x N square, N = 1..64 (default 1).\n";

static const char *coef_name[4] = {"L0 (band 0)", "L1 y", "L1 z", "L1 x"};

/* The length of the box's edge along local axis a: the transform maps [-1,1] onto it. */
static double box_edge(const kf_volume *v, int a)
{
	const double *c = &v->transform.m[a * 4];
	return 2.0 * sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
}

/* The spacing the file's grid has, in words. Uniform: the box's edge over the voxel count per
 * axis (one number when the three agree), beside the voxel_size authored; the grid is coarser
 * than authored when it has fewer voxels than ceil(edge / voxel_size) on an axis, which kiln
 * does only to fit memory_budget (pipeline/bake/gather.c, kp_volume_grid). Variable
 * resolution: the finest and coarsest spacing of the cells' blocks (the cell's longest edge
 * over k - 1, as res.png colours it). */
static void grid_spacing_text(const kf_volume *v, char *buf, size_t n)
{
	double len[3];
	for (int a = 0; a < 3; a++)
		len[a] = box_edge(v, a);
	if (v->layout == 1 && v->indirection) {
		size_t cells = (size_t)v->indirection_dims[0] * v->indirection_dims[1] * v->indirection_dims[2];
		double cl = 0, lo = INFINITY, hi = 0;
		for (int a = 0; a < 3; a++) { /* the cells' grid: the box less the inset */
			double nc = v->indirection_dims[a] ? v->indirection_dims[a] : 1;
			cl = fmax(cl, len[a] * (1 - 2.0 * v->inset / nc) / nc);
		}
		for (size_t c = 0; c < cells; c++) {
			double h = cl / (double)(1u << (v->indirection[c] >> 30)); /* k - 1 = 2^(entry >> 30) */
			lo = fmin(lo, h);
			hi = fmax(hi, h);
		}
		if (cells && fabs(hi - lo) <= 1e-9 * hi)
			snprintf(buf, n, "sample spacing used %.4g m in every cell", lo);
		else if (cells)
			snprintf(buf, n, "sample spacing used %.4g m (finest) to %.4g m (coarsest)", lo, hi);
		else
			snprintf(buf, n, "no cells");
		return;
	}
	double h[3];
	bool coarser = false, same = true;
	for (int a = 0; a < 3; a++) {
		uint32_t d = v->dims[a] ? v->dims[a] : 1;
		h[a] = len[a] / d;
		double want = v->voxel_size > 0 ? ceil(len[a] / v->voxel_size - 1e-9) : 1;
		want = want < 1 ? 1 : want > 4096 ? 4096 : want;
		coarser |= (double)d < want;
		same &= fabs(h[a] - h[0]) <= 1e-9 * h[0];
	}
	int k = same ? snprintf(buf, n, "voxel size %.4g m", h[0]) :
		snprintf(buf, n, "voxel size %.4g x %.4g x %.4g m", h[0], h[1], h[2]);
	if (k < 0 || (size_t)k >= n)
		return;
	if (coarser)
		snprintf(buf + k, n - (size_t)k, " (authored %.4g m, coarsened to fit memory_budget)",
			v->voxel_size);
	else if (same && fabs(h[0] - v->voxel_size) <= 1e-9 * v->voxel_size)
		snprintf(buf + k, n - (size_t)k, " (as authored)");
	else
		snprintf(buf + k, n - (size_t)k, " (authored %.4g m; the box's edge split into whole voxels)",
			v->voxel_size);
}

/* ---- --png ---- */

/* A value as the tone map counts it: negative and non-finite values are 0. */
static float tone_value(float x)
{
	return isfinite(x) && x > 0 ? x : 0.0f;
}

/* sRGB's encoding of a linear value in [0, 1], as a byte rounded to nearest. */
static uint8_t srgb8(double c)
{
	double s = c <= 0.0031308 ? 12.92 * c : 1.055 * pow(c, 1.0 / 2.4) - 0.055;
	double b = floor(255.0 * s + 0.5);
	return (uint8_t)(b < 0 ? 0 : b > 255 ? 255 : b);
}

/* Writes the w x h linear RGB image rgb (3 floats a pixel, row 0 on top) to out as a tone-mapped
 * sRGB PNG (help text: the 99th percentile of max(R, G, B) maps to 1); *p gets that percentile.
 * 0, or -1 with err. */
static int write_tone_mapped(const char *out, uint32_t w, uint32_t h, uint32_t scale, const float *rgb,
	double *p, kf_error *err)
{
	size_t n = (size_t)w * h, W = (size_t)w * scale, H = (size_t)h * scale;
	float *m = kf_mallocarray(n + 1, sizeof *m);
	uint8_t *img = m ? kf_malloc(W * H * 3 + 1) : NULL;
	if (!img) {
		free(m);
		return kf_nomem(err, "%s: a %zux%zu image", out, W, H);
	}
	for (size_t i = 0; i < n; i++)
		m[i] = fmaxf(tone_value(rgb[i * 3]), fmaxf(tone_value(rgb[i * 3 + 1]), tone_value(rgb[i * 3 + 2])));
	qsort(m, n, sizeof *m, kc_cmp_float);
	size_t rank = (n * 99 + 99) / 100; /* nearest rank: ceil(0.99 n), 1-based */
	*p = m[rank ? rank - 1 : 0];
	free(m);
	/* each source pixel a scale x scale square */
	for (size_t y = 0; y < H; y++)
		for (size_t x = 0; x < W; x++)
			for (int c = 0; c < 3; c++) {
				float v = rgb[((y / scale) * w + x / scale) * 3 + (size_t)c];
				img[(y * W + x) * 3 + (size_t)c] = *p > 0 ? srgb8(fmin(1.0, tone_value(v) / *p)) : 0;
			}
	int rc = kf_png_write_rgb8(out, (uint32_t)W, (uint32_t)H, img, err);
	free(img);
	return rc;
}

/* libpng refuses images wider or taller than this by default (its user limits) */
enum { PNG_MAX_SIDE = 1000000 };

static int inspect_png(const char *in, const char *out, uint32_t scale)
{
	kf_error err = {0};
	unsigned char magic[8] = {0};
	FILE *f = fopen(in, "rb");
	if (!f) {
		kf_fail(&err, KF_ERR_IO, "%s: cannot open: %s", in, strerror(errno));
		return kc_report(&err);
	}
	size_t got = fread(magic, 1, sizeof magic, f);
	fclose(f);
	static const unsigned char exr_magic[4] = {0x76, 0x2f, 0x31, 0x01};
	static const unsigned char kvol_magic[8] = {0xAB, 'K', 'V', 'O', 'L', 0x0D, 0x0A, 0x1A};
	uint32_t w = 0, h = 0;
	float *rgb = NULL;
	const char *what;
	if (got >= 4 && memcmp(magic, exr_magic, 4) == 0) {
		float *rgba = NULL;
		if (kf_exr_read_rgba(in, &w, &h, &rgba, &err) != 0)
			return kc_report(&err);
		rgb = kf_mallocarray((size_t)w * h * 3 + 1, sizeof *rgb);
		if (!rgb) {
			free(rgba);
			kf_nomem(&err, "%s: a %ux%u image", in, w, h);
			return kc_report(&err);
		}
		for (size_t i = 0; i < (size_t)w * h; i++)
			memcpy(rgb + i * 3, rgba + i * 4, 3 * sizeof *rgb);
		free(rgba);
		what = "EXR R, G, B";
	} else if (got == 8 && memcmp(magic, kvol_magic, 8) == 0) {
		kf_volume v;
		if (kf_volume_load(in, &v, &err) != 0) {
			kf_volume_free(&v);
			return kc_report(&err);
		}
		const uint32_t *d = v.dims;
		uint64_t wide = (uint64_t)d[0] * d[2];
		if (wide > PNG_MAX_SIDE || d[1] > PNG_MAX_SIDE) {
			kf_fail(&err, KF_ERR_LIMIT, "%s: its z-slices side by side would be %llux%u pixels, over "
				"the %u a side a PNG writer takes", in, (unsigned long long)wide, d[1], PNG_MAX_SIDE);
			kf_volume_free(&v);
			return kc_report(&err);
		}
		w = (uint32_t)wide;
		h = d[1];
		rgb = kf_mallocarray((size_t)w * h * 3 + 1, sizeof *rgb);
		if (!rgb) {
			kf_volume_free(&v);
			kf_nomem(&err, "%s: a %ux%u image", in, w, h);
			return kc_report(&err);
		}
		/* as pipeline/volume/output.c lays out <volume>.band0.exr: voxel (i, j, k) at column
		 * k * nx + i, row ny - 1 - j (+y up) */
		for (uint32_t k = 0; k < d[2]; k++)
			for (uint32_t j = 0; j < d[1]; j++)
				for (uint32_t i = 0; i < d[0]; i++) {
					float s[16];
					kf_volume_decode_voxel(&v, ((size_t)k * d[1] + j) * d[0] + i, s);
					float *px = rgb + ((size_t)(h - 1 - j) * w + (size_t)k * d[0] + i) * 3;
					for (int c = 0; c < 3; c++)
						px[c] = (float)(s[c] * KF_SH_Y0);
				}
		kf_volume_free(&v);
		what = "band 0 x 0.282095 (mean bounce radiance), z-slices side by side";
	} else {
		kf_fail(&err, KF_ERR_SCHEMA, "%s: not an EXR image or a GI volume container (.kvol): "
			"--png draws only those (a .ktx2 holds the same textures as the .kvol beside it)", in);
		return kc_report(&err);
	}
	if ((uint64_t)w * scale > PNG_MAX_SIDE || (uint64_t)h * scale > PNG_MAX_SIDE) {
		free(rgb);
		kf_fail(&err, KF_ERR_LIMIT, "%s: a %ux%u image at --scale %u is over the %u pixels a side "
			"a PNG writer takes", in, w, h, scale, PNG_MAX_SIDE);
		return kc_report(&err);
	}
	double p = 0;
	int rc = write_tone_mapped(out, w, h, scale, rgb, &p, &err);
	free(rgb);
	if (rc != 0)
		return kc_report(&err);
	printf("png: %s, %ux%u pixels of %s", out, w, h, what);
	if (scale > 1)
		printf(", each %ux%u", scale, scale);
	printf("; tone map: 99th percentile of max(R, G, B) %.6g -> 1, sRGB\n", p);
	return KC_EXIT_OK;
}

int kc_cmd_inspect(int argc, char **argv)
{
	int files = 0;
	const char *png = NULL, *first = NULL;
	uint32_t scale = 0;
	for (int i = 1; i < argc; i++) {
		if (kc_is_help(argv[i])) {
			fputs(help, stdout);
			return KC_EXIT_OK;
		}
		if (strcmp(argv[i], "--scale") == 0) {
			char *end = NULL;
			unsigned long k = i + 1 < argc ? strtoul(argv[i + 1], &end, 10) : 0;
			if (i + 1 >= argc || !end || *end || end == argv[i + 1] || k < 1 || k > 64 ||
				argv[i + 1][0] == '-') {
				fprintf(stderr, "kiln inspect: --scale needs a whole number of pixels from 1 to 64\n");
				return KC_EXIT_USAGE;
			}
			scale = (uint32_t)k;
			i++;
			continue;
		}
		if (strcmp(argv[i], "--png") == 0) {
			if (i + 1 >= argc || png) {
				fprintf(stderr, "kiln inspect: %s\n", png ? "--png given twice" :
					"--png needs the path of the PNG to write");
				return KC_EXIT_USAGE;
			}
			png = argv[++i];
			continue;
		}
		if (argv[i][0] == '-') {
			fprintf(stderr, "kiln inspect: unknown option '%s'\n", argv[i]);
			return KC_EXIT_USAGE;
		}
		if (!first)
			first = argv[i];
		files++;
	}
	if (files == 0) {
		fputs(help, stderr);
		return KC_EXIT_USAGE;
	}
	if (scale && !png) {
		fprintf(stderr, "kiln inspect: --scale goes with --png\n");
		return KC_EXIT_USAGE;
	}
	if (png) {
		if (files != 1) {
			fprintf(stderr, "kiln inspect: --png draws one file, %d given\n", files);
			return KC_EXIT_USAGE;
		}
		return inspect_png(first, png, scale ? scale : 1);
	}
	int rc = KC_EXIT_OK;
	for (int i = 1; i < argc; i++) {
		kf_volume v;
		kf_error err = {0};
		if (kf_volume_load(argv[i], &v, &err) != 0) {
			rc = kc_report(&err);
			kf_volume_free(&v);
			continue;
		}
		struct stat st;
		long long fsize = stat(argv[i], &st) == 0 ? (long long)st.st_size : -1;
		size_t n = kf_volume_voxels(&v);
		size_t stored = 0;
		for (int c = 0; c < 4; c++)
			stored += kf_volume_texel_bytes(&v, c) * n;
		size_t as_float = n * 4 * 16;
		char key[65];
		for (int k = 0; k < 32; k++)
			snprintf(key + 2 * k, 3, "%02x", v.bake_key[k]);
		/* distinct texels read: cells of the shared base lattice overlap (allocated before
		 * anything of this file is printed) */
		uint8_t *seen = NULL;
		if (v.indirection && !(seen = kf_calloc(n + 1, 1))) {
			char what[1100];
			snprintf(what, sizeof what, "%s: texels read", argv[i]);
			rc = kc_nomem(what);
			kf_volume_free(&v);
			continue;
		}
		printf("file: %s\n", argv[i]);
		printf("volume: %s/%s\n", v.wad, v.name);
		printf("priority: %d\n", v.priority);
		char used[160];
		grid_spacing_text(&v, used, sizeof used);
		if (v.layout == 1)
			printf("grid: variable resolution (layout 1), atlas %ux%ux%u texels (%zu), voxel size %.4g m "
				"as authored (the finest spacing allowed); %s\n", v.dims[0], v.dims[1], v.dims[2], n,
				v.voxel_size, used);
		else
			printf("grid: %ux%ux%u voxels (%zu), %s\n", v.dims[0], v.dims[1], v.dims[2], n, used);
		printf("transform:");
		for (int k = 0; k < 16; k++)
			printf(" %.9g", v.transform.m[k]);
		printf("\n");
		printf("band 0: %s\n", v.band0 == KF_BAND0_HALF ? "RGBA half float" : "RGBA float32");
		printf("band 1: %s\n", v.band1 == KF_BAND1_UNORM8 ? "RGBA 8-bit UNORM, min/max scale and bias" : "RGBA float32");
		if (v.band1 == KF_BAND1_UNORM8)
			for (int c = 0; c < 3; c++)
				printf("  %s scale %.6g %.6g %.6g %.6g bias %.6g %.6g %.6g %.6g\n", coef_name[c + 1],
					v.scale[c][0], v.scale[c][1], v.scale[c][2], v.scale[c][3], v.bias[c][0], v.bias[c][1],
					v.bias[c][2], v.bias[c][3]);
		size_t cells = v.indirection ? (size_t)v.indirection_dims[0] * v.indirection_dims[1] *
			v.indirection_dims[2] : 0;
		if (v.indirection) {
			size_t blocks[4] = {0, 0, 0, 0}, claimed = 0;
			for (size_t c = 0; c < cells; c++) {
				uint32_t e = v.indirection[c], lg = e >> 30, k = (1u << lg) + 1;
				blocks[lg]++;
				for (uint32_t l = 0; l < k; l++)
					for (uint32_t j = 0; j < k; j++)
						for (uint32_t b = 0; b < k; b++) {
							size_t x = ((size_t)(((e >> 20) & 1023u) + l) * v.dims[1] +
								((e >> 10) & 1023u) + j) * v.dims[0] + (e & 1023u) + b;
							claimed += !seen[x];
							seen[x] = 1;
						}
			}
			free(seen);
			printf("indirection: %ux%ux%u cells (%zu), blocks 2^3 %zu, 3^3 %zu, 5^3 %zu, 9^3 %zu; "
				"atlas %ux%ux%u, %.1f%% unclaimed%s; ", v.indirection_dims[0], v.indirection_dims[1],
				v.indirection_dims[2], cells, blocks[0], blocks[1], blocks[2], blocks[3], v.dims[0],
				v.dims[1], v.dims[2], n ? 100.0 * (1.0 - (double)claimed / (double)n) : 0.0,
				v.block_scale_bias ? "; band-1 scale and bias per block" : "");
			if (v.inset != 0)
				printf("cells inset %.6g of a cell from the box's faces\n", (double)v.inset);
			else
				printf("cells spanning the box (voxel mapping 0)\n");
		}
		printf("key: %s\n", key);
		printf("file size: %lld bytes\n", fsize);
		printf("SH textures: %zu bytes stored, %zu as float32 (%.1f%%, saving %zu bytes)\n", stored, as_float,
			as_float ? 100.0 * (double)stored / (double)as_float : 0.0, as_float - stored);
		float lo[16], hi[16], s[16];
		for (int k = 0; k < 16; k++) {
			lo[k] = FLT_MAX;
			hi[k] = -FLT_MAX;
		}
		if (v.layout == 1 && v.indirection) {
			/* the block samples, each with its block's scale and bias */
			for (size_t c = 0; c < cells; c++) {
				uint32_t e = v.indirection[c], k = (1u << (e >> 30)) + 1;
				for (uint32_t l = 0; l < k; l++)
					for (uint32_t j = 0; j < k; j++)
						for (uint32_t b = 0; b < k; b++) {
							size_t x = ((size_t)(((e >> 20) & 1023u) + l) * v.dims[1] +
								((e >> 10) & 1023u) + j) * v.dims[0] + (e & 1023u) + b;
							kf_volume_decode_block_voxel(&v, (uint32_t)c, x, s);
							for (int q = 0; q < 16; q++) {
								if (s[q] < lo[q]) lo[q] = s[q];
								if (s[q] > hi[q]) hi[q] = s[q];
							}
						}
			}
		} else
		for (size_t x = 0; x < n; x++) {
			kf_volume_decode_voxel(&v, x, s);
			for (int k = 0; k < 16; k++) {
				if (s[k] < lo[k]) lo[k] = s[k];
				if (s[k] > hi[k]) hi[k] = s[k];
			}
		}
		printf("ranges (decoded, R G B A = bounce RGB, sky visibility):\n");
		for (int c = 0; c < 4; c++)
			printf("  %-11s R [%.6g, %.6g] G [%.6g, %.6g] B [%.6g, %.6g] A [%.6g, %.6g]\n", coef_name[c],
				lo[c * 4], hi[c * 4], lo[c * 4 + 1], hi[c * 4 + 1], lo[c * 4 + 2], hi[c * 4 + 2], lo[c * 4 + 3],
				hi[c * 4 + 3]);
		kf_volume_free(&v);
	}
	return rc;
}
