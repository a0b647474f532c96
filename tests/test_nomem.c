/* test_nomem.c - out of memory at every allocation of a small load, bake and build.
 *
 * The policy (pipeline/README.md, "Out of memory"): every allocation is checked, a failure is
 * KF_ERR_NOMEM naming what was being allocated, nothing is left half written, and nothing
 * leaks. The oracle is a clean run of the same world: for every N, the Nth allocation (counted
 * by formats/alloc.c, jansson's included) is made to fail once, and then
 *  - the call that hit it returns an error with id KF_ERR_NOMEM and "out of memory" in its
 *    message (a result that pretends success after a failed allocation fails the test);
 *  - every file in OUT is byte-identical to the clean run's file of that name (an output is
 *    there whole or not at all), and no temporary is left;
 *  - a second build into the same OUT, without failures, succeeds and leaves OUT equal to the
 *    clean run's (the failure corrupted no build state: log, stat cache, cache, entries);
 *    under AddressSanitizer (KILN_ASAN) after every fourth N, to keep the suite's time;
 *  - under AddressSanitizer, LeakSanitizer reports any allocation a failure path forgot.
 * Builds run with one job and one core, so the order of allocations is the same every run.
 * tinygltf allocates with operator new, outside this count (its std::bad_alloc is caught in
 * formats/gltf.cpp). */
#include <dirent.h>
#include <errno.h>
#include <ftw.h>
#include <stdint.h>
#include <sys/stat.h>
#include <time.h>

#include "test.h"
#include "world_fixture.h"

#include "formats/alloc.h"
#include "pipeline/bake/gather.h"
#include "pipeline/build/build.h"
#include "pipeline/world/index.h"
#include "pipeline/world/world.h"

/* ---- the world: a closed room lit by a lamp, a prefab placed twice, two overlapping
 * volumes of different priority (so one blends with the other), one of them with variable
 * resolution, a reflection probe in the first ---- */

static void write_world(const char *dir)
{
	fx_room_gltf(dir, "room.gltf", 2.0f);
	fx_gltf(dir, "prefabs/tri.gltf", "[{\"name\": \"tri\", \"mesh\": 0}]", "[0]");
	fx_write(dir, "lamp.gltf",
		"{\"asset\": {\"version\": \"2.0\"},\n"
		" \"extensionsUsed\": [\"KHR_lights_punctual\"],\n"
		" \"extensions\": {\"KHR_lights_punctual\": {\"lights\": [\n"
		"   {\"type\": \"point\", \"color\": [1, 0.9, 0.8], \"intensity\": 30, \"range\": 6}]}},\n"
		" \"nodes\": [{\"name\": \"lamp\", \"translation\": [0, 1.2, 0],\n"
		"   \"extensions\": {\"KHR_lights_punctual\": {\"light\": 0}}},\n"
		"  {\"name\": \"p_hi\", \"translation\": [0.2, 0.5, 0.1], \"extras\": {\"kiln\": {\"reflection_probe\": {\"resolution\": 4, \"box\": true}}}}],\n"
		" \"scenes\": [{\"nodes\": [0, 1]}], \"scene\": 0}\n");
	fx_write(dir, "w.wad.json",
		"{\n"
		"  \"name\": \"w\",\n"
		"  \"layers\": [\"room.gltf\", \"lamp.gltf\"],\n"
		"  \"refnodes\": [\n"
		"    {\"name\": \"t1\", \"ref\": \"prefabs/tri.gltf\", \"translation\": [-1, -1.5, 0]},\n"
		"    {\"name\": \"t2\", \"ref\": \"prefabs/tri.gltf\", \"translation\": [0.5, -1.5, 0.5]}\n"
		"  ],\n"
		"  \"gi_volumes\": [\n"
		"    {\"name\": \"hi\", \"priority\": 1, \"translation\": [0.5, 0, 0],\n"
		"     \"scale\": [1, 1, 1], \"voxel_size\": 1.0},\n"
		"    {\"name\": \"lo\", \"translation\": [0, 0, 0], \"scale\": [1.5, 1.5, 1.5],\n"
		"     \"voxel_size\": 0.75, \"variable_resolution\": true, \"indirection_cell\": 1.5}\n"
		"  ],\n"
		"  \"bake\": {\"rays\": 8, \"final_gather_rays\": 8, \"surfel_spacing\": 0.6,\n"
		"           \"bounces\": 1, \"margin\": 0.5}\n"
		"}\n");
}

