/* sample.c - `kiln sample`: baked SH and irradiance at a world position, from the output files. */
#define _XOPEN_SOURCE 700
#include <errno.h>
#include <ftw.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "cmd/cmd.h"
#include "formats/alloc.h"
#include "formats/sampler.h"
#include "formats/sky.h"

static const char help[] =
	"usage: kiln sample OUT_DIR X Y Z [--normal NX NY NZ] [--offset METRES] [--sky FILE]\n"
	"                   [--sky-yaw DEG]\n"
	"       kiln sample OUT_DIR --points FILE [--normal NX NY NZ] [--offset METRES] [--sky FILE]\n"
	"                   [--sky-yaw DEG]\n"
	"\n"
	"Loads every GI volume (*.kvol) under OUT_DIR and prints, for the world position, the volume\n"
	"that serves it (the highest priority one containing it), the four L1 SH coefficients\n"
	"(RGBA: bounce RGB and sky visibility A), and on lines of their own:\n"
	"  bounce: R G B        irradiance of the bounce light for the normal\n"
	"  sky_visibility: V    irradiance a white unit sky gives through the visibility\n"
	"  irradiance: R G B    bounce plus the wad's sky (OUT_DIR/<wad>/sky.json, or --sky)\n"
	"                       applied through the sky visibility (the SH product)\n"
	"--sky-yaw DEG turns the sky about +Y first, right-handed (+X towards -Z), by rotating its\n"
	"L1 SH (formats/sky.h kp_sky_sh_rotate): a turned sky needs no new EXR and no rebake.\n"
	"Irradiance uses the cosine-lobe convolution of the L1 SH, trilinearly filtered, with the\n"
	"runtime's rule where it goes below zero (docs/engine.md): each term, the bounce per channel,\n"
	"the sky's per channel and the visibility, clamped at 0 (the sh lines stay as baked).\n"
	"The normal defaults to +Y; --offset moves the sample point along the normal first (the\n"
	"seed's normal offset against self-occlusion; default 0). Exits 1 when no volume\n"
	"contains the point.\n"
	"--points FILE (\"-\": standard input) answers many points with one load of the volumes:\n"
	"one query a line, X Y Z or X Y Z NX NY NZ (blank lines and # comments skipped); each\n"
	"answer as above followed by an empty line, \"volume: none\" and its point for a point no\n"
	"volume contains (then exit 1, after all of them).\n";

static char **g_paths;
static size_t g_count, g_cap;
static bool g_nomem; /* collect ran out of memory: the walk stopped */

static int collect(const char *path, const struct stat *st, int type, struct FTW *f)
{
	(void)st;
	(void)f;
	size_t n = strlen(path);
	if (type == FTW_F && n > 5 && strcmp(path + n - 5, ".kvol") == 0) {
		if (g_count == g_cap) {
			size_t cap = g_cap ? g_cap * 2 : 16;
			char **np = kf_reallocarray(g_paths, cap, sizeof *np);
			if (!np) {
				g_nomem = true;
				return 1;
			}
			g_paths = np;
			g_cap = cap;
		}
		if (!(g_paths[g_count] = kf_strdup(path))) {
			g_nomem = true;
			return 1;
		}
		g_count++;
	}
	return 0;
}

static void free_paths(void)
{
	for (size_t i = 0; i < g_count; i++)
		free(g_paths[i]);
	free(g_paths);
	g_paths = NULL;
	g_count = g_cap = 0;
}

static int cmp_str(const void *a, const void *b)
{
	return strcmp(*(char *const *)a, *(char *const *)b);
}

static bool parse_num(const char *s, double *out)
{
	char *end;
	*out = strtod(s, &end);
	return end != s && *end == 0;
}

/* Prints the answer at p (normal n, both finite, n not zero); 0, 1 when no volume contains
 * the point (batch: "volume: none" printed), or an exit code (reported). */
static double g_sky_yaw; /* --sky-yaw: degrees the sky is turned about +Y */

