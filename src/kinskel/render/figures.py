"""The figures of an extraction, as PNG files (the paper's Figs. 1-4, the segmentation, a strip of frames).

Everything is drawn with matplotlib's Agg canvas (no pyplot, no display, no GPU), so it runs headless.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..geometry import face_labels
from .camera import View, widest_side_view
from .colors import segment_colors
from .levels import level_segments
from .surface import Scene

# matplotlib is imported inside the drawing functions: it takes about 0.2 s to import, and this package
# is imported by every command (for its colours) while only pictures need it

__all__ = ["render_figures", "draw_figures", "FIGURES", "strip_frames", "face_labels", "joint_centres",
           "draw_skeleton", "draw_frame_skeleton", "skeleton_pieces", "TOPOLOGICAL_COLOR", "MOTION_COLOR"]

TOPOLOGICAL_COLOR = "#1f4fe0"
MOTION_COLOR = "#e0201b"
SURFACE_GREY = np.array([0.80, 0.80, 0.80])
DPI = 100

FIGURES = ("1-deviation", "2-feature-points-and-levels", "3-motion-boundaries", "4-skeleton",
           "5-segmentation", "6-frames")
"""The file stems of the figures :func:`render_figures` writes, in order."""


def strip_frames(vertices: np.ndarray, count: int = 5) -> list[int]:
    """``count`` frames whose poses differ most, in time order, frame 0 first.

    Evenly spaced frames of a cyclic motion (a gallop) can all show the same phase; farthest-point
    sampling on the centred vertex positions (T, n, 3) picks distinct poses instead.
    """
    n_frames = len(vertices)
    if n_frames <= count:
        return list(range(n_frames))
    step = max(1, vertices.shape[1] // 2000)  # a subsample of the vertices is enough to compare poses
    poses = np.asarray(vertices[:, ::step], dtype=np.float64)
    poses = (poses - poses.mean(axis=1, keepdims=True)).reshape(n_frames, -1)
    chosen = [0]
    distance = np.linalg.norm(poses - poses[0], axis=1)
    while len(chosen) < count:
        nxt = int(np.argmax(distance))
        if distance[nxt] <= 0:
            break
        chosen.append(nxt)
        distance = np.minimum(distance, np.linalg.norm(poses - poses[nxt], axis=1))
    return sorted(chosen)


def _figure(width_in: float, height_in: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def _single(scene: Scene, title: str, width_px: int = 900, colorbar: bool = False,
            legend: bool = False):
    """A figure with one axes fitted to the mesh, a title (wrapped onto more lines where the picture is
    narrow, as a standing figure's is), and room for a colour bar on the right and a legend below."""
    extent = np.maximum(scene.hi - scene.lo, 1e-12)
    aspect = float(np.clip(extent[1] / extent[0], 0.3, 4.0))
    bar = 0.16 if colorbar else 0.0
    # The drawing fits a square of width_px: a tall shape makes a narrow picture, not a long one.
    plot_w = width_px / DPI if aspect <= 1.0 else max(width_px / DPI / aspect, 3.2)
    width_in = plot_w / (1.0 - bar)
    below = (0.4 if width_in >= 5.5 else 0.62) if legend else 0.0  # a narrow legend takes two rows
    size, lines = _title_layout(title, width_in)
    header = 0.45 + (len(lines) - 1) * 1.25 * size / 72.0
    height_in = plot_w * aspect / 0.94 + header + below
    fig = _figure(width_in, height_in)
    top = 1.0 - (header + below) / height_in
    ax = fig.add_axes((0.0, below / height_in, 1.0 - bar, top))
    scene.setup_axes(ax)
    fig.text(0.5, 1.0 - 0.5 * header / height_in, "\n".join(lines), ha="center", va="center",
             fontsize=size, linespacing=1.25)
    cax = fig.add_axes((1.0 - bar + 0.02, 0.12, 0.03, top - 0.24)) if colorbar else None
    return fig, ax, cax


def _title_layout(title: str, width_in: float) -> tuple[float, list]:
    """The font size and lines of ``title`` for a figure ``width_in`` wide: one line when it fits at 8 pt
    or more, else wrapped at word boundaries to the width at 8 pt."""
    size = _title_size(title, width_in)
    per_line = int(0.92 * width_in * 72.0 / (0.55 * size))
    if len(title) <= per_line:
        return size, [title]
    return size, textwrap.wrap(title, max(per_line, 12))


def _legend_below(fig, ax) -> None:
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        # One row, at a size at which it fits the width (a character about 0.55 em, a marker 3 em);
        # two rows where even 7 pt is too wide (a narrow picture of a standing figure)
        width_pt = fig.get_figwidth() * 72.0 * 0.96
        rows = 1 if width_pt / (0.55 * sum(map(len, labels)) + 3.2 * len(labels)) >= 7.0 else 2
        per_row = -(-len(handles) // rows)
        longest = max(sum(map(len, labels[k:k + per_row])) for k in range(0, len(labels), per_row))
        size = float(np.clip(width_pt / (0.55 * longest + 3.2 * per_row), 7.0, 11.0))
        fig.legend(handles, labels, loc="lower center", ncol=per_row, fontsize=size, frameon=False,
                   scatterpoints=1, bbox_to_anchor=(0.5, 0.0), handletextpad=0.3, columnspacing=1.2)


def _title_size(title: str, width_in: float) -> float:
    """A font size at which ``title`` fits the width (a character is about 0.55 em wide)."""
    return float(np.clip(0.92 * width_in * 72.0 / (0.55 * max(len(title), 1)), 8.0, 13.0))


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=DPI, facecolor="white", pil_kwargs={"compress_level": 3})
    return path


def joint_centres(skeleton) -> tuple[np.ndarray, np.ndarray]:
    """Where the figures draw each node: a motion node's fitted joint centre where there is one
    (:mod:`kinskel.joints`), else its contour barycenter.

    Parameters
    ----------
    skeleton : Skeleton (any number of connected pieces)

    Returns
    -------
    positions : (T, N, 3) float, the drawn position of every node in every frame
    fitted : (N,) bool, the motion nodes whose position is a fitted joint centre
    """
    n_nodes = len(skeleton.nodes)
    if n_nodes == 0:
        return np.zeros((0, 0, 3)), np.zeros(0, dtype=bool)
    positions = np.array(skeleton.positions, dtype=np.float64)
    fitted = np.zeros(n_nodes, dtype=bool)
    for i, node in enumerate(skeleton.nodes):
        joint = getattr(node, "joint_positions", None)
        if joint is not None and np.shape(joint) == positions[:, i].shape and np.isfinite(joint).all():
            positions[:, i] = joint
            fitted[i] = True
    return positions, fitted


def draw_skeleton(ax, scene: Scene, positions: np.ndarray, edges: np.ndarray, kinds,
                  scale: float = 1.0, zorder: float = 5.0, barycenters: np.ndarray | None = None,
                  fitted: np.ndarray | None = None) -> None:
    """The skeleton of one frame: edges black, topological nodes blue, motion nodes red.

    ``positions`` (N, 3) are where the nodes are drawn (see :func:`joint_centres`). With ``barycenters``
    (N, 3) and ``fitted`` (N,) bool, a motion node whose position is a fitted joint centre is a filled
    red dot, and its contour barycenter a small hollow red ring tied to it by a thin red line; a motion
    node with no fitted centre is a hollow red ring at its barycenter. Without them every motion node is
    a filled red dot.
    """
    from matplotlib.collections import LineCollection

    xy = scene.project2d(positions)
    if len(edges):
        ax.add_collection(LineCollection(xy[np.asarray(edges)], colors="black", linewidths=2.4 * scale,
                                         zorder=zorder, capstyle="round"))
    kinds = np.asarray(kinds)
    motion = kinds == "motion"
    fitted = motion.copy() if fitted is None else np.asarray(fitted, dtype=bool) & motion
    topological = kinds == "topological"
    if topological.any():
        ax.scatter(xy[topological, 0], xy[topological, 1], s=46 * scale ** 2, c=TOPOLOGICAL_COLOR,
                   edgecolors="white", linewidths=1.0 * scale, zorder=zorder + 1, label="topological node")
    if barycenters is not None and motion.any():
        bxy = scene.project2d(barycenters)
        if fitted.any():
            ties = np.stack([bxy[fitted], xy[fitted]], axis=1)
            ax.add_collection(LineCollection(ties, colors=MOTION_COLOR, linewidths=1.1 * scale,
                                             zorder=zorder + 0.5))
        ax.scatter(bxy[motion, 0], bxy[motion, 1], s=34 * scale ** 2, facecolors="white",
                   edgecolors=MOTION_COLOR, linewidths=1.6 * scale, zorder=zorder + 1,
                   label="motion node at its contour barycenter")
    if fitted.any():
        ax.scatter(xy[fitted, 0], xy[fitted, 1], s=58 * scale ** 2, c=MOTION_COLOR, edgecolors="black",
                   linewidths=0.8 * scale, zorder=zorder + 2,
                   label="fitted joint centre" if barycenters is not None else "motion node")


def draw_frame_skeleton(ax, scene: Scene, skeleton, frame: int, scale: float = 1.0,
                        centres=None) -> None:
    """:func:`draw_skeleton` of ``skeleton`` in ``frame``, through its fitted joint centres;
    ``centres`` is :func:`joint_centres` of it, when already computed."""
    if not skeleton.nodes:
        return
    positions, fitted = joint_centres(skeleton) if centres is None else centres
    draw_skeleton(ax, scene, positions[frame], skeleton.edges, skeleton.kinds, scale=scale,
                  barycenters=skeleton.positions[frame], fitted=fitted)


def _colormap_rgb(values: np.ndarray, cmap: str, vmin: float, vmax: float) -> np.ndarray:
    from matplotlib import colormaps

    scaled = np.clip((values - vmin) / max(vmax - vmin, 1e-300), 0.0, 1.0)
    return colormaps[cmap](scaled)[:, :3]


def _colorbar(fig, cax, cmap: str, vmin: float, vmax: float, label: str) -> None:
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    bar = fig.colorbar(ScalarMappable(Normalize(vmin, vmax), colormaps[cmap]), cax=cax)
    bar.set_label(label, fontsize=11)


def _surface_lines(ax, scene: Scene, p1: np.ndarray, p2: np.ndarray, color, width: float,
                   zorder: float = 3.0, hidden_alpha: float = 0.0) -> int:
    """Draw the segments (S, 3)-(S, 3) that lie on the surface where it does not hide them; with
    ``hidden_alpha`` > 0, the hidden ones too, faint and thin, over the surface."""
    from matplotlib.collections import LineCollection

    if len(p1) == 0:
        return 0
    seen = scene.visible(0.5 * (p1 + p2))
    lines = np.stack([scene.project2d(p1), scene.project2d(p2)], axis=1)
    if hidden_alpha > 0 and (~seen).any():
        ax.add_collection(LineCollection(lines[~seen], colors=color, linewidths=0.45 * width,
                                         alpha=hidden_alpha, zorder=zorder - 0.5, capstyle="round"))
    ax.add_collection(LineCollection(lines[seen], colors=color, linewidths=width, zorder=zorder,
                                     capstyle="round"))
    return int(seen.sum())


# --- the figures ---------------------------------------------------------------------------------

def figure_deviation(scene: Scene, result, path: Path) -> Path:
    """Fig. 1: sqrt(L_d) as a colour map on frame 0."""
    root = np.sqrt(np.maximum(np.asarray(result.deviation, dtype=np.float64), 0.0))
    finite = root[np.isfinite(root)]
    vmax = float(np.percentile(finite, 99.0)) if len(finite) else 1.0
    vmax = vmax if vmax > 0 else float(finite.max(initial=1.0)) or 1.0
    face_value = root[scene.faces].mean(axis=1)
    fig, ax, cax = _single(scene, "Edge-length deviation $L_d$ (frame 0)", colorbar=True)
    scene.draw_mesh(ax, _colormap_rgb(face_value, "YlOrRd", 0.0, vmax))
    _colorbar(fig, cax, "YlOrRd", 0.0, vmax, r"$\sqrt{L_d}$, clipped at its 99th percentile")
    return _save(fig, path)


def figure_levels(scene: Scene, animation, result, path: Path, n_levels: int = 15) -> Path:
    """Fig. 2: f as pale colours, its level lines, and the feature points."""
    f = np.asarray(result.f, dtype=np.float64)
    fmax = float(np.nanmax(f)) if len(f) else 1.0
    fig, ax, cax = _single(scene, f"Feature points ({len(result.feature_points)}) and "
                                  f"{n_levels} level lines of f", colorbar=True, legend=True)
    pale = 0.45 + 0.55 * _colormap_rgb(f[scene.faces].mean(axis=1), "viridis", 0.0, fmax)
    scene.draw_mesh(ax, pale)
    levels = np.linspace(0.0, fmax, n_levels + 2)[1:-1]
    p1, p2, _, _ = level_segments(animation.vertices[0], scene.faces, f, levels)
    _surface_lines(ax, scene, p1, p2, "#202020", 1.1)
    points = animation.vertices[0][np.asarray(result.feature_points, dtype=np.int64)]
    xy = scene.project2d(points)
    seen = scene.visible(points, tolerance=3.0)
    ax.scatter(xy[seen, 0], xy[seen, 1], s=120, c=MOTION_COLOR, edgecolors="black", linewidths=1.3,
               zorder=6, label="feature point")
    if (~seen).any():
        ax.scatter(xy[~seen, 0], xy[~seen, 1], s=120, facecolors="none", edgecolors=MOTION_COLOR,
                   linewidths=1.6, zorder=6, label="feature point behind the surface")
    _legend_below(fig, ax)
    _colorbar(fig, cax, "viridis", 0.0, fmax, "f: geodesic distance to the nearest feature point")
    return _save(fig, path)


def figure_boundaries(scene: Scene, animation, result, path: Path) -> Path:
    """Fig. 3: the motion boundaries as thick red lines on the grey surface."""
    boundaries = np.asarray(result.boundaries, dtype=np.int64)
    fig, ax, _ = _single(scene, f"Motion boundaries ({len(boundaries)}; pale: behind the surface)")
    scene.draw_mesh(ax, SURFACE_GREY)
    if len(boundaries):
        p1, p2 = result.reeb.contours.subset(boundaries).points(animation.vertices[0])
        _surface_lines(ax, scene, p1, p2, MOTION_COLOR, 3.6, hidden_alpha=0.45)
    return _save(fig, path)


def skeleton_pieces(skeleton) -> int:
    """Number of connected pieces of the skeleton's graph (a mesh of several parts has several)."""
    n_nodes = len(skeleton.nodes)
    if n_nodes == 0:
        return 0
    edges = np.asarray(skeleton.edges, dtype=np.int64).reshape(-1, 2)
    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n_nodes, n_nodes))
    return int(connected_components(graph, directed=False)[0])


