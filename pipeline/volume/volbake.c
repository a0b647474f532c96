/* volbake.c - gather, plan (uniform or variable resolution), bake, fill invalid samples,
 * blend, encode. */
#include "pipeline/volume/volbake.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "formats/alloc.h"
#include "formats/shmath.h"
#include "formats/compress.h"
#include "formats/sampler.h"
#include "pipeline/volume/blend.h"
#include "pipeline/bake/gather.h"
#include "pipeline/volume/output.h"
#include "pipeline/volume/seam.h"
#include "pipeline/volume/validity.h"
#include "formats/exr.h"
#include "formats/sky.h"
#include "pipeline/bake/bvh.h"
#include "pipeline/bake/probe.h"

static int fail_oom(kf_error *err, const char *name, const char *what)
{
	return kf_nomem(err, "volume '%s': %s", name, what);
}

double kp_volume_surfel_spacing(const kp_volume *v)
{
	if (v->bake.has_surfel_spacing && v->bake.surfel_spacing > 0)
		return v->bake.surfel_spacing;
	double h = v->def.voxel_size > 0 ? v->def.voxel_size : 1.0;
	if (!v->def.variable_resolution) {
		/* the voxels baked: coarser than authored where the memory budget says so */
		uint32_t dims[3];
		double g = 0;
		kp_volume_grid_spacing(v, dims, &g);
		if (g > 0 && isfinite(g))
			h = g;
	}
	return KP_SPACING_PER_VOXEL * h;
}

kp_bake_options kp_volume_bake_options(const kp_volume *v)
{
	kp_bake_options o = {
		.rays = v->bake.rays,
		.resolve_rays = v->bake.final_gather_rays,
		.target_error = v->bake.target_error,
		.surfel_spacing = kp_volume_surfel_spacing(v),
		.bounces = v->bake.bounces ? v->bake.bounces : KP_BOUNCES_NONE,
		.seed = v->bake.seed,
	};
	return o;
}

/* The views of the probes volume vi bakes (out->probes allocated, zeroed, one per probe;
 * *extra = their points). */
static int probe_views(const kp_world *w, uint32_t vi, const kp_bake_scene *scene,
	const kp_bake_options *bo, const kp_probe_sky *sky, kp_volume_bake *out, kp_probe_view **views,
	uint64_t *extra, kf_error *err)
{
	const kp_volume *v = &w->volumes[vi];
	uint32_t np = kp_volume_probes(w, vi, NULL);
	*extra = 0;
	if (np == 0)
		return 0;
	uint32_t *idx = kf_mallocarray(np, sizeof *idx);
	out->probes = kf_calloc(np, sizeof *out->probes);
	*views = kf_calloc(np, sizeof **views);
	if (!idx || !out->probes || !*views) {
		free(idx);
		return fail_oom(err, v->name, "reflection probes");
	}
	out->probe_count = np;
	kp_volume_probes(w, vi, idx);
	kp_bvh bvh;
	int rc = kp_bvh_build(scene->tris, scene->tri_count, &bvh, err);
	if (rc == 0)
		rc = kp_bvh_set_cutouts(&bvh, scene, err);
	double spacing = bo->surfel_spacing > 0 ? bo->surfel_spacing : 0.1;
	for (uint32_t i = 0; i < np && rc == 0; i++) {
		const kp_probe *p = &w->probes[idx[i]];
		out->probes[i].probe = idx[i];
		out->probes[i].edge = p->def.resolution;
		const double pos[3] = {p->world.m[12], p->world.m[13], p->world.m[14]};
		rc = kp_probe_view_make(scene, &bvh, pos, p->def.resolution, spacing, sky, &(*views)[i], err);
		if (rc != 0)
			kf_error_prefix(err, "volume '%s': reflection probe '%s'", v->name, p->name);
		*extra += (*views)[i].point_count;
	}
	kp_bvh_free(&bvh);
	free(idx);
	return rc;
}