static int answer(kf_sampler *s, const char *dir, const char *sky_opt, const double p[3],
	const double n[3], double offset, bool batch)
{
	kf_gi_sample out;
	kf_vec3 P = kf_v3(p[0], p[1], p[2]), N = kf_v3(n[0], n[1], n[2]);
	int32_t vi = kf_sampler_sample(s, P, N, offset, NULL, &out);
	if (vi == KF_SAMPLE_NONE) {
		if (batch)
			printf("volume: none\npoint: %.9g %.9g %.9g\n\n", out.point.x, out.point.y, out.point.z);
		else
			fprintf(stderr, "kiln sample: no GI volume contains (%g, %g, %g)\n", out.point.x,
				out.point.y, out.point.z);
		return KC_EXIT_FAILED;
	}
	const kf_volume *v = &s->volumes[vi];
	kp_sky_sh sky;
	bool have_sky = false;
	char sp[4096];
	const char *sky_path = sky_opt;
	kf_error err = {0};
	if (!sky_path) {
		snprintf(sp, sizeof sp, "%s/%s/sky.json", dir, v->wad);
		FILE *f = fopen(sp, "r");
		if (f) {
			fclose(f);
			sky_path = sp;
		}
	}
	if (sky_path) {
		if (kp_sky_sh_read(sky_path, &sky, &err) != 0)
			return kc_report(&err);
		if (g_sky_yaw != 0) {
			double R[9];
			kp_sky_yaw_matrix(g_sky_yaw, R);
			kp_sky_sh_rotate(sky.sh, R, sky.sh);
		}
		have_sky = true;
		kf_sampler_sample(s, P, N, offset, (const float(*)[3])sky.sh, &out);
	}
	printf("volume: %s/%s\n", v->wad, v->name);
	printf("point: %.9g %.9g %.9g\n", out.point.x, out.point.y, out.point.z);
	for (int c = 0; c < 4; c++)
		printf("sh%d: %.9g %.9g %.9g %.9g\n", c, out.sh[c * 4], out.sh[c * 4 + 1], out.sh[c * 4 + 2],
			out.sh[c * 4 + 3]);
	printf("bounce: %.9g %.9g %.9g\n", out.bounce[0], out.bounce[1], out.bounce[2]);
	printf("sky_visibility: %.9g\n", out.sky_vis);
	printf("sky: %s\n", have_sky ? sky_path : "none");
	printf("irradiance: %.9g %.9g %.9g\n", out.total[0], out.total[1], out.total[2]);
	if (batch)
		printf("\n");
	return KC_EXIT_OK;
}

/* Reads one query line of --points: X Y Z [NX NY NZ]. 1 a query, 0 a blank or comment line,
 * -1 not a query. */
static int parse_query(char *line, double p[3], double n[3])
{
	char *h = strchr(line, '#');
	if (h)
		*h = 0;
	double x[6];
	int k = 0;
	for (char *t = strtok(line, " \t\r\n"); t; t = strtok(NULL, " \t\r\n")) {
		if (k == 6 || !parse_num(t, &x[k]) || !isfinite(x[k]))
			return -1;
		k++;
	}
	if (k == 0)
		return 0;
	if (k != 3 && k != 6)
		return -1;
	memcpy(p, x, 3 * sizeof *p);
	if (k == 6) {
		memcpy(n, x + 3, 3 * sizeof *n);
		double l = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
		if (!isfinite(l) || !(l > 0))
			return -1;
	}
	return 1;
}

