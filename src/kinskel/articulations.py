"""Articulations found from the motion itself: at junctions, inside segments, one node per joint.

The paper's motion boundaries are peaks of the contours' mean L_d along the arcs of the Reeb graph
(:mod:`kinskel.boundaries`). That misses what users expect of a rig: an articulation where a limb meets
the body (a shoulder, a hip, the root of a neck or a tail) sits in or next to the saddle of f where the
arcs meet, whose contours encircle several parts at once, so the profile has no peak to find; a joint
that bends little has a peak below the prominence set by the joints that bend a lot; and a wide blend
peaks twice, once each side, doubling its node. This module answers the question by what an
articulation *is*: **two parts that each move rigidly, but not together**.

1. **Junctions** (:func:`junction_boundaries`). At every topological node where two or more skeleton
   edges meet, each edge gives a *collar*: the most rigid vertices (L_d near the part's floor,
   :func:`kinskel.joints.rigid_part`) of its own segment, outside every bending zone (or, for a segment
   too small to fit, of its side near the node). Two collars move together when the rotation between
   them varies by less than ``min_angle`` over the animation. The groups that move together are cut
   apart where the fewest cuts do it (a foot whose two lobes move together is cut once, on the leg),
   the heaviest group keeping the junction; each cut is the contour of highest L_d within reach.
2. **Splits** (:func:`split_boundaries`). A segment that holds two rigid parts (a hip whose contours
   encircle the pelvis, a joint whose bend the profile's prominence missed) is cut at the contour, at a
   local maximum of L_d, whose two rigid fits explain it best: the Kabsch fits of every cut at once
   from prefix sums over the points in order of f, O(n + C T) per segment. A run of segments joined at
   topological nodes of degree 2 (where two fronts of f meet) is also tested as one part: the limb goes
   on through such a node, and a joint next to it has no segment that holds both its parts.
3. **Verification** (:func:`articulations`). Every motion node must separate two parts whose rotation
   varies by at least ``min_angle`` (the angle by which ``kinskel evaluate`` defines an articulation)
   and by :data:`NOISE_Z` standard errors of the fits, measured near the node or, failing that, on its
   whole sides (:func:`_sides_turn`: a thin part has few rigid vertices near a joint); others are
   dropped.
4. **One node per joint** (:func:`doubled_pairs`). Two motion nodes that bound the same rigid part with
   joint centres closer than a contour radius are merged; so are two nodes of one limb closer than a
   contour's diameter when the part between them has no rigid vertex (a wide blend read twice); but
   not two whose fitted motions need a pivot each (:func:`_two_pivots`: two limbs' roots on one body,
   closer than the contour that encircles it next to the junction).

A node added by 1 or 2 takes its joint centre from the two parts its test separated
(:func:`kinskel.joints.joint_centre`): where the contours of f do not follow the articulation (a hip),
the segments on either side of its contour are not those parts.

Cost: a few batched Kabsch fits per node and per segment (O(n T) in all), twice over; the skeleton is
embedded and its joints fitted once per round. What a round leaves alone is not done again
(:class:`_Shared`): a point set is fitted once, a contour's barycenters are computed once, a side is
searched for a hidden part once. On the Horse (8k vertices, 49 frames) the SVDs of the 3 x 3 Kabsch
matrices are then the largest single cost.
"""

from __future__ import annotations

from functools import partial

import numpy as np

import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from .geometry import _unique_inverse, components, kabsch_trace, row_norms, sorted_quantiles, sorted_unique
from .joints import (Chords, LimbAnchors, RigidFits, _point_residuals, _Points, _rigid_pieces, _runs,
                     centre_disagreement, joint_centre, least_disagreement, on_edges, refine_joints,
                     RIGID_FACTOR, median, rigid_part, rotation_range, sampled_frames, weighted_quantile,
                     zone_vertices)
from .reeb import ReebGraph
from .skeleton import Embedder
from .surface import Surface

__all__ = ["junction_boundaries", "doubled_pairs"]



def _sides(edges: np.ndarray, motion: np.ndarray, node: int, piece=None) -> list[tuple[int, np.ndarray]]:
    """For each skeleton edge at ``node``: the edges on its side that move with it until the next motion
    nodes (through topological nodes other than ``node``). At a motion node, ``piece`` may give
    :func:`kinskel.joints._rigid_pieces` (the edges at it are left out with it anyway)."""
    n_nodes = len(motion)
    if piece is None or not motion[node]:
        keep = ~motion[edges[:, 0]] & ~motion[edges[:, 1]] & (edges != node).all(axis=1)
        _, piece = components(edges[keep], n_nodes)
    sides = []
    for edge in np.flatnonzero((edges == node).any(axis=1)):
        other = int(edges[edge, 0] if edges[edge, 1] == node else edges[edge, 1])
        if other == node:
            continue  # a loop on the node itself has no side of its own
        if motion[other]:
            sides.append((int(edge), np.array([edge])))
            continue
        ends_ok = ~motion[edges] & (edges != node)
        touch = (ends_ok & (piece[edges] == piece[other])).any(axis=1)
        touch[edge] = True
        sides.append((int(edge), np.flatnonzero(touch)))
    return sides


def junction_boundaries(reeb: ReebGraph, boundaries: np.ndarray, surface: Surface, f: np.ndarray,
                        contour_deviation: np.ndarray, deviation: np.ndarray, embedded=None,
                        margin: float = 1.0, band: float = 2.0, min_angle: float = 5.0,
                        min_points: int = 12, shared=None) -> dict:
    """Motion boundaries at the junctions of the Reeb graph where the meeting parts move apart.

    Parameters
    ----------
    reeb : ReebGraph
    boundaries : (B,) int, the contours already found to be motion boundaries
    surface : Surface, the working surface (its positions in every frame)
    f : (n,) float
    contour_deviation : (C,) float, mean L_d of every contour of ``reeb``
    deviation : (n,) float, L_d of every vertex
    embedded : (Skeleton, segments), optional, :func:`kinskel.skeleton.embed` of ``boundaries``
    margin, band : float
        A collar lies between ``margin`` and ``margin + band`` contour radii of the junction.
    min_angle : float
        Degrees: collars whose relative rotation varies by less move together.
    min_points : int
        Fewest vertices a collar needs for its fit.
    shared : _Shared, optional
        What earlier calls on the same surface computed (:class:`_Shared`; by default computed now).

    Returns
    -------
    dict: contour index of each new boundary (none of them in ``boundaries``) -> the rigid motions
    ``(R1, t1, R2, t2)`` of the two parts it separates
    """
    positions = np.asarray(surface.positions)
    boundaries = np.asarray(boundaries, dtype=np.int64)
    if positions.shape[0] < 2 or len(reeb.arcs) == 0:
        return {}
    context, skeleton = _context(reeb, boundaries, surface, f, contour_deviation, deviation, embedded,
                                 margin, band, min_angle, min_points, shared)
    edges, motion = context.edges, context.motion
    context.centres = np.array([node.positions[0] for node in skeleton.nodes])
    degree = np.bincount(edges.ravel(), minlength=len(motion))
    junctions = [int(node) for node in np.flatnonzero(~motion & (degree >= 2))]
    collars = {node: _collar_points(context, node) for node in junctions}
    # every junction's collars fitted at once (one batch of rotations), then tested one by one
    context.fits.prefetch([index for _, points in collars.values() for index, _ in points.values()])
    found = []
    for node in junctions:  # a loop over the few junctions
        found.extend(_junction(context, node, *collars[node]))
    return {c: m for c, m in found if c not in set(boundaries.tolist())}


def _context(reeb, boundaries, surface, f, contour_deviation, deviation, embedded, margin, band,
             min_angle, min_points, shared=None):
    """The record the tests read, and the skeleton of ``boundaries`` (``embedded`` or embedded now),
    with what ``shared`` (:class:`_Shared`, new if None) holds."""
    positions = np.asarray(surface.positions)
    shared = _Shared(reeb, surface, f) if shared is None else shared
    skeleton, segments = embedded if embedded is not None else shared.embed(boundaries)
    edges = np.asarray(skeleton.edges)
    motion = np.array([node.kind == "motion" for node in skeleton.nodes], dtype=bool).reshape(-1)
    per_arc = np.bincount(reeb.contour_arc[boundaries], minlength=len(reeb.arcs)) + 1
    edge_arc = np.repeat(np.arange(len(reeb.arcs)), per_arc)
    radius = shared.radius
    ctx = _Context(reeb, boundaries, positions, positions[0].astype(np.float64), f, segments, edges,
                   motion, edge_arc, radius, contour_deviation, margin, band, min_angle, min_points, None)
    ctx.node_f = np.array([node.f for node in skeleton.nodes])
    ctx.deviation = deviation
    ctx.fits, ctx.shared, ctx.weights = shared.fits, shared, shared.weights
    ctx.bending = _bending_zones(ctx, skeleton)
    return ctx, skeleton


def _members(ctx, edges: np.ndarray) -> np.ndarray:
    """(n,) bool: the vertices of the segments of the skeleton edges ``edges``."""
    return on_edges(ctx.segments, edges, len(ctx.edges))


class _Shared:
    """What the rounds of :func:`articulations` compute once, for one surface, f and set of parameters:
    the skeleton's embedding (:class:`kinskel.skeleton.Embedder`), the rigid fits of point sets
    (:class:`kinskel.joints.RigidFits`), the contours' radii in frame 0, the hidden-part search of
    every side searched (``searched``) and the split test of every segment tested (``splits``), the
    radius of every skeleton edge measured, the barycenters of contours in frame 0 and the lengths of
    the mesh's edges in frame 0."""

    def __init__(self, reeb: ReebGraph, surface: Surface, f: np.ndarray, vertex_piece=None, weights=None):
        positions = np.asarray(surface.positions)
        self.embed = Embedder(reeb, surface, f, vertex_piece)
        self.weights = weights
        self.fits = RigidFits(positions, self.embed.by_point, weights)  # one point-major copy for both
        self.radius = reeb.contours.lengths(positions[:1])[0] / (2 * np.pi)
        self.searched: dict = {}
        self.splits: dict = {}  # a segment's split test (:func:`split_boundaries`), by its points and ends
        self.edge_radius: dict = {}   # (arc, f of its two nodes) -> :func:`_edge_radius`
        self.reach: dict = {}  # a junction test's contour -> (the junction (3,), the hub's reach)
        self.rest_centres: dict = {}  # contour -> its barycenter in frame 0 (3,)
        self.noise_floors: dict = {}  # :func:`_noise_floor` of the L_d the tests read
        self.mesh_edges = np.asarray(surface.edges)
        self.edges_by_end = None  # :func:`edges_by_first_end` of them, when first needed
        rest = positions[0].astype(np.float64)
        self.edge_length = row_norms(rest[self.mesh_edges[:, 0]] - rest[self.mesh_edges[:, 1]])
        self._faces = surface.faces
        self._chords = None

    @property
    def chords(self) -> Chords:
        """The surface's :class:`kinskel.joints.Chords` in frame 0 (built when first asked for)."""
        if self._chords is None:
            self._chords = Chords(self.fits.rest, self._faces)
        return self._chords


