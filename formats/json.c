/* json.c - the positioned JSON document: jansson validates and decodes, jsmn gives offsets. */
#include "formats/json.h"
#include "formats/alloc.h"

#include <errno.h>
#include <limits.h>
#include <locale.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#include <jansson.h>

/* jsmn is header-only; static keeps its symbols private to this file. Parent links let each
 * token find its container in one pass. Not JSMN_STRICT: strict jsmn rejects a top-level
 * number, and jansson has already rejected everything malformed that lax jsmn would let by. */
#define JSMN_STATIC
#define JSMN_PARENT_LINKS
#include <jsmn.h>

/* jansson allocates through kf_malloc. jansson 2.14's parser does not say when it failed for
 * memory (a failed string allocation reads as "invalid token"), so its allocator notes, per
 * thread, that one of its allocations failed.
 *
 * Worse, its lexer ignores a failed append to the token it is saving (lex_save): the token
 * silently loses a byte, so a load can succeed with a wrong string, trip an assert (abort) or
 * read past the token. So while a load runs (kf_json_load_begin .. _end), a failed
 * allocation is noted and then retried once, through kf_malloc again, so the lexer can finish
 * the token; the load's result is discarded and the failure reported as out of memory. (A
 * test's injected failure fails once, so the retry gets memory; a real shortage most likely
 * fails the retry too, and jansson then does what it does without memory.) */
static _Thread_local bool jansson_alloc_failed;
static _Thread_local int jansson_loading;

static void *jansson_malloc(size_t bytes)
{
	void *p = kf_malloc(bytes);
	if (!p) {
		jansson_alloc_failed = true;
		if (jansson_loading)
			p = kf_malloc(bytes);
	}
	return p;
}

static void set_jansson_alloc(void)
{
	json_set_alloc_funcs(jansson_malloc, free);
}

void kf_json_init_alloc(void)
{
	static pthread_once_t once = PTHREAD_ONCE_INIT;
	pthread_once(&once, set_jansson_alloc);
}

void kf_json_alloc_reset(void)
{
	kf_json_init_alloc();
	jansson_alloc_failed = false;
}

bool kf_json_alloc_failed(void)
{
	return jansson_alloc_failed;
}

void kf_json_load_begin(void)
{
	kf_json_alloc_reset();
	jansson_loading++;
}

bool kf_json_load_end(void)
{
	jansson_loading--;
	return jansson_alloc_failed;
}

kf_json_pos kf_json_locate(const char *text, size_t len, size_t offset)
{
	kf_json_pos p = {0, 1, 1};
	if (offset > len)
		offset = len;
	for (size_t i = 0; i < offset; i++) {
		unsigned char c = (unsigned char)text[i];
		if (c == '\n') {
			p.line++;
			p.col = 1;
		} else if ((c & 0xC0) != 0x80) {
			/* UTF-8 continuation bytes do not start a character */
			p.col++;
		}
	}
	p.offset = offset;
	return p;
}

/* Incremental kf_json_locate for offsets visited in increasing order (tokens in document
 * order), so positioning a whole document is one pass over it. */
typedef struct cursor {
	const char *text;
	kf_json_pos at;
} cursor;

static kf_json_pos cursor_seek(cursor *c, size_t offset)
{
	for (size_t i = c->at.offset; i < offset; i++) {
		unsigned char ch = (unsigned char)c->text[i];
		if (ch == '\n') {
			c->at.line++;
			c->at.col = 1;
		} else if ((ch & 0xC0) != 0x80) {
			c->at.col++;
		}
	}
	c->at.offset = offset;
	return c->at;
}

/* jansson reports the position just past the token it stopped at. When its message quotes
 * that token ("... near 'tok'") and the token is really there, point at the token's first
 * byte instead, which is what an editor should jump to; otherwise at the last byte read. */
