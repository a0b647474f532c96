/* test_glsl_sampler.c - shaders/gi_sample.glsl run in a Vulkan compute shader (lavapipe here;
 * any driver elsewhere) against formats/sampler.c at random points, for the default storage
 * (half band 0, 8-bit band 1) and, where the device filters it, float storage. Then the
 * reflection-probe cube layout: a KTX2 cube array from kf_ktx2_encode_cube sampled as a
 * samplerCubeArray and as samplerCube views (tests/cube_sampler_test.comp) returns the texel
 * formats/cube.h's kf_cube_face_st selects (run_cube_case).
 *
 * Tolerance, from the filtering precision the device reports: hardware trilinear filtering
 * quantises each axis's weight to subTexelPrecisionBits (Vulkan requires >= 4; lavapipe has
 * 8), so a component may differ from exact weights by up to 3 * 2^-bits times the spread of
 * the 8 texels it blends; an 8-bit UNORM filter may also round to 8 bits after each of its
 * three lerps (x, then y, then z: 3 x half a step, step = scale / 255). Everything else
 * (float transforms, half decode) is ~1e-6 relative. The test prints the measured worst
 * error as a fraction of this bound.
 *
 * Measured on lavapipe (Mesa 22.3.6, llvmpipe LLVM 15, 2048 queries): float and half
 * textures filter at float precision (band 0 within 3.4e-7 relative, float band 1 within
 * 5e-7); R8G8B8A8_UNORM band 1 differs by up to 1.43 steps, 0.72 of the bound: llvmpipe's
 * 8-bit path quantises the weights and rounds between lerps, so a bound of one step would
 * fail there.
 *
 * The Vulkan instance must come up: there is always lavapipe here, so no driver is a
 * failure, not a skip. VK_LAYER_KHRONOS_validation is enabled when installed and any
 * warning or error it reports fails the test. */
#include "vk_keep_loaded.h"
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <vulkan/vulkan.h>

#include "cube_array_test_spv.h"
#include "cube_views_test_spv.h"
#include "formats/compress.h"
#include "formats/cube.h"
#include "formats/ktx2.h"
#include "formats/sampler.h"
#include "formats/sky.h"
#include "formats/shmath.h"
#include "gi_sample_test_spv.h"
#include "pipeline/volume/seam.h"
#include "pipeline/volume/varres.h"
#include "test.h"
#include "volume_fixture.h"

static int validation_messages;

static VKAPI_ATTR VkBool32 VKAPI_CALL on_debug(VkDebugUtilsMessageSeverityFlagBitsEXT sev,
	VkDebugUtilsMessageTypeFlagsEXT type, const VkDebugUtilsMessengerCallbackDataEXT *data,
	void *user)
{
	(void)type; (void)user;
	if (sev & (VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT | VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT)) {
		validation_messages++;
		fprintf(stderr, "validation: %s\n", data->pMessage);
	}
	return VK_FALSE;
}

#define VK(call) do { VkResult r_ = (call); if (r_ != VK_SUCCESS) { \
	fprintf(stderr, "%s:%d: %s failed: %d\n", __FILE__, __LINE__, #call, (int)r_); \
	REQUIRE(r_ == VK_SUCCESS); } } while (0)

typedef struct gpu {
	VkInstance instance;
	VkDebugUtilsMessengerEXT messenger;
	VkPhysicalDevice phys;
	VkPhysicalDeviceProperties props;
	VkPhysicalDeviceMemoryProperties mem;
	VkDevice dev;
	VkQueue queue;
	uint32_t family;
	VkCommandPool pool;
	int cube_array; /* the imageCubeArray feature, enabled where the device has it */
} gpu;

static uint32_t memory_type(const gpu *g, uint32_t bits, VkMemoryPropertyFlags want)
{
	for (uint32_t i = 0; i < g->mem.memoryTypeCount; i++)
		if ((bits & (1u << i)) && (g->mem.memoryTypes[i].propertyFlags & want) == want)
			return i;
	REQUIRE(!"no suitable memory type");
	return 0;
}

static void gpu_init(gpu *g)
{
	memset(g, 0, sizeof *g);
	/* lavapipe is installed here; point the loader at it unless the caller chose a driver */
	const char *lvp = "/usr/share/vulkan/icd.d/lvp_icd.x86_64.json";
	if (!getenv("VK_ICD_FILENAMES") && !getenv("VK_DRIVER_FILES") && access(lvp, R_OK) == 0)
		setenv("VK_ICD_FILENAMES", lvp, 0);
	uint32_t nl = 0;
	vkEnumerateInstanceLayerProperties(&nl, NULL);
	VkLayerProperties *layers = calloc(nl + 1, sizeof *layers);
	vkEnumerateInstanceLayerProperties(&nl, layers);
	int have_validation = 0;
	for (uint32_t i = 0; i < nl; i++)
		have_validation |= strcmp(layers[i].layerName, "VK_LAYER_KHRONOS_validation") == 0;
	free(layers);
	uint32_t ne = 0;
	vkEnumerateInstanceExtensionProperties(NULL, &ne, NULL);
	VkExtensionProperties *exts = calloc(ne + 1, sizeof *exts);
	vkEnumerateInstanceExtensionProperties(NULL, &ne, exts);
	int have_debug = 0;
	for (uint32_t i = 0; i < ne; i++)
		have_debug |= strcmp(exts[i].extensionName, VK_EXT_DEBUG_UTILS_EXTENSION_NAME) == 0;
	free(exts);
	if (have_validation)
		have_debug = 1; /* the layer provides it */
	printf("validation layer: %s\n", have_validation ? "enabled" : "not installed");

	VkDebugUtilsMessengerCreateInfoEXT dbg = {
		.sType = VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CREATE_INFO_EXT,
		.messageSeverity = VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT |
			VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT,
		.messageType = VK_DEBUG_UTILS_MESSAGE_TYPE_GENERAL_BIT_EXT |
			VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT |
			VK_DEBUG_UTILS_MESSAGE_TYPE_PERFORMANCE_BIT_EXT,
		.pfnUserCallback = on_debug,
	};
	const char *layer_names[1] = {"VK_LAYER_KHRONOS_validation"};
	const char *ext_names[1] = {VK_EXT_DEBUG_UTILS_EXTENSION_NAME};
	VkApplicationInfo app = {.sType = VK_STRUCTURE_TYPE_APPLICATION_INFO,
		.pApplicationName = "kiln test_glsl_sampler", .apiVersion = VK_API_VERSION_1_1};
	VkInstanceCreateInfo ici = {.sType = VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO,
		.pNext = have_debug ? &dbg : NULL, .pApplicationInfo = &app,
		.enabledLayerCount = have_validation ? 1 : 0, .ppEnabledLayerNames = layer_names,
		.enabledExtensionCount = have_debug ? 1 : 0, .ppEnabledExtensionNames = ext_names};
	VkResult r = vkCreateInstance(&ici, NULL, &g->instance);
	CHECKF(r == VK_SUCCESS, "vkCreateInstance failed (%d): no Vulkan driver; lavapipe "
		"(mesa-vulkan-drivers) is expected here", (int)r);
	REQUIRE(r == VK_SUCCESS);
	if (have_debug) {
		PFN_vkCreateDebugUtilsMessengerEXT create = (PFN_vkCreateDebugUtilsMessengerEXT)
			vkGetInstanceProcAddr(g->instance, "vkCreateDebugUtilsMessengerEXT");
		REQUIRE(create);
		VK(create(g->instance, &dbg, NULL, &g->messenger));
	}
	uint32_t nd = 0;
	VK(vkEnumeratePhysicalDevices(g->instance, &nd, NULL));
	CHECKF(nd > 0, "no Vulkan physical device");
	REQUIRE(nd > 0);
	VkPhysicalDevice *devs = calloc(nd, sizeof *devs);
	VK(vkEnumeratePhysicalDevices(g->instance, &nd, devs));
	g->phys = devs[0];
	free(devs);
	vkGetPhysicalDeviceProperties(g->phys, &g->props);
	vkGetPhysicalDeviceMemoryProperties(g->phys, &g->mem);
	printf("device: %s, subTexelPrecisionBits %u\n", g->props.deviceName,
		g->props.limits.subTexelPrecisionBits);
	uint32_t nq = 0;
	vkGetPhysicalDeviceQueueFamilyProperties(g->phys, &nq, NULL);
	VkQueueFamilyProperties *qf = calloc(nq, sizeof *qf);
	vkGetPhysicalDeviceQueueFamilyProperties(g->phys, &nq, qf);
	g->family = UINT32_MAX;
	for (uint32_t i = 0; i < nq && g->family == UINT32_MAX; i++)
		if (qf[i].queueFlags & VK_QUEUE_COMPUTE_BIT)
			g->family = i;
	free(qf);
	REQUIRE(g->family != UINT32_MAX);
	float prio = 1;
	VkDeviceQueueCreateInfo qci = {.sType = VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO,
		.queueFamilyIndex = g->family, .queueCount = 1, .pQueuePriorities = &prio};
	/* the reflection-probe cube check samples a samplerCubeArray where the device can */
	VkPhysicalDeviceFeatures have, want = {0};
	vkGetPhysicalDeviceFeatures(g->phys, &have);
	want.imageCubeArray = have.imageCubeArray;
	g->cube_array = have.imageCubeArray == VK_TRUE;
	VkDeviceCreateInfo dci = {.sType = VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO,
		.queueCreateInfoCount = 1, .pQueueCreateInfos = &qci, .pEnabledFeatures = &want};
	VK(vkCreateDevice(g->phys, &dci, NULL, &g->dev));
	vkGetDeviceQueue(g->dev, g->family, 0, &g->queue);
	VkCommandPoolCreateInfo pci = {.sType = VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO,
		.queueFamilyIndex = g->family};
	VK(vkCreateCommandPool(g->dev, &pci, NULL, &g->pool));
}

