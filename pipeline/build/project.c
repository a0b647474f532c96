/* project.c - kiln.project's settings. */
#include "pipeline/build/project.h"

#include <errno.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "formats/alloc.h"
#include "formats/json.h"
#include "formats/read_file.h"
#include "pipeline/world/world.h"

void kp_project_free(kp_project *p)
{
	free(p->path);
	free(p->remote_cache);
	free(p->cache_salt);
	memset(p, 0, sizeof *p);
}

static bool blank(const char *s, size_t n)
{
	for (size_t i = 0; i < n; i++)
		if (s[i] != ' ' && s[i] != '\t' && s[i] != '\n' && s[i] != '\r')
			return false;
	return true;
}

/* A string setting: a non-empty string without control characters, copied to *out. */
static int take_string(const char *path, const kf_json *v, const char *name, char **out,
	kf_error *err)
{
	if (v->type != KF_JSON_STRING)
		return kf_fail_at(err, KF_ERR_SCHEMA, path, v->pos.line, v->pos.col,
			"%s must be a string, got %s", name, kf_json_kind(v));
	for (size_t i = 0; i < v->string_len; i++)
		if ((unsigned char)v->string[i] < ' ')
			return kf_fail_at(err, KF_ERR_SCHEMA, path, v->pos.line, v->pos.col,
				"%s must not hold control characters", name);
	if (v->string_len == 0)
		return kf_fail_at(err, KF_ERR_SCHEMA, path, v->pos.line, v->pos.col,
			"%s is empty (leave it out for none)", name);
	*out = kf_strdup(v->string);
	return *out ? 0 : kf_nomem(err, "%s: %s", path, name);
}

int kp_project_read(const char *path, kp_project *p, kf_error *err)
{
	memset(p, 0, sizeof *p);
	void *text;
	size_t len;
	if (kf_read_file(path, &text, &len, err) != 0)
		return -1;
	p->path = kf_strdup(path);
	if (!p->path) {
		free(text);
		return kf_nomem(err, "%s: its path", path);
	}
	if (blank(text, len)) { /* the marker alone: no settings */
		free(text);
		return 0;
	}
	kf_json_doc doc;
	int rc = kf_json_parse(path, text, len, &doc, err);
	free(text);
	if (rc != 0) {
		kf_json_doc_free(&doc);
		kp_project_free(p);
		return -1;
	}
	const kf_json *root = doc.root;
	if (!root || root->type != KF_JSON_OBJECT) {
		rc = kf_fail_at(err, KF_ERR_SCHEMA, path, root ? root->pos.line : 1, root ? root->pos.col : 1,
			"kiln.project must be empty or a JSON object of settings (remote_cache, cache_salt, "
			"remote_timeout), got %s", root ? kf_json_kind(root) : "nothing");
	}
	for (uint32_t i = 0; rc == 0 && i < root->item_count; i++) {
		const kf_json *v = root->items[i];
		if (strcmp(v->key, "remote_cache") == 0) {
			rc = take_string(path, v, "remote_cache", &p->remote_cache, err);
		} else if (strcmp(v->key, "cache_salt") == 0) {
			rc = take_string(path, v, "cache_salt", &p->cache_salt, err);
		} else if (strcmp(v->key, "remote_timeout") == 0) {
			if (v->type != KF_JSON_NUMBER || !(v->number > 0 && v->number <= 3600))
				rc = kf_fail_at(err, KF_ERR_SCHEMA, path, v->pos.line, v->pos.col,
					"remote_timeout must be a number of seconds from 0 to 3600 (not 0), got %s",
					kf_json_kind(v));
			else
				p->remote_timeout = v->number;
		} else if (strcmp(v->key, "remote_upload") == 0) {
			rc = kf_fail_at(err, KF_ERR_SCHEMA, path, v->key_pos.line, v->key_pos.col,
				"remote_upload is not a project setting: a machine that uploads says so on its "
				"command line (kiln build --remote-upload; docs/farm.md)");
		} else {
			rc = kf_fail_at(err, KF_ERR_SCHEMA, path, v->key_pos.line, v->key_pos.col,
				"unknown setting '%s' (kiln.project knows remote_cache, cache_salt, "
				"remote_timeout)", v->key);
		}
	}
	kf_json_doc_free(&doc);
	if (rc != 0)
		kp_project_free(p);
	return rc;
}

/* path made absolute and free of "." and ".." (lexically, as kp_world_load does), in out. */
static void normalize(const char *path, char *out, size_t n)
{
	char buf[PATH_MAX * 2];
	if (path[0] == '/')
		snprintf(buf, sizeof buf, "%s", path);
	else {
		char cwd[PATH_MAX];
		if (!getcwd(cwd, sizeof cwd))
			snprintf(cwd, sizeof cwd, ".");
		snprintf(buf, sizeof buf, "%s/%s", cwd, path);
	}
	size_t o = 0;
	out[0] = 0;
	char *save = NULL;
	for (char *seg = strtok_r(buf, "/", &save); seg; seg = strtok_r(NULL, "/", &save)) {
		if (strcmp(seg, ".") == 0)
			continue;
		if (strcmp(seg, "..") == 0) {
			char *s = strrchr(out, '/');
			o = s ? (size_t)(s - out) : 0;
			out[o] = 0;
			continue;
		}
		int k = snprintf(out + o, n - o, "/%s", seg);
		if (k < 0 || (size_t)k >= n - o)
			break;
		o += (size_t)k;
	}
	if (o == 0)
		snprintf(out, n, "/");
}

int kp_project_load(const char *root, const char *first_wad, kp_project *p, kf_error *err)
{
	memset(p, 0, sizeof *p);
	char dir[PATH_MAX], marker[PATH_MAX + 32];
	struct stat st;
	if (root) {
		normalize(root, dir, sizeof dir);
		snprintf(marker, sizeof marker, "%s/%s", strcmp(dir, "/") ? dir : "", KP_PROJECT_MARKER);
		return stat(marker, &st) == 0 ? kp_project_read(marker, p, err) : 0;
	}
	if (!first_wad)
		return 0;
	normalize(first_wad, dir, sizeof dir);
	for (;;) {
		char *s = strrchr(dir, '/'); /* the directory of what dir names */
		if (!s || s == dir) {
			if (strcmp(dir, "/") == 0)
				break;
			snprintf(dir, sizeof dir, "/");
		} else
			*s = 0;
		snprintf(marker, sizeof marker, "%s/%s", strcmp(dir, "/") ? dir : "", KP_PROJECT_MARKER);
		if (stat(marker, &st) == 0)
			return kp_project_read(marker, p, err);
	}
	return 0;
}
