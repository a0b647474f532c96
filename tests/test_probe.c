/* test_probe.c - reflection probes (pipeline/bake/probe.h) and cubemap normalization
 * (formats/sampler.h kf_probe_scale):
 *  - the cube convention (formats/cube.h): face selection inverts the texel directions, the
 *    texels' solid angles sum to 4 pi, a constant cube projects to band 0 alone, and a cube
 *    seeing one emissive quad on +X lights face 0 and nothing else;
 *  - the KTX2 cube map: header, DFD size, level, half texels, key/value order, range errors;
 *  - the seed's case against the path tracer (tests/oracle): a hallway whose bright block is
 *    in view of the probe and whose dark corner, behind a partition, is not. The probe's cube
 *    SH (projected from its rendered texels) against the path tracer's SH at the capture point;
 *    the normalised specular in the corner against the probe point: its drop is the ratio of
 *    the path tracer's irradiances there, within 5%. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bake_scenes.h"
#include "seam_scenes.h"
#include "formats/compress.h"
#include "formats/cube.h"
#include "formats/ktx2.h"
#include "formats/sampler.h"
#include "formats/shmath.h"
#include "oracle/pathtracer.h"
#include "oracle/scenes.h"
#include "pipeline/bake/bvh.h"
#include "pipeline/bake/probe.h"
#include "test.h"

static void cube_convention(void)
{
	/* every texel's direction selects its own face and texel centre back */
	const uint32_t edge = 8;
	double worst = 0;
	for (uint32_t f = 0; f < 6; f++)
		for (uint32_t j = 0; j < edge; j++)
			for (uint32_t i = 0; i < edge; i++) {
				double d[3], s, t;
				kf_cube_dir(f, i, j, edge, d);
				uint32_t g = kf_cube_face_st(d, &s, &t);
				CHECKF(g == f, "texel %u,%u of face %u selects face %u", i, j, f, g);
				worst = fmax(worst, fmax(fabs(s - (i + 0.5) / edge), fabs(t - (j + 0.5) / edge)));
			}
	CHECKF(worst < 1e-12, "s, t back within %g", worst);
	/* the Vulkan table's anchors: the face centres, and s growing towards -Z on +X, t growing
	 * downwards (-Y) on the side faces and towards +Z on +Y */
	const double axes[6][3] = { { 1, 0, 0 }, { -1, 0, 0 }, { 0, 1, 0 }, { 0, -1, 0 }, { 0, 0, 1 }, { 0, 0, -1 } };
	for (uint32_t f = 0; f < 6; f++) {
		double d[3];
		kf_cube_dir_sc(f, 0, 0, d);
		CHECK(fabs(d[0] - axes[f][0]) + fabs(d[1] - axes[f][1]) + fabs(d[2] - axes[f][2]) < 1e-12);
	}
	/* one off-centre point per face, (sc, tc) = (0.5, 0.25), from the Vulkan table by hand */
	const double anchor[6][3] = { { 1, -0.25, -0.5 }, { -1, -0.25, 0.5 }, { 0.5, 1, 0.25 },
		{ 0.5, -1, -0.25 }, { 0.5, -0.25, 1 }, { -0.5, -0.25, -1 } };
	const double al = sqrt(1 + 0.25 * 0.25 + 0.5 * 0.5);
	for (uint32_t f = 0; f < 6; f++) {
		double a[3];
		kf_cube_dir_sc(f, 0.5, 0.25, a);
		CHECKF(fabs(a[0] - anchor[f][0] / al) + fabs(a[1] - anchor[f][1] / al) +
			fabs(a[2] - anchor[f][2] / al) < 1e-12, "face %u: (0.5, 0.25) goes to %g %g %g", f,
			a[0], a[1], a[2]);
		double s, t;
		CHECK(kf_cube_face_st(anchor[f], &s, &t) == f && fabs(s - 0.75) < 1e-12 && fabs(t - 0.625) < 1e-12);
	}
	double d[3];
	kf_cube_dir_sc(0, 1, 0, d);
	CHECK(d[2] < 0 && d[0] > 0);
	kf_cube_dir_sc(0, 0, 1, d);
	CHECK(d[1] < 0);
	kf_cube_dir_sc(2, 0, 1, d);
	CHECK(d[2] > 0 && d[1] > 0);
	/* solid angles: exact, so the cube sums to 4 pi at any edge */
	for (uint32_t e = 1; e <= 64; e *= 4) {
		double sum = 0;
		for (uint32_t j = 0; j < e; j++)
			for (uint32_t i = 0; i < e; i++)
				sum += 6 * kf_cube_texel_solid_angle(i, j, e);
		CHECKF(fabs(sum - 4 * KF_PI) < 1e-9, "edge %u: solid angles sum to %.12f", e, sum);
	}
	/* a constant radiance L projects to band 0 = L sqrt(4 pi), band 1 = 0 */
	float *c = malloc(6 * 16 * 16 * 4 * sizeof *c);
	for (uint32_t k = 0; k < 6 * 16 * 16; k++) {
		c[4 * k] = 2; c[4 * k + 1] = 1; c[4 * k + 2] = 0.5f; c[4 * k + 3] = 1;
	}
	float sh[4][3];
	kp_probe_project(c, 16, sh);
	CHECKF(fabs(sh[0][0] - 2 * sqrt(4 * KF_PI)) < 1e-4 && fabs(sh[0][2] - 0.5 * sqrt(4 * KF_PI)) < 1e-4,
		"band 0 %g %g", (double)sh[0][0], (double)sh[0][2]);
	CHECK(fabs(sh[1][0]) + fabs(sh[2][0]) + fabs(sh[3][0]) < 1e-4);
	/* radiance max(0, w.y) (light from above): band 1 y = integral of y^2 Y1 over the upper
	 * hemisphere = 2 pi / 3 Y1 */
	for (uint32_t f = 0; f < 6; f++)
		for (uint32_t j = 0; j < 16; j++)
			for (uint32_t i = 0; i < 16; i++) {
				kf_cube_dir(f, i, j, 16, d);
				float *px = c + 4 * ((f * 16 + j) * 16 + i);
				px[0] = px[1] = px[2] = (float)fmax(0, d[1]);
			}
	kp_probe_project(c, 16, sh);
	CHECKF(fabs(sh[1][0] - 2 * KF_PI / 3 * KF_SH_Y1) < 2e-3 && fabs(sh[0][0] - KF_PI * KF_SH_Y0) < 2e-3,
		"cosine lobe: %g %g (want %g %g)", (double)sh[0][0], (double)sh[1][0], KF_PI * KF_SH_Y0,
		2 * KF_PI / 3 * KF_SH_Y1);
	free(c);
	/* soften: grey at desaturate 1, band 1 scaled by directionality, luminance kept */
	float in[4][3] = { { 1, 0.5f, 0.25f }, { 0.4f, 0.2f, 0.1f }, { 0, 0, 0 }, { -0.2f, 0, 0.2f } }, out[4][3];
	kp_probe_soften(in, 1, 0.5, out);
	double lum = 0.2126 + 0.7152 * 0.5 + 0.0722 * 0.25;
	CHECK(fabs(out[0][0] - lum) < 1e-6 && fabs(out[0][2] - lum) < 1e-6);
	CHECK(fabs(out[1][1] - 0.5 * (0.2126 * 0.4 + 0.7152 * 0.2 + 0.0722 * 0.1)) < 1e-6);
	kp_probe_soften(in, 0, 1, out);
	CHECK(memcmp(in, out, sizeof in) == 0);
}

