"""The rig: hierarchy, bone motion and skin weights from a kinematic skeleton, and skinning with it."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..animation import as_animation
from .._fits import kabsch_rotations
from ..geometry import face_areas, translation_matrices
from ..geometry import linear_blend_skinning as skin
from .bones import bone_names, rest_orientations
from .chain import chain_transforms, joint_centres
from .hierarchy import bone_hierarchy
from .newton import newton_chain
from .joint import joint_chain
from .motion import (frame_sums, local_rotations, refit_transforms, rigid_fit, segment_moments,
                     skinning_moments, track_rows)
from .weights import (MAX_INFLUENCES, OFFERED, diffused_weights_at, over_relaxed_rows, refine_weights,
                      rechosen_weights, top_influences)

__all__ = ["Rig", "build_rig", "reconstruction_error", "skin", "translation_matrices", "vertex_areas"]

CHAIN_SWEEPS = 3
"""Most Gauss-Newton steps per frame and chain-motion update (see ``sweeps`` of :func:`build_rig`): the
weights change after every round, so settling each update closer gains nothing (chosen on the Horse and
the Cat: 10 steps give 0.1114 and 0.2643% RMS, 3 steps 0.1104 and 0.2618%, in half the time)."""

FREE_ROUNDS = 8
"""Rounds of the free fit (the default for free bones, and the chain fit's start)."""

CHAIN_ROUNDS = 14
"""Most rounds of the chain fit (see ``iterations`` of :func:`build_rig`), each round a pass over the
vertices (the weights) plus a joint step of the chain's rotations and pivots and rotation steps, on the
moments. The alternation of weights and motion still gains 0.5-1% per round after 18 on the Horse, the
Cat, samba and CesiumMan, but with the joint steps (:mod:`kinskel.rig.joint`) 18 rounds reach a lower
RMS than 23-30 rounds of the alternating rotation and pivot fits did. With the motion stepped past each
update (:data:`MOTION_OVER`), 14 rounds fit as well as 18 did without (RMS % of the diagonal, 18 before
-> 18 / 16 / 14 / 13 now: Horse 0.0970 -> 0.0925 / 0.0941 / 0.0963 / 0.0972, CesiumMan 0.0740 -> 0.0646 /
0.0660 / 0.0675 / 0.0683) in 0.72-0.81 of the rig's CPU (in one process, alternated); samba's and crane's
staged schedule (:data:`MID_STRIDE`) does not use it. An animation too short for the frame sample runs
:data:`UNSAMPLED_ROUNDS`."""

UNSAMPLED_ROUNDS = 20
"""Most rounds of the chain fit of an animation too short for the frame sample (:data:`SAMPLE_FRAMES`):
with every other round's re-choice left out (:data:`ALTERNATE_RECHOICE`), the re-choice being such a
fit's dearest part, 20 of its rounds cost less than the 18 that all re-chose (Cat and the creatures,
rig CPU x0.73-0.88) and fit better (Cat 0.2275 -> 0.2241% RMS, quadruped 0.01254 -> 0.01247, ring
0.00692 -> 0.00685 at 18 -> 20). On a sampled capture the two more rounds would fit all frames, whose
motion steps cost more than the halved re-choices save (samba's rig 6-13% more CPU with 20, for 0.504
-> 0.497). With the motion stepped on (:data:`MOTION_OVER`), fewer rounds fit as well as 20 did without
(20 before -> 20 / 18 / 16 / 14 now: Cat 0.2214 -> 0.2110 / 0.2125 / 0.2147 / 0.2188, hand 0.00862 ->
0.00780 / 0.00794 / 0.00815 / 0.00835, humanoid 0.00697 -> 0.00643 / 0.00651 / 0.00660 / 0.00673,
quadruped 0.01251 -> 0.01215 / 0.01218 / 0.01225 / 0.01235, ring 0.00686 -> 0.00662 / 0.00667 / 0.00673
/ 0.00683, in 0.67-0.83 of the rig's CPU at 14), but a rig with helper bones places them on the first
fit's residual, and at 14 or 16 rounds the generated humanoid's skirt held 0.79 of its helpers' vertices
(test_rig_helpers, 0.8 wanted): kept at 20."""

ALTERNATE_RECHOICE = True
"""Every other round of the skeleton rig's chain fit refits the weights on the influences they
have, over-relaxed as a re-choice's are, instead of re-choosing them (``alternate`` of :func:`_fit_chain`;
the sampled rounds did so before). The re-choice is the round's dearest part on every case (the wide
fit of 16 offered bones per vertex, its cost independent of the frames: a third of the rig's CPU on the
real captures, three fifths on the generated creatures), and its influences change little from a round
to the next. Against 18 rounds that all re-chose (RMS % of the diagonal, 18 rounds on the sampled
captures, :data:`UNSAMPLED_ROUNDS` on the others): Horse 0.09991 -> 0.09978, Cat 0.2314 -> 0.2241, samba
0.5029 -> 0.5043, crane 0.4423 -> 0.4425, CesiumMan 0.06788 -> 0.06768, hand 0.00867 -> 0.00860,
humanoid 0.00717 -> 0.00707, quadruped 0.01240 -> 0.01247, snake 0.01618 -> 0.01619, ring 0.00680 ->
0.00685. Without the over-relaxation in the refit rounds, 18 rounds: 0.7-3.6% worse on all but the Cat."""

MIN_ROUNDS = 12
"""Rounds of the chain fit before its convergence test (``tolerance`` of :func:`build_rig`) may stop it:
a round's gain wanders, and a test alone stops a slow, steady descent long before it has settled (it
stops crane after 13 rounds, the other real captures go on to :data:`CHAIN_ROUNDS`)."""

OVER_RELAXATION = 0.7
"""How far the chain fit's weight updates step past the fit, from round :data:`OVER_START` on (``w +
0.7 (w - w_old)`` where a vertex keeps its bones; :func:`kinskel.rig.weights.rechosen_weights`). From
the first round, the rounds to the RMS that 30 plain rounds reach: Horse 23, samba 25, crane 23,
CesiumMan 25 (the Cat's 10 poses gained nothing); 1.0 converged no faster, 1.5 diverged (samba 0.67%
RMS after 30). Measured with the alternating rotation and pivot fits (before :mod:`kinskel.rig.joint`;
with the joint steps, 1.0 and 16 rounds were no faster than 0.7 and 18 under load, and the Cat 1.5% worse):
with :data:`MIN_ROUNDS` 22 and a tolerance of 0.6%, the Horse, samba and crane stop
after 23 rounds (RMS +0.5%, -0.2%, +0.2% against 30 plain rounds, in 19-25% less CPU time) while the
Cat and CesiumMan, which still gain 0.7-1% a round, go on to 30 (RMS -1.3% and -2.9%); the generated
quadruped stops after 24 (its bones' rotations 0.67 deg off the truth on average, 10.9 at worst,
against 0.66 and 10.8)."""

OVER_START = 4
"""The first round of over-relaxed weights: from the first, the generated ring's weights settled
elsewhere (0.0070% RMS after 30 rounds against 0.0068, its bones' rotations 0.19 deg off the truth on
average against 0.15); from the fifth it matches the plain fit (0.0068%, 0.15 deg)."""

JOINT_RIDGE = 1e-5
"""The pivots' pull toward where they are in the chain fit's joint steps (``ridge`` of
:func:`kinskel.rig.joint.joint_chain`, in units of ``n T``): a step-length limit only, as it pulls toward
the pivots of the last step. The alternation of rotations and pivots needed :data:`~kinskel.rig.chain.PIVOT_RIDGE`
(1e-3) to keep a pivot from running off between two rotation fits; with both fitted at once, a tenth of
it more than halves the pivots' lag (30 rounds: Horse 0.0995 -> 0.0922% RMS at 1e-5, Cat 0.235 -> 0.212,
samba 0.514 -> 0.496, crane 0.448 -> 0.436, CesiumMan 0.0713 -> 0.0665)."""

SAMPLED_ROUNDS = 10
"""The chain fit's first rounds fit every ``T // SAMPLE_FRAMES``-th frame only, the later ones all frames
(each frame left out starts from its nearest sampled frame's fit, :func:`_carried`): the weights those
rounds settle need a few dozen of a capture's frames, and the sample costs a fraction in the joint and
rotation steps and in the re-choice's products and moments. Against all frames in every round (RMS in %
of the diagonal; CPU of the rig, single thread, medians of interleaved runs at a load of 1-2): samba
(every 7th of 175 frames) 0.5032 -> 0.5002 (4.21 -> 3.10 s), crane 0.4412 -> 0.4420 (2.70 -> 1.87 s),
CesiumMan (every other of 49) 0.06758 -> 0.06766, Horse 0.09970 -> 0.09951; 8 rounds: samba 0.4980,
crane 0.4427, CesiumMan 0.06754, Horse 0.09942; 11 rounds: samba 0.5050, CesiumMan 0.06774. Fitting the
free bones that start the chain on the sample too made samba 2.8% worse and the Horse 2.9%. On the
sample the re-choice of the influences (its cost independent of the frames) comes every other round, the
rounds between refit the weights on the influences they have: CesiumMan's rig 13% less CPU again (in one
process, alternated), RMS samba 0.5002 -> 0.5022, crane 0.4420 -> 0.4423, CesiumMan 0.06766 -> 0.06782,
Horse 0.09951 -> 0.09944."""

SAMPLE_FRAMES = 24
"""Least frames in the chain fit's sample (:data:`SAMPLED_ROUNDS`); a shorter animation is not sampled
(the generated creatures' 24 frames, the Cat's 10). With 8 sampled rounds, 16 (samba's every tenth
frame) made samba's RMS 2% worse (0.513), 12 (every 14th) 1.4% worse (0.510)."""

MID_STRIDE = 2
"""A capture whose chain-fit sample (:data:`SAMPLED_ROUNDS`) takes every 3rd frame or fewer (samba, crane: every 7th
of 175) fits :data:`MID_SAMPLED_ROUNDS` rounds on it, then up to :data:`MID_ROUNDS` on every ``MID_STRIDE``-th frame,
then :data:`MID_FULL_ROUNDS` on all frames. A round on every other frame costs 0.6 of a round on all frames (samba
0.13 against 0.22 s of CPU) and gains as much, once the frames left out start from both their neighbours' fits
(:func:`_carried` with ``blend``: from the nearest one, samba's objective jumped 6.5% on to all frames, 0.4352 ->
0.4637; from both, not at all); the 7th-frame sample's rounds cost 0.06 s but lose part of their gain at the
switch (its weights and pivots fit those 25 frames). 0: the schedule of :data:`SAMPLED_ROUNDS` and
:data:`CHAIN_ROUNDS`, which the first fit of a rig with helper bones keeps: started from the staged fit, whose
bones the lowered anchor lets drift further from their segments, samba's fit with 4 / 8 helpers ended at
0.3810 / 0.3384% RMS against 0.3608 / 0.3277 (0.3667 with 4 helpers and the anchor and over-relaxation
left as they were)."""

MID_SAMPLED_ROUNDS = 8
"""Rounds on the first sample in the schedule of :data:`MID_STRIDE`."""

MID_ROUNDS = 14
"""Most rounds on every :data:`MID_STRIDE`-th frame; the convergence test (two rounds of that stage) may end
them earlier, and the fit then goes on to all frames."""

MID_FULL_ROUNDS = 2
"""Rounds on all frames at the end of the schedule of :data:`MID_STRIDE`."""

MOTION_OVER = 0.7
"""How far every round of a chain fit steps the chain's motion past its update, as the weights' updates are
stepped past theirs (:data:`OVER_RELAXATION`; from round :data:`OVER_START`, not in the last round nor
where the frames change): every bone's world rotation turned on by 0.7 times the turn the update gave it,
the pivots and the root's pivot moved on by 0.7 times their move (:func:`_over_relaxed_motion`). The
weights and the motion each settle within a round, but the pair creeps along a valley (samba: 6 more
motion updates under the same weights gained 0.3%, 3 more re-choices under the same motion 0.1%,
branch samba13e), so main's 8 + 14 + 2 rounds left samba at 0.4473% RMS, where 8 + 60 + 4 rounds reach
0.4242; stepped on, 8 + 40 + 2 reach 0.4073. A round whose objective rose over the last one's (the step
overshot) is not extrapolated, and does not count as converged for the convergence test (without that
guard, 0.8 made samba's objective zig-zag and the staged test move on after 16 rounds: 0.4465). RMS % of
the diagonal, 0 -> 0.6 / 0.7 / 0.8 (without the guard; samba and crane with :data:`MID_OVER_RELAXATION` 0.85):
samba 0.4473 -> 0.4354 / 0.4298 / 0.4310, crane 0.4402 -> 0.4375 / 0.4370 / 0.4363, Horse 0.0970 ->
0.0929 / 0.0925 / 0.0921, CesiumMan 0.0740 -> 0.0648 / 0.0646 / 0.0640, Cat 0.2214 -> 0.2115 / 0.2110 /
0.2109, hand 0.00862 -> 0.00791 / 0.00780 / 0.00774, humanoid 0.00697 -> 0.00648 / 0.00643 / 0.00639,
quadruped 0.01251 -> 0.01221 / 0.01215 / 0.01205, snake 0.01636 -> 0.01605 / 0.01601 / 0.01589, ring
0.00686 -> 0.00665 / 0.00662 / 0.00661. The second fit of a rig with helper bones steps on by as much
(samba 4 / 8 helpers 0.3789 -> 0.3773 / 0.3373 -> 0.3379, Horse 0.0731 -> 0.0690 / 0.0623 -> 0.0584).
0: none."""

MID_ANCHOR = 0.1
"""In the schedule of :data:`MID_STRIDE`, the anchor's share after the first sample (``anchor`` of
:func:`build_rig` times this), whose re-draws (:data:`ANCHOR_REDRAW`) then come only where the frames
change: the anchor holds a bone to its segment while the weights settle, and later holds back the fit of
the dress (samba 10 + 12 + 2 rounds: 0.4422 -> 0.4383% RMS; 0.3 0.4394, 0.03 0.4364, 0 0.4364 with the
over-relaxation below)."""

MID_OVER_RELAXATION = 1.0
""":data:`OVER_RELAXATION` in the schedule of :data:`MID_STRIDE` (samba 10 + 12 + 2 rounds with
:data:`MID_ANCHOR`: 0.7 0.4383, 0.85 0.4362, 0.95 0.4377, 1.0 without the anchor's change 0.4444). With
the motion stepped on too (:data:`MOTION_OVER` 0.6 / 0.7 / 0.8), 8 + 14 + 2 rounds: 0.85 samba -- /
0.4298 / --, 0.95 0.4321 / 0.4288 / 0.4250, 1.0 0.4280 / 0.4241 / 0.4281 (crane 0.4373 / 0.4371 / 0.4362);
the rounds about it with 1.0 and 0.7: 8 + 12 / 13 / 15 / 16 + 2 0.4287 / 0.4261 / 0.4222 / 0.4212, 7 /
9 / 10 + 14 + 2 0.4272 / 0.4341 / 0.4305."""

SCHUR_REFRESH = 4
"""The pivots' reduced matrix (:func:`kinskel.rig.joint.joint_chain`, its dearest part) is formed anew
every this many rounds of the chain fit, and in between kept from the last one (the weights change little
from a round to the next); a step it misleads forms it anew."""

ANCHOR_REDRAW = 2
"""Every this many rounds of the chain fit (from round ``ANCHOR_REDRAW`` on, and where it moves on to all
frames), the anchor of every bone whose segment is not rigid (:data:`NOT_RIGID`) is re-drawn from the
fitted weights: the bone is pulled toward its rigid fit to the vertices it carries most (the largest
weight of each vertex, weighted by its square) instead of to the segment it started from. A segment
that one rigid motion does not explain (samba's dress from the hips to the knees, 2813 vertices) pulled
its bone toward that motion, while the weights hand its vertices to the bones nearby (the root, the
thighs, the toes) and the bone moves what it keeps; the segment's anchor held the bone back. RMS % of
the diagonal, main -> re-drawn anchors (all segments' / only the not-rigid ones'): samba 0.5044 ->
0.4947 / 0.4953, crane 0.4425 -> 0.4419 / 0.4419, Horse 0.0998 -> 0.0961 / 0.0964, Cat 0.2242 ->
0.2211 / 0.2215, CesiumMan 0.06768 -> 0.06741 / 0.06757; on the generated creatures, whose segments
are rigid, re-drawing them all moved the humanoid 0.00707 -> 0.00712 (the hand 0.00860 -> 0.00833);
with the test none of theirs is re-drawn but one 4-vertex segment of the humanoid (0.00704). Every 4
rounds instead of 2: samba 0.4927 (all segments), the humanoid 0.00715. 0: never."""

NOT_RIGID = 0.1
"""A segment is not rigid (:data:`ANCHOR_REDRAW`) when its own rigid fit (the anchor's, vertex weights
the blend's core) leaves an RMS residual over a tenth of the segment's RMS radius at rest: the generated
creatures' segments (rigid by construction, blended at the joints) leave 0.03-0.08 (0.12 on a 4-vertex
segment of the humanoid), the real captures' 0.1-0.5 on most (samba's dress 0.27; crane 20 of 23
segments, the Horse 23 of 51, CesiumMan 10 of 25 are over 0.1)."""

INFLUENCE_REACH = 4
"""How much wider than the skin's blend (in averaging steps, times ``smoothing``) the chain fit looks for
the bones that carry a vertex (:func:`kinskel.rig.weights.rechosen_weights`)."""

HELPER_ROUNDS = 60
"""Rounds of the chain fit with helper bones (started from the skeleton rig's fit) on a capture too short
for its frame sample (:data:`HELPER_SAMPLED_ROUNDS`), all of them: no
convergence test, as a round's gain wanders and the fit with helpers still descends when the test stops
it. On samba (28 bones + 4 / 8 / 16 helpers, % of the diagonal; Dem Bones 0.423 / 0.389 / 0.341): the
test after 22-30 rounds 0.431 / 0.398 / 0.349, 40-50 rounds 0.424 / 0.390 / 0.340, 60 rounds 0.415 /
0.383, 80 rounds 0.411 / 0.379 (at a third more time). The test with a tolerance of 0.2% (up to 80
rounds) stopped early: 0.427 with 4 helpers."""

HELPER_SAMPLED_ROUNDS = 80
"""The fit with helper bones on a capture long enough for its frame sample (:data:`HELPER_SAMPLE_FRAMES`):
its first 80 rounds fit the sample only (every other one refitting the weights without a re-choice, as
the skeleton rig's sampled rounds do), then :data:`HELPER_FULL_ROUNDS` fit all frames (no convergence
test). Against :data:`HELPER_ROUNDS` on all frames (RMS % of the diagonal; branch helperfit13,
docs/history.md): samba with 4 / 16 helpers 0.3826 / 0.3148 -> 0.3781 / 0.3103, crane (1) 0.4207 ->
0.4198, in about half the rig's time. Samba with 4 helpers, sampled + full rounds: 40 + 5 0.3914, 45 +
15 0.3815, 50 + 10 0.3833, 60 + 5 0.3810, 60 + 10 0.3795, 80 + 5 0.3781 (as dear as 60 + 10)."""

HELPER_FULL_ROUNDS = 5
"""Rounds on all frames after :data:`HELPER_SAMPLED_ROUNDS`."""

HELPER_SAMPLE_FRAMES = 40
"""Least frames of the sample of the fit with helper bones (every ``T // 40``-th frame; none below 80
frames, which then runs :data:`HELPER_ROUNDS` on all frames). Samba's every 4th frame (44) fits as well
as all; its every 5th (35) made it 0.3817 -> 0.3977% RMS (40 sampled rounds, 20 on all frames), every 7th
(25, the skeleton rig's :data:`SAMPLE_FRAMES`) 0.4032 (30 + 30); the Horse's every other of 49 frames
(8 helpers) 0.0639 -> 0.0654 (30 + 30)."""

PIVOT_MODES = ("determined", "fitted", "centres")
"""``pivots`` of :func:`build_rig`, the chain's rest pivots:

``"determined"`` (default): every pivot starts at the free fit's joint centre and is fitted with the
chain's turns, but moves from its skeleton node's fitted joint centre only along the directions that its
motion relative to its parent determines (:func:`determined_basis`, the test of
:func:`kinskel.joints.joint_centre`): along a hinge's axis, where no turn tells one point from another,
it keeps the extraction's coordinate instead of drifting to lower the error.
``"fitted"``: every direction fitted (the rule before; the pivots lay 2.99% of the height from the true
joints on the random family's tuning seeds, the extraction's fitted centres 0.43%).
``"centres"``: every pivot held at the fitted joint centre, only the turns, the root's motion and the
weights fitted: the joints nearest the true ones, at 1.2-1.7 times the RMS on the real captures (README, "Rig")."""


MIN_SEGMENT_VERTICES = 4
"""A segment with fewer vertices (or flat to a line) takes its parent bone's motion."""


@dataclass
class Rig:
    """A skinned skeleton with the motion of an animation.

    Joints are bones: joint j starts at skeleton node ``heads[j]`` (its pivot), ends at ``tails[j]``, and
    moves the vertices of segment j (see :mod:`kinskel.rig.hierarchy` for the root rule).

    Attributes
    ----------
    joint_names : list of str
    parents : (J,) int64, -1 for the root
    heads, tails : (J,) int64 skeleton node ids
    rest_positions : (J, 3) float64, pivot of every joint in the rest pose (frame 0)
    tail_positions : (J, 3) float64, end of every bone in the rest pose
    transforms : (T, J, 4, 4) float64, rigid motion of every bone from frame 0 (skinning matrices)
    local_rotations : (T, J, 3, 3) float64, rotation of every joint relative to its parent (the root's:
        relative to the world), from the rest pose
    joint_positions : (T, J, 3) float64, every pivot carried by its bone's motion
    indices, weights : (n, 4) int64 / float64 influences (weights >= 0, summing to 1)
    rest_vertices : (n, 3) float64, faces : (m, 3) int64
    times : (T,) float64 seconds
    segments : (n,) int64, the bone that owns every vertex
    rest_orientations : (J, 3, 3) float64, every joint's rest axes in the world (columns X: bend axis,
        Y: along the bone, Z), see :mod:`kinskel.rig.bones`; None: the world axes
    chain : bool, every non-root joint only rotates about a pivot its parent carries
    helpers : int, the last ``helpers`` joints are helper bones (no skeleton edge, see
        :mod:`kinskel.rig.helpers`)
    notes : list of str, what was approximated (loops cut, segments too small to fit)
    timings : dict, seconds per stage
    """

    joint_names: list
    parents: np.ndarray
    heads: np.ndarray
    tails: np.ndarray
    rest_positions: np.ndarray
    tail_positions: np.ndarray
    transforms: np.ndarray
    local_rotations: np.ndarray
    joint_positions: np.ndarray
    indices: np.ndarray
    weights: np.ndarray
    rest_vertices: np.ndarray
    faces: np.ndarray
    times: np.ndarray
    segments: np.ndarray
    root: int = 0
    rest_orientations: np.ndarray | None = None
    chain: bool = False
    helpers: int = 0
    notes: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)

    @property
    def n_joints(self) -> int:
        return len(self.parents)

    @property
    def n_frames(self) -> int:
        return self.transforms.shape[0]

    @property
    def order(self) -> np.ndarray:
        """(J,) joint indices with every parent before its children."""
        order, done = [], np.zeros(self.n_joints, bool)
        while len(order) < self.n_joints:
            ready = np.flatnonzero(~done & ((self.parents < 0) | done[np.maximum(self.parents, 0)]))
            order.extend(ready.tolist())
            done[ready] = True
        return np.asarray(order, dtype=np.int64)

    @property
    def rest_offsets(self) -> np.ndarray:
        """(J, 3) pivot of every joint relative to its parent's pivot (the root's: to the origin)."""
        parent_pos = np.where((self.parents < 0)[:, None], 0.0, self.rest_positions[np.maximum(self.parents, 0)])
        return self.rest_positions - parent_pos

    @property
    def orientations(self) -> np.ndarray:
        """(J, 3, 3) every joint's rest axes in the world (the identity when the rig has none)."""
        if self.rest_orientations is None:
            return np.broadcast_to(np.eye(3), (self.n_joints, 3, 3))
        return self.rest_orientations

    @property
    def joint_frames(self) -> np.ndarray:
        """(J, 4, 4) every joint's rest frame: its axes (:attr:`orientations`) at its pivot."""
        frames = translation_matrices(self.rest_positions)
        frames[:, :3, :3] = self.orientations
        return frames

    @property
    def rest_local_matrices(self) -> np.ndarray:
        """(J, 4, 4) every joint's rest frame relative to its parent's (what a node hierarchy stores)."""
        frames = self.joint_frames
        parent = np.where((self.parents < 0)[:, None, None], np.eye(4), frames[np.maximum(self.parents, 0)])
        return np.linalg.solve(parent, frames)

    @property
    def world_matrices(self) -> np.ndarray:
        """(T, J, 4, 4) world matrix of every joint (its rest frame carried by its bone)."""
        return self.transforms @ self.joint_frames

    @property
    def local_matrices(self) -> np.ndarray:
        """(T, J, 4, 4) every joint's matrix relative to its parent's (what a node hierarchy animates)."""
        return self.local_matrices_of(self.transforms)

    def local_matrices_of(self, transforms: np.ndarray) -> np.ndarray:
        """(T, J, 4, 4) :attr:`local_matrices` of the bone ``transforms`` (T, J, 4, 4) from the rest pose
        (the rig's own motion or a re-posed one)."""
        world = transforms @ self.joint_frames
        parent = np.where((self.parents < 0)[None, :, None, None], np.eye(4),
                          world[:, np.maximum(self.parents, 0)])
        return np.linalg.solve(parent, world)

    def local_motion(self, transforms: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """What a file of the joint hierarchy stores: :meth:`local_matrices_of` ``transforms`` (default
        the rig's own), (T, J, 4, 4), and their rotations (T, J, 3, 3), rigid up to round-off and so made
        orthonormal again (the nearest rotation, by SVD)."""
        local = self.local_matrices_of(self.transforms if transforms is None else transforms)
        U, _, Vt = np.linalg.svd(local[..., :3, :3])
        return local, U @ Vt

    @property
    def children(self) -> list:
        """The child joints of every joint, a list of J lists (in joint order)."""
        children = [[] for _ in range(self.n_joints)]
        for j in np.flatnonzero(self.parents >= 0):  # a loop over joints
            children[self.parents[j]].append(int(j))
        return children

    def skin(self, frames=None) -> np.ndarray:
        """(T, n, 3) the rest mesh skinned by the rig's motion (``frames``: indices or a slice)."""
        transforms = self.transforms if frames is None else self.transforms[frames]
        if transforms.ndim == 3:
            transforms = transforms[None]
        return skin(self.rest_vertices, self.indices, self.weights, transforms)


def vertex_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(n,) a third of the area of the triangles around every vertex (they sum to the surface area)."""
    f = np.asarray(faces, dtype=np.int64)
    return np.bincount(f.ravel(), weights=np.repeat(face_areas(vertices, f) / 3.0, 3), minlength=len(vertices))


def _animation_arrays(animation_or_vertices, faces):
    animation = as_animation(animation_or_vertices, faces)
    return animation, np.asarray(animation.vertices, dtype=np.float64)


def build_rig(animation_or_vertices, faces=None, result=None, *, skeleton=None, segments=None,
              chain: bool = True, refine: bool = True, iterations: int | None = None,
              sweeps: int | None = None, tolerance: float = 6e-3, smoothing: int = 16, ridge: float = 1e-8,
              anchor: float = 1e-2, fps: float = 24.0, helper_bones: int = 0, pivot_pull: float = 0.0,
              pivots: str = "determined") -> Rig:
    """The rig of an animation from its kinematic skeleton.

    Parameters
    ----------
    animation_or_vertices : Animation or (T, n, 3) float
    faces : (m, 3) int, when vertices are given as an array
    result : ExtractionResult (or anything with ``skeleton`` and ``segments``); or give ``skeleton``
        and ``segments`` (n,) directly
    chain : bool
        A kinematic chain (default): the root bone moves rigidly and every other joint only rotates
        about its pivot, which its parent carries (a constant offset in the parent's frame), fitted as
        such (:mod:`kinskel.rig.chain`). False: every bone's own rigid motion (joints may drift from
        their parents; a BVH of the rig drops that drift).
    refine : bool
        Fit the skin weights to the animation by non-negative least squares (on the <= 4 influences of
        the blended segmentation); otherwise keep the blended segmentation.
    iterations : int, optional
        With ``refine``: most rounds of alternating updates of the bone motion and the weights (default 8
        for free bones, :data:`CHAIN_ROUNDS` or :data:`UNSAMPLED_ROUNDS` for the chain, which stops
        earlier, after at least :data:`MIN_ROUNDS`, when two rounds lower the skinning error by less than
        ``tolerance`` each, relative, as every other round refits the weights without a re-choice,
        :data:`ALTERNATE_RECHOICE`). By default a long capture whose sample is every 3rd frame or fewer
        has the chain fit the schedule of :data:`MID_STRIDE` instead (there the test moves the fit on to
        all frames for :data:`MID_FULL_ROUNDS` more rounds), unless ``helper_bones`` is not 0; a given
        ``iterations`` keeps the schedule of :data:`SAMPLED_ROUNDS`.
        Free bones: a rigid Gauss-Seidel pass over the bones against the skinning objective under the
        fitted weights; the chain: a joint step of its rotations and pivots (:mod:`kinskel.rig.joint`),
        then rotation steps (:mod:`kinskel.rig.newton`); with helper bones the chain's second fit runs
        :data:`HELPER_ROUNDS` rounds, all of them (on a capture of 80 frames or more
        :data:`HELPER_SAMPLED_ROUNDS` on a frame sample, then :data:`HELPER_FULL_ROUNDS` on all frames).
        0: the segments' own rigid fits and one weight fit.
    sweeps : int, optional
        Passes over the bones per bone-motion update for free bones (default 1); for the chain, most
        rotation steps per frame and update after the joint step (default 3; a frame stops earlier when
        a step gains nothing), at a cost independent of the number of vertices.
    tolerance : float
        The chain fit's convergence test (see ``iterations``).
    smoothing : int
        Averaging steps of the segment indicators over the mesh graph (width of the blend, in rings).
    ridge : float
        Pull of the least-squares weights toward the blended segmentation, in units of
        ``T * diagonal^2`` (see :func:`kinskel.rig.refine_weights`).
    anchor : float
        Weight of every bone's own segment (its rigid fit to the segment's core) in the bone-motion
        update, relative to the skinning objective: a bone whose vertices the weights hand to its
        neighbours keeps its segment's motion instead of drifting. (With 16 bones offered to the
        re-choice, 3e-3 gives samba and the Horse 0.502 and 0.0976% RMS against 0.511 and 0.0993, but
        the generated quadruped's bones turn less like its true ones: 0.99° mean, 17.9° worst against
        0.67° and 10.9°.)
    fps : float
        Frame rate when the animation has no times.
    pivot_pull : float
        Chain: a pull of every pivot toward its skeleton joint in the fit (moving a pivot by d costs as much
        as every vertex off by ``sqrt(pivot_pull) d`` in every frame; the skeleton rig's fit, not the
        helpers'). 0 (default): the pivots go where the fit takes them, and a pivot far from its bone
        with a small turn acts as a translation of the bone, which the fit keeps descending toward
        (samba after 18 / 60 rounds: 0.502 / 0.444% RMS, a pivot 16.7 / 31.2% of the diagonal from the
        mesh). 1e-5: median / largest distance of a pivot to its skeleton joint, % of the diagonal,
        samba 7.5 / 22.7 -> 4.3 / 15.5 (RMS 0.502 -> 0.505), CesiumMan 4.5 / 33.2 -> 1.3 / 7.0 (0.0678
        -> 0.0728), Horse 2.7 / 11.8 -> 1.1 / 7.7 (0.0994 -> 0.107), Cat 5.0 / 17.6 -> 3.1 / 10.5
        (0.231 -> 0.235), crane 8.1 / 28.9 -> 5.2 / 17.9 (0.442 -> 0.445).
    pivots : {"determined", "fitted", "centres"}
        Chain: how the rest pivots are fitted (:data:`PIVOT_MODES`). ``"determined"`` (default): with the
        turns, but each only along the directions its motion determines (not along a hinge's axis);
        ``"fitted"``: in every direction (a pivot may leave its joint by several % of the height where
        that lowers the error); ``"centres"``: held at the skeleton nodes' fitted joint centres, only the
        turns, the root's motion and the weights fitted (the joints an animator expects, at 1.2-1.7 times
        the RMS; ``pivot_pull`` is then unused, and with helper bones their pivots stay where they were
        placed).
    helper_bones : int or "auto"
        Most helper joints (the last ones, ``helper_1``, ...) to add where the fitted rig's residual is
        largest, then fitted with the rest (:mod:`kinskel.rig.helpers`; 0: none). ``"auto"``: the data
        decides: a segment whose residual beyond the capture's own floor is at least
        :data:`~kinskel.rig.helpers.AUTO_EXCESS` of what a mean skeleton bone explains gets a helper
        per such share, up to :data:`~kinskel.rig.helpers.AUTO_HELPERS` in all (none on a creature
        skinned from its skeleton, and then no second fit; four on samba's dress). ``rig.notes``
        says how many and why. Not 0 (``"auto"`` too, even where it adds none): the first chain fit
        keeps the schedule of :data:`SAMPLED_ROUNDS` (not that of :data:`MID_STRIDE`).

    Returns
    -------
    Rig

    Examples
    --------
    >>> import kinskel, kinskel.rig                                     # doctest: +SKIP
    >>> result = kinskel.extract(anim)                                 # doctest: +SKIP
    >>> rig = kinskel.rig.build_rig(anim, result=result)               # doctest: +SKIP
    >>> kinskel.rig.reconstruction_error(rig, anim.vertices)           # doctest: +SKIP
    """
    _check_count(helper_bones)
    if not np.isfinite(pivot_pull) or pivot_pull < 0:
        raise ValueError(f"pivot_pull must be a finite number >= 0, got {pivot_pull!r}")
    if pivots not in PIVOT_MODES:
        raise ValueError(f"pivots must be one of {', '.join(map(repr, PIVOT_MODES))}, got {pivots!r}")
    clock, timings = time.perf_counter(), {}
    animation, frames = _animation_arrays(animation_or_vertices, faces)
    if result is not None:
        skeleton, segments = result.skeleton, result.segments
    if skeleton is None or segments is None:
        raise ValueError("build_rig needs an extraction result, or a skeleton and segments")
    rest = frames[0]
    hierarchy, segments, node_rest, notes = _hierarchy(skeleton, segments, rest, animation.faces)
    _lap(timings, clock, "hierarchy")
    parts = (animation, rest, frames, notes, smoothing, dict(chain=chain, refine=refine, sweeps=sweeps,
             iterations=iterations, ridge=ridge, anchor=anchor, tolerance=tolerance, pivot_pull=pivot_pull,
             pivots_mode=pivots, staged=isinstance(helper_bones, (int, np.integer)) and helper_bones == 0))
    fitted = _fit(*parts, segments, hierarchy, node_rest[hierarchy.heads], timings)
    hierarchy, segments, fitted, helper_tails = _with_helpers(parts, fitted, segments, hierarchy, helper_bones,
                                                              timings, clock)
    transforms, (indices, weights), pivots = fitted[0], _by_weight(fitted[1], fitted[2]), fitted[3]
    times = animation.times if animation.times is not None else np.arange(len(frames)) / float(fps)
    rig = _assemble(hierarchy, node_rest, pivots, transforms, indices, weights, rest, animation.faces, times,
                    segments, chain, helper_tails)
    rig.notes, rig.timings = notes, timings
    timings["total"] = time.perf_counter() - clock
    return rig


def _fit(animation, rest, frames, notes, smoothing, fit, segments, hierarchy, pivots, timings, prefix="",
         warm=None):
    """The blend, the segments' rigid fits, then the bone motion and weights of :func:`_fit_motion` for the
    bones of ``hierarchy`` (rest ``pivots`` (K, 3)); the stages' seconds go to ``timings`` (``prefix``
    before their names). With ``warm``, the fit of the first bones (transforms (T, S, 4, 4), indices,
    weights (n, 4)), a chain fit starts from it instead (:func:`_warm_chain`). Returns (transforms,
    indices, weights, pivots)."""
    stages, start = {}, time.perf_counter()
    core, transforms, indices, weights, wide, prepared = _start(animation, rest, frames, segments, hierarchy, notes,
                                                                len(hierarchy.parents), smoothing, fit["chain"],
                                                                stages, start)
    if warm is not None and fit["chain"] and fit["refine"] and len(frames) > 1:
        out = _warm_chain(rest, frames, transforms, indices, weights, segments, core, hierarchy, pivots, warm,
                          wide, fit, prepared)
    else:
        out = _fit_motion(rest, frames, transforms, indices, weights, segments, core, hierarchy, pivots,
                          candidates=wide, prepared=prepared, **fit)
    _lap(stages, start, "weights")
    timings.update({prefix + stage: seconds for stage, seconds in stages.items()})
    return out


def _check_count(helper_bones) -> None:
    if isinstance(helper_bones, str) and helper_bones == "auto":
        return
    if not isinstance(helper_bones, (int, np.integer)) or isinstance(helper_bones, bool) or helper_bones < 0:
        raise ValueError(f"helper_bones must be an integer >= 0 or 'auto', got {helper_bones!r}")


def _with_helpers(parts: tuple, fitted: tuple, segments, hierarchy, count, timings: dict, clock: float):
    """Up to ``count`` helper bones placed on the residual of the ``fitted`` rig (transforms, indices,
    weights, pivots; :func:`kinskel.rig.helpers.place_helpers`), then everything fitted again. Returns the
    hierarchy, segments (n,), the new fit and the helpers' rest ends (H, 3) (as given, and no helpers,
    for ``count`` 0 or a single frame, or ``"auto"`` when every segment is rigid)."""
    from ..geometry import linear_blend_skinning
    from . import helpers as helper_module
    from .helpers import extend_hierarchy, own_costs, place_helpers

    animation, rest, frames, notes = parts[:4]
    auto = isinstance(count, str)
    count = helper_module.AUTO_HELPERS if auto else int(count)
    if count == 0 or len(frames) < 2:
        return hierarchy, segments, fitted, np.zeros((0, 3))
    transforms, indices, weights, pivots = fitted
    K = len(hierarchy.parents)
    tracks = track_rows(frames)
    skinned = linear_blend_skinning(rest, indices, weights, transforms)
    residual = np.sum((skinned - frames) ** 2, axis=(0, 2))
    seeds = None
    if auto:
        # the data decides: helpers only on segments whose residual beyond the capture's own floor is a set
        # share of what a skeleton bone explains (the test and why it is safe: kinskel.rig.helpers.AUTO_EXCESS,
        # bone_gain, excess)
        bone = helper_module.bone_gain(rest, frames, tracks, float(residual.sum()), K)
        excesses = helper_module.excess(residual, segments, K)
        count, loose = helper_module.auto_count(excesses, bone)
        largest = float(np.max(excesses)) / bone if bone > 0 else 0.0
        notes.append(f"helper bones (auto): {count}, on {int(loose.sum())} segment(s) not rigid (largest excess "
                     f"{largest:.1e} of a mean bone; a segment is not rigid from {helper_module.AUTO_EXCESS:g})")
        if count == 0:
            _lap(timings, clock, "helpers")
            return hierarchy, segments, fitted, np.zeros((0, 3))
        seeds = loose[segments]
    own = own_costs(rest, tracks, transforms, indices[np.arange(len(rest)), np.argmax(weights, axis=1)])
    helpers = place_helpers(rest, frames, tracks, residual, own, segments, K, animation.edges, count, seeds)
    hierarchy = extend_hierarchy(hierarchy, helpers)
    _lap(timings, clock, "helpers")
    fitted = _fit(*parts, helpers.segments, hierarchy, np.concatenate([pivots, helpers.pivots]), timings,
                  prefix="helpers ", warm=(transforms, indices, weights) if parts[-1]["chain"] else None)
    return hierarchy, helpers.segments, fitted, helpers.tails


def _warm_chain(rest, frames, transforms, blend_indices, blend, segments, core, hierarchy, pivots, warm, wide,
                fit, prepared=None):
    """The chain fit of :func:`_fit_chain` for a hierarchy whose first S bones were fitted already
    (``warm``: their transforms (T, S, 4, 4), indices and weights (n, 4)): those bones start from their
    fit, the others (helpers) from their segments' rigid fits (``transforms``, made a chain), and the
    weights from the fitted ones. Refitted from the blend instead, a rig with helpers was at times worse
    than the rig without them (a humanoid with a swinging flap: 0.0237% RMS with 2 helpers against
    0.0195 with none; from the fit 0.0156); every re-choice fits a vertex no worse than the fit did."""
    S = warm[0].shape[1]
    start = np.array(transforms)
    start[:, :S] = warm[0]
    start = chain_transforms(start, hierarchy.parents, hierarchy.order, pivots)
    options = {key: fit[key] for key in ("sweeps", "ridge", "anchor", "tolerance")}
    if options["sweeps"] is None:
        options["sweeps"] = CHAIN_SWEEPS
    rounds, sampled = HELPER_ROUNDS if fit["iterations"] is None else fit["iterations"], 0
    if fit["iterations"] is None and _frame_sample(len(frames), HELPER_SAMPLE_FRAMES) is not None:
        rounds, sampled = HELPER_SAMPLED_ROUNDS + HELPER_FULL_ROUNDS, HELPER_SAMPLED_ROUNDS
    home = None
    if fit.get("pivots_mode") == "centres":  # held pivots stay where they are
        home = (np.array(pivots), np.inf)
    elif fit.get("pivots_mode") == "determined":  # each moves only along what its motion determines
        home = (np.array(pivots), 0.0, determined_basis(start, hierarchy.parents))
    return _fit_chain(rest, frames, start, blend_indices, blend, segments, core, hierarchy, pivots,
                      iterations=rounds, refine=True, candidates=wide, start=warm[1:], prepared=prepared, home=home,
                      min_rounds=rounds if fit["iterations"] is None else MIN_ROUNDS, sampled_rounds=sampled,
                      sample_frames=HELPER_SAMPLE_FRAMES, motion_over=MOTION_OVER, **options)


def _by_weight(indices: np.ndarray, weights: np.ndarray):
    """(n, k) influences sorted by decreasing weight (unused slots already hold zero weight on
    distinct bones, :func:`top_influences`)."""
    order = np.argsort(-weights, axis=1, kind="stable")
    return np.take_along_axis(indices, order, axis=1), np.take_along_axis(weights, order, axis=1)

def _start(animation, rest, frames, segments, hierarchy, notes, K: int, smoothing: int, chain: bool,
           timings: dict, clock: float):
    """The fit's starting point: the blended segmentation (its core weights, its <= 4 influences per
    vertex), each segment's rigid motion, for the chain the 4x wider blend its weights may reach, and the
    fits' :func:`_prepared` data (None for a single frame), whose segment moments give the rigid fits."""
    # the wide blend continues the skin's averaging steps
    reach = (smoothing, INFLUENCE_REACH * smoothing) if chain else (smoothing,)
    dense, *wide = diffused_weights_at(segments, K, animation.edges, reach)
    _lap(timings, clock, "blend")
    core = dense[np.arange(len(rest)), segments] ** 2  # trust a segment's interior more than its blended rim
    prepared = _prepared(rest, frames, segments, core, K) if len(frames) > 1 else None
    transforms = _segment_motions(rest, frames, segments, core, hierarchy, notes, prepared)
    _lap(timings, clock, "motion")
    indices, weights = top_influences(dense, MAX_INFLUENCES)
    return core, transforms, indices, weights, wide[0] if chain else None, prepared

