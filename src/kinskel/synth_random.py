"""A randomised family of skeleton-driven creatures, built independently of :mod:`kinskel.synth`.

The hand-built creatures of :mod:`kinskel.synth` are what the method was tuned on; this family is the
yardstick it is judged by. One integer seed determines everything: the creature, its mesh builder, its
skinning model and its motion. Seeds below 1000 are for tuning; ``bench/accuracy.py --heldout`` reports
on seeds 1000-1099, on which no parameter may be chosen.

Creatures (``kind``)
    ``"torso"``: an ellipsoid torso with 1-6 limbs. ``"spine"``: a body of 2-3 ellipsoid blobs strung on
    a short spine chain (a thinner waist tube at every spine joint), with 1-6 limbs on the blobs. ``"chain"``: a
    tapering snake of 4-9 bones with no body. A limb has 1-4 bones of random lengths (0.12-0.45) and
    radii (0.03-0.14, tapering), bent at random at its joints; its root joint (shoulder, hip) lies
    inside the body, 0.25-0.8 limb radii below the surface where the limb leaves it, so that the
    articulation sits in the blend region as in real rigs. About a third of the limbs end in a palm
    blob (their last joint, the wrist, inside the palm) carrying 0-5 fingers of 1-3 bones; a palm with
    no finger is a head (a tip joint at its far pole). Creatures whose parts touch are redrawn, and so
    are the rare ones a builder cannot mesh cleanly at the requested size (``params["redraws"]``
    counts them; :func:`random_creature` with that count gives the creature used). Every creature is
    turned to stand along its longest extent (y, the height that normalises the errors).

Mesh builders (``builder``)
    ``"implicit"``: exponential smooth minimum (``-k log sum exp(-d/k)``, blend radius ``k`` drawn per
    seed) of exact round-cone distances around the bones and ellipsoid distances of the blobs,
    polygonised by marching cubes and relaxed tangentially (vertices slide along the surface only).
    ``"tubes"``: swept tubes, in the manner of skeletal mesh modellers: rings of ``k`` vertices (``k``
    from the thickest radius, at least 8; spaced by the local radius) along the corner-rounded
    centreline of each bone path, rings stitched into quads, hemispherical caps at the tips; every
    blob is the convex hull of evenly spread points on its ellipsoid, with a hole cut where each tube
    meets it and the hole's rim bridged to the tube's end ring (a collar, not a smooth blend). Both
    give one closed, oriented 2-manifold piece with a face count near the request (implicit meshes
    get more where the thinnest limb needs a finer grid: spacing at most its radius / 1.1).

Skinning (``skinning``, ``blending``)
    For every vertex and segment the normalised distance ``q`` (distance to a bone's axis over its
    radius there, or the ellipsoid's radial coordinate) is computed. ``"sharp"``: weights
    ``exp(-(q - q_min) / tau)`` with tau 0.03-0.1 (a vertex follows one segment except in a narrow band
    around a joint). ``"wide"``: inverse-distance weights ``q ** -p`` with p 3-5 over all segments
    (wide at junctions, and limbs drag on the body). Four influences at most. Vertices are moved by
    linear blend skinning (``"lbs"``) or dual-quaternion skinning (``"dqs"``).

Motion
    Each non-root joint is static with probability 0.2 (and every joint of a limb with probability
    0.15); an animated joint swings by ``A sin(2 pi c t + phase)`` about an axis at least 68 degrees
    from its bone (not a pure twist), and a third of them also about a second such axis (ball joints),
    with ``A`` 5-15 degrees for a third of the joints and 15-60 degrees otherwise and ``c`` 1-2.2
    cycles over the animation. The whole body turns by 20-60 degrees about a random axis and moves by
    0.1-0.5 of its size.

Ground truth
    As :func:`kinskel.synth.generate`: every joint's position in every frame (a joint rotates about its
    rest position, so its parent's transform carries it), the parents, and ``articulated``: the joints
    with a parent bone and a child bone whose rotation is animated, i.e. whose bones rotate relative
    to each other (the meaning of ../shared/data/README.md). Static joints, the root and the tips are
    not articulations.

Examples
--------
>>> from kinskel import synth
>>> animation = synth.generate_random(1000, faces=8000, frames=20)
>>> animation.params["kind"] in synth.RANDOM_KINDS
True
>>> animation.joints.shape[0]
20
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import sparse
from scipy.spatial import ConvexHull, cKDTree

from ._synthcore import (SynthAnimation, _rotation_matrix, _topological_order, check_closed_manifold,
                         fit_face_count, largest_component, largest_influences)
from .errors import InputError
from .geometry import linear_blend_skinning as skin

__all__ = ["RANDOM_KINDS", "RANDOM_BUILDERS", "RANDOM_SKINNINGS", "RANDOM_BLENDINGS", "Blob", "TubePath",
           "RandomCreature", "Motion", "random_creature", "generate_random", "mesh_random_creature",
           "random_skin_weights", "dual_quaternion_skin"]

RANDOM_KINDS = ("torso", "spine", "chain")
RANDOM_BUILDERS = ("implicit", "tubes")
RANDOM_SKINNINGS = ("sharp", "wide")
RANDOM_BLENDINGS = ("lbs", "dqs")

_MIN_RADIUS = 0.03
_MAX_INFLUENCES = 4
_MIN_WEIGHT = 1e-3
_MIN_RING = 8          # vertices around the thinnest tube
_ATTEMPTS = 60


class _BuildFailure(RuntimeError):
    """A drawn creature that a builder cannot mesh cleanly (it is redrawn)."""


# ------------------------------------------------------------------------------------------ creature

@dataclass
class Blob:
    """An ellipsoid part (torso, spine blob, palm, head) of the segment of joint ``segment``.

    ``rotation`` (3, 3) has the ellipsoid's axes as columns, ``radii`` (3,) its semi-axes.
    """

    center: np.ndarray
    radii: np.ndarray
    rotation: np.ndarray
    segment: int

    def local(self, points: np.ndarray) -> np.ndarray:
        """(..., 3) coordinates of points (..., 3) in the unit-sphere frame of the ellipsoid."""
        return ((points - self.center) @ self.rotation) / self.radii

    def sdf(self, points: np.ndarray) -> np.ndarray:
        """(...,) approximate signed distance (exact on the surface, first order near it)."""
        local = (points - self.center) @ self.rotation
        k0 = np.linalg.norm(local / self.radii, axis=-1)
        k1 = np.linalg.norm(local / self.radii ** 2, axis=-1)
        return k0 * (k0 - 1.0) / np.maximum(k1, 1e-12)

    def surface_point(self, direction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Point on the ellipsoid (3,) at unit-sphere ``direction`` (3,) and the outward normal (3,)."""
        point = self.center + self.rotation @ (self.radii * direction)
        normal = self.rotation @ (direction / self.radii)
        return point, normal / np.linalg.norm(normal)

    def exit_point(self, inside: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """Where the ray from ``inside`` (3,) along unit ``direction`` (3,) leaves the ellipsoid."""
        p, d = self.local(inside), (direction @ self.rotation) / self.radii
        a, b, c = d @ d, 2 * p @ d, p @ p - 1.0
        return inside + direction * (-b + np.sqrt(max(b * b - 4 * a * c, 0.0))) / (2 * a)

    def area(self) -> float:
        """Surface area (Knud Thomsen's approximation, within about 1%)."""
        a, b, c = self.radii ** 1.6075
        return float(4 * np.pi * ((a * b + a * c + b * c) / 3) ** (1 / 1.6075))


@dataclass
class TubePath:
    """A chain of tapered bones: ``points`` (n+1, 3) with ``radii`` (n+1,); edge e (points e to e+1)
    moves with the segment of joint ``segments[e]``. ``start``/``end`` is the index of the blob that the
    path leaves/enters (its first/last point is then inside the blob, and the edge there runs along the
    blob's normal where it crosses the surface) or -1 for a free end (a tip, capped)."""

    points: np.ndarray
    radii: np.ndarray
    segments: np.ndarray
    start: int = -1
    end: int = -1


@dataclass
class Motion:
    """Per-joint sinusoidal rotations and a global rigid motion (see the module docstring).

    animated (J,) bool; amplitudes, cycles, phases (J, 2); axes (J, 2, 3) unit; global_axis (3,),
    global_angle (degrees), direction (3,), translation (fraction of the size).
    """

    animated: np.ndarray
    amplitudes: np.ndarray
    axes: np.ndarray
    cycles: np.ndarray
    phases: np.ndarray
    global_axis: np.ndarray
    global_angle: float
    direction: np.ndarray
    translation: float


@dataclass
class RandomCreature:
    """A drawn creature: skeleton, parts, and the builder, skinning and motion that go with it.

    Attributes
    ----------
    seed : int
    kind : one of RANDOM_KINDS
    builder, skinning, blending : one of RANDOM_BUILDERS, RANDOM_SKINNINGS, RANDOM_BLENDINGS
    joint_names : list of str (J)
    rest_joints : (J, 3) float64
    joint_parents : (J,) int64, -1 for the root
    blobs : list of Blob
    paths : list of TubePath
    blend : float, the smooth-union radius of the implicit builder
    skin_parameter : float, tau of sharp blends or the power p of wide blends
    motion : Motion
    """

    seed: int
    kind: str
    builder: str
    skinning: str
    blending: str
    joint_names: list = field(default_factory=list)
    rest_joints: np.ndarray = None
    joint_parents: np.ndarray = None
    blobs: list = field(default_factory=list)
    paths: list = field(default_factory=list)
    blend: float = 0.02
    skin_parameter: float = 0.05
    motion: Motion = None

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def min_radius(self) -> float:
        return float(min(path.radii.min() for path in self.paths))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned box (lo (3,), hi (3,)) around every part."""
        lo = [p.points.min(0) - p.radii.max() for p in self.paths]
        hi = [p.points.max(0) + p.radii.max() for p in self.paths]
        for blob in self.blobs:
            extent = np.abs(blob.rotation) @ blob.radii
            lo.append(blob.center - extent)
            hi.append(blob.center + extent)
        return np.min(lo, axis=0), np.max(hi, axis=0)

    @property
    def size(self) -> float:
        lo, hi = self.bounds()
        return float(np.linalg.norm(hi - lo))


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _perpendicular(v: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
    """A unit vector perpendicular to unit ``v`` (3,), random when ``rng`` is given."""
    w = rng.normal(size=3) if rng is not None else np.eye(3)[np.argmin(np.abs(v))]
    w = w - (w @ v) * v
    return w / np.linalg.norm(w)


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


class _Rig:
    """Collects joints, blobs and paths while a creature is drawn."""

    def __init__(self):
        self.names, self.positions, self.parents = [], [], []
        self.blobs: list[Blob] = []
        self.paths: list[TubePath] = []

    def joint(self, name: str, position, parent: int) -> int:
        self.names.append(name)
        self.positions.append(np.asarray(position, dtype=np.float64))
        self.parents.append(parent)
        return len(self.names) - 1

    def blob(self, center, radii, rotation, segment: int) -> int:
        self.blobs.append(Blob(np.asarray(center, float), np.asarray(radii, float), rotation, segment))
        return len(self.blobs) - 1

    def try_part(self, grow, blend_fraction: float, tries: int = 8) -> bool:
        """Call ``grow()`` (which adds a limb) until the parts stay clear of each other, undoing each
        failed try; False (and nothing added) when no try succeeds."""
        for _ in range(tries):
            sizes = (len(self.names), len(self.blobs), len(self.paths))
            grow()
            creature = RandomCreature(0, "", "", "", "", list(self.names), np.array(self.positions),
                                      np.array(self.parents, dtype=np.int64), self.blobs, self.paths)
            creature.blend = blend_fraction * creature.min_radius
            if _parts_clear(creature):
                return True
            for items, size in zip((self.names, self.positions, self.parents), sizes[:1] * 3):
                del items[size:]
            del self.blobs[sizes[1]:]
            del self.paths[sizes[2]:]
        return False


def _bent_directions(rng, first: np.ndarray, count: int, max_bend: float) -> np.ndarray:
    """(count, 3) unit directions, each turned from the previous by up to ``max_bend`` degrees."""
    directions = [first]
    for _ in range(count - 1):
        axis = _perpendicular(directions[-1], rng)
        angle = np.radians(rng.uniform(0.0, max_bend))
        directions.append(_rotation_matrix(axis, angle) @ directions[-1])
    return np.array(directions)


def _grow_limb(rig: _Rig, rng, name: str, parent: int, blob: int, exit_point, normal, radius: float,
               segments: int, hand: bool, length_scale: float = 1.0) -> None:
    """A limb leaving blob ``blob`` at ``exit_point`` along its outward ``normal``; its root joint lies
    inside the blob, below the exit; optionally ends in a palm with fingers (or a head)."""
    depth = rng.uniform(0.25, 0.8) * radius
    lengths = rng.uniform(0.12, 0.45, segments) * length_scale
    lengths[0] = max(lengths[0], depth + 2.5 * radius)  # the first bone clears the body
    directions = _bent_directions(rng, normal, segments, 40.0)
    root = exit_point - depth * normal
    points = root + np.concatenate([np.zeros((1, 3)), np.cumsum(lengths[:, None] * directions, 0)])
    radii = np.maximum(radius * np.cumprod(np.r_[1.0, rng.uniform(0.75, 1.0, segments)]), _MIN_RADIUS)
    with_palm = hand and rng.random() < 0.35
    ids = [rig.joint(f"{name}_0", points[0], parent)]
    for k in range(1, segments + 1):
        label = f"{name}_{k}" if (k < segments or with_palm) else f"{name}_tip"
        ids.append(rig.joint(label, points[k], ids[-1]))
    path = TubePath(points, radii, np.array(ids[:-1]), start=blob)
    rig.paths.append(path)
    if with_palm:
        _grow_palm(rig, rng, name, path, ids[-1], directions[-1])


def _grow_palm(rig: _Rig, rng, name: str, path: TubePath, wrist: int, direction) -> None:
    """A palm blob owned by joint ``wrist`` (the path's last point, inside the palm) and 0-5 fingers;
    with no finger the palm is a head and gets a tip joint at its far pole."""
    r_end = path.radii[-1]
    depth = rng.uniform(0.25, 0.6) * r_end
    radii = np.array([rng.uniform(1.3, 2.0), rng.uniform(1.5, 2.4), rng.uniform(1.25, 1.5)]) * r_end
    side = _perpendicular(direction, rng)
    rotation = np.stack([direction, side, np.cross(direction, side)], axis=1)
    entry = rig.positions[wrist] - depth * direction
    palm = rig.blob(entry + radii[0] * direction, radii, rotation, wrist)
    path.end = palm
    fingers = int(rng.integers(0, 6))
    if fingers == 0:
        rig.joint(f"{name}_head_tip", entry + 2 * radii[0] * direction, wrist)
        return
    spread = np.radians(rng.uniform(20.0, 65.0))
    for f, psi in enumerate(np.linspace(-spread, spread, fingers) if fingers > 1 else [0.0]):
        exit_point, normal = rig.blobs[palm].surface_point(np.array([np.cos(psi), np.sin(psi), 0.0]))
        radius = max(r_end * rng.uniform(0.3, 0.6), _MIN_RADIUS)
        _grow_limb(rig, rng, f"{name}_f{f}", wrist, palm, exit_point, normal, radius,
                   int(rng.integers(1, 4)), hand=False, length_scale=0.5)


def _limb_sites(rng, blob: Blob, count: int, max_pole: float = 1.0) -> list[tuple]:
    """``count`` random (exit point, normal) pairs on ``blob``, the unit-sphere direction's first
    coordinate (along the blob's first axis) within ``max_pole``."""
    sites = []
    while len(sites) < count:
        u = _unit(rng.normal(size=3))
        if abs(u[0]) <= max_pole:
            sites.append(blob.surface_point(u))
    return sites


def _draw_torso(rig: _Rig, rng, blend_fraction: float) -> None:
    a = rng.uniform(0.22, 0.45)
    radii = np.array([a, a * rng.uniform(0.45, 0.9), a * rng.uniform(0.4, 0.85)])
    torso_joint = rig.joint("torso", np.zeros(3), -1)
    torso = rig.blob(np.zeros(3), radii, _random_rotation(rng), torso_joint)
    for k in range(int(rng.integers(1, 7))):
        def grow(k=k):
            point, normal = _limb_sites(rng, rig.blobs[torso], 1)[0]
            radius = rng.uniform(_MIN_RADIUS + 0.005, min(0.14, 0.6 * radii.min()))
            _grow_limb(rig, rng, f"limb{k}", torso_joint, torso, point, normal, radius,
                       int(rng.integers(1, 5)), hand=True)
        rig.try_part(grow, blend_fraction)


def _draw_spine(rig: _Rig, rng, blend_fraction: float) -> None:
    bones = int(rng.integers(2, 4))
    thickness = rng.uniform(0.09, 0.17)
    lengths = rng.uniform(0.3, 0.5, bones)
    directions = _bent_directions(rng, _unit(rng.normal(size=3)), bones, 30.0)
    points = np.concatenate([np.zeros((1, 3)), np.cumsum(lengths[:, None] * directions, 0)])
    spine = [rig.joint("spine_0", points[0], -1)]
    for k in range(1, bones + 1):
        spine.append(rig.joint(f"spine_{k}" if k < bones else "spine_tip", points[k], spine[-1]))
    blobs = []
    for k in range(bones):
        side = _perpendicular(directions[k], rng)
        rotation = np.stack([directions[k], side, np.cross(directions[k], side)], axis=1)
        radii = np.array([0.5 * lengths[k] * rng.uniform(0.6, 0.75), thickness * rng.uniform(0.85, 1.15),
                          thickness * rng.uniform(0.7, 1.0)])
        blobs.append(rig.blob(0.5 * (points[k] + points[k + 1]), radii, rotation, spine[k]))
    # the spine's end joints at the far poles of the end blobs (bone tips on the surface, not beyond)
    first, last = rig.blobs[blobs[0]], rig.blobs[blobs[-1]]
    rig.positions[spine[0]] = first.center - first.radii[0] * directions[0]
    rig.positions[spine[-1]] = last.center + last.radii[0] * directions[-1]
    for k in range(1, bones):
        # the waist at spine joint k: a tube from the centre of blob k-1 to the centre of blob k
        waist = thickness * rng.uniform(0.4, 0.6)
        rig.paths.append(TubePath(np.stack([rig.blobs[k - 1].center, points[k], rig.blobs[k].center]),
                                  np.array([waist, waist, waist]), np.array([spine[k - 1], spine[k]]),
                                  start=blobs[k - 1], end=blobs[k]))
    for k in range(int(rng.integers(1, 7))):
        def grow(k=k):
            b = int(rng.integers(0, bones))
            blob = rig.blobs[blobs[b]]
            point, normal = _limb_sites(rng, blob, 1, max_pole=0.35)[0]
            radius = rng.uniform(_MIN_RADIUS + 0.005, min(0.12, 0.6 * blob.radii[1:].min()))
            _grow_limb(rig, rng, f"limb{k}", spine[b], blobs[b], point, normal, radius,
                       int(rng.integers(1, 5)), hand=True)
        rig.try_part(grow, blend_fraction)


def _draw_chain(rig: _Rig, rng, blend_fraction: float) -> None:
    bones = int(rng.integers(4, 10))
    lengths = rng.uniform(0.12, 0.3, bones)
    directions = _bent_directions(rng, _unit(rng.normal(size=3)), bones, 35.0)
    points = np.concatenate([np.zeros((1, 3)), np.cumsum(lengths[:, None] * directions, 0)])
    radii = np.maximum(np.linspace(rng.uniform(0.05, 0.11), rng.uniform(0.02, 0.06), bones + 1),
                       _MIN_RADIUS)
    ids = [rig.joint("chain_0", points[0], -1)]
    for k in range(1, bones + 1):
        ids.append(rig.joint(f"chain_{k}" if k < bones else "chain_tip", points[k], ids[-1]))
    rig.paths.append(TubePath(points, radii, np.array(ids[:-1])))


_DRAW = {"torso": _draw_torso, "spine": _draw_spine, "chain": _draw_chain}


def _outside_parts(creature: RandomCreature, samples: int = 12):
    """Sample points (P, S, 3) along every bone outside the blobs its path is attached to, their
    radii (P, S), the path of each bone (P,) and the edge within it (P,)."""
    points, radii, owner, edge = [], [], [], []
    for p, path in enumerate(creature.paths):
        for e in range(len(path.segments)):
            a, b = path.points[e], path.points[e + 1]
            if e == 0 and path.start >= 0:
                a = creature.blobs[path.start].exit_point(a, _unit(b - a))
            if e == len(path.segments) - 1 and path.end >= 0:
                b = creature.blobs[path.end].exit_point(b, _unit(a - b))
            t = np.linspace(0.0, 1.0, samples)[:, None]
            points.append(a + t * (b - a))
            radii.append(np.interp(t[:, 0], [0, 1], path.radii[e:e + 2]))
            owner.append(p)
            edge.append(e)
    return np.array(points), np.array(radii), np.array(owner), np.array(edge)


def _parts_clear(creature: RandomCreature) -> bool:
    """No two bones (other than neighbours on a path) and no bone and foreign blob come closer than a
    clearance of half the thinner radius (plus the blend radius), so that no parts fuse."""
    points, radii, owner, edge = _outside_parts(creature)
    P, S = radii.shape
    gap = 0.5 * np.minimum(radii.min(1)[:, None], radii.min(1)[None]) + creature.blend
    flat = points.reshape(-1, 3)
    distance = np.linalg.norm(flat[:, None] - flat[None], axis=2).reshape(P, S, P, S)
    clearance = (distance - radii[:, :, None, None] - radii[None, None]).min(axis=(1, 3))
    neighbours = (owner[:, None] == owner[None]) & (np.abs(edge[:, None] - edge[None]) <= 1)
    if np.any((clearance < gap) & ~neighbours):
        return False
    if not _footprints_apart(creature):
        return False
    for b, blob in enumerate(creature.blobs):
        attached = np.array([path.start == b or path.end == b for path in creature.paths])
        near = blob.sdf(points) - radii  # (P, S)
        if np.any((near.min(1) < gap.min(1)) & ~attached[owner]):
            return False
        for o, other in enumerate(creature.blobs[b + 1:], start=b + 1):
            shared = any({path.start, path.end} == {b, o} for path in creature.paths)
            u = _unit(np.random.default_rng(0).normal(size=(200, 3)))
            surface = other.center + (u * other.radii) @ other.rotation.T
            if not shared and blob.sdf(surface).min() < creature.blend + _MIN_RADIUS:
                return False
    return True


def _footprints_apart(creature: RandomCreature, margin: float = 0.04) -> bool:
    """Where tubes meet one blob, their crossings of its surface are apart by 1.2 times the sum of
    their radii plus ``margin`` (room for the swept-tube builder's hole rims at 5k faces)."""
    sites = {}
    for path in creature.paths:
        for end, blob in ((0, path.start), (-1, path.end)):
            if blob >= 0:
                inward = path.points[1 if end == 0 else -2] - path.points[end]
                point = creature.blobs[blob].exit_point(path.points[end], _unit(inward))
                sites.setdefault(blob, []).append((point, path.radii[end]))
    for entries in sites.values():
        points = np.array([p for p, _ in entries])
        radii = np.array([r for _, r in entries])
        distance = np.linalg.norm(points[:, None] - points[None], axis=2)
        needed = 1.2 * (radii[:, None] + radii[None]) + margin
        if np.any((distance < needed)[np.triu_indices(len(entries), k=1)]):
            return False
    return True


def _draw_choices(seed: int) -> dict:
    rng = np.random.default_rng([seed, 0])
    kind = RANDOM_KINDS[int(rng.choice(3, p=[0.45, 0.35, 0.2]))]
    builder = RANDOM_BUILDERS[int(rng.integers(2))]
    skinning = RANDOM_SKINNINGS[int(rng.integers(2))]
    blending = RANDOM_BLENDINGS[int(rng.integers(2))]
    parameter = rng.uniform(0.03, 0.1) if skinning == "sharp" else rng.uniform(3.0, 5.0)
    return {"kind": kind, "builder": builder, "skinning": skinning, "blending": blending,
            "skin_parameter": float(parameter), "blend_fraction": float(rng.uniform(0.3, 0.8))}


def random_creature(seed: int, redraw: int = 0) -> RandomCreature:
    """The creature of ``seed`` with its builder, skinning model and motion (see the module docstring).

    Parameters
    ----------
    seed : int, >= 0
    redraw : int
        0 for the seed's creature; :func:`generate_random` asks for the next redraw (same builder,
        skinning and motion law, another tree) when its builder cannot mesh a creature cleanly at the
        requested size, and records the count in ``params["redraws"]``.

    Returns
    -------
    RandomCreature
    """
    seed = _check_seed(seed)
    choices = _draw_choices(seed)
    rng = np.random.default_rng([seed, 1] if redraw == 0 else [seed, 1, redraw])
    for _ in range(_ATTEMPTS):
        creature = _draw_once(seed, choices, rng)
        if _parts_clear(creature):
            creature.motion = _draw_motion(creature, np.random.default_rng([seed, 2]))
            return creature
    raise RuntimeError(f"seed {seed}: no clear creature in {_ATTEMPTS} draws")


def _draw_once(seed: int, choices: dict, rng) -> RandomCreature:
    rig = _Rig()
    _DRAW[choices["kind"]](rig, rng, choices["blend_fraction"])
    creature = RandomCreature(seed, choices["kind"], choices["builder"], choices["skinning"],
                              choices["blending"], list(rig.names), np.array(rig.positions),
                              np.array(rig.parents, dtype=np.int64), rig.blobs, rig.paths,
                              skin_parameter=choices["skin_parameter"])
    creature.blend = choices["blend_fraction"] * creature.min_radius
    return _stand_up(creature)


def _stand_up(creature: RandomCreature) -> RandomCreature:
    """The creature turned so that its longest principal extent is along y (the height that
    normalises every error) and the next along x; the centroid of its parts moves to the origin."""
    points = np.concatenate([p.points for p in creature.paths] + [b.center[None] for b in creature.blobs])
    weights = np.concatenate([np.ones(len(p.points)) for p in creature.paths] +
                             [[4.0 * b.radii.mean() / creature.min_radius] for b in creature.blobs])
    centre = np.average(points, axis=0, weights=weights)
    _, vectors = np.linalg.eigh(np.cov((points - centre).T, aweights=weights))
    rotation = np.stack([vectors[:, 1], vectors[:, 2], vectors[:, 0]])  # rows: new x, y, z
    if np.linalg.det(rotation) < 0:
        rotation[2] *= -1
    creature.rest_joints = (creature.rest_joints - centre) @ rotation.T
    for path in creature.paths:
        path.points = (path.points - centre) @ rotation.T
    for blob in creature.blobs:
        blob.center = rotation @ (blob.center - centre)
        blob.rotation = rotation @ blob.rotation
    return creature


def _check_seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed={seed!r}: the seed must be an integer >= 0")
    return int(seed)


# -------------------------------------------------------------------------------- implicit builder

def _round_cone_sdf(points: np.ndarray, a, b, ra: float, rb: float) -> np.ndarray:
    """Exact signed distance (...,) of points (..., 3) to the round cone joining spheres (a, ra) and
    (b, rb) (Quilez's closed form)."""
    ba = b - a
    l2 = float(ba @ ba)
    rr = ra - rb
    a2 = l2 - rr * rr
    pa = points - a
    y = pa @ ba
    z = y - l2
    x2 = np.sum((pa * l2 - y[..., None] * ba) ** 2, axis=-1)
    y2, z2 = y * y * l2, z * z * l2
    k = np.sign(rr) * rr * rr * x2
    far_end = np.sign(z) * a2 * z2 > k
    near_end = np.sign(y) * a2 * y2 < k
    body = (np.sqrt(np.maximum(x2 * a2 / l2, 0.0)) + y * rr) / l2 - ra
    return np.where(far_end, np.sqrt(x2 + z2) / l2 - rb,
                    np.where(near_end, np.sqrt(x2 + y2) / l2 - ra, body))


def _primitives(creature: RandomCreature):
    """Every part as (kind, segment, params, lo (3,), hi (3,)): 'cone' (a, b, ra, rb) or 'blob'."""
    parts = []
    for path in creature.paths:
        for e, segment in enumerate(path.segments):
            a, b = path.points[e], path.points[e + 1]
            r = path.radii[e:e + 2].max()
            parts.append(("cone", int(segment), (a, b, path.radii[e], path.radii[e + 1]),
                          np.minimum(a, b) - r, np.maximum(a, b) + r))
    for blob in creature.blobs:
        extent = np.abs(blob.rotation) @ blob.radii
        parts.append(("blob", blob.segment, blob, blob.center - extent, blob.center + extent))
    return parts


def _implicit_field(creature: RandomCreature, lo: np.ndarray, counts: np.ndarray,
                    spacing: float) -> np.ndarray:
    """Exponential smooth-union distance on the grid ``lo + spacing * index`` of shape ``counts``.

    Each part is evaluated in its box grown by the margin; beyond, its term ``exp(-d/k)`` is below
    ``exp(-margin/k)``, the floor the sum starts from, so the zero level set is unchanged.
    """
    k = creature.blend
    margin = max(4.0 * spacing, 8.0 * k)
    total = np.full(tuple(counts), np.exp(-margin / k))
    for kind, _, params, plo, phi in _primitives(creature):
        start = np.clip(np.floor((plo - margin - lo) / spacing).astype(int), 0, counts)
        stop = np.clip(np.ceil((phi + margin - lo) / spacing).astype(int) + 1, 0, counts)
        axes = [lo[i] + spacing * np.arange(start[i], stop[i]) for i in range(3)]
        points = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
        d = _round_cone_sdf(points, *params) if kind == "cone" else params.sdf(points)
        block = tuple(slice(start[i], stop[i]) for i in range(3))
        total[block] += np.exp(-np.minimum(d, margin) / k)
    return -k * np.log(total)


def _tangential_relax(vertices: np.ndarray, faces: np.ndarray, iterations: int) -> np.ndarray:
    """Uniform-Laplacian steps with the normal component removed: triangles even out, the surface
    stays where marching cubes put it (to first order)."""
    n = len(vertices)
    rows = faces[:, [0, 1, 2, 1, 2, 0]].ravel()
    cols = faces[:, [1, 2, 0, 0, 1, 2]].ravel()
    adjacency = sparse.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    adjacency.data[:] = 1.0
    average = sparse.diags(1.0 / np.asarray(adjacency.sum(1)).ravel()) @ adjacency
    v = vertices.copy()
    for _ in range(iterations):
        a, b, c = (v[faces[:, i]] for i in range(3))
        face_normals = np.cross(b - a, c - a)
        normals = np.zeros_like(v)
        for i in range(3):
            np.add.at(normals, faces[:, i], face_normals)
        normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
        step = average @ v - v
        v = v + 0.5 * (step - np.sum(step * normals, axis=1, keepdims=True) * normals)
    return v


def _implicit_pass(creature: RandomCreature, spacing: float, relax: int):
    from skimage.measure import marching_cubes

    lo, hi = creature.bounds()
    lo = lo - 3 * spacing - 2 * creature.blend
    hi = hi + 3 * spacing + 2 * creature.blend
    counts = np.ceil((hi - lo) / spacing).astype(int) + 1
    values = _implicit_field(creature, lo, counts, spacing)
    # keep grid values off zero so that no vertex lands on a grid corner (zero-length edges)
    tiny = 0.05 * spacing
    values = np.where(np.abs(values) < tiny, np.where(values < 0, -tiny, tiny), values)
    verts, faces, _, _ = marching_cubes(values, 0.0, spacing=(spacing,) * 3, allow_degenerate=False)
    verts, faces = largest_component(verts.astype(np.float64) + lo, faces.astype(np.int64))
    a, b, c = (verts[faces[:, i]] for i in range(3))
    if np.einsum("ij,ij->i", a, np.cross(b, c)).sum() < 0:
        faces = faces[:, ::-1].copy()
    return _tangential_relax(verts, faces, relax) if relax else verts, faces


def _mesh_implicit(creature: RandomCreature, faces: int, relax: int):
    # marching cubes makes 2-3 triangles per spacing^2 of surface: measure the area coarsely
    coarse = creature.size / 45.0
    verts, tris = _implicit_pass(creature, coarse, 0)
    area = _area(verts, tris)
    cap = creature.min_radius / 1.1  # the thinnest limb keeps about 6 cells around
    spacing = min(np.sqrt(2.0 * area / faces), cap)
    for _ in range(3):
        verts, tris = _implicit_pass(creature, spacing, relax)
        ratio = len(tris) / faces
        if abs(ratio - 1) <= 0.04 or spacing >= cap * 0.999 and ratio > 1:
            break
        spacing = min(spacing * np.sqrt(ratio), cap)
    _check_coverage(creature, verts, spacing)
    return verts, tris


def _area(vertices: np.ndarray, faces: np.ndarray) -> float:
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    return float(0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())


def _check_coverage(creature: RandomCreature, vertices: np.ndarray, spacing: float) -> None:
    """Every bone end has mesh near it: no limb was lost to a thin neck in the polygonisation."""
    tree = cKDTree(vertices)
    for path in creature.paths:
        distance, _ = tree.query(path.points)
        if np.any(distance > 1.5 * path.radii + 2 * spacing + 3 * creature.blend):
            raise _BuildFailure("a limb is missing from the mesh")


# ----------------------------------------------------------------------------------- tube builder

def _rounded_centreline(corners: np.ndarray, radii: np.ndarray, samples: int = 16):
    """Dense points (m, 3) of the polyline ``corners`` (q, 3) with every inner corner replaced by a
    quadratic Bezier of legs up to its radius, the radius (m,) interpolated linearly by arc length
    between the corners' values, and the arc length (m,)."""
    pieces, anchors, count = [corners[:1]], [0], 1
    for i in range(1, len(corners) - 1):
        before, after = corners[i] - corners[i - 1], corners[i + 1] - corners[i]
        leg = min(0.9 * radii[i], 0.4 * np.linalg.norm(before), 0.4 * np.linalg.norm(after))
        p0, p2 = corners[i] - leg * _unit(before), corners[i] + leg * _unit(after)
        t = np.linspace(0.0, 1.0, samples)[:, None]
        pieces.append((1 - t) ** 2 * p0 + 2 * t * (1 - t) * corners[i] + t ** 2 * p2)
        anchors.append(count + samples // 2)
        count += samples
    pieces.append(corners[-1:])
    anchors.append(count)
    points = np.concatenate(pieces)
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]
    return points, np.interp(arc, arc[anchors], radii), arc


def _path_rings(creature: RandomCreature, path: TubePath, h: float):
    """Rings along a path: centres (R, 3), radii (R,), tangents (R, 3), with hemispherical caps of
    rings at free ends, and the two poles (3,) of the caps (None at an end attached to a blob)."""
    corners = path.points.copy()
    for end, blob_index in ((0, path.start), (-1, path.end)):
        if blob_index >= 0:
            direction = _unit(corners[1 if end == 0 else -2] - corners[end])
            exit_point = creature.blobs[blob_index].exit_point(corners[end], direction)
            corners[end] = exit_point + max(0.4 * path.radii[end], 0.8 * h) * direction
    dense, radius, arc = _rounded_centreline(corners, path.radii)
    # rings about as far apart as their vertices (0.87: near-equilateral triangles), so closer where
    # the tube tapers: ``along`` counts steps of the local size
    step = np.maximum(0.87 * 2 * np.pi * radius / _ring_size(path, h), 0.3 * h)
    along = np.r_[0.0, np.cumsum(np.diff(arc) * 0.5 * (1 / step[1:] + 1 / step[:-1]))]
    s = np.interp(np.linspace(0.0, along[-1], max(2, int(np.ceil(along[-1])) + 1)), along, arc)
    centres = np.stack([np.interp(s, arc, dense[:, i]) for i in range(3)], axis=1)
    gradient = np.gradient(dense, arc, axis=0)
    tangents = _unit(np.stack([np.interp(s, arc, gradient[:, i]) for i in range(3)], axis=1))
    radii = np.interp(s, arc, radius)
    poles = [None, None]
    for end, blob_index in ((0, path.start), (-1, path.end)):
        if blob_index >= 0:
            continue
        r, c, t = radii[end], centres[end], tangents[end]
        outward = t if end == -1 else -t
        poles[end] = c + r * outward
        m = max(2, int(round(0.5 * np.pi * r / (0.87 * 2 * np.pi * r / _ring_size(path, h)))))
        phi = np.linspace(0.0, 0.5 * np.pi, m + 2)[1:-1]
        cap_c, cap_r, cap_t = c + (r * np.sin(phi))[:, None] * outward, r * np.cos(phi), np.tile(t, (m, 1))
        if end == 0:
            centres, radii, tangents = np.r_[cap_c[::-1], centres], np.r_[cap_r[::-1], radii], np.r_[cap_t, tangents]
        else:
            centres, radii, tangents = np.r_[centres, cap_c], np.r_[radii, cap_r], np.r_[tangents, cap_t]
    return centres, radii, tangents, poles


def _ring_size(path: TubePath, h: float) -> int:
    """Vertices per ring of a path: about ``h`` apart on its thickest ring, at least 8."""
    return max(_MIN_RING, int(round(2 * np.pi * path.radii.max() / h)))


def _ring_vertices(centres, radii, tangents, k: int) -> np.ndarray:
    """(R, k, 3) ring vertices on rotation-minimising frames (the projection method)."""
    u = np.empty_like(tangents)
    u[0] = _perpendicular(tangents[0])
    for i in range(1, len(tangents)):  # one step per ring, not per vertex
        w = u[i - 1] - (u[i - 1] @ tangents[i]) * tangents[i]
        u[i] = w / np.linalg.norm(w)
    v = np.cross(tangents, u)
    theta = 2 * np.pi * np.arange(k) / k
    offsets = np.cos(theta)[None, :, None] * u[:, None] + np.sin(theta)[None, :, None] * v[:, None]
    return centres[:, None] + radii[:, None, None] * offsets


def _stitch(rings: np.ndarray) -> np.ndarray:
    """(2 k (R-1), 3) outward triangles between consecutive rings of vertex ids (R, k)."""
    a, b = rings[:-1], rings[1:]
    a1, b1 = np.roll(a, -1, axis=1), np.roll(b, -1, axis=1)
    return np.concatenate([np.stack([a, a1, b1], -1).reshape(-1, 3),
                           np.stack([a, b1, b], -1).reshape(-1, 3)])


class _TubeMesh:
    """Accumulates vertices and faces of the swept-tube builder."""

    def __init__(self):
        self.vertices, self.faces, self.count = [], [], 0
        self.attachments: dict[int, list] = {}

    def add(self, points: np.ndarray) -> np.ndarray:
        ids = self.count + np.arange(len(points))
        self.vertices.append(points)
        self.count += len(points)
        return ids

    def tube(self, creature: RandomCreature, path: TubePath, h: float) -> None:
        centres, radii, tangents, poles = _path_rings(creature, path, h)
        k = _ring_size(path, h)
        ring_points = _ring_vertices(centres, radii, tangents, k)
        rings = self.add(ring_points.reshape(-1, 3)).reshape(len(centres), k)
        self.faces.append(_stitch(rings))
        for end, blob_index, away in ((0, path.start, tangents[0]), (-1, path.end, -tangents[-1])):
            ring, pole = rings[end], poles[end]
            if blob_index >= 0:
                # ``away`` points from the blob along the tube: the hull must lie behind the ring
                self.attachments.setdefault(blob_index, []).append((ring, centres[end], away))
                continue
            tip = self.add(pole[None])[0]
            fan = np.stack([ring, np.roll(ring, -1), np.full(k, tip)], axis=1)
            self.faces.append(fan if end == -1 else fan[:, [2, 1, 0]])

    def blob(self, blob: Blob, attachments: list, h: float) -> None:
        """The blob's ellipsoid as the convex hull of evenly spread points, with a hole cut around
        every tube end that meets it and the hole's rim bridged to the tube's end ring."""
        samples = _fibonacci_ellipsoid(blob, max(60, int(blob.area() / (0.866 * h * h))))
        hull = ConvexHull(samples)
        tris = hull.simplices.copy()
        a, b, c = (samples[tris[:, i]] for i in range(3))
        flip = np.einsum("ij,ij->i", np.cross(b - a, c - a), hull.equations[:, :3]) < 0
        tris[flip] = tris[flip][:, [0, 2, 1]]
        everything = self.vertices_array()
        normals = _unit(((samples - blob.center) @ blob.rotation / blob.radii ** 2) @ blob.rotation.T)
        cut = np.zeros(len(samples), bool)
        for ring, centre, direction in attachments:
            r = np.linalg.norm(everything[ring] - centre, axis=1).max()
            rel = samples - centre
            along = rel @ direction
            radial = np.linalg.norm(rel - along[:, None] * direction, axis=1)
            # of the two places where the cylinder around the tube crosses the (convex) blob, the
            # one facing the tube
            cut |= (radial < r) & (normals @ direction > 0)
        tris = _open_holes(tris, cut)
        if not len(tris):
            raise _BuildFailure("the tube ends cover their whole blob")
        used = np.unique(tris)
        ids = np.full(len(samples), -1)
        ids[used] = self.add(samples[used])
        tris = ids[tris]
        everything = self.vertices_array()
        loops = _boundary_loops(tris)
        if len(loops) != len(attachments):
            raise _BuildFailure(f"{len(loops)} hole rims for {len(attachments)} tube ends on a blob")
        self.faces.append(tris)
        for ring, centre, direction in attachments:
            rim = min(loops, key=lambda loop: np.linalg.norm(everything[loop].mean(0) - centre))
            bridge = _bridge(everything, rim, ring, centre, direction)
            outward = everything[bridge].mean(1) - blob.center
            a, b, c = (everything[bridge[:, i]] for i in range(3))
            if np.einsum("ij,ij->", np.cross(b - a, c - a), outward) < 0:
                bridge = bridge[:, ::-1]
            self.faces.append(bridge)

    def vertices_array(self) -> np.ndarray:
        return np.concatenate(self.vertices)


def _open_holes(faces: np.ndarray, cut: np.ndarray, rounds: int = 10) -> np.ndarray:
    """The faces (m', 3) left when every face touching a ``cut`` vertex (n,) bool is removed, the cut
    grown over pinch vertices (two boundary edges leaving one vertex) so that every hole has a
    simple rim."""
    cut = cut.copy()
    for _ in range(rounds):
        kept = faces[~cut[faces].any(axis=1)]
        directed = kept[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
        size = len(cut)
        boundary = directed[~np.isin(directed[:, 0] * size + directed[:, 1],
                                     directed[:, 1] * size + directed[:, 0])]
        leaving = np.bincount(boundary[:, 0], minlength=size)
        if not np.any(leaving > 1):
            return kept
        cut |= leaving > 1
    raise _BuildFailure("a hole rim stays pinched")


def _boundary_loops(faces: np.ndarray) -> list[np.ndarray]:
    """Vertex loops (each (k,) int) of the boundary edges of an oriented triangle mesh (m, 3)."""
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    key = directed[:, 0] * (faces.max() + 1) + directed[:, 1]
    reverse = directed[:, 1] * (faces.max() + 1) + directed[:, 0]
    boundary = directed[~np.isin(key, reverse)]
    following = dict(zip(boundary[:, 0].tolist(), boundary[:, 1].tolist()))
    if len(following) != len(boundary):
        raise _BuildFailure("a hole rim touches itself")
    loops = []
    while following:  # one step per rim vertex: rims are short
        start = next(iter(following))
        loop = [start]
        while following[loop[-1]] != start:
            loop.append(following.pop(loop[-1]))
        following.pop(loop[-1])
        loops.append(np.array(loop))
    return loops


def _bridge(vertices: np.ndarray, rim: np.ndarray, ring: np.ndarray, centre, direction) -> np.ndarray:
    """Triangles (k + l, 3) joining two loops of vertex ids around the axis ``centre``, ``direction``:
    both walked in their own order, turning the same way about the axis, advancing on whichever
    loop's next vertex comes first in angle (orientation fixed by the caller)."""
    u = _perpendicular(direction)
    v = np.cross(direction, u)

    def by_angle(loop):
        # in loop order (so that every loop edge is used once), turning positively about the axis,
        # from the vertex of least angle; angles unwrapped along the loop
        rel = vertices[loop] - centre
        angle = np.unwrap(np.arctan2(rel @ v, rel @ u))
        if angle[-1] < angle[0]:
            loop, angle = loop[::-1], angle[::-1]
        first = int(np.argmin(np.mod(angle, 2 * np.pi)))
        loop = np.roll(loop, -first)
        angle = np.unwrap(np.roll(angle, -first))
        angle = angle - angle[0] + np.mod(angle[0], 2 * np.pi)
        return np.r_[loop, loop[0]], np.r_[angle, angle[0] + 2 * np.pi]

    (a, angle_a), (b, angle_b) = by_angle(rim), by_angle(ring)
    tris, i, j = [], 0, 0
    while i < len(rim) or j < len(ring):  # one step per loop vertex
        if j == len(ring) or (i < len(rim) and angle_a[i + 1] <= angle_b[j + 1]):
            tris.append((a[i], a[i + 1], b[j]))
            i += 1
        else:
            tris.append((a[i], b[j + 1], b[j]))
            j += 1
    return np.array(tris, dtype=np.int64)


def _fibonacci_ellipsoid(blob: Blob, count: int, iterations: int = 10) -> np.ndarray:
    """(count, 3) evenly spread points on the ellipsoid: a Fibonacci sphere mapped onto it (denser
    where it is less stretched), then spread by pushing neighbours apart to the mean spacing and
    projecting back radially."""
    i = np.arange(count) + 0.5
    z = 1 - 2 * i / count
    phi = np.pi * (1 + 5 ** 0.5) * i
    r = np.sqrt(1 - z * z)
    unit = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)
    local = unit * blob.radii
    spacing = np.sqrt(blob.area() / (0.866 * count))
    for _ in range(iterations):
        distance, neighbour = cKDTree(local).query(local, k=7)
        offset = local[:, None] - local[neighbour[:, 1:]]
        push = np.clip(spacing - distance[:, 1:], 0.0, None) / np.maximum(distance[:, 1:], 1e-12)
        local = local + 0.25 * np.sum(offset * push[..., None], axis=1)
        local = local / np.linalg.norm(local / blob.radii, axis=1, keepdims=True)
    return blob.center + local @ blob.rotation.T


def _tube_pass(creature: RandomCreature, h: float):
    mesh = _TubeMesh()
    for path in creature.paths:
        mesh.tube(creature, path, h)
    for b, blob in enumerate(creature.blobs):
        mesh.blob(blob, mesh.attachments.get(b, []), h)
    vertices, faces = mesh.vertices_array(), np.concatenate(mesh.faces).astype(np.int64)
    problem = check_closed_manifold(len(vertices), faces)
    if problem:
        raise _BuildFailure(f"tube mesh: {problem}")
    return vertices, faces


def _mesh_tubes(creature: RandomCreature, faces: int):
    return fit_face_count(lambda h: _tube_pass(creature, h), creature.size / 40.0, faces, rounds=4)


def mesh_random_creature(creature: RandomCreature, faces: int = 10000):
    """Rest-pose mesh of ``creature`` by its own builder, with about ``faces`` triangles.

    Returns
    -------
    vertices : (n, 3) float64
    faces : (m, 3) int64, one closed outward-oriented 2-manifold piece
    """
    if faces < 1000:
        raise InputError(f"faces={faces}: at least 1000 faces are needed")
    if creature.builder == "tubes":
        return _mesh_tubes(creature, faces)
    relax = int(np.random.default_rng([creature.seed, 3]).integers(1, 5))
    verts, tris = _mesh_implicit(creature, faces, relax)
    problem = check_closed_manifold(len(verts), tris)
    if problem:
        raise _BuildFailure(f"implicit mesh: {problem}")
    return verts, tris


# ---------------------------------------------------------------------------------------- skinning

def _segment_distances(creature: RandomCreature, points: np.ndarray) -> np.ndarray:
    """(n, J) normalised distance of points (n, 3) to every segment: distance to a bone's axis over
    its radius there, or an ellipsoid's radial coordinate; inf for segments without parts."""
    q = np.full((len(points), creature.n_joints), np.inf)
    for kind, segment, params, _, _ in _primitives(creature):
        if kind == "cone":
            a, b, ra, rb = params
            ab = b - a
            t = np.clip((points - a) @ ab / (ab @ ab), 0.0, 1.0)
            d = np.linalg.norm(points - a - t[:, None] * ab, axis=1) / (ra + t * (rb - ra))
        else:
            d = np.linalg.norm(params.local(points), axis=1)
        q[:, segment] = np.minimum(q[:, segment], d)
    return np.maximum(q, 0.05)


def random_skin_weights(creature: RandomCreature, vertices: np.ndarray):
    """Skin weights of rest vertices (n, 3) by the creature's skinning model.

    Returns
    -------
    indices : (n, 4) int64 segment (joint) indices
    weights : (n, 4) float64, rows sum to 1
    """
    q = _segment_distances(creature, vertices)
    if creature.skinning == "sharp":
        raw = np.exp(-(q - q.min(axis=1, keepdims=True)) / creature.skin_parameter)
    else:
        raw = q ** -creature.skin_parameter
    return largest_influences(raw, _MAX_INFLUENCES, _MIN_WEIGHT)


def _quaternions(rotations: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) as (w, x, y, z) of rotation matrices (..., 3, 3) (Shepperd)."""
    m = rotations
    trace = np.trace(m, axis1=-2, axis2=-1)
    candidates = np.stack([
        np.stack([1 + trace, m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0],
                  m[..., 1, 0] - m[..., 0, 1]], -1),
        np.stack([m[..., 2, 1] - m[..., 1, 2], 1 + 2 * m[..., 0, 0] - trace,
                  m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0]], -1),
        np.stack([m[..., 0, 2] - m[..., 2, 0], m[..., 0, 1] + m[..., 1, 0],
                  1 + 2 * m[..., 1, 1] - trace, m[..., 1, 2] + m[..., 2, 1]], -1),
        np.stack([m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0],
                  m[..., 1, 2] + m[..., 2, 1], 1 + 2 * m[..., 2, 2] - trace], -1)], -2)
    diagonal = np.stack([trace, m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]], -1)
    best = np.take_along_axis(candidates, np.argmax(diagonal, -1)[..., None, None], -2)[..., 0, :]
    return best / np.linalg.norm(best, axis=-1, keepdims=True)


def _quaternion_product(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    pw, pv, qw, qv = p[..., :1], p[..., 1:], q[..., :1], q[..., 1:]
    return np.concatenate([pw * qw - np.sum(pv * qv, -1, keepdims=True),
                           pw * qv + qw * pv + np.cross(pv, qv)], -1)


def dual_quaternion_skin(rest_vertices: np.ndarray, indices: np.ndarray, weights: np.ndarray,
                         transforms: np.ndarray) -> np.ndarray:
    """Dual-quaternion skinning (Kavan et al. 2007).

    Parameters
    ----------
    rest_vertices : (n, 3) float
    indices, weights : (n, k) influences (segment index, weight)
    transforms : (T, J, 4, 4) rigid world transform of every segment

    Returns
    -------
    (T, n, 3) float64 skinned positions
    """
    real = _quaternions(transforms[..., :3, :3])                                   # (T, J, 4)
    translation = np.concatenate([np.zeros(transforms.shape[:2] + (1,)), transforms[..., :3, 3]], -1)
    dual = 0.5 * _quaternion_product(translation, real)
    r, d = real[:, indices], dual[:, indices]                                      # (T, n, k, 4)
    # blend on the hemisphere of the strongest influence so that q and -q do not cancel
    sign = np.sign(np.sum(r * r[:, :, :1], -1, keepdims=True))
    sign[sign == 0] = 1.0
    w = weights[None, :, :, None] * sign
    br, bd = np.sum(w * r, 2), np.sum(w * d, 2)                                    # (T, n, 4)
    norm = np.linalg.norm(br, axis=-1, keepdims=True)
    br, bd = br / norm, bd / norm
    conjugate = br * np.array([1.0, -1.0, -1.0, -1.0])
    moved = _quaternion_product(_quaternion_product(br, np.concatenate(
        [np.zeros(rest_vertices.shape[:1] + (1,)), rest_vertices], -1)[None]), conjugate)[..., 1:]
    return moved + 2.0 * _quaternion_product(bd, conjugate)[..., 1:]


# ------------------------------------------------------------------------------------------ motion

def _draw_motion(creature: RandomCreature, rng) -> Motion:
    J = creature.n_joints
    parents = creature.joint_parents
    animated = (parents >= 0) & (rng.random(J) >= 0.2)
    limb_roots = [j for j in range(J) if parents[j] >= 0 and creature.joint_names[j].endswith("_0")]
    for root in limb_roots:
        if rng.random() < 0.15:
            animated[_descendants(parents, root)] = False
    small = rng.random(J) < 1 / 3
    amplitudes = np.where(small, rng.uniform(5.0, 15.0, J), rng.uniform(15.0, 60.0, J))
    amplitudes = np.stack([amplitudes, amplitudes * rng.uniform(0.3, 1.0, J)], axis=1)
    amplitudes[:, 1] *= rng.random(J) < 1 / 3
    axes = np.zeros((J, 2, 3))
    rest = creature.rest_joints
    for j in range(J):  # per joint, not per vertex
        children = np.flatnonzero(parents == j)
        bone = _unit(rest[children].mean(0) - rest[j]) if len(children) else np.array([0.0, 0.0, 1.0])
        for a in range(2):
            # at least 68 degrees from the bone, so the bones' angle really changes (not a twist)
            axes[j, a] = _unit(_perpendicular(bone, rng) + rng.uniform(-0.4, 0.4) * bone)
    return Motion(animated, amplitudes, axes, rng.uniform(1.0, 2.2, (J, 2)),
                  rng.uniform(0.0, 2 * np.pi, (J, 2)), _unit(rng.normal(size=3)),
                  float(rng.uniform(20.0, 60.0)), _unit(rng.normal(size=3)),
                  float(rng.uniform(0.1, 0.5)))


def _descendants(parents: np.ndarray, root: int) -> np.ndarray:
    """(J,) bool: ``root`` and every joint below it."""
    inside = np.zeros(len(parents), bool)
    inside[root] = True
    for j in _topological_order(parents):
        if parents[j] >= 0 and inside[parents[j]]:
            inside[j] = True
    return inside


def _pose(creature: RandomCreature, frames: int) -> np.ndarray:
    """(T, J, 4, 4) world transform of every segment in every frame."""
    motion, rest = creature.motion, creature.rest_joints
    t = np.linspace(0.0, 1.0, frames) if frames > 1 else np.zeros(1)
    angles = np.radians(motion.amplitudes)[None] * np.sin(
        2 * np.pi * motion.cycles[None] * t[:, None, None] + motion.phases[None])   # (T, J, 2)
    angles = np.where(motion.animated[None, :, None], angles, 0.0)
    rotation = _rotation_matrix(motion.axes[None, :, 0], angles[..., 0]) @ \
        _rotation_matrix(motion.axes[None, :, 1], angles[..., 1])                   # (T, J, 3, 3)
    local = np.zeros((frames, creature.n_joints, 4, 4))
    local[..., :3, :3] = rotation
    local[..., :3, 3] = rest - np.einsum("tjab,jb->tja", rotation, rest)
    local[..., 3, 3] = 1.0
    lo, hi = creature.bounds()
    centre = 0.5 * (lo + hi)
    spin = _rotation_matrix(motion.global_axis, np.radians(motion.global_angle) * t)  # (T, 3, 3)
    body = np.zeros((frames, 4, 4))
    body[:, :3, :3] = spin
    body[:, :3, 3] = centre - spin @ centre + (motion.translation * creature.size * t)[:, None] * \
        motion.direction
    body[:, 3, 3] = 1.0
    world = np.empty_like(local)
    for j in _topological_order(creature.joint_parents):  # per joint, all frames at once
        parent = creature.joint_parents[j]
        world[:, j] = (body if parent < 0 else world[:, parent]) @ local[:, j]
    return world


# -------------------------------------------------------------------------------------- public API

def _build(seed: int, faces: int):
    """The redraw count, the creature of ``seed`` and its mesh, redrawing (deterministically) what
    the builder cannot mesh."""
    creature = random_creature(seed)
    for attempt in range(_ATTEMPTS):
        try:
            return attempt, creature, mesh_random_creature(creature, faces)
        except _BuildFailure:
            creature = random_creature(seed, attempt + 1)
    raise RuntimeError(f"seed {seed}: no creature could be meshed in {_ATTEMPTS} draws")


def generate_random(seed: int, faces: int | None = None, frames: int = 20,
                    noise: float = 0.0) -> SynthAnimation:
    """The animation of the random creature of ``seed``, with its ground truth.

    Parameters
    ----------
    seed : int, >= 0
        Determines the creature, its builder, skinning model and motion (and the noise). Seeds below
        1000 are for tuning; 1000-1099 are the held-out benchmark.
    faces : int, optional
        Target triangle count (met within a few percent, more where the thinnest limb needs it);
        default drawn from the seed between 5000 and 20000.
    frames : int
        Number of frames T.
    noise : float
        Standard deviation of Gaussian noise on every vertex in every frame, as a fraction of the
        frame-0 bounding-box diagonal.

    Returns
    -------
    SynthAnimation
        ``shape`` is ``"random-<kind>"``; ``params`` holds seed, kind, builder, skinning, blending,
        faces, frames and noise.
    """
    seed = _check_seed(seed)
    if faces is None:
        faces = int(np.random.default_rng([seed, 4]).integers(5000, 20001))
    if frames < 1:
        raise InputError(f"frames={frames}: at least one frame is needed")
    if noise < 0:
        raise InputError(f"noise={noise}: the noise level must be >= 0")
    redraws, creature, (rest_vertices, tris) = _build(seed, faces)
    indices, weights = random_skin_weights(creature, rest_vertices)
    transforms = _pose(creature, frames)
    move = dual_quaternion_skin if creature.blending == "dqs" else skin
    vertices = move(rest_vertices, indices, weights, transforms)
    if noise > 0:
        diagonal = np.linalg.norm(np.ptp(vertices[0], axis=0))
        vertices = vertices + np.random.default_rng([seed, 5]).normal(scale=noise * diagonal,
                                                                      size=vertices.shape)
    parents = creature.joint_parents
    carrier = np.where(parents >= 0, parents, np.arange(len(parents)))
    rest_h = np.append(creature.rest_joints, np.ones((len(parents), 1)), axis=1)
    joints = np.einsum("tjab,jb->tja", transforms[:, carrier, :3, :], rest_h)
    has_child = np.zeros(len(parents), bool)
    has_child[parents[parents >= 0]] = True
    articulated = (parents >= 0) & has_child & creature.motion.animated & (frames > 1)
    params = {"seed": seed, "kind": creature.kind, "builder": creature.builder,
              "skinning": creature.skinning, "blending": creature.blending, "faces": faces,
              "frames": frames, "noise": noise, "redraws": redraws}
    return SynthAnimation(vertices, tris, joints, parents.copy(), articulated, list(creature.joint_names),
                          f"random-{creature.kind}", rest_vertices, indices, weights, transforms, 0,
                          params)
