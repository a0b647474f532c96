/* test_validity.c - samples inside geometry (pipeline/volume/validity.h): the back-face test against
 * scenes whose inside is known analytically (a closed box with outward normals, the same box
 * two-sided, a one-sided ground plane, a room of inward normals), the dilation fill on grids
 * whose result is worked out by hand (uniform and variable resolution across a block face),
 * and determinism (thread counts, repeated runs). */
#include <math.h>
#include <stdint.h>

#include "bake_scenes.h"
#include "pipeline/bake/lists.h"
#include "pipeline/volume/validity.h"
#include "pipeline/volume/varres.h"
#include "test.h"

/* An axis-aligned box of 12 triangles whose fronts face out (outward) or in. */
static void box(kp_bake_scene *s, const double lo[3], const double hi[3], uint32_t mat,
	uint32_t flags, bool outward)
{
	for (int a = 0; a < 3; a++)
		for (int side = 0; side < 2; side++) {
			int b = (a + 1) % 3, c = (a + 2) % 3;
			double corner[3], e1[3] = {0}, e2[3] = {0};
			for (int k = 0; k < 3; k++)
				corner[k] = lo[k];
			corner[a] = side ? hi[a] : lo[a];
			e1[b] = hi[b] - lo[b];
			e2[c] = hi[c] - lo[c];
			/* e1 x e2 points along +a; wanted: +a for the hi side out, -a for the lo side */
			bool plus = (side == 1) == outward;
			if (plus)
				bs_quad(s, corner, e1, e2, mat, flags);
			else {
				double c2[3] = {corner[0], corner[1], corner[2]};
				for (int k = 0; k < 3; k++)
					c2[k] += e1[k];
				double m1[3] = {-e1[0], -e1[1], -e1[2]};
				bs_quad(s, c2, m1, e2, mat, flags);
			}
		}
}

static double rnd_state = 0.5;
static double rnd01(void)
{
	rnd_state = fmod(rnd_state * 9301.0 + 49297.0 + 0.137, 233280.0);
	return rnd_state / 233280.0;
}

/* Random points over [-1, 3]^3 at least 0.05 m from the box [0,2]^3's faces; inside[i] by
 * coordinates. */
static uint32_t box_points(double *pts, uint8_t *inside, uint32_t n)
{
	uint32_t m = 0;
	while (m < n) {
		double p[3];
		for (int k = 0; k < 3; k++)
			p[k] = -1 + 4 * rnd01();
		bool in = true, near = false;
		for (int k = 0; k < 3; k++) {
			in = in && p[k] > 0 && p[k] < 2;
			near = near || fabs(p[k]) < 0.05 || fabs(p[k] - 2) < 0.05;
		}
		if (near)
			continue;
		memcpy(pts + 3 * m, p, sizeof p);
		inside[m++] = in;
	}
	return m;
}

