/* bake_vk.c - the Vulkan baker (bake_vk.h): host orchestration of the compute shaders.
 *
 * Stages and where the CPU reference does the same (pipeline/bake/cpu/bake_cpu.c):
 *  1. surfels: the host cuts the scene's surfaces into surfels with pipeline/bake/surfel.c, the
 *     CPU baker's own code, and uploads them (cells, normals, colours, ray origins, surfaces
 *     and footprint records): both backends bake the same cloud. Welding and clipping are a
 *     small share of a bake, and a GPU rasterizer could not give each surfel its exact
 *     footprint (surfel.h).
 *  2. direct light: the host builds pipeline/bake/bvh.c's BVH (acceleration structure build is
 *     host work on GPUs too), direct.comp traces the shadow rays.
 *  3. per direction: project.comp (texel + histogram), scan.comp, scatter.comp, sort.comp,
 *     then link_surfels.comp or link_points.comp, then the gathers. Surfel links of every
 *     direction are kept across bounce passes when they fit the buffer range and budget (as
 *     on the CPU), else rebuilt each pass; the bytes are the same either way.
 *  4. points are resolved in chunks that fit the device's buffer range.
 *  Fog (scene->fogs, pipeline/bake/fog.h): the host makes the grid of fog nodes, their validity
 *  and direct light (the CPU's code), the walks and direct.comp carry the light through the
 *  media (bake_common.glsl fog_segment), the nodes are gathered as points in the bounce passes
 *  and the host updates their S between passes.
 * One submission per direction (or per 16 cached directions) keeps each submit short. */
#include "pipeline/bake/vulkan/bake_vk.h"

#include "formats/alloc.h"
#include "formats/shmath.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pipeline/bake/settings.h"
#include "pipeline/bake/bake_threads.h"
#include "pipeline/bake/bvh.h"
#include "pipeline/bake/direct.h"
#include "pipeline/bake/fog.h"
#include "pipeline/bake/lists.h"
#include "pipeline/bake/surfel.h"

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

enum { CACHED_GATHER = 16 };
static const uint64_t LINK_BUDGET = 512ull << 20;

/* Pipelines, in shader order. */
enum { P_DIRECT, P_OUTGOING, P_PROJECT, P_SCAN, P_SCATTER, P_SORT, P_LINK_S, P_LINK_P,
	P_GATHER_S, P_GATHER_P, P_COUNT };

/* Bindings: shaders/bake_common.glsl. */
enum { B_SFOOT, B_FP, B_SORIG, B_ITEMS, B_SPOS, B_SNRM, B_SALB, B_SEMI,
	B_EDIRECT, B_LOUT, B_EGATHER, B_BVH_NODES, B_BVH_TRIS, B_LIGHTS, B_DIRS, B_START, B_CURSOR,
	B_SLIST, B_KEYS, B_SLINKS, B_PLINKS, B_POINTS, B_SHACC, B_KEYTMP, B_ETEX, B_REACH, B_MASKS, B_CUT,
	B_FOG, B_FSRC, B_COUNT };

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
	uint32_t cap;
	float near_eps;
	uint32_t pad1, pad2;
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
	float plane_eps, near_eps, weight, slack;
	uint64_t max_texels;
	uint32_t glob;             /* index of the globals in the texel start buffer */
	uint32_t cap;              /* list entry capacity */
	uint32_t big_rows;         /* row items of the surfels whose box can be big (B_ITEMS) */
	float *area;               /* per surfel, for the bounce tail */
	float *lprev[2];           /* outgoing radiance after the previous two passes */
	/* fog (bake_cpu.c's, pipeline/bake/fog.h): media count (0: none), the grid of S, its
	 * nodes' positions, validity and direct part, and the S before the last pass; during the
	 * bounce passes the nodes are B_POINTS, their links B_PLINKS and their gather B_SHACC
	 * (all made again for the resolve) */
	uint32_t fog_media;
	kp_fog_grid fgrid;
	kp_fog_nodes fnod;
	float *fprev;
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
	kp_fog_nodes_free(&b->fnod);
	free(b->fprev);
}

