"""kinskel.simplify: the simplified working surface above the vertex budget keeps the topology, carries
every vertex, changes nothing below the budget, and gives the full route's skeleton."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import kinskel
from kinskel import simplify
from kinskel.geometry import mesh_edges
from kinskel.surface import working_surface
from meshes import bending_tube, double_torus, torus
from conftest import shared_file


def _euler(faces: np.ndarray) -> int:
    used = np.unique(faces)
    return len(used) - len(mesh_edges(faces)[0]) + len(faces)


def _manifold(faces: np.ndarray) -> bool:
    _, face_edges = mesh_edges(faces)
    return bool(np.bincount(face_edges.ravel()).max() <= 2)


@pytest.mark.parametrize("mesh", [torus, double_torus], ids=["torus", "double-torus"])
def test_decimation_keeps_the_topology_and_carries_every_vertex(mesh):
    V, F = mesh()
    keep, faces, cluster = simplify.decimate(V, F, len(V) // 3)
    assert len(keep) == len(V) // 3  # one pass from the queue reaches the budget exactly
    assert _euler(faces) == _euler(F) and _manifold(faces)
    assert np.array_equal(np.unique(faces), np.arange(len(keep)))
    assert (cluster >= 0).all() and np.array_equal(cluster[keep], np.arange(len(keep)))


def test_decimation_keeps_the_rim_of_an_open_tube():
    frames, F = bending_tube()
    V = frames[0]
    keep, faces, _ = simplify.decimate(V, F, len(V) // 2)
    rim = np.unique(mesh_edges(F)[0][np.bincount(mesh_edges(F)[1].ravel()) == 1])
    assert np.isin(rim, keep).all() and _euler(faces) == _euler(F)


def test_below_the_budget_the_surface_is_the_full_one():
    frames, F = bending_tube()
    surface = working_surface(frames, F)
    working, cluster = simplify.within_budget(surface, surface.n_vertices)
    assert working is surface and cluster is None


def test_the_simplified_surface_moves_with_the_input():
    frames, F = bending_tube()
    surface = working_surface(frames, F)
    working, cluster = simplify.within_budget(surface, surface.n_vertices // 2)
    kept = surface.origin[working.parent_vertex(np.arange(working.n_vertices))]
    np.testing.assert_array_equal(working.positions, frames[:, kept])
    np.testing.assert_array_equal(working.representative, cluster)


@pytest.fixture
def forced_budget(monkeypatch):
    def force(n_vertices: int, geodesic: int | None = None):
        monkeypatch.setattr(simplify, "VERTEX_BUDGET", n_vertices)
        if geodesic is not None:
            monkeypatch.setattr(simplify, "GEODESIC_BUDGET", geodesic)
    return force


def _topology(result):
    kinds = np.array(result.skeleton.kinds)
    return (len(result.feature_points), result.reeb.counts(), int((kinds == "topological").sum()),
            result.skeleton.positions[0][kinds == "topological"])


@pytest.mark.parametrize("name, geodesic, motion, joint", [
    ("horse-gallop", None, 1, 0.01), ("horse-gallop", 1000, 2, 0.015), ("cat-poses", None, 2, 0.01),
    ("cylinder-poses-1", None, 0, 0.06)])
def test_the_simplified_route_gives_the_full_routes_skeleton(name, geodesic, motion, joint, forced_budget):
    """Shared sets far below the budget, forced down to 60% of their vertices (f and the joint fits on
    the full surface, or with ``geodesic`` forced low too, everything on the simplified one): the same
    feature points, Reeb graph and topological nodes, these at the same places (median within 1.5% of
    the height; a saddle's contour can shift further), ``motion`` nodes at most fewer or more (measured:
    the Horse 33 of 33, 32 with every stage on 60% of its vertices; the Cat 20 of 22; the cylinder 2 of
    2), and the joint centres (the rig's joints, one to one) within ``joint`` of the height in the
    median (measured 0.48%, 1.22%, 0.30%, 4.2%: the cylinder's 420 vertices leave 252; the cylinder 5.2%
    since the contour radii are measured on a band of f, one of its two joints 9.4% away)."""
    with np.load(shared_file(f"{name}.npz")) as data:
        V, F = data["vertices"], data["faces"]
    height = float(np.ptp(V[0][:, 1]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        full = kinskel.extract(V, F)
        forced_budget(int(0.6 * V.shape[1]), geodesic)
        simple = kinskel.extract(V, F)
    assert _topology(simple)[:3] == _topology(full)[:3]
    offsets = np.linalg.norm(_topology(full)[3][:, None] - _topology(simple)[3][None], axis=2).min(axis=1)
    assert np.median(offsets) < 0.015 * height and offsets.max() < 0.1 * height
    assert abs(simple.skeleton.counts()["motion"] - full.skeleton.counts()["motion"]) <= motion
    assert simple.f.shape == full.f.shape and (simple.segments >= 0).all()
    # the fits weigh each vertex by the input vertices it carries (simplify.carried_weights)
    assert np.median(_joint_offsets(full, simple)) < joint * height


def _joint_offsets(reference, result) -> np.ndarray:
    """Distance from every joint centre (else barycenter) of ``reference`` to its one-to-one match in
    ``result`` (frame 0; inf when unmatched), as bench/scale.py measures them."""
    from scipy.optimize import linear_sum_assignment

    def joints(r):
        return np.array([(node.joint_positions if node.joint_positions is not None else node.positions)[0]
                         for node in r.skeleton.motion_nodes]).reshape(-1, 3)
    a, b = joints(reference), joints(result)
    distance = np.linalg.norm(a[:, None] - b[None], axis=2)
    rows, cols = linear_sum_assignment(distance)
    offsets = np.full(len(a), np.inf)
    offsets[rows] = distance[rows, cols]
    return offsets


def test_the_weights_of_a_simplified_surface_count_what_each_vertex_carries():
    frames, F = bending_tube()
    surface = working_surface(frames, F)
    assert simplify.carried_weights(surface, None) is None
    working, cluster = simplify.within_budget(surface, surface.n_vertices // 3)
    weights = simplify.carried_weights(working, cluster)
    assert weights.shape == (working.n_vertices,) and (weights >= 1).all()
    assert weights.sum() == (cluster >= 0).sum()


def test_unit_weights_change_no_fit(monkeypatch):
    """Weights of 1 everywhere (what the full route's None stands for) give the same skeleton and joint
    centres, to 1e-9 of the height: the weighted sums are the unweighted ones."""
    from kinskel import pipeline

    with np.load(shared_file("horse-gallop.npz")) as data:
        V, F = data["vertices"], data["faces"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plain = kinskel.extract(V, F)
        monkeypatch.setattr(pipeline, "carried_weights", lambda working, cluster: np.ones(working.n_vertices))
        unit = kinskel.extract(V, F)
    assert plain.skeleton.counts() == unit.skeleton.counts()
    height = float(np.ptp(V[0][:, 1]))
    np.testing.assert_allclose(unit.skeleton.positions, plain.skeleton.positions, rtol=0, atol=1e-9 * height)
    for a, b in zip(plain.skeleton.motion_nodes, unit.skeleton.motion_nodes):
        assert (a.joint_positions is None) == (b.joint_positions is None)
        if a.joint_positions is not None:
            np.testing.assert_allclose(b.joint_positions, a.joint_positions, rtol=0, atol=1e-9 * height)


def test_a_mesh_with_nothing_to_collapse_is_left_as_it_is():
    frames, F = bending_tube(nz=2)  # every vertex on a rim
    keep, faces, cluster = simplify.decimate(frames[0], F, 10)
    assert np.array_equal(keep, np.arange(len(frames[0]))) and np.array_equal(faces, F)


@pytest.mark.parametrize("weight", [0.0, 0.5])
def test_the_memory_order_of_the_collapse_changes_no_collapse(weight, monkeypatch):
    # the collapse runs on the vertices along a Morton curve; its rings keep the input's order and its
    # ties the input's numbers, so that it collapses what it would in the input's order
    import trimesh

    box = trimesh.creation.box(extents=(8, 8, 8)).subdivide().subdivide().subdivide()
    rest, F = np.asarray(box.vertices), np.asarray(box.faces)  # edges of a few lengths: ties in cost
    moved = simplify.decimate(rest, F, len(rest) // 4, quadric_weight=weight)
    monkeypatch.setattr(simplify, "_memory_order", lambda rest, faces: (np.arange(len(rest)),
                                                                        np.arange(len(faces))))
    as_given = simplify.decimate(rest, F, len(rest) // 4, quadric_weight=weight)
    assert len(moved[0]) < len(rest) and all(np.array_equal(a, b) for a, b in zip(moved, as_given))


def test_the_tips_of_the_diameter_maps_survive_the_simplification():
    frames, F = bending_tube()
    surface = working_surface(frames, F)
    tips = simplify.sweep_extrema(surface)
    working, _ = simplify.within_budget(surface, surface.n_vertices // 3)
    kept = working.parent_vertex(np.arange(working.n_vertices))
    assert len(tips) >= 2 and np.isin(surface.parent_vertex(tips), kept).all()


def test_a_simplified_surface_measures_its_own_deviation():
    """L_d grows as the square of the edge length: a simplified surface measures it on its own edges, as
    an input that coarse would."""
    from kinskel.deviation import edge_length_deviation

    frames, F = bending_tube()
    surface = working_surface(frames, F)
    working, cluster = simplify.within_budget(surface, surface.n_vertices // 2)
    full = edge_length_deviation(surface.positions, surface.edges, surface.n_vertices)[0]
    on_working = simplify.budget_deviation(surface, working, cluster, full)
    own = edge_length_deviation(working.positions, working.edges, working.n_vertices)[0]
    np.testing.assert_allclose(on_working, own)
    np.testing.assert_array_equal(simplify.budget_deviation(surface, surface, None, full), full)


def test_the_fits_read_the_inputs_deviation_averaged_over_each_cluster():
    """The joint fits rank a side's vertices by L_d: on a simplified surface by the mean of the input's
    L_d over the input vertices each vertex carries, not by L_d on its own uneven edges."""
    from kinskel.deviation import edge_length_deviation

    frames, F = bending_tube()
    surface = working_surface(frames, F)
    working, cluster = simplify.within_budget(surface, surface.n_vertices // 2)
    full = edge_length_deviation(surface.positions, surface.edges, surface.n_vertices)[0]
    mean = simplify.cluster_deviation(surface, working, cluster, full)
    for k in (0, working.n_vertices // 2, working.n_vertices - 1):  # a few clusters, one by one
        np.testing.assert_allclose(mean[k], full[cluster == k].mean())
    np.testing.assert_array_equal(simplify.cluster_deviation(surface, surface, None, full), full)


def test_a_weighted_fit_is_the_fit_of_its_points_repeated():
    """Integer weights stand for copies of the points: the weighted quantile, rigid fit and Kabsch
    prefix sums (kinskel.joints, kinskel.articulations) are those of the repeated points."""
    from kinskel.articulations import _kabsch_errors
    from kinskel.geometry import rigid_motions
    from kinskel.joints import weighted_quantile

    rng = np.random.default_rng(3)
    P = rng.normal(size=(30, 3))
    Q = P[None] + 0.05 * rng.normal(size=(4, 30, 3))
    w = rng.integers(1, 4, size=30)
    copies = np.repeat(np.arange(30), w)
    for q in (0.0, 0.1, 0.5, 0.7, 1.0):
        assert np.isclose(weighted_quantile(P[:, 0], q, w.astype(float)), np.quantile(P[copies, 0], q))
    R, t = rigid_motions(P, Q, w)
    R_copies, t_copies = rigid_motions(P[copies], Q[:, copies])
    np.testing.assert_allclose(R, R_copies, atol=1e-12)
    np.testing.assert_allclose(t, t_copies, atol=1e-12)
    cuts = np.array([5, 12, 30])
    moving = np.ascontiguousarray(Q.transpose(1, 0, 2))  # point-major, as the tests gather them
    weighted = _kabsch_errors(P, moving, cuts, (cuts, np.array([0, 5, 12])), weights=w.astype(float))
    repeated = _kabsch_errors(P[copies], moving[copies], np.cumsum(w)[cuts - 1],
                              (np.cumsum(w)[cuts - 1], np.array([0, *np.cumsum(w)[[4, 11]]])))
    for a, b in zip(weighted, repeated):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)
