#!/usr/bin/env python3
"""gen_sample_world.py - (re)generates kiln's sample world under manifests/.

Writes the authored scene files (glTF 2.0 JSON with embedded base64 buffers) and the wad
manifests of the sample world deterministically (same bytes on every run: floats rounded to
6 decimals, fixed key order), then validates every glTF file it wrote, walks the whole world
the way `kiln check` flattens it (layers overlaid by node path, refnodes from manifests and
from glTF node extras, stacked wads) and prints the counts `kiln check` should report.

    python3 scripts/gen_sample_world.py                    # regenerate + validate + counts
    python3 scripts/gen_sample_world.py --check            # only validate what is on disk
    python3 scripts/gen_sample_world.py --copy-props DIR   # also copy the props from DIR
                                                           # (a glTF Sample Models checkout)

Standard library only. The props under manifests/props/ are third-party files copied once
(with their README/licence beside them); the script reads their bounds but never rewrites them
unless --copy-props is given. manifests/WORLD.md describes the result.
"""

import base64
import json
import math
import os
import shutil
import struct
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, "..", "manifests"))   # the kiln project root

# ---------------------------------------------------------------------------------------
# small maths

def rnd(x):
    """Fixed float formatting: 6 decimals, no negative zero."""
    v = round(float(x), 6)
    return 0.0 if v == 0 else v


def clean(o):
    """Rounds every float of a JSON tree (ints and bools untouched)."""
    if isinstance(o, bool) or isinstance(o, int) or isinstance(o, str) or o is None:
        return o
    if isinstance(o, float):
        return rnd(o)
    if isinstance(o, list):
        return [clean(v) for v in o]
    if isinstance(o, dict):
        return {k: [rnd(x) for x in v] if k in FLOAT_ARRAYS else clean(v)
                for k, v in o.items()}
    raise TypeError(type(o))


# keys whose arrays are always written as floats ("0.0", never "0")
FLOAT_ARRAYS = {"translation", "rotation", "scale", "matrix", "color", "baseColorFactor",
                "emissiveFactor", "min", "max"}


def q_axis(axis, deg):
    a = math.radians(deg) / 2
    n = math.sqrt(sum(c * c for c in axis))
    s = math.sin(a) / n
    return [axis[0] * s, axis[1] * s, axis[2] * s, math.cos(a)]


def q_mul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return [aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz]


def q_round(q):
    return [rnd(c) for c in q]


