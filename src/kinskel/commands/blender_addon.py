"""``kinskel blender-addon -o kinskel.zip``: the Blender extension that rigs the active object with kinskel."""

from __future__ import annotations

import zipfile
from pathlib import Path

from .. import __version__

ADDON = Path(__file__).resolve().parents[1] / "exchange" / "_blender_addon.py"

MANIFEST = """\
schema_version = "1.0.0"
id = "kinskel"
version = "{version}"
name = "kinskel"
tagline = "Rig an animated mesh with the kinematic skeleton kinskel extracts"
maintainer = "kinskel"
type = "add-on"
blender_version_min = "4.2.0"
license = ["SPDX:MIT"]

[permissions]
files = "Write the sampled frames and read the rig in a temporary folder"
"""

DESCRIPTION = """\
Write a Blender extension (Blender 4.2 and later; Edit > Preferences > Get Extensions > Install from
Disk). Its Object > Extract Rig (kinskel) samples the active object's evaluated mesh over the scene's
frame range, runs `kinskel extract` and `kinskel export` (the executable set in the add-on's preferences,
else kinskel on PATH) and rigs the object itself: an armature with the bones and their keyframes, a vertex
group per bone and an Armature modifier, the object's UVs and materials kept."""


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("blender-addon", help="write kinskel's Blender add-on as an extension zip",
                              description=DESCRIPTION)
    p.add_argument("-o", "--output", default="kinskel.zip", help="the zip to write (default kinskel.zip)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing zip")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    p.set_defaults(func=run)


def write_addon(path) -> Path:
    """Write the add-on's extension zip (``blender_manifest.toml`` and ``__init__.py``) to ``path``."""
    path = Path(path)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("blender_manifest.toml", MANIFEST.format(version=__version__))
        archive.writestr("__init__.py", ADDON.read_text(encoding="utf-8"))
    return path


def run(args) -> int:
    from .._output import atomic_output_file, check_output_file

    target = check_output_file(args.output, args.overwrite)
    with atomic_output_file(target) as tmp:
        write_addon(tmp)
    if not args.quiet:
        print(f"wrote {target}: install it in Blender from Edit > Preferences > Get Extensions > Install "
              "from Disk")
    return 0
