/* test_key.c - the volume key's settings table (pipeline/build/key.h kp_volume_key_fields) against
 * the key and --explain, both as the build's plan makes them (pipeline/build/plan.h): for every field the table holds, changing that one input changes the
 * key and the explanation names the field ("setting rays: 512 -> 513"); a field the test does
 * not know how to change fails the test, so a new field comes with its check. Also: the key
 * does not move when nothing does, the backend is in it, and the fields of variable
 * resolution are there only for variable-resolution volumes. */
#include <math.h>

#include "pipeline/bake/gather.h"
#include "pipeline/build/explain.h"
#include "pipeline/build/key.h"
#include "pipeline/build/plan.h"
#include "pipeline/volume/volbake.h"
#include "pipeline/volume/varres.h"
#include "pipeline/world/world.h"
#include "sample_world.h"
#include "test.h"

typedef struct probe {
	const kp_world *w;
	const kp_index *ix;
	uint32_t v;
} probe;

/* v's key and record as a build plans them (pipeline/build/plan.h) */
static void key_and_record(const probe *p, const char *backend, kp_hash *key, char **rec)
{
	kp_plan plan;
	kp_plan_options po = {.backend = backend};
	kf_error err = {0};
	REQUIRE(kp_plan_make(p->w, &po, &plan, &err) == 0);
	*key = plan.t[p->v].key;
	*rec = kp_plan_record(&plan, p->v);
	kp_plan_free(&plan);
}

static uint32_t fields_of(const kp_world *w, uint32_t v, kp_key_field *f)
{
	kp_bake_options bo = kp_volume_bake_options(&w->volumes[v]);
	return kp_volume_key_fields(w, v, "cpu", &bo, f);
}

/* Changes (dir +1) or restores (dir -1) the input behind field name of volume v; false if
 * the test does not know the field. */
static bool poke(kp_world *w, uint32_t v, const char *name, int dir, const char **backend)
{
	kp_volume *vol = &w->volumes[v];
	static char *saved;
	if (strcmp(name, "backend") == 0) {
		*backend = dir > 0 ? "vulkan" : "cpu";
	} else if (strcmp(name, "wad") == 0 || strcmp(name, "name") == 0) {
		char **s = strcmp(name, "wad") == 0 ? &w->wads[vol->wad].name : &vol->name;
		static char other[] = "renamed";
		if (dir > 0) {
			saved = *s;
			*s = other;
		} else {
			*s = saved;
		}
	} else if (strcmp(name, "transform") == 0) {
		vol->def.transform.m[13] += dir * 0.25;
	} else if (strcmp(name, "priority") == 0) {
		vol->def.priority += dir;
	} else if (strcmp(name, "voxel_size") == 0) {
		vol->def.voxel_size *= dir > 0 ? 1.5 : 1 / 1.5;
	} else if (strcmp(name, "memory_budget") == 0) {
		vol->def.memory_budget += (uint64_t)(int64_t)dir * 4096;
	} else if (strcmp(name, "variable_resolution") == 0) {
		vol->def.variable_resolution = !vol->def.variable_resolution;
	} else if (strcmp(name, "indirection_cell") == 0) {
		vol->def.indirection_cell += dir * 1.0;
	} else if (strcmp(name, "max_block") == 0) {
		vol->def.max_block = vol->def.max_block == 9 ? 5 : 9;
	} else if (strcmp(name, "compression") == 0) {
		vol->def.compression = !vol->def.compression;
	} else if (strcmp(name, "band0_full_float") == 0) {
		vol->def.band0_full_float = !vol->def.band0_full_float;
	} else if (strcmp(name, "rays") == 0) {
		vol->bake.rays += (uint32_t)dir;
	} else if (strcmp(name, "final_gather_rays") == 0) {
		/* 0 means 2 x rays: set it explicitly to another count and back */
		static uint32_t was;
		if (dir > 0) {
			was = vol->bake.final_gather_rays;
			vol->bake.final_gather_rays = (was ? was : 2 * vol->bake.rays) + 64;
		} else {
			vol->bake.final_gather_rays = was;
		}
	} else if (strcmp(name, "surfel_spacing") == 0) {
		vol->bake.surfel_spacing *= dir > 0 ? 0.5 : 2.0;
	} else if (strcmp(name, "margin") == 0) {
		vol->bake.margin += dir * 0.5;
	} else if (strcmp(name, "bounces") == 0) {
		vol->bake.bounces += (uint32_t)dir;
	} else if (strcmp(name, "seed") == 0) {
		vol->bake.seed += (uint64_t)(int64_t)dir;
	} else if (strcmp(name, "light_cutoff_lux") == 0) {
		vol->bake.light_cutoff_lux *= dir > 0 ? 2.0 : 0.5;
	} else {
		return false;
	}
	return true;
}

