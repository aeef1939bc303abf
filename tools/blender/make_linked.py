# Builds a scene of linked duplicates (Alt+D: two objects sharing one mesh) masked by
# different vertex groups, and writes what tests/blender_gltf.rs reads (run with a Python
# that has bpy==5.0.1):
#
#   python tools/blender/make_linked.py assets/blender
#
# - linked_duplicates.glb: Blender's glTF export (one mesh for both objects, modifiers not
#   applied, each object's group in its own `_FFD_WEIGHT*` attribute of the shared mesh);
# - linked_duplicates.ffd.json: bevy_ffd_export.py's output;
# - linked_duplicates.blender.json: Blender's evaluated meshes ({"objects": {...}}).
#
# "Left" is masked by the group "top", "Right" by "bottom", one B-spline lattice over
# both. The exporter once gave the slots per object and wrote them into the shared mesh,
# so the second object's group overwrote the first's.

import json
import os
import sys

import bpy

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bevy_ffd_export  # noqa: E402


def build():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    bpy.ops.mesh.primitive_uv_sphere_add(segments=16, ring_count=8, radius=0.6, location=(-0.8, 0.0, 0.0))
    left = bpy.context.active_object
    left.name = "Left"
    left.data.name = "Ball"
    top = left.vertex_groups.new(name="top")
    bottom = left.vertex_groups.new(name="bottom")
    for v in left.data.vertices:
        w = min(max((v.co.z + 0.3) / 0.6, 0.0), 1.0)
        top.add([v.index], w, "REPLACE")
        bottom.add([v.index], 1.0 - w, "REPLACE")
    right = left.copy()  # shares left.data: a linked duplicate
    right.name = "Right"
    right.location = (0.8, 0.0, 0.2)
    scene.collection.objects.link(right)
    assert right.data == left.data

    lat_data = bpy.data.lattices.new("Bend")
    bend = bpy.data.objects.new("Bend", lat_data)
    scene.collection.objects.link(bend)
    lat_data.points_u = lat_data.points_v = lat_data.points_w = 3
    bend.scale = (3.2, 1.6, 1.8)
    for p in lat_data.points:
        co = p.co
        p.co_deform = (co.x * (1.0 + 0.4 * co.z), co.y * (1.0 - 0.5 * co.z), co.z + 0.25 * co.x)

    for obj, group in ((left, "top"), (right, "bottom")):
        m = obj.modifiers.new("Bend", "LATTICE")
        m.object = bend
        m.vertex_group = group
    return scene, (left, right)


def main(out):
    os.makedirs(out, exist_ok=True)
    scene, objects = build()
    bevy_ffd_export.write_gltf(bpy.context, os.path.join(out, "linked_duplicates.glb"))
    bevy_ffd_export.write(bpy.context, os.path.join(out, "linked_duplicates.ffd.json"))
    dg = bpy.context.evaluated_depsgraph_get()
    meshes = {o.name: [list(v.co) for v in o.evaluated_get(dg).data.vertices] for o in objects}
    with open(os.path.join(out, "linked_duplicates.blender.json"), "w") as fh:
        json.dump({"objects": meshes}, fh, separators=(",", ":"), allow_nan=False)
        fh.write("\n")
    print("written to", out)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "assets/blender")
