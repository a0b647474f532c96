/* remote.h - kiln build's shared-cache options (--remote-cache, --remote-upload, --cache-salt,
 * --remote-timeout, kiln.project's settings, KILN_REMOTE_HEADER) and the summary line of what
 * the remote did (docs/farm.md). */
#ifndef KILN_CMD_REMOTE_H
#define KILN_CMD_REMOTE_H

#include <stdbool.h>
#include <stdio.h>

#include "cmd/cmd.h"
#include "pipeline/build/build.h"
#include "pipeline/build/project.h"
#include "pipeline/build/remote.h"

/* The command line's remote options, before kiln.project fills what they leave unset. */
typedef struct kc_remote_args {
	const char *url;      /* --remote-cache URL */
	bool none;            /* --no-remote-cache: not the project's either */
	int upload;           /* -1 unset (read only), 0 --no-remote-upload, 1 --remote-upload */
	const char *salt;     /* --cache-salt TEXT */
	double timeout;       /* --remote-timeout SECONDS; 0 unset */
} kc_remote_args;

#define KC_REMOTE_ARGS_INIT {NULL, false, -1, NULL, 0}

/* The help lines of those options (a string literal, for a command's help text). */
#define KC_REMOTE_HELP \
	"  --remote-cache URL   a shared cache behind the local one, spoken as Bazel's HTTP cache\n" \
	"                       (GET/HEAD/PUT URL/ac/<key>, URL/cas/<sha256>: nginx WebDAV,\n" \
	"                       bazel-remote); default: kiln.project's remote_cache (docs/farm.md)\n" \
	"  --no-remote-cache    no shared cache, whatever kiln.project says\n" \
	"  --remote-upload      upload what this build bakes (the farm); default: read only\n" \
	"  --no-remote-upload   read only (the default: artists read, the farm writes)\n" \
	"  --remote-timeout S   seconds one request may take (default 60; kiln.project's\n" \
	"                       remote_timeout); a failing remote is retried twice, then left\n" \
	"                       for the rest of the build, which bakes locally (one warning)\n" \
	"  --cache-salt TEXT    file cache entries, local and remote, under this salt as well as\n" \
	"                       the key: entries of another salt are never read (default:\n" \
	"                       kiln.project's cache_salt); outputs do not change\n" \
	"                       (KILN_REMOTE_HEADER in the environment: \"Name: value\" lines sent\n" \
	"                       with every request, e.g. \"Authorization: Bearer ...\"; never printed)\n"

/* Handles a remote option at argv[*i]; true when it consumed it (a bad value is reported and
 * sets *bad). */
bool kc_remote_arg(int argc, char **argv, int *i, kc_remote_args *ra, int *bad);

/* What the build gets: the options (ro->url NULL: no remote) and the salt, the command line
 * over kiln.project (found from wa: --root, else the first wad's directory upwards), the
 * header lines from KILN_REMOTE_HEADER. proj holds the strings ro and *salt point into until
 * kp_project_free. 0, or the exit code of the error it reported (a bad kiln.project: 3; a bad
 * header: 2). */
int kc_remote_setup(const kc_remote_args *ra, const kc_world_args *wa, kp_project *proj,
	kp_remote_options *ro, const char **salt);

/* The summary's line of what the remote did ("kiln: remote cache URL: ..."), to f; nothing
 * when no request was made. */
void kc_remote_summary(FILE *f, const kp_build_result *res, const kp_remote_options *ro);

/* The same as a JSON member for the done event (",\"remote\":{...}"), or "" (into buf). */
void kc_remote_json(char *buf, size_t n, const kp_build_result *res);

#endif
