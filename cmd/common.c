/* common.c - option parsing, error reporting and world loading shared by the subcommands. */
#include <dirent.h>
#include <errno.h>
#include <sys/stat.h>
#include <unistd.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cmd/cmd.h"
#include "formats/alloc.h"
#include "pipeline/bake/surfel.h"
#include "pipeline/volume/estimate.h"
#include "pipeline/volume/varres.h"

int kc_exit_for(kf_error_id id)
{
	switch (id) {
	case KF_OK: return KC_EXIT_OK;
	case KF_ERR_SYNTAX: case KF_ERR_SCHEMA: case KF_ERR_MISSING: case KF_ERR_TRANSFORM:
	case KF_ERR_DUPLICATE: case KF_ERR_CYCLE: case KF_ERR_PATH:
	case KF_ERR_LIMIT: /* an input beyond a stated limit (an accessor of 2^28+ elements, 65536
	                      wads, ...) is invalid input; a bake's device limit fails its target */
		return KC_EXIT_INVALID;
	case KF_ERR_CANCELLED: return KC_EXIT_INTERRUPTED;
	case KF_ERR_LOCKED: return KC_EXIT_LOCKED;
	case KF_ERR_NOMEM: return KC_EXIT_NOMEM;
	case KF_ERR_IO: case KF_ERR_CORRUPT: case KF_ERR_VERSION: return KC_EXIT_IO;
	default: return KC_EXIT_FAILED;
	}
}

int kc_report(const kf_error *err)
{
	fprintf(stderr, "kiln: error: %s\n", err->msg);
	return kc_exit_for(err->id);
}

int kc_nomem(const char *what)
{
	kf_error err = {0};
	kf_nomem(&err, "%s", what);
	return kc_report(&err);
}

bool kc_is_help(const char *s)
{
	return strcmp(s, "-h") == 0 || strcmp(s, "--help") == 0;
}

bool kc_world_arg(int argc, char **argv, int *i, kc_world_args *wa, int *bad)
{
	const char *a = argv[*i];
	if (strcmp(a, "--root") == 0) {
		if (*i + 1 >= argc) {
			fprintf(stderr, "kiln: --root needs a directory\n");
			*bad = 1;
			return true;
		}
		wa->root = argv[++*i];
		return true;
	}
	if (strncmp(a, "--root=", 7) == 0) {
		wa->root = a + 7;
		return true;
	}
	if (strcmp(a, "--allow-outside-root") == 0) {
		wa->allow_outside_root = true;
		return true;
	}
	if (strcmp(a, "--max-instances") == 0) {
		char *end = NULL;
		unsigned long long v = *i + 1 < argc ? strtoull(argv[*i + 1], &end, 10) : 0;
		if (*i + 1 >= argc || !end || *end || v == 0 || argv[*i + 1][0] == '-') {
			fprintf(stderr, "kiln: --max-instances needs a positive count%s%s\n",
				*i + 1 < argc ? ", got " : "", *i + 1 < argc ? argv[*i + 1] : "");
			*bad = 1;
			if (*i + 1 < argc)
				++*i;
			return true;
		}
		wa->max_instances = v;
		++*i;
		return true;
	}
	return false;
}

int kc_load_world(const kc_world_args *wa, kp_world *w)
{
	kf_error err = {0};
	kp_world_options opt = {.root = wa->root, .allow_outside_root = wa->allow_outside_root,
		.max_instances = wa->max_instances, .flat_cache = wa->flat_cache, .flat_salt = wa->flat_salt,
		.scene_cache = wa->scene_cache,
		.defer_wads = wa->defer_wads, .defer_fps = wa->defer_fps, .defer_count = wa->defer_count};
	if (kp_world_load((const char *const *)wa->wads, (uint32_t)wa->wad_count, &opt, w, &err) != 0) {
		int rc = kc_report(&err);
		kp_world_free(w);
		return rc;
	}
	for (uint32_t i = 0; i < w->warning_count; i++)
		fprintf(stderr, "kiln: warning: %s\n", w->warnings[i]);
	/* a top-level wad that bakes nothing says so: a stacked wad may hold only geometry for
	 * the wad it lives in, which then has the volumes */
	bool *bakes = kf_calloc((size_t)w->wad_count + 1, sizeof *bakes);
	if (!bakes) {
		kp_world_free(w);
		return kc_nomem("the wads' volumes");
	}
	for (uint32_t k = 0; k < w->volume_count; k++) {
		int32_t p = w->volumes[k].wad;
		for (uint32_t d = 0; w->wads[p].parent >= 0 && d <= KP_MAX_WAD_DEPTH; d++)
			p = w->wads[p].parent;
		bakes[p] = true;
	}
	for (uint32_t i = 0; i < w->wad_count; i++) {
		const kf_manifest *m = w->files[w->wads[i].file].manifest;
		if (w->wads[i].parent < 0 && !bakes[i])
			fprintf(stderr, "kiln: note: wad '%s' (%s) has no GI volumes%s; nothing to bake\n",
				w->wads[i].name, w->files[w->wads[i].file].path,
				m && m->wad_count ? ", nor have its stacked wads" : "");
	}
	free(bakes);
	return 0;
}

