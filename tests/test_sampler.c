/* test_sampler.c - the C runtime sampler: exact trilinear reconstruction of a field linear in
 * position, clamping to the edge voxel centres, priority selection among overlapping volumes,
 * the normal offset, and sampling from files. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "formats/sampler.h"
#include "formats/shmath.h"
#include "test.h"
#include "volume_fixture.h"

static uint64_t rng = 0x9E3779B97F4A7C15ull;
static double urand(void)
{
	rng ^= rng << 13; rng ^= rng >> 7; rng ^= rng << 17;
	return (double)(rng >> 11) / 9007199254740992.0;
}

static double const_one(int k, kf_vec3 p) { (void)p; return k < 4 ? 1.0 : 0.0; }
static double const_two(int k, kf_vec3 p) { (void)p; return k < 4 ? 2.0 : 0.0; }
static double const_three(int k, kf_vec3 p) { (void)p; return k < 4 ? 3.0 : 0.0; }

/* a local point strictly between the first and last voxel centres on every axis */
static kf_vec3 interior_local(const kf_volume *v)
{
	double u[3];
	for (int a = 0; a < 3; a++) {
		double lo = -1 + 1.0 / v->dims[a], hi = 1 - 1.0 / v->dims[a];
		u[a] = lo + (hi - lo) * urand();
	}
	return kf_v3(u[0], u[1], u[2]);
}

static void test_linear_exact(void)
{
	kf_sampler s = {0};
	kf_volume v;
	kf_error err;
	kf_mat4 box = fx_box();
	REQUIRE(fx_make(&v, "lin", 6, 5, 4, &box, KF_BAND0_FLOAT, KF_BAND1_FLOAT, fx_linear, NULL,
		&err) == 0);
	kf_mat4 t = v.transform;
	uint32_t dims[3] = {v.dims[0], v.dims[1], v.dims[2]};
	REQUIRE(kf_sampler_add(&s, &v, &err) == 0);
	CHECK(v.tex[0] == NULL); /* moved */
	double worst = 0;
	for (int it = 0; it < 500; it++) {
		kf_volume dummy = {.dims = {dims[0], dims[1], dims[2]}};
		kf_vec3 u = interior_local(&dummy);
		kf_vec3 p = kf_mat4_point(&t, u);
		kf_gi_sample out;
		REQUIRE(kf_sampler_sample(&s, p, kf_v3(0, 0, 0), 0, NULL, &out) == 0);
		for (int k = 0; k < 16; k++) {
			double want = fx_linear(k, p), e = fabs(out.sh[k] - want);
			/* the texels are binary32 roundings of the field: a few ulps of the magnitude */
			worst = fmax(worst, e / fabs(want));
			if (e > 4e-7 * fabs(want) + 1e-7) {
				CHECKF(0, "k %d at (%g %g %g): %.9g want %.9g", k, p.x, p.y, p.z, out.sh[k], want);
				break;
			}
		}
		CHECK_NEAR(out.local.x, u.x, 1e-12);
	}
	printf("linear field: worst relative error %.3g over 500 interior points\n", worst);

	/* beyond the last centre (inside the box) the value clamps to the edge centres: the
	 * field at the point projected onto the centres' hull */
	for (int it = 0; it < 50; it++) {
		kf_volume dummy = {.dims = {dims[0], dims[1], dims[2]}};
		kf_vec3 u = interior_local(&dummy);
		double edge = 1 - 1.0 / dims[0];
		double x = edge + (1 - edge) * urand();
		kf_vec3 uo = kf_v3(it & 1 ? x : -x, u.y, u.z);
		kf_vec3 uc = kf_v3(it & 1 ? edge : -edge, u.y, u.z);
		kf_gi_sample out;
		REQUIRE(kf_sampler_sample(&s, kf_mat4_point(&t, uo), kf_v3(0, 0, 0), 0, NULL, &out) == 0);
		for (int k = 0; k < 16; k += 5) {
			double want = fx_linear(k, kf_mat4_point(&t, uc));
			CHECK_NEAR(out.sh[k], want, 4e-7 * fabs(want) + 1e-7);
		}
	}
	/* exactly at a voxel centre: that voxel's texel */
	kf_gi_sample out;
	kf_vec3 c = kf_mat4_point(&t, kf_v3(-1 + 3.0 / dims[0], -1 + 1.0 / dims[1], -1 + 5.0 / dims[2]));
	REQUIRE(kf_sampler_sample(&s, c, kf_v3(0, 0, 0), 0, NULL, &out) == 0);
	const float *texel = s.decoded[0] + (((size_t)2 * dims[1] + 0) * dims[0] + 1) * 16;
	for (int k = 0; k < 16; k++)
		CHECK_NEAR(out.sh[k], texel[k], 2e-6 * fabs(texel[k]));
	kf_sampler_free(&s);
}

