/* debug.c - `kiln debug surfels` and `kiln debug lists`: what one GI volume's CPU bake works
 * on, drawn (docs/debug.md, issue #17). Both take the baker's own steps (bake_cpu.h:
 * kp_bake_cpu_surfelize, kp_bake_cpu_list_grid, kp_bake_cpu_surfel_light_of) on the scene
 * kp_gather_scene hands the bake, with the options the volume's settings give
 * (kp_volume_bake_options), so the cloud and the lists are the bake's, not a copy. */
#include <errno.h>
#include <jansson.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "cmd/cmd.h"
#include "formats/alloc.h"
#include "formats/atomic_write.h"
#include "formats/png.h"
#include "pipeline/bake/cpu/bake_cpu.h"
#include "pipeline/bake/gather.h"
#include "pipeline/bake/lists.h"
#include "pipeline/bake/surfel.h"
#include "pipeline/common/buf.h"
#include "pipeline/volume/estimate.h"
#include "pipeline/volume/output.h"
#include "pipeline/volume/varres.h"
#include "pipeline/volume/volbake.h"
#include "pipeline/world/index.h"

static const char help_debug[] =
	"usage: kiln debug surfels WAD... --volume V [--show albedo|lighting|skyvis|normal] -o OUT.glb\n"
	"       kiln debug lists WAD... --volume V --direction K -o OUT.png\n"
	"\n"
	"Draws what one GI volume's CPU bake works on (docs/debug.md): the surfel cloud as a glTF\n"
	"point cloud, or one direction's list texture as a PNG. kiln debug surfels --help and kiln\n"
	"debug lists --help say more.\n";

static const char help_surfels[] =
	"usage: kiln debug surfels WAD... --volume V [--show albedo|lighting|skyvis|normal] -o OUT.glb\n"
	"\n"
	"Writes volume V's surfel cloud, the one its bake cuts (the triangles kp_gather_scene hands\n"
	"the bake, cut at the volume's surfel_spacing, with the far surfels outside its region), as a\n"
	"binary glTF 2.0 point cloud: one mesh of mode POINTS, POSITION (float VEC3: each surfel's\n"
	"ray origin, the centroid of its footprint) and COLOR_0 (float VEC3, linear, in [0, 1]), with\n"
	"an unlit material (KHR_materials_unlit), so a glTF viewer shows the colours as they are.\n"
	"V is wad/volume, or volume when the name is unique.\n"
	"\n"
	"--show albedo    (default) the surfel's albedo as stored: linear RGB, base colour x vertex\n"
	"                 colour x base texture, clamped to [0, 1]\n"
	"--show normal    the surfel's unit normal n as n x 0.5 + 0.5\n"
	"--show lighting  after a bake of the volume's bounce passes (no final gather): each\n"
	"                 surfel's outgoing RGB radiance (emission + albedo / pi x the irradiance of\n"
	"                 the lights and their bounces, sky black), divided by P = the 99th\n"
	"                 percentile (nearest rank) of max(R, G, B) over the surfels, clamped to\n"
	"                 [0, 1], linear (P = 0: all black). Prints P.\n"
	"--show skyvis    after the same bake: grey = the irradiance a uniform white sky of radiance\n"
	"                 1 gives the surfel in the last bounce pass, over pi (1 under an open\n"
	"                 hemisphere, 0 where no sky reaches; bounced sky light included), clamped\n"
	"                 to [0, 1]. A volume baked with bounces 0 runs no pass: all 0.\n"
	"-o OUT.glb       the file to write, atomically: nothing is written on an error\n"
	"--root DIR, --allow-outside-root, --max-instances N: as for kiln check\n"
	"\n"
	"Prints the surfel count and the file. Exit 2 for a bad command line or an unknown\n"
	"volume, 3 invalid input, 4 when OUT cannot be written, 6 out of memory.\n";

static const char help_lists[] =
	"usage: kiln debug lists WAD... --volume V --direction K -o OUT.png\n"
	"\n"
	"Writes the list texture of bounce direction K (0 to the volume's rays - 1) of volume V's\n"
	"bake: the orthographic grid the CPU baker builds for that direction (kp_directions,\n"
	"kp_list_grid_init, kp_lists_build over the bake's surfel cloud), one pixel per texel: pixel\n"
	"(x, y) is texel x along the grid's u axis, y along its v axis, row 0 at the top. A texel's\n"
	"colour, for its list of c entries:\n"
	"  green (0, 255, 0)   c = 0: the list is empty, a ray through it sees sky\n"
	"  red (255, 0, 0)     the list is out of depth order (its keys not strictly increasing):\n"
	"                      a bug; it must never appear (kiln exits 1 when it does)\n"
	"  heat map            c >= 1, log scale: step s = round(669 ln c / ln M) (0 when M = 1),\n"
	"                      M the largest c in the texture (printed), along dark blue (0, 0, 96)\n"
	"                      -> blue (0, 0, 255) -> magenta (255, 0, 255) -> white (255, 255,\n"
	"                      255), one byte a step: s < 159 is (0, 0, 96 + s), s < 414 is\n"
	"                      (s - 159, 0, 255), else (255, s - 414, 255). Cold few, hot many;\n"
	"                      distinct counts have distinct colours (c reads back) while M <= 136.\n"
	"V is wad/volume, or volume when the name is unique. -o OUT.png is written atomically:\n"
	"nothing on an error. --root DIR, --allow-outside-root, --max-instances N: as for kiln check.\n"
	"\n"
	"Prints the grid, the direction, M, the empty and out-of-order texels. Exit 2 for a bad\n"
	"command line, an unknown volume or K out of range, 3 invalid input, 4 when OUT cannot be\n"
	"written, 6 out of memory, 1 when a list is out of order.\n";

