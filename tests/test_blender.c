/* test_blender.c - scenes made by Blender 3.4.1's own glTF exporter (tests/data/blender/,
 * made by scripts/blender/room.py and crate.py; README.md there): kiln must read what the
 * artist meant.
 *
 * Every expected value is derived here from the scripts' own parameters (the constants below
 * are copied from room.py and crate.py), never from kiln's output: Blender's axes are Z up and
 * the exporter (+Y Up) writes a Blender point (x, y, z) as glTF (x, z, -y); a Cube Empty of
 * display size 1 spans [-1, 1]^3, so an Empty at L with scale S is kiln's volume box of half
 * extent S at L; the exporter converts a point light's Blender watts W to candela as
 * W / (4 pi) * 683 (io_scene_gltf2/blender/exp/gltf2_blender_gather_lights.py,
 * __gather_intensity, lighting mode SPEC; PBR_WATTS_TO_LUMENS = 683 in
 * blender/com/gltf2_blender_conversion.py); it writes a Principled BSDF's emission as
 * emissiveFactor = colour * strength / max(colour * strength) and
 * KHR_materials_emissive_strength = max(colour * strength) when that exceeds 1
 * (gltf2_blender_gather_materials.py), so kiln's emissive (factor * strength) is colour *
 * strength. */
#include <jansson.h>
#include <strings.h>
#include <sys/wait.h>

#include "formats/manifest.h"
#include "formats/scene.h"
#include "pipeline/bake/bake.h"
#include "pipeline/bake/gather.h"
#include "pipeline/bake/surfel.h"
#include "pipeline/world/index.h"
#include "pipeline/world/world.h"
#include "run_kiln.h"
#include "test.h"
#include "world_fixture.h"

/* ---- room.py's and crate.py's parameters (Blender axes, metres) ---- */
static const double ROOM_LO[3] = {-3.0, -2.5, 0.0}, ROOM_HI[3] = {3.0, 2.5, 3.0};
enum { WALL_CUTS = 3, SPHERE_SEGMENTS = 16, SPHERE_RINGS = 8, CYL_VERTICES = 12, CRATE_CUTS = 0 };
static const double SPHERE_RADIUS = 0.6, SPHERE_LOCATION[3] = {1.4, 0.8, 0.6};
static const double PANEL_LOCATION[3] = {0.0, 0.0, 2.95};
static const double PANEL_EMISSION[3] = {1.0, 0.9, 0.7}, PANEL_STRENGTH = 5.0;
static const double LAMP_WATTS = 100.0, LAMP_COLOR[3] = {1.0, 0.9, 0.8};
static const double LAMP_LOCATION[3] = {0.5, 0.8, 2.2};
static const double GI_LOCATION[3] = {0.25, -0.4, 1.5}, GI_SCALE[3] = {2.6, 2.0, 1.4};
static const double GI_VOXEL = 0.5;
static const double CRATE_LOCATION[3] = {-1.6, 1.2, 0.4}, CRATE_ROT_Z = 30.0, CRATE_SCALE = 0.4;
static const double CRATE_HALF = 1.0;
/* the exporter's constant (gltf2_blender_conversion.py) */
static const double PBR_WATTS_TO_LUMENS = 683.0;

/* Blender (x, y, z) -> glTF (x, z, -y), and back */
static void to_gltf(const double b[3], double g[3]) { g[0] = b[0]; g[1] = b[2]; g[2] = -b[1]; }
static void to_blender(const double g[3], double b[3]) { b[0] = g[0]; b[1] = -g[2]; b[2] = g[1]; }
/* a Blender scale (per axis, so no sign) in glTF's axis order */
static void scale_to_gltf(const double s[3], double g[3]) { g[0] = s[0]; g[1] = s[2]; g[2] = s[1]; }

/* Triangles of a box whose faces are cut into (c+1)^2 quads and whose 12 edges are bevelled
 * with one segment: 6 faces of (c+1)^2 quads, 12 strips of c+1 quads, 8 corner triangles. */