def _fit_motion(rest, frames, transforms, indices, weights, segments, core, hierarchy, pivots, *, chain, refine,
                sweeps, iterations, ridge, anchor, tolerance, candidates, pivot_pull=0.0, prepared=None,
                pivots_mode="fitted", staged=True):
    """The bone motion and the weights of :func:`build_rig` from the segments' rigid fits ``transforms``
    and the blended ``weights``: free bones, or the chain (started from the free fit's joint centres;
    its influences re-chosen among ``candidates`` (n, K)); ``prepared``: :func:`_prepared`, made here if not
    given; ``staged``: the chain's schedule of :data:`MID_STRIDE` where it applies (False: the one of
    :data:`SAMPLED_ROUNDS`). Returns (transforms, indices, weights, pivots)."""
    if sweeps is None:
        sweeps = CHAIN_SWEEPS if chain else 1
    sampled_rounds, mid = SAMPLED_ROUNDS, 0
    if iterations is None:
        sample = _frame_sample(len(frames))
        iterations = (CHAIN_ROUNDS if sample is not None else UNSAMPLED_ROUNDS) if chain else FREE_ROUNDS
        if chain and staged and sample is not None and MID_STRIDE and sample[1] - sample[0] > MID_STRIDE:
            sampled_rounds, mid = MID_SAMPLED_ROUNDS, MID_STRIDE
            iterations = MID_SAMPLED_ROUNDS + MID_ROUNDS + MID_FULL_ROUNDS
    moving = len(frames) > 1
    home = pivots  # the skeleton's joints, before the free fit's joint centres move them
    if prepared is None and moving and (refine or chain):
        prepared = _prepared(rest, frames, segments, core, transforms.shape[1])
    free = dict(sweeps=1 if chain else sweeps, ridge=ridge, anchor=anchor, prepared=prepared)
    if refine and moving:
        rounds = FREE_ROUNDS if chain else iterations
        transforms, weights = _fit_weights_and_motion(rest, frames, transforms, indices, weights, segments, core,
                                                      hierarchy.order, iterations=rounds, **free)
        if chain and pivots_mode != "centres":
            pivots = joint_centres(transforms, hierarchy.parents, pivots)
    basis = None
    if chain and pivots_mode == "determined" and moving:
        basis = determined_basis(transforms, hierarchy.parents)
        joints = hierarchy.parents >= 0
        pivots = np.array(pivots)
        pivots[joints] = home[joints] + (basis @ (basis.T @ (pivots[joints] - home[joints]).ravel())).reshape(-1, 3)
    if not chain:
        return transforms, indices, weights, pivots
    transforms = chain_transforms(transforms, hierarchy.parents, hierarchy.order, pivots)
    if not moving:
        return transforms, indices, weights, pivots
    return _fit_chain(rest, frames, transforms, indices, weights, segments, core, hierarchy, pivots,
                      iterations=iterations if refine else 0, sweeps=sweeps, ridge=ridge, anchor=anchor,
                      refine=refine, tolerance=tolerance, candidates=candidates, prepared=prepared,
                      sampled_rounds=sampled_rounds, home=(np.array(home), np.inf if pivots_mode == "centres" else pivot_pull, basis),
                      alternate=ALTERNATE_RECHOICE, mid_stride=mid, motion_over=MOTION_OVER)


