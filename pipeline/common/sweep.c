/* sweep.c - see sweep.h. */
#include "pipeline/common/sweep.h"

#include <dirent.h>
#include <stdio.h>
#include <unistd.h>

void kp_dir_keep_only(const char *dir, const kp_strmap *keep)
{
	DIR *d = opendir(dir);
	if (!d)
		return;
	struct dirent *e;
	while ((e = readdir(d))) {
		uint32_t x;
		if (e->d_name[0] == '.' || kp_strmap_get(keep, e->d_name, &x))
			continue;
		char path[4096 + 256];
		snprintf(path, sizeof path, "%s/%s", dir, e->d_name);
		unlink(path);
	}
	closedir(d);
}
