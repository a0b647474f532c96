/* vk.c - Vulkan instance, device, buffers, pipelines and submissions for the bake backends. */
#include "pipeline/bake/vulkan/vk.h"

#include "formats/alloc.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

enum { MAX_DEVICES = 16, LOCAL_SIZE = 64 };

static const char VALIDATION_LAYER[] = "VK_LAYER_KHRONOS_validation";

static int vkfail(kf_error *err, VkResult r, const char *what)
{
	return kf_fail(err, KF_ERR_DEVICE, "Vulkan: %s failed (VkResult %d)", what, (int)r);
}

static VKAPI_ATTR VkBool32 VKAPI_CALL on_message(VkDebugUtilsMessageSeverityFlagBitsEXT sev,
	VkDebugUtilsMessageTypeFlagsEXT type, const VkDebugUtilsMessengerCallbackDataEXT *data,
	void *user)
{
	(void)type;
	kp_vk_config *cfg = user;
	if (!cfg || !(sev & (VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT |
		VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT)))
		return VK_FALSE;
	/* the layer may call from driver threads: count atomically, keep the first text */
	if (__atomic_fetch_add(&cfg->messages, 1, __ATOMIC_SEQ_CST) == 0 && data && data->pMessage)
		snprintf(cfg->first_message, sizeof cfg->first_message, "%s", data->pMessage);
	return VK_FALSE;
}

/* 1 when the layer is installed, 0 when not, -1 out of memory. */
static int layer_present(const char *name)
{
	uint32_t n = 0;
	if (vkEnumerateInstanceLayerProperties(&n, NULL) != VK_SUCCESS || n == 0)
		return 0;
	VkLayerProperties *l = kf_calloc(n, sizeof *l);
	if (!l)
		return -1;
	bool found = false;
	if (vkEnumerateInstanceLayerProperties(&n, l) == VK_SUCCESS)
		for (uint32_t i = 0; i < n; i++)
			found |= strcmp(l[i].layerName, name) == 0;
	free(l);
	return found ? 1 : 0;
}

static int make_instance(kp_vk *vk, kp_vk_config *cfg, kf_error *err)
{
	bool validate = cfg && cfg->validation;
	int present = validate ? layer_present(VALIDATION_LAYER) : 1;
	if (present < 0)
		return kf_nomem(err, "Vulkan: the instance's layer list");
	if (!present)
		return kf_fail(err, KF_ERR_DEVICE, "Vulkan: validation asked for but %s is not installed",
			VALIDATION_LAYER);
	VkApplicationInfo app = {
		.sType = VK_STRUCTURE_TYPE_APPLICATION_INFO,
		.pApplicationName = "kiln",
		.apiVersion = VK_API_VERSION_1_1,
	};
	const char *layers[] = { VALIDATION_LAYER };
	const char *exts[] = { VK_EXT_DEBUG_UTILS_EXTENSION_NAME };
	VkDebugUtilsMessengerCreateInfoEXT mi = {
		.sType = VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CREATE_INFO_EXT,
		.messageSeverity = VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT |
			VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT,
		.messageType = VK_DEBUG_UTILS_MESSAGE_TYPE_GENERAL_BIT_EXT |
			VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT |
			VK_DEBUG_UTILS_MESSAGE_TYPE_PERFORMANCE_BIT_EXT,
		.pfnUserCallback = on_message,
		.pUserData = cfg,
	};
	VkInstanceCreateInfo ci = {
		.sType = VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO,
		.pNext = validate ? &mi : NULL, /* also catches messages of instance creation */
		.pApplicationInfo = &app,
		.enabledLayerCount = validate ? 1 : 0,
		.ppEnabledLayerNames = layers,
		.enabledExtensionCount = validate ? 1 : 0,
		.ppEnabledExtensionNames = exts,
	};
	VkResult r = vkCreateInstance(&ci, NULL, &vk->instance);
	if (r != VK_SUCCESS) {
		vk->instance = VK_NULL_HANDLE;
		return r == VK_ERROR_INCOMPATIBLE_DRIVER
			? kf_fail(err, KF_ERR_DEVICE, "Vulkan: no driver (VK_ERROR_INCOMPATIBLE_DRIVER)")
			: vkfail(err, r, "vkCreateInstance");
	}
	if (validate) {
		PFN_vkCreateDebugUtilsMessengerEXT create = (PFN_vkCreateDebugUtilsMessengerEXT)
			vkGetInstanceProcAddr(vk->instance, "vkCreateDebugUtilsMessengerEXT");
		if (!create || (r = create(vk->instance, &mi, NULL, &vk->messenger)) != VK_SUCCESS)
			return kf_fail(err, KF_ERR_DEVICE, "Vulkan: cannot create the debug messenger");
	}
	return 0;
}

