/* test_engine_loader.c - an engine's loader, written from the KTX 2.0 specification, index.json
 * (docs/engine.md) and shaders/gi_sample.glsl only: no kiln header, no kiln library. It
 * bakes the sample world (manifests/) with the kiln binary, reads every wad's index.json and
 * sky.json, parses the KTX2 files it lists, uploads them to Vulkan (lavapipe here) with the
 * sampler states index.json names, fills the GiVolume blocks from index.json's constants,
 * runs gi_sample.glsl over all the world's volumes at once (highest priority first) at a few
 * hundred points of every volume, and compares each point with `kiln sample` (the C sampler
 * reading the .kvol containers): the proof that the exported files are complete.
 *
 * Two bakes: the sample world as authored (forest/clearing and truck_lot, house/porch
 * uniform; house/interior variable resolution, 2 x 1 x 2 cells of one 9^3 lattice), and a
 * variant where clearing is variable resolution under a small budget (cells of 3^3 and
 * promoted 5^3 blocks with their own band-1 scale and bias) and truck_lot variable resolution
 * with float storage (band 0 and 1 as R32G32B32A32_SFLOAT, the block table then holding
 * scale 1 and bias 0). The bake settings are the sample world's with fewer rays, bounces and
 * surfels (the outputs' completeness, not the light, is under test).
 *
 * Bounds, as tests/test_glsl_sampler.c states them: per SH component, 3 x 2^-subTexelPrecisionBits
 * times the spread of the 8 texels the filter blends (found here from the exported indirection
 * and atlas), plus 1.5 8-bit steps of the block's band-1 scale for UNORM band 1, plus float
 * rounding (2e-6 relative + 1e-6); irradiance within the same bounds carried through its
 * (linear) formulas. Points whose sample point lies within 1e-4 (local units) of a box face,
 * or of a cell face of the volume serving it, are not compared (float and double may choose
 * differently there), as in the GLSL test. The volume the shader picks must be the one kiln
 * sample names.
 *
 * KILN_ASAN (the sanitizer build, about ten times slower): coarser bakes and fewer points,
 * the same assertions. */
#include "vk_keep_loaded.h"
#include <jansson.h>
#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include <vulkan/vulkan.h>

#include "engine_loader_test_spv.h"
#include "test.h"

/* the shader's MAX_VOLUMES: 6 samplers a volume, and Vulkan promises 16 a stage (lavapipe 32) */
enum { MAX_VOLUMES = 5, RESULT_VEC4 = 6 };

static bool g_small; /* KILN_ASAN */

/* ---- small helpers ---- */

static uint64_t rng = 0x9E3779B97F4A7C15ull;
static double urand(void)
{
	rng ^= rng << 13; rng ^= rng >> 7; rng ^= rng << 17;
	return (double)(rng >> 11) / 9007199254740992.0;
}

static uint8_t *slurp(const char *path, size_t *len)
{
	FILE *f = fopen(path, "rb");
	if (!f)
		return NULL;
	fseek(f, 0, SEEK_END);
	long n = ftell(f);
	fseek(f, 0, SEEK_SET);
	uint8_t *b = malloc((size_t)n + 1);
	if (b && fread(b, 1, (size_t)n, f) != (size_t)n) {
		free(b);
		b = NULL;
	}
	fclose(f);
	*len = (size_t)n;
	return b;
}

static void sh_run(const char *cmd)
{
	int rc = system(cmd);
	CHECKF(rc == 0, "'%s' exited %d", cmd, rc);
	REQUIRE(rc == 0);
}

static uint32_t rd32(const uint8_t *p) { return p[0] | p[1] << 8 | p[2] << 16 | (uint32_t)p[3] << 24; }
static uint64_t rd64(const uint8_t *p) { return rd32(p) | (uint64_t)rd32(p + 4) << 32; }

static float half_to_float(uint16_t h)
{
	uint32_t s = (uint32_t)(h >> 15) << 31, e = (h >> 10) & 31, m = h & 1023;
	float f;
	if (e == 0)
		f = ldexpf((float)m, -24); /* zero and subnormals */
	else if (e == 31)
		f = m ? NAN : INFINITY;
	else
		f = ldexpf((float)(m | 1024), (int)e - 25);
	return s ? -f : f;
}

/* ---- the world's manifests, with smaller bake settings ---- */

static json_t *load_json(const char *path)
{
	json_error_t je;
	json_t *j = json_load_file(path, 0, &je);
	CHECKF(j != NULL, "%s:%d: %s", path, je.line, je.text);
	REQUIRE(j);
	return j;
}

static void save_json(const char *path, json_t *j)
{
	REQUIRE(json_dump_file(j, path, JSON_INDENT(1) | JSON_REAL_PRECISION(17)) == 0);
	json_decref(j);
}

/* A wad's bake settings made small: fewer surfels, bounces and gather rays than authored
 * (the rays come from --rays); the per-volume overrides (interior's final gather, porch's
 * rays) go. */
static void shrink_wad(const char *path, double surfel_spacing)
{
	json_t *w = load_json(path);
	json_t *bake = json_object_get(w, "bake");
	if (!bake) {
		bake = json_object();
		json_object_set_new(w, "bake", bake);
	}
	json_object_set_new(bake, "surfel_spacing", json_real(surfel_spacing));
	json_object_set_new(bake, "bounces", json_integer(g_small ? 1 : 2));
	json_object_set_new(bake, "final_gather_rays", json_integer(g_small ? 16 : 32));
	size_t i;
	json_t *v;
	json_array_foreach(json_object_get(w, "gi_volumes"), i, v)
		json_object_del(v, "bake");
	save_json(path, w);
}

/* dir/manifests: a copy of the sample world; variant: clearing and truck_lot variable
 * resolution (above). */
static void make_world(const char *dir, bool variant)
{
	char cmd[8192], p[4096];
	snprintf(cmd, sizeof cmd, "mkdir -p '%s' && cp -r '%s/manifests' '%s/'", dir,
		getenv("KILN_SOURCE_DIR"), dir);
	sh_run(cmd);
	snprintf(p, sizeof p, "%s/manifests/forest/forest.wad.json", dir);
	shrink_wad(p, g_small ? 0.8 : 0.5);
	snprintf(p, sizeof p, "%s/manifests/house/house.wad.json", dir);
	shrink_wad(p, g_small ? 0.4 : 0.25);
	if (!variant)
		return;
	snprintf(p, sizeof p, "%s/manifests/forest/forest.wad.json", dir);
	json_t *w = load_json(p);
	size_t i;
	json_t *v;
	int found = 0;
	json_array_foreach(json_object_get(w, "gi_volumes"), i, v)
		if (strcmp(json_string_value(json_object_get(v, "name")), "clearing") == 0) {
			json_object_set_new(v, "variable_resolution", json_true());
			json_object_set_new(v, "memory_budget", json_integer(40000));
			found++;
		}
	REQUIRE(found == 1);
	save_json(p, w);
	/* truck_lot is authored in the art layer's glTF extras */
	snprintf(p, sizeof p, "%s/manifests/forest/forest_art.gltf", dir);
	json_t *g = load_json(p);
	found = 0;
	json_array_foreach(json_object_get(g, "nodes"), i, v) {
		json_t *gv = json_object_get(json_object_get(json_object_get(v, "extras"), "kiln"), "gi_volume");
		if (!gv)
			continue;
		json_object_set_new(gv, "variable_resolution", json_true());
		json_object_set_new(gv, "compression", json_false());
		json_object_set_new(gv, "band0_float32", json_true());
		found++;
	}
	REQUIRE(found == 1);
	save_json(p, g);
}

static void bake(const char *dir)
{
	char cmd[8192];
	snprintf(cmd, sizeof cmd, "cd '%s' && '%s' bake -q --rays %d --threads 2 -o out "
		"manifests/forest/forest.wad.json 2> bake.err || { cat bake.err >&2; exit 1; }", dir,
		getenv("KILN_BIN"), g_small ? 8 : 16);
	sh_run(cmd);
}

/* ---- KTX 2.0 (the specification's File Structure, Index, DFD and Key/Value Data) ---- */

typedef struct ktx {
	uint8_t *file;
	size_t size;
	uint32_t vk_format, type_size, w, h, d;
	const uint8_t *level;
	uint64_t level_length;
	uint32_t texel_bytes;
	char role[32], coefficient[8], atlas[64], cells[64];
} ktx;

