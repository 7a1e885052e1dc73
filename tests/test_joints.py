"""Joint centres fitted to the rigid motions of the two segments at a motion node."""

import numpy as np
import pytest

import kinskel
from kinskel import synth
from kinskel.evaluate import evaluate
from kinskel.geometry import rigid_motions
from kinskel.joints import centre_disagreement, joint_centre, least_disagreement


def _rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def _two_bones(axes, pivot, frames=12, seed=0):
    """Bone 1 moves by a global rigid motion; bone 2 also rotates about ``pivot`` by axes[t]."""
    rng = np.random.default_rng(seed)
    bone1 = rng.normal(size=(200, 3)) * [0.1, 0.1, 0.5] + pivot - [0, 0, 0.6]
    bone2 = rng.normal(size=(200, 3)) * [0.1, 0.1, 0.5] + pivot + [0, 0, 0.6]
    g_rot = [_rotation([1, 2, 3], 0.05 * t) for t in range(frames)]
    g_trans = [np.array([0.1, -0.2, 0.05]) * t for t in range(frames)]
    A = np.stack([bone1 @ R.T + d for R, d in zip(g_rot, g_trans)])
    B = []
    for t in range(frames):
        local = _rotation(axes[t], 0.6 * np.sin(0.7 * t)) if t else np.eye(3)
        moved = (bone2 - pivot) @ local.T + pivot
        B.append(moved @ g_rot[t].T + g_trans[t])
    return bone1, A, bone2, np.stack(B)


def test_rigid_motions_recover_a_known_transform():
    rng = np.random.default_rng(1)
    rest = rng.normal(size=(50, 3))
    R = np.stack([_rotation([0, 1, 1], a) for a in (0.0, 0.3, -1.2)])
    trans = np.array([[0, 0, 0], [1, 2, 3], [-1, 0, 0.5]], float)
    moving = np.einsum("tij,nj->tni", R, rest) + trans[:, None]
    R_fit, t_fit = rigid_motions(rest, moving)
    assert np.allclose(R_fit, R, atol=1e-10) and np.allclose(t_fit, trans, atol=1e-10)


def test_ball_joint_pivot_recovered():
    pivot = np.array([0.3, -0.1, 0.7])
    rng = np.random.default_rng(2)
    axes = rng.normal(size=(12, 3))
    rest1, A, rest2, B = _two_bones(axes, pivot)
    R1, t1 = rigid_motions(rest1, A)
    R2, t2 = rigid_motions(rest2, B)
    c, positions, _ = joint_centre(R1, t1, R2, t2, c0=pivot + [0.05, 0.05, 0.05])
    assert np.linalg.norm(c - pivot) < 1e-3 * 0.06
    # the pivot's place in every frame is where the first bone carries it
    assert np.allclose(positions, np.einsum("tij,j->ti", R1, pivot) + t1, atol=1e-4)


def test_hinge_pivot_recovered_off_its_axis():
    pivot = np.array([0.3, -0.1, 0.7])
    axis = np.array([1.0, 0.0, 0.0])
    rest1, A, rest2, B = _two_bones(np.tile(axis, (12, 1)), pivot)
    R1, t1 = rigid_motions(rest1, A)
    R2, t2 = rigid_motions(rest2, B)
    c0 = pivot + [0.08, 0.0, 0.0]  # off along the axis only: the fit keeps that component
    c, _, conditioning = joint_centre(R1, t1, R2, t2, c0=c0)
    assert conditioning < 1e-8  # a hinge leaves its axis undetermined
    off_axis = (c - pivot) - np.dot(c - pivot, axis) * axis
    assert np.linalg.norm(off_axis) < 1e-9
    assert np.linalg.norm(c - c0) < 1e-6 + 0.08


