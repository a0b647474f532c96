/* test_json.c - the positioned JSON document: positions, decoding, errors.
 *
 * Expected lines and columns are counted by hand from the literal texts below (columns in
 * characters: "é" is one column, a tab is one); decoded values are written as the bytes
 * they must be, so neither side reuses the code under test. Numbers and strings decoded
 * without a load per token are compared against jansson decoding each token alone. */
#include "test.h"
#include "xorshift.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>

#include <jansson.h>

#include "formats/json.h"

#define POS(v, l, c) do { CHECKF((v)->pos.line == (l) && (v)->pos.col == (c), \
	"%s at %d:%d, want %d:%d", #v, (v)->pos.line, (v)->pos.col, (l), (c)); } while (0)
#define KPOS(v, l, c) do { CHECKF((v)->key_pos.line == (l) && (v)->key_pos.col == (c), \
	"key of %s at %d:%d, want %d:%d", #v, (v)->key_pos.line, (v)->key_pos.col, (l), (c)); } while (0)

static void test_positions(void)
{
	/* line 3's key is "s" + U+00E9 written as an escape; line 4's key is a raw "é" (2 bytes,
	 * 1 column); line 5 holds U+1F600 as a surrogate pair; line 6 starts with a tab */
	const char *text =
		"{\n"
		"  \"a\": 1,\n"
		"  \"s\\u00e9\": \"x\\ny\\\"\",\n"
		"  \"\xc3\xa9\": [true, null, -2.5e1],\n"
		"  \"nested\": {\"k\": \"\\ud83d\\ude00\", \"n\": 12345678901234},\n"
		"\t\"t\": []\n"
		"}\n";
	kf_json_doc d;
	kf_error err = {0};
	int rc = kf_json_parse("p.json", text, strlen(text), &d, &err);
	REQUIRE(rc == 0);
	const kf_json *r = d.root;
	REQUIRE(r && r->type == KF_JSON_OBJECT && r->item_count == 5);
	POS(r, 1, 1);
	CHECK(r->parent == NULL && r->key == NULL);

	const kf_json *a = kf_json_get(r, "a");
	REQUIRE(a);
	KPOS(a, 2, 3);
	POS(a, 2, 8);
	CHECK(a->type == KF_JSON_NUMBER && a->is_integer && a->integer == 1 && a->number == 1.0);
	CHECK(a->parent == r && a->index == 0);
	CHECK(!strcmp(kf_json_kind(a), "integer"));

	const kf_json *s = kf_json_get(r, "s\xc3\xa9");
	REQUIRE(s);
	KPOS(s, 3, 3);
	POS(s, 3, 14);
	CHECK(s->key_len == 3);
	CHECK(s->type == KF_JSON_STRING && s->string_len == 4 && !memcmp(s->string, "x\ny\"", 5));
	/* byte offset of the value's quote, found independently */
	CHECK(s->pos.offset == (size_t)(strstr(text, "\"x\\ny") - text));

	const kf_json *e = kf_json_get(r, "\xc3\xa9");
	REQUIRE(e && e->type == KF_JSON_ARRAY && e->item_count == 3);
	KPOS(e, 4, 3);
	POS(e, 4, 8);
	const kf_json *t0 = kf_json_at(e, 0), *t1 = kf_json_at(e, 1), *t2 = kf_json_at(e, 2);
	REQUIRE(t0 && t1 && t2 && !kf_json_at(e, 3));
	POS(t0, 4, 9);
	POS(t1, 4, 15);
	POS(t2, 4, 21);
	CHECK(t0->type == KF_JSON_BOOL && t0->boolean);
	CHECK(t1->type == KF_JSON_NULL);
	CHECK(t2->type == KF_JSON_NUMBER && !t2->is_integer && t2->number == -25.0);
	CHECK(!strcmp(kf_json_kind(t2), "number") && !strcmp(kf_json_kind(t0), "boolean"));
	CHECK(t2->parent == e && t2->index == 2 && t2->key == NULL);
	CHECK(t2->pos.offset == (size_t)(strstr(text, "-2.5e1") - text));

	const kf_json *n = kf_json_get(r, "nested");
	REQUIRE(n && n->type == KF_JSON_OBJECT && n->item_count == 2);
	KPOS(n, 5, 3);
	POS(n, 5, 13);
	const kf_json *k = kf_json_get(n, "k"), *big = kf_json_get(n, "n");
	REQUIRE(k && big);
	KPOS(k, 5, 14);
	POS(k, 5, 19);
	CHECK(k->string_len == 4 && !memcmp(k->string, "\xf0\x9f\x98\x80", 5));
	KPOS(big, 5, 35);
	POS(big, 5, 40);
	CHECK(big->is_integer && big->integer == INT64_C(12345678901234));

	const kf_json *t = kf_json_get(r, "t");
	REQUIRE(t);
	KPOS(t, 6, 2);
	POS(t, 6, 7);
	CHECK(t->type == KF_JSON_ARRAY && t->item_count == 0 && t->index == 4);

	CHECK(kf_json_get(r, "missing") == NULL);
	CHECK(kf_json_get(a, "a") == NULL);
	CHECK(kf_json_at(a, 0) == NULL);
	CHECK(kf_json_at(r, 1) == s);
	kf_json_doc_free(&d);
	CHECK(d.root == NULL && d.values == NULL);
	kf_json_doc_free(&d); /* freeing twice is harmless */
}

