/* gather.c - builds a volume's bake input from the flattened world. */
#include "pipeline/bake/gather.h"

#include "formats/alloc.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "pipeline/bake/settings.h"
#include "pipeline/bake/surfel.h"
#include "pipeline/world/inputs.h"
#include "pipeline/common/map.h"

uint32_t kp_volume_bytes_per_voxel(const kf_gi_volume *def)
{
	uint32_t b0 = def->band0_full_float ? 16 : 8;
	uint32_t b1 = def->compression ? 3 * 4 : 3 * 16;
	return b0 + b1;
}

void kp_volume_grid(const kp_volume *v, uint32_t dims[3])
{
	kp_volume_grid_spacing(v, dims, NULL);
}

void kp_volume_grid_spacing(const kp_volume *v, uint32_t dims[3], double *spacing)
{
	double len[3];
	for (int a = 0; a < 3; a++) {
		const double *c = &v->def.transform.m[a * 4];
		len[a] = 2.0 * sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
	}
	double vs = v->def.voxel_size;
	uint64_t bpv = kp_volume_bytes_per_voxel(&v->def);
	for (;;) {
		uint64_t n = 1;
		for (int a = 0; a < 3; a++) {
			double d = ceil(len[a] / vs - 1e-9);
			dims[a] = d < 1 ? 1 : d > 4096 ? 4096 : (uint32_t)d;
			n *= dims[a];
		}
		if (n * bpv <= v->def.memory_budget || n == 1) {
			if (spacing)
				*spacing = vs;
			return;
		}
		/* coarsen: the cube root of the overshoot, then keep going in 1% steps */
		double s = cbrt((double)(n * bpv) / (double)v->def.memory_budget);
		vs *= s > 1.01 ? s : 1.01;
	}
}

double *kp_volume_points(const kp_volume *v, const uint32_t dims[3])
{
	uint64_t n = (uint64_t)dims[0] * dims[1] * dims[2];
	double *p = kf_mallocarray(n < SIZE_MAX / 3 ? (size_t)n * 3 : SIZE_MAX, sizeof *p);
	if (!p)
		return NULL;
	uint64_t o = 0;
	for (uint32_t k = 0; k < dims[2]; k++)
		for (uint32_t j = 0; j < dims[1]; j++)
			for (uint32_t i = 0; i < dims[0]; i++) {
				kf_vec3 l = kf_v3(-1 + (2.0 * i + 1) / dims[0], -1 + (2.0 * j + 1) / dims[1],
					-1 + (2.0 * k + 1) / dims[2]);
				kf_vec3 wp = kf_mat4_point(&v->def.transform, l);
				p[o++] = wp.x;
				p[o++] = wp.y;
				p[o++] = wp.z;
			}
	return p;
}

static bool tri_overlaps(const kf_aabb *r, const float p[3][3])
{
	kf_aabb b = kf_aabb_empty();
	for (int k = 0; k < 3; k++)
		kf_aabb_add(&b, kf_v3(p[k][0], p[k][1], p[k][2]));
	return kf_aabb_overlap(&b, r);
}

/* kp_gather_estimate's tally: the triangles are kept EST_CHUNK at a time and summed by
 * kp_surfel_estimate, so the estimate sees exactly the gather's triangles without holding them */
enum { EST_CHUNK = 4096 };
typedef struct gather_est {
	double spacing, area, surfels;
	uint64_t tris;
} gather_est;

static void est_flush(kp_bake_scene *s, gather_est *e)
{
	double a = 0;
	e->surfels += kp_surfel_estimate(s, e->spacing, &a);
	e->area += a;
	e->tris += s->tri_count;
	s->tri_count = 0;
}

/* The gather's running state: the scene's materials by (scene file, material), the triangles'
 * capacity */
typedef struct gather_acc {
	kp_bake_scene *out;
	kp_u64map mat_by_key;
	uint64_t tri_cap;
	gather_est *est;
	const char *what; /* names the gather in messages */
} gather_acc;

/* The scene material of primitive pr of scene file fi, added on first use: *mi. 0, or -1 with
 * err */
