#!/bin/bash
# What a CI job and a newcomer rely on: stdout holds data only (progress and summaries go to
# stderr); `kiln build --check` exits 1 when anything would be rebuilt and lists it on stdout,
# 0 when up to date, changing nothing; the --json events follow docs/build-events.schema.json
# (lib.sh checks every event of every scenario; here, that the check rejects a bad one) and
# --explain is structured; --explain's text counts instances only when several changed; a
# failed volume has no outputs and the index says it failed; a rebuilt kiln is not trusted
# by the no-op check; a buffer is a file of the world for `kiln query rdeps`; a wad that lost
# its sky loses sky.json; the bake summary says the spacing baked when memory_budget
# coarsened it.
. "$(dirname "$0")/lib.sh"
make_world

# --- stdout is data -------------------------------------------------------------------
kiln build world.wad.json > build.out 2> build.err || fail "build: $(cat build.err)"
[ ! -s build.out ] || fail "kiln build wrote to stdout: $(cat build.out)"
grep -q '^kiln: 3 volumes: 0 up to date, 0 cached, 3 baked, 0 failed$' build.err ||
	fail "no summary on stderr: $(cat build.err)"
grep -q '^\[1/3\] baked w/a' build.err || fail "no per-volume line on stderr: $(cat build.err)"
kiln build world.wad.json > build.out 2> build.err
[ ! -s build.out ] || fail "a no-op build wrote to stdout: $(cat build.out)"
grep -q '^kiln: no work to do$' build.err || fail "no-op: $(cat build.err)"
kiln gc -o out --cache-size 1G > gc.out 2> gc.err
[ ! -s gc.out ] && grep -q '^kiln gc: ' gc.err || fail "gc: stdout [$(cat gc.out)] stderr [$(cat gc.err)]"

# --- the log's output hashes (taken from the cache's read or write, not a second read) are
# the files' own, after a bake and after a fetch from the cache
log_hashes_ok()
{
	grep '^O ' out/.kiln/log | while read -r _ size _ _ sha path; do
		[ "$(sha256sum "$path" | cut -d' ' -f1)" = "$sha" ] || fail "log hash of $path: $sha"
		[ "$(stat -c %s "$path")" = "$size" ] || fail "log size of $path: $size"
	done
	[ "$(grep -c '^O ' out/.kiln/log)" -ge 24 ] || fail "the log lists $(grep -c '^O ' out/.kiln/log) outputs"
}
log_hashes_ok
rm out/w/a.kvol out/w/b.sh1.ktx2
build_ok world.wad.json
check_cached w/a w/b
log_hashes_ok

# --- --check --------------------------------------------------------------------------
rc=0; kiln build --check world.wad.json > check.out 2> check.err || rc=$?
[ $rc = 0 ] || fail "--check when up to date: exit $rc: $(cat check.err)"
[ ! -s check.out ] || fail "--check when up to date listed: $(cat check.out)"
grep -q "up to date" check.err || fail "--check: $(cat check.err)"
# touched without an edit: still up to date (content, not timestamps)
touch rock.gltf
rc=0; kiln build --check world.wad.json > check.out 2> check.err || rc=$?
[ $rc = 0 ] || fail "--check after a touch: exit $rc"
snapshot "$TMP/before"
# an edit of b's setting: exit 1, b listed on stdout, nothing built or written
sed -i 's|{"name": "b", \(.*\)"voxel_size": 1.0}|{"name": "b", \1"voxel_size": 1.0, "bake": {"rays": 24}}|' world.wad.json
grep -q '"rays": 24' world.wad.json || fail "test setup: sed did not apply"
cp out/.kiln/log "$TMP/log.before"
rc=0; kiln build --check world.wad.json > check.out 2> check.err || rc=$?
[ $rc = 1 ] || fail "--check with b out of date: exit $rc, expected 1: $(cat check.err)"
# the list, each with its explanation (as -n)
[ "$(grep -v '^  ' check.out)" = "would build w/b (key changed)" ] || fail "--check listed: $(cat check.out)"
grep -q '^  setting rays: 16 -> 24$' check.out || fail "--check does not explain: $(cat check.out)"
grep -q "1 of 3 volumes out of date" check.err || fail "--check summary: $(cat check.err)"
snapshot "$TMP/after"
cmp_tree "$TMP/before" "$TMP/after"
cmp -s out/.kiln/log "$TMP/log.before" || fail "--check changed the build log"
# with --json: the planned event (schema-checked at exit), exit 1 in the done event
rc=0; kiln build --check --json world.wad.json > "$EVENTS" 2> /dev/null || rc=$?
cat "$EVENTS" >> "$ALL_EVENTS"
[ $rc = 1 ] || fail "--check --json: exit $rc"
grep -q '"event":"done".*"exit":1' "$EVENTS" || fail "--check --json done event: $(cat "$EVENTS")"
check_set planned w/b
build_ok world.wad.json
check_rebaked w/b
rc=0; kiln build --check world.wad.json > /dev/null 2>&1 || rc=$?
[ $rc = 0 ] || fail "--check after the build: exit $rc"

