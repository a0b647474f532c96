/* test_scenecache.c - scene summaries (pipeline/world/scenecache.h): a world loaded from them is
 * the world loaded from the files, field by field and triangle by triangle; an edit of a scene
 * or of a side file only it reads, a damaged entry or a file changed too recently is a miss;
 * a scene changed after the plan is refused when a bake asks for its triangles.
 *
 * The oracle is the same world loaded without the cache (kp_world_load reading every file). */
#include "test.h"

#include <time.h>

#include "formats/alloc.h"
#include "pipeline/bake/gather.h"
#include "pipeline/world/index.h"
#include "pipeline/world/world.h"
#include "world_fixture.h"

#define SETTLE_NS 20000000ll /* KP_SCENE_SETTLE_MIN_NS */

static void pause_past_settle(void)
{
	struct timespec t = {0, 2 * SETTLE_NS + 10000000};
	nanosleep(&t, NULL);
}

static int load(const char *manifest, const char *cache, kp_world *w, kf_error *err)
{
	const char *m[1] = {manifest};
	kp_world_options o = {.scene_cache = cache, .scene_settle_ns = cache ? SETTLE_NS : 0,
		.flat_salt = {{7, 7, 7}}};
	return kp_world_load(m, 1, &o, w, err);
}

static uint32_t summaries(const kp_world *w)
{
	uint32_t n = 0;
	for (uint32_t i = 0; i < w->file_count; i++)
		n += w->files[i].summary;
	return n;
}

static uint32_t scene_files(const kp_world *w)
{
	uint32_t n = 0;
	for (uint32_t i = 0; i < w->file_count; i++)
		n += w->files[i].kind == KP_FILE_SCENE;
	return n;
}

static uint32_t entries(const char *dir)
{
	char cmd[4200];
	snprintf(cmd, sizeof cmd, "ls -A '%s' 2>/dev/null | wc -l", dir);
	FILE *p = popen(cmd, "r");
	unsigned n = 0;
	REQUIRE(p && fscanf(p, "%u", &n) == 1);
	pclose(p);
	return n;
}

static bool str_eq(const char *a, const char *b)
{
	return (!a && !b) || (a && b && strcmp(a, b) == 0);
}

