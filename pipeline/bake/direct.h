/* direct.h - direct light on surfels from the analytic lights, with exact shadows.
 *
 * Units follow glTF's KHR_lights_punctual: a directional light's intensity is illuminance
 * (lux) on a surface facing it, a point or spot light's is luminous intensity (candela), so
 * E = I / d^2 at distance d. What a surfel receives is irradiance E (per colour channel,
 * light colour included); its outgoing radiance is albedo / pi * E. */
#ifndef KILN_DIRECT_H
#define KILN_DIRECT_H

#include <signal.h>
#include <stdint.h>

#include "formats/error.h"
#include "pipeline/bake/bake.h"
#include "pipeline/bake/bvh.h"
#include "pipeline/bake/surfel.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Unshadowed light arriving at point p from light l: returns the irradiance on a surface
 * facing the light (intensity x distance falloff x range window x spot cone, colour not
 * applied) and sets to_light (unit) and dist (metres; INFINITY for a directional light). */
double kp_light_arrival(const kp_bake_light *l, const double p[3], double to_light[3], double *dist);

/* The points a surfel's direct light is averaged over, so that a surfel stands for the mean
 * irradiance of the area it represents rather than the value at its centre (a shadow edge or
 * a sun patch's border crossing a footprint otherwise counts all or nothing: on the sample
 * house, sunlight entering through the openings came out 2.4% dark at the first bounce and
 * 4% after the bounces at the 0.1 m spacing, 1% bright at 0.05 m; averaged, 0.2%).
 * The footprint's box (the one the list stage tests rays against, lifted onto the surfel's
 * plane) on a KP_DIRECT_SUBSAMPLE_EDGE^2 grid, point j = y * EDGE + x, the points off a partial
 * footprint left out; if none is on it, the centroid alone (bit 0). Returns the mask of the
 * points written to out that count. */
enum { KP_DIRECT_SUBSAMPLE_EDGE = 4, KP_DIRECT_SUBSAMPLES = 16 };
uint32_t kp_direct_subsamples(const kp_surfels *s, uint32_t i, double out[KP_DIRECT_SUBSAMPLES][3]);

/* Irradiance (3 per surfel, RGB) at every surfel from every light: the mean over the
 * surfel's kp_direct_subsamples of max(0, n . l) times kp_light_arrival times the light
 * colour, zero where bvh blocks the segment to the light (16 shadow rays per surfel and light:
 * 0.7 s instead of 0.4 s for the house's 89,158 surfels and 4 lights on 2 cores).
 * Shadow rays start `offset` metres off the surfel along its normal (a fraction of the surfel
 * spacing: clears the surfel's own triangle without passing under walls that meet a floor).
 * Returns 0, 1 when cancelled. */
int kp_direct_light(const kp_bake_scene *scene, const kp_bvh *bvh, const kp_surfels *s,
	double offset, uint32_t threads, volatile sig_atomic_t *cancel, float *irradiance_out);

/* The same light at one point p of a surface with unit normal n, unaveraged: the sum over the
 * lights of max(0, n . l) x kp_light_arrival x colour where the shadow ray (from offset
 * metres off p along n) reaches the light (RGB into out). n NULL: the light arriving at a point
 * of a medium, from every direction alike (no cosine, no offset).
 * With fog in the scene (bake.h kp_bake_fog), every shadow ray here and in kp_direct_light
 * carries its transmittance too. */
void kp_direct_at(const kp_bake_scene *scene, const kp_bvh *bvh, const double p[3],
	const double n[3], double offset, double out[3]);

/* kp_direct_at's light at a point of a medium (no normal, no offset), a point or spot light's
 * falloff taken no nearer than min_dist metres (the point stands for a cell of about that
 * size around it: a fog node or a tap beside a lamp would otherwise see I / d^2 blow up). */
void kp_direct_medium(const kp_bake_scene *scene, const kp_bvh *bvh, const double p[3],
	double min_dist, double out[3]);

#ifdef __cplusplus
}
#endif
#endif