def mat_trs(t=None, r=None, s=None):
    """4x4 row-major list of lists from TRS (glTF order: T * R * S)."""
    t = t or [0, 0, 0]
    x, y, z, w = r or [0, 0, 0, 1]
    s = s or [1, 1, 1]
    R = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
         [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
         [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    return [[R[i][j] * s[j] for j in range(3)] + [t[i]] for i in range(3)] + [[0, 0, 0, 1]]


def mat_node(n):
    if "matrix" in n:
        m = n["matrix"]
        return [[m[c * 4 + r] for c in range(4)] for r in range(4)]
    return mat_trs(n.get("translation"), n.get("rotation"), n.get("scale"))


def mat_mul(A, B):
    return [[sum(A[i][k] * B[k][j] for k in range(4)) for j in range(4)] for i in range(4)]


def mat_pt(M, p):
    return [sum(M[i][k] * p[k] for k in range(3)) + M[i][3] for i in range(3)]


def mat_dir(M, d):
    return [sum(M[i][k] * d[k] for k in range(3)) for i in range(3)]


IDENT = mat_trs()


def aabb_of_box(M, lo, hi):
    pts = [mat_pt(M, [x, y, z]) for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
           for z in (lo[2], hi[2])]
    return ([min(p[k] for p in pts) for k in range(3)], [max(p[k] for p in pts) for k in range(3)])


def f32(x):
    return struct.unpack("<f", struct.pack("<f", x))[0]

# ---------------------------------------------------------------------------------------
# glTF builder (boxes only: POSITION + NORMAL, uint16/uint32 indices)

AXES = [(1, 0, 0), (0, 1, 0), (0, 0, 1)]


def box_faces(lo, hi, split=None):
    """Vertices / indices of an axis-aligned box: per-face normals, counter-clockwise seen
    from outside (u x v = outward normal for every face). With split (metres), each face is a
    grid of quads no larger than split on a side sharing their vertices, as a DCC's subdivided
    box is (tessellated walls: the seams between their triangles must not leak light)."""
    c = [(lo[k] + hi[k]) / 2 for k in range(3)]
    h = [(hi[k] - lo[k]) / 2 for k in range(3)]
    pos, nrm, idx = [], [], []
    for a in range(3):
        for s in (1, -1):
            u, v = (a + 1) % 3, (a + 2) % 3       # e_u x e_v = e_a
            if s < 0:
                u, v = v, u                        # e_v x e_u = -e_a
            base = len(pos)
            if not split:                          # one quad: the original vertex order
                for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                    p = list(c)
                    p[a] += s * h[a]
                    p[u] += du * h[u]
                    p[v] += dv * h[v]
                    pos.append([rnd(x) for x in p])
                    n = [0.0, 0.0, 0.0]
                    n[a] = float(s)
                    nrm.append(n)
                idx += [base, base + 1, base + 2, base, base + 2, base + 3]
                continue
            nu = max(1, math.ceil(2 * h[u] / split - 1e-9))
            nv = max(1, math.ceil(2 * h[v] / split - 1e-9))
            for j in range(nv + 1):
                for i in range(nu + 1):
                    p = list(c)
                    p[a] += s * h[a]
                    p[u] += (-1 + 2 * i / nu) * h[u]
                    p[v] += (-1 + 2 * j / nv) * h[v]
                    pos.append([rnd(x) for x in p])
                    n = [0.0, 0.0, 0.0]
                    n[a] = float(s)
                    nrm.append(n)
            for j in range(nv):
                for i in range(nu):
                    q0 = base + j * (nu + 1) + i
                    q1, q2, q3 = q0 + 1, q0 + nu + 2, q0 + nu + 1
                    idx += [q0, q1, q2, q0, q2, q3]
    return pos, nrm, idx


class Gltf:
    def __init__(self, generator_note):
        self.note = generator_note
        self.buf = bytearray()
        self.views, self.accessors, self.meshes = [], [], []
        self.materials, self.nodes, self.lights = [], [], []
        self.roots = []
        self.ext = set()

    def material(self, name, rgb, rough=0.9, metal=0.0, emissive=None, strength=None,
                 double_sided=False):
        assert all(0.2 <= c <= 0.8 for c in rgb), (name, rgb)
        m = {"name": name,
             "pbrMetallicRoughness": {"baseColorFactor": list(rgb) + [1.0],
                                      "metallicFactor": metal, "roughnessFactor": rough}}
        if emissive:
            m["emissiveFactor"] = list(emissive)
            if strength is not None:
                m["extensions"] = {"KHR_materials_emissive_strength":
                                   {"emissiveStrength": strength}}
                self.ext.add("KHR_materials_emissive_strength")
        if double_sided:
            m["doubleSided"] = True
        self.materials.append(m)
        return len(self.materials) - 1

    def _view(self, data, target):
        while len(self.buf) % 4:
            self.buf.append(0)
        self.views.append({"buffer": 0, "byteOffset": len(self.buf), "byteLength": len(data),
                           "target": target})
        self.buf += data
        return len(self.views) - 1

    def _acc(self, view, ctype, count, typ, mn=None, mx=None):
        a = {"bufferView": view, "componentType": ctype, "count": count, "type": typ}
        if mn is not None:
            a["min"], a["max"] = mn, mx
        self.accessors.append(a)
        return len(self.accessors) - 1

    def mesh(self, name, parts, split=None):
        """parts: [(material, [(lo, hi), ...]), ...]; one primitive per part; split: the
        faces' largest quad (box_faces)."""
        prims = []
        for mat, boxes in parts:
            pos, nrm, idx = [], [], []
            for lo, hi in boxes:
                p, n, i = box_faces(lo, hi, split)
                idx += [len(pos) + k for k in i]
                pos += p
                nrm += n
            pb = b"".join(struct.pack("<3f", *p) for p in pos)
            nb = b"".join(struct.pack("<3f", *n) for n in nrm)
            mn = [rnd(min(p[k] for p in pos)) for k in range(3)]
            mx = [rnd(max(p[k] for p in pos)) for k in range(3)]
            big = len(pos) > 65535
            ib = struct.pack("<%d%s" % (len(idx), "I" if big else "H"), *idx)
            pa = self._acc(self._view(pb, 34962), 5126, len(pos), "VEC3", mn, mx)
            na = self._acc(self._view(nb, 34962), 5126, len(nrm), "VEC3")
            ia = self._acc(self._view(ib, 34963), 5125 if big else 5123, len(idx), "SCALAR")
            prims.append({"attributes": {"POSITION": pa, "NORMAL": na}, "indices": ia,
                          "material": mat, "mode": 4})
        self.meshes.append({"name": name, "primitives": prims})
        return len(self.meshes) - 1

    def light(self, name, kind, color, intensity, rng=None, inner=None, outer=None):
        l = {"name": name, "type": kind, "color": list(color), "intensity": intensity}
        if rng is not None:
            l["range"] = rng
        if kind == "spot":
            l["spot"] = {"innerConeAngle": inner, "outerConeAngle": outer}
        self.lights.append(l)
        self.ext.add("KHR_lights_punctual")
        return len(self.lights) - 1

    def node(self, name, parent=None, mesh=None, t=None, r=None, s=None, kiln=None,
             light=None):
        n = {"name": name}
        if t is not None:
            n["translation"] = list(t)
        if r is not None:
            n["rotation"] = q_round(r)
        if s is not None:
            n["scale"] = list(s)
        if mesh is not None:
            n["mesh"] = mesh
        if light is not None:
            n["extensions"] = {"KHR_lights_punctual": {"light": light}}
        if kiln is not None:
            n["extras"] = {"kiln": kiln}
        self.nodes.append(n)
        i = len(self.nodes) - 1
        if parent is None:
            self.roots.append(i)
        else:
            self.nodes[parent].setdefault("children", []).append(i)
        return i

    def to_json(self):
        g = {"asset": {"version": "2.0",
                       "generator": "kiln scripts/gen_sample_world.py",
                       "extras": {"note": self.note}}}
        if self.ext:
            g["extensionsUsed"] = sorted(self.ext)
        if self.lights:
            g["extensions"] = {"KHR_lights_punctual": {"lights": self.lights}}
        g["scene"] = 0
        g["scenes"] = [{"name": "Scene", "nodes": self.roots}]
        g["nodes"] = self.nodes
        if self.meshes:
            g["materials"] = self.materials
            g["meshes"] = self.meshes
            g["accessors"] = self.accessors
            g["bufferViews"] = self.views
            g["buffers"] = [{"byteLength": len(self.buf),
                             "uri": "data:application/octet-stream;base64," +
                             base64.b64encode(bytes(self.buf)).decode("ascii")}]
        return clean(g)


def write(rel, text):
    path = os.path.join(ROOT, rel)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w", encoding="utf-8", newline="\n") as f:
        f.write(text)
    WRITTEN.append(rel)


def dumps(o, ind=0):
    """JSON with one-space indentation, arrays of scalars on one line (fixed key order: as
    built)."""
    pad = " " * (ind + 1)
    if isinstance(o, dict):
        if not o:
            return "{}"
        items = ["%s%s: %s" % (pad, json.dumps(k), dumps(v, ind + 1)) for k, v in o.items()]
        return "{\n" + ",\n".join(items) + "\n" + " " * ind + "}"
    if isinstance(o, list):
        if all(not isinstance(v, (dict, list)) for v in o):
            return "[" + ", ".join(json.dumps(v) for v in o) + "]"
        return "[\n" + ",\n".join(pad + dumps(v, ind + 1) for v in o) + "\n" + " " * ind + "]"
    return json.dumps(o, ensure_ascii=True)


def write_json(rel, obj):
    obj = clean(obj)
    text = dumps(obj) + "\n"
    assert json.loads(text) == obj
    write(rel, text)


WRITTEN = []

# ---------------------------------------------------------------------------------------
# the props (third-party, copied; read-only here)

PROPS = {
    # model: (files to copy from the Sample Models folder, file kiln references)
    "Duck": (["glTF-Draco/Duck.glb"], "Duck.glb"),
    "Suzanne": (["glTF-Draco/Suzanne.glb"], "Suzanne.glb"),
    "CesiumMilkTruck": (["glTF-Draco/CesiumMilkTruck.glb"], "CesiumMilkTruck.glb"),
    "BoxTextured": (["glTF/BoxTextured.gltf", "glTF/BoxTextured0.bin",
                     "glTF/CesiumLogoFlat.png"], "BoxTextured.gltf"),
    "TwoSidedPlane": (["glTF/TwoSidedPlane.gltf", "glTF/TwoSidedPlane.bin",
                       "glTF/TwoSidedPlane_BaseColor.png",
                       "glTF/TwoSidedPlane_MetallicRoughness.png",
                       "glTF/TwoSidedPlane_Normal.png"], "TwoSidedPlane.gltf"),
    "MetalRoughSpheresNoTextures": (["glTF/MetalRoughSpheresNoTextures.gltf",
                                     "glTF/MetalRoughSpheresNoTextures.bin"],
                                    "MetalRoughSpheresNoTextures.gltf"),
}


def copy_props(src):
    for model, (files, _) in sorted(PROPS.items()):
        dst = os.path.join(ROOT, "props", model)
        os.makedirs(dst, exist_ok=True)
        for f in files + ["README.md"]:
            shutil.copyfile(os.path.join(src, model, f), os.path.join(dst, os.path.basename(f)))


def read_gltf_json(path):
    with open(path, "rb") as f:
        d = f.read()
    if d[:4] == b"glTF":
        magic, ver, length = struct.unpack("<III", d[:12])
        clen, ctype = struct.unpack("<II", d[12:20])
        assert ctype == 0x4E4F534A and length == len(d), path
        return json.loads(d[20:20 + clen].decode("utf-8"))
    return json.loads(d.decode("utf-8"))


def scene_bounds(g, M=IDENT):
    """World AABB of a glTF's default scene from accessor min/max and node transforms."""
    lo, hi = [1e30] * 3, [-1e30] * 3

    def walk(i, P):
        n = g["nodes"][i]
        W = mat_mul(P, mat_node(n))
        if "mesh" in n:
            for pr in g["meshes"][n["mesh"]]["primitives"]:
                a = g["accessors"][pr["attributes"]["POSITION"]]
                l, h = aabb_of_box(W, a["min"], a["max"])
                for k in range(3):
                    lo[k] = min(lo[k], l[k])
                    hi[k] = max(hi[k], h[k])
        for c in n.get("children", []):
            walk(c, W)
    for r in g["scenes"][g.get("scene", 0)]["nodes"]:
        walk(r, M)
    return lo, hi


def prop(model):
    return os.path.join(ROOT, "props", model, PROPS[model][1])


def prop_bounds(model):
    return scene_bounds(read_gltf_json(prop(model)))

# ---------------------------------------------------------------------------------------
# the world: layout constants (metres, glTF +Y up, world coordinates)

HOUSE_T = [2.0, 0.0, -2.0]      # the house's origin: floor centre, ground level
SUN_ELEV, SUN_AZIM = 35.0, 30.0  # sky_day.exr's sun: 35 deg up, 30 deg from -Z towards +X
SUN_LUX = 20000.0

# volumes (world): name -> (centre, rotation quat or None, half extents)
CLEARING = ([2.0, 4.0, -2.0], None, [20.0, 5.0, 20.0])
INTERIOR = ([2.0, 1.6, -2.0], None, [3.9, 1.6, 2.9])
PORCH = ([2.0, 1.6, 2.0], None, [2.5, 1.6, 2.0])
TRUCK_T = [14.0, 0.0, 10.0]
TRUCK_YAW = 30.0
TRUCK_LOT = ([14.0, 2.5, 10.0], q_axis((0, 1, 0), TRUCK_YAW), [5.0, 2.75, 3.5])

GROUND_BOTTOM = -2.0             # the ground slab's underside (its top is y = 0)
RUINS_T = [-9.0, 0.0, 5.0]
SPHERES_T = [-26.0, 0.0, 24.0]   # outside every volume's influence region (box + margin 2)


def sun_rotation():
    """Node rotation whose -Z (the way a directional light travels) points away from the
    sun: pitch down by the elevation about X, then yaw so the light comes from the sun's
    azimuth. Checked numerically in validate_lights()."""
    return q_mul(q_axis((0, 1, 0), 180.0 - SUN_AZIM), q_axis((1, 0, 0), -SUN_ELEV))


def sun_to_dir():
    e, a = math.radians(SUN_ELEV), math.radians(SUN_AZIM)
    return [math.cos(e) * math.sin(a), math.sin(e), -math.cos(e) * math.cos(a)]


def look_rotation(d):
    """Rotation taking -Z onto unit-ish direction d (yaw about Y, then pitch about X)."""
    x, y, z = d
    yaw = math.degrees(math.atan2(-x, -z))
    pitch = math.degrees(math.atan2(y, math.hypot(x, z)))
    return q_mul(q_axis((0, 1, 0), yaw), q_axis((1, 0, 0), pitch))


def vol_extras(center, rot, half):
    return {"translation": center, **({"rotation": q_round(rot)} if rot else {}),
            "scale": half}

# ---------------------------------------------------------------------------------------
# scene files


def forest_art():
    g = Gltf("forest wad, art layer: ground, ruins, trees, rocks, a DCC refnode and a DCC "
             "GI volume")
    ground = g.material("ground_moss", [0.28, 0.34, 0.20])
    stone = g.material("ruin_stone", [0.46, 0.44, 0.40])
    bark = g.material("bark", [0.32, 0.24, 0.20])
    leaves = g.material("leaves", [0.22, 0.38, 0.20], rough=0.8)
    rock = g.material("rock_grey", [0.38, 0.37, 0.35])
    wood = g.material("fence_wood", [0.45, 0.33, 0.22])
    gravel = g.material("gravel", [0.50, 0.48, 0.44])
    rune = g.material("rune_glow", [0.30, 0.35, 0.40], emissive=[0.3, 0.6, 1.0],
                      strength=60.0)

    root = g.node("forest")
    # a solid slab 2 m deep: the volumes' floors below y = 0 (clearing's at -1, truck_lot's at
    # -0.25) lie inside it, where samples see back faces and are filled from above
    # (pipeline/volume/validity.h), not in open sky under a thin sheet
    g.node("ground", root, g.mesh("ground", [(ground, [([-30, GROUND_BOTTOM, -30], [30, 0, 30])])],
                                  split=2.0))

    # ruins: low broken walls, a gate with a beam (the banner hangs from it), a rune stone,
    # and a bake_only proxy standing in for a collapsed section
    ruins = g.node("ruins", root, t=RUINS_T, r=q_axis((0, 1, 0), 15.0))
    g.node("wall_north", ruins, g.mesh("ruin_wall_north", [(stone, [
        ([-4.0, 0.0, -2.25], [-1.2, 1.2, -1.75]),
        ([-1.2, 0.0, -2.25], [0.6, 0.7, -1.75]),
        ([1.4, 0.0, -2.25], [4.0, 1.0, -1.75])])]))
    g.node("wall_west", ruins, g.mesh("ruin_wall_west", [(stone, [
        ([-4.0, 0.0, -1.75], [-3.5, 0.9, 1.5]),
        ([-4.0, 0.9, -1.75], [-3.5, 1.4, -0.5])])]))
    g.node("gate", ruins, g.mesh("ruin_gate", [(stone, [
        ([-1.2, 0.0, 1.8], [-0.8, 3.0, 2.2]),
        ([0.8, 0.0, 1.8], [1.2, 3.0, 2.2]),
        ([-1.4, 3.0, 1.75], [1.4, 3.3, 2.25])])]))
    g.node("rune_stone", ruins, g.mesh("rune_stone", [
        (stone, [([2.0, 0.0, 0.0], [2.6, 0.9, 0.4])]),
        (rune, [([2.1, 0.3, 0.4], [2.5, 0.7, 0.42])])]))
    g.node("rubble_proxy", ruins, g.mesh("rubble_proxy", [(stone, [
        ([0.6, 0.0, -2.25], [1.4, 0.5, -1.75])])]), kiln={"bake_only": True})

    # trees: one trunk mesh and one canopy mesh shared by every tree
    trunk = g.mesh("tree_trunk", [(bark, [([-0.2, 0.0, -0.2], [0.2, 6.0, 0.2])])])
    canopy = g.mesh("tree_canopy", [(leaves, [([-1.6, 0.0, -1.6], [1.6, 1.4, 1.6]),
                                              ([-1.1, 1.4, -1.1], [1.1, 2.4, 1.1])])])
    trees = g.node("trees", root)
    spots = [(-22, -20, 10), (-14, -24, 40), (-4, -18, 75), (10, -22, 5), (20, -16, 60),
             (25, -4, 20), (24, 20, 33), (6, 22, 80), (-8, 24, 12), (-20, 18, 55),
             (-24, 2, 70), (-16, -8, 25), (9, -12, 45), (-2, 12, 30), (26, -24, 15),
             (-27, -27, 50)]
    for i, (x, z, yaw) in enumerate(spots):
        tr = g.node("tree_%02d" % (i + 1), trees, t=[x, 0, z], r=q_axis((0, 1, 0), yaw))
        g.node("trunk", tr, trunk)
        g.node("canopy", tr, canopy, t=[0, 5.0, 0])

    # a fence around the truck lot (posts + two rails per side), in the lot's frame
    lot = g.node("truck_lot_fence", root, t=TRUCK_T, r=q_axis((0, 1, 0), TRUCK_YAW))
    post = g.mesh("fence_post", [(wood, [([-0.06, 0.0, -0.06], [0.06, 1.1, 0.06])])])
    k = 0
    for x in [-4.5 + 1.5 * i for i in range(7)]:
        for z in (-3.0, 3.0):
            k += 1
            g.node("post_%02d" % k, lot, post, t=[x, 0, z])
    for z in (-3.0,):
        k += 1
        g.node("post_%02d" % k, lot, post, t=[-4.5, 0, 0])
    g.node("rails", lot, g.mesh("fence_rails", [(wood, [
        ([-4.5, 0.45, -3.04], [4.5, 0.55, -2.96]), ([-4.5, 0.85, -3.04], [4.5, 0.95, -2.96]),
        ([-4.5, 0.45, 2.96], [4.5, 0.55, 3.04]), ([-4.5, 0.85, 2.96], [4.5, 0.95, 3.04]),
        ([-4.54, 0.45, -3.0], [-4.46, 0.55, 3.0]),
        ([-4.54, 0.85, -3.0], [-4.46, 0.95, 3.0])])]))
    g.node("gravel", lot, g.mesh("lot_gravel", [(gravel, [([-4.4, 0.0, -2.9],
                                                            [4.4, 0.02, 2.9])])]))
    # the truck_lot GI volume, authored in the DCC: the box is the node's [-1,1]^3
    c, r, h = TRUCK_LOT
    g.node("truck_lot", root, t=c, r=r, s=h,
           kiln={"gi_volume": {"priority": 1, "voxel_size": 1.0}})

    # stepping stones from the ruins to the house porch
    stones = []
    for i in range(10):
        t = i / 9.0
        x = -6.5 + t * 8.5
        z = 6.5 + t * -3.0
        w = 0.35 + 0.1 * (i % 3)
        stones.append(([x - w, 0.0, z - w * 0.8], [x + w, 0.05, z + w * 0.8]))
    g.node("path", root, g.mesh("stepping_stones", [(rock, stones)]))

    # a DCC-placed refnode: the node's transform places the rock prefab
    g.node("rock_dcc", root, t=[-4.0, 0.0, 11.0], r=q_axis((0, 1, 0), -35.0),
           kiln={"ref": "../prefabs/rock.wad.json"})

    # a plinth for the sphere chart (outside every volume)
    g.node("sphere_plinth", root, g.mesh("plinth", [(stone, [([-1.6, 0.0, -1.0],
                                                              [1.6, 0.3, 1.0])])]),
           t=SPHERES_T)
    return g


def forest_lights():
    g = Gltf("forest wad, lighting layer")
    root = g.node("forest_lights")
    g.node("sun", root, r=sun_rotation(),
           light=g.light("sun", "directional", [1.0, 0.96, 0.9], SUN_LUX))
    g.node("ruin_lamp", root, t=[-8.0, 2.6, 6.5],
           light=g.light("ruin_lamp", "point", [1.0, 0.72, 0.42], 400.0, rng=12.0))
    g.node("campfire_fx", root, t=[-6.0, 0.4, 13.0],
           light=g.light("campfire_fx", "point", [1.0, 0.55, 0.2], 300.0, rng=6.0),
           kiln={"category": "fx"})
    g.node("torch", root, t=[-12.5, 1.6, 4.0],
           light=g.light("torch", "point", [1.0, 0.6, 0.3], 120.0, rng=5.0),
           kiln={"do_not_bake": True})
    return g


H_LO, H_HI = [-4.0, -3.0], [4.0, 3.0]   # house outer walls in house-local x, z
WALL = 0.2
DOOR_X = (-0.5, 0.5)
DOOR_H = 2.1
WIN_Z, WIN_Y = (-1.0, 1.0), (1.0, 2.0)
SKY_X, SKY_Z = (1.0, 2.2), (-1.6, -0.4)
DOOR_HINGE = [-0.5, 0.15, 2.9]
DOOR_OPEN_DEG = 95.0


# the house's floor, walls and roof are tessellated as a DCC subdivides them: quads of at most
# TESS metres (4 x the default surfel spacing), so the sample world bakes meshes whose faces
# are many triangles, as artists' are
TESS = 0.4


def house_art():
    g = Gltf("house wad, art layer (house-local coordinates under node 'house')")
    floor_m = g.material("floor_planks", [0.42, 0.30, 0.20])
    plaster = g.material("plaster", [0.70, 0.66, 0.58])
    timber = g.material("timber", [0.36, 0.26, 0.20])
    roof_m = g.material("roof_slate", [0.25, 0.26, 0.29])
    door_m = g.material("door_paint", [0.22, 0.35, 0.42])
    brass = g.material("lamp_brass", [0.55, 0.45, 0.25], rough=0.4, metal=1.0)
    shade = g.material("lamp_shade", [0.75, 0.68, 0.55], emissive=[1.0, 0.78, 0.5],
                       strength=1200.0)
    lantern = g.material("porch_lantern", [0.60, 0.55, 0.45], emissive=[1.0, 0.7, 0.4],
                         strength=400.0)

    x0, z0 = H_LO
    x1, z1 = H_HI
    house = g.node("house", t=HOUSE_T)
    g.node("floor", house, g.mesh("floor", [(floor_m, [([x0, 0.0, z0], [x1, 0.15, z1])])], split=TESS))
    g.node("wall_back", house, g.mesh("wall_back", [(plaster, [
        ([x0, 0.0, z0], [x1, 3.0, z0 + WALL])])], split=TESS))
    g.node("wall_left", house, g.mesh("wall_left", [(plaster, [
        ([x0, 0.0, z0 + WALL], [x0 + WALL, 3.0, z1 - WALL])])], split=TESS))
    wz0, wz1 = WIN_Z
    wy0, wy1 = WIN_Y
    g.node("wall_right", house, g.mesh("wall_right_window", [(plaster, [
        ([x1 - WALL, 0.0, z0 + WALL], [x1, 3.0, wz0]),
        ([x1 - WALL, 0.0, wz1], [x1, 3.0, z1 - WALL]),
        ([x1 - WALL, 0.0, wz0], [x1, wy0, wz1]),
        ([x1 - WALL, wy1, wz0], [x1, 3.0, wz1])])], split=TESS))
    dx0, dx1 = DOOR_X
    g.node("wall_front", house, g.mesh("wall_front_door", [(plaster, [
        ([x0, 0.0, z1 - WALL], [dx0, 3.0, z1]),
        ([dx1, 0.0, z1 - WALL], [x1, 3.0, z1]),
        ([dx0, DOOR_H, z1 - WALL], [dx1, 3.0, z1])])], split=TESS))
    pillar = g.mesh("pillar", [(timber, [([-0.15, 0.0, -0.15], [0.15, 3.0, 0.15])])])
    g.node("pillar_left", house, pillar, t=[-2.0, 0.0, 4.2])
    g.node("pillar_right", house, pillar, t=[2.0, 0.0, 4.2])
    rx0, rx1, rz0, rz1 = x0 - 0.3, x1 + 0.3, z0 - 0.3, 4.5
    sx0, sx1 = SKY_X
    sz0, sz1 = SKY_Z
    g.node("roof", house, g.mesh("roof_skylight", [(roof_m, [
        ([rx0, 3.0, rz0], [sx0, 3.2, rz1]),
        ([sx1, 3.0, rz0], [rx1, 3.2, rz1]),
        ([sx0, 3.0, rz0], [sx1, 3.2, sz0]),
        ([sx0, 3.0, sz1], [sx1, 3.2, rz1])])], split=TESS))
    # the door: origin at the hinge so an override only has to rotate it
    g.node("door", house, g.mesh("door_panel", [(door_m, [([0.0, 0.0, -0.025],
                                                             [1.0, 1.95, 0.025])])]),
           t=DOOR_HINGE)
    lamp = g.node("lamp", house, t=[-3.3, 0.15, -2.3])
    g.node("stand", lamp, g.mesh("lamp_stand", [(brass, [
        ([-0.15, 0.0, -0.15], [0.15, 0.04, 0.15]), ([-0.025, 0.04, -0.025], [0.025, 1.45, 0.025])])]))
    g.node("shade", lamp, g.mesh("lamp_shade", [(shade, [([-0.2, 0.0, -0.2],
                                                          [0.2, 0.3, 0.2])])]), t=[0, 1.4, 0])
    g.node("porch_lantern", house, g.mesh("porch_lantern", [(lantern, [
        ([-0.1, -0.15, 0.0], [0.1, 0.15, 0.15])])]), t=[0.9, 2.2, z1])
    return g


def house_lights():
    g = Gltf("house wad, lighting layer (world coordinates)")
    root = g.node("house_lights")
    spot_pos = [2.0, 2.8, 3.0]
    aim = [0.0, -0.55, -1.0]           # down and in through the door opening
    g.node("door_spot", root, t=spot_pos, r=look_rotation(aim),
           light=g.light("door_spot", "spot", [1.0, 0.93, 0.82], 1500.0, rng=10.0,
                         inner=0.25, outer=0.55))
    g.node("interior_point", root, t=[2.0, 2.5, -2.0],
           light=g.light("interior_point", "point", [1.0, 0.82, 0.62], 250.0, rng=8.0))
    return g


def house_design():
    g = Gltf("house wad, design layer: overrides the door of house_art.gltf by node path "
             "'house/door' (open, excluded from the bake) and adds a crate")
    crate_m = g.material("crate_wood", [0.50, 0.38, 0.24])
    # 'house' repeats house_art's transform: a later layer's node replaces the transform
    house = g.node("house", t=HOUSE_T)
    g.node("door", house, t=DOOR_HINGE, r=q_axis((0, 1, 0), DOOR_OPEN_DEG),
           kiln={"exclude_from_bake": True})
    g.node("crate", house, g.mesh("crate", [(crate_m, [([-0.3, 0.0, -0.3], [0.3, 0.6, 0.3])])]),
           t=[3.0, 0.15, 2.0], r=q_axis((0, 1, 0), 20.0))
    return g


TABLE_H = 0.77
TRAY_H = 0.03


def table():
    g = Gltf("table prefab (origin on the floor under its centre)")
    oak = g.material("table_oak", [0.48, 0.34, 0.21])
    t = g.node("table")
    g.node("top", t, g.mesh("table_top", [(oak, [([-0.6, TABLE_H - 0.05, -0.4],
                                                  [0.6, TABLE_H, 0.4])])]))
    leg = g.mesh("table_leg", [(oak, [([-0.03, 0.0, -0.03], [0.03, TABLE_H - 0.05, 0.03])])])
    for i, (x, z) in enumerate([(-0.52, -0.32), (0.52, -0.32), (0.52, 0.32), (-0.52, 0.32)]):
        g.node("leg_%d" % (i + 1), t, leg, t=[x, 0.0, z])
    return g


def tray():
    g = Gltf("tray prefab (origin under its centre)")
    tin = g.material("tray_tin", [0.55, 0.55, 0.52], rough=0.5, metal=1.0)
    t = g.node("tray")
    g.node("base", t, g.mesh("tray_base", [(tin, [
        ([-0.25, 0.0, -0.18], [0.25, 0.01, 0.18]),
        ([-0.25, 0.01, -0.18], [0.25, TRAY_H, -0.17]),
        ([-0.25, 0.01, 0.17], [0.25, TRAY_H, 0.18]),
        ([-0.25, 0.01, -0.17], [-0.24, TRAY_H, 0.17]),
        ([0.24, 0.01, -0.17], [0.25, TRAY_H, 0.17])])]))
    return g


ROCK_TOP = 0.8


def rock():
    g = Gltf("rock prefab: two boulders; the manifest puts a Suzanne statue on the big one")
    m = g.material("granite", [0.40, 0.39, 0.36])
    r = g.node("rock")
    g.node("boulder", r, g.mesh("boulder", [(m, [([-0.8, -0.2, -0.6], [0.8, ROCK_TOP, 0.6])])]),
           r=q_axis((0, 1, 0), 12.0))
    g.node("pebble", r, g.mesh("pebble", [(m, [([-0.3, -0.1, -0.25], [0.3, 0.35, 0.25])])]),
           t=[1.2, 0.0, 0.5], r=q_mul(q_axis((0, 1, 0), -25.0), q_axis((1, 0, 1), 8.0)))
    return g

# ---------------------------------------------------------------------------------------
# manifests


def place_on(model, scale, x, y, z, yaw=0.0):
    """Translation/rotation/scale placing a prop with its lowest point at height y."""
    lo, hi = prop_bounds(model)
    return {"translation": [x, y - lo[1] * scale, z],
            **({"rotation": q_round(q_axis((0, 1, 0), yaw))} if yaw else {}),
            "scale": [scale, scale, scale]}


SCALES = {"CesiumMilkTruck": 1.25, "Duck": 0.13, "Suzanne": 0.5, "BoxTextured": 0.1,
          "TwoSidedPlane": 0.75, "MetalRoughSpheresNoTextures": 300.0}


def vol(name, box, **kw):
    c, r, h = box
    v = {"name": name, "translation": c}
    if r:
        v["rotation"] = q_round(r)
    v["scale"] = h
    v.update(kw)
    return v


def manifests():
    P = "../props/"
    s = SCALES
    spheres = place_on("MetalRoughSpheresNoTextures", s["MetalRoughSpheresNoTextures"],
                       SPHERES_T[0], 0.3, SPHERES_T[2], yaw=90.0)
    # centre the sphere chart on the plinth (it spans +x/+y from its origin)
    lo, hi = prop_bounds("MetalRoughSpheresNoTextures")
    sc = s["MetalRoughSpheresNoTextures"]
    cx, cz = (lo[0] + hi[0]) / 2 * sc, (lo[2] + hi[2]) / 2 * sc
    # yaw 90 maps local +x to world -z and local +z to world +x
    spheres["translation"] = [SPHERES_T[0] - cz, spheres["translation"][1], SPHERES_T[2] + cx]
    banner_q = q_mul(q_axis((0, 1, 0), 15.0), q_axis((1, 0, 0), 90.0))
    gate_world = mat_pt(mat_trs(RUINS_T, q_axis((0, 1, 0), 15.0)), [0.0, 2.1, 2.0])
    forest = {
        "name": "forest",
        "layers": ["forest_art.gltf", "forest_lights.gltf"],
        "refnodes": [
            {"name": "milk_truck", "ref": P + "CesiumMilkTruck/CesiumMilkTruck.glb",
             **place_on("CesiumMilkTruck", s["CesiumMilkTruck"], TRUCK_T[0], 0.0, TRUCK_T[2],
                        yaw=TRUCK_YAW), "category": "vehicles"},
            {"name": "rock_1", "ref": "../prefabs/rock.wad.json",
             "translation": [-8.0, 0.0, -9.0], "rotation": q_round(q_axis((0, 1, 0), 70.0))},
            {"name": "rock_2", "ref": "../prefabs/rock.wad.json",
             "translation": [13.0, 0.0, -11.0], "rotation": q_round(q_axis((0, 1, 0), -120.0)),
             "scale": [1.3, 1.3, 1.3]},
            {"name": "banner", "ref": P + "TwoSidedPlane/TwoSidedPlane.gltf",
             "translation": gate_world, "rotation": q_round(banner_q),
             "scale": [s["TwoSidedPlane"]] * 3, "two_sided": True},
            {"name": "sphere_chart", "ref": P + "MetalRoughSpheresNoTextures/"
             "MetalRoughSpheresNoTextures.gltf", **spheres, "category": "props"},
        ],
        "wads": ["../house/house.wad.json"],
        "gi_volumes": [vol("clearing", CLEARING, priority=0, voxel_size=1.0,
                           memory_budget=8388608, compression=True)],
        "bake": {"rays": 512, "surfel_spacing": 0.25, "sky": "../sky/sky_day.exr",
                 "exclude_categories": ["fx"]},
    }
    house = {
        "name": "house",
        "layers": ["house_art.gltf", "house_lights.gltf", "house_design.gltf"],
        "refnodes": [
            {"name": "table_1", "ref": "../prefabs/table.wad.json",
             "translation": [0.2, 0.15, -3.6]},
            {"name": "table_2", "ref": "../prefabs/table.wad.json",
             "translation": [4.2, 0.15, -1.2], "rotation": q_round(q_axis((0, 1, 0), 90.0))},
        ],
        "gi_volumes": [
            vol("interior", INTERIOR, priority=10, voxel_size=0.5, memory_budget=4194304,
                variable_resolution=True, compression=True,
                # its one lamp's bounce: the final gather needs more than 2 x 512 directions
                # for 3% of the path tracer (2.6% with 1536, 3.35% with the default 1024)
                bake={"final_gather_rays": 1536}),
            vol("porch", PORCH, priority=5, voxel_size=0.5, variable_resolution=False,
                bake={"rays": 256}),
        ],
        "bake": {"surfel_spacing": 0.1},
    }
    table_m = {"name": "table", "layers": ["table.gltf"],
               "refnodes": [{"name": "tray", "ref": "tray.wad.json",
                             "translation": [0.1, TABLE_H, 0.0],
                             "rotation": q_round(q_axis((0, 1, 0), -10.0))}]}
    tray_m = {"name": "tray", "layers": ["tray.gltf"],
              "refnodes": [
                  {"name": "duck", "ref": P + "Duck/Duck.glb",
                   **place_on("Duck", s["Duck"], -0.1, 0.01, 0.0, yaw=-30.0)},
                  {"name": "box", "ref": P + "BoxTextured/BoxTextured.gltf",
                   **place_on("BoxTextured", s["BoxTextured"], 0.15, 0.01, 0.02, yaw=20.0)}]}
    rock_m = {"name": "rock", "layers": ["rock.gltf"],
              "refnodes": [{"name": "statue", "ref": P + "Suzanne/Suzanne.glb",
                            **place_on("Suzanne", s["Suzanne"], 0.0, ROCK_TOP, 0.0)}]}
    return {"forest/forest.wad.json": forest, "house/house.wad.json": house,
            "prefabs/table.wad.json": table_m, "prefabs/tray.wad.json": tray_m,
            "prefabs/rock.wad.json": rock_m}


SCENES = {"forest/forest_art.gltf": forest_art, "forest/forest_lights.gltf": forest_lights,
          "house/house_art.gltf": house_art, "house/house_lights.gltf": house_lights,
          "house/house_design.gltf": house_design, "prefabs/table.gltf": table,
          "prefabs/tray.gltf": tray, "prefabs/rock.gltf": rock}

# ---------------------------------------------------------------------------------------
# validation of the scene files we wrote


class Invalid(Exception):
    pass


def need(ok, msg):
    if not ok:
        raise Invalid(msg)


COMP = {5120: ("b", 1), 5121: ("B", 1), 5122: ("h", 2), 5123: ("H", 2), 5125: ("I", 4),
        5126: ("f", 4)}
NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}


def validate_gltf(rel):
    path = os.path.join(ROOT, rel)
    g = read_gltf_json(path)
    need(g["asset"]["version"] == "2.0", "asset.version")
    used = set(g.get("extensionsUsed", []))
    seen = set(g.get("extensions", {}).keys())
    for m in g.get("materials", []):
        seen |= set(m.get("extensions", {}).keys())
        need(all(0.2 <= c <= 0.8 for c in m["pbrMetallicRoughness"]["baseColorFactor"][:3]),
             "%s: material %s albedo outside 0.2-0.8" % (rel, m["name"]))
    for n in g["nodes"]:
        seen |= set(n.get("extensions", {}).keys())
    need(seen == used, "%s: extensionsUsed %s but uses %s" % (rel, sorted(used), sorted(seen)))
    bufs = []
    for b in g.get("buffers", []):
        pre = "data:application/octet-stream;base64,"
        need(b["uri"].startswith(pre), "%s: buffer not embedded" % rel)
        data = base64.b64decode(b["uri"][len(pre):])
        need(len(data) == b["byteLength"], "%s: buffer byteLength" % rel)
        bufs.append(data)
    for i, v in enumerate(g.get("bufferViews", [])):
        need(v["byteOffset"] % 4 == 0, "%s: view %d unaligned" % (rel, i))
        need(v["byteOffset"] + v["byteLength"] <= len(bufs[v["buffer"]]),
             "%s: view %d past buffer" % (rel, i))

    def read(ai):
        a = g["accessors"][ai]
        v = g["bufferViews"][a["bufferView"]]
        fmt, size = COMP[a["componentType"]]
        n = a["count"] * NCOMP[a["type"]]
        off = v["byteOffset"] + a.get("byteOffset", 0)
        need(a.get("byteOffset", 0) + n * size <= v["byteLength"], "%s: accessor %d past "
             "its view" % (rel, ai))
        vals = struct.unpack_from("<%d%s" % (n, fmt), bufs[v["buffer"]], off)
        k = NCOMP[a["type"]]
        return [vals[i:i + k] for i in range(0, n, k)] if k > 1 else list(vals)

    tris = 0
    for m in g.get("meshes", []):
        for p in m["primitives"]:
            need(p.get("mode", 4) == 4, "%s: %s not triangles" % (rel, m["name"]))
            pa = g["accessors"][p["attributes"]["POSITION"]]
            need("min" in pa and "max" in pa, "%s: %s POSITION min/max" % (rel, m["name"]))
            pos = read(p["attributes"]["POSITION"])
            nrm = read(p["attributes"]["NORMAL"])
            need(len(nrm) == len(pos), "%s: normal count" % rel)
            for k in range(3):
                need(f32(pa["min"][k]) == min(q[k] for q in pos) and
                     f32(pa["max"][k]) == max(q[k] for q in pos),
                     "%s: %s POSITION min/max do not match the data" % (rel, m["name"]))
            idx = read(p["indices"])
            need(len(idx) % 3 == 0 and all(0 <= i < len(pos) for i in idx),
                 "%s: %s indices out of range" % (rel, m["name"]))
            for t in range(0, len(idx), 3):
                a, b, c = (pos[idx[t + j]] for j in range(3))
                e1 = [b[j] - a[j] for j in range(3)]
                e2 = [c[j] - a[j] for j in range(3)]
                cr = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                      e1[0] * e2[1] - e1[1] * e2[0]]
                for j in range(3):
                    nv = nrm[idx[t + j]]
                    need(abs(sum(x * x for x in nv) - 1) < 1e-5, "%s: normal not unit" % rel)
                    need(sum(cr[q] * nv[q] for q in range(3)) > 0,
                         "%s: %s triangle %d winds against its normal" % (rel, m["name"], t // 3))
            tris += len(idx) // 3
    # every triangle of a box faces away from its box: checked per box at generation
    # (box_faces) and here via winding == normal; normals of box faces point outwards by
    # construction, see check_box_faces().
    return {"nodes": len(g["nodes"]), "meshes": len(g.get("meshes", [])),
            "materials": len(g.get("materials", [])),
            "lights": len(g.get("extensions", {}).get("KHR_lights_punctual", {})
                          .get("lights", [])),
            "triangles": tris, "bytes": os.path.getsize(path)}


def check_box_faces():
    lo, hi = [-1.0, -2.0, -3.0], [2.0, 1.0, 0.5]
    pos, nrm, idx = box_faces(lo, hi)
    c = [(lo[k] + hi[k]) / 2 for k in range(3)]
    for t in range(0, len(idx), 3):
        a, b, d = (pos[idx[t + j]] for j in range(3))
        e1 = [b[j] - a[j] for j in range(3)]
        e2 = [d[j] - a[j] for j in range(3)]
        cr = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
              e1[0] * e2[1] - e1[1] * e2[0]]
        out = [sum(pos[idx[t + j]][k] for j in range(3)) / 3 - c[k] for k in range(3)]
        need(sum(cr[k] * out[k] for k in range(3)) > 0, "box_faces: inward triangle")
        need(sum(cr[k] * nrm[idx[t]][k] for k in range(3)) > 0, "box_faces: normal")


def validate_lights():
    M = mat_trs(None, sun_rotation())
    d = mat_dir(M, [0, 0, -1])
    to_sun = sun_to_dir()
    need(sum(d[k] * -to_sun[k] for k in range(3)) > 0.9999, "sun rotation")
    aim = [0.0, -0.55, -1.0]
    n = math.sqrt(sum(x * x for x in aim))
    d = mat_dir(mat_trs(None, look_rotation(aim)), [0, 0, -1])
    need(sum(d[k] * aim[k] / n for k in range(3)) > 0.9999, "look_rotation")

# ---------------------------------------------------------------------------------------
# an independent walk of the world, mirroring what kiln's flattener does


class World:
    def __init__(self):
        self.files = {}          # rel path -> "manifest" | "scene" | "sky"
        self.layer_edges = 0
        self.wads = []           # (name, parent)
        self.meshes = {}         # (file, mesh index) -> triangles
        self.instances = []      # (file, mesh, world matrix, flags, owner chain)
        self.lights = []         # dicts
        self.volumes = []        # dicts
        self.refnode_defs = set()  # (file, refnode name / node path)
        self.refnode_instances = 0
        self.manifests = {}
        self.gltf = {}
        self.tris = 0

    def rel(self, path):
        return os.path.relpath(path, ROOT).replace(os.sep, "/")

    def manifest(self, path):
        r = self.rel(path)
        if r not in self.manifests:
            with open(path, encoding="utf-8") as f:
                self.manifests[r] = json.load(f)
            self.files[r] = "manifest"
            m = self.manifests[r]
            self.layer_edges += len(m["layers"])
            sky = m.get("bake", {}).get("sky")
            if sky:
                self.files[self.rel(os.path.join(os.path.dirname(path), sky))] = "sky"
        return self.manifests[r]

    def scene(self, path):
        r = self.rel(path)
        if r not in self.gltf:
            self.gltf[r] = read_gltf_json(path)
            self.files[r] = "scene"
        return self.gltf[r]

    @staticmethod
    def xf(o):
        if "matrix" in o:
            m = o["matrix"]
            return [[m[c * 4 + r] for c in range(4)] for r in range(4)]
        return mat_trs(o.get("translation"), o.get("rotation"), o.get("scale"))

    @staticmethod
    def flags_over(inner, outer):
        f = dict(inner)
        f.update(outer)
        return f

    @staticmethod
    def kflags(k):
        return {x: k[x] for x in ("exclude_from_bake", "two_sided", "bake_only", "do_not_bake")
                if x in k}

    def overlay(self, scene_paths):
        """Layers overlaid by node path -> ordered list of node records."""
        on, by = [], {}
        for sp in scene_paths:
            g = self.scene(sp)
            names = {}

            def walk(i, parent_path, parent_rec):
                n = g["nodes"][i]
                nm = n.get("name") or "node%d" % i
                sib = names.setdefault(parent_path, {})
                if nm in sib:
                    k = 2
                    while "%s#%d" % (nm, k) in sib:
                        k += 1
                    nm = "%s#%d" % (nm, k)
                sib[nm] = True
                path = nm if parent_path is None else parent_path + "/" + nm
                k = n.get("extras", {}).get("kiln", {})
                if path in by:
                    o = by[path]
                    o["local"] = mat_node(n)
                    o["flags"] = self.flags_over(o["flags"], self.kflags(k))
                else:
                    o = {"path": path, "parent": parent_rec, "local": mat_node(n), "mesh": None,
                         "light": None, "ref": None, "vol": None, "category": None,
                         "flags": self.kflags(k)}
                    by[path] = o
                    on.append(o)
                if "mesh" in n:
                    o["mesh"] = (self.rel(sp), n["mesh"])
                lt = n.get("extensions", {}).get("KHR_lights_punctual")
                if lt:
                    o["light"] = g["extensions"]["KHR_lights_punctual"]["lights"][lt["light"]]
                if "ref" in k:
                    o["ref"] = os.path.normpath(os.path.join(os.path.dirname(sp), k["ref"]))
                    o["ref_def"] = (self.rel(sp), path)
                if "gi_volume" in k:
                    o["vol"] = k["gi_volume"]
                if "category" in k:
                    o["category"] = k["category"]
                for c in n.get("children", []):
                    walk(c, path, o)
            for r in g["scenes"][g.get("scene", 0)]["nodes"]:
                walk(r, None, None)
        return on

    def mesh_tris(self, file, mi):
        g = self.gltf[file]
        t = 0
        for p in g["meshes"][mi]["primitives"]:
            need(p.get("mode", 4) == 4, "%s: non-triangle primitive" % file)
            if "indices" in p:
                t += g["accessors"][p["indices"]]["count"] // 3
            else:
                t += g["accessors"][p["attributes"]["POSITION"]]["count"] // 3
        return t

    def expand_nodes(self, nodes, M, flags, wad, prefix, depth):
        W = {}
        for o in nodes:
            P = W[id(o["parent"])] if o["parent"] is not None else M
            Wo = mat_mul(P, o["local"])
            W[id(o)] = Wo
            pf = o["parent"]["_flags"] if o["parent"] is not None else {}
            o["_flags"] = self.flags_over(self.flags_over(o["flags"], pf), flags)
            cat = o["category"]
            q = o["parent"]
            while cat is None and q is not None:
                cat, q = q["category"], q["parent"]
            if o["mesh"]:
                key = o["mesh"]
                if key not in self.meshes:
                    self.meshes[key] = self.mesh_tris(*key)
                self.instances.append({"mesh": key, "xf": Wo, "flags": o["_flags"], "wad": wad,
                                       "name": prefix + o["path"]})
            if o["light"] is not None:
                self.lights.append({"light": o["light"], "xf": Wo, "flags": o["_flags"],
                                    "category": cat, "wad": wad, "name": prefix + o["path"]})
            if o["vol"] is not None:
                v = dict(o["vol"])
                self.volumes.append({"name": prefix + v.get("name", o["path"].split("/")[-1]),
                                     "def": v, "xf": Wo, "wad": wad, "from": "glTF extras"})
            if o["ref"]:
                self.refnode_defs.add(o["ref_def"])
                self.ref(o["ref"], Wo, o["_flags"], wad, prefix + o["path"] + "/", depth + 1)

    def ref(self, path, M, flags, wad, prefix, depth):
        need(depth < 16, "refnode nesting too deep (cycle?) at " + path)
        self.refnode_instances += 1
        self.depth = max(getattr(self, "depth", 0), depth)
        if path.endswith(".wad.json"):
            self.expand_manifest(path, M, flags, wad, prefix, depth)
        else:
            self.expand_nodes(self.overlay([path]), M, flags, wad, prefix, depth)

    def expand_manifest(self, path, M, flags, wad, prefix, depth):
        m = self.manifest(path)
        d = os.path.dirname(path)
        self.expand_nodes(self.overlay([os.path.join(d, l) for l in m["layers"]]), M, flags,
                          wad, prefix, depth)
        for r in m.get("refnodes", []):
            self.refnode_defs.add((self.rel(path), r["name"]))
            rf = self.flags_over(self.kflags(r), flags)
            self.ref(os.path.normpath(os.path.join(d, r["ref"])), mat_mul(M, self.xf(r)), rf,
                     wad, prefix + r["name"] + "/", depth + 1)
        for v in m.get("gi_volumes", []):
            self.volumes.append({"name": prefix + v["name"], "def": v,
                                 "xf": mat_mul(M, self.xf(v)), "wad": wad, "from": "manifest"})

    def wad(self, path, parent=-1):
        m = self.manifest(path)
        self.wads.append((m["name"], parent))
        idx = len(self.wads) - 1
        self.expand_manifest(path, IDENT, {}, idx, "", 0)
        for w in m.get("wads", []):
            self.wad(os.path.normpath(os.path.join(os.path.dirname(path), w)), idx)


def mesh_world_aabb(world, inst):
    g = world.gltf[inst["mesh"][0]]
    lo, hi = [1e30] * 3, [-1e30] * 3
    for p in g["meshes"][inst["mesh"][1]]["primitives"]:
        a = g["accessors"][p["attributes"]["POSITION"]]
        l, h = aabb_of_box(inst["xf"], a["min"], a["max"])
        for k in range(3):
            lo[k], hi[k] = min(lo[k], l[k]), max(hi[k], h[k])
    return lo, hi


def obb(v):
    """World OBB of a volume: centre, 3 unit axes, half extents."""
    M = v["xf"]
    c = [M[i][3] for i in range(3)]
    axes, half = [], []
    for j in range(3):
        col = [M[i][j] for i in range(3)]
        n = math.sqrt(sum(x * x for x in col))
        axes.append([x / n for x in col])
        half.append(n)
    return c, axes, half


def obb_aabb(v, grow=0.0):
    c, ax, h = obb(v)
    e = [sum(abs(ax[j][i]) * (h[j] + grow) for j in range(3)) for i in range(3)]
    return [c[i] - e[i] for i in range(3)], [c[i] + e[i] for i in range(3)]


def obb_overlap(a, b):
    """Separating-axis test of two OBBs (15 axes)."""
    ca, aa, ha = obb(a)
    cb, ab, hb = obb(b)
    d = [cb[i] - ca[i] for i in range(3)]
    cand = aa + ab
    for x in aa:
        for y in ab:
            cr = [x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2], x[0] * y[1] - x[1] * y[0]]
            if sum(q * q for q in cr) > 1e-12:
                cand.append(cr)
    for L in cand:
        ra = sum(ha[j] * abs(sum(aa[j][i] * L[i] for i in range(3))) for j in range(3))
        rb = sum(hb[j] * abs(sum(ab[j][i] * L[i] for i in range(3))) for j in range(3))
        if abs(sum(d[i] * L[i] for i in range(3))) > ra + rb + 1e-9:
            return False
    return True


