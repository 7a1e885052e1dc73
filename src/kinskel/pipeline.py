"""``extract``: the stages of the method composed, with one parameters dataclass.

The pipeline knows nothing of files or screens: arrays in, a result of arrays and small dataclasses out.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from .animation import Animation, as_animation, mesh_edges
from .boundaries import motion_boundaries
from .deviation import edge_length_deviation, frame_changes, ring_pairs
from .errors import InputError
from .features import FeaturePoints, feature_points
from .geodesic import HeatGeodesics, dijkstra_distances, edge_graph
from .params import ExtractParams
from .reeb import ContourSet, ReebGraph, reeb_graph
from .repair import Pieces, RepairedMesh, Repairs, mesh_pieces, repair_mesh
from .skeleton import Skeleton, embed

__all__ = ["ExtractParams", "ExtractionResult", "extract", "STAGES"]

#: The stages of :func:`extract`, in order; its ``progress`` callback is called once after each.
STAGES = ("topology", "deviation", "features", "geodesic", "reeb", "boundaries", "embedding", "joints")


@dataclass
class ExtractionResult:
    """What :func:`extract` computed.

    Attributes
    ----------
    skeleton : Skeleton
    deviation : (n,) float64, L_d per vertex (paper Eq. 1)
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
    pieces : Pieces, the connected pieces of the repaired mesh and which were analysed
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
    params = params or ExtractParams()
    if overrides:
        params = ExtractParams(**{**params.to_dict(), **overrides})
    if params.geodesic not in ("heat", "dijkstra"):
        raise ValueError(f"geodesic must be 'heat' or 'dijkstra', not {params.geodesic!r}")
    if params.deviation not in ("variance", "paper"):
        raise ValueError(f"deviation must be 'variance' or 'paper', not {params.deviation!r}")
    clock = _Clock(progress)
    notes: list[str] = []
    mesh = repair_mesh(animation.vertices, animation.faces, animation.edges, animation.face_edges)
    if len(mesh.faces) == 0:
        raise InputError(f"{animation.source}: no face is left to work on after repair "
                         f"({mesh.repairs.describe()})")
    if mesh.repairs.changed:
        positions = mesh.positions(animation.vertices)
        faces = mesh.faces
        edges = mesh_edges(faces)[0]
    else:
        positions, faces, edges = animation.vertices, animation.faces, animation.edges
    n = positions.shape[1]
    rest = positions[0].astype(np.float64)
    pieces = mesh_pieces(faces, mesh.face_area, n, params.min_piece_area, edges)
    kept_piece = np.flatnonzero(pieces.kept)
    if pieces.n_kept < pieces.n_pieces:
        faces = faces[pieces.kept[pieces.vertex_piece[faces[:, 0]]]]
        notes.append(pieces.describe())
    clock.lap("topology")

    if animation.n_frames < 2:
        notes.append("a single frame has no motion: the skeleton is the topological one alone")
    pairs = ring_pairs(edges, n, params.deviation_rings) if params.deviation_rings > 1 else edges
    deviation, _ = edge_length_deviation(positions, pairs, n, measure=params.deviation)
    if animation.n_frames >= 2 and not np.any(deviation > 1e-12 * max(animation.bbox_diagonal, 1e-30) ** 2):
        notes.append("the animation has no non-rigid motion: the skeleton is the topological one alone")
    elif animation.n_frames >= 3:
        note = _few_moving_frames(frame_changes(positions, edges), animation.bbox_diagonal)
        if note:
            notes.append(note)
    clock.lap("deviation")

    graph = edge_graph(rest, edges, n)
    features, piece_features = _feature_points(rest, edges, graph, faces, pieces, kept_piece, params)
    clock.lap("features")

    f = _distance_field(rest, faces, graph, features.vertices, pieces, params.geodesic)
    clock.lap("geodesic")

    kept_edges = edges if pieces.n_kept == pieces.n_pieces else \
        edges[pieces.kept[pieces.vertex_piece[edges[:, 0]]]]
    mean_edge = float(np.linalg.norm(rest[kept_edges[:, 0]] - rest[kept_edges[:, 1]], axis=1).mean())
    spacing = max(params.contour_spacing * mean_edge, 1e-12)
    levels = np.arange(spacing * 0.5, f.max(), spacing)
    persistence = params.persistence * pieces.diameter[np.maximum(pieces.vertex_piece, 0)]
    reeb = reeb_graph(faces, f, levels=levels, persistence=persistence, fold_maxima=params.fold_maxima)
    clock.lap("reeb")

    contour_deviation = reeb.contours.mean(rest, deviation)
    boundaries = _motion_boundaries(reeb, contour_deviation, pieces, deviation,
                                    1e-12 * max(animation.bbox_diagonal, 1e-30) ** 2,
                                    params.boundary_prominence, params.boundary_smoothing / spacing)
    clock.lap("boundaries")

    skeleton, segments = embed(reeb, boundaries, positions, f, vertex_piece=pieces.vertex_piece,
                               faces=faces)
    clock.lap("embedding")

    if params.refine_joints:
        from .joints import refine_joints
        refine_joints(skeleton, segments, positions, f)
    clock.lap("joints")

    if mesh.repairs.changed:
        deviation, f, segments = (mesh.to_input(a) for a in (deviation, f, segments))
        reeb = _reeb_on_input(reeb, mesh)
        pieces.vertex_piece = mesh.to_input(pieces.vertex_piece)
        for node in skeleton.nodes:
            if node.vertex is not None:
                node.vertex = int(mesh.origin[node.vertex])
        features = FeaturePoints(mesh.origin[features.vertices], mesh.origin[features.diameter_ends],
                                 features.diameter)
    for note in notes:
        warnings.warn(f"{animation.source}: {note}", stacklevel=2)
    return ExtractionResult(skeleton, deviation, f, segments, features, reeb, boundaries,
                            contour_deviation, params, clock.timings, notes, animation.summary(),
                            mesh.repairs, pieces)


