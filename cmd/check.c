/* check.c - `kiln check`: load, validate and flatten; print a summary. */
#include <stdlib.h>
#include <string.h>

#include "cmd/cmd.h"
#include "formats/alloc.h"

static const char help[] =
	"usage: kiln check [--root DIR] [--allow-outside-root] [--max-instances N]\n"
	"                  [-v | --verbose] WAD...\n"
	"\n"
	"Loads the wad manifests, their layers, refnodes and stacked wads, validates everything and\n"
	"flattens prefab instancing. Prints a summary to stdout; errors (file:line:col) to stderr.\n"
	"Estimates every GI volume's bake as the bake will see it (grid, samples, surfels,\n"
	"indirection cells, memory, debug images) and refuses one over a limit (README, \"Limits\"),\n"
	"naming it, the estimate, the limit and the setting that would allow it.\n"
	"Exits 0 only when everything is valid, 3 when the input is invalid.\n"
	"\n"
	"  --root DIR             project root (default: nearest ancestor holding kiln.project,\n"
	"                         else the first manifest's directory)\n"
	"  --allow-outside-root   let paths leave the project root\n"
	"  --max-instances N      mesh instances the flattened world may hold (default 10000000,\n"
	"                         about 1.1 GB); past it the load fails naming the wad\n"
	"  -v, --verbose          also print each volume's estimates: grid dims and the voxel size\n"
	"                         used, samples, surfels, indirection cells, memory, debug images\n";

static int check_opt(void *user, int argc, char **argv, int i)
{
	(void)argc;
	if (strcmp(argv[i], "--verbose") == 0 || strcmp(argv[i], "-v") == 0) {
		*(bool *)user = true;
		return 1;
	}
	return 0;
}

static int cmp_str(const void *a, const void *b)
{
	return strcmp(*(const char *const *)a, *(const char *const *)b);
}

/* --verbose: the extensions the scenes use that cannot change a diffuse bake (not warned:
 * kf_scene.ignored), once each, with how many files use it. */
static void print_ignored_extensions(const kp_world *w)
{
	size_t n = 0;
	for (uint32_t i = 0; i < w->file_count; i++)
		if (w->files[i].scene)
			n += w->files[i].scene->ignored_count;
	const char **all = n ? kf_mallocarray(n, sizeof *all) : NULL;
	if (!all) {
		if (n)
			fputs("ignored extensions: (out of memory listing them)\n", stdout);
		return;
	}
	size_t k = 0;
	for (uint32_t i = 0; i < w->file_count; i++)
		for (uint32_t e = 0; w->files[i].scene && e < w->files[i].scene->ignored_count; e++)
			all[k++] = w->files[i].scene->ignored[e];
	qsort(all, n, sizeof *all, cmp_str);
	fputs("ignored extensions (no effect on a diffuse bake):", stdout);
	for (size_t i = 0; i < n;) {
		size_t j = i;
		while (j < n && strcmp(all[j], all[i]) == 0)
			j++;
		printf("%s %s (%zu file%s)", i ? "," : "", all[i], j - i, j - i == 1 ? "" : "s");
		i = j;
	}
	fputc('\n', stdout);
	free(all);
}

int kc_cmd_check(int argc, char **argv)
{
	kc_world_args wa;
	bool verbose = false;
	int rc = kc_parse_world_args(argc, argv, 1, "check", help, &wa, check_opt, &verbose);
	if (rc) {
		free(wa.wads);
		return rc < 0 ? KC_EXIT_OK : rc;
	}
	kp_world w;
	rc = kc_load_world(&wa, &w);
	free(wa.wads);
	if (rc)
		return rc;
	uint32_t layers = 0, scenes = 0, manifests = 0;
	for (uint32_t i = 0; i < w.edge_count; i++)
		layers += w.edges[i].kind == KP_EDGE_LAYER;
	for (uint32_t i = 0; i < w.file_count; i++) {
		scenes += w.files[i].kind == KP_FILE_SCENE;
		manifests += w.files[i].kind == KP_FILE_MANIFEST;
	}
	printf("root: %s\n", w.root);
	printf("wads: %u (", w.wad_count);
	for (uint32_t i = 0; i < w.wad_count; i++)
		printf("%s%s", i ? ", " : "", w.wads[i].name);
	printf(")\n");
	printf("manifests: %u\n", manifests);
	printf("layers: %u\n", layers);
	printf("scene files: %u\n", scenes);
	printf("unique meshes: %u\n", w.mesh_count);
	printf("instances: %llu\n", (unsigned long long)w.instance_count);
	printf("triangles: %llu\n", (unsigned long long)w.triangle_count);
	printf("lights: %u\n", w.light_count);
	printf("volumes: %u\n", w.volume_count);
	printf("warnings: %u\n", w.warning_count);
	if (verbose)
		print_ignored_extensions(&w);
	fflush(stdout);
	/* what each volume's bake will take, refused here rather than minutes into the bake */
	rc = kc_check_volume_limits(&w, verbose);
	kp_world_free(&w);
	return rc;
}
