# Compares blender_apply's RESULT.json with Blender's own evaluated meshes of SCENE.blend:
#
#   python tools/blender/compare.py SCENE.blend RESULT.json
#
# Prints each mesh's worst vertex error relative to its bounding-box diagonal and exits
# 1 if any exceeds 1e-5 (or a mesh is missing or has another vertex count).

import json
import sys

import bpy


def main(blend, result_path):
    bpy.ops.wm.open_mainfile(filepath=blend)
    result = json.load(open(result_path))["objects"]
    dg = bpy.context.evaluated_depsgraph_get()
    failed = False
    for name, got in result.items():
        ob = bpy.data.objects.get(name)
        if ob is None:
            print(f"{name}: not in {blend}")
            failed = True
            continue
        want = [v.co for v in ob.evaluated_get(dg).data.vertices]
        if len(want) != len(got):
            print(f"{name}: {len(got)} vertices, Blender has {len(want)}")
            failed = True
            continue
        lo = [min(v[a] for v in want) for a in range(3)]
        hi = [max(v[a] for v in want) for a in range(3)]
        diag = sum((h - l) ** 2 for h, l in zip(hi, lo)) ** 0.5 or 1.0
        worst = max(sum((g[a] - w[a]) ** 2 for a in range(3)) ** 0.5 for g, w in zip(got, want)) / diag
        print(f"{name}: {len(want)} vertices, worst error {worst:.2e} of the diagonal")
        failed |= worst > 1e-5
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
