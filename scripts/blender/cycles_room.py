# cycles_room.py - a room lit by the sun through a window, exported with Blender's own glTF
# exporter (kiln's fixture) and rendered by Blender's Cycles from the camera exported with it:
# the independent picture tests/test_render.c compares kiln render's lit view with.
#
#   blender -b --factory-startup --python scripts/blender/cycles_room.py -- OUTDIR [SAMPLES]
#
# Writes OUTDIR/cycles_room.gltf + .bin (the scene, its camera "view" and GI volume) and
# OUTDIR/cycles_room.exr (Cycles, linear scene radiance, RGB half floats) with its light
# passes (.diffdir, .diffind, .diffcol.exr). All the light is
# the sun's: a Cycles sun of strength S W/m^2 gives S W/m^2 on a surface facing it, and the
# exporter writes it as a directional light of S x 683 lux (Lighting: Standard), so kiln's
# picture is 683 x Cycles' (the test divides by the ratio of the two numbers).
#
# Blender's axes (Z up, metres); the exporter (+Y Up) writes (x, y, z) as glTF (x, z, -y).
#   walls     the box ROOM_LO..ROOM_HI without its floor: 4 x 4 quads a face, normals in,
#             single-sided, albedo WALL; the quads of WINDOW on the +x wall left out
#   floor     its own mesh, 4 x 4 quads, facing up, albedo FLOOR
#   block     a box on the floor (albedo BLOCK), and a partition (albedo WALL) in the sun's way
#   sun       a Sun of SUN_STRENGTH W/m^2 (angle 0: a hard sun, as glTF's directional light is)
#             shining in through the window at SUN_ELEVATION degrees, onto the floor
#   view      the camera, vertical field of view CAM_FOV, looking from CAM_EYE at CAM_AT
#   room_gi   the GI volume (an Empty, Cube display) over the room and a little beyond its walls
# For the render every material becomes a Diffuse BSDF of its base colour (a Lambertian
# surface, which is what kiln bakes; Principled BSDF's diffuse is not Lambert's); the world is
# black; bounces are not limited in practice (64) and nothing is clamped or denoised.
import math
import os
import sys

import bmesh
import bpy
import mathutils

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402

ROOM_LO = (-2.0, -2.0, 0.0)
ROOM_HI = (2.0, 2.0, 2.8)
WALL = (0.75, 0.75, 0.75)
FLOOR = (0.6, 0.45, 0.3)
BLOCK = (0.7, 0.15, 0.1)
BLOCK_LO, BLOCK_HI = (0.3, -1.4, 0.0), (1.1, -0.6, 0.8)
PART_LO, PART_HI = (-0.5, 0.4, 0.0), (-0.35, 2.0, 2.0)
WINDOW = ((-1.0, 1.0), (1.4, 2.1))   # y and z ranges of the opening in the +x wall
SUN_STRENGTH = 3.0
SUN_ELEVATION = 35.0                 # degrees; the sun travels towards -x and down
CAM_EYE = (1.7, 1.6, 1.6)
CAM_AT = (-1.4, -1.2, 0.7)
CAM_FOV = 70.0           # degrees, vertical
WIDTH, HEIGHT = 160, 120
GI_LOCATION = (0.0, 0.0, 1.4)
GI_SCALE = (2.1, 2.1, 1.5)
GI_VOXEL = 0.25

argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
samples = int(argv[1]) if len(argv) > 1 else 4096
sys.argv = sys.argv[:sys.argv.index("--") + 2] if "--" in sys.argv else sys.argv
out = common.out_dir()
common.empty_scene()
scene = bpy.context.scene


def box(lo, hi, cuts):
    bm = bmesh.new()
    bmesh.ops.create_cube(bm, size=2.0)
    for v in bm.verts:
        for a in range(3):
            v.co[a] = lo[a] + (v.co[a] + 1.0) * 0.5 * (hi[a] - lo[a])
    if cuts:
        bmesh.ops.subdivide_edges(bm, edges=bm.edges[:], cuts=cuts, use_grid_fill=True)
    return bm


# walls and ceiling: the box without the faces on the floor plane and the window's, normals in
def in_window(f):
    c = f.calc_center_median()
    return (abs(c[0] - ROOM_HI[0]) < 1e-6 and WINDOW[0][0] < c[1] < WINDOW[0][1] and
            WINDOW[1][0] < c[2] < WINDOW[1][1])


bm = box(ROOM_LO, ROOM_HI, 3)
bmesh.ops.delete(bm, geom=[f for f in bm.faces if all(abs(v.co[2] - ROOM_LO[2]) < 1e-6 for v in f.verts)
                           or in_window(f)], context='FACES')
bmesh.ops.reverse_faces(bm, faces=bm.faces[:])
walls = common.mesh_object("walls", bm, common.material("plaster", WALL))
# the floor: the box's bottom face alone, facing up
bm = box(ROOM_LO, ROOM_HI, 3)
bmesh.ops.delete(bm, geom=[f for f in bm.faces if not all(abs(v.co[2] - ROOM_LO[2]) < 1e-6 for v in f.verts)],
                 context='FACES')
