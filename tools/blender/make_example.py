# Builds the Blender scene of `examples/blender.rs` and writes what the example and
# tests/blender_gltf.rs read (run with a Python that has bpy==5.0.1):
#
#   python tools/blender/make_example.py assets/blender
#
# - lattice_scene.blend: the scene itself (Suzanne in two lattices: a keyframed B-spline
#   lattice that squashes and twists it over frames 1..48, then a Catmull-Rom lattice
#   that bulges its top half, masked by the vertex group "top");
# - lattice_scene.glb: Blender's glTF export (undeformed mesh, modifiers not applied, the
#   group "top" as the `_FFD_WEIGHT` vertex attribute, camera and light);
# - lattice_scene.ffd.json: bevy_ffd_export.py's output;
# - lattice_scene.blender.json: Blender's evaluated mesh at frames 1, 12, 24 and 36;
# - lattice_scene_f12.png: Blender's own render of frame 12 (Cycles, CPU).

import json
import math
import os
import sys

import bpy
import mathutils

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bevy_ffd_export  # noqa: E402

FRAMES = (1, 12, 24, 36)


def build():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 48
    scene.render.fps = 24

    bpy.ops.mesh.primitive_monkey_add(size=1.6, location=(0, 0, 1.0))
    monkey = bpy.context.active_object
    monkey.name = "Suzanne"
    monkey.rotation_euler = (0.0, 0.0, 0.0)
    bpy.ops.object.shade_smooth()
    top = monkey.vertex_groups.new(name="top")
    for v in monkey.data.vertices:
        w = min(max((v.co.z + 0.1) / 0.6, 0.0), 1.0)
        if w > 0.0:
            top.add([v.index], w * w * (3 - 2 * w), "REPLACE")
    mat = bpy.data.materials.new("Orange")
    mat.diffuse_color = (0.9, 0.45, 0.15, 1.0)
    mat.use_nodes = True
    mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = (0.9, 0.45, 0.15, 1.0)
    monkey.data.materials.append(mat)

    # The body lattice: 4×4×4 B-spline, two shape keys keyframed into a cycle.
    lat_data = bpy.data.lattices.new("Body")
    body = bpy.data.objects.new("Body", lat_data)
    scene.collection.objects.link(body)
    lat_data.points_u = lat_data.points_v = lat_data.points_w = 4
    body.location = (0, 0, 1.0)
    body.scale = (2.1, 1.8, 1.9)
    body.shape_key_add(name="Basis")
    squash = body.shape_key_add(name="Squash")
    twist = body.shape_key_add(name="Twist")
    for i, p in enumerate(lat_data.points):
        co = p.co
        squash.data[i].co = mathutils.Vector((co.x * (1.0 + 0.5 * (0.5 - co.z)), co.y * (1.0 + 0.5 * (0.5 - co.z)), co.z * 0.7 - 0.1))
        a = 0.9 * (co.z + 0.5)
        twist.data[i].co = mathutils.Vector((co.x * math.cos(a) - co.y * math.sin(a), co.x * math.sin(a) + co.y * math.cos(a), co.z))
    for key, frames in ((squash, ((1, 0.0), (12, 1.0), (24, 0.0), (48, 0.0))), (twist, ((1, 0.0), (24, 0.0), (36, 1.0), (48, 0.0)))):
        for f, v in frames:
            key.value = v
            key.keyframe_insert("value", frame=f)

    # The head lattice: 3×3×3 Catmull-Rom, its top corners pulled out.
    head_data = bpy.data.lattices.new("Bulge")
    head = bpy.data.objects.new("Bulge", head_data)
    scene.collection.objects.link(head)
    head_data.points_u = head_data.points_v = head_data.points_w = 3
    head_data.interpolation_type_u = head_data.interpolation_type_v = head_data.interpolation_type_w = "KEY_CATMULL_ROM"
    head.location = (0, 0, 1.35)
    head.scale = (1.9, 1.5, 1.1)
    for p in head_data.points:
        if p.co.z > 0.4:
            p.co_deform = p.co * mathutils.Vector((1.5, 1.5, 1.3))

    for lat, strength, group in ((body, 1.0, None), (head, 0.9, "top")):
        m = monkey.modifiers.new(lat.name, "LATTICE")
        m.object = lat
        m.strength = strength
        if group:
            m.vertex_group = group

    cam_data = bpy.data.cameras.new("Camera")
    cam = bpy.data.objects.new("Camera", cam_data)
    scene.collection.objects.link(cam)
    cam.location = (0.0, -5.4, 0.85)
    cam.rotation_euler = (math.radians(90), 0.0, 0.0)
    cam_data.lens = 45
    scene.camera = cam
    sun_data = bpy.data.lights.new("Sun", "SUN")
    sun_data.energy = 3.0
    sun = bpy.data.objects.new("Sun", sun_data)
    scene.collection.objects.link(sun)
    sun.rotation_euler = (math.radians(40), math.radians(20), math.radians(30))
    world = bpy.data.worlds.new("World")
    world.color = (0.05, 0.05, 0.06)
    scene.world = world
    return scene, monkey


def main(out):
    os.makedirs(out, exist_ok=True)
    scene, monkey = build()
    scene.frame_set(12)
    bevy_ffd_export.store_weight_attributes(bpy.context)
    bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(os.path.join(out, "lattice_scene.blend")))
    # The group "top" travels as `_FFD_WEIGHT` (bevy_ffd_export.write_gltf stores it).
    bevy_ffd_export.write_gltf(bpy.context, os.path.join(out, "lattice_scene.glb"))
    bevy_ffd_export.write(bpy.context, os.path.join(out, "lattice_scene.ffd.json"))
    frames = {}
    for f in FRAMES:
        scene.frame_set(f)
        dg = bpy.context.evaluated_depsgraph_get()
        frames[str(f)] = {"Suzanne": [list(v.co) for v in monkey.evaluated_get(dg).data.vertices]}
    scene.frame_set(12)
    with open(os.path.join(out, "lattice_scene.blender.json"), "w") as fh:
        json.dump({"frames": frames, "rest": [list(v.co) for v in monkey.data.vertices],
                   "weights": [next((g.weight for g in v.groups), 0.0) for v in monkey.data.vertices]}, fh, separators=(",", ":"))
        fh.write("\n")
    r = scene.render
    r.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = 16
    r.resolution_x, r.resolution_y, r.resolution_percentage = 640, 360, 100
    r.filepath = os.path.abspath(os.path.join(out, "lattice_scene_f12.png"))
    bpy.ops.render.render(write_still=True)
    print("written to", out)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "assets/blender")
