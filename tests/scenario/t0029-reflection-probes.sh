#!/bin/bash
# Reflection probes (docs/engine.md section 6, docs/outputs.md): a node's
# {"kiln": {"reflection_probe": {...}}} is baked by the GI volume that serves its capture
# point, which writes their cubes (one KTX2 cube array) and probes.json, listed in index.json
# with the volume's SH at the capture point as `kiln sample` reads it. The probes are in that
# volume's key alone; a volume that loses its probes loses their files; bad probes are refused
# naming the node, with nothing written.
. "$(dirname "$0")/lib.sh"
make_world
probes()
{
	# $1: probe_a's translation, $2: probe_a's settings
	cat > probe.gltf <<JSON
{"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0, 1]}],
 "nodes": [
  {"name": "probe_b", "translation": [-0.9, 0.2, 0.9], "scale": [0.5, 0.5, 0.5],
   "extras": {"kiln": {"reflection_probe": {"resolution": 8, "box": true, "desaturate": 0}}}},
  {"name": "probe_a", "translation": [$1],
   "extras": {"kiln": {"reflection_probe": {$2}}}}]}
JSON
}
probes "0.3, 0.5, 0" '"resolution": 8'
sed -i 's|"layers": \["rock.gltf", "lamp.gltf"\]|"layers": ["rock.gltf", "lamp.gltf", "probe.gltf"]|' world.wad.json
build_ok -j 2 world.wad.json -o o
check_exist o/w/a.probes.ktx2 o/w/a.probes.json
check_not_exist o/w/b.probes.ktx2 o/w/b.probes.json o/w/c.probes.ktx2
kiln sample o 0.3 0.5 0 > sample_a.txt || fail "kiln sample: $(cat sample_a.txt)"
python3 - o/w <<'PY' || fail "probe outputs"
import json, struct, sys
d = sys.argv[1]
ix = json.load(open(d + "/index.json"))
vols = {v["name"]: v for v in ix["volumes"]}
a = vols["a"]
assert a["files"]["probes.ktx2"] == "a.probes.ktx2" and a["files"]["probes.json"] == "a.probes.json", a["files"]
assert "reflection_probes" not in vols["b"] and "probes.ktx2" not in vols["b"]["files"]
pr = a["reflection_probes"]
assert [p["name"] for p in pr] == ["probe_a", "probe_b"], pr          # sorted by name
assert [p["layer"] for p in pr] == [0, 1]
pa, pb = pr
assert pa["position"] == [0.3, 0.5, 0] and pa["box"] is None and pa["resolution"] == 8, pa
assert pa["desaturate"] == 0.5 and pa["directionality"] == 0.5 and pb["desaturate"] == 0
assert len(pb["box"]) == 16 and abs(pb["box"][0] - 0.5) < 1e-12 and abs(pb["box"][12] + 0.9) < 1e-12
# the softened SH: each colour halfway to its luminance, band 1 halved after (so 4 x band 1 is
# luminance + colour); probe_b (desaturate 0) keeps the cube's colours in band 0
for c in range(3):
    assert abs(pa["sh"][1][c] * 4 - (0.2126 * pa["cube_sh"][1][0] + 0.7152 * pa["cube_sh"][1][1] +
               0.0722 * pa["cube_sh"][1][2]) - pa["cube_sh"][1][c]) < 1e-5 * max(1, abs(pa["cube_sh"][1][c]))
    assert abs(pb["sh"][0][c] - pb["cube_sh"][0][c]) < 1e-6 * max(1, abs(pb["cube_sh"][0][c]))
