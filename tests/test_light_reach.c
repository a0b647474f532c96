/* test_light_reach.c - how far a point or spot light without a range reaches
 * (pipeline/world/world.h kp_light_range): where its brightest channel's illuminance
 * I x max(colour) / d^2 falls to the volume's light_cutoff_lux. The dependency test
 * (kp_light_reaches) and the bake (gather.c's bake light range, kp_light_arrival's window) must
 * end the light at the same distance. Oracles: reaches computed by hand from the literal
 * intensities; volume boxes placed at known distances; arrival from the glTF window formula.
 * Also: the setting's default, merge and rejects (file:line:col), and its key field. */
#include "test.h"

#include "formats/manifest.h"
#include "pipeline/bake/direct.h"
#include "pipeline/bake/gather.h"
#include "pipeline/build/key.h"
#include "pipeline/volume/volbake.h"
#include "pipeline/world/index.h"
#include "pipeline/world/world.h"
#include "world_fixture.h"

/* lamp: point, no range, 200 cd x colour (0.4, 0.2, 0.1): I_max = 200 x 0.4 = 80 cd at the
 * origin (the brightest channel is red and below 1: a reach from the intensity alone, 31.6 m
 * at the cutoff 0.2, or from green, 14.1 m, would fail the checks below).
 *   cutoff 0.2 lux  -> reach sqrt(80 / 0.2)  = 20 m
 *   cutoff 0.05 lux -> reach sqrt(80 / 0.05) = 40 m
 *   cutoff 0.1 lux (the default) -> sqrt(800) = 28.2842712 m
 * ranged: point, authored range 5, 1000 cd, at (0, 100, 0): keeps its 5 m whatever the cutoff.
 * dark: point, no range, intensity 0: gives no light, reaches nothing.
 * sun: directional: infinite. */
static const char *LIGHTS_GLTF =
	"{\"asset\": {\"version\": \"2.0\"}, \"extensionsUsed\": [\"KHR_lights_punctual\"],\n"
	" \"extensions\": {\"KHR_lights_punctual\": {\"lights\": [\n"
	"   {\"name\": \"lamp\", \"type\": \"point\", \"color\": [0.4, 0.2, 0.1], \"intensity\": 200},\n"
	"   {\"name\": \"ranged\", \"type\": \"point\", \"intensity\": 1000, \"range\": 5},\n"
	"   {\"name\": \"dark\", \"type\": \"point\", \"intensity\": 0},\n"
	"   {\"name\": \"sun\", \"type\": \"directional\", \"intensity\": 3}]}},\n"
	" \"nodes\": [\n"
	"   {\"name\": \"lamp\", \"extensions\": {\"KHR_lights_punctual\": {\"light\": 0}}},\n"
	"   {\"name\": \"ranged\", \"translation\": [0, 100, 0], \"extensions\": {\"KHR_lights_punctual\": {\"light\": 1}}},\n"
	"   {\"name\": \"dark\", \"extensions\": {\"KHR_lights_punctual\": {\"light\": 2}}},\n"
	"   {\"name\": \"sun\", \"rotation\": [-0.7071068, 0, 0, 0.7071068], \"extensions\": {\"KHR_lights_punctual\": {\"light\": 3}}}],\n"
	" \"scenes\": [{\"nodes\": [0, 1, 2, 3]}], \"scene\": 0}\n";

/* volumes: box half extent 0.5, margin 0.5, so the region reaches 1 m from the centre */
static const char *WAD =
	"{\"name\": \"w\", \"layers\": [\"lights.gltf\"],\n"
	" \"gi_volumes\": [\n"
	"  {\"name\": \"a\", \"scale\": [0.5, 0.5, 0.5], \"bake\": {\"light_cutoff_lux\": 0.2}},\n"
	"  {\"name\": \"b\", \"scale\": [0.5, 0.5, 0.5]}],\n"
	" \"bake\": {\"margin\": 0.5, \"light_cutoff_lux\": 0.05}}\n";

static const kp_light *light_named(const kp_world *w, const char *name)
{
	for (uint32_t i = 0; i < w->light_count; i++)
		if (w->lights[i].name && strcmp(w->lights[i].name, name) == 0)
			return &w->lights[i];
	return NULL;
}

/* places volume v's box centre at (x, y, z) */
static void place(kp_volume *v, double x, double y, double z)
{
	v->def.transform.m[12] = x;
	v->def.transform.m[13] = y;
	v->def.transform.m[14] = z;
}

static const kp_bake_light *bake_light_of(const kp_bake_scene *s, kf_light_type type)
{
	for (uint32_t i = 0; i < s->light_count; i++)
		if (s->lights[i].type == type)
			return &s->lights[i];
	return NULL;
}

