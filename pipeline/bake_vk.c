/* bake_vk.c - the Vulkan baker (bake_vk.h): host orchestration of the compute shaders.
 *
 * Stages and where the CPU reference does the same (pipeline/bake_cpu.c):
 *  1. surfels: the host sets every triangle up exactly as pipeline/surfel.c tri_prepare does
 *     (snapped fixed-point vertices, top-left biases, grid bounds); surfel_raster.comp counts
 *     the grid points per triangle, the host turns counts into offsets, the shader writes the
 *     surfels in (triangle, row, column) order: the CPU's order, no atomics involved. A
 *     centroid surfel's footprint is its triangle (pipeline/surfel.c): the host computes its
 *     corners and half size in double as the CPU does (B_CORNER, bake_common.glsl in_tri).
 *  2. direct light: the host builds pipeline/bvh.c's BVH (acceleration structure build is
 *     host work on GPUs too), direct.comp traces the shadow rays.
 *  3. per direction: project.comp (texel + histogram), scan.comp, scatter.comp, sort.comp,
 *     then link_surfels.comp or link_points.comp, then the gathers. Surfel links of every
 *     direction are kept across bounce passes when they fit the buffer range and budget (as
 *     on the CPU), else rebuilt each pass; the bytes are the same either way.
 *  4. points are resolved in chunks that fit the device's buffer range.
 * One submission per direction (or per 16 cached directions) keeps each submit short. */
#include "bake_vk.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bake_cpu.h"
#include "bake_threads.h"
#include "bvh.h"
#include "lists.h"
#include "sh.h"

#include "spv_direct.h"
#include "spv_gather_points.h"
#include "spv_gather_surfels.h"
#include "spv_link_points.h"
#include "spv_link_surfels.h"
#include "spv_outgoing.h"
#include "spv_project.h"
#include "spv_scan.h"
#include "spv_scatter.h"
#include "spv_sort.h"
#include "spv_surfel_raster.h"

enum { CACHED_GATHER = 16, SUBPIX = 256 };
static const uint64_t LINK_BUDGET = 512ull << 20;

/* Pipelines, in shader order. */
enum { P_RASTER, P_DIRECT, P_OUTGOING, P_PROJECT, P_SCAN, P_SCATTER, P_SORT, P_LINK_S, P_LINK_P,
	P_GATHER_S, P_GATHER_P, P_COUNT };

/* Bindings: shaders/bake_common.glsl. */
enum { B_TRI_I, B_TRI_F, B_MATS, B_TEXELS, B_ITEMS, B_SPOS, B_SNRM, B_SALB, B_SEMI,
	B_EDIRECT, B_LOUT, B_EGATHER, B_BVH_NODES, B_BVH_TRIS, B_LIGHTS, B_DIRS, B_START, B_CURSOR,
	B_SLIST, B_KEYS, B_SLINKS, B_PLINKS, B_POINTS, B_SHACC, B_KEYTMP, B_ETEX, B_REACH, B_CORNER, B_COUNT };

/* Raster items: runs of at most ITEM_COLS leaf columns of one grid row of one level
 * (surfel_raster.comp); triangle records of REC_I int64 and REC_F floats. */
enum { ITEM_COLS = 1024, ITEM_WORDS = 8, CENTROID_LEVEL = 0xffffffffu, REC_I = 24, REC_F = 52 };
/* Globals in the texel start buffer after the texels (bake_common.glsl G_*). */
enum { G_TOTAL = 0, G_AUX = 4 };
/* A footprint box of more texels than this is counted and scattered a row per invocation
 * (bake_common.glsl box_is_big). */
enum { BIG_BOX = 4096 };

/* Mirrors the push constant block of shaders/bake_common.glsl: 128 bytes, what every device
 * has. */
typedef struct push {
	float d[4], u[4], v[4];
	uint32_t w, h, n, slot;
	uint32_t S, P, d0, dcount;
	uint32_t mode, gx, lights, glob;
	float plane_eps, weight, offset, slack;
	uint32_t cap, pad0, pad1, pad2;
} push;
_Static_assert(sizeof(push) == 128, "push constants are 128 bytes");

typedef struct vkb {
	kp_vk vk;
	VkDescriptorSetLayout dsl;
	VkPipelineLayout layout;
	VkDescriptorPool pool;
	VkDescriptorSet set;
	VkPipeline pipe[P_COUNT];
	kp_vk_buffer buf[B_COUNT];
	const kp_bake_options *opt;
	uint32_t S, P;             /* surfels, points of the current chunk */
	uint32_t rays;
	double *dirs;
	kf_aabb bounds;
	double texel;
	float plane_eps, weight, slack;
	uint64_t max_texels;
	uint32_t glob;             /* index of the globals in the texel start buffer */
	uint32_t cap;              /* list entry capacity */
	uint32_t big_rows;         /* row items of the surfels whose box can be big (B_ITEMS) */
	float *area;               /* per surfel, for the bounce tail */
	float *lprev[2];           /* outgoing radiance after the previous two passes */
} vkb;

static void progress(const vkb *b, const char *stage, uint64_t done, uint64_t total)
{
	if (b->opt->progress)
		b->opt->progress(b->opt->progress_user, stage, done, total);
}

static bool is_cancelled(const vkb *b)
{
	return b->opt->cancel && *b->opt->cancel;
}

/* (Re)creates binding i with size bytes and points the descriptor set at it. */
static int ensure(vkb *b, int i, uint64_t size, const char *what, kf_error *err)
{
	kp_vk_buffer_destroy(&b->vk, &b->buf[i]);
	if (kp_vk_buffer_create(&b->vk, size, what, &b->buf[i], err))
		return -1;
	VkDescriptorBufferInfo bi = { .buffer = b->buf[i].buf, .offset = 0, .range = VK_WHOLE_SIZE };
	VkWriteDescriptorSet w = {
		.sType = VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET,
		.dstSet = b->set,
		.dstBinding = (uint32_t)i,
		.descriptorCount = 1,
		.descriptorType = VK_DESCRIPTOR_TYPE_STORAGE_BUFFER,
		.pBufferInfo = &bi,
	};
	vkUpdateDescriptorSets(b->vk.dev, 1, &w, 0, NULL);
	return 0;
}

/* Records one dispatch of `items` invocations and a barrier after it. */
static void dispatch(vkb *b, int pipe, push *pc, uint64_t items)
{
	if (items == 0)
		return;
	pc->n = (uint32_t)items;
	pc->gx = kp_vk_groups_x(&b->vk, items);
	vkCmdBindPipeline(b->vk.cmd, VK_PIPELINE_BIND_POINT_COMPUTE, b->pipe[pipe]);
	vkCmdBindDescriptorSets(b->vk.cmd, VK_PIPELINE_BIND_POINT_COMPUTE, b->layout, 0, 1, &b->set, 0, NULL);
	vkCmdPushConstants(b->vk.cmd, b->layout, VK_SHADER_STAGE_COMPUTE_BIT, 0, sizeof *pc, pc);
	kp_vk_dispatch(&b->vk, items);
	kp_vk_barrier(&b->vk);
}

