#!/usr/bin/env bash
# The first of the README's two commands: installs what is missing (Debian 12 packages),
# builds kiln, and bakes the sample world in manifests/ into out/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo
cmake --build build
./build/kiln check manifests/forest/forest.wad.json
./build/kiln build manifests/forest/forest.wad.json -o out
echo "setup: baked the sample world into out/ (try: ./build/kiln sample out 2 1.2 -2 --normal 0 1 0; README.md shows its answer)"
