"""Run by the Python that has Blender's ``bpy`` (not by kinskel's): import a scene and evaluate its meshes
at every frame into an .npz that kinskel reads, or build a rig from an .npz that kinskel wrote and export
it (FBX, .blend).

    python _blender_worker.py read INPUT OUTPUT.npz OPTIONS_JSON
    python _blender_worker.py rig RIG.npz OUTPUT.fbx OPTIONS_JSON

This file imports neither kinskel nor anything outside bpy's environment (bpy pins numpy < 2, so it
lives in its own virtual environment). Coordinates stay Blender's (Z up) here; kinskel converts. A
failure prints one line ``kinskel-bpy-error: ...`` to stderr and exits with status 3.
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


# ----------------------------------------------------------------------------------------- reading
def polygons(np, mesh):
    """The mesh's topology: (P,) loop count of every polygon and (L,) vertex of every loop."""
    totals = np.empty(len(mesh.polygons), dtype=np.int64)
    mesh.polygons.foreach_get("loop_total", totals)
    corners = np.empty(len(mesh.loops), dtype=np.int64)
    mesh.loops.foreach_get("vertex_index", corners)
    return totals, corners


def topology_change(np, name, now, first, n_now, n_first, frame):
    """What differs between two topologies of one object, the second of ``frame``, in words (None when
    nothing does)."""
    if n_now != n_first:
        return f"object {name!r} has {n_now} vertices, {n_first} in frame {frame}"
    if len(now[0]) != len(first[0]):
        return f"object {name!r} has {len(now[0])} polygons, {len(first[0])} in frame {frame}"
    if not np.array_equal(now[0], first[0]):
        polygon = int(np.flatnonzero(now[0] != first[0])[0])
        return (f"object {name!r}: polygon {polygon} has {now[0][polygon]} corners, {first[0][polygon]} "
                f"in frame {frame}")
    if not np.array_equal(now[1], first[1]):
        starts = np.concatenate([[0], np.cumsum(first[0])])
        polygon = int(np.searchsorted(starts, np.flatnonzero(now[1] != first[1])[0], side="right") - 1)
        return f"object {name!r}: polygon {polygon} has other vertices than in frame {frame}"
    return None


def evaluate(np, objects, depsgraph, first=None, first_frame=None):
    """World positions (n, 3) of all objects' evaluated vertices and, with ``first`` None, the objects'
    topologies and their (m, 3) triangles. With ``first`` (the topologies of the first frame), checks
    that the polygons are the same and returns the positions alone: a deforming quad is triangulated
    anew every frame and may flip its diagonal, so the first frame's triangles serve for all."""
    positions, tris, topologies, offset = [], [], [], 0
    for k, obj in enumerate(objects):
        evaluated = obj.evaluated_get(depsgraph)
        mesh = evaluated.to_mesh()
        try:
            co = np.empty(len(mesh.vertices) * 3, dtype=np.float64)
            mesh.vertices.foreach_get("co", co)
            topology = polygons(np, mesh)
            if first is None:
                mesh.calc_loop_triangles()
                corners = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int64)
                mesh.loop_triangles.foreach_get("vertices", corners)
                tris.append(corners.reshape(-1, 3) + offset)
                topologies.append((topology, len(mesh.vertices)))
            else:
                change = topology_change(np, obj.name, topology, first[k][0], len(mesh.vertices), first[k][1],
                                         first_frame)
                if change:
                    return change
            world = np.array(evaluated.matrix_world, dtype=np.float64)
            co = co.reshape(-1, 3) @ world[:3, :3].T + world[:3, 3]
        finally:
            evaluated.to_mesh_clear()
        positions.append(co)
        offset += len(co)
    if first is not None:
        return np.concatenate(positions)
    return np.concatenate(positions), topologies, np.concatenate(tris)


def triangle_drawing(np, mesh):
    """Per loop triangle of ``mesh`` (triangulated): (m, 3, 2) UVs of its corners in the active UV layer
    (None without one) and (m,) material slot."""
    m = len(mesh.loop_triangles)
    slots = np.empty(m, dtype=np.int64)
    mesh.loop_triangles.foreach_get("material_index", slots)
    layer = mesh.uv_layers.active
    if layer is None:
        return None, slots
    loops = np.empty(m * 3, dtype=np.int64)
    mesh.loop_triangles.foreach_get("loops", loops)
    uv = np.empty(len(mesh.loops) * 2, dtype=np.float32)
    layer.data.foreach_get("uv", uv)
    return uv.reshape(-1, 2)[loops].reshape(m, 3, 2), slots


def base_colour(material):
    """RGBA of a material: its Principled BSDF's Base Color when it has one, else its viewport colour."""
    tree = material.node_tree
    bsdf = next((n for n in tree.nodes if n.type == "BSDF_PRINCIPLED"), None) if tree else None
    colour = bsdf.inputs["Base Color"].default_value if bsdf is not None else material.diffuse_color
    return [float(c) for c in colour]


