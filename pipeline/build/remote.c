/* remote.c - Bazel's HTTP cache protocol over libcurl: GET, HEAD and PUT of ac/ and cas/,
 * retries, timeouts, and the remote's health for the build. */
#include "pipeline/build/remote.h"

#include <curl/curl.h>
#include <ctype.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "formats/alloc.h"

enum { POOL_MAX = 64 };

struct kp_remote {
	kp_remote_options opt;
	char *base;              /* the url without a trailing '/', as given (credentials too) */
	char *shown;             /* the url as it may be printed */
	struct curl_slist *headers;
	long timeout_ms, connect_ms;
	int retries;
	pthread_mutex_t mu;      /* everything below, and warn */
	CURL *pool[POOL_MAX];
	int pooled;
	bool down, upload_off;
	kp_remote_stats st;
	kp_hash *bad; size_t bad_n; uint64_t bad_cap;
};

/* ---- checks ---- */

int kp_remote_check_url(const char *url, kf_error *err)
{
	if (!url || !*url)
		return kf_fail(err, KF_ERR_SCHEMA, "remote cache: the URL is empty");
	if (strncmp(url, "http://", 7) != 0 && strncmp(url, "https://", 8) != 0)
		return kf_fail(err, KF_ERR_SCHEMA, "remote cache: the URL must start with http:// or "
			"https:// (Bazel's HTTP cache protocol)");
	for (const char *p = url; *p; p++)
		if ((unsigned char)*p <= ' ' || *p == 0x7f)
			return kf_fail(err, KF_ERR_SCHEMA, "remote cache: the URL has a space or a control "
				"character in it");
	CURLU *u = curl_url();
	if (!u)
		return kf_nomem(err, "remote cache: its URL");
	CURLUcode uc = curl_url_set(u, CURLUPART_URL, url, 0);
	char *host = NULL, *query = NULL, *frag = NULL;
	if (uc == CURLUE_OK)
		curl_url_get(u, CURLUPART_HOST, &host, 0);
	curl_url_get(u, CURLUPART_QUERY, &query, 0);
	curl_url_get(u, CURLUPART_FRAGMENT, &frag, 0);
	int rc = 0;
	if (uc != CURLUE_OK || !host || !*host)
		rc = kf_fail(err, KF_ERR_SCHEMA, "remote cache: not a URL with a host (%s)",
			uc != CURLUE_OK ? curl_url_strerror(uc) : "no host");
	else if (query || frag)
		rc = kf_fail(err, KF_ERR_SCHEMA, "remote cache: the URL must not have a query or a "
			"fragment: ac/ and cas/ go below its path");
	curl_free(host);
	curl_free(query);
	curl_free(frag);
	curl_url_cleanup(u);
	return rc;
}

int kp_remote_check_headers(const char *headers, kf_error *err)
{
	if (!headers)
		return 0;
	int line = 1;
	const char *p = headers;
	while (*p) {
		const char *e = strchr(p, '\n');
		size_t len = e ? (size_t)(e - p) : strlen(p);
		const char *colon = memchr(p, ':', len);
		bool ok = colon && colon > p;
		for (const char *q = p; ok && q < colon; q++)
			ok = isgraph((unsigned char)*q) != 0;
		for (const char *q = p; ok && q < p + len; q++)
			ok = (unsigned char)*q >= ' ' && *q != 0x7f;
		if (len && !ok)
			return kf_fail(err, KF_ERR_SCHEMA, "remote cache header line %d: not \"Name: value\" "
				"(the value is not shown)", line);
		if (!e)
			break;
		p = e + 1;
		line++;
	}
	return 0;
}

/* ---- open, close ---- */

static pthread_once_t g_curl_once = PTHREAD_ONCE_INIT;
static CURLcode g_curl_init;
static void curl_init_once(void) { g_curl_init = curl_global_init(CURL_GLOBAL_DEFAULT); }

