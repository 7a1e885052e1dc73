"""Tests of kinskel.rig: hierarchy, bone motion, skin weights, reconstruction, re-posing, glb/BVH export.

The glb test runs the Khronos glTF Validator through ``tools/gltf_validate.mjs``; it is skipped (with the
reason) when node or the npm package is missing. CI installs it with ``npm ci --prefix tools`` (or
``npm install --prefix tools``).
"""

from __future__ import annotations

import argparse
import importlib
import json
import shutil
import subprocess
import warnings
from pathlib import Path

import numpy as np
import pytest

import kinskel
import kinskel.rig as kr
from kinskel.rig import bvh, glb
from kinskel.rig.compare import rotation_errors
from kinskel.synth import generate

ROOT = Path(__file__).resolve().parents[1]
VALIDATOR = ROOT / "tools" / "gltf_validate.mjs"


@pytest.fixture(scope="module", params=["quadruped", "ring"])
def rigged(request):
    creature = generate(request.param, faces=3000, frames=8, seed=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = kinskel.extract(creature.vertices, creature.faces)
    return creature, result, kr.build_rig(creature.vertices, creature.faces, result)


def diagonal(vertices) -> float:
    return float(np.linalg.norm(vertices[0].max(0) - vertices[0].min(0)))


# ------------------------------------------------------------------------------------------ pieces
def test_rigid_fit_recovers_a_rigid_motion():
    rng = np.random.default_rng(0)
    rest = rng.normal(size=(50, 3))
    from scipy.spatial.transform import Rotation

    R = Rotation.random(5, random_state=1).as_matrix()
    t = rng.normal(size=(5, 3))
    frames = np.einsum("tab,nb->tna", R, rest) + t[:, None]
    M = kr.rigid_fit(rest, frames, rng.uniform(0.5, 1.0, 50))
    np.testing.assert_allclose(M[:, :3, :3], R, atol=1e-10)
    np.testing.assert_allclose(M[:, :3, 3], t, atol=1e-10)


def test_skinning_is_one_function_for_the_rig_and_the_test_animations():
    """rig.skin and synth.skin are geometry.linear_blend_skinning: the weighted sum of the bones'
    transforms applied to every rest vertex (repeated bones add up)."""
    from kinskel import geometry, synth

    assert kr.skin is geometry.linear_blend_skinning and synth.skin is geometry.linear_blend_skinning
    rng = np.random.default_rng(4)
    rest = rng.normal(size=(30, 3))
    transforms = np.tile(np.eye(4), (3, 5, 1, 1))
    transforms[..., :3, :] += 0.1 * rng.normal(size=(3, 5, 3, 4))
    indices = rng.integers(0, 5, size=(30, 4))
    indices[0] = [2, 2, 1, 0]
    weights = rng.dirichlet(np.ones(4), size=30)
    expected = np.zeros((3, 30, 3))
    for k in range(4):  # the definition, one influence at a time
        bone = transforms[:, indices[:, k]]                             # (T, n, 4, 4)
        moved = np.einsum("tnab,nb->tna", bone[..., :3, :3], rest) + bone[..., :3, 3]
        expected += weights[None, :, k, None] * moved
    np.testing.assert_allclose(kr.skin(rest, indices, weights, transforms), expected, atol=1e-12)


def test_rig_areas_and_normals_come_from_geometry():
    from kinskel import geometry
    from kinskel.rig.core import vertex_areas

    creature = generate("ring", faces=1000, frames=2, seed=0)
    rest, faces = creature.rest_vertices, creature.faces
    areas = geometry.face_areas(rest, faces)
    assert areas.shape == (len(faces),) and np.isclose(vertex_areas(rest, faces).sum(), areas.sum())
    normals = geometry.vertex_normals(rest, faces)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0)
    outward = np.einsum("ij,ij->i", normals, rest - rest.mean(0))  # a ring: away from its hole's axis
    assert glb.vertex_normals is geometry.vertex_normals and np.mean(outward > 0) > 0.5


def test_refined_weights_recover_true_skinning():
    creature = generate("snake", faces=2000, frames=6, seed=3)
    prior = np.where(creature.skin_weights > 0, 0.25, 0.0)
    prior[:, 0] = np.maximum(prior[:, 0], 1e-3)
    rest, transforms = creature.rest_vertices, creature.transforms  # the true rest and bone motion
    w = kr.refine_weights(rest, creature.vertices, transforms, creature.skin_indices, prior, ridge=1e-11)
    skinned = kr.skin(rest, creature.skin_indices, w, transforms)
    assert np.abs(skinned - creature.vertices).max() < 1e-6 * diagonal(creature.vertices)


