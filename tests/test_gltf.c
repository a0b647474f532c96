/* test_gltf.c - kf_scene_load against independent oracles.
 *
 * - Every sample model (tests/data/gltf-samples, plain and Draco) loads; the triangle count and
 *   bounds of each mesh match the accessor counts and min/max that the .gltf JSON states
 *   (read here with jansson, not through the loader).
 * - Each Draco GLB gives the same triangles as its plain glTF within Draco's quantisation
 *   (gltf-transform's default 14 position bits), matched order-independently.
 * - Decoded images equal libpng's decoding of the same PNG file.
 * - A glTF written here (lights, kiln extras, instancing, strips, fans, colours) gives the
 *   values written, with transforms checked against hand-derived rotations.
 * - Reject cases name the file and the cause; a truncated GLB never loads. */
#include <ftw.h>
#include <errno.h>
#include <jansson.h>
#include <png.h>
#include <stdint.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "formats/scene.h"
#include "test.h"

static char tmpdir[512];

/* ---- helpers ---- */

static int load(const char *path, kf_scene *s, kf_error *e)
{
	memset(e, 0, sizeof *e);
	int r = kf_scene_load(path, s, e);
	if (r)
		fprintf(stderr, "load %s: %s\n", path, e->msg);
	return r;
}

static unsigned char *read_all(const char *path, size_t *n)
{
	FILE *f = fopen(path, "rb");
	if (!f)
		return NULL;
	fseek(f, 0, SEEK_END);
	long len = ftell(f);
	fseek(f, 0, SEEK_SET);
	unsigned char *b = malloc((size_t)len + 1);
	*n = fread(b, 1, (size_t)len, f);
	fclose(f);
	return b;
}

static const char *tmp_path(const char *name)
{
	static char buf[4][1024];
	static int slot;
	char *b = buf[slot++ & 3];
	snprintf(b, 1024, "%s/%s", tmpdir, name);
	return b;
}

static void write_file(const char *path, const void *data, size_t n)
{
	FILE *f = fopen(path, "wb");
	REQUIRE(f != NULL);
	REQUIRE(fwrite(data, 1, n, f) == n);
	fclose(f);
}