def determined_basis(transforms: np.ndarray, parents: np.ndarray, regularization: float = 1e-2) -> np.ndarray:
    """(3J, m) orthonormal columns: for every joint (the non-root bones, in order) the directions that its
    motion relative to its parent determines its pivot along, as :func:`kinskel.joints.joint_centre`
    reads them (eigenvectors of ``sum_t D^T D``, ``D = G_parent - G``, of eigenvalue above
    ``regularization`` times the largest): a hinge's axis is not one of them."""
    joints = np.flatnonzero(parents >= 0)
    G = transforms[..., :3, :3]
    D = G[:, parents[joints]] - G[:, joints]                                    # (T, J, 3, 3)
    eig, vec = np.linalg.eigh(np.einsum("tjab,tjac->jbc", D, D))
    columns = []
    for a in range(len(joints)):  # a loop over joints
        keep = eig[a] > regularization * max(float(eig[a, -1]), 1e-300)
        for v in vec[a][:, keep].T:
            column = np.zeros(3 * len(joints))
            column[3 * a:3 * a + 3] = v
            columns.append(column)
    return np.array(columns).T.reshape(3 * len(joints), -1)


def _prepared(rest: np.ndarray, frames: np.ndarray, segments: np.ndarray, core: np.ndarray, K: int) -> tuple:
    """What both fits of :func:`_fit_motion` start from: the tracks (n, T * 3) of the ``frames`` and the
    moments of every segment's own rigid fit (:func:`~kinskel.rig.motion.segment_moments`, vertex weights
    ``core``), made once (on samba the tracks alone are a transpose of 42 MB)."""
    tracks = track_rows(frames)
    return tracks, segment_moments(rest, tracks, segments, core, K)


