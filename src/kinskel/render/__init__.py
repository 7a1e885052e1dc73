"""Pictures of an extraction: PNG figures, an animated GIF, and a self-contained WebGL viewer.

All of it runs headless: the figures and the movie are drawn by matplotlib's Agg canvas (shaded
triangles painted back to front, see :mod:`kinskel.render.surface`); the viewer is one HTML file with
its own small WebGL renderer and the data inlined, so it opens without a network.

The names are imported when first used (PEP 562): a result folder's colours (:mod:`.colors`, which
``kinskel extract`` writes) do not make a new process compile the figures' modules.
"""

from __future__ import annotations

from .._lazy import lazy_names

_HOME = {"View": "camera", "widest_side_view": "camera", "Scene": "surface", "level_segments": "levels",
         "render_figures": "figures", "FIGURES": "figures"}

__all__ = ["View", "widest_side_view", "Scene", "level_segments", "render_figures", "FIGURES"]

__getattr__, __dir__ = lazy_names(__name__, _HOME, __all__)