def point_in_obb(v, p, grow=0.0):
    c, ax, h = obb(v)
    return all(abs(sum((p[i] - c[i]) * ax[j][i] for i in range(3))) <= h[j] + grow + 1e-9
               for j in range(3))


def dist_point_obb(v, p):
    c, ax, h = obb(v)
    s = 0.0
    for j in range(3):
        t = abs(sum((p[i] - c[i]) * ax[j][i] for i in range(3)))
        s += max(0.0, t - h[j]) ** 2
    return math.sqrt(s)


def aabb_overlap(a, b):
    return all(a[0][k] <= b[1][k] and b[0][k] <= a[1][k] for k in range(3))


def world_report(world):
    """Checks of the layout and the expected counts; returns (counts, notes)."""
    wads = {i: n for i, (n, _) in enumerate(world.wads)}
    vols = {v["name"]: v for v in world.volumes}
    need(set(vols) == {"clearing", "truck_lot", "interior", "porch"}, "volumes %s" % sorted(vols))
    need(obb_overlap(vols["interior"], vols["porch"]), "interior and porch must overlap")
    for n in ("interior", "porch", "truck_lot"):
        need(obb_overlap(vols[n], vols["clearing"]), "%s must overlap clearing" % n)
    need(not obb_overlap(vols["truck_lot"], vols["interior"]) and
         not obb_overlap(vols["truck_lot"], vols["porch"]), "truck_lot away from the house")
    # every house instance inside the clearing; everything on the ground slab
    margin = 2.0
    for inst in world.instances:
        lo, hi = mesh_world_aabb(world, inst)
        need(lo[0] >= -30.01 and hi[0] <= 30.01 and lo[2] >= -30.01 and hi[2] <= 30.01 and
             lo[1] >= GROUND_BOTTOM - 0.01 and hi[1] <= 10.0, "%s outside the world: %s %s" %
             (inst["name"], lo, hi))
        if wads[inst["wad"]] == "house":
            for p in (lo, hi):
                need(point_in_obb(vols["clearing"], p), "%s not inside clearing" % inst["name"])
        if inst["name"].startswith("sphere_chart/"):
            for v in world.volumes:
                need(not aabb_overlap((lo, hi), obb_aabb(v, margin)),
                     "sphere chart must stay outside %s's influence region" % v["name"])
    # table tops inside the interior volume
    for inst in world.instances:
        if inst["name"].startswith("table_") or "/duck/" in inst["name"]:
            lo, hi = mesh_world_aabb(world, inst)
            need(point_in_obb(vols["interior"], lo) and point_in_obb(vols["interior"], hi),
                 "%s outside interior" % inst["name"])

    kinds = {}
    for l in world.lights:
        kinds[l["light"]["type"]] = kinds.get(l["light"]["type"], 0) + 1
    # lights whose light can reach a volume's influence region (box grown by the margin)
    reach = {}
    for v in world.volumes:
        rs = []
        for l in world.lights:
            if l["flags"].get("do_not_bake"):
                continue
            cats = [] if l["category"] is None else [l["category"]]
            ex = world.manifests[[f for f, m in world.manifests.items()
                                  if m["name"] == wads[v["wad"]]][0]].get("bake", {}) \
                .get("exclude_categories", [])
            if any(c in ex for c in cats):
                continue
            if l["light"]["type"] != "directional":
                p = [l["xf"][i][3] for i in range(3)]
                rng = l["light"].get("range", float("inf"))
                # kiln's rule (kp_light_reaches): the distance to the world AABB of the box
                # grown by the margin, not to the rotated box itself
                lo, hi = obb_aabb(v, margin)
                d = math.sqrt(sum(max(lo[k] - p[k], 0.0, p[k] - hi[k]) ** 2 for k in range(3)))
                if d > rng:
                    continue
            rs.append(l["name"])
        reach[v["name"]] = rs
    flags = {}
    for inst in world.instances:
        for k, b in inst["flags"].items():
            if b:
                flags[k] = flags.get(k, 0) + 1
    counts = {
        "wads": len(world.wads),
        "manifests": sum(1 for k in world.files.values() if k == "manifest"),
        "layers": world.layer_edges,
        "scene files": sum(1 for k in world.files.values() if k == "scene"),
        "unique meshes": len(world.meshes),
        "instances": len(world.instances),
        "triangles": sum(world.meshes[i["mesh"]] for i in world.instances),
        "lights": len(world.lights),
        "volumes": len(world.volumes),
        # kiln warns once per object it ignores: animations, cameras, skins of the props
        "warnings": sum(len(g.get(k, [])) for g in world.gltf.values()
                        for k in ("animations", "cameras", "skins")),
    }
    extra = {
        "refnodes authored": len(world.refnode_defs),
        "refnode instances": world.refnode_instances,
        "deepest refnode nesting": world.depth,
        "lights by kind": kinds,
        "instances by flag": flags,
        "triangles, sample-world architecture only": sum(
            world.meshes[i["mesh"]] for i in world.instances
            if not i["mesh"][0].startswith("props/")),
        "lights reaching each volume": reach,
    }
    return counts, extra


