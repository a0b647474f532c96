/* scenes.c - oracle test scenes (see scenes.h). */
#include "scenes.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

static bool grow(void **arr, uint32_t *cap, uint32_t need, size_t elem)
{
	if (need <= *cap)
		return true;
	uint32_t nc = *cap ? *cap * 2 : 16;
	while (nc < need)
		nc *= 2;
	void *p = realloc(*arr, (size_t)nc * elem);
	if (!p)
		return false;
	*arr = p;
	*cap = nc;
	return true;
}

uint32_t kp_oracle_add_material(kp_oracle_case *c, float r, float g, float b, float er, float eg,
	float eb, bool double_sided)
{
	kp_bake_scene *s = &c->scene;
	if (!grow((void **)&s->materials, &c->material_cap, s->material_count + 1, sizeof *s->materials)) {
		c->failed = true;
		return 0;
	}
	kp_bake_material *m = &s->materials[s->material_count];
	memset(m, 0, sizeof *m);
	m->base_color[0] = r; m->base_color[1] = g; m->base_color[2] = b; m->base_color[3] = 1;
	m->emissive[0] = er; m->emissive[1] = eg; m->emissive[2] = eb;
	m->double_sided = double_sided;
	return s->material_count++;
}

void kp_oracle_add_quad(kp_oracle_case *c, const double o[3], const double eu[3], const double ev[3],
	uint32_t material, uint32_t flags)
{
	kp_bake_scene *s = &c->scene;
	if (!grow((void **)&s->tris, &c->tri_cap, s->tri_count + 2, sizeof *s->tris)) {
		c->failed = true;
		return;
	}
	double n[3] = {eu[1] * ev[2] - eu[2] * ev[1], eu[2] * ev[0] - eu[0] * ev[2], eu[0] * ev[1] - eu[1] * ev[0]};
	double len = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
	double corner[4][3], uv[4][2] = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
	for (int k = 0; k < 3; k++) {
		corner[0][k] = o[k];
		corner[1][k] = o[k] + eu[k];
		corner[2][k] = o[k] + eu[k] + ev[k];
		corner[3][k] = o[k] + ev[k];
	}
	static const int idx[2][3] = {{0, 1, 2}, {0, 2, 3}};
	for (int t = 0; t < 2; t++) {
		kp_bake_tri *tr = &s->tris[s->tri_count++];
		memset(tr, 0, sizeof *tr);
		for (int v = 0; v < 3; v++) {
			int ci = idx[t][v];
			for (int k = 0; k < 3; k++) {
				tr->p[v][k] = (float)corner[ci][k];
				tr->n[v][k] = (float)(n[k] / len);
			}
			tr->uv[v][0] = (float)uv[ci][0];
			tr->uv[v][1] = (float)uv[ci][1];
			for (int k = 0; k < 4; k++)
				tr->color[v][k] = 1.0f;
		}
		tr->material = material;
		tr->flags = flags;
	}
}

void kp_oracle_add_box(kp_oracle_case *c, const double lo[3], const double hi[3], uint32_t material,
	bool inward)
{
	double d[3] = {hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]};
	for (int axis = 0; axis < 3; axis++) {
		int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
		for (int side = 0; side < 2; side++) {
			/* e1 x e2 points along +axis; swap them for the face that must face -axis */
			double o[3] = {lo[0], lo[1], lo[2]}, e1[3] = {0, 0, 0}, e2[3] = {0, 0, 0};
			o[axis] = side ? hi[axis] : lo[axis];
			e1[a1] = d[a1];
			e2[a2] = d[a2];
			bool plus = side == 1; /* outward normal of this face is +axis */
			if (plus != inward)
				kp_oracle_add_quad(c, o, e1, e2, material, 0);
			else
				kp_oracle_add_quad(c, o, e2, e1, material, 0);
		}
	}
}

void kp_oracle_add_light(kp_oracle_case *c, const kp_bake_light *light)
{
	kp_bake_scene *s = &c->scene;
	if (!grow((void **)&s->lights, &c->light_cap, s->light_count + 1, sizeof *s->lights)) {
		c->failed = true;
		return;
	}
	s->lights[s->light_count++] = *light;
}

void kp_oracle_add_point(kp_oracle_case *c, double x, double y, double z)
{
	if (!grow((void **)&c->points, &c->point_cap, c->point_count + 1, 3 * sizeof(double))) {
		c->failed = true;
		return;
	}
	double *p = c->points + (size_t)c->point_count++ * 3;
	p[0] = x; p[1] = y; p[2] = z;
}