class _Context:
    """What every junction's test reads (a plain record)."""

    def __init__(self, reeb, boundaries, positions, rest, f, segments, edges, motion, edge_arc, radius,
                 contour_deviation, margin, band, min_angle, min_points, centres):
        self.reeb, self.boundaries, self.positions, self.rest, self.f = reeb, boundaries, positions, rest, f
        self.segments, self.edges, self.motion, self.edge_arc = segments, edges, motion, edge_arc
        self.radius, self.contour_deviation = radius, contour_deviation
        self.margin, self.band, self.min_angle, self.min_points = margin, band, min_angle, min_points
        self.centres = centres
        self.node_f = None
        self.noise_variance = 0.0
        self.bending = None
        self.deviation = None
        self.fits = None
        self.shared = None
        self.weights = None


def _bending_zones(ctx: _Context, skeleton) -> np.ndarray:
    """(n,) bool: vertices within ``margin`` contour radii (in f) of a motion node, on its two segments."""
    zones = {node.id: (node.f, ctx.margin * ctx.radius[ctx.boundaries[k]])
             for k, node in enumerate(skeleton.motion_nodes)}
    return zone_vertices(ctx.edges, ctx.segments, ctx.f, zones)


def _edge_radius(ctx: _Context, edge: int) -> float:
    """Median radius of the contours along skeleton edge ``edge`` (its arc, between its two nodes): the
    thickness of the part it runs through. The contours next to a saddle encircle several parts at
    once; the median is that of the part itself."""
    arc = int(ctx.edge_arc[edge])
    lo, hi = sorted(float(ctx.node_f[k]) for k in ctx.edges[edge])
    key = (arc, lo, hi)  # the same edge in every skeleton the rounds try: measured once
    if key not in ctx.shared.edge_radius:
        ids = ctx.reeb.arc_contours(arc)
        ids = ids[(ctx.reeb.contour_f[ids] >= lo) & (ctx.reeb.contour_f[ids] <= hi)]
        ctx.shared.edge_radius[key] = median(ctx.radius[ids]) if len(ids) else 0.0
    return ctx.shared.edge_radius[key]


def _collar_points(ctx: _Context, node: int):
    """The sides of a topological node (edge -> the edges on its side, :func:`_sides`) and the collar of
    each edge that has one: edge -> (its points (k,) int, the edge's radius)."""
    points = {}
    centre = ctx.centres[node]
    distance = None  # from the node, over the whole mesh: only for a segment too small to fit
    sides = dict(_sides(ctx.edges, ctx.motion, node))
    for edge, side in sides.items():
        rho = _edge_radius(ctx, edge)
        if not rho > 0:
            continue
        # the edge's own segment, outside every bending zone; a segment too small for a fit (two nodes
        # close together) is continued by its side, near the junction
        use = (ctx.segments == edge) & ~ctx.bending
        if use.sum() < ctx.min_points:
            distance = row_norms(ctx.rest - centre) if distance is None else distance  # norm's values
            use = _members(ctx, side) & ~ctx.bending & \
                (distance <= (ctx.margin + ctx.band) * rho)
        if use.sum() < ctx.min_points:
            continue
        # its most rigid vertices (L_d near the side's floor): a wide blend is left out
        points[edge] = (rigid_part(np.flatnonzero(use), ctx.deviation, ctx.min_points, ctx.weights), rho)
    return sides, points


def _junction(ctx: _Context, node: int, sides: dict, points: dict) -> list:
    """New boundary contours at one topological node (see :func:`junction_boundaries`), from its sides
    and collars (:func:`_collar_points`)."""
    collars = {}
    for edge, (index, rho) in points.items():
        R, t = ctx.fits.motions(index)
        collars[edge] = (R, rho, t, len(index))
    if len(collars) < 2:
        return []
    keys = list(collars)
    label = {e: i for i, e in enumerate(keys)}
    pairs = [(label[a], label[b]) for i, a in enumerate(keys) for b in keys[i + 1:]
             if rotation_range(collars[a][0], collars[b][0]) < ctx.min_angle]
    n_groups, group = components(np.array(pairs, dtype=np.int64).reshape(-1, 2), len(keys))
    if n_groups < 2:
        return []
    side_size = {edge: int(_members(ctx, side).sum()) if ctx.weights is None else
                 float(ctx.weights[_members(ctx, side)].sum()) for edge, side in sides.items()}
    # every edge at the node belongs to the group of its collar; an edge with no collar (too short to
    # tell) stays with the hub
    members = [[e for e in keys if group[label[e]] == g] for g in range(n_groups)]
    weight = [sum(side_size[e] for e in m) for m in members]
    # The hub keeps the junction's own surface; every other group is cut off at its arcs. The hub is
    # the group that needs the fewest cuts (a foot whose two lobes move together is cut once, on the
    # leg), and of those the heaviest (a limb is cut off the body, not the body off the limb).
    cuts = [sum(len(m) for k, m in enumerate(members) if k != g) for g in range(n_groups)]
    hub = min(range(n_groups), key=lambda g: (cuts[g], -weight[g]))
    new = []
    anchor = max(members[hub], key=lambda e: collars[e][3])  # the hub's best-sampled collar
    for g in range(n_groups):
        if g == hub:
            continue
        for edge in members[g]:
            contour = _bending_contour(ctx, node, edge, collars[edge][1])
            if contour is not None:
                # the joint lies where the collars meet, within the hub's reach of the junction: a
                # limb's root inside the body's blend is far from the limb's contour (:func:`_part_fits`)
                ctx.shared.reach.setdefault(contour, (ctx.centres[node],
                                                      (ctx.margin + ctx.band) * collars[anchor][1]))
                new.append((contour, (collars[anchor][0], collars[anchor][2], collars[edge][0],
                                      collars[edge][2])))
    return new


def _bending_contour(ctx: _Context, node: int, edge: int, rho: float):
    """The contour of highest mean L_d on ``edge``'s arc between ``node`` and its first motion boundary,
    within ``margin + band`` contour radii ``rho`` (in f) of the node."""
    reeb = ctx.reeb
    f_node = reeb.node_f[node]
    arc = int(ctx.edge_arc[edge])
    ids = reeb.arc_contours(arc)
    distance = np.abs(reeb.contour_f[ids] - f_node)
    near = distance <= (ctx.margin + ctx.band) * rho
    on_arc = ctx.boundaries[reeb.contour_arc[ctx.boundaries] == arc]
    if len(on_arc):
        near &= distance < np.abs(reeb.contour_f[on_arc] - f_node).min() - ctx.margin * rho
    if not near.any():
        return None
    return int(ids[near][np.argmax(ctx.contour_deviation[ids[near]])])


def doubled_pairs(skeleton, radius: np.ndarray, boundaries: np.ndarray, ctx=None,
                  motion_of=None) -> list[tuple[int, int]]:
    """Pairs (i, j) of indices into ``boundaries`` whose motion nodes are one articulation for the data.

    Any two motion nodes whose joint centres (fitted, else the barycenters) lie within
    :data:`_SAME_PIVOT` of the smaller of their contour radii; and two that bound the same rigid part
    (joined by skeleton edges through topological nodes only), whose centres lie closer than that
    radius: the part between them is shorter than it is wide, which no rigid motion of its own can
    be told from the bending zone of one joint. This is why merging them is safe: two real joints closer
    than that are one joint for the data (the bending zone of a wide blend peaks twice, once each side).

    With ``ctx`` (the tests' record, :func:`_context`), also the pairs whose centres lie closer than a
    contour's diameter when the part between them is nowhere rigid (:func:`_one_bend`): a wide blend's two
    peaks can lie that far apart, and a short bone between two real joints can be as short.

    With ``motion_of`` (node, contour -> the rigid motions ``(R1, t1, R2, t2)`` of its joint fit's two
    parts, or None), the last two rules spare a pair whose motions need two pivots
    (:func:`_two_pivots`): next to a junction a contour encircles the body, and two limbs' roots lie
    closer than its radius.
    """
    motion_nodes = skeleton.motion_nodes
    if len(motion_nodes) < 2:
        return []
    edges = np.asarray(skeleton.edges)
    motion = np.array([node.kind == "motion" for node in skeleton.nodes])
    topo_edges = edges[~motion[edges[:, 0]] & ~motion[edges[:, 1]]]
    n_nodes = len(motion)
    _, piece = components(topo_edges, n_nodes)
    index = {node.id: k for k, node in enumerate(motion_nodes)}
    centre = np.array([(node.joint_positions if node.joint_positions is not None else node.positions)[0]
                       for node in motion_nodes])
    rho = radius[boundaries]
    pairs = set()
    # motion nodes that bound the same rigid part: each touches a piece of topological nodes, or each other
    touching = {}
    for a, b in edges:
        for m, other in ((a, b), (b, a)):
            if motion[m]:
                touching.setdefault(index[m], set()).add(("node", int(other)) if motion[other] else
                                                         ("piece", int(piece[other])))
    # every pair's distance at once, each as np.linalg.norm gives it (a (1, 3) by (3, 1) product)
    step = centre[:, None, :] - centre[None, :, :]
    gaps = np.sqrt(np.matmul(step[..., None, :], step[..., :, None]))[..., 0, 0].tolist()
    for i in touching:
        for j in touching:
            if j <= i:
                continue
            share = bool(touching[i] & touching[j]) or ("node", motion_nodes[j].id) in touching[i]
            gap = gaps[i][j]
            width = min(rho[i], rho[j])
            one_bend = share and ctx is not None and gap < 2.0 * width and \
                _one_bend(ctx, motion_nodes[i], motion_nodes[j], centre[i], centre[j], rho[i], rho[j])
            if gap < _SAME_PIVOT * width:
                pairs.add((i, j))
            elif ((share and gap < width) or one_bend) and not (
                    motion_of is not None and _two_pivots(motion_of, motion_nodes, boundaries, centre, i, j)):
                pairs.add((i, j))
    return sorted(pairs)


def _two_pivots(motion_of, nodes, boundaries, centre: np.ndarray, i: int, j: int) -> bool:
    """Whether motion nodes ``i`` and ``j`` turn about two pivots: each node's joint centre carries its
    own two parts to one place (residual r, :func:`kinskel.joints.centre_disagreement`), and the other
    node's centre leaves at least :data:`_TWO_PIVOTS` times r. One joint read twice (a wide blend's two
    peaks, a spurious node beside a joint) gives two fits of the same two bodies, or a fit whose own
    centre explains its parts no better than the other's: either way one pivot serves both.
    ``motion_of`` (node, contour) gives a node's fitted motions or None; a node without them (or whose
    motions do not give its residual back: they are another build's) says nothing, and the pair merges."""
    for k, other in ((i, j), (j, i)):
        node = nodes[k]
        motion = motion_of(node, int(boundaries[k]))
        if motion is None or node.fit_residual is None or node.joint_positions is None:
            return False
        own = centre_disagreement(*motion, centre[k])
        if abs(own - node.fit_residual) > 1e-6 * max(own, node.fit_residual) + 1e-12 * np.abs(centre[k]).max():
            return False
        # beyond round-off: an exact fit leaves r = 0, and 0 = 40 * 0 says nothing (one hinge's axis)
        scale = max(np.abs(centre).max(), np.abs(motion[1]).max(), np.abs(motion[3]).max())
        if centre_disagreement(*motion, centre[other]) <= _TWO_PIVOTS * own + 1e-9 * scale:
            return False
    return True