bmesh.ops.reverse_faces(bm, faces=bm.faces[:])
floor = common.mesh_object("floor", bm, common.material("wood", FLOOR))
block = common.mesh_object("block", box(BLOCK_LO, BLOCK_HI, 0), common.material("red", BLOCK))
part = common.mesh_object("partition", box(PART_LO, PART_HI, 1), common.material("partition", WALL))

sun_data = bpy.data.lights.new("sun", 'SUN')
sun_data.energy = SUN_STRENGTH
sun_data.angle = 0.0
sun = bpy.data.objects.new("sun", sun_data)
# a Sun shines along its -Z: turned so -Z points towards -x and down by SUN_ELEVATION
sun.rotation_euler = mathutils.Vector((-math.cos(math.radians(SUN_ELEVATION)), 0.0,
                                       -math.sin(math.radians(SUN_ELEVATION)))).to_track_quat('-Z', 'Y').to_euler()
sun.location = (4.0, 0.0, 4.0)
scene.collection.objects.link(sun)

# the GI volume: a Cube Empty of display size 1 spans [-1, 1]^3, kiln's volume cube
gi = common.gi_volume_empty("room_gi", GI_LOCATION, GI_SCALE, GI_VOXEL)

cam_data = bpy.data.cameras.new("view")
cam_data.sensor_fit = 'VERTICAL'
cam_data.angle_y = math.radians(CAM_FOV)
cam = bpy.data.objects.new("view", cam_data)
cam.location = CAM_EYE
d = mathutils.Vector(CAM_AT) - mathutils.Vector(CAM_EYE)
cam.rotation_euler = d.to_track_quat('-Z', 'Y').to_euler()
scene.collection.objects.link(cam)
scene.camera = cam
scene.render.resolution_x, scene.render.resolution_y = WIDTH, HEIGHT
scene.render.resolution_percentage = 100

bpy.ops.export_scene.gltf(
    filepath=os.path.join(out, "cycles_room.gltf"), export_format='GLTF_SEPARATE',
    export_extras=True, export_lights=True, export_cameras=True, export_yup=True,
    export_apply=True, export_animations=False, export_materials='EXPORT',
    export_image_format='NONE', export_texcoords=False, convert_lighting_mode='SPEC')

# the render: Lambertian surfaces, a black world
for mat in bpy.data.materials:
    nt = mat.node_tree
    base = tuple(nt.nodes["Principled BSDF"].inputs["Base Color"].default_value)
    sh = nt.nodes.new("ShaderNodeBsdfDiffuse")
    sh.inputs["Color"].default_value = base
    sh.inputs["Roughness"].default_value = 0.0
    nt.links.new(sh.outputs[0], nt.nodes["Material Output"].inputs["Surface"])
world = bpy.data.worlds.new("black")
world.use_nodes = True
world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.0
scene.world = world
scene.render.engine = 'CYCLES'
cy = scene.cycles
cy.device = 'CPU'
cy.samples = samples
cy.use_adaptive_sampling = False
cy.use_denoising = False
cy.max_bounces = cy.diffuse_bounces = 64
cy.glossy_bounces = cy.transmission_bounces = cy.volume_bounces = cy.transparent_max_bounces = 0
cy.sample_clamp_direct = cy.sample_clamp_indirect = 0.0
cy.caustics_reflective = cy.caustics_refractive = False
cy.seed = 1
scene.view_settings.view_transform = 'Standard'
scene.view_settings.look = 'None'
scene.view_settings.exposure = 0.0
scene.view_settings.gamma = 1.0
scene.render.image_settings.file_format = 'OPEN_EXR'
scene.render.image_settings.color_mode = 'RGB'
scene.render.image_settings.color_depth = '16'
scene.render.image_settings.exr_codec = 'ZIP'
scene.render.filepath = os.path.join(out, "cycles_room.exr")
# and Cycles' own split of the light (its light passes are irradiance / pi, the surface colour
# apart): cycles_room.diffdir.exr (direct), .diffind.exr (every bounce after the first),
# .diffcol.exr (the albedo seen); combined = (direct + indirect) x colour
vl = scene.view_layers[0]
vl.use_pass_diffuse_direct = vl.use_pass_diffuse_indirect = vl.use_pass_diffuse_color = True
scene.use_nodes = True
tree = scene.node_tree
fo = tree.nodes.new("CompositorNodeOutputFile")
fo.base_path = out
fo.format.file_format = 'OPEN_EXR'
fo.format.color_mode = 'RGB'
fo.format.color_depth = '16'
fo.format.exr_codec = 'ZIP'
fo.file_slots.clear()
passes = (("DiffDir", "diffdir"), ("DiffInd", "diffind"), ("DiffCol", "diffcol"))
for name, suffix in passes:
    fo.file_slots.new("cycles_room.%s" % suffix)
    tree.links.new(tree.nodes["Render Layers"].outputs[name], fo.inputs[-1])
bpy.ops.render.render(write_still=True)
for name, suffix in passes:  # the File Output node appends the frame number
    os.replace(os.path.join(out, "cycles_room.%s%04d.exr" % (suffix, scene.frame_current)),
               os.path.join(out, "cycles_room.%s.exr" % suffix))
print("kiln-fixture: cycles_room.exr %dx%d, %d samples" % (WIDTH, HEIGHT, samples))
