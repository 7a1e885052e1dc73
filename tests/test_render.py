"""Tests of kinskel.render: the figures are real, non-blank pictures; the pieces they are drawn from."""

from __future__ import annotations

import base64
import warnings

import numpy as np
import pytest

import kinskel
from kinskel import synth
from kinskel.cli import main
from kinskel.render import FIGURES, level_segments, render_figures, widest_side_view
from kinskel.errors import OutputError
from kinskel.render import figures
from kinskel.render.figures import draw_skeleton, face_labels, joint_centres, skeleton_pieces, strip_frames
from kinskel.render.movie import render_movie, require_encoder
from kinskel.skeleton import Skeleton, SkeletonNode
from kinskel.render.viewer import viewer_data, viewer_html

from conftest import shared_file


def _extract(animation):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return kinskel.extract(animation)


@pytest.fixture(scope="module")
def snake():
    example = synth.generate("snake", faces=3000, frames=6, seed=0)
    animation = example.animation()
    return example, animation, _extract(animation)


def assert_real_picture(path, min_colors: int = 100) -> None:
    """``path`` is a PNG with many distinct colours, most of them not the white background."""
    from matplotlib.image import imread

    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    image = imread(path)
    assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100
    rgb = np.round(image[..., :3] * 255).astype(np.uint8).reshape(-1, 3)
    distinct = len(np.unique(rgb.view([("", np.uint8)] * 3)))
    assert distinct >= min_colors, f"{path.name}: only {distinct} distinct colours"
    drawn = np.any(rgb < 245, axis=1).mean()
    assert 0.01 < drawn < 0.95, f"{path.name}: {drawn:.0%} of the pixels are not background"


def test_figures_of_a_generated_animation(snake, tmp_path):
    _, animation, result = snake
    paths = render_figures(tmp_path, animation, result)
    assert [p.stem for p in paths] == list(FIGURES)
    assert all(p.parent == tmp_path / "figures" for p in paths)
    for path in paths:
        assert_real_picture(path)


def test_figures_of_the_horse(tmp_path):
    with np.load(shared_file("horse-gallop.npz")) as data:
        animation = kinskel.Animation(data["vertices"], data["faces"])
    paths = render_figures(tmp_path, animation, _extract(animation), frames=[0, 10, 20])
    for path in paths:
        assert_real_picture(path, min_colors=300)


def test_figure_of_the_boundaries_shows_red_lines(snake, tmp_path):
    from matplotlib.image import imread

    _, animation, result = snake
    assert len(result.boundaries) > 0
    path = render_figures(tmp_path, animation, result)[2]
    rgb = imread(path)[..., :3]
    red = (rgb[..., 0] > 0.75) & (rgb[..., 1] < 0.3) & (rgb[..., 2] < 0.3)
    assert red.sum() > 200


def test_widest_side_view_looks_along_the_thinnest_axis():
    rng = np.random.default_rng(0)
    points = rng.normal(size=(500, 3)) * [3.0, 2.0, 0.2]  # thin along z
    view = widest_side_view(points)
    assert abs(view.toward[2]) == pytest.approx(1.0)
    assert view.up == pytest.approx([0.0, 1.0, 0.0])
    assert np.allclose(view.matrix @ view.matrix.T, np.eye(3))
    assert np.linalg.det(view.matrix) == pytest.approx(1.0)
    flat = rng.normal(size=(500, 3)) * [3.0, 0.1, 1.0]  # lying flat: seen from above, long side up
    view = widest_side_view(flat)
    assert abs(view.toward[1]) == pytest.approx(1.0)
    assert abs(view.up[0]) == pytest.approx(1.0, abs=1e-3)


