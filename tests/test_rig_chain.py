"""Tests of the kinematic-chain rig and its animator-facing bones: constant offsets, the BVH alone
reproducing the glb, joints oriented along their bones (in the written glb, and in Blender when a bpy
environment is installed), names by place in the tree, and a knee bent about its local axis."""

from __future__ import annotations

import json
import subprocess
import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import kinskel
import kinskel.rig as kr
from kinskel.exchange import bvh, gltf
from kinskel.synth import generate


@pytest.fixture(scope="module")
def creature():
    animal = generate("quadruped", faces=3000, frames=8, seed=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = kinskel.extract(animal.vertices, animal.faces)
    return animal, result


@pytest.fixture(scope="module")
def rig(creature):
    animal, result = creature
    return kr.build_rig(animal.vertices, animal.faces, result)


def diagonal(vertices) -> float:
    return float(np.linalg.norm(vertices[0].max(0) - vertices[0].min(0)))


# ------------------------------------------------------------------------------------------ the chain
def test_every_joint_keeps_a_constant_offset_to_its_parent(rig, creature):
    animal, result = creature
    d = diagonal(animal.vertices)
    local = rig.local_matrices[..., :3, 3]                                  # (T, J, 3) in the parent's frame
    joints = rig.parents >= 0
    assert rig.chain and np.abs(local[:, joints] - local[:1, joints]).max() < 1e-6 * d
    free = kr.build_rig(animal.vertices, animal.faces, result, chain=False)
    free_local = free.local_matrices[..., :3, 3]
    assert not free.chain and np.abs(free_local[:, joints] - free_local[:1, joints]).max() > 1e-4 * d
    assert kr.reconstruction_error(rig, animal.vertices)["rms"] < 0.1


@pytest.mark.parametrize("solver", ["subtrees", "gauss-newton"])
def test_chain_refit_lowers_the_objective_and_keeps_a_true_chain(solver):
    """On a snake made by a true chain (its true pivots and weights), the true motion is a fixed point of
    the fit, and from a perturbed start the fit recovers it: subtree by subtree
    (:func:`kinskel.rig.chain.refit_chain`) or all joints at once (:func:`kinskel.rig.newton.newton_chain`)."""
    from kinskel.rig import chain, newton

    def refit(transforms, moments, anchor, parents, order, pivots, sums, sweeps):
        if solver == "subtrees":
            return chain.refit_chain(transforms, moments, anchor, parents, order, pivots, sums, sweeps=sweeps)
        return newton.newton_chain(transforms, moments, anchor, parents, order, pivots, sums, steps=2 * sweeps)
    from kinskel.rig.motion import skinning_moments, track_rows

    snake = generate("snake", faces=1500, frames=5, seed=3)
    rest, idx, w = snake.rest_vertices, snake.skin_indices, snake.skin_weights
    parents = np.asarray(snake.joint_parents)
    order = np.argsort([_depth(parents, j) for j in range(len(parents))], kind="stable")
    true = snake.transforms
    pivots = np.zeros((len(parents), 3))
    for j in np.flatnonzero(parents >= 0):  # a point of every joint's axis: M_j p = M_parent p
        turn = (true[:, j, :3, :3] - true[:, parents[j], :3, :3]).reshape(-1, 3)
        gap = (true[:, parents[j], :3, 3] - true[:, j, :3, 3]).ravel()
        pivots[j] = np.linalg.lstsq(turn, gap, rcond=None)[0]
    np.testing.assert_allclose(chain.chain_transforms(true, parents, order, pivots), true, atol=1e-9)
    tracks = track_rows(snake.vertices)
    moments = skinning_moments(rest, tracks, idx, w, len(parents))
    K, T = len(parents), snake.n_frames
    none = (np.zeros((K, 4, 4)), np.zeros((K, T, 3, 4)))
    sums = (len(rest), snake.vertices.sum(axis=1), np.einsum("tni,tni->t", snake.vertices, snake.vertices))
    kept, objective = refit(true, moments, none, parents, order, pivots, sums, sweeps=2)
    np.testing.assert_allclose(kept, true, atol=1e-7)
    shaken = true.copy()
    shaken[1:, :, :3, :3] = Rotation.from_rotvec(np.full((K, 3), 0.05)).as_matrix() @ true[1:, :, :3, :3]
    shaken = chain.chain_transforms(shaken, parents, order, pivots)
    before = np.sum((kr.skin(rest, idx, w, shaken) - snake.vertices) ** 2)
    fitted, objective = refit(shaken, moments, none, parents, order, pivots, sums, sweeps=8)
    after = np.sum((kr.skin(rest, idx, w, fitted) - snake.vertices) ** 2)
    assert after < 1e-6 * before and np.isclose(objective.sum(), after, rtol=1e-6, atol=1e-9)


def test_joint_step_moves_rotations_and_pivots_together_and_keeps_a_true_chain():
    """On a snake made by a true chain, from turned bones and pivots moved off their joints: every joint
    step (:func:`kinskel.rig.joint.joint_chain`) lowers the objective and returns a true chain about its
    new pivots, a reduced matrix kept from an earlier step still descends, a few steps recover the
    animation, and a step then rotation steps (as the chain fit does) gain more than rotation steps then a
    pivot fit."""
    from kinskel.rig import chain, joint, newton
    from kinskel.rig.motion import skinning_moments, track_rows

    snake = generate("snake", faces=1500, frames=5, seed=3)
    rest, idx, w, true = snake.rest_vertices, snake.skin_indices, snake.skin_weights, snake.transforms
    parents = np.asarray(snake.joint_parents)
    order = np.argsort([_depth(parents, j) for j in range(len(parents))], kind="stable")
    pivots = np.zeros((len(parents), 3))
    for j in np.flatnonzero(parents >= 0):  # a point of every joint's axis: M_j p = M_parent p
        turn = (true[:, j, :3, :3] - true[:, parents[j], :3, :3]).reshape(-1, 3)
        gap = (true[:, parents[j], :3, 3] - true[:, j, :3, 3]).ravel()
        pivots[j] = np.linalg.lstsq(turn, gap, rcond=None)[0]
    K, T = len(parents), snake.n_frames
    moments = skinning_moments(rest, track_rows(snake.vertices), idx, w, K)
    none = (np.zeros((K, 4, 4)), np.zeros((K, T, 3, 4)))
    sums = (len(rest), snake.vertices.sum(axis=1), np.einsum("tni,tni->t", snake.vertices, snake.vertices))
    moved = pivots + np.where((parents >= 0)[:, None], 0.02 * diagonal(snake.vertices), 0.0)
    shaken = true.copy()
    shaken[1:, :, :3, :3] = Rotation.from_rotvec(np.full((K, 3), 0.05)).as_matrix() @ true[1:, :, :3, :3]
    shaken = chain.chain_transforms(shaken, parents, order, moved)
    before = np.sum((kr.skin(rest, idx, w, shaken) - snake.vertices) ** 2)
    rotated, _ = newton.newton_chain(shaken, moments, none, parents, order, moved, sums, steps=3)
    _, alternated = chain.refit_pivots(rotated, moments, parents, order, moved, len(rest))
    alternation = np.sum((kr.skin(rest, idx, w, alternated) - snake.vertices) ** 2)
    fitted, fitted_pivots, schur = shaken, moved, None
    history = [before]
    for step in range(6):
        fitted, fitted_pivots, objective, schur = joint.joint_chain(
            fitted, moments, none, parents, order, fitted_pivots, sums, ridge=1e-8, schur=schur if step else None)
        history.append(np.sum((kr.skin(rest, idx, w, fitted) - snake.vertices) ** 2))
        np.testing.assert_allclose(chain.chain_transforms(fitted, parents, order, fitted_pivots), fitted, atol=1e-9)
        assert np.isclose(objective.sum(), history[-1], rtol=1e-6, atol=1e-9)
    assert np.all(np.diff(history) <= 0) and history[-1] < 1e-5 * before
    first = joint.joint_chain(shaken, moments, none, parents, order, moved, sums)
    then, _ = newton.newton_chain(first[0], moments, none, parents, order, first[1], sums, steps=3)
    assert np.sum((kr.skin(rest, idx, w, then) - snake.vertices) ** 2) < 0.5 * alternation



def test_a_home_pull_holds_the_joint_steps_pivots():
    """The joint step's pull toward home points (``home`` of :func:`kinskel.rig.joint.joint_chain`): a
    strong pull keeps the pivots where they start, which the step without it moves toward the true joints,
    and the step still returns a true chain that fits no worse than where it started."""
    from kinskel.rig import chain, joint
    from kinskel.rig.motion import skinning_moments, track_rows

    snake = generate("snake", faces=1500, frames=5, seed=3)
    rest, idx, w, true = snake.rest_vertices, snake.skin_indices, snake.skin_weights, snake.transforms
    parents = np.asarray(snake.joint_parents)
    order = np.argsort([_depth(parents, j) for j in range(len(parents))], kind="stable")
    K, T = len(parents), snake.n_frames
    joints = parents >= 0
    moved = np.zeros((K, 3))
    for j in np.flatnonzero(joints):  # the true joints, then moved off them
        turn = (true[:, j, :3, :3] - true[:, parents[j], :3, :3]).reshape(-1, 3)
        gap = (true[:, parents[j], :3, 3] - true[:, j, :3, 3]).ravel()
        moved[j] = np.linalg.lstsq(turn, gap, rcond=None)[0] + 0.02 * diagonal(snake.vertices)
    moments = skinning_moments(rest, track_rows(snake.vertices), idx, w, K)
    none = (np.zeros((K, 4, 4)), np.zeros((K, T, 3, 4)))
    sums = (len(rest), snake.vertices.sum(axis=1), np.einsum("tni,tni->t", snake.vertices, snake.vertices))
    start = chain.chain_transforms(true, parents, order, moved)
    before = np.sum((kr.skin(rest, idx, w, start) - snake.vertices) ** 2)
    free = joint.joint_chain(start, moments, none, parents, order, moved, sums, ridge=1e-8)
    held = joint.joint_chain(start, moments, none, parents, order, moved, sums, ridge=1e-8, home=(moved, 1e2))
    free_move = np.abs(free[1] - moved)[joints].max()
    assert free_move > 1e-3 * diagonal(snake.vertices)
    assert np.abs(held[1] - moved)[joints].max() < 1e-3 * free_move
    np.testing.assert_allclose(chain.chain_transforms(held[0], parents, order, held[1]), held[0], atol=1e-9)
    assert np.sum((kr.skin(rest, idx, w, held[0]) - snake.vertices) ** 2) <= before


def test_pivot_pull_keeps_the_rigs_joints_nearer_the_skeletons_and_offsets_constant(rig, creature):
    """``build_rig(..., pivot_pull=...)``: the pivots stay nearer their skeleton joints than the default
    fit's, every offset is still constant, and the skin still follows the animation."""
    animal, result = creature
    d = diagonal(animal.vertices)
    pulled = kr.build_rig(animal.vertices, animal.faces, result, pivot_pull=1e-3)
    joints_at = np.stack([kr.core._pivot(result.skeleton.nodes[h]) for h in pulled.heads])
    off = lambda r: np.median(np.linalg.norm(r.rest_positions - joints_at, axis=1))  # noqa: E731
    assert off(pulled) < 0.5 * off(rig)
    local = pulled.local_matrices[..., :3, 3]
    joints = pulled.parents >= 0
    assert np.abs(local[:, joints] - local[:1, joints]).max() < 1e-6 * d
    assert kr.reconstruction_error(pulled, animal.vertices)["rms"] < 0.2
    with pytest.raises(ValueError, match="pivot_pull"):
        kr.build_rig(animal.vertices, animal.faces, result, pivot_pull=-1.0)

def _pivot_errors(rig, result, animal) -> np.ndarray:
    """Every matched articulation's error (mean over frames, % of the height): the pivot of the first rig
    bone that starts at its skeleton node, against the true joint."""
    from kinskel.evaluate import evaluate

    scores = evaluate(result.skeleton, animal)
    scores, height = scores.joint_positions or scores.positions, scores.bbox_height
    errors = []
    for joint in scores.joints:
        bones = np.flatnonzero((rig.heads == joint.node) & (rig.parents >= 0)) if joint.node is not None else []
        if len(bones):
            track = rig.joint_positions[:, bones[0]] - animal.joints[:, joint.joint]
            errors.append(100.0 * np.linalg.norm(track, axis=1).mean() / height)
    return np.array(errors)


def test_pivots_held_at_the_fitted_centres_lie_near_the_true_joints(rig, creature):
    """``build_rig(..., pivots="centres")``: every pivot is its skeleton node's fitted joint centre, offsets
    constant, and the rig's joints lie near the generated quadruped's true joints (mean 0.69%, worst 1.36%
    of the height) where the fit's have left them (the default, pivots moved only along the directions
    their motion determines: mean 1.31%, worst 6.1%; moved in every direction, ``pivots="fitted"``, as
    before: 1.53%, 6.2%)."""
    animal, result = creature
    d = diagonal(animal.vertices)
    held = kr.build_rig(animal.vertices, animal.faces, result, pivots="centres")
    joints_at = np.stack([kr.core._pivot(result.skeleton.nodes[h]) for h in held.heads])
    joints = held.parents >= 0
    assert np.abs(held.rest_positions[joints] - joints_at[joints]).max() < 1e-12 * d
    local = held.local_matrices[..., :3, 3]
    assert np.abs(local[:, joints] - local[:1, joints]).max() < 1e-6 * d
    errors, fitted = _pivot_errors(held, result, animal), _pivot_errors(rig, result, animal)
    assert len(errors) >= 10
    assert errors.mean() < 1.0 and errors.max() < 2.5
    everywhere = _pivot_errors(kr.build_rig(animal.vertices, animal.faces, result, pivots="fitted"), result, animal)
    assert everywhere.mean() > fitted.mean() > errors.mean()
    assert kr.reconstruction_error(held, animal.vertices)["rms"] < 0.05
    with pytest.raises(ValueError, match="pivots"):
        kr.build_rig(animal.vertices, animal.faces, result, pivots="joints")


def test_gauss_newton_system_is_the_skinned_vertices_own_and_its_solve_exact():
    """On a branching tree with bones that share vertices across branches, the gradient and Gauss-Newton
    matrix that :mod:`kinskel.rig.newton` sums over subtrees equal those of the skinned vertices
    themselves (central differences of exact turns), and its envelope factor solves the damped system
    as a dense solve does."""
    from kinskel.rig import chain, newton
    from kinskel.rig.motion import skinning_moments, track_rows

    rng = np.random.default_rng(4)
    parents = np.array([-1, 0, 1, 0, 3, 4, 0, 6])
    order = np.array([0, 1, 3, 6, 2, 4, 7, 5])
    K, n, T = len(parents), 300, 2
    rest = rng.normal(size=(n, 3))
    own = rng.integers(0, K, n)
    idx = np.stack([own, np.where(parents[own] >= 0, parents[own], 1)], axis=1)  # a bone and its parent ...
    idx[:2] = [[5, 7], [7, 5]]                                                   # ... and across branches
    w = rng.uniform(0.2, 1.0, size=(n, 2))
    w /= w.sum(axis=1, keepdims=True)
    pivots = rng.normal(size=(K, 3))
    transforms = np.tile(np.eye(4), (T, K, 1, 1))
    transforms[..., :3, :3] = Rotation.from_rotvec(rng.normal(scale=0.4, size=(T * K, 3))).as_matrix().reshape(T, K, 3, 3)
    transforms[:, 0, :3, 3] = rng.normal(size=(T, 3))
    transforms = chain.chain_transforms(transforms, parents, order, pivots)
    frames = kr.skin(rest, idx, w, transforms) + rng.normal(scale=0.1, size=(T, n, 3))
    Q, A = skinning_moments(rest, track_rows(frames), idx, w, K)
    coupled = np.any(Q != 0, axis=(2, 3)) | np.eye(K, dtype=bool)
    nptr, near = chain.ragged_rows(coupled)
    mptr, members = chain.ragged_rows(chain.subtree_matrix(parents))
    perm, first = newton.solve_order(parents, coupled)
    assert first.max() > 0  # an envelope, not a dense factor
    P = 3 * K + 3
    M = np.ascontiguousarray(transforms[1, :, :3, :])
    centres = np.empty((K, 3))
    newton._pivot_positions(M, parents, pivots, centres)
    H, g = np.zeros((P, P)), np.empty(P)
    rptr, reach = chain.ragged_rows(newton.reach_matrix(parents, coupled))
    newton._normal_equations(M, Q, np.ascontiguousarray(A[:, 1]), centres, nptr, near, rptr, reach, parents, order,
                             H, g, np.full((K, K, 16), np.nan), np.empty((K, 12)))

    def skinned(theta):
        moved = M.copy()
        newton._apply_step(moved, theta, order, parents, centres, mptr, members)
        full = np.tile(np.eye(4), (1, K, 1, 1))
        full[0, :, :3, :] = moved
        return kr.skin(rest, idx, w, full)[0].ravel()

    eps = 1e-6
    J = np.stack([(skinned(eps * e) - skinned(-eps * e)) / (2 * eps) for e in np.eye(P)], axis=1)
    residual = skinned(np.zeros(P)) - frames[1].ravel()
    np.testing.assert_allclose(g, 2 * J.T @ residual, rtol=1e-6, atol=1e-6 * np.abs(g).max())
    np.testing.assert_allclose(H, J.T @ J, rtol=1e-6, atol=1e-6 * np.abs(H).max())
    lam, floor = 1e-3, 1e-9
    dense = -0.5 * np.linalg.solve(H + lam * np.diag(np.diag(H)) + floor * np.eye(P), g)
    theta = newton._damped_solve(H, g, lam, floor, perm, first, np.zeros((P, P)))
    np.testing.assert_allclose(theta, dense, rtol=1e-8, atol=1e-10 * np.abs(dense).max())


def _depth(parents, j) -> int:
    return 0 if parents[j] < 0 else 1 + _depth(parents, parents[j])


def read_bvh(text: str) -> dict:
    """A BVH reader: joint names, parents, offsets, channel counts and the motion table."""
    tokens = text.split()
    names, parents, offsets, stack, k = [], [], [], [], 0
    end_site = False
    while tokens[k] != "MOTION":
        word = tokens[k]
        if word in ("ROOT", "JOINT"):
            names.append(tokens[k + 1])
            parents.append(stack[-1] if stack else -1)
            k += 2
        elif word == "End":
            end_site = True
            k += 2
        elif word == "{":
            stack.append(None if end_site else len(names) - 1)
            k += 1
        elif word == "}":
            stack.pop()
            end_site = False
            k += 1
        elif word == "OFFSET":
            if not end_site:
                offsets.append([float(x) for x in tokens[k + 1:k + 4]])
            k += 4
        elif word == "CHANNELS":
            k += 2 + int(tokens[k + 1])
        else:
            k += 1
    frames = int(tokens[k + 2])
    table = np.array(tokens[k + 6:], dtype=float).reshape(frames, -1)
    return {"names": names, "parents": np.array(parents), "offsets": np.array(offsets), "table": table}


def bvh_world(parsed: dict) -> np.ndarray:
    """(T, J, 4, 4) forward kinematics of a parsed BVH (ZXY Euler channels, 6 on the root, 3 elsewhere)."""
    table, parents = parsed["table"], parsed["parents"]
    T, J = len(table), len(parents)
    angles = np.concatenate([table[:, 3:6], table[:, 6:]], axis=1).reshape(T, J, 3)
    local = np.zeros((T, J, 4, 4))
    local[..., :3, :3] = Rotation.from_euler("ZXY", angles.reshape(-1, 3), degrees=True).as_matrix().reshape(T, J, 3, 3)
    local[..., :3, 3] = parsed["offsets"]
    local[:, 0, :3, 3] = table[:, :3]
    local[..., 3, 3] = 1.0
    world = np.empty_like(local)
    for j in range(J):  # parents come first in a BVH file
        world[:, j] = local[:, j] if parents[j] < 0 else world[:, parents[j]] @ local[:, j]
    return world


def test_the_bvh_alone_drives_the_mesh_as_the_glb_does(rig, tmp_path):
    parsed = read_bvh(bvh.export_rig(rig, tmp_path / "rig.bvh").read_text())
    index = [parsed["names"].index(name) for name in rig.joint_names]
    world = bvh_world(parsed)[:, index]                                     # (T, J, 4, 4) in rig order
    skinned = kr.skin(rig.rest_vertices, rig.indices, rig.weights, world @ np.linalg.inv(rig.joint_frames))
    from_glb = gltf.load(gltf.export_rig(rig, tmp_path / "rig.glb")).vertices
    assert np.abs(skinned - from_glb).max() < 1e-3 * diagonal(from_glb)


# ------------------------------------------------------------------------------------------ the bones
def _glb_rest_frames(path) -> tuple[list, np.ndarray, list]:
    """Joint names, world rest matrices (J, 4, 4) and children lists of a written glb's joint nodes."""
    import pygltflib

    doc = pygltflib.GLTF2().load(str(path))
    joints = doc.skins[0].joints
    local = {}
    for j in joints:
        node = doc.nodes[j]
        M = np.eye(4)
        M[:3, :3] = Rotation.from_quat(node.rotation or [0, 0, 0, 1]).as_matrix()
        M[:3, 3] = node.translation or [0, 0, 0]
        local[j] = M
    parent = {c: j for j in joints for c in (doc.nodes[j].children or [])}
    world = {}

    def resolve(j):
        if j not in world:
            world[j] = local[j] if j not in parent else resolve(parent[j]) @ local[j]
        return world[j]

    return ([doc.nodes[j].name for j in joints], np.stack([resolve(j) for j in joints]),
            [[joints.index(c) for c in (doc.nodes[j].children or [])] for j in joints])


def _bone_ends(rig) -> dict:
    """Joint -> the mean rest pivot of its children that start at its bone's end."""
    ends = {}
    for j, children in enumerate(rig.children):
        at_end = [c for c in children if rig.heads[c] == rig.tails[j]]
        if at_end:
            ends[j] = rig.rest_positions[at_end].mean(axis=0)
    return ends


def test_each_joint_of_the_glb_points_along_its_bone_to_its_child(rig, tmp_path):
    names, world, _ = _glb_rest_frames(gltf.export_rig(rig, tmp_path / "rig.glb"))
    assert names == rig.joint_names
    ends = _bone_ends(rig)
    assert len(ends) >= 5
    for j, end in ends.items():  # a loop over joints
        direction = end - world[j, :3, 3]
        cos = world[j, :3, 1] @ direction / np.linalg.norm(direction)
        assert np.degrees(np.arccos(np.clip(cos, -1, 1))) < 5.0, rig.joint_names[j]
    axes = world[:, :3, :3]
    np.testing.assert_allclose(axes @ np.swapaxes(axes, 1, 2), np.broadcast_to(np.eye(3), axes.shape), atol=1e-6)


BLENDER_BONES = '''
import sys, json
import bpy, numpy as np
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_scene.gltf(filepath=sys.argv[1])
armature = [o for o in bpy.data.objects if o.type == "ARMATURE"][0]
bones = {b.name: {"head": [float(x) for x in b.head_local], "y": np.array(b.matrix_local)[:3, 1].tolist()}
         for b in armature.data.bones}
print("KINSKEL", json.dumps(bones))
'''


def test_blender_imports_bones_along_the_limbs(rig, tmp_path):
    from kinskel.exchange.blender import INSTALL_HINT, bpy_python

    python = bpy_python()
    if python is None:
        pytest.skip(f"no Python with bpy: {INSTALL_HINT}")
    path = gltf.export_rig(rig, tmp_path / "rig.glb")
    script = tmp_path / "bones.py"
    script.write_text(BLENDER_BONES)
    run = subprocess.run([python, str(script), str(path)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    bones = json.loads(run.stdout.split("KINSKEL", 1)[1].splitlines()[0])
    to_blender = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]])            # glTF's Y-up to Blender's Z-up
    for j, end in _bone_ends(rig).items():  # a loop over joints
        bone = bones[rig.joint_names[j]]
        direction = to_blender @ end - np.array(bone["head"])
        cos = np.array(bone["y"]) @ direction / np.linalg.norm(direction)
        assert np.degrees(np.arccos(np.clip(cos, -1, 1))) < 5.0, rig.joint_names[j]


