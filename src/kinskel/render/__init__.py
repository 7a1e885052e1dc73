"""Pictures of an extraction: PNG figures, an animated GIF, and a self-contained WebGL viewer.

All of it runs headless: the figures and the movie are drawn by matplotlib's Agg canvas (shaded
triangles painted back to front, see :mod:`kinskel.render.surface`); the viewer is one HTML file with
its own small WebGL renderer and the data inlined, so it opens without a network.
"""

from .camera import View, widest_side_view
from .figures import FIGURES, render_figures
from .levels import level_segments
from .surface import Scene

__all__ = ["View", "widest_side_view", "Scene", "level_segments", "render_figures", "FIGURES"]
