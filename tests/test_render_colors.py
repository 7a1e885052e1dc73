"""Colours for viewers: distinct segment colours and colour-mapped fields."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib import colormaps

from kinskel.errors import InputError
from kinskel.render.colors import UNASSIGNED_COLOR, scalar_colors, segment_colors


def test_segments_get_distinct_stable_colours():
    labels = np.r_[np.arange(60), np.arange(60), -1]
    colors = segment_colors(labels)
    assert colors.dtype == np.uint8 and colors.shape == (121, 3)
    assert len({tuple(c) for c in colors[:60]}) == 60  # distinct beyond the 20 tabulated colours
    assert np.array_equal(colors[:60], colors[60:120])
    assert np.array_equal(colors[-1], UNASSIGNED_COLOR)
    assert np.array_equal(segment_colors([3])[0], segment_colors(np.arange(5))[3])  # same k, same colour


def test_segment_palette_is_matplotlibs_without_importing_it():
    from matplotlib.colors import hsv_to_rgb

    from kinskel.render.colors import _palette

    tab = colormaps["tab10"](np.arange(10))[:, :3]
    tab = np.concatenate([tab, colormaps["tab20"](np.arange(1, 20, 2))[:, :3]])
    k = np.arange(280)
    hsv = np.stack([np.mod(0.13 + k * 0.618033988749895, 1.0), 0.55 + 0.35 * (k % 3) / 2,
                    0.95 - 0.25 * ((k // 3) % 2)], axis=1)
    expected = np.round(np.concatenate([tab, hsv_to_rgb(hsv)]) * 255).astype(np.uint8)
    assert np.array_equal(_palette(300), expected) and np.array_equal(_palette(7), expected[:7])


def test_own_colour_maps_are_matplotlibs():
    from kinskel.render.colors import _ANCHORS, _matplotlib_colormap, _own_colormap

    x = np.r_[np.linspace(0, 1, 2049), np.random.default_rng(0).random(1000)]
    for name in _ANCHORS:
        assert np.array_equal(_own_colormap(name)(x), _matplotlib_colormap(name)(x)), name


def test_scalar_colours_follow_the_colour_map():
    values = np.array([0.0, 2.0, 4.0, np.nan])
    colors = scalar_colors(values, cmap="magma")
    expected = np.round(colormaps["magma"]([0.0, 0.5, 1.0])[:, :3] * 255).astype(np.uint8)
    assert np.array_equal(colors[:3], expected) and np.array_equal(colors[3], UNASSIGNED_COLOR)
    clipped = scalar_colors(values, vmin=0.0, vmax=2.0)
    assert np.array_equal(clipped[1], clipped[2])
    assert np.array_equal(scalar_colors(np.ones(3))[0], scalar_colors(np.ones(3))[2])  # constant field


def test_bad_arguments():
    with pytest.raises(InputError, match="unknown colour map"):
        scalar_colors([1.0, 2.0], cmap="no-such-map")
    with pytest.raises(InputError, match="integer"):
        segment_colors([0.5, 1.0])
