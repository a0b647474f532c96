/* bench_flatten.c - time and peak memory to check and flatten the sample world and a generated
 * instance explosion (cup x table x house x village). Prints figures; never pass/fail.
 *
 * usage: bench_flatten [SOURCE_DIR] [N]   (N refnodes per level, default 100: N^3 instances) */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "pipeline/world/world.h"

static double now(void)
{
	struct timespec t;
	clock_gettime(CLOCK_MONOTONIC, &t);
	return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

/* Loads in a child process so each measurement's peak RSS is its own. */
static void measure(const char *label, const char *manifest)
{
	int fd[2];
	if (pipe(fd) != 0)
		return;
	pid_t pid = fork();
	if (pid == 0) {
		close(fd[0]);
		double t0 = now();
		kp_world w;
		kf_error err = {0};
		const char *m[1] = {manifest};
		int rc = kp_world_load(m, 1, NULL, &w, &err);
		double t1 = now();
		struct rusage ru;
		getrusage(RUSAGE_SELF, &ru);
		char buf[2600];
		if (rc != 0)
			snprintf(buf, sizeof buf, "error: %s", err.msg);
		else
			snprintf(buf, sizeof buf, "%10.3f s  %8.1f MiB peak  %10llu instances  %6u meshes  %12llu triangles",
				t1 - t0, (double)ru.ru_maxrss / 1024.0, (unsigned long long)w.instance_count, w.mesh_count,
				(unsigned long long)w.triangle_count);
		if (write(fd[1], buf, strlen(buf) + 1) < 0)
			_exit(1);
		kp_world_free(&w);
		_exit(0);
	}
	close(fd[1]);
	char buf[2600] = {0};
	if (read(fd[0], buf, sizeof buf - 1) < 0)
		buf[0] = 0;
	close(fd[0]);
	waitpid(pid, NULL, 0);
	printf("%-28s %s\n", label, buf);
}

static void write_level(const char *dir, const char *name, const char *ref, int n, double step)
{
	char path[4096];
	snprintf(path, sizeof path, "%s/%s.wad.json", dir, name);
	FILE *f = fopen(path, "w");
	if (!f)
		return;
	fprintf(f, "{\"name\": \"%s\", \"layers\": [], \"refnodes\": [\n", name);
	for (int i = 0; i < n; i++)
		fprintf(f, "%s{\"name\": \"r%d\", \"ref\": \"%s\", \"translation\": [%g, 0, %g]}\n", i ? "," : "", i, ref,
			step * (i % 10), step * (i / 10));
	fprintf(f, "]}\n");
	fclose(f);
}

int main(int argc, char **argv)
{
	const char *src = argc > 1 ? argv[1] : ".";
	int n = argc > 2 ? atoi(argv[2]) : 100;
	char path[4096];
	snprintf(path, sizeof path, "%s/manifests/forest/forest.wad.json", src);
	printf("kiln flatten benchmark (load, validate, flatten, content-hash)\n");
	measure("sample world", path);
	char dir[] = "/tmp/kiln-bench-XXXXXX";
	if (!mkdtemp(dir))
		return 1;
	snprintf(path, sizeof path, "%s/tests/data/gltf-samples/Duck/glTF-Draco/Duck.glb", src);
	char cmd[8192];
	snprintf(cmd, sizeof cmd, "cp '%s' '%s/cup.glb'", path, dir);
	if (system(cmd) != 0)
		return 1;
	write_level(dir, "table", "cup.glb", n, 0.3);
	write_level(dir, "house", "table.wad.json", n, 4);
	write_level(dir, "village", "house.wad.json", n, 50);
	char label[64];
	snprintf(label, sizeof label, "explosion %d^3 (Duck.glb)", n);
	snprintf(path, sizeof path, "%s/village.wad.json", dir);
	measure(label, path);
	snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
	if (system(cmd) != 0)
		return 1;
	return 0;
}
