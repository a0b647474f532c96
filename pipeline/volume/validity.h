/* validity.h - bake samples that sit inside geometry: detection, and a fill from valid
 * neighbours (what production bakers do with light probes inside walls and under floors).
 *
 * A sample inside a closed mesh (a wall, the ground slab, a rock) or behind a one-sided
 * surface bakes darkness that trilinear filtering then spreads up to one sample spacing
 * into the open air around it: a 4 m variable-resolution cell whose bottom corners sit under
 * the ground darkens the air up to 4 m above it. These samples are found from the scene's
 * triangles alone, before (and independently of) the baker, so the CPU and Vulkan bakers
 * get the same treatment:
 *
 *   detection: from each sample point, rays in a fixed set of directions (a Fibonacci
 *     sphere, 96 by default) to the nearest triangle (pipeline/bake/bvh.h); a hit is on the back
 *     when the ray travels along the triangle's front normal (the front is the side the
 *     vertex normals point to, sign(dot(Ng, n0 + n1 + n2)), as in the bakers and the oracle;
 *     a KP_TRI_TWO_SIDED triangle or a double-sided material has no back). The sample is
 *     invalid when more than a fraction (0.25 by default) of all rays hit a back face
 *     (within max_distance metres when set). Under or inside a closed slab every ray hits a
 *     back face; under a one-sided plane half of them do; in open air none do.
 *   relocation (opt->moved): an invalid sample moves, before the bake, along the ray of
 *     one of its nearest back-face hits to just past that face (DDGI's probe relocation,
 *     Unity's virtual offset), when that is near enough, inside the volume's box, and the
 *     same test finds the new place outside geometry; it is baked there and read by the
 *     runtime at its grid place. bench/README ("Moving samples out of geometry") has what
 *     it gains and costs on the sample world.
 *   fill: every invalid sample with at least one valid face neighbour (the 6-neighbourhood
 *     in the sample grid) takes the average of those neighbours' SH; the samples filled in
 *     one round count as valid from the next, and rounds repeat until nothing changes (a
 *     dilation: a layer of samples under a floor takes the values right above it). Samples
 *     that no valid sample reaches (a volume entirely inside geometry) keep their baked
 *     values. Order-independent and single-threaded: the same bytes on every run.
 *
 * For variable resolution the sample grid is every block's own grid, joined where blocks
 * share a face: samples at the same world position (block faces of 1, 2, 4, 8 intervals
 * nest, so a coarse block's face samples are also samples of its finer neighbour) are one
 * node, whose neighbours are the union of each copy's in-block neighbours; all copies of a
 * filled node get the same value, so the seam fixup (pipeline/volume/seam.h, run after) sees
 * agreeing duplicates. */
#ifndef KILN_VALIDITY_H
#define KILN_VALIDITY_H

#include <signal.h>
#include <stdint.h>

#include "formats/error.h"
#include "formats/linalg.h"
#include "pipeline/bake/bake.h"
#include "pipeline/volume/varres.h"

enum { KP_VALIDITY_RAYS = 96 };
#define KP_VALIDITY_BACKFACE 0.25

/* Options; zero means the default. */
typedef struct kp_validity_options {
	uint32_t rays;       /* directions per sample, 0 = KP_VALIDITY_RAYS */
	double backface;     /* invalid when more than this fraction of the rays hit a back face,
	                        0 = KP_VALIDITY_BACKFACE */
	double max_distance; /* metres: back faces farther than this do not count, 0 = no limit */
	uint32_t threads;    /* 0 = all cores; the result does not depend on it */
	volatile sig_atomic_t *cancel; /* polled; non-zero stops with KF_ERR_CANCELLED (may be NULL) */
	uint8_t *enclosed;   /* if not NULL, enclosed[i] = 1 when every one of a valid sample's rays
	                        met a triangle (no direction reaches the sky: a closed room), else
	                        0; 0 for invalid samples */
	/* relocation (kp_validity_mark): when moved and spacing are not NULL, an invalid sample
	 * is moved out of the geometry if it can be (as DDGI relocates its probes, or Unity's
	 * virtual offset): along the ray of a near back-face hit to max(KP_RELOCATE_PUSH x
	 * spacing[i], min_push) past that face, when that is at most KP_RELOCATE_MAX x
	 * spacing[i] from it and the new place passes the same test. moved (3 doubles a point) gets every sample's
	 * place, moved or not; the moved ones count as valid (their enclosed flag is the new
	 * place's) and *moved_count (may be NULL) says how many. */
	double *moved;
	const double *spacing; /* metres between a sample and its grid neighbours */
	double min_push;       /* metres past the face at least (the bake passes two surfel
	                          spacings: nearer, a point sees its surface's surfels as discs) */
	const kf_mat4 *box;    /* if not NULL, moves stay inside this box (it maps [-1,1]^3 onto
	                          it): the nearest exits through a back face that do, the first
	                          of KP_RELOCATE_TRIES of them outside the geometry wins */
	uint64_t *moved_count;
} kp_validity_options;

/* The relocation's reach and margin, as fractions of a sample's spacing: a sample moves at
 * most half a spacing, to a tenth of one past the surface. */
#define KP_RELOCATE_MAX 0.5
#define KP_RELOCATE_PUSH 0.1
/* Exits tried per sample, nearest first. */
#define KP_RELOCATE_TRIES 4

/* The direction set: rays unit vectors (3 floats each) on a Fibonacci sphere. */
void kp_validity_directions(uint32_t rays, float *dirs);

/* Marks invalid[i] = 1 (else 0) for each of count points (3 doubles each) against scene's
 * triangles, moving those it can when opt->moved is set (above); *invalid_count (may be
 * NULL) = how many are invalid in the end. Returns 0, or -1 with err (KF_ERR_NOMEM;
 * KF_ERR_CANCELLED). The result does not depend on the threads. */
int kp_validity_mark(const kp_bake_scene *scene, const double *points, uint64_t count,
	const kp_validity_options *opt, uint8_t *invalid, uint64_t *invalid_count, kf_error *err);

/* The fill on a uniform grid of dims samples (x fastest; sh 16 floats each, the baker's
 * layout) with the 6-neighbourhood. invalid is updated: filled samples become 0. Returns 0
 * with *filled (may be NULL) = the number filled, or -1 with err (KF_ERR_NOMEM). */
int kp_fill_grid(const uint32_t dims[3], float *sh, uint8_t *invalid, uint64_t *filled,
	kf_error *err);

/* The fill on a variable-resolution layout's samples (kp_varres_points order; sh 16 floats
 * each), joined across shared block faces as described above. invalid is updated as for
 * kp_fill_grid. Returns 0 with *filled set, or -1 with err (KF_ERR_NOMEM; KF_ERR_LIMIT at
 * 2^32 samples or more). */
int kp_fill_varres(const kp_varres *vr, float *sh, uint8_t *invalid, uint64_t *filled,
	kf_error *err);

/* The same fill on the distinct positions themselves: node_of = kp_varres_sample_nodes
 * (nodes of them), val 16 floats and inv one flag per node, updated in place; *filled (may
 * be NULL) = nodes filled. What kp_fill_varres runs after joining the copies, and what the
 * bake calls on the positions it baked. 0, or -1 with err (KF_ERR_NOMEM, KF_ERR_LIMIT). */
int kp_fill_varres_nodes(const kp_varres *vr, const uint32_t *node_of, uint64_t nodes,
	float *val, uint8_t *inv, uint64_t *filled, kf_error *err);

#endif