static void reject(const char *text, kf_error_id id, const char *want)
{
	kf_manifest m;
	kf_error err = {0};
	CHECKF(kf_manifest_parse("w.wad.json", text, strlen(text), &m, &err) != 0, "accepted:\n%s", text);
	CHECKF(err.id == id, "%s", err.msg);
	CHECK_CONTAINS(err.msg, want);
	kf_manifest_free(&m);
}

static void settings(void)
{
	kf_bake_settings d;
	kf_bake_settings_defaults(&d);
	CHECK(d.light_cutoff_lux == 0.1 && !d.has_light_cutoff_lux);
	kf_bake_settings_free(&d);
#define HEAD "{\n  \"name\": \"w\",\n  \"layers\": [\"a.glb\"],\n"
	/* the value's column: 2 spaces, "bake": (7), a space, {, "light_cutoff_lux" (18), :, a
	 * space: column 32 */
	reject(HEAD "  \"bake\": {\"light_cutoff_lux\": 0}\n}", KF_ERR_SCHEMA, "w.wad.json:4:32: 'light_cutoff_lux' must be > 0, got 0");
	reject(HEAD "  \"bake\": {\"light_cutoff_lux\": -0.5}\n}", KF_ERR_SCHEMA, "w.wad.json:4:32: 'light_cutoff_lux' must be > 0, got -0.5");
	reject(HEAD "  \"bake\": {\"light_cutoff_lux\": \"0.1\"}\n}", KF_ERR_SCHEMA, "w.wad.json:4:32: 'light_cutoff_lux' must be a number");
	/* jansson refuses a number that overflows to infinity, naming the place */
	reject(HEAD "  \"bake\": {\"light_cutoff_lux\": 1e999}\n}", KF_ERR_SYNTAX, "w.wad.json:4:");
	/* a volume's override, the same checks */
	reject(HEAD "  \"gi_volumes\": [{\"name\": \"v\", \"bake\": {\"light_cutoff_lux\": 0}}]\n}",
		KF_ERR_SCHEMA, "w.wad.json:4:61: 'light_cutoff_lux' must be > 0, got 0");
#undef HEAD
}

