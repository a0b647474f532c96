/* report.c - `kiln build --report DIR`: the nightly's page (docs/build.md, "The report"): one
 * static HTML file and the pictures beside it, no script, nothing fetched from elsewhere. */
#include <dirent.h>
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "cmd/report.h"
#include "formats/alloc.h"
#include "formats/atomic_write.h"
#include "formats/read_file.h"
#include "formats/sky.h"
#include "pipeline/bake/gather.h"
#include "pipeline/common/buf.h"
#include "pipeline/volume/output.h"
#include "pipeline/world/index.h"

enum { ST_UPTODATE, ST_BAKED, ST_CACHED, ST_FAILED, ST_NOT_STARTED, ST_PLANNED };
static const char *const status_words[] = { "up to date", "baked", "cached", "failed",
	"not started", "would rebuild" };
static const char *const status_class[] = { "uptodate", "baked", "cached", "failed", "skipped",
	"planned" };

static char *dup0(const char *s)
{
	return s ? kf_strdup(s) : NULL;
}

static kc_page_row *row_of(kc_page *r, const char *id)
{
	uint32_t i;
	if (kp_strmap_get(&r->by_id, id, &i))
		return &r->rows[i];
	kc_page_row *n = kf_reallocarray(r->rows, (size_t)r->count + 1, sizeof *n);
	if (!n)
		return NULL;
	r->rows = n;
	kc_page_row *row = &r->rows[r->count];
	memset(row, 0, sizeof *row);
	row->id = kf_strdup(id);
	if (!row->id || kp_strmap_put(&r->by_id, id, r->count) != 0) {
		free(row->id);
		return NULL;
	}
	r->count++;
	return row;
}

void kc_page_event(kc_page *r, const kp_build_event *ev)
{
	if (r->nomem || ev->kind == KP_BUILD_PROGRESS || ev->kind == KP_BUILD_STARTED)
		return;
	kc_page_row *row = row_of(r, ev->id);
	if (!row) {
		r->nomem = true;
		return;
	}
	free(row->key);
	row->key = dup0(ev->key_hex);
	switch (ev->kind) {
	case KP_BUILD_PLANNED:
		row->status = ST_PLANNED;
		free(row->reason);
		free(row->explain);
		row->reason = dup0(ev->reason);
		row->explain = dup0(ev->explain);
		break;
	case KP_BUILD_FINISHED:
		row->status = ST_BAKED;
		row->seconds = ev->seconds;
		free(row->summary);
		free(row->warning);
		row->summary = dup0(ev->summary);
		row->warning = dup0(ev->warning);
		break;
	case KP_BUILD_CACHED:
		row->status = ST_CACHED;
		row->seconds = ev->seconds;
		break;
	case KP_BUILD_FAILED:
		row->status = ST_FAILED;
		row->seconds = ev->seconds;
		free(row->error);
		row->error = dup0(ev->err ? ev->err->msg : "failed");
		break;
	default:
		break;
	}
	if ((ev->key_hex && !row->key) || (ev->reason && !row->reason))
		r->nomem = true;
}

void kc_page_free(kc_page *r)
{
	for (uint32_t i = 0; i < r->count; i++) {
		kc_page_row *w = &r->rows[i];
		free(w->id);
		free(w->key);
		free(w->reason);
		free(w->explain);
		free(w->error);
		free(w->warning);
		free(w->summary);
	}
	free(r->rows);
	kp_strmap_free(&r->by_id);
	memset(r, 0, sizeof *r);
}

/* ---- HTML ---- */

static void esc(kp_buf *b, const char *s)
{
	for (; s && *s; s++)
		switch (*s) {
		case '<': kp_buf_puts(b, "&lt;"); break;
		case '>': kp_buf_puts(b, "&gt;"); break;
		case '&': kp_buf_puts(b, "&amp;"); break;
		case '"': kp_buf_puts(b, "&quot;"); break;
		default: kp_buf_put(b, s, 1); break;
		}
}

