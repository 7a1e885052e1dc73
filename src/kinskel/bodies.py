"""Characters made of many pieces: the pieces grouped by how they move, the groups joined at joints, one
skeleton.

Game and library characters (mannequins, robots, a body with separate eyes and teeth) are built of
separate pieces that move together. The single-surface method sees each piece alone; here the pieces
are put back together by their motion (issue 17):

1. every piece's rigid motion from frame 0 is fitted (Kabsch, :func:`kinskel.geometry.rigid_motions`,
   on at most :data:`MAX_SAMPLES` of its vertices and :data:`TEST_FRAMES` frames spread over the
   sequence). A piece is *rigid* when its fit residual is at the level of the noise
   (:func:`noise_level`, read off the edge lengths of the whole mesh). A piece with fewer than 4
   vertices, or flat to a line, cannot be fitted;
2. two pieces are *near* when the distance between them, in every test frame, is at most :data:`NEAR`
   times the size of the smaller one, plus the larger of their mean edge lengths (the distance between
   the nearest vertices of two surfaces that touch; at most that same fraction, so that a coarse piece,
   a box of a few faces, does not reach far). The distance is that of the one piece's vertices within
   reach of the other's rest bounding box to a KD-tree of the other's vertices at rest, the frames
   mapped back to its rest pose by its rigid motion: one query per pair, whatever the frame count.
   Two bending pieces (a torso and a separate arm or head) have no rigid motion to map the frames back:
   their distance is measured in every test frame, a spread of the one's vertices queried against the
   other's in the same frame (one KD-tree for all the frames, :func:`_frame_gaps`);
3. near rigid pieces that move as one (each one's motion carries the other's vertices to within the
   fits' residuals, :data:`MATCH`) are one *body*. A piece that cannot be fitted, or is too small for
   the single-surface method and bends, follows the nearest piece (within :data:`NEAR` of that piece's
   size, plus the edge length); with none, a piece that cannot be fitted is left out, and said so;
4. a piece that bends (a skin, a torso) and is large enough (``min_piece_area``, as before) runs the
   single-surface method, as does a single rigid piece that is near nothing (an unrelated object: its
   skeleton is the one it has alone, as before);
5. two near units (bodies, or a body and a bending piece) that move relative to each other meet at a
   joint: the point their two rigid motions agree on (:func:`kinskel.joints.joint_centre`; the
   bending piece's motion is that of its segment at the contact), kept when the two motions carry it
   to within their fit residuals of each other (:func:`kinskel.joints.centre_disagreement`) and it lies
   within the smaller unit's size of the contact. A body that a segment of a bending piece carries
   rigidly (an eye in its head) joins that segment. Two bending pieces meet between their segments at
   the contact (the rim where they touch): segments that move as one are a rigid attachment (a head
   mesh on its neck, a cut across a bone), joined by an edge between their nearest nodes and no
   articulation; otherwise a joint as above, and each piece's own motion nodes within twice the rim's
   radius of it (where its side of the blend ends) are that articulation seen from one side and become
   topological nodes;
6. the joints that are kept form a graph of the units; its minimum spanning tree (weights: the joints'
   disagreement over its bound) makes one tree per character. Units with no joint (far apart in every
   frame, or moving in a way no joint explains) stay separate skeletons.

Every body gets nodes and edges of its own: its joints (motion nodes) joined by one edge (two joints),
a star from a centre node (three or more), or an edge to its farthest vertex (one joint, a tip); a body
with no joint gets one edge along its longest axis. Each of its vertices is in the segment of its
nearest edge. A joint on a bending piece is joined by an edge (without vertices) to the nearest end of
that piece's segment at the contact.

Cost: one rigid fit per piece on the test frames and one per body (and per bending piece's segment at a
contact) over all frames, one KD-tree per rigid piece at rest, one query per candidate pair (pairs whose
rest bounding boxes are near; for two bending pieces, one tree of their test frames' vertices near the
other's box); nothing is done for a mesh in one piece.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, minimum_spanning_tree

from ._pieceplan import PiecePlan, one_piece_plan
from .geometry import rigid_motions
from .joints import centre_disagreement, joint_centre, rotation_noise, rotation_range
from .repair import MIN_PIECE_FACES
from .skeleton import Skeleton, SkeletonNode
from .surface import Surface

__all__ = ["PiecePlan", "plan_pieces", "join_pieces", "noise_level", "NEAR", "RIGID_Z", "MATCH", "MAX_SAMPLES",
           "TEST_FRAMES"]

if TYPE_CHECKING:
    from scipy.spatial import cKDTree


def _kdtree(points: np.ndarray) -> "cKDTree":
    """scipy's KD-tree of ``points`` (m, 3), imported when first needed: a mesh in one piece never
    builds one, and scipy.spatial costs a whole ``kinskel extract`` about 0.06 s to import."""
    from scipy.spatial import cKDTree

    return cKDTree(points)


NEAR = 0.25
"""Two pieces are near when, in every frame, they are closer than this fraction of the smaller one's size
(its frame-0 bounding-box diagonal): a ball joint in its socket, an eye in its head, teeth in a mouth
touch (distance about an edge length); parts of unrelated objects, or limbs that only pass each other,
are not near in every frame."""

RIGID_Z = 3.0
"""A piece is rigid when its fit residual is under this many times the one the noise alone gives
(sqrt(6) times the noise: the noise of frame 0, the rest pose, and of the frame fitted to it)."""

MATCH = 1.5
"""A residual is explained by two fits when it is under this many times their residuals in quadrature:
the points of a piece carried by its neighbour's motion (one body), the images of a joint centre under
the two motions (a joint). What a fit leaves is the noise (or a bending segment's own non-rigidity),
and carrying it once more adds about that much again (a factor sqrt(2) at most)."""

MAX_SAMPLES = 256
"""Vertices of a piece used for its rigid fit and its distance queries (evenly spread over its vertex
list): a rigid fit's error goes as 1/sqrt(samples), and the distance they miss is about the piece's size
over sqrt(MAX_SAMPLES), well under :data:`NEAR`."""

TEST_FRAMES = 32
"""Frames (spread over the sequence, first and last included) on which nearness is tested."""

_NO_BENDING = "the animation has no non-rigid motion"
_RIGID_BODIES = ("every piece is rigid: the skeleton is that of its rigid bodies and the joints between "
                 "them (kinskel.bodies)")

_PROBE = 64
"""Vertices of a bending piece nearest the contact whose segments vote for its segment there (a cut's
rim and the ring or two next to it, at the face counts the method is used at)."""

_PATCH = 12
"""Vertices a segment of an analysed piece needs for its motion at a contact to be fitted (on its vertices
near the contact when it has that many there)."""

_NUMERIC = 1e-6
"""Fraction of a piece's size that round-off alone can put into a residual (float32 input)."""


# ------------------------------------------------------------------------------------------- pieces

def noise_level(positions: np.ndarray, edges: np.ndarray) -> float:
    """Standard deviation of the noise on a coordinate: the median over the edges of the standard
    deviation of their length over the frames (most edges of a mesh do not stretch, so theirs is the
    noise's; the median is not biased low by the few frames, as a low percentile is), over sqrt(2) (an
    edge's length takes the noise of its two ends).

    Parameters
    ----------
    positions : (T, n, 3) float, at most :data:`TEST_FRAMES` frames are read
    edges : (E, 2) int
    """
    take = _test_frames(len(positions))
    if len(take) < 2 or not len(edges):
        return 0.0
    frames = np.asarray(positions[take], dtype=np.float64)
    lengths = np.linalg.norm(frames[:, edges[:, 0]] - frames[:, edges[:, 1]], axis=2)  # (S, E)
    return float(np.median(lengths.std(axis=0)) / np.sqrt(2.0))


def _test_frames(T: int) -> np.ndarray:
    return np.unique(np.linspace(0, T - 1, min(T, TEST_FRAMES)).round().astype(np.int64))


def _piece_members(vertex_piece: np.ndarray, n_pieces: int) -> list[np.ndarray]:
    """The vertices of every piece, in increasing order."""
    order = np.argsort(vertex_piece, kind="stable")
    counts = np.bincount(vertex_piece[vertex_piece >= 0], minlength=n_pieces)
    start = np.count_nonzero(vertex_piece < 0)
    return np.split(order[start:], np.cumsum(counts)[:-1])


def _spread(index: np.ndarray, count: int) -> np.ndarray:
    """At most ``count`` of ``index``, evenly spread over it."""
    if len(index) <= count:
        return index
    return index[np.linspace(0, len(index) - 1, count).round().astype(np.int64)]


def _fittable(points: np.ndarray) -> bool:
    """At least 4 points, not all on a line (a rigid fit is then determined)."""
    if len(points) < 4:
        return False
    spread = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
    return bool(spread[1] > _NUMERIC * max(spread[0], 1e-300))


def _fit(rest: np.ndarray, positions: np.ndarray, index: np.ndarray):
    """Rigid motions (R (T, 3, 3), t (T, 3)) of the points ``index`` and their RMS residual (3D)."""
    R, t = rigid_motions(rest[index], positions[:, index])
    moved = np.einsum("tij,nj->tni", R, rest[index]) + t[:, None]
    residual = float(np.sqrt(((moved - positions[:, index]) ** 2).sum(axis=2).mean()))
    return R, t, residual


def _carried(R, t, rest_points, frames) -> float:
    """RMS distance (3D) between the points' frames (T, k, 3) and their rest (k, 3) carried by (R, t)."""
    moved = np.einsum("tij,nj->tni", R, rest_points) + t[:, None]
    return float(np.sqrt(((moved - frames) ** 2).sum(axis=2).mean()))


def _explained(value: float, *residuals: float, size: float = 0.0) -> bool:
    """True when ``value`` is under :data:`MATCH` times the fits' ``residuals`` in quadrature (plus the
    round-off of a piece of ``size``)."""
    return value <= MATCH * float(np.sqrt(sum(r * r for r in residuals))) + _NUMERIC * size


def _gaps(tree: cKDTree, R, t, frames: np.ndarray) -> np.ndarray:
    """(S,) distance, in each frame, from points ``frames`` (S, k, 3) to a rigid piece whose rest
    vertices are in ``tree`` and whose motion in those frames is (R (S, 3, 3), t (S, 3))."""
    local = np.einsum("sji,skj->ski", R, frames - t[:, None])  # R^T (x - t): back to its rest pose
    distance, _ = tree.query(local.reshape(-1, 3))
    return distance.reshape(frames.shape[:2]).min(axis=1)


def plan_pieces(surface: Surface) -> PiecePlan:
    """The role of every piece of ``surface`` (see the module docstring, steps 1-4).

    A surface in one piece is analysed as it is, with no fit. Otherwise the pieces at least
    ``min_piece_area`` of the area and :data:`~kinskel.repair.MIN_PIECE_FACES` faces
    (``surface.pieces.kept``) that bend, or are rigid and near nothing, run the single-surface method;
    every other piece is in a rigid body, follows a neighbour, or is left out (too small or flat to fit
    and near nothing).
    """
    trivial = one_piece_plan(surface)
    if trivial is not None:
        return trivial
    pieces = surface.pieces
    P = pieces.n_pieces
    rest, take = surface.rest, _test_frames(surface.n_frames)
    frames = np.asarray(surface.positions[take], dtype=np.float64)  # the frames every test reads
    members = _piece_members(pieces.vertex_piece, P)
    size = np.array([np.linalg.norm(np.ptp(rest[m], axis=0)) for m in members])
    samples = [_spread(m, MAX_SAMPLES) for m in members]
    noise = noise_level(frames, surface.edges)
    edges = surface.edges
    edge_piece = pieces.vertex_piece[edges[:, 0]]
    length = np.linalg.norm(rest[edges[:, 0]] - rest[edges[:, 1]], axis=1)
    spacing = np.bincount(edge_piece, length, P) / np.maximum(np.bincount(edge_piece, minlength=P), 1)
    plan = PiecePlan(surface, np.full(P, "", dtype=object), np.full(P, -1), np.full(P, -1),
                     np.zeros(0, np.int64), size=size, spacing=spacing, noise=noise, samples=samples,
                     members=members, residual=np.full(P, np.inf), take=take, frames=frames)
    fittable = np.array([_fittable(rest[s]) for s in samples])
    for p in np.flatnonzero(fittable):  # a loop over pieces, fitted on the test frames
        R, t, plan.residual[p] = _fit(rest, frames, samples[p])
        plan.motions[p] = (R, t)
    rigid = fittable & (plan.residual <= RIGID_Z * np.sqrt(6.0) * noise + _NUMERIC * size)
    plan.trees = {p: _kdtree(rest[members[p]]) for p in np.flatnonzero(rigid)}
    plan.near = _near_pairs(plan, rigid)
    big = pieces.kept & (pieces.faces >= MIN_PIECE_FACES)
    _group(plan, rigid, big)
    bending = np.zeros(P, bool)
    bending[plan.analysed] = ~rigid[plan.analysed] & ~plan.discard
    plan.touching = _touching_pairs(plan, bending)
    return plan


def _boxes(plan: PiecePlan):
    """Every piece's rest bounding box (lo, hi: (P, 3) each) and, per pair, the gap between the boxes
    and the reach of nearness (the module docstring, step 2): (P, P) each."""
    rest = plan.surface.rest
    lo = np.array([rest[m].min(axis=0) for m in plan.members])
    hi = np.array([rest[m].max(axis=0) for m in plan.members])
    box_gap = np.linalg.norm(np.maximum(0.0, np.maximum(lo[:, None] - hi[None], lo[None] - hi[:, None])),
                             axis=2)
    smaller = NEAR * np.minimum(plan.size[:, None], plan.size[None])
    reach = smaller + np.minimum(np.maximum(plan.spacing[:, None], plan.spacing[None]), smaller)
    return lo, hi, box_gap, reach


def _within(points: np.ndarray, lo: np.ndarray, hi: np.ndarray, margin: float) -> np.ndarray:
    """(k,) bool: points (k, 3) within ``margin`` of the box lo, hi."""
    return np.all((points >= lo - margin) & (points <= hi + margin), axis=1)


def _touching_pairs(plan: PiecePlan, bending: np.ndarray) -> dict:
    """{(a, b): (largest gap over the test frames, gap at rest)}, a < b, for every pair of near bending
    pieces (a torso and a separate arm or head). No rigid motion maps their frames back to the rest
    pose, so the distance is measured in every test frame: each piece's vertices within reach of the
    other's rest box (those that can touch it), the query ones spread, against all the others in the
    same frame. Candidates are pairs whose rest bounding boxes are near, as in :func:`_near_pairs`."""
    lo, hi, box_gap, reach = _boxes(plan)
    rest = plan.surface.rest
    candidate = np.triu((box_gap <= reach) & bending[:, None] & bending[None], 1)
    touching = {}
    for a, b in zip(*np.nonzero(candidate)):  # a loop over the few candidate pairs
        held = plan.members[a][_within(rest[plan.members[a]], lo[b], hi[b], reach[a, b])]
        asked = plan.members[b][_within(rest[plan.members[b]], lo[a], hi[a], reach[a, b])]
        if not len(held) or not len(asked):
            continue
        gaps = _frame_gaps(plan.frames[:, held], plan.frames[:, _spread(asked, MAX_SAMPLES)])
        if gaps.max() <= reach[a, b]:
            touching[(int(a), int(b))] = (float(gaps.max()), float(gaps[0]))
    return touching


def _frame_gaps(held: np.ndarray, asked: np.ndarray) -> np.ndarray:
    """(S,) distance, in each frame, between points ``asked`` (S, q, 3) and ``held`` (S, k, 3).

    One KD-tree holds every frame's points, the frame a fourth coordinate spaced farther apart than any
    two points of a frame: a query point's nearest neighbour is in its own frame (a tree per frame,
    without a loop over the frames)."""
    S = len(held)
    span = max(float(np.ptp(np.concatenate([held.reshape(-1, 3), asked.reshape(-1, 3)]), axis=0).max()),
               1e-300)
    level = 4.0 * span * np.arange(S, dtype=np.float64)

    def lifted(points):
        return np.concatenate([points, np.broadcast_to(level[:, None, None], points.shape[:2] + (1,))],
                              axis=2).reshape(-1, 4)

    distance, _ = _kdtree(lifted(held)).query(lifted(asked))
    return distance.reshape(asked.shape[:2]).min(axis=1)


def _near_pairs(plan: PiecePlan, rigid: np.ndarray) -> dict:
    """{(a, b): (largest gap over the test frames, gap at rest)} for every pair of near pieces, ``a``
    rigid (its rest tree is queried), ``b`` fittable; candidates are pairs whose rest bounding boxes are
    within :data:`NEAR` of the smaller size."""
    rest = plan.surface.rest
    lo, hi, box_gap, reach = _boxes(plan)
    fitted = np.array([p in plan.motions for p in range(len(plan.size))])
    candidate = (box_gap <= reach) & rigid[:, None] & fitted[None]
    np.fill_diagonal(candidate, False)
    near = {}
    for a, b in zip(*np.nonzero(candidate)):  # a loop over candidate pairs (neighbours)
        if rigid[b] and b < a:  # a pair of rigid pieces is tested once
            continue
        # the query: b's vertices within reach of a's box at rest (where b can touch a), spread
        index = plan.members[b]
        inside = _within(rest[index], lo[a], hi[a], reach[a, b])
        if not inside.any():
            continue
        index = _spread(index[inside], MAX_SAMPLES)
        R, t = plan.motions[a]
        gaps = _gaps(plan.trees[a], R, t, plan.frames[:, index])
        if gaps.max() <= reach[a, b]:
            near[(int(a), int(b))] = (float(gaps.max()), float(gaps[0]))
    return near


def _group(plan: PiecePlan, rigid: np.ndarray, big: np.ndarray) -> None:
    """Steps 3-4: rigid bodies, followers, the analysed pieces and those left out (in ``plan``)."""
    P = len(plan.size)
    same = []
    for a, b in plan.near:  # a loop over near pairs
        if rigid[a] and rigid[b]:
            if _moves_with(plan, (plan.motions[a], plan.samples[a]), (plan.motions[b], plan.samples[b]),
                           plan.residual[[a, b]], max(plan.size[a], plan.size[b])):
                same.append((a, b))
    pairs = np.array(same, dtype=np.int64).reshape(-1, 2)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(P, P))
    _, label = connected_components(graph, directed=False)
    touched = np.zeros(P, bool)
    for a, b in plan.near:
        touched[[a, b]] = True
    lone_rigid = rigid & ~touched & big
    analysed = (big & ~rigid) | lone_rigid
    in_body = rigid & ~analysed
    plan.role[analysed] = "analysed"
    plan.role[in_body] = "body"
    _, plan.body[in_body] = np.unique(label[in_body], return_inverse=True)
    _followers(plan, ~analysed & ~in_body)
    plan.analysed = np.flatnonzero(analysed).astype(np.int64)
    if not len(plan.analysed):  # the pipeline needs a surface: the largest piece runs, its skeleton goes
        plan.analysed, plan.discard = np.array([0], dtype=np.int64), plan.role[0] != "left out"
        if not plan.discard:  # ... unless it is left out: then it is analysed, as before
            plan.role[0] = "analysed"

    note = replace(plan.surface.pieces, kept=plan.role != "left out", role=plan.role).describe()
    if note:
        plan.notes.append(note)