/* ---- OUT as a list of files (outside .kiln/) with their bytes ---- */

typedef struct file { char *rel; uint8_t *data; size_t size; } file;
typedef struct tree { file *f; size_t n; int temps; } tree;

static void tree_add(tree *t, const char *rel, const char *path)
{
	FILE *fp = fopen(path, "rb");
	REQUIRE(fp);
	fseek(fp, 0, SEEK_END);
	long sz = ftell(fp);
	fseek(fp, 0, SEEK_SET);
	file f = {strdup(rel), malloc((size_t)sz + 1), (size_t)sz};
	REQUIRE(f.rel && f.data && fread(f.data, 1, f.size, fp) == f.size);
	fclose(fp);
	t->f = realloc(t->f, (t->n + 1) * sizeof *t->f);
	REQUIRE(t->f);
	t->f[t->n++] = f;
}

/* Walks dir; state under .kiln/ is only checked for temporaries. */
static void tree_walk(tree *t, const char *root, const char *rel, bool state)
{
	char path[4096];
	snprintf(path, sizeof path, "%s%s%s", root, *rel ? "/" : "", rel);
	DIR *d = opendir(path);
	if (!d)
		return;
	struct dirent *e;
	while ((e = readdir(d))) {
		if (!strcmp(e->d_name, ".") || !strcmp(e->d_name, ".."))
			continue;
		char r[4096], p[8192];
		snprintf(r, sizeof r, "%s%s%s", rel, *rel ? "/" : "", e->d_name);
		snprintf(p, sizeof p, "%s/%s", root, r);
		struct stat st;
		if (lstat(p, &st) != 0)
			continue;
		if (strstr(e->d_name, ".tmp."))
			t->temps++;
		bool in_state = state || !strcmp(r, ".kiln");
		if (S_ISDIR(st.st_mode))
			tree_walk(t, root, r, in_state);
		else if (!in_state)
			tree_add(t, r, p);
	}
	closedir(d);
}

static void tree_free(tree *t)
{
	for (size_t i = 0; i < t->n; i++) {
		free(t->f[i].rel);
		free(t->f[i].data);
	}
	free(t->f);
	memset(t, 0, sizeof *t);
}

static const file *tree_find(const tree *t, const char *rel)
{
	for (size_t i = 0; i < t->n; i++)
		if (!strcmp(t->f[i].rel, rel))
			return &t->f[i];
	return NULL;
}

/* Every file of OUT is the reference's (whole == true: and every reference file is there). */
static bool tree_matches(const char *out, const tree *ref, bool whole, const char *when, uint64_t n)
{
	tree t = {0};
	tree_walk(&t, out, "", false);
	bool ok = t.temps == 0;
	if (!ok)
		fprintf(stderr, "%s N=%llu: %d temporaries left in %s\n", when, (unsigned long long)n, t.temps, out);
	for (size_t i = 0; i < t.n; i++) {
		const file *r = tree_find(ref, t.f[i].rel);
		/* a wad whose volume failed (out of memory) gets an index saying so, where that
		 * volume has no outputs (tests/scenario/t0011 checks its content): not a partial file */
		size_t rl = strlen(t.f[i].rel);
		if (r && rl >= 10 && !strcmp(t.f[i].rel + rl - 10, "index.json") &&
			memmem(t.f[i].data, t.f[i].size, "\"state\": \"failed\"", 17))
			continue;
		if (!r || r->size != t.f[i].size || memcmp(r->data, t.f[i].data, r->size) != 0) {
			fprintf(stderr, "%s N=%llu: %s %s\n", when, (unsigned long long)n, t.f[i].rel,
				r ? "differs from the clean run's" : "is not an output of the clean run");
			ok = false;
		}
	}
	if (whole && t.n != ref->n) {
		fprintf(stderr, "%s N=%llu: %zu files, the clean run has %zu\n", when,
			(unsigned long long)n, t.n, ref->n);
		ok = false;
	}
	tree_free(&t);
	return ok;
}

