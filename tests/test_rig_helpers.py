"""Tests of the helper bones (kinskel.rig.helpers): on a generated humanoid whose belly swings as a flap
that no bone of its skeleton carries, helpers lower the skinning error, sit on the flap, hang from a
skeleton joint, and survive the round trip through glb and BVH as chain joints; ``helper_bones="auto"``
adds none to a creature skinned from its skeleton and some to one whose thighs move as a skirt."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import kinskel
import kinskel.rig as kr
from kinskel.exchange import bvh, gltf
from kinskel.rig import helpers
from kinskel.synth import generate

from test_rig_chain import bvh_world, read_bvh

FLAP_HINGE = np.array([0.0, 1.3, 0.1])


def flapping(animal):
    """(T, n, 3) the animal's frames with its belly swung about a hinge across the chest (up to 35°,
    carried by the waist), and (n,) the flap's weight of every vertex."""
    rest = animal.vertices[0]
    centre = np.array([0.0, 1.1, 0.2])
    belly = (rest[:, 2] > 0.05) & (rest[:, 1] > 0.9) & (rest[:, 1] < 1.35) & (np.abs(rest[:, 0]) < 0.25)
    flap = np.clip(1.0 - np.linalg.norm(rest - centre, axis=1) / 0.25, 0, 1) ** 2 * belly
    waist = animal.transforms[:, animal.joint_names.index("waist"), :3, :3]             # (T, 3, 3)
    T = len(animal.vertices)
    turns = Rotation.from_rotvec(np.radians(35) * np.sin(1.7 * np.arange(T))[:, None] * [1, 0, 0]).as_matrix()
    swung = np.einsum("tab,nb->tna", turns, rest - FLAP_HINGE) + FLAP_HINGE                # (T, n, 3)
    shift = np.einsum("tab,tnb->tna", waist, flap[None, :, None] * (swung - rest))
    return animal.vertices + shift, flap


@pytest.fixture(scope="module")
def flap_case():
    animal = generate("humanoid", faces=2000, frames=6, seed=2)
    vertices, flap = flapping(animal)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = kinskel.extract(vertices, animal.faces)
    base = kr.build_rig(vertices, animal.faces, result)
    rig = kr.build_rig(vertices, animal.faces, result, helper_bones=2)
    return vertices, animal.faces, flap, base, rig


def diagonal(vertices) -> float:
    return float(np.linalg.norm(vertices[0].max(0) - vertices[0].min(0)))


def test_helpers_lower_the_error_where_the_skeleton_cannot_explain_the_surface(flap_case):
    vertices, _, flap, base, rig = flap_case
    before = kr.reconstruction_error(base, vertices)["rms"]
    after = kr.reconstruction_error(rig, vertices)["rms"]
    # the skeleton's rig already blends much of the flap (0.020% RMS; 0.027 with 8 bones offered to its
    # re-choice, 0.043 before its influences stayed on offer); two helpers, fitted from it, take off a
    # fifth (0.016; refitted from the blend they had given 0.024)
    assert after < 0.9 * before
    K = base.n_joints
    assert rig.helpers == 2 and rig.n_joints == K + 2
    assert rig.joint_names[:K] == base.joint_names                  # the skeleton's names are kept
    assert rig.joint_names[K:] == ["helper_1", "helper_2"]
    assert np.all((rig.parents[K:] >= 0) & (rig.parents[K:] < K))  # each hangs from a skeleton joint
    first = rig.segments == K
    assert first.sum() >= helpers.MIN_HELPER_VERTICES and np.mean(flap[first] > 0) > 0.8  # on the flap
    assert np.any(np.isin(rig.indices, [K, K + 1]) & (rig.weights > 0.5))              # in the weights


