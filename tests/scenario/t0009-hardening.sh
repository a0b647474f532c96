#!/bin/bash
# Regression tests of the hardening campaign (#21), each of which failed before its fix:
# - the no-op check resolves the wad paths: the same "world.wad.json" typed in two
#   directories into one -o is two worlds, and the second build is not "no work to do";
#   with no WAD named, the last build's wads are found from any directory.
. "$(dirname "$0")/lib.sh"
mkdir A B
(cd A && make_world)
(cd B && make_world && gltf box rock.gltf --size 1.5 --name rock --at 20 0 0)
touch A/kiln.project B/kiln.project
OUT=$TMP/shared-out
(cd A && build_ok -o "$OUT" world.wad.json)
check_rebaked w/a w/b w/c
(cd B && build_ok -o "$OUT" world.wad.json)
! grep -q '"event":"noop"' "$EVENTS" || fail "B's world after A's, same typed path: taken for a no-op"
check_rebaked w/c
# back to A's world through -C: its c comes from the cache
(cd B && build_ok -C "$TMP/A" -o "$OUT" world.wad.json)
check_rebaked
check_cached w/c
# no WAD: the last build's, resolved when it ran, from another directory
mkdir elsewhere
(cd elsewhere && build_ok -o "$OUT")
check_noop
echo ok
