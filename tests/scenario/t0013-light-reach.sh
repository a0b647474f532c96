#!/bin/bash
# A point light without a range reaches only as far as its light stays above the volume's
# light_cutoff_lux (default 0.1 lux): editing it rebakes the volume beside it, not one 40 m
# away, whose outputs stay byte for byte; lowering the far volume's cutoff rebakes it (the
# setting is in its key, and the lamp becomes one of its inputs).
#
# The arithmetic: the lamp is at (0, 1.5, 0), colour white, so its reach is
# sqrt(intensity / cutoff): 20 cd -> sqrt(200) = 14.1 m, 40 cd -> sqrt(400) = 20 m at the
# default 0.1 lux. far's box is x 38.5..41.5 (centre 40, half extent 1.5), its region x
# 38..42 (margin 0.5): 38 m and more from the lamp, out of reach at both intensities. At
# far's cutoff of 0.01 lux, 40 cd reaches sqrt(4000) = 63.2 m: far is in reach.
. "$(dirname "$0")/lib.sh"
gltf box near_box.gltf --size 0.8 --name near_box --at 0 0 0
gltf box far_box.gltf --size 0.8 --name far_box --at 40 0 0
gltf light lamp.gltf --type point --at 0 1.5 0 --intensity 20 --name lamp
write_wad()
{
	cat > world.wad.json <<JSON
{
  "name": "w",
  "layers": ["near_box.gltf", "far_box.gltf", "lamp.gltf"],
  "gi_volumes": [
    {"name": "near", "translation": [0, 0, 0], "scale": [1.5, 1.5, 1.5], "voxel_size": 1.0},
    {"name": "far", "translation": [40, 0, 0], "scale": [1.5, 1.5, 1.5], "voxel_size": 1.0$1}
  ],
  $SMALL_BAKE
}
JSON
}
write_wad ""
build_ok world.wad.json
check_rebaked w/far w/near
# far does not depend on the lamp at all
kiln query deps w/far world.wad.json > deps.txt
! grep -q "lamp.gltf" deps.txt || fail "w/far depends on lamp.gltf: $(cat deps.txt)"
kiln query deps w/near world.wad.json | grep -q "lamp.gltf" || fail "w/near does not depend on lamp.gltf"
snapshot "$TMP/before"

# brighter: near rebakes, far is up to date and byte-identical
gltf light lamp.gltf --type point --at 0 1.5 0 --intensity 40 --name lamp
build_ok --explain world.wad.json
check_rebaked w/near
check_cached
python3 - "$EVENTS" <<'PY' || fail "w/far is not up to date: $(cat "$EVENTS")"
import json, sys
done = [e for e in map(json.loads, open(sys.argv[1])) if e.get("event") == "done"]
sys.exit(0 if done and done[-1]["targets"] == 2 and done[-1]["uptodate"] == 1 else 1)
PY
for f in far.kvol far.sh0.ktx2 far.sh1.ktx2 far.sh2.ktx2 far.sh3.ktx2 far.band0.exr far.skyvis.exr; do
	cmp -s "out/w/$f" "$TMP/before/w/$f" || fail "out/w/$f changed"
done
cmp -s out/w/near.kvol "$TMP/before/w/near.kvol" && fail "w/near's output did not change"

# far's own cutoff lowered to 0.01 lux: far rebakes, the explanation names the setting and the
# lamp now reaching it, and the lamp lights it (far was black: the lamp is the only light)
write_wad ', "bake": {"light_cutoff_lux": 0.01}'
build_ok --explain world.wad.json
check_rebaked w/far
# (--explain's lines on stderr)
grep -q '^  setting light_cutoff_lux: 0.10000000000000001 -> 0.01$' "$TMP/stderr" ||
	fail "--explain does not name light_cutoff_lux: $(cat "$TMP/stderr")"
grep -q '^  light added: lamp in lamp.gltf$' "$TMP/stderr" ||
	fail "--explain does not name the lamp as added: $(cat "$TMP/stderr")"
kiln query deps w/far world.wad.json | grep -q "lamp.gltf" || fail "w/far does not depend on lamp.gltf at 0.01 lux"
cmp -s out/w/far.kvol "$TMP/before/w/far.kvol" && fail "w/far's output did not change"
echo ok
