# bevy_ffd lattice exporter for Blender (MIT OR Apache-2.0, like bevy_ffd).
#
# Writes every mesh object's Lattice modifiers, with their lattices at rest and deformed
# (and, where a lattice's points are animated, at every frame of the scene), as a
# `.ffd.json` file that `ffd_core` (`cargo run --release -p ffd_core --example
# blender_apply`) and `bevy_ffd` (the `.ffd.json` asset loader) read.
#
# Use it in three ways:
# - as an add-on: Edit > Preferences > Add-ons > Install from Disk, then
#   File > Export > bevy_ffd lattices (.ffd.json);
# - from a Python that has `bpy` (`pip install bpy==5.0.1`):
#   python tools/blender/bevy_ffd_export.py SCENE.blend OUT.ffd.json [--gltf OUT.glb]
#   (`--gltf` also writes the scene's glTF, modifiers not applied, the vertex groups its
#   Lattice modifiers use stored as the `_FFD_WEIGHT`, `_FFD_WEIGHT_1`, … attributes that
#   bevy_ffd's masks read: the whole hand-off in one command);
# - from Blender itself: blender -b SCENE.blend --python tools/blender/bevy_ffd_export.py -- OUT.ffd.json
#
# The format (version 1), all coordinates as Blender holds them, matrices as four rows:
# {
#   "format": "bevy_ffd lattices", "version": 1, "blender": "5.0.1",
#   "frame_current": F, "frame_start": A, "frame_end": B, "fps": 24.0,
#   "objects": [{
#     "name": mesh object name, "matrix_world": [[4], [4], [4], [4]],
#     "vertices": [[x, y, z], ...]        (object space, before modifiers, Blender's order)
#     "modifiers": [{                      (the Lattice modifiers, in stack order)
#       "name": modifier name, "strength": s,
#       "vertex_group": name or null, "weights": [w per vertex] or null (0 outside the group),
#       "invert": bool,
#       "weight_attribute": "_FFD_WEIGHT" | "_FFD_WEIGHT_1" … or null   (the glTF attribute
#                               `--gltf` stores the group in: one per distinct group, four at most)
#       "lattice": {
#         "name": lattice object name, "matrix_world": [[4] x 4],
#         "points": [u, v, w], "interpolation": ["BSPLINE", "LINEAR", "CARDINAL", "CATMULL_ROM"] per axis,
#         "outside": bool,
#         "point_weights": [w per point] or null   (the lattice's own vertex group)
#         "rest": [[x, y, z], ...], "deformed": [[x, y, z], ...]   (points in lattice space,
#                                    u fastest, then v, then w: Blender's order),
#         "animation": null or {"frame_start": A, "frame_end": B, "deformed": [[[x, y, z], ...] per frame]}
#       }
#     }]
#   }]
# }
#
# Only what Blender evaluates is exported: modifiers hidden in the viewport, and Lattice
# modifiers without a lattice object, are left out; an object parented to a lattice with
# the Lattice Deform parent type gets the virtual modifier Blender evaluates first. A mesh whose Lattice modifiers come
# after a modifier of another type is refused (the vertices a lattice deforms there are
# not the mesh's own); modifiers after the last Lattice modifier are not exported and are
# named in a warning.

bl_info = {
    "name": "bevy_ffd lattices",
    "author": "bevy_ffd contributors",
    "version": (0, 1, 0),
    "blender": (4, 2, 0),
    "location": "File > Export > bevy_ffd lattices (.ffd.json)",
    "description": "Export Lattice modifiers, lattices and lattice animation for bevy_ffd",
    "category": "Import-Export",
}

import json
import sys

import bpy

FORMAT = "bevy_ffd lattices"
VERSION = 1
INTERPOLATION = {
    "KEY_LINEAR": "LINEAR",
    "KEY_CARDINAL": "CARDINAL",
    "KEY_CATMULL_ROM": "CATMULL_ROM",
    "KEY_BSPLINE": "BSPLINE",
}


class ExportRefused(Exception):
    """A scene that cannot be exported as asked, with the reason."""


def _matrix(m):
    return [list(row) for row in m]


def _vec(v):
    return [v[0], v[1], v[2]]