int kp_remote_open(kp_remote **out, const kp_remote_options *opt, kf_error *err)
{
	*out = NULL;
	if (kp_remote_check_url(opt->url, err) != 0 || kp_remote_check_headers(opt->headers, err) != 0)
		return -1;
	pthread_once(&g_curl_once, curl_init_once);
	if (g_curl_init != CURLE_OK)
		return kf_fail(err, KF_ERR_INTERNAL, "remote cache: libcurl could not start: %s",
			curl_easy_strerror(g_curl_init));
	kp_remote *r = kf_calloc(1, sizeof *r);
	if (!r)
		return kf_nomem(err, "remote cache");
	r->opt = *opt;
	size_t ul = strlen(opt->url);
	while (ul > 0 && opt->url[ul - 1] == '/')
		ul--;
	r->base = kf_malloc(ul + 1);
	if (!r->base) {
		free(r);
		return kf_nomem(err, "remote cache: its URL");
	}
	memcpy(r->base, opt->url, ul);
	r->base[ul] = 0;
	/* what may be printed: the URL without user:password */
	CURLU *u = curl_url();
	char *s = NULL;
	if (u && curl_url_set(u, CURLUPART_URL, r->base, 0) == CURLUE_OK) {
		curl_url_set(u, CURLUPART_USER, NULL, 0);
		curl_url_set(u, CURLUPART_PASSWORD, NULL, 0);
		curl_url_get(u, CURLUPART_URL, &s, 0);
	}
	r->shown = s ? kf_strdup(s) : NULL;
	curl_free(s);
	curl_url_cleanup(u);
	bool nomem = !r->shown;
	/* the header lines, and no "Expect: 100-continue" (a server that ignores it would cost
	 * a second per upload) */
	r->headers = curl_slist_append(NULL, "Expect:");
	nomem |= !r->headers;
	for (const char *p = opt->headers; p && *p && !nomem;) {
		const char *e = strchr(p, '\n');
		size_t len = e ? (size_t)(e - p) : strlen(p);
		if (len) {
			char *line = kf_malloc(len + 1);
			struct curl_slist *n = NULL;
			if (line) {
				memcpy(line, p, len);
				line[len] = 0;
				n = curl_slist_append(r->headers, line);
				memset(line, 0, len); /* a secret: not left in freed memory */
				free(line);
			}
			if (!n)
				nomem = true;
			else
				r->headers = n;
		}
		if (!e)
			break;
		p = e + 1;
	}
	if (nomem) {
		kp_remote_close(r);
		return kf_nomem(err, "remote cache: its URL and headers");
	}
	double t = opt->timeout > 0 ? opt->timeout : 60;
	double ct = opt->connect_timeout > 0 ? opt->connect_timeout : 10;
	r->timeout_ms = (long)(t * 1000 + 0.5);
	r->connect_ms = (long)((ct < t ? ct : t) * 1000 + 0.5);
	if (r->timeout_ms < 1)
		r->timeout_ms = 1;
	if (r->connect_ms < 1)
		r->connect_ms = 1;
	r->retries = opt->retries < 0 ? 2 : opt->retries;
	pthread_mutex_init(&r->mu, NULL);
	*out = r;
	return 0;
}

void kp_remote_close(kp_remote *r)
{
	if (!r)
		return;
	for (int i = 0; i < r->pooled; i++)
		curl_easy_cleanup(r->pool[i]);
	curl_slist_free_all(r->headers);
	free(r->base);
	free(r->shown);
	free(r->bad);
	pthread_mutex_destroy(&r->mu);
	free(r);
}

const char *kp_remote_url(const kp_remote *r)
{
	return r->shown;
}

void kp_remote_get_stats(kp_remote *r, kp_remote_stats *st)
{
	pthread_mutex_lock(&r->mu);
	*st = r->st;
	st->down = r->down;
	st->upload_refused = r->upload_off && !r->down;
	snprintf(st->url, sizeof st->url, "%s", r->shown);
	pthread_mutex_unlock(&r->mu);
}

bool kp_remote_can_read(kp_remote *r)
{
	pthread_mutex_lock(&r->mu);
	bool ok = !r->down;
	pthread_mutex_unlock(&r->mu);
	return ok;
}

bool kp_remote_can_upload(kp_remote *r)
{
	pthread_mutex_lock(&r->mu);
	bool ok = r->opt.upload && !r->down && !r->upload_off;
	pthread_mutex_unlock(&r->mu);
	return ok;
}

/* called with the mutex held */
static void warn_locked(kp_remote *r, const char *fmt, va_list ap)
{
	if (!r->opt.warn)
		return;
	char msg[1024];
	int k = snprintf(msg, sizeof msg, "remote cache %s: ", r->shown);
	vsnprintf(msg + k, sizeof msg - (size_t)k, fmt, ap);
	r->opt.warn(r->opt.user, msg);
}

