#!/bin/bash
# A material's alphaMode and alphaCutoff are in the key of every volume its instances reach
# (cut-out materials bake differently), and only where they can change the bake: a BLEND
# material's cutoff is not (glTF reads it for MASK only), and back to opaque the old outputs
# come from the cache.
. "$(dirname "$0")/lib.sh"
make_world
build_ok world.wad.json
check_rebaked w/a w/b w/c
crate() { gltf box prefabs/crate.gltf --size 0.8 --color 0.7 0.3 0.2 --name crate "$@"; }
crate --alpha 0.5 --alpha-mode BLEND
kiln build -n world.wad.json > dry.txt
grep -q "would build w/a (key changed)" dry.txt || fail "-n does not list w/a after alphaMode BLEND: $(cat dry.txt)"
grep -q "would build w/b (key changed)" dry.txt || fail "-n does not list w/b after alphaMode BLEND"
! grep -q "w/c" dry.txt || fail "-n lists w/c, which the prefab does not reach"
build_ok world.wad.json
check_rebaked w/a w/b
cp out/w/a.kvol "$TMP/a-blend.kvol"
# a cutoff on a BLEND material changes nothing
crate --alpha 0.5 --alpha-mode BLEND --cutoff 0.9
kiln build --check world.wad.json > dry.txt || fail "a BLEND material's alphaCutoff put w/a out of date: $(cat dry.txt)"
# MASK: the cutoff decides where the holes are; 0.4 keeps the whole crate (alpha 0.5), 0.6 cuts it all away
crate --alpha 0.5 --alpha-mode MASK --cutoff 0.4
build_ok world.wad.json
check_rebaked w/a w/b
crate --alpha 0.5 --alpha-mode MASK --cutoff 0.6
build_ok world.wad.json
check_rebaked w/a w/b
cmp -s out/w/a.kvol "$TMP/a-blend.kvol" && fail "w/a baked the same with its crate cut away as half covered"
# and back: opaque again, the first build's outputs come from the cache
crate
build_ok world.wad.json
check_rebaked
check_cached w/a w/b
echo ok
