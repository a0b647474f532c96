/* output.c - writes a volume's files and a wad's index. */
#include "pipeline/volume/output.h"

#include <errno.h>
#include <stdbool.h>
#include <jansson.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "formats/alloc.h"
#include "formats/shmath.h"
#include "formats/atomic_write.h"
#include "formats/exr.h"
#include "formats/json.h"
#include "formats/ktx2.h"
#include "formats/linalg.h"
#include "formats/read_file.h"
#include "formats/sampler.h"
#include "pipeline/bake/gather.h"
#include "formats/sky.h"
#include "pipeline/volume/varres.h"
#include "pipeline/world/inputs.h"

/* 8 and 9 are the textures kf_ktx2_texture names 4 and 5, in this order */
const char *const kp_volume_output_exts[KP_OUTPUT_FILES] = {"kvol", "sh0.ktx2", "sh1.ktx2",
	"sh2.ktx2", "sh3.ktx2", "band0.exr", "skyvis.exr", "res.png", "indirection.ktx2",
	"blocks.ktx2", "probes.ktx2", "probes.json"};
enum { EXT_INDIRECTION = 8, EXT_BLOCKS = 9, EXT_PROBES = 10, EXT_PROBES_JSON = 11 };

uint32_t kp_output_exts(const kp_world *w, uint32_t vi, const char *exts[KP_OUTPUT_FILES])
{
	uint32_t n = 0;
	for (uint32_t e = 0; e < KP_OUTPUT_FILES_UNIFORM; e++)
		exts[n++] = kp_volume_output_exts[e];
	if (w->volumes[vi].def.variable_resolution) {
		exts[n++] = kp_volume_output_exts[EXT_INDIRECTION];
		exts[n++] = kp_volume_output_exts[EXT_BLOCKS];
	}
	if (kp_volume_probes(w, vi, NULL) > 0) {
		exts[n++] = kp_volume_output_exts[EXT_PROBES];
		exts[n++] = kp_volume_output_exts[EXT_PROBES_JSON];
	}
	return n;
}

uint32_t kp_output_count(const kp_world *w, uint32_t vi)
{
	const char *exts[KP_OUTPUT_FILES];
	return kp_output_exts(w, vi, exts);
}

/* Removes vi's files ext[first..first+2) (an earlier build's, when the volume had them). */
static int remove_files(const kp_world *w, uint32_t vi, const char *out_dir, uint32_t first,
	kf_error *err)
{
	for (uint32_t e = first; e < first + 2; e++) {
		char path[4096];
		kp_output_path(w, vi, out_dir, kp_volume_output_exts[e], path, sizeof path);
		if (unlink(path) != 0 && errno != ENOENT)
			return kf_fail(err, KF_ERR_IO, "%s: cannot remove: %s", path, strerror(errno));
	}
	return 0;
}

/* Removes vi's variable-resolution-only files (an earlier build's, when the volume was
 * variable then): a uniform volume has none. */
static int remove_varres_files(const kp_world *w, uint32_t vi, const char *out_dir, kf_error *err)
{
	return remove_files(w, vi, out_dir, EXT_INDIRECTION, err);
}

int kp_mkdirs_for(const char *path, kf_error *err)
{
	char buf[4096];
	snprintf(buf, sizeof buf, "%s", path);
	char *s = strrchr(buf, '/');
	if (!s)
		return 0;
	*s = 0;
	for (char *p = buf + 1; *p; p++) {
		if (*p != '/')
			continue;
		*p = 0;
		if (mkdir(buf, 0777) != 0 && errno != EEXIST)
			return kf_fail(err, KF_ERR_IO, "%s: cannot create directory: %s", buf, strerror(errno));
		*p = '/';
	}
	if (buf[0] && mkdir(buf, 0777) != 0 && errno != EEXIST)
		return kf_fail(err, KF_ERR_IO, "%s: cannot create directory: %s", buf, strerror(errno));
	return 0;
}

int kp_mkdirs_below(const char *top, const char *path, kf_error *err)
{
	size_t tl = strlen(top);
	while (tl > 1 && top[tl - 1] == '/')
		tl--;
	if (strncmp(path, top, tl) != 0 || path[tl] != '/')
		return kf_fail(err, KF_ERR_INTERNAL, "%s: not below %s", path, top);
	if (kp_mkdirs_for(path, err) != 0)
		return -1;
	/* every directory between top and the file: a real one, not a link to elsewhere */
	char buf[4096];
	snprintf(buf, sizeof buf, "%s", path);
	char *end = strrchr(buf, '/'); /* before the file's name */
	for (char *slash = strchr(buf + tl + 1, '/'); slash && slash <= end; slash = strchr(slash + 1, '/')) {
		*slash = 0;
		struct stat st;
		if (lstat(buf, &st) != 0)
			return kf_fail(err, KF_ERR_IO, "%s: %s", buf, strerror(errno));
		if (S_ISLNK(st.st_mode))
			return kf_fail(err, KF_ERR_PATH, "%s: is a symbolic link; kiln writes only into "
				"directories it made itself (remove the link)", buf);
		if (!S_ISDIR(st.st_mode))
			return kf_fail(err, KF_ERR_IO, "%s: not a directory", buf);
		*slash = '/';
	}
	return 0;
}

