/* explain.c - input records and their diff. */
#include "pipeline/build/explain.h"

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

char *kp_explain_diff(const char *old_rec, const char *new_rec)
{
	sbuf out = {0};
	sb_printf(&out, "%s", "");
	if (!old_rec) {
		sb_printf(&out, "  no previous build of this volume\n");
		return sb_done(&out);
	}
	char *a = out.oom ? NULL : kf_strdup(old_rec), *b = a ? kf_strdup(new_rec) : NULL;
	char **la = NULL, **lb = NULL;
	size_t na = b ? split_sorted(a, &la) : 0, nb = la ? split_sorted(b, &lb) : 0;
	/* lines only in one side, by a merge of the sorted sets */
	change *ch = la && lb ? kf_calloc(na + nb + 1, sizeof *ch) : NULL;
	if (!ch) {
		free(la);
		free(lb);
		free(a);
		free(b);
		free(out.s);
		return NULL;
	}
	size_t nc = 0, i = 0, j = 0;
	while (i < na || j < nb) {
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
	qsort(ch, nc, sizeof *ch, cmp_change);
	static const char *noun[128] = {['S'] = "setting", ['I'] = "instance", ['L'] = "light",
		['D'] = "higher-priority volume"};
	for (size_t s = 0; s < nc;) {
		size_t e = s;
		int rem = 0, add = 0;
		const char *oldv = NULL, *newv = NULL;
		while (e < nc && ch[e].kind == ch[s].kind && strcmp(ch[e].obj, ch[s].obj) == 0) {
			rem += ch[e].removed;
			add += ch[e].added;
			if (ch[e].oldv)
				oldv = ch[e].oldv;
			if (ch[e].newv)
				newv = ch[e].newv;
			e++;
		}
		const char *nm = noun[(unsigned char)ch[s].kind] ? noun[(unsigned char)ch[s].kind] : "input";
		if (ch[s].kind == 'S' && rem && add)
			sb_printf(&out, "  %s %s: %s -> %s\n", nm, ch[s].obj, oldv, newv);
		else if (ch[s].kind == 'S')
			sb_printf(&out, "  %s %s %s\n", nm, ch[s].obj, add ? "added" : "removed");
		else if (ch[s].kind == 'D')
			sb_printf(&out, "  %s %s %s\n", nm, ch[s].obj, rem && add ? "changed" : add ? "added" : "removed");
		else {
			int k = rem < add ? rem : add;
			if (k)
				sb_printf(&out, "  %s changed: %s (%d)\n", nm, ch[s].obj, k);
			if (add > k)
				sb_printf(&out, "  %s added: %s (%d)\n", nm, ch[s].obj, add - k);
			if (rem > k)
				sb_printf(&out, "  %s removed: %s (%d)\n", nm, ch[s].obj, rem - k);
		}
		s = e;
	}
	free(ch);
	free(la);
	free(lb);
	free(a);
	free(b);
	return sb_done(&out);
}
