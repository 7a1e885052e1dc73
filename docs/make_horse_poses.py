"""Write docs/horse-poses.json (the keys of docs/images/horse-reposed.png), finding the bones by where they are.

    kinskel extract ../shared/data/horse-gallop.npz -o horse-out
    python docs/make_horse_poses.py horse-out docs/horse-poses.json

Bone names come from the bones' places in the tree (``spine_2``, ``limb3_2_L``), so they change when the
skeleton's shape does. Each body part of PARTS is a point of the rest pose in fractions of its bounding box
(x across the body, y up, z from tail to head); the part's bone is the one whose midpoint at rest is nearest
to it. The rotations are about the world axes (``"axes": "world"``), so the file reads the same whatever
the joints' own axes are.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

FRAMES = 24
PARTS = {  # body part: (point in box fractions, rotation at the last frame)
    "neck": ((0.49, 0.65, 0.70), {"axis_angle": [-15, 0, 0]}),
    "head": ((0.50, 0.86, 0.82), {"axis_angle": [-25, 0, 0]}),
    "near upper foreleg": ((0.78, 0.32, 0.66), {"axis_angle": [-70, 0, 0]}),
    "near lower foreleg": ((0.77, 0.17, 0.66), {"axis_angle": [100, 0, 0]}),
    "tail": ((0.49, 0.60, 0.10), {"euler": [0, 60, 0], "order": "ZXY"}),
}


def part_bones(rig) -> list:
    """The name of the bone nearest to every part of :data:`PARTS`, in order.

    Distances are between the part's point and the bone midpoints, (J, 3) in the rest pose.
    """
    lo, hi = rig.rest_vertices.min(axis=0), rig.rest_vertices.max(axis=0)
    points = lo + np.array([point for point, _ in PARTS.values()]) * (hi - lo)  # (P, 3)
    midpoints = 0.5 * (rig.rest_positions + rig.tail_positions)                 # (J, 3)
    distances = np.linalg.norm(points[:, None] - midpoints[None], axis=2)       # (P, J)
    nearest = distances.argmin(axis=1)
    if len(set(nearest)) < len(nearest):
        raise SystemExit(f"two body parts fall on one bone: {[rig.joint_names[j] for j in nearest]}")
    diagonal = float(np.linalg.norm(hi - lo))
    for part, j, d in zip(PARTS, nearest, distances[np.arange(len(nearest)), nearest]):
        print(f"{part}: {rig.joint_names[j]} ({100 * d / diagonal:.1f}% of the diagonal away)")
    return [rig.joint_names[j] for j in nearest]


def main() -> None:
    from kinskel.result import load_result
    from kinskel.rig import build_rig

    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("out", help="the Horse's folder written by `kinskel extract`")
    parser.add_argument("json", help="the POSES.json to write")
    args = parser.parse_args()

    saved = load_result(args.out)
    rig = build_rig(saved.load_animation(), skeleton=saved.skeleton, segments=saved.segments, refine=False)
    names = part_bones(rig)
    rest = ", ".join(f'"{name}": [0, 0, 0]' for name in names)
    specs = [spec for _, spec in PARTS.values()]
    moved = ",\n      ".join(f'"{name}": {json.dumps(spec)}' for name, spec in zip(names, specs))
    with open(args.json, "w") as out:
        out.write(f'{{"frames": {FRAMES}, "fps": 24, "axes": "world",\n "keyframes": [\n'
                  f'   {{"frame": 0, "rotations": {{\n      {rest}}}}},\n'
                  f'   {{"frame": {FRAMES - 1}, "rotations": {{\n      {moved}}}}}]}}\n')
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