def _lap(timings: dict, clock: float, stage: str) -> None:
    """Record the seconds of ``stage``: the time since ``clock`` less the stages already recorded."""
    timings[stage] = time.perf_counter() - clock - sum(timings.values())


def _hierarchy(skeleton, segments, rest: np.ndarray, faces: np.ndarray):
    """The bone hierarchy of ``skeleton``, with ``segments`` (n,) relabelled (unlabelled vertices go to
    the root), the rest pivots of the nodes (N, 3) and the notes on loops cut."""
    segments = np.asarray(segments, dtype=np.int64)
    K = len(skeleton.edges)
    labelled = segments >= 0
    areas = np.bincount(segments[labelled], weights=vertex_areas(rest, faces)[labelled], minlength=K)
    node_rest = np.stack([_pivot(node) for node in skeleton.nodes])
    motion = np.array([node.kind == "motion" for node in skeleton.nodes])
    hierarchy = bone_hierarchy(skeleton.edges, areas, motion, node_rest)
    notes = []
    if hierarchy.loop_closures:
        notes.append(f"the skeleton has {len(hierarchy.loop_closures)} loop(s); cut at bone(s) "
                     f"{', '.join(map(str, hierarchy.loop_closures))}, whose tail is shared with another "
                     "bone")
    return hierarchy, np.where(labelled, segments, hierarchy.root), node_rest, notes


