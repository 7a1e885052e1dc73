"""Shaded surfaces drawn with matplotlib: projected triangles painted back to front.

A :class:`Scene` holds one frame of a mesh seen through a :class:`~kinskel.render.camera.View`. Its
triangles go into one ``PolyCollection`` sorted by depth (the painter's algorithm) and shaded by
Lambert's law from their normals, which is far faster than ``plot_trisurf`` and needs no 3-D axes.
Lines and points drawn on the surface are kept only where the surface does not hide them, by a coarse
depth buffer of the mesh (:meth:`Scene.visible`).
"""

from __future__ import annotations

import numpy as np

from ..geometry import face_normals
from .camera import View

__all__ = ["Scene", "face_normals", "lambert"]

LIGHT = np.array([-0.35, 0.55, 1.0]) / np.linalg.norm([-0.35, 0.55, 1.0])
"""Light direction in screen coordinates: from the viewer's upper left."""


def lambert(rgb: np.ndarray, normals: np.ndarray, ambient: float = 0.38) -> np.ndarray:
    """(m, 3) colours ``rgb`` (m, 3) in [0, 1] lit two-sidedly along :data:`LIGHT`.

    ``normals`` (m, 3) are in screen coordinates (see :meth:`View.project`).
    """
    diffuse = np.abs(normals @ LIGHT)
    return np.clip(rgb * (ambient + (1.0 - ambient) * diffuse)[:, None], 0.0, 1.0)


class Scene:
    """One frame of a mesh, projected.

    Parameters
    ----------
    view : View
    vertices : (n, 3) float, the frame's vertex positions
    faces : (m, 3) int
    """

    def __init__(self, view: View, vertices: np.ndarray, faces: np.ndarray):
        self.view = view
        self.faces = np.asarray(faces, dtype=np.int64)
        self.screen = view.project(vertices)  # (n, 3): x, y, depth
        self.normals = face_normals(self.screen, self.faces)
        self.face_depth = self.screen[self.faces][:, :, 2].mean(axis=1)
        used = np.zeros(len(self.screen), dtype=bool)
        used[self.faces.ravel()] = True
        self.mean_edge = float(np.linalg.norm(self.screen[self.faces[:, 1]] - self.screen[self.faces[:, 0]],
                                              axis=1).mean()) if len(self.faces) else 1.0
        self.lo = self.screen[used, :2].min(axis=0)
        self.hi = self.screen[used, :2].max(axis=0)
        self._zbuffer = None

    # --- drawing -------------------------------------------------------------------------------
    def draw_mesh(self, ax, face_rgb, alpha: float = 1.0, zorder: float = 1.0, shade: bool = True):
        """Add the shaded triangles to ``ax``; ``face_rgb`` is (m, 3) in [0, 1] or one colour."""
        from matplotlib.collections import PolyCollection  # lazy: slow to import, pictures only

        rgb = np.broadcast_to(np.asarray(face_rgb, dtype=np.float64), (len(self.faces), 3))
        if shade:
            rgb = lambert(rgb, self.normals)
        order = np.argsort(self.face_depth, kind="stable")  # far first
        colors = np.concatenate([rgb[order], np.full((len(order), 1), alpha)], axis=1)
        polygons = self.screen[self.faces[order]][:, :, :2]
        # Opaque triangles get a hairline edge of their own colour, which hides antialiasing seams;
        # translucent ones none (the overlap would draw a wireframe).
        opaque = alpha >= 1.0
        collection = PolyCollection(polygons, facecolors=colors, edgecolors=colors if opaque else "none",
                                    linewidths=0.35 if opaque else 0.0, antialiaseds=True, zorder=zorder)
        ax.add_collection(collection)
        return collection

    def setup_axes(self, ax, margin: float = 0.03, lo=None, hi=None) -> None:
        """Equal aspect, no frame, limits around the mesh (or ``lo``, ``hi``)."""
        lo = self.lo if lo is None else np.asarray(lo)
        hi = self.hi if hi is None else np.asarray(hi)
        pad = margin * float(np.max(hi - lo))
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
        ax.set_aspect("equal")
        ax.set_axis_off()

    # --- visibility ----------------------------------------------------------------------------
    def _depth_buffer(self):
        if self._zbuffer is None:
            cell = max(self.mean_edge, 1e-12)
            shape = np.maximum(np.ceil((self.hi - self.lo) / cell).astype(int) + 1, 1)
            tri = self.screen[self.faces]
            # Samples: the corners, the edge midpoints and the centroid of every triangle.
            samples = np.concatenate([tri, 0.5 * (tri + np.roll(tri, 1, axis=1)),
                                      tri.mean(axis=1, keepdims=True)], axis=1).reshape(-1, 3)
            ij = np.clip(((samples[:, :2] - self.lo) / cell).astype(int), 0, shape - 1)
            zbuf = np.full(tuple(shape), -np.inf)
            np.maximum.at(zbuf, (ij[:, 0], ij[:, 1]), samples[:, 2])
            self._zbuffer = (zbuf, cell, shape)
        return self._zbuffer

    def visible(self, points: np.ndarray, tolerance: float = 2.0) -> np.ndarray:
        """(k,) bool: which world points (k, 3), lying on the surface, the surface does not hide.

        A point is seen when its depth is within ``tolerance`` mean edge lengths of the nearest surface
        in its cell of a depth buffer whose cells are one mean edge wide.
        """
        screen = self.view.project(points).reshape(-1, 3)
        zbuf, cell, shape = self._depth_buffer()
        ij = np.clip(((screen[:, :2] - self.lo) / cell).astype(int), 0, shape - 1)
        # The nearest surface around the point: the max over its cell and the 8 neighbours' cells
        # would hide points at silhouettes; the cell itself is enough at this resolution.
        return screen[:, 2] >= zbuf[ij[:, 0], ij[:, 1]] - tolerance * self.mean_edge

    def project2d(self, points: np.ndarray) -> np.ndarray:
        return self.view.project(points)[..., :2]