def _moves_with(plan: PiecePlan, first, second, residuals, size: float) -> bool:
    """True when two parts ``first``, ``second`` (each ``(motion, points)``: its rigid motion and the
    vertices it was fitted to) move as one: each one's motion carries the other's points to within the
    fits' residuals (both ways: a ball turning about its own centre moves its points little, the limb
    it turns against does not)."""
    rest, frames = plan.surface.rest, plan.frames
    return all(_explained(_carried(*motion, rest[index], frames[:, index]), *residuals, size=size)
               for (motion, _), (_, index) in ((first, second), (second, first)))


def _followers(plan: PiecePlan, free: np.ndarray) -> None:
    """Pieces ``free`` (P,) bool follow the nearest piece in a body or analysed, within :data:`NEAR` of
    that piece's size at rest; one that cannot follow is a body of its own when it can be fitted, else
    left out."""
    rest = plan.surface.rest
    hosts = np.flatnonzero(~free)
    trees = {h: plan.trees.get(h) or _kdtree(rest[plan.members[h]]) for h in hosts}
    for p in np.flatnonzero(free):  # a loop over the few small pieces
        points = rest[plan.samples[p]]
        gap = np.array([trees[h].query(points)[0].min() for h in hosts]) if len(hosts) else np.zeros(0)
        ok = gap <= NEAR * plan.size[hosts] + np.maximum(plan.spacing[hosts], plan.spacing[p])
        if ok.any():
            plan.role[p], plan.follows[p] = "follows", hosts[ok][np.argmin(gap[ok])]
        elif p in plan.motions:
            plan.role[p], plan.body[p] = "body", plan.body.max(initial=-1) + 1
        else:
            plan.role[p] = "left out"


