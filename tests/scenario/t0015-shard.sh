#!/bin/bash
# kiln build --shard I/N and kiln plan (pipeline/build/shard.h): the partition is the same on
# every machine and every run (another checkout of the project included), every volume is in
# exactly one shard, a volume and the one it blends with are in the same shard, kiln plan's
# keys are the build's, each shard bakes exactly its share, and a last build over the cache the
# shards filled (a cache directory they share here; the shared HTTP cache the same way,
# t0014) bakes nothing and gives the bytes of a one-machine build.
. "$(dirname "$0")/lib.sh"
make_world
add_blended_pair
build_ok -o "$TMP/ref" world.wad.json
rm -rf "$TMP/ref/.kiln"
cp "$EVENTS" "$TMP/ref-events"

kiln plan --shards 2 --json world.wad.json > "$TMP/plan.json" 2> "$TMP/stderr" || fail "plan: $(cat "$TMP/stderr")"
kiln plan --shards 2 --json world.wad.json > "$TMP/plan2.json"
cmp -s "$TMP/plan.json" "$TMP/plan2.json" || fail "kiln plan is not deterministic"
mkdir "$TMP/elsewhere" && cp -a kiln.project world.wad.json prefabs rock.gltf lamp.gltf side.gltf "$TMP/elsewhere/"
(cd "$TMP/elsewhere" && kiln plan --shards 2 --json world.wad.json) > "$TMP/plan3.json"
cmp -s "$TMP/plan.json" "$TMP/plan3.json" || fail "another checkout plans other shards"
python3 - "$TMP/plan.json" "$TMP/ref-events" "$TMP" <<'PY'
import json, sys
plan = json.load(open(sys.argv[1]))
keys = {e["volume"]: e["key"] for e in map(json.loads, open(sys.argv[2])) if e.get("event") == "started"}
jobs = {j["volume"]: j for j in plan["jobs"]}
assert plan["shards"] == 2 and plan["matrix"] == ["0/2", "1/2"], plan
assert sorted(jobs) == sorted(keys), (sorted(jobs), sorted(keys))
for v, j in jobs.items():
    assert j["key"] == keys[v], (v, "plan key differs from the build's")
    assert j["shard"] in (0, 1) and j["cost"] > 0 and j["samples"] > 0
assert jobs["w/lo"]["deps"] == ["w/hi"], jobs["w/lo"]
assert jobs["w/lo"]["shard"] == jobs["w/hi"]["shard"], "a blending pair split across shards"
assert jobs["w/lo"]["unit"] == jobs["w/hi"]["unit"] == "w/hi"
assert len({j["shard"] for j in jobs.values()}) == 2, "a shard got nothing"
load = [0.0, 0.0]
for j in jobs.values():
    load[j["shard"]] += j["cost"]
assert all(abs(a - b) <= 1e-6 * max(a, 1) for a, b in zip(load, plan["load"])), (load, plan["load"])
for s in (0, 1):
    open("%s/shard%d" % (sys.argv[3], s), "w").write(
        "".join(v + "\n" for v in sorted(jobs) if jobs[v]["shard"] == s))
PY

# each shard bakes its share into the cache they share; the shards run at once
kiln build --json --shard 0/2 -o s0 --cache "$TMP/shared" world.wad.json > "$TMP/ev0" 2> "$TMP/err0" & p0=$!
kiln build --json --shard 1/2 -o s1 --cache "$TMP/shared" world.wad.json > "$TMP/ev1" 2> "$TMP/err1" & p1=$!
wait $p0 || fail "shard 0: $(cat "$TMP/err0")"
wait $p1 || fail "shard 1: $(cat "$TMP/err1")"
cat "$TMP/ev0" "$TMP/ev1" >> "$ALL_EVENTS"
for s in 0 1; do
	got=$(grep -o '^{"event":"started","volume":"[^"]*"' "$TMP/ev$s" | sed 's/.*"volume":"//; s/"$//' | sort)
	[ "$got" = "$(cat "$TMP/shard$s")" ] || fail "shard $s baked [$(echo $got)], its plan says [$(echo $(cat "$TMP/shard$s")))]"
done
# the last build assembles the whole OUT from the cache: no bake, the one-machine bytes
build_ok -o full --cache "$TMP/shared" world.wad.json
check_rebaked
check_cached w/a w/b w/c w/hi w/lo
cmp_tree "$TMP/ref" full
# a shard of one is the whole build; more shards than volumes leaves some with nothing
build_ok --shard 0/1 -o one world.wad.json
check_rebaked w/a w/b w/c w/hi w/lo
build_ok --shard 7/8 -o eight world.wad.json
# bad shards are usage errors
build_fail 2 --shard 2/2 world.wad.json
build_fail 2 --shard 1 world.wad.json
build_fail 2 --shard -1/2 world.wad.json
build_fail 2 --shard 0/0 world.wad.json
kiln plan --shards 0 world.wad.json 2> /dev/null && fail "kiln plan --shards 0 accepted"
echo ok
