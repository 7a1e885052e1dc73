"""STL: binary and ASCII, welding by exact position, and malformed files."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from kinskel.errors import FormatError
from kinskel.exchange import load, stl


def _same_triangles(v1, f1, v2, f2) -> bool:
    return np.array_equal(np.asarray(v1, np.float32)[f1], np.asarray(v2, np.float32)[f2])


def test_binary_round_trip_welds_back_to_the_mesh(tmp_path, horse):
    vertices, faces = horse
    stl.export_mesh(tmp_path / "h.stl", vertices[5], faces)
    v, f = stl.read_mesh(tmp_path / "h.stl")
    assert v.shape == vertices[5].shape and f.shape == faces.shape  # every corner welded
    assert _same_triangles(v, f, vertices[5], faces)
    # numbered in order of first appearance: the first triangle is (0, 1, 2)
    assert f[0].tolist() == [0, 1, 2]


def test_ascii_stl_as_trimesh_writes_it(tmp_path):
    mesh = trimesh.creation.icosphere(subdivisions=2)
    (tmp_path / "s.stl").write_bytes(trimesh.exchange.stl.export_stl_ascii(mesh).encode())
    animation = load(tmp_path / "s.stl")
    assert animation.n_vertices == len(mesh.vertices) and animation.n_faces == len(mesh.faces)
    assert np.allclose(animation.vertices[0][animation.faces], mesh.vertices[mesh.faces], atol=1e-6)


def test_weld_applies_frame_0_to_another_frame(horse):
    vertices, faces = horse
    weld = stl.Weld.of(vertices[0][faces])
    moved = weld.vertices(vertices[9][faces])
    assert _same_triangles(moved, weld.faces, vertices[9], faces)
    shuffled = vertices[9][faces][::-1]
    with pytest.raises(FormatError, match="same triangles in the same order"):
        weld.vertices(shuffled, "frame.stl")
    with pytest.raises(FormatError, match="triangles, frame 0 has"):
        weld.vertices(vertices[9][faces][:-1], "frame.stl")


@pytest.mark.parametrize("make, message", [
    (lambda good: good[:-10], "truncated or not STL"),
    (lambda good: b"short", "not an STL file"),
    (lambda good: good[:80] + np.uint32(0).tobytes(), "no triangles"),
    (lambda good: b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nendloop\nendfacet\n",
     "every facet needs 3"),
    (lambda good: b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0\nvertex 0 1 0\n"
     b"endloop\nendfacet\nendsolid\n", "a vertex needs 3 coordinates"),
    (lambda good: b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 q 0\nvertex 0 1 0\n"
     b"endloop\nendfacet\nendsolid\n", "not a number"),
    (lambda good: b"solid x\nendsolid x\n", "no triangles"),
])
def test_malformed_files(tmp_path, make, message):
    good = tmp_path / "good.stl"
    stl.export_mesh(good, np.eye(3), [[0, 1, 2]])
    bad = tmp_path / "bad.stl"
    bad.write_bytes(make(good.read_bytes()))
    with pytest.raises(FormatError) as error:
        stl.read_mesh(bad)
    assert message in str(error.value) and "bad.stl" in str(error.value) and "\n" not in str(error.value)