void kp_output_path(const kp_world *w, uint32_t vi, const char *out_dir, const char *ext, char *buf,
	size_t n)
{
	const kp_volume *v = &w->volumes[vi];
	snprintf(buf, n, "%s/%s/%s.%s", out_dir, w->wads[v->wad].name, v->name, ext);
}

int kp_output_volume(const kp_world *w, uint32_t vi, const uint32_t dims[3], const float *sh,
	const kp_hash *key, kf_volume *out, kf_error *err)
{
	const kp_volume *v = &w->volumes[vi];
	memset(out, 0, sizeof *out);
	out->name = kf_strdup(v->name);
	out->wad = out->name ? kf_strdup(w->wads[v->wad].name) : NULL;
	if (!out->wad)
		return kf_nomem(err, "volume '%s/%s': names", w->wads[v->wad].name, v->name);
	out->transform = v->def.transform;
	out->priority = v->def.priority;
	out->voxel_size = v->def.voxel_size;
	memcpy(out->dims, dims, sizeof out->dims);
	out->band0 = v->def.band0_full_float ? KF_BAND0_FLOAT : KF_BAND0_HALF;
	out->band1 = v->def.compression ? KF_BAND1_UNORM8 : KF_BAND1_FLOAT;
	memcpy(out->bake_key, key->b, 32);
	if (kf_volume_encode(out, sh, err) != 0) {
		kf_error_prefix(err, "volume '%s/%s'", out->wad, out->name);
		return -1;
	}
	return 0;
}

/* z-slices side by side: width nx*nz, height ny, +y up (row 0 = top). sky = false writes
 * the bounce's L0 * Y0 (mean incident radiance) as RGB; sky = true the sky visibility's
 * L0 * Y0 (the fraction of a white sky seen, with its bounce) as grey RGB, which every EXR
 * viewer shows as it is. */
static int write_slices(const char *path, const uint32_t d[3], const float *sh, bool sky, kf_error *err)
{
	uint32_t W = d[0] * d[2], H = d[1];
	float *img = kf_malloc((size_t)W * H * 3 * sizeof *img + 1);
	if (!img)
		return kf_nomem(err, "%s: %ux%u image", path, W, H);
	const double y0 = KF_SH_Y0;
	for (uint32_t k = 0; k < d[2]; k++)
		for (uint32_t j = 0; j < d[1]; j++)
			for (uint32_t i = 0; i < d[0]; i++) {
				size_t vox = ((size_t)k * d[1] + j) * d[0] + i;
				size_t px = ((size_t)(H - 1 - j) * W + k * d[0] + i) * 3;
				for (int c = 0; c < 3; c++)
					img[px + c] = (float)(sh[vox * 16 + (sky ? 3 : c)] * y0);
			}
	static const char *rgb[] = {"R", "G", "B"};
	kf_exr_write_options o = {.half = true, .zip = true};
	int rc = kf_exr_write(path, W, H, rgb, 3, img, &o, err);
	free(img);
	return rc;
}

/* root's text, indented, with a newline at the end, malloc'd (its length in *len), root
 * released; NULL when bad is set or memory ran out. Into a buffer of the exact size:
 * json_dumps grows its own as it writes, and jansson (2.14) does not check the write of an
 * object's key, so an allocation failing there dropped the key from the text without an
 * error. */
static char *dump_json(json_t *root, int bad, size_t precision, size_t *len)
{
	const size_t flags = JSON_INDENT(2) | JSON_PRESERVE_ORDER | precision;
	size_t l = bad || !root ? 0 : json_dumpb(root, NULL, 0, flags);
	char *text = l ? kf_malloc(l + 1) : NULL;
	if (text && json_dumpb(root, text, l, flags) != l) {
		free(text);
		text = NULL;
	}
	json_decref(root);
	if (text)
		text[l] = '\n';
	*len = l + 1;
	return text;
}

static json_t *sh_rgb(const float sh[4][3])
{
	json_t *a = json_array();
	for (int c = 0; c < 4; c++)
		json_array_append_new(a, json_pack("[f,f,f]", (double)sh[c][0], (double)sh[c][1], (double)sh[c][2]));
	return a;
}

/* probes.json's text for vi's probes (gi: 16 floats a probe, the volume's SH at its capture
 * point), malloc'd with its length, or NULL when out of memory. */
