/* test_bake_flags.c - what the authoring flags do to baked light, through the path users take:
 * glTF scenes and a wad manifest written to a temporary directory, kp_world_load, the
 * incremental build (kp_build_run, CPU baker) into OUT, and the .kvol files read back with the
 * runtime sampler (formats/sampler.h), as `kiln sample` does.
 *
 * Every flag is authored the way an artist does it: as glTF node extras ({"kiln": {...}}) and,
 * for some, on a manifest refnode. Each bake is compared with an oracle by construction, the
 * bake of the same scene with the object physically absent (or present without the flag), and
 * where the scene allows a closed form, with an analytic answer:
 *
 *  - exclude_from_bake: a door in a doorway between a lamp-lit floor patch and a volume. The
 *    door excluded (its node's extras, a parent node's extras, its refnode) bakes as the scene
 *    without the door node; the door present (a node, or a refnode without the flag) makes the
 *    volume see only its back (black): under 5% of the open doorway's light. bake_only on the
 *    door: it takes part (equals the door present).
 *  - exclude_categories / do_not_bake / bake_only on a light: a ground plane lit by lamp A
 *    (colour G+B) and lamp B (colour R only, so B's light is the red channel alone). Volume
 *    "ex" excludes ["fx"], volume "inc" excludes nothing. B in category "fx" (extras, refnode)
 *    adds nothing to "ex" (equals the scene without B, red exactly 0) and adds to "inc" (equals
 *    B as a plain light); do_not_bake B (extras, refnode) equals the scene without B in both
 *    volumes; bake_only B equals B as a plain light. One plane can see nothing but the lights,
 *    so its light at a volume is exactly one bounce: the plain bake's SH are also compared with
 *    a quadrature of  sh_c = integral over the plane of (albedo / pi) E(x) Y_c(w) dw.
 *  - two_sided (extras, refnode) and glTF's material doubleSided: a 2 x 2 m leaf (plane y = 0,
 *    front +Y) lit from above by a green lamp and from below by a red lamp, a volume above and
 *    one below. One-sided: the back is black, so the volume below gets nothing (< 1% of the
 *    two-sided closed form) and the front is unchanged by the flag; two-sided: below gets the red lamp's bounce off the back face as the
 *    quadrature says (aE/pi radiance), above the green lamp's, and no light crosses the leaf.
 *  - do_not_bake on a mesh: manifests/README.md documents it for lights only ("the prefab's
 *    lights are left out of the bake"); nothing reads KP_INST_DO_NOT_BAKE on instances
 *    (pipeline/bake/gather.c only skips KP_INST_EXCLUDED). The test prints which way it bakes
 *    as a KNOWN note, without failing.
 *
 * Tolerances: two bakes of the same triangles, lights and settings are deterministic (bake.h:
 * the same inputs give the same bytes), so "equals the scene without it" is held to 1e-4 of
 * the reference's largest RGB coefficient (and of its A, the sky visibility, where geometry
 * changes): room for a different summation order, while every flag read the other way moves
 * the value by 50-100% of that scale (each pair of references is checked to differ by at least
 * half of it, printed as "differ by"). Against the quadrature, 2.5% on the band-0 and 4% on
 * the band-1 Y coefficient of each lit channel: what is left is the final gather's finite
 * direction set (docs/baker.md: 2-3% against the path tracer at production settings; measured
 * here at most 0.74% / 0.92% with 1024 gather directions and 0.2 m surfels, 1.5% / 1.5% with
 * KILN_ASAN's 256 and 0.4 m). Under AddressSanitizer (KILN_ASAN) the same scenes and
 * assertions run with those fewer directions and coarser surfels, and a coarser quadrature. */
#include <errno.h>
#include <ftw.h>
#include <stdbool.h>
#include <stdint.h>
#include <sys/stat.h>
#include <time.h>

#include "test.h"
#include "world_fixture.h"

#include "formats/sampler.h"
#include "pipeline/build/build.h"
#include "pipeline/world/world.h"

static bool g_asan;
static char g_root[64];
static double g_bake_seconds;
static int g_bakes;

/* ---- glTF fixtures: meshes made of quads ---- */

typedef struct fq { double c[3], e1[3], e2[3]; } fq; /* corner, edges; front along e1 x e2 */
typedef struct fmesh { const char *name; const fq *q; int n; int material; } fmesh;

static void b64(const uint8_t *in, size_t n, char *out) { fx_b64(in, n, out); }

/* Writes dir/rel: the meshes (each a primitive of 2 n triangles with flat normals, material
 * index or -1), "materials" (array contents or NULL), KHR_lights_punctual lights (array
 * contents or NULL), "nodes" (array contents) and the scene's root nodes (array contents). */
