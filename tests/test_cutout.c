/* test_cutout.c - cut-out materials (glTF alphaMode MASK and BLEND): a grate of known open
 * fraction between the light and the probe passes that fraction of the light.
 *
 * The scene: a floor at y = 0 and, 1 m above it, a black grate as large, its holes cut by the
 * alpha of a tiled texture (MASK; a 64 x 64 tile of random holes of 6 mm, 0.37 m wide, turned
 * 0.3 rad in uv so neither the surfel grid nor the shadow samples line up with it; its open
 * fraction measured on the texture by brute force) or by its base colour's alpha alone (BLEND,
 * alpha 0.6: it stops 60%). A probe between them, 0.5 m up.
 *
 * What reaches the floor through the grate, seen at the probe: the floor's bounce, as the
 * difference of two bakes that differ only in the floor's albedo (1 and 0), so whatever the
 * probe sees directly (the sun, the sky through the grate along its own rays) cancels. Over
 * the same difference without a grate it is the grate's open fraction:
 *  - RGB: a sun straight down, through the grate's holes by the BVH shadow rays;
 *  - A: the sky, through the holes along the floor surfels' list walks.
 * Black walls close the sides, so the floor sees the sky only through the grate; the grate
 * and the walls are black, so nothing bounces between them and the floor, and it is flat:
 * the ratio is exactly the open fraction in the limit (an analytic answer), within 2% here.
 * Also: the grate's surfels cover the opaque share of its area, and the key of a material
 * changes with its alpha mode and cutoff (tests/test_key covers the key's other parts). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bake_scenes.h"
#include "seam_scenes.h"
#include "pipeline/bake/surfel.h"
#include "test.h"

enum { TEX = 64 };
static uint8_t g_pixels[TEX * TEX * 4];
static kf_image g_tex = { .name = "grate", .width = TEX, .height = TEX, .rgba = g_pixels };
static const double PERIOD = 0.37, TURN = 0.3, HALF = 4;
static double g_open; /* the texture's open fraction, by brute force */

typedef enum { GRATE_NONE, GRATE_MASK, GRATE_BLEND } grate;

/* A tile of random holes (each texel open with probability 0.4: no period shorter than the
 * tile for the surfel grid or the shadow samples to beat with), and its open fraction: the
 * share of a 2048 x 2048 grid over the tile where the alpha, sampled as the baker samples it
 * (bilinear), is under the cutoff. */
static void make_texture(void)
{
	uint64_t st = 0x1234567;
	for (int y = 0; y < TEX; y++)
		for (int x = 0; x < TEX; x++) {
			uint8_t *p = g_pixels + (y * TEX + x) * 4;
			st = st * 6364136223846793005ull + 1442695040888963407ull;
			p[0] = p[1] = p[2] = 255;
			p[3] = (st >> 33) % 1000 < 400 ? 0 : 255;
		}
	const int N = 2048;
	uint64_t open = 0;
	for (int y = 0; y < N; y++)
		for (int x = 0; x < N; x++) {
			float px[4];
			kp_image_sample(&g_tex, (x + 0.5) / N, (y + 0.5) / N, px);
			open += px[3] < 0.5f;
		}
	g_open = (double)open / ((double)N * N);
}

/* The grate at y = 1 with uvs turned by TURN and tiled every PERIOD metres: one quad, or with
 * g_tess = k a k x k grid of quads whose inner lines are moved off the regular grid (up to 0.3
 * of a quad, as a DCC's tessellated, tweaked mesh), diagonals alternating: cells then hold
 * pieces of several triangles, each with its own uvs. */