static void test_box(void)
{
	const double lo[3] = {0, 0, 0}, hi[3] = {2, 2, 2};
	enum { N = 400 };
	double pts[N * 3];
	uint8_t inside[N], inv[N], inv1[N];
	box_points(pts, inside, N);
	kf_error err = {0};
	for (int variant = 0; variant < 4; variant++) {
		kp_bake_scene s;
		memset(&s, 0, sizeof s);
		/* 0: one-sided, outward: inside is invalid; 1: the KP_TRI_TWO_SIDED flag and 2: a
		 * double-sided material: nothing is; 3: inward (a room): inside is valid, and
		 * outside the points that see the room's backs in more than a quarter of the
		 * directions (near it) are not: checked only for the inside */
		uint32_t mat = bs_material(&s, 0.5f, 0.5f, 0.5f, 0, 0, 0, variant == 2);
		box(&s, lo, hi, mat, variant == 1 ? KP_TRI_TWO_SIDED : 0, variant != 3);
		kp_validity_options o = {.threads = 1};
		uint64_t count = 0;
		REQUIRE(kp_validity_mark(&s, pts, N, &o, inv, &count, &err) == 0);
		uint32_t wrong = 0, expect = 0;
		for (uint32_t i = 0; i < N; i++) {
			if (variant == 3 && !inside[i])
				continue;
			uint8_t want = variant == 0 ? inside[i] : 0;
			expect += want;
			wrong += inv[i] != want;
		}
		CHECKF(wrong == 0, "variant %d: %u of %u points misjudged", variant, wrong, N);
		if (variant != 3)
			CHECK(count == expect);
		/* thread count does not matter */
		o.threads = 4;
		REQUIRE(kp_validity_mark(&s, pts, N, &o, inv1, NULL, &err) == 0);
		CHECK(memcmp(inv, inv1, N) == 0);
		kp_bake_scene_free(&s);
	}
	/* far from an inward box, the backs it shows cover under a quarter of the directions */
	{
		kp_bake_scene s;
		memset(&s, 0, sizeof s);
		uint32_t mat = bs_material(&s, 0.5f, 0.5f, 0.5f, 0, 0, 0, false);
		box(&s, lo, hi, mat, 0, false);
		double far[3] = {1, 1, 9}; /* the box spans well under a quarter of the sphere */
		uint8_t iv = 9;
		REQUIRE(kp_validity_mark(&s, far, 1, NULL, &iv, NULL, &err) == 0);
		CHECK(iv == 0);
		/* max_distance: a point inside an outward box 1 m from every face, back faces
		 * counted only within 0.5 m: none is, so it is valid */
		kp_bake_scene_free(&s);
		memset(&s, 0, sizeof s);
		mat = bs_material(&s, 0.5f, 0.5f, 0.5f, 0, 0, 0, false);
		box(&s, lo, hi, mat, 0, true);
		double mid[3] = {1, 1, 1};
		kp_validity_options o = {.max_distance = 0.5};
		REQUIRE(kp_validity_mark(&s, mid, 1, &o, &iv, NULL, &err) == 0);
		CHECK(iv == 0);
		o.max_distance = 2;
		REQUIRE(kp_validity_mark(&s, mid, 1, &o, &iv, NULL, &err) == 0);
		CHECK(iv == 1);
		kp_bake_scene_free(&s);
	}
}

/* An axis-aligned box of outward fronts, each face split into k x k quads (a tessellated mesh). */
static void box_split(kp_bake_scene *s, const double lo[3], const double hi[3], uint32_t mat, int k)
{
	for (int a = 0; a < 3; a++)
		for (int side = 0; side < 2; side++) {
			int b = (a + 1) % 3, c = (a + 2) % 3;
			for (int i = 0; i < k; i++)
				for (int j = 0; j < k; j++) {
					double qlo[3], qhi[3];
					for (int q = 0; q < 3; q++) {
						qlo[q] = lo[q];
						qhi[q] = hi[q];
					}
					qlo[b] = lo[b] + (hi[b] - lo[b]) * i / k;
					qhi[b] = lo[b] + (hi[b] - lo[b]) * (i + 1) / k;
					qlo[c] = lo[c] + (hi[c] - lo[c]) * j / k;
					qhi[c] = lo[c] + (hi[c] - lo[c]) * (j + 1) / k;
					/* one face of the sub-box: the quad on this side of axis a */
					kp_bake_scene one = {0};
					box(&one, qlo, qhi, mat, 0, true);
					for (uint32_t t = 0; t < one.tri_count; t++) {
						/* keep the two triangles on the face x_a = lo or hi */
						double v = side ? hi[a] : lo[a];
						bool on = true;
						for (int vv = 0; vv < 3; vv++)
							on &= fabs(one.tris[t].p[vv][a] - v) < 1e-6;
						if (on) {
							s->tris = bs_grow(s->tris, s->tri_count, sizeof *s->tris);
							s->tris[s->tri_count++] = one.tris[t];
						}
					}
					kp_bake_scene_free(&one);
				}
		}
}

/* s: a one-sided 100 m ground plane y = 0 facing up, its material returned. */
static uint32_t ground(kp_bake_scene *s)
{
	memset(s, 0, sizeof *s);
	uint32_t mat = bs_material(s, 0.5f, 0.5f, 0.5f, 0, 0, 0, false);
	const double c[3] = {-50, 0, 50}, e1[3] = {100, 0, 0}, e2[3] = {0, 0, -100};
	bs_quad(s, c, e1, e2, mat, 0); /* e1 x e2 = +y */
	return mat;
}

/* A one-sided ground plane y = 0 facing up: below it half the rays hit its back (invalid at
 * the 0.25 default, valid at 0.6), above none do. */