static size_t syntax_error_offset(const char *text, size_t len, const json_error_t *e)
{
	size_t end = e->position > 0 ? (size_t)e->position : 0;
	if (end > len)
		end = len;
	const char *near = NULL;
	for (const char *p = strstr(e->text, " near '"); p; p = strstr(p + 1, " near '"))
		near = p + 7;
	if (near) {
		size_t tl = strlen(near);
		if (tl >= 2 && near[tl - 1] == '\'' && tl - 1 <= end &&
			memcmp(text + end - (tl - 1), near, tl - 1) == 0)
			return end - (tl - 1);
	}
	return end > 0 ? end - 1 : 0;
}

void kf_json_doc_free(kf_json_doc *doc)
{
	if (!doc)
		return;
	free(doc->path);
	free(doc->values);
	free(doc->item_pool);
	free(doc->strings);
	memset(doc, 0, sizeof *doc);
}

typedef struct key_ref {
	const char *key;
	size_t len;
	const kf_json *member;
} key_ref;

static int key_ref_cmp(const void *a, const void *b)
{
	const key_ref *x = a, *y = b;
	size_t n = x->len < y->len ? x->len : y->len;
	int c = memcmp(x->key, y->key, n);
	if (c)
		return c;
	if (x->len != y->len)
		return x->len < y->len ? -1 : 1;
	/* equal keys stay in document order so the second one is the one reported */
	return x->member->index < y->member->index ? -1 : x->member->index > y->member->index;
}

/* The earliest member (by offset) of the document whose key repeats an earlier key of its
 * object, with that earlier member in *first; NULL when keys are unique. Sorting keeps a
 * hostile object with many keys at n log n. */
static const kf_json *find_duplicate_key(const kf_json_doc *doc, const kf_json **first,
	int *oom)
{
	const kf_json *best = NULL;
	key_ref *refs = NULL;
	size_t cap = 0;
	for (uint32_t i = 0; i < doc->value_count; i++) {
		const kf_json *o = &doc->values[i];
		if (o->type != KF_JSON_OBJECT || o->item_count < 2)
			continue;
		if (o->item_count > cap) {
			free(refs);
			cap = o->item_count;
			refs = kf_mallocarray(cap, sizeof *refs);
			if (!refs) {
				*oom = 1;
				return NULL;
			}
		}
		for (uint32_t k = 0; k < o->item_count; k++)
			refs[k] = (key_ref){o->items[k]->key, o->items[k]->key_len, o->items[k]};
		qsort(refs, o->item_count, sizeof *refs, key_ref_cmp);
		for (uint32_t k = 1; k < o->item_count; k++) {
			if (refs[k].len != refs[k - 1].len || memcmp(refs[k].key, refs[k - 1].key, refs[k].len))
				continue;
			/* refs[k-1] is the first of its run only if the one before it differs */
			uint32_t f = k - 1;
			while (f > 0 && refs[f - 1].len == refs[k].len &&
				!memcmp(refs[f - 1].key, refs[k].key, refs[k].len))
				f--;
			const kf_json *second = refs[f + 1].member;
			if (!best || second->key_pos.offset < best->key_pos.offset) {
				best = second;
				*first = refs[f].member;
			}
		}
	}
	free(refs);
	return best;
}

typedef struct key_info {
	const char *str;
	size_t len;
	kf_json_pos pos;
} key_info;

/* Ends a load (kf_json_load_begin) that returned j with e: true when it ran out of memory,
 * whether or not it returned a value (j is then released). */
static bool load_nomem(json_t *j, const json_error_t *e)
{
	bool nomem = kf_json_load_end() || (!j && json_error_code(e) == json_error_out_of_memory);
	if (nomem)
		json_decref(j);
	return nomem;
}

/* Decodes one string token (start..end exclude the quotes) into dst with jansson, so escapes
 * and surrogate pairs mean exactly what they mean to a full parser. Returns the length, -1,
 * or -2 when jansson ran out of memory. */
