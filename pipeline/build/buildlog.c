/* buildlog.c - the build log's text form. */
#include "pipeline/build/buildlog.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "formats/alloc.h"
#include "formats/atomic_write.h"
#include "formats/read_file.h"
#include "pipeline/build/cache.h"
#include "pipeline/build/key.h"

#define LOG_HEADER_FMT "kiln-log 2 %s %s"

/* Room for one more item in arr (n items, capacity cap); on out of memory runs fail with
 * arr and cap unchanged. */
#define GROW(arr, n, cap, fail) do { \
	if ((n) == (cap)) { \
		uint32_t ncap_ = (cap) ? (cap) * 2 : 64; \
		void *na_ = kf_reallocarray((arr), ncap_, sizeof *(arr)); \
		if (!na_) \
			fail; \
		(arr) = na_; \
		(cap) = ncap_; \
	} \
} while (0)

int kp_buildlog_add_input(kp_buildlog *log, const char *path, const kp_hash *h)
{
	GROW(log->inputs, log->input_count, log->input_cap, return -1);
	char *p = kf_strdup(path);
	if (!p)
		return -1;
	log->inputs[log->input_count++] = (kp_log_input){p, *h};
	return 0;
}

int kp_buildlog_add_output(kp_buildlog *log, const char *path, const kp_stat *st,
	const kp_hash *hash)
{
	GROW(log->outputs, log->output_count, log->output_cap, return -1);
	char *p = kf_strdup(path);
	if (!p)
		return -1;
	log->outputs[log->output_count++] = (kp_log_output){p, *st, *hash};
	return 0;
}

int kp_buildlog_add_target(kp_buildlog *log, const char *id, const kp_hash *key)
{
	GROW(log->targets, log->target_count, log->target_cap, return -1);
	char *p = kf_strdup(id);
	if (!p)
		return -1;
	log->targets[log->target_count++] = (kp_log_target){p, *key};
	return 0;
}

int kp_buildlog_index(kp_buildlog *log)
{
	kp_strmap_free(&log->output_by_path);
	kp_strmap_free(&log->target_by_id);
	for (uint32_t i = 0; i < log->output_count; i++)
		if (kp_strmap_put(&log->output_by_path, log->outputs[i].path, i) != 0)
			return -1;
	for (uint32_t i = 0; i < log->target_count; i++)
		if (kp_strmap_put(&log->target_by_id, log->targets[i].id, i) != 0)
			return -1;
	return 0;
}

const kp_log_output *kp_buildlog_output(const kp_buildlog *log, const char *path)
{
	uint32_t i;
	return kp_strmap_get(&log->output_by_path, path, &i) ? &log->outputs[i] : NULL;
}

const kp_log_target *kp_buildlog_target(const kp_buildlog *log, const char *id)
{
	uint32_t i;
	return kp_strmap_get(&log->target_by_id, id, &i) ? &log->targets[i] : NULL;
}

/* Parses an unsigned decimal and the space after it; NULL when malformed. */
static char *num(char *p, unsigned long long *v)
{
	if (*p < '0' || *p > '9')
		return NULL;
	unsigned long long x = 0;
	while (*p >= '0' && *p <= '9')
		x = x * 10 + (unsigned)(*p++ - '0');
	*v = x;
	return *p == ' ' ? p + 1 : NULL;
}

static char *hash_field(char *p, kp_hash *h)
{
	if (strlen(p) < 65 || p[64] != ' ')
		return NULL;
	p[64] = 0;
	int rc = kp_hash_from_hex(p, h);
	p[64] = ' ';
	return rc == 0 ? p + 65 : NULL;
}

int kp_buildlog_load(const char *file, kp_buildlog *log)
{
	return kp_buildlog_load_ex(file, log, KP_LOG_FULL);
}

/* Parses the log's lines from p (each ended by a newline, made a NUL as it goes). 1 when they
 * are whole, 0 when not kiln's, -1 out of memory. KP_LOG_INPUTS stops at the first output,
 * target or completion line, left as it was, *stop at it. */
