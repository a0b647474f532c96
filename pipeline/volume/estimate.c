/* estimate.c - a GI volume's bake before it starts: grid, samples, surfels, cells, memory and
 * debug images, and the limits kiln check refuses it by (estimate.h). */
#include "pipeline/volume/estimate.h"
#include "pipeline/volume/volbake.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "pipeline/bake/gather.h"
#include "pipeline/bake/surfel.h"
#include "pipeline/volume/varres.h"

/* The CPU baker's budget for the per-direction links (pipeline/bake/cpu/bake_cpu.c
 * DEFAULT_LINK_BUDGET): past it the lists are rebuilt per pass instead of kept. */
#define EST_LINK_BUDGET (UINT64_C(512) << 20)

static uint64_t sat_mul(uint64_t a, uint64_t b)
{
	return b && a > UINT64_MAX / b ? UINT64_MAX : a * b;
}

static uint64_t sat_add(uint64_t a, uint64_t b)
{
	return a > UINT64_MAX - b ? UINT64_MAX : a + b;
}

/* res.png of a grid of cells (pipeline/volume/varres.c res_png): every z layer a slice of
 * nc[0] x nc[1] cells at KP_RES_PNG_SCALE pixels, side by side with a 1-pixel line between */
static void res_png_size(const uint32_t nc[3], uint64_t *w, uint64_t *h, uint64_t *bytes)
{
	*w = (uint64_t)nc[2] * ((uint64_t)nc[0] * KP_RES_PNG_SCALE + 1) - 1;
	*h = (uint64_t)nc[1] * KP_RES_PNG_SCALE;
	*bytes = sat_mul(sat_mul(*w, *h), 3);
}

static bool png_fits(uint64_t w, uint64_t h, uint64_t bytes)
{
	return w <= KP_MAX_PNG_SIDE && h <= KP_MAX_PNG_SIDE && bytes <= KP_MAX_DEBUG_IMAGE_BYTES;
}

int kp_volume_estimate_of(const kp_world *w, const kp_index *ix, uint32_t vi,
	kp_volume_estimate *e, kf_error *err)
{
	memset(e, 0, sizeof *e);
	const kp_volume *v = &w->volumes[vi];
	e->variable = v->def.variable_resolution;
	e->bytes_per_voxel = kp_volume_bytes_per_voxel(&v->def);
	for (int a = 0; a < 3; a++) {
		const double *c = &v->def.transform.m[a * 4];
		e->box[a] = 2.0 * sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
	}
	uint32_t png_cells[3];
	double png_len[3];
	if (e->variable) {
		/* kp_varres_plan's grid: the cells asked for (merging under a tight budget only
		 * makes fewer) */
		e->cell_size = v->def.indirection_cell > 0 ? v->def.indirection_cell : KP_VARRES_CELL;
		kp_varres_grid(&v->def.transform, v->def.indirection_cell, e->cells, e->cell_len);
		e->cell_count = (uint64_t)e->cells[0] * e->cells[1] * e->cells[2];
		/* the layout's bytes: atlas texels x bytes per voxel + 4 per cell, within the budget */
		uint64_t idx = 4 * e->cell_count;
		e->samples = v->def.memory_budget > idx ? (v->def.memory_budget - idx) / e->bytes_per_voxel : 0;
		e->mem_textures = sat_add(sat_mul(e->samples, e->bytes_per_voxel), idx);
		memcpy(png_cells, e->cells, sizeof png_cells);
		/* the slices show the atlas: one pixel a texel */
		e->exr_bytes = sat_mul(e->samples, 12);
	} else {
		kp_volume_grid_spacing(v, e->dims, &e->spacing);
		for (int a = 0; a < 3; a++)
			e->voxel[a] = e->box[a] / e->dims[a];
		e->samples = (uint64_t)e->dims[0] * e->dims[1] * e->dims[2];
		e->mem_textures = sat_mul(e->samples, e->bytes_per_voxel);
		/* a uniform volume's res.png: its box on the cells of the default edge */
		kp_varres_grid(&v->def.transform, KP_VARRES_CELL, png_cells, png_len);
		e->exr_w = (uint64_t)e->dims[0] * e->dims[2];
		e->exr_h = e->dims[1];
		e->exr_bytes = sat_mul(sat_mul(e->exr_w, e->exr_h), 12);
	}
	res_png_size(png_cells, &e->png_w, &e->png_h, &e->png_bytes);
	/* the bake's options: kp_volume_bake_options (surfel_spacing and rays, merged defaults) */
	e->surfel_spacing = kp_volume_surfel_spacing(v);
	if (ix && kp_gather_estimate(w, ix, vi, e->surfel_spacing, &e->surfels, &e->surface, &e->tris,
			err) != 0) {
		kf_error_prefix(err, "volume '%s'", v->name);
		return -1;
	}
	uint64_t rays = v->bake.rays ? v->bake.rays : 512;
	double S = e->surfels < 1e18 ? ceil(e->surfels) : 1e18;
	e->mem_samples = sat_mul(e->samples, KP_EST_SAMPLE_BYTES);
	double sb = S * KP_EST_SURFEL_BYTES;
	e->mem_surfels = sb < 1.8e19 ? (uint64_t)sb : UINT64_MAX;
	e->mem_tris = sat_mul(e->tris, sizeof(kp_bake_tri));
	uint64_t links = sat_mul(sat_mul(4, sat_add((uint64_t)S, sat_mul(2, e->samples))), rays);
	e->mem_links = links < EST_LINK_BUDGET ? links : EST_LINK_BUDGET;
	e->memory = sat_add(sat_add(sat_add(e->mem_textures, e->mem_samples),
		sat_add(e->mem_surfels, e->mem_tris)), e->mem_links);
	return 0;
}