static char *base64(const unsigned char *d, size_t n)
{
	static const char t[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
	char *o = malloc(4 * ((n + 2) / 3) + 1), *p = o;
	for (size_t i = 0; i < n; i += 3) {
		uint32_t v = (uint32_t)d[i] << 16 | (i + 1 < n ? (uint32_t)d[i + 1] << 8 : 0) |
			(i + 2 < n ? d[i + 2] : 0);
		*p++ = t[v >> 18 & 63];
		*p++ = t[v >> 12 & 63];
		*p++ = i + 1 < n ? t[v >> 6 & 63] : '=';
		*p++ = i + 2 < n ? t[v & 63] : '=';
	}
	*p = 0;
	return o;
}

static const kf_node *find_node(const kf_scene *s, const char *path)
{
	for (uint32_t i = 0; i < s->node_count; i++)
		if (strcmp(s->nodes[i].path, path) == 0)
			return &s->nodes[i];
	return NULL;
}

static int has_warning(const kf_scene *s, const char *a, const char *b)
{
	for (uint32_t i = 0; i < s->warning_count; i++)
		if (strstr(s->warnings[i], a) && (!b || strstr(s->warnings[i], b)))
			return 1;
	return 0;
}

/* Invariants every loaded primitive must keep, whatever the file. */
static void check_primitive_invariants(const kf_mesh *m, const kf_primitive *p)
{
	CHECK(p->index_count % 3 == 0);
	uint32_t bad = 0;
	for (uint32_t i = 0; i < p->index_count; i++)
		bad += p->indices[i] >= p->vertex_count;
	CHECKF(bad == 0, "mesh %s: %u indices out of range", m->name, bad);
	uint32_t badn = 0, outside = 0;
	for (uint32_t v = 0; v < p->vertex_count; v++) {
		const float *n = p->normals + 3 * v, *q = p->positions + 3 * v;
		double l = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
		badn += fabs(l - 1) > 1e-3;
		outside += q[0] < m->bounds.lo.x || q[0] > m->bounds.hi.x || q[1] < m->bounds.lo.y ||
			q[1] > m->bounds.hi.y || q[2] < m->bounds.lo.z || q[2] > m->bounds.hi.z;
	}
	CHECKF(badn == 0, "mesh %s: %u normals not unit length", m->name, badn);
	CHECK(outside == 0);
}

/* ---- sample models against their JSON ---- */

static const struct {
	const char *name;
	int draco;
} samples[] = {
	{"Box", 1}, {"BoxTextured", 0}, {"BoxVertexColors", 0}, {"CesiumMilkTruck", 1},
	{"Duck", 1}, {"MetalRoughSpheresNoTextures", 0}, {"SimpleMeshes", 1}, {"Suzanne", 1},
	{"TwoSidedPlane", 0},
};

/* The .gltf's own statements: per mesh, the triangle count (index or position accessor count
 * over 3; every sample uses mode 4) and the union of the POSITION accessors' min/max. */
static void check_against_json(const char *path, const kf_scene *s)
{
	json_error_t je;
	json_t *root = json_load_file(path, 0, &je);
	REQUIRE(root != NULL);
	json_t *meshes = json_object_get(root, "meshes"), *acc = json_object_get(root, "accessors");
	CHECK(json_array_size(meshes) == s->mesh_count);
	for (size_t mi = 0; mi < json_array_size(meshes) && mi < s->mesh_count; mi++) {
		json_t *prims = json_object_get(json_array_get(meshes, mi), "primitives");
		const kf_mesh *m = &s->meshes[mi];
		CHECK(json_array_size(prims) == m->primitive_count);
		double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
		for (size_t pi = 0; pi < json_array_size(prims) && pi < m->primitive_count; pi++) {
			json_t *p = json_array_get(prims, pi);
			json_t *pos = json_array_get(acc, (size_t)json_integer_value(
				json_object_get(json_object_get(p, "attributes"), "POSITION")));
			json_t *ind = json_object_get(p, "indices");
			json_int_t count = json_integer_value(json_object_get(
				ind ? json_array_get(acc, (size_t)json_integer_value(ind)) : pos, "count"));
			CHECKF(m->primitives[pi].index_count == count, "%s mesh %zu prim %zu: %u vs %lld",
				path, mi, pi, m->primitives[pi].index_count, (long long)count);
			for (int k = 0; k < 3; k++) {
				lo[k] = fmin(lo[k], json_number_value(json_array_get(json_object_get(pos, "min"), k)));
				hi[k] = fmax(hi[k], json_number_value(json_array_get(json_object_get(pos, "max"), k)));
			}
			CHECK(m->primitives[pi].had_normals ==
				(json_object_get(json_object_get(p, "attributes"), "NORMAL") != NULL));
			CHECK(!m->primitives[pi].was_draco);
			check_primitive_invariants(m, &m->primitives[pi]);
		}
		double ext = fmax(hi[0] - lo[0], fmax(hi[1] - lo[1], hi[2] - lo[2]));
		double tol = 1e-6 * ext + 1e-12; /* min/max are the floats printed in decimal */
		CHECK_NEAR(m->bounds.lo.x, lo[0], tol);
		CHECK_NEAR(m->bounds.lo.y, lo[1], tol);
		CHECK_NEAR(m->bounds.lo.z, lo[2], tol);
		CHECK_NEAR(m->bounds.hi.x, hi[0], tol);
		CHECK_NEAR(m->bounds.hi.y, hi[1], tol);
		CHECK_NEAR(m->bounds.hi.z, hi[2], tol);
	}
	json_decref(root);
}

/* ---- Draco against plain ---- */

typedef struct tri {
	float v[9];
	float cx; /* centroid x, the sort key */
} tri;

static void get_tris(const kf_primitive *p, tri *out)
{
	for (uint32_t t = 0; t < p->index_count / 3; t++) {
		for (int k = 0; k < 3; k++)
			memcpy(out[t].v + 3 * k, p->positions + 3 * p->indices[3 * t + (uint32_t)k],
				sizeof(float) * 3);
		out[t].cx = (out[t].v[0] + out[t].v[3] + out[t].v[6]) / 3;
	}
}

static int cmp_tri(const void *a, const void *b)
{
	float x = ((const tri *)a)->cx, y = ((const tri *)b)->cx;
	return x < y ? -1 : x > y;
}

/* Largest per-component difference of two triangles under the best cyclic rotation (which
 * keeps the winding: a reversed triangle does not match). */
static double tri_dist(const tri *a, const tri *b)
{
	double best = INFINITY;
	for (int r = 0; r < 3; r++) {
		double d = 0;
		for (int k = 0; k < 3; k++)
			for (int c = 0; c < 3; c++)
				d = fmax(d, fabs((double)a->v[3 * k + c] - b->v[3 * ((k + r) % 3) + c]));
		best = fmin(best, d);
	}
	return best;
}

/* Matches every plain triangle to a distinct Draco triangle within tol; returns the number
 * matched and the largest vertex deviation seen. */
static uint32_t match_tris(const kf_primitive *a, const kf_primitive *b, double tol,
	double *maxdev)
{
	uint32_t n = a->index_count / 3, matched = 0;
	tri *ta = malloc(sizeof(tri) * (n ? n : 1)), *tb = malloc(sizeof(tri) * (n ? n : 1));
	unsigned char *used = calloc(n ? n : 1, 1);
	get_tris(a, ta);
	get_tris(b, tb);
	qsort(tb, n, sizeof(tri), cmp_tri);
	for (uint32_t i = 0; i < n; i++) {
		/* the centroid moves at most tol when each vertex does: search that window of x */
		uint32_t lo = 0, hi = n;
		while (lo < hi) {
			uint32_t mid = (lo + hi) / 2;
			if (tb[mid].cx < ta[i].cx - tol)
				lo = mid + 1;
			else
				hi = mid;
		}
		double best = INFINITY;
		uint32_t bj = n;
		for (uint32_t j = lo; j < n && tb[j].cx <= ta[i].cx + tol; j++) {
			if (used[j])
				continue;
			double d = tri_dist(&ta[i], &tb[j]);
			if (d < best) {
				best = d;
				bj = j;
			}
		}
		if (bj < n && best <= tol) {
			used[bj] = 1;
			matched++;
			*maxdev = fmax(*maxdev, best);
		}
	}
	free(ta);
	free(tb);
	free(used);
	return matched;
}

static void check_draco(const char *name, const kf_scene *plain, const kf_scene *dr)
{
	REQUIRE(plain->mesh_count == dr->mesh_count);
	double worst_ratio = 0;
	for (uint32_t mi = 0; mi < plain->mesh_count; mi++) {
		const kf_mesh *pm = &plain->meshes[mi], *dm = &dr->meshes[mi];
		REQUIRE(pm->primitive_count == dm->primitive_count);
		for (uint32_t pi = 0; pi < pm->primitive_count; pi++) {
			const kf_primitive *a = &pm->primitives[pi], *b = &dm->primitives[pi];
			CHECK(b->was_draco);
			check_primitive_invariants(dm, b);
			CHECKF(a->index_count == b->index_count, "%s mesh %u prim %u: %u vs %u triangles",
				name, mi, pi, a->index_count / 3, b->index_count / 3);
			if (a->index_count != b->index_count)
				continue;
			/* Draco quantises a primitive's positions on a grid over its bounds' largest
			 * extent with 2^14-1 steps (gltf-transform's default); rounding is half a step,
			 * so one step is a safe bound */
			kf_aabb bb = kf_aabb_empty();
			for (uint32_t v = 0; v < a->vertex_count; v++)
				kf_aabb_add(&bb, kf_v3(a->positions[3 * v], a->positions[3 * v + 1],
					a->positions[3 * v + 2]));
			double ext = fmax(bb.hi.x - bb.lo.x, fmax(bb.hi.y - bb.lo.y, bb.hi.z - bb.lo.z));
			double tol = ext / ((1 << 14) - 1) + 1e-6 * ext + 1e-9;
			double maxdev = 0;
			uint32_t m = match_tris(a, b, tol, &maxdev);
			CHECKF(m == a->index_count / 3, "%s mesh %u prim %u: %u of %u triangles match",
				name, mi, pi, m, a->index_count / 3);
			worst_ratio = fmax(worst_ratio, maxdev / tol);
		}
	}
	printf("%s: Draco triangles match, worst deviation %.3f of the 14-bit tolerance\n", name,
		worst_ratio);
}

/* ---- images against libpng ---- */

static void check_png(const char *png_path, const kf_image *img)
{
	/* dimensions straight from the IHDR chunk: bytes 16..23, big-endian */
	size_t n = 0;
	unsigned char *b = read_all(png_path, &n);
	REQUIRE(b && n > 24);
	uint32_t w = (uint32_t)b[16] << 24 | (uint32_t)b[17] << 16 | (uint32_t)b[18] << 8 | b[19];
	uint32_t h = (uint32_t)b[20] << 24 | (uint32_t)b[21] << 16 | (uint32_t)b[22] << 8 | b[23];
	free(b);
	CHECK(img->width == w);
	CHECK(img->height == h);
	png_image pi;
	memset(&pi, 0, sizeof pi);
	pi.version = PNG_IMAGE_VERSION;
	REQUIRE(png_image_begin_read_from_file(&pi, png_path));
	pi.format = PNG_FORMAT_RGBA;
	unsigned char *px = malloc(PNG_IMAGE_SIZE(pi));
	REQUIRE(png_image_finish_read(&pi, NULL, px, 0, NULL));
	if (img->width == w && img->height == h)
		CHECKF(memcmp(px, img->rgba, (size_t)w * h * 4) == 0, "%s pixels differ from libpng's",
			png_path);
	free(px);
}

static void test_samples(void)
{
	char path[1024], dpath[1024];
	for (size_t i = 0; i < sizeof samples / sizeof samples[0]; i++) {
		const char *nm = samples[i].name;
		snprintf(path, sizeof path, "%s", test_data(""));
		snprintf(path, sizeof path, "%sgltf-samples/%s/glTF/%s.gltf", test_data(""), nm, nm);
		kf_scene s, d;
		kf_error e;
		CHECKF(load(path, &s, &e) == 0, "%s", nm);
		check_against_json(path, &s);
		if (samples[i].draco) {
			snprintf(dpath, sizeof dpath, "%sgltf-samples/%s/glTF-Draco/%s.glb",
				test_data(""), nm, nm);
			CHECKF(load(dpath, &d, &e) == 0, "%s Draco", nm);
			if (d.mesh_count)
				check_draco(nm, &s, &d);
			kf_scene_free(&d);
		}
		kf_scene_free(&s);
	}
}

static void test_known_facts(void)
{
	kf_scene s, d;
	kf_error e;
	REQUIRE(load(test_data("gltf-samples/Box/glTF/Box.gltf"), &s, &e) == 0);
	REQUIRE(load(test_data("gltf-samples/Box/glTF-Draco/Box.glb"), &d, &e) == 0);
	const kf_scene *both[2] = {&s, &d};
	for (int k = 0; k < 2; k++) {
		const kf_scene *b = both[k];
		REQUIRE(b->mesh_count == 1 && b->meshes[0].primitive_count == 1);
		CHECK(b->meshes[0].primitives[0].index_count == 36); /* 12 triangles */
		CHECK_NEAR(b->meshes[0].bounds.lo.x, -0.5, 1e-4);
		CHECK_NEAR(b->meshes[0].bounds.lo.y, -0.5, 1e-4);
		CHECK_NEAR(b->meshes[0].bounds.lo.z, -0.5, 1e-4);
		CHECK_NEAR(b->meshes[0].bounds.hi.x, 0.5, 1e-4);
		CHECK_NEAR(b->meshes[0].bounds.hi.y, 0.5, 1e-4);
		CHECK_NEAR(b->meshes[0].bounds.hi.z, 0.5, 1e-4);
		REQUIRE(b->material_count == 1);
		CHECK(!b->materials[0].double_sided);
		CHECK_NEAR(b->materials[0].base_color[0], 0.8, 1e-6); /* "Red" */
		CHECK_NEAR(b->materials[0].base_color[1], 0.0, 1e-6);
	}
	/* Box.gltf: a Z-up to Y-up matrix on the root, the mesh on its child */
	REQUIRE(s.node_count == 2);
	CHECK(s.nodes[0].parent == -1 && s.nodes[1].parent == 0);
	CHECK(s.nodes[1].mesh == 0);
	CHECK(strcmp(s.nodes[1].path, "node0/node1") == 0);
	CHECK_NEAR(s.nodes[0].local.m[6], -1, 1e-12);
	CHECK_NEAR(s.nodes[0].local.m[9], 1, 1e-12);
	kf_scene_free(&s);
	kf_scene_free(&d);

	REQUIRE(load(test_data("gltf-samples/TwoSidedPlane/glTF/TwoSidedPlane.gltf"), &s, &e) == 0);
	REQUIRE(s.material_count == 1);
	CHECK(s.materials[0].double_sided);
	CHECK(s.image_count == 1); /* the base colour only: normal and metal-rough maps unread */
	kf_scene_free(&s);

	REQUIRE(load(test_data("gltf-samples/BoxTextured/glTF/BoxTextured.gltf"), &s, &e) == 0);
	REQUIRE(s.image_count == 1 && s.material_count == 1);
	CHECK(s.materials[0].base_color_texture.image == 0);
	CHECK(s.materials[0].base_color_texture.texcoord == 0);
	CHECK(s.materials[0].base_color_texture.wrap_s == 10497);
	check_png(test_data("gltf-samples/BoxTextured/glTF/CesiumLogoFlat.png"), &s.images[0]);
	/* TEXCOORD_0 read: its accessor's min/max in the file are [0,0]..[6,1] (u repeats) */
	const kf_primitive *p = &s.meshes[0].primitives[0];
	float uv_lo[2] = {INFINITY, INFINITY}, uv_hi[2] = {-INFINITY, -INFINITY};
	for (uint32_t v = 0; v < p->vertex_count; v++)
		for (int k = 0; k < 2; k++) {
			uv_lo[k] = fminf(uv_lo[k], p->uvs[2 * v + (uint32_t)k]);
			uv_hi[k] = fmaxf(uv_hi[k], p->uvs[2 * v + (uint32_t)k]);
		}
	CHECK(uv_lo[0] == 0 && uv_lo[1] == 0 && uv_hi[0] == 6 && uv_hi[1] == 1);
	kf_scene_free(&s);

	/* the GLB embeds the image: it decodes to the same pixels as the plain file's PNG */
	REQUIRE(load(test_data("gltf-samples/Duck/glTF-Draco/Duck.glb"), &d, &e) == 0);
	REQUIRE(d.image_count == 1);
	check_png(test_data("gltf-samples/Duck/glTF/DuckCM.png"), &d.images[0]);
	/* its camera is kept for kiln render (no warning: nothing is ignored) */
	CHECK(!has_warning(&d, "camera", NULL));
	REQUIRE(d.camera_count == 1);
	CHECK(d.cameras[0].perspective && d.cameras[0].yfov == 0.6605925559997559f);
	{
		uint32_t with_camera = 0;
		for (uint32_t i = 0; i < d.node_count; i++)
			with_camera += d.nodes[i].camera == 0;
		CHECK(with_camera == 1);
	}
	kf_scene_free(&d);

	REQUIRE(load(test_data("gltf-samples/BoxVertexColors/glTF/BoxVertexColors.gltf"), &s, &e) == 0);
	p = &s.meshes[0].primitives[0];
	int nonwhite = 0;
	for (uint32_t v = 0; v < p->vertex_count * 4; v++) {
		CHECK(p->colors[v] >= 0 && p->colors[v] <= 1);
		nonwhite += p->colors[v] < 0.99f;
	}
	CHECK(nonwhite > 0);
	kf_scene_free(&s);

	REQUIRE(load(test_data("gltf-samples/CesiumMilkTruck/glTF/CesiumMilkTruck.gltf"), &s, &e) == 0);
	CHECK(has_warning(&s, "animation", NULL));
	/* unnamed nodes: paths from glTF indices, unique */
	CHECK(s.node_count == 5);
	CHECK(find_node(&s, "node0/node3/node4") != NULL);
	for (uint32_t i = 0; i < s.node_count; i++)
		for (uint32_t j = i + 1; j < s.node_count; j++)
			CHECK(strcmp(s.nodes[i].path, s.nodes[j].path) != 0);
	kf_scene_free(&s);
}

/* ---- a glTF written here ---- */

static void put_f(unsigned char *b, size_t off, const float *v, int n)
{
	memcpy(b + off, v, sizeof(float) * (size_t)n);
}

static void test_written(void)
{
	unsigned char buf[192];
	memset(buf, 0, sizeof buf);
	float pos[12] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0};
	put_f(buf, 0, pos, 12);
	unsigned char strip[4] = {0, 1, 2, 3};
	memcpy(buf + 48, strip, 4);
	for (int k = 0; k < 4; k++) { /* COLOR_0 u16 normalized vec4: (1, 0, 0.2k, 1) */
		uint16_t c[4] = {65535, 0, (uint16_t)(13107 * k), 65535};
		memcpy(buf + 52 + 8 * k, c, 8);
	}
	for (int k = 0; k < 4; k++) { /* COLOR_0 u8 normalized vec3, stride 4: (1, 0.2k, 0) */
		unsigned char c[3] = {255, (unsigned char)(51 * k), 0};
		memcpy(buf + 84 + 4 * k, c, 3);
	}
	float tr[6] = {10, 0, 0, 0, 0, 5}, s2 = (float)sqrt(0.5);
	float rot[8] = {0, 0, 0, 1, 0, s2, 0, s2}, sc[6] = {1, 1, 1, 2, 2, 2};
	put_f(buf, 100, tr, 6);
	put_f(buf, 124, rot, 8);
	put_f(buf, 156, sc, 6);
	uint16_t list[6] = {0, 1, 2, 2, 1, 3};
	memcpy(buf + 180, list, 12);
	char *b64 = base64(buf, sizeof buf);
	char *json = malloc(16384);
	snprintf(json, 16384,
		"{\"asset\":{\"version\":\"2.0\"},\n"
		"\"extensionsUsed\":[\"KHR_lights_punctual\",\"KHR_materials_emissive_strength\","
		"\"EXT_mesh_gpu_instancing\",\"KHR_materials_unlit\"],\n"
		"\"extensions\":{\"KHR_lights_punctual\":{\"lights\":["
		"{\"type\":\"point\",\"name\":\"bulb\",\"color\":[1,0.5,0.25],\"intensity\":20},"
		"{\"type\":\"spot\",\"name\":\"cone\",\"intensity\":5,\"range\":12,"
		"\"spot\":{\"innerConeAngle\":0.2,\"outerConeAngle\":0.6}},"
		"{\"type\":\"directional\",\"intensity\":3}]}},\n"
		"\"buffers\":[{\"byteLength\":192,\"uri\":\"data:application/octet-stream;base64,%s\"}],\n"
		"\"bufferViews\":[{\"buffer\":0,\"byteOffset\":0,\"byteLength\":48},"
		"{\"buffer\":0,\"byteOffset\":48,\"byteLength\":4},"
		"{\"buffer\":0,\"byteOffset\":52,\"byteLength\":32},"
		"{\"buffer\":0,\"byteOffset\":84,\"byteLength\":16,\"byteStride\":4},"
		"{\"buffer\":0,\"byteOffset\":100,\"byteLength\":80},"
		"{\"buffer\":0,\"byteOffset\":180,\"byteLength\":12}],\n"
		"\"accessors\":["
		"{\"bufferView\":0,\"componentType\":5126,\"count\":4,\"type\":\"VEC3\",\"min\":[0,0,0],\"max\":[1,1,0]},"
		"{\"bufferView\":1,\"componentType\":5121,\"count\":4,\"type\":\"SCALAR\"},"
		"{\"bufferView\":2,\"componentType\":5123,\"normalized\":true,\"count\":4,\"type\":\"VEC4\"},"
		"{\"bufferView\":3,\"componentType\":5121,\"normalized\":true,\"count\":4,\"type\":\"VEC3\"},"
		"{\"bufferView\":4,\"byteOffset\":0,\"componentType\":5126,\"count\":2,\"type\":\"VEC3\"},"
		"{\"bufferView\":4,\"byteOffset\":24,\"componentType\":5126,\"count\":2,\"type\":\"VEC4\"},"
		"{\"bufferView\":4,\"byteOffset\":56,\"componentType\":5126,\"count\":2,\"type\":\"VEC3\"},"
		"{\"bufferView\":5,\"componentType\":5123,\"count\":6,\"type\":\"SCALAR\"}],\n"
		"\"materials\":[{\"name\":\"glow\",\"pbrMetallicRoughness\":{\"baseColorFactor\":[0.5,0.25,1,1]},"
		"\"emissiveFactor\":[1,0.5,0.25],\"doubleSided\":true,"
		"\"extensions\":{\"KHR_materials_emissive_strength\":{\"emissiveStrength\":4}}}],\n"
		"\"meshes\":[{\"name\":\"quads\",\"primitives\":["
		"{\"attributes\":{\"POSITION\":0,\"COLOR_0\":2},\"indices\":1,\"mode\":5,\"material\":0},"
		"{\"attributes\":{\"POSITION\":0,\"COLOR_0\":3},\"mode\":6},"
		"{\"attributes\":{\"POSITION\":0},\"mode\":0},"
		"{\"attributes\":{\"POSITION\":0},\"indices\":7}]}],\n"
		"\"cameras\":[{\"name\":\"shot\",\"type\":\"perspective\",\"perspective\":{\"yfov\":1,\"znear\":0.1}}],\n"
		"\"nodes\":["
		"{\"name\":\"world\",\"children\":[1,2,3,4,5,6,7],\"translation\":[0,1,0]},"
		"{\"name\":\"lamp\",\"translation\":[1,2,3],\"extensions\":{\"KHR_lights_punctual\":{\"light\":0}}},"
		"{\"name\":\"cone\",\"extensions\":{\"KHR_lights_punctual\":{\"light\":1}}},"
		"{\"name\":\"sun\",\"matrix\":[2,0,0,0, 0,2,0,0, 0,0,2,0, 5,6,7,1],"
		"\"extensions\":{\"KHR_lights_punctual\":{\"light\":2}}},"
		"{\"name\":\"door\",\"mesh\":0,\"extras\":{\"blender\":1,\"kiln\":{\"ref\":\"prefabs/door.wad.json\","
		"\"gi_volume\":{\"priority\":2,\"voxel_size\":0.5},\"exclude_from_bake\":true,"
		"\"two_sided\":false,\"bake_only\":true,\"do_not_bake\":false,\"category\":\"fx\"}}},"
		"{\"name\":\"door\",\"children\":[8],\"extras\":{\"note\":\"no kiln here\"}},"
		"{\"camera\":0},"
		"{\"name\":\"trees\",\"mesh\":0,\"extensions\":{\"EXT_mesh_gpu_instancing\":"
		"{\"attributes\":{\"TRANSLATION\":4,\"ROTATION\":5,\"SCALE\":6}}}},"
		"{\"name\":\"knob\"},"
		"{\"name\":\"orphan\"}],\n"
		"\"scene\":0,\"scenes\":[{\"nodes\":[0]}]}\n", b64);
	const char *path = tmp_path("written.gltf");
	write_file(path, json, strlen(json));
	free(json);
	free(b64);

	kf_scene s;
	kf_error e;
	REQUIRE(load(path, &s, &e) == 0);
	CHECK(strcmp(s.path, path) == 0);

	/* nodes: default scene only, parents first, unique sibling paths */
	CHECK(s.node_count == 9);
	for (uint32_t i = 0; i < s.node_count; i++)
		CHECK(s.nodes[i].parent < (int32_t)i);
	CHECK(find_node(&s, "orphan") == NULL && find_node(&s, "world/orphan") == NULL);
	const kf_node *world = find_node(&s, "world"), *door = find_node(&s, "world/door");
	const kf_node *door2 = find_node(&s, "world/door#2"), *knob = find_node(&s, "world/door#2/knob");
	const kf_node *unnamed = find_node(&s, "world/node6"), *trees = find_node(&s, "world/trees");
	REQUIRE(world && door && door2 && knob && unnamed && trees);
	CHECK(world->parent == -1);
	CHECK(&s.nodes[knob->parent] == door2);
	CHECK(strcmp(door2->name, "door") == 0); /* the name stays, the path carries the suffix */
	CHECK(strcmp(unnamed->name, "node6") == 0);
	CHECK(world->local.m[13] == 1.0 && world->local.m[0] == 1.0);
	CHECK(door->mesh == 0 && door2->mesh == -1);

	/* lights */
	REQUIRE(s.light_count == 3);
	const kf_node *lamp = find_node(&s, "world/lamp"), *cone = find_node(&s, "world/cone");
	const kf_node *sun = find_node(&s, "world/sun");
	REQUIRE(lamp && cone && sun && lamp->light == 0 && cone->light == 1 && sun->light == 2);
	CHECK(world->light == -1);
	const kf_light *L = s.lights;
	CHECK(L[0].type == KF_LIGHT_POINT && strcmp(L[0].name, "bulb") == 0);
	CHECK(L[0].color[0] == 1.0f && L[0].color[1] == 0.5f && L[0].color[2] == 0.25f);
	CHECK(L[0].intensity == 20.0f && L[0].range == 0.0f);
	CHECK(L[1].type == KF_LIGHT_SPOT && L[1].range == 12.0f && L[1].intensity == 5.0f);
	CHECK_NEAR(L[1].inner_cone, 0.2, 1e-7);
	CHECK_NEAR(L[1].outer_cone, 0.6, 1e-7);
	CHECK(L[2].type == KF_LIGHT_DIRECTIONAL && L[2].intensity == 3.0f);
	CHECK(L[2].color[0] == 1.0f && L[2].color[2] == 1.0f); /* default white */
	CHECK(strcmp(L[2].name, "light2") == 0);
	CHECK(lamp->local.m[12] == 1 && lamp->local.m[13] == 2 && lamp->local.m[14] == 3);
	CHECK(sun->local.m[0] == 2 && sun->local.m[10] == 2 && sun->local.m[12] == 5 &&
		sun->local.m[13] == 6 && sun->local.m[14] == 7 && sun->local.m[15] == 1);

	/* kiln extras */
	CHECK(door->kiln.ref && strcmp(door->kiln.ref, "prefabs/door.wad.json") == 0);
	CHECK(door->kiln.category && strcmp(door->kiln.category, "fx") == 0);
	CHECK(door->kiln.has_exclude_from_bake && door->kiln.exclude_from_bake);
	CHECK(door->kiln.has_two_sided && !door->kiln.two_sided);
	CHECK(door->kiln.has_bake_only && door->kiln.bake_only);
	CHECK(door->kiln.has_do_not_bake && !door->kiln.do_not_bake);
	REQUIRE(door->kiln.gi_volume_json != NULL);
	CHECK(strchr(door->kiln.gi_volume_json, '\n') == NULL); /* compact */
	json_error_t je;
	json_t *gv = json_loads(door->kiln.gi_volume_json, 0, &je);
	REQUIRE(gv && json_is_object(gv));
	CHECK(json_object_size(gv) == 2);
	CHECK(json_integer_value(json_object_get(gv, "priority")) == 2);
	CHECK(json_real_value(json_object_get(gv, "voxel_size")) == 0.5);
	json_decref(gv);
	CHECK(!door2->kiln.ref && !door2->kiln.gi_volume_json && !door2->kiln.category);
	CHECK(!door2->kiln.has_two_sided && !door2->kiln.has_exclude_from_bake &&
		!door2->kiln.has_bake_only && !door2->kiln.has_do_not_bake);

	/* EXT_mesh_gpu_instancing: instance 0 = translate (10,0,0); instance 1 = translate
	 * (0,0,5) * rotate 90 degrees about +Y (x -> -z, z -> x) * scale 2 */
	REQUIRE(trees->instance_count == 2 && trees->instances);
	kf_vec3 a = kf_mat4_point(&trees->instances[0], kf_v3(1, 0, 0));
	CHECK_NEAR(a.x, 11, 1e-6);
	CHECK_NEAR(a.y, 0, 1e-6);
	CHECK_NEAR(a.z, 0, 1e-6);
	kf_vec3 b1 = kf_mat4_point(&trees->instances[1], kf_v3(1, 0, 0));
	kf_vec3 b2 = kf_mat4_point(&trees->instances[1], kf_v3(0, 1, 0));
	kf_vec3 b3 = kf_mat4_point(&trees->instances[1], kf_v3(0, 0, 1));
	CHECK_NEAR(b1.x, 0, 1e-6);
	CHECK_NEAR(b1.z, 3, 1e-6); /* -2 + 5 */
	CHECK_NEAR(b2.y, 2, 1e-6);
	CHECK_NEAR(b2.z, 5, 1e-6);
	CHECK_NEAR(b3.x, 2, 1e-6);
	CHECK_NEAR(b3.z, 5, 1e-6);
	CHECK(door->instance_count == 0 && door->instances == NULL);

	/* material */
	REQUIRE(s.material_count == 1);
	const kf_material *mat = &s.materials[0];
	CHECK(mat->base_color[0] == 0.5f && mat->base_color[1] == 0.25f && mat->base_color[2] == 1.0f);
	CHECK(mat->emissive[0] == 4.0f && mat->emissive[1] == 2.0f && mat->emissive[2] == 1.0f);
	CHECK(mat->double_sided);
	CHECK(mat->base_color_texture.image == -1 && mat->emissive_texture.image == -1);

	/* primitives: the POINTS one is skipped with a warning naming it */
	REQUIRE(s.mesh_count == 1);
	const kf_mesh *m = &s.meshes[0];
	REQUIRE(m->primitive_count == 3);
	CHECK(has_warning(&s, "primitive 2 of mesh 'quads'", "POINTS"));
	CHECK(!has_warning(&s, "camera 'shot'", NULL));
	REQUIRE(s.camera_count == 1);
	CHECK(strcmp(s.cameras[0].name, "shot") == 0 && s.cameras[0].perspective &&
		s.cameras[0].yfov == 1.0f && s.cameras[0].aspect == 0);
	CHECK(has_warning(&s, "KHR_materials_unlit", NULL));
	CHECK(s.warning_count == 2);
	CHECK(m->bounds.lo.x == 0 && m->bounds.hi.x == 1 && m->bounds.hi.y == 1 && m->bounds.hi.z == 0);

	/* strip (0,1,2,3) -> (0,1,2), (1,3,2); fan without indices -> (1,2,0), (2,3,0); list. The
	 * corners are identified by position: vertex o sits at (o&1, o>>1, 0). Expected winding
	 * by hand: all counter-clockwise seen from +Z except the fan's second, clockwise:
	 * (2,3,0) runs (0,1) -> (1,1) -> (0,0). */
	static const int want[3][6] = {{0, 1, 2, 1, 3, 2}, {1, 2, 0, 2, 3, 0}, {0, 1, 2, 2, 1, 3}};
	static const float want_nz[3][2] = {{1, 1}, {1, -1}, {1, 1}};
	for (int pi = 0; pi < 3; pi++) {
		const kf_primitive *p = &m->primitives[pi];
		check_primitive_invariants(m, p);
		CHECK(!p->had_normals && !p->was_draco);
		REQUIRE(p->index_count == 6);
		CHECK(p->vertex_count == 6); /* unwelded for flat normals */
		CHECK(p->material == (pi == 0 ? 0 : -1));
		for (int c = 0; c < 6; c++) {
			uint32_t v = p->indices[c];
			const float *q = p->positions + 3 * v;
			int o = (int)q[0] + 2 * (int)q[1];
			CHECKF(o == want[pi][c], "prim %d corner %d: vertex %d, want %d", pi, c, o,
				want[pi][c]);
			CHECK(p->normals[3 * v] == 0 && p->normals[3 * v + 1] == 0);
			CHECK(p->normals[3 * v + 2] == want_nz[pi][c / 3]);
			CHECK(p->uvs[2 * v] == 0 && p->uvs[2 * v + 1] == 0);
			const float *col = p->colors + 4 * v;
			float wc[3][4] = {{1, 0, 0.2f * (float)o, 1}, {1, 0.2f * (float)o, 0, 1}, {1, 1, 1, 1}};
			for (int k = 0; k < 4; k++)
				CHECK_NEAR(col[k], wc[pi][k], 1e-6);
		}
	}
	kf_scene_free(&s);
	CHECK(s.mesh_count == 0 && s.nodes == NULL);
}

