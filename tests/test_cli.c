/* test_cli.c - the kiln executable end to end: --help and exit codes of every command, check's
 * summary, graph JSON (parsed with jansson) and dot, query deps/rdeps, and bake + sample on a
 * world with an analytic answer (a black ground plane under a white unit sky: the sky
 * irradiance on an upward normal is exactly pi, and L1 SH reproduces it exactly). */
#include <jansson.h>
#include <stdbool.h>
#include <dirent.h>
#include <signal.h>
#include <sys/wait.h>

#include "formats/compress.h"
#include "formats/exr.h"
#include "formats/volume.h"
#include "run_kiln.h"
#include "test.h"
#include "world_fixture.h"


static void test_help(void)
{
	const char *d = fx_tmpdir();
	const char *cmds[] = {"check", "graph", "query", "bake", "sample"};
	for (size_t i = 0; i < sizeof cmds / sizeof cmds[0]; i++) {
		char a[64], want[64];
		snprintf(a, sizeof a, "%s --help", cmds[i]);
		snprintf(want, sizeof want, "usage: kiln %s", cmds[i]);
		run_result *r = run(d, a);
		CHECKF(r->code == 0, "%s exit %d", a, r->code);
		CHECK_CONTAINS(r->out, want);
	}
	run_result *r = run(d, "--help");
	CHECK(r->code == 0);
	CHECK_CONTAINS(r->out, "exit codes:");
	r = run(d, "--version");
	CHECK(r->code == 0);
	CHECK_CONTAINS(r->out, "kiln ");
	r = run(d, "frobnicate");
	CHECK(r->code == 2);
	CHECK_CONTAINS(r->err, "unknown command 'frobnicate'");
	r = run(d, "check");
	CHECK(r->code == 2);
	r = run(d, "check --bogus x.wad.json");
	CHECK(r->code == 2);
	CHECK_CONTAINS(r->err, "unknown option '--bogus'");
	r = run(d, "graph --format svg x.wad.json");
	CHECK(r->code == 2);
}

/* world: w (ground + prefab refnode twice + stacked wad s), prefab p, stacked s */
static const char *make_world(void)
{
	const char *d = fx_tmpdir();
	fx_write(d, "kiln.project", "");
	fx_gltf(d, "ground.gltf", "[{\"name\": \"g\", \"mesh\": 0, \"scale\": [4, 4, 1]}]", "[0]");
	fx_gltf(d, "p.gltf", "[{\"name\": \"cup\", \"mesh\": 0}]", "[0]");
	fx_gltf(d, "s.gltf", "[{\"name\": \"hut\", \"mesh\": 0, \"translation\": [30, 0, 0]}]", "[0]");
	fx_write(d, "p.wad.json", "{\"name\": \"p\", \"layers\": [\"p.gltf\"]}\n");
	fx_write(d, "w.wad.json",
		"{\"name\": \"w\", \"layers\": [\"ground.gltf\"], \"wads\": [\"s.wad.json\"],\n"
		" \"refnodes\": [{\"name\": \"a\", \"ref\": \"p.wad.json\", \"translation\": [1, 0, 0]},\n"
		"              {\"name\": \"b\", \"ref\": \"p.wad.json\", \"translation\": [2, 0, 0]}],\n"
		" \"gi_volumes\": [{\"name\": \"near\", \"scale\": [3, 3, 3]},\n"
		"                {\"name\": \"hi\", \"translation\": [1, 0, 0], \"priority\": 4}]}\n");
	fx_write(d, "s.wad.json",
		"{\"name\": \"s\", \"layers\": [\"s.gltf\"],\n"
		" \"gi_volumes\": [{\"name\": \"far\", \"translation\": [30, 0, 0]}]}\n");
	return d;
}