double kp_surfel_spacing_fit(double spacing, double surfels)
{
	/* as kp_surfelize_far's message: rounded up to three significant digits */
	double raw = spacing * sqrt(surfels / KP_MAX_SURFELS) * 1.001;
	double unit = pow(10, floor(log10(raw)) - 2);
	return ceil(raw / unit) * unit;
}

/* The indirection_cell (rounded up to centimetres) at which res.png fits, or 0 when none does
 * below the box's longest edge. */
static double res_png_cell_fit(const kp_volume *v, double cs)
{
	double longest = 0;
	for (int a = 0; a < 3; a++) {
		const double *c = &v->def.transform.m[a * 4];
		longest = fmax(longest, 2.0 * sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]));
	}
	for (int i = 0; i < 100000 && cs <= 2 * longest; i++) {
		double x = ceil(cs * 100) / 100;
		uint32_t nc[3];
		double len[3];
		uint64_t pw, ph, pb;
		kp_varres_grid(&v->def.transform, x, nc, len);
		res_png_size(nc, &pw, &ph, &pb);
		if (png_fits(pw, ph, pb))
			return x;
		cs *= 1.01;
	}
	return 0;
}

void kp_volume_error_at(const kp_world *w, uint32_t vi, kf_error *err)
{
	const kp_volume *v = &w->volumes[vi];
	const char *path = v->loc.path ? v->loc.path : w->files[v->file].path;
	if (v->loc.line > 0 && v->loc.col > 0)
		kf_error_prefix(err, "%s:%d:%d: volume '%s/%s'", path, v->loc.line, v->loc.col,
			w->wads[v->wad].name, v->name);
	else if (v->loc.line > 0)
		kf_error_prefix(err, "%s:%d: volume '%s/%s'", path, v->loc.line, w->wads[v->wad].name, v->name);
	else
		kf_error_prefix(err, "%s: volume '%s/%s'", path, w->wads[v->wad].name, v->name);
}