def test_names_by_place_in_the_tree_are_unique_stable_and_sided(rig, creature):
    animal, result = creature
    names = rig.joint_names
    assert len(set(names)) == len(names) and names[rig.root] == "root"
    assert all(n == "root" or n.startswith(("spine_", "limb")) for n in names)
    left = {n[:-2] for n in names if n.endswith("_L")}
    right = {n[:-2] for n in names if n.endswith("_R")}
    assert len(left) >= 4 and left == right                               # the legs, in mirror pairs
    again = kr.build_rig(animal.vertices, animal.faces, result)
    assert again.joint_names == names
    for j in np.flatnonzero(rig.parents >= 0):  # a limb bone's predecessor in its limb is its parent
        name = names[j]
        if name.startswith("limb") and not name.split("_")[1].startswith("1"):
            limb, k = name.split("_")[:2]
            assert names[rig.parents[j]].split("_")[:2] == [limb, str(int(k) - 1)]


def test_a_knee_bent_about_its_local_axis_bends_in_the_plane_of_the_animation(rig):
    """The joint that bends most in the animation, and in one plane (a hinge): key it 40° about its
    local X through POSES.json's keyframes; its bone's end moves in the plane the animation moved it in
    (both seen from the parent bone)."""
    best, plane = None, None
    for j in np.flatnonzero(rig.parents >= 0):  # a loop over joints
        parent = rig.parents[j]
        tail = np.append(rig.tail_positions[j], 1.0)
        seen = np.linalg.solve(rig.transforms[:, parent], (rig.transforms[:, j] @ tail)[..., None])[:, :3, 0]
        arms = seen - rig.rest_positions[j]
        turn = np.degrees(np.arccos(np.clip((arms @ arms[0]) / np.linalg.norm(arms, axis=1) / np.linalg.norm(arms[0]), -1, 1)))
        s = np.linalg.svd(arms / np.linalg.norm(arms, axis=1, keepdims=True), compute_uv=False)
        if turn.max() > 15 and s[2] < 0.05 * s[0] and (best is None or turn.max() > best[1]):
            normal = np.linalg.svd(arms)[2][2]
            best, plane = (j, turn.max()), normal
    assert best is not None, "no joint bends like a hinge"
    j = best[0]
    keys = [{"frame": 0, "rotations": {rig.joint_names[j]: [0, 0, 0]}},
            {"frame": 1, "rotations": {rig.joint_names[j]: {"axis_angle": [40, 0, 0]}}}]
    rotations, moves = kr.keyframe_rotations(rig, keys)
    posed = kr.pose_transforms(rig, rotations, moves)
    tail = np.append(rig.tail_positions[j], 1.0)
    seen = np.linalg.solve(posed[:, rig.parents[j]], (posed[:, j] @ tail)[..., None])[:, :3, 0]
    bent = seen[1] - rig.rest_positions[j]
    rest = seen[0] - rig.rest_positions[j]
    assert np.degrees(np.arccos(np.clip(bent @ rest / np.linalg.norm(bent) / np.linalg.norm(rest), -1, 1))) > 30
    normal = np.cross(rest, bent)
    cos = abs(normal @ plane) / np.linalg.norm(normal)
    assert np.degrees(np.arccos(min(cos, 1.0))) < 10.0
    world, _ = kr.keyframe_rotations(rig, keys, axes="world")               # the old convention: world axes
    np.testing.assert_allclose(world[1, j], Rotation.from_rotvec([np.radians(40), 0, 0]).as_matrix(), atol=1e-12)