static uint64_t bevelled_box_tris(int cuts)
{
	uint64_t n = (uint64_t)cuts + 1;
	return 6 * 2 * n * n + 12 * 2 * n + 8;
}
/* A UV sphere: the two polar rings are triangle fans, the other rings - 2 bands quads. */
static uint64_t uv_sphere_tris(int seg, int rings) { return 2 * (uint64_t)seg + 2 * (uint64_t)seg * (rings - 2); }
/* A cylinder with triangle-fan caps: v side quads, v triangles a cap. */
static uint64_t cylinder_tris(int v) { return 2 * (uint64_t)v + 2 * (uint64_t)v; }

static const kf_mesh *find_mesh(const kf_scene *s, const char *name)
{
	for (uint32_t i = 0; i < s->mesh_count; i++)
		if (strcmp(s->meshes[i].name, name) == 0)
			return &s->meshes[i];
	return NULL;
}

static const kf_node *find_node(const kf_scene *s, const char *path)
{
	for (uint32_t i = 0; i < s->node_count; i++)
		if (strcmp(s->nodes[i].path, path) == 0)
			return &s->nodes[i];
	return NULL;
}

static const kf_material *find_material(const kf_scene *s, const char *name)
{
	for (uint32_t i = 0; i < s->material_count; i++)
		if (s->materials[i].name && strcmp(s->materials[i].name, name) == 0)
			return &s->materials[i];
	return NULL;
}

static uint64_t mesh_tris(const kf_mesh *m)
{
	uint64_t n = 0;
	for (uint32_t p = 0; p < m->primitive_count; p++)
		n += m->primitives[p].index_count / 3;
	return n;
}

static json_t *json_named(json_t *arr, const char *name)
{
	size_t i;
	json_t *v;
	json_array_foreach(arr, i, v) {
		json_t *n = json_object_get(v, "name");
		if (json_is_string(n) && strcmp(json_string_value(n), name) == 0)
			return v;
	}
	return NULL;
}

/* ---- the exporter's JSON says what kiln is told ---- */
static void test_exported_json(void)
{
	json_error_t je;
	json_t *g = json_load_file(test_data("blender/room.gltf"), 0, &je);
	REQUIRE(g != NULL);
	json_t *nodes = json_object_get(g, "nodes");
	json_t *gi = json_named(nodes, "room_gi");
	REQUIRE(gi != NULL);
	/* obj["kiln"] = {...} becomes extras.kiln as an object, not a string */
	json_t *vol = json_object_get(json_object_get(json_object_get(gi, "extras"), "kiln"), "gi_volume");
	CHECK(json_is_object(vol));
	CHECK_NEAR(json_number_value(json_object_get(vol, "voxel_size")), GI_VOXEL, 0);
	json_t *ref = json_named(nodes, "crate_ref");
	REQUIRE(ref != NULL);
	json_t *rs = json_object_get(json_object_get(json_object_get(ref, "extras"), "kiln"), "ref");
	CHECK(json_is_string(rs) && strcmp(json_string_value(rs), "crate.gltf") == 0);
	/* the .bin is external (GLTF_SEPARATE) */
	json_t *buf = json_array_get(json_object_get(g, "buffers"), 0);
	json_t *uri = json_object_get(buf, "uri");
	CHECK(json_is_string(uri) && strcmp(json_string_value(uri), "room.bin") == 0);
	/* the emission strength goes to KHR_materials_emissive_strength */
	json_t *panel = json_named(json_object_get(g, "materials"), "panel_light");
	REQUIRE(panel != NULL);
	double peak = 0;
	for (int c = 0; c < 3; c++)
		peak = fmax(peak, PANEL_EMISSION[c] * PANEL_STRENGTH);
	json_t *es = json_object_get(json_object_get(json_object_get(panel, "extensions"),
		"KHR_materials_emissive_strength"), "emissiveStrength");
	CHECK_NEAR(json_number_value(es), peak, 1e-6);
	/* the light in candela */
	json_t *lights = json_object_get(json_object_get(json_object_get(g, "extensions"),
		"KHR_lights_punctual"), "lights");
	json_t *lamp = json_named(lights, "lamp");
	REQUIRE(lamp != NULL);
	double cd = LAMP_WATTS / (4 * M_PI) * PBR_WATTS_TO_LUMENS;
	CHECK_NEAR(json_number_value(json_object_get(lamp, "intensity")), cd, 1e-6 * cd);
	CHECK(strcmp(json_string_value(json_object_get(lamp, "type")), "point") == 0);
	CHECK(json_object_get(lamp, "range") == NULL);
	json_decref(g);
}