@pytest.mark.parametrize("shape", ["snake", "hand"])
def test_refined_centres_closer_than_barycenters(shape):
    anim = synth.generate(shape, faces=3000, frames=8, seed=0)
    result = kinskel.extract(anim.vertices, anim.faces)
    fitted = [n for n in result.skeleton.motion_nodes if n.joint_positions is not None]
    assert fitted and all(n.joint_positions.shape == n.positions.shape for n in fitted)
    ev = evaluate(result.skeleton, anim.truth())
    assert ev.joint_positions is not None
    assert ev.joint_positions.recall >= ev.positions.recall
    assert ev.joint_positions.mean_distance_error < ev.positions.mean_distance_error
    assert ev.joint_positions.mean_distance_error < 0.6


def test_refinement_can_be_switched_off():
    anim = synth.generate("snake", faces=3000, frames=8, seed=0)
    result = kinskel.extract(anim.vertices, anim.faces, refine_joints=False)
    assert all(n.joint_positions is None for n in result.skeleton.motion_nodes)
    assert "joints" in result.timings


def test_rigid_sides_reach_through_topological_nodes():
    from kinskel.joints import _rigid_sides

    # chain 0 -m1- 1(topological) -2- ... : node 3 (motion) sits between a branching topological node
    # 1 (with a leaf 2) and motion node 4
    edges = np.array([[0, 1], [1, 2], [1, 3], [3, 4], [4, 5]])
    motion = np.array([False, False, False, True, True, False])
    sides = _rigid_sides(edges, motion, 3)
    assert sorted(map(sorted, map(list, sides))) == [[0, 1, 2], [3]]


def test_joints_next_to_a_saddle_are_fitted():
    # the humanoid's shoulders and hips sit where a limb's arc meets the torso's at a saddle of f
    anim = synth.generate("humanoid", faces=8000, frames=12, seed=0)
    result = kinskel.extract(anim.vertices, anim.faces)
    ev = evaluate(result.skeleton, anim.truth())
    by_name = {score.name: score for score in ev.joint_positions.joints}
    roots = [by_name[name] for name in ("shoulder_l", "shoulder_r", "hip_l", "hip_r")]
    found = [score for score in roots if score.node is not None]
    assert len(found) >= 3
    assert np.mean([score.distance_error for score in found]) < 1.0


def test_noise_does_not_make_spurious_motion_nodes():
    # Gaussian noise of 0.1% of the diagonal per vertex and frame (the accuracy benchmark's level)
    anim = synth.generate("snake", faces=8000, frames=20, noise=0.001, seed=0)
    result = kinskel.extract(anim.vertices, anim.faces)
    ev = evaluate(result.skeleton, anim.truth())
    assert ev.joint_positions.recall >= 0.9
    assert ev.joint_positions.precision >= 0.8  # the snake is the suite's hardest case under noise
    # the paper's measure (squared frame-to-frame changes) drowns in the same noise: its profiles peak
    # everywhere (the articulation tests, which would drop most of those peaks, are left out on both)
    profiles = kinskel.extract(anim.vertices, anim.faces, articulations=False)
    paper = kinskel.extract(anim.vertices, anim.faces, deviation="paper", boundary_smoothing=0.0,
                            articulations=False)
    assert len(paper.skeleton.motion_nodes) > 1.5 * len(profiles.skeleton.motion_nodes)


def test_quantile_is_numpys_to_the_last_bit():
    from kinskel.joints import quantile
    rng = np.random.default_rng(3)
    for n in (1, 2, 7, 50, 301):
        for values in (rng.random(n), rng.integers(0, 4, n).astype(float)):  # ties too
            for q in (0.0, 0.1, 0.5, 0.7, 1.0, float(rng.random())):
                assert quantile(values, q) == np.quantile(values, q)


