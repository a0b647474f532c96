#!/usr/bin/env python3
"""gltf.py - writes tiny .gltf scenes for the scenario tests (buffers embedded as base64, or
external with --bin so a test can edit a side file).

  gltf.py box OUT [--size S] [--split K] [--color R G B] [--at X Y Z] [--bin] [--reverse]
              [--alpha-mode OPAQUE|MASK|BLEND] [--alpha A] [--cutoff C]
  gltf.py light OUT --type point|directional [--at X Y Z] [--range R] [--intensity I] [--name N]
"""
import argparse, base64, json, struct, os

def box(size, split=1):
    """A cube of edge size, each face split into split x split quads (a tessellated surface)."""
    s = size / 2
    faces = [((1,0,0),(0,1,0),(0,0,1)), ((-1,0,0),(0,0,1),(0,1,0)), ((0,1,0),(0,0,1),(1,0,0)),
             ((0,-1,0),(1,0,0),(0,0,1)), ((0,0,1),(1,0,0),(0,1,0)), ((0,0,-1),(0,1,0),(1,0,0))]
    pos, nrm, idx = [], [], []
    k = split
    for n, u, v in faces:
        for qa in range(k):
            for qb in range(k):
                base = len(pos)
                for da, db in ((0,0),(1,0),(1,1),(0,1)):
                    a = -1 + 2 * (qa + da) / k
                    b = -1 + 2 * (qb + db) / k
                    pos.append(tuple(s*(n[i] + a*u[i] + b*v[i]) for i in range(3)))
                    nrm.append(n)
                idx += [base, base+1, base+2, base, base+2, base+3]
    return pos, nrm, idx

def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("kind"); ap.add_argument("out")
    ap.add_argument("--size", type=float, default=1.0)
    ap.add_argument("--split", type=int, default=1)
    ap.add_argument("--color", type=float, nargs=3, default=[0.8, 0.8, 0.8])
    ap.add_argument("--at", type=float, nargs=3, default=[0, 0, 0])
    ap.add_argument("--bin", action="store_true")
    ap.add_argument("--reverse", action="store_true")
    ap.add_argument("--type", default="point")
    ap.add_argument("--range", type=float, default=0)
    ap.add_argument("--intensity", type=float, default=10)
    ap.add_argument("--name", default="thing")
    ap.add_argument("--alpha-mode", default=None)
    ap.add_argument("--alpha", type=float, default=1.0)
    ap.add_argument("--cutoff", type=float, default=None)
    a = ap.parse_args()
    g = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}]}
    if a.kind == "box":
        pos, nrm, idx = box(a.size, a.split)
        if a.reverse: # the same triangles listed last to first: other bytes, same surface
            idx = [i for t in range(len(idx) // 3 - 1, -1, -1) for i in idx[3 * t:3 * t + 3]]
        data = b"".join(struct.pack("<3f", *p) for p in pos) + \
            b"".join(struct.pack("<3f", *n) for n in nrm) + \
            b"".join(struct.pack("<H", i) for i in idx)
        nv = len(pos)
        if a.bin:
            binname = os.path.splitext(os.path.basename(a.out))[0] + ".bin"
            with open(os.path.join(os.path.dirname(a.out) or ".", binname), "wb") as f:
                f.write(data)
            uri = binname
        else:
            uri = "data:application/octet-stream;base64," + base64.b64encode(data).decode()
        g["buffers"] = [{"byteLength": len(data), "uri": uri}]
        g["bufferViews"] = [{"buffer": 0, "byteOffset": 0, "byteLength": nv * 12},
                            {"buffer": 0, "byteOffset": nv * 12, "byteLength": nv * 12},
                            {"buffer": 0, "byteOffset": nv * 24, "byteLength": len(idx) * 2}]
        lo = [min(p[i] for p in pos) for i in range(3)]
        hi = [max(p[i] for p in pos) for i in range(3)]
        g["accessors"] = [
            {"bufferView": 0, "componentType": 5126, "count": nv, "type": "VEC3", "min": lo, "max": hi},
            {"bufferView": 1, "componentType": 5126, "count": nv, "type": "VEC3"},
            {"bufferView": 2, "componentType": 5123, "count": len(idx), "type": "SCALAR"}]
        mat = {"name": "mat", "pbrMetallicRoughness": {"baseColorFactor": a.color + [a.alpha]}}
        if a.alpha_mode:
            mat["alphaMode"] = a.alpha_mode
        if a.cutoff is not None:
            mat["alphaCutoff"] = a.cutoff
        g["materials"] = [mat]
        g["meshes"] = [{"name": a.name, "primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1},
                                                          "indices": 2, "material": 0}]}]
        g["nodes"] = [{"name": a.name, "mesh": 0, "translation": a.at}]
    else:
        light = {"type": a.type, "color": [1, 1, 1], "intensity": a.intensity, "name": a.name}
        if a.range > 0:
            light["range"] = a.range
        g["extensionsUsed"] = ["KHR_lights_punctual"]
        g["extensions"] = {"KHR_lights_punctual": {"lights": [light]}}
        g["nodes"] = [{"name": a.name, "translation": a.at,
                       "extensions": {"KHR_lights_punctual": {"light": 0}}}]
    with open(a.out, "w") as f:
        json.dump(g, f, indent=1)

main()
