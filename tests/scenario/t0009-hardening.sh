#!/bin/bash
# Regression tests of the hardening campaign (#21), each of which failed before its fix:
# - the no-op check resolves the wad paths: the same "world.wad.json" typed in two
#   directories into one -o is two worlds, and the second build is not "no work to do";
#   with no WAD named, the last build's wads are found from any directory;
# - an action-cache record is only its own key's: records swapped between two keys, or a's
#   record edited to name c's .kvol blob, are refused and the volume rebakes (before: c's
#   volume was served as a's, exit 0);
# - an output edited in place with its size and mtime restored is found by --verify (by
#   design the default check is by stat and trusts it), and rebuilt from the cache;
# - the sweep of leftover temporaries removes only those whose writer is gone: a running
#   kiln's (one that started before .kiln was removed under it) stays;
# - a symbolic link planted at OUT/<wad> or OUT/.kiln is refused (exit 3) and nothing is
#   written through it (before: kiln wrote into the link's target, and kiln clean left it);
# - an output directory whose paths would pass 4096 bytes is refused (before: the lock file
#   became ".kiln/loc" and outputs were cut short).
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

# the cache: outputs removed so the next build takes them from the cache
cd "$TMP/A"
build_ok -o out2 world.wad.json
key_of() { python3 -c "import json,sys; print([e['key'] for e in map(json.loads, open('$EVENTS')) if e.get('event')=='started' and e['volume']==sys.argv[1]][0])" "$1"; }
KA=$(key_of w/a); KC=$(key_of w/c)
AC=out2/.kiln/cache/ac
[ -f "$AC/$KA" ] && [ -f "$AC/$KC" ] || fail "no cache records for a and c"
rm -f out2/w/*.kvol
mv "$AC/$KA" "$TMP/ra"; mv "$AC/$KC" "$AC/$KA"; mv "$TMP/ra" "$AC/$KC"
build_ok -o out2 world.wad.json
check_cached w/b
check_rebaked w/a w/c
# a's record pointing at c's .kvol blob (its hash and size right): the .kvol's key is c's
rm -f out2/w/*.kvol
python3 - "$AC/$KA" "$AC/$KC" <<'PY'
import sys
a, c = (open(p).read().splitlines() for p in sys.argv[1:3])
ck = [l for l in c if l.endswith(" kvol")][0]
open(sys.argv[1], "w").write("\n".join(ck if l.endswith(" kvol") else l for l in a) + "\n")
PY
build_ok -o out2 world.wad.json
check_rebaked w/a
check_cached w/b w/c
kiln inspect out2/w/a.kvol | grep -q "^key: $KA" || fail "a.kvol does not hold a's key"
# an output edited with its size, mtime and inode kept: the stat check trusts it (documented),
# --verify re-reads it and brings back the built bytes from the cache
build_ok -o out2 world.wad.json
check_noop
cp out2/w/b.kvol "$TMP/b.kvol.good"
python3 - out2/w/b.kvol <<'PY'
import os, sys
p = sys.argv[1]
st = os.stat(p)
with open(p, "r+b") as f:
    f.seek(st.st_size // 2)
    b = f.read(1)
    f.seek(st.st_size // 2)
    f.write(bytes([b[0] ^ 0xff]))
os.utime(p, ns=(st.st_atime_ns, st.st_mtime_ns))
PY
cmp -s out2/w/b.kvol "$TMP/b.kvol.good" && fail "the edit did not change b.kvol"
build_ok -o out2 world.wad.json
check_noop
build_ok -o out2 --verify world.wad.json
check_cached w/b
check_rebaked
cmp out2/w/b.kvol "$TMP/b.kvol.good" || fail "--verify left the edited b.kvol"
build_ok -o out2 --verify world.wad.json
check_cached
check_rebaked
grep -q '"uptodate":3' "$EVENTS" || fail "a second --verify: not all up to date: $(tail -1 "$EVENTS")"
# leftover temporaries: a dead writer's and an older kiln's are swept, a live one's is kept
sleep 600 < /dev/null > /dev/null 2>&1 & live=$! # its stdio away from ctest's pipes
( exit 0 ) & dead=$!; wait $dead
printf x > "out2/w/a.kvol.tmp.$live.Ab12Cd"
printf x > "out2/w/a.kvol.tmp.$dead.Ef34Gh"
printf x > "out2/w/a.band0.exr.tmp.$dead.exr"
printf x > "out2/w/b.kvol.tmp.Ij56Kl"
# a build that ends removes its OUT/.kiln/running; one that finds it was killed, and sweeps
build_ok -o out2 --verify world.wad.json
check_exist "out2/w/a.kvol.tmp.$dead.Ef34Gh"
check_not_exist out2/.kiln/running
touch out2/.kiln/running
build_ok -o out2 --verify world.wad.json # (a no-op build does not load the world, nor sweep)
kill $live; wait $live 2>/dev/null || true
check_exist "out2/w/a.kvol.tmp.$live.Ab12Cd"
check_not_exist "out2/w/a.kvol.tmp.$dead.Ef34Gh" "out2/w/a.band0.exr.tmp.$dead.exr" "out2/w/b.kvol.tmp.Ij56Kl"
rm "out2/w/a.kvol.tmp.$live.Ab12Cd"
# links planted inside OUT
mkdir -p "$TMP/target_w" "$TMP/target_kiln" out3 out4
ln -s "$TMP/target_w" out3/w
build_fail 3 -o out3 world.wad.json
grep -q "out3/w: is a symbolic link" "$TMP/stderr" || fail "OUT/w a link: $(cat "$TMP/stderr")"
[ -z "$(ls -A "$TMP/target_w")" ] || fail "kiln wrote through the link OUT/w: $(ls "$TMP/target_w")"
ln -s "$TMP/target_kiln" out4/.kiln
build_fail 3 -o out4 world.wad.json
grep -q "out4/.kiln: is a symbolic link" "$TMP/stderr" || fail "OUT/.kiln a link: $(cat "$TMP/stderr")"
[ -z "$(ls -A "$TMP/target_kiln")" ] || fail "kiln wrote through the link OUT/.kiln: $(ls -A "$TMP/target_kiln")"
# a 4,080-byte output directory: refused with a clear error, nothing cut short
cd "$TMP"
LONG=$TMP/long
while [ ${#LONG} -lt 4070 ]; do LONG=$LONG/$(printf 'd%.0s' $(seq 1 200)); done
LONG=${LONG:0:4080}
mkdir -p "$LONG"
rc=0; (cd A && kiln build -o "$LONG" world.wad.json) > /dev/null 2> "$TMP/stderr" || rc=$?
[ $rc = 3 ] || [ $rc = 4 ] || fail "a 4080-byte OUT: exit $rc ($(cat "$TMP/stderr"))"
grep -q "too long\|over the 4095" "$TMP/stderr" || fail "a 4080-byte OUT: $(cat "$TMP/stderr")"
[ ! -e "$LONG/.kiln/loc" ] || fail "the lock's path was cut to .kiln/loc"
echo ok
