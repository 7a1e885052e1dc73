"""Helper bones: extra joints where the skeleton's rigid parts cannot explain the surface (a skirt, a belly).

The skeleton gives one bone per segment, and a segment's surface moves with its bone (blended across its
borders). Loose cloth, skin that bulges or a flap that swings on its own is carried by none of them; the
skinning residual shows where. :func:`place_helpers` adds up to H bones there, greedily, in the manner of
the bone initialisation of skinning decompositions (Le & Deng's SSDR, Dem Bones), one at a time:

1. the seed is the vertex of largest residual ``e_i = sum_t |skinned_i(t) - y_i(t)|^2`` (averaged over
   its rings first, so that a region wins over a lone spike), among the vertices no helper holds yet;
2. a rigid motion is fitted to the seed's neighbourhood (its nearest vertices, as many as a mean
   segment has, weighted by their residual), and the helper's vertices are those near the seed that
   it carries better alone than the bone of their largest weight does alone
   (``sum_t |M(t) p_i - y_i(t)|^2`` smaller: the assignment step of the bone clustering that starts
   Dem Bones; the blended skin itself is better than either, which the refit will use); the motion
   is fitted to them again, for a few rounds (a local k-means step with one cluster);
3. the helper's vertices leave their segments (at most :data:`HELPER_SHARE` of any segment, the ones
   it carries best, so that every skeleton bone keeps a core); its parent is the bone whose segment held
   most of them; their residual becomes the helper's, and the next seed is looked for.

The caller then fits everything again with the helpers as bones (:func:`kinskel.rig.build_rig`): their
segments start the blend, their rigid fits the motion, and the weights may use them as influences.

How many (``helper_bones="auto"``, :func:`auto_count`): a segment is not rigid when its residual beyond
the capture's own floor (:func:`excess`: what it would leave at the median vertex's level) is a set share
(:data:`AUTO_EXCESS`) of what a mean skeleton bone explains (:func:`bone_gain`); it gets one helper per
share, seeded on it, at most :data:`AUTO_HELPERS` in all. Both sides of the test are squared errors
summed over the same vertices and frames, so it is free of the capture's scale, size and length; the
floor makes it blind to noise that lies everywhere, and the bone's gain to a residual that is large
only next to a near-exact fit (the generated creatures).

In the default kinematic chain a helper is a joint like the others: it only rotates, about a pivot its
parent carries (fitted, started at the point that the helper and its parent move alike). So its offset
to its parent is constant, a BVH holds it as rotations (no position channel below the root) and a glb
as a child joint node. A cloth panel that swings about its seam is such a rotation; a surface that only
slides (a belly that moves in and out) is approximated by a turn about a pivot further off. With free
bones (``chain=False``) a helper is a free bone like every other.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..geometry import linear_blend_skinning
from .weights import averaging_operator

__all__ = ["Helpers", "place_helpers", "residuals", "rigid_costs", "own_costs", "extend_hierarchy", "bone_gain",
           "excess", "auto_count"]

HELPER_SHARE = 0.5
"""The largest fraction of a segment that one helper may take (the bone keeps the rest, its core)."""

HELPER_ROUNDS = 3
"""Rounds of a helper's rigid fit and vertex choice (step 2 of the module docstring)."""

SEED_SMOOTHING = 4
"""Averaging steps (rings) of the residual before the seed is picked."""

REACH = 2.0
"""How far from the seed a helper may take vertices, in radii of its starting neighbourhood."""

MIN_HELPER_VERTICES = 8
"""A helper that would carry fewer vertices is not added (its seed's neighbourhood is skipped)."""

SEED_TRIES = 4
"""Most seeds tried per helper asked for."""

AUTO_HELPERS = 4
"""Most helpers that ``helper_bones="auto"`` adds (:func:`auto_count`)."""

