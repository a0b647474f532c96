/* remote.h - the shared cache over HTTP: Bazel's HTTP cache protocol, as Bazel's own HTTP
 * client, bazel-remote and a WebDAV nginx speak it, through libcurl.
 *
 *   GET/HEAD/PUT BASE/ac/<action key hex>   an action record (pipeline/build/cache.h's text)
 *   GET/HEAD/PUT BASE/cas/<sha256 hex>      a blob
 *
 * The local cache (cache.h) sits in front of it: kp_cache_get looks here when its own ac/
 * misses and lands what it fetched in the local ac/ and cas/ (blobs first, atomically) before
 * serving it; kp_cache_put uploads what it stored when uploading is on. This file moves bytes
 * and keeps the remote's health; cache.c decides what to fetch and upload and checks every
 * byte it fetched against its hash.
 *
 * Failure is never the build's: a request that fails (no connection, a timeout, a connection
 * dropped mid-body, HTTP 5xx, 408 or 429) is retried `retries` times with a doubling pause
 * (0.2 s, 0.4 s, ...); when it still fails the remote is "down" for the rest of the build
 * (no further request, one warning through warn) and every volume it would have served is
 * baked locally. An upload refused with an HTTP error (401, 403, 405, 413, 507, ...) turns
 * uploading off for the build (one warning) and leaves reads on. The header lines (an
 * Authorization header from the environment) are sent with every request and never appear in
 * a message; nor does the URL's user:password part.
 *
 * Thread-safe: requests from any number of build threads (a pool of libcurl handles, so
 * connections are reused). */
#ifndef KILN_REMOTE_H
#define KILN_REMOTE_H

#include <signal.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "formats/error.h"
#include "pipeline/common/hash.h"

typedef struct kp_remote_options {
	const char *url;         /* http:// or https://host[:port][/prefix]: ac/ and cas/ below it */
	bool upload;             /* PUT what this build bakes (the farm); false: read only */
	const char *headers;     /* NULL, or "Name: value" lines ('\n' between them) sent with
	                            every request; never printed */
	double timeout;          /* seconds one request may take, all of it; 0: 60 */
	double connect_timeout;  /* seconds to connect; 0: 10 (and at most timeout) */
	int retries;             /* tries after the first of a request that failed; < 0: 2 */
	/* A warning for stderr (without "kiln: warning: "), from any thread, one at a time. */
	void (*warn)(void *user, const char *msg);
	void *user;
	volatile sig_atomic_t *cancel; /* when set, a request in flight stops (no warning) */
} kp_remote_options;

typedef struct kp_remote_stats {
	uint64_t lookups;        /* action records asked for */
	uint64_t hits;           /* entries fetched whole and right */
	uint64_t misses;         /* no record, or a record whose blobs are gone */
	uint64_t bad;            /* entries discarded: a blob or record that failed its check */
	uint64_t uploaded;       /* entries uploaded (their record PUT) */
	uint64_t requests;       /* HTTP requests made, retries included */
	uint64_t puts;           /* PUT requests among them */
	uint64_t bytes_down, bytes_up; /* body bytes */
	bool down;               /* the remote failed and was left for the rest of the build */
	bool upload_refused;     /* an upload was refused and uploading stopped */
	char url[1024];          /* kp_remote_url's, for the summary once the remote is closed */
} kp_remote_stats;

typedef struct kp_remote kp_remote;

/* Checks url (http or https, a host; no query or fragment). 0, or -1 with err (KF_ERR_SCHEMA)
 * saying what is wrong with it (the user:password part never quoted). */
int kp_remote_check_url(const char *url, kf_error *err);

/* Checks header lines ("Name: value", no control characters). 0, or -1 with err naming the
 * line by number only (its value is a secret). */
int kp_remote_check_headers(const char *headers, kf_error *err);

/* Opens a remote (no request is made yet). Call from one thread before any other thread uses
 * libcurl (curl_global_init). 0, or -1 with err (KF_ERR_SCHEMA for a bad url or header,
 * KF_ERR_NOMEM, KF_ERR_INTERNAL when libcurl cannot start). */
int kp_remote_open(kp_remote **out, const kp_remote_options *opt, kf_error *err);
void kp_remote_close(kp_remote *r);

/* The URL as it may be printed (user:password removed). */
const char *kp_remote_url(const kp_remote *r);
void kp_remote_get_stats(kp_remote *r, kp_remote_stats *st);

/* ---- for cache.c ---- */

typedef enum kp_remote_status {
	KP_REMOTE_OK = 0,        /* 200 (GET, HEAD), 200/201/204 (PUT) */
	KP_REMOTE_MISSING = 1,   /* 404 */
	KP_REMOTE_TOO_BIG = 2,   /* GET: the body is over max bytes (a wrong blob); not fetched */
	KP_REMOTE_FAILED = 3,    /* down, or (PUT, HEAD) uploads refused: nothing to do now */
} kp_remote_status;

/* Whether reads, or uploads, may still be made. */
bool kp_remote_can_read(kp_remote *r);
bool kp_remote_can_upload(kp_remote *r);

/* GET kind ("ac" or "cas")/hex into *data (malloc'd, NUL after the last byte; *size without
 * it), reading at most max bytes. A kp_remote_status, or -1 with err (KF_ERR_NOMEM). */
int kp_remote_get(kp_remote *r, const char *kind, const char *hex, size_t max, void **data,
	size_t *size, kf_error *err);
/* HEAD (for uploads): OK, MISSING or FAILED. */
int kp_remote_head(kp_remote *r, const char *kind, const char *hex);
/* PUT size bytes: OK or FAILED. */
int kp_remote_put(kp_remote *r, const char *kind, const char *hex, const void *data, size_t size);

/* A warning about one entry (a blob that failed its hash), through the options' warn. */
void kp_remote_warn(kp_remote *r, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

/* Counting for kp_remote_stats: a lookup's outcome, an uploaded entry. */
typedef enum kp_remote_count { KP_REMOTE_HIT, KP_REMOTE_MISS, KP_REMOTE_BAD, KP_REMOTE_UPLOADED } kp_remote_count;
void kp_remote_count_event(kp_remote *r, kp_remote_count what);

/* Hashes (action keys, blobs) this build found wrong or missing on the remote: an upload may
 * replace them (and only them, among those the remote already has). */
void kp_remote_mark_bad(kp_remote *r, const kp_hash *h);
bool kp_remote_is_bad(kp_remote *r, const kp_hash *h);

#endif
