"""Bad input through the command line, format by format: a one-line error that names the file (and the
frame, vertex or face at fault), exit code 2, no traceback, and no output written.

The readers' own test modules check their detailed messages; this module checks every case of issue 7
across every format, as a user meets it: ``kinskel extract FILE -o OUT``.
"""

from __future__ import annotations

import builtins
import os
from pathlib import Path

import numpy as np
import pytest

from kinskel.animation import Animation
from kinskel.cli import main
from kinskel.exchange import frames, mdd, npz, obj, off, pc2, ply, stl
from meshes import bending_tube


@pytest.fixture(scope="module")
def tube():
    vertices, faces = bending_tube(n_frames=4, nu=8, nz=10)
    return Animation(vertices.astype(np.float32), faces)


FILE_FORMATS = ["npz", "npy", "obj", "ply", "off", "stl", "pc2", "mdd", "glb", "gltf"]


def write(kind: str, animation: Animation, folder: Path) -> tuple[Path, list[str]]:
    """``animation`` written as ``kind`` in ``folder``: the input path and the CLI options it needs."""
    folder.mkdir(parents=True, exist_ok=True)
    base = folder / "base.obj"
    path = folder / f"anim.{kind}"
    if kind in ("npy", "pc2", "mdd"):
        obj.export_mesh(base, animation.vertices[0], animation.faces)
    if kind == "npz":
        npz.export(animation, path)
    elif kind == "npy":
        np.save(path, animation.vertices)
    elif kind in ("obj", "ply", "off", "stl"):
        {"obj": obj, "ply": ply, "off": off, "stl": stl}[kind].export_mesh(path, animation.vertices[0],
                                                                           animation.faces)
    elif kind == "pc2":
        pc2.export(animation, path)
    elif kind == "mdd":
        mdd.export(animation, path)
    elif kind in ("glb", "gltf"):
        _gltf(animation, path)
    return path, (["--mesh", str(base)] if kind in ("npy", "pc2", "mdd") else [])


def _gltf(animation: Animation, path: Path) -> None:
    """The rest mesh as a glTF (one morph target for the last frame), embedded or binary."""
    import base64

    import pygltflib

    rest = animation.vertices[0].astype("<f4")
    delta = (animation.vertices[-1] - animation.vertices[0]).astype("<f4")
    indices = animation.faces.astype("<u4").reshape(-1)
    times = np.array([0.0, 1.0], "<f4")
    weights = np.array([0.0, 1.0], "<f4")
    blob = rest.tobytes() + delta.tobytes() + indices.tobytes() + times.tobytes() + weights.tobytes()
    sizes = [rest.nbytes, delta.nbytes, indices.nbytes, times.nbytes, weights.nbytes]
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).tolist()
    views = [pygltflib.BufferView(buffer=0, byteOffset=s, byteLength=n) for s, n in zip(starts, sizes)]
    accessors = [
        pygltflib.Accessor(bufferView=0, componentType=5126, count=len(rest), type="VEC3",
                           min=rest.min(0).tolist(), max=rest.max(0).tolist()),
        pygltflib.Accessor(bufferView=1, componentType=5126, count=len(rest), type="VEC3",
                           min=delta.min(0).tolist(), max=delta.max(0).tolist()),
        pygltflib.Accessor(bufferView=2, componentType=5125, count=len(indices), type="SCALAR"),
        pygltflib.Accessor(bufferView=3, componentType=5126, count=2, type="SCALAR", min=[0.0], max=[1.0]),
        pygltflib.Accessor(bufferView=4, componentType=5126, count=2, type="SCALAR"),
    ]
    primitive = pygltflib.Primitive(attributes=pygltflib.Attributes(POSITION=0), indices=2,
                                    targets=[pygltflib.Attributes(POSITION=1)])
    doc = pygltflib.GLTF2(
        asset=pygltflib.Asset(version="2.0"), scene=0, scenes=[pygltflib.Scene(nodes=[0])],
        nodes=[pygltflib.Node(mesh=0)], meshes=[pygltflib.Mesh(primitives=[primitive], weights=[0.0])],
        accessors=accessors, bufferViews=views,
        animations=[pygltflib.Animation(
            samplers=[pygltflib.AnimationSampler(input=3, output=4)],
            channels=[pygltflib.AnimationChannel(
                sampler=0, target=pygltflib.AnimationChannelTarget(node=0, path="weights"))])])
    if path.suffix == ".glb":
        doc.buffers = [pygltflib.Buffer(byteLength=len(blob))]
        doc.set_binary_blob(blob)
        doc.save_binary(str(path))
    else:
        uri = "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
        doc.buffers = [pygltflib.Buffer(byteLength=len(blob), uri=uri)]
        doc.save_json(str(path))


