/* test_remote.c - the shared cache's parts that need no server (tests/scenario/t0014 runs them
 * against nginx):
 *   remote.h: URLs and header lines are checked, and a bad header line's message names its
 *     number, never its value; a remote that cannot be reached is a miss with one warning
 *     (retries included), never an error, and stops uploads too;
 *   cache.h: the action key is the volume key without a salt (so the local layout is what it
 *     was) and another key with one, different per salt; a store with a dead remote and
 *     uploads on is still a whole local store;
 *   project.h: kiln.project empty or blank is no settings; a JSON object of the known ones is
 *     read; an unknown key, remote_upload, a wrong type, or a non-object is an error at its
 *     line:column; the file is found in a wad's ancestor directory, or in --root. */
#include <sys/stat.h>
#include <unistd.h>

#include "formats/read_file.h"
#include "pipeline/build/cache.h"
#include "pipeline/build/project.h"
#include "pipeline/build/remote.h"
#include "test.h"
#include "world_fixture.h"

static int warnings;
static char last_warning[1024];

static void on_warn(void *user, const char *msg)
{
	(void)user;
	warnings++;
	snprintf(last_warning, sizeof last_warning, "%s", msg);
}

static void test_checks(void)
{
	kf_error err = {0};
	CHECK(kp_remote_check_url("http://127.0.0.1:8080", &err) == 0);
	CHECK(kp_remote_check_url("https://cache.studio/kiln/", &err) == 0);
	CHECK(kp_remote_check_url("http://user:pw@cache:8080/x", &err) == 0);
	CHECK(kp_remote_check_url("", &err) != 0);
	CHECK(kp_remote_check_url("ftp://cache/", &err) != 0 && err.id == KF_ERR_SCHEMA);
	CHECK_CONTAINS(err.msg, "http://");
	CHECK(kp_remote_check_url("localhost:8080", &err) != 0);
	CHECK(kp_remote_check_url("http://cache/a b", &err) != 0);
	CHECK(kp_remote_check_url("http://cache/x?y=1", &err) != 0);
	CHECK_CONTAINS(err.msg, "query");
	CHECK(kp_remote_check_url("http://user:hunter2@/x", &err) != 0);
	CHECK(!strstr(err.msg, "hunter2"));

	CHECK(kp_remote_check_headers(NULL, &err) == 0);
	CHECK(kp_remote_check_headers("Authorization: Bearer abc", &err) == 0);
	CHECK(kp_remote_check_headers("A: 1\nB-C: two words\n", &err) == 0);
	CHECK(kp_remote_check_headers("Authorization Bearer sekrit", &err) != 0);
	CHECK(!strstr(err.msg, "sekrit"));
	CHECK_CONTAINS(err.msg, "line 1");
	CHECK(kp_remote_check_headers("A: 1\n: sekrit", &err) != 0);
	CHECK_CONTAINS(err.msg, "line 2");
	CHECK(kp_remote_check_headers("Na me: sekrit", &err) != 0);
	CHECK(kp_remote_check_headers("A: sek\rrit", &err) != 0);
	CHECK(!strstr(err.msg, "sek"));
}

static void test_salt(void)
{
	kp_cache c = {0};
	kp_hash key = kp_hash_bytes("volume", 6);
	kp_hash a = kp_cache_action_key(&c, &key);
	CHECK(kp_hash_eq(&a, &key)); /* no salt: the layout of every earlier kiln */
	kp_cache_set_salt(&c, "");
	a = kp_cache_action_key(&c, &key);
	CHECK(kp_hash_eq(&a, &key));
	kp_cache_set_salt(&c, "nightly-1");
	kp_hash s1 = kp_cache_action_key(&c, &key);
	kp_cache_set_salt(&c, "nightly-2");
	kp_hash s2 = kp_cache_action_key(&c, &key);
	CHECK(!kp_hash_eq(&s1, &key));
	CHECK(!kp_hash_eq(&s1, &s2));
	kp_cache_set_salt(&c, "nightly-1");
	a = kp_cache_action_key(&c, &key);
	CHECK(kp_hash_eq(&a, &s1));
	kp_cache_set_salt(&c, NULL);
	a = kp_cache_action_key(&c, &key);
	CHECK(kp_hash_eq(&a, &key));
}