AUTO_EXCESS = 3e-3
"""``helper_bones="auto"``: a segment is not rigid when its residual beyond the level of the capture's
rigid parts (:func:`excess`) is at least this fraction of what a mean skeleton bone explains
(:func:`bone_gain`), and it gets a helper for every such share (:func:`auto_count`). Measured on the ten
cases of ``bench/rig.py`` (the largest segment's excess, in mean bones): the five generated creatures,
skinned from their skeleton, <= 1.2e-4 (ring 9.9e-5, quadruped 4.3e-5); CesiumMan 2.0e-4; the Horse
4.1e-4; the Cat 1.5e-3; crane 4.7e-3; samba's dress 8.0e-2. On a generated humanoid whose thighs swing
and ripple as a skirt (30 degrees and 5% of the height, 6 frames; tests/test_rig_helpers.py) 4.5e-3 -
6.9e-3 over three seeds (3 - 4 helpers, RMS x0.73 - 0.81); its belly flap, which the blend follows, 2.1e-4.
Generated creatures under white vertex noise of 0.1% of the diagonal <= 2.8e-4; of 0.5% (samba's level)
5e-4 - 5.7e-3 (one helper in one case of six, where the noisy fit of a segment is also furthest from the
noise-free truth, which the helper brings it closer to). 3e-3 sits 2x above the Cat and 25x above the
generated creatures."""


@dataclass
class Helpers:
    """Attributes
    ----------
    parents : (H,) int64, the skeleton bone every helper hangs from
    segments : (n,) int64, the bone of every vertex, helper h being bone ``K + h``
    pivots : (H, 3) float64, every helper's starting rest pivot (the centroid of its vertices)
    tails : (H, 3) float64, every helper's rest end (the centroid of its vertices)
    sizes : (H,) int64, number of vertices of every helper
    """

    parents: np.ndarray
    segments: np.ndarray
    pivots: np.ndarray
    tails: np.ndarray
    sizes: np.ndarray


def residuals(rest: np.ndarray, frames: np.ndarray, indices: np.ndarray, weights: np.ndarray,
              transforms: np.ndarray) -> np.ndarray:
    """(n,) every vertex's squared skinning residual summed over the frames, ``sum_t |skinned - y|^2``.

    Parameters
    ----------
    rest : (n, 3), frames : (T, n, 3), indices, weights : (n, k), transforms : (T, K, 4, 4)
    """
    return np.sum((linear_blend_skinning(rest, indices, weights, transforms) - frames) ** 2, axis=(0, 2))


def rigid_costs(rest: np.ndarray, tracks: np.ndarray, motion: np.ndarray) -> np.ndarray:
    """(n,) ``sum_t |M(t) p_i - y_i(t)|^2``: how well one rigid ``motion`` (T, 4, 4) alone carries every
    vertex (rest points ``rest`` (n, 3), tracks (n, T * 3) of :func:`kinskel.rig.motion.track_rows`)."""
    carried = rest @ motion[:, :3, :3].transpose(2, 0, 1).reshape(3, -1) + motion[:, :3, 3].ravel()
    return np.sum((carried - tracks) ** 2, axis=1)


def own_costs(rest: np.ndarray, tracks: np.ndarray, transforms: np.ndarray, bones: np.ndarray) -> np.ndarray:
    """(n,) :func:`rigid_costs` of every vertex under its own bone's motion alone, ``bones`` (n,) of the
    bone transforms (T, K, 4, 4)."""
    out = np.empty(len(rest))
    for j in np.unique(bones):  # a loop over bones
        mine = np.flatnonzero(bones == j)
        out[mine] = rigid_costs(rest[mine], tracks[mine], transforms[:, j])
    return out


