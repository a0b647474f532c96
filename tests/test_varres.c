/* test_varres.c - variable-resolution GI volumes: the greedy allocation (never over budget,
 * over random inputs), the atlas packer (no texel claimed twice, every block inside), the
 * seam fixup (exact continuity on a synthetic field; the sampled jump across block faces of
 * a real bake before and after), the container round trip with the indirection and
 * per-block min/max, and the point of it all: at the same memory budget, lower error than
 * the uniform grid against the path-tracer oracle on a scene of open space plus detailed
 * geometry. */
#include <math.h>
#include <png.h>
#include <stdint.h>
#include <stdio.h>
#include <unistd.h>

#include "formats/compress.h"
#include "formats/sampler.h"
#include "formats/shmath.h"
#include "formats/volume.h"
#include "pipeline/volume/atlas.h"
#include "pipeline/bake/bake.h"
#include "pipeline/volume/seam.h"
#include "pipeline/volume/varres.h"
#include "oracle/pathtracer.h"
#include "oracle/scenes.h"
#include "test.h"
#include "xorshift.h"


/* Every block inside the atlas, outside the reserved region, never straddling two sections
 * of the grid beside the region, and every texel claimed at most once (the region's too);
 * returns the texels claimed (must equal a->used). */
static uint64_t check_atlas(const kp_atlas *a, const uint8_t *k, uint32_t n, int *ok)
{
	uint8_t *claimed = calloc(a->texels + 1, 1);
	uint64_t count = 0;
	*ok = 1;
	uint32_t base[3] = {0, 0, 0};
	if (a->region[0]) {
		base[a->region_axis] = a->region[a->region_axis];
		for (uint32_t z = 0; z < a->region[2]; z++)
			for (uint32_t y = 0; y < a->region[1]; y++)
				for (uint32_t x = 0; x < a->region[0]; x++, count++)
					claimed[((size_t)z * a->dims[1] + y) * a->dims[0] + x] = 1;
	}
	for (uint32_t b = 0; b < n && *ok; b++) {
		const uint32_t *o = &a->offset[b * 3];
		for (int ax = 0; ax < 3; ax++)
			if (o[ax] + k[b] > a->dims[ax] || o[ax] < base[ax])
				*ok = 0;
		if (!*ok)
			break;
		/* a block never straddles two sections */
		for (int ax = 0; ax < 3; ax++)
			if ((o[ax] - base[ax]) / a->section != (o[ax] - base[ax] + k[b] - 1) / a->section)
				*ok = 0;
		for (uint32_t z = 0; z < k[b]; z++)
			for (uint32_t y = 0; y < k[b]; y++)
				for (uint32_t x = 0; x < k[b]; x++) {
					size_t t = ((size_t)(o[2] + z) * a->dims[1] + o[1] + y) * a->dims[0] + o[0] + x;
					if (claimed[t]++)
						*ok = 0;
					count++;
				}
	}
	free(claimed);
	return count;
}

/* A variable-resolution layout: its atlas as above (private blocks = the promoted cells, in
 * cell order), every base cell's block at its corner of the lattice region, every cell's
 * offset inside the atlas. */
static int check_layout(const kp_varres *vr)
{
	uint32_t bk = vr->base_k, n = 0;
	uint8_t *kp = malloc(vr->cell_count + 1);
	int ok = 1;
	for (uint32_t c = 0; c < vr->cell_count; c++) {
		const uint32_t *o = &vr->offset[c * 3];
		uint32_t ci[3] = {c % vr->cells[0], c / vr->cells[0] % vr->cells[1],
			c / vr->cells[0] / vr->cells[1]};
		if (vr->k[c] > bk) {
			ok &= memcmp(o, &vr->atlas.offset[n * 3], 12) == 0;
			kp[n++] = vr->k[c];
		} else {
			ok &= vr->k[c] == bk;
			for (int a = 0; a < 3; a++)
				ok &= o[a] == ci[a] * (bk - 1) && o[a] + bk <= vr->atlas.region[a];
		}
	}
	for (int a = 0; a < 3; a++)
		ok &= vr->atlas.region[a] == vr->cells[a] * (bk - 1) + 1;
	/* claimed = the private blocks and the lattice texels some base cell reads */
	const uint32_t *R = vr->atlas.region;
	uint64_t rt = (uint64_t)R[0] * R[1] * R[2], read = 0;
	uint8_t *seen = calloc(rt + 1, 1);
	for (uint32_t c = 0; c < vr->cell_count; c++)
		if (vr->k[c] == bk)
			for (uint32_t l = 0; l < bk; l++)
				for (uint32_t j = 0; j < bk; j++)
					for (uint32_t i = 0; i < bk; i++) {
						const uint32_t *o = &vr->offset[c * 3];
						size_t t = ((size_t)(o[2] + l) * R[1] + o[1] + j) * R[0] + o[0] + i;
						read += !seen[t];
						seen[t] = 1;
					}
	free(seen);
	int aok;
	ok &= n == vr->atlas.block_count && check_atlas(&vr->atlas, kp, n, &aok) - (rt - read) ==
		vr->atlas.used && aok;
	free(kp);
	return ok;
}

static void test_atlas(void)
{
	/* random mixes of block edges, several section sizes */
	for (int trial = 0; trial < 60; trial++) {
		static const uint8_t edges[4] = {2, 3, 5, 9};
		uint32_t n = 1 + (uint32_t)(rnd() % 400);
		uint32_t section = trial % 3 == 0 ? 32 : trial % 3 == 1 ? 16 : 9;
		uint8_t *k = malloc(n);
		for (uint32_t i = 0; i < n; i++)
			k[i] = edges[rnd() % 4];
		kp_atlas a;
		kf_error err = {0};
		REQUIRE(kp_atlas_pack(k, n, section, &a, &err) == 0);
		int ok;
		uint64_t claimed = check_atlas(&a, k, n, &ok);
		CHECKF(ok, "trial %d: blocks overlap or leave the atlas", trial);
		CHECK(claimed == a.used);
		CHECK(a.texels == (uint64_t)a.dims[0] * a.dims[1] * a.dims[2]);
		CHECK((uint64_t)a.grid[0] * a.grid[1] * a.grid[2] >= a.sections);
		CHECK_NEAR(kp_atlas_waste(&a), 1.0 - (double)a.used / (double)a.texels, 1e-12);
		kp_atlas_free(&a);
		free(k);
	}
	/* a reserved region at the origin: sections stack beside it; nothing overlaps it (its
	 * own random stream: the later tests' draws stay as they were) */
	uint64_t saved_rng = rng_state;
	rng_state = 0x2545f4914f6cdd1dull;
	for (int trial = 0; trial < 40; trial++) {
		static const uint8_t edges[3] = {3, 5, 9};
		uint32_t n = (uint32_t)(rnd() % 200), R[3];
		for (int a = 0; a < 3; a++)
			R[a] = 2 + (uint32_t)(rnd() % 60);
		uint32_t section = trial % 2 ? 32 : 9;
		uint8_t *k = malloc(n + 1);
		for (uint32_t i = 0; i < n; i++)
			k[i] = edges[rnd() % 3];
		kp_atlas a;
		kf_error err = {0};
		REQUIRE(kp_atlas_pack_region(R, k, n, section, &a, &err) == 0);
		int ok;
		uint64_t claimed = check_atlas(&a, k, n, &ok);
		CHECKF(ok && claimed == a.used, "region trial %d: blocks overlap or leave the atlas", trial);
		CHECK(a.used == (uint64_t)R[0] * R[1] * R[2] + (claimed - (uint64_t)R[0] * R[1] * R[2]));
		for (int ax = 0; ax < 3; ax++)
			CHECK(a.dims[ax] >= R[ax]);
		if (n == 0)
			CHECK(memcmp(a.dims, R, sizeof R) == 0 && kp_atlas_waste(&a) == 0);
		kp_atlas_free(&a);
		free(k);
	}
	rng_state = saved_rng;
	/* the sections fill the region's footprint when they can: a 64x64x10 region and 4
	 * sections of 32^3 -> 64x64x42, not a taller or wider atlas */
	{
		uint32_t R[3] = {64, 64, 10};
		uint8_t k[4] = {32, 32, 32, 32};
		kp_atlas a;
		REQUIRE(kp_atlas_pack_region(R, k, 4, 32, &a, NULL) == 0);
		CHECKF(a.texels == 64ull * 64 * 42, "%ux%ux%u", a.dims[0], a.dims[1], a.dims[2]);
		CHECK(kp_atlas_waste(&a) == 0);
		kp_atlas_free(&a);
	}
	/* tight packing: 27 blocks of 9^3 in one 32^3 section, 512 2^3 blocks in one 16^3 */
	{
		uint8_t k[27];
		memset(k, 9, sizeof k);
		kp_atlas a;
		REQUIRE(kp_atlas_pack(k, 27, 32, &a, NULL) == 0);
		CHECK(a.sections == 1);
		kp_atlas_free(&a);
		uint8_t k2[512];
		memset(k2, 2, sizeof k2);
		REQUIRE(kp_atlas_pack(k2, 512, 16, &a, NULL) == 0);
		CHECK(a.sections == 1 && kp_atlas_waste(&a) == 0);
		kp_atlas_free(&a);
	}
	/* the section grid: 12 full sections -> a 2 x 2 x 3 arrangement (no empty section, the
	 * most cube-like), 7 (prime) -> 7 in a row */
	{
		uint8_t k[12];
		memset(k, 16, sizeof k);
		kp_atlas a;
		REQUIRE(kp_atlas_pack(k, 12, 16, &a, NULL) == 0);
		CHECK(a.sections == 12 && a.grid[0] * a.grid[1] * a.grid[2] == 12);
		uint32_t mx = a.grid[0] > a.grid[1] ? a.grid[0] : a.grid[1];
		mx = mx > a.grid[2] ? mx : a.grid[2];
		CHECK(mx == 3);
		kp_atlas_free(&a);
		REQUIRE(kp_atlas_pack(k, 7, 16, &a, NULL) == 0);
		CHECK(a.grid[0] * a.grid[1] * a.grid[2] == 7 && kp_atlas_waste(&a) == 0);
		kp_atlas_free(&a);
	}
}

