"""``kinskel evaluate SKELETON.json|OUT TRUTH``: score an extracted skeleton against a rigged ground truth."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

HELP = "score a skeleton's motion nodes against the true articulations"
DESCRIPTION = """\
Match the motion nodes of SKELETON (a kinskel skeleton.json, or the folder `kinskel extract` wrote it
in) one to one with the articulations of TRUTH (an .npz with joints (T, J, 3) and joint_parents (J,), as
`kinskel.synth` writes or the rigged sets hold) and print, per articulation and in total, the location error in % of the frame-0 bounding-box
height -- as the paper measures it (height difference) and as 3D distance -- with recall and precision.
When TRUTH has no 'articulated' array, an articulation is a joint two of whose bones change their
angle by more than --min-angle degrees. Fitted joint centres (joint_positions) are scored too."""


class EvaluateDefault:
    """A default of :mod:`kinskel.evaluate` (``name``), read only when the help prints it or the command
    runs: that module imports scipy.optimize, a third of a second that ``kinskel --help`` need not wait."""

    def __init__(self, name: str):
        self.name = name

    def value(self) -> float:
        from .. import evaluate

        return getattr(evaluate, self.name)

    def __str__(self) -> str:
        return f"{self.value():g}"


def _given(value):
    return value.value() if isinstance(value, EvaluateDefault) else value


def add_parser(subparsers) -> argparse.ArgumentParser:
    parser = subparsers.add_parser("evaluate", help=HELP, description=DESCRIPTION,
                                   formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("skeleton", metavar="SKELETON.json",
                        help="the extracted skeleton, or the result folder that holds it")
    parser.add_argument("truth", metavar="TRUTH", help=".npz with joints and joint_parents")
    parser.add_argument("--cutoff", type=float, default=EvaluateDefault("DEFAULT_CUTOFF"),
                        metavar="PERCENT", help="largest distance of a match, in %% of the bbox height "
                                                "(default %(default)s)")
    parser.add_argument("--height-axis", default="y", choices=["x", "y", "z", "longest"],
                        help="axis of the height error and of the normalising height (default y)")
    parser.add_argument("--min-angle", type=float, default=EvaluateDefault("DEFAULT_MIN_ANGLE"),
                        metavar="DEGREES", help="angle change that makes a rigged joint an articulation "
                                                "(default %(default)s)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.set_defaults(func=run)
    return parser


def run(args) -> int:
    from ..evaluate import evaluate  # see EvaluateDefault
    from ..result import load_result  # scipy.sparse: not for `kinskel --help` either

    skeleton = load_result(args.skeleton).skeleton if Path(args.skeleton).is_dir() else args.skeleton
    result = evaluate(skeleton, args.truth, cutoff=_given(args.cutoff), height_axis=args.height_axis,
                      min_angle_deg=_given(args.min_angle))
    if args.json:
        print(json.dumps(result.to_dict(), indent=2))
    else:
        print(result.format_table())
    return 0
