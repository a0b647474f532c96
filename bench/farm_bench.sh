#!/bin/bash
# farm_bench.sh - the nightly on simulated nodes (docs/farm.md): for the sample world and a
# generated world of many small real bakes, N shards (kiln build --shard I/N --remote-cache URL
# --remote-upload, each its own OUT and local cache) run at once on this machine against one
# nginx cache, for N = 1, 2, 4; then the assemble build (a cold machine: fresh OUT, fresh local
# cache, read only), which must bake nothing and give the bytes of the 1-shard OUT; then a cold
# artist machine baking the world itself, and one with a local edit fetching the rest.
#
#   bench/farm_bench.sh KILN_BIN [DIR]            (DIR: default /dev/shm/kiln-farm-bench, wiped)
#
# FARM_WORLDS="gen sample" (which worlds), FARM_SHARDS="1 2 4", FARM_WADS=20 (the generated
# world: FARM_WADS x 10 volumes, each a 12x4x12-sample volume over a cluster of 64 boxes, lit by
# a sun, FARM_RAYS=96 rays, 2 bounces, surfels 0.1 m), FARM_SAMPLE_BAKE=0 (1: bake the sample
# world once more for the artist's figure; by default the 1-shard nightly's time stands for it,
# uploads included). Prints a markdown table on stdout; every build's events and stderr stay
# in DIR/runs. Needs nginx (Debian nginx-light), python3.
set -euo pipefail
KILN=$(cd "$(dirname "${1:?usage: farm_bench.sh KILN_BIN [DIR]}")" && pwd)/$(basename "$1")
[ -x "$KILN" ] || { echo "farm_bench: $1 is not an executable" >&2; exit 2; }
D=${2:-/dev/shm/kiln-farm-bench}
SRC=$(cd "$(dirname "$0")/.." && pwd)
NGINX=${KILN_NGINX:-$(command -v nginx || echo /usr/sbin/nginx)}
[ -x "$NGINX" ] || { echo "farm_bench: nginx is not installed (Debian nginx-light)" >&2; exit 2; }
WORLDS=${FARM_WORLDS:-gen sample}
SHARDS=${FARM_SHARDS:-1 2 4}
WADS=${FARM_WADS:-20}
RAYS=${FARM_RAYS:-96}
export no_proxy=127.0.0.1,localhost NO_PROXY=127.0.0.1,localhost

rm -rf "$D"
mkdir -p "$D/srv/store" "$D/srv/tmp" "$D/runs"
R=$D/runs
NGINX_PID=
trap '[ -z "$NGINX_PID" ] || kill "$NGINX_PID" 2> /dev/null || true' EXIT
port=$((20000 + RANDOM % 40000))
cat > "$D/srv/nginx.conf" <<CONF
daemon off;
master_process off;
worker_processes 1;
pid $D/srv/nginx.pid;
error_log $D/srv/error.log warn;
events { worker_connections 256; }
http {
	access_log off;
	client_body_temp_path $D/srv/tmp/body;
	proxy_temp_path $D/srv/tmp/proxy;
	fastcgi_temp_path $D/srv/tmp/fastcgi;
	uwsgi_temp_path $D/srv/tmp/uwsgi;
	scgi_temp_path $D/srv/tmp/scgi;
	client_max_body_size 0;
	server {
		listen 127.0.0.1:$port;
		root $D/srv/store;
		location / { dav_methods PUT; create_full_put_path on; dav_access user:rw group:r all:r; }
	}
}
CONF
"$NGINX" -p "$D/srv" -c "$D/srv/nginx.conf" -e "$D/srv/error.log" &
NGINX_PID=$!
for i in $(seq 100); do (exec 3<> "/dev/tcp/127.0.0.1/$port") 2> /dev/null && break; sleep 0.05; done
(exec 3<> "/dev/tcp/127.0.0.1/$port") 2> /dev/null || { echo "farm_bench: nginx did not start: $(cat "$D/srv/error.log")" >&2; exit 1; }
URL=http://127.0.0.1:$port/kiln
now() { date +%s.%N; }
# run NAME ARGS...: one timed kiln build --json in the world's directory (wall, user, sys)
run() {
	local name=$1
	shift
	/usr/bin/time -f '%e %U %S' -o "$R/$name.time" "$KILN" build --json "$@" > "$R/$name.json" 2> "$R/$name.err" ||
		{ echo "farm_bench: $name: kiln build $* failed: $(tail -n 3 "$R/$name.err")" >&2; exit 1; }
}
same_tree() { diff -r -q -x .kiln "$1" "$2" > /dev/null || { echo "farm_bench: $1 and $2 differ" >&2; exit 1; }; }

