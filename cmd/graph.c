/* graph.c - `kiln graph` and `kiln query`: the dependency graph of files and volumes.
 * The JSON schema is documented in docs/graph.md; CI dependency-graph tests consume it. */
#include <jansson.h>
#include <limits.h>
#include <stdlib.h>
#include <string.h>

#include "cmd/cmd.h"
#include "formats/alloc.h"
#include "formats/json.h"
#include "pipeline/world/deps.h"

static const char graph_help[] =
	"usage: kiln graph [--format json|dot] [--root DIR] [--allow-outside-root] [--max-instances N]\n"
	"                  WAD...\n"
	"\n"
	"Prints the dependency graph of manifests, scene files, prefabs, skies and GI volumes to\n"
	"stdout: files with their kinds and content hashes, the edges between files (layer,\n"
	"refnode, stacked, sky), and for each volume the files and higher-priority volumes it\n"
	"depends on. JSON (default) follows docs/graph.md; dot is for Graphviz.\n";

static const char query_help[] =
	"usage: kiln query deps TARGET [--root DIR] WAD...\n"
	"       kiln query rdeps FILE [--root DIR] WAD...\n"
	"\n"
	"deps:  prints what TARGET depends on, one per line: for a wad name, the files it reaches\n"
	"       and its volumes; for a volume (wad/volume), the files whose content reaches it and\n"
	"       the higher-priority volumes it blends with (prefixed 'volume ').\n"
	"rdeps: prints the wads and volumes a change to FILE can affect ('wad NAME' and\n"
	"       'volume WAD/NAME' lines). FILE is a manifest, scene or sky of the world, or a\n"
	"       buffer or image a scene reads (its scene's answer), as a path relative to the\n"
	"       current directory or, when no such file is of the world, to the project root.\n"
	"WAD... are the manifests to load (the world to answer about).\n";

static const char *file_kind_name(kp_file_kind k)
{
	static const char *n[KP_FILE_KIND_COUNT] = {"manifest", "scene", "sky"};
	return n[k];
}

static const char *edge_kind_name(kp_edge_kind k)
{
	static const char *n[KP_EDGE_KIND_COUNT] = {"layer", "refnode", "stacked", "sky"};
	return n[k];
}

typedef struct graph_data {
	kp_world w;
	kp_index ix;
	kp_volume_deps *deps;
} graph_data;

static void free_graph(graph_data *g);

static int load_graph(kc_world_args *wa, graph_data *g)
{
	int rc = kc_load_world(wa, &g->w);
	if (rc)
		return rc;
	kf_error err = {0};
	if (kp_index_build(&g->w, &g->ix, &err) != 0) {
		kp_world_free(&g->w);
		return kc_report(&err);
	}
	g->deps = kf_calloc(g->w.volume_count + 1, sizeof *g->deps);
	if (!g->deps) {
		free_graph(g);
		return kc_nomem("volume dependencies");
	}
	for (uint32_t v = 0; v < g->w.volume_count; v++)
		if (kp_volume_deps_compute(&g->w, &g->ix, v, &g->deps[v], &err) != 0) {
			free_graph(g);
			return kc_report(&err);
		}
	return 0;
}

static void free_graph(graph_data *g)
{
	for (uint32_t v = 0; g->deps && v < g->w.volume_count; v++)
		kp_volume_deps_free(&g->deps[v]);
	free(g->deps);
	kp_index_free(&g->ix);
	kp_world_free(&g->w);
}

static json_t *json_box(const kf_mat4 *m)
{
	json_t *a = json_array();
	for (int i = 0; i < 16; i++)
		json_array_append_new(a, json_real(m->m[i]));
	return a;
}

