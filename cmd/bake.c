/* bake.c - `kiln bake`: bake GI volumes now (no cache; `kiln build` is the incremental one). */
#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "cmd.h"
#include "pipeline/bake.h"
#include "pipeline/vk.h"
#include "pipeline/bake_vk.h"
#include "pipeline/blend.h"
#include "pipeline/deps.h"
#include "pipeline/gather.h"
#include "pipeline/key.h"
#include "pipeline/output.h"
#include "pipeline/volbake.h"
#include "pipeline/progress.h"

static const char help[] =
	"usage: kiln bake [options] WAD...\n"
	"\n"
	"Bakes the GI volumes of the world (the wads and their stacked wads) with the CPU\n"
	"reference baker and writes OUT/<wad>/<volume>.kvol, its KTX2 textures and EXR debug\n"
	"slices, OUT/<wad>/index.json and OUT/<wad>/sky.json. Ctrl-C stops cleanly: files are\n"
	"only written whole, after a volume's bake completes.\n"
	"\n"
	"  -o, --out DIR          output directory (default: out)\n"
	"  --volume NAME          bake only this volume (wad/volume, or volume when unique);\n"
	"                         repeatable\n"
	"  --rays N               ray directions, overriding the settings\n"
	"  --device auto|cpu|vulkan  baker backend (default auto: Vulkan where a GPU can bake,\n"
	"                         else the CPU; which one goes to stderr)\n"
	"  --threads N            worker threads (default: all cores); output bytes do not depend\n"
	"                         on it\n"
	"  --root DIR, --allow-outside-root   as for kiln check\n"
	"  -q, --quiet            no progress\n";

static volatile sig_atomic_t g_cancel;
static void on_sigint(int sig) { (void)sig; g_cancel = 1; }

typedef struct progress {
	const char *id;
	uint32_t index, total;
	bool tty, quiet;
	uint32_t bounces;
	struct timespec start, last;
	int last_pct;
} progress;

static double since(const struct timespec *a)
{
	struct timespec b;
	clock_gettime(CLOCK_MONOTONIC, &b);
	return (double)(b.tv_sec - a->tv_sec) + 1e-9 * (double)(b.tv_nsec - a->tv_nsec);
}

/* Progress of one bake: the stage names from the baker; time left from the fraction of
 * direction passes done, which is what the bake's time is proportional to. */
static void on_progress(void *user, const char *stage, uint64_t done, uint64_t total)
{
	progress *p = user;
	if (p->quiet || total == 0)
		return;
	double el = since(&p->start);
	double frac = kp_bake_fraction(stage, done, total, p->bounces);
	int pct = (int)((double)done / (double)total * 100);
	if (p->tty) {
		if (since(&p->last) < 0.1 && done != total)
			return;
		clock_gettime(CLOCK_MONOTONIC, &p->last);
		char left[32] = "";
		if (frac > 0.02 && frac < 1)
			snprintf(left, sizeof left, "  %.0f s left", el / frac * (1 - frac));
		fprintf(stderr, "\r\033[K[%u/%u] bake %s  %s %llu/%llu%s", p->index, p->total, p->id, stage,
			(unsigned long long)done, (unsigned long long)total, left);
	} else if (done > 0 && (pct / 25 != p->last_pct / 25 || done == total)) {
		p->last_pct = pct;
		fprintf(stderr, "[%u/%u] bake %s  %s %llu/%llu  %.1f s\n", p->index, p->total, p->id, stage,
			(unsigned long long)done, (unsigned long long)total, el);
	}
}

/* What --device auto picks: Vulkan on a GPU, else the CPU baker. A CPU implementation of
 * Vulkan (lavapipe) bakes the same numbers several times slower than the CPU baker on the same
 * cores, so auto does not take it. why gets the choice in words. */