def cli_error(args: list[str], capsys) -> str:
    """Run ``kinskel ARGS``, which must fail cleanly: exit code 2 and one line on stderr."""
    code = main([*map(str, args), "-q"])
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert code == 2, (code, captured)
    assert len(err.splitlines()) == 1 and err.startswith("kinskel: error: "), err
    assert "Traceback" not in err
    return err


def extract_error(path: Path, options: list[str], capsys, tmp_path) -> str:
    out = tmp_path / "result"
    err = cli_error(["extract", path, *options, "-o", out], capsys)
    assert not out.exists(), "a failed run left an output folder"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".result.")], "a temporary folder left"
    return err


# ------------------------------------------------------------------------------------ the files are fine
@pytest.mark.parametrize("kind", FILE_FORMATS)
def test_every_format_extracts(tube, tmp_path, kind):
    path, options = write(kind, tube, tmp_path / "in")
    assert main(["extract", str(path), *options, "-o", str(tmp_path / "out"), "-q"]) == 0
    assert (tmp_path / "out" / "skeleton.json").is_file()


# ------------------------------------------------------------------------------------ damaged files
DAMAGE = {
    "empty": lambda data: b"",
    "truncated": lambda data: data[: len(data) // 2],
    "cut-short": lambda data: data[:-7],
    "garbage": lambda data: np.random.default_rng(0).integers(0, 256, 400, dtype=np.uint8).tobytes(),
    "text-garbage": lambda data: b"this is not a mesh\n" * 5,
}


@pytest.mark.parametrize("damage", sorted(DAMAGE))
@pytest.mark.parametrize("kind", FILE_FORMATS)
def test_damaged_files_give_one_line_naming_the_file(tube, tmp_path, capsys, kind, damage):
    path, options = write(kind, tube, tmp_path / "in")
    path.write_bytes(DAMAGE[damage](path.read_bytes()))
    err = extract_error(path, options, capsys, tmp_path)
    assert str(path) in err


@pytest.mark.parametrize("kind", ["npy", "pc2", "mdd"])
def test_a_damaged_base_mesh_is_named(tube, tmp_path, capsys, kind):
    path, options = write(kind, tube, tmp_path / "in")
    base = Path(options[1])
    base.write_bytes(base.read_bytes()[:40])
    assert str(base) in extract_error(path, options, capsys, tmp_path)


def test_a_damaged_frame_in_a_folder_is_named(tube, tmp_path, capsys):
    files = frames.export(tube, tmp_path / "frames", "ply")
    files[2].write_bytes(files[2].read_bytes()[:-30])
    err = extract_error(tmp_path / "frames", [], capsys, tmp_path)
    assert str(files[2]) in err and "truncated" in err


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0,
                    reason="root reads files whatever their permissions")
@pytest.mark.parametrize("kind", FILE_FORMATS)
def test_unreadable_files(tube, tmp_path, capsys, kind):
    path, options = write(kind, tube, tmp_path / "in")
    path.chmod(0)
    try:
        err = extract_error(path, options, capsys, tmp_path)
    finally:
        path.chmod(0o644)
    assert str(path) in err and "cannot be read" in err


