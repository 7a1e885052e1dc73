"""PLY: ASCII and binary (both byte orders), colours, polygons, and malformed files."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from kinskel.errors import FormatError
from kinskel.exchange import load, ply
from kinskel.render.colors import scalar_colors, segment_colors


@pytest.mark.parametrize("ascii", [False, True])
def test_round_trip_with_colours(tmp_path, horse, ascii):
    vertices, faces = horse
    colors = segment_colors(np.arange(len(vertices[0])) % 5)
    ply.export_mesh(tmp_path / "h.ply", vertices[7], faces, colors=colors, ascii=ascii)
    v, f = ply.read_mesh(tmp_path / "h.ply")
    assert np.array_equal(v.astype(np.float32), vertices[7]) and np.array_equal(f, faces)
    assert np.array_equal(ply.read_colors(tmp_path / "h.ply"), colors)
    mesh = trimesh.load(tmp_path / "h.ply", process=False)  # a common reader agrees
    assert np.array_equal(np.asarray(mesh.faces), faces)
    assert np.array_equal(np.asarray(mesh.visual.vertex_colors)[:, :3], colors)


def test_export_colored_ply_with_alpha_and_float64(tmp_path):
    vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.5]], dtype=np.float64)
    colors = scalar_colors(np.array([0.0, 0.5, 1.0]))
    rgba = np.concatenate([colors, np.full((3, 1), 200, np.uint8)], axis=1)
    ply.export_colored_ply(tmp_path / "c.ply", vertices, [[0, 1, 2]], rgba)
    v, f = ply.read_mesh(tmp_path / "c.ply")
    assert np.array_equal(v, vertices) and f.tolist() == [[0, 1, 2]]
    assert np.array_equal(ply.read_colors(tmp_path / "c.ply"), rgba)


def _big_endian_quads() -> bytes:
    header = ("ply\nformat binary_big_endian 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
              "property float z\nproperty uchar flags\nelement face 1\n"
              "property list uchar uint vertex_indices\nproperty float quality\nend_header\n").encode()
    vertex = np.zeros(4, dtype=[("x", ">f4"), ("y", ">f4"), ("z", ">f4"), ("flags", "u1")])
    vertex["x"] = [0, 1, 1, 0]
    vertex["y"] = [0, 0, 1, 1]
    face = np.zeros(1, dtype=[("n", "u1"), ("i", ">u4", (4,)), ("q", ">f4")])
    face["n"] = 4
    face["i"] = [0, 1, 2, 3]
    return header + vertex.tobytes() + face.tobytes()


def test_big_endian_quads_with_extra_properties():
    vertices, faces = ply.parse(_big_endian_quads())
    assert vertices[:, :2].tolist() == [[0, 0], [1, 0], [1, 1], [0, 1]]
    assert faces.tolist() == [[0, 1, 2], [0, 2, 3]]


def test_ascii_mixed_polygons_and_face_properties():
    text = (b"ply\nformat ascii 1.0\ncomment hi\nelement vertex 5\nproperty double x\nproperty double y\n"
            b"property double z\nelement face 2\nproperty list uchar int vertex_index\n"
            b"property uchar red\nend_header\n"
            b"0 0 0\n1 0 0\n1 1 0\n0 1 0\n2 2 0\n4 0 1 2 3 255\n3 2 4 3 7\n")
    vertices, faces = ply.parse(text)
    assert len(vertices) == 5 and faces.tolist() == [[0, 1, 2], [0, 2, 3], [2, 4, 3]]


def test_binary_mixed_polygon_sizes_fall_back_to_a_sequential_reader(tmp_path):
    mesh = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 2, 0]],
                           [[0, 1, 2], [0, 2, 3], [2, 4, 3]], process=False)
    header = ("ply\nformat binary_little_endian 1.0\nelement vertex 5\nproperty float x\nproperty float y\n"
              "property float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n")
    body = np.asarray(mesh.vertices, "<f4").tobytes()
    body += np.array([4], "u1").tobytes() + np.array([0, 1, 2, 3], "<i4").tobytes()
    body += np.array([3], "u1").tobytes() + np.array([2, 4, 3], "<i4").tobytes()
    (tmp_path / "mixed.ply").write_bytes(header.encode() + body)
    vertices, faces = ply.read_mesh(tmp_path / "mixed.ply")
    assert len(vertices) == 5 and len(faces) == 3


def test_load_gives_a_one_frame_animation(tmp_path, horse):
    vertices, faces = horse
    ply.export_mesh(tmp_path / "h.ply", vertices[0], faces)
    assert load(tmp_path / "h.ply").vertices.shape == (1,) + vertices[0].shape


@pytest.mark.parametrize("mutate, message", [
    (lambda b: b"plx" + b[3:], "not a PLY file"),
    (lambda b: b.replace(b"end_header", b"end_heade_"), "no 'end_header'"),
    (lambda b: b.replace(b"binary_little_endian", b"binary_middle_endian"), "unknown PLY format"),
    (lambda b: b.replace(b"property float x", b"property quad x"), "header line"),
    (lambda b: b.replace(b"element face", b"element facet"), "no faces"),
    (lambda b: b[:-7], "truncated"),
    (lambda b: b[:b.index(b"end_header") + 11 + 40], "truncated"),
])
def test_malformed_binary_files(tmp_path, mutate, message):
    good = tmp_path / "good.ply"
    ply.export_mesh(good, np.eye(3, dtype=np.float32), [[0, 1, 2], [0, 2, 1]])
    bad = tmp_path / "bad.ply"
    bad.write_bytes(mutate(good.read_bytes()))
    with pytest.raises(FormatError) as error:
        ply.read_mesh(bad)
    assert message in str(error.value) and "bad.ply" in str(error.value) and "\n" not in str(error.value)


@pytest.mark.parametrize("body, message", [
    (b"0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", None),
    (b"0 0 0\n1 0 0\n0 1 0\n", "truncated"),
    (b"0 0 0\n1 0\n0 1 0\n3 0 1 2\n", "vertex 1 has 2 values"),
    (b"0 0 0\n1 0 0\n0 1 0\n3 0 1\n", "face 0 does not have the number of values"),
    (b"0 0 0\n1 0 0\n0 1 0\n3 0 1 9\n", "refers to a vertex that does not exist"),
    (b"0 0 0\n1 x 0\n0 1 0\n3 0 1 2\n", "not a number"),
])
def test_malformed_ascii_files(tmp_path, body, message):
    header = (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
              b"property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n")
    path = tmp_path / "a.ply"
    path.write_bytes(header + body)
    if message is None:
        assert ply.read_mesh(path)[1].tolist() == [[0, 1, 2]]
        return
    with pytest.raises(FormatError, match=message):
        ply.read_mesh(path)