def surface_drawing(np, objects, depsgraph):
    """The objects' UVs and materials per triangle, in the order of ``evaluate``'s triangles: arrays
    ``corner_uv`` (m, 3, 2), ``face_material`` (m,) (-1: none) and ``materials`` (a JSON list of names and
    base colours) for the .npz; empty when no object has a UV layer."""
    corner_uv, face_material, materials = [], [], {}
    found = False
    for obj in objects:
        evaluated = obj.evaluated_get(depsgraph)
        mesh = evaluated.to_mesh()
        try:
            mesh.calc_loop_triangles()
            uv, slots = triangle_drawing(np, mesh)
        finally:
            evaluated.to_mesh_clear()
        found = found or uv is not None
        corner_uv.append(np.zeros((len(slots), 3, 2), dtype=np.float32) if uv is None else uv)
        lookup = []
        for slot in obj.material_slots:  # a loop over material slots
            if slot.material is not None and slot.material.name not in materials:
                materials[slot.material.name] = {"name": slot.material.name, "pbrMetallicRoughness": {
                    "baseColorFactor": base_colour(slot.material)}}
            lookup.append(-1 if slot.material is None else list(materials).index(slot.material.name))
        lookup = np.array(lookup + [-1], dtype=np.int64)
        face_material.append(lookup[np.where((slots >= 0) & (slots < len(lookup) - 1), slots, -1)])
    if not found:
        return {}
    return {"corner_uv": np.concatenate(corner_uv), "face_material": np.concatenate(face_material),
            "materials": np.array(json.dumps(list(materials.values())))}


def frame_range(bpy, scene, source, options):
    if source.lower().endswith(".fbx") and bpy.data.actions:
        # the FBX import leaves the scene's range alone: take the range of the imported animation
        ranges = [tuple(action.frame_range) for action in bpy.data.actions]
        scene.frame_start = int(round(min(r[0] for r in ranges)))
        scene.frame_end = int(round(max(r[1] for r in ranges)))
    start = int(options.get("frame_start", scene.frame_start))
    end = int(options.get("frame_end", scene.frame_end))
    if end < start:
        fail(f"empty frame range {start}..{end}")
    return start, end


def read(bpy, np, source, target, options):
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
    start, end = frame_range(bpy, scene, source, options)
    fps = scene.render.fps / scene.render.fps_base
    scene.frame_set(start)
    first, topologies, faces = evaluate(np, objects, bpy.context.evaluated_depsgraph_get())
    drawing = surface_drawing(np, objects, bpy.context.evaluated_depsgraph_get())
    vertices = np.empty((end - start + 1, len(first), 3), dtype=np.float32)
    vertices[0] = first
    for index, frame in enumerate(range(start + 1, end + 1), start=1):
        scene.frame_set(frame)
        positions = evaluate(np, objects, bpy.context.evaluated_depsgraph_get(), topologies, start)
        if isinstance(positions, str):
            fail(f"frame {frame}: {positions} (kinskel needs the same polygons in every frame)")
        vertices[index] = positions
    times = (np.arange(start, end + 1) - start) / fps
    np.savez(target, vertices=vertices, faces=faces.astype(np.int32), times=times,
             objects=np.array([o.name for o in objects]), frames=np.arange(start, end + 1), **drawing)


# ----------------------------------------------------------------------------------------- rig export
def build_armature(bpy, np, data, name):
    """An armature object of the rig's bones (rest pivots to tails, Blender coordinates); returns it and
    the (J, 4, 4) rest matrix of every bone in armature space, as Blender made it."""
    armature = bpy.data.armatures.new(f"{name}_armature")
    rig = bpy.data.objects.new(f"{name}_rig", armature)
    bpy.context.scene.collection.objects.link(rig)
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    names, parents = [str(n) for n in data["joint_names"]], data["parents"]
    bones = []
    for j, joint in enumerate(names):  # a loop over bones, tens of them
        bone = armature.edit_bones.new(joint)
        bone.head, bone.tail = data["heads"][j].tolist(), data["tails"][j].tolist()
        bones.append(bone)
    for j, parent in enumerate(parents):
        if parent >= 0:
            bones[j].parent = bones[parent]
    bpy.ops.object.mode_set(mode="OBJECT")
    rest = np.array([np.array(armature.bones[joint].matrix_local) for joint in names])
    return rig, rest