class _ParentLattice:
    """The "virtual" Lattice modifier that Blender evaluates first for an object parented
    with the Lattice Deform parent type (`parent_type == 'LATTICE'`): full strength, no
    vertex group."""

    type = "LATTICE"
    name = "(Lattice Deform parent)"
    show_viewport = True
    strength = 1.0
    vertex_group = ""
    invert_vertex_group = False

    def __init__(self, lattice):
        self.object = lattice


def _parent_lattice(obj):
    parent = obj.parent
    if parent is not None and parent.type == "LATTICE" and obj.parent_type == "LATTICE":
        return _ParentLattice(parent)
    return None


def _lattice_modifiers(obj):
    """The enabled Lattice modifiers of `obj` in stack order (a Lattice Deform parent
    first, as Blender evaluates it); refuses other types before them."""
    mods = [m for m in obj.modifiers if m.show_viewport]
    virtual = _parent_lattice(obj)
    if virtual is not None:
        mods.insert(0, virtual)
    last = max((i for i, m in enumerate(mods) if m.type == "LATTICE"), default=-1)
    if last < 0:
        return [], []
    before = [m for m in mods[:last] if m.type != "LATTICE"]
    if before:
        names = ", ".join(f"'{m.name}' ({m.type})" for m in before)
        raise ExportRefused(
            f"object '{obj.name}': modifier {names} comes before a Lattice modifier; "
            "bevy_ffd exports stacks of Lattice modifiers only (apply or move it)"
        )
    after = mods[last + 1 :]
    return [m for m in mods[: last + 1] if m.object is not None], after


def _group_weights(obj, elements, group_name):
    """Each element's weight in `obj`'s vertex group `group_name` (0 outside it), or None
    without such a group. `elements`: mesh vertices or lattice points (both carry `groups`)."""
    group = obj.vertex_groups.get(group_name) if group_name else None
    if group is None:
        return None
    return [next((g.weight for g in e.groups if g.group == group.index), 0.0) for e in elements]


def _vertex_weights(obj, group_name):
    return _group_weights(obj, obj.data.vertices, group_name)


def _lattice_point_weights(lat_obj):
    return _group_weights(lat_obj, lat_obj.data.points, lat_obj.data.vertex_group)


def _is_animated(lat_obj):
    data = lat_obj.data
    keys = data.shape_keys
    return bool(
        (data.animation_data and (data.animation_data.action or data.animation_data.drivers))
        or (keys and keys.animation_data and (keys.animation_data.action or keys.animation_data.drivers))
    )


def _deformed_points(lat_obj, depsgraph):
    return [_vec(p.co_deform) for p in lat_obj.evaluated_get(depsgraph).data.points]


def _lattice(lat_obj, depsgraph, animation):
    data = lat_obj.data
    return {
        "name": lat_obj.name,
        "matrix_world": _matrix(lat_obj.evaluated_get(depsgraph).matrix_world),
        "points": [data.points_u, data.points_v, data.points_w],
        "interpolation": [
            INTERPOLATION[data.interpolation_type_u],
            INTERPOLATION[data.interpolation_type_v],
            INTERPOLATION[data.interpolation_type_w],
        ],
        "outside": bool(data.use_outside),
        "point_weights": _lattice_point_weights(lat_obj),
        "rest": [_vec(p.co) for p in data.points],
        "deformed": _deformed_points(lat_obj, depsgraph),
        "animation": animation.get(lat_obj.name),
    }


def _rest_vertices(obj, mods, depsgraph_of):
    """The mesh's vertices before its modifiers, shape keys included: evaluated with the
    exported modifiers switched off."""
    saved = [m.show_viewport for m in obj.modifiers]
    parent_type = obj.parent_type
    try:
        for m in obj.modifiers:
            m.show_viewport = False
        if _parent_lattice(obj) is not None:
            # The Lattice Deform parent's virtual modifier goes with the parent type.
            obj.parent_type = "OBJECT"
        dg = depsgraph_of()
        return [_vec(v.co) for v in obj.evaluated_get(dg).data.vertices]
    finally:
        for m, s in zip(obj.modifiers, saved):
            m.show_viewport = s
        if obj.parent_type != parent_type:
            obj.parent_type = parent_type


def _animations(scene, lattices, depsgraph_of):
    """Deformed points at every frame of the scene's range, for lattices whose points are animated."""
    animated = [l for l in lattices if _is_animated(l)]
    if not animated:
        return {}
    current = scene.frame_current
    out = {l.name: {"frame_start": scene.frame_start, "frame_end": scene.frame_end, "deformed": []} for l in animated}
    try:
        for f in range(scene.frame_start, scene.frame_end + 1):
            scene.frame_set(f)
            dg = depsgraph_of()
            for l in animated:
                out[l.name]["deformed"].append(_deformed_points(l, dg))
    finally:
        scene.frame_set(current)
    return out