/* ---- kiln's scene loader ---- */
static void test_scene(void)
{
	kf_scene s;
	kf_error err = {0};
	int rc = kf_scene_load(test_data("blender/room.gltf"), &s, &err);
	CHECKF(rc == 0, "%s", err.msg);
	if (rc) {
		kf_scene_free(&s);
		return;
	}
	CHECKF(s.warning_count == 0, "%u warnings, first: %s", s.warning_count,
		s.warning_count ? s.warnings[0] : "");
	for (uint32_t i = 0; i < s.warning_count; i++)
		fprintf(stderr, "room.gltf warning: %s\n", s.warnings[i]);

	/* triangle counts from the subdivision levels and primitive settings */
	const kf_mesh *walls = find_mesh(&s, "walls"), *ball = find_mesh(&s, "ball");
	const kf_mesh *pillar = find_mesh(&s, "pillar"), *panel = find_mesh(&s, "panel");
	REQUIRE(walls && ball && pillar && panel);
	CHECK(mesh_tris(walls) == bevelled_box_tris(WALL_CUTS));
	CHECK(mesh_tris(ball) == uv_sphere_tris(SPHERE_SEGMENTS, SPHERE_RINGS));
	CHECK(mesh_tris(pillar) == cylinder_tris(CYL_VERTICES));
	CHECK(mesh_tris(panel) == 2);

	/* walls: the box in glTF axes, every face (winding and normals) facing into the room */
	double lo_g[3], hi_g[3], a[3], b[3], c_b[3], c_g[3];
	to_gltf(ROOM_LO, a);
	to_gltf(ROOM_HI, b);
	for (int k = 0; k < 3; k++) {
		lo_g[k] = fmin(a[k], b[k]);
		hi_g[k] = fmax(a[k], b[k]);
		c_b[k] = 0.5 * (ROOM_LO[k] + ROOM_HI[k]);
	}
	to_gltf(c_b, c_g);
	CHECK_NEAR(walls->bounds.lo.x, lo_g[0], 1e-5);
	CHECK_NEAR(walls->bounds.lo.y, lo_g[1], 1e-5);
	CHECK_NEAR(walls->bounds.lo.z, lo_g[2], 1e-5);
	CHECK_NEAR(walls->bounds.hi.x, hi_g[0], 1e-5);
	CHECK_NEAR(walls->bounds.hi.y, hi_g[1], 1e-5);
	CHECK_NEAR(walls->bounds.hi.z, hi_g[2], 1e-5);
	uint32_t outward = 0, outward_n = 0, tris = 0;
	for (uint32_t p = 0; p < walls->primitive_count; p++) {
		const kf_primitive *pr = &walls->primitives[p];
		for (uint32_t t = 0; t + 2 < pr->index_count; t += 3) {
			const float *v0 = pr->positions + 3 * pr->indices[t];
			const float *v1 = pr->positions + 3 * pr->indices[t + 1];
			const float *v2 = pr->positions + 3 * pr->indices[t + 2];
			double e1[3], e2[3], to_c[3], n[3];
			for (int k = 0; k < 3; k++) {
				e1[k] = v1[k] - v0[k];
				e2[k] = v2[k] - v0[k];
				to_c[k] = c_g[k] - (v0[k] + v1[k] + v2[k]) / 3;
			}
			n[0] = e1[1] * e2[2] - e1[2] * e2[1];
			n[1] = e1[2] * e2[0] - e1[0] * e2[2];
			n[2] = e1[0] * e2[1] - e1[1] * e2[0];
			outward += n[0] * to_c[0] + n[1] * to_c[1] + n[2] * to_c[2] <= 0;
			const float *vn = pr->normals + 3 * pr->indices[t];
			outward_n += vn[0] * to_c[0] + vn[1] * to_c[1] + vn[2] * to_c[2] <= 0;
			tris++;
		}
	}
	CHECK(tris > 0);
	CHECKF(outward == 0, "%u of %u wall triangles wind away from the room", outward, tris);
	CHECKF(outward_n == 0, "%u of %u wall normals point away from the room", outward_n, tris);
	CHECK(walls->primitives[0].had_normals);

	/* sidedness: the walls' material has backface culling on, the ball's Blender's default */
	const kf_material *plaster = find_material(&s, "plaster"), *red = find_material(&s, "red_paint");
	const kf_material *pm = find_material(&s, "panel_light");
	REQUIRE(plaster && red && pm);
	CHECK(!plaster->double_sided);
	CHECK(red->double_sided);
	CHECK(!pm->double_sided);
	/* emission: colour x strength */
	for (int k = 0; k < 3; k++)
		CHECK_NEAR(pm->emissive[k], PANEL_EMISSION[k] * PANEL_STRENGTH, 1e-5);

	/* the light */
	REQUIRE(s.light_count == 1);
	const kf_light *l = &s.lights[0];
	double cd = LAMP_WATTS / (4 * M_PI) * PBR_WATTS_TO_LUMENS;
	CHECK(l->type == KF_LIGHT_POINT);
	CHECK_NEAR(l->intensity, cd, 1e-6 * cd);
	for (int k = 0; k < 3; k++)
		CHECK_NEAR(l->color[k], LAMP_COLOR[k], 1e-6);
	CHECK(l->range == 0);

	/* the kiln custom properties on the two Empties */
	const kf_node *gi = find_node(&s, "room_gi"), *ref = find_node(&s, "crate_ref");
	REQUIRE(gi && ref);
	CHECK(gi->mesh == -1 && gi->kiln.ref == NULL);
	REQUIRE(gi->kiln.gi_volume_json != NULL);
	kf_gi_volume v;
	memset(&v, 0, sizeof v);
	rc = kf_gi_volume_parse_extras("room.gltf: node 'room_gi'", gi->kiln.gi_volume_json, &v, &err);
	CHECKF(rc == 0, "%s", err.msg);
	CHECK_NEAR(v.voxel_size, GI_VOXEL, 0);
	kf_gi_volume_free(&v);
	CHECK(ref->mesh == -1 && ref->kiln.gi_volume_json == NULL);
	CHECK(ref->kiln.ref && strcmp(ref->kiln.ref, "crate.gltf") == 0);
	kf_scene_free(&s);

	/* the prefab */
	rc = kf_scene_load(test_data("blender/crate.gltf"), &s, &err);
	CHECKF(rc == 0, "%s", err.msg);
	if (rc == 0) {
		CHECK(s.warning_count == 0);
		CHECK(s.mesh_count == 1);
		if (s.mesh_count == 1) {
			CHECK(mesh_tris(&s.meshes[0]) == bevelled_box_tris(CRATE_CUTS));
			CHECK_NEAR(s.meshes[0].bounds.lo.x, -CRATE_HALF, 1e-6);
			CHECK_NEAR(s.meshes[0].bounds.hi.y, CRATE_HALF, 1e-6);
		}
	}
	kf_scene_free(&s);
}

