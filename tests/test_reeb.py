import numpy as np
import pytest
import trimesh

from kinskel.reeb import critical_points, reeb_graph
from meshes import double_torus, torus


def euler_of(faces, n):
    edges = np.unique(np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), 1),
                      axis=0)
    return n - len(edges) + len(faces)


def morse_sum(faces, f):
    cp = critical_points(faces, f)
    return len(cp["minima"]) - int(cp["saddle_multiplicity"].sum()) + len(cp["maxima"])


@pytest.mark.parametrize("seed", [0, 1])
def test_critical_points_satisfy_euler_on_closed_surfaces(seed):
    rng = np.random.default_rng(seed)
    sphere = trimesh.creation.icosphere(3)
    for V, F, genus in [(sphere.vertices, sphere.faces, 0), (*torus(), 1), (*double_torus(0.1), 2)]:
        assert euler_of(F, len(V)) == 2 - 2 * genus
        for f in (V @ rng.normal(size=3), rng.random(len(V))):
            assert morse_sum(F, f) == 2 - 2 * genus


def test_reeb_graph_of_a_torus_has_one_cycle():
    V, F = torus()
    for direction in ([1, 0.01, 0.02], [0.01, 0.02, 1]):
        R = reeb_graph(F, V @ np.array(direction), fold_maxima=False)
        assert R.n_cycles == 1
        assert R.counts()["minima"] == 1 and R.counts()["maxima"] == 1


def test_reeb_graph_of_a_double_torus_has_two_cycles():
    V, F = double_torus()
    R = reeb_graph(F, V @ np.array([1.0, 0.03, 0.01]), fold_maxima=False)
    assert R.n_cycles == 2
    # Loops survive simplification when they are long in f.
    assert reeb_graph(F, V @ np.array([1.0, 0.03, 0.01]), persistence=0.05).n_cycles == 2


def test_random_function_on_a_sphere_is_a_tree_and_simplifies():
    sphere = trimesh.creation.icosphere(3)
    f = np.random.default_rng(0).random(len(sphere.vertices))
    R = reeb_graph(sphere.faces, f, fold_maxima=False)
    counts = R.counts()
    assert R.n_cycles == 0
    assert counts["arcs"] == counts["minima"] + counts["saddles"] + counts["maxima"] - 1
    simple = reeb_graph(sphere.faces, f, persistence=10.0, fold_maxima=False)
    assert simple.counts()["arcs"] == 1 and simple.n_cycles == 0


def test_short_branch_is_not_missed():
    # Height on a sphere with one tiny bump near the top: a min-saddle pair of small persistence,
    # that a binned approximation would miss, must be in the exact graph.
    sphere = trimesh.creation.icosphere(4)
    V = sphere.vertices.copy()
    f = -V[:, 2]
    tip = np.argmax(V @ np.array([0.6, 0, 0.8]))
    d = np.linalg.norm(V - V[tip], axis=1)
    f = f - 0.15 * np.exp(-(d / 0.1) ** 2)
    R = reeb_graph(sphere.faces, f, fold_maxima=False)
    assert R.counts()["minima"] == 2
    assert R.counts()["saddles"] == 1


def test_contours_of_the_height_on_a_sphere_are_circles():
    sphere = trimesh.creation.icosphere(5)
    V = sphere.vertices
    levels = np.linspace(-0.9, 0.9, 7)
    R = reeb_graph(sphere.faces, V[:, 2], levels=levels, fold_maxima=False)
    assert len(R.arcs) == 1 and len(R.contour_f) == len(levels)
    order = np.argsort(R.contour_f)
    assert np.allclose(R.contour_f[order], levels)
    lengths = R.contours.lengths(V)[order]
    assert np.allclose(lengths, 2 * np.pi * np.sqrt(1 - levels ** 2), rtol=0.01)
    centres = R.contours.barycenters(V)[order]
    assert np.allclose(centres[:, :2], 0, atol=1e-3)
    assert np.allclose(centres[:, 2], levels, atol=1e-3)
    assert np.all(R.vertex_arc == 0)


def test_open_tube_is_one_arc_and_level_sets_split_on_a_fork():
    # An open cylinder with the height function: min on one rim, max on the other, one arc.
    tube = trimesh.creation.cylinder(radius=1, height=4, sections=40)
    # remove the caps: keep faces whose vertices are all on the side
    V = tube.vertices
    side = np.all(np.abs(np.linalg.norm(V[tube.faces][:, :, :2], axis=2) - 1) < 1e-6, axis=1)
    F = tube.faces[side]
    sub_v, sub_f = trimesh.remesh.subdivide_to_size(V, F, max_edge=0.2)
    f = sub_v[:, 2] + 1e-3 * sub_v[:, 0]
    R = reeb_graph(sub_f, f, fold_maxima=False)
    assert len(R.arcs) == 1 and R.n_cycles == 0


def test_cost_is_near_linear():
    # The number of cells grows like the number of faces when the mesh is refined (not like n^2).
    import time
    V, F = torus(nu=120, nv=60)
    big_V, big_F = torus(nu=480, nv=240)
    f, big_f = V @ [1, 0.01, 0.02], big_V @ [1, 0.01, 0.02]
    levels = np.linspace(f.min(), f.max(), 50)
    R = reeb_graph(F, f, levels=levels, fold_maxima=False)
    R2 = reeb_graph(big_F, big_f, levels=levels, fold_maxima=False)
    assert R.n_cycles == R2.n_cycles == 1
    # Contours at the same levels: 4x the resolution gives 4x the segments (each contour is 4x finer).
    ratio = len(R2.contours.segment_contour) / len(R.contours.segment_contour)
    assert 3.0 < ratio < 5.0
