/* remote.c - kiln build's shared-cache options and summary (cmd/remote.h). */
#include "cmd/remote.h"

#include <stdlib.h>
#include <string.h>
#include <unistd.h>

bool kc_remote_arg(int argc, char **argv, int *i, kc_remote_args *ra, int *bad)
{
	const char *a = argv[*i];
	bool has = *i + 1 < argc;
	if (strcmp(a, "--remote-cache") == 0) {
		if (!has) {
			fprintf(stderr, "kiln build: --remote-cache needs a URL (http://host:port/path)\n");
			*bad = 1;
			return true;
		}
		ra->url = argv[++*i];
		kf_error err = {0};
		if (kp_remote_check_url(ra->url, &err) != 0) {
			fprintf(stderr, "kiln build: --remote-cache: %s\n", err.msg);
			*bad = 1;
		}
		return true;
	}
	if (strcmp(a, "--no-remote-cache") == 0) {
		ra->none = true;
		return true;
	}
	if (strcmp(a, "--remote-upload") == 0 || strcmp(a, "--no-remote-upload") == 0) {
		ra->upload = a[2] == 'r';
		return true;
	}
	if (strcmp(a, "--cache-salt") == 0) {
		if (!has) {
			fprintf(stderr, "kiln build: --cache-salt needs a text\n");
			*bad = 1;
			return true;
		}
		ra->salt = argv[++*i];
		for (const char *p = ra->salt; *p; p++)
			if ((unsigned char)*p < ' ') {
				fprintf(stderr, "kiln build: --cache-salt must not hold control characters\n");
				*bad = 1;
				break;
			}
		return true;
	}
	if (strcmp(a, "--remote-timeout") == 0) {
		char *end = NULL;
		double v = has ? strtod(argv[*i + 1], &end) : 0;
		if (!has || *end || !(v > 0 && v <= 3600)) {
			fprintf(stderr, "kiln build: --remote-timeout needs seconds, more than 0 and at most "
				"3600, got '%s'\n", has ? argv[*i + 1] : "");
			*bad = 1;
		} else
			ra->timeout = v;
		if (has)
			++*i;
		return true;
	}
	return false;
}

static void on_warn(void *user, const char *msg)
{
	(void)user;
	/* over the status line of a terminal; its next redraw puts it back */
	fprintf(stderr, "%skiln: warning: %s\n", isatty(2) ? "\r\033[K" : "", msg);
	fflush(stderr);
}

int kc_remote_setup(const kc_remote_args *ra, const kc_world_args *wa, kp_project *proj,
	kp_remote_options *ro, const char **salt)
{
	memset(ro, 0, sizeof *ro);
	*salt = NULL;
	kf_error err = {0};
	if (kp_project_load(wa->root, wa->wad_count ? wa->wads[0] : NULL, proj, &err) != 0)
		return kc_report(&err);
	*salt = ra->salt ? ra->salt : proj->cache_salt;
	const char *url = ra->none ? NULL : ra->url ? ra->url : proj->remote_cache;
	if (!url)
		return KC_EXIT_OK;
	if (!ra->url && kp_remote_check_url(url, &err) != 0) {
		fprintf(stderr, "kiln: error: %s: remote_cache: %s\n", proj->path, err.msg);
		return KC_EXIT_INVALID;
	}
	const char *headers = getenv("KILN_REMOTE_HEADER");
	if (headers && !*headers)
		headers = NULL;
	if (kp_remote_check_headers(headers, &err) != 0) {
		fprintf(stderr, "kiln build: KILN_REMOTE_HEADER: %s\n", err.msg);
		return KC_EXIT_USAGE;
	}
	ro->url = url;
	ro->upload = ra->upload == 1;
	ro->headers = headers;
	ro->timeout = ra->timeout > 0 ? ra->timeout : proj->remote_timeout;
	ro->retries = -1;
	ro->warn = on_warn;
	return KC_EXIT_OK;
}

void kc_remote_summary(FILE *f, const kp_build_result *res, const kp_remote_options *ro)
{
	const kp_remote_stats *s = &res->remote;
	if (!res->remote_used || s->requests == 0)
		return;
	char up[96] = "";
	if (ro->upload)
		snprintf(up, sizeof up, ", %llu uploaded", (unsigned long long)s->uploaded);
	fprintf(f, "kiln: remote cache %s: %llu of %llu fetched, %llu missing, %llu bad%s; %llu bytes "
		"down, %llu up%s\n", s->url, (unsigned long long)s->hits, (unsigned long long)s->lookups,
		(unsigned long long)s->misses, (unsigned long long)s->bad, up,
		(unsigned long long)s->bytes_down, (unsigned long long)s->bytes_up,
		s->down ? " (left after a failure)" : s->upload_refused ? " (uploads refused)" : "");
}

void kc_remote_json(char *buf, size_t n, const kp_build_result *res)
{
	const kp_remote_stats *s = &res->remote;
	if (!res->remote_used) {
		buf[0] = 0;
		return;
	}
	snprintf(buf, n, ",\"remote\":{\"lookups\":%llu,\"hits\":%llu,\"misses\":%llu,\"bad\":%llu,"
		"\"uploaded\":%llu,\"requests\":%llu,\"puts\":%llu,\"bytes_down\":%llu,\"bytes_up\":%llu,"
		"\"down\":%s,\"upload_refused\":%s}", (unsigned long long)s->lookups,
		(unsigned long long)s->hits, (unsigned long long)s->misses, (unsigned long long)s->bad,
		(unsigned long long)s->uploaded, (unsigned long long)s->requests,
		(unsigned long long)s->puts, (unsigned long long)s->bytes_down,
		(unsigned long long)s->bytes_up, s->down ? "true" : "false",
		s->upload_refused ? "true" : "false");
}