def fmt_vol(v):
    c, ax, h = obb(v)
    lo, hi = obb_aabb(v)
    d = v["def"]
    return ("%-10s wad %-6s priority %3s voxel %-4s centre (%s) half (%s) aabb [%s]..[%s] %s" %
            (v["name"], v["wad_name"], d.get("priority", 0), d.get("voxel_size"),
             ", ".join("%g" % rnd(x) for x in c), ", ".join("%g" % rnd(x) for x in h),
             ", ".join("%g" % round(x, 2) for x in lo), ", ".join("%g" % round(x, 2) for x in hi),
             "(" + v["from"] + ")"))


MD_BEGIN = "<!-- begin counts: generated by scripts/gen_sample_world.py, do not edit -->"
MD_END = "<!-- end counts -->"


def counts_markdown(world, counts, extra):
    rows = [("wads (top-level + stacked)", "%d (%s)" % (counts["wads"], ", ".join(
        n for n, _ in world.wads)))]
    for k in ("manifests", "layers", "scene files", "unique meshes", "instances", "triangles",
              "lights", "volumes", "warnings"):
        rows.append((k, str(counts[k])))
    rows.append(("refnodes authored (manifest entries + glTF extras)",
                 str(extra["refnodes authored"])))
    rows.append(("refnode instances (after nesting)", str(extra["refnode instances"])))
    rows.append(("deepest refnode nesting", str(extra["deepest refnode nesting"])))
    rows.append(("lights by kind", ", ".join("%s %d" % kv for kv in
                                             sorted(extra["lights by kind"].items()))))
    rows.append(("instances by flag", ", ".join("%s %d" % kv for kv in
                                                sorted(extra["instances by flag"].items()))))
    rows.append(("triangles of the generated architecture (no props)",
                 str(extra["triangles, sample-world architecture only"])))
    out = [MD_BEGIN, "", "| what (`kiln check manifests/forest/forest.wad.json`) | expected |",
           "|---|---|"]
    out += ["| %s | %s |" % r for r in rows]
    out += ["", "Volumes (world space; box = translation + rotation applied to [-1,1]^3 scaled "
            "by the half extents):", "",
            "| volume | wad | authored in | priority | voxel (m) | centre | half extents | "
            "lights reaching it (the box's world AABB + 2 m margin, by range) |", "|---|---|---|---|---|---|---|---|"]
    for v in world.volumes:
        c, ax, h = obb(v)
        yaw = math.degrees(math.atan2(-ax[0][2], ax[0][0]))
        rot = " (rotated %g deg about Y)" % rnd(yaw) if abs(yaw) > 1e-6 else ""
        out.append("| %s | %s | %s | %s | %g | (%s) | (%s)%s | %s |" % (
            v["name"], v["wad_name"], v["from"], v["def"].get("priority", 0),
            v["def"].get("voxel_size"), ", ".join("%g" % rnd(q) for q in c),
            ", ".join("%g" % rnd(q) for q in h), rot,
            ", ".join(extra["lights reaching each volume"][v["name"]])))
    out += ["", MD_END]
    return "\n".join(out)


