"""Skeleton-driven test animations with a known ground truth (the paper's section 5 experiment).

A creature is a tree of joints (rest positions, parents) and a set of implicit primitives (tapered
capsules around bones, rounded boxes, ellipsoids, tori), each attached to the rigid *segment* of one
joint: segment ``j`` is the part of the body that moves with joint ``j``'s transform (the bones from
``j`` to its children plus any extra primitive). The body is the smooth union of the primitives,
polygonised by marching cubes at a grid spacing chosen to hit a requested face count, cleaned (largest
piece, closed 2-manifold checked) and Taubin-smoothed. Skin weights fall off with the normalised
distance to each segment's primitives; the mesh is animated by linear blend skinning with sinusoidal
joint rotations about the joints' rest positions plus a global rigid motion of the whole body.

The ground truth is every joint's position in every frame, the parent of each joint, and which joints
are *articulations*: interior joints (a parent bone and at least one child bone) whose rotation is
animated. Because each joint rotates about its own rest position, that position is exactly where the
motion pivots.

Examples
--------
>>> from kinskel import synth
>>> animation = synth.generate("hand", faces=10000, frames=30, amplitude=30, seed=0)
>>> animation.vertices.shape[0], int(animation.articulated.sum())
(30, 16)
>>> animation.save("hand.npz")                                   # doctest: +SKIP
>>> truth = synth.load_truth("hand.npz")                         # doctest: +SKIP
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy import sparse
from skimage.measure import marching_cubes

# shared with synth_random, which cannot import this module; all public here as kinskel.synth.<name>
from ._synthcore import (GroundTruth, SynthAnimation, _rotation_matrix, _topological_order,
                         check_closed_manifold, fit_face_count, largest_component, largest_influences)
from .errors import FormatError, InputError
from .geometry import face_areas
from .geometry import linear_blend_skinning as skin
from .synth_random import *  # noqa: F401,F403  the randomised family (held-out benchmark), public here too

__all__ = ["SHAPES", "SynthAnimation", "GroundTruth", "Creature", "generate", "build_creature",
           "polygonize", "skin_weights", "pose_transforms", "animate", "skin", "load_truth", "euler_genus"]

SHAPES = ("hand", "humanoid", "quadruped", "snake", "ring")

# Marching-cubes triangles per unit of area at unit grid spacing (measured on the creatures: about 2.0),
# used for the first guess of the grid spacing; a second pass corrects the remaining error.
_FACES_PER_AREA_AT_UNIT_SPACING = 2.0
_SKIN_FALLOFF = 5.0
_MIN_SKIN_WEIGHT = 1e-3
_MAX_INFLUENCES = 4


# ----------------------------------------------------------------------------------------- primitives

@dataclass
class Primitive:
    """One implicit piece of the body, attached to the segment of joint ``segment``.

    ``kind`` is ``"capsule"`` (params: a, b, radius_a, radius_b), ``"ellipsoid"`` (center, radii,
    rotation (3, 3) whose columns are the axes), ``"box"`` (center, half_extents, rounding, rotation)
    or ``"torus"`` (center, normal, major_radius, minor_radius).
    """

    kind: str
    segment: int
    params: dict

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounding box (lo (3,), hi (3,)) of the primitive."""
        p = self.params
        if self.kind == "capsule":
            r = max(p["radius_a"], p["radius_b"])
            pts = np.stack([p["a"], p["b"]])
            return pts.min(0) - r, pts.max(0) + r
        if self.kind == "ellipsoid":
            extent = np.abs(p["rotation"]) @ p["radii"]
            return p["center"] - extent, p["center"] + extent
        if self.kind == "box":
            extent = np.abs(p["rotation"]) @ p["half_extents"]
            return p["center"] - extent, p["center"] + extent
        if self.kind == "torus":
            r = p["major_radius"] + p["minor_radius"]
            return p["center"] - r, p["center"] + r
        raise ValueError(self.kind)

    @property
    def scale(self) -> float:
        """Thickness of the primitive, which normalises distances for the skin weights."""
        p = self.params
        if self.kind == "capsule":
            return float(min(p["radius_a"], p["radius_b"]))
        if self.kind == "ellipsoid":
            return float(np.min(p["radii"]))
        if self.kind == "box":
            return float(p["rounding"])
        return float(p["minor_radius"])

    def skin_distance(self, points: np.ndarray) -> np.ndarray:
        """(...,) distance of points (..., 3) outside the primitive, in units of its thickness.

        For a capsule it is the radial excess over the local radius plus the axial overshoot past
        either end (not the Euclidean distance to the end cap): it then grows linearly, not
        quadratically, past a joint, so that the skin weights of two bones meeting there cross with
        their steepest slope at the joint itself and the stretching of the skin peaks there.
        """
        if self.kind != "capsule":
            return np.maximum(self.sdf(points), 0.0) / self.scale
        p = self.params
        a, b = p["a"], p["b"]
        ab = b - a
        length = float(np.linalg.norm(ab))
        t = ((points - a) @ ab) / (length * length)
        clipped = np.clip(t, 0.0, 1.0)
        radius = p["radius_a"] + clipped * (p["radius_b"] - p["radius_a"])
        radial = np.linalg.norm(points - a - t[..., None] * ab, axis=-1)
        overshoot = np.abs(t - clipped) * length
        return (np.maximum(radial - radius, 0.0) + overshoot) / radius

    def sdf(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (approximate for tapered capsules and ellipsoids) of points (..., 3)."""
        p = self.params
        if self.kind == "capsule":
            a, b = p["a"], p["b"]
            ab = b - a
            t = np.clip(((points - a) @ ab) / float(ab @ ab), 0.0, 1.0)
            closest = a + t[..., None] * ab
            radius = p["radius_a"] + t * (p["radius_b"] - p["radius_a"])
            return np.linalg.norm(points - closest, axis=-1) - radius
        if self.kind == "ellipsoid":
            local = (points - p["center"]) @ p["rotation"]
            k0 = np.linalg.norm(local / p["radii"], axis=-1)
            k1 = np.linalg.norm(local / p["radii"] ** 2, axis=-1)
            return k0 * (k0 - 1.0) / np.maximum(k1, 1e-12)
        if self.kind == "box":
            local = np.abs((points - p["center"]) @ p["rotation"])
            q = local - (p["half_extents"] - p["rounding"])
            outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
            inside = np.minimum(q.max(axis=-1), 0.0)
            return outside + inside - p["rounding"]
        if self.kind == "torus":
            rel = points - p["center"]
            along = rel @ p["normal"]
            in_plane = np.linalg.norm(rel - along[..., None] * p["normal"], axis=-1)
            return np.hypot(in_plane - p["major_radius"], along) - p["minor_radius"]
        raise ValueError(self.kind)


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


# ------------------------------------------------------------------------------------------ creatures

@dataclass
class Creature:
    """A skeleton with the implicit body around it, in its rest pose.

    Attributes
    ----------
    name : str
    joint_names : list of str, length J
    rest_joints : (J, 3) float64 joint positions in the rest pose
    joint_parents : (J,) int64, -1 for the root
    hinge_axes : (J, 3) float64 main rotation axis of every joint (unit; zero where unused)
    animated : (J,) bool joints whose rotation is animated (interior, not kept rigid)
    primitives : list of Primitive
    blend : float radius of the smooth union
    """

    name: str
    joint_names: list = field(default_factory=list)
    rest_joints: np.ndarray = None
    joint_parents: np.ndarray = None
    hinge_axes: np.ndarray = None
    animated: np.ndarray = None
    primitives: list = field(default_factory=list)
    blend: float = 0.02

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def height(self) -> float:
        """Extent of the body along y."""
        lo = np.min([prim.bounds()[0] for prim in self.primitives], axis=0)
        hi = np.max([prim.bounds()[1] for prim in self.primitives], axis=0)
        return float(hi[1] - lo[1])


class _CreatureBuilder:
    """Collects joints and primitives; ``bone`` adds a tapered capsule on the segment of the parent."""

    def __init__(self, name: str, blend: float):
        self.name, self.blend = name, blend
        self.names, self.positions, self.parents, self.axes, self.rigid = [], [], [], [], []
        self.primitives: list[Primitive] = []

    def joint(self, name, position, parent=None, axis=None, rigid=False) -> int:
        self.names.append(name)
        self.positions.append(np.asarray(position, dtype=np.float64))
        self.parents.append(-1 if parent is None else parent)
        self.axes.append(np.zeros(3) if axis is None else _unit(axis))
        self.rigid.append(rigid)
        return len(self.names) - 1

    def bone(self, child: int, radius: float, radius_end: float | None = None) -> None:
        parent = self.parents[child]
        self.primitives.append(Primitive("capsule", parent, {
            "a": self.positions[parent], "b": self.positions[child],
            "radius_a": float(radius), "radius_b": float(radius if radius_end is None else radius_end)}))

    def chain(self, names, points, parent, radii, axis=None, rigid_first=False) -> list[int]:
        """Joints ``names`` at ``points``, each a child of the previous, bones of radii[k] to k+1."""
        indices = []
        for k, (name, point) in enumerate(zip(names, points)):
            index = self.joint(name, point, parent, axis=axis, rigid=(k == 0 and rigid_first))
            if k > 0:
                self.bone(index, radii[k - 1], radii[k])
            indices.append(index)
            parent = index
        return indices

    def ellipsoid(self, segment, center, radii, rotation=None) -> None:
        self.primitives.append(Primitive("ellipsoid", segment, {
            "center": np.asarray(center, float), "radii": np.asarray(radii, float),
            "rotation": np.eye(3) if rotation is None else np.asarray(rotation, float)}))

    def box(self, segment, center, half_extents, rounding, rotation=None) -> None:
        self.primitives.append(Primitive("box", segment, {
            "center": np.asarray(center, float), "half_extents": np.asarray(half_extents, float),
            "rounding": float(rounding), "rotation": np.eye(3) if rotation is None else rotation}))

    def torus(self, segment, center, normal, major_radius, minor_radius) -> None:
        self.primitives.append(Primitive("torus", segment, {
            "center": np.asarray(center, float), "normal": _unit(normal),
            "major_radius": float(major_radius), "minor_radius": float(minor_radius)}))

    def build(self) -> Creature:
        parents = np.array(self.parents, dtype=np.int64)
        has_child = np.zeros(len(parents), bool)
        has_child[parents[parents >= 0]] = True
        animated = (parents >= 0) & has_child & ~np.array(self.rigid, bool)
        rest = np.array(self.positions)
        axes = np.array(self.axes)
        for j in np.flatnonzero(animated & (np.linalg.norm(axes, axis=1) == 0)):
            child = np.flatnonzero(parents == j)[0]
            axes[j] = _unit(np.cross(rest[child] - rest[j], [0.0, 0.0, 1.0]) + [0, 0, 1e-9])
        return Creature(self.name, list(self.names), rest, parents, axes, animated,
                        list(self.primitives), self.blend)


def _hand() -> Creature:
    """A right hand, palm in the xy-plane facing +z: forearm stub, palm, thumb and four fingers.

    Every finger has three phalanges (MCP, PIP and DIP articulations), the thumb three bones (CMC, MCP,
    IP); with the wrist that makes 16 articulations.
    """
    b = _CreatureBuilder("hand", blend=0.02)
    forearm = b.joint("forearm", [0.0, -0.95, 0.0])
    wrist = b.joint("wrist", [0.0, -0.36, 0.0], forearm, axis=[1, 0, 0])
    b.bone(wrist, 0.17, 0.15)
    b.box(wrist, [0.0, 0.08, 0.0], [0.44, 0.44, 0.1], rounding=0.1)
    lengths = np.array([0.40, 0.27, 0.21])
    fingers = {"index": (0.33, 0.04, 1.0), "middle": (0.11, 0.01, 1.08),
               "ring": (-0.11, -0.03, 1.0), "little": (-0.33, -0.08, 0.82)}
    for name, (x, tilt, scale) in fingers.items():
        direction = _unit([np.sin(2.2 * tilt + 0.35 * x), 1.0, 0.0])
        base = np.array([x, 0.56, 0.0])  # knuckles just past the palm, in the finger tubes
        offsets = np.concatenate([[0.0], np.cumsum(lengths * scale)])
        points = base + offsets[:, None] * direction
        axis = np.cross(direction, [0.0, 0.0, 1.0])
        radii = [0.066, 0.062, 0.058, 0.054]
        b.chain([f"{name}_mcp", f"{name}_pip", f"{name}_dip", f"{name}_tip"], points, wrist, radii,
                axis=axis)
    thumb_dir = _unit([1.0, 0.9, 0.25])
    thumb_base = np.array([0.46, -0.10, 0.03]) + 0.05 * thumb_dir
    offsets = np.concatenate([[0.0], np.cumsum([0.30, 0.26, 0.21])])
    b.chain(["thumb_cmc", "thumb_mcp", "thumb_ip", "thumb_tip"],
            thumb_base + offsets[:, None] * thumb_dir, wrist, [0.078, 0.074, 0.068, 0.062],
            axis=_unit(np.cross(thumb_dir, [0.3, -0.3, 1.0])))
    return b.build()


def _humanoid() -> Creature:
    """A standing figure in an A-pose: waist, neck, shoulders, elbows, wrists, hips, knees, ankles."""
    b = _CreatureBuilder("humanoid", blend=0.03)
    pelvis = b.joint("pelvis", [0.0, 0.95, 0.0])
    waist = b.joint("waist", [0.0, 1.16, 0.0], pelvis, axis=[1, 0, 0.3])
    b.bone(waist, 0.125, 0.12)
    chest = b.joint("chest", [0.0, 1.36, 0.0], waist, rigid=True)
    b.bone(chest, 0.12, 0.13)
    b.ellipsoid(chest, [0.0, 1.40, 0.0], [0.18, 0.12, 0.11])
    neck = b.joint("neck", [0.0, 1.56, 0.0], chest, axis=[1, 0, 0])
    b.bone(neck, 0.05)
    head = b.joint("head", [0.0, 1.86, 0.0], neck)
    b.bone(head, 0.05)
    b.ellipsoid(neck, [0.0, 1.74, 0.01], [0.085, 0.11, 0.095])
    for side in (1.0, -1.0):
        s = "l" if side > 0 else "r"
        shoulder = b.joint(f"shoulder_{s}", [0.23 * side, 1.46, 0.0], chest, axis=[0, 0, 1])
        b.bone(shoulder, 0.055)
        direction = _unit([0.77 * side, -0.64, 0.0])
        offsets = np.cumsum([0.30, 0.27, 0.19])
        points = np.array([0.23 * side, 1.46, 0.0]) + offsets[:, None] * direction
        elbow, _, _ = b.chain([f"elbow_{s}", f"wrist_{s}", f"hand_{s}"], points, shoulder,
                                   [0.05, 0.042, 0.036], axis=[0.3, 0.3, 1.0])
        b.bone(elbow, 0.05, 0.045)
        hip = b.joint(f"hip_{s}", [0.10 * side, 0.85, 0.0], pelvis, axis=[1, 0, 0.2 * side])
        b.bone(hip, 0.07)
        knee = b.joint(f"knee_{s}", [0.15 * side, 0.52, 0.0], hip, axis=[1, 0, 0])
        b.bone(knee, 0.07, 0.055)
        ankle = b.joint(f"ankle_{s}", [0.19 * side, 0.12, 0.0], knee, axis=[1, 0, 0])
        b.bone(ankle, 0.052, 0.046)
        toe = b.joint(f"toe_{s}", [0.21 * side, 0.05, 0.21], ankle)
        b.bone(toe, 0.044, 0.036)
    return b.build()


def _quadruped() -> Creature:
    """A dog-like quadruped along x (head at +x): neck, head, four three-bone legs, a three-bone tail."""
    b = _CreatureBuilder("quadruped", blend=0.03)
    pelvis = b.joint("pelvis", [-0.45, 0.72, 0.0])
    chest = b.joint("chest", [0.40, 0.74, 0.0], pelvis, rigid=True)
    b.bone(chest, 0.15, 0.16)
    neck = b.joint("neck", [0.60, 0.86, 0.0], chest, axis=[0, 0, 1])
    b.bone(neck, 0.075)
    head = b.joint("head", [0.76, 1.10, 0.0], neck, axis=[0, 0, 1])
    b.bone(head, 0.07, 0.065)
    snout = b.joint("snout", [1.10, 1.07, 0.0], head)
    b.bone(snout, 0.075, 0.05)
    b.ellipsoid(head, [0.93, 1.12, 0.0], [0.12, 0.09, 0.085])
    for side in (1.0, -1.0):
        s = "l" if side > 0 else "r"
        b.chain([f"shoulder_{s}", f"elbow_{s}", f"wrist_{s}", f"paw_front_{s}"],
                [[0.40, 0.58, 0.09 * side], [0.42, 0.36, 0.11 * side], [0.41, 0.12, 0.13 * side],
                 [0.52, 0.05, 0.13 * side]], chest, [0.06, 0.05, 0.042, 0.036], axis=[0, 0, 1])
        b.bone(b.names.index(f"shoulder_{s}"), 0.06)
        b.chain([f"hip_{s}", f"knee_{s}", f"hock_{s}", f"paw_back_{s}"],
                [[-0.45, 0.57, 0.09 * side], [-0.40, 0.36, 0.11 * side], [-0.47, 0.12, 0.13 * side],
                 [-0.36, 0.05, 0.13 * side]], pelvis, [0.065, 0.05, 0.042, 0.036], axis=[0, 0, 1])
        b.bone(b.names.index(f"hip_{s}"), 0.065)
    tail = b.chain(["tail_1", "tail_2", "tail_3", "tail_tip"],
                   [[-0.62, 0.80, 0.0], [-0.84, 0.92, 0.0], [-1.04, 1.03, 0.0], [-1.22, 1.11, 0.0]],
                   pelvis, [0.045, 0.04, 0.033, 0.026], axis=[0, 0.3, 1])
    b.bone(tail[0], 0.05, 0.045)
    return b.build()


def _snake(n_bones: int = 12) -> Creature:
    """A long tapering chain standing along y (so that y is its height), head at the top."""
    b = _CreatureBuilder("snake", blend=0.02)
    length = 3.6
    ys = np.linspace(length, 0.0, n_bones + 1)
    radii = np.linspace(0.075, 0.03, n_bones + 1)
    names = ["head"] + [f"spine_{k}" for k in range(1, n_bones)] + ["tail_tip"]
    points = np.stack([np.zeros_like(ys), ys, np.zeros_like(ys)], axis=1)
    chain = []
    parent = None
    for k, (name, point) in enumerate(zip(names, points)):
        axis = [1.0, 0.0, 0.0] if k % 2 else [0.0, 0.0, 1.0]
        index = b.joint(name, point, parent, axis=_unit(np.add(axis, [0.35, 0, 0.35])))
        if k > 0:
            b.bone(index, radii[k - 1], radii[k])
        chain.append(index)
        parent = index
    b.ellipsoid(chain[0], [0.0, length + 0.02, 0.03], [0.1, 0.15, 0.12])
    return b.build()


def _ring() -> Creature:
    """Genus 1: a rigid ring (a torus in the xy-plane) with three articulated two-joint arms."""
    b = _CreatureBuilder("ring", blend=0.02)
    centre = b.joint("centre", [0.0, 0.0, 0.0])
    major, minor = 0.55, 0.1
    b.torus(centre, [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], major, minor)
    for k, angle in enumerate(np.radians([90.0, 210.0, 330.0])):
        radial = np.array([np.cos(angle), np.sin(angle), 0.0])
        offsets = major + np.array([0.0, 0.27, 0.52, 0.74])
        names = [f"arm{k}_base", f"arm{k}_joint1", f"arm{k}_joint2", f"arm{k}_tip"]
        b.chain(names, offsets[:, None] * radial, centre, [0.072, 0.066, 0.06, 0.054],
                axis=_unit(np.cross(radial, [0.0, 0.0, 1.0]) + [0.0, 0.0, 0.4]), rigid_first=True)
    return b.build()


_BUILDERS = {"hand": _hand, "humanoid": _humanoid, "quadruped": _quadruped, "snake": _snake,
             "ring": _ring}
_GENUS = {"hand": 0, "humanoid": 0, "quadruped": 0, "snake": 0, "ring": 1}


def build_creature(shape: str) -> Creature:
    """The rest-pose :class:`Creature` named ``shape`` (one of :data:`SHAPES`)."""
    if shape not in _BUILDERS:
        raise InputError(f"unknown synthetic shape {shape!r} (choose from {', '.join(SHAPES)})")
    return _BUILDERS[shape]()


# ------------------------------------------------------------------------------------ polygonisation

def body_field(creature: Creature, points: np.ndarray, spacing: float) -> np.ndarray:
    """Smooth-union signed distance of the body at points (..., 3).

    Each primitive is evaluated only inside its bounding box grown by a few grid cells (``points`` must
    be a regular (nx, ny, nz, 3) grid of spacing ``spacing`` for that); elsewhere the field is clamped
    at that margin, which leaves the zero level set unchanged.
    """
    margin = max(3.0 * spacing, 2.0 * creature.blend)
    origin = points[0, 0, 0]
    shape = np.array(points.shape[:3])
    values = np.full(points.shape[:3], margin, dtype=np.float64)
    k = creature.blend
    for prim in creature.primitives:
        lo, hi = prim.bounds()
        start = np.clip(np.floor((lo - margin - origin) / spacing).astype(int), 0, shape)
        stop = np.clip(np.ceil((hi + margin - origin) / spacing).astype(int) + 1, 0, shape)
        block = (slice(start[0], stop[0]), slice(start[1], stop[1]), slice(start[2], stop[2]))
        a = values[block]
        d = np.minimum(prim.sdf(points[block]), margin)
        # polynomial smooth minimum of radius k (Quilez)
        h = np.maximum(k - np.abs(a - d), 0.0) / k
        values[block] = np.minimum(a, d) - h * h * k * 0.25
    return values


def polygonize(creature: Creature, spacing: float, smoothing_iterations: int = 8
               ) -> tuple[np.ndarray, np.ndarray]:
    """Closed triangle mesh of the creature's body by marching cubes at grid ``spacing``.

    Grid values are pushed away from zero by a tenth of a cell so that no vertex lands on a grid
    corner (which would make zero-length edges); the largest connected piece is kept and
    Taubin-smoothed (volume-preserving) to even out the marching-cubes triangles.

    Returns
    -------
    vertices : (n, 3) float64
    faces : (m, 3) int64, outward-oriented
    """
    lo = np.min([prim.bounds()[0] for prim in creature.primitives], axis=0) - 3 * spacing
    hi = np.max([prim.bounds()[1] for prim in creature.primitives], axis=0) + 3 * spacing
    counts = np.ceil((hi - lo) / spacing).astype(int) + 1
    axes = [lo[i] + spacing * np.arange(counts[i]) for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    values = body_field(creature, grid, spacing)
    nudge = 0.1 * spacing
    near = np.abs(values) < nudge
    values[near] = np.where(values[near] < 0, -nudge, nudge)
    verts, faces, _, _ = marching_cubes(values.astype(np.float32), level=0.0,
                                        spacing=(spacing,) * 3, allow_degenerate=False)
    verts = verts.astype(np.float64) + lo
    faces = faces.astype(np.int64)
    verts, faces = largest_component(verts, faces)
    # skimage orients triangles towards increasing values (outwards for an SDF): flip to be sure
    if _signed_volume(verts, faces) < 0:
        faces = faces[:, ::-1].copy()
    if smoothing_iterations:
        verts = taubin_smooth(verts, faces, smoothing_iterations)
    return verts, faces


def _signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def taubin_smooth(vertices: np.ndarray, faces: np.ndarray, iterations: int = 8,
                  lamb: float = 0.5, mu: float = -0.53) -> np.ndarray:
    """Taubin lambda|mu smoothing with the uniform Laplacian; returns new (n, 3) positions."""
    n = len(vertices)
    rows = faces[:, [0, 1, 2, 1, 2, 0]].ravel()
    cols = faces[:, [1, 2, 0, 0, 1, 2]].ravel()
    adjacency = sparse.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n)).tocsr()
    adjacency.data[:] = 1.0  # each undirected edge appears twice; count it once
    degree = np.asarray(adjacency.sum(axis=1)).ravel()
    average = sparse.diags(1.0 / degree) @ adjacency
    v = vertices.copy()
    for _ in range(iterations):
        v = v + lamb * (average @ v - v)
        v = v + mu * (average @ v - v)
    return v


def euler_genus(vertices_count: int, faces: np.ndarray) -> float:
    """Genus ``(2 - V + E - F) / 2`` of a closed connected triangle mesh with ``vertices_count`` vertices."""
    edges = np.unique(np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0)
    return (2 - (vertices_count - len(edges) + len(faces))) / 2


def mesh_creature(creature: Creature, faces: int = 10000) -> tuple[np.ndarray, np.ndarray]:
    """Rest-pose mesh of ``creature`` with about ``faces`` triangles (within a few percent).

    The grid spacing comes from the surface area of a coarse first pass; a second estimate corrects
    it when the count is off by more than 4%.
    """
    if faces < 500:
        raise InputError(f"faces={faces}: at least 500 faces are needed")
    coarse_spacing = creature.height / 60.0
    verts, tris = polygonize(creature, coarse_spacing, smoothing_iterations=0)
    area = float(face_areas(verts, tris).sum())
    spacing = np.sqrt(_FACES_PER_AREA_AT_UNIT_SPACING * area / faces)
    return fit_face_count(lambda h: polygonize(creature, h), spacing, faces, rounds=3)


# ----------------------------------------------------------------------------------------- skinning

def segment_distances(creature: Creature, points: np.ndarray) -> np.ndarray:
    """(n, J) normalised distance ``1 + skin_distance`` from each point to each segment's primitives.

    ``inf`` for joints that own no primitive. On the body surface the values are >= about 1 and equal
    1 on the segment's own skin.
    """
    distances = np.full((len(points), creature.n_joints), np.inf)
    for prim in creature.primitives:
        q = 1.0 + prim.skin_distance(points)
        distances[:, prim.segment] = np.minimum(distances[:, prim.segment], q)
    return distances


def skin_weights(creature: Creature, vertices: np.ndarray, falloff: float = _SKIN_FALLOFF,
                 max_influences: int = _MAX_INFLUENCES) -> tuple[np.ndarray, np.ndarray]:
    """Skin weights of rest-pose vertices: at most ``max_influences`` segments per vertex.

    A vertex is influenced by its nearest segment and that segment's neighbours in the skeleton (its
    parent's segment and its children's), with weights proportional to ``exp(-falloff q)``
    (``q`` from :func:`segment_distances`): a logistic blend over about one limb radius across a
    joint, steepest at the joint. Weights below 1e-3 are dropped, so that most vertices
    follow a single segment exactly.

    Returns
    -------
    indices : (n, max_influences) int64 segment (joint) indices
    weights : (n, max_influences) float64, rows sum to 1 (zeros pad the unused influences)
    """
    q = segment_distances(creature, vertices)
    J = creature.n_joints
    neighbours = np.eye(J, dtype=bool)
    child = np.flatnonzero(creature.joint_parents >= 0)
    neighbours[child, creature.joint_parents[child]] = True
    neighbours[creature.joint_parents[child], child] = True
    nearest = np.argmin(q, axis=1)
    raw = np.exp(-falloff * (np.where(neighbours[nearest], q, np.inf) - q.min(axis=1, keepdims=True)))
    return largest_influences(raw, max_influences, _MIN_SKIN_WEIGHT)


# ---------------------------------------------------------------------------------------- animation

def _rigid(rotation: np.ndarray, pivot: np.ndarray) -> np.ndarray:
    """(..., 4, 4) transforms rotating by ``rotation`` (..., 3, 3) about ``pivot`` (3,)."""
    transform = np.zeros(rotation.shape[:-2] + (4, 4))
    transform[..., :3, :3] = rotation
    transform[..., :3, 3] = pivot - rotation @ pivot
    transform[..., 3, 3] = 1.0
    return transform


def pose_transforms(creature: Creature, frames: int, amplitude: float, rng: np.random.Generator,
                    global_rotation: float = 40.0, global_translation: float = 0.4,
                    tilt: float = 0.2) -> np.ndarray:
    """World transform of every joint's segment in every frame.

    Each animated joint rotates about its rest position by ``amplitude * sin(2 pi (c t) + phase)``
    degrees (t in [0, 1] over the frames, c in [0.75, 1.5] cycles, random phase) about its hinge axis
    tilted by a random perpendicular component (``tilt`` times the axis: a fifth by default, so motions
    are not planar; 0: hinges). The whole body then turns by ``global_rotation * t`` degrees about a
    random axis through its rest centre and translates by ``global_translation * height * t`` in a
    random direction; frame 0 is therefore unmoved globally.

    Returns
    -------
    transforms : (T, J, 4, 4) float64
    """
    J = creature.n_joints
    t = np.linspace(0.0, 1.0, frames) if frames > 1 else np.zeros(1)
    cycles = rng.uniform(0.75, 1.5, J)
    phases = rng.uniform(0.0, 2 * np.pi, J)
    wobble = rng.normal(size=(J, 3))
    axes = creature.hinge_axes
    wobble -= np.einsum("jk,jk->j", wobble, axes)[:, None] * axes
    wobble /= np.maximum(np.linalg.norm(wobble, axis=1, keepdims=True), 1e-12)
    axes = axes + tilt * wobble
    axes /= np.maximum(np.linalg.norm(axes, axis=1, keepdims=True), 1e-12)
    angles = np.radians(amplitude) * np.sin(2 * np.pi * cycles * t[:, None] + phases)  # (T, J)
    angles = np.where(creature.animated, angles, 0.0)
    local = _rigid(_rotation_matrix(axes[None], angles), np.zeros(3))  # about the origin, fixed below
    rest = creature.rest_joints
    local[..., :3, 3] = rest - np.einsum("tjab,jb->tja", local[..., :3, :3], rest)

    lo = np.min([prim.bounds()[0] for prim in creature.primitives], axis=0)
    hi = np.max([prim.bounds()[1] for prim in creature.primitives], axis=0)
    centre = 0.5 * (lo + hi)
    global_axis = _unit(rng.normal(size=3))
    direction = _unit(rng.normal(size=3))
    body = _rigid(_rotation_matrix(global_axis, np.radians(global_rotation) * t), centre)
    body[:, :3, 3] += (global_translation * creature.height * t)[:, None] * direction

    world = np.empty((frames, J, 4, 4))
    for j in _topological_order(creature.joint_parents):
        parent = creature.joint_parents[j]
        world[:, j] = (body if parent < 0 else world[:, parent]) @ local[:, j]
    return world


# -------------------------------------------------------------------------------------- public API

def load_truth(path) -> GroundTruth:
    """Read the ground truth of an ``.npz``: ``joints`` (T, J, 3), ``joint_parents`` (J,) and, when
    present, ``articulated`` (J,) and ``joint_names`` (J,). Raises InputError naming what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        with np.load(path, allow_pickle=False) as data:
            files = data.files
            missing = [k for k in ("joints", "joint_parents") if k not in files]
            if missing:
                raise FormatError(f"{path}: no ground truth: missing array(s) {', '.join(missing)} "
                                  f"(found {', '.join(files) or 'none'})")
            joints = np.asarray(data["joints"], dtype=np.float64)
            parents = np.asarray(data["joint_parents"]).astype(np.int64)
            articulated = np.asarray(data["articulated"], bool) if "articulated" in files else None
            names = [str(x) for x in data["joint_names"]] if "joint_names" in files else None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise FormatError(f"{path}: not a readable .npz archive ({exc})") from None
    if joints.ndim == 2:
        joints = joints[None]
    if joints.ndim != 3 or joints.shape[2] != 3:
        raise InputError(f"{path}: joints must have shape (T, J, 3), got {joints.shape}")
    J = joints.shape[1]
    if parents.shape != (J,):
        raise InputError(f"{path}: joint_parents must have shape ({J},), got {parents.shape}")
    if np.any((parents < -1) | (parents >= J)):
        bad = int(np.flatnonzero((parents < -1) | (parents >= J))[0])
        raise InputError(f"{path}: joint {bad} has parent {parents[bad]}, out of range for {J} joints")
    if articulated is not None and articulated.shape != (J,):
        raise InputError(f"{path}: articulated must have shape ({J},), got {articulated.shape}")
    if not np.isfinite(joints).all():
        raise InputError(f"{path}: joints hold NaN or infinite coordinates")
    return GroundTruth(joints, parents, articulated, names, source=str(path))