bool kc_auto_device(char *why, size_t n)
{
	kp_vk_device_info dev[8];
	uint32_t count = 0;
	kf_error verr;
	const char *gpu = NULL, *cpu_vk = NULL;
	if (kp_vk_list_devices(dev, 8, &count, &verr) == 0) {
		/* the device a Vulkan bake would open (vk.h ranks them), when it is a GPU */
		int best = kp_vk_best_device(dev, count < 8 ? count : 8);
		if (best >= 0 && strcmp(dev[best].type, "cpu") != 0)
			gpu = dev[best].name;
		else if (best >= 0)
			cpu_vk = dev[best].name;
	}
	if (gpu)
		snprintf(why, n, "vulkan (%s)", gpu);
	else if (cpu_vk)
		snprintf(why, n, "cpu (the Vulkan device, %s, runs on the CPU; --device vulkan uses it)", cpu_vk);
	else
		snprintf(why, n, "cpu (no Vulkan device)");
	return gpu != NULL;
}

int kc_cmd_bake(int argc, char **argv)
{
	kc_world_args wa = {0};
	wa.wads = calloc((size_t)argc, sizeof *wa.wads);
	const char **only = calloc((size_t)argc, sizeof *only);
	int only_count = 0, bad = 0;
	const char *out_dir = "out";
	uint32_t rays = 0, threads = 0;
	bool quiet = false;
	const char *device = "auto";
	for (int i = 1; i < argc; i++) {
		const char *a = argv[i];
		if (kc_is_help(a)) {
			fputs(help, stdout);
			free(wa.wads);
			free(only);
			return KC_EXIT_OK;
		}
		if (kc_world_arg(argc, argv, &i, &wa, &bad))
			continue;
		if ((strcmp(a, "-o") == 0 || strcmp(a, "--out") == 0) && i + 1 < argc)
			out_dir = argv[++i];
		else if (strcmp(a, "--device") == 0 && i + 1 < argc) {
			device = argv[++i];
			if (strcmp(device, "auto") && strcmp(device, "cpu") && strcmp(device, "vulkan")) {
				fprintf(stderr, "kiln bake: --device needs auto, cpu or vulkan, got '%s'\n", device);
				bad = 1;
			}
		} else if (strcmp(a, "--volume") == 0 && i + 1 < argc)
			only[only_count++] = argv[++i];
		else if ((strcmp(a, "--rays") == 0 || strcmp(a, "--threads") == 0) && i + 1 < argc) {
			char *end;
			long v = strtol(argv[i + 1], &end, 10);
			if (*end || v < (strcmp(a, "--rays") == 0 ? 1 : 0) || v > 65536) {
				fprintf(stderr, "kiln bake: %s needs a number, got '%s'\n", a, argv[i + 1]);
				bad = 1;
			}
			if (strcmp(a, "--rays") == 0)
				rays = (uint32_t)v;
			else
				threads = (uint32_t)v;
			i++;
		} else if (strcmp(a, "-q") == 0 || strcmp(a, "--quiet") == 0)
			quiet = true;
		else if (a[0] == '-') {
			fprintf(stderr, "kiln bake: unknown option '%s' (kiln bake --help)\n", a);
			bad = 1;
		} else
			wa.wads[wa.wad_count++] = a;
	}
	if (bad || wa.wad_count == 0) {
		if (!bad)
			fputs(help, stderr);
		free(wa.wads);
		free(only);
		return KC_EXIT_USAGE;
	}
	kp_world w;
	int rc = kc_load_world(&wa, &w);
	free(wa.wads);
	if (rc) {
		free(only);
		return rc;
	}
	/* the backend is part of every volume's key: pick it before the keys */
	bool use_vk = strcmp(device, "vulkan") == 0;
	if (strcmp(device, "auto") == 0) {
		char why[512];
		use_vk = kc_auto_device(why, sizeof why);
		if (!quiet)
			fprintf(stderr, "kiln bake: device auto: %s\n", why);
	} else if (!quiet) {
		fprintf(stderr, "kiln bake: device %s\n", device);
	}
	kp_index ix;
	kp_index_build(&w, &ix);
	/* selection */
	bool *sel = calloc(w.volume_count + 1, sizeof *sel);
	for (int k = 0; k < only_count; k++) {
		int found = 0;
		for (uint32_t v = 0; v < w.volume_count; v++) {
			char id[1200];
			kc_volume_id(&w, v, id, sizeof id);
			if (strcmp(id, only[k]) == 0 || strcmp(w.volumes[v].name, only[k]) == 0) {
				sel[v] = true;
				found++;
			}
		}
		if (found == 0 || (found > 1 && !strchr(only[k], '/'))) {
			fprintf(stderr, "kiln bake: %s volume '%s'%s\n", found ? "ambiguous" : "no", only[k],
				found ? ": name it as wad/volume" : " (kiln graph lists them)");
			rc = KC_EXIT_USAGE;
		}
	}
	free(only);
	if (only_count == 0)
		for (uint32_t v = 0; v < w.volume_count; v++)
			sel[v] = true;
	/* keys, higher priorities first (a lower one's key holds theirs) */
	kp_hash *keys = calloc(w.volume_count + 1, sizeof *keys);
	uint32_t *order = malloc((w.volume_count + 1) * sizeof *order);
	for (uint32_t v = 0; v < w.volume_count; v++)
		order[v] = v;
	for (uint32_t i = 1; i < w.volume_count; i++)
		for (uint32_t j = i; j > 0 && w.volumes[order[j - 1]].def.priority < w.volumes[order[j]].def.priority; j--) {
			uint32_t t = order[j]; order[j] = order[j - 1]; order[j - 1] = t;
		}
	for (uint32_t i = 0; i < w.volume_count; i++) {
		uint32_t v = order[i];
		kp_volume_deps d;
		kp_volume_deps_compute(&w, &ix, v, &d);
		kp_hash *dk = malloc((d.volume_count + 1) * sizeof *dk);
		for (uint32_t k = 0; k < d.volume_count; k++)
			dk[k] = keys[d.volumes[k]];
		kp_volume_key key;
		kp_volume_key_compute(&w, &ix, v, use_vk ? "vulkan" : "cpu", dk, d.volume_count, &key);
		keys[v] = key.key;
		free(dk);
		kp_volume_deps_free(&d);
	}
	struct sigaction sa = {0};
	sa.sa_handler = on_sigint;
	sigaction(SIGINT, &sa, NULL);
	sigaction(SIGTERM, &sa, NULL);
	uint32_t total = 0, done = 0;
	for (uint32_t v = 0; v < w.volume_count; v++)
		total += sel[v];
	for (uint32_t i = 0; i < w.volume_count && rc == 0; i++) {
		uint32_t v = order[i];
		if (!sel[v])
			continue;
		char id[1200];
		kc_volume_id(&w, v, id, sizeof id);
		kf_error err = {0};
		progress pr = {.id = id, .index = ++done, .total = total, .tty = isatty(2), .quiet = quiet,
			.last_pct = -100};
		clock_gettime(CLOCK_MONOTONIC, &pr.start);
		const kp_volume *vol = &w.volumes[v];
		pr.bounces = vol->bake.bounces;
		kp_bake_options bo = kp_volume_bake_options(vol);
		if (rays)
			bo.rays = rays;
		bo.threads = threads;
		bo.progress = on_progress;
		bo.progress_user = &pr;
		bo.cancel = &g_cancel;
		kp_hash key = keys[v];
		if (rays && rays != vol->bake.rays) {
			/* an override makes a different bake: say so in the stored key */
			kp_hasher h;
			kp_hasher_init(&h);
			kp_hasher_hash(&h, "key", &keys[v]);
			kp_hasher_u64(&h, "rays", rays);
			key = kp_hasher_final(&h);
		}
		/* offline blending: the overlap takes the higher-priority volumes' baked result (they
		 * bake first: order is by priority) */
		kp_volume_deps bd;
		kp_volume_deps_compute(&w, &ix, v, &bd);
		char (*bp)[4096] = malloc((bd.volume_count + 1) * sizeof *bp);
		const char **bpp = malloc((bd.volume_count + 1) * sizeof *bpp);
		uint32_t bn = 0;
		for (uint32_t k = 0; k < bd.volume_count; k++) {
			kp_output_path(&w, bd.volumes[k], out_dir, "kvol", bp[bn], sizeof bp[bn]);
			if (access(bp[bn], R_OK) != 0) {
				fprintf(stderr, "kiln: warning: %s: not blended with %s, which is not baked\n", id, bp[bn]);
				continue;
			}
			bpp[bn] = bp[bn];
			bn++;
		}
		/* gather, grid (uniform or variable resolution), bake, blend, encode:
		 * pipeline/volbake.h */
		kp_volume_bake vb;
		int brc = kp_volume_bake_run(&w, &ix, v, use_vk ? kp_bake_vk : kp_bake_cpu, &bo, bpp, bn,
			&key, &vb, &err);
		free(bpp);
		free(bp);
		kp_volume_deps_free(&bd);
		if (pr.tty && !quiet)
			fprintf(stderr, "\r\033[K");
		if (brc != 0) {
			rc = kc_report(&err);
			break;
		}
		kp_bake_stats st = vb.stats;
		kf_volume_stats vs = {0};
		int64_t bytes = kp_output_write_volume(&w, v, &vb.vol, vb.sh, out_dir, &vs, &err);
		char res[256], leak[256];
		kp_volume_bake_describe(&vb, res, sizeof res);
		bool leaks = kp_volume_bake_leaks(&vb, leak, sizeof leak);
		kp_volume_bake_free(&vb);
		if (bytes < 0) {
			rc = kc_report(&err);
			break;
		}
		printf("baked %s: %s, %llu surfels, %llu directions, %.2f s; "
			"SH %llu -> %llu bytes (%.1f%%), irradiance error max %.4g rms %.4g (max %.4g)\n",
			id, res, (unsigned long long)st.surfels,
			(unsigned long long)st.directions, st.seconds, (unsigned long long)vs.bytes_float,
			(unsigned long long)vs.bytes_stored,
			vs.bytes_float ? 100.0 * (double)vs.bytes_stored / (double)vs.bytes_float : 0.0,
			vs.max_error, vs.rms_error, vs.max_irradiance);
		fflush(stdout);
		if (leaks)
			fprintf(stderr, "kiln: warning: %s: %s\n", id, leak);
	}
	if (rc == 0) {
		for (uint32_t wi = 0; wi < w.wad_count && rc == 0; wi++) {
			kf_error err = {0};
			if (kp_output_write_wad(&w, wi, keys, out_dir, &err) != 0)
				rc = kc_report(&err);
		}
	}
	if (g_cancel && rc == 0)
		rc = KC_EXIT_INTERRUPTED;
	free(order);
	free(keys);
	free(sel);
	kp_index_free(&ix);
	kp_world_free(&w);
	return rc;
}