/* a closed dark box around the origin with one emissive quad facing the centre from +X: the
 * cube sees it on face 0 (and only there), its radiance exactly */
static void cube_orientation(void)
{
	kp_bake_scene s;
	memset(&s, 0, sizeof s);
	uint32_t dark = bs_material(&s, 0, 0, 0, 0, 0, 0, false);
	uint32_t lamp = bs_material(&s, 0, 0, 0, 3, 2, 1, false);
	double lo[3] = { -2, -2, -2 }, hi[3] = { 2, 2, 2 };
	bs_box_inward(&s, lo, hi, dark);
	/* a 1 x 1 quad at x = 1.5 facing -X (e1 x e2 = -X), centred on the axis */
	double c[3] = { 1.5, -0.5, -0.5 }, e1[3] = { 0, 0, 1 }, e2[3] = { 0, 1, 0 };
	bs_quad(&s, c, e1, e2, lamp, 0);
	kp_bvh bvh;
	kf_error err = { 0 };
	REQUIRE(kp_bvh_build(s.tris, s.tri_count, &bvh, &err) == 0);
	kp_probe_view v;
	double pos[3] = { 0, 0, 0 };
	REQUIRE(kp_probe_view_make(&s, &bvh, pos, 16, 0.05, NULL, &v, &err) == 0);
	CHECK(v.point_count == 6 * 16 * 16); /* closed: every ray hits a front */
	float *sh = calloc((size_t)v.point_count * 16, sizeof *sh); /* no GI: black bake */
	float *rgba = malloc(6 * 16 * 16 * 4 * sizeof *rgba);
	kp_probe_shade(&v, sh, NULL, rgba);
	uint32_t lit[6] = { 0 };
	for (uint32_t f = 0; f < 6; f++)
		for (uint32_t k = 0; k < 256; k++) {
			const float *px = rgba + 4 * (f * 256 + k);
			if (px[0] > 0) {
				lit[f]++;
				CHECK(px[0] == 3 && px[1] == 2 && px[2] == 1 && px[3] == 1);
			}
		}
	/* the quad spans atan(0.5 / 1.5) either side of +X: the middle third of face 0's texels
	 * along each axis, 6 x 6 of them (|sc|, |tc| < 1/3 at texel centres 2.5..4.5 / 8 - 1 ...) */
	uint32_t want = 0;
	for (uint32_t j = 0; j < 16; j++)
		for (uint32_t i = 0; i < 16; i++) {
			double sc = 2 * (i + 0.5) / 16 - 1, tc = 2 * (j + 0.5) / 16 - 1;
			want += fabs(sc) < 1.0 / 3 && fabs(tc) < 1.0 / 3;
		}
	CHECKF(lit[0] == want && lit[1] + lit[2] + lit[3] + lit[4] + lit[5] == 0,
		"lit texels per face %u %u %u %u %u %u, want %u on face 0", lit[0], lit[1], lit[2], lit[3],
		lit[4], lit[5], want);
	/* the back of a one-sided surface is black, and a ray to nothing shows the sky */
	s.tri_count -= 2; /* drop the quad */
	s.tri_count -= 2; /* and the box's last face, opening it */
	kp_bvh_free(&bvh);
	kp_probe_view_free(&v);
	REQUIRE(kp_bvh_build(s.tris, s.tri_count, &bvh, &err) == 0);
	float white[4][3] = { { 3.5449077f, 3.5449077f, 3.5449077f }, { 0 }, { 0 }, { 0 } };
	kp_probe_sky ks = { white, NULL, 0, 0 };
	REQUIRE(kp_probe_view_make(&s, &bvh, pos, 16, 0.05, &ks, &v, &err) == 0);
	uint32_t sky = 0;
	for (uint32_t k = 0; k < 6 * 256; k++)
		sky += v.texels[k].point == KP_PROBE_SKY;
	CHECKF(sky == 256, "one open face shows %u sky texels", sky);
	kp_probe_shade(&v, sh, &ks, rgba);
	double sky_sum = 0;
	for (uint32_t k = 0; k < 6 * 256; k++)
		if (v.texels[k].point == KP_PROBE_SKY)
			sky_sum += rgba[4 * k];
	CHECKF(fabs(sky_sum / 256 - 1) < 1e-5, "a white unit sky shows %g", sky_sum / 256);
	/* a texel on a lit surface: Le + albedo / pi (direct + baked) */
	free(sh);
	free(rgba);
	kp_probe_view_free(&v);
	kp_bvh_free(&bvh);
	CHECK(kp_probe_view_make(&s, &bvh, pos, 3, 0.05, NULL, &v, &err) == -1 && err.id == KF_ERR_INTERNAL);
	kp_probe_view_free(&v);
	kp_bake_scene_free(&s);
}