static void gpu_free(gpu *g)
{
	vkDestroyCommandPool(g->dev, g->pool, NULL);
	vkDestroyDevice(g->dev, NULL);
	if (g->messenger) {
		PFN_vkDestroyDebugUtilsMessengerEXT destroy = (PFN_vkDestroyDebugUtilsMessengerEXT)
			vkGetInstanceProcAddr(g->instance, "vkDestroyDebugUtilsMessengerEXT");
		destroy(g->instance, g->messenger, NULL);
	}
	vkDestroyInstance(g->instance, NULL);
}

typedef struct buffer { VkBuffer buf; VkDeviceMemory mem; void *map; } buffer;

static buffer make_buffer(const gpu *g, VkDeviceSize size, VkBufferUsageFlags usage)
{
	buffer b = {0};
	VkBufferCreateInfo bci = {.sType = VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO, .size = size,
		.usage = usage, .sharingMode = VK_SHARING_MODE_EXCLUSIVE};
	VK(vkCreateBuffer(g->dev, &bci, NULL, &b.buf));
	VkMemoryRequirements mr;
	vkGetBufferMemoryRequirements(g->dev, b.buf, &mr);
	VkMemoryAllocateInfo mai = {.sType = VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO,
		.allocationSize = mr.size, .memoryTypeIndex = memory_type(g, mr.memoryTypeBits,
			VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_COHERENT_BIT)};
	VK(vkAllocateMemory(g->dev, &mai, NULL, &b.mem));
	VK(vkBindBufferMemory(g->dev, b.buf, b.mem, 0));
	VK(vkMapMemory(g->dev, b.mem, 0, VK_WHOLE_SIZE, 0, &b.map));
	return b;
}

static void free_buffer(const gpu *g, buffer *b)
{
	vkDestroyBuffer(g->dev, b->buf, NULL);
	vkFreeMemory(g->dev, b->mem, NULL);
}

static VkFormat tex_format(const kf_volume *v, int c)
{
	if (c == 0)
		return v->band0 == KF_BAND0_HALF ? VK_FORMAT_R16G16B16A16_SFLOAT : VK_FORMAT_R32G32B32A32_SFLOAT;
	return v->band1 == KF_BAND1_UNORM8 ? VK_FORMAT_R8G8B8A8_UNORM : VK_FORMAT_R32G32B32A32_SFLOAT;
}

static int filterable(const gpu *g, VkFormat f)
{
	VkFormatProperties fp;
	vkGetPhysicalDeviceFormatProperties(g->phys, f, &fp);
	return (fp.optimalTilingFeatures & VK_FORMAT_FEATURE_SAMPLED_IMAGE_FILTER_LINEAR_BIT) != 0;
}

enum { QUERIES = 2048, RESULT_VEC4 = 8 };

/* std140 image of the shader's Params block */
typedef struct params {
	float world_to_local[16];
	float scale[3][4], bias[3][4];
	int32_t dims[4];
	int32_t indirection[4];
	float inset, pad0[3];     /* GiVolume rounds to 16 bytes (std140) */
	float sky[4][4];
	float sky_rotation[3][4]; /* mat3, std140: three columns of vec4 */
	float probe[4][4];        /* a reflection probe's SH, RGB (gi_probe_scale) */
	uint32_t count;
	float normal_offset;
	float pad[2];
} params;

/* GiVolume is 208 bytes (std140 rounds its 196 to 16), the inset at 192 (docs/engine.md) */
_Static_assert(offsetof(params, inset) == 192 && offsetof(params, sky) == 208,
	"Params: GiVolume's std140 layout");

static uint64_t rng = 0x2545F4914F6CDD1Dull;
static uint32_t clamped; /* queries' channels whose L1 reconstruction was below 0 */
static uint32_t characters; /* queries sampled without the normal offset, inside a volume */
static double urand(void)
{
	rng ^= rng << 13; rng ^= rng >> 7; rng ^= rng << 17;
	return (double)(rng >> 11) / 9007199254740992.0;
}

/* A layout-1 volume over fx_box(): a variable-resolution layout of 4 x 3 x 3 cells from
 * random surface distances (every block size present), fx_smooth at the block samples,
 * seams fixed, encoded with per-block band-1 min/max as kiln bake does. */
static void make_varres(kf_volume *v, kf_band0_format b0, kf_band1_format b1)
{
	kf_mat4 box = fx_box();
	uint32_t cells[3] = {4, 3, 3};
	float d[36];
	for (int c = 0; c < 36; c++)
		d[c] = (float)(0.2 + 12 * urand() * urand());
	kp_varres vr;
	kf_error err = {0};
	kp_varres_options vo = {.base_k = 2, .seed_only = true}; /* every block size */
	REQUIRE(kp_varres_allocate(&box, cells, d, 36 * 20 * 180, 20, &vo, &vr, &err) == 0);
	int seen[10] = {0};
	for (uint32_t c = 0; c < vr.cell_count; c++)
		seen[vr.k[c]] = 1;
	CHECKF(seen[2] + seen[3] + seen[5] + seen[9] >= 3, "block sizes %d %d %d %d", seen[2], seen[3],
		seen[5], seen[9]);
	/* cells on the shared base lattice: their blocks overlap, and with UNORM band 1 they
	 * share one scale and bias (kf_volume_encode_blocks) */
	CHECKF(seen[2], "no cell on the base lattice");
	uint64_t np;
	double *pts = kp_varres_points(&vr, &np);
	float *shp = malloc(np * 16 * sizeof *shp);
	for (uint64_t p = 0; p < np; p++)
		for (int k = 0; k < 16; k++)
			shp[p * 16 + k] = (float)fx_smooth(k, kf_v3(pts[p * 3], pts[p * 3 + 1], pts[p * 3 + 2]));
	float *sh = malloc(vr.atlas.texels * 16 * sizeof *sh);
	kp_varres_scatter(&vr, shp, sh);
	kp_seam_fixup(&vr, sh);
	memset(v, 0, sizeof *v);
	v->transform = box;
	v->band0 = b0;
	v->band1 = b1;
	REQUIRE(kp_varres_to_volume(&vr, v, &err) == 0);
	REQUIRE(kf_volume_encode_blocks(v, sh, &err) == 0);
	free(pts); free(shp); free(sh);
	kp_varres_free(&vr);
}

/* Layout 1: the block of the cell holding local u and the 8 texels (atlas indices) the
 * filter blends, as formats/sampler.c finds them; returns the cell. */
