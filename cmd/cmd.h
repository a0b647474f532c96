/* cmd.h - shared pieces of the kiln subcommands: exit codes, option parsing, printing. Only
 * cmd/ prints and exits. */
#ifndef KILN_CMD_H
#define KILN_CMD_H

#include <stdbool.h>
#include <stdio.h>

#include "formats/error.h"
#include "pipeline/view/render.h"
#include "pipeline/world/world.h"

/* Exit codes, documented in README.md; scripts depend on them. */
enum {
	KC_EXIT_OK = 0,
	KC_EXIT_FAILED = 1,      /* a target failed to build (bake error) */
	KC_EXIT_USAGE = 2,       /* bad command line */
	KC_EXIT_INVALID = 3,     /* the input world is invalid (manifest, scene, cycle, path) */
	KC_EXIT_IO = 4,          /* an output or cache could not be written or read */
	KC_EXIT_LOCKED = 5,      /* another kiln holds the output directory */
	KC_EXIT_NOMEM = 6,       /* out of memory (nothing partial is written) */
	KC_EXIT_INTERRUPTED = 130,
};

/* Options every world-reading command accepts. */
typedef struct kc_world_args {
	const char *root;
	bool allow_outside_root;
	uint64_t max_instances; /* --max-instances; 0 = the default */
	const char **wads; int wad_count;
	const char *flat_cache; /* kiln build: OUT/.kiln/flat (kp_world_options.flat_cache) */
	kp_hash flat_salt;
	const char *scene_cache; /* kiln build: OUT/.kiln/scenes (kp_world_options.scene_cache) */
	const char *const *defer_wads; const kp_hash *defer_fps; uint32_t defer_count;
} kc_world_args;

/* Prints "kiln: <msg>" to stderr and returns the exit code that fits err->id. */
int kc_report(const kf_error *err);

/* The exit code for an error id. */
int kc_exit_for(kf_error_id id);

/* An allocation of the command itself failed: prints "kiln: error: <what>: out of memory
 * (allocating N bytes)" (kf_nomem's message) and returns KC_EXIT_NOMEM. */
int kc_nomem(const char *what);

/* Handles --root/--allow-outside-root at argv[*i]; true when it consumed an argument. */
bool kc_world_arg(int argc, char **argv, int *i, kc_world_args *wa, int *bad);

/* Parses argv[first..] of command cmd: --help prints help to stdout; --root and
 * --allow-outside-root fill wa; other options go to extra (may be NULL), which returns how many
 * arguments it consumed (0: unknown option, -1: a bad value it has reported); the rest are wad
 * manifests, at least one. Returns 0 to go on, -1 when help was printed (exit 0), or
 * KC_EXIT_USAGE or KC_EXIT_NOMEM (reported). wa->wads is malloc'd (NULL when that failed): free
 * it. */
int kc_parse_world_args(int argc, char **argv, int first, const char *cmd, const char *help,
	kc_world_args *wa, int (*extra)(void *user, int argc, char **argv, int i), void *user);

/* Loads the world of the wad manifests wa names (kc_parse_world_args has made sure there is
 * at least one; no default wad is assumed) and prints its warnings to stderr, and a note for
 * each top-level wad with no GI volume in itself or its stacked wads ("kiln: note: wad 'x'
 * has no GI volumes; nothing to bake"; not a failure). Returns 0, or the exit code of the
 * error it has reported (*w is then freed). */
int kc_load_world(const kc_world_args *wa, kp_world *w);

/* Estimates every GI volume of w as its bake will see it (pipeline/volume/estimate.h: grid,
 * samples, surfels, indirection cells, memory, debug images) and checks them against the
 * limits (README "Limits"), before any bake work. Prints "kiln: error: <file:line:col or
 * glTF node>: volume 'wad/name': <estimate>, over the <limit> allowed: <setting>" to stderr
 * for every limit a volume exceeds, and with verbose each volume's estimates to stdout.
 * Returns 0, KC_EXIT_INVALID (3) when a volume is over a limit or its gather fails on the input
 * (a singular transform), or KC_EXIT_NOMEM (reported). */
int kc_check_volume_limits(const kp_world *w, bool verbose);

/* rm -rf of one path (a link is removed, not followed); 0 or -1 with errno. */
int kc_remove_tree(const char *path);

/* qsort's comparison of floats, ascending (the percentiles of debug images and exposures). */
int kc_cmp_float(const void *a, const void *b);

/* True when s is "-h" or "--help". */
bool kc_is_help(const char *s);

int kc_cmd_check(int argc, char **argv);
int kc_cmd_graph(int argc, char **argv);
int kc_cmd_query(int argc, char **argv);
int kc_cmd_bake(int argc, char **argv);
int kc_cmd_sample(int argc, char **argv);
int kc_cmd_build(int argc, char **argv);
int kc_cmd_plan(int argc, char **argv);
int kc_cmd_clean(int argc, char **argv);
int kc_cmd_gc(int argc, char **argv);
int kc_cmd_inspect(int argc, char **argv);
int kc_cmd_devices(int argc, char **argv);
int kc_cmd_debug(int argc, char **argv);
int kc_cmd_render(int argc, char **argv);

/* Writes a kiln render picture (cmd/render.c's help: .exr linear floats, .png tone mapped by
 * view) of w x h RGB floats; ev_auto takes --exposure auto's EV, else ev; *ev_used gets the EV
 * applied (0 for views without exposure). 0, 1 out of memory, -1 with err. */
int kc_write_picture(const char *path, uint32_t w, uint32_t h, const float *rgb, kp_view view,
	bool ev_auto, double ev, double *ev_used, kf_error *err);

/* kiln bake --stop-after STAGE --dump DIR (cmd/debug.c): one volume's CPU bake run to a stage
 * and its state written to DIR. */
typedef enum kc_stop { KC_STOP_SURFELS, KC_STOP_DIRECT, KC_STOP_BOUNCE, KC_STOP_RESOLVE } kc_stop;
int kc_bake_dump(const kc_world_args *wa, const char *volume, kc_stop stop, uint32_t bounce,
	const char *dir, uint32_t rays, bool preview, uint32_t threads);

/* What `--device auto` picks: true for Vulkan (a GPU), false for the CPU baker; why gets the
 * choice in words for stderr. */
bool kc_auto_device(char *why, size_t n);

/* A wad/volume target name "wad/volume" for a volume. */
void kc_volume_id(const kp_world *w, uint32_t vi, char *out, size_t n);

#endif