def test_rigid_fits_are_the_robust_fits_and_reused():
    from kinskel.joints import RigidFits, _robust_motions
    rest, A, _, _ = _two_bones([[0, 0, 1]] * 12, np.zeros(3))
    index = np.arange(0, 200, 3)
    fits = RigidFits(A)
    R, t, noise = fits.motions(index, with_noise=True)
    R0, t0, noise0 = _robust_motions(A[0].astype(float), A, index, with_noise=True)
    assert np.array_equal(R, R0) and np.array_equal(t, t0) and noise == noise0
    assert fits.motions(index)[0] is R  # the second request is the first fit
    # frames gathered a block at a time fit as those gathered at once
    import kinskel.joints as joints
    whole = joints._robust_motions(A[0].astype(float), A, index, with_noise=True)
    old, joints._FRAMES_PER_BLOCK = joints._FRAMES_PER_BLOCK, 5
    try:
        blocks = joints._robust_motions(A[0].astype(float), A, index, with_noise=True)
    finally:
        joints._FRAMES_PER_BLOCK = old
    np.testing.assert_allclose(blocks[0], whole[0], atol=1e-12)
    np.testing.assert_allclose(blocks[2], whole[2], rtol=1e-9)


def _tube(length=6.0, radius=1.0, rings=60, around=24):
    """Vertices of a straight tube along x from 0 to ``length`` and their level f = x."""
    x = np.repeat(np.linspace(0.0, length, rings), around)
    angle = np.tile(np.linspace(0.0, 2 * np.pi, around, endpoint=False), rings)
    points = np.stack([x, radius * np.cos(angle), radius * np.sin(angle)], axis=1)
    return points, x


def test_a_hinge_at_a_limb_root_sits_where_its_axis_meets_the_bone():
    from kinskel.joints import limb_anchor
    limb, _ = _tube(length=6.0, radius=1.0)       # a limb along x whose bone starts at the origin
    side = limb[:, 0] >= 1.5                      # the limb beyond the node's contour at x = 1.5
    barycenter = np.array([1.5, 0.0, 0.0])
    hinge = np.array([0.4, 1.0, 0.0]) / np.linalg.norm([0.4, 1.0, 0.0])  # 68 degrees from the bone
    c = 2.0 * hinge                               # the motion leaves the pivot free along the axis
    anchor = limb_anchor(c, hinge, [side], limb, barycenter, rho=1.0)
    np.testing.assert_allclose(anchor, [0.0, 0.0, 0.0], atol=1e-9)
    # the foot of the perpendicular from the contour's barycenter is off by 1.5 cos(68 degrees)
    foot = (barycenter @ hinge) * hinge
    assert np.linalg.norm(foot) > 0.5
    # the body's surface around the limb's root (a sphere about the bone's extension) agrees
    u, v = np.meshgrid(np.linspace(0.05, np.pi - 0.05, 30), np.linspace(0, 2 * np.pi, 40, endpoint=False))
    body = np.stack([-1.0 + 2.5 * np.cos(u.ravel()), 2.5 * np.sin(u.ravel()) * np.cos(v.ravel()),
                     2.5 * np.sin(u.ravel()) * np.sin(v.ravel())], 1)
    points = np.concatenate([limb, body])
    sides = [np.r_[side, np.zeros(len(body), bool)], np.r_[np.zeros(len(limb), bool), np.ones(len(body), bool)]]
    np.testing.assert_allclose(limb_anchor(c, hinge, sides, points, barycenter, rho=1.0), 0.0, atol=1e-9)
    # an axis along the bone does not cross it; a side with too few vertices in reach gives no bone
    assert limb_anchor(c, np.array([1.0, 0.0, 0.0]), [side], limb, barycenter, rho=1.0) is None
    assert limb_anchor(c, hinge, [side], limb, barycenter, rho=0.05) is None


