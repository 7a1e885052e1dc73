"""OFF: round trip, header variants, polygons, and malformed files."""

from __future__ import annotations

import numpy as np
import pytest

from kinskel.errors import FormatError
from kinskel.exchange import load, off


def test_round_trip_of_a_real_mesh_is_exact(tmp_path, horse):
    vertices, faces = horse
    off.export_mesh(tmp_path / "h.off", vertices[11], faces)
    v, f = off.read_mesh(tmp_path / "h.off")
    assert np.array_equal(v.astype(np.float32), vertices[11]) and np.array_equal(f, faces)
    assert load(tmp_path / "h.off").n_vertices == len(vertices[11])


def test_counts_on_the_header_line_colours_comments_and_polygons():
    text = (b"COFF 5 2 0\n# comment\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n1 1 0 0 0 255 255\n"
            b"0 1 0 1 1 1 255\n2 2 0 1 1 1 255\n\n4 0 1 2 3\n3 2 4 3 0.5 0.5 0.5\n")
    vertices, faces = off.parse(text)
    assert vertices.tolist()[:2] == [[0, 0, 0], [1, 0, 0]]
    assert faces.tolist() == [[0, 1, 2], [0, 2, 3], [2, 4, 3]]


@pytest.mark.parametrize("text, message", [
    (b"PLY\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", "not an OFF file"),
    (b"4OFF\n3 1 0\n0 0 0 0\n1 0 0 0\n0 1 0 0\n3 0 1 2\n", "4-dimensional"),
    (b"OFF BINARY\n", "binary OFF"),
    (b"OFF\nthree 1 0\n", "counts line"),
    (b"OFF\n3 1 0\n0 0 0\n1 0 0\n", "truncated"),
    (b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 5\n", "does not exist"),
    (b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n4 0 1 2\n", "declares 4 corners"),
    (b"OFF\n3 1 0\n0 0 0\n1 0\n0 1 0\n3 0 1 2\n", "fewer than 3 coordinates"),
    (b"OFF\n3 1 0\n0 0 0\n1 a 0\n0 1 0\n3 0 1 2\n", "not a number"),
    (b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1.5 2\n", "not an integer"),
    (b"", "empty file"),
])
def test_malformed_files(tmp_path, text, message):
    path = tmp_path / "bad.off"
    path.write_bytes(text)
    with pytest.raises(FormatError) as error:
        off.read_mesh(path)
    assert message in str(error.value) and "bad.off" in str(error.value) and "\n" not in str(error.value)
