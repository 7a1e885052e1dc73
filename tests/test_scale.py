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


@pytest.mark.parametrize("name, geodesic, motion", [("horse-gallop", None, 2), ("horse-gallop", 1000, 6),
                                                    ("cat-poses", None, 2), ("cylinder-poses-1", None, 1)])
def test_the_simplified_route_gives_the_full_routes_skeleton(name, geodesic, motion, forced_budget):
    """Shared sets far below the budget, forced down to 60% of their vertices (f and the joint fits on
    the full surface, or with ``geodesic`` forced low too, everything on the simplified one): the same
    feature points, Reeb graph and topological nodes, these at the same places (median within 1.5% of
    the height; a saddle's contour can shift further), and ``motion`` nodes at most fewer or more
    (their tests weigh the fits' noise, which grows as a fit has fewer vertices: 21 of the Horse's 26
    with every stage on 60% of its vertices; the cylinder's profile of L_d, measured on the coarser
    edges, has one more peak)."""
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


def test_a_mesh_with_nothing_to_collapse_is_left_as_it_is():
    frames, F = bending_tube(nz=2)  # every vertex on a rim
    keep, faces, cluster = simplify.decimate(frames[0], F, 10)
    assert np.array_equal(keep, np.arange(len(frames[0]))) and np.array_equal(faces, F)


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