def _closed_tube(length=6.0, radius=1.0, rings=61, around=32):
    """A closed triangle mesh of a tube along x (two fans close its ends): vertices and faces."""
    points, _ = _tube(length, radius, rings, around)
    ring = np.arange(around)
    quads = [(r * around + ring, r * around + (ring + 1) % around, (r + 1) * around + (ring + 1) % around,
              (r + 1) * around + ring) for r in range(rings - 1)]
    faces = np.concatenate([np.stack([a, b, c], 1) for a, b, c, _ in quads] +
                           [np.stack([a, c, d], 1) for a, _, c, d in quads])
    ends = np.array([[0.0, 0.0, 0.0], [length, 0.0, 0.0]])
    first, last = len(points), len(points) + 1
    top = (rings - 1) * around
    caps = np.concatenate([np.stack([np.full(around, first), (ring + 1) % around, ring], 1),
                           np.stack([np.full(around, last), top + ring, top + (ring + 1) % around], 1)])
    return np.concatenate([points, ends]), np.concatenate([faces, caps])


def test_a_hinges_axis_crosses_its_limb_at_the_chords_middle():
    from kinskel.joints import Chords
    points, faces = _closed_tube()
    chords = Chords(points, faces)
    across = np.array([0.0, 0.0, 1.0])
    # a pivot found off the bone (the motion fixes it in the bend's plane only): the middle of the
    # chord along the axis is on the bone, wherever along the axis the pivot was found
    for start in ([3.0, 0.2, 0.6], [3.0, 0.2, -0.9], [2.5, -0.4, 0.0]):
        middle = chords.middle(np.array(start), across, longest=2.5)
        np.testing.assert_allclose(middle, [start[0], start[1], 0.0], atol=1e-9)
    # the chord across a limb through its middle is a diameter (2 radii): a shorter limit rejects it
    assert chords.middle(np.array([3.0, 0.0, 0.3]), across, longest=1.9) is None
    # an axis along the limb runs to its ends, 6 radii apart: not a crossing
    assert chords.middle(np.array([3.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), longest=2.5) is None
    # a point outside the surface has no crossing behind it
    assert chords.middle(np.array([3.0, 0.0, -1.5]), across, longest=2.5) is None


def test_a_hinge_at_a_limb_root_sits_where_its_axis_meets_the_limbs_own_chords():
    from meshes import implicit_mesh

    from kinskel.joints import Chords, _chord_bone, chord_anchor
    # a body (a ball of radius 2 about (-1.4, 0, 0)) and a limb of radius 0.5 along x whose bone starts
    # at the origin, 0.6 limb radii inside the body's surface (as kinskel.synth_random's limb roots)
    def field(p):
        body = np.linalg.norm(p - [-1.4, 0.0, 0.0], axis=1) - 2.0
        x = np.clip(p[:, 0], 0.0, 4.0)
        limb = np.linalg.norm(p - np.stack([x, 0 * x, 0 * x], 1), axis=1) - 0.5
        return np.minimum(body, limb)
    points, faces = implicit_mesh(field, (-3.6, -2.2, -2.2), (4.7, 2.2, 2.2), 0.06)
    chords = Chords(points, faces)
    limb = points[:, 0] > 0.9                    # the limb beyond the node's contour where it leaves the body
    body = ~limb
    barycenter = np.array([0.9, 0.0, 0.0])
    hinge = np.array([0.4, 1.0, 0.0]) / np.linalg.norm([0.4, 1.0, 0.0])  # 68 degrees from the bone
    c = 1.2 * hinge                              # the motion leaves the pivot free along the axis
    anchor = chord_anchor(chords, c, hinge, [limb, body], points, barycenter, rho=1.0)
    assert np.linalg.norm(anchor) < 0.03         # on the bone's line at the joint (the mesh's facets)
    # the chord along the axis through the joint runs through the body, and its middle is off the bone
    middle = chords.middle(0.2 * hinge, hinge, longest=10.0)
    assert np.linalg.norm(middle) > 0.4
    # a joint in a waist between two wider tubes is left to the chord across the waist: the tubes
    # beside it are not its limb (a spine's joint between two blobs)
    def waist(p):
        x = np.clip(p[:, 0], -2.0, 2.0)
        neck = np.linalg.norm(p - np.stack([x, 0 * x, 0 * x], 1), axis=1) - 0.3
        x = np.where(p[:, 0] < 0, np.clip(p[:, 0], -3.5, -0.9), np.clip(p[:, 0], 0.9, 3.5))
        parts = np.linalg.norm(p - np.stack([x, 0 * x, 0 * x], 1), axis=1) - 0.7
        return np.minimum(neck, parts)
    points, faces = implicit_mesh(waist, (-4.4, -0.9, -0.9), (4.4, 0.9, 0.9), 0.04)
    chords = Chords(points, faces)
    sides = [points[:, 0] < -0.3, points[:, 0] > 0.3]
    hinge, c = np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 0.1])
    for side in sides:  # each side is a tube of its own
        toward = points[side].mean(axis=0) - c
        assert _chord_bone(chords, c, hinge, toward - (toward @ hinge) * hinge, 1.0) is not None
    assert chord_anchor(chords, c, hinge, sides, points, np.zeros(3), rho=1.0) is None
    # a joint inside a limb, whose own chord along the axis is a cross-section of the tubes beside it,
    # is left to that chord's middle (no line carried back from farther out)
    points, faces = _closed_tube(length=8.0, radius=0.5, rings=161)
    sides = [points[:, 0] < 3.5, points[:, 0] > 4.5]
    c = np.array([4.0, 0.1, 0.2])
    assert chord_anchor(Chords(points, faces), c, hinge, sides, points, np.array([4.0, 0.0, 0.0]),
                        rho=0.5) is None
    # and so is a joint in the bulge of a blend inside a limb (a ball of 1.3 limb radii about it): the
    # tubes' lines near it bend into the blend
    def bulge(p):
        x = np.clip(p[:, 0], 0.0, 8.0)
        limb = np.linalg.norm(p - np.stack([x, 0 * x, 0 * x], 1), axis=1) - 0.5
        return np.minimum(limb, np.linalg.norm(p - [4.0, 0.0, 0.0], axis=1) - 0.65)
    points, faces = implicit_mesh(bulge, (-0.7, -0.8, -0.8), (8.7, 0.8, 0.8), 0.04)
    sides = [points[:, 0] < 3.3, points[:, 0] > 4.7]
    assert chord_anchor(Chords(points, faces), c, hinge, sides, points, np.array([4.0, 0.0, 0.0]),
                        rho=0.65) is None