@pytest.mark.parametrize("kind", FILE_FORMATS)
def test_a_file_that_cannot_be_opened(tube, tmp_path, capsys, monkeypatch, kind):
    """The same as an unreadable file, also when the tests run as root: opening the file is refused."""
    path, options = write(kind, tube, tmp_path / "in")
    real_open = builtins.open

    def refuse(file, *args, **kwargs):
        if Path(os.fsdecode(file)) == path if isinstance(file, (str, bytes, os.PathLike)) else False:
            raise PermissionError(13, "Permission denied", str(path))
        return real_open(file, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", refuse)
    monkeypatch.setattr(Path, "read_bytes", lambda self: refuse(self, "rb").read())
    err = extract_error(path, options, capsys, tmp_path)
    assert str(path) in err and "Permission denied" in err


# ------------------------------------------------------------------------------------ wrong contents
def test_wrong_vertex_count_between_frames_names_the_frame(tube, tmp_path, capsys):
    files = frames.export(tube, tmp_path / "frames", "obj")
    obj.export_mesh(files[3], tube.vertices[3][:-1], tube.faces[tube.faces.max(axis=1) < tube.n_vertices - 1])
    err = extract_error(tmp_path / "frames", [], capsys, tmp_path)
    assert (f"{files[3]}: frame 3 has {tube.n_vertices - 1} vertices, frame 0 ({files[0].name}) has "
            f"{tube.n_vertices}") in err


@pytest.mark.parametrize("kind", ["npy", "pc2", "mdd"])
def test_wrong_vertex_count_against_the_base_mesh(tube, tmp_path, capsys, kind):
    path, options = write(kind, tube, tmp_path / "in")
    keep = tube.faces.max(axis=1) < tube.n_vertices - 5
    obj.export_mesh(options[1], tube.vertices[0][:-5], tube.faces[keep])
    err = extract_error(path, options, capsys, tmp_path)
    assert str(path) in err and options[1] in err
    assert f"{tube.n_vertices} points per frame" in err and f"has {tube.n_vertices - 5} vertices" in err


@pytest.mark.parametrize("kind, text, where", [
    ("obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 9\n", "line 5: a face refers to a vertex that does "
                                                             "not exist (vertex 9 of 3"),
    ("off", "OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 1 9\n", "face 1 refers to a vertex that does "
                                                                   "not exist (vertex 9 of 3)"),
    ("ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
            "element face 2\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n"
            "3 0 1 2\n3 0 9 1\n", "triangle 1 refers to a vertex that does not exist (vertex 9 of 3)"),
])
def test_face_indices_out_of_range_name_the_face(tmp_path, capsys, kind, text, where):
    path = tmp_path / f"bad.{kind}"
    path.write_text(text)
    assert f"{path}: {where}" in extract_error(path, [], capsys, tmp_path)


def test_face_indices_out_of_range_in_arrays_name_the_face(tube, tmp_path, capsys):
    faces = tube.faces.copy()
    faces[17, 1] = tube.n_vertices + 3
    np.savez(tmp_path / "bad.npz", vertices=tube.vertices, faces=faces)
    err = extract_error(tmp_path / "bad.npz", [], capsys, tmp_path)
    assert f"face 17 refers to vertex {tube.n_vertices + 3}, out of range" in err


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf, 1e35])
@pytest.mark.parametrize("kind", ["npz", "npy", "pc2", "mdd", "obj-frames", "ply-frames", "stl-frames"])
def test_bad_coordinates_name_the_frame_and_the_vertex(tube, tmp_path, capsys, kind, value):
    bad = tube.vertices.astype(np.float64)
    bad[2, 5, 1] = value
    animation = Animation.__new__(Animation)  # no validation: this animation is meant to be invalid
    animation.vertices, animation.faces, animation.times = bad, tube.faces, None
    if kind.endswith("-frames"):
        files = frames.export(animation, tmp_path / "frames", kind.split("-")[0])
        vertex = 5
        if kind == "stl-frames":  # STL welds corners into vertices numbered in order of first appearance
            weld = stl.Weld.of(stl.read_corners(files[0]))
            vertex = int(np.flatnonzero(tube.faces.reshape(-1)[weld.representative] == 5)[0])
        path, options, named = tmp_path / "frames", [], f"{files[2]}: frame 2, vertex {vertex}"
    else:
        path, options = write(kind, animation, tmp_path / "in")
        named = f"{path}: frame 2, vertex 5"
    err = extract_error(path, options, capsys, tmp_path)
    assert named in err
    assert ("beyond 1e+30" if np.isfinite(value) else "NaN or infinite") in err


def test_nan_in_a_single_mesh_file(tmp_path, capsys):
    path = tmp_path / "bad.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 nan 0\nf 1 2 3\n")
    assert f"{path}: frame 0, vertex 2 has a NaN or infinite coordinate" in extract_error(path, [], capsys,
                                                                                          tmp_path)


def test_a_mesh_with_no_extent(tmp_path, capsys):
    np.savez(tmp_path / "point.npz", vertices=np.ones((3, 4, 3)), faces=[[0, 1, 2], [1, 2, 3]])
    err = extract_error(tmp_path / "point.npz", [], capsys, tmp_path)
    assert "all 4 vertices of frame 0 are at one point" in err



# ------------------------------------------------------------------------------------ output safety
@pytest.fixture(scope="module")
def result_folder(tmp_path_factory):
    """A folder written by ``kinskel extract`` (a small generated snake), and its poses file."""
    from kinskel import synth

    folder = tmp_path_factory.mktemp("result")
    synth.generate("snake", faces=2000, frames=5, seed=2).save(folder / "snake.npz")
    assert main(["extract", str(folder / "snake.npz"), "-o", str(folder / "out"), "-q"]) == 0
    poses = folder / "poses.json"
    poses.write_text('{"keyframes": [{"frame": 0, "rotations": {}}, '
                     '{"frame": 3, "rotations": {"root": {"axis_angle": [0, 0, 20]}}}]}')
    return folder