int kp_volume_check_limit(const kp_world *w, uint32_t vi, const kp_volume_estimate *e,
	kp_volume_limit which, kf_error *err)
{
	const kp_volume *v = &w->volumes[vi];
	const char *path = v->loc.path ? v->loc.path : w->files[v->file].path;
	char vol[600];
	snprintf(vol, sizeof vol, "volume '%s/%s'", w->wads[v->wad].name, v->name);
#define LIMIT_FAIL(...) kf_fail_at(err, KF_ERR_LIMIT, path, v->loc.line, v->loc.col, __VA_ARGS__)
	switch (which) {
	case KP_LIMIT_SURFELS:
		if (!(e->surfels > KP_MAX_SURFELS))
			return 0;
		/* kp_surfelize_far's wording */
		return LIMIT_FAIL("%s: about %.3g surfels (%.4g m^2 of surface in the region at "
			"surfel_spacing %g m), over the %u allowed: set surfel_spacing to %g m or more", vol,
			e->surfels, e->surface, e->surfel_spacing, KP_MAX_SURFELS,
			kp_surfel_spacing_fit(e->surfel_spacing, e->surfels));
	case KP_LIMIT_CELLS: {
		if (!e->variable || e->cell_count <= KP_VARRES_MAX_CELLS)
			return 0;
		/* kp_varres_plan's wording and suggestion */
		double box = e->box[0] * e->box[1] * e->box[2];
		double fit = ceil(cbrt(box / KP_VARRES_MAX_CELLS) * 1.01 * 100) / 100;
		return LIMIT_FAIL("%s: variable resolution: a %g x %g x %g m box needs %u x %u x %u "
			"indirection cells (%llu) at indirection_cell %g m, over the %u allowed: set "
			"indirection_cell to %g m or more", vol, e->box[0], e->box[1], e->box[2], e->cells[0],
			e->cells[1], e->cells[2], (unsigned long long)e->cell_count, e->cell_size,
			KP_VARRES_MAX_CELLS, fit);
	}
	case KP_LIMIT_RES_PNG: {
		if (png_fits(e->png_w, e->png_h, e->png_bytes))
			return 0;
		char over[200];
		if (e->png_w > KP_MAX_PNG_SIDE || e->png_h > KP_MAX_PNG_SIDE)
			snprintf(over, sizeof over, "over the %u pixels a side a PNG may have", KP_MAX_PNG_SIDE);
		else
			snprintf(over, sizeof over, "over the %llu bytes allowed",
				(unsigned long long)KP_MAX_DEBUG_IMAGE_BYTES);
		char fix[300];
		double fit = e->variable ? res_png_cell_fit(v, e->cell_size) : 0;
		if (fit > 0)
			snprintf(fix, sizeof fix, "set indirection_cell to %g m or more", fit);
		else
			snprintf(fix, sizeof fix, "split the box into smaller volumes (a uniform volume is "
				"drawn on %g m cells, %u pixels each, its z layers side by side)", KP_VARRES_CELL,
				KP_RES_PNG_SCALE);
		return LIMIT_FAIL("%s: its debug image %s.res.png would be %llu x %llu pixels (%llu "
			"bytes), %s: %s", vol, v->name, (unsigned long long)e->png_w,
			(unsigned long long)e->png_h, (unsigned long long)e->png_bytes, over, fix);
	}
	case KP_LIMIT_EXR:
		if (e->exr_bytes <= KP_MAX_DEBUG_IMAGE_BYTES && e->exr_w <= INT32_MAX)
			return 0;
		return LIMIT_FAIL("%s: its debug slices %s.band0.exr and .skyvis.exr would take %llu "
			"bytes each, over the %llu allowed: set a smaller memory_budget", vol, v->name,
			(unsigned long long)e->exr_bytes, (unsigned long long)KP_MAX_DEBUG_IMAGE_BYTES);
	default:
		return 0;
	}
#undef LIMIT_FAIL
}