def test_helpers_are_chain_joints_in_the_glb_and_the_bvh(flap_case, tmp_path):
    vertices, _, _, _, rig = flap_case
    d = diagonal(vertices)
    local = rig.local_matrices[..., :3, 3]                          # constant offsets, helpers included
    joints = rig.parents >= 0
    assert np.abs(local[:, joints] - local[:1, joints]).max() < 1e-6 * d
    loaded = gltf.load(gltf.export_rig(rig, tmp_path / "rig.glb"))
    assert np.abs(loaded.vertices - rig.skin()).max() < 1e-4 * d
    parsed = read_bvh(bvh.export_rig(rig, tmp_path / "rig.bvh").read_text())
    index = [parsed["names"].index(name) for name in rig.joint_names]
    assert [parsed["names"][p] for p in parsed["parents"][index[-2:]]] == [rig.joint_names[p] for p in rig.parents[-2:]]
    world = bvh_world(parsed)[:, index]
    skinned = kr.skin(rig.rest_vertices, rig.indices, rig.weights, world @ np.linalg.inv(rig.joint_frames))
    assert np.abs(skinned - loaded.vertices).max() < 1e-3 * d


def test_placement_takes_the_flap_and_caps_what_it_takes_of_a_segment():
    """On a strip in two segments whose right end swings on its own, the helper takes vertices of the
    swinging end only, at most half of a segment."""
    x = np.linspace(0.0, 4.0, 81)
    rest = np.stack([x, np.zeros_like(x), np.zeros_like(x)], axis=1)
    rest = np.concatenate([rest, rest + [0, 0.1, 0], rest + [0, 0, 0.1]])
    T = 5
    frames = np.repeat(rest[None], T, axis=0)
    swinging = rest[:, 0] > 3.0
    for t in range(T):
        R = Rotation.from_rotvec([0, 0, 0.3 * t]).as_matrix()
        frames[t, swinging] = (rest[swinging] - [3.0, 0, 0]) @ R.T + [3.0, 0, 0]
    segments = (rest[:, 0] > 2.0).astype(np.int64)
    edges = np.stack([np.arange(len(rest) - 1), np.arange(1, len(rest))], axis=1)
    edges = edges[np.diff(rest[:, 0]) > 0]
    tracks = kr.motion.track_rows(frames)
    still = np.repeat(np.eye(4)[None, None], T, axis=0).repeat(2, axis=1)                 # both bones still
    residual = np.sum((frames - rest) ** 2, axis=(0, 2))
    own = helpers.own_costs(rest, tracks, still, segments)
    placed = helpers.place_helpers(rest, frames, tracks, residual, own, segments, 2, edges, count=1)
    assert len(placed.parents) == 1 and placed.parents[0] == 1
    taken = placed.segments == 2
    assert taken.sum() >= helpers.MIN_HELPER_VERTICES and np.all(rest[taken, 0] > 2.0)
    assert taken.sum() <= helpers.HELPER_SHARE * np.sum(segments == 1)
    assert np.all(rest[taken, 0] > 2.9)


def skirted(animal, degrees: float = 30.0, ripple: float = 0.05, top: float = 1.0, bottom: float = 0.55):
    """(T, n, 3) the animal's frames with its hips and thighs moved as a skirt, carried by the pelvis: swung
    about the waist by up to ``degrees``, the more the lower, and rippled (three lobes travelling round,
    ``ripple`` of the height at the hem); and (n,) bool the skirt's vertices."""
    rest = animal.vertices[0]
    depth = np.clip((top - rest[:, 1]) / (top - bottom), 0, 1) * (rest[:, 1] > bottom - 0.15) * (rest[:, 1] < top)
    skirt = depth > 0
    centre = rest[skirt].mean(axis=0)
    hinge = np.array([centre[0], top, centre[2]])
    T = len(animal.vertices)
    t = np.arange(T)
    turn = np.radians(degrees) * np.stack([np.sin(1.3 * t), 0 * t, 0.6 * np.cos(0.9 * t)], axis=1)  # (T, 3)
    R = Rotation.from_rotvec((turn[:, None, :] * depth[None, :, None]).reshape(-1, 3)).as_matrix()
    swung = np.einsum("tnab,nb->tna", R.reshape(T, -1, 3, 3), rest - hinge) + hinge
    angle = np.arctan2(rest[:, 2] - centre[2], rest[:, 0] - centre[0])
    wave = ripple * depth[None] * np.sin(3 * angle[None] - 1.9 * t[:, None])                      # (T, n)
    swung += wave[..., None] * np.stack([np.cos(angle), 0 * angle, np.sin(angle)], axis=1)[None]
    pelvis = animal.transforms[:, animal.joint_names.index("pelvis"), :3, :3]
    return animal.vertices + np.einsum("tab,tnb->tna", pelvis, swung - rest), skirt


