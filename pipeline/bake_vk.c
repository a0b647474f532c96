/* bake_vk.c - the Vulkan baker (bake_vk.h): host orchestration of the compute shaders.
 *
 * Stages and where the CPU reference does the same (pipeline/bake_cpu.c):
 *  1. surfels: the host sets every triangle up exactly as pipeline/surfel.c tri_prepare does
 *     (snapped fixed-point vertices, top-left biases, grid bounds); surfel_raster.comp counts
 *     the grid points per triangle, the host turns counts into offsets, the shader writes the
 *     surfels in (triangle, row, column) order: the CPU's order, no atomics involved.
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
#include <time.h>

#include "bake_cpu.h"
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

enum { DEFAULT_RAYS = 512, DEFAULT_BOUNCES = 4, MAX_RAYS = 1u << 20, CACHED_GATHER = 16,
	SUBPIX = 256 };
static const double DEFAULT_SPACING = 0.1;
static const uint64_t LINK_BUDGET = 512ull << 20;
static const double COORD_LIMIT = 1073741824.0;

/* Pipelines, in shader order. */
enum { P_RASTER, P_DIRECT, P_OUTGOING, P_PROJECT, P_SCAN, P_SCATTER, P_SORT, P_LINK_S, P_LINK_P,
	P_GATHER_S, P_GATHER_P, P_COUNT };

/* Bindings: shaders/bake_common.glsl. */
enum { B_TRI_I, B_TRI_F, B_MATS, B_TEXELS, B_ITEMS, B_SPOS, B_SNRM, B_SALB, B_SEMI,
	B_EDIRECT, B_LOUT, B_EGATHER, B_BVH_NODES, B_BVH_TRIS, B_LIGHTS, B_DIRS, B_START, B_CURSOR,
	B_SLIST, B_KEYS, B_SLINKS, B_PLINKS, B_POINTS, B_SHACC, B_KEYTMP, B_ETEX, B_COUNT };

/* Raster items: segments of at most this many columns of one grid row (surfel_raster.comp). */
enum { ITEM_COLS = 1024, ITEM_WORDS = 6, CENTROID_ROW = 0xffffffffu };
/* Globals in the texel start buffer after the texels (bake_common.glsl G_*). */
enum { G_TOTAL = 0, G_REACH = 1, G_AUX = 4 };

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
} vkb;

static double now_seconds(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return ts.tv_sec + ts.tv_nsec * 1e-9;
}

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
}

/* ---- 1. surfels ---- */

static int64_t floor_div(int64_t a, int64_t c)
{
	int64_t q = a / c;
	return (a % c != 0 && ((a < 0) != (c < 0))) ? q - 1 : q;
}

/* pipeline/surfel.c tri_prepare, written into the shader's records: I[16] = x[3], y[3],
 * bias[3], ix0, ix1, iy0, iy1, area2, packed (vi | two_sided << 6 | valid << 7 | axis << 8),
 * material; F[32] = p[9], ng[3], uv[6], colour[12], grid and centroid footprint half sizes. Integer setup on the
 * host keeps the snapping in double as on the CPU, so both visit the same grid points. */
