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
from kinskel.render.figures import face_labels, strip_frames
from kinskel.render.movie import render_movie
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
