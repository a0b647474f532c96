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
# an input beyond a stated limit is invalid input too (#21: an accessor of 3e8 elements exited 1)
python3 - <<'PY'
import base64, json, struct
data = struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1, 0)
json.dump({"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
    "nodes": [{"name": "t", "mesh": 0}], "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
    "buffers": [{"byteLength": len(data), "uri": "data:application/octet-stream;base64," +
                 base64.b64encode(data).decode()}],
    "bufferViews": [{"buffer": 0, "byteLength": len(data)}],
    "accessors": [{"bufferView": 0, "componentType": 5126, "count": 300000000, "type": "VEC3",
                   "min": [0, 0, 0], "max": [1, 1, 0]}]}, open("huge.gltf", "w"))
json.dump({"name": "huge", "layers": ["huge.gltf"]}, open("huge.wad.json", "w"))
PY
build_fail 3 -o outhuge huge.wad.json
grep -q "accessor 0 has 300000000 elements" "$TMP/stderr" || fail "limit message: $(cat "$TMP/stderr")"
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
check_not_exist out/w/b.kvol
# the index says b failed (and lists no files for it), a and c are ok
python3 - out/w/index.json <<'PY' || fail "index after a failed b: $(cat out/w/index.json)"
import json, sys
vols = {v["name"]: v for v in json.load(open(sys.argv[1]))["volumes"]}
assert vols["b"]["state"] == "failed" and "files" not in vols["b"] and "key" not in vols["b"]
assert vols["a"]["state"] == "ok" and vols["c"]["state"] == "ok" and "files" in vols["c"]
PY
build_ok world.wad.json
check_rebaked w/b
KILN_TEST_INTERRUPT=w/b build_fail 130 -o out2 world.wad.json
# an interrupt is not a failure, and says so
! grep -q "FAILED" "$TMP/stderr" || fail "an interrupt reported as a failure: $(cat "$TMP/stderr")"
grep -q "kiln: interrupted" "$TMP/stderr" && grep -q "kiln: stopped w/b (interrupted" "$TMP/stderr" ||
	fail "interrupt: $(cat "$TMP/stderr")"
check_not_exist out2/w/b.kvol
build_ok -o out2 world.wad.json
check_rebaked w/b w/c
# the lock: held by flock(1), a build refuses with 5 and says why
# (its stdio away from the test's: a failing test must not wait on it through ctest's pipes)
( exec 9>> out/.kiln/lock; flock 9; exec sleep 60 ) < /dev/null > /dev/null 2>&1 & holder=$!
# wait until the holder has it (polling the lock itself, not the clock)
while flock -n out/.kiln/lock true; do sleep 0.01; done
build_fail 5 world.wad.json
grep -q "out is locked by another kiln" "$TMP/stderr" || fail "lock message: $(cat "$TMP/stderr")"
# kiln gc takes the same lock: no eviction under a running build (#21)
rc=0; kiln gc -o out --cache-size 1 > /dev/null 2> "$TMP/stderr" || rc=$?
[ $rc = 5 ] || fail "gc under a held lock: exit $rc, expected 5"
grep -q "out is locked by another kiln" "$TMP/stderr" || fail "gc lock message: $(cat "$TMP/stderr")"
check_exist out/.kiln/cache/ac
[ -n "$(ls out/.kiln/cache/ac)" ] || fail "gc evicted under a held lock"
# kiln gc --wait waits for the lock (the holder is let go below), then runs (a budget that
# keeps everything: the cache serves the build after the clean below)
"${KILN[@]}" gc -o out --cache-size 1G --wait > /dev/null 2> "$TMP/gc.err" & gcw=$!
while ! grep -q "waiting for another kiln" "$TMP/gc.err" 2>/dev/null; do sleep 0.01; done
! grep -q "^kiln gc: out/.kiln/cache:" "$TMP/gc.err" || fail "gc --wait ran before it had the lock"
# SIGTERM while waiting for the lock: exit 130 (the handler is in place before the lock)
"${KILN[@]}" build --json --wait world.wad.json > /dev/null 2> "$TMP/stderr" & waiter=$!
while ! grep -q "waiting for another kiln" "$TMP/stderr" 2>/dev/null; do sleep 0.01; done
kill -TERM "$waiter"
rc=0; wait "$waiter" || rc=$?
[ $rc = 130 ] || fail "SIGTERM while waiting for the lock: exit $rc, expected 130"
kill "$holder"; wait "$holder" 2>/dev/null || true
rc=0; wait "$gcw" || rc=$?
[ $rc = 0 ] || fail "gc --wait: exit $rc: $(cat "$TMP/gc.err")"
grep -q "^kiln gc: out/.kiln/cache: .* files removed" "$TMP/gc.err" || fail "gc --wait: $(cat "$TMP/gc.err")"
build_ok world.wad.json
check_noop
# clean
check_exist out/.kiln/plan out/.kiln/flat out/.kiln/scenes
kiln clean -o out
check_not_exist out/w/a.kvol out/w/index.json
# and the state, every part of it (the next build starts from nothing but the cache)
check_not_exist out/.kiln/log out/.kiln/stat out/.kiln/entries out/.kiln/plan out/.kiln/plan.d \
	out/.kiln/flat out/.kiln/scenes