/* The sky volume vi's probes show (its wad's EXR and its SH) into *sky; *px owns the pixels
 * (free it). Nothing (sky all NULL) without a sky. */
static int probe_sky(const kp_volume *v, kp_probe_sky *sky, float sky_sh[4][3], float **px,
	kf_error *err)
{
	*sky = (kp_probe_sky){0};
	*px = NULL;
	if (!v->sky_abs)
		return 0;
	uint32_t sw = 0, shh = 0;
	if (kf_exr_read_rgba(v->sky_abs, &sw, &shh, px, err) != 0 ||
		kp_sky_project(*px, sw, shh, sky_sh, err) != 0) {
		free(*px);
		*px = NULL;
		kf_error_prefix(err, "volume '%s': the sky its reflection probes show", v->name);
		return -1;
	}
	*sky = (kp_probe_sky){sky_sh, *px, sw, shh};
	return 0;
}

/* The probes' cubes from the baked SH at their points (sh: every view's points in order; NULL
 * when none has any), the surfaces' sky share from the sky's SH. */
static int probe_shade(const kp_volume *v, const kp_world *w, const kp_probe_view *views,
	const float *sh, const kp_probe_sky *sky, kp_volume_bake *out, kf_error *err)
{
	for (uint32_t i = 0; i < out->probe_count; i++) {
		kp_probe_bake *pb = &out->probes[i];
		const kp_probe *p = &w->probes[pb->probe];
		pb->rgba = kf_mallocarray((size_t)6 * pb->edge * pb->edge * 4 + 1, sizeof *pb->rgba);
		if (!pb->rgba)
			return fail_oom(err, v->name, "reflection probe cubes");
		kp_probe_shade(&views[i], sh, sky, pb->rgba);
		kp_probe_project(pb->rgba, pb->edge, pb->sh);
		kp_probe_soften(pb->sh, p->def.desaturate, p->def.directionality, pb->soft);
		if (sh)
			sh += (size_t)views[i].point_count * 16;
	}
	return 0;
}

