"""``kinskel evaluate SKELETON.json TRUTH``: score an extracted skeleton against a rigged ground truth."""

from __future__ import annotations

import argparse
import json

from ..evaluate import DEFAULT_CUTOFF, DEFAULT_MIN_ANGLE, evaluate

HELP = "score a skeleton's motion nodes against the true articulations"
DESCRIPTION = """\
Match the motion nodes of SKELETON (a kinskel skeleton.json) one to one with the articulations of TRUTH
(an .npz with joints (T, J, 3) and joint_parents (J,), as `kinskel.synth` writes or the rigged sets
hold) and print, per articulation and in total, the location error in % of the frame-0 bounding-box
height -- as the paper measures it (height difference) and as 3D distance -- with recall and precision.
When TRUTH has no 'articulated' array, an articulation is a joint two of whose bones change their
angle by more than --min-angle degrees. Fitted joint centres (joint_positions) are scored too."""


def add_parser(subparsers) -> argparse.ArgumentParser:
    parser = subparsers.add_parser("evaluate", help=HELP, description=DESCRIPTION,
                                   formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("skeleton", metavar="SKELETON.json", help="the extracted skeleton")
    parser.add_argument("truth", metavar="TRUTH", help=".npz with joints and joint_parents")
    parser.add_argument("--cutoff", type=float, default=DEFAULT_CUTOFF, metavar="PERCENT",
                        help="largest distance of a match, in %% of the bbox height "
                             f"(default {DEFAULT_CUTOFF:g})")
    parser.add_argument("--height-axis", default="y", choices=["x", "y", "z", "longest"],
                        help="axis of the height error and of the normalising height (default y)")
    parser.add_argument("--min-angle", type=float, default=DEFAULT_MIN_ANGLE, metavar="DEGREES",
                        help="angle change that makes a rigged joint an articulation "
                             f"(default {DEFAULT_MIN_ANGLE:g})")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.set_defaults(func=run)
    return parser


def run(args) -> int:
    result = evaluate(args.skeleton, args.truth, cutoff=args.cutoff, height_axis=args.height_axis,
                      min_angle_deg=args.min_angle)
    if args.json:
        print(json.dumps(result.to_dict(), indent=2))
    else:
        print(result.format_table())
    return 0