static void xf_point(const double *m, const double p[3], double o[3])
{
	for (int r = 0; r < 3; r++)
		o[r] = m[r] * p[0] + m[3 + r] * p[1] + m[6 + r] * p[2] + m[9 + r];
}

static const kp_instance *find_instance(const kp_world *w, const char *file, const char *mesh)
{
	for (uint64_t i = 0; i < w->instance_count; i++) {
		const kp_mesh *m = &w->meshes[w->instances[i].mesh];
		const kp_file *f = &w->files[m->file];
		if (strcmp(f->path, file) == 0 && strcmp(f->scene->meshes[m->mesh].name, mesh) == 0)
			return &w->instances[i];
	}
	return NULL;
}

/* ---- the flattened world ---- */
static void test_world(void)
{
	const char *m[1] = {test_data("blender/room.wad.json")};
	kp_world w;
	kf_error err = {0};
	int rc = kp_world_load(m, 1, NULL, &w, &err);
	CHECKF(rc == 0, "%s", err.msg);
	if (rc) {
		kp_world_free(&w);
		return;
	}
	CHECKF(w.warning_count == 0, "%u warnings, first: %s", w.warning_count,
		w.warning_count ? w.warnings[0] : "");
	for (uint32_t i = 0; i < w.warning_count; i++)
		fprintf(stderr, "world warning: %s\n", w.warnings[i]);
	CHECK(w.wad_count == 1);
	/* walls, ball, pillar, panel and the one crate */
	CHECK(w.instance_count == 5);
	CHECK(w.triangle_count == bevelled_box_tris(WALL_CUTS) + uv_sphere_tris(SPHERE_SEGMENTS, SPHERE_RINGS) +
		cylinder_tris(CYL_VERTICES) + 2 + bevelled_box_tris(CRATE_CUTS));

	/* the GI volume: half extent S at L, in glTF axes, axis-aligned */
	REQUIRE(w.volume_count == 1);
	const kp_volume *v = &w.volumes[0];
	CHECK(strcmp(v->name, "room_gi") == 0);
	CHECK_NEAR(v->def.voxel_size, GI_VOXEL, 0);
	double L[3], S[3];
	to_gltf(GI_LOCATION, L);
	scale_to_gltf(GI_SCALE, S);
	const double *t = v->def.transform.m;
	for (int c = 0; c < 3; c++) {
		for (int r = 0; r < 3; r++)
			CHECK_NEAR(t[c * 4 + r], r == c ? S[c] : 0, 1e-6);
		CHECK_NEAR(t[12 + c], L[c], 1e-6);
	}
	/* the box lies inside the room's walls (the artist's intent: a volume of the interior) */
	double lo_room[3], hi_room[3], a[3], b[3];
	to_gltf(ROOM_LO, a);
	to_gltf(ROOM_HI, b);
	for (int k = 0; k < 3; k++) {
		lo_room[k] = fmin(a[k], b[k]);
		hi_room[k] = fmax(a[k], b[k]);
		CHECK(L[k] - S[k] > lo_room[k] && L[k] + S[k] < hi_room[k]);
	}
	/* the wad's bake settings reach the volume */
	CHECK(v->bake.rays == 32);
	CHECK_NEAR(v->bake.surfel_spacing, 0.25, 0);

	/* the light at its Blender location, in candela */
	REQUIRE(w.light_count == 1);
	const kp_light *l = &w.lights[0];
	double lp[3];
	to_gltf(LAMP_LOCATION, lp);
	for (int k = 0; k < 3; k++)
		CHECK_NEAR(l->world.m[12 + k], lp[k], 1e-6);
	const kf_light *sl = &w.files[l->file].scene->lights[l->scene_light];
	CHECK_NEAR(sl->intensity, LAMP_WATTS / (4 * M_PI) * PBR_WATTS_TO_LUMENS, 1e-3);

	/* the refnode: the crate's corners where Blender puts them. In Blender's axes a crate
	 * point p goes to CRATE_LOCATION + Rz(CRATE_ROT_Z) (CRATE_SCALE p); kiln works in glTF's
	 * axes, so the glTF corner is taken back to Blender's, moved there and brought over. */
	const kp_instance *crate = find_instance(&w, "crate.gltf", "crate");
	REQUIRE(crate != NULL);
	double th = CRATE_ROT_Z * M_PI / 180, worst = 0;
	for (int corner = 0; corner < 8; corner++) {
		double pg[3] = {corner & 1 ? CRATE_HALF : -CRATE_HALF, corner & 2 ? CRATE_HALF : -CRATE_HALF,
			corner & 4 ? CRATE_HALF : -CRATE_HALF};
		double pb[3], qb[3], want[3], got[3];
		to_blender(pg, pb);
		double sx = CRATE_SCALE * pb[0], sy = CRATE_SCALE * pb[1], sz = CRATE_SCALE * pb[2];
		qb[0] = CRATE_LOCATION[0] + cos(th) * sx - sin(th) * sy;
		qb[1] = CRATE_LOCATION[1] + sin(th) * sx + cos(th) * sy;
		qb[2] = CRATE_LOCATION[2] + sz;
		to_gltf(qb, want);
		xf_point(crate->xf, pg, got);
		for (int k = 0; k < 3; k++)
			worst = fmax(worst, fabs(got[k] - want[k]));
	}
	CHECKF(worst < 1e-6, "crate corners off by %g m", worst);
	/* it stands on the floor: its lowest point at the floor's height */
	kf_aabb cb = kp_instance_bounds(&w, crate);
	CHECK_NEAR(cb.lo.y, CRATE_LOCATION[2] - CRATE_SCALE * CRATE_HALF, 1e-6);
	CHECK(!(crate->flags & KP_INST_MIRRORED));

	/* the ball where Blender put it, radius SPHERE_RADIUS (its rings include the equator and
	 * its segments the axes, so the bounds are exact) */
	const kp_instance *ball = find_instance(&w, "room.gltf", "ball");
	REQUIRE(ball != NULL);
	double bc[3];
	to_gltf(SPHERE_LOCATION, bc);
	kf_aabb bb = kp_instance_bounds(&w, ball);
	CHECK_NEAR(bb.lo.x, bc[0] - SPHERE_RADIUS, 1e-5);
	CHECK_NEAR(bb.hi.x, bc[0] + SPHERE_RADIUS, 1e-5);
	CHECK_NEAR(bb.lo.y, bc[1] - SPHERE_RADIUS, 1e-5);
	CHECK_NEAR(bb.hi.y, bc[1] + SPHERE_RADIUS, 1e-5);
	CHECK_NEAR(bb.lo.z, bc[2] - SPHERE_RADIUS, 1e-5);
	CHECK_NEAR(bb.hi.z, bc[2] + SPHERE_RADIUS, 1e-5);

	/* the panel under the ceiling, facing down (Blender: turned 180 degrees about X) */
	const kp_instance *panel = find_instance(&w, "room.gltf", "panel");
	REQUIRE(panel != NULL);
	double pc[3], o[3] = {0, 0, 0}, got[3];
	to_gltf(PANEL_LOCATION, pc);
	xf_point(panel->xf, o, got);
	for (int k = 0; k < 3; k++)
		CHECK_NEAR(got[k], pc[k], 1e-5);
	const kp_mesh *pmesh = &w.meshes[panel->mesh];
	const kf_primitive *pp = &w.files[pmesh->file].scene->meshes[pmesh->mesh].primitives[0];
	const double *x = panel->xf;
	const float *n = pp->normals;
	double ny = x[1] * n[0] + x[4] * n[1] + x[7] * n[2]; /* the normal's world y, before */
	double nx = x[0] * n[0] + x[3] * n[1] + x[6] * n[2]; /* normalising: scale keeps signs */
	double nz = x[2] * n[0] + x[5] * n[1] + x[8] * n[2];
	CHECK(ny < 0 && fabs(nx) < 1e-6 && fabs(nz) < 1e-6);
	kp_world_free(&w);
}