static void test_ground(void)
{
	kp_bake_scene s;
	ground(&s);
	double pts[] = {0, -0.5, 0, 3, -2, 1, 0, 0.5, 0, -4, 3, 2};
	uint8_t inv[4];
	kf_error err = {0};
	REQUIRE(kp_validity_mark(&s, pts, 4, NULL, inv, NULL, &err) == 0);
	CHECK(inv[0] == 1 && inv[1] == 1 && inv[2] == 0 && inv[3] == 0);
	kp_validity_options o = {.backface = 0.6};
	REQUIRE(kp_validity_mark(&s, pts, 4, &o, inv, NULL, &err) == 0);
	CHECK(inv[0] == 0 && inv[1] == 0);
	kp_bake_scene_free(&s);
	/* no triangles: everything is valid */
	memset(&s, 0, sizeof s);
	inv[0] = 7;
	REQUIRE(kp_validity_mark(&s, pts, 4, NULL, inv, NULL, &err) == 0);
	CHECK(inv[0] == 0 && inv[3] == 0);
}

/* Relocation: a sample 0.1 m under the one-sided ground moves along the validity ray nearest
 * to straight up (the nearest back-face hit: t = 0.1 / d_y) to a tenth of its spacing past
 * the plane, q = p + d (0.1 / d_y + 0.1), and is valid there; one 0.6 m under would need
 * more than half its 1 m spacing and stays invalid; so does the centre of a 2 m closed box,
 * 1 m from every face; a sample 0.05 m inside a closed box's +x face leaves through it; a
 * valid sample stays where it is. The same places with 1 and 2 threads. */