static void fill_zero(vkb *b, int i, VkDeviceSize bytes)
{
	vkCmdFillBuffer(b->vk.cmd, b->buf[i].buf, 0, bytes ? (bytes + 3) & ~(VkDeviceSize)3 : VK_WHOLE_SIZE, 0);
	kp_vk_barrier(&b->vk);
}

static int setup(vkb *b, kp_vk_config *cfg, kf_error *err)
{
	if (kp_vk_open(&b->vk, cfg, err))
		return -1;
	VkDescriptorSetLayoutBinding bind[B_COUNT];
	for (int i = 0; i < B_COUNT; i++)
		bind[i] = (VkDescriptorSetLayoutBinding){
			.binding = (uint32_t)i,
			.descriptorType = VK_DESCRIPTOR_TYPE_STORAGE_BUFFER,
			.descriptorCount = 1,
			.stageFlags = VK_SHADER_STAGE_COMPUTE_BIT,
		};
	VkDescriptorSetLayoutCreateInfo li = {
		.sType = VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO,
		.bindingCount = B_COUNT,
		.pBindings = bind,
	};
	VkPushConstantRange pr = { .stageFlags = VK_SHADER_STAGE_COMPUTE_BIT, .size = sizeof(push) };
	VkDescriptorPoolSize ps = { .type = VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, .descriptorCount = B_COUNT };
	VkDescriptorPoolCreateInfo pi = {
		.sType = VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO,
		.maxSets = 1,
		.poolSizeCount = 1,
		.pPoolSizes = &ps,
	};
	VkResult r = vkCreateDescriptorSetLayout(b->vk.dev, &li, NULL, &b->dsl);
	if (r == VK_SUCCESS) {
		VkPipelineLayoutCreateInfo pli = {
			.sType = VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO,
			.setLayoutCount = 1,
			.pSetLayouts = &b->dsl,
			.pushConstantRangeCount = 1,
			.pPushConstantRanges = &pr,
		};
		r = vkCreatePipelineLayout(b->vk.dev, &pli, NULL, &b->layout);
	}
	if (r == VK_SUCCESS)
		r = vkCreateDescriptorPool(b->vk.dev, &pi, NULL, &b->pool);
	if (r == VK_SUCCESS) {
		VkDescriptorSetAllocateInfo ai = {
			.sType = VK_STRUCTURE_TYPE_DESCRIPTOR_SET_ALLOCATE_INFO,
			.descriptorPool = b->pool,
			.descriptorSetCount = 1,
			.pSetLayouts = &b->dsl,
		};
		r = vkAllocateDescriptorSets(b->vk.dev, &ai, &b->set);
	}
	if (r != VK_SUCCESS)
		return kf_fail(err, KF_ERR_DEVICE, "Vulkan: descriptor or pipeline layout creation failed (VkResult %d)", (int)r);
	static const struct { const uint32_t *code; size_t size; } spv[P_COUNT] = {
		{ kp_spv_surfel_raster, sizeof kp_spv_surfel_raster },
		{ kp_spv_direct, sizeof kp_spv_direct },
		{ kp_spv_outgoing, sizeof kp_spv_outgoing },
		{ kp_spv_project, sizeof kp_spv_project },
		{ kp_spv_scan, sizeof kp_spv_scan },
		{ kp_spv_scatter, sizeof kp_spv_scatter },
		{ kp_spv_sort, sizeof kp_spv_sort },
		{ kp_spv_link_surfels, sizeof kp_spv_link_surfels },
		{ kp_spv_link_points, sizeof kp_spv_link_points },
		{ kp_spv_gather_surfels, sizeof kp_spv_gather_surfels },
		{ kp_spv_gather_points, sizeof kp_spv_gather_points },
	};
	for (int p = 0; p < P_COUNT; p++)
		if (kp_vk_pipeline(&b->vk, spv[p].code, spv[p].size, b->layout, &b->pipe[p], err))
			return -1;
	/* every binding holds a buffer from the start, so any shader may run */
	for (int i = 0; i < B_COUNT; i++)
		if (ensure(b, i, 16, "placeholder", err))
			return -1;
	return 0;
}

static void teardown(vkb *b)
{
	if (b->vk.dev) {
		vkDeviceWaitIdle(b->vk.dev);
		for (int i = 0; i < B_COUNT; i++)
			kp_vk_buffer_destroy(&b->vk, &b->buf[i]);
		for (int p = 0; p < P_COUNT; p++)
			if (b->pipe[p])
				vkDestroyPipeline(b->vk.dev, b->pipe[p], NULL);
		if (b->pool)
			vkDestroyDescriptorPool(b->vk.dev, b->pool, NULL);
		if (b->layout)
			vkDestroyPipelineLayout(b->vk.dev, b->layout, NULL);
		if (b->dsl)
			vkDestroyDescriptorSetLayout(b->vk.dev, b->dsl, NULL);
	}
	kp_vk_close(&b->vk);
	free(b->dirs);
	free(b->area);
	free(b->lprev[0]);
	free(b->lprev[1]);
}

/* ---- 1. surfels ---- */

static int64_t floor_div(int64_t a, int64_t c)
{
	int64_t q = a / c;
	return (a % c != 0 && ((a < 0) != (c < 0))) ? q - 1 : q;
}

static int64_t dbits(double d)
{
	int64_t i;
	memcpy(&i, &d, sizeof i);
	return i;
}

/* Triangle t's shader records from the CPU's own setup (pipeline/surfel.c kp_tri_prepare, so
 * both visit the same grid points): I[24] = x[3], y[3], bias[3], -, -, -, -, area2, packed
 * (vi | two_sided << 6 | valid << 7 | axis << 8), material, bits of the double 1 / area2;
 * F[52] = p[9], ng[3], uv[6], colour[12], the old centroid square's half size (unused: a
 * centroid surfel's footprint is its triangle, centroid_corners) and area, then per level L the
 * cell area (32 + L) and footprint half size (41 + L) as pipeline/surfel.c computes them. */