static int g_tess;
static void grate_quad(kp_bake_scene *s, uint32_t mat)
{
	int k = g_tess > 0 ? g_tess : 1;
	double line[64];
	uint64_t st = 77;
	for (int i = 0; i <= k; i++) {
		double j = i == 0 || i == k ? 0 : 0.3 * (2 * ss_unit(&st) - 1);
		line[i] = -HALF + 2 * HALF * (i + j) / k;
	}
	double n[3] = { 0, 1, 0 };
	for (int qz = 0; qz < k; qz++)
		for (int qx = 0; qx < k; qx++) {
			double c[4][3] = { { line[qx], 1, line[qz] }, { line[qx + 1], 1, line[qz] },
				{ line[qx + 1], 1, line[qz + 1] }, { line[qx], 1, line[qz + 1] } };
			/* front up: (c3 - c0) x (c2 - c0) points +y */
			int tri[2][2][3] = { { { 0, 3, 2 }, { 0, 2, 1 } }, { { 0, 3, 1 }, { 1, 3, 2 } } };
			int d = (qx + qz) & 1;
			for (int t = 0; t < 2; t++) {
				bs_tri(s, c[tri[d][t][0]], c[tri[d][t][1]], c[tri[d][t][2]], n, mat, 0);
				kp_bake_tri *bt = &s->tris[s->tri_count - 1];
				for (int v = 0; v < 3; v++) {
					const double *p = c[tri[d][t][v]];
					bt->uv[v][0] = (float)((cos(TURN) * p[0] - sin(TURN) * p[2]) / PERIOD);
					bt->uv[v][1] = (float)((sin(TURN) * p[0] + cos(TURN) * p[2]) / PERIOD);
				}
			}
		}
}

static void scene(kp_bake_scene *s, grate g, float floor_albedo)
{
	memset(s, 0, sizeof *s);
	uint32_t floor_m = bs_material(s, floor_albedo, floor_albedo, floor_albedo, 0, 0, 0, false);
	double c[3] = { -HALF, 0, -HALF }, ez[3] = { 0, 0, 2 * HALF }, ex[3] = { 2 * HALF, 0, 0 };
	bs_quad(s, c, ez, ex, floor_m, 0); /* ez x ex = +y */
	/* black walls up to the grate: the floor sees the sky only through the grate's top */
	uint32_t wall_m = bs_material(s, 0, 0, 0, 0, 0, 0, false);
	double wlo[3] = { -HALF, 0, -HALF }, up[3] = { 0, 1, 0 }, wx[3] = { 2 * HALF, 0, 0 }, wz[3] = { 0, 0, 2 * HALF };
	double wx1[3] = { HALF, 0, -HALF }, wz1[3] = { -HALF, 0, HALF };
	bs_quad(s, wlo, up, wz, wall_m, 0);  /* x = -HALF, normal up x ez = +x */
	bs_quad(s, wx1, wz, up, wall_m, 0);  /* x = +HALF, normal -x */
	bs_quad(s, wlo, wx, up, wall_m, 0);  /* z = -HALF, normal wx x up = +z */
	bs_quad(s, wz1, up, wx, wall_m, 0);  /* z = +HALF, normal -z */
	if (g != GRATE_NONE) {
		uint32_t m = bs_material(s, 0, 0, 0, 0, 0, 0, false);
		kp_bake_material *gm = &s->materials[m];
		if (g == GRATE_MASK) {
			gm->alpha_mode = KF_ALPHA_MASK;
			gm->alpha_cutoff = 0.5f;
			gm->base_texture = &g_tex;
		} else {
			gm->alpha_mode = KF_ALPHA_BLEND;
			gm->base_color[3] = 0.6f;
		}
		grate_quad(s, m);
	}
	kp_bake_light *sun = bs_light(s, KF_LIGHT_DIRECTIONAL);
	sun->direction[1] = -1;
	sun->intensity = 3;
	bs_region(s, -HALF, -0.1, -HALF, HALF, 1.1, HALF);
}

/* The floor's bounce at the probe: band 0 of the bake with a white floor less the bake with a
 * black one, RGB (channel 0) and A. */
