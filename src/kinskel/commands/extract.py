"""``kinskel extract INPUT -o OUT``: the kinematic skeleton of a mesh animation."""

from __future__ import annotations

import warnings
from pathlib import Path

from .. import exchange
from .._output import atomic_output_dir, check_output_dir
from ._common import HelpFormatter, Progress, add_param_flags, now, params_from_args, summary_lines


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "extract", help="compute the kinematic skeleton of a mesh animation",
        description="Compute the kinematic skeleton of a mesh animation and write OUT/skeleton.json "
                    "(nodes, edges, per-frame positions), OUT/fields.npz (per-vertex L_d, f, segment "
                    "labels) and the segmentation as meshes (segments.ply, segments.obj, "
                    "deviation.ply).",
        formatter_class=HelpFormatter)
    p.add_argument("input", help="an .npz (vertices, faces), a folder or glob of .obj/.ply/.off/.stl "
                                 "frames, a .pc2/.mdd cache (with --mesh), a .gltf/.glb, ...")
    p.add_argument("-o", "--output", help="output folder (default: INPUT's name + '-skeleton')")
    p.add_argument("--mesh", help="base mesh that gives the faces of a point cache (.pc2, .mdd)")
    p.add_argument("--fps", type=float,
                   help="sample a glTF, Alembic, FBX or .blend animation at this rate (default: a glTF "
                        "file's keys, an Alembic file's time sampling, an FBX or .blend scene's rate)")
    p.add_argument("--animation", help="name or index of the glTF animation to read")
    p.add_argument("--overwrite", action="store_true", help="replace an existing result in OUT")
    p.add_argument("--figures", action="store_true", help="also draw the figures into OUT/figures")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    add_param_flags(p)
    p.set_defaults(func=run)


def load_input(args):
    options = {k: getattr(args, k) for k in ("mesh", "fps", "animation") if getattr(args, k, None)}
    return exchange.load(args.input, **options)


def extract_into(out: Path, animation, params, figures: bool = False, progress=None):
    """Extract ``animation`` and write the result folder ``out`` atomically (nothing is left there if
    anything fails); ``progress(stage)`` is called after each stage. Returns (result, files written)."""
    # The pipeline (numba), the result folder (scipy.sparse) and the figures (matplotlib) are imported
    # when needed, so that `kinskel --help` does not wait for them.
    from .. import result as result_folder
    from ..pipeline import extract

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = extract(animation, params=params, progress=progress)
    with atomic_output_dir(out) as tmp:
        files = result_folder.write_files(tmp, result, animation)
        if figures:
            from ..render import render_figures

            files += [f"figures/{p.name}" for p in render_figures(tmp, animation, result)]
    return result, files


def run(args) -> int:
    from ..pipeline import STAGES  # numba: see extract_into

    _small_pages()
    params = params_from_args(args)
    source = Path(args.input.rstrip("/"))
    out = check_output_dir(args.output or f"{source.with_suffix('')}-skeleton", args.overwrite)
    progress = Progress(args.quiet)
    start = now()
    with progress.task(f"extracting {source.name}", total=1 + len(STAGES)) as step:
        animation = load_input(args)
        step("read")
        result, files = extract_into(out, animation, params, args.figures, progress=step)
    for line in summary_lines(result, out, files, now() - start):
        progress.say(line)
    for line in mesh_lines(result):
        progress.say(line)
    return 0


def _small_pages() -> None:
    """Ask numpy not to madvise its large arrays into transparent huge pages, unless
    ``NUMPY_MADVISE_HUGEPAGE`` says otherwise. Where the kernel compacts memory on such a fault
    (``/sys/kernel/mm/transparent_hugepage/defrag`` "madvise", a common default) and memory is
    fragmented, each fresh array of tens of MB stalls on it: on the 2-core test machine a 1M-vertex
    extraction spent 6-8 s of system time against 2.5-3 s without, and 40 fresh 48 MB arrays took
    3-5 s of CPU against 1 s."""
    import os

    import numpy as np

    setter = getattr(getattr(np, "_core", None), "multiarray", None)
    if "NUMPY_MADVISE_HUGEPAGE" not in os.environ and hasattr(setter, "_set_madvise_hugepage"):
        setter._set_madvise_hugepage(False)


def mesh_lines(result) -> list[str]:
    """Summary lines on the mesh: what was repaired, and the pieces analysed (when not one)."""
    lines = []
    if any(result.repairs.to_dict().values()):
        lines.append(f"mesh repairs: {result.repairs.describe()}")
    pieces = result.pieces
    if pieces is not None and pieces.n_pieces > 1:
        out = pieces.left_out()
        lines.append(f"mesh pieces: {pieces.n_pieces} in {pieces.n_skeletons} skeleton(s)"
                     + (f", {out['count']} left out ({out['faces']} faces)" if out["count"] else ""))
    return lines
