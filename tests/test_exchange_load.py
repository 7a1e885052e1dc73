"""kinskel.exchange.load: the dispatch from a path to its reader, .npy with a base mesh, and the CLI's
one-line errors for malformed files."""

from __future__ import annotations

import numpy as np
import pytest

from kinskel.animation import Animation
from kinskel.errors import FormatError, InputError, KinskelError
from kinskel.exchange import READERS, frames, load, mdd, npz, obj, pc2


@pytest.fixture(scope="module")
def files(tmp_path_factory, horse):
    vertices, faces = horse
    animation = Animation(vertices[:5], faces)
    folder = tmp_path_factory.mktemp("load")
    frames.export(animation, folder / "frames", "obj")
    obj.export_mesh(folder / "base.obj", vertices[0], faces)
    npz.export(animation, folder / "a.npz")
    np.save(folder / "a.npy", animation.vertices)
    pc2.export(animation, folder / "a.pc2")
    mdd.export(animation, folder / "a.mdd")
    return animation, folder


@pytest.mark.parametrize("name, options", [
    ("frames", {}), ("frames/frame_*.obj", {}), ("a.npz", {}), ("a.npy", {"mesh": "base.obj"}),
    ("a.pc2", {"mesh": "base.obj"}), ("A.MDD", {"mesh": "base.obj"})])
def test_every_kind_of_path_reaches_its_reader(files, name, options):
    animation, folder = files
    if name == "A.MDD":
        (folder / "A.MDD").write_bytes((folder / "a.mdd").read_bytes())  # extensions in any case
    options = {k: folder / v for k, v in options.items()}
    result = load(str(folder / name), **options)
    assert np.array_equal(result.vertices, animation.vertices)
    assert np.array_equal(result.faces, animation.faces)


def test_the_readers_table_covers_the_formats():
    assert set(READERS) == {".npz", ".npy", ".obj", ".ply", ".off", ".stl", ".pc2", ".mdd", ".gltf", ".glb",
                            ".abc", ".fbx", ".blend", ".usd", ".usda", ".usdc", ".usdz"}


def test_the_formats_imported_later_are_those_of_their_own_tables():
    """kinskel.exchange.LATER names each deferred module's extensions; an entry imports the module and
    calls the function of the module's own table."""
    import importlib

    import kinskel.exchange as exchange

    for module, tables in exchange.LATER.items():
        imported = importlib.import_module(f"kinskel.exchange.{module}")
        for table in ("READERS", "WRITERS", "RIG_WRITERS"):
            own = getattr(imported, table, {})
            assert tuple(own) == tables.get(table, ()), (module, table)
            for suffix in own:
                assert getattr(exchange, table)[suffix].__name__ == f"{module}.{table}[{suffix!r}]"


def test_unknown_and_missing_inputs(tmp_path):
    (tmp_path / "x.dae").write_text("<COLLADA/>")
    with pytest.raises(FormatError, match="unknown animation format '.dae'"):
        load(tmp_path / "x.dae")
    with pytest.raises(InputError, match="no such file"):
        load(tmp_path / "missing.obj")
    with pytest.raises(InputError, match="no such file or folder"):
        load(tmp_path / "missing.xyz")


def test_npy_needs_faces(files):
    animation, folder = files
    with pytest.raises(InputError, match="a bare .npy array has no faces"):
        load(folder / "a.npy")
    np.save(folder / "flat.npy", np.zeros((4, 2)))
    with pytest.raises(FormatError, match=r"must hold vertices \(T, n, 3\)"):
        load(folder / "flat.npy", mesh=folder / "base.obj")
    assert load(folder / "a.npy", faces=animation.faces).n_frames == 5


def test_the_cli_prints_one_line_and_exits_non_zero(files, capsys):
    from kinskel.cli import main
    animation, folder = files
    (folder / "bad.pc2").write_bytes((folder / "a.pc2").read_bytes()[:-50])
    try:
        code = main(["extract", str(folder / "bad.pc2"), "--mesh", str(folder / "base.obj"), "-q",
                     "-o", str(folder / "out")])
    except SystemExit as exit_:  # an argparse error would also be a clean exit
        code = exit_.code
    err = capsys.readouterr().err.strip()
    assert code == 2 and "Traceback" not in err
    assert err.count("\n") == 0 and "bad.pc2: truncated" in err


def test_every_reader_error_is_a_kinskel_error():
    assert issubclass(FormatError, KinskelError) and issubclass(FormatError, InputError)