static void tri_record(const kp_bake_scene *scene, const kp_bake_tri *t, double spacing,
	kp_tri_setup *s, int64_t *I, float *F)
{
	memset(I, 0, REC_I * sizeof *I);
	memset(F, 0, REC_F * sizeof *F);
	kp_tri_prepare(scene, t, spacing, s);
	for (int k = 0; k < 3; k++) {
		I[k] = s->x[k];
		I[3 + k] = s->y[k];
		I[6 + k] = s->bias[k];
	}
	I[13] = s->area2;
	int dom = 3 - s->ax - s->ay;
	I[14] = s->vi[0] | s->vi[1] << 2 | s->vi[2] << 4 | (s->two_sided ? 64 : 0) |
		(s->area > 0 ? 128 : 0) | dom << 8;
	I[15] = t->material;
	I[16] = dbits(s->area2 > 0 ? 1.0 / (double)s->area2 : 0.0);
	for (int v = 0; v < 3; v++)
		for (int k = 0; k < 3; k++)
			F[v * 3 + k] = t->p[v][k];
	for (int k = 0; k < 3; k++)
		F[9 + k] = (float)s->ng[k];
	for (int v = 0; v < 3; v++) {
		F[12 + v * 2] = t->uv[v][0];
		F[13 + v * 2] = t->uv[v][1];
		for (int k = 0; k < 4; k++)
			F[18 + v * 4 + k] = t->color[v][k];
	}
	double dmax = fmax(fabs(s->ng[0]), fmax(fabs(s->ng[1]), fabs(s->ng[2])));
	F[30] = (float)(0.5 * sqrt(s->area * dmax));
	F[31] = (float)s->area;
	for (int L = 0; L <= KP_SURFEL_MAX_LOD; L++) {
		F[32 + L] = (float)(spacing * spacing * (double)((int64_t)1 << (2 * L)) / dmax);
		F[41 + L] = (float)(0.5 * spacing * (double)(1 << L));
	}
}

/* Where far surfels are kept and how coarse (pipeline/surfel.c's lod). */
typedef struct far_cells {
	kf_aabb region, keep;
	double far_ratio, spacing;
	int ax, ay;
} far_cells;

static bool fc_far(const far_cells *fc, int L, int64_t ix, int64_t iy)
{
	return kp_surfel_cell_lod(&fc->region, fc->far_ratio, fc->ax, fc->ay, fc->spacing, L, ix, iy) >= L;
}

static bool fc_leaf(const far_cells *fc, int L, int64_t ix, int64_t iy)
{
	return kp_surfel_cell_is_leaf(&fc->region, fc->far_ratio, fc->ax, fc->ay, fc->spacing, L, ix, iy);
}

/* The leaf cells of row iy of level L within columns [c0, c1], as at most two runs in column
 * order; returns how many. By the CPU's own test (kp_surfel_cell_is_leaf), at O(log) calls
 * per row instead of one per cell: a cell's distance from the region is quasi-convex along a
 * row (max(0, lo - x1, x0 - hi) of monotone float terms), smallest at the column holding the
 * region's centre, so "coarse enough" (far) is false on one interval and "no ancestor coarse
 * enough" true on one interval, and each side of that column is a pair of binary searches. */
static int leaf_runs(const far_cells *fc, int L, int64_t iy, int64_t c0, int64_t c1, int64_t run[2][2])
{
	if (c0 > c1)
		return 0;
	if (L > 0 && !fc_far(fc, L, c0, iy) && !fc_far(fc, L, c1, iy))
		return 0; /* near at both ends: near all along (quasi-convex) */
	if (L == 0 && fc_leaf(fc, 0, c0, iy) && fc_leaf(fc, 0, c1, iy)) {
		run[0][0] = c0; /* the leaf set is one interval */
		run[0][1] = c1;
		return 1;
	}
	const double *rl = &fc->region.lo.x, *rh = &fc->region.hi.x;
	double size = fc->spacing * (double)(1 << L);
	int64_t m = (int64_t)floor(0.5 * (rl[fc->ax] + rh[fc->ax]) / size);
	int nr = 0;
	int64_t lo = c0, hi = c1 < m - 1 ? c1 : m - 1;
	if (lo <= hi && fc_far(fc, L, lo, iy)) {
		/* left of the centre: far on [lo, a], then a leaf from the first ancestor-free cell */
		int64_t l = lo, h = hi;
		while (l < h) {
			int64_t mid = l + (h - l + 1) / 2;
			if (fc_far(fc, L, mid, iy)) l = mid; else h = mid - 1;
		}
		int64_t a = l;
		if (fc_leaf(fc, L, a, iy)) {
			l = lo;
			h = a;
			while (l < h) {
				int64_t mid = l + (h - l) / 2;
				if (fc_leaf(fc, L, mid, iy)) h = mid; else l = mid + 1;
			}
			run[nr][0] = l;
			run[nr++][1] = a;
		}
	}
	lo = c0 > m ? c0 : m;
	hi = c1;
	if (lo <= hi && fc_far(fc, L, hi, iy)) {
		int64_t l = lo, h = hi;
		while (l < h) {
			int64_t mid = l + (h - l) / 2;
			if (fc_far(fc, L, mid, iy)) h = mid; else l = mid + 1;
		}
		int64_t a = l;
		if (fc_leaf(fc, L, a, iy)) {
			l = a;
			h = hi;
			while (l < h) {
				int64_t mid = l + (h - l + 1) / 2;
				if (fc_leaf(fc, L, mid, iy)) l = mid; else h = mid - 1;
			}
			run[nr][0] = a;
			run[nr++][1] = l;
		}
	}
	return nr;
}

static uint32_t fbits(float f)
{
	uint32_t u;
	memcpy(&u, &f, sizeof u);
	return u;
}

/* Materials (16 uints each) and their textures, deduplicated by image, behind the sRGB LUT
 * in one texel buffer. */