/* `kiln devices`: the Vulkan devices the loader sees and whether kiln can bake on them. */
int kc_cmd_devices(int argc, char **argv)
{
	if (argc > 1 && kc_is_help(argv[1])) {
		fputs("usage: kiln devices\n\nLists the Vulkan devices kiln sees (name, type, Vulkan "
			"version, key limits)\nand which one `kiln bake --device auto` would use; the CPU "
			"baker is always there.\n", stdout);
		return KC_EXIT_OK;
	}
	kp_vk_device_info dev[16];
	uint32_t n = 0;
	kf_error err = {0};
	if (kp_vk_list_devices(dev, 16, &n, &err) != 0) {
		printf("cpu: the reference baker\nvulkan: none (%s)\n", err.msg);
		return KC_EXIT_OK;
	}
	printf("cpu: the reference baker\n");
	if (n == 0)
		printf("vulkan: no devices\n");
	for (uint32_t i = 0; i < n && i < 16; i++) {
		const kp_vk_device_info *d = &dev[i];
		printf("vulkan %u: %s (%s), Vulkan %u.%u.%u\n", i, d->name, d->type,
			VK_API_VERSION_MAJOR(d->api_version), VK_API_VERSION_MINOR(d->api_version),
			VK_API_VERSION_PATCH(d->api_version));
		printf("  maxStorageBufferRange %llu, shared memory %u B, workgroup invocations %u, "
			"workgroup count %u x %u x %u, storage buffers per stage %u, subgroup %u\n",
			(unsigned long long)d->max_storage_buffer_range, d->max_shared_memory,
			d->max_workgroup_invocations, d->max_workgroup_count[0], d->max_workgroup_count[1],
			d->max_workgroup_count[2], d->max_storage_buffers_per_stage, d->subgroup_size);
		printf("  %s%s\n", d->suitable ? "can bake" : "cannot bake: ", d->suitable ? "" : d->why_not);
	}
	char why[512];
	kc_auto_device(why, sizeof why);
	printf("auto: %s\n", why);
	return KC_EXIT_OK;
}
