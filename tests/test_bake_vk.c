/* test_bake_vk.c - the Vulkan baker against the CPU reference: the oracle test scenes
 * (tests/oracle/scenes.c), a two-sided/textured-free furnace, tessellated meshes (a rotated
 * room of 16 x 16 quads with a sphere and a cylinder, a room of slivers), a small region over a wide
 * ground (far surfels up to level 5, footprint boxes split into rows, the bounce tail), cut-out
 * materials (coverage masks, alpha-tested shadow rays), and
 * one sample-world volume at small settings, with the Khronos validation layer on and
 * failing the test on any warning or error it reports. Also: two Vulkan bakes are
 * memcmp-identical, cancellation, the device-limit error, and the kiln binary ($KILN_BIN):
 * `kiln devices` names the device a bake opens, `kiln bake --device vulkan` agrees with
 * `--device cpu`.
 *
 * Tolerance (what the backends may differ by): relative RMS over the points of band 0
 * (sqrt(sum (vk - cpu)^2 / sum cpu^2) over coefficient 0) and of band 1 (the same over
 * coefficients 1..3, divided by band 0's energy, since band 1 can be near zero), for RGB
 * and for A separately, each at most TOL_B0 / TOL_B1. The sources of difference are float
 * instead of double in the projections, barycentrics and light falloff: a surfel that lands
 * on the other side of a list texel edge, or one region test flips. */
#include "vk_keep_loaded.h"
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>

#include "bake_scenes.h"
#include "oracle/scenes.h"
#include "pipeline/bake/bake.h"
#include "pipeline/bake/vulkan/bake_vk.h"
#include "pipeline/bake/gather.h"
#include "pipeline/world/index.h"
#include "pipeline/world/world.h"
#include "sample_world.h"
#include "seam_scenes.h"
#include "test.h"
#include "world_fixture.h"

#define TOL_B0 0.01
#define TOL_B1 0.02

static float *bake_vk(const kp_bake_scene *s, const double *pts, uint32_t n, const kp_bake_options *o,
	kp_bake_stats *st)
{
	float *sh = calloc((size_t)n * 16 + 1, sizeof(float));
	kf_error err = { 0 };
	kp_vk_config cfg = { .validation = true, .device = -1 };
	int rc = kp_bake_vk_on(s, pts, n, o, &cfg, sh, st, &err);
	CHECKF(rc == 0, "vulkan bake failed: %s", err.msg);
	CHECKF(cfg.messages == 0, "%llu validation messages, first: %s",
		(unsigned long long)cfg.messages, cfg.first_message);
	REQUIRE(rc == 0);
	return sh;
}

static float *bake_cpu(const kp_bake_scene *s, const double *pts, uint32_t n, const kp_bake_options *o,
	kp_bake_stats *st)
{
	float *sh = calloc((size_t)n * 16 + 1, sizeof(float));
	kf_error err = { 0 };
	int rc = kp_bake_cpu(s, pts, n, o, sh, st, &err);
	CHECKF(rc == 0, "cpu bake failed: %s", err.msg);
	REQUIRE(rc == 0);
	return sh;
}

/* Relative RMS differences: [0] band 0 RGB, [1] band 1 RGB, [2] band 0 A, [3] band 1 A;
 * rms[0..1]: the CPU's band 0 RMS of RGB and A (what the differences are relative to). */
static double g_rms[2];
static void compare(const float *vk, const float *cpu, uint32_t n, double rel[4])
{
	double d0[2] = { 0, 0 }, d1[2] = { 0, 0 }, e0[2] = { 0, 0 };
	for (uint32_t p = 0; p < n; p++)
		for (int c = 0; c < 4; c++)
			for (int ch = 0; ch < 4; ch++) {
				int a = ch == 3;
				double x = vk[p * 16 + c * 4 + ch], y = cpu[p * 16 + c * 4 + ch];
				if (c == 0) {
					d0[a] += (x - y) * (x - y);
					e0[a] += y * y;
				} else {
					d1[a] += (x - y) * (x - y);
				}
			}
	for (int a = 0; a < 2; a++) {
		g_rms[a] = n ? sqrt(e0[a] / (n * (a ? 1.0 : 3.0))) : 0;
		rel[a * 2] = e0[a] > 0 ? sqrt(d0[a] / e0[a]) : sqrt(d0[a]);
		rel[a * 2 + 1] = e0[a] > 0 ? sqrt(d1[a] / e0[a]) : sqrt(d1[a]);
	}
}