int main(void)
{
	settings();

	const char *dir = fx_tmpdir();
	fx_write(dir, "kiln.project", "");
	fx_write(dir, "lights.gltf", "%s", LIGHTS_GLTF);
	fx_write(dir, "w.wad.json", "%s", WAD);
	char path[4096];
	snprintf(path, sizeof path, "%s/w.wad.json", dir);
	const char *m[1] = {path};
	kp_world w;
	kf_error err = {0};
	int rc = kp_world_load(m, 1, NULL, &w, &err);
	if (rc != 0)
		fprintf(stderr, "%s\n", err.msg);
	REQUIRE(rc == 0 && w.volume_count == 2 && w.light_count == 4);
	kp_volume *a = &w.volumes[0], *b = &w.volumes[1];
	REQUIRE(strcmp(a->name, "a") == 0 && strcmp(b->name, "b") == 0);
	/* merged: the volume's own over the wad's over the default */
	CHECK(a->bake.light_cutoff_lux == 0.2 && b->bake.light_cutoff_lux == 0.05);
	const kp_light *lamp = light_named(&w, "lamp"), *ranged = light_named(&w, "ranged"),
		*dark = light_named(&w, "dark"), *sun = light_named(&w, "sun");
	REQUIRE(lamp && ranged && dark && sun);

	/* the reach, by hand */
	CHECK(kp_light_range(&w, lamp, a) == 20.0);
	CHECK(kp_light_range(&w, lamp, b) == 40.0);
	CHECK(kp_light_range(&w, ranged, a) == 5.0 && kp_light_range(&w, ranged, b) == 5.0);
	CHECK(kp_light_range(&w, dark, a) == 0.0);
	CHECK(isinf(kp_light_range(&w, sun, a)));
	b->bake.light_cutoff_lux = KF_LIGHT_CUTOFF_LUX;
	CHECK_NEAR(kp_light_range(&w, lamp, b), 28.2842712474619, 2e-6);
	b->bake.light_cutoff_lux = 0.05;

	/* the region's near face (centre - 1 m) just inside and just outside the reach, along
	 * +x and -z */
	const double eps = 1e-3;
	place(a, 21 - eps, 0, 0);
	CHECK(kp_light_reaches(&w, lamp, a));
	place(a, 21 + eps, 0, 0);
	CHECK(!kp_light_reaches(&w, lamp, a));
	place(a, 0, 0, -(21 - eps));
	CHECK(kp_light_reaches(&w, lamp, a));
	place(a, 0, 0, -(21 + eps));
	CHECK(!kp_light_reaches(&w, lamp, a));
	/* a corner: the nearest point (15, 15, 0) is 21.2 m off, out of a's 20 m, in b's 40 m */
	place(a, 16, 16, 0);
	place(b, 16, 16, 0);
	CHECK(!kp_light_reaches(&w, lamp, a) && kp_light_reaches(&w, lamp, b));
	/* b's cutoff of 0.05 lux reaches twice as far */
	place(b, 41 - eps, 0, 0);
	CHECK(kp_light_reaches(&w, lamp, b));
	place(b, 41 + eps, 0, 0);
	CHECK(!kp_light_reaches(&w, lamp, b));
	/* the authored range: 5 m from (0, 100, 0), whatever the cutoff */
	place(a, 0, 100 - 6 + eps, 0);
	CHECK(kp_light_reaches(&w, ranged, a));
	place(a, 0, 100 - 6 - eps, 0);
	CHECK(!kp_light_reaches(&w, ranged, a));
	/* no light: not even a volume around it depends on it; the sun reaches everything */
	place(a, 0, 0, 0);
	CHECK(!kp_light_reaches(&w, dark, a));
	place(a, 1e6, 0, 0);
	CHECK(kp_light_reaches(&w, sun, a));

	/* the bake gets the same reach as its range: a just inside */
	kp_index ix;
	place(a, 20.5, 0, 0);
	place(b, 0, -50, 0);
	REQUIRE(kp_index_build(&w, &ix, &err) == 0);
	kp_bake_scene s;
	REQUIRE(kp_gather_scene(&w, &ix, 0, &s, &err) == 0);
	CHECK(s.light_count == 2); /* lamp and sun; not ranged (about 99 m off), not dark */
	const kp_bake_light *bl = bake_light_of(&s, KF_LIGHT_POINT);
	REQUIRE(bl != NULL);
	CHECK(bl->range == 20.0f && bl->intensity == 200.0f && bl->color[0] == 0.4f);
	double p[3] = {10, 0, 0}, to[3], dist;
	/* E = I / d^2 (1 - (d / r)^4)^2 = 200 / 100 x (1 - 1/16)^2 = 1.7578125 (colour applies later) */
	CHECK_NEAR(kp_light_arrival(bl, p, to, &dist), 1.7578125, 1e-12);
	CHECK(dist == 10 && to[0] == -1);
	p[0] = 20 * (1 - 1e-6);
	double e = kp_light_arrival(bl, p, to, &dist);
	CHECKF(e > 0 && e < 1e-6, "just inside the reach: %g", e);
	p[0] = 20;
	CHECK(kp_light_arrival(bl, p, to, &dist) == 0);
	p[0] = 20.5;
	CHECK(kp_light_arrival(bl, p, to, &dist) == 0);
	p[0] = 0;
	p[2] = -25;
	CHECK(kp_light_arrival(bl, p, to, &dist) == 0);
	kp_bake_scene_free(&s);
	/* a just outside: the lamp is neither an input nor in the bake */
	place(a, 21 + eps, 0, 0);
	REQUIRE(kp_gather_scene(&w, &ix, 0, &s, &err) == 0);
	CHECK(s.light_count == 1 && s.lights[0].type == KF_LIGHT_DIRECTIONAL);
	kp_bake_scene_free(&s);
	/* the ranged light's bake range stays its authored 5 m */
	place(a, 0, 100, 0);
	REQUIRE(kp_gather_scene(&w, &ix, 0, &s, &err) == 0);
	bl = bake_light_of(&s, KF_LIGHT_POINT);
	CHECK(s.light_count == 2 && bl && bl->range == 5.0f && bl->intensity == 1000.0f);
	kp_bake_scene_free(&s);

	/* the cutoff is a key field, exactly */
	kp_key_field f[KP_KEY_FIELD_MAX];
	kp_bake_options bo = kp_volume_bake_options(a);
	uint32_t nf = kp_volume_key_fields(&w, 0, "cpu", &bo, f);
	bool found = false;
	for (uint32_t i = 0; i < nf; i++)
		if (strcmp(f[i].name, "light_cutoff_lux") == 0) {
			found = true;
			CHECK(strcmp(f[i].text, "0.20000000000000001") == 0);
		}
	CHECK(found);

	kp_index_free(&ix);
	kp_world_free(&w);
	char cmd[4200];
	snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
	CHECK(system(cmd) == 0);
	return test_finish();
}
