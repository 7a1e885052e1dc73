"""``kinskel pose OUT POSES.json -o NEW``: re-animate a shape with new joint rotations (paper Fig. 7)."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ..animation import Animation
from ..errors import InputError
from ..exchange import RIG_WRITERS, WRITERS, frames
from .export import add_rig_flags, load_rig

DESCRIPTION = """\
Re-animate the shape of an extraction result OUT with keyframed joint rotations and write the new mesh
animation. POSES.json:

  {"frames": 48,                      (optional; default: the last keyframe + 1)
   "fps": 24,                         (optional)
   "relative": false,                 (true: add the rotations to the recovered motion)
   "axes": "local",                   ("world": rotations about the world axes)
   "keyframes": [
     {"frame": 0,  "rotations": {"limb1_2": {"axis_angle": [30, 0, 0]}}},
     {"frame": 47, "rotations": {"3": {"euler": [10, 0, 45], "order": "ZXY"}},
      "root_translation": [0, 0.1, 0]}]}

Joints are named as `kinskel export` writes them (root, spine_K, limbN_K with _L/_R where the shape is
mirror-symmetric; or given by index); rotations are relative to the parent bone, from the rest pose
(frame 0), about the joint's own axes (Y along the bone, X the axis it bent about in the animation, so
[a, 0, 0] bends it), in degrees: axis_angle is the axis times the angle, or {"axis": [...], "angle": a},
or Euler angles with scipy's order string. Between keys a joint is
slerped; a joint never keyed stays at rest. NEW's extension picks the format: .npz, .pc2, .mdd, .glb
(the re-posed rig), .bvh; anything else is a folder of frames (--frame-format)."""


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("pose", help="re-animate a shape with new joint rotations",
                              description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("out", metavar="OUT", help="a folder written by `kinskel extract`")
    p.add_argument("poses", metavar="POSES.json", help="keyframes of joint rotations")
    p.add_argument("-o", "--output", required=True, metavar="NEW", help="the new animation")
    p.add_argument("--frame-format", default="obj", choices=("obj", "ply", "off", "stl"),
                   help="format of the frames when NEW is a folder (default obj)")
    add_rig_flags(p)
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    p.set_defaults(func=run)


def read_poses(path) -> dict:
    from ..exchange.skeleton_json import read_json

    path = Path(path)
    doc = read_json(path, InputError)
    if isinstance(doc, list):
        doc = {"keyframes": doc}
    if not isinstance(doc, dict) or not isinstance(doc.get("keyframes"), list) or not doc["keyframes"]:
        raise InputError(f"{path}: needs a non-empty \"keyframes\" list")
    return doc


def write_animation(animation, rig, transforms, target: Path, frame_format: str) -> list:
    """Write the posed ``animation`` (or, for a rig format, ``rig`` moved by ``transforms``) to
    ``target``, by its extension (:data:`kinskel.exchange.WRITERS`, :data:`~kinskel.exchange.RIG_WRITERS`);
    any other name is a folder of frames. Returns the paths written."""
    suffix = target.suffix.lower()
    if suffix in RIG_WRITERS:
        RIG_WRITERS[suffix](rig, target, transforms=transforms, times=animation.times)
    elif suffix in WRITERS:
        WRITERS[suffix](animation, target)
    else:
        return frames.export(animation, target, format=frame_format)
    return [target]


def run(args) -> int:
    from ..rig import keyframe_rotations, pose_transforms, skin

    from .._output import atomic_output_dir, atomic_output_file, check_output_dir, check_output_file

    target = Path(args.output)
    as_file = target.suffix.lower() in WRITERS or target.suffix.lower() in RIG_WRITERS
    if as_file:
        check_output_file(target, args.overwrite)
    else:
        check_output_dir(target, args.overwrite, marker=None)
    doc = read_poses(args.poses)
    _, rig = load_rig(args)
    try:
        rotations, translations = keyframe_rotations(rig, doc["keyframes"], doc.get("frames"),
                                                     relative=bool(doc.get("relative", False)),
                                                     axes=doc.get("axes", "local"))
    except (ValueError, KeyError, TypeError) as exc:
        raise InputError(f"{args.poses}: {exc}") from None
    transforms = pose_transforms(rig, rotations, translations)
    vertices = skin(rig.rest_vertices, rig.indices, rig.weights, transforms)
    fps = float(doc.get("fps", 24.0))
    animation = Animation(vertices.astype(np.float32), rig.faces, source=str(args.poses),
                          times=np.arange(len(vertices)) / fps)
    atomic = atomic_output_file if as_file else atomic_output_dir
    with atomic(target) as tmp:
        written = write_animation(animation, rig, transforms, tmp, args.frame_format)
    if not args.quiet:
        print(f"posed {rig.n_joints} joints over {len(vertices)} frames; wrote "
              f"{target if len(written) == 1 else f'{len(written)} frames to {target}/'}")
    return 0
