/* test_manifest.c - wad manifests and GI volume extras: values, defaults, merges, rejects.
 *
 * Oracles: transforms are checked against rotation matrices the test builds from axis and
 * angle (Rodrigues' formula), not from the quaternion formula the parser uses; positions of
 * values in generated texts are found by searching the text; reject positions are counted by
 * hand from the literal texts. */
#include "test.h"

#include <errno.h>
#include <ftw.h>
#include <stdint.h>
#include <unistd.h>

#include "formats/manifest.h"
#include "formats/read_file.h"

static const double PI = 3.14159265358979323846;

/* Line and column (ASCII text) of the first occurrence of needle, searched from after. */
static void pos_of(const char *text, const char *after, const char *needle, int *line, int *col)
{
	const char *from = after ? strstr(text, after) : text;
	const char *p = from ? strstr(from, needle) : NULL;
	*line = *col = 0;
	if (!p)
		return;
	*line = 1;
	const char *ls = text;
	for (const char *q = text; q < p; q++)
		if (*q == '\n') {
			(*line)++;
			ls = q + 1;
		}
	*col = (int)(p - ls) + 1;
}

#define LOC_IS(loc, text, after, needle) do { int l_, c_; pos_of(text, after, needle, &l_, &c_); \
	CHECKF((loc).line == l_ && (loc).col == c_ && l_ > 0, "%s at %d:%d, want %d:%d", #loc, \
		(loc).line, (loc).col, l_, c_); } while (0)

/* Rotation by angle about unit axis k, as a column-major 4x4 with scale s then translation t:
 * R = cos I + sin [k]x + (1 - cos) k k^T. */
static kf_mat4 rodrigues(const double k[3], double angle, const double s[3], const double t[3])
{
	double c = cos(angle), sn = sin(angle);
	double R[3][3] = {
		{c + k[0] * k[0] * (1 - c), k[0] * k[1] * (1 - c) - k[2] * sn, k[0] * k[2] * (1 - c) + k[1] * sn},
		{k[1] * k[0] * (1 - c) + k[2] * sn, c + k[1] * k[1] * (1 - c), k[1] * k[2] * (1 - c) - k[0] * sn},
		{k[2] * k[0] * (1 - c) - k[1] * sn, k[2] * k[1] * (1 - c) + k[0] * sn, c + k[2] * k[2] * (1 - c)},
	};
	kf_mat4 m;
	memset(&m, 0, sizeof m);
	for (int col = 0; col < 3; col++)
		for (int row = 0; row < 3; row++)
			m.m[col * 4 + row] = R[row][col] * s[col];
	m.m[12] = t[0];
	m.m[13] = t[1];
	m.m[14] = t[2];
	m.m[15] = 1;
	return m;
}

static void check_mat(const kf_mat4 *got, const kf_mat4 *want, const char *what)
{
	double worst = 0;
	for (int i = 0; i < 16; i++)
		worst = fmax(worst, fabs(got->m[i] - want->m[i]));
	CHECKF(worst < 1e-12, "%s differs by %g", what, worst);
}

static void check_defaults(const kf_bake_settings *b)
{
	CHECK(b->rays == 512 && b->bounces == 8 && b->seed == 1);
	CHECK(b->final_gather_rays == 0 && !b->has_final_gather_rays); /* 0: 2 x rays */
	CHECK(b->target_error == 0 && !b->has_target_error); /* 0: every final_gather_rays direction */
	CHECK(b->surfel_spacing == 0.1 && b->margin == 2.0);
	CHECK(b->sky == NULL && b->exclude_categories == NULL && b->exclude_category_count == 0);
	CHECK(!b->has_rays && !b->has_surfel_spacing && !b->has_margin && !b->has_bounces &&
		!b->has_seed && !b->has_sky && !b->has_exclude_categories);
}

static void test_minimal(void)
{
	const char *text = "{\"name\": \"duck\", \"layers\": [\"duck.glb\"]}";
	kf_manifest m;
	kf_error err = {0};
	int rc = kf_manifest_parse("duck.wad.json", text, strlen(text), &m, &err);
	CHECKF(rc == 0, "%s", err.msg);
	REQUIRE(rc == 0);
	CHECK(!strcmp(m.path, "duck.wad.json"));
	CHECK(!strcmp(m.name, "duck"));
	CHECK(m.name_loc.line == 1 && m.name_loc.col == 10 && m.name_loc.path == m.path);
	REQUIRE(m.layer_count == 1);
	CHECK(!strcmp(m.layers[0].path, "duck.glb"));
	CHECK(m.layers[0].loc.line == 1 && m.layers[0].loc.col == 29 && m.layers[0].loc.path == m.path);
	CHECK(m.refnode_count == 0 && m.wad_count == 0 && m.volume_count == 0);
	CHECK(!m.allow_outside_root);
	check_defaults(&m.bake);
	kf_manifest_free(&m);
	CHECK(m.path == NULL && m.name == NULL);

	/* "layers": [] is a wad with no scene of its own (only refnodes, say) */
	text = "{\"name\": \"empty\", \"layers\": []}";
	rc = kf_manifest_parse("e.wad.json", text, strlen(text), &m, &err);
	CHECK(rc == 0 && m.layer_count == 0);
	kf_manifest_free(&m);

	/* a leading UTF-8 byte-order mark is skipped, and columns are as an editor shows them */
	text = "\xEF\xBB\xBF{\"name\": \"bom\", \"layers\": []}";
	rc = kf_manifest_parse("b.wad.json", text, strlen(text), &m, &err);
	CHECK(rc == 0 && m.name && !strcmp(m.name, "bom") && m.name_loc.col == 10);
	kf_manifest_free(&m);
}

/* The full manifest: every field of the schema, with rotations given as quaternions computed
 * from axis and angle, so the parsed matrices can be compared with Rodrigues' matrices. */
static char full_text[8192];

static const double ref_axis[3] = {0, 1, 0}, ref_angle = PI / 4;
static const double ref_s[3] = {2, 2, 2}, ref_t[3] = {10, 0, -5};
static double vol_axis[3], vol_angle = PI / 3;
static const double vol_s[3] = {4, 5, 6}, vol_t[3] = {1, 2, 3};