static void write_gltf(const char *dir, const char *rel, const fmesh *m, int nm,
	const char *materials, const char *lights, const char *nodes, const char *roots)
{
	size_t verts = 0;
	for (int i = 0; i < nm; i++)
		verts += 6 * (size_t)m[i].n;
	size_t bytes = verts * 6 * sizeof(float);
	float *buf = malloc(bytes ? bytes : 1);
	char *enc = malloc(4 * (bytes / 3 + 1) + 1);
	REQUIRE(buf && enc);
	char *json = NULL;
	size_t len = 0;
	FILE *f = open_memstream(&json, &len);
	REQUIRE(f);
	fprintf(f, "{\"asset\": {\"version\": \"2.0\"},\n");
	if (lights)
		fprintf(f, " \"extensionsUsed\": [\"KHR_lights_punctual\"],\n"
			" \"extensions\": {\"KHR_lights_punctual\": {\"lights\": [%s]}},\n", lights);
	if (materials)
		fprintf(f, " \"materials\": [%s],\n", materials);
	if (nm > 0) {
		size_t off = 0;
		char *views = NULL, *accs = NULL, *meshes = NULL;
		size_t vl, al, ml;
		FILE *fv = open_memstream(&views, &vl), *fa = open_memstream(&accs, &al),
			*fm = open_memstream(&meshes, &ml);
		REQUIRE(fv && fa && fm);
		for (int i = 0; i < nm; i++) {
			size_t nv = 6 * (size_t)m[i].n;
			float *pos = buf + off / sizeof(float), *nrm = pos + nv * 3;
			double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
			for (int q = 0; q < m[i].n; q++) {
				const fq *Q = &m[i].q[q];
				double n[3] = {Q->e1[1] * Q->e2[2] - Q->e1[2] * Q->e2[1],
					Q->e1[2] * Q->e2[0] - Q->e1[0] * Q->e2[2],
					Q->e1[0] * Q->e2[1] - Q->e1[1] * Q->e2[0]};
				double nl = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
				/* (c, c+e1, c+e1+e2), (c, c+e1+e2, c+e2): counter-clockwise about e1 x e2 */
				static const int ka[6] = {0, 1, 1, 0, 1, 0}, kb[6] = {0, 0, 1, 0, 1, 1};
				for (int v = 0; v < 6; v++)
					for (int k = 0; k < 3; k++) {
						double p = Q->c[k] + ka[v] * Q->e1[k] + kb[v] * Q->e2[k];
						pos[(q * 6 + v) * 3 + k] = (float)p;
						nrm[(q * 6 + v) * 3 + k] = (float)(n[k] / nl);
						lo[k] = fmin(lo[k], (float)p);
						hi[k] = fmax(hi[k], (float)p);
					}
			}
			fprintf(fv, "%s{\"buffer\": 0, \"byteOffset\": %zu, \"byteLength\": %zu},\n"
				"  {\"buffer\": 0, \"byteOffset\": %zu, \"byteLength\": %zu}", i ? ",\n  " : "",
				off, nv * 12, off + nv * 12, nv * 12);
			fprintf(fa, "%s{\"bufferView\": %d, \"componentType\": 5126, \"count\": %zu, "
				"\"type\": \"VEC3\", \"min\": [%.9g, %.9g, %.9g], \"max\": [%.9g, %.9g, %.9g]},\n"
				"  {\"bufferView\": %d, \"componentType\": 5126, \"count\": %zu, \"type\": \"VEC3\"}",
				i ? ",\n  " : "", 2 * i, nv, lo[0], lo[1], lo[2], hi[0], hi[1], hi[2], 2 * i + 1, nv);
			fprintf(fm, "%s{\"name\": \"%s\", \"primitives\": [{\"attributes\": "
				"{\"POSITION\": %d, \"NORMAL\": %d}", i ? ",\n  " : "", m[i].name, 2 * i, 2 * i + 1);
			if (m[i].material >= 0)
				fprintf(fm, ", \"material\": %d", m[i].material);
			fprintf(fm, "}]}");
			off += nv * 24;
		}
		fclose(fv);
		fclose(fa);
		fclose(fm);
		b64((const uint8_t *)buf, bytes, enc);
		fprintf(f, " \"buffers\": [{\"byteLength\": %zu, \"uri\": "
			"\"data:application/octet-stream;base64,%s\"}],\n", bytes, enc);
		fprintf(f, " \"bufferViews\": [%s],\n \"accessors\": [%s],\n \"meshes\": [%s],\n",
			views, accs, meshes);
		free(views);
		free(accs);
		free(meshes);
	}
	fprintf(f, " \"nodes\": [%s],\n \"scenes\": [{\"nodes\": [%s]}], \"scene\": 0}\n", nodes, roots);
	fclose(f);
	fx_write(dir, rel, "%s", json);
	free(json);
	free(buf);
	free(enc);
}

/* ---- bake a world and read its volumes back ---- */

typedef struct events { int failed; char msg[2048]; } events;

static void on_event(void *user, const kp_build_event *ev)
{
	events *e = user;
	if (ev->kind == KP_BUILD_FAILED) {
		e->failed++;
		snprintf(e->msg, sizeof e->msg, "%.200s: %.1800s", ev->id, ev->err ? ev->err->msg : "?");
	}
}

enum { MAX_VOLS = 4 };

typedef struct world_result {
	float sh[MAX_VOLS][16]; /* [volume][coefficient * 4 + channel], channels R G B A */
	bool warned_do_not_bake; /* the world loaded with a warning about do_not_bake on a mesh */
} world_result;

/* Bakes dir/w.wad.json (wad "w") into dir/out and samples the volume names[i] at pts[i] (its
 * single voxel's centre) through the runtime sampler. */
