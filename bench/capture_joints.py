"""Does the capture bend the joints kinskel misses? A measured study of samba and crane (issue 11).

Where the joints are, without a rig (:func:`along_table`, printed after the study): the bend along each
limb by surface distance from its tip, past its Reeb arc's end, peaks at its joints; each peak is
compared with the nearest fitted centre. That shows crane's node on each upper arm to be its elbow
(3.2 and 3.4% of the height), and its shoulders to be the joints missed. The study below predates it:
its "elbow" rows cut below those nodes (they measure the elbows' bend all the same) and its "shoulder"
rows measure the shoulders.

For every expected joint that kinskel misses on the two performance captures (samba: both hips; crane:
both elbows, the wrist and the ankle it does not find), and for a joint it finds (a knee, a wrist) as a
check of the measure, the two body parts either side of the joint are taken on the rest mesh (frame 0)
along the limb, by f (kinskel's geodesic distance to the nearest feature point, which along a limb is
the distance from the hand or foot tip), and each part's rigid motion is fitted over the frames
(:func:`kinskel.geometry.rigid_motions`). A hip of samba has no thigh surface to fit (the dress
reaches the knees): its bend is that of the thigh's direction, from a hip point of the pelvis to the
knee (the leg's top ring, under the hem), in the pelvis's frame; whether that path places the hip at all
(how far up the thigh) is :func:`hip_scan`'s answer, printed under the row. The table gives, per joint:

- ``range``: max - min over the frames of the angle between the two parts' axes (degrees): the bend as
  :func:`kinskel.evaluate.articulations_from_joints` measures a joint, blind to a twist about a bone;
  ``rot``: :func:`kinskel.joints.rotation_range` of the relative rotation ``R1_t^T R2_t`` (twist
  included), the bend kinskel's articulation tests compare with ``min_bend`` (5 degrees);
- ``noise``: the standard error of that rotation from the fits' residuals, as kinskel computes it
  (:func:`kinskel.joints.rotation_noise`); kinskel keeps a bend of at least max(5, 8 x noise);
- each part's size (vertices, length in f) and fit residual (RMS over vertices and frames, in % of the
  bounding-box diagonal): a rigid part leaves about the capture's noise, cloth much more;
- what the tests that would have to propose it see there: the L_d profile along the limb (the contours'
  RMS L_d, smoothed as :func:`kinskel.boundaries.motion_boundaries` smooths it; the prominence of the
  nearest local maximum against the 0.1 x range a boundary needs), and the split test of
  :func:`kinskel.articulations.split_boundaries` on the segment that holds the joint (a local maximum of
  L_d within a contour radius; two rigid fits leaving < 0.5 of one fit's residual over the noise).

A joint kinskel misses lies between two of its nodes (or a tip); where it is, the split is searched:
the cut in that interval whose two parts (each at most ``PART`` long, ``GAP`` away from the cut and from
the neighbouring joints) turn the most against each other. Left and right are those of the Fig. 4
figures (``kinskel extract CAPTURE --figures``): +z is the figure's left on both captures.

Checks: crane has one motion node per arm above the wrist's (the README's shoulders); the arm above the
elbow's cut (that node's part) is measured against the chest, to see whether that node could stand for
both joints.

Controls: a cut in the middle of a bone (a forearm, a shank) gives what the measure reads where nothing
bends (8-13 degrees here: the captured surfaces are not rigid on the bones, cloth and fitting slide), so
a joint bends when its range stands clear of its capture's controls, not merely above 5 degrees.

    python bench/capture_joints.py                 # both captures, table + docs/images/*-joints-bend.png
    python bench/capture_joints.py --capture crane --no-figures

Reads ../shared/data in place; about 25 s at a load of 5 on 2 cores (two extractions, then small fits).
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.signal import peak_prominences
from scipy.sparse.csgraph import dijkstra

import kinskel
from kinskel.boundaries import prominent_peaks, smooth_profile
from kinskel.geometry import rigid_motions
from kinskel.joints import rotation_noise, rotation_range, sampled_frames

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
IMAGES = ROOT / "docs" / "images"

GAP = 0.01
"""Fraction of the bbox diagonal (about 2 cm): each part starts this far (in f) from the cut and from the
neighbouring joints, outside the skin that folds at a joint."""
PART = 0.08
"""Fraction of the bbox diagonal: the longest a part reaches from the cut (about a forearm's length)."""
MIN_PART = 0.02
"""Fraction of the bbox diagonal: the shortest a part may be."""
STEP = 0.004
"""Fraction of the bbox diagonal: the spacing of the cuts tried in a search."""
MIN_BEND, NOISE_Z = 5.0, 8.0  # kinskel's min_bend and articulations.NOISE_Z
FOOT_HEIGHT = 0.2
"""A tip lower than this fraction of the height is a foot; the highest tip is the head."""


@dataclass
class Joint:
    """One joint of the study: on ``limb`` (``"hand+z"`` ...), between ``lo`` and ``hi``.

    ``lo``/``hi`` name the neighbouring joints: ``"tip"``, ``("node", k)`` kinskel's k-th motion node on
    the limb in order of f (negative: counted from the top, the limb's end at the body), or the name of a
    joint found earlier in the list. ``at`` fixes the cut at kinskel's node (a found joint, for
    comparison) or in the ``"middle"`` of the window (a control: a cut inside one rigid part, to see what
    the measure gives where nothing bends); else the cut is searched in the fraction ``window`` of the
    interval. ``hip``: a hip under a dress, measured from the knee's path in the pelvis's frame
    (:func:`_hip_row`); ``shoulder``: the limb above ``lo`` (to the arc's end) against the chest
    (:data:`CHEST`), whose axis is the up axis. ``plot``: drawn in the figure's first panel (the table
    has every joint)."""

    name: str
    limb: str
    lo: object
    hi: object
    missed: bool = True
    at: object = None
    window: tuple = (0.0, 1.0)
    hip: bool = False
    shoulder: bool = False
    plot: bool = True


STUDIES = {
    "samba": [
        Joint("hip, fig. left", "foot+z", ("node", -2), ("node", -1), hip=True),
        Joint("hip, fig. right", "foot-z", ("node", -2), ("node", -1), hip=True),
        Joint("'knee' node, fig. left (found)", "foot+z", ("node", -3), ("node", -1), missed=False,
              at=("node", -2)),
        Joint("mid-shank, fig. left (control)", "foot+z", ("node", -3), ("node", -2), missed=False,
              at="middle"),
    ],
    "crane": [
        Joint("elbow, fig. right", "hand-z", ("node", -2), ("node", -1)),
        # searched where the other arm's wrist is (f 0.158 of 0.554): higher, the upper part reaches
        # over the elbow
        Joint("wrist, fig. left", "hand+z", "tip", ("node", -1), window=(0.1, 0.35)),
        Joint("elbow, fig. left", "hand+z", "wrist, fig. left", ("node", -1)),
        Joint("ankle, fig. right", "foot-z", "tip", ("node", -2), window=(0.05, 0.45)),
        Joint("wrist, fig. right (found)", "hand-z", "tip", "elbow, fig. right", missed=False,
              at=("node", -2), plot=False),
        Joint("knee, fig. left (found)", "foot+z", ("node", -3), ("node", -1), missed=False,
              at=("node", -2)),
        Joint("shoulder, fig. right (check)", "hand-z", "elbow, fig. right", "tip", missed=False,
              shoulder=True, plot=False),
        Joint("shoulder, fig. left (check)", "hand+z", "elbow, fig. left", "tip", missed=False,
              shoulder=True, plot=False),
        Joint("mid-forearm, fig. right (control)", "hand-z", "wrist, fig. right (found)",
              "elbow, fig. right", missed=False, at="middle"),
        Joint("mid-shank, fig. right (control)", "foot-z", "ankle, fig. right", ("node", -2),
              missed=False, at="middle", window=(0.0, 0.6)),  # its parts clear of the knee's bend
    ],
}
"""What is studied on each capture. Pelvis of a hip: PELVIS. The node ranks, from the limb's top, are those of
today's skeletons (printed with the table): samba's legs end at the dress's hem in a motion node, below
it the knee; crane's fig.-right arm has a wrist and a shoulder node, its fig.-left arm only a shoulder
node, its fig.-left leg an ankle, a knee and a hip node, its fig.-right leg a knee and a hip node."""
PELVIS = (0.52, 0.60)
CHEST = (0.57, 0.69)
"""Fractions of the height: the band of crane's body (arms left out) that stands for the chest, below
the shoulders (its arms leave the body above it)."""
"""Fractions of the height: the band of the body (limbs left out) that stands for the pelvis, just above
the hip joints (about 0.5 of a standing person's height)."""


@dataclass
class Limb:
    """A limb: its vertices (k,), their f (k,), its Reeb arcs, kinskel's motion nodes on it in order
    of f (id, f, bend) from the tip, and f on every vertex (n,)."""

    vertices: np.ndarray
    f: np.ndarray
    arcs: np.ndarray
    nodes: list
    field: np.ndarray


@dataclass
class Part:
    """A rigid part: vertices (k,), its rotations from frame 0 (T, 3, 3), translations (T, 3), RMS
    residual (fraction of the diagonal), rotation noise (radians), the span of f it covers, and its
    axis (3,) at rest: a unit vector along the limb, towards higher f (the bone's direction)."""

    vertices: np.ndarray
    R: np.ndarray
    t: np.ndarray
    residual: float
    noise: float
    span: tuple
    axis: np.ndarray


def fit_part(V: np.ndarray, vertices: np.ndarray, diagonal: float, f: np.ndarray | None = None,
             span=(0.0, 0.0)) -> Part:
    """The rigid motion of ``vertices`` over the frames of ``V`` (T, n, 3), from frame 0; its axis from
    the centroid of its lowest quarter in ``f`` (n,) to that of its highest (the up axis y without f)."""
    rest, moving = V[0, vertices], V[:, vertices]
    R, t = rigid_motions(rest, moving)
    error = np.einsum("tij,nj->tni", R, rest) + t[:, None] - moving          # (T, k, 3)
    per_point = (error ** 2).sum(axis=2).mean(axis=0)                         # (k,)
    if f is None:
        axis = np.array([0.0, 1.0, 0.0])
    else:
        low, high = np.quantile(f[vertices], [0.25, 0.75])
        axis = rest[f[vertices] >= high].mean(axis=0) - rest[f[vertices] <= low].mean(axis=0)
        axis /= np.linalg.norm(axis)
    return Part(vertices, R, t, float(np.sqrt(per_point.mean()) / diagonal),
                rotation_noise(rest, per_point), span, axis)


def bone_angle(first: Part, second: Part) -> np.ndarray:
    """(T,) degrees: the angle between the two parts' axes in every frame (0: in line), as
    :func:`kinskel.evaluate.articulations_from_joints` measures a joint (a twist about a bone does not
    change it; a near-cylinder's twist is also what its rigid fit determines worst)."""
    a = np.einsum("tij,j->ti", first.R, first.axis)
    b = np.einsum("tij,j->ti", second.R, second.axis)
    return np.degrees(np.arccos(np.clip(np.einsum("ti,ti->t", a, b), -1.0, 1.0)))


def relative_angle(first: Part, second: Part) -> np.ndarray:
    """(T,) degrees: the angle of the rotation of ``second`` relative to ``first`` in every frame (0 in
    frame 0, where both rotations are the identity)."""
    Q = np.einsum("tji,tjk->tik", first.R, second.R)
    return np.degrees(np.arccos(np.clip((np.einsum("tii->t", Q) - 1.0) * 0.5, -1.0, 1.0)))


def _chain(reeb, node: int, short: float) -> list:
    """The arcs from the tip ``node`` up: through saddles lower than ``short`` in f (a foot's toe and
    heel meet there), up to the first higher node."""
    arcs = []
    while True:
        up = np.flatnonzero(reeb.arcs[:, 0] == node)
        if len(up) == 0:
            return arcs
        arcs.append(int(up[0]))
        node = int(reeb.arcs[up[0], 1])
        if reeb.node_kind[node] != "saddle" or reeb.node_f[node] >= short:
            return arcs


def find_limbs(result, V: np.ndarray, diagonal: float) -> dict:
    """``{"hand+z": Limb, "hand-z": ..., "foot+z": ..., "foot-z": ...}`` from the skeleton's tips (y up:
    both captures stand on the y axis). A limb is the union of the Reeb arcs of its tips' chains."""
    reeb, rest = result.reeb, V[0]
    tips = [node for node in result.skeleton.topological_nodes if node.critical == "minimum"]
    height = np.ptp(rest[:, 1])
    head = max(tips, key=lambda node: node.position[1])
    middle = np.median(rest[:, 2])
    limbs: dict = {}
    for node in tips:
        if node is head:
            continue
        kind = "foot" if node.position[1] - rest[:, 1].min() < FOOT_HEIGHT * height else "hand"
        name = kind + ("+z" if node.position[2] > middle else "-z")
        reeb_node = int(np.flatnonzero(reeb.node_vertex == node.vertex)[0])
        limbs.setdefault(name, set()).update(_chain(reeb, reeb_node, 0.1 * diagonal))
    out = {}
    for name, arcs in sorted(limbs.items()):
        arcs = np.array(sorted(arcs))
        vertices = np.flatnonzero(np.isin(reeb.vertex_arc, arcs))
        nodes = sorted((node.f, node.id, node.bend) for node in result.skeleton.motion_nodes
                       if node.arc in set(arcs.tolist()))
        out[name] = Limb(vertices, result.f[vertices], arcs, [(i, f, b) for f, i, b in nodes], result.f)
    return out


def _bound(bound, limb: Limb, found: dict) -> float:
    """The f of a neighbouring joint named as in :class:`Joint`."""
    if bound == "tip":
        return float(limb.f.min())
    if isinstance(bound, tuple):
        return float(limb.nodes[bound[1]][1])
    return float(found[bound])


def _band(limb: Limb, lo: float, hi: float) -> np.ndarray:
    return limb.vertices[(limb.f >= lo) & (limb.f <= hi)]


def _parts(limb: Limb, V, diagonal: float, cut: float, lo: float, hi: float):
    """The parts either side of ``cut`` in the interval (lo, hi) of f, or None where one is too short."""
    gap, reach = GAP * diagonal, PART * diagonal
    below = (max(lo + gap, cut - gap - reach), cut - gap)
    above = (cut + gap, min(hi - gap, cut + gap + reach))
    if min(below[1] - below[0], above[1] - above[0]) < MIN_PART * diagonal:
        return None
    first, second = _band(limb, *below), _band(limb, *above)
    if min(len(first), len(second)) < 12:
        return None
    return (fit_part(V, first, diagonal, limb.field, below),
            fit_part(V, second, diagonal, limb.field, above))


def _best_cut(joint: Joint, limb: Limb, V, diagonal: float, lo: float, hi: float):
    """The cut in the joint's window of (lo, hi) whose parts turn the most against each other (the
    range of their relative angle), with its parts; (None, None) when no cut leaves two parts."""
    begin, end = lo + joint.window[0] * (hi - lo), lo + joint.window[1] * (hi - lo)
    best, best_range = (None, None), -1.0
    for cut in np.arange(begin, end, STEP * diagonal):  # a loop over a few tens of cuts
        parts = _parts(limb, V, diagonal, cut, lo, hi)
        if parts is not None and np.ptp(bone_angle(*parts)) > best_range:
            best, best_range = (float(cut), parts), float(np.ptp(bone_angle(*parts)))
    return best


def body_band(result, V: np.ndarray, limbs: dict, diagonal: float, band: tuple) -> Part:
    """The vertices of the body (no limb) in the height ``band`` (fractions of the height), fitted: the
    pelvis (:data:`PELVIS`) or the chest (:data:`CHEST`)."""
    rest = V[0]
    y = (rest[:, 1] - rest[:, 1].min()) / np.ptp(rest[:, 1])
    in_limb = np.zeros(len(rest), bool)
    for limb in limbs.values():
        in_limb[limb.vertices] = True
    body = np.flatnonzero(~in_limb & (y >= band[0]) & (y <= band[1]) & (result.reeb.vertex_arc >= 0))
    return fit_part(V, body, diagonal)


def _contour_radius(V: np.ndarray, limb: Limb, cut: float, diagonal: float) -> float:
    """The limb's radius at ``cut``: RMS distance of the vertices near that level of f from their
    centroid (a contour's radius, as kinskel's tests scale their widths)."""
    near = _band(limb, cut - 0.25 * GAP * diagonal, cut + 0.25 * GAP * diagonal)
    ring = V[0, near]
    return float(np.sqrt(((ring - ring.mean(axis=0)) ** 2).sum(axis=1).mean()))


def profile_peak(result, limb: Limb, cut: float, radius: float) -> dict:
    """The L_d profile of the limb's arc at ``cut`` as :func:`kinskel.boundaries.motion_boundaries` reads
    it (the contours' RMS L_d in order of f, smoothed; not extended through the arc's nodes): the nearest
    local maximum to ``cut``, its prominence and the prominence a boundary needs."""
    reeb, params = result.reeb, result.params
    root = np.sqrt(np.maximum(result.contour_deviation, 0.0))
    sigma = params.boundary_smoothing * result.features.diameter / reeb.spacing
    arcs = np.unique(reeb.contour_arc[reeb.contour_arc >= 0])
    smoothed = {int(a): smooth_profile(root[reeb.arc_contours(a)], sigma) for a in arcs}
    spread = np.ptp(np.concatenate(list(smoothed.values())))
    near = np.abs(result.f[limb.vertices] - cut) < radius
    arc = int(np.bincount(result.reeb.vertex_arc[limb.vertices[near]]).argmax())
    ids, values = reeb.arc_contours(arc), smoothed[arc]
    peaks, left, right = prominent_peaks(values, 0.0)
    out = {"arc": arc, "levels": reeb.contour_f[ids], "profile": values, "needed": 0.1 * spread}
    if len(peaks) == 0:
        return {**out, "peak": None, "prominence": 0.0}
    nearest = int(np.argmin(np.abs(reeb.contour_f[ids[peaks]] - cut)))
    prominence = values[peaks] - np.maximum(values[left], values[right])
    return {**out, "peak": float(reeb.contour_f[ids[peaks[nearest]]]),
            "prominence": float(prominence[nearest])}


def _sse(V: np.ndarray, vertices: np.ndarray, frames: np.ndarray) -> float:
    """Squared residual of one rigid fit to ``vertices`` over ``frames``, summed over points and frames."""
    rest, moving = V[0, vertices], V[frames][:, vertices]
    R, t = rigid_motions(rest, moving)
    return float(((np.einsum("tij,nj->tni", R, rest) + t[:, None] - moving) ** 2).sum())


def _explained(V: np.ndarray, members: np.ndarray, f: np.ndarray, cut: float, floor: float) -> float:
    """The two parts' squared residual, cutting ``members`` at ``cut`` in ``f``, over one fit's, both
    beyond the noise ``floor``: :func:`kinskel.articulations.split_boundaries` cuts below 0.5."""
    frames = sampled_frames(len(V))
    lower, upper = members[f[members] < cut], members[f[members] >= cut]
    whole = _sse(V, members, frames)
    split = _sse(V, lower, frames) + _sse(V, upper, frames) if min(len(lower), len(upper)) >= 12 else whole
    return (split - floor) / max(whole - floor, 1e-300)


def split_test(result, V: np.ndarray, limb: Limb, cut: float, radius: float) -> dict:
    """What :func:`kinskel.articulations.split_boundaries` sees on the segment that holds ``cut``: the
    nearest contour whose L_d is a local maximum within a contour radius (the only cuts the test tries),
    how many contour radii it leaves to the segment's nearer end (the test needs 2), and the residual
    ratio of :func:`_explained` at that contour and at ``cut``. Bending zones are not left out here, so
    the ratios are upper bounds of the test's."""
    near = _band(limb, cut - radius, cut + radius)
    segment = int(np.bincount(result.segments[near][result.segments[near] >= 0]).argmax())
    members = np.flatnonzero(result.segments == segment)
    noise_variance = float(np.quantile(result.deviation, 0.1)) / (2.0 * len(V))
    floor = 3.0 * noise_variance * len(members) * len(sampled_frames(len(V)))
    reeb = result.reeb
    ids = reeb.arc_contours(int(np.bincount(reeb.vertex_arc[near]).argmax()))
    level, values = reeb.contour_f[ids], result.contour_deviation[ids]
    # the split test's rule: a contour whose L_d is the largest within a contour radius of it
    near_levels = np.abs(level[:, None] - level[None, :]) <= radius
    maxima = level[values >= np.where(near_levels, values[None, :], -np.inf).max(axis=1)]
    nearest = float(maxima[np.argmin(np.abs(maxima - cut))]) if len(maxima) else cut
    ends = np.sort([result.skeleton.nodes[k].f for k in result.skeleton.edges[segment]])
    room = nearest - ends  # the test's cut: each part 2 radii long
    return {"segment": segment, "members": len(members), "local_max": nearest, "ends": ends,
            "room": float(min(room[0], -room[1]) / radius),
            "explained_max": _explained(V, members, result.f, nearest, floor),
            "explained": _explained(V, members, result.f, cut, floor)}


def skirt(V: np.ndarray, limbs: dict, diagonal: float, body: Part) -> Part:
    """The dress between the legs' top and the pelvis: the body's vertices (no limb) below the pelvis
    band and above the legs."""
    rest = V[0]
    in_limb = np.zeros(len(rest), bool)
    for limb in limbs.values():
        in_limb[limb.vertices] = True
    below = rest[:, 1] < V[0, body.vertices, 1].min()
    return fit_part(V, np.flatnonzero(~in_limb & below), diagonal)


HIP_HEIGHT = 0.5
"""Fraction of the height: where the hip joint stands at rest (a standing person's hip centre, about
half the height), above the knee."""


def _hip_row(result, V: np.ndarray, limb: Limb, limbs: dict, hi: float, diagonal: float) -> dict:
    """A hip under a dress: the thigh has no surface of its own, so its direction is that from the hip
    (a point of the pelvis, :data:`HIP_HEIGHT` above the floor over the knee at rest) to the knee (the
    centroid of the leg's top ring, just below the hem at ``hi``), seen in the pelvis's frame."""
    gap = GAP * diagonal
    knee = fit_part(V, _band(limb, hi - 3 * gap, hi - gap), diagonal, limb.field, (hi - 3 * gap, hi - gap))
    body = body_band(result, V, limbs, diagonal, PELVIS)
    rest = V[0]
    knee_path = V[:, knee.vertices].mean(axis=1)                                  # (T, 3)
    hip = knee_path[0].copy()
    hip[1] = rest[:, 1].min() + HIP_HEIGHT * np.ptp(rest[:, 1])
    thigh = np.einsum("tji,tj->ti", body.R, knee_path - body.t) - hip             # (T, 3), pelvis frame
    length = np.linalg.norm(thigh, axis=1)
    angle = np.degrees(np.arccos(np.clip(-thigh[:, 1] / length, -1.0, 1.0)))     # 0: hanging straight
    return {"cut": None, "parts": (knee, body), "skirt": skirt(V, limbs, diagonal, body), "angle": angle,
            "thigh": (float(length.mean()), float(length.std())),
            "hip_scan": hip_scan(thigh + hip, diagonal)}


HIP_REACH = np.linspace(0.05, 1.0, 20)
"""Fractions of the bbox diagonal: the distances from the knee's mean place at which :func:`hip_scan`
puts a candidate hip."""
HIP_CONE = 50.0
"""Degrees: how far from straight up (the pelvis's frame) :func:`hip_scan` turns a candidate hip."""


def hip_scan(knee: np.ndarray, diagonal: float) -> dict:
    """Does the knee's path ``knee`` (T, 3, in the pelvis's frame) place the hip? A hip at h keeps the
    knee at one distance from it: for every distance s (:data:`HIP_REACH`) the centre h at s from the
    path's mean, within :data:`HIP_CONE` of straight up, that leaves the least spread (standard
    deviation over the frames) of |knee - h|. Where that least spread is flat in s, the motion does not
    say how far up the thigh the hip is (a path that sweeps a small patch of its sphere is as round about
    a near centre as about a far one). Returns the distances (fractions of the diagonal), their least
    spreads, and the path's extents (the singular values of the centred path, RMS, fractions of the
    diagonal)."""
    mean = knee.mean(axis=0)
    tilt, turn = np.meshgrid(np.radians(np.arange(0.0, HIP_CONE + 1e-9, 5.0)), np.radians(np.arange(0, 360, 15)))
    ways = np.stack([np.sin(tilt) * np.cos(turn), np.cos(tilt), np.sin(tilt) * np.sin(turn)], -1).reshape(-1, 3)
    centres = mean + (HIP_REACH * diagonal)[:, None, None] * ways                  # (S, W, 3)
    spread = np.linalg.norm(knee[:, None, None] - centres[None], axis=-1).std(axis=0)  # (S, W)
    extents = np.linalg.svd(knee - mean, compute_uv=False) / np.sqrt(len(knee))
    return {"reach": HIP_REACH, "spread": spread.min(axis=1) / diagonal, "extents": extents / diagonal}


def _cut_row(result, V: np.ndarray, joint: Joint, limb: Limb, lo: float, hi: float, found: dict,
             diagonal: float) -> dict:
    """A joint along a limb: the parts either side of its cut (fixed or searched) and their bend."""
    if joint.at is not None:
        middle = lo + 0.5 * (joint.window[0] + joint.window[1]) * (hi - lo)
        cut = middle if joint.at == "middle" else _bound(joint.at, limb, found)
        parts = _parts(limb, V, diagonal, cut, lo, hi)
    else:
        cut, parts = _best_cut(joint, limb, V, diagonal, lo, hi)
    if parts is None:
        raise ValueError(f"{joint.name}: no two parts of at least {MIN_PART} x the diagonal either side "
                         f"of f={cut} in ({lo:.3f}, {hi:.3f})")
    found[joint.name] = cut
    radius = _contour_radius(V, limb, cut, diagonal)
    first, second = parts
    return {"cut": cut, "parts": parts, "radius": radius, "angle": bone_angle(first, second),
            "profile": profile_peak(result, limb, cut, radius),
            "split": split_test(result, V, limb, cut, radius),
            "rot": rotation_range(first.R, second.R), "twist": float(np.ptp(relative_angle(first, second))),
            "noise": float(np.degrees(np.hypot(first.noise, second.noise)))}


def measure(result, V: np.ndarray, joint: Joint, limbs: dict, found: dict, diagonal: float) -> dict:
    """One joint of the study: its parts, the bend over the frames, and the diagnostics."""
    limb = limbs[joint.limb]
    lo, hi = _bound(joint.lo, limb, found), _bound(joint.hi, limb, found)
    row = {"joint": joint, "limb": limb, "interval": (lo, hi), "rot": np.nan, "twist": np.nan,
           "noise": np.nan}
    if joint.hip:
        row.update(_hip_row(result, V, limb, limbs, hi, diagonal))
    elif joint.shoulder:
        span = (lo + GAP * diagonal, float(limb.f.max()))
        arm = fit_part(V, _band(limb, *span), diagonal, limb.field, span)
        chest = body_band(result, V, limbs, diagonal, CHEST)
        row.update(cut=None, parts=(arm, chest), angle=bone_angle(arm, chest),
                   rot=rotation_range(chest.R, arm.R))
    else:
        row.update(_cut_row(result, V, joint, limb, lo, hi, found, diagonal))
    row["range"] = float(np.ptp(row["angle"]))
    row["bends"] = row["range"] >= max(MIN_BEND, NOISE_Z * np.nan_to_num(row["noise"]))
    return row


def study(name: str) -> tuple:
    """Extract the capture ``name`` and measure its joints; returns (result, V, limbs, rows, diagonal,
    faces)."""
    data = np.load(DATA / f"{name}.npz")
    V = data["vertices"].astype(np.float64)
    result = kinskel.extract(V, data["faces"])
    diagonal = float(np.linalg.norm(np.ptp(V[0], axis=0)))
    limbs = find_limbs(result, V, diagonal)
    found: dict = {}
    rows = []
    for joint in STUDIES[name]:
        # the studies name their cuts' bounds by the limbs' motion nodes counted from the tip: where
        # the extraction now puts more nodes on a limb, a study's interval may hold no two parts
        try:
            rows.append(measure(result, V, joint, limbs, found, diagonal))
        except ValueError as error:
            print(f"capture_joints: {name}: row left out: {error}", file=sys.stderr)
    return result, V, limbs, rows, diagonal, data["faces"]


def _height(V: np.ndarray, part: Part) -> float:
    rest = V[0]
    return float((rest[part.vertices, 1].mean() - rest[:, 1].min()) / np.ptp(rest[:, 1]) * 100)


def print_table(name: str, V: np.ndarray, limbs: dict, rows: list, diagonal: float) -> None:
    print(f"\n{name}: {V.shape[0]} frames, {V.shape[1]} vertices, bbox diagonal {diagonal:.3f}")
    for limb_name, limb in limbs.items():
        nodes = ", ".join(f"{i} (f {f:.3f}, bend {b:.0f})" if b is not None else f"{i} (f {f:.3f})"
                          for i, f, b in limb.nodes)
        print(f"  {limb_name}: arcs {limb.arcs.tolist()}, {len(limb.vertices)} vertices, kinskel's motion "
              f"nodes from the tip: {nodes}")
    print("  joint                              cut f  parts: vertices, f span, height %, residual % diag"
          "                  range   rot  noise >=max(5,8 noise)"
          "  profile peak (f, prominence/needed)  split test")
    for row in rows:
        first, second = row["parts"]
        parts = "  |  ".join(f"{len(p.vertices):4d} v, " + (f"f {p.span[0]:.2f}-{p.span[1]:.2f}, "
                             if p.span[1] > p.span[0] else "body band,    ")
                             + f"h {_height(V, p):4.1f}%, {100 * p.residual:.2f}%" for p in (first, second))
        cut = "  -  " if row["cut"] is None else f"{row['cut']:.3f}"
        line = (f"  {row['joint'].name:33s} {cut}  {parts}  {row['range']:5.1f} {row['rot']:5.1f} "
                f"{row['noise']:5.2f}  {'yes' if row['bends'] else 'no ':3s}")
        if row["cut"] is not None:
            prof, split = row["profile"], row["split"]
            peak = "none" if prof["peak"] is None else \
                f"{prof['peak']:.3f}, {prof['prominence'] / prof['needed']:.2f}"
            line += f"  arc {prof['arc']}: {peak:14s}"
            if row["joint"].missed:
                line += (f"  seg {split['segment']} (f {split['ends'][0]:.3f}-{split['ends'][1]:.3f}): "
                         f"nearest L_d max {split['local_max']:.3f} (radius {row['radius']:.3f}, "
                         f"{split['room']:.1f} radii from the segment's nearer end), explained there "
                         f"{split['explained_max']:.2f}, at the cut {split['explained']:.2f}")
        elif "thigh" in row:
            line += (f"  thigh (hip to knee) {row['thigh'][0]:.3f} +- {row['thigh'][1]:.3f}; dress (hem to "
                     f"pelvis): {len(row['skirt'].vertices)} v, residual {100 * row['skirt'].residual:.2f}%")
            scan = row["hip_scan"]
            best = int(np.argmin(scan["spread"]))
            flat = scan["reach"][scan["spread"] <= 1.1 * scan["spread"][best]]
            line += ("\n      where the knee's path puts the hip: path extents "
                     + " x ".join(f"{100 * e:.1f}" for e in scan["extents"]) + " % diag; least spread of the "
                     f"knee's distance {100 * scan['spread'][best]:.2f}% diag at {scan['reach'][best]:.2f} diag "
                     f"from it, within 10% of that from {flat.min():.2f} to {flat.max():.2f} diag "
                     f"(at {scan['reach'][0]:.2f}: {100 * scan['spread'][0]:.2f}%)")
        else:
            line += "  the arm above the elbow's cut (with kinskel's top node) against the chest band"
        print(line)


ALONG_REACH = 0.04
"""Fraction of the bbox diagonal: the length of each part either side of a cut in :func:`along_limb`."""
ALONG_PAST = 0.1
"""Fraction of the bbox diagonal: how far past its Reeb arc's end (in the body) a limb is scanned: far
enough for a shoulder or a hip, not into the torso, whose shells around a limb's root are no parts."""
PEAK_MIN = 8.0
"""Degrees: the least angle range a bend peak of :func:`along_limb` is listed with (the controls read
8-13 where nothing bends)."""
CUTOFF = 5.0  # % of the height: kinskel.evaluate's matching cutoff


def _surface_distance(V: np.ndarray, faces: np.ndarray, source: int) -> np.ndarray:
    """(n,) geodesic (edge-path) distance on the rest mesh from vertex ``source``."""
    rest = V[0]
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    length = np.linalg.norm(rest[edges[:, 0]] - rest[edges[:, 1]], axis=1)
    graph = sp.coo_matrix((length, (edges[:, 0], edges[:, 1])), shape=(len(rest),) * 2).tocsr()
    return dijkstra(graph.maximum(graph.T), indices=int(source))


def cut_bends(V: np.ndarray, vertices: np.ndarray, field: np.ndarray, cuts: np.ndarray, gap: float,
              reach: float, diagonal: float) -> tuple[np.ndarray, np.ndarray]:
    """For each of ``cuts`` (K,) in ``field`` (n,), over ``vertices``: the parts ``reach`` long either
    side, ``gap`` away, fitted; (range of the angle between their axes (K,), :func:`rotation_range` of
    their rotations (K,)), NaN where a part has fewer than 12 vertices."""
    angle, turn = np.full(len(cuts), np.nan), np.full(len(cuts), np.nan)
    values = field[vertices]
    for k, cut in enumerate(cuts):  # a loop over a few hundred cuts, each two small fits
        first = vertices[(values > cut - gap - reach) & (values < cut - gap)]
        second = vertices[(values > cut + gap) & (values < cut + gap + reach)]
        if min(len(first), len(second)) >= 12:
            parts = fit_part(V, first, diagonal, field), fit_part(V, second, diagonal, field)
            angle[k], turn[k] = np.ptp(bone_angle(*parts)), rotation_range(parts[0].R, parts[1].R)
    return angle, turn


def along_limb(V: np.ndarray, faces: np.ndarray, tip: int, end: float, diagonal: float) -> tuple:
    """A truth-free locator of a limb's joints: the distance g along the surface from the limb's ``tip``
    vertex (past the Reeb arc's end ``end`` in f, into the body, where f stops following the limb), and
    for cuts every :data:`STEP` of g the range over the frames of the angle between the axes of the
    parts :data:`ALONG_REACH` long either side (:data:`GAP` away). Returns (g (n,), cuts (K,), angle
    ranges (K,), rotation ranges (K,), peaks: indices of the local maxima over +-ALONG_REACH, their
    prominences (degrees above the higher of the lowest bends reached either side before a higher
    peak: how far the bend stands above the parts' own non-rigidity around it))."""
    g = _surface_distance(V, faces, tip)
    gap, reach = GAP * diagonal, ALONG_REACH * diagonal
    cuts = np.arange(gap + MIN_PART * diagonal, end + ALONG_PAST * diagonal, STEP * diagonal)
    angle, turn = cut_bends(V, np.arange(V.shape[1]), g, cuts, gap, reach, diagonal)
    valid = np.isfinite(angle)
    near = np.abs(cuts[:, None] - cuts[None, :]) <= reach
    best = np.where(near & valid[None, :], angle[None, :], -np.inf).max(axis=1)
    peaks = np.flatnonzero(valid & (angle >= best) & (angle >= PEAK_MIN))
    filled = np.interp(cuts, cuts[valid], angle[valid])
    with warnings.catch_warnings():  # a peak at the scan's first cut has no prominence (0): said so
        warnings.filterwarnings("ignore", message="some peaks have a prominence of 0")
        return g, cuts, angle, turn, peaks, peak_prominences(filled, peaks)[0]


def along_table(name: str, result, V: np.ndarray, faces: np.ndarray, limbs: dict, diagonal: float) -> dict:
    """Print, per limb (and the head, from its tip), each bend peak of :func:`along_limb`: its g, bend
    (angle range and rotation range), its ring's centre (the vertices within 0.005 x the diagonal of
    that g) and the motion node whose joint centre (fitted, else the barycenter) is nearest it, in % of
    the height (found: within kinskel.evaluate's 5% cutoff). Returns {limb: (cuts, angles, peaks, node g)}."""
    rest = V[0]
    height = float(np.ptp(rest[:, 1]))
    nodes = result.skeleton.motion_nodes
    centres = np.array([(n.joint_positions if n.joint_positions is not None else n.positions)[0]
                        for n in nodes])
    tips = {lname: int(limb.vertices[np.argmin(limb.f)]) for lname, limb in limbs.items()}
    ends = {lname: float(limb.f.max()) for lname, limb in limbs.items()}
    head = max((n for n in result.skeleton.topological_nodes if n.critical == "minimum"),
               key=lambda n: n.position[1])
    tips["head"], ends["head"] = int(head.vertex), 0.25 * diagonal  # about the neck's base (no arc chain)
    print(f"\n{name}: bend peaks along each limb by surface distance g from its tip (parts "
          f"{ALONG_REACH:g} x diagonal long), and the nearest motion node's joint centre")
    out = {}
    for lname in tips:
        g, cuts, angle, turn, peaks, prominence = along_limb(V, faces, tips[lname], ends[lname], diagonal)
        node_g = [float(g[np.argmin(np.linalg.norm(rest - c, axis=1))]) for c in centres]
        print(f"  {lname} (its Reeb arc ends at f {ends[lname]:.3f}; scanned to g {cuts[-1]:.3f}):")
        for k, rise in zip(peaks, prominence):
            ring = np.flatnonzero(np.abs(g - cuts[k]) < 0.005 * diagonal)
            distance = np.linalg.norm(centres - rest[ring].mean(axis=0), axis=1) / height * 100
            i = int(np.argmin(distance))
            print(f"    g {cuts[k]:.3f}: angle range {angle[k]:5.1f} (prominence {rise:4.1f}), rotation range "
                  f"{turn[k]:5.1f}; nearest "
                  f"node {nodes[i].id} (its centre at g {node_g[i]:.3f}) {distance[i]:4.1f}% of the height "
                  f"{'within' if distance[i] <= CUTOFF else 'beyond'} the cutoff")
        on_limb = [(nodes[i].id, node_g[i]) for i in range(len(nodes)) if node_g[i] <= cuts[-1]]
        out[lname] = (cuts, angle, peaks, on_limb)
    return out


def along_figure(name: str, along: dict, out: Path) -> None:
    """The bend along each limb (:func:`along_table`), with its peaks and kinskel's joint centres."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(along), figsize=(4 * len(along), 3.6), sharey=True)
    for ax, (lname, (cuts, angle, peaks, on_limb)) in zip(axes, along.items()):
        ax.plot(cuts, angle, "k-", lw=1.2)
        ax.plot(cuts[peaks], angle[peaks], "kv", ms=5)
        for node_id, node_g in on_limb:
            ax.axvline(node_g, color="r", lw=0.8)
            ax.text(node_g, 1, str(node_id), color="r", fontsize=7)
        ax.set(title=f"{name} {lname}", xlabel="g, distance from the tip along the surface")
    axes[0].set_ylabel("bend: angle range between the parts (deg)")
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)
    print(f"  wrote {out}")


SCAN = 0.04
"""Fraction of the bbox diagonal: the length of each part in the bend profile along a limb."""


def bend_profile(limb: Limb, V: np.ndarray, diagonal: float) -> tuple[np.ndarray, np.ndarray]:
    """The bend along a limb: for cuts every :data:`STEP` in f, the range of the angle between the axes
    of the two parts :data:`SCAN` long either side (:data:`GAP` away); (cuts (K,), ranges (K,))."""
    gap, reach = GAP * diagonal, SCAN * diagonal
    cuts = np.arange(limb.f.min() + gap + MIN_PART * diagonal, limb.f.max() - gap - MIN_PART * diagonal,
                     STEP * diagonal)
    return cuts, cut_bends(V, limb.vertices, limb.field, cuts, gap, reach, diagonal)[0]


def _angle_panel(ax, name: str, rows: list, colours) -> None:
    for row, colour in zip(rows, colours):
        if row["joint"].plot:
            ax.plot(row["angle"], "-" if row["joint"].missed else ":", color=colour, lw=1.6,
                    label=f"{row['joint'].name}: range {row['range']:.0f}°")
    ax.set(xlabel="frame", ylabel="angle between the two parts' axes (°)",
           title=f"{name}: bend of each joint (solid: missed)")
    ax.legend(fontsize=7, loc="upper left", framealpha=0.6)


def _residual_panel(ax, rows: list) -> None:
    labels = [row["joint"].name.replace(" (found)", "*") for row in rows]
    x = np.arange(len(rows))
    ax.bar(x - 0.2, [100 * row["parts"][0].residual for row in rows], 0.4,
           label="part below (a hip: the leg below the hem)")
    ax.bar(x + 0.2, [100 * row["parts"][1].residual for row in rows], 0.4,
           label="part above (a hip, a shoulder: the body's band)")
    dress = [row["skirt"] for row in rows if "skirt" in row]
    if dress:
        ax.axhline(100 * dress[0].residual, color="k", ls="--", lw=1, label="dress, hem to pelvis (one fit)")
    ax.set_xticks(x, labels, rotation=30, ha="right", fontsize=7)
    ax.set(ylabel="rigid-fit residual (% of bbox diagonal)", title="how rigid each part is (*: found)")
    ax.legend(fontsize=7)


def _limb_panels(bend_ax, profile_ax, rows: list, colours, V: np.ndarray, diagonal: float) -> None:
    """Per studied limb: the bend along it (``bend_ax``) and its L_d profile (``profile_ax``), with the
    cuts (lines: solid missed, dotted found or control) and kinskel's nodes (dots)."""
    drawn = set()
    for row, colour in zip(rows, colours):
        if row["cut"] is None:
            continue
        limb, prof = row["limb"], row["profile"]
        nodes = np.array([f for _, f, _ in limb.nodes])
        if row["joint"].limb not in drawn:  # one curve per limb, in the colour of its first joint
            drawn.add(row["joint"].limb)
            cuts, ranges = bend_profile(limb, V, diagonal)
            bend_ax.plot(cuts, ranges, color=colour, lw=1.2, label=row["joint"].limb)
            bend_ax.plot(nodes, np.interp(nodes, cuts, ranges), "o", color=colour, ms=4)
            profile_ax.plot(prof["levels"], prof["profile"], color=colour, lw=1.2,
                            label=f"{row['joint'].limb} (arc {prof['arc']})")
            profile_ax.plot(nodes, np.interp(nodes, prof["levels"], prof["profile"]), "o", color=colour,
                            ms=4)
        for ax in (bend_ax, profile_ax):
            ax.axvline(row["cut"], color=colour, ls="-" if row["joint"].missed else ":", lw=1)
    bend_ax.set(xlabel="f (geodesic distance from the tip)", ylabel="bend range (°)",
                title=f"bend along the limb (parts {SCAN:g} x diagonal long)")
    profile_ax.set(xlabel="f (geodesic distance from the tip)", ylabel="contour RMS L_d, smoothed",
                   title="L_d along the limb (dots: kinskel's nodes)")
    bend_ax.legend(fontsize=7)
    profile_ax.legend(fontsize=7)


def figure(name: str, rows: list, V: np.ndarray, diagonal: float, out: Path) -> None:
    """Bend over the frames per joint, part residuals, bend and L_d profiles along the limbs."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 4, figsize=(20, 5.4), gridspec_kw={"width_ratios": [3, 2, 3, 3]})
    colours = plt.cm.tab10(np.arange(len(rows)))
    _angle_panel(axes[0], name, rows, colours)
    _residual_panel(axes[1], rows)
    _limb_panels(axes[2], axes[3], rows, colours, V, diagonal)
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)
    print(f"  wrote {out}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--capture", choices=sorted(STUDIES), action="append",
                        help="capture to study (repeatable; default both)")
    parser.add_argument("--no-figures", action="store_true", help="print the table only")
    parser.add_argument("--images", type=Path, default=IMAGES, help="folder of the figures")
    args = parser.parse_args(argv)
    for name in args.capture or sorted(STUDIES):
        if not (DATA / f"{name}.npz").is_file():
            print(f"capture_joints: {DATA / name}.npz not found (the captures are read in place)",
                  file=sys.stderr)
            return 2
        start = time.perf_counter()
        result, V, limbs, rows, diagonal, faces = study(name)
        print_table(name, V, limbs, rows, diagonal)
        along = along_table(name, result, V, faces, limbs, diagonal)
        if not args.no_figures:
            figure(name, rows, V, diagonal, args.images / f"{name}-joints-bend.png")
            along_figure(name, along, args.images / f"{name}-joints-along.png")
        print(f"  ({time.perf_counter() - start:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