def test_level_segments_lie_on_their_level():
    rng = np.random.default_rng(1)
    example = synth.generate("snake", faces=1500, frames=2, seed=0)
    vertices, faces = example.vertices[0], example.faces
    f = vertices @ np.array([0.3, 1.0, -0.2]) + 0.01 * rng.normal(size=len(vertices))
    levels = np.linspace(f.min(), f.max(), 9)[1:-1]
    p1, p2, level, face = level_segments(vertices, faces, f, levels)
    assert len(p1) > 0 and p1.shape == p2.shape == (len(level), 3)
    # Each end point is on an edge of its triangle, where the linear interpolation of f is the level.
    tri = vertices[faces[face]]
    for p in (p1, p2):
        e1, e2, d = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0], p - tri[:, 0]
        g = np.stack([np.einsum("ij,ij->i", e1, e1), np.einsum("ij,ij->i", e1, e2),
                      np.einsum("ij,ij->i", e2, e2)], axis=1)
        b1 = np.einsum("ij,ij->i", d, e1)
        b2 = np.einsum("ij,ij->i", d, e2)
        det = g[:, 0] * g[:, 2] - g[:, 1] ** 2
        u = (g[:, 2] * b1 - g[:, 1] * b2) / det
        v = (g[:, 0] * b2 - g[:, 1] * b1) / det
        ft = f[faces[face]]
        value = (1 - u - v) * ft[:, 0] + u * ft[:, 1] + v * ft[:, 2]
        assert np.allclose(value, levels[level], atol=1e-8)
    # Frames broadcast: several frames give the same segments in each.
    q1, _, _, _ = level_segments(example.vertices, faces, f, levels)
    assert q1.shape == (2, len(level), 3) and np.allclose(q1[0], p1)


def test_strip_frames_and_face_labels():
    still = np.zeros((10, 4, 3))
    moving = still.copy()
    moving[:, 0, 0] = np.sin(np.arange(10) * np.pi / 4)  # a cycle of 8 frames
    frames = strip_frames(moving, 3)
    assert frames[0] == 0 and len(frames) == 3 and frames == sorted(frames)
    assert len({round(float(moving[t, 0, 0]), 6) for t in frames}) == 3  # distinct poses
    assert strip_frames(still[:2], 5) == [0, 1]
    labels = np.array([0, 1, 1, 2])
    assert face_labels(labels, np.array([[0, 1, 2], [0, 1, 3], [1, 2, 3]])).tolist() == [1, 0, 1]


def test_movie_is_an_animated_gif(snake, tmp_path):
    from PIL import Image

    _, animation, result = snake
    path = render_movie(tmp_path / "movie.gif", animation, result, width_px=320)
    with Image.open(path) as image:
        assert image.format == "GIF" and image.n_frames == animation.n_frames
        image.seek(animation.n_frames - 1)
        assert len(np.unique(np.asarray(image.convert("RGB")).reshape(-1, 3), axis=0)) > 50


def test_viewer_data_round_trips(snake):
    _, animation, result = snake
    data = viewer_data(animation, result.deviation, result.segments, result.skeleton)
    q = np.frombuffer(base64.b64decode(data["positions"]), dtype="<u2").reshape(len(data["frames"]), -1, 3)
    positions = np.asarray(data["lo"]) + q * np.asarray(data["step"])
    size = np.ptp(animation.vertices.reshape(-1, 3), axis=0).max()
    assert np.abs(positions - animation.vertices[data["frames"]]).max() < 1e-4 * size
    faces = np.frombuffer(base64.b64decode(data["faces"]), dtype="<u4").reshape(-1, 3)
    assert np.array_equal(faces, animation.faces)
    assert len(data["skeleton"]["kinds"]) == len(result.skeleton.nodes)
    small = viewer_data(animation, result.deviation, result.segments, result.skeleton,
                        max_bytes=3 * animation.n_vertices * 2 * 2)
    assert small["frames"] == [0, animation.n_frames - 1]
    fitted = joint_centres(result.skeleton)[1]
    assert data["skeleton"]["fitted"] == fitted.tolist() and fitted.any()
    drawn = np.frombuffer(base64.b64decode(data["skeleton"]["positions"]), dtype="<f4").reshape(
        len(data["frames"]), -1, 3)
    bary = np.frombuffer(base64.b64decode(data["skeleton"]["barycenters"]), dtype="<f4").reshape(drawn.shape)
    i = int(np.flatnonzero(fitted)[0])
    assert np.allclose(drawn[:, i], result.skeleton.nodes[i].joint_positions[data["frames"]], atol=1e-5)
    assert np.allclose(bary[:, i], result.skeleton.nodes[i].positions[data["frames"]], atol=1e-5)
    page = viewer_html(data, title="a </script> title")
    assert "http://" not in page and "https://" not in page  # nothing fetched from the network
    assert page.count("</script>") == 2


