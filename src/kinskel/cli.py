"""The ``kinskel`` command line: a thin layer over the Python API.

Each sub-command lives in a module that exposes ``add_parser(subparsers)``; the parser it adds sets
``func`` to a function of the parsed arguments that returns an exit code. Errors that kinskel raises on
purpose (:class:`~kinskel.errors.KinskelError`) are printed as one line, with exit code 2; any other
exception is a bug: the command line prints it as one line too, with exit code 3 (``KINSKEL_DEBUG=1``
shows its traceback), while ``main(argv)`` called from Python with arguments lets it propagate.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from . import __version__
from .commands._common import one_line
from .errors import KinskelError

# The sub-commands in the order --help lists them: (module, the one line --help gives). Only the module
# of the command that runs is imported (the others would cost `kinskel --help` numpy, scipy and the file
# formats); tests/test_latency.py checks that each line is the one its module's parser gives.
COMMANDS = {
    "demo": ("kinskel.commands.demo",
             "generate an example animation, extract its skeleton and score it"),
    "extract": ("kinskel.commands.extract", "compute the kinematic skeleton of a mesh animation"),
    "batch": ("kinskel.commands.batch",
              "compute the skeletons of many animations, one result folder each"),
    "evaluate": ("kinskel.commands.evaluate",
                 "score a skeleton's motion nodes against the true articulations"),
    "render": ("kinskel.commands.render",
               "draw the figures of a result folder (PNG, and a GIF or MP4 with --movie)"),
    "view": ("kinskel.commands.view", "write an interactive HTML viewer of a result folder"),
    "export": ("kinskel.commands.export",
               "write the rig of an extraction result as .glb, .bvh, .fbx or .usd"),
    "pose": ("kinskel.commands.pose", "re-animate a shape with new joint rotations"),
    "blender-addon": ("kinskel.commands.blender_addon",
                      "write kinskel's Blender add-on as an extension zip"),
}
COMMAND_MODULES = tuple(module for module, _ in COMMANDS.values())


def build_parser(command: str | None = "*") -> argparse.ArgumentParser:
    """The ``kinskel`` parser. ``command``: the sub-command whose module is imported and whose parser
    is built in full; "*" (default) builds them all, None none (each is then one line of --help)."""
    parser = argparse.ArgumentParser(
        prog="kinskel",
        description="Kinematic skeletons and rigs from mesh animations.")
    parser.add_argument("--version", action="version", version=f"kinskel {__version__}")
    subparsers = parser.add_subparsers(title="commands", metavar="COMMAND")
    for name, (module, summary) in COMMANDS.items():
        if command in ("*", name):
            importlib.import_module(module).add_parser(subparsers)
        else:
            subparsers.add_parser(name, help=summary, add_help=False)
    return parser


def _command_of(argv: list[str]) -> str | None:
    """The sub-command named by ``argv`` (its first word that is not an option), None if none is."""
    first = next((word for word in argv if not word.startswith("-")), None)
    return first if first in COMMANDS else None


# The commands whose process runs one extraction: its matrix products are small (3 x 3 to k x 4 by k x 3T),
# and a second OpenBLAS thread only spins beside them on a busy core (the Horse as a whole process: 1.01
# -> 0.85 s of CPU at load ~3.5, the same skeleton). Set before numpy loads OpenBLAS; a user's own
# setting wins.
ONE_BLAS_THREAD = ("extract", "demo")


def main(argv: list[str] | None = None) -> int:
    command = _command_of(sys.argv[1:] if argv is None else argv)
    if argv is None and command in ONE_BLAS_THREAD and "numpy" not in sys.modules:
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    parser = build_parser(command)
    args = parser.parse_args(argv)
    if not hasattr(args, "func"):
        parser.print_help()
        return 1
    try:
        return int(args.func(args) or 0)
    except KinskelError as exc:
        print(f"kinskel: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("kinskel: interrupted", file=sys.stderr)
        return 130
    except MemoryError:
        print("kinskel: error: out of memory", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - a bug: still one line on the command line
        if argv is not None or os.environ.get("KINSKEL_DEBUG"):
            raise  # called from Python (tests, scripts) or asked to: the traceback is wanted
        print(f"kinskel: internal error: {type(exc).__name__}: {one_line(exc)} (a bug in kinskel; "
              "KINSKEL_DEBUG=1 shows the traceback)", file=sys.stderr)
        return 3


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