static void test_check_graph_query(void)
{
	const char *d = make_world();
	run_result *r = run(d, "check w.wad.json");
	CHECKF(r->code == 0, "%s", r->err);
	CHECK_CONTAINS(r->out, "wads: 2 (w, s)");
	CHECK_CONTAINS(r->out, "instances: 4");
	CHECK_CONTAINS(r->out, "unique meshes: 3");
	CHECK_CONTAINS(r->out, "volumes: 3");
	CHECK_CONTAINS(r->out, "scene files: 3");

	r = run(d, "graph w.wad.json");
	CHECK(r->code == 0);
	json_error_t je;
	json_t *g = json_loads(r->out, 0, &je);
	CHECKF(g != NULL, "graph JSON: %s", je.text);
	if (g) {
		CHECK(json_integer_value(json_object_get(g, "version")) == 1);
		json_t *files = json_object_get(g, "files");
		CHECK(json_array_size(files) == 6);
		int id_p = -1, id_pg = -1, id_s = -1;
		for (size_t i = 0; i < json_array_size(files); i++) {
			const char *p = json_string_value(json_object_get(json_array_get(files, i), "path"));
			if (strcmp(p, "p.wad.json") == 0) id_p = (int)i;
			if (strcmp(p, "p.gltf") == 0) id_pg = (int)i;
			if (strcmp(p, "s.gltf") == 0) id_s = (int)i;
		}
		CHECK(id_p >= 0 && id_pg >= 0 && id_s >= 0);
		json_t *vols = json_object_get(g, "volumes");
		CHECK(json_array_size(vols) == 3);
		for (size_t i = 0; i < json_array_size(vols); i++) {
			json_t *v = json_array_get(vols, i);
			const char *id = json_string_value(json_object_get(v, "id"));
			json_t *df = json_object_get(v, "depends_on_files");
			bool has_p = false, has_s = false;
			for (size_t k = 0; k < json_array_size(df); k++) {
				int f = (int)json_integer_value(json_array_get(df, k));
				has_p |= f == id_p || f == id_pg;
				has_s |= f == id_s;
			}
			json_t *dv = json_object_get(v, "depends_on_volumes");
			if (strcmp(id, "w/near") == 0) {
				CHECK(has_p && !has_s);
				CHECK(json_array_size(dv) == 1 && strcmp(json_string_value(json_array_get(dv, 0)), "w/hi") == 0);
			} else if (strcmp(id, "s/far") == 0) {
				CHECK(!has_p && has_s);
				CHECK(json_array_size(dv) == 0);
			} else {
				CHECK(strcmp(id, "w/hi") == 0);
				CHECK(has_p);
				CHECK(json_array_size(dv) == 0);
			}
		}
		json_decref(g);
	}
	r = run(d, "graph --format dot w.wad.json");
	CHECK(r->code == 0);
	CHECK(strncmp(r->out, "digraph kiln {", 14) == 0);
	CHECK_CONTAINS(r->out, "[label=\"blend\"]");

	r = run(d, "query rdeps p.gltf w.wad.json");
	CHECK(r->code == 0);
	CHECK_CONTAINS(r->out, "volume w/near\n");
	CHECK_CONTAINS(r->out, "volume w/hi\n");
	CHECK(strstr(r->out, "volume s/far") == NULL);
	CHECK_CONTAINS(r->out, "wad w\n");
	CHECK(strstr(r->out, "wad s\n") == NULL);
	r = run(d, "query rdeps s.gltf w.wad.json");
	CHECK(strcmp(r->out, "wad w\nwad s\nvolume s/far\n") == 0);
	r = run(d, "query deps s/far w.wad.json");
	CHECK(r->code == 0);
	CHECK_CONTAINS(r->out, "file s.gltf\n");
	CHECK(strstr(r->out, "p.gltf") == NULL);
	r = run(d, "query deps nothere w.wad.json");
	CHECK(r->code == 2);

	/* invalid input: exit 3 with the position */
	fx_write(d, "bad.wad.json", "{\"name\": \"bad\",\n \"layerz\": []}\n");
	r = run(d, "check bad.wad.json");
	CHECK(r->code == 3);
	CHECK_CONTAINS(r->err, "bad.wad.json:2:2:");
}

static double field3(const char *out, const char *key, int k)
{
	const char *p = strstr(out, key);
	if (!p)
		return NAN;
	p += strlen(key);
	double v[3] = {NAN, NAN, NAN};
	sscanf(p, "%lf %lf %lf", &v[0], &v[1], &v[2]);
	return v[k];
}

/* Brute-force oracle: L1 SH of the sky visibility at p above the ground square |x|,|z| <= h
 * (beyond which rays escape), by
 * midpoint quadrature over (cos theta, phi); returns the irradiance for normal +Y or -Y. */