void kp_remote_warn(kp_remote *r, const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	pthread_mutex_lock(&r->mu);
	warn_locked(r, fmt, ap);
	pthread_mutex_unlock(&r->mu);
	va_end(ap);
}

/* Leaves the remote (down: reads and uploads; else uploads only), with one warning for the
 * first of each. */
static void give_up(kp_remote *r, bool reads_too, bool quiet, const char *fmt, ...)
	__attribute__((format(printf, 4, 5)));
static void give_up(kp_remote *r, bool reads_too, bool quiet, const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	pthread_mutex_lock(&r->mu);
	bool first = reads_too ? !r->down : !r->down && !r->upload_off;
	if (reads_too)
		r->down = true;
	r->upload_off = true;
	if (first && !quiet)
		warn_locked(r, fmt, ap);
	pthread_mutex_unlock(&r->mu);
	va_end(ap);
}

void kp_remote_count_event(kp_remote *r, kp_remote_count what)
{
	pthread_mutex_lock(&r->mu);
	if (what != KP_REMOTE_UPLOADED)
		r->st.lookups++;
	if (what == KP_REMOTE_HIT)
		r->st.hits++;
	else if (what == KP_REMOTE_MISS)
		r->st.misses++;
	else if (what == KP_REMOTE_BAD)
		r->st.bad++;
	else
		r->st.uploaded++;
	pthread_mutex_unlock(&r->mu);
}

/* Whether h is among the entries found bad; the caller holds r->mu. */
static bool bad_has(const kp_remote *r, const kp_hash *h)
{
	for (size_t i = 0; i < r->bad_n; i++)
		if (kp_hash_eq(&r->bad[i], h))
			return true;
	return false;
}

void kp_remote_mark_bad(kp_remote *r, const kp_hash *h)
{
	pthread_mutex_lock(&r->mu);
	if (!bad_has(r, h)) {
		kp_hash *nb = kf_grow(r->bad, sizeof *r->bad, r->bad_n + 1, &r->bad_cap);
		if (nb) { /* out of memory: not remembered, so not replaced (the safe side) */
			r->bad = nb;
			r->bad[r->bad_n++] = *h;
		}
	}
	pthread_mutex_unlock(&r->mu);
}

bool kp_remote_is_bad(kp_remote *r, const kp_hash *h)
{
	pthread_mutex_lock(&r->mu);
	bool have = bad_has(r, h);
	pthread_mutex_unlock(&r->mu);
	return have;
}

/* ---- requests ---- */

static CURL *take_handle(kp_remote *r)
{
	pthread_mutex_lock(&r->mu);
	CURL *h = r->pooled ? r->pool[--r->pooled] : NULL;
	pthread_mutex_unlock(&r->mu);
	if (h)
		curl_easy_reset(h); /* options cleared; its connections kept */
	else
		h = curl_easy_init();
	return h;
}

static void give_handle(kp_remote *r, CURL *h)
{
	pthread_mutex_lock(&r->mu);
	if (r->pooled < POOL_MAX) {
		r->pool[r->pooled++] = h;
		h = NULL;
	}
	pthread_mutex_unlock(&r->mu);
	if (h)
		curl_easy_cleanup(h);
}

typedef struct body_in { char *p; size_t n, cap, max; bool over, nomem; } body_in;
typedef struct body_out { const char *p; size_t n, off; } body_out;

static size_t on_write(char *data, size_t size, size_t nmemb, void *user)
{
	body_in *b = user;
	size_t len = size * nmemb;
	if (len > b->max - b->n) { /* more than the blob can be: a wrong one, not read on */
		b->over = true;
		return 0;
	}
	if (b->n + len + 1 > b->cap) {
		size_t cap = b->cap ? b->cap : 4096;
		while (cap < b->n + len + 1)
			cap *= 2;
		char *np = kf_realloc(b->p, cap);
		if (!np) {
			b->nomem = true;
			return 0;
		}
		b->p = np;
		b->cap = cap;
	}
	memcpy(b->p + b->n, data, len);
	b->n += len;
	return len;
}

static size_t on_read(char *buf, size_t size, size_t nmemb, void *user)
{
	body_out *b = user;
	size_t len = size * nmemb, left = b->n - b->off;
	if (len > left)
		len = left;
	memcpy(buf, b->p + b->off, len);
	b->off += len;
	return len;
}

