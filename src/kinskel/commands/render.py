"""``kinskel render OUT``: the figures (and with ``--movie`` a GIF or MP4 movie) of a result folder."""

from __future__ import annotations

import argparse
import dataclasses
import warnings
from pathlib import Path

import numpy as np

from ..render.movie import MOVIE_FORMATS
from ..pipeline import STAGES
from ._common import Progress, now

MAX_MOVIE_FRAMES = 200
"""Longer sequences are subsampled evenly to this many movie frames."""


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "render", help="draw the figures of a result folder (PNG, and a GIF or MP4 with --movie)",
        description="Draw the figures of a folder written by 'kinskel extract' into OUT/figures/: L_d, "
                    "feature points and level lines of f, motion boundaries, the skeleton (through "
                    "its fitted joint centres), the segmentation and a strip of frames. Rendering is "
                    "offscreen (matplotlib's Agg), so it needs no display. The animation is read from "
                    "--input, else OUT/animation.npz, else the source named in OUT/skeleton.json. "
                    "The files are written to a temporary folder and moved into OUT/figures/ once "
                    "all are complete; existing figures are kept unless --overwrite.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("output", metavar="OUT", help="a folder written by 'kinskel extract'")
    add_input_flags(p)
    p.add_argument("--movie", action="store_true",
                   help="also write a movie of every frame, OUT/figures/movie.gif (or .mp4)")
    p.add_argument("--movie-format", choices=MOVIE_FORMATS, default=None,
                   help="format of the movie (implies --movie; default gif). MP4 (H.264) needs "
                        "imageio-ffmpeg: pip install 'kinskel[video]'")
    p.add_argument("--fps", type=float, default=12.0, help="frames per second of the movie")
    p.add_argument("--frames", type=lambda s: [int(t) for t in s.split(",") if t.strip()],
                   help="frames of the strip figure, comma-separated (default: 5 distinct poses)")
    p.add_argument("--overwrite", action="store_true", help="replace existing figures in OUT/figures/")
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
                contours: bool = True, progress=None):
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

    ``progress`` (callable(stage), optional) is called once the files are read, then after each stage
    of the re-run (see :data:`kinskel.pipeline.STAGES`).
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
    if progress is not None:
        progress("read")
    if not contours:
        return animation, SimpleNamespace(**saved), doc
    known = {fld.name for fld in dataclasses.fields(ExtractParams)}
    params = ExtractParams(**{k: v for k, v in (doc.get("parameters") or {}).items() if k in known})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = extract(animation, params=params, progress=progress)
    if len(result.boundaries) != len(skeleton.motion_nodes):
        warnings.warn(f"{out}: re-running the extraction found {len(result.boundaries)} motion "
                      f"boundaries, the saved skeleton has {len(skeleton.motion_nodes)} motion nodes "
                      "(the figure of the boundaries shows the re-run's)", stacklevel=2)
    result = dataclasses.replace(result, skeleton=skeleton, deviation=saved["deviation"], f=saved["f"],
                                 segments=saved["segments"])
    return animation, result, doc


def _recorded_frames(out: Path) -> int:
    """The number of frames skeleton.json records (0 when it cannot be read: load_output says why)."""
    import json

    try:
        return int(json.loads((out / "skeleton.json").read_text()).get("frames") or 0)
    except (OSError, ValueError, AttributeError):
        return 0


def existing_outputs(paths, overwrite: bool) -> None:
    """Fail (before any work) when one of ``paths`` exists and ``overwrite`` is not set."""
    from ..errors import OutputError

    existing = [Path(p) for p in paths if Path(p).exists()]
    if existing and not overwrite:
        more = f" and {len(existing) - 1} more" if len(existing) > 1 else ""
        raise OutputError(f"{existing[0]}{more}: already there; pass --overwrite to replace")


def run(args) -> int:
    from .._output import atomic_output_dir, check_output_dir
    from ..render.figures import FIGURES, draw_figures, joint_centres
    from ..render.movie import render_movie, require_encoder

    out = Path(args.output)
    figures = out / "figures"
    movie_format = args.movie_format or ("gif" if args.movie else None)
    movie = f"movie.{movie_format}" if movie_format else None
    if movie_format:
        require_encoder(movie_format)
    targets = [f"{stem}.png" for stem in FIGURES] + ([movie] if movie else [])
    existing_outputs([figures / name for name in targets], args.overwrite)
    check_output_dir(figures, overwrite=True)  # writable (the existing files are checked above)
    progress = Progress(args.quiet)
    start = now()
    seconds = {}
    movie_steps = min(_recorded_frames(out), MAX_MOVIE_FRAMES) if movie else 0
    with progress.task(f"rendering {out.name}", total=1 + len(STAGES) + len(FIGURES) + movie_steps) \
            as step:
        animation, result, _ = load_output(out, args.input, args.mesh, progress=step)
        seconds["read and contours"] = now() - start
        with atomic_output_dir(figures) as tmp:
            mark = now()
            files = draw_figures(tmp, animation, result, frames=args.frames, progress=step)
            seconds["figures"] = now() - mark
            if movie:
                mark = now()
                files.append(render_movie(tmp / movie, animation, result, fps=args.fps, fmt=movie_format,
                                          max_frames=MAX_MOVIE_FRAMES,
                                          progress=lambda k, total: step(f"movie frame {k}/{total}")))
                seconds["movie"] = now() - mark
    counts = result.skeleton.counts()
    fitted = int(joint_centres(result.skeleton)[1].sum())
    progress.say(f"skeleton: {counts['nodes']} nodes ({counts['topological']} topological, "
                 f"{counts['motion']} motion, {fitted} at fitted joint centres), {counts['edges']} edges; "
                 f"{animation.n_frames} frames")
    progress.say("time: " + ", ".join(f"{k} {v:.1f} s" for k, v in seconds.items())
                 + f"; total {now() - start:.1f} s")
    progress.say(f"wrote {figures}/: " + ", ".join(p.name for p in files))
    return 0
