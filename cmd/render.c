/* render.c - `kiln render`: a picture of the world lit as the game lights it with the baked GI
 * (pipeline/view/render.h, docs/debug.md). */
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <unistd.h>

#include "cmd/cmd.h"
#include "formats/alloc.h"
#include "formats/exr.h"
#include "formats/png.h"
#include "formats/sky.h"
#include "pipeline/bake/gather.h"
#include "pipeline/volume/output.h"
#include "pipeline/view/render.h"

static const char help[] =
	"usage: kiln render WAD... (--from X Y Z --at X Y Z [--up X Y Z] | --camera NODE)\n"
	"                   [--view lit|gi|skyvis|albedo|normal|resolution|volumes] [--fov DEG]\n"
	"                   [--size WxH] [--aa N] [--exposure EV] [--offset METRES] [--out DIR]\n"
	"                   [--threads N] -o SHOT.png|SHOT.exr\n"
	"\n"
	"Ray traces the world as the runtime draws it (every instance but bake_only ones; single-\n"
	"sided faces culled from behind) from a camera, and shades each visible point with the GI\n"
	"baked in OUT, sampled as the runtime samples it (docs/debug.md). Run kiln build first:\n"
	"kiln render reads the volumes OUT holds.\n"
	"\n"
	"  --from X Y Z --at X Y Z   the eye and the point looked at; --up X Y Z the up hint\n"
	"                            (default 0 1 0)\n"
	"  --camera NODE             a perspective glTF camera node of a wad's layer scenes (as the\n"
	"                            layers overlay it), with its yfov unless --fov: the node's\n"
	"                            name, or WAD:NODE_PATH when not unique\n"
	"  --view V                  what a pixel shows (default lit), a = albedo, e = emission,\n"
	"                            n = shading normal at the visible point:\n"
	"      lit          e + a/pi x (direct light of the runtime lights, shadowed, + the GI)\n"
	"      gi           the GI irradiance / pi: a white surface lit by the GI alone\n"
	"      skyvis       grey = the irradiance a white unit sky gives through the baked\n"
	"                   visibility, / pi (1 under an open sky, 0 where none reaches)\n"
	"      albedo       a;  normal: n x 0.5 + 0.5\n"
	"      resolution   the GI's sample spacing there as a colour, on a checkerboard of the\n"
	"                   sample cells: 1/8 m red, 1/4 orange, 1/2 yellow, 1 green, 2 cyan,\n"
	"                   4 blue, 8 m magenta; grey where no volume serves the point\n"
	"      volumes      a x (0.2 + 0.8 |n.v|) with every GI volume's box drawn over it in its\n"
	"                   colour (printed), half as bright where a surface hides it\n"
	"                   Rays that hit nothing see the sky (sky.json's L1 SH) in lit view,\n"
	"                   black in the others.\n"
	"  --fov DEG                 full vertical field of view (default 60)\n"
	"  --size WxH                pixels (default 640x360)\n"
	"  --aa N                    N x N rays a pixel on a regular grid, averaged (default 2)\n"
	"  --exposure EV|auto        PNG only: values x 2^EV before tone mapping; auto (the\n"
	"                            default for lit and gi; skyvis's is 0) takes the EV that\n"
	"                            brings the median luminance of the pixels not black to 0.18,\n"
	"                            or less where that clips more than 1% of them (then the 99th\n"
	"                            percentile to 1), and prints it\n"
	"  --offset METRES           the GI's normal offset (default 0.1, as docs/engine.md's)\n"
	"  --out DIR                 the baked output directory (default: out)\n"
	"  --threads N               cores to use (default: all); the picture does not depend on it\n"
	"  -o SHOT.png|SHOT.exr      the file, written atomically (nothing on an error). .exr:\n"
	"                            linear RGB floats as computed, no exposure. .png: 8-bit sRGB;\n"
	"                            lit, gi, skyvis: x 2^EV, clamped to [0, 1] (no curve), then\n"
	"                            the sRGB transfer function; albedo: the same without exposure;\n"
	"                            normal, resolution, volumes: the values x 255 as they are\n"
	"  --root DIR, --allow-outside-root, --max-instances N: as for kiln check\n"
	"\n"
	"Prints the image's size, view and what lit it. Exit 2 for a bad command line or an\n"
	"unknown camera, 3 invalid input, 4 when a volume the view needs has no output in OUT or\n"
	"SHOT cannot be written, 6 out of memory.\n";

