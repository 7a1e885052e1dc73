"""PC2 point caches: round trip with a base mesh, and malformed caches."""

from __future__ import annotations

import numpy as np
import pytest

from kinskel.animation import Animation
from kinskel.errors import FormatError, InputError
from kinskel.exchange import load, obj, pc2


@pytest.fixture()
def cache(tmp_path, horse):
    vertices, faces = horse
    animation = Animation(vertices[::4], faces)
    obj.export_mesh(tmp_path / "base.obj", vertices[0], faces)
    pc2.export(animation, tmp_path / "a.pc2", start_frame=10, sample_rate=2)
    return animation, tmp_path


def test_round_trip(cache):
    animation, folder = cache
    back = load(folder / "a.pc2", mesh=folder / "base.obj", fps=20)
    assert np.array_equal(back.vertices, animation.vertices) and np.array_equal(back.faces, animation.faces)
    assert back.meta["frame_numbers"][:3].tolist() == [10, 12, 14]
    assert back.times[:2].tolist() == [0.5, 0.6]
    assert load(folder / "a.pc2", faces=animation.faces).times is None


def test_layout_is_blenders(cache):
    animation, folder = cache
    data = (folder / "a.pc2").read_bytes()
    assert data[:12] == b"POINTCACHE2\0"
    version, points = np.frombuffer(data[12:20], "<i4")
    start, rate = np.frombuffer(data[20:28], "<f4")
    samples = np.frombuffer(data[28:32], "<i4")[0]
    assert (version, points, start, rate, samples) == (1, animation.n_vertices, 10, 2, animation.n_frames)
    assert np.array_equal(np.frombuffer(data[32:44], "<f4"), animation.vertices[0, 0])


def test_errors(cache, horse):
    animation, folder = cache
    good = (folder / "a.pc2").read_bytes()
    cases = {
        "truncated.pc2": (good[:-5], "truncated: 13 samples of 8431 points need"),
        "header.pc2": (good[:20], "truncated: the PC2 header needs 32 bytes"),
        "magic.pc2": (b"POINTCACHE3\0" + good[12:], "not a PC2 file"),
        "version.pc2": (good[:12] + np.int32(2).tobytes() + good[16:], "PC2 version 2"),
        "long.pc2": (good + b"\0" * 12, "12 bytes after the 13 samples"),
        "empty.pc2": (good[:28] + np.int32(0).tobytes(), "declares 0 frames"),
    }
    for name, (data, message) in cases.items():
        (folder / name).write_bytes(data)
        with pytest.raises(FormatError) as error:
            load(folder / name, mesh=folder / "base.obj")
        assert message in str(error.value) and name in str(error.value), name
    vertices, faces = horse
    small = faces[faces.max(axis=1) < 500]
    obj.export_mesh(folder / "small.obj", vertices[0][:500], small)
    with pytest.raises(FormatError, match="8431 points per frame, but base mesh .*small.obj has 500 vertices"):
        load(folder / "a.pc2", mesh=folder / "small.obj")
    with pytest.raises(InputError, match="holds no faces; give its base mesh"):
        load(folder / "a.pc2")