/* ---- fog ---- */

/* The fog's grid over the region and its nodes (fog.h kp_fog_nodes_make, bake_cpu.c's: the
 * same grid, back counts, read nodes and lights' S, on the host), and B_FOG and B_FSRC uploaded. Before
 * direct(), whose shadow rays read the media. */
static int fog_setup(vkb *b, const kp_bake_scene *scene, double spacing, kf_error *err)
{
	kp_fog_grid_init(&b->fgrid, &scene->region, spacing);
	kp_bvh bvh;
	if (kp_bvh_build(scene->tris, scene->tri_count, &bvh, err) || kp_bvh_set_cutouts(&bvh, scene, err)) {
		kp_bvh_free(&bvh);
		return -1;
	}
	int rc = kp_fog_nodes_make(scene, &bvh, &b->fgrid, kp_threads_resolve(b->opt->threads),
		b->opt->cancel, &b->fnod, err);
	kp_bvh_free(&bvh);
	if (rc)
		return rc < 0 ? -1 : kf_fail(err, KF_ERR_CANCELLED, "bake cancelled");
	uint32_t F = b->fnod.count;
	if (!(b->fprev = kf_calloc(4 * (size_t)F, sizeof *b->fprev)))
		return kf_nomem(err, "a fog grid of %u nodes", F);
	uint32_t M = scene->fog_count, words = 4 + 5 * M + (F + 3) / 4;
	if (ensure(b, B_FOG, (uint64_t)words * 16, "fog media", err) ||
		ensure(b, B_FSRC, (uint64_t)F * 16, "fog source", err))
		return -1;
	float *f = b->buf[B_FOG].map;
	memset(f, 0, (size_t)words * 16);
	const kp_fog_grid *g = &b->fgrid;
	for (int k = 0; k < 3; k++) {
		f[k] = (float)g->lo[k];
		f[4 + k] = (float)g->n[k];
	}
	f[3] = (float)g->h;
	f[7] = (float)M;
	uint32_t lo = (uint32_t)b->opt->seed, hi = (uint32_t)(b->opt->seed >> 32);
	memcpy(&f[8], &lo, 4);
	memcpy(&f[9], &hi, 4);
	for (int k = 0; k < 3; k++)
		f[12 + k] = (float)g->d[k];
	for (uint32_t m = 0; m < M; m++) {
		const kp_bake_fog *fg = &scene->fogs[m];
		float *o = f + 4 * (4 + 5 * m);
		o[0] = (float)fg->sigma_t;
		o[1] = (float)fg->height;
		o[2] = (float)fg->y0;
		o[3] = fg->bounded ? 1.0f : 0.0f;
		for (int k = 0; k < 3; k++)
			o[4 + k] = fg->albedo[k];
		o[7] = kp_luminance(fg->albedo);
		for (int k = 0; k < 12 && fg->bounded; k++)
			o[8 + k] = (float)fg->to_box[k];
	}
	float *vd = f + 4 * (4 + 5 * M);
	for (uint32_t j = 0; j < F; j++)
		vd[j] = b->fnod.read[j] ? (float)b->fnod.backs[j] : -1.0f - b->fnod.backs[j];
	memcpy(b->buf[B_FSRC].map, b->fnod.light, sizeof(float) * 4 * F);
	b->fog_media = M;
	return 0;
}

/* After a bounce pass: S = direct + the nodes' gathered fluence / 4 pi (bake_cpu.c
 * fog_update), the S before it kept for the tail. */
static void fog_update(vkb *b)
{
	float *src = b->buf[B_FSRC].map;
	const float *acc = b->buf[B_SHACC].map;
	memcpy(b->fprev, src, sizeof(float) * 4 * b->fnod.count);
	double k = (double)b->weight / (4.0 * KF_PI);
	for (size_t j = 0; j < b->fnod.count; j++)
		for (int ch = 0; ch < 4; ch++)
			src[j * 4 + ch] = (float)(b->fnod.light[j * 4 + ch] + k * acc[j * 16 + ch]);
}