static double sky_irradiance_oracle(const double p[3], double h, double ny)
{
	const int NT = 2000, NP = 2000;
	double l0 = 0, l1y = 0, dw = 4 * M_PI / ((double)NT * NP);
	for (int i = 0; i < NT; i++) {
		double ct = -1 + (i + 0.5) * 2.0 / NT, st = sqrt(1 - ct * ct);
		for (int j = 0; j < NP; j++) {
			double ph = (j + 0.5) * 2 * M_PI / NP;
			double w[3] = {st * cos(ph), ct, st * sin(ph)};
			double vis = 1;
			if (w[1] < 0) {
				double t = -p[1] / w[1], x = p[0] + t * w[0], z = p[2] + t * w[2];
				if (fabs(x) <= h && fabs(z) <= h)
					vis = 0;
			}
			l0 += vis * 0.282095 * dw;
			l1y += vis * 0.488603 * w[1] * dw;
		}
	}
	return M_PI * 0.282095 * l0 + (2 * M_PI / 3) * 0.488603 * l1y * ny;
}

/* Same quadrature for the bounce: incident radiance (1, 0.5, 0.25) from directions that hit the
 * emissive half of the ground, x in [0, 100], |z| <= 100 (at y = 0.01), black elsewhere; the
 * red channel's L1 irradiance for normal (0, ny, 0). Large on purpose: a small emitter is
 * resolved only as well as 2 x 512 directions allow. */
static double patch_irradiance_oracle(const double p[3], double ny)
{
	const int NT = 2000, NP = 2000;
	double l0 = 0, l1y = 0, dw = 4 * M_PI / ((double)NT * NP);
	for (int i = 0; i < NT; i++) {
		double ct = -1 + (i + 0.5) * 2.0 / NT, st = sqrt(1 - ct * ct);
		if (ct >= 0)
			continue;
		for (int j = 0; j < NP; j++) {
			double ph = (j + 0.5) * 2 * M_PI / NP;
			double w[3] = {st * cos(ph), ct, st * sin(ph)};
			double t = -(p[1] - 0.01) / w[1], x = p[0] + t * w[0], z = p[2] + t * w[2];
			if (x >= 0 && x <= 100 && fabs(z) <= 100) {
				l0 += 0.282095 * dw;
				l1y += 0.488603 * w[1] * dw;
			}
		}
	}
	return M_PI * 0.282095 * l0 + (2 * M_PI / 3) * 0.488603 * l1y * ny;
}

