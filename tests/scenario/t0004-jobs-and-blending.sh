#!/bin/bash
# -j 1 and -j 4 give byte-identical outputs, and both equal `kiln bake` (the non-incremental
# path, which blends the same way). Volume lo overlaps hi (priority 1): lo bakes after hi and
# a change that reaches only hi rebakes lo too (its key holds hi's).
. "$(dirname "$0")/lib.sh"
make_world
add_blended_pair
build_ok -j 1 -o out1 world.wad.json
build_ok -j 4 -o out4 world.wad.json
cmp_tree out1 out4
kiln bake -q -o outb world.wad.json > /dev/null
for f in out1/w/*.kvol out1/w/*.ktx2 out1/w/*.exr; do
	cmp -s "$f" "outb/w/$(basename "$f")" || fail "$f differs from kiln bake's"
done
# hi comes before lo in the event stream
order=$(grep -o '"event":"started","volume":"w/\(hi\|lo\)"' "$EVENTS" | tr -d '\n')
[ "$order" = '"event":"started","volume":"w/hi""event":"started","volume":"w/lo"' ] || fail "order: $order"
# the side box is only within hi's reach (lo's margin is 0.1 and lo's box ends at x = 32):
# moving it rebakes hi and lo, through lo's dependency on hi's output
gltf box side.gltf --size 0.5 --name side --at 31.5 0.2 0
build_ok -j 4 -o out4 --explain world.wad.json
check_rebaked w/hi w/lo
grep -q '"event":"planned","volume":"w/lo".*{"input":"volume","change":"changed","object":"w/hi","old":"[0-9a-f]\{16\}","new":"[0-9a-f]\{16\}"}' "$EVENTS" ||
	fail "--explain of lo does not name hi"
echo ok