/* ---- 1. surfels ---- */

/* The surfel cloud, cut on the host by pipeline/bake/surfel.c (the CPU baker's own code: both
 * backends bake the same surfels), uploaded into the surfel buffers. */
static int surfelize(vkb *b, const kp_bake_scene *scene, double spacing, double far_ratio,
	double far_extent, kf_error *err)
{
	kp_surfels s;
	int rc = kp_surfelize_far(scene, spacing, far_ratio, far_extent,
		kp_threads_resolve(b->opt->threads), b->opt->cancel, &s, err);
	if (rc)
		return rc < 0 ? -1 : kf_fail(err, KF_ERR_CANCELLED, "bake cancelled");
	b->S = s.count;
	uint64_t S = s.count;
	static const struct { int b; const char *what; } per16[] = {
		{ B_SPOS, "surfel cells" }, { B_SNRM, "surfel normals" }, { B_SALB, "surfel albedo" },
		{ B_SEMI, "surfel emission" }, { B_EDIRECT, "surfel direct light" },
		{ B_LOUT, "surfel outgoing radiance" }, { B_EGATHER, "surfel gathered light" },
		{ B_SORIG, "surfel ray origins" }, { B_SFOOT, "surfel footprints" },
	};
	for (size_t q = 0; q < sizeof per16 / sizeof per16[0] && rc == 0; q++)
		rc = ensure(b, per16[q].b, S * 16, per16[q].what, err);
	if (rc == 0)
		rc = ensure(b, B_SLIST, S * 32, "surfel list records", err);
	if (rc == 0)
		rc = ensure(b, B_FP, (uint64_t)s.fp_total * 16, "surfel footprint records", err);
	if (rc == 0)
		rc = ensure(b, B_MASKS, (uint64_t)s.mask_total * KP_SURFEL_MASK_WORDS * 4,
			"surfel coverage masks", err);
	if (rc == 0) {
		b->area = kf_mallocarray(S ? S : 1, sizeof(float));
		if (!b->area)
			rc = kf_nomem(err, "%llu surfels", (unsigned long long)S);
	}
	if (rc) {
		kp_surfels_free(&s);
		return -1;
	}
	float *sp = b->buf[B_SPOS].map, *sn = b->buf[B_SNRM].map, *sa = b->buf[B_SALB].map;
	float *se = b->buf[B_SEMI].map, *so = b->buf[B_SORIG].map;
	uint32_t *sf = b->buf[B_SFOOT].map;
	for (uint64_t i = 0; i < S; i++) {
		for (int k = 0; k < 3; k++) {
			sp[i * 4 + k] = s.cell[i * 3 + k];
			sn[i * 4 + k] = s.normal[i * 3 + k];
			sa[i * 4 + k] = s.albedo[i * 3 + k];
			se[i * 4 + k] = s.emission[i * 3 + k];
			so[i * 4 + k] = s.pos[i * 3 + k];
		}
		sp[i * 4 + 3] = s.half[i * 2];
		sn[i * 4 + 3] = s.area[i];
		sa[i * 4 + 3] = kp_luminance(s.albedo + i * 3);
		se[i * 4 + 3] = (float)KP_SURFEL_AXIS(s.flags[i]);
		so[i * 4 + 3] = s.half[i * 2 + 1];
		sf[i * 4] = s.surface[i];
		sf[i * 4 + 1] = s.fp_first[i];
		sf[i * 4 + 2] = s.fp_count[i];
		sf[i * 4 + 3] = (s.flags[i] & KP_SURFEL_CUT) ? s.mask_of[i] + 1 : 0; /* 0: no mask */
		b->area[i] = s.area[i];
	}
	if (s.fp_total)
		memcpy(b->buf[B_FP].map, s.fp, (size_t)s.fp_total * 16);
	if (s.mask_total)
		memcpy(b->buf[B_MASKS].map, s.masks, (size_t)s.mask_total * KP_SURFEL_MASK_WORDS * 4);
	kp_surfels_free(&s);
	return 0;
}