def test_fitted_influences_keep_the_blend_and_offer_the_bone_that_carries_a_vertex():
    from kinskel.rig.motion import track_rows
    from kinskel.rig.weights import fitted_influences

    rng = np.random.default_rng(7)
    rest = rng.normal(size=(20, 3))
    transforms = np.tile(np.eye(4), (3, 4, 1, 1))                         # (T, K, 4, 4)
    transforms[:, 1, :3, 3] = [[0, 0, 0], [1, 0, 0], [2, 0, 0]]           # bone 1 slides along x
    transforms[:, 2, :3, 3] = [[0, 0, 0], [0, 1, 0], [0, 2, 0]]           # bone 2 along y
    transforms[:, 3, :3, 3] = [[0, 0, 0], [0, 0, 1], [0, 0, 2]]           # bone 3 along z
    frames = rest[None] + transforms[:, 2, :3, 3][:, None]                # every vertex rides bone 2
    kept = (np.tile([0, 1, 2, 3], (20, 1)), np.tile([1.0, 0, 0, 0], (20, 1)))
    candidates = np.ones((20, 4))
    candidates[:10, 3] = 0.0                                               # bone 3 out of reach of half
    indices, prior = fitted_influences(rest, track_rows(frames), transforms, candidates, kept, k=3)
    assert np.all(indices[:, 0] == 0) and np.all(indices[:, 1] == 2)      # the blend's, then the carrier
    assert np.all(indices[:10, 2] == 1) and np.all(prior > 0)
    np.testing.assert_allclose(prior.sum(axis=1), 1.0)


