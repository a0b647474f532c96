#!/bin/bash
# kiln bake --preview: the fast look. Its summary says PREVIEW and the settings it used (at
# most 64 directions, a final gather of twice that, at most 3 bounces, surfels twice as far
# apart), and its keys say so: kiln build --check then reports the previewed volume out of
# date, and kiln build bakes it again with its own settings. (How close a preview's light is:
# tests/test_oracle_vs_bake.c, against the path tracer.)
. "$(dirname "$0")/lib.sh"
make_world
# the world's own settings, fuller than the small bake: preview must cut them
python3 - world.wad.json <<'PY'
import json, sys
m = json.load(open(sys.argv[1]))
m["bake"] = {"rays": 256, "bounces": 6, "surfel_spacing": 0.1}
json.dump(m, open(sys.argv[1], "w"), indent=1)
PY
kiln bake world.wad.json --volume w/b -o prev > /dev/null 2> full.txt || fail "plain bake: $(cat full.txt)"
! grep -q PREVIEW full.txt || fail "a plain bake says PREVIEW"
kiln bake world.wad.json --volume w/a --preview -o prev > /dev/null 2> prev.txt || fail "preview: $(cat prev.txt)"
grep -q "baked w/a: PREVIEW (64 directions, final gather 128, 3 bounces, surfels at 0.2 m; kiln build bakes the volume's own settings)" prev.txt ||
	fail "the preview's summary: $(cat prev.txt)"
grep -q "64 directions, [0-9.]* s;" prev.txt || fail "the preview did not bake 64 directions: $(cat prev.txt)"
# its keys are not the volume's own
kiln build --check world.wad.json -o prev > check.txt && fail "after a preview, kiln build --check says up to date"
grep -q "w/a" check.txt || fail "--check does not list the previewed w/a: $(cat check.txt)"
! grep -q "w/b" check.txt || fail "--check lists w/b, baked with its own settings: $(cat check.txt)"
# and kiln build bakes it again with its own settings
build_ok -o prev world.wad.json
grep -q '"event":"finished","volume":"w/a"' "$EVENTS" || fail "kiln build did not rebake the previewed w/a"
kiln build --check world.wad.json -o prev > check.txt || fail "after kiln build, still out of date: $(cat check.txt)"
echo ok
