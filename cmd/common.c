/* common.c - option parsing, error reporting and world loading shared by the subcommands. */
#include <stdlib.h>
#include <string.h>

#include "cmd/cmd.h"
#include "formats/alloc.h"

int kc_exit_for(kf_error_id id)
{
	switch (id) {
	case KF_OK: return KC_EXIT_OK;
	case KF_ERR_SYNTAX: case KF_ERR_SCHEMA: case KF_ERR_MISSING: case KF_ERR_TRANSFORM:
	case KF_ERR_DUPLICATE: case KF_ERR_CYCLE: case KF_ERR_PATH:
	case KF_ERR_LIMIT: /* an input beyond a stated limit (an accessor of 2^28+ elements, 65536
	                      wads, ...) is invalid input; a bake's device limit fails its target */
		return KC_EXIT_INVALID;
	case KF_ERR_CANCELLED: return KC_EXIT_INTERRUPTED;
	case KF_ERR_LOCKED: return KC_EXIT_LOCKED;
	case KF_ERR_NOMEM: return KC_EXIT_NOMEM;
	case KF_ERR_IO: case KF_ERR_CORRUPT: case KF_ERR_VERSION: return KC_EXIT_IO;
	default: return KC_EXIT_FAILED;
	}
}

int kc_report(const kf_error *err)
{
	fprintf(stderr, "kiln: error: %s\n", err->msg);
	return kc_exit_for(err->id);
}

int kc_nomem(const char *what)
{
	kf_error err = {0};
	kf_nomem(&err, "%s", what);
	return kc_report(&err);
}

bool kc_is_help(const char *s)
{
	return strcmp(s, "-h") == 0 || strcmp(s, "--help") == 0;
}

bool kc_world_arg(int argc, char **argv, int *i, kc_world_args *wa, int *bad)
{
	const char *a = argv[*i];
	if (strcmp(a, "--root") == 0) {
		if (*i + 1 >= argc) {
			fprintf(stderr, "kiln: --root needs a directory\n");
			*bad = 1;
			return true;
		}
		wa->root = argv[++*i];
		return true;
	}
	if (strncmp(a, "--root=", 7) == 0) {
		wa->root = a + 7;
		return true;
	}
	if (strcmp(a, "--allow-outside-root") == 0) {
		wa->allow_outside_root = true;
		return true;
	}
	if (strcmp(a, "--max-instances") == 0) {
		char *end = NULL;
		unsigned long long v = *i + 1 < argc ? strtoull(argv[*i + 1], &end, 10) : 0;
		if (*i + 1 >= argc || !end || *end || v == 0 || argv[*i + 1][0] == '-') {
			fprintf(stderr, "kiln: --max-instances needs a positive count%s%s\n",
				*i + 1 < argc ? ", got " : "", *i + 1 < argc ? argv[*i + 1] : "");
			*bad = 1;
			if (*i + 1 < argc)
				++*i;
			return true;
		}
		wa->max_instances = v;
		++*i;
		return true;
	}
	return false;
}

int kc_load_world(const kc_world_args *wa, kp_world *w)
{
	kf_error err = {0};
	kp_world_options opt = {.root = wa->root, .allow_outside_root = wa->allow_outside_root,
		.max_instances = wa->max_instances};
	if (kp_world_load((const char *const *)wa->wads, (uint32_t)wa->wad_count, &opt, w, &err) != 0) {
		int rc = kc_report(&err);
		kp_world_free(w);
		return rc;
	}
	for (uint32_t i = 0; i < w->warning_count; i++)
		fprintf(stderr, "kiln: warning: %s\n", w->warnings[i]);
	return 0;
}

void kc_volume_id(const kp_world *w, uint32_t vi, char *out, size_t n)
{
	snprintf(out, n, "%s/%s", w->wads[w->volumes[vi].wad].name, w->volumes[vi].name);
}

int kc_parse_world_args(int argc, char **argv, int first, const char *cmd, const char *help,
	kc_world_args *wa, int (*extra)(void *user, int argc, char **argv, int i), void *user)
{
	memset(wa, 0, sizeof *wa);
	wa->wads = kf_calloc((size_t)argc + 1, sizeof *wa->wads);
	if (!wa->wads)
		return kc_nomem("command line");
	int bad = 0;
	for (int i = first; i < argc; i++) {
		if (kc_is_help(argv[i])) {
			fputs(help, stdout);
			return -1;
		}
		if (kc_world_arg(argc, argv, &i, wa, &bad))
			continue;
		int used = extra ? extra(user, argc, argv, i) : 0;
		if (used < 0) {
			bad = 1;
			continue;
		}
		if (used > 0) {
			i += used - 1;
			continue;
		}
		if (argv[i][0] == '-') {
			fprintf(stderr, "kiln %s: unknown option '%s' (kiln %s --help)\n", cmd, argv[i], cmd);
			bad = 1;
			continue;
		}
		wa->wads[wa->wad_count++] = argv[i];
	}
	if (!bad && wa->wad_count == 0) {
		fprintf(stderr, "kiln %s: name at least one wad manifest (kiln %s --help)\n", cmd, cmd);
		bad = 1;
	}
	return bad ? KC_EXIT_USAGE : 0;
}