static kf_mat4 box_transform(double cx, double cy, double cz, double hx, double hy, double hz)
{
	kf_mat4 m = kf_mat4_identity();
	m.m[0] = hx; m.m[5] = hy; m.m[10] = hz;
	m.m[12] = cx; m.m[13] = cy; m.m[14] = cz;
	return m;
}

static void test_allocate(void)
{
	kf_error err = {0};
	/* the parallax error and the block ladder */
	CHECK_NEAR(kp_varres_error(1.0, 1.0), M_PI / 4, 1e-12);
	CHECK(kp_varres_error(0.5, 4.0) < kp_varres_error(0.5, 1.0));
	CHECK(kp_varres_next_k(2) == 3 && kp_varres_next_k(3) == 5 && kp_varres_next_k(5) == 9 &&
		kp_varres_next_k(9) == 0);
	/* property: over random grids, distances and budgets the layout never exceeds the
	 * budget, blocks are on the ladder and pack without overlap */
	for (int trial = 0; trial < 80; trial++) {
		uint32_t cells[3] = {1 + (uint32_t)(rnd() % 9), 1 + (uint32_t)(rnd() % 5),
			1 + (uint32_t)(rnd() % 9)};
		uint32_t n = cells[0] * cells[1] * cells[2];
		float *d = malloc(sizeof *d * n);
		for (uint32_t c = 0; c < n; c++)
			d[c] = (float)(0.05 + 16 * rnd01() * rnd01());
		uint32_t bpv = trial % 2 ? 20 : 64;
		uint64_t budget = (uint64_t)(n * (8.0 * bpv + 4) * (0.3 + 20 * rnd01()));
		kf_mat4 t = box_transform(0, 0, 0, cells[0] * 2.0, cells[1] * 2.0, cells[2] * 2.0);
		kp_varres vr;
		int rc = kp_varres_allocate(&t, cells, d, budget, bpv, NULL, &vr, &err);
		if (budget < 8ull * bpv + 4) {
			CHECK(rc != 0 && err.id == KF_ERR_LIMIT);
			free(d);
			continue;
		}
		CHECKF(rc == 0, "trial %d: %s", trial, err.msg);
		if (rc == 0) {
			CHECKF(vr.bytes <= budget, "trial %d: %llu bytes over a budget of %llu", trial,
				(unsigned long long)vr.bytes, (unsigned long long)budget);
			CHECK(vr.bytes == vr.atlas.texels * bpv + 4ull * vr.cell_count);
			int ladder = 1;
			for (uint32_t c = 0; c < vr.cell_count; c++)
				ladder &= vr.k[c] == 2 || vr.k[c] == 3 || vr.k[c] == 5 || vr.k[c] == 9;
			CHECK(ladder);
			CHECKF(check_layout(&vr), "trial %d: layout", trial);
			kp_varres_free(&vr);
		}
		free(d);
	}
	/* a budget holding everything at 9^3 promotes everything; the minimum promotes nothing;
	 * in between, the nearer cell (smaller distance) gets the finer block */
	{
		uint32_t cells[3] = {2, 1, 1};
		float d[2] = {0.5f, 8.0f};
		kf_mat4 t = box_transform(0, 0, 0, 4, 2, 2);
		kp_varres vr;
		REQUIRE(kp_varres_allocate(&t, cells, d, 1u << 20, 20, NULL, &vr, &err) == 0);
		CHECK(vr.k[0] == 9 && vr.k[1] == 9);
		kp_varres_free(&vr);
		REQUIRE(kp_varres_allocate(&t, cells, d, 2 * (8 * 20 + 4), 20, NULL, &vr, &err) == 0);
		CHECK(vr.k[0] == 2 && vr.k[1] == 2);
		kp_varres_free(&vr);
	}
	/* farther cells never get finer blocks than nearer ones (distances beyond the cell edge,
	 * where the parallax gain per byte falls with distance), and a middling budget mixes */
	{
		uint32_t cells[3] = {8, 1, 1};
		float d[8];
		for (int i = 0; i < 8; i++)
			d[(i * 5) % 8] = (float)(5 * pow(1.4, i));
		kf_mat4 t = box_transform(0, 0, 0, 16, 2, 2);
		for (uint64_t budget = 8 * 164; budget < 8 * 20 * 729 + 64; budget += 1500) {
			kp_varres vr;
			REQUIRE(kp_varres_allocate(&t, cells, d, budget, 20, NULL, &vr, &err) == 0);
			int monotone = 1;
			for (int a = 0; a < 8; a++)
				for (int b = 0; b < 8; b++)
					if (d[a] < d[b] && vr.k[a] < vr.k[b])
						monotone = 0;
			CHECKF(monotone && vr.bytes <= budget, "budget %llu", (unsigned long long)budget);
			kp_varres_free(&vr);
		}
	}
}

/* A smooth, strongly non-linear field: what a coarse and a fine block interpolate
 * differently, so seams show before the fixup. */
static void field(double x, double y, double z, float out[16])
{
	for (int q = 0; q < 16; q++)
		out[q] = (float)(sin(1.3 * x + 0.2 * q) * cos(0.9 * y - 0.1 * q) + 0.5 * sin(0.7 * z * (1 + q % 3)));
}

