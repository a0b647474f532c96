/* sky.c - equirectangular sky -> L1 SH, and the sky SH file (see sky.h). */
#include "formats/sky.h"

#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <jansson.h>

#include "formats/alloc.h"
#include "formats/atomic_write.h"
#include "formats/exr.h"
#include "formats/json.h"

#define SKY_PI 3.14159265358979323846

/* Texel -> direction. The skies are Blender equirectangular renders (manifests/sky/README.md):
 * row 0 is the zenith, so the polar angle from +up is theta = pi * v. Across the image, the
 * centre (u = 0.5) faces Blender +Y and three quarters across (u = 0.75) faces Blender +X, so
 * with a = 2 pi (u - 0.5) the Blender direction is
 *     (x_b, y_b, z_b) = (sin(theta) sin(a), sin(theta) cos(a), cos(theta))
 * (a = 0 -> +Y_b, a = pi/2 -> +X_b, a = -pi/2 (u = 0.25) -> -X_b). Blender's glTF exporter
 * maps +X_b -> +X, +Y_b -> -Z, +Z_b -> +Y (a rotation, det +1), so in kiln's world axes
 *     x = sin(theta) sin(a),  y = cos(theta),  z = -sin(theta) cos(a):
 * u = 0.5 faces -Z, u = 0.75 faces +X, u = 0 and 1 face +Z, u = 0.25 faces -X. */
void kp_sky_texel_dir(double u, double v, double dir[3])
{
	double theta = SKY_PI * v, a = 2.0 * SKY_PI * (u - 0.5);
	double st = sin(theta);
	dir[0] = st * sin(a);
	dir[1] = cos(theta);
	dir[2] = -st * cos(a);
}

int kp_sky_project(const float *rgba, uint32_t w, uint32_t h, float sh_out[4][3], kf_error *err)
{
	if (!rgba || w == 0 || h == 0)
		return kf_fail(err, KF_ERR_SCHEMA, "sky image is empty (%ux%u)", w, h);
	double acc[4][3] = {{0}};
	double dphi = 2.0 * SKY_PI / w;
	for (uint32_t j = 0; j < h; j++) {
		/* Exact solid angle of a texel of row j: (cos theta0 - cos theta1) dphi; the rows sum
		 * to exactly 4 pi, so a constant sky gives exactly c 4 pi Y0. */
		double t0 = SKY_PI * j / h, t1 = SKY_PI * (j + 1) / h;
		double domega = (cos(t0) - cos(t1)) * dphi;
		double v = (j + 0.5) / h;
		double row[4][3] = {{0}};
		for (uint32_t i = 0; i < w; i++) {
			const float *px = rgba + ((size_t)j * w + i) * 4;
			if (!isfinite(px[0]) || !isfinite(px[1]) || !isfinite(px[2]))
				return kf_fail(err, KF_ERR_SCHEMA, "sky texel (%u, %u) is not finite", i, j);
			double d[3];
			kp_sky_texel_dir((i + 0.5) / w, v, d);
			double y[4] = {0.282095, 0.488603 * d[1], 0.488603 * d[2], 0.488603 * d[0]};
			for (int c = 0; c < 4; c++)
				for (int ch = 0; ch < 3; ch++)
					row[c][ch] += px[ch] * y[c];
		}
		for (int c = 0; c < 4; c++)
			for (int ch = 0; ch < 3; ch++)
				acc[c][ch] += row[c][ch] * domega;
	}
	for (int c = 0; c < 4; c++)
		for (int ch = 0; ch < 3; ch++)
			sh_out[c][ch] = (float)acc[c][ch];
	return 0;
}

int kp_sky_project_file(const char *path, kp_sky_sh *out, kf_error *err)
{
	memset(out, 0, sizeof *out);
	uint32_t w, h;
	float *rgba = NULL;
	if (kf_exr_read_rgba(path, &w, &h, &rgba, err) != 0)
		return -1;
	int r = kp_sky_project(rgba, w, h, out->sh, err);
	free(rgba);
	if (r != 0) {
		kf_error_prefix(err, "%s", path);
		return -1;
	}
	snprintf(out->source, sizeof out->source, "%s", path);
	return 0;
}

