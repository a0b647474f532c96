/* error.c - formatting of kf_error values. */
#include "formats/error.h"

#include <stdio.h>
#include <string.h>

int kf_fail(kf_error *err, kf_error_id id, const char *fmt, ...)
{
	if (!err)
		return -1;
	va_list ap;
	va_start(ap, fmt);
	err->id = id;
	vsnprintf(err->msg, sizeof err->msg, fmt, ap);
	va_end(ap);
	return -1;
}

int kf_fail_at(kf_error *err, kf_error_id id, const char *path, int line, int col,
	const char *fmt, ...)
{
	if (!err)
		return -1;
	char prefix[1024];
	if (line > 0 && col > 0)
		snprintf(prefix, sizeof prefix, "%s:%d:%d: ", path, line, col);
	else if (line > 0)
		snprintf(prefix, sizeof prefix, "%s:%d: ", path, line);
	else
		snprintf(prefix, sizeof prefix, "%s: ", path);
	size_t n = strlen(prefix);
	if (n >= sizeof err->msg)
		n = sizeof err->msg - 1;
	memcpy(err->msg, prefix, n);
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(err->msg + n, sizeof err->msg - n, fmt, ap);
	va_end(ap);
	err->id = id;
	return -1;
}

void kf_error_prefix(kf_error *err, const char *fmt, ...)
{
	if (!err)
		return;
	char prefix[1024], old[sizeof err->msg];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(prefix, sizeof prefix, fmt, ap);
	va_end(ap);
	memcpy(old, err->msg, sizeof old);
	/* truncation of an over-long chain is acceptable: the message stays terminated */
	size_t n = strlen(prefix);
	if (n > sizeof err->msg - 3)
		n = sizeof err->msg - 3;
	memcpy(err->msg, prefix, n);
	memcpy(err->msg + n, ": ", 2);
	size_t rest = sizeof err->msg - n - 3;
	size_t ol = strnlen(old, sizeof old);
	if (ol > rest)
		ol = rest;
	memcpy(err->msg + n + 2, old, ol);
	err->msg[n + 2 + ol] = 0;
}

const char *kf_error_name(kf_error_id id)
{
	static const char *names[KF_ERR_COUNT] = {
		"ok", "io", "syntax", "schema", "missing", "transform", "duplicate", "cycle",
		"path", "limit", "corrupt", "version", "device", "cancelled", "locked", "internal",
		"nomem",
	};
	return (id >= 0 && id < KF_ERR_COUNT) ? names[id] : "unknown";
}
