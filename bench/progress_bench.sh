#!/bin/bash
# progress_bench.sh - how good kiln build's time-left estimates are (docs/build.md, Output):
# bakes the sample world (manifests/) from nothing with --json, every progress report kept
# (KILN_TEST_PROGRESS=all), and prints, for each volume and for the whole build, the time left
# the estimate said at 10%, 25% and 50% of its actual time beside the time it really had
# left, and their ratio (bench/progress_table.py).
#   bench/progress_bench.sh KILN_BIN [JOBS...]        (default: -j 1 and -j 2)
# Each run bakes into a fresh OUT under DIR (default /dev/shm/kiln-progress-bench), so nothing
# comes from a cache. Figures go to stdout, the events to DIR/j<N>.json; never pass/fail.
set -eu
KILN=$(realpath "$1")
shift
JOBS=("$@")
[ ${#JOBS[@]} -gt 0 ] || JOBS=(1 2)
HERE=$(cd "$(dirname "$0")" && pwd)
DIR=${KILN_BENCH_DIR:-/dev/shm/kiln-progress-bench}
mkdir -p "$DIR"
WAD="$HERE/../manifests/forest/forest.wad.json"
echo "machine: $(nproc) cores, load average $(cut -d' ' -f1-3 /proc/loadavg)"
for j in "${JOBS[@]}"; do
	rm -rf "$DIR/out-j$j"
	KILN_TEST_PROGRESS=all "$KILN" build --json -j "$j" -o "$DIR/out-j$j" "$WAD" > "$DIR/j$j.json" 2> "$DIR/j$j.err" ||
		{ cat "$DIR/j$j.err" >&2; exit 1; }
	echo
	echo "kiln build -j $j (load average after: $(cut -d' ' -f1-3 /proc/loadavg))"
	python3 "$HERE/progress_table.py" "$DIR/j$j.json"
	rm -rf "$DIR/out-j$j"
done