/* Bakes on both backends, compares within the tolerance, and checks a second Vulkan bake
 * gives the same bytes. */
static void both(const char *name, const kp_bake_scene *s, const double *pts, uint32_t n,
	const kp_bake_options *o, bool twice)
{
	kp_bake_stats sc = { 0 }, sv = { 0 };
	float *cpu = bake_cpu(s, pts, n, o, &sc);
	float *vk = bake_vk(s, pts, n, o, &sv);
	double rel[4];
	compare(vk, cpu, n, rel);
	printf("%s: %u points, %u directions; surfels cpu %llu vulkan %llu; cpu %.2f s, vulkan %.2f s; "
		"rel RMS band0 RGB %.4f%% band1 RGB %.4f%% band0 A %.4f%% band1 A %.4f%% (cpu band0 RMS RGB %.4g "
		"A %.4g)\n", name, n, o->rays, (unsigned long long)sc.surfels, (unsigned long long)sv.surfels,
		sc.seconds, sv.seconds, 100 * rel[0], 100 * rel[1], 100 * rel[2], 100 * rel[3], g_rms[0],
		g_rms[1]);
	CHECKF(sv.surfels == sc.surfels, "%s: surfel counts %llu vs %llu", name,
		(unsigned long long)sv.surfels, (unsigned long long)sc.surfels);
	CHECKF(rel[0] <= TOL_B0 && rel[2] <= TOL_B0, "%s: band 0 differs %.4f%% / %.4f%% (tolerance %.2f%%)",
		name, 100 * rel[0], 100 * rel[2], 100 * TOL_B0);
	CHECKF(rel[1] <= TOL_B1 && rel[3] <= TOL_B1, "%s: band 1 differs %.4f%% / %.4f%% (tolerance %.2f%%)",
		name, 100 * rel[1], 100 * rel[3], 100 * TOL_B1);
	if (twice) {
		float *again = bake_vk(s, pts, n, o, NULL);
		CHECKF(memcmp(again, vk, (size_t)n * 16 * sizeof(float)) == 0, "%s: two Vulkan bakes differ", name);
		free(again);
	}
	free(cpu);
	free(vk);
}

static void oracle_scenes(void)
{
	kp_oracle_case c;
	memset(&c, 0, sizeof c);
	REQUIRE(kp_oracle_scene_emissive_room(&c) == 0);
	kp_bake_options o = { .rays = 48, .surfel_spacing = 0.15, .bounces = 3, .seed = 7 };
	both("emissive room", &c.scene, c.points, c.point_count, &o, true);
	kp_oracle_case_free(&c);
	memset(&c, 0, sizeof c);
	REQUIRE(kp_oracle_scene_sun_court(&c) == 0);
	kp_bake_options o2 = { .rays = 32, .surfel_spacing = 0.3, .bounces = 2, .seed = 3 };
	both("sun court", &c.scene, c.points, c.point_count, &o2, false);
	kp_oracle_case_free(&c);
}

/* Fog (pipeline/bake/fog.h) on both backends: the sun beam through a roof opening into a room
 * of fog (a fog box), with bounces and direct light alone (the fog's single scattering), and
 * the furnace filled with a height fog of all space (the walks' segments and the fog nodes'
 * gather: a wad fog, a falloff, cached links). */
static void fog(void)
{
	kp_oracle_case c;
	kp_bake_fog room_fog;
	double lo[3], hi[3];
	REQUIRE(kp_oracle_scene_fog_room(&c, &room_fog, lo, hi) == 0);
	c.scene.fogs = &room_fog;
	c.scene.fog_count = 1;
	kp_bake_options o = { .rays = 32, .surfel_spacing = 0.15, .bounces = 3, .seed = 5 };
	both("fog room", &c.scene, c.points, c.point_count, &o, true);
	kp_bake_options o1 = { .rays = 32, .surfel_spacing = 0.15, .bounces = KP_BOUNCES_NONE, .seed = 5 };
	both("fog room, single scattering", &c.scene, c.points, c.point_count, &o1, false);
	c.scene.fogs = NULL;
	c.scene.fog_count = 0;
	kp_oracle_case_free(&c);

	kp_bake_scene s = { 0 };
	uint32_t m = bs_material(&s, 0.5f, 0.5f, 0.5f, 1.0f, 0.5f, 0.25f, false);
	double blo[3] = { -1, -1, -1 }, bhi[3] = { 1, 1, 1 };
	bs_box_inward(&s, blo, bhi, m);
	bs_region(&s, -1.05, -1.05, -1.05, 1.05, 1.05, 1.05);
	kp_bake_fog wad_fog = { .sigma_t = 0.8, .albedo = { 1, 0.9f, 0.7f }, .height = 0.9, .y0 = -0.5 };
	s.fogs = &wad_fog;
	s.fog_count = 1;
	const double pts[] = { 0, 0, 0, 0.4, -0.3, 0.2, -0.5, 0.5, 0.25 };
	kp_bake_options of = { .rays = 32, .surfel_spacing = 0.1, .bounces = 4 };
	both("fog-filled furnace", &s, pts, 3, &of, false);
	s.fogs = NULL;
	s.fog_count = 0;
	kp_bake_scene_free(&s);
}

