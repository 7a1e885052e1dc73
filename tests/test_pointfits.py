"""kinskel._pointfits: the robust fits of a point-major animation are those of the general path of
kinskel.joints (the same arithmetic, batches and trimming), to the last bit."""

import numpy as np
from scipy.spatial.transform import Rotation

from kinskel.geometry import point_major
from kinskel.joints import _robust_motions_many


def test_point_major_fits_are_the_general_paths_to_the_last_bit():
    rng = np.random.default_rng(5)
    rest = rng.normal(size=(400, 3))
    R = Rotation.random(12, random_state=6).as_matrix()
    frames = np.einsum("tij,nj->tni", R, rest) + rng.normal(size=(12, 1, 3))
    frames[:, :150] += 0.05 * rng.normal(size=(12, 150, 3))  # a part that does not follow
    frames = frames.astype(np.float32)
    indexes = [np.sort(rng.choice(400, k, replace=False)) for k in (5, 9, 60, 300)] * 50  # 2 batches
    weights = rng.uniform(0.5, 2.0, 400)
    for with_noise in (False, True):
        for w in (None, weights):
            fast = _robust_motions_many(frames[0].astype(np.float64), frames, indexes, with_noise=with_noise,
                                        by_point=point_major(frames), weights=w)
            general = _robust_motions_many(frames[0].astype(np.float64), frames, indexes,
                                           with_noise=with_noise, weights=w)
            assert len(fast) == len(general) == len(indexes)
            for a, b in zip(fast, general):
                assert all(np.array_equal(x, y) for x, y in zip(a, b))
