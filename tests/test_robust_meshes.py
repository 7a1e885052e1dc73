"""Odd meshes: several pieces, faults that need repair, holes and open tubes, handles (issue 7)."""

import json
import warnings

import numpy as np
import pytest
import scipy.sparse as sp
import trimesh
from scipy.sparse.csgraph import connected_components

import kinskel
from kinskel import synth
from kinskel.exchange.skeleton_json import dumps, load_skeleton, result_to_dict
from kinskel.repair import MIN_PIECE_FACES, repair_mesh
from kinskel.surface import working_surface
from conftest import shared_file
from meshes import bending_tube, random_rigid, star


def extract(*args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return kinskel.extract(*args, **kwargs)


def skeleton_components(skeleton):
    """(number of connected pieces, label of every node) of the skeleton's graph."""
    n = len(skeleton.nodes)
    edges = np.asarray(skeleton.edges).reshape(-1, 2)
    graph = sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)


def skeleton_cycles(skeleton) -> int:
    count, _ = skeleton_components(skeleton)
    return len(skeleton.edges) - len(skeleton.nodes) + count


def nodes_match(a, b, positions_b=None, tol=1e-9):
    """Largest distance from a node of ``a`` to the nearest node of the same kind in ``b`` (and back)."""
    pa, pb = a.positions[0], b.positions[0] if positions_b is None else positions_b
    d = np.linalg.norm(pa[:, None] - pb[None], axis=2)
    d[a.kinds[:, None] != b.kinds[None]] = np.inf
    return max(d.min(axis=1).max(), d.min(axis=0).max())


def diagonal(vertices):
    return float(np.linalg.norm(np.ptp(vertices[0], axis=0)))


@pytest.fixture(scope="module")
def creature():
    return synth.generate("quadruped", faces=3000, frames=6, seed=3)


@pytest.fixture(scope="module")
def creature_result(creature):
    return extract(creature.vertices, creature.faces)


# --- several connected pieces ------------------------------------------------------------------------

@pytest.fixture(scope="module")
def three_pieces(creature):
    """The creature, a rotated copy of it far away, and a small 'eye' (80 faces, well under 1% of the
    area) that only follows the creature rigidly."""
    V, F = creature.vertices, creature.faces
    n = V.shape[1]
    R, _ = random_rigid(2)
    offset = np.array([3.0 * np.ptp(V[0][:, 0]), 0.0, 0.0])
    copy = V @ R.T + offset
    ico = trimesh.creation.icosphere(1)
    eye = np.repeat((0.02 * ico.vertices + V[0].max(axis=0))[None], len(V), axis=0)
    vertices = np.concatenate([V, copy, eye], axis=1)
    faces = np.concatenate([F, F + n, ico.faces + 2 * n])
    return vertices, faces, (R, offset), len(ico.faces), len(ico.vertices)


def test_every_piece_gets_the_skeleton_it_has_alone(creature, creature_result, three_pieces):
    vertices, faces, (R, offset), eye_faces, eye_vertices = three_pieces
    n = creature.vertices.shape[1]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing is left out (issue 17): no warning
        r = kinskel.extract(vertices, faces)
    pieces = r.pieces
    assert pieces.n_pieces == 3 and pieces.n_kept == 3 and pieces.left_out()["count"] == 0
    assert list(pieces.role) == ["analysed", "analysed", "body"]
    # the skeleton has one connected component per piece (three unrelated objects), each node
    # labelled with its piece
    count, label = skeleton_components(r.skeleton)
    assert count == 3 and pieces.n_skeletons == 3
    node_piece = r.skeleton.pieces
    for component in range(count):
        assert len(set(node_piece[label == component])) == 1
    assert set(node_piece) == {0, 1, 2}
    # ... and each creature's is the skeleton of that piece extracted alone (the copy moved rigidly)
    alone = creature_result.skeleton
    for piece, (rotation, shift) in enumerate([(np.eye(3), 0.0), (R, offset)]):
        ids = np.flatnonzero(node_piece == piece)
        sub = kinskel.Skeleton([r.skeleton.nodes[i] for i in ids])
        assert len(ids) == len(alone.nodes)
        moved = alone.positions[0] @ rotation.T + shift
        d = np.linalg.norm(moved[:, None] - sub.positions[0][None], axis=2)
        d[alone.kinds[:, None] != sub.kinds[None]] = np.inf
        assert d.min(axis=1).max() < 1e-6 * diagonal(vertices)
    # the eye, small and moving with neither (it stays still), is an object of its own: one edge, no
    # motion node, f 0 (the single-surface method does not run on it)
    eye_nodes = np.flatnonzero(node_piece == 2)
    assert len(eye_nodes) == 2 and not any(r.skeleton.nodes[i].kind == "motion" for i in eye_nodes)
    assert np.all(r.segments >= 0) and np.all(r.f[2 * n:] == 0)
    assert np.all(pieces.vertex_piece[2 * n:] == 2)


