"""Test characters made of many separate pieces, with a known ground truth (issue 17).

Three families, each a list of rigid *pieces* (closed meshes of a capsule, an ellipsoid or a box), every
one attached to the rigid segment of one joint of a skeleton and moved by that joint's transform (no
skinning: every piece is rigid):

- :func:`mannequin`: the humanoid or quadruped of :mod:`kinskel.synth` rebuilt as a mannequin of an
  online character library: every bone a capsule of its own, the capsules shortened at every
  articulation, where a *ball-joint* sphere (a piece of its own, on the parent's segment) fills the gap;
  bone lengths and thicknesses vary with the seed;
- :func:`creature_with_parts`: a skinned creature of :mod:`kinskel.synth` (one surface that bends) with
  separate eyes and teeth that move with its head (the eyes may also turn in their sockets);
- :func:`robot_arm`: a base, three links and a two-finger gripper joined by hinges (pure rotations about
  fixed axes, in housings that are pieces of their own); link lengths vary with the seed;
- :func:`cut_creature`: a skinned creature of :mod:`kinskel.synth` cut into pieces that all bend (a
  torso and separate arms, a separate head): each cut along an articulation, or across the middle of a
  rigid bone (a cut that is no articulation).

The ground truth is that of :class:`kinskel.synth.SynthAnimation` (joint positions in every frame,
parents, articulations), so :func:`kinskel.evaluate.evaluate` and ``bench/accuracy.py`` score them as
they score the single-surface creatures. ``skin_indices`` holds every vertex's segment (weight 1).

Examples
--------
>>> from kinskel import synth_pieces
>>> arm = synth_pieces.robot_arm(faces=3000, frames=8, seed=1)
>>> int(arm.articulated.sum()), arm.params["pieces"]
(5, 12)
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import trimesh

from . import synth
from ._synthcore import SynthAnimation, _topological_order
from .errors import InputError
from .geometry import linear_blend_skinning as skin

__all__ = ["PIECE_FAMILIES", "generate_pieces", "mannequin", "creature_with_parts", "robot_arm",
           "cut_creature", "mesh_pieces", "CUTS"]

PIECE_FAMILIES = ("mannequin-humanoid", "mannequin-quadruped", "mannequin-hand", "parts-humanoid",
                  "parts-quadruped", "eyes-quadruped", "robot", "cut-humanoid", "cut-quadruped",
                  "split-humanoid")
"""The families of :func:`generate_pieces`; ``eyes-*``: ``parts-*`` whose eyes turn in their sockets;
``cut-*``, ``split-*``: :func:`cut_creature` cut at articulations, across rigid bones."""

CUTS = {"cut-humanoid": ("humanoid", (("shoulder_l", 0.0), ("shoulder_r", 0.0))),
        "cut-quadruped": ("quadruped", (("head", 0.0),)),
        "split-humanoid": ("humanoid", (("shoulder_l", 0.5), ("shoulder_r", 0.5)))}
"""Per family of :func:`cut_creature`: the creature and its cuts, (joint, fraction of its bone): each arm
of the humanoid separate from the torso at the shoulder, or across the middle of the upper arm; the
quadruped's head separate from its neck."""

_MANNEQUINS = ("humanoid", "quadruped", "hand", "snake")
"""The creatures of :mod:`kinskel.synth` that :func:`mannequin` rebuilds (the ring's torus is no piece
kind here)."""

_BALL = 1.3
"""A ball joint's radius over the thickest bone at it: a mannequin's balls stand out of its limbs."""


# ------------------------------------------------------------------------------------------- meshes