static world_result bake(const char *dir, int nv, const char *const *names, const double (*pts)[3])
{
	world_result r;
	memset(&r, 0, sizeof r);
	char wad[512], out[512];
	snprintf(wad, sizeof wad, "%s/w.wad.json", dir);
	snprintf(out, sizeof out, "%s/out", dir);
	const char *m[1] = {wad};
	kp_world_options wopt = {.root = dir};
	kp_world w;
	kf_error err = {0};
	if (kp_world_load(m, 1, &wopt, &w, &err) != 0) {
		CHECKF(false, "%s: load: %s", dir, err.msg);
		return r;
	}
	for (uint32_t i = 0; i < w.warning_count; i++)
		if (strstr(w.warnings[i], "do_not_bake leaves lights out of the bake") &&
			strstr(w.warnings[i], "node 'door'"))
			r.warned_do_not_bake = true;
	events ev = {0};
	kp_build_options opt = {
		.out_dir = out, .jobs = 1, .keep_going = true, .no_cache = true,
		.wads = (const char *const *)m, .wad_count = 1, .event = on_event, .user = &ev,
	};
	kp_build_result res = {0};
	struct timespec t0, t1;
	clock_gettime(CLOCK_MONOTONIC, &t0);
	int rc = kp_build_run(&w, &opt, &res, &err);
	clock_gettime(CLOCK_MONOTONIC, &t1);
	g_bake_seconds += (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
	g_bakes += (int)res.baked;
	CHECKF(rc == 0 && res.baked == (uint32_t)nv, "%s: build rc %d, %u baked of %d: %s %s", dir,
		rc, res.baked, nv, err.msg, ev.msg);
	kp_world_free(&w);
	for (int i = 0; i < nv; i++) {
		char p[600];
		snprintf(p, sizeof p, "%s/w/%s.kvol", out, names[i]);
		const char *paths[1] = {p};
		kf_sampler s;
		if (kf_sampler_load(&s, paths, 1, &err) != 0) {
			CHECKF(false, "%s: %s", p, err.msg);
			continue;
		}
		kf_gi_sample g;
		int32_t vi = kf_sampler_sample(&s, kf_v3(pts[i][0], pts[i][1], pts[i][2]), kf_v3(0, 1, 0),
			0.0, NULL, &g);
		CHECKF(vi == 0, "%s: no volume at the sample point", p);
		memcpy(r.sh[i], g.sh, sizeof g.sh);
		kf_sampler_free(&s);
	}
	return r;
}

/* The bake settings every world shares (wad level), and a one-voxel volume's JSON. */
static const char *bake_json(double margin)
{
	static char b[256];
	snprintf(b, sizeof b, "{\"rays\": %d, \"final_gather_rays\": %d, \"surfel_spacing\": %g, "
		"\"bounces\": 2, \"margin\": %g}", g_asan ? 16 : 32, g_asan ? 256 : 1024,
		g_asan ? 0.4 : 0.2, margin);
	return b;
}

static void volume_json(char *o, size_t n, const char *name, const double p[3], const char *bake)
{
	snprintf(o, n, "{\"name\": \"%s\", \"translation\": [%g, %g, %g], \"scale\": [0.25, 0.25, 0.25],"
		" \"voxel_size\": 1.0, \"compression\": false, \"band0_float32\": true%s%s}",
		name, p[0], p[1], p[2], bake ? ", \"bake\": " : "", bake ? bake : "");
}

static char *world_dir(const char *name)
{
	static char b[8][256];
	static int slot;
	char *d = b[slot++ & 7];
	snprintf(d, 256, "%s/%s", g_root, name);
	mkdir(d, 0777);
	return d;
}

/* ---- comparisons ---- */

/* Largest |a - b| over the coefficients of channels [c0, c1) */
static double maxdiff(const float *a, const float *b, int c0, int c1)
{
	double m = 0;
	for (int c = 0; c < 4; c++)
		for (int ch = c0; ch < c1; ch++)
			m = fmax(m, fabs((double)a[c * 4 + ch] - b[c * 4 + ch]));
	return m;
}

static double maxabs(const float *a, int c0, int c1)
{
	double m = 0;
	for (int c = 0; c < 4; c++)
		for (int ch = c0; ch < c1; ch++)
			m = fmax(m, fabs((double)a[c * 4 + ch]));
	return m;
}

#define EQ_REL 1e-4

/* a equals ref within EQ_REL of the scales: RGB's (channels 0..2) and A's (channel 3, where
 * a_scale > 0; the sky visibility, which only geometry changes) */
static bool same(const char *what, const float *a, const float *ref, double rgb_scale,
	double a_scale)
{
	double d = maxdiff(a, ref, 0, 3), da = a_scale > 0 ? maxdiff(a, ref, 3, 4) : 0;
	bool ok = d <= EQ_REL * rgb_scale && da <= EQ_REL * a_scale;
	printf("  %-58s max |diff| RGB %.3g (tol %.3g)", what, d, EQ_REL * rgb_scale);
	if (a_scale > 0)
		printf(", A %.3g (tol %.3g)", da, EQ_REL * a_scale);
	printf("%s\n", ok ? "" : "  <-- FAILS");
	return ok;
}

/* The two references an equality chooses between differ by far more than its tolerance, so
 * reading the flag the other way fails that equality. */
static void distinct(const char *what, const float *a, const float *b, double rgb_scale)
{
	double d = maxdiff(a, b, 0, 3);
	CHECKF(d >= 0.5 * rgb_scale, "%s: the references differ by only %.3g (RGB scale %.3g)",
		what, d, rgb_scale);
	printf("  %-58s differ by %.3g RGB (%.0fx the tolerance)\n", what, d, d / (EQ_REL * rgb_scale));
}

static void print_sh(const char *what, const float *sh)
{
	printf("  %-20s sh0 %.5f %.5f %.5f %.5f | sh1(y) %.5f %.5f %.5f | A0 %.5f\n", what, sh[0],
		sh[1], sh[2], sh[3], sh[4], sh[5], sh[6], sh[3]);
}

/* ---- closed form: one bounce off an axis-aligned rectangle in the plane y = y0 ---- */

typedef struct lamp { double p[3], color[3], intensity, range; } lamp;

/* SH (bake.h's definition, w the direction light comes from) at p of the light the rectangle
 * x in [x0, x1], z in [z0, z1] of albedo a reflects from its face `side` (+1: the +Y face, -1:
 * the -Y face) when lit by the point lamps on that side (E = I cos / d^2 x glTF's range window,
 * nothing in the way), by the midpoint rule on an N x N grid. out[c][ch], ch RGB. */
static void plane_sh(const double p[3], double y0, double x0, double x1, double z0, double z1,
	int side, double a, const lamp *L, int nl, double out[4][3])
{
	memset(out, 0, sizeof(double[4][3]));
	double h = (p[1] - y0) * side; /* the point's height over the face */
	if (!(h > 0))
		return;
	const int N = g_asan ? 200 : 500;
	double dx = (x1 - x0) / N, dz = (z1 - z0) / N;
	for (int i = 0; i < N; i++)
		for (int k = 0; k < N; k++) {
			double x[3] = {x0 + (i + 0.5) * dx, y0, z0 + (k + 0.5) * dz};
			double E[3] = {0, 0, 0};
			for (int l = 0; l < nl; l++) {
				double v[3] = {L[l].p[0] - x[0], L[l].p[1] - x[1], L[l].p[2] - x[2]};
				double d = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
				double cs = v[1] * side / d;
				if (!(cs > 0))
					continue;
				double win = 1;
				if (L[l].range > 0) {
					double t = d / L[l].range;
					win = fmax(0, 1 - t * t * t * t);
					win *= win;
				}
				for (int ch = 0; ch < 3; ch++)
					E[ch] += L[l].intensity * L[l].color[ch] * cs / (d * d) * win;
			}
			double w[3] = {x[0] - p[0], x[1] - p[1], x[2] - p[2]};
			double d = sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
			for (int k2 = 0; k2 < 3; k2++)
				w[k2] /= d;
			double dw = h / d * dx * dz / (d * d);
			double Y[4] = {0.282095, 0.488603 * w[1], 0.488603 * w[2], 0.488603 * w[0]};
			for (int c = 0; c < 4; c++)
				for (int ch = 0; ch < 3; ch++)
					out[c][ch] += a / M_PI * E[ch] * Y[c] * dw;
		}
}

/* The bake's band-0 and band-1 Y coefficients of channel ch against the closed form (the
 * header says why these bounds) */
#define TOL_BAND0 0.025
#define TOL_BAND1 0.04
static void check_analytic(const char *what, const float *sh, double ref[4][3], int ch)
{
	double tol0 = TOL_BAND0, tol1 = TOL_BAND1;
	double e0 = fabs(sh[ch] - ref[0][ch]) / fabs(ref[0][ch]);
	double e1 = fabs(sh[4 + ch] - ref[1][ch]) / fabs(ref[1][ch]);
	printf("  %-40s ch %c: sh0 %.5f vs %.5f (%.2f%%), sh1(y) %.5f vs %.5f (%.2f%%)\n", what,
		"RGB"[ch], sh[ch], ref[0][ch], 100 * e0, sh[4 + ch], ref[1][ch], 100 * e1);
	CHECKF(e0 <= tol0, "%s: band 0 %.2f%% off the closed form (bound %.1f%%)", what, 100 * e0, 100 * tol0);
	CHECKF(e1 <= tol1, "%s: band 1 %.2f%% off the closed form (bound %.1f%%)", what, 100 * e1, 100 * tol1);
}

/* ---- exclude_from_bake, bake_only and do_not_bake on a mesh: a door ---- */

static const double DOOR_VOL[3] = {2, 1.5, 0};

/* floor patch lit by a lamp, a wall (x = 0, front -X, towards the lamp) with a doorway
 * y in [0, 2.5], z in [-2, 2]; door_node: the door node's JSON (mesh 2), or NULL */
static void write_door_scene(const char *dir, const char *door_node, bool door_mesh)
{
	static const fq patch[] = {{{-4, 0, -2}, {0, 0, 4}, {3.5, 0, 0}}};
	static const fq wall[] = {
		{{0, -1, -4}, {0, 0, 8}, {0, 1, 0}},     /* below the doorway */
		{{0, 2.5, -4}, {0, 0, 8}, {0, 1.5, 0}},  /* above */
		{{0, 0, -4}, {0, 0, 2}, {0, 2.5, 0}},    /* beside */
		{{0, 0, 2}, {0, 0, 2}, {0, 2.5, 0}},
	};
	static const fq door[] = {{{-0.01, -0.05, -2.05}, {0, 0, 4.1}, {0, 2.6, 0}}};
	fmesh m[3] = {{"patch", patch, 1, 0}, {"wall", wall, 4, 1}, {"door", door, 1, 1}};
	char nodes[1024];
	snprintf(nodes, sizeof nodes,
		"{\"name\": \"patch\", \"mesh\": 0}, {\"name\": \"wall\", \"mesh\": 1},\n"
		"  {\"name\": \"lamp\", \"translation\": [-2.25, 2, 0], "
		"\"extensions\": {\"KHR_lights_punctual\": {\"light\": 0}}}%s%s",
		door_node ? ",\n  " : "", door_node ? door_node : "");
	write_gltf(dir, "scene.gltf", m, door_mesh ? 3 : 2,
		"{\"name\": \"grey\", \"pbrMetallicRoughness\": {\"baseColorFactor\": [0.8, 0.8, 0.8, 1]}},\n"
		"  {\"name\": \"wood\", \"pbrMetallicRoughness\": {\"baseColorFactor\": [0.5, 0.5, 0.5, 1]}}",
		"{\"type\": \"point\", \"color\": [1, 1, 1], \"intensity\": 20, \"range\": 40}",
		nodes, door_node ? "0, 1, 2, 3" : "0, 1, 2");
}

static void write_door_wad(const char *dir, const char *refnodes)
{
	char vol[512];
	volume_json(vol, sizeof vol, "v", DOOR_VOL, NULL);
	fx_write(dir, "w.wad.json", "{\"name\": \"w\", \"layers\": [\"scene.gltf\"],%s%s%s\n"
		" \"gi_volumes\": [%s],\n \"bake\": %s}\n", refnodes ? "\n \"refnodes\": [" : "",
		refnodes ? refnodes : "", refnodes ? "]," : "", vol, bake_json(5.0));
}

static world_result door_world(const char *name, const char *door_node, const char *refnodes)
{
	char *d = world_dir(name);
	write_door_scene(d, door_node, door_node != NULL);
	if (refnodes) {
		static const fq door[] = {{{-0.01, -0.05, -2.05}, {0, 0, 4.1}, {0, 2.6, 0}}};
		fmesh m[1] = {{"door", door, 1, 0}};
		write_gltf(d, "door.gltf", m, 1,
			"{\"name\": \"wood\", \"pbrMetallicRoughness\": {\"baseColorFactor\": [0.5, 0.5, 0.5, 1]}}",
			NULL, "{\"name\": \"door\", \"mesh\": 0}", "0");
	}
	write_door_wad(d, refnodes);
	const char *names[1] = {"v"};
	const double pts[1][3] = {{DOOR_VOL[0], DOOR_VOL[1], DOOR_VOL[2]}};
	world_result r = bake(d, 1, names, pts);
	print_sh(name, r.sh[0]);
	return r;
}

static void test_door(void)
{
	printf("exclude_from_bake / bake_only / do_not_bake on a door (volume at %g %g %g):\n",
		DOOR_VOL[0], DOOR_VOL[1], DOOR_VOL[2]);
	world_result open = door_world("door_open", NULL, NULL);
	world_result shut = door_world("door_shut", "{\"name\": \"door\", \"mesh\": 2}", NULL);
	world_result excl = door_world("door_excluded",
		"{\"name\": \"door\", \"mesh\": 2, \"extras\": {\"kiln\": {\"exclude_from_bake\": true}}}", NULL);
	/* the flag on a parent node inherits down to the door */
	world_result excl_parent = door_world("door_excluded_parent",
		"{\"name\": \"doors\", \"children\": [4], \"extras\": {\"kiln\": {\"exclude_from_bake\": true}}},\n"
		"  {\"name\": \"door\", \"mesh\": 2}", NULL);
	world_result excl_ref = door_world("door_excluded_refnode", NULL,
		"{\"name\": \"door\", \"ref\": \"door.gltf\", \"exclude_from_bake\": true}");
	world_result shut_ref = door_world("door_shut_refnode", NULL,
		"{\"name\": \"door\", \"ref\": \"door.gltf\"}");
	world_result bo = door_world("door_bake_only",
		"{\"name\": \"door\", \"mesh\": 2, \"extras\": {\"kiln\": {\"bake_only\": true}}}", NULL);
	world_result dnb = door_world("door_do_not_bake",
		"{\"name\": \"door\", \"mesh\": 2, \"extras\": {\"kiln\": {\"do_not_bake\": true}}}", NULL);

	double rgb = maxabs(open.sh[0], 0, 3), sky = maxabs(open.sh[0], 3, 4);
	CHECKF(open.sh[0][0] > 0.05, "the open doorway lets the patch's light through: sh0 R %.4g",
		open.sh[0][0]);
	/* the door present: the volume sees its back (black) where it saw the patch */
	double shut_rgb = maxabs(shut.sh[0], 0, 3);
	printf("  door present: RGB %.3g of the open doorway's %.4g (%.2f%%)\n", shut_rgb, rgb,
		100 * shut_rgb / rgb);
	CHECKF(shut_rgb < 0.05 * rgb, "the door blocks: RGB %.4g, open %.4g", shut_rgb, rgb);
	distinct("door present vs no door", shut.sh[0], open.sh[0], rgb);
	CHECK(same("door excluded (extras) == no door", excl.sh[0], open.sh[0], rgb, sky));
	CHECK(same("door under an excluded parent node == no door", excl_parent.sh[0], open.sh[0],
		rgb, sky));
	CHECK(same("door excluded on its refnode == no door", excl_ref.sh[0], open.sh[0], rgb, sky));
	CHECK(same("door placed by a refnode, no flag == door present", shut_ref.sh[0], shut.sh[0],
		rgb, sky));
	CHECK(same("bake_only door == door present", bo.sh[0], shut.sh[0], rgb, sky));
	/* do_not_bake on a mesh: the flag is for lights; the mesh still bakes, and the loader says
	 * so (a warning naming the node) */
	CHECK(same("do_not_bake door == door present", dnb.sh[0], shut.sh[0], rgb, sky));
	CHECKF(dnb.warned_do_not_bake, "no warning for do_not_bake on the door's mesh");
	CHECKF(!shut.warned_do_not_bake && !excl.warned_do_not_bake, "a do_not_bake warning without the flag");
}

/* ---- lights: exclude_categories, do_not_bake, bake_only ---- */

static const double EX_VOL[3] = {-1, 1, 0}, INC_VOL[3] = {1, 1, 0};
static const lamp LAMP_A = {{0, 1.5, -1}, {0, 1, 1}, 10, 40};
static const lamp LAMP_B = {{0, 1.5, 1}, {1, 0, 0}, 10, 40};

/* ground plane y = 0, |x|, |z| <= 2, albedo 0.8, lamp A; b_node: lamp B's node JSON (light 1)
 * or NULL; refnodes: manifest refnodes (lamp_b.gltf holds lamp B at its origin) or NULL */
static world_result lamp_world(const char *name, const char *b_node, const char *refnodes)
{
	char *d = world_dir(name);
	static const fq ground[] = {{{-2, 0, -2}, {0, 0, 4}, {4, 0, 0}}};
	fmesh m[1] = {{"ground", ground, 1, 0}};
	char lights[512], nodes[1024];
	snprintf(lights, sizeof lights,
		"{\"type\": \"point\", \"color\": [%g, %g, %g], \"intensity\": %g, \"range\": %g},\n"
		"   {\"type\": \"point\", \"color\": [%g, %g, %g], \"intensity\": %g, \"range\": %g}",
		LAMP_A.color[0], LAMP_A.color[1], LAMP_A.color[2], LAMP_A.intensity, LAMP_A.range,
		LAMP_B.color[0], LAMP_B.color[1], LAMP_B.color[2], LAMP_B.intensity, LAMP_B.range);
	snprintf(nodes, sizeof nodes,
		"{\"name\": \"ground\", \"mesh\": 0},\n"
		"  {\"name\": \"lampA\", \"translation\": [%g, %g, %g], "
		"\"extensions\": {\"KHR_lights_punctual\": {\"light\": 0}}}%s%s",
		LAMP_A.p[0], LAMP_A.p[1], LAMP_A.p[2], b_node ? ",\n  " : "", b_node ? b_node : "");
	write_gltf(d, "scene.gltf", m, 1,
		"{\"name\": \"grey\", \"pbrMetallicRoughness\": {\"baseColorFactor\": [0.8, 0.8, 0.8, 1]}}",
		lights, nodes, b_node ? "0, 1, 2" : "0, 1");
	if (refnodes) {
		char l1[256];
		snprintf(l1, sizeof l1, "{\"type\": \"point\", \"color\": [%g, %g, %g], \"intensity\": %g, "
			"\"range\": %g}", LAMP_B.color[0], LAMP_B.color[1], LAMP_B.color[2], LAMP_B.intensity,
			LAMP_B.range);
		write_gltf(d, "lamp_b.gltf", NULL, 0, NULL, l1,
			"{\"name\": \"lampB\", \"extensions\": {\"KHR_lights_punctual\": {\"light\": 0}}}", "0");
	}
	char ex[512], inc[512];
	volume_json(ex, sizeof ex, "ex", EX_VOL, "{\"exclude_categories\": [\"fx\"]}");
	volume_json(inc, sizeof inc, "inc", INC_VOL, NULL);
	fx_write(d, "w.wad.json", "{\"name\": \"w\", \"layers\": [\"scene.gltf\"],%s%s%s\n"
		" \"gi_volumes\": [%s,\n  %s],\n \"bake\": %s}\n", refnodes ? "\n \"refnodes\": [" : "",
		refnodes ? refnodes : "", refnodes ? "]," : "", ex, inc, bake_json(2.5));
	const char *names[2] = {"ex", "inc"};
	const double pts[2][3] = {{EX_VOL[0], EX_VOL[1], EX_VOL[2]}, {INC_VOL[0], INC_VOL[1], INC_VOL[2]}};
	world_result r = bake(d, 2, names, pts);
	char lab[64];
	snprintf(lab, sizeof lab, "%s ex", name);
	print_sh(lab, r.sh[0]);
	snprintf(lab, sizeof lab, "%s inc", name);
	print_sh(lab, r.sh[1]);
	return r;
}

static void test_lights(void)
{
	printf("exclude_categories / do_not_bake / bake_only on lamp B (red; lamp A green+blue); "
		"volume ex excludes [\"fx\"], inc nothing:\n");
	char bn[256];
#define LAMP_B_NODE(extras) (snprintf(bn, sizeof bn, "{\"name\": \"lampB\", \"translation\": " \
	"[%g, %g, %g], \"extensions\": {\"KHR_lights_punctual\": {\"light\": 1}}%s}", LAMP_B.p[0], \
	LAMP_B.p[1], LAMP_B.p[2], extras), bn)
	world_result absent = lamp_world("lamp_absent", NULL, NULL);
	world_result plain = lamp_world("lamp_plain", LAMP_B_NODE(""), NULL);
	world_result cat = lamp_world("lamp_fx", LAMP_B_NODE(", \"extras\": {\"kiln\": {\"category\": \"fx\"}}"), NULL);
	world_result cat_other = lamp_world("lamp_cinematic",
		LAMP_B_NODE(", \"extras\": {\"kiln\": {\"category\": \"cinematic\"}}"), NULL);
	world_result dnb = lamp_world("lamp_do_not_bake",
		LAMP_B_NODE(", \"extras\": {\"kiln\": {\"do_not_bake\": true}}"), NULL);
	world_result bo = lamp_world("lamp_bake_only",
		LAMP_B_NODE(", \"extras\": {\"kiln\": {\"bake_only\": true}}"), NULL);
	char rn[256];
	snprintf(rn, sizeof rn, "{\"name\": \"fxlamp\", \"ref\": \"lamp_b.gltf\", \"translation\": "
		"[%g, %g, %g], \"category\": \"fx\"}", LAMP_B.p[0], LAMP_B.p[1], LAMP_B.p[2]);
	world_result cat_ref = lamp_world("lamp_fx_refnode", NULL, rn);
	snprintf(rn, sizeof rn, "{\"name\": \"lampb\", \"ref\": \"lamp_b.gltf\", \"translation\": "
		"[%g, %g, %g], \"do_not_bake\": true}", LAMP_B.p[0], LAMP_B.p[1], LAMP_B.p[2]);
	world_result dnb_ref = lamp_world("lamp_do_not_bake_refnode", NULL, rn);
