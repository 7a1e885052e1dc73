"""Pieces shared by the sub-commands: parameter flags, progress display, writing a result folder."""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from ..pipeline import ExtractParams

PARAM_HELP = {
    "deviation": "motion measure: variance (each edge's length about its mean; robust to noise) or paper (Eq. 1)",
    "deviation_rings": "measure L_d on vertex pairs at most this many edges apart (1: the edges, as the paper)",
    "feature_radius": "tip neighbourhood, fraction of the geodesic diameter",
    "feature_tolerance": "distance between the two maps' maxima at one tip, fraction of the diameter",
    "geodesic": "method for f: heat or dijkstra",
    "contour_spacing": "contour spacing along the arcs, in mean edge lengths",
    "persistence": "fold Reeb leaves and loops shorter than this fraction of the diameter",
    "boundary_prominence": "prominence of a motion boundary, fraction of the range of contour deviation",
    "boundary_smoothing": "smoothing of the deviation profiles before peak finding, fraction of the diameter",
    "fold_maxima": "fold Reeb leaves that end at a maximum of f (1 or 0)",
    "refine_joints": "fit joint centres to the two segments' rigid motions at each motion node (1 or 0)",
    "min_piece_area": "leave out mesh pieces with less than this fraction of the surface area",
}


def add_param_flags(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("method parameters (defaults work on real data)")
    for fld in dataclasses.fields(ExtractParams):
        flag = "--" + fld.name.replace("_", "-")
        if fld.type in ("float", float):
            kind = float
        elif fld.type in ("int", int):
            kind = int
        elif fld.type in ("bool", bool):
            kind = lambda s: s.lower() in ("1", "true", "yes", "on")  # noqa: E731
        else:
            kind = str
        group.add_argument(flag, dest=fld.name, type=kind, default=None,
                           help=f"{PARAM_HELP.get(fld.name, '')} (default {fld.default})")


def params_from_args(args) -> ExtractParams:
    values = {fld.name: getattr(args, fld.name) for fld in dataclasses.fields(ExtractParams)
              if getattr(args, fld.name, None) is not None}
    return ExtractParams(**values)


class Progress:
    """Stage-by-stage progress on stderr (rich), silent with --quiet or when stderr is no terminal."""

    def __init__(self, quiet: bool):
        self.enabled = not quiet and sys.stderr.isatty()
        self.quiet = quiet
        self._status = None

    @contextmanager
    def task(self, label: str, total: int | None = None):
        """Yield ``step(stage)``, to call after each stage: a spinner that names the last stage done,
        or with ``total`` (the number of calls to come) a progress bar."""
        if not self.enabled:
            yield lambda stage: None
            return
        from rich.console import Console

        console = Console(stderr=True)
        if total is None:
            with console.status(label) as status:
                yield lambda stage: status.update(f"{label}: {stage} done")
            return
        from rich.progress import (BarColumn, MofNCompleteColumn, Progress as Bar, TextColumn,
                                   TimeElapsedColumn)

        with Bar(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                 TimeElapsedColumn(), console=console, transient=True) as bar:
            task = bar.add_task(label, total=total)
            yield lambda stage: bar.update(task, advance=1, description=f"{label}: {stage} done")

    def say(self, text: str) -> None:
        if not self.quiet:
            print(text)


def write_result(folder: Path, animation, result) -> list[str]:
    """Write skeleton.json, fields.npz and the segmentation meshes of ``result`` into ``folder``."""
    from ..render.colors import scalar_colors, segment_colors
    from ..exchange.obj import export_segmented_obj
    from ..exchange.ply import export_mesh
    from ..exchange.skeleton_json import dumps, fields_arrays, result_to_dict

    (folder / "skeleton.json").write_text(dumps(result_to_dict(result)))
    np.savez_compressed(folder / "fields.npz", **fields_arrays(result))
    rest = animation.vertices[0]
    export_mesh(folder / "segments.ply", rest, animation.faces, segment_colors(result.segments))
    export_mesh(folder / "deviation.ply", rest, animation.faces,
                scalar_colors(np.sqrt(result.deviation), cmap="Reds"))
    export_segmented_obj(folder / "segments.obj", rest, animation.faces, result.segments)
    return ["skeleton.json", "fields.npz", "segments.ply", "deviation.ply", "segments.obj"]


def summary_lines(result, out: Path, files: list[str], seconds: float) -> list[str]:
    counts = result.skeleton.counts()
    lines = [f"skeleton: {counts['nodes']} nodes ({counts['topological']} topological, "
             f"{counts['motion']} motion), {counts['edges']} edges; "
             f"{len(result.feature_points)} feature points; Reeb graph {result.reeb.counts()}",
             "time: " + ", ".join(f"{k} {v * 1000:.0f} ms" for k, v in result.timings.items())
             + f"; total {seconds:.2f} s",
             f"wrote {out}/: " + ", ".join(files)]
    lines += [f"warning: {w}" for w in result.warnings]
    return lines


def now() -> float:
    return time.perf_counter()