static void test_bake_sample(void)
{
	const char *d = fx_tmpdir();
	/* a 200 m black ground square (two triangles, normal +Y) */
	float pos[12] = {-100, 0, -100, 100, 0, -100, 100, 0, 100, -100, 0, 100};
	uint16_t idx[6] = {0, 2, 1, 0, 3, 2};
	uint8_t buf[60];
	memcpy(buf, pos, 48);
	memcpy(buf + 48, idx, 12);
	char b64[128];
	fx_b64(buf, 60, b64);
	fx_write(d, "ground.gltf",
		"{\"asset\": {\"version\": \"2.0\"},\n"
		" \"buffers\": [{\"byteLength\": 60, \"uri\": \"data:application/octet-stream;base64,%s\"}],\n"
		" \"bufferViews\": [{\"buffer\": 0, \"byteOffset\": 0, \"byteLength\": 48}, {\"buffer\": 0, \"byteOffset\": 48, \"byteLength\": 12}],\n"
		" \"accessors\": [{\"bufferView\": 0, \"componentType\": 5126, \"count\": 4, \"type\": \"VEC3\", \"min\": [-100, 0, -100], \"max\": [100, 0, 100]},\n"
		"   {\"bufferView\": 1, \"componentType\": 5123, \"count\": 6, \"type\": \"SCALAR\"}],\n"
		" \"materials\": [{\"pbrMetallicRoughness\": {\"baseColorFactor\": [0, 0, 0, 1]}},\n"
		"   {\"pbrMetallicRoughness\": {\"baseColorFactor\": [0, 0, 0, 1]}, \"emissiveFactor\": [1, 0.5, 0.25]}],\n"
		" \"meshes\": [{\"primitives\": [{\"attributes\": {\"POSITION\": 0}, \"indices\": 1, \"material\": 0}]},\n"
		"   {\"primitives\": [{\"attributes\": {\"POSITION\": 0}, \"indices\": 1, \"material\": 1}]}],\n"
		" \"nodes\": [{\"name\": \"ground\", \"mesh\": 0},\n"
		"   {\"name\": \"patch\", \"mesh\": 1, \"translation\": [50, 0.01, 0], \"scale\": [0.5, 1, 1]}],\n"
		" \"scenes\": [{\"nodes\": [0, 1]}], \"scene\": 0}\n", b64);
	/* under ASan (ten times slower) a quarter of the directions and coarser surfels: the
	 * same assertions, which hold at both */
	bool asan = getenv("KILN_ASAN") != NULL;
	fx_write(d, "g.wad.json",
		"{\"name\": \"g\", \"layers\": [\"ground.gltf\"],\n"
		" \"bake\": {\"rays\": %d, \"surfel_spacing\": %g, \"margin\": 30, \"bounces\": 1},\n"
		" \"gi_volumes\": [{\"name\": \"air\", \"translation\": [0, 3, 0], \"scale\": [2, 2, 2], \"voxel_size\": 1}]}\n",
		asan ? 128 : 512, asan ? 0.5 : 0.25);
	run_result *r = run(d, "bake g.wad.json -o out -q");
	CHECKF(r->code == 0, "bake: %s", r->err);
	CHECK_CONTAINS(r->err, "baked g/air: 4x4x4 voxels"); /* a summary: stderr */
	CHECKF(r->out[0] == 0, "kiln bake wrote to stdout: %s", r->out);
	char p[4096];
	snprintf(p, sizeof p, "%s/out/g/air.kvol", d);
	CHECK(access(p, F_OK) == 0);
	snprintf(p, sizeof p, "%s/out/g/index.json", d);
	CHECK(access(p, F_OK) == 0);
	r = run(d, "sample out 0.5 3.5 0.5 --normal 0 1 0");
	CHECKF(r->code == 0, "sample: %s", r->err);
	CHECK_CONTAINS(r->out, "volume: g/air\n");
	/* the point is a voxel centre (no interpolation); the bake scene's triangles are the whole
	 * world (pipeline/bake/bake.h), so the whole 200 m square blocks, and beyond it rays escape */
	const double pt[3] = {0.5, 3.5, 0.5};
	double sky = field3(r->out, "sky_visibility: ", 0), want_up = sky_irradiance_oracle(pt, 100, 1);
	printf("sky irradiance on +Y above a black plane: %.5f (quadrature %.5f; infinite plane pi)\n", sky, want_up);
	CHECK_NEAR(sky, want_up, 0.03 * M_PI);
	/* facing down, the black plane fills most of the view */
	r = run(d, "sample out 0.5 3.5 0.5 --normal 0 -1 0");
	double down = field3(r->out, "sky_visibility: ", 0), want_down = sky_irradiance_oracle(pt, 100, -1);
	printf("sky irradiance on -Y: %.5f (quadrature %.5f)\n", down, want_down);
	CHECK_NEAR(down, want_down, 0.03 * M_PI);
	/* the bounce: the emissive patch seen from above (red channel, emission 1) */
	double red = field3(r->out, "bounce: ", 0), want_red = patch_irradiance_oracle(pt, -1);
	printf("patch irradiance on -Y: %.5f (quadrature %.5f)\n", red, want_red);
	CHECK_NEAR(red, want_red, 0.05 * want_red);
	CHECK_NEAR(field3(r->out, "bounce: ", 1), 0.5 * red, 1e-3 * red);
	/* the debug slices hold L0 * Y0 of each voxel: z-slices side by side, +y up; band0.exr
	 * the bounce RGB (from the patch: brighter near it), skyvis.exr the sky visibility as grey */
	for (int which = 0; which < 2; which++) {
		char ep[4096];
		snprintf(ep, sizeof ep, "%s/out/g/air.%s.exr", d, which ? "skyvis" : "band0");
		uint32_t ew = 0, eh = 0;
		float *px = NULL;
		kf_error e2 = {0};
		CHECKF(kf_exr_read_rgba(ep, &ew, &eh, &px, &e2) == 0, "%s", e2.msg);
		CHECK(ew == 16 && eh == 4);
		kf_volume vv;
		snprintf(ep, sizeof ep, "%s/out/g/air.kvol", d);
		CHECKF(kf_volume_load(ep, &vv, &e2) == 0, "%s", e2.msg);
		if (px && ew == 16 && eh == 4 && vv.dims[0] == 4) {
			double worst = 0, lo = 1e30, hi = -1e30;
			for (uint32_t k = 0; k < 4; k++)
				for (uint32_t j = 0; j < 4; j++)
					for (uint32_t i = 0; i < 4; i++) {
						float sh[16];
						kf_volume_decode_voxel(&vv, (k * 4 + j) * 4 + i, sh);
						const float *q = px + ((size_t)(3 - j) * 16 + k * 4 + i) * 4;
						for (int c = 0; c < 3; c++) {
							double want = sh[which ? 3 : c] * 0.282094791773878;
							double dd = fabs(q[c] - want) / (fabs(want) + 1e-3);
							worst = dd > worst ? dd : worst;
							lo = want < lo ? want : lo;
							hi = want > hi ? want : hi;
						}
					}
			CHECKF(worst <= 2e-3, "slice %d: worst relative difference %g", which, worst); /* half float */
			if (which)
				CHECKF(lo > 0.4, "lo %g", lo);
			else
				CHECKF(hi > 2 * lo, "lo %g hi %g", lo, hi); /* varies: the layout check has teeth */
		}
		kf_volume_free(&vv);
		free(px);
	}
	/* inspect reads the header back; a flipped byte makes it exit 4 naming the section */
	r = run(d, "inspect out/g/air.kvol");
	CHECKF(r->code == 0, "inspect: %s", r->err);
	CHECK_CONTAINS(r->out, "volume: g/air\n");
	CHECK_CONTAINS(r->out, "grid: 4x4x4 voxels (64)");
	CHECK_CONTAINS(r->out, "band 1: RGBA 8-bit UNORM");
	/* stored: 64 voxels x (8 + 3 x 4) bytes; as float 64 x 64 */
	CHECK_CONTAINS(r->out, "SH textures: 1280 bytes stored, 4096 as float32");
	char cp[8192];
	snprintf(cp, sizeof cp, "cp '%s/out/g/air.kvol' '%s/bad.kvol'", d, d);
	CHECK(system(cp) == 0);
	snprintf(p, sizeof p, "%s/bad.kvol", d);
	FILE *f = fopen(p, "r+b");
	CHECK(f != NULL);
	if (f) {
		fseek(f, -40, SEEK_END);
		int c = fgetc(f);
		fseek(f, -40, SEEK_END);
		fputc(c ^ 0x10, f);
		fclose(f);
	}
	r = run(d, "inspect bad.kvol");
	CHECK(r->code == 4);
	CHECK_CONTAINS(r->err, "bad.kvol: section");
	r = run(d, "sample out 50 3 0");
	CHECK(r->code == 1);
	CHECK_CONTAINS(r->err, "no GI volume contains");
}

