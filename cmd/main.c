/* main.c - the kiln executable: subcommand dispatch, --help, --version, exit codes. */
#include <stdio.h>
#include <string.h>

#include "cmd/cmd.h"

static const char usage[] =
	"usage: kiln <command> [options]\n"
	"\n"
	"kiln bakes the indirect lighting of game levels into L1 SH GI volumes.\n"
	"\n"
	"commands:\n"
	"  check WAD...          load, validate and flatten wads; print a summary\n"
	"  graph WAD...          print the dependency graph (--format json|dot)\n"
	"  query deps TARGET     what a wad or volume depends on\n"
	"  query rdeps FILE      which wads and volumes a change to FILE can affect\n"
	"  bake WAD...           bake the GI volumes of a world now\n"
	"  sample OUT X Y Z      print baked SH and irradiance at a world position\n"
	"  build [WAD...]        bring baked GI up to date: only volumes whose key changed\n"
	"  plan WAD...           the jobs of a build: keys, costs, shards (--shards N, --json)\n"
	"  clean [--cache]       remove outputs (and the cache when asked)\n"
	"  gc                    evict least recently used cache entries\n"
	"  inspect FILE.kvol     a volume file's header, sizes, savings and value ranges\n"
	"  devices               the Vulkan devices kiln can bake on (kiln bake --device)\n"
	"  debug surfels|lists   a volume's surfel cloud (glTF points) or one direction's lists (PNG)\n"
	"  render WAD...         a picture of the world lit by its baked GI (PNG or EXR)\n"
	"\n"
	"options:\n"
	"  -h, --help            help (also after a command: kiln check --help)\n"
	"  --version             print the version\n"
	"\n"
	"exit codes: 0 ok, 1 a target failed, 2 usage, 3 invalid input, 4 I/O error,\n"
	"            5 output directory locked, 6 out of memory, 130 interrupted\n";

int main(int argc, char **argv)
{
	if (argc < 2) {
		fputs(usage, stderr);
		return KC_EXIT_USAGE;
	}
	const char *cmd = argv[1];
	if (kc_is_help(cmd)) {
		fputs(usage, stdout);
		return KC_EXIT_OK;
	}
	if (strcmp(cmd, "--version") == 0 || strcmp(cmd, "version") == 0) {
		printf("kiln %s\n", KILN_VERSION);
		return KC_EXIT_OK;
	}
	static const struct { const char *name; int (*fn)(int, char **); } cmds[] = {
		{"check", kc_cmd_check}, {"graph", kc_cmd_graph}, {"query", kc_cmd_query},
		{"bake", kc_cmd_bake}, {"sample", kc_cmd_sample}, {"build", kc_cmd_build}, {"plan", kc_cmd_plan},
		{"clean", kc_cmd_clean}, {"gc", kc_cmd_gc}, {"inspect", kc_cmd_inspect},
		{"devices", kc_cmd_devices}, {"debug", kc_cmd_debug}, {"render", kc_cmd_render},
	};
	for (size_t i = 0; i < sizeof cmds / sizeof cmds[0]; i++)
		if (strcmp(cmd, cmds[i].name) == 0)
			return cmds[i].fn(argc - 1, argv + 1);
	fprintf(stderr, "kiln: unknown command '%s' (kiln --help lists them)\n", cmd);
	return KC_EXIT_USAGE;
}
