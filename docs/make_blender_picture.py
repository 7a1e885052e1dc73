"""The README's Blender picture: the Horse's gallop as shape keys in a Blender scene, rigged by kinskel's
add-on, rendered by Blender (Cycles, on the CPU) with the bones drawn as octahedra.

Run with the Python that has bpy, after ``kinskel blender-addon -o kinskel.zip``::

    ~/.kinskel-bpy/bin/python docs/make_blender_picture.py ../shared/data/horse-gallop.npz kinskel.zip \\
        "$(command -v kinskel)" docs/images/blender-addon.png
"""

import os
import sys
import tempfile

# before bpy starts: the add-on is installed into a scratch profile, not the user's own
os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="kinskel-blender-"))

import bpy  # noqa: E402
import numpy as np  # noqa: E402

FRAME = 7  # a frame of the gallop with the legs apart
Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # row vectors: (x, y, z) -> (x, -z, y)


def horse_scene(path, step=2):
    """An artist's scene: the gallop as one shape key per frame, upright in Blender's Z-up world."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    data = np.load(path)
    shapes = data["vertices"][::step].astype(np.float64) @ Z_UP
    mesh = bpy.data.meshes.new("horse")
    mesh.from_pydata(shapes[0].tolist(), [], data["faces"].tolist())
    horse = bpy.data.objects.new("horse", mesh)
    scene.collection.objects.link(horse)
    horse.shape_key_add(name="basis")
    for frame, shape in enumerate(shapes[1:], start=2):  # a loop over frames: one key each
        key = horse.shape_key_add(name=f"frame{frame}")
        key.data.foreach_set("co", shape.ravel())
        for f, value in ((frame - 1, 0.0), (frame, 1.0), (frame + 1, 0.0)):
            key.value = value
            key.keyframe_insert("value", frame=f)
    scene.frame_start, scene.frame_end, scene.render.fps = 1, len(shapes), 12
    bpy.context.view_layer.objects.active = horse
    return horse


def bone_mesh(rig):
    """One mesh of octahedral bones at the current pose (world space)."""
    heads = np.array([tuple(rig.matrix_world @ b.head) for b in rig.pose.bones])
    tails = np.array([tuple(rig.matrix_world @ b.tail) for b in rig.pose.bones])
    along = tails - heads
    length = np.linalg.norm(along, axis=1, keepdims=True)
    u = np.cross(along, np.eye(3)[np.argmin(np.abs(along), axis=1)])
    u = u / np.linalg.norm(u, axis=1, keepdims=True) * 0.08 * length
    v = np.cross(along / length, u)
    ring = heads + 0.2 * along
    points = np.stack([heads, ring + u, ring + v, ring - u, ring - v, tails], axis=1).reshape(-1, 3)
    base = 6 * np.arange(len(heads))[:, None, None]
    faces = base + np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1], [5, 2, 1], [5, 3, 2], [5, 4, 3], [5, 1, 4]])
    mesh = bpy.data.meshes.new("bones")
    mesh.from_pydata(points.tolist(), [], faces.reshape(-1, 3).tolist())
    obj = bpy.data.objects.new("bones", mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def material(name, colour, alpha=1.0, emission=0.0):
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    shader = mat.node_tree.nodes["Principled BSDF"]
    shader.inputs["Base Color"].default_value = (*colour, 1.0)
    shader.inputs["Alpha"].default_value = alpha
    shader.inputs["Emission Color"].default_value = (*colour, 1.0)
    shader.inputs["Emission Strength"].default_value = emission
    return mat


def stage(scene, target):
    """Camera from the near side, a sun and a grey world; Cycles on the CPU."""
    bpy.ops.object.camera_add(location=(4.2, -3.4, 1.6), rotation=(np.radians(82), 0, np.radians(52)))
    scene.camera = bpy.context.active_object
    scene.camera.data.lens = 70
    bpy.ops.object.light_add(type="SUN", rotation=(np.radians(40), np.radians(20), np.radians(30)))
    bpy.context.active_object.data.energy = 2.5
    scene.world = bpy.data.worlds.new("world")
    scene.world.use_nodes = True
    scene.world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.05, 0.06, 0.08, 1.0)
    scene.render.engine = "CYCLES"
    scene.cycles.device, scene.cycles.samples = "CPU", 16
    scene.render.resolution_x, scene.render.resolution_y = 800, 500
    scene.render.filepath = target


def main():
    horse_path, addon, executable, target = sys.argv[1:5]
    horse = horse_scene(horse_path)
    bpy.ops.extensions.package_install_files(filepath=addon, repo="user_default", enable_on_install=True)
    package = next(name for name in bpy.context.preferences.addons.keys() if name.endswith("kinskel"))
    bpy.context.preferences.addons[package].preferences.executable = executable
    bpy.ops.object.kinskel_extract_rig(replace=True)
    scene = bpy.context.scene
    scene.frame_set(FRAME)
    bones = bone_mesh(bpy.data.objects["horse_rig"])
    horse.data.materials.append(material("skin", (0.55, 0.5, 0.45), alpha=0.3))
    bones.data.materials.append(material("bones", (1.0, 0.3, 0.0), emission=3.0))
    stage(scene, os.path.abspath(target))
    bpy.ops.render.render(write_still=True)


if __name__ == "__main__":
    main()