static void test_compressed_bound(void)
{
	/* with half band 0 and 8-bit band 1 the weights still sum to one, so a sample is within
	 * the worst per-voxel storage error of the float interpolation */
	kf_sampler sf = {0}, sc = {0};
	kf_volume v;
	kf_error err;
	kf_mat4 box = fx_box();
	REQUIRE(fx_make(&v, "f", 5, 5, 5, &box, KF_BAND0_FLOAT, KF_BAND1_FLOAT, fx_smooth, NULL, &err) == 0);
	REQUIRE(kf_sampler_add(&sf, &v, &err) == 0);
	REQUIRE(fx_make(&v, "c", 5, 5, 5, &box, KF_BAND0_HALF, KF_BAND1_UNORM8, fx_smooth, NULL, &err) == 0);
	double tol[16];
	for (int k = 0; k < 16; k++)
		tol[k] = k < 4 ? 0 : (double)v.scale[k / 4 - 1][k % 4] / 510 * (1 + 1e-4) + 1e-6;
	REQUIRE(kf_sampler_add(&sc, &v, &err) == 0);
	int bad = 0;
	for (int it = 0; it < 300; it++) {
		kf_vec3 p = kf_mat4_point(&box, kf_v3(urand() * 2 - 1, urand() * 2 - 1, urand() * 2 - 1));
		kf_gi_sample a, b;
		REQUIRE(kf_sampler_sample(&sf, p, kf_v3(0, 1, 0), 0, NULL, &a) == 0);
		REQUIRE(kf_sampler_sample(&sc, p, kf_v3(0, 1, 0), 0, NULL, &b) == 0);
		for (int k = 0; k < 16; k++) {
			double t = k < 4 ? ldexp(fabs(a.sh[k]), -11) * 1.01 : tol[k];
			bad += fabs(a.sh[k] - b.sh[k]) > t;
		}
	}
	CHECKF(bad == 0, "%d compressed samples outside the storage bound", bad);
	kf_sampler_free(&sf);
	kf_sampler_free(&sc);
}

static kf_mat4 aabb_box(double cx, double cy, double cz, double hx, double hy, double hz)
{
	double t[3] = {cx, cy, cz}, q[4] = {0, 0, 0, 1}, s[3] = {hx, hy, hz};
	return kf_mat4_trs(t, q, s);
}