/* Reads path as an engine would; NULL, or what is wrong. */
static const char *ktx_load(const char *path, ktx *k)
{
	static const uint8_t id[12] = {0xAB, 'K', 'T', 'X', ' ', '2', '0', 0xBB, '\r', '\n', 0x1A, '\n'};
	memset(k, 0, sizeof *k);
	k->file = slurp(path, &k->size);
	const uint8_t *f = k->file;
	if (!f)
		return "cannot read";
	if (k->size < 104 || memcmp(f, id, 12))
		return "not a KTX 2.0 file";
	k->vk_format = rd32(f + 12);
	k->type_size = rd32(f + 16);
	k->w = rd32(f + 20); k->h = rd32(f + 24); k->d = rd32(f + 28);
	if (rd32(f + 32) > 1 || rd32(f + 36) != 1)
		return "an array or a cube map";
	if (rd32(f + 40) > 1)
		return "more than one mip level (the shader reads level 0 only)";
	if (rd32(f + 44) != 0)
		return "supercompressed";
	uint32_t channels;
	switch (k->vk_format) {
	case VK_FORMAT_R8G8B8A8_UNORM: k->texel_bytes = 4; channels = 4; break;
	case VK_FORMAT_R16G16B16A16_SFLOAT: k->texel_bytes = 8; channels = 4; break;
	case VK_FORMAT_R32G32B32A32_SFLOAT: k->texel_bytes = 16; channels = 4; break;
	case VK_FORMAT_R32_UINT: k->texel_bytes = 4; channels = 1; break;
	default: return "a vkFormat this loader does not know";
	}
	if (k->type_size != k->texel_bytes / channels)
		return "typeSize";
	/* the DFD's basic block must agree with the vkFormat: bytesPlane0, one sample a channel */
	uint32_t dfd_off = rd32(f + 48), dfd_len = rd32(f + 52);
	if (dfd_off > k->size || dfd_len > k->size - dfd_off || dfd_len < 4 + 24)
		return "DFD out of the file";
	const uint8_t *b = f + dfd_off + 4;
	if ((rd32(b) & 0x1ffff) != 0 || rd32(b + 4) >> 16 != 24 + 16 * channels || b[16] != k->texel_bytes)
		return "DFD basic block";
	for (uint32_t s = 0; s < channels; s++) {
		uint32_t w0 = rd32(b + 24 + 16 * s);
		if ((w0 & 0xffff) != s * 8 * k->type_size || ((w0 >> 16) & 0xff) != 8 * k->type_size - 1)
			return "DFD sample";
	}
	/* key/value data: UTF-8 keys, NUL, value; padded to 4 */
	uint32_t kvd_off = rd32(f + 56), kvd_len = rd32(f + 60);
	if (kvd_off > k->size || kvd_len > k->size - kvd_off)
		return "key/value data out of the file";
	for (const uint8_t *p = f + kvd_off, *end = p + kvd_len; p + 4 <= end;) {
		uint32_t len = rd32(p);
		if (len > (size_t)(end - p) - 4)
			return "key/value entry";
		const char *key = (const char *)p + 4;
		size_t kl = strnlen(key, len);
		if (kl == len)
			return "key/value key";
		const char *val = key + kl + 1;
		size_t vl = len - kl - 1;
		char *dst = !strcmp(key, "kiln.role") ? k->role : !strcmp(key, "kiln.coefficient") ?
			k->coefficient : !strcmp(key, "kiln.atlas") ? k->atlas : !strcmp(key, "kiln.cells") ?
			k->cells : NULL;
		if (dst && vl > 0 && vl < 32)
			memcpy(dst, val, vl); /* the value's own NUL, or the zeroed end */
		p += 4 + len + (4 - len % 4) % 4;
	}
	uint64_t off = rd64(f + 80);
	k->level_length = rd64(f + 88);
	uint64_t texels = (uint64_t)k->w * (k->h ? k->h : 1) * (k->d ? k->d : 1);
	if (off > k->size || k->level_length > k->size - off || k->level_length != texels * k->texel_bytes)
		return "level 0";
	if (off % k->texel_bytes)
		return "level 0 misaligned";
	k->level = f + off;
	return NULL;
}

/* ---- index.json: the world's volumes ---- */

typedef struct volume {
	char id[128];           /* wad/name, as kiln sample names it */
	int32_t priority;
	uint32_t order;         /* load order: ties of priority */
	double world_to_local[16];
	float scale[3][4], bias[3][4];
	int32_t dims[4], ind[4]; /* GiVolume.dims, GiVolume.indirection */
	float inset;            /* GiVolume.inset */
	double sky[4][3];
	ktx tex[6];             /* sh0..sh3, indirection, blocks (the last two layout 1 only) */
	uint32_t ntex;
	float *decoded;         /* the atlas: 16 floats a texel, band 1 raw (t in [0,1], or float) */
	const uint32_t *entries; /* layout 1: the indirection texels */
	const float *blocks;    /* layout 1: 24 floats a cell */
	int promoted_k;         /* layout 1: a block size other than the most common one, or 0 */
} volume;

static const char *const roles[6] = {"sh0", "sh1", "sh2", "sh3", "indirection", "blocks"};

static void read_floats(json_t *a, size_t n, double *out)
{
	REQUIRE(json_is_array(a) && json_array_size(a) == n);
	for (size_t i = 0; i < n; i++) {
		REQUIRE(json_is_number(json_array_get(a, i)));
		out[i] = json_number_value(json_array_get(a, i));
	}
}

static void read_ints(json_t *a, size_t n, int32_t *out)
{
	REQUIRE(json_is_array(a) && json_array_size(a) == n);
	for (size_t i = 0; i < n; i++) {
		REQUIRE(json_is_integer(json_array_get(a, i)));
		out[i] = (int32_t)json_integer_value(json_array_get(a, i));
	}
}

/* Decodes the atlas to floats (for the bound) and checks the textures' files against
 * index.json: role, format, size, and the files on disk. */
static void load_volume(volume *V, const char *wad_dir, json_t *jv)
{
	json_t *g = json_object_get(jv, "gi_volume"), *texs = json_object_get(jv, "textures");
	CHECKF(g && texs, "%s: no gi_volume or textures in index.json", V->id);
	REQUIRE(g && texs);
	read_floats(json_object_get(g, "world_to_local"), 16, V->world_to_local);
	for (int c = 0; c < 3; c++) {
		double s[4], b[4];
		read_floats(json_array_get(json_object_get(g, "band1_scale"), (size_t)c), 4, s);
		read_floats(json_array_get(json_object_get(g, "band1_bias"), (size_t)c), 4, b);
		for (int ch = 0; ch < 4; ch++) {
			V->scale[c][ch] = (float)s[ch];
			V->bias[c][ch] = (float)b[ch];
			CHECK((double)V->scale[c][ch] == s[ch] && (double)V->bias[c][ch] == b[ch]); /* floats */
		}
	}
	read_ints(json_object_get(g, "dims"), 4, V->dims);
	read_ints(json_object_get(g, "indirection"), 4, V->ind);
	bool l1 = V->ind[3] == 1;
	json_t *ji = json_object_get(g, "inset");
	REQUIRE(json_is_number(ji));
	V->inset = (float)json_number_value(ji);
	CHECKF((double)V->inset == json_number_value(ji) && V->inset >= 0 && V->inset < 0.5f &&
		(l1 || V->inset == 0), "%s: inset %g", V->id, json_number_value(ji)); /* a float */
	CHECK(json_integer_value(json_object_get(jv, "layout")) == (l1 ? 1 : 0));
	/* exactly sh0..sh3, and indirection and blocks for layout 1, in that order */
	V->ntex = (uint32_t)json_array_size(texs);
	CHECKF(V->ntex == (l1 ? 6u : 4u), "%s: %u textures", V->id, V->ntex);
	REQUIRE(V->ntex == (l1 ? 6u : 4u));
	for (uint32_t t = 0; t < V->ntex; t++) {
		json_t *e = json_array_get(texs, t);
		const char *role = json_string_value(json_object_get(e, "role"));
		const char *file = json_string_value(json_object_get(e, "file"));
		REQUIRE(role && file);
		CHECKF(strcmp(role, roles[t]) == 0, "%s: texture %u is '%s'", V->id, t, role);
		char path[8192];
		snprintf(path, sizeof path, "%s/%s", wad_dir, file);
		ktx *k = &V->tex[t];
		const char *why = ktx_load(path, k);
		CHECKF(why == NULL, "%s: %s", path, why);
		REQUIRE(why == NULL);
		/* what index.json says of it is what the file holds */
		CHECK(json_integer_value(json_object_get(e, "vk_format")) == k->vk_format);
		json_t *d = json_object_get(e, "dims");
		bool is2d = strcmp(json_string_value(json_object_get(e, "type")), "2d") == 0;
		CHECK(is2d == (t == 5));
		CHECK(json_array_size(d) == (is2d ? 2u : 3u));
		CHECK(json_integer_value(json_array_get(d, 0)) == k->w &&
			json_integer_value(json_array_get(d, 1)) == k->h && (is2d ? k->d == 0 :
				json_integer_value(json_array_get(d, 2)) == k->d));
		const char *filter = json_string_value(json_object_get(e, "filter"));
		CHECK(filter && strcmp(filter, t < 4 ? "linear" : "nearest") == 0);
		CHECK(strcmp(json_string_value(json_object_get(e, "address")), "clamp_to_edge") == 0);
		/* and the file names what it is */
		if (t < 4)
			CHECK(atoi(k->coefficient) == (int)t && k->coefficient[0] && !k->role[0]);
		else
			CHECKF(strcmp(k->role, roles[t]) == 0, "%s: kiln.role '%s'", path, k->role);
		if (t < 4)
			CHECK((int32_t)k->w == V->dims[0] && (int32_t)k->h == V->dims[1] &&
				(int32_t)k->d == V->dims[2]);
	}
	/* a uniform volume has neither table on disk */
	for (int t = 4; t < 6 && !l1; t++) {
		char path[8192];
		snprintf(path, sizeof path, "%s/%s.%s.ktx2", wad_dir, strchr(V->id, '/') + 1, roles[t]);
		CHECKF(access(path, F_OK) != 0, "%s exists for a uniform volume", path);
	}
	if (l1) {
		const ktx *ki = &V->tex[4], *kb = &V->tex[5];
		CHECK(ki->vk_format == VK_FORMAT_R32_UINT && kb->vk_format == VK_FORMAT_R32G32B32A32_SFLOAT);
		CHECK((int32_t)ki->w == V->ind[0] && (int32_t)ki->h == V->ind[1] && (int32_t)ki->d == V->ind[2]);
		CHECK((int32_t)kb->w == 6 * V->ind[0] && (int32_t)kb->h == V->ind[1] * V->ind[2]);
		char want[64];
		snprintf(want, sizeof want, "%d %d %d", V->dims[0], V->dims[1], V->dims[2]);
		CHECKF(strcmp(ki->atlas, want) == 0, "kiln.atlas '%s', dims %s", ki->atlas, want);
		snprintf(want, sizeof want, "%d %d %d", V->ind[0], V->ind[1], V->ind[2]);
		CHECKF(strcmp(kb->cells, want) == 0, "kiln.cells '%s', cells %s", kb->cells, want);
		V->entries = (const uint32_t *)ki->level; /* little-endian host */
		V->blocks = (const float *)kb->level;
		/* every entry's block lies in the atlas */
		uint32_t ncell = (uint32_t)(V->ind[0] * V->ind[1] * V->ind[2]), count[10] = {0};
		for (uint32_t c = 0; c < ncell; c++) {
			uint32_t e = V->entries[c], k = (1u << (e >> 30)) + 1;
			CHECK((e & 1023u) + k <= (uint32_t)V->dims[0] && ((e >> 10) & 1023u) + k <= (uint32_t)V->dims[1] &&
				((e >> 20) & 1023u) + k <= (uint32_t)V->dims[2]);
			count[k]++;
		}
		int common = 2;
		for (int k = 2; k < 10; k++)
			if (count[k] > count[common])
				common = k;
		for (int k = 2; k < 10; k++)
			if (count[k] && k != common)
				V->promoted_k = k;
	}
	/* the atlas as floats: band 0 decoded, band 1 raw (t for UNORM, as stored for float) */
	size_t n = (size_t)V->dims[0] * V->dims[1] * V->dims[2];
	V->decoded = malloc(n * 16 * sizeof *V->decoded);
	for (int c = 0; c < 4; c++) {
		const ktx *k = &V->tex[c];
		for (size_t i = 0; i < n * 4; i++) {
			float x;
			if (k->vk_format == VK_FORMAT_R16G16B16A16_SFLOAT)
				x = half_to_float((uint16_t)(k->level[2 * i] | k->level[2 * i + 1] << 8));
			else if (k->vk_format == VK_FORMAT_R8G8B8A8_UNORM)
				x = k->level[i] / 255.0f;
			else
				memcpy(&x, k->level + 4 * i, 4);
			V->decoded[(i / 4) * 16 + (size_t)c * 4 + i % 4] = x;
		}
	}
}

