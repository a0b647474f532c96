/* fuzz_manifest.c - libFuzzer harness for the manifest parser and GI volume extras.
 *
 * Build: CC=clang CXX=clang++ cmake -B build-fuzz -DKILN_FUZZ=ON && ninja -C build-fuzz fuzz_manifest
 * Run:   build-fuzz/tests/fuzz_manifest -max_len=4096 corpus/ manifests/ tests/data/manifest/
 * Every input must parse or fail with a message; ASan/UBSan catch the rest. */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "formats/manifest.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	kf_manifest m;
	kf_error err;
	err.msg[0] = 0;
	/* the buffer is not NUL-terminated: the parser must respect size */
	if (kf_manifest_parse("fuzz.wad.json", (const char *)data, size, &m, &err) != 0 &&
		(err.id == KF_OK || err.msg[0] == 0))
		abort(); /* a failure must say why */
	kf_manifest_free(&m);

	/* extras take a C string: the same bytes up to the first NUL */
	char *s = malloc(size + 1);
	if (!s)
		return 0;
	memcpy(s, data, size);
	s[size] = 0;
	kf_gi_volume v;
	if (kf_gi_volume_parse_extras("fuzz node", s, &v, &err) != 0 && err.msg[0] == 0)
		abort();
	kf_gi_volume_free(&v);
	free(s);
	return 0;
}