static uint32_t block_texels(const kf_volume *v, kf_vec3 u, size_t texel[8], double *edge)
{
	const uint32_t *nc = v->indirection_dims;
	uint32_t ci[3], i0[3];
	*edge = 1;
	double gx[3]; /* u in cells of the grid (the box less the inset), clamped into it */
	for (int a = 0; a < 3; a++) {
		double r = v->inset;
		gx[a] = fmin(fmax(((kf_v3_get(u, a) + 1) * 0.5 * nc[a] - r) * (nc[a] / (nc[a] - 2 * r)), 0),
			nc[a]);
	}
	for (int a = 0; a < 3; a++) {
		double x = gx[a];
		ci[a] = (uint32_t)floor(x) >= nc[a] ? nc[a] - 1 : (uint32_t)floor(x);
		/* distance to the nearest interior cell boundary, in cells */
		double fr = x - floor(x);
		if (x > 0 && x < nc[a])
			*edge = fmin(*edge, fmin(fr, 1 - fr));
	}
	uint32_t cell = (ci[2] * nc[1] + ci[1]) * nc[0] + ci[0];
	uint32_t e = v->indirection[cell], k = (1u << (e >> 30)) + 1;
	uint32_t off[3] = {e & 1023u, (e >> 10) & 1023u, (e >> 20) & 1023u};
	for (int a = 0; a < 3; a++) {
		double x = (gx[a] - ci[a]) * (k - 1);
		double fl = floor(x) > k - 2 ? k - 2 : floor(x);
		i0[a] = off[a] + (uint32_t)fl;
	}
	for (int c = 0; c < 8; c++)
		texel[c] = ((size_t)(i0[2] + (c >> 2 & 1)) * v->dims[1] + i0[1] + (c >> 1 & 1)) * v->dims[0] +
			i0[0] + (c & 1);
	return cell;
}