static uint64_t g_seed = 1;
static void floor_bounce(grate g, double out[2])
{
	static const double probe[3] = { 0.013, 0.5, -0.021 };
	float sh[2][16];
	for (int k = 0; k < 2; k++) {
		kp_bake_scene s;
		scene(&s, g, k ? 0.0f : 1.0f);
		kp_bake_options o = { .rays = 256, .resolve_rays = 2048, .seed = g_seed, .surfel_spacing = 0.1, .bounces = 2,
			.threads = 2 };
		kf_error err = { 0 };
		REQUIRE(kp_bake_cpu(&s, probe, 1, &o, sh[k], NULL, &err) == 0);
		kp_bake_scene_free(&s);
	}
	out[0] = sh[0][0] - sh[1][0];
	out[1] = sh[0][3] - sh[1][3];
}

static void test_transmits(void)
{
	double open[2], mask[2], blend[2];
	floor_bounce(GRATE_NONE, open);
	floor_bounce(GRATE_MASK, mask);
	floor_bounce(GRATE_BLEND, blend);
	CHECK(open[0] > 0.1 && open[1] > 0.1);
	const double f_mask = g_open, f_blend = 0.4;
	const char *ch[2] = { "RGB (sun, shadow rays)", "A (sky, list walks)" };
	for (int c = 0; c < 2; c++) {
		double rm = mask[c] / open[c], rb = blend[c] / open[c];
		printf("%s: MASK passes %.4f (open fraction %.4f, %+.2f%%), BLEND %.4f (%.4f, %+.2f%%)\n",
			ch[c], rm, f_mask, 100 * (rm / f_mask - 1), rb, f_blend, 100 * (rb / f_blend - 1));
		CHECKF(fabs(rm / f_mask - 1) <= 0.02, "%s MASK: %.4f, not %.4f", ch[c], rm, f_mask);
		CHECKF(fabs(rb / f_blend - 1) <= 0.02, "%s BLEND: %.4f, not %.4f", ch[c], rb, f_blend);
	}
}

/* The grate's surfels: their area is the opaque share of the grate's; a surfel whose cell the
 * texture leaves open is not made, and one partly open carries a mask. As one quad and as a
 * tweaked 7 x 7 tessellation (g_tess). */
static void test_surfels(void)
{
	printf("grate of %d x %d quads:\n", g_tess ? g_tess : 1, g_tess ? g_tess : 1);
	kp_bake_scene s;
	scene(&s, GRATE_MASK, 0.5f);
	kp_surfels sf;
	kf_error err = { 0 };
	REQUIRE(kp_surfelize(&s, 0.1, 2, NULL, &sf, &err) == 0);
	double grate_area = 0, floor_area = 0;
	uint32_t cut = 0, grate_n = 0;
	for (uint32_t i = 0; i < sf.count; i++) {
		bool flat = fabsf(sf.normal[i * 3 + 1]) > 0.9f;
		bool up = flat && sf.pos[i * 3 + 1] > 0.9f, down = flat && sf.pos[i * 3 + 1] < 0.1f;
		if (up)
			grate_area += sf.area[i];
		if (down)
			floor_area += sf.area[i];
		grate_n += up;
		if (sf.flags[i] & KP_SURFEL_CUT) {
			cut++;
			CHECK(up);
			CHECK(sf.mask_of[i] < sf.mask_total);
		}
	}
	const double A = 4 * HALF * HALF, f = g_open;
	printf("grate: %u surfels, %u with masks, area %.3f m^2 of %.1f (opaque share %.4f, want %.4f)\n",
		grate_n, cut, grate_area, A, grate_area / A, 1 - f);
	CHECK_NEAR(floor_area, A, 1e-3 * A);
	CHECK_NEAR(grate_area / A, 1 - f, 0.01 * (1 - f));
	CHECK(cut > grate_n / 2); /* 6 mm holes: nearly every 10 cm cell is part hole */
	/* a ray through an opaque point of a cut surfel's footprint is stopped, one through a
	 * hole is not: its mask agrees with the texture at the sub-cell centres it samples */
	uint32_t agree = 0, tested = 0;
	for (uint32_t i = 0; i < sf.count && tested < 2000; i++) {
		if (!(sf.flags[i] & KP_SURFEL_CUT))
			continue;
		double h1 = sf.half[i * 2], h2 = sf.half[i * 2 + 1];
		for (int k = 0; k < 4; k++, tested++) {
			double q1 = h1 * (2 * ((k * 7 + 3) % 16 + 0.5) / 16 - 1), q2 = h2 * (2 * ((k * 5 + 9) % 16 + 0.5) / 16 - 1);
			/* y is the surfel's axis: the sampling plane's axes are z (a1) and x (a2) */
			double z = sf.cell[i * 3 + 2] + q1, x = sf.cell[i * 3] + q2;
			double u = (cos(TURN) * x - sin(TURN) * z) / PERIOD, v = (sin(TURN) * x + cos(TURN) * z) / PERIOD;
			float px[4];
			kp_image_sample(&g_tex, u, v, px);
			bool solid = px[3] >= 0.5f;
			agree += (kp_surfel_covers(&sf, i, q1, q2) != 0) == solid;
		}
	}
	printf("mask against the texture at %u sub-cell centres: %u agree\n", tested, agree);
	CHECK(tested >= 1000);
	CHECK(agree >= tested - tested / 100); /* float rounding at texel edges only */
	kp_surfels_free(&sf);
	kp_bake_scene_free(&s);
}

