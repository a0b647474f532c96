/* bake_vk.h - the Vulkan baker: the CPU reference's method (pipeline/bake/cpu/bake_cpu.c) on a Vulkan
 * compute device, the same input and output contract (pipeline/bake/bake.h).
 *
 * The surfels are the CPU's own (pipeline/bake/surfel.c on the host, uploaded). On the device: direct light
 * (BVH shadow rays; the BVH is built on the host), per-direction lists (counting sort by
 * texel, per-list key sort), neighbour links, the bounce passes and the resolve into L1 SH.
 * Work is submitted a direction at a time so each submission stays short, and the progress
 * callback and cancel flag behave as with kp_bake_cpu. Deterministic on one device: no float
 * atomics, every sum runs in direction order in the one invocation that owns it. */
#ifndef KILN_BAKE_VK_H
#define KILN_BAKE_VK_H

#include <stddef.h>

#include "pipeline/bake/bake.h"
#include "pipeline/bake/vulkan/vk.h"

#ifdef __cplusplus
extern "C" {
#endif

/* kp_bake_cpu's contract on the best suitable Vulkan device (opt->threads is ignored). */
int kp_bake_vk(const kp_bake_scene *scene, const double *points, uint32_t point_count,
	const kp_bake_options *opt, float *sh_out, kp_bake_stats *stats, kf_error *err);

/* kp_bake_vk on the device and with the validation setting of cfg (NULL = defaults); cfg's
 * message counters report what the validation layer said during the bake. */
int kp_bake_vk_on(const kp_bake_scene *scene, const double *points, uint32_t point_count,
	const kp_bake_options *opt, kp_vk_config *cfg, float *sh_out, kp_bake_stats *stats,
	kf_error *err);

/* True when some Vulkan device can bake; the name of the one a bake opens (no device
 * configured: kp_vk_best_device) goes to name[n] (may be NULL). Never
 * fails: no loader or no device is simply false. */
bool kp_bake_vk_available(char *name, size_t n);

#ifdef __cplusplus
}
#endif
#endif
