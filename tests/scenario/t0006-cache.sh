#!/bin/bash
# The cache: flipping a setting back and forth hits it (event cached, no bake); a flipped byte
# in a blob is caught by its hash and the volume rebakes to the right bytes; a small
# --cache-size evicts the least recently used entries; kiln gc does the same on demand.
. "$(dirname "$0")/lib.sh"
make_world
build_ok world.wad.json
snapshot "$TMP/ref"
sed -i 's|"rays": 16|"rays": 20|' world.wad.json
build_ok world.wad.json
check_rebaked w/a w/b w/c
sed -i 's|"rays": 20|"rays": 16|' world.wad.json
build_ok world.wad.json
check_rebaked
check_cached w/a w/b w/c
snapshot "$TMP/got"
cmp_tree "$TMP/ref" "$TMP/got"
[ "$(ls out/.kiln/cache/ac | wc -l)" = 6 ] || fail "expected 6 action records"

# corruption: flip one byte of a's kvol blob, remove the output so it must come from the cache
key=$(python3 -c 'import json,sys; print([json.loads(l) for l in open(sys.argv[1]) if "\"w/a\"" in l][0]["key"])' "$EVENTS")
blob=$(awk '$3 == "kvol" {print $1}' "out/.kiln/cache/ac/$key")
check_exist "out/.kiln/cache/cas/$blob"
python3 - "out/.kiln/cache/cas/$blob" <<'PY'
import sys
p = sys.argv[1]; b = bytearray(open(p, "rb").read()); b[len(b) // 2] ^= 0x40; open(p, "wb").write(b)
PY
rm out/w/a.kvol
build_ok world.wad.json
check_rebaked w/a
grep -q '"event":"started","volume":"w/a".*"cache":"corrupt"' "$EVENTS" || fail "corruption not reported"
snapshot "$TMP/got"
cmp_tree "$TMP/ref" "$TMP/got"

# eviction: each entry is ~7 blobs; a budget of about one volume's entry keeps the newest
sz=$(du -b -s out/.kiln/cache | cut -f1)
one=$(cat out/.kiln/cache/ac/$key | awk 'NR > 1 {s += $2} END {print s + 400}')
sed -i 's|"rays": 16|"rays": 12|' world.wad.json
build_ok --cache-size $((one * 3 + 2000)) world.wad.json
check_rebaked w/a w/b w/c
# the newest three (rays 12) are cached, the rays 16 ones were evicted first (least recent)
sed -i 's|"rays": 12|"rays": 16|' world.wad.json
build_ok world.wad.json
check_rebaked w/a w/b w/c
sed -i 's|"rays": 16|"rays": 12|' world.wad.json
build_ok world.wad.json
check_cached w/a w/b w/c
# kiln gc with a budget of 0 empties it
kiln gc -o out --cache-size 0 2> gc.txt
grep -q -- "-> 0 bytes" gc.txt || fail "gc: $(cat gc.txt)"
[ "$(ls out/.kiln/cache/cas | wc -l)" = 0 ] || fail "gc left blobs"
[ "$sz" -gt 0 ]
echo ok