/* kp_tri_opacity: MASK is all or nothing at the cutoff, BLEND the alpha, OPAQUE 1. */
static void test_opacity(void)
{
	kp_bake_scene s;
	memset(&s, 0, sizeof s);
	uint32_t m = bs_material(&s, 1, 1, 1, 0, 0, 0, false);
	double a[3] = { 0, 0, 0 }, b[3] = { 1, 0, 0 }, c[3] = { 0, 0, 1 }, n[3] = { 0, 1, 0 };
	bs_tri(&s, a, b, c, n, m, 0);
	kp_bake_tri *t = &s.tris[0];
	for (int v = 0; v < 3; v++)
		t->color[v][3] = v == 0 ? 0.2f : 1.0f; /* vertex alpha: 0.2 at corner 0 */
	double at0[3] = { 1, 0, 0 }, mid[3] = { 0.5, 0.25, 0.25 };
	s.materials[m].base_color[3] = 0.9f;
	CHECK_NEAR(kp_tri_opacity(&s, t, at0), 1, 0);
	CHECK_NEAR(kp_tri_alpha(&s, t, at0), 0.9 * 0.2, 1e-6);
	CHECK_NEAR(kp_tri_alpha(&s, t, mid), 0.9 * 0.6, 1e-6);
	s.materials[m].alpha_mode = KF_ALPHA_MASK;
	s.materials[m].alpha_cutoff = 0.5f;
	CHECK(kp_tri_opacity(&s, t, at0) == 0);
	CHECK(kp_tri_opacity(&s, t, mid) == 1);
	s.materials[m].alpha_cutoff = 0.6f;
	CHECK(kp_tri_opacity(&s, t, mid) == 0);
	s.materials[m].alpha_mode = KF_ALPHA_BLEND;
	CHECK_NEAR(kp_tri_opacity(&s, t, mid), 0.54, 1e-6);
	kp_bake_scene_free(&s);
}

int main(int argc, char **argv)
{
	if (argc > 1) /* another direction set, to see the spread: test_cutout SEED */
		g_seed = strtoull(argv[1], NULL, 10);
	make_texture();
	printf("texture: open fraction %.4f\n", g_open);
	test_opacity();
	test_surfels();
	g_tess = 7;
	test_surfels();
	g_tess = 0;
	test_transmits();
	return test_finish();
}
