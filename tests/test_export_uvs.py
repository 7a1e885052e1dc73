"""The input's UVs and materials carried to the rig: a glb with a UV seam and a textured material is
extracted and exported, and the rig's glb draws with the same UVs, material and image."""

import json
import shutil
import struct
import subprocess
import zlib
from pathlib import Path

import numpy as np
import pygltflib
import pytest

from kinskel import synth
from kinskel.cli import main
from kinskel.exchange import gltf
from test_rig import VALIDATOR, _validator_or_skip



def _png(width=4, height=4) -> bytes:
    """A small RGB PNG (a colour ramp)."""
    pixels = np.zeros((height, width, 3), dtype=np.uint8)
    pixels[..., 0] = np.linspace(0, 255, width)[None]
    pixels[..., 1] = np.linspace(0, 255, height)[:, None]
    raw = b"".join(b"\x00" + row.tobytes() for row in pixels)

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


def _seamed(vertices, faces):
    """Split the mesh in two primitives (faces left and right of the median x), each on its own vertices:
    the vertices they share are duplicated, a seam. Returns the two (vertex indices, local triangles)."""
    centre = vertices[0][faces].mean(axis=1)[:, 0]
    parts = []
    for side in (centre <= np.median(centre), centre > np.median(centre)):
        used, local = np.unique(faces[side], return_inverse=True)
        parts.append((used, local.reshape(-1, 3)))
    return parts


class _Doc:
    def __init__(self):
        self.doc = pygltflib.GLTF2(asset=pygltflib.Asset(version="2.0"), scene=0)
        self.data = bytearray()

    def view(self, raw: bytes) -> int:
        while len(self.data) % 4:
            self.data.append(0)
        self.doc.bufferViews.append(pygltflib.BufferView(buffer=0, byteOffset=len(self.data), byteLength=len(raw)))
        self.data += raw
        return len(self.doc.bufferViews) - 1

    def accessor(self, array, kind, component=pygltflib.FLOAT, bounds=False) -> int:
        array = np.ascontiguousarray(array, dtype="<u4" if component == pygltflib.UNSIGNED_INT else "<f4")
        acc = pygltflib.Accessor(bufferView=self.view(array.tobytes()), componentType=component, count=len(array),
                                 type=kind)
        if bounds:
            flat = array.reshape(len(array), -1)
            acc.min, acc.max = flat.min(0).tolist(), flat.max(0).tolist()
        self.doc.accessors.append(acc)
        return len(self.doc.accessors) - 1