def test_a_point_is_inside_a_limb_when_its_line_leaves_the_surface_first():
    from kinskel.joints import Chords
    points, faces = _closed_tube()
    toward_axis = np.array([0.0, -1.0, 0.0])
    for chords in (Chords(points, faces), Chords(points, faces[:, ::-1])):  # either orientation
        assert chords.inside(np.array([3.0, 0.5, 0.0]), toward_axis, reach=3.0) is True
        # a pivot outside the limb: the line toward the limb's middle enters it first
        assert chords.inside(np.array([3.0, 1.4, 0.0]), toward_axis, reach=3.0) is False
        # nothing crossed within reach: unknown
        assert chords.inside(np.array([3.0, 5.0, 0.0]), toward_axis, reach=2.0) is None
def test_a_line_test_finds_every_face_the_line_crosses_within_reach():
    from kinskel.joints import Chords
    # the caps' fans (under 1% of the faces) are ten times longer than the rings' faces: offered to
    # every line (kinskel.joints._LARGE_FACES), the rings' faces hashed in cubes of their size
    points, faces = _closed_tube(rings=121)
    chords = Chords(points, faces)
    a, b, c = (points[faces[:, k]] for k in range(3))
    e1, e2 = b - a, c - a
    rng = np.random.default_rng(2)
    for _ in range(60):
        point = rng.uniform([-0.5, -1.5, -1.5], [6.5, 1.5, 1.5])
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        reach = float(rng.uniform(0.3, 4.0))
        # Moller-Trumbore on every face
        p = np.cross(direction, e2)
        det = np.einsum("ij,ij->i", e1, p)
        s = point - a
        q = np.cross(s, e1)
        u, v, t = (np.einsum("ij,ij->i", s, p) / det, (q @ direction) / det,
                   np.einsum("ij,ij->i", e2, q) / det)
        crossed = (u >= 0) & (v >= 0) & (u + v <= 1) & (np.abs(t) <= reach)
        found, found_faces = chords._crossings(point, direction, reach)
        assert {tuple(f) for f in faces[crossed].tolist()} <= {tuple(f) for f in found_faces.tolist()}
        assert np.all(np.isin(np.round(t[crossed], 9), np.round(found, 9)))