static const char *type_name(VkPhysicalDeviceType t)
{
	switch (t) {
	case VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU: return "discrete";
	case VK_PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU: return "integrated";
	case VK_PHYSICAL_DEVICE_TYPE_VIRTUAL_GPU: return "virtual";
	case VK_PHYSICAL_DEVICE_TYPE_CPU: return "cpu";
	default: return "other";
	}
}

static int compute_family(VkPhysicalDevice pd)
{
	uint32_t n = 0;
	vkGetPhysicalDeviceQueueFamilyProperties(pd, &n, NULL);
	VkQueueFamilyProperties q[32];
	if (n > 32)
		n = 32;
	vkGetPhysicalDeviceQueueFamilyProperties(pd, &n, q);
	for (uint32_t i = 0; i < n; i++)
		if (q[i].queueFlags & VK_QUEUE_COMPUTE_BIT)
			return (int)i;
	return -1;
}

/* What the bake shaders need: Vulkan 1.1, 64-bit integers (the 64-bit sort keys), 64-bit
 * floats (the walk's and the direct light's footprint tests and subsample points, in the
 * CPU's double arithmetic), 26 storage buffers per stage, 64-wide workgroups. */
static void describe(VkPhysicalDevice pd, kp_vk_device_info *info)
{
	memset(info, 0, sizeof *info);
	VkPhysicalDeviceSubgroupProperties sg = { .sType = VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_SUBGROUP_PROPERTIES };
	VkPhysicalDeviceProperties2 p2 = { .sType = VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PROPERTIES_2, .pNext = &sg };
	VkPhysicalDeviceProperties p;
	vkGetPhysicalDeviceProperties(pd, &p);
	if (p.apiVersion >= VK_API_VERSION_1_1)
		vkGetPhysicalDeviceProperties2(pd, &p2);
	VkPhysicalDeviceFeatures f;
	vkGetPhysicalDeviceFeatures(pd, &f);
	snprintf(info->name, sizeof info->name, "%s", p.deviceName);
	info->type = type_name(p.deviceType);
	info->api_version = p.apiVersion;
	info->max_storage_buffer_range = p.limits.maxStorageBufferRange;
	info->max_shared_memory = p.limits.maxComputeSharedMemorySize;
	info->max_workgroup_invocations = p.limits.maxComputeWorkGroupInvocations;
	for (int k = 0; k < 3; k++)
		info->max_workgroup_count[k] = p.limits.maxComputeWorkGroupCount[k];
	info->max_storage_buffers_per_stage = p.limits.maxPerStageDescriptorStorageBuffers;
	info->subgroup_size = sg.subgroupSize;
	info->suitable = true;
	if (p.apiVersion < VK_API_VERSION_1_1)
		snprintf(info->why_not, sizeof info->why_not, "Vulkan 1.1 needed");
	else if (!f.shaderInt64)
		snprintf(info->why_not, sizeof info->why_not, "no shaderInt64");
	else if (!f.shaderFloat64)
		snprintf(info->why_not, sizeof info->why_not, "no shaderFloat64");
	else if (p.limits.maxPerStageDescriptorStorageBuffers < 26)
		snprintf(info->why_not, sizeof info->why_not,
			"maxPerStageDescriptorStorageBuffers %u < 26", p.limits.maxPerStageDescriptorStorageBuffers);
	else if (p.limits.maxComputeWorkGroupSize[0] < LOCAL_SIZE ||
		p.limits.maxComputeWorkGroupInvocations < 128)
		snprintf(info->why_not, sizeof info->why_not, "workgroups too small");
	else if (compute_family(pd) < 0)
		snprintf(info->why_not, sizeof info->why_not, "no compute queue");
	else
		return;
	info->suitable = false;
}