static int rm_one(const char *path, const struct stat *st, int flag, struct FTW *ftw)
{
	(void)st; (void)flag; (void)ftw;
	return remove(path) == 0 || errno == ENOENT ? 0 : -1;
}

static void rm_rf(const char *path)
{
	REQUIRE(nftw(path, rm_one, 16, FTW_DEPTH | FTW_PHYS) == 0 || errno == ENOENT);
}

/* ---- builds ---- */

typedef struct events { int failed, failed_nomem; char msg[2048]; } events;

static void on_event(void *user, const kp_build_event *ev)
{
	events *e = user;
	if (ev->kind != KP_BUILD_FAILED)
		return;
	e->failed++;
	if (ev->err && ev->err->id == KF_ERR_NOMEM)
		e->failed_nomem++;
	if (ev->err)
		snprintf(e->msg, sizeof e->msg, "%s", ev->err->msg);
}

static const char *g_wad;

static int build(kp_world *w, const char *out, const char *cache, kp_build_result *res,
	events *ev, kf_error *err)
{
	kp_build_options opt = {
		.out_dir = out, .cache_dir = cache, .jobs = 1, .cores = 1, .keep_going = true,
		.wads = &g_wad, .wad_count = 1, .event = on_event, .user = ev,
	};
	memset(ev, 0, sizeof *ev);
	memset(res, 0, sizeof *res);
	return kp_build_run(w, &opt, res, err);
}

/* A build that hit the injected failure reports it: -1 with KF_ERR_NOMEM, or 1 with the
 * failed targets' errors KF_ERR_NOMEM. */
static bool reported(int rc, const kp_build_result *res, const events *ev, const kf_error *err)
{
	if (rc < 0)
		return err->id == KF_ERR_NOMEM && strstr(err->msg, "out of memory");
	return rc == 1 && res->failed > 0 && ev->failed == ev->failed_nomem &&
		strstr(ev->msg, "out of memory");
}