static void make_full_text(void)
{
	double n = sqrt(1.0 + 4.0 + 9.0);
	vol_axis[0] = 1 / n;
	vol_axis[1] = 2 / n;
	vol_axis[2] = 3 / n;
	double rs = sin(ref_angle / 2), rc = cos(ref_angle / 2);
	double vs = sin(vol_angle / 2), vc = cos(vol_angle / 2);
	kf_mat4 rm = rodrigues(vol_axis, vol_angle, vol_s, vol_t);
	char matrix[1024];
	size_t at = 0;
	for (int i = 0; i < 16; i++)
		at += (size_t)snprintf(matrix + at, sizeof matrix - at, "%s%.17g", i ? ", " : "", rm.m[i]);
	snprintf(full_text, sizeof full_text,
		"{\n"
		"  \"name\": \"forest\",\n"
		"  \"layers\": [\"art.gltf\", \"lights.glb\"],\n"
		"  \"refnodes\": [\n"
		"    {\"name\": \"house1\", \"ref\": \"../prefabs/house.wad.json\",\n"
		"     \"translation\": [10, 0, -5], \"scale\": [2, 2, 2],\n"
		"     \"rotation\": [%.17g, %.17g, %.17g, %.17g],\n"
		"     \"exclude_from_bake\": true, \"two_sided\": false, \"bake_only\": true,\n"
		"     \"do_not_bake\": false, \"category\": \"props\"},\n"
		"    {\"name\": \"rock\", \"ref\": \"rocks/rock.GLB\",\n"
		"     \"matrix\": [%s]}\n"
		"  ],\n"
		"  \"wads\": [\"house/house.wad.json\"],\n"
		"  \"gi_volumes\": [\n"
		"    {\"name\": \"clearing\", \"translation\": [1, 2, 3], \"scale\": [4, 5, 6],\n"
		"     \"rotation\": [%.17g, %.17g, %.17g, %.17g],\n"
		"     \"priority\": -3, \"voxel_size\": 0.5, \"memory_budget\": 1048576,\n"
		"     \"variable_resolution\": true, \"compression\": false, \"band0_float32\": true,\n"
		"     \"indirection_cell\": 2.5, \"max_block\": 5,\n"
		"     \"bake\": {\"rays\": 256, \"margin\": 1.5, \"sky\": \"sky/night.exr\", \"target_error\": 0.01}},\n"
		"    {\"name\": \"cave\", \"memory_budget_mib\": 2.5}\n"
		"  ],\n"
		"  \"bake\": {\"rays\": 1024, \"final_gather_rays\": 3000, \"surfel_spacing\": 0.05, \"margin\": 3,\n"
		"           \"bounces\": 2, \"target_error\": 0.02,\n"
		"           \"seed\": 9007199254740993, \"sky\": \"sky/day.exr\",\n"
		"           \"exclude_categories\": [\"fx\", \"cinematic\"]},\n"
		"  \"allow_outside_root\": true\n"
		"}\n",
		ref_axis[0] * rs, ref_axis[1] * rs, ref_axis[2] * rs, rc, matrix,
		vol_axis[0] * vs, vol_axis[1] * vs, vol_axis[2] * vs, vc);
}