typedef struct render_args {
	double from[3], at[3], up[3];
	bool has_from, has_at;
	const char *camera, *out, *dir;
	kp_view view;
	double fov, exposure, offset;
	int auto_exposure; /* -1 the view's default (auto for lit and gi), 0 no, 1 yes */
	bool has_fov;
	uint32_t width, height, aa, threads;
} render_args;

static int bad_value(const char *opt, const char *want, int argc, char **argv, int i)
{
	fprintf(stderr, "kiln render: %s needs %s%s%s\n", opt, want, i + 1 < argc ? ", not " : "",
		i + 1 < argc ? argv[i + 1] : "");
	return -1;
}

static bool num(const char *s, double *out)
{
	char *end = NULL;
	errno = 0;
	double v = strtod(s, &end);
	if (!end || end == s || *end || errno || !isfinite(v))
		return false;
	*out = v;
	return true;
}

static bool count(const char *s, uint32_t lo, uint32_t hi, uint32_t *out)
{
	char *end = NULL;
	errno = 0;
	unsigned long long v = strtoull(s, &end, 10);
	if (!end || end == s || *end || errno || s[0] == '-' || v < lo || v > hi)
		return false;
	*out = (uint32_t)v;
	return true;
}

static int parse_extra(void *user, int argc, char **argv, int i)
{
	render_args *a = user;
	const char *o = argv[i];
	bool has = i + 1 < argc;
	if (strcmp(o, "--from") == 0 || strcmp(o, "--at") == 0 || strcmp(o, "--up") == 0) {
		double *v = o[2] == 'f' ? a->from : o[2] == 'a' ? a->at : a->up;
		for (int k = 0; k < 3; k++)
			if (i + 1 + k >= argc || !num(argv[i + 1 + k], &v[k])) {
				fprintf(stderr, "kiln render: %s needs three finite numbers X Y Z\n", o);
				return -1;
			}
		if (o[2] == 'f')
			a->has_from = true;
		if (o[2] == 'a')
			a->has_at = true;
		return 4;
	}
	if (strcmp(o, "--camera") == 0 || strcmp(o, "-o") == 0 || strcmp(o, "--out") == 0) {
		if (!has)
			return bad_value(o, "a value", argc, argv, i);
		if (o[1] == 'o')
			a->out = argv[i + 1];
		else if (o[2] == 'c')
			a->camera = argv[i + 1];
		else
			a->dir = argv[i + 1];
		return 2;
	}
	if (strcmp(o, "--view") == 0) {
		for (int k = 0; has && k < KP_VIEW_COUNT; k++)
			if (strcmp(argv[i + 1], kp_view_names[k]) == 0) {
				a->view = (kp_view)k;
				return 2;
			}
		return bad_value(o, "lit, gi, skyvis, albedo, normal, resolution or volumes", argc, argv, i);
	}
	if (strcmp(o, "--fov") == 0) {
		if (!has || !num(argv[i + 1], &a->fov) || !(a->fov > 0 && a->fov < 180))
			return bad_value(o, "degrees between 0 and 180", argc, argv, i);
		a->has_fov = true;
		return 2;
	}
	if (strcmp(o, "--exposure") == 0) {
		if (has && strcmp(argv[i + 1], "auto") == 0) {
			a->auto_exposure = 1;
			return 2;
		}
		if (!has || !num(argv[i + 1], &a->exposure) || fabs(a->exposure) > 64)
			return bad_value(o, "auto or stops between -64 and 64", argc, argv, i);
		a->auto_exposure = 0;
		return 2;
	}
	if (strcmp(o, "--offset") == 0) {
		if (!has || !num(argv[i + 1], &a->offset) || a->offset < 0)
			return bad_value(o, "metres, 0 or more", argc, argv, i);
		return 2;
	}
	if (strcmp(o, "--aa") == 0) {
		if (!has || !count(argv[i + 1], 1, 16, &a->aa))
			return bad_value(o, "a count from 1 to 16", argc, argv, i);
		return 2;
	}
	if (strcmp(o, "--threads") == 0) {
		if (!has || !count(argv[i + 1], 1, 4096, &a->threads))
			return bad_value(o, "a positive count", argc, argv, i);
		return 2;
	}
	if (strcmp(o, "--size") == 0) {
		char *x = has ? strchr(argv[i + 1], 'x') : NULL;
		bool ok = x != NULL;
		if (ok) {
			char wbuf[32];
			size_t n = (size_t)(x - argv[i + 1]);
			ok = n < sizeof wbuf;
			if (ok) {
				memcpy(wbuf, argv[i + 1], n);
				wbuf[n] = 0;
				ok = count(wbuf, 1, 16384, &a->width) && count(x + 1, 1, 16384, &a->height);
			}
		}
		if (!ok)
			return bad_value(o, "WxH, each 1 to 16384", argc, argv, i);
		return 2;
	}
	return 0;
}

