"""Motion boundaries: contours of f whose mean edge-length deviation is a significant local maximum
(paper section 3.1).

Along each arc of the Reeb graph, the contours in order of f form a profile of mean L_d; its local maxima
are the candidate boundaries. A maximum counts when its topographic prominence (how far the profile must
descend on both sides before reaching a higher value, as scipy.signal.find_peaks measures it) is at least
``prominence`` times the range over the surface, both measured on the square root of the contours' mean
L_d (an RMS length change). Noise on a rigid part makes bumps far below that, and the measure does not
depend on the units or the frame count.

An articulation next to a saddle of f (a knuckle where a finger meets the palm) peaks at the very end of
its arc, where a profile cut at the arc's end shows no peak at all. Each arc's profile is therefore
extended past both of its end nodes by the arcs that continue it on the far side
(:func:`_continuation`); peaks are looked for on the extended profile and kept when they fall on the
arc's own contours, so that each is found once, on the arc where it is highest. An arc whose upper end
has no continuation (a maximum of f, where the fronts from several tips meet, as they do at a shoulder
between the arm's and the head's) ends its profile with a zero, so that a profile still rising at that
end peaks there. The lower ends are tips of the shape, where the profile starts from the tip's own
(rigid, low) contours. A peak whose hill straddles a node where branches meet stands for an
articulation of each branch (:func:`_split_at_node`).

Noise on the vertices makes narrow bumps in the profiles, one or two contours wide, where an
articulation's bending zone spans about a limb's width: a Gaussian along the profile, applied before the
peaks are looked for, removes the former and keeps the latter. Noise also raises every contour's mean
L_d by the same amount, which the profiles take off before their root (:func:`noise_share`).

Cost: a loop over the arcs of the (small) graph, each a 1-D peak search. The smoothing and the peak
search are a few lines of numpy (:func:`smooth_profile`, :func:`prominent_peaks`) that give exactly what
scipy.ndimage.gaussian_filter1d and scipy.signal.find_peaks give: importing those two would cost a
command 0.8 s, four times the Horse's whole extraction.
"""

from __future__ import annotations

import numpy as np

from .reeb import ReebGraph

__all__ = ["motion_boundaries", "smooth_profile", "prominent_peaks", "noise_share"]


def noise_share(contour_deviation: np.ndarray) -> float:
    """What the profiles take off every contour's mean L_d (``contour_deviation``, the contours looked
    along) before their root: the noise's share, at most, the lowest contour's mean.
    Noise independent of the motion on every vertex and frame adds its own variance to each edge's length
    variance, 2 sigma^2 (T - 1) for any edge, long or short (:func:`kinskel.deviation.edge_length_deviation`):
    every contour's mean L_d is the motion's share plus the same noise share. The root of the sum shows a
    joint whose length changes s^2 are small beside the noise's n^2 as sqrt(s^2 + n^2) - n ~ s^2 / (2 n)
    above the rigid parts' contours, not s: the noise flattens weak peaks against strong ones by s / (2 n),
    and the prominence test, a fraction of the range, drops them. The lowest contour's mean bounds the noise
    share from above (it holds that share and a motion's, none or more), so taking it off takes no
    contour's motion share below the lowest's; without noise it is about 0 on any shape with a rigid
    contour, and the profiles do not change. A higher estimate of the share (the contours' 10th percentile,
    0.92 of the bench's 2 sigma^2 (T - 1) on tuning seeds 213, 239, 269, against 0.77-0.88 for the lowest)
    took off a wide blend's noise-free floor (seed 100: 1.7% of its largest mean, its joint moved 1.4%) and,
    under noise, clipped contours to 0, whose roots' scatter moved peaks: seeds 100-199 with noise lost 6
    joints and gained 8 extra nodes."""
    return max(float(contour_deviation.min()), 0.0) if len(contour_deviation) else 0.0


def smooth_profile(values: np.ndarray, sigma: float, truncate: float = 4.0) -> np.ndarray:
    """(L,) float64: ``values`` (L,) convolved with a Gaussian of standard deviation ``sigma`` (in
    samples) cut at ``truncate`` sigmas, the ends extended by their own values: scipy's
    ``gaussian_filter1d(values, sigma, mode="nearest")`` to the last bit (the same weights, summed in the
    same order: outermost pair of taps first)."""
    radius = int(truncate * float(sigma) + 0.5)
    taps = np.exp(-0.5 / (sigma * sigma) * np.arange(-radius, radius + 1) ** 2)
    taps = taps / taps.sum()
    values = np.asarray(values, dtype=np.float64)
    padded = np.pad(values, radius, mode="edge")
    length = len(values)
    out = values * taps[radius]
    for k in range(radius, 0, -1):  # a loop over the (few) taps, each over the whole profile
        pair = padded[radius - k:radius - k + length] + padded[radius + k:radius + k + length]
        out += pair * taps[radius + k]
    return out