def _textured_glb(path: Path, animation, png: bytes):
    """A morph-target glb of ``animation`` in two primitives with a UV seam between them: material 0
    textured with ``png``, material 1 a plain colour. Returns the (N, 2) UVs of its file vertices."""
    V, times = animation.vertices, np.arange(animation.n_frames) / 24.0
    g = _Doc()
    lo, hi = V[0].min(0), V[0].max(0)
    node_targets = []
    all_uv = []
    for k, (used, local) in enumerate(_seamed(V, animation.faces)):
        uv = (V[0][used][:, [0, 1]] - lo[[0, 1]]) / (hi - lo)[[0, 1]] * 0.5 + [0.5 * k, 0.0]
        all_uv.append(uv)
        targets = [{"POSITION": g.accessor(V[t][used] - V[0][used], "VEC3", bounds=True)}
                   for t in range(1, len(V))]
        attributes = pygltflib.Attributes(POSITION=g.accessor(V[0][used], "VEC3", bounds=True),
                                          TEXCOORD_0=g.accessor(uv, "VEC2"))
        node_targets.append(pygltflib.Primitive(attributes=attributes, material=k, targets=targets,
                                                indices=g.accessor(local.reshape(-1), "SCALAR",
                                                                   pygltflib.UNSIGNED_INT)))
    g.doc.meshes.append(pygltflib.Mesh(primitives=node_targets))
    g.doc.nodes.append(pygltflib.Node(mesh=0))
    g.doc.scenes.append(pygltflib.Scene(nodes=[0]))
    g.doc.images.append(pygltflib.Image(name="ramp", mimeType="image/png", bufferView=g.view(png)))
    g.doc.samplers.append(pygltflib.Sampler(magFilter=9729, minFilter=9729))
    g.doc.textures.append(pygltflib.Texture(sampler=0, source=0))
    g.doc.materials += [
        pygltflib.Material(name="skin", pbrMetallicRoughness=pygltflib.PbrMetallicRoughness(
            baseColorFactor=[0.9, 0.8, 0.7, 1.0], baseColorTexture=pygltflib.TextureInfo(index=0))),
        pygltflib.Material(name="paint", pbrMetallicRoughness=pygltflib.PbrMetallicRoughness(
            baseColorFactor=[0.8, 0.1, 0.1, 1.0]))]
    one_hot = np.zeros((len(V), len(V) - 1))
    one_hot[np.arange(1, len(V)), np.arange(len(V) - 1)] = 1.0
    animation_ = pygltflib.Animation(samplers=[pygltflib.AnimationSampler(
        input=g.accessor(times, "SCALAR", bounds=True), output=g.accessor(one_hot.reshape(-1), "SCALAR"),
        interpolation="STEP")], channels=[pygltflib.AnimationChannel(
            sampler=0, target=pygltflib.AnimationChannelTarget(node=0, path="weights"))])
    g.doc.animations.append(animation_)
    g.doc.buffers = [pygltflib.Buffer(byteLength=len(g.data))]
    g.doc.set_binary_blob(bytes(g.data))
    g.doc.save_binary(str(path))
    return np.concatenate(all_uv).astype(np.float32)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """(input glb, its UVs, the PNG, result folder, rig glb with UVs, rig glb exported without them)."""
    folder = tmp_path_factory.mktemp("uvs")
    png = _png()
    animation = synth.generate("snake", faces=1500, frames=6, seed=2).animation()
    source = folder / "snake.glb"
    uv = _textured_glb(source, animation, png)
    out = folder / "snake-skeleton"
    assert main(["extract", str(source), "-o", str(out), "-q"]) == 0
    assert main(["export", str(out), "-q"]) == 0
    shutil.move(out / "uvs.npz", folder / "uvs.npz")  # the same result as an input without UVs gives
    assert main(["export", str(out), "-o", str(folder / "plain.glb"), "-q"]) == 0
    shutil.move(folder / "uvs.npz", out / "uvs.npz")
    return source, uv, png, out, out / "rig.glb", folder / "plain.glb"


def _accessor(doc, index):
    acc, view = doc.accessors[index], doc.bufferViews[doc.accessors[index].bufferView]
    dtype, width = {5126: "<f4", 5125: "<u4", 5123: "<u2"}[acc.componentType], {"VEC2": 2, "VEC3": 3, "VEC4": 4,
                                                                                  "SCALAR": 1}[acc.type]
    start = view.byteOffset + (acc.byteOffset or 0)
    return np.frombuffer(doc.binary_blob(), dtype=dtype, count=acc.count * width, offset=start).reshape(acc.count, -1)


def test_the_rig_draws_with_the_files_uvs_and_materials(exported):
    source, uv, png, out, rig_path, _ = exported
    assert (out / "uvs.npz").is_file()
    doc = pygltflib.GLTF2().load(str(rig_path))
    primitives = doc.meshes[0].primitives
    assert [p.material for p in primitives] == [0, 1]
    np.testing.assert_array_equal(_accessor(doc, primitives[0].attributes.TEXCOORD_0), uv)
    assert [m.name for m in doc.materials] == ["skin", "paint"]
    assert doc.materials[0].pbrMetallicRoughness.baseColorFactor == [0.9, 0.8, 0.7, 1.0]
    assert doc.materials[0].pbrMetallicRoughness.baseColorTexture.index == 0
    assert doc.materials[1].pbrMetallicRoughness.baseColorFactor == pytest.approx([0.8, 0.1, 0.1, 1.0])
    assert doc.textures[0].source == 0 and doc.samplers[0].magFilter == 9729
    image = doc.images[0]
    assert image.mimeType == "image/png"
    view = doc.bufferViews[image.bufferView]
    assert doc.binary_blob()[view.byteOffset:view.byteOffset + view.byteLength] == png
    # the file's own triangles, on its own vertices
    source_doc = pygltflib.GLTF2().load(str(source))
    for mine, theirs in zip(primitives, source_doc.meshes[0].primitives):
        offset = 0 if mine.material == 0 else source_doc.accessors[source_doc.meshes[0].primitives[0]
                                                                  .attributes.POSITION].count
        np.testing.assert_array_equal(_accessor(doc, mine.indices).reshape(-1, 3),
                                      _accessor(source_doc, theirs.indices).reshape(-1, 3) + offset)