static int upload_materials(vkb *b, const kp_bake_scene *scene, kf_error *err)
{
	uint32_t M = scene->material_count;
	const kf_image **seen = calloc((size_t)M * 2 + 1, sizeof *seen);
	uint64_t *where = calloc((size_t)M * 2 + 1, sizeof *where);
	uint32_t nseen = 0;
	uint64_t words = 256;
	if (!seen || !where) {
		free(seen);
		free(where);
		return kf_fail(err, KF_ERR_LIMIT, "out of memory for %u materials", M);
	}
	for (uint32_t m = 0; m < M; m++) {
		const kf_image *im[2] = { scene->materials[m].base_texture, scene->materials[m].emissive_texture };
		for (int k = 0; k < 2; k++) {
			if (!im[k] || !im[k]->rgba || !im[k]->width || !im[k]->height)
				continue;
			uint32_t s = 0;
			while (s < nseen && seen[s] != im[k])
				s++;
			if (s == nseen) {
				seen[nseen] = im[k];
				where[nseen++] = words;
				words += (uint64_t)im[k]->width * im[k]->height;
			}
		}
	}
	int rc = ensure(b, B_MATS, (uint64_t)M * 64, "materials", err);
	if (rc == 0)
		rc = ensure(b, B_TEXELS, words * 4, "material textures", err);
	if (rc == 0) {
		uint32_t *tx = b->buf[B_TEXELS].map, *mt = b->buf[B_MATS].map;
		for (int i = 0; i < 256; i++) {
			double c = i / 255.0;
			tx[i] = fbits((float)(c <= 0.04045 ? c / 12.92 : pow((c + 0.055) / 1.055, 2.4)));
		}
		for (uint32_t s = 0; s < nseen; s++)
			memcpy(tx + where[s], seen[s]->rgba, (size_t)seen[s]->width * seen[s]->height * 4);
		for (uint32_t m = 0; m < M; m++) {
			const kp_bake_material *ma = &scene->materials[m];
			uint32_t *o = mt + m * 16;
			for (int k = 0; k < 4; k++)
				o[k] = fbits(ma->base_color[k]);
			for (int k = 0; k < 3; k++)
				o[4 + k] = fbits(ma->emissive[k]);
			const kf_image *im[2] = { ma->base_texture, ma->emissive_texture };
			for (int k = 0; k < 2; k++) {
				o[8 + k * 3] = 0xffffffffu;
				for (uint32_t s = 0; s < nseen; s++)
					if (seen[s] == im[k]) {
						o[8 + k * 3] = (uint32_t)where[s];
						o[9 + k * 3] = im[k]->width;
						o[10 + k * 3] = im[k]->height;
					}
			}
		}
	}
	free(seen);
	free(where);
	return rc;
}

/* Appends the items of the runs of one row (at most ITEM_COLS columns each); counts only
 * when items is NULL. */
static uint64_t row_items(uint32_t *items, uint64_t k, uint32_t t, int L, int64_t iy,
	const int64_t run[][2], int nr)
{
	for (int r = 0; r < nr; r++)
		for (int64_t c = run[r][0]; c <= run[r][1]; c += ITEM_COLS, k++)
			if (items) {
				uint32_t *o = items + k * ITEM_WORDS;
				memset(o, 0, ITEM_WORDS * sizeof *o);
				o[0] = t;
				o[1] = (uint32_t)L;
				o[2] = (uint32_t)(int32_t)iy;
				o[3] = (uint32_t)(int32_t)c;
				o[4] = (uint32_t)(int32_t)(c + ITEM_COLS - 1 < run[r][1] ? c + ITEM_COLS - 1 : run[r][1]);
			}
	return k;
}

/* The raster items of triangle t from index k (pipeline/surfel.c tri_raster's loops: level,
 * row, column); returns the next index. Counts only when items is NULL. */
static uint64_t tri_items(const kp_tri_setup *s, far_cells *fc, int top, uint32_t t,
	uint32_t *items, uint64_t k)
{
	if (!(s->area > 0) || !(s->area2 > 0))
		return k;
	fc->ax = s->ax;
	fc->ay = s->ay;
	int64_t minx = s->x[0], maxx = s->x[0], miny = s->y[0], maxy = s->y[0];
	for (int v = 1; v < 3; v++) {
		minx = s->x[v] < minx ? s->x[v] : minx;
		maxx = s->x[v] > maxx ? s->x[v] : maxx;
		miny = s->y[v] < miny ? s->y[v] : miny;
		maxy = s->y[v] > maxy ? s->y[v] : maxy;
	}
	for (int L = 0; L <= top; L++) {
		int64_t step = (int64_t)SUBPIX << L;
		int64_t ix0 = -floor_div(-(minx - step / 2), step), ix1 = floor_div(maxx - step / 2, step);
		int64_t iy0 = -floor_div(-(miny - step / 2), step), iy1 = floor_div(maxy - step / 2, step);
		for (int64_t iy = iy0; iy <= iy1; iy++) {
			int64_t run[2][2];
			int nr = leaf_runs(fc, L, iy, ix0, ix1, run);
			k = row_items(items, k, t, L, iy, run, nr);
		}
	}
	return k;
}

/* The triangle footprints of the ncent centroid items (pipeline/surfel.c tri_raster, the
 * inside == 0 branch, in the same double arithmetic): B_CORNER holds 8 floats per surfel, the
 * triangle's corners in the sampling plane's axes (ax, ay: (dom + 1) % 3, (dom + 2) % 3)
 * relative to the surfel's float position, then 1 (a triangle footprint; 0 for a grid
 * surfel's square) and 0; the footprint bound, the largest |corner coordinate| * (1 + 1e-6),
 * goes to the item's word 6 as float bits (surfel_raster.comp writes it as the half size). */
static void centroid_corners(vkb *b, const kp_bake_scene *scene, const kp_tri_setup *setup,
	uint32_t *items, uint64_t ncent)
{
	float *cn = b->buf[B_CORNER].map;
	memset(cn, 0, (size_t)b->S * 32);
	for (uint64_t c = 0; c < ncent; c++) {
		uint32_t *o = items + c * ITEM_WORDS;
		uint32_t t = o[0];
		const kp_bake_tri *tr = &scene->tris[t];
		const kp_tri_setup *s = &setup[t];
		double q[3];
		for (int k = 0; k < 3; k++)
			q[k] = (tr->p[0][k] + (double)tr->p[1][k] + tr->p[2][k]) / 3.0;
		float cr[8] = { 0 };
		double h = kp_surfel_tri_corners(tr, s->ax, s->ay, q, cr);
		cr[6] = 1.0f;
		uint32_t sides = s->two_sided ? 2 : 1;
		for (uint32_t sd = 0; sd < sides; sd++)
			memcpy(cn + ((size_t)o[5] + sd) * 8, cr, sizeof cr);
		o[6] = fbits((float)(h * (1 + 1e-6)));
	}
}