static void test_locate(void)
{
	const char *t = "ab\n\xc3\xa9x\n";
	kf_json_pos p = kf_json_locate(t, strlen(t), 5); /* the 'x' after é */
	CHECK(p.line == 2 && p.col == 2 && p.offset == 5);
	p = kf_json_locate(t, strlen(t), 0);
	CHECK(p.line == 1 && p.col == 1);
	p = kf_json_locate(t, strlen(t), 99); /* clamped to the end: line 3, col 1 */
	CHECK(p.line == 3 && p.col == 1 && p.offset == strlen(t));
}

static void test_scalars(void)
{
	kf_json_doc d;
	kf_error err = {0};
	REQUIRE(kf_json_parse("s", "42", 2, &d, &err) == 0);
	CHECK(d.root->type == KF_JSON_NUMBER && d.root->is_integer && d.root->integer == 42);
	kf_json_doc_free(&d);
	REQUIRE(kf_json_parse("s", " -0.5 ", 6, &d, &err) == 0);
	CHECK(d.root->type == KF_JSON_NUMBER && !d.root->is_integer && d.root->number == -0.5);
	POS(d.root, 1, 2);
	kf_json_doc_free(&d);
	/* 1.0 is written as a real: not an integer literal */
	REQUIRE(kf_json_parse("s", "[1.0, 1e2, -7]", 14, &d, &err) == 0);
	CHECK(!d.root->items[0]->is_integer && !d.root->items[1]->is_integer &&
		d.root->items[1]->number == 100.0);
	CHECK(d.root->items[2]->is_integer && d.root->items[2]->integer == -7);
	kf_json_doc_free(&d);
	REQUIRE(kf_json_parse("s", "\"\"", 2, &d, &err) == 0);
	CHECK(d.root->type == KF_JSON_STRING && d.root->string_len == 0 && d.root->string[0] == 0);
	kf_json_doc_free(&d);
}

static void reject(const char *text, kf_error_id id, const char *where, const char *cause)
{
	kf_json_doc d;
	kf_error err = {0};
	int rc = kf_json_parse("r.json", text, strlen(text), &d, &err);
	CHECKF(rc == -1, "accepted: %s", text);
	CHECKF(err.id == id, "id %s, want %s: %s", kf_error_name(err.id), kf_error_name(id), err.msg);
	CHECK_CONTAINS(err.msg, where);
	CHECK_CONTAINS(err.msg, cause);
	CHECK(d.root == NULL && d.values == NULL);
	kf_json_doc_free(&d);
}