/* a grey floor 1 m below the probe under a sun straight down, a one-sided quad 1 m above it
 * with its back to the probe: the floor's texels are albedo / pi x the sun's lux where the
 * quad does not shadow them and black where it does; the quad's are black (its back); the
 * rest is sky */
static void cube_shading(void)
{
	kp_bake_scene s;
	memset(&s, 0, sizeof s);
	uint32_t grey = bs_material(&s, 0.5f, 0.4f, 0.3f, 0, 0, 0, false);
	double fc[3] = { -20, -1, 20 }, fu[3] = { 40, 0, 0 }, fv[3] = { 0, 0, -40 };
	bs_quad(&s, fc, fu, fv, grey, 0); /* front +Y */
	double qc[3] = { -0.5, 1, 0.5 }, qu[3] = { 1, 0, 0 }, qv[3] = { 0, 0, -1 };
	bs_quad(&s, qc, qu, qv, grey, 0); /* front +Y: the probe below sees its back */
	kp_bake_light *sun = bs_light(&s, KF_LIGHT_DIRECTIONAL);
	sun->direction[1] = -1;
	sun->intensity = 2;
	kp_bvh bvh;
	kf_error err = { 0 };
	REQUIRE(kp_bvh_build(s.tris, s.tri_count, &bvh, &err) == 0);
	kp_probe_view v;
	double pos[3] = { 0, 0, 0 };
	const uint32_t e = 16;
	REQUIRE(kp_probe_view_make(&s, &bvh, pos, e, 0.05, NULL, &v, &err) == 0);
	float *sh = calloc((size_t)v.point_count * 16 + 16, sizeof *sh);
	float *rgba = malloc(6 * e * e * 4 * sizeof *rgba);
	kp_probe_shade(&v, sh, NULL, rgba);
	uint32_t lit = 0, shadowed = 0, black = 0, bad = 0;
	for (uint32_t f = 0; f < 6; f++)
		for (uint32_t j = 0; j < e; j++)
			for (uint32_t i = 0; i < e; i++) {
				size_t k = ((size_t)f * e + j) * e + i;
				double d[3];
				kf_cube_dir(f, i, j, e, d);
				const float *px = rgba + 4 * k;
				if (d[1] > 0 && fabs(d[0] / d[1]) < 0.5 && fabs(d[2] / d[1]) < 0.5) {
					/* the quad's back */
					black += v.texels[k].point == KP_PROBE_BLACK;
					bad += px[0] != 0;
				} else if (d[1] < 0 && fabs(d[0] / d[1]) < 20 && fabs(d[2] / d[1]) < 20) {
					double hx = d[0] / -d[1], hz = d[2] / -d[1]; /* the floor point */
					bool in_shadow = fabs(hx) < 0.5 && fabs(hz) < 0.5;
					if (fabs(fabs(hx) - 0.5) < 0.02 || fabs(fabs(hz) - 0.5) < 0.02)
						continue; /* the shadow's edge */
					double want = in_shadow ? 0 : 2 / KF_PI;
					bad += fabs(px[0] - 0.5 * want) > 1e-6 || fabs(px[2] - 0.3 * want) > 1e-6;
					lit += !in_shadow;
					shadowed += in_shadow;
				} else if (d[1] >= 0) {
					bad += v.texels[k].point != KP_PROBE_SKY;
				}
			}
	printf("shading: %u lit floor texels, %u shadowed, %u of the quad's back black, %u wrong\n",
		lit, shadowed, black, bad);
	CHECK(bad == 0 && lit > 100 && shadowed > 50 && black > 50);
	/* the baked irradiance at the read point adds albedo / pi x E on the normal: a uniform
	 * band 0 of L everywhere gives E = pi L_0 Y0 x ... on any normal */
	for (uint32_t p = 0; p < v.point_count; p++)
		sh[16 * p] = 1; /* band 0 red: E = pi Y0 */
	kp_probe_shade(&v, sh, NULL, rgba);
	size_t below = ((size_t)3 * e + e / 2) * e + e / 2 - 1; /* -Y, next to the centre: shadowed */
	CHECK(v.texels[below].point >= 0);
	CHECKF(fabs(rgba[4 * below] - 0.5 * KF_SH_Y0) < 1e-6, "%g", (double)rgba[4 * below]);
	free(sh);
	free(rgba);
	kp_probe_view_free(&v);
	kp_bvh_free(&bvh);
	kp_bake_scene_free(&s);
}