static int surfelize(vkb *b, const kp_bake_scene *scene, double spacing, double far_ratio,
	double far_extent, kf_error *err)
{
	uint32_t T = scene->tri_count;
	if (kp_surfel_check_scene(scene, spacing, err))
		return -1;
	/* pipeline/surfel.c kp_surfelize_far: keep the region grown by far_extent */
	far_cells fc = { .region = scene->region, .keep = scene->region, .far_ratio = far_ratio,
		.spacing = spacing };
	if (far_extent > 0) {
		fc.keep.lo = kf_v3_sub(fc.keep.lo, kf_v3(far_extent, far_extent, far_extent));
		fc.keep.hi = kf_v3_add(fc.keep.hi, kf_v3(far_extent, far_extent, far_extent));
	}
	int top = far_ratio > 0 ? KP_SURFEL_MAX_LOD : 0;
	if (ensure(b, B_TRI_I, (uint64_t)T * REC_I * 8 + 48, "triangle setup", err) ||
		ensure(b, B_TRI_F, (uint64_t)T * REC_F * 4, "triangle attributes", err) ||
		upload_materials(b, scene, err))
		return -1;
	int64_t *I = b->buf[B_TRI_I].map;
	float *F = b->buf[B_TRI_F].map;
	kp_tri_setup *setup = malloc(sizeof *setup * (T ? T : 1));
	if (!setup)
		return kf_fail(err, KF_ERR_LIMIT, "out of memory for %u triangles", T);
	uint64_t nitems = 0;
	for (uint32_t t = 0; t < T; t++) {
		tri_record(scene, &scene->tris[t], spacing, &setup[t], I + (size_t)t * REC_I, F + (size_t)t * REC_F);
		nitems = tri_items(&setup[t], &fc, top, t, NULL, nitems);
	}
	/* the keep box after the records, as doubles (surfel_raster.comp in_keep) */
	const double *kl = &fc.keep.lo.x, *kh = &fc.keep.hi.x;
	for (int c = 0; c < 3; c++) {
		I[(size_t)T * REC_I + c] = dbits(kl[c]);
		I[(size_t)T * REC_I + 3 + c] = dbits(kh[c]);
	}
	/* row items, then room for one centroid item per triangle */
	uint64_t cap_items = nitems + T;
	int rc = 0;
	if (cap_items > UINT32_MAX / ITEM_WORDS)
		rc = kf_fail(err, KF_ERR_LIMIT, "%llu raster items: too many", (unsigned long long)cap_items);
	if (rc == 0)
		rc = ensure(b, B_ITEMS, cap_items * ITEM_WORDS * 4, "raster items", err);
	if (rc) {
		free(setup);
		return -1;
	}
	uint32_t *items = b->buf[B_ITEMS].map;
	for (uint32_t t = 0, k = 0; t < T; t++)
		k = (uint32_t)tri_items(&setup[t], &fc, top, t, items, k);
	push pc = { .mode = 0, .w = T };
	if (kp_vk_begin(&b->vk, err) == 0) {
		dispatch(b, P_RASTER, &pc, nitems);
		rc = kp_vk_submit_wait(&b->vk, err);
	} else {
		rc = -1;
	}
	/* offsets in (triangle, level, row, column) order; a triangle that held no grid point
	 * gets one centroid surfel if its centroid is in the keep box (tested in double, as the
	 * CPU does) */
	uint64_t total = 0, ncent = 0, k = 0;
	for (uint32_t t = 0; t < T && rc == 0; t++) {
		if (!(setup[t].area > 0))
			continue;
		uint64_t inside = 0;
		while (k < nitems && items[k * ITEM_WORDS] == t) {
			uint32_t *o = items + k * ITEM_WORDS;
			inside += o[6];
			uint32_t c = o[5];
			o[5] = (uint32_t)total;
			total += c;
			k++;
		}
		if (inside == 0) {
			const kp_bake_tri *tr = &scene->tris[t];
			double q[3];
			for (int c = 0; c < 3; c++)
				q[c] = (tr->p[0][c] + (double)tr->p[1][c] + tr->p[2][c]) / 3.0;
			if (q[0] >= kl[0] && q[0] <= kh[0] && q[1] >= kl[1] && q[1] <= kh[1] &&
				q[2] >= kl[2] && q[2] <= kh[2]) {
				uint32_t *o = items + (nitems + ncent++) * ITEM_WORDS;
				memset(o, 0, ITEM_WORDS * sizeof *o);
				o[0] = t;
				o[1] = CENTROID_LEVEL;
				o[5] = (uint32_t)total;
				total += setup[t].two_sided ? 2 : 1;
			}
		}
		if (total >= (1ull << 31))
			rc = kf_fail(err, KF_ERR_LIMIT, "%llu surfels at %g m spacing: more than 2^31",
				(unsigned long long)total, spacing);
	}
	if (rc) {
		free(setup);
		return -1;
	}
	b->S = (uint32_t)total;
	uint64_t S = total;
	static const struct { int b; const char *what; } per16[] = {
		{ B_SPOS, "surfel positions" }, { B_SNRM, "surfel normals" }, { B_SALB, "surfel albedo" },
		{ B_SEMI, "surfel emission" }, { B_EDIRECT, "surfel direct light" },
		{ B_LOUT, "surfel outgoing radiance" }, { B_EGATHER, "surfel gathered light" },
	};
	for (size_t q = 0; q < sizeof per16 / sizeof per16[0]; q++)
		if (ensure(b, per16[q].b, S * 16, per16[q].what, err)) {
			free(setup);
			return -1;
		}
	if (ensure(b, B_SLIST, S * 32, "surfel list records", err) ||
		ensure(b, B_CORNER, S * 32, "surfel triangle footprints", err)) {
		free(setup);
		return -1;
	}
	centroid_corners(b, scene, setup, items + nitems * ITEM_WORDS, ncent);
	free(setup);
	pc.mode = 1;
	if (kp_vk_begin(&b->vk, err))
		return -1;
	dispatch(b, P_RASTER, &pc, nitems + ncent);
	if (kp_vk_submit_wait(&b->vk, err))
		return -1;
	b->area = malloc(sizeof(float) * (S ? S : 1));
	if (!b->area)
		return kf_fail(err, KF_ERR_LIMIT, "out of memory for %llu surfels", (unsigned long long)S);
	const float *nrm = b->buf[B_SNRM].map;
	for (uint64_t i = 0; i < S; i++)
		b->area[i] = nrm[i * 4 + 3];
	return 0;
}

/* ---- 2. direct light ---- */