static void test_full(void)
{
	const char *text = full_text;
	kf_manifest m;
	kf_error err = {0};
	int rc = kf_manifest_parse("forest.wad.json", text, strlen(text), &m, &err);
	CHECKF(rc == 0, "%s", err.msg);
	REQUIRE(rc == 0);
	CHECK(!strcmp(m.name, "forest"));
	LOC_IS(m.name_loc, text, NULL, "\"forest\"");
	REQUIRE(m.layer_count == 2);
	CHECK(!strcmp(m.layers[0].path, "art.gltf") && !strcmp(m.layers[1].path, "lights.glb"));
	LOC_IS(m.layers[1].loc, text, NULL, "\"lights.glb\"");

	REQUIRE(m.refnode_count == 2);
	const kf_refnode *h = &m.refnodes[0], *rock = &m.refnodes[1];
	CHECK(!strcmp(h->name, "house1") && !strcmp(h->ref, "../prefabs/house.wad.json"));
	LOC_IS(h->loc, text, NULL, "\"../prefabs/house.wad.json\"");
	CHECK(h->loc.path == m.path);
	kf_mat4 want = rodrigues(ref_axis, ref_angle, ref_s, ref_t);
	check_mat(&h->transform, &want, "house1 transform");
	/* spot values of a 45 degree turn about +Y, scaled by 2: x goes to (cos, 0, -sin) * 2 */
	CHECK_NEAR(h->transform.m[0], 2 * cos(PI / 4), 1e-12);
	CHECK_NEAR(h->transform.m[2], -2 * sin(PI / 4), 1e-12);
	CHECK(h->transform.m[12] == 10 && h->transform.m[14] == -5);
	CHECK(h->flags.exclude_from_bake && h->flags.has_exclude_from_bake);
	CHECK(!h->flags.two_sided && h->flags.has_two_sided);
	CHECK(h->flags.bake_only && h->flags.has_bake_only);
	CHECK(!h->flags.do_not_bake && h->flags.has_do_not_bake);
	CHECK(h->category && !strcmp(h->category, "props"));

	CHECK(!strcmp(rock->name, "rock") && !strcmp(rock->ref, "rocks/rock.GLB"));
	CHECK(!rock->flags.has_exclude_from_bake && !rock->flags.has_two_sided &&
		!rock->flags.has_bake_only && !rock->flags.has_do_not_bake && rock->category == NULL);

	REQUIRE(m.wad_count == 1);
	CHECK(!strcmp(m.wads[0].path, "house/house.wad.json"));
	LOC_IS(m.wads[0].loc, text, NULL, "\"house/house.wad.json\"");

	REQUIRE(m.volume_count == 2);
	const kf_gi_volume *v = &m.volumes[0], *cave = &m.volumes[1];
	CHECK(!strcmp(v->name, "clearing"));
	LOC_IS(v->loc, text, "\"gi_volumes\"", "{\"name\": \"clearing\"");
	want = rodrigues(vol_axis, vol_angle, vol_s, vol_t);
	check_mat(&v->transform, &want, "clearing transform");
	/* the matrix form of the same transform parses to the same matrix */
	check_mat(&rock->transform, &v->transform, "matrix form vs TRS form");
	CHECK(v->priority == -3 && v->voxel_size == 0.5 && v->memory_budget == 1048576);
	CHECK(v->variable_resolution && !v->compression && v->band0_full_float);
	CHECK(v->indirection_cell == 2.5 && v->max_block == 5);
	CHECK(v->bake.rays == 256 && v->bake.has_rays && v->bake.margin == 1.5 && v->bake.has_margin);
	CHECK(v->bake.has_sky && !strcmp(v->bake.sky, "sky/night.exr"));
	LOC_IS(v->bake.sky_loc, text, NULL, "\"sky/night.exr\"");
	CHECK(!v->bake.has_surfel_spacing && !v->bake.has_bounces && !v->bake.has_seed &&
		!v->bake.has_exclude_categories);

	CHECK(!strcmp(cave->name, "cave"));
	check_mat(&cave->transform, &(kf_mat4){{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1}},
		"default volume transform");
	CHECK(cave->memory_budget == 2621440); /* 2.5 * 1048576 */
	CHECK(cave->priority == 0 && cave->voxel_size == 1.0 && !cave->variable_resolution &&
		cave->compression && !cave->band0_full_float);
	check_defaults(&cave->bake);

	const kf_bake_settings *b = &m.bake;
	CHECK(b->rays == 1024 && b->surfel_spacing == 0.05 && b->margin == 3.0 && b->bounces == 2);
	CHECK(b->final_gather_rays == 3000 && b->has_final_gather_rays);
	CHECK(b->target_error == 0.02 && b->has_target_error);
	CHECK(b->seed == UINT64_C(9007199254740993)); /* beyond double precision: kept exact */
	CHECK(b->sky && !strcmp(b->sky, "sky/day.exr"));
	LOC_IS(b->sky_loc, text, NULL, "\"sky/day.exr\"");
	REQUIRE(b->exclude_category_count == 2);
	CHECK(!strcmp(b->exclude_categories[0], "fx") && !strcmp(b->exclude_categories[1], "cinematic"));
	CHECK(b->has_rays && b->has_surfel_spacing && b->has_margin && b->has_bounces && b->has_seed &&
		b->has_sky && b->has_exclude_categories);
	CHECK(m.allow_outside_root);

	/* settings of a volume = kiln defaults <- wad settings <- volume overrides, field by field */
	kf_bake_settings s;
	kf_bake_settings_defaults(&s);
	CHECK(kf_bake_settings_merge(&s, &m.bake, NULL) == 0);
	CHECK(kf_bake_settings_merge(&s, &v->bake, NULL) == 0);
	CHECK(s.rays == 256 && s.margin == 1.5);                 /* the volume's */
	CHECK(s.surfel_spacing == 0.05 && s.bounces == 2);       /* the wad's */
	CHECK(s.final_gather_rays == 3000);                      /* the wad's, though rays is the volume's */
	CHECK(s.target_error == 0.01 && s.has_target_error);     /* the volume's */
	CHECK(s.seed == UINT64_C(9007199254740993));
	CHECK(s.sky && !strcmp(s.sky, "sky/night.exr") && s.sky != v->bake.sky);
	CHECK(s.sky_loc.line == v->bake.sky_loc.line);
	REQUIRE(s.exclude_category_count == 2);
	CHECK(!strcmp(s.exclude_categories[1], "cinematic") &&
		s.exclude_categories[1] != m.bake.exclude_categories[1]);
	/* a volume without overrides leaves the wad's settings as they are */
	kf_bake_settings s2;
	kf_bake_settings_defaults(&s2);
	CHECK(kf_bake_settings_merge(&s2, &m.bake, NULL) == 0);
	CHECK(kf_bake_settings_merge(&s2, &cave->bake, NULL) == 0);
	CHECK(s2.rays == 1024 && s2.margin == 3.0 && !strcmp(s2.sky, "sky/day.exr"));
	/* a wad without settings leaves kiln's defaults */
	kf_bake_settings s3, none;
	kf_bake_settings_defaults(&s3);
	kf_bake_settings_defaults(&none);
	none.rays = 7; /* not authored: must not apply */
	CHECK(kf_bake_settings_merge(&s3, &none, NULL) == 0);
	check_defaults(&s3);

	kf_manifest_free(&m);
	/* the merged copies own their strings */
	CHECK(!strcmp(s.sky, "sky/night.exr") && !strcmp(s.exclude_categories[0], "fx"));
	kf_bake_settings_free(&s);
	kf_bake_settings_free(&s2);
	kf_bake_settings_free(&s3);
	CHECK(s.sky == NULL && s.exclude_categories == NULL && s.exclude_category_count == 0);
}

/* A manifest text that must fail with id, its message containing where and cause. */
static void reject_(int line, const char *text, kf_error_id id, const char *where,
	const char *cause)
{
	kf_manifest m;
	kf_error err = {0};
	int rc = kf_manifest_parse("w.wad.json", text, strlen(text), &m, &err);
	if (rc != -1 || err.id != id || !strstr(err.msg, where) || !strstr(err.msg, cause)) {
		test_failed_++;
		fprintf(stderr, "%s:%d: reject: rc %d, id %s (want %s), msg '%s'; want '%s' and '%s'\n",
			__FILE__, line, rc, kf_error_name(err.id), kf_error_name(id), err.msg, where, cause);
	} else {
		test_passed_++;
	}
	/* a failed parse leaves the manifest empty */
	CHECK(m.path == NULL && m.name == NULL && m.layers == NULL && m.volumes == NULL);
	kf_manifest_free(&m);
}
#define reject(...) reject_(__LINE__, __VA_ARGS__)

/* Lines 1-3 of most reject texts: "{", a name, empty layers. */
#define HEAD "{\n  \"name\": \"w\",\n  \"layers\": [],\n"

