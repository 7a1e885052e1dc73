"""An animated GIF of the sequence with its skeleton."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .camera import widest_side_view
from .figures import DPI, draw_skeleton, face_labels
from .surface import Scene

__all__ = ["render_movie"]


def render_movie(path, animation, result, fps: float = 12.0, width_px: int = 640,
                 max_frames: int = 200, progress=None) -> Path:
    """Write an animated GIF of every frame: the surface coloured by segment, translucent, with the
    skeleton where it is in that frame.

    Parameters
    ----------
    path : path of the .gif to write
    animation : Animation
    result : ExtractionResult (or anything with ``segments`` and ``skeleton``)
    fps : float, frames per second of the GIF
    width_px : int, width of the picture
    max_frames : int, longer sequences are subsampled evenly to this many frames
    progress : callable(done, total), optional

    Returns
    -------
    Path
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from PIL import Image

    from ..exchange.colors import segment_colors

    path = Path(path)
    view = widest_side_view(animation.vertices[0][np.unique(animation.faces)])
    frames = np.arange(animation.n_frames)
    if len(frames) > max_frames:
        frames = np.unique(np.round(np.linspace(0, animation.n_frames - 1, max_frames)).astype(int))
    screen = view.project(animation.vertices[frames].reshape(-1, 3))[:, :2]
    lo, hi = screen.min(axis=0), screen.max(axis=0)
    extent = np.maximum(hi - lo, 1e-12)
    width_in = width_px / DPI
    height_in = width_in * float(np.clip(extent[1] / extent[0], 0.3, 3.0)) + 0.3
    fig = Figure(figsize=(width_in, height_in), dpi=DPI)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0 - 0.3 / height_in))
    face_rgb = segment_colors(face_labels(np.asarray(result.segments, dtype=np.int64),
                                          np.asarray(animation.faces))) / 255.0
    skeleton = result.skeleton
    positions = skeleton.positions if skeleton.nodes else None
    images = []
    label = fig.text(0.5, 1.0 - 0.15 / height_in, "", ha="center", va="center", fontsize=11)
    for k, t in enumerate(frames):
        ax.cla()
        scene = Scene(view, animation.vertices[t], animation.faces)
        scene.setup_axes(ax, lo=lo, hi=hi)
        scene.draw_mesh(ax, face_rgb, alpha=0.45)
        if positions is not None:
            draw_skeleton(ax, scene, positions[t], skeleton.edges, skeleton.kinds, scale=0.8)
        label.set_text(f"frame {t} / {animation.n_frames - 1}")
        canvas.draw()
        rgba = np.asarray(canvas.buffer_rgba())
        images.append(Image.fromarray(rgba[:, :, :3].copy()).quantize(colors=255, method=Image.MEDIANCUT))
        if progress is not None:
            progress(k + 1, len(frames))
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(round(1000 / fps)),
                   loop=0, optimize=False, disposal=1)
    return path