static void test_errors(void)
{
	/* jansson's message, at the first character of the token it stopped at */
	reject("{\n  \"a\": 1,\n  \"b\" 2\n}", KF_ERR_SYNTAX, "r.json:3:7: syntax error: ",
		"':' expected near '2'");
	/* jansson itself says 1:11 (the token's end); the token starts at 1:7 */
	reject("{\"a\": 1e999}", KF_ERR_SYNTAX, "r.json:1:7: syntax error: ", "real number overflow");
	reject("{\"a\": \"abc", KF_ERR_SYNTAX, "r.json:1:7: ", "premature end of input");
	reject("{\"a\": [1,\n", KF_ERR_SYNTAX, "r.json:1:10: ", "end of file");
	reject("{\"a\": 1} x", KF_ERR_SYNTAX, "r.json:1:10: ", "end of file expected");
	reject("", KF_ERR_SYNTAX, "r.json:", "syntax error");
	reject("{\"a\\u0000\": 1}", KF_ERR_SYNTAX, "r.json:1:2: ", "NUL");
	reject("{\"\xc3\xa9\": x}", KF_ERR_SYNTAX, "r.json:1:7: ", "invalid token");
	/* the earliest repeated key in the document, at the second occurrence */
	reject("{\"x\": 1,\n \"y\": {\"z\": 1, \"z\": 2},\n \"x\": 3}", KF_ERR_DUPLICATE,
		"r.json:2:16: duplicate key 'z'", "(first at 2:8)");
	reject("{\"x\": 1,\n \"x\": [1]}", KF_ERR_DUPLICATE, "r.json:2:2: duplicate key 'x'",
		"(first at 1:2)");
	/* escapes decode before comparing: "\u0061" is "a" */
	reject("{\"a\": 1, \"\\u0061\": 2}", KF_ERR_DUPLICATE, "r.json:1:10: duplicate key 'a'",
		"first at 1:2");
}

/* A large object takes the sorted duplicate search; the repeat is the last key. */
static void test_many_keys(void)
{
	enum { N = 3000 };
	char *buf = malloc(N * 24 + 64);
	REQUIRE(buf);
	size_t at = 0;
	buf[at++] = '{';
	for (int i = 0; i < N; i++)
		at += (size_t)sprintf(buf + at, "%s\"k%d\": %d", i ? ",\n" : "", i, i);
	buf[at++] = '}';
	kf_json_doc d;
	kf_error err = {0};
	REQUIRE(kf_json_parse("big", buf, at, &d, &err) == 0);
	CHECK(d.root->item_count == N && d.value_count == N + 1);
	const kf_json *v = kf_json_get(d.root, "k2999");
	CHECK(v && v->integer == 2999 && v->pos.line == N && v->index == N - 1);
	kf_json_doc_free(&d);
	/* repeat k17 as the last key: line N + 1 */
	at--;
	at += (size_t)sprintf(buf + at, ",\n\"k17\": 0}");
	CHECK(kf_json_parse("big", buf, at, &d, &err) == -1);
	char want[64];
	snprintf(want, sizeof want, "big:%d:1: duplicate key 'k17' (first at 18:1)", N + 1);
	CHECK_CONTAINS(err.msg, want);
	free(buf);
}

/* Numbers and strings are decoded without jansson where they can be (a copy, strtoll,
 * strtod); each must equal what jansson gives for the token alone, bit for bit. */