static int material_of(const kf_scene *sd, gather_acc *a, uint32_t fi, const kf_primitive *pr,
	uint32_t *mi, kf_error *err)
{
	kp_bake_scene *out = a->out;
	uint64_t mkey = (uint64_t)fi << 32 | (uint32_t)(pr->material + 1);
	if (kp_u64map_get(&a->mat_by_key, mkey, mi))
		return 0;
	kp_bake_material *bm = kf_reallocarray(out->materials, (size_t)out->material_count + 1, sizeof *bm);
	if (!bm)
		return kf_nomem(err, "%s: its materials", a->what);
	out->materials = bm;
	bm = &out->materials[out->material_count];
	memset(bm, 0, sizeof *bm);
	if (pr->material >= 0) {
		const kf_material *sm = &sd->materials[pr->material];
		memcpy(bm->base_color, sm->base_color, sizeof bm->base_color);
		memcpy(bm->emissive, sm->emissive, sizeof bm->emissive);
		bm->double_sided = sm->double_sided;
		bm->alpha_mode = sm->alpha_mode;
		bm->alpha_cutoff = sm->alpha_cutoff;
		const kf_texture_ref *bt = &sm->base_color_texture, *et = &sm->emissive_texture;
		if (bt->image >= 0) {
			bm->base_texture = &sd->images[bt->image];
			bm->has_base_uv = bt->has_transform;
			memcpy(bm->base_uv, bt->transform, sizeof bm->base_uv);
			bm->base_wrap[0] = bt->wrap_s;
			bm->base_wrap[1] = bt->wrap_t;
		}
		if (et->image >= 0) {
			bm->emissive_texture = &sd->images[et->image];
			bm->has_emissive_uv = et->has_transform;
			memcpy(bm->emissive_uv, et->transform, sizeof bm->emissive_uv);
			bm->emissive_wrap[0] = et->wrap_s;
			bm->emissive_wrap[1] = et->wrap_t;
		}
	} else {
		/* glTF's default material: white, rough, one-sided */
		for (int k = 0; k < 4; k++)
			bm->base_color[k] = 1;
	}
	*mi = out->material_count++;
	if (kp_u64map_put(&a->mat_by_key, mkey, *mi))
		return kf_nomem(err, "%s: its materials", a->what);
	return 0;
}

/* Appends instance in's triangles that touch reach (NULL: all of them) to a->out. 0, or -1 with
 * err (a singular transform, no memory) */
static int emit_instance(const kp_world *w, const kp_instance *in, const kf_aabb *reach,
	gather_acc *a, kf_error *err)
{
	kp_bake_scene *out = a->out;
	const kp_mesh *km = &w->meshes[in->mesh];
	const kp_file *f = &w->files[km->file];
	const kf_scene *sd = kp_world_scene_data(w, km->file, err); /* read now if summarised */
	if (!sd)
		return -1;
	const kf_mesh *m = &sd->meshes[km->mesh];
	kf_mat4 M = kp_instance_matrix(in);
	double nm[9];
	if (!kf_mat4_normal_matrix(&M, nm))
		return kf_fail(err, KF_ERR_TRANSFORM, "%s: mesh '%s' has a singular world transform",
			f->path, m->name);
	for (uint32_t pi = 0; pi < m->primitive_count; pi++) {
		const kf_primitive *pr = &m->primitives[pi];
		uint32_t mi;
		if (material_of(sd, a, km->file, pr, &mi, err))
			return -1;
		bool two = (in->flags & KP_INST_TWO_SIDED) || out->materials[mi].double_sided;
		for (uint32_t t = 0; t + 2 < pr->index_count; t += 3) {
			kp_bake_tri tri;
			for (int k = 0; k < 3; k++) {
				uint32_t vx = pr->indices[t + k];
				const float *pp = &pr->positions[3 * vx], *nn = &pr->normals[3 * vx];
				kf_vec3 wp = kf_mat4_point(&M, kf_v3(pp[0], pp[1], pp[2]));
				kf_vec3 wn = kf_v3_norm(kf_v3(nm[0] * nn[0] + nm[3] * nn[1] + nm[6] * nn[2],
					nm[1] * nn[0] + nm[4] * nn[1] + nm[7] * nn[2],
					nm[2] * nn[0] + nm[5] * nn[1] + nm[8] * nn[2]));
				tri.p[k][0] = (float)wp.x; tri.p[k][1] = (float)wp.y; tri.p[k][2] = (float)wp.z;
				tri.n[k][0] = (float)wn.x; tri.n[k][1] = (float)wn.y; tri.n[k][2] = (float)wn.z;
				memcpy(tri.uv[k], &pr->uvs[2 * vx], sizeof tri.uv[k]);
				memcpy(tri.color[k], &pr->colors[4 * vx], sizeof tri.color[k]);
			}
			if (reach && !tri_overlaps(reach, tri.p))
				continue;
			tri.material = mi;
			tri.flags = two ? KP_TRI_TWO_SIDED : 0;
			if (a->est && out->tri_count == EST_CHUNK)
				est_flush(out, a->est);
			if (out->tri_count == a->tri_cap) {
				uint64_t cap = a->tri_cap ? a->tri_cap * 2 : 1024;
				if (cap > UINT32_MAX)
					return kf_fail(err, KF_ERR_LIMIT, "%s: more than %u triangles", a->what,
						UINT32_MAX);
				kp_bake_tri *nt = kf_reallocarray(out->tris, (size_t)cap, sizeof *nt);
				if (!nt)
					return kf_nomem(err, "%s: its triangles", a->what);
				out->tris = nt;
				a->tri_cap = cap;
			}
			out->tris[out->tri_count++] = tri;
		}
	}
	return 0;
}

