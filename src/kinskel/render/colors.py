"""Per-vertex colours for meshes written for viewers: segments as distinct colours, fields as colour maps."""

from __future__ import annotations

import numpy as np

from ..errors import InputError

__all__ = ["segment_colors", "scalar_colors", "UNASSIGNED_COLOR"]

UNASSIGNED_COLOR = np.array([160, 160, 160], dtype=np.uint8)
"""Grey, for vertices without a segment (negative label) or without a value (NaN)."""


_TABLEAU = np.array([[31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189],
                     [140, 86, 75], [227, 119, 194], [127, 127, 127], [188, 189, 34], [23, 190, 207],
                     [174, 199, 232], [255, 187, 120], [152, 223, 138], [255, 152, 150], [197, 176, 213],
                     [196, 156, 148], [247, 182, 210], [199, 199, 199], [219, 219, 141], [158, 218, 229]],
                    dtype=np.uint8)
"""matplotlib's tab10, then the light halves of tab20, as 8-bit RGB: written out so that a .ply with
segment colours does not import matplotlib (about 0.15 s of a ``kinskel extract``)."""


def _palette(n: int) -> np.ndarray:
    """(n, 3) uint8 distinct colours: matplotlib's tab20 order (:data:`_TABLEAU`), then golden-ratio
    hues."""
    if n <= len(_TABLEAU):
        return _TABLEAU[:n].copy()
    k = np.arange(n - len(_TABLEAU))
    hsv = np.stack([np.mod(0.13 + k * 0.618033988749895, 1.0), 0.55 + 0.35 * (k % 3) / 2,
                    0.95 - 0.25 * ((k // 3) % 2)], axis=1)
    return np.concatenate([_TABLEAU, np.round(_hsv_to_rgb(hsv) * 255).astype(np.uint8)])


def _hsv_to_rgb(hsv: np.ndarray) -> np.ndarray:
    """(k, 3) RGB in [0, 1] of the HSV colours ``hsv`` (k, 3) in [0, 1], as matplotlib converts them:
    each of the six sectors of hue takes its channels from v, and the three ramps p, q, t."""
    h, s, v = hsv.T
    sector = (h * 6.0).astype(np.int64)
    f = h * 6.0 - sector
    ramps = np.stack([v, v * (1.0 - s * f), v * (1.0 - s), v * (1.0 - s * (1.0 - f))], axis=1)  # v q p t
    pick = np.array([[0, 3, 2], [1, 0, 2], [2, 0, 3], [2, 1, 0], [3, 2, 0], [0, 2, 1]])[sector % 6]
    rgb = np.take_along_axis(ramps, pick, axis=1)
    return np.where((s == 0)[:, None], v[:, None], rgb)


def segment_colors(labels) -> np.ndarray:
    """A distinct colour for every segment.

    Parameters
    ----------
    labels : (n,) int
        Segment of every vertex (or face); negative means none.

    Returns
    -------
    (n, 3) uint8. Segment k gets the k-th colour of a fixed palette, so the same segment keeps its colour
    across files; unassigned elements are grey (:data:`UNASSIGNED_COLOR`).

    Examples
    --------
    >>> segment_colors([0, 0, 1, -1]).tolist()
    [[31, 119, 180], [31, 119, 180], [255, 127, 14], [160, 160, 160]]
    """
    labels = np.asarray(labels)
    if labels.ndim != 1 or not np.issubdtype(labels.dtype, np.integer):
        raise InputError(f"labels must be a 1-d integer array, got shape {labels.shape}, dtype {labels.dtype}")
    out = np.empty((len(labels), 3), dtype=np.uint8)
    out[:] = UNASSIGNED_COLOR
    assigned = labels >= 0
    if assigned.any():
        out[assigned] = _palette(int(labels.max()) + 1)[labels[assigned]]
    return out


def scalar_colors(values, cmap: str = "viridis", vmin: float | None = None,
                  vmax: float | None = None) -> np.ndarray:
    """A scalar field as colours of a matplotlib colour map.

    Parameters
    ----------
    values : (n,) float
    cmap : str
        A matplotlib colour map name (``viridis``, ``magma``, ``coolwarm``, ...).
    vmin, vmax : float, optional
        The values mapped to the ends of the map (default: the finite minimum and maximum).

    Returns
    -------
    (n, 3) uint8; NaN values are grey.

    Examples
    --------
    >>> scalar_colors([0.0, 1.0]).tolist()
    [[68, 1, 84], [253, 231, 37]]
    """
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 1:
        raise InputError(f"values must be a 1-d array, got shape {values.shape}")
    colormap = _own_colormap(cmap) or _matplotlib_colormap(cmap)
    finite = np.isfinite(values)
    out = np.empty((len(values), 3), dtype=np.uint8)
    out[:] = UNASSIGNED_COLOR
    if finite.any():
        lo = np.min(values[finite]) if vmin is None else vmin
        hi = np.max(values[finite]) if vmax is None else vmax
        scaled = (values[finite] - lo) / (hi - lo) if hi > lo else np.zeros(finite.sum())
        out[finite] = colormap(np.clip(scaled, 0.0, 1.0))
    return out


def _matplotlib_colormap(name: str):
    """The colour map ``name`` of matplotlib, as a function from [0, 1] (k,) to (k, 3) uint8."""
    from matplotlib import colormaps  # lazy: matplotlib takes about 0.15 s to import

    try:
        colormap = colormaps[name]
    except KeyError:
        raise InputError(f"unknown colour map {name!r}") from None
    return lambda x: np.round(colormap(x)[:, :3] * 255).astype(np.uint8)


_ANCHORS = {"Reds": ((1.0, 0.9607843137254902, 0.9411764705882353),
                     (0.996078431372549, 0.8784313725490196, 0.8235294117647058),
                     (0.9882352941176471, 0.7333333333333333, 0.6313725490196078),
                     (0.9882352941176471, 0.5725490196078431, 0.4470588235294118),
                     (0.984313725490196, 0.41568627450980394, 0.2901960784313726),
                     (0.9372549019607843, 0.23137254901960785, 0.17254901960784313),
                     (0.796078431372549, 0.09411764705882353, 0.11372549019607843),
                     (0.6470588235294118, 0.058823529411764705, 0.08235294117647057),
                     (0.403921568627451, 0.0, 0.05098039215686274))}
"""The colour maps that the result folder writes (ColorBrewer's, as matplotlib holds them), made here
without importing matplotlib: a ``kinskel extract`` needs no other."""


def _own_colormap(name: str):
    """The colour map ``name`` of :data:`_ANCHORS` as matplotlib makes and applies it (a 256-entry
    table, linear between evenly spaced anchors; a value x takes entry floor(256 x), the last for 1),
    or None for another name."""
    if name not in _ANCHORS:
        return None
    anchors = np.array(_ANCHORS[name])
    at = np.linspace(0, 1, len(anchors)) * (_LEVELS - 1)
    level = (_LEVELS - 1) * np.linspace(0, 1, _LEVELS)
    below = np.searchsorted(at, level)[1:-1]
    step = ((level[1:-1] - at[below - 1]) / (at[below] - at[below - 1]))[:, None]
    table = np.concatenate([anchors[:1], step * (anchors[below] - anchors[below - 1]) + anchors[below - 1],
                            anchors[-1:]])
    table = np.round(np.clip(table, 0.0, 1.0) * 255).astype(np.uint8)
    return lambda x: table[np.minimum((x * _LEVELS).astype(np.int64), _LEVELS - 1)]


_LEVELS = 256