enum show { SHOW_ALBEDO, SHOW_NORMAL, SHOW_LIGHTING, SHOW_SKYVIS };
static const char *const show_names[] = { "albedo", "normal", "lighting", "skyvis" };

typedef struct dbg_args {
	const char *sub;
	const char *volume, *out;
	int show;
	int64_t direction; /* -1: not given */
} dbg_args;

static int parse_extra(void *user, int argc, char **argv, int i)
{
	dbg_args *a = user;
	const char *o = argv[i];
	bool has = i + 1 < argc;
	if (strcmp(o, "--volume") == 0 || strcmp(o, "-o") == 0) {
		if (!has) {
			fprintf(stderr, "kiln debug %s: %s needs a value\n", a->sub, o);
			return -1;
		}
		if (o[1] == 'o')
			a->out = argv[i + 1];
		else
			a->volume = argv[i + 1];
		return 2;
	}
	if (strcmp(o, "--show") == 0 && strcmp(a->sub, "surfels") == 0) {
		for (int k = 0; has && k < 4; k++)
			if (strcmp(argv[i + 1], show_names[k]) == 0) {
				a->show = k;
				return 2;
			}
		fprintf(stderr, "kiln debug surfels: --show takes albedo, lighting, skyvis or normal%s%s\n",
			has ? ", not " : "", has ? argv[i + 1] : "");
		return -1;
	}
	if (strcmp(o, "--direction") == 0 && strcmp(a->sub, "lists") == 0) {
		char *end = NULL;
		errno = 0;
		unsigned long long k = has ? strtoull(argv[i + 1], &end, 10) : 0;
		if (!has || !end || *end || end == argv[i + 1] || argv[i + 1][0] == '-' || errno ||
			k >= KP_BAKE_MAX_RAYS) {
			fprintf(stderr, "kiln debug lists: --direction needs a direction index 0 to rays - 1%s%s\n",
				has ? ", not " : "", has ? argv[i + 1] : "");
			return -1;
		}
		a->direction = (int64_t)k;
		return 2;
	}
	return 0;
}

/* The volume named wad/volume, or volume when unique; -1 none, -2 ambiguous. */
static int64_t find_volume(const kp_world *w, const char *name)
{
	int64_t hit = -1;
	char id[600];
	for (uint32_t v = 0; v < w->volume_count; v++) {
		kc_volume_id(w, v, id, sizeof id);
		if (strcmp(id, name) == 0)
			return v;
	}
	for (uint32_t v = 0; v < w->volume_count; v++)
		if (strcmp(w->volumes[v].name, name) == 0) {
			if (hit >= 0)
				return -2;
			hit = v;
		}
	return hit;
}

static int unknown_volume(const kp_world *w, const char *name, int64_t why)
{
	fprintf(stderr, "kiln: error: volume '%s': %s", name,
		why == -2 ? "more than one volume has this name: name it as wad/volume" : "no such volume");
	if (why != -2) {
		fprintf(stderr, " (volumes:");
		char id[600];
		for (uint32_t v = 0; v < w->volume_count; v++) {
			kc_volume_id(w, v, id, sizeof id);
			fprintf(stderr, "%s %s", v ? "," : "", id);
		}
		fprintf(stderr, "%s)", w->volume_count ? "" : " none");
	}
	fputc('\n', stderr);
	return KC_EXIT_USAGE;
}

/* The positions a bake of volume vi resolves (kp_volume_bake_run's: voxel centres, or the
 * distinct block samples of a variable-resolution layout): they widen the list grids' bounds. */
static int volume_points(const kp_world *w, uint32_t vi, const kp_bake_scene *scene, double **pts,
	uint32_t *count, kf_error *err)
{
	const kp_volume *v = &w->volumes[vi];
	*pts = NULL;
	*count = 0;
	uint64_t n = 0;
	if (v->def.variable_resolution) {
		kp_varres vr = {0};
		kp_varres_options vo = {.min_spacing = v->def.voxel_size,
			.cell_size = v->def.indirection_cell, .max_k = v->def.max_block};
		if (kp_varres_plan(scene, &v->def.transform, v->def.memory_budget,
				kp_volume_bytes_per_voxel(&v->def), &vo, &vr, err) != 0) {
			kp_varres_free(&vr);
			return -1;
		}
		uint32_t *map = NULL;
		uint64_t unique = 0;
		*pts = kp_varres_unique_points(&vr, &map, &n, &unique);
		free(map);
		kp_varres_free(&vr);
		n = unique;
	} else {
		uint32_t dims[3];
		kp_volume_grid(v, dims);
		*pts = kp_volume_points(v, dims);
		n = (uint64_t)dims[0] * dims[1] * dims[2];
	}
	if (!*pts)
		return kf_nomem(err, "volume '%s': sample positions", v->name);
	if (n > UINT32_MAX) {
		free(*pts);
		*pts = NULL;
		return kf_fail(err, KF_ERR_LIMIT, "volume '%s': %llu points", v->name, (unsigned long long)n);
	}
	*count = (uint32_t)n;
	return 0;
}

