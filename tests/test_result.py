"""``kinskel.save`` and ``kinskel.load_result``: the result folder (kinskel.result)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import kinskel
from kinskel import synth
from kinskel.errors import FormatError, InputError, OutputError


@pytest.fixture(scope="module")
def extracted():
    animation = synth.generate("snake", faces=2000, frames=6).animation()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return animation, kinskel.extract(animation, persistence=0.02)


def test_save_then_load_gives_the_same_skeleton_fields_and_parameters(extracted, tmp_path):
    animation, result = extracted
    files = kinskel.save(result, tmp_path / "out", animation)
    assert files == ["skeleton.json", "fields.npz", "segments.ply", "deviation.ply", "segments.obj"]
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(files)
    saved = kinskel.load_result(tmp_path / "out")
    assert saved.params == result.params and saved.params.persistence == 0.02
    assert saved.input == result.input and saved.warnings == result.warnings
    np.testing.assert_array_equal(saved.skeleton.edges, result.skeleton.edges)
    assert [n.kind for n in saved.skeleton.nodes] == [n.kind for n in result.skeleton.nodes]
    for mine, theirs in zip(saved.skeleton.nodes, result.skeleton.nodes):
        np.testing.assert_allclose(mine.positions, theirs.positions, atol=1e-6)
        assert (mine.vertex, mine.critical, mine.piece) == (theirs.vertex, theirs.critical, theirs.piece)
    for name in ("deviation", "f", "segments"):
        np.testing.assert_array_equal(getattr(saved, name), getattr(result, name))
    np.testing.assert_array_equal(saved.feature_points, result.feature_points)
    np.testing.assert_array_equal(saved.reeb_arc, result.reeb.vertex_arc)
    assert saved.segments.dtype == np.int64 and saved.n_frames == animation.n_frames


def test_save_keeps_an_earlier_result_unless_told(extracted, tmp_path):
    animation, result = extracted
    assert kinskel.save(result, tmp_path, None) == ["skeleton.json", "fields.npz"]  # no meshes without it
    before = (tmp_path / "skeleton.json").read_bytes()
    with pytest.raises(OutputError, match="--overwrite"):
        kinskel.save(result, tmp_path, animation)
    assert (tmp_path / "skeleton.json").read_bytes() == before
    kinskel.save(result, tmp_path, animation, overwrite=True)
    assert (tmp_path / "segments.ply").is_file()


def test_the_animation_is_read_from_where_skeleton_json_says(extracted, tmp_path):
    animation, result = extracted
    example = synth.generate("snake", faces=2000, frames=6)
    example.save(tmp_path / "snake.npz")
    source = kinskel.load(tmp_path / "snake.npz")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        kinskel.save(kinskel.extract(source), tmp_path / "out", source)
    saved = kinskel.load_result(tmp_path / "out")
    assert saved.animation_path() == str(tmp_path / "snake.npz")
    np.testing.assert_array_equal(saved.load_animation().vertices, source.vertices)
    other = synth.generate("snake", faces=1000, frames=6)
    other.save(tmp_path / "other.npz")
    with pytest.raises(InputError, match="other.npz: has .* vertices, but the result"):
        saved.load_animation(tmp_path / "other.npz")
    (tmp_path / "snake.npz").unlink()
    with pytest.raises(InputError, match="cannot find the animation .* --input"):
        saved.load_animation()


def test_a_damaged_folder_names_the_file(extracted, tmp_path):
    animation, result = extracted
    with pytest.raises(InputError, match="no such folder"):
        kinskel.load_result(tmp_path / "none")
    with pytest.raises(InputError, match="no skeleton.json"):
        kinskel.load_result(tmp_path)
    kinskel.save(result, tmp_path / "out")
    (tmp_path / "out" / "fields.npz").write_bytes(b"not an archive")
    with pytest.raises(FormatError, match="fields.npz: not a readable .npz"):
        kinskel.load_result(tmp_path / "out")
    np.savez(tmp_path / "out" / "fields.npz", deviation=result.deviation)
    with pytest.raises(FormatError, match="fields.npz: no array 'f'"):
        kinskel.load_result(tmp_path / "out")
    (tmp_path / "out" / "fields.npz").unlink()
    with pytest.raises(FormatError, match="fields.npz: no such file"):
        kinskel.load_result(tmp_path / "out")


def test_skeleton_json_text_is_json_dumps_with_indent_1_to_the_byte():
    import json

    from kinskel.exchange.skeleton_json import dumps

    nan, inf = float("nan"), float("inf")
    doc = {"a": [1.0, 2, True, None, nan, inf, -inf, np.float64(0.1)], 1: {}, 2.5: [], None: [[]],
           True: "é\u2028\"\\", False: [[1.0, 2.0], [3.5, nan], (1, 2)], "t": (0.1, 0.2),
           "deep": [[[1e300, -0.0, 5e-324]]], "bools": [True, False], "ints": [1, 2, 3], "e": "",
           "rows": [[1.0, 2.0], [3.0]], "empty row": [[1.0], []], "text row": [[1.0], "a,b]"],
           "dict row": [[1.0], {2.0: 1}], "inf row": [[1.0, inf]], "rows of tuples": [(0.5,), [0.25, 0.125]],
           "strings": ["a", "[1,2]"], "scalar after row": [[1.0], 2.0], nan: 1, -inf: [[-inf]], 3: [[[]]],
           "nodes": [{"positions": np.random.default_rng(0).random((4, 3)).tolist(), "f": 0.5}]}
    assert dumps(doc) == json.dumps(doc, indent=1) + "\n"
    with pytest.raises(TypeError):
        dumps({"count": np.int64(1)})