/* A closed two-sided box with emission: direct-free, all bounce; and no bounces at all. */
static void furnace(void)
{
	kp_bake_scene s = { 0 };
	uint32_t m = bs_material(&s, 0.5f, 0.5f, 0.5f, 1.0f, 0.5f, 0.25f, true);
	double lo[3] = { -1, -1, -1 }, hi[3] = { 1, 1, 1 };
	bs_box_inward(&s, lo, hi, m);
	bs_region(&s, -1.05, -1.05, -1.05, 1.05, 1.05, 1.05);
	const double pts[] = { 0, 0, 0, 0.4, -0.3, 0.2, -0.5, 0.5, 0.25 };
	kp_bake_options o = { .rays = 32, .surfel_spacing = 0.1, .bounces = 2 };
	both("furnace two-sided", &s, pts, 3, &o, false);
	kp_bake_options o0 = { .rays = 32, .surfel_spacing = 0.1, .bounces = KP_BOUNCES_NONE };
	both("furnace no bounce", &s, pts, 3, &o0, false);
	kp_bake_scene_free(&s);
}

/* Tessellated meshes (pipeline/bake/surfel.h): a rotated, shifted furnace room of 16 x 16 quads a
 * face with a UV sphere and a cylinder in it, and a room of slivers lit by a point light;
 * partial footprints, welded surfaces and creases on both backends. */
static void tessellated(void)
{
	kp_bake_scene s = { 0 };
	uint32_t m = bs_material(&s, 0.5f, 0.5f, 0.5f, 1.0f, 0.5f, 0.25f, false);
	double lo[3] = { -1.5, -1.5, -1.5 }, hi[3] = { 1.5, 1.5, 1.5 };
	ss_xf x;
	ss_random(&x, 21, 0.7);
	ss_room(&s, &x, lo, hi, SS_QUADS, 16, 0, m);
	double c[3] = { x.t[0] - 0.4, x.t[1], x.t[2] + 0.2 }, b[3] = { x.t[0] + 0.6, x.t[1] - 0.9, x.t[2] - 0.3 };
	ss_sphere(&s, c, 0.45, 32, 16, m);
	ss_cylinder(&s, b, 0.3, 1.0, 24, m);
	double r = 2.7;
	bs_region(&s, x.t[0] - r, x.t[1] - r, x.t[2] - r, x.t[0] + r, x.t[1] + r, x.t[2] + r);
	double pts[4 * 3];
	const double local[4][3] = { { 0.4, 0.6, 0.3 }, { -0.4, -0.6, 0.2 }, { 0.6, 0.3, -1.0 }, { -1.2, 1.2, 1.2 } };
	for (int p = 0; p < 4; p++)
		ss_point(&x, local[p], pts + p * 3);
	kp_bake_options o = { .rays = 32, .surfel_spacing = 0.1, .bounces = 2 };
	both("tessellated furnace, sphere, cylinder", &s, pts, 4, &o, true);
	kp_bake_scene_free(&s);

	kp_bake_scene t = { 0 };
	uint32_t mt = bs_material(&t, 0.6f, 0.5f, 0.4f, 0, 0, 0, false);
	ss_random(&x, 22, 0.5);
	ss_room(&t, &x, lo, hi, SS_SLIVERS, 600, 0, mt);
	kp_bake_light *l = bs_light(&t, KF_LIGHT_POINT);
	double lp[3] = { 0.3, 0.8, -0.2 }, wl[3];
	ss_point(&x, lp, wl);
	memcpy(l->position, wl, sizeof wl);
	l->intensity = 5;
	bs_region(&t, x.t[0] - r, x.t[1] - r, x.t[2] - r, x.t[0] + r, x.t[1] + r, x.t[2] + r);
	for (int p = 0; p < 4; p++)
		ss_point(&x, local[p], pts + p * 3);
	kp_bake_options o2 = { .rays = 32, .surfel_spacing = 0.1, .bounces = 3 };
	both("room of slivers, point light", &t, pts, 4, &o2, false);
	kp_bake_scene_free(&t);
}