void kp_oracle_set_region(kp_oracle_case *c, double margin)
{
	kf_aabb b = kf_aabb_empty();
	for (uint32_t i = 0; i < c->scene.tri_count; i++)
		for (int v = 0; v < 3; v++)
			kf_aabb_add(&b, kf_v3(c->scene.tris[i].p[v][0], c->scene.tris[i].p[v][1], c->scene.tris[i].p[v][2]));
	b.lo = kf_v3_sub(b.lo, kf_v3(margin, margin, margin));
	b.hi = kf_v3_add(b.hi, kf_v3(margin, margin, margin));
	c->scene.region = b;
}

/* Distance from p to triangle t (closest point, Ericson's Real-Time Collision Detection 5.1.5). */
static double tri_distance(const kp_bake_tri *t, kf_vec3 p)
{
	kf_vec3 a = kf_v3(t->p[0][0], t->p[0][1], t->p[0][2]);
	kf_vec3 b = kf_v3(t->p[1][0], t->p[1][1], t->p[1][2]);
	kf_vec3 cc = kf_v3(t->p[2][0], t->p[2][1], t->p[2][2]);
	kf_vec3 ab = kf_v3_sub(b, a), ac = kf_v3_sub(cc, a), ap = kf_v3_sub(p, a);
	double d1 = kf_v3_dot(ab, ap), d2 = kf_v3_dot(ac, ap);
	kf_vec3 q;
	if (d1 <= 0 && d2 <= 0) {
		q = a;
	} else {
		kf_vec3 bp = kf_v3_sub(p, b);
		double d3 = kf_v3_dot(ab, bp), d4 = kf_v3_dot(ac, bp);
		kf_vec3 cp = kf_v3_sub(p, cc);
		double d5 = kf_v3_dot(ab, cp), d6 = kf_v3_dot(ac, cp);
		double vc = d1 * d4 - d3 * d2, vb = d5 * d2 - d1 * d6, va = d3 * d6 - d5 * d4;
		if (d3 >= 0 && d4 <= d3)
			q = b;
		else if (d6 >= 0 && d5 <= d6)
			q = cc;
		else if (vc <= 0 && d1 >= 0 && d3 <= 0)
			q = kf_v3_add(a, kf_v3_scale(ab, d1 / (d1 - d3)));
		else if (vb <= 0 && d2 >= 0 && d6 <= 0)
			q = kf_v3_add(a, kf_v3_scale(ac, d2 / (d2 - d6)));
		else if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0)
			q = kf_v3_add(b, kf_v3_scale(kf_v3_sub(cc, b), (d4 - d3) / ((d4 - d3) + (d5 - d6))));
		else {
			double den = 1.0 / (va + vb + vc);
			q = kf_v3_add(a, kf_v3_add(kf_v3_scale(ab, vb * den), kf_v3_scale(ac, vc * den)));
		}
	}
	return kf_v3_len(kf_v3_sub(p, q));
}

/* A probe is kept when it is outside every solid box and min_dist from every triangle. */
static bool probe_ok(const kp_oracle_case *c, kf_vec3 p, const kf_aabb *solids, int nsolid, double min_dist)
{
	for (int i = 0; i < nsolid; i++)
		if (p.x >= solids[i].lo.x && p.x <= solids[i].hi.x && p.y >= solids[i].lo.y &&
			p.y <= solids[i].hi.y && p.z >= solids[i].lo.z && p.z <= solids[i].hi.z)
			return false;
	for (uint32_t i = 0; i < c->scene.tri_count; i++)
		if (tri_distance(&c->scene.tris[i], p) < min_dist)
			return false;
	return true;
}

static int finish(kp_oracle_case *c)
{
	if (c->failed || c->point_count == 0) {
		kp_oracle_case_free(c);
		return -1;
	}
	return 0;
}

