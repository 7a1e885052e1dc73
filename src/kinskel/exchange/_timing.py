"""Frame times and rates shared by the rig writers that store a rate rather than times (FBX, USD)."""

from __future__ import annotations

import numpy as np

DEFAULT_FPS = 24.0


def rig_times(rig, transforms: np.ndarray, times=None) -> np.ndarray:
    """(T,) seconds of ``transforms`` (T, J, 4, 4): ``times`` if given, else the rig's own when the frame
    counts agree, else frames at 24 fps (a re-posed motion of another length)."""
    if times is not None:
        return np.asarray(times, dtype=np.float64)
    if len(transforms) == rig.n_frames and rig.times is not None:
        return np.asarray(rig.times, dtype=np.float64)
    return np.arange(len(transforms)) / DEFAULT_FPS


def frame_rate(times) -> float:
    """Frames per second of ``times`` (T,) seconds: 1 / their median step, 24 for one frame. A rate
    within 1e-6 of a whole number is that number (steps of 1/24 s add up to 23.999999999999996)."""
    step = np.diff(np.asarray(times, dtype=np.float64))
    if not len(step) or not np.median(step) > 0:
        return DEFAULT_FPS
    rate = 1.0 / float(np.median(step))
    return float(round(rate)) if abs(rate - round(rate)) < 1e-6 * rate else rate