void kp_bake_light_of(const kp_world *w, const kp_light *l, double range, kp_bake_light *bl)
{
	const kf_light *sl = &w->files[l->file].scene->lights[l->scene_light];
	memset(bl, 0, sizeof *bl);
	bl->type = sl->type;
	bl->position[0] = l->world.m[12];
	bl->position[1] = l->world.m[13];
	bl->position[2] = l->world.m[14];
	kf_vec3 d = kf_v3_norm(kf_mat4_dir(&l->world, kf_v3(0, 0, -1)));
	bl->direction[0] = d.x;
	bl->direction[1] = d.y;
	bl->direction[2] = d.z;
	memcpy(bl->color, sl->color, sizeof bl->color);
	bl->intensity = sl->intensity;
	bl->range = isfinite(range) ? (float)range : sl->range;
	bl->cos_inner = cosf(sl->inner_cone);
	bl->cos_outer = cosf(sl->outer_cone);
}

/* A fog as the bakers see it: all of space (box NULL) or inside box applied to [-1,1]^3. */
static void bake_fog_of(const kf_fog *f, const kp_fog_box *box, kp_bake_fog *out)
{
	memset(out, 0, sizeof *out);
	out->sigma_t = f->density;
	for (int k = 0; k < 3; k++)
		out->albedo[k] = (float)f->albedo[k];
	out->height = f->falloff_height;
	out->y0 = f->falloff_base;
	if (!box)
		return;
	const kf_mat4 inv = box->inv;
	out->bounded = true;
	for (int k = 0; k < 3; k++) { /* row k of the inverse (column-major) */
		for (int j = 0; j < 3; j++)
			out->to_box[4 * k + j] = inv.m[4 * j + k];
		out->to_box[4 * k + 3] = inv.m[12 + k];
	}
	out->bounds = box->bounds;
}

/* The media of volume vi's bake: its wad's fog, then the fog boxes that reach its region
 * (kp_volume_fog_boxes' order). 0 or -1 (out of memory). */
static int gather_fog(const kp_world *w, uint32_t vi, kp_bake_scene *out, kf_error *err)
{
	const kp_volume *v = &w->volumes[vi];
	const kp_wad *wd = &w->wads[v->wad];
	bool wad_fog = wd->has_fog && wd->fog.density > 0;
	uint32_t nb = kp_volume_fog_boxes(w, vi, NULL);
	if (!wad_fog && nb == 0)
		return 0;
	uint32_t *idx = nb ? kf_mallocarray(nb, sizeof *idx) : NULL;
	out->fogs = kf_calloc((size_t)nb + 1, sizeof *out->fogs);
	if ((nb && !idx) || !out->fogs) {
		free(idx);
		return kf_nomem(err, "%s: its fog", v->name);
	}
	if (wad_fog)
		bake_fog_of(&wd->fog, NULL, &out->fogs[out->fog_count++]);
	if (nb)
		kp_volume_fog_boxes(w, vi, idx);
	for (uint32_t i = 0; i < nb; i++)
		bake_fog_of(&w->fog_boxes[idx[i]].def, &w->fog_boxes[idx[i]], &out->fogs[out->fog_count++]);
	free(idx);
	return 0;
}

/* kp_gather_scene; with est, only the triangles' tally (out holds one chunk at a time, no
 * lights) */