/* A closed room as artists' meshes come: every face split into many triangles (quads, random
 * insertion slivers, fans), turned and moved off the grid: a probe inside sees no sky at all
 * through the seams, for every tessellation, at 64 texels a side (24,576 rays) */
static void cube_seams(void)
{
	const ss_tess kinds[3] = { SS_QUADS, SS_RANDOM, SS_FAN };
	const int ks[3] = { 9, 40, 12 };
	for (int t = 0; t < 3; t++) {
		kp_bake_scene s;
		memset(&s, 0, sizeof s);
		uint32_t grey = bs_material(&s, 0.5f, 0.5f, 0.5f, 0, 0, 0, false);
		ss_xf x;
		ss_random(&x, 17 + (uint64_t)t, 3.7);
		const double lo[3] = { -1.3, -0.7, -2.1 }, hi[3] = { 1.9, 1.6, 1.4 };
		ss_room(&s, &x, lo, hi, kinds[t], ks[t], 5, grey);
		kp_bvh bvh;
		kf_error err = { 0 };
		REQUIRE(kp_bvh_build(s.tris, s.tri_count, &bvh, &err) == 0);
		const double local[3] = { 0.31, 0.12, -0.47 };
		double pos[3];
		ss_point(&x, local, pos);
		float white[4][3] = { { 3.5449077f, 3.5449077f, 3.5449077f }, { 0 }, { 0 }, { 0 } };
		kp_probe_sky ks_ = { white, NULL, 0, 0 };
		kp_probe_view v;
		REQUIRE(kp_probe_view_make(&s, &bvh, pos, 64, 0.05, &ks_, &v, &err) == 0);
		uint32_t sky = 0, black = 0;
		for (uint32_t k = 0; k < 6 * 64 * 64; k++) {
			sky += v.texels[k].point == KP_PROBE_SKY;
			black += v.texels[k].point == KP_PROBE_BLACK;
		}
		printf("tessellated room (%s, %u triangles): %u sky texels, %u backs of 24576\n",
			t == 0 ? "quads" : t == 1 ? "random slivers" : "fans", s.tri_count, sky, black);
		CHECKF(sky == 0 && black == 0, "tessellation %d: %u texels see sky, %u a back", t, sky, black);
		kp_probe_view_free(&v);
		kp_bvh_free(&bvh);
		kp_bake_scene_free(&s);
	}
}

