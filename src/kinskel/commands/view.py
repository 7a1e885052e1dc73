"""``kinskel view OUT``: one self-contained HTML file to explore a result in a browser."""

from __future__ import annotations

from pathlib import Path

from .._output import atomic_output_file, check_output_file
from ..render.figures import joint_centres
from ..render.viewer import write_viewer
from ._common import HelpFormatter, Progress, now
from .render import add_input_flags


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "view", help="write an interactive HTML viewer of a result folder",
        description="Write OUT/viewer.html: the animated mesh coloured by L_d or by segment, the "
                    "skeleton on top, a frame slider, play/pause and layer toggles. One file, its own "
                    "WebGL renderer and data inline: it opens in any browser with no network. The "
                    "animation is read from --input, else OUT/animation.npz, else the source named in "
                    "OUT/skeleton.json. The page is written to a temporary file and moved into "
                    "place once complete; an existing page is kept unless --overwrite.",
        formatter_class=HelpFormatter)
    p.add_argument("output", metavar="OUT", help="a folder written by 'kinskel extract'")
    add_input_flags(p)
    p.add_argument("-o", "--html", help="the file to write (default OUT/viewer.html)")
    p.add_argument("--fps", type=float, default=12.0, help="playback rate")
    p.add_argument("--max-mb", type=float, default=40.0,
                   help="subsample frames so that vertex data stays under this many MB")
    p.add_argument("--overwrite", action="store_true", help="replace an existing page")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..result import load_result  # scipy.sparse: not for `kinskel --help`

    out = Path(args.output)
    target = Path(args.html) if args.html else out / "viewer.html"
    check_output_file(target, args.overwrite)  # exists already, or cannot be written: before any work
    progress = Progress(args.quiet)
    start = now()
    with progress.task(f"viewer of {out.name}", total=2) as step:
        result = load_result(out)
        animation = result.load_animation(args.input, args.mesh)
        step("read")
        with atomic_output_file(target) as tmp:
            write_viewer(tmp, animation, result.deviation, result.segments, result.skeleton,
                         title=f"kinskel: {out.name}", fps=args.fps, max_bytes=args.max_mb * 1e6)
            size = tmp.stat().st_size / 1e6
        step("page")
    counts = result.skeleton.counts()
    fitted = int(joint_centres(result.skeleton)[1].sum())
    progress.say(f"skeleton: {counts['nodes']} nodes ({counts['topological']} topological, "
                 f"{counts['motion']} motion, {fitted} at fitted joint centres), {counts['edges']} edges")
    progress.say(f"wrote {target} ({size:.1f} MB, {animation.n_frames} frames; open it in a browser); "
                 f"{now() - start:.1f} s")
    return 0