/* ---- 2. direct light ---- */

static inline uint32_t fbits(float f)
{
	uint32_t u;
	memcpy(&u, &f, 4);
	return u;
}

/* The cut-out data shadow rays read (shaders/direct.comp cut_opacity), as one word buffer:
 * a header (the offsets of the sections below, in words), then per BVH triangle in leaf order
 * 0 or 1 + its record; per cut triangle 12 words (its three uvs, vertex alphas, material);
 * per material 16 words (alpha mode, cutoff, factor alpha, texel offset or ~0, width,
 * height, wrap s and t, has a uv transform, the transform); the base textures' alpha bytes,
 * four to a word. *words 0 (nothing written) when no material cuts. */
static int cut_upload(vkb *b, const kp_bake_scene *scene, const kp_bvh *bvh, uint32_t *any, kf_error *err)
{
	*any = 0;
	if (!bvh->cut)
		return 0;
	uint64_t ncut = 0, texels = 0;
	for (uint32_t li = 0; li < bvh->tri_count; li++)
		ncut += bvh->cut[li];
	const kf_image **img = kf_calloc(scene->material_count ? scene->material_count : 1, sizeof *img);
	uint64_t *toff = kf_calloc(scene->material_count ? scene->material_count : 1, sizeof *toff);
	if (!img || !toff) {
		free(img);
		free(toff);
		return kf_nomem(err, "cut-out records of %u materials", scene->material_count);
	}
	for (uint32_t m = 0; m < scene->material_count; m++) {
		const kp_bake_material *bm = &scene->materials[m];
		if (!kp_material_cuts(bm) || !bm->base_texture || !bm->base_texture->rgba ||
			!bm->base_texture->width || !bm->base_texture->height)
			continue;
		uint32_t j = 0; /* a texture two materials share is uploaded once */
		while (j < m && img[j] != bm->base_texture)
			j++;
		img[m] = bm->base_texture;
		if (j < m) {
			toff[m] = toff[j];
			continue;
		}
		toff[m] = texels;
		texels += ((uint64_t)img[m]->width * img[m]->height + 3) / 4;
	}
	const uint64_t H = 4, o_tri = H, o_rec = o_tri + bvh->tri_count, o_mat = o_rec + ncut * 12,
		o_tex = o_mat + (uint64_t)scene->material_count * 16, words = o_tex + texels;
	int rc = ensure(b, B_CUT, words * 4, "cut-out materials", err);
	if (rc == 0) {
		uint32_t *w = b->buf[B_CUT].map;
		memset(w, 0, words * 4);
		w[0] = (uint32_t)o_tri;
		w[1] = (uint32_t)o_rec;
		w[2] = (uint32_t)o_mat;
		w[3] = (uint32_t)o_tex;
		uint32_t r = 0;
		for (uint32_t li = 0; li < bvh->tri_count; li++) {
			if (!bvh->cut[li])
				continue;
			const kp_bake_tri *t = &scene->tris[bvh->order[li]];
			uint32_t *rec = w + o_rec + (uint64_t)r * 12;
			for (int v = 0; v < 3; v++) {
				rec[v * 2] = fbits(t->uv[v][0]);
				rec[v * 2 + 1] = fbits(t->uv[v][1]);
				rec[6 + v] = fbits(t->color[v][3]);
			}
			rec[9] = t->material;
			w[o_tri + li] = ++r;
		}
		for (uint32_t m = 0; m < scene->material_count; m++) {
			const kp_bake_material *bm = &scene->materials[m];
			uint32_t *mr = w + o_mat + (uint64_t)m * 16;
			mr[0] = (uint32_t)bm->alpha_mode;
			mr[1] = fbits(bm->alpha_cutoff);
			mr[2] = fbits(bm->base_color[3]);
			mr[3] = img[m] ? (uint32_t)toff[m] : 0xffffffffu;
			if (img[m]) {
				mr[4] = img[m]->width;
				mr[5] = img[m]->height;
				mr[6] = (uint32_t)bm->base_wrap[0];
				mr[7] = (uint32_t)bm->base_wrap[1];
				mr[8] = bm->has_base_uv;
				for (int k = 0; k < 6; k++)
					mr[9 + k] = fbits(bm->has_base_uv ? bm->base_uv[k] : 0.0f);
				/* the alpha bytes, once per texture */
				bool first = true;
				for (uint32_t j = 0; j < m && first; j++)
					first = img[j] != img[m];
				if (first) {
					uint8_t *tb = (uint8_t *)(w + o_tex + toff[m]);
					uint64_t n = (uint64_t)img[m]->width * img[m]->height;
					for (uint64_t k = 0; k < n; k++)
						tb[k] = img[m]->rgba[k * 4 + 3];
				}
			}
		}
		*any = 1;
	}
	free(img);
	free(toff);
	return rc;
}