typedef struct world {
	volume v[MAX_VOLUMES];
	uint32_t n;
} world;

static int by_priority(const void *a, const void *b)
{
	const volume *x = a, *y = b;
	if (x->priority != y->priority)
		return x->priority > y->priority ? -1 : 1;
	return x->order < y->order ? -1 : x->order > y->order;
}

/* Every wad's index.json under out (the wads named; an engine knows which it loads). */
static void load_world(const char *out, world *W)
{
	static const char *const wads[] = {"forest", "house"};
	memset(W, 0, sizeof *W);
	for (size_t wi = 0; wi < sizeof wads / sizeof wads[0]; wi++) {
		char dir[2048], p[8192];
		snprintf(dir, sizeof dir, "%s/%s", out, wads[wi]);
		snprintf(p, sizeof p, "%s/index.json", dir);
		json_t *idx = load_json(p);
		CHECK(strcmp(json_string_value(json_object_get(idx, "format")), "kiln-wad-index") == 0);
		double sky[4][3] = {{0}};
		const char *skyf = json_string_value(json_object_get(idx, "sky"));
		CHECK(skyf != NULL); /* both sample wads have the day sky */
		if (skyf) {
			snprintf(p, sizeof p, "%s/%s", dir, skyf);
			json_t *s = load_json(p);
			for (size_t c = 0; c < 4; c++)
				read_floats(json_array_get(json_object_get(s, "sh"), c), 3, sky[c]);
			json_decref(s);
		}
		size_t i;
		json_t *jv;
		json_array_foreach(json_object_get(idx, "volumes"), i, jv) {
			CHECK(strcmp(json_string_value(json_object_get(jv, "state")), "ok") == 0);
			REQUIRE(W->n < MAX_VOLUMES);
			volume *V = &W->v[W->n];
			snprintf(V->id, sizeof V->id, "%s/%s", wads[wi], json_string_value(json_object_get(jv, "name")));
			V->priority = (int32_t)json_integer_value(json_object_get(jv, "priority"));
			V->order = W->n;
			memcpy(V->sky, sky, sizeof sky);
			load_volume(V, dir, jv);
			W->n++;
		}
		json_decref(idx);
	}
	qsort(W->v, W->n, sizeof W->v[0], by_priority); /* the shader walks them in this order */
}

static void free_world(world *W)
{
	for (uint32_t i = 0; i < W->n; i++) {
		for (uint32_t t = 0; t < W->v[i].ntex; t++)
			free(W->v[i].tex[t].file);
		free(W->v[i].decoded);
	}
}

/* ---- Vulkan: as tests/test_glsl_sampler.c drives it ---- */

static int validation_messages;

static VKAPI_ATTR VkBool32 VKAPI_CALL on_debug(VkDebugUtilsMessageSeverityFlagBitsEXT sev,
	VkDebugUtilsMessageTypeFlagsEXT type, const VkDebugUtilsMessengerCallbackDataEXT *data,
	void *user)
{
	(void)type; (void)user;
	if (sev & (VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT | VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT)) {
		validation_messages++;
		fprintf(stderr, "validation: %s\n", data->pMessage);
	}
	return VK_FALSE;
}

#define VK(call) do { VkResult r_ = (call); if (r_ != VK_SUCCESS) { \
	fprintf(stderr, "%s:%d: %s failed: %d\n", __FILE__, __LINE__, #call, (int)r_); \
	REQUIRE(r_ == VK_SUCCESS); } } while (0)

typedef struct gpu {
	VkInstance instance;
	VkDebugUtilsMessengerEXT messenger;
	VkPhysicalDevice phys;
	VkPhysicalDeviceProperties props;
	VkPhysicalDeviceMemoryProperties mem;
	VkDevice dev;
	VkQueue queue;
	uint32_t family;
	VkCommandPool pool;
} gpu;

static uint32_t memory_type(const gpu *g, uint32_t bits, VkMemoryPropertyFlags want)
{
	for (uint32_t i = 0; i < g->mem.memoryTypeCount; i++)
		if ((bits & (1u << i)) && (g->mem.memoryTypes[i].propertyFlags & want) == want)
			return i;
	REQUIRE(!"no suitable memory type");
	return 0;
}