/* A 2 m region over an 80 m ground with a post: far surfels out to 2 region diagonals, at
 * 5 cm up to level 5 (boxes over BIG_BOX texels go a row per invocation), a sun and three
 * bounces (the tail). Bakes twice: the bytes must agree. */
static void far_ground(void)
{
	kp_bake_scene s = { 0 };
	uint32_t g = bs_material(&s, 0.6f, 0.5f, 0.4f, 0, 0, 0, false);
	uint32_t w = bs_material(&s, 0.7f, 0.7f, 0.7f, 0, 0, 0, true);
	double c0[3] = { -40, -40, 0 }, ex[3] = { 80, 0, 0 }, ey[3] = { 0, 80, 0 };
	bs_quad(&s, c0, ex, ey, g, 0);
	double lo[3] = { 2.5, -0.5, 0 }, hi[3] = { 3.5, 0.5, 3 };
	bs_box_inward(&s, lo, hi, w); /* two-sided: a post lit from outside */
	kp_bake_light *l = bs_light(&s, KF_LIGHT_DIRECTIONAL);
	l->direction[0] = -0.4;
	l->direction[1] = 0.3;
	l->direction[2] = -0.866;
	l->color[0] = l->color[1] = l->color[2] = 1;
	l->intensity = 3;
	bs_region(&s, -1, -1, -0.2, 1, 1, 1.8);
	const double pts[] = { 0, 0, 0.3, 0.5, -0.5, 1.0, -0.7, 0.6, 1.5, 0.9, 0.9, 0.1 };
	kp_bake_options o = { .rays = 24, .surfel_spacing = 0.05, .bounces = 3, .seed = 5 };
	both("far ground", &s, pts, 4, &o, true);
	kp_bake_scene_free(&s);
}

/* The kiln binary: `kiln devices` marks the device kp_bake_vk_available names (the one a
 * bake opens); `kiln bake --device vulkan` and `--device cpu` agree on a small wad. */
static int kiln(const char *dir, const char *args, char *out, size_t cap)
{
	const char *bin = getenv("KILN_BIN");
	char cmd[8192];
	snprintf(cmd, sizeof cmd, "cd '%s' && '%s' %s >.out 2>.err", dir, bin ? bin : "kiln", args);
	int st = system(cmd);
	char p[4096];
	snprintf(p, sizeof p, "%s/.out", dir);
	FILE *f = fopen(p, "rb");
	size_t n = f ? fread(out, 1, cap - 1, f) : 0;
	out[n] = 0;
	if (f)
		fclose(f);
	return WIFEXITED(st) ? WEXITSTATUS(st) : 128;
}

