/* test_debug.c - `kiln debug surfels` and `kiln debug lists` (cmd/debug.c, docs/debug.md).
 *
 * A small world: a closed white room (volume "room" inside it) and, 200 m away, a coloured
 * single-sided plate under the open sky (volume "open" above it). The oracle for what the
 * debug views must show is worked out here from the library's stages directly, as
 * pipeline/bake/cpu/bake_cpu.c sets them up (not through the bake_cpu.h helpers cmd/debug.c
 * calls): kp_gather_scene, kp_surfelize_far at the volume's spacing with KP_BAKE_FAR_RATIO and
 * KP_BAKE_FAR_EXTENT region diagonals; the list grid over the region, the voxel centres and
 * every surfel's footprint box, direction K of kp_directions(rays, seed), kp_lists_build.
 *
 * surfels: the GLB is parsed back here byte by byte (header magic, version, length; the JSON
 *   chunk padded with spaces, the BIN chunk; accessors' count, componentType, type, min/max
 *   against the positions in BIN; mode POINTS; buffer and view lengths), the point count must
 *   be kp_surfelize_far's, positions its centroids, COLOR_0 its albedo / n x 0.5 + 0.5
 *   exactly; skyvis is about 1 on the open plate and about 0 in the closed room; lighting is
 *   the hook's outgoing radiance over the printed 99th percentile. The Khronos glTF validator
 *   (npm gltf-validator) checks every GLB where node and npm are installed and it installs;
 *   otherwise that part is skipped and says so.
 * lists: the PNG is the grid's w x h, its colours decode (through the documented heat map,
 *   log scale) to kp_lists_build's start[] differences, green exactly where a list is empty,
 *   and no pixel is red.
 * errors: an unknown volume, a direction out of range, an unwritable path, bad options exit
 *   non-zero naming the object, with nothing written. */
#include <jansson.h>
#include <png.h>
#include <stdbool.h>
#include <stdint.h>
#include <sys/stat.h>

#include "formats/linalg.h"
#include "pipeline/bake/gather.h"
#include "pipeline/bake/lists.h"
#include "pipeline/bake/settings.h"
#include "pipeline/bake/surfel.h"
#include "pipeline/volume/volbake.h"
#include "pipeline/world/index.h"
#include "pipeline/bake/cpu/bake_cpu.h"
#include "run_kiln.h"
#include "test.h"
#include "world_fixture.h"

static const char *dir;

static const char *at(const char *rel)
{
	return fx_path(dir, rel);
}

static bool exists(const char *rel)
{
	return fx_exists(dir, rel);
}

/* A glTF of one quad [-2, 2]^2 at y = 0, normal +y, single-sided, base colour (r, g, b) and
 * emission (0.5, 0.25, 0.1), in a node at translation (tx, 0, 0). */
static void write_plate(const char *rel, float r, float g, float b, float tx)
{
	float v[12] = {-2, 0, -2, -2, 0, 2, 2, 0, 2, 2, 0, -2};
	float n[12] = {0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 1, 0};
	uint16_t idx[6] = {0, 1, 2, 0, 2, 3};
	uint8_t buf[48 + 48 + 12];
	memcpy(buf, v, 48);
	memcpy(buf + 48, n, 48);
	memcpy(buf + 96, idx, 12);
	char b64[256];
	fx_b64(buf, sizeof buf, b64);
	fx_write(dir, rel,
		"{\"asset\": {\"version\": \"2.0\"},\n"
		" \"buffers\": [{\"byteLength\": 108, \"uri\": \"data:application/octet-stream;base64,%s\"}],\n"
		" \"bufferViews\": [{\"buffer\": 0, \"byteOffset\": 0, \"byteLength\": 48},\n"
		"   {\"buffer\": 0, \"byteOffset\": 48, \"byteLength\": 48},\n"
		"   {\"buffer\": 0, \"byteOffset\": 96, \"byteLength\": 12}],\n"
		" \"accessors\": [{\"bufferView\": 0, \"componentType\": 5126, \"count\": 4, \"type\": \"VEC3\",\n"
		"   \"min\": [-2, 0, -2], \"max\": [2, 0, 2]},\n"
		"   {\"bufferView\": 1, \"componentType\": 5126, \"count\": 4, \"type\": \"VEC3\"},\n"
		"   {\"bufferView\": 2, \"componentType\": 5123, \"count\": 6, \"type\": \"SCALAR\"}],\n"
		" \"materials\": [{\"pbrMetallicRoughness\": {\"baseColorFactor\": [%g, %g, %g, 1]},\n"
		"   \"emissiveFactor\": [0.5, 0.25, 0.1]}],\n"
		" \"meshes\": [{\"name\": \"plate\", \"primitives\": [{\"attributes\": {\"POSITION\": 0,"
		" \"NORMAL\": 1}, \"indices\": 2, \"material\": 0}]}],\n"
		" \"nodes\": [{\"name\": \"plate\", \"mesh\": 0, \"translation\": [%g, 0, 0]}],\n"
		" \"scenes\": [{\"nodes\": [0]}], \"scene\": 0}\n", b64, r, g, b, tx);
}

