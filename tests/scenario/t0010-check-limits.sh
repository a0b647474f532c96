#!/bin/bash
# What a new user trips on (limits and silent changes), found by kiln check, each of which
# failed before its fix:
# - a 10 km volume at 1 cm voxels over a 10 km ground passed kiln check and failed only in
#   the bake (about 1e10 surfels), or tried to allocate an 8.6 GB <volume>.res.png: now
#   refused by kiln check (exit 3, file:line:col, the estimate, the limit and the setting),
#   at once; so is a variable-resolution box of too many indirection cells;
# - kiln check --verbose prints each volume's estimates: checked against numbers computed
#   here by hand (the grid rule of pipeline/bake/gather.c, re-done in Python);
# - a transform value of 1e39 (a double, no float) was accepted in manifests and glTF nodes:
#   refused, exit 3, naming file:line:col or the glTF node;
# - a wad with no GI volumes baked nothing without a word: a note on stderr, exit 0;
# - kiln sample --normal 0 0 0 was silently +Y: a usage error (exit 2).
. "$(dirname "$0")/lib.sh"

expect_rc()
{
	local want=$1 rc=0
	shift
	"$@" > "$TMP/check.out" 2> "$TMP/check.err" || rc=$?
	[ "$rc" = "$want" ] || { cat "$TMP/check.err" >&2; fail "$* exited $rc, expected $want"; }
}
# Every number the checks below expect, computed here by hand (one python3: it starts slowly):
#  SURF, FIT   the 10 km volume's surfels and the surfel_spacing that fits (kp_surfelize_far's
#              rounding): the region is the box grown by the 2 m margin; the ground's top (a
#              10 km square) lies in it, and 2 m of each of its four sides, at its 0.1 m
#  SFINE, NFINE the fine volume's surfel spacing where none is authored (a quarter of the
#              voxel its budget coarsens it to) and its surfels on the 24 m^2 box
#  FITC        the indirection_cell that fits a 400 x 100 x 400 m box: its volume over 2^24,
#              cube-rooted, 1% up, to centimetres (kp_varres_plan's rounding)
#  D, VS, VOX  a 4 m box at 0.05 m voxels in 1 MiB at 20 bytes a voxel: the grid rule of
#              pipeline/bake/gather.c (coarsen by the cube root of the overshoot, at least 1%)
eval "$(python3 - <<'PY'
import math
a = 10000.0**2 + 4 * 10000 * 2
est = a / 0.1**2
raw = 0.1 * math.sqrt(est / 2**27) * 1.001
unit = 10 ** (math.floor(math.log10(raw)) - 2)
print("SURF=%.3g FIT=%g" % (est, math.ceil(raw / unit) * unit))
print("FITC=%g" % (math.ceil((400 * 100 * 400 / 2**24) ** (1 / 3) * 1.01 * 100) / 100))
vs, budget = 0.05, 1048576
while True:
    d = min(max(math.ceil(4 / vs - 1e-9), 1), 4096)
    if d ** 3 * 20 <= budget:
        break
    s = (d ** 3 * 20 / budget) ** (1 / 3)
    vs *= s if s > 1.01 else 1.01
print("D=%d VS=%g VOX=%g" % (d, vs, 4 / d))
print("SFINE=%g NFINE=%.0f" % (0.25 * vs, 24 / (0.25 * vs) ** 2))
PY
)"
err_has() { grep -qF -- "$1" "$TMP/check.err" || { cat "$TMP/check.err" >&2; fail "stderr lacks: $1"; }; }
out_has() { grep -qxF -- "$1" "$TMP/check.out" || { cat "$TMP/check.out" >&2; fail "stdout lacks the line: $1"; }; }

# ---- 1. the 10 km volume at 1 cm voxels over a 10 km ground ----
gltf box ground.gltf --size 10000 --at 0 -5000 0 --name ground
cat > big.wad.json <<'JSON'
{"name": "big", "layers": ["ground.gltf"],
 "gi_volumes": [
  {"name": "world", "translation": [0, 85, 0], "scale": [5000, 85, 5000], "voxel_size": 0.01,
   "bake": {"surfel_spacing": 0.1}}
 ]}
