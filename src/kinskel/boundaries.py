"""Motion boundaries: contours of f whose mean edge-length deviation is a significant local maximum."""

from __future__ import annotations

import numpy as np
from scipy.signal import find_peaks

from .reeb import ReebGraph

__all__ = ["motion_boundaries"]


def motion_boundaries(reeb: ReebGraph, contour_deviation: np.ndarray, prominence: float = 0.1,
                      ) -> np.ndarray:
    """Contours that locally maximise the mean deviation along their arc (paper section 3.1).

    Along each arc, the contours in order of f form a profile of mean L_d; its local maxima are the
    candidate boundaries. A maximum counts when its topographic prominence (how far the profile must
    descend on both sides before reaching a higher value; scipy.signal.find_peaks) is at least
    ``prominence`` times the range over the whole mesh, both measured on the square root of the contours'
    mean L_d (an RMS length change). Noise on a rigid part
    makes bumps far below that, and the measure does not depend on the units or the frame count.

    Parameters
    ----------
    reeb : ReebGraph
    contour_deviation : (C,) float, mean L_d of every contour of ``reeb``
    prominence : float, fraction of the range of ``contour_deviation`` over live contours

    Returns
    -------
    (B,) int64 contour indices, grouped by arc and in increasing f along each arc
    """
    live = reeb.contour_arc >= 0
    if not live.any():
        return np.zeros(0, dtype=np.int64)
    # L_d is a square of lengths: joints that bend a little score orders of magnitude below those that
    # bend a lot. Its root (an RMS length change) keeps them comparable.
    root = np.sqrt(np.maximum(contour_deviation, 0.0))
    values = root[live]
    spread = float(values.max() - values.min())
    if not np.isfinite(spread) or spread <= 0:
        return np.zeros(0, dtype=np.int64)
    found = []
    for arc in range(len(reeb.arcs)):  # a loop over the few arcs of the graph
        ids = reeb.arc_contours(arc)
        if len(ids) < 3:
            continue
        peaks, _ = find_peaks(root[ids], prominence=prominence * spread)
        found.append(ids[peaks])
    return np.concatenate(found).astype(np.int64) if found else np.zeros(0, dtype=np.int64)
