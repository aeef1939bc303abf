# Builds the Blender scenes that ffd_core's `tests/blender_scenes.rs` compares against,
# exports each with bevy_ffd_export.py and records Blender's own evaluated mesh.
#
#   python tools/blender/make_reference.py crates/ffd_core/tests/data/blender
#
# (a Python with `bpy==5.0.1`). Writes NAME.ffd.json (the exporter's output) and
# NAME.blender.json ({"objects": {mesh name: [[x, y, z], ...]}}, Blender's evaluated
# vertices in object space, the format `blender_apply` writes) for every case, and
# cases.txt naming them with what each covers. CI does not need bpy: the outputs are
# committed.

import json
import math
import os
import random
import sys

import bpy
import mathutils

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bevy_ffd_export  # noqa: E402

KINDS = ["KEY_LINEAR", "KEY_CARDINAL", "KEY_CATMULL_ROM", "KEY_BSPLINE"]


def reset():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return bpy.context.scene


def cloud_mesh(scene, name, rng, count=160, extent=0.8):
    """Random vertices over ±extent (the lattice box is ±0.5 before transforms), so that
    some lie outside the lattice."""
    verts = [tuple(rng.uniform(-extent, extent) for _ in range(3)) for _ in range(count)]
    # The box's corners and centre, exactly.
    verts += [(x, y, z) for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)] + [(0, 0, 0)]
    me = bpy.data.meshes.new(name)
    me.from_pydata(verts, [], [])
    ob = bpy.data.objects.new(name, me)
    scene.collection.objects.link(ob)
    return ob


def lattice(scene, name, points, kinds, rng, amount=0.2, size_first=False):
    lt = bpy.data.lattices.new(name)
    if size_first:
        # Sized before it has an object: its rest grid may differ from ±0.5.
        lt.points_u, lt.points_v, lt.points_w = points
    ob = bpy.data.objects.new(name, lt)
    scene.collection.objects.link(ob)
    if not size_first:
        # Resizing a lattice that has an object lays its rest grid over ±0.5.
        lt.points_u, lt.points_v, lt.points_w = points
    lt.interpolation_type_u, lt.interpolation_type_v, lt.interpolation_type_w = kinds
    for p in lt.points:
        p.co_deform = p.co + mathutils.Vector([rng.uniform(-amount, amount) for _ in range(3)])
    return ob


def modifier(ob, lat, strength=1.0, group=None, invert=False):
    m = ob.modifiers.new(f"Lattice{len(ob.modifiers)}", "LATTICE")
    m.object = lat
    m.strength = strength
    if group:
        m.vertex_group = group
    m.invert_vertex_group = invert
    return m


def weight_group(ob, rng, name="weights", skip=0.25):
    g = ob.vertex_groups.new(name=name)
    for v in ob.data.vertices:
        if rng.random() > skip:  # some vertices stay outside the group
            g.add([v.index], rng.random(), "REPLACE")
    return name


def evaluated(scene):
    dg = bpy.context.evaluated_depsgraph_get()
    out = {}
    for ob in scene.objects:
        if ob.type == "MESH":
            out[ob.name] = [list(v.co) for v in ob.evaluated_get(dg).data.vertices]
    return out


def case_interpolation(rng, kind, n):
    scene = reset()
    ob = cloud_mesh(scene, "Cloud", rng)
    lat = lattice(scene, "Lattice", (n, 3, 2), (kind,) * 3, rng)
    modifier(ob, lat)
    return scene, f"{kind[4:].lower()} on every axis, points ({n}, 3, 2)"


def case_mixed(rng, kinds, points):
    scene = reset()
    ob = cloud_mesh(scene, "Cloud", rng)
    modifier(ob, lattice(scene, "Lattice", points, kinds, rng))
    return scene, f"mixed axes {[k[4:] for k in kinds]}, points {points}"


