"""Property-based tests (hypothesis): random animations written in every format kinskel reads and writes,
then randomly corrupted, fed to the readers; random meshes fed to ``extract``. Nothing may raise anything
but kinskel's own errors (:class:`kinskel.errors.KinskelError`); what does load must be a valid animation.

The budget (examples per test) keeps the file under 30 s; ``KINSKEL_FUZZ=10`` multiplies it for a longer
hunt.
"""

from __future__ import annotations

import os
import re
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import kinskel
from kinskel.animation import Animation
from kinskel.errors import KinskelError
from kinskel.exchange import frames, load, mdd, npz, obj, off, pc2, ply, stl

SCALE = float(os.environ.get("KINSKEL_FUZZ", "1"))


def budget(examples: int):
    return settings(max_examples=max(1, int(examples * SCALE)), deadline=None, derandomize=not
                    os.environ.get("KINSKEL_FUZZ"), suppress_health_check=list(HealthCheck))


# ------------------------------------------------------------------------------------------- writing
def random_animation(seed: int, n: int, m: int, T: int) -> Animation:
    """T frames of n random vertices and m random (non-degenerate-index) triangles."""
    rng = np.random.default_rng(seed)
    vertices = rng.normal(size=(T, n, 3)).astype(np.float32)
    faces = np.stack([rng.choice(n, 3, replace=False) for _ in range(m)])
    faces[0] = [0, 1, 2]
    faces[-1, :] = [n - 3, n - 2, n - 1]  # every reader sees the last vertex used
    return Animation(vertices, faces)


def _two_joint_rig(animation: Animation):
    """A rig of two bones whose motion is some turn, to have kinskel's own .glb writer make a file."""
    from kinskel.rig.core import Rig

    T, n = animation.n_frames, animation.n_vertices
    angles = np.linspace(0.0, 0.5, T)
    transforms = np.tile(np.eye(4), (T, 2, 1, 1))
    transforms[:, 1, 0, 0] = transforms[:, 1, 1, 1] = np.cos(angles)
    transforms[:, 1, 0, 1], transforms[:, 1, 1, 0] = -np.sin(angles), np.sin(angles)
    rest = animation.vertices[0].astype(np.float64)
    second = (rest[:, 0] > np.median(rest[:, 0])).astype(np.int64)
    return Rig(joint_names=["a", "b"], parents=np.array([-1, 0]), heads=np.array([0, 1]),
               tails=np.array([1, 2]), rest_positions=np.zeros((2, 3)), tail_positions=np.ones((2, 3)),
               transforms=transforms, local_rotations=transforms[..., :3, :3],
               joint_positions=np.zeros((T, 2, 3)),
               indices=np.stack([second, 1 - second, second, second], axis=1),
               weights=np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)), rest_vertices=rest, faces=animation.faces,
               times=np.arange(T) / 24.0, segments=second)


def _ascii_stl(path: Path, vertices, faces) -> None:
    rows = ["solid fuzz"]
    for face in faces:
        rows += ["facet normal 0 0 0", " outer loop"]
        rows += [f"  vertex {x!r} {y!r} {z!r}" for x, y, z in vertices[face].astype(float).tolist()]
        rows += [" endloop", "endfacet"]
    path.write_text("\n".join(rows + ["endsolid fuzz"]) + "\n")


FORMATS = ["npz", "npy", "obj", "ply", "ply-ascii", "off", "stl", "stl-ascii", "obj-frames",
           "ply-frames", "off-frames", "stl-frames", "pc2", "mdd", "mdd-rest", "glb"]
"""Every way kinskel stores an animation (``-frames``: a folder of one file per frame)."""