def test_render_and_view_commands(snake, tmp_path):
    example, animation, _ = snake
    source = tmp_path / "snake.npz"
    example.save(source)
    out = tmp_path / "snake-skeleton"
    assert main(["extract", str(source), "-o", str(out), "-q"]) == 0
    assert main(["render", str(out), "--movie", "-q", "--frames", "0,2,5"]) == 0  # input from skeleton.json
    for stem in FIGURES:
        assert_real_picture(out / "figures" / f"{stem}.png")
    assert (out / "figures" / "movie.gif").stat().st_size > 1000
    assert main(["view", str(out), "-q", "--input", str(source)]) == 0
    page = (out / "viewer.html").read_text()
    assert "kinskel-data" in page and page.rstrip().endswith("</html>")


def test_render_command_without_its_animation(snake, tmp_path, capsys):
    example, _, _ = snake
    source = tmp_path / "gone.npz"
    example.save(source)
    out = tmp_path / "out"
    assert main(["extract", str(source), "-o", str(out), "-q"]) == 0
    source.unlink()
    assert main(["render", str(out), "-q"]) == 2
    assert "--input" in capsys.readouterr().err


# --- fitted joint centres ----------------------------------------------------------------------------

def _two_piece_skeleton(n_frames: int = 3) -> Skeleton:
    """Two disconnected chains tip - motion - tip; the first motion node has a fitted joint centre
    away from its barycenter, the second none."""
    t = np.arange(n_frames, dtype=np.float64)[:, None]

    def at(x, y):
        return np.hstack([np.full((n_frames, 1), x), np.full((n_frames, 1), y) + 0.1 * t,
                          np.zeros((n_frames, 1))])

    nodes = [SkeletonNode(0, "topological", at(0, 0)), SkeletonNode(1, "motion", at(1, 0),
                                                                    joint_positions=at(1, 0.5)),
             SkeletonNode(2, "topological", at(2, 0)), SkeletonNode(3, "topological", at(0, 3)),
             SkeletonNode(4, "motion", at(1, 3)), SkeletonNode(5, "topological", at(2, 3))]
    return Skeleton(nodes, np.array([[0, 1], [1, 2], [3, 4], [4, 5]]))


def test_joint_centres_replace_the_barycenters_where_fitted():
    skeleton = _two_piece_skeleton()
    positions, fitted = joint_centres(skeleton)
    assert fitted.tolist() == [False, True, False, False, False, False]
    assert np.allclose(positions[:, 1], skeleton.nodes[1].joint_positions)
    assert np.allclose(positions[:, 4], skeleton.nodes[4].positions)  # not fitted: its barycenter
    assert np.allclose(np.delete(positions, 1, axis=1), np.delete(skeleton.positions, 1, axis=1))
    assert skeleton_pieces(skeleton) == 2
    assert joint_centres(Skeleton())[0].shape == (0, 0, 3) and skeleton_pieces(Skeleton()) == 0


def test_skeleton_drawing_marks_the_fitted_centres_and_the_barycenters():
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    from kinskel.render.camera import View
    from kinskel.render.surface import Scene

    skeleton = _two_piece_skeleton()
    view = View(right=np.array([1.0, 0.0, 0.0]), up=np.array([0.0, 1.0, 0.0]),
                toward=np.array([0.0, 0.0, 1.0]))
    vertices = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 3.0, 0.0]])
    scene = Scene(view, vertices, np.array([[0, 1, 2]]))
    ax = Figure().add_subplot()
    positions, fitted = joint_centres(skeleton)
    draw_skeleton(ax, scene, positions[2], skeleton.edges, skeleton.kinds,
                  barycenters=skeleton.positions[2], fitted=fitted)
    marks = {c.get_label(): c.get_offsets() for c in ax.collections if not c.get_label().startswith("_")}
    assert np.allclose(marks["fitted joint centre"], scene.project2d(positions[2][[1]]))
    assert np.allclose(marks["motion node at its contour barycenter"],
                       scene.project2d(skeleton.positions[2][[1, 4]]))
    assert len(marks["topological node"]) == 4
    # The edges run through the fitted centre, not through the barycenter.
    edges = [c for c in ax.collections if isinstance(c, LineCollection) and len(c.get_segments()) == 4][0]
    assert np.allclose(edges.get_segments()[0][1], scene.project2d(positions[2][1]))