# --- the event schema rejects what it should ------------------------------------------
SCHEMA=$KILN_SOURCE_DIR/docs/build-events.schema.json
good='{"event":"planned","volume":"w/a","key":"'$(printf 'a%.0s' $(seq 64))'","index":1,"total":1,"time":0.1,"reason":"new","explain":{"previous":true,"changes":[{"input":"setting","change":"changed","field":"rays","old":"1","new":"2"}]}}'
echo "$good" > good.json
python3 "$HERE/validate_events.py" "$SCHEMA" good.json > v.out || fail "a good event rejected: $(cat v.out)"
for bad in \
	"${good/\"reason\":\"new\"/\"reason\":\"whim\"}" \
	"${good/\"field\":\"rays\"/\"object\":\"rays\"}" \
	"${good/\"index\":1/\"index\":0}" \
	"${good/\"event\":\"planned\"/\"event\":\"planed\"}" \
	'{"event":"done","targets":1,"uptodate":0,"cached":0,"baked":1,"failed":0,"skipped":0,"exit":7,"time":0}' \
	'{"event":"noop","time":0,"extra":1}'; do
	echo "$bad" > bad.json
	! python3 "$HERE/validate_events.py" "$SCHEMA" bad.json > /dev/null || fail "the schema accepts: $bad"
done

# --- --explain: counts only when several instances of one object changed -------------
python3 - world.wad.json <<'PY'
import json, sys
m = json.load(open(sys.argv[1]))
m["refnodes"].append({"name": "crate_a2", "ref": "prefabs/crate.gltf", "translation": [0.5, 0, 0.3]})
json.dump(m, open(sys.argv[1], "w"), indent=1)
PY
build_ok world.wad.json
check_rebaked w/a
gltf box prefabs/crate.gltf --size 0.7 --color 0.7 0.3 0.2 --name crate
kiln build --explain world.wad.json > /dev/null 2> explain.err || fail "explain build: $(cat explain.err)"
grep -q '^  instance changed: prefabs/crate.gltf#crate via world.wad.json > prefabs/crate.gltf (2 instances)$' explain.err ||
	fail "two crates in a: $(cat explain.err)"
grep -q '^  instance changed: prefabs/crate.gltf#crate via world.wad.json > prefabs/crate.gltf$' explain.err ||
	fail "one crate in b: $(cat explain.err)"
! grep -q '(1)' explain.err || fail "an unexplained (1): $(cat explain.err)"

# --- a failed volume has no outputs -----------------------------------------------------
check_exist out/w/b.kvol out/w/b.sh0.ktx2 out/w/b.band0.exr out/w/b.res.png
kiln sample out 10 0 0 > s.out || fail "sample at b before: $?"
grep -q "w/b" s.out || fail "sample at b: $(cat s.out)"
sed -i 's|"rays": 24|"rays": 20|' world.wad.json
KILN_TEST_FAIL=w/b build_fail 1 -k world.wad.json
for e in kvol sh0.ktx2 sh1.ktx2 sh2.ktx2 sh3.ktx2 band0.exr skyvis.exr res.png; do
	check_not_exist "out/w/b.$e"
done
check_exist out/w/a.kvol out/w/c.kvol
python3 - out/w/index.json <<'PY' || fail "index: $(cat out/w/index.json)"
import json, sys
v = {x["name"]: x for x in json.load(open(sys.argv[1]))["volumes"]}
assert v["b"]["state"] == "failed" and "files" not in v["b"], v["b"]
assert v["a"]["state"] == "ok" and v["a"]["files"]["kvol"] == "a.kvol", v["a"]
PY
# no other volume holds the point: exit 1, no volume named
rc=0; kiln sample out 10 0 0 > s.out 2>&1 || rc=$?
[ $rc = 1 ] && ! grep -q "^volume:" s.out || fail "kiln sample still serves the failed b: exit $rc: $(cat s.out)"
build_ok world.wad.json
check_rebaked w/b
python3 -c "import json,sys; assert all(v['state']=='ok' for v in json.load(open('out/w/index.json'))['volumes'])" ||
	fail "index after the rebuild: $(cat out/w/index.json)"

