"""glTF 2.0: the real CesiumMan file against its reference sampling, and small files built here with
pygltflib whose motion is known in closed form (skin, morph targets, each interpolation)."""

from __future__ import annotations

import base64
import json

import numpy as np
import pygltflib
import pytest

from conftest import shared_file
from kinskel.errors import FormatError, InputError
from kinskel.exchange import gltf, load


# --------------------------------------------------------------------------- the real file
def _bind_positions(path) -> np.ndarray:
    """POSITION of CesiumMan's single primitive, read with pygltflib alone."""
    doc = pygltflib.GLTF2().load(str(path))
    accessor = doc.accessors[doc.meshes[0].primitives[0].attributes.POSITION]
    view = doc.bufferViews[accessor.bufferView]
    data = base64.b64decode(doc.buffers[view.buffer].uri.split(",", 1)[1])
    start = (view.byteOffset or 0) + (accessor.byteOffset or 0)
    stride = view.byteStride or 12
    return np.ndarray((accessor.count, 3), "<f4", data, start, (stride, 4)).astype(np.float64)


@pytest.mark.parametrize("fps, tolerance", [(24, 1e-6), (None, 1e-5)])
def test_cesiumman_matches_its_reference_sampling(fps, tolerance):
    path = shared_file("CesiumMan.gltf")
    with np.load(shared_file("cesiumman-walk.npz")) as ref:
        ref_vertices, ref_faces, ref_times = ref["vertices"], ref["faces"], ref["times"]
    walk = load(path, fps=fps)
    assert walk.vertices.shape == ref_vertices.shape and walk.n_faces == len(ref_faces)
    # the reference numbers welded vertices as np.unique of bind positions rounded to 1e-6 (sorted by
    # position); ours are in order of first file vertex. vertex_map ties both to the file's vertices.
    _, ref_of_file = np.unique(np.round(_bind_positions(path), 6), axis=0, return_inverse=True)
    vertex_map = walk.meta["vertex_map"]
    assert vertex_map.shape == (3273,)
    ours = np.empty(walk.n_vertices, dtype=np.int64)
    ours[ref_of_file.reshape(-1)] = vertex_map
    assert len(np.unique(ours)) == walk.n_vertices  # one welded vertex of ours for each of theirs
    assert np.array_equal(ours[ref_of_file.reshape(-1)], vertex_map)  # the same file vertices merged
    assert np.array_equal(ours[ref_faces], walk.faces)
    diagonal = np.linalg.norm(np.ptp(ref_vertices[0], axis=0))
    error = np.abs(walk.vertices[:, ours] - ref_vertices).max() / diagonal
    assert error < tolerance
    assert np.allclose(walk.times, ref_times, atol=1e-5)  # the file's 49 keys are 1/24 s apart
    assert walk.meta["animation_index"] == 0


def test_cesiumman_without_welding_keeps_the_seams():
    walk = load(shared_file("CesiumMan.gltf"), weld=False)
    assert walk.n_vertices == 3273 and np.array_equal(walk.meta["vertex_map"], np.arange(3273))
    welded = load(shared_file("CesiumMan.gltf"))
    assert len(welded.boundary_edges) == 0 < len(walk.boundary_edges)  # welding closes the surface