def test_figures_of_a_skeleton_in_two_pieces(snake, tmp_path):
    import dataclasses

    _, animation, result = snake
    n_frames = animation.n_frames
    two = _two_piece_skeleton(n_frames)
    scale = np.ptp(animation.vertices[0], axis=0).max()
    for node in two.nodes:  # inside the snake's box
        node.positions = node.positions * 0.2 * scale + animation.vertices[0].mean(axis=0)
        if node.joint_positions is not None:
            node.joint_positions = node.joint_positions * 0.2 * scale + animation.vertices[0].mean(axis=0)
    paths = render_figures(tmp_path, animation, dataclasses.replace(result, skeleton=two))
    for path in paths:
        assert_real_picture(path)


def test_skeleton_figure_draws_the_fitted_centres(snake, tmp_path):
    """Fig. 4 has filled red dots (fitted centres) edged in black, which the barycenter rings lack."""
    from matplotlib.image import imread

    _, animation, result = snake
    assert joint_centres(result.skeleton)[1].any()
    rgb = imread(render_figures(tmp_path, animation, result)[3])[..., :3]
    red = (rgb[..., 0] > 0.8) & (rgb[..., 1] < 0.25) & (rgb[..., 2] < 0.25)
    assert red.sum() > 100


# --- the movie as MP4 ---------------------------------------------------------------------------

def test_movie_is_an_mp4_that_decodes(snake, tmp_path):
    pytest.importorskip("imageio_ffmpeg", reason="MP4 needs imageio-ffmpeg (pip install 'kinskel[video]')")
    iio = pytest.importorskip("imageio.v3", reason="reading the MP4 back needs imageio")
    _, animation, result = snake
    path = render_movie(tmp_path / "movie.mp4", animation, result, width_px=320)
    assert path.read_bytes()[4:8] == b"ftyp"
    frames = iio.imread(path, plugin="FFMPEG")
    assert frames.shape[0] == animation.n_frames
    assert frames.shape[1] % 16 == 0 and frames.shape[2] % 16 == 0 and frames.shape[3] == 3
    for picture in (frames[0], frames[-1]):
        drawn = np.any(picture < 235, axis=-1).mean()
        assert 0.02 < drawn < 0.95, f"{drawn:.1%} of the picture is drawn"
        assert len(np.unique(picture.reshape(-1, 3), axis=0)) > 50
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 0.5  # the snake moves


def test_mp4_without_its_encoder_is_a_one_line_error(snake, tmp_path, monkeypatch, capsys):
    import sys

    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # import fails as if not installed
    with pytest.raises(OutputError, match=r"kinskel\[video\]"):
        require_encoder("mp4")
    require_encoder("gif")
    example, _, _ = snake
    source = tmp_path / "snake.npz"
    example.save(source)
    out = tmp_path / "out"
    assert main(["extract", str(source), "-o", str(out), "-q"]) == 0
    assert main(["render", str(out), "--movie-format", "mp4", "-q"]) == 2
    err = capsys.readouterr().err
    assert "imageio-ffmpeg" in err and len(err.strip().splitlines()) == 1
    assert not (out / "figures").exists()  # failed before any work