# --- a rebuilt kiln: its first build plans instead of trusting the no-op check ---------
build_ok world.wad.json
check_noop
cp "$KILN_BIN" kiln_copy
python3 - kiln_copy <<'PY'
import sys, subprocess, re
# flip a byte of the GNU build id (readelf names it): another build of kiln, the same code
out = subprocess.run(["readelf", "-n", sys.argv[1]], capture_output=True, text=True).stdout
bid = bytes.fromhex(re.search(r"Build ID: ([0-9a-f]+)", out).group(1))
data = bytearray(open(sys.argv[1], "rb").read())
i = data.find(b"GNU\0" + bid)
assert i >= 0 and data.find(b"GNU\0" + bid, i + 1) < 0
data[i + 4] ^= 0xff
open(sys.argv[1], "wb").write(data)
PY
./kiln_copy build world.wad.json > /dev/null 2> copy.err || fail "patched kiln: $(cat copy.err)"
! grep -q "no work to do" copy.err || fail "a kiln with another build id trusted the no-op check"
grep -q "3 up to date" copy.err || fail "the patched kiln rebuilt: $(cat copy.err)"
cp "$KILN_BIN" kiln_same
./kiln_same build world.wad.json > /dev/null 2> same.err
# the same binary copied elsewhere is the same kiln (the patched one's log is there now: its
# build id differs, so one build plans, and the next is a no-op)
./kiln_same build world.wad.json > /dev/null 2> same.err
grep -q "no work to do" same.err || fail "the same kiln copied: $(cat same.err)"