def test_pieces_are_reported_in_skeleton_json(three_pieces, tmp_path):
    vertices, faces, _, eye_faces, _ = three_pieces
    r = extract(vertices, faces)
    path = tmp_path / "skeleton.json"
    path.write_text(dumps(result_to_dict(r)))
    doc = json.loads(path.read_text())
    assert doc["pieces"]["count"] == 3 and doc["pieces"]["kept"] == 3 and doc["pieces"]["skeletons"] == 3
    assert doc["pieces"]["left_out"]["faces"] == 0
    assert [p["role"] for p in doc["pieces"]["pieces"]] == ["analysed", "analysed", "body"]
    assert doc["parameters"]["min_piece_area"] == 0.01
    skeleton, _ = load_skeleton(path)
    assert np.array_equal(skeleton.pieces, r.skeleton.pieces)


def test_min_piece_area_keeps_or_leaves_out_a_piece(three_pieces):
    vertices, faces, *_ = three_pieces
    # with no area limit the eye (80 faces >= MIN_PIECE_FACES) runs the single-surface method
    r = extract(vertices, faces, min_piece_area=0.0)
    assert r.pieces.n_kept == 3 and skeleton_components(r.skeleton)[0] == 3
    assert list(r.pieces.role) == ["analysed"] * 3
    assert np.all(r.segments >= 0)
    # a rigid piece has no motion nodes of its own
    assert not any(node.kind == "motion" for node in r.skeleton.nodes if node.piece == 2)
    # a piece of fewer than MIN_PIECE_FACES faces does not, whatever its area: far from the others, it is
    # an object of its own (one edge); a triangle too (it cannot be fitted) is left out
    tetra = np.array([[0, 1, 2], [0, 3, 1], [1, 3, 2], [2, 3, 0]]) + vertices.shape[1]
    big = np.repeat(np.array([[0, 0, 0], [50, 0, 0], [0, 50, 0], [0, 0, 50.0]])[None], len(vertices), 0)
    speck = np.repeat(np.array([[0, 0, -90], [1, 0, -90], [0, 1, -90.0]])[None], len(vertices), 0)
    r = extract(np.concatenate([vertices, big, speck], 1),
                np.vstack([faces, tetra, [[4, 5, 6]] + np.array(vertices.shape[1])]), min_piece_area=0.0)
    assert len(tetra) < MIN_PIECE_FACES
    role = r.pieces.role[r.pieces.vertex_piece]  # of every vertex
    assert np.all(role[:-7] == "analysed") and np.all(role[-7:-3] == "body")
    assert np.all(role[-3:] == "left out")
    assert np.all(r.segments[-7:-3] >= 0) and np.all(r.segments[-3:] == -1)
    assert skeleton_components(r.skeleton)[0] == 4 and r.pieces.left_out()["faces"] == 1
    assert any("left out 1 piece(s) too small or flat to fit" in w for w in r.warnings)


def test_rig_and_viewer_work_on_several_pieces(three_pieces):
    import kinskel.rig as kr
    from kinskel.render.viewer import viewer_data

    vertices, faces, *_ = three_pieces
    anim = kinskel.Animation(vertices, faces)
    r = extract(anim)
    rig = kr.build_rig(anim, result=r)  # the default kinematic chain, fitted to convergence
    assert len(rig.parents) == len(r.skeleton.edges)
    assert kr.reconstruction_error(rig, vertices)["max"] < 1.0  # % of the diagonal
    data = viewer_data(anim, r.deviation, r.segments, r.skeleton)
    assert data["skeleton"]["edges"] == r.skeleton.edges.tolist()


# --- repair ------------------------------------------------------------------------------------------