def prominent_peaks(values: np.ndarray, prominence: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The local maxima of ``values`` (L,) whose topographic prominence is at least ``prominence``, as
    ``scipy.signal.find_peaks(values, prominence=prominence)`` finds them.

    A maximum is a sample, or the middle of a flat run (rounded down), higher than both neighbours; the
    ends never are. Its bases are the lowest samples on each side before a higher one (nearest the peak
    among equals); its prominence is its height above the higher base.

    Returns
    -------
    peaks, left_bases, right_bases : (P,) int64 indices
    """
    values = np.asarray(values, dtype=np.float64)
    starts = np.flatnonzero(np.r_[True, values[1:] != values[:-1]])  # runs of equal values
    ends = np.r_[starts[1:], len(values)] - 1
    level = values[starts]
    top = np.flatnonzero((level[1:-1] > level[:-2]) & (level[1:-1] > level[2:])) + 1
    peaks = (starts[top] + ends[top]) // 2
    left = np.empty(len(peaks), dtype=np.int64)
    right = np.empty(len(peaks), dtype=np.int64)
    for i, peak in enumerate(peaks):  # a loop over the (few) maxima of one profile
        higher = np.flatnonzero(values > values[peak])
        first = higher[higher < peak][-1] + 1 if (higher < peak).any() else 0
        last = higher[higher > peak][0] if (higher > peak).any() else len(values)
        left[i] = peak - int(np.argmin(values[first:peak + 1][::-1]))
        right[i] = peak + int(np.argmin(values[peak:last]))
    height = values[peaks] - np.maximum(values[left], values[right])
    keep = height >= prominence
    return peaks[keep], left[keep], right[keep]


def _continuation(reeb: ReebGraph, root: np.ndarray, node: int, arc: int, upward: bool,
                  min_length: int = 4, depth: int = 3) -> np.ndarray:
    """The profile that continues ``arc`` through ``node``: along the arcs that leave ``node`` on the
    far side (upward: arcs starting at ``node``; downward: arcs ending there), ordered away from the node.

    An arc with fewer than ``min_length`` contours (two saddles close together) is followed through its
    own far node, up to ``depth`` arcs away. Several continuing arcs are combined by their element-wise
    maximum over their common length: a peak inside ``arc`` must stand out against all of them.
    """
    side = 0 if upward else 1
    profiles = []
    for other in np.flatnonzero(reeb.arcs[:, side] == node):  # the few arcs at one node
        if other == arc:
            continue
        ids = reeb.arc_contours(int(other))
        profile = root[ids] if upward else root[ids[::-1]]
        if len(profile) < min_length and depth > 0:
            far = int(reeb.arcs[other, 1 - side])
            if far != node:
                profile = np.concatenate([profile, _continuation(reeb, root, far, int(other), upward,
                                                                 min_length, depth - 1)])
        if len(profile):
            profiles.append(profile)
    if not profiles:
        return np.zeros(0)
    length = min(len(p) for p in profiles)
    return np.max([p[:length] for p in profiles], axis=0)


def _split_at_node(reeb: ReebGraph, root: np.ndarray, node: int, arc: int, upward: bool,
                   height: float) -> list:
    """Boundaries for a peak whose hill straddles ``node``, where two or more branches meet.

    A contour just past a saddle where branches merge (the pelvis above both legs) encircles all of
    them: a peak there stands for an articulation of each branch (both hips), which the Reeb graph can
    only place at the branches' ends. Each branch whose profile rises by ``height`` to its end at
    ``node`` gets its end contour; none qualifying leaves the peak where it is (returns []).
    """
    # the branches: the other arcs on the node's far side (upward: starting at it; else ending at it)
    branches = [int(a) for a in np.flatnonzero(reeb.arcs[:, 0 if upward else 1] == node) if a != arc]
    if len(branches) < 2:
        return []
    ends = []
    for branch in branches:
        ids = reeb.arc_contours(branch)
        if len(ids) < 2:
            continue
        profile = root[ids] if not upward else root[ids[::-1]]  # toward the node
        tail = profile[-3:]
        if profile[-1] >= tail.max() and profile[-1] > profile[-2] and \
                profile[-1] - profile.min() >= height:
            ends.append(int(ids[-1] if not upward else ids[0]))
    return ends


def motion_boundaries(reeb: ReebGraph, contour_deviation: np.ndarray, diameter: float = 0.0,
                      prominence: float = 0.1, smoothing: float = 0.006, arcs=None,
                      through_nodes: bool = True) -> np.ndarray:
    """Contours that locally maximise the mean deviation along their arc (see the module docstring).

    Parameters
    ----------
    reeb : ReebGraph, with evenly spaced contours (``reeb_graph(..., spacing=...)``) when ``smoothing``
    contour_deviation : (C,) float, mean L_d of every contour of ``reeb``
    diameter : float, the geodesic diameter of the surface (:attr:`kinskel.surface.Surface.diameter`),
        the unit of ``smoothing``
    prominence : float, fraction of the range of the contours' RMS deviation over the arcs looked along
    smoothing : float, standard deviation of the Gaussian that smooths each (extended) profile before
        its peaks are looked for, as a fraction of ``diameter``; 0 for none. The defaults are those of
        :class:`kinskel.ExtractParams`.
    arcs : (A',) int, optional, the arcs to look along (default all: one connected piece of a surface
        is looked at alone by giving its arcs)
    through_nodes : bool, extend the profiles through the arcs' end nodes (default True)

    Returns
    -------
    (B,) int64 contour indices, grouped by arc and in increasing f along each arc
    """
    arcs = np.arange(len(reeb.arcs)) if arcs is None else np.asarray(arcs, dtype=np.int64)
    sigma = _smoothing_in_contours(reeb, smoothing, diameter)
    live = np.isin(reeb.contour_arc, arcs) & (reeb.contour_arc >= 0)
    if not live.any():
        return np.zeros(0, dtype=np.int64)
    # L_d is a square of lengths: joints that bend a little score orders of magnitude below those that
    # bend a lot. Its root (an RMS length change) keeps them comparable, once the noise's share, which
    # adds to every contour alike, is taken off (:func:`noise_share`).
    floor = noise_share(contour_deviation[live])
    root = np.sqrt(np.maximum(contour_deviation - floor, 0.0))
    values = root[live]
    spread = float(values.max() - values.min())
    if not np.isfinite(spread) or spread <= 0:
        return np.zeros(0, dtype=np.int64)
    profiles = [p for p in (_profile(reeb, root, int(arc), through_nodes, sigma) for arc in arcs)
                if p is not None]  # a loop over the few arcs of the graph
    if sigma > 0 and profiles:
        # the range that prominences are measured against, on the smoothed values as the peaks are
        own = np.concatenate([p[b:b + len(i)] for _, i, b, p in profiles])
        spread = float(own.max() - min(own.min(), values.min()))
    found = [_peaks(reeb, root, profile, prominence * spread, through_nodes) for profile in profiles]
    if not found:
        return np.zeros(0, dtype=np.int64)
    found = np.unique(np.concatenate(found).astype(np.int64))
    order = np.lexsort((reeb.contour_f[found], reeb.contour_arc[found]))
    return found[order]


def _smoothing_in_contours(reeb: ReebGraph, smoothing: float, diameter: float) -> float:
    """The Gaussian's standard deviation in contours: ``smoothing`` times ``diameter`` over the
    contours' spacing in f."""
    if smoothing <= 0:
        return 0.0
    if reeb.spacing <= 0 or not diameter > 0:
        raise ValueError("motion_boundaries: smoothing needs the surface's diameter (> 0) and a Reeb graph "
                         "with evenly spaced contours (reeb_graph(..., spacing=...)); give smoothing=0 "
                         "otherwise")
    return smoothing / reeb.spacing * diameter


def _profile(reeb: ReebGraph, root: np.ndarray, arc: int, through_nodes: bool, sigma: float):
    """(arc, its contours, contours before them, the extended and smoothed profile), or None for an arc
    too short to hold a peak."""
    ids = reeb.arc_contours(arc)
    if through_nodes:
        below = _continuation(reeb, root, int(reeb.arcs[arc, 0]), arc, upward=False)
        above = _continuation(reeb, root, int(reeb.arcs[arc, 1]), arc, upward=True)
    else:
        below = above = np.zeros(0)
    if len(ids) + len(below) + len(above) < 3 or len(ids) == 0:
        return None
    profile = np.concatenate([below[::-1], root[ids], above])
    if sigma > 0:
        profile = smooth_profile(profile, sigma)
    if through_nodes and len(above) == 0:
        profile = np.append(profile, 0.0)  # a dead end: the profile may peak at its last contour
    return arc, ids, len(below), profile


def _peaks(reeb: ReebGraph, root: np.ndarray, profile, height: float, through_nodes: bool) -> np.ndarray:
    """The boundaries of one arc's profile: its peaks of prominence ``height`` on the arc's own
    contours, each moved to the branch ends when its hill straddles a node (:func:`_split_at_node`)."""
    arc, ids, n_below, values = profile
    peaks, lefts, rights = prominent_peaks(values, height)
    inside = (peaks >= n_below) & (peaks < n_below + len(ids))
    found = []
    for peak, left, right in zip(peaks[inside], lefts[inside], rights[inside]):
        moved = []
        if through_nodes and left < n_below:
            moved = _split_at_node(reeb, root, int(reeb.arcs[arc, 0]), arc, False, height)
        if through_nodes and not moved and right >= n_below + len(ids):
            moved = _split_at_node(reeb, root, int(reeb.arcs[arc, 1]), arc, True, height)
        found.append(np.array(moved if moved else [ids[peak - n_below]], dtype=np.int64))
    return np.concatenate(found) if found else np.zeros(0, dtype=np.int64)