static void test_relocate(void)
{
	kp_bake_scene s;
	uint32_t mat = ground(&s);
	const double lo[3] = {10, 1, -1}, hi[3] = {12, 3, 1}; /* a closed box, above the ground */
	box(&s, lo, hi, mat, 0, true);
	double pts[] = {0, -0.1, 0, 3, -0.6, 1, 11, 2, 0, 11.95, 2, 0.3, -4, 3, 2};
	const uint32_t n = 5;
	double spacing[5] = {1, 1, 1, 1, 1}, moved[15], moved2[15];
	uint8_t inv[5], inv2[5];
	uint64_t nmoved = 0, ninv = 0;
	kf_error err = {0};
	kp_validity_options o = {.moved = moved, .spacing = spacing, .moved_count = &nmoved, .threads = 1};
	REQUIRE(kp_validity_mark(&s, pts, n, &o, inv, &ninv, &err) == 0);
	float dirs[KP_VALIDITY_RAYS * 3];
	kp_validity_directions(KP_VALIDITY_RAYS, dirs);
	uint32_t up = 0;
	for (uint32_t r = 1; r < KP_VALIDITY_RAYS; r++)
		if (dirs[r * 3 + 1] > dirs[up * 3 + 1])
			up = r;
	const float *d = dirs + up * 3;
	double step = 0.1 / d[1] + 0.1;
	double want[3] = {0 + d[0] * step, -0.1 + d[1] * step, 0 + d[2] * step};
	printf("relocate: under the ground moved to (%.5f %.5f %.5f), expected (%.5f %.5f %.5f)\n",
		moved[0], moved[1], moved[2], want[0], want[1], want[2]);
	for (int k = 0; k < 3; k++)
		CHECKF(fabs(moved[k] - want[k]) < 1e-5, "axis %d: %.6f, expected %.6f", k, moved[k], want[k]);
	CHECK(inv[0] == 0 && moved[1] > 0);
	CHECK(inv[1] == 1 && memcmp(moved + 3, pts + 3, 3 * sizeof *pts) == 0); /* too deep */
	CHECK(inv[2] == 1 && memcmp(moved + 6, pts + 6, 3 * sizeof *pts) == 0); /* the box's centre */
	CHECKF(inv[3] == 0 && moved[9] > 12 && moved[9] <= 12.1 + 1e-9, "by the +x face: x %.4f, invalid %d",
		moved[9], inv[3]);
	CHECK(inv[4] == 0 && memcmp(moved + 12, pts + 12, 3 * sizeof *pts) == 0); /* in the open */
	CHECKF(nmoved == 2 && ninv == 2, "%llu moved, %llu invalid", (unsigned long long)nmoved,
		(unsigned long long)ninv);
	kp_validity_options o2 = o;
	o2.moved = moved2;
	o2.threads = 2;
	REQUIRE(kp_validity_mark(&s, pts, n, &o2, inv2, NULL, &err) == 0);
	CHECK(memcmp(moved, moved2, sizeof moved) == 0 && memcmp(inv, inv2, sizeof inv) == 0);
	/* min_push: 0.3 m past the ground instead of a tenth of the spacing */
	o2.min_push = 0.3;
	REQUIRE(kp_validity_mark(&s, pts, 1, &o2, inv2, NULL, &err) == 0);
	CHECKF(inv2[0] == 0 && fabs(moved2[1] - d[1] * (0.1 / d[1] + 0.3) + 0.1) < 1e-5,
		"with min_push 0.3 under the ground moved to y %.5f", moved2[1]);
	kp_bake_scene_free(&s);

	/* a wall x in [3.7, 4.1] on the +x face of a volume box [0, 4]^3: a sample at x = 4 is 0.1
	 * from the wall's outer face and 0.3 from its inner one; free, it leaves through the outer
	 * one (x > 4.1, outside the box), kept in the box through the inner one (x < 3.7) */
	memset(&s, 0, sizeof s);
	mat = bs_material(&s, 0.5f, 0.5f, 0.5f, 0, 0, 0, false);
	const double wlo[3] = {3.7, -5, -5}, whi[3] = {4.1, 9, 9};
	box(&s, wlo, whi, mat, 0, true);
	double wp[3] = {4, 2, 2}, wm[3], sp1 = 1;
	kp_validity_options ow = {.moved = wm, .spacing = &sp1};
	REQUIRE(kp_validity_mark(&s, wp, 1, &ow, inv, NULL, &err) == 0);
	CHECKF(inv[0] == 0 && wm[0] > 4.1, "without a box: x %.4f", wm[0]);
	kf_mat4 vbox = kf_mat4_identity(); /* [0, 4]^3: scale 2 about (2, 2, 2) */
	for (int k = 0; k < 3; k++) {
		vbox.m[k * 4 + k] = 2;
		vbox.m[12 + k] = 2;
	}
	ow.box = &vbox;
	REQUIRE(kp_validity_mark(&s, wp, 1, &ow, inv, NULL, &err) == 0);
	CHECKF(inv[0] == 0 && wm[0] < 3.7 && wm[0] >= 3.6 - 1e-9, "in the box: x %.4f, invalid %d", wm[0], inv[0]);
	kp_bake_scene_free(&s);

	/* the same wall as an artist's mesh: every face split 5 x 5, the wall, the sample and the
	 * volume's box turned and moved off the axes; in the wall's own frame the answers are the
	 * same, free and in the box */
	memset(&s, 0, sizeof s);
	mat = bs_material(&s, 0.5f, 0.5f, 0.5f, 0, 0, 0, false);
	box_split(&s, wlo, whi, mat, 5);
	CHECKF(s.tri_count == 6 * 25 * 2, "%u triangles for 6 faces of 5 x 5 quads", s.tri_count);
	double R[9];
	kp_random_rotation(11, R);
	const double T[3] = {0.37, -1.9, 2.6};
	for (uint32_t t = 0; t < s.tri_count; t++)
		for (int v = 0; v < 3; v++) {
			double p0[3], n0[3];
			for (int k = 0; k < 3; k++) {
				p0[k] = s.tris[t].p[v][k];
				n0[k] = s.tris[t].n[v][k];
			}
			for (int k = 0; k < 3; k++) {
				s.tris[t].p[v][k] = (float)(R[k * 3] * p0[0] + R[k * 3 + 1] * p0[1] + R[k * 3 + 2] * p0[2] + T[k]);
				s.tris[t].n[v][k] = (float)(R[k * 3] * n0[0] + R[k * 3 + 1] * n0[1] + R[k * 3 + 2] * n0[2]);
			}
		}
	double rp[3];
	for (int k = 0; k < 3; k++)
		rp[k] = R[k * 3] * wp[0] + R[k * 3 + 1] * wp[1] + R[k * 3 + 2] * wp[2] + T[k];
	kf_mat4 rbox = kf_mat4_identity(); /* R x (scale 2 about (2, 2, 2)) + T, column-major */
	for (int col = 0; col < 3; col++)
		for (int k = 0; k < 3; k++)
			rbox.m[col * 4 + k] = 2 * R[k * 3 + col];
	for (int k = 0; k < 3; k++)
		rbox.m[12 + k] = R[k * 3] * 2 + R[k * 3 + 1] * 2 + R[k * 3 + 2] * 2 + T[k];
	for (int boxed = 0; boxed < 2; boxed++) {
		kp_validity_options orr = {.moved = wm, .spacing = &sp1, .box = boxed ? &rbox : NULL};
		REQUIRE(kp_validity_mark(&s, rp, 1, &orr, inv, NULL, &err) == 0);
		double x = 0; /* back in the wall's frame: x = R^T (q - T), its first component */
		for (int k = 0; k < 3; k++)
			x += R[k * 3] * (wm[k] - T[k]);
		if (boxed)
			CHECKF(inv[0] == 0 && x < 3.7 && x >= 3.6 - 1e-5, "turned, in the box: x %.4f, invalid %d", x, inv[0]);
		else
			CHECKF(inv[0] == 0 && x > 4.1, "turned, without a box: x %.4f, invalid %d", x, inv[0]);
	}
	kp_bake_scene_free(&s);
}