# --------------------------------------------------------------------------- files built here
class Builder:
    """A glTF document assembled with pygltflib, its binary data in one buffer."""

    def __init__(self):
        self.doc = pygltflib.GLTF2(asset=pygltflib.Asset(version="2.0"), scene=0)
        self.data = bytearray()

    def accessor(self, array, kind: str, component=pygltflib.FLOAT) -> int:
        array = np.ascontiguousarray(array, dtype={pygltflib.FLOAT: "<f4",
                                                   pygltflib.UNSIGNED_SHORT: "<u2",
                                                   pygltflib.UNSIGNED_INT: "<u4"}[component])
        while len(self.data) % 4:
            self.data.append(0)
        self.doc.bufferViews.append(pygltflib.BufferView(buffer=0, byteOffset=len(self.data),
                                                         byteLength=array.nbytes))
        self.data += array.tobytes()
        count = len(array) if kind != "SCALAR" or array.ndim else 1
        acc = pygltflib.Accessor(bufferView=len(self.doc.bufferViews) - 1, componentType=component,
                                 count=count, type=kind)
        if kind == "VEC3" and component == pygltflib.FLOAT:
            acc.min, acc.max = array.min(0).tolist(), array.max(0).tolist()
        if kind == "SCALAR" and component == pygltflib.FLOAT:
            acc.min, acc.max = [float(array.min())], [float(array.max())]
        self.doc.accessors.append(acc)
        return len(self.doc.accessors) - 1

    def channel(self, animation, node, path, times, values, interpolation="LINEAR"):
        animation.samplers.append(pygltflib.AnimationSampler(
            input=self.accessor(times, "SCALAR"), output=self.accessor(values, {
                "translation": "VEC3", "scale": "VEC3", "rotation": "VEC4", "weights": "SCALAR"}[path]),
            interpolation=interpolation))
        animation.channels.append(pygltflib.AnimationChannel(
            sampler=len(animation.samplers) - 1, target=pygltflib.AnimationChannelTarget(node=node, path=path)))

    def save(self, path, layout="embedded"):
        doc = self.doc
        if layout == "glb":
            doc.buffers = [pygltflib.Buffer(byteLength=len(self.data))]
            doc.set_binary_blob(bytes(self.data))
            doc.save_binary(str(path))
        elif layout == "external":
            (path.parent / "data 1.bin").write_bytes(bytes(self.data))
            doc.buffers = [pygltflib.Buffer(byteLength=len(self.data), uri="data%201.bin")]
            doc.save_json(str(path))
        else:
            uri = "data:application/octet-stream;base64," + base64.b64encode(bytes(self.data)).decode()
            doc.buffers = [pygltflib.Buffer(byteLength=len(self.data), uri=uri)]
            doc.save_json(str(path))
        return path


def _strip():
    """A strip of quads along x from 0 to 2, with the quads of x > 1 on their own (seam) vertices."""
    xs = np.linspace(0, 2, 9)
    left = np.array([[x, y, 0.0] for x in xs[:5] for y in (0.0, 0.2)])
    right = np.array([[x, y, 0.0] for x in xs[4:] for y in (0.0, 0.2)])  # x = 1 duplicated: a seam
    positions = np.concatenate([left, right])
    quads = [(2 * k, 2 * k + 2, 2 * k + 3, 2 * k + 1) for k in range(4)]
    quads += [(10 + 2 * k, 12 + 2 * k, 13 + 2 * k, 11 + 2 * k) for k in range(4)]
    triangles = np.array([[a, b, c] for a, b, c, d in quads] + [[a, c, d] for a, b, c, d in quads])
    return positions, triangles


def _rz(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _tr(x, y, z):
    m = np.eye(4)
    m[:3, 3] = x, y, z
    return m


def _skinned_file():
    positions, triangles = _strip()
    b = Builder()
    weight1 = np.clip(positions[:, 0] - 0.5, 0, 1)  # 0 up to x = 0.5, 1 from x = 1.5
    joints = np.zeros((len(positions), 4))
    joints[:, 1] = 1
    weights = np.zeros((len(positions), 4))
    weights[:, 0], weights[:, 1] = 1 - weight1, weight1
    attributes = pygltflib.Attributes(POSITION=b.accessor(positions, "VEC3"),
                                      JOINTS_0=b.accessor(joints, "VEC4", pygltflib.UNSIGNED_SHORT),
                                      WEIGHTS_0=b.accessor(weights, "VEC4"))
    b.doc.meshes = [pygltflib.Mesh(primitives=[pygltflib.Primitive(
        attributes=attributes, indices=b.accessor(triangles.reshape(-1), "SCALAR", pygltflib.UNSIGNED_INT))])]
    inverse_bind = np.stack([np.eye(4), _tr(-1, 0, 0)]).transpose(0, 2, 1).reshape(2, 16)  # column-major
    b.doc.skins = [pygltflib.Skin(joints=[1, 2], inverseBindMatrices=b.accessor(inverse_bind, "MAT4"))]
    b.doc.nodes = [pygltflib.Node(mesh=0, skin=0, translation=[10.0, 0.0, 0.0]),  # ignored: skinned
                   pygltflib.Node(children=[2]), pygltflib.Node(translation=[1.0, 0.0, 0.0])]
    b.doc.scenes = [pygltflib.Scene(nodes=[0, 1])]
    bend = pygltflib.Animation(name="bend")
    quarter = [0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)]
    b.channel(bend, 2, "rotation", [0.0, 1.0], [[0, 0, 0, 1.0], quarter])
    b.channel(bend, 1, "translation", [0.0, 0.5], [[0, 0, 0], [0, 3.0, 0]], "STEP")
    lift = pygltflib.Animation(name="lift")
    b.channel(lift, 1, "translation", [0.0, 2.0], [[0, 0, 0], [0, 0, 4.0]])
    b.doc.animations = [bend, lift]
    return b, positions, weight1


