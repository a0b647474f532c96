/* surfel.h - the surfel cloud: every surface of a bake scene cut into the cells of a regular
 * grid, the seed's "shrink-wrap all the geometry into a cloud of surfels" done on the CPU
 * (both backends bake the same cloud: the Vulkan baker uploads it).
 *
 * Surfaces, not triangles. Triangles are welded (positions within KP_SURFEL_WELD of the
 * spacing) and a triangle joins its neighbour's surface across a shared edge when the two
 * are coplanar (normals within KP_SURFEL_COPLANAR, same sampling axis, same sidedness). Each
 * surface is cut by the grid of its sampling plane (the two world axes other than its
 * normal's largest component; cells (i, i + 1) x spacing, coarser cells far outside the
 * region): every cell the surface overlaps is one surfel, and its footprint is exactly the
 * surface's part of that cell. So the footprints of one surface partition it: nothing falls
 * between the triangles of a tessellated wall (no seam leaks), and nothing reaches past an
 * open edge (a window does not narrow). Two surfaces that meet at a crease (a sphere's facets,
 * a box's faces) each cover exactly their own triangles up to the shared edge.
 *
 * A footprint is either the whole cell (a square in the sampling plane, lifted onto the
 * surfel's plane) or, where an open edge of the surface crosses the cell, the cell's part on
 * the surface's side of those edges: a reference point known to be on the surface (the
 * centroid of the largest triangle piece) and the open edges that cross the cell, so a point
 * of the cell is on the footprint when the segment from it to the reference point crosses an
 * even number of them. The test's cost is the number of open edges in the cell, not of
 * triangles (a far cell of a finely tessellated ground holds thousands), and a T-junction
 * (an edge of one triangle along two of its neighbours', unwelded) crosses twice and so
 * changes nothing. The list stage tests rays against exactly that.
 *
 * Structure of arrays (a GPU backend uploads them as they are). Set by kp_surfelize, released
 * by kp_surfels_free. */
#ifndef KILN_SURFEL_H
#define KILN_SURFEL_H

#include <signal.h>
#include <stdbool.h>
#include <stdint.h>

#include "formats/error.h"
#include "pipeline/bake/bake.h"

