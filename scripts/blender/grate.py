# grate.py - cut-out material as an artist makes it in Blender: a grate plane whose image
# texture's alpha cuts the holes (Material > Settings > Blend Mode: Alpha Clip), above a floor,
# under a sun, exported with Blender's own glTF exporter for kiln's tests
# (tests/data/blender/grate.gltf + grate.bin + grate.png).
#
#   blender -b --factory-startup --python scripts/blender/grate.py -- OUTDIR
#
# Blender's axes (Z up, metres). The exporter (+Y Up) writes (x, y, z) as glTF (x, z, -y).
# Every number tests/test_blender.c checks is a constant below.
#
#   grate      a GRATE_SIZE square plane at height GRATE_Z, turned GRATE_ROT_Z degrees about Z,
#              its UVs tiling the texture every GRATE_TILE m; material grate_metal: Principled
#              BSDF whose Base Color and Alpha come from the image grate.png (TEX x TEX pixels,
#              opaque but for a HOLE x HOLE pixel hole in every CELL x CELL block), Blend Mode
#              Alpha Clip at Clip Threshold GRATE_CLIP (exported: alphaMode MASK, alphaCutoff),
#              backface culling off (doubleSided: true, as most foliage)
#   floor      a FLOOR_SIZE square plane at z = 0, colour FLOOR_COLOR, single-sided
#   sun        a Sun light of SUN_STRENGTH (W/m^2 in Blender: lux = W/m^2 x 683) pointing down
#   grate_gi   an Empty (Cube display) at GI_LOCATION, scale GI_SCALE, kiln = {"gi_volume": ...}
import math
import os
import sys

import bmesh
import bpy

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402

TEX, CELL, HOLE = 32, 8, 5
GRATE_SIZE, GRATE_Z, GRATE_ROT_Z, GRATE_TILE, GRATE_CLIP = 6.0, 1.0, 17.0, 0.23, 0.4
FLOOR_SIZE, FLOOR_COLOR = 4.0, (0.5, 0.5, 0.5)
SUN_STRENGTH = 2.0
GI_LOCATION, GI_SCALE, GI_VOXEL = (0.0, 0.0, 0.5), (1.5, 1.5, 0.45), 0.5

out = common.out_dir()
common.empty_scene()
for block in list(bpy.data.images):
    bpy.data.images.remove(block)

# the texture: white, a HOLE x HOLE transparent hole in each CELL x CELL block
img = bpy.data.images.new("grate", width=TEX, height=TEX, alpha=True)
px = []
for y in range(TEX):
    for x in range(TEX):
        hole = x % CELL < HOLE and y % CELL < HOLE
        px += [0.8, 0.8, 0.8, 0.0 if hole else 1.0]
img.pixels = px
img.filepath_raw = os.path.join(out, "grate.png")
img.file_format = 'PNG'
img.save()

mat = bpy.data.materials.new("grate_metal")
mat.use_nodes = True
nodes, links = mat.node_tree.nodes, mat.node_tree.links
bsdf = nodes["Principled BSDF"]
bsdf.inputs["Roughness"].default_value = 1.0
tex = nodes.new("ShaderNodeTexImage")
tex.image = img
tex.interpolation = 'Linear'
links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
links.new(tex.outputs["Alpha"], bsdf.inputs["Alpha"])
mat.blend_method = 'CLIP'
mat.alpha_threshold = GRATE_CLIP
mat.use_backface_culling = False

bm = bmesh.new()
bmesh.ops.create_grid(bm, x_segments=1, y_segments=1, size=GRATE_SIZE / 2)
uv = bm.loops.layers.uv.new("UVMap")
for f in bm.faces:
    for loop in f.loops:
        loop[uv].uv = (loop.vert.co.x / GRATE_TILE, loop.vert.co.y / GRATE_TILE)
grate = common.mesh_object("grate", bm, mat)
grate.location = (0.0, 0.0, GRATE_Z)
grate.rotation_euler = (0.0, 0.0, math.radians(GRATE_ROT_Z))

floor_mat = common.material("floor", FLOOR_COLOR)
bm = bmesh.new()
bmesh.ops.create_grid(bm, x_segments=1, y_segments=1, size=FLOOR_SIZE / 2)
bm.loops.layers.uv.new("UVMap")
common.mesh_object("floor", bm, floor_mat)

sun_data = bpy.data.lights.new("sun", 'SUN')
sun_data.energy = SUN_STRENGTH
sun = bpy.data.objects.new("sun", sun_data)
sun.location = (0.0, 0.0, 5.0)  # a Sun points along its -Z: straight down
bpy.context.scene.collection.objects.link(sun)

gi = bpy.data.objects.new("grate_gi", None)
gi.empty_display_type, gi.empty_display_size = 'CUBE', 1.0
gi.location, gi.scale = GI_LOCATION, GI_SCALE
gi["kiln"] = {"gi_volume": {"voxel_size": GI_VOXEL}}
bpy.context.scene.collection.objects.link(gi)

print("kiln-fixture: grate triangles", common.triangles(grate))
common.export(os.path.join(out, "grate.gltf"), textures=True)