/* ---- rejects ---- */

/* Writes a one-quad glTF with the given pieces and returns its path. */
static const char *write_min(const char *name, const unsigned char *ind4, const float *pos12,
	const char *acc0, const char *buffer_uri, const char *node, const char *top)
{
	unsigned char buf[52];
	float pos[12] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0};
	unsigned char ind[4] = {0, 1, 2, 3};
	memcpy(buf, pos12 ? pos12 : pos, 48);
	memcpy(buf + 48, ind4 ? ind4 : ind, 4);
	char *b64 = base64(buf, sizeof buf);
	char uri[256];
	snprintf(uri, sizeof uri, "data:application/octet-stream;base64,%s", b64);
	char json[4096];
	snprintf(json, sizeof json,
		"{\"asset\":{\"version\":\"2.0\"}%s,\n"
		"\"buffers\":[{\"byteLength\":52,\"uri\":\"%s\"}],\n"
		"\"bufferViews\":[{\"buffer\":0,\"byteOffset\":0,\"byteLength\":48},"
		"{\"buffer\":0,\"byteOffset\":48,\"byteLength\":4}],\n"
		"\"accessors\":[%s,{\"bufferView\":1,\"componentType\":5121,\"count\":4,\"type\":\"SCALAR\"}],\n"
		"\"meshes\":[{\"name\":\"m\",\"primitives\":[{\"attributes\":{\"POSITION\":0},\"indices\":1,\"mode\":5}]}],\n"
		"\"nodes\":[%s],\"scenes\":[{\"nodes\":[0]}]}\n",
		top ? top : "", buffer_uri ? buffer_uri : uri,
		acc0 ? acc0 : "{\"bufferView\":0,\"componentType\":5126,\"count\":4,\"type\":\"VEC3\"}",
		node ? node : "{\"name\":\"door\",\"mesh\":0}");
	free(b64);
	const char *path = tmp_path(name);
	write_file(path, json, strlen(json));
	return path;
}

