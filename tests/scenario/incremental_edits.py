#!/usr/bin/env python3
"""incremental_edits.py - random edits on a generated world; after each, the incremental build
(one output directory kept from edit to edit, its plan made from the previous one) must give
exactly the keys and output bytes of a build from scratch in another directory.

  incremental_edits.py KILN DIR SEED STEPS

The world is not axis-aligned: refnodes rotated, scaled and mirrored, a prefab tessellated, a
volume rotated. Edits: move, turn, add or delete a refnode (in a wad or a prefab), change a
prefab's material, add a layer, change a light, change a setting, exclude a light category,
move or turn a volume, add or drop a stacked wad. Prints one
line per edit with how many keys the incremental plan computed; exits 1 at the first
difference, naming it.
"""
import json, math, os, random, shutil, subprocess, sys, time

KILN, DIR, SEED, STEPS = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
HERE = os.path.dirname(os.path.abspath(__file__))
rng = random.Random(SEED)

def gltf(*args):
    subprocess.run([sys.executable, os.path.join(HERE, "gltf.py")] + [str(a) for a in args], check=True)

def write(path, obj):
    with open(os.path.join(DIR, path), "w") as f:
        json.dump(obj, f, indent=1)

def read(path):
    with open(os.path.join(DIR, path)) as f:
        return json.load(f)

def fail(msg):
    print("FAIL: " + msg, file=sys.stderr)
    sys.exit(1)

os.makedirs(os.path.join(DIR, "prefabs"), exist_ok=True)
os.makedirs(os.path.join(DIR, "wads"), exist_ok=True)
open(os.path.join(DIR, "kiln.project"), "w").close()
BAKE = {"rays": 4, "surfel_spacing": 0.5, "bounces": 1, "margin": 0.5}
colors = {}
reversed_ = {1: False} # box1's triangles are in an external buffer, box1.bin, listed either way

def quat_y(deg):
    """A turn about +y as a glTF quaternion (x, y, z, w)."""
    h = math.radians(deg) / 2
    return [0, math.sin(h), 0, math.cos(h)]

def box_gltf(k, out=None):
    # box2 is tessellated: its faces split 3 x 3; box1 keeps its triangles in box1.bin
    gltf("box", out or os.path.join(DIR, "prefabs/box%d.gltf" % k), "--size", 0.6, "--color", *colors[k],
         "--name", "box%d" % k, "--split", 3 if k == 2 else 1,
         *(["--bin"] + (["--reverse"] if reversed_[1] else []) if k == 1 else []))

for k in range(3):
    colors[k] = [0.3 + 0.2 * k, 0.5, 0.4]
    box_gltf(k)
    write("prefabs/cluster%d.wad.json" % k, {"name": "cluster%d" % k, "layers": [], "refnodes": [
        {"name": "b%d" % i, "ref": "box%d.gltf" % ((k + i) % 3), "translation": [i * 0.9 - 0.9, 0, (i % 2) * 0.8],
         "rotation": quat_y(25 * i + 10 * k), "scale": [1, 0.5 + 0.4 * i, 1]}
        for i in range(3)]})
gltf("light", os.path.join(DIR, "prefabs/lamp.gltf"), "--type", "point", "--range", 4, "--intensity", 20, "--name", "lamp")

def wad(i):
    ox = i * 12.0
    # refnode c1 is turned, c2 mirrored (a negative scale flips its winding); volume v1 is turned
    return {"name": "w%d" % i, "layers": [], "bake": dict(BAKE),
            "refnodes": [{"name": "c%d" % c, "ref": "../prefabs/cluster%d.wad.json" % ((i + c) % 3),
                          "translation": [ox + c * 4.0, 0, 0], "rotation": quat_y(30 * c + 7 * i),
                          "scale": [[1, 1, 1], [1.2, 1, 0.9], [-1, 1, 1]][c]} for c in range(3)],
            "gi_volumes": [{"name": "v%d" % v, "translation": [ox + v * 4.0, 0.5, 0], "scale": [2, 1, 2],
                            "rotation": quat_y(35 if v == 1 else 0),
                            "voxel_size": 1.0, "priority": v % 2} for v in range(3)]}

