#!/bin/bash
# noop_bench.sh - a no-op `kiln build` beside a no-op `ninja` over the same files and
# targets, and the time of a one-prefab edit as the number of affected volumes grows.
#   bench/noop_bench.sh KILN_BIN [DIR] [gen_world.py options...]
# DIR defaults to /dev/shm/kiln-bench (tmpfs: the first build writes ~160,000 files, each
# fsync'ed, which on a disk is hours, not minutes). Figures go to stdout; never pass/fail.
set -eu
KILN=$(realpath "$1")
DIR=${2:-/dev/shm/kiln-bench}
shift $(( $# >= 2 ? 2 : 1 ))
HERE=$(cd "$(dirname "$0")" && pwd)
if [ ! -f "$DIR/build.ninja" ]; then
	python3 "$HERE/gen_world.py" "$DIR" "$@"
fi
cd "$DIR"
best() { # best-of-N wall time of a command, in ms
	local n=$1 best=999999 t0 t1 ms
	shift
	for _ in $(seq "$n"); do
		t0=$(date +%s%N); "$@" > /dev/null; t1=$(date +%s%N)
		ms=$(( (t1 - t0) / 1000000 ))
		[ $ms -lt $best ] && best=$ms
	done
	echo $best
}
echo "world: $(grep -c '^build ' build.ninja) volumes, $(ls wads | wc -l) wads"
t0=$(date +%s%N)
"$KILN" build -j 2 world.wad.json > /dev/null
echo "first kiln build (all bakes, trivial settings): $(( ($(date +%s%N) - t0) / 1000000 )) ms"
ninja > /dev/null
ninja > /dev/null
"$KILN" build world.wad.json > /dev/null
k=$(best 5 "$KILN" build world.wad.json)
n=$(best 5 ninja)
echo "no-op: kiln build $k ms, ninja $n ms (best of 5), kiln/ninja = $(python3 -c "print(round($k/$n, 3))")"
touch prefabs/*.gltf prefabs/*.wad.json
t0=$(date +%s%N); "$KILN" build world.wad.json > /dev/null; t1=$(date +%s%N)
echo "after touching every prefab (content unchanged): kiln $(( (t1 - t0) / 1000000 )) ms, no rebake (ninja would rebuild every edge)"
for n in 1 10 100 1000; do
	[ -f prefabs/edit_$n.gltf ] || continue
	sed -i 's/0.9, 0.1, 0.1/0.8, 0.2, 0.1/; t; s/0.8, 0.2, 0.1/0.9, 0.1, 0.1/' prefabs/edit_$n.gltf
	t0=$(date +%s%N)
	"$KILN" build --json -j 2 world.wad.json > events.json
	t1=$(date +%s%N)
	# what the build did, from its done event (a kiln without these fields prints -)
	out=$(python3 -c 'import json, sys
d = [json.loads(l) for l in open(sys.argv[1]) if "\"done\"" in l]
d = d[-1] if d else {}
print("%s baked, %s keys computed, %s wads read back, %s wads not read, %s scenes summarised" % tuple(d.get(k, "-")
      for k in ("baked", "keyed", "wads_read", "wads_untouched", "scenes_summarised")))' events.json)
	echo "edit of prefab edit_$n: $(( (t1 - t0) / 1000000 )) ms: $out"
done