/* Port 1 on loopback: nothing listens there, so every connection is refused at once. */
static void test_dead_remote(void)
{
	const char *d = fx_tmpdir();
	char cdir[4096];
	snprintf(cdir, sizeof cdir, "%s/cache", d);
	kf_error err = {0};
	kp_cache c;
	REQUIRE(kp_cache_open(&c, cdir, &err) == 0);
	kp_remote_options ro = {.url = "http://user:hunter2@127.0.0.1:1/kiln/", .upload = true,
		.headers = "Authorization: Bearer sekrit", .timeout = 5, .retries = 1,
		.warn = on_warn};
	kp_remote *r;
	REQUIRE(kp_remote_open(&r, &ro, &err) == 0);
	CHECK(strcmp(kp_remote_url(r), "http://127.0.0.1:1/kiln") == 0);
	c.remote = r;
	fx_write(d, "a.kvol", "volume bytes");
	fx_write(d, "a.png", "png bytes");
	char p0[4096], p1[4096], o0[4096], o1[4096];
	snprintf(p0, sizeof p0, "%s/a.kvol", d);
	snprintf(p1, sizeof p1, "%s/a.png", d);
	snprintf(o0, sizeof o0, "%s/out.kvol", d);
	snprintf(o1, sizeof o1, "%s/out.png", d);
	const char *names[2] = {"kvol", "res.png"}, *in[2] = {p0, p1}, *out[2] = {o0, o1};
	kp_hash key = kp_hash_bytes("k", 1), other = kp_hash_bytes("other", 5);
	/* a miss here and there: a miss, one warning (after its retry), nothing written */
	warnings = 0;
	CHECK(kp_cache_get(&c, &key, names, out, 2, NULL, NULL, NULL, &err) == KP_CACHE_MISS);
	CHECK(warnings == 1);
	CHECK_CONTAINS(last_warning, "remote cache http://127.0.0.1:1/kiln: GET ac/");
	CHECK_CONTAINS(last_warning, "(2 tries)");
	CHECK(!strstr(last_warning, "hunter2") && !strstr(last_warning, "sekrit"));
	CHECK(access(o0, F_OK) != 0);
	/* the remote is left: no second warning, no request */
	CHECK(kp_cache_get(&c, &other, names, out, 2, NULL, NULL, NULL, &err) == KP_CACHE_MISS);
	CHECK(warnings == 1);
	kp_remote_stats st;
	kp_remote_get_stats(r, &st);
	CHECK(st.down && st.requests == 2 && st.lookups == 0 && st.puts == 0);
	CHECK(!kp_remote_can_read(r) && !kp_remote_can_upload(r));
	/* a store with uploads on is a whole local store all the same */
	kp_hash hashes[2];
	CHECK(kp_cache_put(&c, &key, names, in, 2, hashes, &err) == 0);
	CHECK(warnings == 1);
	CHECK(kp_cache_get(&c, &key, names, out, 2, NULL, NULL, NULL, &err) == KP_CACHE_HIT);
	void *got;
	size_t n;
	REQUIRE(kf_read_file(o0, &got, &n, NULL) == 0);
	CHECK(n == 12 && memcmp(got, "volume bytes", 12) == 0);
	free(got);
	kp_remote_close(r);
	kp_cache_close(&c);

	/* uploads to a dead remote: the store is whole, one warning, and the remote is down */
	REQUIRE(kp_cache_open(&c, cdir, &err) == 0);
	ro.retries = 0;
	REQUIRE(kp_remote_open(&r, &ro, &err) == 0);
	c.remote = r;
	warnings = 0;
	kp_hash k2 = kp_hash_bytes("k2", 2);
	CHECK(kp_cache_put(&c, &k2, names, in, 2, NULL, &err) == 0);
	CHECK(warnings == 1);
	CHECK_CONTAINS(last_warning, "HEAD ac/");
	CHECK(!strstr(last_warning, "tries")); /* one try: none is said */
	kp_remote_get_stats(r, &st);
	CHECK(st.down && st.requests == 1 && st.puts == 0);
	kp_remote_close(r);
	kp_cache_close(&c);
	/* a bad URL or header does not open */
	ro.url = "gopher://x";
	CHECK(kp_remote_open(&r, &ro, &err) != 0 && r == NULL);
	ro.url = "http://x";
	ro.headers = "bad";
	CHECK(kp_remote_open(&r, &ro, &err) != 0 && r == NULL);
}