static void set_sh(float *sh, uint64_t i, float v)
{
	for (int c = 0; c < 16; c++)
		sh[i * 16 + c] = v + c; /* every coefficient distinct, each must follow the rule */
}

static bool sh_is(const float *sh, uint64_t i, double v)
{
	for (int c = 0; c < 16; c++)
		if (fabs(sh[i * 16 + c] - (v + c)) > 1e-5)
			return false;
	return true;
}

static void test_fill_grid(void)
{
	kf_error err = {0};
	/* 5 x 1 x 1: [2, x, x, x, 10] -> round 1: 2 and 10 spread one step, round 2: the middle
	 * takes the average of both: [2, 2, 6, 10, 10] */
	{
		uint32_t d[3] = {5, 1, 1};
		float sh[5 * 16];
		uint8_t inv[5] = {0, 1, 1, 1, 0};
		set_sh(sh, 0, 2);
		set_sh(sh, 4, 10);
		for (int i = 1; i < 4; i++)
			set_sh(sh, i, -100); /* baked darkness, to be replaced */
		uint64_t filled = 0;
		REQUIRE(kp_fill_grid(d, sh, inv, &filled, &err) == 0);
		CHECK(filled == 3);
		CHECK(sh_is(sh, 0, 2) && sh_is(sh, 1, 2) && sh_is(sh, 2, 6) && sh_is(sh, 3, 10) &&
			sh_is(sh, 4, 10));
		CHECK(inv[1] == 0 && inv[2] == 0 && inv[3] == 0);
	}
	/* 3 x 3 x 2: the bottom layer (z = 0) invalid under a top layer of values v(i, j):
	 * each bottom sample takes the one above it (its only valid face neighbour in round 1) */
	{
		uint32_t d[3] = {3, 3, 2};
		float sh[18 * 16];
		uint8_t inv[18];
		for (int i = 0; i < 18; i++) {
			inv[i] = i < 9;
			set_sh(sh, i, i < 9 ? -50 : (float)(10 * i));
		}
		uint64_t filled = 0;
		REQUIRE(kp_fill_grid(d, sh, inv, &filled, &err) == 0);
		CHECK(filled == 9);
		bool ok = true;
		for (int i = 0; i < 9; i++)
			ok = ok && sh_is(sh, i, 10 * (i + 9)) && sh_is(sh, i + 9, 10 * (i + 9));
		CHECK(ok);
	}
	/* 3 x 3 x 1: the centre invalid, its four face neighbours 1, 2, 3, 4 and the corners
	 * 100: the centre gets (1 + 2 + 3 + 4) / 4 (corners are not face neighbours) */
	{
		uint32_t d[3] = {3, 3, 1};
		float sh[9 * 16];
		uint8_t inv[9] = {0, 0, 0, 0, 1, 0, 0, 0, 0};
		const float v[9] = {100, 1, 100, 2, -7, 3, 100, 4, 100};
		for (int i = 0; i < 9; i++)
			set_sh(sh, i, v[i]);
		REQUIRE(kp_fill_grid(d, sh, inv, NULL, &err) == 0);
		CHECK(sh_is(sh, 4, 2.5));
		CHECK(sh_is(sh, 0, 100) && sh_is(sh, 1, 1));
	}
	/* everything invalid: nothing to fill from, the baked values stay */
	{
		uint32_t d[3] = {2, 2, 2};
		float sh[8 * 16];
		uint8_t inv[8];
		for (int i = 0; i < 8; i++) {
			inv[i] = 1;
			set_sh(sh, i, (float)i);
		}
		uint64_t filled = 9;
		REQUIRE(kp_fill_grid(d, sh, inv, &filled, &err) == 0);
		CHECK(filled == 0);
		bool ok = true;
		for (int i = 0; i < 8; i++)
			ok = ok && sh_is(sh, i, i) && inv[i] == 1;
		CHECK(ok);
	}
}

