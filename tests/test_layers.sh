#!/bin/bash
# scripts/check_layers.py, the include rules the build checks before it compiles: the real
# tree passes, and each broken rule in a small tree is caught, naming the file, the line and
# the rule (an include up the layers, a relative include, a missing file, a backend including
# the other, a bake stage including a backend).
set -eu
: "${KILN_SOURCE_DIR:?KILN_SOURCE_DIR must name the source tree}"
CHECK=$KILN_SOURCE_DIR/scripts/check_layers.py
fail() { echo "FAIL: $*" >&2; exit 1; }
python3 "$CHECK" "$KILN_SOURCE_DIR" || fail "the source tree breaks its own include rules"
T=$(mktemp -d "${TMPDIR:-/tmp}/kiln-layers.XXXXXX")
trap 'rm -rf "$T"' EXIT
mkdir -p "$T"/formats "$T"/pipeline/{common,world,bake/cpu,bake/vulkan,volume,build} "$T"/cmd
for f in formats/error.h pipeline/common/hash.h pipeline/world/world.h pipeline/bake/bake.h \
	pipeline/bake/cpu/bake_cpu.h pipeline/bake/vulkan/bake_vk.h pipeline/volume/varres.h \
	pipeline/build/build.h cmd/cmd.h; do
	echo "/* $f */" > "$T/$f"
done
ok() { python3 "$CHECK" "$T" 2> "$T/err" || { cat "$T/err" >&2; fail "$1: rejected"; }; }
bad() { # bad WHAT FILE LINE-TEXT EXPECTED-MESSAGE
	local what=$1 file=$2 text=$3 want=$4 keep
	keep=$(cat "$T/$file")
	printf '%s\n%s\n' "$keep" "$text" > "$T/$file"
	if python3 "$CHECK" "$T" 2> "$T/err"; then fail "$what: not caught"; fi
	grep -qF "$want" "$T/err" || fail "$what: expected [$want], got [$(cat "$T/err")]"
	grep -q "^$file:2: " "$T/err" || fail "$what: no file:line in [$(cat "$T/err")]"
	echo "$keep" > "$T/$file"
}
# what is allowed: down the layers, a backend including the stages, the build naming a backend
printf '#include "formats/error.h"\n#include "pipeline/world/world.h"\n' > "$T/pipeline/bake/gather.c"
printf '#include "pipeline/bake/bake.h"\n' > "$T/pipeline/bake/cpu/bake_cpu.c"
printf '#include "pipeline/bake/vulkan/bake_vk.h"\n#include "pipeline/bake/cpu/bake_cpu.h"\n' > "$T/pipeline/build/build.c"
ok "allowed includes"
bad "up the layers" pipeline/world/world.h '#include "pipeline/volume/varres.h"' \
	'pipeline/world may not include pipeline/volume'
bad "formats up" formats/error.h '#include "pipeline/common/hash.h"' 'formats may not include pipeline/common'
bad "relative" pipeline/volume/varres.h '#include "../bake/bake.h"' 'include from the repository root, not relative'
bad "missing" pipeline/bake/bake.h '#include "pipeline/bake/nothing.h"' 'no such file under the repository root'
bad "backend to backend" pipeline/bake/cpu/bake_cpu.h '#include "pipeline/bake/vulkan/bake_vk.h"' \
	'the cpu backend may not include pipeline/bake/vulkan/'
bad "stage to backend" pipeline/bake/bake.h '#include "pipeline/bake/cpu/bake_cpu.h"' \
	"the bake's stages may not include pipeline/bake/cpu/"
bad "cmd from pipeline" pipeline/build/build.h '#include "cmd/cmd.h"' 'pipeline/build may not include cmd'
ok "restored"
echo "test_layers: the tree passes; 7 broken rules caught"
