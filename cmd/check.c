/* check.c - `kiln check`: load, validate and flatten; print a summary. */
#include <stdlib.h>
#include <string.h>

#include "cmd/cmd.h"

static const char help[] =
	"usage: kiln check [--root DIR] [--allow-outside-root] [--max-instances N] WAD...\n"
	"\n"
	"Loads the wad manifests, their layers, refnodes and stacked wads, validates everything and\n"
	"flattens prefab instancing. Prints a summary to stdout; errors (file:line:col) to stderr.\n"
	"Exits 0 only when everything is valid, 3 when the input is invalid.\n"
	"\n"
	"  --root DIR             project root (default: nearest ancestor holding kiln.project,\n"
	"                         else the first manifest's directory)\n"
	"  --allow-outside-root   let paths leave the project root\n"
	"  --max-instances N      mesh instances the flattened world may hold (default 10000000,\n"
	"                         about 1.1 GB); past it the load fails naming the wad\n";

int kc_cmd_check(int argc, char **argv)
{
	kc_world_args wa;
	int rc = kc_parse_world_args(argc, argv, 1, "check", help, &wa, NULL, NULL);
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
	kp_world_free(&w);
	return KC_EXIT_OK;
}
