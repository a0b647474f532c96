/* scene.c - kf_scene_free: releases what kf_scene_load (gltf.cpp) allocated.
 *
 * Kept in C beside the C++ loader so that the ownership rules read in one short place. The
 * loader fills arrays with calloc and sets their counts as soon as they exist, so this also
 * frees a scene that a failed load left half built. */
#include <stdlib.h>
#include <string.h>

#include "formats/scene.h"

static void free_primitive(kf_primitive *p)
{
	free(p->positions);
	free(p->normals);
	free(p->uvs);
	free(p->colors);
	free(p->indices);
}

void kf_scene_free(kf_scene *scene)
{
	if (!scene)
		return;
	free(scene->path);
	for (uint32_t i = 0; i < scene->file_count; i++)
		free(scene->files[i]);
	free(scene->files);
	for (uint32_t i = 0; i < scene->opened_count; i++)
		free(scene->opened[i]);
	free(scene->opened);
	free(scene->opened_file);
	for (uint32_t i = 0; i < scene->ignored_count; i++)
		free(scene->ignored[i]);
	free(scene->ignored);
	for (uint32_t i = 0; i < scene->mesh_count; i++) {
		kf_mesh *m = &scene->meshes[i];
		for (uint32_t p = 0; p < m->primitive_count; p++)
			free_primitive(&m->primitives[p]);
		free(m->primitives);
		free(m->name);
	}
	free(scene->meshes);
	for (uint32_t i = 0; i < scene->material_count; i++)
		free(scene->materials[i].name);
	free(scene->materials);
	for (uint32_t i = 0; i < scene->image_count; i++) {
		free(scene->images[i].name);
		free(scene->images[i].rgba);
	}
	free(scene->images);
	for (uint32_t i = 0; i < scene->light_count; i++)
		free(scene->lights[i].name);
	free(scene->lights);
	for (uint32_t i = 0; i < scene->camera_count; i++)
		free(scene->cameras[i].name);
	free(scene->cameras);
	for (uint32_t i = 0; i < scene->node_count; i++) {
		kf_node *n = &scene->nodes[i];
		free(n->name);
		free(n->path);
		free(n->instances);
		free(n->kiln.ref);
		free(n->kiln.gi_volume_json);
		free(n->kiln.reflection_probe_json);
		free(n->kiln.fog_json);
		free(n->kiln.category);
	}
	free(scene->nodes);
	for (uint32_t i = 0; i < scene->warning_count; i++)
		free(scene->warnings[i]);
	free(scene->warnings);
	memset(scene, 0, sizeof *scene);
}