/* ---- the oracle: the bake's surfels and lists, from the stages ---- */

typedef struct oracle {
	kp_world w;
	kp_index ix;
	kp_bake_scene scene[2];
	kp_bake_options bo[2];
	kp_surfels s[2];
	double spacing[2];
	double *pts[2];
	uint32_t np[2];
} oracle;

static int32_t volume_named(const kp_world *w, const char *name)
{
	for (uint32_t v = 0; v < w->volume_count; v++)
		if (strcmp(w->volumes[v].name, name) == 0)
			return (int32_t)v;
	return -1;
}

static void oracle_load(oracle *o)
{
	memset(o, 0, sizeof *o);
	const char *m[1] = {at("w.wad.json")};
	kp_world_options wopt = {.root = dir};
	kf_error err = {0};
	REQUIRE(kp_world_load(m, 1, &wopt, &o->w, &err) == 0);
	REQUIRE(kp_index_build(&o->w, &o->ix, &err) == 0);
	const char *names[2] = {"room", "open"};
	for (int k = 0; k < 2; k++) {
		int32_t vi = volume_named(&o->w, names[k]);
		REQUIRE(vi >= 0);
		REQUIRE(kp_gather_scene(&o->w, &o->ix, (uint32_t)vi, &o->scene[k], &err) == 0);
		o->bo[k] = kp_volume_bake_options(&o->w.volumes[vi]);
		o->spacing[k] = o->bo[k].surfel_spacing;
		REQUIRE(o->spacing[k] == 0.25);
		const kf_aabb *r = &o->scene[k].region;
		double extent = KP_BAKE_FAR_EXTENT * kf_v3_len(kf_v3_sub(r->hi, r->lo));
		REQUIRE(kp_surfelize_far(&o->scene[k], o->spacing[k], KP_BAKE_FAR_RATIO, extent, 1, NULL,
			&o->s[k], &err) == 0);
		uint32_t dims[3];
		kp_volume_grid(&o->w.volumes[vi], dims);
		o->pts[k] = kp_volume_points(&o->w.volumes[vi], dims);
		o->np[k] = dims[0] * dims[1] * dims[2];
		REQUIRE(o->pts[k]);
	}
}

static void oracle_free(oracle *o)
{
	for (int k = 0; k < 2; k++) {
		kp_surfels_free(&o->s[k]);
		kp_bake_scene_free(&o->scene[k]);
		free(o->pts[k]);
	}
	kp_index_free(&o->ix);
	kp_world_free(&o->w);
}

/* ---- an independent GLB reader ---- */

typedef struct glb {
	uint8_t *data;
	size_t size;
	json_t *json;
	const uint8_t *bin;
	uint32_t bin_len;
	uint32_t count;
	const float *pos, *col; /* into bin (4-byte aligned by the format) */
} glb;