_TWO_PIVOTS = 40.0
"""How many times its own residual the other node's centre must leave on a node's two parts, for two
nodes that bound one rigid part to be two joints (:func:`_two_pivots`). Of the merges that share a
part on tuning seeds 0-79, 100-199, 200-299 and 500-599 (noise-free, 10 that took two distinct joints),
the pair's smaller ratio was 49-2300 for five (seeds 2, 43, 266, 292, 560), 39 for one (seed 266's
limb4_0, still merged), 0.6-3.3 for three (seed 21, whose limbs turn alike) and one node had no fit;
a one-bend merge of two limb joints (266) gave 1.8e11. Of the right ones, 0-13, and 36-38 where one
node's centre lies 7-17% of the height from every joint (a misplaced node whose motion does need a
pivot of its own; right merges seen on those seeds' pairs). The window is narrow: 25 kept such nodes
(seeds 150 and 294: 3 joints lost, 4 extra nodes), 64 merged seed 292's limb3_0 again. Under noise the
residuals hold the noise and the ratios fall to 3-17 for right and wrong merges alike: the rule then
leaves every merge to the rules above (the noisy figures did not move)."""


_SAME_PIVOT = 0.5
"""Two motion nodes whose joint centres lie within this fraction of the smaller contour radius are one
articulation wherever they sit (two nodes that turn the same limb against the body, one on the limb's
arc and one at the junction): distinct joints are a bone apart, and no bone is shorter than half its
width. Measured on the random family's tuning seeds 0-39: one doubled pair (0.47% apart) gone, mean 3D
error 0.544 -> 0.545% noise-free, 0.805 -> 0.791% with noise."""


def _one_bend(ctx, node_i, node_j, centre_i, centre_j, rho_i: float, rho_j: float) -> bool:
    """Whether the part between two neighbouring motion nodes of one limb (no other part leaves it) is
    nowhere rigid where the parts beyond them are: its L_d floor (10th percentile) above
    :data:`kinskel.joints.RIGID_FACTOR` times theirs (each within ``margin + band`` radii of its node).
    Then it is one joint's bending zone, read twice (a wide blend), not a bone: a bone between two real
    joints has rigid vertices, at the floor of its neighbours'. Under noise every floor is the noise's, and no pair passes."""
    piece = _rigid_pieces(ctx.edges, ctx.motion)
    floors, middle = [], None
    for node, other, c, rho in ((node_i, node_j, centre_i, rho_i), (node_j, node_i, centre_j, rho_j)):
        sides = [side for _, side in _sides(ctx.edges, ctx.motion, node.id, piece)]
        toward = [(ctx.edges[side] == other.id).any() for side in sides]
        if len(sides) != 2 or sum(toward) != 1:
            return False
        middle = sides[toward.index(True)] if middle is None else middle
        away = np.flatnonzero(_members(ctx, sides[toward.index(False)]))
        # the distances of the side's own vertices only (row_norms: np.linalg.norm's values)
        away = away[row_norms(ctx.rest[away] - c) <= (ctx.margin + ctx.band) * rho]
        if len(away) < ctx.min_points:
            return False
        floors.append(weighted_quantile(ctx.deviation[away], 0.1,
                                        None if ctx.weights is None else ctx.weights[away]))
    ends = sorted_unique(ctx.edges[middle])
    degree = np.bincount(ctx.edges.ravel(), minlength=len(ctx.motion))[ends]
    others = set(ends[ctx.motion[ends]].tolist()) != {node_i.id, node_j.id}
    if others or (degree[~ctx.motion[ends]] != 2).any():
        return False  # not a stretch of one limb between the two: a body that other parts leave
    between = _members(ctx, middle)
    if between.sum() < ctx.min_points:
        return False
    floor = weighted_quantile(ctx.deviation[between], 0.1,
                              None if ctx.weights is None else ctx.weights[between])
    return floor > RIGID_FACTOR * max(floors)


def split_boundaries(reeb: ReebGraph, boundaries: np.ndarray, surface: Surface, f: np.ndarray,
                     deviation: np.ndarray, contour_deviation: np.ndarray, embedded=None,
                     min_angle: float = 5.0, noise_z: float | None = None, min_points: int = 12,
                     shared=None) -> dict:
    """Motion boundaries inside segments that hold two rigid parts.

    The segment of every skeleton edge should move rigidly. Its vertices outside the bending zones, in
    order of f, are cut at each contour level of its arc that is a local maximum of L_d and leaves
    both parts at least :data:`_MIN_PART` radii long; the two parts' Kabsch fits are evaluated for every
    cut at once from prefix sums (:func:`_kabsch_prefix`). The best cut is kept when it explains most of
    the segment's departure from one rigid motion beyond the noise (:data:`_EXPLAINED`) and its parts
    turn against each other by more than ``min_angle`` and ``noise_z`` (default :data:`NOISE_Z`) times
    the fits' rotation noise: the segment holds an articulation the L_d profile missed (a hip whose
    contours encircle the pelvis, a joint that bends little). Every run of segments joined at
    topological nodes of degree 2 is cut the same way as one part (:func:`_chain_splits`). ``shared``:
    as for :func:`junction_boundaries`.

    Returns
    -------
    dict: contour index of each new boundary -> the rigid motions ``(R1, t1, R2, t2)`` of its two parts
    """
    positions = np.asarray(surface.positions)
    boundaries = np.asarray(boundaries, dtype=np.int64)
    if positions.shape[0] < 2 or len(reeb.arcs) == 0:
        return {}
    noise_z = NOISE_Z if noise_z is None else noise_z
    ctx, skeleton = _context(reeb, boundaries, surface, f, contour_deviation, deviation, embedded,
                             1.0, 2.0, min_angle, min_points, shared)
    edges, segments = ctx.edges, ctx.segments
    ctx.noise_variance = _noise_variance(deviation, positions.shape[0], ctx)
    bending = ctx.bending
    order = np.argsort(segments, kind="stable")
    starts = np.searchsorted(segments[order], np.arange(len(edges) + 1))
    found = []
    for edge in range(len(edges)):  # a loop over the skeleton's few edges
        members = order[starts[edge]:starts[edge + 1]]
        members = members[~bending[members]]
        # a segment whose points and ends a round left alone is cut as it was (the rest of the test's
        # record is the same for every round of one articulations call)
        lo, hi = sorted(float(ctx.node_f[k]) for k in edges[edge])
        key = (members.tobytes(), int(ctx.edge_arc[edge]), lo, hi, noise_z, min_angle, min_points,
               ctx.noise_variance)
        if key not in ctx.shared.splits:
            ctx.shared.splits[key] = _split_segment(ctx, edge, members, noise_z)
        split = ctx.shared.splits[key]
        if split is not None and split[0] is not None:
            found.append(split)
    found.extend(_chain_splits(ctx, order, starts, noise_z))
    return {c: m for c, m in found if c not in set(boundaries.tolist())}


def hidden_boundaries(reeb: ReebGraph, boundaries: np.ndarray, surface: Surface, f: np.ndarray,
                      deviation: np.ndarray, contour_deviation: np.ndarray, embedded,
                      min_angle: float = 5.0, noise_z: float | None = None,
                      min_points: int = 12, shared=None) -> tuple[dict, dict]:
    """Articulations that no contour of f separates: a rigid part hidden in the side of a motion node.

    Where a limb leaves the body at a shallow angle, the contours of f near the junction encircle the
    body and the limb's first bone together (a hip whose thigh runs along the pelvis, a shoulder), so
    neither the junction test nor the split test (both cut at contours) can separate them, and the node
    at the limb's next joint is fitted to a side that is not rigid. Each side of every motion node is
    therefore cut by its geodesic distance from the node instead of by f (:func:`_hidden_part`): the
    cut whose two rigid fits best explain a window as deep again beyond it, the window's points then
    assigned to the motion that carries them better. The part is kept when it is longer than
    :data:`_MIN_PART` of its own widths (from the node's centre, or between its two pivots:
    :func:`_between_pivots`), the fits explain its window (:data:`_HIDDEN_EXPLAINED`) and it
    turns against the rest by ``min_angle`` and ``noise_z`` standard errors. Its node takes the contour
    of the side nearest its joint centre (the contours do not follow it; the joint centre is what
    places it) and the node whose side it was is fitted again without it.

    ``shared`` is as for :func:`junction_boundaries`: it holds the search of every side searched
    before (a side and node that a round left alone give the same answer).

    Returns
    -------
    new : dict, contour index of each new boundary (on the side's edge, the one whose barycenter is
        nearest the new joint centre) -> rigid motions ``(R1, t1, R2, t2)`` of the parts it separates
    changed : dict, contour of an existing motion node -> the motions of its parts once the hidden part
        is taken out of its side
    """
    positions = np.asarray(surface.positions)
    boundaries = np.asarray(boundaries, dtype=np.int64)
    if positions.shape[0] < 2 or len(boundaries) == 0:
        return {}, {}
    noise_z = NOISE_Z if noise_z is None else noise_z
    ctx, skeleton = _context(reeb, boundaries, surface, f, contour_deviation, deviation, embedded,
                             1.0, 2.0, min_angle, min_points, shared)
    ctx.noise_variance = _noise_variance(deviation, positions.shape[0], ctx)
    searched = ctx.shared.searched
    new, changed = {}, {}
    taken = set(boundaries.tolist())
    searches = _hidden_searches(ctx, skeleton, boundaries, noise_z)
    # the nodes' first sides searched at once, their fits in common batches (a side's answer is its
    # own whatever the others), then the second sides of those whose first found nothing; the loop
    # below searches any other side it reaches (a first side's part whose cut it cannot place)
    for first in (True, False):
        pending = {}
        for _, _, _, per_side in searches:  # a loop over the few motion nodes
            key, args = per_side[0 if first else 1]
            if key not in searched and key not in pending and \
                    (first or _hidden_found(searched, *per_side[0]) is None):
                pending[key] = _hidden_part(ctx, *args[:3], surface.edges, noise_z)
        searched.update(_fitted_together(ctx.fits, pending))
    for node, contour, sides, per_side in searches:  # a loop over the few motion nodes
        centre = (node.joint_positions if node.joint_positions is not None else node.positions)[0]
        for s, (key, args) in enumerate(per_side):
            if key not in searched:
                searched.update(_fitted_together(ctx.fits, {key: _hidden_part(ctx, *args[:3], surface.edges,
                                                                              noise_z)}))
            found = _hidden_found(searched, key, args)
            other = None
            if found is None and searched[key] is not None:
                found, other = _between_pivots(ctx, searched[key], sides[1 - s][1], centre, contour, *args[1:3])
            if found is None:
                continue
            joint, (RT, tT, RH, tH) = found
            if other is None:
                other = _side_fit(ctx, sides[1 - s][1], centre, ctx.radius[contour])
            cut = _nearest_contour(ctx, sides[s][1], joint, taken)
            if cut is None or other is None:
                continue
            new[cut] = (RT, tT, RH, tH)
            changed[contour] = (RH, tH) + other
            taken.add(cut)
            break  # one hidden part per node and round
    return new, changed


def _hidden_found(searched: dict, key, args):
    """The answer of :func:`_hidden_part` for the side of ``key`` (in ``searched``) and ``args``
    (members, barycenter, width, the node's centre): None where its joint is nearer the node's centre
    than :data:`_MIN_PART` widths (the part is shorter than it is wide: a bending zone, not a bone)."""
    found = searched[key]
    if found is None or np.linalg.norm(found[0] - args[3]) < _MIN_PART * args[2]:
        return None
    return found