static void test_priority(void)
{
	kf_sampler s = {0};
	kf_volume v;
	kf_error err;
	kf_mat4 a = aabb_box(0, 0, 0, 2, 2, 2), b = aabb_box(2, 0, 0, 2, 2, 2),
		c = aabb_box(0, 0, 2, 2, 2, 2);
	REQUIRE(fx_make(&v, "A", 2, 2, 2, &a, KF_BAND0_FLOAT, KF_BAND1_FLOAT, const_one, NULL, &err) == 0);
	v.priority = 1;
	REQUIRE(kf_sampler_add(&s, &v, &err) == 0);
	REQUIRE(fx_make(&v, "B", 2, 2, 2, &b, KF_BAND0_FLOAT, KF_BAND1_FLOAT, const_two, NULL, &err) == 0);
	v.priority = 5;
	REQUIRE(kf_sampler_add(&s, &v, &err) == 0);
	REQUIRE(fx_make(&v, "C", 2, 2, 2, &c, KF_BAND0_FLOAT, KF_BAND1_FLOAT, const_three, NULL, &err) == 0);
	v.priority = 1; /* ties with A */
	REQUIRE(kf_sampler_add(&s, &v, &err) == 0);
	kf_gi_sample out;
	/* in A only */
	CHECK(kf_sampler_sample(&s, kf_v3(-1.5, 0, -1), kf_v3(0, 1, 0), 0, NULL, &out) == 0);
	CHECK(out.sh[0] == 1.0f);
	/* in A and B: B's higher priority wins, whichever was loaded first */
	CHECK(kf_sampler_sample(&s, kf_v3(1, 0, -1), kf_v3(0, 1, 0), 0, NULL, &out) == 1);
	CHECK(out.sh[0] == 2.0f);
	/* in A and C (equal priority): the lower index, A */
	CHECK(kf_sampler_sample(&s, kf_v3(-1, 0, 1), kf_v3(0, 1, 0), 0, NULL, &out) == 0);
	/* in A, B and C: B */
	CHECK(kf_sampler_sample(&s, kf_v3(1, 0, 1), kf_v3(0, 1, 0), 0, NULL, &out) == 1);
	/* in C only */
	CHECK(kf_sampler_sample(&s, kf_v3(-1, 0, 3), kf_v3(0, 1, 0), 0, NULL, &out) == 2);
	CHECK(out.sh[0] == 3.0f && out.sh[3] == 3.0f);
	/* outside everything: clearly none, and nothing left over */
	CHECK(kf_sampler_sample(&s, kf_v3(0, 5, 0), kf_v3(0, 1, 0), 0, NULL, &out) == KF_SAMPLE_NONE);
	CHECK(out.volume == KF_SAMPLE_NONE && out.sh[0] == 0 && out.total[0] == 0);
	/* on the face of A (x = -2) it still counts as inside */
	CHECK(kf_sampler_pick(&s, kf_v3(-2, 0, -1)) == 0);
	CHECK(kf_sampler_pick(&s, kf_v3(-2.001, 0, -1)) == KF_SAMPLE_NONE);
	/* constant radiance 1 in band 0 of every channel: E = pi Y0 * 1 for any normal, and A's
	 * irradiance is the same number; with a white unit sky, total = bounce + sky_vis */
	float white[4][3] = {{(float)(4 * M_PI * KF_SH_Y0), (float)(4 * M_PI * KF_SH_Y0),
		(float)(4 * M_PI * KF_SH_Y0)}};
	CHECK(kf_sampler_sample(&s, kf_v3(-1.5, 0, -1), kf_v3(0.3, -2, 0.1), 0, white, &out) == 0);
	CHECK_NEAR(out.bounce[0], M_PI * KF_SH_Y0, 1e-7);
	CHECK_NEAR(out.sky_vis, M_PI * KF_SH_Y0, 1e-7);
	CHECK_NEAR(out.total[2], 2 * M_PI * KF_SH_Y0, 1e-6);
	kf_sampler_free(&s);
}

/* kf_sampler_nearest against a brute force over 40 boxes (random centres, sizes, turns and
 * priorities): each box's distance from the view, 0 inside, else the nearest of a 41 x 41 grid
 * of points on each face (so within 0.05 of a box edge), the 4 nearest, then the walk order
 * (priority, then load order). And kf_sampler_sample_among: over every volume in walk order it
 * answers as kf_sampler_sample; without the one that serves a point, the next in order that
 * contains it does; a character's sample has no offset. */
static double dist_brute(const kf_mat4 *box, const kf_mat4 *inv, kf_vec3 q)
{
	kf_vec3 u = kf_mat4_point(inv, q);
	if (fabs(u.x) <= 1 && fabs(u.y) <= 1 && fabs(u.z) <= 1)
		return 0;
	double best = INFINITY;
	for (int i = 0; i <= 40; i++)
		for (int j = 0; j <= 40; j++)
			for (int k = 0; k <= 40; k++) {
				if (i % 40 && j % 40 && k % 40)
					continue; /* the faces only */
				kf_vec3 w = kf_mat4_point(box, kf_v3(-1 + i / 20.0, -1 + j / 20.0, -1 + k / 20.0));
				best = fmin(best, kf_v3_len(kf_v3_sub(w, q)));
			}
	return best;
}