int kp_oracle_scene_emissive_room(kp_oracle_case *c)
{
	memset(c, 0, sizeof *c);
	c->name = "emissive room";
	uint32_t grey = kp_oracle_add_material(c, 0.6f, 0.6f, 0.6f, 0, 0, 0, false);
	uint32_t white = kp_oracle_add_material(c, 0.75f, 0.75f, 0.75f, 0, 0, 0, false);
	uint32_t red = kp_oracle_add_material(c, 0.7f, 0.15f, 0.1f, 0, 0, 0, false);
	uint32_t green = kp_oracle_add_material(c, 0.12f, 0.6f, 0.15f, 0, 0, 0, false);
	uint32_t blue = kp_oracle_add_material(c, 0.25f, 0.3f, 0.65f, 0, 0, 0, false);
	uint32_t panel = kp_oracle_add_material(c, 0, 0, 0, 6.0f, 5.8f, 5.2f, false);
	/* Room x in [-2, 2], y in [0, 3], z in [-2, 2]; every wall faces in. */
	kp_oracle_add_quad(c, (double[]){-2, 0, -2}, (double[]){0, 0, 4}, (double[]){4, 0, 0}, grey, 0);   /* floor, +Y */
	kp_oracle_add_quad(c, (double[]){-2, 3, -2}, (double[]){4, 0, 0}, (double[]){0, 0, 4}, white, 0);  /* ceiling, -Y */
	kp_oracle_add_quad(c, (double[]){-2, 0, -2}, (double[]){0, 3, 0}, (double[]){0, 0, 4}, red, 0);    /* left x=-2, +X */
	kp_oracle_add_quad(c, (double[]){2, 0, -2}, (double[]){0, 0, 4}, (double[]){0, 3, 0}, green, 0);   /* right x=2, -X */
	kp_oracle_add_quad(c, (double[]){-2, 0, -2}, (double[]){4, 0, 0}, (double[]){0, 3, 0}, grey, 0);   /* back z=-2, +Z */
	/* Front wall z = 2 facing -Z, with a window x in [-0.6, 0.6], y in [1, 2]. */
	kp_oracle_add_quad(c, (double[]){-2, 0, 2}, (double[]){0, 3, 0}, (double[]){1.4, 0, 0}, grey, 0);
	kp_oracle_add_quad(c, (double[]){0.6, 0, 2}, (double[]){0, 3, 0}, (double[]){1.4, 0, 0}, grey, 0);
	kp_oracle_add_quad(c, (double[]){-0.6, 0, 2}, (double[]){0, 1, 0}, (double[]){1.2, 0, 0}, grey, 0);
	kp_oracle_add_quad(c, (double[]){-0.6, 2, 2}, (double[]){0, 1, 0}, (double[]){1.2, 0, 0}, grey, 0);
	/* Emissive panel just under the ceiling, facing down. */
	kp_oracle_add_quad(c, (double[]){-0.75, 2.98, -0.75}, (double[]){1.5, 0, 0}, (double[]){0, 0, 1.5}, panel, 0);
	kf_aabb box = {{0.3, 0.0, -1.1}, {1.1, 0.8, -0.3}};
	kp_oracle_add_box(c, (double[]){box.lo.x, box.lo.y, box.lo.z}, (double[]){box.hi.x, box.hi.y, box.hi.z},
		blue, false);
	kp_oracle_set_region(c, 0.5);
	for (double x = -1.75; x < 2; x += 0.5)
		for (double y = 0.25; y < 3; y += 0.5)
			for (double z = -1.75; z < 2; z += 0.5)
				if (probe_ok(c, kf_v3(x, y, z), &box, 1, 0.3))
					kp_oracle_add_point(c, x, y, z);
	return finish(c);
}

int kp_oracle_scene_sun_court(kp_oracle_case *c)
{
	memset(c, 0, sizeof *c);
	c->name = "sun court";
	uint32_t floor_m = kp_oracle_add_material(c, 0.55f, 0.45f, 0.35f, 0, 0, 0, false);
	uint32_t wall = kp_oracle_add_material(c, 0.6f, 0.6f, 0.55f, 0, 0, 0, false);
	uint32_t brick = kp_oracle_add_material(c, 0.65f, 0.3f, 0.2f, 0, 0, 0, false);
	uint32_t stone = kp_oracle_add_material(c, 0.4f, 0.42f, 0.45f, 0, 0, 0, false);
	/* Floor x, z in [-6, 6] at y = 0 facing up; walls 3 m high on the north (z = -6),
	 * west (x = -6) and east (x = 6) sides, facing in; the south (z = 6) is open. */
	kp_oracle_add_quad(c, (double[]){-6, 0, -6}, (double[]){0, 0, 12}, (double[]){12, 0, 0}, floor_m, 0);
	kp_oracle_add_quad(c, (double[]){-6, 0, -6}, (double[]){12, 0, 0}, (double[]){0, 3, 0}, brick, 0);
	kp_oracle_add_quad(c, (double[]){-6, 0, -6}, (double[]){0, 3, 0}, (double[]){0, 0, 12}, wall, 0);
	kp_oracle_add_quad(c, (double[]){6, 0, -6}, (double[]){0, 0, 12}, (double[]){0, 3, 0}, wall, 0);
	kf_aabb pillar = {{-1.5, 0, -1.5}, {-0.5, 2, -0.5}};
	kp_oracle_add_box(c, (double[]){pillar.lo.x, pillar.lo.y, pillar.lo.z},
		(double[]){pillar.hi.x, pillar.hi.y, pillar.hi.z}, stone, false);
	/* The sun 40 degrees above the horizon, from the south-east: it travels north-west and
	 * down, so the east wall and the pillar cast shadows on the floor. */
	double el = 40 * 3.14159265358979323846 / 180, az = 3.14159265358979323846 / 4;
	kp_bake_light sun = {.type = KF_LIGHT_DIRECTIONAL, .color = {1.0f, 0.95f, 0.85f}, .intensity = 5};
	sun.direction[0] = -cos(el) * sin(az);
	sun.direction[1] = -sin(el);
	sun.direction[2] = -cos(el) * cos(az);
	kp_oracle_add_light(c, &sun);
	kp_bake_light lamp = {.type = KF_LIGHT_POINT, .position = {3, 1.8, -4}, .color = {1.0f, 0.7f, 0.4f},
		.intensity = 8, .range = 8};
	kp_oracle_add_light(c, &lamp);
	kp_oracle_set_region(c, 1.0);
	for (double x = -4.5; x < 5; x += 1.5)
		for (double y = 0.5; y < 3; y += 1.0)
			for (double z = -4.5; z < 5; z += 1.5)
				if (probe_ok(c, kf_v3(x, y, z), &pillar, 1, 0.3))
					kp_oracle_add_point(c, x, y, z);
	return finish(c);
}