/* Prints the graph as JSON; KC_EXIT_OK, or KC_EXIT_NOMEM (reported, nothing printed). */
static int print_json(const graph_data *g)
{
	const kp_world *w = &g->w;
	/* a failed jansson allocation leaves a value out without a word, so whether any failed
	 * is asked once the text is made, before anything is printed */
	kf_json_init_alloc();
	kf_json_alloc_reset();
	json_t *root = json_object();
	json_object_set_new(root, "schema", json_string("kiln.graph"));
	json_object_set_new(root, "version", json_integer(1));
	json_object_set_new(root, "root", json_string(w->root));
	json_t *files = json_array();
	for (uint32_t i = 0; i < w->file_count; i++) {
		char hex[65];
		kp_hash_hex(&w->files[i].hash, hex);
		json_t *f = json_object();
		json_object_set_new(f, "id", json_integer(i));
		json_object_set_new(f, "path", json_string(w->files[i].path));
		json_object_set_new(f, "kind", json_string(file_kind_name(w->files[i].kind)));
		json_object_set_new(f, "sha256", json_string(hex));
		json_array_append_new(files, f);
	}
	json_object_set_new(root, "files", files);
	json_t *edges = json_array();
	for (uint32_t i = 0; i < w->edge_count; i++) {
		json_t *e = json_object();
		json_object_set_new(e, "from", json_integer(w->edges[i].from));
		json_object_set_new(e, "to", json_integer(w->edges[i].to));
		json_object_set_new(e, "kind", json_string(edge_kind_name(w->edges[i].kind)));
		json_array_append_new(edges, e);
	}
	json_object_set_new(root, "edges", edges);
	json_t *wads = json_array();
	for (uint32_t i = 0; i < w->wad_count; i++) {
		json_t *o = json_object();
		json_object_set_new(o, "name", json_string(w->wads[i].name));
		json_object_set_new(o, "file", json_integer(w->wads[i].file));
		json_object_set_new(o, "parent", w->wads[i].parent >= 0 ?
			json_string(w->wads[w->wads[i].parent].name) : json_null());
		json_object_set_new(o, "sky", w->wads[i].sky_file >= 0 ? json_integer(w->wads[i].sky_file) : json_null());
		json_array_append_new(wads, o);
	}
	json_object_set_new(root, "wads", wads);
	json_t *vols = json_array();
	for (uint32_t v = 0; v < w->volume_count; v++) {
		const kp_volume *vol = &w->volumes[v];
		char id[1200];
		kc_volume_id(w, v, id, sizeof id);
		json_t *o = json_object();
		json_object_set_new(o, "id", json_string(id));
		json_object_set_new(o, "wad", json_string(w->wads[vol->wad].name));
		json_object_set_new(o, "name", json_string(vol->name));
		json_object_set_new(o, "file", json_integer(vol->file));
		json_object_set_new(o, "priority", json_integer(vol->def.priority));
		json_object_set_new(o, "transform", json_box(&vol->def.transform));
		kf_aabb r = kp_volume_region(vol);
		json_object_set_new(o, "region", json_pack("{s:[f,f,f],s:[f,f,f]}", "min", r.lo.x, r.lo.y, r.lo.z,
			"max", r.hi.x, r.hi.y, r.hi.z));
		json_object_set_new(o, "instances", json_integer((json_int_t)g->deps[v].instance_count));
		json_object_set_new(o, "lights", json_integer((json_int_t)g->deps[v].light_count));
		json_t *df = json_array();
		for (uint32_t k = 0; k < g->deps[v].file_count; k++)
			json_array_append_new(df, json_integer(g->deps[v].files[k]));
		json_object_set_new(o, "depends_on_files", df);
		json_t *dv = json_array();
		for (uint32_t k = 0; k < g->deps[v].volume_count; k++) {
			char did[1200];
			kc_volume_id(w, g->deps[v].volumes[k], did, sizeof did);
			json_array_append_new(dv, json_string(did));
		}
		json_object_set_new(o, "depends_on_volumes", dv);
		json_array_append_new(vols, o);
	}
	json_object_set_new(root, "volumes", vols);
	char *text = json_dumps(root, JSON_INDENT(2) | JSON_PRESERVE_ORDER);
	json_decref(root);
	if (!text || kf_json_alloc_failed()) {
		free(text);
		return kc_nomem("graph JSON");
	}
	fputs(text, stdout);
	fputc('\n', stdout);
	free(text);
	return KC_EXIT_OK;
}

static void dot_str(const char *s)
{
	putchar('"');
	for (; *s; s++) {
		if (*s == '"' || *s == '\\')
			putchar('\\');
		putchar(*s);
	}
	putchar('"');
}