/* base_k 2: every block size; base_k 3: a 2 m shared lattice with 5^3 and 9^3 blocks in it */
static void seam_synthetic(uint32_t base_k, uint64_t budget)
{
	uint32_t cells[3] = {4, 3, 4};
	uint32_t n = 48;
	float d[48];
	for (uint32_t c = 0; c < n; c++)
		d[c] = (float)(0.3 + (c * 7 % 11));
	kf_mat4 t = box_transform(0, 0, 0, 8, 6, 8);
	kp_varres vr;
	kf_error err = {0};
	kp_varres_options vo = {.base_k = base_k, .seed_only = true};
	REQUIRE(kp_varres_allocate(&t, cells, d, budget, 20, &vo, &vr, &err) == 0);
	REQUIRE(vr.base_k == base_k);
	int mixed[10] = {0};
	for (uint32_t c = 0; c < n; c++)
		mixed[vr.k[c]] = 1;
	CHECKF(mixed[2] + mixed[3] + mixed[5] + mixed[9] >= (base_k == 2 ? 3 : 2), "%d %d %d %d",
		mixed[2], mixed[3], mixed[5], mixed[9]);
	CHECK(check_layout(&vr));
	uint64_t np;
	double *pts = kp_varres_points(&vr, &np);
	float *shp = malloc(np * 16 * sizeof *shp);
	for (uint64_t p = 0; p < np; p++)
		field(pts[p * 3], pts[p * 3 + 1], pts[p * 3 + 2], shp + p * 16);
	float *sh = malloc(vr.atlas.texels * 16 * sizeof *sh);
	kp_varres_scatter(&vr, shp, sh);
	double before = kp_seam_max_jump(&vr, sh, 16);
	uint64_t changed = kp_seam_fixup(&vr, sh);
	double after = kp_seam_max_jump(&vr, sh, 16);
	printf("synthetic seams, base %u^3: max jump %.3g before, %.3g after fixup (%llu samples "
		"changed)\n", base_k, before, after, (unsigned long long)changed);
	CHECK(before > 0.05);
	CHECK(after < 1e-5);
	CHECK(changed > 0);
	/* samples off every cell boundary keep their baked values */
	uint64_t p = 0;
	int interior_kept = 1;
	for (uint32_t c = 0; c < vr.cell_count; c++) {
		uint32_t k = vr.k[c];
		const uint32_t *o = &vr.offset[c * 3];
		for (uint32_t l = 0; l < k; l++)
			for (uint32_t j = 0; j < k; j++)
				for (uint32_t i = 0; i < k; i++, p++) {
					if (i == 0 || j == 0 || l == 0 || i == k - 1 || j == k - 1 || l == k - 1)
						continue;
					size_t tx = ((size_t)(o[2] + l) * vr.atlas.dims[1] + o[1] + j) * vr.atlas.dims[0] + o[0] + i;
					interior_kept &= memcmp(sh + tx * 16, shp + p * 16, 64) == 0;
				}
	}
	CHECK(interior_kept);
	/* an affine field survives the fixup and the sampler reproduces it exactly at any point:
	 * every index (points, scatter, indirection entries, block lookup) agrees */
	for (uint64_t q = 0; q < np; q++)
		for (int c = 0; c < 16; c++)
			shp[q * 16 + c] = (float)(1 + 0.1 * c + 0.3 * pts[q * 3] - 0.2 * pts[q * 3 + 1] +
				0.15 * (c % 3) * pts[q * 3 + 2]);
	kp_varres_scatter(&vr, shp, sh);
	kp_seam_fixup(&vr, sh);
	{
		kf_volume v = {.transform = t, .band1 = KF_BAND1_FLOAT, .band0 = KF_BAND0_FLOAT};
		REQUIRE(kp_varres_to_volume(&vr, &v, &err) == 0);
		REQUIRE(kf_volume_encode_blocks(&v, sh, &err) == 0);
		kf_sampler smp = {0};
		REQUIRE(kf_sampler_add(&smp, &v, &err) == 0);
		/* the grid is the box less the inset: from -8 + 16 inset / 4 to 8 - ... along x
		 * (half-widths 8, 6, 8; cells 4, 3, 4), and a point between it and a face reads the
		 * field at the grid's face */
		CHECKF(vr.inset > 0 && smp.volumes[0].inset == vr.inset, "inset %g / %g",
			(double)vr.inset, (double)smp.volumes[0].inset);
		const double half[3] = {8, 6, 8};
		double worst = 0;
		int margin = 0;
		for (int q = 0; q < 500; q++) {
			double x[3];
			for (int a = 0; a < 3; a++)
				x[a] = half[a] * (-1 + 2 * rnd01());
			kf_gi_sample gs;
			kf_sampler_sample(&smp, kf_v3(x[0], x[1], x[2]), kf_v3(0, 0, 0), 0, NULL, &gs);
			for (int a = 0; a < 3; a++) {
				double g = half[a] * (1 - 2.0 * vr.inset / cells[a]);
				margin += fabs(x[a]) > g;
				x[a] = fmin(fmax(x[a], -g), g);
			}
			for (int c = 0; c < 16; c++)
				worst = fmax(worst, fabs(gs.sh[c] - (1 + 0.1 * c + 0.3 * x[0] - 0.2 * x[1] +
					0.15 * (c % 3) * x[2])));
		}
		/* and on purpose: the centre of the box's low x face reads the field at the grid's */
		{
			kf_gi_sample gs;
			kf_sampler_sample(&smp, kf_v3(-8, 0, 0), kf_v3(0, 0, 0), 0, NULL, &gs);
			double gx = -8 * (1 - 2.0 * vr.inset / cells[0]);
			for (int c = 0; c < 16; c++)
				worst = fmax(worst, fabs(gs.sh[c] - (1 + 0.1 * c + 0.3 * gx)));
		}
		CHECKF(worst < 1e-4 && margin > 0, "affine field sampled with error %g (%d in the margin)",
			worst, margin);
		kf_sampler_free(&smp);
		kf_volume_free(&v);
	}
	free(pts); free(shp); free(sh);
	kp_varres_free(&vr);
}

/* ---- the bake scene: open ground plus a corner of detailed geometry ---- */

typedef struct scene_fixture {
	kp_oracle_case c;
	kf_aabb solids[32];
	int nsolid;
	kf_aabb hut_outer, hut_inner;
	kf_mat4 box;
} scene_fixture;