void kp_oracle_case_free(kp_oracle_case *c)
{
	free(c->scene.tris);
	free(c->scene.materials);
	free(c->scene.lights);
	free(c->points);
	memset(c, 0, sizeof *c);
}

int kp_oracle_scene_fog_room(kp_oracle_case *c, kp_bake_fog *fog, double lo[3], double hi[3])
{
	memset(c, 0, sizeof *c);
	c->name = "fog room";
	uint32_t m = kp_oracle_add_material(c, 0.5f, 0.5f, 0.5f, 0, 0, 0, false);
	const double blo[3] = { -2, 0, -2 }, bhi[3] = { 2, 3, 2 };
	/* floor and walls, fronts inward */
	kp_oracle_add_quad(c, (double[]){ -2, 0, -2 }, (double[]){ 0, 0, 4 }, (double[]){ 4, 0, 0 }, m, 0);
	kp_oracle_add_quad(c, (double[]){ -2, 0, -2 }, (double[]){ 4, 0, 0 }, (double[]){ 0, 3, 0 }, m, 0);
	kp_oracle_add_quad(c, (double[]){ -2, 0, 2 }, (double[]){ 0, 3, 0 }, (double[]){ 4, 0, 0 }, m, 0);
	kp_oracle_add_quad(c, (double[]){ -2, 0, -2 }, (double[]){ 0, 3, 0 }, (double[]){ 0, 0, 4 }, m, 0);
	kp_oracle_add_quad(c, (double[]){ 2, 0, -2 }, (double[]){ 0, 0, 4 }, (double[]){ 0, 3, 0 }, m, 0);
	/* the roof, facing down, around the opening x, z in [-1.5, 0.5] x [-1, 1] */
	const double y = 3;
	kp_oracle_add_quad(c, (double[]){ -2, y, -2 }, (double[]){ 4, 0, 0 }, (double[]){ 0, 0, 1 }, m, 0);
	kp_oracle_add_quad(c, (double[]){ -2, y, 1 }, (double[]){ 4, 0, 0 }, (double[]){ 0, 0, 1 }, m, 0);
	kp_oracle_add_quad(c, (double[]){ -2, y, -1 }, (double[]){ 0.5, 0, 0 }, (double[]){ 0, 0, 2 }, m, 0);
	kp_oracle_add_quad(c, (double[]){ 0.5, y, -1 }, (double[]){ 1.5, 0, 0 }, (double[]){ 0, 0, 2 }, m, 0);
	kp_bake_light sun = { .type = KF_LIGHT_DIRECTIONAL, .direction = { 0.5, -0.866, 0.0 },
		.color = { 1, 1, 1 }, .intensity = 20 };
	kp_oracle_add_light(c, &sun);
	for (int i = 0; i < 3; i++)
		for (int j = 0; j < 3; j++)
			for (int k = 0; k < 3; k++)
				kp_oracle_add_point(c, -1.3 + 1.3 * i, 0.6 + 0.9 * j, -1.3 + 1.3 * k);
	kp_oracle_set_region(c, 0.5);
	*fog = (kp_bake_fog){ .sigma_t = 0.35, .albedo = { 0.9f, 0.75f, 0.6f }, .bounded = true };
	for (int k = 0; k < 3; k++) {
		double half = 0.5 * (bhi[k] - blo[k]), mid = 0.5 * (bhi[k] + blo[k]);
		fog->to_box[4 * k + k] = 1 / half;
		fog->to_box[4 * k + 3] = -mid / half;
		lo[k] = blo[k];
		hi[k] = bhi[k];
	}
	fog->bounds = (kf_aabb){ { blo[0], blo[1], blo[2] }, { bhi[0], bhi[1], bhi[2] } };
	if (c->failed) {
		kp_oracle_case_free(c);
		return -1;
	}
	return 0;
}