def _expected_bend(positions, weight1, t):
    root = _tr(0, 3.0 if t >= 0.5 else 0.0, 0)
    joint1 = root @ _tr(1, 0, 0) @ _rz(np.pi / 2 * min(t, 1.0))
    homogeneous = np.c_[positions, np.ones(len(positions))]
    moved0 = homogeneous @ root.T
    moved1 = homogeneous @ (joint1 @ _tr(-1, 0, 0)).T
    return ((1 - weight1)[:, None] * moved0 + weight1[:, None] * moved1)[:, :3]


@pytest.mark.parametrize("layout", ["embedded", "glb", "external"])
def test_skinned_round_trip_in_every_layout(tmp_path, layout):
    b, positions, weight1 = _skinned_file()
    path = b.save(tmp_path / ("bend.glb" if layout == "glb" else "bend.gltf"), layout)
    animation = load(path)
    assert animation.times.tolist() == [0.0, 0.5, 1.0]  # the union of the channels' keys
    vertex_map = animation.meta["vertex_map"]
    assert animation.n_vertices == 18 and vertex_map.tolist()[8:12] == [8, 9, 8, 9]  # seam welded
    assert len(animation.boundary_edges) == 18  # one connected strip: 8 + 8 long sides, 2 ends
    for frame, t in enumerate(animation.times):
        expected = _expected_bend(positions, weight1, t)
        assert np.allclose(animation.vertices[frame][vertex_map], expected, atol=1e-6)


def test_choosing_an_animation_and_a_frame_rate(tmp_path):
    b, positions, _ = _skinned_file()
    path = b.save(tmp_path / "bend.gltf")
    for choice in ("lift", 1, "1"):
        lift = load(path, animation=choice)
        assert lift.meta["animation"] == "lift" and lift.n_frames == 2
    lift = load(path, animation="lift", fps=10)
    assert lift.n_frames == 21 and lift.times[-1] == pytest.approx(2.0)
    expected = positions + [0, 0, 4.0 * 0.7 / 2]  # linear lift of the root, at t = 0.7
    assert np.allclose(lift.vertices[7][lift.meta["vertex_map"]], expected, atol=1e-6)
    assert load(path).meta["animations"] == ["bend", "lift"]
    with pytest.raises(InputError, match="no animation named 'walk'.*'bend', 'lift'"):
        load(path, animation="walk")
    with pytest.raises(InputError, match="animation index 5 out of range"):
        load(path, animation=5)


def _morph_file(interpolation="LINEAR"):
    positions = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]])
    up = np.zeros((4, 3))
    up[2, 2] = 1.0
    out = np.zeros((4, 3))
    out[:, 0] = [0, 1, 1, 0]
    b = Builder()
    primitive = pygltflib.Primitive(attributes=pygltflib.Attributes(POSITION=b.accessor(positions, "VEC3")),
                                    indices=b.accessor(np.array([0, 1, 2, 0, 2, 3]), "SCALAR",
                                                       pygltflib.UNSIGNED_INT),
                                    targets=[{"POSITION": b.accessor(up, "VEC3")},
                                             {"POSITION": b.accessor(out, "VEC3")}])
    b.doc.meshes = [pygltflib.Mesh(primitives=[primitive], weights=[0.0, 0.5])]
    b.doc.nodes = [pygltflib.Node(mesh=0, translation=[0.0, 0.0, 5.0])]  # applied: not skinned
    b.doc.scenes = [pygltflib.Scene(nodes=[0])]
    animation = pygltflib.Animation(name="wave")
    if interpolation == "CUBICSPLINE":  # in-tangent, value, out-tangent per key; zero tangents
        weights = [0, 0, 0, 0, 0, 0, 0, 0, 1.0, 0.25, 0, 0]
    else:
        weights = [0.0, 0.0, 1.0, 0.25]
    b.channel(animation, 0, "weights", [0.0, 1.0], weights, interpolation)
    b.doc.animations = [animation]
    return b, positions, up, out


