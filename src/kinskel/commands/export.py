"""``kinskel export OUT --format glb|bvh|fbx|usd``: the rig of an extraction result as glTF 2.0 binary, BVH,
FBX (through Blender) or UsdSkel."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..exchange import RIG_WRITERS

DESCRIPTION = """\
Build the rig of the animation that `kinskel extract` read into OUT (its skeleton.json names the input
file; --input reads another copy): a joint per skeleton edge, rooted at the most central node of the
largest rigid body (edges joined at topological nodes; see kinskel.rig.hierarchy), a kinematic chain
(the root moves rigidly, every other joint only rotates about a pivot its parent carries; pivots and
rotations fitted to the animation; --free-bones: every bone its own rigid motion), skin weights
blended across the motion boundaries and fitted to the animation (at most 4 per vertex). Joints are
oriented along their bones (Y toward the bone's end, X its bend axis) and named by place in the tree
(root, spine_K, limbN_K, with _L/_R where the shape is mirror-symmetric); --helper-bones K adds up to
K joints (helper_1..) where the residual is largest, fitted with the rest (auto: those the data needs). Write it as a .glb (mesh,
skin, animation; Blender, three.js and game engines load it), a .bvh (the skeleton's motion alone), an
.fbx (armature, skin, baked animation, for Unity, Unreal and Maya; made by Blender's bpy) or a
.usd/.usda/.usdc/.usdz (UsdSkel; needs usd-core), and print how well the rig reproduces the
animation. The .glb of a glTF or FBX input with UVs is drawn on the file's own vertices, with its UVs and
materials (OUT/uvs.npz)."""


def add_rig_flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--input", help="read the animation from here instead of skeleton.json's source")
    parser.add_argument("--mesh", help="base mesh that gives the faces of a point cache (.pc2, .mdd)")
    parser.add_argument("--free-bones", dest="chain", action="store_false",
                        help="every bone its own rigid motion (joints may drift from their parents; "
                             "the default is a kinematic chain: joints only rotate, offsets constant)")
    parser.add_argument("--no-refine", dest="refine", action="store_false",
                        help="keep the blended segmentation as skin weights (no least-squares fit)")
    parser.add_argument("--smoothing", type=int, default=16,
                        help="averaging steps of the segment indicators (width of the blend, in rings)")
    parser.add_argument("--helper-bones", type=_count, default=0, metavar="K",
                        help="add up to K helper bones where the skeleton's parts cannot explain the surface "
                             "(a skirt, a belly), named helper_1.., each a joint under the bone it moves "
                             "with (default 0); 'auto': as many (up to 4) as the data shows a need for, "
                             "each kept only if it explains a set share of what a skeleton bone does")
    parser.add_argument("--pivots", choices=("determined", "fitted", "centres"), default="determined",
                        help="the chain's joints: fitted with the turns along the directions their motion "
                             "determines (default; a hinge's pivot keeps the skeleton's place along its axis), "
                             "in every direction (the lowest error; a pivot may leave its joint), or held at "
                             "the extraction's fitted joint centres (joints at the limbs' pivots, at a higher "
                             "error)")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing output")


def _count(text: str) -> int:
    """An integer >= 0 (or ``auto``) from the command line, or a one-line error."""
    if text == "auto":
        return text
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0 or 'auto', got {text!r}")
    return value


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("export", help="write the rig of an extraction result as .glb, .bvh, .fbx or .usd",
                              description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("out", metavar="OUT", help="a folder written by `kinskel extract`")
    p.add_argument("--format", choices=[suffix[1:] for suffix in RIG_WRITERS], default="glb",
                   help="file format (default glb)")
    p.add_argument("-o", "--output", help="file to write (default OUT/rig.FORMAT)")
    add_rig_flags(p)
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    p.set_defaults(func=run)


def load_rig(args):
    """The animation and the :class:`~kinskel.rig.Rig` of the extraction result in ``args.out``."""
    from ..result import load_result
    from ..rig import build_rig

    saved = load_result(args.out)
    animation = saved.load_animation(args.input, getattr(args, "mesh", None))
    rig = build_rig(animation, skeleton=saved.skeleton, segments=saved.segments, refine=args.refine,
                    smoothing=args.smoothing, chain=getattr(args, "chain", True),
                    helper_bones=getattr(args, "helper_bones", 0), pivots=getattr(args, "pivots", "determined"))
    return animation, rig


def run(args) -> int:
    from .._output import atomic_output_file, check_output_file
    from ..result import load_result
    from ..rig import reconstruction_error

    target = check_output_file(args.output or Path(args.out) / f"rig.{args.format}", args.overwrite)
    animation, rig = load_rig(args)
    # only the glb carries the input's UVs and materials (the result folder's uvs.npz) so far
    uvs = load_result(args.out).uvs() if args.format == "glb" else None
    with atomic_output_file(target) as tmp:
        RIG_WRITERS[f".{args.format}"](rig, tmp, **({"uvs": uvs} if uvs is not None else {}))
    if not args.quiet:
        error = reconstruction_error(rig, animation.vertices)
        helpers = f" ({rig.helpers} helper bone{'s' if rig.helpers > 1 else ''})" if rig.helpers else ""
        print(f"rig: {rig.n_joints} joints{helpers}, {rig.n_frames} frames; skinning error RMS {error['rms']:.3f}% "
              f"max {error['max']:.3f}% of the bbox diagonal; {rig.timings['total']:.2f} s")
        for note in rig.notes:
            print(f"note: {note}")
        print(f"wrote {target}")
    return 0