static void test_nearest(void)
{
	kf_sampler s = {0};
	kf_error err;
	enum { N = 40 };
	kf_mat4 boxes[N];
	uint64_t r = 12345;
	for (int i = 0; i < N; i++) {
		double u[8];
		for (int k = 0; k < 8; k++) {
			r ^= r << 13; r ^= r >> 7; r ^= r << 17;
			u[k] = (double)(r >> 11) / 9007199254740992.0;
		}
		double t[3] = {u[0] * 60 - 30, u[1] * 10, u[2] * 60 - 30}, h = u[3] * 6.28318;
		double q[4] = {0, sin(h / 2), 0, cos(h / 2)}, sc[3] = {0.5 + u[4] * 4, 0.5 + u[5] * 2, 0.5 + u[6] * 4};
		boxes[i] = kf_mat4_trs(t, q, sc);
		kf_volume v;
		char name[8];
		snprintf(name, sizeof name, "v%d", i);
		REQUIRE(fx_make(&v, name, 2, 2, 2, &boxes[i], KF_BAND0_FLOAT, KF_BAND1_FLOAT, const_one, NULL, &err) == 0);
		v.priority = (int32_t)(u[7] * 4);
		REQUIRE(kf_sampler_add(&s, &v, &err) == 0);
	}
	int bad = 0;
	for (int trial = 0; trial < 20; trial++) {
		kf_vec3 view = kf_v3(trial * 3.1 - 30, 1.7, 25 - trial * 2.7);
		int32_t got[4];
		uint32_t n = kf_sampler_nearest(&s, view, 4, got);
		CHECK(n == 4);
		/* brute force: every box's distance; the 4 nearest */
		double d[N];
		for (int i = 0; i < N; i++)
			d[i] = dist_brute(&boxes[i], &s.world_to_local[i], view);
		for (uint32_t k = 0; k < n; k++) {
			/* nothing unselected is clearly nearer than a selected one (grid: 0.05 of a box) */
			for (int i = 0; i < N; i++) {
				bool sel = false;
				for (uint32_t m = 0; m < n; m++)
					sel = sel || got[m] == i;
				if (!sel && d[i] < d[got[k]] - 0.2)
					bad++;
			}
			/* walk order: priority highest first, ties in load order */
			if (k && (s.volumes[got[k - 1]].priority < s.volumes[got[k]].priority ||
					(s.volumes[got[k - 1]].priority == s.volumes[got[k]].priority && got[k - 1] > got[k])))
				bad++;
		}
	}
	CHECKF(bad == 0, "%d selections or orders wrong", bad);
	CHECK(kf_sampler_nearest(&s, kf_v3(0, 0, 0), 0, NULL) == 0);
	/* the walk over all, in walk order, answers as kf_sampler_sample */
	int32_t all[64];
	uint32_t na = kf_sampler_nearest(&s, kf_v3(0, 0, 0), 64, all);
	CHECK(na == N);
	int agree = 0, served = 0;
	for (int t = 0; t < 2000; t++) {
		kf_vec3 p = kf_v3(t % 50 * 1.2 - 30, (t / 50) % 10, t / 500 * 15.0 - 30 + (t % 7));
		kf_gi_sample a, b;
		int32_t va = kf_sampler_sample(&s, p, kf_v3(0, 1, 0), 0.3, NULL, &a);
		int32_t vb = kf_sampler_sample_among(&s, all, na, p, kf_v3(0, 1, 0), 0.3, 0, NULL, &b);
		agree += va == vb;
		served += va >= 0;
		if (va >= 0) {
			/* without it, the next of the walk that contains the point */
			int32_t rest[64], m = 0, want = KF_SAMPLE_NONE;
			for (uint32_t k = 0; k < na; k++)
				if (all[k] != va)
					rest[m++] = all[k];
			for (int k = 0; k < m && want < 0; k++)
				if (kf_sampler_pick(&(kf_sampler){ .volumes = s.volumes + rest[k], .volume_count = 1,
						.world_to_local = s.world_to_local + rest[k], .decoded = s.decoded + rest[k] },
						b.point) == 0)
					want = rest[k];
			CHECK(kf_sampler_sample_among(&s, rest, (uint32_t)m, p, kf_v3(0, 1, 0), 0.3, 0, NULL, &b) == want);
		}
	}
	CHECKF(agree == 2000 && served > 100, "walk over all agrees %d of 2000 (%d served)", agree, served);
	/* a character's sample is not pushed along the normal */
	kf_gi_sample c;
	kf_sampler_sample_among(&s, all, na, kf_v3(1, 2, 3), kf_v3(0, 1, 0), 0.5, KF_SAMPLE_CHARACTER, NULL, &c);
	CHECK(c.point.x == 1 && c.point.y == 2 && c.point.z == 3);
	kf_sampler_sample_among(&s, all, na, kf_v3(1, 2, 3), kf_v3(0, 1, 0), 0.5, 0, NULL, &c);
	CHECK(c.point.y == 2.5);
	kf_sampler_free(&s);
}

