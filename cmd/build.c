/* build.c - `kiln build` (incremental, cached), `kiln bake` (the same build forced, without
 * the cache), `kiln clean`, `kiln gc`. The engine is pipeline/build/build.h; this file parses
 * options, prints and chooses exit codes. */
#include <dirent.h>
#include <errno.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "cmd/cmd.h"
#include "cmd/report.h"
#include "cmd/remote.h"
#include "formats/alloc.h"
#include "pipeline/build/build.h"
#include "pipeline/build/cache.h"
#include "pipeline/build/lock.h"
#include "pipeline/build/planstate.h"
#include "pipeline/build/shard.h"

static const char build_help[] =
	"usage: kiln build [WAD...] [options]\n"
	"\n"
	"Brings the baked GI of the wads up to date in OUT: every GI volume is a target, rebuilt\n"
	"when, and only when, its key (the content that reaches it, settings, baker version,\n"
	"higher-priority overlapping volumes) changes; outputs made before come from the cache.\n"
	"With no WAD, the wads of the last build in OUT.\n"
	"\n"
	"  -j N                 bake N volumes at a time (default 1); each bake gets\n"
	"                       max(1, cores / N) threads; outputs do not depend on N\n"
	"  --threads N          the cores to use (default: the CPUs this process may run on, its\n"
	"                       affinity mask: a Slurm task's or a cpuset's, not the whole node's)\n"
	"  -n, --dry-run        print what would be rebuilt and why (stdout); change nothing\n"
	"  --check              as -n, and exit 1 when anything would be rebuilt, 0 when all is\n"
	"                       up to date (make -q; for CI tests of the dependency graph)\n"
	"  -k, --keep-going     keep building past a failed volume\n"
	"  --explain            print (stderr), for each rebuilt volume, which inputs changed:\n"
	"                       settings with old and new values, instances and lights by object\n"
	"                       (a count when several of one object changed), docs/build.md\n"
	"  --report DIR         after the build, write DIR/index.html: a static page (no script,\n"
	"                       nothing fetched) with a row per volume (status, time, size, key,\n"
	"                       what changed, the error of a failed one, its resolution picture\n"
	"                       and a lit thumbnail from inside its box, kiln render's) under a\n"
	"                       summary; the pictures beside it (docs/build.md)\n"
	"  --verify             re-read every output and rebuild any whose bytes differ from what\n"
	"                       the last build wrote (by default an output is checked by its stat:\n"
	"                       size, mtime and inode; for nightlies, docs/build.md)\n"
	"  -C DIR               change to DIR first\n"
	"  -o, --out DIR        output directory (default: out)\n"
	"  --json               write events to stdout, one JSON object a line (their schema:\n"
	"                       docs/build-events.schema.json)\n"
	"  --cache DIR          the output cache (default: OUT/.kiln/cache)\n"
	"  --cache-size BYTES   evict least recently used entries beyond this (K, M, G suffixes)\n"
	KC_REMOTE_HELP
	"  --shard I/N          bake only shard I (0 to N-1) of N: volumes that blend together\n"
	"                       in one shard, the rest balanced by estimated cost, the same on\n"
	"                       every machine (kiln plan --shards N shows it); with a shared\n"
	"                       cache, a last build without --shard bakes nothing (docs/farm.md)\n"
	"  --wait               wait for another kiln using OUT instead of failing (exit 5)\n"
	"  --device cpu|vulkan|auto  the baker (default cpu: the same keys and cache on every\n"
	"                       machine of a farm; auto takes a GPU where there is one)\n"
	"  --root DIR, --allow-outside-root, --max-instances N   as for kiln check\n"
	"\n"
	"Progress, the summary and --explain go to stderr; stdout holds data only (-n, --check,\n"
	"--json).\n"
	"\n"
	"exit codes: 0 ok, 1 a volume failed (--check: something is out of date), 2 usage,\n"
	"            3 invalid input, 4 I/O error (a full disk, whatever it stopped writing),\n"
	"            5 OUT locked by another kiln,\n"
	"            6 out of memory, 130 interrupted\n";

static volatile sig_atomic_t g_cancel;
static void on_signal(int sig) { (void)sig; g_cancel = 1; }

/* A volume baking now, as the status line shows it. */
typedef struct running {
	bool active;
	char id[64];
	uint32_t index;
	char stage[32];
	unsigned long long done, work;
	double fraction, left;
} running;

typedef struct printer {
	bool json, tty, explain, dry;
	bool bake;       /* kiln bake: a line of what each bake made (stderr, with progress) */
	bool quiet;      /* kiln bake -q: no progress */
	bool check;      /* kiln build --check: exit 1 when anything would be rebuilt */
	uint32_t pending; /* -n, --check: the targets that would be rebuilt */
	kf_error_id env_error; /* the first volume that failed for the machine's sake (I/O: a
	                          full disk; out of memory), which then decides the exit code */
	double start, last_status;
	double last_plain; /* not on a terminal: when the last progress line was written */
	uint32_t printed_status;
	int quarter[64]; /* not on a terminal: the last quarter of progress printed and its stage,
	                    by target index mod 64 (bakes run -j at a time, far fewer than 64) */
	char stage[64][32];
	running run[64]; /* the volumes baking now, by target index mod 64 */
	uint32_t done;   /* targets finished, cached or failed */
	uint32_t total;  /* targets with work */
	double build_left; /* the whole build's seconds left, by the last event that said (< 0: none) */
	int cols;        /* on a terminal: its width (the status line never wraps) */
	bool every;      /* KILN_TEST_PROGRESS=all: every progress report, not one a quarter of a
	                    stage (bench/progress_bench.sh times the estimates by them) */
	kc_page *report; /* --report DIR: the events recorded for the page, or NULL */
	const char *report_dir;
} printer;

/* Not on a terminal: at most one progress line this often (seconds), whatever -j and however
 * many volumes (each finished volume has its line besides): a CI log of ten thousand small
 * volumes is their "baked" lines and a line a second, not four lines per stage of each. */
#define KC_PLAIN_PERIOD 1.0

/* KILN_TEST_PROGRESS=all: every progress report written (printer.every). */
static bool progress_every(void)
{
	const char *e = getenv("KILN_TEST_PROGRESS");
	return e && strcmp(e, "all") == 0;
}