def _segment_motions(rest: np.ndarray, frames: np.ndarray, segments: np.ndarray, core: np.ndarray,
                     hierarchy, notes: list, prepared=None) -> np.ndarray:
    """(T, K, 4, 4) every bone's rigid fit to its segment (vertex weights ``core`` (n,)); a segment too
    small or flat to fit takes its parent's motion (noted in ``notes``). With ``prepared``
    (:func:`_prepared`) the fits come from its segment moments (:func:`_moment_fits`)."""
    K = len(hierarchy.parents)
    transforms = np.empty((len(frames), K, 4, 4))
    fitted = _moment_fits(*prepared[1]) if prepared is not None else None
    for j in hierarchy.order:  # a loop over bones, parents first
        members = np.flatnonzero(segments == j)
        flat = True
        if len(members) >= MIN_SEGMENT_VERTICES:
            spread = np.linalg.svd(rest[members] - rest[members].mean(0), compute_uv=False)
            flat = spread[1] <= 1e-6 * max(spread[0], 1e-300)
        if fitted is not None and not flat:
            transforms[:, j] = fitted[:, j]
            continue
        if flat:
            parent = hierarchy.parents[j]
            transforms[:, j] = transforms[:, parent] if parent >= 0 else rigid_fit(rest, frames)
            notes.append(f"bone {j}: segment of {len(members)} vertices too small or flat to fit; it "
                         "follows its parent")
            continue
        transforms[:, j] = rigid_fit(rest[members], frames[:, members], core[members])
    return transforms