static void gpu_init(gpu *g)
{
	memset(g, 0, sizeof *g);
	const char *lvp = "/usr/share/vulkan/icd.d/lvp_icd.x86_64.json";
	if (!getenv("VK_ICD_FILENAMES") && !getenv("VK_DRIVER_FILES") && access(lvp, R_OK) == 0)
		setenv("VK_ICD_FILENAMES", lvp, 0);
	uint32_t nl = 0;
	vkEnumerateInstanceLayerProperties(&nl, NULL);
	VkLayerProperties *layers = calloc(nl + 1, sizeof *layers);
	vkEnumerateInstanceLayerProperties(&nl, layers);
	int have_validation = 0;
	for (uint32_t i = 0; i < nl; i++)
		have_validation |= strcmp(layers[i].layerName, "VK_LAYER_KHRONOS_validation") == 0;
	free(layers);
	uint32_t ne = 0;
	vkEnumerateInstanceExtensionProperties(NULL, &ne, NULL);
	VkExtensionProperties *exts = calloc(ne + 1, sizeof *exts);
	vkEnumerateInstanceExtensionProperties(NULL, &ne, exts);
	int have_debug = have_validation;
	for (uint32_t i = 0; i < ne; i++)
		have_debug |= strcmp(exts[i].extensionName, VK_EXT_DEBUG_UTILS_EXTENSION_NAME) == 0;
	free(exts);
	printf("validation layer: %s\n", have_validation ? "enabled" : "not installed");
	VkDebugUtilsMessengerCreateInfoEXT dbg = {
		.sType = VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CREATE_INFO_EXT,
		.messageSeverity = VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT |
			VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT,
		.messageType = VK_DEBUG_UTILS_MESSAGE_TYPE_GENERAL_BIT_EXT |
			VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT |
			VK_DEBUG_UTILS_MESSAGE_TYPE_PERFORMANCE_BIT_EXT,
		.pfnUserCallback = on_debug,
	};
	const char *layer_names[1] = {"VK_LAYER_KHRONOS_validation"};
	const char *ext_names[1] = {VK_EXT_DEBUG_UTILS_EXTENSION_NAME};
	VkApplicationInfo app = {.sType = VK_STRUCTURE_TYPE_APPLICATION_INFO,
		.pApplicationName = "kiln test_engine_loader", .apiVersion = VK_API_VERSION_1_1};
	VkInstanceCreateInfo ici = {.sType = VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO,
		.pNext = have_debug ? &dbg : NULL, .pApplicationInfo = &app,
		.enabledLayerCount = have_validation ? 1 : 0, .ppEnabledLayerNames = layer_names,
		.enabledExtensionCount = have_debug ? 1 : 0, .ppEnabledExtensionNames = ext_names};
	VkResult r = vkCreateInstance(&ici, NULL, &g->instance);
	CHECKF(r == VK_SUCCESS, "vkCreateInstance failed (%d): no Vulkan driver; lavapipe "
		"(mesa-vulkan-drivers) is expected here", (int)r);
	REQUIRE(r == VK_SUCCESS);
	if (have_debug) {
		PFN_vkCreateDebugUtilsMessengerEXT create = (PFN_vkCreateDebugUtilsMessengerEXT)
			vkGetInstanceProcAddr(g->instance, "vkCreateDebugUtilsMessengerEXT");
		REQUIRE(create);
		VK(create(g->instance, &dbg, NULL, &g->messenger));
	}
	uint32_t nd = 0;
	VK(vkEnumeratePhysicalDevices(g->instance, &nd, NULL));
	REQUIRE(nd > 0);
	VkPhysicalDevice *devs = calloc(nd, sizeof *devs);
	VK(vkEnumeratePhysicalDevices(g->instance, &nd, devs));
	g->phys = devs[0];
	free(devs);
	vkGetPhysicalDeviceProperties(g->phys, &g->props);
	vkGetPhysicalDeviceMemoryProperties(g->phys, &g->mem);
	printf("device: %s, subTexelPrecisionBits %u\n", g->props.deviceName,
		g->props.limits.subTexelPrecisionBits);
	REQUIRE(g->props.limits.maxPerStageDescriptorSamplers >= 6 * MAX_VOLUMES &&
		g->props.limits.maxPerStageDescriptorSampledImages >= 6 * MAX_VOLUMES);
	uint32_t nq = 0;
	vkGetPhysicalDeviceQueueFamilyProperties(g->phys, &nq, NULL);
	VkQueueFamilyProperties *qf = calloc(nq, sizeof *qf);
	vkGetPhysicalDeviceQueueFamilyProperties(g->phys, &nq, qf);
	g->family = UINT32_MAX;
	for (uint32_t i = 0; i < nq && g->family == UINT32_MAX; i++)
		if (qf[i].queueFlags & VK_QUEUE_COMPUTE_BIT)
			g->family = i;
	free(qf);
	REQUIRE(g->family != UINT32_MAX);
	float prio = 1;
	VkDeviceQueueCreateInfo qci = {.sType = VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO,
		.queueFamilyIndex = g->family, .queueCount = 1, .pQueuePriorities = &prio};
	VkDeviceCreateInfo dci = {.sType = VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO,
		.queueCreateInfoCount = 1, .pQueueCreateInfos = &qci};
	VK(vkCreateDevice(g->phys, &dci, NULL, &g->dev));
	vkGetDeviceQueue(g->dev, g->family, 0, &g->queue);
	VkCommandPoolCreateInfo pci = {.sType = VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO,
		.queueFamilyIndex = g->family};
	VK(vkCreateCommandPool(g->dev, &pci, NULL, &g->pool));
}

static void gpu_free(gpu *g)
{
	vkDestroyCommandPool(g->dev, g->pool, NULL);
	vkDestroyDevice(g->dev, NULL);
	if (g->messenger) {
		PFN_vkDestroyDebugUtilsMessengerEXT destroy = (PFN_vkDestroyDebugUtilsMessengerEXT)
			vkGetInstanceProcAddr(g->instance, "vkDestroyDebugUtilsMessengerEXT");
		destroy(g->instance, g->messenger, NULL);
	}
	vkDestroyInstance(g->instance, NULL);
}

typedef struct buffer { VkBuffer buf; VkDeviceMemory mem; void *map; } buffer;

static buffer make_buffer(const gpu *g, VkDeviceSize size, VkBufferUsageFlags usage)
{
	buffer b = {0};
	VkBufferCreateInfo bci = {.sType = VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO, .size = size,
		.usage = usage, .sharingMode = VK_SHARING_MODE_EXCLUSIVE};
	VK(vkCreateBuffer(g->dev, &bci, NULL, &b.buf));
	VkMemoryRequirements mr;
	vkGetBufferMemoryRequirements(g->dev, b.buf, &mr);
	VkMemoryAllocateInfo mai = {.sType = VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO,
		.allocationSize = mr.size, .memoryTypeIndex = memory_type(g, mr.memoryTypeBits,
			VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_COHERENT_BIT)};
	VK(vkAllocateMemory(g->dev, &mai, NULL, &b.mem));
	VK(vkBindBufferMemory(g->dev, b.buf, b.mem, 0));
	VK(vkMapMemory(g->dev, b.mem, 0, VK_WHOLE_SIZE, 0, &b.map));
	return b;
}

static void free_buffer(const gpu *g, buffer *b)
{
	vkDestroyBuffer(g->dev, b->buf, NULL);
	vkFreeMemory(g->dev, b->mem, NULL);
}

/* One sampled image with its level 0 from a KTX2 file (or a 1-texel dummy when k is NULL). */
typedef struct image { VkImage img; VkDeviceMemory mem; VkImageView view; buffer staging;
	VkExtent3D ext; } image;

static image make_image(const gpu *g, VkCommandBuffer cb, const ktx *k, VkFormat dummy_format,
	bool dummy_2d)
{
	image im;
	static const uint8_t zero[16];
	VkFormat fmt = k ? (VkFormat)k->vk_format : dummy_format;
	bool is2d = k ? k->d == 0 : dummy_2d;
	im.ext = k ? (VkExtent3D){k->w, k->h, is2d ? 1 : k->d} : (VkExtent3D){1, 1, 1};
	VkImageCreateInfo ici = {.sType = VK_STRUCTURE_TYPE_IMAGE_CREATE_INFO,
		.imageType = is2d ? VK_IMAGE_TYPE_2D : VK_IMAGE_TYPE_3D, .format = fmt,
		.extent = im.ext, .mipLevels = 1, .arrayLayers = 1,
		.samples = VK_SAMPLE_COUNT_1_BIT, .tiling = VK_IMAGE_TILING_OPTIMAL,
		.usage = VK_IMAGE_USAGE_SAMPLED_BIT | VK_IMAGE_USAGE_TRANSFER_DST_BIT,
		.sharingMode = VK_SHARING_MODE_EXCLUSIVE, .initialLayout = VK_IMAGE_LAYOUT_UNDEFINED};
	VK(vkCreateImage(g->dev, &ici, NULL, &im.img));
	VkMemoryRequirements mr;
	vkGetImageMemoryRequirements(g->dev, im.img, &mr);
	VkMemoryAllocateInfo mai = {.sType = VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO,
		.allocationSize = mr.size, .memoryTypeIndex = memory_type(g, mr.memoryTypeBits, 0)};
	VK(vkAllocateMemory(g->dev, &mai, NULL, &im.mem));
	VK(vkBindImageMemory(g->dev, im.img, im.mem, 0));
	VkImageViewCreateInfo vci = {.sType = VK_STRUCTURE_TYPE_IMAGE_VIEW_CREATE_INFO,
		.image = im.img, .viewType = is2d ? VK_IMAGE_VIEW_TYPE_2D : VK_IMAGE_VIEW_TYPE_3D,
		.format = fmt, .subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1}};
	VK(vkCreateImageView(g->dev, &vci, NULL, &im.view));
	size_t bytes = k ? (size_t)k->level_length : sizeof zero;
	im.staging = make_buffer(g, bytes, VK_BUFFER_USAGE_TRANSFER_SRC_BIT);
	memcpy(im.staging.map, k ? k->level : zero, bytes); /* KTX2 is little-endian, as x86-64 */
	VkImageMemoryBarrier to_dst = {.sType = VK_STRUCTURE_TYPE_IMAGE_MEMORY_BARRIER,
		.dstAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT, .oldLayout = VK_IMAGE_LAYOUT_UNDEFINED,
		.newLayout = VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
		.srcQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED, .dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED,
		.image = im.img, .subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1}};
	vkCmdPipelineBarrier(cb, VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT, VK_PIPELINE_STAGE_TRANSFER_BIT,
		0, 0, NULL, 0, NULL, 1, &to_dst);
	VkBufferImageCopy region = {.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1},
		.imageExtent = im.ext};
	vkCmdCopyBufferToImage(cb, im.staging.buf, im.img, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 1, &region);
	VkImageMemoryBarrier to_read = to_dst;
	to_read.srcAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT;
	to_read.dstAccessMask = VK_ACCESS_SHADER_READ_BIT;
	to_read.oldLayout = VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL;
	to_read.newLayout = VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL;
	vkCmdPipelineBarrier(cb, VK_PIPELINE_STAGE_TRANSFER_BIT, VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT,
		0, 0, NULL, 0, NULL, 1, &to_read);
	return im;
}

static void free_image(const gpu *g, image *im)
{
	vkDestroyImageView(g->dev, im->view, NULL);
	vkDestroyImage(g->dev, im->img, NULL);
	vkFreeMemory(g->dev, im->mem, NULL);
	free_buffer(g, &im->staging);
}