static uint32_t rd32(const uint8_t *p) { return p[0] | p[1] << 8 | p[2] << 16 | (uint32_t)p[3] << 24; }
static uint64_t rd64(const uint8_t *p) { return rd32(p) | (uint64_t)rd32(p + 4) << 32; }

static void ktx2_cube(void)
{
	const uint32_t e = 4;
	float *rgba = malloc(6 * e * e * 4 * sizeof *rgba);
	for (uint32_t k = 0; k < 6 * e * e * 4; k++)
		rgba[k] = 0.25f * (float)(k % 7) - 0.5f;
	const char *kv[] = { "kiln.probe", "hall/probe_a", "kiln.capture", "1 2 3", NULL };
	size_t size = kf_ktx2_cube_size(e, 0, kv);
	REQUIRE(size > 0);
	uint8_t *buf = malloc(size);
	kf_error err = { 0 };
	REQUIRE(kf_ktx2_encode_cube(e, 0, rgba, kv, buf, size, &err) == (int64_t)size);
	CHECK(buf[0] == 0xAB && buf[1] == 'K');
	CHECK(rd32(buf + 12) == KF_VK_FORMAT_R16G16B16A16_SFLOAT && rd32(buf + 16) == 2);
	CHECK(rd32(buf + 20) == e && rd32(buf + 24) == e && rd32(buf + 28) == 0); /* 2D faces */
	CHECK(rd32(buf + 32) == 0 && rd32(buf + 36) == 6 && rd32(buf + 40) == 1);
	CHECK(rd32(buf + 48) == 80 + 24 && rd32(buf + 52) == 4 + 24 + 4 * 16); /* one level; RGBA */
	CHECK(rd32(buf + 104) == 4 + 24 + 4 * 16 && rd32(buf + 104 + 4 + 16) == 8); /* bytesPlane0 */
	uint64_t off = rd64(buf + 80), len = rd64(buf + 88);
	CHECK(len == 6ull * e * e * 8 && off + len == size && off % 8 == 0 && rd64(buf + 96) == len);
	/* texels: the six faces in order, each value the half of the float given */
	uint32_t bad = 0;
	for (uint32_t k = 0; k < 6 * e * e * 4; k++) {
		uint16_t h = (uint16_t)(buf[off + 2 * k] | buf[off + 2 * k + 1] << 8);
		bad += kf_half_to_float(h) != rgba[k];
	}
	CHECK(bad == 0);
	/* key/value data sorted by key: KTXwriter, kiln.capture, kiln.probe */
	const uint8_t *k = buf + rd32(buf + 56);
	const char *keys[3] = { "KTXwriter", "kiln.capture", "kiln.probe" };
	for (int i = 0; i < 3; i++) {
		uint32_t l = rd32(k);
		CHECKF(strcmp((const char *)k + 4, keys[i]) == 0, "key %d is '%s'", i, (const char *)k + 4);
		k += 4 + (l + 3) / 4 * 4;
	}
	CHECK(k == buf + rd32(buf + 56) + rd32(buf + 60));
	/* past the half range: an error naming the texel, nothing written */
	rgba[4 * 5 + 1] = 70000;
	CHECK(kf_ktx2_encode_cube(e, 0, rgba, kv, buf, size, &err) == -1 && err.id == KF_ERR_LIMIT &&
		strstr(err.msg, "texel 5 channel 1"));
	/* a cube array of 3: layerCount 3, the level three cubes long */
	float *arr = malloc(3 * 6 * e * e * 4 * sizeof *arr);
	for (uint32_t x = 0; x < 3 * 6 * e * e * 4; x++)
		arr[x] = (float)(x / (6 * e * e * 4)); /* the layer's index */
	size_t asz = kf_ktx2_cube_size(e, 3, NULL);
	uint8_t *ab = malloc(asz);
	REQUIRE(kf_ktx2_encode_cube(e, 3, arr, NULL, ab, asz, &err) == (int64_t)asz);
	CHECK(rd32(ab + 32) == 3 && rd32(ab + 36) == 6 && rd64(ab + 88) == 3ull * 6 * e * e * 8);
	uint64_t aoff = rd64(ab + 80);
	for (uint32_t l = 0; l < 3; l++) {
		size_t first = (size_t)l * 6 * e * e * 4; /* the layer's first value */
		uint16_t h = (uint16_t)(ab[aoff + 2 * first] | ab[aoff + 2 * first + 1] << 8);
		CHECK(kf_half_to_float(h) == (float)l);
	}
	free(ab);
	free(arr);
	/* key/value pairs the spec forbids */
	const char *dup[] = { "kiln.probe", "a", "kiln.probe", "b", NULL };
	const char *reserved[] = { "KTXorientation", "rd", NULL };
	const char *odd[] = { "kiln.probe", NULL };
	CHECK(kf_ktx2_cube_size(e, 0, dup) == 0 && kf_ktx2_cube_size(e, 0, reserved) == 0 &&
		kf_ktx2_cube_size(e, 0, odd) == 0);
	free(buf);
	free(rgba);
}