static int direct(vkb *b, const kp_bake_scene *scene, double shadow_offset, kf_error *err)
{
	if (scene->light_count == 0 || b->S == 0)
		return 0;
	kp_bvh bvh;
	if (kp_bvh_build(scene->tris, scene->tri_count, &bvh, err))
		return -1;
	int rc = ensure(b, B_BVH_NODES, (uint64_t)bvh.node_count * 32, "BVH nodes", err);
	if (rc == 0)
		rc = ensure(b, B_BVH_TRIS, (uint64_t)bvh.tri_count * 36, "BVH triangles", err);
	if (rc == 0)
		rc = ensure(b, B_LIGHTS, (uint64_t)scene->light_count * 64, "lights", err);
	if (rc == 0) {
		/* kp_bvh_node is 6 floats and 2 uint32: the shader's 8 words */
		memcpy(b->buf[B_BVH_NODES].map, bvh.nodes, (size_t)bvh.node_count * sizeof *bvh.nodes);
		memcpy(b->buf[B_BVH_TRIS].map, bvh.tri, (size_t)bvh.tri_count * 36);
		float *L = b->buf[B_LIGHTS].map;
		for (uint32_t i = 0; i < scene->light_count; i++) {
			const kp_bake_light *l = &scene->lights[i];
			float *o = L + i * 16;
			o[0] = l->type == KF_LIGHT_DIRECTIONAL ? 0.0f : l->type == KF_LIGHT_POINT ? 1.0f : 2.0f;
			for (int k = 0; k < 3; k++) {
				o[1 + k] = (float)l->position[k];
				o[4 + k] = (float)l->direction[k];
				o[7 + k] = l->color[k];
			}
			o[10] = l->intensity;
			o[11] = l->range;
			o[12] = l->cos_inner;
			o[13] = l->cos_outer;
		}
		push pc = { .w = bvh.node_count, .lights = scene->light_count, .offset = (float)shadow_offset };
		rc = kp_vk_begin(&b->vk, err);
		if (rc == 0) {
			dispatch(b, P_DIRECT, &pc, b->S);
			rc = kp_vk_submit_wait(&b->vk, err);
		}
	}
	kp_bvh_free(&bvh);
	return rc;
}

/* ---- 3. lists ---- */

static void grid_push(const vkb *b, uint32_t d, push *pc)
{
	kp_list_grid g;
	kp_list_grid_init(&g, b->dirs + (size_t)d * 3, &b->bounds, b->texel, b->opt->seed, d);
	for (int k = 0; k < 3; k++) {
		pc->d[k] = (float)g.d[k];
		pc->u[k] = (float)g.u[k];
		pc->v[k] = (float)g.v[k];
	}
	pc->d[3] = (float)g.texel;
	pc->u[3] = (float)g.u0;
	pc->v[3] = (float)g.v0;
	pc->w = g.w;
	pc->h = g.h;
	pc->S = b->S;
	pc->P = b->P;
	pc->plane_eps = b->plane_eps;
	pc->weight = b->weight;
	pc->slack = b->slack;
	pc->glob = b->glob;
	pc->cap = b->cap;
}

/* The row items (surfel, row) of every surfel whose footprint box can exceed BIG_BOX texels
 * in some direction, into B_ITEMS (the raster items are spent). A footprint's half-edges are
 * at most half * sqrt(2) long (lifted from the sampling plane at under 45 degrees), so its
 * box spans at most 2 (2 sqrt(2) half + slack) / texel + 2 texels either way; the shaders
 * decide bigness from the actual box (box_is_big), this only has to cover every row. A
 * triangle footprint's lifted corners lie within sqrt(6) half of the centre: covered too. */
static int big_boxes(vkb *b, kf_error *err)
{
	const float *sp = b->buf[B_SPOS].map;
	uint64_t rows = 0;
	for (int fill = 0; fill < 2; fill++) {
		uint32_t *items = fill ? b->buf[B_ITEMS].map : NULL;
		uint64_t k = 0;
		for (uint32_t i = 0; i < b->S; i++) {
			double span = 2.0 * (2.0 * sqrt(2.0) * sp[(size_t)i * 4 + 3] * (1 + 1e-3) + b->slack) / b->texel + 3;
			if (span * span <= BIG_BOX)
				continue;
			for (uint32_t r = 0; r < (uint32_t)span; r++, k++)
				if (items) {
					items[k * 2] = i;
					items[k * 2 + 1] = r;
				}
		}
		rows = k;
		if (!fill) {
			if (rows > UINT32_MAX / 2)
				return kf_fail(err, KF_ERR_LIMIT, "%llu footprint rows of far surfels: too many",
					(unsigned long long)rows);
			if (ensure(b, B_ITEMS, rows * 8, "far surfel footprint rows", err))
				return -1;
		}
	}
	b->big_rows = (uint32_t)rows;
	return 0;
}

/* Sizes the list entry buffers for cap entries. */
static int lists_alloc(vkb *b, uint64_t cap, kf_error *err)
{
	if (cap > UINT32_MAX)
		return kf_fail(err, KF_ERR_LIMIT, "%llu list entries in one direction: more than 2^32",
			(unsigned long long)cap);
	b->cap = (uint32_t)cap;
	if (ensure(b, B_KEYS, cap * 8, "list entries", err) ||
		ensure(b, B_KEYTMP, cap * 8, "unsorted list entries", err) ||
		ensure(b, B_ETEX, cap * 4, "list entry texels", err))
		return -1;
	return 0;
}

static void record_build(vkb *b, push *pc)
{
	uint64_t nt = (uint64_t)pc->w * pc->h;
	fill_zero(b, B_START, 0); /* counts, globals, block sums */
	fill_zero(b, B_REACH, nt * 4);
	pc->mode = 0;
	dispatch(b, P_PROJECT, pc, b->S);
	pc->mode = 1;
	dispatch(b, P_PROJECT, pc, b->big_rows);
	uint64_t blocks = (nt + 1023) / 1024;
	push sc = *pc;
	sc.mode = 0;
	sc.n = (uint32_t)nt;
	sc.gx = kp_vk_groups_x(&b->vk, blocks * 64);
	vkCmdBindPipeline(b->vk.cmd, VK_PIPELINE_BIND_POINT_COMPUTE, b->pipe[P_SCAN]);
	vkCmdBindDescriptorSets(b->vk.cmd, VK_PIPELINE_BIND_POINT_COMPUTE, b->layout, 0, 1, &b->set, 0, NULL);
	vkCmdPushConstants(b->vk.cmd, b->layout, VK_SHADER_STAGE_COMPUTE_BIT, 0, sizeof sc, &sc);
	kp_vk_dispatch(&b->vk, blocks * 64);
	kp_vk_barrier(&b->vk);
	sc.mode = 1;
	vkCmdPushConstants(b->vk.cmd, b->layout, VK_SHADER_STAGE_COMPUTE_BIT, 0, sizeof sc, &sc);
	vkCmdDispatch(b->vk.cmd, 1, 1, 1);
	kp_vk_barrier(&b->vk);
	sc.mode = 2;
	dispatch(b, P_SCAN, &sc, nt);
	pc->mode = 0;
	dispatch(b, P_SCATTER, pc, b->S);
	pc->mode = 1;
	dispatch(b, P_SCATTER, pc, b->big_rows);
	pc->mode = 0;
	dispatch(b, P_SORT, pc, b->cap);
}

/* Builds the lists of the direction in pc on the device (its own submission, so the entry
 * total can be checked): grows the entry buffers and builds again when they were short. */