static int rank(const kp_vk_device_info *d)
{
	if (!d->suitable)
		return -1;
	return !strcmp(d->type, "discrete") ? 4 : !strcmp(d->type, "integrated") ? 3 :
		!strcmp(d->type, "virtual") ? 2 : 1;
}

int kp_vk_best_device(const kp_vk_device_info *dev, uint32_t n)
{
	int pick = -1, best = -1;
	for (uint32_t i = 0; i < n; i++)
		if (rank(&dev[i]) > best) {
			best = rank(&dev[i]);
			pick = (int)i;
		}
	return pick;
}

static int physical_devices(VkInstance inst, VkPhysicalDevice *pd, uint32_t *n, kf_error *err)
{
	*n = MAX_DEVICES;
	VkResult r = vkEnumeratePhysicalDevices(inst, n, pd);
	if (r != VK_SUCCESS && r != VK_INCOMPLETE)
		return vkfail(err, r, "vkEnumeratePhysicalDevices");
	return 0;
}

int kp_vk_list_devices(kp_vk_device_info *out, uint32_t cap, uint32_t *count, kf_error *err)
{
	kp_vk vk;
	memset(&vk, 0, sizeof vk);
	*count = 0;
	if (make_instance(&vk, NULL, err))
		return -1;
	VkPhysicalDevice pd[MAX_DEVICES];
	uint32_t n;
	int rc = physical_devices(vk.instance, pd, &n, err);
	if (rc == 0) {
		for (uint32_t i = 0; i < n && i < cap; i++)
			describe(pd[i], &out[i]);
		*count = n;
	}
	vkDestroyInstance(vk.instance, NULL);
	return rc;
}

void kp_vk_close(kp_vk *vk)
{
	if (vk->dev) {
		vkDeviceWaitIdle(vk->dev);
		if (vk->fence)
			vkDestroyFence(vk->dev, vk->fence, NULL);
		if (vk->pool)
			vkDestroyCommandPool(vk->dev, vk->pool, NULL);
		vkDestroyDevice(vk->dev, NULL);
	}
	if (vk->messenger) {
		PFN_vkDestroyDebugUtilsMessengerEXT destroy = (PFN_vkDestroyDebugUtilsMessengerEXT)
			vkGetInstanceProcAddr(vk->instance, "vkDestroyDebugUtilsMessengerEXT");
		if (destroy)
			destroy(vk->instance, vk->messenger, NULL);
	}
	if (vk->instance)
		vkDestroyInstance(vk->instance, NULL);
	memset(vk, 0, sizeof *vk);
}