static void build_scene(scene_fixture *f, int tall)
{
	memset(f, 0, sizeof *f);
	kp_oracle_case *c = &f->c;
	c->name = "field with a detailed corner";
	uint32_t ground = kp_oracle_add_material(c, 0.5f, 0.45f, 0.4f, 0, 0, 0, false);
	uint32_t warm = kp_oracle_add_material(c, 0.8f, 0.35f, 0.2f, 0, 0, 0, false);
	uint32_t cool = kp_oracle_add_material(c, 0.25f, 0.5f, 0.8f, 0, 0, 0, false);
	uint32_t glow = kp_oracle_add_material(c, 0.9f, 0.9f, 0.9f, 0, 0, 0, false);
	kp_oracle_add_quad(c, (double[]){-8, 0, -8}, (double[]){0, 0, 16}, (double[]){16, 0, 0}, ground, 0);
	/* the detailed corner: a closed hut with 0.2 m walls (dark inside: light leaking
	 * through the walls is what coarse sampling gets most wrong) and small boxes beside it;
	 * the rest of the 16 x 16 m field is open */
	{
		kf_aabb outer = {{-7.5, 0, -7.5}, {-3.5, 2.6, -3.5}}, inner = {{-7.3, 0, -7.3}, {-3.7, 2.4, -3.7}};
		kp_oracle_add_box(c, (double[]){outer.lo.x, outer.lo.y, outer.lo.z},
			(double[]){outer.hi.x, outer.hi.y, outer.hi.z}, warm, false);
		kp_oracle_add_box(c, (double[]){inner.lo.x, inner.lo.y + 0.001, inner.lo.z},
			(double[]){inner.hi.x, inner.hi.y, inner.hi.z}, cool, true);
		f->hut_outer = outer;
		f->hut_inner = inner;
	}
	for (int i = 0; i < 3; i++) {
		double x = -2.8 + 0.9 * i, z = -6.5 + 1.1 * i, h = 0.5 + 0.3 * i;
		kf_aabb b = {{x, 0, z}, {x + 0.5, h, z + 0.5}};
		f->solids[f->nsolid++] = b;
		kp_oracle_add_box(c, (double[]){b.lo.x, b.lo.y, b.lo.z}, (double[]){b.hi.x, b.hi.y, b.hi.z},
			i == 1 ? glow : warm, false);
	}
	double el = 50 * M_PI / 180, az = 0.6;
	kp_bake_light sun = {.type = KF_LIGHT_DIRECTIONAL, .color = {1.0f, 0.95f, 0.85f}, .intensity = 3};
	sun.direction[0] = -cos(el) * sin(az);
	sun.direction[1] = -sin(el);
	sun.direction[2] = -cos(el) * cos(az);
	kp_oracle_add_light(c, &sun);
	kp_oracle_set_region(c, 1.0);
	/* the volume: x, z in [-8, 8], y in [0.05, 8.05], mostly open air; its floor sits just
	 * above the ground (from before the cells' grid was inset: then corner-placed samples lay
	 * on the box's faces, and below the ground they saw its back) */
	f->box = tall ? box_transform(0, 16.05, 0, 8, 16, 8) : box_transform(0, 4.05, 0, 8, 4, 8);
	/* probes: uniform random over the free space, 0.25 m clear of the ground and boxes */
	while (c->point_count < 240) {
		double x = -7.8 + 15.6 * rnd01(), y = 0.25 + (tall ? 31.6 : 7.6) * rnd01(), z = -7.8 + 15.6 * rnd01();
		int ok = 1;
		for (int s = 0; s < f->nsolid; s++) {
			const kf_aabb *b = &f->solids[s];
			if (x > b->lo.x - 0.25 && x < b->hi.x + 0.25 && z > b->lo.z - 0.25 && z < b->hi.z + 0.25 &&
				y < b->hi.y + 0.25)
				ok = 0;
		}
		/* in the hut's walls or roof (grown by the clearance) but not well inside it */
		const kf_aabb *ho = &f->hut_outer, *hi = &f->hut_inner;
		int in_outer = x > ho->lo.x - 0.25 && x < ho->hi.x + 0.25 && z > ho->lo.z - 0.25 &&
			z < ho->hi.z + 0.25 && y < ho->hi.y + 0.25;
		int in_inner = x > hi->lo.x + 0.25 && x < hi->hi.x - 0.25 && z > hi->lo.z + 0.25 &&
			z < hi->hi.z - 0.25 && y < hi->hi.y - 0.25;
		if (in_outer && !in_inner)
			ok = 0;
		if (ok)
			kp_oracle_add_point(c, x, y, z);
	}
}

/* Decodes an RGB8 PNG with libpng (an independent reader): malloc'd pixels, or NULL. */
static uint8_t *read_png(const char *path, uint32_t *w, uint32_t *h)
{
	png_image im;
	memset(&im, 0, sizeof im);
	im.version = PNG_IMAGE_VERSION;
	if (!png_image_begin_read_from_file(&im, path))
		return NULL;
	im.format = PNG_FORMAT_RGB;
	uint8_t *px = malloc(PNG_IMAGE_SIZE(im));
	if (!px || !png_image_finish_read(&im, NULL, px, 0, NULL)) {
		free(px);
		png_image_free(&im);
		return NULL;
	}
	*w = im.width;
	*h = im.height;
	return px;
}

/* The resolution debug image: its size, every cell's colour at its centre pixel, warmer
 * (red minus blue) exactly when its block is larger; the image from the encoded volume is the
 * same bytes; a uniform volume is one colour. */
static void check_res_png(const kp_varres *vr, const kf_volume *vol)
{
	char p1[64], p2[64];
	snprintf(p1, sizeof p1, "/tmp/kiln_test_varres_%d_a.png", (int)getpid());
	snprintf(p2, sizeof p2, "/tmp/kiln_test_varres_%d_b.png", (int)getpid());
	kf_error err = {0};
	REQUIRE(kp_varres_write_png(vr, p1, 8, &err) == 0);
	REQUIRE(kp_volume_write_res_png(vol, p2, 8, &err) == 0);
	uint32_t w, h, w2, h2;
	uint8_t *a = read_png(p1, &w, &h), *b = read_png(p2, &w2, &h2);
	REQUIRE(a && b);
	const uint32_t *nc = vr->cells;
	CHECK(w == nc[2] * (nc[0] * 8 + 1) - 1 && h == nc[1] * 8);
	CHECK(w == w2 && h == h2 && memcmp(a, b, (size_t)w * h * 3) == 0);
	int warmth[10], seen[10] = {0}, ordered = 1;
	for (uint32_t c = 0; c < vr->cell_count; c++) {
		uint32_t i = c % nc[0], j = c / nc[0] % nc[1], l = c / nc[0] / nc[1];
		uint32_t x = l * (nc[0] * 8 + 1) + i * 8 + 4, y = (nc[1] - 1 - j) * 8 + 4;
		const uint8_t *px = a + ((size_t)y * w + x) * 3;
		int t = (int)px[0] - (int)px[2];
		if (seen[vr->k[c]] && warmth[vr->k[c]] != t)
			ordered = 0; /* one colour per block size */
		seen[vr->k[c]] = 1;
		warmth[vr->k[c]] = t;
	}
	int last = -1000, kinds = 0;
	for (int k = 2; k <= 9; k++)
		if (seen[k]) {
			ordered &= warmth[k] > last;
			last = warmth[k];
			kinds++;
		}
	CHECKF(ordered && kinds >= 2, "colours by block size: %d kinds", kinds);
	if (seen[2])
		CHECK(warmth[2] == -255); /* k = 2 in a 4 m cell: pure blue */
	free(a);
	free(b);
	/* a uniform volume: one colour */
	kf_volume u = {.transform = vol->transform, .dims = {16, 8, 16}};
	REQUIRE(kp_volume_write_res_png(&u, p1, 4, &err) == 0);
	a = read_png(p1, &w, &h);
	REQUIRE(a);
	/* 4 x 2 x 4 cells of 4 m, 1 m spacing: every cell centre the colour of 1 m, t = 2/3 on
	 * the ramp: red 255 (2t - 0.5), blue 255 (1.5 - 2t), 212 - 42 (a 4 m cell at k = 5
	 * without an inset) */
	int one = w == 4 * (4 * 4 + 1) - 1 && h == 2 * 4;
	for (uint32_t l = 0; l < 4 && one; l++)
		for (uint32_t j = 0; j < 2; j++)
			for (uint32_t i = 0; i < 4; i++) {
				const uint8_t *px = a + ((size_t)(j * 4 + 2) * w + l * 17 + i * 4 + 2) * 3;
				one &= (int)px[0] - (int)px[2] == 170 &&
					memcmp(px, a + ((size_t)2 * w + 2) * 3, 3) == 0;
			}
	CHECK(one);
	free(a);
	remove(p1);
	remove(p2);
}

static kp_bake_options bake_opt = {.rays = 256, .surfel_spacing = 0.15, .bounces = 4};

/* Irradiance error of a sampled volume against the oracle at the probes, relative RMS over
 * probes, 6 axis normals and RGBA. */
