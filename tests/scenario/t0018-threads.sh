#!/bin/bash
# How many threads a build's bakes get: --threads N over -j, else the CPUs the process may run
# on (its affinity mask, as a Slurm task, taskset or a cpuset leave it), not the node's cores.
# The done event says ("threads"); a build with nothing to bake leaves it out.
. "$(dirname "$0")/lib.sh"
make_world
threads_of()
{
	python3 - "$EVENTS" <<'PY'
import json, sys
done = [e for e in map(json.loads, filter(str.strip, open(sys.argv[1]))) if e["event"] == "done"]
print(done[-1].get("threads", "none") if done else "none")
PY
}
build_ok --threads 3 -j 2 world.wad.json -o o1
[ "$(threads_of)" = 1 ] || fail "--threads 3 -j 2: each bake should get 1 thread, got $(threads_of)"
build_ok --threads 4 world.wad.json -o o2
[ "$(threads_of)" = 4 ] || fail "--threads 4: got $(threads_of)"
build_ok --verify world.wad.json -o o2
[ "$(threads_of)" = none ] || fail "nothing to bake, yet threads $(threads_of)"
if command -v taskset > /dev/null && taskset -c 0 true 2> /dev/null; then
	taskset -c 0 "$KILN_BIN" build --json world.wad.json -o o3 > "$EVENTS" 2> /dev/null || fail "build under taskset -c 0"
	cat "$EVENTS" >> "$ALL_EVENTS"
	[ "$(threads_of)" = 1 ] || fail "on one allowed CPU (taskset -c 0) of $(nproc --all): threads $(threads_of)"
else
	echo "taskset cannot pin here: the affinity part is not checked"
fi
kiln build --threads 0 world.wad.json -o o4 2> err.txt && fail "--threads 0 accepted"
grep -q "kiln build: --threads needs a number from 1 to 65536, got '0'" err.txt || fail "--threads 0: $(cat err.txt)"
cmp_tree o1 o2 || fail "outputs differ with the thread count"
echo ok
