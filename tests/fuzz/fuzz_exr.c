/* fuzz_exr.c - libFuzzer harness for sky EXRs (formats/exr.c through OpenEXR's C API, then
 * formats/sky.c's SH projection) and the sky.json kiln writes beside the outputs. */
#include "formats/exr.h"
#include "formats/sky.h"
#include "fuzz_file.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	kf_error err = {0};
	uint32_t w = 0, h = 0;
	float *rgba = NULL;
	const char *path = fuzz_file("sky.exr", data, size);
	if (kf_exr_read_rgba(path, &w, &h, &rgba, &err) == 0) {
		float sh[4][3];
		err = (kf_error){0};
		if (kp_sky_project(rgba, w, h, sh, &err) != 0)
			FUZZ_EXPECT_REASON(err);
	} else {
		FUZZ_EXPECT_REASON(err);
	}
	free(rgba);

	kp_sky_sh sky;
	err = (kf_error){0};
	path = fuzz_file("sky.json", data, size);
	if (kp_sky_sh_read(path, &sky, &err) != 0)
		FUZZ_EXPECT_REASON(err);
	return 0;
}