/* Every field flattening reads of two loads of one scene. */
static void check_scene_same(const char *what, const kf_scene *a, const kf_scene *b)
{
	CHECKF(a->mesh_count == b->mesh_count && a->node_count == b->node_count &&
		a->light_count == b->light_count && a->camera_count == b->camera_count &&
		a->warning_count == b->warning_count && a->ignored_count == b->ignored_count &&
		a->file_count == b->file_count, "%s: counts differ", what);
	for (uint32_t i = 0; i < a->mesh_count && i < b->mesh_count; i++)
		CHECKF(str_eq(a->meshes[i].name, b->meshes[i].name) &&
			memcmp(&a->meshes[i].bounds, &b->meshes[i].bounds, sizeof a->meshes[i].bounds) == 0,
			"%s: mesh %u", what, i);
	for (uint32_t i = 0; i < a->node_count && i < b->node_count; i++) {
		const kf_node *x = &a->nodes[i], *y = &b->nodes[i];
		bool same = str_eq(x->name, y->name) && str_eq(x->path, y->path) && x->parent == y->parent &&
			memcmp(x->local.m, y->local.m, sizeof x->local.m) == 0 && x->mesh == y->mesh &&
			x->light == y->light && x->camera == y->camera && x->instance_count == y->instance_count &&
			str_eq(x->kiln.ref, y->kiln.ref) && str_eq(x->kiln.gi_volume_json, y->kiln.gi_volume_json) &&
			str_eq(x->kiln.reflection_probe_json, y->kiln.reflection_probe_json) &&
			str_eq(x->kiln.fog_json, y->kiln.fog_json) &&
			str_eq(x->kiln.category, y->kiln.category) && x->hidden == y->hidden &&
			x->kiln.exclude_from_bake == y->kiln.exclude_from_bake && x->kiln.two_sided == y->kiln.two_sided &&
			x->kiln.bake_only == y->kiln.bake_only && x->kiln.do_not_bake == y->kiln.do_not_bake &&
			x->kiln.has_exclude_from_bake == y->kiln.has_exclude_from_bake &&
			x->kiln.has_two_sided == y->kiln.has_two_sided && x->kiln.has_bake_only == y->kiln.has_bake_only &&
			x->kiln.has_do_not_bake == y->kiln.has_do_not_bake;
		for (uint32_t k = 0; same && k < x->instance_count; k++)
			same = memcmp(x->instances[k].m, y->instances[k].m, sizeof x->instances[k].m) == 0;
		CHECKF(same, "%s: node %u (%s)", what, i, x->path);
	}
	for (uint32_t i = 0; i < a->light_count && i < b->light_count; i++) {
		const kf_light *x = &a->lights[i], *y = &b->lights[i];
		CHECKF(str_eq(x->name, y->name) && x->type == y->type && memcmp(x->color, y->color, sizeof x->color) == 0 &&
			x->intensity == y->intensity && x->range == y->range && x->inner_cone == y->inner_cone &&
			x->outer_cone == y->outer_cone, "%s: light %u", what, i);
	}
	for (uint32_t i = 0; i < a->camera_count && i < b->camera_count; i++)
		CHECKF(str_eq(a->cameras[i].name, b->cameras[i].name) && a->cameras[i].perspective == b->cameras[i].perspective &&
			a->cameras[i].yfov == b->cameras[i].yfov && a->cameras[i].aspect == b->cameras[i].aspect,
			"%s: camera %u", what, i);
	for (uint32_t i = 0; i < a->warning_count && i < b->warning_count; i++)
		CHECKF(str_eq(a->warnings[i], b->warnings[i]), "%s: warning %u", what, i);
	for (uint32_t i = 0; i < a->ignored_count && i < b->ignored_count; i++)
		CHECKF(str_eq(a->ignored[i], b->ignored[i]), "%s: ignored %u", what, i);
	for (uint32_t i = 0; i < a->file_count && i < b->file_count; i++)
		CHECKF(str_eq(a->files[i], b->files[i]), "%s: file %u", what, i);
}

/* The flattened worlds a (read from the files) and b are the same, and so is what every
 * volume's bake gathers from them. */