static void test_rejects(void)
{
	/* malformed JSON: jansson's message at the offending token */
	reject("{\n  \"name\": \"w\",\n  \"layers\": [}\n", KF_ERR_SYNTAX,
		"w.wad.json:3:14: syntax error: ", "near '}'");
	reject(HEAD "  \"bake\": {\"margin\": 1e999}\n}", KF_ERR_SYNTAX,
		"w.wad.json:4:22: syntax error: ", "real number overflow");
	reject("{\n  \"name\": \"w\",\n  \"name\": \"v\",\n  \"layers\": []\n}", KF_ERR_DUPLICATE,
		"w.wad.json:3:3: duplicate key 'name'", "first at 2:3");
	reject("[]", KF_ERR_SCHEMA, "w.wad.json:1:1: ", "a wad manifest must be a JSON object, got array");

	/* unknown keys, with and without a near miss */
	reject("{\n  \"name\": \"w\",\n  \"layesr\": []\n}", KF_ERR_SCHEMA,
		"w.wad.json:3:3: unknown key 'layesr'", "(did you mean 'layers'?)");
	reject(HEAD "  \"gi_volumes\": [\n    {\"name\": \"a\",\n     \"prority\": 1}]\n}",
		KF_ERR_SCHEMA, "w.wad.json:6:6: unknown key 'prority'", "did you mean 'priority'?");
	reject(HEAD "  \"gi_volumes\": [{\"name\": \"a\", \"memory\": 1}]\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:32: unknown key 'memory'", "did you mean 'memory_budget'?");
	reject(HEAD "  \"bake\": {\"ray\": 1}\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:12: unknown key 'ray'", "did you mean 'rays'?");
	reject(HEAD "  \"refnodes\": [{\"name\": \"a\", \"ref\": \"a.glb\", \"tow_sided\": true}]\n}",
		KF_ERR_SCHEMA, "w.wad.json:4:46: unknown key 'tow_sided'", "did you mean 'two_sided'?");
	reject(HEAD "  \"zzz\": 1\n}", KF_ERR_SCHEMA, "w.wad.json:4:3: unknown key 'zzz'",
		"(known keys: name, layers, refnodes, wads, gi_volumes, bake, allow_outside_root, fog)");
	/* fog: each key's rule, at its line and column */
	reject(HEAD "  \"fog\": {\"albedo\": [1, 1, 1]}\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:10: fog: missing required key 'density'", "");
	reject(HEAD "  \"fog\": {\"densty\": 0.1}\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:11: unknown key 'densty'", "(did you mean 'density'?)");
	reject(HEAD "  \"fog\": {\"density\": -0.1}\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:22: 'density' must be >= 0, got -0.1", "");
	reject(HEAD "  \"fog\": {\"density\": 200}\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:22: 'density' must be at most 100", "");
	reject(HEAD "  \"fog\": {\"density\": 0.1, \"albedo\": [1, 1.5, 1]}\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:41: 'albedo[1]' must be between 0 and 1", "got 1.5");
	reject(HEAD "  \"fog\": {\"density\": 0.1, \"albedo\": [1, 1]}\n}", KF_ERR_TRANSFORM,
		"w.wad.json:4:37: 'albedo' must be an array of 3 numbers, got 2", "");
	reject(HEAD "  \"fog\": {\"density\": 0.1, \"falloff_height\": 0}\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:45: 'falloff_height' must be >= 0.001, got 0", "");
	reject(HEAD "  \"fog\": {\"density\": 1e-9}\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:22: 'density' must be 0 (no fog) or at least 1e-06", "got 1e-09");
	reject(HEAD "  \"fog\": [0.1]\n}", KF_ERR_SCHEMA, "w.wad.json:4:10: 'fog' must be an object, got array", "");

	/* wrong types */
	reject(HEAD "  \"bake\": {\"rays\": \"512\"}\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:20: 'rays' must be an integer, got string", "");
	reject(HEAD "  \"bake\": {\"rays\": 512.0}\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:20: 'rays' must be an integer, got number", "");
	reject(HEAD "  \"bake\": {\"margin\": true}\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:22: 'margin' must be a number, got boolean", "");
	reject("{\n  \"name\": 5,\n  \"layers\": []\n}", KF_ERR_SCHEMA,
		"w.wad.json:2:11: 'name' must be a string, got integer", "");
	reject("{\n  \"name\": \"w\",\n  \"layers\": \"a.glb\"\n}", KF_ERR_SCHEMA,
		"w.wad.json:3:13: 'layers' must be an array of paths, got string", "");
	reject("{\n  \"name\": \"w\",\n  \"layers\": [\"a.glb\", 3]\n}", KF_ERR_SCHEMA,
		"w.wad.json:3:23: 'layers[1]' must be a string, got integer", "");
	reject(HEAD "  \"allow_outside_root\": 1\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:25: 'allow_outside_root' must be a boolean, got integer", "");
	reject(HEAD "  \"refnodes\": [\"a.glb\"]\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:16: 'refnodes[]' must be an object, got string", "");
	reject(HEAD "  \"gi_volumes\": [{\"name\": \"a\", \"compression\": null}]\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:47: 'compression' must be a boolean, got null", "");
	reject(HEAD "  \"bake\": {\"exclude_categories\": [\"fx\", {}]}\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:41: 'exclude_categories[1]' must be a string, got object", "");
	reject(HEAD "  \"bake\": []\n}", KF_ERR_SCHEMA, "w.wad.json:4:11: 'bake' must be an object",
		"got array");

	/* ranges */
	reject(HEAD "  \"bake\": {\"rays\": 0}\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:20: 'rays' must be in 1..65536, got 0", "");
	reject(HEAD "  \"bake\": {\"rays\": 65537}\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:20: 'rays' must be in 1..65536, got 65537", "");
	reject(HEAD "  \"bake\": {\"final_gather_rays\": 0}\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:33: 'final_gather_rays' must be in 1..131072, got 0", "");
	reject(HEAD "  \"bake\": {\"final_gather_rays\": 131073}\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:33: 'final_gather_rays' must be in 1..131072, got 131073", "");
	reject(HEAD "  \"bake\": {\"target_error\": 0}\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:28: 'target_error' must be > 0, got 0", "");
	reject(HEAD "  \"bake\": {\"target_error\": 1.5}\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:28: 'target_error' is a relative error: at most 1, got 1.5", "");
	reject(HEAD "  \"bake\": {\"target_error\": \"2%\"}\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:28: 'target_error' must be a number", "");
	/* a budget past 1 GiB (2^62 crashed the bake: #21) */
	reject(HEAD "  \"gi_volumes\": [{\"name\": \"v\", \"memory_budget\": 4611686018427387904}]\n}",
		KF_ERR_SCHEMA, "'memory_budget' must be in 1..1073741824, got 4611686018427387904", "");
	reject(HEAD "  \"gi_volumes\": [{\"name\": \"v\", \"memory_budget_mib\": 1025}]\n}",
		KF_ERR_SCHEMA, "'memory_budget_mib' must be between 1 byte and 1024 MiB, got 1025 MiB", "");
	reject(HEAD "  \"bake\": {\"bounces\": 65}\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:23: 'bounces' must be in 0..64, got 65", "");
	reject(HEAD "  \"gi_volumes\": [{\"name\": \"v\", \"max_block\": 4}]\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:45: 'max_block' must be 2, 3, 5 or 9 samples (1, 2, 4 or 8 intervals), got 4", "");
	reject(HEAD "  \"gi_volumes\": [{\"name\": \"v\", \"max_block\": 17}]\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:45: 'max_block' must be in 2..9, got 17", "");
	reject(HEAD "  \"gi_volumes\": [{\"name\": \"v\", \"indirection_cell\": 0}]\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:52: 'indirection_cell' must be > 0, got 0", "");
	reject(HEAD "  \"bake\": {\"surfel_spacing\": 0}\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:30: 'surfel_spacing' must be > 0, got 0", "");
	reject(HEAD "  \"bake\": {\"margin\": -0.5}\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:22: 'margin' must be >= 0, got -0.5", "");
	reject(HEAD "  \"bake\": {\"seed\": -1}\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:20: 'seed' must be >= 0, got -1", "");
	reject(HEAD "  \"gi_volumes\": [{\"name\": \"a\", \"voxel_size\": -1}]\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:46: 'voxel_size' must be > 0, got -1", "");
	reject(HEAD "  \"gi_volumes\": [{\"name\": \"a\", \"memory_budget\": 0}]\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:49: 'memory_budget' must be in 1..1073741824, got 0", "");
	reject(HEAD "  \"gi_volumes\": [{\"name\": \"a\", \"memory_budget_mib\": 0}]\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:53: 'memory_budget_mib' must be > 0, got 0", "");
	reject(HEAD "  \"gi_volumes\": [{\"name\": \"a\", \"priority\": 2147483648}]\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:44: 'priority' must be in -2147483648..2147483647, got 2147483648", "");
	reject(HEAD "  \"gi_volumes\": [{\"name\": \"a\",\n    \"memory_budget_mib\": 8, \"memory_budget\": 8}]\n}",
		KF_ERR_SCHEMA, "w.wad.json:5:29: 'memory_budget' and 'memory_budget_mib' cannot both be given",
		"");

	/* missing required keys: at the enclosing object */
	reject("{\n  \"layers\": []\n}", KF_ERR_SCHEMA, "w.wad.json:1:1: missing required key 'name'", "");
	reject("{\n  \"name\": \"w\"\n}", KF_ERR_SCHEMA, "w.wad.json:1:1: missing required key 'layers'",
		"");
	reject(HEAD "  \"refnodes\": [\n    {\"ref\": \"a.glb\"}]\n}", KF_ERR_SCHEMA,
		"w.wad.json:5:5: refnode: missing required key 'name'", "");
	reject(HEAD "  \"refnodes\": [\n    {\"name\": \"a\"}]\n}", KF_ERR_SCHEMA,
		"w.wad.json:5:5: refnode 'a': missing required key 'ref'", "");
	reject(HEAD "  \"gi_volumes\": [\n    {\"priority\": 1}]\n}", KF_ERR_SCHEMA,
		"w.wad.json:5:5: gi_volume: missing required key 'name'", "");

	/* transforms */
	reject(HEAD "  \"gi_volumes\": [{\"name\": \"a\", \"scale\": [1e200, 1e200, 1e200]}]\n}",
		KF_ERR_TRANSFORM, "w.wad.json:4:41: transform is not finite", "determinant overflows");
	reject(HEAD "  \"gi_volumes\": [{\"name\": \"a\", \"scale\": [1, 0, 1]}]\n}", KF_ERR_TRANSFORM,
		"w.wad.json:4:45: 'scale[1]' must not be zero", "");
	reject(HEAD "  \"refnodes\": [{\"name\": \"a\", \"ref\": \"a.glb\",\n"
		"    \"matrix\": [1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,2]}]\n}", KF_ERR_TRANSFORM,
		"w.wad.json:5:15: 'matrix' is not affine", "must be 0 0 0 1, got 0 0 0 2");
	reject(HEAD "  \"refnodes\": [{\"name\": \"a\", \"ref\": \"a.glb\",\n"
		"    \"matrix\": [1,0,0,0, 2,0,0,0, 0,0,1,0, 5,5,5,1]}]\n}", KF_ERR_TRANSFORM,
		"w.wad.json:5:15: transform is singular", "must be invertible");
	reject(HEAD "  \"refnodes\": [{\"name\": \"a\", \"ref\": \"a.glb\", \"matrix\": [1, 0, 0]}]\n}",
		KF_ERR_TRANSFORM, "w.wad.json:4:56: 'matrix' must be an array of 16 numbers, got 3", "");
	reject(HEAD "  \"refnodes\": [{\"name\": \"a\", \"ref\": \"a.glb\", \"translation\": [1, 2]}]\n}",
		KF_ERR_TRANSFORM, "w.wad.json:4:61: 'translation' must be an array of 3 numbers, got 2", "");
	reject(HEAD "  \"refnodes\": [{\"name\": \"a\", \"ref\": \"a.glb\", \"translation\": [1, \"2\", 3]}]\n}",
		KF_ERR_SCHEMA, "w.wad.json:4:65: 'translation[1]' must be a number, got string", "");
	reject(HEAD "  \"refnodes\": [{\"name\": \"a\", \"ref\": \"a.glb\", \"rotation\": [0, 90, 0, 1]}]\n}",
		KF_ERR_TRANSFORM, "w.wad.json:4:58: 'rotation' must be a unit quaternion (x, y, z, w)",
		"got length 90.0056");
	reject(HEAD "  \"refnodes\": [{\"name\": \"a\", \"ref\": \"a.glb\", \"rotation\": [0, 0, 0, 1],\n"
		"    \"matrix\": [1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1]}]\n}", KF_ERR_TRANSFORM,
		"w.wad.json:5:5: 'matrix' and 'rotation' cannot both be given", "");
	reject(HEAD "  \"gi_volumes\": [{\"name\": \"a\", \"matrix\": [1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1],\n"
		"    \"scale\": [1, 1, 1]}]\n}", KF_ERR_TRANSFORM,
		"w.wad.json:5:5: 'scale' and 'matrix' cannot both be given", "");

	/* duplicate names: at the second, naming the first's line */
	reject(HEAD "  \"refnodes\": [\n    {\"name\": \"house1\", \"ref\": \"h.wad.json\"},\n"
		"    {\"name\": \"house2\", \"ref\": \"h.wad.json\"},\n"
		"    {\"name\": \"house1\", \"ref\": \"h.wad.json\"}]\n}", KF_ERR_DUPLICATE,
		"w.wad.json:7:14: duplicate refnode name 'house1'", "(first at line 5)");
	reject(HEAD "  \"gi_volumes\": [\n    {\"name\": \"a\"},\n    {\"name\": \"b\"},\n    {\"name\": \"b\"},\n"
		"    {\"name\": \"a\"}]\n}", KF_ERR_DUPLICATE,
		"w.wad.json:7:14: duplicate gi_volume name 'b'", "(first at line 6)");

	/* names become directory names */
	reject("{\n  \"name\": \"my forest\",\n  \"layers\": []\n}", KF_ERR_SCHEMA,
		"w.wad.json:2:11: invalid character ' ' at index 2 in name 'my forest'", "[A-Za-z0-9_.-]");
	reject(HEAD "  \"refnodes\": [{\"name\": \"a/b\", \"ref\": \"a.glb\"}]\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:25: invalid character '/' at index 1 in name 'a/b'", "");
	reject(HEAD "  \"gi_volumes\": [{\"name\": \"caf\\u00e9\"}]\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:27: invalid character 0xc3 at index 3", "");
	reject("{\n  \"name\": \"..\",\n  \"layers\": []\n}", KF_ERR_SCHEMA,
		"w.wad.json:2:11: name '..' is not allowed", "");
	reject("{\n  \"name\": \"\",\n  \"layers\": []\n}", KF_ERR_SCHEMA,
		"w.wad.json:2:11: 'name' must not be empty", "");

	/* empty and mistyped paths */
	reject("{\n  \"name\": \"w\",\n  \"layers\": [\"a.glb\", \"\"]\n}", KF_ERR_SCHEMA,
		"w.wad.json:3:23: 'layers[1]' must not be empty", "");
	reject(HEAD "  \"refnodes\": [{\"name\": \"a\", \"ref\": \"\"}]\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:37: 'ref' must not be empty", "");
	reject(HEAD "  \"wads\": [\"\"]\n}", KF_ERR_SCHEMA, "w.wad.json:4:12: 'wads[0]' must not be empty", "");
	reject(HEAD "  \"bake\": {\"sky\": \"\"}\n}", KF_ERR_SCHEMA, "w.wad.json:4:19: 'sky' must not be empty", "");
	reject(HEAD "  \"refnodes\": [{\"name\": \"a\", \"ref\": \"a\", \"category\": \"\"}]\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:37: 'ref' must name a wad manifest (.wad.json) or a glTF scene", "got 'a'");
	reject(HEAD "  \"refnodes\": [{\"name\": \"a\", \"ref\": \"a.glb\", \"category\": \"\"}]\n}",
		KF_ERR_SCHEMA, "w.wad.json:4:58: 'category' must not be empty", "");
	reject("{\n  \"name\": \"w\",\n  \"layers\": [\"art.fbx\"]\n}", KF_ERR_SCHEMA,
		"w.wad.json:3:14: 'layers[0]' must name a glTF scene (.gltf or .glb), got 'art.fbx'", "");
	reject(HEAD "  \"wads\": [\"house.json\"]\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:12: 'wads[0]' must name a wad manifest (.wad.json)", "");
	reject(HEAD "  \"bake\": {\"sky\": \"day.hdr\"}\n}", KF_ERR_SCHEMA,
		"w.wad.json:4:19: 'sky' must name an OpenEXR image (.exr)", "");
}