int kp_vk_open(kp_vk *vk, kp_vk_config *cfg, kf_error *err)
{
	memset(vk, 0, sizeof *vk);
	vk->config = cfg;
	if (make_instance(vk, cfg, err)) {
		kp_vk_close(vk);
		return -1;
	}
	VkPhysicalDevice pd[MAX_DEVICES];
	uint32_t n;
	if (physical_devices(vk->instance, pd, &n, err)) {
		kp_vk_close(vk);
		return -1;
	}
	int pick = -1;
	kp_vk_device_info info, all[MAX_DEVICES];
	for (uint32_t i = 0; i < n; i++)
		describe(pd[i], &all[i]);
	if (cfg && cfg->device >= 0) {
		if ((uint32_t)cfg->device < n) {
			if (!all[cfg->device].suitable) {
				kp_vk_close(vk);
				return kf_fail(err, KF_ERR_DEVICE, "Vulkan device %d (%s) cannot bake: %s",
					cfg->device, all[cfg->device].name, all[cfg->device].why_not);
			}
			pick = cfg->device;
		}
	} else {
		pick = kp_vk_best_device(all, n); /* what kp_bake_vk_available reports */
	}
	if (pick < 0) {
		kp_vk_close(vk);
		return cfg && cfg->device >= 0
			? kf_fail(err, KF_ERR_DEVICE, "no Vulkan device %d (%u found)", cfg->device, n)
			: kf_fail(err, KF_ERR_DEVICE, "no Vulkan device kiln can bake on (%u found)", n);
	}
	vk->phys = pd[pick];
	describe(vk->phys, &info);
	vk->subgroup_size = info.subgroup_size;
	vkGetPhysicalDeviceProperties(vk->phys, &vk->props);
	vkGetPhysicalDeviceMemoryProperties(vk->phys, &vk->memprops);
	vk->queue_family = (uint32_t)compute_family(vk->phys);
	float prio = 1.0f;
	VkDeviceQueueCreateInfo qi = {
		.sType = VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO,
		.queueFamilyIndex = vk->queue_family,
		.queueCount = 1,
		.pQueuePriorities = &prio,
	};
	VkPhysicalDeviceFeatures feat = { .shaderInt64 = VK_TRUE, .shaderFloat64 = VK_TRUE };
	VkDeviceCreateInfo di = {
		.sType = VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO,
		.queueCreateInfoCount = 1,
		.pQueueCreateInfos = &qi,
		.pEnabledFeatures = &feat,
	};
	VkResult r = vkCreateDevice(vk->phys, &di, NULL, &vk->dev);
	if (r != VK_SUCCESS) {
		vk->dev = VK_NULL_HANDLE;
		kp_vk_close(vk);
		return vkfail(err, r, "vkCreateDevice");
	}
	vkGetDeviceQueue(vk->dev, vk->queue_family, 0, &vk->queue);
	VkCommandPoolCreateInfo pi = {
		.sType = VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO,
		.flags = VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT,
		.queueFamilyIndex = vk->queue_family,
	};
	VkCommandBufferAllocateInfo ai = {
		.sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO,
		.commandBufferCount = 1,
		.level = VK_COMMAND_BUFFER_LEVEL_PRIMARY,
	};
	VkFenceCreateInfo fi = { .sType = VK_STRUCTURE_TYPE_FENCE_CREATE_INFO };
	if ((r = vkCreateCommandPool(vk->dev, &pi, NULL, &vk->pool)) != VK_SUCCESS ||
		((ai.commandPool = vk->pool), (r = vkAllocateCommandBuffers(vk->dev, &ai, &vk->cmd)) != VK_SUCCESS) ||
		(r = vkCreateFence(vk->dev, &fi, NULL, &vk->fence)) != VK_SUCCESS) {
		kp_vk_close(vk);
		return vkfail(err, r, "command pool, buffer or fence creation");
	}
	return 0;
}

/* Host-visible coherent memory, device-local too where the device has such a type (UMA,
 * resizable BAR): the bake reads its few results straight from mapped memory. */
static int memory_type(const kp_vk *vk, uint32_t bits)
{
	const VkMemoryPropertyFlags need = VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_COHERENT_BIT;
	int fallback = -1;
	for (uint32_t i = 0; i < vk->memprops.memoryTypeCount; i++) {
		VkMemoryPropertyFlags f = vk->memprops.memoryTypes[i].propertyFlags;
		if (!(bits & (1u << i)) || (f & need) != need)
			continue;
		if (f & VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT)
			return (int)i;
		if (fallback < 0)
			fallback = (int)i;
	}
	return fallback;
}