def _moment_fits(Q: np.ndarray, A: np.ndarray) -> np.ndarray:
    """(T, K, 4, 4) every segment's weighted rigid fit (Kabsch, as :func:`kinskel.rig.motion.rigid_fit`)
    from its moments (:func:`kinskel.rig.motion.segment_moments`: ``Q`` (K, 4, 4), ``A`` (K, T, 3, 4)):
    the centroids and cross-covariances are sums the moments hold, so the fits need no pass over the
    vertices of their own (on samba the segments' gathered frames and their products were a tenth of
    the rig's time). A segment of zero weight gets garbage, and the caller's flat-segment rule."""
    total = np.maximum(Q[:, 3, 3], 1e-300)
    p0 = Q[:, :3, 3] / total[:, None]                                            # (K, 3)
    q0 = A[..., 3] / total[:, None, None]                                        # (K, T, 3)
    # H[a, b] = sum_i c_i (p_ia - p0_a) y_ib / sum c: the moment less the centroid's share
    H = (np.swapaxes(A[..., :3], -1, -2) - p0[:, None, :, None] * A[:, :, None, :, 3]) / total[:, None, None, None]
    K, T = A.shape[:2]
    R = kabsch_rotations(H.reshape(K * T, 3, 3)).reshape(K, T, 3, 3)
    M = np.zeros((T, K, 4, 4))
    M[..., :3, :3] = np.swapaxes(R, 0, 1)
    M[..., :3, 3] = np.swapaxes(q0 - np.einsum("ktab,kb->kta", R, p0), 0, 1)
    M[..., 3, 3] = 1.0
    return M


def _fit_weights_and_motion(rest, frames, transforms, indices, prior, segments, core, order, *,
                            iterations: int, sweeps: int, ridge: float, anchor: float, prepared=None):
    """Alternate least-squares skin weights (on ``indices`` (n, k), pulled toward ``prior``) and bone
    motion (each bone anchored to its own segment's rigid fit); returns (transforms, weights).
    ``prepared``: :func:`_prepared`, made here if not given."""
    tracks, (own_Q, own_A) = prepared or _prepared(rest, frames, segments, core, transforms.shape[1])
    anchored = (anchor * own_Q, anchor * own_A)
    weights, moments = refine_weights(rest, frames, transforms, indices, prior, ridge=ridge, tracks=tracks,
                                      moments=True)
    for round_ in range(iterations):  # alternate: bone motion under the weights, weights under the motion
        transforms = refit_transforms(rest, frames, transforms, indices, weights, order, sweeps=sweeps,
                                      tracks=tracks, anchor=anchored, moments=moments)
        if round_ == iterations - 1:  # the last weights: no motion update reads their moments
            return transforms, refine_weights(rest, frames, transforms, indices, prior, ridge=ridge, tracks=tracks)
        # the skinning moments of the new weights come from the same pass over the vertices
        weights, moments = refine_weights(rest, frames, transforms, indices, prior, ridge=ridge,
                                          tracks=tracks, moments=True)
    return transforms, weights


