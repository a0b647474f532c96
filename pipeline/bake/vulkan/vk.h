/* vk.h - the Vulkan device kiln bakes on: instance (with the Khronos validation layer when
 * asked), one compute queue, host-visible storage buffers, compute pipelines from embedded
 * SPIR-V and one reusable command buffer submitted and waited on in short pieces.
 *
 * Only what the bake backends need: no swapchain, no images. Every function returns 0 or -1
 * with a kf_error (KF_ERR_DEVICE for a Vulkan failure, KF_ERR_LIMIT for a device limit). */
#ifndef KILN_VK_H
#define KILN_VK_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include <vulkan/vulkan.h>

#include "formats/error.h"

#ifdef __cplusplus
extern "C" {
#endif

/* How to open a device; the message fields are filled while it is open. */
typedef struct kp_vk_config {
	bool validation;          /* enable VK_LAYER_KHRONOS_validation and count its messages */
	int device;               /* index from kp_vk_list_devices, -1 = the best suitable one */
	uint64_t messages;        /* out: validation warnings and errors seen */
	char first_message[512];  /* out: the first of them */
} kp_vk_config;

/* What `kiln devices` prints about one physical device. */
typedef struct kp_vk_device_info {
	char name[256];
	const char *type;            /* "discrete", "integrated", "virtual", "cpu", "other" */
	uint32_t api_version;        /* VK_MAKE_API_VERSION packed */
	uint64_t max_storage_buffer_range;
	uint32_t max_shared_memory;
	uint32_t max_workgroup_invocations;
	uint32_t max_workgroup_count[3];
	uint32_t max_storage_buffers_per_stage;
	uint32_t subgroup_size;
	bool suitable;               /* kiln can bake on it */
	char why_not[160];           /* when not suitable */
} kp_vk_device_info;

typedef struct kp_vk_buffer {
	VkBuffer buf;
	VkDeviceMemory mem;
	void *map;                   /* persistently mapped, host-coherent */
	VkDeviceSize size;
} kp_vk_buffer;

typedef struct kp_vk {
	VkInstance instance;
	VkDebugUtilsMessengerEXT messenger;
	VkPhysicalDevice phys;
	VkDevice dev;
	VkQueue queue;
	uint32_t queue_family;
	VkCommandPool pool;
	VkCommandBuffer cmd;
	VkFence fence;
	VkPhysicalDeviceProperties props;
	VkPhysicalDeviceMemoryProperties memprops;
	uint32_t subgroup_size;
	kp_vk_config *config;        /* message counters (may be NULL) */
	bool recording;
} kp_vk;

/* Fills out[0 .. cap) with the devices the loader sees and sets *count to how many there are;
 * 0 devices is not an error, a loader or instance failure is. */
int kp_vk_list_devices(kp_vk_device_info *out, uint32_t cap, uint32_t *count, kf_error *err);

/* Index of the device kp_vk_open picks when none is configured (discrete, integrated,
 * virtual, then CPU; the first of a kind) among dev[0 .. n), or -1 when none is suitable. */
int kp_vk_best_device(const kp_vk_device_info *dev, uint32_t n);

/* Opens the configured (or best suitable) device; cfg may be NULL and must outlive vk. */
int kp_vk_open(kp_vk *vk, kp_vk_config *cfg, kf_error *err);

/* Waits for the device and releases everything kp_vk_open made (safe on a zeroed kp_vk). */
void kp_vk_close(kp_vk *vk);

/* A host-visible storage buffer of size bytes (at least 16), zero-filled; `what` names it in
 * the KF_ERR_LIMIT message when size exceeds maxStorageBufferRange. */
int kp_vk_buffer_create(kp_vk *vk, VkDeviceSize size, const char *what, kp_vk_buffer *b,
	kf_error *err);

/* Releases a buffer (safe on a zeroed one) and zeroes it. */
void kp_vk_buffer_destroy(kp_vk *vk, kp_vk_buffer *b);

/* A compute pipeline from SPIR-V words with the given layout. */
int kp_vk_pipeline(kp_vk *vk, const uint32_t *spirv, size_t bytes, VkPipelineLayout layout,
	VkPipeline *out, kf_error *err);

/* Starts recording the command buffer (resets the previous recording). */
int kp_vk_begin(kp_vk *vk, kf_error *err);

/* Ends, submits and waits for the recording. */
int kp_vk_submit_wait(kp_vk *vk, kf_error *err);

/* Records a full memory barrier between compute/transfer work in the command buffer. */
void kp_vk_barrier(kp_vk *vk);

/* Records a dispatch of `items` invocations of a 64-wide shader as a 2D grid that stays under
 * maxComputeWorkGroupCount; returns the x group count the shader needs to rebuild its index
 * (the caller pushes it before calling). */
uint32_t kp_vk_groups_x(const kp_vk *vk, uint64_t items);
void kp_vk_dispatch(kp_vk *vk, uint64_t items);

#ifdef __cplusplus
}
#endif
#endif
