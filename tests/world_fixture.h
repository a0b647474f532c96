/* world_fixture.h - writes small worlds (manifests and one-mesh glTF files) into a temporary
 * directory for the flattening and command tests. */
#ifndef KILN_WORLD_FIXTURE_H
#define KILN_WORLD_FIXTURE_H

#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <ftw.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <unistd.h>

/* The directories fx_tmpdir made, removed when the test's process exits (not a child it
 * forked, whose exit runs the same handlers), unless KILN_KEEP_TMP is set (as test_gltf.c): thousands of
 * runs once left thousands of them in /tmp. */
static char fx_made[64][64];
static int fx_made_count;
static pid_t fx_made_pid;

static inline int fx_remove_one(const char *p, const struct stat *st, int flag, struct FTW *f)
{
	(void)st;
	(void)flag;
	(void)f;
	remove(p);
	return 0;
}

static inline void fx_remove_made(void)
{
	if (getpid() != fx_made_pid || getenv("KILN_KEEP_TMP"))
		return;
	for (int i = 0; i < fx_made_count; i++)
		nftw(fx_made[i], fx_remove_one, 16, FTW_DEPTH | FTW_PHYS);
}

/* A fresh directory under /tmp; the path is static per call slot. */
static inline const char *fx_tmpdir(void)
{
	static char buf[4][64];
	static int slot;
	char *b = buf[slot++ & 3];
	snprintf(b, 64, "/tmp/kiln-test-XXXXXX");
	if (!mkdtemp(b)) {
		perror("mkdtemp");
		exit(2);
	}
	if (fx_made_count == 0) {
		fx_made_pid = getpid();
		atexit(fx_remove_made);
	}
	if (fx_made_count < 64)
		snprintf(fx_made[fx_made_count++], sizeof fx_made[0], "%s", b);
	return b;
}

/* dir/rel, in one of 4 static buffers used in turn. */
static inline const char *fx_path(const char *dir, const char *rel)
{
	static char buf[4][4096];
	static int slot;
	char *b = buf[slot++ & 3];
	snprintf(b, 4096, "%s/%s", dir, rel);
	return b;
}

/* Whether dir/rel exists. */
static inline int fx_exists(const char *dir, const char *rel)
{
	return access(fx_path(dir, rel), F_OK) == 0;
}

/* Writes printf-formatted text to dir/rel, creating parent directories. */
static inline void fx_write(const char *dir, const char *rel, const char *fmt, ...)
{
	char path[4096];
	snprintf(path, sizeof path, "%s/%s", dir, rel);
	for (char *p = path + strlen(dir) + 1; *p; p++)
		if (*p == '/') {
			*p = 0;
			mkdir(path, 0777);
			*p = '/';
		}
	FILE *f = fopen(path, "wb");
	if (!f) {
		perror(path);
		exit(2);
	}
	va_list ap;
	va_start(ap, fmt);
	vfprintf(f, fmt, ap);
	va_end(ap);
	fclose(f);
}

