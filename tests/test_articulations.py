"""Articulations found from the motion itself (kinskel.articulations): junctions, one node per joint,
none where nothing bends."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import kinskel
from kinskel import articulations, synth
from kinskel.evaluate import evaluate
from kinskel.articulations import _kabsch_errors
from kinskel.joints import rotation_range


def _extract(animation, **params):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return kinskel.extract(animation.vertices, animation.faces, **params)


@pytest.mark.parametrize("seed", [2, 4])
def test_shoulders_and_hips_of_a_humanoid_are_found(seed):
    # seeds where the L_d profiles alone miss a hip (2) or a shoulder (4): the junction test finds it
    animation = synth.generate("humanoid", faces=8000, frames=20, seed=seed)
    fitted = evaluate(_extract(animation).skeleton, animation).joint_positions
    error = {j.name: j.distance_error for j in fitted.joints if j.node is not None}
    for name in ("shoulder_l", "shoulder_r", "hip_l", "hip_r"):
        assert name in error, f"{name} missed"
        assert error[name] < 3.0, (name, error[name])


@pytest.mark.parametrize("seed", [0, 3])
def test_a_chain_of_k_joints_gives_k_motion_nodes(seed):
    animation = synth.generate("snake", faces=6000, frames=20, seed=seed)
    result = _extract(animation)
    assert len(result.skeleton.motion_nodes) == int(animation.articulated.sum())
    fitted = evaluate(result.skeleton, animation).joint_positions
    assert fitted.recall == 1.0 and fitted.precision == 1.0


def test_a_random_chain_gives_one_node_per_joint():
    # a tapering chain of the random family (wide inverse-distance blends, dual quaternions)
    animation = synth.generate_random(4, faces=10000, frames=20)
    assert animation.params["kind"] == "chain"
    result = _extract(animation)
    fitted = evaluate(result.skeleton, animation).joint_positions
    assert len(result.skeleton.motion_nodes) == int(animation.articulated.sum())
    assert fitted.recall == 1.0


def test_a_wide_blend_read_twice_gives_one_node():
    # random creature 32 (tuning seed; wide inverse-distance blends): the L_d profile of the joint
    # limb4_1 peaks twice, 3.4% of the height apart, more than the limb's radius; the part between the
    # two nodes has no rigid vertex, so they are one joint (articulations._one_bend)
    animation = synth.generate_random(32)
    assert animation.params["skinning"] == "wide"
    result = _extract(animation)
    fitted = evaluate(result.skeleton, animation).joint_positions
    assert len(result.skeleton.motion_nodes) == int(animation.articulated.sum())
    assert fitted.recall == 1.0 and fitted.precision == 1.0


def test_limbs_that_do_not_move_give_no_articulation():
    # only the global rigid motion: no junction (shoulder, hip, tail root) and no segment bends
    animation = synth.generate("quadruped", faces=8000, frames=12, amplitude=0.0, seed=1)
    result = _extract(animation)
    assert result.skeleton.motion_nodes == []


def test_motion_nodes_turn_against_their_neighbours():
    # every motion node of the result separates two parts whose rotation varies by min_bend or more
    animation = synth.generate("hand", faces=8000, frames=20, seed=2)
    result = _extract(animation)
    bends = [node.bend for node in result.skeleton.motion_nodes if node.bend is not None]
    assert bends and min(bends) >= result.params.min_bend


def _closest_pair(result, height: float) -> float:
    """The smallest distance between two motion nodes' joint centres (barycenter without one), in % of
    ``height``."""
    centres = np.array([(n.joint_positions if n.joint_positions is not None else n.positions)[0]
                        for n in result.skeleton.motion_nodes])
    distance = np.linalg.norm(centres[:, None] - centres[None], axis=2) + np.eye(len(centres)) * height
    return 100.0 * float(distance.min()) / height


def test_two_nodes_on_one_pivot_are_one_joint():
    # random creature 33 (tuning seed): one node on a limb's arc and one between two junctions both
    # turn limb2 against the torso and bound no common rigid part. They gave two centres 0.47% of the
    # height apart, merged by articulations._SAME_PIVOT. Since fits may lie up to margin + band radii
    # from their contour (joints.refine_joints' max_shift) the pair no longer arises (without the rule
    # the closest two centres lie 6.9% apart), nor on any tuning seed of 0-79: what stays tested here
    # is the result, one node per joint
    animation = synth.generate_random(33)
    height = float(np.ptp(animation.vertices[0][:, 1]))
    result = _extract(animation)
    assert _closest_pair(result, height) >= 1.0
    assert evaluate(result.skeleton, animation).joint_positions.recall == 1.0


def test_a_merged_joint_keeps_the_better_fit_of_its_pair(monkeypatch):
    # random creature 0 (tuning seed): limb1_0 turns 79 degrees at a junction of the spine, read by two
    # nodes; once the doubled one goes, the kept node's segments reach into its bending zone and its
    # own next fit lies 12.7% away: it keeps the pair's better fit (articulations._best_fits)
    from kinskel import articulations
    animation = synth.generate_random(0)
    fitted = evaluate(_extract(animation).skeleton, animation).joint_positions
    assert fitted.recall == 1.0 and fitted.precision == 1.0
    monkeypatch.setattr(articulations, "_best_fits", lambda *args: {})
    assert evaluate(_extract(animation).skeleton, animation).joint_positions.recall < 1.0


def test_two_limb_roots_on_one_body_are_not_merged(monkeypatch):
    # random creature 2 (tuning seed): limb0_0 and limb1_0 are roots on one body whose contour next to
    # the junction is 17% of the height in radius, 0.91 of it apart; each node's fit places its joint
    # within 1.6%, and each centre leaves on the other's parts over 1000 times that node's own residual
    # (articulations._two_pivots): without it the pair was merged and limb0_0 lost
    animation = synth.generate_random(2)
    fitted = evaluate(_extract(animation).skeleton, animation).joint_positions
    assert fitted.recall == 1.0 and fitted.precision == 1.0
    monkeypatch.setattr(articulations, "_two_pivots", lambda *args: False)
    assert evaluate(_extract(animation).skeleton, animation).joint_positions.recall < 1.0


def test_two_pivots_tells_two_joints_from_one_read_twice():
    """Two nodes each turning a part about its own pivot, 1 apart, are two joints; two fits about one
    pivot (the second centre moved along the hinge's axis) and a fit whose own centre explains its
    parts no better than the other's (mixed parts) are one."""
    from types import SimpleNamespace

    from kinskel.joints import centre_disagreement

    angles = np.radians(np.linspace(0.0, 40.0, 8))
    cos, sin = np.cos(angles), np.sin(angles)
    turn = np.zeros((len(angles), 3, 3))
    turn[:, 0, 0], turn[:, 0, 1], turn[:, 1, 0], turn[:, 1, 1], turn[:, 2, 2] = cos, -sin, sin, cos, 1.0
    still = (np.repeat(np.eye(3)[None], len(angles), axis=0), np.zeros((len(angles), 3)))

    def about(pivot, wobble=0.0):  # a part turning about the z axis through ``pivot``
        pivot = np.asarray(pivot, dtype=float)
        t = pivot - np.einsum("tij,j->ti", turn, pivot)
        t[:, 2] += wobble * np.sin(np.arange(len(angles)))
        return (*still, turn, t)

    def node(motion, centre):
        residual = centre_disagreement(*motion, centre)
        return SimpleNamespace(fit_residual=residual, joint_positions=np.asarray(centre)[None])

    def two(motion_i, centre_i, motion_j, centre_j):
        motions = {0: motion_i, 1: motion_j}
        centre = np.array([centre_i, centre_j], dtype=float)
        nodes = [node(motion_i, centre[0]), node(motion_j, centre[1])]
        return articulations._two_pivots(lambda n, contour: motions[contour], nodes, np.arange(2), centre, 0, 1)

    wobble = 1e-4  # a residual of its own, as a real fit leaves
    assert two(about([0, 0, 0], wobble), [0, 0, 0], about([1, 0, 0], wobble), [1, 0, 0])
    assert not two(about([0, 0, 0], wobble), [0, 0, 0], about([0, 0, 0], wobble), [0, 0, 0.8])
    assert not two(about([0, 0, 0], wobble), [0, 0, 0], about([1, 0, 0], 0.2), [1, 0, 0])


def test_two_exact_fits_of_one_hinge_are_one_pivot():
    # two nodes whose fits leave no residual at all (rigid parts, no noise) and whose centres both lie
    # on one hinge's axis: the other centre leaves 0 too, which is no evidence of a second pivot
    from types import SimpleNamespace

    from kinskel.joints import centre_disagreement

    angles = np.radians(np.linspace(0.0, 40.0, 8))
    turn = np.zeros((len(angles), 3, 3))  # about the z axis, its column and row exact
    turn[:, 0, 0], turn[:, 0, 1], turn[:, 1, 0], turn[:, 1, 1], turn[:, 2, 2] = (
        np.cos(angles), -np.sin(angles), np.sin(angles), np.cos(angles), 1.0)
    still = (np.repeat(np.eye(3)[None], len(angles), axis=0), np.zeros((len(angles), 3)))
    for pivot in ([0.0, 0.0, 0.0], [0.0, 0.0, 0.3]):
        motion = (*still, turn, np.asarray(pivot) - turn @ np.asarray(pivot))
        centre = np.array([pivot, [0.0, 0.0, 0.8]])
        nodes = [SimpleNamespace(fit_residual=centre_disagreement(*motion, c), joint_positions=c[None])
                 for c in centre]
        assert not articulations._two_pivots(lambda node, contour: motion, nodes, np.arange(2), centre, 0, 1)


def test_two_pivots_says_nothing_for_a_node_without_its_own_fit():
    # a node with no fitted motions, no residual, or motions that do not give its residual back (another
    # build's): the rule spares nothing, and the pair is left to the merge rules
    from types import SimpleNamespace

    from kinskel.joints import centre_disagreement

    angles = np.radians(np.linspace(0.0, 40.0, 8))
    turn = np.zeros((len(angles), 3, 3))
    turn[:, 0, 0], turn[:, 0, 1], turn[:, 1, 0], turn[:, 1, 1], turn[:, 2, 2] = (
        np.cos(angles), -np.sin(angles), np.sin(angles), np.cos(angles), 1.0)
    still = (np.repeat(np.eye(3)[None], len(angles), axis=0), np.zeros((len(angles), 3)))
    wobble = 1e-4 * np.sin(np.arange(len(angles)))[:, None] * [0.0, 0.0, 1.0]
    centre = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    motions = [(*still, turn, c - turn @ c + wobble) for c in centre]
    residuals = [centre_disagreement(*m, c) for m, c in zip(motions, centre)]

    def two(motion_of, residual=residuals, joints=(True, True)):
        nodes = [SimpleNamespace(fit_residual=r, joint_positions=c[None] if joint else None)
                 for r, c, joint in zip(residual, centre, joints)]
        return articulations._two_pivots(motion_of, nodes, np.arange(2), centre, 0, 1)

    assert two(lambda node, contour: motions[contour])                              # two pivots
    assert not two(lambda node, contour: motions[contour] if contour == 0 else None)
    assert not two(lambda node, contour: motions[contour], residual=[residuals[0], None])
    assert not two(lambda node, contour: motions[contour], joints=(True, False))
    assert not two(lambda node, contour: motions[contour], residual=[residuals[0], 2.0 * residuals[1]])


def test_a_node_whose_parts_cannot_be_fitted_is_no_articulation():
    # random creature 19 (tuning seed): a node next to a maximum of f, whose short side has too few
    # vertices for a fit, has no measured bend; nothing says the surface bends there
    animation = synth.generate_random(19)
    result = _extract(animation)
    assert all(node.bend is not None for node in result.skeleton.motion_nodes)
    assert evaluate(result.skeleton, animation).joint_positions.precision == 1.0


def test_every_node_left_after_the_merges_turns():
    # random creature 68 (tuning seed; wide blends): merging a doubled pair widens the parts of its
    # neighbours, and one of them then turns by 0.6 degrees: the bend test runs again after the merges
    animation = synth.generate_random(68)
    result = _extract(animation)
    assert all(node.bend is not None and node.bend >= 5.0 for node in result.skeleton.motion_nodes)
    assert evaluate(result.skeleton, animation).joint_positions.precision == 1.0


@pytest.mark.parametrize("shape", synth.SHAPES)
def test_no_doubled_motion_nodes(shape):
    # no two motion nodes whose joint centres lie within 1% of the height of each other
    animation = synth.generate(shape, faces=8000, frames=20, seed=5, noise=0.001)
    result = _extract(animation)
    centres = np.array([(n.joint_positions if n.joint_positions is not None else n.positions)[0]
                        for n in result.skeleton.motion_nodes])
    height = np.ptp(animation.vertices[0][:, 1])
    distance = np.linalg.norm(centres[:, None] - centres[None], axis=2) + np.eye(len(centres)) * height
    assert distance.min() >= 0.01 * height


def test_rotation_range_of_a_hinge():
    t = np.linspace(0, 1, 30)
    angle = np.radians(40.0) * np.sin(2 * np.pi * t)  # swings from -40 to +40 degrees
    R2 = np.zeros((30, 3, 3))
    R2[:, 0, 0] = R2[:, 1, 1] = np.cos(angle)
    R2[:, 0, 1], R2[:, 1, 0] = -np.sin(angle), np.sin(angle)
    R2[:, 2, 2] = 1.0
    R1 = np.broadcast_to(np.eye(3), (30, 3, 3))
    assert rotation_range(R1, R2) == pytest.approx(80.0, abs=0.5)
    assert rotation_range(R2, R2) == pytest.approx(0.0, abs=1e-3)


def test_a_limb_root_that_no_contour_separates_is_found(monkeypatch):
    # random creature 2 (tuning seed): limbs leave the torso at a shallow angle, so the contours of f
    # near the junctions encircle torso and upper limb together; the hidden-part test cuts by motion
    from kinskel import articulations as art

    animation = synth.generate_random(2, faces=9000)
    fitted = evaluate(_extract(animation).skeleton, animation).joint_positions
    error = {j.name: j.distance_error for j in fitted.joints if j.node is not None}
    assert error.get("limb2_0", np.inf) < 0.5, error
    # and its neighbour's fit is no longer spoiled by the hidden part in its side
    assert error.get("limb2_1", np.inf) < 0.5, error
    monkeypatch.setattr(art, "hidden_boundaries", lambda *a, **k: ({}, {}))
    without = evaluate(_extract(animation).skeleton, animation).joint_positions
    assert "limb2_0" not in {j.name for j in without.joints if j.node is not None and
                             j.distance_error < 0.5}


def _root_error(animation, name: str) -> float:
    scores = evaluate(_extract(animation).skeleton, animation).joint_positions
    return next(score.distance_error for score in scores.joints if score.name == name)


def test_a_hinge_at_a_limb_root_follows_the_bone(monkeypatch):
    # random creature 16 (tuning seed): limb1_0 is a hinge whose joint lies inside the body, its node's
    # contour a limb's radius or more out along the limb; the foot of the perpendicular from the
    # contour's barycenter put the joint 4.1% of the height from it, the bones of the node's sides
    # (joints.limb_anchor) put it where the axis meets the limb's bone, and so do the chords across the
    # limb's tube beside it (joints.chord_anchor, which comes first), each without the other
    from kinskel import joints
    animation = synth.generate_random(16)
    assert _root_error(animation, "limb1_0") < 2.0
    monkeypatch.setattr(joints, "limb_anchor", lambda *args, **kwargs: None)
    assert _root_error(animation, "limb1_0") < 2.0
    monkeypatch.undo()
    monkeypatch.setattr(joints, "chord_anchor", lambda *args, **kwargs: None)
    assert _root_error(animation, "limb1_0") < 2.0
    monkeypatch.setattr(joints, "limb_anchor", lambda *args, **kwargs: None)
    assert _root_error(animation, "limb1_0") > 3.0


def test_a_drop_lets_the_tests_see_the_widened_sides():
    # random creature 111 (tuning seed): limb2_0 turns 103 degrees against the torso at a limb's root;
    # while the hidden-part test ran, the side of limb2_1's node toward the torso ended at a node next
    # to the saddle (2 vertices), which the bend test dropped afterwards: the tests run again on the
    # sides a drop widened
    animation = synth.generate_random(111)
    fitted = evaluate(_extract(animation).skeleton, animation).joint_positions
    error = {j.name: j.distance_error for j in fitted.joints if j.node is not None}
    assert error.get("limb2_0", np.inf) < 1.0, error
    assert fitted.recall == 1.0 and fitted.precision == 1.0


def test_a_pivot_the_bones_put_outside_is_placed_by_the_rings():
    # random creature 177 (tuning seed): limb1_0, a hidden part's joint, is a hinge whose bones' anchor
    # lies outside the surface; the node then fell back to its segments' fit, which does not turn
    # (1e-6 degrees) and lies 7% of the height away. The rings of f place it on the same axis
    animation = synth.generate_random(177)
    fitted = evaluate(_extract(animation).skeleton, animation).joint_positions
    error = {j.name: j.distance_error for j in fitted.joints if j.node is not None}
    assert error.get("limb1_0", np.inf) < 1.0, error


def _errors(seed):
    animation = synth.generate_random(seed)
    fitted = evaluate(_extract(animation).skeleton, animation).joint_positions
    return {j.name: j.distance_error for j in fitted.joints if j.node is not None}, fitted


def test_a_merge_lets_the_tests_see_the_widened_sides():
    # random creature 179 (tuning seed; wide blends): chain_2 turns 22 degrees between two joints whose
    # wide blends each peak twice; the merge of those peaks left the segment between chain_1 and chain_3
    # holding chain_2, which no test looked at again: the tests run again on the sides a merge widened
    error, _ = _errors(179)
    assert error.get("chain_2", np.inf) < 5.0, error  # found (placed 4.4% off: a wide blend)



def test_a_limb_root_inside_the_body_takes_its_collars_centre():
    # random creature 75 (tuning seed): limb0_0 turns 13.5 degrees at the limb's root inside the body's
    # blend; the junction test's contour lies several limb radii out along the limb from the joint its
    # collars fit, and the segments either side of it are one bone (0.6 degrees): the node kept their
    # fit and the bend test dropped it (articulations._part_fits)
    error, _ = _errors(75)
    assert error.get("limb0_0", np.inf) < 1.0, error


def test_a_hinge_placed_far_along_its_axis_keeps_its_parts_centre():
    # random creature 121 (tuning seed): limb0_0 (75 degrees) is a hinge whose split test's parts put
    # its axis within 3 contour radii of the node, where the tests kept their centre; the bones of the
    # final skeleton slid it along the axis to 3.08 radii (0.37% of the height from the joint), past the
    # nearness rule, and the node fell back to its barycenter, 6.4% away (articulations._part_fits)
    error, _ = _errors(121)
    assert error.get("limb0_0", np.inf) < 1.0, error


def test_the_split_test_reads_through_a_node_where_fronts_meet():
    # random creature 15 (tuning seed; wide blends, noise 0.1% of the diagonal): limb0_0 (98 degrees)
    # and limb0_1 (65) share a limb whose skeleton runs through a topological node of degree 2; each
    # segment alone was too short for two parts, and limb0_0 was missed: the split test reads the run
    # of segments joined there as one part (articulations._chain_splits)
    animation = synth.generate_random(15, noise=0.001)
    fitted = evaluate(_extract(animation).skeleton, animation).joint_positions
    error = {j.name: j.distance_error for j in fitted.joints if j.node is not None}
    assert error.get("limb0_0", np.inf) < 3.0 and error.get("limb0_1", np.inf) < 3.0, error


def test_runs_of_segments_through_nodes_of_degree_two():
    # a limb 0-1-2-3-4 whose node 1 is a motion node, 2 a topological node of degree 2 and 3 a junction
    # (a branch to 5 leaves it): one run, 1-2-3; a motion node of degree 2 ends a run
    edges = np.array([[0, 1], [1, 2], [2, 3], [3, 4], [3, 5]])
    motion = np.array([False, True, False, False, False, False])
    assert articulations._chains(edges, motion) == [([1, 2], [1, 2, 3])]
    assert articulations._chains(edges, np.ones(6, dtype=bool)) == []


def test_coincident_losers_drops_the_worse_fit_of_a_pair_on_one_pivot():
    """After the final placement, two motion nodes whose centres coincide within half the smaller
    contour radius are one joint: the one of higher fit residual goes (tuning seeds 109, 179, 190),
    a node without a fit before any fitted one; nodes a radius apart are both kept."""
    from types import SimpleNamespace

    from kinskel.skeleton import SkeletonNode

    frames = np.zeros((3, 1, 3))

    def node(i, x, residual):
        at = frames[:, 0] + [x, 0.0, 0.0]
        return SkeletonNode(id=i, kind="motion", positions=at + [0.0, 5.0, 0.0],
                            joint_positions=at, fit_residual=residual)

    radius = np.ones(4)
    boundaries = np.arange(4)
    nodes = [node(0, 0.0, 0.2), node(1, 0.1, 0.1), node(2, 3.0, 0.1), node(3, 4.2, 0.3)]
    assert articulations._coincident_losers(SimpleNamespace(motion_nodes=nodes), radius, boundaries) == [0]
    nodes[1] = SkeletonNode(id=1, kind="motion", positions=nodes[0].joint_positions + [0.1, 0.0, 0.0])
    assert articulations._coincident_losers(SimpleNamespace(motion_nodes=nodes), radius, boundaries) == [1]



def test_the_residual_floor_is_what_noise_leaves_a_rigid_part():
    # a rigid part turning over 20 frames, every frame (the rest, frame 0, too) with Gaussian noise of
    # sigma per coordinate, as the benchmark adds it: its best rigid motions leave summed squared
    # residuals of 6 sigma^2 a point and moving frame (both frames' noise), the tests' floor; the 3
    # sigma^2 a point and frame counted before was 0.53 of it
    rng = np.random.default_rng(11)
    points, frames, sigma = 400, 20, 0.01
    rest = rng.normal(size=(points, 3)) * [1.0, 0.4, 0.2]
    angles = np.radians(np.linspace(0.0, 40.0, frames))
    c, s = np.cos(angles), np.sin(angles)
    R = np.zeros((frames, 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
    moved = np.einsum("tij,nj->nti", R, rest) + rng.normal(scale=sigma, size=(points, frames, 3))
    moved[:, 0] = rest = rest + rng.normal(scale=sigma, size=rest.shape)  # frame 0 is the rest
    error = float(_kabsch_errors(rest, moved, np.array([points]))[0][0])
    floor = articulations._residual_floor(sigma ** 2, points, frames)
    assert abs(error / floor - 1.0) < 0.05, (error, floor)
    # and sigma^2 from the rigid parts' L_d: 2 sigma^2 (T - 1) a rigid edge in expectation
    ctx = type("Ctx", (), {"weights": None, "shared": None})()
    assert articulations._noise_variance(np.full(50, 2.0 * sigma ** 2 * (frames - 1)), frames, ctx) == \
        pytest.approx(sigma ** 2)