# a lamp above a crate: the probe sees light (band 0 > 0), the sky too (the world is open)
assert all(pa["cube_sh"][0][c] > 0 for c in range(3)), pa["cube_sh"]
# the volume's SH at the capture point, as kiln sample reads the .kvol
sh = [l.split() for l in open("sample_a.txt") if l.startswith("sh")]
vals = [float(x) for l in open("sample_a.txt") for x in l.split()[1:] if l.startswith("sh")]
assert len(vals) == 16, open("sample_a.txt").read()
got = [x for row in pa["gi_sh"] for x in row]
assert all(abs(g - v) <= 1e-5 * max(1, abs(v)) for g, v in zip(got, vals)), (got, vals)
# the cube array: KTX2, RGBA16F, 8 x 8 faces, 6 faces, 2 layers, one level
b = open(d + "/a.probes.ktx2", "rb").read()
assert b[:12] == bytes([0xAB, 0x4B, 0x54, 0x58, 0x20, 0x32, 0x30, 0xBB, 0x0D, 0x0A, 0x1A, 0x0A])
fmt, ts, w, h, dd, layers, faces, levels = struct.unpack_from("<8I", b, 12)
assert (fmt, ts, w, h, dd, layers, faces, levels) == (97, 2, 8, 8, 0, 2, 6, 1), (fmt, w, h, dd, layers, faces, levels)
off, length = struct.unpack_from("<2Q", b, 80)
assert length == 2 * 6 * 8 * 8 * 8 and off + length == len(b)
PY
# the same bytes at -j 1
build_ok -j 1 world.wad.json -o o1
cmp_tree o o1
# the Vulkan baker (lavapipe here) bakes the probes' points as its samples: the same light,
# within 1% of band 0 (the backends agree to that, not to the bit: tests/test_bake_vk.c)
build_ok -j 1 --device vulkan world.wad.json -o ov
python3 - o/w/a.probes.json ov/w/a.probes.json <<'PY' || fail "the probes baked on Vulkan differ"
import json, sys
a, b = (json.load(open(f))["probes"] for f in sys.argv[1:3])
for p, q in zip(a, b):
    for k in ("cube_sh", "gi_sh"):
        scale = max(abs(x) for x in p[k][0])
        for r, s in zip(p[k], q[k]):
            for x, y in zip(r, s):
                assert abs(x - y) <= 0.01 * scale, (p["name"], k, x, y, scale)
PY
# a probe's setting is its volume's input alone
probes "0.3, 0.5, 0" '"resolution": 8, "desaturate": 1'
build_ok -j 2 --explain world.wad.json -o o
check_rebaked w/a
grep -q '"event":"planned","volume":"w/a".*reflection_probes' "$EVENTS" ||
	fail "--explain does not name the probes: $(grep planned "$EVENTS")"

# moved into volume b: a keeps probe_b, b gets probe_a (its own cube array of one)
probes "10.3, 0.5, 0" '"resolution": 8'
build_ok -j 2 world.wad.json -o o
check_rebaked w/a w/b
check_exist o/w/b.probes.ktx2 o/w/b.probes.json
python3 -c "
import json; ix = json.load(open('o/w/index.json')); v = {x['name']: x for x in ix['volumes']}
assert [p['name'] for p in v['a']['reflection_probes']] == ['probe_b']
assert [p['name'] for p in v['b']['reflection_probes']] == ['probe_a']" || fail "probes after the move"
# no probes left: their files go
sed -i 's|, "probe.gltf"\]|]|' world.wad.json
build_ok -j 2 world.wad.json -o o
check_not_exist o/w/a.probes.ktx2 o/w/a.probes.json o/w/b.probes.ktx2 o/w/b.probes.json
sed -i 's|"layers": \["rock.gltf", "lamp.gltf"\]|"layers": ["rock.gltf", "lamp.gltf", "probe.gltf"]|' world.wad.json
# a probe of another wad that sits in w's volume a, and one in an empty volume of its own (no
# geometry in reach: a cube of sky), under a sky
cp "$KILN_SOURCE_DIR/manifests/sky/sky_day.exr" day.exr
cp "$KILN_SOURCE_DIR/manifests/sky/sky_dusk.exr" dusk.exr
sed -i 's|"bake": {|"bake": {"sky": "day.exr", |' world.wad.json
visitors()
{
	cat > visit.gltf <<JSON
{"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0, 1]}],
 "nodes": [
  {"name": "visitor", "translation": [$1], "extras": {"kiln": {"reflection_probe": {"resolution": 8}}}},
  {"name": "lonely", "translation": [0, 50, 0], "extras": {"kiln": {"reflection_probe": {"resolution": 4}}}}]}
JSON
}
visitors "0.2, 0.9, -0.3"
cat > other.wad.json <<JSON
{"name": "v", "layers": ["visit.gltf"], "bake": {"sky": "day.exr", "rays": 16, "surfel_spacing": 0.25, "bounces": 1},
 "gi_volumes": [{"name": "up", "translation": [0, 50, 0], "voxel_size": 1.0}]}