static void check_world_same(const kp_world *a, const kp_world *b)
{
	REQUIRE(a->file_count == b->file_count);
	for (uint32_t i = 0; i < a->file_count; i++) {
		const kp_file *x = &a->files[i], *y = &b->files[i];
		CHECKF(strcmp(x->path, y->path) == 0 && x->kind == y->kind && kp_hash_eq(&x->hash, &y->hash),
			"file %s", x->path);
		if (x->kind != KP_FILE_SCENE)
			continue;
		check_scene_same(x->path, x->scene, y->scene);
		for (uint32_t m = 0; m < x->scene->mesh_count && m < y->scene->mesh_count; m++)
			CHECKF(kp_hash_eq(&x->mesh_hashes[m], &y->mesh_hashes[m]) && x->mesh_tris[m] == y->mesh_tris[m],
				"%s: mesh %u's hash", x->path, m);
	}
	CHECK(a->warning_count == b->warning_count);
	for (uint32_t i = 0; i < a->warning_count && i < b->warning_count; i++)
		CHECKF(strcmp(a->warnings[i], b->warnings[i]) == 0, "warning %u: %s / %s", i, a->warnings[i], b->warnings[i]);
	REQUIRE(a->mesh_count == b->mesh_count && a->instance_count == b->instance_count &&
		a->light_count == b->light_count && a->volume_count == b->volume_count &&
		a->chain_count == b->chain_count && a->edge_count == b->edge_count);
	for (uint32_t i = 0; i < a->mesh_count; i++)
		CHECKF(a->meshes[i].file == b->meshes[i].file && a->meshes[i].mesh == b->meshes[i].mesh &&
			kp_hash_eq(&a->meshes[i].hash, &b->meshes[i].hash) && a->meshes[i].tri_count == b->meshes[i].tri_count &&
			memcmp(&a->meshes[i].bounds, &b->meshes[i].bounds, sizeof a->meshes[i].bounds) == 0, "mesh %u", i);
	bool inst_same = true;
	for (uint64_t i = 0; i < a->instance_count; i++)
		inst_same = inst_same && memcmp(a->instances[i].xf, b->instances[i].xf, sizeof a->instances[i].xf) == 0 &&
			a->instances[i].mesh == b->instances[i].mesh && a->instances[i].flags == b->instances[i].flags &&
			a->instances[i].chain == b->instances[i].chain;
	CHECKF(inst_same, "the %llu instances", (unsigned long long)a->instance_count);
	for (uint32_t i = 0; i < a->light_count; i++)
		CHECKF(strcmp(a->lights[i].name, b->lights[i].name) == 0 && kp_hash_eq(&a->lights[i].hash, &b->lights[i].hash) &&
			str_eq(a->lights[i].category, b->lights[i].category), "light %s", a->lights[i].name);
	REQUIRE(a->probe_count == b->probe_count);
	for (uint32_t i = 0; i < a->probe_count; i++)
		CHECKF(strcmp(a->probes[i].name, b->probes[i].name) == 0 && a->probes[i].volume == b->probes[i].volume &&
			memcmp(&a->probes[i].world, &b->probes[i].world, sizeof a->probes[i].world) == 0 &&
			a->probes[i].def.resolution == b->probes[i].def.resolution && a->probes[i].def.box == b->probes[i].def.box &&
			a->probes[i].def.desaturate == b->probes[i].def.desaturate &&
			a->probes[i].def.directionality == b->probes[i].def.directionality, "probe %s", a->probes[i].name);
	for (uint32_t i = 0; i < a->volume_count; i++)
		CHECKF(strcmp(a->volumes[i].name, b->volumes[i].name) == 0 &&
			memcmp(&a->volumes[i].def.transform, &b->volumes[i].def.transform, sizeof a->volumes[i].def.transform) == 0,
			"volume %s", a->volumes[i].name);
	kp_index ia, ib;
	kf_error err = {0};
	REQUIRE(kp_index_build(a, &ia, &err) == 0 && kp_index_build(b, &ib, &err) == 0);
	for (uint32_t v = 0; v < a->volume_count; v++) {
		kp_bake_scene sa, sb;
		REQUIRE(kp_gather_scene(a, &ia, v, &sa, &err) == 0);
		int rc = kp_gather_scene(b, &ib, v, &sb, &err);
		CHECKF(rc == 0, "volume %s: %s", a->volumes[v].name, err.msg);
		if (rc != 0) {
			kp_bake_scene_free(&sa);
			continue;
		}
		CHECKF(sa.tri_count > 0 && sa.tri_count == sb.tri_count &&
			memcmp(sa.tris, sb.tris, sizeof *sa.tris * sa.tri_count) == 0 &&
			sa.material_count == sb.material_count && sa.light_count == sb.light_count,
			"volume %s: %u / %u triangles", a->volumes[v].name, sa.tri_count, sb.tri_count);
		for (uint32_t m = 0; m < sa.material_count && m < sb.material_count; m++) {
			const kp_bake_material *x = &sa.materials[m], *y = &sb.materials[m];
			bool same = memcmp(x->base_color, y->base_color, sizeof x->base_color) == 0 &&
				memcmp(x->emissive, y->emissive, sizeof x->emissive) == 0 &&
				!x->base_texture == !y->base_texture && !x->emissive_texture == !y->emissive_texture;
			if (same && x->base_texture)
				same = x->base_texture->width == y->base_texture->width &&
					x->base_texture->height == y->base_texture->height &&
					memcmp(x->base_texture->rgba, y->base_texture->rgba,
						(size_t)x->base_texture->width * x->base_texture->height * 4) == 0;
			CHECKF(same, "volume %s: material %u", a->volumes[v].name, m);
		}
		kp_bake_scene_free(&sa);
		kp_bake_scene_free(&sb);
	}
	kp_index_free(&ia);
	kp_index_free(&ib);
}

