#!/bin/bash
# Fog in the bake (docs/baker.md "Fog", docs/outputs.md): a wad's "fog" reaches all of its
# volumes; a node's {"kiln": {"fog": {...}}} is a fog box that reaches the volumes whose
# influence region it overlaps, and only those rebake when it changes. index.json records the
# fog and which media each volume's bake crossed. Fog off gives the fog-free bytes exactly.
# The Vulkan baker bakes the same fog (within 1% of band 0), and bad fog is refused naming the
# file and line or the node, with nothing written.
. "$(dirname "$0")/lib.sh"
make_world
build_ok -j 2 world.wad.json -o clear
cp -a clear o

# the wad's fog: every volume rebakes, and its light changes
sed -i 's|"name": "w",|"name": "w", "fog": {"density": 0.4, "albedo": [0.9, 0.8, 0.7]},|' world.wad.json
build_ok -j 2 --explain world.wad.json -o o
check_rebaked w/a w/b w/c
grep -q '"event":"planned","volume":"w/a".*"fog"' "$EVENTS" || fail "--explain does not name the fog: $(grep planned "$EVENTS" | head -1)"
cmp -s clear/w/a.kvol o/w/a.kvol && fail "the fog did not change volume a"
kiln sample clear 0.3 0.5 0.2 > clear.txt && kiln sample o 0.3 0.5 0.2 > fog.txt || fail "kiln sample"
python3 - o/w/index.json clear.txt fog.txt <<'PY' || fail "the wad's fog"
import json, sys
ix = json.load(open(sys.argv[1]))
f = ix["fog"]
assert f == {"density": 0.4, "albedo": [0.9, 0.8, 0.7], "falloff_height": None, "falloff_base": 0.0}, f
assert "fog_boxes" not in ix
for v in ix["volumes"]:
    assert v["fog"] == {"wad_fog": True, "boxes": []}, v
def band0(path):
    (row,) = [l.split() for l in open(path) if l.startswith("sh0:")]
    return [float(x) for x in row[1:5]]
c, g = band0(sys.argv[2]), band0(sys.argv[3])
# the fog scatters the lamp's light a metre away (band 0 RGB several times the clear one); a
# homogeneous fog fills all of space, so no sky reaches through it (A 0)
assert all(b > 2 * a > 0 for a, b in zip(c[:3], g[:3])), (c, g)
assert c[3] > 1 and g[3] == 0, (c, g)
PY
# the same bytes at -j 1
build_ok -j 1 world.wad.json -o o1
cmp_tree o o1
# the Vulkan baker (lavapipe here) carries the light through the same fog: within 1% of band 0
build_ok -j 1 --device vulkan world.wad.json -o ov
python3 - <<'PY' || fail "the fog baked on Vulkan differs"
import subprocess, os
kiln = os.environ["KILN_BIN"]
for x in (0.3, -0.8, 1.1):     # volume a, lit by the lamp (b and c are dark)
    rows = []
    for out in ("o", "ov"):
        txt = subprocess.run([kiln, "sample", out, str(x), "0.5", "0.2"], capture_output=True, text=True, check=True).stdout
        (row,) = [l.split() for l in txt.splitlines() if l.startswith("sh0:")]
        rows.append([float(v) for v in row[1:4]])
    scale = max(rows[0])
    assert scale > 0 and all(abs(p - q) <= 0.01 * scale for p, q in zip(*rows)), (x, rows)
PY

# a fog box around crate_b (volume b's region only), with a height falloff
cat > mist.gltf <<'JSON'
{"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
 "nodes": [{"name": "mist", "translation": [10, 0.5, 0], "scale": [1.2, 1, 1.2],
   "extras": {"kiln": {"fog": {"density": 1.5, "falloff_height": 0.8, "albedo": [1, 1, 1]}}}}]}