static char *probes_json(const kp_world *w, uint32_t vi, const kp_probe_bake *pb, uint32_t n,
	const float *gi, size_t *len)
{
	const kp_volume *v = &w->volumes[vi];
	kf_json_init_alloc();
	kf_json_alloc_reset(); /* a failed json_pack inside an append is caught at the end */
	json_t *root = json_object(), *arr = json_array();
	int bad = !root || !arr;
	char file[2048];
	snprintf(file, sizeof file, "%s.probes.ktx2", v->name);
	bad |= json_object_set_new(root, "format", json_string("kiln-reflection-probes"));
	bad |= json_object_set_new(root, "version", json_integer(1));
	bad |= json_object_set_new(root, "volume", json_string(v->name));
	bad |= json_object_set_new(root, "file", json_string(file));
	for (uint32_t i = 0; i < n && !bad; i++) {
		const kp_probe *p = &w->probes[pb[i].probe];
		json_t *o = json_object();
		bad |= json_object_set_new(o, "name", json_string(p->name));
		bad |= json_object_set_new(o, "wad", json_string(w->wads[p->wad].name));
		bad |= json_object_set_new(o, "layer", json_integer(i));
		bad |= json_object_set_new(o, "position", json_pack("[f,f,f]", p->world.m[12], p->world.m[13],
			p->world.m[14]));
		if (p->def.box) {
			json_t *m = json_array();
			for (int k = 0; k < 16; k++)
				bad |= json_array_append_new(m, json_real(p->world.m[k]));
			bad |= json_object_set_new(o, "box", m);
		} else {
			bad |= json_object_set_new(o, "box", json_null());
		}
		bad |= json_object_set_new(o, "resolution", json_integer(pb[i].edge));
		bad |= json_object_set_new(o, "desaturate", json_real(p->def.desaturate));
		bad |= json_object_set_new(o, "directionality", json_real(p->def.directionality));
		bad |= json_object_set_new(o, "sh", sh_rgb(pb[i].soft));
		bad |= json_object_set_new(o, "cube_sh", sh_rgb(pb[i].sh));
		json_t *g = json_array();
		for (int c = 0; c < 4; c++)
			bad |= json_array_append_new(g, json_pack("[f,f,f,f]", (double)gi[16 * i + 4 * c],
				(double)gi[16 * i + 4 * c + 1], (double)gi[16 * i + 4 * c + 2], (double)gi[16 * i + 4 * c + 3]));
		bad |= json_object_set_new(o, "gi_sh", g);
		bad |= json_array_append_new(arr, o);
	}
	bad |= json_object_set_new(root, "probes", arr);
	bad |= kf_json_alloc_failed();
	return dump_json(root, bad, JSON_REAL_PRECISION(17), len);
}

/* vi's probes.ktx2 (one cube array) and probes.json; the volume's SH at each capture point
 * from its container just written, sampled as the runtime does. */
static int64_t write_probes(const kp_world *w, uint32_t vi, const kp_probe_bake *pb, uint32_t n,
	const char *out_dir, kf_error *err)
{
	const kp_volume *v = &w->volumes[vi];
	char path[4096];
	kp_output_path(w, vi, out_dir, "kvol", path, sizeof path);
	const char *paths[1] = {path};
	kf_sampler smp;
	if (kf_sampler_load(&smp, paths, 1, err) != 0)
		return -1;
	uint32_t edge = pb[0].edge;
	size_t per = (size_t)6 * edge * edge * 4;
	float *cubes = kf_mallocarray(per * n + 1, sizeof *cubes);
	float *gi = kf_calloc((size_t)n * 16 + 1, sizeof *gi);
	if (!cubes || !gi) {
		kf_sampler_free(&smp);
		free(cubes);
		free(gi);
		return kf_nomem(err, "volume '%s': its reflection probes", v->name);
	}
	for (uint32_t i = 0; i < n; i++) {
		const kp_probe *p = &w->probes[pb[i].probe];
		memcpy(cubes + per * i, pb[i].rgba, per * sizeof *cubes);
		kf_gi_sample gs;
		if (kf_sampler_sample(&smp, kf_v3(p->world.m[12], p->world.m[13], p->world.m[14]),
				kf_v3(0, 0, 0), 0, NULL, &gs) == KF_SAMPLE_NONE) {
			kf_sampler_free(&smp);
			free(cubes);
			free(gi);
			return kf_fail(err, KF_ERR_INTERNAL, "volume '%s': reflection probe '%s' is outside "
				"its box", v->name, p->name); /* assign_probes chose it for containing it */
		}
		memcpy(gi + 16 * i, gs.sh, sizeof gs.sh);
	}
	kf_sampler_free(&smp);
	char count[32];
	snprintf(count, sizeof count, "%u", n);
	const char *kv[] = {"kiln.role", "reflection probes", "kiln.volume", v->name, "kiln.probes",
		count, NULL};
	kp_output_path(w, vi, out_dir, "probes.ktx2", path, sizeof path);
	int64_t total = kf_ktx2_write_cube(path, edge, n, cubes, kv, err);
	free(cubes);
	size_t len = 0;
	char *text = total >= 0 ? probes_json(w, vi, pb, n, gi, &len) : NULL;
	free(gi);
	if (total < 0)
		return -1;
	if (!text)
		return kf_nomem(err, "volume '%s': probes.json", v->name);
	kp_output_path(w, vi, out_dir, "probes.json", path, sizeof path);
	int rc = kf_write_atomic(path, text, len, err);
	free(text);
	return rc == 0 ? total + (int64_t)len : -1;
}

