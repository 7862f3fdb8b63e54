"""Checks that Blender opens a BVH that recoil exported and poses it as recoil does.

Usage (Blender as a Python module: `pip install bpy`):
    recoil export --clip dive_roll --out out/dive_roll.bvh
    recoil export --clip dive_roll --out out/dive_roll.json
    python tools/blender_check.py out/dive_roll.bvh out/dive_roll.json

Imports the BVH with Blender's own importer (Y up, -Z forward: Blender's defaults for BVH),
then compares every bone's head with recoil's forward kinematics from the JSON form, frame by
frame. Prints the worst difference and exits non-zero above 1 mm.
"""
import json
import sys

import bpy


def main(bvh_path, json_path):
    reference = json.load(open(json_path))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_anim.bvh(filepath=bvh_path, global_scale=1.0, axis_forward="-Z", axis_up="Y",
                            update_scene_fps=True, update_scene_duration=True)
    armature = next(o for o in bpy.context.scene.objects if o.type == "ARMATURE")
    scene = bpy.context.scene
    start = scene.frame_start
    worst = 0.0
    for f, frame in enumerate(reference["frames"]):
        scene.frame_set(start + f)
        for name, p in zip(reference["bodies"], frame["body_positions"]):
            head = armature.matrix_world @ armature.pose.bones[name].head
            # Blender's Z-up world: (x, y, z) in recoil's Y-up world is (x, -z, y) there.
            expected = (p[0], -p[2], p[1])
            worst = max(worst, max(abs(a - b) for a, b in zip(head, expected)))
    print(f"blender {bpy.app.version_string}: {len(armature.pose.bones)} bones, "
          f"{len(reference['frames'])} frames, worst bone-head difference {worst * 1000:.3f} mm")
    return 0 if worst < 1e-3 else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