static bool ends_with_ci(const char *s, const char *suf)
{
	size_t n = strlen(s), m = strlen(suf);
	return n > m && strcasecmp(s + n - m, suf) == 0;
}

static uint8_t srgb8(double v)
{
	v = v < 0 ? 0 : v > 1 ? 1 : v;
	double e = v <= 0.0031308 ? 12.92 * v : 1.055 * pow(v, 1 / 2.4) - 0.055;
	return (uint8_t)lrint(e * 255);
}

static uint8_t raw8(double v)
{
	v = v < 0 ? 0 : v > 1 ? 1 : v;
	return (uint8_t)lrint(v * 255);
}

/* --exposure auto: the stops that bring the median luminance (Rec. 709) of the pixels that are
 * not black to 0.18, middle grey, or fewer where that would clip more than 1% of them (then the
 * 99th percentile to 1: a sunlit ground under a dim sky stays readable); 0 when every pixel is
 * black. -1 when out of memory. */
static int auto_ev(const float *rgb, size_t pixels, double *ev)
{
	float *l = kf_mallocarray(pixels + 1, sizeof *l);
	if (!l)
		return -1;
	size_t n = 0;
	for (size_t i = 0; i < pixels; i++) {
		float y = 0.2126f * rgb[i * 3] + 0.7152f * rgb[i * 3 + 1] + 0.0722f * rgb[i * 3 + 2];
		if (y > 0)
			l[n++] = y;
	}
	*ev = 0;
	if (n) {
		qsort(l, n, sizeof *l, kc_cmp_float);
		double med = n % 2 ? l[n / 2] : 0.5 * ((double)l[n / 2 - 1] + l[n / 2]);
		double p99 = l[(n * 99 + 99) / 100 - 1]; /* nearest rank */
		*ev = fmin(log2(0.18 / med), log2(1 / p99));
	}
	free(l);
	return 0;
}

