/* test_flatten.c - flattening: nested refnodes, layer overrides, stacked wads, rejects, and a
 * million-instance explosion within a stated memory bound.
 *
 * The oracle for transforms is independent of linalg.h: points are moved level by level with
 * the quaternion rotation formula v' = v + 2w(q x v) + 2 q x (q x v), never through matrices. */
#include <math.h>
#include <sys/resource.h>

#include "pipeline/world/deps.h"
#include "pipeline/world/index.h"
#include "pipeline/world/world.h"
#include "pipeline/bake/gather.h"
#include "pipeline/bake/surfel.h"
#include "pipeline/volume/estimate.h"
#include "pipeline/volume/volbake.h"
#include "test.h"
#include "world_fixture.h"

typedef struct v3 { double x, y, z; } v3;

static v3 cross(v3 a, v3 b) { return (v3){a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x}; }

/* p -> T + R(q) (S * p) with q = (x, y, z, w) normalised. */
static v3 trs(v3 p, const double t[3], const double q0[4], const double s[3])
{
	double n = sqrt(q0[0] * q0[0] + q0[1] * q0[1] + q0[2] * q0[2] + q0[3] * q0[3]);
	v3 q = {q0[0] / n, q0[1] / n, q0[2] / n};
	double w = q0[3] / n;
	v3 v = {p.x * s[0], p.y * s[1], p.z * s[2]};
	v3 c1 = cross(q, v);
	v3 c2 = cross(q, c1);
	v3 r = {v.x + 2 * w * c1.x + 2 * c2.x, v.y + 2 * w * c1.y + 2 * c2.y, v.z + 2 * w * c1.z + 2 * c2.z};
	return (v3){r.x + t[0], r.y + t[1], r.z + t[2]};
}

static v3 inst_point(const kp_instance *in, v3 p)
{
	const double *m = in->xf;
	return (v3){m[0] * p.x + m[3] * p.y + m[6] * p.z + m[9], m[1] * p.x + m[4] * p.y + m[7] * p.z + m[10],
		m[2] * p.x + m[5] * p.y + m[8] * p.z + m[11]};
}

static int load_limited(const char *dir, const char *rel, uint64_t max_instances, kp_world *w,
	kf_error *err)
{
	char path[4096];
	snprintf(path, sizeof path, "%s/%s", dir, rel);
	const char *m[1] = {path};
	kp_world_options o = {.max_instances = max_instances};
	return kp_world_load(m, 1, &o, w, err);
}

static int load(const char *dir, const char *rel, kp_world *w, kf_error *err)
{
	return load_limited(dir, rel, 0, w, err);
}