def export_scene(context):
    """The `.ffd.json` document for the context's scene, as a dict; warnings as a list."""
    scene = context.scene
    depsgraph_of = context.evaluated_depsgraph_get
    warnings = []
    stacks = _stacks(scene, warnings)
    slots = _weight_slots(stacks)
    lattices = {m.object.name: m.object for _, mods in stacks for m in mods}
    animation = _animations(scene, lattices.values(), depsgraph_of)
    dg = depsgraph_of()
    objects = []
    for obj, mods in stacks:
        groups = _weight_attributes(obj, mods, slots)
        dropped = [m.name for m, (w, a) in zip(mods, groups) if w is not None and a is None]
        if dropped:
            warnings.append(f"object '{obj.name}': more than {len(WEIGHT_ATTRIBUTES)} vertex groups; {dropped} travel in no attribute")
        objects.append(
            {
                "name": obj.name,
                "matrix_world": _matrix(obj.evaluated_get(dg).matrix_world),
                "vertices": _rest_vertices(obj, mods, depsgraph_of),
                "modifiers": [
                    {
                        "name": m.name,
                        "strength": m.strength,
                        "vertex_group": m.vertex_group or None,
                        "weights": weights,
                        "invert": bool(m.invert_vertex_group),
                        "weight_attribute": attribute,
                        "lattice": _lattice(m.object, dg, animation),
                    }
                    for m, (weights, attribute) in zip(mods, groups)
                ],
            }
        )
    doc = {
        "format": FORMAT,
        "version": VERSION,
        "blender": bpy.app.version_string,
        "frame_current": scene.frame_current,
        "frame_start": scene.frame_start,
        "frame_end": scene.frame_end,
        "fps": scene.render.fps / scene.render.fps_base,
        "objects": objects,
    }
    return doc, warnings


# The float attributes that carry vertex groups through glTF, in the order the groups
# first appear in a mesh's stack (bevy_ffd: ATTRIBUTE_FFD_WEIGHTS, FfdMaskSource::WeightSlot).
WEIGHT_ATTRIBUTES = ("_FFD_WEIGHT", "_FFD_WEIGHT_1", "_FFD_WEIGHT_2", "_FFD_WEIGHT_3")


def _stacks(scene, warnings):
    """The mesh objects with Lattice modifiers and their modifiers, in scene order."""
    stacks = []
    for obj in scene.objects:
        if obj.type != "MESH":
            continue
        mods, after = _lattice_modifiers(obj)
        if not mods:
            continue
        if after:
            names = ", ".join(f"'{m.name}' ({m.type})" for m in after)
            warnings.append(f"object '{obj.name}': {names} after the Lattice modifiers is not exported")
        stacks.append((obj, mods))
    return stacks


def _weight_slots(stacks):
    """Per mesh datablock, the distinct weight lists its objects' modifiers use, in the
    order they first appear (at most four: the attributes `WEIGHT_ATTRIBUTES`). Slots
    belong to the mesh data, not the object: linked duplicates (Alt+D: objects sharing
    one mesh) masked by different groups each get their own slot in the one exported mesh
    (slots given per object once wrote the second object's group over the first's)."""
    slots = {}
    for obj, mods in stacks:
        used = slots.setdefault(obj.data.name, [])
        for m in mods:
            w = _vertex_weights(obj, m.vertex_group)
            if w is not None and w not in used and len(used) < len(WEIGHT_ATTRIBUTES):
                used.append(w)
    return slots


def _weight_attributes(obj, mods, slots):
    """Per modifier, its vertex group's weights (None without a group) and the attribute
    they travel in (None without a group, or past the fourth distinct list of weights on
    this mesh datablock: see `_weight_slots`)."""
    used = slots.get(obj.data.name, [])
    out = []
    for m in mods:
        w = _vertex_weights(obj, m.vertex_group)
        attribute = WEIGHT_ATTRIBUTES[used.index(w)] if w is not None and w in used else None
        out.append((w, attribute))
    return out