int64_t kp_output_write_volume(const kp_world *w, uint32_t vi, const kf_volume *vol, const float *sh,
	const kp_probe_bake *probes, uint32_t probe_count, const char *out_dir, kf_volume_stats *stats,
	kf_error *err)
{
	char path[4096];
	int64_t total = 0;
	kp_output_path(w, vi, out_dir, "kvol", path, sizeof path);
	if (kp_mkdirs_below(out_dir, path, err) != 0)
		return -1;
	int64_t n = kf_volume_write(path, vol, err);
	if (n < 0)
		return -1;
	total += n;
	for (int c = 0; c < 4; c++) {
		char ext[32];
		snprintf(ext, sizeof ext, "sh%d.ktx2", c);
		kp_output_path(w, vi, out_dir, ext, path, sizeof path);
		n = kf_ktx2_write(path, vol, c, err);
		if (n < 0)
			return -1;
		total += n;
	}
	kp_output_path(w, vi, out_dir, "band0.exr", path, sizeof path);
	if (write_slices(path, vol->dims, sh, false, err) != 0)
		return -1;
	kp_output_path(w, vi, out_dir, "skyvis.exr", path, sizeof path);
	if (write_slices(path, vol->dims, sh, true, err) != 0)
		return -1;
	kp_output_path(w, vi, out_dir, "res.png", path, sizeof path);
	if (kp_volume_write_res_png(vol, path, 0, err) != 0)
		return -1;
	/* variable resolution: the indirection and the per-block scale and bias, for engines */
	bool varres = w->volumes[vi].def.variable_resolution;
	if (varres != (kf_ktx2_has(vol, KF_KTX2_INDIRECTION) && kf_ktx2_has(vol, KF_KTX2_BLOCKS)))
		return kf_fail(err, KF_ERR_INTERNAL, "volume '%s': layout %u, but %s", vol->name ?
			vol->name : "", vol->layout, varres ? "variable resolution" : "uniform");
	if (!varres && remove_varres_files(w, vi, out_dir, err) != 0)
		return -1;
	for (int t = KF_KTX2_INDIRECTION; varres && t <= KF_KTX2_BLOCKS; t++) {
		kp_output_path(w, vi, out_dir, kp_volume_output_exts[EXT_INDIRECTION + t -
			KF_KTX2_INDIRECTION], path, sizeof path);
		n = kf_ktx2_write(path, vol, t, err);
		if (n < 0)
			return -1;
		total += n;
	}
	if (probe_count == 0 && remove_files(w, vi, out_dir, EXT_PROBES, err) != 0)
		return -1;
	if (probe_count && (n = write_probes(w, vi, probes, probe_count, out_dir, err)) < 0)
		return -1;
	total += probe_count ? n : 0;
	if (stats && kf_volume_stats_compute(vol, sh, stats, err) != 0)
		return -1;
	return total;
}

/* What the runtime needs to tell apart (manifests/README.md, the flags): every light of the
 * wad with whether it takes part in the bake (not do_not_bake) and whether the runtime keeps
 * it (not bake_only), and the instances marked bake_only (the runtime leaves them out). */
