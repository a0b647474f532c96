#!/bin/bash
# A first build bakes every volume; a second is a no-op that does not load the world; a touch
# without an edit is still a no-op (content, not timestamps); deleting an output restores it
# from the cache without a bake.
. "$(dirname "$0")/lib.sh"
make_world
build_ok world.wad.json
check_rebaked w/a w/b w/c
check_exist out/w/a.kvol out/w/a.sh0.ktx2 out/w/a.sh3.ktx2 out/w/a.band0.exr out/w/a.skyvis.exr out/w/index.json
snapshot "$TMP/clean"
build_ok world.wad.json
check_noop
check_rebaked
touch rock.gltf prefabs/crate.gltf world.wad.json
build_ok world.wad.json
check_noop
# no WAD: the last build's wads
build_ok
check_noop
rm out/w/b.kvol
build_ok world.wad.json
check_rebaked
check_cached w/b
snapshot "$TMP/snap2"
cmp_tree "$TMP/clean" "$TMP/snap2"
echo ok
