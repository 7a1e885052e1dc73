"""kinskel's Blender add-on (the ``__init__.py`` of the extension that ``kinskel blender-addon`` zips).

Object > Extract Rig (kinskel): samples the active object's evaluated mesh (Alembic cache, shape keys,
modifiers: whatever Blender evaluates) over the scene's frame range, runs ``kinskel extract`` and
``kinskel export`` (the executable named in the add-on's preferences, else ``kinskel`` on PATH), imports
the rig's glb and moves it onto the user's own object: an armature parented to it, with the bones and
their keyframes from the scene's first frame, one vertex group per bone and an Armature modifier, so the
object keeps its UVs and materials. With "Replace animation" the object's cache modifiers and shape keys
go and its mesh takes the first frame's shape (the rest pose); without, the modifier is added switched
off beside them.

This file runs inside Blender and imports nothing but bpy, numpy and the standard library.
"""

import os
import re
import shutil
import subprocess
import tempfile

import bpy
import numpy as np

Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
"""Row vectors times this: Blender's (x, y, z) -> (x, z, -y), the Y-up axes of kinskel's files."""


class KinskelPreferences(bpy.types.AddonPreferences):
    bl_idname = __package__

    executable: bpy.props.StringProperty(
        name="kinskel executable", subtype="FILE_PATH",
        description="The kinskel command to run (empty: kinskel on PATH)")

    def draw(self, context):
        self.layout.prop(self, "executable")


def kinskel_executable(context):
    addon = context.preferences.addons.get(__package__)
    named = addon.preferences.executable if addon else ""
    path = bpy.path.abspath(named) if named else shutil.which("kinskel")
    if not path or not os.path.exists(path):
        raise RuntimeError(f"kinskel not found ({named or 'not on PATH'}): set its path in the add-on's "
                           "preferences (Edit > Preferences > Add-ons > kinskel)")
    return path


def sample_frames(context, obj):
    """(T, n, 3) the object's evaluated vertices in its own space over the scene's frames, (m, 3) the
    first frame's triangles, and the first frame."""
    scene = context.scene
    n = len(obj.data.vertices)
    frames = range(scene.frame_start, scene.frame_end + 1)
    vertices, triangles = np.empty((len(frames), n, 3), dtype=np.float32), None
    for t, frame in enumerate(frames):  # a loop over frames, each read as one array
        scene.frame_set(frame)
        evaluated = obj.evaluated_get(context.evaluated_depsgraph_get())
        mesh = evaluated.to_mesh()
        try:
            if len(mesh.vertices) != n:
                raise RuntimeError(f"frame {frame}: the evaluated mesh has {len(mesh.vertices)} vertices, the "
                                   f"object's mesh {n}; the rig needs one per mesh vertex")
            co = np.empty(n * 3, dtype=np.float32)
            mesh.vertices.foreach_get("co", co)
            vertices[t] = co.reshape(-1, 3)
            if triangles is None:
                mesh.calc_loop_triangles()
                triangles = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int64)
                mesh.loop_triangles.foreach_get("vertices", triangles)
        finally:
            evaluated.to_mesh_clear()
    return vertices, triangles.reshape(-1, 3), scene.frame_start


def run_kinskel(executable, arguments):
    run = subprocess.run([executable, *arguments], capture_output=True, text=True, stdin=subprocess.DEVNULL)
    if run.returncode != 0:
        lines = (run.stderr or run.stdout or f"exit status {run.returncode}").strip().splitlines()
        raise RuntimeError(lines[-1] if lines else f"kinskel {arguments[0]} failed")
    return run.stdout


def import_rig(glb):
    """Import kinskel's glb; returns the armature, the skinned mesh it brought, and the other objects
    (the importer may add a bone shape)."""
    before = set(bpy.data.objects)
    bpy.ops.import_scene.gltf(filepath=glb, bone_heuristic="TEMPERANCE")  # bones toward a child
    new = [o for o in bpy.data.objects if o not in before]
    armature = next(o for o in new if o.type == "ARMATURE")
    mesh = next(o for o in new if o.type == "MESH" and o.find_armature() == armature)
    return armature, mesh, [o for o in new if o not in (armature, mesh)]


def copy_weights(source, target):
    """The vertex groups of ``source`` onto ``target`` (same vertex numbering), replacing any of the
    same names."""
    names = [g.name for g in source.vertex_groups]
    for name in names:
        if name in target.vertex_groups:
            target.vertex_groups.remove(target.vertex_groups[name])
    groups = [target.vertex_groups.new(name=name) for name in names]
    for vertex in source.data.vertices:  # Blender reads and writes one vertex's weights at a time
        for element in vertex.groups:
            groups[element.group].add([vertex.index], element.weight, "REPLACE")


