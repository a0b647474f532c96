/* inspect.c - `kiln inspect FILE`: a GI volume container's header, sizes, savings and value
 * ranges, for a person checking what a bake produced. */
#include <float.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "cmd/cmd.h"
#include "formats/alloc.h"
#include "formats/compress.h"
#include "formats/volume.h"

static const char help[] =
	"usage: kiln inspect FILE.kvol...\n"
	"\n"
	"Reads GI volume containers (verifying every section's checksum) and prints for each:\n"
	"the volume and wad names, the box transform, priority, grid, storage formats, band-1\n"
	"scale and bias, the bake key, the file size, the bytes of the SH textures stored and as\n"
	"float32 (the savings of compression), and the min/max of every SH coefficient and\n"
	"channel over the voxels as decoded. Exits 4 when a file is missing or corrupt.\n";

static const char *coef_name[4] = {"L0 (band 0)", "L1 y", "L1 z", "L1 x"};

int kc_cmd_inspect(int argc, char **argv)
{
	int files = 0;
	for (int i = 1; i < argc; i++) {
		if (kc_is_help(argv[i])) {
			fputs(help, stdout);
			return KC_EXIT_OK;
		}
		if (argv[i][0] == '-') {
			fprintf(stderr, "kiln inspect: unknown option '%s'\n", argv[i]);
			return KC_EXIT_USAGE;
		}
		files++;
	}
	if (files == 0) {
		fputs(help, stderr);
		return KC_EXIT_USAGE;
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
		if (v.layout == 1)
			printf("grid: variable resolution (layout 1), atlas %ux%ux%u texels (%zu), voxel size %.4g m "
				"as authored (the finest spacing allowed)\n", v.dims[0], v.dims[1], v.dims[2], n,
				v.voxel_size);
		else
			printf("grid: %ux%ux%u voxels (%zu), voxel size %.4g m as authored\n", v.dims[0], v.dims[1],
				v.dims[2], n, v.voxel_size);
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
				"atlas %ux%ux%u, %.1f%% unclaimed%s\n", v.indirection_dims[0], v.indirection_dims[1],
				v.indirection_dims[2], cells, blocks[0], blocks[1], blocks[2], blocks[3], v.dims[0],
				v.dims[1], v.dims[2], n ? 100.0 * (1.0 - (double)claimed / (double)n) : 0.0,
				v.block_scale_bias ? "; band-1 scale and bias per block" : "");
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