/* ---- the kiln executable ---- */

static int has_word_ci(const char *s, const char *w)
{
	size_t n = strlen(w);
	for (; *s; s++)
		if (strncasecmp(s, w, n) == 0)
			return 1;
	return 0;
}

static void test_cli(void)
{
	const char *d = fx_tmpdir();
	char args[8192];
	snprintf(args, sizeof args, "check '%s'", test_data("blender/room.wad.json"));
	run_result *r = run(d, args);
	CHECKF(r->code == 0, "kiln check: exit %d: %s", r->code, r->err);
	CHECK_CONTAINS(r->out, "\nwarnings: 0\n");
	CHECK_CONTAINS(r->out, "\nvolumes: 1\n");
	CHECK_CONTAINS(r->out, "\nlights: 1\n");
	CHECK_CONTAINS(r->out, "\nscene files: 2\n");
	char tris[64];
	snprintf(tris, sizeof tris, "\ntriangles: %llu\n", (unsigned long long)(bevelled_box_tris(WALL_CUTS) +
		uv_sphere_tris(SPHERE_SEGMENTS, SPHERE_RINGS) + cylinder_tris(CYL_VERTICES) + 2 +
		bevelled_box_tris(CRATE_CUTS)));
	CHECK_CONTAINS(r->out, tris);
	CHECKF(!has_word_ci(r->err, "warning"), "kiln check stderr: %s", r->err);

	snprintf(args, sizeof args, "bake '%s' -o out", test_data("blender/room.wad.json"));
	r = run(d, args);
	CHECKF(r->code == 0, "kiln bake: exit %d: %s", r->code, r->err);
	CHECKF(!has_word_ci(r->err, "warning"), "kiln bake stderr: %s", r->err);
	CHECKF(!has_word_ci(r->err, "error:"), "kiln bake stderr: %s", r->err);
	/* voxels per axis: the box's edge 2 S over voxel_size, rounded up (no voxel larger than
	 * the artist's voxel_size) */
	double S[3];
	scale_to_gltf(GI_SCALE, S);
	char want[128];
	snprintf(want, sizeof want, "baked room/room_gi: %dx%dx%d voxels", (int)ceil(2 * S[0] / GI_VOXEL - 1e-9),
		(int)ceil(2 * S[1] / GI_VOXEL - 1e-9), (int)ceil(2 * S[2] / GI_VOXEL - 1e-9));
	CHECK_CONTAINS(r->err, want);

	/* a sealed room: at the volume's centre no sky is seen, and the lamp and panel light it */
	double L[3];
	to_gltf(GI_LOCATION, L);
	snprintf(args, sizeof args, "sample out %.9g %.9g %.9g --normal 0 1 0", L[0], L[1], L[2]);
	r = run(d, args);
	CHECKF(r->code == 0, "kiln sample: exit %d: %s", r->code, r->err);
	const char *sv = strstr(r->out, "sky_visibility: ");
	CHECK(sv != NULL);
	if (sv)
		CHECKF(fabs(atof(sv + 16)) < 1e-3, "sky visibility %s", sv + 16);
	const char *bo = strstr(r->out, "bounce: ");
	CHECK(bo != NULL);
	if (bo)
		CHECKF(atof(bo + 8) > 0, "bounce %s", bo + 8);

	snprintf(args, sizeof args, "rm -rf '%s'", d);
	CHECK(system(args) == 0);
}