def test_simplex_least_squares_matches_every_subset():
    from kinskel.rig.weights import _simplex_least_squares

    rng = np.random.default_rng(5)
    r, k = 500, 4
    X = rng.normal(size=(r, k, 6))
    G = X @ np.swapaxes(X, 1, 2) + 1e-3 * np.eye(k)
    h = rng.normal(size=(r, k)) * 2.0
    allowed = rng.random((r, k)) < 0.8
    allowed[:, 0] = True
    best, brute = np.full(r, np.inf), np.zeros((r, k))
    for code in range(1, 2 ** k):  # every subset: its optimum on the plane sum w = 1 (a KKT system)
        mask = (code >> np.arange(k)) & 1 == 1
        s = int(mask.sum())
        rows = np.flatnonzero(np.all(allowed[:, mask], axis=1))
        kkt = np.zeros((len(rows), s + 1, s + 1))
        kkt[:, :s, :s] = G[rows][:, mask][:, :, mask]
        kkt[:, :s, s] = kkt[:, s, :s] = 1.0
        rhs = np.concatenate([h[rows][:, mask], np.ones((len(rows), 1))], axis=1)
        w = np.zeros((len(rows), k))
        w[:, mask] = np.linalg.solve(kkt, rhs[..., None])[:, :s, 0]
        f = np.einsum("mc,mcd,md->m", w, G[rows], w) - 2 * np.einsum("mc,mc->m", h[rows], w)
        better = np.all(w >= -1e-9, axis=1) & (f < best[rows])
        best[rows[better]], brute[rows[better]] = f[better], w[better]
    np.testing.assert_allclose(_simplex_least_squares(G, h, allowed), brute, atol=1e-7)


def test_refit_transforms_keeps_the_true_motion_and_improves_a_perturbed_one():
    from scipy.spatial.transform import Rotation

    from kinskel.rig.motion import refit_transforms

    creature = generate("snake", faces=2000, frames=6, seed=3)
    rest, idx, w = creature.rest_vertices, creature.skin_indices, creature.skin_weights
    true = creature.transforms
    kept = refit_transforms(rest, creature.vertices, true, idx, w)
    np.testing.assert_allclose(kept, true, atol=1e-8)
    shaken = true.copy()
    turn = Rotation.from_rotvec(np.full((shaken.shape[1], 3), 0.02)).as_matrix()
    shaken[1:, :, :3, :3] = turn @ true[1:, :, :3, :3]

    def error(transforms):
        return np.abs(kr.skin(rest, idx, w, transforms) - creature.vertices).max()

    assert error(refit_transforms(rest, creature.vertices, shaken, idx, w, sweeps=3)) < 0.2 * error(shaken)


def test_hierarchy_root_is_the_largest_segment_and_parents_form_a_tree():
    edges = np.array([[0, 1], [1, 2], [2, 3], [1, 4], [4, 5], [5, 2]])  # a loop 1-2-5-4
    h = kr.bone_hierarchy(edges, np.array([5, 50, 7, 3, 4, 6]))
    assert h.root == 1 and h.parents[1] == -1
    assert np.sum(h.parents < 0) == 1
    assert len(h.loop_closures) == 1
    for j in range(len(edges)):  # every bone reaches the root, and shares its head with its parent
        seen, k = set(), j
        while h.parents[k] >= 0:
            assert k not in seen
            seen.add(k)
            assert h.heads[k] in edges[h.parents[k]]
            k = h.parents[k]
        assert k == h.root


def test_root_is_the_most_central_node_of_the_largest_rigid_body():
    # a torso in three edges joined at topological nodes 1, 2 (areas 4 + 4 + 4), a neck+head edge of
    # area 10 beyond motion node 4, legs beyond motion nodes 5, 6; nodes 0..3 on a line
    edges = np.array([[0, 1], [1, 2], [2, 3], [3, 4], [4, 7], [1, 5], [5, 8], [2, 6], [6, 9]])
    areas = np.array([4, 4, 4, 1, 10, 1, 2, 1, 2], dtype=float)
    motion = np.zeros(10, bool)
    motion[[4, 5, 6]] = True
    positions = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0], [3.5, 0, 0], [1, -1, 0], [2, -1, 0],
                          [4.5, 0, 0], [1, -2, 0], [2, -2, 0]], dtype=float)
    assert kr.bone_hierarchy(edges, areas).root == 4             # without kinds: the largest segment
    h = kr.bone_hierarchy(edges, areas, motion, positions)
    assert h.root in (1, 2) and h.heads[h.root] in (1, 2)          # the torso's middle, not the head
    assert np.sum(h.parents < 0) == 1


