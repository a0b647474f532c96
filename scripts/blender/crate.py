# crate.py - the prefab crate that room.py's refnode Empty places: a bevelled cube.
#
#   blender -b --factory-startup --python scripts/blender/crate.py -- OUTDIR
#
# writes OUTDIR/crate.gltf and OUTDIR/crate.bin (tests/data/blender/ holds the committed copy).
# Blender (Z up): the object "crate" at the origin, mesh [-1, 1]^3 (so its half extent is 1
# and the refnode's scale is the crate's half size), edges bevelled 0.1 m with one segment:
# 6 faces + 12 strips + 8 corner triangles = 6*2 + 12*2 + 8 = 44 triangles.
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402

CRATE_HALF = 1.0
CRATE_BEVEL = 0.1
CRATE_COLOR = (0.45, 0.3, 0.15)

out = common.out_dir()
common.empty_scene()
wood = common.material("crate_wood", CRATE_COLOR)
bm = common.bevelled_box((-CRATE_HALF,) * 3, (CRATE_HALF,) * 3, 0, CRATE_BEVEL)
crate = common.mesh_object("crate", bm, wood)
print("kiln-fixture: crate triangles", common.triangles(crate))
common.export(os.path.join(out, "crate.gltf"))