static inline void fx_b64(const uint8_t *in, size_t n, char *out)
{
	static const char t[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
	size_t o = 0;
	for (size_t i = 0; i < n; i += 3) {
		uint32_t v = (uint32_t)in[i] << 16 | (i + 1 < n ? (uint32_t)in[i + 1] << 8 : 0) |
			(i + 2 < n ? in[i + 2] : 0);
		out[o++] = t[v >> 18 & 63];
		out[o++] = t[v >> 12 & 63];
		out[o++] = i + 1 < n ? t[v >> 6 & 63] : '=';
		out[o++] = i + 2 < n ? t[v & 63] : '=';
	}
	out[o] = 0;
}

/* Writes a glTF with one triangle mesh (vertices (0,0,0) (1,0,0) (0,1,0), normal +Z) and the
 * given "nodes" and "scenes" JSON (node 0.. may use "mesh": 0); extras allowed. */
static inline void fx_gltf(const char *dir, const char *rel, const char *nodes_json, const char *scene_nodes)
{
	float pos[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
	char b64[64];
	fx_b64((const uint8_t *)pos, sizeof pos, b64);
	fx_write(dir, rel,
		"{\"asset\": {\"version\": \"2.0\"},\n"
		" \"buffers\": [{\"byteLength\": 36, \"uri\": \"data:application/octet-stream;base64,%s\"}],\n"
		" \"bufferViews\": [{\"buffer\": 0, \"byteOffset\": 0, \"byteLength\": 36}],\n"
		" \"accessors\": [{\"bufferView\": 0, \"componentType\": 5126, \"count\": 3, \"type\": \"VEC3\",\n"
		"   \"min\": [0, 0, 0], \"max\": [1, 1, 0]}],\n"
		" \"meshes\": [{\"name\": \"tri\", \"primitives\": [{\"attributes\": {\"POSITION\": 0}}]}],\n"
		" \"nodes\": %s,\n"
		" \"scenes\": [{\"nodes\": %s}], \"scene\": 0}\n",
		b64, nodes_json, scene_nodes);
}

/* Writes a glTF whose one mesh is the inside of the box [-h, h]^3: 12 triangles, normals
 * pointing in (a closed room), in node 0 with the given extra node JSON after "mesh": 0. */
static inline void fx_room_gltf(const char *dir, const char *rel, float h)
{
	float v[36 * 6];
	int n = 0;
	for (int axis = 0; axis < 3; axis++)
		for (int sgn = -1; sgn <= 1; sgn += 2) {
			int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
			float q[4][2] = { { -h, -h }, { h, -h }, { h, h }, { -h, h } };
			const int idx[6] = { 0, 1, 2, 0, 2, 3 };
			for (int k = 0; k < 6; k++) {
				float *o = v + n++ * 6;
				o[axis] = sgn * h;
				o[a1] = q[idx[k]][0];
				o[a2] = q[idx[k]][1];
				o[3] = o[4] = o[5] = 0;
				o[3 + axis] = (float)-sgn; /* in */
			}
		}
	/* positions then normals, 36 vertices each */
	float pos[36 * 3], nrm[36 * 3];
	for (int i = 0; i < 36; i++)
		for (int k = 0; k < 3; k++) {
			pos[i * 3 + k] = v[i * 6 + k];
			nrm[i * 3 + k] = v[i * 6 + 3 + k];
		}
	uint8_t buf[sizeof pos + sizeof nrm];
	memcpy(buf, pos, sizeof pos);
	memcpy(buf + sizeof pos, nrm, sizeof nrm);
	char b64[2048];
	fx_b64(buf, sizeof buf, b64);
	fx_write(dir, rel,
		"{\"asset\": {\"version\": \"2.0\"},\n"
		" \"buffers\": [{\"byteLength\": %u, \"uri\": \"data:application/octet-stream;base64,%s\"}],\n"
		" \"bufferViews\": [{\"buffer\": 0, \"byteOffset\": 0, \"byteLength\": 432},\n"
		"   {\"buffer\": 0, \"byteOffset\": 432, \"byteLength\": 432}],\n"
		" \"accessors\": [{\"bufferView\": 0, \"componentType\": 5126, \"count\": 36, \"type\": \"VEC3\",\n"
		"   \"min\": [%g, %g, %g], \"max\": [%g, %g, %g]},\n"
		"   {\"bufferView\": 1, \"componentType\": 5126, \"count\": 36, \"type\": \"VEC3\"}],\n"
		" \"meshes\": [{\"name\": \"room\", \"primitives\": [{\"attributes\": {\"POSITION\": 0, \"NORMAL\": 1}}]}],\n"
		" \"nodes\": [{\"name\": \"room\", \"mesh\": 0}],\n"
		" \"scenes\": [{\"nodes\": [0]}], \"scene\": 0}\n",
		(unsigned)sizeof buf, b64, -h, -h, -h, h, h, h);
}

#endif
