/* error.h - the error value every library function of kiln returns to its caller.
 *
 * Library code (formats/, pipeline/) never prints or exits: it fills a kf_error and returns
 * non-zero. Only cmd/ prints (kf_error.msg to stderr) and chooses the exit code. The id lets
 * tests assert on the kind of failure without matching wording (sokol's log items). */
#ifndef KILN_ERROR_H
#define KILN_ERROR_H

#include <stdarg.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef enum kf_error_id {
	KF_OK = 0,
	KF_ERR_IO,         /* a file could not be read or written */
	KF_ERR_SYNTAX,     /* malformed JSON or glTF */
	KF_ERR_SCHEMA,     /* unknown key, wrong type, bad value */
	KF_ERR_MISSING,    /* a referenced file or object does not exist */
	KF_ERR_TRANSFORM,  /* NaN, zero scale, non-invertible matrix */
	KF_ERR_DUPLICATE,  /* two objects with one name */
	KF_ERR_CYCLE,      /* a refnode cycle */
	KF_ERR_PATH,       /* a path leaves the project root */
	KF_ERR_LIMIT,      /* a size or device limit would be exceeded */
	KF_ERR_CORRUPT,    /* a file failed its checksum or is truncated */
	KF_ERR_VERSION,    /* a file from a newer kiln */
	KF_ERR_DEVICE,     /* a Vulkan or other device failure */
	KF_ERR_CANCELLED,  /* the user interrupted the work */
	KF_ERR_LOCKED,     /* another kiln holds the output directory */
	KF_ERR_INTERNAL,   /* a bug: an invariant failed */
	KF_ERR_NOMEM,      /* an allocation failed (the message says what and how much) */
	KF_ERR_COUNT
} kf_error_id;

typedef struct kf_error {
	kf_error_id id;
	char msg[2048]; /* complete message, "path:line:col: what is wrong" where there is one */
} kf_error;

/* Sets err (may be NULL) to id and a printf-formatted message; returns -1 so callers can
 * write `return kf_fail(err, ...)`. */
int kf_fail(kf_error *err, kf_error_id id, const char *fmt, ...)
	__attribute__((format(printf, 3, 4)));

/* Same, with a file:line:col prefix (line and col 1-based; col 0 omits it, line 0 both). */
int kf_fail_at(kf_error *err, kf_error_id id, const char *path, int line, int col,
	const char *fmt, ...) __attribute__((format(printf, 6, 7)));

/* Prepends "context: " to an error that is already set (for "while loading X" chains). */
void kf_error_prefix(kf_error *err, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

/* A stable short name of an id ("syntax", "cycle", ...) for tests and --json output. */
const char *kf_error_name(kf_error_id id);

#ifdef __cplusplus
}
#endif
#endif
