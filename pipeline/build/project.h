/* project.h - the settings of kiln.project, the file whose directory is the project root
 * (KP_PROJECT_MARKER, pipeline/world/world.h).
 *
 * An empty file (or one of white space only) is a project with no settings, as every project
 * made before settings existed is. Otherwise it is one JSON object:
 *
 *   {"remote_cache": "http://cache.studio:8080/kiln", "cache_salt": "2024-06", "remote_timeout": 30}
 *
 *   remote_cache    the shared cache's URL (kiln build --remote-cache; docs/farm.md)
 *   cache_salt      the salt of every action key (kiln build --cache-salt; cache.h)
 *   remote_timeout  seconds one request to the remote may take (kiln build --remote-timeout)
 *
 * Whether a machine uploads is not a project setting: artists read, the farm writes, and
 * says so on its command line (--remote-upload). The command line wins over the file. */
#ifndef KILN_PROJECT_H
#define KILN_PROJECT_H

#include "formats/error.h"

typedef struct kp_project {
	char *path;             /* the kiln.project read, or NULL when there is none */
	char *remote_cache;     /* NULL when not set */
	char *cache_salt;
	double remote_timeout;  /* 0 when not set */
} kp_project;

/* Finds kiln.project: in root when root is given (the --root of the command), else in the
 * directory of first_wad and its ancestors (the same search kp_world_load makes), and reads
 * it. No file is no settings (0, *p empty). 0, or -1 with err: "kiln.project:L:C: what is
 * wrong" (KF_ERR_SYNTAX, KF_ERR_SCHEMA, KF_ERR_DUPLICATE), KF_ERR_IO, KF_ERR_NOMEM. */
int kp_project_load(const char *root, const char *first_wad, kp_project *p, kf_error *err);

/* Reads the settings of one file. The same errors. */
int kp_project_read(const char *path, kp_project *p, kf_error *err);

void kp_project_free(kp_project *p);

#endif