/* One volume's estimates, for kiln check --verbose. */
static void print_estimate(const kp_world *w, uint32_t vi, const kp_volume_estimate *e)
{
	const kp_volume *v = &w->volumes[vi];
	char id[600];
	kc_volume_id(w, vi, id, sizeof id);
	if (v->loc.line > 0)
		printf("volume %s (%s:%d:%d)\n", id, v->loc.path, v->loc.line, v->loc.col);
	else
		printf("volume %s (%s)\n", id, v->loc.path ? v->loc.path : w->files[v->file].path);
	if (e->variable) {
		printf("  grid: variable resolution, %ux%ux%u indirection cells of %g x %g x %g m "
			"(indirection_cell %g m, max_block %u; memory_budget %llu bytes, %u bytes a voxel)\n",
			e->cells[0], e->cells[1], e->cells[2], e->cell_len[0], e->cell_len[1], e->cell_len[2],
			e->cell_size, v->def.max_block, (unsigned long long)v->def.memory_budget,
			e->bytes_per_voxel);
		printf("  cells: %llu (limit %u)\n", (unsigned long long)e->cell_count, KP_VARRES_MAX_CELLS);
		printf("  samples: at most %llu (the atlas texels memory_budget holds)\n",
			(unsigned long long)e->samples);
	} else {
		char coarse[200] = "";
		if (e->spacing > v->def.voxel_size)
			snprintf(coarse, sizeof coarse, " coarsened to %g m", e->spacing);
		printf("  grid: %ux%ux%u voxels of %g x %g x %g m (voxel_size %g m%s; memory_budget %llu "
			"bytes, %u bytes a voxel)\n", e->dims[0], e->dims[1], e->dims[2], e->voxel[0],
			e->voxel[1], e->voxel[2], v->def.voxel_size, coarse,
			(unsigned long long)v->def.memory_budget, e->bytes_per_voxel);
		printf("  samples: %llu\n", (unsigned long long)e->samples);
	}
	printf("  surfels: about %.0f (%.6g m^2 of surface in the region at surfel_spacing %g m, %llu "
		"triangles; limit %u)\n", e->surfels, e->surface, e->surfel_spacing,
		(unsigned long long)e->tris, KP_MAX_SURFELS);
	printf("  memory: about %llu bytes (SH textures %llu, samples %llu, surfels %llu, triangles "
		"%llu, links %llu)\n", (unsigned long long)e->memory, (unsigned long long)e->mem_textures,
		(unsigned long long)e->mem_samples, (unsigned long long)e->mem_surfels,
		(unsigned long long)e->mem_tris, (unsigned long long)e->mem_links);
	printf("  res.png: %s%llux%llu pixels, %llu bytes (limit %llu bytes, %u pixels a side)\n",
		e->variable ? "at most " : "", (unsigned long long)e->png_w, (unsigned long long)e->png_h,
		(unsigned long long)e->png_bytes, (unsigned long long)KP_MAX_DEBUG_IMAGE_BYTES,
		KP_MAX_PNG_SIDE);
	if (e->variable)
		printf("  band0.exr, skyvis.exr: at most %llu bytes each (the atlas; limit %llu bytes)\n",
			(unsigned long long)e->exr_bytes, (unsigned long long)KP_MAX_DEBUG_IMAGE_BYTES);
	else
		printf("  band0.exr, skyvis.exr: %llux%llu pixels, %llu bytes each (limit %llu bytes)\n",
			(unsigned long long)e->exr_w, (unsigned long long)e->exr_h,
			(unsigned long long)e->exr_bytes, (unsigned long long)KP_MAX_DEBUG_IMAGE_BYTES);
}

