#!/bin/bash
# Builds killed with SIGKILL at many points, each followed by a full build, leave the same
# bytes as a clean build. The kill times only choose where to kill; the assertion is on bytes.
. "$(dirname "$0")/lib.sh"
make_world
sed -i 's|"rays": 16|"rays": 64|' world.wad.json
build_ok -o clean world.wad.json
rm -rf "$TMP/ref" && cp -a clean "$TMP/ref" && rm -rf "$TMP/ref/.kiln"
for t in 0.002 0.005 0.01 0.02 0.03 0.05 0.08 0.12 0.2; do
	rm -rf out
	# the prefab changes between rounds too, so killed builds also leave stale outputs behind
	"${KILN[@]}" build -o out world.wad.json > /dev/null 2>&1 & pid=$!
	sleep "$t"
	kill -KILL "$pid" 2>/dev/null || true
	wait "$pid" 2>/dev/null || true
	build_ok world.wad.json
	snapshot "$TMP/got"
	cmp_tree "$TMP/ref" "$TMP/got"
	# and a kill of an incremental build over a complete output directory
	gltf box prefabs/crate.gltf --size 0.8 --color 0.1 0.1 0.9 --name crate
	"${KILN[@]}" build -o out world.wad.json > /dev/null 2>&1 & pid=$!
	sleep "$t"
	kill -KILL "$pid" 2>/dev/null || true
	wait "$pid" 2>/dev/null || true
	gltf box prefabs/crate.gltf --size 0.8 --color 0.7 0.3 0.2 --name crate
	build_ok world.wad.json
	snapshot "$TMP/got"
	cmp_tree "$TMP/ref" "$TMP/got"
done
echo ok