def test_hierarchy_of_a_skeleton_in_pieces_is_one_tree():
    edges = np.array([[0, 1], [1, 2], [2, 3], [10, 11], [11, 12], [12, 13]])
    h = kr.bone_hierarchy(edges, np.array([1.0, 5.0, 1.0, 1.0, 2.0, 1.0]))
    assert h.root == 1 and np.sum(h.parents < 0) == 1
    assert h.parents[4] == 1                                       # the other piece's root hangs from it
    assert h.parents[3] == 4 and h.parents[5] == 4                 # and its bones from that root
    position = {int(j): i for i, j in enumerate(h.order)}
    assert all(position[int(p)] < position[j] for j, p in enumerate(h.parents) if p >= 0)


# ------------------------------------------------------------------------------------------ the rig
def test_weights_are_at_most_four_normalised_influences(rigged):
    _, _, rig = rigged
    assert rig.indices.shape == rig.weights.shape == (len(rig.rest_vertices), 4)
    assert np.all(rig.weights >= 0)
    np.testing.assert_allclose(rig.weights.sum(axis=1), 1.0, atol=1e-9)
    assert rig.indices.min() >= 0 and rig.indices.max() < rig.n_joints
    used = rig.weights > 0
    for a in range(4):  # a bone appears at most once among a vertex's used influences
        for b in range(a + 1, 4):
            assert not np.any(used[:, a] & used[:, b] & (rig.indices[:, a] == rig.indices[:, b]))


def test_skinning_reproduces_the_animation(rigged):
    creature, _, rig = rigged
    error = kr.reconstruction_error(rig, creature.vertices)
    assert error["rms"] < 1.0, error
    assert error["max"] < 5.0, error


def test_recovered_rotations_match_the_true_ones(rigged):
    creature, _, rig = rigged
    errors = rotation_errors(rig, creature.transforms, creature.joint_parents, creature.skin_indices,
                             creature.skin_weights)
    assert errors["global_mean"] < 1.0, errors
    assert errors["local_joints"] >= 5
    assert errors["local_mean"] < 2.5, errors  # the chain's (free bones: < 2.0); its pivots bind the turns


def test_rig_kernels_can_be_cached_on_disk(rigged):
    """Every compiled kernel the rig ran can be written to numba's disk cache: a kernel numba refuses to
    cache (it "uses dynamic globals", e.g. one that calls ``numba.set_parallel_chunksize``) is compiled
    again by every new process (the ten rig kernels so made cost a new process about 45 s)."""
    import sys

    from numba.core.registry import CPUDispatcher

    kernels = [(name, key, value) for name, module in list(sys.modules.items()) if name.startswith("kinskel")
               for key, value in vars(module).items() if isinstance(value, CPUDispatcher) and value.overloads]
    assert any(name.startswith("kinskel.rig") for name, _, _ in kernels)
    uncachable = [f"{name}.{key}" for name, key, value in kernels
                  if any(o.library.has_dynamic_globals for o in value.overloads.values())]
    assert not uncachable


def test_mirror_scores_match_a_search_bounded_at_twice_the_tolerance():
    """:func:`kinskel.rig.bones._median_distance` gives the median of the distances a search bounded at twice
    the tolerance finds wherever that median is within the tolerance, and a value over it elsewhere,
    including where exactly half of the points lie within the tolerance."""
    from scipy.spatial import cKDTree

    from kinskel.rig.bones import _median_distance

    rng = np.random.default_rng(0)
    surface = rng.normal(size=(400, 3))
    tree = cKDTree(surface)
    cases = [surface + rng.normal(scale=s, size=surface.shape) for s in (0.0, 0.01, 0.05, 0.2, 1.0)]
    # 200 points on the surface and 200 off it by 1.5 tolerances (under twice it): exactly half within
    tolerance = 0.05
    off = surface[200:] + np.array([0.0, 0.0, 1.0]) * 1.5 * tolerance
    far = np.linalg.norm(surface[:, None] - off[None], axis=-1).min(axis=0) > tolerance * 1.01
    cases.append(np.concatenate([surface[:200], off[far]]))
    cases.append(np.concatenate([surface[:int(far.sum())], off[far]]))
    for points in cases:
        bound = 2.0 * tolerance * (1.0 + 1e-9) + 1e-300
        reference = float(np.median(tree.query(points, distance_upper_bound=bound)[0]))
        score = _median_distance(tree, points, tolerance)
        if reference <= tolerance:
            assert score == reference
        else:
            assert score > tolerance


