"""``extract``: the stages of the method composed, with one parameters dataclass.

The pipeline knows nothing of files or screens: arrays in, a result of arrays and small dataclasses out.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import asdict, dataclass, field

import numpy as np

from .animation import Animation, as_animation
from .boundaries import motion_boundaries
from .deviation import edge_length_deviation
from .features import FeaturePoints, feature_points
from .geodesic import HeatGeodesics, dijkstra_distances, edge_graph
from .reeb import ReebGraph, reeb_graph
from .skeleton import Skeleton, embed

__all__ = ["ExtractParams", "ExtractionResult", "extract"]


@dataclass
class ExtractParams:
    """Parameters of :func:`extract`. Lengths are fractions of the geodesic diameter of frame 0, so
    that they mean the same at every scale and mesh resolution; the defaults work on ../shared/data.

    Attributes
    ----------
    feature_radius : float
        A feature point is the farthest point of a geodesic ball of this radius (see
        :func:`kinskel.features.feature_points`).
    feature_tolerance : float
        How far apart the maxima of the two diameter maps may be and still mark one tip.
    geodesic : {"heat", "dijkstra"}
        Method for f. The heat method (default) gives round level lines; edge-path distances overestimate
        and give polygonal ones (see ``bench/geodesic_methods.py``).
    contour_spacing : float
        Spacing of the contours along the arcs, in mean edge lengths of frame 0: the resolution at which
        motion boundaries are looked for.
    persistence : float
        Leaf arcs and loops of the Reeb graph shorter than this (in f) are noise and are folded away.
    boundary_prominence : float
        A motion boundary's peak of mean L_d must stand out by this fraction of the range of contour
        means (see :func:`kinskel.boundaries.motion_boundaries`).
    fold_maxima : bool
        Fold the Reeb graph's leaves that end at a maximum of f: every tip of the shape is a feature
        point, hence a minimum of f, so a maximum is only where the fronts from several tips die out.
    refine_joints : bool
        Fit a joint centre to every motion node from the rigid motions of the two segments it joins and
        store it as the node's ``joint_positions`` (see :mod:`kinskel.joints`); the contour
        barycenters stay in ``positions``.
    """

    feature_radius: float = 0.03
    feature_tolerance: float = 0.15
    geodesic: str = "heat"
    contour_spacing: float = 0.5
    persistence: float = 0.01
    boundary_prominence: float = 0.1
    fold_maxima: bool = True
    refine_joints: bool = True

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class ExtractionResult:
    """What :func:`extract` computed.

    Attributes
    ----------
    skeleton : Skeleton
    deviation : (n,) float64, L_d per vertex (paper Eq. 1)
    f : (n,) float64, geodesic distance to the nearest feature point on frame 0
    segments : (n,) int64, skeleton edge of each vertex (-1: a vertex in no face)
    features : FeaturePoints
    reeb : ReebGraph
    boundaries : (B,) int64, contour indices (in ``reeb``) of the motion boundaries
    contour_deviation : (C,) float64, mean L_d of every contour of ``reeb``
    params : ExtractParams
    timings : dict, seconds per stage
    warnings : list of str
    input : dict, summary of the input animation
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
    params = params or ExtractParams()
    if overrides:
        params = ExtractParams(**{**params.to_dict(), **overrides})
    if params.geodesic not in ("heat", "dijkstra"):
        raise ValueError(f"geodesic must be 'heat' or 'dijkstra', not {params.geodesic!r}")
    clock = _Clock(progress)
    notes: list[str] = []
    rest = animation.rest
    edges = animation.edges
    clock.lap("topology")

    if animation.n_frames < 2:
        notes.append("a single frame has no motion: the skeleton is the topological one alone")
    deviation, _ = edge_length_deviation(animation.vertices, edges, animation.n_vertices)
    if animation.n_frames >= 2 and not np.any(deviation > 1e-12 * max(animation.bbox_diagonal, 1e-30) ** 2):
        notes.append("the animation has no non-rigid motion: the skeleton is the topological one alone")
    clock.lap("deviation")

    graph = edge_graph(rest, edges, animation.n_vertices)
    start = int(animation.faces[0, 0])
    features = feature_points(rest, edges, graph, radius=params.feature_radius,
                              tolerance=params.feature_tolerance, start=start)
    clock.lap("features")

    if params.geodesic == "heat":
        f = HeatGeodesics(rest, animation.faces).distances(features.vertices)
    else:
        f = dijkstra_distances(graph, features.vertices, min_only=True)
    f = np.where(np.isfinite(f), f, np.nan)
    if np.isnan(f).any():
        # Pieces of the mesh that no feature point reaches keep their own edge-path distance field.
        other = np.isnan(f)
        f[other] = dijkstra_distances(graph, np.flatnonzero(other)[:1], min_only=True)[other]
        f = np.nan_to_num(f, nan=0.0, posinf=0.0)
    f = np.maximum(f, 0.0)
    clock.lap("geodesic")

    mean_edge = float(np.linalg.norm(rest[edges[:, 0]] - rest[edges[:, 1]], axis=1).mean())
    spacing = max(params.contour_spacing * mean_edge, 1e-12)
    levels = np.arange(spacing * 0.5, f.max(), spacing)
    reeb = reeb_graph(animation.faces, f, levels=levels,
                      persistence=params.persistence * features.diameter,
                      fold_maxima=params.fold_maxima)
    clock.lap("reeb")

    contour_deviation = reeb.contours.mean(rest, deviation)
    boundaries = motion_boundaries(reeb, contour_deviation, prominence=params.boundary_prominence)
    clock.lap("boundaries")

    skeleton, segments = embed(reeb, boundaries, animation.vertices, f)
    clock.lap("embedding")

    if params.refine_joints:
        from .joints import refine_joints
        refine_joints(skeleton, segments, animation.vertices, f)
    clock.lap("joints")

    for note in notes:
        warnings.warn(f"{animation.source}: {note}", stacklevel=2)
    return ExtractionResult(skeleton, deviation, f, segments, features, reeb, boundaries,
                            contour_deviation, params, clock.timings, notes, animation.summary())