static int gather(const kp_world *w, const kp_index *ix, uint32_t vi, kp_bake_scene *out,
	gather_est *est, kf_error *err)
{
	memset(out, 0, sizeof *out);
	const kp_volume *v = &w->volumes[vi];
	kf_aabb region = kp_volume_region(v);
	out->region = region;
	/* the triangles of the instances that reach the region, out to where the bakers keep far
	 * surfels (settings.h KP_BAKE_FAR_EXTENT region diagonals): a ground tessellated into 2 m
	 * quads must still be ground beyond the region, as one big quad is (with only the quads
	 * touching the region, rays leaving it low saw sky: the house interior 3.7% off) */
	double ext = KP_BAKE_FAR_EXTENT * kf_v3_len(kf_v3_sub(region.hi, region.lo));
	kf_aabb reach = region;
	reach.lo = kf_v3_sub(reach.lo, kf_v3(ext, ext, ext));
	reach.hi = kf_v3_add(reach.hi, kf_v3(ext, ext, ext));
	/* canonical order (by entry hash): the bake's bytes depend on the input set, as the key */
	uint64_t *hits;
	uint64_t nhits = kp_volume_inputs(w, ix, vi, &hits);
	if (nhits == UINT64_MAX) {
		kp_bake_scene_free(out);
		return kf_nomem(err, "%s: its instances", v->name);
	}
	gather_acc a = {.out = out, .est = est, .what = v->name};
	for (uint64_t h = 0; h < nhits; h++) {
		const kp_instance *in = &w->instances[hits[h]];
		if (in->flags & KP_INST_EXCLUDED)
			continue;
		if (emit_instance(w, in, &reach, &a, err)) {
			free(hits);
			kp_u64map_free(&a.mat_by_key);
			kp_bake_scene_free(out);
			return -1;
		}
	}
	free(hits);
	kp_u64map_free(&a.mat_by_key);
	if (est) {
		est_flush(out, est);
		return 0;
	}
	uint32_t *order;
	uint32_t ln = kp_volume_lights(w, vi, &order);
	if (ln == UINT32_MAX) {
		kp_bake_scene_free(out);
		return kf_nomem(err, "%s: its lights", v->name);
	}
	if (ln) {
		out->lights = kf_mallocarray(ln, sizeof *out->lights);
		if (!out->lights) {
			free(order);
			kp_bake_scene_free(out);
			return kf_nomem(err, "%s: its lights", v->name);
		}
	}
	for (uint32_t oi = 0; oi < ln; oi++) {
		const kp_light *l = &w->lights[order[oi]];
		/* the reach the dependencies used (kp_light_range: the authored range, or where a
		 * light without one falls below the volume's light_cutoff_lux), as the bakers' range:
		 * a volume is lit by a light exactly where that light is one of its inputs */
		kp_bake_light_of(w, l, kp_light_range(w, l, v), &out->lights[out->light_count++]);
	}
	free(order);
	if (gather_fog(w, vi, out, err) != 0) {
		kp_bake_scene_free(out);
		return -1;
	}
	return 0;
}

int kp_gather_world(const kp_world *w, uint16_t skip_flags, kp_bake_scene *out, kf_error *err)
{
	memset(out, 0, sizeof *out);
	out->region = kf_aabb_empty();
	gather_acc a = {.out = out, .what = "the world"};
	for (uint64_t i = 0; i < w->instance_count; i++) {
		const kp_instance *in = &w->instances[i];
		if (in->flags & skip_flags)
			continue;
		if (emit_instance(w, in, NULL, &a, err)) {
			kp_u64map_free(&a.mat_by_key);
			kp_bake_scene_free(out);
			return -1;
		}
	}
	kp_u64map_free(&a.mat_by_key);
	for (uint32_t t = 0; t < out->tri_count; t++)
		for (int k = 0; k < 3; k++)
			kf_aabb_add(&out->region, kf_v3(out->tris[t].p[k][0], out->tris[t].p[k][1],
				out->tris[t].p[k][2]));
	return 0;
}

int kp_gather_scene(const kp_world *w, const kp_index *ix, uint32_t vi, kp_bake_scene *out,
	kf_error *err)
{
	return gather(w, ix, vi, out, NULL, err);
}

int kp_gather_estimate(const kp_world *w, const kp_index *ix, uint32_t vi, double spacing,
	double *surfels, double *area, uint64_t *tris, kf_error *err)
{
	gather_est e = {.spacing = spacing};
	kp_bake_scene s;
	int rc = gather(w, ix, vi, &s, &e, err);
	kp_bake_scene_free(&s);
	if (surfels)
		*surfels = rc == 0 ? e.surfels : 0;
	if (area)
		*area = rc == 0 ? e.area : 0;
	if (tris)
		*tris = rc == 0 ? e.tris : 0;
	return rc;
}
