# common.py - helpers shared by the kiln Blender fixture scripts (room.py, crate.py, grate.py).
#
# Run the scripts, not this file:
#   blender -b --factory-startup --python scripts/blender/room.py -- OUTDIR
# They build a scene from nothing (the factory start-up scene's cube, camera and light are
# deleted first) and export it with Blender's own glTF exporter (io_scene_gltf2).
import os
import sys

import bmesh
import bpy


def out_dir():
    """OUTDIR: the first argument after "--" (created if missing)."""
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    if len(argv) != 1:
        sys.stderr.write("usage: blender -b --factory-startup --python SCRIPT -- OUTDIR\n")
        sys.exit(2)
    os.makedirs(argv[0], exist_ok=True)
    return os.path.abspath(argv[0])


def empty_scene():
    """Deletes every object, mesh, material and light of the start-up file."""
    for ob in list(bpy.data.objects):
        bpy.data.objects.remove(ob, do_unlink=True)
    for coll in (bpy.data.meshes, bpy.data.materials, bpy.data.lights, bpy.data.cameras):
        for block in list(coll):
            coll.remove(block)


def material(name, base, emission=None, strength=1.0, backface_culling=True):
    """A Principled BSDF material. The exporter writes doubleSided = not backface_culling
    (Blender's default, culling off, exports doubleSided: true)."""
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*base, 1.0)
    bsdf.inputs["Roughness"].default_value = 1.0
    bsdf.inputs["Specular"].default_value = 0.5
    if emission is not None:
        bsdf.inputs["Emission"].default_value = (*emission, 1.0)
        bsdf.inputs["Emission Strength"].default_value = strength
    mat.use_backface_culling = backface_culling
    return mat


def mesh_object(name, bm, mat):
    """Links a new object holding bm (freed) with one material, at the origin."""
    me = bpy.data.meshes.new(name)
    bm.to_mesh(me)
    bm.free()
    me.materials.append(mat)
    ob = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(ob)
    return ob


def cube_edges(bm, lo, hi, eps=1e-6):
    """The edges of bm lying on the 12 edges of the box [lo, hi]: both ends on the same two
    faces of the box."""
    def planes(v):
        s = set()
        for a in range(3):
            if abs(v.co[a] - lo[a]) < eps:
                s.add((a, 0))
            if abs(v.co[a] - hi[a]) < eps:
                s.add((a, 1))
        return s
    return [e for e in bm.edges if len(planes(e.verts[0]) & planes(e.verts[1])) >= 2]


def bevelled_box(lo, hi, cuts, offset):
    """A box mesh [lo, hi]: each face cut into (cuts+1)^2 quads, its 12 edges bevelled with
    one segment. Triangles after triangulation: 6*2*(cuts+1)^2 face quads, 12*(cuts+1)*2
    bevel strip quads, 8 corner triangles: 12 (cuts+1)^2 + 24 (cuts+1) + 8."""
    bm = bmesh.new()
    bmesh.ops.create_cube(bm, size=2.0)
    for v in bm.verts:
        for a in range(3):
            v.co[a] = lo[a] + (v.co[a] + 1.0) * 0.5 * (hi[a] - lo[a])
    if cuts > 0:
        bmesh.ops.subdivide_edges(bm, edges=bm.edges[:], cuts=cuts, use_grid_fill=True)
    edges = cube_edges(bm, lo, hi)
    assert len(edges) == 12 * (cuts + 1), len(edges)
    bmesh.ops.bevel(bm, geom=edges, offset=offset, offset_type='OFFSET', segments=1,
                    profile=0.5, affect='EDGES', clamp_overlap=True)
    return bm


def triangles(ob):
    me = ob.data
    me.calc_loop_triangles()
    return len(me.loop_triangles)


def export(path, textures=False):
    """Blender's glTF exporter with the options kiln needs: .gltf + external .bin, custom
    properties as extras, punctual lights in physical units (SPEC: W -> cd), +Y up; with
    textures, the images as they are (PNG) and TEXCOORD_0."""
    bpy.ops.export_scene.gltf(
        filepath=path,
        export_format='GLTF_SEPARATE',
        export_extras=True,          # Include > Custom Properties
        export_lights=True,          # Include > Punctual Lights
        export_cameras=False,
        export_yup=True,             # Transform > +Y Up
        export_apply=True,           # Mesh > Apply Modifiers
        export_animations=False,
        export_materials='EXPORT',
        export_image_format='AUTO' if textures else 'NONE',  # AUTO: PNG stays PNG
        export_texcoords=textures,   # else kiln reads no texture: keep the .bin small
        convert_lighting_mode='SPEC',  # Lighting > Standard (the default)
    )


def gi_volume_empty(name, location, scale, voxel):
    """kiln's GI volume as an artist authors it: an Empty of Cube display, size 1 (its cube is
    [-1, 1]^3, kiln's volume cube), with the custom property kiln = {"gi_volume": {...}}."""
    gi = bpy.data.objects.new(name, None)
    gi.empty_display_type = 'CUBE'
    gi.empty_display_size = 1.0
    gi.location = location
    gi.scale = scale
    gi["kiln"] = {"gi_volume": {"voxel_size": voxel}}
    bpy.context.scene.collection.objects.link(gi)
    return gi