def original_count(path) -> int:
    doc = pygltflib.GLTF2().load(str(path))
    return sum(doc.accessors[p.attributes.POSITION].count for p in doc.meshes[0].primitives)


def test_the_skinned_animation_is_the_same(exported):
    source, _, _, out, rig_path, plain_path = exported
    frames, _, _, _ = gltf.read(rig_path)
    frames = frames[:, :original_count(source)]  # the primitives share the vertices: the reader repeats them
    plain, _, _, _ = gltf.read(plain_path)
    original, _, _, _ = gltf.read(source)
    vertex_map = np.load(out / "uvs.npz")["vertex_map"]
    assert frames.shape == original.shape and plain.shape[1] == vertex_map.max() + 1
    diagonal = np.linalg.norm(original[0].max(0) - original[0].min(0))
    assert np.abs(frames - plain[:, vertex_map]).max() < 1e-5 * diagonal
    rms = np.sqrt(np.mean(np.sum((frames - original) ** 2, axis=2))) / diagonal
    welded = gltf.load(source).vertices
    rms_plain = np.sqrt(np.mean(np.sum((plain - welded) ** 2, axis=2))) / diagonal
    print(f"glb: RMS {100 * rms:.3f}% (file vertices), {100 * rms_plain:.3f}% (welded, no UVs)")
    assert rms < 0.02 and rms == pytest.approx(rms_plain, rel=0.2)


def test_an_input_without_uvs_keeps_no_uvs(exported, tmp_path):
    _, _, _, _, _, plain_path = exported
    doc = pygltflib.GLTF2().load(str(plain_path))
    assert doc.meshes[0].primitives[0].attributes.TEXCOORD_0 is None and not doc.materials
    assert "uvs" not in gltf.load(plain_path).meta


def test_the_textured_rig_passes_the_khronos_validator(exported):
    _validator_or_skip()
    run = subprocess.run(["node", str(VALIDATOR), str(exported[4])], capture_output=True, text=True, timeout=60)
    assert run.returncode in (0, 1), run.stderr
    report = json.loads(run.stdout)
    assert report["errors"] == 0, report["messages"]


# ------------------------------------------------------------------------------------------ FBX (bpy)
MAKE_FBX = """
import sys, bpy, numpy as np
folder = sys.argv[1]
data = np.load(folder + "/snake.npz")
V, F = data["vertices"], data["faces"]
bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.frame_start, scene.frame_end, scene.render.fps = 1, len(V), 24
mesh = bpy.data.meshes.new("snake")
mesh.from_pydata(V[0].tolist(), [], F.tolist())
centre = V[0][F].mean(axis=1)[:, 0]
side = (centre > np.median(centre)).astype(int)
for name, colour in (("red", (0.8, 0.1, 0.1, 1.0)), ("blue", (0.1, 0.2, 0.9, 1.0))):
    material = bpy.data.materials.new(name)
    material.use_nodes = True
    material.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = colour
    mesh.materials.append(material)
mesh.polygons.foreach_set("material_index", side)
corners = F.reshape(-1)
lo, hi = V[0].min(0), V[0].max(0)
uv = (V[0][corners][:, :2] - lo[:2]) / (hi - lo)[:2] * 0.5 + np.repeat(side, 3)[:, None] * [0.5, 0.0]
layer = mesh.uv_layers.new(name="UVMap")
layer.data.foreach_set("uv", uv.astype(np.float32).ravel())
mesh.update()
obj = bpy.data.objects.new("snake", mesh)
scene.collection.objects.link(obj)
obj.shape_key_add(name="basis")
for t in range(1, len(V)):
    key = obj.shape_key_add(name=f"frame{t + 1}")
    key.data.foreach_set("co", V[t].ravel())
    for f, value in ((t, 0.0), (t + 1, 1.0), (t + 2, 0.0)):
        key.value = value
        key.keyframe_insert("value", frame=f)
np.savez(folder + "/truth.npz", corners=corners, uv=uv)
bpy.ops.export_scene.fbx(filepath=folder + "/snake.fbx", bake_anim=True, add_leaf_bones=False,
                         bake_anim_use_all_actions=False, bake_anim_use_nla_strips=False)
"""