# ------------------------------------------------------------------------------------------- joints

@dataclass
class _Unit:
    """A rigid body (``pieces``) or an analysed piece (``analysed``): its vertices (the followers'
    included), its motion and fit residual (bodies), its size."""

    vertices: np.ndarray
    pieces: np.ndarray
    size: float
    analysed: int = -1
    motion: tuple | None = None
    residual: float = 0.0
    points: np.ndarray | None = None  # the vertices its motion was fitted to
    anchor: tuple | None = None  # an absorbed body: (analysed unit, segment) that carries it


@dataclass
class _Joint:
    units: tuple          # (u, v)
    anchors: tuple        # per side: the analysed piece's segment at the contact, or None
    positions: np.ndarray  # (T, 3)
    bend: float
    bend_noise: float
    disagreement: float
    weight: float
    link: bool = False     # two analysed pieces' segments that move as one: an edge, no joint node
    reach: float = 0.0     # two analysed pieces: their motion nodes this near the joint are the joint


def _units(plan: PiecePlan, segments: np.ndarray) -> list[_Unit]:
    """The bodies (numbered as ``plan.body``) then the analysed pieces (unless discarded)."""
    rest, positions = plan.surface.rest, plan.surface.positions
    host = np.where(plan.role == "follows", plan.follows, np.arange(len(plan.role)))
    units = []
    for b in range(plan.n_bodies):  # a loop over bodies
        pieces = np.flatnonzero(plan.body == b)
        vertices = np.concatenate([plan.members[p] for p in np.flatnonzero(plan.body[host] == b)])
        fit = _spread(np.concatenate([plan.samples[p] for p in pieces]), 4 * MAX_SAMPLES)
        R, t, residual = _fit(rest, positions, fit)
        units.append(_Unit(np.sort(vertices), pieces, float(np.linalg.norm(np.ptp(rest[vertices], axis=0))),
                           motion=(R, t), residual=residual, points=fit))
    if not plan.discard:
        for s in plan.analysed:
            units.append(_Unit(plan.members[s], np.array([s]), float(plan.size[s]), analysed=int(s)))
    return units