def animate(creature: Creature, rest_vertices: np.ndarray, indices: np.ndarray, weights: np.ndarray,
            transforms: np.ndarray, noise: float, rng: np.random.Generator, amplitude: float):
    """The frames of a creature's mesh and their ground truth.

    Parameters
    ----------
    creature : Creature
    rest_vertices : (n, 3) float; indices, weights : (n, k) its influences (:func:`skin_weights`)
    transforms : (T, J, 4, 4) (:func:`pose_transforms`)
    noise : float, Gaussian noise on every vertex, as a fraction of the frame-0 bounding-box diagonal
    rng : numpy Generator, draws the noise
    amplitude : float, the joints' rotation (0: no joint is an articulation)

    Returns
    -------
    vertices : (T, n, 3) float64, joints : (T, J, 3) float64, articulated : (J,) bool
    """
    vertices = skin(rest_vertices, indices, weights, transforms)
    if noise > 0:
        diagonal = np.linalg.norm(vertices[0].max(0) - vertices[0].min(0))
        vertices = vertices + rng.normal(scale=noise * diagonal, size=vertices.shape)
    parents = creature.joint_parents
    # a joint rotates about its rest position, so its parent's transform carries it
    carrier = np.where(parents >= 0, parents, np.arange(len(parents)))
    rest_h = np.append(creature.rest_joints, np.ones((len(parents), 1)), axis=1)
    joints = np.einsum("tjab,jb->tja", transforms[:, carrier, :3, :], rest_h)
    articulated = creature.animated & (amplitude != 0) & (len(transforms) > 1)
    return vertices, joints, articulated