def _fit_chain(rest, frames, transforms, indices, prior, segments, core, hierarchy, pivots, *,
               iterations: int, sweeps: int, ridge: float, anchor: float, refine: bool, tolerance: float,
               candidates=None, start=None, prepared=None, min_rounds: int = MIN_ROUNDS, sampled_rounds: int = 0,
               home=None, alternate: bool = False, sample_frames: int = SAMPLE_FRAMES, mid_stride: int = 0,
               motion_over: float = 0.0):
    """:func:`_fit_weights_and_motion` for a chain motion: rounds of the chain's rotations and pivots
    together (:func:`_chain_motion`) and the weights; without ``refine`` the weights stay ``prior``;
    ``start``: the weights to start from (indices, weights (n, 4)) instead of a fit on ``indices``;
    ``prepared``: :func:`_prepared`, made here if not given;
    ``min_rounds``: rounds before the convergence test may stop the fit (``iterations`` or more: none);
    ``sampled_rounds``: the first rounds that fit only a sample of the frames (:func:`_frame_sample`; only
    when the weights are re-chosen among ``candidates`` and the fit has more rounds, and (without
    ``mid_stride``) its test comes later, than these; 0: none), at least ``sample_frames`` of them;
    ``alternate``: every other round refits the weights on their influences instead of re-choosing them
    (:data:`ALTERNATE_RECHOICE`; the sampled rounds do so in any case), and the convergence test compares a
    round with the one two rounds back;
    ``mid_stride``: where the sample's stride is larger, the sampled rounds go on to every ``mid_stride``-th
    frame, then the last :data:`MID_FULL_ROUNDS` of ``iterations`` (or the :data:`MID_FULL_ROUNDS` after
    the convergence test passes on that stage; on the first sample it is not heeded) to all frames, with
    the anchor and over-relaxation of :data:`MID_ANCHOR` and :data:`MID_OVER_RELAXATION` (:data:`MID_STRIDE`);
    0: none;
    ``motion_over``: how far each round's chain motion is stepped past its update (:data:`MOTION_OVER`; 0: not).
    Returns (transforms, indices, weights, pivots)."""
    T, K = transforms.shape[:2]
    tracks, (own_Q, own_A) = prepared or _prepared(rest, frames, segments, core, K)
    anchored = (anchor * own_Q, anchor * own_A)
    sums = (len(rest), frame_sums(frames), np.einsum("tni,tni->t", frames, frames))
    blend = (indices, prior)
    full = (frames, tracks, anchored, sums)
    sample = None
    last_sampled = iterations if mid_stride else min(iterations, min_rounds)  # (a staged test moves on, no stop)
    if refine and candidates is not None and 0 < sampled_rounds < last_sampled:
        sample = _frame_sample(T, sample_frames)
    if sample is not None:
        first, transforms = transforms, transforms[sample]
        frames, tracks, anchored, sums = _sampled(full, sample)
    mid = None  # the second sample (MID_STRIDE)
    if sample is not None and mid_stride and sample[1] - sample[0] > mid_stride:
        mid = np.arange(0, T, mid_stride)
    staged = mid is not None
    relaxation = MID_OVER_RELAXATION if staged else OVER_RELAXATION
    first_switch, end = sampled_rounds, max(iterations, 1)  # end: moved earlier when a staged test passes
    if start is not None:
        indices, weights = start
        moments = skinning_moments(rest, tracks, indices, weights, K)
    elif refine:
        weights, moments = refine_weights(rest, frames, transforms, indices, prior, ridge=ridge, tracks=tracks,
                                          moments=True)
    else:
        weights, moments = prior, skinning_moments(rest, tracks, indices, prior, K)
    history, schur = [], None  # every round's objective
    loose = _not_rigid(full[1], segments, core, own_Q, own_A) if refine and ANCHOR_REDRAW else None
    support = np.full((len(rest), OFFERED * MAX_INFLUENCES), -1, dtype=np.int64)  # the wide fits' last supports
    for round_ in range(max(iterations, 1)):  # alternate: the chain's motion under the weights, then weights
        if round_ >= end:
            break
        switch = sample is not None and round_ == sampled_rounds
        if switch:  # on to all frames, or first to every mid_stride-th
            carried = chain_transforms(_carried(first, transforms, sample, blend=staged), hierarchy.parents,
                                       hierarchy.order, pivots)
            if mid is not None:
                first, sample, sampled_rounds, mid = carried, mid, end - MID_FULL_ROUNDS, None
                frames, tracks, anchored, sums = _sampled(full, sample)
                transforms = carried[sample]
            else:
                frames, tracks, anchored, sums = full
                transforms = carried
            moments = skinning_moments(rest, tracks, indices, weights, K)
            schur, history = None, []  # the test compares rounds on the same frames
        if round_ % SCHUR_REFRESH == 0:
            schur = None
        late = staged and round_ >= first_switch  # the anchor's share lowered, re-drawn only where the frames change
        if (loose is not None and loose.any() and round_ >= ANCHOR_REDRAW and
                ((round_ % ANCHOR_REDRAW == 0 and not late) or switch)):  # borders that follow the weights
            anchored = _drawn_anchors(rest, tracks, indices, weights, loose, (own_Q, own_A), anchor,
                                      None if tracks is full[1] else sample)
        if switch and late:  # (late rounds re-draw only at a switch)
            anchored = (MID_ANCHOR * anchored[0], MID_ANCHOR * anchored[1])
        before = (transforms, pivots)
        transforms, pivots, objective, schur = _chain_motion(transforms, moments, anchored, hierarchy, pivots, sums,
                                                             sweeps, schur, home)
        objective = float(objective.sum())
        span = 2 if alternate else 1  # rounds with and without a re-choice gain unevenly: test a pair of them
        converged = not refine or (round_ >= min_rounds and len(history) >= span and
                                   objective > (1.0 - tolerance) ** span * history[-span])
        overshot = motion_over > 0 and bool(history) and objective > history[-1]
        if overshot:  # the motion stepped past its fit too far: no convergence, and this round as fitted
            converged = False
        if converged and staged and tracks is not full[1]:  # on a sample: on to all frames for the last rounds
            if mid is None and round_ + 1 < sampled_rounds:  # (the first sample's rounds all run)
                sampled_rounds, end = round_ + 1, round_ + 1 + MID_FULL_ROUNDS
        elif converged:
            if refine and candidates is not None:  # the weights fitted to the motion, not stepped past it
                weights = refine_weights(rest, frames, transforms, indices, prior, ridge=ridge, tracks=tracks)
            break
        if motion_over > 0 and OVER_START <= round_ < end - 1 and not switch and not overshot:
            transforms, pivots = _over_relaxed_motion(before, (transforms, pivots), motion_over, hierarchy)
        history.append(objective)
        # the last round's weights are the fit: no motion update follows them
        over = relaxation if OVER_START <= round_ < end - 1 else 0.0
        refit = alternate or (sample is not None and round_ < sampled_rounds)
        if candidates is not None and refit and round_ % 2:
            # a round's re-choice is dear next to its motion: every other one refits the weights (the last
            # round's without their moments, which no motion update reads)
            weights, moments = _refit_round(rest, frames, tracks, transforms, indices, prior, weights, ridge, over,
                                            round_ < end - 1)
        elif candidates is not None:
            # on offer stay the influences the weights use (a re-choice that dropped one would undo part of
            # the last weight fit) and the blend's (each bone its own segment's vertices, which the Cat's
            # 10 poses need): samba 0.535 -> 0.523% RMS, Cat (37 bones) 0.262 -> 0.260 (the blend's alone:
            # the main's rule; the weights' alone: samba 0.528, Cat 0.278)
            kept = (np.concatenate([indices, blend[0]], axis=1), np.concatenate([weights, blend[1]], axis=1))
            indices, prior, weights, moments = rechosen_weights(rest, tracks, transforms, candidates, kept, ridge=ridge,
                                                                previous=(indices, weights), over=over,
                                                                support=support)
        else:
            weights, moments = refine_weights(rest, frames, transforms, indices, prior, ridge=ridge,
                                              tracks=tracks, moments=True)
    return transforms, indices, weights, pivots


def _over_relaxed_motion(before: tuple, after: tuple, beta: float, hierarchy) -> tuple:
    """The chain motion ``after`` (transforms (T, K, 4, 4), pivots (K, 3)) stepped ``beta`` past its change
    from ``before``: every bone's world rotation turned on by ``beta`` times its turn, the root's translation
    and the pivots moved on by ``beta`` times their move, then made a chain again."""
    (M0, p0), (M1, p1) = before, after
    out = np.array(M1)
    out[..., :3, :3] = _turned_on(M0[..., :3, :3], M1[..., :3, :3], beta)
    root = hierarchy.root
    pivots = p1 + beta * (p1 - p0)
    x0 = M0[:, root, :3, :3] @ p0[root] + M0[:, root, :3, 3]   # the root's pivot carried
    x1 = M1[:, root, :3, :3] @ p1[root] + M1[:, root, :3, 3]
    out[:, root, :3, 3] = x1 + beta * (x1 - x0) - out[:, root, :3, :3] @ pivots[root]
    return chain_transforms(out, hierarchy.parents, hierarchy.order, pivots), pivots


_HALF_TURN_SINE = 1e-6
"""The sine of a turn past a quarter circle below which :func:`_turned_on` reads no axis from it (the axis'
error is the rounding, about 1e-16, over it)."""


def _turned_on(R0: np.ndarray, R1: np.ndarray, beta: float) -> np.ndarray:
    """(..., 3, 3) the rotations ``R1`` turned on by ``beta`` times their turn from ``R0``: ``exp(beta log(R1
    R0^T)) R1`` (the turn's angle and axis from its trace and skew part, Rodrigues' formula back; a
    turn under half a circle, as a round's is)."""
    D = R1 @ np.swapaxes(R0, -1, -2)
    w = 0.5 * np.stack([D[..., 2, 1] - D[..., 1, 2], D[..., 0, 2] - D[..., 2, 0], D[..., 1, 0] - D[..., 0, 1]], -1)
    sine = np.linalg.norm(w, axis=-1)
    cosine = 0.5 * (np.trace(D, axis1=-2, axis2=-1) - 1.0)
    # about half a circle the skew part vanishes, and the axis read from it is the rounding over the sine:
    # such a turn is not stepped on (at exactly half a circle 0.7 of it about that axis was arbitrary)
    angle = beta * np.where((cosine < 0.0) & (sine < _HALF_TURN_SINE), 0.0, np.arctan2(sine, cosine))
    axis = w / np.where(sine > 1e-300, sine, 1.0)[..., None]
    K = np.zeros(D.shape)
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -axis[..., 2], axis[..., 1], -axis[..., 0]
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = axis[..., 2], -axis[..., 1], axis[..., 0]
    step = np.eye(3) + np.sin(angle)[..., None, None] * K + (1.0 - np.cos(angle))[..., None, None] * (K @ K)
    return step @ R1


def _not_rigid(tracks, segments, core, Q, A) -> np.ndarray:
    """(K,) bool, the segments whose own rigid fit (their moments ``Q`` (K, 4, 4), ``A`` (K, T, 3, 4), vertex
    weights ``core``; :func:`_moment_fits`) leaves an RMS residual over :data:`NOT_RIGID` of their RMS radius
    at rest (``tracks`` (n, T * 3) give the residual's constant part)."""
    K = len(Q)
    M = _moment_fits(Q, A)[..., :3, :]                                           # (T, K, 3, 4)
    squares = np.bincount(segments, weights=core * np.einsum("ij,ij->i", tracks, tracks), minlength=K)
    residual = (np.einsum("tkab,kbc,tkac->k", M, Q, M) - 2.0 * np.einsum("tkab,ktab->k", M, A) + squares)
    total = np.maximum(Q[:, 3, 3], 1e-300)
    radius = (np.trace(Q[:, :3, :3], axis1=1, axis2=2) - np.einsum("ka,ka->k", Q[:, :3, 3], Q[:, :3, 3]) / total)
    ratio = np.maximum(residual, 0.0) / (len(M) * total) / np.maximum(radius / total, 1e-300)
    return (Q[:, 3, 3] > 0) & (ratio > NOT_RIGID ** 2)