static double now_s(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void json_str(FILE *f, const char *s)
{
	fputc('"', f);
	for (; s && *s; s++) {
		unsigned char ch = (unsigned char)*s;
		if (ch == '"' || ch == '\\')
			fprintf(f, "\\%c", ch);
		else if (ch == '\n')
			fputs("\\n", f);
		else if (ch < 0x20)
			fprintf(f, "\\u%04x", ch);
		else
			fputc(ch, f);
	}
	fputc('"', f);
}

/* "explain": the structured diff of a PLANNED event (docs/build-events.schema.json). */
static void json_changes(FILE *f, const kp_explain *e)
{
	fprintf(f, ",\"explain\":{\"previous\":%s,\"changes\":[", e->previous ? "true" : "false");
	for (size_t i = 0; i < e->n; i++) {
		const kp_explain_change *c = &e->v[i];
		fprintf(f, "%s{\"input\":\"%s\",\"change\":\"%s\"", i ? "," : "",
			kp_input_kind_name(c->input), kp_change_kind_name(c->change));
		fputs(c->input == KP_INPUT_SETTING ? ",\"field\":" : ",\"object\":", f);
		json_str(f, c->object);
		if (c->file) {
			fputs(",\"file\":", f);
			json_str(f, c->file);
		}
		if (c->via) {
			/* the chain, as a list: "a > b > c" */
			fputs(",\"via\":[", f);
			const char *p = c->via;
			for (int k = 0;; k++) {
				const char *sep = strstr(p, " > ");
				size_t l = sep ? (size_t)(sep - p) : strlen(p);
				char part[4096];
				snprintf(part, sizeof part, "%.*s", (int)(l < sizeof part ? l : sizeof part - 1), p);
				fputs(k ? "," : "", f);
				json_str(f, part);
				if (!sep)
					break;
				p = sep + 3;
			}
			fputc(']', f);
		}
		if (c->old_value) {
			fputs(",\"old\":", f);
			json_str(f, c->old_value);
		}
		if (c->new_value) {
			fputs(",\"new\":", f);
			json_str(f, c->new_value);
		}
		if (c->input == KP_INPUT_INSTANCE || c->input == KP_INPUT_LIGHT)
			fprintf(f, ",\"count\":%u", c->count);
		fputc('}', f);
	}
	fputs("]}", f);
}

static void clear_status(printer *p)
{
	if (p->printed_status) {
		fputs("\r\033[K", stderr);
		p->printed_status = 0;
	}
}

/* The terminal's width, 80 when it does not say. */
static int term_cols(void)
{
	struct winsize ws;
	if (ioctl(2, TIOCGWINSZ, &ws) == 0 && ws.ws_col >= 20)
		return ws.ws_col;
	return 80;
}

/* On a terminal: the build's one status line, redrawn in place (\r, then \033[K to clear what
 * was there): the volume baking, its stage and directions, or with several running
 * "[2/4 done, 2 running] interior 35%, truck_lot 80%", then the whole build's time left. Cut to
 * the terminal's width less one, so it never wraps (a wrapped line is not redrawn in place).
 * Nothing running: no line. */
static void draw_status(printer *p)
{
	if (!p->tty || p->json || p->quiet)
		return;
	uint32_t nrun = 0;
	const running *one = NULL;
	for (int i = 0; i < 64; i++)
		if (p->run[i].active) {
			nrun++;
			one = &p->run[i];
		}
	if (!nrun) {
		clear_status(p);
		return;
	}
	char left[48] = "";
	if (p->build_left >= 0)
		snprintf(left, sizeof left, "  ~%.0f s left", p->build_left);
	char line[1024];
	size_t k;
	if (nrun == 1 && one->work)
		k = (size_t)snprintf(line, sizeof line, "[%u/%u] bake %s  %s %llu/%llu", one->index, p->total,
			one->id, one->stage, one->done, one->work);
	else if (nrun == 1)
		k = (size_t)snprintf(line, sizeof line, "[%u/%u] bake %s", one->index, p->total, one->id);
	else {
		k = (size_t)snprintf(line, sizeof line, "[%u/%u done, %u running]", p->done, p->total, nrun);
		const char *sep = " ";
		for (int i = 0; i < 64 && k < sizeof line; i++) {
			const running *r = &p->run[i];
			if (!r->active)
				continue;
			const char *name = strrchr(r->id, '/'); /* the volume's name: the line is short */
			k += (size_t)snprintf(line + k, sizeof line - k, "%s%s %.0f%%", sep, name ? name + 1 : r->id,
				100 * r->fraction);
			sep = ", ";
		}
	}
	if (k >= sizeof line)
		k = sizeof line - 1;
	size_t width = (size_t)(p->cols > 1 ? p->cols - 1 : 79), ll = strlen(left);
	if (ll > width)
		ll = 0, left[0] = 0;
	if (k + ll > width) { /* too long: cut the volumes, keep the time left */
		size_t keep = width - ll;
		if (keep >= 3) {
			memcpy(line + keep - 3, "...", 3);
		}
		line[keep] = 0;
	}
	fprintf(stderr, "\r\033[K%s%s", line, left);
	p->printed_status = 1;
}

static void on_event(void *user, const kp_build_event *ev)
{
	printer *p = user;
	if (p->report)
		kc_page_event(p->report, ev);
	static const char *names[] = {"planned", "started", "progress", "finished", "cached", "failed"};
	double t = now_s() - p->start;
	if (ev->kind == KP_BUILD_FAILED && ev->err && !p->env_error &&
		(ev->err->id == KF_ERR_IO || ev->err->id == KF_ERR_NOMEM))
		p->env_error = ev->err->id;
	if (p->json && ev->kind != KP_BUILD_PROGRESS) {
		printf("{\"event\":\"%s\",\"volume\":", names[ev->kind]);
		json_str(stdout, ev->id);
		printf(",\"key\":\"%s\",\"index\":%u,\"total\":%u,\"time\":%.3f", ev->key_hex, ev->index,
			ev->total, t);
		if (ev->kind == KP_BUILD_FINISHED || ev->kind == KP_BUILD_CACHED || ev->kind == KP_BUILD_FAILED) {
			printf(",\"seconds\":%.3f", ev->seconds);
			if (ev->build_left >= 0)
				printf(",\"build_left\":%.3f", ev->build_left);
		}
		if (ev->kind == KP_BUILD_PLANNED) {
			printf(",\"reason\":");
			json_str(stdout, ev->reason);
			if (ev->changes)
				json_changes(stdout, ev->changes);
		}
		if (ev->kind == KP_BUILD_STARTED && ev->cache_corrupt)
			printf(",\"cache\":\"corrupt\"");
		if (ev->warning) {
			printf(",\"warning\":");
			json_str(stdout, ev->warning);
		}
		if (ev->err) {
			printf(",\"error\":");
			json_str(stdout, ev->err->msg);
			printf(",\"error_id\":\"%s\"", kf_error_name(ev->err->id));
		}
		printf("}\n");
		fflush(stdout);
	}
	/* stdout holds data: the --json events, or what -n and --check list; progress, summaries
	 * and --explain of a real build go to stderr */
	FILE *o = p->dry && !p->json ? stdout : stderr;
	if (ev->total)
		p->total = ev->total;
	if (ev->kind != KP_BUILD_PLANNED && ev->kind != KP_BUILD_STARTED)
		p->build_left = ev->build_left;
	switch (ev->kind) {
	case KP_BUILD_PLANNED:
		if (p->dry)
			fprintf(o, "would build %s (%s)\n", ev->id, ev->reason);
		else if (p->explain)
			fprintf(o, "explain %s: %s\n", ev->id, ev->reason);
		if ((p->dry || p->explain) && ev->explain)
			fputs(ev->explain, o);
		if (p->dry)
			p->pending++;
		break;
	case KP_BUILD_PROGRESS: {
		if (p->quiet && !p->json)
			break;
		running *r = &p->run[ev->index % 64];
		snprintf(r->id, sizeof r->id, "%s", ev->id);
		snprintf(r->stage, sizeof r->stage, "%s", ev->stage);
		r->index = ev->index;
		r->done = (unsigned long long)ev->done;
		r->work = (unsigned long long)ev->work;
		r->fraction = ev->fraction;
		r->left = ev->left;
		r->active = true;
		if (!p->tty || p->json) {
			/* a log file, a pipe or --json: a line (an event) at each quarter of each stage,
			 * the plain lines at most one a second */
			if (!ev->work)
				break;
			int q = (int)(ev->done * 4 / ev->work) + 1;
			int *last = &p->quarter[ev->index % 64];
			char *st = p->stage[ev->index % 64];
			bool same_stage = strncmp(st, ev->stage, sizeof p->stage[0] - 1) == 0;
			if (ev->done == 0 || (q == *last && same_stage && !p->every))
				break;
			if (!p->json && !p->every) {
				/* a quarter not written for the rate is written by a later report of it */
				double tp = now_s();
				if (tp - p->last_plain < KC_PLAIN_PERIOD)
					break;
				p->last_plain = tp;
			}
			*last = q;
			snprintf(st, sizeof p->stage[0], "%s", ev->stage);
			if (p->json) {
				printf("{\"event\":\"progress\",\"volume\":");
				json_str(stdout, ev->id);
				printf(",\"key\":\"%s\",\"index\":%u,\"total\":%u,\"time\":%.3f,\"stage\":",
					ev->key_hex, ev->index, ev->total, now_s() - p->start);
				json_str(stdout, ev->stage);
				printf(",\"done\":%llu,\"work\":%llu,\"seconds\":%.3f,\"fraction\":%.4f",
					(unsigned long long)ev->done, (unsigned long long)ev->work, ev->seconds, ev->fraction);
				if (ev->left >= 0)
					printf(",\"left\":%.3f", ev->left);
				if (ev->build_left >= 0)
					printf(",\"build_left\":%.3f", ev->build_left);
				printf("}\n");
				fflush(stdout);
				break;
			}
			char left[48] = "";
			if (ev->left >= 0)
				snprintf(left, sizeof left, ", ~%.0f s left", ev->left);
			fprintf(stderr, "[%u/%u] bake %s  %s %llu/%llu  %.1f s%s\n", ev->index, ev->total, ev->id,
				ev->stage, (unsigned long long)ev->done, (unsigned long long)ev->work, ev->seconds, left);
			break;
		}
		/* a terminal: the build's status line, at most ten times a second and at the end of
		 * each stage */
		double n = now_s();
		if (n - p->last_status < 0.1 && ev->done != ev->work)
			break;
		p->last_status = n;
		draw_status(p);
		break;
	}
	case KP_BUILD_STARTED:
		p->run[ev->index % 64] = (running){.active = true, .left = -1, .index = ev->index};
		snprintf(p->run[ev->index % 64].id, sizeof p->run[0].id, "%s", ev->id);
		p->quarter[ev->index % 64] = 0;
		p->stage[ev->index % 64][0] = 0;
		if (ev->cache_corrupt) {
			clear_status(p);
			fprintf(stderr, "kiln: warning: cache entry of %s failed its hash; rebaking\n", ev->id);
		}
		draw_status(p);
		break;
	case KP_BUILD_FINISHED: {
		p->run[ev->index % 64].active = false;
		p->done++;
		clear_status(p);
		/* not on a terminal (a CI log): what the rest of the build will take, with each
		 * volume finished (a terminal's status line says it) */
		char rest[64] = "";
		if (!p->tty && p->done < ev->total && ev->build_left >= 0)
			snprintf(rest, sizeof rest, "; build ~%.0f s left", ev->build_left);
		if (p->bake)
			fprintf(o, "baked %s: %s\n", ev->id, ev->summary ? ev->summary : "");
		else
			fprintf(o, "[%u/%u] baked %s (%.2f s)%s\n", ev->index, ev->total, ev->id, ev->seconds, rest);
		if (ev->warning)
			fprintf(stderr, "kiln: warning: %s: %s\n", ev->id, ev->warning);
		draw_status(p);
		break;
	}
	case KP_BUILD_CACHED:
		p->done++;
		clear_status(p);
		fprintf(o, "[%u/%u] cached %s\n", ev->index, ev->total, ev->id);
		draw_status(p);
		break;
	case KP_BUILD_FAILED:
		p->run[ev->index % 64].active = false;
		p->done++;
		clear_status(p);
		if (ev->err && ev->err->id == KF_ERR_CANCELLED) /* not a failure: Ctrl-C or a kill */
			fprintf(stderr, "kiln: stopped %s (interrupted; what it had before is kept)\n", ev->id);
		else
			fprintf(stderr, "kiln: FAILED %s: %s\n", ev->id, ev->err ? ev->err->msg : "?");
		draw_status(p);
		break;
	default:
		break;
	}
	fflush(o);
}

/* Parses a byte count with an optional K/M/G suffix (powers of 1024); -1 when malformed. */
static long long parse_bytes(const char *s)
{
	char *end;
	errno = 0;
	long long v = strtoll(s, &end, 10);
	if (errno || v < 0 || end == s)
		return -1;
	long long mul = 1;
	if (*end == 'K' || *end == 'k')
		mul = 1024, end++;
	else if (*end == 'M' || *end == 'm')
		mul = 1024 * 1024, end++;
	else if (*end == 'G' || *end == 'g')
		mul = 1024LL * 1024 * 1024, end++;
	if (*end)
		return -1;
	return v * mul;
}

/* What kiln build and kiln bake share once their options are read: OUT's lock, the wads of
 * the last build when none is named (build), the device, the no-op check (build), the world,
 * kp_build_run, the summary and the exit code. cmd names the command in messages. */
static int run_build(const char *cmd, kc_world_args *wa, const char *device, bool wait, printer *pr,
	kp_build_options *opt, const kc_remote_args *ra)
{
	bool bake = strcmp(cmd, "bake") == 0;
	const char *out_dir = opt->out_dir;
	kf_error err = {0};
	/* first: an interrupt while waiting for the lock or checking for a no-op still exits 130
	 * with the state as it was */
	struct sigaction sa = {0};
	sa.sa_handler = on_signal;
	sigaction(SIGINT, &sa, NULL);
	sigaction(SIGTERM, &sa, NULL);
	struct stat st;
	if (stat(out_dir, &st) == 0 && !S_ISDIR(st.st_mode)) {
		fprintf(stderr, "kiln: error: %s: not a directory\n", out_dir);
		return KC_EXIT_IO;
	}
	/* without --wait a held lock fails in kp_lock_acquire: KF_ERR_LOCKED, exit 5 */
	if (wait && kp_lock_busy(out_dir))
		fprintf(stderr, "kiln: waiting for another kiln using %s\n", out_dir);
	int lock = kp_lock_acquire(out_dir, wait, &g_cancel, &err);
	if (lock < 0)
		return kc_report(&err);
	char **last = NULL;
	uint32_t last_n = 0;
	int rc = KC_EXIT_OK;
	kp_project proj = {0};      /* kiln.project's settings (cmd/remote.h), for the shared cache */
	kp_remote_options ro = {0};
	if (wa->wad_count == 0) {
		err.id = KF_OK;
		last = kp_build_last_wads(out_dir, &last_n, &err);
		if (!last && err.id == KF_ERR_NOMEM) {
			rc = kc_report(&err);
			goto out;
		}
		if (!last) {
			fprintf(stderr, "kiln %s: no WAD named and no previous build in this output directory\n", cmd);
			rc = KC_EXIT_USAGE;
			goto out;
		}
		/* wa->wads was sized for the command line: room for the last build's wads */
		const char **nw = kf_reallocarray(wa->wads, (size_t)last_n + 1, sizeof *nw);
		if (!nw) {
			rc = kc_nomem("wads of the last build");
			goto out;
		}
		wa->wads = nw;
		for (uint32_t k = 0; k < last_n; k++)
			wa->wads[wa->wad_count++] = last[k];
	}
	if (strcmp(device, "auto") == 0) {
		char why[512];
		device = kc_auto_device(why, sizeof why) ? "vulkan" : "cpu";
		if (!pr->quiet)
			fprintf(stderr, "kiln %s: device auto: %s\n", cmd, why);
	}
	opt->wads = wa->wads;
	opt->wad_count = (uint32_t)wa->wad_count;
	opt->root = wa->root;
	opt->allow_outside_root = wa->allow_outside_root;
	opt->event = on_event;
	opt->user = pr;
	opt->cancel = &g_cancel;
	opt->vulkan = strcmp(device, "vulkan") == 0;
	opt->fail_volume = getenv("KILN_TEST_FAIL");
	opt->interrupt_volume = getenv("KILN_TEST_INTERRUPT");
	/* the shared cache: the command line over kiln.project (cmd/remote.h, docs/farm.md) */
	if (ra && !opt->no_cache) {
		rc = kc_remote_setup(ra, wa, &proj, &ro, &opt->cache_salt);
		if (rc)
			goto out;
		ro.cancel = &g_cancel;
		opt->remote = ro.url ? &ro : NULL;
	}
	if ((!opt->dry_run || pr->check) && !opt->force && !opt->verify && !pr->report &&
		kp_build_is_noop(opt)) {
		/* the log says nothing changed: the world is not even loaded */
		if (pr->json)
			printf("{\"event\":\"noop\",\"time\":%.3f}\n", now_s() - pr->start);
		else
			fputs(pr->check ? "kiln: up to date\n" : "kiln: no work to do\n", stderr);
		goto out;
	}
	/* wads flattened by an earlier build are read back, not expanded again (from a directory
	 * kiln made itself: not through a link planted there) */
	char flat[4096];
	struct stat fst;
	snprintf(flat, sizeof flat, "%s/.kiln/flat", out_dir);
	if (lstat(flat, &fst) != 0 || S_ISDIR(fst.st_mode)) {
		wa->flat_cache = flat;
		wa->flat_salt = kp_build_args_hash(opt);
	}
	/* and scenes read by an earlier build are summarised, not parsed again, while their
	 * stats hold (pipeline/world/scenecache.h; the same rule for the directory) */
	char scenes[4096];
	snprintf(scenes, sizeof scenes, "%s/.kiln/scenes", out_dir);
	if (wa->flat_cache && (lstat(scenes, &fst) != 0 || S_ISDIR(fst.st_mode)))
		wa->scene_cache = scenes;
	/* and the wads the previous plan has as they are now are loaded only where this build's
	 * plan reaches them (pipeline/build/planstate.h); never for a shard, planned in full */
	kp_plan_state *prev = NULL;
	const char **dnames = NULL;
	kp_hash *dfps = NULL;
	if (wa->flat_cache && !opt->shard_count && kp_plan_state_load(out_dir, NULL, &prev, &err) != 0) {
		rc = kc_report(&err);
		goto out;
	}
	uint32_t dn = kp_plan_state_wad_count(prev);
	if (dn) {
		dnames = kf_mallocarray(dn, sizeof *dnames);
		dfps = kf_mallocarray(dn, sizeof *dfps);
		if (!dnames || !dfps) {
			free(dnames);
			free(dfps);
			kp_plan_state_free(prev);
			rc = kc_nomem("the wads of the previous plan");
			goto out;
		}
		for (uint32_t i = 0; i < dn; i++)
			kp_plan_state_wad(prev, i, &dnames[i], &dfps[i]);
		wa->defer_wads = dnames;
		wa->defer_fps = dfps;
		wa->defer_count = dn;
	}
	opt->plan_state = prev; /* read once: the build uses it where made for its arguments */
	kp_world w;
	rc = kc_load_world(wa, &w);
	kp_build_result res;
	int brc = rc ? 0 : kp_build_run(&w, opt, &res, &err);
	if (rc == 0 && brc < 0 && w.flat_damaged) {
		/* a deferred wad's entry was damaged (and is removed): the build stopped before its
		 * log and state were written (outputs it baked are kept, and found again by their
		 * keys), so it starts again with every wad expanded or read whole */
		fprintf(stderr, "kiln: warning: %s\n", err.msg);
		kp_world_free(&w);
		wa->defer_count = 0;
		rc = kc_load_world(wa, &w);
		brc = rc ? 0 : kp_build_run(&w, opt, &res, &err);
	}
	free(dnames);
	free(dfps);
	opt->plan_state = NULL;
	kp_plan_state_free(prev);
	wa->defer_wads = NULL;
	wa->defer_fps = NULL;
	wa->defer_count = 0;
	if (rc)
		goto out;
	clear_status(pr);
	if (brc < 0)
		rc = kc_report(&err);
	else if (res.cancelled || g_cancel)
		rc = KC_EXIT_INTERRUPTED;
	else if (brc > 0)
		rc = pr->env_error ? kc_exit_for(pr->env_error) : KC_EXIT_FAILED; /* a full disk: 4 */
	bool out_of_date = pr->check && rc == KC_EXIT_OK && pr->pending;
	if (out_of_date)
		rc = KC_EXIT_FAILED; /* make -q: 1 when anything would be rebuilt */
	if (pr->report && brc >= 0 && rc != KC_EXIT_INTERRUPTED) {
		/* the nightly's page, from what the build did; a page that cannot be written fails the
		 * command (I/O) but leaves the build's outputs as they are */
		kf_error rerr = {0};
		if (kc_page_write(pr->report, &w, out_dir, &res, rc, now_s() - pr->start, opt->dry_run,
				pr->report_dir, &rerr) != 0) {
			int rrc = kc_report(&rerr);
			rc = rc == KC_EXIT_OK ? rrc : rc;
		} else if (!pr->json)
			fprintf(stderr, "kiln: report: %s/index.html\n", pr->report_dir);
	}
	kp_world_free(&w);
	char remote_json[512], threads_json[32] = "";
	kc_remote_json(remote_json, sizeof remote_json, &res);
	if (res.threads_per_bake)
		snprintf(threads_json, sizeof threads_json, ",\"threads\":%u", res.threads_per_bake);
	char keyed_json[128];
	snprintf(keyed_json, sizeof keyed_json, ",\"keyed\":%u,\"wads_read\":%u,\"wads_untouched\":%u,"
		"\"scenes_summarised\":%u", res.keys_computed, res.wads_flat_cached, res.wads_untouched,
		res.scenes_summarised);
	if (pr->json)
		printf("{\"event\":\"done\",\"targets\":%u,\"uptodate\":%u,\"cached\":%u,\"baked\":%u,"
			"\"failed\":%u,\"skipped\":%u,\"exit\":%d,\"time\":%.3f%s%s%s}\n", res.targets, res.uptodate,
			res.cached, res.baked, res.failed, res.skipped, rc, now_s() - pr->start, keyed_json,
			threads_json, remote_json);
	else if (!opt->dry_run && !bake) {
		char skipped[96] = "";
		if (res.skipped)
			snprintf(skipped, sizeof skipped, ", %u not started (a failure stops a build without -k)",
				res.skipped);
		fprintf(stderr, "kiln: %u volume%s: %u up to date, %u cached, %u baked, %u failed%s%s\n",
			res.targets, res.targets == 1 ? "" : "s", res.uptodate, res.cached, res.baked,
			res.failed, skipped, rc == KC_EXIT_INTERRUPTED ? " (interrupted)" : "");
		kc_remote_summary(stderr, &res, &ro);
	} else if (pr->check && out_of_date)
		fprintf(stderr, "kiln: %u of %u volumes out of date\n", pr->pending, res.targets);
	else if (pr->check && rc == KC_EXIT_OK)
		fputs("kiln: up to date\n", stderr);
	if (rc == KC_EXIT_INTERRUPTED)
		fputs("kiln: interrupted\n", stderr);
out:
	kp_project_free(&proj);
	for (uint32_t k = 0; k < last_n; k++)
		free(last[k]);
	free(last);
	kp_lock_release(lock);
	return rc;
}

int kc_cmd_build(int argc, char **argv)
{
	kc_world_args wa = {0};
	wa.wads = kf_calloc((size_t)argc + 1, sizeof *wa.wads);
	if (!wa.wads)
		return kc_nomem("command line");
	const char *out_dir = "out", *cache_dir = NULL, *dir = NULL;
	long long cache_size = 0;
	long jobs = 1, threads = 0;
	kc_remote_args ra = KC_REMOTE_ARGS_INIT;
	uint32_t shard_index = 0, shard_count = 0;
	bool dry = false, keep = false, explain = false, json = false, wait = false, verify = false;
	bool check = false;
	const char *device = "cpu", *report_dir = NULL;
	int bad = 0;
	for (int i = 1; i < argc; i++) {
		const char *a = argv[i];
		bool has = i + 1 < argc;
		if (kc_is_help(a)) {
			fputs(build_help, stdout);
			free(wa.wads);
			return KC_EXIT_OK;
		}
		if (kc_world_arg(argc, argv, &i, &wa, &bad) || kc_remote_arg(argc, argv, &i, &ra, &bad))
			continue;
		if ((strcmp(a, "-o") == 0 || strcmp(a, "--out") == 0) && has)
			out_dir = argv[++i];
		else if (strcmp(a, "-C") == 0 && has)
			dir = argv[++i];
		else if (strcmp(a, "--cache") == 0 && has)
			cache_dir = argv[++i];
		else if (strcmp(a, "--shard") == 0 && has) {
			if (kp_shard_parse(argv[++i], &shard_index, &shard_count) != 0) {
				fprintf(stderr, "kiln build: --shard needs I/N with 0 <= I < N <= 65536 (as 0/4 "
					"... 3/4), got '%s'\n", argv[i]);
				bad = 1;
			}
		} else if (strcmp(a, "--cache-size") == 0 && has) {
			cache_size = parse_bytes(argv[++i]);
			if (cache_size <= 0) {
				fprintf(stderr, "kiln build: --cache-size needs a byte count, got '%s'\n", argv[i]);
				bad = 1;
			}
		} else if (strncmp(a, "-j", 2) == 0 && (a[2] || has)) {
			const char *v = a[2] ? a + 2 : argv[++i];
			char *end;
			jobs = strtol(v, &end, 10);
			if (*end || jobs < 1 || jobs > 1024) {
				fprintf(stderr, "kiln build: -j needs a number from 1 to 1024, got '%s'\n", v);
				bad = 1;
			}
		} else if (strcmp(a, "--threads") == 0 && has) {
			char *end;
			threads = strtol(argv[++i], &end, 10);
			if (*end || threads < 1 || threads > 65536) {
				fprintf(stderr, "kiln build: --threads needs a number from 1 to 65536, got '%s'\n",
					argv[i]);
				bad = 1;
			}
		} else if (strcmp(a, "-n") == 0 || strcmp(a, "--dry-run") == 0)
			dry = true;
		else if (strcmp(a, "-k") == 0 || strcmp(a, "--keep-going") == 0)
			keep = true;
		else if (strcmp(a, "--explain") == 0)
			explain = true;
		else if (strcmp(a, "--report") == 0 && has)
			report_dir = argv[++i];
		else if (strcmp(a, "--verify") == 0)
			verify = true;
		else if (strcmp(a, "--check") == 0)
			check = dry = true;
		else if (strcmp(a, "--json") == 0)
			json = true;
		else if (strcmp(a, "--wait") == 0)
			wait = true;
		else if (strcmp(a, "--device") == 0 && has) {
			device = argv[++i];
			if (strcmp(device, "auto") && strcmp(device, "cpu") && strcmp(device, "vulkan")) {
				fprintf(stderr, "kiln build: --device needs auto, cpu or vulkan, got '%s'\n", device);
				bad = 1;
			}
		}
		else if (a[0] == '-') {
			fprintf(stderr, "kiln build: unknown option or missing value '%s' (kiln build --help)\n", a);
			bad = 1;
		} else
			wa.wads[wa.wad_count++] = a;
	}
	if (bad) {
		free(wa.wads);
		return KC_EXIT_USAGE;
	}
	if (dir && chdir(dir) != 0) {
		fprintf(stderr, "kiln build: -C %s: %s\n", dir, strerror(errno));
		free(wa.wads);
		return KC_EXIT_USAGE;
	}
	printer pr = {.json = json, .tty = isatty(2), .explain = explain, .dry = dry, .check = check,
		.start = now_s(), .build_left = -1, .last_plain = -1e9};
	pr.cols = pr.tty ? term_cols() : 80;
	pr.every = progress_every();
	kc_page report = {0};
	if (report_dir) {
		pr.report = &report;
		pr.report_dir = report_dir;
	}
	kp_build_options opt = {
		.out_dir = out_dir,
		.cache_dir = cache_dir,
		.cache_size = (uint64_t)cache_size,
		.jobs = (uint32_t)jobs,
		.cores = (uint32_t)threads,
		.keep_going = keep,
		.dry_run = dry,
		.explain = explain || report_dir, /* the page says what changed */
		.verify = verify,
		.shard_index = shard_index,
		.shard_count = shard_count,
	};
	int rc = run_build("build", &wa, device, wait, &pr, &opt, &ra);
	kc_page_free(&report);
	free(wa.wads);
	return rc;
}

static const char bake_help[] =
	"usage: kiln bake [options] WAD...\n"
	"\n"
	"Bakes the GI volumes of the world (the wads and their stacked wads) now, whether or not\n"
	"they are up to date, and writes OUT/<wad>/<volume>.kvol, its KTX2 textures and EXR debug\n"
	"slices, OUT/<wad>/index.json and OUT/<wad>/sky.json. It is kiln build forced and without\n"
	"the cache: the same plan, keys and outputs, and a later kiln build finds them up to date.\n"
	"Ctrl-C stops cleanly: files are only written whole, after a volume's bake completes.\n"
	"\n"
	"  -o, --out DIR          output directory (default: out)\n"
	"  --volume NAME          bake only this volume (wad/volume, or volume when unique), and\n"
	"                         the higher-priority volumes it blends with where they are out of\n"
	"                         date; repeatable\n"
	"  --rays N               ray directions of every volume, in place of its settings (the\n"
	"                         keys say so: kiln build rebakes them with the settings' own)\n"
	"  --preview              the fastest bake that still shows the lighting's shape: at most\n"
	"                         64 directions (final gather 128), 3 bounces, surfels twice as\n"
	"                         far apart; the summary says PREVIEW, and as with --rays the keys\n"
	"                         say so: kiln build rebakes with the volumes' own settings\n"
	"  --device cpu|vulkan|auto  the baker (default cpu, as for kiln build: the same bytes on\n"
	"                         every machine; auto takes a GPU where there is one)\n"
	"  --threads N            worker threads (default: all cores); output bytes do not depend\n"
	"                         on it\n"
	"  --wait                 wait for another kiln using OUT instead of failing (exit 5)\n"
	"  --root DIR, --allow-outside-root, --max-instances N   as for kiln check\n"
	"  -q, --quiet            no progress\n"
	"  --stop-after STAGE --dump DIR   single-step (docs/debug.md): run the one --volume's CPU\n"
	"                         bake to STAGE, write its state to DIR and stop (OUT is not\n"
	"                         touched). STAGE: surfels (the cloud cut), direct (lit by the\n"
	"                         lights and emission), bounce:N (after N bounce passes, no tail),\n"
	"                         resolve (the whole bake, the samples' SH). DIR gets\n"
	"                         surfels.glb (the cloud: COLOR_0 its albedo, or its outgoing\n"
	"                         radiance over the 99th percentile, and the radiance itself as\n"
	"                         _RADIANCE), samples.json (resolve: each sample's position and\n"
	"                         SH), and last state.json: the settings resolved and, per pass,\n"
	"                         the outgoing radiance x area summed over the surfels (energy)\n"
	"                         and what that pass added\n"
	"\n"
	"exit codes: 0 ok, 1 a volume failed, 2 usage, 3 invalid input, 4 I/O error (a full\n"
	"            disk, whatever it stopped writing), 5 OUT locked by another kiln,\n"
	"            6 out of memory, 130 interrupted\n";

int kc_cmd_bake(int argc, char **argv)
{
	kc_world_args wa = {0};
	wa.wads = kf_calloc((size_t)argc + 1, sizeof *wa.wads);
	const char **only = wa.wads ? kf_calloc((size_t)argc + 1, sizeof *only) : NULL;
	if (!only) {
		free(wa.wads);
		return kc_nomem("command line");
	}
	uint32_t only_count = 0;
	int bad = 0;
	const char *out_dir = "out", *device = "cpu";
	uint32_t rays = 0, threads = 0, stop_bounce = 0;
	bool quiet = false, wait = false, preview = false, device_given = false;
	const char *stop_after = NULL, *dump = NULL;
	kc_stop stop = KC_STOP_RESOLVE;
	for (int i = 1; i < argc; i++) {
		const char *a = argv[i];
		bool has = i + 1 < argc;
		if (strcmp(a, "--stop-after") == 0 && has) {
			stop_after = argv[++i];
			char *end = NULL;
			unsigned long nb = 0;
			if (strcmp(stop_after, "surfels") == 0)
				stop = KC_STOP_SURFELS;
			else if (strcmp(stop_after, "direct") == 0)
				stop = KC_STOP_DIRECT;
			else if (strcmp(stop_after, "resolve") == 0)
				stop = KC_STOP_RESOLVE;
			else if (strncmp(stop_after, "bounce:", 7) == 0 && stop_after[7] >= '1' &&
				stop_after[7] <= '9' && (nb = strtoul(stop_after + 7, &end, 10)) >= 1 && !*end &&
				nb <= 64) { /* the manifest's most (formats/manifest.c) */
				stop = KC_STOP_BOUNCE;
				stop_bounce = (uint32_t)nb;
			} else {
				fprintf(stderr, "kiln bake: --stop-after takes surfels, direct, bounce:N (N >= 1) or "
					"resolve, not '%s'\n", stop_after);
				bad = 1;
			}
			continue;
		}
		if (strcmp(a, "--dump") == 0 && has) {
			dump = argv[++i];
			continue;
		}
		if (kc_is_help(a)) {
			fputs(bake_help, stdout);
			free(wa.wads);
			free(only);
			return KC_EXIT_OK;
		}
		if (kc_world_arg(argc, argv, &i, &wa, &bad))
			continue;
		if ((strcmp(a, "-o") == 0 || strcmp(a, "--out") == 0) && has)
			out_dir = argv[++i];
		else if (strcmp(a, "--device") == 0 && has) {
			device = argv[++i];
			device_given = true;
			if (strcmp(device, "auto") && strcmp(device, "cpu") && strcmp(device, "vulkan")) {
				fprintf(stderr, "kiln bake: --device needs auto, cpu or vulkan, got '%s'\n", device);
				bad = 1;
			}
		} else if (strcmp(a, "--volume") == 0 && has)
			only[only_count++] = argv[++i];
		else if ((strcmp(a, "--rays") == 0 || strcmp(a, "--threads") == 0) && has) {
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
		else if (strcmp(a, "--wait") == 0)
			wait = true;
		else if (strcmp(a, "--preview") == 0)
			preview = true;
		else if (a[0] == '-') {
			fprintf(stderr, "kiln bake: unknown option or missing value '%s' (kiln bake --help)\n", a);
			bad = 1;
		} else
			wa.wads[wa.wad_count++] = a;
	}
	if (bad || wa.wad_count == 0) {
		if (!bad)
			fputs(bake_help, stderr);
		free(wa.wads);
		free(only);
		return KC_EXIT_USAGE;
	}
	if (stop_after || dump) {
		/* single-step: one volume's CPU bake to a stage, its state in DIR */
		const char *why = !stop_after ? "--dump DIR needs --stop-after STAGE" :
			!dump ? "--stop-after needs --dump DIR (where the state goes)" :
			only_count != 1 ? "--stop-after steps one volume: name it with one --volume" :
			device_given && strcmp(device, "cpu") != 0 ? "the stages are the CPU baker's: --device cpu" : NULL;
		int rc = KC_EXIT_USAGE;
		if (why)
			fprintf(stderr, "kiln bake: %s\n", why);
		else
			rc = kc_bake_dump(&wa, only[0], stop, stop_bounce, dump, rays, preview, threads);
		free(wa.wads);
		free(only);
		return rc;
	}
	printer pr = {.tty = isatty(2), .bake = true, .quiet = quiet, .start = now_s(), .build_left = -1,
		.last_plain = -1e9};
	pr.cols = pr.tty ? term_cols() : 80;
	pr.every = progress_every();
	kp_build_options opt = {
		.out_dir = out_dir,
		.jobs = 1,
		.cores = threads,
		.force = true,
		.no_cache = true,
		.only = only,
		.only_count = only_count,
		.rays = rays,
		.preview = preview,
	};
	if (!quiet && strcmp(device, "auto") != 0) /* auto says what it chose in run_build */
		fprintf(stderr, "kiln bake: device %s\n", device);
	int rc = run_build("bake", &wa, device, wait, &pr, &opt, NULL);
	free(wa.wads);
	free(only);
	return rc;
}


static const char clean_help[] =
	"usage: kiln clean [-o OUT] [--cache] [--wait]\n"
	"\n"
	"Removes the outputs in OUT and the build state (OUT/.kiln), keeping the cache in\n"
	"OUT/.kiln/cache unless --cache is given. --wait waits for another kiln using OUT\n"
	"instead of failing (exit 5).\n";

int kc_cmd_clean(int argc, char **argv)
{
	const char *out_dir = "out";
	bool cache = false, wait = false;
	for (int i = 1; i < argc; i++) {
		if (kc_is_help(argv[i])) {
			fputs(clean_help, stdout);
			return KC_EXIT_OK;
		}
		if (strcmp(argv[i], "--wait") == 0) {
			wait = true;
			continue;
		}
		if ((strcmp(argv[i], "-o") == 0 || strcmp(argv[i], "--out") == 0) && i + 1 < argc)
			out_dir = argv[++i];
		else if (strcmp(argv[i], "--cache") == 0)
			cache = true;
		else {
			fprintf(stderr, "kiln clean: unknown argument '%s'\n", argv[i]);
			return KC_EXIT_USAGE;
		}
	}
	kf_error err = {0};
	struct stat st;
	if (stat(out_dir, &st) != 0)
		return KC_EXIT_OK;
	int lock = kp_lock_acquire(out_dir, wait, NULL, &err);
	if (lock < 0)
		return kc_report(&err);
	DIR *d = opendir(out_dir);
	int rc = KC_EXIT_OK;
	struct dirent *de;
	while (d && (de = readdir(d)) != NULL) {
		if (strcmp(de->d_name, ".") == 0 || strcmp(de->d_name, "..") == 0 ||
			strcmp(de->d_name, ".kiln") == 0)
			continue;
		char p[4096];
		snprintf(p, sizeof p, "%s/%s", out_dir, de->d_name);
		if (kc_remove_tree(p) != 0) {
			fprintf(stderr, "kiln: error: %s: cannot remove: %s\n", p, strerror(errno));
			rc = KC_EXIT_IO;
		}
	}
	if (d)
		closedir(d);
	/* the state goes too (the log would describe outputs that are gone); the lock file stays
	 * while we hold it */
	static const char *state[] = {"log", "stat", "entries", "plan", "plan.d", "flat", "scenes"};
	for (size_t k = 0; k < sizeof state / sizeof state[0]; k++) {
		char p[4096];
		snprintf(p, sizeof p, "%s/.kiln/%s", out_dir, state[k]);
		if (kc_remove_tree(p) != 0)
			rc = KC_EXIT_IO;
	}
	if (cache) {
		char p[4096];
		snprintf(p, sizeof p, "%s/.kiln/cache", out_dir);
		if (kc_remove_tree(p) != 0)
			rc = KC_EXIT_IO;
	}
	kp_lock_release(lock);
	return rc;
}

static const char gc_help[] =
	"usage: kiln gc [-o OUT] [--cache DIR] [--cache-size BYTES] [--wait]\n"
	"\n"
	"Evicts least recently used entries from the cache (default OUT/.kiln/cache) until it\n"
	"holds at most BYTES (K, M, G suffixes; default 10G). It takes OUT's lock as a build does:\n"
	"while a build runs there it fails (exit 5), or with --wait waits for it.\n";

int kc_cmd_gc(int argc, char **argv)
{
	const char *out_dir = "out", *cache_dir = NULL;
	long long size = 10LL << 30;
	bool wait = false;
	for (int i = 1; i < argc; i++) {
		if (kc_is_help(argv[i])) {
			fputs(gc_help, stdout);
			return KC_EXIT_OK;
		}
		if (strcmp(argv[i], "--wait") == 0) {
			wait = true;
			continue;
		}
		if ((strcmp(argv[i], "-o") == 0 || strcmp(argv[i], "--out") == 0) && i + 1 < argc)
			out_dir = argv[++i];
		else if (strcmp(argv[i], "--cache") == 0 && i + 1 < argc)
			cache_dir = argv[++i];
		else if (strcmp(argv[i], "--cache-size") == 0 && i + 1 < argc) {
			size = parse_bytes(argv[++i]);
			if (size < 0) {
				fprintf(stderr, "kiln gc: --cache-size needs a byte count, got '%s'\n", argv[i]);
				return KC_EXIT_USAGE;
			}
		} else {
			fprintf(stderr, "kiln gc: unknown argument '%s'\n", argv[i]);
			return KC_EXIT_USAGE;
		}
	}
	char cdir[4096];
	if (!cache_dir) {
		snprintf(cdir, sizeof cdir, "%s/.kiln/cache", out_dir);
		cache_dir = cdir;
	}
	kf_error err = {0};
	struct stat st;
	if (stat(cache_dir, &st) != 0) {
		fprintf(stderr, "kiln gc: no cache at %s\n", cache_dir);
		return KC_EXIT_OK;
	}
	/* OUT's lock, as a build takes it: no eviction under a running build */
	if (!wait && kp_lock_busy(out_dir)) {
		fprintf(stderr, "kiln: error: %s is locked by another kiln (%s/.kiln/lock): a build is "
			"running; gc after it, or pass --wait\n", out_dir, out_dir);
		return KC_EXIT_LOCKED;
	}
	if (wait && kp_lock_busy(out_dir))
		fprintf(stderr, "kiln gc: waiting for another kiln using %s\n", out_dir);
	int lock = kp_lock_acquire(out_dir, wait, NULL, &err);
	if (lock < 0)
		return kc_report(&err);
	kp_cache c;
	if (kp_cache_open(&c, cache_dir, &err) != 0) {
		kp_lock_release(lock);
		return kc_report(&err);
	}
	kp_cache_gc_stats gs;
	int rc = kp_cache_gc(&c, (uint64_t)size, &gs, &err);
	kp_cache_close(&c);
	kp_lock_release(lock);
	if (rc != 0)
		return kc_report(&err);
	fprintf(stderr, "kiln gc: %s: %llu -> %llu bytes, %llu files removed\n", cache_dir,
		(unsigned long long)gs.bytes_before, (unsigned long long)gs.bytes_after,
		(unsigned long long)gs.files_removed);
	return KC_EXIT_OK;
}