static int runtime_lists(json_t *root, const kp_world *w, uint32_t wi)
{
	int bad = 0;
	json_t *lights = json_array();
	const kp_wad *wad = &w->wads[wi];
	for (uint32_t i = wad->light_first; i < wad->light_first + wad->light_count; i++) {
		const kp_light *l = &w->lights[i];
		json_t *o = json_object();
		bad |= json_object_set_new(o, "name", json_string(l->name ? l->name : ""));
		bad |= json_object_set_new(o, "file", json_string(w->files[l->file].path));
		bad |= json_object_set_new(o, "bake", json_boolean(!(l->flags & KP_INST_DO_NOT_BAKE)));
		bad |= json_object_set_new(o, "runtime", json_boolean(!(l->flags & KP_INST_BAKE_ONLY)));
		bad |= json_object_set_new(o, "category", l->category ? json_string(l->category) : json_null());
		bad |= json_array_append_new(lights, o);
	}
	bad |= json_object_set_new(root, "lights", lights);
	json_t *insts = json_array();
	for (uint64_t i = wad->instance_first; i < wad->instance_first + wad->instance_count; i++) {
		const kp_instance *in = &w->instances[i];
		if (!(in->flags & KP_INST_BAKE_ONLY))
			continue;
		const kp_mesh *me = &w->meshes[in->mesh];
		const kp_file *f = &w->files[me->file];
		const char *mname = f->scene && me->mesh < f->scene->mesh_count ? f->scene->meshes[me->mesh].name : NULL;
		char mesh[4096];
		snprintf(mesh, sizeof mesh, "%s#%s", f->path, mname ? mname : "?");
		json_t *o = json_object(), *via = json_array(), *xf = json_array();
		bad |= json_object_set_new(o, "mesh", json_string(mesh));
		const kp_chain *c = &w->chains[in->chain];
		for (uint32_t k = 0; k < c->file_count; k++)
			bad |= json_array_append_new(via, json_string(w->files[c->files[k]].path));
		bad |= json_object_set_new(o, "via", via);
		for (int k = 0; k < 12; k++)
			bad |= json_array_append_new(xf, json_real(in->xf[k]));
		bad |= json_object_set_new(o, "transform", xf);
		bad |= json_array_append_new(insts, o);
	}
	bad |= json_object_set_new(root, "bake_only_instances", insts);
	return bad;
}

int kp_output_wad_runtime_hashes(const kp_world *w, const uint8_t *wads, kp_hash *out)
{
	for (uint32_t wi = 0; wi < w->wad_count; wi++) {
		if (wads && !wads[wi])
			continue;
		const kp_wad *wad = &w->wads[wi];
		kp_hasher h;
		kp_hasher_init(&h);
		for (uint32_t i = wad->light_first; i < wad->light_first + wad->light_count; i++) {
			const kp_light *l = &w->lights[i];
			kp_hasher_str(&h, "light", l->name);
			kp_hasher_str(&h, "file", w->files[l->file].path);
			kp_hasher_u64(&h, "flags", l->flags & (KP_INST_DO_NOT_BAKE | KP_INST_BAKE_ONLY));
			kp_hasher_str(&h, "category", l->category);
		}
		/* what the index holds of every built volume besides its key: a kiln that adds to it
		 * rewrites the index of an up-to-date wad */
		kp_hasher_str(&h, "index", "textures gi_volume");
		for (uint64_t i = wad->instance_first; i < wad->instance_first + wad->instance_count; i++) {
			const kp_instance *in = &w->instances[i];
			if (!(in->flags & KP_INST_BAKE_ONLY))
				continue;
			/* what runtime_lists writes of it: its entry (mesh content, transform) and the
			 * names the entry does not cover (the mesh's file and name, the chain's paths) */
			kp_hash e = kp_instance_entry_hash(w, in);
			kp_hasher_hash(&h, "bake_only", &e);
			const kp_mesh *me = &w->meshes[in->mesh];
			const kp_file *f = &w->files[me->file];
			kp_hasher_str(&h, "mesh_file", f->path);
			kp_hasher_str(&h, "mesh", f->scene && me->mesh < f->scene->mesh_count ? f->scene->meshes[me->mesh].name : NULL);
			const kp_chain *c = &w->chains[in->chain];
			for (uint32_t k = 0; k < c->file_count; k++)
				kp_hasher_str(&h, "via", w->files[c->files[k]].path);
		}
		out[wi] = kp_hasher_final(&h);
	}
	return 0;
}

/* float[4] as a JSON array (17 digits in the dump: each reads back to the same float) */
static json_t *vec4(const float *f)
{
	return json_pack("[f,f,f,f]", (double)f[0], (double)f[1], (double)f[2], (double)f[3]);
}

/* What an engine needs of built volume vi (docs/engine.md) besides the box: "textures", each
 * KTX2 file with its role, format, size and the sampler gi_sample.glsl binds it with, and
 * "gi_volume", the constants of its GiVolume block (std140; world_to_local the inverse of
 * "transform", column-major as GLSL's mat4). Added to o; non-zero when out of memory. */