def _contact(plan: PiecePlan, a: int, b: int) -> np.ndarray:
    """(3,) rest-pose centre of the contact of pieces ``a`` (rigid) and ``b``, where a hinge's fit keeps
    its coordinate along the axis (:func:`kinskel.joints.joint_centre`).

    When the smaller piece's centroid lies within a quarter of its size of the other piece, the smaller
    piece sits on the contact (a ball joint, a hinge's housing: centred on the pivot) and its centroid
    is the centre. Otherwise the centre is the mean of the sampled vertices of each piece within a tenth
    of the smaller size of its closest approach to the other."""
    rest = plan.surface.rest
    tree_b = plan.trees.get(b) or _kdtree(rest[plan.members[b]])
    small, other = (a, tree_b) if plan.size[a] <= plan.size[b] else (b, plan.trees[a])
    centroid = rest[plan.members[small]].mean(axis=0)
    if other.query(centroid)[0] <= 0.25 * plan.size[small]:
        return centroid
    band = 0.1 * min(plan.size[a], plan.size[b])
    d_b, _ = plan.trees[a].query(rest[plan.samples[b]])
    d_a, _ = tree_b.query(rest[plan.samples[a]])
    close = np.concatenate([rest[plan.samples[b]][d_b <= d_b.min() + band],
                            rest[plan.samples[a]][d_a <= d_a.min() + band]])
    return close.mean(axis=0)