def test_chosen_influences_keep_the_bones_the_weight_fit_blends_not_the_one_that_carries_best_alone():
    from kinskel.rig.motion import track_rows
    from kinskel.rig.weights import chosen_influences, fitted_influences

    rng = np.random.default_rng(8)
    rest = rng.normal(size=(20, 3))
    transforms = np.tile(np.eye(4), (3, 3, 1, 1))                         # (T, K, 4, 4)
    transforms[:, 0, :3, 3] = [[0, 0, 0], [1, 0, 0], [2, 0, 0]]           # bone 0 slides along +x
    transforms[:, 1, :3, 3] = [[0, 0, 0], [-1, 0, 0], [-2, 0, 0]]         # bone 1 along -x
    transforms[:, 2, :3, 3] = [[0, 0, 0], [0, 0.2, 0], [0, 0.4, 0]]       # bone 2 along y, a little
    # the vertices rise a tenth as fast as bone 2: it carries them best alone, but of two bones, half
    # each of bones 0 and 1 (which keeps them still) fits them ten times closer
    frames = rest[None] + 0.1 * transforms[:, 2, :3, 3][:, None]
    kept = (np.tile([0, 1], (20, 1)), np.zeros((20, 2)))
    candidates = np.ones((20, 3))
    alone, _ = fitted_influences(rest, track_rows(frames), transforms, candidates, kept, k=2)
    assert np.all(alone[:, 0] == 2)                                       # the best carrier alone
    indices, prior = chosen_influences(rest, track_rows(frames), transforms, candidates, kept, k=2)
    assert np.all(np.sort(indices, axis=1) == [0, 1])                     # the pair whose blend fits
    np.testing.assert_allclose(prior, 0.5, atol=1e-3)


