/* devices.c - `kiln devices` and what `--device auto` picks (kiln build, kiln bake). */
#include <stdio.h>
#include <string.h>

#include "cmd/cmd.h"
#include "pipeline/bake/vulkan/vk.h"

/* What --device auto picks: Vulkan on a GPU, else the CPU baker. A CPU implementation of
 * Vulkan (lavapipe) bakes the same numbers several times slower than the CPU baker on the same
 * cores, so auto does not take it. why gets the choice in words. */
bool kc_auto_device(char *why, size_t n)
{
	kp_vk_device_info dev[8];
	uint32_t count = 0;
	kf_error verr;
	const char *gpu = NULL, *cpu_vk = NULL;
	if (kp_vk_list_devices(dev, 8, &count, &verr) == 0) {
		/* the device a Vulkan bake would open (vk.h ranks them), when it is a GPU */
		int best = kp_vk_best_device(dev, count < 8 ? count : 8);
		if (best >= 0 && strcmp(dev[best].type, "cpu") != 0)
			gpu = dev[best].name;
		else if (best >= 0)
			cpu_vk = dev[best].name;
	}
	if (gpu)
		snprintf(why, n, "vulkan (%s)", gpu);
	else if (cpu_vk)
		snprintf(why, n, "cpu (the Vulkan device, %s, runs on the CPU; --device vulkan uses it)", cpu_vk);
	else
		snprintf(why, n, "cpu (no Vulkan device)");
	return gpu != NULL;
}

/* `kiln devices`: the Vulkan devices the loader sees and whether kiln can bake on them. */
int kc_cmd_devices(int argc, char **argv)
{
	if (argc > 1 && kc_is_help(argv[1])) {
		fputs("usage: kiln devices\n\nLists the Vulkan devices kiln sees (name, type, Vulkan "
			"version, key limits)\nand which one `--device auto` would use; the CPU "
			"baker is always there.\n", stdout);
		return KC_EXIT_OK;
	}
	kp_vk_device_info dev[16];
	uint32_t n = 0;
	kf_error err = {0};
	if (kp_vk_list_devices(dev, 16, &n, &err) != 0) {
		if (err.id == KF_ERR_NOMEM)
			return kc_report(&err);
		printf("cpu: the reference baker\nvulkan: none (%s)\n", err.msg);
		return KC_EXIT_OK;
	}
	printf("cpu: the reference baker\n");
	if (n == 0)
		printf("vulkan: no devices\n");
	for (uint32_t i = 0; i < n && i < 16; i++) {
		const kp_vk_device_info *d = &dev[i];
		printf("vulkan %u: %s (%s), Vulkan %u.%u.%u\n", i, d->name, d->type,
			VK_API_VERSION_MAJOR(d->api_version), VK_API_VERSION_MINOR(d->api_version),
			VK_API_VERSION_PATCH(d->api_version));
		printf("  maxStorageBufferRange %llu, shared memory %u B, workgroup invocations %u, "
			"workgroup count %u x %u x %u, storage buffers per stage %u, subgroup %u\n",
			(unsigned long long)d->max_storage_buffer_range, d->max_shared_memory,
			d->max_workgroup_invocations, d->max_workgroup_count[0], d->max_workgroup_count[1],
			d->max_workgroup_count[2], d->max_storage_buffers_per_stage, d->subgroup_size);
		printf("  %s%s\n", d->suitable ? "can bake" : "cannot bake: ", d->suitable ? "" : d->why_not);
	}
	char why[512];
	kc_auto_device(why, sizeof why);
	printf("auto: %s\n", why);
	return KC_EXIT_OK;
}