#undef LAMP_B_NODE

	/* the closed forms: lamp A alone, and A + B */
	double refA[2][4][3], refAB[2][4][3];
	lamp both[2] = {LAMP_A, LAMP_B};
	plane_sh(EX_VOL, 0, -2, 2, -2, 2, 1, 0.8, both, 1, refA[0]);
	plane_sh(INC_VOL, 0, -2, 2, -2, 2, 1, 0.8, both, 1, refA[1]);
	plane_sh(EX_VOL, 0, -2, 2, -2, 2, 1, 0.8, both, 2, refAB[0]);
	plane_sh(INC_VOL, 0, -2, 2, -2, 2, 1, 0.8, both, 2, refAB[1]);
	check_analytic("lamp B plain, volume inc (B's red)", plain.sh[1], refAB[1], 0);
	check_analytic("lamp B plain, volume ex (no category: kept)", plain.sh[0], refAB[0], 0);
	check_analytic("lamp A, volume ex (green)", plain.sh[0], refAB[0], 1);
	check_analytic("no lamp B, volume inc (lamp A's blue)", absent.sh[1], refA[1], 2);

	double s_ex = maxabs(plain.sh[0], 0, 3), s_inc = maxabs(plain.sh[1], 0, 3);
	double a_ex = maxabs(plain.sh[0], 3, 4), a_inc = maxabs(plain.sh[1], 3, 4);
	double red = fabs(plain.sh[1][0]);
	/* B adds clearly where it is kept; its light is the red channel only */
	CHECKF(red > 0.5 * refAB[1][0][0], "lamp B adds red light: %.4g", red);
	CHECKF(maxabs(absent.sh[1], 0, 1) <= 1e-6 * red, "no lamp B, no red: %.3g",
		maxabs(absent.sh[1], 0, 1));
	distinct("lamp B plain vs no lamp B (volume ex)", plain.sh[0], absent.sh[0], s_ex);
	distinct("lamp B plain vs no lamp B (volume inc)", plain.sh[1], absent.sh[1], s_inc);
	/* exclude_categories */
	CHECK(same("category fx, volume excludes fx == no lamp B", cat.sh[0], absent.sh[0], s_ex, a_ex));
	CHECKF(maxabs(cat.sh[0], 0, 1) <= 1e-6 * red, "excluded fx lamp adds no red: %.3g",
		maxabs(cat.sh[0], 0, 1));
	CHECK(same("category fx, volume excludes nothing == plain lamp B", cat.sh[1], plain.sh[1], s_inc, a_inc));
	CHECK(same("category cinematic, volume excludes fx == plain lamp B", cat_other.sh[0],
		plain.sh[0], s_ex, a_ex));
	CHECK(same("category fx on a refnode, volume excludes fx == no lamp B", cat_ref.sh[0],
		absent.sh[0], s_ex, a_ex));
	CHECK(same("category fx on a refnode, volume excludes nothing == plain", cat_ref.sh[1],
		plain.sh[1], s_inc, a_inc));
	/* do_not_bake */
	CHECK(same("do_not_bake lamp B, volume ex == no lamp B", dnb.sh[0], absent.sh[0], s_ex, a_ex));
	CHECK(same("do_not_bake lamp B, volume inc == no lamp B", dnb.sh[1], absent.sh[1], s_inc, a_inc));
	CHECK(same("do_not_bake on a refnode, volume inc == no lamp B", dnb_ref.sh[1], absent.sh[1],
		s_inc, a_inc));
	/* bake_only: takes part in the bake (the runtime is what ignores it) */
	CHECK(same("bake_only lamp B, volume inc == plain lamp B", bo.sh[1], plain.sh[1], s_inc, a_inc));
	CHECK(same("bake_only lamp B, volume ex == plain lamp B", bo.sh[0], plain.sh[0], s_ex, a_ex));
	printf("KNOWN: bake_only has no runtime-side effect in kiln: KP_INST_BAKE_ONLY is set "
		"(pipeline/world/flatten.c) and read nowhere; kiln writes no runtime scene, so the "
		"distinction (the engine leaving bake_only lights/objects out) has no output to reach. "
		"The bake includes bake_only lights exactly as plain ones, as documented.\n");
}