static void cli(void)
{
	if (!getenv("KILN_BIN")) {
		printf("cli: KILN_BIN not set, skipped\n");
		return;
	}
	static char out[1 << 16];
	const char *d = fx_tmpdir();
	int rc = kiln(d, "devices", out, sizeof out);
	CHECKF(rc == 0, "kiln devices exit %d", rc);
	char name[256] = "", want[300];
	REQUIRE(kp_bake_vk_available(name, sizeof name));
	snprintf(want, sizeof want, ": %s (", name);
	CHECK_CONTAINS(out, want);
	CHECK_CONTAINS(out, "can bake");
	fx_gltf(d, "t.gltf", "[{\"name\": \"g\", \"mesh\": 0, \"scale\": [4, 4, 4]}]", "[0]");
	fx_write(d, "d.wad.json",
		"{\"name\": \"d\", \"layers\": [\"t.gltf\"],\n"
		" \"bake\": {\"rays\": 32, \"surfel_spacing\": 0.25, \"bounces\": 2},\n"
		" \"gi_volumes\": [{\"name\": \"v\", \"translation\": [1, 1, 1], \"scale\": [2, 2, 2]}]}\n");
	rc = kiln(d, "bake d.wad.json -o vk --device vulkan", out, sizeof out);
	CHECKF(rc == 0, "kiln bake --device vulkan exit %d", rc);
	rc = kiln(d, "bake d.wad.json -o cpu --device cpu", out, sizeof out);
	CHECKF(rc == 0, "kiln bake --device cpu exit %d", rc);
	double sky[2] = { NAN, NAN };
	for (int k = 0; k < 2; k++) {
		rc = kiln(d, k ? "sample vk 1 1.5 0.5 --normal 0 1 0" : "sample cpu 1 1.5 0.5 --normal 0 1 0",
			out, sizeof out);
		CHECKF(rc == 0, "kiln sample exit %d", rc);
		const char *p = strstr(out, "sky_visibility: ");
		if (p)
			sscanf(p + strlen("sky_visibility: "), "%lf", &sky[k]);
	}
	printf("kiln bake sky irradiance: cpu %.6f vulkan %.6f\n", sky[0], sky[1]);
	CHECKF(fabs(sky[1] - sky[0]) <= TOL_B0 * fabs(sky[0]) + 1e-6, "kiln bake: vulkan %g vs cpu %g",
		sky[1], sky[0]);
}

static void sample_world(void)
{
	kp_world w;
	kp_index ix;
	kf_error err = { 0 };
	int rc = kp_load_sample_world("test_bake_vk", getenv("KILN_SOURCE_DIR"), &w, &ix);
	CHECK(rc == 0);
	if (rc)
		return;
	/* the smallest volume by region volume, every 7th voxel centre */
	uint32_t best = 0;
	double best_vol = INFINITY;
	for (uint32_t v = 0; v < w.volume_count; v++) {
		kf_aabb r = kp_volume_region(&w.volumes[v]);
		double vol = (r.hi.x - r.lo.x) * (r.hi.y - r.lo.y) * (r.hi.z - r.lo.z);
		if (vol < best_vol) {
			best_vol = vol;
			best = v;
		}
	}
	kp_bake_scene scene;
	rc = kp_gather_scene(&w, &ix, best, &scene, &err);
	CHECKF(rc == 0, "%s", err.msg);
	if (rc == 0) {
		uint32_t dims[3];
		kp_volume_grid(&w.volumes[best], dims);
		double *all = kp_volume_points(&w.volumes[best], dims);
		uint32_t total = dims[0] * dims[1] * dims[2], n = 0;
		double *pts = malloc(sizeof(double) * 3 * (total / 7 + 1));
		for (uint32_t i = 0; i < total; i += 7, n++)
			memcpy(pts + n * 3, all + (size_t)i * 3, sizeof(double) * 3);
		const kp_volume *vol = &w.volumes[best];
		kp_bake_options o = { .rays = 32, .surfel_spacing = fmax(vol->bake.surfel_spacing, 0.25),
			.bounces = 2, .seed = vol->bake.seed };
		char name[256];
		snprintf(name, sizeof name, "sample world %s (%u triangles)", vol->name, scene.tri_count);
		both(name, &scene, pts, n, &o, false);
		free(all);
		free(pts);
		kp_bake_scene_free(&scene);
	}
	kp_index_free(&ix);
	kp_world_free(&w);
}

static volatile sig_atomic_t g_cancel;
static int g_calls;

static void cancel_after(void *user, const char *stage, uint64_t done, uint64_t total)
{
	(void)user;
	(void)stage;
	(void)done;
	(void)total;
	if (++g_calls == 6)
		g_cancel = 1;
}

/* Cut-out materials (alphaMode MASK and BLEND, tests/test_cutout.c): a grate of random holes
 * (its texture through a uv transform, clamped along t) and a BLEND sheet over a floor, lit by
 * a sun and a point light: the surfels' coverage masks in the list walks and the alpha-tested
 * shadow rays of shaders/direct.comp on both backends. */
