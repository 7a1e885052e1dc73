"""Per-vertex colours for meshes written for viewers: segments as distinct colours, fields as colour maps."""

from __future__ import annotations

import numpy as np

from ..errors import InputError

__all__ = ["segment_colors", "scalar_colors", "UNASSIGNED_COLOR"]

UNASSIGNED_COLOR = np.array([160, 160, 160], dtype=np.uint8)
"""Grey, for vertices without a segment (negative label) or without a value (NaN)."""


def _palette(n: int) -> np.ndarray:
    """(n, 3) uint8 distinct colours: matplotlib's tab20 order, then golden-ratio hues."""
    # lazy: matplotlib takes about 0.2 s to import; a .ply with colours needs only its colour maps
    from matplotlib import colormaps
    from matplotlib.colors import hsv_to_rgb

    tab = colormaps["tab10"](np.arange(10))[:, :3]
    tab = np.concatenate([tab, colormaps["tab20"](np.arange(1, 20, 2))[:, :3]])
    if n <= len(tab):
        rgb = tab[:n]
    else:
        k = np.arange(n - len(tab))
        hsv = np.stack([np.mod(0.13 + k * 0.618033988749895, 1.0), 0.55 + 0.35 * (k % 3) / 2,
                        0.95 - 0.25 * ((k // 3) % 2)], axis=1)
        rgb = np.concatenate([tab, hsv_to_rgb(hsv)])
    return np.round(rgb * 255).astype(np.uint8)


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
    from matplotlib import colormaps  # lazy, as in _palette

    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 1:
        raise InputError(f"values must be a 1-d array, got shape {values.shape}")
    try:
        colormap = colormaps[cmap]
    except KeyError:
        raise InputError(f"unknown colour map {cmap!r}") from None
    finite = np.isfinite(values)
    out = np.empty((len(values), 3), dtype=np.uint8)
    out[:] = UNASSIGNED_COLOR
    if finite.any():
        lo = np.min(values[finite]) if vmin is None else vmin
        hi = np.max(values[finite]) if vmax is None else vmax
        scaled = (values[finite] - lo) / (hi - lo) if hi > lo else np.zeros(finite.sum())
        out[finite] = np.round(colormap(np.clip(scaled, 0.0, 1.0))[:, :3] * 255).astype(np.uint8)
    return out