def test_rig_shapes_and_rest(rigged):
    creature, _, rig = rigged
    T, J = creature.n_frames, rig.n_joints
    assert rig.transforms.shape == (T, J, 4, 4) and rig.local_rotations.shape == (T, J, 3, 3)
    assert rig.joint_positions.shape == (T, J, 3)
    np.testing.assert_allclose(rig.transforms[0], np.broadcast_to(np.eye(4), (J, 4, 4)), atol=1e-6)
    assert np.sum(rig.parents < 0) == 1 and rig.parents[rig.root] == -1


def test_pose_identity_is_rest_and_a_root_turn_is_rigid(rigged):
    _, _, rig = rigged
    rest = np.tile(np.eye(3), (1, rig.n_joints, 1, 1))
    np.testing.assert_allclose(kr.pose(rig, rest)[0], rig.rest_vertices, atol=1e-10)
    from scipy.spatial.transform import Rotation

    turn = Rotation.from_rotvec([0.0, 0.0, 1.2]).as_matrix()
    rotations = rest.copy()
    rotations[0, rig.root] = turn
    pivot = rig.rest_positions[rig.root]
    expected = (rig.rest_vertices - pivot) @ turn.T + pivot
    np.testing.assert_allclose(kr.pose(rig, rotations)[0], expected, atol=1e-9)


def test_keyframes_interpolate(rigged):
    _, _, rig = rigged
    joint = int(np.flatnonzero(rig.parents >= 0)[0])
    keys = [{"frame": 0, "rotations": {str(joint): {"axis_angle": [0, 0, 0]}}},
            {"frame": 4, "rotations": {rig.joint_names[joint]: {"axis": [1, 0, 0], "angle": 80}}}]
    R, translations = kr.keyframe_rotations(rig, keys)
    assert R.shape == (5, rig.n_joints, 3, 3) and translations.shape == (5, 3)
    np.testing.assert_allclose(kr.rotation_angles(R[:, joint]), [0, 20, 40, 60, 80], atol=1e-5)  # arccos near 1
    others = np.delete(np.arange(rig.n_joints), joint)
    np.testing.assert_allclose(R[:, others], np.broadcast_to(np.eye(3), R[:, others].shape))


# ------------------------------------------------------------------------------------------ files
def _validator_or_skip():
    if shutil.which("node") is None:
        pytest.skip("node is not installed (the glTF validator runs on node)")
    probe = subprocess.run(["node", "-e", "require.resolve('gltf-validator')"], cwd=VALIDATOR.parent,
                           capture_output=True, text=True)
    if probe.returncode != 0:
        pytest.skip("the npm package gltf-validator is not installed: npm install --prefix tools")


def test_glb_passes_the_khronos_validator(rigged, tmp_path):
    _validator_or_skip()
    _, _, rig = rigged
    path = glb.export(rig, tmp_path / "rig.glb")
    run = subprocess.run(["node", str(VALIDATOR), str(path)], capture_output=True, text=True, timeout=60)
    assert run.returncode in (0, 1), run.stderr
    report = json.loads(run.stdout)
    assert report["errors"] == 0, report["messages"]


def test_glb_round_trips_through_the_gltf_reader(rigged, tmp_path):
    gltf = pytest.importorskip("kinskel.exchange.gltf", reason="kinskel.exchange.gltf (the reader) is missing")
    _, _, rig = rigged
    path = glb.export(rig, tmp_path / "rig.glb")
    animation = gltf.load(path)
    expected = rig.skin()
    assert animation.vertices.shape == expected.shape
    np.testing.assert_array_equal(animation.faces, rig.faces)
    np.testing.assert_allclose(animation.times, rig.times, atol=1e-6)
    assert np.abs(animation.vertices - expected).max() < 1e-4 * diagonal(expected)


