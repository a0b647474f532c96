#!/bin/bash
# What must not rebake: a light moved between places that do not reach a volume (only the
# volume it leaves rebakes); a new sky (nothing rebakes, sky.json changes); a renamed file
# with the same content. What must: a bake setting rebakes the volumes it applies to, and so
# does a variable-resolution setting, the final gather's directions and the backend.
. "$(dirname "$0")/lib.sh"
make_world
cp "$KILN_SOURCE_DIR/manifests/sky/sky_day.exr" day.exr
cp "$KILN_SOURCE_DIR/manifests/sky/sky_dusk.exr" dusk.exr
sed -i 's|"bake": {|"bake": {"sky": "day.exr", |' world.wad.json
build_ok world.wad.json
check_rebaked w/a w/b w/c
check_exist out/w/sky.json
cp out/w/sky.json "$TMP/sky1.json"

# the lamp (range 3) leaves a for a place no volume reaches: a rebakes, b and c do not
gltf light lamp.gltf --type point --at 0 40 0 --range 3 --intensity 20 --name lamp
build_ok world.wad.json
check_rebaked w/a
# moved again, still reaching nothing: nothing rebakes
gltf light lamp.gltf --type point --at 5 -40 0 --range 3 --intensity 20 --name lamp
build_ok world.wad.json
check_rebaked
check_cached

# the sky: no rebake, the sky's SH changes
sed -i 's|"sky": "day.exr"|"sky": "dusk.exr"|' world.wad.json
build_ok world.wad.json
check_rebaked
check_cached
cmp -s out/w/sky.json "$TMP/sky1.json" && fail "sky.json did not change with the sky"

# a file renamed, content unchanged, its reference updated: nothing rebakes
mv rock.gltf stone.gltf
sed -i 's|"rock.gltf"|"stone.gltf"|' world.wad.json
build_ok world.wad.json
check_rebaked
check_cached

# a bake setting of one volume rebakes that volume
sed -i 's|{"name": "b", \(.*\)"voxel_size": 1.0}|{"name": "b", \1"voxel_size": 1.0, "bake": {"rays": 24}}|' world.wad.json
grep -q '"rays": 24' world.wad.json || fail "test setup: sed did not apply"
build_ok --explain world.wad.json
check_rebaked w/b
grep -q '{"input":"setting","change":"changed","field":"rays","old":"16","new":"24"}' "$EVENTS" || fail "--explain does not name the setting"
# the final gather's directions: 2 x rays until authored, then what is written
sed -i 's|"bake": {"rays": 24}|"bake": {"rays": 24, "final_gather_rays": 96}|' world.wad.json
grep -q '"final_gather_rays": 96' world.wad.json || fail "test setup: sed did not apply"
build_ok --explain world.wad.json
check_rebaked w/b
grep -q '"field":"final_gather_rays","old":"48","new":"96"' "$EVENTS" || fail "--explain does not name final_gather_rays"
# the backend is in the key, and -n --explain says so (vulkan need not be present: nothing bakes)
kiln build -n --explain --device vulkan world.wad.json > dry.txt
grep -q "would build w/a (key changed)" dry.txt || fail "-n --device vulkan does not rebuild w/a"
grep -q "setting backend: cpu -> vulkan" dry.txt || fail "-n --explain does not name the backend: $(cat dry.txt)"
# a wad-wide setting rebakes the others (b overrides rays, not bounces)
sed -i 's|"bounces": 1|"bounces": 2|' world.wad.json
build_ok world.wad.json
check_rebaked w/a w/b w/c

# variable resolution's settings: the indirection cell edge shapes the grid (a 3 m box in 1 m
# cells is 3 x 3 x 3), and a change to it rebakes that volume alone, named by --explain
sed -i 's|{"name": "c", \(.*\)"voxel_size": 1.0}|{"name": "c", \1"voxel_size": 0.5, "variable_resolution": true, "indirection_cell": 1.0}|' world.wad.json
grep -q '"indirection_cell": 1.0' world.wad.json || fail "test setup: sed did not apply"
build_ok world.wad.json
check_rebaked w/c
kiln inspect out/w/c.kvol | grep -q "indirection: 3x3x3 cells" || fail "1 m cells: not 3x3x3"
sed -i 's|"indirection_cell": 1.0|"indirection_cell": 1.5, "max_block": 2|' world.wad.json
build_ok --explain world.wad.json
check_rebaked w/c
grep -q '"field":"indirection_cell","old":"1","new":"1.5"' "$EVENTS" || fail "--explain does not name indirection_cell"
grep -q '"field":"max_block","old":"9","new":"2"' "$EVENTS" || fail "--explain does not name max_block"
# ... which share one lattice of 3 x 3 x 3 samples: the whole atlas, every texel read
kiln inspect out/w/c.kvol | grep -q "indirection: 2x2x2 cells (8), blocks 2^3 8, .*atlas 3x3x3, 0.0% unclaimed" ||
  fail "1.5 m cells, blocks of at most 2^3: not 2x2x2 cells of 2^3 on a 3x3x3 lattice"
echo ok