static int scan(kp_buildlog *log, char *p, int depth, bool *have_args, char **stop)
{
	bool index = depth == KP_LOG_FULL;
	bool ok = true, nomem = false;
	char *nl;
	/* a hand-rolled scanner: the log of a big world has ~10^5 lines and the no-op reads it */
	for (; ok && *p; p = nl + 1) {
		nl = strchr(p, '\n');
		if (!nl) {
			ok = false; /* truncated: the log is written atomically, so this is not ours */
			break;
		}
		if (depth == KP_LOG_INPUTS && (p[0] == 'O' || p[0] == 'T' || p[0] == 'C')) {
			*stop = p; /* the inputs are all before */
			return 1;
		}
		*nl = 0;
		if (p[0] == 0 || p[1] != ' ') {
			ok = false;
			break;
		}
		char *q = p + 2;
		kp_hash h;
		unsigned long long a, b, c;
		switch (p[0]) {
		case 'A':
			ok = hash_field(q, &h) != NULL || (strlen(q) == 64 && kp_hash_from_hex(q, &h) == 0);
			log->args = h;
			*have_args = true;
			break;
		case 'C':
			log->complete = strcmp(q, "complete") == 0;
			break;
		case 'W': {
			char **nw = kf_reallocarray(log->wads, (size_t)log->wad_count + 1, sizeof *log->wads);
			char *wd = nw ? kf_strdup(q) : NULL;
			if (nw)
				log->wads = nw;
			if (!wd)
				ok = false, nomem = true;
			else
				log->wads[log->wad_count++] = wd;
			break;
		}
		case 'I':
			if (!(q = hash_field(q, &h)))
				ok = false;
			else if (kp_buildlog_add_input(log, q, &h) != 0)
				ok = false, nomem = true;
			break;
		case 'O':
			if (!(q = num(q, &a)) || !(q = num(q, &b)) || !(q = num(q, &c)))
				ok = false;
			else if (!index) { /* the path in place, the hash not needed */
				if ((size_t)(nl - q) < 66 || q[64] != ' ') {
					ok = false;
					break;
				}
				if (log->output_count == log->output_cap) {
					uint32_t ncap = log->output_cap ? log->output_cap * 2 : 1024;
					const char **np = kf_reallocarray(log->lean_path, ncap, sizeof *np);
					if (np)
						log->lean_path = np;
					kp_stat *ns = np ? kf_reallocarray(log->lean_st, ncap, sizeof *ns) : NULL;
					if (!ns) {
						ok = false;
						nomem = true;
						break;
					}
					log->lean_st = ns;
					log->output_cap = ncap;
				}
				log->lean_path[log->output_count] = q + 65;
				log->lean_st[log->output_count++] = (kp_stat){a, (int64_t)b, c};
			} else if (!(q = hash_field(q, &h)))
				ok = false;
			else {
				kp_stat st = {a, (int64_t)b, c};
				if (kp_buildlog_add_output(log, q, &st, &h) != 0)
					ok = false, nomem = true;
			}
			break;
		case 'T':
			if (!(q = hash_field(q, &h)))
				ok = false;
			else if (kp_buildlog_add_target(log, q, &h) != 0)
				ok = false, nomem = true;
			break;
		default:
			ok = false;
		}
	}
	if (stop)
		*stop = p;
	return ok ? 1 : nomem ? -1 : 0;
}

int kp_buildlog_load_ex(const char *file, kp_buildlog *log, int depth)
{
	bool index = depth == KP_LOG_FULL;
	memset(log, 0, sizeof *log);
	size_t size, map_len;
	void *data;
	kf_error rerr = {0};
	if (kf_read_file_pages(file, (size_t)1 << 30, &data, &size, &map_len, &rerr)) /* kiln's own file */
		return rerr.id == KF_ERR_NOMEM ? -1 : 0;
	char *text = data;
	char header[256];
	snprintf(header, sizeof header, LOG_HEADER_FMT, KILN_VERSION, KP_BAKER_VERSION);
	bool have_args = false;
	char *nl = strchr(text, '\n'), *stop = NULL;
	int rc = 0;
	if (nl && (size_t)(nl - text) == strlen(header) && memcmp(text, header, strlen(header)) == 0)
		rc = scan(log, nl + 1, depth, &have_args, &stop);
	if (index)
		kf_unmap_pages(text, map_len);
	else {
		log->text = text;
		log->text_map = map_len;
		log->resume = stop && depth == KP_LOG_INPUTS ? (size_t)(stop - text) : SIZE_MAX;
	}
	if (rc != 1 || !have_args) {
		kp_buildlog_free(log);
		return rc < 0 ? -1 : 0;
	}
	if (index && kp_buildlog_index(log) != 0) {
		kp_buildlog_free(log);
		return -1;
	}
	return 1;
}