def _random_bones(rng, n: int, K: int, T: int):
    """(n, 3) random rest points and (T, K, 4, 4) random rigid bone transforms."""
    rest = rng.normal(size=(n, 3))
    transforms = np.tile(np.eye(4), (T, K, 1, 1))
    transforms[..., :3, :3] = Rotation.from_rotvec(rng.normal(scale=0.3, size=(T * K, 3))).as_matrix().reshape(T, K, 3, 3)
    transforms[..., :3, 3] = rng.normal(size=(T, K, 3))
    return rest, transforms


def _noisy_skin(rng, n: int, K: int, T: int):
    """Random bones (:func:`_random_bones`), 4 random influences per vertex of weight 1/4, the skin they
    make with noise (T, n, 3), its tracks and random candidates (n, K)."""
    from kinskel.rig.motion import track_rows

    rest, transforms = _random_bones(rng, n, K, T)
    influences = (np.argsort(rng.random((n, K)), axis=1)[:, :4], np.full((n, 4), 0.25))
    frames = kr.skin(rest, *influences, transforms) + 0.05 * rng.normal(size=(T, n, 3))
    return rest, transforms, influences, frames, track_rows(frames), rng.random((n, K))


def test_rechosen_weights_never_fit_a_vertex_worse_than_its_previous_influences():
    from kinskel.rig.weights import rechosen_weights, refine_weights

    rng = np.random.default_rng(10)
    n, K, T = 400, 24, 5
    # the previous influences nearly explain the vertices; a wide fit over other bones may miss some
    rest, transforms, previous, frames, tracks, candidates = _noisy_skin(rng, n, K, T)
    kept = (rng.integers(0, K, (n, 2)), rng.random((n, 2)))
    refitted = refine_weights(rest, frames, transforms, *previous)

    def residual(indices, weights):
        return np.sum((kr.skin(rest, indices, weights, transforms) - frames) ** 2, axis=(0, 2))

    plain = rechosen_weights(rest, tracks, transforms, candidates, kept)
    guarded = rechosen_weights(rest, tracks, transforms, candidates, kept, previous=previous)
    before, free, after = residual(previous[0], refitted), residual(plain[0], plain[2]), residual(guarded[0], guarded[2])
    assert np.all(after <= np.minimum(before, free) + 1e-9)
    changed = np.any(guarded[0] != plain[0], axis=1)
    assert 0 < changed.sum() < n                                          # both cases occur here
    np.testing.assert_array_equal(guarded[0][changed], previous[0][changed])
    np.testing.assert_allclose(guarded[2][changed], refitted[changed], atol=1e-9)