/* std140 images of the shader's blocks */
typedef struct gi_volume_std140 {
	float world_to_local[16];
	float scale[3][4], bias[3][4];
	int32_t dims[4], indirection[4];
	float inset, pad[3]; /* std140 rounds the struct to 16 bytes */
} gi_volume_std140;
_Static_assert(sizeof(gi_volume_std140) == 208 && offsetof(gi_volume_std140, inset) == 192,
	"GiVolume's std140 layout (docs/engine.md)");
typedef struct world_std140 {
	gi_volume_std140 vol[MAX_VOLUMES];
	float sky[MAX_VOLUMES * 4][4];
	uint32_t volume_count, count;
	float normal_offset, pad;
} world_std140;

/* Runs the shader over nq queries (point, normal: 8 floats each) on world W; res gets 24
 * floats a query. */
static void run_shader(gpu *g, const world *W, const float *queries, uint32_t nq, float offset,
	float *res)
{
	VkDevice dev = g->dev;
	VkCommandBufferAllocateInfo cai = {.sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO,
		.commandPool = g->pool, .level = VK_COMMAND_BUFFER_LEVEL_PRIMARY, .commandBufferCount = 1};
	VkCommandBuffer cb;
	VK(vkAllocateCommandBuffers(dev, &cai, &cb));
	VkCommandBufferBeginInfo cbi = {.sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO,
		.flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT};
	VK(vkBeginCommandBuffer(cb, &cbi));
	/* the textures; dummies where a volume has no table and in the unused slots */
	enum { NIMG = MAX_VOLUMES * 6 };
	image im[NIMG];
	for (uint32_t v = 0; v < MAX_VOLUMES; v++) {
		const volume *V = v < W->n ? &W->v[v] : NULL;
		for (int t = 0; t < 6; t++) {
			const ktx *k = V && (uint32_t)t < V->ntex ? &V->tex[t] : NULL;
			im[v * 6 + t] = make_image(g, cb, k, t == 4 ? VK_FORMAT_R32_UINT :
				VK_FORMAT_R32G32B32A32_SFLOAT, t == 5);
		}
	}
	/* the sampler states index.json names: linear, clamp to edge for the SH textures;
	 * nearest for the tables (read with texelFetch; R32_UINT filters no other way) */
	VkSamplerCreateInfo sci = {.sType = VK_STRUCTURE_TYPE_SAMPLER_CREATE_INFO,
		.magFilter = VK_FILTER_LINEAR, .minFilter = VK_FILTER_LINEAR,
		.mipmapMode = VK_SAMPLER_MIPMAP_MODE_NEAREST,
		.addressModeU = VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE,
		.addressModeV = VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE,
		.addressModeW = VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE, .maxLod = 0};
	VkSampler linear, nearest;
	VK(vkCreateSampler(dev, &sci, NULL, &linear));
	sci.magFilter = sci.minFilter = VK_FILTER_NEAREST;
	VK(vkCreateSampler(dev, &sci, NULL, &nearest));
	/* the uniform block: GiVolume from index.json's gi_volume, the wads' skies */
	buffer ubo = make_buffer(g, sizeof(world_std140), VK_BUFFER_USAGE_UNIFORM_BUFFER_BIT);
	world_std140 *P = ubo.map;
	memset(P, 0, sizeof *P);
	for (uint32_t v = 0; v < W->n; v++) {
		const volume *V = &W->v[v];
		for (int i = 0; i < 16; i++)
			P->vol[v].world_to_local[i] = (float)V->world_to_local[i];
		memcpy(P->vol[v].scale, V->scale, sizeof V->scale);
		memcpy(P->vol[v].bias, V->bias, sizeof V->bias);
		memcpy(P->vol[v].dims, V->dims, sizeof V->dims);
		memcpy(P->vol[v].indirection, V->ind, sizeof V->ind);
		P->vol[v].inset = V->inset;
		for (int c = 0; c < 4; c++)
			for (int ch = 0; ch < 3; ch++)
				P->sky[v * 4 + c][ch] = (float)V->sky[c][ch];
	}
	P->volume_count = W->n;
	P->count = nq;
	P->normal_offset = offset;
	buffer qb = make_buffer(g, (VkDeviceSize)nq * 32, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
	buffer rb = make_buffer(g, (VkDeviceSize)nq * RESULT_VEC4 * 16, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
	memcpy(qb.map, queries, (size_t)nq * 32);

	VkDescriptorSetLayoutBinding bind[6] = {
		{0, VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER, 1, VK_SHADER_STAGE_COMPUTE_BIT, NULL},
		{1, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, 1, VK_SHADER_STAGE_COMPUTE_BIT, NULL},
		{2, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, 1, VK_SHADER_STAGE_COMPUTE_BIT, NULL},
		{3, VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, MAX_VOLUMES * 4, VK_SHADER_STAGE_COMPUTE_BIT, NULL},
		{4, VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, MAX_VOLUMES, VK_SHADER_STAGE_COMPUTE_BIT, NULL},
		{5, VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, MAX_VOLUMES, VK_SHADER_STAGE_COMPUTE_BIT, NULL},
	};
	VkDescriptorSetLayoutCreateInfo dli = {.sType = VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO,
		.bindingCount = 6, .pBindings = bind};
	VkDescriptorSetLayout dsl;
	VK(vkCreateDescriptorSetLayout(dev, &dli, NULL, &dsl));
	VkPipelineLayoutCreateInfo pli = {.sType = VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO,
		.setLayoutCount = 1, .pSetLayouts = &dsl};
	VkPipelineLayout pl;
	VK(vkCreatePipelineLayout(dev, &pli, NULL, &pl));
	VkShaderModuleCreateInfo smi = {.sType = VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO,
		.codeSize = sizeof engine_loader_test_spv, .pCode = engine_loader_test_spv};
	VkShaderModule sm;
	VK(vkCreateShaderModule(dev, &smi, NULL, &sm));
	VkComputePipelineCreateInfo cpi = {.sType = VK_STRUCTURE_TYPE_COMPUTE_PIPELINE_CREATE_INFO,
		.stage = {.sType = VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO,
			.stage = VK_SHADER_STAGE_COMPUTE_BIT, .module = sm, .pName = "main"},
		.layout = pl};
	VkPipeline pipe;
	VK(vkCreateComputePipelines(dev, VK_NULL_HANDLE, 1, &cpi, NULL, &pipe));
	VkDescriptorPoolSize sizes[3] = {{VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER, 1},
		{VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, 2}, {VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, NIMG}};
	VkDescriptorPoolCreateInfo dpi = {.sType = VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO,
		.maxSets = 1, .poolSizeCount = 3, .pPoolSizes = sizes};
	VkDescriptorPool dp;
	VK(vkCreateDescriptorPool(dev, &dpi, NULL, &dp));
	VkDescriptorSetAllocateInfo dai = {.sType = VK_STRUCTURE_TYPE_DESCRIPTOR_SET_ALLOCATE_INFO,
		.descriptorPool = dp, .descriptorSetCount = 1, .pSetLayouts = &dsl};
	VkDescriptorSet ds;
	VK(vkAllocateDescriptorSets(dev, &dai, &ds));
	VkDescriptorBufferInfo bi[3] = {{ubo.buf, 0, VK_WHOLE_SIZE}, {qb.buf, 0, VK_WHOLE_SIZE},
		{rb.buf, 0, VK_WHOLE_SIZE}};
	VkDescriptorImageInfo shi[MAX_VOLUMES * 4], indi[MAX_VOLUMES], blki[MAX_VOLUMES];
	for (uint32_t v = 0; v < MAX_VOLUMES; v++) {
		for (int c = 0; c < 4; c++)
			shi[v * 4 + c] = (VkDescriptorImageInfo){linear, im[v * 6 + c].view,
				VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL};
		indi[v] = (VkDescriptorImageInfo){nearest, im[v * 6 + 4].view, VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL};
		blki[v] = (VkDescriptorImageInfo){nearest, im[v * 6 + 5].view, VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL};
	}
	VkWriteDescriptorSet w[6];
	for (uint32_t i = 0; i < 6; i++)
		w[i] = (VkWriteDescriptorSet){.sType = VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET,
			.dstSet = ds, .dstBinding = i, .descriptorCount = bind[i].descriptorCount,
			.descriptorType = bind[i].descriptorType, .pBufferInfo = i < 3 ? &bi[i] : NULL,
			.pImageInfo = i == 3 ? shi : i == 4 ? indi : i == 5 ? blki : NULL};
	vkUpdateDescriptorSets(dev, 6, w, 0, NULL);
	vkCmdBindPipeline(cb, VK_PIPELINE_BIND_POINT_COMPUTE, pipe);
	vkCmdBindDescriptorSets(cb, VK_PIPELINE_BIND_POINT_COMPUTE, pl, 0, 1, &ds, 0, NULL);
	vkCmdDispatch(cb, (nq + 63) / 64, 1, 1);
	VkMemoryBarrier to_host = {.sType = VK_STRUCTURE_TYPE_MEMORY_BARRIER,
		.srcAccessMask = VK_ACCESS_SHADER_WRITE_BIT, .dstAccessMask = VK_ACCESS_HOST_READ_BIT};
	vkCmdPipelineBarrier(cb, VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT, VK_PIPELINE_STAGE_HOST_BIT,
		0, 1, &to_host, 0, NULL, 0, NULL);
	VK(vkEndCommandBuffer(cb));
	VkFenceCreateInfo fci = {.sType = VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
	VkFence fence;
	VK(vkCreateFence(dev, &fci, NULL, &fence));
	VkSubmitInfo si = {.sType = VK_STRUCTURE_TYPE_SUBMIT_INFO, .commandBufferCount = 1,
		.pCommandBuffers = &cb};
	VK(vkQueueSubmit(g->queue, 1, &si, fence));
	VK(vkWaitForFences(dev, 1, &fence, VK_TRUE, UINT64_MAX));
	memcpy(res, rb.map, (size_t)nq * RESULT_VEC4 * 16);

	vkDestroyFence(dev, fence, NULL);
	vkFreeCommandBuffers(dev, g->pool, 1, &cb);
	vkDestroyDescriptorPool(dev, dp, NULL);
	vkDestroyPipeline(dev, pipe, NULL);
	vkDestroyShaderModule(dev, sm, NULL);
	vkDestroyPipelineLayout(dev, pl, NULL);
	vkDestroyDescriptorSetLayout(dev, dsl, NULL);
	free_buffer(g, &ubo);
	free_buffer(g, &qb);
	free_buffer(g, &rb);
	vkDestroySampler(dev, linear, NULL);
	vkDestroySampler(dev, nearest, NULL);
	for (int i = 0; i < NIMG; i++)
		free_image(g, &im[i]);
}

/* ---- kiln sample, the reference ---- */

typedef struct answer {
	bool inside;
	char volume[128];
	double sh[16], bounce[3], vis, total[3];
} answer;

/* One answer's lines (kiln sample's output for one point). */
static void parse_answer(char *text, answer *a)
{
	memset(a, 0, sizeof *a);
	int got = 0;
	for (char *line = strtok(text, "\n"); line; line = strtok(NULL, "\n")) {
		double *x;
		int c;
		if (sscanf(line, "volume: %127s", a->volume) == 1)
			got |= 1;
		else if (sscanf(line, "sh%d:", &c) == 1 && c >= 0 && c < 4) {
			x = a->sh + 4 * c;
			got |= sscanf(line + 4, "%lf %lf %lf %lf", x, x + 1, x + 2, x + 3) == 4 ? 2 << c : 0;
		} else if (sscanf(line, "bounce: %lf %lf %lf", &a->bounce[0], &a->bounce[1], &a->bounce[2]) == 3)
			got |= 32;
		else if (sscanf(line, "sky_visibility: %lf", &a->vis) == 1)
			got |= 64;
		else if (sscanf(line, "irradiance: %lf %lf %lf", &a->total[0], &a->total[1], &a->total[2]) == 3)
			got |= 128;
	}
	a->inside = got == 255 && strcmp(a->volume, "none") != 0;
	CHECKF(got == 255 || (got == 1 && strcmp(a->volume, "none") == 0), "kiln sample printed a "
		"partial answer (%#x)", got);
}

static char *run_capture(const char *cmd, int *status)
{
	FILE *p = popen(cmd, "r");
	REQUIRE(p);
	size_t cap = 1 << 16, len = 0;
	char *buf = malloc(cap);
	for (size_t n; (n = fread(buf + len, 1, cap - len - 1, p)) > 0;) {
		len += n;
		if (cap - len < 4096)
			buf = realloc(buf, cap *= 2);
	}
	buf[len] = 0;
	*status = pclose(p);
	return buf;
}

/* kiln sample OUT --points FILE --offset D for all the queries at once (the one-point form
 * is checked to answer the same for the first few). */
static void kiln_sample_all(const char *dir, const float *q, uint32_t nq, float offset, answer *ans)
{
	char path[2048], cmd[8192];
	snprintf(path, sizeof path, "%s/queries.txt", dir);
	FILE *f = fopen(path, "w");
	REQUIRE(f);
	for (uint32_t i = 0; i < nq; i++) {
		const float *e = q + (size_t)i * 8;
		fprintf(f, "%.9g %.9g %.9g %.9g %.9g %.9g\n", (double)e[0], (double)e[1], (double)e[2],
			(double)e[4], (double)e[5], (double)e[6]);
	}
	fclose(f);
	snprintf(cmd, sizeof cmd, "'%s' sample '%s/out' --points '%s' --offset %.9g", getenv("KILN_BIN"),
		dir, path, (double)offset);
	int st;
	char *all = run_capture(cmd, &st);
	CHECKF(WIFEXITED(st) && WEXITSTATUS(st) <= 1, "kiln sample --points exited %d", st);
	/* answers are separated by an empty line */
	char *at = all;
	uint32_t n = 0, outside = 0;
	while (n < nq && *at) {
		char *end = strstr(at, "\n\n");
		if (end)
			*end = 0;
		char one[4096];
		snprintf(one, sizeof one, "%s\n", at);
		parse_answer(at, &ans[n]);
		outside += !ans[n].inside;
		if (n < 6) { /* the one-point form: the same lines, exit 1 with none */
			const float *e = q + (size_t)n * 8;
			snprintf(cmd, sizeof cmd, "'%s' sample '%s/out' %.9g %.9g %.9g --normal %.9g %.9g %.9g "
				"--offset %.9g 2>/dev/null", getenv("KILN_BIN"), dir, (double)e[0], (double)e[1],
				(double)e[2], (double)e[4], (double)e[5], (double)e[6], (double)offset);
			int st1;
			char *single = run_capture(cmd, &st1);
			if (ans[n].inside)
				CHECKF(strcmp(single, one) == 0 && WEXITSTATUS(st1) == 0, "--points and one point "
					"differ:\n%s---\n%s", one, single);
			else
				CHECK(single[0] == 0 && WEXITSTATUS(st1) == 1);
			free(single);
		}
		n++;
		at = end ? end + 2 : at + strlen(at);
	}
	CHECKF(n == nq, "kiln sample --points answered %u of %u queries", n, nq);
	CHECK(WEXITSTATUS(st) == (outside ? 1 : 0));
	free(all);
}

/* ---- the bound (tests/test_glsl_sampler.c's) from the exported data ---- */

static void local_of(const volume *V, const double p[3], double u[3])
{
	const double *m = V->world_to_local;
	for (int a = 0; a < 3; a++)
		u[a] = m[a] * p[0] + m[4 + a] * p[1] + m[8 + a] * p[2] + m[12 + a];
}

/* The 8 texels (atlas indices) trilinear filtering blends at local u, the cell (layout 1),
 * and the distance of u to an interior cell face, in cells (1 for layout 0). */
static uint32_t filter_texels(const volume *V, const double u[3], size_t texel[8], double *edge)
{
	int32_t i0[3], i1[3];
	uint32_t cell = 0;
	*edge = 1;
	if (V->ind[3] == 1) {
		uint32_t ci[3];
		double t[3];
		for (int a = 0; a < 3; a++) {
			/* the cells' grid: the box less the inset */
			double nc = V->ind[a], r = V->inset;
			double x = fmin(fmax(((u[a] + 1) * 0.5 * nc - r) * (nc / (nc - 2 * r)), 0), nc);
			ci[a] = floor(x) >= nc ? (uint32_t)nc - 1 : (uint32_t)floor(x);
			t[a] = x - ci[a];
			if (x > 0 && x < nc)
				*edge = fmin(*edge, fmin(x - floor(x), 1 - (x - floor(x))));
		}
		cell = (ci[2] * (uint32_t)V->ind[1] + ci[1]) * (uint32_t)V->ind[0] + ci[0];
		uint32_t e = V->entries[cell], iv = 1u << (e >> 30);
		uint32_t off[3] = {e & 1023u, (e >> 10) & 1023u, (e >> 20) & 1023u};
		for (int a = 0; a < 3; a++) {
			double f = floor(t[a] * iv);
			i0[a] = (int32_t)(off[a] + (f > iv - 1 ? iv - 1 : f));
			i1[a] = i0[a] + 1;
		}
	} else {
		for (int a = 0; a < 3; a++) {
			double x = fmin(fmax((u[a] + 1) * 0.5 * V->dims[a] - 0.5, 0), V->dims[a] - 1);
			i0[a] = (int32_t)floor(x);
			i1[a] = i0[a] + 1 < V->dims[a] ? i0[a] + 1 : i0[a];
		}
	}
	for (int c = 0; c < 8; c++)
		texel[c] = ((size_t)(c & 4 ? i1[2] : i0[2]) * V->dims[1] + (c & 2 ? i1[1] : i0[1])) *
			V->dims[0] + (c & 1 ? i1[0] : i0[0]);
	return cell;
}

/* E = pi Y0 L0 + (2 pi / 3) Y1 (L1 n.y + L2 n.z + L3 n.x) per channel, and the sky's through
 * A (docs/outputs.md, formats/shmath.h's product); with absolute = true every coefficient is
 * taken by its magnitude, so that a componentwise bound on sh gives a bound on the result. */
static void irradiance(const double sh[16], const double sky[4][3], const double n[3],
	bool absolute, double bounce[3], double total[3], double *vis)
{
	const double Y0 = 0.28209479177387814, Y1 = 0.48860251190291992, A0 = M_PI, A1 = 2 * M_PI / 3;
	double nx = absolute ? fabs(n[0]) : n[0], ny = absolute ? fabs(n[1]) : n[1],
		nz = absolute ? fabs(n[2]) : n[2];
	double E[4];
	for (int ch = 0; ch < 4; ch++)
		E[ch] = A0 * Y0 * sh[ch] + A1 * Y1 * (sh[4 + ch] * ny + sh[8 + ch] * nz + sh[12 + ch] * nx);
	/* the runtime's rule (docs/engine.md, "Negative irradiance"): each term clamped at 0; not
	 * for the bound (absolute), which clamping, 1-Lipschitz, keeps a bound */
	*vis = absolute || E[3] > 0 ? E[3] : 0;
	for (int ch = 0; ch < 3; ch++) {
		double S[4];
		for (int c = 0; c < 4; c++)
			S[c] = absolute ? fabs(sky[c][ch]) : sky[c][ch];
		double a0 = sh[3], a1 = sh[7], a2 = sh[11], a3 = sh[15];
		double p0 = Y0 * (S[0] * a0 + S[1] * a1 + S[2] * a2 + S[3] * a3);
		double p1 = Y0 * (S[0] * a1 + S[1] * a0), p2 = Y0 * (S[0] * a2 + S[2] * a0),
			p3 = Y0 * (S[0] * a3 + S[3] * a0);
		double es = A0 * Y0 * p0 + A1 * Y1 * (p1 * ny + p2 * nz + p3 * nx);
		bounce[ch] = absolute || E[ch] > 0 ? E[ch] : 0;
		total[ch] = bounce[ch] + (absolute || es > 0 ? es : 0);
	}
}

typedef struct stats {
	uint32_t compared, served[MAX_VOLUMES], in_promoted[MAX_VOLUMES], skipped, bad, pick_mismatch;
	double worst_frac, worst_b1_steps, worst_b0_rel, worst_irr_frac;
} stats;

/* Queries at points of volume `target` of W: mostly inside its box, some beyond its edge
 * voxels' centres and outside it; for a variable-resolution volume a third inside cells whose
 * block size is not the common one. */
static uint32_t make_queries(const world *W, uint32_t target, uint32_t n, float *q)
{
	const volume *V = &W->v[target];
	/* the box transform: the inverse of world_to_local (affine) */
	double inv[16] = {0};
	{
		const double *m = V->world_to_local;
		double a = m[0], b = m[4], c = m[8], d = m[1], e = m[5], f = m[9], g = m[2], h = m[6], k = m[10];
		double det = a * (e * k - f * h) - b * (d * k - f * g) + c * (d * h - e * g);
		double r[9] = {(e * k - f * h) / det, -(b * k - c * h) / det, (b * f - c * e) / det,
			-(d * k - f * g) / det, (a * k - c * g) / det, -(a * f - c * d) / det,
			(d * h - e * g) / det, -(a * h - b * g) / det, (a * e - b * d) / det};
		/* r is row-major: r[row * 3 + col] */
		for (int row = 0; row < 3; row++) {
			for (int col = 0; col < 3; col++)
				inv[col * 4 + row] = r[row * 3 + col];
			inv[12 + row] = -(r[row * 3] * m[12] + r[row * 3 + 1] * m[13] + r[row * 3 + 2] * m[14]);
		}
		inv[15] = 1;
	}
	uint32_t ncell = V->ind[3] == 1 ? (uint32_t)(V->ind[0] * V->ind[1] * V->ind[2]) : 0;
	for (uint32_t i = 0; i < n; i++) {
		double u[3];
		uint32_t cell = UINT32_MAX;
		if (V->promoted_k && i % 3 == 0) {
			/* a cell of the other block size, found from the exported indirection */
			uint32_t start = (uint32_t)(urand() * ncell);
			for (uint32_t s = 0; s < ncell && cell == UINT32_MAX; s++) {
				uint32_t c = (start + s) % ncell, e = V->entries[c];
				if ((int)(1u << (e >> 30)) + 1 == V->promoted_k)
					cell = c;
			}
			uint32_t ci[3] = {cell % (uint32_t)V->ind[0], cell / (uint32_t)V->ind[0] % (uint32_t)V->ind[1],
				cell / (uint32_t)(V->ind[0] * V->ind[1])};
			/* where no higher-priority volume serves the point instead (a few tries) */
			for (int tries = 0; tries < 64; tries++) {
				for (int a = 0; a < 3; a++)
					u[a] = -1 + 2 * (V->inset + (ci[a] + 0.05 + 0.9 * urand()) *
						(1 - 2.0 * V->inset / V->ind[a])) / V->ind[a];
				double p[3];
				for (int a = 0; a < 3; a++)
					p[a] = inv[a] * u[0] + inv[4 + a] * u[1] + inv[8 + a] * u[2] + inv[12 + a];
				bool covered = false;
				for (uint32_t h = 0; h < target; h++) { /* sorted: the ones before are higher */
					double uh[3];
					local_of(&W->v[h], p, uh);
					covered |= fmax(fabs(uh[0]), fmax(fabs(uh[1]), fabs(uh[2]))) < 1.2;
				}
				if (!covered)
					break;
			}
		} else {
			for (int a = 0; a < 3; a++)
				u[a] = urand() * 2.1 - 1.05;
		}
		float *e = q + (size_t)i * 8;
		for (int a = 0; a < 3; a++)
			e[a] = (float)(inv[a] * u[0] + inv[4 + a] * u[1] + inv[8 + a] * u[2] + inv[12 + a]);
		double nn[3], l;
		do {
			for (int a = 0; a < 3; a++)
				nn[a] = urand() * 2 - 1;
			l = sqrt(nn[0] * nn[0] + nn[1] * nn[1] + nn[2] * nn[2]);
		} while (l < 0.1 || l > 1);
		for (int a = 0; a < 3; a++)
			e[4 + a] = (float)(nn[a] / l);
		e[3] = 1;
		e[7] = 0;
	}
	return n;
}

static void compare(const gpu *g, const world *W, const float *q, const float *res, const answer *ans,
	uint32_t nq, float offset, stats *st)
{
	double wprec = ldexp(1.0, -(int)g->props.limits.subTexelPrecisionBits);
	for (uint32_t i = 0; i < nq; i++) {
		const float *e = q + (size_t)i * 8, *r = res + (size_t)i * RESULT_VEC4 * 4;
		/* the sample point as both compute it (the float point, offset in double here) */
		double n[3] = {e[4], e[5], e[6]}, nl = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]), p[3];
		for (int a = 0; a < 3; a++) {
			n[a] /= nl;
			p[a] = e[a] + n[a] * offset;
		}
		/* near any box face, float and double may disagree on containment */
		bool near_face = false;
		for (uint32_t v = 0; v < W->n; v++) {
			double u[3];
			local_of(&W->v[v], p, u);
			double m = fmax(fabs(u[0]), fmax(fabs(u[1]), fabs(u[2])));
			near_face |= fabs(m - 1) < 1e-4;
		}
		if (near_face) {
			st->skipped++;
			continue;
		}
		int hit = (int)r[19];
		int want = -1;
		for (uint32_t v = 0; v < W->n && ans[i].inside; v++)
			if (strcmp(W->v[v].id, ans[i].volume) == 0)
				want = (int)v;
		CHECKF(!ans[i].inside || want >= 0, "kiln sample names '%s', not in any index.json", ans[i].volume);
		if (hit != want) {
			if (st->pick_mismatch++ < 5)
				fprintf(stderr, "query %u (%g %g %g): shader picks %s, kiln sample %s\n", i, p[0], p[1],
					p[2], hit >= 0 ? W->v[hit].id : "none", want >= 0 ? W->v[want].id : "none");
			continue;
		}
		if (hit < 0)
			continue;
		const volume *V = &W->v[hit];
		double u[3], edge;
		size_t tx[8];
		local_of(V, p, u);
		uint32_t cell = filter_texels(V, u, tx, &edge);
		if (edge < 1e-4) { /* on a cell face float and double may pick different blocks */
			st->skipped++;
			continue;
		}
		st->compared++;
		st->served[hit]++;
		if (V->ind[3] == 1 && (int)(1u << (V->entries[cell] >> 30)) + 1 == V->promoted_k)
			st->in_promoted[hit]++;
		/* the decode of band 1: the cell's block (layout 1) or the volume's scale and bias */
		double scale[16], bias[16], step[16];
		for (int k = 0; k < 16; k++) {
			scale[k] = 1;
			bias[k] = 0;
			if (k >= 4) {
				int c = k / 4 - 1, ch = k % 4;
				scale[k] = V->ind[3] == 1 ? V->blocks[(size_t)cell * 24 + c * 4 + ch] : V->scale[c][ch];
				bias[k] = V->ind[3] == 1 ? V->blocks[(size_t)cell * 24 + 12 + c * 4 + ch] : V->bias[c][ch];
			}
			step[k] = k >= 4 && V->tex[k / 4].vk_format == VK_FORMAT_R8G8B8A8_UNORM ? scale[k] / 255 : 0;
		}
		double tol[16], ksh[16];
		for (int k = 0; k < 16; k++) {
			double lo = INFINITY, hi = -INFINITY;
			for (int c = 0; c < 8; c++) {
				double x = bias[k] + scale[k] * V->decoded[tx[c] * 16 + (size_t)k];
				lo = fmin(lo, x);
				hi = fmax(hi, x);
			}
			ksh[k] = ans[i].sh[k];
			tol[k] = 3 * wprec * (hi - lo) + 1.5 * step[k] + 2e-6 * fabs(ksh[k]) + 1e-6;
			double diff = fabs(r[k] - ksh[k]);
			if (diff > tol[k] && st->bad++ < 8)
				fprintf(stderr, "%s query %u component %d: glsl %.9g, kiln sample %.9g (tol %.3g)\n",
					V->id, i, k, (double)r[k], ksh[k], tol[k]);
			st->worst_frac = fmax(st->worst_frac, diff / tol[k]);
			if (step[k] > 0)
				st->worst_b1_steps = fmax(st->worst_b1_steps, diff / step[k]);
			if (k < 4 && ksh[k] != 0)
				st->worst_b0_rel = fmax(st->worst_b0_rel, diff / fabs(ksh[k]));
		}
		/* irradiance: kiln sample's lines against the shader's, within the SH bound carried
		 * through the formulas (and kiln sample's own lines against them on its SH) */
		double b[3], t[3], vis, bt[3], tt[3], vt, ab[3], at[3], av, aksh[16];
		irradiance(ksh, V->sky, n, false, b, t, &vis);
		irradiance(tol, V->sky, n, true, bt, tt, &vt);
		/* kiln sample's own lines from its SH, within the rounding of its 9 printed digits */
		for (int k = 0; k < 16; k++)
			aksh[k] = fabs(ksh[k]);
		irradiance(aksh, V->sky, n, true, ab, at, &av);
		for (int ch = 0; ch < 3; ch++) {
			CHECK_NEAR(b[ch], ans[i].bounce[ch], 2e-8 * ab[ch] + 1e-8 * fabs(b[ch]) + 1e-9);
			CHECK_NEAR(t[ch], ans[i].total[ch], 2e-8 * at[ch] + 1e-8 * fabs(t[ch]) + 1e-9);
			double slack_b = bt[ch] + 1e-5 * fabs(b[ch]), slack_t = tt[ch] + 1e-5 * fabs(t[ch]);
			double fb = fabs(r[16 + ch] - ans[i].bounce[ch]) / slack_b;
			double ft = fabs(r[20 + ch] - ans[i].total[ch]) / slack_t;
			st->worst_irr_frac = fmax(st->worst_irr_frac, fmax(fb, ft));
			if ((fb > 1 || ft > 1) && st->bad++ < 8)
				fprintf(stderr, "%s query %u channel %d: bounce %.9g / %.9g, total %.9g / %.9g\n",
					V->id, i, ch, (double)r[16 + ch], ans[i].bounce[ch], (double)r[20 + ch], ans[i].total[ch]);
		}
		CHECK_NEAR(vis, ans[i].vis, 2e-8 * av + 1e-8 * fabs(vis) + 1e-9);
		double fv = fabs(r[23] - ans[i].vis) / (vt + 1e-5 * fabs(vis));
		st->worst_irr_frac = fmax(st->worst_irr_frac, fv);
		if (fv > 1 && st->bad++ < 8)
			fprintf(stderr, "%s query %u: sky visibility %.9g / %.9g\n", V->id, i, (double)r[23], ans[i].vis);
	}
}

/* One bake: its world loaded as an engine would, the volumes named in `targets` (NULL: all)
 * queried at `per` points each, every answer compared. */
static void run_world(gpu *g, const char *dir, const char *const *targets, uint32_t per)
{
	char out[2048];
	snprintf(out, sizeof out, "%s/out", dir);
	world W;
	load_world(out, &W);
	uint32_t ntarget = 0, tv[MAX_VOLUMES];
	for (uint32_t v = 0; v < W.n; v++) {
		bool want = !targets;
		for (const char *const *t = targets; t && *t; t++)
			want |= strcmp(*t, W.v[v].id) == 0;
		if (want)
			tv[ntarget++] = v;
	}
	uint32_t nq = ntarget * per;
	float *q = malloc((size_t)nq * 8 * sizeof *q), *res = malloc((size_t)nq * RESULT_VEC4 * 16);
	answer *ans = malloc((size_t)nq * sizeof *ans);
	for (uint32_t t = 0; t < ntarget; t++)
		make_queries(&W, tv[t], per, q + (size_t)t * per * 8);
	const float offset = 0.1f;
	run_shader(g, &W, q, nq, offset, res);
	kiln_sample_all(dir, q, nq, offset, ans);
	stats st = {0};
	compare(g, &W, q, res, ans, nq, offset, &st);
	printf("%s: %u queries, %u compared, %u skipped (on a box or cell face); worst %.3f of the "
		"bound; band 1 worst %.3f steps; band 0 worst %.2g relative; irradiance %.3f of its bound\n",
		dir, nq, st.compared, st.skipped, st.worst_frac, st.worst_b1_steps, st.worst_b0_rel,
		st.worst_irr_frac);
	for (uint32_t v = 0; v < W.n; v++) {
		const volume *V = &W.v[v];
		printf("  %-18s layout %d, %s / %s, served %u points", V->id, V->ind[3],
			V->tex[0].vk_format == VK_FORMAT_R16G16B16A16_SFLOAT ? "half" : "float",
			V->tex[1].vk_format == VK_FORMAT_R8G8B8A8_UNORM ? "unorm8" : "float", st.served[v]);
		if (V->promoted_k)
			printf(" (%u in %d^3 blocks)", st.in_promoted[v], V->promoted_k);
		printf("\n");
	}
	CHECKF(st.bad == 0, "%u components outside the bound", st.bad);
	CHECKF(st.pick_mismatch == 0, "%u queries where the shader and kiln sample chose differently",
		st.pick_mismatch);
	/* every queried volume answered at a few hundred points (a fifth under KILN_ASAN), the
	 * promoted blocks among them */
	for (uint32_t t = 0; t < ntarget; t++) {
		const volume *V = &W.v[tv[t]];
		CHECKF(st.served[tv[t]] >= per / 2, "%s served only %u of %u points", V->id,
			st.served[tv[t]], per);
		CHECKF(!V->promoted_k || st.in_promoted[tv[t]] >= per / 8, "%s: %u points in its %d^3 blocks",
			V->id, st.in_promoted[tv[t]], V->promoted_k);
	}
	free(q);
	free(res);
	free(ans);
	free_world(&W);
}

/* The variant's tables hold what they should: clearing's promoted blocks carry their own
 * band-1 scale and bias (so the shader's per-block decode is exercised, not the volume's);
 * truck_lot's float storage carries scale 1 and bias 0 in every cell. */
static void check_variant_tables(const char *dir)
{
	char out[2048];
	snprintf(out, sizeof out, "%s/out", dir);
	world W;
	load_world(out, &W);
	int seen = 0;
	for (uint32_t v = 0; v < W.n; v++) {
		const volume *V = &W.v[v];
		if (strcmp(V->id, "forest/clearing") == 0) {
			seen |= 1;
			CHECK(V->ind[3] == 1 && V->promoted_k != 0);
			CHECK(V->tex[1].vk_format == VK_FORMAT_R8G8B8A8_UNORM);
			uint32_t ncell = (uint32_t)(V->ind[0] * V->ind[1] * V->ind[2]), differ = 0;
			for (uint32_t c = 0; c < ncell; c++)
				differ += memcmp(V->blocks + (size_t)c * 24, V->blocks, 24 * sizeof(float)) != 0;
			CHECKF(differ > 0, "every cell of clearing has the same band-1 scale and bias");
		}
		if (strcmp(V->id, "forest/truck_lot") == 0) {
			seen |= 2;
			CHECK(V->ind[3] == 1);
			CHECK(V->tex[0].vk_format == VK_FORMAT_R32G32B32A32_SFLOAT &&
				V->tex[3].vk_format == VK_FORMAT_R32G32B32A32_SFLOAT);
			uint32_t ncell = (uint32_t)(V->ind[0] * V->ind[1] * V->ind[2]);
			for (uint32_t c = 0; c < ncell; c++)
				for (int k = 0; k < 24; k++)
					CHECK(V->blocks[(size_t)c * 24 + k] == (k < 12 ? 1.0f : 0.0f));
		}
	}
	CHECK(seen == 3);
	free_world(&W);
}

int main(void)
{
	vk_keep_loaded();
	g_small = getenv("KILN_ASAN") != NULL;
	REQUIRE(getenv("KILN_SOURCE_DIR") && getenv("KILN_BIN"));
	char base[] = "/tmp/kiln-engine-XXXXXX";
	REQUIRE(mkdtemp(base));
	char a[256], b[256];
	snprintf(a, sizeof a, "%s/authored", base);
	snprintf(b, sizeof b, "%s/variant", base);
	make_world(a, false);
	make_world(b, true);
	bake(a);
	bake(b);
	gpu g;
	gpu_init(&g);
	uint32_t per = g_small ? 100 : 300;
	run_world(&g, a, NULL, per);
	static const char *const variant[] = {"forest/clearing", "forest/truck_lot", NULL};
	check_variant_tables(b);
	run_world(&g, b, variant, per);
	gpu_free(&g);
	CHECKF(validation_messages == 0, "%d validation messages", validation_messages);
	char cmd[8300];
	snprintf(cmd, sizeof cmd, "rm -rf '%s'", base);
	if (test_failed_ == 0)
		sh_run(cmd);
	else
		fprintf(stderr, "left %s for a look\n", base);
	return test_finish();
}