def case_axis_points(rng, kind, n):
    """n points along v and w too (1 ..= 8), the others small."""
    scene = reset()
    ob = cloud_mesh(scene, "Cloud", rng)
    modifier(ob, lattice(scene, "Lattice", (2, n, max(1, 9 - n)), (kind,) * 3, rng))
    return scene, f"{kind[4:].lower()}, points (2, {n}, {max(1, 9 - n)})"


def case_outside(rng, on):
    scene = reset()
    ob = cloud_mesh(scene, "Cloud", rng)
    lat = lattice(scene, "Lattice", (4, 4, 3), ("KEY_BSPLINE", "KEY_CARDINAL", "KEY_LINEAR"), rng, 0.25)
    if on:
        # Blender re-derives the inner points from the shell when the option is switched on.
        lat.data.use_outside = True
    modifier(ob, lat)
    return scene, f"Outside {'on' if on else 'off'}"


def case_weights(rng, strength, invert):
    scene = reset()
    ob = cloud_mesh(scene, "Cloud", rng)
    g = weight_group(ob, rng)
    modifier(ob, lattice(scene, "Lattice", (3, 4, 3), ("KEY_CATMULL_ROM", "KEY_BSPLINE", "KEY_BSPLINE"), rng), strength, g, invert)
    return scene, f"strength {strength}, vertex group, invert {invert}"


def case_transforms(rng, parented):
    scene = reset()
    ob = cloud_mesh(scene, "Cloud", rng, extent=1.2)
    ob.location = (0.4, -1.1, 0.7)
    ob.rotation_euler = (0.3, -0.5, 1.1)
    ob.scale = (1.3, 0.6, 0.9)
    lat = lattice(scene, "Lattice", (4, 3, 5), ("KEY_BSPLINE", "KEY_CATMULL_ROM", "KEY_CARDINAL"), rng, 0.15)
    lat.location = (0.5, -0.8, 0.9)
    lat.rotation_euler = (-0.4, 0.2, 0.7)
    lat.scale = (2.1, 1.2, 0.8)
    if parented:
        # A rotated child of a non-uniformly scaled parent: a shear in matrix_world.
        parent = bpy.data.objects.new("Parent", None)
        scene.collection.objects.link(parent)
        parent.scale = (1.0, 2.0, 0.7)
        parent.rotation_euler = (0.0, 0.0, 0.6)
        lat.parent = parent
    modifier(ob, lat)
    return scene, f"rotated, non-uniformly scaled objects{', sheared lattice (parent)' if parented else ''}"


def case_two_modifiers(rng):
    scene = reset()
    ob = cloud_mesh(scene, "Cloud", rng)
    g = weight_group(ob, rng, "front")
    a = lattice(scene, "Bend", (3, 3, 4), ("KEY_BSPLINE",) * 3, rng, 0.3)
    b = lattice(scene, "Twist", (5, 2, 2), ("KEY_LINEAR", "KEY_CARDINAL", "KEY_CATMULL_ROM"), rng, 0.2)
    b.rotation_euler = (0.0, 0.4, 0.3)
    b.scale = (1.4, 1.0, 1.2)
    modifier(ob, a, 0.8)
    modifier(ob, b, 1.0, g, True)
    # A second mesh on the same lattice.
    other = cloud_mesh(scene, "Other", rng, 60)
    other.location = (0.2, 0.1, -0.1)
    modifier(other, b)
    return scene, "two Lattice modifiers in stack order (strength, inverted group), a second mesh"


def case_size_first(rng):
    """Sized before it had an object (and not resized since): a rest grid of spacing 1."""
    scene = reset()
    ob = cloud_mesh(scene, "Cloud", rng, extent=1.5)
    lat = lattice(scene, "Lattice", (3, 2, 4), ("KEY_CARDINAL", "KEY_BSPLINE", "KEY_LINEAR"), rng, 0.3, size_first=True)
    assert abs(lat.data.points[0].co[0] + 1.0) < 1e-6, lat.data.points[0].co
    modifier(ob, lat)
    return scene, "lattice sized before it had an object (rest grid of spacing 1, not within ±0.5)"