static int engine_entries(json_t *o, const kp_world *w, uint32_t vi, const kf_volume *hv)
{
	const kp_volume *v = &w->volumes[vi];
	int bad = 0;
	json_t *tex = json_array();
	for (int t = 0; t < KF_KTX2_TEXTURE_COUNT; t++) {
		if (!kf_ktx2_has(hv, t))
			continue;
		uint32_t dims[3], f = kf_ktx2_vk_format(hv, t);
		kf_ktx2_dims(hv, t, dims);
		char rel[2048];
		snprintf(rel, sizeof rel, "%s.%s.ktx2", v->name, kf_ktx2_role(t));
		bool table = t >= KF_KTX2_INDIRECTION; /* read with texelFetch */
		json_t *e = json_object();
		bad |= json_object_set_new(e, "role", json_string(kf_ktx2_role(t)));
		bad |= json_object_set_new(e, "file", json_string(rel));
		bad |= json_object_set_new(e, "vk_format", json_integer(f));
		bad |= json_object_set_new(e, "format", json_string(kf_ktx2_format_name(f)));
		bad |= json_object_set_new(e, "type", json_string(dims[2] ? "3d" : "2d"));
		bad |= json_object_set_new(e, "dims", dims[2] ? json_pack("[i,i,i]", dims[0], dims[1],
			dims[2]) : json_pack("[i,i]", dims[0], dims[1]));
		bad |= json_object_set_new(e, "glsl", json_string(t == KF_KTX2_INDIRECTION ? "usampler3D" :
			t == KF_KTX2_BLOCKS ? "sampler2D" : "sampler3D"));
		bad |= json_object_set_new(e, "filter", json_string(table ? "nearest" : "linear"));
		bad |= json_object_set_new(e, "address", json_string("clamp_to_edge"));
		bad |= json_array_append_new(tex, e);
	}
	bad |= json_object_set_new(o, "textures", tex);
	kf_mat4 inv;
	if (!kf_mat4_inverse_affine(&hv->transform, &inv))
		memset(&inv, 0, sizeof inv); /* a flat box contains nothing (kiln check refuses one) */
	json_t *g = json_object(), *m = json_array(), *sc = json_array(), *bi = json_array();
	for (int i = 0; i < 16; i++)
		bad |= json_array_append_new(m, json_real(inv.m[i]));
	bad |= json_object_set_new(g, "world_to_local", m);
	for (int c = 0; c < 3; c++) {
		bad |= json_array_append_new(sc, vec4(hv->scale[c]));
		bad |= json_array_append_new(bi, vec4(hv->bias[c]));
	}
	bad |= json_object_set_new(g, "band1_scale", sc);
	bad |= json_object_set_new(g, "band1_bias", bi);
	bad |= json_object_set_new(g, "dims", json_pack("[i,i,i,i]", hv->dims[0], hv->dims[1],
		hv->dims[2], 0));
	bool l1 = hv->layout == 1;
	bad |= json_object_set_new(g, "indirection", json_pack("[i,i,i,i]", l1 ? hv->indirection_dims[0] : 1,
		l1 ? hv->indirection_dims[1] : 1, l1 ? hv->indirection_dims[2] : 1, l1 ? 1 : 0));
	bad |= json_object_set_new(g, "inset", json_real(l1 ? (double)hv->inset : 0));
	bad |= json_object_set_new(o, "gi_volume", g);
	return bad;
}

/* The "probes" array of vi's probes.json into *out (a new reference). */
static int read_probes(const kp_world *w, uint32_t vi, const char *out_dir, json_t **out,
	kf_error *err)
{
	char path[4096];
	kp_output_path(w, vi, out_dir, "probes.json", path, sizeof path);
	void *buf = NULL;
	size_t len = 0;
	if (kf_read_file_limited(path, 64u << 20, &buf, &len, err) != 0)
		return -1;
	json_error_t je;
	kf_json_init_alloc();
	kf_json_alloc_reset();
	json_t *root = json_loadb(buf, len, 0, &je);
	free(buf);
	json_t *arr = root ? json_object_get(root, "probes") : NULL;
	if (kf_json_alloc_failed()) {
		json_decref(root);
		return kf_nomem(err, "%s", path);
	}
	if (!arr || !json_is_array(arr)) {
		json_decref(root);
		return kf_fail(err, KF_ERR_CORRUPT, "%s: not a kiln reflection-probe list (%s): build "
			"again to rewrite it", path, root ? "no \"probes\" array" : je.text);
	}
	*out = json_incref(arr);
	json_decref(root);
	return 0;
}

/* A fog's definition as index.json records it (docs/outputs.md): what the runtime's fog reads
 * so that it matches what the bake carried light through. */
static json_t *fog_object(const kf_fog *f)
{
	json_t *o = json_object();
	int bad = o == NULL;
	if (o) {
		bad |= json_object_set_new(o, "density", json_real(f->density));
		bad |= json_object_set_new(o, "albedo", json_pack("[f,f,f]", f->albedo[0], f->albedo[1], f->albedo[2]));
		bad |= json_object_set_new(o, "falloff_height", f->falloff_height > 0 ?
			json_real(f->falloff_height) : json_null());
		bad |= json_object_set_new(o, "falloff_base", json_real(f->falloff_base));
	}
	if (bad) {
		json_decref(o);
		return NULL;
	}
	return o;
}