def write(kind: str, animation: Animation, folder: Path) -> tuple[Path, dict, list[Path]]:
    """Write ``animation`` as ``kind`` into ``folder``: the path to load, the load options, and the files
    that make it up (any of which a test may corrupt)."""
    frame0 = animation.vertices[0]
    if kind == "npz":
        npz.export(animation, folder / "a.npz")
        return folder / "a.npz", {}, [folder / "a.npz"]
    if kind.endswith("-frames"):
        fmt = kind.split("-")[0]
        files = frames.export(animation, folder / "frames", fmt)
        return folder / "frames", {}, files
    if kind in ("obj", "ply", "off", "stl"):
        path = folder / f"a.{kind}"
        {"obj": obj, "ply": ply, "off": off, "stl": stl}[kind].export_mesh(path, frame0, animation.faces)
        return path, {}, [path]
    if kind == "ply-ascii":
        ply.export_mesh(folder / "a.ply", frame0, animation.faces, ascii=True)
        return folder / "a.ply", {}, [folder / "a.ply"]
    if kind == "stl-ascii":
        _ascii_stl(folder / "a.stl", frame0, animation.faces)
        return folder / "a.stl", {}, [folder / "a.stl"]
    base = folder / "base.obj"
    obj.export_mesh(base, frame0, animation.faces)
    if kind == "npy":
        np.save(folder / "a.npy", animation.vertices)
        return folder / "a.npy", {"mesh": base}, [folder / "a.npy", base]
    if kind == "pc2":
        pc2.export(animation, folder / "a.pc2")
        return folder / "a.pc2", {"mesh": base}, [folder / "a.pc2", base]
    if kind in ("mdd", "mdd-rest"):
        mdd.export(animation, folder / "a.mdd", rest_pose=kind == "mdd-rest")
        return folder / "a.mdd", {"mesh": base}, [folder / "a.mdd", base]
    if kind == "glb":
        from kinskel.rig import glb
        glb.export(_two_joint_rig(animation), folder / "a.glb")
        return folder / "a.glb", {}, [folder / "a.glb"]
    raise AssertionError(kind)


# ------------------------------------------------------------------------------------------- corrupting
def _lines(data: bytes) -> list[bytes]:
    return data.split(b"\n")


def corrupt(data: bytes, how: str, draw) -> bytes:
    """``data`` damaged in the way ``how`` names, with positions and values drawn by hypothesis."""
    if how == "empty":
        return b""
    if how == "truncate":
        return data[:draw(st.integers(0, max(len(data) - 1, 0)))]
    if how == "flip":
        out = bytearray(data)
        for _ in range(draw(st.integers(1, 8))):
            if out:
                out[draw(st.integers(0, len(out) - 1))] ^= draw(st.integers(1, 255))
        return bytes(out)
    if how == "flip-head":  # binary headers and counts live in the first bytes
        out = bytearray(data)
        if out:
            out[draw(st.integers(0, min(len(out), 100) - 1))] = draw(st.integers(0, 255))
        return bytes(out)
    if how == "int32":  # a header field overwritten by an odd 32-bit value
        out = bytearray(data)
        if len(out) >= 4:
            at = draw(st.integers(0, min(len(out), 96) - 4))
            value = draw(st.sampled_from([0, 1, -1, 2, 3, 2**31 - 1, -2**31, 10**6, 0x7F800000,
                                          0x7FC00000, 0xFF800000]))
            order = draw(st.sampled_from(["<", ">"]))
            out[at:at + 4] = np.array([value], dtype=np.uint32 if value > 2**31 - 1 else np.int32
                                      ).astype(order + "u4" if value > 2**31 - 1 else order + "i4").tobytes()
        return bytes(out)
    lines = _lines(data)
    if how == "insert-line":
        garbage = draw(st.sampled_from([b"garbage", b"v 1 2", b"f 1 2", b"f 0 0 0", b"f 1 2 99999",
                                        b"v nan inf 1", b"3 0 1", b"vertex 1 2 3", b"\x00\xff\xfe",
                                        b"end_header", b"element vertex 5", b"1e999 0 0", b"-"]))
        lines.insert(draw(st.integers(0, len(lines))), garbage)
        return b"\n".join(lines)
    if how == "delete-line":
        if lines:
            del lines[draw(st.integers(0, len(lines) - 1))]
        return b"\n".join(lines)
    if how == "count":  # a number of the first lines (a header count) changed
        head = data[:300]
        numbers = list(re.finditer(rb"-?\d+", head))
        if not numbers:
            return data
        match = numbers[draw(st.integers(0, len(numbers) - 1))]
        value = draw(st.sampled_from([b"0", b"-1", b"1", b"2", b"7", b"99999999999", b"4294967296",
                                      b"abc", b""]))
        return data[:match.start()] + value + data[match.end():]
    if how == "field":
        return _corrupt_structure(data, draw)
    raise AssertionError(how)