static float clamp01(double x)
{
	return !(x > 0) ? 0.0f : x >= 1 ? 1.0f : (float)x;
}

/* Builds the GLB of n points (pos, rgb: 3 floats each; radiance, 3 floats each or NULL, as the
 * application attribute _RADIANCE) and writes it atomically. */
static int write_glb_ex(const char *path, const char *generator, uint32_t n, const float *pos,
	const float *rgb, const float *radiance, const char *id, const char *show, double spacing,
	double p, kf_error *err)
{
	float lo[3], hi[3];
	for (int k = 0; k < 3; k++) {
		lo[k] = pos[k];
		hi[k] = pos[k];
	}
	for (size_t i = 1; i < n; i++)
		for (int k = 0; k < 3; k++) {
			lo[k] = fminf(lo[k], pos[i * 3 + k]);
			hi[k] = fmaxf(hi[k], pos[i * 3 + k]);
		}
	uint64_t vb = 12ull * n, bin = (radiance ? 3 : 2) * vb;
	json_t *j = json_pack("{s:{s:s,s:s},s:[s],s:i,s:[{s:[i]}],s:[{s:i,s:s}],"
		"s:[{s:s,s:[{s:{s:i,s:i},s:i,s:i}]}],"
		"s:[{s:s,s:{s:f,s:f},s:{s:{}}}],s:[{s:I}],"
		"s:[{s:i,s:i,s:I,s:i},{s:i,s:I,s:I,s:i}],"
		"s:[{s:i,s:i,s:I,s:s,s:[f,f,f],s:[f,f,f]},{s:i,s:i,s:I,s:s}],"
		"s:{s:{s:s,s:s,s:I,s:f,s:f}}}",
		"asset", "version", "2.0", "generator", generator,
		"extensionsUsed", "KHR_materials_unlit",
		"scene", 0,
		"scenes", "nodes", 0,
		"nodes", "mesh", 0, "name", "surfels",
		"meshes", "name", id, "primitives", "attributes", "POSITION", 0, "COLOR_0", 1,
		"mode", 0, "material", 0,
		"materials", "name", show, "pbrMetallicRoughness", "metallicFactor", 0.0,
		"roughnessFactor", 1.0, "extensions", "KHR_materials_unlit",
		"buffers", "byteLength", (json_int_t)bin,
		"bufferViews", "buffer", 0, "byteOffset", 0, "byteLength", (json_int_t)vb, "target", 34962,
		"buffer", 0, "byteOffset", (json_int_t)vb, "byteLength", (json_int_t)vb, "target", 34962,
		"accessors", "bufferView", 0, "componentType", 5126, "count", (json_int_t)n, "type", "VEC3",
		"min", (double)lo[0], (double)lo[1], (double)lo[2],
		"max", (double)hi[0], (double)hi[1], (double)hi[2],
		"bufferView", 1, "componentType", 5126, "count", (json_int_t)n, "type", "VEC3",
		"extras", "kiln", "volume", id, "show", show, "surfels", (json_int_t)n,
		"surfel_spacing", spacing, "lighting_p", p);
	if (j && radiance) {
		/* the third attribute: its view after the colours, its accessor */
		json_t *attrs = json_object_get(json_array_get(json_object_get(json_array_get(
			json_object_get(j, "meshes"), 0), "primitives"), 0), "attributes");
		json_t *bv = json_pack("{s:i,s:I,s:I,s:i}", "buffer", 0, "byteOffset", (json_int_t)(2 * vb),
			"byteLength", (json_int_t)vb, "target", 34962);
		json_t *acc = json_pack("{s:i,s:i,s:I,s:s}", "bufferView", 2, "componentType", 5126, "count",
			(json_int_t)n, "type", "VEC3");
		/* the _new calls take the reference, also when they fail */
		bool ok = attrs && bv && acc;
		if (ok) {
			ok = json_array_append_new(json_object_get(j, "bufferViews"), bv) == 0;
			bv = NULL;
		}
		if (ok) {
			ok = json_array_append_new(json_object_get(j, "accessors"), acc) == 0;
			acc = NULL;
		}
		if (ok)
			ok = json_object_set_new(attrs, "_RADIANCE", json_integer(2)) == 0;
		json_decref(bv);
		json_decref(acc);
		if (!ok) {
			json_decref(j);
			j = NULL;
		}
	}
	char *text = j ? json_dumps(j, JSON_COMPACT | JSON_REAL_PRECISION(9)) : NULL;
	json_decref(j);
	if (!text)
		return kf_nomem(err, "%s: its glTF JSON", path);
	uint64_t jl = strlen(text), jpad = (jl + 3) & ~3ull;
	uint64_t total = 12 + 8 + jpad + 8 + bin;
	if (total > UINT32_MAX) {
		free(text);
		return kf_fail(err, KF_ERR_LIMIT, "%s: %u surfels make a %llu-byte GLB, over the 4 GiB a "
			"GLB holds: a larger surfel_spacing", path, n, (unsigned long long)total);
	}
	uint8_t *g = kf_malloc((size_t)total);
	if (!g) {
		free(text);
		return kf_nomem(err, "%s: %llu bytes of GLB", path, (unsigned long long)total);
	}
	uint32_t h[5] = { 0x46546C67u /* glTF */, 2, (uint32_t)total, (uint32_t)jpad, 0x4E4F534Au /* JSON */ };
	memcpy(g, h, sizeof h); /* little-endian host (the build targets x86-64 and arm64) */
	memcpy(g + 20, text, jl);
	memset(g + 20 + jl, ' ', jpad - jl);
	free(text);
	uint32_t bh[2] = { (uint32_t)bin, 0x004E4942u /* BIN */ };
	memcpy(g + 20 + jpad, bh, sizeof bh);
	memcpy(g + 28 + jpad, pos, (size_t)vb);
	memcpy(g + 28 + jpad + vb, rgb, (size_t)vb);
	if (radiance)
		memcpy(g + 28 + jpad + 2 * vb, radiance, (size_t)vb);
	int rc = kf_write_atomic(path, g, (size_t)total, err);
	free(g);
	return rc;
}

