"""OBJ: the vectorised reader on the record variants people write, writers, and malformed files."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from kinskel.errors import FormatError, InputError
from kinskel.exchange import load, obj
from kinskel.geometry import face_labels


def test_round_trip_of_a_real_mesh_is_exact(tmp_path, horse):
    vertices, faces = horse
    obj.export_mesh(tmp_path / "horse.obj", vertices[3], faces)
    v, f = obj.read_mesh(tmp_path / "horse.obj")
    assert np.array_equal(v.astype(np.float32), vertices[3])
    assert np.array_equal(f, faces)


def test_reads_what_trimesh_reads(tmp_path, horse):
    vertices, faces = horse
    obj.export_mesh(tmp_path / "horse.obj", vertices[0], faces)
    mesh = trimesh.load(tmp_path / "horse.obj", process=False)
    v, f = obj.read_mesh(tmp_path / "horse.obj")
    assert np.allclose(v, mesh.vertices) and np.array_equal(f, mesh.faces)


def test_slashes_polygons_negative_indices_comments_and_extra_columns():
    text = (b"# a square and a triangle\n"
            b"mtllib x.mtl\no thing\n"
            b"v 0 0 0\nv 1 0 0 1.0\nvt 0 0\nvn 0 0 1\n"
            b"  v 1 1 0   # indented, with a comment\n"
            b"v 0 1 0 0.5 0.5 0.5\n"
            b"g part\nusemtl m\ns 1\n"
            b"f 1/1/1 2/1/1 3/1/1 4/1/1\n"
            b"f -4//1 -2//1 -1//1\n"
            b"l 1 2\n")
    vertices, faces = obj.parse(text)
    assert vertices.tolist() == [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]
    assert faces.tolist() == [[0, 1, 2], [0, 2, 3], [0, 2, 3]]


def test_crlf_and_no_final_newline():
    vertices, faces = obj.parse(b"v 0 0 0\r\nv 1 0 0\r\nv 0 1 0\r\nf 1 2 3")
    assert len(vertices) == 3 and faces.tolist() == [[0, 1, 2]]


def test_faces_interleaved_with_vertices():
    vertices, faces = obj.parse(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nv 1 1 0\nf 2 4 3\nf -1 -3 -2\n")
    assert len(vertices) == 4
    assert faces.tolist() == [[0, 1, 2], [1, 3, 2], [3, 1, 2]]


def test_load_gives_a_one_frame_animation(tmp_path):
    (tmp_path / "t.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    animation = load(tmp_path / "t.obj")
    assert animation.n_frames == 1 and animation.n_faces == 1


@pytest.mark.parametrize("text, message", [
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\n", "no faces"),
    ("f 1 2 3\n", "no vertices"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n", "line 4: a face refers to a vertex that does not exist"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "line 4: a face refers to vertex 0"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n", "line 4: a face with 2 corners"),
    ("v 0 0 0\nv 1 0\nv 0 1 0\nf 1 2 3\n", "line 2: a vertex with 2 coordinates"),
    ("v 0 0 0\nv 1 zero 0\nv 0 1 0\nf 1 2 3\n", "not a number"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n", "not a number"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3.5\n", "not a number"),
])
def test_malformed_files_give_one_line_errors_naming_the_file(tmp_path, text, message):
    path = tmp_path / "bad.obj"
    path.write_text(text)
    with pytest.raises(FormatError) as error:
        obj.read_mesh(path)
    assert message in str(error.value) and str(path) in str(error.value)
    assert "\n" not in str(error.value)


def test_truncated_file(tmp_path, horse):
    vertices, faces = horse
    obj.export_mesh(tmp_path / "horse.obj", vertices[0], faces)
    data = (tmp_path / "horse.obj").read_bytes()
    (tmp_path / "cut.obj").write_bytes(data[: len(data) // 3])  # cut inside the vertex block
    with pytest.raises(FormatError, match="cut.obj"):
        obj.read_mesh(tmp_path / "cut.obj")


def test_missing_file():
    with pytest.raises(InputError, match="no such file"):
        obj.read_mesh("/nonexistent/x.obj")


def test_segmented_obj_has_one_group_per_segment(tmp_path, horse):
    vertices, faces = horse
    labels = (vertices[0][:, 0] > np.median(vertices[0][:, 0])).astype(int)
    labels[:10] = -1
    obj.export_segmented_obj(tmp_path / "seg.obj", vertices[0], faces, labels)
    text = (tmp_path / "seg.obj").read_text()
    groups = [line for line in text.splitlines() if line.startswith("g ")]
    assert groups == ["g unassigned", "g segment_0", "g segment_1"]
    # the mesh reads back whole, and each group holds the faces of its segment
    v, f = obj.read_mesh(tmp_path / "seg.obj")
    assert len(v) == len(vertices[0]) and len(f) == len(faces)
    per_face = face_labels(labels, faces)
    block = text.split("g segment_1\n")[1]
    assert block.count("\nf ") + 1 == np.sum(per_face == 1)
    assert {tuple(r) for r in f.tolist()} == {tuple(r) for r in faces.tolist()}
    scene = trimesh.load(tmp_path / "seg.obj", process=False, group_material=False, split_object=True)
    assert scene is not None


def test_segmented_obj_rejects_labels_of_the_wrong_length(tmp_path):
    with pytest.raises(InputError, match="labels"):
        obj.export_segmented_obj(tmp_path / "x.obj", np.zeros((3, 3)), [[0, 1, 2]], [0, 1])