def parse_bvh(text: str) -> dict:
    """A tiny BVH reader: joint names, channel counts, and the motion table."""
    lines = [line.strip() for line in text.splitlines()]
    motion = lines.index("MOTION")
    joints, channels = [], []
    for line in lines[:motion]:
        word = line.split()[0] if line else ""
        if word in ("ROOT", "JOINT"):
            joints.append(line.split()[1])
        elif word == "CHANNELS":
            channels.append(int(line.split()[1]))
            assert len(line.split()) == 2 + channels[-1]
    frames = int(lines[motion + 1].split(":")[1])
    frame_time = float(lines[motion + 2].split(":")[1])
    table = np.array([[float(x) for x in line.split()] for line in lines[motion + 3:] if line])
    return {"joints": joints, "channels": channels, "frames": frames, "frame_time": frame_time,
            "table": table}


def test_bvh_parses_back(rigged, tmp_path):
    from scipy.spatial.transform import Rotation

    _, _, rig = rigged
    parsed = parse_bvh(bvh.export(rig, tmp_path / "rig.bvh").read_text())
    assert sorted(parsed["joints"]) == sorted(rig.joint_names)
    assert parsed["channels"][0] == 6 and set(parsed["channels"][1:]) == {3}
    assert parsed["frames"] == rig.n_frames
    assert parsed["table"].shape == (rig.n_frames, sum(parsed["channels"]))
    assert parsed["frame_time"] == pytest.approx(rig.times[1] - rig.times[0], abs=1e-6)
    # the Euler angles of a joint give back its rotation relative to the parent
    j = rig.joint_names.index(parsed["joints"][1])
    angles = parsed["table"][:, 6:9]
    R = Rotation.from_euler("ZXY", angles, degrees=True).as_matrix()
    local = rig.local_matrices[:, j, :3, :3]
    assert kr.rotation_angles(np.swapaxes(R, 1, 2) @ local).max() < 1e-3


def _cli(*argv):
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers()
    for name in ("extract", "export", "pose"):
        importlib.import_module(f"kinskel.commands.{name}").add_parser(sub)
    args = parser.parse_args([str(a) for a in argv])
    return args.func(args)


def test_cli_export_and_pose(tmp_path):
    from kinskel.exchange import npz

    creature = generate("snake", faces=2000, frames=6, seed=4)
    source = tmp_path / "snake.npz"
    npz.export(creature.animation(), source)
    out = tmp_path / "snake-skeleton"
    assert _cli("extract", source, "-o", out, "-q") == 0
    assert _cli("export", out, "--format", "glb", "-q") == 0
    assert (out / "rig.glb").stat().st_size > 0
    assert _cli("export", out, "--format", "bvh", "-o", tmp_path / "snake.bvh", "-q") == 0
    assert parse_bvh((tmp_path / "snake.bvh").read_text())["frames"] == 6
    assert _cli("export", out, "--free-bones", "-o", tmp_path / "free.glb", "-q") == 0
    assert _cli("export", out, "--pivots", "centres", "--format", "bvh", "-o", tmp_path / "held.bvh", "-q") == 0
    assert parse_bvh((tmp_path / "held.bvh").read_text())["frames"] == 6
    poses = tmp_path / "poses.json"
    poses.write_text(json.dumps({"frames": 5, "keyframes": [
        {"frame": 0, "rotations": {"root": {"euler": [0, 0, 0]}, "1": [0, 0, 0]}, "root_translation": [0, 0, 0]},
        {"frame": 4, "rotations": {"1": {"axis_angle": [0, 0, 45]}}, "root_translation": [0, 0.1, 0]}]}))
    assert _cli("pose", out, poses, "-o", tmp_path / "posed.npz", "-q") == 0
    posed = kinskel.load(tmp_path / "posed.npz")
    assert posed.vertices.shape == (5, creature.vertices.shape[1], 3)
    np.testing.assert_allclose(posed.vertices[0], creature.vertices[0], atol=1e-5)
    assert _cli("pose", out, poses, "-o", tmp_path / "frames", "-q") == 0
    assert len(list((tmp_path / "frames").glob("*.obj"))) == 5
    with pytest.raises(kinskel.InputError):
        _cli("pose", out, tmp_path / "missing.json", "-o", tmp_path / "x.npz")