@pytest.mark.parametrize("interpolation, blend", [
    ("LINEAR", lambda u: u), ("STEP", lambda u: np.floor(u)),
    ("CUBICSPLINE", lambda u: 3 * u ** 2 - 2 * u ** 3)])  # zero tangents: smoothstep
def test_morph_targets_with_every_interpolation(tmp_path, interpolation, blend):
    b, positions, up, out = _morph_file(interpolation)
    animation = load(b.save(tmp_path / "wave.gltf"), fps=4)
    assert animation.n_frames == 5 and not np.array_equal(animation.vertices[0], animation.vertices[-1])
    for frame, t in enumerate(animation.times):
        w = blend(t)
        expected = positions + w * up + 0.25 * w * out + [0, 0, 5.0]
        assert np.allclose(animation.vertices[frame][animation.meta["vertex_map"]], expected, atol=1e-6)


def test_a_file_without_animation_is_its_rest_pose(tmp_path):
    b, positions, up, out = _morph_file()
    b.doc.animations = []
    animation = load(b.save(tmp_path / "still.gltf"))
    assert animation.n_frames == 1
    assert np.allclose(animation.vertices[0], positions + 0.5 * out + [0, 0, 5.0])
    with pytest.raises(InputError, match="has no animations"):
        load(tmp_path / "still.gltf", animation="walk")


def test_sample_channel_slerps_rotations():
    quarter = [0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)]
    q = gltf.sample_channel([0.0, 2.0], [[0, 0, 0, 1.0], quarter], "LINEAR", [-1.0, 1.0, 3.0], rotation=True)
    assert np.allclose(q[1], [0, 0, np.sin(np.pi / 8), np.cos(np.pi / 8)])  # half the angle
    assert np.allclose(q[0], [0, 0, 0, 1]) and np.allclose(q[2], quarter)  # clamped outside the keys
    assert np.allclose(gltf.quaternion_matrices(np.array(quarter))[:3, :3] @ [1, 0, 0], [0, 1, 0])


def test_malformed_files(tmp_path):
    b, _, _ = _skinned_file()
    glb = b.save(tmp_path / "good.glb", "glb").read_bytes()
    (tmp_path / "cut.glb").write_bytes(glb[: len(glb) // 2])
    (tmp_path / "junk.gltf").write_text("{ this is not json")
    gltf_json = json.loads(b.save(tmp_path / "good.gltf").read_text())
    cases = {"cut.glb": "cut.glb", "junk.gltf": "not a readable glTF file"}
    old = dict(gltf_json, asset={"version": "1.0"})
    (tmp_path / "old.gltf").write_text(json.dumps(old))
    cases["old.gltf"] = "only glTF 2.0"
    past = json.loads(json.dumps(gltf_json))
    past["accessors"][0]["count"] = 10_000
    (tmp_path / "past.gltf").write_text(json.dumps(past))
    cases["past.gltf"] = "accessor 0: reads past the end of its buffer"
    missing = json.loads(json.dumps(gltf_json))
    missing["buffers"][0]["uri"] = "gone.bin"
    (tmp_path / "missing.gltf").write_text(json.dumps(missing))
    cases["missing.gltf"] = "external file 'gone.bin' cannot be read"
    draco = json.loads(json.dumps(gltf_json))
    draco["extensionsRequired"] = ["KHR_draco_mesh_compression"]
    (tmp_path / "draco.gltf").write_text(json.dumps(draco))
    cases["draco.gltf"] = "KHR_draco_mesh_compression"
    empty = json.loads(json.dumps(gltf_json))
    empty["nodes"][0].pop("mesh")
    empty["nodes"][0].pop("skin")
    (tmp_path / "empty.gltf").write_text(json.dumps(empty))
    cases["empty.gltf"] = "the scene has no triangle meshes"
    badjoint = json.loads(json.dumps(gltf_json))
    badjoint["skins"][0]["joints"] = [1, 7]
    (tmp_path / "badjoint.gltf").write_text(json.dumps(badjoint))
    cases["badjoint.gltf"] = "node 7"
    for name, message in cases.items():
        with pytest.raises(FormatError) as error:
            load(tmp_path / name)
        text = str(error.value)
        assert message in text and name in text and "\n" not in text, (name, text)