/* Ctrl-C: SIGINT sent when the bake reports its first bounce pass (an event, not a time) stops
 * it with exit 130 and leaves no output and no temporary file behind. */
static void test_interrupt(void)
{
	const char *d = fx_tmpdir();
	fx_gltf(d, "box.gltf", "[{\"name\": \"g\", \"mesh\": 0, \"scale\": [6, 6, 6]}]", "[0]");
	fx_write(d, "i.wad.json",
		"{\"name\": \"i\", \"layers\": [\"box.gltf\"],\n"
		" \"bake\": {\"rays\": 4096, \"surfel_spacing\": 0.02, \"bounces\": 8},\n"
		" \"gi_volumes\": [{\"name\": \"v\", \"scale\": [3, 3, 3]}]}\n");
	int errp[2];
	REQUIRE(pipe(errp) == 0);
	pid_t pid = fork();
	if (pid == 0) {
		if (chdir(d) != 0)
			_exit(99);
		dup2(errp[1], 2);
		close(errp[0]);
		const char *bin = getenv("KILN_BIN");
		execl(bin ? bin : "kiln", "kiln", "bake", "i.wad.json", "-o", "out", (char *)NULL);
		_exit(98);
	}
	close(errp[1]);
	FILE *ef = fdopen(errp[0], "r");
	char line[1024];
	bool sent = false;
	while (fgets(line, sizeof line, ef))
		if (!sent && strstr(line, "bounce 1")) {
			kill(pid, SIGINT);
			sent = true;
		}
	fclose(ef);
	int st;
	waitpid(pid, &st, 0);
	CHECK(sent);
	CHECKF(WIFEXITED(st) && WEXITSTATUS(st) == 130, "exit status %d", WIFEXITED(st) ? WEXITSTATUS(st) : -1);
	char p[4096];
	snprintf(p, sizeof p, "%s/out/i/v.kvol", d);
	CHECK(access(p, F_OK) != 0);
	snprintf(p, sizeof p, "%s/out/i", d);
	DIR *dir = opendir(p);
	int entries = 0;
	if (dir) {
		for (struct dirent *e; (e = readdir(dir));)
			entries += e->d_name[0] != '.';
		closedir(dir);
	}
	CHECK(entries == 0);
}