def generate(shape: str = "hand", faces: int = 10000, frames: int = 30, amplitude: float = 30.0,
             noise: float = 0.0, seed: int = 0, global_rotation: float = 40.0,
             global_translation: float = 0.4) -> SynthAnimation:
    """A skeleton-driven animation of a synthetic creature, with its ground truth.

    Parameters
    ----------
    shape : {"hand", "humanoid", "quadruped", "snake", "ring"}
        "ring" has genus 1; the others genus 0.
    faces : int
        Target triangle count (met within about 4%); 5000 to 50000 is the useful range.
    frames : int
        Number of frames T.
    amplitude : float
        Peak joint rotation in degrees (0: only the global rigid motion).
    noise : float
        Standard deviation of the Gaussian noise added to every vertex in every frame, as a fraction of
        the frame-0 bounding-box diagonal.
    seed : int
        Seed of the motion (phases, frequencies, axes) and of the noise; the mesh does not depend on it.
    global_rotation : float
        Rotation of the whole body over the animation, in degrees.
    global_translation : float
        Translation of the whole body over the animation, as a fraction of its height.

    Returns
    -------
    SynthAnimation
    """
    if frames < 1:
        raise InputError(f"frames={frames}: at least one frame is needed")
    if noise < 0:
        raise InputError(f"noise={noise}: the noise level must be >= 0")
    creature = build_creature(shape)
    rest_vertices, tris = mesh_creature(creature, faces)
    indices, weights = skin_weights(creature, rest_vertices)
    rng = np.random.default_rng(seed)
    transforms = pose_transforms(creature, frames, amplitude, rng, global_rotation, global_translation)
    vertices, joints, articulated = animate(creature, rest_vertices, indices, weights, transforms, noise,
                                            rng, amplitude)
    parents = creature.joint_parents
    params = {"shape": shape, "faces": faces, "frames": frames, "amplitude": amplitude,
              "noise": noise, "seed": seed, "global_rotation": global_rotation,
              "global_translation": global_translation}
    return SynthAnimation(vertices, tris, joints, parents.copy(), articulated, list(creature.joint_names),
                          shape, rest_vertices, indices, weights, transforms, _GENUS[shape], params)
