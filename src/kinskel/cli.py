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

# Modules that define sub-commands, in the order --help lists them.
COMMAND_MODULES = (
    "kinskel.commands.demo",
    "kinskel.commands.extract",
    "kinskel.commands.batch",
    "kinskel.commands.evaluate",
    "kinskel.commands.render",
    "kinskel.commands.view",
    "kinskel.commands.export",
    "kinskel.commands.pose",
    "kinskel.commands.blender_addon",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="kinskel",
        description="Kinematic skeletons and rigs from mesh animations.")
    parser.add_argument("--version", action="version", version=f"kinskel {__version__}")
    subparsers = parser.add_subparsers(title="commands", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).add_parser(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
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