/* kiln build --device vulkan (lavapipe here) and --device cpu bake the same volume: different
 * keys (the backend is an input), irradiance within the bakers' stated agreement; kiln devices
 * lists lavapipe and says auto takes the CPU baker on a machine without a GPU. */
static void test_devices(void)
{
	const char *d = fx_tmpdir();
	fx_gltf(d, "t.gltf", "[{\"name\": \"g\", \"mesh\": 0, \"scale\": [4, 4, 4]}]", "[0]");
	fx_write(d, "d.wad.json",
		"{\"name\": \"d\", \"layers\": [\"t.gltf\"],\n"
		" \"bake\": {\"rays\": 32, \"surfel_spacing\": 0.25, \"bounces\": 1},\n"
		" \"gi_volumes\": [{\"name\": \"v\", \"translation\": [1, 1, 1], \"scale\": [2, 2, 2]}]}\n");
	run_result *r = run(d, "devices");
	CHECK(r->code == 0);
	CHECK_CONTAINS(r->out, "cpu: the reference baker");
	CHECK_CONTAINS(r->out, "(cpu), Vulkan 1.");
	CHECK_CONTAINS(r->out, "auto: cpu (the Vulkan device, ");
	r = run(d, "build d.wad.json -o cpu --device cpu");
	CHECKF(r->code == 0, "%s", r->err);
	r = run(d, "build d.wad.json -o vk --device vulkan");
	CHECKF(r->code == 0, "%s", r->err);
	double e[2][3];
	for (int k = 0; k < 2; k++) {
		r = run(d, k ? "sample vk 1 1.5 0.5 --normal 0 1 0" : "sample cpu 1 1.5 0.5 --normal 0 1 0");
		CHECKF(r->code == 0, "%s", r->err);
		e[k][0] = field3(r->out, "sky_visibility: ", 0);
		r = run(d, k ? "inspect vk/d/v.kvol" : "inspect cpu/d/v.kvol");
		e[k][1] = 0;
	}
	printf("sky irradiance cpu %.5f vulkan %.5f\n", e[0][0], e[1][0]);
	CHECK_NEAR(e[1][0], e[0][0], 0.01 * fabs(e[0][0]) + 1e-6);
	r = run(d, "inspect cpu/d/v.kvol");
	char kc[80] = "", kv[80] = "";
	const char *p = strstr(r->out, "key: ");
	if (p)
		sscanf(p, "key: %64s", kc);
	r = run(d, "inspect vk/d/v.kvol");
	p = strstr(r->out, "key: ");
	if (p)
		sscanf(p, "key: %64s", kv);
	CHECK(kc[0] && kv[0] && strcmp(kc, kv) != 0);
	r = run(d, "build d.wad.json -o x --device gpu");
	CHECK(r->code == 2);
}

/* The sample world: counts computed independently by scripts/gen_sample_world.py (WORLD.md). */
static void test_sample_world(void)
{
	const char *src = getenv("KILN_SOURCE_DIR");
	char args[4096];
	snprintf(args, sizeof args, "check '%s/manifests/forest/forest.wad.json'", src ? src : ".");
	run_result *r = run(fx_tmpdir(), args);
	CHECKF(r->code == 0, "%s", r->err);
	const char *want[] = {"wads: 2 (forest, house)\n", "manifests: 5\n", "layers: 8\n", "scene files: 14\n",
		"unique meshes: 138\n", "instances: 201\n", "triangles: 1075803\n", "lights: 6\n", "volumes: 4\n"};
	for (size_t i = 0; i < sizeof want / sizeof want[0]; i++)
		CHECK_CONTAINS(r->out, want[i]);
}

int main(void)
{
	test_sample_world();
	test_interrupt();
	test_devices();
	test_help();
	test_check_graph_query();
	test_bake_sample();
	return test_finish();
}
