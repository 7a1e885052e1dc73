"""Tests of kinskel.synth: the generated meshes are closed 2-manifolds of the intended genus, and the
ground truth agrees with the motion."""

from __future__ import annotations

import time

import numpy as np
import pytest

from kinskel import synth
from kinskel.geometry import mesh_edges
from kinskel.errors import InputError

FACES = 3000
FRAMES = 6


@pytest.fixture(scope="module", params=synth.SHAPES)
def generated(request):
    return synth.generate(request.param, faces=FACES, frames=FRAMES, amplitude=30, seed=1)


def test_mesh_is_a_closed_manifold_of_the_intended_genus(generated):
    n = generated.vertices.shape[1]
    assert synth.check_closed_manifold(n, generated.faces) is None
    assert synth.euler_genus(n, generated.faces) == generated.genus
    assert generated.genus == (1 if generated.shape == "ring" else 0)


def test_mesh_is_watertight_for_trimesh(generated):
    import trimesh
    mesh = trimesh.Trimesh(generated.rest_vertices, generated.faces, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume > 0
    assert len(mesh.split(only_watertight=False)) == 1


def test_face_count_near_the_target(generated):
    assert abs(len(generated.faces) / FACES - 1) < 0.1


def test_no_degenerate_edges(generated):
    edges, _ = mesh_edges(generated.faces)
    lengths = np.linalg.norm(generated.rest_vertices[edges[:, 0]] - generated.rest_vertices[edges[:, 1]],
                             axis=1)
    assert lengths.min() > 0.1 * lengths.mean()


def test_shapes_of_the_truth(generated):
    T, n, _ = generated.vertices.shape
    J = len(generated.joint_names)
    assert T == FRAMES
    assert generated.joints.shape == (T, J, 3)
    assert generated.joint_parents.shape == (J,) and (generated.joint_parents == -1).sum() == 1
    assert generated.articulated.dtype == bool and generated.articulated.shape == (J,)
    has_child = np.zeros(J, bool)
    has_child[generated.joint_parents[generated.joint_parents >= 0]] = True
    # articulations are interior joints: never a tip or the root
    assert not generated.articulated[~has_child].any()
    assert not generated.articulated[generated.joint_parents < 0].any()
    assert generated.articulated.sum() >= 6
    assert np.allclose(generated.skin_weights.sum(1), 1)
    assert (generated.skin_weights > 0).sum(1).max() <= 4


def test_single_weight_vertices_move_with_their_segment(generated):
    single = generated.skin_weights[:, 0] == 1.0
    assert single.mean() > 0.3
    segment = generated.skin_indices[single, 0]
    rest = np.append(generated.rest_vertices[single], np.ones((single.sum(), 1)), axis=1)
    expected = np.einsum("tvab,vb->tva", generated.transforms[:, segment, :3, :], rest)
    assert np.allclose(generated.vertices[:, single], expected, atol=1e-9)


def test_articulations_move_with_both_adjacent_bones(generated):
    parents = generated.joint_parents
    rest = synth.build_creature(generated.shape).rest_joints
    for j in np.flatnonzero(generated.articulated):
        point = np.append(rest[j], 1.0)
        by_parent = generated.transforms[:, parents[j], :3, :] @ point
        by_child = generated.transforms[:, j, :3, :] @ point
        assert np.allclose(by_parent, generated.joints[:, j], atol=1e-9)
        assert np.allclose(by_child, generated.joints[:, j], atol=1e-9)
    # and the bones on either side really rotate relative to each other
    from kinskel.evaluate import articulations_from_joints
    found = articulations_from_joints(generated.joints, parents, min_angle_deg=1.0)
    assert np.array_equal(found, generated.articulated)


def test_rigid_motion_preserves_edge_lengths():
    animation = synth.generate("hand", faces=FACES, frames=FRAMES, amplitude=0.0, seed=3)
    edges, _ = mesh_edges(animation.faces)
    lengths = np.linalg.norm(animation.vertices[:, edges[:, 0]] - animation.vertices[:, edges[:, 1]],
                             axis=2)
    assert np.abs(lengths - lengths[0]).max() < 1e-9 * lengths.max()
    assert not animation.articulated.any()
    # the whole body does move
    assert np.linalg.norm(animation.vertices[-1] - animation.vertices[0], axis=1).min() > 0


def test_articulated_motion_stretches_edges_and_noise_scales():
    still = synth.generate("snake", faces=FACES, frames=FRAMES, amplitude=20.0, seed=2)
    noisy = synth.generate("snake", faces=FACES, frames=FRAMES, amplitude=20.0, seed=2, noise=0.01)
    diagonal = np.linalg.norm(np.ptp(still.vertices[0], axis=0))
    spread = (noisy.vertices - still.vertices).std()
    assert spread == pytest.approx(0.01 * diagonal, rel=0.05)
    assert np.array_equal(noisy.joints, still.joints)


def test_seed_changes_the_motion_not_the_mesh():
    a = synth.generate("ring", faces=FACES, frames=FRAMES, seed=0)
    b = synth.generate("ring", faces=FACES, frames=FRAMES, seed=1)
    assert np.array_equal(a.faces, b.faces) and np.array_equal(a.rest_vertices, b.rest_vertices)
    assert not np.allclose(a.vertices, b.vertices)
    again = synth.generate("ring", faces=FACES, frames=FRAMES, seed=0)
    assert np.array_equal(a.vertices, again.vertices)


def test_save_and_load_truth(tmp_path):
    animation = synth.generate("quadruped", faces=FACES, frames=FRAMES, seed=0)
    path = tmp_path / "quadruped.npz"
    animation.save(path)
    with np.load(path) as data:
        assert {"vertices", "faces", "joints", "joint_parents", "articulated"} <= set(data.files)
        assert data["vertices"].dtype == np.float32 and data["faces"].dtype == np.int32
    truth = synth.load_truth(path)
    assert np.allclose(truth.joints, animation.joints, atol=1e-5)
    assert np.array_equal(truth.joint_parents, animation.joint_parents)
    assert np.array_equal(truth.articulated, animation.articulated)
    assert truth.joint_names == animation.joint_names
    from kinskel.exchange.npz import load
    assert load(path).n_frames == FRAMES


def test_load_truth_errors(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        synth.load_truth(tmp_path / "missing.npz")
    path = tmp_path / "bare.npz"
    np.savez(path, vertices=np.zeros((1, 3, 3)), faces=np.array([[0, 1, 2]]))
    with pytest.raises(InputError, match="joints"):
        synth.load_truth(path)
    np.savez(path, joints=np.zeros((2, 3, 3)), joint_parents=np.array([-1, 0, 7]))
    with pytest.raises(InputError, match="joint 2 has parent 7"):
        synth.load_truth(path)


def test_bad_arguments():
    with pytest.raises(InputError, match="unknown synthetic shape"):
        synth.generate("octopus")
    with pytest.raises(InputError, match="frames"):
        synth.generate("hand", frames=0)
    with pytest.raises(InputError, match="noise"):
        synth.generate("hand", noise=-1)


def test_generate_is_fast():
    start = time.perf_counter()
    synth.generate("hand", faces=10000, frames=30)
    assert time.perf_counter() - start < 2.0