def same_result(clean, repaired, n, diag):
    """The repaired input gives the clean input's skeleton, and its first n vertices the same outputs."""
    assert repaired.skeleton.counts() == clean.skeleton.counts()
    assert nodes_match(clean.skeleton, repaired.skeleton) < 1e-6 * diag
    assert np.array_equal(repaired.segments[:n], clean.segments)
    assert np.allclose(repaired.f[:n], clean.f, atol=1e-9 * diag)


def test_duplicate_vertices_are_welded_and_keep_the_input_numbering(creature, creature_result):
    V, F = creature.vertices, creature.faces
    n = V.shape[1]
    # split the mesh in two along a seam: the second half of the faces uses copies of the shared vertices
    half = len(F) // 2
    shared = np.intersect1d(F[:half], F[half:])
    copy_of = np.full(n, -1)
    copy_of[shared] = n + np.arange(len(shared))
    second = F[half:].copy()
    second[np.isin(second, shared)] = copy_of[second[np.isin(second, shared)]]
    vertices = np.concatenate([V, V[:, shared]], axis=1)
    r = extract(vertices, np.vstack([F[:half], second]))
    assert r.repairs.welded_vertices == len(shared) > 10
    assert r.segments.shape == r.f.shape == r.deviation.shape == (n + len(shared),)
    same_result(creature_result, r, n, diagonal(V))
    assert np.array_equal(r.segments[n:], r.segments[shared])  # a copy has its original's values
    # vertices that meet in frame 0 only (they part later) are not welded: the seam stays open
    parted = vertices.copy()
    parted[1:, n:] += 0.01 * diagonal(V)
    r = extract(parted, np.vstack([F[:half], second]))
    assert r.repairs.welded_vertices == 0 and r.input["boundary_edges"] > 0


def test_degenerate_duplicate_and_unreferenced_are_dropped_or_ignored(creature, creature_result):
    V, F = creature.vertices, creature.faces
    n = V.shape[1]
    degenerate = np.array([[0, 0, 1], [5, 6, 5], [7, 7, 7]])
    duplicates = np.vstack([F[:4], F[10:13, ::-1], F[20:21, [1, 2, 0]]])
    stray = np.repeat(np.random.default_rng(0).normal(size=(1, 5, 3)), len(V), axis=0)
    r = extract(np.concatenate([V, stray], axis=1), np.vstack([F, degenerate, duplicates]))
    assert r.repairs.degenerate_faces == 3
    assert r.repairs.duplicate_faces == 8
    assert r.repairs.unreferenced_vertices == 5
    same_result(creature_result, r, n, diagonal(V))
    assert np.all(r.segments[n:] == -1) and np.all(r.f[n:] == 0) and np.all(r.deviation[n:] == 0)


def test_zero_area_faces_are_kept():
    # a T-junction fix: a vertex in the middle of an edge, one side split in two, the other side closed
    # by a sliver of zero area; the mesh stays closed
    sphere = trimesh.creation.icosphere(3)
    V, F = sphere.vertices, sphere.faces
    fa, fb = sphere.face_adjacency[0]
    a, b = sphere.face_adjacency_edges[0]
    row = list(F[fa])
    if row[(row.index(a) + 1) % 3] != b:
        fa, fb = fb, fa
        row = list(F[fa])
    c = [x for x in row if x not in (a, b)][0]
    m = len(V)
    faces = np.vstack([np.delete(F, fa, axis=0), [[a, m, c], [m, b, c], [a, b, m]]])
    vertices = np.vstack([V, 0.5 * (V[a] + V[b])])
    mesh = repair_mesh(vertices[None], faces)
    assert mesh.repairs.zero_area_faces == 1 and not mesh.repairs.changed
    r = extract(np.stack([vertices, 1.1 * vertices]), faces)
    assert r.input["boundary_edges"] == 0 and r.reeb.n_cycles == 0
    assert np.all(r.segments >= 0) and np.all(np.isfinite(r.f))


def test_a_non_manifold_flap_is_cut_off_and_follows_the_creature(creature, creature_result):
    V, F = creature.vertices, creature.faces
    n = V.shape[1]
    a, b = F[0, 0], F[0, 1]
    tip = V[:, a:a + 1] + 0.05 * diagonal(V)
    r = extract(np.concatenate([V, tip], axis=1), np.vstack([F, [[a, b, n]]]))
    assert r.repairs.non_manifold_edges == 1
    assert r.repairs.non_manifold_vertices == 2 and r.repairs.vertex_copies == 2
    # the flap, one face, cannot be fitted: it follows the piece it touches (issue 17)
    assert r.pieces.n_pieces == 2 and r.pieces.left_out()["faces"] == 0
    assert list(r.pieces.role) == ["analysed", "follows"]
    same_result(creature_result, r, n, diagonal(V))
    assert r.segments[n] == r.segments[a]


