"""kinskel.boundaries: motion boundaries on the contours of a bending tube."""

import numpy as np
import pytest

from kinskel.boundaries import motion_boundaries
from meshes import bent_tube_reeb


@pytest.fixture(scope="module")
def tube():
    return bent_tube_reeb()[1:]


def test_one_boundary_at_the_bend(tube):
    surface, f, reeb, contour_deviation = tube
    found = motion_boundaries(reeb, contour_deviation, surface.diameter)
    assert len(found) == 1
    assert abs(reeb.contour_f[found[0]] - 2.0) < 0.15  # the bend is at z = 0, f = 2


def test_no_boundary_without_motion(tube):
    surface, f, reeb, contour_deviation = tube
    assert len(motion_boundaries(reeb, np.zeros_like(contour_deviation), surface.diameter)) == 0


def test_arcs_limit_the_search(tube):
    surface, f, reeb, contour_deviation = tube
    assert len(motion_boundaries(reeb, contour_deviation, surface.diameter, arcs=[])) == 0


def test_smoothing_needs_a_diameter(tube):
    surface, f, reeb, contour_deviation = tube
    with pytest.raises(ValueError, match="smoothing"):
        motion_boundaries(reeb, contour_deviation)
    assert len(motion_boundaries(reeb, contour_deviation, smoothing=0.0)) == 1


def test_a_high_prominence_finds_nothing(tube):
    surface, f, reeb, contour_deviation = tube
    assert len(motion_boundaries(reeb, contour_deviation, surface.diameter, prominence=2.0)) == 0


def test_the_noise_floor_does_not_hide_a_weak_bend(tube):
    # noise independent of the motion adds the same variance to every edge's length: every contour's
    # mean L_d rises by one constant. A weak bend (a fifth of the strong one's RMS length change) is
    # still a boundary on top of a floor as high as the strong bend's own L_d; on the root of the
    # raw sums it would stand out by 2% of the range, under the 10% prominence.
    surface, f, reeb, contour_deviation = tube
    weak = 0.04 * contour_deviation.max() * np.exp(-0.5 * ((reeb.contour_f - 3.3) / 0.12) ** 2)
    clean = motion_boundaries(reeb, contour_deviation + weak, surface.diameter)
    assert len(clean) == 2
    assert abs(reeb.contour_f[clean[1]] - 3.3) < 0.15
    noisy = motion_boundaries(reeb, contour_deviation + weak + contour_deviation.max(), surface.diameter)
    assert np.array_equal(noisy, clean)