static void test_load(void)
{
	kf_manifest m;
	kf_error err = {0};
	const char *p = test_data("manifest/village.wad.json");
	int rc = kf_manifest_load(p, &m, &err);
	CHECKF(rc == 0, "%s", err.msg);
	if (rc == 0) {
		CHECK(!strcmp(m.path, p) && !strcmp(m.name, "village"));
		CHECK(m.layer_count == 1 && m.refnode_count == 1 && m.volume_count == 1);
		/* the refnode's position is its "ref" (line 4, col 37 of the file) */
		CHECK(m.refnodes[0].loc.line == 4 && m.refnodes[0].loc.col == 37);
		CHECK(m.refnodes[0].loc.path == m.path);
	}
	kf_manifest_free(&m);

	rc = kf_manifest_load(test_data("manifest/no-such.wad.json"), &m, &err);
	CHECK(rc == -1 && err.id == KF_ERR_IO);
	CHECK_CONTAINS(err.msg, "no-such.wad.json: cannot open");
	kf_manifest_free(&m);
}

/* The example in manifests/README.md is a valid manifest meaning what the page says. */
static void test_readme_example(void)
{
	const char *src = getenv("KILN_SOURCE_DIR");
	char path[4096];
	snprintf(path, sizeof path, "%s/manifests/README.md", src ? src : ".");
	FILE *f = fopen(path, "rb");
	REQUIRE(f);
	static char doc[65536];
	size_t n = fread(doc, 1, sizeof doc - 1, f);
	fclose(f);
	doc[n] = 0;
	char *start = strstr(doc, "```json\n");
	REQUIRE(start);
	start += 8;
	char *end = strstr(start, "```");
	REQUIRE(end);
	kf_manifest m;
	kf_error err = {0};
	int rc = kf_manifest_parse("README.md", start, (size_t)(end - start), &m, &err);
	CHECKF(rc == 0, "%s", err.msg);
	if (rc == 0) {
		CHECK(!strcmp(m.name, "forest") && m.layer_count == 3 && m.wad_count == 1);
		REQUIRE(m.refnode_count == 2 && m.volume_count == 2);
		CHECK(m.refnodes[1].transform.m[0] == 2 && m.refnodes[1].transform.m[12] == 30);
		/* 45 degrees about +Y */
		CHECK_NEAR(m.refnodes[0].transform.m[8], sin(PI / 4), 1e-15);
		CHECK(m.volumes[0].variable_resolution && m.volumes[0].bake.rays == 1024);
		CHECK(m.volumes[1].memory_budget == 2621440 && m.volumes[1].transform.m[5] == 3);
		CHECK(m.bake.exclude_category_count == 2 && !strcmp(m.bake.sky, "sky/day.exr"));
	}
	kf_manifest_free(&m);
}