static int on_progress(void *user, curl_off_t dt, curl_off_t dn, curl_off_t ut, curl_off_t un)
{
	(void)dt, (void)dn, (void)ut, (void)un;
	const kp_remote *r = user;
	return r->opt.cancel && *r->opt.cancel ? 1 : 0;
}

static bool cancelled(const kp_remote *r) { return r->opt.cancel && *r->opt.cancel; }

static void pause_ms(long ms)
{
	struct timespec ts = {ms / 1000, (ms % 1000) * 1000000L};
	nanosleep(&ts, NULL);
}

/* What one attempt came to. */
typedef enum outcome { DONE, RETRY, FATAL, TOO_BIG, NOMEM, STOPPED } outcome;

/* One request, with retries. method "GET", "HEAD" or "PUT". On DONE *status holds the HTTP
 * status (2xx or 404); on RETRY/FATAL why says what failed (no secret in it). */
static outcome request(kp_remote *r, const char *method, const char *kind, const char *hex,
	const void *body, size_t body_len, body_in *in, long *status, char *why, size_t whyn,
	bool *transport, int *tries)
{
	*transport = false;
	*tries = 0;
	char url[8192];
	snprintf(url, sizeof url, "%s/%s/%s", r->base, kind, hex);
	outcome oc = FATAL;
	snprintf(why, whyn, "no attempt");
	for (int attempt = 0; attempt <= r->retries; attempt++) {
		if (attempt)
			pause_ms(200L << (attempt - 1 < 6 ? attempt - 1 : 6));
		if (cancelled(r))
			return STOPPED;
		CURL *h = take_handle(r);
		*tries = attempt + 1;
		if (!h) {
			snprintf(why, whyn, "libcurl could not make a handle");
			return FATAL;
		}
		char errbuf[CURL_ERROR_SIZE] = "";
		body_out out = {body, body_len, 0};
		if (in) {
			in->n = 0;
			in->over = in->nomem = false;
		}
		curl_easy_setopt(h, CURLOPT_URL, url);
		curl_easy_setopt(h, CURLOPT_HTTPHEADER, r->headers);
		curl_easy_setopt(h, CURLOPT_NOSIGNAL, 1L);
		curl_easy_setopt(h, CURLOPT_TIMEOUT_MS, r->timeout_ms);
		curl_easy_setopt(h, CURLOPT_CONNECTTIMEOUT_MS, r->connect_ms);
		curl_easy_setopt(h, CURLOPT_ERRORBUFFER, errbuf);
		curl_easy_setopt(h, CURLOPT_PROTOCOLS_STR, "http,https");
		curl_easy_setopt(h, CURLOPT_NOPROGRESS, 0L);
		curl_easy_setopt(h, CURLOPT_XFERINFOFUNCTION, on_progress);
		curl_easy_setopt(h, CURLOPT_XFERINFODATA, r);
		curl_easy_setopt(h, CURLOPT_USERAGENT, "kiln/" KILN_VERSION);
		if (strcmp(method, "HEAD") == 0)
			curl_easy_setopt(h, CURLOPT_NOBODY, 1L);
		else if (strcmp(method, "PUT") == 0) {
			curl_easy_setopt(h, CURLOPT_UPLOAD, 1L);
			curl_easy_setopt(h, CURLOPT_READFUNCTION, on_read);
			curl_easy_setopt(h, CURLOPT_READDATA, &out);
			curl_easy_setopt(h, CURLOPT_INFILESIZE_LARGE, (curl_off_t)body_len);
		}
		if (in) {
			curl_easy_setopt(h, CURLOPT_WRITEFUNCTION, on_write);
			curl_easy_setopt(h, CURLOPT_WRITEDATA, in);
		}
		CURLcode cc = curl_easy_perform(h);
		long code = 0;
		curl_easy_getinfo(h, CURLINFO_RESPONSE_CODE, &code);
		give_handle(r, h);
		pthread_mutex_lock(&r->mu);
		r->st.requests++;
		if (strcmp(method, "PUT") == 0) {
			r->st.puts++;
			if (cc == CURLE_OK)
				r->st.bytes_up += body_len;
		}
		if (in)
			r->st.bytes_down += in->n;
		pthread_mutex_unlock(&r->mu);
		if (cc == CURLE_ABORTED_BY_CALLBACK)
			return STOPPED;
		if (in && in->nomem)
			return NOMEM;
		if (cc == CURLE_WRITE_ERROR && in && in->over) {
			*status = code;
			if (code >= 200 && code < 300)
				return TOO_BIG;
			/* an error page larger than the blob: the status decides */
			cc = CURLE_OK;
		}
		if (cc != CURLE_OK) {
			/* no connection, a timeout, a connection dropped mid-body (CURLE_PARTIAL_FILE),
			 * a reset: worth another try */
			snprintf(why, whyn, "%s %s/%.16s: %s", method, kind, hex,
				errbuf[0] ? errbuf : curl_easy_strerror(cc));
			*transport = true;
			oc = RETRY;
			continue;
		}
		*status = code;
		*transport = false;
		if ((code >= 200 && code < 300) || code == 404)
			return DONE;
		snprintf(why, whyn, "%s %s/%.16s: HTTP %ld", method, kind, hex, code);
		if (code >= 500 || code == 408 || code == 429) {
			oc = RETRY;
			continue;
		}
		return FATAL; /* 401, 403, 405, 413, ...: asking again gets the same answer */
	}
	return oc;
}

