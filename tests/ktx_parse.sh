#!/bin/bash
# The KTX2 files kiln writes, read by ktx-parse (npm), a KTX 2.0 reader and writer of its own
# (tests/ktx_parse/check.mjs says what is checked): every kind kiln writes, from a small world
# of four volumes, uniform and variable resolution, with the default (half, UNORM) and float
# storage. ktx-parse 2.0.0 is installed with npm into KILN_NPM_PREFIX (the build folder) on
# the first run; without node and npm, or where the npm registry cannot be reached, the test
# is skipped (exit 77) and says why.
. "$(dirname "$0")/scenario/lib.sh"
: "${KILN_NPM_PREFIX:?KILN_NPM_PREFIX must name the folder npm installs ktx-parse into}"
command -v node > /dev/null && command -v npm > /dev/null ||
	{ echo "ktx_parse: skipped: node and npm are not installed"; exit 77; }
if [ ! -f "$KILN_NPM_PREFIX/node_modules/ktx-parse/package.json" ]; then
	mkdir -p "$KILN_NPM_PREFIX"
	timeout 300 npm install --prefix "$KILN_NPM_PREFIX" --no-save --no-package-lock --no-audit \
		--no-fund ktx-parse@2.0.0 > npm.log 2>&1 ||
		{ cat npm.log; echo "ktx_parse: skipped: npm could not install ktx-parse@2.0.0"; exit 77; }
fi
gltf box floor.gltf --size 6 --name floor --at 0 -3.2 0
gltf light lamp.gltf --type point --at 0 1 0 --range 6 --intensity 40 --name lamp
cat > world.wad.json <<JSON
{
  "name": "w",
  "layers": ["floor.gltf", "lamp.gltf"],
  "gi_volumes": [
    {"name": "a", "translation": [0, 1, 0], "scale": [2, 1, 2]},
    {"name": "b", "translation": [10, 1, 0], "scale": [2, 1, 2], "band0_float32": true,
     "compression": false},
    {"name": "c", "translation": [0, 1, 20], "scale": [4, 1, 4], "variable_resolution": true,
     "memory_budget": 20000},
    {"name": "d", "translation": [20, 1, 20], "scale": [4, 1, 4], "variable_resolution": true,
     "memory_budget": 20000, "compression": false, "band0_float32": true}
  ],
  $SMALL_BAKE
}
JSON
build_ok world.wad.json
[ "$(ls out/w/*.ktx2 | wc -l)" = 20 ] || fail "expected 20 KTX2 files: $(ls out/w)"
node "$HERE/../ktx_parse/check.mjs" "$KILN_NPM_PREFIX" out w || fail "ktx-parse"
echo ok