int main(void)
{
	/* on tmpfs where there is one: every build fsyncs its outputs, thousands of builds here */
	static char dir[64] = "/dev/shm/kiln-nomem-XXXXXX";
	struct stat sst;
	if (stat("/dev/shm", &sst) != 0 || !S_ISDIR(sst.st_mode) || !mkdtemp(dir))
		snprintf(dir, sizeof dir, "%s", fx_tmpdir());
	write_world(dir);
	static char wad[256], out[256], ref_out[256], cache[256];
	snprintf(wad, sizeof wad, "%s/w.wad.json", dir);
	snprintf(out, sizeof out, "%s/out", dir);
	snprintf(ref_out, sizeof ref_out, "%s/ref", dir);
	snprintf(cache, sizeof cache, "%s/ref/.kiln/cache", dir);
	g_wad = wad;
	const char *m[1] = {wad};
	kp_world_options wopt = {.root = dir};

	/* the clean run, counting allocations */
	kf_error err = {0};
	kp_world w;
	uint64_t c0 = kf_alloc_calls();
	REQUIRE(kp_world_load(m, 1, &wopt, &w, &err) == 0);
	uint64_t load_calls = kf_alloc_calls() - c0;
	kp_build_result res;
	events ev;
	c0 = kf_alloc_calls();
	int rc = build(&w, ref_out, NULL, &res, &ev, &err);
	uint64_t build_calls = kf_alloc_calls() - c0;
	CHECKF(rc == 0 && res.baked == 2, "clean build: rc %d, %u baked: %s", rc, res.baked, err.msg);
	tree ref = {0};
	tree_walk(&ref, ref_out, "", false);
	CHECKF(ref.n >= 4, "the clean run wrote %zu files", ref.n);
	c0 = kf_alloc_calls();
	rc = build(&w, out, cache, &res, &ev, &err);
	uint64_t cached_calls = kf_alloc_calls() - c0;
	CHECKF(rc == 0 && res.cached == 2, "cached build: rc %d, %u cached", rc, res.cached);
	CHECK(tree_matches(out, &ref, true, "cached build", 0));
	rm_rf(out);
	printf("allocations: load %llu, bake and build %llu, build from the cache %llu\n",
		(unsigned long long)load_calls, (unsigned long long)build_calls,
		(unsigned long long)cached_calls);
	REQUIRE(load_calls > 0 && build_calls > 0 && cached_calls > 0);

	/* loading: every N */
	int load_bad = 0;
	for (uint64_t n = 1;; n++) {
		kp_world lw;
		kf_error e = {0};
		kf_alloc_fail_nth(n);
		int lrc = kp_world_load(m, 1, &wopt, &lw, &e);
		bool fired = kf_alloc_fired();
		kf_alloc_fail_nth(0);
		kp_world_free(&lw);
		if (!fired) {
			CHECKF(lrc == 0, "load, no failure injected at N=%llu: %s", (unsigned long long)n, e.msg);
			break;
		}
		if (lrc == 0 || e.id != KF_ERR_NOMEM || !strstr(e.msg, "out of memory")) {
			if (load_bad++ < 20)
				fprintf(stderr, "load N=%llu: rc %d, error '%s' (%s)\n", (unsigned long long)n,
					lrc, e.msg, kf_error_name(e.id));
		}
	}
	CHECKF(load_bad == 0, "%d of %llu loads mishandled a failed allocation", load_bad,
		(unsigned long long)load_calls);

	/* loading from scene summaries (pipeline/world/scenecache.h), and the triangles a gather
	 * reads from the files then (kp_world_scene_data): every N; a failed read is not
	 * remembered, so the gather after it, nothing failing, succeeds */
	static char scenes[256];
	snprintf(scenes, sizeof scenes, "%s/scenes", dir);
	REQUIRE(mkdir(scenes, 0777) == 0);
	struct timespec settle = {0, 60000000};
	nanosleep(&settle, NULL);
	kp_world_options sopt = {.root = dir, .scene_cache = scenes, .scene_settle_ns = 20000000};
	{
		kp_world sw;
		REQUIRE(kp_world_load(m, 1, &sopt, &sw, &err) == 0 && kp_world_scene_cache_save(&sw, &err) == 0);
		kp_world_free(&sw);
	}
	int sum_bad = 0, gather_bad = 0;
	uint64_t sum_tried = 0, gather_tried = 0;
	for (uint64_t n = 1;; n++) {
		kp_world lw;
		kf_error e = {0};
		kf_alloc_fail_nth(n);
		int lrc = kp_world_load(m, 1, &sopt, &lw, &e);
		bool fired = kf_alloc_fired();
		kf_alloc_fail_nth(0);
		if (!fired) {
			uint32_t summarised = 0;
			for (uint32_t i = 0; i < lw.file_count; i++)
				summarised += lw.files[i].summary;
			CHECKF(lrc == 0 && summarised >= 3, "load from summaries: rc %d, %u summarised: %s", lrc,
				summarised, e.msg);
			kp_world_free(&lw);
			break;
		}
		sum_tried++;
		kp_world_free(&lw);
		if ((lrc == 0 || e.id != KF_ERR_NOMEM || !strstr(e.msg, "out of memory")) && sum_bad++ < 20)
			fprintf(stderr, "load from summaries N=%llu: rc %d, error '%s'\n", (unsigned long long)n, lrc, e.msg);
	}
	for (uint64_t n = 1;; n++) {
		kp_world lw;
		kp_index ix;
		kf_error e = {0};
		REQUIRE(kp_world_load(m, 1, &sopt, &lw, &e) == 0 && kp_index_build(&lw, &ix, &e) == 0);
		kp_bake_scene sc;
		kf_alloc_fail_nth(n);
		int grc = kp_gather_scene(&lw, &ix, 0, &sc, &e);
		bool fired = kf_alloc_fired();
		kf_alloc_fail_nth(0);
		if (grc == 0)
			kp_bake_scene_free(&sc);
		if (fired) {
			gather_tried++;
			kf_error e2 = {0};
			int again = kp_gather_scene(&lw, &ix, 0, &sc, &e2);
			if (again == 0)
				kp_bake_scene_free(&sc);
			if ((grc == 0 || e.id != KF_ERR_NOMEM || again != 0) && gather_bad++ < 20)
				fprintf(stderr, "gather from summaries N=%llu: rc %d '%s', again %d '%s'\n",
					(unsigned long long)n, grc, e.msg, again, e2.msg);
		} else
			CHECKF(grc == 0, "gather from summaries: %s", e.msg);
		kp_index_free(&ix);
		kp_world_free(&lw);
		if (!fired)
			break;
	}
	printf("from summaries: %llu failed allocations in the load, %llu in the gather\n",
		(unsigned long long)sum_tried, (unsigned long long)gather_tried);
	CHECKF(sum_bad == 0 && sum_tried > 0, "load from summaries: %d of %llu mishandled", sum_bad,
		(unsigned long long)sum_tried);
	CHECKF(gather_bad == 0 && gather_tried > 0, "gather from summaries: %d of %llu mishandled",
		gather_bad, (unsigned long long)gather_tried);

	/* building (a bake into an empty OUT, then from the reference's cache): every N */
	for (int phase = 0; phase < 2; phase++) {
		const char *pcache = phase ? cache : NULL;
		const char *what = phase ? "build from the cache" : "bake and build";
		int bad = 0, partial = 0, broken = 0;
		uint64_t tried = 0;
		for (uint64_t n = 1;; n++) {
			rm_rf(out);
			kf_error e = {0};
			kf_alloc_fail_nth(n);
			int brc = build(&w, out, pcache, &res, &ev, &e);
			bool fired = kf_alloc_fired();
			kf_alloc_fail_nth(0);
			if (!fired) {
				CHECKF(brc == 0, "%s, no failure injected at N=%llu: %s", what, (unsigned long long)n, e.msg);
				break;
			}
			tried++;
			if (!reported(brc, &res, &ev, &e) && bad++ < 20)
				fprintf(stderr, "%s N=%llu: rc %d, %u failed, error '%s' / '%s'\n", what,
					(unsigned long long)n, brc, res.failed, e.msg, ev.msg);
			if (!tree_matches(out, &ref, false, what, n))
				partial++;
			/* the same OUT again, nothing failing: the state the failure left is sound (under
			 * ASan, KILN_ASAN, after every fourth N: the failures themselves are all checked) */
			if (getenv("KILN_ASAN") && n % 4 != 1)
				continue;
			kf_error e2 = {0};
			int rrc = build(&w, out, pcache, &res, &ev, &e2);
			if (rrc != 0 || !tree_matches(out, &ref, true, "rebuild after", n)) {
				if (broken++ < 20)
					fprintf(stderr, "%s N=%llu: the rebuild after it: rc %d: %s %s\n", what,
						(unsigned long long)n, rrc, e2.msg, ev.msg);
			}
		}
		printf("%s: %llu failed allocations tried\n", what, (unsigned long long)tried);
		CHECKF(bad == 0, "%s: %d of %llu failures not reported as out of memory", what, bad,
			(unsigned long long)tried);
		CHECKF(partial == 0, "%s: %d failures left a partial or wrong file", what, partial);
		CHECKF(broken == 0, "%s: %d failures left a state the next build could not finish from",
			what, broken);
	}

	tree_free(&ref);
	kp_world_free(&w);
	rm_rf(dir);
	return test_finish();
}