static int write_glb(const char *path, uint32_t n, const float *pos, const float *rgb,
	const char *id, const char *show, double spacing, double p, kf_error *err)
{
	return write_glb_ex(path, "kiln debug surfels", n, pos, rgb, NULL, id, show, spacing, p, err);
}

/* The loaded world, its index, the volume and its bake scene and options. */
typedef struct dbg_ctx {
	kp_world w;
	kp_index ix;
	bool have_ix;
	uint32_t vi;
	char id[600];
	kp_bake_scene scene;
	kp_bake_options bo;
} dbg_ctx;

static void ctx_free(dbg_ctx *c)
{
	kp_bake_scene_free(&c->scene);
	if (c->have_ix)
		kp_index_free(&c->ix);
	kp_world_free(&c->w);
}

static int ctx_load(const kc_world_args *wa, const char *volume, dbg_ctx *c);

/* Parses, loads the world and gathers the volume's scene; 0 to go on, -1 help printed, else
 * the exit code (reported). */
static int ctx_open(int argc, char **argv, const char *help, dbg_args *a, dbg_ctx *c)
{
	memset(c, 0, sizeof *c);
	kc_world_args wa;
	int rc = kc_parse_world_args(argc, argv, 2, a->sub, help, &wa, parse_extra, a);
	if (rc == 0 && (!a->volume || !a->out || (strcmp(a->sub, "lists") == 0 && a->direction < 0))) {
		fprintf(stderr, "kiln debug %s: name %s (kiln debug %s --help)\n", a->sub,
			!a->volume ? "the volume with --volume V" : !a->out ? "the output with -o PATH" :
			"the direction with --direction K", a->sub);
		rc = KC_EXIT_USAGE;
	}
	if (rc != 0) {
		free(wa.wads);
		return rc;
	}
	rc = ctx_load(&wa, a->volume, c);
	free(wa.wads);
	return rc;
}

/* Loads the world of wa, finds volume `volume` and gathers its scene; 0, or the exit code
 * (reported) */
static int ctx_load(const kc_world_args *wa, const char *volume, dbg_ctx *c)
{
	int rc = kc_load_world(wa, &c->w);
	if (rc != 0)
		return rc;
	int64_t vi = find_volume(&c->w, volume);
	if (vi < 0) {
		rc = unknown_volume(&c->w, volume, vi);
		kp_world_free(&c->w);
		return rc;
	}
	c->vi = (uint32_t)vi;
	kc_volume_id(&c->w, c->vi, c->id, sizeof c->id);
	kf_error err = {0};
	if (kp_index_build(&c->w, &c->ix, &err) != 0) {
		kp_index_free(&c->ix);
		kp_world_free(&c->w);
		return kc_report(&err);
	}
	c->have_ix = true;
	if (kp_gather_scene(&c->w, &c->ix, c->vi, &c->scene, &err) != 0) {
		kf_error_prefix(&err, "volume '%s'", c->id);
		ctx_free(c);
		return kc_report(&err);
	}
	c->bo = kp_volume_bake_options(&c->w.volumes[c->vi]);
	return 0;
}