@pytest.fixture
def result(result_folder, tmp_path):
    """A private copy of the extraction result (commands write into it)."""
    import shutil

    shutil.copytree(result_folder / "out", tmp_path / "out")
    return tmp_path / "out", result_folder / "poses.json", result_folder / "snake.npz"


def no_work(monkeypatch):
    """Make reading, generating and extracting fail loudly: a command must check its output first."""
    import kinskel.exchange
    import kinskel.pipeline
    import kinskel.synth

    def work(*_args, **_kwargs):
        raise AssertionError("the command started working before checking its output")

    for module, name in ((kinskel.exchange, "load"), (kinskel.pipeline, "extract"),
                         (kinskel.synth, "generate")):
        monkeypatch.setattr(module, name, work)


def command(name: str, out: Path, poses: Path, source: Path, target: Path) -> list:
    """The arguments of command ``name`` writing to ``target``."""
    return {
        "extract": ["extract", source, "-o", target],
        "demo": ["demo", "-o", target, "--faces", "2000", "--frames", "4", "--shape", "snake"],
        "render": ["render", out],  # writes OUT/figures
        "view": ["view", out, "-o", target],
        "export": ["export", out, "-o", target],
        "pose": ["pose", out, poses, "-o", target],
        "pose-frames": ["pose", out, poses, "-o", target],
    }[name]


WRITERS = ["extract", "demo", "render", "view", "export", "pose", "pose-frames"]
TARGETS = {"extract": "skeleton", "demo": "demo", "render": "figures", "view": "viewer.html",
           "export": "rig.glb", "pose": "posed.npz", "pose-frames": "posed-frames"}


@pytest.mark.parametrize("name", WRITERS)
def test_an_output_under_a_file_is_reported_before_any_work(result, capsys, monkeypatch, name):
    out, poses, source = result
    blocker = out.parent / "a-file"
    blocker.write_text("not a folder")
    target = blocker / "sub" / TARGETS[name]
    if name == "render":  # render writes OUT/figures: make that the file
        target = out / "figures"
        target.write_text("not a folder")
    no_work(monkeypatch)
    err = cli_error(command(name, out, poses, source, target), capsys)
    assert str(target) in err and ("is a file" in err or "not a folder" in err)


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0,
                    reason="root writes into read-only folders; the test above covers the check as root")
@pytest.mark.parametrize("name", WRITERS)
def test_a_read_only_output_folder_is_reported_before_any_work(result, capsys, monkeypatch, name):
    out, poses, source = result
    locked = out.parent / "locked"
    locked.mkdir()
    target = locked / TARGETS[name]
    if name == "render":
        target, locked = out / "figures", out
    locked.chmod(0o555)
    no_work(monkeypatch)
    try:
        err = cli_error(command(name, out, poses, source, target), capsys)
    finally:
        locked.chmod(0o755)
    assert "not writable" in err


@pytest.mark.parametrize("name", ["demo", "export", "pose", "pose-frames"])
def test_an_existing_output_is_kept_without_overwrite(result, capsys, monkeypatch, name):
    """(extract, render and view: see test_cli.py and test_render.py)"""
    out, poses, source = result
    target = out.parent / TARGETS[name]
    old = target / "skeleton.json" if name in ("demo", "pose-frames") else target
    old.parent.mkdir(parents=True, exist_ok=True)
    old.write_text("an earlier result")
    no_work(monkeypatch)
    err = cli_error(command(name, out, poses, source, target), capsys)
    assert "--overwrite" in err and old.read_text() == "an earlier result"


def _disk_full(*_args, **_kwargs):
    import errno

    raise OSError(errno.ENOSPC, "No space left on device")


def _half_written(path_argument: int):
    """A writer that writes half a file at its ``path_argument``-th argument, then finds the disk full."""
    def writer(*args, **_kwargs):
        path = Path(args[path_argument])
        (path / "skeleton.json" if path.is_dir() else path).write_bytes(b"half a file")
        _disk_full()
    return writer