def _patch(plan: PiecePlan, unit: _Unit, segments: np.ndarray, a: int, c0: np.ndarray, probe=None,
           radius=None):
    """The segment of analysed ``unit`` where piece ``a`` meets it (of those with at least :data:`_PATCH`
    vertices, the one most of the vertices nearest to ``probe`` are in; ``probe``: vertices near the
    contact, by default ``a``'s samples), and that segment's rigid motion near the contact ``c0`` (its
    vertices within ``radius`` of it, by default twice ``a``'s size, or all): ``(segment, (R, t),
    residual, vertices fitted)``, or None when it has no segment there."""
    rest, positions = plan.surface.rest, plan.surface.positions
    tree = _kdtree(rest[unit.vertices])
    _, nearest = tree.query(rest[plan.samples[a] if probe is None else probe])
    labels = segments[unit.vertices[nearest]]
    votes = np.bincount(labels[labels >= 0])
    for k in np.argsort(-votes, kind="stable")[:np.count_nonzero(votes)]:  # the most voted first
        own = unit.vertices[segments[unit.vertices] == k]
        local = own[np.linalg.norm(rest[own] - c0, axis=1) <= (2.0 * plan.size[a] if radius is None else radius)]
        use = _spread(local if len(local) >= _PATCH else own, MAX_SAMPLES)
        # a cut's rim is often split among tiny segments (a few vertices each): the next one is taken
        if len(own) >= _PATCH and _fittable(rest[use]):
            R, t, residual = _fit(rest, positions, use)
            return int(k), (R, t), residual, use
    return None


def _candidates(plan: PiecePlan, units: list, segments: np.ndarray) -> list[_Joint]:
    """Step 5: a joint for every pair of near units that move against each other in a way a joint
    explains; bodies that an analysed piece's segment carries rigidly are absorbed (``anchor``)."""
    unit_of = np.full(len(plan.role), -1)
    for u, unit in enumerate(units):
        unit_of[unit.pieces] = u
    best = {}
    # touching pairs (a tenth of the smaller size) first, the smallest first: a ball joint or a hinge's
    # housing rather than the limbs around it
    def order(item):
        (a, b), (_, gap0) = item
        small = min(plan.size[a], plan.size[b])
        return gap0 > 0.1 * small, small, gap0

    for (a, b), _ in sorted({**plan.near, **plan.touching}.items(), key=order):
        u, v = unit_of[a], unit_of[b]
        if u < 0 or v < 0 or u == v or (min(u, v), max(u, v)) in best:
            continue
        best[(min(u, v), max(u, v))] = (a, b) if u < v else (b, a)
    joints = []
    for (u, v), (a, b) in sorted(best.items()):  # a loop over near pairs of units
        both = units[u].analysed >= 0  # u < v: the bodies come first
        joint = (_bending_joint if both else _joint)(plan, units, segments, u, v, a, b)
        if joint is not None:
            joints.append(joint)
    return joints