#ifdef __cplusplus
extern "C" {
#endif

enum {
	KP_SURFEL_TWO_SIDED = 1u << 0, /* one of a pair at one place with opposite normals */
	KP_SURFEL_BACK = 1u << 1,      /* the pair's second: normal against the vertex normals */
	KP_SURFEL_PARTIAL = 1u << 2,   /* the footprint is the cell clipped to its triangles
	                                  (fp_count > 0), not the whole cell */
	KP_SURFEL_AXIS_SHIFT = 3,      /* bits 3-4: the world axis (0 x, 1 y, 2 z) normal to the
	                                  sampling plane, i.e. the normal's dominant axis */
	KP_SURFEL_AXIS_MASK = 3u << 3,
	KP_SURFEL_CUT = 1u << 5,       /* a cut-out material (alphaMode MASK or BLEND) leaves holes
	                                  in its footprint: mask_of names its coverage mask */
};

/* A cut surfel's coverage mask: its footprint's box on a KP_SURFEL_MASK_EDGE^2 grid, bit
 * y * EDGE + x of KP_SURFEL_MASK_WORDS words set where the surface stops light (MASK: the
 * alpha at the sub-cell's centre is at least alphaCutoff; BLEND: it exceeds that sub-cell's
 * threshold, uniform in [0, 1) from a hash of its place, so a share alpha of the bits is set). A
 * surfel whose footprint is all holes is not made; one with none has no mask. */
enum { KP_SURFEL_MASK_EDGE = 16, KP_SURFEL_MASK_WORDS = 8 };

/* The world axis normal to surfel i's sampling plane. */
#define KP_SURFEL_AXIS(flags) (((flags) & KP_SURFEL_AXIS_MASK) >> KP_SURFEL_AXIS_SHIFT)

/* Welding tolerance (positions closer than this times the spacing are one vertex) and the
 * coplanarity test for joining two triangles into one surface (1 - n1.n2 at most this: about
 * 0.03 degrees; float positions of a rotated, finely tessellated wall stay far inside it). A
 * surface whose vertices stray more than KP_SURFEL_PLANE_TOL x spacing from its plane (a
 * chain of near-coplanar facets bending away) is split back into its triangles. */
#define KP_SURFEL_WELD 1e-4

/* A sliver: a footprint under KP_SURFEL_SLIVER x spacing^2 (where a cell barely overlaps its
 * surface: a strip along a crease of a room turned off the grid, a corner cut by an edge).
 * Its centroid lies within rounding of the neighbouring surface's plane, so its rays' first
 * crossing of that surface falls inside the walk's near epsilon and they leave through the
 * seam (a sliver 0.1 mm wide read 22% dark in a closed room). It keeps its footprint (it
 * still stops light) and area, but its rays start at the centroid of the nearest other
 * surfel of its surface and side within KP_SURFEL_SLIVER_REACH spacings (none there: its
 * own); so does its direct light where none of the footprint samples lands on it. */
#define KP_SURFEL_SLIVER 0.01
#define KP_SURFEL_SLIVER_REACH 2.0
#define KP_SURFEL_COPLANAR 1e-7
#define KP_SURFEL_PLANE_TOL 1e-3

typedef struct kp_surfels {
	uint32_t count;
	float *pos;      /* 3 per surfel: the footprint's centroid, on the surfel's plane: where its
	                    rays start (and its direct light is evaluated where its footprint
	                    samples miss it). A sliver's (below) is its nearest neighbour's on its
	                    surface and side */
	float *cell;     /* 3 per surfel: the centre of its footprint's box (below) lifted onto its
	                    plane: the footprint's reference point; the list stage sorts by its depth */
	float *normal;   /* 3 per surfel, unit normal of the side the surfel lights */
	float *albedo;   /* 3 per surfel, linear RGB: base colour x vertex colour x base texture,
	                    area-weighted over the triangles in its footprint */
	float *emission; /* 3 per surfel, emitted radiance (emissive x emissive texture), likewise */
	float *area;     /* m^2 of its footprint on its plane */
	float *half;     /* 2 per surfel: the footprint's box in the sampling plane, half its extent
	                    along the plane's two axes a1, a2 ((dom + 1) % 3, (dom + 2) % 3): the
	                    footprint lies in |q[a1] - cell[a1]| <= half[0], |q[a2] - cell[a2]| <=
	                    half[1]. The whole cell for a whole one; a partial one's is the box of
	                    its pieces (a leaf's few square millimetres in a 10 cm cell), so the lists
	                    file and sort it by its own size */
	uint32_t *tri;   /* the source triangle covering most of its footprint */
	uint32_t *surface; /* its surface (the smallest triangle index in it): a ray never stops on
	                    its own surface, which cannot occlude itself */
	uint32_t *fp_first, *fp_count; /* footprint records fp[4 * (first .. first + count)];
	                    count 0: the whole cell (a two-sided pair shares one range) */
	float *fp;       /* 4 per record, in the sampling plane's axes relative to the float box
	                    centre (cell): first the reference point (r1, r2, 0, 0), then the open edges
	                    that cross the cell (x0, y0, x1, y1) */
	uint32_t fp_total;
	uint8_t *flags;  /* KP_SURFEL_* */
	uint32_t *mask_of; /* per surfel: its mask's index in masks when KP_SURFEL_CUT (a two-sided
	                    pair shares one), else unused */
	uint32_t *masks;   /* KP_SURFEL_MASK_WORDS per mask */
	uint32_t mask_total;
} kp_surfels;

/* Surfels a bake may cut in its region (2^27, about 12 GB of them): past it, by
 * kp_surfel_estimate, kp_surfelize(_far) fails up front (KF_ERR_LIMIT) naming the estimate and
 * the surfel_spacing that fits. */
#define KP_MAX_SURFELS (1u << 27)

/* Surfels at `spacing` in scene's region, about: the triangles' area inside the region (both
 * sides of two-sided ones; in *area, may be NULL) over spacing^2. Far surfels not counted. */
double kp_surfel_estimate(const kp_bake_scene *scene, double spacing, double *area);

/* Cuts every surface of scene into surfels on the grid of `spacing` metres; keeps those whose
 * centroid lies inside scene->region. Output order is by surface (smallest triangle first),
 * then cell level, row and column, so it does not depend on threads. Returns 0 (1 when
 * *cancel was raised: out is then empty) or -1 with err (a bad material index, coordinates
 * too large for the grid, no memory). */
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

/* Far-surfel cells (kp_surfelize_far): level L cells are 2^L spacings wide, L <= MAX_LOD. */
#define KP_SURFEL_MAX_LOD 8

/* Whether the segment from q to r crosses the open edge e (x0, y0, x1, y1): a point on the
 * line of one counts on its negative side, so a path through the vertex two edges share
 * crosses exactly one of them or neither (the parity stays right). The list stage, the
 * direct light and the Vulkan shaders (bake_common.glsl) use this test. */
static inline int kp_fp_crosses(const float *e, double q1, double q2, double r1, double r2)
{
	double x0 = e[0], y0 = e[1], x1 = e[2], y1 = e[3];
	double sq = (x1 - x0) * (q2 - y0) - (y1 - y0) * (q1 - x0);
	double sr = (x1 - x0) * (r2 - y0) - (y1 - y0) * (r1 - x0);
	if ((sq > 0) == (sr > 0))
		return 0;
	double s0 = (r1 - q1) * (y0 - q2) - (r2 - q2) * (x0 - q1);
	double s1 = (r1 - q1) * (y1 - q2) - (r2 - q2) * (x1 - q1);
	return (s0 > 0) != (s1 > 0);
}

/* The sub-cell of a coverage mask holding (q1, q2), relative to the box centre of half extents
 * (h1, h2) and inside the box: bit index y * EDGE + x. */
static inline uint32_t kp_mask_bit(double q1, double q2, double h1, double h2)
{
	const int E = KP_SURFEL_MASK_EDGE;
	int x = h1 > 0 ? (int)((q1 + h1) * (E / (2 * h1))) : 0;
	int y = h2 > 0 ? (int)((q2 + h2) * (E / (2 * h2))) : 0;
	x = x < 0 ? 0 : x >= E ? E - 1 : x;
	y = y < 0 ? 0 : y >= E ? E - 1 : y;
	return (uint32_t)(y * E + x);
}

/* Whether surfel i needs more than its box test: a partial footprint or a coverage mask. */
static inline int kp_surfel_bounded(const kp_surfels *s, uint32_t i)
{
	return s->fp_count[i] != 0 || (s->flags[i] & KP_SURFEL_CUT) != 0;
}

/* Whether (q1, q2), relative to surfel i's box centre (cell) in its sampling plane's axes,
 * lies in its footprint, and not in one of its holes. */
static inline int kp_surfel_covers(const kp_surfels *s, uint32_t i, double q1, double q2)
{
	double h1 = s->half[(size_t)i * 2], h2 = s->half[(size_t)i * 2 + 1];
	if (!(q1 >= -h1 && q1 <= h1 && q2 >= -h2 && q2 <= h2))
		return 0;
	if (s->flags[i] & KP_SURFEL_CUT) {
		uint32_t b = kp_mask_bit(q1, q2, h1, h2);
		const uint32_t *m = s->masks + (size_t)s->mask_of[i] * KP_SURFEL_MASK_WORDS;
		if (!(m[b >> 5] >> (b & 31) & 1))
			return 0;
	}
	uint32_t n = s->fp_count[i];
	if (n == 0)
		return 1;
	const float *c = s->fp + (size_t)s->fp_first[i] * 4;
	int odd = 0;
	for (uint32_t k = 1; k < n; k++)
		odd ^= kp_fp_crosses(c + k * 4, q1, q2, c[0], c[1]);
	return !odd;
}

/* What kp_surfelize checks before sampling: a positive spacing, every material index in
 * range, every vertex finite and within the grid's reach; 0 or -1 with err. */
int kp_surfel_check_scene(const kp_bake_scene *scene, double spacing, kf_error *err);

/* Releases the arrays of a kp_surfels and zeroes it. */
void kp_surfels_free(kp_surfels *s);

/* Bilinear sample of an sRGB RGBA8 image at glTF uv (0,0 = top-left), repeat wrap, decoded
 * to linear before filtering; alpha stays linear. A missing image samples white. */
void kp_image_sample(const kf_image *img, double u, double v, float out[4]);

/* The same with the sampler's wrap modes per axis (glTF 33071 clamp to edge, 33648 mirrored
 * repeat, anything else repeat). */
void kp_image_sample_wrap(const kf_image *img, double u, double v, int32_t wrap_s, int32_t wrap_t,
	float out[4]);

/* The alpha of triangle t at barycentric coordinates lam: its material's base_color[3] x the
 * vertex colours' alpha x the base texture's alpha at its uv (transform and wrap applied);
 * 1 for an opaque material. */
double kp_tri_alpha(const kp_bake_scene *scene, const kp_bake_tri *t, const double lam[3]);

/* Base colour (albedo: base_color x vertex colour x base texture) and emission (emissive x
 * emissive texture) of triangle t at barycentric lam, and its alpha (kp_tri_alpha); each out
 * may be NULL. What a surfel cut from t at that point takes. */
void kp_tri_shade(const kp_bake_scene *scene, const kp_bake_tri *t, const double lam[3],
	double alb[3], double emi[3], double *alpha);

/* The share of light triangle t stops at lam: 1 for an opaque material; MASK 1 where the alpha
 * reaches alphaCutoff, else 0; BLEND the alpha (0..1). */
double kp_tri_opacity(const kp_bake_scene *scene, const kp_bake_tri *t, const double lam[3]);

/* Whether material m can leave holes (alphaMode MASK or BLEND). */
static inline bool kp_material_cuts(const kp_bake_material *m)
{
	return m->alpha_mode != KF_ALPHA_OPAQUE;
}

/* Rec.709 luminance of a linear RGB colour: the monochrome albedo of the A channel. */
static inline float kp_luminance(const float rgb[3])
{
	return 0.2126f * rgb[0] + 0.7152f * rgb[1] + 0.0722f * rgb[2];
}

#ifdef __cplusplus
}
#endif
#endif