int kp_volume_bake_run(const kp_world *w, const kp_index *ix, uint32_t vi, kp_baker_fn bake,
	const kp_bake_options *bo, const char *const *blend_paths, uint32_t blend_count,
	const kp_hash *key, kp_volume_bake *out, kf_error *err)
{
	memset(out, 0, sizeof *out);
	const kp_volume *v = &w->volumes[vi];
	kp_bake_scene scene;
	if (kp_gather_scene(w, ix, vi, &scene, err) != 0)
		return -1;
	uint32_t dims[3];
	kp_varres vr = {0};
	double *pts = NULL, *upts = NULL;
	float *shp = NULL, *ush = NULL;
	uint8_t *invalid = NULL, *enclosed = NULL;
	uint32_t *map = NULL;
	double *spacing = NULL, *moved = NULL; /* each baked point's spacing, and where it is baked */
	kp_probe_view *views = NULL; /* per probe it bakes */
	uint64_t extra = 0;          /* their points, baked after the samples */
	float *probe_sh = NULL;      /* the bake of samples and probe points together */
	kp_probe_sky psky = {0};     /* the sky they show */
	float psky_sh[4][3], *psky_px = NULL;
	uint64_t n = 0; /* samples: voxels, or every cell's block samples */
	int rc = -1;
	if (v->def.variable_resolution) {
		kp_varres_options vo = {.cancel = bo->cancel, .min_spacing = v->def.voxel_size,
			.cell_size = v->def.indirection_cell, .max_k = v->def.max_block};
		if (kp_varres_plan(&scene, &v->def.transform, v->def.memory_budget,
				kp_volume_bytes_per_voxel(&v->def), &vo, &vr, err) != 0) {
			kf_error_prefix(err, "volume '%s'", v->name);
			goto done;
		}
		/* each distinct position is baked once (base cells share their lattice, block faces
		 * nest) and copied to every block sample there */
		for (uint32_t c = 0; c < vr.cell_count; c++)
			n += (uint64_t)vr.k[c] * vr.k[c] * vr.k[c];
		if (n >= UINT32_MAX) {
			kf_fail(err, KF_ERR_LIMIT, "volume '%s': %llu block samples", v->name,
				(unsigned long long)n);
			goto done;
		}
		upts = kp_varres_unique_points(&vr, &map, &n, &out->points);
		out->variable = true;
		if (!upts) {
			fail_oom(err, v->name, "sample positions");
			goto done;
		}
	} else {
		kp_volume_grid(v, dims);
		pts = kp_volume_points(v, dims);
		out->points = n = (uint64_t)dims[0] * dims[1] * dims[2];
		if (!pts) {
			fail_oom(err, v->name, "voxel positions");
			goto done;
		}
	}
	if (out->points > UINT32_MAX || n > UINT32_MAX) {
		kf_fail(err, KF_ERR_LIMIT, "volume '%s': %llu points to bake", v->name,
			(unsigned long long)n);
		goto done;
	}
	/* the baked points: voxels, or the distinct positions of the blocks' samples; the fill
	 * and blending work on them, a variable layout's block samples copy them after */
	const double *bpts = upts ? upts : pts;
	shp = kf_malloc(n * 16 * sizeof *shp + 1);
	ush = upts && shp ? kf_malloc(out->points * 16 * sizeof *ush + 1) : NULL;
	invalid = shp && (ush || !upts) ? kf_malloc(out->points + 1) : NULL;
	enclosed = invalid ? kf_malloc(out->points + 1) : NULL;
	if ((!pts && !upts) || !shp || !invalid || !enclosed || (upts && !ush)) {
		fail_oom(err, v->name, "baked samples");
		goto done;
	}
	float *bsh = upts ? ush : shp;
	/* samples inside geometry (pipeline/volume/validity.h), found from the triangles before the
	 * bake: moved out where a short step along their nearest back-face ray does it (and baked
	 * there; the runtime reads them at their grid place, as Unity's virtual offset does), the
	 * rest filled from their valid neighbours after it, before blending and the seam fixup see
	 * them. Each sample may move half its spacing: the voxel's shortest edge, or the finest
	 * block interval among a variable layout's copies of the position. */
	spacing = kf_malloc(out->points * sizeof *spacing + 1);
	moved = kf_malloc(out->points * 3 * sizeof *moved + 1);
	if (!spacing || !moved) {
		fail_oom(err, v->name, "sample spacings");
		goto done;
	}
	if (upts) {
		for (uint64_t p = 0; p < out->points; p++)
			spacing[p] = INFINITY;
		uint64_t s = 0;
		for (uint32_t c = 0; c < vr.cell_count; c++) {
			uint32_t k = vr.k[c];
			double h = fmin(vr.cell_len[0], fmin(vr.cell_len[1], vr.cell_len[2])) / (k > 1 ? k - 1 : 1);
			for (uint64_t e = (uint64_t)k * k * k; e > 0; e--, s++)
				spacing[map[s]] = fmin(spacing[map[s]], h);
		}
	} else {
		double h = INFINITY;
		for (int a = 0; a < 3; a++) {
			const double *col = &v->def.transform.m[a * 4];
			double len = 2.0 * sqrt(col[0] * col[0] + col[1] * col[1] + col[2] * col[2]);
			h = fmin(h, len / (dims[a] ? dims[a] : 1));
		}
		for (uint64_t p = 0; p < out->points; p++)
			spacing[p] = h;
	}
	kp_validity_options vo = {.threads = bo->threads, .cancel = bo->cancel, .enclosed = enclosed,
		.moved = moved, .spacing = spacing, .moved_count = &out->moved, .box = &v->def.transform,
		.min_push = 2 * (bo->surfel_spacing > 0 ? bo->surfel_spacing : 0.1)};
	if (kp_validity_mark(&scene, bpts, out->points, &vo, invalid, &out->invalid, err) != 0) {
		kf_error_prefix(err, "volume '%s'", v->name);
		goto done;
	}
	/* the reflection probes it bakes: each cube's hit points are baked with the samples */
	if (kp_volume_probes(w, vi, NULL) && probe_sky(v, &psky, psky_sh, &psky_px, err) != 0)
		goto done;
	if (probe_views(w, vi, &scene, bo, &psky, out, &views, &extra, err) != 0)
		goto done;
	uint64_t all = out->points + extra;
	if (all > UINT32_MAX) {
		kf_fail(err, KF_ERR_LIMIT, "volume '%s': %llu points to bake", v->name, (unsigned long long)all);
		goto done;
	}
	if (extra) {
		double *mp = kf_reallocarray(moved, all * 3 + 1, sizeof *moved);
		uint8_t *ip = mp ? kf_realloc(invalid, all + 1) : NULL;
		if (mp)
			moved = mp;
		if (ip)
			invalid = ip;
		probe_sh = ip ? kf_mallocarray(all * 16 + 1, sizeof *probe_sh) : NULL;
		if (!probe_sh) {
			fail_oom(err, v->name, "reflection probes' points");
			goto done;
		}
		uint64_t at = out->points;
		for (uint32_t i = 0; i < out->probe_count; i++) {
			memcpy(moved + at * 3, views[i].points, (size_t)views[i].point_count * 3 * sizeof *moved);
			memset(invalid + at, 1, views[i].point_count); /* not the volume's: no estimate */
			at += views[i].point_count;
		}
	}
	/* target_error's estimate covers the samples the volume keeps: the invalid ones are
	 * replaced by the fill, whatever their gather gave */
	kp_bake_options bo_est = *bo;
	bo_est.estimate_skip = invalid;
	if (bake(&scene, moved, (uint32_t)all, &bo_est, extra ? probe_sh : bsh, &out->stats, err) != 0)
		goto done;
	if (extra)
		memcpy(bsh, probe_sh, out->points * 16 * sizeof *bsh);
	/* every probe's cube, also one whose rays all meet nothing (or backs): sky and black */
	if (out->probe_count && probe_shade(v, w, views, extra ? probe_sh + out->points * 16 : NULL,
			&psky, out, err) != 0)
		goto done;
	/* the sky light of the enclosed samples, as baked (before the fill and blending): a
	 * closed room sees none, so any is a leak (kp_volume_bake_leaks) */
	for (uint64_t p = 0; p < out->points; p++)
		if (enclosed[p]) {
			double share = bsh[p * 16 + 3] / (2 * sqrt(KF_PI)); /* an open sky's L0 is 2 sqrt(pi) */
			out->enclosed++;
			out->enclosed_sky += share;
			out->enclosed_sky_max = fmax(out->enclosed_sky_max, share);
		}
	if (out->enclosed)
		out->enclosed_sky /= (double)out->enclosed;
	if ((out->variable ? kp_fill_varres_nodes(&vr, map, out->points, bsh, invalid, &out->filled,
			err) : kp_fill_grid(dims, bsh, invalid, &out->filled, err)) != 0) {
		kf_error_prefix(err, "volume '%s'", v->name);
		goto done;
	}
	if (kp_blend_points(bpts, out->points, bsh, blend_paths, blend_count, &out->blended, err) != 0)
		goto done;
	if (upts)
		for (uint64_t s = 0; s < n; s++)
			memcpy(shp + s * 16, ush + (size_t)map[s] * 16, 16 * sizeof *shp);
	if (!out->variable) {
		if (kp_output_volume(w, vi, dims, shp, key, &out->vol, err) != 0)
			goto done;
		out->sh = shp;
		shp = NULL;
		rc = 0;
		goto done;
	}
	/* variable resolution: the atlas, its seams, layout 1 */
	out->sh = kf_malloc(vr.atlas.texels * 16 * sizeof *out->sh + 1);
	if (!out->sh) {
		fail_oom(err, v->name, "atlas");
		goto done;
	}
	kp_varres_scatter(&vr, shp, out->sh);
	out->seam_samples = kp_seam_fixup(&vr, out->sh);
	/* kp_output_volume fills names, box, formats and key (and encodes a uniform grid of the
	 * atlas's size, replaced right away by the per-block encoding) */
	if (kp_output_volume(w, vi, vr.atlas.dims, out->sh, key, &out->vol, err) != 0 ||
		kp_varres_to_volume(&vr, &out->vol, err) != 0 ||
		kf_volume_encode_blocks(&out->vol, out->sh, err) != 0) {
		kf_error_prefix(err, "volume '%s'", v->name);
		goto done;
	}
	memcpy(out->cells, vr.cells, sizeof out->cells);
	for (uint32_t c = 0; c < vr.cell_count; c++)
		out->blocks[vr.k[c]]++;
	out->waste = kp_atlas_waste(&vr.atlas);
	out->base_k = vr.base_k;
	rc = 0;
done:
	kp_bake_scene_free(&scene);
	kp_varres_free(&vr);
	free(pts);
	free(upts);
	free(shp);
	free(ush);
	free(invalid);
	free(enclosed);
	free(map);
	free(spacing);
	free(moved);
	for (uint32_t i = 0; views && i < out->probe_count; i++)
		kp_probe_view_free(&views[i]);
	free(views);
	free(probe_sh);
	free(psky_px);
	if (rc != 0)
		kp_volume_bake_free(out);
	return rc;
}

