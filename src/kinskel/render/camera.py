"""The view: an orthographic camera that sees a shape from its widest side."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["View", "widest_side_view"]


@dataclass
class View:
    """An orthographic camera.

    Attributes
    ----------
    right, up, toward : (3,) float64
        Orthonormal screen axes; ``toward`` points from the shape to the viewer, so a larger
        ``toward . p`` is nearer.
    """

    right: np.ndarray
    up: np.ndarray
    toward: np.ndarray

    @property
    def matrix(self) -> np.ndarray:
        """(3, 3) rows right, up, toward: ``points @ matrix.T`` gives (x, y, depth)."""
        return np.stack([self.right, self.up, self.toward])

    def project(self, points: np.ndarray) -> np.ndarray:
        """(..., 3) world points to (..., 3) screen x, screen y and depth (larger is nearer)."""
        return np.asarray(points, dtype=np.float64) @ self.matrix.T


def widest_side_view(points: np.ndarray, snap_degrees: float = 25.0) -> View:
    """The camera that looks along the axis of least extent of ``points``.

    The axis is the principal axis of least variance, snapped to the nearest coordinate axis when it
    is within ``snap_degrees`` of one (data is usually axis-aligned and a square-on view reads best).
    The screen's up is the world y axis projected on the image plane, unless y is the viewing axis
    itself (a shape lying flat in the x-z plane, seen from above): then up is the longest principal
    axis, so the shape is drawn upright and tall.

    Parameters
    ----------
    points : (n, 3) float

    Returns
    -------
    View
    """
    points = np.asarray(points, dtype=np.float64)
    centred = points - points.mean(axis=0)
    _, vectors = np.linalg.eigh(centred.T @ centred)  # ascending variance
    toward = vectors[:, 0]
    k = int(np.argmax(np.abs(toward)))
    if np.abs(toward[k]) >= np.cos(np.radians(snap_degrees)):
        toward = np.eye(3)[k] * np.sign(toward[k])
    if toward[0] + toward[1] + toward[2] < 0:  # a fixed side, so two runs give the same picture
        toward = -toward
    y = np.array([0.0, 1.0, 0.0])
    up = y - toward * (toward @ y)
    if np.linalg.norm(up) < 0.35:  # y is (nearly) the viewing axis
        up = vectors[:, 2] - toward * (toward @ vectors[:, 2])
        if up @ np.array([0.0, 0.0, -1.0]) < 0:
            up = -up
    up /= np.linalg.norm(up)
    right = np.cross(up, toward)
    return View(right, up, toward)