static long decode_string(const char *text, const jsmntok_t *t, char *dst, size_t cap)
{
	/* Without a backslash the decoded text is the source text: jansson has already checked
	 * the whole document (valid UTF-8, no control character), so a copy is the decoding. */
	size_t raw = (size_t)(t->end - t->start);
	if (!memchr(text + t->start, '\\', raw)) {
		if (raw + 1 > cap)
			return -1;
		memcpy(dst, text + t->start, raw);
		dst[raw] = 0;
		return (long)raw;
	}
	json_error_t e;
	kf_json_load_begin();
	json_t *j = json_loadb(text + t->start - 1, (size_t)(t->end - t->start) + 2, JSON_DECODE_ANY, &e);
	if (load_nomem(j, &e))
		return -2;
	if (!j || !json_is_string(j)) {
		json_decref(j);
		return -1;
	}
	size_t n = json_string_length(j);
	if (n + 1 > cap) {
		json_decref(j);
		return -1;
	}
	memcpy(dst, json_string_value(j), n);
	dst[n] = 0;
	json_decref(j);
	return (long)n;
}

/* A number token the whole-document parse has accepted, decoded as jansson decodes it
 * (jansson 2.14, load.c: an integer when it has no '.', 'e' or 'E', by strtoll; a real by
 * strtod), without a load per token: a manifest is mostly numbers. jansson rejected integers
 * and reals out of range already. Only in a locale whose decimal point is '.' (jansson swaps
 * the point for the locale's; kiln never sets one): false sends the token to jansson. */
static bool decode_number_fast(const char *s, size_t n, kf_json *v)
{
	char buf[64];
	if (n == 0 || n >= sizeof buf)
		return false;
	memcpy(buf, s, n);
	buf[n] = 0;
	bool real = strpbrk(buf, ".eE") != NULL;
	char *end = NULL;
	errno = 0;
	if (!real) {
		long long i = strtoll(buf, &end, 10);
		if (errno || end != buf + n)
			return false;
		v->type = KF_JSON_NUMBER;
		v->is_integer = true;
		v->integer = (int64_t)i;
		v->number = (double)v->integer;
		return true;
	}
	const struct lconv *lc = localeconv();
	if (!lc->decimal_point || strcmp(lc->decimal_point, ".") != 0)
		return false;
	double d = strtod(buf, &end);
	if (errno || end != buf + n)
		return false;
	v->type = KF_JSON_NUMBER;
	v->number = d;
	return true;
}

/* Returns 0, -1, or -2 when jansson ran out of memory. */
static int decode_primitive(const char *text, const jsmntok_t *t, kf_json *v)
{
	char c = text[t->start];
	if (c == 't' || c == 'f') {
		v->type = KF_JSON_BOOL;
		v->boolean = c == 't';
		return 0;
	}
	if (c == 'n') {
		v->type = KF_JSON_NULL;
		return 0;
	}
	if (decode_number_fast(text + t->start, (size_t)(t->end - t->start), v))
		return 0;
	json_error_t e;
	kf_json_load_begin();
	json_t *j = json_loadb(text + t->start, (size_t)(t->end - t->start), JSON_DECODE_ANY, &e);
	if (load_nomem(j, &e))
		return -2;
	if (!j || !json_is_number(j)) {
		json_decref(j);
		return -1;
	}
	v->type = KF_JSON_NUMBER;
	if (json_is_integer(j)) {
		v->is_integer = true;
		v->integer = (int64_t)json_integer_value(j);
		v->number = (double)v->integer;
	} else {
		v->number = json_real_value(j);
	}
	json_decref(j);
	return 0;
}