/* ---- two_sided and doubleSided: a leaf lit from both sides ---- */

static const double ABOVE_VOL[3] = {0, 0.75, 0}, BELOW_VOL[3] = {0, -0.75, 0};
static const lamp LAMP_UP = {{0, 1, 0}, {0, 1, 0}, 5, 40}, LAMP_DOWN = {{0, -1, 0}, {1, 0, 0}, 5, 40};

static world_result leaf_world(const char *name, const char *leaf_extras, bool double_sided,
	const char *refnodes)
{
	char *d = world_dir(name);
	static const fq leaf[] = {{{-1, 0, -1}, {0, 0, 2}, {2, 0, 0}}};
	fmesh m[1] = {{"leaf", leaf, 1, 0}};
	char mat[256], lights[512], nodes[1024];
	snprintf(mat, sizeof mat, "{\"name\": \"leaf\", \"doubleSided\": %s, "
		"\"pbrMetallicRoughness\": {\"baseColorFactor\": [0.8, 0.8, 0.8, 1]}}",
		double_sided ? "true" : "false");
	snprintf(lights, sizeof lights,
		"{\"type\": \"point\", \"color\": [0, 1, 0], \"intensity\": %g, \"range\": %g},\n"
		"   {\"type\": \"point\", \"color\": [1, 0, 0], \"intensity\": %g, \"range\": %g}",
		LAMP_UP.intensity, LAMP_UP.range, LAMP_DOWN.intensity, LAMP_DOWN.range);
	char leaf_node[256] = "";
	if (!refnodes)
		snprintf(leaf_node, sizeof leaf_node, ",\n  {\"name\": \"leaf\", \"mesh\": 0%s%s}",
			leaf_extras ? ", \"extras\": " : "", leaf_extras ? leaf_extras : "");
	snprintf(nodes, sizeof nodes,
		"{\"name\": \"up\", \"translation\": [0, 1, 0], \"extensions\": {\"KHR_lights_punctual\": {\"light\": 0}}},\n"
		"  {\"name\": \"down\", \"translation\": [0, -1, 0], \"extensions\": {\"KHR_lights_punctual\": {\"light\": 1}}}%s",
		leaf_node);
	write_gltf(d, "scene.gltf", refnodes ? NULL : m, refnodes ? 0 : 1, refnodes ? NULL : mat,
		lights, nodes, refnodes ? "0, 1" : "0, 1, 2");
	if (refnodes)
		write_gltf(d, "leaf.gltf", m, 1, mat, NULL, "{\"name\": \"leaf\", \"mesh\": 0}", "0");
	char above[512], below[512];
	volume_json(above, sizeof above, "above", ABOVE_VOL, NULL);
	volume_json(below, sizeof below, "below", BELOW_VOL, NULL);
	fx_write(d, "w.wad.json", "{\"name\": \"w\", \"layers\": [\"scene.gltf\"],%s%s%s\n"
		" \"gi_volumes\": [%s,\n  %s],\n \"bake\": %s}\n", refnodes ? "\n \"refnodes\": [" : "",
		refnodes ? refnodes : "", refnodes ? "]," : "", above, below, bake_json(1.5));
	const char *names[2] = {"above", "below"};
	const double pts[2][3] = {{ABOVE_VOL[0], ABOVE_VOL[1], ABOVE_VOL[2]},
		{BELOW_VOL[0], BELOW_VOL[1], BELOW_VOL[2]}};
	world_result r = bake(d, 2, names, pts);
	char lab[64];
	snprintf(lab, sizeof lab, "%s above", name);
	print_sh(lab, r.sh[0]);
	snprintf(lab, sizeof lab, "%s below", name);
	print_sh(lab, r.sh[1]);
	return r;
}