def test_a_line_query_answers_alike_with_or_without_the_grids_start_table():
    from kinskel.joints import Chords
    # a grid with more cubes than a few per face finds a cube's faces by searching (no start table)
    points, faces = _closed_tube(rings=121)
    table, search = Chords(points, faces), Chords(points, faces)
    search._cube_start = None
    rng = np.random.default_rng(3)
    across = np.array([0.0, 0.0, 1.0])
    for _ in range(20):
        lines = rng.uniform([-1.0, -1.5, -1.5], [7.0, 1.5, 1.5], size=(6, 3))
        reach = rng.uniform(0.3, 4.0, size=6)
        assert table.spans(lines, across, reach) == search.spans(lines, across, reach)
    assert table.spans(np.zeros((0, 3)), across, 1.0) == []


def test_refine_joints_reuses_the_centres_of_unchanged_nodes(monkeypatch):
    from kinskel.joints import LimbAnchors, RigidFits, refine_joints
    anim = synth.generate("snake", faces=3000, frames=8, seed=0)
    result = kinskel.extract(anim.vertices, anim.faces)
    args = (result.skeleton, result.segments, anim.vertices, result.f)
    fits = RigidFits(anim.vertices)
    first = refine_joints(*args, fits=fits)
    calls = []
    centre = LimbAnchors._centre
    monkeypatch.setattr(LimbAnchors, "_centre", lambda self, *a, **k: calls.append(1) or centre(self, *a, **k))
    for node in first.motion_nodes:  # the answers are copies: changing them changes no later answer
        if node.joint_positions is not None:
            node.joint_positions[:] = np.nan
    again = refine_joints(*args, fits=fits)
    assert not calls  # every node's centre was remembered
    fresh = refine_joints(*args)
    assert calls
    for a, b in zip(again.motion_nodes, fresh.motion_nodes):
        assert (a.joint_positions is None) == (b.joint_positions is None) and a.bend == b.bend
        if a.joint_positions is not None:
            assert np.array_equal(a.joint_positions, b.joint_positions)


def test_a_hinges_axis_stays_free_while_the_fits_noise_could_make_its_wobble():
    from kinskel.joints import free_direction
    from scipy.spatial.transform import Rotation
    T = 20
    angles = np.radians(30.0) * np.sin(np.linspace(0.0, 2 * np.pi, T))
    wobble = np.radians(0.5) * np.cos(np.linspace(0.0, 6 * np.pi, T))  # about an axis across the hinge
    R1 = np.repeat(np.eye(3)[None], T, axis=0)
    R2 = (Rotation.from_rotvec(np.c_[np.zeros(T), np.zeros(T), angles]) *
          Rotation.from_rotvec(np.c_[wobble, np.zeros(T), np.zeros(T)])).as_matrix()
    # without noise the 0.5 degree wobble fixes every direction: a ball joint
    assert free_direction(R1, R2, regularization=1e-4) is None
    # with fits whose rotation error (0.3 degrees a frame) could make that wobble, the hinge's axis is
    # free (z), and the centre keeps its anchor's coordinate there
    axis = free_direction(R1, R2, regularization=1e-4, noise=np.radians(0.3))
    assert axis is not None and abs(axis[2]) > 0.99
    c, _, _ = joint_centre(R1, np.zeros((T, 3)), R2, np.zeros((T, 3)), np.array([0.0, 0.0, 0.7]),
                           regularization=1e-4, noise=np.radians(0.3))
    np.testing.assert_allclose(c, [0.0, 0.0, 0.7], atol=1e-9)