def build_mesh(bpy, np, data, rig, name):
    """The rest mesh with a vertex group per bone and an Armature modifier to ``rig``."""
    mesh = bpy.data.meshes.new(f"{name}_mesh")
    mesh.from_pydata(data["rest_vertices"].tolist(), [], data["faces"].tolist())
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    groups = [obj.vertex_groups.new(name=str(joint)) for joint in data["joint_names"]]
    rows, slots = np.nonzero(data["weights"] > 0)
    bones, weights = data["indices"][rows, slots].tolist(), data["weights"][rows, slots].tolist()
    for vertex, bone, weight in zip(rows.tolist(), bones, weights):  # Blender takes one weight per call
        groups[bone].add([vertex], weight, "REPLACE")
    modifier = obj.modifiers.new("Armature", "ARMATURE")
    modifier.object = rig
    obj.parent = rig
    return obj


def key_motion(bpy, np, data, rig, rest, name):
    """An action keying every bone's location and rotation at frames 0..T-1 from the bone motion
    ``data['transforms']`` (T, J, 4, 4), world motions from the rest pose. Frame 0 is FBX time 0, which
    Blender's FBX importer puts at frame 1."""
    from bpy_extras import anim_utils

    transforms, parents = data["transforms"], data["parents"]
    parent_motion = np.where((parents < 0)[None, :, None, None], np.eye(4), transforms[:, np.maximum(parents, 0)])
    # Blender's pose of bone j is parent pose @ parent rest^-1 @ rest @ basis; the deformation it gives
    # is pose @ rest^-1, which must be the bone's motion: basis = rest^-1 @ parent motion^-1 @ motion @ rest
    basis = np.linalg.inv(rest)[None] @ np.linalg.solve(parent_motion, transforms) @ rest[None]
    from mathutils import Matrix
    T, J = basis.shape[:2]
    rig.animation_data_create()
    action = bpy.data.actions.new(f"{name}_motion")
    rig.animation_data.action = action
    slot = rig.animation_data.action_slot or action.slots.new(id_type="OBJECT", name=rig.name)
    rig.animation_data.action_slot = slot
    channels = anim_utils.action_ensure_channelbag_for_slot(action, slot)
    frames = np.arange(T, dtype=np.float64)
    quaternions = np.array([[tuple(Matrix(m[:3, :3].tolist()).to_quaternion()) for m in frame] for frame in basis])
    for t in range(1, T):  # the shorter way round, as the frame before
        flip = np.sum(quaternions[t] * quaternions[t - 1], axis=-1) < 0
        quaternions[t][flip] *= -1
    for j, joint in enumerate(data["joint_names"]):  # a loop over bones, each keyed at all frames at once
        rig.pose.bones[str(joint)].rotation_mode = "QUATERNION"
        for path, values in (("location", basis[:, j, :3, 3]), ("rotation_quaternion", quaternions[:, j])):
            for axis in range(values.shape[1]):
                curve = channels.fcurves.new(f'pose.bones["{joint}"].{path}', index=axis, group_name=str(joint))
                curve.keyframe_points.add(T)
                curve.keyframe_points.foreach_set("co", np.stack([frames, values[:, axis]], 1).ravel())
                curve.keyframe_points.foreach_set("interpolation", [1] * T)  # LINEAR
                curve.update()
    return action


def write_rig(bpy, np, source, target, options):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    with np.load(source) as arrays:
        data = {key: arrays[key] for key in arrays.files}
    name = options.get("name", "kinskel")
    scene = bpy.context.scene
    set_fps(scene, float(options.get("fps", 24.0)))
    scene.frame_start, scene.frame_end = 0, len(data["transforms"]) - 1
    rig, rest = build_armature(bpy, np, data, name)
    build_mesh(bpy, np, data, rig, name)
    key_motion(bpy, np, data, rig, rest, name)
    scene.frame_set(0)
    if target.lower().endswith(".blend"):
        bpy.ops.wm.save_as_mainfile(filepath=target)
        return
    result = bpy.ops.export_scene.fbx(filepath=target, object_types={"ARMATURE", "MESH"}, add_leaf_bones=False,
                                      bake_anim=True, bake_anim_use_nla_strips=False,
                                      bake_anim_use_all_actions=False, bake_anim_force_startend_keying=True,
                                      bake_anim_simplify_factor=0.0, use_armature_deform_only=True)
    if "FINISHED" not in result:
        fail("Blender could not export the FBX file")


def main():
    if len(sys.argv) != 5 or sys.argv[1] not in ("read", "rig"):
        fail("usage: _blender_worker.py read|rig INPUT OUTPUT OPTIONS_JSON")
    mode, source, target, options = sys.argv[1], sys.argv[2], sys.argv[3], json.loads(sys.argv[4])
    try:  # here, not at the top: this runs in Blender's own Python, and the message must say what is missing
        import bpy
        import numpy as np
    except ImportError as exc:
        fail(f"this Python has no bpy ({exc})")
    (read if mode == "read" else write_rig)(bpy, np, source, target, options)


if __name__ == "__main__":
    main()