def _drawn_anchors(rest, tracks, indices, weights, loose, own: tuple, anchor: float, sample=None) -> tuple:
    """The chain fit's anchor moments (``anchor`` times (Q (K, 4, 4), A (K, T, 3, 4))) with the bones ``loose``
    (K,) pulled toward their rigid fit to the vertices whose largest weight is theirs (vertex weight its
    square; :data:`ANCHOR_REDRAW`), the others toward their segment's (``own``, on all frames; ``sample``:
    the frames ``tracks`` hold, None for all)."""
    n, K = len(rest), len(loose)
    top = np.argmax(weights, axis=1)
    bone = indices[np.arange(n), top]
    Q, A = segment_moments(rest, tracks, bone, weights[np.arange(n), top] ** 2, K)
    own_Q, own_A = own[0], own[1] if sample is None else own[1][:, sample]
    Q = np.where(loose[:, None, None], Q, own_Q)
    A = np.where(loose[:, None, None, None], A, own_A)
    return anchor * Q, anchor * np.ascontiguousarray(A)


def _refit_round(rest, frames, tracks, transforms, indices, prior, weights, ridge: float, over: float,
                 moments: bool = True):
    """A round's weights without a re-choice (:func:`_fit_chain`): refitted on the ``indices`` they have
    (pulled toward ``prior``), over-relaxed past the last ``weights`` by ``over`` as a re-choice's are
    (:func:`kinskel.rig.weights.over_relaxed_rows`; 0: none). Returns (weights, their moments, or None
    without ``moments``)."""
    if not moments and over <= 0:
        return refine_weights(rest, frames, transforms, indices, prior, ridge=ridge, tracks=tracks), None
    if over <= 0:
        return refine_weights(rest, frames, transforms, indices, prior, ridge=ridge, tracks=tracks, moments=True)
    new = refine_weights(rest, frames, transforms, indices, prior, ridge=ridge, tracks=tracks)
    over_relaxed_rows(np.ascontiguousarray(indices, dtype=np.int64), new,
                      np.ascontiguousarray(weights, dtype=np.float64), over)
    if not moments:
        return new, None
    return new, skinning_moments(rest, tracks, indices, new, transforms.shape[1])  # of the relaxed weights


def _frame_sample(T: int, least: int = SAMPLE_FRAMES) -> np.ndarray | None:
    """(S,) every ``T // least``-th of ``T`` frames, from the first (at least ``least`` of them, by default
    :data:`SAMPLE_FRAMES`), or None when that would not leave out every other frame."""
    stride = T // least
    return np.arange(0, T, stride) if stride >= 2 else None


def _sampled(full: tuple, sample: np.ndarray) -> tuple:
    """The data of the chain fit's rounds (frames (T, n, 3), tracks (n, T * 3), anchor moments (Q (K, 4,
    4), A (K, T, 3, 4)), frame sums (n, (T, 3), (T,))) on the frames ``sample`` (S,) only."""
    frames, tracks, (own_Q, own_A), (n, frame_sums, squares) = full
    sampled_tracks = np.ascontiguousarray(tracks.reshape(len(tracks), -1, 3)[:, sample]).reshape(len(tracks), -1)
    return (frames[sample], sampled_tracks, (own_Q, np.ascontiguousarray(own_A[:, sample])),
            (n, frame_sums[sample], squares[sample]))


def _carried(first: np.ndarray, fitted: np.ndarray, sample: np.ndarray, blend: bool = False) -> np.ndarray:
    """(T, K, 4, 4) the motion ``first`` (T, K, 4, 4) with the frames ``sample`` (S,) replaced by their
    fit ``fitted`` (S, K, 4, 4), and every other frame moved as the fit moved the nearest sampled one
    (``fitted_s first_s^-1 first_t`` per bone); with ``blend``, as it moved the sampled frames on either
    side, weighted by the nearness (the rotations' blend made a rotation again by its polar factor)."""
    frame = np.arange(len(first))
    after = np.minimum(np.searchsorted(sample, frame), len(sample) - 1)
    before = np.maximum(after - 1, 0)
    change = fitted @ np.linalg.inv(first[sample])
    if blend:
        gap = np.maximum(sample[after] - sample[before], 1)
        alpha = np.clip((frame - sample[before]) / gap, 0.0, 1.0)[:, None, None, None]
        out = (1.0 - alpha) * (change[before] @ first) + alpha * (change[after] @ first)
        u, _, vt = np.linalg.svd(out[..., :3, :3])
        u[..., :, 2] *= np.sign(np.linalg.det(u @ vt))[..., None]
        out[..., :3, :3] = u @ vt
        out[..., 3, :] = first[..., 3, :]
    else:
        nearest = np.where(frame - sample[before] < sample[after] - frame, before, after)
        out = change[nearest] @ first
    out[sample] = fitted
    return out


def _chain_motion(transforms, moments, anchored, hierarchy, pivots, sums, sweeps: int, schur, home=None):
    """The chain motion's update under fixed weights: a joint step of its rotations and pivots
    (:func:`kinskel.rig.joint.joint_chain`, with the pivots' reduced matrix ``schur`` of an earlier round,
    or None), then up to ``sweeps`` rotation steps per frame (:func:`kinskel.rig.newton.newton_chain`)
    about the moved pivots. Returns (transforms, pivots, objective (T,), the reduced matrix)."""
    if home is not None and np.isinf(home[1]):  # pivots held at home (``pivots="centres"``): rotations alone
        transforms, objective = newton_chain(transforms, moments, anchored, hierarchy.parents, hierarchy.order,
                                             pivots, sums, steps=sweeps + 1)
        return transforms, pivots, objective, schur
    transforms, pivots, start, schur = joint_chain(transforms, moments, anchored, hierarchy.parents, hierarchy.order,
                                                   pivots, sums, ridge=JOINT_RIDGE, schur=schur, anchored=True,
                                                   home=home)
    transforms, objective = newton_chain(transforms, moments, anchored, hierarchy.parents, hierarchy.order, pivots,
                                         sums, steps=sweeps, start=start)
    return transforms, pivots, objective, schur


def _tail_positions(hierarchy, node_rest: np.ndarray, pivots: np.ndarray) -> np.ndarray:
    """(K, 3) the rest end of every bone: the mean pivot of the bones that start at its tail node (its
    chain's next joints, whose pivots the fit may have moved off the node), else the node itself."""
    tails, heads, parents = hierarchy.tails, hierarchy.heads, hierarchy.parents
    K = len(tails)
    ends = np.zeros((K, 3))
    count = np.zeros(K)
    at_tail = np.flatnonzero((parents >= 0) & (heads == tails[np.maximum(parents, 0)]))
    np.add.at(ends, parents[at_tail], pivots[at_tail])
    np.add.at(count, parents[at_tail], 1.0)
    return np.where(count[:, None] > 0, ends / np.maximum(count, 1.0)[:, None], node_rest[tails])


def _assemble(hierarchy, node_rest, pivots, transforms, indices, weights, rest, faces, times, segments,
              chain: bool, helper_tails: np.ndarray) -> Rig:
    """The :class:`Rig` of a fitted hierarchy: joint names, pivots carried through every frame, local
    rotations; its last ``len(helper_tails)`` bones are helpers (no skeleton node; rest ends (H, 3))."""
    heads, tails = hierarchy.heads, hierarchy.tails
    K = len(heads)
    S = K - len(helper_tails)
    rest_positions = np.asarray(pivots, dtype=np.float64)
    joint_positions = np.einsum("tjab,jb->tja", transforms[..., :3, :],
                                np.append(rest_positions, np.ones((K, 1)), axis=1))
    rotations = local_rotations(transforms[..., :3, :3], hierarchy.parents)
    tail_positions = np.concatenate([_tail_positions(_skeleton_part(hierarchy, S), node_rest, rest_positions[:S]),
                                     helper_tails])
    spine = hierarchy.bodies[:S] == hierarchy.bodies[hierarchy.root]
    names = bone_names(hierarchy.parents[:S], heads[:S], tails[:S], hierarchy.order[hierarchy.order < S], spine,
                       0.5 * (node_rest[heads[:S]] + node_rest[tails[:S]]), rest)
    names += [f"helper_{h + 1}" for h in range(K - S)]
    orientations = rest_orientations(rest_positions, tail_positions, hierarchy.parents, hierarchy.order, rotations)
    return Rig(names, hierarchy.parents.copy(), heads, tails, rest_positions, tail_positions, transforms,
               rotations, joint_positions, indices, weights, rest, faces.copy(),
               np.asarray(times, dtype=np.float64), segments, hierarchy.root, orientations, chain,
               helpers=K - S)


def _skeleton_part(hierarchy, S: int):
    """``hierarchy`` without its helper bones (those from ``S`` on, which come last and have no children)."""
    from .hierarchy import Hierarchy

    return Hierarchy(hierarchy.parents[:S], hierarchy.heads[:S], hierarchy.tails[:S],
                     hierarchy.order[hierarchy.order < S], hierarchy.root)


def _pivot(node) -> np.ndarray:
    """Rest position of a node: the fitted joint centre of a motion node when there is one."""
    if getattr(node, "joint_positions", None) is not None and np.all(np.isfinite(node.joint_positions[0])):
        return np.asarray(node.joint_positions[0], dtype=np.float64)
    return np.asarray(node.positions[0], dtype=np.float64)


def reconstruction_error(rig: Rig, vertices) -> dict:
    """Error of the rig's skinning against an animation, in % of frame 0's bounding-box diagonal.

    Parameters
    ----------
    rig : Rig
    vertices : (T, n, 3) float, the animation the rig was built from (or an Animation)

    Returns
    -------
    dict with ``rms`` (root mean square of the vertex distances over all frames) and ``max``, in % of the
    diagonal, and ``diagonal``
    """
    vertices = np.asarray(getattr(vertices, "vertices", vertices), dtype=np.float64)
    diagonal = float(np.linalg.norm(vertices[0].max(0) - vertices[0].min(0)))
    error = np.linalg.norm(rig.skin() - vertices, axis=-1)
    return {"rms": 100.0 * float(np.sqrt(np.mean(error ** 2))) / diagonal,
            "max": 100.0 * float(error.max()) / diagonal, "diagonal": diagonal}