/* Two cells along x: cell 0 a 2^3 block, cell 1 a 3^3 block. Invalid: every sample at
 * x <= the shared face (lattice x <= 8), i.e. all of cell 0 and cell 1's face layer. Cell 1's
 * values v(i, j, l) = 100 i + 10 j + l. By hand:
 *   round 1: cell 1's face samples (0, j, l) take their one valid face neighbour, (1, j, l);
 *            the face positions j, l in {0, 2} are also cell 0's (1, j/2, l/2), the same node;
 *   round 2: cell 0's (0, j', l') take their face neighbour (1, j', l') = v(1, 2j', 2l').
 * So cell 0 sample (i, j', l') = v(1, 2j', 2l') for both i, and cell 1's (0, j, l) = v(1, j, l). */
static void test_fill_varres(void)
{
	kp_varres vr;
	memset(&vr, 0, sizeof vr);
	vr.cells[0] = 2; vr.cells[1] = 1; vr.cells[2] = 1;
	vr.cell_count = 2;
	uint8_t k[2] = {2, 3};
	vr.k = k;
	enum { S = 8 + 27 };
	float sh[S * 16];
	uint8_t inv[S];
	for (int s = 0; s < 8; s++) {
		inv[s] = 1;
		set_sh(sh, s, -1000);
	}
	for (int l = 0; l < 3; l++)
		for (int j = 0; j < 3; j++)
			for (int i = 0; i < 3; i++) {
				int s = 8 + (l * 3 + j) * 3 + i;
				inv[s] = i == 0;
				set_sh(sh, s, i == 0 ? -1000 : (float)(100 * i + 10 * j + l));
			}
	kf_error err = {0};
	uint64_t filled = 0;
	REQUIRE(kp_fill_varres(&vr, sh, inv, &filled, &err) == 0);
	CHECK(filled == 8 + 9);
	bool ok = true;
	for (int l = 0; l < 2; l++)
		for (int j = 0; j < 2; j++)
			for (int i = 0; i < 2; i++)
				ok = ok && sh_is(sh, (l * 2 + j) * 2 + i, 100 + 20 * j + 2 * l);
	CHECK(ok);
	ok = true;
	for (int l = 0; l < 3; l++)
		for (int j = 0; j < 3; j++) {
			ok = ok && sh_is(sh, 8 + (l * 3 + j) * 3, 100 + 10 * j + l);
			ok = ok && sh_is(sh, 8 + (l * 3 + j) * 3 + 2, 200 + 10 * j + l);
		}
	CHECK(ok);
	for (int s = 0; s < S; s++)
		CHECK(inv[s] == 0);
	/* determinism: the same input twice, the same bytes */
	float a[S * 16], b[S * 16];
	uint8_t ia[S], ib[S];
	for (int s = 0; s < S; s++) {
		set_sh(a, s, (float)((s * 37) % 11));
		ia[s] = (s * 7) % 3 == 0;
	}
	memcpy(b, a, sizeof a);
	memcpy(ib, ia, sizeof ia);
	REQUIRE(kp_fill_varres(&vr, a, ia, NULL, &err) == 0);
	REQUIRE(kp_fill_varres(&vr, b, ib, NULL, &err) == 0);
	CHECK(memcmp(a, b, sizeof a) == 0 && memcmp(ia, ib, sizeof ia) == 0);
}

int main(void)
{
	test_box();
	test_ground();
	test_relocate();
	test_fill_grid();
	test_fill_varres();
	return test_finish();
}