/* village -> house (TRS) -> table (TRS) -> cup.gltf (matrix) -> node TRS -> child node TRS */
static void test_nesting(void)
{
	const char *d = fx_tmpdir();
	fx_write(d, "kiln.project", "");
	fx_write(d, "village.wad.json",
		"{\"name\": \"village\", \"layers\": [],\n"
		" \"refnodes\": [{\"name\": \"house1\", \"ref\": \"prefabs/house.wad.json\",\n"
		"   \"translation\": [10, 0, -4], \"rotation\": [0, 0.3826834, 0, 0.9238795], \"scale\": [2, 2, 2]}]}\n");
	fx_write(d, "prefabs/house.wad.json",
		"{\"name\": \"house\", \"layers\": [],\n"
		" \"refnodes\": [{\"name\": \"table1\", \"ref\": \"table.wad.json\",\n"
		"   \"translation\": [1, 0.5, 2], \"rotation\": [0.2588190, 0, 0, 0.9659258]}]}\n");
	/* matrix: translate (0, 0.8, 0), uniform scale 0.5, column-major */
	fx_write(d, "prefabs/table.wad.json",
		"{\"name\": \"table\", \"layers\": [],\n"
		" \"refnodes\": [{\"name\": \"cup\", \"ref\": \"cup.gltf\",\n"
		"   \"matrix\": [0.5,0,0,0, 0,0.5,0,0, 0,0,0.5,0, 0,0.8,0,1]}]}\n");
	fx_gltf(d, "prefabs/cup.gltf",
		"[{\"name\": \"cup\", \"translation\": [0.1, 0, 0], \"rotation\": [0, 0, 0.7071068, 0.7071068], \"children\": [1]},\n"
		" {\"name\": \"body\", \"mesh\": 0, \"scale\": [1, 3, 1], \"translation\": [0, 0, 0.25]}]", "[0]");
	kp_world w;
	kf_error err = {0};
	int rc = load(d, "village.wad.json", &w, &err);
	CHECKF(rc == 0, "%s", err.msg);
	REQUIRE(rc == 0);
	CHECK(w.instance_count == 1);
	CHECK(w.mesh_count == 1);
	CHECK(w.wad_count == 1);
	CHECK(w.chain_count >= 4);
	REQUIRE(w.instance_count == 1);
	const double t0[3] = {10, 0, -4}, q0[4] = {0, 0.3826834, 0, 0.9238795}, s0[3] = {2, 2, 2};
	const double t1[3] = {1, 0.5, 2}, q1[4] = {0.2588190, 0, 0, 0.9659258}, s1[3] = {1, 1, 1};
	const double t2[3] = {0, 0.8, 0}, q2[4] = {0, 0, 0, 1}, s2[3] = {0.5, 0.5, 0.5};
	const double t3[3] = {0.1, 0, 0}, q3[4] = {0, 0, 0.7071068, 0.7071068}, s3[3] = {1, 1, 1};
	const double t4[3] = {0, 0, 0.25}, q4[4] = {0, 0, 0, 1}, s4[3] = {1, 3, 1};
	v3 verts[3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
	for (int i = 0; i < 3; i++) {
		v3 p = verts[i];
		p = trs(p, t4, q4, s4);
		p = trs(p, t3, q3, s3);
		p = trs(p, t2, q2, s2);
		p = trs(p, t1, q1, s1);
		p = trs(p, t0, q0, s0);
		v3 k = inst_point(&w.instances[0], verts[i]);
		CHECK_NEAR(k.x, p.x, 1e-6);
		CHECK_NEAR(k.y, p.y, 1e-6);
		CHECK_NEAR(k.z, p.z, 1e-6);
	}
	/* the chain of the instance runs village -> house -> table -> cup.gltf */
	const kp_chain *ch = &w.chains[w.instances[0].chain];
	CHECK(ch->file_count == 4);
	if (ch->file_count == 4) {
		CHECK(strcmp(w.files[ch->files[0]].path, "village.wad.json") == 0);
		CHECK(strcmp(w.files[ch->files[3]].path, "prefabs/cup.gltf") == 0);
	}
	kp_world_free(&w);
}

/* A later layer overrides an earlier layer's node by path; new nodes add. */
static void test_layers(void)
{
	const char *d = fx_tmpdir();
	fx_gltf(d, "art.gltf",
		"[{\"name\": \"house\", \"children\": [1, 2]},\n"
		" {\"name\": \"door\", \"mesh\": 0, \"translation\": [1, 0, 0]},\n"
		" {\"name\": \"wall\", \"mesh\": 0, \"translation\": [0, 0, 3]}]", "[0]");
	fx_gltf(d, "design.gltf",
		"[{\"name\": \"house\", \"children\": [1, 2]},\n"
		" {\"name\": \"door\", \"translation\": [5, 0, 0], \"extras\": {\"kiln\": {\"exclude_from_bake\": true}}},\n"
		" {\"name\": \"crate\", \"mesh\": 0, \"translation\": [0, 7, 0]}]", "[0]");
	fx_write(d, "w.wad.json", "{\"name\": \"w\", \"layers\": [\"art.gltf\", \"design.gltf\"]}\n");
	kp_world w;
	kf_error err = {0};
	int rc = load(d, "w.wad.json", &w, &err);
	CHECKF(rc == 0, "%s", err.msg);
	REQUIRE(rc == 0);
	CHECK(w.instance_count == 3); /* door (overridden), wall, crate (added) */
	int door = 0, wall = 0, crate = 0;
	for (uint64_t i = 0; i < w.instance_count; i++) {
		const kp_instance *in = &w.instances[i];
		double tx = in->xf[9], ty = in->xf[10], tz = in->xf[11];
		if (fabs(tx - 5) < 1e-12 && fabs(ty) < 1e-12) {
			door++;
			CHECK(in->flags & KP_INST_EXCLUDED);
		}
		if (fabs(tz - 3) < 1e-12) {
			wall++;
			CHECK(!(in->flags & KP_INST_EXCLUDED));
		}
		if (fabs(ty - 7) < 1e-12)
			crate++;
		CHECK(fabs(tx - 1) > 1e-9); /* the old door position is gone */
	}
	CHECK(door == 1 && wall == 1 && crate == 1);
	/* the override layer reaches the graph as a layer edge */
	uint32_t layer_edges = 0;
	for (uint32_t e = 0; e < w.edge_count; e++)
		layer_edges += w.edges[e].kind == KP_EDGE_LAYER;
	CHECK(layer_edges == 2);
	kp_world_free(&w);
}

/* A stacked wad loads as its own wad inside its parent; its volume sees the parent's geometry. */
static void test_stacked(void)
{
	const char *d = fx_tmpdir();
	fx_gltf(d, "forest.gltf", "[{\"name\": \"ground\", \"mesh\": 0, \"scale\": [20, 20, 1]}]", "[0]");
	fx_gltf(d, "house/house.gltf", "[{\"name\": \"hut\", \"mesh\": 0, \"translation\": [1, 1, 0]}]", "[0]");
	fx_write(d, "forest.wad.json",
		"{\"name\": \"forest\", \"layers\": [\"forest.gltf\"], \"wads\": [\"house/house.wad.json\"],\n"
		" \"gi_volumes\": [{\"name\": \"clearing\", \"scale\": [10, 10, 10]}]}\n");
	fx_write(d, "house/house.wad.json",
		"{\"name\": \"house\", \"layers\": [\"house.gltf\"],\n"
		" \"gi_volumes\": [{\"name\": \"inside\", \"translation\": [1, 1, 0], \"priority\": 5}]}\n");
	kp_world w;
	kf_error err = {0};
	int rc = load(d, "forest.wad.json", &w, &err);
	CHECKF(rc == 0, "%s", err.msg);
	REQUIRE(rc == 0);
	CHECK(w.wad_count == 2);
	REQUIRE(w.wad_count == 2);
	CHECK(strcmp(w.wads[1].name, "house") == 0);
	CHECK(w.wads[1].parent == 0);
	CHECK(w.volume_count == 2);
	kp_index ix;
	REQUIRE(kp_index_build(&w, &ix, &err) == 0);
	int32_t forest_scene = kp_world_find_file(&w, "forest.gltf");
	int32_t house_scene = kp_world_find_file(&w, "house/house.gltf");
	CHECK(forest_scene >= 0 && house_scene >= 0);
	for (uint32_t v = 0; v < w.volume_count; v++) {
		kp_volume_deps dp;
		REQUIRE(kp_volume_deps_compute(&w, &ix, v, &dp, &err) == 0);
		bool has_forest = false, has_house = false;
		for (uint32_t k = 0; k < dp.file_count; k++) {
			has_forest |= (int32_t)dp.files[k] == forest_scene;
			has_house |= (int32_t)dp.files[k] == house_scene;
		}
		/* each bakes in the other's context */
		CHECK(has_forest && has_house);
		if (strcmp(w.volumes[v].name, "clearing") == 0) {
			CHECK(dp.volume_count == 1); /* the house's higher-priority volume blends into it */
			CHECK(dp.instance_count == 2);
		} else {
			CHECK(dp.volume_count == 0);
		}
		kp_volume_deps_free(&dp);
	}
	kp_index_free(&ix);
	kp_world_free(&w);
}

static void expect_fail(const char *d, const char *top, kf_error_id id, const char *needle, const char *needle2)
{
	kp_world w;
	kf_error err = {0};
	int rc = load(d, top, &w, &err);
	CHECKF(rc != 0, "%s loaded but should fail with '%s'", top, needle);
	CHECKF(err.id == id, "id %s, want %s: %s", kf_error_name(err.id), kf_error_name(id), err.msg);
	CHECK_CONTAINS(err.msg, needle);
	if (needle2)
		CHECK_CONTAINS(err.msg, needle2);
	kp_world_free(&w);
}

static void test_rejects(void)
{
	const char *d = fx_tmpdir();
	fx_write(d, "kiln.project", "");
	fx_gltf(d, "tri.gltf", "[{\"name\": \"t\", \"mesh\": 0}]", "[0]");
	/* a missing layer: the message points at the path value */
	fx_write(d, "missing_layer.wad.json", "{\"name\": \"a\",\n  \"layers\": [\"tri.gltf\", \"nope.glb\"]}\n");
	expect_fail(d, "missing_layer.wad.json", KF_ERR_MISSING, "missing_layer.wad.json:2:26:", "'nope.glb' not found");
	/* a missing refnode target */
	fx_write(d, "missing_ref.wad.json",
		"{\"name\": \"a\", \"layers\": [],\n \"refnodes\": [\n  {\"name\": \"r\", \"ref\": \"gone.wad.json\"}]}\n");
	expect_fail(d, "missing_ref.wad.json", KF_ERR_MISSING, "missing_ref.wad.json:3:", "'gone.wad.json' not found");
	/* a refnode cycle a -> b -> c -> a prints the whole chain */
	fx_write(d, "cyc_a.wad.json", "{\"name\": \"a\", \"layers\": [],\n \"refnodes\": [{\"name\": \"b\", \"ref\": \"cyc_b.wad.json\"}]}\n");
	fx_write(d, "cyc_b.wad.json", "{\"name\": \"b\", \"layers\": [],\n \"refnodes\": [{\"name\": \"c\", \"ref\": \"cyc_c.wad.json\"}]}\n");
	fx_write(d, "cyc_c.wad.json", "{\"name\": \"c\", \"layers\": [],\n \"refnodes\": [{\"name\": \"a\", \"ref\": \"cyc_a.wad.json\"}]}\n");
	expect_fail(d, "cyc_a.wad.json", KF_ERR_CYCLE, "refnode cycle: cyc_a.wad.json -> cyc_b.wad.json (",
		"/cyc_a.wad.json:2:36) -> cyc_c.wad.json (");
	expect_fail(d, "cyc_a.wad.json", KF_ERR_CYCLE, "/cyc_b.wad.json:2:36) -> cyc_a.wad.json (", "/cyc_c.wad.json:2:36)");
	/* a cycle through glTF extras names the node */
	fx_gltf(d, "self.gltf", "[{\"name\": \"loop\", \"extras\": {\"kiln\": {\"ref\": \"self_wad.wad.json\"}}}]", "[0]");
	fx_write(d, "self_wad.wad.json", "{\"name\": \"s\", \"layers\": [\"self.gltf\"]}\n");
	expect_fail(d, "self_wad.wad.json", KF_ERR_CYCLE, "self.gltf: node 'loop': kiln.ref", NULL);
	/* a path leaving the project root */
	const char *outside = fx_tmpdir();
	fx_gltf(outside, "far.gltf", "[{\"name\": \"t\", \"mesh\": 0}]", "[0]");
	char man[8192];
	snprintf(man, sizeof man, "{\"name\": \"a\",\n \"layers\": [\"%s/far.gltf\"]}\n", outside);
	fx_write(d, "escape.wad.json", "%s", man);
	expect_fail(d, "escape.wad.json", KF_ERR_PATH, "escape.wad.json:2:13:", "leaves the project root");
	/* ... unless the manifest allows it */
	snprintf(man, sizeof man, "{\"name\": \"a\", \"allow_outside_root\": true,\n \"layers\": [\"%s/far.gltf\"]}\n", outside);
	fx_write(d, "escape_ok.wad.json", "%s", man);
	kp_world w;
	kf_error err = {0};
	CHECKF(load(d, "escape_ok.wad.json", &w, &err) == 0, "%s", err.msg);
	kp_world_free(&w);
	/* two stacked wads with one name */
	fx_write(d, "dup_top.wad.json", "{\"name\": \"top\", \"layers\": [], \"wads\": [\"dup1.wad.json\", \"dup2.wad.json\"]}\n");
	fx_write(d, "dup1.wad.json", "{\"name\": \"same\", \"layers\": []}\n");
	fx_write(d, "dup2.wad.json", "{\n  \"name\": \"same\", \"layers\": []}\n");
	expect_fail(d, "dup_top.wad.json", KF_ERR_DUPLICATE, "dup2.wad.json:2:11:", "wad name 'same' is already used");
	/* a volume instanced twice under one name in a wad */
	fx_write(d, "vol_prefab.wad.json", "{\"name\": \"p\", \"layers\": [], \"gi_volumes\": [{\"name\": \"v\"}]}\n");
	fx_gltf(d, "vol_dup.gltf", "[{\"name\": \"r\", \"extras\": {\"kiln\": {\"ref\": \"vol_prefab.wad.json\"}}}]", "[0]");
	fx_write(d, "vol_dup.wad.json",
		"{\"name\": \"d\", \"layers\": [\"vol_dup.gltf\"],\n"
		" \"refnodes\": [{\"name\": \"r\", \"ref\": \"vol_prefab.wad.json\"}]}\n");
	expect_fail(d, "vol_dup.wad.json", KF_ERR_DUPLICATE, "GI volume 'r/v' is already defined in wad 'd'", NULL);
	/* a GI volume in glTF extras without a name takes its node's: the name rule applies */
	fx_gltf(d, "vol_dots.gltf", "[{\"name\": \"..\", \"extras\": {\"kiln\": {\"gi_volume\": {\"priority\": 1}}}}]", "[0]");
	fx_write(d, "vol_dots.wad.json", "{\"name\": \"a\", \"layers\": [\"vol_dots.gltf\"]}\n");
	expect_fail(d, "vol_dots.wad.json", KF_ERR_SCHEMA, "the GI volume takes its node's name: vol_dots.gltf: node '..'",
		"name '..' is not allowed");
	/* "gi_volume": {} is a volume with every default (tinygltf's Value dropped empty objects) */
	{
		fx_gltf(d, "vol_empty.gltf", "[{\"name\": \"hall\", \"extras\": {\"kiln\": {\"gi_volume\": {}}}}]", "[0]");
		fx_write(d, "vol_empty.wad.json", "{\"name\": \"a\", \"layers\": [\"vol_empty.gltf\"]}\n");
		kp_world ew;
		kf_error eerr = {0};
		CHECKF(load(d, "vol_empty.wad.json", &ew, &eerr) == 0, "%s", eerr.msg);
		CHECKF(ew.volume_count == 1 && strcmp(ew.volumes[0].name, "hall") == 0 &&
			ew.volumes[0].def.priority == 0 && ew.volumes[0].def.voxel_size == 1.0,
			"an empty gi_volume: %u volumes", ew.volume_count);
		kp_world_free(&ew);
	}
	fx_gltf(d, "vol_esc.gltf", "[{\"name\": \"../../escape\", \"extras\": {\"kiln\": {\"gi_volume\": {\"priority\": 1}}}}]", "[0]");
	fx_write(d, "vol_esc.wad.json", "{\"name\": \"a\", \"layers\": [\"vol_esc.gltf\"]}\n");
	expect_fail(d, "vol_esc.wad.json", KF_ERR_SCHEMA, "node '../../escape'", "invalid character '/' at index 2");
	/* wads stacked 300 deep: a limit error at the 257th, not a stack overflow */
	for (int i = 0; i < 300; i++) {
		char nm[64];
		snprintf(nm, sizeof nm, "deep/w%03d.wad.json", i);
		if (i < 299)
			fx_write(d, nm, "{\"name\": \"w%03d\", \"layers\": [], \"wads\": [\"w%03d.wad.json\"]}\n", i, i + 1);
		else
			fx_write(d, nm, "{\"name\": \"w%03d\", \"layers\": []}\n", i);
	}
	expect_fail(d, "deep/w000.wad.json", KF_ERR_LIMIT, "deep/w255.wad.json:1:", "wads stacked deeper than 256 levels");
	/* the files a glTF names stay inside the root too (#21): "..", percent escapes, a symlink
	 * to outside, and a layer that is itself a symlink out of the root */
	{
		const char *top = fx_tmpdir(); /* root = top/proj, the outside file beside it */
		char proj[300], room[300], dirp[300];
		snprintf(proj, sizeof proj, "%s/proj", top);
		snprintf(dirp, sizeof dirp, "%s/outside", top);
		mkdir(proj, 0777);
		mkdir(dirp, 0777);
		snprintf(room, sizeof room, "%s/outside/room.bin", top);
		fx_write(top, "outside/room.bin", "0123456789ab");
		fx_write(proj, "kiln.project", "");
		const char *uris[3] = {"../outside/room.bin", "%2e%2e/outside/room.bin", "inside_link.bin"};
		char lnk[320];
		snprintf(lnk, sizeof lnk, "%s/inside_link.bin", proj);
		REQUIRE(symlink(room, lnk) == 0);
		for (int i = 0; i < 3; i++) {
			char g[64], m[64];
			snprintf(g, sizeof g, "uri%d.gltf", i);
			snprintf(m, sizeof m, "uri%d.wad.json", i);
			fx_write(proj, g, "{\"asset\": {\"version\": \"2.0\"}, \"scene\": 0, \"scenes\": [{\"nodes\": []}],\n"
				" \"buffers\": [{\"byteLength\": 12, \"uri\": \"%s\"}]}\n", uris[i]);
			fx_write(proj, m, "{\"name\": \"a\", \"layers\": [\"%s\"]}\n", g);
			kp_world uw;
			kf_error uerr = {0};
			int urc = load(proj, m, &uw, &uerr);
			CHECKF(urc != 0, "buffer uri %s: loaded", uris[i]);
			/* a percent-escaped ".." is either read as the file it names (refused) or not found */
			CHECKF(uerr.id == KF_ERR_PATH || (i == 1 && uerr.id == KF_ERR_MISSING), "uri %s: %s: %s",
				uris[i], kf_error_name(uerr.id), uerr.msg);
			if (uerr.id == KF_ERR_PATH)
				CHECK_CONTAINS(uerr.msg, "leaves the project root");
			kp_world_free(&uw);
		}
		/* a layer symlinked inside the root to a scene outside it */
		fx_gltf(dirp, "far.gltf", "[{\"name\": \"t\", \"mesh\": 0}]", "[0]");
		char far[320], flnk[320];
		snprintf(far, sizeof far, "%s/far.gltf", dirp);
		snprintf(flnk, sizeof flnk, "%s/near.gltf", proj);
		REQUIRE(symlink(far, flnk) == 0);
		fx_write(proj, "near.wad.json", "{\"name\": \"a\", \"layers\": [\"near.gltf\"]}\n");
		expect_fail(proj, "near.wad.json", KF_ERR_PATH, "'near.gltf' leaves the project root", NULL);
	}
	/* a refnode to a file of unknown kind */
	fx_write(d, "notes.txt", "hello\n");
	fx_write(d, "bad_kind.wad.json", "{\"name\": \"a\", \"layers\": [], \"refnodes\": [{\"name\": \"n\", \"ref\": \"notes.txt\"}]}\n");
	expect_fail(d, "bad_kind.wad.json", KF_ERR_SCHEMA, "bad_kind.wad.json:1:", "must name a wad manifest");
	/* a broken glTF layer names the file */
	fx_write(d, "broken.gltf", "{\"asset\": {\"version\": \"2.0\"}, \"nodes\": [ }");
	fx_write(d, "broken_layer.wad.json", "{\"name\": \"a\", \"layers\": [\"broken.gltf\"]}\n");
	expect_fail(d, "broken_layer.wad.json", KF_ERR_SYNTAX, "broken.gltf", NULL);
}

/* Writes cup x table x house x village into d: n^3 cups from four small files. */
static void write_village(const char *d, int n)
{
	fx_gltf(d, "cup.gltf", "[{\"name\": \"cup\", \"mesh\": 0}]", "[0]");
	const char *names[3] = {"table", "house", "village"}, *refs[3] = {"cup.gltf", "table.wad.json", "house.wad.json"};
	for (int lvl = 0; lvl < 3; lvl++) {
		size_t cap = (size_t)n * 160 + 256, o = 0;
		char *buf = malloc(cap);
		o += (size_t)snprintf(buf + o, cap - o, "{\"name\": \"%s\", \"layers\": [], \"refnodes\": [\n", names[lvl]);
		for (int i = 0; i < n; i++)
			o += (size_t)snprintf(buf + o, cap - o, "%s{\"name\": \"r%d\", \"ref\": \"%s\", \"translation\": [%d, %d, 0]}\n",
				i ? "," : "", i, refs[lvl], i * (lvl == 0 ? 1 : lvl == 1 ? 1000 : 1000000), lvl);
		snprintf(buf + o, cap - o, "]}\n");
		char rel[64];
		snprintf(rel, sizeof rel, "%s.wad.json", names[lvl]);
		fx_write(d, rel, "%s", buf);
		free(buf);
	}
}

/* n^3 cups (n = 100 -> 10^6); the instance limit holds exactly at its count. */
static void test_explosion(void)
{
	int n = getenv("KILN_ASAN") ? 40 : 100;
	const char *d = fx_tmpdir();
	write_village(d, n);
	struct rusage before, after;
	getrusage(RUSAGE_SELF, &before);
	kp_world w;
	kf_error err = {0};
	int rc = load(d, "village.wad.json", &w, &err);
	getrusage(RUSAGE_SELF, &after);
	CHECKF(rc == 0, "%s", err.msg);
	REQUIRE(rc == 0);
	uint64_t expect = (uint64_t)n * n * n;
	CHECK(w.instance_count == expect);
	CHECK(w.mesh_count == 1);  /* one mesh shared by every instance */
	CHECK(w.file_count == 4);
	CHECK(w.triangle_count == expect);
	/* instance i of cup j of table k of house l sits at (j + 1000 k + 10^6 l, 0 + 1 + 2, 0) */
	uint64_t last = w.instance_count - 1;
	CHECK_NEAR(w.instances[last].xf[9], (n - 1) * (1.0 + 1000.0 + 1000000.0), 1e-6);
	CHECK_NEAR(w.instances[last].xf[10], 3.0, 1e-12);
	/* memory bound: 200 bytes per instance plus 64 MiB (ASan's shadow and redzones: x4) */
	double growth_mib = (double)(after.ru_maxrss - before.ru_maxrss) / 1024.0;
	double bound_mib = (200.0 * (double)expect) / (1024.0 * 1024.0) + 64.0;
	if (getenv("KILN_ASAN"))
		bound_mib *= 4;
	printf("explosion: %llu instances, peak RSS growth %.1f MiB (bound %.1f MiB), %zu bytes per instance record\n",
		(unsigned long long)expect, growth_mib, bound_mib, sizeof(kp_instance));
	CHECK(growth_mib < bound_mib);
	kp_world_free(&w);

	/* the limit: exactly n^3 loads, one fewer fails naming the wad, the count and the file */
	CHECKF(load_limited(d, "village.wad.json", expect, &w, &err) == 0, "%s", err.msg);
	CHECK(w.instance_count == expect);
	kp_world_free(&w);
	err = (kf_error){0};
	CHECK(load_limited(d, "village.wad.json", expect - 1, &w, &err) == -1);
	CHECK(err.id == KF_ERR_LIMIT);
	char want[128];
	snprintf(want, sizeof want, "reaches %llu mesh instances, the limit", (unsigned long long)expect - 1);
	CHECK_CONTAINS(err.msg, want);
	CHECK_CONTAINS(err.msg, "wad 'village'");
	CHECK_CONTAINS(err.msg, "cup.gltf");
	kp_world_free(&w);
}

/* 10^9 instances from four files of 1,000 refnodes (7.6 GB, then an abort, before the
 * limit): refused at the limit, quickly, with the memory of the limit's instances only. */
static void test_instance_limit(void)
{
	const char *d = fx_tmpdir();
	write_village(d, 1000);
	kp_world w;
	kf_error err = {0};
	CHECK(load_limited(d, "village.wad.json", 100000, &w, &err) == -1);
	CHECK(err.id == KF_ERR_LIMIT);
	CHECK_CONTAINS(err.msg, "reaches 100000 mesh instances");
	kp_world_free(&w);
}

/* ---- transforms beyond a float, and the volume estimate (kiln check) ---- */

/* 1e39 is a finite double but no float: every transform value (manifest TRS and matrix, glTF
 * node TRS), and every composed world transform, must stay within FLT_MAX, since the bake's
 * geometry is single precision (before: all accepted, infinite in the bake). */
static void test_float_range(void)
{
	const char *d = fx_tmpdir();
	fx_write(d, "kiln.project", "");
	fx_gltf(d, "tri.gltf", "[{\"name\": \"t\", \"mesh\": 0}]", "[0]");
	fx_write(d, "ref_t.wad.json", "{\"name\": \"a\", \"layers\": [],\n \"refnodes\": [{\"name\": \"r\", \"ref\": \"tri.gltf\",\n"
		"   \"translation\": [0, 1e39, 0]}]}\n");
	expect_fail(d, "ref_t.wad.json", KF_ERR_TRANSFORM, "ref_t.wad.json:3:23: 'translation[1]' is 1e+39",
		"beyond a 32-bit float's range");
	fx_write(d, "vol_s.wad.json", "{\"name\": \"a\", \"layers\": [],\n \"gi_volumes\": [{\"name\": \"v\", \"scale\": [1, 1, -1e39]}]}\n");
	expect_fail(d, "vol_s.wad.json", KF_ERR_TRANSFORM, "vol_s.wad.json:2:47: 'scale[2]' is -1e+39", NULL);
	fx_write(d, "ref_m.wad.json", "{\"name\": \"a\", \"layers\": [], \"refnodes\": [{\"name\": \"r\", \"ref\": \"tri.gltf\",\n"
		" \"matrix\": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 5e38, 0, 0, 1]}]}\n");
	expect_fail(d, "ref_m.wad.json", KF_ERR_TRANSFORM, "ref_m.wad.json:2:49: 'matrix[12]' is 5e+38", NULL);
	/* a glTF node: named by file and node */
	fx_gltf(d, "far.gltf", "[{\"name\": \"far\", \"mesh\": 0, \"translation\": [1e39, 0, 0]}]", "[0]");
	fx_write(d, "far.wad.json", "{\"name\": \"a\", \"layers\": [\"far.gltf\"]}\n");
	expect_fail(d, "far.wad.json", KF_ERR_TRANSFORM, "far.gltf: node 'far': translation[0] is 1e+39",
		"beyond a 32-bit float's range");
	/* each within range, their product not: 3e38 + 3e38 (a finite double) */
	fx_write(d, "inner.wad.json", "{\"name\": \"inner\", \"layers\": [],\n \"refnodes\": [{\"name\": \"t\", \"ref\": \"tri.gltf\", "
		"\"translation\": [3e38, 0, 0]}]}\n");
	fx_write(d, "outer.wad.json", "{\"name\": \"outer\", \"layers\": [],\n \"refnodes\": [{\"name\": \"in\", \"ref\": \"inner.wad.json\", "
		"\"translation\": [3e38, 0, 0]}]}\n");
	expect_fail(d, "outer.wad.json", KF_ERR_TRANSFORM, "inner.wad.json:2:36: refnode 't' (placed as 'in'): "
		"element 12 of its world matrix (column-major) is 6e+38", "beyond a 32-bit float's range");
	/* a mesh whose vertices, not its transform, pass it: a 3e38 scale of a unit triangle at 2e38 */
	fx_gltf(d, "big.gltf", "[{\"name\": \"big\", \"mesh\": 0, \"translation\": [2e38, 0, 0], "
		"\"scale\": [3e38, 1, 1]}]", "[0]");
	fx_write(d, "big.wad.json", "{\"name\": \"a\", \"layers\": [\"big.gltf\"]}\n");
	expect_fail(d, "big.wad.json", KF_ERR_TRANSFORM, "big.gltf: mesh 'tri': its world coordinates reach 5e+38",
		NULL);
	/* a volume from glTF extras keeps its node as its place (kiln check names it) */
	fx_gltf(d, "gv.gltf", "[{\"name\": \"hall\", \"scale\": [2, 2, 2], \"extras\": {\"kiln\": "
		"{\"gi_volume\": {\"voxel_size\": 1}}}}]", "[0]");
	fx_write(d, "gv.wad.json", "{\"name\": \"a\", \"layers\": [\"gv.gltf\"]}\n");
	kp_world w;
	kf_error err = {0};
	CHECKF(load(d, "gv.wad.json", &w, &err) == 0, "%s", err.msg);
	CHECK(w.volume_count == 1 && w.volumes[0].loc.line == 0);
	CHECK(w.volume_count == 1 && w.volumes[0].loc.path && strcmp(w.volumes[0].loc.path, "gv.gltf: node 'hall'") == 0);
	kp_world_free(&w);
}

/* The estimate kiln check prints and refuses by (pipeline/volume/estimate.h) against what the
 * bake does on the same world: its grid, samples and surfels, and a variable-resolution
 * volume's cells. The room is the inside of [-1, 1]^3: 24 m^2, one-sided. */
static void test_volume_estimate(void)
{
	const char *d = fx_tmpdir();
	fx_write(d, "kiln.project", "");
	fx_room_gltf(d, "room.gltf", 1.0f);
	fx_write(d, "e.wad.json", "{\"name\": \"e\", \"layers\": [\"room.gltf\"],\n"
		" \"bake\": {\"rays\": 16, \"surfel_spacing\": 0.25, \"bounces\": 1, \"margin\": 0.5},\n"
		" \"gi_volumes\": [\n"
		"  {\"name\": \"u\", \"scale\": [2, 2, 2], \"voxel_size\": 1},\n"
		"  {\"name\": \"c\", \"scale\": [2, 2, 2], \"voxel_size\": 0.05, \"memory_budget\": 1048576},\n"
		"  {\"name\": \"vr\", \"scale\": [3, 1.5, 3], \"variable_resolution\": true, \"indirection_cell\": 2,\n"
		"   \"memory_budget\": 65536},\n"
		"  {\"name\": \"dense\", \"scale\": [2, 2, 2], \"bake\": {\"surfel_spacing\": 0.0001}},\n"
		"  {\"name\": \"cells\", \"scale\": [600, 600, 600], \"variable_resolution\": true, \"indirection_cell\": 4}]}\n");
	kp_world w;
	kp_index ix;
	kf_error err = {0};
	REQUIRE(load(d, "e.wad.json", &w, &err) == 0);
	REQUIRE(w.volume_count == 5);
	REQUIRE(kp_index_build(&w, &ix, &err) == 0);
	kp_volume_estimate e[5];
	for (uint32_t i = 0; i < 5; i++)
		CHECKF(kp_volume_estimate_of(&w, &ix, i, &e[i], &err) == 0, "%s", err.msg);
	/* u: 4 m at 1 m voxels, 24 m^2 at 0.25 m spacing = 384 surfels */
	CHECK(e[0].dims[0] == 4 && e[0].dims[1] == 4 && e[0].dims[2] == 4 && e[0].samples == 64);
	CHECK_NEAR(e[0].spacing, 1.0, 0);
	CHECK_NEAR(e[0].surface, 24.0, 1e-9);
	CHECK_NEAR(e[0].surfels, 384.0, 1e-6);
	CHECK(e[0].tris == 12 && e[0].mem_textures == 64 * 20 && e[0].exr_w == 16 && e[0].exr_h == 4);
	/* res.png of a uniform 4 m box: one 4 m cell, 8 x 8 pixels */
	CHECK(e[0].png_w == 8 && e[0].png_h == 8 && e[0].png_bytes == 192);
	/* c: 80^3 voxels at 20 bytes overshoot 1 MiB: the grid rule coarsens to 37^3 */
	CHECK(e[1].dims[0] == 37 && e[1].dims[1] == 37 && e[1].dims[2] == 37);
	CHECK(e[1].spacing >= 4.0 / 37 && e[1].spacing < 4.0 / 36); /* the target; voxels 4 / 37 m */
	CHECK_NEAR(e[1].voxel[0], 4.0 / 37, 1e-12);
	/* the bake's own grid and surfel estimate, on the scene it gathers */
	for (uint32_t i = 0; i < 2; i++) {
		uint32_t dims[3];
		kp_volume_grid(&w.volumes[i], dims);
		CHECK(memcmp(dims, e[i].dims, sizeof dims) == 0);
		kp_bake_scene sc;
		REQUIRE(kp_gather_scene(&w, &ix, i, &sc, &err) == 0);
		double area;
		CHECK_NEAR(kp_surfel_estimate(&sc, 0.25, &area), e[i].surfels, 1e-9 * e[i].surfels);
		CHECK(sc.tri_count == e[i].tris);
		kp_bake_scene_free(&sc);
	}
	/* and the bake itself: its grid, its points and the surfels it cut (the room lies inside
	 * the region: no far surfels; 8 x 8 cells a face) */
	kp_bake_options bo = kp_volume_bake_options(&w.volumes[0]);
	bo.threads = 2;
	kp_hash key = {{0}};
	kp_volume_bake vb;
	REQUIRE(kp_volume_bake_run(&w, &ix, 0, kp_bake_cpu, &bo, NULL, 0, &key, &vb, &err) == 0);
	CHECK(memcmp(vb.vol.dims, e[0].dims, sizeof e[0].dims) == 0 && vb.points == e[0].samples);
	CHECKF(vb.stats.surfels == 384, "%llu surfels", (unsigned long long)vb.stats.surfels);
	kp_volume_bake_free(&vb);
	/* vr: a 6 x 3 x 6 m box at 2 m cells, the cells its plan lays out (the budget holds them) */
	CHECK(e[2].variable && e[2].cells[0] == 3 && e[2].cells[1] == 2 && e[2].cells[2] == 3);
	CHECK(e[2].cell_count == 18 && e[2].samples == (65536 - 4 * 18) / 20);
	bo = kp_volume_bake_options(&w.volumes[2]);
	bo.threads = 2;
	REQUIRE(kp_volume_bake_run(&w, &ix, 2, kp_bake_cpu, &bo, NULL, 0, &key, &vb, &err) == 0);
	CHECK(vb.variable && memcmp(vb.cells, e[2].cells, sizeof vb.cells) == 0);
	CHECKF(vb.points <= e[2].samples, "%llu points, at most %llu", (unsigned long long)vb.points,
		(unsigned long long)e[2].samples);
	kp_volume_bake_free(&vb);
	/* within every limit */
	for (uint32_t i = 0; i < 3; i++)
		for (int l = 0; l < KP_LIMIT_COUNT; l++)
			CHECKF(kp_volume_check_limit(&w, i, &e[i], (kp_volume_limit)l, &err) == 0, "%s", err.msg);
	/* dense: 24 m^2 at 0.1 mm = 2.4e9 surfels; the spacing that fits, by hand:
	 * 1e-4 x sqrt(2.4e9 / 2^27) x 1.001 = 0.00042329, up to three digits 0.000424 */
	CHECK_NEAR(e[3].surfels, 2.4e9, 1);
	CHECK(kp_volume_check_limit(&w, 3, &e[3], KP_LIMIT_SURFELS, &err) == -1 && err.id == KF_ERR_LIMIT);
	CHECK_CONTAINS(err.msg, "e.wad.json:8:3: volume 'e/dense': about 2.4e+09 surfels (24 m^2 of surface");
	CHECK_CONTAINS(err.msg, "over the 134217728 allowed: set surfel_spacing to 0.000424 m or more");
	/* cells: 1200 m at 4 m = 300^3 = 2.7e7 cells over 2^24; the edge that fits, as
	 * kp_varres_plan: cbrt(1200^3 / 2^24) x 1.01 = 4.7343, up to centimetres 4.74 */
	CHECK(e[4].cell_count == 27000000);
	CHECK(kp_volume_check_limit(&w, 4, &e[4], KP_LIMIT_CELLS, &err) == -1 && err.id == KF_ERR_LIMIT);
	CHECK_CONTAINS(err.msg, "e.wad.json:9:3: volume 'e/cells': variable resolution: a 1200 x 1200 x 1200 m box "
		"needs 300 x 300 x 300 indirection cells (27000000) at indirection_cell 4 m, over the 16777216 "
		"allowed: set indirection_cell to 4.74 m or more");
	/* and its res.png: 300 slices of 300 x 300 cells at 8 pixels, side by side */
	CHECK(e[4].png_w == 300ull * (300 * 8 + 1) - 1 && e[4].png_h == 2400);
	CHECK(kp_volume_check_limit(&w, 4, &e[4], KP_LIMIT_RES_PNG, &err) == -1);
	CHECK_CONTAINS(err.msg, "its debug image cells.res.png would be 720299 x 2400 pixels (5186152800 bytes), "
		"over the 1073741824 bytes allowed: set indirection_cell to ");
	kp_index_free(&ix);
	kp_world_free(&w);
}

int main(void)
{
	test_nesting();
	test_layers();
	test_stacked();
	test_rejects();
	test_explosion();
	test_instance_limit();
	test_float_range();
	test_volume_estimate();
	return test_finish();
}