int kp_vk_buffer_create(kp_vk *vk, VkDeviceSize size, const char *what, kp_vk_buffer *b,
	kf_error *err)
{
	memset(b, 0, sizeof *b);
	if (size < 16)
		size = 16;
	size = (size + 15) & ~(VkDeviceSize)15;
	if (size > vk->props.limits.maxStorageBufferRange)
		return kf_fail(err, KF_ERR_LIMIT,
			"%s needs a %llu-byte storage buffer: over the device's maxStorageBufferRange of %u bytes",
			what, (unsigned long long)size, vk->props.limits.maxStorageBufferRange);
	VkBufferCreateInfo bi = {
		.sType = VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO,
		.size = size,
		.usage = VK_BUFFER_USAGE_STORAGE_BUFFER_BIT | VK_BUFFER_USAGE_TRANSFER_DST_BIT |
			VK_BUFFER_USAGE_TRANSFER_SRC_BIT,
		.sharingMode = VK_SHARING_MODE_EXCLUSIVE,
	};
	VkResult r = vkCreateBuffer(vk->dev, &bi, NULL, &b->buf);
	if (r != VK_SUCCESS) {
		b->buf = VK_NULL_HANDLE;
		return vkfail(err, r, "vkCreateBuffer");
	}
	VkMemoryRequirements req;
	vkGetBufferMemoryRequirements(vk->dev, b->buf, &req);
	int mt = memory_type(vk, req.memoryTypeBits);
	if (mt < 0) {
		kp_vk_buffer_destroy(vk, b);
		return kf_fail(err, KF_ERR_DEVICE, "Vulkan: no host-visible memory for %s", what);
	}
	VkMemoryAllocateInfo mi = {
		.sType = VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO,
		.allocationSize = req.size,
		.memoryTypeIndex = (uint32_t)mt,
	};
	if ((r = vkAllocateMemory(vk->dev, &mi, NULL, &b->mem)) != VK_SUCCESS) {
		b->mem = VK_NULL_HANDLE;
		kp_vk_buffer_destroy(vk, b);
		return r == VK_ERROR_OUT_OF_DEVICE_MEMORY || r == VK_ERROR_OUT_OF_HOST_MEMORY
			? kf_fail(err, KF_ERR_NOMEM, "Vulkan: out of memory for %s (%llu bytes)", what,
				(unsigned long long)size)
			: vkfail(err, r, "vkAllocateMemory");
	}
	if ((r = vkBindBufferMemory(vk->dev, b->buf, b->mem, 0)) != VK_SUCCESS ||
		(r = vkMapMemory(vk->dev, b->mem, 0, VK_WHOLE_SIZE, 0, &b->map)) != VK_SUCCESS) {
		kp_vk_buffer_destroy(vk, b);
		return vkfail(err, r, "binding or mapping buffer memory");
	}
	memset(b->map, 0, (size_t)size);
	b->size = size;
	return 0;
}

void kp_vk_buffer_destroy(kp_vk *vk, kp_vk_buffer *b)
{
	if (b->buf)
		vkDestroyBuffer(vk->dev, b->buf, NULL);
	if (b->mem)
		vkFreeMemory(vk->dev, b->mem, NULL); /* unmaps implicitly */
	memset(b, 0, sizeof *b);
}

int kp_vk_pipeline(kp_vk *vk, const uint32_t *spirv, size_t bytes, VkPipelineLayout layout,
	VkPipeline *out, kf_error *err)
{
	VkShaderModuleCreateInfo si = {
		.sType = VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO,
		.codeSize = bytes,
		.pCode = spirv,
	};
	VkShaderModule mod;
	VkResult r = vkCreateShaderModule(vk->dev, &si, NULL, &mod);
	if (r != VK_SUCCESS)
		return vkfail(err, r, "vkCreateShaderModule");
	VkComputePipelineCreateInfo ci = {
		.sType = VK_STRUCTURE_TYPE_COMPUTE_PIPELINE_CREATE_INFO,
		.stage = {
			.sType = VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO,
			.stage = VK_SHADER_STAGE_COMPUTE_BIT,
			.module = mod,
			.pName = "main",
		},
		.layout = layout,
	};
	r = vkCreateComputePipelines(vk->dev, VK_NULL_HANDLE, 1, &ci, NULL, out);
	vkDestroyShaderModule(vk->dev, mod, NULL);
	if (r != VK_SUCCESS) {
		*out = VK_NULL_HANDLE;
		return vkfail(err, r, "vkCreateComputePipelines");
	}
	return 0;
}