def update_world_md(world, counts, extra, check_only):
    path = os.path.join(ROOT, "WORLD.md")
    if not os.path.exists(path):
        return
    with open(path, encoding="utf-8") as f:
        text = f.read()
    if MD_BEGIN not in text or MD_END not in text:
        return
    a = text.index(MD_BEGIN)
    b = text.index(MD_END) + len(MD_END)
    new = text[:a] + counts_markdown(world, counts, extra) + text[b:]
    if check_only:
        need(new == text, "manifests/WORLD.md counts are stale (run without --check)")
    elif new != text:
        with open(path, "w", encoding="utf-8", newline="\n") as f:
            f.write(new)


def main(argv):
    check_only = "--check" in argv
    if "--copy-props" in argv:
        copy_props(argv[argv.index("--copy-props") + 1])
    for model in sorted(PROPS):
        need(os.path.exists(prop(model)) and
             os.path.exists(os.path.join(ROOT, "props", model, "README.md")),
             "missing prop %s (run with --copy-props <glTF-Sample-Models dir>)" % model)
    check_box_faces()
    validate_lights()
    if not check_only:
        write(os.path.join("kiln.project"), "")
        for rel, fn in sorted(SCENES.items()):
            write_json(rel, fn().to_json())
        for rel, m in sorted(manifests().items()):
            write_json(rel, m)
    print("scene files (generated):")
    total = 0
    for rel in sorted(SCENES):
        s = validate_gltf(rel)
        total += s["triangles"]
        print("  %-28s %3d nodes %3d meshes %2d materials %d lights %5d triangles %7d bytes"
              % (rel, s["nodes"], s["meshes"], s["materials"], s["lights"], s["triangles"],
                 s["bytes"]))
    print("props (copied; size as placed):")
    for name, model in (("milk_truck", "CesiumMilkTruck"), ("duck", "Duck"),
                        ("statue", "Suzanne"), ("box", "BoxTextured"),
                        ("banner", "TwoSidedPlane"), ("sphere_chart",
                                                      "MetalRoughSpheresNoTextures")):
        lo, hi = prop_bounds(model)
        sc = SCALES[model]
        print("  %-28s scale %-6g -> %s m" % (model, sc, " x ".join(
            "%.2f" % ((hi[k] - lo[k]) * sc) for k in range(3))))
    world = World()
    world.wad(os.path.join(ROOT, "forest", "forest.wad.json"))
    for v in world.volumes:
        v["wad_name"] = world.wads[v["wad"]][0]
    counts, extra = world_report(world)
    print("volumes (world):")
    for v in world.volumes:
        print("  " + fmt_vol(v))
    print("expected `kiln check manifests/forest/forest.wad.json`:")
    print("  wads: %d (%s)" % (counts["wads"], ", ".join(n for n, _ in world.wads)))
    for k in ("manifests", "layers", "scene files", "unique meshes", "instances", "triangles",
              "lights", "volumes", "warnings"):
        print("  %s: %d" % (k, counts[k]))
    door = [i for i in world.instances if i["name"] == "house/door"]
    need(len(door) == 1 and door[0]["flags"].get("exclude_from_bake"), "door override")
    x = door[0]["xf"]
    print("  house/door (after the design layer): at (%s), -Z along (%s), exclude_from_bake" % (
        ", ".join("%g" % rnd(x[i][3]) for i in range(3)),
        ", ".join("%.3f" % rnd(-x[i][2]) for i in range(3))))
    print("more:")
    for k, v in extra.items():
        print("  %s: %s" % (k, json.dumps(v, sort_keys=True)))
    print("files: %s" % json.dumps(sorted(world.files.items())))
    update_world_md(world, counts, extra, check_only)
    if not check_only:
        print("wrote %d files under %s" % (len(WRITTEN), ROOT))
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1:]))
    except Invalid as e:
        print("gen_sample_world: invalid: %s" % e, file=sys.stderr)
        sys.exit(1)