static void print_dot(const graph_data *g)
{
	const kp_world *w = &g->w;
	printf("digraph kiln {\n  rankdir=LR;\n");
	for (uint32_t i = 0; i < w->file_count; i++) {
		printf("  f%u [label=", i);
		dot_str(w->files[i].path);
		printf(", shape=%s];\n", w->files[i].kind == KP_FILE_MANIFEST ? "folder" :
			w->files[i].kind == KP_FILE_SCENE ? "box" : "ellipse");
	}
	for (uint32_t i = 0; i < w->edge_count; i++)
		printf("  f%u -> f%u [label=\"%s\"];\n", w->edges[i].from, w->edges[i].to,
			edge_kind_name(w->edges[i].kind));
	for (uint32_t v = 0; v < w->volume_count; v++) {
		char id[1200];
		kc_volume_id(w, v, id, sizeof id);
		printf("  v%u [label=", v);
		dot_str(id);
		printf(", shape=box3d, style=filled, fillcolor=lightyellow];\n");
		for (uint32_t k = 0; k < g->deps[v].file_count; k++)
			printf("  f%u -> v%u [style=dashed];\n", g->deps[v].files[k], v);
		for (uint32_t k = 0; k < g->deps[v].volume_count; k++)
			printf("  v%u -> v%u [label=\"blend\"];\n", g->deps[v].volumes[k], v);
	}
	printf("}\n");
}

static int graph_option(void *user, int argc, char **argv, int i)
{
	const char **format = user;
	if (strcmp(argv[i], "--format") == 0 && i + 1 < argc) {
		*format = argv[i + 1];
		return 2;
	}
	if (strncmp(argv[i], "--format=", 9) == 0) {
		*format = argv[i] + 9;
		return 1;
	}
	return 0;
}

int kc_cmd_graph(int argc, char **argv)
{
	kc_world_args wa;
	const char *format = "json";
	int rc = kc_parse_world_args(argc, argv, 1, "graph", graph_help, &wa, graph_option, &format);
	if (rc == 0 && strcmp(format, "json") && strcmp(format, "dot")) {
		fprintf(stderr, "kiln graph: --format must be json or dot, not '%s'\n", format);
		rc = KC_EXIT_USAGE;
	}
	if (rc) {
		free(wa.wads);
		return rc < 0 ? KC_EXIT_OK : rc;
	}
	graph_data g;
	rc = load_graph(&wa, &g);
	free(wa.wads);
	if (rc)
		return rc;
	rc = KC_EXIT_OK;
	if (strcmp(format, "json") == 0)
		rc = print_json(&g);
	else
		print_dot(&g);
	free_graph(&g);
	return rc;
}

/* Marks in of[] the scene files that read path (a buffer or image: kf_scene.files), path
 * taken relative to the current directory, then to the project root; how many. */
static uint32_t side_file_scenes(const kp_world *w, const char *path, bool *of)
{
	char real[PATH_MAX], joined[PATH_MAX * 2];
	bool ok = realpath(path, real) != NULL;
	if (!ok && path[0] != '/') {
		snprintf(joined, sizeof joined, "%s/%s", w->root, path);
		ok = realpath(joined, real) != NULL;
	}
	uint32_t n = 0;
	for (uint32_t i = 0; ok && i < w->file_count; i++) {
		const kf_scene *sc = w->files[i].scene;
		for (uint32_t k = 0; sc && k < sc->file_count; k++)
			if (strcmp(sc->files[k], real) == 0) {
				of[i] = true;
				n++;
				break;
			}
	}
	return n;
}

