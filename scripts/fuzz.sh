#!/usr/bin/env bash
# scripts/fuzz.sh SECONDS [HARNESS...]: builds the libFuzzer harnesses of tests/fuzz/ with
# clang (ASan + UBSan, coverage on the whole library) in build-fuzz/ and runs each for SECONDS,
# seeded with its regression corpus (tests/fuzz/corpus/<name>/) and the sample world's files
# of its kind. New coverage goes to build-fuzz/corpus/<name>/ (kept between runs, not
# committed); a crash is written to build-fuzz/crashes/<name>/ and the script exits 1 naming
# it: minimise it (fuzz_<name> -minimize_crash=1), fix the bug, and commit the input to
# tests/fuzz/corpus/<name>/crash-<what> so ctest replays it on every build. Prints, per
# harness, the executions, the coverage (libFuzzer's "cov" edges and "ft" features) and the
# corpus size, for bench/README.
#
# With no HARNESS, all of: manifest gltf kvol exr state. Needs clang (apt install clang).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ $# -lt 1 ] || ! [[ $1 =~ ^[0-9]+$ ]] || [ "$1" = 0 ]; then
  echo "usage: scripts/fuzz.sh SECONDS [manifest|gltf|kvol|exr|state]..." >&2
  exit 2
fi
secs=$1; shift
harnesses=("$@")
[ ${#harnesses[@]} -gt 0 ] || harnesses=(manifest gltf kvol exr state)
command -v clang >/dev/null || { echo "fuzz.sh: clang is not installed (apt install clang)" >&2; exit 2; }
CC=clang CXX=clang++ cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DKILN_FUZZ=ON >/dev/null
targets=()
for h in "${harnesses[@]}"; do targets+=("fuzz_$h"); done
cmake --build build-fuzz --target "${targets[@]}"

# seeds from the repository, by kind
seeds_for() {
  case $1 in
    manifest) find manifests tests/data/manifest -name '*.wad.json' ;;
    gltf) find manifests tests/data/gltf-samples -name '*.gltf' -size -200k -o -name '*.glb' -size -200k ;;
    kvol|exr|state) ;; # the committed corpus is the seed (baked files are made by kiln itself)
  esac
}
max_len() { case $1 in gltf|exr|kvol) echo 262144 ;; *) echo 16384 ;; esac; }

status=0
for h in "${harnesses[@]}"; do
  work=build-fuzz/corpus/$h crashes=build-fuzz/crashes/$h
  mkdir -p "$work" "$crashes"
  seeds_for "$h" | while read -r f; do cp -n "$f" "$work/" 2>/dev/null || true; done
  log=build-fuzz/fuzz-$h.log
  echo "fuzz.sh: $h for ${secs}s"
  set +e
  ASAN_OPTIONS=detect_leaks=1 build-fuzz/tests/fuzz_$h -max_total_time="$secs" \
    -max_len="$(max_len "$h")" -rss_limit_mb=4096 -timeout=30 -print_final_stats=1 \
    -artifact_prefix="$crashes/" "$work" "tests/fuzz/corpus/$h" >"$log" 2>&1
  rc=$?
  set -e
  line=$(grep -E '^#[0-9]+.*(DONE|cov:)' "$log" | tail -1 || true)
  execs=$(grep -E '^stat::number_of_executed_units' "$log" | awk '{print $2}' || true)
  echo "fuzz.sh: $h: ${execs:-?} execs; last: ${line:-none}; corpus $(ls "$work" | wc -l) files"
  if [ $rc -ne 0 ]; then
    echo "fuzz.sh: $h FAILED (exit $rc): $(ls -t "$crashes" | head -1); see $log" >&2
    status=1
  fi
done
exit $status