/* Runs the shader over QUERIES points on volume v and compares with the C sampler. */
static void run_case(gpu *g, kf_band0_format b0, kf_band1_format b1, int layout1)
{
	kf_volume v;
	kf_error err;
	kf_mat4 box = fx_box();
	if (layout1)
		make_varres(&v, b0, b1);
	else
		REQUIRE(fx_make(&v, "glsl", 7, 5, 4, &box, b0, b1, fx_smooth, NULL, &err) == 0);
	for (int c = 0; c < 4; c++)
		if (!filterable(g, tex_format(&v, c))) {
			printf("format %d not linearly filterable on this device: case skipped\n",
				(int)tex_format(&v, c));
			CHECK(b0 != KF_BAND0_HALF || b1 != KF_BAND1_UNORM8); /* the default must run */
			kf_volume_free(&v);
			return;
		}
	VkDevice dev = g->dev;
	size_t n = kf_volume_voxels(&v);
	/* images 0..3: the SH textures; 4: the indirection (R32_UINT, cells); 5: per-block
	 * band-1 scale and bias (RGBA32F, 6 texels a cell); 4 and 5 are 1x1x1 and 6x1 dummies
	 * for layout 0 */
	enum { NIMG = 6 };
	VkImage img[NIMG];
	VkDeviceMemory img_mem[NIMG];
	VkImageView view[NIMG];
	buffer staging[NIMG];
	VkExtent3D ext[NIMG];
	const uint32_t *ic = v.indirection_dims;
	uint32_t ncell = layout1 ? ic[0] * ic[1] * ic[2] : 1;
	uint32_t *ind_data = calloc(ncell, sizeof *ind_data);
	float *blk_data = calloc((size_t)ncell * 24, sizeof *blk_data);
	for (uint32_t c = 0; c < ncell; c++) {
		if (layout1)
			ind_data[c] = v.indirection[c];
		uint32_t cx = layout1 ? c % ic[0] : 0, cyz = layout1 ? c / ic[0] : 0; /* row y + ny z */
		float *row = blk_data + ((size_t)cyz * (layout1 ? ic[0] : 1) + cx) * 24;
		for (int q = 0; q < 3; q++)
			for (int ch = 0; ch < 4; ch++) {
				const float *sb = v.block_scale_bias ? v.block_scale_bias + (size_t)c * 24 : NULL;
				row[q * 4 + ch] = sb ? sb[q * 4 + ch] : v.scale[q][ch];
				row[12 + q * 4 + ch] = sb ? sb[12 + q * 4 + ch] : v.bias[q][ch];
			}
	}
	for (int c = 0; c < NIMG; c++) {
		ext[c] = c < 4 ? (VkExtent3D){v.dims[0], v.dims[1], v.dims[2]} : c == 4 ?
			(VkExtent3D){layout1 ? ic[0] : 1, layout1 ? ic[1] : 1, layout1 ? ic[2] : 1} :
			(VkExtent3D){6 * (layout1 ? ic[0] : 1), layout1 ? ic[1] * ic[2] : 1, 1};
		VkFormat fmt = c < 4 ? tex_format(&v, c) : c == 4 ? VK_FORMAT_R32_UINT :
			VK_FORMAT_R32G32B32A32_SFLOAT;
		VkImageCreateInfo ici = {.sType = VK_STRUCTURE_TYPE_IMAGE_CREATE_INFO,
			.imageType = c == 5 ? VK_IMAGE_TYPE_2D : VK_IMAGE_TYPE_3D, .format = fmt,
			.extent = ext[c], .mipLevels = 1, .arrayLayers = 1,
			.samples = VK_SAMPLE_COUNT_1_BIT, .tiling = VK_IMAGE_TILING_OPTIMAL,
			.usage = VK_IMAGE_USAGE_SAMPLED_BIT | VK_IMAGE_USAGE_TRANSFER_DST_BIT,
			.sharingMode = VK_SHARING_MODE_EXCLUSIVE, .initialLayout = VK_IMAGE_LAYOUT_UNDEFINED};
		VK(vkCreateImage(dev, &ici, NULL, &img[c]));
		VkMemoryRequirements mr;
		vkGetImageMemoryRequirements(dev, img[c], &mr);
		VkMemoryAllocateInfo mai = {.sType = VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO,
			.allocationSize = mr.size, .memoryTypeIndex = memory_type(g, mr.memoryTypeBits, 0)};
		VK(vkAllocateMemory(dev, &mai, NULL, &img_mem[c]));
		VK(vkBindImageMemory(dev, img[c], img_mem[c], 0));
		VkImageViewCreateInfo vci = {.sType = VK_STRUCTURE_TYPE_IMAGE_VIEW_CREATE_INFO,
			.image = img[c], .viewType = c == 5 ? VK_IMAGE_VIEW_TYPE_2D : VK_IMAGE_VIEW_TYPE_3D,
			.format = ici.format,
			.subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1}};
		VK(vkCreateImageView(dev, &vci, NULL, &view[c]));
		size_t bytes = c < 4 ? n * kf_volume_texel_bytes(&v, c) : c == 4 ? ncell * 4 :
			(size_t)ncell * 24 * sizeof(float);
		staging[c] = make_buffer(g, bytes, VK_BUFFER_USAGE_TRANSFER_SRC_BIT);
		/* host order = the device's on x86-64 */
		memcpy(staging[c].map, c < 4 ? v.tex[c] : c == 4 ? (void *)ind_data : (void *)blk_data, bytes);
	}
	free(ind_data);
	free(blk_data);
	VkSamplerCreateInfo sci = {.sType = VK_STRUCTURE_TYPE_SAMPLER_CREATE_INFO,
		.magFilter = VK_FILTER_LINEAR, .minFilter = VK_FILTER_LINEAR,
		.mipmapMode = VK_SAMPLER_MIPMAP_MODE_NEAREST,
		.addressModeU = VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE,
		.addressModeV = VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE,
		.addressModeW = VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE, .maxLod = 0};
	VkSampler sampler, nearest;
	VK(vkCreateSampler(dev, &sci, NULL, &sampler));
	sci.magFilter = sci.minFilter = VK_FILTER_NEAREST; /* texelFetch only; R32_UINT */
	VK(vkCreateSampler(dev, &sci, NULL, &nearest));

	/* parameters and queries */
	kf_mat4 inv;
	REQUIRE(kf_mat4_inverse_affine(&v.transform, &inv));
	buffer ubo = make_buffer(g, sizeof(params), VK_BUFFER_USAGE_UNIFORM_BUFFER_BIT);
	params *P = ubo.map;
	memset(P, 0, sizeof *P);
	for (int i = 0; i < 16; i++)
		P->world_to_local[i] = (float)inv.m[i];
	memcpy(P->scale, v.scale, sizeof P->scale);
	memcpy(P->bias, v.bias, sizeof P->bias);
	for (int a = 0; a < 3; a++) {
		P->dims[a] = (int32_t)v.dims[a];
		P->indirection[a] = layout1 ? (int32_t)v.indirection_dims[a] : 1;
	}
	P->indirection[3] = layout1;
	P->inset = v.inset;
	/* a sky more directional than L1 holds (its band 1 above band 0 x 0.87): its term goes
	 * below zero for downward normals, where the runtime's rule clamps it */
	float sky[4][3] = {{2.0f, 2.5f, 3.5f}, {3.0f, 3.5f, 4.5f}, {0.1f, 0.0f, -0.1f}, {0.3f, 0.2f, 0.1f}};
	for (int c = 0; c < 4; c++)
		for (int ch = 0; ch < 3; ch++)
			P->sky[c][ch] = sky[c][ch];
	/* the shader turns the sky first (gi_sky_rotate): by yaw 37 degrees after a pitch of 20 about
	 * +X; the C reference with kp_sky_sh_rotate */
	double Ry[9], Rx[9] = {1, 0, 0, 0, cos(0.349066), -sin(0.349066), 0, sin(0.349066), cos(0.349066)}, R[9];
	kp_sky_yaw_matrix(37, Ry);
	for (int i = 0; i < 3; i++)
		for (int j = 0; j < 3; j++)
			R[i * 3 + j] = Ry[i * 3] * Rx[j] + Ry[i * 3 + 1] * Rx[3 + j] + Ry[i * 3 + 2] * Rx[6 + j];
	for (int col = 0; col < 3; col++)
		for (int row = 0; row < 3; row++)
			P->sky_rotation[col][row] = (float)R[row * 3 + col];
	kp_sky_sh_rotate(sky, R, sky);
	/* a probe whose SH is dark along some normals (there gi_probe_scale's floor holds) */
	const float probe[4][3] = {{1.0f, 0.8f, 0.6f}, {0.9f, 0.5f, 0.2f}, {0.1f, -0.3f, 0.2f}, {-0.2f, 0.1f, 0.4f}};
	for (int c = 0; c < 4; c++)
		for (int ch = 0; ch < 3; ch++)
			P->probe[c][ch] = probe[c][ch];
	P->count = QUERIES;
	P->normal_offset = 0.25f;
	buffer qb = make_buffer(g, QUERIES * 2 * 16, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
	buffer rb = make_buffer(g, QUERIES * RESULT_VEC4 * 16, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
	float *q = qb.map;
	for (int i = 0; i < QUERIES; i++) {
		/* mostly inside, some beyond the edge centres and some outside the box */
		kf_vec3 u = kf_v3(urand() * 2.3 - 1.15, urand() * 2.3 - 1.15, urand() * 2.3 - 1.15);
		kf_vec3 p = kf_mat4_point(&v.transform, u);
		kf_vec3 nn = kf_v3_norm(kf_v3(urand() - 0.5, urand() - 0.5, urand() - 0.5));
		float *e = q + i * 8;
		e[0] = (float)p.x; e[1] = (float)p.y; e[2] = (float)p.z; e[3] = 1;
		/* every fourth query is a character's: no normal offset (KF_SAMPLE_CHARACTER) */
		e[4] = (float)nn.x; e[5] = (float)nn.y; e[6] = (float)nn.z; e[7] = i % 4 == 3 ? 1.0f : 0.0f;
	}

	/* pipeline */
	enum { NBIND = 9 };
	VkDescriptorSetLayoutBinding bind[NBIND];
	for (uint32_t i = 0; i < NBIND; i++)
		bind[i] = (VkDescriptorSetLayoutBinding){.binding = i, .descriptorCount = 1,
			.stageFlags = VK_SHADER_STAGE_COMPUTE_BIT,
			.descriptorType = i == 0 ? VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER : i < 5 || i > 6 ?
				VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER : VK_DESCRIPTOR_TYPE_STORAGE_BUFFER};
	VkDescriptorSetLayoutCreateInfo dli = {.sType = VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO,
		.bindingCount = NBIND, .pBindings = bind};
	VkDescriptorSetLayout dsl;
	VK(vkCreateDescriptorSetLayout(dev, &dli, NULL, &dsl));
	VkPipelineLayoutCreateInfo pli = {.sType = VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO,
		.setLayoutCount = 1, .pSetLayouts = &dsl};
	VkPipelineLayout pl;
	VK(vkCreatePipelineLayout(dev, &pli, NULL, &pl));
	VkShaderModuleCreateInfo smi = {.sType = VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO,
		.codeSize = sizeof gi_sample_test_spv, .pCode = gi_sample_test_spv};
	VkShaderModule sm;
	VK(vkCreateShaderModule(dev, &smi, NULL, &sm));
	VkComputePipelineCreateInfo cpi = {.sType = VK_STRUCTURE_TYPE_COMPUTE_PIPELINE_CREATE_INFO,
		.stage = {.sType = VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO,
			.stage = VK_SHADER_STAGE_COMPUTE_BIT, .module = sm, .pName = "main"},
		.layout = pl};
	VkPipeline pipe;
	VK(vkCreateComputePipelines(dev, VK_NULL_HANDLE, 1, &cpi, NULL, &pipe));
	VkDescriptorPoolSize sizes[3] = {{VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER, 1},
		{VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, 6}, {VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, 2}};
	VkDescriptorPoolCreateInfo dpi = {.sType = VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO,
		.maxSets = 1, .poolSizeCount = 3, .pPoolSizes = sizes};
	VkDescriptorPool dp;
	VK(vkCreateDescriptorPool(dev, &dpi, NULL, &dp));
	VkDescriptorSetAllocateInfo dai = {.sType = VK_STRUCTURE_TYPE_DESCRIPTOR_SET_ALLOCATE_INFO,
		.descriptorPool = dp, .descriptorSetCount = 1, .pSetLayouts = &dsl};
	VkDescriptorSet ds;
	VK(vkAllocateDescriptorSets(dev, &dai, &ds));
	VkDescriptorBufferInfo ub = {ubo.buf, 0, VK_WHOLE_SIZE}, qbi = {qb.buf, 0, VK_WHOLE_SIZE},
		rbi = {rb.buf, 0, VK_WHOLE_SIZE};
	VkDescriptorImageInfo ii[NIMG];
	for (int c = 0; c < NIMG; c++)
		ii[c] = (VkDescriptorImageInfo){c < 4 ? sampler : nearest, view[c],
			VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL};
	VkWriteDescriptorSet w[NBIND];
	for (uint32_t i = 0; i < NBIND; i++)
		w[i] = (VkWriteDescriptorSet){.sType = VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET,
			.dstSet = ds, .dstBinding = i, .descriptorCount = 1,
			.descriptorType = bind[i].descriptorType,
			.pBufferInfo = i == 0 ? &ub : i == 5 ? &qbi : i == 6 ? &rbi : NULL,
			.pImageInfo = i >= 1 && i <= 4 ? &ii[i - 1] : i >= 7 ? &ii[i - 3] : NULL};
	vkUpdateDescriptorSets(dev, NBIND, w, 0, NULL);

	/* upload, dispatch, read back */
	VkCommandBufferAllocateInfo cai = {.sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO,
		.commandPool = g->pool, .level = VK_COMMAND_BUFFER_LEVEL_PRIMARY, .commandBufferCount = 1};
	VkCommandBuffer cb;
	VK(vkAllocateCommandBuffers(dev, &cai, &cb));
	VkCommandBufferBeginInfo cbi = {.sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO,
		.flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT};
	VK(vkBeginCommandBuffer(cb, &cbi));
	for (int c = 0; c < NIMG; c++) {
		VkImageMemoryBarrier to_dst = {.sType = VK_STRUCTURE_TYPE_IMAGE_MEMORY_BARRIER,
			.srcAccessMask = 0, .dstAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT,
			.oldLayout = VK_IMAGE_LAYOUT_UNDEFINED, .newLayout = VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
			.srcQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED, .dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED,
			.image = img[c], .subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1}};
		vkCmdPipelineBarrier(cb, VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT, VK_PIPELINE_STAGE_TRANSFER_BIT,
			0, 0, NULL, 0, NULL, 1, &to_dst);
		VkBufferImageCopy region = {.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1},
			.imageExtent = ext[c]};
		vkCmdCopyBufferToImage(cb, staging[c].buf, img[c], VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
			1, &region);
		VkImageMemoryBarrier to_read = to_dst;
		to_read.srcAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT;
		to_read.dstAccessMask = VK_ACCESS_SHADER_READ_BIT;
		to_read.oldLayout = VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL;
		to_read.newLayout = VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL;
		vkCmdPipelineBarrier(cb, VK_PIPELINE_STAGE_TRANSFER_BIT,
			VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT, 0, 0, NULL, 0, NULL, 1, &to_read);
	}
	vkCmdBindPipeline(cb, VK_PIPELINE_BIND_POINT_COMPUTE, pipe);
	vkCmdBindDescriptorSets(cb, VK_PIPELINE_BIND_POINT_COMPUTE, pl, 0, 1, &ds, 0, NULL);
	vkCmdDispatch(cb, (QUERIES + 63) / 64, 1, 1);
	VkMemoryBarrier to_host = {.sType = VK_STRUCTURE_TYPE_MEMORY_BARRIER,
		.srcAccessMask = VK_ACCESS_SHADER_WRITE_BIT, .dstAccessMask = VK_ACCESS_HOST_READ_BIT};
	vkCmdPipelineBarrier(cb, VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT, VK_PIPELINE_STAGE_HOST_BIT,
		0, 1, &to_host, 0, NULL, 0, NULL);
	VK(vkEndCommandBuffer(cb));
	VkFenceCreateInfo fci = {.sType = VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
	VkFence fence;
	VK(vkCreateFence(dev, &fci, NULL, &fence));
	VkSubmitInfo si = {.sType = VK_STRUCTURE_TYPE_SUBMIT_INFO, .commandBufferCount = 1,
		.pCommandBuffers = &cb};
	VK(vkQueueSubmit(g->queue, 1, &si, fence));
	VK(vkWaitForFences(dev, 1, &fence, VK_TRUE, UINT64_MAX));

	/* compare with the C sampler */
	double step[16] = {0};
	for (int k = 4; k < 16; k++)
		step[k] = v.band1 == KF_BAND1_UNORM8 ? v.scale[k / 4 - 1][k % 4] / 255.0 : 0;
	kf_sampler s = {0};
	REQUIRE(kf_sampler_add(&s, &v, &err) == 0);
	const float *res = rb.map;
	double wprec = ldexp(1.0, -(int)g->props.limits.subTexelPrecisionBits);
	double worst_frac = 0, worst_b1_steps = 0, worst_b0_rel = 0, worst_irr_rel = 0, worst_scale_rel = 0, worst_fog_rel = 0;
	uint32_t floored = 0, fog_sky = 0;
	int bad = 0, inside_count = 0, flag_mismatch = 0;
	for (int i = 0; i < QUERIES; i++) {
		const float *e = q + i * 8, *r = res + i * RESULT_VEC4 * 4;
		kf_gi_sample out;
		int32_t only = 0;
		int32_t vi = kf_sampler_sample_among(&s, &only, 1, kf_v3(e[0], e[1], e[2]),
			kf_v3(e[4], e[5], e[6]), 0.25, e[7] != 0 ? KF_SAMPLE_CHARACTER : 0, sky, &out);
		characters += e[7] != 0 && vi >= 0;
		kf_vec3 u = out.local;
		if (vi < 0) {
			u = kf_mat4_point(&s.world_to_local[0], out.point);
		}
		double m = fmax(fabs(u.x), fmax(fabs(u.y), fabs(u.z)));
		if (fabs(m - 1) < 1e-4)
			continue; /* on a face, float and double may disagree on containment */
		size_t vt[8] = {0};
		double cell_edge = 1;
		uint32_t cell = 0;
		if (layout1 && vi >= 0) {
			cell = block_texels(&s.volumes[0], u, vt, &cell_edge);
			if (cell_edge < 1e-4)
				continue; /* on a cell face float and double may pick different blocks */
		}
		if ((vi == 0) != (r[19] == 1.0f)) {
			flag_mismatch++;
			continue;
		}
		if (vi < 0)
			continue;
		inside_count++;
		/* the 8 texels the filter blends: their spread bounds the weight-precision error */
		double lo[16], hi[16];
		for (int k = 0; k < 16; k++) {
			lo[k] = INFINITY;
			hi[k] = -INFINITY;
		}
		int i0[3] = {0, 0, 0}, i1[3] = {0, 0, 0};
		for (int a = 0; a < 3 && !layout1; a++) {
			double x = (kf_v3_get(u, a) + 1) * 0.5 * s.volumes[0].dims[a] - 0.5;
			x = fmin(fmax(x, 0), s.volumes[0].dims[a] - 1);
			i0[a] = (int)floor(x);
			i1[a] = i0[a] + 1 < (int)s.volumes[0].dims[a] ? i0[a] + 1 : i0[a];
		}
		for (int corner = 0; corner < 8; corner++) {
			int ci = corner & 1 ? i1[0] : i0[0], cj = corner & 2 ? i1[1] : i0[1],
				ck = corner & 4 ? i1[2] : i0[2];
			const float *t = layout1 ? s.decoded[0] + vt[corner] * 16 :
				s.decoded[0] + (((size_t)ck * s.volumes[0].dims[1] + cj) * s.volumes[0].dims[0] + ci) * 16;
			for (int k = 0; k < 16; k++) {
				lo[k] = fmin(lo[k], t[k]);
				hi[k] = fmax(hi[k], t[k]);
			}
		}
		if (layout1 && s.volumes[0].block_scale_bias) /* the block's own 8-bit step */
			for (int k = 4; k < 16; k++)
				step[k] = s.volumes[0].block_scale_bias[(size_t)cell * 24 + (k / 4 - 1) * 4 + k % 4] / 255.0;
		for (int k = 0; k < 16; k++) {
			double diff = fabs(r[k] - out.sh[k]);
			double tol = 3 * wprec * (hi[k] - lo[k]) + 1.5 * step[k] + 2e-6 * fabs(out.sh[k]) + 1e-6;
			if (diff > tol && bad++ < 5)
				fprintf(stderr, "query %d component %d: glsl %.7g c %.7g (tol %.3g)\n", i, k,
					r[k], out.sh[k], tol);
			worst_frac = fmax(worst_frac, diff / tol);
			if (k >= 4 && step[k] > 0)
				worst_b1_steps = fmax(worst_b1_steps, diff / step[k]);
			if (k < 4)
				worst_b0_rel = fmax(worst_b0_rel, diff / fabs(out.sh[k]));
		}
		/* irradiance from the GPU's own SH agrees with the C formulas on that SH */
		float gsh[16];
		memcpy(gsh, r, sizeof gsh);
		double bounce[3], vis, total[3];
		kf_vec3 nn = kf_v3_norm(kf_v3(e[4], e[5], e[6]));
		kf_sh_irradiance_total(gsh, sky, nn.x, nn.y, nn.z, bounce, &vis, total);
		/* the clamp of negative irradiance (docs/engine.md) is part of what is compared */
		{
			double nv[3] = {nn.x, nn.y, nn.z}, vl[4];
			kf_sh_channel(gsh, 3, vl);
			for (int ch = 0; ch < 4; ch++)
				clamped += kf_sh_irradiance_of(gsh, ch, nv) < 0;
			for (int ch = 0; ch < 3; ch++) {
				double sk[4] = {sky[0][ch], sky[1][ch], sky[2][ch], sky[3][ch]}, pr[4];
				kf_sh_product(sk, vl, pr);
				clamped += kf_sh_irradiance(pr, nv[0], nv[1], nv[2]) < 0;
			}
		}
		for (int ch = 0; ch < 3; ch++) {
			double d1 = fabs(r[16 + ch] - bounce[ch]) / fmax(fabs(bounce[ch]), 1e-3);
			double d2 = fabs(r[20 + ch] - total[ch]) / fmax(fabs(total[ch]), 1e-3);
			worst_irr_rel = fmax(worst_irr_rel, fmax(d1, d2));
		}
		worst_irr_rel = fmax(worst_irr_rel, fabs(r[23] - vis) / fmax(fabs(vis), 1e-3));
		/* cubemap normalization from the GPU's own total irradiance */
		{
			double gt[3] = {r[20], r[21], r[22]}, nv[3] = {nn.x, nn.y, nn.z}, sc[3];
			kf_probe_scale(gt, probe, nv, sc);
			for (int ch = 0; ch < 3; ch++) {
				double ep = KF_SH_A0 * KF_SH_Y0 * probe[0][ch] + KF_SH_A1 * KF_SH_Y1 *
					(probe[1][ch] * nv[1] + probe[2][ch] * nv[2] + probe[3][ch] * nv[0]);
				floored += ep < KF_PROBE_FLOOR * KF_SH_A0 * KF_SH_Y0 * (0.2126 * probe[0][0] +
					0.7152 * probe[0][1] + 0.0722 * probe[0][2]);
				worst_scale_rel = fmax(worst_scale_rel, fabs(r[24 + ch] - sc[ch]) / fmax(fabs(sc[ch]), 1e-3));
			}
		}
		/* a runtime fog's light from the GPU's own SH under the turned sky */
		{
			double fi[3];
			kf_fog_inscatter(gsh, sky, fi);
			for (int ch = 0; ch < 3; ch++) {
				worst_fog_rel = fmax(worst_fog_rel, fabs(r[28 + ch] - fi[ch]) / fmax(fabs(fi[ch]), 1e-3));
				fog_sky += gsh[3] * sky[0][ch] != 0;
			}
		}
	}
	printf("case layout %d band0 %s band1 %s: %d inside of %d queries; worst error %.3f of the bound; "
		"band 1 worst %.3f steps; band 0 worst %.2g relative; irradiance formulas %.2g\n",
		layout1, b0 == KF_BAND0_HALF ? "half" : "float", b1 == KF_BAND1_UNORM8 ? "unorm8" : "float",
		inside_count, QUERIES, worst_frac, worst_b1_steps, worst_b0_rel, worst_irr_rel);
	CHECKF(bad == 0, "%d components outside the filtering tolerance", bad);
	CHECKF(flag_mismatch == 0, "%d queries disagree on containment", flag_mismatch);
	CHECK(inside_count > QUERIES / 2);
	CHECK(worst_irr_rel < 1e-4);
	printf("probe scale (gi_probe_scale vs kf_probe_scale): worst %.2g relative, %u channels on "
		"the floor\n", worst_scale_rel, floored);
	CHECKF(worst_scale_rel < 1e-4, "gi_probe_scale against kf_probe_scale: %g", worst_scale_rel);
	CHECK(floored > 0 && floored < 3 * QUERIES);
	printf("fog in-scatter (gi_fog_inscatter vs kf_fog_inscatter): worst %.2g relative, %u channels "
		"with sky\n", worst_fog_rel, fog_sky);
	CHECKF(worst_fog_rel < 1e-5, "gi_fog_inscatter against kf_fog_inscatter: %g", worst_fog_rel);
	CHECK(fog_sky > 0);
	kf_sampler_free(&s);

	vkDestroyFence(dev, fence, NULL);
	vkFreeCommandBuffers(dev, g->pool, 1, &cb);
	vkDestroyDescriptorPool(dev, dp, NULL);
	vkDestroyPipeline(dev, pipe, NULL);
	vkDestroyShaderModule(dev, sm, NULL);
	vkDestroyPipelineLayout(dev, pl, NULL);
	vkDestroyDescriptorSetLayout(dev, dsl, NULL);
	free_buffer(g, &ubo);
	free_buffer(g, &qb);
	free_buffer(g, &rb);
	vkDestroySampler(dev, sampler, NULL);
	vkDestroySampler(dev, nearest, NULL);
	for (int c = 0; c < NIMG; c++) {
		vkDestroyImageView(dev, view[c], NULL);
		vkDestroyImage(dev, img[c], NULL);
		vkFreeMemory(dev, img_mem[c], NULL);
		free_buffer(g, &staging[c]);
	}
	kf_volume_free(&v);
}

