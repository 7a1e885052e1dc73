"""``extract``: the stages of the method composed, with one parameters dataclass.

The pipeline knows nothing of files or screens: arrays in, a result of arrays and small dataclasses out.
:func:`extract` checks the parameters, makes the working surface (:func:`kinskel.surface.working_surface`)
and the surface of the pieces the single-surface method runs on (:func:`kinskel.bodies.plan_pieces`),
runs the stages on it, carries the result back to the input's vertices in one place (:func:`_on_input`)
and joins the pieces into one skeleton per character (:func:`kinskel.bodies.join_pieces`).

Some stages run on each kept piece alone: the feature points (and with them the piece's diameter, the
unit of its persistence and smoothing) and the motion boundaries (a prominence is a fraction of the
piece's own range of deviation). The others run once on all kept pieces, because their result on a piece
depends on the others: the heat method's time step is set by the mean edge length of the whole mesh it
is solved on (after potpourri3d's intrinsic Delaunay flips, so it cannot be matched piece by piece), two
contour levels are one when no vertex of the kept surface lies between them, and the Reeb graph numbers
nodes and arcs over the whole surface, which numbers the skeleton's nodes, edges and segments.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from .animation import Animation, as_animation
from .articulations import articulations
from ._pieceplan import one_piece_plan
from .boundaries import motion_boundaries
from .deviation import edge_length_deviation, frame_changes, ring_pairs
from .errors import InputError
from .features import FeaturePoints, feature_points
from .joints import refine_joints
from .params import ExtractParams
from .reeb import ReebGraph, reeb_graph
from .repair import Repairs
from .simplify import (budget_deviation, budget_distance_field, carried_weights, cluster_deviation,
                       coarse_sweep, on_full_surface, profile_deviation, within_budget)
from .skeleton import Skeleton, embed
from .surface import Pieces, Surface, working_surface

__all__ = ["ExtractParams", "ExtractionResult", "extract", "STAGES"]

#: The stages of :func:`extract`, in order; its ``progress`` callback is called once after each.
STAGES = ("topology", "deviation", "features", "geodesic", "reeb", "boundaries", "embedding", "joints")


@dataclass
class ExtractionResult:
    """What :func:`extract` computed.

    Attributes
    ----------
    skeleton : Skeleton
    deviation : (n,) float64, L_d per vertex, by the measure of ``params.deviation``
    f : (n,) float64, geodesic distance to the nearest feature point of its piece on frame 0 (0 for a
        vertex in no face or on a piece left out)
    segments : (n,) int64, skeleton edge of each vertex (-1: a vertex in no face or on a piece left out)
    features : FeaturePoints (of every kept piece; the diameter is that of the largest)
    reeb : ReebGraph, on the repaired mesh, with its vertex indices those of the input
    boundaries : (B,) int64, contour indices (in ``reeb``) of the motion boundaries
    contour_deviation : (C,) float64, mean L_d of every contour of ``reeb``
    params : ExtractParams
    timings : dict, seconds per stage
    warnings : list of str
    input : dict, summary of the input animation
    repairs : Repairs, what :func:`kinskel.repair.repair_mesh` found and did
    pieces : Pieces, the connected pieces of the repaired mesh, which were analysed and what became of
        each (vertex_piece on the input's vertices)
    """

    skeleton: Skeleton
    deviation: np.ndarray
    f: np.ndarray
    segments: np.ndarray
    features: FeaturePoints
    reeb: ReebGraph
    boundaries: np.ndarray
    contour_deviation: np.ndarray
    params: ExtractParams
    timings: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    input: dict = field(default_factory=dict)
    repairs: Repairs = field(default_factory=Repairs)
    pieces: Pieces | None = None

    @property
    def feature_points(self) -> np.ndarray:
        """(k,) int64 vertex indices of the feature points."""
        return self.features.vertices


class _Clock:
    def __init__(self, progress=None):
        self.timings: dict[str, float] = {}
        self._last = time.perf_counter()
        self._progress = progress

    def lap(self, stage: str) -> None:
        now = time.perf_counter()
        self.timings[stage] = now - self._last
        self._last = now
        if self._progress is not None:
            self._progress(stage)


def extract(vertices, faces=None, params: ExtractParams | None = None, progress=None,
            **overrides) -> ExtractionResult:
    """Kinematic skeleton of a mesh animation (Tierny, Vandeborre & Daoudi, ICPR 2008).

    Parameters
    ----------
    vertices : (T, n, 3) float array, or an :class:`~kinskel.animation.Animation`
    faces : (m, 3) int array (not needed with an Animation)
    params : ExtractParams, optional
    progress : callable(stage_name), optional, called after each stage
    **overrides
        Fields of :class:`ExtractParams` to change, e.g. ``persistence=0.02``.

    Returns
    -------
    ExtractionResult

    Examples
    --------
    >>> import kinskel, kinskel.synth
    >>> anim = kinskel.synth.generate("snake", faces=4000, frames=8, seed=1)  # doctest: +SKIP
    >>> result = kinskel.extract(anim.vertices, anim.faces)                   # doctest: +SKIP
    >>> result.skeleton.counts()                                              # doctest: +SKIP
    """
    animation = as_animation(vertices, faces)
    params = _checked(params, overrides)
    clock = _Clock(progress)
    notes: list[str] = []
    surface = _surface(animation, params.min_piece_area)
    plan = _plan_pieces(surface)  # pieces grouped by how they move (kinskel.bodies)
    notes.extend(plan.notes)
    # above the vertex budget, the stages after L_d run on a simplified surface (kinskel.simplify)
    full = plan.analysed_surface
    kept, cluster = within_budget(full)
    weights = carried_weights(kept, cluster)  # the fits' sums stand for sums over the full surface
    clock.lap("topology")

    deviation = _deviation(surface, params, animation, notes)
    clock.lap("deviation")

    pieces, features, sources = _features(full, kept, params)
    clock.lap("features")

    f, f_full = budget_distance_field(full, kept, sources, params.geodesic)
    clock.lap("geodesic")

    diameter = np.array([found.diameter for found in features])
    spacing = max(params.contour_spacing * kept.mean_edge_length, 1e-12)
    reeb = reeb_graph(kept, f, spacing=spacing, fold_maxima=params.fold_maxima,
                      persistence=params.persistence * diameter[kept.pieces.vertex_piece])
    clock.lap("reeb")

    kept_deviation = budget_deviation(full, kept, cluster, deviation, params.deviation,
                                      params.deviation_rings)
    contour_deviation = reeb.contours.mean(kept.rest, kept_deviation)
    still = 1e-12 * max(animation.bbox_diagonal, 1e-30) ** 2
    # the profiles read the full surface's L_d, the articulation tests the kept one's (kinskel.simplify)
    profile = profile_deviation(full, kept, deviation, kept_deviation)
    profile_means = contour_deviation if profile is kept_deviation else reeb.contours.mean(kept.rest, profile)
    boundaries = _boundaries(reeb, profile_means, kept, profile, diameter, still, params)
    # the joint fits pick rigid vertices by the input's L_d (kinskel.simplify.cluster_deviation)
    fit_deviation = kept_deviation if kept is full else cluster_deviation(full, kept, cluster, deviation)
    clock.lap("boundaries")

    if f_full is not None and kept is not full:  # the embedding and joint fits on every vertex
        reeb, f = on_full_surface(full, kept, cluster, reeb, f_full)
        kept, weights = full, None
        kept_deviation = fit_deviation = deviation[kept.parent_vertex(np.arange(kept.n_vertices))]
    vertex_piece = kept.piece_id(kept.pieces.vertex_piece)
    tests = params.refine_joints and params.articulations and kept.n_frames > 1
    if not tests:  # the articulation tests embed every skeleton they try, this one first
        skeleton, segments = embed(reeb, boundaries, kept, f, vertex_piece)
    clock.lap("embedding")

    if tests:
        skeleton, segments, boundaries = articulations(reeb, boundaries, kept, f, kept_deviation,
                                                       contour_deviation, vertex_piece,
                                                       min_angle=params.min_bend, weights=weights,
                                                       fit_deviation=fit_deviation)
    elif params.refine_joints:
        skeleton = refine_joints(skeleton, segments, kept.positions, f, weights=weights, faces=kept.faces)
    clock.lap("joints")

    result = _on_input(surface, kept, pieces, features, ExtractionResult(
        skeleton, deviation, f, segments, None, reeb, boundaries, contour_deviation, params, clock.timings,
        notes, animation.summary(), surface.repairs))
    if not plan.trivial:
        from .bodies import join_pieces

        result = join_pieces(plan, result, params.min_bend)
    for note in result.warnings:
        warnings.warn(f"{animation.source}: {note}", stacklevel=2)
    return result


def _plan_pieces(surface: Surface):
    """:func:`kinskel.bodies.plan_pieces`, that module imported only when there are pieces to group."""
    plan = one_piece_plan(surface)
    if plan is None:
        from .bodies import plan_pieces

        plan = plan_pieces(surface)
    return plan


def _features(full: Surface, kept: Surface, params: ExtractParams):
    """Every kept piece (the kept surface itself when it is one piece), its feature points, and all
    their vertices in the kept surface's numbering (the geodesic sources)."""
    pieces = [kept.piece(k) for k in range(kept.pieces.n_pieces)] if kept.pieces.n_pieces > 1 else [kept]
    features = [feature_points(piece, radius=params.feature_radius, tolerance=params.feature_tolerance,
                               sweep=None if kept is full else coarse_sweep(full, kept, k))
                for k, piece in enumerate(pieces)]  # a loop over the (few) kept pieces
    sources = np.concatenate([found.vertices if piece is kept else piece.parent_vertex(found.vertices)
                              for piece, found in zip(pieces, features)])
    return pieces, features, sources

def _checked(params: ExtractParams | None, overrides: dict) -> ExtractParams:
    """The parameters with ``overrides`` applied (ExtractParams checks every value as it enters)."""
    params = params or ExtractParams()
    if overrides:
        params = ExtractParams(**{**params.to_dict(), **overrides})
    return params


def _surface(animation: Animation, min_piece_area: float) -> Surface:
    """The working surface of the animation; an error when the repair leaves no face."""
    surface = working_surface(animation.vertices, animation.faces, min_piece_area, animation.edges,
                              animation.face_edges)
    if surface.n_faces == 0:
        raise InputError(f"{animation.source}: no face is left to work on after repair "
                         f"({surface.repairs.describe()})")
    return surface


def _deviation(surface: Surface, params: ExtractParams, animation: Animation, notes: list) -> np.ndarray:
    """L_d on every vertex of the working surface; notes when the animation shows too little motion."""
    if animation.n_frames < 2:
        notes.append("a single frame has no motion: the skeleton is the topological one alone")
    edges = surface.edges
    pairs = ring_pairs(edges, surface.n_vertices, params.deviation_rings) if params.deviation_rings > 1 \
        else edges
    # one pass over the frames gives L_d and the changes between frames when both are on the edges
    deviation, *more = edge_length_deviation(surface.positions, pairs, surface.n_vertices,
                                             measure=params.deviation, changes=pairs is edges)
    if animation.n_frames >= 2 and not np.any(deviation > 1e-12 * max(animation.bbox_diagonal, 1e-30) ** 2):
        notes.append("the animation has no non-rigid motion: the skeleton is the topological one alone")
    elif animation.n_frames >= 3:
        changes = more[1] if pairs is edges else frame_changes(surface.positions, edges)
        note = _few_moving_frames(changes, animation.bbox_diagonal)
        if note:
            notes.append(note)
    return deviation


def _few_moving_frames(changes: np.ndarray, diagonal: float, fraction: float = 0.25) -> str | None:
    """A warning when the mesh bends in fewer than ``fraction`` of the steps between frames (an RMS edge
    length change above 1e-6 of the diagonal): only the articulations that bend in them can be found."""
    moving = np.flatnonzero(changes > 1e-6 * diagonal)
    if len(moving) == 0 or len(moving) >= fraction * len(changes):
        return None
    return (f"the mesh bends in only {len(moving)} of {len(changes)} steps between frames (from frame "
            f"{moving[0]} to {moving[-1] + 1}): articulations that do not bend there cannot be found")


def _boundaries(reeb: ReebGraph, contour_deviation, kept: Surface, deviation, diameter, still: float,
                params: ExtractParams) -> np.ndarray:
    """Motion boundaries of every kept piece on its own, along its own arcs: a prominence is a fraction
    of the range of contour deviation over the piece, the smoothing a fraction of its diameter, and a
    piece whose L_d stays below ``still`` (a rigid eye) has none."""
    vertex_piece = kept.pieces.vertex_piece
    arc_piece = vertex_piece[reeb.node_vertex[reeb.arcs[:, 0]]]
    largest = np.zeros(kept.pieces.n_pieces)
    np.maximum.at(largest, vertex_piece, deviation)
    found = [np.zeros(0, dtype=np.int64)]
    for piece in range(kept.pieces.n_pieces):  # a loop over the kept pieces
        if kept.pieces.n_pieces > 1 and not largest[piece] > still:
            continue
        found.append(motion_boundaries(reeb, contour_deviation, diameter[piece],
                                       prominence=params.boundary_prominence,
                                       smoothing=params.boundary_smoothing,
                                       arcs=np.flatnonzero(arc_piece == piece)))
    boundaries = np.concatenate(found)
    return boundaries[np.lexsort((reeb.contour_f[boundaries], reeb.contour_arc[boundaries]))]


def _on_input(surface: Surface, kept: Surface, pieces: list, features: list,
              result: ExtractionResult) -> ExtractionResult:
    """The result on the input's vertices: the one place that renumbers (a copy of a split vertex is at
    the same place as its original, so contours and barycenters do not change)."""
    origin = kept.origin
    diameter = np.zeros(surface.pieces.n_pieces)
    diameter[kept.piece_id(np.arange(len(features)))] = [found.diameter for found in features]
    largest = features[0]
    found = FeaturePoints(np.concatenate([piece.origin[p.vertices] for piece, p in zip(pieces, features)]),
                          pieces[0].origin[largest.diameter_ends], largest.diameter)
    reeb = result.reeb
    on_input = replace(reeb, node_vertex=origin[reeb.node_vertex],
                       vertex_arc=kept.to_input(reeb.vertex_arc, -1),
                       contours=reeb.contours.renumbered(origin),
                       node_contours=reeb.node_contours.renumbered(origin))
    report = replace(surface.pieces, vertex_piece=surface.to_input(surface.pieces.vertex_piece, -1),
                     diameter=diameter)
    return replace(result, skeleton=result.skeleton.renumbered(origin), deviation=surface.to_input(result.deviation),
                   f=kept.to_input(result.f, 0.0), segments=kept.to_input(result.segments, -1),
                   features=found, reeb=on_input, pieces=report)