def test_a_non_manifold_vertex_is_split_and_each_side_has_a_skeleton():
    # two stars that touch at the tip of a spike: the tip vertex is shared by two fans of faces
    V, F, _ = star(4, seed=1, subdivisions=3)
    n = len(V)
    tip = int(np.argmax(np.linalg.norm(V, axis=1)))
    mirror = 2 * V[tip] - V  # the point reflection through the tip: the tips coincide
    faces = np.vstack([F, F[:, ::-1] + n])
    faces[faces == tip + n] = tip
    vertices = np.vstack([V, mirror])
    frames = np.stack([vertices, 1.05 * vertices])
    alone = extract(np.stack([V, 1.05 * V]), F)
    r = extract(frames, faces)
    assert r.repairs.non_manifold_vertices == 1 and r.repairs.vertex_copies == 1
    assert r.repairs.unreferenced_vertices == 1  # the mirror's own copy of the tip
    assert r.pieces.n_kept == 2 and skeleton_components(r.skeleton)[0] == 2
    assert r.segments.shape == (2 * n,) and r.segments[tip + n] == -1
    for piece in (0, 1):
        tips = [nd for nd in r.skeleton.nodes if nd.piece == piece and nd.critical == "minimum"]
        assert len(tips) == alone.reeb.counts()["minima"]
    assert all(0 <= node.vertex < 2 * n for node in r.skeleton.topological_nodes)


@pytest.mark.parametrize("case", ["flaps", "flaps-past-max-passes", "closed"])
def test_face_fans_are_the_components_of_the_corner_graph(case, monkeypatch):
    # label passes (or, past max_passes, scipy's components; or on a closed oriented mesh, the cycles
    # around the vertices) number the fans as scipy's components do, on two stars that share a vertex,
    # with a hole, a flap on an edge and a face turned over, or closed
    from kinskel import repair
    from kinskel.geometry import mesh_edges

    V, F, _ = star(3, seed=2, subdivisions=2)
    n = len(V)
    more = [] if case == "closed" else [[F[0, 0], F[0, 1], 2 * n], F[5, ::-1]]
    faces = np.vstack([F if case == "closed" else F[1:], F[:, ::-1] + n] + ([np.array(more)] if more else []))
    faces[faces == n + int(F[7, 2])] = int(F[7, 2])  # the two copies share a vertex
    edges, face_edges = mesh_edges(faces)
    partner, n_bad = repair._glued_sides(faces, face_edges, len(edges))
    assert (n_bad == 0) == (case == "closed")
    cycles = repair._lowest_on_cycles(repair._corner_neighbours(faces, partner), 64)
    assert (cycles is not None) == (case == "closed")  # a hole's fans are paths, not cycles
    neighbours = repair._corner_neighbours(faces, partner)
    corners = neighbours.shape[1]
    graph = sp.coo_matrix((np.ones(2 * corners), (np.tile(np.arange(corners), 2), neighbours.ravel())),
                          shape=(corners, corners))
    expected = connected_components(graph, directed=False)[1]
    if case == "flaps-past-max-passes":
        real = repair._lowest_in_component
        monkeypatch.setattr(repair, "_lowest_in_component", lambda nb: real(nb, max_passes=1))
    assert np.array_equal(repair.face_fans(faces, partner), expected)


def test_repair_is_a_no_op_on_a_clean_mesh(creature):
    surface = working_surface(creature.vertices, creature.faces)
    assert not surface.repairs.changed and surface.repairs.describe() == "none"
    assert np.array_equal(surface.faces, creature.faces)
    assert surface.positions is creature.vertices
    assert surface.to_input(np.arange(surface.n_vertices)) is not None


# --- holes and open tubes ----------------------------------------------------------------------------

