#!/usr/bin/env python3
"""gen_world.py - writes a large kiln world for bench/noop_bench.sh, and the build.ninja that
describes the same targets to ninja (one edge per volume, its input files as inputs).

  gen_world.py DIR [--wads 1000] [--volumes-per-wad 10] [--clusters-per-wad 10]
               [--boxes-per-cluster 100] [--layer-meshes 0]

Defaults: 1000 wads x 10 volumes = 10,000 volumes; 1000 wads x 10 cluster refnodes x 100
boxes = 10^6 instances. Bakes are trivial (1x1x1 voxels, 1 ray, coarse surfels, no bounce).
Edit prefabs edit_N.gltf are placed once in each of N volumes (N = 1, 10, 100, 1000), so
editing one rebakes exactly N volumes. --layer-meshes M gives every wad a glTF layer of its own
(wads/wNNNN_art.gltf) holding M box meshes, one node each, as artists' levels hold their
geometry in layers: what an edit costs when every wad has a scene of its own to load.
"""
import argparse, base64, json, os, struct

def box_gltf(name, size, color):
    s = size / 2
    pos = [(-s,-s,-s),(s,-s,-s),(s,s,-s),(-s,s,-s),(-s,-s,s),(s,-s,s),(s,s,s),(-s,s,s)]
    idx = [0,2,1,0,3,2, 4,5,6,4,6,7, 0,1,5,0,5,4, 3,7,6,3,6,2, 0,4,7,0,7,3, 1,2,6,1,6,5]
    data = b"".join(struct.pack("<3f", *p) for p in pos) + b"".join(struct.pack("<H", i) for i in idx)
    return {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
            "nodes": [{"name": name, "mesh": 0}],
            "meshes": [{"name": name, "primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "material": 0}]}],
            "materials": [{"pbrMetallicRoughness": {"baseColorFactor": color + [1]}}],
            "buffers": [{"byteLength": len(data), "uri": "data:application/octet-stream;base64," + base64.b64encode(data).decode()}],
            "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 96}, {"buffer": 0, "byteOffset": 96, "byteLength": 72}],
            "accessors": [{"bufferView": 0, "componentType": 5126, "count": 8, "type": "VEC3", "min": [-s]*3, "max": [s]*3},
                          {"bufferView": 1, "componentType": 5123, "count": 36, "type": "SCALAR"}]}

def layer_gltf(count, ox, seed):
    """count unit boxes of their own meshes along the wad's row of volumes, 0.4 m tall"""
    s = 0.2
    pos = [(-s,-s,-s),(s,-s,-s),(s,s,-s),(-s,s,-s),(-s,-s,s),(s,-s,s),(s,s,s),(-s,s,s)]
    idx = [0,2,1,0,3,2, 4,5,6,4,6,7, 0,1,5,0,5,4, 3,7,6,3,6,2, 0,4,7,0,7,3, 1,2,6,1,6,5]
    data = b"".join(struct.pack("<3f", *p) for p in pos) + b"".join(struct.pack("<H", i) for i in idx)
    g = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": list(range(count))}],
         "nodes": [], "meshes": [], "accessors": [],
         "materials": [{"pbrMetallicRoughness": {"baseColorFactor": [0.6, 0.6, 0.5, 1]}}],
         "buffers": [{"byteLength": len(data), "uri": "data:application/octet-stream;base64," + base64.b64encode(data).decode()}],
         "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 96}, {"buffer": 0, "byteOffset": 96, "byteLength": 72}]}
    for i in range(count):
        g["accessors"] += [{"bufferView": 0, "componentType": 5126, "count": 8, "type": "VEC3", "min": [-s]*3, "max": [s]*3},
                           {"bufferView": 1, "componentType": 5123, "count": 36, "type": "SCALAR"}]
        g["meshes"].append({"name": "m%d" % i, "primitives": [{"attributes": {"POSITION": 2 * i}, "indices": 2 * i + 1, "material": 0}]})
        g["nodes"].append({"name": "n%d" % i, "mesh": i,
                           "translation": [ox + (i * 7 + seed) % 97 * 1.0, 0.2, -3.0 - (i % 5)]})
    return g

def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("--wads", type=int, default=1000)
    ap.add_argument("--volumes-per-wad", type=int, default=10)
    ap.add_argument("--clusters-per-wad", type=int, default=10)
    ap.add_argument("--boxes-per-cluster", type=int, default=100)
    ap.add_argument("--layer-meshes", type=int, default=0)
    a = ap.parse_args()
    d = a.dir
    os.makedirs(os.path.join(d, "prefabs"), exist_ok=True)
    os.makedirs(os.path.join(d, "wads"), exist_ok=True)
    open(os.path.join(d, "kiln.project"), "w").close()
    kinds = 10
    for k in range(kinds):
        json.dump(box_gltf("box%d" % k, 0.3, [0.2 + 0.07 * k, 0.5, 0.5]), open(os.path.join(d, "prefabs/box%d.gltf" % k), "w"))
        side = int(round(a.boxes_per_cluster ** 0.5 + 0.4999))
        refs = [{"name": "b%d" % i, "ref": "box%d.gltf" % k,
                 "translation": [(i % side) * 0.5 - 2.5, 0, (i // side) * 0.5 - 2.5]} for i in range(a.boxes_per_cluster)]
        json.dump({"name": "cluster%d" % k, "layers": [], "refnodes": refs},
                  open(os.path.join(d, "prefabs/cluster%d.wad.json" % k), "w"), indent=0)
    edits = [n for n in (1, 10, 100, 1000) if n <= a.wads * a.volumes_per_wad]
    for n in edits:
        json.dump(box_gltf("edit%d" % n, 0.2, [0.9, 0.1, 0.1]), open(os.path.join(d, "prefabs/edit_%d.gltf" % n), "w"))
    vol_spacing = 10.0
    ninja = ["rule bake", "  command = touch $out", ""]
    total_vols = a.wads * a.volumes_per_wad
    exts = ["kvol", "sh0.ktx2", "sh1.ktx2", "sh2.ktx2", "sh3.ktx2", "band0.exr", "skyvis.exr"]
    manifests = []
    for w in range(a.wads):
        ox = w * 200.0
        refnodes, vols = [], []
        for c in range(a.clusters_per_wad):
            refnodes.append({"name": "c%d" % c, "ref": "../prefabs/cluster%d.wad.json" % ((w + c) % kinds),
                             "translation": [ox + (c % a.volumes_per_wad) * vol_spacing, 0, (c // a.volumes_per_wad) * 7.0]})
        for v in range(a.volumes_per_wad):
            gi = w * a.volumes_per_wad + v
            vols.append({"name": "v%d" % v, "translation": [ox + v * vol_spacing, 0, 0], "scale": [3, 1, 3],
                         "voxel_size": 100.0})
            for n in edits:
                # edit_N sits in every (total/N)-th volume: exactly N volumes contain one
                if gi % (total_vols // n) == 0:
                    refnodes.append({"name": "e%d_%d" % (n, v), "ref": "../prefabs/edit_%d.gltf" % n,
                                     "translation": [ox + v * vol_spacing + 1 + 0.3 * edits.index(n), 0.5, 1]})
        name = "w%04d" % w
        layers = []
        if a.layer_meshes:
            layers = ["%s_art.gltf" % name]
            json.dump(layer_gltf(a.layer_meshes, ox, w), open(os.path.join(d, "wads", layers[0]), "w"))
        m = {"name": name, "layers": layers, "refnodes": refnodes, "gi_volumes": vols,
             "bake": {"rays": 1, "surfel_spacing": 1.0, "bounces": 0, "margin": 0.1}}
        path = "wads/%s.wad.json" % name
        json.dump(m, open(os.path.join(d, path), "w"), indent=0)
        manifests.append(path)
        for v in range(a.volumes_per_wad):
            gi = w * a.volumes_per_wad + v
            ins = [path] + ["wads/" + l for l in layers] + sorted({"prefabs/cluster%d.wad.json" % ((w + c) % kinds) for c in range(a.clusters_per_wad) if c % a.volumes_per_wad == v})
            ins += ["prefabs/box%d.gltf" % ((w + c) % kinds) for c in range(a.clusters_per_wad) if c % a.volumes_per_wad == v]
            ins += ["prefabs/edit_%d.gltf" % n for n in edits if gi % (total_vols // n) == 0]
            outs = " ".join("nout/%s/v%d.%s" % (name, v, e) for e in exts)
            ninja.append("build %s: bake %s" % (outs, " ".join(sorted(set(ins)))))
    json.dump({"name": "world", "layers": [], "wads": ["wads/%s.wad.json" % ("w%04d" % w) for w in range(a.wads)]},
              open(os.path.join(d, "world.wad.json"), "w"), indent=0)
    open(os.path.join(d, "build.ninja"), "w").write("\n".join(ninja) + "\n")
    print("wrote %s: %d wads, %d volumes, %d instances" % (d, a.wads, total_vols,
          a.wads * a.clusters_per_wad * a.boxes_per_cluster + sum(edits)))

main()