/* The sample world (Blender's exports, textures in PNG side files): summaries written by a
 * first load, a second load takes every scene from them and is the same world. */
static void test_sample_world(void)
{
	const char *src = getenv("KILN_SOURCE_DIR");
	char manifest[4096];
	snprintf(manifest, sizeof manifest, "%s/manifests/forest/forest.wad.json", src ? src : "..");
	const char *cache = fx_tmpdir();
	kp_world a, b1, b2;
	kf_error err = {0};
	REQUIRE(load(manifest, NULL, &a, &err) == 0);
	REQUIRE(load(manifest, cache, &b1, &err) == 0);
	CHECK(summaries(&b1) == 0);
	REQUIRE(kp_world_scene_cache_save(&b1, &err) == 0);
	uint32_t scenes = scene_files(&a);
	CHECKF(scenes >= 5 && entries(cache) == scenes, "%u entries for %u scenes", entries(cache), scenes);
	REQUIRE(load(manifest, cache, &b2, &err) == 0);
	CHECKF(summaries(&b2) == scenes, "%u of %u scenes summarised", summaries(&b2), scenes);
	bool side = false;
	for (uint32_t i = 0; i < b2.file_count; i++)
		side = side || (b2.files[i].summary && b2.files[i].scene->file_count > 0);
	CHECK(side); /* a scene with textures in files of their own was summarised */
	check_world_same(&a, &b2);
	/* the triangles came from the files, read when the gather asked */
	uint32_t read = 0;
	for (uint32_t i = 0; i < b2.file_count; i++)
		read += b2.files[i].data != NULL;
	CHECK(read > 0);
	/* a save with nothing new read writes nothing and keeps the entries */
	REQUIRE(kp_world_scene_cache_save(&b2, &err) == 0);
	CHECK(entries(cache) == scenes);
	kp_world_free(&a);
	kp_world_free(&b1);
	kp_world_free(&b2);
}

/* A quad (two triangles) whose positions and indices live in dir/art.bin, listed either way
 * round; a light, a spot, a camera, kiln extras, GPU instances and a skipped primitive (a
 * warning) in art.gltf, which stays byte for byte the same either way. */
static void write_bin(const char *dir, const char *name, bool reversed, float shift)
{
	uint8_t bin[84];
	float pos[12] = {0, 0, 0, 1, 0, 0, 1, 0, 1, 0, 0, 1};
	uint16_t idx[6] = {0, 1, 2, 0, 2, 3}, rev[6] = {0, 2, 3, 0, 1, 2};
	float inst[6] = {0, 0, 0, 2 + shift, 0, 0};
	memcpy(bin, pos, 48);
	memcpy(bin + 48, reversed ? rev : idx, 12);
	memcpy(bin + 60, inst, 24);
	FILE *f = fopen(fx_path(dir, name), "r+b");
	if (!f)
		f = fopen(fx_path(dir, name), "wb");
	REQUIRE(f && fwrite(bin, 1, sizeof bin, f) == sizeof bin && fclose(f) == 0); /* in place */
}

static void write_art_bin(const char *dir, bool reversed)
{
	write_bin(dir, "art.bin", reversed, 0);
}

