"""Frame folders and glob patterns: natural order, every format, and frames with other connectivity."""

from __future__ import annotations

import numpy as np
import pytest

from kinskel.animation import Animation
from kinskel.errors import FormatError, InputError
from kinskel.exchange import frames, load, obj


@pytest.fixture(scope="module")
def short_horse(horse):
    vertices, faces = horse
    return Animation(vertices[::8], faces, source="horse")  # 7 frames


def test_natural_key_orders_numbers_by_value():
    names = ["frame_10.obj", "frame_2.obj", "Frame_1.obj", "frame_2b.obj", "frame_100.obj"]
    assert sorted(names, key=frames.natural_key) == [
        "Frame_1.obj", "frame_2.obj", "frame_2b.obj", "frame_10.obj", "frame_100.obj"]


@pytest.mark.parametrize("fmt", ["obj", "ply", "off", "stl"])
def test_round_trip_of_every_format(tmp_path, short_horse, fmt):
    paths = frames.export(short_horse, tmp_path / fmt, fmt)
    assert [p.name for p in paths][:2] == [f"frame_0000.{fmt}", f"frame_0001.{fmt}"]
    back = load(tmp_path / fmt)
    assert back.vertices.shape == short_horse.vertices.shape and back.vertices.dtype == np.float32
    # STL renumbers vertices (welded in order of first appearance): compare triangles
    assert np.array_equal(back.vertices[:, back.faces], short_horse.vertices[:, short_horse.faces])
    if fmt != "stl":
        assert np.array_equal(back.faces, short_horse.faces)
    assert back.meta["frame_files"] == [p.name for p in paths]


def test_frames_are_taken_in_natural_order_from_a_folder_and_a_pattern(tmp_path, short_horse):
    for index in range(short_horse.n_frames):  # unpadded numbers: lexical order would be wrong
        obj.export_mesh(tmp_path / f"pose_{index * 5}.obj", short_horse.vertices[index], short_horse.faces)
    (tmp_path / "notes.txt").write_text("not a frame")
    for source in (tmp_path, str(tmp_path / "pose_*.obj")):
        animation = load(source)
        assert np.array_equal(animation.vertices, short_horse.vertices)
    assert load(str(tmp_path / "pose_1*.obj")).n_frames == 2  # pose_10, pose_15
    assert load(tmp_path, fps=25).times[1] == pytest.approx(0.04)
    assert load(tmp_path, dtype=np.float64).vertices.dtype == np.float64


def _write_square_frames(folder, faces_of_frame):
    folder.mkdir()
    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 2, 0]], dtype=float)
    for index, faces in enumerate(faces_of_frame):
        obj.export_mesh(folder / f"f{index}.obj", square + index, faces)


def test_a_frame_with_another_face_is_named(tmp_path):
    _write_square_frames(tmp_path / "a", [[[0, 1, 2], [0, 2, 3]]] * 2 + [[[0, 1, 2], [0, 3, 2]]])
    with pytest.raises(FormatError) as error:
        load(tmp_path / "a")
    assert str(error.value).endswith("f2.obj: frame 2: face 1 is (0, 3, 2), in frame 0 (f0.obj) it is (0, 2, 3)")


def test_a_frame_with_another_face_count_is_named(tmp_path):
    _write_square_frames(tmp_path / "b", [[[0, 1, 2], [0, 2, 3]], [[0, 1, 2]]])
    with pytest.raises(FormatError, match=r"f1.obj: frame 1 has 1 faces, frame 0 \(f0.obj\) has 2"):
        load(tmp_path / "b")


def test_a_frame_with_another_vertex_count_is_named(tmp_path, short_horse):
    folder = tmp_path / "c"
    frames.export(short_horse, folder, "ply")
    obj_faces = short_horse.faces[short_horse.faces.max(axis=1) < 100]
    from kinskel.exchange import ply
    ply.export_mesh(folder / "frame_0003.ply", short_horse.vertices[3][:100], obj_faces)
    with pytest.raises(FormatError, match=r"frame_0003.ply: frame 3 has 100 vertices, frame 0 "
                                          r"\(frame_0000.ply\) has 8431"):
        load(folder)


def test_stl_frames_with_triangles_in_another_order(tmp_path, short_horse):
    from kinskel.exchange import stl
    folder = tmp_path / "s"
    frames.export(short_horse, folder, "stl")
    stl.export_mesh(folder / "frame_0002.stl", short_horse.vertices[2], short_horse.faces[::-1])
    with pytest.raises(FormatError, match=r"frame_0002.stl \(frame 2\): triangle \d+ corner \d is not at the vertex"):
        load(folder)


def test_a_malformed_frame_names_its_file(tmp_path, short_horse):
    folder = tmp_path / "m"
    frames.export(short_horse, folder, "obj")
    (folder / "frame_0004.obj").write_text("v 0 0 0\nv 1 0 0\nf 1 2 3\n")
    with pytest.raises(FormatError, match="frame_0004.obj"):
        load(folder)


def test_folders_and_patterns_without_frames(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="has no mesh frames"):
        load(tmp_path / "empty")
    with pytest.raises(InputError, match="no files match"):
        load(str(tmp_path / "nothing_*.obj"))
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    obj.export_mesh(mixed / "a.obj", np.eye(3), [[0, 1, 2]])
    from kinskel.exchange import off
    off.export_mesh(mixed / "b.off", np.eye(3), [[0, 1, 2]])
    with pytest.raises(FormatError, match=r"mixes frame formats \(1 .obj, 1 .off\)"):
        load(mixed)


def test_read_mesh_for_base_meshes(tmp_path, short_horse):
    from kinskel.exchange import npz
    npz.export(short_horse, tmp_path / "h.npz")
    v, f = frames.read_mesh(tmp_path / "h.npz")
    assert np.array_equal(v, short_horse.vertices[0]) and np.array_equal(f, short_horse.faces)
    with pytest.raises(FormatError, match="not a mesh format"):
        frames.read_mesh(tmp_path / "h.pc2")