static void putf(kp_buf *b, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void putf(kp_buf *b, const char *fmt, ...)
{
	char tmp[1024];
	va_list ap;
	va_start(ap, fmt);
	int n = vsnprintf(tmp, sizeof tmp, fmt, ap);
	va_end(ap);
	if (n > 0)
		kp_buf_put(b, tmp, (size_t)n < sizeof tmp ? (size_t)n : sizeof tmp - 1);
}

static void human_bytes(uint64_t n, char *out, size_t cap)
{
	if (n < 1024)
		snprintf(out, cap, "%llu B", (unsigned long long)n);
	else if (n < 1024 * 1024)
		snprintf(out, cap, "%.1f KiB", n / 1024.0);
	else
		snprintf(out, cap, "%.2f MiB", n / (1024.0 * 1024.0));
}

/* The file name a volume id gets in the pictures' folder ("wad/a/b" -> "wad_a_b") */
static void flat_name(const char *id, char *out, size_t cap)
{
	snprintf(out, cap, "%s", id);
	for (char *p = out; *p; p++)
		if (*p == '/')
			*p = '_';
}


/* ---- the thumbnails: kiln render's lit view from inside each volume ---- */

typedef struct thumbs {
	kf_sampler gi;
	kp_sky_rgb *sky;    /* per gi volume */
	int32_t *gi_of;     /* per world volume, its index in gi or -1 */
	kp_bake_light *lights; uint32_t light_count;
	kp_index ix;
	bool have_ix;
} thumbs;

static void thumbs_free(thumbs *t)
{
	kf_sampler_free(&t->gi);
	free(t->sky);
	free(t->gi_of);
	free(t->lights);
	if (t->have_ix)
		kp_index_free(&t->ix);
}

/* stale[v]: volume v failed or did not run in this build, so what OUT holds of it is an earlier
 * key's: its GI is left out of every picture */
static int thumbs_open(kp_world *w, const char *out_dir, const bool *stale, thumbs *t, kf_error *err)
{
	memset(t, 0, sizeof *t);
	if (kp_world_undefer(w, NULL, err) != 0)
		return -1;
	if (kp_index_build(w, &t->ix, err) != 0) {
		kp_index_free(&t->ix);
		return -1;
	}
	t->have_ix = true;
	t->sky = kf_calloc((size_t)w->volume_count + 1, sizeof *t->sky);
	t->gi_of = kf_mallocarray((size_t)w->volume_count + 1, sizeof *t->gi_of);
	t->lights = kf_mallocarray((size_t)w->light_count + 1, sizeof *t->lights);
	if (!t->sky || !t->gi_of || !t->lights)
		return kf_nomem(err, "the report's pictures");
	for (uint32_t i = 0; i < w->light_count; i++)
		if (!(w->lights[i].flags & KP_INST_BAKE_ONLY))
			kp_bake_light_of(w, &w->lights[i], NAN, &t->lights[t->light_count++]);
	for (uint32_t v = 0; v < w->volume_count; v++) {
		t->gi_of[v] = -1;
		if (stale[v])
			continue;
		char path[4200];
		kp_output_path(w, v, out_dir, "kvol", path, sizeof path);
		kf_volume vol;
		kf_error e = {0};
		if (kf_volume_load(path, &vol, &e) != 0) { /* not baked (failed): no GI from it */
			kf_volume_free(&vol);
			if (e.id == KF_ERR_NOMEM)
				return kf_nomem(err, "%s", path);
			continue;
		}
		uint32_t gi = t->gi.volume_count;
		if (kf_sampler_add(&t->gi, &vol, err) != 0) {
			kf_volume_free(&vol);
			return -1;
		}
		t->gi_of[v] = (int32_t)gi;
		snprintf(path, sizeof path, "%s/%s/sky.json", out_dir, w->wads[w->volumes[v].wad].name);
		kp_sky_sh sky;
		if (access(path, F_OK) == 0 && kp_sky_sh_read(path, &sky, &e) == 0) {
			t->sky[gi].set = true;
			memcpy(t->sky[gi].sh, sky.sh, sizeof sky.sh);
		}
	}
	return 0;
}

enum { THUMB_W = 240, THUMB_H = 135 };

/* Volume v seen from its box's centre along its longer horizontal axis, 90 degrees wide, what
 * its bake gathered drawn (kp_gather_scene), lit by the runtime lights and the GI. 0 written,
 * 1 no picture (a box with no view), -1 with err. */
static int thumb(const kp_world *w, thumbs *t, uint32_t v, const char *path, kf_error *err)
{
	const kp_volume *vol = &w->volumes[v];
	const double *m = vol->def.transform.m;
	double eye[3] = { m[12], m[13], m[14] };
	double ax = hypot(m[0], m[2]), az = hypot(m[8], m[10]);
	double dir[3] = { ax >= az ? m[0] : m[8], 0, ax >= az ? m[2] : m[10] };
	if (!(hypot(dir[0], dir[2]) > 0)) {
		dir[0] = 0;
		dir[2] = -1;
	}
	double at[3] = { eye[0] + dir[0], eye[1], eye[2] + dir[2] }, up[3] = { 0, 1, 0 };
	kp_camera cam;
	if (!kp_camera_look(&cam, eye, at, up))
		return 1;
	cam.yfov = 2 * atan(tan(M_PI / 4) * THUMB_H / THUMB_W); /* 90 degrees across */
	cam.width = THUMB_W;
	cam.height = THUMB_H;
	kp_bake_scene scene;
	if (kp_gather_scene(w, &t->ix, v, &scene, err) != 0)
		return -1;
	kp_bvh bvh = {0};
	float *rgb = kf_mallocarray((size_t)THUMB_W * THUMB_H, 3 * sizeof *rgb);
	int rc = -1;
	if (!rgb) {
		kf_nomem(err, "a %ux%u picture", THUMB_W, THUMB_H);
		goto done;
	}
	if (kp_bvh_build(scene.tris, scene.tri_count, &bvh, err) || kp_bvh_set_cutouts(&bvh, &scene, err))
		goto done;
	int32_t ev = kf_sampler_pick(&t->gi, kf_v3(eye[0], eye[1], eye[2]));
	kp_render_input in = { .scene = &scene, .bvh = &bvh, .lights = t->lights,
		.light_count = t->light_count, .gi = &t->gi, .volume_sky = t->sky,
		.background = ev >= 0 ? &t->sky[ev] : NULL, .normal_offset = 0.1, .aa = 1, .threads = 0 };
	if (kp_render(&in, &cam, KP_VIEW_LIT, rgb, err) != 0)
		goto done;
	double used;
	int wr = kc_write_picture(path, THUMB_W, THUMB_H, rgb, KP_VIEW_LIT, true, 0, &used, err);
	if (wr == 1)
		kf_nomem(err, "%s", path);
	rc = wr ? -1 : 0;
done:
	free(rgb);
	kp_bvh_free(&bvh);
	kp_bake_scene_free(&scene);
	return rc;
}

static int copy_file(const char *from, const char *to, kf_error *err)
{
	void *data;
	size_t n;
	kf_error e = {0};
	if (kf_read_file_limited(from, (size_t)1 << 30, &data, &n, &e) != 0)
		return e.id == KF_ERR_NOMEM ? (*err = e, -1) : 1; /* none: no picture */
	int rc = kf_write_atomic(to, data, n, err);
	free(data);
	return rc;
}

int kc_page_write(const kc_page *r, kp_world *w, const char *out_dir, const kp_build_result *res,
	int exit_code, double seconds, bool dry_run, const char *dir, kf_error *err)
{
	if (r->nomem)
		return kf_nomem(err, "the report's rows");
	/* the pictures go to a new folder the page names; the one an earlier page named is removed
	 * once the new page is in place, so a page never names pictures that are not there */
	char img[64], path[4400];
	snprintf(img, sizeof img, "img-%lld-%ld", (long long)time(NULL), (long)getpid());
	snprintf(path, sizeof path, "%s/%s/x", dir, img);
	if (kp_mkdirs_for(path, err) != 0)
		return -1;
	/* the volumes whose outputs in OUT are not this build's (failed, not started) */
	bool *stale = kf_calloc((size_t)w->volume_count + 1, sizeof *stale);
	if (!stale)
		return kf_nomem(err, "the report's volumes");
	for (uint32_t v = 0; v < w->volume_count; v++) {
		char id[600];
		kc_volume_id(w, v, id, sizeof id);
		uint32_t ri;
		if (kp_strmap_get(&r->by_id, id, &ri))
			stale[v] = r->rows[ri].status == ST_FAILED || (r->rows[ri].status == ST_PLANNED && !dry_run);
	}
	thumbs t;
	int rc = thumbs_open(w, out_dir, stale, &t, err);
	free(stale);
	kp_buf b = {0};
	char when[64];
	time_t now = time(NULL);
	struct tm tm;
	gmtime_r(&now, &tm);
	strftime(when, sizeof when, "%Y-%m-%d %H:%M:%S UTC", &tm);
	uint32_t count[6] = {0};
	uint64_t total_bytes = 0;
	kp_buf rows = {0};
	for (uint32_t v = 0; rc == 0 && v < w->volume_count; v++) {
		char id[600], fname[600];
		kc_volume_id(w, v, id, sizeof id);
		flat_name(id, fname, sizeof fname);
		uint32_t ri;
		const kc_page_row *row = kp_strmap_get(&r->by_id, id, &ri) ? &r->rows[ri] : NULL;
		int st = row ? row->status : ST_UPTODATE;
		if (st == ST_PLANNED && !dry_run)
			st = ST_NOT_STARTED;
		count[st]++;
		/* its outputs as they are now */
		uint64_t bytes = 0;
		const char *exts[KP_OUTPUT_FILES];
		uint32_t ne = kp_output_exts(w, v, exts);
		for (uint32_t k = 0; k < ne; k++) {
			kp_output_path(w, v, out_dir, exts[k], path, sizeof path);
			struct stat s;
			if (stat(path, &s) == 0)
				bytes += (uint64_t)s.st_size;
		}
		total_bytes += bytes;
		char key[80] = "";
		if (row && row->key) /* the key this build computed (a failed volume's too) */
			snprintf(key, sizeof key, "%s", row->key);
		else if (t.gi_of[v] >= 0) {
			const uint8_t *k = t.gi.volumes[t.gi_of[v]].bake_key;
			for (int i = 0; i < 32; i++)
				snprintf(key + 2 * i, 3, "%02x", k[i]);
		}
		/* the resolution picture kiln wrote beside the volume, and the thumbnail; none for a
		 * volume whose outputs are an earlier build's (failed, not started) */
		char res_rel[700] = "", th_rel[700] = "";
		kp_output_path(w, v, out_dir, "res.png", path, sizeof path);
		char to[4400];
		snprintf(res_rel, sizeof res_rel, "%s/%s.res.png", img, fname);
		snprintf(to, sizeof to, "%s/%s", dir, res_rel);
		int c = st == ST_FAILED || st == ST_NOT_STARTED ? 1 : copy_file(path, to, err);
		if (c < 0) {
			rc = -1;
			break;
		}
		if (c > 0)
			res_rel[0] = 0;
		if (t.gi_of[v] >= 0) {
			snprintf(th_rel, sizeof th_rel, "%s/%s.lit.png", img, fname);
			snprintf(to, sizeof to, "%s/%s", dir, th_rel);
			int tr = thumb(w, &t, v, to, err);
			if (tr < 0) {
				rc = -1;
				break;
			}
			if (tr > 0)
				th_rel[0] = 0;
		}
		putf(&rows, "<tr class=\"%s\" id=\"", status_class[st]);
		esc(&rows, id);
		kp_buf_puts(&rows, "\">\n<td class=\"volume\">");
		esc(&rows, id);
		putf(&rows, "</td>\n<td class=\"status\">%s</td>\n<td class=\"time\">", status_words[st]);
		if (st == ST_BAKED || st == ST_CACHED || st == ST_FAILED)
			putf(&rows, "%.2f s", row->seconds);
		char hb[32];
		human_bytes(bytes, hb, sizeof hb);
		putf(&rows, "</td>\n<td class=\"size\">%s</td>\n<td class=\"key\"><code title=\"%s\">%.16s</code></td>\n"
			"<td class=\"why\">", bytes ? hb : "", key, key);
		if (row && row->reason) {
			esc(&rows, row->reason);
			if (row->explain && row->explain[0]) {
				kp_buf_puts(&rows, "<pre>");
				esc(&rows, row->explain);
				kp_buf_puts(&rows, "</pre>");
			}
		}
		if (row && row->error) {
			kp_buf_puts(&rows, "<p class=\"error\">");
			esc(&rows, row->error);
			kp_buf_puts(&rows, "</p>");
		}
		if (row && row->warning) {
			kp_buf_puts(&rows, "<p class=\"warning\">");
			esc(&rows, row->warning);
			kp_buf_puts(&rows, "</p>");
		}
		if (row && row->summary) {
			kp_buf_puts(&rows, "<p class=\"summary\">");
			esc(&rows, row->summary);
			kp_buf_puts(&rows, "</p>");
		}
		kp_buf_puts(&rows, "</td>\n<td class=\"res\">");
		if (res_rel[0]) {
			kp_buf_puts(&rows, "<img alt=\"resolution of ");
			esc(&rows, id);
			kp_buf_puts(&rows, "\" src=\"");
			esc(&rows, res_rel);
			kp_buf_puts(&rows, "\">");
		}
		kp_buf_puts(&rows, "</td>\n<td class=\"lit\">");
		if (th_rel[0]) {
			kp_buf_puts(&rows, "<img alt=\"");
			esc(&rows, id);
			putf(&rows, " lit\" width=\"%u\" height=\"%u\" src=\"", THUMB_W, THUMB_H);
			esc(&rows, th_rel);
			kp_buf_puts(&rows, "\">");
		}
		kp_buf_puts(&rows, "</td>\n</tr>\n");
	}
	thumbs_free(&t);
	if (rc != 0) {
		kp_buf_free(&rows);
		snprintf(path, sizeof path, "%s/%s", dir, img);
		kc_remove_tree(path);
		return -1;
	}
	kp_buf_puts(&b, "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
		"<title>kiln build report</title>\n<style>\n"
		"body { font: 14px/1.4 sans-serif; margin: 1.5em; color: #222; }\n"
		"table { border-collapse: collapse; width: 100%; }\n"
		"th, td { border: 1px solid #ccc; padding: 4px 6px; vertical-align: top; text-align: left; }\n"
		"th { background: #eee; }\n"
		"tr.failed td.status { background: #f3b7b7; } tr.baked td.status { background: #c9e8c3; }\n"
		"tr.cached td.status { background: #cfe0f5; } tr.skipped td.status, tr.planned td.status { background: #f3e2b3; }\n"
		"pre { margin: 2px 0; font-size: 12px; white-space: pre-wrap; }\n"
		"p.error { color: #a00; margin: 2px 0; } p.warning { color: #a60; margin: 2px 0; }\n"
		"p.summary { color: #555; font-size: 12px; margin: 2px 0; }\n"
		"td.res img { image-rendering: pixelated; width: 200px; height: auto; }\n"
		"</style>\n</head>\n<body>\n<h1>kiln build report</h1>\n");
	putf(&b, "<p id=\"summary\">%s: %u volumes: <span class=\"n-uptodate\">%u up to date</span>, "
		"<span class=\"n-cached\">%u cached</span>, <span class=\"n-baked\">%u baked</span>, "
		"<span class=\"n-failed\">%u failed</span>, <span class=\"n-skipped\">%u not started</span>%s; "
		"exit %d, %.1f s.</p>\n", when, w->volume_count, count[ST_UPTODATE],
		count[ST_CACHED], count[ST_BAKED], count[ST_FAILED], count[ST_NOT_STARTED],
		dry_run ? " (a dry run: nothing built)" : "", exit_code, seconds);
	char tb[32];
	human_bytes(total_bytes, tb, sizeof tb);
	putf(&b, "<p>kiln %s; output directory <code>", KILN_VERSION);
	esc(&b, out_dir);
	putf(&b, "</code> (%s); %u wads; %u keys computed.</p>\n", tb, w->wad_count, res->keys_computed);
	kp_buf_puts(&b, "<table id=\"volumes\">\n<thead><tr><th>volume</th><th>status</th><th>time</th>"
		"<th>size</th><th>key</th><th>what changed</th><th>resolution</th><th>lit</th></tr></thead>\n<tbody>\n");
	kp_buf_put(&b, rows.s ? rows.s : "", rows.len);
	kp_buf_puts(&b, "</tbody>\n</table>\n</body>\n</html>\n");
	bool oom = b.oom || rows.oom;
	kp_buf_free(&rows);
	snprintf(path, sizeof path, "%s/index.html", dir);
	if (oom)
		rc = kf_nomem(err, "%s", path);
	else
		rc = kf_write_atomic(path, b.s, b.len, err);
	kp_buf_free(&b);
	if (rc != 0) {
		snprintf(path, sizeof path, "%s/%s", dir, img);
		kc_remove_tree(path);
		return -1;
	}
	/* the pictures of earlier pages */
	DIR *d = opendir(dir);
	struct dirent *de;
	while (d && (de = readdir(d)) != NULL)
		if (strncmp(de->d_name, "img-", 4) == 0 && strcmp(de->d_name, img) != 0) {
			snprintf(path, sizeof path, "%s/%s", dir, de->d_name);
			kc_remove_tree(path);
		}
	if (d)
		closedir(d);
	return 0;
}