JSON
expect_rc 3 kiln check big.wad.json
[ "$SURF" = 1e+10 ] && [ "$FIT" = 0.865 ] || fail "hand computation: $SURF surfels, fit $FIT"
err_has "big.wad.json:3:3: volume 'big/world': about $SURF surfels (1.001e+08 m^2 of surface in the region at surfel_spacing 0.1 m), over the 134217728 allowed: set surfel_spacing to $FIT m or more"
# its res.png: a uniform box drawn on 4 m cells (at most 1023 an axis), 8 pixels a cell:
# 1023 x 43 x 1023 cells (x, y, z), its 1023 z-slices of 1023 x 43 cells side by side with a
# 1-pixel line between (8.6 GB of pixels, wider than libpng writes)
W=$((1023 * (1023 * 8 + 1) - 1)); H=$((43 * 8))
err_has "big.wad.json:3:3: volume 'big/world': its debug image world.res.png would be $W x $H pixels ($((W * H * 3)) bytes), over the 1000000 pixels a side a PNG may have: split the box"
# kiln build makes the grid's estimates as the volume's bake starts: the volume fails (exit 1)
# with kiln check's message, before any bake work, and has no outputs
expect_rc 1 kiln build -o outbig big.wad.json
err_has "kiln: FAILED big/world: "
err_has "big.wad.json:3:3: volume 'big/world': its debug image world.res.png would be $W x $H pixels"
! grep -q "bake big/world  " "$TMP/check.err" || fail "the bake started: $(cat "$TMP/check.err")"
[ ! -e outbig/big/world.kvol ] || fail "an over-limit volume has outputs"
# the surfels are counted on the triangles the bake gathers anyway, and refused before any
# surfel is cut, with kiln check's words: a 200 m ground at 1 cm surfels (4.16e4 m^2 in the
# region: its top, 200 x 200 + 4 sides x 200 m x 2 m of margin, over 1e-4 m^2 a surfel)
gltf box g200.gltf --size 200 --at 0 -100 0 --name ground
cat > s200.wad.json <<'JSON'
{"name": "s", "layers": ["g200.gltf"],
 "gi_volumes": [{"name": "v", "translation": [0, 2, 0], "scale": [100, 2, 100], "voxel_size": 4,
   "bake": {"surfel_spacing": 0.01}}]}
JSON
expect_rc 3 kiln check s200.wad.json
err_has "s200.wad.json:2:17: volume 's/v': about 4.16e+08 surfels (4.16e+04 m^2 of surface in the region at surfel_spacing 0.01 m), over the 134217728 allowed"
expect_rc 1 kiln build -o out200 s200.wad.json
err_has "kiln: FAILED s/v: "
err_has "s200.wad.json:2:17: volume 's/v': about 4.16e+08 surfels (4.16e+04 m^2 of surface in the region at surfel_spacing 0.01 m), over the 134217728 allowed"
[ ! -e out200/s/v.kvol ] || fail "an over-limit volume has outputs"
# with the spacing it names, the surfels pass (the image still does not)
sed -i 's/"surfel_spacing": 0.1}/"surfel_spacing": 0.865}/' big.wad.json
expect_rc 3 kiln check big.wad.json
! grep -q surfels "$TMP/check.err" || fail "surfel_spacing 0.865 is still refused: $(cat "$TMP/check.err")"
err_has "world.res.png would be"

# ---- 2. a variable-resolution box of too many indirection cells ----
cat > vr.wad.json <<'JSON'
{"name": "vr", "layers": [],
 "gi_volumes": [
  {"name": "fine", "scale": [200, 50, 200], "variable_resolution": true,
   "indirection_cell": 0.5}
 ]}
