/* json.h - a read-only JSON document in which every value and key knows where it was written.
 *
 * jansson alone keeps positions only for syntax errors, so it cannot say "unknown key at 12:5";
 * jsmn gives every token's byte offsets but is lenient and does not decode. kf_json_parse runs
 * both: jansson first (a malformed text fails with jansson's message at the offending token),
 * then jsmn for the structure, and jansson again on each string and number token so escapes,
 * unicode and numbers decode exactly as a full JSON parser would. Duplicate keys in one object
 * are an error at the second key.
 *
 * Everything a document holds (values, decoded strings, item arrays) is owned by the
 * kf_json_doc and released by kf_json_doc_free; pointers into it die with it. */
#ifndef KILN_JSON_H
#define KILN_JSON_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "formats/error.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef enum kf_json_type {
	KF_JSON_NULL,
	KF_JSON_BOOL,
	KF_JSON_NUMBER,
	KF_JSON_STRING,
	KF_JSON_ARRAY,
	KF_JSON_OBJECT,
	KF_JSON_TYPE_COUNT
} kf_json_type;

/* Where a token starts. col counts UTF-8 characters (not bytes) from 1, as jansson's own
 * error columns do, so "é" is one column; a tab is one column. */
typedef struct kf_json_pos {
	size_t offset; /* bytes from the start of the text */
	int line, col; /* 1-based */
} kf_json_pos;

typedef struct kf_json kf_json;
struct kf_json {
	kf_json_type type;
	kf_json_pos pos;          /* first byte of the value: '{', '[', the opening '"', a digit */
	const kf_json *parent;    /* NULL for the root */
	uint32_t index;           /* position among the parent's items */
	/* object members only (key NULL otherwise): the decoded key and where its '"' is */
	const char *key;
	size_t key_len;
	kf_json_pos key_pos;
	/* scalars: the field for the value's type */
	bool boolean;             /* KF_JSON_BOOL */
	bool is_integer;          /* KF_JSON_NUMBER written without fraction or exponent */
	int64_t integer;          /* its value when is_integer (jansson rejects what int64 can't hold) */
	double number;            /* every KF_JSON_NUMBER, integers included */
	const char *string;       /* KF_JSON_STRING: decoded UTF-8, NUL-terminated (no NUL inside) */
	size_t string_len;
	/* containers: elements, or members in document order */
	kf_json **items;
	uint32_t item_count;
};

typedef struct kf_json_doc {
	char *path;               /* copy of the path given to kf_json_parse, for messages */
	kf_json *root;            /* &values[0] once parsed; NULL when empty or failed */
	kf_json *values;          /* every value, in document order */
	uint32_t value_count;
	kf_json **item_pool;      /* backing store of every container's items */
	char *strings;            /* backing store of decoded keys and strings */
} kf_json_doc;

/* Parses len bytes of text (any JSON value at the top) into *out. On failure returns -1 with
 * err = "path:line:col: syntax error: ..." (KF_ERR_SYNTAX), "...: duplicate key 'k' ..."
 * (KF_ERR_DUPLICATE), KF_ERR_LIMIT for a text too large, or KF_ERR_NOMEM (kf_nomem) when an
 * allocation, kiln's or jansson's, failed; *out is then empty but may still be passed to
 * kf_json_doc_free. */
int kf_json_parse(const char *path, const char *text, size_t len, kf_json_doc *out,
	kf_error *err);

/* Routes jansson's allocations through kf_malloc and free (formats/alloc.h), once per process
 * (pthread_once); safe from any thread. Every file that calls jansson itself calls this before
 * its first jansson call; kf_json_parse calls it. */
void kf_json_init_alloc(void);

/* Whether one of jansson's allocations on this thread failed since kf_json_alloc_reset()
 * (which also calls kf_json_init_alloc). For building and dumping: jansson leaves a value out
 * without a word when an allocation fails (json_array_append_new of NULL), so reset before,
 * ask once the text is made, and report kf_nomem when it says true. */
void kf_json_alloc_reset(void);
bool kf_json_alloc_failed(void);

/* Around every jansson load (json_loadb, json_load_file, ...): jansson 2.14's parser does not
 * report an allocation failure as such (a failed string allocation reads as "invalid
 * token"), and its lexer silently drops a byte of the token when an append fails, so a load
 * can succeed with a wrong string or trip an assert. Between begin and end a failed
 * allocation is noted and retried once so the lexer can finish; kf_json_load_end() returns
 * true when one failed: discard the result (json_decref) and report kf_nomem, not a syntax
 * error, whatever the load returned. Per thread; not to be nested. */
void kf_json_load_begin(void);
bool kf_json_load_end(void);

/* Releases everything the document owns and leaves it empty. */
void kf_json_doc_free(kf_json_doc *doc);

/* The member of object obj named key, or NULL (also when obj is NULL or not an object). */
const kf_json *kf_json_get(const kf_json *obj, const char *key);

/* Element i of array or object v, or NULL when out of range or v is not a container. */
const kf_json *kf_json_at(const kf_json *v, uint32_t i);

/* What a value is, for "got ..." messages: "null", "boolean", "integer" (an integer
 * literal), "number", "string", "array" or "object". */
const char *kf_json_kind(const kf_json *v);

/* Line and column (1-based, columns in UTF-8 characters) of byte offset in text; an offset
 * past len is clamped to len. */
kf_json_pos kf_json_locate(const char *text, size_t len, size_t offset);

#ifdef __cplusplus
}
#endif
#endif