def _between_pivots(ctx: _Context, found, other_side: np.ndarray, centre: np.ndarray, contour: int,
                    barycenter: np.ndarray, width: float):
    """``(found, other)``: a hidden part that :func:`_hidden_found` finds too short, measured from its
    node's centre, kept (``found``, else None) when it is :data:`_MIN_PART` widths ``width`` long between
    its own two pivots: its joint with the rest of its side, and the node's pivot refitted between the part
    and the node's other side ``other_side`` (its motion ``other``, :func:`_side_fit`, None where too few
    vertices are left). The node's own centre is fitted to a side that holds the part: where the part is a
    bone, a node placed in the middle of it (a limb's root inside the body, whose first contours lie past
    the joint, and the limb's next joint each read half) is as near the part's joint as a bending zone would
    be; once the part is out the node turns about its own joint, a bone's length away (tuning seed 787:
    limb2_0 found 1.1% of the height off, 7.4% from the node, which then fitted limb2_1). The part must
    also be as long from the node's contour ``barycenter``, where the search measured it from: a part
    that ends within a bending zone's length of the contour is that zone, wherever a refit puts the
    pivot (the Cat's nearly rigid head took three nodes without this; crane's fig.-left elbow, 2.4 widths
    from its node's contour and 1.7 from its centre, is kept)."""
    joint, (_, _, RH, tH) = found
    if np.linalg.norm(joint - centre) < _SAME_PIVOT * width or \
            np.linalg.norm(joint - barycenter) < _MIN_PART * width:
        # the part's joint is the node's own (one articulation, as :func:`doubled_pairs` says): the part
        # is the node's bending zone, and a pivot refitted to it is none (tuning seed 8 at 6000 faces:
        # limb0_0's node, 0.4 widths from the part's joint, refitted 14% away)
        return None, None
    other = _side_fit(ctx, other_side, centre, ctx.radius[contour])
    if other is None:
        return None, None
    pivot = joint_centre(RH, tH, *other, centre, with_positions=False)[0]
    return (found if np.linalg.norm(pivot - joint) >= _MIN_PART * width else None), other


def _hidden_searches(ctx: _Context, skeleton, boundaries: np.ndarray, noise_z: float) -> list:
    """For every motion node with two sides: ``(node, its contour, its sides, [(key, args), ...])``,
    per side the key of its search in ``ctx.shared.searched`` and the arguments of :func:`_hidden_part`
    (members, barycenter, width) with the node's centre (:func:`_hidden_found`). The key leaves the
    centre out: the search does not depend on it, and a refit moves it while the side stays."""
    piece = _rigid_pieces(ctx.edges, ctx.motion)
    searches = []
    for k, node in enumerate(skeleton.motion_nodes):  # a loop over the few motion nodes
        contour = int(boundaries[k])
        centre = (node.joint_positions if node.joint_positions is not None else node.positions)[0]
        sides = _sides(ctx.edges, ctx.motion, node.id, piece)
        if len(sides) != 2:
            continue
        per_side = []
        for edge, side in sides:
            # the part's own width (its edge's contours), not that of the node's contour, which
            # near a junction encircles the body too
            width = _edge_radius(ctx, edge) or ctx.radius[contour]
            members = np.flatnonzero(_members(ctx, side) & ~ctx.bending)
            key = (members.tobytes(), node.positions[0].tobytes(), width, noise_z)
            per_side.append((key, (members, node.positions[0], width, centre)))
        searches.append((node, contour, sides, per_side))
    return searches


def _fitted_together(fits: RigidFits, searches: dict) -> dict:
    """The answers of the generators ``searches`` (key -> generator) that yield the point sets they
    need fitted (with their noise) before they go on, and return their answer: run in step, each
    round's point sets of all of them fitted in one call (:meth:`RigidFits.prefetch`), so a few
    batches of rotations for all the searches rather than a few for each."""
    done, waiting = {}, {}

    def advance(key):
        try:
            waiting[key] = next(searches[key])
        except StopIteration as stop:
            done[key] = stop.value
    for key in searches:  # a loop over the searches
        advance(key)
    while waiting:  # a loop over the rounds of fits (three at most)
        fits.prefetch([index for need in waiting.values() for index in need], with_noise=True)
        current, waiting = list(waiting), {}
        for key in current:
            advance(key)
    return done


def _side_fit(ctx: _Context, side: np.ndarray, centre: np.ndarray, rho: float):
    """The rigid motion of a node's side next to it (within ``margin + band`` radii, outside bending
    zones, its most rigid vertices), or None when too few vertices are left."""
    index = np.flatnonzero(_members(ctx, side) & ~ctx.bending)
    # the distances of those only (row_norms: np.linalg.norm's values)
    index = index[row_norms(ctx.rest[index] - centre) <= (ctx.margin + ctx.band) * rho]
    if len(index) < ctx.min_points:
        return None
    return ctx.fits.motions(rigid_part(index, ctx.deviation, ctx.min_points, ctx.weights))


def _hidden_part(ctx: _Context, members: np.ndarray, barycenter: np.ndarray, rho: float, mesh_edges,
                 noise_z):
    """The rigid part next to a node inside one of its sides (``members``: the side's vertices outside
    bending zones) that moves apart from the rest of the side: (its joint centre with the rest, (R, t)
    of the rest and (R, t) of the part), or None.

    The side's vertices (outside bending zones) are ordered by their geodesic distance from the node's
    contour (along the side's own surface, from its vertices nearest the contour's ``barycenter``), and
    cut at the level d whose two rigid fits best explain the window up to 2d, from prefix sums as
    :func:`_split_segment` cuts in order of f. ``rho`` is the side's width. The answer does not depend
    on the node's joint: :func:`_hidden_found` measures the part's length from it."""
    if len(members) < 4 * ctx.min_points:
        return None
    rest = ctx.rest
    # from the side's vertices next to the node's contour (nearest its barycenter: a fitted centre may
    # be off where the side is not rigid, and levels of f recur on other limbs)
    distance = _geodesic_from(rest, members, row_norms(rest[members] - barycenter), rho,
                              mesh_edges, _edge_lengths(ctx, mesh_edges), _edges_by_end(ctx, mesh_edges))
    reached = np.isfinite(distance)
    members, distance = members[reached], distance[reached]
    if len(members) < 4 * ctx.min_points:
        return None
    order = np.argsort(distance, kind="stable")
    if len(order) > _MAX_CUT_POINTS:
        order = order[:: int(np.ceil(len(order) / _MAX_CUT_POINTS))]
    members, distance = members[order], distance[order]
    # each cut at distance d is judged on a window of the side as deep again beyond it (d to 2d): a
    # part near the node against its own surroundings, not against the far end of a torso
    levels = sorted_unique(sorted_quantiles(distance, _HIDDEN_LEVELS))  # distance is sorted
    below, above = np.searchsorted(distance, levels), np.searchsorted(distance, 2.0 * levels)
    ok = (below >= ctx.min_points) & (above - below >= ctx.min_points) & (levels >= _MIN_PART * rho)
    if not ok.any():
        return None
    below, above = below[ok], above[ok]
    moved = _test_points(ctx.fits, ctx.positions, members)
    w = None if ctx.weights is None else ctx.weights[members]
    whole, lower, upper = _kabsch_errors(rest[members], moved, above, below, (above, below), weights=w)
    split = lower + upper
    mass = above if w is None else np.concatenate([[0.0], np.cumsum(w)])[above]
    floor = _residual_floor(ctx.noise_variance, mass, moved.shape[1])
    ratio = (split - floor) / np.maximum(whole - floor, 1e-300)
    best = int(np.argmin(ratio))
    if not ratio[best] < _HIDDEN_EXPLAINED or not whole[best] > floor[best]:
        return None
    part, rest_of_side = members[:below[best]], members[below[best]:above[best]]
    yield [part, rest_of_side]  # both fitted, with the other searches' (:func:`_fitted_together`)
    RH, tH, nH = ctx.fits.motions(part, with_noise=True)
    RT, tT, nT = ctx.fits.motions(rest_of_side, with_noise=True)
    if rotation_range(RT, RH) < ctx.min_angle:
        return None  # nothing turns: no need to refine the parts
    window = members[:above[best]]
    # the window's points in every frame are the first of ``moved`` when it holds every frame
    window_points = _Points(rest[window], ctx.positions, window,
                            moved[:above[best]] if moved.shape[1] == ctx.positions.shape[0] else None)
    for _ in range(2):  # a cut by distance is oblique to the bone's border: each point of the window
        # joins the motion that carries it better, and both are fitted again
        closer = _point_residuals(window_points, RH, tH) < _point_residuals(window_points, RT, tT)
        if closer.sum() < ctx.min_points or (~closer).sum() < ctx.min_points:
            return None
        part, rest_of_side = window[closer], window[~closer]
        yield [part, rest_of_side]
        RH, tH, nH = ctx.fits.motions(part, with_noise=True)
        RT, tT, nT = ctx.fits.motions(rest_of_side, with_noise=True)
    if rotation_range(RT, RH) < max(ctx.min_angle, noise_z * np.degrees(np.hypot(nH, nT))):
        return None
    # a hinge leaves its axis free: there the joint keeps the coordinate of the ring of the part at the
    # cut (its points within a width of the cut's distance), a cross-section of the limb
    ring = _border(part, rest_of_side, mesh_edges, len(rest))
    if len(ring) < 3:
        ring = members[:below[best]][distance[:below[best]] >= levels[ok][best] - rho]
    c0 = rest[ring].mean(axis=0) if ctx.weights is None else np.average(rest[ring], axis=0,
                                                                         weights=ctx.weights[ring])
    joint, _, _ = joint_centre(RT, tT, RH, tH, c0, with_positions=False)
    return joint, (RT, tT, RH, tH)


def _border(part: np.ndarray, other: np.ndarray, mesh_edges: np.ndarray, n: int) -> np.ndarray:
    """The vertices of ``part`` joined by a mesh edge to a vertex of ``other``."""
    label = np.zeros(n, dtype=np.int8)
    label[part], label[other] = 1, 2
    a, b = label[mesh_edges[:, 0]], label[mesh_edges[:, 1]]
    cross = (a * b) == 2
    return sorted_unique(np.where(a[cross] == 1, mesh_edges[cross, 0], mesh_edges[cross, 1]))


_HIDDEN_LEVELS = np.linspace(0.02, 0.98, 49)
"""The quantiles of a side's geodesic distances at which :func:`_hidden_part` cuts it."""
_HIDDEN_LEVELS.flags.writeable = False
_HIDDEN_EXPLAINED = 0.7
"""A hidden part is cut when the two motions leave less than this fraction of one motion's residual on
its window (the split test's :data:`_EXPLAINED` judges a whole segment; a window next to a junction
holds some of the blend). Chosen on the random family's tuning seeds 0-39 among 0.5, 0.7, 0.8, 0.9
(recall under noise 0.89, 0.91, 0.91, 0.90; precision noise-free 0.91, 0.91, 0.90, 0.89)."""


def _edge_lengths(ctx: _Context, mesh_edges: np.ndarray):
    """(E,) the frame-0 lengths of ``mesh_edges`` when they are the surface's edges that the shared
    record measured once, else None."""
    shared = ctx.shared
    return shared.edge_length if shared is not None and mesh_edges is shared.mesh_edges else None


def _edges_by_end(ctx: _Context, mesh_edges: np.ndarray):
    """``(order, starts)`` of :func:`edges_by_first_end` for ``mesh_edges`` when they are the surface's
    edges (computed once for the shared record), else None."""
    shared = ctx.shared
    if shared is None or mesh_edges is not shared.mesh_edges:
        return None
    if shared.edges_by_end is None:
        shared.edges_by_end = edges_by_first_end(mesh_edges, len(ctx.rest))
    return shared.edges_by_end