def case_mesh_shape_key(rng):
    """The mesh's own shape key (mixed before the modifiers), with the mesh parented to
    the lattice as Ctrl+P > Lattice Deform leaves it."""
    scene = reset()
    ob = cloud_mesh(scene, "Cloud", rng)
    ob.shape_key_add(name="Basis")
    k = ob.shape_key_add(name="Lift")
    for p in k.data:
        p.co = p.co + mathutils.Vector((0.0, 0.0, 0.2 * p.co.x))
    k.value = 0.6
    lat = lattice(scene, "Lattice", (3, 3, 3), ("KEY_BSPLINE", "KEY_CARDINAL", "KEY_BSPLINE"), rng)
    lat.location = (0.3, 0.0, 0.2)
    lat.rotation_euler = (0.0, 0.0, 0.5)
    ob.parent = lat
    modifier(ob, lat)
    return scene, "the mesh's own shape key, the mesh parented to its lattice"


def case_lattice_parent(rng):
    """Parented with the Lattice Deform parent type (a virtual modifier Blender evaluates
    before the real ones), and a real Lattice modifier after it."""
    scene = reset()
    ob = cloud_mesh(scene, "Cloud", rng)
    lat = lattice(scene, "Parent", (3, 4, 3), ("KEY_BSPLINE", "KEY_LINEAR", "KEY_CARDINAL"), rng, 0.25)
    lat.location = (0.2, -0.1, 0.3)
    lat.rotation_euler = (0.3, 0.0, 0.2)
    ob.parent = lat
    ob.parent_type = "LATTICE"
    second = lattice(scene, "Second", (2, 2, 3), ("KEY_CATMULL_ROM",) * 3, rng, 0.3)
    modifier(ob, second, 0.7)
    return scene, "Lattice Deform parent (virtual modifier) before a real Lattice modifier"


def case_two_groups(rng):
    """Two modifiers, each with its own vertex group (one inverted), a third reusing the
    first group: the groups travel in `_FFD_WEIGHT` and `_FFD_WEIGHT_1`."""
    scene = reset()
    ob = cloud_mesh(scene, "Cloud", rng)
    front = weight_group(ob, rng, "front")
    back = weight_group(ob, rng, "back")
    a = lattice(scene, "A", (3, 3, 3), ("KEY_BSPLINE",) * 3, rng, 0.3)
    b = lattice(scene, "B", (4, 2, 3), ("KEY_CARDINAL", "KEY_LINEAR", "KEY_CATMULL_ROM"), rng, 0.3)
    c = lattice(scene, "C", (2, 2, 2), ("KEY_LINEAR",) * 3, rng, 0.2)
    modifier(ob, a, 1.0, front)
    modifier(ob, b, 0.8, back, True)
    modifier(ob, c, 1.0, front, True)
    return scene, "three modifiers, two vertex groups (one used twice, inverted)"


def case_lattice_group(rng):
    """The lattice's own vertex group weights its points' displacements."""
    scene = reset()
    ob = cloud_mesh(scene, "Cloud", rng)
    lat = lattice(scene, "Lattice", (4, 3, 3), ("KEY_BSPLINE", "KEY_LINEAR", "KEY_CATMULL_ROM"), rng, 0.3)
    g = lat.vertex_groups.new(name="pins")
    for i in range(len(lat.data.points)):
        if rng.random() > 0.3:
            g.add([i], rng.random(), "REPLACE")
    lat.data.vertex_group = "pins"
    modifier(ob, lat)
    return scene, "the lattice's own vertex group (point weights)"