def extracted_rigs(vertices, faces, **options):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = kinskel.extract(vertices, faces)
    return kr.build_rig(vertices, faces, result), kr.build_rig(vertices, faces, result, **options)


def test_auto_adds_no_helper_where_the_skeleton_explains_the_surface():
    """A creature skinned from its skeleton: every segment's residual is at the rigid parts' level
    (largest excess ~1e-5 of a mean bone's gain; the belly flap of ``flap_case``, which the blend
    already follows, 2.1e-4), so no helper and the very rig of ``helper_bones=0``."""
    animal = generate("humanoid", faces=2000, frames=6, seed=1)
    base, rig = extracted_rigs(animal.vertices, animal.faces, helper_bones="auto")
    assert rig.helpers == 0 and rig.n_joints == base.n_joints
    assert np.array_equal(rig.weights, base.weights) and np.array_equal(rig.transforms, base.transforms)
    assert any(note.startswith("helper bones (auto): 0,") for note in rig.notes)


def test_auto_adds_helpers_where_a_part_moves_as_cloth():
    """The same creature with a skirt (largest excess 6.9e-3 of a mean bone, against 3e-3 for a helper;
    seeds 2 and 3: 4.7e-3 and 4.5e-3): helpers on the skirt (4; RMS 0.196 -> 0.142% of the diagonal)."""
    animal = generate("humanoid", faces=2000, frames=6, seed=1)
    vertices, skirt = skirted(animal)
    base, rig = extracted_rigs(vertices, animal.faces, helper_bones="auto")
    K = base.n_joints
    assert 1 <= rig.helpers <= helpers.AUTO_HELPERS and rig.n_joints == K + rig.helpers
    assert np.mean(skirt[rig.segments >= K]) > 0.8
    assert kr.reconstruction_error(rig, vertices)["rms"] < 0.9 * kr.reconstruction_error(base, vertices)["rms"]


def test_auto_count():
    excess = np.array([0.0, 2.9e-3, 3.0e-3, 7.0e-3])
    count, loose = helpers.auto_count(excess, 1.0)
    assert count == 3 and loose.tolist() == [False, False, True, True]
    assert helpers.auto_count(excess * 10, 1.0)[0] == helpers.AUTO_HELPERS
    assert helpers.auto_count(excess, 0.0)[0] == 0


def test_helper_bones_must_be_a_count(flap_case):
    vertices, faces, _, _, _ = flap_case
    for bad in (-1, 1.5, True, "many"):
        with pytest.raises(ValueError, match="helper_bones"):
            kr.build_rig(vertices, faces, helper_bones=bad)


def test_cli_export_with_helper_bones(flap_case, tmp_path, capsys):
    from kinskel.animation import Animation
    from kinskel.exchange import npz
    from test_rig import _cli

    vertices, faces, _, _, _ = flap_case
    source = tmp_path / "flap.npz"
    npz.export(Animation(vertices, faces), source)
    out = tmp_path / "flap-out"
    assert _cli("extract", source, "-o", out, "-q") == 0
    assert _cli("export", out, "--format", "bvh", "--helper-bones", "1") == 0
    assert "(1 helper bone)" in capsys.readouterr().out
    assert "JOINT helper_1" in (out / "rig.bvh").read_text()
    assert _cli("export", out, "--format", "bvh", "--helper-bones", "auto", "--overwrite") == 0
    with pytest.raises(SystemExit):
        _cli("export", out, "--helper-bones", "-2")
    assert "must be an integer >= 0" in capsys.readouterr().err
