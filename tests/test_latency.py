"""A command line that answers at once: what `kinskel --help`, argument errors and an extraction import,
and the numpy replacements of scipy.signal.find_peaks and scipy.ndimage.gaussian_filter1d."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from kinskel.boundaries import prominent_peaks, smooth_profile

SRC = str(Path(__file__).resolve().parents[1] / "src")
HEAVY = ("numba", "scipy.signal", "scipy.ndimage", "matplotlib", "trimesh", "rich", "kinskel.pipeline")


def _imported_after(code: str) -> tuple[set, str]:
    """The modules of HEAVY (and numpy) that a fresh interpreter has imported after running ``code``."""
    script = (f"import sys\nsys.path.insert(0, {SRC!r})\n{code}\n"
              f"print('MODULES', *(m for m in {HEAVY + ('numpy',)!r} if m in sys.modules))")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    last = proc.stdout.splitlines()[-1].split() if proc.stdout.strip() else []
    assert last[:1] == ["MODULES"], proc.stdout + proc.stderr
    return set(last[1:]), proc.stderr


def test_top_level_help_imports_no_numpy():
    found, err = _imported_after("import kinskel.cli\ntry:\n    kinskel.cli.main(['--help'])\n"
                                 "except SystemExit:\n    pass")
    assert found == set(), err


@pytest.mark.parametrize("argv", [["extract", "--help"], ["batch", "--help"], ["render", "--help"],
                                  ["export", "--help"], ["pose", "--help"], ["view", "--help"],
                                  ["demo", "--help"], ["evaluate", "--help"], ["blender-addon", "--help"],
                                  ["extract", "in.npz", "--contour-spacing", "zero"], ["nonsense"]])
def test_help_and_argument_errors_import_no_heavy_module(argv):
    found, err = _imported_after(f"import kinskel.cli\ntry:\n    kinskel.cli.main({argv!r})\n"
                                 "except SystemExit:\n    pass")
    assert found <= {"numpy"}, err


def test_every_parser_builds_without_heavy_modules():
    found, err = _imported_after("import kinskel.cli\nkinskel.cli.build_parser()")
    assert found <= {"numpy"}, err


def test_an_extraction_imports_no_heavy_module():
    found, err = _imported_after(
        "import numpy as np, kinskel\nfrom kinskel import synth\n"
        "a = synth.generate('snake', faces=1500, frames=6, seed=1)\n"
        "kinskel.extract(a.vertices, a.faces)\nsys.modules.pop('kinskel.pipeline')")
    assert found <= {"numpy"}, err


def test_writing_a_result_folder_imports_no_matplotlib(tmp_path):
    found, err = _imported_after(
        "import numpy as np, kinskel\nfrom kinskel import synth\n"
        "a = synth.generate('snake', faces=1500, frames=6, seed=1)\n"
        "animation = kinskel.Animation(a.vertices, a.faces)\n"
        f"kinskel.save(kinskel.extract(animation), {str(tmp_path / 'out')!r}, animation)\n"
        "sys.modules.pop('kinskel.pipeline')")
    assert found <= {"numpy"}, err


def test_the_command_table_gives_each_command_its_own_one_line_help():
    from kinskel import cli

    full = cli.build_parser()
    stubs = cli.build_parser(None)
    helps = [{a.dest: a.help for a in p._subparsers._group_actions[0]._choices_actions} for p in (full, stubs)]
    assert helps[0] == helps[1] and list(helps[0]) == list(cli.COMMANDS)


def _profiles(rng, count: int):
    for k in range(count):
        size = int(rng.integers(1, 80))
        # integer levels make plateaus and ties, the cases where peak rules differ
        yield rng.integers(0, 5, size).astype(float) if k % 2 else rng.random(size).cumsum() % 1.3


def test_smoothing_is_gaussian_filter1d_to_the_last_bit():
    from scipy.ndimage import gaussian_filter1d

    rng = np.random.default_rng(0)
    for values in _profiles(rng, 400):
        sigma = float(rng.uniform(0.2, 8.0))
        np.testing.assert_array_equal(smooth_profile(values, sigma),
                                      gaussian_filter1d(values, sigma, mode="nearest"))


def test_peaks_are_those_of_find_peaks():
    from scipy.signal import find_peaks

    rng = np.random.default_rng(1)
    for values in _profiles(rng, 800):
        height = float(rng.uniform(0.0, 2.0))
        peaks, left, right = prominent_peaks(values, height)
        expected, props = find_peaks(values, prominence=height)
        np.testing.assert_array_equal(peaks, expected)
        np.testing.assert_array_equal(left, props["left_bases"])
        np.testing.assert_array_equal(right, props["right_bases"])


def test_numba_caches_in_the_temporary_folder_when_nothing_else_is_writable(monkeypatch, tmp_path):
    from kinskel import _numba

    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setattr(_numba.os, "access", lambda *_args: False)
    assert _numba.cache_dir().startswith(_numba.tempfile.gettempdir())
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    assert _numba.cache_dir() is None


OTHER_FORMATS = ("kinskel.exchange.gltf", "kinskel.exchange.usd", "kinskel.exchange.blender",
                 "kinskel.exchange.bvh", "kinskel.exchange.frames", "kinskel.exchange.npy",
                 "kinskel.exchange.off", "kinskel.exchange.stl", "kinskel.exchange.pc2",
                 "kinskel.exchange.mdd", "kinskel.exchange._pointcache", "kinskel.exchange.obj",
                 "kinskel.exchange.ply", "kinskel.exchange._text")
"""The format modules that `kinskel extract` of an .npz does not need (kinskel.exchange.LATER, the
folders of frames, the readers' text parsers: the result folder's meshes are written by
kinskel.exchange._meshout)."""


def test_the_extract_command_compiles_no_other_format_and_no_figure():
    """`kinskel extract` of an .npz imports no other format's module (kinskel.exchange.LATER) and no
    figure: a new process does not compile them."""
    later = OTHER_FORMATS + ("kinskel.render.figures", "kinskel.render.surface")
    script = (f"import sys\nsys.path.insert(0, {SRC!r})\n"
              "import kinskel.commands.extract, kinskel.pipeline, kinskel.result\n"
              f"print('MODULES', *(m for m in {later!r} if m in sys.modules))")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert proc.stdout.split() == ["MODULES"], proc.stdout + proc.stderr


def test_extracting_an_npz_from_the_command_line_reads_it_with_the_npz_module_alone(tmp_path):
    """The whole `kinskel extract IN.npz -o OUT` of a mesh in one piece: the reader is looked up by
    extension, and no other format's module, no kinskel.bodies (pieces to group) and none of HEAVY
    (numba, scipy.signal, ...) is imported on the way."""
    from kinskel import synth
    from kinskel.exchange import npz

    npz.export(synth.generate("snake", faces=1500, frames=6, seed=1).animation(), tmp_path / "in.npz")
    script = (f"import sys\nsys.path.insert(0, {SRC!r})\nimport kinskel.cli\n"
              f"code = kinskel.cli.main(['extract', {str(tmp_path / 'in.npz')!r}, '-o', "
              f"{str(tmp_path / 'out')!r}, '--quiet'])\nsys.modules.pop('kinskel.pipeline')\n"
              f"print('MODULES', code, *(m for m in {OTHER_FORMATS + HEAVY + ('kinskel.bodies',)!r} if m in sys.modules))")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert proc.stdout.splitlines()[-1:] == ["MODULES 0"], proc.stdout + proc.stderr
    assert (tmp_path / "out" / "segments.obj").is_file()


def test_scipy_sparse_comes_without_numpy_testing_and_its_shim_keeps_every_name():
    # kinskel._scipy builds scipy's array-API clone of numpy without numpy's unused lazy submodules
    # (numpy.testing pulls in unittest); the clone still finds them on first use
    script = (f"import sys\nsys.path.insert(0, {SRC!r})\nimport kinskel.geometry\n"
              "print('BEFORE', *(m for m in ('numpy.testing', 'numpy.f2py', 'unittest') if m in sys.modules))\n"
              "import numpy, scipy._lib.array_api_compat.numpy as shim\n"
              "print('AFTER', shim.testing is numpy.testing, shim.f2py is numpy.f2py, shim.mean is numpy.mean)")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    lines = dict(line.split(" ", 1) if " " in line else (line, "") for line in proc.stdout.splitlines())
    assert lines.get("BEFORE", "missing") == "", proc.stdout + proc.stderr
    assert lines.get("AFTER") == "True True True", proc.stdout + proc.stderr


def test_numpys_namespace_is_as_it_was_after_scipy_sparse_comes_in_lean():
    # kinskel._scipy narrows numpy's __all__ and dir for the moment of the shim's import only: numpy's
    # own star import and dir list every submodule again afterwards, and a scipy imported first is left alone
    script = (f"import sys\nsys.path.insert(0, {SRC!r})\nimport numpy\n"
              "names, listed, lister = set(dir(numpy)), numpy.__all__, numpy.__dir__\n"
              "{}import kinskel.geometry\n"
              "star = {{}}\nexec('from numpy import *', star)\n"
              "print('SAME', numpy.__all__ is listed and numpy.__dir__ is lister and set(dir(numpy)) == names,"
              " all(n in star for n in ('testing', 'random', 'ma', 'polynomial', 'f2py')))")
    for first in ("", "import scipy.sparse\n"):
        proc = subprocess.run([sys.executable, "-c", script.format(first)], capture_output=True, text=True)
        assert proc.stdout.splitlines()[-1:] == ["SAME True True"], proc.stdout + proc.stderr
