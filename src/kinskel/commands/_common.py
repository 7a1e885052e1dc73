"""Pieces shared by the sub-commands: parameter flags, progress display, summaries, one-line errors."""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from contextlib import contextmanager
from pathlib import Path

from ..errors import ParameterError
from ..params import ExtractParams, Flag, Range, rule_of

PARAM_HELP = {
    "deviation": "motion measure: variance (each edge's length about its mean; robust to noise) or paper (Eq. 1)",
    "deviation_rings": "measure L_d on vertex pairs at most this many edges apart (1: the edges, as the paper)",
    "feature_radius": "tip neighbourhood, fraction of the geodesic diameter",
    "feature_tolerance": "distance between the two maps' maxima at one tip, fraction of the diameter",
    "geodesic": "method for f: heat (round level lines) or dijkstra (edge paths)",
    "contour_spacing": "contour spacing along the arcs, in mean edge lengths",
    "persistence": "fold Reeb leaves and loops shorter than this fraction of the diameter",
    "boundary_prominence": "prominence of a motion boundary, fraction of the range of contour deviation",
    "boundary_smoothing": "smoothing of the deviation profiles before peak finding, fraction of the diameter",
    "fold_maxima": "fold Reeb leaves that end at a maximum of f",
    "refine_joints": "fit joint centres to the two segments' rigid motions at each motion node",
    "articulations": "with --refine-joints: find articulations from the parts' rigid motions (at "
                     "junctions, inside segments), drop nodes whose parts do not turn, merge doubled ones",
    "min_bend": "degrees the rotation between a motion node's two parts must vary by",
    "min_piece_area": "mesh pieces with less than this fraction of the surface area join the pieces "
                      "they move with instead of getting a skeleton of their own",
}


class HelpFormatter(argparse.HelpFormatter):
    """An option's default appended to its help, once: when it has one worth saying (not None, False or
    absent) and the help does not give it already (argparse's ArgumentDefaultsHelpFormatter also
    appends "(default: None)" to options whose help says what happens without them)."""

    def _get_help_string(self, action):
        text = action.help or ""
        unsaid = action.default is None or action.default is False or action.default == argparse.SUPPRESS
        if not unsaid and "default" not in text:
            text += " (default: %(default)s)"
        return text


class RawDescriptionHelpFormatter(argparse.RawDescriptionHelpFormatter, HelpFormatter):
    """:class:`HelpFormatter` that keeps the layout of the description and epilog."""


def _flag_value(text: str):
    """A 1/0 (true/false, yes/no, on/off) flag as a bool; anything else as given, for
    :class:`~kinskel.params.ExtractParams` to reject with its one-line message."""
    word = text.strip().lower()
    return True if word in ("1", "true", "yes", "on") else False if word in ("0", "false", "no", "off") \
        else text


def add_param_flags(parser: argparse.ArgumentParser) -> None:
    """A flag per field of :class:`~kinskel.params.ExtractParams` (``--contour-spacing``...), whose
    help gives the allowed values and the default. A flag not given is absent from the parsed
    arguments (``argparse.SUPPRESS``), so the help shows the field's default only, once."""
    group = parser.add_argument_group("method parameters (defaults work on real data)")
    for fld in dataclasses.fields(ExtractParams):
        rule = rule_of(fld.name)
        if isinstance(rule, Range):
            kind, metavar = (int, "N") if rule.integer else (float, "X")
            allowed = f"{rule.describe()}; "
        elif isinstance(rule, Flag):
            kind, metavar, allowed = _flag_value, "{1,0}", ""
        else:
            kind, metavar, allowed = str, "{" + ",".join(rule.options) + "}", ""
        default = int(fld.default) if isinstance(rule, Flag) else fld.default
        group.add_argument("--" + fld.name.replace("_", "-"), dest=fld.name, type=kind, metavar=metavar,
                           default=argparse.SUPPRESS,
                           help=f"{PARAM_HELP[fld.name]} ({allowed}default {default})")


def params_from_args(args) -> ExtractParams:
    """The parameters given as flags (the others at their defaults); a bad value is a one-line
    :class:`~kinskel.errors.ParameterError` that names the flag."""
    values = {fld.name: getattr(args, fld.name) for fld in dataclasses.fields(ExtractParams)
              if hasattr(args, fld.name)}
    try:
        return ExtractParams(**values)
    except ParameterError as exc:
        raise ParameterError("--" + exc.name.replace("_", "-"), exc.value, exc.reason) from None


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
        from rich.console import Console  # rich costs 0.1 s: not for `kinskel --help` or --quiet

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


def one_line(exc: BaseException) -> str:
    """An exception's message on one line (its lines joined)."""
    return " ".join(line.strip() for line in str(exc).splitlines() if line.strip()) or type(exc).__name__
