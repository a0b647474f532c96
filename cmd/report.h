/* report.h - kiln build --report DIR (cmd/report.c; docs/build.md, "The report"). */
#ifndef KILN_REPORT_H
#define KILN_REPORT_H

#include <stdbool.h>
#include <stdint.h>

#include "cmd/cmd.h"
#include "pipeline/build/build.h"
#include "pipeline/common/map.h"

/* What the build's events said of one volume */
typedef struct kc_page_row {
	char *id, *key, *reason, *explain, *error, *warning, *summary;
	int status;
	double seconds;
} kc_page_row;

typedef struct kc_page {
	kc_page_row *rows; uint32_t count;
	kp_strmap by_id;
	bool nomem;
} kc_page;

/* Records a build event (from the build's callback, one at a time). */
void kc_page_event(kc_page *r, const kp_build_event *ev);

/* Writes DIR/index.html (atomically, last) and its pictures (DIR/img-*: each volume's
 * resolution picture and a lit thumbnail rendered from inside its box, pipeline/view) for every
 * volume of w: status, time, size, key, why it rebuilt, errors. w's deferred wads are loaded.
 * 0, or -1 with err. */
int kc_page_write(const kc_page *r, kp_world *w, const char *out_dir, const kp_build_result *res,
	int exit_code, double seconds, bool dry_run, const char *dir, kf_error *err);

void kc_page_free(kc_page *r);

#endif