static void test_two_sided(void)
{
	printf("two_sided / doubleSided: a leaf (y = 0, front +Y) lit by a green lamp above and a "
		"red lamp below:\n");
	world_result one = leaf_world("leaf_one_sided", NULL, false, NULL);
	world_result flag = leaf_world("leaf_two_sided", "{\"kiln\": {\"two_sided\": true}}", false, NULL);
	world_result mat = leaf_world("leaf_double_sided_material", NULL, true, NULL);
	world_result ref = leaf_world("leaf_two_sided_refnode", NULL, false,
		"{\"name\": \"leaf\", \"ref\": \"leaf.gltf\", \"two_sided\": true}");

	double up[4][3], down[4][3];
	plane_sh(ABOVE_VOL, 0, -1, 1, -1, 1, 1, 0.8, &LAMP_UP, 1, up);
	plane_sh(BELOW_VOL, 0, -1, 1, -1, 1, -1, 0.8, &LAMP_DOWN, 1, down);
	/* the closed form's signs: light from the leaf comes from +Y below it, from -Y above */
	CHECK(down[0][0] > 0 && down[1][0] > 0 && up[0][1] > 0 && up[1][1] < 0);

	/* front: the same in all four */
	check_analytic("one-sided leaf, above (green lamp)", one.sh[0], up, 1);
	check_analytic("two_sided leaf, above (green lamp)", flag.sh[0], up, 1);
	/* back: black when one-sided */
	double below_one = maxabs(one.sh[1], 0, 3);
	printf("  one-sided leaf, below: RGB max %.3g, the two-sided closed form's sh0 R %.4g\n",
		below_one, down[0][0]);
	CHECKF(below_one <= 0.01 * down[0][0], "one-sided leaf: the back reflects %.4g", below_one);
	/* back: the red lamp's bounce when two-sided, by the flag, the material or a refnode */
	check_analytic("two_sided (extras) leaf, below (red lamp)", flag.sh[1], down, 0);
	check_analytic("doubleSided material leaf, below (red lamp)", mat.sh[1], down, 0);
	check_analytic("two_sided refnode leaf, below (red lamp)", ref.sh[1], down, 0);
	/* no light crosses the leaf: green stays above, red below */
	double sg = fabs(flag.sh[0][1]), sr = fabs(flag.sh[1][0]);
	CHECKF(fabs(flag.sh[1][1]) <= 1e-6 * sg && fabs(flag.sh[0][0]) <= 1e-6 * sr,
		"light crossed the two-sided leaf: green below %.3g, red above %.3g", flag.sh[1][1],
		flag.sh[0][0]);
	double s_up = maxabs(flag.sh[0], 0, 3), s_down = maxabs(flag.sh[1], 0, 3);
	double a_up = maxabs(flag.sh[0], 3, 4), a_down = maxabs(flag.sh[1], 3, 4);
	distinct("two-sided vs one-sided leaf (below)", flag.sh[1], one.sh[1], s_down);
	CHECK(same("one-sided leaf == two_sided leaf (above: the front)", one.sh[0], flag.sh[0],
		s_up, a_up));
	CHECK(same("doubleSided material == two_sided flag (above)", mat.sh[0], flag.sh[0], s_up, a_up));
	CHECK(same("doubleSided material == two_sided flag (below)", mat.sh[1], flag.sh[1], s_down,
		a_down));
	CHECK(same("two_sided refnode == two_sided extras (below)", ref.sh[1], flag.sh[1], s_down,
		a_down));
}