def edges_by_first_end(edges: np.ndarray, n: int):
    """``(order (E,), starts (n + 1,))``: the edges ``edges`` (E, 2) sorted by their first vertex, those
    of vertex v being ``order[starts[v]:starts[v + 1]]``."""
    order = np.argsort(edges[:, 0], kind="stable")
    starts = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(edges[:, 0], minlength=n), out=starts[1:])
    return order, starts


def _geodesic_from(rest: np.ndarray, members: np.ndarray, to_node: np.ndarray, rho: float,
                   mesh_edges: np.ndarray, edge_length: np.ndarray | None = None,
                   by_end=None) -> np.ndarray:
    """(len(members),) distance along the surface of ``members`` (edges between members, frame 0) from
    those nearest the node (``to_node`` within half a radius of the least); inf where not reached.
    ``edge_length`` (E,), optional: the lengths of ``mesh_edges`` in ``rest``, if known; ``by_end``,
    optional: :func:`edges_by_first_end` of them, to read the members' edges only."""
    n, m = len(rest), len(members)
    inside = np.zeros(n, dtype=bool)
    inside[members] = True
    if by_end is None:  # one pass of boolean lookups over the mesh's edges
        between = np.flatnonzero(inside[mesh_edges[:, 0]] & inside[mesh_edges[:, 1]])
    else:  # the edges from the members, those that end in a member kept
        order, starts = by_end
        between = order[_runs(starts[members], starts[members + 1])]
        between = between[inside[mesh_edges[between, 1]]]
    edges = mesh_edges[between]
    local = np.full(n, -1)
    local[members] = np.arange(m)
    length = row_norms(rest[edges[:, 0]] - rest[edges[:, 1]]) if edge_length is None else edge_length[between]
    # both directions stored, laid out by rows (no coordinate format's conversion); scipy's directed
    # search skips the transposed copy an undirected one makes. The distances do not depend on the
    # order of a row's entries (each is the least of its neighbours' distance plus the edge).
    a, b = local[edges[:, 0]], local[edges[:, 1]]
    rows = np.concatenate([a, b])
    order = np.argsort(rows, kind="stable")
    indptr = np.zeros(m + 1, dtype=np.int32)
    np.cumsum(np.bincount(rows, minlength=m), out=indptr[1:])
    graph = sp.csr_matrix((np.concatenate([length, length])[order],
                           np.concatenate([b, a])[order].astype(np.int32), indptr), shape=(m, m))
    sources = np.flatnonzero(to_node <= to_node.min() + 0.5 * rho)
    return dijkstra(graph, directed=True, indices=sources, min_only=True)


def _nearest_contour(ctx: _Context, side: np.ndarray, joint: np.ndarray, taken: set):
    """The contour on the arcs of the side's edges ``side`` (between each edge's nodes, none already
    a boundary) whose barycenter (frame 0) is nearest ``joint``; None when there is none."""
    ids = np.concatenate([_edge_contours(ctx, int(e)) for e in side])
    ids = np.array([c for c in sorted_unique(ids) if int(c) not in taken], dtype=np.int64)
    if len(ids) == 0:
        return None
    known = ctx.shared.rest_centres  # each contour's barycenter in frame 0, computed once
    missing = [int(c) for c in ids if int(c) not in known]
    if missing:
        found = ctx.reeb.contours.subset(np.array(missing, dtype=np.int64)).barycenters(ctx.positions[:1])[0]
        known.update(zip(missing, found))
    centres = np.array([known[int(c)] for c in ids])
    return int(ids[np.argmin(np.linalg.norm(centres - joint, axis=1))])


def _split_segment(ctx: _Context, edge: int, members: np.ndarray, noise_z: float):
    """The contour that splits the segment of ``edge`` into two rigid parts, and the parts' motions;
    None when no cut of it at a contour level gives two parts that turn against each other."""
    if len(members) < 2 * ctx.min_points:
        return None
    ids = _edge_contours(ctx, edge)
    if len(ids) < 2:
        return None
    lo, hi = sorted(float(ctx.node_f[k]) for k in ctx.edges[edge])
    return _best_cut(ctx, members, ctx.f, ids, ctx.reeb.contour_f[ids], lo, hi, noise_z)


def _best_cut(ctx: _Context, members: np.ndarray, position: np.ndarray, ids: np.ndarray,
              level: np.ndarray, lo: float, hi: float, noise_z: float):
    """:func:`_split_segment` on the points ``members`` (k,) of a part that runs from ``lo`` to ``hi``
    along ``position`` ((n,) float, every vertex's place along it: f on one segment), cut at the
    contours ``ids`` (C,) whose places along it are ``level`` (C,)."""
    members = _subsample(members, position, _MAX_CUT_POINTS)
    order = np.argsort(position[members], kind="stable")
    members = members[order]
    below = np.searchsorted(position[members], level)   # points below each level
    ok = (below >= ctx.min_points) & (len(members) - below >= ctx.min_points)
    # each part at least as long (in f) as it is wide: a shorter one is a bending zone, not a part
    width = _MIN_PART * ctx.radius[ids]
    ok &= (level - lo >= width) & (hi - level >= width)
    # a cut only where the surface bends: at a local maximum of the contours' L_d within a part's width
    # on either side (a segment that bends evenly all along has none but noise)
    ok &= _local_maxima(ctx.contour_deviation[ids], level, ctx.radius[ids])
    if not ok.any():
        return None
    ids, below = ids[ok], below[ok]
    moved = _test_points(ctx.fits, ctx.positions, members)
    end = np.array([len(members)])
    w = None if ctx.weights is None else ctx.weights[members]
    whole, left, right = _kabsch_errors(ctx.rest[members], moved, end, below,
                                        (np.full(len(below), len(members)), below), weights=w)
    whole = whole[0]
    split = left + right
    best = int(np.argmin(split))
    # the cut must explain most of the segment's departure from one rigid motion beyond what noise
    # leaves (:func:`_residual_floor`): a segment that bends all along (no rigid parts) is not cut
    floor = _residual_floor(ctx.noise_variance, len(members) if w is None else float(w.sum()), moved.shape[1])
    if not split[best] - floor < _EXPLAINED * (whole - floor):
        return None
    lower, upper = members[:below[best]], members[below[best]:]
    ctx.fits.prefetch([lower, upper], with_noise=True)  # both in one batch
    R1, t1, n1 = ctx.fits.motions(lower, with_noise=True)
    R2, t2, n2 = ctx.fits.motions(upper, with_noise=True)
    bend = rotation_range(R1, R2)
    if bend < max(ctx.min_angle, noise_z * np.degrees(np.hypot(n1, n2))):
        return None
    return int(ids[best]), (R1, t1, R2, t2)


def _chains(edges: np.ndarray, motion: np.ndarray) -> list[tuple[list, list]]:
    """Runs of two or more skeleton edges ``edges`` (E, 2) joined end to end at topological nodes of
    degree 2 (``motion`` (N,) bool marks the motion nodes): each run's edges in order and its nodes in
    order (one more). A closed run (a loop of such nodes) has no end and is left out."""
    degree = np.bincount(edges.ravel(), minlength=len(motion))
    inner = ~motion & (degree == 2)
    at = {}
    for edge, (a, b) in enumerate(edges.tolist()):  # a loop over the skeleton's few edges
        if a != b:
            at.setdefault(a, []).append(edge)
            at.setdefault(b, []).append(edge)
    runs, seen = [], set()
    for start in np.flatnonzero(~inner).tolist():
        for first in at.get(start, []):
            if first in seen:
                continue
            run, nodes, edge, node = [], [start], first, start
            while True:
                seen.add(edge)
                node = int(edges[edge, 1] if edges[edge, 0] == node else edges[edge, 0])
                run.append(edge)
                nodes.append(node)
                if not inner[node]:
                    break
                edge = next(e for e in at[node] if e != edge)
            if len(run) > 1:
                runs.append((run, nodes))
    return runs


def _chain_splits(ctx: _Context, order: np.ndarray, starts: np.ndarray, noise_z: float) -> list:
    """The split test (:func:`_best_cut`) on every run of segments joined at topological nodes of
    degree 2 (:func:`_chains`), read as one part: such a node (where two fronts of f meet, or a saddle
    whose other arcs were simplified away) is no end of a bone, the limb goes on through it, so a joint
    next to it or at it has a rigid part on each side that no single segment holds whole. The place
    along the run is f's distance from each segment's first node, plus the lengths (in f) of the
    segments before it. ``order``, ``starts``: the vertices by segment and where each one's begin."""
    found = []
    for run, nodes in _chains(ctx.edges, ctx.motion):  # a loop over the skeleton's few runs
        parts, levels, ids, offset = [], [], [], 0.0
        place = np.zeros(len(ctx.f))
        for edge, node, after in zip(run, nodes[:-1], nodes[1:]):
            members = order[starts[edge]:starts[edge + 1]]
            members = members[~ctx.bending[members]]
            f0 = float(ctx.node_f[node])
            place[members] = offset + np.abs(ctx.f[members] - f0)
            contours = _edge_contours(ctx, edge)
            parts.append(members)
            ids.append(contours)
            levels.append(offset + np.abs(ctx.reeb.contour_f[contours] - f0))
            offset += abs(float(ctx.node_f[after]) - f0)
        members, ids = np.concatenate(parts), np.concatenate(ids)
        if len(members) < 2 * ctx.min_points or len(ids) < 2:
            continue
        key = ("run", members.tobytes(), tuple(int(ctx.edge_arc[e]) for e in run),
               tuple(float(ctx.node_f[k]) for k in nodes), noise_z, ctx.min_angle, ctx.min_points,
               ctx.noise_variance)
        if key not in ctx.shared.splits:
            ctx.shared.splits[key] = _best_cut(ctx, members, place, ids, np.concatenate(levels), 0.0,
                                               offset, noise_z)
        if ctx.shared.splits[key] is not None:
            found.append(ctx.shared.splits[key])
    return found


_MAX_CUT_POINTS = 2000
_MIN_PART = 2.0
"""Each part of a cut reaches at least this many of its contour radii (in f) from the cut: a part shorter
than it is wide is a bending zone, not a part (the rule :func:`doubled_pairs` applies to joints)."""
_EXPLAINED = 0.5
"""A cut is made when the two parts' rigid fits leave less than this fraction of the residual of one
rigid fit to the whole segment."""


def _local_maxima(values: np.ndarray, level: np.ndarray, width: np.ndarray) -> np.ndarray:
    """(C,) bool: contours whose value is the largest of the contours within ``width`` (in f) of them."""
    near = np.abs(level[:, None] - level[None, :]) <= width[:, None]
    return values >= np.where(near, values[None, :], -np.inf).max(axis=1)


def _edge_contours(ctx: _Context, edge: int) -> np.ndarray:
    """Contours of ``edge``'s arc strictly between its two nodes, in increasing f."""
    reeb = ctx.reeb
    ids = reeb.arc_contours(int(ctx.edge_arc[edge]))
    lo, hi = sorted(float(ctx.node_f[k]) for k in ctx.edges[edge])
    return ids[(reeb.contour_f[ids] > lo) & (reeb.contour_f[ids] < hi)]