static int debug_surfels(int argc, char **argv)
{
	dbg_args a = { .sub = "surfels", .show = SHOW_ALBEDO, .direction = -1 };
	dbg_ctx c;
	int rc = ctx_open(argc, argv, help_surfels, &a, &c);
	if (rc)
		return rc < 0 ? KC_EXIT_OK : rc;
	kf_error err = {0};
	kp_bake_cpu_surfel_light light;
	memset(&light, 0, sizeof light);
	double spacing = 0, p = 0;
	float *rgb = NULL, *m = NULL;
	double *pts = NULL;
	uint32_t np = 0;
	bool baked = a.show == SHOW_LIGHTING || a.show == SHOW_SKYVIS;
	rc = -1;
	if (baked) {
		uint32_t rays, rr, bounces;
		if (kp_bake_settings(&c.scene, NULL, 0, &c.bo, &spacing, &rays, &rr, &bounces, &err) ||
			volume_points(&c.w, c.vi, &c.scene, &pts, &np, &err) ||
			kp_bake_cpu_surfel_light_of(&c.scene, pts, np, &c.bo, NULL, &light, &err))
			goto done;
	} else if (kp_bake_cpu_surfelize(&c.scene, &c.bo, NULL, &light.s, &spacing, &err))
		goto done;
	const kp_surfels *s = &light.s;
	uint32_t n = s->count;
	if (n == 0) {
		kf_fail(&err, KF_ERR_SCHEMA, "volume '%s': its bake cuts no surfels (no geometry reaches "
			"its region): nothing to draw", c.id);
		goto done;
	}
	rgb = kf_mallocarray((size_t)n * 3, sizeof *rgb);
	if (!rgb) {
		kf_nomem(&err, "volume '%s': the colours of %u surfels", c.id, n);
		goto done;
	}
	if (a.show == SHOW_LIGHTING) {
		m = kf_mallocarray(n, sizeof *m);
		if (!m) {
			kf_nomem(&err, "volume '%s': %u surfels", c.id, n);
			goto done;
		}
		for (size_t i = 0; i < n; i++) {
			const float *l = light.lout + i * 4;
			float v = 0;
			for (int k = 0; k < 3; k++)
				v = isfinite(l[k]) && l[k] > v ? l[k] : v;
			m[i] = v;
		}
		qsort(m, n, sizeof *m, kc_cmp_float);
		size_t rank = ((size_t)n * 99 + 99) / 100; /* ceil(0.99 n), 1-based */
		p = m[rank - 1];
	}
	for (size_t i = 0; i < n; i++)
		for (int k = 0; k < 3; k++) {
			double v;
			switch (a.show) {
			case SHOW_NORMAL: v = s->normal[i * 3 + k] * 0.5 + 0.5; break;
			case SHOW_LIGHTING: v = p > 0 ? light.lout[i * 4 + k] / p : 0; break;
			case SHOW_SKYVIS: v = light.sky[i]; break;
			default: v = s->albedo[i * 3 + k]; break;
			}
			rgb[i * 3 + k] = clamp01(v);
		}
	if (write_glb(a.out, n, s->pos, rgb, c.id, show_names[a.show], spacing, p, &err))
		goto done;
	printf("glb: %s, %u surfels of volume %s at surfel_spacing %g m, COLOR_0 %s", a.out, n, c.id,
		spacing, show_names[a.show]);
	if (a.show == SHOW_LIGHTING)
		printf("; tone map: 99th percentile of max(R, G, B) %.6g -> 1", p);
	if (baked)
		printf("; after %u bounce passes", light.passes);
	printf("\n");
	rc = 0;
done:
	kp_bake_cpu_surfel_light_free(&light);
	free(rgb);
	free(m);
	free(pts);
	ctx_free(&c);
	return rc == 0 ? KC_EXIT_OK : kc_report(&err);
}

/* The heat map's colour of a list of c >= 1 entries when the largest is mx (help_lists). */
static void heat(uint32_t c, uint32_t mx, uint8_t px[3])
{
	uint32_t s = mx > 1 ? (uint32_t)floor(669.0 * log((double)c) / log((double)mx) + 0.5) : 0;
	s = s > 669 ? 669 : s;
	if (s < 159) {
		px[0] = 0; px[1] = 0; px[2] = (uint8_t)(96 + s);
	} else if (s < 414) {
		px[0] = (uint8_t)(s - 159); px[1] = 0; px[2] = 255;
	} else {
		px[0] = 255; px[1] = (uint8_t)(s - 414); px[2] = 255;
	}
}

