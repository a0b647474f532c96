/* vk_keep_loaded.h - keeps Mesa's lavapipe driver, its LLVM and the Khronos validation layer
 * mapped for the whole test process. The Vulkan loader unloads them at vkDestroyInstance; their
 * allocations that outlive it then show in LeakSanitizer's report with unknown-module frames,
 * which no suppression can name (tests/lsan_vulkan.supp names these libraries), so whether a
 * run failed depended on how each stack happened to unwind. */
#ifndef KILN_VK_KEEP_LOADED_H
#define KILN_VK_KEEP_LOADED_H

#include <dlfcn.h>
#include <stddef.h>

static inline void vk_keep_loaded(void)
{
	static const char *libs[] = {"libvulkan_lvp.so", "libVkLayer_khronos_validation.so", "libLLVM-15.so.1"};
	for (size_t i = 0; i < sizeof libs / sizeof libs[0]; i++)
		(void)dlopen(libs[i], RTLD_NOW | RTLD_NODELETE); /* absent elsewhere: nothing to keep */
}

#endif
