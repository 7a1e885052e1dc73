"""Tests of kinskel.synth_random: every builder and skinning model gives one closed manifold piece of
the requested size, the ground truth moves with the mesh, static joints are not articulations, and the
seed determines everything."""

from __future__ import annotations

import numpy as np
import pytest

from kinskel import synth, synth_random
from kinskel.errors import InputError
from kinskel.evaluate import articulations_from_joints

FACES = 8000
FRAMES = 20  # enough for every animated joint to reach its swing both ways


def _seed_with(**wanted) -> int:
    """The first seed whose drawn choices match ``wanted`` (kind, builder, skinning, blending)."""
    for seed in range(200):
        choices = synth_random._draw_choices(seed)
        if all(choices[key] == value for key, value in wanted.items()):
            return seed
    raise AssertionError(f"no seed below 200 with {wanted}")


CASES = [dict(builder="implicit", skinning="sharp", blending="lbs", kind="torso"),
         dict(builder="tubes", skinning="wide", blending="dqs", kind="spine"),
         dict(builder="tubes", skinning="sharp", blending="dqs", kind="torso"),
         dict(builder="implicit", skinning="wide", blending="lbs", kind="chain")]


@pytest.fixture(scope="module", params=CASES, ids=lambda c: "-".join(c.values()))
def generated(request):
    return synth.generate_random(_seed_with(**request.param), faces=FACES, frames=FRAMES)


def test_closed_manifold_single_piece_of_the_requested_size(generated):
    n = generated.vertices.shape[1]
    assert synth.check_closed_manifold(n, generated.faces) is None
    assert synth.euler_genus(n, generated.faces) == 0
    a, b, c = (generated.rest_vertices[generated.faces[:, k]] for k in range(3))
    # within 6%, or more where the thinnest limb needs a finer marching-cubes grid (spacing at most
    # its radius / 1.1, about 3 triangles per spacing^2 of surface)
    creature = synth.random_creature(generated.params["seed"], generated.params["redraws"])
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum()
    needed = 3.5 * area / (creature.min_radius / 1.1) ** 2 if creature.builder == "implicit" else 0
    assert 0.94 * FACES < len(generated.faces) < 1.06 * max(FACES, needed)
    assert np.einsum("ij,ij->i", a, np.cross(b, c)).sum() > 0  # outward


def test_joints_move_with_their_bones(generated):
    """A joint is the pivot of its bone: its distance to the vertices that follow its parent's (or
    its own) segment rigidly does not change over the frames (sharp blends leave such vertices)."""
    if generated.params["skinning"] != "sharp":
        pytest.skip("wide blends leave no vertex on a single segment")
    P = generated.joint_parents
    checked = 0
    for j in range(len(P)):
        for segment in {P[j] if P[j] >= 0 else j, j}:
            rigid = np.flatnonzero((generated.skin_indices[:, 0] == segment) &
                                   (generated.skin_weights[:, 0] == 1.0))[:20]
            if len(rigid):
                d = np.linalg.norm(generated.vertices[:, rigid] - generated.joints[:, j:j + 1], axis=2)
                assert np.ptp(d, axis=0).max() < 1e-9
                checked += 1
    assert checked > 0


def _relative_swing(anim) -> np.ndarray:
    """(J,) degrees: range over frames of the rotation of every joint's segment relative to its
    parent's (0 at the root)."""
    P = anim.joint_parents
    rot = anim.transforms[..., :3, :3]
    relative = np.einsum("tjba,tjbc->tjac", rot[:, np.maximum(P, 0)], rot)
    angle = np.degrees(np.arccos(np.clip((np.trace(relative, axis1=2, axis2=3) - 1) / 2, -1, 1)))
    swing = np.degrees(np.arccos(np.clip((np.trace(np.einsum("jba,tjbc->tjac", relative[0], relative),
                                                   axis1=2, axis2=3) - 1) / 2, -1, 1))).max(0)
    return np.where(P >= 0, np.maximum(swing, np.ptp(angle, axis=0)), 0.0)