/* Every wad manifest of the sample world parses (cgltf's "load every sample model"). */
static int sample_count;

static int visit_sample(const char *path, const struct stat *st, int type, struct FTW *ftw)
{
	(void)st;
	(void)ftw;
	size_t n = strlen(path);
	if (type != FTW_F || n < 9 || strcmp(path + n - 9, ".wad.json"))
		return 0;
	kf_manifest m;
	kf_error err = {0};
	int rc = kf_manifest_load(path, &m, &err);
	CHECKF(rc == 0, "%s", err.msg);
	sample_count++;
	kf_manifest_free(&m);
	return 0;
}

static void test_sample_world(void)
{
	const char *src = getenv("KILN_SOURCE_DIR");
	char dir[4096];
	snprintf(dir, sizeof dir, "%s/manifests", src ? src : ".");
	CHECK(nftw(dir, visit_sample, 16, FTW_PHYS) == 0);
	CHECKF(sample_count > 0, "no *.wad.json under %s", dir);
}

static void test_extras(void)
{
	const char *what = "scene.glb: node 'hall_gi'";
	kf_gi_volume v;
	kf_error err = {0};
	int rc = kf_gi_volume_parse_extras(what, "{\"priority\": 2, \"voxel_size\": 0.25, "
		"\"memory_budget_mib\": 1, \"bake\": {\"bounces\": 0}}", &v, &err);
	CHECKF(rc == 0, "%s", err.msg);
	CHECK(v.name == NULL); /* the caller names it after the node */
	CHECK(v.loc.line == 0);
	CHECK(v.priority == 2 && v.voxel_size == 0.25 && v.memory_budget == 1048576);
	CHECK(v.compression && !v.variable_resolution && !v.band0_full_float);
	CHECK(v.bake.has_bounces && v.bake.bounces == 0 && !v.bake.has_rays && v.bake.rays == 512);
	kf_mat4 id = kf_mat4_identity();
	check_mat(&v.transform, &id, "extras transform");
	kf_gi_volume_free(&v);

	rc = kf_gi_volume_parse_extras(what, "{\"name\": \"hall\"}", &v, &err);
	CHECK(rc == 0 && v.name && !strcmp(v.name, "hall") && v.memory_budget == 8u << 20);
	kf_gi_volume_free(&v);

	rc = kf_gi_volume_parse_extras(what, "{}", &v, &err);
	CHECK(rc == 0 && v.name == NULL && v.voxel_size == 1.0);
	kf_gi_volume_free(&v);

	/* errors name the node and the key, not a line:col inside a glTF string */
	rc = kf_gi_volume_parse_extras(what, "{\"priority\": 1, \"translation\": [0, 0, 0]}", &v, &err);
	CHECK(rc == -1 && err.id == KF_ERR_SCHEMA);
	CHECK_CONTAINS(err.msg, "scene.glb: node 'hall_gi': 'translation' is not allowed");
	CHECK(v.name == NULL);
	kf_gi_volume_free(&v);
	rc = kf_gi_volume_parse_extras(what, "{\"matrix\": []}", &v, &err);
	CHECK(rc == -1);
	CHECK_CONTAINS(err.msg, "node 'hall_gi': 'matrix' is not allowed");
	rc = kf_gi_volume_parse_extras(what, "{\"bake\": {\"rays\": \"many\"}}", &v, &err);
	CHECK(rc == -1 && err.id == KF_ERR_SCHEMA);
	CHECK_CONTAINS(err.msg, "scene.glb: node 'hall_gi': in 'bake': 'rays' must be an integer, got string");
	rc = kf_gi_volume_parse_extras(what, "{\"voxelsize\": 1}", &v, &err);
	CHECK(rc == -1);
	CHECK_CONTAINS(err.msg, "scene.glb: node 'hall_gi': unknown key 'voxelsize' (did you mean 'voxel_size'?)");
	rc = kf_gi_volume_parse_extras(what, "{\"name\": \"a b\"}", &v, &err);
	CHECK(rc == -1);
	CHECK_CONTAINS(err.msg, "node 'hall_gi': invalid character ' '");
	rc = kf_gi_volume_parse_extras(what, "[1]", &v, &err);
	CHECK(rc == -1);
	CHECK_CONTAINS(err.msg, "node 'hall_gi': 'gi_volume' must be an object, got array");
	/* a syntax error keeps jansson's position within the extras text */
	rc = kf_gi_volume_parse_extras(what, "{\"priority\": }", &v, &err);
	CHECK(rc == -1 && err.id == KF_ERR_SYNTAX);
	CHECK_CONTAINS(err.msg, "scene.glb: node 'hall_gi': extras:1:14: syntax error");
	kf_gi_volume_free(&v);
}

