#!/bin/bash
# An edit plans what it touches (pipeline/build/planstate.h): the keys of the volumes an edit
# cannot reach are the previous plan's. Random edits of every kind on a generated world, and
# after each the incremental build's keys and output bytes are a build from scratch's.
. "$(dirname "$0")/lib.sh"
python3 "$HERE/incremental_edits.py" "$KILN_BIN" "$TMP/world" 26 14 > "$TMP/edits.txt" ||
	{ cat "$TMP/edits.txt" >&2; fail "incremental and from-scratch builds differ"; }
cat "$TMP/edits.txt"
# one prefab moved in one wad: its wad's three volumes are planned again, not the world's
cd "$TMP/world"
python3 - <<'PY'
import json
m = json.load(open("wads/w0.wad.json"))
m["refnodes"][0]["translation"][0] += 0.25
json.dump(m, open("wads/w0.wad.json", "w"))
PY
# -n plans as the build does: from the previous plan, the same few keys, naming the change
kiln build -n --json -o inc world.wad.json > dry.json 2> dry.err || { cat dry.err >&2; fail "-n failed"; }
grep -q '"reason":"key changed"' dry.json || fail "-n lists no changed key after a refnode move: $(cat dry.json)"
grep -q '"input":"instance","change":"changed"' dry.json || fail "-n does not name the moved instance: $(cat dry.json)"
dkeyed=$(python3 -c 'import json,sys; print([json.loads(l) for l in open(sys.argv[1]) if "\"done\"" in l][-1]["keyed"])' dry.json)
[ "$dkeyed" -le 3 ] || fail "-n computed $dkeyed keys for a refnode move inside wad w0"
kiln build --json -o inc --cache inc-cache world.wad.json > "$EVENTS" 2> "$TMP/stderr" ||
	{ cat "$TMP/stderr" >&2; fail "build after a refnode move failed"; }
cat "$EVENTS" >> "$ALL_EVENTS"
keyed=$(python3 -c 'import json,sys; print([json.loads(l) for l in open(sys.argv[1]) if "\"done\"" in l][-1]["keyed"])' "$EVENTS")
[ "$keyed" -le 3 ] || fail "a refnode move inside wad w0 computed $keyed keys, more than w0's 3 volumes"
[ "$keyed" -ge 1 ] || fail "a refnode move inside wad w0 computed no key"
# a damaged flattened wad is not read: its wad is expanded again, the keys stay right
for f in inc/.kiln/flat/*; do
	python3 -c 'import sys; p=sys.argv[1]; b=bytearray(open(p,"rb").read()); b[len(b)//2]^=1; open(p,"wb").write(b)' "$f"
done
python3 - <<'PY'
import json
m = json.load(open("wads/w1.wad.json"))
m["refnodes"][0]["translation"][2] += 0.125
json.dump(m, open("wads/w1.wad.json", "w"))
PY
kiln build --json -o inc --cache inc-cache world.wad.json > "$EVENTS" 2> "$TMP/stderr" ||
	{ cat "$TMP/stderr" >&2; fail "build over damaged flattened wads failed"; }
cat "$EVENTS" >> "$ALL_EVENTS"
grep -q '"wads_read":0' "$EVENTS" || fail "damaged flattened wads were read: $(tail -1 "$EVENTS")"
rm -rf scratch && kiln build -o scratch --cache scratch-cache world.wad.json 2> /dev/null ||
	fail "the build from scratch failed"
for f in scratch/*/index.json; do
	cmp -s "$f" "inc/${f#scratch/}" || fail "after damaged flattened wads, ${f#scratch/} differs from scratch"
done
# a damaged plan state is not trusted: the plan is made in full, the keys stay right
printf 'kiln-plan 1\nA 00\n' > inc/.kiln/plan
kiln build -n -o inc world.wad.json > dry.txt || fail "kiln build -n with a damaged plan state failed"
[ ! -s dry.txt ] || fail "a damaged plan state made volumes out of date: $(cat dry.txt)"
# wads whose geometry is in layers: an edit in one leaves the other's instances unread (its
# flattened entry places the layer's meshes; they once never matched, and every layered wad
# was expanded again on every edit)
mkdir -p "$TMP/lay ré/wads" && cd "$TMP/lay ré" && : > kiln.project
for i in 0 1; do
	python3 "$HERE/gltf.py" box "wads/art é $i.gltf" --size 0.8 --split 2 --at $((i * 12)) 0.4 0 --name "art$i"
	printf '{"name": "l%d", "layers": ["art é %d.gltf"], "refnodes": [], "bake": {"rays": 4, "surfel_spacing": 0.5, "bounces": 1, "margin": 0.5},\n "gi_volumes": [{"name": "v", "translation": [%d, 0.5, 0], "scale": [2, 1, 2], "voxel_size": 1.0}]}\n' \
		$i $i $((i * 12)) > "wads/l$i.wad.json"
done
printf '{"name": "world", "layers": [], "wads": ["wads/l0.wad.json", "wads/l1.wad.json"]}\n' > world.wad.json
kiln build -o out world.wad.json 2> "$TMP/stderr" || { cat "$TMP/stderr" >&2; fail "the layered world's build failed"; }
python3 "$HERE/gltf.py" box "wads/art é 0.gltf" --size 0.8 --split 2 --at 0.25 0.4 0 --name art0
kiln build --json -o out world.wad.json > "$EVENTS" 2> "$TMP/stderr" ||
	{ cat "$TMP/stderr" >&2; fail "the layered world's edit failed"; }
grep -q '"wads_untouched":1' "$EVENTS" ||
	fail "an edit of wad l0's layer read wad l1's instances too: $(grep '"event":"done"' "$EVENTS")"
rm -rf scratch && kiln build -o scratch world.wad.json 2> /dev/null || fail "the layered world from scratch failed"
for f in scratch/*/index.json; do
	cmp -s "$f" "out/${f#scratch/}" || fail "layered world: ${f#scratch/} differs from scratch"
done
echo ok