/* art.gltf reads its triangles from art.bin and its GPU instances from art2.bin (a copy). */
static void write_art(const char *dir)
{
	write_art_bin(dir, false);
	write_bin(dir, "art2.bin", false, 0);
	fx_write(dir, "art.gltf",
		"{\"asset\":{\"version\":\"2.0\"},\n"
		"\"extensionsUsed\":[\"KHR_lights_punctual\",\"EXT_mesh_gpu_instancing\",\"KHR_materials_ior\"],\n"
		"\"extensions\":{\"KHR_lights_punctual\":{\"lights\":["
		"{\"type\":\"point\",\"name\":\"bulb\",\"color\":[1,0.5,0.25],\"intensity\":20},"
		"{\"type\":\"spot\",\"name\":\"cone\",\"intensity\":5,\"range\":12,"
		"\"spot\":{\"innerConeAngle\":0.2,\"outerConeAngle\":0.6}}]}},\n"
		"\"buffers\":[{\"byteLength\":84,\"uri\":\"art.bin\"},{\"byteLength\":84,\"uri\":\"art2.bin\"}],\n"
		"\"bufferViews\":[{\"buffer\":0,\"byteOffset\":0,\"byteLength\":48},"
		"{\"buffer\":0,\"byteOffset\":48,\"byteLength\":12},{\"buffer\":1,\"byteOffset\":60,\"byteLength\":24}],\n"
		"\"accessors\":["
		"{\"bufferView\":0,\"componentType\":5126,\"count\":4,\"type\":\"VEC3\",\"min\":[0,0,0],\"max\":[1,0,1]},"
		"{\"bufferView\":1,\"componentType\":5123,\"count\":6,\"type\":\"SCALAR\"},"
		"{\"bufferView\":2,\"componentType\":5126,\"count\":2,\"type\":\"VEC3\"}],\n"
		"\"materials\":[{\"name\":\"m\",\"pbrMetallicRoughness\":{\"baseColorFactor\":[0.5,0.25,1,1]},"
		"\"doubleSided\":true,\"extensions\":{\"KHR_materials_ior\":{\"ior\":1.4}}}],\n"
		"\"meshes\":[{\"name\":\"floor\",\"primitives\":[{\"attributes\":{\"POSITION\":0},\"indices\":1,\"material\":0},"
		"{\"attributes\":{\"POSITION\":0},\"mode\":0}]}],\n"
		"\"cameras\":[{\"name\":\"shot\",\"type\":\"perspective\",\"perspective\":{\"yfov\":1,\"znear\":0.1}}],\n"
		"\"nodes\":["
		"{\"name\":\"world\",\"children\":[1,2,3,4,5,6],\"translation\":[0,0.5,0]},"
		"{\"name\":\"lamp\",\"translation\":[1,2,0.5],\"extensions\":{\"KHR_lights_punctual\":{\"light\":0}},"
		"\"extras\":{\"kiln\":{\"category\":\"fill\"}}},"
		"{\"name\":\"cone\",\"rotation\":[0.5,0,0,0.8660254],\"extensions\":{\"KHR_lights_punctual\":{\"light\":1}},"
		"\"extras\":{\"kiln\":{\"reflection_probe\":{\"resolution\":8,\"box\":true}}}},"
		"{\"name\":\"floor\",\"mesh\":0,\"extras\":{\"kiln\":{\"two_sided\":true,\"bake_only\":false}}},"
		"{\"name\":\"room\",\"scale\":[2,1,2],\"extras\":{\"kiln\":{\"gi_volume\":{\"priority\":2,\"voxel_size\":0.5},"
		"\"fog\":{\"density\":0.25,\"falloff_height\":2}}}},"
		"{\"camera\":0,\"translation\":[0,1,5]},"
		"{\"name\":\"tiles\",\"mesh\":0,\"translation\":[0,0,2],"
		"\"extensions\":{\"EXT_mesh_gpu_instancing\":{\"attributes\":{\"TRANSLATION\":2}}}}],\n"
		"\"scene\":0,\"scenes\":[{\"nodes\":[0]}]}\n");
}

static const char *art_world(void)
{
	const char *dir = fx_tmpdir();
	fx_write(dir, "kiln.project", "");
	write_art(dir);
	fx_gltf(dir, "prop.gltf", "[{\"name\": \"tri\", \"mesh\": 0}]", "[0]");
	/* the shortest names a node can have: its entry is all fixed-size fields */
	fx_gltf(dir, "tiny.gltf", "[{\"name\": \"a\", \"children\": [1, 2, 3, 4, 5, 6, 7, 8, 9]}, {\"name\": \"b\"}, "
		"{\"name\": \"c\"}, {\"name\": \"d\"}, {\"name\": \"e\"}, {\"name\": \"f\"}, {\"name\": \"g\"}, "
		"{\"name\": \"h\"}, {\"name\": \"i\"}, {\"name\": \"j\", \"mesh\": 0, \"translation\": [0, 0.1, 0]}]", "[0]");
	fx_write(dir, "w.wad.json",
		"{\"name\": \"w\", \"layers\": [\"art.gltf\", \"tiny.gltf\"],\n"
		" \"refnodes\": [{\"name\": \"p\", \"ref\": \"prop.gltf\", \"translation\": [0.5, 0.2, 0.5]}],\n"
		" \"gi_volumes\": [{\"name\": \"v\", \"translation\": [0.5, 0.5, 0.5], \"scale\": [2, 2, 2], \"voxel_size\": 1}]}\n");
	return dir;
}