/* A wad's fog and a node's fog box: the values, the defaults, errors naming the node. */
static void test_fog(void)
{
	const char *text = HEAD "  \"fog\": {\"density\": 0.05, \"albedo\": [0.9, 0.8, 0.7], "
		"\"falloff_height\": 12, \"falloff_base\": -3}\n}";
	kf_manifest m;
	kf_error err = {0};
	REQUIRE(kf_manifest_parse("w.wad.json", text, strlen(text), &m, &err) == 0);
	CHECK(m.has_fog && m.fog.density == 0.05 && m.fog.albedo[0] == 0.9 && m.fog.albedo[1] == 0.8 &&
		m.fog.albedo[2] == 0.7 && m.fog.falloff_height == 12 && m.fog.falloff_base == -3);
	kf_manifest_free(&m);
	text = HEAD "  \"fog\": {\"density\": 0.2}\n}";
	REQUIRE(kf_manifest_parse("w.wad.json", text, strlen(text), &m, &err) == 0);
	CHECK(m.has_fog && m.fog.density == 0.2 && m.fog.albedo[0] == 1 && m.fog.albedo[1] == 1 &&
		m.fog.albedo[2] == 1 && m.fog.falloff_height == 0 && m.fog.falloff_base == 0);
	kf_manifest_free(&m);
	text = HEAD "  \"bake\": {}\n}";
	REQUIRE(kf_manifest_parse("w.wad.json", text, strlen(text), &m, &err) == 0);
	CHECK(!m.has_fog);
	kf_manifest_free(&m);

	const char *what = "scene.gltf: node 'mist'";
	kf_fog f;
	CHECK(kf_fog_parse_extras(what, "{\"density\": 1.5, \"falloff_height\": 0.5}", &f, &err) == 0);
	CHECK(f.density == 1.5 && f.falloff_height == 0.5 && f.albedo[2] == 1);
	CHECK(kf_fog_parse_extras(what, "{\"density\": 1, \"albedo\": [0, 0, 2]}", &f, &err) == -1);
	CHECK_CONTAINS(err.msg, "scene.gltf: node 'mist': in 'fog': 'albedo[2]' must be between 0 and 1");
	CHECK(kf_fog_parse_extras(what, "{\"denisty\": 1}", &f, &err) == -1 && err.id == KF_ERR_SCHEMA);
	CHECK_CONTAINS(err.msg, "node 'mist': in 'fog': unknown key 'denisty' (did you mean 'density'?)");
	CHECK(kf_fog_parse_extras(what, "{}", &f, &err) == -1);
	CHECK_CONTAINS(err.msg, "node 'mist': in 'fog': fog: missing required key 'density'");
	CHECK(kf_fog_parse_extras(what, "{\"density\": }", &f, &err) == -1 && err.id == KF_ERR_SYNTAX);
	CHECK_CONTAINS(err.msg, "scene.gltf: node 'mist': extras:1:13");
}