/* The wad's fog and fog boxes (its own), each only when there is one (an index without fog
 * is the one kiln wrote before fog: the same bytes). */
static int fog_entries(json_t *root, const kp_world *w, uint32_t wi)
{
	const kp_wad *wad = &w->wads[wi];
	int bad = 0;
	if (wad->has_fog)
		bad |= json_object_set_new(root, "fog", fog_object(&wad->fog));
	uint32_t n = 0;
	for (uint32_t i = 0; i < w->fog_box_count; i++)
		n += w->fog_boxes[i].wad == wi;
	if (n == 0)
		return bad;
	json_t *boxes = json_array();
	for (uint32_t i = 0; i < w->fog_box_count; i++) {
		const kp_fog_box *b = &w->fog_boxes[i];
		if (b->wad != wi)
			continue;
		json_t *o = fog_object(&b->def), *m = json_array();
		bad |= o == NULL || m == NULL;
		for (int k = 0; k < 16 && m; k++)
			bad |= json_array_append_new(m, json_real(b->world.m[k]));
		if (o) {
			bad |= json_object_set_new(o, "name", json_string(b->name));
			bad |= json_object_set_new(o, "transform", m);
		} else {
			json_decref(m);
		}
		bad |= json_array_append_new(boxes, o);
	}
	bad |= json_object_set_new(root, "fog_boxes", boxes);
	return bad;
}

/* Volume vi's record of the fog its bake crossed: whether its wad's, and the boxes (wad, name)
 * that reach it; nothing without fog. */
static int volume_fog(json_t *o, const kp_world *w, uint32_t vi)
{
	const kp_wad *wad = &w->wads[w->volumes[vi].wad];
	bool wad_fog = wad->has_fog && wad->fog.density > 0;
	uint32_t nb = kp_volume_fog_boxes(w, vi, NULL);
	if (!wad_fog && nb == 0)
		return 0;
	uint32_t *idx = kf_mallocarray(nb ? nb : 1, sizeof *idx);
	if (!idx)
		return 1;
	kp_volume_fog_boxes(w, vi, idx);
	json_t *f = json_object(), *list = json_array();
	int bad = json_object_set_new(f, "wad_fog", json_boolean(wad_fog));
	for (uint32_t i = 0; i < nb; i++) {
		const kp_fog_box *b = &w->fog_boxes[idx[i]];
		bad |= json_array_append_new(list, json_pack("[s,s]", w->wads[b->wad].name, b->name));
	}
	free(idx);
	bad |= json_object_set_new(f, "boxes", list);
	bad |= json_object_set_new(o, "fog", f);
	return bad;
}