/* ---- ---- */

static int rm_one(const char *path, const struct stat *st, int flag, struct FTW *ftw)
{
	(void)st; (void)flag; (void)ftw;
	return remove(path) == 0 || errno == ENOENT ? 0 : -1;
}

int main(void)
{
	g_asan = getenv("KILN_ASAN") != NULL;
	/* on tmpfs where there is one: every build fsyncs its outputs */
	struct stat sst;
	snprintf(g_root, sizeof g_root, "/dev/shm/kiln-flags-XXXXXX");
	if (stat("/dev/shm", &sst) != 0 || !S_ISDIR(sst.st_mode) || !mkdtemp(g_root))
		snprintf(g_root, sizeof g_root, "%s", fx_tmpdir());
	struct timespec t0, t1;
	clock_gettime(CLOCK_MONOTONIC, &t0);
	test_door();
	test_lights();
	test_two_sided();
	clock_gettime(CLOCK_MONOTONIC, &t1);
	printf("%d volume bakes, %.2f s in builds, %.2f s in all%s\n", g_bakes, g_bake_seconds,
		(double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec),
		g_asan ? " (KILN_ASAN: reduced settings)" : "");
	if (!getenv("KILN_KEEP"))
		nftw(g_root, rm_one, 16, FTW_DEPTH | FTW_PHYS);
	else
		printf("kept %s\n", g_root);
	return test_finish();
}
