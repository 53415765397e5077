"""Blender's own BVH importer reads Kamae's BVH exports, and the ten joints land where
`kamae-builder bvh --joints-json` puts them.

Run inside Blender (the script fails with exit code 1 on any miss):

    blender -b --factory-startup -noaudio --python-exit-code 1 \
        --python tests/blender/check_bvh.py -- [--tolerance-mm MM] A.bvh A.json [B.bvh B.json ...]

For every pair it imports the BVH file into an empty scene with the options below, steps through
every frame, and compares each joint site's world position with the reference, with no fitted
alignment: (x, y, z) in Kamae is (x, z, -y) in Blender, and BVH frame i is scene frame 1 + i.
"""

import builtins
import json
import sys

import bpy

# Debian's Blender 3.4 runs on Python 3.11, and its BVH importer still opens files with mode
# "rU"; Python 3.11 rejects the "U" ("invalid mode"). Drop it: universal newlines are the
# default of text mode anyway.
_builtin_open = builtins.open


def _open_without_u(file, mode="r", *args, **kwargs):
    if isinstance(mode, str) and "U" in mode:
        mode = mode.replace("U", "")
    return _builtin_open(file, mode, *args, **kwargs)


builtins.open = _open_without_u


def parse_args(argv):
    args = argv[argv.index("--") + 1 :] if "--" in argv else []
    tolerance_mm = 1.0
    if args[:1] == ["--tolerance-mm"]:
        tolerance_mm = float(args[1])
        args = args[2:]
    if not args or len(args) % 2:
        raise SystemExit("expected pairs of BVH and joints JSON files after --")
    return tolerance_mm, list(zip(args[0::2], args[1::2]))


def check(bvh_path, json_path, tolerance_mm):
    """The worst distance in millimetres, and where it was."""
    with _builtin_open(json_path, encoding="utf-8") as f:
        reference = json.load(f)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_anim.bvh(
        filepath=bvh_path,
        global_scale=0.01,
        axis_forward="-Z",
        axis_up="Y",
        rotate_mode="NATIVE",
        frame_start=1,
        use_fps_scale=False,
    )
    armatures = [o for o in bpy.context.scene.objects if o.type == "ARMATURE"]
    if len(armatures) != 1:
        raise SystemExit(f"{bvh_path}: expected one armature, found {len(armatures)}")
    armature = armatures[0]
    scene = bpy.context.scene
    worst = (0.0, None)
    for i, frame in enumerate(reference["frames"]):
        scene.frame_set(1 + i)
        for site, expected in frame["joints"].items():
            where = reference["sites"][site]
            bone = armature.pose.bones.get(where["joint"])
            if bone is None:
                raise SystemExit(f"{bvh_path}: Blender made no bone {where['joint']!r} ({site})")
            local = bone.head if where["end"] == "head" else bone.tail
            p = armature.matrix_world @ local
            kamae = (p.x, p.z, -p.y)
            distance_mm = 1000.0 * sum((a - b) ** 2 for a, b in zip(kamae, expected)) ** 0.5
            if distance_mm > worst[0]:
                worst = (distance_mm, f"frame {i} (pose {frame['pose']}), {site} at {where['joint']}")
    frames = len(reference["frames"])
    verdict = "ok" if worst[0] <= tolerance_mm else "MISS"
    print(f"{verdict}: {bvh_path}: {frames} frames x 10 joints, worst {worst[0]:.4f} mm ({worst[1]})")
    return worst[0] <= tolerance_mm


def main():
    tolerance_mm, pairs = parse_args(sys.argv)
    results = [check(bvh, js, tolerance_mm) for bvh, js in pairs]
    failed = results.count(False)
    print(f"blender check: {len(results) - failed} of {len(results)} files within {tolerance_mm} mm")
    if failed:
        # With --python-exit-code 1 an uncaught exception makes Blender exit with 1.
        raise SystemExit(1)


main()
