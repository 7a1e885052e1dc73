"""kinskel.bodies: characters of many pieces give one skeleton; unrelated objects stay apart (issue 17)."""

import warnings

import numpy as np
import pytest
import scipy.sparse as sp
import trimesh
from scipy.sparse.csgraph import connected_components

import kinskel
import kinskel.rig as kr
from kinskel import synth, synth_pieces
from kinskel.bodies import join_pieces, noise_level, plan_pieces
from kinskel.errors import InputError
from kinskel.evaluate import evaluate
from kinskel.surface import working_surface


def extract(*args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return kinskel.extract(*args, **kwargs)


def components(skeleton) -> int:
    n = len(skeleton.nodes)
    edges = np.asarray(skeleton.edges).reshape(-1, 2)
    graph = sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[0]


def fitted(ev):
    return ev.joint_positions if ev.joint_positions is not None else ev.positions


# --------------------------------------------------------------------------------------- characters

@pytest.mark.parametrize("kind, seed, noise", [("humanoid", 11, 0.0), ("quadruped", 12, 0.001)])
def test_a_mannequin_of_rigid_pieces_gives_one_skeleton_at_its_joints(kind, seed, noise):
    anim = synth_pieces.mannequin(kind, faces=4000, frames=8, seed=seed, noise=noise)
    r = extract(anim.vertices, anim.faces)
    assert components(r.skeleton) == 1 and r.pieces.n_skeletons == 1
    assert np.all(r.segments >= 0) and r.pieces.left_out()["count"] == 0
    scores = fitted(evaluate(r.skeleton, anim))
    assert scores.recall >= 0.95 and scores.precision >= 0.9 and scores.mean_distance_error <= 0.5
    rig = kr.build_rig(anim.vertices, anim.faces, r, iterations=1)
    rms = kr.reconstruction_error(rig, anim.vertices)["rms"]
    # without noise the rig is exact; with it, the rig keeps the motion and leaves the noise (sqrt(6)
    # times 0.1% of the diagonal: in frame 0, the rest pose, and in the frame)
    assert rms <= (0.2 if noise == 0 else 0.3)


def test_a_robot_arm_on_hinges_has_its_joints_on_the_axes():
    anim = synth_pieces.robot_arm(faces=3000, frames=8, seed=13)
    r = extract(anim.vertices, anim.faces)
    assert components(r.skeleton) == 1 and len(r.skeleton.motion_nodes) == 5
    scores = fitted(evaluate(r.skeleton, anim))
    assert scores.recall == 1.0 and scores.precision == 1.0 and scores.max_distance_error < 0.05
    assert all(node.bend > 5 and node.fit_residual < 1e-6 for node in r.skeleton.motion_nodes)
    rig = kr.build_rig(anim.vertices, anim.faces, r, iterations=1)
    assert kr.reconstruction_error(rig, anim.vertices)["rms"] < 1e-6


def test_eyes_and_teeth_join_the_head_and_change_nothing_else():
    anim = synth_pieces.creature_with_parts("quadruped", faces=3000, frames=6, seed=14)
    n = anim.params["body_vertices"]
    alone = extract(anim.vertices[:, :n], anim.faces[:len(synth.generate("quadruped", faces=3000,
                                                                          frames=1).faces)])
    r = extract(anim.vertices, anim.faces)
    assert components(r.skeleton) == 1 and np.all(r.segments >= 0)
    # the body's skeleton is the one it has alone: no node added, none moved
    assert r.skeleton.counts() == alone.skeleton.counts()
    np.testing.assert_allclose(r.skeleton.positions, alone.skeleton.positions, atol=1e-9)
    np.testing.assert_array_equal(r.segments[:n], alone.segments)
    # every part is in the segment of the skin under it
    head = np.bincount(r.segments[n:]).argmax()
    rest = anim.vertices[0]
    for part in np.unique(r.pieces.vertex_piece[n:]):
        members = np.flatnonzero(r.pieces.vertex_piece == part)
        nearest = np.argmin(np.linalg.norm(rest[:n] - rest[members].mean(axis=0), axis=1))
        assert np.all(r.segments[members] == r.segments[nearest]) and r.segments[nearest] == head


def test_eyes_that_turn_in_their_sockets_get_joints_at_their_centres():
    anim = synth_pieces.generate_pieces("eyes-quadruped", faces=3000, frames=6, seed=18)
    r = extract(anim.vertices, anim.faces)
    assert components(r.skeleton) == 1 and np.all(r.segments >= 0)
    scores = {j.name: j for j in fitted(evaluate(r.skeleton, anim)).joints}
    assert scores["eye_l"].distance_error < 0.05 and scores["eye_r"].distance_error < 0.05
    # the joint on the head's skin is an edge (without vertices) to the head's segment: one tree for the rig
    rig = kr.build_rig(anim.vertices, anim.faces, r, iterations=1)
    assert (rig.parents < 0).sum() == 1


# ---------------------------------------------------------------------------------- unrelated objects

def test_two_unrelated_robots_stay_two_skeletons():
    a = synth_pieces.robot_arm(faces=2000, frames=6, seed=15)
    b = synth_pieces.robot_arm(faces=2000, frames=6, seed=16)
    shift = np.array([3.0 * np.ptp(a.vertices[0], axis=0).max(), 0.0, 0.0])
    V = np.concatenate([a.vertices, b.vertices + shift], axis=1)
    F = np.concatenate([a.faces, b.faces + a.vertices.shape[1]])
    r = extract(V, F)
    assert components(r.skeleton) == 2 and len(r.skeleton.motion_nodes) == 10


def _ball(centre, radius, frames):
    sphere = trimesh.creation.icosphere(2, radius=radius)
    return np.asarray(sphere.vertices)[None] + np.asarray(centre)[:, None], np.asarray(sphere.faces)


def test_objects_that_pass_each_other_or_slide_apart_are_not_joined():
    T = 8
    t = np.linspace(0.0, 1.0, T)[:, None]
    # a ball flying past a still one, touching it in the middle frames only
    still, faces = _ball(np.zeros((T, 3)), 0.5, T)
    flying, _ = _ball(np.concatenate([4.0 * t - 2.0, 1.05 + 0 * t, 0 * t], axis=1), 0.5, T)
    # two balls in contact that slide along each other (a translation: no joint explains it)
    a, _ = _ball(np.array([[10.0, 0.0, 0.0]]).repeat(T, 0), 0.5, T)
    b, _ = _ball(np.concatenate([10.0 + 0 * t, 1.0 + 0 * t, 0.3 * t], axis=1), 0.5, T)
    n = still.shape[1]
    V = np.concatenate([still, flying, a, b], axis=1)
    F = np.concatenate([faces + k * n for k in range(4)])
    r = extract(V, F)
    assert components(r.skeleton) == 4 and not r.skeleton.motion_nodes
    assert np.all(r.segments >= 0)


# ---------------------------------------------------------------------------------------- the parts

def test_a_single_surface_is_not_touched():
    anim = synth.generate("snake", faces=1500, frames=4, seed=1)
    surface = working_surface(anim.vertices, anim.faces)
    plan = plan_pieces(surface)
    assert plan.trivial and plan.analysed_surface is surface
    marker = object()
    assert join_pieces(plan, marker) is marker


def test_noise_level_reads_the_noise_off_the_edges():
    anim = synth_pieces.robot_arm(faces=2000, frames=12, seed=17, noise=0.001)
    diagonal = np.linalg.norm(np.ptp(anim.vertices[0], axis=0))
    surface = working_surface(anim.vertices, anim.faces)
    assert noise_level(surface.positions, surface.edges) == pytest.approx(0.001 * diagonal, rel=0.25)
    clean = synth_pieces.robot_arm(faces=2000, frames=12, seed=17)
    surface = working_surface(clean.vertices, clean.faces)
    assert noise_level(surface.positions, surface.edges) < 1e-9 * diagonal


def test_generated_characters_have_their_ground_truth():
    arm = synth_pieces.robot_arm(faces=1500, frames=4, seed=1)
    assert arm.joints.shape == (4, 8, 3) and int(arm.articulated.sum()) == 5
    mannequin = synth_pieces.generate_pieces("mannequin-humanoid", faces=2000, frames=3, seed=2)
    assert mannequin.params["pieces"] > 30 and int(mannequin.articulated.sum()) == 14
    # the seed draws the proportions
    other = synth_pieces.mannequin("humanoid", faces=2000, frames=3, seed=3)
    assert not np.allclose(mannequin.joints[0], other.joints[0])
    with pytest.raises(InputError, match="mannequin kind 'ring'"):
        synth_pieces.mannequin("ring")
    with pytest.raises(InputError, match="unknown family 'cube'"):
        synth_pieces.generate_pieces("cube")
    with pytest.raises(InputError, match="noise=-1"):
        synth_pieces.robot_arm(noise=-1)


# ------------------------------------------------------------------------------------ bending pieces

def _scores(anim):
    r = extract(anim.vertices, anim.faces)
    return r, fitted(evaluate(r.skeleton, anim))


@pytest.mark.parametrize("family, seed", [("cut-humanoid", 3), ("cut-quadruped", 1)])
def test_bending_pieces_cut_at_articulations_give_one_skeleton(family, seed):
    anim = synth_pieces.generate_pieces(family, faces=4000, frames=8, seed=seed)
    assert anim.params["pieces"] == len(synth_pieces.CUTS[family][1]) + 1
    r, scores = _scores(anim)
    assert components(r.skeleton) == 1 and r.pieces.n_skeletons == 1 and np.all(r.segments >= 0)
    assert set(r.pieces.role) == {"analysed"}
    # the articulations as the creature's single surface has them, within a small tolerance
    whole = synth.generate(synth_pieces.CUTS[family][0], faces=4000, frames=8, seed=seed)
    _, alone = _scores(whole)
    assert scores.recall >= alone.recall - 0.08 and scores.precision >= alone.precision - 0.08
    assert scores.mean_distance_error <= alone.mean_distance_error + 0.5


def test_a_cut_across_a_rigid_bone_adds_no_articulation():
    anim = synth_pieces.generate_pieces("split-humanoid", faces=4000, frames=8, seed=3)
    r, scores = _scores(anim)
    assert components(r.skeleton) == 1 and np.all(r.segments >= 0)
    # 12 of the 14 joints (0.93 before joints.limb_anchor: hip_l's node, 4.0% of the height from it
    # where the chord's middle at 2.5 radii placed it, is 6.0% away on the bones; hip_r is missed)
    assert scores.recall >= 0.85 and scores.precision >= 0.9
    # no motion node near either cut (the middle of the upper arm)
    names = anim.joint_names
    motion = np.array([node.positions[0] for node in r.skeleton.motion_nodes])
    for side in "lr":
        shoulder, elbow = anim.joints[0, [names.index(f"shoulder_{side}"), names.index(f"elbow_{side}")]]
        gap = np.linalg.norm(motion - 0.5 * (shoulder + elbow), axis=1).min()
        assert gap > 0.3 * np.linalg.norm(elbow - shoulder)


def test_unrelated_bending_objects_stay_apart():
    snake = synth.generate("snake", faces=1500, frames=6, seed=4)
    hand = synth.generate("hand", faces=1500, frames=6, seed=5)
    size = np.ptp(snake.vertices[0], axis=0).max()
    # far apart; and side by side in the first frame, then drawn apart (near in some frames only)
    for shift in (np.array([3.0 * size, 0, 0])[None], np.linspace([0, 0, 0], [2.0 * size, 0, 0], 6)):
        start = snake.vertices[0, :, 0].max() - hand.vertices[0, :, 0].min() + 0.01 * size
        V = np.concatenate([snake.vertices, hand.vertices + shift[:, None] + [start, 0, 0]], axis=1)
        F = np.concatenate([snake.faces, hand.faces + snake.vertices.shape[1]])
        r = extract(V, F)
        assert components(r.skeleton) == 2 and r.pieces.n_skeletons == 2


def test_cut_creatures_are_separate_surfaces_with_the_creature_truth():
    anim = synth_pieces.cut_creature("humanoid", [("neck", 0.0)], faces=2000, frames=3, seed=2)
    whole = synth.generate("humanoid", faces=2000, frames=3, seed=2)
    assert anim.params["pieces"] == 2 and np.array_equal(anim.articulated, whole.articulated)
    np.testing.assert_allclose(anim.joints, whole.joints)
    assert working_surface(anim.vertices, anim.faces).pieces.n_pieces == 2
    with pytest.raises(InputError, match="cut \\('tail', 0.5\\)"):
        synth_pieces.cut_creature("humanoid", [("tail", 0.5)])