static int direct(vkb *b, const kp_bake_scene *scene, double shadow_offset, kf_error *err)
{
	if (scene->light_count == 0 || b->S == 0)
		return 0;
	kp_bvh bvh;
	if (kp_bvh_build(scene->tris, scene->tri_count, &bvh, err))
		return -1;
	uint32_t cuts = 0;
	int rc = kp_bvh_set_cutouts(&bvh, scene, err);
	if (rc == 0)
		rc = cut_upload(b, scene, &bvh, &cuts, err);
	if (rc == 0)
		rc = ensure(b, B_BVH_NODES, (uint64_t)bvh.node_count * 32, "BVH nodes", err);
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
		push pc = { .w = bvh.node_count, .lights = scene->light_count, .offset = (float)shadow_offset,
			.pad1 = cuts, .pad2 = b->fog_media };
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
	pc->near_eps = b->near_eps;
	pc->weight = b->weight;
	pc->slack = b->slack;
	pc->glob = b->glob;
	pc->cap = b->cap;
	pc->pad2 = b->fog_media;
}

/* The row items (surfel, row) of every surfel whose footprint box can exceed BIG_BOX texels
 * in some direction, into B_ITEMS. A footprint's half-edges are
 * at most half * sqrt(2) long (lifted from the sampling plane at under 45 degrees), so its
 * box spans at most 2 (2 sqrt(2) half + slack) / texel + 2 texels either way; the shaders
 * decide bigness from the actual box (box_is_big), this only has to cover every row. */
