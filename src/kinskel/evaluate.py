"""Accuracy of a kinematic skeleton against a rigged ground truth (the paper's section 5 measure).

The motion nodes of an extracted skeleton are matched one to one with the true *articulations* (joints
whose incident bones rotate relative to each other) by the Hungarian algorithm on the frame-averaged 3D
distance; pairs farther apart than a cutoff are not matches. Reported, per articulation and in total:

- the location error as the paper measures it: the mean over frames of the absolute difference of the
  height coordinate (y by default), in % of the bounding-box height;
- the 3D location error: the mean over frames of the Euclidean distance, in % of the same height;
- recall (articulations that got a motion node) and precision (motion nodes that matched an articulation).

The bounding box is the mesh's in frame 0 when the truth file holds vertices (the generator's files and
the rigged sets of ../shared/data do), otherwise the joints' in frame 0. When motion nodes carry fitted
joint centres (``joint_positions``), those are evaluated as well, with a matching of their own.

Examples
--------
>>> from kinskel import synth, evaluate
>>> animation = synth.generate("snake", faces=3000, frames=10)
>>> result = evaluate.evaluate(evaluate.skeleton_from_truth(animation.truth()), animation.truth())
>>> result.positions.recall, result.positions.precision, result.positions.mean_distance_error
(1.0, 1.0, 0.0)
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from .errors import InputError
from .exchange.skeleton_json import load_skeleton, point_array, skeleton_from_dict
from .skeleton import Skeleton, SkeletonNode
from .synth import GroundTruth, SynthAnimation, load_truth

__all__ = ["Evaluation", "Scores", "JointScore", "MotionNodes", "evaluate", "articulations_from_joints",
           "read_motion_nodes", "read_truth", "skeleton_from_truth", "doubled_nodes", "DEFAULT_CUTOFF",
           "DEFAULT_MIN_ANGLE", "DEFAULT_DOUBLED"]

DEFAULT_CUTOFF = 5.0
"""Matching cutoff in % of the bounding-box height. The paper's error is 0.44% and neighbouring
articulations of the generated shapes are at least 8% apart, so 5% separates a misplaced node from a
node that belongs to another joint."""

DEFAULT_MIN_ANGLE = 5.0
"""Degrees: a rigged joint is an articulation when the angle between two of its bones varies by more."""

DEFAULT_DOUBLED = 1.0
"""% of the bounding-box height: two motion nodes whose fitted centres are closer are one joint found
twice (neighbouring articulations of the generated shapes are at least 8% apart)."""

_AXES = {"x": 0, "y": 1, "z": 2}


# ------------------------------------------------------------------------------------------- inputs

@dataclass
class MotionNodes:
    """The motion nodes of a skeleton, as the evaluation needs them.

    Attributes
    ----------
    ids : (K,) int64 node ids
    positions : (T, K, 3) float64 node positions (contour barycenters) in every frame
    joint_positions : (T, K, 3) float64 or None, fitted joint centres (NaN rows where a node has none)
    source : str
    """

    ids: np.ndarray
    positions: np.ndarray
    joint_positions: np.ndarray | None = None
    source: str = "<skeleton>"


def _stack_nodes(ids, positions, joint_positions, source) -> MotionNodes:
    frames = {len(p) for p in positions}
    if len(frames) > 1:
        raise InputError(f"{source}: motion nodes have different frame counts {sorted(frames)}")
    T = frames.pop() if frames else 1
    stacked = np.stack(positions, axis=1) if positions else np.zeros((T, 0, 3))
    fitted = None
    if any(p is not None for p in joint_positions):
        fitted = np.stack([np.full((T, 3), np.nan) if p is None else p for p in joint_positions], axis=1)
    return MotionNodes(np.array(ids, dtype=np.int64), stacked, fitted, source)


def read_motion_nodes(skeleton) -> MotionNodes:
    """The motion nodes of a :class:`~kinskel.skeleton.Skeleton`, a parsed skeleton JSON document
    (dict), a path to a ``skeleton.json``, or a :class:`MotionNodes` (returned as is). Documents and
    files are read by :func:`~kinskel.exchange.skeleton_json.skeleton_from_dict` (its rules, its errors)."""
    if isinstance(skeleton, MotionNodes):
        return skeleton
    source = "<skeleton>"
    if isinstance(skeleton, dict):
        skeleton = skeleton_from_dict(skeleton, source)
    elif not isinstance(skeleton, Skeleton):
        source = str(skeleton)
        skeleton, _ = load_skeleton(skeleton)
    nodes = skeleton.motion_nodes
    # a Skeleton built in memory is checked here (one read from JSON already was)
    return _stack_nodes(
        [node.id for node in nodes],
        [point_array(node.positions, f"{source}: node {node.id}: positions") for node in nodes],
        [None if node.joint_positions is None else
         point_array(node.joint_positions, f"{source}: node {node.id}: joint_positions", len(node.positions))
         for node in nodes], source)


def read_truth(truth) -> tuple[GroundTruth, np.ndarray | None]:
    """Ground truth and the frame-0 bounding box (2, 3) of the mesh when known.

    ``truth`` is a :class:`~kinskel.synth.GroundTruth`, a :class:`~kinskel.synth.SynthAnimation`, a
    path to an ``.npz`` with ``joints`` and ``joint_parents`` (and optionally ``vertices``,
    ``articulated``, ``joint_names``), or a pair ``(joints, joint_parents)``.
    """
    if isinstance(truth, SynthAnimation):
        rest = truth.vertices[0]
        return truth.truth(), np.stack([rest.min(0), rest.max(0)])
    if isinstance(truth, GroundTruth):
        return truth, None
    if isinstance(truth, tuple) and len(truth) == 2:
        joints = np.asarray(truth[0], dtype=np.float64)
        if joints.ndim == 2:
            joints = joints[None]
        return GroundTruth(joints, np.asarray(truth[1]).astype(np.int64)), None
    ground_truth = load_truth(truth)
    bbox = None
    with np.load(truth, allow_pickle=False) as data:
        if "vertices" in data.files:
            first = np.asarray(data["vertices"][0] if data["vertices"].ndim == 3 else data["vertices"],
                               dtype=np.float64)
            if first.ndim == 2 and first.shape[1] == 3 and len(first):
                bbox = np.stack([first.min(0), first.max(0)])
    return ground_truth, bbox


def skeleton_from_truth(truth, articulated: np.ndarray | None = None) -> Skeleton:
    """A skeleton whose motion nodes sit exactly on the true articulations (a perfect extraction).

    ``truth`` is anything :func:`read_truth` accepts; ``articulated`` (J,) bool defaults to the truth's
    own mask or, when it has none, :func:`articulations_from_joints`.
    """
    ground_truth, _ = read_truth(truth)
    if articulated is None:
        articulated = ground_truth.articulated
    if articulated is None:
        articulated = articulations_from_joints(ground_truth.joints, ground_truth.joint_parents)
    nodes = [SkeletonNode(k, "motion", ground_truth.joints[:, j].copy(),
                          joint_positions=ground_truth.joints[:, j].copy())
             for k, j in enumerate(np.flatnonzero(articulated))]
    return Skeleton(nodes)


# ---------------------------------------------------------------------------------- articulations

def articulations_from_joints(joints: np.ndarray, parents: np.ndarray,
                              min_angle_deg: float = DEFAULT_MIN_ANGLE) -> np.ndarray:
    """Joints whose incident bones change their relative angle by more than ``min_angle_deg``.

    The bones incident to joint j are the vectors from j to its parent and from j to each child; for
    every pair of them, the angle between the two vectors is measured in every frame, and j is an
    articulation when the range (max - min over frames) of some pair's angle exceeds the threshold.
    A leaf has a single bone and is never an articulation; bones shorter than 1e-9 of the skeleton's
    size (a joint on top of its parent) have no direction and are skipped. A pure twist about a bone
    does not change any angle and is not detected.

    Parameters
    ----------
    joints : (T, J, 3) float
    parents : (J,) int, -1 for the root
    min_angle_deg : float

    Returns
    -------
    (J,) bool
    """
    joints = np.asarray(joints, dtype=np.float64)
    parents = np.asarray(parents, dtype=np.int64)
    if joints.ndim == 2:
        joints = joints[None]
    J = joints.shape[1]
    child = np.flatnonzero(parents >= 0)
    # every bone seen from both of its ends: (joint, other end)
    ends = np.concatenate([np.stack([child, parents[child]], 1), np.stack([parents[child], child], 1)])
    vectors = joints[:, ends[:, 1]] - joints[:, ends[:, 0]]  # (T, 2B, 3)
    length = np.linalg.norm(vectors, axis=2)
    size = np.linalg.norm(np.ptp(joints[0], axis=0)) if J else 1.0
    usable = (length > 1e-9 * max(size, 1e-300)).all(axis=0)
    ends, vectors, length = ends[usable], vectors[:, usable], length[:, usable]
    directions = vectors / length[..., None]
    # all pairs of bones that share their first end
    first, second = np.triu_indices(len(ends), k=1)
    same_joint = ends[first, 0] == ends[second, 0]
    first, second = first[same_joint], second[same_joint]
    cosine = np.clip(np.einsum("tpk,tpk->tp", directions[:, first], directions[:, second]), -1.0, 1.0)
    angle = np.degrees(np.arccos(cosine))
    varies = np.ptp(angle, axis=0) > min_angle_deg if len(angle) else np.zeros(0, bool)
    articulated = np.zeros(J, bool)
    articulated[ends[first[varies], 0]] = True
    return articulated


# ------------------------------------------------------------------------------------------- scores

@dataclass
class JointScore:
    """One true articulation and the motion node matched to it (None when unmatched)."""

    joint: int
    name: str
    node: int | None
    height_error: float      # % of bbox height, mean over frames of |height difference|
    distance_error: float    # % of bbox height, mean over frames of the 3D distance
    nearest_distance: float  # % of bbox height, to the nearest motion node (matched or not)


@dataclass
class Scores:
    """Matching and errors for one kind of node position (contour barycenters or fitted centres)."""

    label: str
    joints: list = field(default_factory=list)     # JointScore per articulation
    unmatched_nodes: list = field(default_factory=list)
    recall: float = 0.0
    precision: float = 0.0
    mean_height_error: float = math.nan
    mean_distance_error: float = math.nan
    max_distance_error: float = math.nan

    @property
    def matched(self) -> int:
        return sum(score.node is not None for score in self.joints)


@dataclass
class Evaluation:
    """The result of :func:`evaluate`; errors are in % of the frame-0 bounding-box height."""

    positions: Scores
    joint_positions: Scores | None
    n_articulations: int
    n_motion_nodes: int
    bbox_height: float
    height_axis: int
    cutoff: float
    frames: int
    skeleton_source: str = ""
    truth_source: str = ""

    def to_dict(self) -> dict:
        """A JSON-friendly dictionary (NaN becomes None)."""
        def clean(value):
            if isinstance(value, float) and not math.isfinite(value):
                return None
            if isinstance(value, dict):
                return {k: clean(v) for k, v in value.items()}
            if isinstance(value, list):
                return [clean(v) for v in value]
            if isinstance(value, np.generic):
                return clean(value.item())
            return value
        result = asdict(self)
        for scores in (self.positions, self.joint_positions):
            if scores is not None:
                key = "positions" if scores is self.positions else "joint_positions"
                result[key]["matched"] = scores.matched
        result["height_axis"] = "xyz"[self.height_axis]
        return clean(result)

    def format_table(self) -> str:
        """A plain-text table: one row per articulation, then the totals."""
        fitted = self.joint_positions
        head = f"{'joint':<18}{'node':>6}{'height%':>9}{'3D%':>8}"
        if fitted is not None:
            head += f"{'fit node':>10}{'height%':>9}{'3D%':>8}"
        lines = [f"skeleton {self.skeleton_source}  vs  truth {self.truth_source}",
                 f"{self.n_articulations} articulations, {self.n_motion_nodes} motion nodes, "
                 f"{self.frames} frames; bbox height {self.bbox_height:.4g} along "
                 f"{'xyz'[self.height_axis]}; cutoff {self.cutoff:g}%", head, "-" * len(head)]

        def cells(score):
            if score is None or score.node is None:
                return f"{'-':>6}{'-':>9}{'-':>8}"
            return f"{score.node:>6}{score.height_error:>9.3f}{score.distance_error:>8.3f}"

        for k, score in enumerate(self.positions.joints):
            row = f"{score.name[:17]:<18}" + cells(score)
            if fitted is not None:
                row += "    " + cells(fitted.joints[k])
            lines.append(row)
        lines.append("-" * len(head))
        for scores in (self.positions, fitted):
            if scores is None:
                continue
            lines.append(
                f"{scores.label}: recall {scores.recall:.3f} ({scores.matched}/{self.n_articulations}), "
                f"precision {scores.precision:.3f}, mean height error {_fmt(scores.mean_height_error)}%, "
                f"mean 3D error {_fmt(scores.mean_distance_error)}% "
                f"(max {_fmt(scores.max_distance_error)}%)"
                + (f", unmatched nodes {scores.unmatched_nodes}" if scores.unmatched_nodes else ""))
        return "\n".join(lines)


def _fmt(value: float) -> str:
    return "-" if not math.isfinite(value) else f"{value:.3f}"


def _height_axis(axis, bbox: np.ndarray) -> int:
    if isinstance(axis, str):
        if axis == "longest":
            return int(np.argmax(bbox[1] - bbox[0]))
        if axis.lower() not in _AXES:
            raise InputError(f"height axis {axis!r}: use x, y, z, 0, 1, 2 or 'longest'")
        return _AXES[axis.lower()]
    if axis not in (0, 1, 2):
        raise InputError(f"height axis {axis!r}: use x, y, z, 0, 1, 2 or 'longest'")
    return int(axis)


def _match(label: str, nodes: np.ndarray, node_ids: np.ndarray, truth: np.ndarray, names: list,
           joint_ids: np.ndarray, height: float, axis: int, cutoff: float) -> Scores:
    """Hungarian matching of nodes (T, K, 3) to articulations (T, A, 3); nodes with NaN are ignored."""
    valid = np.isfinite(nodes).all(axis=(0, 2))
    nodes, node_ids = nodes[:, valid], node_ids[valid]
    K, A = nodes.shape[1], truth.shape[1]
    difference = nodes[:, :, None] - truth[:, None]                      # (T, K, A, 3)
    distance = 100.0 * np.linalg.norm(difference, axis=3).mean(0) / height  # (K, A)
    height_diff = 100.0 * np.abs(difference[..., axis]).mean(0) / height
    scores = Scores(label)
    matched_node = np.full(A, -1)
    if K and A:
        allowed = distance <= cutoff
        # a penalty larger than any sum of allowed costs: the most pairs first, then the least error
        penalty = 1.0 + distance[allowed].sum() if allowed.any() else 1.0
        rows, cols = linear_sum_assignment(np.where(allowed, distance, penalty + distance))
        keep = allowed[rows, cols]
        matched_node[cols[keep]] = rows[keep]
    for a in range(A):
        k = matched_node[a]
        nearest = float(distance[:, a].min()) if K else math.nan
        if k < 0:
            scores.joints.append(JointScore(int(joint_ids[a]), names[a], None, math.nan, math.nan,
                                            nearest))
        else:
            scores.joints.append(JointScore(int(joint_ids[a]), names[a], int(node_ids[k]),
                                            float(height_diff[k, a]), float(distance[k, a]), nearest))
    hit = matched_node >= 0
    scores.unmatched_nodes = [int(i) for i in np.setdiff1d(node_ids, node_ids[matched_node[hit]])]
    scores.recall = float(hit.sum() / A) if A else 1.0
    scores.precision = float(hit.sum() / K) if K else (1.0 if A == 0 else 0.0)
    if hit.any():
        scores.mean_height_error = float(height_diff[matched_node[hit], np.flatnonzero(hit)].mean())
        errors = distance[matched_node[hit], np.flatnonzero(hit)]
        scores.mean_distance_error = float(errors.mean())
        scores.max_distance_error = float(errors.max())
    return scores


def evaluate(skeleton, truth, cutoff: float = DEFAULT_CUTOFF, height_axis="y",
             min_angle_deg: float = DEFAULT_MIN_ANGLE, bbox_height: float | None = None) -> Evaluation:
    """Score the motion nodes of ``skeleton`` against the articulations of ``truth``.

    Parameters
    ----------
    skeleton : Skeleton, dict, path or MotionNodes
        The extracted skeleton (see :func:`read_motion_nodes`); only its motion nodes count. Their
        ``positions`` must have the truth's T frames, or a single frame (then compared with frame 0).
    truth : GroundTruth, SynthAnimation, path to .npz, or (joints, joint_parents)
        See :func:`read_truth`. Its ``articulated`` mask is used when present; otherwise articulations
        come from :func:`articulations_from_joints` with ``min_angle_deg``.
    cutoff : float
        Largest frame-averaged 3D distance of a match, in % of the bounding-box height.
    height_axis : {"y", "x", "z", 0, 1, 2, "longest"}
        Axis of the paper's height error and of the bounding-box height that normalises every error
        (the paper uses y; "longest" takes the axis of largest frame-0 extent).
    min_angle_deg : float
        Threshold of :func:`articulations_from_joints`.
    bbox_height : float, optional
        Override of the normalising height (when the truth has no mesh).

    Returns
    -------
    Evaluation
    """
    nodes = read_motion_nodes(skeleton)
    ground_truth, bbox = read_truth(truth)
    joints = np.asarray(ground_truth.joints, dtype=np.float64)
    T = joints.shape[0]
    if bbox is None:
        bbox = np.stack([joints[0].min(0), joints[0].max(0)])
    axis = _height_axis(height_axis, bbox)
    height = float(bbox_height) if bbox_height is not None else float(bbox[1, axis] - bbox[0, axis])
    if not height > 0:
        raise InputError(f"{ground_truth.source}: the bounding box has no extent along "
                         f"{'xyz'[axis]}; pass bbox_height")
    if cutoff <= 0:
        raise InputError(f"cutoff={cutoff}: the cutoff must be > 0 (% of the bbox height)")
    articulated = ground_truth.articulated
    if articulated is None:
        articulated = articulations_from_joints(joints, ground_truth.joint_parents, min_angle_deg)
    joint_ids = np.flatnonzero(articulated)
    names = ground_truth.joint_names or [f"joint_{j}" for j in range(joints.shape[1])]
    names = [str(names[j]) for j in joint_ids]

    node_frames = nodes.positions.shape[0]
    if node_frames == 1 and T > 1:
        joints = joints[:1]
    elif node_frames != T and nodes.positions.shape[1]:
        raise InputError(f"{nodes.source}: motion nodes have {node_frames} frames, "
                         f"the truth {ground_truth.source} has {T}")
    truth_points = joints[:, joint_ids]
    kwargs = dict(truth=truth_points, names=names, joint_ids=joint_ids, height=height, axis=axis,
                  cutoff=cutoff)
    positions = _match("contour barycenters", nodes.positions, nodes.ids, **kwargs)
    fitted = None
    if nodes.joint_positions is not None:
        # nodes without a fitted centre keep their barycenter, so that both rows count every node
        joint_positions = np.where(np.isfinite(nodes.joint_positions), nodes.joint_positions,
                                   nodes.positions)
        fitted = _match("fitted joint centres", joint_positions, nodes.ids, **kwargs)
    return Evaluation(positions, fitted, len(joint_ids), int(nodes.positions.shape[1]), height, axis,
                      float(cutoff), int(joints.shape[0]), nodes.source, ground_truth.source)


def doubled_nodes(skeleton, bbox_height: float, within: float = DEFAULT_DOUBLED) -> list:
    """Pairs of motion nodes that sit on one joint: fitted centres (the barycenter where a node has
    none) closer than ``within`` % of ``bbox_height``, as the frame-averaged distance.

    Parameters
    ----------
    skeleton : anything :func:`read_motion_nodes` accepts
    bbox_height : float, > 0, e.g. :attr:`Evaluation.bbox_height`
    within : float, % of ``bbox_height``

    Returns
    -------
    list of (node id, node id, distance in % of the height), closest first
    """
    if not bbox_height > 0:
        raise InputError(f"bbox_height={bbox_height}: the height must be > 0")
    nodes = read_motion_nodes(skeleton)
    points = nodes.positions
    if nodes.joint_positions is not None:
        points = np.where(np.isfinite(nodes.joint_positions), nodes.joint_positions, points)
    distance = 100.0 * np.linalg.norm(points[:, :, None] - points[:, None], axis=3).mean(0) / bbox_height
    first, second = np.triu_indices(len(nodes.ids), k=1)
    close = distance[first, second] < within
    pairs = [(int(nodes.ids[a]), int(nodes.ids[b]), float(distance[a, b]))
             for a, b in zip(first[close], second[close])]
    return sorted(pairs, key=lambda pair: pair[2])
