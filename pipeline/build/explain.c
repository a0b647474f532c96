/* explain.c - input records and their diff. */
#include "pipeline/build/explain.h"

#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "formats/alloc.h"
#include "pipeline/build/key.h"

/* A growing string; out of memory sets oom, drops the text and ignores later writes (the
 * caller then returns NULL). */
typedef struct sbuf { char *s; size_t len, cap; bool oom; } sbuf;

static void sb_printf(sbuf *b, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void sb_printf(sbuf *b, const char *fmt, ...)
{
	va_list ap;
	while (!b->oom) {
		va_start(ap, fmt);
		int n = vsnprintf(b->s ? b->s + b->len : NULL, b->s ? b->cap - b->len : 0, fmt, ap);
		va_end(ap);
		if (n < 0)
			return;
		if (b->s && (size_t)n < b->cap - b->len) {
			b->len += (size_t)n;
			return;
		}
		size_t cap = (b->cap + (size_t)n + 1) * 2;
		char *ns = kf_realloc(b->s, cap);
		if (!ns) {
			free(b->s);
			b->s = NULL;
			b->len = b->cap = 0;
			b->oom = true;
			return;
		}
		b->s = ns;
		b->cap = cap;
	}
}

/* The text, or NULL (and nothing to free) after out of memory. */
static char *sb_done(sbuf *b)
{
	return b->oom ? NULL : b->s;
}

static int cmp_str(const void *a, const void *b)
{
	return strcmp(*(char *const *)a, *(char *const *)b);
}

static void hex16(const kp_hash *h, char out[17])
{
	char full[65];
	kp_hash_hex(h, full);
	memcpy(out, full, 16);
	out[16] = 0;
}

char *kp_explain_record(const kp_world *w, const kp_index *ix, uint32_t vi, const char *backend,
	const kp_bake_options *bo, const char *const *dep_ids, const kp_hash *dep_keys, uint32_t dep_count)
{
	const kp_volume *v = &w->volumes[vi];
	sbuf lines = {0};
	/* the settings, from the table kp_volume_key_compute hashes */
	kp_key_field sf[KP_KEY_FIELD_MAX];
	uint32_t nf = kp_volume_key_fields(w, vi, backend, bo, sf);
	for (uint32_t i = 0; i < nf; i++)
		sb_printf(&lines, "S %s %s\n", sf[i].name, sf[i].text);
	uint64_t *ins;
	uint64_t n = kp_volume_inputs(w, ix, vi, &ins);
	if (n == UINT64_MAX) {
		free(lines.s);
		return NULL;
	}
	for (uint64_t i = 0; i < n; i++) {
		const kp_instance *in = &w->instances[ins[i]];
		const kp_mesh *me = &w->meshes[in->mesh];
		const kp_file *f = &w->files[me->file];
		char h[17];
		kp_hash e = kp_instance_entry_hash(w, in);
		hex16(&e, h);
		const char *mname = f->scene && me->mesh < f->scene->mesh_count ?
			f->scene->meshes[me->mesh].name : "?";
		sb_printf(&lines, "I %s %s#%s via", h, f->path, mname);
		const kp_chain *c = &w->chains[in->chain];
		for (uint32_t k = 0; k < c->file_count; k++)
			sb_printf(&lines, "%s%s", k ? " > " : " ", w->files[c->files[k]].path);
		sb_printf(&lines, "\n");
	}
	free(ins);
	for (uint32_t i = 0; i < w->light_count; i++) {
		const kp_light *l = &w->lights[i];
		if (!kp_light_reaches(w, l, v))
			continue;
		char h[17];
		kp_hash e = kp_light_entry_hash(l);
		hex16(&e, h);
		sb_printf(&lines, "L %s %s in %s\n", h, l->name ? l->name : "?", w->files[l->file].path);
	}
	for (uint32_t i = 0; i < dep_count; i++) {
		char h[17];
		hex16(&dep_keys[i], h);
		sb_printf(&lines, "D %s %s\n", dep_ids[i], h);
	}
	/* sort the lines: the record is a set */
	size_t cnt = 0;
	for (size_t i = 0; i < lines.len; i++)
		cnt += lines.s[i] == '\n';
	char **arr = lines.oom ? NULL : kf_mallocarray(cnt + 1, sizeof *arr);
	if (!arr || lines.oom) {
		free(arr);
		free(lines.s);
		return NULL;
	}
	size_t k = 0;
	for (char *p = lines.s, *nl; p && (nl = strchr(p, '\n')) != NULL; p = nl + 1) {
		*nl = 0;
		arr[k++] = p;
	}
	qsort(arr, k, sizeof *arr, cmp_str);
	sbuf out = {0};
	sb_printf(&out, "%s", "");
	for (size_t i = 0; i < k; i++)
		sb_printf(&out, "%s\n", arr[i]);
	free(arr);
	free(lines.s);
	return sb_done(&out);
}

/* A line of the record format (explain.h): a known kind, a space, something after it. A
 * record read back from OUT/.kiln/entries is not trusted: other lines are left out. */
static bool record_line(const char *l)
{
	return (l[0] == 'S' || l[0] == 'I' || l[0] == 'L' || l[0] == 'D') && l[1] == ' ' && l[2] &&
		l[2] != ' ';
}

/* Splits text into its record lines (modifies text), sorted; *out NULL when out of memory. */
static size_t split_sorted(char *text, char ***out)
{
	size_t cnt = 0;
	for (char *p = text; *p; p++)
		cnt += *p == '\n';
	char **arr = kf_mallocarray(cnt + 1, sizeof *arr);
	*out = arr;
	if (!arr)
		return 0;
	size_t k = 0;
	for (char *p = text, *nl; (nl = strchr(p, '\n')) != NULL; p = nl + 1) {
		*nl = 0;
		if (record_line(p))
			arr[k++] = p;
	}
	qsort(arr, k, sizeof *arr, cmp_str);
	return k;
}

/* The object a line names: for I and L the text after the entry hash; for S and D the field
 * or volume id. */
static void object_of(const char *line, char *obj, size_t n)
{
	const char *p = line + 2;
	if (line[0] == 'I' || line[0] == 'L') {
		const char *sp = strchr(p, ' ');
		snprintf(obj, n, "%s", sp ? sp + 1 : p);
	} else {
		const char *sp = strchr(p, ' ');
		size_t l = sp ? (size_t)(sp - p) : strlen(p);
		snprintf(obj, n, "%.*s", (int)l, p);
	}
}

static const char *value_of(const char *line)
{
	const char *sp = strchr(line + 2, ' ');
	return sp ? sp + 1 : "";
}

typedef struct change { char kind; char obj[1024]; const char *oldv, *newv; int removed, added; } change;

static int cmp_change(const void *a, const void *b)
{
	const change *x = a, *y = b;
	if (x->kind != y->kind)
		return x->kind < y->kind ? -1 : 1;
	return strcmp(x->obj, y->obj);
}

const char *kp_input_kind_name(kp_input_kind k)
{
	static const char *n[] = {"setting", "instance", "light", "volume"};
	return (unsigned)k < 4 ? n[k] : "input";
}

const char *kp_change_kind_name(kp_change_kind k)
{
	static const char *n[] = {"changed", "added", "removed"};
	return (unsigned)k < 3 ? n[k] : "changed";
}

void kp_explain_free(kp_explain *e)
{
	for (size_t i = 0; i < e->n; i++) {
		kp_explain_change *c = &e->v[i];
		free(c->object);
		free(c->file);
		free(c->via);
		free(c->old_value);
		free(c->new_value);
	}
	free(e->v);
	memset(e, 0, sizeof *e);
}

static char *dup_n(const char *s, size_t n, bool *oom)
{
	char *d = kf_malloc(n + 1);
	if (!d) {
		*oom = true;
		return NULL;
	}
	memcpy(d, s, n);
	d[n] = 0;
	return d;
}

/* The last occurrence of needle in s, or NULL. */
static const char *last_of(const char *s, const char *needle)
{
	const char *r = NULL;
	for (const char *p = s; (p = strstr(p, needle)) != NULL; p++)
		r = p;
	return r;
}

/* Fills c's object and file (and via) from a record line's object text (object_of): for an
 * instance "<file>#<mesh> via <chain>", for a light "<name> in <file>". */
static void split_object(kp_explain_change *c, char kind, const char *obj, bool *oom)
{
	if (kind == 'I') {
		const char *via = last_of(obj, " via ");
		size_t ol = via ? (size_t)(via - obj) : strlen(obj);
		c->object = dup_n(obj, ol, oom);
		const char *hash = memchr(obj, '#', ol);
		c->file = dup_n(obj, hash ? (size_t)(hash - obj) : ol, oom);
		if (via)
			c->via = dup_n(via + 5, strlen(via + 5), oom);
	} else if (kind == 'L') {
		const char *in = last_of(obj, " in ");
		c->object = dup_n(obj, in ? (size_t)(in - obj) : strlen(obj), oom);
		if (in)
			c->file = dup_n(in + 4, strlen(in + 4), oom);
	} else
		c->object = dup_n(obj, strlen(obj), oom);
}

int kp_explain_compute(const char *old_rec, const char *new_rec, kp_explain *out)
{
	memset(out, 0, sizeof *out);
	if (!old_rec)
		return 0;
	out->previous = true;
	char *a = kf_strdup(old_rec), *b = a ? kf_strdup(new_rec) : NULL;
	char **la = NULL, **lb = NULL;
	size_t na = b ? split_sorted(a, &la) : 0, nb = la ? split_sorted(b, &lb) : 0;
	/* lines only in one side, by a merge of the sorted sets */
	change *ch = la && lb ? kf_calloc(na + nb + 1, sizeof *ch) : NULL;
	/* at most one output change per input line, two per object (changed and added, say) */
	kp_explain_change *v = ch ? kf_calloc(2 * (na + nb) + 1, sizeof *v) : NULL;
	bool oom = v == NULL;
	size_t nc = 0, i = 0, j = 0, nv = 0;
	while (!oom && (i < na || j < nb)) {
		int c = i == na ? 1 : j == nb ? -1 : strcmp(la[i], lb[j]);
		if (c == 0) {
			i++, j++;
			continue;
		}
		const char *line = c < 0 ? la[i++] : lb[j++];
		change *x = &ch[nc++];
		x->kind = line[0];
		object_of(line, x->obj, sizeof x->obj);
		if (c < 0) {
			x->removed = 1;
			x->oldv = value_of(line);
		} else {
			x->added = 1;
			x->newv = value_of(line);
		}
	}
	if (!oom)
		qsort(ch, nc, sizeof *ch, cmp_change);
	for (size_t s = 0; !oom && s < nc;) {
		size_t e = s;
		uint32_t rem = 0, add = 0;
		const char *oldv = NULL, *newv = NULL;
		while (e < nc && ch[e].kind == ch[s].kind && strcmp(ch[e].obj, ch[s].obj) == 0) {
			rem += (uint32_t)ch[e].removed;
			add += (uint32_t)ch[e].added;
			if (ch[e].oldv)
				oldv = ch[e].oldv;
			if (ch[e].newv)
				newv = ch[e].newv;
			e++;
		}
		char kind = ch[s].kind;
		kp_input_kind ik = kind == 'S' ? KP_INPUT_SETTING : kind == 'I' ? KP_INPUT_INSTANCE :
			kind == 'L' ? KP_INPUT_LIGHT : KP_INPUT_VOLUME;
		if (kind == 'S' || kind == 'D') {
			kp_explain_change *c = &v[nv++];
			c->input = ik;
			c->change = rem && add ? KP_CHANGE_CHANGED : add ? KP_CHANGE_ADDED : KP_CHANGE_REMOVED;
			c->count = 1;
			split_object(c, kind, ch[s].obj, &oom);
			/* S: "<field> <value>": value_of gives the value; D: "<id> <key>": the key */
			if (oldv && rem)
				c->old_value = dup_n(oldv, strlen(oldv), &oom);
			if (newv && add)
				c->new_value = dup_n(newv, strlen(newv), &oom);
		} else {
			uint32_t k = rem < add ? rem : add;
			uint32_t counts[3] = {k, add - k, rem - k};
			for (int w = 0; w < 3; w++) {
				if (!counts[w])
					continue;
				kp_explain_change *c = &v[nv++];
				c->input = ik;
				c->change = (kp_change_kind)w;
				c->count = counts[w];
				split_object(c, kind, ch[s].obj, &oom);
			}
		}
		s = e;
	}
	free(ch);
	free(la);
	free(lb);
	free(a);
	free(b);
	out->v = v;
	out->n = nv;
	if (oom) {
		kp_explain_free(out);
		return -1;
	}
	return 0;
}

char *kp_explain_text(const kp_explain *e)
{
	sbuf out = {0};
	sb_printf(&out, "%s", "");
	if (!e->previous) {
		sb_printf(&out, "  no previous build of this volume\n");
		return sb_done(&out);
	}
	for (size_t i = 0; i < e->n; i++) {
		const kp_explain_change *c = &e->v[i];
		const char *ch = kp_change_kind_name(c->change);
		switch (c->input) {
		case KP_INPUT_SETTING:
			if (c->change == KP_CHANGE_CHANGED)
				sb_printf(&out, "  setting %s: %s -> %s\n", c->object, c->old_value, c->new_value);
			else
				sb_printf(&out, "  setting %s %s\n", c->object, ch);
			break;
		case KP_INPUT_VOLUME:
			sb_printf(&out, "  higher-priority volume %s %s\n", c->object, ch);
			break;
		case KP_INPUT_INSTANCE:
		case KP_INPUT_LIGHT: {
			bool inst = c->input == KP_INPUT_INSTANCE;
			sb_printf(&out, "  %s %s: %s", inst ? "instance" : "light", ch, c->object);
			if (inst && c->via)
				sb_printf(&out, " via %s", c->via);
			else if (!inst && c->file)
				sb_printf(&out, " in %s", c->file);
			if (c->count > 1)
				sb_printf(&out, " (%u %s)", c->count, inst ? "instances" : "lights");
			sb_printf(&out, "\n");
			break;
		}
		}
	}
	return sb_done(&out);
}

char *kp_explain_diff(const char *old_rec, const char *new_rec)
{
	kp_explain e;
	if (kp_explain_compute(old_rec, new_rec, &e) != 0)
		return NULL;
	char *t = kp_explain_text(&e);
	kp_explain_free(&e);
	return t;
}
