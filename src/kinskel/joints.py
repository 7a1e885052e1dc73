"""Joint centres: the point that the rigid motions of the two segments at a motion node share.

A motion node sits on a contour (a motion boundary) between two surface segments that each move almost
rigidly. The contour's barycenter is not the articulation's pivot: on a bent limb the contour is not a
planar cross-section through it. The pivot is the point that both segments' rigid motions carry to the
same place in every frame, a least-squares problem (as motion-capture tools estimate joint centres;
Kirk, O'Brien & Forsyth, CVPR 2005, the paper's ref. [3]):

1. for each of the two segments, the rigid transform (R_t, t_t) from frame 0 to frame t is fitted to
   the segment's vertices that lie away from its ends (the bending zones), by a Kabsch fit batched over
   the frames, refitted once on the vertices that follow it best (trimmed least squares); a final
   skeleton's joints are fitted again on the vertices nearer the joint than any other, its own bending
   zone included (a wide blend drags a short segment's surface toward the next joint's bones);
2. the centre c (frame-0 coordinates) solves ``(R1_t - R2_t) c = t2_t - t1_t`` stacked over the frames
   in least squares, in the subspace the motion determines; a hinge leaves c free along its axis, where
   it keeps the contour barycenter c0's coordinate;
3. the joint position in frame t is the mean of ``R1_t c + t1_t`` and ``R2_t c + t2_t``.

A centre that lands far from its contour (a segment that is not rigid, a missed articulation inside
it, too little relative motion) is rejected and the node keeps only its barycenter.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from ._fits import batches, kabsch_rotations
from .geometry import _cross, components, kabsch_sums, point_major, row_norms, sorted_unique

__all__ = ["joint_centre", "refine_joints", "rotation_range", "rotation_noise", "free_direction",
           "limb_anchor", "chord_anchor", "LimbAnchors", "Chords", "zone_vertices"]


_FRAMES_PER_BLOCK = 256


class _Points:
    """Points ``index`` of an animation: at rest ``rest`` (k, 3) and in every frame of ``vertices`` (T, n,
    3) as float64, gathered once when one block of :data:`_FRAMES_PER_BLOCK` frames holds the animation,
    else a block at a time each time they are read (no (T, k, 3) copy of a long animation).

    A gathered block is held point-major, (k, block, 3) in memory (``by_point``): a fit's matrix product
    and a point's residual over the frames then read it without a transposed copy. ``weights`` (k,),
    optional: what each point stands for in a fit (:func:`weighted_quantile`)."""

    def __init__(self, rest: np.ndarray, vertices: np.ndarray, index: np.ndarray, by_point=None,
                 weights: np.ndarray | None = None):
        self.index, self.rest, self.vertices, self.weights = index, rest, vertices, weights
        if by_point is None and len(vertices) <= _FRAMES_PER_BLOCK:
            by_point = _gather(vertices, index)
        self._by_point = by_point

    def blocks(self):
        """The points in every frame, as (block, k, 3) float64 arrays (views of (k, block, 3) ones) in
        the order of the frames."""
        for by_point in self._point_blocks():
            yield by_point.transpose(1, 0, 2)

    def _point_blocks(self):
        """The (k, block, 3) float64 arrays of :meth:`blocks`."""
        if self._by_point is not None:
            yield self._by_point
            return
        for begin in range(0, len(self.vertices), _FRAMES_PER_BLOCK):  # blocks of frames, not frames
            yield _gather(self.vertices[begin:begin + _FRAMES_PER_BLOCK], self.index)

    def subset(self, keep: np.ndarray) -> "_Points":
        """The points ``keep`` ((k,) bool) of these."""
        return _Points(self.rest[keep], self.vertices, self.index[keep],
                       None if self._by_point is None else self._by_point[keep],
                       None if self.weights is None else self.weights[keep])


def _gather(vertices: np.ndarray, index: np.ndarray) -> np.ndarray:
    """(k, T, 3) float64: the vertices ``index`` (k,) of every frame of ``vertices`` (T, n, 3), point-major."""
    return np.take(vertices, index, axis=1).astype(np.float64).transpose(1, 0, 2).copy()


def _fit(points: _Points):
    """:func:`rigid_motions` of ``points`` from their rest positions to every frame."""
    return _fit_many([points])[0]


def _fit_many(point_sets: list) -> list:
    """:func:`_fit` of every ``_Points`` of ``point_sets``: ``[(R (T, 3, 3), t (T, 3)), ...]``, the
    rotations of all sets and frames found in batches (:func:`kinskel._fits.kabsch_rotations` is
    vectorised over its matrices, where an SVD costs the same for each) of up to
    :data:`kinskel._fits.BATCH` matrices (a long animation's sets are fitted one by one)."""
    return [fit for group in batches([len(points.vertices) for points in point_sets])
            for fit in _fit_batch([point_sets[k] for k in group])]


def _fit_batch(point_sets: list) -> list:
    """:func:`_fit_many` of a few point sets, all their rotations in one call."""
    sums = [[kabsch_sums(points.rest, block, points.weights) for block in points.blocks()]
            for points in point_sets]
    H = [h for per_set in sums for h, _, _ in per_set]
    R = np.split(kabsch_rotations(np.concatenate(H)), np.cumsum([len(h) for h in H])[:-1])
    fits, k = [], 0
    for per_set in sums:  # a loop over the point sets and their blocks of frames
        rotations = R[k:k + len(per_set)]
        trans = [q0 - np.matmul(r, p0) for r, (_, q0, p0) in zip(rotations, per_set)]
        fits.append((np.concatenate(rotations), np.concatenate(trans)))
        k += len(per_set)
    return fits


def _point_residuals(points: _Points, R: np.ndarray, trans: np.ndarray) -> np.ndarray:
    """(k,) mean squared distance of each point to its image under the motions ``R`` (T, 3, 3), ``trans``
    (T, 3)."""
    residual = np.zeros(len(points.index))
    begin = 0
    for block in points._point_blocks():  # blocks of frames: no (T, n, 3) temporaries
        span = slice(begin, begin + block.shape[1])
        # the images in every frame of the block in one matrix product, (k, 3) @ (3, block * 3), and
        # the squares summed in place: a few passes over one (k, block, 3) array
        error = (points.rest @ R[span].transpose(2, 0, 1).reshape(3, -1)).reshape(block.shape)
        error += trans[span]
        error -= block
        error *= error
        residual += error.reshape(len(error), -1).sum(axis=1)
        begin += block.shape[1]
    return residual / max(begin, 1)


def _residuals(rest, vertices, index, R, trans) -> np.ndarray:
    """(len(index),) mean squared distance of each point to its image under the motions."""
    return _point_residuals(_Points(rest[index], vertices, index), R, trans)


def _robust_motions(rest, vertices, index, keep: float = 0.7, with_noise: bool = False, by_point=None):
    """Rigid motions of the points ``index`` fitted twice: on all of them, then on the ``keep``
    fraction that fit best. ``rest`` (n, 3), ``vertices`` (T, n, 3); ``by_point``, optional, the same
    frames point-major (n, T, 3) (:func:`kinskel.geometry.point_major`), to gather from.

    With ``with_noise``, also the rotation's standard error (radians, :func:`rotation_noise`)."""
    return _robust_motions_many(rest, vertices, [index], keep, with_noise, by_point)[0]


def _robust_motions_many(rest, vertices, indexes: list, keep: float = 0.7, with_noise: bool = False,
                         by_point=None, weights: np.ndarray | None = None) -> list:
    """:func:`_robust_motions` of every point set of ``indexes`` (a list of (k,) int), each round of
    fits of all the sets in one batch of rotations (:func:`_fit_many`); ``weights`` (n,), optional,
    what each vertex stands for (:func:`weighted_quantile`)."""
    if not indexes:
        return []
    from ._pointfits import robust_fits, trimmed_fits

    if by_point is not None:  # the same fits with less bookkeeping per set
        return robust_fits(rest, by_point, indexes, keep, with_noise, weights)
    points = [_Points(rest[index], vertices, index, None, None if weights is None else weights[index])
              for index in indexes]
    return trimmed_fits(points, _fit_many, _point_residuals, keep, with_noise)


class RigidFits:
    """:func:`_robust_motions` of point sets of one animation, each set fitted once.

    The tests of :mod:`kinskel.articulations` and every round's :func:`refine_joints` fit the same
    sides again and again (a node whose neighbourhood a round left alone); a fit is a pure function of
    its points, so the second request returns the first one's arrays (which no caller changes). Sets
    known ahead (:meth:`prefetch`) are fitted together, their rotations in one batch.

    Parameters
    ----------
    vertices : (T, n, 3) float, the animation (in its own precision: not copied)
    by_point : (n, T, 3), optional, the same frames point-major (:func:`kinskel.geometry.point_major`),
        where another user holds that copy already (used when T is at most :data:`_FRAMES_PER_BLOCK`)
    weights : (n,) float, optional, what each vertex stands for in every fit (:func:`weighted_quantile`)
    """

    def __init__(self, vertices: np.ndarray, by_point: np.ndarray | None = None,
                 weights: np.ndarray | None = None):
        self.vertices = np.asarray(vertices)
        self.weights = weights
        self.rest = self.vertices[0].astype(np.float64)
        if by_point is None or by_point.shape[1] > _FRAMES_PER_BLOCK:
            by_point = point_major(self.vertices, max_frames=_FRAMES_PER_BLOCK)
        self._by_point = by_point
        self._fits: dict = {}
        self.centres: dict = {}  # :meth:`LimbAnchors.centre`'s, for the skeletons that reuse these fits
        self._relative: dict = {}  # :meth:`relative`'s answers
        self.radii: dict = {}  # the contour radii of refine_joints' nodes (:func:`_contour_radius`)

    @property
    def by_point(self):
        """The frames point-major, (n, T, 3) in their own precision, or None for a long or large
        animation (:func:`kinskel.geometry.point_major`)."""
        return self._by_point

    def motions(self, index: np.ndarray, with_noise: bool = False):
        """``(R (T, 3, 3), t (T, 3))`` of the points ``index`` (k,) int, and with ``with_noise`` the
        rotation's standard error: :func:`_robust_motions` with its defaults."""
        index = np.asarray(index, dtype=np.int64)
        self.prefetch([index], with_noise)
        fit = self._fits[index.tobytes()]
        return fit if with_noise else fit[:2]

    def relative(self, R1, t1, R2, t2, c: np.ndarray) -> tuple[float, float]:
        """``(rotation_range(R1, R2), centre_disagreement(R1, t1, R2, t2, c))`` of two motions, kept
        under the motions (by identity: the entry holds them, so no other array takes their ids) and
        ``c`` (by value): every round's skeleton measures its unchanged nodes again."""
        key = (id(R1), id(t1), id(R2), id(t2), np.asarray(c, dtype=np.float64).tobytes())
        if key not in self._relative:
            self._relative[key] = ((R1, t1, R2, t2), rotation_range(R1, R2),
                                   centre_disagreement(R1, t1, R2, t2, c))
        return self._relative[key][1:]

    def least_disagreement(self, R1, t1, R2, t2, reach: float) -> float:
        """:func:`least_disagreement` of two motions, its terms kept under the motions (by identity, as
        :meth:`relative` keeps its answers): every round's tests offer their nodes the same parts."""
        key = ("least", id(R1), id(t1), id(R2), id(t2))
        if key not in self._relative:
            self._relative[key] = ((R1, t1, R2, t2), *_least_terms(R1, t1, R2, t2))
        return _least_bound(*self._relative[key][1:], reach)

    def prefetch(self, indexes, with_noise: bool = False) -> None:
        """Fit, all at once, the point sets of ``indexes`` (an iterable of (k,) int) not fitted yet
        (or fitted without the noise ``with_noise`` asks for)."""
        todo = {}
        for index in indexes:
            index = np.asarray(index, dtype=np.int64)
            fit = self._fits.get(index.tobytes())
            if fit is None or (with_noise and len(fit) == 2):
                todo[index.tobytes()] = index
        fits = _robust_motions_many(self.rest, self.vertices, list(todo.values()), with_noise=with_noise,
                                    by_point=self._by_point, weights=self.weights)
        self._fits.update(zip(todo, fits))


def quantile(values: np.ndarray, q: float) -> float:
    """``np.quantile(values, q)`` of a 1-D array (linear interpolation), to the last bit, from a
    partial sort: numpy's own call costs more than the sort on the small arrays of a fit."""
    n = len(values)
    position = (n - 1) * q
    if n == 0 or not 0.0 <= position < n - 1 or values.dtype != np.float64:  # numpy's own rules there
        return float(np.quantile(values, q))
    lo = int(np.floor(position))
    part = np.partition(values, [lo, lo + 1, n - 1])
    if np.isnan(part[-1]):
        return float(np.quantile(values, q))
    a, b = part[lo], part[lo + 1]
    gamma = position - lo
    # numpy's lerp: from b when gamma >= 0.5, so that gamma = 1 gives b exactly
    return float(b - (b - a) * (1 - gamma) if gamma >= 0.5 else a + (b - a) * gamma)


def median(values: np.ndarray) -> float:
    """``np.median(values)`` of a 1-D array, to the last bit (the middle value, or the mean of the middle
    two as ``np.mean`` takes it: their sum over 2), from a partial sort without numpy's own call."""
    n = len(values)
    if n == 0 or values.dtype != np.float64:
        return float(np.median(values))
    half = n // 2
    part = np.partition(values, sorted({max(half - 1, 0), half, n - 1}))
    if np.isnan(part[-1]):
        return float(np.median(values))
    # np.mean sums from 0.0 (a lone -0.0 becomes 0.0)
    return float(0.0 + part[half] if n % 2 else (0.0 + part[half - 1] + part[half]) / 2)


def weighted_quantile(values: np.ndarray, q: float, weights: np.ndarray | None = None) -> float:
    """:func:`quantile` of ``values`` (k,) with each value repeated as often as its ``weights`` (k,)
    (the input vertices a vertex of a simplified surface carries: a fit over it stands for a fit over
    them); :func:`quantile` itself when ``weights`` is None."""
    if weights is None:
        return quantile(values, q)
    order = np.argsort(values, kind="stable")
    mass = np.cumsum(weights[order])
    position = (mass[-1] - 1.0) * q if len(mass) else 0.0
    if len(mass) == 0 or not mass[-1] > 1.0:
        return quantile(values, q)
    lo = np.floor(position)
    # the repeated values at positions lo and lo + 1, interpolated as numpy's linear method does
    a, b = values[order[np.minimum(np.searchsorted(mass, [lo, lo + 1.0], side="right"), len(mass) - 1)]]
    return float(a + (b - a) * (position - lo))


def rotation_noise(points: np.ndarray, residual: np.ndarray, weights: np.ndarray | None = None) -> float:
    """Radians: the standard error of a rigid fit's rotation, from its points (N, 3) at rest and their
    mean squared residuals (N,): the residuals' RMS over the points' RMS distance from their centroid,
    over sqrt(N) (a rotation by w moves a point at distance r by about r w). With ``weights`` (N,), the
    means are weighted; N stays the number of points (their noise is independent, not their weights')."""
    if weights is not None:
        w = weights / max(float(weights.sum()), 1e-300)
        spread = np.sqrt(w @ ((points - w @ points) ** 2).sum(axis=1))
        return float(np.sqrt(w @ residual) / (spread * np.sqrt(len(points)))) if spread > 0 else np.inf
    spread = np.sqrt(((points - points.mean(axis=0)) ** 2).sum(axis=1).mean())
    if not spread > 0:
        return np.inf
    return float(np.sqrt(residual.mean()) / (spread * np.sqrt(len(points))))


_MAX_TEST_FRAMES = 64


@functools.lru_cache(maxsize=64)
def sampled_frames(n_frames: int) -> np.ndarray:
    """(S,) int64, read-only: up to :data:`_MAX_TEST_FRAMES` frames evenly spread over ``n_frames``
    (all of them when there are no more), the frames that the tests of a motion compare."""
    count = min(n_frames, _MAX_TEST_FRAMES)
    frames = np.unique(np.linspace(0, n_frames - 1, count).round().astype(np.int64))
    frames.flags.writeable = False
    return frames


def rotation_range(R1: np.ndarray, R2: np.ndarray) -> float:
    """Degrees: the largest change, between any two frames, of the rotation of part 2 relative to part 1.

    ``R1``, ``R2`` (T, 3, 3) are the parts' rotations from frame 0. The relative rotation in frame t is
    ``Q_t = R1_t^T R2_t``; its change between frames s and t is the angle of ``Q_s^T Q_t``. Long
    animations are sampled at up to 64 frames (the pairs are O(T^2)).
    """
    T = len(R1)
    if T < 2:
        return 0.0
    take = sampled_frames(T)
    if len(take) < T:
        R1, R2 = R1[take], R2[take]
    Q = np.matmul(np.swapaxes(R1, 1, 2), R2).reshape(len(R1), 9)       # (S, 9): R1_t^T R2_t
    trace = Q @ Q.T                                                    # trace(Q_s^T Q_t), by BLAS
    cos = np.clip((trace - 1.0) * 0.5, -1.0, 1.0)
    return float(np.degrees(np.arccos(cos.min())))


def joint_centre(R1, t1, R2, t2, c0, regularization: float = 1e-2, noise: float = 0.0, system=None,
                 with_positions: bool = True):
    """The point carried to the same place by both rigid motions, in least squares.

    Minimises ``sum_t ||(R1_t - R2_t) c - (t2_t - t1_t)||^2`` in the directions the motion determines
    (eigenvalues of the normal matrix above the ``regularization`` fraction of the largest) and keeps
    the coordinates of ``c0`` in the others (a hinge's axis): the limit of a Tikhonov term
    ``lambda ||c - c0||^2`` confined to them, without its bias on the determined directions.
    ``system``, optional: :func:`centre_system` of the motions, where several centres share it.
    Without ``with_positions``, positions is None (:func:`centre_positions` gives them).

    Returns
    -------
    c : (3,) centre in frame-0 coordinates
    positions : (T, 3) its place in every frame (mean of the two segments' images)
    conditioning : float, smallest over largest eigenvalue of the unregularised normal matrix
    """
    normal, eig, basis, moment = centre_system(R1, t1, R2, t2) if system is None else system
    c0 = np.asarray(c0, dtype=np.float64)
    top = max(float(eig[-1]), 1e-300)
    # in the eigenbasis: determined directions are solved exactly, the others (eigenvalue below the
    # ``regularization`` fraction of the largest, or below what the fits' noise makes: a hinge's axis)
    # keep the barycenter's coordinate
    strong = _determined(eig, regularization, noise, len(R1))
    rhs = basis.T @ (moment - normal @ c0)
    c = c0 + basis[:, strong] @ (rhs[strong] / eig[strong])
    return c, centre_positions(R1, t1, R2, t2, c) if with_positions else None, float(eig[0] / top)


def centre_positions(R1, t1, R2, t2, c) -> np.ndarray:
    """(T, 3): the place of the centre ``c`` (3,) in every frame, the mean of its images under the two
    motions (:func:`joint_centre`'s positions)."""
    return 0.5 * (np.einsum("tij,j->ti", R1, c) + t1 + np.einsum("tij,j->ti", R2, c) + t2)


def centre_system(R1, t1, R2, t2):
    """``(normal (3, 3), eigenvalues (3,), eigenvectors (3, 3), moment (3,))``: the normal matrix
    ``A^T A`` of :func:`joint_centre`'s least squares (``A`` the stacked ``R1_t - R2_t``, ``b`` the
    stacked ``t2_t - t1_t``), its eigen-decomposition and ``A^T b``: what every centre of the same two
    motions solves, whatever its ``c0``."""
    A = (R1 - R2).reshape(-1, 3)
    b = (t2 - t1).reshape(-1)
    normal = A.T @ A
    eig, basis = np.linalg.eigh(normal)
    return normal, eig, basis, A.T @ b


def free_direction(R1: np.ndarray, R2: np.ndarray, regularization: float = 1e-2, noise: float = 0.0,
                   system=None):
    """(3,) unit: the one direction along which :func:`joint_centre` keeps ``c0``'s coordinate (a
    hinge's axis), or None when the motion determines every direction or leaves more than one free.
    ``system``, optional: :func:`centre_system` of the motions."""
    if system is None:
        A = (R1 - R2).reshape(-1, 3)
        eig, basis = np.linalg.eigh(A.T @ A)
    else:
        eig, basis = system[1:3]
    free = ~_determined(eig, regularization, noise, len(R1))
    return basis[:, 0] if free.sum() == 1 else None


AXIS_Z = 4.0
"""A direction is fixed by the motion only where the rotation across it exceeds this many standard
errors of the fits: below that, the pivot's coordinate along it is the noise's, and a hinge's axis is
free. Chosen on the random family's tuning seeds 0-39 among 0 (the ``regularization`` test alone), 3,
4, 6 and 8 (with the chords: recall / precision under noise 0.90 / 0.91, 0.92 / 0.93, 0.92 / 0.93,
0.92 / 0.92, 0.91 / 0.90; mean 3D error 0.79, 0.77, 0.75, 0.77, 0.75%)."""


def _determined(eig: np.ndarray, regularization: float, noise: float, frames: int) -> np.ndarray:
    """(3,) bool: the eigenvalues of :func:`joint_centre`'s normal matrix that fix their direction.
    An eigenvalue sums over the frames the squared rotation across its direction; it fixes it when it
    is above ``regularization`` times the largest and above what a rotation error of ``noise``
    (radians, :func:`rotation_noise`) in every frame makes at :data:`AXIS_Z` standard errors."""
    top = max(float(eig[-1]), 1e-300)
    return eig > max(regularization * top, AXIS_Z ** 2 * frames * noise ** 2)


_RING_WIDTH = 0.25
"""Width of the rings of f whose barycenters trace a side's centreline, in contour radii."""
_RING_START = 0.5
"""The rings start this many contour radii beyond the node's level: past its bending zone."""
_RING_REACH = 3.0
_TUBE = 0.25
"""A side is a tube while its rings' radii stay within this fraction of the first one's (a tip's cap
shrinks them, a body or a palm widens them), and its rings' barycenters lie on a line within this
fraction of their radius."""

_NARROWER = 0.9
"""A node's contour is a cross-section of the limb beside it unless it is wider: its radius more than
1 / this times that of the limb's first ring (a contour around a limb's root that takes in some of the
body). Chosen on the random family's tuning seeds 0-39 and the hand-built creatures (0.8, 0.9, 1.0)."""


def _centreline(points: np.ndarray, level: np.ndarray, rho: float, weights: np.ndarray | None = None):
    """The centreline of one side next to a node, from its vertices ``points`` (k, 3) at ``level`` (k,)
    = |f - f_node| (``weights`` (k,), optional: what each stands for in the rings' means): (point, unit
    direction, ring radius) of the line through the barycenters of its rings of f, from the first past
    the node's bending zone to the last of a tube's radius; None where they do not trace a straight
    tube."""
    take = (level >= _RING_START * rho) & (level < _RING_REACH * rho)
    ring = np.floor((level[take] - _RING_START * rho) / (_RING_WIDTH * rho)).astype(np.int64)
    points = points[take]
    count = np.bincount(ring)
    full = count >= 6
    if full.sum() < 3 or not full[0]:
        return None
    w = None if weights is None else weights[take]
    if w is not None:  # the rings' means over the input vertices; ``full`` above counts the points
        count = np.bincount(ring, weights=w, minlength=len(count))
    sums = np.stack([np.bincount(ring, weights=points[:, k] if w is None else points[:, k] * w,
                                 minlength=len(count)) for k in range(3)], 1)
    centres = sums / np.maximum(count, 1)[:, None]
    spread = row_norms(points - centres[ring])  # np.linalg.norm's values
    radii = np.bincount(ring, weights=spread if w is None else spread * w, minlength=len(count)) / \
        np.maximum(count, 1)
    if not radii[0] > 0:
        return None  # the first ring is a point: no tube
    tube = full & (np.abs(radii / radii[0] - 1.0) <= _TUBE)
    last = len(tube) if tube.all() else int(np.argmin(tube))  # the rings up to the first that is not
    if last < 3:
        return None
    centres, weight = centres[:last], count[:last] / count[:last].sum()
    point = weight @ centres
    _, sigma, axes = np.linalg.svd((centres - point) * np.sqrt(weight)[:, None], full_matrices=False)
    radius = float(radii[:last].mean())
    first = float(radii[0])
    off = centres - point - np.outer((centres - point) @ axes[0], axes[0])
    if not sigma[0] > 0 or np.sqrt(weight @ (off ** 2).sum(axis=1)) > _TUBE * radius:
        return None
    return point, axes[0], radius, first


def _side_lines(sides: list, rest: np.ndarray, f: np.ndarray, node_f: float, barycenter: np.ndarray,
                rho: float, reach: float = 4.0, weights: np.ndarray | None = None) -> list:
    """:func:`_centreline` of each of a node's ``sides`` ((n,) bool each; None where it traces no
    tube), on the side's vertices within ``reach`` contour radii ``rho`` of the node's barycenter."""
    lines = []
    for members in sides:
        # the ball's test on the side's own vertices only (row_norms: np.linalg.norm's values)
        index = np.flatnonzero(members)
        index = index[row_norms(rest[index] - barycenter) <= reach * rho]
        lines.append(_centreline(rest[index], np.abs(f[index] - node_f), rho,
                                 None if weights is None else weights[index]))
    return lines


def _ring_anchor(c: np.ndarray, axis: np.ndarray, sides: list, rest: np.ndarray, f: np.ndarray,
                node_f: float, barycenter: np.ndarray, rho: float, reach: float = 4.0,
                weights: np.ndarray | None = None, lines: list | None = None):
    """Where on a hinge's axis the joint lies while the articulation tests run (:class:`LimbAnchors`
    with ``bones=False``; the final skeleton's joints follow the bones, :func:`limb_anchor`): the point
    of the line ``c + s axis`` nearest (in least squares) the centrelines of the node's sides that are
    narrower than its contour, or None where none is (the contour is then the limb's cross-section,
    and its barycenter stays).

    The motion fixes a hinge's pivot in the plane of its bend only. A bone runs along the middle of
    its limb and its joint is on it, so the pivot is where the axis meets the bone: the centreline of
    the limb (the barycenters of its rings of f, :func:`_centreline`) next to the node. A side whose
    first ring is wider than :data:`_NARROWER` of the contour is not the limb the contour wraps: at a
    limb's root it is the body, whose rings surround the body's axis, not the bone's.

    Parameters
    ----------
    c : (3,) the joint centre the motion determined; axis : (3,) unit, its free direction
    sides : list of (n,) bool, the vertices of each side
    rest : (n, 3); f : (n,); node_f, barycenter (3,), rho: the node's level, contour barycenter and
        contour radius; reach: only vertices within ``reach`` radii of the barycenter are used;
    weights : (n,) float, optional, what each vertex stands for (:func:`weighted_quantile`)
    lines : list, optional, :func:`_side_lines` of ``sides`` with these arguments, if at hand
    """
    lines = [line for line in (_side_lines(sides, rest, f, node_f, barycenter, rho, reach, weights)
                               if lines is None else lines)
             if line is not None and line[3] < _NARROWER * rho]
    if not lines:
        return None  # a contour across a limb is its cross-section: its barycenter is on the bone
    # the point of the axis nearest the lines, in least squares: both sides of a joint inside a limb
    # trace its bones, which meet there
    normal, rhs = 0.0, 0.0
    for point, direction, _, _ in lines:
        b = float(axis @ direction)
        if 1.0 - b * b < 0.25:
            continue  # the axis runs along this bone (within 30 degrees): it does not cross it
        across = axis - b * direction  # d/ds of the offset from the line
        w = c - point
        normal += float(across @ across)
        rhs -= float(across @ (w - (w @ direction) * direction))
    if not normal > 0:
        return None
    s = rhs / normal
    return c + s * axis


_BONE_REACH = 3.0
"""A side's bone is traced by the barycenter of its vertices within this many contour radii of the node's
barycenter. Chosen on the random family's tuning seeds 0-39 among 2, 3 and 4 radii (mean 3D error of the
hinges' fitted centres without the chords, at limb roots 0.72, 0.60, 0.63%; inside limbs 0.33, 0.33 and
0.33%)."""


_TUBES = 1.5
"""The sides that trace their bones are those whose distances from their line spread (relative to their
mean) by at most this times the least spread side's: the tubes of a limb (a body about a limb's root,
a palm, a foot spread more). Chosen on the random family's tuning seeds 0-39 and CesiumMan among 1.5, 2
and 3 and the mean of every side (mean 3D error of hinges at limb roots / inside limbs 0.69 / 0.31,
0.61 / 0.32, 0.59 / 0.32, 0.60 / 0.33%; CesiumMan's joints 11 and 12 0.67 and 0.79% against 2.62 and 1.91% for
the mean)."""


def _foot(c: np.ndarray, axis: np.ndarray, point: np.ndarray, direction: np.ndarray):
    """(3,): the point of the line ``c + s axis`` nearest the line ``point + s direction`` (both unit
    directions), or None where the two run within 30 degrees of each other (they do not cross)."""
    b = float(axis @ direction)
    if 1.0 - b * b < 0.25:
        return None
    across = axis - b * direction  # d/ds of the offset from the second line
    w = c - point
    return c - float(across @ (w - (w @ direction) * direction)) / float(across @ across) * axis


def limb_anchor(c: np.ndarray, axis: np.ndarray, sides: list, rest: np.ndarray, barycenter: np.ndarray,
                rho: float, weights: np.ndarray | None = None, min_points: int = 12,
                reach: float = _BONE_REACH, stats: list | None = None):
    """Where on a hinge's axis the joint lies: the mean, over the node's sides, of the point of the line
    ``c + s axis`` nearest the side's bone (the line from the node's contour barycenter to the barycenter
    of the side's vertices within ``reach`` contour radii); None where no side gives one.

    The motion fixes a hinge's pivot in the plane of its bend only; along the axis the joint is where the
    axis meets the bones. Near the joint each side's surface lies around its bone: a limb's piece is a
    tube, whose barycenter is on its axis; the body's surface around a limb's root spreads about the
    limb's extension into the body. The foot of the perpendicular from the contour's barycenter alone
    (what the regularised fit gives) is off by the barycenter's distance from the joint times the cosine
    of the angle between the axis and the bone: at a limb's root, whose contour lies a limb's radius or
    more out from a joint inside the body, that was 1.0% of the height on the tuning seeds, 0.6% now.

    Parameters
    ----------
    c : (3,) the joint centre the motion determined; axis : (3,) unit, its free direction
    sides : list of (n,) bool, the vertices of each side
    rest : (n, 3); barycenter : (3,) and rho : the node's contour barycenter and radius
    weights : (n,) float, optional, what each vertex stands for (:func:`weighted_quantile`)
    min_points : a side with fewer vertices in reach gives no bone
    stats : list, optional, :func:`_side_stats` of these sides (the same arguments), if at hand
    """
    if stats is None:
        stats = _side_stats(sides, rest, barycenter, rho, weights, min_points, reach)
    feet, spread = [], []
    for side in stats:
        if side is None or side[1] is None:
            continue
        foot = _foot(c, axis, barycenter, side[1])
        if foot is None:
            continue
        feet.append(foot)
        spread.append(side[2])
    if not feet:
        return None
    tubes = np.asarray(spread) <= _TUBES * min(spread)
    return np.mean(np.asarray(feet)[tubes], axis=0)


def _side_stats(sides: list, rest: np.ndarray, barycenter: np.ndarray, rho: float,
                weights: np.ndarray | None = None, min_points: int = 12, reach: float = _BONE_REACH) -> list:
    """What :func:`limb_anchor` and :func:`chord_anchor` read of each side, whatever the motions: None
    where fewer than ``min_points`` of its vertices lie within ``reach`` contour radii ``rho`` of the
    ``barycenter``, else ``(mean (3,), direction (3,), spread)``: their (weighted) barycenter, the unit
    direction from the node's barycenter to it (None, with the spread, where they coincide) and how far
    the side is from a tube about that line (the spread of its distances from it over their mean). A
    node's every centre (its sides', its near points', a test's parts') asks again."""
    stats = []
    for members in sides:
        index = np.flatnonzero(members)
        offset = rest[index] - barycenter
        near = row_norms(offset) <= reach * rho
        index, offset = index[near], offset[near]
        if len(index) < min_points:
            stats.append(None)
            continue
        w = np.ones(len(index)) if weights is None else weights[index]
        mean = (w @ rest[index]) / w.sum()
        toward = mean - barycenter
        length = float(np.linalg.norm(toward))
        if not length > 0:
            stats.append((mean, None, None))
            continue
        # how far the side is from a tube about the line: the spread of its distances from it
        distance = row_norms(offset - np.outer(offset @ toward, toward) / length ** 2)
        middle = float(w @ distance) / w.sum()
        stats.append((mean, toward / length,
                      np.sqrt(float(w @ (distance - middle) ** 2) / w.sum()) / max(middle, 1e-300)))
    return stats


_BONE_CHORDS = (1.5, 2.0, 2.5)
"""Where :func:`chord_anchor` crosses a limb: lines along the hinge's axis this many limb radii out from
the joint along the bone. A limb's root lies 0.25-0.8 radii inside the body and its surface leaves the
body's blend within about a radius more, so from 1.5 radii the lines cross the limb's own tube; its
first bone is at least 2.5 radii long past the body (kinskel.synth_random's limbs, as real rigs)."""


def chord_anchor(chords: "Chords", c: np.ndarray, axis: np.ndarray, sides: list, rest: np.ndarray,
                 barycenter: np.ndarray, rho: float, weights: np.ndarray | None = None, min_points: int = 12,
                 reach: float = _BONE_REACH, stats: list | None = None):
    """Where on a hinge's axis the joint lies, from the chords of the limbs beside it: None where no
    side is a tube that lines along the axis cross.

    A bone runs along the middle of its limb and its joint is on it. The motion fixes the pivot in the
    plane of the bend only: ``c + s axis`` holds the joint for one ``s``. A line parallel to the axis
    through ``c + u d`` (``d`` the side's bone direction, across the axis) crosses the limb's tube, and
    the middle of its chord is where it passes nearest the bone (a round tube is symmetric about its
    axis): a point of the bone's line where it crosses the bone, the point nearest it where it misses
    a little. Two such middles :data:`_BONE_CHORDS` limb radii out from the joint are two points of the
    bone's line, and the joint is where the axis meets that line (:func:`_foot`). The limb's own shape,
    past the blend where it leaves the body, places a limb's root, whose contour takes in the body and
    whose barycenter and chord along the axis lie off the bone (:func:`_chord_bone`).

    A side counts when it is no wider than :data:`_WIDER` times the contour (a body beside a limb's
    root, a blob beside a waist, is wider than the contour across the limb); the joint is the mean
    over the sides that count of the narrowest's foot and those within :data:`_TUBES` of its radius
    (a joint inside a limb has two; a limb's root one).

    Parameters
    ----------
    chords : Chords of the surface; c : (3,) the joint centre the motion determined; axis : (3,) unit,
    its free direction; sides : list of (n,) bool, the vertices of each side; rest : (n, 3);
    barycenter : (3,) and rho : the node's contour barycenter and radius; weights : (n,) float,
    optional, what each vertex stands for; min_points : a side with fewer vertices in reach gives none;
    stats : list, optional, :func:`_side_stats` of these sides (the same arguments), if at hand
    """
    if stats is None:
        stats = _side_stats(sides, rest, barycenter, rho, weights, min_points, reach)
    towards = []
    for side in stats:
        if side is None:
            continue
        toward = side[0] - c
        towards.append(toward - (toward @ axis) * axis)
    feet, radii = [], []
    # the sides' chords and the joint's own (below) in the same queries
    *bones, span = _in_step(chords, axis, [_bone_steps(c, axis, toward, rho) for toward in towards] +
                            [_own_chord(c, rho)])
    for bone in bones:
        if bone is not None and bone[1] <= _WIDER * rho:
            feet.append(bone[0])
            radii.append(bone[1])
    if not feet:
        return None
    radii = np.asarray(radii)
    tubes = radii <= _TUBES * radii.min()
    # the joint's own chord along the axis: where it is a cross-section of a tube beside it (within
    # the tubes' spread; a limb tapers, so of the widest that counts) the joint is inside that limb and
    # the chord's middle places it directly (LimbAnchors._along_axis), without carrying the tube's line
    # back to it; so too where it is the bulge of a blend inside a limb (two tubes counted, up to
    # _BULGE of the widest: the tubes' lines near it bend into the blend); where it is narrower, the
    # joint sits in a waist between wider parts (a spine's joint between two blobs), which are not its
    # limb. Only a chord through a body (a limb's root), or none, leaves the joint to the tubes
    if span is not None and 0.5 * (span[0] - span[1]) <= (_BULGE if tubes.sum() > 1 else 1.0 + _TUBE) * \
            radii[tubes].max():
        return None
    return np.mean(np.asarray(feet)[tubes], axis=0)


_BULGE = 1.4
"""A joint inside a limb (two tubes counted, :func:`chord_anchor`) is in the bulge of the limb's blend
while its own half-chord along the axis is at most this many times the widest tube's radius (tuning
seeds 0:40 and 100:140: the implicit builder's joints 1.1-1.4, where the chord's middle is better than
the tubes; a limb's root, one tube and a chord across the body, 1.3-5)."""


_WIDER = 1.1
"""A side's tube places a hinge (:func:`chord_anchor`) when its radius is at most this many contour
radii: a contour across a limb has the limb's radius (within the chords' spread), and a side much
wider than the contour is a body or a blob, not the limb the joint is in."""

_LATERAL = (-0.5, 0.0, 0.5)
"""The lines of :func:`_chord_bone` at each of :data:`_BONE_CHORDS`: this many limb radii to the side of
the bone's line, across the axis and the bone."""

_SCAN = 12
"""Probes of :func:`_chord_bone`'s first radius: lines along the axis every quarter contour radius out
along the side, up to 3 radii."""


def _scan_points(c: np.ndarray, toward: np.ndarray, rho: float):
    """(:data:`_SCAN`, 3): the points of :func:`_chord_bone`'s first probes, every quarter of ``rho``
    out from ``c`` along ``toward``; None where ``toward`` is 0."""
    length = float(np.linalg.norm(toward))
    if not length > 0:
        return None
    return c + np.array([0.25 * (k + 1) * rho for k in range(_SCAN)])[:, None] * (toward / length)


def _chord_bone(chords: "Chords", c: np.ndarray, axis: np.ndarray, toward: np.ndarray, rho: float):
    """``(foot (3,), radius)``: where the axis meets the bone of the tube that lies from ``c`` along
    ``toward`` (across ``axis``), from chords along the axis (:func:`chord_anchor`), and the tube's
    radius; None where the chords there do not cross one straight tube.

    The radius starts as the least half-chord among the probes every quarter of ``rho`` out (up to
    3 ``rho``) whose next probe agrees within :data:`_TUBE` (a run of the limb's tube: the body beside a
    limb's root gives longer chords, a tip's cap a run too short); the chords at :data:`_BONE_CHORDS`
    radii then give the radius again, and the bone's direction, until the radius settles."""
    return _in_step(chords, axis, [_bone_steps(c, axis, toward, rho)])[0]


def _in_step(chords: "Chords", axis: np.ndarray, steps: list) -> list:
    """The answers of the generators ``steps`` (:func:`_bone_steps`, :func:`_own_chord`), which yield
    the lines along ``axis`` they ask about ``(points (L, 3), reach)``, are sent their
    :meth:`Chords.spans` and return their answer: run in step, every round's lines of all those still
    asking in one query (the sides' first probes in one, then the rounds of the sides still settling)."""
    answers, live = [None] * len(steps), {}
    for k, step in enumerate(steps):
        try:
            live[k] = (step, next(step))
        except StopIteration as stop:
            answers[k] = stop.value
    while live:  # a loop over the rounds (at most 4)
        order = list(live)
        points = np.concatenate([live[k][1][0] for k in order])
        reach = np.concatenate([np.full(len(live[k][1][0]), live[k][1][1]) for k in order])
        found = chords.spans(points, axis, reach)
        for k in order:
            step, (asked, _) = live[k]
            part, found = found[:len(asked)], found[len(asked):]
            try:
                live[k] = (step, step.send(part))
            except StopIteration as stop:
                answers[k] = stop.value
                del live[k]
    return answers


def _own_chord(c: np.ndarray, rho: float):
    """The joint's own chord for :func:`chord_anchor` as a step of :func:`_in_step`: the
    :meth:`Chords.span` of the line along the axis through ``c``, within 4 ``rho``."""
    return (yield c[None], 4.0 * rho)[0]


def _bone_steps(c: np.ndarray, axis: np.ndarray, toward: np.ndarray, rho: float):
    """:func:`_chord_bone` as steps: yields ``(points (L, 3), reach)``, the lines along ``axis`` it
    asks about, is sent their :meth:`Chords.spans`, and returns the answer."""
    length = float(np.linalg.norm(toward))
    if not length > 0:
        return None
    d = toward / length
    halves = np.full(_SCAN, np.nan)
    for k, span in enumerate((yield _scan_points(c, toward, rho), 4.0 * rho)):
        if span is not None:
            halves[k] = 0.5 * (span[0] - span[1])
    with np.errstate(invalid="ignore"):
        run = np.abs(halves[:-1] / halves[1:] - 1.0) <= _TUBE
    if not run.any():
        return None
    r = float(halves[:-1][run].min())
    ax, ay, az = (float(value) for value in axis)
    for _ in range(3):  # the radius and the bone's direction from the chords themselves
        dx, dy, dz = (float(value) for value in d)
        lateral = np.array([ay * dz - az * dy, az * dx - ax * dz, ax * dy - ay * dx])  # axis x d
        # three lines across the tube at each place, the middle one through the bone's line and two
        # half a radius to either side of it: their chords' middles lie at the bone's place along the
        # axis, and their mean weighs the surface's noise down (the nine lines in one query)
        points = ((c + np.array([k * r for k in _BONE_CHORDS])[:, None] * d)[:, None, :] +
                  (np.array([e * r for e in _LATERAL])[:, None] * lateral)[None]).reshape(-1, 3)
        found = yield points, 4.0 * r
        if any(span is None for span in found):
            return None
        ends = np.array(found)  # (9, 2): (front, back) of every line
        middles = (points + (0.5 * (ends[:, 0] + ends[:, 1]))[:, None] * axis).reshape(
            len(_BONE_CHORDS), len(_LATERAL), 3).mean(axis=1)
        spans = [0.5 * (front - back) for front, back in found[_LATERAL.index(0.0)::len(_LATERAL)]]
        if max(spans) > (1.0 + _TUBE) * min(spans):
            return None
        radius = float(np.mean(spans))
        centre = middles.mean(axis=0)
        _, _, principal = np.linalg.svd(middles - centre)
        step = principal[0] if principal[0] @ d > 0 else -principal[0]
        across = step - (step @ axis) * axis  # the bone's direction across the axis
        settled = abs(radius / r - 1.0) <= _TUBE
        r = radius
        if settled:
            foot = _foot(c, axis, centre, step)
            return None if foot is None else (foot, radius)
        if float(np.linalg.norm(across)) > 0:
            d = across / float(np.linalg.norm(across))
    return None


class LimbAnchors:
    """Joint centres at the motion nodes of one skeleton, a hinge's free coordinate taken (on a final
    skeleton) from the chords of the limbs beside it (:func:`chord_anchor`), else from the middle of
    its axis's chord across the limb, else from the bones of the node's sides (:func:`limb_anchor`),
    else from the contour's barycenter (:func:`joint_centre`).

    Parameters
    ----------
    skeleton : Skeleton; segments : (n,) int, the skeleton edge of every vertex; rest : (n, 3) frame 0;
    f : (n,) float; radius : dict, contour radius of motion nodes (computed when missing);
    piece : (N,) int, :func:`_rigid_pieces` (computed when not given); weights : (n,) float, optional,
    what each vertex stands for (:func:`weighted_quantile`); chords : Chords, optional, the surface's
    chords: where the hinge's axis crosses the limb within :data:`_CHORD` contour radii, the joint is
    at the middle of that chord (without it, the anchor stays); memo : dict, optional,
    where :meth:`centre` keeps its answers for the next skeletons (``RigidFits.centres``); bones :
    bool, a hinge's free coordinate from the bones of the node's sides (:func:`limb_anchor`, for a
    final skeleton) rather than from the rings of f (:func:`_ring_anchor`, while the tests run); a
    centre the bones put outside the surface is placed by the rings instead
    """

    def __init__(self, skeleton, segments, rest, f, radius: dict | None = None, piece=None,
                 min_points: int = 12, weights: np.ndarray | None = None, chords: "Chords | None" = None,
                 memo: dict | None = None, bones: bool = False):
        self.bones = bones
        self.skeleton, self.segments, self.rest, self.f = skeleton, np.asarray(segments), rest, f
        self.edges = np.asarray(skeleton.edges)
        self.motion = np.array([node.kind == "motion" for node in skeleton.nodes])
        self.piece = _rigid_pieces(self.edges, self.motion) if piece is None else piece
        self.radius = {} if radius is None else radius
        self.min_points = min_points
        self.weights = weights
        self.chords = chords
        self.memo = memo
        # node id -> (its sides, their bytes), ("limb", node id) -> its limb radius: fixed by the skeleton
        self._side_memo: dict = {}
        self._extent: float | None = None

    def reach(self, node) -> float:
        """How far from the origin a centre of ``node`` may lie, for :func:`least_disagreement`'s
        allowance: its barycenter's distance plus the rest shape's extent."""
        if self._extent is None:
            self._extent = float(np.linalg.norm(np.ptp(self.rest, axis=0)))
        return float(np.linalg.norm(node.positions[0])) + self._extent

    def _rho(self, node):
        if node.id not in self.radius:
            incident = np.flatnonzero((self.edges == node.id).any(axis=1))
            self.radius[node.id] = _contour_radius(node, incident, len(self.edges), self.segments, self.rest,
                                                   self.f, self.min_points, self.weights)
        return self.radius[node.id]

    def _sides(self, node) -> list:
        return self._side_record(node)[0]

    def _side_record(self, node) -> tuple:
        """(:meth:`_sides` of ``node``, their packed bits as bytes for :meth:`centre`'s key), computed
        once per node: a skeleton's every round of fits asks again."""
        if node.id not in self._side_memo:
            sides = [on_edges(self.segments, side, len(self.edges))
                     for side in _rigid_sides(self.edges, self.motion, node.id, self.piece)]
            self._side_memo[node.id] = (sides, tuple(np.packbits(side).tobytes() for side in sides))
        return self._side_memo[node.id]

    def centre(self, node, R1, t1, R2, t2, regularization: float = 1e-2, noise: float = 0.0):
        """``(c (3,), positions (T, 3))``: the joint of ``node`` between motions 1 and 2, whose
        rotation has the standard error ``noise`` (radians, see :func:`joint_centre`); positions NaN
        when the centre lies outside the surface.

        With a ``memo``, the answer is kept under everything it depends on and returned as copies: the
        next skeletons of :func:`kinskel.articulations.articulations` keep most nodes, their sides and
        the fits of their parts. The motions, surface, f, weights and chords count by identity (the
        entry holds them, so no other object takes their ids); the node's barycenter, level, contour
        radius and its sides' vertices by value."""
        if self.memo is None:
            return self._centre(node, R1, t1, R2, t2, regularization, noise)
        sides, packed = self._side_record(node)
        held = (R1, t1, R2, t2, self.rest, self.f, self.weights, self.chords)
        # the bones place a hinge only (a free axis, a contour radius): every other centre is the same
        # with or without them, and the final skeleton's finds the tests' in the memo
        hinge = self._rho(node) is not None and \
            free_direction(R1, R2, regularization, noise, self.system(R1, t1, R2, t2)) is not None
        key = (*map(id, held), self.bones and hinge, regularization, float(noise), node.positions[0].tobytes(),
               float(node.f), self._rho(node), *packed)
        if key not in self.memo:
            self.memo[key] = (held, *self._centre(node, R1, t1, R2, t2, regularization, noise, sides))
        _, c, positions = self.memo[key]
        return c.copy(), positions.copy()

    def system(self, R1, t1, R2, t2):
        """:func:`centre_system` of the motions, kept in the ``memo`` (if any) under the motions by
        identity (the entry holds them): every round's skeleton fits the centres of the same parts."""
        if self.memo is None:
            return centre_system(R1, t1, R2, t2)
        key = ("system", id(R1), id(t1), id(R2), id(t2))
        if key not in self.memo:
            self.memo[key] = ((R1, t1, R2, t2), centre_system(R1, t1, R2, t2))
        return self.memo[key][1]

    def pivot(self, node, R1, t1, R2, t2, noise: float = 0.0) -> np.ndarray:
        """(3,): :func:`joint_centre`'s centre of the motions from ``node``'s barycenter, with its
        defaults and ``noise``, kept in the ``memo`` (if any) as :meth:`system` keeps its answers."""
        c0 = node.positions[0]
        if self.memo is None:
            return joint_centre(R1, t1, R2, t2, c0, noise=noise, with_positions=False)[0]
        key = ("pivot", id(R1), id(t1), id(R2), id(t2), np.asarray(c0, dtype=np.float64).tobytes(),
               float(noise))
        if key not in self.memo:
            c = joint_centre(R1, t1, R2, t2, c0, noise=noise, system=self.system(R1, t1, R2, t2),
                             with_positions=False)[0]
            self.memo[key] = ((R1, t1, R2, t2), c)
        return self.memo[key][1].copy()

    def _centre(self, node, R1, t1, R2, t2, regularization: float, noise: float, sides: list | None = None):
        """:meth:`centre` computed (``sides``: :meth:`_sides` of the node, if at hand)."""
        system = self.system(R1, t1, R2, t2)  # one decomposition for every centre below
        # the centres only; the positions of the one kept (centre_positions, a function of it alone)
        c = joint_centre(R1, t1, R2, t2, node.positions[0], regularization, noise, system, False)[0]
        axis = free_direction(R1, R2, regularization, noise, system)
        rho = None if axis is None else self._rho(node)
        if rho is None:
            return self._inside(node, c, centre_positions(R1, t1, R2, t2, c))
        sides = self._sides(node) if sides is None else sides
        fit = functools.partial(joint_centre, R1, t1, R2, t2, regularization=regularization, noise=noise,
                                system=system, with_positions=False)
        motions = (R1, t1, R2, t2)
        placed = self._along_axis(node, c, motions, axis, sides, rho, fit, self.bones)
        if self.bones and not np.isfinite(placed[1]).all():
            # the bones put the pivot outside the surface, which is no joint; the rings of f, the
            # tests' anchor, place it along the same axis (tuning seed 177: 0.5% against no fit)
            placed = self._along_axis(node, c, motions, axis, sides, rho, fit, False)
        return placed

    def _along_axis(self, node, c, motions, axis, sides, rho, fit, bones: bool):
        """``(c, positions)`` of :meth:`centre` with a hinge's free coordinate along ``axis`` taken
        (``bones``) from the limbs' chords (:func:`chord_anchor`) or else the bones, or (while the
        tests run) the rings of f, then the chord's middle; ``fit`` (anchor -> :func:`joint_centre`'s
        answer) fits the centre nearest an anchor; ``motions`` (R1, t1, R2, t2) place the centre kept
        in every frame."""
        if bones:  # the sides' stats once per node and radius: its every centre reads them
            key = ("stats", node.id, float(rho))
            if key not in self._side_memo:
                self._side_memo[key] = _side_stats(sides, self.rest, node.positions[0], rho, self.weights,
                                                   self.min_points)
            stats = self._side_memo[key]
        if bones and self.chords is not None:
            anchor = chord_anchor(self.chords, c, axis, sides, self.rest, node.positions[0], rho, self.weights,
                                  self.min_points, stats=stats)
            if anchor is not None:
                c = fit(anchor)[0]
                return self._inside(node, c, centre_positions(*motions, c))
        if bones:
            anchor = limb_anchor(c, axis, sides, self.rest, node.positions[0], rho, self.weights, self.min_points,
                                 stats=stats)
        else:
            anchor = _ring_anchor(c, axis, sides, self.rest, self.f, node.f, node.positions[0], rho,
                                 weights=self.weights, lines=self._lines(node, rho))
        if anchor is not None:
            c = fit(anchor)[0]
        longest = min(_CHORD * rho, _LIMB_CHORD * self._limb_radius(node, sides, rho)) if bones else \
            _RING_CHORD * rho
        middle = None if self.chords is None else self.chords.middle(c, axis, longest)
        if middle is not None:  # the axis crosses the limb: the joint is halfway across
            c = fit(middle)[0]
        return self._inside(node, c, centre_positions(*motions, c))

    def _limb_radius(self, node, sides: list, rho: float) -> float:
        """The radius of the narrowest limb at ``node``: the least first-ring radius of its sides'
        centrelines (:func:`_centreline`), at most the contour radius ``rho``; ``rho`` where no side
        traces a tube.

        A contour around a limb's root takes in some of the body and is wider than the limb; a chord
        up to :data:`_CHORD` of its radius then reaches through the blend into the body, whose surface
        lies on one side of the joint only, and its middle is off the bone (tuning seeds 25 and 19, the
        limb roots' fitted centres 3.0 and 2.9% of the height from their joints, 0.4 and 1.1% without
        those chords). The limb's own cross-section bounds the chord of an axis that crosses it."""
        key = ("limb", node.id)
        if key not in self._side_memo:
            self._side_memo[key] = min([rho] + [line[3] for line in self._lines(node, rho) if line is not None])
        return self._side_memo[key]

    def _lines(self, node, rho: float) -> list:
        """:func:`_side_lines` of ``node``'s sides (4 contour radii ``rho`` around it), kept in the
        ``memo`` (if any) under the surface, f and weights (by identity) and the node's barycenter,
        level, radius and sides' vertices (by value): the skeletons of every round ask again."""
        sides, packed = self._side_record(node)
        compute = functools.partial(_side_lines, sides, self.rest, self.f, node.f, node.positions[0], rho, 4.0,
                                    self.weights)
        if self.memo is None:
            return compute()
        held = (self.rest, self.f, self.weights)
        key = ("lines", *map(id, held), node.positions[0].tobytes(), float(node.f), float(rho), *packed)
        if key not in self.memo:
            self.memo[key] = (held, compute())
        return self.memo[key][1]

    def _inside(self, node, c, positions):
        """``(c, positions)``, the positions NaN (no fit) where ``c`` lies outside the surface: the
        line from it toward the node's barycenter enters the surface first. A joint is inside its
        limb; a pivot outside is one the fits' noise or a flap that is no limb (an ear) put there."""
        if self.chords is None:
            return c, positions
        b = node.positions[0]
        toward = b - c
        gap = float(np.linalg.norm(toward))
        if not gap > 0:
            return c, positions
        rho = self._rho(node) or gap
        if gap <= 0.5 * rho:
            return c, positions  # within half the contour's radius of its barycenter: in the limb
        if self.chords.inside(c, toward / gap, gap + 3.0 * rho) is False:
            return c, np.full_like(positions, np.nan)
        return c, positions


_CHORD = 2.0
"""A hinge's axis crosses its limb when the surface's chord along it is at most this many contour
radii long, a round limb's diameter through its middle; a chord across the body at a limb's root, or
through the blend where the limb leaves it, is longer, and there the bones (:func:`limb_anchor`) place
the joint. On the random family's tuning seeds 0-39, with the bones' anchor, 1.6, 1.8, 2.0, 2.2 and
2.5 radii give a mean 3D error of the hinges' fitted centres, at limb roots / inside limbs, of
0.60 / 0.32, 0.60 / 0.31, 0.66 / 0.29, 0.64 / 0.31 and 0.74 / 0.31%."""

_LIMB_CHORD = 2.5
"""A hinge's axis crosses its limb when the chord is also at most this many radii of the narrowest limb at
the node (:meth:`LimbAnchors._limb_radius`): the chord of a round limb through its bone at 53 degrees or
more from it (2 / sin 53 = 2.5); a contour around a limb's root is wider than the limb, and a chord
within :data:`_CHORD` of its radius can run through the blend into the body. On the random family's
tuning seeds 0-79 / 100-199, noise-free, the mean 3D error of the fitted centres went 0.456 / 0.420 ->
0.444 / 0.419% (matched joints unchanged); 2.0 limb radii gave 0.444 / 0.416% but refused true
cross-sections (seeds 60, 14, 43, 10: a chord through a round limb at an angle is over 2 radii)."""

_RING_CHORD = 2.5
""":data:`_CHORD` while the articulation tests run, with :func:`_ring_anchor`: chosen on tuning seeds
0-39 among 2, 2.5, 3 and 4 (mean 3D error noise-free 0.568, 0.544, 0.573, 0.606%; with noise 0.865,
0.805, 0.817, 0.846%; without chords 0.621 and 0.888%)."""


class Chords:
    """The chords that lines cut from a surface (frame 0): for a hinge, where its axis enters and
    leaves the limb.

    A bone runs along the middle of its limb and a hinge's axis crosses the bone at the joint, so
    along the axis the joint is halfway between the two places where the axis leaves the surface: the
    motion fixes the pivot in the bend's plane only, the limb's own shape fixes it across.

    Parameters
    ----------
    rest : (n, 3) float, the vertices in frame 0; faces : (m, 3) int
    """

    def __init__(self, rest: np.ndarray, faces: np.ndarray):
        self.rest = np.asarray(rest, dtype=np.float64)
        self.faces = np.asarray(faces, dtype=np.int64)
        m = len(self.faces)
        self._orientation = None
        self._corners = None
        self._bounds = None
        self._longest_edge = None
        self._rows = self._cross_rows = None
        self._last_across = (None, None)
        # the faces hashed by the cube of their centroid (a grid, not a KD-tree: scipy.spatial costs a
        # new process 0.07-0.09 s to import), cubes twice as wide as all but the largest of the faces'
        # bounding balls; those few (:data:`_LARGE_FACES`) are offered to every line
        centroid, radius = self._balls
        extent = float(np.ptp(self.rest, axis=0).max(initial=0.0)) if len(self.rest) else 0.0
        cut = float(np.quantile(radius, 1.0 - _LARGE_FACES)) if m else 0.0
        self._cell = max(2.0 * cut, 1e-12 * extent, 1e-300)
        self._is_large = radius > 0.5 * self._cell
        self._large = np.flatnonzero(self._is_large)
        hashed = np.flatnonzero(~self._is_large)
        self._low = centroid.min(axis=1) if m else np.zeros(3)
        self._centres = np.ascontiguousarray(centroid.T)  # (m, 3): a row a face, for one gather of rows
        self._face_cubes = np.floor((centroid.T - self._low) / self._cell).astype(np.int64)  # (m, 3)
        cube = self._face_cubes[hashed]
        self._shape = cube.max(axis=0, initial=0) + 1
        # the cubes keyed in a grid three cubes wider on every side (a probe's cube, clipped to two
        # cubes outside the grid, and its neighbours have keys), the faces in the order of their keys
        self._padded = self._shape + 6
        self._strides = np.array([self._padded[1] * self._padded[2], self._padded[2], 1])
        keys = (cube + 3) @ self._strides
        order = np.argsort(keys, kind="stable")
        self._cube_face, self._cube_keys = hashed[order], keys[order]
        self._around = (_NEIGHBOURS + 3) @ self._strides  # (27,): from a cube to its and its neighbours' keys
        # where every cube's faces begin in that order (a lookup instead of two searches a cube), when
        # the grid has no more cubes than a few per face
        cubes = int(np.prod(self._padded))
        self._cube_start = np.searchsorted(self._cube_keys, np.arange(cubes + 1)) \
            if cubes <= 8 * max(m, 1) + 4096 else None
        # the bounding balls' test of :meth:`_hits` (squared), with a margin far above the rounding of
        # squares of the surface's size
        scale = extent + (float(np.abs(self.rest).max()) if len(self.rest) else 0.0)
        self._passes = (1.01 * radius + 1e-6 * scale) ** 2

    @property
    def longest_edge(self) -> float:
        """The longest edge of the faces, in frame 0 (measured when first asked for)."""
        if self._longest_edge is None:
            self._longest_edge = float(max(row_norms(self.rest[self.faces[:, k]] -
                                                     self.rest[self.faces[:, (k + 1) % 3]]).max()
                                           for k in range(3))) if len(self.faces) else 0.0
        return self._longest_edge

    def inside(self, point: np.ndarray, direction: np.ndarray, reach: float):
        """Whether ``point`` is inside the surface: the line through it along ``direction`` leaves
        the surface at its nearest crossing ahead (the face there turns outward along it), by the
        faces' orientation (outward where the enclosed volume is positive); None when it crosses
        nothing within ``reach``."""
        _, t, face = self._hits(point, direction, reach, behind=False)
        ahead = (t > 0) & (t <= reach)
        if not ahead.any():
            return None
        k = np.flatnonzero(ahead)[np.argmin(t[ahead])]
        return bool(self._turns(face[k:k + 1], direction)[0] * self.orientation > 0)

    @property
    def orientation(self) -> float:
        """+1 when the faces turn outward (the volume they enclose is positive), else -1."""
        if self._orientation is None:
            self._orient(*(self.rest[self.faces[:, k]] for k in range(3)))
        return self._orientation

    def _orient(self, a, b, c) -> None:
        """:attr:`orientation` from the faces' corners ``a``, ``b``, ``c`` (m, 3) in frame 0."""
        self._orientation = 1.0 if np.einsum("ij,ij->", a, np.cross(b, c)) >= 0 else -1.0

    def _crossings(self, point, direction, reach: float, behind: bool = True):
        """``(t (k,), faces (k, 3))``: where the line ``point + t direction`` crosses the faces
        (:meth:`_hits`, in order along it), and those faces."""
        _, t, face = self._hits(point, direction, reach, behind)
        return t, self.faces[face]

    def _hits(self, points: np.ndarray, direction: np.ndarray, reach, behind: bool = True):
        """``(line, t, face)``, each (k,): where the lines ``points[j] + t direction`` (``points``
        (L, 3) or one point, one ``direction`` for all) cross the faces, sorted by line, then place,
        then face (:meth:`_turns`: which way each turns along the lines).

        A line's crossings are those within ``reach`` (one for all or (L,) one a line) either side
        (ahead only unless ``behind``), and farther out those of the faces the grid offers it: a large
        face (:data:`_LARGE_FACES`), or one whose cube is next to the cube of one of its probes, points
        a cube apart at most from ``-reach`` (or 0) to ``reach`` (a face it crosses has its vertices
        within an edge of the crossing, so within two edges, a cube, of the nearest probe). The faces
        hashed in the cubes of every line's probes and next to them, and the large ones, are tested:
        first their bounding balls against the lines across ``direction`` (the lines are
        parallel: points in a plane), then Moller-Trumbore on the pairs left, the grid's rule on the
        pairs that cross (of more than one line: one line's faces are those the grid offers it)."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        direction = np.asarray(direction, dtype=np.float64)
        if not len(points):
            return np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0, dtype=np.int64)
        probes = self._probes(points, direction, reach, behind)
        cube = np.floor((probes - self._low) / self._cell).astype(np.int64)  # (L, count, 3)
        # the faces hashed in every cube next to a probe's of any line (a probe's cube clipped to two
        # cubes outside the grid, whose neighbours are outside it too), and the large faces: for one
        # line, the faces the grid offers it
        keys = ((np.minimum(np.maximum(cube.reshape(-1, 3), -2), self._shape + 1) @ self._strides)[:, None]
                + self._around).ravel()
        if self._cube_start is not None:
            taken = np.zeros(len(self._cube_start) - 1, dtype=bool)
            taken[keys] = True
            keys = np.flatnonzero(taken)
            begin, end = self._cube_start[keys], self._cube_start[keys + 1]
        else:
            keys = sorted_unique(keys)
            begin = np.searchsorted(self._cube_keys, keys)
            end = np.searchsorted(self._cube_keys, keys, side="right")
        near = np.concatenate([np.take(self._cube_face, _runs(begin, end)), self._large])
        # the bounding balls the lines pass, in the plane across the lines (a face a line crosses holds
        # the crossing within its ball): |c|^2 - 2 c.s + |s|^2 about the first line, with a margin far
        # above the rounding of those terms (1e-6 of the surface's size, :attr:`_passes`)
        across = self._across(direction)  # (3, 2)
        origin = points[0] @ across
        spot = points @ across - origin  # (L, 2)
        centroid = np.take(self._centres, near, axis=0) @ across - origin  # (N, 2)
        room = np.take(self._passes, near) - (centroid[:, 0] * centroid[:, 0] + centroid[:, 1] * centroid[:, 1])
        off = (-2.0 * spot) @ centroid.T
        off += (spot[:, 0] * spot[:, 0] + spot[:, 1] * spot[:, 1])[:, None]
        lines = len(points)
        if lines > 1:
            owner, k = np.divmod(np.flatnonzero(off <= room), len(near))  # (a 2-D nonzero is slower)
        else:
            k = np.flatnonzero(off[0] <= room)
            owner = np.zeros(len(k), dtype=np.int64)
        near = np.take(near, k)
        # Moller-Trumbore on those pairs (elementwise, a row's values whatever rows are beside it)
        a, e1, e2 = np.take(self._corner_rows, near, axis=1)
        x, y, z = (float(value) for value in direction)
        p = np.empty_like(e2)
        np.subtract(y * e2[:, 2], z * e2[:, 1], out=p[:, 0])
        np.subtract(z * e2[:, 0], x * e2[:, 2], out=p[:, 1])
        np.subtract(x * e2[:, 1], y * e2[:, 0], out=p[:, 2])
        det = np.einsum("ij,ij->i", e1, p)
        ok = np.abs(det) > 1e-300
        inv = 1.0 / np.where(ok, det, 1.0)
        s = (np.take(points, owner, axis=0) if lines > 1 else points[0]) - a
        u = np.einsum("ij,ij->i", s, p) * inv
        q = _cross(s, e1)
        v = (q[:, 0] * x + q[:, 1] * y + q[:, 2] * z) * inv
        ok &= u >= 0
        ok &= v >= 0
        ok &= u + v <= 1
        k = np.flatnonzero(ok)
        face = near[k]
        if lines > 1:  # of the crossings, those of the faces the grid offers the line
            gap = np.abs(self._face_cubes[face][:, None, :] - cube[owner[k]]).max(axis=2)
            kept = (gap <= 1).any(axis=1) | self._is_large[face]
            k, face = k[kept], face[kept]
        t = np.einsum("ij,ij->i", e2[k], q[k]) * inv[k]
        line = owner[k]
        order = np.lexsort((face, t, line))
        return line[order], t[order], face[order]

    def _turns(self, face: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """(k,): the normals of the faces ``face`` along ``direction`` (a sum of three products)."""
        normal = self._normals[face]
        x, y, z = (float(value) for value in direction)
        return normal[:, 0] * x + normal[:, 1] * y + normal[:, 2] * z

    def _probes(self, points: np.ndarray, direction: np.ndarray, reach, behind: bool) -> np.ndarray:
        """(L, count, 3): :meth:`_hits`' probes of every line, ``count`` a cube apart at most from
        ``-reach`` (or 0) to ``reach``; a line of fewer has its last again."""
        if np.ndim(reach) == 0:  # one reach for all
            count = min(math.ceil((2.0 if behind else 1.0) * float(reach) / self._cell), 4096) + 1
            along = np.linspace(-float(reach) if behind else 0.0, float(reach), count)
            return points[:, None, :] + (along[:, None] * direction)[None]
        reach = np.broadcast_to(np.asarray(reach, dtype=np.float64), (len(points),))
        counts = np.minimum(np.ceil((2.0 if behind else 1.0) * reach / self._cell), 4096).astype(np.int64) + 1
        probes = np.empty((len(points), int(counts.max(initial=1)), 3))
        for value in sorted_unique(reach):  # a loop over the few reaches
            rows = np.flatnonzero(reach == value)
            count = int(counts[rows[0]])
            along = np.linspace(-value if behind else 0.0, value, count)
            probes[rows, :count] = points[rows][:, None, :] + (along[:, None] * direction)[None]
            probes[rows, count:] = probes[rows, count - 1:count]
        return probes

    def _across(self, direction: np.ndarray) -> np.ndarray:
        """(3, 2): two orthonormal directions across ``direction`` (scalar arithmetic: one line), kept
        for the last direction asked (a node's queries run along its axis)."""
        key = direction.tobytes()
        if self._last_across[0] != key:
            self._last_across = (key, self._plane(direction))
        return self._last_across[1]

    @staticmethod
    def _plane(direction: np.ndarray) -> np.ndarray:
        """:meth:`_across` computed."""
        x, y, z = (float(value) for value in direction)
        if abs(x) <= abs(y) and abs(x) <= abs(z):  # direction x the axis it is least along
            first = (0.0, z, -y)
        elif abs(y) <= abs(z):
            first = (-z, 0.0, x)
        else:
            first = (y, -x, 0.0)
        size = math.sqrt(first[0] ** 2 + first[1] ** 2 + first[2] ** 2)
        first = tuple(value / size for value in first)
        second = (y * first[2] - z * first[1], z * first[0] - x * first[2], x * first[1] - y * first[0])
        size = math.sqrt(second[0] ** 2 + second[1] ** 2 + second[2] ** 2)
        return np.array([first, tuple(value / size for value in second)]).T

    @property
    def _balls(self):
        """``(centroids (3, m), radii (m,))``: every face's centroid (a row per coordinate) and the
        largest distance from it to the face's corners, in frame 0 (a ball that holds the face)."""
        if self._bounds is None:
            a, e1, e2 = self._triangles
            centroid = a + (e1 + e2) / 3.0
            radius = np.sqrt(np.max([((corner - centroid) ** 2).sum(axis=1)
                                     for corner in (a, a + e1, a + e2)], axis=0))
            self._bounds = (np.ascontiguousarray(centroid.T), radius)
        return self._bounds

    @property
    def _triangles(self):
        """``(a, b - a, c - a)``, each (m, 3): every face's first corner and its two edges from it, in
        frame 0 (one gather of each for the faces a line may cross)."""
        if self._corners is None:
            a, b, c = (self.rest[self.faces[:, k]] for k in range(3))
            self._corners = (a, b - a, c - a)
            if self._orientation is None:  # the line tests ask for it: from the corners at hand
                self._orient(a, b, c)
        return self._corners

    @property
    def _corner_rows(self) -> np.ndarray:
        """(3, m, 3): :attr:`_triangles` stacked (one gather of the three for a line's faces)."""
        if self._rows is None:
            self._rows = np.stack(self._triangles)
        return self._rows

    @property
    def _normals(self) -> np.ndarray:
        """(m, 3): every face's (b - a) x (c - a), in frame 0."""
        if self._cross_rows is None:
            self._cross_rows = _cross(*self._triangles[1:])
        return self._cross_rows

    def middle(self, point: np.ndarray, direction: np.ndarray, longest: float):
        """(3,): the middle of the chord that the line ``point + s direction`` (unit) cuts from the
        surface, between its nearest crossings on either side of ``point``; None when a side has none
        or the chord is longer than ``longest``."""
        t, _ = self._crossings(point, direction, longest)
        ahead, behind = t[t > 0], t[t < 0]
        if not len(ahead) or not len(behind):
            return None
        front, back = float(ahead.min()), float(behind.max())
        if front - back > longest:
            return None
        return point + 0.5 * (front + back) * direction

    def span(self, point: np.ndarray, direction: np.ndarray, reach: float):
        """``(front, back)``, ``front > back``: where the line ``point + s direction`` (unit) enters
        the surface (``s = back``) and leaves it next (``s = front``), for the stretch inside that holds
        ``point`` or else lies nearest it, within ``reach`` either side; None where the line crosses
        nothing there, or the crossings about that stretch do not alternate (a fold, an open end)."""
        return self.spans(point, direction, reach)[0]

    def spans(self, points: np.ndarray, direction: np.ndarray, reach) -> list:
        """:meth:`span` of the lines ``points[k] + s direction`` (``points`` (L, 3), one unit
        ``direction`` for all, ``reach`` one for all or (L,) one a line), in one query
        (:meth:`_hits`): each line's stretches inside (an entry, then an exit), the nearest one."""
        lines = len(np.asarray(points).reshape(-1, 3))
        line, place, face = self._hits(points, direction, reach)
        leaves = self._turns(face, direction) * self.orientation > 0
        same = line[1:] == line[:-1]
        inside = np.flatnonzero(same & ~leaves[:-1] & leaves[1:])
        gap = np.maximum(np.maximum(place[inside], -place[inside + 1]), 0.0)  # 0: the stretch holds it
        first = inside[np.lexsort((inside, gap, line[inside]))]
        first = first[np.concatenate([[True], line[first][1:] != line[first][:-1]])] if len(first) else first
        answers = [None] * lines
        for i in first.tolist():  # a loop over the lines
            answers[line[i]] = (float(place[i + 1]), float(place[i]))
        return answers


_LARGE_FACES = 0.01
"""The fraction of faces, those of the largest bounding balls, that :class:`Chords` does not hash but
offers to every line: the grid's cubes are then twice the radius of the rest (a few long faces would
otherwise make every cube, and the faces near a line, several times larger)."""
_NEIGHBOURS = np.stack(np.meshgrid(*[np.arange(-1, 2)] * 3, indexing="ij"), -1).reshape(-1, 3)
"""(27, 3) int: the offsets of a cube of a grid and its neighbours."""


def _runs(begin: np.ndarray, end: np.ndarray) -> np.ndarray:
    """The indices ``begin[k] .. end[k] - 1`` of every run k, concatenated (no loop over the runs)."""
    size = end - begin
    offsets = np.cumsum(size)  # where each run ends in the concatenation
    return np.repeat(begin - offsets + size, size) + np.arange(offsets[-1] if len(offsets) else 0)


def centre_disagreement(R1, t1, R2, t2, c) -> float:
    """RMS over the frames of the distance between the images of the centre ``c`` under the two
    motions: 0 for the pivot of two rigid parts, larger when either part is not rigid."""
    gap = np.einsum("tij,j->ti", R1 - R2, c) + t1 - t2
    return float(np.sqrt((gap ** 2).sum(axis=1).mean()))


def least_disagreement(R1, t1, R2, t2, reach: float) -> float:
    """A lower bound of :func:`centre_disagreement` ``(R1, t1, R2, t2, c)`` over every centre ``c`` no
    farther than ``reach`` from the origin, as that function computes it (its rounding allowed for): the
    RMS of the least-squares residual of ``(R1_t - R2_t) c = t2_t - t1_t`` over all of space.

    A fit that a choice drops whenever its disagreement exceeds a bound, or whose rival wins whenever
    it does, need not place its centre (a hinge's placement along its axis, the costly part of a fit)
    where this bound decides already. The residual is that of ``t2 - t1`` off the span of an
    orthonormal basis of the columns of the stacked ``R1_t - R2_t`` (a QR factorisation: no division
    by the normal matrix's small eigenvalues, which a hinge's axis has; where the columns are
    dependent the span holds theirs, so the bound only gets lower)."""
    return _least_bound(*_least_terms(R1, t1, R2, t2), reach)


def _least_terms(R1, t1, R2, t2) -> tuple[float, float]:
    """``(the residual's RMS, the RMS sizes of t1 and t2 summed)``: :func:`least_disagreement` before
    its allowance for rounding, which the centre's reach sets."""
    A = (R1 - R2).reshape(-1, 3)
    b = (t2 - t1).reshape(-1)
    basis = np.linalg.qr(A)[0]
    off = b - basis @ (basis.T @ b)
    frames = max(len(R1), 1)
    return (math.sqrt(float(off @ off) / frames),
            math.sqrt(float((t1 * t1).sum()) / frames) + math.sqrt(float((t2 * t2).sum()) / frames))


def _least_bound(value: float, sizes: float, reach: float) -> float:
    """:func:`least_disagreement` from :func:`_least_terms`: the rounding of both computations is a few
    units of the last place of the terms' sizes, those of the motions themselves (centre_disagreement
    adds t1 and t2 to the products one at a time, and a rotation's entries are at most 1); 1e-9 of
    them is seven orders of magnitude beyond it."""
    return (1.0 - 1e-9) * value - 1e-9 * (sizes + 6.0 * reach)


def _rigid_sides(edges: np.ndarray, motion: np.ndarray, node: int, piece=None) -> list[np.ndarray]:
    """For each skeleton edge at motion node ``node``: the edges whose segments move with it.

    Between motion boundaries the surface moves rigidly, whatever topological nodes (saddles, tips)
    lie in it. The side of incident edge (node, other) is therefore the edge itself when ``other`` is a
    motion node, else every edge touching the piece of the skeleton that holds ``other`` once all
    motion nodes are removed (``piece``, (N,) int: :func:`_rigid_pieces`, computed here if not given).
    """
    if piece is None:
        piece = _rigid_pieces(edges, motion)
    sides = []
    for edge in np.flatnonzero((edges == node).any(axis=1)):
        other = edges[edge, 0] if edges[edge, 1] == node else edges[edge, 1]
        if motion[other]:
            sides.append(np.array([edge]))
            continue
        touch = (~motion[edges] & (piece[edges] == piece[other])).any(axis=1)
        sides.append(np.flatnonzero(touch))
    return sides


def _rigid_pieces(edges: np.ndarray, motion: np.ndarray) -> np.ndarray:
    """(N,) int: the piece of every skeleton node once the motion nodes are removed."""
    keep = ~motion[edges[:, 0]] & ~motion[edges[:, 1]]
    return components(edges[keep], len(motion))[1]


def on_edges(segments: np.ndarray, edges: np.ndarray, n_edges: int) -> np.ndarray:
    """(n,) bool: the vertices whose segment (``segments`` (n,) int, -1 for none) is one of ``edges``;
    ``np.isin`` by a lookup table of the ``n_edges`` skeleton edges."""
    table = np.zeros(n_edges + 1, dtype=bool)  # the last entry stands for -1
    table[np.asarray(edges, dtype=np.int64)] = True
    return table[segments]


def refine_joints(skeleton, segments: np.ndarray, vertices: np.ndarray, f: np.ndarray,
                  margin: float = 1.0, band: float = 3.0, regularization: float = 1e-2,
                  max_shift: float | None = None, min_points: int = 12, deviation: np.ndarray | None = None,
                  fits: RigidFits | None = None, anchors: "LimbAnchors | None" = None,
                  weights: np.ndarray | None = None, faces: np.ndarray | None = None,
                  motions: dict | None = None, nearest: bool | None = None):
    """The skeleton with a joint centre fitted to every motion node that allows one (its
    ``joint_positions``; the others keep None).

    The two rigid parts are the surface on either side of the node's boundary up to the next motion
    boundaries (:func:`_rigid_sides`: through topological nodes, so a joint next to a saddle, a shoulder
    where the arm meets the torso, sees the torso as one part), within ``margin + band`` contour radii
    of the node and outside every motion node's bending zone.

    Parameters
    ----------
    skeleton : Skeleton (not changed)
    segments : (n,) int, skeleton edge of every vertex (:func:`kinskel.skeleton.embed`)
    vertices : (T, n, 3) float
    f : (n,) float
    margin : float
        Vertices closer in f to a motion node than ``margin`` times its boundary contour's radius are in
        its bending zone and are not used for the fit.
    band : float
        Only vertices within ``margin + band`` radii of the node (in 3D, frame 0) are used: the part of
        each side next to the joint, which a missed articulation farther along does not disturb.
    regularization : float
        See :func:`joint_centre`.
    max_shift : float, optional
        A centre farther than this many contour radii from the barycenter is rejected. By default
        ``margin + band``: the ball whose points fixed the fit; a centre beyond it is an extrapolation.
        (It was 1.5 radii: a wide blend's profile can peak two or three radii from its pivot, and
        such nodes lost their joint. Tuning seeds 0-79, fitted recall 419 -> 422 of 443 noise-free,
        406 -> 411 with noise; 3.5 radii gave the same.)
    min_points : int
        Fewest vertices a side needs for its fit.
    deviation : (n,) float, optional
        L_d of every vertex: each side is fitted on its most rigid vertices (see :func:`rigid_part`).
    fits : RigidFits, optional
        The fits of ``vertices`` to reuse (those of earlier rounds); by default a new one.
    anchors : LimbAnchors, optional
        Where hinges take their free coordinate, for this skeleton and ``segments``; given, it keeps the
        contour radii computed here for its later calls; by default a new one.
    weights : (n,) float, optional
        What each vertex stands for in the fits and means (:func:`weighted_quantile`: the input
        vertices carried by a vertex of a simplified surface); None: every vertex alike. A given
        ``fits`` has its own.
    faces : (m, 3) int, optional
        The surface's faces: a hinge's free coordinate is then the middle of its axis's chord across
        the limb where it has one (:class:`Chords`; a given ``anchors`` has its own).
    motions : dict, optional
        Filled with node id -> ``(R1, t1, R2, t2)``, the two sides' rigid motions, for every node
        given a centre.
    nearest : bool, optional
        Fit each node's parts again on the vertices of its sides nearer its joint than any other's
        (:func:`_near_uses`), and keep that fit where they turn against each other as its sides do
        (:data:`_NEAR_TURN`) and carry its centre to one place as closely (:func:`centre_disagreement`:
        under sharp blends the sides' fit is exact already). By default, for a final skeleton's joints
        (``anchors`` placing hinges by the bones): the articulation tests keep the fits they were
        chosen with. (Tuning seeds 0-79 and 100-199, mean 3D error of the fitted centres noise-free
        0.475 -> 0.433%, under sharp blends 0.261 -> 0.240%, wide 0.647 -> 0.587%, 900 -> 901 of 936
        matched; with noise 0.1% 0.719 -> 0.717%, sharp 0.387 -> 0.353%, wide 0.980 -> 1.002%, 884 ->
        883 matched.)

    Returns
    -------
    Skeleton, a new one (:meth:`~kinskel.skeleton.Skeleton.with_joints`)
    """
    segments = np.asarray(segments)
    f = np.asarray(f, dtype=np.float64)
    max_shift = margin + band if max_shift is None else max_shift
    fits = RigidFits(vertices, weights=weights) if fits is None else fits
    if fits.vertices.shape[0] < 2 or not skeleton.motion_nodes:
        return skeleton.with_joints({})
    rest = fits.rest
    edges = np.asarray(skeleton.edges)
    motion = np.array([node.kind == "motion" for node in skeleton.nodes])
    piece = _rigid_pieces(edges, motion)
    incident = {node.id: np.flatnonzero((edges == node.id).any(axis=1)) for node in skeleton.motion_nodes}
    radius = _contour_radii(skeleton, incident, segments, rest, f, min_points, weights, fits.radii)
    bending = _bending_zones(skeleton, incident, radius, segments, f, margin)
    if anchors is None:
        anchors = LimbAnchors(skeleton, segments, rest, f, radius, piece, weights=weights, bones=True,
                              chords=None if faces is None else Chords(rest, faces), memo=fits.centres)
    else:
        anchors.radius.update(radius)
    chosen = []  # (node, its ball, the points of its two sides), all fitted in one batch below
    # a node's ball is a function of its sides, barycenter and radius, and its points of those and the
    # bending zones within the ball: both kept in the anchors' memo (the next rounds' skeletons keep
    # most nodes and their sides as they are, and the zones near them)
    memo = {} if anchors.memo is None else anchors.memo
    held = (rest, f, deviation, weights)
    for node in skeleton.motion_nodes:  # a loop over the few motion nodes
        if node.id not in radius or len(incident[node.id]) != 2:
            continue
        sides, packed = anchors._side_record(node)  # the anchors' sides of the same skeleton: found once
        near = (margin + band) * radius[node.id]
        key = ("ball", *map(id, held), *packed, node.positions[0].tobytes(), float(near))
        if key not in memo:
            memo[key] = (held, _ball(rest, np.logical_or.reduce(sides), node.positions[0], near))
        ball = memo[key][1]
        key = ("uses", *map(id, held), *packed, np.packbits(ball).tobytes(), np.packbits(bending & ball).tobytes(),
               float(node.f), float(margin * radius[node.id]), int(min_points))
        if key not in memo:
            memo[key] = (held, _node_uses(sides, ball, bending, f, node.f, margin * radius[node.id], min_points,
                                          deviation, weights))
        uses = memo[key][1]
        if uses is not None:
            chosen.append((node, ball, uses))
    fit = functools.partial(_fit_centres, fits=fits, anchors=anchors, radius=radius,
                            regularization=regularization, max_shift=max_shift)
    fitted, bends, found = fit([(node, uses) for node, _, uses in chosen])
    if anchors.bones if nearest is None else nearest:
        centres = {key: found[key][0] for key in fitted}  # the accepted centres only
        near = _near_uses(chosen, centres, anchors, incident, len(edges), segments, f, bending, radius, margin,
                          min_points, deviation, weights)
        # a node whose near parts turn by less than a half of its sides' turn keeps its sides' fit
        # whatever its near centre: that centre is not placed (the costly part of a fit)
        # and one whose near parts disagree on any centre by more than its sides' fit does (a lower
        # bound, least_disagreement) keeps its sides' fit too: that centre is not placed either
        more, more_bends, found_near = fit(near, least_turn={node.id: _NEAR_TURN * found[node.id][2]
                                                            for node, _ in near},
                                           beaten={node.id: bends[node.id][2] for node, _ in near
                                                   if node.id in fitted})
        for node, _ in near:  # a node whose near points give no centre keeps its sides' one
            if node.id in more and (node.id not in fitted or more_bends[node.id][2] <= bends[node.id][2]):
                # the node's bend and residual stay its sides': near points carry the centre to one
                # place more closely for being near it, not for fitting better, and the tests' parts
                # (kinskel.articulations._part_fits) are weighed against the sides' fit
                fitted[node.id], found[node.id] = more[node.id], found_near[node.id]
    if motions is not None:
        motions.update({key: value[1] for key, value in found.items() if key in fitted})
    return skeleton.with_joints(fitted, bends)


def _node_uses(sides, ball, bending, f, node_f: float, zone: float, min_points: int, deviation, weights,
               own=None):
    """The points to fit each of a node's two ``sides`` ((n,) bool each) to: their vertices in ``ball``
    ((n,) bool) out of ``bending`` ((n,) bool, :func:`_side_points`), the most rigid of them by L_d
    ``deviation`` (:func:`rigid_part`, when given), out of the node's ``own`` bending zone ((n,) bool,
    optional) where a side keeps enough points without it; None where a side has too few."""
    uses = []
    for members in sides:
        use = _side_points(members, ball, bending, f, node_f, zone, min_points)
        if use is None:
            return None
        # a blend's ring at its own joint moves with both sides (a wide blend's weights stop changing
        # there, so its L_d is low and rigid_part would take it): fit each side away from it if it can
        if deviation is not None and own is not None:
            away = use[~own[use]]
            if len(away) >= min_points:
                uses.append(rigid_part(away, deviation, min_points, weights))
                continue
        uses.append(use if deviation is None else rigid_part(use, deviation, min_points, weights))
    return uses


def _fit_centres(chosen: list, fits: "RigidFits", anchors: "LimbAnchors", radius: dict, regularization: float,
                 max_shift: float, least_turn: dict | None = None, beaten: dict | None = None):
    """The joint centres of ``chosen`` (a list of (node, [side 1's points, side 2's points])), their
    sides' motions fitted in one batch: ``(fitted, bends, found)``, node id -> its positions (T, 3)
    where the centre is accepted (inside the surface, within ``max_shift`` contour radii of the
    barycenter), node id -> (turn, its noise, residual) and node id -> (c (3,), the sides' motions
    (R1, t1, R2, t2), their turn) for every node; ``least_turn`` (node id -> degrees), optional: a node
    whose sides turn by less is left out of all three; ``beaten`` (node id -> a residual), optional: so
    is a node whose residual would exceed that one whatever its centre (:func:`least_disagreement`)."""
    fits.prefetch([use for _, uses in chosen for use in uses], with_noise=True)
    fitted, bends, found = {}, {}, {}
    for node, uses in chosen:
        (R1, t1, noise1), (R2, t2, noise2) = (fits.motions(use, with_noise=True) for use in uses)
        if least_turn is not None and rotation_range(R1, R2) < least_turn[node.id]:
            continue  # the turn that fits.relative gives below, before the centre it would cost
        if beaten is not None and node.id in beaten and \
                fits.least_disagreement(R1, t1, R2, t2, anchors.reach(node)) > beaten[node.id]:
            continue  # the residual that fits.relative gives below would exceed it
        c, positions = anchors.centre(node, R1, t1, R2, t2, regularization, float(np.hypot(noise1, noise2)))
        turn, residual = fits.relative(R1, t1, R2, t2, c)
        bends[node.id] = (turn, float(np.degrees(np.hypot(noise1, noise2))), residual)
        found[node.id] = (c, (R1, t1, R2, t2), turn)
        if np.isfinite(positions).all() and np.linalg.norm(c - node.positions[0]) <= max_shift * radius[node.id]:
            fitted[node.id] = positions
    return fitted, bends, found


_NEAR_TURN = 0.5
"""The near points of a node's sides (:func:`_near_uses`) stand for its parts while they turn against
each other by at least this fraction of its sides' turn: below it they lie on one body (a contour away
from its joint, whose ball holds little of one part) and the sides' fit stays."""


def _near_uses(chosen, centres: dict, anchors, incident, n_edges, segments, f, bending, radius, margin, min_points,
               deviation, weights) -> list:
    """(node, [side 1's points, side 2's points]) of the nodes of ``chosen`` ((node, ball, sides'
    points)): the vertices of its sides nearer its joint than any other motion node's (``centres``,
    node id -> (3,), the accepted centres of :func:`_fit_centres`; a node without one counts at its
    barycenter), its own bending zone only where a side has too few points without it; the nodes where
    a side has too few even so are left out.

    A limb's surface follows its bone only where the skin weights leave it to that bone alone; under
    wide blends (inverse-distance weights) no vertex of a short segment does, and the vertices nearer
    the next joint move partly with the bones beyond it, which turn about that joint: a fit that takes
    them in has its pivot pulled toward it. A vertex nearer this joint than any other is blended with
    this joint's own two bones mostly, a blend that turns about this joint's pivot and keeps it (to
    first order in the bend), so the others' bending zones and what lies beyond them are left out. This
    node's own zone is left out too where a side keeps enough points without it: a blend's weights stop
    changing at its joint, so the ring there moves almost rigidly, halfway between the two bones, with
    a low L_d that the rigid-part choice would take for rigid (tuning seeds 0-79 and 100-199, matched /
    extra / 3D %: noise-free 909 / 34 / 0.432 -> 911 / 32 / 0.437, noisy 893 / 49 / 0.712 -> 894 / 48 /
    0.662)."""
    rest = anchors.rest
    sites = np.array([centres.get(node.id, node.positions[0]) for node, _, _ in chosen])
    near = []
    for k, (node, ball, whole) in enumerate(chosen):  # a loop over the few motion nodes
        zone = margin * radius[node.id]
        own = on_edges(segments, incident[node.id], n_edges) & (np.abs(f - node.f) < zone)
        ball = _nearer(rest, ball, sites[k], np.delete(sites, k, axis=0))
        uses = _node_uses(anchors._sides(node), ball, bending & ~own, f, node.f, zone, min_points, deviation,
                          weights, own)
        if uses is not None and not all(map(np.array_equal, uses, whole)):  # the same points: the same fit
            near.append((node, uses))
    return near


def _nearer(rest: np.ndarray, ball: np.ndarray, site: np.ndarray, others: np.ndarray) -> np.ndarray:
    """(n,) bool: the vertices of ``ball`` ((n,) bool) nearer ``site`` (3,) than every point of
    ``others`` (k, 3), in ``rest`` (n, 3)."""
    index = np.flatnonzero(ball)
    points = rest[index]
    mine = row_norms(points - site)
    # the squares to every other site in one (k, m) array per coordinate, summed in row_norms' order;
    # the root of their least is the least of row_norms' values (sqrt is monotone): the same values
    x, y, z = (points[:, j, None] - others[:, j] for j in range(3))
    closest = np.sqrt((x * x + y * y + z * z).min(axis=1, initial=np.inf))
    keep = np.zeros(len(rest), dtype=bool)
    keep[index[mine <= closest]] = True
    return keep


RIGID_FACTOR = 2.0
"""A vertex is rigid for a fit when its L_d is at most this times the 10th percentile of its part's: under
noise, L_d of rigid vertices is that of the noise, within a factor well under 2; a bending zone (a wide
blend) is well above it."""


def rigid_part(index: np.ndarray, deviation: np.ndarray, min_points: int,
               weights: np.ndarray | None = None) -> np.ndarray:
    """The most rigid of the vertices ``index``: L_d at most :data:`RIGID_FACTOR` times their 10th
    percentile (weighted by ``weights`` (n,) if given; all of them when fewer than ``min_points``
    would be left)."""
    values = deviation[index]
    floor = weighted_quantile(values, 0.1, None if weights is None else weights[index])
    rigid = index[values <= RIGID_FACTOR * floor]
    return rigid if len(rigid) >= min_points else index


def _contour_radii(skeleton, incident: dict, segments, rest, f, min_points: int, weights=None,
                   memo: dict | None = None) -> dict:
    """Radius of every motion node's boundary contour (:func:`_contour_radius`; nodes with too few
    vertices around are left out)."""
    radius = {}
    for node in skeleton.motion_nodes:  # a loop over the few motion nodes
        value = _contour_radius(node, incident[node.id], len(skeleton.edges), segments, rest, f, min_points,
                                weights, memo)
        if value is not None:
            radius[node.id] = value
    return radius


_RADIUS_BAND = 0.25
"""The contour radius is measured on the vertices within this many radii (in f) of the node's level."""


def _contour_radius(node, incident: np.ndarray, n_edges: int, segments, rest, f, min_points: int,
                    weights=None, memo: dict | None = None):
    """The mean distance from a motion node's barycenter to the vertices of its ``incident`` edges'
    segments within :data:`_RADIUS_BAND` of this radius of its level (weighted by ``weights`` (n,) if
    given), and at least the ``2 min_points`` nearest it; None when fewer are around.

    A first estimate from the ``2 min_points`` vertices nearest the level sets the band: that count
    alone covers a narrower strip of the limb, and a smaller part of the contour's way round, at every
    4x of faces. ``memo`` (dict, optional): where the answers are kept for
    the next skeletons of the same ``rest`` (``RigidFits.radii``), under the vertices, the node's level
    and barycenter (by value) and ``f`` and ``weights`` (by identity: the entry holds them)."""
    near = np.flatnonzero(on_edges(segments, incident, n_edges))
    if len(near) < 2 * min_points:
        return None
    key = None if memo is None else (near.tobytes(), float(node.f), node.positions[0].tobytes(), id(f),
                                     id(weights), min_points)
    if key is not None and key in memo:
        return memo[key][2]
    df = np.abs(f[near] - node.f)
    strip = quantile(df, min(1.0, 2.0 * min_points / len(near)))
    value = _mean_distance(rest, near[df <= strip], node.positions[0], weights)
    value = _mean_distance(rest, near[df <= max(strip, _RADIUS_BAND * value)], node.positions[0], weights)
    value = value if value > 0 else None
    if key is not None:
        memo[key] = (f, weights, value)
    return value


def _mean_distance(rest, index, centre, weights=None) -> float:
    """Mean distance from ``centre`` (3,) of the vertices ``index`` of ``rest`` (n, 3), weighted by
    ``weights`` (n,) if given."""
    distance = row_norms(rest[index] - centre)
    return float(distance.mean() if weights is None else np.average(distance, weights=weights[index]))


def _bending_zones(skeleton, incident: dict, radius: dict, segments, f, margin: float) -> np.ndarray:
    """(n,) bool: vertices of a motion node's two segments within ``margin`` radii of it in f."""
    zones = {node_id: (skeleton.nodes[node_id].f, margin * rho) for node_id, rho in radius.items()}
    return zone_vertices(np.asarray(skeleton.edges), segments, f, zones)


def zone_vertices(edges: np.ndarray, segments: np.ndarray, f: np.ndarray, zones: dict) -> np.ndarray:
    """(n,) bool: the vertices whose segment (``segments`` (n,), the skeleton edge of each, -1 for none)
    ends at a node of ``zones`` (node id -> (its f, a width)) and whose f is within that width of the
    node's: the union of every node's test on its own segments, in one pass over the vertices and the
    two ends of their segments (``edges`` (K, 2)) instead of one pass per node."""
    n_nodes = max(int(edges.max(initial=-1)), max(zones, default=-1)) + 1
    level, width = np.zeros(n_nodes), np.full(n_nodes, -np.inf)  # no zone: no vertex is within
    for node_id, (node_f, half) in zones.items():  # a loop over the few motion nodes
        level[node_id], width[node_id] = node_f, half
    on = np.flatnonzero(segments >= 0)
    segment, value = segments[on], f[on]
    near = np.zeros(len(on), dtype=bool)
    for end in range(2):  # the two ends of every vertex's segment, each a lookup by segment
        node = edges[:, end]
        near |= np.abs(value - level[node][segment]) < width[node][segment]
    inside = np.zeros(len(f), dtype=bool)
    inside[on[near]] = True
    return inside


def _ball(rest: np.ndarray, among: np.ndarray, centre: np.ndarray, radius: float) -> np.ndarray:
    """(n,) bool: the vertices of ``among`` (n,) bool within ``radius`` of ``centre`` (3,) in ``rest`` (n, 3)
    (the distances of those only; the others are False)."""
    index = np.flatnonzero(among)
    ball = np.zeros(len(rest), dtype=bool)
    ball[index] = row_norms(rest[index] - centre) <= radius
    return ball


def _side_points(members, ball, bending, f, node_f: float, zone: float, min_points: int):
    """The vertices of one side to fit its motion to: its members in the ball and out of every bending
    zone; on a short side, those outside half this node's zone, else all in the ball; None when fewer
    than ``min_points``."""
    near = np.flatnonzero(members & ball)  # the tests on the ball's few vertices only
    use = near[~bending[near]]
    if len(use) < min_points:  # a short side: take what is outside this node's zone
        use = near[np.abs(f[near] - node_f) >= 0.5 * zone]
    if len(use) < min_points:
        use = near
    return use if len(use) >= min_points else None