int kp_output_write_wad(const kp_world *w, uint32_t wi, const kp_hash *keys, const uint8_t *states,
	const char *out_dir, kf_error *err)
{
	const kp_wad *wad = &w->wads[wi];
	int bad = 0; /* a failed set or append: out of memory (jansson) */
	kf_json_init_alloc();
	json_t *root = json_object();
	bad |= json_object_set_new(root, "format", json_string("kiln-wad-index"));
	bad |= json_object_set_new(root, "version", json_integer(1));
	bad |= json_object_set_new(root, "wad", json_string(wad->name));
	bad |= json_object_set_new(root, "manifest", json_string(w->files[wad->file].path));
	bad |= json_object_set_new(root, "parent", wad->parent >= 0 ? json_string(w->wads[wad->parent].name) : json_null());
	json_t *vols = json_array();
	for (uint32_t vi = 0; vi < w->volume_count; vi++) {
		const kp_volume *v = &w->volumes[vi];
		if (v->wad != wi)
			continue;
		json_t *o = json_object();
		bad |= json_object_set_new(o, "name", json_string(v->name));
		json_t *m = json_array();
		for (int i = 0; i < 16; i++)
			bad |= json_array_append_new(m, json_real(v->def.transform.m[i]));
		bad |= json_object_set_new(o, "transform", m);
		bad |= json_object_set_new(o, "priority", json_integer(v->def.priority));
		bad |= volume_fog(o, w, vi);
		/* the grid: from the container when it is built (a variable-resolution layout is
		 * known only after its plan), else the uniform grid it would have */
		uint32_t d[3], layout = 0, ind[3] = {0, 0, 0};
		bool known = !v->def.variable_resolution;
		kp_volume_grid(v, d);
		uint8_t st = states ? states[vi] : KP_OUTPUT_OK;
		bool fail = keys && st != KP_OUTPUT_OK;
		if (keys)
			bad |= json_object_set_new(o, "state", json_string(st == KP_OUTPUT_FAILED ? "failed" :
				st == KP_OUTPUT_OUT_OF_DATE ? "out of date" : "ok"));
		kf_volume hv = {0}; /* the built container: the grid, the textures, the GiVolume */
		bool have = false;
		if (keys && !fail) {
			char kv[4096];
			kp_output_path(w, vi, out_dir, "kvol", kv, sizeof kv);
			kf_error e2 = {0};
			if (kf_volume_load(kv, &hv, &e2) == 0) {
				memcpy(d, hv.dims, sizeof d);
				layout = hv.layout;
				memcpy(ind, hv.indirection_dims, sizeof ind);
				known = have = true;
			}
			/* not "not built": the index would lack its grid; or a uniform volume's files of
			 * an earlier variable-resolution build, or a volume's probe files from when it
			 * had probes, that cannot be removed (its outputs may come from the cache) */
			if (e2.id == KF_ERR_NOMEM || (!v->def.variable_resolution &&
					remove_varres_files(w, vi, out_dir, &e2) != 0) ||
				(kp_volume_probes(w, vi, NULL) == 0 && remove_files(w, vi, out_dir, EXT_PROBES, &e2) != 0)) {
				kf_volume_free(&hv);
				json_decref(o);
				json_decref(vols);
				json_decref(root);
				if (err)
					*err = e2;
				return -1;
			}
		}
		bad |= json_object_set_new(o, "variable_resolution", json_boolean(v->def.variable_resolution));
		if (known) { /* a variable-resolution volume not built yet has no layout to tell */
			bad |= json_object_set_new(o, "layout", json_integer(layout));
			bad |= json_object_set_new(o, "dims", json_pack("[i,i,i]", d[0], d[1], d[2]));
		}
		if (layout == 1)
			bad |= json_object_set_new(o, "indirection_dims", json_pack("[i,i,i]", ind[0], ind[1], ind[2]));
		if (keys && !fail) {
			char hex[65];
			kp_hash_hex(&keys[vi], hex);
			bad |= json_object_set_new(o, "key", json_string(hex));
			json_t *files = json_object();
			const char *exts[KP_OUTPUT_FILES];
			uint32_t ne = kp_output_exts(w, vi, exts);
			for (uint32_t e = 0; e < ne; e++) {
				char rel[2048];
				snprintf(rel, sizeof rel, "%s.%s", v->name, exts[e]);
				bad |= json_object_set_new(files, exts[e], json_string(rel));
			}
			bad |= json_object_set_new(o, "files", files);
			if (ne > KP_OUTPUT_FILES_UNIFORM && strcmp(exts[ne - 1], "probes.json") == 0) {
				/* its reflection probes, as its probes.json lists them */
				json_t *pr = NULL;
				kf_error e3 = {0};
				if (read_probes(w, vi, out_dir, &pr, &e3) != 0) {
					kf_volume_free(&hv);
					json_decref(o);
					json_decref(vols);
					json_decref(root);
					if (err)
						*err = e3;
					return -1;
				}
				bad |= json_object_set_new(o, "reflection_probes", pr);
			}
			if (have)
				bad |= engine_entries(o, w, vi, &hv);
		}
		kf_volume_free(&hv);
		bad |= json_array_append_new(vols, o);
	}
	bad |= json_object_set_new(root, "volumes", vols);
	bad |= runtime_lists(root, w, wi);
	bad |= fog_entries(root, w, wi);
	if (wad->sky_file >= 0)
		bad |= json_object_set_new(root, "sky", json_string("sky.json"));
	size_t len;
	char *text = dump_json(root, bad, JSON_REAL_PRECISION(17), &len);
	if (!text)
		return kf_nomem(err, "wad '%s': index.json", wad->name);
	char path[4096];
	snprintf(path, sizeof path, "%s/%s/index.json", out_dir, wad->name);
	int rc = kp_mkdirs_below(out_dir, path, err);
	if (rc == 0)
		rc = kf_write_atomic(path, text, len, err);
	free(text);
	if (rc != 0)
		return -1;
	if (wad->sky_file < 0) {
		/* a wad that lost its sky: the sky.json of an earlier build would still be read */
		snprintf(path, sizeof path, "%s/%s/sky.json", out_dir, wad->name);
		if (unlink(path) != 0 && errno != ENOENT)
			return kf_fail(err, KF_ERR_IO, "%s: cannot remove: %s", path, strerror(errno));
	}
	if (wad->sky_file >= 0) {
		kp_sky_sh sky;
		if (kp_sky_project_file(w->files[wad->sky_file].abs, &sky, err) != 0)
			return -1;
		snprintf(sky.source, sizeof sky.source, "%s", w->files[wad->sky_file].path);
		snprintf(path, sizeof path, "%s/%s/sky.json", out_dir, wad->name);
		if (kp_sky_sh_write(path, &sky, err) != 0)
			return -1;
	}
	return 0;
}