/* ---- the seed's case: a bright block in view, a dark corner behind a partition ---- */

static void hallway(kp_oracle_case *c)
{
	memset(c, 0, sizeof *c);
	c->name = "hallway";
	uint32_t wall = kp_oracle_add_material(c, 0.6f, 0.55f, 0.5f, 0, 0, 0, false);
	uint32_t part = kp_oracle_add_material(c, 0.6f, 0.55f, 0.5f, 0, 0, 0, true);
	uint32_t block = kp_oracle_add_material(c, 0.9f, 0.85f, 0.7f, 0, 0, 0, false);
	double lo[3] = { 0, 0, 0 }, hi[3] = { 8, 3, 4 };
	kp_oracle_add_box(c, lo, hi, wall, true);
	/* the partition at x = 5 from z = 0 to 2.8, full height, seen from both sides: the
	 * alcove behind it opens to the hall only through z in [2.8, 4] */
	double pc[3] = { 5, 0, 0 }, pu[3] = { 0, 0, 2.8 }, pv[3] = { 0, 3, 0 };
	kp_oracle_add_quad(c, pc, pu, pv, part, KP_TRI_TWO_SIDED);
	double bl[3] = { 1.5, 0, 1.5 }, bh[3] = { 2.5, 1.2, 2.5 };
	kp_oracle_add_box(c, bl, bh, block, false);
	kp_bake_light l = { 0 };
	l.type = KF_LIGHT_POINT;
	l.position[0] = 2; l.position[1] = 2.6; l.position[2] = 2;
	l.color[0] = l.color[1] = l.color[2] = 1;
	l.intensity = 20;
	kp_oracle_add_light(c, &l);
	kp_oracle_add_point(c, 3.0, 1.5, 2.0);  /* the probe, in front of the block */
	kp_oracle_add_point(c, 7.2, 0.6, 0.6);  /* the corner of the alcove */
	kp_oracle_set_region(c, 0.5);
}