int kc_write_picture(const char *path, uint32_t w, uint32_t h, const float *rgb, kp_view view,
	bool ev_auto, double ev, double *ev_used, kf_error *err)
{
	*ev_used = 0;
	if (ends_with_ci(path, ".exr")) {
		static const char *const ch[3] = { "R", "G", "B" };
		kf_exr_write_options eo = { .zip = true };
		return kf_exr_write(path, w, h, ch, 3, rgb, &eo, err) ? -1 : 0;
	}
	uint8_t *png = kf_mallocarray((size_t)w * h, 3);
	if (!png)
		return 1;
	bool tone = view == KP_VIEW_LIT || view == KP_VIEW_GI || view == KP_VIEW_SKYVIS;
	bool srgb = tone || view == KP_VIEW_ALBEDO;
	if (tone && ev_auto && auto_ev(rgb, (size_t)w * h, &ev) != 0) {
		free(png);
		return 1;
	}
	if (tone)
		*ev_used = ev;
	double scale = tone ? exp2(ev) : 1;
	for (size_t i = 0; i < (size_t)w * h * 3; i++)
		png[i] = srgb ? srgb8(rgb[i] * scale) : raw8(rgb[i]);
	int rc = kf_png_write_rgb8(path, w, h, png, err);
	free(png);
	return rc ? -1 : 0;
}

static void progress(void *user, uint32_t done, uint32_t rows)
{
	(void)user;
	fprintf(stderr, "\rkiln render: %3u%%", (unsigned)(100ull * done / rows));
	if (done == rows)
		fputc('\n', stderr);
}

/* A camera node of a wad's layers, as the layers overlay it (a later layer's node of the same
 * path overrides the transform; manifests/README.md): its wad, node path and name, the camera
 * of the last layer that gives the node one */
typedef struct cam_node {
	uint32_t wad;
	const char *path, *name;
	const kf_camera *cam;
} cam_node;

/* The layer files of wad wi in the manifest's order */
static uint32_t wad_layers(const kp_world *w, uint32_t wi, uint32_t *out, uint32_t cap)
{
	uint32_t n = 0;
	for (uint32_t e = 0; e < w->edge_count; e++)
		if (w->edges[e].kind == KP_EDGE_LAYER && w->edges[e].from == w->wads[wi].file &&
			w->files[w->edges[e].to].scene) {
			if (n < cap)
				out[n] = w->edges[e].to;
			n++;
		}
	return n;
}

/* The local transform of node path `path` as wad wi's layers leave it (the last layer holding
 * the path); false when none holds it */
static bool layered_local(const kp_world *w, const uint32_t *layers, uint32_t nl, const char *path,
	size_t len, kf_mat4 *out)
{
	bool found = false;
	for (uint32_t l = 0; l < nl; l++) {
		const kf_scene *sc = w->files[layers[l]].scene;
		for (uint32_t i = 0; i < sc->node_count; i++)
			if (strlen(sc->nodes[i].path) == len && strncmp(sc->nodes[i].path, path, len) == 0) {
				*out = sc->nodes[i].local;
				found = true;
			}
	}
	return found;
}

/* Every camera node of the wads' layers (cameras in prefabs are not listed: a refnode's
 * transform would place them). n, or UINT32_MAX out of memory; *out malloc'd. */
static uint32_t camera_nodes(const kp_world *w, cam_node **out)
{
	*out = NULL;
	uint32_t n = 0;
	for (uint32_t wi = 0; wi < w->wad_count; wi++) {
		uint32_t nl = wad_layers(w, wi, NULL, 0);
		uint32_t *layers = kf_mallocarray((size_t)nl + 1, sizeof *layers);
		if (!layers) {
			free(*out);
			return UINT32_MAX;
		}
		wad_layers(w, wi, layers, nl);
		for (uint32_t l = 0; l < nl; l++) {
			const kf_scene *sc = w->files[layers[l]].scene;
			for (uint32_t i = 0; i < sc->node_count; i++) {
				const kf_node *nd = &sc->nodes[i];
				if (nd->camera < 0)
					continue;
				uint32_t k = 0;
				while (k < n && !((*out)[k].wad == wi && strcmp((*out)[k].path, nd->path) == 0))
					k++;
				if (k == n) {
					cam_node *g = kf_reallocarray(*out, (size_t)n + 1, sizeof *g);
					if (!g) {
						free(layers);
						free(*out);
						*out = NULL;
						return UINT32_MAX;
					}
					*out = g;
					n++;
				}
				(*out)[k] = (cam_node){ wi, nd->path, nd->name, &sc->cameras[nd->camera] };
			}
		}
		free(layers);
	}
	return n;
}