def test_a_tiny_hole_does_not_change_the_skeleton(creature, creature_result):
    V, F = creature.vertices, creature.faces
    rest = V[0]
    centre = rest.mean(axis=0)
    top = int(np.argmax(rest[:, 1] - 5 * np.abs(rest[:, 0] - centre[0]) - 5 * np.abs(rest[:, 2] - centre[2])))
    around = np.flatnonzero((F == top).any(axis=1))[:3]
    r = extract(V, np.delete(F, around, axis=0))
    assert r.input["boundary_edges"] > 0
    assert r.skeleton.counts() == creature_result.skeleton.counts()
    assert r.reeb.n_cycles == 0
    assert nodes_match(creature_result.skeleton, r.skeleton) < 0.02 * diagonal(V)


def test_an_open_tube_gives_a_line_with_its_ends_at_the_rims():
    vertices, faces = bending_tube(n_frames=6)
    r = extract(vertices, faces)
    s = r.skeleton
    degree = np.bincount(s.edges.ravel(), minlength=len(s.nodes))
    assert skeleton_cycles(s) == 0 and skeleton_components(s)[0] == 1
    assert degree.max() <= 2 and (degree == 1).sum() == 2  # a path
    ends = [s.nodes[i] for i in np.flatnonzero(degree == 1)]
    for node in ends:
        # at the rim's barycenter (the tube's axis, z = -2 or 2), in every frame
        rim = np.flatnonzero(np.isclose(vertices[0][:, 2], np.sign(node.position[2]) * 2.0))
        assert np.allclose(node.positions, vertices[:, rim].mean(axis=1), atol=1e-9)
    assert len(s.motion_nodes) >= 1


def test_the_shared_cylinder_has_its_tips_at_the_rim_centres():
    with np.load(shared_file("cylinder-poses-1.npz")) as data:
        V, F = data["vertices"], data["faces"]
    r = extract(V, F)
    tips = [n for n in r.skeleton.topological_nodes if n.critical == "minimum"]
    assert len(tips) == 2 and skeleton_cycles(r.skeleton) == 0
    edges = kinskel.Animation(V, F).boundary_edges
    graph = sp.coo_matrix((np.ones(len(edges)), tuple(edges.T)), shape=(V.shape[1],) * 2)
    loop = connected_components(graph, directed=False)[1]
    for node in tips:
        rim = np.unique(edges[loop[edges[:, 0]] == loop[node.vertex]])
        assert np.allclose(node.position, V[0, rim].mean(axis=0), atol=1e-3 * diagonal(V))


def test_a_hole_in_a_tube_wall_longer_than_the_persistence_is_a_real_boundary():
    vertices, faces = bending_tube(n_frames=6)
    centres = vertices[0][faces].mean(axis=1)
    window = np.linalg.norm(centres - [0.4, 0.0, -1.0], axis=1) < 0.5
    r = extract(vertices, faces[~window])
    # the contours split around the window: the Reeb graph and the skeleton keep a loop there
    assert r.reeb.n_cycles == 1 and skeleton_cycles(r.skeleton) == 1
    # folded when the persistence is longer than the window's extent in f
    r = extract(vertices, faces[~window], persistence=0.5)
    assert r.reeb.n_cycles == 0 and skeleton_cycles(r.skeleton) == 0


# --- genus > 0 ---------------------------------------------------------------------------------------

def test_the_skeleton_of_a_ring_keeps_its_cycle():
    ring = synth.generate("ring", faces=4000, frames=8, seed=1)
    r = extract(ring.vertices, ring.faces)
    assert r.reeb.n_cycles == 1
    assert skeleton_cycles(r.skeleton) == 1 and skeleton_components(r.skeleton)[0] == 1
    assert len(r.skeleton.motion_nodes) >= 3  # the arms' joints
    # the cycle runs around the ring's hole: what is left after pruning the leaves again and again
    # surrounds the ring's centre in its plane (xy)
    s = r.skeleton
    alive = np.ones(len(s.nodes), dtype=bool)
    while True:  # a loop over pruning rounds of a small graph
        live_edges = s.edges[alive[s.edges].all(axis=1)]
        degree = np.bincount(live_edges.ravel(), minlength=len(s.nodes))
        leaves = alive & (degree <= 1)
        if not leaves.any():
            break
        alive &= ~leaves
    core = s.positions[0][alive]
    centre = ring.vertices[0].mean(axis=0)
    angles = np.sort(np.arctan2(core[:, 1] - centre[1], core[:, 0] - centre[0]))
    gaps = np.diff(np.r_[angles, angles[0] + 2 * np.pi])
    assert len(core) >= 3 and gaps.max() < np.pi  # no half of the circle is empty