wads = 5
for i in range(wads):
    write("wads/w%d.wad.json" % i, wad(i))
m = read("wads/w1.wad.json")
m["refnodes"].append({"name": "lamp", "ref": "../prefabs/lamp.gltf", "translation": [13, 1.5, 0],
                      "category": "fill"})
write("wads/w1.wad.json", m)
stacked = ["wads/w%d.wad.json" % i for i in range(wads)]
write("world.wad.json", {"name": "world", "layers": [], "wads": stacked})
layers = 0

# reflection probes: wad i's probe (a layer wads/probes<i>.gltf) sits in volume vn of wad j <= i
# (so a probe of one wad can bake in another's volume, and j outlives i: wads go from the end),
# offset from its centre; sync_probes keeps it there as volumes move
probes = {}

def sync_probes():
    for i in list(probes):
        p = "wads/w%d.wad.json" % i
        m = read(p) if i < wads else None
        if m is None or "probes%d.gltf" % i not in m["layers"]:
            del probes[i]
            continue
        j, vn, dx, dz, desat = probes[i]
        vol = next(v for v in read("wads/w%d.wad.json" % j)["gi_volumes"] if v["name"] == vn)
        t = vol["translation"]
        node = {"name": "probe%d" % i, "translation": [t[0] + dx, t[1], t[2] + dz],
                "extras": {"kiln": {"reflection_probe": {"resolution": 4, "desaturate": desat}}}}
        write("wads/probes%d.gltf" % i, {"asset": {"version": "2.0"}, "scene": 0,
                                         "scenes": [{"nodes": [0]}], "nodes": [node]})

def edit():
    """One random edit; returns what it did."""
    what = edit_one()
    sync_probes()
    return what