/* ---- reflection-probe cube maps (formats/cube.h, formats/ktx2.c kf_ktx2_encode_cube) ----
 *
 * docs/outputs.md: texture(samplerCubeArray, vec4(dir, layer)) over a probes KTX2 file returns
 * the texel kf_cube_face_st(dir) selects in that layer. A cube array of CUBE_LAYERS cubes of
 * CUBE_EDGE texels a side, every texel its own value in small integers (exact in half):
 * R = face * edge + i, G = row j, B = layer, A = 1, encoded by kf_ktx2_encode_cube; the file's
 * level bytes are uploaded as they are (so the file's byte order is what is checked) into a
 * cube-compatible image of 6 x CUBE_LAYERS layers, sampled with nearest filtering at:
 *   - the face centres (the major axes): s = t = 0.5 exactly, a texel corner for an even edge;
 *     floor(0.5 edge) picks texel (edge / 2, edge / 2), and exact arithmetic on (1, 0, 0)
 *     gives that too (sc = tc = 0), so it is checked like the rest;
 *   - every texel centre of every face (kf_cube_dir), where kf_cube_face_st must also give
 *     back the texel it came from;
 *   - random directions whose s edge and t edge keep 0.1 texel from every texel boundary (the
 *     face's edges included, so no two axes tie).
 * As a samplerCubeArray (views 0; needs imageCubeArray) and as one samplerCube view per layer
 * (views 1: layers 6L .. 6L+5, how an engine binds one probe). */