static void expect_fail(const char *path, kf_error_id id, const char *cause)
{
	kf_scene s;
	kf_error e;
	memset(&e, 0, sizeof e);
	int r = kf_scene_load(path, &s, &e);
	CHECKF(r == -1, "%s loaded", path);
	CHECKF(e.id == id, "%s: id %s, want %s (%s)", path, kf_error_name(e.id), kf_error_name(id), e.msg);
	CHECK_CONTAINS(e.msg, path);
	CHECK_CONTAINS(e.msg, cause);
	CHECK(s.path == NULL && s.mesh_count == 0 && s.node_count == 0 && s.warnings == NULL);
	kf_scene_free(&s);
}

/* A glTF whose nodes form one chain `depth` long (node i's child is i + 1), each named by
 * name_len copies of 'n'. */
static const char *write_chain(const char *name, uint32_t depth, uint32_t name_len)
{
	size_t cap = (size_t)depth * (name_len + 64) + 256, n = 0;
	char *t = malloc(cap);
	REQUIRE(t);
	n += (size_t)snprintf(t + n, cap - n, "{\"asset\": {\"version\": \"2.0\"}, \"nodes\": [");
	for (uint32_t i = 0; i < depth; i++) {
		n += (size_t)snprintf(t + n, cap - n, "%s{\"name\": \"", i ? "," : "");
		memset(t + n, 'n', name_len);
		n += name_len;
		if (i + 1 < depth)
			n += (size_t)snprintf(t + n, cap - n, "\", \"children\": [%u]}", i + 1);
		else
			n += (size_t)snprintf(t + n, cap - n, "\"}");
	}
	n += (size_t)snprintf(t + n, cap - n, "], \"scenes\": [{\"nodes\": [0]}], \"scene\": 0}");
	const char *path = tmp_path(name);
	write_file(path, t, n);
	free(t);
	return path;
}

