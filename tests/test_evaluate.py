"""Tests of kinskel.evaluate: matching, errors in % of the bbox height, recall and precision, and the
articulations of the rigged real sets."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from conftest import shared_file
from kinskel import evaluate as ev
from kinskel import synth
from kinskel.errors import InputError
from kinskel.skeleton import Skeleton, SkeletonNode


@pytest.fixture(scope="module")
def hand():
    return synth.generate("hand", faces=3000, frames=8, amplitude=30, seed=0)


def _height(animation) -> float:
    return float(np.ptp(animation.vertices[0][:, 1]))


def _skeleton_json(nodes_positions, fitted=None, topological=True) -> dict:
    nodes = []
    for k, positions in enumerate(nodes_positions):
        node = {"id": k, "kind": "motion", "position": positions[0].tolist(),
                "positions": positions.tolist()}
        if fitted is not None and fitted[k] is not None:
            node["joint_positions"] = fitted[k].tolist()
        nodes.append(node)
    if topological:
        first = nodes_positions[0]
        nodes.append({"id": len(nodes), "kind": "topological", "position": first[0].tolist(),
                      "positions": first.tolist()})
    return {"format": "kinskel-skeleton", "schema_version": 1, "nodes": nodes, "edges": []}


def test_perfect_skeleton(hand):
    result = ev.evaluate(ev.skeleton_from_truth(hand), hand)
    for scores in (result.positions, result.joint_positions):
        assert scores.recall == 1.0 and scores.precision == 1.0
        assert scores.mean_distance_error == pytest.approx(0.0, abs=1e-9)
        assert scores.mean_height_error == pytest.approx(0.0, abs=1e-9)
    assert result.n_articulations == hand.articulated.sum() == result.n_motion_nodes
    assert result.bbox_height == pytest.approx(_height(hand))


def test_shifted_skeleton_scores_the_shift(hand):
    truth = hand.truth()
    joints = truth.joints[:, truth.articulated]
    shift = np.array([0.01, 0.02, -0.02])
    nodes = MotionNodesFrom(joints + shift)
    result = ev.evaluate(nodes, hand)
    height = _height(hand)
    assert result.positions.recall == 1.0 and result.positions.precision == 1.0
    assert result.positions.mean_distance_error == pytest.approx(100 * np.linalg.norm(shift) / height)
    assert result.positions.mean_height_error == pytest.approx(100 * abs(shift[1]) / height)
    for row in result.positions.joints:
        assert row.distance_error == pytest.approx(100 * 0.03 / height)
    # another height axis: x
    result_x = ev.evaluate(nodes, hand, height_axis="x")
    height_x = float(np.ptp(hand.vertices[0][:, 0]))
    assert result_x.positions.mean_height_error == pytest.approx(100 * 0.01 / height_x)


def MotionNodesFrom(positions, fitted=None):
    return ev.MotionNodes(np.arange(positions.shape[1]), positions, fitted)


def test_missing_joint_lowers_recall_and_extra_node_lowers_precision(hand):
    truth = hand.truth()
    joints = truth.joints[:, truth.articulated]
    A = joints.shape[1]
    fewer = ev.evaluate(MotionNodesFrom(joints[:, 1:]), hand)
    assert fewer.positions.recall == pytest.approx((A - 1) / A)
    assert fewer.positions.precision == 1.0
    assert fewer.positions.joints[0].node is None
    far = joints[:, :1] + np.array([0.0, 5.0, 0.0])   # far from everything: no match
    more = ev.evaluate(MotionNodesFrom(np.concatenate([joints, far], axis=1)), hand)
    assert more.positions.recall == 1.0
    assert more.positions.precision == pytest.approx(A / (A + 1))
    assert more.positions.unmatched_nodes == [A]
    assert more.positions.mean_distance_error == pytest.approx(0.0, abs=1e-9)


def test_cutoff_rejects_a_distant_match(hand):
    truth = hand.truth()
    joints = truth.joints[:, truth.articulated]
    height = _height(hand)
    moved = joints.copy()
    moved[:, 0] += [0.0, 0.0, 0.04 * height]   # 4% off, out of the palm plane
    assert ev.evaluate(MotionNodesFrom(moved), hand, cutoff=5.0).positions.recall == 1.0
    strict = ev.evaluate(MotionNodesFrom(moved), hand, cutoff=3.0).positions
    assert strict.recall == pytest.approx(1 - 1 / joints.shape[1])
    assert strict.joints[0].nearest_distance == pytest.approx(4.0)


def test_one_to_one_matching_prefers_the_closer_node(hand):
    truth = hand.truth()
    joints = truth.joints[:, truth.articulated]
    # two nodes near articulation 0: one exact, one 1% off; only one may match it
    near = joints[:, :1] + np.array([0.01 * _height(hand), 0.0, 0.0])
    result = ev.evaluate(MotionNodesFrom(np.concatenate([near, joints], axis=1)), hand).positions
    assert result.recall == 1.0
    assert result.joints[0].node == 1 and result.unmatched_nodes == [0]


def test_json_skeleton_with_fitted_joint_positions(hand, tmp_path):
    truth = hand.truth()
    joints = truth.joints[:, truth.articulated]
    height = _height(hand)
    barycentres = joints + np.array([0.0, 0.02 * height, 0.0])
    fitted = [joints[:, k] + [0.005 * height, 0, 0] for k in range(joints.shape[1])]
    fitted[1] = None
    path = tmp_path / "skeleton.json"
    path.write_text(json.dumps(_skeleton_json([barycentres[:, k] for k in range(joints.shape[1])],
                                              fitted)))
    result = ev.evaluate(path, hand)
    assert result.n_motion_nodes == joints.shape[1]      # topological node ignored
    assert result.positions.mean_distance_error == pytest.approx(2.0)
    assert result.positions.mean_height_error == pytest.approx(2.0)
    rows = result.joint_positions.joints
    assert rows[0].distance_error == pytest.approx(0.5) and rows[0].height_error == pytest.approx(0.0)
    assert rows[1].distance_error == pytest.approx(2.0)  # no fitted centre: the barycentre counts
    table = result.format_table()
    assert "fitted joint centres" in table and truth.joint_names[np.flatnonzero(truth.articulated)[0]] in table
    as_dict = result.to_dict()
    json.dumps(as_dict)
    assert as_dict["positions"]["recall"] == 1.0 and as_dict["height_axis"] == "y"


def test_skeleton_object_and_saved_truth(hand, tmp_path):
    path = tmp_path / "hand.npz"
    hand.save(path)
    truth = hand.truth()
    nodes = [SkeletonNode(10 + k, "motion", truth.joints[:, j]) for k, j in
             enumerate(np.flatnonzero(truth.articulated))]
    nodes.append(SkeletonNode(99, "topological", truth.joints[:, 0]))
    result = ev.evaluate(Skeleton(nodes), path)
    assert result.positions.recall == 1.0 and result.positions.precision == 1.0
    assert result.positions.mean_distance_error < 1e-4    # float32 file
    assert result.joint_positions is None
    assert result.positions.joints[0].node == 10


def test_static_skeleton_is_compared_with_frame_0(hand):
    truth = hand.truth()
    joints = truth.joints[:1, truth.articulated]
    result = ev.evaluate(MotionNodesFrom(joints), hand)
    assert result.frames == 1 and result.positions.mean_distance_error == pytest.approx(0.0, abs=1e-9)


def test_bad_skeletons(hand, tmp_path):
    path = tmp_path / "bad.json"
    path.write_text("{not json")
    with pytest.raises(InputError, match="bad.json"):
        ev.evaluate(path, hand)
    path.write_text(json.dumps({"nodes": [{"id": 3, "kind": "motion", "positions": [[0, 1]]}]}))
    with pytest.raises(InputError, match="node 3: positions"):
        ev.evaluate(path, hand)
    path.write_text(json.dumps({"nodes": [{"id": 4, "kind": "motion", "positions": [[0, 1, 2]] * 3}]}))
    with pytest.raises(InputError, match="3 frames"):
        ev.evaluate(path, hand)
    path.write_text(json.dumps({"nodes": [{"id": 5, "kind": "bone", "position": [0, 0, 0]}]}))
    with pytest.raises(InputError, match="node 5: kind"):
        ev.evaluate(path, hand)
    with pytest.raises(InputError, match="no such file"):
        ev.evaluate(tmp_path / "none.json", hand)


def test_skeleton_json_has_one_rule_for_format(tmp_path):
    """evaluate and load_result read skeleton.json alike: "format" may be missing, not wrong."""
    from kinskel.exchange.skeleton_json import load_skeleton

    path = tmp_path / "skeleton.json"
    document = {"nodes": [{"id": 2, "kind": "motion", "positions": [[0, 1, 2], [0, 1, 3]]}]}
    path.write_text(json.dumps(document))
    skeleton, _ = load_skeleton(path)
    assert [node.id for node in skeleton.nodes] == [2] and skeleton.edges.shape == (0, 2)
    assert ev.read_motion_nodes(path).positions.shape == (2, 1, 3)
    path.write_text(json.dumps({**document, "format": "other"}))
    for read in (load_skeleton, ev.read_motion_nodes):
        with pytest.raises(InputError, match="format is 'other', expected 'kinskel-skeleton'"):
            read(path)


def test_articulations_of_a_simple_chain():
    # a bent three-joint chain whose middle joint closes from 90 to 45 degrees
    T = 5
    angle = np.radians(np.linspace(90, 45, T))
    joints = np.zeros((T, 3, 3))
    joints[:, 1] = [1.0, 0.0, 0.0]
    joints[:, 2, 0] = 1.0 - np.cos(angle)
    joints[:, 2, 1] = np.sin(angle)
    parents = np.array([-1, 0, 1])
    assert ev.articulations_from_joints(joints, parents).tolist() == [False, True, False]
    assert not ev.articulations_from_joints(joints, parents, min_angle_deg=50).any()
    rigid = np.repeat(joints[:1], T, axis=0)
    assert not ev.articulations_from_joints(rigid, parents).any()


@pytest.mark.parametrize("name", ["cylinder-poses-1.npz", "cylinder-poses-2.npz"])
def test_articulations_of_the_cylinder(name):
    truth = synth.load_truth(shared_file(name))
    articulated = ev.articulations_from_joints(truth.joints, truth.joint_parents)
    has_child = np.isin(np.arange(len(truth.joint_parents)), truth.joint_parents)
    # a chain 2-1-0-3-4: the interior joints 0, 1, 3 bend, the two tips do not count
    assert np.flatnonzero(articulated).tolist() == [0, 1, 3]
    assert not articulated[~has_child].any()


@pytest.mark.parametrize("name", ["cheburashka-poses-2.npz", "cesiumman-walk.npz"])
def test_articulations_of_rigged_characters(name):
    truth = synth.load_truth(shared_file(name))
    parents = truth.joint_parents
    articulated = ev.articulations_from_joints(truth.joints, parents)
    has_child = np.isin(np.arange(len(parents)), parents)
    assert not articulated[~has_child].any()          # never a leaf
    assert articulated.sum() >= 0.5 * has_child.sum()  # most interior joints move
    perfect = ev.evaluate(ev.skeleton_from_truth(shared_file(name)), shared_file(name))
    assert perfect.positions.recall == 1.0 and perfect.positions.precision == 1.0
    assert perfect.positions.mean_distance_error == pytest.approx(0.0, abs=1e-6)


def test_command_line(hand, tmp_path, capsys):
    from kinskel.commands import evaluate as command
    truth_path = tmp_path / "hand.npz"
    hand.save(truth_path)
    truth = hand.truth()
    joints = truth.joints[:, truth.articulated]
    skeleton_path = tmp_path / "skeleton.json"
    skeleton_path.write_text(json.dumps(_skeleton_json([joints[:, k] for k in range(joints.shape[1])])))
    parser = argparse.ArgumentParser()
    command.add_parser(parser.add_subparsers())
    args = parser.parse_args(["evaluate", str(skeleton_path), str(truth_path)])
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert "recall 1.000" in out and "wrist" in out
    args = parser.parse_args(["evaluate", str(skeleton_path), str(truth_path), "--json",
                              "--cutoff", "2"])
    assert args.func(args) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["cutoff"] == 2.0 and result["positions"]["precision"] == 1.0