def _elliptic_tube(ring: int, rows: int):
    """Vertices (ring * rows, 3) of a tube of semi-axes 1 and 0.5 along z in [-1, 1], and f: z
    tilted a little across the tube (a level of f runs slightly askew of the rings)."""
    angle = np.linspace(0.0, 2 * np.pi, ring, endpoint=False)
    z = np.linspace(-1.0, 1.0, rows)
    x, y = np.cos(angle)[None, :].repeat(rows, 0), 0.5 * np.sin(angle)[None, :].repeat(rows, 0)
    V = np.stack([x, y, z[:, None].repeat(ring, 1)], axis=-1).reshape(-1, 3)
    return V, V[:, 2] + 0.02 * V[:, 0]


def test_a_contour_radius_does_not_shrink_to_the_nearest_vertices_on_a_finer_mesh():
    """The 24 vertices nearest a level are a strip round the tube on a coarse mesh, but a part of one
    ring's way round on a fine one (the far side of an elliptic section is left out): measured on a band
    of f a quarter of a radius wide, the radius is the same at 16x the vertices."""
    from types import SimpleNamespace

    from kinskel.joints import _contour_radius

    radii = []
    for ring, rows in ((24, 41), (96, 161)):
        V, f = _elliptic_tube(ring, rows)
        node = SimpleNamespace(f=0.0, positions=np.zeros((1, 3)))
        segments = np.zeros(len(V), dtype=np.int64)
        radii.append(_contour_radius(node, np.array([0]), 1, segments, V, f, 12))
    mean_round = float(np.mean(np.hypot(np.cos(np.linspace(0, 2 * np.pi, 1000)),
                                        0.5 * np.sin(np.linspace(0, 2 * np.pi, 1000)))))
    assert radii[0] == pytest.approx(mean_round, rel=0.03)
    assert radii[1] == pytest.approx(radii[0], rel=0.02)


@pytest.mark.parametrize("seed", [8, 58])
def test_wide_blends_joints_are_fitted_on_the_vertices_nearer_them(seed):
    # inverse-distance skin weights drag a short segment's surface toward the next joint's bones: the
    # parts fitted on the vertices nearer each joint than any other place the joints closer
    from kinskel.joints import refine_joints
    anim = synth.generate_random(seed, faces=6000, frames=12)
    assert anim.params["skinning"] == "wide"
    result = kinskel.extract(anim.vertices, anim.faces)
    errors = []
    for nearest in (False, True):
        skeleton = refine_joints(result.skeleton, result.segments, anim.vertices, result.f, faces=anim.faces,
                                 nearest=nearest)
        scores = evaluate(skeleton, anim).joint_positions
        errors.append((scores.matched, scores.mean_distance_error))
    assert errors[1][0] >= errors[0][0] and errors[1][1] < 0.7 * errors[0][1]


def test_a_limb_roots_chord_is_bounded_by_the_limb_not_its_wider_contour():
    # tuning seed 25: limb1_0's contour takes in some of the body (its radius is 2.4 times the limb's),
    # and the hinge axis's chord within 2 contour radii ran through the blend into the body: its
    # middle lay 3.0% of the height from the joint along the axis; bounded by the limb's own radius
    # the chord is refused and the bones place the joint (0.4%)
    anim = synth.generate_random(25, frames=20)
    result = kinskel.extract(anim.vertices, anim.faces)
    scores = evaluate(result.skeleton, anim).joint_positions
    root = next(joint for joint in scores.joints if joint.name == "limb1_0")
    assert root.node is not None and root.distance_error < 1.0


