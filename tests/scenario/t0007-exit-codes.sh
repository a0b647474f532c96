#!/bin/bash
# Every exit code, the lock and clean: 0 ok, 1 a volume failed (-k keeps going), 2 usage, 3
# invalid input, 4 I/O, 5 locked (held with flock(1): message names the lock), 130
# interrupted. clean removes outputs and keeps the cache unless --cache.
. "$(dirname "$0")/lib.sh"
make_world
build_fail 2 --no-such-option world.wad.json
build_fail 2 -j 0 world.wad.json
build_fail 2 --cache-size lots world.wad.json
build_fail 2 -o fresh   # no WAD and no previous build
echo '{"name": "broken", "layers": ["rock.gltf"], "bogus": 1}' > broken.wad.json
build_fail 3 broken.wad.json
grep -q "broken.wad.json:1:.*bogus" "$TMP/stderr" || fail "no position: $(cat "$TMP/stderr")"
echo not a dir > afile
build_fail 4 -o afile world.wad.json
KILN_TEST_FAIL=w/b build_fail 1 world.wad.json
grep -q '"event":"failed","volume":"w/b"' "$EVENTS" || fail "no failed event"
# without -k the build stops at the first failure (c is not started); with -k c is built
check_exist out/w/a.kvol
check_not_exist out/w/b.kvol out/w/c.kvol
KILN_TEST_FAIL=w/b build_fail 1 -k world.wad.json
check_rebaked w/b w/c
check_exist out/w/c.kvol
check_not_exist out/w/b.kvol out/w/index.json
build_ok world.wad.json
check_rebaked w/b
KILN_TEST_INTERRUPT=w/b build_fail 130 -o out2 world.wad.json
check_not_exist out2/w/b.kvol
build_ok -o out2 world.wad.json
check_rebaked w/b w/c
# the lock: held by flock(1), a build refuses with 5 and says why
( exec 9>> out/.kiln/lock; flock 9; exec sleep 60 ) & holder=$!
# wait until the holder has it (polling the lock itself, not the clock)
while flock -n out/.kiln/lock true; do sleep 0.01; done
build_fail 5 world.wad.json
grep -q "out is locked by another kiln" "$TMP/stderr" || fail "lock message: $(cat "$TMP/stderr")"
kill "$holder"; wait "$holder" 2>/dev/null || true
build_ok world.wad.json
check_noop
# clean
kiln clean -o out
check_not_exist out/w/a.kvol out/w/index.json
check_exist out/.kiln/cache/ac
build_ok world.wad.json
check_rebaked
check_cached w/a w/b w/c
kiln clean -o out --cache
check_not_exist out/.kiln/cache out/w
echo ok