int kc_check_volume_limits(const kp_world *w, bool verbose)
{
	if (w->volume_count == 0)
		return KC_EXIT_OK;
	kf_error err = {0};
	kp_index ix;
	if (kp_index_build(w, &ix, &err) != 0) {
		kp_index_free(&ix);
		return kc_report(&err);
	}
	int rc = KC_EXIT_OK;
	for (uint32_t vi = 0; vi < w->volume_count; vi++) {
		kp_volume_estimate e;
		memset(&err, 0, sizeof err);
		if (kp_volume_estimate_of(w, &ix, vi, &e, &err) != 0) {
			int r = kc_report(&err);
			if (r == KC_EXIT_NOMEM) {
				rc = r;
				break;
			}
			if (rc == KC_EXIT_OK)
				rc = r;
			continue;
		}
		if (verbose)
			print_estimate(w, vi, &e);
		for (int l = 0; l < KP_LIMIT_COUNT; l++)
			if (kp_volume_check_limit(w, vi, &e, (kp_volume_limit)l, &err) != 0) {
				kc_report(&err);
				if (rc == KC_EXIT_OK)
					rc = KC_EXIT_INVALID;
			}
	}
	if (verbose)
		fflush(stdout);
	kp_index_free(&ix);
	return rc;
}

void kc_volume_id(const kp_world *w, uint32_t vi, char *out, size_t n)
{
	snprintf(out, n, "%s/%s", w->wads[w->volumes[vi].wad].name, w->volumes[vi].name);
}

int kc_parse_world_args(int argc, char **argv, int first, const char *cmd, const char *help,
	kc_world_args *wa, int (*extra)(void *user, int argc, char **argv, int i), void *user)
{
	memset(wa, 0, sizeof *wa);
	wa->wads = kf_calloc((size_t)argc + 1, sizeof *wa->wads);
	if (!wa->wads)
		return kc_nomem("command line");
	int bad = 0;
	for (int i = first; i < argc; i++) {
		if (kc_is_help(argv[i])) {
			fputs(help, stdout);
			return -1;
		}
		if (kc_world_arg(argc, argv, &i, wa, &bad))
			continue;
		int used = extra ? extra(user, argc, argv, i) : 0;
		if (used < 0) {
			bad = 1;
			continue;
		}
		if (used > 0) {
			i += used - 1;
			continue;
		}
		if (argv[i][0] == '-') {
			fprintf(stderr, "kiln %s: unknown option '%s' (kiln %s --help)\n", cmd, argv[i], cmd);
			bad = 1;
			continue;
		}
		wa->wads[wa->wad_count++] = argv[i];
	}
	if (!bad && wa->wad_count == 0) {
		fprintf(stderr, "kiln %s: name at least one wad manifest (kiln %s --help)\n", cmd, cmd);
		bad = 1;
	}
	return bad ? KC_EXIT_USAGE : 0;
}

int kc_remove_tree(const char *path)
{
	struct stat st;
	if (lstat(path, &st) != 0)
		return errno == ENOENT ? 0 : -1;
	if (S_ISDIR(st.st_mode)) {
		DIR *d = opendir(path);
		if (!d)
			return -1;
		struct dirent *de;
		int rc = 0;
		while ((de = readdir(d)) != NULL) {
			if (strcmp(de->d_name, ".") == 0 || strcmp(de->d_name, "..") == 0)
				continue;
			char p[4096];
			snprintf(p, sizeof p, "%s/%s", path, de->d_name);
			if (kc_remove_tree(p) != 0)
				rc = -1;
		}
		closedir(d);
		if (rc == 0 && rmdir(path) != 0)
			rc = -1;
		return rc;
	}
	return unlink(path);
}

int kc_cmp_float(const void *a, const void *b)
{
	float x = *(const float *)a, y = *(const float *)b;
	return (x > y) - (x < y);
}
