# room.py - a small closed room as an artist would block it out in Blender, exported with
# Blender's own glTF exporter for kiln's tests (tests/data/blender/room.gltf + room.bin).
#
#   blender -b --factory-startup --python scripts/blender/room.py -- OUTDIR
#
# Blender's axes (Z up, metres). The exporter (+Y Up) writes (x, y, z) as glTF (x, z, -y).
# Every number tests/test_blender.c checks is a constant below.
#
#   walls      one mesh: the box ROOM_LO..ROOM_HI, each face cut into (WALL_CUTS+1)^2 quads,
#              its 12 edges bevelled WALL_BEVEL m (one segment), normals flipped to point INTO
#              the room, material single-sided (backface culling on: doubleSided false)
#   ball       UV sphere, SPHERE_SEGMENTS x SPHERE_RINGS, on the floor; its material keeps
#              Blender's default (backface culling off), so it exports doubleSided: true
#   pillar     cylinder, CYL_VERTICES sides, triangle-fan caps
#   panel      a plane under the ceiling facing down, emission colour PANEL_EMISSION at
#              strength PANEL_STRENGTH (Principled BSDF), single-sided
#   lamp       a point light of LAMP_WATTS (Blender W), colour LAMP_COLOR
#   room_gi    an Empty (Cube display, size 1: the [-1, 1]^3 cube) at GI_LOCATION with scale
#              GI_SCALE and the custom property kiln = {"gi_volume": {"voxel_size": GI_VOXEL}}
#   crate_ref  an Empty at CRATE_LOCATION, rotated CRATE_ROT_Z degrees about Z, uniform scale
#              CRATE_SCALE, with kiln = {"ref": "crate.gltf"}: a refnode placing crate.py's crate
import math
import os
import sys

import bmesh
import bpy

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402

ROOM_LO = (-3.0, -2.5, 0.0)
ROOM_HI = (3.0, 2.5, 3.0)
WALL_CUTS = 3          # 4 x 4 quads a face
WALL_BEVEL = 0.05
SPHERE_SEGMENTS, SPHERE_RINGS, SPHERE_RADIUS = 16, 8, 0.6
SPHERE_LOCATION = (1.4, 0.8, 0.6)
CYL_VERTICES, CYL_RADIUS, CYL_DEPTH = 12, 0.4, 1.2
CYL_LOCATION = (-1.2, -1.0, 0.6)
PANEL_SIZE = (1.2, 0.6)             # metres, x by y
PANEL_LOCATION = (0.0, 0.0, 2.95)
PANEL_EMISSION = (1.0, 0.9, 0.7)    # brightest channel 1: the exporter's emissiveStrength
PANEL_STRENGTH = 5.0                # is max(colour * strength) = PANEL_STRENGTH
LAMP_WATTS = 100.0
LAMP_COLOR = (1.0, 0.9, 0.8)
LAMP_LOCATION = (0.5, 0.8, 2.2)
GI_LOCATION = (0.25, -0.4, 1.5)
GI_SCALE = (2.6, 2.0, 1.4)
GI_VOXEL = 0.5
CRATE_LOCATION = (-1.6, 1.2, 0.4)
CRATE_ROT_Z = 30.0
CRATE_SCALE = 0.4

out = common.out_dir()
common.empty_scene()
scene = bpy.context.scene

# walls: normals inward, single-sided
bm = common.bevelled_box(ROOM_LO, ROOM_HI, WALL_CUTS, WALL_BEVEL)
bmesh.ops.reverse_faces(bm, faces=bm.faces[:])
walls = common.mesh_object("walls", bm, common.material("plaster", (0.7, 0.7, 0.7)))

# ball: UV sphere, default (double-sided) material
bpy.ops.mesh.primitive_uv_sphere_add(segments=SPHERE_SEGMENTS, ring_count=SPHERE_RINGS,
                                     radius=SPHERE_RADIUS, location=SPHERE_LOCATION)
ball = bpy.context.active_object
ball.name = ball.data.name = "ball"
ball.data.materials.append(common.material("red_paint", (0.8, 0.1, 0.1),
                                           backface_culling=False))

bpy.ops.mesh.primitive_cylinder_add(vertices=CYL_VERTICES, radius=CYL_RADIUS, depth=CYL_DEPTH,
                                    end_fill_type='TRIFAN', location=CYL_LOCATION)
pillar = bpy.context.active_object
pillar.name = pillar.data.name = "pillar"
pillar.data.materials.append(common.material("blue_paint", (0.1, 0.2, 0.7)))

# panel: a 2 m plane scaled to PANEL_SIZE, turned over (180 degrees about X) to face down
bpy.ops.mesh.primitive_plane_add(size=2.0, location=PANEL_LOCATION,
                                 rotation=(math.pi, 0.0, 0.0))
panel = bpy.context.active_object
panel.name = panel.data.name = "panel"
panel.scale = (PANEL_SIZE[0] / 2, PANEL_SIZE[1] / 2, 1.0)
panel.data.materials.append(common.material("panel_light", (0.0, 0.0, 0.0),
                                            emission=PANEL_EMISSION, strength=PANEL_STRENGTH))

lamp_data = bpy.data.lights.new("lamp", 'POINT')
lamp_data.energy = LAMP_WATTS
lamp_data.color = LAMP_COLOR
lamp_data.shadow_soft_size = 0.05
lamp = bpy.data.objects.new("lamp", lamp_data)
lamp.location = LAMP_LOCATION
scene.collection.objects.link(lamp)

# the GI volume: a Cube Empty of display size 1 spans [-1, 1]^3, kiln's volume cube
gi = common.gi_volume_empty("room_gi", GI_LOCATION, GI_SCALE, GI_VOXEL)

# the refnode: an Empty placing the crate prefab (crate.gltf, next to room.gltf)
ref = bpy.data.objects.new("crate_ref", None)
ref.empty_display_type = 'CUBE'
ref.empty_display_size = 1.0
ref.location = CRATE_LOCATION
ref.rotation_euler = (0.0, 0.0, math.radians(CRATE_ROT_Z))
ref.scale = (CRATE_SCALE,) * 3
ref["kiln"] = {"ref": "crate.gltf"}
scene.collection.objects.link(ref)

for ob in (walls, ball, pillar, panel):
    print("kiln-fixture: %s triangles %d" % (ob.name, common.triangles(ob)))
common.export(os.path.join(out, "room.gltf"))