int kp_buildlog_resume(kp_buildlog *log)
{
	if (!log->text || log->resume == SIZE_MAX)
		return 0;
	bool have_args = true;
	char *stop = NULL;
	int rc = scan(log, log->text + log->resume, KP_LOG_LEAN, &have_args, &stop);
	log->resume = SIZE_MAX;
	return rc;
}



/* v in decimal at q (negative: v is the two's complement of a negative number); the end. */
static char *dec(char *q, uint64_t v, bool negative)
{
	if (negative) {
		*q++ = '-';
		v = 0 - v;
	}
	char t[24];
	int n = 0;
	do
		t[n++] = (char)('0' + v % 10);
	while ((v /= 10) != 0);
	while (n)
		*q++ = t[--n];
	return q;
}

/* The log's text into out (NULL: only its length). */
static size_t log_text(const kp_buildlog *log, char *out)
{
	size_t n = 0;
	char line[512], hex[65];
#define PUT(p, len) do { size_t l_ = (len); if (out) memcpy(out + n, (p), l_); n += l_; } while (0)
#define PUTS(str) do { const char *s_ = (str); PUT(s_, strlen(s_)); } while (0)
	/* "<hash hex> <text>\n", the end of an I, O or T line */
#define PUT_HASH_TEXT(h, text) do { if (out) kp_hash_hex((h), out + n); n += 64; PUT(" ", 1); \
	PUTS(text); PUT("\n", 1); } while (0)
	snprintf(line, sizeof line, LOG_HEADER_FMT "\n", KILN_VERSION, KP_BAKER_VERSION);
	PUTS(line);
	kp_hash_hex(&log->args, hex);
	snprintf(line, sizeof line, "A %s\n", hex);
	PUTS(line);
	for (uint32_t i = 0; i < log->wad_count; i++) {
		PUT("W ", 2);
		PUTS(log->wads[i]);
		PUT("\n", 1);
	}
	for (uint32_t i = 0; i < log->input_count; i++) {
		PUT("I ", 2);
		PUT_HASH_TEXT(&log->inputs[i].hash, log->inputs[i].path);
	}
	for (uint32_t i = 0; i < log->output_count; i++) {
		/* by hand, not snprintf: seventy thousand lines in a big world */
		const kp_stat *st = &log->outputs[i].st;
		char *q = line;
		*q++ = 'O';
		*q++ = ' ';
		q = dec(q, st->size, false);
		*q++ = ' ';
		q = dec(q, (uint64_t)st->mtime_ns, st->mtime_ns < 0);
		*q++ = ' ';
		q = dec(q, st->ino, false);
		*q++ = ' ';
		PUT(line, (size_t)(q - line));
		PUT_HASH_TEXT(&log->outputs[i].hash, log->outputs[i].path);
	}
	for (uint32_t i = 0; i < log->target_count; i++) {
		PUT("T ", 2);
		PUT_HASH_TEXT(&log->targets[i].key, log->targets[i].id);
	}
	if (log->complete)
		PUTS("C complete\n");
#undef PUT_HASH_TEXT
#undef PUT
#undef PUTS
	return n;
}

int kp_buildlog_save(const char *file, const kp_buildlog *log, kf_error *err)
{
	/* measured, then written into pages of its own: ten megabytes in a big world, which a
	 * growing buffer would copy and fault in a page at a time */
	size_t len = log_text(log, NULL);
	char *text = kf_map_pages(len + 1);
	if (!text)
		return kf_nomem(err, "%s: the build log's text", file);
	size_t wrote = log_text(log, text);
	int rc = wrote == len ? kf_write_atomic(file, text, len, err)
		: kf_fail(err, KF_ERR_INTERNAL, "%s: the build log's text changed length as it was written", file);
	kf_unmap_pages(text, len + 1);
	return rc;
}

void kp_buildlog_free(kp_buildlog *log)
{
	for (uint32_t i = 0; i < log->wad_count; i++)
		free(log->wads[i]);
	free(log->wads);
	for (uint32_t i = 0; i < log->input_count; i++)
		free(log->inputs[i].path);
	free(log->inputs);
	for (uint32_t i = 0; log->outputs && i < log->output_count; i++)
		free(log->outputs[i].path);
	free(log->outputs);
	free(log->lean_path);
	free(log->lean_st);
	kf_unmap_pages(log->text, log->text_map);
	for (uint32_t i = 0; i < log->target_count; i++)
		free(log->targets[i].id);
	free(log->targets);
	kp_strmap_free(&log->output_by_path);
	kp_strmap_free(&log->target_by_id);
	memset(log, 0, sizeof *log);
}