@pytest.mark.parametrize("name", WRITERS)
@pytest.mark.parametrize("earlier", [False, True])
def test_a_failed_write_leaves_no_partial_output(result, capsys, monkeypatch, name, earlier):
    """The disk fills up while the result is written: a one-line error, no partial file, no temporary
    folder, and an earlier result (replaced with --overwrite) left as it was."""
    import kinskel.commands.render
    import kinskel.commands.view
    import kinskel.result
    from kinskel.exchange import RIG_WRITERS, WRITERS
    from kinskel.exchange import frames as frames_module

    out, poses, source = result
    target = out / "figures" if name == "render" else out.parent / TARGETS[name]
    writers = {"extract": (kinskel.result, "write_files", 0),
               "demo": (kinskel.result, "write_files", 0),
               "render": (kinskel.commands.render, "draw_figures", 0),
               "view": (kinskel.commands.view, "write_viewer", 0),
               "export": (RIG_WRITERS, ".glb", 1),  # the format registry, which the commands look up
               "pose": (WRITERS, ".npz", 1),
               "pose-frames": (frames_module, "export", 1)}
    module, attribute, argument = writers[name]
    if isinstance(module, dict):
        monkeypatch.setitem(module, attribute, _half_written(argument))
    else:
        monkeypatch.setattr(module, attribute, _half_written(argument))
    if earlier:
        old = target / "skeleton.json" if not target.suffix else target
        if name == "render":
            old = target / "deviation.png"
        old.parent.mkdir(parents=True, exist_ok=True)
        old.write_text("an earlier result")
    before = {p: p.read_bytes() for p in target.parent.rglob("*") if p.is_file()}
    args = command(name, out, poses, source, target) + (["--overwrite"] if earlier else [])
    err = cli_error(args, capsys)
    assert "No space left on device" in err and str(target) in err
    after = {p: p.read_bytes() for p in target.parent.rglob("*") if p.is_file()}
    assert after == before, "a failed run changed the output"
    assert not [p for p in target.parent.iterdir() if p.name.startswith(f".{target.name}.")]


def test_even_a_bug_is_one_line_on_the_command_line(tmp_path):
    """An exception that is not kinskel's (a bug) still prints one line, exit code 3, no traceback, from
    the console; KINSKEL_DEBUG=1 (and main(argv) called from Python) let it through."""
    import subprocess
    import sys

    script = ("import sys, kinskel.exchange as exchange\n"
              "def broken(*args, **kwargs):\n    raise ValueError('first line\\nsecond line')\n"
              "exchange.load = broken\n"
              "from kinskel.cli import main\n"
              f"sys.argv = ['kinskel', 'extract', 'x.npz', '-o', {str(tmp_path / 'out')!r}, '-q']\n"
              "sys.exit(main())\n")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert proc.returncode == 3 and "Traceback" not in proc.stderr
    assert proc.stderr.strip() == ("kinskel: internal error: ValueError: first line second line (a bug in "
                                   "kinskel; KINSKEL_DEBUG=1 shows the traceback)")
    debug = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                           env={**os.environ, "KINSKEL_DEBUG": "1"})
    assert debug.returncode == 1 and "Traceback" in debug.stderr


# ------------------------------------------------------------------------------------ bad parameters
@pytest.mark.parametrize("flag, value, allowed", [
    ("--contour-spacing", "0", "must be > 0 (mean edge lengths"),
    ("--boundary-prominence", "-0.1", "must be in [0, 1]"),
    ("--feature-radius", "-0.03", "must be in (0, 1] (fraction of the geodesic diameter"),
    ("--persistence", "-0.01", "must be in [0, 1]"),
    ("--geodesic", "fast", "must be one of 'heat', 'dijkstra'"),
    ("--deviation", "eq1", "must be one of 'variance', 'paper'"),
    ("--deviation-rings", "0", "must be an integer >= 1"),
    ("--min-piece-area", "2", "must be in [0, 1]"),
    ("--fold-maxima", "maybe", "must be True or False"),
    ("--min-bend", "-1", "must be in [0, 180] (degrees"),
    ("--articulations", "maybe", "must be True or False"),
])
@pytest.mark.parametrize("name", ["extract", "batch"])
def test_a_bad_parameter_fails_at_once_naming_it_and_its_range(tmp_path, capsys, monkeypatch, name, flag,
                                                              value, allowed):
    """Before anything is read or written: one line that names the flag, the value and the range (and
    the default). ``contour_spacing=0`` used to ask for 13.8 TiB and end as "out of memory"."""
    no_work(monkeypatch)
    out = tmp_path / "out"
    err = cli_error([name, tmp_path / "walk.npz", "-o", out, flag, value], capsys)
    assert err.startswith(f"kinskel: error: {flag}=") and allowed in err and "by default" in err
    assert not out.exists()
