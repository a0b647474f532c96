/* fuzz_gltf.c - libFuzzer harness for glTF and GLB scenes: tinygltf, Draco and kiln's checks
 * before and after them (formats/gltf.cpp, formats/scene.c).
 *
 * The input is written to in.glb when it starts with the GLB magic, else in.gltf, and loaded
 * with the root rule on (its buffers and images may only come from its own directory, where
 * there are none: data: URIs and GLB chunks are what reaches the parsers). Every input must
 * load or fail with a reason; ASan/UBSan catch the rest. */
#include "formats/scene.h"
#include "fuzz_file.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	bool glb = size >= 4 && memcmp(data, "glTF", 4) == 0;
	const char *path = fuzz_file(glb ? "in.glb" : "in.gltf", data, size);
	kf_scene s;
	kf_error err = {0};
	if (kf_scene_load_in(path, fuzz_dir(), &s, &err) != 0)
		FUZZ_EXPECT_REASON(err);
	kf_scene_free(&s);
	return 0;
}