static void tries_note(int tries, char *why, size_t whyn)
{
	size_t l = strlen(why);
	if (tries > 1 && l + 40 < whyn)
		snprintf(why + l, whyn - l, " (%d tries)", tries);
}

int kp_remote_get(kp_remote *r, const char *kind, const char *hex, size_t max, void **data,
	size_t *size, kf_error *err)
{
	*data = NULL;
	*size = 0;
	if (!kp_remote_can_read(r))
		return KP_REMOTE_FAILED;
	body_in in = {.max = max};
	long status = 0;
	char why[512];
	bool transport;
	int tries;
	outcome oc = request(r, "GET", kind, hex, NULL, 0, &in, &status, why, sizeof why, &transport, &tries);
	if (oc == NOMEM) {
		free(in.p);
		return kf_nomem(err, "remote cache: %s/%s (%zu bytes)", kind, hex, in.n);
	}
	if (oc == DONE && status != 404) {
		if (!in.p) { /* an empty body */
			in.p = kf_malloc(1);
			if (!in.p)
				return kf_nomem(err, "remote cache: %s/%s", kind, hex);
		}
		in.p[in.n] = 0;
		*data = in.p;
		*size = in.n;
		return KP_REMOTE_OK;
	}
	free(in.p);
	if (oc == DONE)
		return KP_REMOTE_MISSING;
	if (oc == TOO_BIG)
		return KP_REMOTE_TOO_BIG;
	tries_note(tries, why, sizeof why);
	give_up(r, true, oc == STOPPED, "%s; baking locally for the rest of this build", why);
	return KP_REMOTE_FAILED;
}

int kp_remote_head(kp_remote *r, const char *kind, const char *hex)
{
	if (!kp_remote_can_upload(r))
		return KP_REMOTE_FAILED;
	long status = 0;
	char why[512];
	bool transport;
	int tries;
	outcome oc = request(r, "HEAD", kind, hex, NULL, 0, NULL, &status, why, sizeof why, &transport, &tries);
	if (oc == DONE)
		return status == 404 ? KP_REMOTE_MISSING : KP_REMOTE_OK;
	tries_note(tries, why, sizeof why);
	/* no answer: the server is gone; an HTTP error: it will not take uploads */
	give_up(r, transport, oc == STOPPED, "%s; %s", why, transport ?
		"baking locally for the rest of this build" : "no more uploads in this build");
	return KP_REMOTE_FAILED;
}

int kp_remote_put(kp_remote *r, const char *kind, const char *hex, const void *data, size_t size)
{
	if (!kp_remote_can_upload(r))
		return KP_REMOTE_FAILED;
	long status = 0;
	char why[512];
	bool transport;
	int tries;
	outcome oc = request(r, "PUT", kind, hex, data, size, NULL, &status, why, sizeof why, &transport, &tries);
	if (oc == DONE && status != 404)
		return KP_REMOTE_OK;
	if (oc == DONE)
		snprintf(why, sizeof why, "PUT %s/%.16s: HTTP 404", kind, hex);
	tries_note(tries, why, sizeof why);
	/* no answer: the server is gone; an HTTP error (403, 413, 507, a 500 of a full disk):
	 * it will not take uploads, and may still serve reads */
	give_up(r, transport, oc == STOPPED, "%s; %s", why, transport ?
		"baking locally for the rest of this build" : "no more uploads in this build");
	return KP_REMOTE_FAILED;
}