def _joint(plan: PiecePlan, units, segments, u: int, v: int, a: int, b: int):
    """The joint of units ``u`` < ``v`` that meet at pieces ``a``, ``b`` (None: no joint explains their
    motion, or ``v``, a body, is absorbed by analysed ``u``)."""
    c0 = _contact(plan, a, b)  # u < v: u is a body, a rigid piece
    sides, anchors = [], []
    for unit, other in ((units[u], b), (units[v], a)):
        if unit.analysed < 0:
            sides.append((unit.motion, unit.points, unit.residual, unit.size))
            anchors.append(None)
            continue
        patch = _patch(plan, unit, segments, other, c0)
        if patch is None:
            return None
        sides.append((patch[1], patch[3], patch[2], unit.size))
        anchors.append(patch[0])
    (m1, p1, r1, s1), (m2, p2, r2, s2) = sides
    take = plan.take
    if _moves_with(plan, ((m1[0][take], m1[1][take]), p1), ((m2[0][take], m2[1][take]), p2), (r1, r2),
                   max(s1, s2)):
        if anchors[1] is not None:  # a body that a segment carries: absorbed into it
            units[u].anchor = (v, anchors[1])
        return None
    joint = _articulation(plan, (u, v), tuple(anchors), c0, sides[0], sides[1])
    if joint is None or anchors[1] is None:
        return joint
    return replace(joint, reach=2.0 * _rim_centre(plan, a, b)[1])  # as for two bending pieces


def _articulation(plan: PiecePlan, pair: tuple, anchors: tuple, c0: np.ndarray, first, second):
    """The joint of the units ``pair`` whose sides ``first``, ``second`` (each: its motion (R, t) over all
    frames, the vertices fitted, the fit residual, the unit's size) move against each other near the
    rest contact ``c0``: at the point their motions agree on, kept when they carry it to within their
    residuals of each other and it lies within the smaller unit's size of ``c0`` (else None)."""
    (m1, p1, r1, s1), (m2, p2, r2, s2) = first, second
    c, positions, _ = joint_centre(m1[0], m1[1], m2[0], m2[1], c0)
    gap = centre_disagreement(m1[0], m1[1], m2[0], m2[1], c)
    bound = MATCH * np.hypot(r1, r2) + _NUMERIC * (s1 + s2)
    if not (np.isfinite(positions).all() and gap <= bound and np.linalg.norm(c - c0) <= min(s1, s2)):
        return None
    rest = plan.surface.rest
    noise = np.hypot(rotation_noise(rest[p1], np.full(len(p1), r1 ** 2)),
                     rotation_noise(rest[p2], np.full(len(p2), r2 ** 2)))
    return _Joint(pair, anchors, positions, rotation_range(m1[0], m2[0]),
                  float(np.degrees(noise)), gap, 1.0 + gap / max(bound, 1e-300))


def _rim_centre(plan: PiecePlan, a: int, b: int) -> tuple[np.ndarray, float]:
    """The rest-pose centre (3,) of the contact of bending pieces ``a`` and ``b``, and its radius: the
    mean of each one's vertices within an edge length of its closest approach to the other (the rim of
    a cut, the ring where a head mesh meets its neck), and their largest distance to it. (The band that
    :func:`_contact` takes, a tenth of the smaller size deep, would reach off the rim into both.)"""
    rest, spacing = plan.surface.rest, max(plan.spacing[a], plan.spacing[b])
    rims = []
    for one, other in ((a, b), (b, a)):
        distance, _ = _kdtree(rest[plan.members[other]]).query(rest[plan.members[one]])
        rims.append(rest[plan.members[one][distance <= distance.min() + spacing]])
    rims = np.concatenate(rims)
    centre = rims.mean(axis=0)
    return centre, float(np.linalg.norm(rims - centre, axis=1).max(initial=0.0))


def _bending_joint(plan: PiecePlan, units, segments, u: int, v: int, a: int, b: int):
    """The joint of analysed units ``u``, ``v`` whose bending pieces ``a``, ``b`` touch: between their
    segments at the contact (each one's motion fitted on its vertices within half the smaller piece's
    size of it). Segments that move as one are a rigid attachment (a head mesh on its neck): a link, an
    edge between their nearest nodes; otherwise an articulation (:func:`_articulation`)."""
    rest, take = plan.surface.rest, plan.take
    c0, rim = _rim_centre(plan, a, b)
    radius = 0.5 * min(plan.size[a], plan.size[b])
    sides = []
    for unit, other in ((units[u], b), (units[v], a)):
        # its own vertices nearest the contact decide which segment meets it: a cut's rim is often
        # split among tiny segments, the nearest vertices to the other piece would pick one of them
        probe = unit.vertices[np.argsort(np.linalg.norm(rest[unit.vertices] - c0, axis=1))[:_PROBE]]
        patch = _patch(plan, unit, segments, other, c0, probe=probe, radius=radius)
        if patch is None:
            return None
        sides.append(patch)
    (k1, m1, r1, p1), (k2, m2, r2, p2) = sides
    size = max(units[u].size, units[v].size)
    if _moves_with(plan, ((m1[0][take], m1[1][take]), p1), ((m2[0][take], m2[1][take]), p2), (r1, r2), size):
        return _Joint((u, v), (k1, k2), None, 0.0, 0.0, 0.0, 1.0, link=True)
    joint = _articulation(plan, (u, v), (k1, k2), c0, (m1, p1, r1, units[u].size), (m2, p2, r2, units[v].size))
    # each piece alone may have put a motion node where its side of the joint's blend ends, about a
    # limb's radius from it: the same articulation, seen from one side
    return None if joint is None else replace(joint, reach=2.0 * rim)


