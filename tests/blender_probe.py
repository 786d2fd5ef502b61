"""Run by tests in a subprocess: import a BVH with Blender's importer, print joint world positions as JSON.

A separate process because bpy is built against numpy 1.x: importing it next to the project's numpy 2 prints
errors and could crash the test process. Usage: python blender_probe.py FILE.bvh SCALE FRAMES JOINT...
"""
import json
import sys

import bpy


def main() -> None:
    path, scale, frames, names = sys.argv[1], float(sys.argv[2]), int(sys.argv[3]), sys.argv[4:]
    bpy.ops.wm.read_factory_settings(use_empty=True)
    result = bpy.ops.import_anim.bvh(filepath=path, global_scale=scale, axis_forward="-Z", axis_up="Y",
                                     rotate_mode="NATIVE", use_fps_scale=False, frame_start=1,
                                     update_scene_duration=True)
    if result != {"FINISHED"}:
        sys.exit(f"Blender could not import {path}: {result}")
    arm = next(o for o in bpy.context.scene.objects if o.type == "ARMATURE")
    out = []
    for f in range(frames):
        bpy.context.scene.frame_set(f + 1)
        out.append([list(arm.matrix_world @ arm.pose.bones[n].head) for n in names])
    print("POSITIONS " + json.dumps(out))


main()
