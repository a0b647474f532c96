#!/bin/bash
# bake.target_error: the final gather stops where its error estimate reaches the target
# (docs/baker.md, "A final gather that stops"). The bake's summary says where; the bytes are
# the same at -j 1 and -j 2 and with 1 or 2 threads a bake; the setting is in the key (a
# changed target rebakes) and a bad one is refused naming its place.
. "$(dirname "$0")/lib.sh"
make_world
sed -i 's|"bake": {|"bake": {"target_error": 0.05, "final_gather_rays": 256, |' world.wad.json
kiln bake world.wad.json --volume w/a -o one > /dev/null 2> bake.txt || fail "kiln bake: $(cat bake.txt)"
grep -q "final gather stopped at [0-9]* directions, error estimate [0-9.]*%, target 5%" bake.txt ||
	fail "the summary does not say where the gather stopped: $(cat bake.txt)"
n=$(sed -n 's/.*final gather stopped at \([0-9]*\) directions.*/\1/p' bake.txt)
# 16 rays: rounds of 16 after the first 16, at least two of them, at most 256 in all
[ "$n" -ge 48 ] && [ "$n" -le 256 ] && [ $(( n % 16 )) = 0 ] || fail "stopped at $n directions"
build_ok -j 1 --threads 1 world.wad.json -o o1
build_ok -j 2 --threads 2 world.wad.json -o o2
cmp_tree o1 o2
# a tighter target is another key: every volume rebakes, and none stops sooner
sed -i 's|"target_error": 0.05|"target_error": 0.01|' world.wad.json
build_ok -j 2 world.wad.json -o o2
check_rebaked w/a w/b w/c
kiln bake world.wad.json --volume w/a -o two > /dev/null 2> bake2.txt || fail "kiln bake: $(cat bake2.txt)"
grep -q "final gather stopped at\|, [0-9]* directions, " bake2.txt || fail "$(cat bake2.txt)"
n2=$(sed -n 's/.*final gather stopped at \([0-9]*\) directions.*/\1/p' bake2.txt)
[ -z "$n2" ] || [ "$n2" -ge "$n" ] || fail "target 1% stopped at $n2 directions, before 5%'s $n"
# refused: out of range, with its file, line and column
sed -i 's|"target_error": 0.01|"target_error": 2|' world.wad.json
rc=0
kiln build world.wad.json -o o3 2> err.txt || rc=$?
[ $rc = 3 ] || fail "target_error 2: exit $rc, expected 3"
grep -q "world.wad.json:[0-9]*:[0-9]*: 'target_error' is a relative error: at most 1, got 2" err.txt ||
	fail "target_error 2: $(cat err.txt)"
check_not_exist o3/w
echo ok