/* The node hierarchy's limits: KF_MAX_NODE_DEPTH levels load, one more is refused; a node
 * path over KF_MAX_NODE_PATH bytes is refused (each node keeps its whole path: 20,000 levels
 * once took 2.4 GB). */
/* Extensions a diffuse bake has no use for (what Blender's exporter writes on every file) are
 * listed, not warned; one that could change the bake still warns; the files a scene reads
 * besides itself are recorded (none here: the buffer is a data URI). */
static void test_ignored_extensions(void)
{
	const char *p = write_min("ext.gltf", NULL, NULL, NULL, NULL, NULL,
		",\"extensionsUsed\":[\"KHR_materials_specular\",\"KHR_materials_ior\","
		"\"KHR_materials_transmission\"]");
	kf_scene s;
	kf_error e = {0};
	REQUIRE(kf_scene_load(p, &s, &e) == 0);
	CHECKF(s.ignored_count == 2 && !strcmp(s.ignored[0], "KHR_materials_specular") &&
		!strcmp(s.ignored[1], "KHR_materials_ior"), "ignored: %u", s.ignored_count);
	CHECKF(s.warning_count == 1 && strstr(s.warnings[0], "KHR_materials_transmission"),
		"%u warnings, first '%s'", s.warning_count, s.warning_count ? s.warnings[0] : "");
	CHECK(s.file_count == 0);
	kf_scene_free(&s);
	/* an external buffer and an image: both read, recorded resolved (what the build hashes
	 * and kiln query rdeps answers for), each once */
	char real[PATH_MAX];
	REQUIRE(kf_scene_load(test_data("gltf-samples/BoxTextured/glTF/BoxTextured.gltf"), &s, &e) == 0);
	CHECKF(s.file_count == 2, "%u files", s.file_count);
	for (uint32_t i = 0; i < s.file_count; i++)
		CHECKF(s.files[i][0] == '/' && realpath(s.files[i], real) && !strcmp(real, s.files[i]),
			"not resolved: %s", s.files[i]);
	CHECK(s.file_count == 2 && strstr(s.files[0], "BoxTextured0.bin") && strstr(s.files[1], "CesiumLogoFlat.png"));
	kf_scene_free(&s);
}