static void test_decode_vs_jansson(void)
{
	enum { N = 4000 };
	static const char *fixed[] = {"0", "-0", "-0.0", "9223372036854775807",
		"-9223372036854775808", "1e308", "-1.7976931348623157e308", "4.9e-324", "2.5e-320",
		"1e-400", "0.1", "0.30000000000000004", "123456789012345678901234567890.5",
		"1E+2", "1e-2", "3.14159265358979323846264338327950288", "100", "-7"};
	size_t nf = sizeof fixed / sizeof *fixed;
	char (*tok)[48] = calloc(N, sizeof *tok);
	char *doc = malloc((size_t)N * 50 + 16);
	REQUIRE(tok && doc);
	size_t at = 0;
	doc[at++] = '[';
	for (int i = 0; i < N; i++) {
		if ((size_t)i < nf) {
			snprintf(tok[i], sizeof tok[i], "%s", fixed[i]);
		} else {
			uint64_t r = rnd();
			switch (r % 4) {
			case 0: snprintf(tok[i], sizeof tok[i], "%lld", (long long)(rnd() >> (r % 60))); break;
			case 1: snprintf(tok[i], sizeof tok[i], "-%llu", (unsigned long long)(rnd() >> (1 + r % 60))); break;
			case 2: snprintf(tok[i], sizeof tok[i], "%.*g", (int)(1 + (r >> 8) % 17),
				(double)(int64_t)rnd() * pow(10.0, (double)((int)((r >> 16) % 600) - 320))); break;
			default: snprintf(tok[i], sizeof tok[i], "%llu.%llue%d", (unsigned long long)(rnd() % 1000),
				(unsigned long long)(rnd() % 100000), (int)((r >> 20) % 41) - 20); break;
			}
			/* %g may print inf or nan for values out of range: not JSON */
			if (strpbrk(tok[i], "in"))
				snprintf(tok[i], sizeof tok[i], "%d", i);
		}
		at += (size_t)sprintf(doc + at, "%s%s", i ? "," : "", tok[i]);
	}
	doc[at++] = ']';
	kf_json_doc d;
	kf_error err = {0};
	REQUIRE(kf_json_parse("n", doc, at, &d, &err) == 0);
	REQUIRE(d.root->item_count == N);
	int bad = 0;
	for (int i = 0; i < N; i++) {
		json_error_t je;
		json_t *j = json_loads(tok[i], JSON_DECODE_ANY, &je);
		const kf_json *v = d.root->items[i];
		if (!j) { /* out of range for jansson: then the whole document would have failed */
			bad++;
			continue;
		}
		bool same = v->type == KF_JSON_NUMBER && v->is_integer == json_is_integer(j);
		if (same && json_is_integer(j))
			same = v->integer == (int64_t)json_integer_value(j);
		else if (same)
			same = memcmp(&v->number, &(double){json_real_value(j)}, sizeof(double)) == 0;
		if (!same && bad++ < 5)
			fprintf(stderr, "number %s decoded as %.17g (integer %d)\n", tok[i], v->number,
				v->is_integer);
		json_decref(j);
	}
	CHECKF(bad == 0, "%d of %d numbers differ from jansson's decoding", bad, N);
	kf_json_doc_free(&d);

	/* strings: plain, raw UTF-8, and escapes (which still go to jansson) */
	static const char *strs[] = {"plain", "", "caf\\u00e9", "caf\xc3\xa9", "tab\\tnew\\n",
		"q\\\"uote", "\\ud83d\\ude00", "sl\\/ash"};
	size_t ns = sizeof strs / sizeof *strs;
	at = 0;
	doc[at++] = '[';
	for (size_t i = 0; i < ns; i++)
		at += (size_t)sprintf(doc + at, "%s\"%s\"", i ? "," : "", strs[i]);
	doc[at++] = ']';
	REQUIRE(kf_json_parse("s", doc, at, &d, &err) == 0);
	for (size_t i = 0; i < ns; i++) {
		char one[64];
		snprintf(one, sizeof one, "\"%s\"", strs[i]);
		json_error_t je;
		json_t *j = json_loads(one, JSON_DECODE_ANY | JSON_ALLOW_NUL, &je);
		REQUIRE(j && json_is_string(j));
		const kf_json *v = d.root->items[i];
		CHECKF(v->type == KF_JSON_STRING && v->string_len == json_string_length(j) &&
			memcmp(v->string, json_string_value(j), v->string_len) == 0,
			"string %s decoded differently", one);
		json_decref(j);
	}
	kf_json_doc_free(&d);
	free(doc);
	free(tok);
}

int main(void)
{
	test_positions();
	test_locate();
	test_scalars();
	test_errors();
	test_many_keys();
	test_decode_vs_jansson();
	return test_finish();
}