JSON
build_ok -j 2 world.wad.json other.wad.json -o o
python3 - o <<'PY' || fail "probes across wads"
import json, sys
w = {v["name"]: v for v in json.load(open(sys.argv[1] + "/w/index.json"))["volumes"]}
v = {x["name"]: x for x in json.load(open(sys.argv[1] + "/v/index.json"))["volumes"]}
a = [(p["wad"], p["name"]) for p in w["a"]["reflection_probes"]]
assert a == [("v", "visitor"), ("w", "probe_b")], a   # wad, then name (probe_a is in b now)
lonely = v["up"]["reflection_probes"][0]
sky = json.load(open(sys.argv[1] + "/v/sky.json"))["sh"]
# nothing in reach: the cube is the sky (nearest EXR texels; sky.json projects them all)
for c in range(3):
    assert abs(lonely["cube_sh"][0][c] - sky[0][c]) <= 0.03 * sky[0][c], (lonely["cube_sh"], sky)
PY
# the sky's content, overwritten in place (no manifest or scene changed): the volumes with
# probes (a: probe_b, the visitor; b: probe_a; up: lonely) rebake, c does not
cp dusk.exr day.exr
build_ok -j 2 world.wad.json other.wad.json -o o
check_rebaked w/a w/b v/up
# the visitor moves (its wad's file alone changes) into w's volume b
visitors "10.2, 0.9, -0.3"
build_ok -j 2 world.wad.json other.wad.json -o o
check_rebaked w/a w/b
python3 -c "
import json; v = {x['name']: x for x in json.load(open('o/w/index.json'))['volumes']}
assert [p['name'] for p in v['b']['reflection_probes']] == ['visitor', 'probe_a'], v['b']
assert 'visitor' not in [p['name'] for p in v['a']['reflection_probes']]" || fail "the visitor did not move"
# the same as a build from scratch
build_ok -j 2 world.wad.json other.wad.json -o fresh
cmp_tree o fresh
# refused, naming the node, nothing written
refused()
{
	rc=0
	kiln build world.wad.json -o bad 2> err.txt || rc=$?
	[ $rc = 3 ] || fail "$1: exit $rc, expected 3 (invalid input)"
	grep -q "$2" err.txt || fail "$1: $(cat err.txt)"
	check_not_exist bad/w
}
probes "50, 0, 0" '"resolution": 8'
refused "outside every volume" "probe.gltf: node 'probe_a': reflection probe 'probe_a' at (50, 0, 0) lies in no GI volume"
probes "0.3, 0.5, 0" '"resolution": 12'
refused "resolution 12" "probe.gltf: node 'probe_a'.*'resolution' must be a power of two"
probes "0.3, 0.5, 0" '"resolutoin": 8'
refused "a misspelt key" "probe.gltf: node 'probe_a'.*unknown key 'resolutoin' (did you mean 'resolution'?)"
probes "0.3, 0.5, 0" '"resolution": 16'
refused "two resolutions in one volume" "node 'probe_a': reflection probe 'probe_a' has resolution 16, but 'probe_b' (probe.gltf: node 'probe_b') in the same GI volume 'a' has 8"
probes "0.3, 0.5, 0" '"directionality": 2'
refused "directionality 2" "'directionality' must be between 0 and 1, got 2"
echo ok