def _turning(rng, frames, angle, axis=None):
    """(R (T, 3, 3), t (T, 3)): rotations by up to ``angle`` radians about ``axis`` (random ones if None)
    and random translations."""
    R = np.empty((frames, 3, 3))
    for k in range(frames):
        a = rng.normal(size=3) if axis is None else np.asarray(axis, dtype=float)
        a /= np.linalg.norm(a)
        K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
        phi = angle * rng.uniform(-1, 1)
        R[k] = np.eye(3) + np.sin(phi) * K + (1 - np.cos(phi)) * K @ K
    return R, rng.normal(size=(frames, 3))


@pytest.mark.parametrize("case", ["general", "hinge", "rigid", "still"])
def test_least_disagreement_bounds_every_centre(case):
    # the bound that lets a losing fit skip its centre: never above centre_disagreement at any centre
    # within its reach, for general motions, a hinge (a free axis), an exact pivot and parts that do
    # not move apart at all (disagreements of rounding size)
    rng = np.random.default_rng(7)
    frames = 20
    if case == "general":
        (R1, t1), (R2, t2) = _turning(rng, frames, 0.5), _turning(rng, frames, 0.5)
    else:
        R1, t1 = _turning(rng, frames, 0.4, axis=[0, 0, 1] if case == "hinge" else None)
        R2 = np.repeat(np.eye(3)[None], frames, axis=0) if case != "still" else R1.copy()
        pivot = np.array([0.3, -1.2, 2.0])
        t2 = t1 + np.einsum("tij,j->ti", R1 - R2, pivot)  # both carry the pivot to one place
        if case == "still":
            t2 = t1.copy()
    for c in [np.zeros(3), np.array([0.3, -1.2, 2.0]), rng.normal(size=3) * 3, np.array([0.3, -1.2, 7.5])]:
        assert least_disagreement(R1, t1, R2, t2, float(np.linalg.norm(c))) <= centre_disagreement(R1, t1, R2, t2, c)
    if case == "general":  # and it is the least: no centre does better than the least-squares one
        A, b = (R1 - R2).reshape(-1, 3), (t2 - t1).reshape(-1)
        best = np.linalg.lstsq(A, b, rcond=None)[0]
        assert centre_disagreement(R1, t1, R2, t2, best) == pytest.approx(
            least_disagreement(R1, t1, R2, t2, float(np.linalg.norm(best))), rel=1e-6)


def test_skipping_the_centres_that_least_disagreement_rules_out_changes_no_skeleton(monkeypatch):
    # the bound only spares the centres whose fit must lose: with it never ruling anything out (every
    # centre placed and weighed, as before the bound) the skeleton is the same to the bit (review17)
    import warnings

    from kinskel import articulations, joints

    animal = synth.generate("humanoid", faces=2000, frames=8, seed=2)
    calls = []
    bound = joints.RigidFits.least_disagreement
    monkeypatch.setattr(joints.RigidFits, "least_disagreement",
                        lambda self, *args: calls.append(1) or bound(self, *args))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        skipping = kinskel.extract(animal.vertices, animal.faces).skeleton
        monkeypatch.setattr(joints.RigidFits, "least_disagreement", lambda self, *args: -np.inf)
        monkeypatch.setattr(articulations, "least_disagreement", lambda *args: -np.inf)
        placing = kinskel.extract(animal.vertices, animal.faces).skeleton
    assert calls  # the bound was asked
    assert len(skipping.nodes) == len(placing.nodes)
    for a, b in zip(skipping.nodes, placing.nodes):
        assert np.array_equal(a.positions, b.positions)
        assert (a.joint_positions is None) == (b.joint_positions is None)
        if a.joint_positions is not None:
            assert np.array_equal(a.joint_positions, b.joint_positions)