int kc_cmd_sample(int argc, char **argv)
{
	for (int i = 1; i < argc; i++)
		if (kc_is_help(argv[i])) {
			fputs(help, stdout);
			return KC_EXIT_OK;
		}
	const char *dir = NULL, *sky_path = NULL, *points = NULL;
	double p[3], n[3] = {0, 1, 0}, offset = 0;
	int np = 0;
	for (int i = 1; i < argc; i++) {
		const char *a = argv[i];
		if (strcmp(a, "--normal") == 0 && i + 3 < argc) {
			for (int k = 0; k < 3; k++)
				if (!parse_num(argv[i + 1 + k], &n[k])) {
					fprintf(stderr, "kiln sample: --normal needs three numbers\n");
					return KC_EXIT_USAGE;
				}
			i += 3;
		} else if (strcmp(a, "--offset") == 0 && i + 1 < argc) {
			if (!parse_num(argv[++i], &offset)) {
				fprintf(stderr, "kiln sample: --offset needs a number\n");
				return KC_EXIT_USAGE;
			}
		} else if (strcmp(a, "--sky") == 0 && i + 1 < argc) {
			sky_path = argv[++i];
		} else if (strcmp(a, "--sky-yaw") == 0 && i + 1 < argc) {
			if (!parse_num(argv[++i], &g_sky_yaw) || !isfinite(g_sky_yaw)) {
				fprintf(stderr, "kiln sample: --sky-yaw needs degrees\n");
				return KC_EXIT_USAGE;
			}
		} else if (strcmp(a, "--points") == 0 && i + 1 < argc) {
			points = argv[++i];
		} else if (!dir && a[0] != '-') {
			dir = a;
		} else if (np < 3 && parse_num(a, &p[np])) {
			np++;
		} else if (dir && np < 3 && a[0] != '-') {
			fprintf(stderr, "kiln sample: %c is '%s', not a number (kiln sample OUT_DIR X Y Z)\n",
				"XYZ"[np], a);
			return KC_EXIT_USAGE;
		} else {
			fprintf(stderr, "kiln sample: unexpected argument '%s' (kiln sample --help)\n", a);
			return KC_EXIT_USAGE;
		}
	}
	if (!dir || np != (points ? 0 : 3)) {
		fputs(help, stderr);
		return KC_EXIT_USAGE;
	}
	if (points)
		p[0] = p[1] = p[2] = 0; /* checked per line */
	/* strtod reads "nan" and "inf", and a zero normal has no direction: the sampler would
	 * silently take +Y for it */
	for (int k = 0; k < 3; k++)
		if (!isfinite(p[k])) {
			fprintf(stderr, "kiln sample: the position must be finite, got %g %g %g\n", p[0], p[1],
				p[2]);
			return KC_EXIT_USAGE;
		}
	double nlen = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]); /* what the sampler divides by */
	if (!isfinite(nlen) || !(nlen > 0)) {
		fprintf(stderr, "kiln sample: --normal %g %g %g is not a direction (zero or not finite): "
			"give a finite, non-zero vector (it is normalised; the default is 0 1 0)\n", n[0], n[1], n[2]);
		return KC_EXIT_USAGE;
	}
	if (!isfinite(offset)) {
		fprintf(stderr, "kiln sample: --offset must be finite, got %g\n", offset);
		return KC_EXIT_USAGE;
	}
	g_count = 0;
	g_nomem = false;
	int walked = nftw(dir, collect, 16, FTW_PHYS);
	if (g_nomem) {
		free_paths();
		char what[4200];
		snprintf(what, sizeof what, "%s: paths of the GI volumes", dir);
		return kc_nomem(what);
	}
	if (walked != 0) {
		bool nomem = walked < 0 && errno == ENOMEM; /* nftw's own memory */
		free_paths();
		if (nomem) {
			fprintf(stderr, "kiln sample: %s: out of memory walking the directory\n", dir);
			return KC_EXIT_NOMEM;
		}
		fprintf(stderr, "kiln sample: cannot read %s\n", dir);
		return KC_EXIT_IO;
	}
	if (g_count == 0) {
		fprintf(stderr, "kiln sample: no GI volumes (*.kvol) under %s\n", dir);
		return KC_EXIT_IO;
	}
	qsort(g_paths, g_count, sizeof *g_paths, cmp_str);
	kf_sampler s;
	kf_error err = {0};
	int rc = kf_sampler_load(&s, (const char *const *)g_paths, (uint32_t)g_count, &err);
	free_paths();
	if (rc != 0)
		return kc_report(&err);
	if (!points) {
		rc = answer(&s, dir, sky_path, p, n, offset, false);
		kf_sampler_free(&s);
		return rc;
	}
	FILE *in = strcmp(points, "-") == 0 ? stdin : fopen(points, "r");
	if (!in) {
		fprintf(stderr, "kiln sample: %s: %s\n", points, strerror(errno));
		kf_sampler_free(&s);
		return KC_EXIT_IO;
	}
	char line[4096];
	rc = KC_EXIT_OK;
	for (unsigned ln = 1; fgets(line, sizeof line, in); ln++) {
		double q[3], qn[3] = {n[0], n[1], n[2]};
		int k = parse_query(line, q, qn);
		if (k < 0) {
			fprintf(stderr, "kiln sample: %s:%u: not a query (X Y Z or X Y Z NX NY NZ, finite, "
				"a non-zero normal)\n", points, ln);
			rc = KC_EXIT_USAGE;
			break;
		}
		if (k == 0)
			continue;
		int r = answer(&s, dir, sky_path, q, qn, offset, true);
		if (r == KC_EXIT_FAILED)
			rc = rc == KC_EXIT_OK ? KC_EXIT_FAILED : rc;
		else if (r != KC_EXIT_OK) {
			rc = r;
			break;
		}
	}
	if (in != stdin)
		fclose(in);
	kf_sampler_free(&s);
	return rc;
}