int kc_cmd_query(int argc, char **argv)
{
	if (argc >= 2 && kc_is_help(argv[1])) {
		fputs(query_help, stdout);
		return KC_EXIT_OK;
	}
	if (argc < 3 || (strcmp(argv[1], "deps") && strcmp(argv[1], "rdeps"))) {
		fputs(query_help, stderr);
		return KC_EXIT_USAGE;
	}
	bool rdeps = strcmp(argv[1], "rdeps") == 0;
	const char *target = argv[2];
	kc_world_args wa;
	int rc = kc_parse_world_args(argc, argv, 3, "query", query_help, &wa, NULL, NULL);
	if (rc) {
		free(wa.wads);
		return rc < 0 ? KC_EXIT_OK : rc;
	}
	graph_data g;
	rc = load_graph(&wa, &g);
	free(wa.wads);
	if (rc)
		return rc;
	const kp_world *w = &g.w;
	rc = KC_EXIT_OK;
	if (!rdeps) {
		int32_t wad = -1, vol = -1;
		for (uint32_t i = 0; i < w->wad_count; i++)
			if (strcmp(w->wads[i].name, target) == 0)
				wad = (int32_t)i;
		for (uint32_t v = 0; v < w->volume_count && wad < 0; v++) {
			char id[1200];
			kc_volume_id(w, v, id, sizeof id);
			if (strcmp(id, target) == 0)
				vol = (int32_t)v;
		}
		if (wad >= 0) {
			uint32_t *files;
			uint32_t n = kp_files_reachable(w, w->wads[wad].file, &files);
			if (n == UINT32_MAX) {
				free_graph(&g);
				return kc_nomem("the files a wad reaches");
			}
			bool sky_listed = w->wads[wad].sky_file < 0;
			for (uint32_t k = 0; k < n; k++) {
				printf("file %s\n", w->files[files[k]].path);
				sky_listed |= (int32_t)files[k] == w->wads[wad].sky_file;
			}
			if (!sky_listed) /* a parent's sky, inherited: its sky.json is made from it */
				printf("file %s\n", w->files[w->wads[wad].sky_file].path);
			free(files);
			for (uint32_t v = 0; v < w->volume_count; v++)
				if (w->volumes[v].wad == (uint16_t)wad) {
					char id[1200];
					kc_volume_id(w, v, id, sizeof id);
					printf("volume %s\n", id);
				}
		} else if (vol >= 0) {
			for (uint32_t k = 0; k < g.deps[vol].file_count; k++)
				printf("file %s\n", w->files[g.deps[vol].files[k]].path);
			for (uint32_t k = 0; k < g.deps[vol].volume_count; k++) {
				char id[1200];
				kc_volume_id(w, g.deps[vol].volumes[k], id, sizeof id);
				printf("volume %s\n", id);
			}
		} else {
			fprintf(stderr, "kiln query: no wad or volume named '%s' (volumes are named wad/volume)\n", target);
			rc = KC_EXIT_USAGE;
		}
	} else {
		/* a manifest, scene or sky; else a buffer or image a scene reads, whose edits are its
		 * scene's: the scenes that read it stand for it */
		bool *of = kf_calloc(w->file_count + 1, sizeof *of);
		if (!of) {
			free_graph(&g);
			return kc_nomem("the files of the world");
		}
		int32_t f = kp_world_find_file(w, target);
		uint32_t found = 0;
		if (f >= 0)
			of[f] = true, found = 1;
		else
			found = side_file_scenes(w, target, of);
		if (!found) {
			fprintf(stderr, "kiln query: '%s' is not a file of this world (a manifest, scene, sky, "
				"or a buffer or image a scene reads), relative to the current directory or to the "
				"project root %s\n", target, w->root);
			rc = KC_EXIT_USAGE;
		} else {
			for (uint32_t i = 0; i < w->wad_count; i++) {
				uint32_t *files;
				uint32_t n = kp_files_reachable(w, w->wads[i].file, &files);
				if (n == UINT32_MAX) {
					free_graph(&g);
					return kc_nomem("the files a wad reaches");
				}
				/* its files, and the sky it bakes sky.json from (a stacked wad's may be its
				 * parent's, which it does not reach) */
				bool hit = w->wads[i].sky_file >= 0 && of[w->wads[i].sky_file];
				for (uint32_t k = 0; k < n && !hit; k++)
					hit = of[files[k]];
				if (hit)
					printf("wad %s\n", w->wads[i].name);
				free(files);
			}
			/* volumes whose inputs hold the file, then (offline blending) every lower-priority
			 * volume that depends on an affected one, until nothing changes */
			bool *hit = kf_calloc(w->volume_count + 1, sizeof *hit);
			if (!hit) {
				free_graph(&g);
				return kc_nomem("the volumes a file affects");
			}
			for (uint32_t v = 0; v < w->volume_count; v++)
				for (uint32_t k = 0; k < g.deps[v].file_count; k++)
					if (of[g.deps[v].files[k]])
						hit[v] = true;
			for (bool grew = true; grew;) {
				grew = false;
				for (uint32_t v = 0; v < w->volume_count; v++)
					for (uint32_t k = 0; k < g.deps[v].volume_count && !hit[v]; k++)
						if (hit[g.deps[v].volumes[k]])
							hit[v] = grew = true;
			}
			for (uint32_t v = 0; v < w->volume_count; v++)
				if (hit[v]) {
					char id[1200];
					kc_volume_id(w, v, id, sizeof id);
					printf("volume %s\n", id);
				}
			free(hit);
		}
		free(of);
	}
	free_graph(&g);
	return rc;
}
