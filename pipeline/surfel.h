/* surfel.h - the surfel cloud: every triangle of a bake scene sampled on a regular grid, the
 * seed's "shrink-wrap all the geometry into a cloud of surfels" done on the CPU.
 *
 * Structure of arrays (the list stages touch only pos/normal; a GPU backend uploads the
 * arrays as they are). Set by kp_surfelize, released by kp_surfels_free. */
#ifndef KILN_SURFEL_H
#define KILN_SURFEL_H

#include <signal.h>
#include <stdbool.h>
#include <stdint.h>

#include "../formats/error.h"
#include "bake.h"

#ifdef __cplusplus
extern "C" {
#endif

enum {
	KP_SURFEL_TWO_SIDED = 1u << 0, /* one of a pair at one place with opposite normals */
	KP_SURFEL_BACK = 1u << 1,      /* the pair's second: normal against the vertex normals */
	KP_SURFEL_CENTROID = 1u << 2,  /* the triangle held no grid point: one at its centroid */
	KP_SURFEL_AXIS_SHIFT = 3,      /* bits 3-4: the world axis (0 x, 1 y, 2 z) normal to the
	                                  sampling plane, i.e. the normal's dominant axis */
	KP_SURFEL_AXIS_MASK = 3u << 3,
	KP_SURFEL_EDGE = 1u << 5,      /* a grid surfel near its triangle's edge (its cell and the
	                                  eight around it not wholly inside): half is the spacing
	                                  (twice its cell's), and its footprint is the triangle's
	                                  part of its cell and, within that grown square, of every
	                                  neighbour cell whose centre lies outside the triangle (the
	                                  strip up to the edge that no grid point's cell reaches);
	                                  nothing past the edge (pipeline/lists.c edge_covers) */
};

/* The world axis normal to surfel i's sampling plane. */
#define KP_SURFEL_AXIS(flags) (((flags) & KP_SURFEL_AXIS_MASK) >> KP_SURFEL_AXIS_SHIFT)

typedef struct kp_surfels {
	uint32_t count;
	float *pos;      /* 3 per surfel, world metres, on the triangle's plane */
	float *normal;   /* 3 per surfel, unit geometric normal of the side the surfel lights */
	float *albedo;   /* 3 per surfel, linear RGB: base colour x vertex colour x base texture */
	float *emission; /* 3 per surfel, emitted radiance (emissive x emissive texture) */
	float *area;     /* m^2 the surfel stands for: a grid cell on its plane, spacing^2 / |n_dominant|
	                    (the whole triangle for a KP_SURFEL_CENTROID one) */
	float *half;     /* footprint: the surfel stands for the square |q[a] - pos[a]| <= half (a the
	                    two axes of its sampling plane) lifted onto its plane; spacing / 2 for a
	                    grid surfel, so one surface's footprints tile it without gaps or
	                    overlaps (the list stage's exact ray test relies on that); spacing for
	                    a KP_SURFEL_EDGE one (clipped, see corner); for a KP_SURFEL_CENTROID
	                    one with corners, the bound of its triangle below */
	float *corner;   /* 6 per surfel, read only for a KP_SURFEL_CENTROID or KP_SURFEL_EDGE one
	                    (may be NULL: then its square): its triangle's vertices in the sampling
	                    plane's two axes relative to pos, (a1, a2) x 3. A centroid surfel's
	                    footprint is the triangle itself, so a mesh of triangles smaller than a
	                    cell stays watertight and a sliver (a thin edge face, a leg) occludes no
	                    more than it covers; half is then the largest |coordinate| (a bound of
	                    the footprint). An edge surfel's is clipped to the triangle
	                    (KP_SURFEL_EDGE). Without edge surfels, cells whose centre falls just outside a
	                    triangle left a strip of up to half a cell along the edge uncovered: at
	                    a floor meeting a wall off the grid, light leaked out through it (a box
	                    room 3.7 cm off the grid: the bounce 5.6% dark) */
	uint32_t *tri;   /* source triangle index */
	uint8_t *flags;  /* KP_SURFEL_* */
} kp_surfels;

/* Samples every triangle of scene on a grid of `spacing` metres in the plane of its normal's
 * dominant axis (a rasterizer's pixel centres, fixed-point edge functions and a top-left fill
 * rule so triangles sharing an edge neither double nor drop a sample); keeps the surfels
 * inside scene->region. Output order is by triangle, then grid row, then column, so it does
 * not depend on threads. Returns 0 (1 when *cancel was raised: out is then empty) or -1 with
 * err (a bad material index, coordinates too large for the fixed-point grid, no memory). */
int kp_surfelize(const kp_bake_scene *scene, double spacing, uint32_t threads,
	volatile sig_atomic_t *cancel, kp_surfels *out, kf_error *err);

/* kp_surfelize that also keeps the geometry outside the region, up to far_extent metres
 * beyond it, merging grid cells whose nearest point lies r metres outside the region (in the
 * sampling plane's axes) into cells of up to far_ratio * r (powers of two of the spacing,
 * at most 256 x): the bake scene's triangles are the whole world (bake.h), and a ray that
 * leaves the region must still meet the ground and walls beyond it (else the far ground
 * reads as sky). far_ratio 0 and far_extent 0 are kp_surfelize. */
int kp_surfelize_far(const kp_bake_scene *scene, double spacing, double far_ratio,
	double far_extent, uint32_t threads, volatile sig_atomic_t *cancel, kp_surfels *out,
	kf_error *err);

/* The rasterizer's view of one triangle (kp_tri_prepare): a GPU rasterizer sets triangles
 * up with it so both backends visit the same grid points. */
typedef struct kp_tri_setup {
	int ax, ay;           /* the two world axes of the sampling plane */
	int vi[3];            /* original vertex index of setup vertex k (counter-clockwise) */
	int64_t x[3], y[3];   /* snapped projected positions, SUBPIX steps */
	int64_t area2;        /* twice the projected area, > 0; 0 = degenerate in projection */
	int64_t bias[3];      /* 0 where the top-left rule owns points on the edge, else -1 */
	int64_t ix0, ix1, iy0, iy1; /* grid index bounds */
	double ng[3];         /* unit geometric normal on the vertex normals' side */
	double area;          /* world m^2 */
	bool two_sided;
} kp_tri_setup;

/* Sets triangle t up for the grid of `spacing` metres: snapped fixed-point vertices (SUBPIX
 * 256 steps per cell), counter-clockwise order, top-left biases, level-0 grid bounds. */
void kp_tri_prepare(const kp_bake_scene *scene, const kp_bake_tri *t, double spacing,
	kp_tri_setup *s);

/* Triangle t's corners in the sampling plane's axes a1, a2 relative to the float position of
 * q, (a1, a2) x 3 into corner (a centroid or edge surfel's footprint triangle: kp_surfels
 * corner); returns the largest |coordinate|. The Vulkan baker's host setup uses it too, so
 * both bakers have the same float corners. */
double kp_surfel_tri_corners(const kp_bake_tri *t, int a1, int a2, const double q[3], float corner[6]);

/* Far-surfel cells (kp_surfelize_far): level L cells are 2^L spacings wide, L <= MAX_LOD. */
#define KP_SURFEL_MAX_LOD 8

/* The coarsest level the level-`level` cell (ix, iy) of the (ax, ay) sampling plane may be
 * merged into for far_ratio (0 inside the region); kp_surfel_cell_is_leaf: whether that
 * cell is a leaf of the cell tree (each plane point lies in exactly one leaf). */
int kp_surfel_cell_lod(const kf_aabb *region, double far_ratio, int ax, int ay,
	double spacing, int level, int64_t ix, int64_t iy);
bool kp_surfel_cell_is_leaf(const kf_aabb *region, double far_ratio, int ax, int ay,
	double spacing, int level, int64_t ix, int64_t iy);

/* What kp_surfelize checks before sampling: a positive spacing, every material index in
 * range, every vertex finite and within the fixed-point grid's reach; 0 or -1 with err. */
int kp_surfel_check_scene(const kp_bake_scene *scene, double spacing, kf_error *err);

/* Releases the arrays of a kp_surfels and zeroes it. */
void kp_surfels_free(kp_surfels *s);

/* Bilinear sample of an sRGB RGBA8 image at glTF uv (0,0 = top-left), repeat wrap, decoded
 * to linear before filtering; alpha stays linear. A missing image samples white. */
void kp_image_sample(const kf_image *img, double u, double v, float out[4]);

/* Rec.709 luminance of a linear RGB colour: the monochrome albedo of the A channel. */
static inline float kp_luminance(const float rgb[3])
{
	return 0.2126f * rgb[0] + 0.7152f * rgb[1] + 0.0722f * rgb[2];
}

#ifdef __cplusplus
}
#endif
#endif