def case_shape_keys(rng):
    scene = reset()
    ob = cloud_mesh(scene, "Cloud", rng)
    lat = lattice(scene, "Lattice", (3, 3, 3), ("KEY_BSPLINE",) * 3, rng, 0.0)
    lat.shape_key_add(name="Basis")
    key = lat.shape_key_add(name="Squash")
    for p in key.data:
        p.co = p.co * mathutils.Vector((1.3, 1.3, 0.6))
    key.value = 0.0
    key.keyframe_insert("value", frame=1)
    key.value = 1.0
    key.keyframe_insert("value", frame=9)
    scene.frame_start, scene.frame_end = 1, 12
    scene.frame_set(5)
    modifier(ob, lat)
    return scene, "lattice shape key keyframed 1 → 9, exported at frame 5, 12 frames"


def main(out_dir):
    os.makedirs(out_dir, exist_ok=True)
    rng = random.Random(20261217)
    cases = []
    for kind in KINDS:
        for n in range(1, 9):
            cases.append((f"{kind[4:].lower()}_u{n}", lambda k=kind, n=n: case_interpolation(rng, k, n)))
        for n in (1, 4, 8):
            cases.append((f"{kind[4:].lower()}_vw{n}", lambda k=kind, n=n: case_axis_points(rng, k, n)))
    cases += [
        ("mixed_a", lambda: case_mixed(rng, ("KEY_LINEAR", "KEY_CARDINAL", "KEY_BSPLINE"), (4, 5, 3))),
        ("mixed_b", lambda: case_mixed(rng, ("KEY_CATMULL_ROM", "KEY_BSPLINE", "KEY_LINEAR"), (6, 2, 7))),
        ("outside_off", lambda: case_outside(rng, False)),
        ("outside_on", lambda: case_outside(rng, True)),
        ("weights", lambda: case_weights(rng, 1.0, False)),
        ("weights_inverted", lambda: case_weights(rng, 1.0, True)),
        ("strength_half", lambda: case_weights(rng, 0.5, False)),
        ("strength_over", lambda: case_weights(rng, 1.7, True)),
        ("transforms", lambda: case_transforms(rng, False)),
        ("sheared", lambda: case_transforms(rng, True)),
        ("two_modifiers", lambda: case_two_modifiers(rng)),
        ("sized_first", lambda: case_size_first(rng)),
        ("lattice_group", lambda: case_lattice_group(rng)),
        ("mesh_shape_key", lambda: case_mesh_shape_key(rng)),
        ("lattice_parent", lambda: case_lattice_parent(rng)),
        ("two_groups", lambda: case_two_groups(rng)),
        ("shape_keys", lambda: case_shape_keys(rng)),
    ]
    index = []
    for name, build in cases:
        scene, what = build()
        doc, warnings = bevy_ffd_export.export_scene(bpy.context)
        assert not warnings, warnings
        with open(os.path.join(out_dir, f"{name}.ffd.json"), "w") as f:
            json.dump(doc, f, separators=(",", ":"))
            f.write("\n")
        result = {"objects": evaluated(scene)}
        if any(m["lattice"]["animation"] for o in doc["objects"] for m in o["modifiers"]):
            # Blender's mesh at every frame, for the animation's playback.
            current = scene.frame_current
            result["frames"] = {}
            for f in range(scene.frame_start, scene.frame_end + 1):
                scene.frame_set(f)
                result["frames"][str(f)] = evaluated(scene)
            scene.frame_set(current)
        with open(os.path.join(out_dir, f"{name}.blender.json"), "w") as f:
            json.dump(result, f, separators=(",", ":"))
            f.write("\n")
        index.append(f"{name}\t{what}")
    with open(os.path.join(out_dir, "cases.txt"), "w") as f:
        f.write(f"# Made by tools/blender/make_reference.py with Blender {bpy.app.version_string}\n")
        f.write("\n".join(index) + "\n")
    print(f"{len(cases)} cases written to {out_dir}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "crates/ffd_core/tests/data/blender")