def _spanning_joints(joints: list, n_units: int, units: list) -> list:
    """Step 6: the joints of a minimum spanning tree of the units (an absorbed body counts as the unit
    that absorbed it)."""
    home = np.array([u if unit.anchor is None else unit.anchor[0] for u, unit in enumerate(units)])
    best = {}
    for k, joint in enumerate(joints):
        u, v = home[list(joint.units)]
        key = (min(u, v), max(u, v))
        if u != v and (key not in best or joint.weight < joints[best[key]].weight):
            best[key] = k
    if not best:
        return []
    keys = np.array(list(best.keys()))
    weights = np.array([joints[k].weight for k in best.values()])
    tree = minimum_spanning_tree(coo_matrix((weights, (keys[:, 0], keys[:, 1])),
                                            shape=(n_units, n_units)).tocsr()).tocoo()
    kept = {(min(i, j), max(i, j)) for i, j in zip(tree.row, tree.col)}
    return [joints[best[key]] for key in sorted(kept)]


# ----------------------------------------------------------------------------------------- skeleton

class _Builder:
    """The skeleton under construction: the analysed pieces' nodes and edges first, as they are."""

    def __init__(self, skeleton: Skeleton, positions: np.ndarray):
        self.nodes = list(skeleton.nodes)
        self.edges = [tuple(e) for e in np.asarray(skeleton.edges).reshape(-1, 2).tolist()]
        self.positions = positions

    def node(self, kind: str, positions: np.ndarray, piece: int, vertex=None, critical=None, joint=None):
        node = SkeletonNode(len(self.nodes), kind, np.asarray(positions, dtype=np.float64), critical=critical,
                            vertex=vertex, piece=int(piece))
        if joint is not None and kind == "motion":
            node = replace(node, joint_positions=joint.positions.copy(), bend=joint.bend,
                           bend_noise=joint.bend_noise, fit_residual=joint.disagreement)
        self.nodes.append(node)
        return node.id

    def edge(self, a: int, b: int) -> int:
        self.edges.append((int(a), int(b)))
        return len(self.edges) - 1

    def skeleton(self) -> Skeleton:
        return Skeleton(self.nodes, np.array(self.edges, dtype=np.int64).reshape(-1, 2))


def _body_skeleton(builder: _Builder, unit: _Unit, joints: list, origin: np.ndarray) -> np.ndarray:
    """Nodes and edges of a rigid body with joint nodes ``joints`` (ids), and the segment of each of its
    vertices (the nearest edge at rest). Returns (len(unit.vertices),) int64."""
    rest = builder.positions[0].astype(np.float64)
    R, t = unit.motion
    points = rest[unit.vertices]
    piece = int(unit.pieces[0])
    ends = [builder.nodes[j].positions[0] for j in joints]
    if len(joints) >= 3:
        centre = np.mean(ends, axis=0)
        hub = builder.node("topological", np.einsum("tij,j->ti", R, centre) + t, piece, critical="saddle",
                           vertex=int(origin[unit.vertices[np.argmin(np.linalg.norm(points - centre, axis=1))]]))
        pairs = [(hub, j) for j in joints]
    elif len(joints) == 2:
        pairs = [tuple(joints)]
    else:
        if joints:
            tips = [int(np.argmax(np.linalg.norm(points - ends[0], axis=1)))]
        else:  # no joint: one edge along its longest axis
            axis = np.linalg.svd(points - points.mean(axis=0), full_matrices=False)[2][0]
            along = points @ axis
            tips = [int(np.argmin(along)), int(np.argmax(along))]
        ids = [builder.node("topological", builder.positions[:, unit.vertices[k]], piece, critical="minimum",
                            vertex=int(origin[unit.vertices[k]])) for k in tips]
        pairs = [(joints[0], ids[0])] if joints else [tuple(ids)]
    edge_ids = np.array([builder.edge(a, b) for a, b in pairs])
    a = np.array([builder.nodes[i].positions[0] for i, _ in pairs])
    b = np.array([builder.nodes[j].positions[0] for _, j in pairs])
    return edge_ids[np.argmin(_segment_distances(points, a, b), axis=1)]


