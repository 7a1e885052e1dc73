"""kinskel.geometry: the free functions on mesh arrays."""

import numpy as np
from scipy.spatial.transform import Rotation

import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from kinskel.geometry import (boundary_edges, boundary_loops, components, face_areas, face_labels,
                              face_normals, kabsch_trace, level_segments, mesh_edges, point_major,
                              rigid_motions, row_norms, sorted_quantiles, vertex_normals)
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


def test_kabsch_trace_is_the_fits_signed_sum_of_singular_values():
    rng = np.random.default_rng(4)
    H = rng.normal(size=(400, 3, 3)) * 10.0 ** rng.uniform(-3, 3, size=(400, 1, 1))
    H = np.concatenate([H, [np.zeros((3, 3)), np.diag([1.0, 0, 0]), np.diag([1.0, 1, -1]), np.eye(3)]])
    S = np.linalg.svd(H, compute_uv=False)
    expected = S[:, 0] + S[:, 1] + np.where(np.linalg.det(H) < 0, -1.0, 1.0) * S[:, 2]
    np.testing.assert_allclose(kabsch_trace(H), expected, rtol=1e-13, atol=1e-13 * S[:, :1].max())
    # the residual of a rigid fit: what spread - 2 trace leaves is the Kabsch fit's
    rest = rng.normal(size=(40, 3))
    moving = rest @ Rotation.random(random_state=5).as_matrix().T + 0.01 * rng.normal(size=(40, 3))
    R, t = rigid_motions(rest, moving[None])
    P, Q = rest - rest.mean(axis=0), moving - moving.mean(axis=0)
    residual = (P ** 2).sum() + (Q ** 2).sum() - 2 * kabsch_trace(P.T @ Q)
    assert np.isclose(residual, ((rest @ R[0].T + t[0] - moving) ** 2).sum())
    assert kabsch_trace(H.reshape(2, 202, 3, 3)).shape == (2, 202)


def test_row_norms_and_point_major_copies():
    x = np.random.default_rng(6).normal(size=(7, 50, 3)) * 1e3
    assert np.array_equal(row_norms(x), np.linalg.norm(x, axis=-1))
    assert np.array_equal(point_major(x), x.transpose(1, 0, 2)) and point_major(x).flags.c_contiguous
    assert point_major(x, max_bytes=100) is None and point_major(x, max_frames=3) is None
    for y in (x.astype(np.float32), x.astype(np.float16), x[:, ::2], np.zeros((3, 0, 3))):
        assert np.array_equal(point_major(y), y.transpose(1, 0, 2)) and point_major(y).dtype == y.dtype


def test_sorted_quantiles_are_numpys_to_the_last_bit():
    rng = np.random.default_rng(3)
    q = np.concatenate([np.linspace(0.02, 0.98, 49), [0.0, 0.5, 1.0], rng.uniform(size=20)])
    for n in (1, 2, 3, 10, 49, 1000):
        for values in (rng.normal(size=n) * 1e3, np.round(rng.normal(size=n), 1)):  # ties too
            values = np.sort(values)
            assert np.array_equal(sorted_quantiles(values, q), np.quantile(values, q))


def test_components_of_small_graphs_are_scipys_labels():
    rng = np.random.default_rng(4)
    for _ in range(300):  # small graphs take the union-find, with self-loops and repeated edges
        n = int(rng.integers(1, 60))
        edges = rng.integers(0, n, size=(int(rng.integers(0, 80)), 2))
        graph = sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
        count, label = connected_components(graph, directed=False)
        got_count, got = components(edges, n)
        assert got_count == count and np.array_equal(got, label) and got.dtype == label.dtype


def test_contour_barycenters_from_point_major_frames_are_the_same():
    V, F = bending_tube(n_frames=5, nu=16, nz=20)
    f = V[0, :, 2]
    corners = np.take_along_axis(F, np.argsort(f[F], axis=1), axis=1)
    value = 0.5 * (f[corners[:, 0]] + f[corners[:, 2]])
    crossed = (f[corners[:, 0]] < value) & (value < f[corners[:, 2]])
    corners, value = corners[crossed], value[crossed]
    contours = level_segments(corners, f, value, f[corners[:, 1]] > value, np.arange(len(value)) % 3, 3)
    assert np.array_equal(contours.barycenters(V, point_major(V)), contours.barycenters(V))
    empty = contours.subset(np.zeros(0, dtype=np.int64))
    assert contours.barycenters(V, point_major(V)).shape == (5, 3, 3)
    assert empty.barycenters(V, point_major(V)).shape == (5, 0, 3)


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


def test_sorted_unique_is_numpys_unique():
    from kinskel.geometry import sorted_unique

    rng = np.random.default_rng(3)
    for values in (rng.integers(-5, 40, 300), rng.integers(0, 3, (7, 4)), np.zeros(0, dtype=np.int64),
                   rng.normal(size=50).round(1), np.array([0.0, -0.0, 1.5, 1.5, -2.0])):
        got, want = sorted_unique(values), np.unique(values)
        assert got.dtype == want.dtype and got.tobytes() == want.tobytes()


def test_sorts_with_a_bound_pack_keys_and_positions_and_give_numpys_results():
    from kinskel.geometry import _PACKED_SORT, _unique_inverse, sort_order

    keys = np.random.default_rng(1).integers(0, 1000, 3 * _PACKED_SORT)
    expected = np.unique(keys, return_inverse=True)
    for bound in (1000, 1 << 62):  # packed, and too wide to pack
        found = _unique_inverse(keys, bound=bound)
        assert np.array_equal(found[0], expected[0]) and np.array_equal(found[1], expected[1])
        order, ordered = sort_order(keys, bound=bound, stable=True)
        assert np.array_equal(order, np.argsort(keys, kind="stable"))
        assert np.array_equal(ordered, np.sort(keys))
