/* fog.h - participating media in the bake (the seed: "fog participates in the bake"), the
 * baker's side; docs/baker.md "Fog" says what is computed and why.
 *
 * Light crossing a medium is attenuated by its transmittance T = exp(-optical depth) and gains
 * what the medium scatters towards the receiver: along a segment from x in direction w of
 * length L (INFINITY: to the sky),
 *     L_in(x, w) = T(0, L) L_end + integral_0^L T(0, t) sigma_s(x + t w) S(x + t w) dt,
 * S(p) = the fluence at p over 4 pi (isotropic phase): the direct light reaching p through the
 * media and past the geometry, plus the GI's band 0 there. S lives on a grid of nodes around
 * the bake (the seed's fog scattering textures); the walks read it at a few taps per segment.
 * Optical depth is closed form for both densities (homogeneous, exponential in height) and
 * boxes, so what a piece of segment scatters is albedo x (T(t_i) - T(t_i+1)) x S(tap): exact
 * for an S constant over the piece, whatever the density does inside it. */
#ifndef KILN_FOG_H
#define KILN_FOG_H

#include <signal.h>
#include <stdint.h>

#include "formats/error.h"
#include "pipeline/bake/bake.h"
#include "pipeline/bake/bvh.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Taps a segment's in-scatter is read at, at most (fewer on segments under a few grid cells) */
enum { KP_FOG_TAPS = 4 };

/* Node spacing of the fog grid: the bake bounds' longest edge over this, at least
 * KP_FOG_CELL_SPACINGS surfel spacings. */
enum { KP_FOG_GRID_CELLS = 40 };
#define KP_FOG_CELL_SPACINGS 2.0

/* Optical depth of the n media along o + t w (w unit), t in [t0, t1] (t1 may be INFINITY; the
 * result is then INFINITY where a medium without an upward falloff fills the rest). */
double kp_fog_optical_depth(const kp_bake_fog *f, uint32_t n, const double o[3], const double w[3],
	double t0, double t1);

/* exp(-kp_fog_optical_depth) */
double kp_fog_transmittance(const kp_bake_fog *f, uint32_t n, const double o[3], const double w[3],
	double t0, double t1);

/* The grid S is kept on: nodes lo + (i d0, j d1, k d2), i < nx fastest, spanning its bounds
 * exactly (so the list grids, which cover the region, cover them); h the nominal spacing, each
 * d at most h. */
typedef struct kp_fog_grid {
	double lo[3], h, d[3];
	uint32_t n[3];
	uint64_t count;
} kp_fog_grid;

/* The grid over bounds (the bake's region; kp_fog_grid_init's rule above) at surfel spacing
 * `spacing`. */
void kp_fog_grid_init(kp_fog_grid *g, const kf_aabb *bounds, double spacing);

/* Node j's world position. */
void kp_fog_grid_node(const kp_fog_grid *g, uint64_t j, double p[3]);

/* What a segment brings to its receiver (the integral above) for the 4 channels (RGB, A),
 * with S read from src (4 floats per node, trilinear, clamped to the grid: outside it the
 * nearest edge's values) over the cell's nodes with the fewest backs (per node, kp_fog_nodes;
 * NULL = none anywhere): nodes that meet a back face are left out wherever a cell has one
 * that does not. end: the radiance at the segment's end
 * (a surfel's outgoing, the sky's). u in [0, 1): where inside each piece its tap sits (a
 * per-segment jitter, so the taps of many segments cover the grid evenly). out may alias end. */
void kp_fog_segment(const kp_bake_fog *f, uint32_t n, const kp_fog_grid *g, const float *src,
	const uint8_t *backs, const double o[3], const double w[3], double len, double u,
	const float end[4], float out[4]);

/* A grid's nodes as both bakers gather them. backs: how many of a node's rays
 * (KP_FOG_VALIDITY_RAYS directions of a spherical Fibonacci set) meet the back of a one-sided
 * triangle first. A cell reads S from its nodes with the fewest: one that meets none wins over
 * any that does, for a node inside geometry or outside a closed room holds S (black, or of the
 * sky beyond) that would leak through the walls into the room's taps by interpolation
 * (stricter than a volume's samples' quarter, pipeline/volume/validity.h: a tessellated
 * furnace room, turned off the grid, took 0.18% of an open sky and 2% of its light that way).
 * Where every node of a cell meets a back face (behind a one-sided card in the open: a sign,
 * a leaf, glTF's default), the least-backed of them still hold the fog's light there; left out
 * too, that fog came out black (76% dark beside a card, tests/test_fog.c). light: the analytic
 * lights' S at each node, kp_direct_medium's irradiance / 4 pi (the falloff no nearer than
 * half the node spacing: a node beside a lamp stands for its cell), RGB and A 0. */
enum { KP_FOG_VALIDITY_RAYS = 32, KP_FOG_MAX_NODES = 1 << 24 };
typedef struct kp_fog_nodes {
	uint32_t count;
	double *pos;     /* 3 per node, kp_fog_grid_node's */
	uint8_t *backs;  /* per node, 0 .. KP_FOG_VALIDITY_RAYS */
	uint8_t *read;   /* per node, 1 when a tap can read it (among some cell's fewest backs):
	                    only those are lit and gathered, the others' S stays 0 unread */
	float *light;    /* 4 per node */
} kp_fog_nodes;

/* The nodes of grid g over scene (bvh built over its triangles, cut-outs set). 0, 1 when
 * cancelled, -1 with err (more than KP_FOG_MAX_NODES, out of memory); free with
 * kp_fog_nodes_free either way. */
int kp_fog_nodes_make(const kp_bake_scene *scene, const kp_bvh *bvh, const kp_fog_grid *g,
	uint32_t threads, volatile sig_atomic_t *cancel, kp_fog_nodes *out, kf_error *err);
void kp_fog_nodes_free(kp_fog_nodes *n);

/* The bounce tail (settings.h kp_bake_bounce_tail's gain, measured on the surfels) carried by
 * the fog's S: src (4 floats a node, n nodes) gains gain x its last change from prev, where it
 * grew. */
void kp_fog_tail(float *src, const float *prev, uint32_t n, const double gain[4]);

/* Where the ray o + t w (t >= 0) leaves the box [lo, hi]; 0 when it is never inside it. */
double kp_fog_box_exit(const double lo[3], const double hi[3], const double o[3], const double w[3]);

/* The pieces kp_fog_segment reads S at, for a segment from o along w of length len
 * (INFINITY: to the sky): [0, min(len, cap)] in up to KP_FOG_TAPS equal pieces of about step
 * metres, and the rest as one. Each piece that takes light away gives its tap (the distance
 * along w, u of the way in; the rest's start when it is infinite) and its weight wt: what it
 * scatters towards o per unit S, albedo (RGB, luminance) x the transmittance it takes away.
 * *T: the transmittance of the whole segment. Returns how many pieces were written. */
uint32_t kp_fog_pieces(const kp_bake_fog *f, uint32_t n, const double o[3], const double w[3],
	double len, double cap, double step, double u, double tap[KP_FOG_TAPS + 1],
	double wt[KP_FOG_TAPS + 1][4], double *T);

/* A jitter in [0, 1) for receiver i along direction d (a hash: the same on every machine). */
double kp_fog_jitter(uint64_t seed, uint64_t i, uint32_t d);

#ifdef __cplusplus
}
#endif
#endif
