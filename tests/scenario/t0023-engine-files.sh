#!/bin/bash
# A variable-resolution volume's engine files (issue #23): <volume>.indirection.ktx2 and
# <volume>.blocks.ktx2 are outputs like the others: written by its bake and only its (a
# uniform volume gets neither), in its cache entry, its build log (deleted or edited, they come
# back from the cache without a bake), listed in index.json with their role, and gone when the
# volume turns uniform. A cache entry written before they existed (eight files) is a miss, not
# a failure: the volume bakes and the entry is written whole.
. "$(dirname "$0")/lib.sh"
gltf box floor.gltf --size 6 --name floor --at 0 -3.2 0
gltf light lamp.gltf --type point --at 0 1 0 --range 6 --intensity 40 --name lamp
world()
{
	cat > world.wad.json <<JSON
{
  "name": "w",
  "layers": ["floor.gltf", "lamp.gltf"],
  "gi_volumes": [
    {"name": "v", "translation": [0, 1, 0], "scale": [4, 1, 4], "voxel_size": 1.0,
     "variable_resolution": $1, "memory_budget": 20000},
    {"name": "u", "translation": [20, 1, 0], "scale": [2, 1, 2], "voxel_size": 1.0}
  ],
  $SMALL_BAKE
}
JSON
}
world true
build_ok world.wad.json
check_rebaked w/u w/v
check_exist out/w/v.indirection.ktx2 out/w/v.blocks.ktx2 out/w/v.kvol out/w/u.kvol
check_not_exist out/w/u.indirection.ktx2 out/w/u.blocks.ktx2

# the cache entries: ten files for v, the eight of before for u
key_of() { python3 -c 'import json,sys; print([e["key"] for e in map(json.loads, open(sys.argv[1])) if e.get("volume") == sys.argv[2] and "key" in e][0])' "$EVENTS" "$1"; }
kv=$(key_of w/v)
ku=$(key_of w/u)
names() { awk 'NR > 1 {print $3}' "out/.kiln/cache/ac/$1" | sort | tr '\n' ' '; }
[ "$(names "$kv")" = "band0.exr blocks.ktx2 indirection.ktx2 kvol res.png sh0.ktx2 sh1.ktx2 sh2.ktx2 sh3.ktx2 skyvis.exr " ] ||
	fail "v's cache entry: $(names "$kv")"
[ "$(names "$ku")" = "band0.exr kvol res.png sh0.ktx2 sh1.ktx2 sh2.ktx2 sh3.ktx2 skyvis.exr " ] ||
	fail "u's cache entry: $(names "$ku")"

# index.json: files and textures by role, the GiVolume constants
python3 - out/w/index.json <<'PY' || fail "index.json"
import json, sys
idx = json.load(open(sys.argv[1]))
vols = {v["name"]: v for v in idx["volumes"]}
v, u = vols["v"], vols["u"]
assert v["layout"] == 1 and u["layout"] == 0, (v["layout"], u["layout"])
assert v["files"]["indirection.ktx2"] == "v.indirection.ktx2" and v["files"]["blocks.ktx2"] == "v.blocks.ktx2"
assert "indirection.ktx2" not in u["files"] and "blocks.ktx2" not in u["files"], u["files"]
roles = lambda x: [t["role"] for t in x["textures"]]
assert roles(v) == ["sh0", "sh1", "sh2", "sh3", "indirection", "blocks"], roles(v)
assert roles(u) == ["sh0", "sh1", "sh2", "sh3"], roles(u)
t = {e["role"]: e for e in v["textures"]}
assert t["indirection"]["format"] == "R32_UINT" and t["indirection"]["vk_format"] == 98
assert t["indirection"]["dims"] == v["indirection_dims"] and t["indirection"]["type"] == "3d"
cx, cy, cz = v["indirection_dims"]
assert t["blocks"]["format"] == "R32G32B32A32_SFLOAT" and t["blocks"]["dims"] == [6 * cx, cy * cz]
assert t["blocks"]["type"] == "2d" and t["blocks"]["filter"] == "nearest"
assert t["sh0"]["filter"] == "linear" and t["sh0"]["dims"] == v["dims"]
g = v["gi_volume"]
assert g["indirection"] == [cx, cy, cz, 1] and g["dims"] == v["dims"] + [0], g
assert u["gi_volume"]["indirection"][3] == 0
# world_to_local is the inverse of the box transform: the box's centre maps to 0
m, w2l = u["transform"], u["gi_volume"]["world_to_local"]
c = m[12:15]
loc = [sum(w2l[k * 4 + a] * c[k] for k in range(3)) + w2l[12 + a] for a in range(3)]
assert max(abs(x) for x in loc) < 1e-12, loc
PY

build_ok world.wad.json
check_noop
snapshot "$TMP/ref"

# deleted, or edited: back from the cache, no bake
rm out/w/v.blocks.ktx2
build_ok world.wad.json
check_rebaked
check_cached w/v
printf 'x' >> out/w/v.indirection.ktx2
build_ok world.wad.json
check_rebaked
check_cached w/v
snapshot "$TMP/got"
cmp_tree "$TMP/ref" "$TMP/got"

# turned uniform: the two files go (index.json no longer lists them); back: from the cache
world false
build_ok world.wad.json
check_rebaked w/v
check_not_exist out/w/v.indirection.ktx2 out/w/v.blocks.ktx2
grep -q "indirection.ktx2\|blocks.ktx2" out/w/index.json && fail "index.json still lists the tables"
world true
build_ok world.wad.json
check_rebaked
check_cached w/v
snapshot "$TMP/got"
cmp_tree "$TMP/ref" "$TMP/got"

# an entry of eight files (an older kiln's) for v: a miss; v bakes and its entry is whole again
python3 - "out/.kiln/cache/ac/$kv" <<'PY'
import sys
p = sys.argv[1]
lines = open(p).read().splitlines(True)
open(p, "w").write("".join(l for l in lines if not l.rstrip().endswith((" indirection.ktx2", " blocks.ktx2"))))
PY
[ "$(names "$kv" | wc -w)" = 8 ] || fail "the edited entry: $(names "$kv")"
rm out/w/v.*
build_ok world.wad.json
check_rebaked w/v
check_cached
[ "$(names "$kv" | wc -w)" = 10 ] || fail "v's entry after the bake: $(names "$kv")"
snapshot "$TMP/got"
cmp_tree "$TMP/ref" "$TMP/got"

kiln clean -o out
check_not_exist out/w/v.indirection.ktx2 out/w/v.blocks.ktx2
echo ok