/* grate.py: a cut-out material from Blender (Blend Mode Alpha Clip over an image's alpha)
 * exports as alphaMode MASK with its threshold as alphaCutoff and the image as the base colour
 * texture, loads with no warning, and the grate passes its open fraction of the sun to the
 * floor: the floor's bounce at a probe under it (a white floor's bake less a black one's, so
 * the sun and sky seen along the probe's own rays cancel) over the same with every texel
 * open (the cutoff raised past 1) is the share of the grate where the texture's alpha,
 * sampled as the baker samples it, is under the cutoff (brute force over the tile), within
 * 2%. The sun is straight down and the grate overhangs the floor, so no other light gets in,
 * and the test makes the grate black (its colour is the texture's grey), so none bounces
 * between it and the floor. */
static const int GRATE_TEX = 32, GRATE_CELL = 8, GRATE_HOLE = 5;
static const double GRATE_CLIP = 0.4;

static void grate_bounce(const kp_bake_scene *base, bool open, double *rgb)
{
	float sh[2][16];
	const double probe[3] = {0.02, 0.5, -0.03};
	for (int k = 0; k < 2; k++) {
		kp_bake_scene s = *base;
		kp_bake_material mats[8];
		REQUIRE(base->material_count <= 8);
		memcpy(mats, base->materials, base->material_count * sizeof *mats);
		s.materials = mats;
		for (uint32_t m = 0; m < s.material_count; m++) {
			if (mats[m].alpha_mode == KF_ALPHA_MASK) {
				/* black: no light between the grate and the floor to add to the sun's */
				for (int c = 0; c < 3; c++)
					mats[m].base_color[c] = 0;
				if (open)
					mats[m].alpha_cutoff = 2; /* every texel open */
			}
			if (mats[m].alpha_mode == KF_ALPHA_OPAQUE) /* the floor */
				for (int c = 0; c < 3; c++)
					mats[m].base_color[c] = k ? 0.0f : 1.0f;
		}
		kp_bake_options o = {.rays = 256, .resolve_rays = 2048, .surfel_spacing = 0.1, .bounces = 2,
			.threads = 2};
		kf_error err = {0};
		REQUIRE(kp_bake_cpu(&s, probe, 1, &o, sh[k], NULL, &err) == 0);
	}
	*rgb = sh[0][0] - sh[1][0];
}