enum { CUBE_EDGE = 8, CUBE_LAYERS = 2, CUBE_RANDOM = 500 };
enum { CUBE_QUERIES = 6 * CUBE_LAYERS + 6 * CUBE_EDGE * CUBE_EDGE * CUBE_LAYERS + CUBE_RANDOM };

static uint32_t get_u32(const uint8_t *p)
{
	return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static uint64_t get_u64(const uint8_t *p)
{
	return get_u32(p) | (uint64_t)get_u32(p + 4) << 32;
}

/* The texel (face, i, j) nearest filtering reads for direction d (floats, as the shader gets
 * them), s and t with it. */
static uint32_t cube_texel(const float d[3], uint32_t *i, uint32_t *j, double *s, double *t)
{
	double dd[3] = {d[0], d[1], d[2]};
	uint32_t f = kf_cube_face_st(dd, s, t);
	double x = floor(*s * CUBE_EDGE), y = floor(*t * CUBE_EDGE);
	*i = x < 0 ? 0 : x > CUBE_EDGE - 1 ? CUBE_EDGE - 1 : (uint32_t)x;
	*j = y < 0 ? 0 : y > CUBE_EDGE - 1 ? CUBE_EDGE - 1 : (uint32_t)y;
	return f;
}

/* The query directions (xyz, w = layer) into q; returns how many texel centres kf_cube_face_st
 * did not map back to their own texel. */
static uint32_t cube_queries(float q[CUBE_QUERIES][4])
{
	uint32_t n = 0, self_bad = 0;
	for (uint32_t l = 0; l < CUBE_LAYERS; l++)
		for (uint32_t f = 0; f < 6; f++) {
			double d[3];
			kf_cube_dir_sc(f, 0, 0, d);
			q[n][0] = (float)d[0]; q[n][1] = (float)d[1]; q[n][2] = (float)d[2]; q[n++][3] = (float)l;
		}
	for (uint32_t l = 0; l < CUBE_LAYERS; l++)
		for (uint32_t f = 0; f < 6; f++)
			for (uint32_t j = 0; j < CUBE_EDGE; j++)
				for (uint32_t i = 0; i < CUBE_EDGE; i++) {
					double d[3], s, t;
					kf_cube_dir(f, i, j, CUBE_EDGE, d);
					q[n][0] = (float)d[0]; q[n][1] = (float)d[1]; q[n][2] = (float)d[2];
					q[n][3] = (float)l;
					uint32_t ci, cj;
					self_bad += cube_texel(q[n++], &ci, &cj, &s, &t) != f || ci != i || cj != j;
				}
	while (n < CUBE_QUERIES) {
		double x = urand() * 2 - 1, y = urand() * 2 - 1, z = urand() * 2 - 1;
		double r2 = x * x + y * y + z * z;
		if (r2 > 1 || r2 < 1e-4)
			continue; /* uniform in the ball, then on the sphere */
		double r = sqrt(r2), s, t;
		float *e = q[n];
		e[0] = (float)(x / r); e[1] = (float)(y / r); e[2] = (float)(z / r);
		e[3] = urand() < 0.5 ? 0.0f : 1.0f;
		uint32_t ci, cj;
		cube_texel(e, &ci, &cj, &s, &t);
		double us = s * CUBE_EDGE, ut = t * CUBE_EDGE;
		if (fabs(us - floor(us + 0.5)) < 0.1 || fabs(ut - floor(ut + 0.5)) < 0.1)
			continue;
		n++;
	}
	return self_bad;
}

/* Samples the cube array at the directions of cube_queries on the device and compares each
 * texel with the C prediction. views 0: a CUBE_ARRAY view; 1: a CUBE view per layer. */
static void run_cube_case(gpu *g, int views)
{
	VkDevice dev = g->dev;
	kf_error err = {0};
	/* the texels, and their KTX2 file */
	enum { FACE_TEXELS = CUBE_EDGE * CUBE_EDGE, TEXELS = 6 * FACE_TEXELS * CUBE_LAYERS };
	float *rgba = malloc((size_t)TEXELS * 4 * sizeof *rgba);
	REQUIRE(rgba);
	for (uint32_t l = 0; l < CUBE_LAYERS; l++)
		for (uint32_t f = 0; f < 6; f++)
			for (uint32_t j = 0; j < CUBE_EDGE; j++)
				for (uint32_t i = 0; i < CUBE_EDGE; i++) {
					float *e = rgba + (((size_t)(l * 6 + f) * CUBE_EDGE + j) * CUBE_EDGE + i) * 4;
					e[0] = (float)(f * CUBE_EDGE + i); e[1] = (float)j; e[2] = (float)l; e[3] = 1;
				}
	size_t size = kf_ktx2_cube_size(CUBE_EDGE, CUBE_LAYERS, NULL);
	REQUIRE(size > 0);
	uint8_t *file = malloc(size);
	REQUIRE(file);
	CHECK(kf_ktx2_encode_cube(CUBE_EDGE, CUBE_LAYERS, rgba, NULL, file, size, &err) == (int64_t)size);
	free(rgba);
	/* the header fields a loader sizes the image by */
	CHECK(get_u32(file + 12) == KF_VK_FORMAT_R16G16B16A16_SFLOAT);
	CHECK(get_u32(file + 20) == CUBE_EDGE && get_u32(file + 24) == CUBE_EDGE && get_u32(file + 28) == 0);
	CHECK(get_u32(file + 32) == CUBE_LAYERS && get_u32(file + 36) == 6 && get_u32(file + 40) == 1);
	uint64_t level_offset = get_u64(file + 80), level_length = get_u64(file + 88);
	REQUIRE(level_length == (uint64_t)TEXELS * 8 && level_offset + level_length <= size);

	/* the image: 6 x CUBE_LAYERS layers, cube-compatible, the level bytes as they are (array
	 * layer 6 layer + face, as Vulkan numbers a cube array's faces) */
	VkImageCreateInfo ici = {.sType = VK_STRUCTURE_TYPE_IMAGE_CREATE_INFO,
		.flags = VK_IMAGE_CREATE_CUBE_COMPATIBLE_BIT, .imageType = VK_IMAGE_TYPE_2D,
		.format = VK_FORMAT_R16G16B16A16_SFLOAT, .extent = {CUBE_EDGE, CUBE_EDGE, 1},
		.mipLevels = 1, .arrayLayers = 6 * CUBE_LAYERS, .samples = VK_SAMPLE_COUNT_1_BIT,
		.tiling = VK_IMAGE_TILING_OPTIMAL,
		.usage = VK_IMAGE_USAGE_SAMPLED_BIT | VK_IMAGE_USAGE_TRANSFER_DST_BIT,
		.sharingMode = VK_SHARING_MODE_EXCLUSIVE, .initialLayout = VK_IMAGE_LAYOUT_UNDEFINED};
	VkImage img;
	VK(vkCreateImage(dev, &ici, NULL, &img));
	VkMemoryRequirements mr;
	vkGetImageMemoryRequirements(dev, img, &mr);
	VkMemoryAllocateInfo mai = {.sType = VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO,
		.allocationSize = mr.size, .memoryTypeIndex = memory_type(g, mr.memoryTypeBits, 0)};
	VkDeviceMemory img_mem;
	VK(vkAllocateMemory(dev, &mai, NULL, &img_mem));
	VK(vkBindImageMemory(dev, img, img_mem, 0));
	uint32_t nview = views ? CUBE_LAYERS : 1;
	VkImageView view[CUBE_LAYERS];
	for (uint32_t c = 0; c < nview; c++) {
		VkImageViewCreateInfo vci = {.sType = VK_STRUCTURE_TYPE_IMAGE_VIEW_CREATE_INFO,
			.image = img, .viewType = views ? VK_IMAGE_VIEW_TYPE_CUBE : VK_IMAGE_VIEW_TYPE_CUBE_ARRAY,
			.format = ici.format, .subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1,
				views ? 6 * c : 0, views ? 6 : 6 * CUBE_LAYERS}};
		VK(vkCreateImageView(dev, &vci, NULL, &view[c]));
	}
	buffer staging = make_buffer(g, level_length, VK_BUFFER_USAGE_TRANSFER_SRC_BIT);
	memcpy(staging.map, file + level_offset, level_length);
	free(file);
	VkSamplerCreateInfo sci = {.sType = VK_STRUCTURE_TYPE_SAMPLER_CREATE_INFO,
		.magFilter = VK_FILTER_NEAREST, .minFilter = VK_FILTER_NEAREST,
		.mipmapMode = VK_SAMPLER_MIPMAP_MODE_NEAREST,
		.addressModeU = VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE,
		.addressModeV = VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE,
		.addressModeW = VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE, .maxLod = 0};
	VkSampler nearest;
	VK(vkCreateSampler(dev, &sci, NULL, &nearest));

	/* the directions, and room for the texels */
	buffer qb = make_buffer(g, CUBE_QUERIES * 16, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
	buffer rb = make_buffer(g, CUBE_QUERIES * 16, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
	float (*q)[4] = qb.map;
	uint32_t self_bad = cube_queries(q);
	CHECKF(self_bad == 0, "%u texel centres kf_cube_dir -> kf_cube_face_st do not come back", self_bad);

	/* pipeline: 0 directions, 1 texels, 2 (and 3) the cube view(s) */
	uint32_t nbind = 2 + nview;
	VkDescriptorSetLayoutBinding bind[2 + CUBE_LAYERS];
	for (uint32_t i = 0; i < nbind; i++)
		bind[i] = (VkDescriptorSetLayoutBinding){.binding = i, .descriptorCount = 1,
			.stageFlags = VK_SHADER_STAGE_COMPUTE_BIT, .descriptorType = i < 2 ?
				VK_DESCRIPTOR_TYPE_STORAGE_BUFFER : VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER};
	VkDescriptorSetLayoutCreateInfo dli = {.sType = VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO,
		.bindingCount = nbind, .pBindings = bind};
	VkDescriptorSetLayout dsl;
	VK(vkCreateDescriptorSetLayout(dev, &dli, NULL, &dsl));
	VkPipelineLayoutCreateInfo pli = {.sType = VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO,
		.setLayoutCount = 1, .pSetLayouts = &dsl};
	VkPipelineLayout pl;
	VK(vkCreatePipelineLayout(dev, &pli, NULL, &pl));
	VkShaderModuleCreateInfo smi = {.sType = VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO,
		.codeSize = views ? sizeof cube_views_test_spv : sizeof cube_array_test_spv,
		.pCode = views ? cube_views_test_spv : cube_array_test_spv};
	VkShaderModule sm;
	VK(vkCreateShaderModule(dev, &smi, NULL, &sm));
	VkComputePipelineCreateInfo cpi = {.sType = VK_STRUCTURE_TYPE_COMPUTE_PIPELINE_CREATE_INFO,
		.stage = {.sType = VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO,
			.stage = VK_SHADER_STAGE_COMPUTE_BIT, .module = sm, .pName = "main"},
		.layout = pl};
	VkPipeline pipe;
	VK(vkCreateComputePipelines(dev, VK_NULL_HANDLE, 1, &cpi, NULL, &pipe));
	VkDescriptorPoolSize sizes[2] = {{VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, 2},
		{VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, nview}};
	VkDescriptorPoolCreateInfo dpi = {.sType = VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO,
		.maxSets = 1, .poolSizeCount = 2, .pPoolSizes = sizes};
	VkDescriptorPool dp;
	VK(vkCreateDescriptorPool(dev, &dpi, NULL, &dp));
	VkDescriptorSetAllocateInfo dai = {.sType = VK_STRUCTURE_TYPE_DESCRIPTOR_SET_ALLOCATE_INFO,
		.descriptorPool = dp, .descriptorSetCount = 1, .pSetLayouts = &dsl};
	VkDescriptorSet ds;
	VK(vkAllocateDescriptorSets(dev, &dai, &ds));
	VkDescriptorBufferInfo bi[2] = {{qb.buf, 0, VK_WHOLE_SIZE}, {rb.buf, 0, VK_WHOLE_SIZE}};
	VkDescriptorImageInfo ii[CUBE_LAYERS];
	for (uint32_t c = 0; c < nview; c++)
		ii[c] = (VkDescriptorImageInfo){nearest, view[c], VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL};
	VkWriteDescriptorSet w[2 + CUBE_LAYERS];
	for (uint32_t i = 0; i < nbind; i++)
		w[i] = (VkWriteDescriptorSet){.sType = VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET,
			.dstSet = ds, .dstBinding = i, .descriptorCount = 1,
			.descriptorType = bind[i].descriptorType,
			.pBufferInfo = i < 2 ? &bi[i] : NULL, .pImageInfo = i >= 2 ? &ii[i - 2] : NULL};
	vkUpdateDescriptorSets(dev, nbind, w, 0, NULL);

	/* upload (all layers in one copy: the buffer's layers follow each other tightly, as the
	 * file's faces do), dispatch, read back */
	VkCommandBufferAllocateInfo cai = {.sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO,
		.commandPool = g->pool, .level = VK_COMMAND_BUFFER_LEVEL_PRIMARY, .commandBufferCount = 1};
	VkCommandBuffer cb;
	VK(vkAllocateCommandBuffers(dev, &cai, &cb));
	VkCommandBufferBeginInfo cbi = {.sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO,
		.flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT};
	VK(vkBeginCommandBuffer(cb, &cbi));
	VkImageMemoryBarrier to_dst = {.sType = VK_STRUCTURE_TYPE_IMAGE_MEMORY_BARRIER,
		.srcAccessMask = 0, .dstAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT,
		.oldLayout = VK_IMAGE_LAYOUT_UNDEFINED, .newLayout = VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
		.srcQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED, .dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED,
		.image = img, .subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 6 * CUBE_LAYERS}};
	vkCmdPipelineBarrier(cb, VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT, VK_PIPELINE_STAGE_TRANSFER_BIT,
		0, 0, NULL, 0, NULL, 1, &to_dst);
	VkBufferImageCopy region = {.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 6 * CUBE_LAYERS},
		.imageExtent = {CUBE_EDGE, CUBE_EDGE, 1}};
	vkCmdCopyBufferToImage(cb, staging.buf, img, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 1, &region);
	VkImageMemoryBarrier to_read = to_dst;
	to_read.srcAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT;
	to_read.dstAccessMask = VK_ACCESS_SHADER_READ_BIT;
	to_read.oldLayout = VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL;
	to_read.newLayout = VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL;
	vkCmdPipelineBarrier(cb, VK_PIPELINE_STAGE_TRANSFER_BIT, VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT,
		0, 0, NULL, 0, NULL, 1, &to_read);
	vkCmdBindPipeline(cb, VK_PIPELINE_BIND_POINT_COMPUTE, pipe);
	vkCmdBindDescriptorSets(cb, VK_PIPELINE_BIND_POINT_COMPUTE, pl, 0, 1, &ds, 0, NULL);
	vkCmdDispatch(cb, (CUBE_QUERIES + 63) / 64, 1, 1);
	VkMemoryBarrier to_host = {.sType = VK_STRUCTURE_TYPE_MEMORY_BARRIER,
		.srcAccessMask = VK_ACCESS_SHADER_WRITE_BIT, .dstAccessMask = VK_ACCESS_HOST_READ_BIT};
	vkCmdPipelineBarrier(cb, VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT, VK_PIPELINE_STAGE_HOST_BIT,
		0, 1, &to_host, 0, NULL, 0, NULL);
	VK(vkEndCommandBuffer(cb));
	VkFenceCreateInfo fci = {.sType = VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
	VkFence fence;
	VK(vkCreateFence(dev, &fci, NULL, &fence));
	VkSubmitInfo si = {.sType = VK_STRUCTURE_TYPE_SUBMIT_INFO, .commandBufferCount = 1,
		.pCommandBuffers = &cb};
	VK(vkQueueSubmit(g->queue, 1, &si, fence));
	VK(vkWaitForFences(dev, 1, &fence, VK_TRUE, UINT64_MAX));

	/* every direction's texel against kf_cube_face_st's */
	const float (*r)[4] = rb.map;
	uint32_t matched[3] = {0}; /* face centres, texel centres, random */
	for (uint32_t k = 0; k < CUBE_QUERIES; k++) {
		uint32_t i, j, l = (uint32_t)q[k][3];
		double s, t;
		uint32_t f = cube_texel(q[k], &i, &j, &s, &t);
		const float *e = r[k];
		int ok = e[0] == (float)(f * CUBE_EDGE + i) && e[1] == (float)j && e[2] == (float)l &&
			e[3] == 1.0f;
		matched[k < 6 * CUBE_LAYERS ? 0 : k < CUBE_QUERIES - CUBE_RANDOM ? 1 : 2] += ok;
		CHECKF(ok, "%s: direction (%.9g, %.9g, %.9g) layer %u: sampled face %d i %d j %d layer %g "
			"(texel %g %g %g %g); kf_cube_face_st: face %u i %u j %u (s %.6f t %.6f)",
			views ? "samplerCube views" : "samplerCubeArray", (double)q[k][0], (double)q[k][1],
			(double)q[k][2], l, (int)e[0] / CUBE_EDGE, (int)e[0] % CUBE_EDGE, (int)e[1],
			(double)e[2], (double)e[0], (double)e[1], (double)e[2], (double)e[3], f, i, j, s, t);
	}
	printf("probe cube layout (%s, KTX2 level bytes, edge %d, %d layers): %u of %d directions "
		"sampled the texel kf_cube_face_st selects (face centres %u/%d, texel centres %u/%d, "
		"random %u/%d)\n", views ? "a samplerCube view per layer" : "samplerCubeArray",
		CUBE_EDGE, CUBE_LAYERS, matched[0] + matched[1] + matched[2], CUBE_QUERIES, matched[0],
		6 * CUBE_LAYERS, matched[1], CUBE_QUERIES - CUBE_RANDOM - 6 * CUBE_LAYERS, matched[2],
		CUBE_RANDOM);

	vkDestroyFence(dev, fence, NULL);
	vkFreeCommandBuffers(dev, g->pool, 1, &cb);
	vkDestroyDescriptorPool(dev, dp, NULL);
	vkDestroyPipeline(dev, pipe, NULL);
	vkDestroyShaderModule(dev, sm, NULL);
	vkDestroyPipelineLayout(dev, pl, NULL);
	vkDestroyDescriptorSetLayout(dev, dsl, NULL);
	free_buffer(g, &qb);
	free_buffer(g, &rb);
	free_buffer(g, &staging);
	vkDestroySampler(dev, nearest, NULL);
	for (uint32_t c = 0; c < nview; c++)
		vkDestroyImageView(dev, view[c], NULL);
	vkDestroyImage(dev, img, NULL);
	vkFreeMemory(dev, img_mem, NULL);
}

int main(void)
{
	vk_keep_loaded();
	gpu g;
	gpu_init(&g);
	run_case(&g, KF_BAND0_HALF, KF_BAND1_UNORM8, 0);
	run_case(&g, KF_BAND0_FLOAT, KF_BAND1_FLOAT, 0);
	run_case(&g, KF_BAND0_HALF, KF_BAND1_UNORM8, 1);
	run_case(&g, KF_BAND0_FLOAT, KF_BAND1_FLOAT, 1);
	if (g.cube_array)
		run_cube_case(&g, 0);
	else
		printf("no imageCubeArray feature on this device: cube arrays not sampled, only cube views\n");
	run_cube_case(&g, 1);
	gpu_free(&g);
	printf("%u query channels reconstruct below zero and are clamped, the same in C and GLSL; %u "
		"characters' queries sampled without the normal offset\n", clamped, characters);
	CHECK(characters > 100);
	CHECK(clamped > 0);
	CHECKF(validation_messages == 0, "%d validation messages", validation_messages);
	return test_finish();
}