BLENDER_SCRIPT = '''
import sys, json
import bpy, numpy as np
path, out, n_frames = sys.argv[1], sys.argv[2], int(sys.argv[3])
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_scene.gltf(filepath=path)
armatures = [o for o in bpy.data.objects if o.type == "ARMATURE"]
mesh = max((o for o in bpy.data.objects if o.type == "MESH"), key=lambda o: len(o.data.vertices))
scene = bpy.context.scene
start = int(round(bpy.data.actions[0].frame_range[0]))
frames = []
for f in range(start, start + n_frames):
    scene.frame_set(f)
    evaluated = mesh.evaluated_get(bpy.context.evaluated_depsgraph_get())
    data = evaluated.to_mesh()
    co = np.empty(len(data.vertices) * 3)
    data.vertices.foreach_get("co", co)
    world = np.array(evaluated.matrix_world)
    frames.append(co.reshape(-1, 3) @ world[:3, :3].T + world[:3, 3])
    evaluated.to_mesh_clear()
np.save(out, np.array(frames))
print("KINSKEL", json.dumps({"armatures": len(armatures), "bones": len(armatures[0].data.bones)}))
'''


def test_blender_imports_the_glb(rigged, tmp_path):
    from kinskel.exchange.blender import INSTALL_HINT, bpy_python

    python = bpy_python()
    if python is None:
        pytest.skip(f"no Python with bpy: {INSTALL_HINT}")
    _, _, rig = rigged
    path = glb.export(rig, tmp_path / "rig.glb")
    script = tmp_path / "import_glb.py"
    script.write_text(BLENDER_SCRIPT)
    run = subprocess.run([python, str(script), str(path), str(tmp_path / "frames.npy"), str(rig.n_frames)],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    info = json.loads(run.stdout.split("KINSKEL", 1)[1].splitlines()[0])
    assert info == {"armatures": 1, "bones": rig.n_joints}
    blender = np.load(tmp_path / "frames.npy")
    blender = np.stack([blender[..., 0], blender[..., 2], -blender[..., 1]], axis=-1)  # Z-up to glTF's Y-up
    expected = rig.skin()
    assert blender.shape == expected.shape
    assert np.abs(blender - expected).max() < 1e-4 * diagonal(expected)


def test_chosen_influences_keep_the_ones_a_fit_uses_so_a_re_choice_never_undoes_it(monkeypatch):
    # what the chain fit relies on when it re-chooses influences from the current ones: vertices
    # skinned exactly by 4 of 12 moving bones keep those 4 (and their exact weights); offered 4 other
    # bones instead (as the blend's were), the re-choice recovers them for only 15% of the vertices
    from scipy.spatial.transform import Rotation

    from kinskel.rig.motion import track_rows
    from kinskel.rig.weights import chosen_influences, refine_weights

    rng = np.random.default_rng(3)
    n, T, K = 200, 6, 12
    rest = rng.normal(size=(n, 3))
    angles = rng.normal(scale=0.4, size=(T, K, 3))
    angles[0] = 0.0
    transforms = np.tile(np.eye(4), (T, K, 1, 1))
    transforms[..., :3, :3] = Rotation.from_rotvec(angles.reshape(-1, 3)).as_matrix().reshape(T, K, 3, 3)
    transforms[1:, :, :3, 3] = rng.normal(scale=0.5, size=(T - 1, K, 3))
    used = np.stack([rng.permutation(K)[:4] for _ in range(n)])           # (n, 4) the true influences
    true = rng.dirichlet(np.ones(4), size=n)
    frames = kr.skin(rest, used, true, transforms)
    tracks = track_rows(frames)
    current = np.clip(true + rng.normal(scale=0.05, size=true.shape), 0.01, None)   # a fit close to it
    indices, prior = chosen_influences(rest, tracks, transforms, np.ones((n, K)),
                                       (used, current / current.sum(1, keepdims=True)))
    assert np.all(np.sort(indices, axis=1) == np.sort(used, axis=1))
    weights = refine_weights(rest, frames, transforms, indices, prior, ridge=0.0, tracks=tracks)
    np.testing.assert_allclose(kr.skin(rest, indices, weights, transforms), frames, atol=1e-6)
    others = np.stack([rng.permutation(np.setdiff1d(np.arange(K), u))[:4] for u in used])
    monkeypatch.setattr("kinskel.rig.weights.OFFERED", 2)                 # 8 of the 12 bones offered, not all
    indices, _ = chosen_influences(rest, tracks, transforms, np.ones((n, K)), (others, np.full((n, 4), 0.25)))
    assert np.mean(np.all(np.sort(indices, axis=1) == np.sort(used, axis=1), axis=1)) < 0.5
