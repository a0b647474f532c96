/* lists.h - ray directions and the per-direction orthographic surfel lists (the seed: "for
 * each ray we build an orthographic projection around the area we care about. We project each
 * surfel to a texture where each texel is the head pointer of a linked list ... sort").
 *
 * On the CPU a texel's "linked list" is a run of a counting sort by texel, each run sorted by
 * a 64-bit key: depth along the direction, then which way the surfel faces, then its index.
 * The facing bit is the seed's "bit hacking to guarantee proper sort ordering" for a
 * two-sided pair at one depth: the side facing -d sorts first, so each side's neighbour in the
 * direction it faces lies in its own half-space. The key is a total order, so the lists do
 * not depend on how they were filled. */
#ifndef KILN_LISTS_H
#define KILN_LISTS_H

#include <stdint.h>

#include "formats/error.h"
#include "formats/linalg.h"
#include "pipeline/bake/surfel.h"

#ifdef __cplusplus
extern "C" {
#endif

/* How much wider than its box a footprint is to a ray, relative to the largest coordinate of
 * its centre: 4 float epsilons (0.5 mm 1 km from the origin, where a float's ulp is 0.06 mm).
 * The same in the Vulkan walk (shaders/bake_common.glsl first_hit). */
#define KP_FOOTPRINT_SLACK (4.0 * 1.1920928955078125e-07)

/* What a surfel or point sees along one direction, when not a surfel index. */
enum { KP_LINK_SKY = -1, KP_LINK_BLACK = -2 };

/* n unit directions (3 doubles each): a spherical Fibonacci set on the z >= 0 hemisphere
 * (point i: z = (i + 0.5) / n, golden-angle longitudes), so that with each direction's
 * opposite the 2n samples are the equal-area Fibonacci set of 2n points; the whole set
 * rotated by a uniform random rotation drawn from seed (splitmix64, so the same on every
 * machine). Direction j is point i_j, the rank of frac(j (sqrt 5 - 1) / 2) among those of the
 * n directions: the first L of them are spread over the hemisphere, not a band of it. */
void kp_directions(uint32_t n, uint64_t seed, double *dirs);

/* A uniform random rotation matrix (row-major) drawn from seed: kp_directions' rotation. */
void kp_random_rotation(uint64_t seed, double r[9]);

/* The orthographic grid of one direction. */
typedef struct kp_list_grid {
	double d[3], u[3], v[3]; /* direction and the texel axes, orthonormal */
	double u0, v0;           /* grid origin along u and v: the bounds' minimum less a jitter */
	double texel;            /* texel size, metres */
	uint32_t w, h;
} kp_list_grid;

/* Upper bound of w * h over all directions for bounds and texel (the bounds' diameter). */
uint64_t kp_list_grid_max_texels(const kf_aabb *bounds, double texel);

/* Sets up the grid of direction d covering bounds, with a sub-texel jitter drawn from
 * (seed, dir_index): different directions alias at different places, so texel aliasing
 * averages out over directions instead of printing one grid into the result. */
void kp_list_grid_init(kp_list_grid *g, const double d[3], const kf_aabb *bounds, double texel,
	uint64_t seed, uint32_t dir_index);

/* A surfel as the walks read it: everything a candidate test touches in one 36-byte record
 * (the walks' cost is memory traffic: four scattered array reads per candidate before). */
enum { KP_LIST_REC_PARTIAL = 4 };

typedef struct kp_list_rec {
	float p[3], n[3]; /* footprint box centre on the surfel's plane, unit normal (kp_surfels cell,
	                     normal) */
	float half[2];    /* the box's half extents along the sampling plane's axes */
	uint32_t axis;    /* KP_SURFEL_AXIS: the sampling plane's normal axis, | KP_LIST_REC_PARTIAL
	                     when the footprint is the cell's part on the surface's side of its
	                     open edges */
} kp_list_rec;

/* A texel with many SMALL entries (footprint boxes under KP_LIST_SMALL of a texel: the
 * partial surfels of a dense little mesh, thousands in one texel) keeps them apart in a
 * k x k grid over their union box, each in every cell its box touches; its other (big)
 * entries stay in one list. A walk visits the big list and the one small cell under the ray
 * and keeps the better hit, so it no longer scans the whole cluster (quadratic per texel). */
typedef struct kp_list_split {
	uint32_t big_b, big_e; /* big entries: sub[big_b .. big_e), key order */
	float big_reach;       /* reach (below) over the big entries */
	uint32_t k;            /* small grid cells per side */
	uint32_t cell;         /* cell c's run: sub[sub_start[cell + c] .. sub_start[cell + c + 1]) */
	double u0, v0, cu, cv; /* small grid origin and cell size, texel units from the grid origin */
} kp_list_split;

/* One worker's list storage, reused for every direction it builds. */
typedef struct kp_lists {
	uint32_t *start;     /* texel t's run is keys[start[t] .. start[t + 1]) */
	uint64_t *keys;      /* (depth key << 32) | (n.d > 0) << 31 | surfel index */
	uint32_t *home;      /* each surfel's home texel: the one its ray origin (centroid)
	                        projects into */
	uint32_t *box;       /* scratch: each surfel's footprint texel box x0, y0, x1, y1 */
	float *reach;        /* per texel: the largest depth extent (along d) of a footprint in
	                        its list from that footprint's centre, metres: how far a walk
	                        must look behind a centre depth (per texel, so the few large far
	                        surfels lengthen only the walks of the texels they cover) */
	float *sreach;       /* scratch: each surfel's depth extent */
	uint64_t *skey;      /* each surfel's key; sorted copy in skey_sorted (radix scratch tmp) */
	uint64_t *skey_sorted, *skey_tmp;
	double *fbox;        /* each surfel's footprint box in texel units: u0, u1, v0, v1, and its
	                        ray origin u, v (6 doubles) */
	kp_list_rec *rec;    /* per surfel, filled on the first build */
	float *rad;          /* per surfel, with rec: a bound of its footprint's projected reach */
	uint32_t *split_of;  /* per texel: index into split, or UINT32_MAX */
	kp_list_split *split;
	uint32_t split_count, split_cap;
	uint64_t *sub;       /* split texels' big lists and small cells */
	uint32_t *sub_start;
	float *sub_reach;    /* per small cell */
	uint64_t sub_count, sub_cap;
	uint32_t cell_count, cell_cap;
	uint64_t texel_cap, key_cap;
	uint32_t surfel_cap;
	int rec_ready;
	const kp_surfels *s; /* the surfels of the last build (footprint records, surfaces) */
	uint8_t *want;       /* kp_lists_build_for_points: the texels that hold a point, and per
	                        grid row the start of its columns in want_col (h + 1 entries) */
	uint32_t *want_row, *want_col;
} kp_lists;

/* Allocates storage for grids of up to max_texels and `surfels` surfels; 0 or -1 with err. */
int kp_lists_alloc(kp_lists *l, uint64_t max_texels, uint32_t surfels, kf_error *err);

/* Releases a kp_lists and zeroes it. */
void kp_lists_free(kp_lists *l);

/* Projects every surfel's footprint (surfel.h: within its box, a rectangle of its sampling
 * plane lifted onto its plane) into g: the surfel joins the list of every texel the box's
 * projected bounding box touches, so a surface's lists have no holes at any texel size (no sky leaks).
 * Each list is sorted by key (box centre depth, facing, index). Returns 0, or -1 when the
 * entries do not fit in memory (the lists are then unusable). */
int kp_lists_build(kp_lists *l, const kp_list_grid *g, const kp_surfels *s);

/* kp_lists_build for kp_lists_link_points alone: lists only in the texels that hold one of
 * the count points, with only the surfels that reach them (the final gather's many
 * directions then cost a pass over the surfels each, not a sort of all of them). The links
 * of those points are the same as after kp_lists_build. Returns 0, or -1 as kp_lists_build
 * (out of memory; the lists are then unusable, l still freeable). */
int kp_lists_build_for_points(kp_lists *l, const kp_list_grid *g, const kp_surfels *s,
	const double *points, uint32_t count);

/* For every surfel, what the ray from its centroid along the direction its normal faces (+d
 * when n.d > 0, else -d) hits first: among the list of the texel the ray runs through, the
 * surfel whose plane the ray crosses nearest ahead at a point inside that surfel's footprint
 * (kp_surfel_covers). Being in the list only means the footprint's box overlaps the texel; the
 * exact footprint test is what keeps edges from fattening and seams from leaking. Crossings
 * nearer than near_eps metres are rounding and ignored; so are those nearer than plane_eps on
 * the receiver's own surface (a plane cannot occlude itself; rounding can put its neighbours a
 * hair ahead). The hit is that surfel's index if it faces the receiver, KP_LINK_BLACK if it
 * shows its back (or the receiver has n.d == 0: no weight), KP_LINK_SKY if the ray hits
 * nothing. out has s->count entries. */
void kp_lists_link_surfels(const kp_lists *l, const kp_list_grid *g, const kp_surfels *s,
	double near_eps, double plane_eps, int32_t *out);

/* For every point, what the rays from it towards +d (out[2i]) and towards -d (out[2i + 1])
 * hit first, by the same exact footprint test (crossings nearer than near_eps are ignored): a
 * surfel index if it faces the point, KP_LINK_BLACK if it shows its back, KP_LINK_SKY if
 * none. */
void kp_lists_link_points(const kp_lists *l, const kp_list_grid *g, const kp_surfels *s,
	const double *points, uint32_t count, double near_eps, int32_t *out);

#ifdef __cplusplus
}
#endif
#endif