def _piece_area(prim: synth.Primitive) -> float:
    p = prim.params
    if prim.kind == "capsule":
        r = 0.5 * (p["radius_a"] + p["radius_b"])
        return float(2 * np.pi * r * np.linalg.norm(p["b"] - p["a"]) + 4 * np.pi * r * r)
    if prim.kind == "ellipsoid":
        a, b, c = p["radii"]
        return float(4 * np.pi * ((a * b) ** 1.6 + (a * c) ** 1.6 + (b * c) ** 1.6) ** (1 / 1.6) / 3 ** (1 / 1.6))
    e = 2 * p["half_extents"]
    return float(2 * (e[0] * e[1] + e[1] * e[2] + e[0] * e[2]))


def _frame(direction: np.ndarray) -> np.ndarray:
    """(3, 3) rotation taking +z to the unit vector ``direction``."""
    z = direction / np.linalg.norm(direction)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


def _mesh_piece(prim: synth.Primitive, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """A closed mesh (vertices (n, 3), faces (m, 3)) of one primitive with edges about ``spacing``."""
    p = prim.params
    if prim.kind == "capsule":
        axis = p["b"] - p["a"]
        r = 0.5 * (p["radius_a"] + p["radius_b"])
        around = int(np.clip(np.ceil(2 * np.pi * r / spacing), 8, 64))
        mesh = trimesh.creation.capsule(height=float(np.linalg.norm(axis)), radius=r,
                                        count=[around, max(4, around // 2)])
        return mesh.vertices @ _frame(axis).T + 0.5 * (p["a"] + p["b"]), np.asarray(mesh.faces)
    if prim.kind == "ellipsoid":
        level = int(np.clip(np.round(np.log(_piece_area(prim) / (0.43 * spacing ** 2 * 20)) / np.log(4)), 1, 5))
        mesh = trimesh.creation.icosphere(subdivisions=level)
        return (mesh.vertices * p["radii"]) @ p["rotation"].T + p["center"], np.asarray(mesh.faces)
    box = trimesh.creation.box(extents=2 * p["half_extents"])
    vertices, faces = trimesh.remesh.subdivide_to_size(box.vertices, box.faces, max_edge=spacing)
    return vertices @ np.asarray(p["rotation"]).T + p["center"], np.asarray(faces)


def mesh_pieces(primitives: list, faces: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every primitive as a mesh of its own, with about ``faces`` triangles in all.

    Returns
    -------
    vertices : (n, 3) float64, faces : (m, 3) int64
    segment : (n,) int64, the segment (joint) of every vertex
    piece : (n,) int64, the primitive of every vertex
    """
    if faces < 200:
        raise InputError(f"faces={faces}: at least 200 faces are needed")
    area = sum(_piece_area(prim) for prim in primitives)
    spacing = float(np.sqrt(4.0 * area / (np.sqrt(3.0) * faces)))
    vertices, triangles, segment, piece, count = [], [], [], [], 0
    for k, prim in enumerate(primitives):  # a loop over the pieces
        v, f = _mesh_piece(prim, spacing)
        vertices.append(v)
        triangles.append(f + count)
        segment.append(np.full(len(v), prim.segment))
        piece.append(np.full(len(v), k))
        count += len(v)
    return (np.concatenate(vertices), np.concatenate(triangles).astype(np.int64),
            np.concatenate(segment).astype(np.int64), np.concatenate(piece).astype(np.int64))


def _animate(creature: synth.Creature, primitives: list, faces: int, frames: int, amplitude: float,
             noise: float, rng, shape: str, tilt: float = 0.2, global_rotation: float = 40.0,
             global_translation: float = 0.4, params: dict | None = None) -> SynthAnimation:
    """The pieces of ``primitives`` moved rigidly by the joints of ``creature``, with the ground truth."""
    rest, tris, segment, piece = mesh_pieces(primitives, faces)
    transforms = synth.pose_transforms(creature, frames, amplitude, rng, global_rotation,
                                       global_translation, tilt=tilt)
    n = len(rest)
    indices = np.repeat(segment[:, None], 4, axis=1)
    weights = np.zeros((n, 4))
    weights[:, 0] = 1.0
    vertices, joints, articulated = synth.animate(creature, rest, indices, weights, transforms, noise, rng,
                                                  amplitude)
    parents = creature.joint_parents
    info = {"shape": shape, "faces": faces, "frames": frames, "amplitude": amplitude, "noise": noise,
            "pieces": int(piece.max()) + 1, **(params or {})}
    return SynthAnimation(vertices, tris, joints, parents.copy(), articulated, list(creature.joint_names),
                          shape, rest, indices, weights, transforms, 0, info)


def _check(frames: int, noise: float) -> None:
    if frames < 1:
        raise InputError(f"frames={frames}: at least one frame is needed")
    if noise < 0:
        raise InputError(f"noise={noise}: the noise level must be >= 0")


# ---------------------------------------------------------------------------------------- mannequins

def _varied(creature: synth.Creature, rng) -> tuple[synth.Creature, np.ndarray]:
    """The creature with every bone's length scaled by a factor in [0.85, 1.15] and every thickness by
    one factor in [0.85, 1.2] (a box, a palm, and the joints on it that no bone reaches, by its joint's
    length factor); returns it and the (J,) length factors."""
    old, parents = creature.rest_joints, creature.joint_parents
    scale = rng.uniform(0.85, 1.15, creature.n_joints)
    thickness = rng.uniform(0.85, 1.2)
    boned = np.zeros(creature.n_joints, bool)  # joints a bone (a capsule) reaches from their parent
    for prim in creature.primitives:
        if prim.kind == "capsule":
            boned[int(np.argmin(np.linalg.norm(old - prim.params["b"], axis=1)))] = True
    new = old.copy()
    for j in synth._topological_order(parents):  # parents first
        if parents[j] >= 0:
            # a joint that no bone reaches (a knuckle on the palm) keeps its place on its parent's part
            scale[j] = scale[j] if boned[j] else scale[parents[j]]
            new[j] = new[parents[j]] + scale[j] * (old[j] - old[parents[j]])
    primitives = []
    for prim in creature.primitives:  # a loop over the primitives
        p = dict(prim.params)
        if prim.kind == "capsule":
            for end, radius in (("a", "radius_a"), ("b", "radius_b")):
                p[end] = new[int(np.argmin(np.linalg.norm(old - p[end], axis=1)))]
                p[radius] = p[radius] * thickness
        else:
            s = prim.segment
            p["center"] = new[s] + scale[s] * (p["center"] - old[s])
            if prim.kind == "ellipsoid":
                p["radii"] = p["radii"] * thickness
            else:  # a palm grows with the bones that leave it, so that they still start on it
                p["half_extents"] = p["half_extents"] * scale[s]
        primitives.append(synth.Primitive(prim.kind, prim.segment, p))
    varied = synth.Creature(creature.name, list(creature.joint_names), new, parents.copy(),
                            creature.hinge_axes.copy(), creature.animated.copy(), primitives, creature.blend)
    return varied, scale


def _mannequin_pieces(creature: synth.Creature) -> list:
    """Every bone a capsule of its own, pulled back from every articulation by the radius of the ball
    there; a ball (on the segment of the articulation's parent) at every articulation; the other
    primitives as they are."""
    rest, animated = creature.rest_joints, creature.animated
    capsules = [prim for prim in creature.primitives if prim.kind == "capsule"]
    thickest, shortest = np.zeros(creature.n_joints), np.full(creature.n_joints, np.inf)
    ends = []
    for prim in capsules:
        p = prim.params
        a = int(np.argmin(np.linalg.norm(rest - p["a"], axis=1)))
        b = int(np.argmin(np.linalg.norm(rest - p["b"], axis=1)))
        ends.append((a, b))
        length = float(np.linalg.norm(p["b"] - p["a"]))
        thickest[[a, b]] = np.maximum(thickest[[a, b]], [p["radius_a"], p["radius_b"]])
        shortest[[a, b]] = np.minimum(shortest[[a, b]], length)
    ball = np.minimum(_BALL * thickest, 0.3 * shortest)  # every bone keeps 40% of its length
    pieces = []
    for prim, (a, b) in zip(capsules, ends):
        p = dict(prim.params)
        direction = (p["b"] - p["a"]) / np.linalg.norm(p["b"] - p["a"])
        p["a"] = p["a"] + (ball[a] if animated[a] else 0.0) * direction
        p["b"] = p["b"] - (ball[b] if animated[b] else 0.0) * direction
        pieces.append(synth.Primitive("capsule", prim.segment, p))
    pieces += [prim for prim in creature.primitives if prim.kind != "capsule"]
    for j in np.flatnonzero(animated):
        pieces.append(synth.Primitive("ellipsoid", int(creature.joint_parents[j]), {
            "center": rest[j].copy(), "radii": np.full(3, ball[j]), "rotation": np.eye(3)}))
    return pieces


def mannequin(kind: str = "humanoid", faces: int = 6000, frames: int = 12, amplitude: float = 30.0,
              noise: float = 0.0, seed: int = 0, vary: bool = True) -> SynthAnimation:
    """A mannequin of rigid pieces with ball joints (see the module docstring).

    Parameters
    ----------
    kind : {"humanoid", "quadruped", "hand", "snake"}, a creature of :mod:`kinskel.synth`
    faces : int, about this many triangles over all the pieces
    frames, amplitude, noise, seed
        As :func:`kinskel.synth.generate` (the seed also draws the proportions).
    vary : bool, draw the bone lengths and thickness from the seed (else the creature's own)
    """
    if kind not in _MANNEQUINS:
        raise InputError(f"mannequin kind {kind!r}: choose {', '.join(_MANNEQUINS)}")
    _check(frames, noise)
    rng = np.random.default_rng(seed)
    creature = synth.build_creature(kind)
    if vary:
        creature, _ = _varied(creature, rng)
    pieces = _mannequin_pieces(creature)
    return _animate(creature, pieces, faces, frames, amplitude, noise, rng, f"mannequin-{kind}",
                    params={"kind": kind, "seed": seed, "vary": vary})


# ------------------------------------------------------------------------------- eyes, teeth, robots

_HEADS = {"humanoid": ("neck", [0.0, 0.0, 1.0]), "quadruped": ("head", [1.0, 0.0, 0.0])}
"""Per shape: the segment that carries the head ellipsoid, and the direction the face looks."""


def _head_parts(creature: synth.Creature, shape: str, thickness: float) -> list:
    """Two eyes on the head ellipsoid above its front, and three teeth below it."""
    segment_name, front = _HEADS[shape]
    segment = creature.joint_names.index(segment_name)
    head = next(prim for prim in creature.primitives if prim.kind == "ellipsoid" and prim.segment == segment)
    centre, radii = head.params["center"], head.params["radii"]
    front, up = np.asarray(front, float), np.array([0.0, 1.0, 0.0])
    side = np.cross(front, up)
    eye, tooth = 0.22 * radii.min() * thickness, 0.07 * radii.min() * thickness
    parts = []
    for s in (-1.0, 1.0):
        d = 0.8 * front + 0.35 * up + 0.45 * s * side
        parts.append(synth.Primitive("ellipsoid", segment, {
            "center": centre + radii * d / np.linalg.norm(d), "radii": np.full(3, eye), "rotation": np.eye(3)}))
    for s in (-0.25, 0.0, 0.25):
        d = 0.9 * front - 0.4 * up + s * side
        parts.append(synth.Primitive("box", segment, {
            "center": centre + radii * d / np.linalg.norm(d), "half_extents": np.full(3, tooth),
            "rounding": 0.0, "rotation": np.eye(3)}))
    return parts


def creature_with_parts(shape: str = "quadruped", faces: int = 5000, frames: int = 10,
                        amplitude: float = 30.0, noise: float = 0.0, seed: int = 0,
                        eye_turn: float = 0.0) -> SynthAnimation:
    """A skinned creature of :func:`kinskel.synth.generate` (one surface) with separate eyes (spheres)
    and teeth (small boxes) that move with its head. The seed draws the motion and the parts' size
    (0.8-1.2 times their default).

    With ``eye_turn`` (degrees), each eye also turns in its socket about its centre (a random axis, a
    sine of that amplitude): the truth then has two more articulations, ``eye_l`` and ``eye_r`` (each
    with a leaf ``gaze_*`` in front of it); otherwise the truth is the creature's."""
    if shape not in _HEADS:
        raise InputError(f"shape {shape!r}: choose {' or '.join(_HEADS)}")
    _check(frames, noise)
    body = synth.generate(shape, faces=faces, frames=frames, amplitude=amplitude, seed=seed)
    rng = np.random.default_rng([seed, 17])
    creature = synth.build_creature(shape)
    parts = _head_parts(creature, shape, rng.uniform(0.8, 1.2))
    for part in parts:  # centred on the skin (the smooth union is not the ellipsoid): half sunk in it
        nearest = np.argmin(np.linalg.norm(body.rest_vertices - part.params["center"], axis=1))
        part.params["center"] = body.rest_vertices[nearest].copy()
    head = parts[0].segment
    J = len(body.joint_parents)
    eyes = _eye_transforms(body.transforms[:, head], [part.params["center"] for part in parts[:2]],
                           eye_turn, rng)                                    # (T, 2, 4, 4)
    transforms = np.concatenate([body.transforms, eyes], axis=1)
    for k in range(2):  # the eyes move with their own joints
        parts[k] = synth.Primitive(parts[k].kind, J + k, parts[k].params)
    part_rest, part_faces, segment, _ = mesh_pieces(parts, max(200, faces // 20))
    part_indices = np.repeat(segment[:, None], 4, axis=1)
    part_weights = np.eye(4)[np.zeros(len(segment), int)]  # rigid: one influence
    n = body.vertices.shape[1]
    vertices = np.concatenate([body.vertices, skin(part_rest, part_indices, part_weights, transforms)], axis=1)
    if noise > 0:
        diagonal = np.linalg.norm(np.ptp(vertices[0], axis=0))
        vertices = vertices + rng.normal(scale=noise * diagonal, size=vertices.shape)
    indices = np.concatenate([body.skin_indices, part_indices])
    weights = np.concatenate([body.skin_weights, part_weights])
    joints, parents, articulated, names = _eye_truth(body, transforms, parts, eye_turn != 0 and frames > 1)
    params = {**body.params, "shape": f"parts-{shape}", "noise": noise, "pieces": 1 + len(parts),
              "body_vertices": n, "eye_turn": eye_turn}
    return SynthAnimation(vertices, np.concatenate([body.faces, part_faces + n]), joints, parents,
                          articulated, names, f"parts-{shape}", np.concatenate([body.rest_vertices, part_rest]),
                          indices, weights, transforms, 0, params)


def _eye_transforms(head: np.ndarray, centres: list, amplitude: float, rng) -> np.ndarray:
    """(T, E, 4, 4) world transforms of eyes at rest ``centres`` that the head's transforms ``head``
    (T, 4, 4) carry, each turning about its centre by ``amplitude`` degrees (a sine) about its own
    random axis."""
    T = len(head)
    t = np.linspace(0.0, 1.0, T) if T > 1 else np.zeros(1)
    out = []
    for centre in centres:  # a loop over the two eyes
        axis = rng.normal(size=3)
        angle = np.radians(amplitude) * np.sin(2 * np.pi * rng.uniform(0.75, 1.5) * t + rng.uniform(0, 2 * np.pi))
        local = synth._rigid(synth._rotation_matrix(axis / np.linalg.norm(axis), angle), centre)
        out.append(head @ local)
    return np.stack(out, axis=1)


def _eye_truth(body: SynthAnimation, transforms: np.ndarray, parts: list, turning: bool):
    """The creature's truth, and when the eyes turn, an articulation at each eye's centre with a leaf
    one eye radius in front of it: (joints (T, J', 3), parents, articulated, names)."""
    if not turning:
        return body.joints, body.joint_parents.copy(), body.articulated.copy(), list(body.joint_names)
    J = len(body.joint_parents)
    head = parts[2].segment  # the teeth's: the head's
    centres, gazes = [], []
    for k in range(2):  # a loop over the two eyes
        centre, radius = parts[k].params["center"], float(parts[k].params["radii"][0])
        out = (centre - body.joints[0, head]) / np.linalg.norm(centre - body.joints[0, head])
        centres.append(np.einsum("tab,b->ta", transforms[:, head, :3], np.append(centre, 1.0)))
        gazes.append(np.einsum("tab,b->ta", transforms[:, J + k, :3], np.append(centre + radius * out, 1.0)))
    joints = np.concatenate([body.joints, np.stack(centres + gazes, axis=1)], axis=1)
    parents = np.concatenate([body.joint_parents, [head, head, J, J + 1]])
    articulated = np.concatenate([body.articulated, [True, True, False, False]])
    names = list(body.joint_names) + ["eye_l", "eye_r", "gaze_l", "gaze_r"]
    return joints, parents.astype(np.int64), articulated, names


def _robot(rng) -> tuple[synth.Creature, list]:
    """A base, three links and a two-finger gripper on hinges (axes z, z, x, z, z), every hinge in a
    housing (a short capsule along its axis, on the parent's segment) that the child's link reaches
    into; the link lengths are 0.8-1.2 times their defaults."""
    lengths = np.array([0.6, 0.5, 0.25, 0.16]) * rng.uniform(0.8, 1.2, 4)
    names = ["base", "shoulder", "elbow", "wrist", "finger_l", "finger_r", "tip_l", "tip_r"]
    parents = np.array([-1, 0, 1, 2, 3, 3, 4, 5])
    rest = np.zeros((8, 3))
    rest[1] = [0.0, 0.3, 0.0]
    rest[2] = rest[1] + [0.0, lengths[0], 0.0]
    rest[3] = rest[2] + [0.0, lengths[1], 0.0]
    rest[4], rest[5] = rest[3] + [0.07, lengths[2], 0.0], rest[3] + [-0.07, lengths[2], 0.0]
    rest[6], rest[7] = rest[4] + [0.0, lengths[3], 0.0], rest[5] + [0.0, lengths[3], 0.0]
    axes = np.array([[0, 0, 0], [0, 0, 1], [0, 0, 1], [1, 0, 0], [0, 0, 1], [0, 0, 1], [0, 0, 0], [0, 0, 0.]])
    animated = np.array([False, True, True, True, True, True, False, False])
    radius = np.array([0.0, 0.07, 0.06, 0.05, 0.025, 0.025])
    parts = [_box(0, [0.0, 0.12, 0.0], [0.2, 0.12, 0.2])]
    for j in range(1, 6):  # a housing on the parent's segment at every hinge
        a = rest[j] - 0.8 * radius[j] * axes[j]
        parts.append(synth.Primitive("capsule", int(parents[j]), {
            "a": a, "b": rest[j] + 0.8 * radius[j] * axes[j], "radius_a": radius[j], "radius_b": radius[j]}))
    parts.append(_box(0, [0.0, 0.5 * (0.24 + rest[1][1] - radius[1]), 0.0],
                      [0.05, 0.5 * (rest[1][1] - radius[1] - 0.24) + 0.01, 0.05]))
    for j, child, width in ((1, 2, 0.045), (2, 3, 0.04), (4, 6, 0.015), (5, 7, 0.015)):
        # a link from inside its hinge's housing to the next housing
        reach = radius[child] if child < len(radius) else 0.0  # a finger runs to its tip
        start, end = rest[j] + [0.0, 0.5 * radius[j], 0.0], rest[child] - [0.0, reach, 0.0]
        parts.append(_box(j, 0.5 * (start + end), [width, 0.5 * (end[1] - start[1]), 0.6 * width]))
    parts.append(_box(3, rest[3] + [0.0, 0.5 * lengths[2], 0.0], [0.11, 0.5 * lengths[2] - 0.03, 0.035]))
    creature = synth.Creature("robot", names, rest, parents, axes, animated, parts, 0.0)
    return creature, parts


def _box(segment: int, centre, half_extents) -> synth.Primitive:
    return synth.Primitive("box", segment, {"center": np.asarray(centre, float),
                                            "half_extents": np.asarray(half_extents, float), "rounding": 0.0,
                                            "rotation": np.eye(3)})


def robot_arm(faces: int = 4000, frames: int = 12, amplitude: float = 40.0, noise: float = 0.0,
              seed: int = 0, global_rotation: float = 15.0, global_translation: float = 0.1) -> SynthAnimation:
    """A robot arm of rigid pieces on pure hinges (see the module docstring and :func:`_robot`); the
    articulations are the shoulder, elbow, wrist and the two fingers."""
    _check(frames, noise)
    rng = np.random.default_rng(seed)
    creature, parts = _robot(rng)
    return _animate(creature, parts, faces, frames, amplitude, noise, rng, "robot", tilt=0.0,
                    global_rotation=global_rotation, global_translation=global_translation,
                    params={"seed": seed})


# ------------------------------------------------------------------------------------- cut creatures

def _subtree(parents: np.ndarray, joint: int) -> np.ndarray:
    """(J,) bool: ``joint`` and its descendants."""
    inside = np.zeros(len(parents), bool)
    inside[joint] = True
    for j in _topological_order(parents):  # parents first
        inside[j] |= parents[j] >= 0 and inside[parents[j]]
    return inside


def _face_pieces(body: SynthAnimation, rest_joints: np.ndarray, cuts) -> np.ndarray:
    """(m,) the piece of every face of ``body``: 0 for what no cut takes, k + 1 for what cut k
    (joint name, fraction) takes: the faces whose main segment is the joint's subtree, and of those
    on the joint's own segment (the bone to its first child, ``rest_joints`` (J, 3)), the ones beyond
    that fraction of it."""
    parents, rest = body.joint_parents, body.rest_vertices
    # a face's segment: the one with the largest weight summed over its three vertices
    J = len(parents)
    weight = np.zeros((len(rest), J))
    np.add.at(weight, (np.arange(len(rest))[:, None], body.skin_indices), body.skin_weights)
    segment = weight[body.faces].sum(axis=1).argmax(axis=1)
    centre = rest[body.faces].mean(axis=1)
    piece = np.zeros(len(body.faces), np.int64)
    for k, (name, fraction) in enumerate(cuts):  # a loop over the few cuts
        j = body.joint_names.index(name)
        taken = _subtree(parents, j)[segment]
        if fraction > 0:
            child = int(np.flatnonzero(parents == j)[0])
            a, b = rest_joints[j], rest_joints[child]
            along = (centre - a) @ (b - a) / np.dot(b - a, b - a)
            taken &= (segment != j) | (along >= fraction)
        piece[taken] = k + 1
    return piece


def _separate(faces: np.ndarray, piece: np.ndarray, rest: np.ndarray):
    """The faces of every piece on vertices of their own: a vertex on faces of several pieces is copied
    into each, and every copy but the first piece's moves a quarter of the way to the mean of its
    neighbours in its own piece (so that no weld of coinciding vertices joins the pieces back).
    Returns (source (n',) int64: the vertex every new one copies, rest (n', 3), faces (m, 3))."""
    n = len(rest)
    corner_piece = np.repeat(piece, 3)
    key = np.unique(corner_piece * n + faces.ravel())   # (piece, vertex) pairs, by piece then vertex
    source, owner = key % n, key // n
    new_faces = np.searchsorted(key, corner_piece * n + faces.ravel()).reshape(-1, 3)
    first = np.full(n, np.iinfo(np.int64).max)
    np.minimum.at(first, source, owner)
    moved = owner > first[source]
    edges = new_faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    adjacency = sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(len(key),) * 2).tocsr()
    adjacency = ((adjacency + adjacency.T) > 0).astype(np.float64)
    points = rest[source]
    mean = adjacency @ points / np.maximum(adjacency.sum(axis=1).A, 1.0)
    points[moved] += 0.25 * (mean[moved] - points[moved])
    return source, points, new_faces


def cut_creature(shape: str = "humanoid", cuts=CUTS["cut-humanoid"][1], faces: int = 5000, frames: int = 10,
                 amplitude: float = 30.0, noise: float = 0.0, seed: int = 0) -> SynthAnimation:
    """A skinned creature of :func:`kinskel.synth.generate` cut into separate surfaces that all bend.

    Parameters
    ----------
    shape : {"humanoid", "quadruped", ...}, a creature of :mod:`kinskel.synth`
    cuts : sequence of (joint name, fraction): each cut takes the joint's subtree as a piece of its own,
        at the articulation (fraction 0) or across the joint's bone at that fraction of its length (a
        rigid part: the cut is no articulation)
    faces, frames, amplitude, noise, seed
        As :func:`kinskel.synth.generate`; the truth is the uncut creature's.
    """
    _check(frames, noise)
    body = synth.generate(shape, faces=faces, frames=frames, amplitude=amplitude, seed=seed)
    names = body.joint_names
    for name, fraction in cuts:
        if name not in names or not 0.0 <= fraction < 1.0:
            raise InputError(f"cut ({name!r}, {fraction}): a joint of the {shape} and a fraction in [0, 1)")
    piece = _face_pieces(body, synth.build_creature(shape).rest_joints, cuts)
    source, rest, tris = _separate(body.faces, piece, body.rest_vertices)
    indices, weights = body.skin_indices[source], body.skin_weights[source]
    vertices = skin(rest, indices, weights, body.transforms)
    if noise > 0:
        rng = np.random.default_rng([seed, 23])
        diagonal = np.linalg.norm(np.ptp(vertices[0], axis=0))
        vertices = vertices + rng.normal(scale=noise * diagonal, size=vertices.shape)
    params = {**body.params, "shape": f"cut-{shape}", "noise": noise, "pieces": len(np.unique(piece)),
              "cuts": [tuple(c) for c in cuts]}
    return SynthAnimation(vertices, tris, body.joints, body.joint_parents.copy(), body.articulated.copy(),
                          list(names), f"cut-{shape}", rest, indices, weights, body.transforms, 0, params)


def generate_pieces(family: str, **kwargs) -> SynthAnimation:
    """The generated character ``family`` (one of :data:`PIECE_FAMILIES`) with ``kwargs`` passed on."""
    if family.startswith("mannequin-"):
        return mannequin(family.split("-", 1)[1], **kwargs)
    if family.startswith("parts-"):
        return creature_with_parts(family.split("-", 1)[1], **kwargs)
    if family.startswith("eyes-"):
        return creature_with_parts(family.split("-", 1)[1], **{"eye_turn": 25.0, **kwargs})
    if family == "robot":
        return robot_arm(**kwargs)
    if family in CUTS:
        shape, cuts = CUTS[family]
        return cut_creature(shape, cuts, **kwargs)
    raise InputError(f"unknown family {family!r} (choose from {', '.join(PIECE_FAMILIES)})")