# --- a buffer is a file of the world -------------------------------------------------------
mkdir -p sub
gltf box sub/table.gltf --size 0.6 --name table --at 20 0.3 0 --bin
ls sub/*.bin > /dev/null || fail "test setup: no external buffer"
bin=$(ls sub/*.bin | head -1)
python3 - world.wad.json <<'PY'
import json, sys
m = json.load(open(sys.argv[1]))
m["layers"].append("sub/table.gltf")
json.dump(m, open(sys.argv[1], "w"), indent=1)
PY
kiln query rdeps "$bin" world.wad.json > q.out 2> q.err || fail "rdeps of $bin: $(cat q.err)"
[ "$(cat q.out)" = "$(printf 'wad w\nvolume w/c')" ] || fail "rdeps of $bin: $(cat q.out)"
# relative to the current directory, and to the root from elsewhere
(cd sub && kiln query rdeps "$(basename "$bin")" ../world.wad.json > ../q2.out) || fail "rdeps from sub/"
cmp -s q.out q2.out || fail "rdeps from sub/: $(cat q2.out)"
rc=0; kiln query rdeps nothing.bin world.wad.json > /dev/null 2> q.err || rc=$?
[ $rc = 2 ] && grep -q "not a file of this world" q.err || fail "rdeps of a stranger: $rc $(cat q.err)"
# the build hashes the buffer as the loader read it: an edit rebakes c
build_ok world.wad.json
check_rebaked w/c
printf '\0' | dd of="$bin" bs=1 seek=0 conv=notrunc status=none
build_ok world.wad.json
check_rebaked w/c

# --- sky.json goes with the sky ------------------------------------------------------------
cp "$KILN_SOURCE_DIR/manifests/sky/sky_day.exr" sky.exr
python3 -c "
import json; m = json.load(open('world.wad.json')); m['bake']['sky'] = 'sky.exr'; json.dump(m, open('world.wad.json', 'w'))"
build_ok world.wad.json
check_exist out/w/sky.json
# a stacked wad without a sky of its own bakes sky.json from its parent's: the sky is among
# what it depends on, and a change to it affects both wads
echo '{"name": "kid", "layers": []}' > kid.wad.json
python3 -c "
import json; m = json.load(open('world.wad.json')); m['wads'] = ['kid.wad.json']; json.dump(m, open('world.wad.json', 'w'))"
[ "$(kiln query rdeps sky.exr world.wad.json 2> /dev/null)" = "$(printf 'wad w\nwad kid')" ] ||
	fail "rdeps of the sky: $(kiln query rdeps sky.exr world.wad.json 2>&1)"
kiln query deps kid world.wad.json 2> /dev/null | grep -qx "file sky.exr" ||
	fail "deps of kid: $(kiln query deps kid world.wad.json 2>&1)"
build_ok world.wad.json
check_exist out/kid/sky.json
python3 -c "
import json; m = json.load(open('world.wad.json')); del m['wads']; json.dump(m, open('world.wad.json', 'w'))"
python3 -c "
import json; m = json.load(open('world.wad.json')); del m['bake']['sky']; json.dump(m, open('world.wad.json', 'w'))"
build_ok world.wad.json
check_not_exist out/w/sky.json
grep -q '"sky"' out/w/index.json && fail "index names a sky: $(cat out/w/index.json)"

# --- the spacing baked --------------------------------------------------------------------
# 3 m box at 0.25 m: 12^3 voxels wanted; a memory_budget of 4000 bytes fits fewer
cat > mem.wad.json <<JSON
{"name": "m", "layers": ["rock.gltf"],
 "gi_volumes": [{"name": "v", "translation": [20, 0, 0], "scale": [1.5, 1.5, 1.5],
   "voxel_size": 0.25, "memory_budget": 4000}], $SMALL_BAKE}
JSON
kiln bake -q -o outm mem.wad.json 2> bake.err || fail "bake: $(cat bake.err)"
dims=$(grep -o '^baked m/v: [0-9]*x[0-9]*x[0-9]* voxels' bake.err | grep -o '[0-9]*x' | head -1 | tr -d x)
[ -n "$dims" ] && [ "$dims" -lt 12 ] || fail "not coarsened: $(cat bake.err)"
want=$(python3 -c "print('%.4g' % (3.0 / $dims))")
grep -q "voxels of $want m (authored 0.25 m, coarsened to fit memory_budget)" bake.err ||
	fail "the summary does not say the spacing baked ($want m): $(cat bake.err)"
# --- bake_only and do_not_bake: what index.json tells the runtime ---------------------------
gltf light sun.gltf --type directional --intensity 3 --name sun
python3 - world.wad.json <<'PY'
import json, sys
m = json.load(open(sys.argv[1]))
m["refnodes"] += [{"name": "bake_sun", "ref": "sun.gltf", "bake_only": True},
                  {"name": "game_sun", "ref": "sun.gltf", "do_not_bake": True},
                  {"name": "proxy", "ref": "prefabs/crate.gltf", "translation": [20, 0, 0.5], "bake_only": True}]
json.dump(m, open(sys.argv[1], "w"), indent=1)
PY
build_ok world.wad.json
check_rebaked w/a w/b w/c # the bake-only sun lights every volume (the game sun adds nothing)
python3 - out/w/index.json <<'PY' || fail "index.json's runtime lists: $(cat out/w/index.json)"
import json, sys
x = json.load(open(sys.argv[1]))
L = {l["name"]: l for l in x["lights"]}
assert L["bake_sun/sun"]["bake"] and not L["bake_sun/sun"]["runtime"], L
assert not L["game_sun/sun"]["bake"] and L["game_sun/sun"]["runtime"], L
assert L["lamp"]["bake"] and L["lamp"]["runtime"], L
b = x["bake_only_instances"]
assert len(b) == 1 and b[0]["mesh"] == "prefabs/crate.gltf#crate", b
assert b[0]["via"] == ["world.wad.json", "prefabs/crate.gltf"] and b[0]["transform"][9:] == [20, 0, 0.5], b
PY
# the proxy loses bake_only: it bakes either way (no volume key changes, nothing rebakes), yet
# the index follows (its runtime lists are part of the wad's record)
python3 - world.wad.json <<'PY'
import json, sys
m = json.load(open(sys.argv[1]))
for r in m["refnodes"]:
    if r["name"] == "proxy":
        r["bake_only"] = False
json.dump(m, open(sys.argv[1], "w"), indent=1)
PY
build_ok world.wad.json
check_rebaked
python3 -c "import json,sys; assert json.load(open('out/w/index.json'))['bake_only_instances'] == []" ||
	fail "index.json after the proxy lost bake_only: $(cat out/w/index.json)"

# --- extensions a diffuse bake has no use for: listed by check --verbose, not warned -----
gltf box shiny.gltf --size 1 --name shiny
python3 - shiny.gltf <<'PY'
import json, sys
g = json.load(open(sys.argv[1]))
g["extensionsUsed"] = ["KHR_materials_specular", "KHR_materials_ior"]
json.dump(g, open(sys.argv[1], "w"))
PY
cat > shiny.wad.json <<JSON
{"name": "s", "layers": ["shiny.gltf"], "gi_volumes": [{"name": "v", "voxel_size": 1.0}], $SMALL_BAKE}
JSON
kiln check shiny.wad.json > c.out 2> c.err || fail "check: $(cat c.err)"
! grep -q "warning" c.err || fail "a warning for an extension with no effect: $(cat c.err)"
grep -q "^warnings: 0$" c.out || fail "check: $(cat c.out)"
kiln check --verbose shiny.wad.json > c.out 2> c.err || fail "check --verbose: $(cat c.err)"
grep -qx "ignored extensions (no effect on a diffuse bake): KHR_materials_ior (1 file), KHR_materials_specular (1 file)" c.out ||
	fail "check --verbose: $(cat c.out)"
echo ok
