#!/bin/bash
# The sample world's every output, byte for byte, against tests/data/sample_world.sha256: a
# restructure that means to change nothing (moving code, one plan, one reader) must leave
# these bytes as they were. kiln bake --rays 32 (the final gather of the interior stays at its
# authored 1536), 2 threads. A change that is meant to change the bake's bytes (a baker or
# format version) regenerates the list: KILN_UPDATE_DIGESTS=1 ctest -R sample_digests, and
# the commit says why the bytes moved. Skipped under the sanitizers (ten times slower; the
# byte-level determinism of threads and -j is tested elsewhere).
set -eu
: "${KILN_BIN:?KILN_BIN must name the kiln binary}"
: "${KILN_SOURCE_DIR:?KILN_SOURCE_DIR must name the source tree}"
if [ -n "${KILN_ASAN:-}" ]; then
	echo "sample_digests: skipped under the sanitizers (a full sample-world bake there takes minutes)"
	exit 0
fi
LIST=$KILN_SOURCE_DIR/tests/data/sample_world.sha256
TMP=$(mktemp -d "${TMPDIR:-/tmp}/kiln-digests.XXXXXX")
trap 'rm -rf "$TMP"' EXIT
"$KILN_BIN" bake -q --rays 32 --threads 2 -o "$TMP/out" "$KILN_SOURCE_DIR/manifests/forest/forest.wad.json" \
	> "$TMP/bake.txt" 2> "$TMP/bake.err" || { cat "$TMP/bake.err" >&2; echo "FAIL: kiln bake exited $?" >&2; exit 1; }
(cd "$TMP/out" && find . -path ./.kiln -prune -o -type f -print | sed 's|^\./||' | LC_ALL=C sort | xargs sha256sum) > "$TMP/got.sha256"
if [ "${KILN_UPDATE_DIGESTS:-}" = 1 ]; then
	cp "$TMP/got.sha256" "$LIST"
	echo "sample_digests: wrote $(wc -l < "$LIST") digests to $LIST"
	exit 0
fi
if ! diff -u "$LIST" "$TMP/got.sha256"; then
	echo "FAIL: the sample world's outputs differ from tests/data/sample_world.sha256 (above: - expected, + got)" >&2
	exit 1
fi
echo "sample_digests: $(wc -l < "$LIST") output files byte-identical"
