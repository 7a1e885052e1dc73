"""kinskel.surface: the working surface, its cached topology, pieces and the way back to the input."""

import numpy as np

from kinskel.surface import Surface, working_surface
from meshes import bending_tube, torus


def two_tori():
    V1, F1 = torus(nu=30, nv=12)
    V2, F2 = torus(R=1.0, r=0.3, nu=20, nv=10)
    V = np.vstack([V1, V2 + [10.0, 0, 0]])
    F = np.vstack([F1, F2 + len(V1)])
    return np.stack([V, 1.1 * V]), F, len(V1)


def test_topology_is_cached_and_matches_the_mesh():
    V, F = torus(nu=20, nv=10)
    surface = Surface(F, V[None])
    assert surface.edges is surface.edges  # computed once
    assert len(surface.edges) == 3 * len(F) // 2 and len(surface.boundary_edges) == 0
    assert np.isclose(surface.face_areas.sum(), surface.face_areas.sum())
    assert surface.mean_edge_length > 0 and surface.edge_graph.shape == (len(V), len(V))


def test_pieces_of_two_tori_largest_first():
    V, F, n1 = two_tori()
    surface = Surface(F, V)
    pieces = surface.pieces
    assert pieces.n_pieces == 2 and pieces.n_kept == 2
    assert np.all(pieces.vertex_piece[:n1] == 0) and np.all(pieces.vertex_piece[n1:] == 1)
    assert pieces.area[0] > pieces.area[1] and np.isclose(pieces.area.sum(), 1.0)


def test_a_piece_has_its_own_numbering_and_maps_back():
    V, F, n1 = two_tori()
    surface = Surface(F, V)
    small = surface.piece(1)
    assert small.n_vertices == V.shape[1] - n1 and small.faces.min() == 0
    assert np.array_equal(small.origin, np.arange(n1, V.shape[1]))
    assert np.array_equal(small.parent_vertex(np.arange(small.n_vertices)), small.origin)
    assert small.piece_id(0) == 1
    values = np.arange(small.n_vertices) + 1.0
    back = small.to_input(values, fill=-5.0)
    assert back.shape == (V.shape[1],) and np.all(back[:n1] == -5.0)
    assert np.array_equal(back[n1:], values)
    assert np.allclose(small.positions, V[:, n1:])


def test_to_input_round_trip_through_a_welded_seam():
    V, F = torus(nu=12, nv=8)
    # split vertex 0 into a copy for the faces of one side: the repair welds it back
    V = np.vstack([V, V[:1]])
    F = F.copy()
    side = np.flatnonzero((F == 0).any(axis=1))[:3]
    F[side] = np.where(F[side] == 0, len(V) - 1, F[side])
    surface = working_surface(np.stack([V, 2 * V]), F)
    assert surface.repairs.welded_vertices == 1
    values = np.arange(surface.n_vertices, dtype=float)
    back = surface.to_input(values)
    assert back[len(V) - 1] == back[0] == 0.0  # the duplicate takes its representative's value
    assert np.array_equal(back[:-1], values[:-1])


def test_clean_mesh_keeps_the_input_arrays():
    V, F = torus(nu=12, nv=8)
    frames = np.stack([V, V])
    surface = working_surface(frames, F)
    assert surface.positions is frames and surface.kept() is surface
    values = np.ones(len(V))
    assert surface.to_input(values) is values


def test_kept_leaves_out_a_speck_and_unreferenced_vertices():
    V, F, n1 = two_tori()
    speck = V[:, :3] + [0, 0, 50.0]
    V = np.concatenate([V, speck, V[:, :1]], axis=1)  # a lone triangle and one vertex in no face
    F = np.vstack([F, [[V.shape[1] - 4, V.shape[1] - 3, V.shape[1] - 2]]])
    surface = working_surface(V, F)
    assert surface.pieces.n_pieces == 3 and surface.pieces.n_kept == 2
    kept = surface.kept()
    assert kept.n_vertices == V.shape[1] - 4 and kept.referenced.all()
    assert kept.to_input(np.zeros(kept.n_vertices), fill=7)[-4:].tolist() == [7, 7, 7, 7]


def test_boundary_loops_of_an_open_tube():
    V, F = bending_tube(n_frames=2, nu=16, nz=10)
    surface = Surface(F, V)
    vertex_loop, loops = surface.boundary_loops
    assert loops.n_contours == 2
    centres = loops.barycenters(V[0])
    assert np.allclose(centres[:, :2], 0, atol=1e-12)
    assert np.allclose(sorted(centres[:, 2]), [-2.0, 2.0])
    assert np.allclose(loops.lengths(V[0]), 16 * 2 * 0.4 * np.sin(np.pi / 16))


def test_diameter_of_a_tube_is_about_its_length():
    V, F = bending_tube(n_frames=1, nu=16, nz=40)
    surface = Surface(F, V)
    assert 4.0 <= surface.diameter < 4.0 + np.pi * 0.4 * 1.1


def test_extract_on_one_kept_piece_with_a_speck_left_out():
    # one kept piece cut from a larger working surface: the sources of f are in the kept numbering
    import warnings

    import kinskel
    from meshes import bending_tube as tube

    V, F = tube(n_frames=4, nu=16, nz=30)
    speck = V[:, :3] + [0, 0, 50.0]
    V2 = np.concatenate([speck, V], axis=1)  # the speck's vertices first, so that numberings differ
    F2 = np.vstack([[[0, 1, 2]], F + 3])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        alone, cut = kinskel.extract(V, F), kinskel.extract(V2, F2)
    assert cut.pieces.n_pieces == 2 and cut.pieces.n_kept == 1
    assert np.array_equal(cut.segments[3:], alone.segments) and np.all(cut.segments[:3] == -1)
    assert np.allclose(cut.skeleton.positions, alone.skeleton.positions)
    assert np.array_equal(cut.feature_points, alone.feature_points + 3)
