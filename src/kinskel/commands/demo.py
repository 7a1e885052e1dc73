"""``kinskel demo``: the whole method on a built-in example, with its accuracy against the truth."""

from __future__ import annotations

import json
import warnings

from .._output import atomic_output_dir, check_output_dir
from ..render import render_figures
from ._common import HelpFormatter, Progress, now, summary_lines


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "demo", help="generate an example animation, extract its skeleton and score it",
        description="Generate a skeleton-driven animation (kinskel.synth), extract its kinematic "
                    "skeleton, evaluate the motion nodes against the true articulations, and write "
                    "the animation, skeleton, fields, evaluation and a picture to OUT. Needs no data "
                    "and no network.",
        formatter_class=HelpFormatter)
    p.add_argument("-o", "--output", default="kinskel-demo", help="output folder")
    p.add_argument("--shape", default="hand",
                   choices=["hand", "humanoid", "quadruped", "snake", "ring"], help="creature")
    p.add_argument("--faces", type=int, default=12000, help="target face count")
    p.add_argument("--frames", type=int, default=24, help="number of frames")
    p.add_argument("--seed", type=int, default=0, help="random seed of the motion")
    p.add_argument("--overwrite", action="store_true", help="replace an existing result in OUT")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    p.set_defaults(func=run)


def run(args) -> int:
    # scipy.sparse, scipy.optimize, numba and scipy.signal: not imported by `kinskel --help`
    from .. import result as result_folder, synth
    from ..evaluate import evaluate
    from ..pipeline import extract

    out = check_output_dir(args.output, args.overwrite)
    progress = Progress(args.quiet)
    start = now()
    with progress.task(f"demo ({args.shape})") as step:
        example = synth.generate(args.shape, faces=args.faces, frames=args.frames, seed=args.seed)
        animation = example.animation()
        step("generated")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = extract(animation, progress=step)
        scores = evaluate(result.skeleton, example.truth())
        with atomic_output_dir(out) as tmp:
            example.save(tmp / "animation.npz")
            files = ["animation.npz"] + result_folder.write_files(tmp, result, animation)
            (tmp / "evaluation.json").write_text(json.dumps(scores.to_dict(), indent=1) + "\n")
            files.append("evaluation.json")
            files += [f"figures/{p.name}" for p in render_figures(tmp, animation, result)]
    progress.say(f"example: {args.shape}, {animation.n_vertices} vertices, {animation.n_faces} faces, "
                 f"{animation.n_frames} frames")
    for line in summary_lines(result, out, files, now() - start):
        progress.say(line)
    progress.say(scores.format_table().splitlines()[-1])
    return 0
