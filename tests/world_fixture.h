/* world_fixture.h - writes small worlds (manifests and one-mesh glTF files) into a temporary
 * directory for the flattening and command tests. */
#ifndef KILN_WORLD_FIXTURE_H
#define KILN_WORLD_FIXTURE_H

#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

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
	return b;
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

#endif