static int build_lists(vkb *b, push *pc, kf_error *err)
{
	for (;;) {
		pc->cap = b->cap;
		if (kp_vk_begin(&b->vk, err))
			return -1;
		record_build(b, pc);
		if (kp_vk_submit_wait(&b->vk, err))
			return -1;
		uint64_t total = ((const uint32_t *)b->buf[B_START].map)[b->glob + G_TOTAL];
		if (total <= b->cap)
			return 0;
		if (lists_alloc(b, total + total / 4, err))
			return -1;
	}
}

static int cancelled(kf_error *err)
{
	return kf_fail(err, KF_ERR_CANCELLED, "bake cancelled");
}

/* One bounce pass: egather over all directions, then the new outgoing radiance. */
static int bounce_pass(vkb *b, uint32_t k, bool cached, bool tail, kf_error *err)
{
	char stage[32];
	snprintf(stage, sizeof stage, "bounce %u", k);
	if (kp_vk_begin(&b->vk, err))
		return -1;
	fill_zero(b, B_EGATHER, 0);
	if (kp_vk_submit_wait(&b->vk, err))
		return -1;
	bool build = !cached || k == 1;
	uint32_t step = build ? 1 : CACHED_GATHER;
	for (uint32_t d0 = 0; d0 < b->rays; d0 += step) {
		uint32_t dn = d0 + step < b->rays ? step : b->rays - d0;
		push pc;
		memset(&pc, 0, sizeof pc);
		grid_push(b, d0, &pc);
		if (build && build_lists(b, &pc, err))
			return -1;
		pc.slot = cached ? d0 : 0;
		if (kp_vk_begin(&b->vk, err))
			return -1;
		if (build)
			dispatch(b, P_LINK_S, &pc, b->S);
		pc.d0 = d0;
		pc.dcount = dn;
		dispatch(b, P_GATHER_S, &pc, b->S);
		if (kp_vk_submit_wait(&b->vk, err))
			return -1;
		progress(b, stage, d0 + dn, b->rays);
		if (is_cancelled(b))
			return cancelled(err);
	}
	if (tail) { /* the outgoing radiance of the last two passes, for the bounce tail */
		float *t = b->lprev[1];
		b->lprev[1] = b->lprev[0];
		b->lprev[0] = t;
		memcpy(b->lprev[0], b->buf[B_LOUT].map, sizeof(float) * 4 * b->S);
	}
	push po = { .mode = 1, .weight = b->weight };
	if (kp_vk_begin(&b->vk, err))
		return -1;
	dispatch(b, P_OUTGOING, &po, b->S);
	return kp_vk_submit_wait(&b->vk, err);
}

/* The resolve of points [p0, p0 + P) into sh_out. */
static int resolve_chunk(vkb *b, const double *points, uint32_t p0, float *sh_out, uint64_t done_before,
	uint64_t total, kf_error *err)
{
	float *pt = b->buf[B_POINTS].map;
	for (uint32_t p = 0; p < b->P; p++)
		for (int k = 0; k < 3; k++)
			pt[p * 4 + k] = (float)points[(size_t)(p0 + p) * 3 + k];
	if (kp_vk_begin(&b->vk, err))
		return -1;
	fill_zero(b, B_SHACC, 0);
	if (kp_vk_submit_wait(&b->vk, err))
		return -1;
	for (uint32_t d = 0; d < b->rays; d++) {
		push pc;
		memset(&pc, 0, sizeof pc);
		grid_push(b, d, &pc);
		if (build_lists(b, &pc, err) || kp_vk_begin(&b->vk, err))
			return -1;
		pc.slot = 0;
		dispatch(b, P_LINK_P, &pc, b->P);
		pc.d0 = d;
		pc.dcount = 1;
		dispatch(b, P_GATHER_P, &pc, b->P);
		if (kp_vk_submit_wait(&b->vk, err))
			return -1;
		progress(b, "resolve", done_before + d + 1, total);
		if (is_cancelled(b))
			return cancelled(err);
	}
	const float *acc = b->buf[B_SHACC].map;
	for (uint64_t i = 0; i < (uint64_t)b->P * 16; i++)
		sh_out[(uint64_t)p0 * 16 + i] = acc[i] * b->weight;
	return 0;
}