JSON
# 400 x 100 x 400 m at 0.5 m: 800 x 200 x 800 cells
[ "$FITC" = 1 ] || fail "hand computation: indirection_cell $FITC"
expect_rc 3 kiln check vr.wad.json
err_has "vr.wad.json:3:3: volume 'vr/fine': variable resolution: a 400 x 100 x 400 m box needs 800 x 200 x 800 indirection cells (128000000) at indirection_cell 0.5 m, over the 16777216 allowed: set indirection_cell to $FITC m or more"

# ---- 3. --verbose: each volume's estimates, by hand ----
gltf box box.gltf --size 2 --name cube
cat > small.wad.json <<'JSON'
{"name": "small", "layers": ["box.gltf"],
 "gi_volumes": [
  {"name": "cube", "scale": [2, 2, 2], "voxel_size": 0.5},
  {"name": "fine", "scale": [2, 2, 2], "voxel_size": 0.05, "memory_budget": 1048576},
  {"name": "vr", "scale": [6, 2, 6], "variable_resolution": true}
 ]}
JSON
expect_rc 0 kiln check --verbose small.wad.json
# cube: a 4 m box at 0.5 m, 8 voxels an axis; 20 bytes a voxel (band 0 half, band 1 8-bit);
# the 2 m box's six faces, 24 m^2, at a quarter of the 0.5 m voxel (no surfel_spacing
# authored): 1536 surfels; res.png: one 4 m cell, 8 x 8 pixels;
# the EXR slices: 8 z-slices of 8 x 8 side by side, 3 floats a pixel
out_has "volume small/cube ($TMP/small.wad.json:3:3)"
out_has "  grid: 8x8x8 voxels of 0.5 x 0.5 x 0.5 m (voxel_size 0.5 m; memory_budget 8388608 bytes, 20 bytes a voxel)"
out_has "  samples: 512"
out_has "  surfels: about 1536 (24 m^2 of surface in the region at surfel_spacing 0.125 m, 12 triangles; limit 134217728)"
grep -q "^  memory: about [0-9]* bytes (SH textures 10240, samples $((512 * 218)), surfels $((1536 * 181)), triangles [0-9]*, links [0-9]*)$" "$TMP/check.out" ||
	fail "cube's memory: $(grep memory "$TMP/check.out")"
out_has "  res.png: 8x8 pixels, 192 bytes (limit 1073741824 bytes, 1000000 pixels a side)"
out_has "  band0.exr, skyvis.exr: 64x8 pixels, 6144 bytes each (limit 1073741824 bytes)"
# every memory line is the sum of its parts
n=0
while read -r _ _ total _ _ _ tex _ smp _ sfl _ tri _ lnk; do
	[ "$total" = $((tex + smp + sfl + tri + lnk)) ] || fail "memory $total is not the sum of its parts"
	n=$((n + 1))
done < <(grep "^  memory: " "$TMP/check.out" | tr -d '(),')
[ $n = 3 ] || fail "$n memory lines for 3 volumes"
# fine: 0.05 m over 4 m is 80^3 voxels, 10 MB over the 1 MiB budget: the grid rule coarsens
[ "$D" = 37 ] || fail "hand computation: $D voxels an axis"
out_has "  grid: ${D}x${D}x${D} voxels of $VOX x $VOX x $VOX m (voxel_size 0.05 m coarsened to $VS m; memory_budget 1048576 bytes, 20 bytes a voxel)"
out_has "  samples: $((D * D * D))"
out_has "  surfels: about $NFINE (24 m^2 of surface in the region at surfel_spacing $SFINE m, 12 triangles; limit 134217728)"
# vr: a 12 x 4 x 12 m box at the default 4 m cells: 3 x 1 x 3; its samples at most what the
# 8 MiB budget holds after 4 bytes a cell, 20 bytes a sample; res.png 3 slices of 3 x 1 cells
out_has "  grid: variable resolution, 3x1x3 indirection cells of 4 x 4 x 4 m (indirection_cell 4 m, max_block 9; memory_budget 8388608 bytes, 20 bytes a voxel)"
out_has "  cells: 9 (limit 16777216)"
out_has "  samples: at most $(( (8388608 - 4 * 9) / 20 )) (the atlas texels memory_budget holds)"
out_has "  res.png: at most $((3 * (3 * 8 + 1) - 1))x8 pixels, $(( (3 * 25 - 1) * 8 * 3 )) bytes (limit 1073741824 bytes, 1000000 pixels a side)"
# without --verbose: the summary only
expect_rc 0 kiln check small.wad.json
! grep -q "^volume " "$TMP/check.out" || fail "kiln check printed estimates without --verbose"
kiln check --help | grep -q -- "--verbose" || fail "kiln check --help does not list --verbose"