def test_articulations_are_the_joints_whose_bones_rotate(generated):
    """Articulated: interior joints whose segment turns against its parent's (by several degrees);
    the angle between two bones may stay put (a sideways swing), so the angle test finds a subset."""
    P = generated.joint_parents
    interior = (P >= 0) & np.isin(np.arange(len(P)), P)
    swing = _relative_swing(generated)
    assert np.all(swing[generated.articulated] > 3.0)
    assert np.all(swing[interior & ~generated.articulated] < 1e-3)  # arccos rounding near 1
    by_angle = articulations_from_joints(generated.joints, P, 3.0)
    assert not np.any(by_angle & ~generated.articulated)
    creature = synth.random_creature(generated.params["seed"], generated.params["redraws"])
    assert creature.joint_names == generated.joint_names
    assert not np.any(generated.articulated & ~creature.motion.animated)


def test_static_joints_are_not_articulations():
    for seed in range(40):
        anim = synth.generate_random(seed, faces=3000, frames=FRAMES)
        creature = synth.random_creature(seed, anim.params["redraws"])
        static = ~creature.motion.animated & (creature.joint_parents >= 0)
        has_child = np.isin(np.arange(creature.n_joints), creature.joint_parents)
        if np.any(static & has_child):
            assert not np.any(anim.articulated[static])
            still = np.flatnonzero(static & has_child)
            assert not np.any(articulations_from_joints(anim.joints, anim.joint_parents, 0.01)[still])
            return
    pytest.fail("no seed below 40 has a static interior joint")


def test_same_seed_same_animation_different_seeds_different_trees():
    first = synth.generate_random(7, faces=3000, frames=4)
    again = synth.generate_random(7, faces=3000, frames=4)
    assert np.array_equal(first.vertices, again.vertices) and np.array_equal(first.faces, again.faces)
    assert np.array_equal(first.joints, again.joints) and first.params == again.params
    trees = {tuple(synth.random_creature(seed).joint_parents) for seed in range(10)}
    assert len(trees) >= 8


def test_noise_is_a_fraction_of_the_diagonal():
    clean = synth.generate_random(3, faces=3000, frames=3)
    noisy = synth.generate_random(3, faces=3000, frames=3, noise=0.001)
    diagonal = np.linalg.norm(np.ptp(clean.vertices[0], axis=0))
    assert np.std(noisy.vertices - clean.vertices) == pytest.approx(0.001 * diagonal, rel=0.1)


def test_family_covers_every_kind_builder_and_skinning():
    seen = {key: set() for key in ("kind", "builder", "skinning", "blending")}
    for seed in range(1000, 1100):
        choices = synth_random._draw_choices(seed)
        for key in seen:
            seen[key].add(choices[key])
    assert seen == {"kind": set(synth.RANDOM_KINDS), "builder": set(synth.RANDOM_BUILDERS),
                    "skinning": set(synth.RANDOM_SKINNINGS), "blending": set(synth.RANDOM_BLENDINGS)}


def test_dual_quaternion_skinning_of_one_rigid_bone_is_that_motion():
    rng = np.random.default_rng(0)
    rest = rng.normal(size=(5, 3))
    transforms = np.tile(np.eye(4), (2, 1, 1, 1))
    transforms[1, 0, :3, :3] = synth._rotation_matrix(np.array([0.0, 0.6, 0.8]), 1.1)
    transforms[1, 0, :3, 3] = [0.3, -1.0, 2.0]
    moved = synth.dual_quaternion_skin(rest, np.zeros((5, 1), int), np.ones((5, 1)), transforms)
    expected = rest @ transforms[1, 0, :3, :3].T + transforms[1, 0, :3, 3]
    assert np.allclose(moved[1], expected) and np.allclose(moved[0], rest)


@pytest.mark.parametrize("kwargs, message", [(dict(seed=-1), "seed"), (dict(seed=1, frames=0), "frames"),
                                             (dict(seed=1, noise=-0.1), "noise"),
                                             (dict(seed=1, faces=10), "faces")])
def test_bad_arguments_name_the_parameter(kwargs, message):
    with pytest.raises(InputError, match=message):
        synth.generate_random(**kwargs)
