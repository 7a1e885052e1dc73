"""kinskel._fits: the batched Kabsch rotations agree with the SVD's, reflections and degenerate
matrices included (those go to the SVD)."""

import numpy as np
from scipy.spatial.transform import Rotation

from kinskel._fits import _svd_rotations, batches, kabsch_rotations


def test_rotations_are_the_svds_on_fits_reflections_and_degenerate_matrices():
    rng = np.random.default_rng(7)
    # cross-covariances of noisy rigid fits (det > 0: the polar iteration), of every scale and
    # spread, down to nearly planar point sets
    rest = rng.normal(size=(300, 40, 3)) * np.array([1.0, 0.3, 1e-3]) * 10.0 ** rng.uniform(-3, 3, (300, 1, 1))
    R = Rotation.random(300, random_state=8).as_matrix()
    moving = np.einsum("kij,knj->kni", R, rest) + 1e-3 * rng.normal(size=rest.shape) * np.abs(rest).max()
    P = rest - rest.mean(axis=1, keepdims=True)
    H = np.einsum("kna,knb->kab", P, moving)
    # and the cases left to the SVD: reflections (det < 0), rank-deficient and zero matrices
    H = np.concatenate([H, -H[:20], [np.diag([1.0, 1.0, 0.0]), np.zeros((3, 3)), np.diag([2.0, 1.0, -1.0])]])
    got = kabsch_rotations(H)
    expected = _svd_rotations(H)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(got), 1.0, atol=1e-12)
    assert kabsch_rotations(np.zeros((0, 3, 3))).shape == (0, 3, 3)


def test_batches_group_consecutive_sets_up_to_the_limit():
    assert batches([]) == []
    assert batches([3, 3, 3, 5, 1], limit=6) == [[0, 1], [2], [3, 4]]
    assert batches([10, 2], limit=6) == [[0], [1]]  # a set over the limit is fitted alone