def _segment_distances(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n, K) distance of points (n, 3) to the line segments a[k] b[k] ((K, 3) each)."""
    ab = b - a
    length2 = np.maximum((ab ** 2).sum(axis=1), 1e-300)
    s = np.clip(np.einsum("nkj,kj->nk", points[:, None] - a[None], ab) / length2, 0.0, 1.0)
    closest = a[None] + s[..., None] * ab[None]
    return np.linalg.norm(points[:, None] - closest, axis=2)


def join_pieces(plan: PiecePlan, result, min_bend: float = 5.0):
    """The extraction ``result`` (on the input's vertices) with the pieces of ``plan`` joined: one
    skeleton per character (see the module docstring, steps 5-6); the pieces report says what every
    piece became. A joint whose two sides turn less than ``min_bend`` degrees against each other is a
    topological node (it joins, it is no articulation). A surface in one piece gives ``result`` itself."""
    if plan.trivial:
        return result
    start = time.perf_counter()
    surface = plan.surface
    positions = surface.positions
    base = Skeleton() if plan.discard else result.skeleton
    segments = np.full(surface.n_vertices, -1, dtype=np.int64)
    if not plan.discard:
        segments = np.where(np.isin(surface.pieces.vertex_piece, plan.analysed),
                            np.asarray(result.segments)[surface.origin], -1)
    units = _units(plan, segments)
    joints = _spanning_joints(_candidates(plan, units, segments), len(units), units)
    builder = _Builder(base, positions)
    joint_ids = {}
    for k, joint in enumerate(joints):  # a loop over the joints
        if joint.link:  # a rigid attachment of two analysed pieces: an edge, below
            continue
        # one that turns less than min_bend is no articulation (kinskel.articulations' rule): it joins
        kind = "motion" if joint.bend >= min_bend else "topological"
        body = units[joint.units[1]] if units[joint.units[1]].analysed < 0 else units[joint.units[0]]
        joint_ids[k] = builder.node(kind, joint.positions, body.pieces[0], joint=joint)
        if kind == "motion" and joint.reach > 0:
            analysed = [units[u].pieces[0] for u in joint.units if units[u].analysed >= 0]
            _demote(builder, joint, analysed, len(base.nodes))
    for u, unit in enumerate(units):  # a loop over units
        mine = [joint_ids[k] for k, j in enumerate(joints) if u in j.units and unit.analysed < 0
                and unit.anchor is None]
        if unit.anchor is not None:
            segments[unit.vertices] = unit.anchor[1]
        elif unit.analysed < 0:
            segments[unit.vertices] = _body_skeleton(builder, unit, mine, surface.origin)
    for k, joint in enumerate(joints):  # a joint on an analysed piece: an edge to its segment's nearer end
        if joint.link:
            _link(builder, joint.anchors)
            continue
        for side, u in enumerate(joint.units):
            segment = joint.anchors[side] if units[u].anchor is None else units[u].anchor[1]
            if segment is None:
                continue
            ends = builder.edges[segment]
            gaps = [np.linalg.norm(builder.nodes[e].positions[0] - joint.positions[0]) for e in ends]
            builder.edge(ends[int(np.argmin(gaps))], joint_ids[k])
    _follow_analysed(plan, segments)
    joined = _joined_result(plan, result, builder.skeleton(), segments)
    return replace(joined, timings={**result.timings, "bodies": time.perf_counter() - start})


def _demote(builder: _Builder, joint: _Joint, pieces: list, n_base: int) -> None:
    """The analysed ``pieces``' own motion nodes (ids under ``n_base``) within ``joint.reach`` of a joint
    between them (at rest) become topological: the joint, fitted to both sides, is that articulation."""
    for i in range(n_base):  # a loop over the analysed pieces' nodes
        node = builder.nodes[i]
        if (node.kind == "motion" and node.piece in pieces
                and np.linalg.norm(node.positions[0] - joint.positions[0]) <= joint.reach):
            builder.nodes[i] = replace(node, kind="topological", joint_positions=None)


def _link(builder: _Builder, segments: tuple) -> None:
    """An edge between the nearest ends (at rest) of two segments (edge ids) that move as one."""
    ends = [np.array(builder.edges[k]) for k in segments]
    rest = [np.array([builder.nodes[e].positions[0] for e in end]) for end in ends]
    gaps = np.linalg.norm(rest[0][:, None] - rest[1][None], axis=2)
    i, j = np.unravel_index(np.argmin(gaps), gaps.shape)
    builder.edge(ends[0][i], ends[1][j])


def _follow_analysed(plan: PiecePlan, segments: np.ndarray) -> None:
    """A follower of an analysed piece takes the segment of that piece's nearest vertex at rest."""
    rest = plan.surface.rest
    for p in np.flatnonzero(plan.role == "follows"):  # a loop over the few followers
        host = plan.follows[p]
        if plan.role[host] != "analysed" or plan.discard:
            continue
        _, nearest = _kdtree(rest[plan.members[host]]).query(rest[plan.members[p]])
        segments[plan.members[p]] = segments[plan.members[host][nearest]]


def _joined_result(plan: PiecePlan, result, skeleton: Skeleton, segments: np.ndarray):
    """``result`` with the joined skeleton, its segments on the input's vertices (the analysed pieces'
    as they were) and the pieces report."""
    surface = plan.surface
    on_input = surface.to_input(segments, -1)
    report = result.pieces
    if not plan.discard:
        analysed = np.isin(report.vertex_piece, plan.analysed)
        on_input = np.where(analysed, result.segments, on_input)
    report = replace(report, kept=plan.role != "left out", role=plan.role.astype(str),
                     skeleton=_skeleton_of_piece(plan, skeleton, segments))
    notes = list(result.warnings)
    if skeleton.motion_nodes:  # rigid pieces that turn against each other do move, at their joints
        notes = [_RIGID_BODIES if note.startswith(_NO_BENDING) else note for note in notes]
    return replace(result, skeleton=skeleton, segments=on_input, pieces=report, warnings=notes)


def _skeleton_of_piece(plan: PiecePlan, skeleton: Skeleton, segments: np.ndarray) -> np.ndarray:
    """(P,) the connected skeleton (numbered from 0) that holds every piece's vertices (-1: none)."""
    n = len(skeleton.nodes)
    edges = np.asarray(skeleton.edges).reshape(-1, 2)
    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    out = np.full(len(plan.role), -1)
    for p, members in enumerate(plan.members):  # a loop over pieces
        seg = segments[members]
        seg = seg[seg >= 0]
        if len(seg) and len(edges):
            out[p] = label[edges[int(np.bincount(seg).argmax()), 0]]
    return out