static void cutouts(void)
{
	enum { T = 32 };
	static uint8_t px[T * T * 4];
	uint64_t st = 99;
	for (int i = 0; i < T * T; i++) {
		st = st * 6364136223846793005ull + 1442695040888963407ull;
		px[i * 4] = px[i * 4 + 1] = px[i * 4 + 2] = 200;
		px[i * 4 + 3] = (uint8_t)((st >> 33) % 3 == 0 ? 0 : (st >> 40) % 2 ? 255 : 160);
	}
	static kf_image img = { .name = "grate", .width = T, .height = T, .rgba = px };
	kp_bake_scene s = { 0 };
	uint32_t floor_m = bs_material(&s, 0.6f, 0.5f, 0.4f, 0, 0, 0, false);
	uint32_t grate = bs_material(&s, 0.7f, 0.7f, 0.7f, 0, 0, 0, true);
	s.materials[grate].alpha_mode = KF_ALPHA_MASK;
	s.materials[grate].alpha_cutoff = 0.7f; /* the 160 texels are holes too */
	s.materials[grate].base_texture = &img;
	s.materials[grate].has_base_uv = true;
	const float xf[6] = { 0.9f, 0.2f, 0.05f, -0.2f, 0.9f, 0.1f };
	memcpy(s.materials[grate].base_uv, xf, sizeof xf);
	s.materials[grate].base_wrap[1] = 33071;
	uint32_t sheet = bs_material(&s, 0.3f, 0.6f, 0.3f, 0, 0, 0, false);
	s.materials[sheet].alpha_mode = KF_ALPHA_BLEND;
	s.materials[sheet].base_color[3] = 0.45f;
	double c0[3] = { -1.5, 0, -1.5 }, ez[3] = { 0, 0, 3 }, ex[3] = { 3, 0, 0 };
	bs_quad(&s, c0, ez, ex, floor_m, 0);
	double g0[3] = { -1.5, 1, -1.5 }, gz[3] = { 0, 0, 1.6 };
	bs_quad(&s, g0, gz, ex, grate, 0);
	for (uint32_t t = s.tri_count - 2; t < s.tri_count; t++)
		for (int v = 0; v < 3; v++) {
			s.tris[t].uv[v][0] = s.tris[t].p[v][0] * 1.7f;
			s.tris[t].uv[v][1] = s.tris[t].p[v][2] * 0.9f;
		}
	double h0[3] = { -1.5, 1.2, 0.1 }, hz[3] = { 0, 0, 1.4 };
	bs_quad(&s, h0, hz, ex, sheet, 0);
	kp_bake_light *sun = bs_light(&s, KF_LIGHT_DIRECTIONAL);
	sun->direction[0] = 0.3;
	sun->direction[1] = -1;
	sun->direction[2] = 0.2;
	sun->intensity = 2;
	kp_bake_light *lamp = bs_light(&s, KF_LIGHT_POINT);
	lamp->position[1] = 2;
	lamp->intensity = 3;
	bs_region(&s, -1.5, -0.1, -1.5, 1.5, 1.3, 1.5);
	const double pts[] = { 0, 0.5, -0.7, 0.3, 0.5, 0.8, -0.6, 0.3, 0.2, 0.5, 1.1, -0.5, 0, 1.25, 0.5 };
	kp_bake_options o = { .rays = 48, .surfel_spacing = 0.1, .bounces = 2, .seed = 5 };
	both("cut-outs", &s, pts, 5, &o, true);
	kp_bake_scene_free(&s);
}