static void tri_setup(const kp_bake_scene *scene, const kp_bake_tri *t, double spacing,
	int64_t *I, float *F)
{
	memset(I, 0, 16 * sizeof *I);
	memset(F, 0, 32 * sizeof *F);
	const float (*p)[3] = t->p;
	double e1[3], e2[3], c[3];
	for (int i = 0; i < 3; i++) {
		e1[i] = (double)p[1][i] - p[0][i];
		e2[i] = (double)p[2][i] - p[0][i];
	}
	c[0] = e1[1] * e2[2] - e1[2] * e2[1];
	c[1] = e1[2] * e2[0] - e1[0] * e2[2];
	c[2] = e1[0] * e2[1] - e1[1] * e2[0];
	double len = sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
	double area = 0.5 * len;
	double side = 0;
	for (int v = 0; v < 3; v++)
		side += c[0] * t->n[v][0] + c[1] * t->n[v][1] + c[2] * t->n[v][2];
	double sgn = side < 0 ? -1.0 : 1.0, ng[3];
	for (int i = 0; i < 3; i++)
		ng[i] = len > 0 ? sgn * c[i] / len : 0;
	int dom = 0;
	if (fabs(c[1]) > fabs(c[dom])) dom = 1;
	if (fabs(c[2]) > fabs(c[dom])) dom = 2;
	int ax = (dom + 1) % 3, ay = (dom + 2) % 3;
	double scale = SUBPIX / spacing;
	int vi[3] = { 0, 1, 2 };
	int64_t x[3], y[3];
	for (int v = 0; v < 3; v++) {
		x[v] = llround(p[v][ax] * scale);
		y[v] = llround(p[v][ay] * scale);
	}
	int64_t a2 = (x[1] - x[0]) * (y[2] - y[0]) - (y[1] - y[0]) * (x[2] - x[0]);
	if (a2 < 0) {
		int64_t tx = x[1], ty = y[1];
		x[1] = x[2]; y[1] = y[2];
		x[2] = tx; y[2] = ty;
		vi[1] = 2; vi[2] = 1;
		a2 = -a2;
	}
	int64_t bias[3];
	for (int k = 0; k < 3; k++) {
		int j = (k + 1) % 3;
		int64_t dx = x[j] - x[k], dy = y[j] - y[k];
		bias[k] = (dy < 0 || (dy == 0 && dx > 0)) ? 0 : -1;
	}
	int64_t minx = x[0], maxx = x[0], miny = y[0], maxy = y[0];
	for (int v = 1; v < 3; v++) {
		if (x[v] < minx) minx = x[v];
		if (x[v] > maxx) maxx = x[v];
		if (y[v] < miny) miny = y[v];
		if (y[v] > maxy) maxy = y[v];
	}
	for (int k = 0; k < 3; k++) {
		I[k] = x[k];
		I[3 + k] = y[k];
		I[6 + k] = bias[k];
	}
	I[9] = -floor_div(-(minx - SUBPIX / 2), SUBPIX);
	I[10] = floor_div(maxx - SUBPIX / 2, SUBPIX);
	I[11] = -floor_div(-(miny - SUBPIX / 2), SUBPIX);
	I[12] = floor_div(maxy - SUBPIX / 2, SUBPIX);
	I[13] = a2;
	const kp_bake_material *m = &scene->materials[t->material];
	bool two_sided = (t->flags & KP_TRI_TWO_SIDED) || m->double_sided;
	I[14] = vi[0] | vi[1] << 2 | vi[2] << 4 | (two_sided ? 64 : 0) | (area > 0 ? 128 : 0) | dom << 8;
	I[15] = t->material;
	for (int v = 0; v < 3; v++)
		for (int k = 0; k < 3; k++)
			F[v * 3 + k] = p[v][k];
	for (int k = 0; k < 3; k++)
		F[9 + k] = (float)ng[k];
	for (int v = 0; v < 3; v++) {
		F[12 + v * 2] = t->uv[v][0];
		F[13 + v * 2] = t->uv[v][1];
		for (int k = 0; k < 4; k++)
			F[18 + v * 4 + k] = t->color[v][k];
	}
	/* footprint half sizes: the grid cell, or for a centroid surfel a square of the
	 * triangle's projected area */
	double dmax = fmax(fabs(ng[0]), fmax(fabs(ng[1]), fabs(ng[2])));
	F[30] = (float)(0.5 * spacing);
	F[31] = (float)(0.5 * sqrt(area * dmax));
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

static int surfelize(vkb *b, const kp_bake_scene *scene, double spacing, kf_error *err)
{
	uint32_t T = scene->tri_count;
	double limit = COORD_LIMIT / SUBPIX * spacing;
	for (uint32_t t = 0; t < T; t++) {
		const kp_bake_tri *tr = &scene->tris[t];
		if (tr->material >= scene->material_count)
			return kf_fail(err, KF_ERR_SCHEMA, "triangle %u uses material %u of %u", t,
				tr->material, scene->material_count);
		for (int v = 0; v < 3; v++)
			for (int c = 0; c < 3; c++)
				if (!isfinite(tr->p[v][c]) || fabs(tr->p[v][c]) > limit)
					return kf_fail(err, tr->p[v][c] == tr->p[v][c] ? KF_ERR_LIMIT : KF_ERR_SCHEMA,
						"triangle %u vertex %d is at %g, beyond %g m for surfel spacing %g m", t, v,
						(double)tr->p[v][c], limit, spacing);
	}
	if (ensure(b, B_TRI_I, (uint64_t)T * 128, "triangle setup", err) ||
		ensure(b, B_TRI_F, (uint64_t)T * 128, "triangle attributes", err) ||
		upload_materials(b, scene, err))
		return -1;
	int64_t *I = b->buf[B_TRI_I].map;
	float *F = b->buf[B_TRI_F].map;
	uint64_t nitems = 0;
	for (uint32_t t = 0; t < T; t++) {
		int64_t *it = I + (size_t)t * 16;
		tri_setup(scene, &scene->tris[t], spacing, it, F + (size_t)t * 32);
		if ((it[14] & 128) && it[13] > 0 && it[9] <= it[10] && it[11] <= it[12])
			nitems += (uint64_t)(it[12] - it[11] + 1) * (uint64_t)((it[10] - it[9]) / ITEM_COLS + 1);
	}
	/* row items, then room for one centroid item per triangle */
	uint64_t cap_items = nitems + T;
	if (cap_items > UINT32_MAX / ITEM_WORDS)
		return kf_fail(err, KF_ERR_LIMIT, "%llu raster items: too many", (unsigned long long)cap_items);
	if (ensure(b, B_ITEMS, cap_items * ITEM_WORDS * 4, "raster items", err))
		return -1;
	uint32_t *items = b->buf[B_ITEMS].map;
	uint64_t k = 0;
	for (uint32_t t = 0; t < T; t++) {
		const int64_t *it = I + (size_t)t * 16;
		if (!((it[14] & 128) && it[13] > 0 && it[9] <= it[10] && it[11] <= it[12]))
			continue;
		uint32_t cols = (uint32_t)(it[10] - it[9] + 1);
		for (uint32_t r = 0; r <= (uint32_t)(it[12] - it[11]); r++)
			for (uint32_t c0 = 0; c0 < cols; c0 += ITEM_COLS, k++) {
				uint32_t *o = items + k * ITEM_WORDS;
				o[0] = t;
				o[1] = r;
				o[2] = c0;
				o[3] = (c0 + ITEM_COLS < cols ? c0 + ITEM_COLS : cols) - 1;
			}
	}
	push pc = { .mode = 0 };
	const kf_aabb *r = &scene->region;
	pc.d[0] = (float)r->lo.x; pc.d[1] = (float)r->lo.y; pc.d[2] = (float)r->lo.z;
	pc.u[0] = (float)r->hi.x; pc.u[1] = (float)r->hi.y; pc.u[2] = (float)r->hi.z;
	if (kp_vk_begin(&b->vk, err))
		return -1;
	dispatch(b, P_RASTER, &pc, nitems);
	if (kp_vk_submit_wait(&b->vk, err))
		return -1;
	/* offsets in (triangle, row, column) order; a triangle that held no grid point gets one
	 * centroid surfel if its centroid is in the region (tested in double, as the CPU does) */
	uint64_t total = 0, ncent = 0;
	k = 0;
	for (uint32_t t = 0; t < T; t++) {
		const int64_t *it = I + (size_t)t * 16;
		if (!(it[14] & 128))
			continue;
		uint64_t inside = 0;
		while (k < nitems && items[k * ITEM_WORDS] == t) {
			uint32_t *o = items + k * ITEM_WORDS;
			inside += o[5];
			uint32_t c = o[4];
			o[4] = (uint32_t)total;
			total += c;
			k++;
		}
		if (inside == 0) {
			const kp_bake_tri *tr = &scene->tris[t];
			double q[3];
			for (int c = 0; c < 3; c++)
				q[c] = (tr->p[0][c] + (double)tr->p[1][c] + tr->p[2][c]) / 3.0;
			if (q[0] >= r->lo.x && q[0] <= r->hi.x && q[1] >= r->lo.y && q[1] <= r->hi.y &&
				q[2] >= r->lo.z && q[2] <= r->hi.z) {
				uint32_t *o = items + (nitems + ncent++) * ITEM_WORDS;
				o[0] = t;
				o[1] = CENTROID_ROW;
				o[4] = (uint32_t)total;
				total += (it[14] & 64) ? 2 : 1;
			}
		}
		if (total >= (1ull << 31))
			return kf_fail(err, KF_ERR_LIMIT, "%llu surfels at %g m spacing: more than 2^31",
				(unsigned long long)total, spacing);
	}
	b->S = (uint32_t)total;
	uint64_t S = total;
	static const struct { int b; const char *what; } per16[] = {
		{ B_SPOS, "surfel positions" }, { B_SNRM, "surfel normals" }, { B_SALB, "surfel albedo" },
		{ B_SEMI, "surfel emission" }, { B_EDIRECT, "surfel direct light" },
		{ B_LOUT, "surfel outgoing radiance" }, { B_EGATHER, "surfel gathered light" },
	};
	for (size_t q = 0; q < sizeof per16 / sizeof per16[0]; q++)
		if (ensure(b, per16[q].b, S * 16, per16[q].what, err))
			return -1;
	if (ensure(b, B_SLIST, S * 32, "surfel list records", err))
		return -1;
	pc.mode = 1;
	if (kp_vk_begin(&b->vk, err))
		return -1;
	dispatch(b, P_RASTER, &pc, nitems + ncent);
	return kp_vk_submit_wait(&b->vk, err);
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
	dispatch(b, P_PROJECT, pc, b->S);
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
	dispatch(b, P_SCATTER, pc, b->S);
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
static int bounce_pass(vkb *b, uint32_t k, bool cached, kf_error *err)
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
	double t_start = now_seconds();
	const kp_bake_options *opt = b->opt;
	const kf_aabb *r = &scene->region;
	if (!(r->lo.x <= r->hi.x && r->lo.y <= r->hi.y && r->lo.z <= r->hi.z) ||
		!isfinite(r->lo.x + r->lo.y + r->lo.z + r->hi.x + r->hi.y + r->hi.z))
		return kf_fail(err, KF_ERR_SCHEMA, "bake region is empty or not finite");
	double spacing = opt->surfel_spacing > 0 ? opt->surfel_spacing : DEFAULT_SPACING;
	if (!isfinite(spacing))
		return kf_fail(err, KF_ERR_SCHEMA, "surfel spacing is not finite");
	uint32_t rays = opt->rays ? opt->rays : DEFAULT_RAYS;
	if (rays > MAX_RAYS)
		return kf_fail(err, KF_ERR_LIMIT, "%u ray directions: at most %u", rays, MAX_RAYS);
	uint32_t bounces = opt->bounces == KP_BOUNCES_NONE ? 0 : opt->bounces ? opt->bounces : DEFAULT_BOUNCES;
	for (uint32_t p = 0; p < point_count; p++)
		if (!isfinite(points[p * 3] + points[p * 3 + 1] + points[p * 3 + 2]))
			return kf_fail(err, KF_ERR_SCHEMA, "bake point %u is not finite", p);
	b->rays = rays;
	b->weight = (float)(4.0 * KP_PI / (2.0 * rays));
	b->texel = spacing * KP_BAKE_TEXEL_RATIO;
	b->plane_eps = (float)(spacing * KP_BAKE_PLANE_EPS);
	b->bounds = *r;
	for (uint32_t p = 0; p < point_count; p++)
		kf_aabb_add(&b->bounds, kf_v3(points[p * 3], points[p * 3 + 1], points[p * 3 + 2]));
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
		ensure(b, B_CURSOR, max_texels * 4, "list texel cursors", err))
		return -1;

	progress(b, "surfels", 0, 1);
	if (surfelize(b, scene, spacing, err))
		return -1;
	progress(b, "surfels", 1, 1);
	/* a footprint touches about 4 texels at the default texel size; builds grow this */
	if (lists_alloc(b, 6ull * (b->S ? b->S : 1), err))
		return -1;
	if (is_cancelled(b))
		return cancelled(err);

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
	for (uint32_t k = 1; k <= bounces; k++)
		if (bounce_pass(b, k, cached, err))
			return -1;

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
		stats->seconds = now_seconds() - t_start;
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
	kp_vk_device_info dev[8];
	uint32_t count = 0;
	kf_error err;
	if (kp_vk_list_devices(dev, 8, &count, &err))
		return false;
	for (uint32_t i = 0; i < count && i < 8; i++)
		if (dev[i].suitable) {
			if (name && n)
				snprintf(name, n, "%s", dev[i].name);
			return true;
		}
	return false;
}