def edit_one():
    global layers, wads
    kind = rng.choice(["move", "move", "turn", "add", "delete", "material", "layer", "light", "setting",
                       "volume", "prefab", "wads", "exclude", "buffer", "probe", "probe"])
    i = rng.randrange(wads)
    p = "wads/w%d.wad.json" % i
    m = read(p)
    if kind == "move" and m["refnodes"]:
        r = rng.choice(m["refnodes"])
        r["translation"] = [r["translation"][0] + rng.choice([-4.5, -1.2, 0.7, 3.9, 8.0]), 0, rng.uniform(-1, 1)]
        write(p, m)
        return "moved refnode %s/%s" % (m["name"], r["name"])
    if kind == "turn" and m["refnodes"]:
        r = rng.choice(m["refnodes"])
        r["rotation"] = quat_y(rng.choice([-40, 15, 90, 170]))
        if rng.random() < 0.3:
            r["scale"] = rng.choice([[1, 1, 1], [-1, 1, 1], [1, 1.5, 0.7]])
        write(p, m)
        return "turned refnode %s/%s" % (m["name"], r["name"])
    if kind == "add":
        n = "n%d" % rng.randrange(10**6)
        m["refnodes"].append({"name": n, "ref": "../prefabs/box%d.gltf" % rng.randrange(3),
                              "translation": [i * 12.0 + rng.uniform(-2, 10), rng.uniform(0, 1), rng.uniform(-1.5, 1.5)]})
        write(p, m)
        return "added refnode %s/%s" % (m["name"], n)
    if kind == "delete" and m["refnodes"]:
        r = m["refnodes"].pop(rng.randrange(len(m["refnodes"])))
        write(p, m)
        return "deleted refnode %s/%s" % (m["name"], r["name"])
    if kind == "material":
        k = rng.randrange(3)
        colors[k] = [round(rng.uniform(0.1, 0.9), 3), 0.5, 0.4]
        box_gltf(k)
        return "changed the material of prefabs/box%d.gltf" % k
    if kind == "layer":
        layers += 1
        lp = "wads/layer%d.gltf" % layers
        gltf("box", os.path.join(DIR, lp), "--size", 0.5, "--at", i * 12.0 + rng.uniform(0, 8), 0.3, 0.2, "--name", "l%d" % layers)
        m["layers"].append("layer%d.gltf" % layers)
        write(p, m)
        return "added layer %s to %s" % (lp, m["name"])
    if kind == "buffer":
        # only the side file changes: box1.gltf keeps its bytes (and its stat), box1.bin lists
        # the triangles the other way round
        reversed_[1] = not reversed_[1]
        tmp = os.path.join(DIR, "tmp-buffer")
        os.makedirs(tmp, exist_ok=True)
        box_gltf(1, os.path.join(tmp, "box1.gltf"))
        with open(os.path.join(tmp, "box1.gltf"), "rb") as a, open(os.path.join(DIR, "prefabs/box1.gltf"), "rb") as b:
            if a.read() != b.read():
                fail("the buffer edit would change box1.gltf too")
        shutil.copyfile(os.path.join(tmp, "box1.bin"), os.path.join(DIR, "prefabs/box1.bin"))
        return "rewrote prefabs/box1.bin (box1.gltf as it was)"
    if kind == "light":
        gltf("light", os.path.join(DIR, "prefabs/lamp.gltf"), "--type", "point", "--range", rng.choice([3, 4, 6]),
             "--intensity", rng.choice([10, 20, 40]), "--name", "lamp")
        return "changed the light prefabs/lamp.gltf"
    if kind == "setting":
        if rng.random() < 0.5:
            m["bake"]["rays"] = rng.choice([4, 6, 8])
        else:
            m["bake"]["margin"] = rng.choice([0.5, 1.0, 2.5])
        write(p, m)
        return "changed the bake settings of %s" % m["name"]
    if kind == "exclude":
        # the lamp's category left out of (or back into) every volume of wad 1: the light set
        # changes, not the lights
        m = read("wads/w1.wad.json")
        ex = m["bake"].get("exclude_categories", [])
        m["bake"]["exclude_categories"] = [] if ex else ["fill"]
        write("wads/w1.wad.json", m)
        return "exclude_categories of w1 set to %s" % m["bake"]["exclude_categories"]
    if kind == "volume":
        v = rng.choice(m["gi_volumes"])
        v["translation"] = [v["translation"][0] + rng.choice([-3.0, 2.0, 5.0]), 0.5, 0]
        if rng.random() < 0.4:
            v["rotation"] = quat_y(rng.choice([0, 20, 45, 80]))
        if rng.random() < 0.3:
            v["priority"] = rng.choice([0, 1, 2])
        write(p, m)
        return "moved volume %s/%s" % (m["name"], v["name"])
    if kind == "prefab":
        k = rng.randrange(3)
        c = read("prefabs/cluster%d.wad.json" % k)
        r = rng.choice(c["refnodes"])
        r["translation"] = [r["translation"][0] + rng.choice([-0.8, 0.5, 1.7]), 0, r["translation"][2]]
        if rng.random() < 0.4:
            r["rotation"] = quat_y(rng.choice([5, 60, 135]))
        write("prefabs/cluster%d.wad.json" % k, c)
        return "moved refnode %s in prefabs/cluster%d.wad.json" % (r["name"], k)
    if kind == "wads":
        w = read("world.wad.json")
        if len(w["wads"]) == wads and wads > 2 and rng.random() < 0.5:
            w["wads"].pop()
            wads -= 1
            write("world.wad.json", w)
            return "dropped wad w%d" % wads
        write("wads/w%d.wad.json" % wads, wad(wads))
        w["wads"] = w["wads"][:wads] + ["wads/w%d.wad.json" % wads]
        wads += 1
        write("world.wad.json", w)
        return "added wad w%d" % (wads - 1)
    if kind == "probe":
        lp = "probes%d.gltf" % i
        if i in probes and rng.random() < 0.3:
            m["layers"].remove(lp)
            write(p, m)
            return "removed the reflection probe of %s" % m["name"]
        j = rng.randrange(i + 1)
        vn = "v%d" % rng.randrange(3)
        probes[i] = (j, vn, round(rng.uniform(-1, 1), 3), round(rng.uniform(-1, 1), 3), rng.choice([0, 0.5, 1]))
        if lp not in m["layers"]:
            m["layers"].append(lp)
            write(p, m)
        return "put the reflection probe of %s in volume w%d/%s" % (m["name"], j, vn)
    return edit_one()