static double volume_error(kf_sampler *s, const scene_fixture *f, const float *ora)
{
	static const double nrm[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
	double e2 = 0, r2 = 0;
	for (uint32_t p = 0; p < f->c.point_count; p++) {
		kf_gi_sample gs;
		kf_vec3 q = kf_v3(f->c.points[p * 3], f->c.points[p * 3 + 1], f->c.points[p * 3 + 2]);
		kf_sampler_sample(s, q, kf_v3(0, 0, 0), 0, NULL, &gs);
		for (int ch = 0; ch < 4; ch++) {
			double a[4], b[4];
			for (int c = 0; c < 4; c++) {
				a[c] = gs.sh[c * 4 + ch];
				b[c] = ora[p * 16 + c * 4 + ch];
			}
			for (int k = 0; k < 6; k++) {
				double ea = kf_sh_irradiance(a, nrm[k][0], nrm[k][1], nrm[k][2]);
				double eb = kf_sh_irradiance(b, nrm[k][0], nrm[k][1], nrm[k][2]);
				e2 += (ea - eb) * (ea - eb);
				r2 += eb * eb;
			}
		}
	}
	return sqrt(e2 / r2);
}

static void test_bake_vs_uniform(void)
{
	scene_fixture f;
	build_scene(&f, 0);
	REQUIRE(!f.c.failed);
	kf_error err = {0};
	const uint32_t bpv = 20; /* half band 0 + 8-bit band 1 */
	/* diagnostics only (the asserted figures are with none of them set): VR_RAYS,
	 * VR_SPACING (the baker), VR_BUDGET, VR_CELL, VR_PER_BYTE (the layout) change what is
	 * compared, and the 0.75 assertion below holds at the default 100 KB only; VR_DEBUG
	 * prints the baker's own error at the probes and every cell's distance and block */
	if (getenv("VR_RAYS"))
		bake_opt.rays = (uint32_t)atoi(getenv("VR_RAYS"));
	if (getenv("VR_SPACING"))
		bake_opt.surfel_spacing = atof(getenv("VR_SPACING"));
	const uint64_t budget = getenv("VR_BUDGET") ? strtoull(getenv("VR_BUDGET"), NULL, 10) : 100000;
	/* the oracle at the probes */
	uint32_t np = f.c.point_count;
	float *ora = malloc((size_t)np * 16 * sizeof *ora);
	kp_oracle_options oo = {.samples = 1024, .seed = 7};
	REQUIRE(kp_oracle_sh(&f.c.scene, f.c.points, np, &oo, ora, &err) == 0);

	if (getenv("VR_DEBUG")) { /* the baker's own error at the probes: the floor of both */
		float *direct = malloc((size_t)np * 16 * sizeof *direct);
		REQUIRE(kp_bake_cpu(&f.c.scene, f.c.points, np, &bake_opt, direct, NULL, &err) == 0);
		double e2 = 0, r2 = 0;
		for (size_t i = 0; i < (size_t)np * 16; i++) {
			e2 += (direct[i] - ora[i]) * (direct[i] - ora[i]);
			r2 += ora[i] * ora[i];
		}
		printf("baked at the probes: SH rel RMS %.2f%%\n", 100 * sqrt(e2 / r2));
		free(direct);
	}
	/* uniform at the budget: the same coarsening rule as kp_volume_grid */
	uint32_t dims[3];
	{
		double vs = 0.25;
		for (;;) {
			uint64_t nv = 1;
			double len[3] = {16, 8, 16};
			for (int a = 0; a < 3; a++) {
				dims[a] = (uint32_t)ceil(len[a] / vs - 1e-9);
				nv *= dims[a];
			}
			if (nv * bpv <= budget)
				break;
			vs *= 1.01;
		}
	}
	uint32_t nu = dims[0] * dims[1] * dims[2];
	double *upts = malloc((size_t)nu * 3 * sizeof *upts);
	uint32_t o = 0;
	for (uint32_t l = 0; l < dims[2]; l++)
		for (uint32_t j = 0; j < dims[1]; j++)
			for (uint32_t i = 0; i < dims[0]; i++, o++) {
				kf_vec3 w = kf_mat4_point(&f.box, kf_v3(-1 + (2.0 * i + 1) / dims[0],
					-1 + (2.0 * j + 1) / dims[1], -1 + (2.0 * l + 1) / dims[2]));
				upts[o * 3] = w.x; upts[o * 3 + 1] = w.y; upts[o * 3 + 2] = w.z;
			}
	float *ush = malloc((size_t)nu * 16 * sizeof *ush);
	REQUIRE(kp_bake_cpu(&f.c.scene, upts, nu, &bake_opt, ush, NULL, &err) == 0);
	kf_volume uv = {.transform = f.box, .dims = {dims[0], dims[1], dims[2]}};
	REQUIRE(kf_volume_encode(&uv, ush, &err) == 0);
	kf_sampler us = {0};
	REQUIRE(kf_sampler_add(&us, &uv, &err) == 0);
	double uerr = volume_error(&us, &f, ora);

	/* variable resolution at the same budget, 2 m cells (the test scene is small) */
	kp_varres vr;
	kp_varres_options vo = {.cell_size = getenv("VR_CELL") ? atof(getenv("VR_CELL")) : 4.0, .gain_per_byte = getenv("VR_PER_BYTE") != NULL, .base_k = getenv("VR_BASE") ? (uint32_t)atoi(getenv("VR_BASE")) : 0};
	REQUIRE(kp_varres_plan(&f.c.scene, &f.box, budget, bpv, &vo, &vr, &err) == 0);
	CHECK(vr.bytes <= budget);
	if (getenv("VR_DEBUG"))
		for (uint32_t j = 0; j < vr.cells[1]; j++) {
			printf("layer %u:\n", j);
			for (uint32_t l = 0; l < vr.cells[2]; l++) {
				for (uint32_t i = 0; i < vr.cells[0]; i++) {
					uint32_t c = (l * vr.cells[1] + j) * vr.cells[0] + i;
					printf(" %5.2f/%u", vr.distance[c], vr.k[c]);
				}
				printf("\n");
			}
		}
	uint32_t hist[10] = {0};
	for (uint32_t c = 0; c < vr.cell_count; c++)
		hist[vr.k[c]]++;
	uint64_t nvp;
	double *vpts = kp_varres_points(&vr, &nvp);
	float *vsh = malloc(nvp * 16 * sizeof *vsh);
	REQUIRE(kp_bake_cpu(&f.c.scene, vpts, (uint32_t)nvp, &bake_opt, vsh, NULL, &err) == 0);
	float *atlas = malloc(vr.atlas.texels * 16 * sizeof *atlas);
	kp_varres_scatter(&vr, vsh, atlas);
	/* without the fixup, for the seam comparison */
	double jump_raw = kp_seam_max_jump(&vr, atlas, 8);
	kf_volume vv_raw = {.transform = f.box};
	REQUIRE(kp_varres_to_volume(&vr, &vv_raw, &err) == 0);
	REQUIRE(kf_volume_encode_blocks(&vv_raw, atlas, &err) == 0);
	kp_seam_fixup(&vr, atlas);
	double jump_fixed = kp_seam_max_jump(&vr, atlas, 8);
	kf_volume vv = {.transform = f.box};
	REQUIRE(kp_varres_to_volume(&vr, &vv, &err) == 0);
	REQUIRE(kf_volume_encode_blocks(&vv, atlas, &err) == 0);
	/* base cells' blocks overlap in the lattice: every one of them decodes the shared texels
	 * with the same band-1 scale and bias (one group), a private block with its own */
	{
		REQUIRE(vv.block_scale_bias != NULL);
		uint32_t base = 0, same = 1, privates = 0, own = 0;
		while (base < vr.cell_count && vr.k[base] != vr.base_k)
			base++;
		REQUIRE(base < vr.cell_count);
		for (uint32_t c = 0; c < vr.cell_count; c++) {
			int eq = memcmp(vv.block_scale_bias + (size_t)c * 24,
				vv.block_scale_bias + (size_t)base * 24, 96) == 0;
			if (vr.k[c] != vr.base_k) {
				privates++;
				own += !eq;
			} else {
				same &= eq;
			}
		}
		CHECK(same);
		CHECK(privates == 0 || own > 0);
	}
	/* the container round trip keeps the indirection and the per-block scale and bias */
	{
		size_t sz = kf_volume_serialized_size(&vv);
		REQUIRE(sz > 0);
		void *buf = malloc(sz);
		REQUIRE(kf_volume_serialize(&vv, buf, sz, &err) == (int64_t)sz);
		kf_volume back;
		int rc = kf_volume_parse(buf, sz, "varres", &back, &err);
		CHECKF(rc == 0, "%s", err.msg);
		CHECK(back.layout == 1 && back.inset == vv.inset && vv.inset > 0 &&
			back.block_scale_bias && back.indirection &&
			memcmp(back.indirection, vv.indirection, 4 * vr.cell_count) == 0 &&
			memcmp(back.block_scale_bias, vv.block_scale_bias, 96 * vr.cell_count) == 0 &&
			memcmp(back.dims, vr.atlas.dims, 12) == 0);
		/* a block pointing outside the atlas is refused */
		kf_volume_free(&back);
		vv.indirection[0] = 1023u | 3u << 30; /* a 9^3 block at x = 1023 */
		size_t sz2 = kf_volume_serialized_size(&vv);
		REQUIRE(kf_volume_serialize(&vv, buf, sz2, &err) > 0);
		CHECK(kf_volume_parse(buf, sz2, "varres", &back, &err) != 0 && err.id == KF_ERR_CORRUPT);
		kf_volume_free(&back);
		vv.indirection[0] = kp_varres_entry(&vr, 0);
		free(buf);
	}
	check_res_png(&vr, &vv);
	kf_sampler vs = {0}, vs_raw = {0};
	REQUIRE(kf_sampler_add(&vs, &vv, &err) == 0);
	REQUIRE(kf_sampler_add(&vs_raw, &vv_raw, &err) == 0);
	double verr = volume_error(&vs, &f, ora);

	/* sampled irradiance (band 0 normal +Y and the others, RGBA) on both sides of every
	 * shared cell face, 1 mm apart, as the runtime sampler reads it */
	double sj_raw = 0, sj_fixed = 0, irr_max = 0;
	const uint32_t *nc = vr.cells;
	for (uint32_t c = 0; c < vr.cell_count; c++) {
		uint32_t ci[3] = {c % nc[0], c / nc[0] % nc[1], c / nc[0] / nc[1]};
		for (int a = 0; a < 3; a++) {
			if (ci[a] + 1 >= nc[a])
				continue;
			for (int pu = 0; pu <= 6; pu++)
				for (int pv = 0; pv <= 6; pv++) {
					double u[3];
					int a1 = (a + 1) % 3, a2 = (a + 2) % 3;
					u[a] = kp_varres_local(&vr, a, ci[a] + 1); /* the grid: less the inset */
					u[a1] = kp_varres_local(&vr, a1, ci[a1] + pu / 6.0);
					u[a2] = kp_varres_local(&vr, a2, ci[a2] + pv / 6.0);
					kf_vec3 w = kf_mat4_point(&f.box, kf_v3(u[0], u[1], u[2]));
					kf_vec3 dn = kf_v3(a == 0 ? 5e-4 : 0, a == 1 ? 5e-4 : 0, a == 2 ? 5e-4 : 0);
					kf_gi_sample s0, s1, r0, r1;
					kf_sampler_sample(&vs, kf_v3_sub(w, dn), kf_v3(0, 1, 0), 0, NULL, &s0);
					kf_sampler_sample(&vs, kf_v3_add(w, dn), kf_v3(0, 1, 0), 0, NULL, &s1);
					kf_sampler_sample(&vs_raw, kf_v3_sub(w, dn), kf_v3(0, 1, 0), 0, NULL, &r0);
					kf_sampler_sample(&vs_raw, kf_v3_add(w, dn), kf_v3(0, 1, 0), 0, NULL, &r1);
					for (int ch = 0; ch < 3; ch++) {
						sj_fixed = fmax(sj_fixed, fabs(s0.bounce[ch] - s1.bounce[ch]));
						sj_raw = fmax(sj_raw, fabs(r0.bounce[ch] - r1.bounce[ch]));
						irr_max = fmax(irr_max, fabs(s0.bounce[ch]));
					}
					sj_fixed = fmax(sj_fixed, fabs(s0.sky_vis - s1.sky_vis));
					sj_raw = fmax(sj_raw, fabs(r0.sky_vis - r1.sky_vis));
					irr_max = fmax(irr_max, fabs(s0.sky_vis));
				}
		}
	}
	printf("budget %llu bytes, %u probes (oracle %u samples):\n", (unsigned long long)budget, np,
		oo.samples);
	printf("  uniform  %ux%ux%u voxels = %u, %llu bytes: irradiance rel RMS error %.2f%%\n",
		dims[0], dims[1], dims[2], nu, (unsigned long long)nu * bpv, 100 * uerr);
	printf("  variable %ux%ux%u cells (2^3 %u, 3^3 %u, 5^3 %u, 9^3 %u), atlas %ux%ux%u, %llu "
		"bytes, waste %.1f%%: error %.2f%%\n", nc[0], nc[1], nc[2], hist[2], hist[3], hist[5],
		hist[9], vr.atlas.dims[0], vr.atlas.dims[1], vr.atlas.dims[2],
		(unsigned long long)vr.bytes, 100 * kp_atlas_waste(&vr.atlas), 100 * verr);
	printf("  seams: SH max jump %.4g before fixup, %.3g after; sampled irradiance jump %.4g "
		"before, %.4g after (max irradiance %.4g)\n", jump_raw, jump_fixed, sj_raw, sj_fixed,
		irr_max);
	CHECKF(verr < 0.75 * uerr, "variable %.4f vs uniform %.4f", verr, uerr);
	CHECK(jump_fixed < 1e-5 * irr_max + 1e-7);
	/* after the fixup what is left is 8-bit band-1 rounding in two blocks with their own
	 * min/max: below 1% of the largest irradiance; before it, many times that */
	CHECKF(sj_fixed < 0.01 * irr_max, "%.4g", sj_fixed);
	CHECKF(sj_raw > 5 * sj_fixed && sj_raw > 0.02 * irr_max, "raw %.4g fixed %.4g", sj_raw, sj_fixed);
	kf_sampler_free(&us);
	kf_sampler_free(&vs);
	kf_sampler_free(&vs_raw);
	kf_volume_free(&uv);
	kf_volume_free(&vv);
	kf_volume_free(&vv_raw);
	free(upts); free(ush); free(vpts); free(vsh); free(atlas); free(ora);
	kp_varres_free(&vr);
	kp_oracle_case_free(&f.c);
}

/* Irradiance error of the uniform grid (kp_volume_grid's coarsening rule) and of the
 * variable-resolution layout at one budget, both baked with bake_opt. */
static void compare_at(const scene_fixture *f, const float *ora, uint64_t budget, double len_y,
	double *uerr, double *verr, kp_varres *vr_out)
{
	const uint32_t bpv = 20;
	kf_error err = {0};
	uint32_t dims[3];
	for (double vs = 0.25;; vs *= 1.01) {
		double len[3] = {16, len_y, 16};
		uint64_t nv = 1;
		for (int a = 0; a < 3; a++) {
			dims[a] = (uint32_t)ceil(len[a] / vs - 1e-9);
			nv *= dims[a];
		}
		if (nv * bpv <= budget)
			break;
	}
	uint32_t nu = dims[0] * dims[1] * dims[2];
	double *upts = malloc((size_t)nu * 3 * sizeof *upts);
	for (uint32_t o = 0; o < nu; o++) {
		uint32_t i = o % dims[0], j = o / dims[0] % dims[1], l = o / dims[0] / dims[1];
		kf_vec3 w = kf_mat4_point(&f->box, kf_v3(-1 + (2.0 * i + 1) / dims[0],
			-1 + (2.0 * j + 1) / dims[1], -1 + (2.0 * l + 1) / dims[2]));
		upts[o * 3] = w.x; upts[o * 3 + 1] = w.y; upts[o * 3 + 2] = w.z;
	}
	float *ush = malloc((size_t)nu * 16 * sizeof *ush);
	REQUIRE(kp_bake_cpu(&f->c.scene, upts, nu, &bake_opt, ush, NULL, &err) == 0);
	kf_volume uv = {.transform = f->box, .dims = {dims[0], dims[1], dims[2]}};
	REQUIRE(kf_volume_encode(&uv, ush, &err) == 0);
	kf_sampler us = {0};
	REQUIRE(kf_sampler_add(&us, &uv, &err) == 0);
	*uerr = volume_error(&us, f, ora);
	kp_varres vr;
	REQUIRE(kp_varres_plan(&f->c.scene, &f->box, budget, bpv, NULL, &vr, &err) == 0);
	CHECK(vr.bytes <= budget);
	uint64_t nvp;
	double *vpts = kp_varres_points(&vr, &nvp);
	float *vsh = malloc(nvp * 16 * sizeof *vsh), *atlas = malloc(vr.atlas.texels * 16 * sizeof *atlas);
	REQUIRE(kp_bake_cpu(&f->c.scene, vpts, (uint32_t)nvp, &bake_opt, vsh, NULL, &err) == 0);
	kp_varres_scatter(&vr, vsh, atlas);
	kp_seam_fixup(&vr, atlas);
	kf_volume vv = {.transform = f->box};
	REQUIRE(kp_varres_to_volume(&vr, &vv, &err) == 0);
	REQUIRE(kf_volume_encode_blocks(&vv, atlas, &err) == 0);
	kf_sampler vs = {0};
	REQUIRE(kf_sampler_add(&vs, &vv, &err) == 0);
	*verr = volume_error(&vs, f, ora);
	uint32_t hist[10] = {0};
	for (uint32_t c = 0; c < vr.cell_count; c++)
		hist[vr.k[c]]++;
	printf("  %7llu bytes: uniform %ux%ux%u %.2f%%, variable %ux%ux%u cells (2^3 %u, 3^3 %u, 5^3 %u, "
		"9^3 %u, waste %.1f%%) %.2f%%\n", (unsigned long long)budget, dims[0], dims[1], dims[2],
		100 * *uerr, vr.cells[0], vr.cells[1], vr.cells[2], hist[2], hist[3], hist[5], hist[9],
		100 * kp_atlas_waste(&vr.atlas), 100 * *verr);
	if (vr_out)
		*vr_out = vr;
	else
		kp_varres_free(&vr);
	kf_sampler_free(&us); kf_sampler_free(&vs);
	kf_volume_free(&uv); kf_volume_free(&vv);
	free(upts); free(ush); free(vpts); free(vsh); free(atlas);
}

/* Across budgets on a tall volume (the same field under 32 m of air: 3/4 of the cells in
 * open air, the case variable resolution is for), uniform and variable against the oracle,
 * printed, not compared: the comparison is dominated by where the samples fall relative to
 * the hut's walls and the ground, not by the budget. Two probe sets gave 100 KB 1.84% /
 * 0.64% and 0.85 / 0.96, 200 KB 0.79 / 0.61 and 2.20 / 0.93, 300 KB 0.64 / 0.52 and
 * 0.51 / 0.93 (uniform / variable): either side wins by up to 2.4x. What is asserted is the
 * budget. (Those figures are from private blocks for every cell; with the shared base lattice
 * this probe set gives 1.84 / 0.62, 1.51 / 0.62 and 0.64 / 0.66. The comparison is
 * asserted in test_varres_world, on the sample world with 1200 probes.) */
static void test_budgets_tall(void)
{
	scene_fixture f;
	build_scene(&f, 1);
	REQUIRE(!f.c.failed);
	kf_error err = {0};
	uint32_t np = f.c.point_count;
	float *ora = malloc((size_t)np * 16 * sizeof *ora);
	kp_oracle_options oo = {.samples = 1024, .seed = 7};
	REQUIRE(kp_oracle_sh(&f.c.scene, f.c.points, np, &oo, ora, &err) == 0);
	printf("tall volume (16 x 32 x 16 m), %u probes:\n", np);
	static const uint64_t budgets[] = {100000, 200000, 300000};
	for (size_t b = 0; b < sizeof budgets / sizeof budgets[0]; b++) {
		double ue, ve;
		compare_at(&f, ora, budgets[b], 32, &ue, &ve, NULL);
		CHECK(ue > 0 && ve > 0 && ue < 0.1 && ve < 0.1);
	}
	free(ora);
	kp_oracle_case_free(&f.c);
}

/* Work refused up front: a 10 km box at the default cell would cast distance rays from 1023^3
 * cells for hours (before: over 10 minutes, deaf to SIGINT); the limit's message names a cell
 * size that fits, and that size does fit. The distance pass stops when cancelled. */
static void test_limits(void)
{
	kp_bake_scene empty = {0};
	kf_error err = {0};
	kp_varres vr;
	kf_mat4 big = kf_mat4_identity();
	for (int a = 0; a < 3; a++)
		big.m[a * 5] = 5000; /* a 10 km cube */
	kp_varres_options vo = {.cell_size = 4};
	CHECK(kp_varres_plan(&empty, &big, 1u << 30, 8, &vo, &vr, &err) == -1);
	CHECK(err.id == KF_ERR_LIMIT);
	CHECK_CONTAINS(err.msg, "1023 x 1023 x 1023 indirection cells");
	/* 1,100 m at 4 m: 275^3 cells, over 2^24 */
	kf_mat4 box = kf_mat4_identity();
	for (int a = 0; a < 3; a++)
		box.m[a * 5] = 550;
	err = (kf_error){0};
	CHECK(kp_varres_plan(&empty, &box, 1u << 30, 8, &vo, &vr, &err) == -1);
	CHECK(err.id == KF_ERR_LIMIT);
	CHECK_CONTAINS(err.msg, "275 x 275 x 275 indirection cells (20796875)");
	const char *fit = strstr(err.msg, "set indirection_cell to ");
	REQUIRE(fit);
	double x = atof(fit + strlen("set indirection_cell to "));
	uint32_t cells[3];
	double len[3];
	kp_varres_grid(&box, x, cells, len);
	printf("limits: 1100 m box: indirection_cell %g m gives %u^3 cells (limit %u)\n", x, cells[0],
		KP_VARRES_MAX_CELLS);
	CHECK((uint64_t)cells[0] * cells[1] * cells[2] <= KP_VARRES_MAX_CELLS);
	kp_varres_grid(&box, x * 0.97, cells, len);
	CHECK((uint64_t)cells[0] * cells[1] * cells[2] > KP_VARRES_MAX_CELLS); /* and is near the edge */

	/* cancelled before the first row: KF_ERR_CANCELLED, nothing cast */
	volatile sig_atomic_t cancel = 1;
	uint32_t few[3] = {4, 4, 4};
	float dist[64];
	err = (kf_error){0};
	CHECK(kp_varres_distances(NULL, &box, few, 8, 10, dist, &cancel, &err) == -1);
	CHECK(err.id == KF_ERR_CANCELLED);
}

/* Where the samples lie: with the default inset the outer samples are a quarter of the base
 * spacing in from the box's faces and the lattice keeps its spacing inside; with none (inset
 * negative) they lie on the faces, voxel mapping 0. An 8 x 6 x 8 m box (half-widths 4, 3,
 * 4) of 2 x 2 x 2 cells, every cell the same distance: the layout is the base lattice. */
static void test_inset_positions(void)
{
	kf_mat4 t = box_transform(1, 2, 3, 4, 3, 4);
	uint32_t cells[3] = {2, 2, 2};
	float d[8] = {2, 2, 2, 2, 2, 2, 2, 2};
	kf_error err = {0};
	for (int none = 0; none < 2; none++) {
		kp_varres vr;
		kp_varres_options vo = {.base_k = 3, .inset = none ? -1 : 0};
		REQUIRE(kp_varres_allocate(&t, cells, d, 8 * 20 * 200, 20, &vo, &vr, &err) == 0);
		REQUIRE(vr.base_k == 3);
		/* a quarter of the base spacing (half a cell at k = 3) is 1/8 of a cell */
		CHECK(vr.inset == (none ? 0.0f : 0.125f));
		uint64_t np;
		double *p = kp_varres_points(&vr, &np);
		REQUIRE(p);
		const double c[3] = {1, 2, 3}, half[3] = {4, 3, 4};
		double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
		for (uint64_t q = 0; q < np; q++)
			for (int a = 0; a < 3; a++) {
				lo[a] = fmin(lo[a], p[q * 3 + a]);
				hi[a] = fmax(hi[a], p[q * 3 + a]);
			}
		for (int a = 0; a < 3; a++) {
			/* base spacing: a cell (half-width) over k - 1 = 2; the margin a quarter of it */
			double margin = none ? 0 : 0.25 * (half[a] / 2);
			CHECKF(fabs(lo[a] - (c[a] - half[a] + margin)) < 1e-12 &&
				fabs(hi[a] - (c[a] + half[a] - margin)) < 1e-12, "axis %d: %g .. %g", a, lo[a],
				hi[a]);
			/* the grid's cell: (box - 2 margin) / 2 cells */
			CHECK_NEAR(vr.cell_len[a], (2 * half[a] - 2 * margin) / 2, 1e-12);
		}
		kf_volume v = {.transform = t};
		REQUIRE(kp_varres_to_volume(&vr, &v, &err) == 0);
		CHECK(v.inset == vr.inset);
		kf_volume_free(&v);
		free(p);
		kp_varres_free(&vr);
	}
}

/* The inset through a box as artists place them: turned about a tilted axis, scaled unevenly,
 * off the origin, 3 x 2 x 2 cells with every block size: an affine field baked at
 * kp_varres_points is what the runtime sampler returns anywhere in the box, exactly inside
 * the grid and, in the margin, the field at the point moved into the grid in box-local space
 * (the same clamp as a uniform grid's to its outer voxel centres). */
static void test_inset_turned_box(void)
{
	double tr[3] = {-37.25, 4.5, 112.125}, q[4] = {0.31, -0.52, 0.18, 0.78}, sc[3] = {6.2, 3.1, 4.7};
	double qn = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
	for (int i = 0; i < 4; i++)
		q[i] /= qn;
	kf_mat4 t = kf_mat4_trs(tr, q, sc), inv;
	REQUIRE(kf_mat4_inverse_affine(&t, &inv));
	uint32_t cells[3] = {3, 2, 2};
	float d[12];
	for (int c = 0; c < 12; c++)
		d[c] = (float)(0.4 + (c * 5 % 7));
	kp_varres vr;
	kf_error err = {0};
	kp_varres_options vo = {.base_k = 2, .seed_only = true};
	REQUIRE(kp_varres_allocate(&t, cells, d, 12 * 20 * 200, 20, &vo, &vr, &err) == 0);
	REQUIRE(vr.inset == 0.25f);
	uint64_t np;
	double *pts = kp_varres_points(&vr, &np);
	float *shp = malloc(np * 16 * sizeof *shp), *sh = malloc(vr.atlas.texels * 16 * sizeof *sh);
	REQUIRE(pts && shp && sh);
	const double gr[3] = {0.3, -0.45, 0.2};
#define AFFINE(c, x, y, z) (1 + 0.1 * (c) + gr[0] * (x) + gr[1] * (y) + gr[2] * (c % 4) * (z))
	for (uint64_t p = 0; p < np; p++)
		for (int c = 0; c < 16; c++)
			shp[p * 16 + c] = (float)AFFINE(c, pts[p * 3], pts[p * 3 + 1], pts[p * 3 + 2]);
	kp_varres_scatter(&vr, shp, sh);
	kp_seam_fixup(&vr, sh);
	kf_volume v = {.transform = t, .band1 = KF_BAND1_FLOAT, .band0 = KF_BAND0_FLOAT};
	REQUIRE(kp_varres_to_volume(&vr, &v, &err) == 0);
	REQUIRE(kf_volume_encode_blocks(&v, sh, &err) == 0);
	kf_sampler smp = {0};
	REQUIRE(kf_sampler_add(&smp, &v, &err) == 0);
	double worst = 0;
	int margin = 0;
	/* an R3 sequence over the box (not rnd01: the tests after this one draw from it) */
	const double alpha[3] = {0.8191725133961645, 0.6710436067037893, 0.5497004779019703};
	for (int k = 0; k < 600; k++) {
		double u[3];
		for (int a = 0; a < 3; a++)
			u[a] = -1 + 2 * fmod(0.5 + alpha[a] * (k + 1), 1.0);
		kf_vec3 w = kf_mat4_point(&t, kf_v3(u[0], u[1], u[2]));
		kf_gi_sample gs;
		kf_sampler_sample(&smp, w, kf_v3(0, 0, 0), 0, NULL, &gs);
		int out = 0;
		for (int a = 0; a < 3; a++) {
			double g = 1 - 2.0 * vr.inset / cells[a];
			out |= fabs(u[a]) > g;
			u[a] = fmin(fmax(u[a], -g), g);
		}
		margin += out;
		kf_vec3 e = kf_mat4_point(&t, kf_v3(u[0], u[1], u[2]));
		for (int c = 0; c < 16; c++)
			worst = fmax(worst, fabs(gs.sh[c] - AFFINE(c, e.x, e.y, e.z)) / 40);
	}
#undef AFFINE
	CHECKF(worst < 1e-5 && margin > 0, "turned box: relative error %g (%d points in the margin)",
		worst, margin);
	/* and the samples themselves: none on a face, the outer ones a quarter of a base spacing
	 * (a cell at base 2) in, in box-local units 2 x 0.25 / cells */
	double lo[3] = {1, 1, 1}, hi[3] = {-1, -1, -1};
	for (uint64_t p = 0; p < np; p++) {
		kf_vec3 u = kf_mat4_point(&inv, kf_v3(pts[p * 3], pts[p * 3 + 1], pts[p * 3 + 2]));
		double uu[3] = {u.x, u.y, u.z};
		for (int a = 0; a < 3; a++) {
			lo[a] = fmin(lo[a], uu[a]);
			hi[a] = fmax(hi[a], uu[a]);
		}
	}
	for (int a = 0; a < 3; a++)
		CHECKF(fabs(lo[a] + 1 - 0.5 / cells[a]) < 1e-9 && fabs(hi[a] - 1 + 0.5 / cells[a]) < 1e-9,
			"axis %d: local %.12f .. %.12f", a, lo[a], hi[a]);
	kf_sampler_free(&smp);
	free(pts);
	free(shp);
	free(sh);
	kp_varres_free(&vr);
}

int main(void)
{
	test_limits();
	test_inset_positions();
	test_inset_turned_box();
	test_atlas();
	test_allocate();
	seam_synthetic(2, 48 * 20 * 120);
	seam_synthetic(3, 48 * 20 * 120);
	test_bake_vs_uniform();
	test_budgets_tall();
	return test_finish();
}