static int debug_lists(int argc, char **argv)
{
	dbg_args a = { .sub = "lists", .show = SHOW_ALBEDO, .direction = -1 };
	dbg_ctx c;
	int rc = ctx_open(argc, argv, help_lists, &a, &c);
	if (rc)
		return rc < 0 ? KC_EXIT_OK : rc;
	kf_error err = {0};
	kp_surfels s;
	memset(&s, 0, sizeof s);
	kp_lists l;
	memset(&l, 0, sizeof l);
	double *pts = NULL;
	uint8_t *img = NULL;
	uint32_t np = 0, rays = 0, rr, bounces, k = (uint32_t)a.direction;
	double spacing;
	int exit_code = -1;
	if (kp_bake_settings(&c.scene, NULL, 0, &c.bo, &spacing, &rays, &rr, &bounces, &err))
		goto done;
	if (k >= rays) {
		fprintf(stderr, "kiln: error: volume '%s': --direction %u: its bake has %u bounce directions "
			"(0 to %u)\n", c.id, k, rays, rays - 1);
		exit_code = KC_EXIT_USAGE;
		goto done;
	}
	kp_list_grid g;
	uint64_t max_texels = 0;
	if (volume_points(&c.w, c.vi, &c.scene, &pts, &np, &err) ||
		kp_bake_cpu_surfelize(&c.scene, &c.bo, NULL, &s, NULL, &err) ||
		kp_bake_cpu_list_grid(&c.scene, pts, np, &c.bo, NULL, &s, k, &g, NULL, &max_texels, &err))
		goto done;
	if (g.w > KP_MAX_PNG_SIDE || g.h > KP_MAX_PNG_SIDE ||
		(uint64_t)g.w * g.h * 3 > KP_MAX_DEBUG_IMAGE_BYTES) {
		kf_fail(&err, KF_ERR_LIMIT, "volume '%s': direction %u's list grid is %ux%u texels, over "
			"the debug image limits (%u a side, %llu bytes)", c.id, k, g.w, g.h, KP_MAX_PNG_SIDE,
			(unsigned long long)KP_MAX_DEBUG_IMAGE_BYTES);
		goto done;
	}
	if (kp_lists_alloc(&l, max_texels, s.count, &err))
		goto done;
	if (kp_lists_build(&l, &g, &s)) {
		kf_nomem(&err, "volume '%s': the lists of direction %u (%u surfels)", c.id, k, s.count);
		goto done;
	}
	uint64_t nt = (uint64_t)g.w * g.h;
	img = kf_malloc((size_t)nt * 3 + 1);
	if (!img) {
		kf_nomem(&err, "volume '%s': a %ux%u image", c.id, g.w, g.h);
		goto done;
	}
	uint32_t mx = 0;
	uint64_t empty = 0, broken = 0, entries = l.start[nt];
	for (uint64_t t = 0; t < nt; t++) {
		uint32_t n = l.start[t + 1] - l.start[t];
		mx = n > mx ? n : mx;
	}
	for (uint64_t t = 0; t < nt; t++) {
		uint32_t b = l.start[t], e = l.start[t + 1];
		uint8_t *px = img + t * 3;
		bool ordered = true;
		for (uint32_t q = b; q + 1 < e; q++)
			ordered &= l.keys[q] < l.keys[q + 1];
		if (!ordered) {
			px[0] = 255; px[1] = 0; px[2] = 0;
			broken++;
		} else if (e == b) {
			px[0] = 0; px[1] = 255; px[2] = 0;
			empty++;
		} else
			heat(e - b, mx, px);
	}
	if (kf_png_write_rgb8(a.out, g.w, g.h, img, &err))
		goto done;
	printf("png: %s, %ux%u texels of %g m, direction %u of %u (d = %.6f %.6f %.6f) of volume %s, "
		"%u surfels\n", a.out, g.w, g.h, g.texel, k, rays, g.d[0], g.d[1], g.d[2], c.id, s.count);
	printf("entries: %llu, largest list %u (white), empty %llu (green), out of depth order %llu (red)\n",
		(unsigned long long)entries, mx, (unsigned long long)empty, (unsigned long long)broken);
	if (broken) {
		fprintf(stderr, "kiln: error: volume '%s': direction %u: %llu texels' lists out of depth "
			"order (red in %s): a bug in the list build\n", c.id, k, (unsigned long long)broken, a.out);
		exit_code = KC_EXIT_FAILED;
	} else
		exit_code = KC_EXIT_OK;
done:
	kp_lists_free(&l);
	kp_surfels_free(&s);
	free(pts);
	free(img);
	ctx_free(&c);
	return exit_code >= 0 ? exit_code : kc_report(&err);
}

/* ---- kiln bake --stop-after STAGE --dump DIR ---- */

/* What the bake's passes leave: per pass the radiance x area summed over the surfels */
typedef struct pass_row {
	char stage[8];
	uint32_t pass;
	double energy[4];
} pass_row;

typedef struct pass_log {
	pass_row *rows;
	uint32_t count;
	float *last;      /* a copy of the last lout seen (the resolve's cloud) */
	uint32_t last_n;
	bool nomem;
} pass_log;

static void on_pass(void *user, const char *stage, uint32_t pass, const kp_surfels *s,
	const float *lout)
{
	pass_log *l = user;
	if (l->nomem)
		return;
	pass_row *r = kf_reallocarray(l->rows, (size_t)l->count + 1, sizeof *r);
	if (!r) {
		l->nomem = true;
		return;
	}
	l->rows = r;
	r = &l->rows[l->count++];
	memset(r, 0, sizeof *r);
	snprintf(r->stage, sizeof r->stage, "%s", stage);
	r->pass = pass;
	for (uint32_t i = 0; i < s->count; i++)
		for (int k = 0; k < 4; k++)
			r->energy[k] += (double)s->area[i] * lout[(size_t)i * 4 + k];
	if (l->last_n != s->count) {
		free(l->last);
		l->last = kf_mallocarray((size_t)s->count * 4 + 1, sizeof *l->last);
		l->last_n = l->last ? s->count : 0;
		if (!l->last) {
			l->nomem = true;
			return;
		}
	}
	memcpy(l->last, lout, (size_t)s->count * 4 * sizeof *lout);
}

static const char *const stop_names[] = { "surfels", "direct", "bounce", "resolve" };