def figure_skeleton(scene: Scene, result, path: Path) -> Path:
    """Fig. 4: the kinematic skeleton over a translucent surface, drawn through the fitted joint
    centres (filled red) where there are some; hollow red rings are the motion contours' barycenters."""
    skeleton = result.skeleton
    counts = skeleton.counts()
    centres = joint_centres(skeleton)
    pieces = skeleton_pieces(skeleton)
    title = (f"Kinematic skeleton: {counts['topological']} topological (blue), {counts['motion']} motion "
             f"(red) nodes, {int(centres[1].sum())} at fitted joint centres"
             + (f"; {pieces} pieces" if pieces > 1 else ""))
    fig, ax, _ = _single(scene, title, legend=True)
    scene.draw_mesh(ax, SURFACE_GREY * 0.95, alpha=0.22)
    if skeleton.nodes:
        draw_frame_skeleton(ax, scene, skeleton, 0, centres=centres)
        _legend_below(fig, ax)
    return _save(fig, path)


def figure_segments(scene: Scene, result, path: Path) -> Path:
    """Fig. 5: the segmentation, one colour per skeleton edge."""
    labels = face_labels(np.asarray(result.segments, dtype=np.int64), scene.faces)
    n_segments = len(np.unique(labels[labels >= 0]))
    fig, ax, _ = _single(scene, f"Segmentation: {n_segments} segments, one per skeleton edge")
    scene.draw_mesh(ax, segment_colors(labels) / 255.0)
    return _save(fig, path)


