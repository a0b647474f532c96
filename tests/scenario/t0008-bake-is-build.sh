#!/bin/bash
# kiln bake is kiln build forced and without the cache (pipeline/build/build.h): the same plan, so a
# build after a bake has nothing to do; a bake rebakes what is up to date and writes no cache;
# --volume bakes the goal and the out-of-date higher-priority volumes it blends with, nothing
# else; --rays is in the keys, so the next build rebakes with the settings' rays and says why;
# an unknown volume is an invalid-input error that bakes nothing.
. "$(dirname "$0")/lib.sh"
make_world
add_blended_pair
ALL="w/a w/b w/c w/hi w/lo"
baked() { grep -o '^baked [^:]*' bake.txt | sed 's/^baked //' | sort | tr '\n' ' ' | sed 's/ $//'; }

t0=$(date +%s%N)
kiln bake world.wad.json > bake.out 2> bake.err || { cat bake.err >&2; fail "kiln bake exited $?"; }
secs=$(( ($(date +%s%N) - t0) / 1000000000 + 1 ))
# stdout holds data only: kiln bake has none; its summaries go to stderr with its progress
[ ! -s bake.out ] || fail "kiln bake wrote to stdout: $(cat bake.out)"
grep -v "^\[" bake.err > bake.txt
[ "$(baked)" = "$(echo $ALL | tr ' ' '\n' | sort | tr '\n' ' ' | sed 's/ $//')" ] || fail "bake baked [$(baked)]"
grep -q '^baked w/a: 3x3x3 voxels of 1 m, .* surfels, .* directions' bake.txt || fail "no bake summary: $(cat bake.txt)"
grep -q "kiln bake: device cpu" bake.err || fail "bake's default device is not the CPU: $(cat bake.err)"
check_exist out/w/index.json out/w/a.kvol out/w/lo.kvol
[ ! -d out/.kiln/cache ] || [ -z "$(ls -A out/.kiln/cache 2>/dev/null)" ] || fail "kiln bake wrote the cache"
# not a terminal: progress lines on stderr, not stdout
grep -q '^\[1/5\] bake w/hi  ' bake.err || fail "no progress lines: $(head -5 bake.err)"
# plain lines for a log: no escape codes, at most one progress line a second (the first at
# once: the bake took under $secs s, so at most $secs of them; one a quarter of each stage
# would be at least 5 volumes x 4 stages), and a line for each volume finished
! grep -q $'\033' bake.err || fail "escape codes in a non-terminal log"
n=$(grep -c '^\[[0-9]/5\] bake ' bake.err)
[ "$n" -ge 1 ] && [ "$n" -le "$secs" ] || fail "$n progress lines in a bake of under $secs s"
# every report (KILN_TEST_PROGRESS=all, what bench/progress_bench.sh reads) shows the format:
# the stage-aware estimate once the first bounce pass has run
KILN_TEST_PROGRESS=all kiln bake --volume w/hi world.wad.json > /dev/null 2> all.err ||
	{ cat all.err >&2; fail "kiln bake --volume w/hi exited $?"; }
grep -q '^\[1/1\] bake w/hi  resolve [0-9]*/[0-9]*  [0-9.]* s, ~[0-9]* s left$' all.err ||
	fail "no estimate in the progress lines: $(grep resolve all.err | head -3)"

# the same plan: a build has nothing to do
build_ok world.wad.json
check_noop

# forced: a bake of up-to-date volumes bakes them again, to the same bytes
snapshot "$TMP/first"
kiln bake -q world.wad.json 2> bake.txt
[ "$(echo $(baked))" = "$(echo $ALL | tr ' ' '\n' | sort | tr '\n' ' ' | sed 's/ $//')" ] || fail "forced bake baked [$(baked)]"
snapshot "$TMP/second"
cmp_tree "$TMP/first" "$TMP/second"

# --volume: lo's higher-priority neighbour hi is out of date after the side box moves, so it
# bakes first; a, b and c are left as they are (and so the next build is not a no-op)
gltf box side.gltf --size 0.5 --name side --at 31.5 0.2 0
kiln bake -q --volume w/lo world.wad.json 2> bake.txt
[ "$(baked)" = "w/hi w/lo" ] || fail "--volume w/lo baked [$(baked)]"
kiln bake -q --volume a world.wad.json 2> bake.txt
[ "$(baked)" = "w/a" ] || fail "--volume a baked [$(baked)]"
build_ok world.wad.json
check_rebaked

# --rays is part of the keys: the next build rebakes with the settings' 16 and names it
kiln bake -q --rays 24 --volume w/b world.wad.json 2> bake.txt
[ "$(baked)" = "w/b" ] || fail "--rays --volume w/b baked [$(baked)]"
build_ok --explain world.wad.json
check_rebaked w/b
grep -q '"field":"rays","old":"24","new":"16"' "$EVENTS" || fail "--explain does not name the bake's rays: $(grep w/b "$EVENTS")"

# an unknown volume: exit 3, the message names it, nothing baked
rc=0
kiln bake -q --volume w/nowhere world.wad.json > bake.out 2> bake.err || rc=$?
[ $rc = 3 ] || fail "unknown volume: exit $rc, expected 3"
grep -q "w/nowhere: no such volume" bake.err || fail "unknown volume: $(cat bake.err)"
! grep -q "^baked" bake.err || fail "unknown volume: something was baked: $(cat bake.err)"
echo ok