def test_rechosen_weights_is_the_choice_then_the_weight_fit_and_its_moments():
    from kinskel.rig.motion import skinning_moments, track_rows
    from kinskel.rig.weights import chosen_influences, rechosen_weights, refine_weights

    rng = np.random.default_rng(9)
    n, K, T = 600, 6, 4  # fewer bones than the 8 offered; blocks of 75 vertices: a group of 64 and one of 11
    rest = rng.normal(size=(n, 3))
    transforms = np.tile(np.eye(4), (T, K, 1, 1))
    transforms[..., :3, :3] = Rotation.from_rotvec(rng.normal(scale=0.3, size=(T * K, 3))).as_matrix().reshape(T, K, 3, 3)
    transforms[..., :3, 3] = rng.normal(size=(T, K, 3))
    tracks = track_rows(rng.normal(size=(T, n, 3)) + rest[None])
    candidates = rng.random((n, K)) * (rng.random((n, K)) < 0.7)
    kept = (rng.integers(0, K, (n, 3)), rng.random((n, 3)) * (rng.random((n, 3)) < 0.6))
    indices, prior, weights, (Q, A) = rechosen_weights(rest, tracks, transforms, candidates, kept)
    chosen, chosen_prior = chosen_influences(rest, tracks, transforms, candidates, kept)
    np.testing.assert_array_equal(indices, chosen)
    np.testing.assert_allclose(prior, chosen_prior, atol=1e-12)
    np.testing.assert_allclose(weights, refine_weights(rest, None, transforms, indices, prior, tracks=tracks),
                               atol=1e-9)
    Q0, A0 = skinning_moments(rest, tracks, indices, weights, K)
    np.testing.assert_allclose(Q, Q0, atol=1e-10)
    np.testing.assert_allclose(A, A0, atol=1e-10)


def test_over_relaxed_weights_step_past_the_fit_where_a_vertex_keeps_its_bones():
    from kinskel.rig.motion import skinning_moments, track_rows
    from kinskel.rig.weights import rechosen_weights

    rng = np.random.default_rng(11)
    n, K, T = 300, 10, 5
    rest, transforms = _random_bones(rng, n, K, T)
    previous = (np.argsort(rng.random((n, K)), axis=1)[:, :4], rng.dirichlet(np.ones(4), n))
    frames = kr.skin(rest, *previous, transforms) + 0.05 * rng.normal(size=(T, n, 3))
    tracks = track_rows(frames)
    candidates, kept = rng.random((n, K)), (previous[0], previous[1])
    plain = rechosen_weights(rest, tracks, transforms, candidates, kept, previous=previous)
    over = rechosen_weights(rest, tracks, transforms, candidates, kept, previous=previous, over=0.7)
    np.testing.assert_array_equal(over[0], plain[0])                       # the same choice
    old = np.zeros((n, K))
    np.put_along_axis(old, previous[0], previous[1], axis=1)
    fit = np.zeros((n, K))
    np.put_along_axis(fit, plain[0], plain[2], axis=1)
    stepped = fit + 0.7 * (fit - old)
    moved = np.all((fit > 0) == (old > 0), axis=1) & np.all(np.where(fit > 0, stepped, 1.0) > 0, axis=1)
    assert 0 < moved.sum() < n                                             # both cases occur here
    got = np.zeros((n, K))
    np.put_along_axis(got, over[0], over[2], axis=1)
    np.testing.assert_allclose(got[moved], stepped[moved], atol=1e-12)
    np.testing.assert_allclose(over[2][~moved], plain[2][~moved], atol=0)
    assert np.all(over[2] >= 0) and np.allclose(over[2].sum(axis=1), 1.0)
    Q0, A0 = skinning_moments(rest, tracks, over[0], over[2], K)             # the moments of what it returns
    np.testing.assert_allclose(over[3][0], Q0, atol=1e-10)
    np.testing.assert_allclose(over[3][1], A0, atol=1e-10)


def test_the_offer_is_a_stable_sort_of_the_bones_costs_with_the_kept_ones_first():
    from kinskel.rig.weights import _offer_row

    rng = np.random.default_rng(11)
    p = np.array([0.3, -0.2, 0.5, 1.0])
    for K, m in ((12, 16), (30, 16), (9, 4)):                              # fewer bones than slots, and more
        carried = np.zeros((K, 4))
        carried[:, 3] = rng.integers(0, 4, K)                               # cost -2 carried . p: many ties
        candidates = rng.random(K) * (rng.random(K) < 0.7)
        kept = (rng.integers(0, K, 3), np.array([1.0, 0.0, 0.5]))
        indices, prior = np.zeros(m, np.int64), np.zeros(m)
        _offer_row(p, carried, np.zeros((K, K, 4, 4)), candidates, *kept, np.empty(K), indices, prior)
        cost = np.where(candidates > 0, -2.0 * carried[:, 3], np.inf)
        cost[kept[0][kept[1] > 0]] = -np.inf
        expected = np.argsort(cost, kind="stable")[:m]
        np.testing.assert_array_equal(indices[:len(expected)], expected)
        assert np.all(indices[len(expected):] == 0) and np.all(prior[len(expected):] == 0)
        np.testing.assert_allclose(prior.sum(), 1.0)


def test_the_wide_fit_started_from_the_last_support_reaches_the_same_weights():
    from kinskel.rig.weights import OFFERED, rechosen_weights

    n = 300
    rest, transforms, blend, _, tracks, candidates = _noisy_skin(np.random.default_rng(12), n, 20, 5)
    support = np.full((n, OFFERED * 4), -1, dtype=np.int64)
    cold = rechosen_weights(rest, tracks, transforms, candidates, blend, support=support)
    assert np.all((support >= 0).sum(axis=1) >= 1)                        # the wide fit's bones, recorded
    recorded = support.copy()
    warm = rechosen_weights(rest, tracks, transforms, candidates, blend, support=support)
    np.testing.assert_array_equal(support, recorded)
    np.testing.assert_array_equal(warm[0], cold[0])
    np.testing.assert_allclose(warm[2], cold[2], atol=1e-9)


# ------------------------------------------------------------------- the early rounds on sampled frames
def test_the_frame_sample_keeps_at_least_its_count_and_leaves_out_every_other_frame_or_none():
    from kinskel.rig import core

    F = core.SAMPLE_FRAMES
    assert core._frame_sample(2 * F - 1) is None and core._frame_sample(10) is None
    for T in (2 * F, 3 * F + 5, 175):
        sample = core._frame_sample(T)
        stride = sample[1] - sample[0]
        assert sample[0] == 0 and stride >= 2 and len(sample) >= F and np.all(np.diff(sample) == stride)
        assert sample[-1] + stride >= T


