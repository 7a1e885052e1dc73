"""MDD point caches: round trip (LightWave and Blender layouts), and malformed caches."""

from __future__ import annotations

import numpy as np
import pytest

from kinskel.animation import Animation
from kinskel.errors import FormatError, InputError
from kinskel.exchange import load, mdd, ply


@pytest.fixture()
def cache(tmp_path, horse):
    vertices, faces = horse
    animation = Animation(vertices[::4], faces)
    ply.export_mesh(tmp_path / "base.ply", vertices[0], faces)
    mdd.export(animation, tmp_path / "a.mdd", fps=25)
    return animation, tmp_path


def test_round_trip(cache):
    animation, folder = cache
    back = load(folder / "a.mdd", mesh=folder / "base.ply")
    assert np.array_equal(back.vertices, animation.vertices) and np.array_equal(back.faces, animation.faces)
    assert np.allclose(back.times, np.arange(animation.n_frames) / 25)
    assert "rest_pose" not in back.meta


def test_blender_rest_pose_block(cache):
    animation, folder = cache
    moved = Animation(animation.vertices[1:], animation.faces, times=np.arange(animation.n_frames - 1) / 24)
    mdd.export(moved, folder / "b.mdd", rest_pose=True)
    back = load(folder / "b.mdd", mesh=folder / "base.ply")
    assert np.array_equal(back.vertices, moved.vertices)
    assert np.array_equal(back.meta["rest_pose"], moved.vertices[0])


def test_layout_is_big_endian(cache):
    animation, folder = cache
    data = (folder / "a.mdd").read_bytes()
    assert np.frombuffer(data[:8], ">i4").tolist() == [animation.n_frames, animation.n_vertices]
    first = 8 + 4 * animation.n_frames
    assert np.array_equal(np.frombuffer(data[first:first + 12], ">f4"), animation.vertices[0, 0])


def test_times_that_do_not_increase_are_kept_in_meta(cache):
    animation, folder = cache
    flat = Animation(animation.vertices, animation.faces, times=np.zeros(animation.n_frames))
    mdd.export(flat, folder / "z.mdd")
    back = load(folder / "z.mdd", mesh=folder / "base.ply")
    assert back.times is None and np.all(back.meta["file_times"] == 0)


def test_errors(cache, horse):
    animation, folder = cache
    good = (folder / "a.mdd").read_bytes()
    cases = {
        "truncated.mdd": (good[:-5], "truncated: 13 frames of 8431 points need"),
        "header.mdd": (good[:6], "an MDD header needs 8 bytes"),
        "counts.mdd": (np.array([13, 8000], ">i4").tobytes() + good[8:], "is not 13 frames of 8000 points"),
        "negative.mdd": (np.array([-1, 8431], ">i4").tobytes() + good[8:], "declares -1 frames"),
    }
    for name, (data, message) in cases.items():
        (folder / name).write_bytes(data)
        with pytest.raises(FormatError) as error:
            load(folder / name, mesh=folder / "base.ply")
        assert message in str(error.value) and name in str(error.value), name
    vertices, faces = horse
    ply.export_mesh(folder / "small.ply", vertices[0][:500], faces[faces.max(axis=1) < 500])
    with pytest.raises(FormatError, match="8431 points per frame, but base mesh .*small.ply has 500"):
        load(folder / "a.mdd", mesh=folder / "small.ply")
    with pytest.raises(InputError, match="give its base mesh"):
        load(folder / "a.mdd")
