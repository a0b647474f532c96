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

#include "../formats/error.h"
#include "bake.h"
#include "bvh.h"
#include "surfel.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Unshadowed light arriving at point p from light l: returns the irradiance on a surface
 * facing the light (intensity x distance falloff x range window x spot cone, colour not
 * applied) and sets to_light (unit) and dist (metres; INFINITY for a directional light). */
double kp_light_arrival(const kp_bake_light *l, const double p[3], double to_light[3], double *dist);

/* Irradiance (3 per surfel, RGB) at every surfel from every light: max(0, n . l) times
 * kp_light_arrival times the light colour, zero where bvh blocks the segment to the light.
 * Shadow rays start `offset` metres off the surfel along its normal (a fraction of the surfel
 * spacing: clears the surfel's own triangle without passing under walls that meet a floor).
 * Returns 0, 1 when cancelled. */
int kp_direct_light(const kp_bake_scene *scene, const kp_bvh *bvh, const kp_surfels *s,
	double offset, uint32_t threads, volatile sig_atomic_t *cancel, float *irradiance_out);

#ifdef __cplusplus
}
#endif
#endif