int kc_bake_dump(const kc_world_args *wa, const char *volume, kc_stop stop, uint32_t bounce,
	const char *dump, uint32_t rays_opt, bool preview, uint32_t threads)
{
	dbg_ctx c;
	memset(&c, 0, sizeof c);
	int rc = ctx_load(wa, volume, &c);
	if (rc)
		return rc;
	if (rays_opt)
		c.bo.rays = rays_opt;
	if (preview)
		kp_bake_preview(&c.bo);
	c.bo.threads = threads;
	kf_error err = {0};
	pass_log log = {0};
	kp_bake_cpu_tuning tune = { .on_pass = on_pass, .on_pass_user = &log };
	kp_bake_cpu_surfel_light light;
	memset(&light, 0, sizeof light);
	double *pts = NULL, spacing = 0, p = 0;
	float *sh = NULL, *rgb = NULL, *rad = NULL, *m = NULL;
	char *text = NULL;
	json_t *st = NULL;
	uint32_t np = 0, rays = 0, rr = 0, bounces = 0;
	int code = KC_EXIT_OK;
	rc = -1;
	if (volume_points(&c.w, c.vi, &c.scene, &pts, &np, &err) ||
		kp_bake_settings(&c.scene, pts, np, &c.bo, &spacing, &rays, &rr, &bounces, &err))
		goto done;
	if (stop == KC_STOP_BOUNCE && bounce > bounces) {
		fprintf(stderr, "kiln bake: volume '%s' bakes %u bounce passes: --stop-after bounce:1 to "
			"bounce:%u%s\n", c.id, bounces, bounces, bounces ? "" : " (none: use direct)");
		code = KC_EXIT_USAGE;
		rc = 0;
		goto done;
	}
	const kp_surfels *s = NULL;
	const float *lout = NULL;
	if (stop == KC_STOP_SURFELS) {
		if (kp_bake_cpu_surfelize(&c.scene, &c.bo, NULL, &light.s, &spacing, &err))
			goto done;
		s = &light.s;
	} else if (stop == KC_STOP_RESOLVE) {
		sh = kf_mallocarray((size_t)np * 16 + 1, sizeof *sh);
		if (!sh) {
			kf_nomem(&err, "volume '%s': %u samples", c.id, np);
			goto done;
		}
		/* the resolve wants the cloud too: surfelize it as the bake does (the same cloud) */
		if (kp_bake_cpu_tuned(&c.scene, pts, np, &c.bo, &tune, sh, NULL, &err) ||
			kp_bake_cpu_surfelize(&c.scene, &c.bo, NULL, &light.s, &spacing, &err))
			goto done;
		s = &light.s;
		lout = log.last_n == s->count ? log.last : NULL;
	} else {
		c.bo.bounces = stop == KC_STOP_DIRECT ? KP_BOUNCES_NONE : bounce;
		tune.no_tail = 1;
		if (kp_bake_cpu_surfel_light_of(&c.scene, pts, np, &c.bo, &tune, &light, &err))
			goto done;
		s = &light.s;
		lout = light.lout;
	}
	if (log.nomem) {
		kf_nomem(&err, "volume '%s': the passes' record", c.id);
		goto done;
	}
	uint32_t n = s->count;
	rgb = kf_mallocarray((size_t)n * 3 + 1, sizeof *rgb);
	rad = lout ? kf_mallocarray((size_t)n * 3 + 1, sizeof *rad) : NULL;
	m = kf_mallocarray((size_t)n + 1, sizeof *m);
	if (!rgb || !m || (lout && !rad)) {
		kf_nomem(&err, "volume '%s': the colours of %u surfels", c.id, n);
		goto done;
	}
	if (lout && n) {
		for (size_t i = 0; i < n; i++) {
			float v = 0;
			for (int k = 0; k < 3; k++) {
				float l = lout[i * 4 + k];
				v = isfinite(l) && l > v ? l : v;
				rad[i * 3 + k] = l;
			}
			m[i] = v;
		}
		qsort(m, n, sizeof *m, kc_cmp_float);
		p = m[((size_t)n * 99 + 99) / 100 - 1];
	}
	for (size_t i = 0; i < n; i++)
		for (int k = 0; k < 3; k++)
			rgb[i * 3 + k] = clamp01(lout ? (p > 0 ? lout[i * 4 + k] / p : 0) : s->albedo[i * 3 + k]);

	/* the files: state.json, surfels.glb, samples.json (resolve) */
	char path[4200];
	snprintf(path, sizeof path, "%s/state.json", dump);
	if (kp_mkdirs_for(path, &err))
		goto done;
	/* an earlier dump's state.json goes first: a DIR holding one is a whole dump */
	if (unlink(path) != 0 && errno != ENOENT) {
		kf_fail(&err, KF_ERR_IO, "%s: %s", path, strerror(errno));
		goto done;
	}
	char stage[32];
	if (stop == KC_STOP_BOUNCE)
		snprintf(stage, sizeof stage, "bounce:%u", bounce);
	else
		snprintf(stage, sizeof stage, "%s", stop_names[stop]);
	st = json_pack("{s:s,s:i,s:s,s:s,s:f,s:I,s:i,s:i,s:i,s:[]}", "format", "kiln-bake-state",
		"version", 1, "volume", c.id, "stage", stage, "surfel_spacing", spacing, "surfels",
		(json_int_t)n, "rays", (int)rays, "resolve_rays", (int)rr, "bounces", (int)bounces, "passes");
	json_t *pa = st ? json_object_get(st, "passes") : NULL;
	for (uint32_t i = 0; pa && i < log.count; i++) {
		const pass_row *r = &log.rows[i];
		const double *prev = i ? log.rows[i - 1].energy : NULL;
		json_t *row = json_pack("{s:s,s:i,s:[f,f,f,f],s:[f,f,f,f]}", "stage", r->stage, "pass",
			(int)r->pass, "energy", r->energy[0], r->energy[1], r->energy[2], r->energy[3], "added",
			r->energy[0] - (prev ? prev[0] : 0), r->energy[1] - (prev ? prev[1] : 0),
			r->energy[2] - (prev ? prev[2] : 0), r->energy[3] - (prev ? prev[3] : 0));
		if (!row || json_array_append_new(pa, row)) {
			json_decref(st);
			st = pa = NULL;
		}
	}
	if (st && stop == KC_STOP_RESOLVE && json_object_set_new(st, "samples", json_integer(np))) {
		json_decref(st);
		st = NULL;
	}
	snprintf(path, sizeof path, "%s/surfels.glb", dump);
	if (n && write_glb_ex(path, "kiln bake --stop-after", n, s->pos, rgb, rad, c.id,
			lout ? "lighting" : "albedo", spacing, p, &err))
		goto done;
	if (stop == KC_STOP_RESOLVE) {
		/* samples.json: each sample's position and its 16 SH floats ([coef][RGBA], bake.h) */
		snprintf(path, sizeof path, "%s/samples.json", dump);
		kp_buf b = {0};
		char num[64];
		kp_buf_puts(&b, "{\"format\": \"kiln-bake-samples\", \"version\": 1, \"volume\": \"");
		kp_buf_puts(&b, c.id); /* [A-Za-z0-9_.-/]: nothing to escape */
		kp_buf_puts(&b, "\", \"layout\": \"[x, y, z, then sh[coefficient][R, G, B, A]]\",\n \"samples\": [");
		for (uint32_t i = 0; i < np; i++) {
			snprintf(num, sizeof num, "%s\n  [%.9g, %.9g, %.9g", i ? "," : "", pts[i * 3], pts[i * 3 + 1],
				pts[i * 3 + 2]);
			kp_buf_puts(&b, num);
			for (int k = 0; k < 16; k++) {
				snprintf(num, sizeof num, ", %.9g", (double)sh[(size_t)i * 16 + k]);
				kp_buf_puts(&b, num);
			}
			kp_buf_puts(&b, "]");
		}
		kp_buf_puts(&b, "]}\n");
		if (b.oom) {
			kp_buf_free(&b);
			kf_nomem(&err, "%s", path);
			goto done;
		}
		int wr = kf_write_atomic(path, b.s, b.len, &err);
		kp_buf_free(&b);
		if (wr)
			goto done;
	}
	/* what an earlier dump into DIR left and this one does not write goes */
	if (stop != KC_STOP_RESOLVE) {
		snprintf(path, sizeof path, "%s/samples.json", dump);
		unlink(path);
	}
	if (!n) {
		snprintf(path, sizeof path, "%s/surfels.glb", dump);
		unlink(path);
	}
	/* state.json last: a dump with it is whole */
	snprintf(path, sizeof path, "%s/state.json", dump);
	text = st ? json_dumps(st, JSON_INDENT(1) | JSON_REAL_PRECISION(9)) : NULL;
	if (!text) {
		kf_nomem(&err, "%s", path);
		goto done;
	}
	if (kf_write_atomic(path, text, strlen(text), &err))
		goto done;
	free(text);
	text = NULL;
	printf("stopped after %s of volume %s: %u surfels at %g m", stage, c.id, n, spacing);
	if (stop == KC_STOP_RESOLVE)
		printf(", %u samples", np);
	printf("; wrote %s/state.json%s%s\n", dump, n ? ", surfels.glb" : "",
		stop == KC_STOP_RESOLVE ? ", samples.json" : "");
	for (uint32_t i = 0; i < log.count; i++)
		printf("  %s %u: radiance x area %.6g %.6g %.6g (sky %.6g)\n", log.rows[i].stage,
			log.rows[i].pass, log.rows[i].energy[0], log.rows[i].energy[1], log.rows[i].energy[2],
			log.rows[i].energy[3]);
	rc = 0;
done:
	json_decref(st);
	free(text);
	free(log.rows);
	free(log.last);
	free(sh);
	free(rgb);
	free(rad);
	free(m);
	free(pts);
	kp_bake_cpu_surfel_light_free(&light);
	ctx_free(&c);
	if (rc == 0)
		return code;
	return kc_report(&err);
}

int kc_cmd_debug(int argc, char **argv)
{
	if (argc < 2 || kc_is_help(argv[1])) {
		fputs(help_debug, argc < 2 ? stderr : stdout);
		return argc < 2 ? KC_EXIT_USAGE : KC_EXIT_OK;
	}
	if (strcmp(argv[1], "surfels") == 0)
		return debug_surfels(argc, argv);
	if (strcmp(argv[1], "lists") == 0)
		return debug_lists(argc, argv);
	fprintf(stderr, "kiln debug: unknown view '%s' (surfels or lists; kiln debug --help)\n", argv[1]);
	return KC_EXIT_USAGE;
}