echo "farm_bench: $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg) before" >&2
for world in $WORLDS; do
	W=$D/$world
	mkdir -p "$W"
	case $world in
	sample)
		cp -a "$SRC/manifests/." "$W/"
		WAD=forest/forest.wad.json ;;
	gen)
		python3 "$SRC/bench/gen_world.py" "$W" --wads "$WADS" --volumes-per-wad 10 --clusters-per-wad 10 \
			--boxes-per-cluster 64 >&2
		python3 "$SRC/tests/scenario/gltf.py" light "$W/prefabs/sun.gltf" --type directional --intensity 3 --name sun
		python3 - "$W" "$RAYS" <<'PY'
import glob, json, sys
# gen_world.py's trivial bakes (1 voxel, 1 ray, no bounce) made real: 0.5 m samples, a sun
for p in glob.glob(sys.argv[1] + "/wads/*.wad.json"):
    m = json.load(open(p))
    m["layers"] = ["../prefabs/sun.gltf"]
    for v in m["gi_volumes"]:
        v["voxel_size"] = 0.5
    m["bake"] = {"rays": int(sys.argv[2]), "surfel_spacing": 0.1, "bounces": 2, "margin": 0.5}
    json.dump(m, open(p, "w"), indent=0)
PY
		WAD=world.wad.json ;;
	*) echo "farm_bench: unknown world '$world' (gen, sample)" >&2; exit 2 ;;
	esac
	cd "$W"
	for n in $SHARDS; do
		"$KILN" plan --shards "$n" --json "$WAD" > "$R/$world-plan-$n.json"
		rm -rf "$D/srv/store/kiln" "$W/nodes"
		mkdir -p "$W/nodes"
		t0=$(now)
		pids=()
		for ((i = 0; i < n; i++)); do
			run "$world-n$n-s$i" --shard "$i/$n" -o "nodes/s$i" --remote-cache "$URL" --remote-upload "$WAD" &
			pids+=($!)
		done
		for p in "${pids[@]}"; do wait "$p"; done
		echo "$(now) $t0" | awk '{printf "%.2f\n", $1 - $2}' > "$R/$world-n$n.wall"
		du -sb "$D/srv/store/kiln" | cut -f1 > "$R/$world-n$n.store"
		# the assemble build: a cold machine, read only; bakes nothing, the 1-shard bytes
		rm -rf "$W/asm"
		run "$world-n$n-asm" -o asm --cache asm-cache --remote-cache "$URL" "$WAD"
		if grep -q '^{"event":"started"' "$R/$world-n$n-asm.json"; then
			echo "farm_bench: the $n-shard assemble of $world baked something" >&2
			exit 1
		fi
		if [ "$n" = "$(echo $SHARDS | cut -d' ' -f1)" ]; then
			rm -rf "$W/full" && cp -a "$W/asm" "$W/full"
		else
			same_tree "$W/full" "$W/asm"
		fi
		rm -rf "$W/asm" "$W/asm-cache"
		echo "farm_bench: $world, $n shard(s): $(cat "$R/$world-n$n.wall") s" >&2
	done
	# a cold artist machine that bakes the world itself (no cache at all)
	if [ $world = gen ] || [ "${FARM_SAMPLE_BAKE:-0}" = 1 ]; then
		rm -rf "$W/bake"
		run "$world-artist-bake" -o bake "$WAD"
		same_tree "$W/full" "$W/bake"
		rm -rf "$W/bake"
	fi
	# an artist with a local edit (the prefab placed in 10 volumes) fetches the rest
	if [ $world = gen ]; then
		python3 - prefabs/edit_10.gltf <<'PY'
import json, sys
g = json.load(open(sys.argv[1]))
g["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"] = [0.1, 0.8, 0.1, 1]
json.dump(g, open(sys.argv[1], "w"))
PY
		rm -rf "$W/edit"
		run "$world-artist-edit" -o edit --cache edit-cache --remote-cache "$URL" "$WAD"
		rm -rf "$W/edit" "$W/edit-cache"
	fi
	rm -rf "$W/nodes"
	cd "$D"
done
echo "farm_bench: load $(cut -d' ' -f1-3 /proc/loadavg) after" >&2