CORRUPTIONS = ["empty", "truncate", "flip", "flip-head", "int32", "insert-line", "delete-line", "count",
               "field"]

ODD_VALUES = [None, -1, 0, 1, 2**31, 10**12, 1.5, -0.0, "x", "", [], [0], {}, {"a": 1}, True, float("nan")]


def _corrupt_structure(data: bytes, draw) -> bytes:
    """A glb whose JSON has one field set to an odd value, or an npz with one array of another shape or
    type; other files are returned as they are."""
    import io
    import json
    import struct

    if data[:4] == b"glTF":
        length = struct.unpack_from("<I", data, 12)[0]
        doc = json.loads(data[20:20 + length])
        paths = []

        def walk(node, path):
            paths.append(path)
            children = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) \
                else ()
            for key, child in children:
                walk(child, path + [key])
        walk(doc, [])
        path = draw(st.sampled_from(paths[1:]))
        parent = doc
        for key in path[:-1]:
            parent = parent[key]
        parent[path[-1]] = draw(st.sampled_from(ODD_VALUES))
        text = json.dumps(doc).encode()
        text += b" " * (-len(text) % 4)
        rest = data[20 + length:]
        return (b"glTF" + struct.pack("<II", 2, 20 + len(text) + len(rest)) + struct.pack("<I", len(text))
                + b"JSON" + text + rest)
    if data[:2] == b"PK":
        with np.load(io.BytesIO(data)) as archive:
            arrays = {k: archive[k] for k in archive.files}
        name = draw(st.sampled_from(sorted(arrays)))
        arrays[name] = draw(st.sampled_from([
            np.zeros(0), np.zeros((2, 3, 3, 3)), np.array("text"), arrays[name].astype(np.float16),
            arrays[name].astype(np.complex64), arrays[name].astype(bool), arrays[name][..., :2],
            arrays[name].reshape(-1), arrays[name].astype(np.uint8), -arrays[name].astype(np.int64),
            np.full(arrays[name].shape, np.nan), np.array([[0, 1, 2]], dtype=np.uint64) * 2**63]))
        out = io.BytesIO()
        np.savez(out, **arrays)
        return out.getvalue()
    return data


def check_valid(animation) -> None:
    """What a reader returns is a valid animation."""
    assert isinstance(animation, Animation)
    V, F = animation.vertices, animation.faces
    assert V.ndim == 3 and V.shape[2] == 3 and V.shape[0] >= 1 and V.shape[1] >= 1
    assert V.dtype in (np.float32, np.float64) and np.isfinite(V).all()
    assert F.ndim == 2 and F.shape[1] == 3 and len(F) >= 1 and F.dtype == np.int64
    assert F.min() >= 0 and F.max() < V.shape[1]
    if animation.times is not None:
        assert animation.times.shape == (V.shape[0],)


def load_or_kinskel_error(path, options):
    try:
        result = load(path, **options)
    except KinskelError as error:
        text = str(error)
        assert text and "\n" not in text, repr(text)
        return None
    check_valid(result)
    return result


# ------------------------------------------------------------------------------------------- readers
sizes = st.tuples(st.integers(0, 2**31), st.integers(3, 60), st.integers(1, 40), st.integers(1, 4))