JSON
sed -i 's|"layers": \["rock.gltf", "lamp.gltf"\]|"layers": ["rock.gltf", "lamp.gltf", "mist.gltf"]|' world.wad.json
build_ok -j 2 world.wad.json -o o
check_rebaked w/b
python3 - o/w/index.json <<'PY' || fail "the fog box in index.json"
import json, sys
ix = json.load(open(sys.argv[1]))
(b,) = ix["fog_boxes"]
assert b["name"] == "mist" and b["density"] == 1.5 and b["falloff_height"] == 0.8 and b["albedo"] == [1, 1, 1], b
assert abs(b["transform"][0] - 1.2) < 1e-12 and abs(b["transform"][12] - 10) < 1e-12, b
v = {x["name"]: x for x in ix["volumes"]}
assert v["b"]["fog"] == {"wad_fog": True, "boxes": [["w", "mist"]]}, v["b"]
assert v["a"]["fog"]["boxes"] == [] and v["c"]["fog"]["boxes"] == []
PY
# its density changes: b alone again
sed -i 's|"density": 1.5|"density": 0.9|' mist.gltf
build_ok -j 2 world.wad.json -o o
check_rebaked w/b
# moved far from every volume: it reaches none, and b is back to the wad's fog alone, a key
# baked before (the cache has it)
sed -i 's|"translation": \[10, 0.5, 0\]|"translation": [60, 0.5, 0]|' mist.gltf
build_ok -j 2 world.wad.json -o o
check_rebaked
check_cached w/b
sed -i 's|, "mist.gltf"\]|]|' world.wad.json
build_ok -j 2 world.wad.json -o nomist
for f in a b c; do cmp -s o/w/$f.kvol nomist/w/$f.kvol || fail "a fog box out of reach changed volume $f"; done

# fog off: the bytes of a world that never had fog (index.json included)
sed -i 's| "fog": {"density": 0.4, "albedo": \[0.9, 0.8, 0.7\]},||' world.wad.json
build_ok -j 2 world.wad.json -o o
check_cached w/a w/b w/c # o began as a copy of clear: its cache holds those keys
cmp_tree o clear
build_ok -j 2 world.wad.json -o again # and baked afresh
check_rebaked w/a w/b w/c
cmp_tree again clear
# a fog of density 0 is none: the same bytes
sed -i 's|"name": "w",|"name": "w", "fog": {"density": 0},|' world.wad.json
build_ok -j 2 world.wad.json -o zero
python3 -c "
import json; ix = json.load(open('zero/w/index.json'))
assert ix['fog']['density'] == 0 and all('fog' not in v for v in ix['volumes'])" || fail "density 0"
for f in a b c; do cmp -s clear/w/$f.kvol zero/w/$f.kvol || fail "density 0 changed volume $f"; done
sed -i 's| "fog": {"density": 0},||' world.wad.json

# refused, with nothing written
refused()
{
	rc=0
	kiln build world.wad.json -o bad 2> err.txt || rc=$?
	[ $rc = "$1" ] || fail "$2: exit $rc, expected $1: $(cat err.txt)"
	grep -q "$2" err.txt || fail "expected [$2]: $(cat err.txt)"
	check_not_exist bad/w
}
sed -i 's|"name": "w",|"name": "w", "fog": {"density": 0.4, "albdo": [1, 1, 1]},|' world.wad.json
refused 3 "world.wad.json:2:.*unknown key 'albdo' (did you mean 'albedo'?)"
sed -i 's|"albdo": \[1, 1, 1\]|"albedo": [1, 1.2, 1]|' world.wad.json
refused 3 "world.wad.json:2:.*'albedo\[1\]' must be between 0 and 1"
sed -i 's|"albedo": \[1, 1.2, 1\]|"albedo": [1, 1, 1]|' world.wad.json
cat > mist.gltf <<'JSON'
{"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
 "nodes": [{"name": "mist", "translation": [10, 0.5, 0],
   "extras": {"kiln": {"fog": {"density": -1}}}}]}
JSON
sed -i 's|"layers": \["rock.gltf", "lamp.gltf"\]|"layers": ["rock.gltf", "lamp.gltf", "mist.gltf"]|' world.wad.json
refused 3 "mist.gltf: node 'mist': in 'fog': 'density' must be >= 0, got -1"
sed -i 's|"density": -1|"density": 1|; s|"translation": \[10, 0.5, 0\]|"translation": [10, 0.5, 0], "scale": [1, 0, 1]|' mist.gltf
refused 3 "node 'mist': fog box 'mist': its transform is degenerate"
sed -i 's|, "scale": \[1, 0, 1\]||' mist.gltf
# a prefab's manifest cannot carry a wad's fog (it would fill all of space for whoever places it)
cat > prefabs/misty.wad.json <<'JSON'
{"name": "misty", "layers": [],
 "fog": {"density": 0.1}}
JSON
sed -i 's|"refnodes": \[|"refnodes": [{"name": "misty_a", "ref": "prefabs/misty.wad.json"},|' world.wad.json
refused 3 "misty.wad.json:2:9: 'fog' fills all of space for a wad's own GI volumes, so a prefab cannot carry one (this manifest is placed by refnode 'misty_a')"
echo ok