/* The camera node named name (its node name, or WAD:NODE_PATH), into *cam and *yfov; an exit
 * code on failure */
static int find_camera(const kp_world *w, const char *name, kp_camera *cam, double *yfov)
{
	cam_node *all;
	uint32_t n = camera_nodes(w, &all);
	if (n == UINT32_MAX)
		return kc_nomem("the camera nodes");
	int64_t hit = -1;
	bool twice = false;
	char id[4200];
	for (uint32_t i = 0; i < n; i++) {
		snprintf(id, sizeof id, "%s:%s", w->wads[all[i].wad].name, all[i].path);
		if (strcmp(id, name) == 0) {
			hit = i;
			twice = false;
			break;
		}
		if (strcmp(all[i].name, name) == 0) {
			twice = twice || hit >= 0;
			hit = i;
		}
	}
	if (hit < 0 || twice) {
		fprintf(stderr, "kiln: error: camera '%s': %s (camera nodes of the wads' layers:", name,
			twice ? "more than one camera node has this name: name it WAD:NODE_PATH" : "no such camera node");
		for (uint32_t i = 0; i < n; i++)
			fprintf(stderr, "%s %s:%s", i ? "," : "", w->wads[all[i].wad].name, all[i].path);
		fprintf(stderr, "%s)\n", n ? "" : " none");
		free(all);
		return KC_EXIT_USAGE;
	}
	cam_node c = all[hit];
	free(all);
	snprintf(id, sizeof id, "%s:%s", w->wads[c.wad].name, c.path);
	if (!c.cam->perspective) {
		fprintf(stderr, "kiln: error: camera '%s' (%s) is orthographic: kiln render draws "
			"perspective cameras\n", id, c.cam->name);
		return KC_EXIT_INVALID;
	}
	/* the node's world transform: its path's prefixes, each as the layers leave it */
	uint32_t nl = wad_layers(w, c.wad, NULL, 0);
	uint32_t *layers = kf_mallocarray((size_t)nl + 1, sizeof *layers);
	if (!layers)
		return kc_nomem("the camera's layers");
	wad_layers(w, c.wad, layers, nl);
	kf_mat4 m = kf_mat4_identity();
	for (size_t len = 1; len <= strlen(c.path); len++)
		if (c.path[len] == '/' || c.path[len] == 0) {
			kf_mat4 local;
			if (layered_local(w, layers, nl, c.path, len, &local))
				m = kf_mat4_mul(&m, &local);
		}
	free(layers);
	if (!kp_camera_from_matrix(cam, &m)) {
		fprintf(stderr, "kiln: error: camera '%s': its world transform is singular\n", id);
		return KC_EXIT_INVALID;
	}
	*yfov = c.cam->yfov;
	return 0;
}

/* The GI volumes and skies OUT holds for w: every volume's .kvol (a view that needs the GI
 * cannot do without one), each with its wad's sky.json when there is one */
static int load_gi(const kp_world *w, const char *dir, kf_sampler *s, kp_sky_rgb **skies)
{
	memset(s, 0, sizeof *s);
	*skies = kf_calloc((size_t)w->volume_count + 1, sizeof **skies);
	if (!*skies)
		return kc_nomem("the volumes' skies");
	kf_error err = {0};
	for (uint32_t v = 0; v < w->volume_count; v++) {
		char path[4200], id[600];
		kp_output_path(w, v, dir, "kvol", path, sizeof path);
		kc_volume_id(w, v, id, sizeof id);
		kf_volume vol;
		if (kf_volume_load(path, &vol, &err) != 0) {
			if (err.id == KF_ERR_IO && access(path, F_OK) != 0) {
				fprintf(stderr, "kiln: error: volume '%s' has no baked output in %s (%s): kiln build "
					"bakes it\n", id, dir, path);
				kf_volume_free(&vol);
				return KC_EXIT_IO;
			}
			kf_volume_free(&vol);
			return kc_report(&err);
		}
		if (kf_sampler_add(s, &vol, &err) != 0) {
			kf_volume_free(&vol);
			return kc_report(&err);
		}
		char sp[4200];
		snprintf(sp, sizeof sp, "%s/%s/sky.json", dir, w->wads[w->volumes[v].wad].name);
		if (access(sp, F_OK) == 0) {
			kp_sky_sh sky;
			if (kp_sky_sh_read(sp, &sky, &err) != 0)
				return kc_report(&err);
			(*skies)[v].set = true;
			memcpy((*skies)[v].sh, sky.sh, sizeof sky.sh);
		}
	}
	return 0;
}