python3 - "$R" "$WORLDS" "$SHARDS" <<'PY'
import json, os, sys
R, worlds, shards = sys.argv[1], sys.argv[2].split(), [int(n) for n in sys.argv[3].split()]
def done(name):
    for line in open(os.path.join(R, name + ".json")):
        e = json.loads(line)
        if e.get("event") == "done":
            return e
    raise SystemExit("no done event in " + name)
def times(name):
    return [float(x) for x in open(os.path.join(R, name + ".time")).read().split()[-3:]]
def kib(b):
    return "%.0f KiB" % (b / 1024) if b < 10 * 1024 * 1024 else "%.1f MiB" % (b / 1048576)
print("| world | shards | volumes per shard | balance | wall | slowest shard: wall, CPU | CPU, all shards | remote hits (shards) | uploaded | bytes up | assemble: wall, hits | bytes down |")
print("|---|---|---|---|---|---|---|---|---|---|---|---|")
for w in worlds:
    for n in shards:
        plan = json.load(open(os.path.join(R, "%s-plan-%d.json" % (w, n))))
        per = [0] * n
        for j in plan["jobs"]:
            per[j["shard"]] += 1
        load = plan["load"]
        bal = max(load) / (sum(load) / n)
        wall = float(open(os.path.join(R, "%s-n%d.wall" % (w, n))).read())
        sh = [(times("%s-n%d-s%d" % (w, n, i)), done("%s-n%d-s%d" % (w, n, i))) for i in range(n)]
        slow = max(sh, key=lambda s: s[0][0])
        cpu_all = sum(t[1] + t[2] for t, _ in sh)
        rem = [d.get("remote", {}) for _, d in sh]
        look = sum(r.get("lookups", 0) for r in rem)
        hits = sum(r.get("hits", 0) for r in rem)
        up = sum(r.get("uploaded", 0) for r in rem)
        bup = sum(r.get("bytes_up", 0) for r in rem)
        a = done("%s-n%d-asm" % (w, n))
        at = times("%s-n%d-asm" % (w, n))
        ar = a.get("remote", {})
        print("| %s | %d | %s | %.2f | %.1f s | %.1f s, %.1f s | %.1f s | %d of %d | %d | %s | %.2f s, %d of %d (%d baked) | %s |" % (
            w, n, "/".join(map(str, per)), bal, wall, slow[0][0], slow[0][1] + slow[0][2], cpu_all,
            hits, look, up, kib(bup), at[0], ar.get("hits", 0), ar.get("lookups", 0), a["baked"],
            kib(ar.get("bytes_down", 0))))
print()
print("| world | cold artist machine | wall | CPU | volumes baked | from the shared cache | bytes down |")
print("|---|---|---|---|---|---|---|")
for w in worlds:
    n = shards[-1]
    a, at = done("%s-n%d-asm" % (w, n)), times("%s-n%d-asm" % (w, n))
    ar = a.get("remote", {})
    print("| %s | fetches the nightly (the %d-shard assemble) | %.2f s | %.2f s | %d | %d of %d | %s |" % (
        w, n, at[0], at[1] + at[2], a["baked"], ar.get("hits", 0), ar.get("lookups", 0), kib(ar.get("bytes_down", 0))))
    if os.path.exists(os.path.join(R, w + "-artist-bake.time")):
        b, bt = done(w + "-artist-bake"), times(w + "-artist-bake")
        print("| %s | bakes it all, no cache | %.1f s | %.1f s | %d | - | - |" % (w, bt[0], bt[1] + bt[2], b["baked"]))
    else:
        n1 = shards[0]
        bt = times("%s-n%d-s0" % (w, n1))
        print("| %s | bakes it all (the %d-shard nightly's time, uploads included) | %.1f s | %.1f s | %d | - | - |" % (
            w, n1, bt[0], bt[1] + bt[2], done("%s-n%d-s0" % (w, n1))["baked"]))
    if os.path.exists(os.path.join(R, w + "-artist-edit.time")):
        e, et = done(w + "-artist-edit"), times(w + "-artist-edit")
        er = e.get("remote", {})
        print("| %s | a local edit in 10 volumes, the rest fetched | %.2f s | %.2f s | %d | %d of %d | %s |" % (
            w, et[0], et[1] + et[2], e["baked"], er.get("hits", 0), er.get("lookups", 0), kib(er.get("bytes_down", 0))))
PY
