"""``kinskel render OUT``: the figures (and with ``--movie`` an animated GIF) of a result folder."""

from __future__ import annotations

import argparse
import dataclasses
import warnings
from pathlib import Path

import numpy as np

from ._common import Progress, now


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "render", help="draw the figures of a result folder (PNG, and a GIF with --movie)",
        description="Draw the figures of a folder written by 'kinskel extract' into OUT/figures/: L_d, "
                    "feature points and level lines of f, motion boundaries, the skeleton, the "
                    "segmentation and a strip of frames. Rendering is offscreen (matplotlib's Agg), so "
                    "it needs no display. The animation is read from --input, else OUT/animation.npz, "
                    "else the source named in OUT/skeleton.json.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("output", metavar="OUT", help="a folder written by 'kinskel extract'")
    add_input_flags(p)
    p.add_argument("--movie", action="store_true", help="also write OUT/figures/movie.gif")
    p.add_argument("--fps", type=float, default=12.0, help="frames per second of the movie")
    p.add_argument("--frames", type=lambda s: [int(t) for t in s.split(",") if t.strip()],
                   help="frames of the strip figure, comma-separated (default: 5 distinct poses)")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    p.set_defaults(func=run)


def add_input_flags(p) -> None:
    p.add_argument("-i", "--input", help="the animation OUT was extracted from (any format 'kinskel "
                                         "extract' reads)")
    p.add_argument("--mesh", help="base mesh that gives the faces of a point cache (.pc2, .mdd)")


def find_input(out: Path, doc: dict, given: str | None) -> str:
    """The animation of a result folder: ``given``, else OUT/animation.npz, else the recorded source."""
    from ..errors import InputError

    if given:
        return given
    if (out / "animation.npz").is_file():
        return str(out / "animation.npz")
    source = (doc.get("input") or {}).get("source")
    if source and Path(source).exists():
        return str(source)
    raise InputError(f"{out}: cannot find the animation (recorded source: {source!r}); "
                     "pass it with --input")


def load_output(out, given_input: str | None = None, mesh: str | None = None,
                contours: bool = True):
    """Read a result folder back: the animation, and an ExtractionResult-like object.

    The skeleton and per-vertex fields are those saved in the folder. With ``contours``, the extraction
    is re-run with the saved parameters (it is fast) for what the folder does not hold: the Reeb graph's
    contours and which of them are the motion boundaries.

    Returns
    -------
    animation : Animation
    result : ExtractionResult (or a SimpleNamespace with skeleton, deviation, f, segments,
        feature_points when ``contours`` is False)
    doc : dict, skeleton.json
    """
    from types import SimpleNamespace

    from ..errors import FormatError, InputError
    from ..exchange import load
    from ..exchange.skeleton_json import load_skeleton
    from ..pipeline import ExtractParams, extract

    out = Path(out)
    if not out.is_dir():
        raise InputError(f"{out}: no such folder")
    skeleton, doc = load_skeleton(out / "skeleton.json")
    try:
        with np.load(out / "fields.npz") as data:
            fields = {key: data[key] for key in data.files}
    except FileNotFoundError:
        raise FormatError(f"{out}/fields.npz: no such file") from None
    source = find_input(out, doc, given_input)
    animation = load(source, **({"mesh": mesh} if mesh else {}))
    n = len(fields["deviation"])
    if animation.n_vertices != n:
        raise InputError(f"{source}: has {animation.n_vertices} vertices, but the result in {out} was "
                         f"computed on {n}; pass the right animation with --input")
    saved = dict(skeleton=skeleton, deviation=fields["deviation"], f=fields["f"],
                 segments=fields["segments"].astype(np.int64),
                 feature_points=fields["feature_points"].astype(np.int64))
    if not contours:
        return animation, SimpleNamespace(**saved), doc
    known = {fld.name for fld in dataclasses.fields(ExtractParams)}
    params = ExtractParams(**{k: v for k, v in (doc.get("parameters") or {}).items() if k in known})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = extract(animation, params=params)
    if len(result.boundaries) != len(skeleton.motion_nodes):
        warnings.warn(f"{out}: re-running the extraction found {len(result.boundaries)} motion "
                      f"boundaries, the saved skeleton has {len(skeleton.motion_nodes)} motion nodes "
                      "(the figure of the boundaries shows the re-run's)", stacklevel=2)
    result = dataclasses.replace(result, skeleton=skeleton, deviation=saved["deviation"], f=saved["f"],
                                 segments=saved["segments"])
    return animation, result, doc


def run(args) -> int:
    from ..render import render_figures
    from ..render.movie import render_movie

    out = Path(args.output)
    progress = Progress(args.quiet)
    start = now()
    with progress.task(f"rendering {out.name}") as step:
        animation, result, _ = load_output(out, args.input, args.mesh)
        step("read and contours")
        files = render_figures(out, animation, result, frames=args.frames)
        step("figures")
        if args.movie:
            files.append(render_movie(out / "figures" / "movie.gif", animation, result, fps=args.fps,
                                      progress=lambda k, total: step(f"movie frame {k}/{total}")))
    progress.say(f"wrote {out}/figures/: " + ", ".join(p.name for p in files)
                 + f"; {now() - start:.1f} s")
    return 0
