/* plan.c - `kiln plan`: the jobs a build of the world has (every volume, in the order kiln
 * build bakes them), their keys, estimated costs, blending dependencies and, for --shards N,
 * which shard each goes to (pipeline/build/shard.h), for CI matrices and farm schedulers. */
#include <stdlib.h>
#include <string.h>

#include "cmd/cmd.h"
#include "formats/alloc.h"
#include "pipeline/build/plan.h"
#include "pipeline/build/shard.h"

static const char help[] =
	"usage: kiln plan [--shards N] [--json] [--device cpu|vulkan] [--root DIR]\n"
	"                 [--allow-outside-root] [--max-instances N] WAD...\n"
	"\n"
	"Prints the jobs of a build of the world: every GI volume in the order kiln build bakes\n"
	"them, its key, the higher-priority volumes it blends with, its estimated cost (samples x\n"
	"surfels, pipeline/volume/estimate.h) and the shard of N it goes to with kiln build --shard\n"
	"I/N: volumes that blend together go to one shard, the rest balanced by cost, the same on\n"
	"every machine (docs/farm.md). Nothing is built or read from a cache.\n"
	"\n"
	"  --shards N             machines to split among (default 1)\n"
	"  --json                 one JSON object on stdout: \"jobs\" (volume, key, deps, samples,\n"
	"                         surfels, cost, unit, shard), \"load\" per shard and \"matrix\",\n"
	"                         the --shard values (\"0/4\", ...) for a CI matrix\n"
	"  --device cpu|vulkan    the backend the keys are for, as kiln build's (default cpu)\n"
	"  --root DIR, --allow-outside-root, --max-instances N   as for kiln check\n";

typedef struct plan_opts { uint32_t shards; bool json; const char *device; } plan_opts;

static int plan_opt(void *user, int argc, char **argv, int i)
{
	plan_opts *o = user;
	if (strcmp(argv[i], "--json") == 0) {
		o->json = true;
		return 1;
	}
	if (strcmp(argv[i], "--shards") == 0 || strcmp(argv[i], "--device") == 0) {
		if (i + 1 >= argc) {
			fprintf(stderr, "kiln plan: %s needs a value\n", argv[i]);
			return -1;
		}
		if (argv[i][2] == 'd') {
			o->device = argv[i + 1];
			if (strcmp(o->device, "cpu") && strcmp(o->device, "vulkan")) {
				fprintf(stderr, "kiln plan: --device needs cpu or vulkan, got '%s'\n", o->device);
				return -1;
			}
			return 2;
		}
		char *end;
		long n = strtol(argv[i + 1], &end, 10);
		if (*end || end == argv[i + 1] || n < 1 || n > 65536) {
			fprintf(stderr, "kiln plan: --shards needs a number from 1 to 65536, got '%s'\n",
				argv[i + 1]);
			return -1;
		}
		o->shards = (uint32_t)n;
		return 2;
	}
	return 0;
}

static void json_str(const char *s)
{
	putchar('"');
	for (; *s; s++) {
		unsigned char ch = (unsigned char)*s;
		if (ch == '"' || ch == '\\')
			printf("\\%c", ch);
		else if (ch < 0x20)
			printf("\\u%04x", ch);
		else
			putchar(ch);
	}
	putchar('"');
}

int kc_cmd_plan(int argc, char **argv)
{
	kc_world_args wa;
	plan_opts o = {.shards = 1, .device = "cpu"};
	int rc = kc_parse_world_args(argc, argv, 1, "plan", help, &wa, plan_opt, &o);
	if (rc) {
		free(wa.wads);
		return rc < 0 ? KC_EXIT_OK : rc;
	}
	kp_world w;
	rc = kc_load_world(&wa, &w);
	free(wa.wads);
	if (rc)
		return rc;
	kf_error err = {0};
	kp_plan p = {0};
	kp_shard_plan sp = {0};
	kp_plan_options po = {.backend = o.device};
	if (kp_plan_make(&w, &po, &p, &err) != 0 || kp_shard_plan_make(&p, o.shards, &sp, &err) != 0) {
		rc = kc_report(&err);
		goto out;
	}
	if (o.json) {
		printf("{\"backend\":\"%s\",\"shards\":%u,\"jobs\":[", o.device, o.shards);
		for (uint32_t i = 0; i < p.count; i++) {
			uint32_t v = p.order[i];
			const kp_plan_target *t = &p.t[v];
			const kp_shard_job *j = &sp.jobs[v];
			printf("%s{\"volume\":", i ? "," : "");
			json_str(t->id);
			printf(",\"key\":\"%s\",\"deps\":[", t->key_hex);
			for (uint32_t k = 0; k < t->dep_count; k++) {
				fputs(k ? "," : "", stdout);
				json_str(p.t[t->deps[k]].id);
			}
			printf("],\"samples\":%llu,\"surfels\":%llu,\"cost\":%.17g,\"unit\":",
				(unsigned long long)j->samples, (unsigned long long)j->surfels, j->cost);
			json_str(p.t[j->unit].id);
			printf(",\"shard\":%u}", j->shard);
		}
		fputs("],\"load\":[", stdout);
		for (uint32_t s = 0; s < o.shards; s++)
			printf("%s%.17g", s ? "," : "", sp.load[s]);
		fputs("],\"matrix\":[", stdout);
		for (uint32_t s = 0; s < o.shards; s++)
			printf("%s\"%u/%u\"", s ? "," : "", s, o.shards);
		fputs("]}\n", stdout);
	} else {
		printf("%-6s %-16s %-12s %s\n", "shard", "key", "cost", "volume (blends with)");
		for (uint32_t i = 0; i < p.count; i++) {
			uint32_t v = p.order[i];
			const kp_plan_target *t = &p.t[v];
			printf("%-6u %.16s %-12.4g %s", sp.jobs[v].shard, t->key_hex, sp.jobs[v].cost, t->id);
			for (uint32_t k = 0; k < t->dep_count; k++)
				printf("%s%s", k ? ", " : " (", p.t[t->deps[k]].id);
			puts(t->dep_count ? ")" : "");
		}
		for (uint32_t s = 0; s < o.shards; s++)
			printf("shard %u/%u: cost %.4g\n", s, o.shards, sp.load[s]);
	}
	fflush(stdout);
out:
	kp_shard_plan_free(&sp);
	kp_plan_free(&p);
	kp_world_free(&w);
	return rc;
}