def _subsample(index: np.ndarray, f: np.ndarray, most: int) -> np.ndarray:
    """At most ``most`` of ``index``, evenly spread in f (every k-th in order of f)."""
    if len(index) <= most:
        return index
    order = np.argsort(f[index], kind="stable")
    return index[order[:: int(np.ceil(len(index) / most))]]


def _kabsch_prefix(P: np.ndarray, Q: np.ndarray, cuts: np.ndarray, weights: np.ndarray | None = None):
    """Prefix sums over the points (in order) of what a Kabsch fit needs, at the point counts ``cuts``
    (C,) (sorted, distinct, from 0): counts (C,), sums of P (C, 3), of |P|^2, of Q (C, S, 3), of |Q|^2
    (C, S) and of P Q^T (C, 3, S * 3: entry (a, 3 s + b) is that of P_a Q_sb); ``P`` (m, 3), ``Q`` (m,
    S, 3) point-major.

    The sums over the blocks of points between consecutive cuts are one sparse product (an indicator
    of the blocks, and the same weighted by each coordinate of P, times Q), so no (m, 3, S * 3) array
    of outer products is formed; the prefix sums add up the few blocks. With ``weights`` (m,), every sum
    weighted (a weighted point is that many copies of it; the counts are then the weights' sums)."""
    size, n_blocks = int(cuts[-1]), len(cuts) - 1
    Q = Q[:size].reshape(size, -1)
    P = P[:size]
    w = None if weights is None else np.asarray(weights, dtype=np.float64)[:size]
    if n_blocks == 0:
        zero = np.zeros((1,))
        return (zero, np.zeros((1, 3)), zero, np.zeros((1,) + (Q.shape[1] // 3, 3)),
                np.zeros((1, Q.shape[1] // 3)), np.zeros((1, 3, Q.shape[1])))
    starts = cuts[:-1]
    # rows: the blocks (count, then weighted by P_0, P_1, P_2); each block's points are a run of columns
    indptr = np.concatenate([starts + k * size for k in range(4)] + [[4 * size]])
    ones, Pw = (np.ones(size), P) if w is None else (w, P * w[:, None])
    block_weights = sp.csr_matrix((np.concatenate([ones, Pw[:, 0], Pw[:, 1], Pw[:, 2]]),
                                   np.tile(np.arange(size), 4), indptr), shape=(4 * n_blocks, size))
    blocks = np.asarray(block_weights @ Q).reshape(4, n_blocks, -1)
    squares = Q * Q
    q_squares = squares[:, 0::3] + squares[:, 1::3] + squares[:, 2::3]
    p_squares = (P ** 2).sum(axis=1)
    counts = np.diff(cuts).astype(np.float64) if w is None else np.add.reduceat(w, starts)
    if w is not None:
        p_squares, q_squares = p_squares * w, q_squares * w[:, None]
    sums = (counts, np.add.reduceat(Pw, starts, axis=0),
            np.add.reduceat(p_squares, starts), blocks[0].reshape(n_blocks, -1, 3),
            np.add.reduceat(q_squares, starts, axis=0), blocks[1:].transpose(1, 0, 2))

    def prefix(values):
        out = np.zeros((len(values) + 1,) + values.shape[1:])
        np.cumsum(values, axis=0, out=out[1:])
        return out
    return tuple(prefix(x) for x in sums)


def _test_points(fits: RigidFits, positions: np.ndarray, members: np.ndarray) -> np.ndarray:
    """(k, S, 3) float64: the points ``members`` in the frames of ``positions`` (T, n, 3) that
    :func:`kinskel.joints.sampled_frames` picks, point-major (gathered in rows from the fits' point-major
    copy where it has one)."""
    frames = sampled_frames(positions.shape[0])
    by_point = fits.by_point
    if by_point is None:
        gathered = np.take(positions, members, axis=1).transpose(1, 0, 2)
    else:
        gathered = np.take(by_point, members, axis=0)
    return (gathered if len(frames) == gathered.shape[1] else gathered[:, frames]).astype(np.float64)


def _kabsch_errors(P: np.ndarray, Q: np.ndarray, *spans, weights: np.ndarray | None = None) -> list[np.ndarray]:
    """:func:`_kabsch_error` of the points ``P`` (m, 3) moving to ``Q`` (m, S, 3) (:func:`_test_points`)
    in several spans of them, in one batch: a span is an array of ends (the first points) or a pair
    ``(ends, starts)`` (the points between); ``weights`` (m,), optional, as for :func:`_kabsch_prefix`.

    Each distinct span is fitted once (a cut's window often ends where another cut's part does): a
    span's error is a function of its own sums alone, whatever else the batch holds."""
    bounds = [np.asarray(b, dtype=np.int64) for span in spans for b in (span if isinstance(span, tuple) else (span,))]
    cuts = sorted_unique(np.concatenate([[0]] + bounds))
    stats = _kabsch_prefix(P, Q, cuts, weights)
    heads = [span for span in spans if not isinstance(span, tuple)]
    pairs = [span for span in spans if isinstance(span, tuple)]
    head_ends, head_of = _unique_inverse(np.concatenate([np.asarray(h, dtype=np.int64) for h in heads]
                                                        or [[0]]))
    width = int(cuts[-1]) + 1  # a pair (end, start) as one key
    pair_keys, pair_of = _unique_inverse(np.concatenate([np.asarray(e, dtype=np.int64) * width + b
                                                         for e, b in pairs] or [[0]]))
    head_index = np.searchsorted(cuts, head_ends)
    end, begin = (np.searchsorted(cuts, x) for x in np.divmod(pair_keys, width))
    picked = [[x[head_index] for x in stats], [x[end] - x[begin] for x in stats]]
    errors = _kabsch_error(*(np.concatenate(x) for x in zip(*picked)))
    head_errors, pair_errors = errors[:len(head_ends)], errors[len(head_ends):]
    found, k, j = [], 0, 0
    for span in spans:  # a loop over the few spans
        if isinstance(span, tuple):
            found.append(pair_errors[pair_of[j:j + len(span[0])]])
            j += len(span[0])
        else:
            found.append(head_errors[head_of[k:k + len(span)]])
            k += len(span)
    return found


def _kabsch_error(count, sum_p, sum_pp, sum_q, sum_qq, sum_pq) -> np.ndarray:
    """Sum over frames of the least-squares rigid fit's squared residual, from the sums of
    :func:`_kabsch_prefix` (leading axes: the cuts)."""
    count = np.maximum(count, 1.0)
    mean_p = sum_p / count[..., None]
    mean_q = sum_q / count[..., None, None]
    # the centring term in sum_pq's own layout (..., 3, S * 3): products over rows of S * 3, not over
    # axes of length 3 (numpy's inner loops are slow there)
    H = sum_pq - (count[..., None] * mean_p)[..., :, None] * mean_q.reshape(mean_q.shape[:-2] + (1, -1))
    H = np.swapaxes(H.reshape(H.shape[:-1] + (-1, 3)), -3, -2)                 # (..., S, 3, 3)
    spread = (sum_pp - count * (mean_p ** 2).sum(axis=-1))[..., None] + \
        sum_qq - count[..., None] * (mean_q ** 2).sum(axis=-1)
    # the best rotation's trace(R^T H) alone, no rotation: closed form, not an SVD per cut and frame
    return np.maximum(spread - 2.0 * kabsch_trace(H), 0.0).sum(axis=-1)



NOISE_Z = 8.0
"""A bend counts only when it exceeds this many standard errors of the rotation between the two parts
(:func:`kinskel.joints.rotation_noise`). Under noise independent on every vertex and frame (the
benchmark's) that error is the fitted rotation's real scatter (tuning seed 43, noise 0.1%: a 16-vertex
side's 1.86 degrees against 1.45-2.11 per axis over 40 redraws of the noise), and two parts that do not
turn show a range over 20 frames (:func:`kinskel.joints.rotation_range`) of 3.4 standard errors in the
median, above 5.7 in 1e-4 of Gaussian draws only: 8 is no bound on what the noise makes but a margin
against turns it does not make (non-rigid skin, a blend's pull), which no standard error measures;
8 was chosen on the random family's tuning seeds 0-39 (5 kept spurious nodes under noise, precision
0.87; 12 dropped real ones, recall 0.84; 8 gave 0.87 / 0.90), never on the held-out seeds. With the
joint centres on the chords, 6, 7, 8 and 10 gave recall / precision under noise 0.93 / 0.92, 0.93 / 0.94,
0.92 / 0.94 and 0.91 / 0.94 on the tuning seeds, a difference of two joints in 227; 7 gave 0.90 / 0.90
held out against 8's 0.91 / 0.92, so the tuning seeds' gain was noise and 8 stays."""


def articulations(reeb: ReebGraph, boundaries: np.ndarray, surface: Surface, f: np.ndarray,
                  deviation: np.ndarray, contour_deviation: np.ndarray, vertex_piece: np.ndarray,
                  min_angle: float = 5.0, rounds: int = 2, weights: np.ndarray | None = None,
                  fit_deviation: np.ndarray | None = None):
    """The skeleton whose motion nodes are the articulations the motion shows, one node each.

    Starting from the boundaries of the L_d profiles (:func:`kinskel.boundaries.motion_boundaries`):

    1. add the articulations at junctions (:func:`junction_boundaries`) and inside segments that hold
       two rigid parts (:func:`split_boundaries`), each with the rigid motions of the two parts it
       separates, from which its joint centre is fitted; repeat ``rounds`` times (a new boundary makes
       new segments);
    2. add the rigid parts that no contour separates from a node's side (:func:`hidden_boundaries`);
    3. drop every motion node whose two parts do not turn against each other by ``min_angle`` (the
       angle that defines an articulation) and by :data:`NOISE_Z` standard errors of the fits, and
       every node whose parts could not be fitted at all; a drop widens its neighbours' sides and a
       junction's collars, so 1 and 2 run again on what is left (``rounds`` times at most), and the
       nodes they add are tested in turn;
    4. merge doubled nodes (:func:`doubled_pairs`), keeping the one with a joint fit, then the one of
       higher contour deviation; the kept node's joint may take the pair's better fit
       (:func:`_best_fits`); a merge widens sides as a drop does, so 1-3 run once more and what they
       add is merged in turn.

    ``weights`` (n,), optional: what each vertex stands for in every fit and sum (the input vertices
    a vertex of a simplified surface carries, :func:`kinskel.simplify.carried_weights`); None: every
    vertex alike. ``fit_deviation`` (n,), optional: the L_d by which the joint fits pick each side's
    rigid vertices (:func:`kinskel.joints.rigid_part`; on a simplified surface the input's,
    :func:`kinskel.simplify.cluster_deviation`); by default ``deviation``, which the tests read.

    Returns
    -------
    skeleton : Skeleton, with joint centres (:func:`kinskel.joints.refine_joints`)
    segments : (n,) int64
    boundaries : (B,) int64, the contours of its motion nodes
    """
    search = _Search(reeb, surface, f, deviation, contour_deviation, vertex_piece, min_angle, rounds, weights,
                     fit_deviation)
    build, order, record = search.build, search.order, search.record
    state = search.with_hidden(build(search.with_contours(order(boundaries))))
    kept = _without_still(state, build, order, min_angle, record)
    for _ in range(rounds):
        if len(kept[2]) == len(state[2]):
            break
        # a dropped node widens its neighbours' sides: a side or a junction's collar that ended at it
        # (a spurious node next to a junction) may show a rigid part it was too short to show (tuning
        # seeds 111 and 70: a limb's root and a wrist, 103 and 53 degrees, missed without this)
        again = search.with_contours(kept[2])
        state = search.with_hidden(kept if len(again) == len(kept[2]) else build(again))
        if len(state[2]) == len(kept[2]):
            break
        kept = _without_still(state, build, order, min_angle, record)
    state, merged = _merge_doubled(kept, build, order, record, search.shared.radius, contour_deviation,
                                   search.parts, search.motions)
    if merged:  # a merge widens the kept nodes' neighbours' parts as a drop does
        state = _without_still(state, build, order, min_angle, record)
        # and the tests run again on them, as after a drop: the merge of a wide blend's second peak
        # with its neighbour's left a segment holding a joint no test had looked at (tuning seed
        # 179: chain_2, 22 degrees); what they add is tested and merged in turn
        again = search.with_contours(state[2])
        found = search.with_hidden(state if len(again) == len(state[2]) else build(again))
        if len(found[2]) != len(state[2]):
            state = _without_still(found, build, order, min_angle, record)
            state, merged = _merge_doubled(state, build, order, record, search.shared.radius,
                                           contour_deviation, search.parts, search.motions)
            if merged:
                state = _without_still(state, build, order, min_angle, record)
    # the joints of the final skeleton follow the bones (joints.limb_anchor); the tests and merges above
    # place hinges by the rings of f: with the bones there, two nodes of distinct joints moved to one
    # place and were merged (Cheburashka poses-3 lost 2 of its 4 joints found, CesiumMan 1 of 10)
    final = build(state[2], bones=True)
    # but the bones may move a node onto another's centre (a spurious node beside a limb's root, moved
    # along its hinge's axis by joints.chord_anchor onto the root's joint: tuning seeds 109, 179 and 190,
    # 3.6-10% of the height moved, 0.12-0.69% apart after): two centres that coincide within
    # _SAME_PIVOT contour radii are one joint wherever the nodes sit, and the worse fit goes
    for _ in range(4):
        losers = _coincident_losers(final[0], search.shared.radius, final[2])
        if not losers:
            break
        final = build(order(np.delete(final[2], losers)), bones=True)
    return final


class _Search:
    """The rounds of :func:`articulations` on one surface: what they share (:class:`_Shared`), the
    parts each added node's test separated (``parts``, contour -> motions), the contours of hidden
    parts' nodes (``hidden``: their barycenter is not near their joint) and the motions of the last
    build's joint fits (``motions``, node id -> the sides' motions of its segments' fit). Every round
    embeds, tests and fits again what the last round left mostly alone."""

    def __init__(self, reeb, surface, f, deviation, contour_deviation, vertex_piece, min_angle: float,
                 rounds: int, weights=None, fit_deviation=None):
        self.reeb, self.surface, self.f, self.deviation = reeb, surface, f, deviation
        self.fit_deviation = deviation if fit_deviation is None else fit_deviation
        self.contour_deviation, self.min_angle, self.rounds = contour_deviation, min_angle, rounds
        self.weights = weights
        self.shared = _Shared(reeb, surface, f, vertex_piece, weights)
        self.parts: dict = {}
        self.hidden: set = set()
        self.reach: dict = {}  # the junction tests' nodes' contours -> (junction (3,), reach)
        self.motions: dict = {}
        self.record = partial(_state_context, reeb, surface, f, contour_deviation, deviation, min_angle,
                              self.shared)

    def order(self, bounds) -> np.ndarray:
        """The contours ``bounds`` without repeats, by arc and then by f."""
        bounds = sorted_unique(np.asarray(bounds, dtype=np.int64))
        return bounds[np.lexsort((self.reeb.contour_f[bounds], self.reeb.contour_arc[bounds]))]

    def build(self, bounds, bones: bool = False):
        """``(skeleton, segments, bounds)``: ``bounds`` embedded, their joints fitted (hinges placed by
        the bones with ``bones``, else by the rings of f), the tests' parts offered to their nodes."""
        shared, f, weights = self.shared, self.f, self.weights
        skeleton, segments = shared.embed(bounds)
        anchors = LimbAnchors(skeleton, segments, shared.fits.rest, f, weights=weights,
                              chords=shared.chords, memo=shared.fits.centres, bones=bones)  # radii reused below
        self.motions.clear()
        skeleton = refine_joints(skeleton, segments, self.surface.positions, f,
                                 deviation=self.fit_deviation, fits=shared.fits, anchors=anchors,
                                 weights=weights, motions=self.motions)
        skeleton = _part_fits(skeleton, bounds, self.parts, shared.radius, self.hidden, anchors, self.motions,
                              shared.fits, self.reach, self.min_angle)
        return skeleton, segments, bounds

    def with_contours(self, boundaries) -> np.ndarray:
        """``boundaries`` with the junction and split tests' new contours (``rounds`` times at most: a
        new boundary makes new segments); the tests need the segments only, joints are fitted after."""
        reeb, surface, f, shared, min_angle = self.reeb, self.surface, self.f, self.shared, self.min_angle
        for _ in range(self.rounds):
            found = junction_boundaries(reeb, boundaries, surface, f, self.contour_deviation, self.deviation,
                                        embedded=shared.embed(boundaries), min_angle=min_angle, shared=shared)
            at_junctions = set(found)
            with_junctions = self.order(np.union1d(boundaries, list(found)))  # the split test sees them
            found.update(split_boundaries(reeb, with_junctions, surface, f, self.deviation,
                                          self.contour_deviation, embedded=shared.embed(with_junctions),
                                          min_angle=min_angle, noise_z=NOISE_Z, shared=shared))
            taken = set(boundaries.tolist())
            found = {c: m for c, m in found.items() if c not in self.parts and c not in taken}
            if not found:
                break
            self.parts.update(found)
            self.reach.update({c: shared.reach[c] for c in found if c in at_junctions})
            boundaries = self.order(np.concatenate([boundaries, list(found)]))
        return boundaries

    def with_hidden(self, state):
        """``state`` (skeleton, segments, boundaries) with the rigid parts that no contour separates
        from their side (:func:`hidden_boundaries`, ``rounds`` times at most), rebuilt."""
        skeleton, segments, boundaries = state
        for _ in range(self.rounds):
            found, changed = hidden_boundaries(self.reeb, boundaries, self.surface, self.f, self.deviation,
                                               self.contour_deviation, (skeleton, segments),
                                               min_angle=self.min_angle, shared=self.shared)
            if not found:
                break
            self.parts.update(changed)
            self.parts.update(found)
            self.hidden.update(found)
            skeleton, segments, boundaries = self.build(self.order(np.concatenate([boundaries, list(found)])))
        return skeleton, segments, boundaries


def _state_context(reeb, surface, f, contour_deviation, deviation, min_angle, shared, state):
    """The tests' record (:func:`_context`, the doubled-pair test's margin and band) of ``state``
    (skeleton, segments, boundaries)."""
    return _context(reeb, state[2], surface, f, contour_deviation, deviation, state[:2], 1.0, 2.0,
                    min_angle, 12, shared)[0]


def _merge_doubled(state, build, order, record, radius, contour_deviation, parts: dict, motions: dict):
    """``(state, whether any pair was merged)``: ``state`` (skeleton, segments, boundaries) with every
    doubled pair of motion nodes (:func:`doubled_pairs`, on the tests' record ``record(state)``) made one,
    the kept node offered the pair's better fit in ``parts`` (:func:`_best_fits`), rebuilt by ``build``."""
    merged = False
    for _ in range(4):  # each round merges the closest pairs; a chain of three takes two rounds
        skeleton, segments, boundaries = state
        pairs = doubled_pairs(skeleton, radius, boundaries, record(state),
                              lambda node, contour: motions.get(node.id, parts.get(contour)))
        if not pairs:
            break
        losers = _losers(skeleton, pairs, boundaries, contour_deviation)
        parts.update(_best_fits(skeleton, pairs, losers, boundaries, motions))
        state = build(order(np.delete(boundaries, losers)))
        merged = True
    return state, merged


def _without_still(state, build, order, min_angle: float, record=None):
    """``state`` (skeleton, segments, boundaries) without the motion nodes whose two parts do not turn
    against each other by ``min_angle`` and :data:`NOISE_Z` standard errors of the fits, rebuilt by
    ``build`` from the boundaries ``order`` sorts. With ``record`` (the tests' record of a state,
    :func:`_state_context`), a node that turns by ``min_angle`` but not by the standard errors of its
    joint fit's parts is measured again on its whole sides (:func:`_sides_turn`)."""
    skeleton, segments, boundaries = state
    for _ in range(3):  # dropping a node widens its neighbours' parts: their bends are measured again
        # a node whose two parts could not be fitted (too few rigid vertices either side) shows no
        # turn: nothing says the surface bends there (the junction tests' nodes say so by their parts)
        nodes = skeleton.motion_nodes
        turns = np.array([node.bend is not None and
                          node.bend >= max(min_angle, NOISE_Z * (node.bend_noise or 0))
                          for node in nodes], dtype=bool)
        noisy = [k for k in np.flatnonzero(~turns)
                 if nodes[k].bend is not None and nodes[k].bend >= min_angle]
        if noisy and record is not None:
            ctx = record((skeleton, segments, boundaries))
            turns[noisy] = [_sides_turn(ctx, nodes[k], min_angle) for k in noisy]
        if turns.all():
            break
        skeleton, segments, boundaries = build(order(boundaries[turns]))
    return skeleton, segments, boundaries


def _sides_turn(ctx: _Context, node, min_angle: float) -> bool:
    """Whether the two sides of motion node ``node`` (:func:`_sides`), each fitted on all its rigid
    vertices outside every bending zone up to the next motion nodes, turn against each other by
    ``min_angle`` and :data:`NOISE_Z` standard errors.

    The joint fit measures a node's bend on the rigid vertices within a few contour radii of it, which
    a thin part (a finger, a tail) has few of: under noise their rotation's standard error can exceed
    a real joint's bend over :data:`NOISE_Z`. The error falls as the square root of the points (and
    with their spread): a bone's rotation is carried by all of its rigid vertices. A side with an
    articulation still unfound leaves larger residuals, hence a larger error, not a larger bend. Each
    side's error is taken about its worst-determined axis (:func:`_thinness`): a long thin side's turn
    about its own axis is what noise moves most, and a test that only adds nodes must not be the
    looser one there (tuning seeds 0-79 and 100-199 with noise: 3 joints more, no extra node; without
    it 3 more and 1 extra, at a static finger joint)."""
    sides = _sides(ctx.edges, ctx.motion, node.id)
    if len(sides) != 2:
        return False
    uses = []
    for _, side in sides:
        use = np.flatnonzero(_members(ctx, side) & ~ctx.bending)
        if len(use) < ctx.min_points:
            return False
        uses.append(rigid_part(use, ctx.deviation, ctx.min_points, ctx.weights))
    ctx.fits.prefetch(uses, with_noise=True)
    (R1, _, n1), (R2, _, n2) = (ctx.fits.motions(use, with_noise=True) for use in uses)
    n1, n2 = (noise * _thinness(ctx.rest[use], None if ctx.weights is None else ctx.weights[use])
              for noise, use in ((n1, uses[0]), (n2, uses[1])))
    return rotation_range(R1, R2) >= max(min_angle, NOISE_Z * np.degrees(np.hypot(n1, n2)))


def _thinness(points: np.ndarray, weights: np.ndarray | None = None) -> float:
    """How much worse than :func:`kinskel.joints.rotation_noise` says, a rigid fit of ``points`` (k, 3)
    (weighted by ``weights`` (k,) if given) determines its rotation about its worst axis (at least 1).
    That standard error takes the points' whole spread as the lever arm; a turn about an axis moves
    them by their spread across it, sqrt(lambda_2 + lambda_3) about the long one for the covariance's
    eigenvalues lambda_1 >= lambda_2 >= lambda_3, and each coordinate carries a third of the residual:
    the ratio is sqrt(trace / (3 (lambda_2 + lambda_3)))."""
    values = np.linalg.eigvalsh(np.cov(points.T, aweights=weights))
    return float(max(1.0, np.sqrt(values.sum() / max(3.0 * (values[0] + values[1]), 1e-300))))


def _part_fits(skeleton, boundaries, parts: dict, radius, hidden=frozenset(), anchors=None, motions=None,
               fits=None, reach=None, min_angle: float = 5.0):
    """Motion nodes added by the junction and split tests may take their joint centre and bend from the
    two parts that the test separated (the segments on either side of their contour may not be those
    parts, where the contours of f do not follow the articulation): they do when those parts place
    their centre nearer their pivot than the segments do theirs (:func:`_closer_to_pivot`: the centre
    disagreement over the turn), keeping the segments' bend where the segments' disagreement is lower.
    ``motions`` (dict, optional): node id -> the motions of its segments' fit; the nodes given a
    centre here are taken out. ``fits`` (RigidFits, optional): where the parts' bend and disagreement
    are kept for the next rounds (:meth:`kinskel.joints.RigidFits.relative`).

    A centre whose pivot (a hinge's whole axis) passes more than 3 contour radii from its node's contour
    is taken for a hidden part's node, and for a junction test's node whose segments were fitted and do
    not turn (bend below ``min_angle``) when it lies within the hub's reach of the junction (``reach``:
    contour -> (junction (3,), distance)): a limb whose root lies inside the body's blend has its first
    contours far from the joint, and the segments either side of such a contour are one bone, so the collars are the only
    parts that show the turn (tuning seed 75: limb0_0, 13.5 degrees, dropped at 0.6). A node whose
    segments turn, or could not be fitted, keeps the test above: there the far centre was as often a
    collar's blend (tuning seeds: 10 extra nodes; the hand-built quadruped: 2, at 5.8 degrees)."""
    fitted, bends = {}, {}
    for node, contour in zip(skeleton.motion_nodes, boundaries):
        if int(contour) not in parts:
            continue
        R1, t1, R2, t2 = parts[int(contour)]
        own = int(contour) not in hidden and node.joint_positions is not None and \
            node.fit_residual is not None
        if own and node.bend is not None and anchors is not None:
            # the node keeps its segments' fit (below) when it is the closer to its pivot even against
            # the least disagreement the parts allow (least_disagreement): then their centre, the costly
            # part of this test, is not placed
            far = anchors.reach(node)
            least = least_disagreement(R1, t1, R2, t2, far) if fits is None else \
                fits.least_disagreement(R1, t1, R2, t2, far)
            if _closer_to_pivot(node.fit_residual, node.bend, max(least, 0.0), rotation_range(R1, R2)):
                continue
        noise = np.radians(node.bend_noise or 0.0)
        # the pivot's point nearest the contour: a hinge's placement along its axis (by the rings of f
        # in the tests, by the bones at the end) says nothing of whether the parts turn about this
        # contour, and a rule on it dropped at the end what the tests had kept (tuning seed 121:
        # limb0_0, placed 3.08 radii away by the bones, 0.37% from its joint)
        if anchors is not None:
            pivot = anchors.pivot(node, R1, t1, R2, t2, noise=noise)
            c, positions = anchors.centre(node, R1, t1, R2, t2, noise=noise)
        else:
            pivot, positions, _ = joint_centre(R1, t1, R2, t2, node.positions[0], noise=noise)
            c = pivot
        near = int(contour) in hidden or np.linalg.norm(pivot - node.positions[0]) <= 3.0 * radius[contour]
        if not near and reach and int(contour) in reach and node.bend is not None and node.bend < min_angle:
            junction, within = reach[int(contour)]
            near = np.linalg.norm(c - junction) <= within
        if not (np.isfinite(positions).all() and near):
            continue
        turn, residual = (rotation_range(R1, R2), centre_disagreement(R1, t1, R2, t2, c)) if fits is None \
            else fits.relative(R1, t1, R2, t2, c)
        if own and node.bend is not None and _closer_to_pivot(node.fit_residual, node.bend, residual, turn):
            continue
        fitted[node.id] = positions
        if own and node.fit_residual <= residual:
            # the node keeps its segments' bend and residual, which the drop and merge rules read as
            # before: taken with the centre, the parts' larger turn kept nodes that the segments show
            # not to turn (seeds 200-299: 17 -> 20 extra nodes noise-free, 36 -> 42 with noise)
            bends[node.id] = (node.bend, node.bend_noise or 0.0, node.fit_residual)
        else:
            bends[node.id] = (turn, node.bend_noise or 0.0, residual)
        if motions is not None:
            motions.pop(node.id, None)
    return skeleton.with_joints(fitted, bends) if fitted else skeleton


def _closer_to_pivot(residual_a: float, turn_a: float, residual_b: float, turn_b: float) -> bool:
    """Whether fit a's centre lies nearer its parts' pivot than fit b's does, from each fit's centre
    disagreement (:func:`kinskel.joints.centre_disagreement`, a length) and the turn of its parts
    (degrees). A point r off the pivot of two motions whose relative rotation is phi is carried apart
    by about 2 r sin(phi / 2), so the disagreement over sin(turn / 2) is (twice) that distance. The
    raw disagreements are not comparable between fits that turn by different amounts: two motions
    that barely turn carry every point to about the same place, and a node's segments, blended
    mixtures of its bones beside a wide blend, won over the test's rigid parts whenever they turned
    less (seed 642 with noise: its segments turned 3.8 degrees, the test's parts 25.4)."""
    return residual_a * np.sin(np.radians(min(turn_b, 180.0)) / 2) <= \
        residual_b * np.sin(np.radians(min(turn_a, 180.0)) / 2)


def _best_fits(skeleton, pairs, losers, boundaries, motions: dict) -> dict:
    """Contour of each doubled pair's kept node -> the motions of the pair's better fit from their
    segments (``motions``, node id -> the sides' motions; lower :func:`centre_disagreement`). Both
    nodes saw the same two bodies turn about one pivot; once one goes, the kept node's segments reach
    into the other's bending zone and its next fit may be worse than either of theirs
    (:func:`_part_fits` keeps whichever puts its centre nearer its pivot). A test's parts (a hidden
    part, a junction's collars) are not offered: they agree on a centre more closely than the
    segments, and place it worse (tuning seed 32)."""
    nodes, lost = skeleton.motion_nodes, set(losers)
    best = {}
    for i, j in pairs:
        if (i in lost) == (j in lost):
            continue
        keep = j if i in lost else i
        fitted = [k for k in (i, j) if nodes[k].id in motions and nodes[k].fit_residual is not None]
        if fitted:
            k = min(fitted, key=lambda k: nodes[k].fit_residual)
            best[int(boundaries[keep])] = motions[nodes[k].id]
    return best


def _coincident_losers(skeleton, radius: np.ndarray, boundaries: np.ndarray) -> list:
    """Indices into ``boundaries`` of the motion nodes to drop from ``skeleton`` (the final one, hinges
    placed by the bones): of each pair whose joint centres (fitted, else the barycenters), averaged over
    the frames, lie within :data:`_SAME_PIVOT` of the smaller of their contour radii, the one without a
    fit, else of the higher fit residual (the closest pairs first)."""
    nodes = skeleton.motion_nodes
    if len(nodes) < 2:
        return []
    centre = np.stack([node.joint_positions if node.joint_positions is not None else node.positions
                       for node in nodes])  # (M, frames, 3)
    gap = np.linalg.norm(centre[:, None] - centre[None], axis=3).mean(2)
    rho = radius[boundaries]
    first, second = np.triu_indices(len(nodes), k=1)
    close = gap[first, second] < _SAME_PIVOT * np.minimum(rho[first], rho[second])
    score = [(node.joint_positions is not None,
              -node.fit_residual if node.fit_residual is not None else -np.inf) for node in nodes]
    drop = set()
    for i, j in sorted(zip(first[close].tolist(), second[close].tolist()), key=lambda p: gap[p]):
        if i not in drop and j not in drop:
            drop.add(j if score[i] >= score[j] else i)
    return sorted(drop)


def _losers(skeleton, pairs, boundaries, contour_deviation) -> list:
    """Of each doubled pair, the node to drop: the one without a joint fit, else of lower deviation."""
    nodes = skeleton.motion_nodes
    drop = set()
    for i, j in pairs:
        if i in drop or j in drop:
            continue
        score_i = (nodes[i].joint_positions is not None, contour_deviation[boundaries[i]])
        score_j = (nodes[j].joint_positions is not None, contour_deviation[boundaries[j]])
        drop.add(j if score_i >= score_j else i)
    return sorted(drop)


def _noise_variance(deviation: np.ndarray, n_frames: int, ctx) -> float:
    """sigma^2, the per-coordinate variance of noise independent on every vertex and frame, from the
    rigid parts' L_d (:func:`_noise_floor`): a rigid edge's length varies by 2 sigma^2 under such noise
    (sigma^2 from each end, along the edge), and L_d (the variance measure) sums the squared departures
    from the mean over the frames, 2 sigma^2 (T - 1) in expectation (tuning seeds 213, 239, 269 with
    noise of 0.1% of the diagonal: 0.74-0.78 of the bench's sigma^2, the 10th percentile of per-vertex
    sums that scatter as chi^2 with a few tens of degrees of freedom; 0.70-0.74 with T for T - 1)."""
    return _noise_floor(deviation, ctx.weights, ctx.shared) / (2.0 * max(n_frames - 1, 1))


def _residual_floor(noise_variance: float, mass: float, frames: int) -> float:
    """The sum of squared residuals that noise of per-coordinate variance ``noise_variance`` leaves in
    the best rigid motions of points of total weight ``mass`` from the rest frame to ``frames`` test
    frames (:func:`_kabsch_errors`): the rest positions are frame 0, noisy themselves, so a point's
    residual in a moving frame is the sum of both frames' noise, 3 (sigma^2 + sigma^2) over its three
    coordinates, and frame 0's is none: 6 sigma^2 mass (frames - 1). (Counting 3 sigma^2 a point and
    frame, with frame 0 among them, took noise for signal: tuning seeds 200-299 with noise, 5 joints
    fewer, 3 extra nodes fewer.)"""
    return 6.0 * noise_variance * mass * max(frames - 1, 0)


def _noise_floor(deviation: np.ndarray, weights=None, shared=None) -> float:
    """The 10th percentile of L_d (weighted by ``weights`` if given): the rigid parts' L_d, that of
    the noise; kept in ``shared`` (:class:`_Shared`, optional) under ``deviation`` and ``weights`` by
    identity (the entry holds them), which every round's tests read."""
    key = (id(deviation), id(weights))
    if shared is not None and key in shared.noise_floors:
        return shared.noise_floors[key][2]
    floor = float(np.quantile(deviation, 0.1)) if weights is None else weighted_quantile(deviation, 0.1,
                                                                                         weights)
    if shared is not None:
        shared.noise_floors[key] = (deviation, weights, floor)
    return floor