def _feature_points(rest, edges, graph, faces, pieces: Pieces, kept_piece, params: ExtractParams):
    """Feature points of every kept piece (largest first); sets ``pieces.diameter``."""
    first_face = np.full(pieces.n_pieces, len(faces), dtype=np.int64)
    np.minimum.at(first_face, pieces.vertex_piece[faces[:, 0]], np.arange(len(faces)))
    per_piece = []
    for piece in kept_piece:  # a loop over the (few) kept pieces
        found = feature_points(rest, edges, graph, radius=params.feature_radius,
                               tolerance=params.feature_tolerance, start=int(faces[first_face[piece], 0]))
        pieces.diameter[piece] = found.diameter
        per_piece.append(found)
    largest = per_piece[0]
    if len(per_piece) == 1:
        return largest, per_piece
    vertices = np.concatenate([p.vertices for p in per_piece])
    return FeaturePoints(vertices, largest.diameter_ends, largest.diameter), per_piece


def _distance_field(rest, faces, graph, sources, pieces: Pieces, method: str) -> np.ndarray:
    """f: distance to the nearest feature point of the same piece; 0 off the kept pieces.

    The heat method runs once on the kept faces (vertices in no kept face are left out of its mesh). Its
    Poisson step fixes f only up to one constant per connected piece, and potpourri3d shifts the whole
    mesh by one (the mean over all sources), so every piece is shifted to make the mean of f over its own
    feature points 0, as it is for a piece alone; the pieces share no edge, so nothing else leaks
    between them.
    """
    n = len(rest)
    used = np.zeros(n, dtype=bool)
    used[faces.ravel()] = True
    f = np.zeros(n)
    if method == "heat":
        if used.all():
            f = HeatGeodesics(rest, faces).distances(sources)
        else:
            local = np.cumsum(used) - 1
            f[used] = HeatGeodesics(rest[used], local[faces]).distances(local[sources])
    else:
        f = dijkstra_distances(graph, sources, min_only=True)
    bad = used & ~np.isfinite(f)
    if bad.any():  # the heat method failed somewhere: edge-path distances there
        f[bad] = dijkstra_distances(graph, sources, min_only=True)[bad]
    f = np.where(used & np.isfinite(f), f, 0.0)
    if pieces.n_kept > 1 and method == "heat":
        source_piece = pieces.vertex_piece[sources]
        count = np.bincount(source_piece, minlength=pieces.n_pieces)
        shift = np.bincount(source_piece, f[sources], minlength=pieces.n_pieces) / np.maximum(count, 1)
        f = np.where(used, f - shift[np.maximum(pieces.vertex_piece, 0)], 0.0)
    return np.maximum(f, 0.0)


