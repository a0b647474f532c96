/* fuzz_state.c - libFuzzer harness for the build state in OUT/.kiln/: the build log (read in
 * full, lean, and inputs first then resumed), the stat
 * cache and the explain records (entries/<key>), which a crash, a disk or a user may damage.
 * Each loader must take any bytes: a damaged file reads as empty (everything rebuilds), never
 * as a crash. The explain diff gets the input split at its first NUL as old and new record. */
#include "pipeline/build/buildlog.h"
#include "pipeline/build/explain.h"
#include "pipeline/build/statcache.h"
#include "fuzz_file.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	kp_buildlog log;
	const char *path = fuzz_file("log", data, size);
	kp_buildlog_load(path, &log);
	for (uint32_t i = 0; i < log.output_count; i++)
		kp_buildlog_output(&log, log.outputs[i].path);
	for (uint32_t i = 0; i < log.target_count; i++)
		kp_buildlog_target(&log, log.targets[i].id);
	kp_buildlog_free(&log);
	/* the no-op check's reads: the inputs, then the rest in place; and the lean whole */
	if (kp_buildlog_load_ex(path, &log, KP_LOG_INPUTS) == 1 && kp_buildlog_resume(&log) == 1)
		for (uint32_t i = 0; i < log.output_count; i++)
			(void)strlen(log.lean_path[i]);
	kp_buildlog_free(&log);
	kp_buildlog_load_ex(path, &log, KP_LOG_LEAN);
	kp_buildlog_free(&log);

	kp_statcache sc;
	path = fuzz_file("stat", data, size);
	kp_statcache_load(&sc, path);
	kp_statcache_free(&sc);

	char *text = malloc(size + 2);
	if (!text)
		return 0;
	memcpy(text, data, size);
	text[size] = text[size + 1] = 0;
	size_t split = strlen(text);
	const char *old_rec = text, *new_rec = text + (split < size ? split + 1 : size);
	char *d = kp_explain_diff(old_rec, new_rec);
	free(d);
	d = kp_explain_diff(NULL, old_rec);
	free(d);
	free(text);
	return 0;
}