/* Fields that are kiln's own constants, not inputs: present with their value. */
static bool constant_field(const kp_key_field *f)
{
	if (strcmp(f->name, "baker") == 0)
		return strcmp(f->text, KP_BAKER_VERSION) == 0;
	if (strcmp(f->name, "varres_layout") == 0)
		return strcmp(f->text, KP_VARRES_LAYOUT_VERSION) == 0;
	return false;
}

/* every input poke() changes: each must be in the table (where it applies), so dropping one
 * from the key fails here */
static const char *const known[] = {"backend", "wad", "name", "transform", "priority", "voxel_size",
	"memory_budget", "variable_resolution", "indirection_cell", "max_block", "compression",
	"band0_full_float", "rays", "final_gather_rays", "surfel_spacing", "margin", "bounces", "seed",
	"light_cutoff_lux", "baker", "varres_layout"};

static bool has_field(const kp_key_field *f, uint32_t n, const char *name)
{
	for (uint32_t i = 0; i < n; i++)
		if (strcmp(f[i].name, name) == 0)
			return true;
	return false;
}

int main(void)
{
	kp_world w;
	kp_index ix;
	REQUIRE(kp_load_sample_world("test_key", getenv("KILN_SOURCE_DIR"), &w, &ix) == 0);
	uint32_t checked = 0, varres_seen = 0, uniform_seen = 0;
	for (uint32_t v = 0; v < w.volume_count; v++) {
		probe p = {&w, &ix, v};
		kp_key_field f[KP_KEY_FIELD_MAX];
		uint32_t nf = fields_of(&w, v, f);
		CHECK(nf > 10 && nf < KP_KEY_FIELD_MAX);
		bool vr = w.volumes[v].def.variable_resolution;
		varres_seen += vr;
		uniform_seen += !vr;
		CHECKF(has_field(f, nf, "indirection_cell") == vr && has_field(f, nf, "max_block") == vr &&
			has_field(f, nf, "varres_layout") == vr, "%s: variable resolution's fields", w.volumes[v].name);
		for (size_t i = 0; i < sizeof known / sizeof *known; i++) {
			bool varres_only = strcmp(known[i], "indirection_cell") == 0 ||
				strcmp(known[i], "max_block") == 0 || strcmp(known[i], "varres_layout") == 0;
			if (vr || !varres_only)
				CHECKF(has_field(f, nf, known[i]), "%s: the key lacks %s", w.volumes[v].name, known[i]);
		}
		for (uint32_t i = 0; i < nf; i++)
			for (uint32_t k = i + 1; k < nf; k++)
				CHECKF(strcmp(f[i].name, f[k].name) != 0, "field %s twice", f[i].name);

		kp_hash k0, k1;
		char *r0, *r1;
		key_and_record(&p, "cpu", &k0, &r0);
		/* the same inputs, the same key and record */
		key_and_record(&p, "cpu", &k1, &r1);
		CHECK(memcmp(k0.b, k1.b, 32) == 0 && strcmp(r0, r1) == 0);
		free(r1);
		/* every S line of the record is a field of the table, with its text */
		for (uint32_t i = 0; i < nf; i++) {
			char line[KP_KEY_TEXT_MAX + 64];
			snprintf(line, sizeof line, "S %s %s\n", f[i].name, f[i].text);
			CHECKF(strstr(r0, line) != NULL, "record lacks \"%.*s\"", (int)strlen(line) - 1, line);
		}
		uint32_t s_lines = 0;
		for (const char *q = r0; q && *q; q = strchr(q, '\n') ? strchr(q, '\n') + 1 : NULL)
			s_lines += q[0] == 'S' && q[1] == ' ';
		CHECKF(s_lines == nf, "%u S lines for %u fields", s_lines, nf);

		for (uint32_t i = 0; i < nf; i++) {
			if (constant_field(&f[i]))
				continue;
			const char *backend = "cpu";
			char name[64];
			snprintf(name, sizeof name, "%s", f[i].name);
			if (!poke(&w, v, name, +1, &backend)) {
				CHECKF(false, "field %s: the test cannot change it; add it to poke()", name);
				continue;
			}
			key_and_record(&p, backend, &k1, &r1);
			CHECKF(memcmp(k0.b, k1.b, 32) != 0, "%s: changing %s keeps the key", w.volumes[v].name, name);
			char *why = kp_explain_diff(r0, r1);
			char want[96];
			snprintf(want, sizeof want, "setting %s:", name);
			CHECKF(strstr(why, want) != NULL, "%s: changing %s explained as:\n%s", w.volumes[v].name, name, why);
			free(why);
			free(r1);
			poke(&w, v, name, -1, &backend);
			/* restored: the key is back */
			key_and_record(&p, "cpu", &k1, &r1);
			CHECKF(memcmp(k0.b, k1.b, 32) == 0, "%s: %s not restored", w.volumes[v].name, name);
			free(r1);
			checked++;
		}
		/* -0 and +0 bake the same and key the same */
		{
			kp_volume *vol = &w.volumes[v];
			double m0 = vol->bake.margin, t13 = vol->def.transform.m[13];
			kp_hash a, b;
			char *ra, *rb;
			vol->bake.margin = 0.0;
			vol->def.transform.m[13] = 0.0;
			key_and_record(&p, "cpu", &a, &ra);
			vol->bake.margin = -0.0;
			vol->def.transform.m[13] = -0.0;
			key_and_record(&p, "cpu", &b, &rb);
			CHECKF(memcmp(a.b, b.b, 32) == 0 && strcmp(ra, rb) == 0, "%s: -0 keys apart from +0", vol->name);
			free(ra);
			free(rb);
			vol->bake.margin = m0;
			vol->def.transform.m[13] = t13;
		}
		/* target_error is in the key only when set (keys without it stay as they were), and
		 * then by its value */
		{
			kp_volume *vol = &w.volumes[v];
			CHECK(!has_field(f, nf, "target_error"));
			vol->bake.target_error = 0.25;
			kp_hash a, b;
			char *ra, *rb;
			key_and_record(&p, "cpu", &a, &ra);
			uint32_t n2 = fields_of(&w, v, f);
			CHECK(has_field(f, n2, "target_error") && strstr(ra, "S target_error 0.25\n") != NULL);
			vol->bake.target_error = 0.125;
			key_and_record(&p, "cpu", &b, &rb);
			CHECKF(memcmp(k0.b, a.b, 32) != 0 && memcmp(a.b, b.b, 32) != 0, "%s: target_error not keyed",
				vol->name);
			char *why = kp_explain_diff(ra, rb);
			CHECKF(why && strstr(why, "setting target_error: 0.25 -> 0.125") != NULL, "explained as:\n%s", why);
			free(why);
			free(ra);
			free(rb);
			vol->bake.target_error = 0;
			key_and_record(&p, "cpu", &b, &rb);
			CHECK(memcmp(k0.b, b.b, 32) == 0);
			free(rb);
			nf = fields_of(&w, v, f);
		}
		/* fog: in the key only with fog (keys without stay as they were); each of the wad's fog
		 * values and a reaching box's place and values change it; a box out of reach does not */
		{
			kp_volume *vol = &w.volumes[v];
			kp_wad *wd = &w.wads[vol->wad];
			CHECK(!has_field(f, nf, "fog") && !wd->has_fog && w.fog_box_count == 0);
			kp_hash a, b;
			char *ra, *rb;
			wd->has_fog = true;
			wd->fog = (kf_fog){0.05, {0.9, 0.8, 0.7}, 4, 1};
			key_and_record(&p, "cpu", &a, &ra);
			CHECKF(memcmp(k0.b, a.b, 32) != 0 && strstr(ra, "S fog wad + 0 ") != NULL, "%s: fog not keyed",
				vol->name);
			double *vals[] = {&wd->fog.density, &wd->fog.albedo[0], &wd->fog.albedo[1], &wd->fog.albedo[2],
				&wd->fog.falloff_height, &wd->fog.falloff_base};
			for (size_t i = 0; i < sizeof vals / sizeof *vals; i++) {
				double keep = *vals[i];
				*vals[i] = keep * 0.5 + 0.01;
				key_and_record(&p, "cpu", &b, &rb);
				char *why = kp_explain_diff(ra, rb);
				CHECKF(memcmp(a.b, b.b, 32) != 0 && why && strstr(why, "setting fog:") != NULL,
					"%s: fog value %zu not keyed:\n%s", vol->name, i, why ? why : "");
				free(why);
				free(rb);
				*vals[i] = keep;
			}
			/* a fog box of another wad over the volume's box, then moved out of its region */
			kp_fog_box box = {.name = "mist", .what = "test: node 'mist'", .wad = (uint16_t)((vol->wad + 1) % w.wad_count),
				.def = {0.3, {1, 1, 1}, 0, 0}};
			box.world = vol->def.transform;
			box.bounds = kp_volume_bounds(vol);
			w.fog_boxes = &box;
			w.fog_box_count = 1;
			key_and_record(&p, "cpu", &b, &rb);
			CHECKF(memcmp(a.b, b.b, 32) != 0 && strstr(rb, "S fog wad + 1 ") != NULL, "%s: a fog box not keyed",
				vol->name);
			free(rb);
			box.def.density = 0.4;
			kp_hash c;
			key_and_record(&p, "cpu", &c, &rb);
			CHECK(memcmp(b.b, c.b, 32) != 0);
			free(rb);
			box.world.m[12] += 1e4;
			box.bounds.lo.x += 1e4;
			box.bounds.hi.x += 1e4;
			key_and_record(&p, "cpu", &c, &rb);
			CHECKF(memcmp(a.b, c.b, 32) == 0, "%s: a fog box out of reach is in the key", vol->name);
			free(rb);
			w.fog_boxes = NULL;
			w.fog_box_count = 0;
			wd->has_fog = false;
			wd->fog = (kf_fog){0};
			key_and_record(&p, "cpu", &b, &rb);
			CHECK(memcmp(k0.b, b.b, 32) == 0);
			free(ra);
			free(rb);
		}
		/* final_gather_rays follows rays while it is left at its default */
		if (w.volumes[v].bake.final_gather_rays == 0) {
			uint32_t n2 = fields_of(&w, v, f);
			for (uint32_t i = 0; i < n2; i++)
				if (strcmp(f[i].name, "final_gather_rays") == 0)
					CHECK((uint64_t)strtoull(f[i].text, NULL, 10) == 2ull * w.volumes[v].bake.rays);
		}
		free(r0);
	}
	CHECK(varres_seen > 0 && uniform_seen > 0);
	/* a damaged record from OUT/.kiln/entries: bytes >= 0x80, a lone kind letter, an unknown
	 * kind, a kind without a space: left out, not read past (ASan), the real change reported */
	{
		const char *old_rec = "S rays 512\n\xff\xfe\x80 junk\nS\nQ what\nSx\nI\nL \n\n";
		const char *new_rec = "S rays 513\n";
		char *why = kp_explain_diff(old_rec, new_rec);
		REQUIRE(why != NULL);
		CHECKF(strcmp(why, "  setting rays: 512 -> 513\n") == 0, "damaged record explained as:\n%s", why);
		free(why);
	}
	/* kiln bake --rays: the plan's override is in every key and its record */
	{
		kp_plan a, b;
		kp_plan_options pa = {.backend = "cpu"}, pb = {.backend = "cpu", .rays = 100};
		kf_error err = {0};
		REQUIRE(kp_plan_make(&w, &pa, &a, &err) == 0 && kp_plan_make(&w, &pb, &b, &err) == 0);
		for (uint32_t v = 0; v < w.volume_count; v++) {
			CHECK(b.t[v].bake.rays == 100 && a.t[v].bake.rays == w.volumes[v].bake.rays);
			CHECK(memcmp(a.t[v].key.b, b.t[v].key.b, 32) != 0);
			char *ra = kp_plan_record(&a, v), *rb = kp_plan_record(&b, v);
			char *why = kp_explain_diff(ra, rb), want[64];
			snprintf(want, sizeof want, "setting rays: %u -> 100", w.volumes[v].bake.rays);
			CHECKF(strstr(why, want) != NULL, "%s: --rays explained as:\n%s", a.t[v].id, why);
			free(why);
			free(ra);
			free(rb);
		}
		/* priority order, highest first */
		for (uint32_t i = 1; i < a.count; i++)
			CHECK(w.volumes[a.order[i - 1]].def.priority >= w.volumes[a.order[i]].def.priority);
		CHECK(kp_plan_find(&a, "house/porch") >= 0 && kp_plan_find(&a, "porch") == kp_plan_find(&a, "house/porch"));
		CHECK(kp_plan_find(&a, "nowhere") == -1);
		kp_plan_free(&a);
		kp_plan_free(&b);
	}
	printf("%u field changes checked over %u volumes\n", checked, w.volume_count);
	/* the surfel spacing: as authored (every sample volume's wad sets one), else a quarter of
	 * the voxel, in the bake's options and the key's field; a voxel_size change then moves it */
	for (uint32_t v = 0; v < w.volume_count; v++) {
		kp_volume *vol = &w.volumes[v];
		CHECK(vol->bake.has_surfel_spacing);
		CHECK(kp_volume_bake_options(vol).surfel_spacing == vol->bake.surfel_spacing);
		vol->bake.has_surfel_spacing = false;
		uint32_t gd[3];
		double gs = 0;
		kp_volume_grid_spacing(vol, gd, &gs); /* the sample volumes fit their budgets */
		CHECK(vol->def.variable_resolution || gs == vol->def.voxel_size);
		double want = KP_SPACING_PER_VOXEL * vol->def.voxel_size;
		CHECKF(kp_volume_bake_options(vol).surfel_spacing == want, "%s: unauthored spacing %g, expected %g",
			vol->name, kp_volume_bake_options(vol).surfel_spacing, want);
		kp_key_field f[KP_KEY_FIELD_MAX];
		uint32_t nf = fields_of(&w, v, f);
		char text[64];
		snprintf(text, sizeof text, "%.17g", want);
		bool found = false;
		for (uint32_t i = 0; i < nf; i++)
			found |= strcmp(f[i].name, "surfel_spacing") == 0 && strcmp(f[i].text, text) == 0;
		CHECKF(found, "%s: the key's surfel_spacing is not %s", vol->name, text);
		vol->def.voxel_size *= 2;
		CHECK(kp_volume_bake_options(vol).surfel_spacing == 2 * want);
		vol->def.voxel_size /= 2;
		/* a uniform volume whose budget coarsens its voxels: a quarter of the voxels baked */
		if (!vol->def.variable_resolution) {
			uint64_t budget = vol->def.memory_budget;
			vol->def.memory_budget = (uint64_t)gd[0] * gd[1] * gd[2] * kp_volume_bytes_per_voxel(&vol->def) / 8;
			kp_volume_grid_spacing(vol, gd, &gs);
			CHECKF(gs > vol->def.voxel_size && kp_volume_bake_options(vol).surfel_spacing == KP_SPACING_PER_VOXEL * gs,
				"%s: coarsened to %g m, spacing %g", vol->name, gs, kp_volume_bake_options(vol).surfel_spacing);
			vol->def.memory_budget = budget;
		}
		vol->bake.has_surfel_spacing = true;
	}
	kp_index_free(&ix);
	kp_world_free(&w);
	return test_finish();
}