def test_fbx_uvs_and_material_colours_reach_the_rig(tmp_path):
    from kinskel.exchange import blender

    python = blender.bpy_python()
    if python is None:
        pytest.skip("no bpy environment (" + blender.INSTALL_HINT + ")")
    synth.generate("snake", faces=1500, frames=6, seed=2).save(tmp_path / "snake.npz")
    run = subprocess.run([python, "-c", MAKE_FBX, str(tmp_path)], capture_output=True, text=True, timeout=600)
    if run.returncode != 0 and "No module named 'bpy'" in run.stderr:
        pytest.skip(f"{python} has no bpy")
    assert run.returncode == 0, run.stderr[-2000:]
    out = tmp_path / "snake-skeleton"
    assert main(["extract", str(tmp_path / "snake.fbx"), "-o", str(out), "-q"]) == 0
    assert main(["export", str(out), "-q"]) == 0
    truth = np.load(tmp_path / "truth.npz")
    doc = pygltflib.GLTF2().load(str(out / "rig.glb"))
    assert [(m.name, m.pbrMetallicRoughness.baseColorFactor) for m in doc.materials] == [
        ("red", pytest.approx([0.8, 0.1, 0.1, 1.0], abs=1e-6)), ("blue", pytest.approx([0.1, 0.2, 0.9, 1.0], abs=1e-6))]
    primitives = doc.meshes[0].primitives
    assert [p.material for p in primitives] == [0, 1]
    uv = _accessor(doc, primitives[0].attributes.TEXCOORD_0)
    expected = truth["uv"] * [1.0, -1.0] + [0.0, 1.0]  # glTF's v runs down
    assert len(uv) == len(np.unique(np.column_stack([truth["corners"], np.round(expected, 5)]), axis=0))
    np.testing.assert_allclose(np.unique(np.round(uv, 5), axis=0), np.unique(np.round(expected, 5), axis=0),
                               atol=2e-5)
    uvs = np.load(out / "uvs.npz")
    frames = gltf.read(out / "rig.glb")[0][:, :len(uv)]
    welded = load_animation_of(out).vertices
    assert len(welded) == 6 and np.abs(welded[-1] - welded[0]).max() > 0.1  # the shape keys came through
    original = welded[:, uvs["vertex_map"]]
    diagonal = np.linalg.norm(np.ptp(original[0], axis=0))
    rms = np.sqrt(np.mean(np.sum((frames - original) ** 2, axis=2))) / diagonal
    print(f"fbx: {len(uv)} file vertices of {welded.shape[1]}, rig RMS {100 * rms:.3f}%")
    assert rms < 0.02


def load_animation_of(out):
    from kinskel.result import load_result

    return load_result(out).load_animation()


def test_corner_uvs_split_a_vertex_where_its_corners_differ():
    from kinskel.exchange.blender import corner_uvs

    faces = np.array([[0, 1, 2], [2, 1, 3]])
    corner_uv = np.array([[[0, 0], [1, 0], [0, 1]], [[0.5, 1], [1, 0], [1, 1]]], dtype=np.float32)  # vertex 2 twice
    uvs = corner_uvs(faces, corner_uv, np.array([0, -1]), '[{"name": "m"}]')
    assert len(uvs["uv"]) == 5 and np.bincount(uvs["vertex_map"]).tolist() == [1, 1, 2, 1]
    np.testing.assert_array_equal(uvs["vertex_map"][uvs["faces"]], faces)
    np.testing.assert_allclose(uvs["uv"][uvs["faces"]], corner_uv * [1, -1] + [0, 1])  # glTF's v runs down
    assert json.loads(str(uvs["materials"]))["materials"] == [{"name": "m"}]