static int32_t file_named(const kp_world *w, const char *name)
{
	for (uint32_t i = 0; i < w->file_count; i++) {
		size_t n = strlen(w->files[i].path), k = strlen(name);
		if (n >= k && strcmp(w->files[i].path + n - k, name) == 0)
			return (int32_t)i;
	}
	return -1;
}

/* Every kind of node survives the summary; an edit of the side file alone is seen. */
static void test_side_file(void)
{
	const char *dir = art_world(), *cache = fx_tmpdir();
	char manifest[4096];
	snprintf(manifest, sizeof manifest, "%s/w.wad.json", dir);
	pause_past_settle();
	kp_world a, b, c, d;
	kf_error err = {0};
	REQUIRE(load(manifest, NULL, &a, &err) == 0);
	int32_t art = file_named(&a, "art.gltf");
	REQUIRE(art >= 0);
	const kf_scene *as = a.files[art].scene;
	/* what the summary must carry is there to carry */
	CHECK(as->light_count == 2 && as->camera_count == 1 && as->warning_count >= 1 && as->ignored_count >= 1 &&
		as->file_count == 2 && a.light_count == 2 && a.volume_count == 2 && a.probe_count == 1 &&
		a.probes[0].def.resolution == 8 && a.probes[0].def.box);
	REQUIRE(load(manifest, cache, &b, &err) == 0);
	REQUIRE(kp_world_scene_cache_save(&b, &err) == 0);
	CHECK(entries(cache) == 3);
	kp_world_free(&b);
	REQUIRE(load(manifest, cache, &b, &err) == 0);
	CHECK(summaries(&b) == 3);
	check_world_same(&a, &b);
	/* art.bin rewritten in place (same size, the triangles the other way round): art.gltf's
	 * bytes and stat are as they were, its summary no longer holds */
	struct stat before, after;
	REQUIRE(stat(fx_path(dir, "art.gltf"), &before) == 0);
	write_art_bin(dir, true);
	pause_past_settle();
	REQUIRE(stat(fx_path(dir, "art.gltf"), &after) == 0);
	CHECK(before.st_ino == after.st_ino && before.st_size == after.st_size &&
		before.st_mtim.tv_nsec == after.st_mtim.tv_nsec && before.st_ctim.tv_nsec == after.st_ctim.tv_nsec &&
		before.st_ctim.tv_sec == after.st_ctim.tv_sec);
	REQUIRE(load(manifest, cache, &c, &err) == 0);
	int32_t ca = file_named(&c, "art.gltf");
	REQUIRE(ca >= 0);
	CHECK(!c.files[ca].summary && summaries(&c) == 2); /* prop.gltf's and tiny.gltf's still hold */
	CHECK(!kp_hash_eq(&c.files[ca].mesh_hashes[0], &a.files[art].mesh_hashes[0]));
	CHECK(kp_hash_eq(&c.files[ca].hash, &a.files[art].hash)); /* the .gltf's bytes: the same */
	REQUIRE(load(manifest, NULL, &d, &err) == 0);
	check_world_same(&d, &c);
	/* saved again, the next load takes the new content from the summary */
	REQUIRE(kp_world_scene_cache_save(&c, &err) == 0);
	kp_world_free(&c);
	REQUIRE(load(manifest, cache, &c, &err) == 0);
	CHECK(summaries(&c) == 3);
	check_world_same(&d, &c);
	/* planned from the summary, then art.bin changes: the bake's read is refused */
	kp_world_free(&c);
	REQUIRE(load(manifest, cache, &c, &err) == 0);
	CHECK(summaries(&c) == 3);
	write_art_bin(dir, false);
	kf_error e2 = {0};
	ca = file_named(&c, "art.gltf");
	CHECK(kp_world_scene_data(&c, (uint32_t)ca, &e2) == NULL && e2.id == KF_ERR_IO);
	CHECK_CONTAINS(e2.msg, "changed while kiln was running");
	CHECK_CONTAINS(e2.msg, "art.gltf");
	CHECK(entries(cache) == 2); /* its summary is dropped: the next build reads the file */
	kf_error e3 = {0};
	CHECK(kp_world_scene_data(&c, (uint32_t)ca, &e3) == NULL && e3.id == KF_ERR_IO &&
		strcmp(e3.msg, e2.msg) == 0); /* the same answer, remembered */
	kp_index ix;
	REQUIRE(kp_index_build(&c, &ix, &err) == 0);
	kp_bake_scene sc;
	CHECK(kp_gather_scene(&c, &ix, 0, &sc, &e2) != 0);
	kp_index_free(&ix);
	kp_world_free(&a);
	kp_world_free(&b);
	kp_world_free(&c);
	kp_world_free(&d);
}