int kp_vk_begin(kp_vk *vk, kf_error *err)
{
	VkCommandBufferBeginInfo bi = {
		.sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO,
		.flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT,
	};
	VkResult r = vkResetCommandBuffer(vk->cmd, 0);
	if (r == VK_SUCCESS)
		r = vkBeginCommandBuffer(vk->cmd, &bi);
	if (r != VK_SUCCESS)
		return vkfail(err, r, "vkBeginCommandBuffer");
	vk->recording = true;
	return 0;
}

int kp_vk_submit_wait(kp_vk *vk, kf_error *err)
{
	vk->recording = false;
	kp_vk_barrier(vk); /* device writes -> host reads after the fence */
	VkResult r = vkEndCommandBuffer(vk->cmd);
	if (r != VK_SUCCESS)
		return vkfail(err, r, "vkEndCommandBuffer");
	VkSubmitInfo si = {
		.sType = VK_STRUCTURE_TYPE_SUBMIT_INFO,
		.commandBufferCount = 1,
		.pCommandBuffers = &vk->cmd,
	};
	if ((r = vkResetFences(vk->dev, 1, &vk->fence)) != VK_SUCCESS ||
		(r = vkQueueSubmit(vk->queue, 1, &si, vk->fence)) != VK_SUCCESS)
		return vkfail(err, r, "vkQueueSubmit");
	/* results are read from host-coherent mapped memory after this fence */
	if ((r = vkWaitForFences(vk->dev, 1, &vk->fence, VK_TRUE, UINT64_MAX)) != VK_SUCCESS)
		return r == VK_ERROR_DEVICE_LOST
			? kf_fail(err, KF_ERR_DEVICE, "Vulkan: device lost (a shader ran too long or faulted)")
			: vkfail(err, r, "vkWaitForFences");
	return 0;
}

void kp_vk_barrier(kp_vk *vk)
{
	VkMemoryBarrier mb = {
		.sType = VK_STRUCTURE_TYPE_MEMORY_BARRIER,
		.srcAccessMask = VK_ACCESS_SHADER_WRITE_BIT | VK_ACCESS_TRANSFER_WRITE_BIT | VK_ACCESS_HOST_WRITE_BIT,
		.dstAccessMask = VK_ACCESS_SHADER_READ_BIT | VK_ACCESS_SHADER_WRITE_BIT |
			VK_ACCESS_TRANSFER_WRITE_BIT | VK_ACCESS_HOST_READ_BIT,
	};
	vkCmdPipelineBarrier(vk->cmd,
		VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT | VK_PIPELINE_STAGE_TRANSFER_BIT | VK_PIPELINE_STAGE_HOST_BIT,
		VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT | VK_PIPELINE_STAGE_TRANSFER_BIT | VK_PIPELINE_STAGE_HOST_BIT,
		0, 1, &mb, 0, NULL, 0, NULL);
}

uint32_t kp_vk_groups_x(const kp_vk *vk, uint64_t items)
{
	uint64_t groups = (items + LOCAL_SIZE - 1) / LOCAL_SIZE;
	uint64_t cap = vk->props.limits.maxComputeWorkGroupCount[0];
	if (cap > 65535)
		cap = 65535;
	return (uint32_t)(groups < cap ? (groups ? groups : 1) : cap);
}

void kp_vk_dispatch(kp_vk *vk, uint64_t items)
{
	uint64_t groups = (items + LOCAL_SIZE - 1) / LOCAL_SIZE;
	uint32_t gx = kp_vk_groups_x(vk, items);
	uint64_t gy = (groups + gx - 1) / gx;
	if (gy == 0)
		gy = 1;
	vkCmdDispatch(vk->cmd, gx, (uint32_t)gy, 1);
}
