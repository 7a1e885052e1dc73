"""``kinskel render OUT``: the figures (and with ``--movie`` a GIF or MP4 movie) of a result folder."""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

from .._output import atomic_output_dir, check_output_dir
from ..errors import OutputError
from ..render.figures import FIGURES, draw_figures, joint_centres
from ..render.movie import MOVIE_FORMATS, render_movie, require_encoder
from ._common import HelpFormatter, Progress, now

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
        formatter_class=HelpFormatter)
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


def with_contours(saved, animation, progress=None):
    """The ExtractionResult the figures are drawn from: the skeleton and per-vertex fields saved in the
    result folder ``saved`` (a :class:`~kinskel.result.SavedResult`), and what the folder does not
    hold, the Reeb graph's contours and which of them are the motion boundaries, from re-running the
    extraction of ``animation`` with the saved parameters (it is fast). Warns when the re-run finds
    another number of boundaries than the saved skeleton has motion nodes. ``progress(stage)`` is
    called after each stage of the re-run."""
    from ..pipeline import extract  # numba, scipy.signal: not for `kinskel --help`

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = extract(animation, params=saved.params, progress=progress)
    motion_nodes = len(saved.skeleton.motion_nodes)
    if len(result.boundaries) != motion_nodes:
        warnings.warn(f"{saved.folder}: re-running the extraction found {len(result.boundaries)} motion "
                      f"boundaries, the saved skeleton has {motion_nodes} motion nodes "
                      "(the figure of the boundaries shows the re-run's)", stacklevel=2)
    return dataclasses.replace(result, skeleton=saved.skeleton, deviation=saved.deviation, f=saved.f,
                               segments=saved.segments)


def existing_outputs(paths, overwrite: bool) -> None:
    """Fail (before any work) when one of ``paths`` exists and ``overwrite`` is not set."""
    existing = [Path(p) for p in paths if Path(p).exists()]
    if existing and not overwrite:
        more = f" and {len(existing) - 1} more" if len(existing) > 1 else ""
        raise OutputError(f"{existing[0]}{more}: already there; pass --overwrite to replace")


def run(args) -> int:
    from ..pipeline import STAGES  # numba: see with_contours
    from ..result import load_result  # scipy.sparse: not for `kinskel --help` either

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
    saved = load_result(out)
    movie_steps = min(saved.n_frames, MAX_MOVIE_FRAMES) if movie else 0
    with progress.task(f"rendering {out.name}", total=1 + len(STAGES) + len(FIGURES) + movie_steps) \
            as step:
        animation = saved.load_animation(args.input, args.mesh)
        step("read")
        result = with_contours(saved, animation, progress=step)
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