def figure_frames(view: View, animation, result, path: Path, frames=None) -> Path:
    """Fig. 6: a strip of frames, each with the skeleton where it is in that frame."""
    frames = strip_frames(animation.vertices) if frames is None else [int(t) for t in frames]
    scenes = [Scene(view, animation.vertices[t], animation.faces) for t in frames]
    lo = np.min([s.lo for s in scenes], axis=0)
    hi = np.max([s.hi for s in scenes], axis=0)
    extent = np.maximum(hi - lo, 1e-12)
    aspect = float(np.clip(extent[1] / extent[0], 0.3, 4.0))
    panel_w = max(1.6, min(4.0, 18.0 / len(frames)))
    if panel_w * aspect > 5.0:  # tall shapes: narrower panels, the strip stays at most 5 in high
        panel_w = max(5.0 / aspect, 1.6)
    panel_h = panel_w * aspect
    fig = _figure(panel_w * len(frames), panel_h + 0.8)
    face_rgb = segment_colors(face_labels(np.asarray(result.segments, dtype=np.int64),
                                          scenes[0].faces)) / 255.0
    skeleton = result.skeleton
    centres = joint_centres(skeleton)
    height = panel_h + 0.8
    for k, (t, scene) in enumerate(zip(frames, scenes)):
        ax = fig.add_axes((k / len(frames), 0.3 / height, 1.0 / len(frames), panel_h / height))
        scene.setup_axes(ax, lo=lo, hi=hi)
        scene.draw_mesh(ax, face_rgb, alpha=0.35)
        draw_frame_skeleton(ax, scene, skeleton, t, scale=0.7, centres=centres)
        ax.text(0.5, -0.02, f"frame {t}", transform=ax.transAxes, ha="center", va="top", fontsize=11)
    fig.text(0.5, 1.0 - 0.25 / height, f"The skeleton following the motion ({len(frames)} of "
                                       f"{animation.n_frames} frames)", ha="center", va="center",
             fontsize=_title_size("The skeleton following the motion (5 of 50 frames)",
                                  panel_w * len(frames)))
    return _save(fig, path)


