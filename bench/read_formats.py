"""Read times of every format kinskel reads, on the same animation: the Horse (49 frames, 8431 vertices).

    /work/venv/bin/python bench/read_formats.py [--runs 5] [--data ../shared/data/horse-gallop.npz]

Prints (1) the OBJ frame folder read by kinskel beside loading the frames one by one with trimesh.load,
(2) the read time of each format. Every figure is the median of --runs runs, after one warm-up read.
The files are written to a temporary folder, which is removed at the end.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from kinskel.animation import Animation
from kinskel.exchange import blender, frames, load, mdd, npz, obj, pc2, ply

ROOT = Path(__file__).resolve().parents[1]


def median_time(function, runs: int) -> float:
    function()  # warm-up: imports, file cache
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def trimesh_one_by_one(folder: Path, process: bool) -> np.ndarray:
    import trimesh

    files = frames.frame_files(folder)
    meshes = [trimesh.load(f, process=process) for f in files]
    return np.stack([m.vertices for m in meshes])


def write_morph_glb(animation: Animation, path: Path) -> None:
    """The animation as a glb: frame 0 as the mesh, frames 1.. as morph targets switched on one at a
    time by a STEP weights channel keyed at every frame."""
    import pygltflib

    base = animation.vertices[0].astype(np.float32)
    deltas = (animation.vertices[1:] - animation.vertices[:1]).astype(np.float32)
    T = animation.n_frames
    weights = np.zeros((T, T - 1), dtype=np.float32)
    weights[np.arange(1, T), np.arange(T - 1)] = 1.0
    times = (np.arange(T) / 24.0).astype(np.float32)
    chunks = [base, animation.faces.astype(np.uint32), *deltas, times, weights]
    blob, views, offset = bytearray(), [], 0
    for chunk in chunks:
        data = np.ascontiguousarray(chunk).tobytes()
        views.append(pygltflib.BufferView(buffer=0, byteOffset=len(blob), byteLength=len(data)))
        blob += data
    F, V = pygltflib.FLOAT, "VEC3"
    accessors = [pygltflib.Accessor(bufferView=0, componentType=F, count=len(base), type=V,
                                    min=base.min(0).tolist(), max=base.max(0).tolist()),
                 pygltflib.Accessor(bufferView=1, componentType=pygltflib.UNSIGNED_INT,
                                    count=animation.faces.size, type="SCALAR")]
    accessors += [pygltflib.Accessor(bufferView=2 + k, componentType=F, count=len(base), type=V)
                  for k in range(T - 1)]
    accessors += [pygltflib.Accessor(bufferView=T + 1, componentType=F, count=T, type="SCALAR",
                                     min=[0.0], max=[float(times[-1])]),
                  pygltflib.Accessor(bufferView=T + 2, componentType=F, count=weights.size, type="SCALAR")]
    primitive = pygltflib.Primitive(attributes=pygltflib.Attributes(POSITION=0), indices=1,
                                    targets=[{"POSITION": 2 + k} for k in range(T - 1)])
    doc = pygltflib.GLTF2(
        asset=pygltflib.Asset(version="2.0"), scene=0, scenes=[pygltflib.Scene(nodes=[0])],
        nodes=[pygltflib.Node(mesh=0)], meshes=[pygltflib.Mesh(primitives=[primitive])],
        accessors=accessors, bufferViews=views, buffers=[pygltflib.Buffer(byteLength=len(blob))],
        animations=[pygltflib.Animation(
            samplers=[pygltflib.AnimationSampler(input=T + 1, output=T + 2, interpolation="STEP")],
            channels=[pygltflib.AnimationChannel(sampler=0, target=pygltflib.AnimationChannelTarget(
                node=0, path="weights"))])])
    doc.set_binary_blob(bytes(blob))
    doc.save_binary(str(path))


BPY_ALEMBIC = """
import sys, bpy, numpy as np
npz_path, pc2_path, out = sys.argv[1:4]
data = np.load(npz_path)
bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.frame_start, scene.frame_end, scene.render.fps = 1, len(data["vertices"]), 24
mesh = bpy.data.meshes.new("horse")
mesh.from_pydata(data["vertices"][0].tolist(), [], data["faces"].tolist())
obj = bpy.data.objects.new("horse", mesh)
scene.collection.objects.link(obj)
cache = obj.modifiers.new("cache", "MESH_CACHE")
cache.cache_format, cache.filepath, cache.frame_start = "PC2", pc2_path, 1
bpy.ops.wm.alembic_export(filepath=out, start=1, end=len(data["vertices"]))
"""


def write_alembic(npz_path: Path, pc2_path: Path, path: Path) -> bool:
    python = blender.bpy_python()
    if python is None:
        return False
    run = subprocess.run([python, "-c", BPY_ALEMBIC, str(npz_path), str(pc2_path), str(path)],
                         capture_output=True, text=True, timeout=600)
    return run.returncode == 0 and path.exists()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "horse-gallop.npz"))
    args = parser.parse_args()
    horse = npz.load(args.data)
    T, n = horse.n_frames, horse.n_vertices
    folder = Path(tempfile.mkdtemp(prefix="kinskel-bench-"))
    try:
        frames.export(horse, folder / "obj", "obj")
        kinskel_obj = median_time(lambda: load(folder / "obj"), args.runs)
        trimesh_raw = median_time(lambda: trimesh_one_by_one(folder / "obj", process=False), args.runs)
        trimesh_default = median_time(lambda: trimesh_one_by_one(folder / "obj", process=True), args.runs)
        check = load(folder / "obj")
        assert np.array_equal(check.vertices, horse.vertices) and np.array_equal(check.faces, horse.faces)
        print(f"Horse: {T} frames x {n} vertices, {horse.n_faces} faces; median of {args.runs} runs\n")
        print("OBJ frame folder             time (s)   per frame (ms)")
        for name, seconds in [("kinskel load(folder)", kinskel_obj),
                              ("trimesh.load one by one", trimesh_default),
                              ("trimesh.load(process=False)", trimesh_raw)]:
            print(f"  {name:<28} {seconds:8.3f}   {seconds / T * 1000:8.2f}")
        print(f"  speed-up over trimesh.load: {trimesh_default / kinskel_obj:.1f}x "
              f"({trimesh_raw / kinskel_obj:.1f}x over process=False)\n")

        obj.export_mesh(folder / "base.obj", horse.vertices[0], horse.faces)
        cases = [("obj frames (49 files)", folder / "obj", {})]
        for fmt in ("ply", "off", "stl"):
            frames.export(horse, folder / fmt, fmt)
            cases.append((f"{fmt} frames (49 files)", folder / fmt, {}))
        (folder / "ply_ascii").mkdir()
        for index in range(T):
            ply.export_mesh(folder / "ply_ascii" / f"frame_{index:04d}.ply", horse.vertices[index], horse.faces,
                            ascii=True)
        cases.insert(2, ("ply ascii frames (49 files)", folder / "ply_ascii", {}))
        npz.export(horse, folder / "horse.npz")
        np.save(folder / "horse.npy", horse.vertices)
        pc2.export(horse, folder / "horse.pc2")
        mdd.export(horse, folder / "horse.mdd")
        write_morph_glb(horse, folder / "horse.glb")
        cases += [("npz (compressed)", folder / "horse.npz", {}),
                  ("npy + base obj", folder / "horse.npy", {"mesh": folder / "base.obj"}),
                  ("pc2 + base obj", folder / "horse.pc2", {"mesh": folder / "base.obj"}),
                  ("mdd + base obj", folder / "horse.mdd", {"mesh": folder / "base.obj"}),
                  ("glb (48 morph targets)", folder / "horse.glb", {})]
        if write_alembic(folder / "horse.npz", folder / "horse.pc2", folder / "horse.abc"):
            cases.append(("abc via bpy subprocess", folder / "horse.abc", {"fps": 24}))
        print("format                          time (s)   per frame (ms)   size (MB)   max |error|")
        for name, path, options in cases:
            seconds = median_time(lambda: load(path, **options), args.runs)
            result = load(path, **options)
            if result.n_vertices == n and np.array_equal(result.faces, horse.faces):
                error = float(np.abs(result.vertices - horse.vertices).max())
            else:  # STL renumbers its welded vertices: compare the triangles' corners
                error = float(np.abs(result.vertices[:, result.faces] - horse.vertices[:, horse.faces]).max())
            size = sum(p.stat().st_size for p in (path.iterdir() if path.is_dir() else [path])) / 1e6
            print(f"  {name:<30} {seconds:8.3f}   {seconds / T * 1000:10.2f}   {size:9.1f}   {error:.1e}")
        if blender.bpy_python() is None:
            print("  (abc: no bpy environment; " + blender.INSTALL_HINT + ")")
    finally:
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