static void test_normal_offset(void)
{
	kf_sampler s = {0};
	kf_volume v;
	kf_error err;
	kf_mat4 box = fx_box();
	REQUIRE(fx_make(&v, "lin", 6, 5, 4, &box, KF_BAND0_FLOAT, KF_BAND1_FLOAT, fx_linear, NULL,
		&err) == 0);
	REQUIRE(kf_sampler_add(&s, &v, &err) == 0);
	kf_vec3 p = kf_mat4_point(&box, kf_v3(0.1, -0.2, 0.05));
	kf_vec3 n = kf_v3(0.2, 1.4, -0.6); /* not unit: the offset is along its direction */
	double d = 0.35;
	kf_gi_sample a, b;
	REQUIRE(kf_sampler_sample(&s, p, n, d, NULL, &a) == 0);
	kf_vec3 q = kf_v3_add(p, kf_v3_scale(kf_v3_norm(n), d));
	CHECK_NEAR(kf_v3_len(kf_v3_sub(a.point, q)), 0, 1e-12);
	REQUIRE(kf_sampler_sample(&s, q, n, 0, NULL, &b) == 0);
	for (int k = 0; k < 16; k++) {
		CHECK(a.sh[k] == b.sh[k]);
		CHECK_NEAR(a.sh[k], fx_linear(k, q), 4e-7 * fabs(fx_linear(k, q)) + 1e-7);
	}
	/* the offset really moved it: the field changes along n */
	REQUIRE(kf_sampler_sample(&s, p, n, 0, NULL, &b) == 0);
	CHECK(fabs(a.sh[4] - b.sh[4]) > 1e-3);
	/* a point just outside the box with the normal pointing in is pulled inside */
	kf_vec3 face = kf_mat4_point(&box, kf_v3(0, 1.02, 0));
	kf_vec3 inward = kf_v3_sub(kf_mat4_point(&box, kf_v3(0, 0, 0)), face);
	CHECK(kf_sampler_sample(&s, face, inward, 0, NULL, &a) == KF_SAMPLE_NONE);
	CHECK(kf_sampler_sample(&s, face, inward, 0.5, NULL, &a) == 0);
	/* irradiance uses the normalised normal */
	double l[4] = {a.sh[0], a.sh[4], a.sh[8], a.sh[12]};
	kf_vec3 nn = kf_v3_norm(inward);
	CHECK_NEAR(a.bounce[0], kf_sh_irradiance(l, nn.x, nn.y, nn.z), 1e-9);
	kf_sampler_free(&s);
}

static void test_files(void)
{
	char dir[] = "/tmp/kiln_test_sampler_XXXXXX";
	REQUIRE(mkdtemp(dir));
	char p1[256], p2[256], p3[256];
	snprintf(p1, sizeof p1, "%s/a.kvol", dir);
	snprintf(p2, sizeof p2, "%s/b.kvol", dir);
	snprintf(p3, sizeof p3, "%s/missing.kvol", dir);
	kf_volume v;
	kf_error err;
	kf_mat4 a = aabb_box(0, 0, 0, 2, 2, 2), b = aabb_box(1, 0, 0, 2, 2, 2);
	REQUIRE(fx_make(&v, "A", 3, 3, 3, &a, KF_BAND0_HALF, KF_BAND1_UNORM8, fx_smooth, NULL, &err) == 0);
	v.priority = 0;
	CHECK(kf_volume_write(p1, &v, &err) > 0);
	kf_volume_free(&v);
	REQUIRE(fx_make(&v, "B", 3, 3, 3, &b, KF_BAND0_HALF, KF_BAND1_UNORM8, fx_smooth, NULL, &err) == 0);
	v.priority = 2;
	CHECK(kf_volume_write(p2, &v, &err) > 0);
	kf_volume_free(&v);
	kf_sampler s;
	const char *paths[2] = {p1, p2};
	REQUIRE(kf_sampler_load(&s, paths, 2, &err) == 0);
	CHECK(s.volume_count == 2 && strcmp(s.volumes[1].name, "B") == 0);
	kf_gi_sample out;
	CHECK(kf_sampler_sample(&s, kf_v3(0.5, 0, 0), kf_v3(0, 1, 0), 0, NULL, &out) == 1);
	CHECK(kf_sampler_sample(&s, kf_v3(-1.5, 0, 0), kf_v3(0, 1, 0), 0, NULL, &out) == 0);
	kf_sampler_free(&s);
	const char *bad[2] = {p1, p3};
	CHECK(kf_sampler_load(&s, bad, 2, &err) == -1 && err.id == KF_ERR_IO);
	CHECK_CONTAINS(err.msg, "missing.kvol");
	kf_sampler_free(&s);
	unlink(p1);
	unlink(p2);
	rmdir(dir);
}

int main(void)
{
	test_linear_exact();
	test_compressed_bound();
	test_priority();
	test_nearest();
	test_normal_offset();
	test_files();
	return test_finish();
}
