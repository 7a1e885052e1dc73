"""Run by the Python that has Blender's ``bpy`` (not by kinskel's): import a scene, evaluate its meshes at
every frame, and write them as an .npz that kinskel reads.

    python _blender_worker.py INPUT OUTPUT.npz OPTIONS_JSON

This file imports neither kinskel nor anything outside bpy's environment (bpy pins numpy < 2, so it
lives in its own virtual environment). A failure prints one line ``kinskel-bpy-error: ...`` to stderr and
exits with status 3.
"""

import json
import os
import sys


def fail(message):
    sys.stderr.write(f"kinskel-bpy-error: {message}\n")
    sys.exit(3)


def set_fps(scene, fps):
    scene.render.fps = max(int(round(fps)), 1)
    scene.render.fps_base = scene.render.fps / float(fps)


def import_scene(bpy, path, fps):
    extension = os.path.splitext(path)[1].lower()
    if extension == ".blend":
        bpy.ops.wm.open_mainfile(filepath=path)
        return
    bpy.ops.wm.read_factory_settings(use_empty=True)
    if fps:  # before the import, which maps the file's times to frames at this rate
        set_fps(bpy.context.scene, fps)
    if extension == ".abc":
        result = bpy.ops.wm.alembic_import(filepath=path, set_frame_range=True)
    elif extension == ".fbx":
        result = bpy.ops.import_scene.fbx(filepath=path)
    else:
        fail(f"cannot import {extension} files")
    if "FINISHED" not in result:
        fail("Blender could not import the file")


def evaluate(bpy, np, objects, depsgraph):
    """(n, 3) world positions of all objects' evaluated vertices, and their (m, 3) triangles."""
    positions, triangles, offset = [], [], 0
    for obj in objects:
        evaluated = obj.evaluated_get(depsgraph)
        mesh = evaluated.to_mesh()
        try:
            mesh.calc_loop_triangles()
            co = np.empty(len(mesh.vertices) * 3, dtype=np.float64)
            mesh.vertices.foreach_get("co", co)
            tris = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int64)
            mesh.loop_triangles.foreach_get("vertices", tris)
            world = np.array(evaluated.matrix_world, dtype=np.float64)
            co = co.reshape(-1, 3) @ world[:3, :3].T + world[:3, 3]
        finally:
            evaluated.to_mesh_clear()
        positions.append(co)
        triangles.append(tris.reshape(-1, 3) + offset)
        offset += len(co)
    return np.concatenate(positions), np.concatenate(triangles)


def main():
    if len(sys.argv) != 4:
        fail("usage: _blender_worker.py INPUT OUTPUT.npz OPTIONS_JSON")
    source, target, options = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
    try:  # here, not at the top: this runs in Blender's own Python, and the message must say what is missing
        import bpy
        import numpy as np
    except ImportError as exc:
        fail(f"this Python has no bpy ({exc})")
    try:
        import_scene(bpy, source, options.get("fps"))
    except RuntimeError as exc:
        fail(f"Blender could not import the file ({str(exc).strip().splitlines()[-1]})")
    scene = bpy.context.scene
    if options.get("fps") and source.lower().endswith(".blend"):
        old_fps = scene.render.fps / scene.render.fps_base
        set_fps(scene, options["fps"])
        scene.frame_start = int(round(scene.frame_start * options["fps"] / old_fps))
        scene.frame_end = int(round(scene.frame_end * options["fps"] / old_fps))
    names = options.get("objects")
    objects = [o for o in scene.objects if o.type == "MESH" and (not names or o.name in names)]
    if not objects:
        fail("the scene has no mesh objects" + (f" named {', '.join(names)}" if names else ""))
    objects.sort(key=lambda o: o.name)
    if source.lower().endswith(".fbx") and bpy.data.actions:
        # the FBX import leaves the scene's range alone: take the range of the imported animation
        ranges = [tuple(action.frame_range) for action in bpy.data.actions]
        scene.frame_start = int(round(min(r[0] for r in ranges)))
        scene.frame_end = int(round(max(r[1] for r in ranges)))
    start = int(options.get("frame_start", scene.frame_start))
    end = int(options.get("frame_end", scene.frame_end))
    if end < start:
        fail(f"empty frame range {start}..{end}")
    fps = scene.render.fps / scene.render.fps_base
    scene.frame_set(start)
    first, faces = evaluate(bpy, np, objects, bpy.context.evaluated_depsgraph_get())
    vertices = np.empty((end - start + 1, len(first), 3), dtype=np.float32)
    vertices[0] = first
    for index, frame in enumerate(range(start + 1, end + 1), start=1):
        scene.frame_set(frame)
        positions, triangles = evaluate(bpy, np, objects, bpy.context.evaluated_depsgraph_get())
        if positions.shape != first.shape or not np.array_equal(triangles, faces):
            fail(f"frame {frame}: the mesh has {len(positions)} vertices and {len(triangles)} triangles, "
                 f"frame {start} has {len(first)} and {len(faces)} (the connectivity changes)")
        vertices[index] = positions
    times = (np.arange(start, end + 1) - start) / fps
    np.savez(target, vertices=vertices, faces=faces.astype(np.int32), times=times,
             objects=np.array([o.name for o in objects]), frames=np.arange(start, end + 1))


if __name__ == "__main__":
    main()
