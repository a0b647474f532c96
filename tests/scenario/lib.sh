# lib.sh - helpers for kiln's scenario tests, in tup's style: each test writes a tiny world
# into a fresh directory, runs builds and asserts on outputs and on the --json event stream.
#   build_ok ARGS...        kiln build --json ARGS must exit 0; events land in $EVENTS
#   build_fail CODE ARGS... kiln build must exit CODE
#   check_rebaked VOL...    the last build baked exactly these volumes (wad/volume), no others
#   check_cached VOL...     the last build took exactly these from the cache
#   check_exist F... / check_not_exist F...
#   add_blended_pair        volumes hi and lo (lo blends with hi) added to make_world's
#   snapshot DIR            copy of OUT's outputs (not .kiln) for cmp_tree
#   cmp_tree A B            every file byte-identical, same file set
# KILN_VALGRIND=1 runs kiln under valgrind (as tup's scenario tests do).
set -eu
: "${KILN_BIN:?KILN_BIN must name the kiln binary}"
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
# tmpfs when there is one: the builds fsync every file, which costs ~10 ms a file on disk
TMPBASE=${KILN_TEST_TMP:-$( [ -d /dev/shm ] && [ -w /dev/shm ] && echo /dev/shm || echo "${TMPDIR:-/tmp}")}
TMP=$(mktemp -d "$TMPBASE/kiln-scenario.XXXXXX")
# every --json event of build_ok and build_fail is kept, and checked against the event schema
# (docs/build-events.schema.json) when the test ends: a test that passed fails on a bad event
ALL_EVENTS=$TMP/all-events.json
at_exit()
{
	local rc=$?
	# a background helper (a lock holder, a sleeper) a failing test left behind
	jobs -p | xargs -r kill 2> /dev/null || true
	if [ $rc = 0 ] && [ -s "$ALL_EVENTS" ]; then
		python3 "$HERE/validate_events.py" "$HERE/../../docs/build-events.schema.json" "$ALL_EVENTS" >&2 ||
			{ echo "FAIL: --json events not valid against docs/build-events.schema.json" >&2; rc=1; }
	fi
	rm -rf "$TMP"
	exit $rc
}
trap at_exit EXIT
cd "$TMP"
touch kiln.project
EVENTS=$TMP/events.json
KILN=("$KILN_BIN")
if [ "${KILN_VALGRIND:-}" = 1 ]; then KILN=(valgrind -q --error-exitcode=99 "$KILN_BIN"); fi

fail() { echo "FAIL: $*" >&2; exit 1; }

gltf() { python3 "$HERE/gltf.py" "$@"; }

# A small bake: few rays, coarse surfels, one bounce, so a volume bakes in well under a second.
SMALL_BAKE='"bake": {"rays": 16, "surfel_spacing": 0.25, "bounces": 1, "margin": 0.5}'

kiln() { "${KILN[@]}" "$@"; }

build_ok()
{
	local rc=0
	kiln build --json "$@" > "$EVENTS" 2> "$TMP/stderr" || rc=$?
	cat "$EVENTS" >> "$ALL_EVENTS"
	[ $rc = 0 ] || { cat "$TMP/stderr" >&2; fail "kiln build $* exited $rc, expected 0"; }
}

build_fail()
{
	local want=$1 rc=0
	shift
	kiln build --json "$@" > "$EVENTS" 2> "$TMP/stderr" || rc=$?
	cat "$EVENTS" >> "$ALL_EVENTS"
	[ $rc = "$want" ] || { cat "$TMP/stderr" >&2; fail "kiln build $* exited $rc, expected $want"; }
}

# The volumes of events of one kind in the last build, sorted, one a line.
events_of()
{
	python3 - "$EVENTS" "$1" <<'PY'
import json, sys
vols = sorted(e["volume"] for e in map(json.loads, open(sys.argv[1])) if e.get("event") == sys.argv[2])
print("\n".join(vols))
PY
}

check_set()
{
	local kind=$1
	shift
	local want got
	want=$(printf '%s\n' "$@" | sed '/^$/d' | sort)
	got=$(events_of "$kind")
	[ "$want" = "$got" ] || fail "$kind: expected [$(echo $want)], got [$(echo $got)]"
}

check_rebaked() { check_set started "$@"; }
check_cached() { check_set cached "$@"; }
check_noop() { grep -q '"event":"noop"' "$EVENTS" || fail "expected a no-op build"; }

check_exist() { for f in "$@"; do [ -e "$f" ] || fail "$f does not exist"; done; }
check_not_exist() { for f in "$@"; do [ ! -e "$f" ] || fail "$f exists"; done; }

snapshot()
{
	rm -rf "$1"
	cp -a out "$1"
	rm -rf "$1/.kiln"
}

cmp_tree()
{
	local a=$1 b=$2
	local list='find . -path ./.kiln -prune -o -type f -print'
	diff <(cd "$a" && eval "$list" | sort) <(cd "$b" && eval "$list" | sort) ||
		fail "file sets of $a and $b differ"
	(cd "$a" && eval "$list") | while read -r f; do
		cmp -s "$a/$f" "$b/$f" || fail "$f differs between $a and $b"
	done
}

# A world of one wad: two crates from a prefab (in volumes a and b), a plain box in c, a
# point light near a with a short range. Volumes are 1 m voxels, far apart (no overlap).
make_world()
{
	mkdir -p prefabs
	gltf box prefabs/crate.gltf --size 0.8 --color 0.7 0.3 0.2 --name crate
	gltf box rock.gltf --size 1.0 --name rock --at 20 0 0
	gltf light lamp.gltf --type point --at 0 1.5 0 --range 3 --intensity 20 --name lamp
	cat > world.wad.json <<JSON
{
  "name": "w",
  "layers": ["rock.gltf", "lamp.gltf"],
  "refnodes": [
    {"name": "crate_a", "ref": "prefabs/crate.gltf", "translation": [0, 0, 0]},
    {"name": "crate_b", "ref": "prefabs/crate.gltf", "translation": [10, 0, 0]}
  ],
  "gi_volumes": [
    {"name": "a", "translation": [0, 0, 0], "scale": [1.5, 1.5, 1.5], "voxel_size": 1.0},
    {"name": "b", "translation": [10, 0, 0], "scale": [1.5, 1.5, 1.5], "voxel_size": 1.0},
    {"name": "c", "translation": [20, 0, 0], "scale": [1.5, 1.5, 1.5], "voxel_size": 1.0}
  ],
  $SMALL_BAKE
}
JSON
}

# After make_world: volumes hi (priority 1, x 30..32) and lo (x 28..32, margin 0.1), which
# overlap, so lo blends with hi's output; a box 'side' at x 31.6 reaches hi only.
add_blended_pair()
{
	gltf box side.gltf --size 0.5 --name side --at 31.6 0 0
	python3 - world.wad.json <<'PY'
import json, sys
m = json.load(open(sys.argv[1]))
m["layers"].append("side.gltf")
m["gi_volumes"] += [
    {"name": "hi", "translation": [31, 0, 0], "scale": [1, 1, 1], "priority": 1, "voxel_size": 0.5},
    {"name": "lo", "translation": [30, 0, 0], "scale": [2, 1, 1], "voxel_size": 0.5,
     "bake": {"margin": 0.1}}]
json.dump(m, open(sys.argv[1], "w"), indent=1)
PY
}