def shift_action(armature, frames):
    """Move the armature's keys by ``frames`` (the importer starts them at frame 0)."""
    from bpy_extras import anim_utils

    data = armature.animation_data
    channels = anim_utils.action_get_channelbag_for_slot(data.action, data.action_slot)
    for curve in channels.fcurves:  # a loop over curves, each moved as one array
        for field in ("co", "handle_left", "handle_right"):
            values = np.empty(2 * len(curve.keyframe_points))
            curve.keyframe_points.foreach_get(field, values)
            values[0::2] += frames
            curve.keyframe_points.foreach_set(field, values)
        curve.update()


def replace_animation(obj, rest):
    """Drop the object's cache modifiers and shape keys; its mesh takes the rest shape (n, 3)."""
    for modifier in [m for m in obj.modifiers if m.type == "MESH_SEQUENCE_CACHE"]:
        obj.modifiers.remove(modifier)
    if obj.data.shape_keys:
        obj.shape_key_clear()
    obj.data.vertices.foreach_set("co", rest.astype(np.float32).ravel())
    obj.data.update()


def extract_rig(context, obj, replace, report):
    """The whole operator; ``report(text)`` shows progress. Returns kinskel export's summary line."""
    executable = kinskel_executable(context)
    report("kinskel: sampling frames")
    vertices, triangles, first = sample_frames(context, obj)
    fps = context.scene.render.fps / context.scene.render.fps_base
    with tempfile.TemporaryDirectory(prefix="kinskel-addon-") as folder:
        animation = os.path.join(folder, f"{bpy.path.clean_name(obj.name)}.npz")
        np.savez(animation, vertices=vertices @ Y_UP.astype(np.float32), faces=triangles,
                 times=np.arange(len(vertices)) / fps)
        report("kinskel: extracting the skeleton")
        out = os.path.join(folder, "out")
        run_kinskel(executable, ["extract", animation, "-o", out, "-q"])
        report("kinskel: building the rig")
        glb = os.path.join(folder, "rig.glb")
        summary = run_kinskel(executable, ["export", out, "-o", glb])
        armature, imported, others = import_rig(glb)
    copy_weights(imported, obj)
    for bone in armature.pose.bones:
        bone.custom_shape = None
    for extra in [imported, *others]:
        data = extra.data
        bpy.data.objects.remove(extra)
        if data is not None and data.users == 0:
            bpy.data.meshes.remove(data)
    armature.name, armature.data.name = f"{obj.name}_rig", f"{obj.name}_armature"
    armature.animation_data.action.name = f"{obj.name}_motion"
    shift_action(armature, first)
    armature.parent = obj  # in the object's space, as sampled: the object keeps its own motion
    armature.matrix_parent_inverse.identity()
    if replace:
        context.scene.frame_set(first)
        replace_animation(obj, vertices[0])
    modifier = obj.modifiers.new("kinskel", "ARMATURE")
    modifier.object = armature
    modifier.show_viewport = modifier.show_render = replace
    obj.modifiers.move(len(obj.modifiers) - 1, 0)
    rms = re.search(r"RMS ([0-9.]+)%", summary)
    obj["kinskel_rms_percent"] = float(rms.group(1)) if rms else -1.0
    context.scene.frame_set(first)
    return next((line for line in summary.splitlines() if line.startswith("rig:")), "rig built")


class OBJECT_OT_kinskel_extract_rig(bpy.types.Operator):
    """Extract a kinematic skeleton from the active object's animation and rig the object with it"""

    bl_idname = "object.kinskel_extract_rig"
    bl_label = "Extract Rig (kinskel)"
    bl_options = {"REGISTER", "UNDO"}

    replace: bpy.props.BoolProperty(
        name="Replace animation", default=True,
        description="Remove the object's cache modifiers and shape keys, so the rig alone animates it")

    @classmethod
    def poll(cls, context):
        return context.active_object is not None and context.active_object.type == "MESH"

    def execute(self, context):
        workspace = context.workspace

        def report(text):
            if workspace is not None:
                workspace.status_text_set(text)

        try:
            summary = extract_rig(context, context.active_object, self.replace, report)
        except (RuntimeError, OSError, StopIteration) as exc:
            self.report({"ERROR"}, f"kinskel: {exc or 'the rig file has no armature'}")
            return {"CANCELLED"}
        finally:
            report(None)
        self.report({"INFO"}, f"kinskel: {summary}")
        return {"FINISHED"}


def menu_entry(self, context):
    self.layout.operator(OBJECT_OT_kinskel_extract_rig.bl_idname)


CLASSES = (KinskelPreferences, OBJECT_OT_kinskel_extract_rig)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.VIEW3D_MT_object.append(menu_entry)


def unregister():
    bpy.types.VIEW3D_MT_object.remove(menu_entry)
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