static uint32_t rd32(const uint8_t *p)
{
	return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static const json_t *accessor(const glb *g, const char *attr)
{
	const json_t *prim = json_array_get(json_object_get(json_array_get(json_object_get(g->json,
		"meshes"), 0), "primitives"), 0);
	const json_t *a = json_object_get(json_object_get(prim, "attributes"), attr);
	return a ? json_array_get(json_object_get(g->json, "accessors"), (size_t)json_integer_value(a)) : NULL;
}

/* The float data of an accessor through its buffer view, or NULL. */
static const float *view_data(const glb *g, const json_t *acc)
{
	const json_t *bv = json_array_get(json_object_get(g->json, "bufferViews"),
		(size_t)json_integer_value(json_object_get(acc, "bufferView")));
	json_int_t off = json_integer_value(json_object_get(bv, "byteOffset")) +
		json_integer_value(json_object_get(acc, "byteOffset"));
	json_int_t len = json_integer_value(json_object_get(bv, "byteLength"));
	json_int_t need = 12 * json_integer_value(json_object_get(acc, "count"));
	CHECKF(json_integer_value(json_object_get(bv, "buffer")) == 0, "one buffer");
	CHECKF(len >= need && off + len <= g->bin_len && off % 4 == 0, "view %lld+%lld of %u",
		(long long)off, (long long)len, g->bin_len);
	if (!(len >= need && off + len <= g->bin_len && off % 4 == 0))
		return NULL;
	return (const float *)(g->bin + off);
}

/* Reads and checks the container, the JSON and the accessors; false when it cannot go on. */
static bool glb_read(const char *rel, glb *g)
{
	memset(g, 0, sizeof *g);
	FILE *f = fopen(at(rel), "rb");
	if (!f)
		return false;
	fseek(f, 0, SEEK_END);
	g->size = (size_t)ftell(f);
	fseek(f, 0, SEEK_SET);
	g->data = malloc(g->size + 1);
	CHECK(fread(g->data, 1, g->size, f) == g->size);
	fclose(f);
	REQUIRE(g->size >= 28);
	const uint8_t *d = g->data;
	CHECKF(memcmp(d, "glTF", 4) == 0, "magic");
	CHECKF(rd32(d + 4) == 2, "version %u", rd32(d + 4));
	CHECKF(rd32(d + 8) == g->size, "length %u, file %zu", rd32(d + 8), g->size);
	uint32_t jl = rd32(d + 12);
	CHECKF(memcmp(d + 16, "JSON", 4) == 0, "first chunk JSON");
	CHECKF(jl % 4 == 0 && 20 + (size_t)jl + 8 <= g->size, "JSON chunk %u", jl);
	if (!(20 + (size_t)jl + 8 <= g->size))
		return false;
	/* the padding is spaces: the chunk parses as it is */
	json_error_t je;
	g->json = json_loadb((const char *)d + 20, jl, 0, &je);
	CHECKF(g->json != NULL, "JSON chunk: %s", je.text);
	if (!g->json)
		return false;
	const uint8_t *bc = d + 20 + jl;
	g->bin_len = rd32(bc);
	CHECKF(memcmp(bc + 4, "BIN\0", 4) == 0, "second chunk BIN");
	CHECKF(g->bin_len % 4 == 0 && 20 + (size_t)jl + 8 + g->bin_len == g->size, "BIN chunk %u",
		g->bin_len);
	if (20 + (size_t)jl + 8 + g->bin_len != g->size)
		return false;
	g->bin = bc + 8;
	json_t *j = g->json;
	CHECK(strcmp(json_string_value(json_object_get(json_object_get(j, "asset"), "version")), "2.0") == 0);
	json_t *buf = json_array_get(json_object_get(j, "buffers"), 0);
	json_int_t bl = json_integer_value(json_object_get(buf, "byteLength"));
	CHECKF(json_array_size(json_object_get(j, "buffers")) == 1 && json_object_get(buf, "uri") == NULL,
		"one buffer, the BIN chunk");
	CHECKF(bl <= g->bin_len && bl + 3 >= g->bin_len, "buffer %lld, BIN %u", (long long)bl, g->bin_len);
	CHECK(json_array_size(json_object_get(j, "meshes")) == 1);
	const json_t *prim = json_array_get(json_object_get(json_array_get(json_object_get(j, "meshes"),
		0), "primitives"), 0);
	CHECKF(json_integer_value(json_object_get(prim, "mode")) == 0 && json_object_get(prim, "mode"),
		"mode POINTS");
	const json_t *pa = accessor(g, "POSITION"), *ca = accessor(g, "COLOR_0");
	REQUIRE(pa && ca);
	g->count = (uint32_t)json_integer_value(json_object_get(pa, "count"));
	CHECK(json_integer_value(json_object_get(ca, "count")) == g->count);
	CHECK(json_integer_value(json_object_get(pa, "componentType")) == 5126);
	CHECK(json_integer_value(json_object_get(ca, "componentType")) == 5126);
	CHECK(strcmp(json_string_value(json_object_get(pa, "type")), "VEC3") == 0);
	CHECK(strcmp(json_string_value(json_object_get(ca, "type")), "VEC3") == 0);
	g->pos = view_data(g, pa);
	g->col = view_data(g, ca);
	if (!g->pos || !g->col)
		return false;
	/* min/max: the positions' own, per component, exactly as floats */
	const json_t *mn = json_object_get(pa, "min"), *mx = json_object_get(pa, "max");
	CHECK(json_array_size(mn) == 3 && json_array_size(mx) == 3);
	for (int k = 0; k < 3; k++) {
		float lo = INFINITY, hi = -INFINITY;
		for (uint32_t i = 0; i < g->count; i++) {
			lo = fminf(lo, g->pos[i * 3 + k]);
			hi = fmaxf(hi, g->pos[i * 3 + k]);
		}
		CHECKF((float)json_number_value(json_array_get(mn, (size_t)k)) == lo, "min[%d] %.9g, %.9g",
			k, json_number_value(json_array_get(mn, (size_t)k)), lo);
		CHECKF((float)json_number_value(json_array_get(mx, (size_t)k)) == hi, "max[%d] %.9g, %.9g",
			k, json_number_value(json_array_get(mx, (size_t)k)), hi);
	}
	for (uint32_t i = 0; i < g->count * 3; i++)
		if (!(g->col[i] >= 0 && g->col[i] <= 1)) {
			CHECKF(false, "colour %u = %g, outside [0, 1]", i, g->col[i]);
			break;
		}
	return true;
}

static void glb_free(glb *g)
{
	json_decref(g->json);
	free(g->data);
}

/* The Khronos validator over a GLB: 1 passed, 0 failed, -1 skipped (the reason printed once). */
static int validate(const char *rel)
{
	static int state; /* 0 unknown, 1 ready, -1 skipped */
	const char *prefix = getenv("KILN_NPM_PREFIX");
	if (state == 0) {
		state = -1;
		if (!prefix)
			printf("gltf-validator: skipped: KILN_NPM_PREFIX not set\n");
		else if (system("command -v node >/dev/null && command -v npm >/dev/null") != 0)
			printf("gltf-validator: skipped: node and npm are not installed\n");
		else {
			char cmd[8192];
			snprintf(cmd, sizeof cmd, "test -f '%s/node_modules/gltf-validator/package.json' || "
				"timeout 300 npm install --prefix '%s' --no-save --no-package-lock --no-audit --no-fund "
				"gltf-validator@2.0.0-dev.3.10 >'%s/npm.log' 2>&1", prefix, prefix, dir);
			if (system(cmd) != 0)
				printf("gltf-validator: skipped: npm could not install gltf-validator@2.0.0-dev.3.10 "
					"(%s/npm.log)\n", dir);
			else
				state = 1;
		}
	}
	if (state < 0)
		return -1;
	fx_write(dir, "validate.cjs",
		"const v = require(process.argv[2] + '/node_modules/gltf-validator');\n"
		"const data = new Uint8Array(require('fs').readFileSync(process.argv[3]));\n"
		"v.validateBytes(data).then(r => {\n"
		"  console.log(JSON.stringify(r.issues));\n"
		"  process.exit(r.issues.numErrors + r.issues.numWarnings ? 1 : 0);\n"
		"}, e => { console.log(String(e)); process.exit(2); });\n");
	char cmd[8192];
	snprintf(cmd, sizeof cmd, "node '%s' '%s' '%s'", at("validate.cjs"), prefix, at(rel));
	int rc = system(cmd);
	CHECKF(rc == 0, "gltf-validator: %s has errors or warnings", rel);
	return rc == 0;
}

/* ---- surfels ---- */

static void test_surfels(oracle *o)
{
	const char *views[4] = {"albedo", "normal", "skyvis", "lighting"};
	for (int k = 0; k < 2; k++)
		for (int v = 0; v < 4; v++) {
			char args[512], out[64];
			const char *vol = k ? "open" : "w/room";
			snprintf(out, sizeof out, "%s_%s.glb", k ? "open" : "room", views[v]);
			snprintf(args, sizeof args, "debug surfels w.wad.json --volume %s --show %s -o %s", vol,
				views[v], out);
			run_result *r = run(dir, args);
			CHECKF(r->code == 0, "%s: %d %s", args, r->code, r->err);
			CHECK_CONTAINS(r->out, "surfels of volume w/");
			glb g;
			if (!glb_read(out, &g)) {
				CHECKF(false, "%s: unreadable", out);
				glb_free(&g);
				continue;
			}
			const kp_surfels *s = &o->s[k];
			CHECKF(g.count == s->count && s->count > 0, "%s: %u points, kp_surfelize_far %u", out,
				g.count, s->count);
			uint32_t n = g.count < s->count ? g.count : s->count, bad_pos = 0, bad_col = 0;
			for (uint32_t i = 0; i < n; i++)
				for (int c = 0; c < 3; c++) {
					bad_pos += g.pos[i * 3 + c] != s->pos[i * 3 + c];
					float want = -1;
					if (v == 0)
						want = s->albedo[i * 3 + c];
					else if (v == 1)
						want = (float)(s->normal[i * 3 + c] * 0.5 + 0.5);
					if (want >= 0)
						bad_col += fabsf(g.col[i * 3 + c] - want) > 1e-7f;
				}
			CHECKF(bad_pos == 0, "%s: %u positions differ from the surfels'", out, bad_pos);
			CHECKF(bad_col == 0, "%s: %u colours differ from the surfels' %s", out, bad_col, views[v]);
			if (v == 0 && k == 1) /* the plate's colour is in the cloud */
				CHECK_NEAR(g.col[0], 0.8, 1e-6);
			if (v == 2) {
				/* grey; open plate: an open hemisphere of sky (the direction set's sum of
				 * cosines within a few percent of pi); closed room: none */
				double lo = 1e9, hi = -1e9;
				uint32_t grey = 0;
				for (uint32_t i = 0; i < n; i++) {
					lo = fmin(lo, g.col[i * 3]);
					hi = fmax(hi, g.col[i * 3]);
					grey += g.col[i * 3] == g.col[i * 3 + 1] && g.col[i * 3] == g.col[i * 3 + 2];
				}
				CHECK(grey == n);
				if (k == 1)
					CHECKF(lo > 0.9, "open plate: sky visibility %g .. %g", lo, hi);
				else
					CHECKF(hi < 0.01, "closed room: sky visibility up to %g", hi);
			}
			if (v == 3) {
				/* the hook's radiance over the 99th percentile printed */
				kp_bake_cpu_surfel_light l;
				kf_error err = {0};
				REQUIRE(kp_bake_cpu_surfel_light_of(&o->scene[k], o->pts[k], o->np[k], &o->bo[k], NULL,
					&l, &err) == 0);
				CHECK(l.s.count == s->count);
				const char *pp = strstr(r->out, "max(R, G, B) ");
				double p = pp ? strtod(pp + 13, NULL) : -1;
				uint32_t off = 0;
				for (uint32_t i = 0; i < n && i < l.s.count; i++)
					for (int c = 0; c < 3; c++) {
						double want = p > 0 ? fmin(1.0, fmax(0.0, l.lout[i * 4 + c] / p)) : 0;
						off += fabs(g.col[i * 3 + c] - want) > 1e-5;
					}
				CHECKF(off == 0, "%s: %u colours differ from the outgoing radiance over %g", out, off, p);
				if (k == 1) {
					/* the plate glows (0.5, 0.25, 0.1) and sees nothing but sky (black in
					 * RGB): every surfel's radiance is its emission, P = 0.5 */
					CHECK_NEAR(p, 0.5, 1e-6);
					CHECK_NEAR(g.col[0], 1.0, 1e-6);
					CHECK_NEAR(g.col[1], 0.5, 1e-6);
					CHECK_NEAR(g.col[2], 0.2, 1e-6);
				} else
					CHECK_NEAR(p, 0, 0); /* no light in the room: P = 0, all black */
				kp_bake_cpu_surfel_light_free(&l);
			}
			glb_free(&g);
			validate(out);
		}
}

/* ---- lists ---- */

static uint8_t *read_png(const char *rel, uint32_t *w, uint32_t *h)
{
	png_image img;
	memset(&img, 0, sizeof img);
	img.version = PNG_IMAGE_VERSION;
	if (!png_image_begin_read_from_file(&img, at(rel)))
		return NULL;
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

/* The heat map step of a pixel (help: dark blue -> blue -> magenta -> white), or -1. */
static int step_of(const uint8_t *p)
{
	if (p[0] == 0 && p[1] == 0 && p[2] >= 96)
		return p[2] - 96;
	if (p[1] == 0 && p[2] == 255 && p[0] >= 1)
		return 159 + p[0];
	if (p[0] == 255 && p[2] == 255 && p[1] >= 1)
		return 414 + p[1];
	return -1;
}

static void test_lists(oracle *o)
{
	for (int k = 0; k < 2; k++)
		for (uint32_t dir_k = 0; dir_k < 16; dir_k += 5) {
			char args[512], out[64];
			snprintf(out, sizeof out, "lists_%d_%u.png", k, dir_k);
			snprintf(args, sizeof args, "debug lists w.wad.json --volume %s --direction %u -o %s",
				k ? "open" : "room", dir_k, out);
			run_result *r = run(dir, args);
			CHECKF(r->code == 0, "%s: %d %s", args, r->code, r->err);
			/* the grid as bake_cpu.c sets it up */
			const kp_surfels *s = &o->s[k];
			kf_aabb b = o->scene[k].region;
			for (uint32_t p = 0; p < o->np[k]; p++)
				kf_aabb_add(&b, kf_v3(o->pts[k][p * 3], o->pts[k][p * 3 + 1], o->pts[k][p * 3 + 2]));
			for (uint32_t i = 0; i < s->count; i++) {
				const float *q = s->cell + (size_t)i * 3;
				double h = 2.0 * fmax(s->half[i * 2], s->half[i * 2 + 1]);
				kf_aabb_add(&b, kf_v3(q[0] - h, q[1] - h, q[2] - h));
				kf_aabb_add(&b, kf_v3(q[0] + h, q[1] + h, q[2] + h));
			}
			uint32_t rays = 16;
			double dirs[16 * 3];
			uint64_t seed = o->bo[k].seed ? o->bo[k].seed : 1;
			kp_directions(rays, seed, dirs);
			double texel = o->spacing[k] * KP_BAKE_TEXEL_RATIO;
			kp_list_grid g;
			kp_list_grid_init(&g, dirs + dir_k * 3, &b, texel, seed, dir_k);
			kp_lists l;
			kf_error err = {0};
			REQUIRE(kp_lists_alloc(&l, kp_list_grid_max_texels(&b, texel), s->count, &err) == 0);
			REQUIRE(kp_lists_build(&l, &g, s) == 0);
			uint32_t w = 0, h = 0;
			uint8_t *px = read_png(out, &w, &h);
			CHECKF(px && w == g.w && h == g.h, "%s: %ux%u, grid %ux%u", out, w, h, g.w, g.h);
			uint32_t mx = 0;
			for (uint64_t t = 0; t < (uint64_t)g.w * g.h; t++)
				mx = l.start[t + 1] - l.start[t] > mx ? l.start[t + 1] - l.start[t] : mx;
			const char *mp = strstr(r->out, "largest list ");
			CHECKF(mp && strtoul(mp + 13, NULL, 10) == mx, "%s: largest %u: %s", out, mx, r->out);
			CHECKF(mx >= 2 && mx <= 136, "%s: largest list %u (the colours read back up to 136)", out, mx);
			CHECK_CONTAINS(r->out, "out of depth order 0 (red)");
			/* the documented step of each count, and back */
			int count_of[670];
			for (int q = 0; q < 670; q++)
				count_of[q] = -1;
			for (uint32_t c = 1; c <= mx; c++) {
				int st = mx > 1 ? (int)lround(669.0 * log((double)c) / log((double)mx)) : 0;
				CHECK(count_of[st] == -1);
				count_of[st] = (int)c;
			}
			uint64_t wrong = 0, red = 0, green = 0, empty = 0;
			for (uint64_t t = 0; px && w == g.w && h == g.h && t < (uint64_t)g.w * g.h; t++) {
				const uint8_t *p = px + t * 3;
				uint32_t want = l.start[t + 1] - l.start[t];
				bool is_green = p[0] == 0 && p[1] == 255 && p[2] == 0;
				red += p[0] == 255 && p[1] == 0 && p[2] == 0;
				green += is_green;
				empty += want == 0;
				int st = step_of(p);
				int got = is_green ? 0 : st >= 0 && st < 670 ? count_of[st] : -1;
				wrong += got != (int)want;
			}
			CHECKF(wrong == 0, "%s: %llu texels' colours do not decode to their list's count", out,
				(unsigned long long)wrong);
			CHECKF(red == 0, "%s: %llu red texels", out, (unsigned long long)red);
			CHECKF(green == empty && empty > 0, "%s: %llu green, %llu empty lists", out,
				(unsigned long long)green, (unsigned long long)empty);
			free(px);
			kp_lists_free(&l);
		}
}

/* ---- errors ---- */

static void test_errors(void)
{
	run_result *r = run(dir, "debug --help");
	CHECK(r->code == 0);
	CHECK_CONTAINS(r->out, "kiln debug surfels");
	r = run(dir, "debug surfels --help");
	CHECK(r->code == 0);
	CHECK_CONTAINS(r->out, "divided by P = the 99th");
	r = run(dir, "debug lists --help");
	CHECK(r->code == 0);
	CHECK_CONTAINS(r->out, "green (0, 255, 0)");
	CHECK_CONTAINS(r->out, "red (255, 0, 0)");
	r = run(dir, "debug surfels w.wad.json --volume nosuch -o e1.glb");
	CHECKF(r->code == 2, "%d", r->code);
	CHECK_CONTAINS(r->err, "volume 'nosuch': no such volume (volumes: w/room, w/open)");
	CHECK(!exists("e1.glb"));
	r = run(dir, "debug lists w.wad.json --volume room --direction 16 -o e2.png");
	CHECKF(r->code == 2, "%d", r->code);
	CHECK_CONTAINS(r->err, "volume 'w/room': --direction 16: its bake has 16 bounce directions (0 to 15)");
	CHECK(!exists("e2.png"));
	r = run(dir, "debug surfels w.wad.json --volume room -o nodir/e3.glb");
	CHECKF(r->code == 4, "%d %s", r->code, r->err);
	CHECK_CONTAINS(r->err, "nodir/e3.glb");
	r = run(dir, "debug lists w.wad.json --volume room --direction 0 -o nodir/e4.png");
	CHECKF(r->code == 4, "%d %s", r->code, r->err);
	CHECK_CONTAINS(r->err, "nodir/e4.png");
	CHECK(!exists("nodir"));
	r = run(dir, "debug surfels w.wad.json --volume room --show colour -o e5.glb");
	CHECK(r->code == 2);
	CHECK_CONTAINS(r->err, "--show takes albedo, lighting, skyvis or normal, not colour");
	r = run(dir, "debug surfels w.wad.json --volume room");
	CHECK(r->code == 2);
	CHECK_CONTAINS(r->err, "-o PATH");
	r = run(dir, "debug lists w.wad.json --volume room -o e6.png");
	CHECK(r->code == 2);
	CHECK_CONTAINS(r->err, "--direction K");
	r = run(dir, "debug lists w.wad.json --volume room --direction -1 -o e7.png");
	CHECK(r->code == 2);
	r = run(dir, "debug voxels w.wad.json");
	CHECK(r->code == 2);
	CHECK(!exists("e5.glb") && !exists("e6.png") && !exists("e7.png"));
	/* a directory the kernel refuses to create files in */
	r = run(dir, "debug surfels w.wad.json --volume room -o /proc/e8.glb");
	CHECK(r->code == 4);
}

int main(void)
{
	dir = fx_tmpdir();
	fx_write(dir, "kiln.project", "");
	fx_room_gltf(dir, "room.gltf", 1.0f);
	write_plate("plate.gltf", 0.8f, 0.5f, 0.25f, 200);
	fx_write(dir, "w.wad.json",
		"{\"name\": \"w\", \"layers\": [\"room.gltf\", \"plate.gltf\"],\n"
		" \"bake\": {\"rays\": 16, \"surfel_spacing\": 0.25, \"bounces\": 1},\n"
		" \"gi_volumes\": [\n"
		"  {\"name\": \"room\", \"scale\": [0.75, 0.75, 0.75], \"voxel_size\": 0.5},\n"
		"  {\"name\": \"open\", \"translation\": [200, 1, 0], \"scale\": [1.5, 0.75, 1.5],"
		" \"voxel_size\": 0.5}]}\n");
	oracle o;
	oracle_load(&o);
	test_errors();
	test_surfels(&o);
	test_lists(&o);
	oracle_free(&o);
	return test_finish();
}
