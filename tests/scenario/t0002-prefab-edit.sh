#!/bin/bash
# Editing a prefab rebakes exactly the volumes its instances reach (a and b, not c), -n shows
# that plan without baking, and --explain names the prefab file and mesh.
. "$(dirname "$0")/lib.sh"
make_world
build_ok world.wad.json
check_rebaked w/a w/b w/c
cp out/w/c.kvol "$TMP/c.kvol"
gltf box prefabs/crate.gltf --size 0.8 --color 0.1 0.9 0.2 --name crate
kiln build -n world.wad.json > dry.txt
grep -q "would build w/a (key changed)" dry.txt || fail "-n does not list w/a"
grep -q "would build w/b (key changed)" dry.txt || fail "-n does not list w/b"
! grep -q "w/c" dry.txt || fail "-n lists w/c, which the prefab does not reach"
grep -q "instance changed: prefabs/crate.gltf#crate" dry.txt || fail "-n does not explain"
# -n changed nothing: a real build still has the work to do
build_ok --explain world.wad.json
check_rebaked w/a w/b
grep -q '"event":"planned","volume":"w/a".*"explain":{"previous":true,"changes":\[{"input":"instance","change":"changed","object":"prefabs/crate.gltf#crate","file":"prefabs/crate.gltf","via":\["world.wad.json","prefabs/crate.gltf"\],"count":1}' "$EVENTS" ||
	fail "--explain does not name the prefab: $(cat "$EVENTS")"
cmp -s out/w/c.kvol "$TMP/c.kvol" || fail "w/c's output changed"
# and back: the old outputs come from the cache
gltf box prefabs/crate.gltf --size 0.8 --color 0.7 0.3 0.2 --name crate
build_ok world.wad.json
check_rebaked
check_cached w/a w/b
echo ok