def store_weight_attributes(context):
    """Stores, on every exported mesh, the vertex groups its Lattice modifiers use as the
    float point attributes `_FFD_WEIGHT`, `_FFD_WEIGHT_1`, … (in stack order; Blender's glTF
    exporter writes attributes whose names start with an underscore when "Attributes" is
    ticked). Returns the names of the meshes given any."""
    done = []
    stacks = _stacks(context.scene, [])
    slots = _weight_slots(stacks)
    for obj, mods in stacks:
        stored = {a: w for w, a in _weight_attributes(obj, mods, slots) if a is not None}
        for name, w in stored.items():
            attr = obj.data.attributes.get(name) or obj.data.attributes.new(name, "FLOAT", "POINT")
            attr.data.foreach_set("value", w)
        if stored:
            done.append(obj.name)
    return done


def write_gltf(context, path):
    """The scene as glTF for bevy_ffd: modifiers not applied (bevy_ffd deforms), the weight
    attributes stored and exported, cameras and lights included."""
    store_weight_attributes(context)
    bpy.ops.export_scene.gltf(
        filepath=path,
        export_format="GLB" if path.endswith(".glb") else "GLTF_SEPARATE",
        export_apply=False,
        export_attributes=True,
        export_cameras=True,
        export_lights=True,
        export_yup=True,
    )


def write(context, path):
    doc, warnings = export_scene(context)
    # allow_nan=False: a NaN or infinite value (which JSON has no number for, and which
    # the reader refuses) fails here, at export, before the file is written.
    text = json.dumps(doc, separators=(",", ":"), allow_nan=False)
    with open(path, "w") as f:
        f.write(text + "\n")
    return doc, warnings


try:
    from bpy_extras.io_utils import ExportHelper
except ImportError:  # pragma: no cover - bpy without bpy_extras
    ExportHelper = object


class EXPORT_OT_bevy_ffd(bpy.types.Operator, ExportHelper):
    """Export Lattice modifiers, lattices and their animation for bevy_ffd"""

    bl_idname = "export_scene.bevy_ffd"
    bl_label = "Export bevy_ffd lattices"
    filename_ext = ".ffd.json"
    filter_glob: bpy.props.StringProperty(default="*.ffd.json", options={"HIDDEN"})

    def execute(self, context):
        try:
            doc, warnings = write(context, self.filepath)
        except ExportRefused as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        for w in warnings:
            self.report({"WARNING"}, w)
        self.report({"INFO"}, f"bevy_ffd: {len(doc['objects'])} object(s) written to {self.filepath}")
        return {"FINISHED"}


def _menu(self, context):
    self.layout.operator(EXPORT_OT_bevy_ffd.bl_idname, text="bevy_ffd lattices (.ffd.json)")


def register():
    bpy.utils.register_class(EXPORT_OT_bevy_ffd)
    bpy.types.TOPBAR_MT_file_export.append(_menu)


def unregister():
    bpy.types.TOPBAR_MT_file_export.remove(_menu)
    bpy.utils.unregister_class(EXPORT_OT_bevy_ffd)


def main(argv):
    """`SCENE.blend OUT.ffd.json [--gltf OUT.glb]` (a Python with bpy), or
    `OUT.ffd.json [--gltf OUT.glb]` after `--` in Blender."""
    args = argv[argv.index("--") + 1 :] if "--" in argv else argv[1:]
    gltf = None
    if "--gltf" in args:
        i = args.index("--gltf")
        if i + 1 >= len(args):
            print("bevy_ffd_export: --gltf needs a file name", file=sys.stderr)
            return 2
        gltf = args[i + 1]
        del args[i : i + 2]
    if len(args) == 2:
        bpy.ops.wm.open_mainfile(filepath=args[0])
        out = args[1]
    elif len(args) == 1 and bpy.data.filepath:
        out = args[0]
    else:
        print("usage: python bevy_ffd_export.py SCENE.blend OUT.ffd.json [--gltf OUT.glb]", file=sys.stderr)
        return 2
    try:
        doc, warnings = write(bpy.context, out)
    except ExportRefused as e:
        print(f"bevy_ffd_export: {e}", file=sys.stderr)
        return 1
    for w in warnings:
        print(f"bevy_ffd_export: warning: {w}", file=sys.stderr)
    print(f"bevy_ffd_export: {len(doc['objects'])} object(s) written to {out}")
    if gltf:
        write_gltf(bpy.context, gltf)
        print(f"bevy_ffd_export: glTF written to {gltf}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