def _random_moves(rng, T: int, K: int) -> np.ndarray:
    """(T, K, 4, 4) random rigid motions: rotations uniform over SO(3), translations normal."""
    moves = np.tile(np.eye(4), (T, K, 1, 1))
    moves[..., :3, :3] = Rotation.random(T * K, random_state=rng).as_matrix().reshape(T, K, 3, 3)
    moves[..., :3, 3] = rng.normal(size=(T, K, 3))
    return moves


def test_frames_left_out_of_the_sample_move_as_the_fit_moved_the_nearest_sampled_frame():
    from kinskel.rig import core

    rng = np.random.default_rng(4)
    T, K = 9, 3
    first = _random_moves(rng, T, K)
    sample = np.array([0, 4, 8])
    turn = _random_moves(rng, 3, K)
    fitted = turn @ first[sample]
    out = core._carried(first, fitted, sample)
    assert np.allclose(out[sample], fitted)
    nearest = [0, 0, 1, 1, 1, 1, 2, 2, 2]                                   # a tie goes to the later one
    assert np.allclose(out, turn[nearest] @ first)


def test_frames_left_out_of_the_sample_blend_the_moves_of_both_neighbours():
    from kinskel.rig import core

    rng = np.random.default_rng(5)
    T, K = 9, 2
    first = _random_moves(rng, T, K)
    sample = np.array([0, 4, 8])
    same = np.tile(np.eye(4), (K, 1, 1))
    same[:, :3, :3] = Rotation.random(K, random_state=rng).as_matrix()
    same[:, :3, 3] = rng.normal(size=(K, 3))
    out = core._carried(first, same @ first[sample], sample, blend=True)  # one move everywhere: carried exactly
    assert np.allclose(out, same @ first)
    turn = np.tile(np.eye(4), (3, K, 1, 1))
    turn[..., :3, 3] = rng.normal(size=(3, K, 3))                            # moves that only shift
    out = core._carried(first, turn @ first[sample], sample, blend=True)
    assert np.allclose(out[sample], turn @ first[sample])
    assert np.allclose(out[..., :3, :3], first[..., :3, :3])
    alpha = np.array([0, 0.25, 0.5, 0.75, 0, 0.25, 0.5, 0.75, 0])[:, None, None]
    before, after = np.array([0, 0, 0, 0, 1, 1, 1, 1, 2]), np.array([0, 1, 1, 1, 1, 2, 2, 2, 2])
    shift = (1 - alpha) * turn[before, :, :3, 3] + alpha * turn[after, :, :3, 3]
    assert np.allclose(out[..., :3, 3], first[..., :3, 3] + shift)
    assert np.allclose(out[..., 3, :], [0, 0, 0, 1])


def test_frames_left_out_of_the_sample_blend_turns_into_a_turn_between_their_neighbours():
    # the sampled frames' fits turn about one axis by 0, 40 and 80 degrees: a frame halfway between two
    # turns halfway (the polar factor of the blend), every carried frame a rotation
    from kinskel.rig import core

    T, sample = 9, np.array([0, 4, 8])
    first = np.tile(np.eye(4), (T, 1, 1, 1))
    first[..., :3, 3] = np.random.default_rng(6).normal(size=(T, 1, 3))
    turns = Rotation.from_rotvec(np.radians([0.0, 40.0, 80.0])[:, None] * [0.0, 0.0, 1.0]).as_matrix()
    fitted = first[sample].copy()
    fitted[:, 0, :3, :3] = turns
    out = core._carried(first, fitted, sample, blend=True)[:, 0, :3, :3]
    assert np.allclose(out @ out.transpose(0, 2, 1), np.eye(3)) and np.allclose(np.linalg.det(out), 1.0)
    angles = np.degrees(Rotation.from_matrix(out).as_rotvec()[:, 2])
    assert np.allclose(angles[[0, 2, 4, 6, 8]], [0.0, 20.0, 40.0, 60.0, 80.0])
    assert np.all(np.diff(angles) > 0)


def test_a_turn_stepped_on_is_the_turn_scaled_about_its_own_axis():
    from kinskel.rig import core

    rng = np.random.default_rng(7)
    R0 = Rotation.random(20, random_state=rng).as_matrix()
    turn = rng.normal(size=(20, 3)) * rng.uniform(0.0, 1.0, size=(20, 1))   # turns of up to about 100 degrees
    turn[0] = 0.0                                                            # and none
    R1 = Rotation.from_rotvec(turn).as_matrix() @ R0
    for beta in (0.0, 0.7, 1.0):
        expected = Rotation.from_rotvec((1.0 + beta) * turn).as_matrix() @ R0
        assert np.allclose(core._turned_on(R0, R1, beta), expected)