static int read_project(const char *dir, const char *text, kp_project *p, kf_error *err)
{
	fx_write(dir, "kiln.project", "%s", text);
	char path[4096];
	snprintf(path, sizeof path, "%s/kiln.project", dir);
	return kp_project_read(path, p, err);
}

static void test_project(void)
{
	const char *d = fx_tmpdir();
	kp_project p;
	kf_error err = {0};
	CHECK(read_project(d, "", &p, &err) == 0 && !p.remote_cache && !p.cache_salt && p.path);
	kp_project_free(&p);
	CHECK(read_project(d, " \n\t\n", &p, &err) == 0 && !p.remote_cache);
	kp_project_free(&p);
	CHECK(read_project(d, "{\"remote_cache\": \"http://c:8080/k\", \"cache_salt\": \"s\",\n"
		" \"remote_timeout\": 2.5}\n", &p, &err) == 0);
	CHECK(p.remote_cache && strcmp(p.remote_cache, "http://c:8080/k") == 0);
	CHECK(p.cache_salt && strcmp(p.cache_salt, "s") == 0);
	CHECK(p.remote_timeout == 2.5);
	kp_project_free(&p);
	CHECK(read_project(d, "{}", &p, &err) == 0 && !p.remote_cache);
	kp_project_free(&p);
	CHECK(read_project(d, "{\"remote_cache\": \"http://c\",\n  \"remote_cach\": 1}", &p, &err) != 0);
	CHECK(err.id == KF_ERR_SCHEMA);
	CHECK_CONTAINS(err.msg, "kiln.project:2:3: unknown setting 'remote_cach'");
	CHECK(read_project(d, "{\"remote_upload\": true}", &p, &err) != 0);
	CHECK_CONTAINS(err.msg, "--remote-upload");
	CHECK(read_project(d, "{\"remote_cache\": 8080}", &p, &err) != 0);
	CHECK_CONTAINS(err.msg, "kiln.project:1:18: remote_cache must be a string, got integer");
	CHECK(read_project(d, "{\"cache_salt\": \"\"}", &p, &err) != 0);
	CHECK(read_project(d, "{\"remote_timeout\": -1}", &p, &err) != 0);
	CHECK(read_project(d, "[1]", &p, &err) != 0);
	CHECK_CONTAINS(err.msg, "must be empty or a JSON object");
	CHECK(read_project(d, "{\"remote_cache\": ", &p, &err) != 0 && err.id == KF_ERR_SYNTAX);
	CHECK(p.path == NULL); /* freed on error */

	/* found upwards from a wad, or in --root */
	fx_write(d, "kiln.project", "{\"cache_salt\": \"up\"}");
	fx_write(d, "levels/forest/forest.wad.json", "{}");
	fx_write(d, "other/kiln.project", "{\"cache_salt\": \"root\"}");
	char wad[4096], root[4096];
	snprintf(wad, sizeof wad, "%s/levels/forest/../forest/forest.wad.json", d);
	snprintf(root, sizeof root, "%s/other", d);
	CHECK(kp_project_load(NULL, wad, &p, &err) == 0 && p.cache_salt && strcmp(p.cache_salt, "up") == 0);
	kp_project_free(&p);
	CHECK(kp_project_load(root, wad, &p, &err) == 0 && p.cache_salt && strcmp(p.cache_salt, "root") == 0);
	kp_project_free(&p);
	snprintf(root, sizeof root, "%s/levels", d);
	CHECK(kp_project_load(root, wad, &p, &err) == 0 && !p.path); /* --root without one: none */
	kp_project_free(&p);
}

int main(void)
{
	test_checks();
	test_salt();
	test_dead_remote();
	test_project();
	return test_finish();
}