/* Every prefix of a valid manifest, and every one-byte corruption of it, parses or fails
 * with a positioned message; under ASan this is the "no crash, no leak" check. */
static void test_truncation(void)
{
	const char *text = full_text;
	size_t n = strlen(text);
	int ok = 0, failed = 0, bad = 0;
	char *buf = malloc(n + 1);
	REQUIRE(buf);
	for (size_t len = 0; len <= n; len++) {
		memcpy(buf, text, len); /* exactly len bytes: ASan flags any read past them */
		kf_manifest m;
		kf_error err = {0};
		if (kf_manifest_parse("t.wad.json", buf, len, &m, &err) == 0)
			ok++;
		else if (err.id != KF_OK && !strncmp(err.msg, "t.wad.json:", 11))
			failed++;
		else
			bad++;
		kf_manifest_free(&m);
	}
	/* the whole text and the text without its final newline parse; nothing shorter does */
	CHECK(ok == 2);
	CHECK(failed == (int)n - 1);
	CHECK(bad == 0);
	static const char subst[] = {'}', ']', '"', '0', ',', '\\', ' ', 'x', '\0', '\x80'};
	bad = 0;
	for (size_t i = 0; i < n; i++)
		for (size_t k = 0; k < sizeof subst; k++) {
			memcpy(buf, text, n);
			buf[i] = subst[k];
			kf_manifest m;
			kf_error err = {0};
			if (kf_manifest_parse("t.wad.json", buf, n, &m, &err) != 0 &&
				(err.id == KF_OK || strncmp(err.msg, "t.wad.json:", 11)))
				bad++;
			kf_manifest_free(&m);
		}
	CHECK(bad == 0);
	free(buf);
}

/* formats/read_file.h, the one whole-file reader: exact bytes (NULs included) and a NUL after
 * them; a missing file and a directory are I/O errors naming the path, errno kept */
static void test_read_file(void)
{
	char dir[] = "/tmp/kiln-readfile-XXXXXX";
	REQUIRE(mkdtemp(dir) != NULL);
	char path[256];
	snprintf(path, sizeof path, "%s/blob", dir);
	uint8_t bytes[70000];
	for (size_t i = 0; i < sizeof bytes; i++)
		bytes[i] = (uint8_t)(i * 131 + (i >> 8));
	FILE *f = fopen(path, "wb");
	REQUIRE(f && fwrite(bytes, 1, sizeof bytes, f) == sizeof bytes);
	fclose(f);
	void *data;
	size_t size;
	kf_error err = {0};
	CHECK(kf_read_file(path, &data, &size, &err) == 0);
	CHECK(size == sizeof bytes && memcmp(data, bytes, size) == 0 && ((char *)data)[size] == 0);
	free(data);
	char missing[300];
	snprintf(missing, sizeof missing, "%s/none.json", dir);
	errno = 0;
	CHECK(kf_read_file(missing, &data, &size, &err) == -1 && data == NULL && err.id == KF_ERR_IO);
	CHECK(errno == ENOENT);
	CHECK(strstr(err.msg, missing) && strstr(err.msg, "cannot open"));
	CHECK(kf_read_file(dir, &data, &size, &err) == -1 && err.id == KF_ERR_IO && errno == EISDIR);
	CHECK(strstr(err.msg, "cannot read"));
	/* empty */
	f = fopen(path, "wb");
	fclose(f);
	CHECK(kf_read_file(path, &data, &size, &err) == 0 && size == 0 && ((char *)data)[0] == 0);
	free(data);
	unlink(path);
	rmdir(dir);
}

/* Transform values a double holds but a float does not (1e39; before: accepted, infinite in
 * the bake's single-precision geometry), at the value's file:line:col; FLT_MAX itself passes,
 * and a value that overflows the determinant keeps its own message. */
static void test_float_range(void)
{
	reject(HEAD "  \"refnodes\": [{\"name\": \"a\", \"ref\": \"a.glb\",\n    \"translation\": [1e39, 0, 0]}]\n}",
		KF_ERR_TRANSFORM, "w.wad.json:5:21: 'translation[0]' is 1e+39, beyond a 32-bit float's range",
		"single precision");
	reject(HEAD "  \"gi_volumes\": [{\"name\": \"v\", \"scale\": [1, 1, -2e39]}]\n}", KF_ERR_TRANSFORM,
		"w.wad.json:4:48: 'scale[2]' is -2e+39", "");
	reject(HEAD "  \"gi_volumes\": [{\"name\": \"v\",\n    \"matrix\": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 4e38, 1]}]\n}",
		KF_ERR_TRANSFORM, "w.wad.json:5:58: 'matrix[14]' is 4e+38", "");
	reject(HEAD "  \"refnodes\": [{\"name\": \"a\", \"ref\": \"a.glb\", \"rotation\": [0, 0, 0, 1e39]}]\n}",
		KF_ERR_TRANSFORM, "'rotation' must be a unit quaternion", "");
	const char *ok = HEAD "  \"refnodes\": [{\"name\": \"a\", \"ref\": \"a.glb\", \"translation\": [3.4e38, -3.4e38, 0]}]\n}";
	kf_manifest m;
	kf_error err = {0};
	CHECKF(kf_manifest_parse("w.wad.json", ok, strlen(ok), &m, &err) == 0, "%s", err.msg);
	CHECK(m.refnode_count == 1 && m.refnodes[0].transform.m[12] == 3.4e38);
	kf_manifest_free(&m);
}

int main(void)
{
	test_read_file();
	make_full_text();
	test_minimal();
	test_full();
	test_rejects();
	test_load();
	test_readme_example();
	test_sample_world();
	test_extras();
	test_fog();
	test_truncation();
	test_float_range();
	return test_finish();
}