@budget(40)
@given(kind=st.sampled_from(FORMATS), size=sizes)
def test_every_format_reads_back_what_kinskel_wrote(kind, size):
    animation = random_animation(*size)
    with tempfile.TemporaryDirectory() as tmp:
        path, options, _ = write(kind, animation, Path(tmp))
        result = load(path, **options)
    check_valid(result)
    if kind in ("obj", "ply", "ply-ascii", "off", "stl", "stl-ascii", "glb"):
        assert result.n_frames == 1 or kind == "glb"
    else:
        assert result.n_frames == animation.n_frames
    if not kind.startswith(("stl", "glb")):  # STL and glTF weld vertices by position
        expected = animation.vertices if result.n_frames > 1 else animation.vertices[:1]
        assert np.array_equal(result.vertices.astype(np.float32), expected)  # text holds float32 exactly
        assert np.array_equal(result.faces, animation.faces)


@budget(400)
@given(kind=st.sampled_from(FORMATS), size=sizes, how=st.sampled_from(CORRUPTIONS), data=st.data())
def test_corrupted_files_give_kinskel_errors_or_valid_animations(kind, size, how, data):
    animation = random_animation(*size)
    with tempfile.TemporaryDirectory() as tmp:
        path, options, files = write(kind, animation, Path(tmp))
        victim = files[data.draw(st.integers(0, len(files) - 1))]
        victim.write_bytes(corrupt(victim.read_bytes(), how, data.draw))
        load_or_kinskel_error(path, options)


@budget(40)
@given(kind=st.sampled_from(["obj", "ply", "off", "stl", "npz"]), data=st.data())
def test_random_bytes_are_never_a_crash(kind, data):
    junk = data.draw(st.one_of(st.binary(max_size=300),
                               st.text(alphabet="vf0123456789 -.#\neE/naif", max_size=200).map(str.encode)))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"junk.{kind}"
        path.write_bytes(junk)
        load_or_kinskel_error(path, {})


# ------------------------------------------------------------------------------------------- extract
def grid_tube(nu: int, nz: int, closed_ends: bool):
    """A tube of nu x nz vertices (optionally capped): a small valid surface to cut faces from."""
    u, z = np.meshgrid(np.linspace(0, 2 * np.pi, nu, endpoint=False), np.linspace(0, 3, nz), indexing="ij")
    V = np.stack([np.cos(u), np.sin(u), z], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nu), np.arange(nz - 1), indexing="ij")
    a, b = i * nz + j, ((i + 1) % nu) * nz + j
    c, d = ((i + 1) % nu) * nz + j + 1, i * nz + j + 1
    F = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    if closed_ends:
        V = np.vstack([V, [[0, 0, 0], [0, 0, 3]]])
        bottom, top = len(V) - 2, len(V) - 1
        ring = np.arange(nu)
        F = np.vstack([F, np.stack([np.full(nu, bottom), ((ring + 1) % nu) * nz, ring * nz], 1),
                       np.stack([np.full(nu, top), ring * nz + nz - 1, ((ring + 1) % nu) * nz + nz - 1], 1)])
    return V, F


def bend(V, T: int, seed: int):
    """T frames of V, the upper half turning about x by a random angle."""
    rng = np.random.default_rng(seed)
    out = np.empty((T, len(V), 3))
    for t in range(T):
        theta = rng.uniform(-1, 1) * t / max(T - 1, 1)
        c, s = np.cos(theta), np.sin(theta)
        w = np.clip(V[:, 2] - 1.0, 0, 1)[:, None]
        out[t] = (1 - w) * V + w * (V @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]]).T)
    return out


def extract_or_kinskel_error(vertices, faces):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            result = kinskel.extract(vertices, faces)
        except KinskelError as error:
            assert str(error) and "\n" not in str(error)
            return None
    s = result.skeleton
    n = np.asarray(vertices).shape[-2]
    assert result.segments.shape == result.deviation.shape == result.f.shape == (n,)
    assert np.isfinite(result.f).all() and np.isfinite(result.deviation).all()
    assert np.isfinite(s.positions).all()
    if len(s.edges):
        assert s.edges.min() >= 0 and s.edges.max() < len(s.nodes)
    return result