/* KHR_texture_transform: T(offset) R(rotation) S(scale) as the extension defines, worked by
 * hand for offset (0.25, 0.5), rotation pi/2, scale (2, 3): [cos*sx, sin*sy, ox; -sin*sx,
 * cos*sy, oy] = [0, 3, 0.25; -2, 0, 0.5]; texCoord replaces the set; bad values are refused
 * naming the material. No warning: the extension is supported. */
static void test_texture_transform(void)
{
	static const char png1x1[] = "iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mP8z8BQDwAEhQGAhKmMIQAAAABJRU5ErkJggg==";
	for (int bad = 0; bad < 3; bad++) {
		static const char *xf[3] = {
			"{\"offset\":[0.25,0.5],\"rotation\":1.5707963267948966,\"scale\":[2,3],\"texCoord\":1}",
			"{\"rotation\":\"quarter\"}",
			"{\"offset\":[1]}" };
		char top[2048];
		snprintf(top, sizeof top, ",\"extensionsUsed\":[\"KHR_texture_transform\"],"
			"\"images\":[{\"uri\":\"data:image/png;base64,%s\"}],\"textures\":[{\"source\":0}],"
			"\"materials\":[{\"name\":\"atlas\",\"pbrMetallicRoughness\":{\"baseColorTexture\":"
			"{\"index\":0,\"extensions\":{\"KHR_texture_transform\":%s}}}}]", png1x1, xf[bad]);
		const char *p = write_min("xform.gltf", NULL, NULL, NULL, NULL, NULL, top);
		kf_scene sc;
		kf_error e = {0};
		int rc = kf_scene_load(p, &sc, &e);
		if (bad) {
			CHECKF(rc != 0 && e.id == KF_ERR_SCHEMA && strstr(e.msg, "material 'atlas'") &&
				strstr(e.msg, "KHR_texture_transform"), "bad transform %d: rc %d '%s'", bad, rc, e.msg);
			kf_scene_free(&sc);
			continue;
		}
		REQUIRE(rc == 0);
		REQUIRE(sc.material_count == 1);
		const kf_texture_ref *t = &sc.materials[0].base_color_texture;
		float want[6] = {0, 3, 0.25f, -2, 0, 0.5f};
		CHECK(t->has_transform && t->texcoord == 1 && t->image == 0);
		for (int i = 0; i < 6; i++)
			CHECKF(fabs(t->transform[i] - want[i]) < 1e-6, "transform[%d] %g, want %g", i,
				t->transform[i], want[i]);
		CHECKF(sc.warning_count == 0, "a warning: %s", sc.warning_count ? sc.warnings[0] : "");
		kf_scene_free(&sc);
	}
}