def place_helpers(rest: np.ndarray, frames: np.ndarray, tracks: np.ndarray, residual: np.ndarray,
                  own: np.ndarray, segments: np.ndarray, n_bones: int, edges: np.ndarray, count: int,
                  seeds: np.ndarray | None = None) -> Helpers:
    """Up to ``count`` helper bones where the skinning residual is largest (see the module docstring).

    Parameters
    ----------
    rest : (n, 3), frames : (T, n, 3), tracks : (n, T * 3) (:func:`kinskel.rig.motion.track_rows`)
    residual : (n,) every vertex's squared residual under the fitted rig (:func:`residuals`)
    own : (n,) every vertex's cost under its largest weight's bone alone (:func:`own_costs`)
    segments : (n,) int, the bone of every vertex (0 .. n_bones - 1); edges : (E, 2) mesh edges
    count : int >= 0, most helpers
    seeds : (n,) bool, optional, the vertices where a helper may be seeded (its vertices may reach past)

    Returns
    -------
    Helpers (as many as were worth adding; possibly none)
    """
    from .motion import rigid_fit

    n = len(rest)
    segments = np.array(segments, dtype=np.int64)
    residual = np.array(residual, dtype=np.float64)
    own = np.array(own, dtype=np.float64)
    sizes = np.bincount(segments, minlength=n_bones)
    smooth = averaging_operator(edges, n)
    tree = cKDTree(rest)
    neighbourhood = int(np.clip(n // max(n_bones + count, 1), MIN_HELPER_VERTICES, n))
    held = np.zeros(n, bool)
    parents, pivots, tails, counts = [], [], [], []
    for _ in range(SEED_TRIES * count):  # a loop over seeds, each where the residual is largest now
        if len(parents) == count:
            break
        score = residual.copy()
        for _ in range(SEED_SMOOTHING):
            score = smooth @ score
        score[held] = -np.inf
        if seeds is not None:
            score[~seeds] = -np.inf
        seed = int(np.argmax(score))
        if not score[seed] > 0:
            break
        distance, start = tree.query(rest[seed], k=neighbourhood)
        members = _grown(rest, frames, tracks, residual, own, segments, sizes, held, tree, seed, start,
                         REACH * max(float(np.max(distance)), 1e-12))
        if len(members) < MIN_HELPER_VERTICES:
            residual[start] = 0.0  # no bone to gain here: look elsewhere
            continue
        motion = rigid_fit(rest[members], frames[:, members])
        own[members] = np.minimum(own[members], rigid_costs(rest[members], tracks[members], motion))
        # taken: the next seed is looked for elsewhere (splitting a helper's vertices again, as Dem Bones
        # splits its clusters, gained nothing on samba with free bones: 0.316% against 0.308% RMS)
        residual[members] = 0.0
        held[members] = True
        parents.append(int(np.argmax(np.bincount(segments[members], minlength=n_bones))))
        segments[members] = n_bones + len(counts)
        centre = rest[members].mean(axis=0)
        pivots.append(centre)
        tails.append(centre)
        counts.append(len(members))
    return Helpers(np.asarray(parents, dtype=np.int64), segments, np.reshape(pivots, (-1, 3)),
                   np.reshape(tails, (-1, 3)), np.asarray(counts, dtype=np.int64))


def _grown(rest, frames, tracks, residual, own, segments, sizes, held, tree, seed: int, start: np.ndarray,
           reach: float) -> np.ndarray:
    """The vertices of a helper seeded at ``seed`` (step 2 of the module docstring): from the free vertices
    of ``start``, rounds of a rigid fit (weighted by the residual) and of the vertices within ``reach`` of
    the seed that it carries better alone than their own bone (``own``)."""
    from .motion import rigid_fit

    near = np.asarray(tree.query_ball_point(rest[seed], reach), dtype=np.int64)
    near = near[~held[near]]
    members = start[~held[start]]
    for _ in range(HELPER_ROUNDS):  # fit the motion to the members, then take what it carries better
        if len(members) < MIN_HELPER_VERTICES:
            break
        motion = rigid_fit(rest[members], frames[:, members], residual[members] + 1e-300)
        cost = rigid_costs(rest[near], tracks[near], motion)
        better = cost < own[near]
        members = _capped(near[better], (own[near] - cost)[better], segments, sizes)
    return members


def _capped(members: np.ndarray, gain: np.ndarray, segments: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """``members`` less, in every segment of which they would take more than :data:`HELPER_SHARE`, those
    of least ``gain`` (so that the skeleton bone keeps a core to fit)."""
    order = np.lexsort((-gain, segments[members]))               # by segment, best gain first
    members, owner = members[order], segments[members[order]]
    first = np.searchsorted(owner, owner, side="left")
    rank = np.arange(len(members)) - first
    return members[rank < HELPER_SHARE * sizes[owner]]


def extend_hierarchy(hierarchy, helpers: Helpers):
    """A :class:`~kinskel.rig.hierarchy.Hierarchy` with the ``helpers`` appended as bones (K .. K + H - 1),
    each a child of its parent bone, after every skeleton bone in the order; a helper has no skeleton
    node (head and tail -1) and is a rigid body of its own."""
    from .hierarchy import Hierarchy

    K, H = len(hierarchy.parents), len(helpers.parents)
    none = np.full(H, -1, dtype=np.int64)
    bodies = hierarchy.bodies if hierarchy.bodies is not None else np.arange(K)
    return Hierarchy(np.concatenate([hierarchy.parents, helpers.parents]),
                     np.concatenate([hierarchy.heads, none]), np.concatenate([hierarchy.tails, none]),
                     np.concatenate([hierarchy.order, K + np.arange(H)]), hierarchy.root,
                     list(hierarchy.loop_closures), np.concatenate([bodies, bodies.max() + 1 + np.arange(H)]))



def bone_gain(rest: np.ndarray, frames: np.ndarray, tracks: np.ndarray, residual: float, n_bones: int) -> float:
    """What a mean skeleton bone explains: the squared error (summed over vertices and frames) of the best
    single rigid motion of the whole mesh, less the fitted rig's ``residual``, shared among the
    ``n_bones - 1`` bones beyond the first (0 for fewer than two bones).

    The scale of :data:`AUTO_EXCESS`'s test. A ratio of residuals alone cannot tell cloth from a close
    fit: on a creature skinned from its skeleton the rig's residual is near zero but at a few joints, so
    a segment's RMS is up to 15x the median segment's (the generated ring; the hand 8x), while samba's
    dress, under capture noise of about 0.4% of the diagonal everywhere, is 1.8x. Against the motion
    the skeleton's articulation explains they are far apart: the rig's whole residual is <= 2e-4 of a
    mean bone on the generated creatures and 0.19 on samba."""
    if n_bones < 2:
        return 0.0
    from .motion import rigid_fit

    whole = float(np.sum(rigid_costs(rest, tracks, rigid_fit(rest, frames))))
    return max(whole - float(residual), 0.0) / (n_bones - 1)


def excess(residual: np.ndarray, segments: np.ndarray, n_bones: int) -> np.ndarray:
    """(K,) every segment's squared residual beyond the level of the capture's rigid parts: its sum of
    ``residual`` (n,) less its vertex count times the median vertex's segment mean (the median over the
    vertices of their segment's mean residual), at least 0. The level is the capture's own floor (noise,
    skin that slides, blending at the joints): a segment at it is explained by the skeleton as well as
    the rest are. As long as cloth covers less than half of the surface the level is that of the rigid
    parts; beyond, the level is the cloth's and the test adds fewer helpers, not more."""
    sizes = np.bincount(segments, minlength=n_bones).astype(np.float64)
    sums = np.bincount(segments, weights=residual, minlength=n_bones)
    mean = sums / np.maximum(sizes, 1.0)
    order = np.argsort(mean)
    cumulative = np.cumsum(sizes[order])
    level = mean[order][np.searchsorted(cumulative, 0.5 * cumulative[-1])]
    return np.maximum(sums - sizes * level, 0.0)


def auto_count(excesses: np.ndarray, bone: float) -> tuple[int, np.ndarray]:
    """``helper_bones="auto"``: the number of helpers and (K,) bool the segments that are not rigid, from
    every segment's :func:`excess` and a mean bone's gain (:func:`bone_gain`): a segment whose excess
    is at least :data:`AUTO_EXCESS` of a bone gets one helper per such share, at most
    :data:`AUTO_HELPERS` in all (0 when ``bone`` is 0: nothing to compare with)."""
    if not bone > 0:
        return 0, np.zeros(len(excesses), dtype=bool)
    share = np.asarray(excesses) / (AUTO_EXCESS * bone)
    loose = share >= 1.0
    return int(min(AUTO_HELPERS, np.sum(np.floor(share[loose])))), loose
