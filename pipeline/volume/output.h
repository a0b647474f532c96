/* output.h - a baked volume's files and a wad's index, with paths a person can predict:
 *   OUT/<wad>/<volume>.kvol           the container (formats/README.md)
 *   OUT/<wad>/<volume>.sh<c>.ktx2     c = 0 (band 0), 1, 2, 3 (band-1 y, z, x): 3D textures
 *   OUT/<wad>/<volume>.band0.exr      debug: z-slices side by side, RGB = mean incident
 *                                     radiance of the bounce light (L0 * Y0)
 *   OUT/<wad>/<volume>.skyvis.exr     debug: same layout, grey = fraction of sky seen (A's L0*Y0)
 *                                     (a variable-resolution volume's slices show its atlas)
 *   OUT/<wad>/<volume>.res.png        debug: sample spacing per indirection cell, cold = coarse,
 *                                     warm = fine (kp_volume_write_res_png); a uniform volume
 *                                     shows one colour
 *   OUT/<wad>/<volume>.indirection.ktx2  variable resolution only: the INDR entries as a 3D
 *                                     R32_UINT texture, one texel per cell (formats/ktx2.h)
 *   OUT/<wad>/<volume>.blocks.ktx2    variable resolution only: the per-block band-1 scale and
 *                                     bias as the 2D RGBA32F table gi_sample.glsl reads
 *   OUT/<wad>/<volume>.probes.ktx2    only for a volume that bakes reflection probes: their
 *                                     radiance cubes as a KTX2 cube array (RGBA16F, a layer
 *                                     per probe in kp_volume_probes' order, formats/ktx2.h)
 *   OUT/<wad>/<volume>.probes.json    the same probes: names, capture points, boxes,
 *                                     settings, the cube's SH and its softened SH, and the
 *                                     volume's SH at the capture point (docs/outputs.md)
 *   OUT/<wad>/index.json              the wad's volumes: boxes, priorities, files, keys, grid
 *                                     (layout, dims; indirection dims for layout 1), and per
 *                                     built volume its textures (role, file, format, dims,
 *                                     sampler) and the GiVolume constants of gi_sample.glsl
 *   OUT/<wad>/sky.json                the wad's sky as L1 SH (formats/sky.h), when it has one
 * A volume named "a/b" (instanced from a prefab) writes under OUT/<wad>/a/. Every file is
 * written atomically. */
#ifndef KILN_OUTPUT_H
#define KILN_OUTPUT_H

#include <stdbool.h>
#include <stdint.h>

#include "formats/compress.h"
#include "formats/volume.h"
#include "pipeline/common/hash.h"
#include "pipeline/world/world.h"

/* The output files of a volume, as kp_output_path extensions (kiln build caches and logs
 * these): the first KP_OUTPUT_FILES_UNIFORM for every volume, "indirection.ktx2" and
 * "blocks.ktx2" for a variable-resolution one, "probes.ktx2" and "probes.json" for one that
 * bakes reflection probes. kp_output_exts lists a volume's, in that order. */
enum { KP_OUTPUT_FILES_UNIFORM = 8, KP_OUTPUT_FILES = 12 };
extern const char *const kp_volume_output_exts[KP_OUTPUT_FILES];

/* The extensions of volume vi's output files into exts (kp_volume_output_exts' strings);
 * returns how many. */
uint32_t kp_output_exts(const kp_world *w, uint32_t vi, const char *exts[KP_OUTPUT_FILES]);

/* How many files volume vi writes (kp_output_exts' count). */
uint32_t kp_output_count(const kp_world *w, uint32_t vi);

/* One reflection probe a volume bakes (pipeline/bake/probe.h, formats/manifest.h). */
typedef struct kp_probe_bake {
	uint32_t probe;        /* index into kp_world.probes */
	uint32_t edge;         /* texels a cube face side */
	float *rgba;           /* the cube, KF_CUBE_FACES x edge^2 RGBA, kp_probe_shade's */
	float sh[4][3];        /* its L1 SH [coef][RGB], as rendered (kp_probe_project) */
	float soft[4][3];      /* softened by the probe's settings: what the runtime divides by */
} kp_probe_bake;


/* Builds the in-memory container of volume vi from its baked SH (bake layout) and key. 0, or
 * -1 with err (KF_ERR_NOMEM, or the encoder's); free out with kf_volume_free either way. */
int kp_output_volume(const kp_world *w, uint32_t vi, const uint32_t dims[3], const float *sh,
	const kp_hash *key, kf_volume *out, kf_error *err);

/* Writes the container, KTX2 textures (with the indirection and block textures for layout 1)
 * and EXR debug slices of vi under out_dir, and its reflection probes' files when it bakes any
 * (probes: probe_count of them, kp_volume_probes' order; the volume's SH at each capture point
 * is read from the written container as the runtime samples it, formats/sampler.h); stats
 * (may be NULL) gets the compression figures. Returns total bytes written or -1. */
int64_t kp_output_write_volume(const kp_world *w, uint32_t vi, const kf_volume *vol, const float *sh,
	const kp_probe_bake *probes, uint32_t probe_count, const char *out_dir, kf_volume_stats *stats,
	kf_error *err);

/* The path of one of vi's output files: ext is "kvol", "sh0.ktx2", "band0.exr", ... */
void kp_output_path(const kp_world *w, uint32_t vi, const char *out_dir, const char *ext,
	char *buf, size_t n);

/* The hash of what index.json lists for the runtime besides the volumes (its lights with
 * their bake/runtime flags, its bake_only instances, and the layout of the index itself):
 * part of the wad's record, so a flag changed without a volume key changing still rewrites
 * the index, as does a kiln that writes more of it. */
/* Fills out[wi] for every wad wi of w marked in wads[] (NULL: all), over their own ranges of
 * lights and instances; 0, or -1 when out of memory. */
int kp_output_wad_runtime_hashes(const kp_world *w, const uint8_t *wads, kp_hash *out);

/* A volume's state in its wad's index. */
enum { KP_OUTPUT_OK, KP_OUTPUT_FAILED, KP_OUTPUT_OUT_OF_DATE };

/* Writes OUT/<wad>/index.json for wad wi and OUT/<wad>/sky.json from its sky EXR. keys[] per
 * world volume (NULL: no volume is built, they are listed without keys and files). states[]
 * per world volume (NULL: all KP_OUTPUT_OK): "state" in the index; a volume not OK is listed
 * without key and files (FAILED: its bake failed and it has no outputs; OUT_OF_DATE: not
 * built by this build, files of an earlier one may be there). A built volume's textures and
 * GiVolume constants come from its .kvol (docs/engine.md); a uniform one's indirection and
 * block textures left by an earlier variable-resolution build are removed. 0, or -1 with err
 * (I/O; KF_ERR_NOMEM: index.json is then not written). */
int kp_output_write_wad(const kp_world *w, uint32_t wi, const kp_hash *keys, const uint8_t *states,
	const char *out_dir, kf_error *err);

/* mkdir -p of the directory part of path. */
int kp_mkdirs_for(const char *path, kf_error *err);

/* The same for a path below top (OUT): and every directory between top and the file must be
 * a real directory, not a symbolic link (KF_ERR_PATH naming it), so kiln never writes through
 * a link planted inside OUT. top itself may be a link. */
int kp_mkdirs_below(const char *top, const char *path, kf_error *err);

#endif