static int big_boxes(vkb *b, kf_error *err)
{
	const float *sp = b->buf[B_SPOS].map, *so = b->buf[B_SORIG].map;
	uint64_t rows = 0;
	for (int fill = 0; fill < 2; fill++) {
		uint32_t *items = fill ? b->buf[B_ITEMS].map : NULL;
		uint64_t k = 0;
		for (uint32_t i = 0; i < b->S; i++) {
			double half = fmax(sp[(size_t)i * 4 + 3], so[(size_t)i * 4 + 3]);
			double span = 2.0 * (2.0 * sqrt(2.0) * half * (1 + 1e-3) + b->slack) / b->texel + 3;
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
	if (b->fog_media)
		fill_zero(b, B_SHACC, 0);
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
		if (build && b->fog_media) { /* the fog's nodes, as points */
			pc.P = b->fnod.count;
			dispatch(b, P_LINK_P, &pc, b->fnod.count);
		}
		pc.d0 = d0;
		pc.dcount = dn;
		dispatch(b, P_GATHER_S, &pc, b->S);
		if (b->fog_media) {
			push pn = pc;
			pn.P = b->fnod.count;
			pn.mode = 1;
			pn.pad1 = 0;
			dispatch(b, P_GATHER_P, &pn, b->fnod.count);
		}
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
	if (kp_vk_submit_wait(&b->vk, err))
		return -1;
	if (b->fog_media)
		fog_update(b);
	return 0;
}

/* Directions [d0, d1) of b->dirs gathered at points [p0, p0 + b->P) into B_SHACC, zeroed
 * first (the device's sums, not yet weighted). */
static int gather_dirs(vkb *b, const double *points, uint32_t p0, uint32_t d0, uint32_t d1,
	uint64_t done_before, uint64_t total, kf_error *err)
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
	for (uint32_t d = d0; d < d1; d++) {
		push pc;
		memset(&pc, 0, sizeof pc);
		grid_push(b, d, &pc);
		if (build_lists(b, &pc, err) || kp_vk_begin(&b->vk, err))
			return -1;
		pc.slot = 0;
		pc.pad1 = p0; /* the jitter's point index (fog) */
		dispatch(b, P_LINK_P, &pc, b->P);
		pc.d0 = d;
		pc.dcount = 1;
		dispatch(b, P_GATHER_P, &pc, b->P);
		if (kp_vk_submit_wait(&b->vk, err))
			return -1;
		progress(b, "resolve", done_before + (d - d0) + 1, total);
		if (is_cancelled(b))
			return cancelled(err);
	}
	return 0;
}

/* The resolve of points [p0, p0 + P) into sh_out. */
static int resolve_chunk(vkb *b, const double *points, uint32_t p0, float *sh_out, uint64_t done_before,
	uint64_t total, kf_error *err)
{
	if (gather_dirs(b, points, p0, 0, b->rays, done_before, total, err))
		return -1;
	const float *acc = b->buf[B_SHACC].map;
	for (uint64_t i = 0; i < (uint64_t)b->P * 16; i++)
		sh_out[(uint64_t)p0 * 16 + i] = acc[i] * b->weight;
	return 0;
}

/* Directions [d0, d1) of b->dirs gathered at points [p0, p0 + b->P), added into acc (16
 * doubles a point, from point 0): one round of a final gather that stops (settings.h). */
static int gather_range(vkb *b, const double *points, uint32_t p0, uint32_t d0, uint32_t d1, double *acc,
	uint64_t done_before, uint64_t total, kf_error *err)
{
	if (gather_dirs(b, points, p0, d0, d1, done_before, total, err))
		return -1;
	const float *a = b->buf[B_SHACC].map;
	for (uint64_t i = 0; i < (uint64_t)b->P * 16; i++)
		acc[(uint64_t)p0 * 16 + i] += a[i];
	return 0;
}

/* The final gather in rounds until its error estimate reaches opt->target_error (settings.h
 * kp_gather_rounds, as on the CPU), over points in chunks of `chunk`: every chunk gathers a
 * round before the estimate is taken, so where it stops does not depend on the chunks. */
static int gather_rounds(vkb *b, const double *points, uint32_t point_count, uint32_t rays,
	uint32_t resolve_rays, uint64_t chunk, float *sh_out, kp_bake_stats *gstats, kf_error *err)
{
	kp_gather_rounds gr;
	if (kp_gather_rounds_init(&gr, point_count, rays, resolve_rays, b->opt->target_error,
		b->opt->estimate_skip, err))
		return -1;
	double *acc = kf_calloc((size_t)point_count * 16, sizeof *acc);
	free(b->dirs);
	b->dirs = kf_mallocarray(3 * (size_t)gr.max_dirs, sizeof(double));
	int rc = -1;
	if (!acc || !b->dirs) {
		kf_nomem(err, "the final gather of %u points along %u directions", point_count, gr.max_dirs);
		goto out;
	}
	if (kp_gather_rounds_directions(&gr, b->opt->seed, b->dirs, err))
		goto out;
	b->rays = gr.max_dirs;
	if (ensure(b, B_DIRS, (uint64_t)gr.max_dirs * 16, "directions", err))
		goto out;
	float *dv = b->buf[B_DIRS].map;
	for (uint32_t d = 0; d < gr.max_dirs; d++)
		for (int k = 0; k < 3; k++)
			dv[d * 4 + k] = (float)b->dirs[d * 3 + k];
	uint32_t chunks = (uint32_t)((point_count + chunk - 1) / chunk);
	uint64_t total = (uint64_t)chunks * gr.max_dirs;
	bool stop = false;
	while (!stop) {
		uint32_t d0 = gr.dirs_done, n = kp_gather_rounds_next(&gr);
		for (uint32_t c = 0; c < chunks; c++) {
			uint32_t p0 = (uint32_t)(c * chunk);
			b->P = (uint32_t)(point_count - p0 < chunk ? point_count - p0 : chunk);
			if (gather_range(b, points, p0, d0, d0 + n, acc, (uint64_t)d0 * chunks + (uint64_t)c * n,
					total, err))
				goto out;
		}
		stop = kp_gather_rounds_end(&gr, n, acc, 16);
	}
	double w = 4.0 * KF_PI / (2.0 * (double)gr.dirs_done);
	for (uint64_t i = 0; i < (uint64_t)point_count * 16; i++)
		sh_out[i] = (float)(acc[i] * w);
	gstats->gather_directions = gr.dirs_done;
	gstats->gather_error = gr.error;
	rc = 0;
out:
	free(acc);
	kp_gather_rounds_free(&gr);
	return rc;
}

/* The n directions of kp_resolve_directions(rays, n) (n = rays: the bounce passes' set) into
 * b->dirs and B_DIRS, with the weight of each: what the passes that follow walk along. */
static int set_directions(vkb *b, uint32_t rays, uint32_t n, kf_error *err)
{
	free(b->dirs);
	b->dirs = kf_mallocarray(3 * (size_t)n, sizeof(double));
	if (!b->dirs)
		return kf_nomem(err, "%u directions", n);
	kp_resolve_directions(rays, n, b->opt->seed, b->dirs);
	b->rays = n;
	b->weight = (float)(4.0 * KF_PI / (2.0 * n));
	if (ensure(b, B_DIRS, (uint64_t)n * 16, "directions", err))
		return -1;
	float *dv = b->buf[B_DIRS].map;
	for (uint32_t d = 0; d < n; d++)
		for (int k = 0; k < 3; k++)
			dv[d * 4 + k] = (float)b->dirs[d * 3 + k];
	return 0;
}

static int bake(vkb *b, const kp_bake_scene *scene, const double *points, uint32_t point_count,
	float *sh_out, kp_bake_stats *stats, kf_error *err)
{
	double t_start = kp_now_seconds();
	const kp_bake_options *opt = b->opt;
	const kf_aabb *r = &scene->region;
	double spacing;
	uint32_t rays, resolve_rays, bounces;
	if (kp_bake_settings(scene, points, point_count, opt, &spacing, &rays, &resolve_rays, &bounces, err))
		return -1;
	b->rays = rays;
	b->weight = (float)(4.0 * KF_PI / (2.0 * rays));
	/* footprint lists (each surfel in every texel it touches, exact walk test) as the CPU's:
	 * the texel size changes only speed, so KP_BAKE_TEXEL_RATIO, not the centre-list one */
	b->texel = spacing * KP_BAKE_TEXEL_RATIO;
	b->plane_eps = (float)(spacing * KP_BAKE_PLANE_EPS);
	b->near_eps = (float)(spacing * KP_BAKE_NEAR_EPS);

	/* 1. surfels: the region at the spacing, the geometry around it coarser with distance */
	progress(b, "surfels", 0, 1);
	if (surfelize(b, scene, spacing, KP_BAKE_FAR_RATIO,
			KP_BAKE_FAR_EXTENT * kf_v3_len(kf_v3_sub(r->hi, r->lo)), err))
		return -1;
	progress(b, "surfels", 1, 1);
	if (is_cancelled(b))
		return cancelled(err);

	/* the list grids cover the region, the points and every surfel's footprint
	 * (pipeline/bake/cpu/bake_cpu.c, from the same float positions and half sizes) */
	b->bounds = *r;
	for (uint32_t p = 0; p < point_count; p++)
		kf_aabb_add(&b->bounds, kf_v3(points[p * 3], points[p * 3 + 1], points[p * 3 + 2]));
	const float *sp = b->buf[B_SPOS].map, *so = b->buf[B_SORIG].map;
	for (uint32_t i = 0; i < b->S; i++) {
		const float *q = sp + (size_t)i * 4;
		double h = 2.0 * fmax(q[3], so[(size_t)i * 4 + 3]);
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
	if (scene->fog_count && fog_setup(b, scene, spacing, err))
		return -1;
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

	if (set_directions(b, rays, rays, err))
		return -1;

	/* surfel links of every direction kept across passes when they fit */
	uint64_t range = b->vk.props.limits.maxStorageBufferRange;
	uint64_t all_links = (uint64_t)rays * b->S * 4, node_links = (uint64_t)rays * b->fnod.count * 8;
	bool cached = bounces > 1 && all_links <= range && node_links <= range &&
		all_links + node_links <= LINK_BUDGET;
	if (bounces > 0 && ensure(b, B_SLINKS, cached ? all_links : (uint64_t)b->S * 4, "surfel links", err))
		return -1;
	if (bounces > 0 && b->fog_media) { /* the nodes as points, until the resolve */
		if (ensure(b, B_POINTS, (uint64_t)b->fnod.count * 16, "fog nodes", err) ||
			ensure(b, B_PLINKS, cached ? node_links : (uint64_t)b->fnod.count * 8, "fog node links", err) ||
			ensure(b, B_SHACC, (uint64_t)b->fnod.count * 64, "fog node gather", err))
			return -1;
		float *np = b->buf[B_POINTS].map;
		for (uint32_t j = 0; j < b->fnod.count; j++)
			for (int k = 0; k < 4; k++)
				np[(size_t)j * 4 + k] = k < 3 ? (float)b->fnod.pos[(size_t)j * 3 + k] : 0.0f;
	}
	bool tail = bounces >= 2;
	if (tail) {
		size_t bytes = sizeof(float) * 4 * (b->S ? b->S : 1);
		b->lprev[0] = kf_malloc(bytes);
		b->lprev[1] = kf_malloc(bytes);
		if (!b->lprev[0] || !b->lprev[1])
			return kf_nomem(err, "%u surfels", b->S);
	}
	for (uint32_t k = 1; k <= bounces; k++)
		if (bounce_pass(b, k, cached, tail, err))
			return -1;
	/* the bounces past the last pass (the CPU's own arithmetic on the device's radiance) */
	if (tail) {
		double gain[4];
		kp_bake_bounce_tail(b->S, b->area, b->buf[B_LOUT].map, b->lprev[0], b->lprev[1], gain);
		if (b->fog_media)
			kp_fog_tail(b->buf[B_FSRC].map, b->fprev, b->fnod.count, gain);
	}

	/* the final gather along its own resolve_rays directions (bake.h), as on the CPU, or in
	 * rounds that stop at the target error */
	bool rounds = point_count && kp_gather_rounds_apply(rays, resolve_rays, opt->target_error);
	kp_bake_stats gst = {.gather_directions = point_count ? resolve_rays : 0};
	if (point_count && !rounds && resolve_rays != rays && set_directions(b, rays, resolve_rays, err))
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
		if (rounds && gather_rounds(b, points, point_count, rays, resolve_rays, chunk, sh_out, &gst, err))
			return -1;
		for (uint32_t c = 0; c < chunks && !rounds; c++) {
			uint32_t p0 = (uint32_t)(c * chunk);
			b->P = (uint32_t)(point_count - p0 < chunk ? point_count - p0 : chunk);
			if (resolve_chunk(b, points, p0, sh_out, (uint64_t)c * b->rays, (uint64_t)chunks * b->rays, err))
				return -1;
		}
	}
	progress(b, "resolve", b->rays, b->rays);
	if (stats) {
		stats->surfels = b->S;
		stats->directions = rays;
		stats->points = point_count;
		stats->surfel_direction_updates = (uint64_t)b->S * rays * bounces;
		stats->gather_directions = gst.gather_directions;
		stats->gather_error = gst.gather_error;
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
	vkb *b = kf_calloc(1, sizeof *b);
	if (!b)
		return kf_nomem(err, "the Vulkan baker");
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