static void test_grate(void)
{
	kf_scene sc;
	kf_error err = {0};
	REQUIRE(kf_scene_load(test_data("blender/grate.gltf"), &sc, &err) == 0);
	CHECKF(sc.warning_count == 0, "%u warnings, first: %s", sc.warning_count,
		sc.warning_count ? sc.warnings[0] : "");
	const kf_material *gm = find_material(&sc, "grate_metal");
	REQUIRE(gm != NULL);
	CHECK(gm->alpha_mode == KF_ALPHA_MASK);
	CHECK_NEAR(gm->alpha_cutoff, GRATE_CLIP, 1e-6);
	CHECK(gm->double_sided);
	REQUIRE(gm->base_color_texture.image >= 0);
	const kf_image *im = &sc.images[gm->base_color_texture.image];
	CHECK(im->width == (uint32_t)GRATE_TEX && im->height == (uint32_t)GRATE_TEX);
	uint32_t holes = 0, other = 0;
	for (uint32_t i = 0; i < im->width * im->height; i++) {
		holes += im->rgba[i * 4 + 3] == 0;
		other += im->rgba[i * 4 + 3] != 0 && im->rgba[i * 4 + 3] != 255;
	}
	int per = GRATE_TEX / GRATE_CELL;
	CHECK(holes == (uint32_t)(per * per * GRATE_HOLE * GRATE_HOLE) && other == 0);
	/* the open fraction, sampled as the baker samples (bilinear, repeat) */
	const int N = 1024;
	uint64_t open = 0;
	for (int y = 0; y < N; y++)
		for (int x = 0; x < N; x++) {
			float px[4];
			kp_image_sample(im, (x + 0.5) / N, (y + 0.5) / N, px);
			open += px[3] < GRATE_CLIP;
		}
	double f = (double)open / ((double)N * N);
	kf_scene_free(&sc);

	const char *m[1] = {test_data("blender/grate.wad.json")};
	kp_world w;
	int rc = kp_world_load(m, 1, NULL, &w, &err);
	CHECKF(rc == 0, "%s", err.msg);
	if (rc) {
		kp_world_free(&w);
		return;
	}
	CHECKF(w.warning_count == 0, "%u warnings, first: %s", w.warning_count,
		w.warning_count ? w.warnings[0] : "");
	REQUIRE(w.volume_count == 1);
	kp_index ix;
	REQUIRE(kp_index_build(&w, &ix, &err) == 0);
	kp_bake_scene bs;
	REQUIRE(kp_gather_scene(&w, &ix, 0, &bs, &err) == 0);
	bool masked = false;
	for (uint32_t i = 0; i < bs.material_count; i++)
		masked |= bs.materials[i].alpha_mode == KF_ALPHA_MASK && bs.materials[i].base_texture;
	CHECK(masked);
	double cut, full;
	grate_bounce(&bs, false, &cut);
	grate_bounce(&bs, true, &full);
	printf("blender grate: passes %.4f of the sun, open fraction %.4f (%+.2f%%)\n", cut / full, f,
		100 * (cut / full / f - 1));
	CHECK(full > 0.1);
	CHECKF(fabs(cut / full / f - 1) <= 0.02, "the grate passes %.4f, its open fraction is %.4f",
		cut / full, f);
	kp_bake_scene_free(&bs);
	kp_index_free(&ix);
	kp_world_free(&w);
}

int main(void)
{
	test_exported_json();
	test_scene();
	test_world();
	test_cli();
	test_grate();
	return test_finish();
}