def render_figures(folder, animation, result, frames=None, progress=None) -> list[Path]:
    """Draw the figures of an extraction into ``folder/figures/``.

    Parameters
    ----------
    folder : path, the result folder (``figures/`` is created in it)
    animation : Animation
    result : ExtractionResult
    frames : list of int, optional, the frames of the strip (default: 5 distinct poses)
    progress : callable(name), optional, called after each figure with its file name

    Returns
    -------
    list of Path, the PNG files written, in the order of :data:`FIGURES`

    Examples
    --------
    >>> import kinskel, kinskel.synth, kinskel.render                     # doctest: +SKIP
    >>> anim = kinskel.synth.generate("snake", faces=3000, frames=6).animation()  # doctest: +SKIP
    >>> kinskel.render.render_figures("out", anim, kinskel.extract(anim))  # doctest: +SKIP
    """
    return draw_figures(Path(folder) / "figures", animation, result, frames=frames, progress=progress)


def draw_figures(directory, animation, result, frames=None, progress=None) -> list[Path]:
    """:func:`render_figures`, but into ``directory`` itself (created if needed)."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    view = widest_side_view(animation.vertices[0][np.unique(animation.faces)])
    scene = Scene(view, animation.vertices[0], animation.faces)
    steps = (lambda path: figure_deviation(scene, result, path),
             lambda path: figure_levels(scene, animation, result, path),
             lambda path: figure_boundaries(scene, animation, result, path),
             lambda path: figure_skeleton(scene, result, path),
             lambda path: figure_segments(scene, result, path),
             lambda path: figure_frames(view, animation, result, path, frames))
    written = []
    for stem, draw in zip(FIGURES, steps):
        written.append(draw(out / f"{stem}.png"))
        if progress is not None:
            progress(written[-1].name)
    return written