def _few_moving_frames(changes: np.ndarray, diagonal: float, fraction: float = 0.25) -> str | None:
    """A warning when the mesh bends in fewer than ``fraction`` of the steps between frames (an RMS edge
    length change above 1e-6 of the diagonal): only the articulations that bend in them can be found."""
    moving = np.flatnonzero(changes > 1e-6 * diagonal)
    if len(moving) == 0 or len(moving) >= fraction * len(changes):
        return None
    return (f"the mesh bends in only {len(moving)} of {len(changes)} steps between frames (from frame "
            f"{moving[0]} to {moving[-1] + 1}): articulations that do not bend there cannot be found")


def _motion_boundaries(reeb: ReebGraph, contour_deviation, pieces: Pieces, deviation, still: float,
                       prominence: float, smoothing: float) -> np.ndarray:
    """Motion boundaries of every kept piece on its own: a prominence is a fraction of the range of
    contour deviation over the piece, the smoothing (per unit of f, times the piece's diameter) is
    that piece's, and a piece whose L_d stays below ``still`` (a rigid eye) has none.
    """
    if pieces.n_kept == 1:
        return motion_boundaries(reeb, contour_deviation, prominence=prominence,
                                 smoothing=smoothing * pieces.diameter[0])
    from dataclasses import replace

    arc_piece = pieces.vertex_piece[reeb.node_vertex[reeb.arcs[:, 0]]]
    contour_piece = np.where(reeb.contour_arc >= 0, arc_piece[np.maximum(reeb.contour_arc, 0)], -1)
    largest = np.zeros(pieces.n_pieces)
    on_piece = pieces.vertex_piece >= 0
    np.maximum.at(largest, pieces.vertex_piece[on_piece], deviation[on_piece])
    found = [np.zeros(0, dtype=np.int64)]
    for piece in np.flatnonzero(pieces.kept & (largest > still)):  # a loop over the kept pieces
        alone = replace(reeb, contour_arc=np.where(contour_piece == piece, reeb.contour_arc, -1))
        found.append(motion_boundaries(alone, contour_deviation, prominence=prominence,
                                       smoothing=smoothing * pieces.diameter[piece]))
    boundaries = np.concatenate(found)
    return boundaries[np.lexsort((reeb.contour_f[boundaries], reeb.contour_arc[boundaries]))]


def _reeb_on_input(reeb: ReebGraph, mesh: RepairedMesh) -> ReebGraph:
    """The Reeb graph with its vertex indices those of the input mesh (a copy of a split vertex is at
    the same place as its original, so contours and barycenters do not change)."""
    from dataclasses import replace

    origin = mesh.origin

    def contours(c: ContourSet) -> ContourSet:
        return replace(c, a1=origin[c.a1], b1=origin[c.b1], a2=origin[c.a2], b2=origin[c.b2])

    return replace(reeb, node_vertex=origin[reeb.node_vertex], vertex_arc=mesh.to_input(reeb.vertex_arc),
                   contours=contours(reeb.contours), node_contours=contours(reeb.node_contours))
