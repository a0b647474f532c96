/* scenes.h - test scenes for oracle comparisons (path tracer vs the bakers), built in code
 * so every test that compares light uses the same geometry and the same probe points.
 *
 * A kp_oracle_case owns its arrays (malloc'd; kp_oracle_case_free releases them: tris,
 * materials, lights, points). Units: metres, glTF axes (+Y up). */
#ifndef KILN_ORACLE_SCENES_H
#define KILN_ORACLE_SCENES_H

#include <stdbool.h>
#include <stdint.h>

#include "pipeline/bake/bake.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct kp_oracle_case {
	const char *name;        /* static string */
	kp_bake_scene scene;
	double *points;          /* 3 per probe point, world */
	uint32_t point_count;
	uint32_t tri_cap, material_cap, light_cap, point_cap; /* builder capacities */
	bool failed;             /* set by a builder call whose allocation failed */
} kp_oracle_case;

/* Adds a Lambertian material (linear albedo rgb, emitted radiance e); returns its index. */
uint32_t kp_oracle_add_material(kp_oracle_case *c, float r, float g, float b, float er, float eg,
	float eb, bool double_sided);

/* Adds the parallelogram corner, corner+eu, corner+eu+ev, corner+ev as two triangles whose
 * front (vertex normals) faces eu x ev; uv spans [0,1]^2, vertex colours 1. */
void kp_oracle_add_quad(kp_oracle_case *c, const double corner[3], const double eu[3],
	const double ev[3], uint32_t material, uint32_t flags);

/* Adds the six faces of the box [lo, hi], fronts outward (inward = false) or inward. */
void kp_oracle_add_box(kp_oracle_case *c, const double lo[3], const double hi[3], uint32_t material,
	bool inward);

void kp_oracle_add_light(kp_oracle_case *c, const kp_bake_light *light);
void kp_oracle_add_point(kp_oracle_case *c, double x, double y, double z);

/* Sets scene.region to the triangles' bounds grown by margin metres. */
void kp_oracle_set_region(kp_oracle_case *c, double margin);

/* "emissive room": a 4 x 3 x 4 m room (one-sided walls facing in: grey floor and back wall,
 * white ceiling, red left and green right wall), a 1.5 x 1.5 m emissive ceiling panel
 * (radiance 6), a 1.2 x 1.0 m window in the front wall (so A is not 0 inside) and a small
 * blue box on the floor. Probes: 0.5 m grid of voxel centres at least 0.3 m from every
 * surface. Returns 0, or -1 if memory ran out (*c is then freed). */
int kp_oracle_scene_emissive_room(kp_oracle_case *c);

/* "sun court": a 12 x 12 m floor with 3 m walls on three sides (no roof, south open), a
 * 1 x 2 x 1 m pillar, a directional sun (5 lux, 40 degrees up) and a point light (8 cd,
 * range 8 m). Probes: 1.5 m grid, heights 0.5, 1.5, 2.5 m, at least 0.3 m from surfaces. */
int kp_oracle_scene_sun_court(kp_oracle_case *c);

/* "fog room": a dark 4 x 3 x 4 m room (grey one-sided walls facing in, albedo 0.5), a 2 x 2 m
 * opening in its roof, a sun (20 lux) through it 30 degrees off the vertical, the room's inside
 * [lo, hi] a fog box (*fog: extinction 0.35/m, albedo 0.9 / 0.75 / 0.6, homogeneous); the path
 * tracer's medium takes the same values and box. Probes: 27, a 1.3 x 0.9 x 1.3 m grid. */
int kp_oracle_scene_fog_room(kp_oracle_case *c, kp_bake_fog *fog, double lo[3], double hi[3]);
void kp_oracle_case_free(kp_oracle_case *c);

#ifdef __cplusplus
}
#endif
#endif