# ---- 4. transform values beyond a float ----
cat > t39.wad.json <<'JSON'
{"name": "t39", "layers": [],
 "refnodes": [{"name": "far", "ref": "box.gltf",
   "translation": [0, 1e39, 0]}]}
JSON
expect_rc 3 kiln check t39.wad.json
err_has "t39.wad.json:3:23: 'translation[1]' is 1e+39, beyond a 32-bit float's range"
cat > v39.wad.json <<'JSON'
{"name": "v39", "layers": [],
 "gi_volumes": [{"name": "v", "scale": [1, 1e39, 1]}]}
JSON
expect_rc 3 kiln check v39.wad.json
err_has "v39.wad.json:2:44: 'scale[1]' is 1e+39"
gltf box far.gltf --size 1 --at 1e39 0 0 --name faraway
cat > g39.wad.json <<'JSON'
{"name": "g39", "layers": ["far.gltf"]}
JSON
expect_rc 3 kiln check g39.wad.json
err_has "far.gltf: node 'faraway': translation[0] is 1e+39, beyond a 32-bit float's range"
# two placements each in range whose product is not: 3e38 + 3e38
cat > inner.wad.json <<'JSON'
{"name": "inner", "layers": [],
 "refnodes": [{"name": "b", "ref": "box.gltf", "translation": [3e38, 0, 0]}]}
JSON
cat > outer.wad.json <<'JSON'
{"name": "outer", "layers": [],
 "refnodes": [{"name": "in", "ref": "inner.wad.json", "translation": [3e38, 0, 0]}]}
JSON
expect_rc 3 kiln check outer.wad.json
err_has "inner.wad.json:2:36: refnode 'b' (placed as 'in'): element 12 of its world matrix (column-major) is 6e+38"

# ---- 5. a wad with no GI volumes: a note, not a failure ----
cat > props.wad.json <<'JSON'
{"name": "props", "layers": ["box.gltf"]}
JSON
expect_rc 0 kiln check props.wad.json
err_has "kiln: note: wad 'props' (props.wad.json) has no GI volumes; nothing to bake"
expect_rc 0 kiln build -o out props.wad.json
err_has "kiln: note: wad 'props' (props.wad.json) has no GI volumes; nothing to bake"
# a stacked wad of geometry only, inside one with volumes: no note; a top wad whose volumes
# are all in its stacked wad: none either
cat > level.wad.json <<'JSON'
{"name": "level", "layers": [], "wads": ["props.wad.json"],
 "gi_volumes": [{"name": "v", "scale": [2, 2, 2]}]}
JSON
cat > shell.wad.json <<'JSON'
{"name": "shell", "layers": [], "wads": ["level.wad.json"]}
JSON
expect_rc 0 kiln check shell.wad.json
! grep -q "note:" "$TMP/check.err" || fail "a note for a wad whose stack has volumes: $(cat "$TMP/check.err")"

# ---- 6. kiln sample: a normal with no direction is a usage error ----
expect_rc 2 kiln sample out 0 0 0 --normal 0 0 0
err_has "--normal 0 0 0 is not a direction (zero or not finite)"
expect_rc 2 kiln sample out 0 0 0 --normal nan 1 0
err_has "is not a direction"
# a coordinate that is not a number is named as one
expect_rc 2 kiln sample out 2 abc -2
err_has "kiln sample: Y is 'abc', not a number"
echo "ok"
