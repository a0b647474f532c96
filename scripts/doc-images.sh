#!/usr/bin/env bash
# doc-images.sh - regenerates the pictures of docs/outputs.md and docs/debug.md (docs/img/*.png)
# from the sample world, with the tools users have: `kiln inspect FILE --png OUT.png` and
# `kiln render`.
#
#   bash scripts/doc-images.sh            # kiln = build/kiln, outputs in out/ (scripts/setup.sh's)
#   KILN=/tmp/b/kiln OUT=/tmp/o bash scripts/doc-images.sh
#
# It builds the sample world into OUT first (`kiln build`: nothing to do when setup.sh already
# baked it), then draws. The bake is deterministic, so the same kiln gives the same bytes.
set -euo pipefail
cd "$(dirname "$0")/.."
KILN=${KILN:-build/kiln}
OUT=${OUT:-out}
IMG=docs/img
if [ ! -x "$KILN" ]; then
	echo "doc-images: no kiln at $KILN: run scripts/setup.sh, or set KILN" >&2
	exit 2
fi
"$KILN" build manifests/forest/forest.wad.json -o "$OUT"
mkdir -p "$IMG"
# the porch (a uniform 10 x 7 x 8 grid): its two EXR debug slices, 8 pixels a voxel
"$KILN" inspect "$OUT/house/porch.band0.exr" --png "$IMG/porch.band0.png" --scale 8
"$KILN" inspect "$OUT/house/porch.skyvis.exr" --png "$IMG/porch.skyvis.png" --scale 8
# the interior's container (variable resolution): band 0 of its atlas, 4 pixels a texel
"$KILN" inspect "$OUT/house/interior.kvol" --png "$IMG/interior.kvol.png" --scale 4
# the resolution images as kiln writes them: uniform (clearing) and variable (interior)
cp "$OUT/forest/clearing.res.png" "$IMG/clearing.res.png"
cp "$OUT/house/interior.res.png" "$IMG/interior.res.png"
# kiln render (docs/debug.md): the lot lit, its GI resolution, and the house's interior
W=forest/forest.wad.json
"$KILN" render "manifests/$W" --out "$OUT" --from 20 6 20 --at 0 1 0 --size 480x270 -o "$IMG/render.lot.png"
"$KILN" render "manifests/$W" --out "$OUT" --from 20 6 20 --at 0 1 0 --size 480x270 --view resolution \
	-o "$IMG/render.lot.resolution.png"
"$KILN" render "manifests/$W" --out "$OUT" --from 5 1.5 -0.5 --at 0 1 -3.5 --size 480x270 \
	-o "$IMG/render.interior.png"
echo "doc-images: wrote $(ls "$IMG"/*.png | wc -l) pictures in $IMG/"