/* dir/link pointed at target: art.gltf's summary no longer holds (the other two do), and the
 * world is the one read from the files; the new summary is saved. */
static void relink_misses(const char *dir, const char *manifest, const char *cache, const char *link,
	const char *target)
{
	REQUIRE(unlink(fx_path(dir, link)) == 0 && symlink(target, fx_path(dir, link)) == 0);
	pause_past_settle();
	kp_world a, c;
	kf_error err = {0};
	REQUIRE(load(manifest, NULL, &a, &err) == 0);
	REQUIRE(load(manifest, cache, &c, &err) == 0);
	int32_t ca = file_named(&c, "art.gltf");
	REQUIRE(ca >= 0);
	CHECKF(!c.files[ca].summary && summaries(&c) == 2, "%s -> %s", link, target);
	check_world_same(&a, &c);
	REQUIRE(kp_world_scene_cache_save(&c, &err) == 0);
	kp_world_free(&a);
	kp_world_free(&c);
}

/* art.bin a link: pointed at another file, the scene is another scene, though neither
 * art.gltf nor the file the link first led to changed; and art2.bin a second link to the same
 * file, pointed elsewhere alone (the file read through art.bin is as it was). */
static void test_link(void)
{
	const char *dir = art_world(), *cache = fx_tmpdir();
	char manifest[4096];
	snprintf(manifest, sizeof manifest, "%s/w.wad.json", dir);
	write_bin(dir, "art_a.bin", false, 0);
	write_bin(dir, "art_b.bin", true, 0);
	write_bin(dir, "art_c.bin", false, 3);
	/* both links to one file: it is read once, through two paths */
	REQUIRE(unlink(fx_path(dir, "art.bin")) == 0 && symlink("art_a.bin", fx_path(dir, "art.bin")) == 0);
	REQUIRE(unlink(fx_path(dir, "art2.bin")) == 0 && symlink("art_a.bin", fx_path(dir, "art2.bin")) == 0);
	pause_past_settle();
	kp_world a, b, c;
	kf_error err = {0};
	REQUIRE(load(manifest, NULL, &a, &err) == 0);
	REQUIRE(load(manifest, cache, &b, &err) == 0);
	REQUIRE(kp_world_scene_cache_save(&b, &err) == 0);
	kp_world_free(&b);
	REQUIRE(load(manifest, cache, &b, &err) == 0);
	CHECK(summaries(&b) == 3);
	check_world_same(&a, &b);
	kp_world_free(&a);
	kp_world_free(&b);
	relink_misses(dir, manifest, cache, "art2.bin", "art_c.bin");
	/* then art.bin pointed at art_b.bin (the triangles listed the other way) */
	pause_past_settle();
	REQUIRE(load(manifest, cache, &c, &err) == 0);
	CHECK(summaries(&c) == 3);
	kp_world_free(&c);
	relink_misses(dir, manifest, cache, "art.bin", "art_b.bin");
}

