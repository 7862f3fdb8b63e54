"""Checks that Blender opens a BVH or glTF that recoil exported and poses it as recoil does.

Usage (Blender as a Python module: `pip install bpy`):
    recoil export --clip dive_roll --out out/dive_roll.bvh      # or out/dive_roll.glb
    recoil export --clip dive_roll --out out/dive_roll.json
    python tools/blender_check.py out/dive_roll.bvh out/dive_roll.json
    python tools/blender_check.py out/dive_roll.glb out/dive_roll.json

Imports the file with Blender's own importer (BVH: Y up, -Z forward, Blender's defaults; glTF:
the glTF importer, which turns glTF's Y up into Blender's Z up), then compares every bone's
head with recoil's forward kinematics from the JSON form, frame by frame. A glTF must also
bring a skinned mesh and an animation. Prints the worst difference and exits non-zero above
1 mm.
"""
import json
import sys

import bpy


def import_file(path, fps):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    if path.lower().endswith((".glb", ".gltf")):
        # glTF keys are in seconds: at the clip's rate, frame k is key k.
        scene.render.fps = round(fps)
        scene.render.fps_base = scene.render.fps / fps
        bpy.ops.import_scene.gltf(filepath=path)
        meshes = [o for o in scene.objects if o.type == "MESH"]
        skinned = [m for m in meshes if any(mod.type == "ARMATURE" for mod in m.modifiers)]
        armature = next(o for o in scene.objects if o.type == "ARMATURE")
        action = armature.animation_data.action if armature.animation_data else None
        if not skinned or action is None:
            print(f"{path}: {len(skinned)} skinned meshes, action {action}: not a skinned, animated character")
            sys.exit(1)
        start = int(action.frame_range[0])
    else:
        bpy.ops.import_anim.bvh(filepath=path, global_scale=1.0, axis_forward="-Z", axis_up="Y",
                                update_scene_fps=True, update_scene_duration=True)
        armature = next(o for o in scene.objects if o.type == "ARMATURE")
        start = scene.frame_start
    return armature, start


def main(path, json_path):
    reference = json.load(open(json_path))
    fps = reference["fps"]
    armature, start = import_file(path, fps)
    scene = bpy.context.scene
    worst = 0.0
    for f, frame in enumerate(reference["frames"]):
        scene.frame_set(start + f)
        for name, p in zip(reference["bodies"], frame["body_positions"]):
            head = armature.matrix_world @ armature.pose.bones[name].head
            # Blender's Z-up world: (x, y, z) in recoil's Y-up world is (x, -z, y) there.
            expected = (p[0], -p[2], p[1])
            worst = max(worst, max(abs(a - b) for a, b in zip(head, expected)))
    print(f"blender {bpy.app.version_string}: {path}: {len(armature.pose.bones)} bones, "
          f"{len(reference['frames'])} frames, worst bone-head difference {worst * 1000:.3f} mm")
    return 0 if worst < 1e-3 else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