/* alphaMode and alphaCutoff: glTF's defaults (OPAQUE, 0.5), MASK with its cutoff, BLEND; an
 * unknown mode or a negative cutoff is an error naming the material. */
static void test_alpha_modes(void)
{
	const char *top = ",\"materials\":[{\"name\":\"plain\"},{\"name\":\"leaf\",\"alphaMode\":\"MASK\","
		"\"alphaCutoff\":0.3},{\"name\":\"glass\",\"alphaMode\":\"BLEND\"}]";
	const char *p = write_min("alpha.gltf", NULL, NULL, NULL, NULL, NULL, top);
	kf_scene sc;
	kf_error e = {0};
	REQUIRE(kf_scene_load(p, &sc, &e) == 0);
	REQUIRE(sc.material_count == 3);
	CHECK(sc.materials[0].alpha_mode == KF_ALPHA_OPAQUE && fabsf(sc.materials[0].alpha_cutoff - 0.5f) < 1e-7f);
	CHECK(sc.materials[1].alpha_mode == KF_ALPHA_MASK && fabsf(sc.materials[1].alpha_cutoff - 0.3f) < 1e-7f);
	CHECK(sc.materials[2].alpha_mode == KF_ALPHA_BLEND);
	CHECKF(sc.warning_count == 0, "a warning: %s", sc.warning_count ? sc.warnings[0] : "");
	kf_scene_free(&sc);
	p = write_min("alpha_bad.gltf", NULL, NULL, NULL, NULL, NULL,
		",\"materials\":[{\"name\":\"fence\",\"alphaMode\":\"CUTOUT\"}]");
	expect_fail(p, KF_ERR_SCHEMA, "material 'fence': alphaMode \"CUTOUT\" is not OPAQUE, MASK or BLEND");
	p = write_min("alpha_cut.gltf", NULL, NULL, NULL, NULL, NULL,
		",\"materials\":[{\"name\":\"fence\",\"alphaMode\":\"MASK\",\"alphaCutoff\":-1}]");
	expect_fail(p, KF_ERR_SCHEMA, "material 'fence': alphaCutoff -1 must be a number >= 0");
}

static void test_node_limits(void)
{
	kf_scene s;
	kf_error e = {0};
	CHECKF(load(write_chain("deep_ok.gltf", KF_MAX_NODE_DEPTH, 1), &s, &e) == 0, "%s", e.msg);
	CHECK(s.node_count == KF_MAX_NODE_DEPTH);
	kf_scene_free(&s);
	expect_fail(write_chain("deep_bad.gltf", KF_MAX_NODE_DEPTH + 1, 1), KF_ERR_LIMIT,
		"deeper than 256 levels");
	expect_fail(write_chain("deep_20k.gltf", 20000, 1), KF_ERR_LIMIT, "deeper than 256 levels");
	/* 2 levels of 3000-byte names: a 6001-byte path */
	expect_fail(write_chain("long_path.gltf", 2, 3000), KF_ERR_LIMIT, "over the 4096 allowed");
}

