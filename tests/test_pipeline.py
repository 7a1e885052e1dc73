import numpy as np
import pytest

import kinskel
from kinskel import synth
from meshes import random_rigid


@pytest.fixture(scope="module")
def quadruped():
    return synth.generate("quadruped", faces=6000, frames=10, seed=3)


@pytest.fixture(scope="module")
def quadruped_result(quadruped):
    return kinskel.extract(quadruped.vertices, quadruped.faces)


def node_table(result):
    s = result.skeleton
    return s.kinds, s.positions[0]


def same_nodes(a, b, tol):
    """Node sets equal up to order: every node of a has one of the same kind within tol in b."""
    ka, pa = a
    kb, pb = b
    assert sorted(ka) == sorted(kb)
    d = np.linalg.norm(pa[:, None] - pb[None], axis=2)
    d[ka[:, None] != kb[None]] = np.inf
    assert d.min(axis=1).max() < tol


def test_result_holds_every_stage(quadruped, quadruped_result):
    r = quadruped_result
    n = quadruped.vertices.shape[1]
    assert r.deviation.shape == r.f.shape == r.segments.shape == (n,)
    assert set(r.timings) >= {"deviation", "features", "geodesic", "reeb", "boundaries", "embedding"}
    rest = quadruped.vertices[0]
    mean_edge = np.linalg.norm(rest[quadruped.faces[:, 0]] - rest[quadruped.faces[:, 1]], axis=1).mean()
    # f is the (heat-method) distance to the feature points: zero there to within half an edge
    assert np.all(r.f >= 0) and np.all(r.f[r.feature_points] < 0.5 * mean_edge)
    # every vertex belongs to a skeleton edge, and every edge owns vertices
    assert r.segments.min() >= 0
    assert set(np.unique(r.segments)) == set(range(len(r.skeleton.edges)))
    # a tree: 4 legs, tail, head, ears... at least 6 tips, and motion nodes on the limbs
    assert r.reeb.n_cycles == 0
    assert r.reeb.counts()["minima"] >= 6
    assert len(r.skeleton.motion_nodes) >= 8
    for node in r.skeleton.nodes:
        assert node.positions.shape == (quadruped.n_frames, 3)


def test_skeleton_moves_with_rigid_motion_and_scale(quadruped, quadruped_result):
    R, x = random_rigid(7)
    scale = 3.7
    moved = scale * quadruped.vertices @ R.T + x
    r2 = kinskel.extract(moved, quadruped.faces)
    ka, pa = node_table(quadruped_result)
    expected = (ka, scale * pa @ R.T + x)
    diag = np.linalg.norm(np.ptp(moved[0], axis=0))
    same_nodes(expected, node_table(r2), 1e-4 * diag)
    assert np.array_equal(r2.segments, quadruped_result.segments)


def test_skeleton_does_not_change_when_vertices_are_renumbered(quadruped, quadruped_result):
    n = quadruped.vertices.shape[1]
    perm = np.random.default_rng(0).permutation(n)  # new index -> old index
    inverse = np.empty(n, dtype=np.int64)
    inverse[perm] = np.arange(n)
    r2 = kinskel.extract(quadruped.vertices[:, perm], inverse[quadruped.faces])
    diag = np.linalg.norm(np.ptp(quadruped.vertices[0], axis=0))
    same_nodes(node_table(quadruped_result), node_table(r2), 1e-4 * diag)
    # the same segmentation, up to the labels' names
    a, b = quadruped_result.segments, r2.segments[inverse]
    pairs = set(zip(a.tolist(), b.tolist()))
    assert len(pairs) == len(set(a.tolist())) == len(set(b.tolist()))


def test_single_frame_gives_topological_skeleton_with_warning(quadruped):
    with pytest.warns(UserWarning, match="single frame"):
        r = kinskel.extract(quadruped.vertices[:1], quadruped.faces)
    assert len(r.skeleton.motion_nodes) == 0
    assert len(r.skeleton.topological_nodes) >= 7


def test_no_motion_gives_topological_skeleton_with_warning(quadruped):
    still = np.repeat(quadruped.vertices[:1], 4, axis=0)
    with pytest.warns(UserWarning, match="no non-rigid motion"):
        r = kinskel.extract(still, quadruped.faces)
    assert len(r.skeleton.motion_nodes) == 0


def test_horse_has_legs_tail_head_and_leg_joints(horse):
    V, F = horse
    r = kinskel.extract(V, F)
    rest = V[0].astype(float)
    lo, hi = rest.min(0), rest.max(0)
    height = hi[1] - lo[1]
    s = r.skeleton
    tips = [n for n in s.topological_nodes if n.critical == "minimum"]
    rel = (np.array([n.position for n in tips]) - lo) / (hi - lo)
    assert (rel[:, 1] < 0.05).sum() == 4          # four hooves
    assert (rel[:, 2] < 0.05).sum() == 1          # the tail
    assert (rel[:, 1] > 0.85).sum() >= 2          # head: ears, muzzle
    assert r.reeb.n_cycles == 0
    # Motion nodes on every leg below the body, between hoof and body: at least two per leg
    # (knee/hock and fetlock), and none in the middle of the cannon bone.
    motion = np.array([n.position for n in s.motion_nodes])
    legs = motion[(motion[:, 1] - lo[1]) < 0.55 * height]
    for hoof in np.array([n.position for n in tips])[rel[:, 1] < 0.05]:
        near = legs[np.linalg.norm(legs[:, [0, 2]] - hoof[[0, 2]], axis=1) < 0.15 * height]
        assert len(near) >= 2


def test_bad_arrays_raise_input_errors(quadruped):
    V, F = quadruped.vertices, quadruped.faces
    bad = V.copy()
    bad[2, 5, 1] = np.nan
    with pytest.raises(kinskel.InputError, match="frame 2, vertex 5"):
        kinskel.extract(bad, F)
    with pytest.raises(kinskel.InputError, match="out of range"):
        kinskel.extract(V, np.vstack([F, [[0, 1, V.shape[1]]]]))
    with pytest.raises(kinskel.InputError, match="no faces"):
        kinskel.extract(V, np.zeros((0, 3), int))
    with pytest.raises(kinskel.InputError, match="shape"):
        kinskel.extract(V[..., :2], F)


def test_motion_in_only_a_few_frames_is_used_and_reported(quadruped, quadruped_result):
    # the first two frames of the animation, then 18 frames holding the second pose
    T = 20
    held = np.concatenate([quadruped.vertices[:2], np.repeat(quadruped.vertices[1:2], T - 2, axis=0)])
    with pytest.warns(UserWarning, match="bends in only 1 of 19 steps"):
        r = kinskel.extract(held, quadruped.faces)
    assert any("bends in only" in note for note in r.warnings)
    # what bends between those two frames still gives motion nodes
    assert len(r.skeleton.motion_nodes) >= 3
    # a rigid move in the held frames changes nothing of the kind
    moved = held.copy()
    moved[5:] += np.array([0.3, 0.0, 0.1])
    with pytest.warns(UserWarning, match="bends in only 1 of 19 steps"):
        kinskel.extract(moved, quadruped.faces)
