"""The interactive viewer: one self-contained HTML file with the animated mesh and its skeleton.

The page carries its own small WebGL 1 renderer (per-vertex colours, two-sided Lambert shading, orbit
drag, lines and round points for the skeleton: topological nodes blue, fitted joint centres red dots,
motion nodes' contour barycenters red rings) and the data inline as base64, so it opens from disk
with no network. Vertex positions are quantized to 16 bits per coordinate over the bounding box of the
sequence (an error below 1/65535 of its size); long sequences are subsampled to keep the file small.
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

import numpy as np

from ._viewer_page import PAGE
from .camera import widest_side_view
from .colors import scalar_colors, segment_colors
from .figures import joint_centres

__all__ = ["viewer_data", "viewer_html", "write_viewer"]


def _b64(array: np.ndarray) -> str:
    return base64.b64encode(np.ascontiguousarray(array).tobytes()).decode("ascii")


def viewer_data(animation, deviation, segments, skeleton, fps: float = 12.0,
                max_bytes: float = 40e6) -> dict:
    """The JSON document the viewer page reads.

    Parameters
    ----------
    animation : Animation
    deviation : (n,) float, L_d per vertex (shown as sqrt(L_d), clipped at its 99th percentile)
    segments : (n,) int, skeleton edge per vertex
    skeleton : Skeleton; its nodes are drawn through the fitted joint centres where there are some
        (``positions``, see :func:`~kinskel.render.figures.joint_centres`), and the motion nodes'
        contour barycenters (``barycenters``) as rings
    fps : float, playback rate
    max_bytes : float, frames are subsampled evenly so that the positions take at most this much

    Returns
    -------
    dict of plain JSON values (base64 strings for the arrays, little-endian)
    """
    vertices = np.asarray(animation.vertices, dtype=np.float64)
    n_frames, n = vertices.shape[:2]
    per_frame = n * 3 * 2
    keep = max(1, min(n_frames, int(max_bytes // max(per_frame, 1))))
    frames = np.unique(np.round(np.linspace(0, n_frames - 1, keep)).astype(int))
    lo = vertices[frames].reshape(-1, 3).min(axis=0)
    hi = vertices[frames].reshape(-1, 3).max(axis=0)
    step = np.maximum(hi - lo, 1e-30) / 65535.0
    quantized = np.round((vertices[frames] - lo) / step).clip(0, 65535).astype("<u2")
    root = np.sqrt(np.maximum(np.nan_to_num(np.asarray(deviation, dtype=np.float64)), 0.0))
    vmax = float(np.percentile(root, 99.0)) if len(root) else 1.0
    rest = vertices[0][np.unique(animation.faces)]
    view = widest_side_view(rest)
    centre = 0.5 * (vertices[frames].reshape(-1, 3).min(axis=0) + vertices[frames].reshape(-1, 3).max(axis=0))
    radius = float(np.linalg.norm(vertices[frames] - centre, axis=-1).max()) * 1.02 or 1.0
    if skeleton.nodes:
        drawn, fitted = joint_centres(skeleton)
        node_positions = drawn[frames].astype("<f4")
        barycenters = skeleton.positions[frames].astype("<f4")
    else:
        node_positions = barycenters = np.zeros((len(frames), 0, 3), dtype="<f4")
        fitted = np.zeros(0, dtype=bool)
    return {
        "n_vertices": int(n), "n_frames_total": int(n_frames - 1), "frames": frames.tolist(),
        "fps": float(fps), "faces": _b64(np.asarray(animation.faces, dtype="<u4")),
        "positions": _b64(quantized), "lo": lo.tolist(), "step": step.tolist(),
        "colors": {"deviation": _b64(scalar_colors(root, "YlOrRd", 0.0, vmax if vmax > 0 else None)),
                   "segments": _b64(segment_colors(np.asarray(segments, dtype=np.int64)))},
        "skeleton": {"positions": _b64(node_positions), "barycenters": _b64(barycenters),
                     "fitted": [bool(x) for x in fitted], "kinds": [str(k) for k in skeleton.kinds],
                     "edges": np.asarray(skeleton.edges, dtype=int).tolist()},
        "view": view.matrix.ravel().tolist(), "centre": centre.tolist(), "radius": radius,
    }


def viewer_html(data: dict, title: str = "kinskel") -> str:
    """The page for ``data`` (see :func:`viewer_data`)."""
    payload = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")
    return PAGE.replace("__TITLE__", html.escape(title)).replace("__DATA__", payload)


def write_viewer(path, animation, deviation, segments, skeleton, title: str = "kinskel",
                 fps: float = 12.0, max_bytes: float = 40e6) -> Path:
    """Write the viewer of an animation and its skeleton to ``path`` (.html); returns the path.

    Examples
    --------
    >>> import kinskel, kinskel.synth                                          # doctest: +SKIP
    >>> anim = kinskel.synth.generate("snake", faces=3000, frames=6).animation()  # doctest: +SKIP
    >>> r = kinskel.extract(anim)                                              # doctest: +SKIP
    >>> write_viewer("snake.html", anim, r.deviation, r.segments, r.skeleton)  # doctest: +SKIP
    """
    path = Path(path)
    data = viewer_data(animation, deviation, segments, skeleton, fps=fps, max_bytes=max_bytes)
    path.write_text(viewer_html(data, title), encoding="utf-8")
    return path