def test_render_command_writes_an_mp4(snake, tmp_path, capsys):
    pytest.importorskip("imageio_ffmpeg", reason="MP4 needs imageio-ffmpeg (pip install 'kinskel[video]')")
    example, _, _ = snake
    source = tmp_path / "snake.npz"
    example.save(source)
    out = tmp_path / "out"
    assert main(["extract", str(source), "-o", str(out), "-q"]) == 0
    capsys.readouterr()
    assert main(["render", str(out), "--movie-format", "mp4"]) == 0
    assert (out / "figures" / "movie.mp4").stat().st_size > 1000
    assert not (out / "figures" / "movie.gif").exists()
    printed = capsys.readouterr()
    assert printed.err == ""  # no progress bar when stderr is not a terminal
    assert "fitted joint centres" in printed.out and "movie.mp4" in printed.out
    assert "time: " in printed.out and str(out / "figures") in printed.out


# --- atomic output ------------------------------------------------------------------------------

def _snapshot(folder):
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_render_keeps_the_old_figures_when_it_fails(snake, tmp_path, monkeypatch, capsys):
    example, _, _ = snake
    source = tmp_path / "snake.npz"
    example.save(source)
    out = tmp_path / "out"
    assert main(["extract", str(source), "-o", str(out), "-q"]) == 0
    assert main(["render", str(out), "-q", "--frames", "0,3"]) == 0
    before = _snapshot(out)
    assert len([p for p in before if p.parts[0] == "figures"]) == len(FIGURES)

    # Without --overwrite: a one-line error before any work.
    assert main(["render", str(out), "-q"]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert _snapshot(out) == before

    # A figure that fails half-way: nothing of the new run lands, nothing is left behind.
    def broken(*args, **kwargs):
        raise RuntimeError("drawing failed")

    monkeypatch.setattr(figures, "figure_segments", broken)
    with pytest.raises(RuntimeError, match="drawing failed"):
        main(["render", str(out), "-q", "--overwrite", "--movie"])
    assert _snapshot(out) == before
    assert sorted(p.name for p in out.iterdir()) == sorted({p.parts[0] for p in before})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "snake.npz"]

    monkeypatch.undo()
    assert main(["render", str(out), "-q", "--overwrite", "--movie"]) == 0
    after = _snapshot(out)
    assert set(after) == set(before) | {out.joinpath("figures", "movie.gif").relative_to(out)}
    assert after[next(p for p in after if p.name == "6-frames.png")] != \
        before[next(p for p in before if p.name == "6-frames.png")]  # 5 frames now, not 2


def test_view_keeps_the_old_page_when_it_fails(snake, tmp_path, monkeypatch, capsys):
    from kinskel.render import viewer

    example, _, _ = snake
    source = tmp_path / "snake.npz"
    example.save(source)
    out = tmp_path / "out"
    assert main(["extract", str(source), "-o", str(out), "-q"]) == 0
    page = tmp_path / "pages" / "snake.html"
    assert main(["view", str(out), "-q", "-o", str(page)]) == 0
    old = page.read_bytes()
    assert main(["view", str(out), "-q", "-o", str(page)]) == 2
    assert "--overwrite" in capsys.readouterr().err

    def broken(*args, **kwargs):
        raise RuntimeError("page failed")

    monkeypatch.setattr(viewer, "viewer_html", broken)
    with pytest.raises(RuntimeError, match="page failed"):
        main(["view", str(out), "-q", "-o", str(page), "--overwrite"])
    assert page.read_bytes() == old
    assert [p.name for p in page.parent.iterdir()] == ["snake.html"]
    monkeypatch.undo()
    assert main(["view", str(out), "-q", "-o", str(page), "--overwrite", "--fps", "5"]) == 0
    assert page.read_bytes() != old


# --- progress -----------------------------------------------------------------------------------

def test_progress_bar_counts_its_steps(capsys):
    from kinskel.commands._common import Progress

    progress = Progress(quiet=False)
    progress.enabled = True  # as on a terminal
    with progress.task("work", total=3) as step:
        for stage in ("a", "b", "c"):
            step(stage)
    quiet = Progress(quiet=True)
    with quiet.task("work", total=3) as step:
        step("a")
    quiet.say("not shown")
    assert "not shown" not in capsys.readouterr().out