/* Damaged, truncated or foreign entries are misses, never errors; the load is still right. */
static void test_damaged(void)
{
	const char *dir = art_world(), *cache = fx_tmpdir();
	char manifest[4096];
	snprintf(manifest, sizeof manifest, "%s/w.wad.json", dir);
	pause_past_settle();
	kp_world a, b;
	kf_error err = {0};
	REQUIRE(load(manifest, NULL, &a, &err) == 0);
	REQUIRE(load(manifest, cache, &b, &err) == 0);
	REQUIRE(kp_world_scene_cache_save(&b, &err) == 0);
	kp_world_free(&b);
	char cmd[4400];
	/* one byte flipped in the middle of each: the checksum fails */
	snprintf(cmd, sizeof cmd, "for f in '%s'/*; do python3 -c 'import sys; p=sys.argv[1]; b=bytearray(open(p,\"rb\").read()); "
		"b[len(b)//2]^=4; open(p,\"wb\").write(b)' \"$f\"; done", cache);
	REQUIRE(system(cmd) == 0);
	REQUIRE(load(manifest, cache, &b, &err) == 0);
	CHECK(summaries(&b) == 0);
	check_world_same(&a, &b);
	REQUIRE(kp_world_scene_cache_save(&b, &err) == 0);
	kp_world_free(&b);
	/* cut short */
	snprintf(cmd, sizeof cmd, "for f in '%s'/*; do truncate -s 100 \"$f\"; done", cache);
	REQUIRE(system(cmd) == 0);
	REQUIRE(load(manifest, cache, &b, &err) == 0);
	CHECK(summaries(&b) == 0);
	REQUIRE(kp_world_scene_cache_save(&b, &err) == 0);
	kp_world_free(&b);
	/* another salt (another kiln, other arguments): not these entries */
	const char *m[1] = {manifest};
	kp_world_options o = {.scene_cache = cache, .scene_settle_ns = SETTLE_NS, .flat_salt = {{8}}};
	REQUIRE(kp_world_load(m, 1, &o, &b, &err) == 0);
	CHECK(summaries(&b) == 0);
	kp_world_free(&b);
	REQUIRE(load(manifest, cache, &b, &err) == 0);
	CHECK(summaries(&b) == 3);
	check_world_same(&a, &b);
	kp_world_free(&b);
	kp_world_free(&a);
}

/* A scene changed within the settle time before it was read is not remembered: its stat
 * could come back after another edit in the same timestamp tick. */
static void test_settle(void)
{
	const char *dir = art_world(), *cache = fx_tmpdir();
	char manifest[4096];
	snprintf(manifest, sizeof manifest, "%s/w.wad.json", dir);
	const char *m[1] = {manifest};
	kp_world_options o = {.scene_cache = cache, .flat_salt = {{7, 7, 7}}}; /* settle: 1 s */
	kp_world b;
	kf_error err = {0};
	REQUIRE(kp_world_load(m, 1, &o, &b, &err) == 0);
	REQUIRE(kp_world_scene_cache_save(&b, &err) == 0);
	CHECK(entries(cache) == 0);
	kp_world_free(&b);
	/* a scene deleted from the world takes its entry with it on the next save that writes */
	pause_past_settle();
	REQUIRE(load(manifest, cache, &b, &err) == 0);
	REQUIRE(kp_world_scene_cache_save(&b, &err) == 0);
	CHECK(entries(cache) == 3);
	kp_world_free(&b);
	fx_write(dir, "w.wad.json",
		"{\"name\": \"w\", \"layers\": [\"art.gltf\"],\n"
		" \"gi_volumes\": [{\"name\": \"v\", \"translation\": [0.5, 0.5, 0.5], \"scale\": [2, 2, 2], \"voxel_size\": 1}]}\n");
	write_art_bin(dir, true);
	pause_past_settle();
	REQUIRE(load(manifest, cache, &b, &err) == 0);
	REQUIRE(kp_world_scene_cache_save(&b, &err) == 0);
	CHECK(entries(cache) == 1);
	kp_world_free(&b);
}

int main(void)
{
	test_sample_world();
	test_side_file();
	test_link();
	test_damaged();
	test_settle();
	return test_finish();
}