void kp_volume_bake_describe(const kp_volume_bake *b, char *buf, size_t n)
{
	const uint32_t *d = b->vol.dims;
	if (!b->variable) {
		/* the spacing baked: the box's edge (the transform maps [-1,1] onto it) over the
		 * voxels, per axis; coarser than authored only to fit memory_budget (gather.c) */
		double h = 0;
		bool coarser = false;
		for (int a = 0; a < 3; a++) {
			const double *c = &b->vol.transform.m[a * 4];
			double len = 2.0 * sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
			double hd = len / (d[a] ? d[a] : 1);
			h = hd > h ? hd : h;
			double want = b->vol.voxel_size > 0 ? ceil(len / b->vol.voxel_size - 1e-9) : 1;
			coarser |= (double)d[a] < (want < 1 ? 1 : want > 4096 ? 4096 : want);
		}
		if (coarser)
			snprintf(buf, n, "%ux%ux%u voxels of %.4g m (authored %.4g m, coarsened to fit "
				"memory_budget)", d[0], d[1], d[2], h, b->vol.voxel_size);
		else
			snprintf(buf, n, "%ux%ux%u voxels of %.4g m", d[0], d[1], d[2], h);
	} else
		snprintf(buf, n, "%ux%ux%u cells (base %u^3; 2^3 %u, 3^3 %u, 5^3 %u, 9^3 %u) in a %ux%ux%u "
			"atlas, waste %.1f%%", b->cells[0], b->cells[1], b->cells[2], b->base_k, b->blocks[2],
			b->blocks[3], b->blocks[5], b->blocks[9], d[0], d[1], d[2], 100 * b->waste);
}

void kp_volume_bake_free(kp_volume_bake *b)
{
	kf_volume_free(&b->vol);
	free(b->sh);
	for (uint32_t i = 0; b->probes && i < b->probe_count; i++)
		free(b->probes[i].rgba);
	free(b->probes);
	memset(b, 0, sizeof *b);
}

bool kp_volume_bake_leaks(const kp_volume_bake *b, char *buf, size_t n)
{
	uint64_t valid = b->points - b->invalid;
	if (valid == 0 || b->enclosed != valid || !(b->enclosed_sky > KP_LEAK_SKY))
		return false;
	snprintf(buf, n, "every sample is enclosed by geometry, yet it sees %.2f%% of the sky on average "
		"(at most %.2f%%): light leaks through a gap between its meshes", 100 * b->enclosed_sky,
		100 * b->enclosed_sky_max);
	return true;
}