int kc_cmd_render(int argc, char **argv)
{
	render_args a = { .up = { 0, 1, 0 }, .fov = 60, .offset = 0.1, .width = 640, .height = 360,
		.aa = 2, .dir = "out", .view = KP_VIEW_LIT, .auto_exposure = -1 };
	kc_world_args wa = {0};
	int rc = kc_parse_world_args(argc, argv, 1, "render", help, &wa, parse_extra, &a);
	if (rc == 0 && !a.out) {
		fprintf(stderr, "kiln render: name the picture with -o SHOT.png or -o SHOT.exr (kiln render --help)\n");
		rc = KC_EXIT_USAGE;
	}
	if (rc == 0 && !ends_with_ci(a.out, ".png") && !ends_with_ci(a.out, ".exr")) {
		fprintf(stderr, "kiln render: -o %s: the picture is a .png or an .exr\n", a.out);
		rc = KC_EXIT_USAGE;
	}
	if (rc == 0 && !a.camera && !(a.has_from && a.has_at)) {
		fprintf(stderr, "kiln render: give the view: --from X Y Z --at X Y Z, or --camera NODE\n");
		rc = KC_EXIT_USAGE;
	}
	if (rc == 0 && a.camera && (a.has_from || a.has_at)) {
		fprintf(stderr, "kiln render: --camera and --from/--at both give the view: choose one\n");
		rc = KC_EXIT_USAGE;
	}
	kp_camera cam = {0};
	if (rc == 0 && !a.camera && !kp_camera_look(&cam, a.from, a.at, a.up)) {
		fprintf(stderr, "kiln render: --from %g %g %g --at %g %g %g: %s\n", a.from[0], a.from[1],
			a.from[2], a.at[0], a.at[1], a.at[2], a.from[0] == a.at[0] && a.from[1] == a.at[1] &&
			a.from[2] == a.at[2] ? "the eye and the point looked at are one point" :
			"the view is parallel to --up (give another --up)");
		rc = KC_EXIT_USAGE;
	}
	if (rc != 0) {
		free(wa.wads);
		return rc < 0 ? KC_EXIT_OK : rc;
	}
	kp_world w;
	rc = kc_load_world(&wa, &w);
	free(wa.wads);
	if (rc != 0)
		return rc;
	double yfov = a.fov * M_PI / 180;
	if (a.camera) {
		double cam_yfov = yfov;
		rc = find_camera(&w, a.camera, &cam, &cam_yfov);
		if (rc != 0) {
			kp_world_free(&w);
			return rc;
		}
		if (!a.has_fov)
			yfov = cam_yfov;
	}
	cam.yfov = yfov;
	cam.width = a.width;
	cam.height = a.height;

	kf_error err = {0};
	kp_bake_scene scene;
	kp_bvh bvh = {0};
	kf_sampler gi = {0};
	kp_sky_rgb *skies = NULL, background = {0};
	kp_bake_light *lights = NULL;
	kf_mat4 *boxes = NULL;
	float *rgb = NULL;
	uint32_t nl = 0;
	rc = kp_gather_world(&w, KP_INST_BAKE_ONLY, &scene, &err);
	if (rc != 0) {
		rc = kc_report(&err);
		kp_world_free(&w);
		return rc;
	}
	bool need_gi = a.view == KP_VIEW_LIT || a.view == KP_VIEW_GI || a.view == KP_VIEW_SKYVIS ||
		a.view == KP_VIEW_RESOLUTION;
	if (need_gi && (rc = load_gi(&w, a.dir, &gi, &skies)) != 0)
		goto done;
	if (kp_bvh_build(scene.tris, scene.tri_count, &bvh, &err) != 0 ||
		kp_bvh_set_cutouts(&bvh, &scene, &err) != 0) {
		rc = kc_report(&err);
		goto done;
	}
	lights = kf_mallocarray((size_t)w.light_count + 1, sizeof *lights);
	boxes = kf_mallocarray((size_t)w.volume_count + 1, sizeof *boxes);
	rgb = kf_mallocarray((size_t)a.width * a.height, 3 * sizeof *rgb);
	if (!lights || !boxes || !rgb) {
		rc = kc_nomem("the picture");
		goto done;
	}
	for (uint32_t i = 0; i < w.light_count; i++)
		if (!(w.lights[i].flags & KP_INST_BAKE_ONLY))
			kp_bake_light_of(&w, &w.lights[i], NAN, &lights[nl++]);
	for (uint32_t v = 0; v < w.volume_count; v++)
		boxes[v] = w.volumes[v].def.transform;
	if (need_gi) {
		/* the background: the sky of the volume around the eye, else the first wad's that has one */
		int32_t ev = kf_sampler_pick(&gi, kf_v3(cam.eye[0], cam.eye[1], cam.eye[2]));
		if (ev >= 0 && skies[ev].set)
			background = skies[ev];
		for (uint32_t v = 0; !background.set && v < w.volume_count; v++)
			if (skies[v].set)
				background = skies[v];
	}
	kp_render_input in = { .scene = &scene, .bvh = &bvh, .lights = lights, .light_count = nl,
		.gi = &gi, .volume_sky = skies, .background = &background, .normal_offset = a.offset,
		.aa = a.aa, .threads = a.threads, .boxes = boxes, .box_count = w.volume_count,
		.progress = isatty(2) ? progress : NULL };
	if (kp_render(&in, &cam, a.view, rgb, &err) != 0) {
		rc = kc_report(&err);
		goto done;
	}
	double ev_used = 0;
	bool ev_auto = a.auto_exposure == 1 || (a.auto_exposure < 0 && a.view != KP_VIEW_SKYVIS);
	rc = kc_write_picture(a.out, a.width, a.height, rgb, a.view, ev_auto, a.exposure, &ev_used, &err);
	if (rc == 1) {
		rc = kc_nomem("the picture");
		goto done;
	}
	if (rc != 0) {
		rc = kc_report(&err);
		goto done;
	}
	if (ev_auto && ends_with_ci(a.out, ".png") && (a.view == KP_VIEW_LIT || a.view == KP_VIEW_GI ||
			a.view == KP_VIEW_SKYVIS))
		printf("exposure: auto, %.3f EV\n", ev_used);
	printf("render: %ux%u, view %s, %u x %u rays a pixel, %u triangles, %u runtime lights, %u GI "
		"volumes%s: %s\n", a.width, a.height, kp_view_names[a.view], a.aa, a.aa, scene.tri_count, nl,
		gi.volume_count, background.set ? ", sky" : "", a.out);
	if (a.view == KP_VIEW_VOLUMES)
		for (uint32_t v = 0; v < w.volume_count; v++) {
			float c[3];
			char id[600];
			kp_view_volume_rgb(v, c);
			kc_volume_id(&w, v, id, sizeof id);
			printf("  %s: colour %u %u %u\n", id, raw8(c[0]), raw8(c[1]), raw8(c[2]));
		}
done:
	free(rgb);
	free(boxes);
	free(lights);
	free(skies);
	kf_sampler_free(&gi);
	kp_bvh_free(&bvh);
	kp_bake_scene_free(&scene);
	kp_world_free(&w);
	return rc;
}