def test_a_half_turn_whose_axis_the_skew_part_cannot_tell_is_not_stepped_on():
    # at half a circle the turn's skew part vanishes and its sign is rounding: the axis read from it is
    # noise, and 0.7 of a half turn about it threw the bone to an arbitrary rotation (review17)
    from kinskel.rig import core

    rng = np.random.default_rng(9)
    R0 = Rotation.random(50, random_state=rng).as_matrix()
    axis = rng.normal(size=(50, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    R1 = Rotation.from_rotvec(np.pi * axis).as_matrix() @ R0
    assert np.allclose(core._turned_on(R0, R1, 0.7), R1)
    # a turn just short of it still has its axis, and is stepped on
    turn = (np.pi - 1e-3) * axis
    R1 = Rotation.from_rotvec(turn).as_matrix() @ R0
    expected = Rotation.from_rotvec(1.7 * turn).as_matrix() @ R0
    assert np.allclose(core._turned_on(R0, R1, 0.7), expected, atol=1e-9)


def test_the_chain_motion_stepped_past_its_update_stays_a_chain():
    """:func:`kinskel.rig.core._over_relaxed_motion`: with a step of 0 the update itself; with 1 the
    update's change twice (rotations, pivots, the root's pivot), and every pivot carried by its parent."""
    from kinskel.rig import core
    from kinskel.rig.chain import chain_transforms
    from kinskel.rig.hierarchy import Hierarchy

    rng = np.random.default_rng(8)
    T, parents = 5, np.array([-1, 0, 1, 1])
    hierarchy = Hierarchy(parents, np.arange(4), np.arange(4), np.arange(4), 0)
    pivots = rng.normal(size=(4, 3))
    before = chain_transforms(_random_moves(rng, T, 4), parents, hierarchy.order, pivots)
    moved = pivots + 0.01 * rng.normal(size=(4, 3))
    change = np.tile(np.eye(4), (T, 4, 1, 1))
    change[..., :3, :3] = Rotation.from_rotvec(0.05 * rng.normal(size=(T * 4, 3))).as_matrix().reshape(T, 4, 3, 3)
    change[..., :3, 3] = 0.01 * rng.normal(size=(T, 4, 3))
    after = chain_transforms(change @ before, parents, hierarchy.order, moved)
    same, kept = core._over_relaxed_motion((before, pivots), (after, moved), 0.0, hierarchy)
    assert np.allclose(same, after) and np.allclose(kept, moved)
    out, stepped = core._over_relaxed_motion((before, pivots), (after, moved), 1.0, hierarchy)
    assert np.allclose(stepped, 2 * moved - pivots)
    R0, R1 = before[..., :3, :3], after[..., :3, :3]
    assert np.allclose(out[..., :3, :3], R1 @ np.swapaxes(R0, -1, -2) @ R1)
    carried = lambda M, p: np.einsum("tab,b->ta", M[..., :3, :3], p) + M[..., :3, 3]  # noqa: E731
    assert np.allclose(carried(out[:, 0], stepped[0]),
                       2 * carried(after[:, 0], moved[0]) - carried(before[:, 0], pivots[0]))
    for j in (1, 2, 3):  # every pivot where its parent carries it
        assert np.allclose(carried(out[:, j], stepped[j]), carried(out[:, parents[j]], stepped[j]))


def test_a_round_whose_objective_rose_is_neither_stepped_on_nor_taken_for_converged(monkeypatch):
    """The guard of MOTION_OVER: a chain fit round whose objective rose over the last one's is not stepped
    past its update (the step overshot), nor does the convergence test stop the fit on it; the next round
    steps again (review17: nothing tested the guard)."""
    from kinskel.rig import core

    snake = generate("snake", faces=1500, frames=5, seed=3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = kinskel.extract(snake.vertices, snake.faces)
    rounds, stepped, raised = [0], [], 6
    motion, over, fit_chain = core._chain_motion, core._over_relaxed_motion, core._fit_chain

    def chain_motion(*args):
        transforms, pivots, objective, schur = motion(*args)
        rounds[0] += 1
        return transforms, pivots, objective * (10.0 if rounds[0] == raised + 1 else 1.0), schur

    def over_relaxed(*args):
        stepped.append(rounds[0] - 1)
        return over(*args)

    def short_fit(*args, **options):  # 9 rounds, the convergence test from the first
        return fit_chain(*args, **{**options, "iterations": 9, "min_rounds": 0})
    monkeypatch.setattr(core, "_chain_motion", chain_motion)
    monkeypatch.setattr(core, "_over_relaxed_motion", over_relaxed)
    monkeypatch.setattr(core, "_fit_chain", short_fit)
    # tolerance 0: a round converges when its objective is above the one two rounds back, as the raised one is
    kr.build_rig(snake.vertices, snake.faces, result, tolerance=0.0)
    assert rounds[0] == 9 and stepped == [core.OVER_START, 5, 7]


def test_a_long_capture_fits_a_sparse_sample_then_every_other_frame_then_all(monkeypatch):
    """A generated creature of 72 frames (its sample every 3rd frame): the staged schedule of MID_STRIDE
    (8 rounds on 24 frames, then on 36, the last 2 on all 72), a true chain, and an RMS within a few percent
    of the fit on all frames in every round."""
    from kinskel.rig import core

    animal, result, calls = _counted_snake(monkeypatch, 3 * core.SAMPLE_FRAMES)
    staged = kr.build_rig(animal.vertices, animal.faces, result)
    T = len(animal.vertices)
    first, middle = core.MID_SAMPLED_ROUNDS, T // core.MID_STRIDE
    assert calls[:first] == [core.SAMPLE_FRAMES] * first
    on_middle = calls.count(middle)
    assert 1 <= on_middle <= core.MID_ROUNDS and calls[first:first + on_middle] == [middle] * on_middle
    assert calls[first + on_middle:] == [T] * core.MID_FULL_ROUNDS
    calls.clear()  # a test that passes at once on the second sample moves on to all frames there
    kr.build_rig(animal.vertices, animal.faces, result, tolerance=1.0)
    assert calls == ([core.SAMPLE_FRAMES] * first + [middle] * (core.MIN_ROUNDS + 1 - first) +
                     [T] * core.MID_FULL_ROUNDS)
    calls.clear()  # given rounds: the schedule of SAMPLED_ROUNDS
    kr.build_rig(animal.vertices, animal.faces, result, iterations=core.MIN_ROUNDS)
    assert calls == [core.SAMPLE_FRAMES] * core.SAMPLED_ROUNDS + [T] * (core.MIN_ROUNDS - core.SAMPLED_ROUNDS)
    monkeypatch.setattr(core, "SAMPLED_ROUNDS", 0)
    monkeypatch.setattr(core, "MID_STRIDE", 0)
    _assert_a_chain_as_close(staged, kr.build_rig(animal.vertices, animal.faces, result), animal)


def test_a_chain_fit_whose_early_rounds_sample_the_frames_fits_as_well_as_one_on_all(monkeypatch):
    """A generated creature of 48 frames (the sample: every other one for the first rounds): the same
    true chain, and within a few percent of the RMS of the fit on all frames in every round."""
    from kinskel.rig import core

    animal, result, calls = _counted_snake(monkeypatch, 2 * core.SAMPLE_FRAMES)
    sampled = kr.build_rig(animal.vertices, animal.faces, result)
    T = len(animal.vertices)
    assert calls[:core.SAMPLED_ROUNDS] == [core.SAMPLE_FRAMES] * core.SAMPLED_ROUNDS and set(calls[core.SAMPLED_ROUNDS:]) == {T}
    monkeypatch.setattr(core, "SAMPLED_ROUNDS", 0)
    _assert_a_chain_as_close(sampled, kr.build_rig(animal.vertices, animal.faces, result), animal)


def _counted_snake(monkeypatch, frames: int):
    """A generated snake of ``frames`` frames, its extraction, and a list that records the number of
    frames of every chain-motion update of the rigs built after this call."""
    from kinskel.rig import core

    animal = generate("snake", faces=1200, frames=frames, seed=3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = kinskel.extract(animal.vertices, animal.faces)
    calls = []
    motion = core._chain_motion
    monkeypatch.setattr(core, "_chain_motion", lambda transforms, *rest: calls.append(len(transforms))
                        or motion(transforms, *rest))
    return animal, result, calls


def _assert_a_chain_as_close(rig, plain, animal):
    """``rig`` is a true chain over all of ``animal``'s frames (constant offsets below the root) and its
    RMS within 5% of ``plain``'s (the fit on all frames in every round)."""
    d = diagonal(animal.vertices)
    local = rig.local_matrices[..., :3, 3]
    joints = rig.parents >= 0
    assert rig.n_frames == len(animal.vertices) and np.abs(local[:, joints] - local[:1, joints]).max() < 1e-6 * d
    errors = [kr.reconstruction_error(r, animal.vertices)["rms"] for r in (rig, plain)]
    assert errors[0] < 1.05 * errors[1]