int kp_sky_sh_write(const char *path, const kp_sky_sh *sky, kf_error *err)
{
	/* a failed jansson allocation leaves a value out without a word (json_array_append_new
	 * of NULL), so whether any failed is asked once, after the text is made */
	kf_json_alloc_reset();
	json_t *root = json_object();
	json_t *sh = json_array();
	for (int c = 0; c < 4; c++) {
		json_t *row = json_array();
		for (int ch = 0; ch < 3; ch++)
			json_array_append_new(row, json_real(sky->sh[c][ch]));
		json_array_append_new(sh, row);
	}
	json_object_set_new(root, "format", json_string("kiln-sky-sh"));
	json_object_set_new(root, "version", json_integer(KP_SKY_SH_VERSION));
	json_object_set_new(root, "source", json_string(sky->source));
	json_object_set_new(root, "basis", json_string(
		"real L1 SH of incoming sky radiance, [coef][R,G,B]: Y0=0.282095, Y1=0.488603*y, "
		"Y2=0.488603*z, Y3=0.488603*x; glTF axes, +Y up"));
	json_object_set_new(root, "sh", sh);
	char *text = json_dumps(root, JSON_INDENT(2) | JSON_PRESERVE_ORDER | JSON_REAL_PRECISION(9));
	json_decref(root);
	if (kf_json_alloc_failed()) {
		free(text);
		return kf_nomem(err, "%s: sky SH JSON", path);
	}
	if (!text)
		return kf_fail(err, KF_ERR_INTERNAL, "%s: cannot format sky SH JSON (source path not UTF-8?)", path);

	/* the text plus a final newline, replaced atomically (with the directory fsync) */
	size_t len = strlen(text);
	char *buf = kf_realloc(text, len + 2);
	if (!buf) {
		free(text);
		return kf_nomem(err, "%s: sky SH JSON", path);
	}
	buf[len] = '\n';
	buf[len + 1] = 0;
	int ret = kf_write_atomic(path, buf, len + 1, err);
	free(buf);
	return ret;
}

int kp_sky_sh_read(const char *path, kp_sky_sh *out, kf_error *err)
{
	memset(out, 0, sizeof *out);
	json_error_t je;
	kf_json_load_begin();
	json_t *root = json_load_file(path, JSON_REJECT_DUPLICATES, &je);
	if (kf_json_load_end() || (!root && json_error_code(&je) == json_error_out_of_memory)) {
		json_decref(root);
		return kf_nomem(err, "%s: reading sky SH JSON", path);
	}
	if (!root) {
		if (je.line < 0)
			return kf_fail(err, errno == ENOENT ? KF_ERR_MISSING : KF_ERR_IO, "%s: %s", path, je.text);
		return kf_fail_at(err, KF_ERR_SYNTAX, path, je.line, je.column, "%s", je.text);
	}
	int ret = -1;
	const char *fmt = json_string_value(json_object_get(root, "format"));
	json_t *ver = json_object_get(root, "version");
	json_t *sh = json_object_get(root, "sh");
	if (!fmt || strcmp(fmt, "kiln-sky-sh") != 0) {
		kf_fail(err, KF_ERR_SCHEMA, "%s: \"format\" is not \"kiln-sky-sh\"", path);
		goto done;
	}
	if (!json_is_integer(ver) || json_integer_value(ver) < 1) {
		kf_fail(err, KF_ERR_SCHEMA, "%s: \"version\" must be a positive integer", path);
		goto done;
	}
	if (json_integer_value(ver) > KP_SKY_SH_VERSION) {
		kf_fail(err, KF_ERR_VERSION, "%s: sky SH version %lld is newer than this kiln's %d", path,
			(long long)json_integer_value(ver), KP_SKY_SH_VERSION);
		goto done;
	}
	if (!json_is_array(sh) || json_array_size(sh) != 4) {
		kf_fail(err, KF_ERR_SCHEMA, "%s: \"sh\" must be an array of 4 [r, g, b] arrays", path);
		goto done;
	}
	for (int c = 0; c < 4; c++) {
		json_t *row = json_array_get(sh, (size_t)c);
		if (!json_is_array(row) || json_array_size(row) != 3) {
			kf_fail(err, KF_ERR_SCHEMA, "%s: \"sh\"[%d] must be an array of 3 numbers", path, c);
			goto done;
		}
		for (int ch = 0; ch < 3; ch++) {
			json_t *v = json_array_get(row, (size_t)ch);
			if (!json_is_number(v) || !isfinite(json_number_value(v))) {
				kf_fail(err, KF_ERR_SCHEMA, "%s: \"sh\"[%d][%d] is not a finite number", path, c, ch);
				goto done;
			}
			out->sh[c][ch] = (float)json_number_value(v);
		}
	}
	const char *src = json_string_value(json_object_get(root, "source"));
	snprintf(out->source, sizeof out->source, "%s", src ? src : "");
	ret = 0;
done:
	json_decref(root);
	return ret;
}

void kp_sky_sh_rotate(const float in[4][3], const double R[9], float out[4][3])
{
	for (int ch = 0; ch < 3; ch++) {
		double v[3] = { in[3][ch], in[1][ch], in[2][ch] }; /* x, y, z */
		double r[3];
		for (int i = 0; i < 3; i++)
			r[i] = R[i * 3] * v[0] + R[i * 3 + 1] * v[1] + R[i * 3 + 2] * v[2];
		out[0][ch] = in[0][ch];
		out[1][ch] = (float)r[1];
		out[2][ch] = (float)r[2];
		out[3][ch] = (float)r[0];
	}
}

void kp_sky_yaw_matrix(double deg, double R[9])
{
	double a = deg * SKY_PI / 180, c = cos(a), s = sin(a);
	const double m[9] = { c, 0, s, 0, 1, 0, -s, 0, c };
	memcpy(R, m, sizeof m);
}