static void normalization(void)
{
	kp_oracle_case hc;
	hallway(&hc);
	REQUIRE(!hc.failed);
	const kp_bake_scene *s = &hc.scene;
	kf_error err = { 0 };
	kp_bvh bvh;
	REQUIRE(kp_bvh_build(s->tris, s->tri_count, &bvh, &err) == 0);
	REQUIRE(kp_bvh_set_cutouts(&bvh, s, &err) == 0);
	const double spacing = 0.08;
	const uint32_t edge = 32;
	kp_probe_view v;
	REQUIRE(kp_probe_view_make(s, &bvh, hc.points, edge, spacing, NULL, &v, &err) == 0);
	CHECK(v.point_count == 6 * edge * edge); /* closed */
	/* the cube's points and the two probes in one bake, as a volume's bake takes them */
	uint32_t n = v.point_count + 2;
	double *pts = malloc((size_t)n * 3 * sizeof *pts);
	memcpy(pts, v.points, (size_t)v.point_count * 3 * sizeof *pts);
	memcpy(pts + 3 * (size_t)v.point_count, hc.points, 6 * sizeof *pts);
	float *sh = calloc((size_t)n * 16, sizeof *sh);
	kp_bake_options o = { .rays = 512, .surfel_spacing = spacing, .seed = 3, .threads = 2 };
	kp_bake_stats st;
	REQUIRE(kp_bake_cpu(s, pts, n, &o, sh, &st, &err) == 0);
	float *rgba = malloc((size_t)6 * edge * edge * 4 * sizeof *rgba);
	kp_probe_shade(&v, sh, NULL, rgba);
	float cube[4][3];
	kp_probe_project(rgba, edge, cube);
	/* the path tracer at both points */
	float truth[2 * 16], se[2 * 16];
	kp_oracle_options oo = { .samples = 262144, .seed = 11, .threads = 2, .std_error = se };
	REQUIRE(kp_oracle_sh(s, hc.points, 2, &oo, truth, &err) == 0);
	/* the oracle is sharp enough for a 5% bar: its standard error in the corner is under 1.25% */
	printf("path tracer standard error, band 0 G: probe point %.2f%%, corner %.2f%%\n",
		100 * se[1] / truth[1], 100 * se[17] / truth[17]);
	CHECK(se[17] < 0.0125 * truth[17] && se[1] < 0.0125 * truth[1]);
	const float *gp = sh + 16 * (size_t)v.point_count, *gc = gp + 16;
	printf("probe point: cube band 0 RGB %.4f %.4f %.4f, baked %.4f %.4f %.4f, path tracer %.4f %.4f %.4f\n",
		(double)cube[0][0], (double)cube[0][1], (double)cube[0][2], (double)gp[0], (double)gp[1],
		(double)gp[2], (double)truth[0], (double)truth[1], (double)truth[2]);
	/* the cube's own SH is what the probe point receives (the same incident field, seen
	 * through the hit points' baked irradiance): band 0 within 5% of the path tracer, band 1
	 * within 5% of band 0's size */
	for (int k = 0; k < 3; k++) {
		double rel = fabs(cube[0][k] - truth[k]) / truth[k];
		CHECKF(rel < 0.05, "channel %d: cube band 0 %g, path tracer %g (%.1f%%)", k,
			(double)cube[0][k], (double)truth[k], 100 * rel);
		for (int c = 1; c < 4; c++)
			CHECKF(fabs(cube[c][k] - truth[4 * c + k]) < 0.05 * truth[k], "channel %d band 1 "
				"coefficient %d: cube %g, path tracer %g", k, c, (double)cube[c][k],
				(double)truth[4 * c + k]);
	}
	/* normalization: the specular at the corner drops against the probe point by the ratio of
	 * the irradiances; the denominator (the probe's softened SH) cancels, so the drop is the
	 * GI's and must match the path tracer's */
	/* with the cube's own SH as the denominator (unsoftened), the scale is 1 at the capture
	 * point and the path tracer's irradiance ratio in the corner: the denominator from the
	 * rendered cube, the numerator from the volume's GI */
	for (int ni = 0; ni < 3; ni++) {
		const double nn[3][3] = { { 0, 1, 0 }, { 1, 0, 0 }, { 0, 0, 1 } };
		double ep[3], ec[3], tp[3], tcn[3], sp[3], sc[3];
		kf_sh_irradiance_total(gp, NULL, nn[ni][0], nn[ni][1], nn[ni][2], NULL, NULL, ep);
		kf_sh_irradiance_total(gc, NULL, nn[ni][0], nn[ni][1], nn[ni][2], NULL, NULL, ec);
		kf_sh_irradiance_total(truth, NULL, nn[ni][0], nn[ni][1], nn[ni][2], NULL, NULL, tp);
		kf_sh_irradiance_total(truth + 16, NULL, nn[ni][0], nn[ni][1], nn[ni][2], NULL, NULL, tcn);
		kf_probe_scale(ep, cube, nn[ni], sp);
		kf_probe_scale(ec, cube, nn[ni], sc);
		for (int k = 0; k < 3; k++) {
			CHECKF(fabs(sp[k] - 1) < 0.05, "normal %d channel %d: scale %g at the capture point", ni, k, sp[k]);
			/* the two errors add: the corner's GI (the check below, 5%) and the cube's SH
			 * at the capture point (the line above; 3.2% at most here) */
			CHECKF(fabs(sc[k] / (tcn[k] / tp[k]) - 1) < 0.08, "normal %d channel %d: corner scale %g, "
				"path tracer ratio %g", ni, k, sc[k], tcn[k] / tp[k]);
		}
		printf("unsoftened denominator, normal %d: scale %.4f at the capture point, %.4f in the "
			"corner (path tracer's ratio %.4f)\n", ni, sp[1], sc[1], tcn[1] / tp[1]);
	}
	float soft[4][3];
	kp_probe_soften(cube, 0.5, 0.5, soft);
	const double normals[5][3] = { { 0, 1, 0 }, { 1, 0, 0 }, { -1, 0, 0 }, { 0, 0, 1 }, { 0, 0.6, 0.8 } };
	for (int ni = 0; ni < 5; ni++) {
		const double *nn = normals[ni];
		double ep[3], ec[3], sp[3], sc[3];
		kf_sh_irradiance_total(gp, NULL, nn[0], nn[1], nn[2], NULL, NULL, ep);
		kf_sh_irradiance_total(gc, NULL, nn[0], nn[1], nn[2], NULL, NULL, ec);
		kf_probe_scale(ep, soft, nn, sp);
		kf_probe_scale(ec, soft, nn, sc);
		double tp[3], tcn[3];
		kf_sh_irradiance_total(truth, NULL, nn[0], nn[1], nn[2], NULL, NULL, tp);
		kf_sh_irradiance_total(truth + 16, NULL, nn[0], nn[1], nn[2], NULL, NULL, tcn);
		for (int k = 0; k < 3; k++) {
			double drop = sc[k] / sp[k], want = tcn[k] / tp[k];
			if (k == 1)
				printf("normal (%g %g %g): specular in the corner x %.4f of the probe point's, "
					"path tracer's irradiance ratio %.4f (%.1f%%)\n", nn[0], nn[1], nn[2], drop,
					want, 100 * (drop / want - 1));
			CHECKF(fabs(drop / want - 1) < 0.05, "normal %d channel %d: drop %g, path tracer %g",
				ni, k, drop, want);
			CHECKF(drop < 0.5, "the corner is not darker: %g", drop); /* it matters here */
		}
	}
	free(rgba);
	free(sh);
	free(pts);
	kp_probe_view_free(&v);
	kp_bvh_free(&bvh);
	kp_oracle_case_free(&hc);
}

