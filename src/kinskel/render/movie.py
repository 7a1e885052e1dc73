"""A movie of the sequence with its skeleton: an animated GIF, or an MP4 (H.264) through imageio-ffmpeg."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import OutputError
from .camera import widest_side_view
from .colors import segment_colors
from .figures import DPI, draw_frame_skeleton, face_labels, joint_centres
from .surface import Scene

__all__ = ["render_movie", "movie_frames", "require_encoder", "MOVIE_FORMATS"]

MOVIE_FORMATS = ("gif", "mp4")
"""The formats :func:`render_movie` writes; MP4 needs the ``video`` extra (imageio-ffmpeg)."""


def require_encoder(fmt: str) -> None:
    """Fail with a one-line :class:`~kinskel.errors.OutputError` when ``fmt`` cannot be written here."""
    if fmt not in MOVIE_FORMATS:
        raise OutputError(f"unknown movie format {fmt!r}; choose one of {', '.join(MOVIE_FORMATS)}")
    if fmt == "mp4":
        try:
            import imageio_ffmpeg  # noqa: F401 - lazy: optional (the video extra)
        except ImportError:
            raise OutputError("MP4 output needs imageio-ffmpeg: pip install 'kinskel[video]' "
                              "(or write a GIF: --movie-format gif)") from None


def movie_frames(animation, result, width_px: int = 640, max_frames: int = 200):
    """The pictures of the movie, one per frame: the surface coloured by segment, translucent, and the
    skeleton through its fitted joint centres where it is in that frame.

    Yields
    ------
    frame : int, the animation frame
    rgb : (H, W, 3) uint8, the same size for every frame
    count : int, how many frames are yielded in all (longer sequences are subsampled evenly to
        ``max_frames``)
    """
    # lazy: matplotlib takes about 0.2 s to import and only pictures need it
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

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
    centres = joint_centres(skeleton)
    label = fig.text(0.5, 1.0 - 0.15 / height_in, "", ha="center", va="center", fontsize=11)
    for t in frames:
        ax.cla()
        scene = Scene(view, animation.vertices[t], animation.faces)
        scene.setup_axes(ax, lo=lo, hi=hi)
        scene.draw_mesh(ax, face_rgb, alpha=0.45)
        draw_frame_skeleton(ax, scene, skeleton, int(t), scale=0.8, centres=centres)
        label.set_text(f"frame {t} / {animation.n_frames - 1}")
        canvas.draw()
        yield int(t), np.asarray(canvas.buffer_rgba())[:, :, :3].copy(), len(frames)


def render_movie(path, animation, result, fps: float = 12.0, width_px: int = 640,
                 max_frames: int = 200, progress=None, fmt: str | None = None) -> Path:
    """Write a movie of every frame (see :func:`movie_frames`) as an animated GIF or an MP4.

    Parameters
    ----------
    path : path of the file to write
    animation : Animation
    result : ExtractionResult (or anything with ``segments`` and ``skeleton``)
    fps : float, frames per second
    width_px : int, width of the picture
    max_frames : int, longer sequences are subsampled evenly to this many frames
    progress : callable(done, total), optional
    fmt : {"gif", "mp4"}, optional, default from the suffix of ``path`` (GIF unless it is .mp4)

    Returns
    -------
    Path
    """
    path = Path(path)
    fmt = fmt or ("mp4" if path.suffix.lower() == ".mp4" else "gif")
    require_encoder(fmt)
    pictures = movie_frames(animation, result, width_px=width_px, max_frames=max_frames)
    if fmt == "mp4":
        _write_mp4(path, pictures, fps, progress)
    else:
        _write_gif(path, pictures, fps, progress)
    return path


def _write_gif(path: Path, pictures, fps: float, progress) -> None:
    from PIL import Image  # lazy: Pillow (a matplotlib dependency) is needed for GIFs only

    images = []
    for k, (_, rgb, total) in enumerate(pictures):
        images.append(Image.fromarray(rgb).quantize(colors=255, method=Image.Quantize.MEDIANCUT))
        if progress is not None:
            progress(k + 1, total)
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:],
                   duration=int(round(1000 / fps)), loop=0, optimize=False, disposal=1)


def _write_mp4(path: Path, pictures, fps: float, progress, block: int = 16) -> None:
    """H.264 in yuv420p (what every player decodes); the pictures are padded with white to a multiple
    of ``block`` pixels so that the encoder does not rescale them."""
    import imageio_ffmpeg  # lazy: optional (the video extra)

    writer = None
    try:
        for k, (_, rgb, total) in enumerate(pictures):
            h, w = rgb.shape[:2]
            H, W = -(-h // block) * block, -(-w // block) * block
            if writer is None:
                writer = imageio_ffmpeg.write_frames(str(path), (W, H), fps=fps, quality=8,
                                                     macro_block_size=block, ffmpeg_log_level="error",
                                                     output_params=["-movflags", "+faststart"])
                writer.send(None)
            padded = np.full((H, W, 3), 255, dtype=np.uint8)
            padded[:h, :w] = rgb
            writer.send(np.ascontiguousarray(padded))
            if progress is not None:
                progress(k + 1, total)
    finally:
        if writer is not None:
            writer.close()
