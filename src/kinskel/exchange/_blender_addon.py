"""kinskel's Blender add-on (the ``__init__.py`` of the extension that ``kinskel blender-addon`` zips).

Object > Extract Rig (kinskel): samples the active object's evaluated mesh (Alembic cache, shape keys,
modifiers: whatever Blender evaluates) over the scene's frame range, runs ``kinskel extract`` and
``kinskel export`` (the executable named in the add-on's preferences, else ``kinskel`` on PATH), imports
the rig's glb and moves it onto the user's own object: an armature parented to it, with the bones and
their keyframes from the scene's first frame, one vertex group per bone and an Armature modifier, so the
object keeps its UVs and materials. With "Replace animation" the object's cache modifiers and shape keys
go and its mesh takes the first frame's shape (the rest pose); without, the modifier is added switched
off beside them. From the menu, kinskel runs while Blender stays usable (the step in the status bar,
Esc stops it); from a script (``bpy.ops.object.kinskel_extract_rig()``) the call returns when it is done.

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


def kinskel_failure(returncode, stdout, stderr, command):
    """The one-line error of a kinskel process that failed."""
    lines = (stderr or stdout or f"exit status {returncode}").strip().splitlines()
    return RuntimeError(lines[-1] if lines else f"kinskel {command} failed")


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


class Job:
    """One extraction: the frames sampled and written at once, then the kinskel commands, then the rig
    moved onto the object. :meth:`run` does it all (a script, the background); the operator's modal
    path starts each command with :meth:`start` and polls it between Blender's events, so the status
    bar shows the step and the interface stays alive."""

    def __init__(self, context, obj, replace):
        self.obj, self.replace = obj, replace
        executable = kinskel_executable(context)
        self.vertices, triangles, self.first = sample_frames(context, obj)
        fps = context.scene.render.fps / context.scene.render.fps_base
        self.folder = tempfile.TemporaryDirectory(prefix="kinskel-addon-")
        animation = os.path.join(self.folder.name, f"{bpy.path.clean_name(obj.name)}.npz")
        np.savez(animation, vertices=self.vertices @ Y_UP.astype(np.float32), faces=triangles,
                 times=np.arange(len(self.vertices)) / fps)
        out, self.glb = os.path.join(self.folder.name, "out"), os.path.join(self.folder.name, "rig.glb")
        self.steps = [("extracting the skeleton", [executable, "extract", animation, "-o", out, "-q"]),
                      ("building the rig", [executable, "export", out, "-o", self.glb])]
        self.summary = ""

    def start(self, k):
        """Start step ``k``; returns its process."""
        return subprocess.Popen(self.steps[k][1], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                stdin=subprocess.DEVNULL)

    def collect(self, k, process):
        """Wait for step ``k``'s ``process`` and check it."""
        stdout, stderr = process.communicate()
        if process.returncode != 0:
            raise kinskel_failure(process.returncode, stdout, stderr, self.steps[k][1][1])
        self.summary = stdout

    def run(self, context, report):
        try:
            for k, (text, _) in enumerate(self.steps):
                report(f"kinskel: {text}")
                self.collect(k, self.start(k))
        except (RuntimeError, OSError):
            self.cancel()
            raise
        return self.finish(context)

    def finish(self, context):
        """Import the rig and move it onto the object; returns kinskel export's summary line."""
        try:
            armature, imported, others = import_rig(self.glb)
        finally:
            self.folder.cleanup()
        rig_object(context, self.obj, armature, imported, others, self.first)
        if self.replace:
            context.scene.frame_set(self.first)
            replace_animation(self.obj, self.vertices[0])
        modifier = self.obj.modifiers.new("kinskel", "ARMATURE")
        modifier.object = armature
        modifier.show_viewport = modifier.show_render = self.replace
        self.obj.modifiers.move(len(self.obj.modifiers) - 1, 0)
        rms = re.search(r"RMS ([0-9.]+)%", self.summary)
        self.obj["kinskel_rms_percent"] = float(rms.group(1)) if rms else -1.0
        context.scene.frame_set(self.first)
        return next((line for line in self.summary.splitlines() if line.startswith("rig:")), "rig built")

    def cancel(self):
        self.folder.cleanup()


def rig_object(context, obj, armature, imported, others, first):
    """The imported armature onto ``obj``: its weights copied, the imported meshes removed, named after
    the object, keys from the scene's first frame, parented to the object."""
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
        try:
            summary = Job(context, context.active_object, self.replace).run(context, self.status(context))
        except (RuntimeError, OSError, StopIteration) as exc:
            return self.failed(context, exc)
        return self.done(context, summary)

    def invoke(self, context, event):
        try:
            self.job = Job(context, context.active_object, self.replace)
        except (RuntimeError, OSError) as exc:
            return self.failed(context, exc)
        self.step, self.process = 0, self.job.start(0)
        self.status(context)(f"kinskel: {self.job.steps[0][0]} (Esc to stop)")
        self.timer = context.window_manager.event_timer_add(0.25, window=context.window)
        context.window_manager.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type == "ESC":
            self.process.terminate()
            self.process.wait()
            self.job.cancel()
            return self.failed(context, RuntimeError("stopped"))
        if event.type != "TIMER" or self.process.poll() is None:
            return {"PASS_THROUGH"}
        try:
            self.job.collect(self.step, self.process)
            self.step += 1
            if self.step < len(self.job.steps):
                self.process = self.job.start(self.step)
                self.status(context)(f"kinskel: {self.job.steps[self.step][0]} (Esc to stop)")
                return {"RUNNING_MODAL"}
            return self.done(context, self.job.finish(context))
        except (RuntimeError, OSError, StopIteration) as exc:
            self.job.cancel()
            return self.failed(context, exc)

    @staticmethod
    def status(context):
        workspace = context.workspace

        def report(text):
            if workspace is not None:
                workspace.status_text_set(text)

        return report

    def end(self, context):
        if getattr(self, "timer", None) is not None:
            context.window_manager.event_timer_remove(self.timer)
            self.timer = None
        self.status(context)(None)

    def failed(self, context, exc):
        self.end(context)
        self.report({"ERROR"}, f"kinskel: {exc or 'the rig file has no armature'}")
        return {"CANCELLED"}

    def done(self, context, summary):
        self.end(context)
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