@budget(25)
@given(seed=st.integers(0, 2**31), nu=st.integers(3, 10), nz=st.integers(2, 10), capped=st.booleans(),
       T=st.integers(1, 4), keep=st.floats(0.05, 1.0))
def test_extract_on_random_subsets_of_faces(seed, nu, nz, capped, T, keep):
    V, F = grid_tube(nu, nz, capped)
    rng = np.random.default_rng(seed)
    chosen = F[rng.random(len(F)) < keep]
    if len(chosen) == 0:
        chosen = F[:1]
    extract_or_kinskel_error(bend(V, T, seed), chosen)


@budget(25)
@given(seed=st.integers(0, 2**31), n=st.integers(1, 40), m=st.integers(0, 60), T=st.integers(1, 3),
       spread=st.sampled_from([0.0, 1e-30, 1e-6, 1.0, 1e6, 1e30]))
def test_extract_on_random_triangle_soups(seed, n, m, T, spread):
    rng = np.random.default_rng(seed)
    V = rng.normal(size=(T, n, 3)) * spread
    F = rng.integers(0, n, size=(m, 3))
    extract_or_kinskel_error(V, F)


@budget(25)
@given(seed=st.integers(0, 2**31), nu=st.integers(3, 8), nz=st.integers(2, 8), T=st.integers(1, 3),
       value=st.sampled_from([np.nan, np.inf, -np.inf, 1e308, 0.0]), count=st.integers(0, 5),
       dtype=st.sampled_from([np.float16, np.float32, np.float64, np.int32]),
       degenerate=st.integers(0, 4))
def test_extract_on_damaged_vertex_arrays(seed, nu, nz, T, value, count, dtype, degenerate):
    V, F = grid_tube(nu, nz, False)
    frames_ = bend(V, T, seed)
    rng = np.random.default_rng(seed)
    for _ in range(count):  # special values
        frames_[rng.integers(T), rng.integers(len(V)), rng.integers(3)] = value
    for _ in range(degenerate):  # faces collapsed to an edge or a point, vertices stacked
        face = F[rng.integers(len(F))]
        frames_[:, face[1]] = frames_[:, face[0]]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # casting inf/nan to int
        cast = frames_.astype(dtype)
    extract_or_kinskel_error(cast, F)


@budget(20)
@given(faces=st.lists(st.lists(st.integers(-3, 12), min_size=0, max_size=4), max_size=12),
       n=st.integers(0, 10), T=st.integers(0, 2), dims=st.integers(1, 4))
def test_extract_on_arrays_of_any_shape(faces, n, T, dims):
    try:
        F = np.array(faces)
    except ValueError:  # ragged lists: not even an array
        F = np.array(faces, dtype=object)
    V = np.random.default_rng(n).normal(size=(T, n, dims))
    extract_or_kinskel_error(V, F)


# ------------------------------------------------------------------------------------------- determinism
@pytest.fixture(scope="module")
def snake(tmp_path_factory):
    from kinskel import synth

    path = tmp_path_factory.mktemp("snake") / "snake.npz"
    synth.generate("snake", faces=3000, frames=6, seed=2).save(path)
    return path