/* kf_probe_scale's floor and the black probe */
static void scale_rules(void)
{
	float sh[4][3] = { { 1, 1, 1 }, { 0.9f, 0.9f, 0.9f }, { 0, 0, 0 }, { 0, 0, 0 } };
	double gi[3] = { 2, 2, 2 }, up[3] = { 0, 1, 0 }, down[3] = { 0, -1, 0 }, out[3];
	kf_probe_scale(gi, sh, up, out);
	double e = KF_PI * KF_SH_Y0 + 2 * KF_PI / 3 * KF_SH_Y1 * (double)0.9f;
	CHECK(fabs(out[0] - 2 / e) < 1e-9);
	kf_probe_scale(gi, sh, down, out); /* E = pi Y0 - ... < 0: the floor */
	CHECK(fabs(out[1] - 2 / (KF_PROBE_FLOOR * KF_PI * KF_SH_Y0)) < 1e-6);
	float black[4][3] = { { 0 } };
	kf_probe_scale(gi, black, up, out);
	CHECK(out[0] == 1 && out[1] == 1 && out[2] == 1);
}

int main(void)
{
	cube_convention();
	cube_orientation();
	cube_shading();
	cube_seams();
	ktx2_cube();
	scale_rules();
	normalization();
	return test_finish();
}