int kf_json_parse(const char *path, const char *text, size_t len, kf_json_doc *out,
	kf_error *err)
{
	memset(out, 0, sizeof *out);
	kf_json_init_alloc();
	if (!path)
		path = "<json>";
	/* jsmn keeps offsets in int */
	if (len >= (size_t)INT_MAX / 2)
		return kf_fail(err, KF_ERR_LIMIT, "%s: JSON text of %zu bytes is too large", path, len);
	out->path = kf_strdup(path);
	if (!out->path)
		return kf_nomem(err, "%s: JSON document", path);

	/* 1. jansson decides whether the text is JSON at all, and says why not. It also bounds
	 * nesting depth (2048), so the passes below never meet a pathological document. */
	json_error_t je;
	kf_json_load_begin();
	json_t *whole = json_loadb(text, len, JSON_DECODE_ANY, &je);
	if (load_nomem(whole, &je)) {
		kf_json_doc_free(out);
		return kf_nomem(err, "%s: parsing JSON", path);
	}
	if (!whole) {
		kf_json_pos p = kf_json_locate(text, len, syntax_error_offset(text, len, &je));
		kf_json_doc_free(out);
		return kf_fail_at(err, KF_ERR_SYNTAX, path, p.line, p.col, "syntax error: %s", je.text);
	}
	json_decref(whole);

	/* 2. jsmn: count, then tokenize with offsets and parent links. */
	jsmn_parser jp;
	jsmn_init(&jp);
	int ntok = jsmn_parse(&jp, text, len, NULL, 0);
	if (ntok <= 0) {
		kf_json_doc_free(out);
		return kf_fail(err, KF_ERR_INTERNAL, "%s: jsmn rejected JSON that jansson accepted (%d)",
			path, ntok);
	}
	jsmntok_t *tok = kf_mallocarray((size_t)ntok, sizeof *tok);
	int *node_of = tok ? kf_mallocarray((size_t)ntok, sizeof *node_of) : NULL;
	key_info *key_of = node_of ? kf_mallocarray((size_t)ntok, sizeof *key_of) : NULL;
	uint32_t *fill = NULL;
	kf_json_pos bad_pos = {0, 0, 0};
	const char *bad_what = "";
	if (!tok || !node_of || !key_of)
		goto oom;
	jsmn_init(&jp);
	int got = jsmn_parse(&jp, text, len, tok, (unsigned)ntok);
	if (got != ntok) {
		bad_pos = kf_json_locate(text, len, jp.pos);
		bad_what = "jsmn rejected JSON that jansson accepted";
		goto internal;
	}

	/* 3. Size the pools: a key is a string token whose parent is an object. Decoded text is
	 * never longer than its source (an escape shrinks), so raw length + NUL bounds it. */
	uint32_t nval = 0;
	size_t strbytes = 1;
	for (int i = 0; i < ntok; i++) {
		bool is_key = tok[i].parent >= 0 && tok[tok[i].parent].type == JSMN_OBJECT;
		if (!is_key)
			nval++;
		if (tok[i].type == JSMN_STRING)
			strbytes += (size_t)(tok[i].end - tok[i].start) + 1;
	}
	if (!(out->values = kf_calloc(nval, sizeof *out->values)) ||
		!(out->item_pool = kf_calloc(nval, sizeof *out->item_pool)) ||
		!(out->strings = kf_malloc(strbytes)) || !(fill = kf_calloc(nval, sizeof *fill)))
		goto oom;
	out->value_count = nval;

	/* 4. Build values in document order (jsmn's order, so every parent precedes its
	 * children). A container's items are a slice of the pool reserved when the container is
	 * met (jsmn's size is its item count) and filled as its children come. A member value's
	 * parent token is its key, whose decoded text and position wait in key_of. */
	cursor cur = {text, {0, 1, 1}};
	size_t spos = 0, ipos = 0;
	uint32_t nv = 0;
	for (int i = 0; i < ntok; i++) {
		const jsmntok_t *t = &tok[i];
		size_t start = (size_t)(t->type == JSMN_STRING ? t->start - 1 : t->start);
		kf_json_pos pos = cursor_seek(&cur, start);
		char *str = NULL;
		long slen = 0;
		if (t->type == JSMN_STRING) {
			str = out->strings + spos;
			slen = decode_string(text, t, str, strbytes - spos);
			if (slen == -2)
				goto oom;
			if (slen < 0) {
				bad_pos = pos;
				bad_what = "a string token did not decode";
				goto internal;
			}
			spos += (size_t)slen + 1;
		}
		int parent = t->parent;
		if (parent >= 0 && tok[parent].type == JSMN_OBJECT) {
			key_of[i] = (key_info){str, (size_t)slen, pos};
			node_of[i] = -1;
			continue;
		}
		kf_json *v = &out->values[nv];
		node_of[i] = (int)nv++;
		v->pos = pos;
		switch (t->type) {
		case JSMN_OBJECT:
		case JSMN_ARRAY:
			v->type = t->type == JSMN_OBJECT ? KF_JSON_OBJECT : KF_JSON_ARRAY;
			if ((size_t)t->size > nval - ipos) {
				bad_pos = pos;
				bad_what = "containers hold more items than jsmn counted values";
				goto internal;
			}
			v->items = out->item_pool + ipos;
			v->item_count = (uint32_t)t->size;
			ipos += (size_t)t->size;
			break;
		case JSMN_STRING:
			v->type = KF_JSON_STRING;
			v->string = str;
			v->string_len = (size_t)slen;
			break;
		default: {
			int rp = decode_primitive(text, t, v);
			if (rp == -2)
				goto oom;
			if (rp < 0) {
				bad_pos = pos;
				bad_what = "a number token did not decode";
				goto internal;
			}
			break;
		}
		}
		if (parent < 0)
			continue;
		if (tok[parent].type == JSMN_STRING) {
			v->key = key_of[parent].str;
			v->key_len = key_of[parent].len;
			v->key_pos = key_of[parent].pos;
			parent = tok[parent].parent;
		}
		kf_json *pv = &out->values[node_of[parent]];
		uint32_t slot = fill[node_of[parent]]++;
		if (slot >= pv->item_count) {
			bad_pos = pos;
			bad_what = "a container has more items than jsmn counted";
			goto internal;
		}
		pv->items[slot] = v;
		v->parent = pv;
		v->index = slot;
	}
	free(tok);
	free(node_of);
	free(fill);
	free(key_of);
	tok = NULL;
	node_of = NULL;
	fill = NULL;
	key_of = NULL;
	out->root = nval ? &out->values[0] : NULL;

	/* 6. jansson keeps the last of two equal keys without a word; an author meant one of
	 * them, so it is an error, at the second. */
	const kf_json *first = NULL;
	int dup_oom = 0;
	const kf_json *dup = find_duplicate_key(out, &first, &dup_oom);
	if (dup_oom)
		goto oom;
	if (dup) {
		kf_json_pos kp = dup->key_pos, fp = first->key_pos;
		char key[80];
		snprintf(key, sizeof key, "%.64s%s", dup->key, dup->key_len > 64 ? "..." : "");
		kf_fail_at(err, KF_ERR_DUPLICATE, path, kp.line, kp.col,
			"duplicate key '%s' (first at %d:%d)", key, fp.line, fp.col);
		kf_json_doc_free(out);
		return -1;
	}
	return 0;

oom:
	free(tok);
	free(node_of);
	free(fill);
	free(key_of);
	kf_json_doc_free(out);
	return kf_nomem(err, "%s: parsing JSON", path);

internal:
	free(tok);
	free(node_of);
	free(fill);
	free(key_of);
	kf_json_doc_free(out);
	return kf_fail_at(err, KF_ERR_INTERNAL, path, bad_pos.line, bad_pos.col, "%s", bad_what);
}

const kf_json *kf_json_get(const kf_json *obj, const char *key)
{
	if (!obj || obj->type != KF_JSON_OBJECT || !key)
		return NULL;
	size_t n = strlen(key);
	for (uint32_t i = 0; i < obj->item_count; i++) {
		const kf_json *m = obj->items[i];
		if (m->key_len == n && memcmp(m->key, key, n) == 0)
			return m;
	}
	return NULL;
}

const kf_json *kf_json_at(const kf_json *v, uint32_t i)
{
	if (!v || (v->type != KF_JSON_ARRAY && v->type != KF_JSON_OBJECT) || i >= v->item_count)
		return NULL;
	return v->items[i];
}

const char *kf_json_kind(const kf_json *v)
{
	if (!v)
		return "nothing";
	switch (v->type) {
	case KF_JSON_NULL: return "null";
	case KF_JSON_BOOL: return "boolean";
	case KF_JSON_NUMBER: return v->is_integer ? "integer" : "number";
	case KF_JSON_STRING: return "string";
	case KF_JSON_ARRAY: return "array";
	case KF_JSON_OBJECT: return "object";
	default: return "unknown";
	}
}