def _extract_cli(source: Path, out: Path, seed: str) -> dict:
    """``kinskel extract`` in a fresh interpreter (its own hash seed), returning skeleton.json and fields."""
    import subprocess
    import sys

    env = dict(os.environ, PYTHONHASHSEED=seed)
    proc = subprocess.run([sys.executable, "-m", "kinskel", "extract", str(source), "-o", str(out), "-q"],
                          capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stderr
    with np.load(out / "fields.npz") as fields:
        arrays = {k: fields[k] for k in fields.files}
    return {"text": (out / "skeleton.json").read_text(), "fields": arrays}


def _without_timings(text: str) -> str:
    import json

    from kinskel.exchange.skeleton_json import dumps

    doc = json.loads(text)
    doc.pop("timings", None)
    return dumps(doc)


def test_the_same_input_gives_the_same_skeleton_json_byte_for_byte(snake, tmp_path):
    a = _extract_cli(snake, tmp_path / "a", "1")
    b = _extract_cli(snake, tmp_path / "b", "2")
    assert '"timings"' in a["text"]  # the only part that may differ
    assert _without_timings(a["text"]) == _without_timings(b["text"])
    assert a["fields"].keys() == b["fields"].keys()
    for key in a["fields"]:
        assert np.array_equal(a["fields"][key], b["fields"][key]), key


def test_renumbered_vertices_give_the_same_skeleton_json(snake, tmp_path):
    """The same nodes (kind, position, f, per-frame positions), the same edges between them, the same
    feature points and node vertices (renumbered), and the same segments, only named by the new
    numbers."""
    import json

    with np.load(snake) as data:
        V, F = data["vertices"], data["faces"]
    n = V.shape[1]
    perm = np.random.default_rng(5).permutation(n)  # new index -> old index
    inverse = np.empty(n, dtype=np.int64)
    inverse[perm] = np.arange(n)
    np.savez(tmp_path / "renumbered.npz", vertices=V[:, perm], faces=inverse[F])
    a = _extract_cli(snake, tmp_path / "a", "0")
    b = _extract_cli(tmp_path / "renumbered.npz", tmp_path / "b", "0")
    doc_a, doc_b = json.loads(a["text"]), json.loads(b["text"])
    for key in ("counts", "frames", "parameters", "reeb", "warnings"):
        assert doc_a.get(key) == doc_b.get(key), key
    assert sorted(inverse[doc_a["feature_points"]].tolist()) == sorted(doc_b["feature_points"])
    diagonal = float(np.linalg.norm(np.ptp(V[0], axis=0)))
    match = {}
    for node in doc_a["nodes"]:  # each node of a is one node of b: same kind, same place
        candidates = [m for m in doc_b["nodes"] if m["kind"] == node["kind"]]
        distance = [np.abs(np.subtract(m["positions"], node["positions"])).max() for m in candidates]
        best = candidates[int(np.argmin(distance))]
        assert min(distance) < 1e-5 * diagonal, node["id"]
        assert best["critical"] == node["critical"] and abs(best["f"] - node["f"]) < 1e-5 * diagonal
        if node["vertex"] is not None:
            assert best["vertex"] == inverse[node["vertex"]]
        match[node["id"]] = best["id"]
    assert len(set(match.values())) == len(match) == len(doc_b["nodes"])
    edges_a = {frozenset((match[i], match[j])) for i, j in doc_a["edges"]}
    assert edges_a == {frozenset(e) for e in doc_b["edges"]}
    # segment k of a is the segment of the matched edge in b, vertex for vertex
    edge_index_b = {frozenset(e): k for k, e in enumerate(doc_b["edges"])}
    to_b = np.array([edge_index_b[frozenset((match[i], match[j]))] for i, j in doc_a["edges"]])
    segments_a, segments_b = a["fields"]["segments"], b["fields"]["segments"]
    assert np.array_equal(np.where(segments_a >= 0, to_b[segments_a], -1), segments_b[inverse])
    assert np.allclose(a["fields"]["deviation"], b["fields"]["deviation"][inverse], rtol=1e-9, atol=0)


# ------------------------------------------------------------------------------------------- numeric range
@pytest.fixture(scope="module")
def snake_reference(snake):
    with np.load(snake) as data:
        V, F = data["vertices"].astype(np.float64), data["faces"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return V, F, kinskel.extract(V, F)


def _same_skeleton_up_to_scale(reference, result, scale, tolerance):
    a, b = reference.skeleton, result.skeleton
    assert a.counts() == b.counts()
    assert sorted(a.kinds.tolist()) == sorted(b.kinds.tolist())
    pa, pb = a.positions, b.positions / scale  # (T, N, 3) every node in every frame
    distance = np.linalg.norm(pa[0][:, None] - pb[0][None], axis=2)
    distance[a.kinds[:, None] != b.kinds[None]] = np.inf
    nearest = distance.argmin(axis=1)
    assert len(set(nearest.tolist())) == len(nearest)
    assert np.abs(pa - pb[:, nearest]).max() <= tolerance


@pytest.mark.parametrize("scale", [1e-4, 1e-2, 1.0, 1e2, 1e4])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_the_same_skeleton_at_every_scale_and_precision(snake_reference, scale, dtype):
    V, F, reference = snake_reference
    diagonal = float(np.linalg.norm(np.ptp(V[0], axis=0)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = kinskel.extract((V * scale).astype(dtype), F)
    tolerance = (1e-9 if dtype == np.float64 else 1e-5) * diagonal
    _same_skeleton_up_to_scale(reference, result, scale, tolerance)
    assert np.array_equal(result.segments, reference.segments)
    assert np.allclose(result.f / scale, reference.f, rtol=0, atol=tolerance)


def test_float16_input_is_accepted_and_gives_the_same_skeleton(snake_reference):
    V, F, reference = snake_reference
    half = V.astype(np.float16)
    assert kinskel.Animation(half, F).vertices.dtype == np.float32  # upcast once, on validation
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = kinskel.extract(half, F)
    diagonal = float(np.linalg.norm(np.ptp(V[0], axis=0)))
    # float16 rounds coordinates to 1/2048 of their size: the same skeleton, within that rounding
    _same_skeleton_up_to_scale(reference, result, 1.0, 0.01 * diagonal)
    assert np.mean(result.segments == reference.segments) > 0.98


# ------------------------------------------------------------------------------------------- memory
def _long_tube(n_frames: int):
    V, F = grid_tube(20, 12, False)  # 240 vertices
    return bend(V, n_frames, 3).astype(np.float32), F


def _traced_peak(function, *args, **kwargs):
    """(result, peak bytes of traced allocations above what was allocated before the call)."""
    import tracemalloc

    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        result = function(*args, **kwargs)
        return result, tracemalloc.get_traced_memory()[1] - before
    finally:
        tracemalloc.stop()


@pytest.mark.parametrize("kind", ["npy", "pc2"])
def test_point_caches_are_memory_mapped_not_copied(tmp_path, kind):
    vertices, faces = _long_tube(3000)  # 8.6 MB of float32 frames
    path, options, _ = write(kind, Animation(vertices, faces), tmp_path)
    animation, peak = _traced_peak(load, path, **options)
    assert np.array_equal(animation.vertices, vertices)
    assert animation.vertices.dtype == np.float32
    assert peak < 0.7 * vertices.nbytes  # validation's blockwise check, never the frames themselves


def test_validation_keeps_float32_and_float64_frames_without_a_copy():
    vertices, faces = _long_tube(50)
    for frames_ in (vertices, vertices.astype(np.float64)):
        assert Animation(frames_, faces).vertices is frames_ or \
            np.shares_memory(Animation(frames_, faces).vertices, frames_)
    swapped = vertices.astype(">f4")  # a big-endian file's frames: one native copy, same precision
    assert Animation(swapped, faces).vertices.dtype == np.float32


def test_joint_refinement_makes_no_copy_of_the_frames():
    from kinskel.joints import refine_joints

    vertices, faces = _long_tube(3000)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = kinskel.extract(vertices[:50], faces, refine_joints=False)
    assert result.skeleton.motion_nodes
    _, peak = _traced_peak(refine_joints, result.skeleton, result.segments, vertices, result.f)
    # subsets of the frames near each joint (cast to float64 by the fits) and blocks of frames: about
    # 1.5x these float32 frames here; casting the whole animation to float64 first made it 8.8x
    assert peak < 2.0 * vertices.nbytes


def test_extract_needs_little_more_than_the_frames_themselves():
    vertices, faces = _long_tube(3000)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        kinskel.extract(vertices[:3], faces)  # compiled kernels and caches load once per process
        _, peak = _traced_peak(kinskel.extract, vertices, faces)
    assert peak < 1.5 * vertices.nbytes