static void test_rejects(void)
{
	/* the base file loads, so each reject below fails for its own reason only */
	kf_scene s;
	kf_error e;
	CHECK(load(write_min("ok.gltf", NULL, NULL, NULL, NULL, NULL, NULL), &s, &e) == 0);
	CHECK(s.mesh_count == 1 && s.meshes[0].primitives[0].index_count == 6);
	kf_scene_free(&s);

	expect_fail(tmp_path("no-such-file.gltf"), KF_ERR_MISSING, "No such file");

	const char *bad = tmp_path("bad.gltf");
	const char *txt = "{\"asset\": {\"version\": \"2.0\"},\n  \"nodes\": [}\n";
	write_file(bad, txt, strlen(txt));
	expect_fail(bad, KF_ERR_SYNTAX, "parse error");
	memset(&e, 0, sizeof e);
	kf_scene_load(bad, &s, &e);
	char where[1100];
	snprintf(where, sizeof where, "%s:2:", bad); /* file:line:col of the stray '}' */
	CHECK_CONTAINS(e.msg, where);
	kf_scene_free(&s);

	expect_fail(write_min("nobuf.gltf", NULL, NULL, NULL, "nothere.bin", NULL, NULL),
		KF_ERR_MISSING, "nothere.bin");

	expect_fail(write_min("acc.gltf", NULL, NULL,
		"{\"bufferView\":0,\"componentType\":5126,\"count\":5,\"type\":\"VEC3\"}", NULL, NULL,
		NULL), KF_ERR_CORRUPT, "bufferView 0");

	unsigned char ind[4] = {0, 1, 7, 3};
	expect_fail(write_min("index.gltf", ind, NULL, NULL, NULL, NULL, NULL), KF_ERR_CORRUPT,
		"index 7 at position 2 is out of range (4 vertices)");

	float nanpos[12] = {0, 0, 0, 1, 0, 0, 0, NAN, 0, 1, 1, 0};
	expect_fail(write_min("nan.gltf", NULL, nanpos, NULL, NULL, NULL, NULL), KF_ERR_TRANSFORM,
		"vertex 2 is not finite");

	expect_fail(write_min("kiln-type.gltf", NULL, NULL, NULL, NULL,
		"{\"name\":\"door\",\"mesh\":0,\"extras\":{\"kiln\":{\"two_sided\":\"yes\"}}}", NULL),
		KF_ERR_SCHEMA, "node 'door': kiln.two_sided must be a boolean");
	expect_fail(write_min("kiln-ref.gltf", NULL, NULL, NULL, NULL,
		"{\"name\":\"door\",\"extras\":{\"kiln\":{\"ref\":3}}}", NULL),
		KF_ERR_SCHEMA, "kiln.ref must be a string");
	expect_fail(write_min("kiln-key.gltf", NULL, NULL, NULL, NULL,
		"{\"name\":\"door\",\"extras\":{\"kiln\":{\"two_side\":true}}}", NULL),
		KF_ERR_SCHEMA, "unknown key kiln.two_side (did you mean 'two_sided'?)");
	/* a Draco GLB whose "buffers" key is misspelt: tinygltf bound a reference to a missing
	 * buffer and crashed (#21); the indices are checked before it runs */
	{
		FILE *f = fopen(test_data("gltf-samples/Duck/glTF-Draco/Duck.glb"), "rb");
		REQUIRE(f != NULL);
		static unsigned char glb[1 << 20];
		size_t n = fread(glb, 1, sizeof glb, f);
		fclose(f);
		unsigned char *k = memmem(glb, n, "\"buffers\"", 9);
		REQUIRE(k != NULL);
		k[1] = '&';
		const char *badp = tmp_path("bad_buffers.glb");
		f = fopen(badp, "wb");
		REQUIRE(f && fwrite(glb, 1, n, f) == n);
		fclose(f);
		expect_fail(badp, KF_ERR_SCHEMA, "bufferViews[0].buffer is 0, but there are 0 buffers");
		unlink(badp);
		/* a primitive's attribute naming an accessor that is not there */
		const char *attr = "{\"asset\":{\"version\":\"2.0\"},\"scene\":0,\"scenes\":[{\"nodes\":[0]}],"
			"\"nodes\":[{\"name\":\"t\",\"mesh\":0}],"
			"\"meshes\":[{\"primitives\":[{\"attributes\":{\"POSITION\":5}}]}]}";
		const char *attrp = tmp_path("bad_attribute.gltf");
		write_file(attrp, attr, strlen(attr));
		expect_fail(attrp, KF_ERR_SCHEMA, "meshes[0].primitives[0].attributes.POSITION is 5, but there are 0 accessors");
		unlink(attrp);
	}
	/* the manifest's typo model (formats/suggest.h): a swap is one step, a prefix is a hint */
	expect_fail(write_min("kiln-swap.gltf", NULL, NULL, NULL, NULL,
		"{\"name\":\"door\",\"extras\":{\"kiln\":{\"bake_onyl\":true}}}", NULL),
		KF_ERR_SCHEMA, "unknown key kiln.bake_onyl (did you mean 'bake_only'?)");
	expect_fail(write_min("kiln-prefix.gltf", NULL, NULL, NULL, NULL,
		"{\"name\":\"door\",\"extras\":{\"kiln\":{\"categ\":\"fx\"}}}", NULL),
		KF_ERR_SCHEMA, "unknown key kiln.categ (did you mean 'category'?)");
	/* a component type glTF does not have: tinygltf sizes buffers by it (-1 a component: a Draco
	 * primitive of 35 KB became 4 GB, found by fuzzing) */
	expect_fail(write_min("ctype.gltf", NULL, NULL,
		"{\"bufferView\":0,\"componentType\":5127,\"count\":4,\"type\":\"VEC3\"}", NULL, NULL, NULL),
		KF_ERR_SCHEMA, "accessors[0].componentType is 5127, not a glTF component type");
	expect_fail(write_min("required.gltf", NULL, NULL, NULL, NULL, NULL,
		",\"extensionsUsed\":[\"KHR_texture_basisu\"],\"extensionsRequired\":[\"KHR_texture_basisu\"]"),
		KF_ERR_SCHEMA, "KHR_texture_basisu");

	/* a GLB cut short anywhere never loads and never reads past what it has */
	size_t n = 0;
	unsigned char *glb = read_all(test_data("gltf-samples/Box/glTF-Draco/Box.glb"), &n);
	REQUIRE(glb && n > 100);
	const char *cut = tmp_path("cut.glb");
	int loaded = 0;
	for (size_t len = 0; len < n; len += 7) {
		write_file(cut, glb, len);
		memset(&e, 0, sizeof e);
		if (kf_scene_load(cut, &s, &e) == 0)
			loaded++;
		else
			CHECK_CONTAINS(e.msg, cut);
		kf_scene_free(&s);
	}
	CHECK(loaded == 0);
	free(glb);
	unlink(cut);
}

static int remove_entry(const char *p, const struct stat *st, int flag, struct FTW *f)
{
	(void)st;
	(void)flag;
	(void)f;
	remove(p);
	return 0;
}

int main(void)
{
	const char *t = getenv("TMPDIR");
	snprintf(tmpdir, sizeof tmpdir, "%s/kiln-test-gltf-XXXXXX", t && *t ? t : "/tmp");
	REQUIRE(mkdtemp(tmpdir) != NULL);
	test_samples();
	test_known_facts();
	test_written();
	test_rejects();
	test_node_limits();
	test_ignored_extensions();
	test_texture_transform();
	test_alpha_modes();
	/* remove what the tests wrote: the whole directory (a list of names fell behind the
	 * tests and left a directory a run) */
	if (!getenv("KILN_KEEP_TMP"))
		nftw(tmpdir, remove_entry, 16, FTW_DEPTH | FTW_PHYS);
	return test_finish();
}