static int bake(vkb *b, const kp_bake_scene *scene, const double *points, uint32_t point_count,
	float *sh_out, kp_bake_stats *stats, kf_error *err)
{
	double t_start = kp_now_seconds();
	const kp_bake_options *opt = b->opt;
	const kf_aabb *r = &scene->region;
	double spacing;
	uint32_t rays, bounces;
	if (kp_bake_settings(scene, points, point_count, opt, &spacing, &rays, &bounces, err))
		return -1;
	b->rays = rays;
	b->weight = (float)(4.0 * KP_PI / (2.0 * rays));
	/* footprint lists (each surfel in every texel it touches, exact walk test) as the CPU's:
	 * the texel size changes only speed, so KP_BAKE_TEXEL_RATIO, not the centre-list one */
	b->texel = spacing * KP_BAKE_TEXEL_RATIO;
	b->plane_eps = (float)(spacing * KP_BAKE_PLANE_EPS);

	/* 1. surfels: the region at the spacing, the geometry around it coarser with distance */
	progress(b, "surfels", 0, 1);
	if (surfelize(b, scene, spacing, KP_BAKE_FAR_RATIO,
			KP_BAKE_FAR_EXTENT * kf_v3_len(kf_v3_sub(r->hi, r->lo)), err))
		return -1;
	progress(b, "surfels", 1, 1);
	if (is_cancelled(b))
		return cancelled(err);

	/* the list grids cover the region, the points and every surfel's footprint
	 * (pipeline/bake_cpu.c, from the same float positions and half sizes) */
	b->bounds = *r;
	for (uint32_t p = 0; p < point_count; p++)
		kf_aabb_add(&b->bounds, kf_v3(points[p * 3], points[p * 3 + 1], points[p * 3 + 2]));
	const float *sp = b->buf[B_SPOS].map;
	for (uint32_t i = 0; i < b->S; i++) {
		const float *q = sp + (size_t)i * 4;
		double h = 2.0 * q[3];
		kf_aabb_add(&b->bounds, kf_v3(q[0] - h, q[1] - h, q[2] - h));
		kf_aabb_add(&b->bounds, kf_v3(q[0] + h, q[1] + h, q[2] + h));
	}
	uint64_t max_texels = kp_list_grid_max_texels(&b->bounds, b->texel);
	b->max_texels = max_texels;
	/* footprint box slack: the CPU's 1e-4 texel in double, plus what float projections of
	 * coordinates this far from the origin can be off by */
	double far = fmax(fmax(fabs(b->bounds.lo.x), fabs(b->bounds.hi.x)),
		fmax(fmax(fabs(b->bounds.lo.y), fabs(b->bounds.hi.y)), fmax(fabs(b->bounds.lo.z), fabs(b->bounds.hi.z))));
	b->slack = (float)(1e-3 * b->texel + 1e-6 * far);
	if (max_texels > (1ull << 31))
		return kf_fail(err, KF_ERR_LIMIT,
			"list grid of %llu texels (region %.1f m across at %.3f m texels): too many",
			(unsigned long long)max_texels,
			kf_v3_len(kf_v3_sub(b->bounds.hi, b->bounds.lo)), b->texel);
	b->glob = (uint32_t)(max_texels + 1);
	if (ensure(b, B_START, (max_texels + 1 + G_AUX + (max_texels + 1023) / 1024) * 4, "list texel starts", err) ||
		ensure(b, B_CURSOR, max_texels * 4, "list texel cursors", err) ||
		ensure(b, B_REACH, max_texels * 4, "list texel reach", err) ||
		big_boxes(b, err))
		return -1;
	/* a footprint touches about 4 texels at the default texel size; builds grow this */
	if (lists_alloc(b, 6ull * (b->S ? b->S : 1), err))
		return -1;

	progress(b, "direct", 0, 1);
	if (direct(b, scene, spacing * KP_BAKE_SHADOW_OFFSET, err))
		return -1;
	push po = { .mode = 0, .weight = b->weight };
	if (kp_vk_begin(&b->vk, err))
		return -1;
	dispatch(b, P_OUTGOING, &po, b->S);
	if (kp_vk_submit_wait(&b->vk, err))
		return -1;
	progress(b, "direct", 1, 1);
	if (is_cancelled(b))
		return cancelled(err);

	b->dirs = malloc(sizeof(double) * 3 * rays);
	if (!b->dirs)
		return kf_fail(err, KF_ERR_LIMIT, "out of memory for %u directions", rays);
	kp_directions(rays, opt->seed, b->dirs);
	if (ensure(b, B_DIRS, (uint64_t)rays * 16, "directions", err))
		return -1;
	float *dv = b->buf[B_DIRS].map;
	for (uint32_t d = 0; d < rays; d++)
		for (int k = 0; k < 3; k++)
			dv[d * 4 + k] = (float)b->dirs[d * 3 + k];

	/* surfel links of every direction kept across passes when they fit */
	uint64_t range = b->vk.props.limits.maxStorageBufferRange;
	uint64_t all_links = (uint64_t)rays * b->S * 4;
	bool cached = bounces > 1 && all_links <= range && all_links <= LINK_BUDGET;
	if (bounces > 0 && ensure(b, B_SLINKS, cached ? all_links : (uint64_t)b->S * 4, "surfel links", err))
		return -1;
	bool tail = bounces >= 2;
	if (tail) {
		size_t bytes = sizeof(float) * 4 * (b->S ? b->S : 1);
		b->lprev[0] = malloc(bytes);
		b->lprev[1] = malloc(bytes);
		if (!b->lprev[0] || !b->lprev[1])
			return kf_fail(err, KF_ERR_LIMIT, "out of memory for %u surfels", b->S);
	}
	for (uint32_t k = 1; k <= bounces; k++)
		if (bounce_pass(b, k, cached, tail, err))
			return -1;
	/* the bounces past the last pass (the CPU's own arithmetic on the device's radiance) */
	if (tail)
		kp_bake_bounce_tail(b->S, b->area, b->buf[B_LOUT].map, b->lprev[0], b->lprev[1]);

	/* points in chunks that fit the buffers: 64 bytes of SH, 16 of position, 8 of links */
	if (point_count) {
		uint64_t chunk = range / 64;
		if (chunk > point_count)
			chunk = point_count;
		uint32_t chunks = (uint32_t)((point_count + chunk - 1) / chunk);
		uint32_t first = (uint32_t)(chunk < point_count ? chunk : point_count);
		if (ensure(b, B_POINTS, (uint64_t)first * 16, "points", err) ||
			ensure(b, B_PLINKS, (uint64_t)first * 8, "point links", err) ||
			ensure(b, B_SHACC, (uint64_t)first * 64, "point SH", err))
			return -1;
		for (uint32_t c = 0; c < chunks; c++) {
			uint32_t p0 = (uint32_t)(c * chunk);
			b->P = (uint32_t)(point_count - p0 < chunk ? point_count - p0 : chunk);
			if (resolve_chunk(b, points, p0, sh_out, (uint64_t)c * rays, (uint64_t)chunks * rays, err))
				return -1;
		}
	}
	progress(b, "resolve", rays, rays);
	if (stats) {
		stats->surfels = b->S;
		stats->directions = rays;
		stats->points = point_count;
		stats->surfel_direction_updates = (uint64_t)b->S * rays * bounces;
		stats->seconds = kp_now_seconds() - t_start;
	}
	return 0;
}

int kp_bake_vk_on(const kp_bake_scene *scene, const double *points, uint32_t point_count,
	const kp_bake_options *opt, kp_vk_config *cfg, float *sh_out, kp_bake_stats *stats,
	kf_error *err)
{
	if (!scene || (point_count && (!points || !sh_out)) || (scene->tri_count && !scene->tris) ||
		(scene->material_count && !scene->materials) || (scene->light_count && !scene->lights))
		return kf_fail(err, KF_ERR_INTERNAL, "kp_bake_vk: missing scene, points or output");
	kp_bake_options defaults;
	memset(&defaults, 0, sizeof defaults);
	kp_bake_options o = opt ? *opt : defaults;
	o.seed = o.seed ? o.seed : 1; /* seed 0 means 1 (bake.h) */
	vkb *b = calloc(1, sizeof *b);
	if (!b)
		return kf_fail(err, KF_ERR_LIMIT, "out of memory");
	b->opt = &o;
	int rc = setup(b, cfg, err);
	if (rc == 0)
		rc = bake(b, scene, points, point_count, sh_out, stats, err);
	teardown(b);
	free(b);
	return rc ? -1 : 0;
}

int kp_bake_vk(const kp_bake_scene *scene, const double *points, uint32_t point_count,
	const kp_bake_options *opt, float *sh_out, kp_bake_stats *stats, kf_error *err)
{
	return kp_bake_vk_on(scene, points, point_count, opt, NULL, sh_out, stats, err);
}

bool kp_bake_vk_available(char *name, size_t n)
{
	kp_vk_device_info dev[16];
	uint32_t count = 0;
	kf_error err;
	if (kp_vk_list_devices(dev, 16, &count, &err))
		return false;
	/* the device a bake with no configured device opens (kp_vk_open) */
	int pick = kp_vk_best_device(dev, count < 16 ? count : 16);
	if (pick < 0)
		return false;
	if (name && n)
		snprintf(name, n, "%s", dev[pick].name);
	return true;
}