def build(out, cache):
    r = subprocess.run([KILN, "build", "--json", "-o", out, "--cache", cache, "world.wad.json"], cwd=DIR,
                       stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if r.returncode != 0:
        fail("kiln build -o %s exited %d: %s" % (out, r.returncode, r.stderr))
    done = [json.loads(l) for l in r.stdout.splitlines() if '"event":"done"' in l]
    return done[-1] if done else {"event": "noop"}

def tree(out):
    """Every output file's bytes (not .kiln), and every volume's key from the wads' index.json,
    of the wads in the world now (a dropped wad's outputs stay where they were)."""
    files, keys = {}, {}
    root = os.path.join(DIR, out)
    live = {"world"} | {"w%d" % i for i in range(wads)}
    for dp, dn, fn in os.walk(root):
        dn[:] = [d for d in dn if d != ".kiln" and (dp != root or d in live)]
        for f in fn:
            rel = os.path.relpath(os.path.join(dp, f), root)
            with open(os.path.join(dp, f), "rb") as fh:
                files[rel] = fh.read()
            if f == "index.json":
                for v in json.loads(files[rel])["volumes"]:
                    keys["%s/%s" % (os.path.dirname(rel), v["name"])] = v.get("key")
    return files, keys

build("inc", "inc-cache")
# a scene is summarised once it has stood unchanged for the settle time (2 s,
# pipeline/world/scenecache.h): wait that out once, so the next builds find the scenes no edit
# touched settled whatever this machine's speed (the check below needs one such build)
time.sleep(2.2)
partial = read_back = untouched = summarised = 0
for step in range(STEPS):
    what = edit()
    d = build("inc", "inc-cache")
    shutil.rmtree(os.path.join(DIR, "scratch"), ignore_errors=True)
    s = build("scratch", "scratch-cache")
    fi, ki = tree("inc")
    fs, ks = tree("scratch")
    if ki != ks:
        diff = sorted(k for k in set(ki) | set(ks) if ki.get(k) != ks.get(k))
        fail("after edit %d (%s): keys differ from a build from scratch: %s" % (step + 1, what, diff))
    if set(fi) != set(fs):
        fail("after edit %d (%s): files differ: %s" % (step + 1, what, sorted(set(fi) ^ set(fs))))
    for f in fi:
        if fi[f] != fs[f]:
            fail("after edit %d (%s): %s differs from a build from scratch" % (step + 1, what, f))
    keyed = d.get("keyed", 0)
    if keyed < d.get("targets", 0):
        partial += 1
    read_back += d.get("wads_read", 0) > 0
    untouched += d.get("wads_untouched", 0) > 0
    summarised += d.get("scenes_summarised", 0) > 0
    if s.get("scenes_summarised", 0):
        fail("a build from scratch took %d scenes from a scene cache it cannot have" % s["scenes_summarised"])
    if s.get("wads_read", 0):
        fail("a build from scratch read %d wads from a flattened-wad cache it cannot have" % s["wads_read"])
    print("edit %d: %s: %s of %s keys computed, %s wads read back, %s not needed, %s scenes summarised, "
          "same keys and bytes as from scratch" % (step + 1, what, keyed, d.get("targets", 0), d.get("wads_read", 0),
                                                   d.get("wads_untouched", 0), d.get("scenes_summarised", 0)))
if partial == 0:
    fail("no edit planned incrementally (every build computed every key)")
if read_back == 0:
    fail("no build read a wad back from the flattened-wad cache")
if untouched == 0:
    fail("every build loaded every wad's instances (none was left unread)")
if summarised == 0:
    fail("no build took a scene from the scene cache (every scene was parsed every time)")
print("ok: %d edits, %d planned incrementally, %d with wads read back, %d with wads left unread, "
      "%d with scenes summarised" % (STEPS, partial, read_back, untouched, summarised))