check_exist out/.kiln/cache/ac
build_ok world.wad.json
check_rebaked
check_cached w/a w/b w/c
kiln clean -o out --cache
check_not_exist out/.kiln/cache out/w
# the instance limit, at the world's own instance count (kiln check's "instances: N")
n=$(kiln check world.wad.json | sed -n 's/^instances: \([0-9][0-9]*\)$/\1/p')
[ -n "$n" ] && [ "$n" -gt 1 ] || fail "kiln check printed no instance count"
kiln check --max-instances "$n" world.wad.json > /dev/null || fail "--max-instances $n refused $n instances"
rc=0; kiln check --max-instances $((n - 1)) world.wad.json > /dev/null 2> "$TMP/stderr" || rc=$?
[ $rc = 3 ] || fail "over --max-instances: exit $rc, expected 3"
grep -q "wad 'w': the world reaches $((n - 1)) mesh instances, the limit" "$TMP/stderr" || fail "limit message: $(cat "$TMP/stderr")"
rc=0; kiln build --max-instances $((n - 1)) -o out_limit world.wad.json > /dev/null 2>&1 || rc=$?
[ $rc = 3 ] || fail "kiln build over --max-instances: exit $rc, expected 3"
check_not_exist out_limit/w
rc=0; kiln check --max-instances many world.wad.json > /dev/null 2>&1 || rc=$?
[ $rc = 2 ] || fail "--max-instances many: exit $rc, expected 2"
# a full disk exits 4, whether it stopped a volume's outputs or the build log (before: 1 for
# a volume's, 4 for the log's)
if [ -n "${KILN_ENOSPC_PRELOAD:-}" ] && [ -f "$KILN_ENOSPC_PRELOAD" ]; then
  full_build() {
    local rc=0
    ENOSPC_MATCH=$1 LD_PRELOAD=$KILN_ENOSPC_PRELOAD ASAN_OPTIONS=${ASAN_OPTIONS:+$ASAN_OPTIONS:}verify_asan_link_order=0 \
      kiln build -o "$2" world.wad.json > /dev/null 2> "$TMP/stderr" || rc=$?
    [ $rc = 4 ] || fail "ENOSPC under '$1': exit $rc, expected 4 ($(cat "$TMP/stderr"))"
    grep -q "No space left on device" "$TMP/stderr" || fail "ENOSPC under '$1': $(cat "$TMP/stderr")"
  }
  full_build "/w/b.kvol.tmp." out_full1
  check_not_exist out_full1/w/b.kvol
  full_build "/.kiln/log.tmp." out_full2
  check_exist out_full2/w/a.kvol
  build_ok -o out_full1 world.wad.json # the disk has room again: the build completes
  check_rebaked w/b w/c # c never started: no new bake after a failure without -k
else
  echo "skipping the full-disk checks: no KILN_ENOSPC_PRELOAD library" >&2
fi
echo ok
