"""kinskel.geometry: the free functions on mesh arrays."""

import numpy as np
from scipy.spatial.transform import Rotation

from kinskel.geometry import (boundary_edges, boundary_loops, face_areas, face_labels, face_normals,
                              level_segments, mesh_edges, rigid_motions, vertex_normals)
from meshes import bending_tube, torus


def test_edges_of_two_triangles():
    edges, face_edges = mesh_edges(np.array([[0, 1, 2], [2, 1, 3]]))
    assert edges.tolist() == [[0, 1], [0, 2], [1, 2], [1, 3], [2, 3]]
    assert face_edges.tolist() == [[0, 2, 1], [2, 3, 4]]
    assert boundary_edges(edges, face_edges).tolist() == [[0, 1], [0, 2], [1, 3], [2, 3]]


def test_a_closed_torus_has_no_boundary_and_euler_zero():
    V, F = torus()
    edges, face_edges = mesh_edges(F)
    assert len(V) - len(edges) + len(F) == 0
    assert len(boundary_edges(edges, face_edges)) == 0


def test_areas_of_a_unit_square_and_a_scaled_triangle():
    V = np.array([[0., 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    F = np.array([[0, 1, 2], [0, 2, 3]])
    assert np.allclose(face_areas(V, F), [0.5, 0.5])
    assert np.allclose(face_areas(np.stack([V, 3 * V]), F), [[0.5, 0.5], [4.5, 4.5]])


def test_torus_area_is_four_pi_squared_r_big_r():
    V, F = torus(R=2.0, r=0.5, nu=200, nv=100)
    assert abs(face_areas(V, F).sum() / (4 * np.pi ** 2 * 2.0 * 0.5) - 1) < 2e-3


def test_normals_of_a_square_point_up():
    V = np.array([[0., 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [5, 5, 5]])
    F = np.array([[0, 1, 2], [0, 2, 3]])
    assert np.allclose(face_normals(V, F), [[0, 0, 1], [0, 0, 1]])
    normals = vertex_normals(V, F)
    assert np.allclose(normals[:4], [0, 0, 1]) and np.allclose(normals[4], [0, 0, 1])  # in no face: +Z
    assert np.allclose(face_normals(V, np.array([[0, 1, 1]])), 0)  # degenerate


def test_vertex_normals_of_a_torus_point_away_from_its_core():
    V, F = torus()
    normals = vertex_normals(V, F)
    ring = V.copy()
    ring[:, 2] = 0
    core = 2.0 * ring / np.linalg.norm(ring, axis=1, keepdims=True)
    outward = (V - core) / np.linalg.norm(V - core, axis=1, keepdims=True)
    assert np.einsum("ij,ij->i", normals, outward).min() > 0.99


def test_kabsch_recovers_a_known_rotation_per_frame():
    rng = np.random.default_rng(0)
    rest = rng.normal(size=(50, 3))
    R = Rotation.random(4, random_state=1).as_matrix()
    t = rng.normal(size=(4, 3))
    moving = np.einsum("tij,nj->tni", R, rest) + t[:, None]
    R_fit, t_fit = rigid_motions(rest, moving)
    assert np.allclose(R_fit, R) and np.allclose(t_fit, t)
    assert np.allclose(np.linalg.det(R_fit), 1.0)


def test_kabsch_ignores_points_of_zero_weight():
    rng = np.random.default_rng(2)
    rest = rng.normal(size=(30, 3))
    R = Rotation.random(random_state=3).as_matrix()
    moving = (rest @ R.T)[None].copy()
    moving[0, :5] += 10.0  # outliers
    weights = np.r_[np.zeros(5), np.ones(25)]
    R_fit, _ = rigid_motions(rest, moving, weights)
    assert np.allclose(R_fit[0], R)


def test_boundary_loops_of_an_open_tube_are_its_two_rims():
    V, F = bending_tube(n_frames=1, nu=16, nz=10)
    edges, face_edges = mesh_edges(F)
    loop, n_loops = boundary_loops(boundary_edges(edges, face_edges), V.shape[1])
    z = V[0, :, 2]
    assert n_loops == 2
    assert set(loop[z == z.min()]) == {0} and set(loop[z == z.max()]) == {1}
    assert np.all(loop[(z > z.min()) & (z < z.max())] == -1)


def test_level_segments_on_one_triangle():
    f = np.array([0.0, 1.0, 2.0])
    corners = np.array([[0, 1, 2], [0, 1, 2]])
    value = np.array([0.5, 1.5])
    segments = level_segments(corners, f, value, value < f[1], np.array([0, 1]), 2)
    p = np.array([[0., 0, 0], [1, 0, 0], [1, 1, 0]])
    p1, p2 = segments.points(p)
    assert np.allclose(p1, [[0.25, 0.25, 0], [0.75, 0.75, 0]])  # on the side from f=0 to f=2
    assert np.allclose(p2, [[0.5, 0, 0], [1, 0.5, 0]])          # on the side the middle corner shares
    assert np.allclose(segments.lengths(p), np.linalg.norm(p2 - p1, axis=1))


def test_face_labels_take_the_majority_of_corners():
    labels = np.array([0, 1, 1, 2])
    assert face_labels(labels, np.array([[0, 1, 2], [0, 1, 3], [3, 3, 0]])).tolist() == [1, 0, 3 - 1]