static void cancel_and_limits(void)
{
	kp_bake_scene s = { 0 };
	uint32_t m = bs_material(&s, 0.5f, 0.5f, 0.5f, 1, 1, 1, false);
	double lo[3] = { -1, -1, -1 }, hi[3] = { 1, 1, 1 };
	bs_box_inward(&s, lo, hi, m);
	bs_region(&s, -1.05, -1.05, -1.05, 1.05, 1.05, 1.05);
	const double pts[] = { 0, 0, 0 };
	float sh[16];
	kf_error err = { 0 };
	kp_vk_config cfg = { .validation = true, .device = -1 };
	kp_bake_options o = { .rays = 32, .surfel_spacing = 0.2, .bounces = 2,
		.progress = cancel_after, .cancel = &g_cancel };
	int rc = kp_bake_vk_on(&s, pts, 1, &o, &cfg, sh, NULL, &err);
	CHECKF(rc == -1 && err.id == KF_ERR_CANCELLED, "cancel: rc %d id %d %s", rc, err.id, err.msg);
	CHECKF(g_calls <= 7, "progress went on for %d calls after cancel", g_calls);
	CHECKF(cfg.messages == 0, "validation: %s", cfg.first_message);

	/* a region whose list grid needs a texel buffer over 128 MiB (lavapipe's range) */
	kp_bake_scene big = { 0 };
	uint32_t mb = bs_material(&big, 0.5f, 0.5f, 0.5f, 0, 0, 0, false);
	double c0[3] = { 0, 0, 0 }, e1[3] = { 0.01, 0, 0 }, e2[3] = { 0, 0.01, 0 };
	bs_quad(&big, c0, e1, e2, mb, 0);
	bs_region(&big, -10, -10, -10, 10, 10, 10);
	kp_bake_options ob = { .rays = 1, .surfel_spacing = 0.002, .bounces = KP_BOUNCES_NONE };
	kp_vk_config cfg2 = { .validation = true, .device = -1 };
	memset(&err, 0, sizeof err);
	rc = kp_bake_vk_on(&big, pts, 1, &ob, &cfg2, sh, NULL, &err);
	printf("limit: rc %d: %s\n", rc, err.msg);
	CHECKF(rc == -1 && err.id == KF_ERR_LIMIT, "limit: rc %d id %d %s", rc, err.id, err.msg);
	CHECK_CONTAINS(err.msg, "maxStorageBufferRange");
	CHECKF(cfg2.messages == 0, "validation: %s", cfg2.first_message);
	kp_bake_scene_free(&big);
	kp_bake_scene_free(&s);
}

/* bake.target_error on the device: the same rounds, the same stop and the same light as the
 * CPU's (settings.h kp_gather_rounds: the estimate is the host's, from the device's sums) */
static void gather_stops(void)
{
	kp_bake_scene s;
	bs_busy_scene(&s);
	double pts[27 * 3];
	bs_busy_points(pts);
	kp_bake_options o = { .rays = 64, .resolve_rays = 1024, .surfel_spacing = 0.08, .bounces = 3,
		.seed = 7, .threads = 2, .target_error = 0.015 };
	kp_bake_stats sc = { 0 }, sv = { 0 };
	float *cpu = bake_cpu(&s, pts, 27, &o, &sc);
	float *vk = bake_vk(&s, pts, 27, &o, &sv);
	double rel[4];
	compare(vk, cpu, 27, rel);
	printf("gather stops at 0.015: cpu %llu directions (estimate %.4f), vulkan %llu (%.4f); band 0 "
		"RGB %.4f%% A %.4f%%\n", (unsigned long long)sc.gather_directions, sc.gather_error,
		(unsigned long long)sv.gather_directions, sv.gather_error, 100 * rel[0], 100 * rel[2]);
	CHECK(sc.gather_directions > 96 && sc.gather_directions < 1024);
	CHECKF(sv.gather_directions == sc.gather_directions && fabs(sv.gather_error - sc.gather_error) < 1e-4,
		"vulkan stopped at %llu, the cpu at %llu", (unsigned long long)sv.gather_directions,
		(unsigned long long)sc.gather_directions);
	CHECKF(rel[0] <= TOL_B0 && rel[2] <= TOL_B0 && rel[1] <= TOL_B1 && rel[3] <= TOL_B1,
		"band 0 %.4f%% / %.4f%%, band 1 %.4f%% / %.4f%%", 100 * rel[0], 100 * rel[2], 100 * rel[1], 100 * rel[3]);
	free(cpu);
	free(vk);
	kp_bake_scene_free(&s);
}

int main(void)
{
	vk_keep_loaded();
	kp_vk_device_info dev[8];
	uint32_t count = 0;
	kf_error err = { 0 };
	int rc = kp_vk_list_devices(dev, 8, &count, &err);
	CHECKF(rc == 0, "device list: %s", err.msg);
	for (uint32_t i = 0; i < count && i < 8; i++)
		printf("device %u: %s (%s), maxStorageBufferRange %llu, subgroup %u%s%s\n", i, dev[i].name,
			dev[i].type, (unsigned long long)dev[i].max_storage_buffer_range, dev[i].subgroup_size,
			dev[i].suitable ? "" : ", unsuitable: ", dev[i].suitable ? "" : dev[i].why_not);
	/* lavapipe is always installed here: no device is a failure, not a skip */
	REQUIRE(kp_bake_vk_available(NULL, 0));
	furnace();
	fog();
	gather_stops();
	tessellated();
	cutouts();
	cancel_and_limits();
	oracle_scenes();
	far_ground();
	sample_world();
	cli();
	return test_finish();
}
